//! The truth stream satisfies the plant's identities sample by sample.
//!
//! Pins: paper eq. 2 `Σ J_i θ̈_i = τ_ref + Σ τ_ext,i`, the motor equation
//! `J_m θ̈_m = τ_m - τ_f - τ_ref`, Ohnishi's `τ_dis = k_to i - J_mo θ̈_m =
//! τ_ref + τ_par`, and that the reported accelerations and velocities are the
//! time derivatives of the reported velocities and angles (so the truth is
//! the integrated state, not a separately signed formula). Run on the
//! substepped engine with every nonlinear term and a contact stop, and on the
//! exact engine with signal torques.

mod common;

use common::table1;
use flexsense_sim::signal::Sine;
use flexsense_sim::{
    ContactStop, EngineChoice, EngineKind, ExternalTorque, Harmonic, Record, Signal, SimConfig,
    Simulator, StopSide,
};

fn loaded(nonlinear: bool) -> SimConfig {
    let input = Signal::SumOfSines(vec![
        Sine::new(0.5, 3.0),
        Sine::new(0.2, 60.0),
        Sine::new(0.05, 250.0),
    ]);
    let mut c = table1(8.433e-4, 1e-4, input);
    c.external.push(ExternalTorque::Signal {
        mass: 3,
        signal: Signal::Sine(Sine::new(0.02, 5.0)),
    });
    c.external.push(ExternalTorque::Signal {
        mass: 2,
        signal: Signal::Constant(-0.01),
    });
    c.actuator.inertia = 2.3e-5;
    c.actuator.torque_constant = 0.042;
    c.actuator.friction.viscous = 2e-5;
    if nonlinear {
        c.actuator.ripple = vec![Harmonic {
            order: 6,
            cos: 0.02,
            sin: 0.01,
        }];
        c.actuator.cogging = vec![Harmonic {
            order: 24,
            cos: 1e-3,
            sin: -5e-4,
        }];
        c.actuator.friction.coulomb = 3e-3;
        c.actuator.friction.coulomb_velocity_scale = 0.1;
        c.external.push(ExternalTorque::ContactStop(ContactStop {
            angle: 0.05,
            side: StopSide::Positive,
            stiffness: 20.0,
            damping: 0.02,
            ..ContactStop::default()
        }));
    }
    c
}

fn check_identities(c: &SimConfig, r: &Record) {
    let n = c.chain.len();
    let t = &r.truth;
    let mut contact_seen = false;
    for k in 0..r.len() {
        let mut lhs = 0.0;
        let mut ext = 0.0;
        let mut scale = t.reflected_torque[k].abs();
        for i in 0..n {
            lhs += c.chain.inertias[i] * t.accelerations[i][k];
            ext += t.external_torques[i][k];
            scale += (c.chain.inertias[i] * t.accelerations[i][k]).abs()
                + t.external_torques[i][k].abs();
        }
        let rhs = t.reflected_torque[k] + ext;
        assert!(
            (lhs - rhs).abs() <= 1e-9 * scale,
            "eq. 2 at k = {k}: {lhs:e} vs {rhs:e}"
        );
        let motor = c.actuator.inertia * t.motor_acceleration[k];
        let rhs_m = t.motor_torque[k] - t.actuator.friction[k] - t.reflected_torque[k];
        assert!(
            (motor - rhs_m).abs() <= 1e-9 * (t.motor_torque[k].abs() + t.reflected_torque[k].abs())
        );
        let dis =
            c.nominal.torque_constant * t.current[k] - c.nominal.inertia * t.motor_acceleration[k];
        let a = &t.actuator;
        assert!((a.total_disturbance[k] - dis).abs() <= 1e-12 * (1.0 + dis.abs()));
        let sum = t.reflected_torque[k] + a.parameter_variation[k];
        assert!(
            (a.total_disturbance[k] - sum).abs() <= 1e-9 * (dis.abs() + t.motor_torque[k].abs()),
            "k = {k}"
        );
        if t.external_torques[n - 1][k] < -0.02 {
            contact_seen = true;
        }
    }
    if c.external
        .iter()
        .any(|e| matches!(e, ExternalTorque::ContactStop(_)))
    {
        assert!(
            contact_seen,
            "the contact stop never engaged: the test does not test it"
        );
    }
}

/// Central differences of the truth agree with the reported derivatives.
fn check_derivatives(r: &Record, tol: f64) {
    let dt = r.sample_period;
    let t = &r.truth;
    for k in 1..r.len() - 1 {
        let v = (t.motor_angle[k + 1] - t.motor_angle[k - 1]) / (2.0 * dt);
        assert!(
            (v - t.motor_velocity[k]).abs() < tol * (1.0 + t.motor_velocity[k].abs()),
            "k = {k}"
        );
        for i in 0..t.angles.len() {
            let v = (t.angles[i][k + 1] - t.angles[i][k - 1]) / (2.0 * dt);
            assert!((v - t.velocities[i][k]).abs() < tol * (1.0 + t.velocities[i][k].abs()));
            let a = (t.velocities[i][k + 1] - t.velocities[i][k - 1]) / (2.0 * dt);
            let scale = t.accelerations[i]
                .iter()
                .fold(1.0f64, |m, x| m.max(x.abs()));
            assert!(
                (a - t.accelerations[i][k]).abs() < tol * scale,
                "mass {i} k = {k}: {a} vs {}",
                t.accelerations[i][k]
            );
        }
    }
}

#[test]
fn eq2_and_disturbance_identities_hold_nonlinear_exponential() {
    let mut c = loaded(true);
    c.engine = EngineChoice::Exponential;
    let mut sim = Simulator::new(c.clone()).unwrap();
    assert!(matches!(sim.engine_kind(), EngineKind::Exponential { .. }));
    let r = sim.run(30_000);
    check_identities(&c, &r);
}

#[test]
fn eq2_and_disturbance_identities_hold_nonlinear_substepped() {
    let c = loaded(true); // nonlinear: Auto picks RK4
    let mut sim = Simulator::new(c.clone()).unwrap();
    assert!(matches!(sim.engine_kind(), EngineKind::Substepped { .. }));
    let r = sim.run(30_000);
    check_identities(&c, &r);
}

#[test]
fn eq2_and_disturbance_identities_hold_linear_exact() {
    let c = loaded(false);
    let mut sim = Simulator::new(c.clone()).unwrap();
    assert_eq!(sim.engine_kind(), EngineKind::Exact);
    let r = sim.run(30_000);
    check_identities(&c, &r);
}

#[test]
fn truth_derivatives_are_consistent() {
    // Smooth input (no steps) so that central differences are O(dt²) accurate.
    let mut c = loaded(false);
    c.timing.sample_period = 2e-5;
    c.engine = EngineChoice::Exact;
    let mut sim = Simulator::new(c).unwrap();
    check_derivatives(&sim.run(20_000), 2e-3);
}
