//! Torque ripple and cogging appear in the motor torque at their configured
//! orders and amplitudes.
//!
//! At constant current and slow constant speed (a heavy rotor whose viscous
//! friction balances the mean torque), the motor torque's DFT over whole
//! revolutions has, at each configured harmonic, the configured cosine and
//! sine coefficients within 1 % (pins the electrical angle `p θ_m`, the
//! scaling by `k_t i` and the sign of the sine terms). Engine: substepped
//! (the actuator is nonlinear).

use flexsense_sim::{
    Chain, EngineKind, Harmonic, InitialState, Signal, SimConfig, Simulator, Timing,
};

#[test]
fn ripple_and_cogging_harmonics_at_configured_amplitudes() {
    let (kt, i, w0, p) = (0.0406, 2.0, std::f64::consts::TAU, 4u32);
    let ripple = vec![
        Harmonic {
            order: 6,
            cos: 0.02,
            sin: 0.01,
        },
        Harmonic {
            order: 12,
            cos: -0.004,
            sin: 0.006,
        },
    ];
    let cogging = vec![Harmonic {
        order: 18,
        cos: 1e-3,
        sin: -5e-4,
    }];
    let mut c = SimConfig::new(Chain::default(), Signal::Constant(i));
    c.actuator.inertia = 1.0;
    c.actuator.torque_constant = kt;
    c.actuator.pole_pairs = p;
    c.actuator.ripple = ripple.clone();
    c.actuator.cogging = cogging.clone();
    c.actuator.friction.viscous = kt * i / w0;
    c.initial = InitialState {
        motor_velocity: w0,
        ..InitialState::default()
    };
    let dt = 1e-3;
    c.timing = Timing {
        sample_period: dt,
        ..Timing::default()
    };
    let mut sim = Simulator::new(c).unwrap();
    assert!(matches!(sim.engine_kind(), EngineKind::Exponential { .. }));
    let revolutions = 10;
    let n = (revolutions as f64 / dt).round() as usize; // 1 rev/s
    let r = sim.run(n);

    // Fourier coefficients at mechanical order `order`: x = a cos + b sin.
    let coeffs = |x: &[f64], order: f64| {
        let (mut a, mut b) = (0.0, 0.0);
        for (k, v) in x.iter().enumerate() {
            let ph = order * w0 * k as f64 * dt;
            a += v * ph.cos();
            b += v * ph.sin();
        }
        (2.0 * a / n as f64, 2.0 * b / n as f64)
    };
    let check = |x: &[f64], order: f64, want: (f64, f64), what: &str| {
        let got = coeffs(x, order);
        let tol = 0.01 * want.0.hypot(want.1);
        assert!(
            (got.0 - want.0).abs() < tol && (got.1 - want.1).abs() < tol,
            "{what} order {order}: got {got:?}, want {want:?}"
        );
    };
    for h in &ripple {
        let order = f64::from(h.order * p);
        let want = (kt * i * h.cos, kt * i * h.sin);
        check(&r.truth.motor_torque, order, want, "motor torque (ripple)");
        check(&r.truth.actuator.ripple, order, want, "ripple part");
    }
    for h in &cogging {
        let order = f64::from(h.order);
        check(
            &r.truth.motor_torque,
            order,
            (h.cos, h.sin),
            "motor torque (cogging)",
        );
        check(
            &r.truth.actuator.cogging,
            order,
            (h.cos, h.sin),
            "cogging part",
        );
    }
    // Nothing at an order that was not configured.
    let (a, b) = coeffs(&r.truth.motor_torque, 20.0);
    assert!(a.hypot(b) < 1e-3 * kt * i * 0.02);
    // And the speed stayed constant, so the test measured what it meant to.
    let vmax = r
        .truth
        .motor_velocity
        .iter()
        .fold(0.0f64, |m, v| m.max((v - w0).abs()));
    assert!(vmax < 1e-3 * w0);
}
