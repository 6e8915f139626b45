//! The drivetrain as built: gears between the masses, springs and dampers to ground, a drive
//! that takes a torque command.
//!
//! Pins: (a) a geared chain equals, to 1e-12 relative, the gearless chain referred by hand
//! (`J/G²`, `k/G²`, `B/G²`, ground `/G²`, signal torques `/G`, stop angle `G θ`, stiffness and
//! damping `/G²`) once converted back (angles `/G`, torques `×G`), under the exact, RK4 and
//! exponential engines; (b) a static torque on the tip of a geared, grounded 2-mass chain
//! settles to the hand-solved deflections, and the undamped geared, grounded chain conserves
//! its physical energy `Σ ½Jθ̇² + Σ ½k (θ_{l-1}/r_l - θ_l)² + Σ ½k_g θ²`; the physical equations
//! of motion hold on every sample; (c) a grounded mass has `√(k_g/J)` in `modes`, a geared link
//! `√(k (r² J_m + J_1) / (r² J_m J_1))`; (d) the engines agree on a geared, grounded chain as
//! tightly as `engines_agree` requires; (e) rapier refuses gears and ground naming the field;
//! (f) a torque input `u` moves the plant as a current input `u / k_t` does. Bad gear and
//! ground fields are refused naming the field.

mod common;

use common::{paper_nonlinear, with_engine};
use flexsense_sim::signal::Sine;
use flexsense_sim::{
    ActuatorInput, Chain, ContactStop, EngineChoice, EngineKind, ExternalTorque, ExtraSensor,
    Ground, Link, Record, Signal, SimConfig, SimError, Simulator, StopSide, Substeps, Timing,
};

const RATIOS: [f64; 3] = [3.0, 0.5, 2.0];
/// Cumulative ratios of [`RATIOS`], by hand.
const G: [f64; 3] = [3.0, 1.5, 3.0];
const J: [f64; 3] = [5e-4, 3e-4, 6e-4];
const K: [f64; 3] = [1.5, 0.8, 1.2];
const B: [f64; 3] = [1e-3, 6e-4, 8e-4];
const KG: [f64; 3] = [0.3, 0.0, 0.5];
const CG: [f64; 3] = [2e-4, 0.0, 0.0];

fn input() -> Signal {
    Signal::Sum(vec![
        Signal::Sine(Sine::new(0.2, 7.0)),
        Signal::Sine(Sine::new(0.05, 90.0)),
    ])
}

/// The geared, grounded chain with a signal torque on mass 2, released from physical
/// initial angles and velocities.
fn geared(stop: bool) -> SimConfig {
    let chain = Chain {
        inertias: J.to_vec(),
        links: (0..3)
            .map(|l| Link {
                stiffness: K[l],
                damping: B[l],
            })
            .collect(),
        gear_ratios: RATIOS.to_vec(),
        ground: (0..3)
            .map(|i| Ground {
                stiffness: KG[i],
                damping: CG[i],
            })
            .collect(),
    };
    let mut c = SimConfig::new(chain, input());
    c.timing = Timing {
        sample_period: 1e-4,
        ..Timing::default()
    };
    c.actuator.friction.viscous = 1e-5;
    c.external.push(ExternalTorque::Signal {
        mass: 2,
        signal: Signal::Sine(Sine::new(0.01, 4.0)),
    });
    if stop {
        c.external.push(ExternalTorque::ContactStop(ContactStop {
            mass: Some(3),
            angle: 0.004,
            side: StopSide::Positive,
            stiffness: 40.0,
            damping: 0.05,
        }));
    }
    c.initial.angles = vec![0.01, -0.02, 0.015];
    c.initial.velocities = vec![0.3, 0.0, -0.2];
    c.extra_sensors = vec![
        ExtraSensor::Encoder {
            dof: 2,
            counts_per_rev: None,
        },
        ExtraSensor::LinkTorque {
            link: 3,
            noise_std: 0.0,
        },
    ];
    c
}

/// The same chain referred to the motor by hand: gearless, every value over `G²`, the signal
/// torque over `G`, the stop angle times `G`, the initial state times `G`.
fn referred_by_hand(stop: bool) -> SimConfig {
    let mut c = geared(stop);
    c.chain = Chain {
        inertias: (0..3).map(|i| J[i] / (G[i] * G[i])).collect(),
        links: (0..3)
            .map(|l| Link {
                stiffness: K[l] / (G[l] * G[l]),
                damping: B[l] / (G[l] * G[l]),
            })
            .collect(),
        gear_ratios: Vec::new(),
        ground: (0..3)
            .map(|i| Ground {
                stiffness: KG[i] / (G[i] * G[i]),
                damping: CG[i] / (G[i] * G[i]),
            })
            .collect(),
    };
    c.external[0] = ExternalTorque::Signal {
        mass: 2,
        signal: Signal::Sine(Sine::new(0.01 / G[1], 4.0)),
    };
    if stop {
        c.external[1] = ExternalTorque::ContactStop(ContactStop {
            mass: Some(3),
            angle: 0.004 * G[2],
            side: StopSide::Positive,
            stiffness: 40.0 / (G[2] * G[2]),
            damping: 0.05 / (G[2] * G[2]),
        });
    }
    c.initial.angles = vec![0.01 * G[0], -0.02 * G[1], 0.015 * G[2]];
    c.initial.velocities = vec![0.3 * G[0], 0.0, -0.2 * G[2]];
    c
}

/// `max |a - s·b| / max |s·b|` (a series against a scaled reference).
fn rel(a: &[f64], b: &[f64], s: f64) -> f64 {
    let scale = b.iter().map(|x| (s * x).abs()).fold(0.0, f64::max);
    assert!(scale > 0.0);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - s * y).abs())
        .fold(0.0, f64::max)
        / scale
}

/// Worst relative difference between a geared run and the referred run converted back.
fn geared_vs_referred(g: &Record, r: &Record) -> f64 {
    let (gt, rt) = (&g.truth, &r.truth);
    let mut worst = [
        rel(&gt.motor_angle, &rt.motor_angle, 1.0),
        rel(&gt.motor_velocity, &rt.motor_velocity, 1.0),
        rel(&gt.reflected_torque, &rt.reflected_torque, 1.0),
        rel(&gt.motor_acceleration, &rt.motor_acceleration, 1.0),
    ]
    .into_iter()
    .fold(0.0, f64::max);
    for i in 0..3 {
        let ig = 1.0 / G[i];
        for (a, b, s) in [
            (&gt.angles[i], &rt.angles[i], ig),
            (&gt.velocities[i], &rt.velocities[i], ig),
            (&gt.accelerations[i], &rt.accelerations[i], ig),
            (&gt.link_torques[i], &rt.link_torques[i], G[i]),
        ] {
            worst = worst.max(rel(a, b, s));
        }
        if KG[i] > 0.0 {
            worst = worst.max(rel(&gt.ground_torques[i], &rt.ground_torques[i], G[i]));
        }
    }
    // Signal (and stop) torques on the masses that carry them.
    worst = worst.max(rel(&gt.external_torques[1], &rt.external_torques[1], G[1]));
    if rt.external_torques[2].iter().any(|&x| x != 0.0) {
        worst = worst.max(rel(&gt.external_torques[2], &rt.external_torques[2], G[2]));
    }
    // Extra sensors read the physical angle of mass 2 and torque of link 3.
    worst = worst.max(rel(&g.measured.extra[0], &rt.angles[1], 1.0 / G[1]));
    worst = worst.max(rel(&g.measured.extra[1], &rt.link_torques[2], G[2]));
    assert_eq!(g.measured.extra[0], gt.angles[1]);
    worst
}

#[test]
fn a_geared_chain_is_the_hand_referred_chain_under_every_engine() {
    let steps = 20_000;
    for (stop, engines) in [
        (
            false,
            vec![
                EngineChoice::Exact,
                EngineChoice::Substepped,
                EngineChoice::Exponential,
            ],
        ),
        (
            true,
            vec![EngineChoice::Substepped, EngineChoice::Exponential],
        ),
    ] {
        for engine in engines {
            let mut g = Simulator::new(with_engine(geared(stop), engine)).unwrap();
            let mut r = Simulator::new(with_engine(referred_by_hand(stop), engine)).unwrap();
            assert_eq!(g.engine_kind(), r.engine_kind());
            let (gr, rr) = (g.run(steps), r.run(steps));
            let worst = geared_vs_referred(&gr, &rr);
            println!("stop {stop}, {engine:?}: worst relative difference {worst:e}");
            assert!(worst < 1e-12, "stop {stop}, {engine:?}: {worst:e}");
            if stop {
                let hits = gr.truth.external_torques[2]
                    .iter()
                    .filter(|&&x| x < 0.0)
                    .count();
                assert!(hits > 100, "the stop never engaged ({hits} samples)");
            }
            // The helpers the runner uses give the same referral.
            let c = geared(stop);
            assert_eq!(c.chain.cumulative_ratios(), G.to_vec());
            assert_eq!(c.chain.referred(), referred_by_hand(stop).chain);
        }
    }
}

#[test]
fn the_physical_equations_of_motion_hold_on_every_sample() {
    let c = geared(true);
    let r = Simulator::new(with_engine(c.clone(), EngineChoice::Substepped))
        .unwrap()
        .run(5000);
    let t = &r.truth;
    let jm = c.actuator.inertia;
    let mut worst = 0.0f64;
    for k in 0..r.len() {
        let angle = |i: usize| {
            if i == 0 {
                t.motor_angle[k]
            } else {
                t.angles[i - 1][k]
            }
        };
        let speed = |i: usize| {
            if i == 0 {
                t.motor_velocity[k]
            } else {
                t.velocities[i - 1][k]
            }
        };
        for l in 0..3 {
            let tau = K[l] * (angle(l) / RATIOS[l] - angle(l + 1))
                + B[l] * (speed(l) / RATIOS[l] - speed(l + 1));
            worst = worst.max((t.link_torques[l][k] - tau).abs());
        }
        for i in 0..3 {
            let g = -(KG[i] * angle(i + 1) + CG[i] * speed(i + 1));
            worst = worst.max((t.ground_torques[i][k] - g).abs());
            let next = if i < 2 {
                t.link_torques[i + 1][k] / RATIOS[i + 1]
            } else {
                0.0
            };
            let rhs = t.link_torques[i][k] - next + t.external_torques[i][k] + g;
            worst = worst.max((J[i] * t.accelerations[i][k] - rhs).abs());
        }
        // The motor feels τ_1 / r_1.
        let reflected = t.link_torques[0][k] / RATIOS[0];
        worst = worst.max((t.reflected_torque[k] - reflected).abs());
        let rhs = t.motor_torque[k] - t.actuator.friction[k] - reflected;
        worst = worst.max((jm * t.motor_acceleration[k] - rhs).abs());
    }
    assert!(worst < 1e-12, "worst residual {worst:e} N·m");
}

#[test]
fn a_static_tip_torque_settles_to_the_hand_computed_deflections() {
    let (r1, r2) = (4.0, 2.5);
    let (k1, k2) = (2.0, 1.0);
    let (kg1, kg2) = (0.4, 0.7);
    let (u, tau_e) = (0.2, 0.05);
    let chain = Chain {
        inertias: vec![2e-4, 3e-4],
        links: vec![
            Link {
                stiffness: k1,
                damping: 5e-3,
            },
            Link {
                stiffness: k2,
                damping: 5e-3,
            },
        ],
        gear_ratios: vec![r1, r2],
        ground: vec![
            Ground {
                stiffness: kg1,
                damping: 0.0,
            },
            Ground {
                stiffness: kg2,
                damping: 1e-3,
            },
        ],
    };
    let mut c = SimConfig::new(chain, Signal::Constant(u));
    c.actuator.friction.viscous = 1e-4;
    c.external.push(ExternalTorque::Signal {
        mass: 2,
        signal: Signal::Constant(tau_e),
    });
    c.timing.sample_period = 1e-2;
    c.engine = EngineChoice::Exact;
    let kt = c.actuator.torque_constant;
    let r = Simulator::new(c).unwrap().run(20_000);
    let last = r.len() - 1;
    let t = &r.truth;

    // By hand. Motor: τ_1 = r_1 k_t u. Mass 2: τ_2 + τ_e = k_g2 θ_2 with τ_2 = k_2 (θ_1/r_2 - θ_2).
    // Mass 1: τ_1 - τ_2/r_2 = k_g1 θ_1.
    let t1 = r1 * kt * u;
    let series = k2 * kg2 / (k2 + kg2);
    let theta1 = (t1 + tau_e * k2 / ((k2 + kg2) * r2)) / (kg1 + series / (r2 * r2));
    let theta2 = (k2 * theta1 / r2 + tau_e) / (k2 + kg2);
    let tau2 = kg2 * theta2 - tau_e;
    let theta_m = r1 * (theta1 + t1 / k1);
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() <= 1e-9 * want.abs(),
            "{what}: {got:e} against {want:e}"
        );
    };
    close(t.motor_angle[last], theta_m, "θ_m");
    close(t.angles[0][last], theta1, "θ_1");
    close(t.angles[1][last], theta2, "θ_2");
    close(t.link_torques[0][last], t1, "τ_1");
    close(t.link_torques[1][last], tau2, "τ_2");
    close(t.reflected_torque[last], kt * u, "τ_ref");
    close(t.ground_torques[0][last], -kg1 * theta1, "ground 1");
    close(t.ground_torques[1][last], -kg2 * theta2, "ground 2");
    close(t.external_torques[1][last], tau_e, "τ_e");
}

#[test]
fn an_undamped_geared_grounded_chain_conserves_its_physical_energy() {
    let mut c = geared(false);
    for l in &mut c.chain.links {
        l.damping = 0.0;
    }
    for g in &mut c.chain.ground {
        g.damping = 0.0;
    }
    c.actuator.friction.viscous = 0.0;
    c.input = Signal::Constant(0.0);
    c.external.clear();
    c.engine = EngineChoice::Exact;
    let r = Simulator::new(c.clone()).unwrap().run(20_000);
    let t = &r.truth;
    let energy = |k: usize| {
        let angle = |i: usize| {
            if i == 0 {
                t.motor_angle[k]
            } else {
                t.angles[i - 1][k]
            }
        };
        let mut e = 0.5 * c.actuator.inertia * t.motor_velocity[k].powi(2);
        for i in 0..3 {
            e += 0.5 * J[i] * t.velocities[i][k].powi(2);
            e += 0.5 * K[i] * (angle(i) / RATIOS[i] - angle(i + 1)).powi(2);
            e += 0.5 * KG[i] * angle(i + 1).powi(2);
        }
        e
    };
    let e0 = energy(0);
    assert!(e0 > 1e-6);
    let worst = (0..r.len())
        .map(|k| (energy(k) - e0).abs() / e0)
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "relative energy drift {worst:e}");
}

#[test]
fn ground_and_gear_modes_are_analytic() {
    // One mass on a ground spring, detached from the motor: √(k_g / J), the motor rigid.
    let (j, kg) = (4e-4, 2.5);
    let chain = Chain {
        inertias: vec![j],
        links: vec![Link {
            stiffness: 0.0,
            damping: 0.0,
        }],
        ground: vec![Ground {
            stiffness: kg,
            damping: 0.0,
        }],
        ..Chain::default()
    };
    let mut c = SimConfig::new(chain, Signal::Constant(0.0));
    c.initial.angles = vec![0.1];
    c.engine = EngineChoice::Exact;
    let mut sim = Simulator::new(c).unwrap();
    let w = (kg / j).sqrt();
    let m = sim.modes().clone();
    assert_eq!(m.rigid_modes, 1);
    assert_eq!(m.flexible.len(), 1, "{m:?}");
    assert!(
        (m.flexible[0].natural_frequency / w - 1.0).abs() < 1e-12,
        "{m:?}"
    );
    assert!(m.flexible[0].damping_ratio.abs() < 1e-12);
    assert!((m.undamped_frequencies[0] / w - 1.0).abs() < 1e-12);
    // And the simulator rings at it.
    let r = sim.run(5000);
    for k in 0..r.len() {
        let want = 0.1 * (w * r.time[k]).cos();
        assert!((r.truth.angles[0][k] - want).abs() < 1e-10, "sample {k}");
    }

    // A geared link: ω² = k (r² J_m + J_1) / (r² J_m J_1).
    let (jm, j1, k, ratio) = (2.09e-5, 5e-4, 1.5, 5.0);
    let chain = Chain {
        gear_ratios: vec![ratio],
        ..Chain::uniform(vec![j1], k, 0.0)
    };
    let m = flexsense_sim::modal_analysis(jm, &chain);
    let r2 = ratio * ratio;
    let w = (k * (r2 * jm + j1) / (r2 * jm * j1)).sqrt();
    assert_eq!(m.rigid_modes, 1);
    assert!(
        (m.flexible[0].natural_frequency / w - 1.0).abs() < 1e-12,
        "{m:?}"
    );

    // Grounded and connected: no rigid mode; the damped and undamped analyses agree.
    let m = flexsense_sim::modal_analysis(2.09e-5, &geared(false).chain);
    assert_eq!(m.rigid_modes, 0, "{m:?}");
    assert_eq!(m.flexible.len() + m.overdamped.len() / 2, 4, "{m:?}");
    let mut undamped = geared(false).chain;
    for l in &mut undamped.links {
        l.damping = 0.0;
    }
    for g in &mut undamped.ground {
        g.damping = 0.0;
    }
    let m0 = flexsense_sim::modal_analysis(2.09e-5, &undamped);
    assert_eq!(m0.flexible.len(), 4);
    for (a, b) in m0.flexible.iter().zip(&m0.undamped_frequencies) {
        assert!((a.natural_frequency / b - 1.0).abs() < 1e-9, "{m0:?}");
    }
    // Ground damping alone leaves the chain free to turn: one zero-frequency mode.
    let mut damped_only = geared(false).chain;
    for g in &mut damped_only.ground {
        g.stiffness = 0.0;
        g.damping = 1e-3;
    }
    let m = flexsense_sim::modal_analysis(2.09e-5, &damped_only);
    assert_eq!(m.rigid_modes, 1, "{m:?}");
    assert_eq!(m.undamped_frequencies.len(), 3, "{m:?}");
}

/// Max difference (rad) of every physical angle between two records.
fn max_angle_difference(a: &Record, b: &Record) -> f64 {
    let mut worst = 0.0f64;
    for k in 0..a.len() {
        worst = worst.max((a.truth.motor_angle[k] - b.truth.motor_angle[k]).abs());
        for i in 0..a.masses() {
            worst = worst.max((a.truth.angles[i][k] - b.truth.angles[i][k]).abs());
        }
    }
    worst
}

#[test]
fn engines_agree_on_a_geared_grounded_chain() {
    // Linear: exact, RK4 (automatic substeps) and exponential, as engines_agree requires of
    // exact and RK4 (1e-8 rad).
    let run = |c: SimConfig, e: EngineChoice| {
        let mut s = Simulator::new(with_engine(c, e)).unwrap();
        (s.run(20_000), s.engine_kind())
    };
    let (exact, kind) = run(geared(false), EngineChoice::Exact);
    assert_eq!(kind, EngineKind::Exact);
    let (rk, _) = run(geared(false), EngineChoice::Substepped);
    let (ex, _) = run(geared(false), EngineChoice::Exponential);
    let d_rk = max_angle_difference(&exact, &rk);
    let d_ex = max_angle_difference(&exact, &ex);
    println!("linear: exact vs RK4 {d_rk:e}, exact vs exponential {d_ex:e} rad");
    assert!(d_rk < 1e-8, "{d_rk:e}");
    assert!(d_ex < 1e-10, "{d_ex:e}");

    // Nonlinear actuator (the paper's ripple and Coulomb friction) with a stop: exponential
    // against RK4 at 16 substeps, as the existing exponential tests (1e-8 rad).
    let mut c = geared(false);
    let paper = paper_nonlinear(input());
    c.actuator = paper.actuator;
    let mut rk = with_engine(c.clone(), EngineChoice::Substepped);
    rk.timing.substeps = Substeps::Fixed(16);
    let rk = Simulator::new(rk).unwrap().run(20_000);
    let mut e = Simulator::new(with_engine(c, EngineChoice::Exponential)).unwrap();
    let kind = e.engine_kind();
    let d = max_angle_difference(&e.run(20_000), &rk);
    println!("nonlinear: {kind:?}, exponential vs RK4 x16 {d:e} rad");
    assert!(d < 1e-8, "{d:e}");
}

fn refuse(c: SimConfig) -> SimError {
    match Simulator::new(c) {
        Ok(_) => panic!("configuration accepted"),
        Err(e) => e,
    }
}

fn assert_refused(c: SimConfig, field: &str, part: &str) {
    let e = refuse(c);
    let msg = e.to_string();
    assert_eq!(e.field(), field, "{msg}");
    assert!(msg.starts_with(field), "{msg}");
    assert!(msg.contains(part), "`{msg}` lacks `{part}`");
}

#[test]
fn rapier_refuses_gears_and_ground_naming_the_field() {
    let rapier = EngineChoice::Rapier(Default::default());
    let mut c = with_engine(geared(false), rapier);
    c.chain.ground.clear();
    assert_refused(c, "chain.gear_ratios", "ungeared chains only");
    let mut c = with_engine(geared(false), rapier);
    c.chain.gear_ratios.clear();
    assert_refused(c, "chain.ground", "to ground");
    // Ratios of exactly 1 and zero ground terms are the plain chain: accepted.
    let mut c = with_engine(geared(false), rapier);
    c.chain.gear_ratios = vec![1.0; 3];
    c.chain.ground = vec![Ground::default(); 3];
    c.external.clear();
    if cfg!(feature = "rapier") {
        assert!(Simulator::new(c).is_ok());
    }
}

#[test]
fn bad_gear_and_ground_fields_are_refused_naming_the_field() {
    let mut c = geared(false);
    c.chain.gear_ratios = vec![2.0, 0.0, 1.0];
    assert_refused(c, "chain.gear_ratios[1]", "> 0");
    let mut c = geared(false);
    c.chain.gear_ratios = vec![2.0, -1.0, 1.0];
    assert_refused(c, "chain.gear_ratios[1]", "> 0");
    let mut c = geared(false);
    c.chain.gear_ratios = vec![f64::NAN, 1.0, 1.0];
    assert_refused(c, "chain.gear_ratios[0]", "finite");
    let mut c = geared(false);
    c.chain.gear_ratios = vec![2.0];
    assert_refused(c, "chain.gear_ratios", "expected 3 entries, got 1");
    let mut c = geared(false);
    c.chain.gear_ratios = vec![1e160, 1e160, 1.0];
    assert_refused(c, "chain.gear_ratios[0]", "not representable");
    let mut c = geared(false);
    c.chain.ground.pop();
    assert_refused(c, "chain.ground", "expected 3 entries, got 2");
    let mut c = geared(false);
    c.chain.ground[2].stiffness = -1.0;
    assert_refused(c, "chain.ground[2].stiffness", ">= 0");
    let mut c = geared(false);
    c.chain.ground[0].damping = f64::INFINITY;
    assert_refused(c, "chain.ground[0].damping", "finite");
    // A ground spring too stiff for any sample period: the rate bound names the spring,
    // and its mass in the message.
    let mut c = geared(false);
    c.chain.ground[0].stiffness = 1e20;
    assert_refused(c, "chain.ground[0].stiffness", "chain.inertias[0] = ");
}

#[test]
fn a_torque_input_moves_the_plant_as_the_equivalent_current() {
    // The paper's nonlinear actuator (ripple, Coulomb) on Table I, RK4.
    let a = 0.01;
    let mut torque = paper_nonlinear(Signal::Sine(Sine::new(a, 20.0)));
    torque.actuator.input = ActuatorInput::Torque;
    let kt = torque.actuator.torque_constant;
    let mut current = paper_nonlinear(Signal::Sine(Sine::new(a / kt, 20.0)));
    current.actuator.input = ActuatorInput::Current;
    let rt = Simulator::new(torque).unwrap().run(20_000);
    let rc = Simulator::new(current).unwrap().run(20_000);
    let d = max_angle_difference(&rt, &rc);
    let scale = rc.truth.angles[2]
        .iter()
        .map(|x| x.abs())
        .fold(0.0, f64::max);
    assert!(scale > 1e-3);
    assert!(d < 1e-10 * scale, "{d:e} rad of {scale:e}");
    // The drive reads the torque, N·m: k_t times the current reading.
    assert!(rel(&rt.measured.current, &rc.measured.current, kt) < 1e-14);
    assert!(rel(&rt.truth.motor_torque, &rc.truth.motor_torque, 1.0) < 1e-12);
}
