//! End to end: a ZV-shaped current step excites Table I's first mode at least
//! 40 dB less than the unshaped step.
//!
//! The chain's damping is proportional (uniform `B/k`), so the undamped mass-
//! normalised mode shapes decouple the motion exactly; the residual vibration
//! amplitude of mode 1 is read from its modal coordinate after both inputs
//! have settled. The shaper is built from `Simulator::modes()`, so this also
//! pins the modal analysis the shaped inputs rely on. Engine: exact.

mod common;

use common::table1;
use flexsense_sim::signal::Shaper;
use flexsense_sim::{Signal, SimConfig, Simulator};
use nalgebra::{DMatrix, SymmetricEigen};

/// Residual vibration envelope of mode `j` at sample `k`.
fn modal_amplitude(c: &SimConfig, r: &flexsense_sim::Record, k: usize, j: usize, zeta: f64) -> f64 {
    let n = c.chain.len() + 1;
    let mut jv = vec![c.actuator.inertia];
    jv.extend_from_slice(&c.chain.inertias);
    let mut kmat = DMatrix::<f64>::zeros(n, n);
    for (l, link) in c.chain.links.iter().enumerate() {
        kmat[(l, l)] += link.stiffness;
        kmat[(l + 1, l + 1)] += link.stiffness;
        kmat[(l, l + 1)] -= link.stiffness;
        kmat[(l + 1, l)] -= link.stiffness;
    }
    let s = DMatrix::<f64>::from_fn(n, n, |a, b| kmat[(a, b)] / (jv[a] * jv[b]).sqrt());
    let eig = SymmetricEigen::new(s);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let idx = order[j + 1]; // skip the rigid mode
    let w = eig.eigenvalues[idx].sqrt();
    let v = eig.eigenvectors.column(idx);
    let t = &r.truth;
    let theta: Vec<f64> = std::iter::once(t.motor_angle[k])
        .chain(t.angles.iter().map(|a| a[k]))
        .collect();
    let omega: Vec<f64> = std::iter::once(t.motor_velocity[k])
        .chain(t.velocities.iter().map(|a| a[k]))
        .collect();
    // q = φᵀ M θ = vᵀ M^{1/2} θ ; modal force f = φᵀ F = v_0 k_t u / sqrt(J_m)
    let q: f64 = (0..n).map(|a| v[a] * jv[a].sqrt() * theta[a]).sum();
    let qd: f64 = (0..n).map(|a| v[a] * jv[a].sqrt() * omega[a]).sum();
    let f = v[0] / jv[0].sqrt() * c.actuator.torque_constant * t.current_command[k];
    let x = q - f / (w * w);
    let sigma = zeta * w;
    let wd = w * (1.0 - zeta * zeta).sqrt();
    x.hypot((qd + sigma * x) / wd)
}

#[test]
fn zv_shaped_step_excites_first_mode_40_db_less() {
    let step = Signal::Step {
        time: 0.01,
        before: 0.0,
        after: 0.1,
    };
    let plain = table1(8.433e-4, 1e-4, step.clone());
    let mut sim = Simulator::new(plain.clone()).unwrap();
    let m1 = sim.modes().flexible[0];
    let r_plain = sim.run(3000);
    let shaped_cfg = table1(
        8.433e-4,
        1e-4,
        Signal::Shaped {
            signal: Box::new(step),
            shapers: vec![Shaper::Zv {
                frequency: m1.natural_frequency,
                damping_ratio: m1.damping_ratio,
            }],
        },
    );
    let r_shaped = Simulator::new(shaped_cfg.clone()).unwrap().run(3000);
    let k = 2999; // 0.3 s: the shaper (0.06 s long) has finished
    let a_plain = modal_amplitude(&plain, &r_plain, k, 0, m1.damping_ratio);
    let a_shaped = modal_amplitude(&shaped_cfg, &r_shaped, k, 0, m1.damping_ratio);
    let db = 20.0 * (a_plain / a_shaped).log10();
    assert!(
        a_plain > 0.0 && db >= 40.0,
        "mode 1: {a_plain:e} -> {a_shaped:e} ({db:.1} dB)"
    );
    // The shaper targets mode 1 only: mode 2 is still excited (the measurement is modal).
    let b_shaped = modal_amplitude(
        &shaped_cfg,
        &r_shaped,
        k,
        1,
        sim.modes().flexible[1].damping_ratio,
    );
    assert!(b_shaped > 10.0 * a_shaped);
}
