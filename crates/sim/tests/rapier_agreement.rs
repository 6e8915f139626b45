//! The rapier3d-f64 engine and the exact (ZOH) engine describe the same chain.
//!
//! Pins: on the paper's lightly damped chain (Table I, `B = 8.433e-4`, docs/DESIGN.md §4) under a
//! multisine current with lines up to the third mode, every mass angle of the rapier run
//! (applied spring torques, the default 10 rapier steps per 100 µs sample) matches the exact
//! engine with NRMSE ≤ 1 % over 5 s; the sampled truth of the rapier run satisfies the
//! equations of motion (paper eq. 2) exactly; a rerun after `reset` is bit-identical.
//! `rapier_substep_table` (ignored; run with `--ignored --nocapture`) prints the README's
//! table of agreement and cost against the substep, for both spring models.

mod common;

use common::{table1, with_engine};
use flexsense_sim::signal::{MultisineAmplitude, MultisinePhases};
use flexsense_sim::{
    EngineChoice, EngineKind, RapierSettings, RapierSprings, Record, Signal, SimConfig, Simulator,
};

fn multisine_case() -> SimConfig {
    let input = Signal::Multisine {
        amplitude: MultisineAmplitude::PerLine(0.05),
        lines: vec![2.0, 7.0, 40.0, 90.0, 150.0, 280.0, 600.0],
        phases: MultisinePhases::Schroeder,
    };
    table1(8.433e-4, 1e-4, input)
}

/// Worst NRMSE over the masses of `b` against `a`.
fn worst_nrmse(a: &Record, b: &Record) -> f64 {
    (0..a.masses())
        .map(|i| {
            let (x, y) = (&a.truth.angles[i], &b.truth.angles[i]);
            let e: f64 = x.iter().zip(y).map(|(p, q)| (p - q).powi(2)).sum();
            let r: f64 = x.iter().map(|p| p * p).sum();
            (e / r).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Worst NRMSE over the links of the twists `θ_{i-1} - θ_i` of `b` against `a`.
fn worst_twist_nrmse(a: &Record, b: &Record) -> f64 {
    let twist = |r: &Record, i: usize, k: usize| {
        let prev = if i == 0 {
            r.truth.motor_angle[k]
        } else {
            r.truth.angles[i - 1][k]
        };
        prev - r.truth.angles[i][k]
    };
    (0..a.masses())
        .map(|i| {
            let (mut e, mut r) = (0.0, 0.0);
            for k in 0..a.len() {
                let (x, y) = (twist(a, i, k), twist(b, i, k));
                e += (x - y).powi(2);
                r += x * x;
            }
            (e / r).sqrt()
        })
        .fold(0.0, f64::max)
}

fn rapier(substeps: u32, springs: RapierSprings) -> EngineChoice {
    EngineChoice::Rapier(RapierSettings {
        substeps,
        springs,
        contact: None,
    })
}

const SAMPLES: usize = 50_000; // 5 s at 10 kHz

#[test]
fn rapier_matches_exact_within_1_percent_nrmse() {
    let c = multisine_case();
    let exact = Simulator::new(with_engine(c.clone(), EngineChoice::Exact))
        .unwrap()
        .run(SAMPLES);
    let settings = RapierSettings::default();
    let mut sim = Simulator::new(with_engine(c, EngineChoice::Rapier(settings))).unwrap();
    assert_eq!(
        sim.engine_kind(),
        EngineKind::Rapier {
            substeps: 10,
            springs: RapierSprings::AppliedTorques
        }
    );
    let r = sim.run(SAMPLES);
    let worst = worst_nrmse(&exact, &r);
    assert!(worst <= 0.01, "worst mass-angle NRMSE {worst:e}");
    eprintln!("rapier (10 substeps) vs exact: worst NRMSE {worst:.3e}");
}

#[test]
fn rapier_truth_obeys_eq2_and_reset_reruns_bit_identically() {
    let c = with_engine(multisine_case(), rapier(4, RapierSprings::AppliedTorques));
    let j = c.chain.inertias.clone();
    let mut sim = Simulator::new(c).unwrap();
    let a = sim.run(2_000);
    for k in 0..a.len() {
        let sum: f64 = (0..3).map(|i| j[i] * a.truth.accelerations[i][k]).sum();
        let rhs = a.truth.reflected_torque[k];
        assert!((sum - rhs).abs() <= 1e-12 * rhs.abs().max(1e-3), "k = {k}");
    }
    sim.reset();
    let b = sim.run(2_000);
    assert_eq!(a, b);
}

#[test]
#[ignore = "prints the README table (slow): cargo test -p flexsense-sim --test rapier_agreement -- --ignored --nocapture"]
fn rapier_substep_table() {
    let c = multisine_case();
    let exact = Simulator::new(with_engine(c.clone(), EngineChoice::Exact))
        .unwrap()
        .run(SAMPLES);
    eprintln!(
        "| springs | substeps | h | worst mass-angle NRMSE | worst twist NRMSE | ns per sample |"
    );
    for springs in [RapierSprings::AppliedTorques, RapierSprings::JointMotors] {
        for s in [1u32, 2, 5, 10, 20, 100] {
            let Ok(mut sim) = Simulator::new(with_engine(c.clone(), rapier(s, springs))) else {
                eprintln!("| {springs:?} | {s} | refused |");
                continue;
            };
            let t0 = std::time::Instant::now();
            let r = sim.run(SAMPLES);
            let ns = t0.elapsed().as_nanos() as f64 / SAMPLES as f64;
            eprintln!(
                "| {springs:?} | {s} | {:.0e} s | {:.2e} | {:.2e} | {ns:.0} |",
                1e-4 / f64::from(s),
                worst_nrmse(&exact, &r),
                worst_twist_nrmse(&exact, &r)
            );
        }
    }
}
