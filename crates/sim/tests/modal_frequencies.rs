//! Modal analysis and simulated free vibration agree with the analytic modes.
//!
//! Pins: the 1-mass frequency `sqrt(k (J_m + J_1) / (J_m J_1))` (a factor of
//! two in the spring or a wrong inertia changes it), Table I's three modes
//! (numpy-checked), and that the simulated response's spectrum peaks at the
//! eigenvalue frequencies. Engine: exact (ZOH) unless stated.

mod common;

use common::{hann_spectrum, peaks, table1};
use flexsense_sim::{
    Chain, EngineChoice, EngineKind, InitialState, Signal, SimConfig, Simulator, Timing,
    modal_analysis,
};

fn one_mass(engine: EngineChoice) -> (f64, f64) {
    let (jm, j1, k) = (2.09e-5, 5.0e-4, 1.5);
    let mut c = SimConfig::new(Chain::uniform(vec![j1], k, 0.0), Signal::Constant(0.0));
    c.timing = Timing {
        sample_period: 1e-4,
        ..Timing::default()
    };
    c.engine = engine;
    // Deflection 1 mrad with zero total momentum and the centroid at rest.
    c.initial = InitialState {
        motor_angle: 1e-3 * j1 / (jm + j1),
        angles: vec![-1e-3 * jm / (jm + j1)],
        ..InitialState::default()
    };
    let analytic = (k * (jm + j1) / (jm * j1)).sqrt();
    let mut sim = Simulator::new(c).unwrap();
    let r = sim.run(20_000);
    // Zero crossings of the deflection, linearly interpolated.
    let d: Vec<f64> = (0..r.len())
        .map(|k| r.truth.motor_angle[k] - r.truth.angles[0][k])
        .collect();
    let mut crossings = Vec::new();
    for k in 1..d.len() {
        if d[k - 1] > 0.0 && d[k] <= 0.0 {
            crossings.push(r.time[k - 1] + d[k - 1] / (d[k - 1] - d[k]) * 1e-4);
        }
    }
    let periods = (crossings.len() - 1) as f64;
    let measured = std::f64::consts::TAU * periods / (crossings.last().unwrap() - crossings[0]);
    (analytic, measured)
}

#[test]
fn one_mass_free_vibration_at_analytic_frequency_exact_engine() {
    let (analytic, measured) = one_mass(EngineChoice::Exact);
    assert!(
        (measured / analytic - 1.0).abs() < 1e-6,
        "{measured} vs {analytic}"
    );
}

#[test]
fn one_mass_free_vibration_at_analytic_frequency_substepped_engine() {
    let (analytic, measured) = one_mass(EngineChoice::Substepped);
    assert!(
        (measured / analytic - 1.0).abs() < 1e-6,
        "{measured} vs {analytic}"
    );
}

#[test]
fn one_mass_modal_analysis_is_analytic() {
    let (jm, j1, k, b) = (2.09e-5, 5.0e-4, 1.5, 1e-3);
    let m = modal_analysis(jm, &Chain::uniform(vec![j1], k, b));
    let wn = (k * (jm + j1) / (jm * j1)).sqrt();
    let zeta = b * (jm + j1) / (jm * j1) / (2.0 * wn);
    assert_eq!(m.rigid_modes, 1);
    assert_eq!(m.flexible.len(), 1);
    assert!((m.flexible[0].natural_frequency / wn - 1.0).abs() < 1e-12);
    assert!((m.flexible[0].damping_ratio / zeta - 1.0).abs() < 1e-9);
    assert!((m.undamped_frequencies[0] / wn - 1.0).abs() < 1e-12);
}

#[test]
fn table1_modes_match_numpy() {
    let m = modal_analysis(2.09e-5, &Chain::paper_table1(8.433e-4));
    let w = m.natural_frequencies();
    for (got, want) in w.iter().zip([51.79, 93.23, 277.71]) {
        assert!((got / want - 1.0).abs() < 2e-4, "{w:?}");
    }
    assert!(m.overdamped.is_empty());
    assert!(
        m.flexible
            .iter()
            .all(|x| x.damping_ratio > 0.0 && x.damping_ratio < 0.1)
    );
}

#[test]
fn printed_damping_makes_table1_overdamped() {
    // docs/DESIGN.md §4: with B = 0.08433 every mode is real.
    let m = modal_analysis(2.09e-5, &Chain::paper_table1(0.08433));
    assert!(m.flexible.is_empty(), "{m:?}");
    assert_eq!(m.overdamped.len(), 6);
    assert!(m.overdamped.iter().all(|&s| s > 0.0));
    assert_eq!(m.undamped_frequencies.len(), 3);
}

#[test]
fn unloaded_actuator_has_only_the_rigid_mode() {
    let m = modal_analysis(2.09e-5, &Chain::default());
    assert_eq!(m.rigid_modes, 1);
    assert!(m.flexible.is_empty() && m.overdamped.is_empty());
    assert_eq!(m.fastest_rate(), 0.0);
}

#[test]
fn table1_response_spectrum_peaks_at_eigenvalue_frequencies() {
    let dt = 1e-3;
    let mut c = table1(8.433e-5, dt, Signal::Constant(0.0));
    c.initial.motor_velocity = 1.0; // an impulse on the motor excites every mode
    let mut sim = Simulator::new(c).unwrap();
    assert_eq!(sim.engine_kind(), EngineKind::Exact);
    let n = 1 << 16;
    let r = sim.run(n);
    let s = hann_spectrum(&r.truth.motor_acceleration);
    let mut found: Vec<f64> = peaks(&s)[..3]
        .iter()
        .map(|(bin, _)| bin * std::f64::consts::TAU / (n as f64 * dt))
        .collect();
    found.sort_by(f64::total_cmp);
    for (f, m) in found.iter().zip(&sim.modes().flexible) {
        assert!(
            (f / m.damped_frequency - 1.0).abs() < 5e-3,
            "{found:?} vs {:?}",
            sim.modes()
        );
    }
}
