//! End-to-end: the Kalman external-torque estimator (docs/DESIGN.md §3 "Beyond the
//! paper") on the Table I chain (`B = 8.433e-4`) at the `lab` sensor preset,
//! actuator identified on an unloaded record, the motor driven by lines near
//! and between the modes, a sine external torque on the last mass.
//!
//! Pins (NRMSE of `τ̂_ext` against the truth after 2 s; the estimate for
//! sample `k` is compared with the torque held over `[t_{k-1}, t_k)`, the last
//! one the encoder has seen):
//! - the harmonic model at the forcing frequency: ≤ 2.5 % for sines at 1, 3 and
//!   5 rad/s and at half the first mode (25.9 rad/s);
//! - the same bounds with the frequency unknown: two passes
//!   (`KalmanEstimator::filter_detecting_frequency`, the constant-rate model,
//!   then the harmonic model at the strongest line of its estimate), and the
//!   frequency found within 5 %;
//! - the default tuning (constant-rate model, frequency unknown): ≤ 2.5 % at
//!   1 rad/s, ≤ 5 % at 3 and ≤ 12 % at 5 rad/s (its error is a gain error growing
//!   like `ω²`: the encoder and current noise at `lab` keep its bandwidth low); at
//!   25.9 rad/s it does not track (worse than no estimate), pinned as such;
//! - the time-varying filter on a short (1 s) record ends where the
//!   steady-state one does.
//!
//! The chain parameters are the truth here (`beyond_fullband` pins their
//! identification); the actuator parameters are identified.

mod common_beyond;

use common_beyond::*;
use flexsense_estimators::actuator_identification::ActuatorReport;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::kalman::{
    GainMode, KalmanConfig, KalmanEstimate, KalmanEstimator, TorqueModel,
};
use flexsense_sim::signal::Sine;
use flexsense_sim::{Chain, ExternalTorque, Signal, modal_analysis};

const DAMPING: f64 = 8.433e-4;
const SETTLE: usize = 2000;

fn chain() -> ChainParameters {
    table1_chain_parameters(DAMPING)
}

/// Simulate a sine torque `amplitude·sin(ω t)` on mass 3 and run the filter.
fn run_case(
    report: &ActuatorReport,
    config: &KalmanConfig,
    frequency: f64,
    amplitude: f64,
    seconds: f64,
    seed: u64,
) -> (Vec<KalmanEstimate>, Vec<f64>, flexsense_sim::Record) {
    let mut sim = lab_config(Chain::paper_table1(DAMPING), plant::flexible_input(), seed);
    sim.external.push(ExternalTorque::Signal {
        mass: 3,
        signal: Signal::Sine(Sine::new(amplitude, frequency)),
    });
    let rec = run(sim, seconds);
    let mut f = KalmanEstimator::new(config.clone(), report).expect("Kalman estimator");
    let est = f.filter(&measured(&rec));
    let truth = rec.truth.external_torques[2].clone();
    (est, truth, rec)
}

fn torque(est: &[KalmanEstimate]) -> Vec<f64> {
    est.iter().map(|e| e.external_torque).collect()
}

#[test]
fn kalman_tracks_slow_and_fast_tip_torques_at_the_lab_preset() {
    let report = identify_actuator();
    println!(
        "actuator: J_m = {:.4e} (true {:.4e})",
        report.rotor_inertia(),
        1.15 * 2.09e-5
    );
    let config = KalmanConfig::new(chain(), DT);
    println!("default tuning: {:?}", config.tuning);
    let harmonic_at = |w: f64| {
        let mut c = config.clone();
        c.tuning.torque_model = TorqueModel::Harmonic {
            frequency: w,
            torque_acceleration: 1.0,
        };
        c
    };
    let first_mode =
        modal_analysis(1.15 * 2.09e-5, &Chain::paper_table1(DAMPING)).flexible[0].natural_frequency;
    // (frequency, bound on the default model, bound on the harmonic model): within 2×
    // of the measured 1.42/1.38, 3.10/1.47, 7.81/1.38 %; at half the first mode the
    // default model does not track (measured 187 %, worse than no estimate), which is
    // pinned as such (`None`), the harmonic model 1.46 %.
    let cases = [
        (1.0, Some(0.025), 0.025),
        (3.0, Some(0.05), 0.025),
        (5.0, Some(0.12), 0.025),
        (0.5 * first_mode, None, 0.025),
    ];
    for (i, (w, bound_default, bound_harmonic)) in cases.into_iter().enumerate() {
        let seed = 21 + i as u64;
        let (est, truth, rec) = run_case(&report, &config, w, 0.02, 10.0, seed);
        let e_default = nrmse(&torque(&est), &truth, 1, SETTLE);
        let (est_h, truth_h, _) = run_case(&report, &harmonic_at(w), w, 0.02, 10.0, seed);
        let e_harm = nrmse(&torque(&est_h), &truth_h, 1, SETTLE);
        let (est_d, found) = KalmanEstimator::filter_detecting_frequency(
            &config,
            &report,
            &measured(&rec),
            &[],
            SETTLE,
        )
        .expect("two-pass Kalman");
        let e_detect = nrmse(&torque(&est_d), &truth, 1, SETTLE);
        // State estimates, for the record: motor-to-tip deflection.
        let defl_truth: Vec<f64> = (0..rec.len())
            .map(|k| rec.truth.angles[2][k] - rec.truth.motor_angle[k])
            .collect();
        let defl_est: Vec<f64> = est_h.iter().map(|e| e.angles[2] - e.motor_angle).collect();
        let e_defl = nrmse(&defl_est, &defl_truth, 0, SETTLE);
        println!(
            "sine {w:.2} rad/s, 0.02 N·m on mass 3: τ_ext NRMSE {:.3} % (default), {:.3} % (harmonic at ω_0 = {w:.2}); \
             tip deflection NRMSE {:.3} % (harmonic)",
            100.0 * e_default,
            100.0 * e_harm,
            100.0 * e_defl
        );
        println!(
            "  frequency unknown, detected {found:.4} rad/s: τ_ext NRMSE {:.3} %",
            100.0 * e_detect
        );
        assert!(
            e_harm <= bound_harmonic,
            "harmonic NRMSE {e_harm} at {w} rad/s"
        );
        assert!(
            e_detect <= bound_harmonic,
            "detected-frequency NRMSE {e_detect} at {w} rad/s"
        );
        assert!(
            (found / w - 1.0).abs() < 0.05,
            "detected {found} rad/s for {w}"
        );
        match bound_default {
            Some(b) => assert!(e_default <= b, "default NRMSE {e_default} at {w} rad/s"),
            None => assert!(
                e_default > 1.0,
                "the default model now tracks at {w} rad/s ({e_default}): pin it with a bound"
            ),
        }
    }
}

#[test]
fn time_varying_filter_on_a_short_record_ends_at_the_steady_state_estimate() {
    let report = identify_actuator();
    let ss = KalmanConfig::new(chain(), DT);
    let mut tv = ss.clone();
    tv.gain = GainMode::TimeVarying;
    let (est_ss, truth, _) = run_case(&report, &ss, 2.0, 0.02, 1.0, 41);
    let (est_tv, _, _) = run_case(&report, &tv, 2.0, 0.02, 1.0, 41);
    let (tau_ss, tau_tv) = (torque(&est_ss), torque(&est_tv));
    let first = nrmse(&tau_tv[..200], &tau_ss[..200], 0, 0);
    let last = nrmse(&tau_tv, &tau_ss, 0, 500);
    let e_tv = nrmse(&tau_tv, &truth, 1, 200);
    let e_ss = nrmse(&tau_ss, &truth, 1, 200);
    println!(
        "1 s record: time-varying vs steady-state differ by {:.2e} (first 0.2 s), {:.2e} (after 0.5 s); \
         NRMSE after 0.2 s: time-varying {:.3} %, steady-state {:.3} %; final τ_ext std {:.2e} N·m",
        first,
        last,
        100.0 * e_tv,
        100.0 * e_ss,
        est_tv.last().unwrap().external_torque_std
    );
    assert!(
        last < 1e-3,
        "time-varying and steady-state differ by {last} after 0.5 s"
    );
}

/// The ripple is evaluated at the mid-sample angle (`kalman` module, `motor_torque`):
/// with ideal sensors and a fast torque model the filter's own model error shows.
/// Measured at 3 rad/s, `torque_acceleration` 100 N·m/s²: 1.1 % (8.8 % with the
/// ripple at the sample angle).
#[test]
fn fast_tuning_on_ideal_sensors_is_not_limited_by_the_ripple_model() {
    let report = plant::identify_actuator(
        1.0,
        flexsense_estimators::actuator_identification::Anchor::NominalTorqueConstant,
    );
    let mut config = KalmanConfig::new(chain(), DT);
    config.tuning.torque_model = TorqueModel::Harmonic {
        frequency: 0.0,
        torque_acceleration: 100.0,
    };
    let mut sim = lab_config(Chain::paper_table1(DAMPING), plant::flexible_input(), 23);
    sim.sensors = flexsense_sim::Sensors::default();
    sim.external.push(ExternalTorque::Signal {
        mass: 3,
        signal: Signal::Sine(Sine::new(0.02, 3.0)),
    });
    let rec = run(sim, 10.0);
    let est = KalmanEstimator::new(config, &report)
        .unwrap()
        .filter(&measured(&rec));
    let e = nrmse(&torque(&est), &rec.truth.external_torques[2], 1, SETTLE);
    println!(
        "ideal sensors, 3 rad/s, 100 N·m/s²: τ_ext NRMSE {:.3} %",
        100.0 * e
    );
    assert!(e < 0.02, "NRMSE {e}");
}
