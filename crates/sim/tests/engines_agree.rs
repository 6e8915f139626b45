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

use common::{dft, table1, with_engine};
use flexsense_sim::signal::{MultisineAmplitude, MultisinePhases, Sine, Sweep};
use flexsense_sim::{EngineChoice, EngineKind, ExternalTorque, Signal, SimConfig, Simulator};
use rustfft::num_complex::Complex;

fn compare(c: SimConfig, steps: usize) -> f64 {
    let mut exact = Simulator::new(with_engine(c.clone(), EngineChoice::Exact)).unwrap();
    let mut rk = Simulator::new(with_engine(c, EngineChoice::Substepped)).unwrap();
    assert_eq!(exact.engine_kind(), EngineKind::Exact);
    assert!(matches!(rk.engine_kind(), EngineKind::Substepped { .. }));
    let (a, b) = (exact.run(steps), rk.run(steps));
    let mut worst = 0.0f64;
    for k in 0..steps {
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
