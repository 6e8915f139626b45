//! End-to-end: flexible-motion observer chain and external torque (docs/DESIGN.md §3
//! steps 6-7) on the Table I chain (`B = 8.433e-4`), actuator identified on the
//! unloaded actuator, true `k` and `B` given to the chain.
//!
//! Filter bandwidths: `Q`: g = 2000 rad/s (noise-free sensors allow a wide one);
//! chain differentiator: causal filtered derivative, g_d = 600 rad/s. The
//! chain inverts the dynamics, with a gain growing like `(J ω²/k)^i`: a wider
//! g_d lets through high-frequency content whose small model errors the chain
//! amplifies (measured: at g_d = 3000 the external torque at 2 rad/s is 17 %
//! off even against the filtered truth; at 300, 0.2 %). A narrower g_d costs
//! lag: the external torque carries `Q·P^{2n}`, about `ω (1/g + 2n/g_d)`
//! = 4 % of the signal at 4 rad/s here. g_d = 600 balances the two.
//!
//! Pins:
//! - every mass's angle estimate, against the truth passed through the
//!   low-pass the observers apply (`FlexibleMotionObserver::reference_filter`),
//!   has NRMSE ≤ 1 % on a flexible excitation (NRMSE against the raw truth and
//!   of the link deflections are printed);
//! - the external torque (a sine at 2 rad/s, then 4 rad/s, on the last mass)
//!   has NRMSE ≤ 5 % against the raw truth;
//! - with `k_t` 5 % above nominal and the nominal anchor, and the chain given
//!   in the anchor's torque unit (`J/1.05, k/1.05, B/1.05`, what identification
//!   in that unit returns), the external torque scales by `1/1.05` within 0.5 %.

mod common;

use common::plant::*;
use flexsense_estimators::actuator_identification::{ActuatorReport, Anchor};
use flexsense_estimators::filters::Differentiator;
use flexsense_estimators::flexible_motion_observer::{ChainParameters, Quantity};
use flexsense_estimators::pipeline::{Pipeline, PipelineConfig};
use flexsense_sim::signal::Sine;
use flexsense_sim::{Chain, ExternalTorque, Record, Signal};

const G: f64 = 2000.0;
const G_D: f64 = 600.0;

fn pipeline(report: &ActuatorReport, scale: f64) -> Pipeline {
    let chain = ChainParameters::uniform(
        inertias().iter().map(|j| j / scale).collect(),
        STIFFNESS / scale,
        DAMPING / scale,
    );
    Pipeline::new(
        PipelineConfig {
            observer: observer(G),
            chain,
            differentiator: Differentiator::Filtered { bandwidth: G_D },
        },
        report,
    )
    .unwrap()
}

struct Run {
    angles: Vec<Vec<f64>>,
    external: Vec<f64>,
    baseline: Vec<f64>,
}

fn estimate(p: &mut Pipeline, rec: &Record) -> Run {
    let n = 3;
    let mut r = Run {
        angles: vec![Vec::new(); n],
        external: Vec::new(),
        baseline: Vec::new(),
    };
    for s in &measured(rec) {
        let e = p.step(s);
        for i in 0..n {
            r.angles[i].push(e.chain.angles[i]);
        }
        r.external.push(e.external_torque);
        r.baseline.push(e.rigid_baseline);
    }
    r
}

#[test]
fn every_mass_angle_within_one_percent_of_the_reference_filtered_truth() {
    let report = identify_actuator(1.0, Anchor::TorqueConstant(0.0406));
    let rec = run(
        config(Chain::paper_table1(DAMPING), flexible_input(), 1.0),
        8.0,
    );
    let mut p = pipeline(&report, 1.0);
    let est = estimate(&mut p, &rec);
    let q = p.reflected_torque_observer().q();
    let from = (1.0 / DT) as usize;
    let mut prev_est: Vec<f64> = Vec::new();
    let mut prev_truth: Vec<f64> = rec.truth.motor_angle.clone();
    for i in 0..3 {
        let f = p
            .chain_observer()
            .reference_filter(&q, Quantity::Angle(i + 1));
        let truth_f = f.filter(&rec.truth.angles[i]);
        let e_f = nrmse(&est.angles[i], &truth_f, 1, from);
        let e_raw = nrmse(&est.angles[i], &rec.truth.angles[i], 1, from);
        let e_dt = nrmse_detrended(&est.angles[i], &truth_f, 1, from);
        // Deflection of link i+1 (θ_i - θ_{i+1}), against the filtered truth.
        let prev_f = if i == 0 {
            q.filter(&prev_truth)
        } else {
            p.chain_observer()
                .reference_filter(&q, Quantity::Angle(i))
                .filter(&prev_truth)
        };
        let d_truth: Vec<f64> = (0..truth_f.len()).map(|k| prev_f[k] - truth_f[k]).collect();
        let d_est: Vec<f64> = if i == 0 {
            // θ̂_0 = Q[θ_m] aligned: the estimate is Q of the measured angle.
            let qm = q.filter(&rec.measured.angle);
            (0..est.angles[0].len())
                .map(|k| {
                    if k == 0 {
                        0.0
                    } else {
                        qm[k - 1] - est.angles[0][k]
                    }
                })
                .collect()
        } else {
            (0..est.angles[i].len())
                .map(|k| prev_est[k] - est.angles[i][k])
                .collect()
        };
        println!(
            "mass {}: angle NRMSE vs filtered truth {e_f:.3e} (detrended {e_dt:.3e}), vs raw truth {e_raw:.3e}",
            i + 1
        );
        if i == 0 {
            // Stage i > 1 takes P²θ̂_{i-1}, so only link 1's deflection compares simply.
            let e_defl = nrmse(&d_est, &d_truth, 1, from);
            println!("link 1 deflection NRMSE vs filtered truth {e_defl:.3e}");
        }
        assert!(e_f <= 0.01, "mass {} angle NRMSE {e_f}", i + 1);
        prev_est = est.angles[i].clone();
        prev_truth = rec.truth.angles[i].clone();
    }
}

fn external_run(frequency: f64, kt_scale: f64) -> Record {
    let mut c = config(
        Chain::paper_table1(DAMPING),
        Signal::Shaped {
            signal: Box::new(Signal::Sine(Sine::new(0.1, 1.3))),
            shapers: shapers(),
        },
        kt_scale,
    );
    c.external.push(ExternalTorque::Signal {
        mass: 3,
        signal: Signal::Shaped {
            signal: Box::new(Signal::Sine(Sine::new(0.02, frequency))),
            shapers: shapers(),
        },
    });
    run(c, 10.0)
}

#[test]
fn external_torque_at_2_and_4_rad_per_s_within_five_percent_of_the_raw_truth() {
    let report = identify_actuator(1.0, Anchor::TorqueConstant(0.0406));
    let from = (2.0 / DT) as usize;
    for w in [2.0, 4.0] {
        let rec = external_run(w, 1.0);
        let mut p = pipeline(&report, 1.0);
        let est = estimate(&mut p, &rec);
        let truth = &rec.truth.external_torques[2];
        let f = p
            .chain_observer()
            .reference_filter(&p.reflected_torque_observer().q(), Quantity::ExternalTorque);
        let e_raw = nrmse(&est.external, truth, 1, from);
        let e_f = nrmse(&est.external, &f.filter(truth), 1, from);
        let e_base = nrmse(&est.baseline, truth, 1, from);
        println!(
            "external torque at {w} rad/s: NRMSE vs raw truth {e_raw:.3e}, vs reference-filtered truth {e_f:.3e}; rigid baseline vs raw {e_base:.3e}"
        );
        assert!(e_raw <= 0.05, "{w} rad/s: NRMSE {e_raw}");
    }
}

fn gain(est: &[f64], truth: &[f64], from: usize) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for k in from..truth.len() - 1 {
        num += est[k + 1] * truth[k];
        den += truth[k] * truth[k];
    }
    num / den
}

#[test]
fn torque_constant_five_percent_high_scales_the_external_torque_by_one_over_1_05() {
    let s = 1.05;
    let report = identify_actuator(s, Anchor::NominalTorqueConstant);
    let from = (2.0 / DT) as usize;
    let rec = external_run(2.0, s);
    let truth = &rec.truth.external_torques[2];
    let mut p = pipeline(&report, s);
    let est = estimate(&mut p, &rec);
    let f = p
        .chain_observer()
        .reference_filter(&p.reflected_torque_observer().q(), Quantity::ExternalTorque);
    let g = gain(&est.external, &f.filter(truth), from);
    // The same anchored τ̂_ref with the chain in SI units mixes two torque scales.
    let mut mixed = pipeline(&report, 1.0);
    let g_mixed = gain(&estimate(&mut mixed, &rec).external, &f.filter(truth), from);
    println!(
        "k_t = 1.05 k_to, nominal anchor: external-torque gain {g:.5} (1/1.05 = {:.5}, deviation {:+.2e}); with SI chain parameters {g_mixed:.5}",
        1.0 / s,
        g * s - 1.0
    );
    assert!((g * s - 1.0).abs() < 0.005, "gain {g}");
}
