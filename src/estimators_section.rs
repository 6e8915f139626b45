//! The `[estimators]` section scenario files and rig files share: the observers'
//! bandwidth, the chain's differentiator, the methods and the Kalman tuning, as serde
//! types (read and written), and its one validation into [`EstimatorSettings`] with
//! every default resolved against the [`Model`].

use flexsense_estimators::filters::{Differentiator, SavitzkyGolay};
use flexsense_estimators::fullband_identification::first_free_mode;
use flexsense_estimators::kalman::{GainMode, KalmanTuning, MAX_HARMONIC_LINES, TorqueModel};

/// The least relative distance between two lines of a Kalman harmonic bank (0.01 %):
/// closer lines are one line over any run, and the bank's model of them is singular
/// (measured: 1e-5 apart converged at 1 kHz, 1e-6 did not).
const LINE_SEPARATION: f64 = 1e-4;
use serde::{Deserialize, Serialize};

use crate::defaults;
use crate::scenario::locate::{ScenarioError, Source, closest};
use crate::setup::{EstimatorSettings, KalmanPlan, Method, Model};

/// `[estimators]`.
#[derive(Debug, Clone, Deserialize, Serialize, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EstimatorsSection {
    /// DOB / Q bandwidth `g`, rad/s. Default [`defaults::ESTIMATOR_BANDWIDTH_RAD_PER_S`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bandwidth_rad_per_s: Option<f64>,
    /// Differentiator of the chain observers. Default: a filtered derivative of
    /// [`defaults::DIFFERENTIATOR_BANDWIDTH_RAD_PER_S`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub differentiator: Option<DifferentiatorSpec>,
    /// Methods to run: `"paper"` (chain observers, eq. 31-37), `"rigid"` (the rigid
    /// baseline), `"rigid_motion"` (the centroid estimate of eq. 26), `"kalman"` (the
    /// Kalman external-torque estimator), `"kalman_rts"` (its fixed-interval smoother,
    /// offline, the same tuning), `"momentum"` and `"momentum2"` (the
    /// generalized momentum observer on the rigid chain, first and second order).
    /// Default: paper and rigid.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub methods: Option<Vec<String>>,
    /// Gain of `"momentum"` and `"momentum2"`, rad/s. Default: `ω_1/3` (first order)
    /// or `ω_1` (second order), `ω_1` the first free-motor mode of the chain the
    /// estimators use, at most a fifth of the Nyquist rate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub momentum_gain_rad_per_s: Option<f64>,
    /// Tuning of the `"kalman"` and `"kalman_rts"` methods.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kalman: Option<KalmanSpec>,
}

/// `[estimators.kalman]`: tuning of the Kalman estimator, in physical units.
#[derive(Debug, Clone, Deserialize, Default, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KalmanSpec {
    /// `"constant_rate"` (default: `τ̈_ext = w`), `"random_walk"` (`τ̇_ext = w`),
    /// `"likelihood"` (random walk, constant rate or a harmonic at the detected line,
    /// its intensity and the model-torque floor chosen by the innovation likelihood
    /// of the run's own measurements),
    /// `{ harmonic_rad_per_s = ω_0 }` (`τ̈_ext = -ω_0² τ_ext + w`: a sine at a known frequency)
    /// or `"harmonic_detect"` (the harmonic model at a frequency found in the record).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_model: Option<TorqueModelSpec>,
    /// RMS rate of the random walk, N·m/s. Default [`defaults::KALMAN_TORQUE_RATE_NM_PER_S`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_rate_nm_per_s: Option<f64>,
    /// RMS torque acceleration of the constant-rate and harmonic models, N·m/s². Default
    /// [`defaults::KALMAN_TORQUE_ACCELERATION_NM_PER_S2`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_acceleration_nm_per_s2: Option<f64>,
    /// Unmodelled torque on every body, N·m RMS per sample. Default
    /// [`defaults::KALMAN_MODEL_TORQUE_STD_NM`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_torque_std_nm: Option<f64>,
    /// Current noise the filter assumes, A RMS. Default: the sensors' noise and ADC
    /// quantization (`σ² + q²/12`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_noise_std_a: Option<f64>,
    /// Encoder resolution the filter assumes (0 = none). Default: the sensors'.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_counts_per_rev: Option<u64>,
    /// `"steady_state"` (default) or `"time_varying"` gain.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain: Option<GainChoice>,
    /// The mass the modelled external torque acts on (1..n). Default: the last.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub external_mass: Option<usize>,
    /// Relative uncertainty of the torque scale, the anchor (e.g. 0.05 for a
    /// datasheet torque constant good to ±5 %), added to the reported σ of the
    /// external torque as `scale·|τ̂|`. Default 0 (the σ then covers noise only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_scale_uncertainty: Option<f64>,
}

/// External-torque model of the Kalman estimator.
#[derive(Debug, Clone, Deserialize, PartialEq, Serialize)]
#[serde(untagged)]
pub enum TorqueModelSpec {
    /// `"random_walk"`, `"constant_rate"`, `"harmonic_detect"` or `"likelihood"`.
    Word(TorqueModelWord),
    /// A harmonic model at a known frequency.
    Harmonic {
        /// `ω_0`, rad/s.
        harmonic_rad_per_s: f64,
    },
    /// A bank of harmonics at known frequencies (`τ_ext` their sum; a 0 among them
    /// adds a constant-rate term), every line at `torque_acceleration_nm_per_s2`.
    Harmonics {
        /// `ω_j`, rad/s (≥ 0), 1 to 4 of them.
        harmonics_rad_per_s: Vec<f64>,
    },
}

/// Named torque models.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TorqueModelWord {
    /// `τ̇_ext = w`.
    RandomWalk,
    /// `τ̈_ext = w`.
    ConstantRate,
    /// The harmonic model at a frequency found in the record: a first pass with the
    /// constant-rate model, then the harmonic model at the strongest line of its
    /// torque estimate after the settling window (offline; for periodic torques).
    HarmonicDetect,
    /// The model and its intensity chosen by the innovation likelihood of the main
    /// run's own measurements after the settling window (offline; random walk,
    /// constant rate, a harmonic at the detected line or a bank at the detected
    /// lines, `torque_rate`/
    /// `torque_acceleration` searched over wide ranges, then `model_torque_std`;
    /// the choice is reported as `kalman` parameter rows).
    Likelihood,
}

/// Kalman gain.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GainChoice {
    /// Fixed gain from the Riccati equation.
    SteadyState,
    /// Covariance propagated every sample.
    TimeVarying,
}

/// Differentiator choice.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DifferentiatorSpec {
    /// Causal filtered derivative `s ω/(s+ω)`.
    Filtered {
        /// Bandwidth, rad/s.
        bandwidth_rad_per_s: f64,
    },
    /// Zero-phase Savitzky-Golay (offline).
    SavitzkyGolay {
        /// Window length, samples (odd). Default: the window whose passband ends at
        /// the first free-motor mode of the model's chain (its prior stiffness), at most
        /// [`AUTO_SG_MAX_WINDOW`] samples: above the mode the chain observers only
        /// amplify noise.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        window: Option<usize>,
        /// Polynomial order.
        order: usize,
    },
}

/// The longest window [`DifferentiatorSpec::SavitzkyGolay`] chooses by itself, samples
/// (its weight table grows as the window squared).
pub const AUTO_SG_MAX_WINDOW: usize = 1001;

/// The Savitzky-Golay window whose passband ends at the first free-motor mode of the
/// model's chain (nominal rotor, the model's inertias and prior stiffness).
fn auto_sg_window(
    src: &Source<'_>,
    model: &Model,
    order: usize,
    dt: f64,
) -> Result<usize, ScenarioError> {
    let here = "estimators.differentiator.window";
    let chain = model.prior_chain().ok_or_else(|| {
        src.field_error(
            here,
            "no window and no model stiffness (model.chain.stiffness_nm_per_rad) to place it at the first mode: give the window".to_owned(),
        )
    })?;
    let w1 = first_free_mode(model.nominal.inertia, &chain).ok_or_else(|| {
        src.field_error(
            here,
            "the model's chain has no finite first mode: give the window".to_owned(),
        )
    })?;
    let m = SavitzkyGolay::half_window_for_cutoff(w1, order.max(2), dt).map_err(|e| {
        src.field_error(
            here,
            format!("cannot place the window at the first mode {w1:.4} rad/s: {e}"),
        )
    })?;
    Ok(m.saturating_mul(2)
        .saturating_add(1)
        .min(AUTO_SG_MAX_WINDOW))
}

fn positive(src: &Source<'_>, path: &str, v: f64) -> Result<f64, ScenarioError> {
    if !v.is_finite() {
        return Err(src.field_error(path, format!("must be a finite number, got {v}")));
    }
    if v <= 0.0 {
        return Err(src.field_error(path, format!("must be > 0, got {v:e}")));
    }
    Ok(v)
}

fn non_negative(src: &Source<'_>, path: &str, v: f64) -> Result<f64, ScenarioError> {
    if !v.is_finite() {
        return Err(src.field_error(path, format!("must be a finite number, got {v}")));
    }
    if v < 0.0 {
        return Err(src.field_error(path, format!("must be >= 0, got {v:e}")));
    }
    Ok(v)
}

/// Validate `[estimators]` of the file `src`: the `Q` bandwidth (default 100 rad/s,
/// `g·dt ≤ 1`), the differentiator (default filtered at 300 rad/s), the methods (default
/// paper and rigid; those that need a chain are refused for an unloaded actuator when
/// listed, dropped when defaulted) and the Kalman tuning, its defaults resolved against
/// the model's sensor figures. `dt`: sample period, s; `run_settle`: where
/// `"harmonic_detect"` starts looking, s.
pub fn validate(
    src: &Source<'_>,
    e: &EstimatorsSection,
    model: &Model,
    dt: f64,
    run_settle: f64,
) -> Result<EstimatorSettings, ScenarioError> {
    let bandwidth = positive(
        src,
        "estimators.bandwidth_rad_per_s",
        e.bandwidth_rad_per_s
            .unwrap_or(defaults::ESTIMATOR_BANDWIDTH_RAD_PER_S),
    )?;
    if bandwidth * dt > 1.0 {
        return Err(src.field_error(
            "estimators.bandwidth_rad_per_s",
            format!(
                "{bandwidth} rad/s is above the control rate's reach (g·dt = {:.3} > 1)",
                bandwidth * dt
            ),
        ));
    }
    let differentiator = match e
        .differentiator
        .clone()
        .unwrap_or(DifferentiatorSpec::Filtered {
            bandwidth_rad_per_s: defaults::DIFFERENTIATOR_BANDWIDTH_RAD_PER_S,
        }) {
        DifferentiatorSpec::Filtered {
            bandwidth_rad_per_s,
        } => Differentiator::Filtered {
            bandwidth: positive(
                src,
                "estimators.differentiator.bandwidth_rad_per_s",
                bandwidth_rad_per_s,
            )?,
        },
        DifferentiatorSpec::SavitzkyGolay { window, order } => {
            let window = match window {
                Some(w) => w,
                None => auto_sg_window(src, model, order, dt)?,
            };
            if window < 3 || window % 2 == 0 || window > crate::limits::MAX_SG_WINDOW {
                return Err(src.field_error(
                    "estimators.differentiator.window",
                    format!(
                        "must be an odd number in 3..={}, got {window}",
                        crate::limits::MAX_SG_WINDOW
                    ),
                ));
            }
            if order < 2 || order >= window.min(12) {
                return Err(src.field_error(
                    "estimators.differentiator.order",
                    format!(
                        "must be in 2..{} (second derivatives need order >= 2; higher orders are ill-conditioned), got {order}",
                        window.min(12)
                    ),
                ));
            }
            Differentiator::SavitzkyGolay {
                half_window: window / 2,
                order,
            }
        }
    };
    let masses = model.masses();
    let methods = match &e.methods {
        Some(m) => {
            let mut methods = Vec::with_capacity(m.len());
            for (i, name) in m.iter().enumerate() {
                let here = format!("estimators.methods[{i}]");
                let method: Method = match name.parse() {
                    Ok(method) => method,
                    Err(message) => {
                        let mut err = src.field_error(&here, message);
                        let known: Vec<String> =
                            Method::names().iter().map(|s| s.to_string()).collect();
                        err.hint = closest(name, &known).map(|h| format!("did you mean `{h}`?"));
                        return Err(err);
                    }
                };
                if masses == 0 && method.needs_chain() {
                    return Err(src.field_error(
                        &here,
                        format!("method {name:?} needs a chain with at least one mass"),
                    ));
                }
                methods.push(method);
            }
            methods
        }
        None if masses == 0 => Vec::new(),
        None => vec![Method::Paper, Method::Rigid],
    };
    let kalman = kalman_plan(src, e.kalman.as_ref(), model, masses, dt, run_settle)?;
    let momentum_gain = match e.momentum_gain_rad_per_s {
        None => None,
        Some(g) => {
            let here = "estimators.momentum_gain_rad_per_s";
            let g = positive(src, here, g)?;
            if g * dt > 1.0 {
                return Err(src.field_error(
                    here,
                    format!(
                        "{g} rad/s is above the control rate's reach (K·dt = {:.3} > 1)",
                        g * dt
                    ),
                ));
            }
            Some(g)
        }
    };
    Ok(EstimatorSettings {
        bandwidth,
        differentiator,
        methods,
        kalman,
        momentum_gain,
    })
}

/// `[estimators.kalman]`, validated, its defaults resolved against the model.
fn kalman_plan(
    src: &Source<'_>,
    k: Option<&KalmanSpec>,
    model: &Model,
    masses: usize,
    dt: f64,
    run_settle: f64,
) -> Result<KalmanPlan, ScenarioError> {
    let default = KalmanSpec::default();
    // A torque line the sampled filter can hold: below Nyquist (π/dt); at or above it,
    // its samples are those of an alias, which the model would then fit as this line.
    let line = |path: &str, w: f64| -> Result<f64, ScenarioError> {
        let w = non_negative(src, path, w)?;
        let nyquist = std::f64::consts::PI / dt;
        if w >= nyquist {
            let alias = (w % (2.0 * nyquist) - 2.0 * nyquist)
                .abs()
                .min(w % (2.0 * nyquist));
            return Err(src.field_error(
                path,
                format!(
                    "{w} rad/s is at or above Nyquist ({nyquist:.1} rad/s at the {dt} s sample period): its samples are those of a line at {alias:.1} rad/s; give the line as sampled, or a shorter sample period"
                ),
            ));
        }
        Ok(w)
    };
    let k = k.unwrap_or(&default);
    let pre = "estimators.kalman";
    let acceleration = positive(
        src,
        &format!("{pre}.torque_acceleration_nm_per_s2"),
        k.torque_acceleration_nm_per_s2
            .unwrap_or(defaults::KALMAN_TORQUE_ACCELERATION_NM_PER_S2),
    )?;
    let torque_model = match k.torque_model {
        None
        | Some(TorqueModelSpec::Word(
            TorqueModelWord::ConstantRate
            | TorqueModelWord::HarmonicDetect
            | TorqueModelWord::Likelihood,
        )) => TorqueModel::Harmonic {
            frequency: 0.0,
            torque_acceleration: acceleration,
        },
        Some(TorqueModelSpec::Word(TorqueModelWord::RandomWalk)) => TorqueModel::RandomWalk {
            torque_rate: positive(
                src,
                &format!("{pre}.torque_rate_nm_per_s"),
                k.torque_rate_nm_per_s
                    .unwrap_or(defaults::KALMAN_TORQUE_RATE_NM_PER_S),
            )?,
        },
        Some(TorqueModelSpec::Harmonic { harmonic_rad_per_s }) => TorqueModel::Harmonic {
            frequency: line(
                &format!("{pre}.torque_model.harmonic_rad_per_s"),
                harmonic_rad_per_s,
            )?,
            torque_acceleration: acceleration,
        },
        Some(TorqueModelSpec::Harmonics {
            ref harmonics_rad_per_s,
        }) => {
            let path = format!("{pre}.torque_model.harmonics_rad_per_s");
            if !(1..=MAX_HARMONIC_LINES).contains(&harmonics_rad_per_s.len()) {
                return Err(src.field_error(
                    &path,
                    format!(
                        "a bank takes 1 to {MAX_HARMONIC_LINES} lines, got {}",
                        harmonics_rad_per_s.len()
                    ),
                ));
            }
            let mut frequencies = [0.0; MAX_HARMONIC_LINES];
            for (j, &w) in harmonics_rad_per_s.iter().enumerate() {
                frequencies[j] = line(&format!("{path}[{j}]"), w)?;
                // Two lines that close beat over 1e4 of their periods or more (one line
                // over most runs), and the bank's model of them is singular: the Riccati
                // equation fails later with advice that does not apply. Two lines at 0
                // are the same line.
                if let Some(i) = (0..j).find(|&i| {
                    (frequencies[i] - w).abs() <= LINE_SEPARATION * frequencies[i].max(w)
                }) {
                    let other = frequencies[i];
                    let beat = if w == other {
                        "the same line twice".to_owned()
                    } else {
                        format!(
                            "{:.3e} s to tell them apart (2π over their difference)",
                            std::f64::consts::TAU / (w - other).abs()
                        )
                    };
                    return Err(src.field_error(
                        &format!("{path}[{j}]"),
                        format!(
                            "{w} rad/s is within 0.01 % of line [{i}] ({other} rad/s): {beat}; list distinct lines (the bank models each with its own oscillator)"
                        ),
                    ));
                }
            }
            TorqueModel::Harmonics {
                frequencies,
                lines: harmonics_rad_per_s.len(),
                torque_acceleration: acceleration,
            }
        }
    };
    let current_noise_std = match k.current_noise_std_a {
        Some(v) => non_negative(src, &format!("{pre}.current_noise_std_a"), v)?,
        None => model.current_noise_std,
    };
    let counts = match k.encoder_counts_per_rev {
        Some(0) => None,
        Some(c) => Some(c),
        None => model.encoder_counts_per_rev,
    };
    let tuning = KalmanTuning {
        torque_model,
        encoder: KalmanPlan::encoder(counts),
        current_noise_std,
        model_torque_std: non_negative(
            src,
            &format!("{pre}.model_torque_std_nm"),
            k.model_torque_std_nm
                .unwrap_or(defaults::KALMAN_MODEL_TORQUE_STD_NM),
        )?,
        torque_scale_uncertainty: non_negative(
            src,
            &format!("{pre}.torque_scale_uncertainty"),
            k.torque_scale_uncertainty.unwrap_or(0.0),
        )?,
        ..KalmanTuning::default()
    };
    if let Some(m) = k.external_mass
        && (m == 0 || m > masses)
    {
        return Err(src.field_error(
            &format!("{pre}.external_mass"),
            format!("must be in 1..={masses}, got {m}"),
        ));
    }
    Ok(KalmanPlan {
        tuning,
        gain: match k.gain {
            None | Some(GainChoice::SteadyState) => GainMode::SteadyState,
            Some(GainChoice::TimeVarying) => GainMode::TimeVarying,
        },
        external_mass: k.external_mass,
        detect_frequency_after: matches!(
            k.torque_model,
            Some(TorqueModelSpec::Word(TorqueModelWord::HarmonicDetect))
        )
        .then_some(run_settle),
        tune_after: matches!(
            k.torque_model,
            Some(TorqueModelSpec::Word(TorqueModelWord::Likelihood))
        )
        .then_some(run_settle),
    })
}

/// The section of validated settings, every default resolved (the inverse of
/// [`validate`]; rig files are written with it).
pub fn section_of(s: &EstimatorSettings) -> EstimatorsSection {
    let k = &s.kalman;
    let (torque_model, rate, acceleration) = match k.tuning.torque_model {
        TorqueModel::RandomWalk { torque_rate } => (
            TorqueModelSpec::Word(TorqueModelWord::RandomWalk),
            Some(torque_rate),
            None,
        ),
        TorqueModel::Harmonic {
            frequency,
            torque_acceleration,
        } => {
            let model = if k.tune_after.is_some() {
                TorqueModelSpec::Word(TorqueModelWord::Likelihood)
            } else if k.detect_frequency_after.is_some() {
                TorqueModelSpec::Word(TorqueModelWord::HarmonicDetect)
            } else if frequency == 0.0 {
                TorqueModelSpec::Word(TorqueModelWord::ConstantRate)
            } else {
                TorqueModelSpec::Harmonic {
                    harmonic_rad_per_s: frequency,
                }
            };
            (model, None, Some(torque_acceleration))
        }
        TorqueModel::Harmonics {
            frequencies,
            lines,
            torque_acceleration,
        } => (
            if k.tune_after.is_some() {
                TorqueModelSpec::Word(TorqueModelWord::Likelihood)
            } else {
                TorqueModelSpec::Harmonics {
                    harmonics_rad_per_s: frequencies[..lines].to_vec(),
                }
            },
            None,
            Some(torque_acceleration),
        ),
    };
    EstimatorsSection {
        bandwidth_rad_per_s: Some(s.bandwidth),
        differentiator: Some(match s.differentiator {
            Differentiator::Filtered { bandwidth } => DifferentiatorSpec::Filtered {
                bandwidth_rad_per_s: bandwidth,
            },
            Differentiator::SavitzkyGolay { half_window, order } => {
                DifferentiatorSpec::SavitzkyGolay {
                    window: Some(2 * half_window + 1),
                    order,
                }
            }
        }),
        methods: Some(s.methods.iter().map(|m| m.as_str().to_owned()).collect()),
        momentum_gain_rad_per_s: s.momentum_gain,
        kalman: Some(KalmanSpec {
            torque_model: Some(torque_model),
            torque_rate_nm_per_s: rate,
            torque_acceleration_nm_per_s2: acceleration,
            model_torque_std_nm: Some(k.tuning.model_torque_std),
            current_noise_std_a: Some(k.tuning.current_noise_std),
            encoder_counts_per_rev: Some(k.tuning.encoder.counts_per_rev.unwrap_or(0)),
            gain: Some(match k.gain {
                GainMode::SteadyState => GainChoice::SteadyState,
                GainMode::TimeVarying => GainChoice::TimeVarying,
            }),
            external_mass: k.external_mass,
            // Written only when declared, so rig files without it stay as they were.
            torque_scale_uncertainty: Some(k.tuning.torque_scale_uncertainty).filter(|v| *v != 0.0),
        }),
    }
}
