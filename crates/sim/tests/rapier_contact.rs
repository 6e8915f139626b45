//! The rapier engine's lever-and-obstacle contact: the truth external torque is the torque
//! of the contact impulses rapier reports, and it is consistent with the chain's motion.
//!
//! Pins: over each impact (a run of samples with contact torque) the impulse of the
//! reported contact torque equals the change of the chain's total angular momentum
//! `Σ J_i ω_i` minus the impulse of the reflected torque, within 1 %; the torque only pushes
//! the lever back and acts only on the last mass; the bodies' poses follow the truth angles;
//! and the exact engine's penalty stop of matching stiffness (`RapierContact::equivalent_stop`)
//! gives a comparable motion (printed; pinned loosely, see the README for the numbers).

mod common;

use common::{table1, with_engine};
use flexsense_sim::signal::Sine;
use flexsense_sim::{
    BodyRole, EngineChoice, ExternalTorque, RapierContact, RapierSettings, Record, Signal,
    SimConfig, Simulator,
};

fn contact() -> RapierContact {
    RapierContact {
        restitution: 0.5,
        ..RapierContact::default()
    }
}

/// Table I's chain swung at 3 rad/s (rigid band) into the obstacle at 0.2 rad.
fn config() -> SimConfig {
    let c = table1(8.433e-4, 1e-4, Signal::Sine(Sine::new(0.3, 3.0)));
    with_engine(
        c,
        EngineChoice::Rapier(RapierSettings {
            contact: Some(contact()),
            ..RapierSettings::default()
        }),
    )
}

/// `(first, end)` sample ranges with a nonzero contact torque on the last mass.
fn impacts(r: &Record) -> Vec<(usize, usize)> {
    let ext = &r.truth.external_torques[r.masses() - 1];
    let mut out = Vec::new();
    let mut k = 0;
    while k < ext.len() {
        if ext[k] != 0.0 {
            let a = k;
            while k < ext.len() && ext[k] != 0.0 {
                k += 1;
            }
            out.push((a, k));
        }
        k += 1;
    }
    out
}

#[test]
fn contact_impulse_equals_momentum_change_minus_reflected_impulse() {
    let c = config();
    let j = c.chain.inertias.clone();
    let dt = c.timing.sample_period;
    let r = Simulator::new(c).unwrap().run(40_000);
    let n = r.masses();
    let hits = impacts(&r);
    assert!(hits.len() >= 4, "only {} impacts", hits.len());
    let momentum = |k: usize| (0..n).map(|i| j[i] * r.truth.velocities[i][k]).sum::<f64>();
    let mut worst = 0.0f64;
    for &(a, b) in &hits {
        if b >= r.len() {
            continue;
        }
        let contact: f64 = r.truth.external_torques[n - 1][a..b].iter().sum::<f64>() * dt;
        let reflected: f64 = (a..b)
            .map(|k| 0.5 * (r.truth.reflected_torque[k] + r.truth.reflected_torque[k + 1]) * dt)
            .sum();
        let balance = momentum(b) - momentum(a) - reflected;
        let err = (contact - balance).abs() / contact.abs();
        worst = worst.max(err);
        assert!(
            err <= 0.01,
            "impact at samples {a}..{b}: contact impulse {contact:e}, momentum balance {balance:e}"
        );
    }
    eprintln!("{} impacts, worst impulse mismatch {worst:.2e}", hits.len());
}

#[test]
fn contact_pushes_back_only_on_the_last_mass_near_the_obstacle() {
    let c = config();
    let mut sim = Simulator::new(c).unwrap();
    let mut touching = 0;
    for _ in 0..20_000 {
        let s = sim.step().clone();
        let tip = s.truth.angles[2];
        let ext = s.truth.external_torques[2];
        assert_eq!(s.truth.external_torques[0], 0.0);
        assert_eq!(s.truth.external_torques[1], 0.0);
        assert!(ext <= 0.0, "the obstacle pulled: {ext}");
        if ext < 0.0 {
            touching += 1;
            assert!(
                tip > 0.2 - 0.01,
                "torque far from the obstacle at θ3 = {tip}"
            );
            assert!(!sim.contacts().is_empty());
        }
        // The poses are those of the sample instant.
        let bodies = sim.bodies().expect("rapier has bodies");
        assert_eq!(bodies.len(), 4 + 2);
        let last = bodies.iter().find(|b| b.role == BodyRole::Mass(3)).unwrap();
        let q = last.rotation;
        let angle = 2.0 * q[2].atan2(q[3]);
        assert!((angle - tip).abs() < 1e-9, "pose {angle} vs truth {tip}");
        let lever = bodies.iter().find(|b| b.role == BodyRole::Lever).unwrap();
        let lq = lever.rotation;
        assert!((2.0 * lq[2].atan2(lq[3]) - tip).abs() < 1e-9);
    }
    assert!(touching > 100, "touching on {touching} samples");
}

#[test]
fn penalty_stop_of_matching_stiffness_gives_a_comparable_motion() {
    let c = config();
    let r = Simulator::new(c.clone()).unwrap().run(40_000);
    let mut p = c.clone();
    p.engine = EngineChoice::Auto;
    p.external.push(ExternalTorque::ContactStop(
        contact().equivalent_stop(c.chain.inertias[2]),
    ));
    let q = Simulator::new(p).unwrap().run(40_000);
    let (hr, hq) = (impacts(&r), impacts(&q));
    let impulse = |rec: &Record, (a, b): (usize, usize)| {
        rec.truth.external_torques[2][a..b].iter().sum::<f64>() * 1e-4
    };
    let first = (impulse(&r, hr[0]), impulse(&q, hq[0]));
    let tip = |rec: &Record| rec.truth.angles[2].clone();
    let (a, b) = (tip(&r), tip(&q));
    let e: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum();
    let rms: f64 = a.iter().map(|x| x * x).sum();
    let nrmse = (e / rms).sqrt();
    eprintln!(
        "impacts: rapier {}, penalty {}; first impulse rapier {:.4e}, penalty {:.4e} N·m·s; \
         first contact at samples {} / {}; tip angle NRMSE {nrmse:.3e}",
        hr.len(),
        hq.len(),
        first.0,
        first.1,
        hr[0].0,
        hq[0].0
    );
    assert!((first.0 - first.1).abs() <= 0.1 * first.1.abs());
    assert!(nrmse < 0.1);
}
