//! Rig files: what the estimators are told about a real drive and chain when they run on
//! measured logs (`flexsense estimate`), in place of a scenario's plant.
//!
//! TOML, SI units, unknown fields refused, errors located like a scenario's (file, line,
//! column, field path, "did you mean"); the README describes every field. A rig file holds
//! no truth: the same `[model]` section as a scenario ([`crate::model_section`], without
//! `"truth"`), the log format, how each identification phase is done, and the same
//! `[estimators]` section ([`crate::estimators_section`]). The file types serialize
//! themselves: [`Rig::to_toml`] writes a rig that [`parse`] reads back bit for bit, and
//! [`Rig::of_plan`] makes the rig of a simulated scenario (`flexsense run --export-logs`).

use std::path::{Path, PathBuf};

use flexsense_estimators::actuator_identification::Regressor;
use flexsense_estimators::sample::VelocityTiming;
use flexsense_estimators::stiffness_identification::Mode;
use serde::{Deserialize, Serialize};

use crate::defaults;
use crate::estimators_section::{self, EstimatorsSection};
use crate::logs::{Encoder, LogSpec};
use crate::model_section::{self, ModelSection, PerLink};
use crate::scenario::convert::Plan;
use crate::scenario::file::{ChainFit, ModeChoice};
use crate::scenario::locate::{ScenarioError, ScenarioErrors, Source, from_toml_all};
use crate::setup::{
    ActuatorSetup, AnchorPlan, ChainFitSpec, ChainSetup, IDENTIFICATION_BANDWIDTH, Setup,
};

// ---------------------------------------------------------------- file format

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    rig: RigSection,
    model: ModelSection,
    log: LogSection,
    #[serde(default)]
    identification: IdentificationSection,
    #[serde(default)]
    run: RunSection,
    #[serde(default)]
    estimators: EstimatorsSection,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RigSection {
    name: String,
    #[serde(default)]
    description: String,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum PositionWord {
    Counts,
    Rad,
    Deg,
    Rev,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct LogSection {
    sample_period_s: f64,
    #[serde(default = "default_tolerance")]
    sample_tolerance: f64,
    position: PositionWord,
    #[serde(default, skip_serializing_if = "InputWord::is_current")]
    input: InputWord,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum InputWord {
    #[default]
    Current,
    Torque,
}

impl InputWord {
    fn is_current(&self) -> bool {
        *self == InputWord::Current
    }
}

fn default_tolerance() -> f64 {
    defaults::LOG_SAMPLE_TOLERANCE
}

#[derive(Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
struct IdentificationSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    actuator: Option<ActuatorIdentSection>,
    #[serde(skip_serializing_if = "Option::is_none")]
    chain: Option<ChainIdentSection>,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum KnownActuatorWord {
    Nominal,
    Values,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct TermValue {
    term: String,
    value: f64,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
enum AnchorSection {
    Word(AnchorWord),
    Value(AnchorValue),
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
enum AnchorWord {
    Nominal,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct AnchorValue {
    #[serde(skip_serializing_if = "Option::is_none")]
    torque_constant_nm_per_a: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    inertia_kgm2: Option<f64>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ActuatorIdentSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    known: Option<KnownActuatorWord>,
    #[serde(skip_serializing_if = "Option::is_none")]
    values: Option<Vec<TermValue>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    settle_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    anchor: Option<AnchorSection>,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum PriorWord {
    Prior,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
enum KnownChain {
    Word(PriorWord),
    Values {
        stiffness_nm_per_rad: PerLink,
        damping_nms_per_rad: PerLink,
    },
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ChainIdentSection {
    #[serde(skip_serializing_if = "Option::is_none")]
    known: Option<KnownChain>,
    #[serde(skip_serializing_if = "Option::is_none")]
    settle_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    use_mode: Option<ModeChoice>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fit: Option<ChainFit>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lines_rad_per_s: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize, Serialize)]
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
    defaults::RUN_SETTLE_S
}

// ---------------------------------------------------------------- validated rig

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
    /// What the estimators are told (no full-band phase: a rig file has none).
    pub setup: Setup,
    /// Unit of the logs' position column.
    pub encoder: Encoder,
    /// Accepted relative sampling jitter `|Δt - T| / T`.
    pub tolerance: f64,
    /// What the logs carry as the actuator input.
    pub input: crate::logs::Input,
}

/// Read and validate a rig file.
pub fn load(path: &Path) -> Result<Rig, ScenarioErrors> {
    let whole = |message: String| ScenarioError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        width: None,
        field: None,
        message,
        hint: None,
    };
    crate::limits::check_input_file(path).map_err(whole)?;
    let bytes = std::fs::read(path).map_err(|e| whole(format!("cannot read the rig file: {e}")))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| whole("not UTF-8 text: is this a binary file?".into()))?;
    parse(path, &text)
}

/// Parse and validate rig text (the contents of `path`, named in messages).
/// Every misspelled key of the file is reported at once, else the first other problem.
pub fn parse(path: &Path, text: &str) -> Result<Rig, ScenarioErrors> {
    let src = Source::new(path, text);
    if let Some(e) = src.syntax_error() {
        return Err(e.into());
    }
    let f: RigFile = from_toml_all(&src)?;
    Ok(convert(&src, f)?)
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
    let model = model_section::validate(src, &f.model, None, None)?;
    let n = model.masses();

    let l = &f.log;
    let dt = positive(src, "log.sample_period_s", l.sample_period_s)?;
    let tolerance = positive(src, "log.sample_tolerance", l.sample_tolerance)?;
    if tolerance >= 0.5 {
        return Err(src.field_error(
            "log.sample_tolerance",
            format!("must be < 0.5 (a relative jitter of the sample period), got {tolerance}"),
        ));
    }
    if IDENTIFICATION_BANDWIDTH * dt > 1.0 {
        return Err(src.field_error(
            "log.sample_period_s",
            format!(
                "{dt} s is too long for the identification observers ({IDENTIFICATION_BANDWIDTH} rad/s: g·dt > 1)"
            ),
        ));
    }
    let encoder = match (l.position, model.encoder_counts_per_rev) {
        (PositionWord::Counts, Some(c)) => Encoder::Counts(c),
        (PositionWord::Counts, None) => {
            return Err(src.field_error(
                "log.position",
                "\"counts\" needs model.sensors.encoder_counts_per_rev, the counts per revolution (the model gives none: the key is absent, or 0, an encoder without quantization)",
            ));
        }
        (PositionWord::Rad, _) => Encoder::Rad,
        (PositionWord::Deg, _) => Encoder::Deg,
        (PositionWord::Rev, _) => Encoder::Rev,
    };
    for (i, e) in model.extra_sensors.iter().enumerate() {
        if let (
            Encoder::Counts(_),
            crate::setup::SensorSpec::Encoder {
                counts_per_rev: None,
                unit: None,
                ..
            },
        ) = (encoder, e)
        {
            return Err(src.field_error(
                &format!("model.sensors.extra[{i}].counts_per_rev"),
                "log.position = \"counts\" needs every encoder's counts per revolution",
            ));
        }
    }

    // Phase 1.
    let actuator = match &f.identification.actuator {
        None => ActuatorSetup::Measured {
            settle: defaults::ACTUATOR_SETTLE_S,
            anchor: AnchorPlan::Nominal,
        },
        Some(a) => actuator_setup(src, a, model.basis_coulomb_scale(), &model.nominal)?,
    };
    if let ActuatorSetup::Measured { anchor, .. } = &actuator
        && let Some(why) = crate::setup::nothing_to_fit(&model.basis, anchor)
    {
        return Err(src.field_error("model.actuator.basis", why));
    }

    // Phase 2.
    let chain = match (&f.identification.chain, n) {
        (Some(_), 0) => {
            return Err(src.field_error(
                "identification.chain",
                "the chain has no masses (model.chain.inertias_kgm2 = []): there is nothing to identify",
            ));
        }
        (_, 0) => None,
        (None, _) => Some(ChainSetup::Measured(ChainFitSpec {
            settle: defaults::CHAIN_SETTLE_S,
            use_mode: Mode::Corrected,
            phasor_lines: None,
            extra_fits: Vec::new(),
        })),
        (Some(c), _) => Some(chain_setup(src, c, &model, dt)?),
    };
    if matches!(chain, Some(ChainSetup::Prior)) && model.stiffness_prior.is_none() {
        return Err(src.field_error(
            "identification.chain.known",
            "\"prior\" needs model.chain.stiffness_nm_per_rad (and damping_nms_per_rad)",
        ));
    }

    let input = match l.input {
        InputWord::Current => crate::logs::Input::Current,
        InputWord::Torque => crate::logs::Input::Torque {
            torque_constant: model.nominal.torque_constant,
        },
    };

    // Run and estimators.
    let settle = non_negative(src, "run.settle_s", f.run.settle_s)?;
    let estimators = estimators_section::validate(src, &f.estimators, &model, dt, settle)?;
    let setup = Setup {
        sample_period: dt,
        model,
        estimators,
        actuator,
        chain,
        fullband: None,
        settle,
    };
    if let Some((field, message)) = setup.encoder_place_error() {
        return Err(src.field_error(field, message));
    }
    Ok(Rig {
        name: name.clone(),
        description: f.rig.description.clone(),
        setup,
        encoder,
        tolerance,
        input,
    })
}

fn actuator_setup(
    src: &Source<'_>,
    a: &ActuatorIdentSection,
    coulomb_scale: f64,
    nominal: &flexsense_estimators::disturbance_observer::NominalActuator,
) -> Result<ActuatorSetup, ScenarioError> {
    let pre = "identification.actuator";
    let measured_only = [
        ("settle_s", a.settle_s.is_some()),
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
                        let r = Regressor::from_key(&tv.term, coulomb_scale).ok_or_else(|| {
                            src.field_error(
                                &format!("{here}.term"),
                                format!(
                                    "unknown term {:?}; known: {}",
                                    tv.term,
                                    Regressor::KEY_FORMS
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
                        // The rotor inertia and the torque constant are the datasheet's
                        // plus these: each must stay positive.
                        let derived = match r {
                            Regressor::InertiaMismatch => Some((
                                "rotor inertia",
                                nominal.inertia,
                                "model.actuator.inertia_kgm2",
                                "kg·m²",
                            )),
                            Regressor::TorqueConstantError => Some((
                                "torque constant",
                                nominal.torque_constant,
                                "model.actuator.torque_constant_nm_per_a",
                                "N·m/A",
                            )),
                            _ => None,
                        };
                        if let Some((what, datasheet, field, unit)) = derived
                            && datasheet + tv.value <= 0.0
                        {
                            return Err(src.field_error(
                                &format!("{here}.value"),
                                format!(
                                    "the {what} would be {datasheet:e} + {:e} = {:e} {unit} ({field} plus this term): it must stay > 0",
                                    tv.value,
                                    datasheet + tv.value
                                ),
                            ));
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
            let settle = non_negative(
                src,
                &format!("{pre}.settle_s"),
                a.settle_s.unwrap_or(defaults::ACTUATOR_SETTLE_S),
            )?;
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
            Ok(ActuatorSetup::Measured { settle, anchor })
        }
    }
}

fn chain_setup(
    src: &Source<'_>,
    c: &ChainIdentSection,
    model: &crate::setup::Model,
    dt: f64,
) -> Result<ChainSetup, ScenarioError> {
    let n = model.masses();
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
        let KnownChain::Values {
            stiffness_nm_per_rad,
            damping_nms_per_rad,
        } = k
        else {
            return Ok(ChainSetup::Prior);
        };
        let per_link =
            |field: &str, v: &PerLink, zero_ok: bool| -> Result<Vec<f64>, ScenarioError> {
                let list = match v {
                    PerLink::Uniform(x) => vec![*x; n],
                    PerLink::PerLink(l) if l.len() == n => l.clone(),
                    PerLink::PerLink(l) => {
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
        // Each link's own values, referred to the motor as the model's chain is.
        let chain = &model.physical;
        let stiffness = chain.refer_links(&per_link(
            "stiffness_nm_per_rad",
            stiffness_nm_per_rad,
            false,
        )?);
        let damping =
            chain.refer_links(&per_link("damping_nms_per_rad", damping_nms_per_rad, true)?);
        model_section::known_rate_bound(src, model, &stiffness, &damping, &format!("{pre}.known"))?;
        return Ok(ChainSetup::Known { stiffness, damping });
    }
    let settle = non_negative(
        src,
        &format!("{pre}.settle_s"),
        c.settle_s.unwrap_or(defaults::CHAIN_SETTLE_S),
    )?;
    let phasor_lines = match (c.fit.unwrap_or_default(), &c.lines_rad_per_s) {
        (ChainFit::TimeDomain, None) => None,
        (ChainFit::TimeDomain, Some(_)) => {
            return Err(src.field_error(
                &format!("{pre}.lines_rad_per_s"),
                "only with fit = \"phasor\"",
            ));
        }
        (ChainFit::Phasor, None) => {
            return Err(src.field_error(
                &format!("{pre}.fit"),
                "fit = \"phasor\" needs lines_rad_per_s (the excitation's sine frequencies)",
            ));
        }
        (ChainFit::Phasor, Some(lines)) => {
            if lines.len() < 2 {
                return Err(src.field_error(
                    &format!("{pre}.lines_rad_per_s"),
                    format!(
                        "needs two or more lines (k' and B', and the total inertia), got {}",
                        lines.len()
                    ),
                ));
            }
            let nyquist = std::f64::consts::PI / dt;
            for (i, l) in lines.iter().enumerate() {
                let here = format!("{pre}.lines_rad_per_s[{i}]");
                positive(src, &here, *l)?;
                if let Some((_, why)) = crate::setup::repeated_line(&lines[..=i]) {
                    return Err(src.field_error(&here, why));
                }
                if *l >= nyquist {
                    return Err(src.field_error(
                        &here,
                        format!(
                            "{l} rad/s is at or above Nyquist ({nyquist:.1} rad/s at log.sample_period_s = {dt} s)"
                        ),
                    ));
                }
            }
            Some(lines.clone())
        }
    };
    Ok(ChainSetup::Measured(ChainFitSpec {
        settle,
        use_mode: match c.use_mode.unwrap_or_default() {
            ModeChoice::Paper => Mode::Paper,
            ModeChoice::Corrected => Mode::Corrected,
        },
        phasor_lines,
        extra_fits: Vec::new(),
    }))
}

impl Rig {
    /// What the log of `kind` must satisfy. The shortest accepted log is the phase's
    /// settling time plus five time constants of its slowest filter (and a Savitzky-Golay
    /// window for the run), so that every filter has settled on what the fit or the
    /// summary uses.
    pub fn log_spec(&self, kind: LogKind) -> LogSpec {
        let s = &self.setup;
        let five_tau = |g: f64| 5.0 / g;
        let min_duration = match kind {
            LogKind::Unloaded => {
                let settle = match &s.actuator {
                    ActuatorSetup::Measured { settle, .. } => *settle,
                    _ => 0.0,
                };
                settle + five_tau(IDENTIFICATION_BANDWIDTH)
            }
            LogKind::Rigid => {
                let settle = match &s.chain {
                    Some(ChainSetup::Measured(spec)) => spec.settle,
                    _ => 0.0,
                };
                settle + five_tau(IDENTIFICATION_BANDWIDTH)
            }
            LogKind::Run => {
                use flexsense_estimators::filters::Differentiator;
                let e = &s.estimators;
                let (g, window) = match e.differentiator {
                    Differentiator::Filtered { bandwidth } => (e.bandwidth.min(bandwidth), 0.0),
                    Differentiator::SavitzkyGolay { half_window, .. } => {
                        (e.bandwidth, (2 * half_window + 1) as f64 * s.sample_period)
                    }
                };
                s.settle + five_tau(g) + window
            }
        };
        LogSpec {
            memory_bytes: crate::limits::memory_limit(),
            memory_taken: 0,
            row_bytes: crate::limits::bytes_per_sample(s.model.masses()),
            sample_period: s.sample_period,
            tolerance: self.tolerance,
            encoder: self.encoder,
            min_duration,
            velocity_required: s.model.timing.velocity == VelocityTiming::Instantaneous,
            resample: crate::logs::Resample::Refuse,
            input: self.input,
            // The identification phases' logs are the motor's alone.
            sensors: match kind {
                LogKind::Run => self.sensor_columns(),
                LogKind::Unloaded | LogKind::Rigid => Vec::new(),
            },
        }
    }

    /// The unit of an extra encoder's log column: its own `unit`, else the log's
    /// `position` unit (counts: the encoder's own per revolution); `None` for a
    /// transducer.
    pub fn sensor_unit(&self, spec: &crate::setup::SensorSpec) -> Option<Encoder> {
        use crate::setup::{AngleUnit, SensorSpec};
        let SensorSpec::Encoder {
            counts_per_rev,
            unit,
            ..
        } = *spec
        else {
            return None;
        };
        // Validation guarantees counts for a counts unit; without them a count is a radian.
        let counts = |c: Option<u64>| c.map_or(Encoder::Rad, Encoder::Counts);
        Some(match unit {
            Some(AngleUnit::Counts) => counts(counts_per_rev),
            Some(AngleUnit::Rad) => Encoder::Rad,
            Some(AngleUnit::Deg) => Encoder::Deg,
            Some(AngleUnit::Rev) => Encoder::Rev,
            None => match self.encoder {
                Encoder::Counts(_) => counts(counts_per_rev),
                other => other,
            },
        })
    }

    /// The extra sensors' log columns, their scales from their unit (encoders) or the
    /// transducer's `scale_nm_per_unit`.
    pub fn sensor_columns(&self) -> Vec<crate::logs::SensorColumn> {
        use crate::setup::SensorSpec;
        self.setup
            .model
            .extra_sensors
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let unit = self.sensor_unit(e);
                crate::logs::SensorColumn {
                    name: e.column(),
                    scale: match (e, unit) {
                        (SensorSpec::LinkTorque { scale, .. }, _) => *scale,
                        (_, Some(u)) => u.to_rad(),
                        (_, None) => 1.0,
                    },
                    declared_by: format!("model.sensors.extra[{i}]"),
                    encoder: unit.map(|u| matches!(u, Encoder::Counts(_))),
                }
            })
            .collect()
    }

    /// The rig of a simulated scenario: its model, phases and estimator settings, as
    /// `--export-logs` writes them; positions in counts when the model's encoder is the
    /// plant's, else in radians. Fails where a scenario's setup has no rig-file
    /// equivalent (a full-band phase the estimators use, an oracle).
    pub fn of_plan(plan: &Plan) -> anyhow::Result<Rig> {
        let setup = &plan.setup;
        anyhow::ensure!(
            setup.model.oracles.is_empty(),
            "the scenario gives the estimators the simulator's truth ({}); a rig file holds what an engineer knows: write the values into [model] instead",
            setup
                .model
                .oracles
                .iter()
                .map(|o| o.field.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        anyhow::ensure!(
            !setup
                .fullband
                .as_ref()
                .is_some_and(|f| f.use_for_estimators),
            "identification.fullband.use_for_estimators: a rig file has no full-band phase, so the estimate of the exported logs would not use its k and B"
        );
        for (what, sim) in [
            ("identification.actuator", plan.actuator_sim.as_ref()),
            ("identification.chain", plan.chain_sim.as_ref()),
        ] {
            if let Some(p) = sim {
                let (a, b) = (&plan.run, &p.sim);
                anyhow::ensure!(
                    a.timing.sample_period == b.timing.sample_period
                        && a.sensors.encoder_counts_per_rev == b.sensors.encoder_counts_per_rev
                        && a.sensors.velocity == b.sensors.velocity,
                    "{what}: the phase's sampling or sensors differ from the main run's; one rig file describes one drive"
                );
            }
        }
        let mut setup = setup.clone();
        // A reported-only full-band fit is left out; `compare`'s extra fits too.
        setup.fullband = None;
        if let Some(ChainSetup::Measured(spec)) = &mut setup.chain {
            spec.extra_fits.clear();
        }
        let plant_counts = plan.run.sensors.encoder_counts_per_rev;
        // Counts when every encoder the model declares has the plant's resolution (the
        // log has one position unit).
        let extras_match =
            setup
                .model
                .extra_sensors
                .iter()
                .zip(&plan.sensor_map)
                .all(|(spec, &j)| match (spec, plan.run.extra_sensors.get(j)) {
                    (
                        crate::setup::SensorSpec::Encoder {
                            counts_per_rev,
                            unit: None,
                            ..
                        },
                        Some(flexsense_sim::ExtraSensor::Encoder {
                            counts_per_rev: plant,
                            ..
                        }),
                    ) => counts_per_rev.is_some() && counts_per_rev == plant,
                    _ => true,
                });
        // An encoder logged in counts by its own unit must count as the plant's does.
        for (i, (spec, &j)) in setup
            .model
            .extra_sensors
            .iter()
            .zip(&plan.sensor_map)
            .enumerate()
        {
            if let (
                crate::setup::SensorSpec::Encoder {
                    counts_per_rev,
                    unit: Some(crate::setup::AngleUnit::Counts),
                    ..
                },
                Some(flexsense_sim::ExtraSensor::Encoder {
                    counts_per_rev: plant,
                    ..
                }),
            ) = (spec, plan.run.extra_sensors.get(j))
            {
                anyhow::ensure!(
                    counts_per_rev == plant,
                    "model.sensors.extra[{i}]: its log column is in counts (unit = \"counts\") of {counts_per_rev:?} per revolution, the plant's encoder has {plant:?}: the exported readings would not be whole counts; give unit = \"rad\""
                );
            }
        }
        let encoder = match (setup.model.encoder_counts_per_rev, plant_counts) {
            (Some(c), Some(p)) if c == p && extras_match => Encoder::Counts(c),
            _ => Encoder::Rad,
        };
        Ok(Rig {
            name: plan.name.clone(),
            description: plan.description.clone(),
            setup,
            encoder,
            tolerance: 1e-6,
            // A torque-commanded drive logs its torque (the model's constant is 1).
            input: match plan.run.actuator.input {
                flexsense_sim::ActuatorInput::Current => crate::logs::Input::Current,
                flexsense_sim::ActuatorInput::Torque => crate::logs::Input::Torque {
                    torque_constant: plan.setup.model.nominal.torque_constant,
                },
            },
        })
    }

    fn file(&self) -> RigFile {
        let s = &self.setup;
        let actuator = match &s.actuator {
            ActuatorSetup::Nominal => ActuatorIdentSection {
                known: Some(KnownActuatorWord::Nominal),
                values: None,
                settle_s: None,
                anchor: None,
            },
            ActuatorSetup::Known { regressors, values } => ActuatorIdentSection {
                known: Some(KnownActuatorWord::Values),
                values: Some(
                    regressors
                        .iter()
                        .zip(values)
                        .map(|(r, v)| TermValue {
                            term: r.key(),
                            value: *v,
                        })
                        .collect(),
                ),
                settle_s: None,
                anchor: None,
            },
            ActuatorSetup::Measured { settle, anchor } => ActuatorIdentSection {
                known: None,
                values: None,
                settle_s: Some(*settle),
                anchor: Some(match anchor {
                    AnchorPlan::Nominal => AnchorSection::Word(AnchorWord::Nominal),
                    AnchorPlan::TorqueConstant(k) => AnchorSection::Value(AnchorValue {
                        torque_constant_nm_per_a: Some(*k),
                        inertia_kgm2: None,
                    }),
                    AnchorPlan::Inertia(j) => AnchorSection::Value(AnchorValue {
                        torque_constant_nm_per_a: None,
                        inertia_kgm2: Some(*j),
                    }),
                }),
            },
        };
        let chain = s.chain.as_ref().map(|c| match c {
            ChainSetup::Known { stiffness, damping } => ChainIdentSection {
                known: Some(KnownChain::Values {
                    stiffness_nm_per_rad: PerLink::PerLink(
                        s.model.physical.unrefer_links(stiffness),
                    ),
                    damping_nms_per_rad: PerLink::PerLink(s.model.physical.unrefer_links(damping)),
                }),
                settle_s: None,
                use_mode: None,
                fit: None,
                lines_rad_per_s: None,
            },
            ChainSetup::Prior => ChainIdentSection {
                known: Some(KnownChain::Word(PriorWord::Prior)),
                settle_s: None,
                use_mode: None,
                fit: None,
                lines_rad_per_s: None,
            },
            ChainSetup::Measured(spec) => ChainIdentSection {
                known: None,
                settle_s: Some(spec.settle),
                use_mode: Some(match spec.use_mode {
                    Mode::Paper => ModeChoice::Paper,
                    Mode::Corrected => ModeChoice::Corrected,
                }),
                fit: Some(if spec.phasor_lines.is_some() {
                    ChainFit::Phasor
                } else {
                    ChainFit::TimeDomain
                }),
                lines_rad_per_s: spec.phasor_lines.clone(),
            },
        });
        RigFile {
            rig: RigSection {
                name: self.name.clone(),
                description: self.description.clone(),
            },
            model: model_section::section_of(&s.model),
            log: LogSection {
                sample_period_s: s.sample_period,
                sample_tolerance: self.tolerance,
                position: match self.encoder {
                    Encoder::Counts(_) => PositionWord::Counts,
                    Encoder::Rad => PositionWord::Rad,
                    Encoder::Deg => PositionWord::Deg,
                    Encoder::Rev => PositionWord::Rev,
                },
                input: match self.input {
                    crate::logs::Input::Current => InputWord::Current,
                    crate::logs::Input::Torque { .. } => InputWord::Torque,
                },
            },
            identification: IdentificationSection {
                actuator: Some(actuator),
                chain,
            },
            run: RunSection { settle_s: s.settle },
            estimators: estimators_section::section_of(&s.estimators),
        }
    }

    /// The rig file's text, serialized from the file types; [`parse`] of it gives `self`
    /// back exactly (floats in their shortest round-trip form).
    pub fn to_toml(&self) -> anyhow::Result<String> {
        Ok(toml::to_string(&self.file())?)
    }
}

/// The path of the rig file next to exported logs.
pub fn rig_path(dir: &Path) -> PathBuf {
    dir.join("rig.toml")
}
