//! Rig files: what the estimators are told about a real drive and chain when they run on
//! measured logs (`flexsense estimate`), in place of a scenario's plant.
//!
//! TOML, SI units, unknown fields refused, errors located like a scenario's (file, line,
//! column, field path, "did you mean"); the README describes every field. A rig file holds
//! no truth: the nominal actuator, the known inertias and link stiffness ratios (design
//! inputs), the encoder and the sampling, how each identification phase is done, and the
//! estimator settings. [`Rig::of_plan`] writes the rig of a simulated scenario
//! (`flexsense run --export-logs`), [`Rig::to_toml`] renders it so that [`parse`] gives the
//! same settings back bit for bit.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use flexsense_estimators::actuator_identification::Regressor;
use flexsense_estimators::disturbance_observer::NominalActuator;
use flexsense_estimators::sample::{CurrentTiming, SampleTiming, VelocityTiming};
use serde::Deserialize;

use crate::experiment::{self, ActuatorPhase, IDENTIFICATION_BANDWIDTH, Settings};
use crate::logs::{Encoder, LogSpec};
use crate::scenario::convert::{
    ActuatorPlan, AnchorPlan, BasisTerm, ChainFitSpec, ChainPlan, KalmanDefaults, KalmanPlan, Plan,
    estimator_settings, kalman_plan,
};
use crate::scenario::file::{DifferentiatorSpec, KalmanSpec, ModeChoice};
use crate::scenario::locate::{ScenarioError, Source};
use flexsense_estimators::kalman::{GainMode, TorqueModel};

// ---------------------------------------------------------------- file format

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    rig: RigSection,
    actuator: ActuatorSection,
    chain: ChainSection,
    sensors: SensorsSection,
    #[serde(default)]
    identification: IdentificationSection,
    #[serde(default)]
    run: RunSection,
    #[serde(default)]
    estimators: EstimatorsSection,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigSection {
    name: String,
    #[serde(default)]
    description: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuatorSection {
    inertia_kgm2: f64,
    torque_constant_nm_per_a: f64,
    #[serde(default = "default_pole_pairs")]
    pole_pairs: u32,
}

fn default_pole_pairs() -> u32 {
    4
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainSection {
    inertias_kgm2: Vec<f64>,
    stiffness_ratios: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum EncoderWord {
    Counts,
    Rad,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum VelocityWord {
    #[default]
    BackwardDifference,
    Instantaneous,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum CurrentWord {
    #[default]
    ZeroOrderHold,
    Sampled,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorsSection {
    sample_period_s: f64,
    #[serde(default = "default_tolerance")]
    sample_tolerance: f64,
    encoder: EncoderWord,
    encoder_counts_per_rev: Option<u64>,
    #[serde(default)]
    velocity: VelocityWord,
    #[serde(default)]
    current: CurrentWord,
}

fn default_tolerance() -> f64 {
    0.01
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct IdentificationSection {
    actuator: Option<ActuatorIdentSection>,
    chain: Option<ChainIdentSection>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum KnownActuatorWord {
    Nominal,
    Values,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TermValue {
    term: String,
    value: f64,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum AnchorSection {
    Word(AnchorWord),
    Value(AnchorValue),
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum AnchorWord {
    Nominal,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AnchorValue {
    torque_constant_nm_per_a: Option<f64>,
    inertia_kgm2: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuatorIdentSection {
    known: Option<KnownActuatorWord>,
    values: Option<Vec<TermValue>>,
    settle_s: Option<f64>,
    basis: Option<Vec<String>>,
    anchor: Option<AnchorSection>,
    coulomb_velocity_scale_rad_per_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum PerLink {
    One(f64),
    List(Vec<f64>),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct KnownChain {
    stiffness_nm_per_rad: PerLink,
    damping_nms_per_rad: PerLink,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum FitWord {
    TimeDomain,
    Phasor,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainIdentSection {
    known: Option<KnownChain>,
    settle_s: Option<f64>,
    use_mode: Option<ModeChoice>,
    fit: Option<FitWord>,
    lines_rad_per_s: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunSection {
    #[serde(default = "default_run_settle")]
    settle_s: f64,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            settle_s: default_run_settle(),
        }
    }
}

fn default_run_settle() -> f64 {
    1.0
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct EstimatorsSection {
    bandwidth_rad_per_s: Option<f64>,
    differentiator: Option<DifferentiatorSpec>,
    methods: Option<Vec<String>>,
    kalman: Option<KalmanSpec>,
}

/// The current noise the Kalman method assumes on a rig whose file does not say, A RMS.
pub const RIG_CURRENT_NOISE_DEFAULT: f64 = 5e-3;

// ---------------------------------------------------------------- validated rig

/// How phase 1 is done on a rig.
#[derive(Debug, Clone, PartialEq)]
pub enum ActuatorSetup {
    /// The nominal model is taken as exact (no log).
    Nominal,
    /// Known parameter variation (no log): these regressors at these values, SI units.
    Known {
        /// The terms.
        regressors: Vec<Regressor>,
        /// Their values.
        values: Vec<f64>,
    },
    /// Fitted to the unloaded log.
    Measured {
        /// Settling time excluded from the fit, s.
        settle: f64,
        /// Regressor basis.
        basis: Vec<BasisTerm>,
        /// Scale anchor.
        anchor: AnchorPlan,
    },
}

/// How phase 2 is done on a rig.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainSetup {
    /// Known per-link values (no log).
    Known {
        /// `k_i`, N·m/rad.
        stiffness: Vec<f64>,
        /// `B_i`, N·m·s/rad.
        damping: Vec<f64>,
    },
    /// Fitted to the rigid-band log (`extra_fits` empty: a rig fits it once).
    Measured(ChainFitSpec),
}

/// Which log a [`LogSpec`] is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogKind {
    /// Phase 1, the unloaded actuator.
    Unloaded,
    /// Phase 2, the rigid-band excitation.
    Rigid,
    /// The main run.
    Run,
}

/// A rig file, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Rig name (letters, digits, `_`, `-`): the report's `scenario` and the recording's name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// What the estimators are told.
    pub settings: Settings,
    /// Phase 1.
    pub actuator: ActuatorSetup,
    /// Phase 2 (`None` for an unloaded actuator).
    pub chain: Option<ChainSetup>,
    /// Unit of the logs' position column.
    pub encoder: Encoder,
    /// Accepted relative sampling jitter `|Δt - T| / T`.
    pub tolerance: f64,
    /// The summary's RMS values skip the run log's first `settle` seconds.
    pub settle: f64,
    /// The `kalman` method's tuning (`[estimators.kalman]`).
    pub kalman: KalmanPlan,
}

/// Read and validate a rig file.
pub fn load(path: &Path) -> Result<Rig, ScenarioError> {
    let bytes = std::fs::read(path).map_err(|e| ScenarioError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        field: None,
        message: format!("cannot read the rig file: {e}"),
        hint: None,
    })?;
    let text = String::from_utf8(bytes).map_err(|_| ScenarioError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        field: None,
        message: "not UTF-8 text: is this a binary file?".into(),
        hint: None,
    })?;
    parse(path, &text)
}

/// Parse and validate rig text (the contents of `path`, named in messages).
pub fn parse(path: &Path, text: &str) -> Result<Rig, ScenarioError> {
    let src = Source::new(path, text);
    if let Some(e) = src.syntax_error() {
        return Err(e);
    }
    let f: RigFile = toml::from_str(text).map_err(|e| src.from_toml_error(&e))?;
    convert(&src, f)
}

fn positive(src: &Source<'_>, path: &str, v: f64) -> Result<f64, ScenarioError> {
    if !v.is_finite() || v <= 0.0 {
        return Err(src.field_error(path, format!("must be a finite number > 0, got {v:e}")));
    }
    Ok(v)
}

fn non_negative(src: &Source<'_>, path: &str, v: f64) -> Result<f64, ScenarioError> {
    if !v.is_finite() || v < 0.0 {
        return Err(src.field_error(path, format!("must be a finite number >= 0, got {v:e}")));
    }
    Ok(v)
}

fn convert(src: &Source<'_>, f: RigFile) -> Result<Rig, ScenarioError> {
    let name = &f.rig.name;
    if name.is_empty()
        || name.len() > 100
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(src.field_error(
            "rig.name",
            format!("must be 1-100 letters, digits, `_` or `-`, got {name:?}"),
        ));
    }
    let nominal = NominalActuator {
        inertia: positive(src, "actuator.inertia_kgm2", f.actuator.inertia_kgm2)?,
        torque_constant: positive(
            src,
            "actuator.torque_constant_nm_per_a",
            f.actuator.torque_constant_nm_per_a,
        )?,
    };
    if f.actuator.pole_pairs == 0 {
        return Err(src.field_error("actuator.pole_pairs", "must be >= 1"));
    }
    let inertias = f.chain.inertias_kgm2.clone();
    for (i, j) in inertias.iter().enumerate() {
        positive(src, &format!("chain.inertias_kgm2[{i}]"), *j)?;
    }
    let n = inertias.len();
    let ratios = match &f.chain.stiffness_ratios {
        None => vec![1.0; n],
        Some(r) => {
            if r.len() != n {
                return Err(src.field_error(
                    "chain.stiffness_ratios",
                    format!("needs one ratio per link ({n}), got {}", r.len()),
                ));
            }
            for (i, v) in r.iter().enumerate() {
                positive(src, &format!("chain.stiffness_ratios[{i}]"), *v)?;
            }
            if n > 0 && r[0] != 1.0 {
                return Err(src.field_error(
                    "chain.stiffness_ratios[0]",
                    format!("ratios are k_i / k_1, so the first must be 1, got {}", r[0]),
                ));
            }
            r.clone()
        }
    };

    let s = &f.sensors;
    let dt = positive(src, "sensors.sample_period_s", s.sample_period_s)?;
    let tolerance = positive(src, "sensors.sample_tolerance", s.sample_tolerance)?;
    if tolerance >= 0.5 {
        return Err(src.field_error(
            "sensors.sample_tolerance",
            format!("must be < 0.5 (a relative jitter of the sample period), got {tolerance}"),
        ));
    }
    if IDENTIFICATION_BANDWIDTH * dt > 1.0 {
        return Err(src.field_error(
            "sensors.sample_period_s",
            format!(
                "{dt} s is too long for the identification observers ({IDENTIFICATION_BANDWIDTH} rad/s: g·dt > 1)"
            ),
        ));
    }
    let encoder = match (s.encoder, s.encoder_counts_per_rev) {
        (EncoderWord::Counts, Some(c)) if c >= 2 => Encoder::Counts(c),
        (EncoderWord::Counts, Some(c)) => {
            return Err(src.field_error(
                "sensors.encoder_counts_per_rev",
                format!("must be >= 2, got {c}"),
            ));
        }
        (EncoderWord::Counts, None) => {
            return Err(src.field_error(
                "sensors.encoder",
                "\"counts\" needs sensors.encoder_counts_per_rev",
            ));
        }
        (EncoderWord::Rad, Some(_)) => {
            return Err(src.field_error(
                "sensors.encoder_counts_per_rev",
                "given with sensors.encoder = \"rad\": the position column is in radians, so the count would be unused",
            ));
        }
        (EncoderWord::Rad, None) => Encoder::Rad,
    };
    let timing = SampleTiming {
        current: match s.current {
            CurrentWord::ZeroOrderHold => CurrentTiming::ZeroOrderHold,
            CurrentWord::Sampled => CurrentTiming::Sampled,
        },
        velocity: match s.velocity {
            VelocityWord::BackwardDifference => VelocityTiming::BackwardDifference,
            VelocityWord::Instantaneous => VelocityTiming::Instantaneous,
        },
    };

    // Phase 1.
    let actuator = match &f.identification.actuator {
        None => ActuatorSetup::Measured {
            settle: 0.5,
            basis: vec![
                BasisTerm::Current,
                BasisTerm::Velocity,
                BasisTerm::Acceleration,
            ],
            anchor: AnchorPlan::Nominal,
        },
        Some(a) => actuator_setup(src, a)?,
    };

    // Phase 2.
    let chain = match (&f.identification.chain, n) {
        (Some(_), 0) => {
            return Err(src.field_error(
                "identification.chain",
                "the chain has no masses (chain.inertias_kgm2 = []): there is nothing to identify",
            ));
        }
        (_, 0) => None,
        (None, _) => Some(ChainSetup::Measured(ChainFitSpec {
            settle: 1.0,
            use_mode: ModeChoice::Corrected,
            phasor_lines: None,
            extra_fits: Vec::new(),
        })),
        (Some(c), _) => Some(chain_setup(src, c, n)?),
    };

    // Run and estimators.
    let settle = non_negative(src, "run.settle_s", f.run.settle_s)?;
    let e = &f.estimators;
    let (bandwidth, differentiator, methods) = estimator_settings(
        src,
        e.bandwidth_rad_per_s,
        e.differentiator.as_ref(),
        e.methods.as_deref(),
        dt,
    )?;
    let methods = methods.unwrap_or_else(|| {
        if n > 0 {
            vec!["paper".to_owned(), "rigid".to_owned()]
        } else {
            Vec::new()
        }
    });
    if n == 0 && methods.iter().any(|m| m == "kalman") {
        return Err(src.field_error(
            "estimators.methods",
            "method \"kalman\" needs a chain with at least one mass",
        ));
    }
    let kalman = kalman_plan(
        src,
        e.kalman.as_ref(),
        KalmanDefaults {
            encoder_counts_per_rev: match encoder {
                Encoder::Counts(c) => Some(c),
                Encoder::Rad => None,
            },
            current_noise_std: RIG_CURRENT_NOISE_DEFAULT,
        },
        n,
        settle,
    )?;
    Ok(Rig {
        name: name.clone(),
        description: f.rig.description.clone(),
        settings: Settings {
            sample_period: dt,
            nominal,
            timing,
            pole_pairs: f.actuator.pole_pairs,
            inertias,
            stiffness_ratios: ratios,
            bandwidth,
            differentiator,
            methods,
        },
        actuator,
        chain,
        encoder,
        tolerance,
        settle,
        kalman,
    })
}

fn actuator_setup(
    src: &Source<'_>,
    a: &ActuatorIdentSection,
) -> Result<ActuatorSetup, ScenarioError> {
    let pre = "identification.actuator";
    let scale = match a.coulomb_velocity_scale_rad_per_s {
        None => 0.01,
        Some(v) => positive(src, &format!("{pre}.coulomb_velocity_scale_rad_per_s"), v)?,
    };
    let measured_only = [
        ("settle_s", a.settle_s.is_some()),
        ("basis", a.basis.is_some()),
        ("anchor", a.anchor.is_some()),
    ];
    match a.known {
        Some(word) => {
            if let Some((field, _)) = measured_only.iter().find(|(_, set)| *set) {
                return Err(src.field_error(
                    &format!("{pre}.{field}"),
                    "only for a measured phase: remove it or the `known` line",
                ));
            }
            match (word, &a.values) {
                (KnownActuatorWord::Nominal, None) => Ok(ActuatorSetup::Nominal),
                (KnownActuatorWord::Nominal, Some(_)) => Err(src.field_error(
                    &format!("{pre}.values"),
                    "given with known = \"nominal\"; use known = \"values\"",
                )),
                (KnownActuatorWord::Values, None) => Err(src.field_error(
                    &format!("{pre}.known"),
                    "known = \"values\" needs a `values = [{ term = .., value = .. }]` list",
                )),
                (KnownActuatorWord::Values, Some(list)) => {
                    let mut regressors = Vec::new();
                    let mut values = Vec::new();
                    for (i, tv) in list.iter().enumerate() {
                        let here = format!("{pre}.values[{i}]");
                        let r = regressor_of(&tv.term, scale).ok_or_else(|| {
                            src.field_error(
                                &format!("{here}.term"),
                                format!(
                                    "unknown term {:?}; known: inertia_mismatch, viscous_friction, coulomb_friction, torque_constant_error, ripple<h>_cos, ripple<h>_sin, cogging<h>_cos, cogging<h>_sin, offset",
                                    tv.term
                                ),
                            )
                        })?;
                        if regressors.contains(&r) {
                            return Err(src.field_error(
                                &format!("{here}.term"),
                                format!("{:?} is listed twice", tv.term),
                            ));
                        }
                        if !tv.value.is_finite() {
                            return Err(src
                                .field_error(&format!("{here}.value"), "must be a finite number"));
                        }
                        regressors.push(r);
                        values.push(tv.value);
                    }
                    Ok(ActuatorSetup::Known { regressors, values })
                }
            }
        }
        None => {
            if a.values.is_some() {
                return Err(
                    src.field_error(&format!("{pre}.values"), "only with known = \"values\"")
                );
            }
            let settle = non_negative(src, &format!("{pre}.settle_s"), a.settle_s.unwrap_or(0.5))?;
            let basis = match &a.basis {
                None => vec![
                    BasisTerm::Current,
                    BasisTerm::Velocity,
                    BasisTerm::Acceleration,
                ],
                Some(names) => names
                    .iter()
                    .enumerate()
                    .map(|(i, name)| {
                        basis_term(name, scale).ok_or_else(|| {
                            src.field_error(
                                &format!("{pre}.basis[{i}]"),
                                format!(
                                    "unknown regressor {name:?}; known: current, velocity, acceleration, coulomb, offset, ripple:<h>, cogging:<h>"
                                ),
                            )
                        })
                    })
                    .collect::<Result<_, _>>()?,
            };
            let anchor = match &a.anchor {
                None | Some(AnchorSection::Word(AnchorWord::Nominal)) => AnchorPlan::Nominal,
                Some(AnchorSection::Value(v)) => match (v.torque_constant_nm_per_a, v.inertia_kgm2)
                {
                    (Some(k), None) => AnchorPlan::TorqueConstant(positive(
                        src,
                        &format!("{pre}.anchor.torque_constant_nm_per_a"),
                        k,
                    )?),
                    (None, Some(j)) => AnchorPlan::Inertia(positive(
                        src,
                        &format!("{pre}.anchor.inertia_kgm2"),
                        j,
                    )?),
                    _ => {
                        return Err(src.field_error(
                            &format!("{pre}.anchor"),
                            "give exactly one of torque_constant_nm_per_a and inertia_kgm2",
                        ));
                    }
                },
            };
            Ok(ActuatorSetup::Measured {
                settle,
                basis,
                anchor,
            })
        }
    }
}

fn chain_setup(
    src: &Source<'_>,
    c: &ChainIdentSection,
    n: usize,
) -> Result<ChainSetup, ScenarioError> {
    let pre = "identification.chain";
    if let Some(k) = &c.known {
        for (field, set) in [
            ("settle_s", c.settle_s.is_some()),
            ("use_mode", c.use_mode.is_some()),
            ("fit", c.fit.is_some()),
            ("lines_rad_per_s", c.lines_rad_per_s.is_some()),
        ] {
            if set {
                return Err(src.field_error(
                    &format!("{pre}.{field}"),
                    "only for a measured phase: remove it or the `known` line",
                ));
            }
        }
        let per_link =
            |field: &str, v: &PerLink, zero_ok: bool| -> Result<Vec<f64>, ScenarioError> {
                let list = match v {
                    PerLink::One(x) => vec![*x; n],
                    PerLink::List(l) if l.len() == n => l.clone(),
                    PerLink::List(l) => {
                        return Err(src.field_error(
                            &format!("{pre}.known.{field}"),
                            format!("needs one value per link ({n}), got {}", l.len()),
                        ));
                    }
                };
                for x in &list {
                    if zero_ok {
                        non_negative(src, &format!("{pre}.known.{field}"), *x)?;
                    } else {
                        positive(src, &format!("{pre}.known.{field}"), *x)?;
                    }
                }
                Ok(list)
            };
        return Ok(ChainSetup::Known {
            stiffness: per_link("stiffness_nm_per_rad", &k.stiffness_nm_per_rad, false)?,
            damping: per_link("damping_nms_per_rad", &k.damping_nms_per_rad, true)?,
        });
    }
    let settle = non_negative(src, &format!("{pre}.settle_s"), c.settle_s.unwrap_or(1.0))?;
    let phasor_lines = match (c.fit.unwrap_or(FitWord::TimeDomain), &c.lines_rad_per_s) {
        (FitWord::TimeDomain, None) => None,
        (FitWord::TimeDomain, Some(_)) => {
            return Err(src.field_error(
                &format!("{pre}.lines_rad_per_s"),
                "only with fit = \"phasor\"",
            ));
        }
        (FitWord::Phasor, None) => {
            return Err(src.field_error(
                &format!("{pre}.fit"),
                "fit = \"phasor\" needs lines_rad_per_s (the excitation's sine frequencies)",
            ));
        }
        (FitWord::Phasor, Some(lines)) => {
            if lines.is_empty() {
                return Err(
                    src.field_error(&format!("{pre}.lines_rad_per_s"), "needs at least one line")
                );
            }
            for (i, l) in lines.iter().enumerate() {
                positive(src, &format!("{pre}.lines_rad_per_s[{i}]"), *l)?;
            }
            Some(lines.clone())
        }
    };
    Ok(ChainSetup::Measured(ChainFitSpec {
        settle,
        use_mode: c.use_mode.unwrap_or(ModeChoice::Corrected),
        phasor_lines,
        extra_fits: Vec::new(),
    }))
}

fn harmonic(s: &str) -> Option<u32> {
    s.parse::<u32>().ok().filter(|h| *h >= 1)
}

fn basis_term(name: &str, coulomb_scale: f64) -> Option<BasisTerm> {
    Some(match name {
        "current" => BasisTerm::Current,
        "velocity" => BasisTerm::Velocity,
        "acceleration" => BasisTerm::Acceleration,
        "coulomb" => BasisTerm::Coulomb(coulomb_scale),
        "offset" => BasisTerm::Offset,
        s if s.starts_with("ripple:") => BasisTerm::Ripple(harmonic(&s[7..])?),
        s if s.starts_with("cogging:") => BasisTerm::Cogging(harmonic(&s[8..])?),
        _ => return None,
    })
}

fn basis_name(t: BasisTerm) -> String {
    match t {
        BasisTerm::Current => "current".into(),
        BasisTerm::Velocity => "velocity".into(),
        BasisTerm::Acceleration => "acceleration".into(),
        BasisTerm::Coulomb(_) => "coulomb".into(),
        BasisTerm::Offset => "offset".into(),
        BasisTerm::Ripple(h) => format!("ripple:{h}"),
        BasisTerm::Cogging(h) => format!("cogging:{h}"),
    }
}

/// A regressor from its report key (`ripple6_cos`, ...), the inverse of the parameter names.
fn regressor_of(term: &str, coulomb_scale: f64) -> Option<Regressor> {
    let order = |rest: &str, suffix: &str| rest.strip_suffix(suffix).and_then(harmonic);
    Some(match term {
        "inertia_mismatch" => Regressor::InertiaMismatch,
        "viscous_friction" => Regressor::ViscousFriction,
        "coulomb_friction" => Regressor::CoulombFriction {
            velocity_scale: coulomb_scale,
        },
        "torque_constant_error" => Regressor::TorqueConstantError,
        "offset" => Regressor::Offset,
        t => {
            if let Some(rest) = t.strip_prefix("ripple") {
                if let Some(h) = order(rest, "_cos") {
                    Regressor::RippleCos { order: h }
                } else {
                    Regressor::RippleSin {
                        order: order(rest, "_sin")?,
                    }
                }
            } else if let Some(rest) = t.strip_prefix("cogging") {
                if let Some(h) = order(rest, "_cos") {
                    Regressor::CoggingCos { order: h }
                } else {
                    Regressor::CoggingSin {
                        order: order(rest, "_sin")?,
                    }
                }
            } else {
                return None;
            }
        }
    })
}

impl Rig {
    /// What the log of `kind` must satisfy. The shortest accepted log is the phase's
    /// settling time plus five time constants of its slowest filter (and a Savitzky-Golay
    /// window for the run), so that every filter has settled on what the fit or the
    /// summary uses.
    pub fn log_spec(&self, kind: LogKind) -> LogSpec {
        let s = &self.settings;
        let five_tau = |g: f64| 5.0 / g;
        let min_duration = match kind {
            LogKind::Unloaded => {
                let settle = match &self.actuator {
                    ActuatorSetup::Measured { settle, .. } => *settle,
                    _ => 0.0,
                };
                settle + five_tau(IDENTIFICATION_BANDWIDTH)
            }
            LogKind::Rigid => {
                let settle = match &self.chain {
                    Some(ChainSetup::Measured(spec)) => spec.settle,
                    _ => 0.0,
                };
                settle + five_tau(IDENTIFICATION_BANDWIDTH)
            }
            LogKind::Run => {
                let g = match s.differentiator {
                    DifferentiatorSpec::Filtered {
                        bandwidth_rad_per_s,
                    } => s.bandwidth.min(bandwidth_rad_per_s),
                    DifferentiatorSpec::SavitzkyGolay { .. } => s.bandwidth,
                };
                let window = match s.differentiator {
                    DifferentiatorSpec::SavitzkyGolay { window, .. } => {
                        window as f64 * s.sample_period
                    }
                    DifferentiatorSpec::Filtered { .. } => 0.0,
                };
                self.settle + five_tau(g) + window
            }
        };
        LogSpec {
            sample_period: s.sample_period,
            tolerance: self.tolerance,
            encoder: self.encoder,
            min_duration,
            velocity_required: s.timing.velocity == VelocityTiming::Instantaneous,
        }
    }

    /// The rig of a simulated scenario: its nominal actuator, inertias, link stiffness
    /// ratios, sensors, phases and estimator settings, as `--export-logs` writes them.
    /// Fails where a scenario's setup has no rig-file equivalent.
    pub fn of_plan(plan: &Plan) -> anyhow::Result<Rig> {
        let run = &plan.run;
        let settings = Settings::of_plan(plan);
        let encoder = match run.sensors.encoder_counts_per_rev {
            Some(c) => Encoder::Counts(c),
            None => Encoder::Rad,
        };
        let actuator = match &plan.actuator {
            ActuatorPlan::Nominal => ActuatorSetup::Nominal,
            ActuatorPlan::Truth => match experiment::truth_phase(&run.actuator, &run.nominal) {
                ActuatorPhase::Known { regressors, values } => {
                    ActuatorSetup::Known { regressors, values }
                }
                _ => unreachable!("truth_phase gives known values"),
            },
            ActuatorPlan::Experiment {
                sim,
                settle,
                basis,
                anchor,
                ..
            } => {
                check_same_sensors(plan, sim, "identification.actuator")?;
                ActuatorSetup::Measured {
                    settle: *settle,
                    basis: basis.clone(),
                    anchor: *anchor,
                }
            }
        };
        let n = run.chain.inertias.len();
        let chain = match &plan.chain {
            None => None,
            Some(ChainPlan::Truth) => Some(ChainSetup::Known {
                stiffness: run.chain.links.iter().map(|l| l.stiffness).collect(),
                damping: run.chain.links.iter().map(|l| l.damping).collect(),
            }),
            Some(ChainPlan::Known { stiffness, damping }) => Some(ChainSetup::Known {
                stiffness: vec![*stiffness; n],
                damping: vec![*damping; n],
            }),
            Some(ChainPlan::Experiment { sim, spec, .. }) => {
                check_same_sensors(plan, sim, "identification.chain")?;
                // The extra fits are `compare`'s; a rig file fits phase 2 once.
                Some(ChainSetup::Measured(ChainFitSpec {
                    extra_fits: Vec::new(),
                    ..spec.clone()
                }))
            }
        };
        anyhow::ensure!(
            !plan.fullband.as_ref().is_some_and(|f| f.use_for_estimators),
            "identification.fullband.use_for_estimators: a rig file has no full-band phase, so the estimate of the exported logs would not use its k and B"
        );
        let coulomb: Vec<f64> = basis_scales(&actuator);
        anyhow::ensure!(
            coulomb.windows(2).all(|w| w[0] == w[1]),
            "the actuator basis uses several Coulomb velocity scales; a rig file has one"
        );
        Ok(Rig {
            name: plan.name.clone(),
            description: plan.description.clone(),
            settings,
            actuator,
            chain,
            encoder,
            tolerance: 1e-6,
            settle: plan.settle,
            kalman: plan.estimators.kalman.clone(),
        })
    }

    /// The rig file's text; [`parse`] of it gives `self` back exactly (every float is
    /// written in its shortest round-trip form).
    pub fn to_toml(&self) -> String {
        let f = |x: f64| format!("{x:?}");
        let list = |v: &[f64]| {
            format!(
                "[{}]",
                v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(", ")
            )
        };
        let s = &self.settings;
        let mut t = String::new();
        let _ = writeln!(t, "[rig]\nname = {:?}", self.name);
        let _ = writeln!(t, "description = {}", toml_string(&self.description));
        let _ = writeln!(
            t,
            "\n[actuator]\ninertia_kgm2 = {}\ntorque_constant_nm_per_a = {}\npole_pairs = {}",
            f(s.nominal.inertia),
            f(s.nominal.torque_constant),
            s.pole_pairs
        );
        let _ = writeln!(
            t,
            "\n[chain]\ninertias_kgm2 = {}\nstiffness_ratios = {}",
            list(&s.inertias),
            list(&s.stiffness_ratios)
        );
        let _ = writeln!(t, "\n[sensors]\nsample_period_s = {}", f(s.sample_period));
        let _ = writeln!(t, "sample_tolerance = {}", f(self.tolerance));
        match self.encoder {
            Encoder::Counts(c) => {
                let _ = writeln!(t, "encoder = \"counts\"\nencoder_counts_per_rev = {c}");
            }
            Encoder::Rad => {
                let _ = writeln!(t, "encoder = \"rad\"");
            }
        }
        let _ = writeln!(
            t,
            "velocity = \"{}\"\ncurrent = \"{}\"",
            match s.timing.velocity {
                VelocityTiming::BackwardDifference => "backward_difference",
                VelocityTiming::Instantaneous => "instantaneous",
            },
            match s.timing.current {
                CurrentTiming::ZeroOrderHold => "zero_order_hold",
                CurrentTiming::Sampled => "sampled",
            }
        );
        t.push_str("\n[identification.actuator]\n");
        let scale = basis_scales(&self.actuator).first().copied();
        match &self.actuator {
            ActuatorSetup::Nominal => t.push_str("known = \"nominal\"\n"),
            ActuatorSetup::Known { regressors, values } => {
                t.push_str("known = \"values\"\nvalues = [\n");
                for (r, v) in regressors.iter().zip(values) {
                    let _ = writeln!(
                        t,
                        "  {{ term = \"{}\", value = {} }},",
                        experiment::regressor_key(*r),
                        f(*v)
                    );
                }
                t.push_str("]\n");
            }
            ActuatorSetup::Measured {
                settle,
                basis,
                anchor,
            } => {
                let _ = writeln!(t, "settle_s = {}", f(*settle));
                let names: Vec<String> = basis
                    .iter()
                    .map(|b| format!("{:?}", basis_name(*b)))
                    .collect();
                let _ = writeln!(t, "basis = [{}]", names.join(", "));
                match anchor {
                    AnchorPlan::Nominal => t.push_str("anchor = \"nominal\"\n"),
                    AnchorPlan::TorqueConstant(k) => {
                        let _ = writeln!(t, "anchor = {{ torque_constant_nm_per_a = {} }}", f(*k));
                    }
                    AnchorPlan::Inertia(j) => {
                        let _ = writeln!(t, "anchor = {{ inertia_kgm2 = {} }}", f(*j));
                    }
                }
            }
        }
        if let Some(v) = scale {
            let _ = writeln!(t, "coulomb_velocity_scale_rad_per_s = {}", f(v));
        }
        match &self.chain {
            None => {}
            Some(ChainSetup::Known { stiffness, damping }) => {
                let _ = writeln!(
                    t,
                    "\n[identification.chain]\nknown = {{ stiffness_nm_per_rad = {}, damping_nms_per_rad = {} }}",
                    list(stiffness),
                    list(damping)
                );
            }
            Some(ChainSetup::Measured(ChainFitSpec {
                settle,
                use_mode,
                phasor_lines,
                ..
            })) => {
                let _ = writeln!(
                    t,
                    "\n[identification.chain]\nsettle_s = {}\nuse_mode = \"{}\"",
                    f(*settle),
                    match use_mode {
                        ModeChoice::Paper => "paper",
                        ModeChoice::Corrected => "corrected",
                    }
                );
                match phasor_lines {
                    None => t.push_str("fit = \"time_domain\"\n"),
                    Some(l) => {
                        let _ = writeln!(t, "fit = \"phasor\"\nlines_rad_per_s = {}", list(l));
                    }
                }
            }
        }
        let _ = writeln!(t, "\n[run]\nsettle_s = {}", f(self.settle));
        let _ = writeln!(
            t,
            "\n[estimators]\nbandwidth_rad_per_s = {}",
            f(s.bandwidth)
        );
        match s.differentiator {
            DifferentiatorSpec::Filtered {
                bandwidth_rad_per_s,
            } => {
                let _ = writeln!(
                    t,
                    "differentiator = {{ kind = \"filtered\", bandwidth_rad_per_s = {} }}",
                    f(bandwidth_rad_per_s)
                );
            }
            DifferentiatorSpec::SavitzkyGolay { window, order } => {
                let _ = writeln!(
                    t,
                    "differentiator = {{ kind = \"savitzky_golay\", window = {window}, order = {order} }}"
                );
            }
        }
        let methods: Vec<String> = s.methods.iter().map(|m| format!("{m:?}")).collect();
        let _ = writeln!(t, "methods = [{}]", methods.join(", "));
        // The Kalman tuning, every default resolved (so it reads back the same).
        let k = &self.kalman;
        let _ = writeln!(t, "\n[estimators.kalman]");
        match k.tuning.torque_model {
            TorqueModel::RandomWalk { torque_rate } => {
                let _ = writeln!(
                    t,
                    "torque_model = \"random_walk\"\ntorque_rate_nm_per_s = {}",
                    f(torque_rate)
                );
            }
            TorqueModel::Harmonic {
                frequency,
                torque_acceleration,
            } => {
                let model = if k.detect_frequency_after.is_some() {
                    "\"harmonic_detect\"".to_owned()
                } else if frequency == 0.0 {
                    "\"constant_rate\"".to_owned()
                } else {
                    format!("{{ harmonic_rad_per_s = {} }}", f(frequency))
                };
                let _ = writeln!(
                    t,
                    "torque_model = {model}\ntorque_acceleration_nm_per_s2 = {}",
                    f(torque_acceleration)
                );
            }
        }
        let _ = writeln!(
            t,
            "model_torque_std_nm = {}\ncurrent_noise_std_a = {}\nencoder_counts_per_rev = {}",
            f(k.tuning.model_torque_std),
            f(k.tuning.current_noise_std),
            k.tuning.encoder.counts_per_rev.unwrap_or(0)
        );
        let gain = match k.gain {
            GainMode::SteadyState => "steady_state",
            GainMode::TimeVarying => "time_varying",
        };
        let _ = writeln!(t, "gain = \"{gain}\"");
        if let Some(m) = k.external_mass {
            let _ = writeln!(t, "external_mass = {m}");
        }
        t
    }
}

/// The Coulomb velocity scales a phase-1 setup uses.
fn basis_scales(a: &ActuatorSetup) -> Vec<f64> {
    match a {
        ActuatorSetup::Nominal => Vec::new(),
        ActuatorSetup::Known { regressors, .. } => regressors
            .iter()
            .filter_map(|r| match r {
                Regressor::CoulombFriction { velocity_scale } => Some(*velocity_scale),
                _ => None,
            })
            .collect(),
        ActuatorSetup::Measured { basis, .. } => basis
            .iter()
            .filter_map(|b| match b {
                BasisTerm::Coulomb(s) => Some(*s),
                _ => None,
            })
            .collect(),
    }
}

fn check_same_sensors(
    plan: &Plan,
    phase: &flexsense_sim::SimConfig,
    what: &str,
) -> anyhow::Result<()> {
    let (a, b) = (&plan.run, phase);
    anyhow::ensure!(
        a.timing.sample_period == b.timing.sample_period
            && a.sensors.encoder_counts_per_rev == b.sensors.encoder_counts_per_rev
            && a.sensors.velocity == b.sensors.velocity
            && a.actuator.current_loop_bandwidth.is_some()
                == b.actuator.current_loop_bandwidth.is_some(),
        "{what}: the phase's sampling or sensors differ from the main run's; one rig file describes one drive"
    );
    Ok(())
}

fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The path of the rig file next to exported logs.
pub fn rig_path(dir: &Path) -> PathBuf {
    dir.join("rig.toml")
}
