//! Energy: conserved without damping or friction, never increasing with them.
//!
//! Pins the sign and symmetry of every spring and damper term (a wrong sign
//! or a factor of two in one link makes energy drift). The 1e-9 conservation
//! over 1e5 steps uses the exact engine (the ZOH state transition of an
//! undamped system is orthogonal in energy coordinates up to rounding); the
//! "never increases" checks run on both engines.

mod common;

use common::{energy, table1, with_engine};
use flexsense_sim::{Chain, EngineChoice, InitialState, Signal, SimConfig, Simulator, Timing};
use proptest::prelude::*;

fn deflected_table1(damping: f64) -> SimConfig {
    let mut c = table1(damping, 1e-4, Signal::Constant(0.0));
    c.initial = InitialState {
        motor_angle: 2e-3,
        motor_velocity: 0.3,
        angles: vec![1e-3, -5e-4, 0.0],
        velocities: vec![0.0, -0.1, 0.05],
        ..InitialState::default()
    };
    c
}

#[test]
fn undamped_energy_conserved_to_1e9_over_1e5_steps_exact_engine() {
    let c = with_engine(deflected_table1(0.0), EngineChoice::Exact);
    let mut sim = Simulator::new(c.clone()).unwrap();
    let r = sim.run(100_000);
    let e0 = energy(&c, &r, 0);
    let worst = (0..r.len())
        .map(|k| (energy(&c, &r, k) / e0 - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "relative energy drift {worst:e}");
}

#[test]
fn undamped_energy_drift_of_substepped_engine_is_small() {
    // RK4 is not symplectic: it dissipates slightly (|R(jωh)| < 1), never gains.
    let c = with_engine(deflected_table1(0.0), EngineChoice::Substepped);
    let mut sim = Simulator::new(c.clone()).unwrap();
    let r = sim.run(100_000);
    let e0 = energy(&c, &r, 0);
    let last = energy(&c, &r, r.len() - 1);
    assert!(
        last <= e0 * (1.0 + 1e-12) && last > e0 * (1.0 - 1e-6),
        "{e0} -> {last}"
    );
}

fn assert_never_increases(c: SimConfig, steps: usize) {
    let mut sim = Simulator::new(c.clone()).unwrap();
    let r = sim.run(steps);
    let e0 = energy(&c, &r, 0);
    for k in 1..r.len() {
        let (a, b) = (energy(&c, &r, k - 1), energy(&c, &r, k));
        assert!(
            b <= a + 1e-13 * e0,
            "energy rose at k = {k}: {a:e} -> {b:e}"
        );
    }
    assert!(
        energy(&c, &r, r.len() - 1) < 0.5 * e0,
        "damping dissipated too little"
    );
}

#[test]
fn damped_energy_never_increases_exact_engine() {
    let mut c = with_engine(deflected_table1(8.433e-4), EngineChoice::Exact);
    c.actuator.friction.viscous = 1e-5;
    assert_never_increases(c, 50_000);
}

#[test]
fn damped_energy_never_increases_substepped_engine_with_coulomb_friction() {
    let mut c = with_engine(deflected_table1(8.433e-4), EngineChoice::Substepped);
    c.actuator.friction.viscous = 1e-5;
    c.actuator.friction.coulomb = 2e-4;
    c.actuator.friction.coulomb_velocity_scale = 0.05;
    assert_never_increases(c, 50_000);
}

fn chain_strategy() -> impl Strategy<Value = (f64, Vec<f64>, Vec<f64>, Vec<f64>)> {
    // log-uniform inertias and stiffnesses: no zeros, no denormals, no huge ratios
    (1usize..6).prop_flat_map(|n| {
        (
            -5.0f64..-2.0,
            prop::collection::vec(-5.0f64..-2.0, n),
            prop::collection::vec(-1.0f64..2.0, n),
            prop::collection::vec(-1e-3f64..1e-3, n),
        )
            .prop_map(|(jm, js, ks, d)| {
                (
                    10f64.powf(jm),
                    js.iter().map(|e| 10f64.powf(*e)).collect(),
                    ks.iter().map(|e| 10f64.powf(*e)).collect(),
                    d,
                )
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Any undamped chain conserves energy (exact engine, 2e4 steps at the
    /// sample period that puts the fastest mode at ~0.3 rad per sample).
    #[test]
    fn any_undamped_chain_conserves_energy((jm, js, ks, deflections) in chain_strategy()) {
        let n = js.len();
        let chain = Chain {
            inertias: js.clone(),
            links: ks.iter().map(|&k| flexsense_sim::Link { stiffness: k, damping: 0.0 }).collect(),
            ..Chain::default()
        };
        let mut c = SimConfig::new(chain, Signal::Constant(0.0));
        c.actuator.inertia = jm;
        let rate = flexsense_sim::modal_analysis(jm, &c.chain).fastest_rate();
        c.timing = Timing { sample_period: 0.3 / rate, ..Timing::default() };
        c.engine = EngineChoice::Exact;
        let mut angles = vec![0.0; n];
        let mut acc = 0.0;
        for i in 0..n { acc -= deflections[i]; angles[i] = acc; }
        c.initial = InitialState { angles, ..InitialState::default() };
        let mut sim = Simulator::new(c.clone()).unwrap();
        let r = sim.run(20_000);
        let e0 = energy(&c, &r, 0);
        let worst = (0..r.len()).map(|k| (energy(&c, &r, k) / e0 - 1.0).abs()).fold(0.0, f64::max);
        prop_assert!(worst < 1e-9, "drift {:e}", worst);
    }
}
