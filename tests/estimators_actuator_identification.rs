//! End-to-end: actuator parameter-variation identification (docs/DESIGN.md §3 step 2)
//! on a simulated record of the unloaded actuator (inertia +15 %, 6th and 12th
//! electrical ripple, viscous + Coulomb friction, noise-free sensors, 10 kHz).
//!
//! Pins: with the scale anchored on the true mean torque constant, the inertia
//! mismatch and every ripple coefficient come back within 2 % (measured values
//! are printed); the paper's basis with a free torque-constant error is refused
//! as rank-deficient, naming the dependent columns.

mod common;

use common::plant::*;
use flexsense_estimators::EstimatorError;
use flexsense_estimators::actuator_identification::{ActuatorIdentification, Anchor, Regressor};
use flexsense_sim::Chain;

#[test]
fn recovers_inertia_mismatch_and_ripple_within_two_percent() {
    let kt = 0.0406;
    let rep = identify_actuator(1.0, Anchor::TorqueConstant(kt));
    println!("{rep}");
    let j_mo = 2.09e-5;
    let dj_true = (INERTIA_RATIO - 1.0) * j_mo;
    let (dj, dj_se) = rep.coefficient(Regressor::InertiaMismatch).unwrap();
    let e_dj = (dj - dj_true) / dj_true;
    println!("ΔJ = {dj:.6e} ± {dj_se:.1e} (true {dj_true:.6e}), relative error {e_dj:.2e}");
    assert!(e_dj.abs() < 0.02, "inertia mismatch error {e_dj}");
    for &(h, a, b) in &RIPPLE {
        let (ea, eb) = rep.ripple(h).unwrap();
        let (ra, rb) = ((ea - a) / a, (eb - b) / b);
        let amp = (a * a + b * b).sqrt();
        let ramp = ((ea * ea + eb * eb).sqrt() - amp) / amp;
        println!(
            "ripple h={h}: a {ea:.6e} ({ra:+.2e}), b {eb:.6e} ({rb:+.2e}), amplitude {ramp:+.2e}"
        );
        assert!(
            ra.abs() < 0.02 && rb.abs() < 0.02,
            "ripple h={h}: {ra} {rb}"
        );
    }
    let (bm, _) = rep.coefficient(Regressor::ViscousFriction).unwrap();
    let (tc, _) = rep
        .coefficient(Regressor::CoulombFriction {
            velocity_scale: COULOMB.1,
        })
        .unwrap();
    println!(
        "viscous {bm:.4e} (true {VISCOUS:.4e}), Coulomb {tc:.4e} (true {:.4e})",
        COULOMB.0
    );
    assert!(rep.fit.rank == rep.fit.names.len());
}

#[test]
fn paper_basis_with_free_torque_constant_is_refused() {
    let rec = run(config(Chain::default(), unloaded_input(), 1.0), 2.0);
    let err = ActuatorIdentification::new(observer(100.0), basis())
        .anchor(Anchor::None)
        .identify(&measured(&rec))
        .unwrap_err();
    println!("{err}");
    match err {
        EstimatorError::RankDeficient { dependent, .. } => {
            assert!(dependent.contains(&Regressor::TorqueConstantError.name()));
            assert!(dependent.contains(&Regressor::InertiaMismatch.name()));
        }
        e => panic!("expected RankDeficient, got {e}"),
    }
}
