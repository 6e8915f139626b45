//! The `[model]` section scenario files and rig files share: what the engineer knows
//! of the drive and the chain from datasheets and CAD, as serde types (read and
//! written), and its one validation into a [`Model`].
//!
//! In a scenario every field may also be the word `"truth"`: the simulator's own
//! value, an oracle for testing a later stage. The validation takes those from
//! [`PlantFacts`] and records each as an [`Oracle`]; a rig file describes a real
//! drive and has no truth, so the word is refused there.

use flexsense_estimators::disturbance_observer::NominalActuator;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::sample::{CurrentTiming, SampleTiming, VelocityTiming};
use serde::{Deserialize, Serialize};

use crate::scenario::locate::{ScenarioError, Source};
use crate::setup::{AngleUnit, BasisTerm, Model, Oracle, OracleScope, PhysicalChain, SensorSpec};

/// The word `truth`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TruthWord {
    /// `"truth"`.
    Truth,
}

/// A model value, or (scenarios only) the word `"truth"`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum Field<T> {
    /// `"truth"`: the simulator's value (an oracle).
    Truth(TruthWord),
    /// The engineer's value.
    Value(T),
}

/// A value for every link, or one list entry per link.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum PerLink {
    /// The same value on every link.
    Uniform(f64),
    /// One value per link, motor side first.
    PerLink(Vec<f64>),
}

/// `[model]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// `[model.actuator]`: the nominal actuator and the regressor basis.
    pub actuator: ModelActuator,
    /// `[model.chain]`: inertias, stiffness ratios, priors.
    pub chain: ModelChain,
    /// `[model.sensors]`: the sensor figures the filters assume. Default: every field's default.
    #[serde(default)]
    pub sensors: ModelSensors,
}

/// `[model.actuator]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelActuator {
    /// Nominal rotor inertia `J_mo`, kg·m² (> 0). Required.
    pub inertia_kgm2: Field<f64>,
    /// Nominal mean torque constant `k_to`, N·m/A (> 0). Required.
    pub torque_constant_nm_per_a: Field<f64>,
    /// Pole pairs (≥ 1; ripple regressors act on the electrical angle). Default 4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pole_pairs: Option<Field<u32>>,
    /// Regressor basis of phase 1: any of `current`, `velocity`, `acceleration`, `coulomb`,
    /// `offset`, `ripple:<h>`, `cogging:<h>`. Default `["current", "velocity", "acceleration"]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub basis: Option<Field<Vec<String>>>,
    /// Velocity scale of the basis' smooth Coulomb term `tanh(ω/ω_s)`, rad/s (> 0). Default 0.01.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coulomb_velocity_scale_rad_per_s: Option<Field<f64>>,
}

/// Link stiffness ratios: `"uniform"`, `"truth"`, or one ratio per link.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum Ratios {
    /// `"uniform"` or `"truth"`.
    Word(RatioWord),
    /// `k_i / k_1` per link, the first 1.
    List(Vec<f64>),
}

/// The words of [`Ratios`].
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RatioWord {
    /// Every ratio 1.
    Uniform,
    /// The simulator's ratios (an oracle).
    Truth,
}

/// `[model.chain]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelChain {
    /// `J_1..J_n`, kg·m² (> 0; `[]`: the unloaded actuator). Required; as many as the
    /// plant's masses in a scenario. Phase 2 fits their total, keeping their shape.
    pub inertias_kgm2: Field<Vec<f64>>,
    /// `k_i / k_1` per link, each link on its own side (a design input): `"uniform"`, or a
    /// list whose first is 1. Default: the ratios of a per-link stiffness prior, else uniform.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness_ratios: Option<Ratios>,
    /// Prior link stiffness, N·m/rad (> 0; one number or one per link): the fallback when
    /// no phase identifies k, and the modes of shaped inputs. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness_nm_per_rad: Option<Field<PerLink>>,
    /// Prior link damping, N·m·s/rad (≥ 0): the fallback when no phase identifies B.
    /// Default: none (the fallback is then a 1 % damping ratio at the first mode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_nms_per_rad: Option<Field<PerLink>>,
    /// Gear ratio of each link (> 0; `r > 1` a reduction), an ideal gear between mass
    /// `l-1` and the link's spring. Every other chain value is on its own side; the
    /// estimators work on the chain referred to the motor. Default: every ratio 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gear_ratios: Option<Field<Vec<f64>>>,
    /// Stiffness of each mass to the fixed frame, N·m/rad (≥ 0; one number or one per
    /// mass). Only the Kalman methods model it. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_stiffness_nm_per_rad: Option<Field<PerLink>>,
    /// Viscous damping of each mass to the fixed frame (bearing drag), N·m·s/rad (≥ 0;
    /// one number or one per mass). Only the Kalman methods model it. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_damping_nms_per_rad: Option<Field<PerLink>>,
}

/// `[model.sensors]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct ModelSensors {
    /// A sensor preset's datasheet figures as the defaults below: `"ideal"` (no
    /// quantization, no noise, instantaneous velocity), `"lab"` (65536 counts, 5 mA and a
    /// 12-bit ±5 A ADC: 5.05 mA, backward difference), `"coarse"` (8000 counts, 20 mA and
    /// a 10-bit ±5 A ADC: 20.2 mA, backward difference). Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<ModelPreset>,
    /// Encoder resolution, counts per revolution (0: none). Default: the preset's, else 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_counts_per_rev: Option<Field<u64>>,
    /// Current-sensor noise, A RMS (≥ 0), quantization included. Default: the preset's, else 0.005.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_noise_std_a: Option<Field<f64>>,
    /// `"backward_difference"` (the velocity is `(θ_k - θ_{k-1})/T`) or `"instantaneous"`.
    /// Default: the preset's, else backward difference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Field<VelocityWord>>,
    /// `"zero_order_hold"` (the current is the command held over the sample) or `"sampled"`
    /// (a current loop filters it). Default zero-order hold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current: Option<Field<CurrentWord>>,
    /// The mass the main encoder (the log's `position`) sits on: 0 (default) the motor.
    /// Elsewhere, only the Kalman methods run, on known actuator and chain values.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_mass: Option<Field<usize>>,
    /// Sensors besides the motor's encoder and current, one table each
    /// (`[[model.sensors.extra]]`); the Kalman methods fuse them. Default: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra: Vec<ExtraSensorEntry>,
}

/// `[[model.sensors.extra]]`: a sensor besides the motor's encoder and current.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExtraSensorEntry {
    /// `type = "encoder"`: an encoder on `mass` (1-based; 0 the motor). Its log column
    /// is `mass<i>.position` (`motor.position`), in the unit of `log.position`.
    Encoder {
        /// The mass, 0..=n.
        mass: usize,
        /// Counts per revolution (0: none). Default: the main encoder's.
        #[serde(skip_serializing_if = "Option::is_none")]
        counts_per_rev: Option<u64>,
        /// Its log column's unit: `"counts"` (needs `counts_per_rev`), `"rad"`, `"deg"` or
        /// `"rev"`. Default: the log's `position` unit.
        #[serde(skip_serializing_if = "Option::is_none")]
        unit: Option<UnitWord>,
    },
    /// `type = "link_torque"`: a torque transducer on `link` (1-based; link `l` joins
    /// mass `l-1` and `l`) reading the spring's torque. Its log column is `link<l>.torque`.
    LinkTorque {
        /// The link, 1..=n.
        link: usize,
        /// Reading noise, N·m RMS (> 0; quantization included).
        noise_std_nm: f64,
        /// N·m per unit of the logged column (≠ 0). Default 1 (a column in N·m).
        #[serde(skip_serializing_if = "Option::is_none")]
        scale_nm_per_unit: Option<f64>,
    },
}

/// An angle unit of a log column.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum UnitWord {
    /// Whole encoder counts.
    Counts,
    /// Radians.
    Rad,
    /// Degrees.
    Deg,
    /// Revolutions.
    Rev,
}

/// Sensor presets of the model (datasheet figures).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ModelPreset {
    /// No quantization, no noise, instantaneous velocity.
    Ideal,
    /// 65536 counts, 5.05 mA, backward difference.
    Lab,
    /// 8000 counts, 20.2 mA, backward difference.
    Coarse,
}

/// How the logged velocity is timed.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum VelocityWord {
    /// Backward difference of the position.
    BackwardDifference,
    /// The velocity at the sample instant.
    Instantaneous,
}

/// How the logged current is timed.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CurrentWord {
    /// The command held over the sample.
    ZeroOrderHold,
    /// Sampled after a current loop.
    Sampled,
}

/// The simulator's values of every model field, for `"truth"` (a scenario's plant).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantFacts {
    /// True rotor inertia, kg·m².
    pub rotor_inertia: f64,
    /// True mean torque constant, N·m/A.
    pub torque_constant: f64,
    /// Pole pairs.
    pub pole_pairs: u32,
    /// A basis with every effect the plant has (Coulomb at its true velocity scale).
    pub basis: Vec<BasisTerm>,
    /// The true Coulomb velocity scale, rad/s.
    pub coulomb_velocity_scale: f64,
    /// True inertias, kg·m².
    pub inertias: Vec<f64>,
    /// True link stiffness, N·m/rad.
    pub stiffness: Vec<f64>,
    /// True link damping, N·m·s/rad.
    pub damping: Vec<f64>,
    /// True gear ratio of each link (1 without gears).
    pub gear_ratios: Vec<f64>,
    /// True ground stiffness per mass, N·m/rad (empty: none).
    pub ground_stiffness: Vec<f64>,
    /// True ground damping per mass, N·m·s/rad (empty: none).
    pub ground_damping: Vec<f64>,
    /// The encoder's resolution.
    pub encoder_counts_per_rev: Option<u64>,
    /// The mass the main encoder sits on (0: the motor).
    pub encoder_mass: usize,
    /// The current sensor's noise with its ADC step, A RMS.
    pub current_noise_std: f64,
    /// The sampling convention of the simulated drive.
    pub timing: SampleTiming,
}

/// The current noise of a sensor with noise `std` (A RMS) and an ADC of `bits` over
/// `±range` A (`√(σ² + q²/12)`, `q = range / 2^(bits-1)`), A RMS.
pub fn current_noise_with_adc(std: f64, adc: Option<(u32, f64)>) -> f64 {
    let q = adc.map_or(0.0, |(bits, range)| range / 2f64.powi(bits as i32 - 1));
    (std * std + q * q / 12.0).sqrt()
}

struct Check<'a, 'b> {
    src: &'a Source<'b>,
    truth: Option<&'a PlantFacts>,
    oracles: Vec<Oracle>,
}

impl Check<'_, '_> {
    fn err(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        self.src.field_error(path, message)
    }

    /// The value of a field, or the truth's (recorded as an oracle).
    fn resolve<T: Clone>(
        &mut self,
        path: &str,
        field: &Field<T>,
        scope: OracleScope,
        of_truth: impl FnOnce(&PlantFacts) -> T,
    ) -> Result<T, ScenarioError> {
        match field {
            Field::Value(v) => Ok(v.clone()),
            Field::Truth(_) => match self.truth {
                Some(t) => {
                    self.oracles.push(Oracle {
                        field: path.to_owned(),
                        scope,
                    });
                    Ok(of_truth(t))
                }
                None => Err(self.err(
                    path,
                    "\"truth\" is for scenarios (the simulator's value, an oracle); a rig file describes a real drive: give the value",
                )),
            },
        }
    }

    fn positive(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        if !v.is_finite() {
            return Err(self.err(path, format!("must be a finite number, got {v}")));
        }
        if v <= 0.0 {
            return Err(self.err(path, format!("must be > 0, got {v:e}")));
        }
        Ok(v)
    }

    fn non_negative(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        if !v.is_finite() {
            return Err(self.err(path, format!("must be a finite number, got {v}")));
        }
        if v < 0.0 {
            return Err(self.err(path, format!("must be >= 0, got {v:e}")));
        }
        Ok(v)
    }

    fn per_link(
        &self,
        path: &str,
        v: &PerLink,
        n: usize,
        zero_ok: bool,
    ) -> Result<Vec<f64>, ScenarioError> {
        let list = match v {
            PerLink::Uniform(x) => vec![*x; n],
            PerLink::PerLink(l) if l.len() == n => l.clone(),
            PerLink::PerLink(l) => {
                // Ground terms are per mass; the rest per link (as many).
                let per = if path.contains(".ground_") {
                    "mass"
                } else {
                    "link"
                };
                return Err(self.err(
                    path,
                    format!(
                        "expected one value per {per} ({n}, as many as model.chain.inertias_kgm2), got {}",
                        l.len()
                    ),
                ));
            }
        };
        for (i, x) in list.iter().enumerate() {
            let here = match v {
                PerLink::Uniform(_) => path.to_owned(),
                PerLink::PerLink(_) => format!("{path}[{i}]"),
            };
            if zero_ok {
                self.non_negative(&here, *x)?;
            } else {
                self.positive(&here, *x)?;
            }
        }
        Ok(list)
    }
}

/// Validate a `[model]` section (of the file `src`). `truth`: the plant's values, for a
/// scenario (`None` for a rig file, which refuses `"truth"`); `masses`: the number of
/// masses the model must have (the plant's), when known.
pub fn validate(
    src: &Source<'_>,
    m: &ModelSection,
    truth: Option<&PlantFacts>,
    masses: Option<usize>,
) -> Result<Model, ScenarioError> {
    let mut c = Check {
        src,
        truth,
        oracles: Vec::new(),
    };
    use OracleScope::*;

    // Actuator.
    let a = &m.actuator;
    let p = "model.actuator.inertia_kgm2";
    let inertia = c.resolve(p, &a.inertia_kgm2, Actuator, |t| t.rotor_inertia)?;
    let inertia = c.positive(p, inertia)?;
    let p = crate::setup::TORQUE_CONSTANT_FIELD;
    let kt = c.resolve(p, &a.torque_constant_nm_per_a, Actuator, |t| {
        t.torque_constant
    })?;
    let kt = c.positive(p, kt)?;
    if kt > flexsense_sim::config::MAX_TORQUE_CONSTANT {
        return Err(c.err(
            p,
            format!(
                "{kt:e} N·m/A: at most {:e} N·m/A (is a value off by orders of magnitude?)",
                flexsense_sim::config::MAX_TORQUE_CONSTANT
            ),
        ));
    }
    let p = "model.actuator.pole_pairs";
    let pole_pairs = match &a.pole_pairs {
        None => 4,
        Some(f) => c.resolve(p, f, Actuator, |t| t.pole_pairs)?,
    };
    if pole_pairs == 0 {
        return Err(c.err(p, "must be >= 1, got 0"));
    }
    let p = "model.actuator.coulomb_velocity_scale_rad_per_s";
    let scale = match &a.coulomb_velocity_scale_rad_per_s {
        None => 0.01,
        Some(f) => {
            let v = c.resolve(p, f, Actuator, |t| t.coulomb_velocity_scale)?;
            c.positive(p, v)?
        }
    };
    let p = "model.actuator.basis";
    let basis = match &a.basis {
        None => vec![
            BasisTerm::Current,
            BasisTerm::Velocity,
            BasisTerm::Acceleration,
        ],
        Some(Field::Truth(w)) => {
            c.resolve(p, &Field::<Vec<BasisTerm>>::Truth(*w), Actuator, |t| {
                t.basis.clone()
            })?
        }
        Some(Field::Value(names)) => {
            let mut out: Vec<BasisTerm> = Vec::new();
            for (i, name) in names.iter().enumerate() {
                let here = format!("{p}[{i}]");
                let term = BasisTerm::parse(name, scale).ok_or_else(|| {
                    c.err(
                        &here,
                        format!("unknown regressor {name:?}; known: {}", BasisTerm::FORMS),
                    )
                })?;
                if out.iter().any(|t| t.name() == term.name()) {
                    return Err(c.err(
                        &here,
                        format!("{name:?} is listed twice: its columns would be dependent"),
                    ));
                }
                out.push(term);
            }
            out
        }
    };

    // Chain.
    let ch = &m.chain;
    let p = "model.chain.inertias_kgm2";
    let inertias = c.resolve(p, &ch.inertias_kgm2, Chain, |t| t.inertias.clone())?;
    if inertias.len() > flexsense_sim::MAX_MASSES {
        return Err(c.src.field_error(
            p,
            format!(
                "{} masses: at most {}",
                inertias.len(),
                flexsense_sim::MAX_MASSES
            ),
        ));
    }
    for (i, j) in inertias.iter().enumerate() {
        c.positive(&format!("{p}[{i}]"), *j)?;
    }
    let n = inertias.len();
    if let Some(expected) = masses
        && n != expected
    {
        return Err(c.err(
            p,
            format!(
                "the model has {n} masses and the plant {expected}: give one inertia per plant mass"
            ),
        ));
    }
    let p = "model.chain.stiffness_ratios";
    let mut ratios = match &ch.stiffness_ratios {
        None | Some(Ratios::Word(RatioWord::Uniform)) => vec![1.0; n],
        Some(Ratios::Word(RatioWord::Truth)) => {
            c.resolve(p, &Field::<Vec<f64>>::Truth(TruthWord::Truth), Chain, |t| {
                let k1 = t.stiffness.first().copied().unwrap_or(1.0);
                t.stiffness.iter().map(|k| k / k1).collect()
            })?
        }
        Some(Ratios::List(r)) => {
            if r.len() != n {
                return Err(c.err(
                    p,
                    format!("needs one ratio per link ({n}), got {}", r.len()),
                ));
            }
            for (i, v) in r.iter().enumerate() {
                c.positive(&format!("{p}[{i}]"), *v)?;
            }
            if n > 0 && r[0] != 1.0 {
                return Err(c.err(
                    &format!("{p}[0]"),
                    format!("ratios are k_i / k_1, so the first must be 1, got {}", r[0]),
                ));
            }
            r.clone()
        }
    };
    let mut prior = |path: &str,
                     f: &Option<Field<PerLink>>,
                     zero_ok: bool,
                     of_truth: fn(&PlantFacts) -> Vec<f64>|
     -> Result<Option<Vec<f64>>, ScenarioError> {
        match f {
            None => Ok(None),
            Some(_) if n == 0 => Err(c.err(path, "the chain has no links (no masses)")),
            Some(f) => {
                let v = c.resolve(path, f, Chain, |t| PerLink::PerLink(of_truth(t)))?;
                c.per_link(path, &v, n, zero_ok).map(Some)
            }
        }
    };
    let stiffness_prior = prior(
        "model.chain.stiffness_nm_per_rad",
        &ch.stiffness_nm_per_rad,
        false,
        |t| t.stiffness.clone(),
    )?;
    let damping_prior = prior(
        "model.chain.damping_nms_per_rad",
        &ch.damping_nms_per_rad,
        true,
        |t| t.damping.clone(),
    )?;
    // Without ratios, a per-link stiffness prior gives them (it is the better design
    // input than "uniform", which would contradict it: with gears, badly).
    if let (None, Some(k)) = (&ch.stiffness_ratios, &stiffness_prior)
        && let Some(&k1) = k.first()
    {
        ratios = k.iter().map(|x| x / k1).collect();
    }
    let ground_stiffness = prior(
        "model.chain.ground_stiffness_nm_per_rad",
        &ch.ground_stiffness_nm_per_rad,
        true,
        |t| {
            if t.ground_stiffness.is_empty() {
                vec![0.0; t.inertias.len()]
            } else {
                t.ground_stiffness.clone()
            }
        },
    )?
    .unwrap_or_default();
    let ground_damping = prior(
        "model.chain.ground_damping_nms_per_rad",
        &ch.ground_damping_nms_per_rad,
        true,
        |t| {
            if t.ground_damping.is_empty() {
                vec![0.0; t.inertias.len()]
            } else {
                t.ground_damping.clone()
            }
        },
    )?
    .unwrap_or_default();
    let p = "model.chain.gear_ratios";
    let gear_ratios = match &ch.gear_ratios {
        None => vec![1.0; n],
        Some(f) => {
            let r = c.resolve(p, f, Chain, |t| t.gear_ratios.clone())?;
            if r.len() != n {
                return Err(c.err(
                    p,
                    format!(
                        "expected one ratio per link ({n}, as many as model.chain.inertias_kgm2), got {}",
                        r.len()
                    ),
                ));
            }
            for (i, v) in r.iter().enumerate() {
                c.positive(&format!("{p}[{i}]"), *v)?;
            }
            r
        }
    };
    let physical = PhysicalChain {
        gear_ratios,
        inertias,
        stiffness_ratios: ratios,
        stiffness_prior,
        damping_prior,
        ground_stiffness,
        ground_damping,
    };
    rate_bound(&c, inertia, &physical)?;
    let referred = refer(&physical);

    // Sensors.
    let s = &m.sensors;
    let (mut counts, mut noise, mut velocity) = match s.preset {
        None => (None, 5e-3, VelocityTiming::BackwardDifference),
        Some(ModelPreset::Ideal) => (None, 0.0, VelocityTiming::Instantaneous),
        Some(ModelPreset::Lab) => (
            Some(65_536),
            current_noise_with_adc(5e-3, Some((12, 5.0))),
            VelocityTiming::BackwardDifference,
        ),
        Some(ModelPreset::Coarse) => (
            Some(8_000),
            current_noise_with_adc(20e-3, Some((10, 5.0))),
            VelocityTiming::BackwardDifference,
        ),
    };
    if let Some(f) = &s.encoder_counts_per_rev {
        let p = "model.sensors.encoder_counts_per_rev";
        let v = c.resolve(p, f, Sensors, |t| t.encoder_counts_per_rev.unwrap_or(0))?;
        counts = match v {
            0 => None,
            1 => return Err(c.err(p, "must be 0 (none) or >= 2, got 1")),
            v => Some(v),
        };
    }
    if let Some(f) = &s.current_noise_std_a {
        let p = "model.sensors.current_noise_std_a";
        let v = c.resolve(p, f, Sensors, |t| t.current_noise_std)?;
        noise = c.non_negative(p, v)?;
    }
    if let Some(f) = &s.velocity {
        let v = c.resolve("model.sensors.velocity", f, Actuator, |t| {
            match t.timing.velocity {
                VelocityTiming::BackwardDifference => VelocityWord::BackwardDifference,
                VelocityTiming::Instantaneous => VelocityWord::Instantaneous,
            }
        })?;
        velocity = match v {
            VelocityWord::BackwardDifference => VelocityTiming::BackwardDifference,
            VelocityWord::Instantaneous => VelocityTiming::Instantaneous,
        };
    }
    let current = match &s.current {
        None => CurrentTiming::ZeroOrderHold,
        Some(f) => match c.resolve("model.sensors.current", f, Actuator, |t| {
            match t.timing.current {
                CurrentTiming::ZeroOrderHold => CurrentWord::ZeroOrderHold,
                CurrentTiming::Sampled => CurrentWord::Sampled,
            }
        })? {
            CurrentWord::ZeroOrderHold => CurrentTiming::ZeroOrderHold,
            CurrentWord::Sampled => CurrentTiming::Sampled,
        },
    };
    let p = "model.sensors.encoder_mass";
    let encoder_mass = match &s.encoder_mass {
        None => 0,
        Some(f) => c.resolve(p, f, Sensors, |t| t.encoder_mass)?,
    };
    if encoder_mass > n {
        return Err(c.err(
            p,
            format!("the chain has {n} masses (0 is the motor), got {encoder_mass}"),
        ));
    }
    let mut extra_sensors: Vec<SensorSpec> = Vec::new();
    for (i, e) in s.extra.iter().enumerate() {
        let here = format!("model.sensors.extra[{i}]");
        let spec = match *e {
            ExtraSensorEntry::Encoder {
                mass,
                counts_per_rev,
                unit,
            } => {
                if mass > n {
                    return Err(c.err(
                        &format!("{here}.mass"),
                        format!("the chain has {n} masses (0 is the motor), got {mass}"),
                    ));
                }
                let counts_per_rev = match counts_per_rev {
                    None => counts,
                    Some(0) => None,
                    Some(1) => {
                        return Err(c.err(
                            &format!("{here}.counts_per_rev"),
                            "must be 0 (none) or >= 2, got 1",
                        ));
                    }
                    Some(v) => Some(v),
                };
                let unit = unit.map(|u| match u {
                    UnitWord::Counts => AngleUnit::Counts,
                    UnitWord::Rad => AngleUnit::Rad,
                    UnitWord::Deg => AngleUnit::Deg,
                    UnitWord::Rev => AngleUnit::Rev,
                });
                if unit == Some(AngleUnit::Counts) && counts_per_rev.is_none() {
                    return Err(c.err(
                        &format!("{here}.unit"),
                        "\"counts\" needs the encoder's counts_per_rev (0 here means none)",
                    ));
                }
                SensorSpec::Encoder {
                    mass,
                    counts_per_rev,
                    unit,
                }
            }
            ExtraSensorEntry::LinkTorque {
                link,
                noise_std_nm,
                scale_nm_per_unit,
            } => {
                if link == 0 || link > n {
                    return Err(c.err(
                        &format!("{here}.link"),
                        format!(
                            "links are numbered 1..={n} (link l joins mass l-1 and l), got {link}"
                        ),
                    ));
                }
                let noise_std = c.positive(&format!("{here}.noise_std_nm"), noise_std_nm)?;
                let scale = scale_nm_per_unit.unwrap_or(1.0);
                if !scale.is_finite() || scale == 0.0 {
                    return Err(c.err(
                        &format!("{here}.scale_nm_per_unit"),
                        format!("must be a finite, non-zero number, got {scale}"),
                    ));
                }
                SensorSpec::LinkTorque {
                    link,
                    noise_std,
                    scale,
                }
            }
        };
        if let Some(j) = extra_sensors
            .iter()
            .position(|o| o.column() == spec.column())
        {
            return Err(c.err(
                &here,
                format!(
                    "the same sensor as model.sensors.extra[{j}] ({}): list each once",
                    spec.column()
                ),
            ));
        }
        extra_sensors.push(spec);
    }
    Ok(Model {
        nominal: NominalActuator {
            inertia,
            torque_constant: kt,
        },
        pole_pairs,
        basis,
        inertias: referred.inertias,
        stiffness_ratios: referred.stiffness_ratios,
        stiffness_prior: referred.stiffness_prior,
        damping_prior: referred.damping_prior,
        ground_stiffness: referred.ground_stiffness,
        ground_damping: referred.ground_damping,
        physical,
        timing: SampleTiming { current, velocity },
        encoder_counts_per_rev: counts,
        current_noise_std: noise,
        encoder_mass,
        extra_sensors,
        oracles: c.oracles,
    })
}

/// Refuse a model whose fastest rate (the simulator's bound: each body's `√(Σk/J)` and
/// `ΣB/J` with the stiffness and damping priors, gears referred) is not finite or above
/// [`flexsense_sim::MAX_RATE`], at the field that sets it: the estimators discretise the
/// model exactly, and a stiffness typed 1e20 would otherwise reach them as a Riccati
/// equation that does not converge or a shaper with no mode to shape for. Without a
/// stiffness prior the links count with their damping alone.
fn rate_bound(c: &Check<'_, '_>, rotor: f64, chain: &PhysicalChain) -> Result<(), ScenarioError> {
    let n = chain.inertias.len();
    let prior = |v: &Option<Vec<f64>>, i: usize| v.as_ref().map_or(0.0, |v| v[i]);
    let sim_chain = flexsense_sim::Chain {
        links: (0..n)
            .map(|i| flexsense_sim::Link {
                stiffness: prior(&chain.stiffness_prior, i),
                damping: prior(&chain.damping_prior, i),
            })
            .collect(),
        inertias: chain.inertias.clone(),
        gear_ratios: chain.gear_ratios.clone(),
        ground: ground_terms(&chain.ground_stiffness, &chain.ground_damping),
    };
    model_rate(rotor, &sim_chain).map_err(|(field, message)| c.err(&field, message))
}

/// A model's chain (`rotor` the datasheet rotor inertia) against the simulator's rate
/// bound, on a bare actuator (no friction, ripple or current loop: the model has none):
/// `Err((field, message))`, both in the file's words.
fn model_rate(rotor: f64, chain: &flexsense_sim::Chain) -> Result<(), (String, String)> {
    let actuator = flexsense_sim::Actuator {
        inertia: rotor,
        torque_constant: 1.0,
        pole_pairs: 1,
        ripple: Vec::new(),
        cogging: Vec::new(),
        friction: flexsense_sim::Friction::default(),
        current_loop_bandwidth: None,
        input: flexsense_sim::ActuatorInput::Current,
    };
    flexsense_sim::rate_bound_of("model", &actuator, chain).map_err(|e| {
        let words = |t: &str| crate::scenario::convert::scenario_words(t, "model");
        (words(e.field()), words(&e.reason()))
    })
}

/// Refuse known chain values (`known` = `{field}.stiffness_nm_per_rad` and
/// `damping_nms_per_rad`, `stiffness` and `damping` referred to the motor as the model's
/// chain is) that give the model's chain a fastest rate above
/// [`flexsense_sim::MAX_RATE`], as [`validate`] refuses its priors: at the known value
/// that sets it (or the model's inertia, when a mass is what is too light).
pub fn known_rate_bound(
    src: &Source<'_>,
    model: &Model,
    stiffness: &[f64],
    damping: &[f64],
    known: &str,
) -> Result<(), ScenarioError> {
    let p = ChainParameters {
        inertias: model.inertias.clone(),
        stiffness: stiffness.to_vec(),
        damping: damping.to_vec(),
    };
    let chain = modal_chain(&p, &model.ground_stiffness, &model.ground_damping);
    model_rate(model.nominal.inertia, &chain).map_err(|(field, message)| {
        let words = |t: &str| {
            t.replace(
                "model.chain.stiffness_nm_per_rad",
                &format!("{known}.stiffness_nm_per_rad"),
            )
            .replace(
                "model.chain.damping_nms_per_rad",
                &format!("{known}.damping_nms_per_rad"),
            )
        };
        src.field_error(&words(&field), words(&message))
    })
}

/// One ground spring-damper per mass for the simulator's chain (a missing term is 0;
/// none at all when both lists are empty).
fn ground_terms(stiffness: &[f64], damping: &[f64]) -> Vec<flexsense_sim::Ground> {
    (0..stiffness.len().max(damping.len()))
        .map(|i| flexsense_sim::Ground {
            stiffness: stiffness.get(i).copied().unwrap_or(0.0),
            damping: damping.get(i).copied().unwrap_or(0.0),
        })
        .collect()
}

/// The simulator's chain with the parameters `p` (referred to the motor side) and the
/// ground terms per mass: what the model's modes are computed on (the shaped inputs'
/// design, the run log's rigid-body balance).
pub fn modal_chain(
    p: &ChainParameters,
    ground_stiffness: &[f64],
    ground_damping: &[f64],
) -> flexsense_sim::Chain {
    flexsense_sim::Chain {
        links: p
            .stiffness
            .iter()
            .zip(&p.damping)
            .map(|(&stiffness, &damping)| flexsense_sim::Link { stiffness, damping })
            .collect(),
        inertias: p.inertias.clone(),
        gear_ratios: Vec::new(),
        ground: ground_terms(ground_stiffness, ground_damping),
    }
}

/// The chain referred to the motor side (the [`Model`]'s fields; see its docs): with
/// `G_i` the product of the ratios up to mass `i`, `J_i/G_i²`, `k_l/G_l²` (so the
/// ratios `r_l G_1²/G_l²`), `B_l/G_l²`, ground terms `/G_i²`. Without gears, `chain`
/// value for value.
pub fn refer(chain: &PhysicalChain) -> PhysicalChain {
    let g = chain.cumulative_ratios();
    if !chain.is_geared() {
        return PhysicalChain {
            gear_ratios: vec![1.0; g.len()],
            ..chain.clone()
        };
    }
    let scale = |v: &[f64]| -> Vec<f64> { v.iter().zip(&g).map(|(x, gi)| x / (gi * gi)).collect() };
    let g1 = g.first().copied().unwrap_or(1.0);
    PhysicalChain {
        gear_ratios: vec![1.0; g.len()],
        inertias: scale(&chain.inertias),
        stiffness_ratios: chain
            .stiffness_ratios
            .iter()
            .zip(&g)
            .map(|(r, gi)| r * (g1 * g1) / (gi * gi))
            .collect(),
        stiffness_prior: chain.stiffness_prior.as_deref().map(scale),
        damping_prior: chain.damping_prior.as_deref().map(scale),
        ground_stiffness: scale(&chain.ground_stiffness),
        ground_damping: scale(&chain.ground_damping),
    }
}

/// The `[model]` section of a validated model, every field an explicit value (the inverse
/// of [`validate`] for a model without oracles; rig files are written with it).
pub fn section_of(model: &Model) -> ModelSection {
    let coulomb = model.basis.iter().find_map(|b| match b {
        BasisTerm::Coulomb(s) => Some(*s),
        _ => None,
    });
    let per_link = |v: &Option<Vec<f64>>| v.clone().map(|l| Field::Value(PerLink::PerLink(l)));
    let ph = &model.physical;
    let per_mass =
        |v: &Vec<f64>| (!v.is_empty()).then(|| Field::Value(PerLink::PerLink(v.clone())));
    ModelSection {
        actuator: ModelActuator {
            inertia_kgm2: Field::Value(model.nominal.inertia),
            torque_constant_nm_per_a: Field::Value(model.nominal.torque_constant),
            pole_pairs: Some(Field::Value(model.pole_pairs)),
            basis: Some(Field::Value(model.basis.iter().map(|b| b.name()).collect())),
            coulomb_velocity_scale_rad_per_s: coulomb.map(Field::Value),
        },
        chain: ModelChain {
            inertias_kgm2: Field::Value(ph.inertias.clone()),
            stiffness_ratios: Some(Ratios::List(ph.stiffness_ratios.clone()))
                .filter(|_| !ph.inertias.is_empty()),
            stiffness_nm_per_rad: per_link(&ph.stiffness_prior),
            damping_nms_per_rad: per_link(&ph.damping_prior),
            gear_ratios: ph.is_geared().then(|| Field::Value(ph.gear_ratios.clone())),
            ground_stiffness_nm_per_rad: per_mass(&ph.ground_stiffness),
            ground_damping_nms_per_rad: per_mass(&ph.ground_damping),
        },
        sensors: ModelSensors {
            preset: None,
            encoder_counts_per_rev: Some(Field::Value(model.encoder_counts_per_rev.unwrap_or(0))),
            current_noise_std_a: Some(Field::Value(model.current_noise_std)),
            velocity: Some(Field::Value(match model.timing.velocity {
                VelocityTiming::BackwardDifference => VelocityWord::BackwardDifference,
                VelocityTiming::Instantaneous => VelocityWord::Instantaneous,
            })),
            current: Some(Field::Value(match model.timing.current {
                CurrentTiming::ZeroOrderHold => CurrentWord::ZeroOrderHold,
                CurrentTiming::Sampled => CurrentWord::Sampled,
            })),
            encoder_mass: (model.encoder_mass != 0).then_some(Field::Value(model.encoder_mass)),
            extra: model
                .extra_sensors
                .iter()
                .map(|e| match *e {
                    SensorSpec::Encoder {
                        mass,
                        counts_per_rev,
                        unit,
                    } => ExtraSensorEntry::Encoder {
                        mass,
                        counts_per_rev: Some(counts_per_rev.unwrap_or(0)),
                        unit: unit.map(|u| match u {
                            AngleUnit::Counts => UnitWord::Counts,
                            AngleUnit::Rad => UnitWord::Rad,
                            AngleUnit::Deg => UnitWord::Deg,
                            AngleUnit::Rev => UnitWord::Rev,
                        }),
                    },
                    SensorSpec::LinkTorque {
                        link,
                        noise_std,
                        scale,
                    } => ExtraSensorEntry::LinkTorque {
                        link,
                        noise_std_nm: noise_std,
                        scale_nm_per_unit: Some(scale),
                    },
                })
                .collect(),
        },
    }
}
