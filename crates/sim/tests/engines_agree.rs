//! The exact (ZOH) engine, the substepped RK4 engine and an independent
//! frequency-response computation describe the same plant.
//!
//! Pins: both engines hold the inputs the same way and integrate the same
//! equations (1e-8 rad on a linear case, with and without current loop); a
//! chirp's response through Table I's chain matches the driving-point
//! impedance recursion of docs/DESIGN.md §3 at every frequency the chirp sweeps
//! (a wrong stiffness, damping or inertia anywhere shows up as a shifted
//! resonance or anti-resonance).

mod common;

use common::{dft, paper_nonlinear, table1, with_engine};
use flexsense_sim::signal::{MultisineAmplitude, MultisinePhases, Sine, Sweep};
use flexsense_sim::{
    EngineChoice, EngineKind, ExternalTorque, Harmonic, Signal, SimConfig, Simulator, Substeps,
};
use rustfft::num_complex::Complex;

fn compare(c: SimConfig, steps: usize) -> f64 {
    let mut exact = Simulator::new(with_engine(c.clone(), EngineChoice::Exact)).unwrap();
    let mut rk = Simulator::new(with_engine(c, EngineChoice::Substepped)).unwrap();
    assert_eq!(exact.engine_kind(), EngineKind::Exact);
    assert!(matches!(rk.engine_kind(), EngineKind::Substepped { .. }));
    max_angle_difference(&exact.run(steps), &rk.run(steps))
}

/// Largest difference (rad) of the motor's or any mass's angle between two records.
fn max_angle_difference(a: &flexsense_sim::Record, b: &flexsense_sim::Record) -> f64 {
    let mut worst = 0.0f64;
    for k in 0..a.len().min(b.len()) {
        worst = worst.max((a.truth.motor_angle[k] - b.truth.motor_angle[k]).abs());
        for i in 0..a.masses() {
            worst = worst.max((a.truth.angles[i][k] - b.truth.angles[i][k]).abs());
        }
    }
    worst
}

fn multisine_case() -> SimConfig {
    let input = Signal::Multisine {
        amplitude: MultisineAmplitude::PerLine(0.05),
        lines: vec![2.0, 7.0, 40.0, 90.0, 150.0, 280.0, 600.0],
        phases: MultisinePhases::Schroeder,
    };
    let mut c = table1(8.433e-4, 1e-4, input);
    c.external.push(ExternalTorque::Signal {
        mass: 3,
        signal: Signal::Sine(Sine::new(0.01, 4.0)),
    });
    c.actuator.friction.viscous = 1e-5;
    c
}

#[test]
fn exact_and_substepped_agree_to_1e8_rad() {
    let worst = compare(multisine_case(), 20_000);
    assert!(worst < 1e-8, "max angle difference {worst:e} rad");
}

#[test]
fn exact_and_substepped_agree_with_current_loop() {
    let mut c = multisine_case();
    c.actuator.current_loop_bandwidth = Some(2000.0);
    let worst = compare(c, 20_000);
    assert!(worst < 1e-8, "max angle difference {worst:e} rad");
}

/// `τ_ref / i` of a chain by the impedance recursion, continuous time.
fn reflected_torque_response(c: &SimConfig, w: f64) -> Complex<f64> {
    let n = c.chain.len();
    let mut z = Complex::new(0.0, 0.0); // impedance seen beyond the last mass
    for i in (0..n).rev() {
        let zm = Complex::new(-c.chain.inertias[i] * w * w, 0.0) + z;
        let l = c.chain.links[i];
        let kk = Complex::new(l.stiffness, w * l.damping);
        z = zm * kk / (kk + zm);
    }
    let motor = Complex::new(-c.actuator.inertia * w * w, 0.0);
    z * c.actuator.torque_constant / (motor + z)
}

#[test]
fn chirp_response_matches_impedance_frequency_response() {
    let dt = 1e-4;
    let input = Signal::Chirp {
        amplitude: 0.1,
        start_frequency: 5.0,
        end_frequency: 400.0,
        duration: 20.0,
        sweep: Sweep::Linear,
    };
    let c = table1(8.433e-4, dt, input);
    let mut sim = Simulator::new(c.clone()).unwrap();
    assert_eq!(sim.engine_kind(), EngineKind::Exact);
    let n = 1 << 19; // 52 s: the response has decayed to ~1e-12 by the end
    let r = sim.run(n);
    let u = dft(&r.truth.current_command);
    let y = dft(&r.truth.reflected_torque);
    let umax = u[..n / 2].iter().map(|x| x.norm()).fold(0.0, f64::max);
    let mut checked = 0;
    let mut worst = 0.0f64;
    for m in 1..n / 2 {
        let w = std::f64::consts::TAU * m as f64 / (n as f64 * dt);
        if !(10.0..=390.0).contains(&w) || u[m].norm() < 0.05 * umax {
            continue;
        }
        // Zero-order hold of the input: (1 - e^{-jωT}) / (jωT).
        let zoh =
            (Complex::new(1.0, 0.0) - Complex::new(0.0, -w * dt).exp()) / Complex::new(0.0, w * dt);
        let h = reflected_torque_response(&c, w) * zoh;
        let err = ((y[m] / u[m]) - h).norm() / h.norm();
        worst = worst.max(err);
        checked += 1;
    }
    assert!(checked > 1000, "only {checked} lines checked");
    assert!(worst < 2e-3, "worst relative FRF error {worst:e}");
}

/// Max angle difference (rad) over `steps` samples between the exponential engine
/// (automatic substeps) and RK4 at `rk_substeps` substeps per sample.
fn exponential_vs_rk4(c: SimConfig, steps: usize, rk_substeps: u32) -> (f64, EngineKind) {
    let mut e = Simulator::new(with_engine(c.clone(), EngineChoice::Exponential)).unwrap();
    let mut rk = with_engine(c, EngineChoice::Substepped);
    rk.timing.substeps = Substeps::Fixed(rk_substeps);
    let mut rk = Simulator::new(rk).unwrap();
    let kind = e.engine_kind();
    (max_angle_difference(&e.run(steps), &rk.run(steps)), kind)
}

/// The identification phase's sum of sines (0.7-83 rad/s) and a main-run-like command.
fn paper_inputs() -> [(&'static str, Signal); 2] {
    let lines = |v: &[(f64, f64)]| {
        Signal::Sum(
            v.iter()
                .map(|&(a, w)| Signal::Sine(Sine::new(a, w)))
                .collect(),
        )
    };
    [
        (
            "actuator identification",
            lines(&[(0.03, 0.7), (0.08, 13.0), (0.05, 37.0), (0.04, 83.0)]),
        ),
        ("main run", lines(&[(0.3, 2.0), (0.05, 4.0), (0.02, 30.0)])),
    ]
}

#[test]
fn exponential_engine_agrees_with_fine_rk4_on_the_paper_plant() {
    for (name, input) in paper_inputs() {
        let mut c = paper_nonlinear(input);
        c.external.push(ExternalTorque::Signal {
            mass: 3,
            signal: Signal::Sine(Sine::new(0.02, 2.0)),
        });
        let (worst, kind) = exponential_vs_rk4(c, 50_000, 16);
        println!("{name}: {kind:?}, max |Δθ| = {worst:e} rad");
        assert_eq!(kind, EngineKind::Exponential { substeps: 1 });
        assert!(worst < 1e-8, "{name}: max angle difference {worst:e} rad");
    }
}

/// A harsher actuator than the paper's (the `step` benchmark's): cogging of order 24,
/// Coulomb friction 20x the paper's, a current loop; a Schroeder multisine up to 600 rad/s.
fn harsh(current_loop: bool) -> SimConfig {
    let mut c = multisine_case();
    c.actuator.ripple = vec![Harmonic {
        order: 6,
        cos: 0.02,
        sin: 0.01,
    }];
    c.actuator.cogging = vec![Harmonic {
        order: 24,
        cos: 1e-3,
        sin: 0.0,
    }];
    c.actuator.friction.coulomb = 2e-3;
    c.actuator.friction.coulomb_velocity_scale = 0.1;
    if current_loop {
        c.actuator.current_loop_bandwidth = Some(2000.0);
    }
    c
}

#[test]
fn exponential_engine_agrees_with_fine_rk4_on_a_harsh_actuator() {
    for current_loop in [false, true] {
        let (worst, kind) = exponential_vs_rk4(harsh(current_loop), 20_000, 16);
        println!("current loop {current_loop}: {kind:?}, max |Δθ| = {worst:e} rad");
        // L = τ_c/ω_s/J_m ≈ 957 1/s: L dt = 0.096, one base substep (more near zero speed).
        assert_eq!(kind, EngineKind::Exponential { substeps: 1 });
        assert!(worst < 1e-8, "current loop {current_loop}: {worst:e} rad");
    }
}

/// The exponential engine's largest motor error over `steps` samples at each of
/// `substeps` (fixed), against RK4 at `reference` fixed substeps: the motor velocity's when
/// `velocity`, else the angle's. (The Taylor path's fifth order is the engine module's
/// unit test: at fixed substeps too coarse for its rules the engine takes ETDRK4.)
fn errors_at(
    c: &SimConfig,
    steps: usize,
    reference: u32,
    substeps: [u32; 3],
    velocity: bool,
) -> [f64; 3] {
    let motor = |r: &flexsense_sim::Record| {
        if velocity {
            r.truth.motor_velocity.clone()
        } else {
            r.truth.motor_angle.clone()
        }
    };
    let mut r = with_engine(c.clone(), EngineChoice::Substepped);
    r.timing.substeps = Substeps::Fixed(reference);
    let reference = motor(&Simulator::new(r).unwrap().run(steps));
    substeps.map(|s| {
        let mut e = with_engine(c.clone(), EngineChoice::Exponential);
        e.timing.substeps = Substeps::Fixed(s);
        let got = motor(&Simulator::new(e).unwrap().run(steps));
        got.iter()
            .zip(&reference)
            .fold(0.0f64, |w, (a, b)| w.max((a - b).abs()))
    })
}

/// Asserts that each halving of the substep divides the error by a factor in `range`.
fn assert_halving_ratios(errors: [f64; 3], range: std::ops::Range<f64>, order: &str) {
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            range.contains(&ratio),
            "error ratio {ratio} for a halved step ({order})"
        );
    }
}

#[test]
fn exponential_engine_is_fourth_order() {
    // At 1 kHz the error is far above rounding: halving the substep divides it by ~16.
    // With the chain, 1 to 4 substeps are too long for the Taylor path: ETDRK4.
    let mut c = paper_nonlinear(Signal::Sine(Sine::new(0.3, 20.0)));
    c.timing.sample_period = 1e-3;
    let e = errors_at(&c, 5_000, 64, [1, 2, 4], false);
    println!(
        "max |Δθ_m|: {:e} (1 substep), {:e} (2), {:e} (4)",
        e[0], e[1], e[2]
    );
    assert_halving_ratios(e, 10.0..24.0, "4th order: 16");
}

#[test]
fn through_a_contact_stop_the_exponential_engine_is_no_worse_than_rk4() {
    // The tip driven into a stop (50 N·m/rad, 0.05 N·m·s/rad): the force has a kink at
    // contact, where no fixed-step method keeps its order (RK4 at 16 and 64 substeps differ
    // by 1.8e-5 rad). `Auto` keeps RK4 for stops; chosen explicitly, the exponential engine
    // stays within 2x of RK4's own error at its automatic substeps (measured: 1.0x).
    let mut c = paper_nonlinear(Signal::Constant(0.2));
    c.external
        .push(ExternalTorque::ContactStop(flexsense_sim::ContactStop {
            mass: None,
            angle: 0.2,
            side: flexsense_sim::StopSide::Positive,
            stiffness: 50.0,
            damping: 0.05,
        }));
    let steps = 20_000;
    let run = |engine, substeps| {
        let mut c = with_engine(c.clone(), engine);
        c.timing.substeps = substeps;
        let mut sim = Simulator::new(c).unwrap();
        (sim.run(steps), sim.engine_kind())
    };
    let (reference, _) = run(EngineChoice::Substepped, Substeps::Fixed(64));
    let error = |r: &flexsense_sim::Record| {
        (0..steps).fold(0.0f64, |w, k| {
            (0..3).fold(w, |w, i| {
                w.max((r.truth.angles[i][k] - reference.truth.angles[i][k]).abs())
            })
        })
    };
    let (rk, rk_kind) = run(EngineChoice::Auto, Substeps::Auto);
    let (exp, exp_kind) = run(EngineChoice::Exponential, Substeps::Auto);
    assert!(
        matches!(rk_kind, EngineKind::Substepped { .. }),
        "{rk_kind:?}"
    );
    let (e_rk, e_exp) = (error(&rk), error(&exp));
    println!("contact stop: {rk_kind:?} {e_rk:e} rad, {exp_kind:?} {e_exp:e} rad");
    assert!(e_exp < 2.0 * e_rk, "{e_exp:e} vs {e_rk:e}");
}
