//! End-to-end: the reflected torque observer (docs/DESIGN.md §3 step 3) on the Table I
//! chain under a flexible excitation, with the actuator model identified on the
//! unloaded actuator (anchor: true mean torque constant).
//!
//! Pins: NRMSE of `τ̂_ref` against the true `τ_ref` passed through the same `Q`
//! (aligned: the estimate of sample `k+1` refers to `t_k`) is at most 1 %. The
//! plain DOB (no parameter-variation model) is printed for contrast.

mod common;

use common::plant::*;
use flexsense_estimators::actuator_identification::{ActuatorReport, Anchor};
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_sim::Chain;

#[test]
fn reflected_torque_nrmse_against_filtered_truth_is_below_one_percent() {
    let report = identify_actuator(1.0, Anchor::TorqueConstant(0.0406));
    let rec = run(
        config(Chain::paper_table1(DAMPING), flexible_input(), 1.0),
        8.0,
    );
    let meas = measured(&rec);
    let cfg = observer(100.0);
    let mut obs = ReflectedTorqueObserver::new(cfg, &report).unwrap();
    let mut dob = ReflectedTorqueObserver::new(cfg, &ActuatorReport::nominal(cfg)).unwrap();
    let (mut est, mut plain) = (Vec::new(), Vec::new());
    for s in &meas {
        est.push(obs.step(s).reflected_torque);
        plain.push(dob.step(s).reflected_torque);
    }
    let truth = obs.q().filter(&rec.truth.reflected_torque);
    let from = (1.0 / DT) as usize;
    let e = nrmse(&est, &truth, 1, from);
    let e_dob = nrmse(&plain, &truth, 1, from);
    let e_raw = nrmse(&est, &rec.truth.reflected_torque, 1, from);
    println!(
        "τ̂_ref NRMSE vs Q[τ_ref]: {e:.3e}; vs raw τ_ref: {e_raw:.3e}; plain DOB vs Q[τ_ref]: {e_dob:.3e}"
    );
    assert!(e <= 0.01, "NRMSE {e}");
}
