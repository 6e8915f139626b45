//! End-to-end: the Kalman estimator tuned by its innovation likelihood
//! (`kalman_tuning::tune_by_likelihood`, no truth) against the default tuning
//! and the robotics baseline (the generalized momentum observer on the rigid
//! chain, first and second order, at its stated gain rule), on the Table I
//! chain at the `lab` sensor preset, for five shapes of tip torque: a 2 rad/s
//! sine, a step, band-limited noise up to half the first mode, three
//! pulses, and three sines at 1, 3 and 5 rad/s. The actuator is identified on an unloaded record; the chain is the
//! truth (`beyond_fullband` pins its identification).
//!
//! Pinned (NRMSE of `τ̂_ext` after 2 s; each bound within 2× of the measured
//! value printed by the test): the tuned filter's and its smoother's error per
//! shape, that the filter is never worse than the default tuning by more than
//! 10 % and the smoother always better than the filter, that the filter beats
//! both momentum observers, the model family it picks, and that its
//! likelihood maximum is inside the searched range with a normalized
//! innovation squared near 1 and the truth inside its ±2σ on most samples.
//!
//! Measured (this test's output): tuned / smoothed (RTS, same tuning) / default /
//! momentum / momentum2 NRMSE: sine 0.15 / 0.12 / 1.8 / 108 / 142 % (the harmonic
//! model at the detected 2.000 rad/s), step 5.9 / 1.4 / 9.4 / 84 / 112 %,
//! band-limited noise 39 / 1.3 / 79 / 151 / 192 % (a bank at three lines near
//! 20-25 rad/s and a constant-rate term), pulses 97 / 24 / 186 / 337 / 459 %,
//! three sines 0.67 / 0.22 / 4.9 / 125 / 164 % (the bank at the detected 1.00,
//! 3.00 and 5.00 rad/s).
//! The motor input here has lines near and between the chain's modes, which
//! the rigid-chain momentum observers read as external torque.

mod common_beyond;

use common_beyond::*;
use flexsense_estimators::actuator_identification::ActuatorReport;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::fullband_identification::chain_resonances;
use flexsense_estimators::kalman::{KalmanConfig, KalmanEstimator};
use flexsense_estimators::kalman_tuning::{TorqueFamily, TuningSearch, tune_by_likelihood};
use flexsense_estimators::momentum_observer::{MomentumObserver, MomentumOrder};
use flexsense_sim::signal::Sine;
use flexsense_sim::{Chain, ExternalTorque, Signal};

const DAMPING: f64 = 8.433e-4;
const SETTLE: usize = 2000;
const SECONDS: f64 = 20.0;

fn chain() -> ChainParameters {
    table1_chain_parameters(DAMPING)
}

struct Case {
    name: &'static str,
    torque: Signal,
    /// Bound on the tuned filter's NRMSE.
    bound: f64,
    /// Bound on the smoother's NRMSE (same tuning).
    smoothed_bound: f64,
}

fn cases() -> Vec<Case> {
    let pulse = |start: f64, width: f64, amplitude: f64| Signal::Pulse {
        start,
        width,
        amplitude,
    };
    vec![
        Case {
            name: "sine 0.02 N·m, 2 rad/s",
            torque: Signal::Sine(Sine::new(0.02, 2.0)),
            bound: 0.003,           // measured 0.15 % (default tuning 1.84 %)
            smoothed_bound: 0.0024, // measured 0.12 %
        },
        Case {
            name: "step 0.02 N·m at 5 s",
            torque: Signal::Step {
                time: 5.0,
                before: 0.0,
                after: 0.02,
            },
            bound: 0.1,            // measured 5.89 % (default 9.44 %)
            smoothed_bound: 0.025, // measured 1.44 %
        },
        Case {
            name: "band-limited noise σ 0.01 N·m, 0.5-25 rad/s",
            torque: Signal::BandLimitedNoise {
                std: 0.01,
                low: 0.5,
                high: 25.0,
                seed: 5,
            },
            bound: 0.75,           // measured 39.3 % (default 79.5 %)
            smoothed_bound: 0.025, // measured 1.29 %
        },
        Case {
            name: "three pulses 50-200 ms, 0.03-0.05 N·m",
            torque: Signal::Sum(vec![
                pulse(4.0, 0.05, 0.05),
                pulse(9.0, 0.2, -0.03),
                pulse(14.0, 0.1, 0.04),
            ]),
            // Measured 96.7 % (default 186 %): barely better than no estimate, so the
            // bound is the zero estimate's 100 %.
            bound: 1.0,
            smoothed_bound: 0.4, // measured 23.9 %
        },
        Case {
            name: "three sines 0.01 N·m at 1, 3 and 5 rad/s",
            torque: Signal::Sum(vec![
                Signal::Sine(Sine::new(0.01, 1.0)),
                Signal::Sine(Sine::new(0.01, 3.0)),
                Signal::Sine(Sine::new(0.01, 5.0)),
            ]),
            bound: 0.012,          // measured 0.67 % (default 4.95 %)
            smoothed_bound: 0.004, // measured 0.22 %
        },
    ]
}

fn momentum(
    report: &ActuatorReport,
    record: &[flexsense_estimators::sample::MeasuredSample],
    order: MomentumOrder,
) -> Vec<f64> {
    let c = chain();
    let (free, _) = chain_resonances(report.rotor_inertia(), &c);
    let gain = MomentumObserver::suggested_gain(free[0], order, DT).unwrap();
    let total: f64 = c.inertias.iter().sum();
    let mut m = MomentumObserver::new(observer(100.0), report, total, gain, order).unwrap();
    // Output k refers to t_{k-1}: drop the first to align with the Kalman filter's t_k.
    let mut out: Vec<f64> = record.iter().map(|s| m.step(s)).collect();
    out.remove(0);
    out.push(*out.last().unwrap());
    out
}

#[test]
fn likelihood_tuning_and_smoothing_beat_the_default_and_the_momentum_observers_on_every_shape() {
    let report = identify_actuator();
    let config = KalmanConfig::new(chain(), DT);
    for (i, case) in cases().into_iter().enumerate() {
        let mut sim = lab_config(
            Chain::paper_table1(DAMPING),
            plant::flexible_input(),
            40 + i as u64,
        );
        sim.external.push(ExternalTorque::Signal {
            mass: 3,
            signal: case.torque.clone(),
        });
        let rec = run(sim, SECONDS);
        let m = measured(&rec);
        let truth = rec.truth.external_torques[2].clone();
        let torque = |est: Vec<f64>| nrmse(&est, &truth, 1, SETTLE);
        let mut default = KalmanEstimator::new(config.clone(), &report).unwrap();
        let e_default = torque(
            default
                .filter(&m)
                .iter()
                .map(|e| e.external_torque)
                .collect(),
        );
        let tuned = tune_by_likelihood(&config, &report, &m, &TuningSearch::new(SETTLE)).unwrap();
        let mut kf = KalmanEstimator::new(tuned.config.clone(), &report).unwrap();
        let est = kf.filter(&m);
        let e_tuned = torque(est.iter().map(|e| e.external_torque).collect());
        // The smoother on the tuned model: its torque at k is the one held over [t_k, t_{k+1}).
        let smoothed = kf.smooth(&m).unwrap();
        let e_rts = nrmse(
            &smoothed
                .iter()
                .map(|e| e.external_torque)
                .collect::<Vec<_>>(),
            &truth,
            0,
            SETTLE,
        );
        let e_m1 = torque(momentum(&report, &m, MomentumOrder::First));
        let e_m2 = torque(momentum(&report, &m, MomentumOrder::Second));
        // Coverage of the filter's own ±2σ.
        let inside = (SETTLE..truth.len() - 1)
            .filter(|&k| {
                (est[k + 1].external_torque - truth[k]).abs()
                    <= 2.0 * est[k + 1].external_torque_std
            })
            .count();
        let coverage = inside as f64 / (truth.len() - 1 - SETTLE) as f64;
        println!(
            "{}: tuned {:.2} % ({} {:.3e} {}, NIS {:.3}, ±2σ coverage {:.1} %), smoothed {:.2} %, default {:.2} %, momentum {:.2} %, momentum2 {:.2} %",
            case.name,
            100.0 * e_tuned,
            tuned.chosen.family.as_str(),
            tuned.chosen.intensity(),
            tuned.chosen.family.unit(),
            tuned.chosen.nis,
            100.0 * coverage,
            100.0 * e_rts,
            100.0 * e_default,
            100.0 * e_m1,
            100.0 * e_m2
        );
        println!("{tuned}");
        assert!(
            !tuned.at_range_edge,
            "{}: maximum at the range edge",
            case.name
        );
        // A covariance that matches the errors: NIS near 1 (measured 0.996-1.034), and the
        // truth inside ±2σ on most samples (measured 82.0 % for the sine, whose σ is a
        // little optimistic, 90.9-99.5 % for the others; 95 % for a Gaussian error).
        assert!(
            (tuned.chosen.nis - 1.0).abs() < 0.1,
            "{}: NIS {}",
            case.name,
            tuned.chosen.nis
        );
        assert!(coverage > 0.75, "{}: ±2σ coverage {coverage}", case.name);
        assert!(e_tuned <= case.bound, "{}: tuned {e_tuned}", case.name);
        assert!(
            e_rts <= case.smoothed_bound,
            "{}: smoothed {e_rts}",
            case.name
        );
        assert!(
            e_rts < e_tuned,
            "{}: smoothed {e_rts} vs filtered {e_tuned}",
            case.name
        );
        assert!(
            e_tuned <= 1.1 * e_default,
            "{}: tuned {e_tuned} vs default {e_default}",
            case.name
        );
        assert!(
            e_tuned < e_m1.min(e_m2),
            "{}: tuned {e_tuned} vs momentum {e_m1} / {e_m2}",
            case.name
        );
        // A sine is the harmonic model's shape (at its frequency), a step and pulses a
        // random walk's, three sines a bank's; smooth noise is best predicted by a bank
        // at its strongest lines (near its 25 rad/s edge) with the constant-rate term.
        let expected = [
            TorqueFamily::Harmonic,
            TorqueFamily::RandomWalk,
            TorqueFamily::Harmonics,
            TorqueFamily::RandomWalk,
            TorqueFamily::Harmonics,
        ][i];
        assert_eq!(tuned.chosen.family, expected, "{}", case.name);
        if expected == TorqueFamily::Harmonic {
            assert!(
                (tuned.chosen.frequency() / 2.0 - 1.0).abs() < 0.01,
                "{}",
                tuned.chosen.frequency()
            );
        }
    }
}
