//! The main run's causal estimators stepped sample by sample, for runs too long to keep
//! in memory: each sample goes in, the judged estimates of the sample before come out
//! (the one-sample latency of [`crate::estimation::run_estimators`]), and nothing of the
//! run is kept. The numbers are those of the batch path; `tests/bounded.rs` checks it
//! run against run.
//!
//! Only what is causal with its settings fixed before the run can go this way:
//! [`refusal`] names what cannot (a method that fits, smooths or tunes over the whole
//! run), and such a run keeps its samples.
//!
//! Like [`crate::estimation`], this module reads measured samples and the
//! [`Setup`] only: neither the simulator nor a file format.

use anyhow::{Context, Result};
use flexsense_estimators::actuator_identification::ActuatorReport;
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::external_torque::RigidBaseline;
use flexsense_estimators::filters::{Differentiator, LowPass, LowPassCascade, LowPassDerivative};
use flexsense_estimators::flexible_motion_observer::{
    ChainInput, ChainParameters, FlexibleMotionObserver,
};
use flexsense_estimators::kalman::KalmanEstimator;
use flexsense_estimators::momentum_observer::{MomentumObserver, MomentumOrder};
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_estimators::sample::MeasuredSample;

use crate::estimation::{self, ChainChoice};
use crate::metrics::ParameterResult;
use crate::setup::{Method, OBSERVER, Setup};

/// Why the main run of `setup` cannot be estimated sample by sample (the methods that
/// need the whole run), or `None` when it can.
pub fn refusal(setup: &Setup) -> Option<String> {
    let settings = &setup.estimators;
    let mut why = Vec::new();
    if settings.has(Method::RigidMotion) {
        why.push("rigid_motion fits its constants over the whole run");
    }
    if settings.has(Method::KalmanRts) {
        why.push("kalman_rts smooths backwards over the whole run");
    }
    if settings.has(Method::Paper)
        && matches!(
            settings.differentiator,
            Differentiator::SavitzkyGolay { .. }
        )
    {
        why.push("the paper's chain with the zero-phase Savitzky-Golay differentiator works on the whole run");
    }
    // A likelihood tuning without declared sensor noise does not run (the configured
    // tuning is used, with a warning): the filter is then causal.
    if settings.has(Method::Kalman)
        && (crate::estimation::tunes_by_likelihood(setup)
            || settings.kalman.detect_frequency_after.is_some())
    {
        why.push("the Kalman filter's torque model is tuned over the whole run (torque_model = \"likelihood\" or \"harmonic_detect\")");
    }
    (!why.is_empty()).then(|| why.join("; "))
}

/// One value of an [`OnlineEstimators`] row: a quantity and the method estimating it
/// (the names of the batch path's channels; `<quantity>.std` the σ the method reports).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slot {
    /// Quantity, as the batch channel's.
    pub quantity: String,
    /// Method label.
    pub method: String,
}

/// The chain-relative slots of `method` for `n` masses, in the batch channels' order
/// (`relative_channels` in [`crate::estimation`]): per mass its deflection rate,
/// deflection and link twist.
fn relative_slots(slots: &mut Vec<Slot>, n: usize, method: &str) {
    for i in 1..=n {
        for quantity in [
            format!("mass{i}.deflection_rate"),
            format!("mass{i}.deflection"),
            format!("link{i}.twist"),
        ] {
            slots.push(Slot {
                quantity,
                method: method.to_owned(),
            });
        }
    }
}

/// The paper's chain with the causal filtered differentiator, and the references its
/// chain-relative estimates are taken against (module docs of
/// [`crate::estimation::run_estimators`]: each stage carries the lag `P²` of those before).
struct PaperOnline {
    observer: FlexibleMotionObserver,
    /// `P²` from mass i-1's reference to mass i's (the motor angle for mass 1, so mass
    /// i's is the motor angle through `P^{2(i-1)}`), one cascade per mass: O(n) a sample.
    references: Vec<LowPassCascade>,
    /// Mass i-1's angle through `P²` (i ≥ 1), link i's twist reference.
    twist_references: Vec<LowPassCascade>,
    rates: Vec<LowPassDerivative>,
    first: usize,
}

struct KalmanOnline {
    filter: KalmanEstimator,
    /// The state-derived values of the previous sample (the filter's state at `t_k`
    /// pairs with its torque held over `[t_k, t_{k+1})`, known a sample later).
    pending: Vec<f64>,
    chain: ChainParameters,
    first: usize,
}

/// The selected causal estimators on the main run, sample by sample.
pub struct OnlineEstimators {
    slots: Vec<Slot>,
    row: Vec<f64>,
    samples: usize,
    reflected: ReflectedTorqueObserver,
    motor_side: bool,
    rigid: Option<RigidBaseline>,
    momentum: Vec<MomentumObserver>,
    paper: Option<PaperOnline>,
    kalman: Option<KalmanOnline>,
    /// Methods left out and notes, as the batch path words them.
    pub warnings: Vec<String>,
    /// The settings the methods chose for themselves (the momentum observers' gains).
    pub tuned: Vec<ParameterResult>,
    /// The main run's low-pass `Q`.
    pub q: LowPass,
}

impl OnlineEstimators {
    /// The estimators of `setup` (which [`refusal`] accepts) with the actuator model of
    /// phase 1 and the chain of [`estimation::choose_chain`].
    pub fn new(setup: &Setup, actuator: &ActuatorReport, choice: &ChainChoice) -> Result<Self> {
        if let Some(why) = refusal(setup) {
            anyhow::bail!("the main run cannot be estimated sample by sample: {why}");
        }
        let dt = setup.sample_period;
        let settings = &setup.estimators;
        let n = setup.model.masses();
        let observer = ObserverConfig {
            bandwidth: settings.bandwidth,
            ..estimation::identification_observer(setup)
        };
        let mut warnings = estimation::setup_notes(setup);
        let reflected = ReflectedTorqueObserver::new(observer, actuator)
            .context("estimators: reflected torque observer")?;
        let q = reflected.q();
        let mut slots = Vec::new();
        let slot = |slots: &mut Vec<Slot>, quantity: String, method: &str| {
            slots.push(Slot {
                quantity,
                method: method.to_owned(),
            })
        };
        let encoder = setup.model.encoder_mass;
        let mut tuned = Vec::new();
        let mut rigid = None;
        let mut momentum = Vec::new();
        let mut paper = None;
        let motor_side = encoder == 0;
        let chain = choice.params.as_ref();
        if !motor_side {
            for m in &settings.methods {
                if !matches!(m, Method::Kalman | Method::KalmanRts) {
                    warnings.push(format!(
                        "method \"{m}\" left out: the main encoder sits on mass {encoder}, and it needs the motor's angle (the Kalman methods take the encoder where it is)"
                    ));
                }
            }
            if chain.is_none() && settings.has(Method::Kalman) {
                warnings.push(format!(
                    "method \"{}\" left out: no chain stiffness",
                    Method::Kalman
                ));
            }
        } else {
            slot(&mut slots, "reflected_torque".into(), OBSERVER);
            let total_inertia = if choice.total_inertia > 0.0 {
                choice.total_inertia
            } else {
                setup.model.total_inertia()
            };
            if n > 0 && settings.has(Method::Rigid) {
                match RigidBaseline::new(total_inertia) {
                    Ok(b) => rigid = Some(b),
                    Err(e) => warnings.push(format!("method \"{}\" left out: {e}", Method::Rigid)),
                }
            }
            let mut momentum_methods = Vec::new();
            for (method, order) in [
                (Method::Momentum, MomentumOrder::First),
                (Method::Momentum2, MomentumOrder::Second),
            ] {
                if n == 0 || !settings.has(method) {
                    continue;
                }
                match estimation::momentum_observer(setup, actuator, choice, total_inertia, order) {
                    Ok((observer, note)) => {
                        tuned.push(
                            ParameterResult::new(
                                "gain",
                                method.as_str(),
                                None,
                                observer.gain(),
                                None,
                            )
                            .with_identified(true, Some(note)),
                        );
                        momentum.push(observer);
                        momentum_methods.push(method);
                    }
                    Err(e) => warnings.push(format!("method \"{method}\" left out: {e:#}")),
                }
            }
            if rigid.is_some() {
                slot(&mut slots, "external_torque".into(), Method::Rigid.as_str());
            }
            for m in &momentum_methods {
                slot(&mut slots, "external_torque".into(), m.as_str());
            }
            let chain_methods = settings.has(Method::Paper) || settings.has(Method::Kalman);
            if chain.is_none() && n > 0 && chain_methods {
                warnings.push(
                    "the chain methods (paper, kalman, kalman_rts) are left out: no phase gave k (see the identification warnings)"
                        .to_owned(),
                );
            }
            if let (true, Some(params), Differentiator::Filtered { bandwidth }) =
                (settings.has(Method::Paper), chain, settings.differentiator)
            {
                let (row, warning) =
                    estimation::paper_noise_gain(params, settings.differentiator, dt);
                tuned.extend(row);
                warnings.extend(warning);
                match FlexibleMotionObserver::new(params.clone(), settings.differentiator, dt) {
                    Ok(observer) => {
                        let p = LowPass::new(bandwidth, dt)
                            .context("estimators: the chain's differentiator")?;
                        let cascade = |order: usize| LowPassCascade::new(vec![p.clone(); order]);
                        let first = slots.len();
                        let label = Method::Paper.as_str();
                        relative_slots(&mut slots, n, label);
                        slot(&mut slots, "external_torque".into(), label);
                        paper = Some(PaperOnline {
                            observer,
                            references: (0..n).map(|_| cascade(2)).collect(),
                            twist_references: (0..n).map(|_| cascade(2)).collect(),
                            rates: (0..n)
                                .map(|_| LowPassDerivative::new(bandwidth, dt))
                                .collect::<std::result::Result<_, _>>()
                                .context("estimators: the chain's differentiator")?,
                            first,
                        });
                    }
                    Err(e) => warnings.push(format!(
                        "method \"paper\" left out: the flexible-motion observer chain refused the chain ({e})"
                    )),
                }
            }
        }
        let mut kalman = None;
        if let (true, Some(params)) = (settings.has(Method::Kalman), chain) {
            let config = estimation::kalman_config(setup, params);
            warnings.extend(estimation::kalman_notes(setup, &config));
            match KalmanEstimator::new(config, actuator) {
                Ok(filter) => {
                    let first = slots.len();
                    let label = Method::Kalman.as_str();
                    relative_slots(&mut slots, n, label);
                    for l in 1..=n {
                        slot(&mut slots, format!("link{l}.torque"), label);
                    }
                    for i in 1..=n {
                        slot(&mut slots, format!("mass{i}.deflection.std"), label);
                    }
                    slot(&mut slots, "external_torque".into(), label);
                    slot(&mut slots, "external_torque.std".into(), label);
                    kalman = Some(KalmanOnline {
                        filter,
                        pending: vec![0.0; 5 * n],
                        chain: params.clone(),
                        first,
                    });
                }
                Err(e) => warnings.push(format!(
                    "method \"{}\" left out: {e}{}",
                    Method::Kalman,
                    estimation::kalman_hint(&e)
                )),
            }
        }
        Ok(Self {
            row: vec![f64::NAN; slots.len()],
            slots,
            samples: 0,
            reflected,
            motor_side,
            rigid,
            momentum,
            paper,
            kalman,
            warnings,
            tuned,
            q,
        })
    }

    /// What each value of a row is.
    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    /// Take sample `k` (with the raw readings of the model's extra sensors, in its
    /// order, rad or N·m, as the batch path hands them to the Kalman filter); return the estimates at
    /// `t_{k-1}`, one value per [`Self::slots`] (none for the first sample).
    pub fn step(&mut self, sample: &MeasuredSample, extra: &[f64]) -> Option<&[f64]> {
        let k = self.samples;
        self.samples += 1;
        let row = &mut self.row;
        if self.motor_side {
            let r = self.reflected.step(sample);
            row[0] = r.reflected_torque;
            let mut at = 1;
            if let Some(b) = self.rigid.as_mut() {
                row[at] = b.step(&r);
                at += 1;
            }
            for m in &mut self.momentum {
                row[at] = m.step(sample);
                at += 1;
            }
            if let Some(p) = self.paper.as_mut() {
                let motor = r.dob.motor_angle;
                let e = p.observer.step(&ChainInput {
                    motor_angle: motor,
                    reflected_torque: r.reflected_torque,
                });
                let mut at = p.first;
                let mut reference = motor;
                for i in 0..e.angles.len() {
                    if i > 0 {
                        reference = p.references[i].step(reference);
                    }
                    let previous = if i == 0 {
                        motor
                    } else {
                        p.twist_references[i].step(e.angles[i - 1])
                    };
                    let deflection = reference - e.angles[i];
                    // The rate filter starts on the first estimate (sample 1).
                    let rate = if k > 0 {
                        p.rates[i].step(deflection)
                    } else {
                        f64::NAN
                    };
                    row[at] = rate;
                    row[at + 1] = deflection;
                    row[at + 2] = previous - e.angles[i];
                    at += 3;
                }
                row[at] = e.external_torque;
            }
        }
        if let Some(kf) = self.kalman.as_mut() {
            let e = kf.filter.step_with(sample, extra);
            let n = kf.chain.len();
            let mut at = kf.first;
            // The previous sample's state-derived values, then this sample's torque.
            row[at..at + 5 * n].copy_from_slice(&kf.pending);
            at += 5 * n;
            row[at] = e.external_torque;
            row[at + 1] = e.external_torque_std;
            for i in 0..n {
                let previous = if i == 0 {
                    e.motor_angle
                } else {
                    e.angles[i - 1]
                };
                kf.pending[3 * i] = e.motor_velocity - e.velocities[i];
                kf.pending[3 * i + 1] = e.motor_angle - e.angles[i];
                kf.pending[3 * i + 2] = previous - e.angles[i];
            }
            for l in 0..n {
                let (a0, v0) = if l == 0 {
                    (e.motor_angle, e.motor_velocity)
                } else {
                    (e.angles[l - 1], e.velocities[l - 1])
                };
                kf.pending[3 * n + l] = kf.chain.stiffness[l] * (a0 - e.angles[l])
                    + kf.chain.damping[l] * (v0 - e.velocities[l]);
                kf.pending[4 * n + l] = e.deflection_std[l];
            }
        }
        (k > 0).then_some(self.row.as_slice())
    }
}
