//! End-to-end: rigid-motion estimate and stiffness/damping identification
//! (docs/DESIGN.md §3 steps 4-5) on the Table I chain (`B = 8.433e-4`) under a current
//! with lines at 1, 1.5 and 2 rad/s, ZVD-shaped at every mode (no energy at the
//! resonances), with the actuator model identified on the unloaded actuator.
//!
//! Pins:
//! - self-check: the same fit fed the true `Q[τ_ref]` and the true `Q[θ_c]`
//!   returns `k` within 0.1 % (what is lost beyond that is the observers' error);
//! - corrected mode: `k` within 1 % of the truth;
//! - paper mode (the printed eq. 30): `k'` within 3 % of `k / C`, the
//!   documented centroid bias (`C ≈ 1.614`).
//!
//! `B` is barely observable in the rigid band; its estimate and standard error
//! are printed, not pinned.

mod common;

use common::plant::*;
use flexsense_estimators::actuator_identification::Anchor;
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_estimators::stiffness_identification::{
    Mode, RigidRecord, StiffnessIdentification, compliance_factor,
};
use flexsense_sim::Chain;

#[test]
fn stiffness_from_a_rigid_excitation_paper_and_corrected() {
    let report = identify_actuator(1.0, Anchor::TorqueConstant(0.0406));
    let rec = run(
        config(Chain::paper_table1(DAMPING), rigid_input(), 1.0),
        20.0,
    );
    let meas = measured(&rec);
    let cfg = observer(100.0);
    let mut obs = ReflectedTorqueObserver::new(cfg, &report).unwrap();
    let record = RigidRecord::from_measurements(&mut obs, &meas);
    let j = inertias();
    let c = compliance_factor(&j, &[1.0; 3]).unwrap();
    let settle = 0.5;
    let mut ident = StiffnessIdentification::new(j.clone(), DT);
    ident.settle_time = settle;

    // Deflection relative to the motion, for the record.
    let cen = centroid(&rec, &rec.truth.angles);
    let defl: f64 = (0..cen.len())
        .map(|k| (rec.truth.motor_angle[k] - cen[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let motion: f64 = (0..cen.len())
        .map(|k| (cen[k] - cen[0]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!(
        "deflection θ_m - θ_c: {:.3e} of the motion (RMS)",
        defl / motion
    );

    // Self-check: true τ_ref, true centroid, same Q, same fit. The estimator's
    // record drops the first (warm-up) output, so sample j of it is t_j: feed
    // the truth from t_0 on.
    let q = obs.q();
    let truth_record = RigidRecord {
        reflected_torque: q.filter(&rec.truth.reflected_torque),
        motor_angle: q.filter(&rec.truth.motor_angle),
        motor_velocity: q.filter(&rec.truth.motor_velocity),
    };
    let cen_v = centroid(&rec, &rec.truth.velocities);
    let check = ident
        .identify_with_centroid(&truth_record, &q.filter(&cen), &q.filter(&cen_v))
        .unwrap();
    let e_check = check.stiffness / STIFFNESS - 1.0;
    println!("self-check (true τ_ref, true θ_c): {check}relative k error {e_check:+.3e}");
    assert!(e_check.abs() < 1e-3, "self-check k error {e_check}");

    let corrected = ident.identify(&record).unwrap();
    let e_k = corrected.stiffness / STIFFNESS - 1.0;
    let e_b = corrected.damping / DAMPING - 1.0;
    println!("corrected: {corrected}relative k error {e_k:+.3e}, B error {e_b:+.3e}");
    assert!(e_k.abs() < 0.01, "corrected k error {e_k}");
    // B is a thousandth of the rigid-band signal; the band limit keeps it honest.
    assert!(e_b.abs() < 0.05, "corrected B error {e_b}");

    let paper = ident.clone().mode(Mode::Paper).identify(&record).unwrap();
    let e_p = paper.stiffness / (STIFFNESS / c) - 1.0;
    println!(
        "paper: k' = {:.6} (k/C = {:.6}, k'/k = {:.4}), relative to k/C {e_p:+.3e}",
        paper.stiffness,
        STIFFNESS / c,
        paper.stiffness / STIFFNESS
    );
    assert!(e_p.abs() < 0.03, "paper-mode k' vs k/C: {e_p}");
}
