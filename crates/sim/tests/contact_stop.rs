//! The contact stop is a unilateral penalty spring-damper: torque only while the
//! mass is past the stop, always pushing back, and it actually stops the mass.
//! Engine: substepped (the stop makes the plant nonlinear).

mod common;

use common::table1;
use flexsense_sim::{ContactStop, EngineKind, ExternalTorque, Signal, Simulator, StopSide};

fn run(side: StopSide) -> (flexsense_sim::Record, f64) {
    let (angle, current) = match side {
        StopSide::Positive => (0.2, 0.2),
        StopSide::Negative => (-0.2, -0.2),
    };
    let mut c = table1(8.433e-4, 1e-4, Signal::Constant(current));
    c.external.push(ExternalTorque::ContactStop(ContactStop {
        mass: None,
        angle,
        side,
        stiffness: 50.0,
        damping: 0.05,
    }));
    let mut sim = Simulator::new(c).unwrap();
    assert!(matches!(sim.engine_kind(), EngineKind::Substepped { .. }));
    (sim.run(20_000), angle)
}

#[test]
fn stop_pushes_only_while_penetrated_on_either_side() {
    for side in [StopSide::Positive, StopSide::Negative] {
        let (r, angle) = run(side);
        let s = if side == StopSide::Positive {
            1.0
        } else {
            -1.0
        };
        let tip = &r.truth.angles[2];
        let ext = &r.truth.external_torques[2];
        let mut engaged = 0;
        for k in 0..r.len() {
            let p = s * (tip[k] - angle);
            if p <= 0.0 {
                assert_eq!(ext[k], 0.0, "torque before contact at k = {k}");
            } else {
                assert!(s * ext[k] <= 0.0, "the stop pulled at k = {k}");
                engaged += 1;
            }
            // Other masses never feel it.
            assert_eq!(r.truth.external_torques[0][k], 0.0);
        }
        assert!(engaged > 1000, "{side:?}: engaged for {engaged} samples");
        // Driven into the stop with 0.2 A (8 mN·m): the penetration settles near τ/k_c.
        let last = r.len() - 1;
        let p = s * (tip[last] - angle);
        assert!(
            p > 0.0 && p < 2.0 * 0.2 * 0.0406 / 50.0,
            "{side:?}: penetration {p}"
        );
    }
}
