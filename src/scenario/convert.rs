//! Conversion of a parsed scenario into the simulator's configurations (the truth) and
//! the estimators' [`Setup`] (the model), in SI units, with validation that names the
//! scenario field (not the Rust one).
//!
//! This is the one place where scenario files meet the two library crates. The
//! plant (`[plant]`) configures the simulator; what the estimators are told comes
//! from `[model]` ([`crate::model_section`]), `[identification]` and `[estimators]`
//! ([`crate::estimators_section`]), never from the plant unless a field says
//! `"truth"` (an oracle, recorded in [`crate::setup::Model::oracles`]).

use std::path::Path;

use flexsense_estimators::fullband_identification::Parameterization;
use flexsense_estimators::sample::{CurrentTiming, SampleTiming, VelocityTiming};
use flexsense_estimators::stiffness_identification::Mode;
use flexsense_sim as sim;
use flexsense_sim::signal::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Shaper, Sine, Sweep,
};

use super::Scenario;
use super::file::*;
use super::locate::{ScenarioError, ScenarioErrors, Source};
use crate::defaults;
use crate::model_section::{self, PlantFacts, current_noise_with_adc};
use crate::setup::{
    ActuatorSetup, AnchorPlan, BasisTerm, ChainFitSpec, ChainSetup, FullbandSetup, Oracle,
    OracleScope, Setup,
};

/// The directory a scenario's relative paths start from: its file's, `.` for a bare
/// file name (whose parent is the empty path, which every path would start with).
fn scenario_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// `angle` when a stop there leaves the chain's start (at rest, every angle 0) outside
/// it: a chain that starts inside its stop is thrown out of it at `t = 0` by the whole
/// penetration's spring torque.
fn stop_clear_of_start(
    ctx: &Ctx<'_>,
    path: &str,
    angle: f64,
    side: ContactSide,
) -> Result<f64, ScenarioError> {
    let inside = match side {
        ContactSide::Positive => angle < 0.0,
        ContactSide::Negative => angle > 0.0,
    };
    if inside {
        let (word, fix) = match side {
            ContactSide::Positive => ("positive", "angle_rad >= 0"),
            ContactSide::Negative => ("negative", "angle_rad <= 0"),
        };
        return Err(ctx.err(
            path,
            format!(
                "the chain starts at rest at angle 0, inside this stop (side = \"{word}\", angle_rad = {angle}): it would be thrown out of it at t = 0; place the stop outside the start ({fix})"
            ),
        ));
    }
    Ok(angle)
}

/// Why a `rel_error` bound names no identified parameter with a true value: the
/// parameter rows each phase writes (`identified`: phase 1's basis coefficients,
/// `rotor_inertia` and `torque_constant`; `corrected` and `paper`: phase 2's k, B and the
/// centroid stiffness; `fullband`: phase 2b's per-link k and B and the inertias), by the
/// families the plant's truth is found for (`simulated::PlantTruth::of`), link and mass
/// numbers within the chain. A typo here would only fail at `check`, as "no value".
fn unknown_parameter(b: &crate::metrics::Bound, masses: usize) -> Option<String> {
    use flexsense_estimators::actuator_identification::Regressor;
    let numbered = |name: &str, family: &str| -> Option<Option<usize>> {
        let rest = name.strip_prefix(family)?;
        if rest.is_empty() {
            return Some(None);
        }
        rest.parse::<usize>().ok().map(Some)
    };
    let within = |i: Option<usize>| i.is_none_or(|i| (1..=masses).contains(&i));
    let q = b.quantity.as_str();
    let (ok, known): (bool, Vec<String>) = match b.method.as_str() {
        "identified" => (
            matches!(q, "rotor_inertia" | "torque_constant")
                || Regressor::from_key(q, 1.0).is_some(),
            [
                "rotor_inertia",
                "torque_constant",
                "inertia_mismatch",
                "viscous_friction",
                "coulomb_friction",
                "torque_constant_error",
                "ripple<h>_cos",
                "ripple<h>_sin",
                "cogging<h>_cos",
                "cogging<h>_sin",
                "offset",
            ]
            .map(str::to_owned)
            .to_vec(),
        ),
        m @ ("corrected" | "paper") => {
            let mut known = vec!["stiffness".to_owned(), "damping".to_owned()];
            let ok = matches!(q, "stiffness" | "damping")
                || if m == "corrected" {
                    known.push("total_inertia".into());
                    known.extend((1..=masses).map(|i| format!("inertia{i}")));
                    q == "total_inertia"
                        || numbered(q, "inertia").is_some_and(|i| i.is_some() && within(i))
                } else {
                    known.push("centroid_stiffness".into());
                    q == "centroid_stiffness"
                };
            (ok, known)
        }
        m if m == crate::estimation::FULLBAND => {
            // Link 1's rows are `stiffness` and `damping`, the others numbered.
            let mut known = vec!["total_inertia".to_owned()];
            for f in ["stiffness", "damping"] {
                known.push(f.to_owned());
                known.extend((2..=masses).map(|i| format!("{f}{i}")));
            }
            known.extend((1..=masses).map(|i| format!("inertia{i}")));
            let ok = q == "total_inertia"
                || ["stiffness", "damping"].iter().any(|f| {
                    numbered(q, f).is_some_and(|i| i.is_none_or(|i| (2..=masses).contains(&i)))
                })
                || numbered(q, "inertia").is_some_and(|i| i.is_some() && within(i));
            (ok, known)
        }
        other => {
            return Some(format!(
                "no phase identifies parameters by {other:?}: rel_error bounds read the methods identified (phase 1), corrected and paper (phase 2) and fullband (phase 2b)"
            ));
        }
    };
    if ok {
        return None;
    }
    // A family's number past the chain: said as such.
    let digits = q.trim_start_matches(|c: char| !c.is_ascii_digit());
    if let (Ok(i), true) = (
        digits.parse::<usize>(),
        ["stiffness", "damping", "inertia"]
            .iter()
            .any(|f| q.strip_suffix(digits) == Some(f)),
    ) && i > masses
    {
        return Some(format!(
            "{q:?}: the chain has {masses} masses and links, numbered 1 to {masses}, and {i} is past it"
        ));
    }
    let hint = crate::scenario::locate::closest(q, &known)
        .map(|h| format!("; did you mean `{h}`?"))
        .unwrap_or_default();
    Some(format!(
        "{q:?} is not a parameter {} writes with a true value (known: {}; links and masses numbered 1 to {masses}){hint}",
        b.method,
        known.join(", ")
    ))
}

/// Why a bound can never be produced by this scenario, if it cannot: a signal bound's
/// method is not selected (or is no method), or its mass or link is not in the chain; a
/// parameter bound (`rel_error`) names no parameter row a phase writes
/// ([`unknown_parameter`]). Whether a phase identifies the value is left to the run.
fn never_produced(
    b: &crate::metrics::Bound,
    methods: &[crate::setup::Method],
    masses: usize,
) -> Option<String> {
    use crate::metrics::Metric;
    use crate::setup::{Method, OBSERVER};
    if b.metric == Metric::RelError {
        return unknown_parameter(b, masses);
    }
    let selected: Vec<&str> = methods.iter().map(|m| m.as_str()).collect();
    if b.method != OBSERVER && !selected.contains(&b.method.as_str()) {
        let known = Method::ALL.iter().any(|m| m.as_str() == b.method);
        return Some(if known {
            format!(
                "method {:?} is not among the scenario's [estimators] methods ({}): the bound could never be checked",
                b.method,
                selected.join(", ")
            )
        } else {
            format!(
                "no estimator is called {:?}: the signals' methods are {OBSERVER} (the reflected torque) and the selected [estimators] methods ({})",
                b.method,
                selected.join(", ")
            )
        });
    }
    if b.method == OBSERVER && b.quantity != "reflected_torque" {
        return Some(format!(
            "the {OBSERVER} estimates reflected_torque only, not {}",
            b.quantity
        ));
    }
    if b.metric == Metric::ImpulseError && b.quantity != "external_torque" {
        return Some(format!(
            "impulse_error judges external_torque's impacts, not {}",
            b.quantity
        ));
    }
    if b.metric == Metric::NrmseFiltered
        && !crate::setup::FILTERED_LABELS.contains(&b.method.as_str())
    {
        return Some(format!(
            "nrmse_filtered (NRMSE vs the lagged truth Q[.]) is computed for {} only, not {}",
            crate::setup::FILTERED_LABELS.join(", "),
            b.method
        ));
    }
    let kalman = [Method::Kalman.as_str(), Method::KalmanRts.as_str()];
    if b.quantity.starts_with("link")
        && b.quantity.ends_with(".torque")
        && !kalman.contains(&b.method.as_str())
    {
        return Some(format!(
            "{} is estimated by the Kalman methods ({}) only, not {}",
            b.quantity,
            kalman.join(", "),
            b.method
        ));
    }
    let head = b.quantity.split('.').next().unwrap_or("");
    let index = ["mass", "link"]
        .iter()
        .find_map(|p| head.strip_prefix(p))
        .and_then(|i| i.parse::<usize>().ok());
    match index {
        Some(i) if i == 0 || i > masses => Some(format!(
            "{head}: the chain has {masses} masses (1-based), so the bound could never be checked"
        )),
        Some(i) if b.metric == Metric::NrmseFiltered => {
            // The paper chain's lag on mass i: its deflection and twist carry the angle's,
            // its deflection rate the velocity's.
            use flexsense_estimators::flexible_motion_observer::Quantity;
            let order = if b.quantity.ends_with(".deflection_rate") {
                Quantity::Velocity(i)
            } else {
                Quantity::Angle(i)
            }
            .lag_order(masses);
            (order > crate::simulated::LAGGED_ORDER_MAX).then(|| {
                format!(
                    "nrmse_filtered is not computed for {}: its lagged truth would pass {order} differentiator low-passes, past the {} kept (up to mass {}'s deflection and twist, mass {}'s deflection rate); bound its nrmse instead",
                    b.quantity,
                    crate::simulated::LAGGED_ORDER_MAX,
                    crate::simulated::LAGGED_ORDER_MAX / 2 + 1,
                    (crate::simulated::LAGGED_ORDER_MAX - 1) / 2 + 1,
                )
            })
        }
        _ => None,
    }
}

/// Samples a phase must keep after its settling window: its metrics and fits are taken
/// over them.
pub const MIN_SETTLED_SAMPLES: usize = 10;

/// A phase's simulation: configuration and length.
#[derive(Debug, Clone)]
pub struct PhaseSim {
    /// The simulator configuration (the plant and this phase's input).
    pub sim: Box<sim::SimConfig>,
    /// Number of samples.
    pub samples: usize,
}

/// The whole experiment, converted and validated: what to simulate, and what the
/// estimators are told.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Scenario name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Seed.
    pub seed: u64,
    /// What the estimators are told (model, settings, how each phase is done).
    pub setup: Setup,
    /// Phase 1's simulation (present when `setup.actuator` is measured).
    pub actuator_sim: Option<PhaseSim>,
    /// Phase 2's simulation (present when `setup.chain` is measured).
    pub chain_sim: Option<PhaseSim>,
    /// Phase 2b's plant (present with `setup.fullband`); its input is the designed multisine.
    pub fullband_sim: Option<Box<sim::SimConfig>>,
    /// Main run simulation.
    pub run: Box<sim::SimConfig>,
    /// Main run length, samples.
    pub run_samples: usize,
    /// For each of the model's extra sensors, the index of its reading in the main run's
    /// [`sim::SimConfig::extra_sensors`].
    pub sensor_map: Vec<usize>,
    /// `[expect]` bounds, in file order (sorted by key).
    pub expect: Vec<(String, f64)>,
    /// The memory the experiment needs with its main run kept whole (a recording, a CSV,
    /// an export), bytes: [`crate::simulated::execute`] refuses past the memory limit.
    pub kept_bytes: u64,
}

impl Plan {
    /// Metrics ignore samples before this time, s.
    pub fn settle(&self) -> f64 {
        self.setup.settle
    }
}

struct Ctx<'a> {
    src: Source<'a>,
    dir: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        self.src.field_error(path, message)
    }

    fn positive(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        match v {
            v if !v.is_finite() => Err(self.err(path, format!("must be a finite number, got {v}"))),
            v if v <= 0.0 => Err(self.err(path, format!("must be > 0, got {v:e}"))),
            v => Ok(v),
        }
    }

    fn non_negative(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        match v {
            v if !v.is_finite() => Err(self.err(path, format!("must be a finite number, got {v}"))),
            v if v < 0.0 => Err(self.err(path, format!("must be >= 0, got {v:e}"))),
            v => Ok(v),
        }
    }

    fn finite(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        if !v.is_finite() {
            return Err(self.err(path, format!("must be a finite number, got {v}")));
        }
        Ok(v)
    }
}

/// The plant's values of every model field, for `"truth"`.
fn plant_facts(a: &sim::Actuator, c: &sim::Chain, s: &sim::Sensors) -> PlantFacts {
    let mut basis = vec![
        BasisTerm::Current,
        BasisTerm::Velocity,
        BasisTerm::Acceleration,
    ];
    if a.friction.coulomb > 0.0 {
        basis.push(BasisTerm::Coulomb(a.friction.coulomb_velocity_scale));
    }
    basis.extend(a.ripple.iter().map(|h| BasisTerm::Ripple(h.order)));
    basis.extend(a.cogging.iter().map(|h| BasisTerm::Cogging(h.order)));
    PlantFacts {
        rotor_inertia: a.inertia,
        torque_constant: a.torque_constant,
        pole_pairs: a.pole_pairs,
        basis,
        coulomb_velocity_scale: a.friction.coulomb_velocity_scale,
        inertias: c.inertias.clone(),
        stiffness: c.links.iter().map(|l| l.stiffness).collect(),
        damping: c.links.iter().map(|l| l.damping).collect(),
        gear_ratios: if c.gear_ratios.is_empty() {
            vec![1.0; c.len()]
        } else {
            c.gear_ratios.clone()
        },
        ground_stiffness: c.ground.iter().map(|g| g.stiffness).collect(),
        ground_damping: c.ground.iter().map(|g| g.damping).collect(),
        encoder_counts_per_rev: s.encoder_counts_per_rev,
        encoder_mass: s.encoder_dof,
        current_noise_std: current_noise_with_adc(
            s.current_noise_std,
            s.current_adc_bits.map(|b| (b, s.current_adc_range)),
        ),
        timing: SampleTiming {
            current: if a.current_loop_bandwidth.is_some() {
                CurrentTiming::Sampled
            } else {
                CurrentTiming::ZeroOrderHold
            },
            velocity: match s.velocity {
                sim::VelocityMeasurement::BackwardDifference => VelocityTiming::BackwardDifference,
                sim::VelocityMeasurement::Ideal => VelocityTiming::Instantaneous,
            },
        },
    }
}

/// `G_1²`, the square of link 1's gear ratio (1 without gears): what a link-1 value
/// is divided by on the chain referred to the motor.
fn g1_squared(model: &crate::setup::Model) -> f64 {
    let g = model.physical.ratio_of(1);
    g * g
}

/// The modes the experimenter designs shaped inputs for: the model's chain (its
/// inertias, prior stiffness and damping) on the nominal rotor. `None` without a
/// stiffness prior.
fn model_modes(setup_model: &crate::setup::Model) -> Option<sim::Modes> {
    let prior = setup_model.prior_chain()?;
    let chain = crate::model_section::modal_chain(
        &prior,
        &setup_model.ground_stiffness,
        &setup_model.ground_damping,
    );
    Some(sim::modal_analysis(setup_model.nominal.inertia, &chain))
}

/// The problem with one `[expect]` bound `key = value` (at `path`), if any: a negative
/// or non-finite value, a key that does not parse, a signal, method or parameter the
/// run never produces.
fn expect_bound(
    ctx: &Ctx<'_>,
    f: &ScenarioFile,
    estimators: &crate::setup::EstimatorSettings,
    masses: usize,
    path: &str,
    k: &str,
    v: f64,
) -> Result<(), ScenarioError> {
    ctx.non_negative(path, v)?;
    let bound = crate::metrics::Bound::parse(k).map_err(|m| ctx.err(path, m))?;
    if let Some(why) = never_produced(&bound, &estimators.methods, masses) {
        return Err(ctx.err(path, why));
    }
    if bound.method == crate::estimation::FULLBAND && f.identification.fullband.is_none() {
        return Err(ctx.err(
            path,
            "the fullband parameters come from phase 2b, and the scenario has no [identification.fullband]: the bound could never be checked",
        ));
    }
    if bound.metric == crate::metrics::Metric::NrmseFiltered
        && bound.method == crate::setup::Method::Paper.as_str()
        && matches!(
            estimators.differentiator,
            flexsense_estimators::filters::Differentiator::SavitzkyGolay { .. }
        )
    {
        return Err(ctx.err(
            path,
            "nrmse_filtered is not computed for paper with the Savitzky-Golay differentiator: it is zero-phase, so the chain carries no lag to pass the truth through; bound its nrmse instead",
        ));
    }
    Ok(())
}

/// Convert and validate a parsed scenario. `seed_override` replaces `scenario.seed`.
pub fn plan(scenario: &Scenario, seed_override: Option<u64>) -> Result<Plan, ScenarioErrors> {
    ScenarioErrors::check(independent_errors(scenario, seed_override))?;
    // Errors that stop nothing after them (every `[expect]` bound's) are all reported,
    // with the first of the rest.
    let mut deferred = Vec::new();
    let planned = plan_one(scenario, seed_override, &mut deferred);
    match planned {
        Ok(plan) => ScenarioErrors::check(deferred).map(|()| plan),
        Err(e) => {
            deferred.push(e);
            Err(ScenarioErrors::check(deferred).expect_err("an error was pushed"))
        }
    }
}

/// The errors of the sections that are checked whatever the others hold (the name, the
/// plant's actuator, chain, sensors and sample period, every `[expect]` bound): all of
/// them, so that one `validate` shows every such problem of a file. The sections that
/// depend on these (the model resolves `"truth"` against the plant, the phases and the
/// estimators against the model) are checked after them, to their first error.
fn independent_errors(scenario: &Scenario, seed_override: Option<u64>) -> Vec<ScenarioError> {
    let ctx = Ctx {
        src: Source::new(&scenario.path, &scenario.text),
        dir: scenario_dir(&scenario.path),
    };
    let f = &scenario.file;
    let seed = seed_override.unwrap_or(f.scenario.seed);
    let mut errors = Vec::new();
    let mut keep = |r: Result<(), ScenarioError>| {
        if let Err(e) = r {
            errors.push(e);
        }
    };
    keep(check_name(&ctx, &f.scenario.name));
    let a = actuator(&ctx, &f.plant.actuator);
    let c = chain(&ctx, &f.plant.chain);
    // The plant's fastest rate, before anything solves an eigenvalue problem on it.
    if let (Ok(a), Ok(c)) = (&a, &c)
        && let Err(e) = sim::rate_bound(a, c)
    {
        keep(Err(ctx.err(
            &scenario_field(e.field(), "plant"),
            scenario_words(&e.reason(), "plant"),
        )));
    }
    keep(a.map(drop));
    keep(c.map(drop));
    keep(sensors(&ctx, &f.plant.sensors, seed).map(drop));
    if let Some(v) = f.plant.timing.sample_period_s {
        keep(ctx.positive("plant.timing.sample_period_s", v).map(drop));
    }
    for (k, v) in &f.expect {
        let path = format!("expect.\"{k}\"");
        keep(ctx.non_negative(&path, *v).map(drop));
        keep(
            crate::metrics::Bound::parse(k)
                .map(drop)
                .map_err(|m| ctx.err(&path, m)),
        );
    }
    errors
}

fn check_name(ctx: &Ctx<'_>, name: &str) -> Result<(), ScenarioError> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        || name.len() > 100
    {
        return Err(ctx.err(
            "scenario.name",
            format!("must be 1-100 letters, digits, `_` or `-`, got {name:?}"),
        ));
    }
    Ok(())
}

/// The plan, or its first error; `deferred` gets the errors checking goes on after
/// (the `[expect]` bounds', each independent of the others).
fn plan_one(
    scenario: &Scenario,
    seed_override: Option<u64>,
    deferred: &mut Vec<ScenarioError>,
) -> Result<Plan, ScenarioError> {
    let ctx = Ctx {
        src: Source::new(&scenario.path, &scenario.text),
        dir: scenario_dir(&scenario.path),
    };
    let f = &scenario.file;
    let name = &f.scenario.name;
    check_name(&ctx, name)?;
    let seed = seed_override.unwrap_or(f.scenario.seed);

    // The plant.
    let actuator = actuator(&ctx, &f.plant.actuator)?;
    let chain = chain(&ctx, &f.plant.chain)?;
    let (sensors, preset_period) = sensors(&ctx, &f.plant.sensors, seed)?;
    // The main encoder's place: the main run's (the phases are refused with it off
    // the motor, below).
    let encoder_mass = f.plant.sensors.encoder_mass.unwrap_or(0);
    if encoder_mass > chain.len() {
        return Err(ctx.err(
            "plant.sensors.encoder_mass",
            format!(
                "the chain has {} masses (0 is the motor), got {encoder_mass}",
                chain.len()
            ),
        ));
    }

    let sample_period = match f.plant.timing.sample_period_s {
        Some(v) => ctx.positive("plant.timing.sample_period_s", v)?,
        None => preset_period,
    };
    let substeps = match f.plant.timing.substeps {
        SubstepsChoice::Fixed(0) => {
            return Err(ctx.err("plant.timing.substeps", "must be >= 1 or \"auto\", got 0"));
        }
        SubstepsChoice::Fixed(n) => sim::Substeps::Fixed(n),
        SubstepsChoice::Word(_) | SubstepsChoice::Default => sim::Substeps::Auto,
    };
    let timing = sim::Timing {
        sample_period,
        substeps,
    };

    // The model: what the estimators (and the experimenter's input design) know.
    let mut facts = plant_facts(&actuator, &chain, &sensors);
    facts.encoder_mass = encoder_mass;
    let mut model = model_section::validate(&ctx.src, &f.model, Some(&facts), Some(chain.len()))?;
    if actuator.input == sim::ActuatorInput::Torque && model.nominal.torque_constant != 1.0 {
        return Err(ctx.err(
            crate::setup::TORQUE_CONSTANT_FIELD,
            format!(
                "the plant takes a torque command (plant.actuator.input = \"torque\"): its current channel is the drive's torque in N·m, so the model's torque constant is 1 N·m per N·m, got {}",
                model.nominal.torque_constant
            ),
        ));
    }
    if model.encoder_mass != encoder_mass {
        return Err(ctx.err(
            "model.sensors.encoder_mass",
            format!(
                "the model's main encoder is on mass {} and the plant's on mass {encoder_mass} (plant.sensors.encoder_mass; 0 is the motor): the model must say where it is",
                model.encoder_mass
            ),
        ));
    }
    let modes = model_modes(&model);
    let nominal = sim::NominalActuator {
        inertia: model.nominal.inertia,
        torque_constant: model.nominal.torque_constant,
    };

    let base = |chain: sim::Chain, input: sim::Signal, phase_seed: u64| {
        let mut s = sensors;
        s.seed = phase_seed;
        let mut c = sim::SimConfig::new(chain, input);
        c.nominal = nominal;
        c.actuator = actuator.clone();
        c.sensors = s;
        c.timing = timing;
        c
    };
    let samples = |path: &str, duration: f64| -> Result<usize, ScenarioError> {
        let d = ctx.positive(path, duration)?;
        let n = (d / sample_period).round();
        if n < 10.0 {
            return Err(ctx.err(
                path,
                format!("{d} s is fewer than 10 samples at {sample_period} s per sample"),
            ));
        }
        if n > 5e8 {
            return Err(ctx.err(
                path,
                format!("{d} s is {n:e} samples: a phase has at most 5e8 (14 h at 10 kHz)"),
            ));
        }
        Ok(n as usize)
    };
    // The samples are at k dt, k = 0..n-1: those at or after the settling window are
    // judged (and the fits use them), so it must leave some.
    let settle_check = |path: &str,
                        settle: f64,
                        duration: f64,
                        n: usize|
     -> Result<f64, ScenarioError> {
        let s = ctx.non_negative(path, settle)?;
        let first = (s / sample_period - 1e-9).ceil().max(0.0);
        let left = (n as f64 - first).max(0.0);
        if s >= duration || left < MIN_SETTLED_SAMPLES as f64 {
            return Err(ctx.err(
                path,
                format!(
                    "settling window {s} s leaves {left} of the {n} samples of the {duration} s record ({sample_period} s apart): at least {MIN_SETTLED_SAMPLES} are needed after it"
                ),
            ));
        }
        Ok(s)
    };
    let nyquist = std::f64::consts::PI / sample_period;
    let sig = |path: &str, s: &SignalSpec| signal(&ctx, path, s, modes.as_ref(), nyquist, seed);

    // An identification experiment: its length in samples, settling window and input.
    let experiment = |pre: &str,
                      duration: Option<f64>,
                      settle: f64,
                      input: Option<&SignalSpec>|
     -> Result<(usize, f64, sim::Signal), ScenarioError> {
        let required = |field: &str| {
            ctx.err(
                &format!("{pre}.{field}"),
                "required unless `known` is given",
            )
        };
        let duration = duration.ok_or_else(|| required("duration_s"))?;
        let input = input.ok_or_else(|| required("input"))?;
        let n = samples(&format!("{pre}.duration_s"), duration)?;
        let settle = settle_check(&format!("{pre}.settle_s"), settle, duration, n)?;
        let signal = sig(&format!("{pre}.input"), input)?;
        Ok((n, settle, signal))
    };
    let mut oracle = |field: &str, scope: OracleScope| {
        model.oracles.push(Oracle {
            field: field.to_owned(),
            scope,
        })
    };

    // A `known` phase runs no experiment: its experiment fields would be silently unused.
    if let Some(p) = &f.identification.actuator
        && p.known.is_some()
    {
        for (field, set) in [
            ("duration_s", p.duration_s.is_some()),
            ("settle_s", p.settle_s.is_some()),
            ("input", p.input.is_some()),
            ("anchor", p.anchor.is_some()),
        ] {
            if set {
                return Err(ctx.err(
                    &format!("identification.actuator.{field}"),
                    "only for a measured phase: remove it or the `known` line",
                ));
            }
        }
    }
    if let Some(p) = &f.identification.chain
        && p.known.is_some()
    {
        for (field, set) in [
            ("duration_s", p.duration_s.is_some()),
            ("settle_s", p.settle_s.is_some()),
            ("input", p.input.is_some()),
            ("use_mode", p.use_mode.is_some()),
            ("fit", p.fit.is_some()),
            ("lines_rad_per_s", p.lines_rad_per_s.is_some()),
        ] {
            if set {
                return Err(ctx.err(
                    &format!("identification.chain.{field}"),
                    "only for a measured phase: remove it or the `known` line",
                ));
            }
        }
    }

    // Phase 1.
    let mut actuator_sim = None;
    let actuator_setup = match &f.identification.actuator {
        None => ActuatorSetup::Nominal,
        Some(p) => match p.known {
            Some(KnownActuator::None) => ActuatorSetup::Nominal,
            Some(KnownActuator::Truth) => {
                oracle("identification.actuator.known", OracleScope::Actuator);
                truth_actuator(&actuator, &nominal)
            }
            None => {
                let pre = "identification.actuator";
                let (n, settle, signal) = experiment(
                    pre,
                    p.duration_s,
                    p.settle_s.unwrap_or(defaults::ACTUATOR_SETTLE_S),
                    p.input.as_ref(),
                )?;
                let cfg = base(sim::Chain::default(), signal, seed.wrapping_add(1));
                let anchor = anchor(&ctx, p.anchor.as_ref(), &actuator, &mut oracle)?;
                if let Some(why) = crate::setup::nothing_to_fit(&model.basis, &anchor) {
                    return Err(ctx.err("model.actuator.basis", why));
                }
                check_sim(&ctx, &cfg, pre)?;
                actuator_sim = Some(PhaseSim {
                    sim: Box::new(cfg),
                    samples: n,
                });
                ActuatorSetup::Measured { settle, anchor }
            }
        },
    };

    // Phase 2.
    let mut chain_sim = None;
    let chain_setup = if chain.is_empty() {
        if f.identification.chain.is_some() {
            return Err(ctx.err(
                "identification.chain",
                "the chain has zero masses (plant.chain.inertias_kgm2 = []): there is no stiffness to identify",
            ));
        }
        None
    } else {
        Some(match &f.identification.chain {
            None
            | Some(ChainPhase {
                known: Some(KnownChain::Word(KnownChainWord::Prior)),
                ..
            }) => ChainSetup::Prior,
            Some(ChainPhase {
                known: Some(KnownChain::Word(KnownChainWord::Truth)),
                ..
            }) => {
                oracle("identification.chain.known", OracleScope::Chain);
                // Referred to the motor, as the model's chain is.
                let referred = chain.referred();
                ChainSetup::Known {
                    stiffness: referred.links.iter().map(|l| l.stiffness).collect(),
                    damping: referred.links.iter().map(|l| l.damping).collect(),
                }
            }
            Some(ChainPhase {
                known:
                    Some(KnownChain::Values {
                        stiffness_nm_per_rad,
                        damping_nms_per_rad,
                    }),
                ..
            }) => {
                let k = ctx.positive(
                    "identification.chain.known.stiffness_nm_per_rad",
                    *stiffness_nm_per_rad,
                )?;
                let b = ctx.non_negative(
                    "identification.chain.known.damping_nms_per_rad",
                    *damping_nms_per_rad,
                )?;
                // k and B are link 1's, on its own side: referred by G_1².
                let stiffness: Vec<f64> = model
                    .stiffness_ratios
                    .iter()
                    .map(|r| r * k / g1_squared(&model))
                    .collect();
                let damping: Vec<f64> = model
                    .stiffness_ratios
                    .iter()
                    .map(|r| r * b / g1_squared(&model))
                    .collect();
                crate::model_section::known_rate_bound(
                    &ctx.src,
                    &model,
                    &stiffness,
                    &damping,
                    "identification.chain.known",
                )?;
                ChainSetup::Known { stiffness, damping }
            }
            Some(p) => {
                let pre = "identification.chain";
                let (n, settle, signal) = experiment(
                    pre,
                    p.duration_s,
                    p.settle_s.unwrap_or(defaults::CHAIN_SETTLE_S),
                    p.input.as_ref(),
                )?;
                let phasor_lines = match p.fit.unwrap_or_default() {
                    ChainFit::TimeDomain => {
                        if p.lines_rad_per_s.is_some() {
                            return Err(ctx.err(
                                &format!("{pre}.lines_rad_per_s"),
                                "only used with fit = \"phasor\"",
                            ));
                        }
                        None
                    }
                    ChainFit::Phasor => {
                        let lines = match &p.lines_rad_per_s {
                            Some(l) => l
                                .iter()
                                .enumerate()
                                .map(|(i, &w)| {
                                    ctx.positive(&format!("{pre}.lines_rad_per_s[{i}]"), w)
                                })
                                .collect::<Result<Vec<_>, _>>()?,
                            None => sine_lines(&signal),
                        };
                        if lines.len() < 2 {
                            return Err(ctx.err(
                                &format!("{pre}.fit"),
                                format!(
                                    "the phasor fit needs two or more excitation lines (k' and B', and the total inertia); {} found in the input: give lines_rad_per_s or more sines",
                                    lines.len()
                                ),
                            ));
                        }
                        if let Some((i, why)) = crate::setup::repeated_line(&lines) {
                            return Err(ctx.err(&format!("{pre}.lines_rad_per_s[{i}]"), why));
                        }
                        if let Some(w) = lines.iter().find(|w| **w >= nyquist) {
                            return Err(ctx.err(
                                &format!("{pre}.lines_rad_per_s"),
                                format!(
                                    "the line {w} rad/s is at or above Nyquist ({nyquist:.1} rad/s)"
                                ),
                            ));
                        }
                        Some(lines)
                    }
                };
                let cfg = base(chain.clone(), signal, seed.wrapping_add(2));
                check_sim(&ctx, &cfg, pre)?;
                chain_sim = Some(PhaseSim {
                    sim: Box::new(cfg),
                    samples: n,
                });
                ChainSetup::Measured(ChainFitSpec {
                    settle,
                    use_mode: match p.use_mode.unwrap_or_default() {
                        ModeChoice::Paper => Mode::Paper,
                        ModeChoice::Corrected => Mode::Corrected,
                    },
                    phasor_lines,
                    extra_fits: Vec::new(),
                })
            }
        })
    };

    // Main run.
    let run_samples = samples("run.duration_s", f.run.duration_s)?;
    // The main run's estimates lag by a sample: its judged record is one sample shorter.
    let settle = settle_check(
        "run.settle_s",
        f.run.settle_s,
        f.run.duration_s,
        run_samples - 1,
    )?;
    let input = sig("run.input", &f.run.input)?;
    let mut run = base(chain.clone(), input, seed.wrapping_add(3));
    run.sensors.encoder_dof = encoder_mass;
    let (extra, sensor_map) =
        extra_sensors(&ctx, &f.plant.sensors.extra, &sensors, &chain, &model)?;
    run.extra_sensors = extra;
    for (i, e) in f.run.external_torques.iter().enumerate() {
        let pre = format!("run.external_torques[{i}]");
        if chain.is_empty() {
            return Err(ctx.err(
                &format!("{pre}.mass"),
                "the chain has zero masses: an external torque needs a mass to act on",
            ));
        }
        if e.mass == 0 || e.mass > chain.len() {
            return Err(ctx.err(
                &format!("{pre}.mass"),
                format!(
                    "must be in 1..={} (1-based mass index), got {}",
                    chain.len(),
                    e.mass
                ),
            ));
        }
        match (&e.signal, &e.contact) {
            (Some(s), None) => run.external.push(sim::ExternalTorque::Signal {
                mass: e.mass,
                signal: sig(&format!("{pre}.signal"), s)?,
            }),
            (None, Some(c)) => {
                run.external
                    .push(sim::ExternalTorque::ContactStop(sim::ContactStop {
                        mass: Some(e.mass),
                        angle: {
                            let at = format!("{pre}.contact.angle_rad");
                            let angle = ctx.finite(&at, c.angle_rad)?;
                            stop_clear_of_start(&ctx, &at, angle, c.side)?
                        },
                        side: match c.side {
                            ContactSide::Positive => sim::StopSide::Positive,
                            ContactSide::Negative => sim::StopSide::Negative,
                        },
                        stiffness: ctx.positive(
                            &format!("{pre}.contact.stiffness_nm_per_rad"),
                            c.stiffness_nm_per_rad,
                        )?,
                        damping: ctx.non_negative(
                            &format!("{pre}.contact.damping_nms_per_rad"),
                            c.damping_nms_per_rad,
                        )?,
                    }))
            }
            _ => return Err(ctx.err(&pre, "give exactly one of `signal` and `contact`")),
        }
    }
    let contact = match &f.run.contact {
        Some(c) => Some(lever_contact(&ctx, c, chain.len())?),
        None => None,
    };
    match f.plant.engine {
        EngineChoice::Exact => {
            if let (Some(c), Some(&j_n)) = (&contact, chain.inertias.last()) {
                // The equivalent stop is a half-plane (rapier's obstacle is a finite box,
                // which a lever can start clear of from either side).
                if let Some(spec) = &f.run.contact {
                    stop_clear_of_start(&ctx, "run.contact.angle_rad", c.angle, spec.side)?;
                }
                let mut stop = c.equivalent_stop(j_n);
                stop.mass = Some(chain.len());
                run.external.push(sim::ExternalTorque::ContactStop(stop));
            }
        }
        EngineChoice::Rapier => {
            let r = &f.plant.rapier;
            let substeps = match r.substeps {
                Some(0) => return Err(ctx.err("plant.rapier.substeps", "must be >= 1, got 0")),
                Some(s) => s,
                None => sim::RapierSettings::default().substeps,
            };
            run.engine = sim::EngineChoice::Rapier(sim::RapierSettings {
                substeps,
                springs: match r.springs {
                    RapierSpringsChoice::AppliedTorques => sim::RapierSprings::AppliedTorques,
                    RapierSpringsChoice::JointMotors => sim::RapierSprings::JointMotors,
                },
                contact,
            });
        }
    }
    check_sim(&ctx, &run, "run")?;

    // Inputs shaped at the model's modes depend on the model fields that set them: when
    // one of those is an oracle, so is every output of the experiment it excites.
    let mut shaped = vec![&f.run.input];
    shaped.extend(
        f.run
            .external_torques
            .iter()
            .filter_map(|e| e.signal.as_ref()),
    );
    shaped.extend(
        f.identification
            .actuator
            .as_ref()
            .and_then(|p| p.input.as_ref()),
    );
    shaped.extend(
        f.identification
            .chain
            .as_ref()
            .and_then(|p| p.input.as_ref()),
    );
    if shaped.iter().any(|s| uses_model_modes(s)) {
        const MODE_FIELDS: [&str; 4] = [
            "model.actuator.inertia_kgm2",
            "model.chain.inertias_kgm2",
            "model.chain.stiffness_nm_per_rad",
            "model.chain.damping_nms_per_rad",
        ];
        let fed: Vec<String> = model
            .oracles
            .iter()
            .filter(|o| MODE_FIELDS.contains(&o.field.as_str()))
            .map(|o| format!("{} (the shapers' modes)", o.field))
            .collect();
        for field in fed {
            model.oracles.push(Oracle {
                field,
                scope: OracleScope::Actuator,
            });
        }
    }

    // Estimators.
    let estimators = crate::estimators_section::validate(
        &ctx.src,
        &f.estimators,
        &model,
        sample_period,
        settle,
    )?;
    if matches!(chain_setup, Some(ChainSetup::Prior))
        && model.stiffness_prior.is_none()
        && estimators.methods.iter().any(|m| m.needs_chain())
    {
        return Err(ctx.err(
            "identification.chain",
            "the chain observers need k and B, and nothing gives them: add an [identification.chain] experiment or known values, or the model's priors (model.chain.stiffness_nm_per_rad, damping_nms_per_rad)",
        ));
    }

    let expect: Vec<(String, f64)> = f.expect.iter().map(|(k, v)| (k.clone(), *v)).collect();
    for (k, v) in &expect {
        let path = format!("expect.\"{k}\"");
        if let Err(e) = expect_bound(&ctx, f, &estimators, chain.len(), &path, k, *v) {
            deferred.push(e);
        }
    }

    // Phase 2b.
    let mut fullband_sim = None;
    let fullband = match &f.identification.fullband {
        None => None,
        Some(p) => {
            let pre = "identification.fullband";
            if chain.is_empty() {
                return Err(ctx.err(pre, "the chain has zero masses: there is nothing to fit"));
            }
            let period = ctx.positive(
                &format!("{pre}.period_s"),
                p.period_s.unwrap_or(defaults::FULLBAND_PERIOD_S),
            )?;
            let per_sample = period / sample_period;
            if (per_sample - per_sample.round()).abs() > 1e-6 * per_sample {
                return Err(ctx.err(
                    &format!("{pre}.period_s"),
                    format!("{period} s is not a whole number of {sample_period} s samples"),
                ));
            }
            let periods = p.periods.unwrap_or(defaults::FULLBAND_PERIODS);
            if periods == 0 {
                return Err(ctx.err(&format!("{pre}.periods"), "must be >= 1, got 0"));
            }
            let settle =
                ctx.non_negative(&format!("{pre}.settle_s"), p.settle_s.unwrap_or(period))?;
            let guess = match &p.guess {
                None | Some(FullbandGuess::Word(_)) => None,
                Some(FullbandGuess::Values {
                    stiffness_nm_per_rad,
                    damping_nms_per_rad,
                }) => Some((
                    ctx.positive(
                        &format!("{pre}.guess.stiffness_nm_per_rad"),
                        *stiffness_nm_per_rad,
                    )?,
                    ctx.positive(
                        &format!("{pre}.guess.damping_nms_per_rad"),
                        *damping_nms_per_rad,
                    )?,
                )),
            };
            if guess.is_none()
                && matches!(chain_setup, Some(ChainSetup::Prior))
                && model.stiffness_prior.is_none()
            {
                return Err(ctx.err(
                    &format!("{pre}.guess"),
                    "the default guess is phase 2's k (or the model's prior), and there is neither: give guess = { stiffness_nm_per_rad, damping_nms_per_rad }",
                ));
            }
            let cfg = base(
                chain.clone(),
                sim::Signal::Constant(0.0),
                seed.wrapping_add(4),
            );
            check_sim(&ctx, &cfg, pre)?;
            fullband_sim = Some(Box::new(cfg));
            Some(FullbandSetup {
                period,
                periods,
                settle,
                peak_current: ctx.positive(
                    &format!("{pre}.peak_current_a"),
                    p.peak_current_a
                        .unwrap_or(defaults::FULLBAND_PEAK_CURRENT_A),
                )?,
                resonance_span: ctx.positive(
                    &format!("{pre}.resonance_span"),
                    p.resonance_span
                        .unwrap_or(defaults::FULLBAND_RESONANCE_SPAN),
                )?,
                lines_per_resonance: p
                    .lines_per_resonance
                    .unwrap_or(defaults::FULLBAND_LINES_PER_RESONANCE)
                    .max(1),
                guess,
                parameterization: match p.parameterization {
                    None | Some(ParameterizationChoice::Uniform) => Parameterization::Uniform,
                    Some(ParameterizationChoice::PerLink) => Parameterization::PerLink,
                },
                use_for_estimators: p.use_for_estimators.unwrap_or(false),
            })
        }
    };

    // Memory (checked once the setup is known): every identification phase's record is
    // held at once, and the main run's unless it is judged sample by sample.
    let fullband_samples = fullband.as_ref().map_or(0, |fb| {
        ((fb.settle + fb.periods as f64 * fb.period) / sample_period).ceil() as u64
    });
    let phases: [(&str, u64); 4] = [
        (
            "identification.actuator.duration_s",
            actuator_sim.as_ref().map_or(0, |p| p.samples as u64),
        ),
        (
            "identification.chain.duration_s",
            chain_sim.as_ref().map_or(0, |p| p.samples as u64),
        ),
        ("identification.fullband.period_s", fullband_samples),
        ("run.duration_s", run_samples as u64),
    ];
    if let flexsense_estimators::filters::Differentiator::SavitzkyGolay { half_window, .. } =
        estimators.differentiator
        && 2 * half_window + 1 > run_samples
    {
        return Err(ctx.err(
            "estimators.differentiator.window",
            format!(
                "{} samples is longer than the run ({run_samples} samples)",
                2 * half_window + 1
            ),
        ));
    }

    let setup = Setup {
        sample_period,
        model,
        estimators,
        actuator: actuator_setup,
        chain: chain_setup,
        fullband,
        settle,
    };
    if let Some((field, message)) = setup.encoder_place_error() {
        return Err(ctx.err(field, message));
    }
    let per_sample = crate::limits::bytes_per_sample(chain.len());
    let identification: u64 = phases[..3]
        .iter()
        .map(|(_, n)| n.saturating_mul(per_sample))
        .fold(0, u64::saturating_add);
    let kept_bytes = identification.saturating_add((run_samples as u64).saturating_mul(per_sample));
    // The least this experiment needs: its main run not kept where its methods allow
    // (then the phases are what to shorten).
    let run_bytes = (run_samples as u64).saturating_mul(per_sample);
    let refusal = crate::online::refusal(&setup);
    let bounded = refusal.is_none() && run_bytes > crate::limits::BOUNDED_RUN_BYTES;
    let (needed, candidates) = if bounded {
        (
            identification.saturating_add(crate::limits::BOUNDED_RUN_BYTES),
            &phases[..3],
        )
    } else {
        (kept_bytes, &phases[..])
    };
    let limit = crate::limits::memory_limit();
    if needed > limit {
        let (field, n) = candidates
            .iter()
            .max_by_key(|(_, n)| *n)
            .copied()
            .filter(|(_, n)| *n > 0)
            .unwrap_or(phases[3]);
        return Err(ctx.err(
            field,
            format!(
                "the experiment needs about {} ({n} samples in its longest phase, about {per_sample} bytes per sample with {} masses), above the memory limit of {}: shorten it, or raise the limit with --memory-limit{}",
                crate::limits::gib(needed),
                chain.len(),
                crate::limits::gib(limit),
                match &refusal {
                    Some(why) if field == "run.duration_s" => format!(
                        " (the main run is kept whole: {why}; without those methods it would be judged sample by sample in bounded memory)"
                    ),
                    _ => String::new(),
                }
            ),
        ));
    }
    Ok(Plan {
        name: name.clone(),
        description: f.scenario.description.clone(),
        seed,
        setup,
        actuator_sim,
        chain_sim,
        fullband_sim,
        run: Box::new(run),
        run_samples,
        sensor_map,
        expect,
        kept_bytes,
    })
}

/// The plant's extra sensors (`[[plant.sensors.extra]]`) as the simulator's, and for
/// each of the model's (`[[model.sensors.extra]]`) the index of the plant's sensor at
/// the same place: a model sensor the plant does not have is refused.
fn extra_sensors(
    ctx: &Ctx<'_>,
    plant: &[PlantExtraSensor],
    main: &sim::Sensors,
    chain: &sim::Chain,
    model: &crate::setup::Model,
) -> Result<(Vec<sim::ExtraSensor>, Vec<usize>), ScenarioError> {
    use crate::setup::SensorSpec;
    let n = chain.len();
    let mut out = Vec::with_capacity(plant.len());
    for (i, e) in plant.iter().enumerate() {
        let pre = format!("plant.sensors.extra[{i}]");
        out.push(match *e {
            PlantExtraSensor::Encoder {
                mass,
                counts_per_rev,
            } => {
                if mass > n {
                    return Err(ctx.err(
                        &format!("{pre}.mass"),
                        format!("the chain has {n} masses (0 is the motor), got {mass}"),
                    ));
                }
                sim::ExtraSensor::Encoder {
                    dof: mass,
                    counts_per_rev: match counts_per_rev {
                        None => main.encoder_counts_per_rev,
                        Some(0) => None,
                        Some(c) => Some(c),
                    },
                }
            }
            PlantExtraSensor::LinkTorque { link, noise_std_nm } => {
                if link == 0 || link > n {
                    return Err(ctx.err(
                        &format!("{pre}.link"),
                        format!(
                            "links are numbered 1..={n} (link l joins mass l-1 and l), got {link}"
                        ),
                    ));
                }
                sim::ExtraSensor::LinkTorque {
                    link,
                    noise_std: ctx.non_negative(&format!("{pre}.noise_std_nm"), noise_std_nm)?,
                }
            }
        });
    }
    let mut map = Vec::with_capacity(model.extra_sensors.len());
    for (i, spec) in model.extra_sensors.iter().enumerate() {
        let found = out.iter().position(|p| match (*spec, *p) {
            (SensorSpec::Encoder { mass, .. }, sim::ExtraSensor::Encoder { dof, .. }) => {
                mass == dof
            }
            (SensorSpec::LinkTorque { link, .. }, sim::ExtraSensor::LinkTorque { link: l, .. }) => {
                link == l
            }
            _ => false,
        });
        match found {
            Some(j) => map.push(j),
            None => {
                return Err(ctx.err(
                    &format!("model.sensors.extra[{i}]"),
                    format!(
                        "the model declares a sensor ({}) the plant does not have: add it to [[plant.sensors.extra]]",
                        spec.column()
                    ),
                ));
            }
        }
    }
    Ok((out, map))
}

/// True when a signal (or one inside it) is shaped at the default modes, the model's.
fn uses_model_modes(s: &SignalSpec) -> bool {
    match s {
        SignalSpec::Shaped {
            signal,
            modes_rad_per_s,
            ..
        } => modes_rad_per_s.is_none() || uses_model_modes(signal),
        SignalSpec::Sum { terms } => terms.iter().any(uses_model_modes),
        _ => false,
    }
}

/// The true actuator as known values: every term the plant has, at its true value,
/// relative to the model's nominal actuator (the `known = "truth"` oracle of phase 1).
pub fn truth_actuator(a: &sim::Actuator, nominal: &sim::NominalActuator) -> ActuatorSetup {
    use flexsense_estimators::actuator_identification::Regressor;
    let mut regressors = vec![
        Regressor::TorqueConstantError,
        Regressor::ViscousFriction,
        Regressor::InertiaMismatch,
    ];
    if a.friction.coulomb > 0.0 {
        regressors.push(Regressor::CoulombFriction {
            velocity_scale: a.friction.coulomb_velocity_scale,
        });
    }
    for h in &a.ripple {
        regressors.push(Regressor::RippleCos { order: h.order });
        regressors.push(Regressor::RippleSin { order: h.order });
    }
    for h in &a.cogging {
        regressors.push(Regressor::CoggingCos { order: h.order });
        regressors.push(Regressor::CoggingSin { order: h.order });
    }
    let values = regressors
        .iter()
        .map(|r| truth_of_regressor(*r, a, nominal))
        .collect();
    ActuatorSetup::Known { regressors, values }
}

/// The true value of a regressor's coefficient, SI units, relative to `nominal`.
pub fn truth_of_regressor(
    r: flexsense_estimators::actuator_identification::Regressor,
    a: &sim::Actuator,
    nominal: &sim::NominalActuator,
) -> f64 {
    use flexsense_estimators::actuator_identification::Regressor;
    let harmonic = |list: &[sim::Harmonic], order: u32, cos: bool| {
        list.iter()
            .find(|h| h.order == order)
            .map_or(0.0, |h| if cos { h.cos } else { h.sin })
    };
    match r {
        Regressor::InertiaMismatch => a.inertia - nominal.inertia,
        Regressor::ViscousFriction => a.friction.viscous,
        Regressor::CoulombFriction { .. } => a.friction.coulomb,
        Regressor::TorqueConstantError => a.torque_constant - nominal.torque_constant,
        Regressor::RippleCos { order } => a.torque_constant * harmonic(&a.ripple, order, true),
        Regressor::RippleSin { order } => a.torque_constant * harmonic(&a.ripple, order, false),
        Regressor::CoggingCos { order } => harmonic(&a.cogging, order, true),
        Regressor::CoggingSin { order } => harmonic(&a.cogging, order, false),
        Regressor::Offset => 0.0,
    }
}

/// `[run.contact]`, validated (the same checks on both engines).
fn lever_contact(
    ctx: &Ctx<'_>,
    c: &LeverContactSpec,
    masses: usize,
) -> Result<sim::RapierContact, ScenarioError> {
    let pre = "run.contact";
    if masses == 0 {
        return Err(ctx.err(
            pre,
            "the lever sits on the last mass, and the chain has none (plant.chain.inertias_kgm2 = [])",
        ));
    }
    let lever_length = ctx.positive(&format!("{pre}.lever_length_m"), c.lever_length_m)?;
    let lever_width = ctx.positive(&format!("{pre}.lever_width_m"), c.lever_width_m)?;
    if lever_width >= lever_length {
        return Err(ctx.err(
            &format!("{pre}.lever_width_m"),
            format!("must be below lever_length_m ({lever_length} m), got {lever_width} m"),
        ));
    }
    let angle = ctx.finite(&format!("{pre}.angle_rad"), c.angle_rad)?;
    if angle.abs() >= std::f64::consts::PI {
        return Err(ctx.err(
            &format!("{pre}.angle_rad"),
            format!("must be in (-pi, pi), got {angle}"),
        ));
    }
    let restitution = ctx.non_negative(&format!("{pre}.restitution"), c.restitution)?;
    if restitution > 1.0 {
        return Err(ctx.err(
            &format!("{pre}.restitution"),
            format!("must be in [0, 1], got {restitution}"),
        ));
    }
    Ok(sim::RapierContact {
        lever_length,
        lever_width,
        angle,
        side: match c.side {
            ContactSide::Positive => sim::StopSide::Positive,
            ContactSide::Negative => sim::StopSide::Negative,
        },
        natural_frequency: ctx.positive(
            &format!("{pre}.natural_frequency_hz"),
            c.natural_frequency_hz,
        )?,
        damping_ratio: ctx.non_negative(&format!("{pre}.damping_ratio"), c.damping_ratio)?,
        restitution,
    })
}

/// `identification.actuator.anchor`; `"truth"` (the true k_t) is an oracle.
fn anchor(
    ctx: &Ctx<'_>,
    a: Option<&AnchorSpec>,
    actuator: &sim::Actuator,
    oracle: &mut dyn FnMut(&str, OracleScope),
) -> Result<AnchorPlan, ScenarioError> {
    let path = "identification.actuator.anchor";
    Ok(match a {
        None | Some(AnchorSpec::Word(AnchorWord::Nominal)) => AnchorPlan::Nominal,
        Some(AnchorSpec::Word(AnchorWord::Truth)) => {
            oracle(path, OracleScope::Actuator);
            AnchorPlan::TorqueConstant(actuator.torque_constant)
        }
        Some(AnchorSpec::Value(v)) => match (v.torque_constant_nm_per_a, v.inertia_kgm2) {
            (Some(k), None) => AnchorPlan::TorqueConstant(
                ctx.positive(&format!("{path}.torque_constant_nm_per_a"), k)?,
            ),
            (None, Some(j)) => {
                AnchorPlan::Inertia(ctx.positive(&format!("{path}.inertia_kgm2"), j)?)
            }
            _ => {
                return Err(ctx.err(
                    path,
                    "give exactly one of torque_constant_nm_per_a and inertia_kgm2",
                ));
            }
        },
    })
}

/// The true actuator of `[plant.actuator]` (defaults: paper Table I, no ripple, no friction).
fn actuator(ctx: &Ctx<'_>, a: &Actuator) -> Result<sim::Actuator, ScenarioError> {
    let nominal = sim::NominalActuator::default();
    let pre = "plant.actuator";
    let harmonics = |name: &str, list: &[Harmonic]| -> Result<Vec<sim::Harmonic>, ScenarioError> {
        list.iter()
            .enumerate()
            .map(|(i, h)| {
                if h.order == 0 {
                    return Err(ctx.err(&format!("{pre}.{name}[{i}].order"), "must be >= 1, got 0"));
                }
                Ok(sim::Harmonic {
                    order: h.order,
                    cos: ctx.finite(&format!("{pre}.{name}[{i}].cos"), h.cos)?,
                    sin: ctx.finite(&format!("{pre}.{name}[{i}].sin"), h.sin)?,
                })
            })
            .collect()
    };
    let pole_pairs = a.pole_pairs.unwrap_or(defaults::POLE_PAIRS);
    if pole_pairs == 0 {
        return Err(ctx.err(&format!("{pre}.pole_pairs"), "must be >= 1, got 0"));
    }
    let (input, torque_constant) = match a.input {
        InputChoice::Current => (
            sim::ActuatorInput::Current,
            ctx.positive(
                &format!("{pre}.torque_constant_nm_per_a"),
                a.torque_constant_nm_per_a
                    .unwrap_or(nominal.torque_constant),
            )?,
        ),
        InputChoice::Torque if a.torque_constant_nm_per_a.is_some() => {
            return Err(ctx.err(
                &format!("{pre}.torque_constant_nm_per_a"),
                "not used with input = \"torque\" (the drive commands its torque: 1 N·m per N·m); remove it",
            ));
        }
        InputChoice::Torque => (sim::ActuatorInput::Torque, 1.0),
    };
    Ok(sim::Actuator {
        input,
        inertia: ctx.positive(
            &format!("{pre}.inertia_kgm2"),
            a.inertia_kgm2.unwrap_or(nominal.inertia),
        )?,
        torque_constant,
        pole_pairs,
        ripple: harmonics("ripple", &a.ripple)?,
        cogging: harmonics("cogging", &a.cogging)?,
        friction: sim::Friction {
            viscous: ctx.non_negative(
                &format!("{pre}.viscous_friction_nms_per_rad"),
                a.viscous_friction_nms_per_rad,
            )?,
            coulomb: ctx
                .non_negative(&format!("{pre}.coulomb_friction_nm"), a.coulomb_friction_nm)?,
            coulomb_velocity_scale: ctx.positive(
                &format!("{pre}.coulomb_velocity_scale_rad_per_s"),
                a.coulomb_velocity_scale_rad_per_s
                    .unwrap_or(defaults::COULOMB_VELOCITY_SCALE_RAD_PER_S),
            )?,
        },
        current_loop_bandwidth: match a.current_loop_bandwidth_rad_per_s {
            Some(w) => Some(ctx.positive(&format!("{pre}.current_loop_bandwidth_rad_per_s"), w)?),
            None => None,
        },
    })
}

fn chain(ctx: &Ctx<'_>, c: &Chain) -> Result<sim::Chain, ScenarioError> {
    let pre = "plant.chain";
    let n = c.inertias_kgm2.len();
    if n > sim::MAX_MASSES {
        return Err(ctx.err(
            &format!("{pre}.inertias_kgm2"),
            format!("{n} masses: at most {}", sim::MAX_MASSES),
        ));
    }
    let inertias = c
        .inertias_kgm2
        .iter()
        .enumerate()
        .map(|(i, &j)| ctx.positive(&format!("{pre}.inertias_kgm2[{i}]"), j))
        .collect::<Result<Vec<_>, _>>()?;
    // A stiffness must be > 0 (a link without one detaches the rest of the chain); the
    // others >= 0. Both say the same whether the value is negative or zero.
    let check = |path: &str, name: &str, x: f64| -> Result<f64, ScenarioError> {
        if name == "stiffness_nm_per_rad" && x.is_finite() && x <= 0.0 {
            return Err(ctx.err(
                path,
                format!("must be > 0, got {x:e}: a link without stiffness detaches the rest of the chain"),
            ));
        }
        ctx.non_negative(path, x)
    };
    let per_link = |name: &str, v: &Option<PerLink>| -> Result<Vec<f64>, ScenarioError> {
        match v {
            None if n == 0 => Ok(Vec::new()),
            None => Err(ctx.err(
                &format!("{pre}.{name}"),
                format!("required: the chain has {n} links"),
            )),
            Some(PerLink::Uniform(x)) => {
                let x = check(&format!("{pre}.{name}"), name, *x)?;
                Ok(vec![x; n])
            }
            Some(PerLink::PerLink(list)) => {
                if list.len() != n {
                    let per = if name.starts_with("ground_") {
                        "mass"
                    } else {
                        "link"
                    };
                    return Err(ctx.err(
                        &format!("{pre}.{name}"),
                        format!(
                            "expected one value per {per} ({n}, as many as inertias_kgm2), got {}",
                            list.len()
                        ),
                    ));
                }
                list.iter()
                    .enumerate()
                    .map(|(i, &x)| check(&format!("{pre}.{name}[{i}]"), name, x))
                    .collect()
            }
        }
    };
    let k = per_link("stiffness_nm_per_rad", &c.stiffness_nm_per_rad)?;
    let b = per_link("damping_nms_per_rad", &c.damping_nms_per_rad)?;
    let gear_ratios = match &c.gear_ratios {
        None => Vec::new(),
        Some(r) if r.len() != n => {
            return Err(ctx.err(
                &format!("{pre}.gear_ratios"),
                format!(
                    "expected one ratio per link ({n}, as many as inertias_kgm2), got {}",
                    r.len()
                ),
            ));
        }
        Some(r) => r
            .iter()
            .enumerate()
            .map(|(i, &x)| ctx.positive(&format!("{pre}.gear_ratios[{i}]"), x))
            .collect::<Result<Vec<_>, _>>()?,
    };
    let per_mass = |name: &str, v: &Option<PerLink>| -> Result<Vec<f64>, ScenarioError> {
        match v {
            None => Ok(Vec::new()),
            Some(_) if n == 0 => Err(ctx.err(
                &format!("{pre}.{name}"),
                "the chain has no masses (inertias_kgm2 = [])",
            )),
            Some(_) => per_link(name, v),
        }
    };
    let kg = per_mass(
        "ground_stiffness_nm_per_rad",
        &c.ground_stiffness_nm_per_rad,
    )?;
    let cg = per_mass("ground_damping_nms_per_rad", &c.ground_damping_nms_per_rad)?;
    let ground = if kg.is_empty() && cg.is_empty() {
        Vec::new()
    } else {
        (0..n)
            .map(|i| sim::Ground {
                stiffness: kg.get(i).copied().unwrap_or(0.0),
                damping: cg.get(i).copied().unwrap_or(0.0),
            })
            .collect()
    };
    Ok(sim::Chain {
        inertias,
        links: k
            .into_iter()
            .zip(b)
            .map(|(stiffness, damping)| sim::Link { stiffness, damping })
            .collect(),
        gear_ratios,
        ground,
    })
}

fn sensors(ctx: &Ctx<'_>, s: &Sensors, seed: u64) -> Result<(sim::Sensors, f64), ScenarioError> {
    let pre = "plant.sensors";
    let (mut out, period) = match s.preset {
        SensorPreset::Ideal => (
            sim::Sensors {
                velocity: sim::VelocityMeasurement::Ideal,
                ..sim::Sensors::default()
            },
            1e-4,
        ),
        SensorPreset::Lab => (
            sim::Sensors {
                encoder_counts_per_rev: Some(65_536),
                velocity: sim::VelocityMeasurement::BackwardDifference,
                current_noise_std: 5e-3,
                current_offset: 0.0,
                current_adc_bits: Some(12),
                current_adc_range: 5.0,
                seed,
                encoder_dof: 0,
            },
            1e-3,
        ),
        SensorPreset::Coarse => (
            sim::Sensors {
                encoder_counts_per_rev: Some(8_000),
                velocity: sim::VelocityMeasurement::BackwardDifference,
                current_noise_std: 20e-3,
                current_offset: 0.0,
                current_adc_bits: Some(10),
                current_adc_range: 5.0,
                seed,
                encoder_dof: 0,
            },
            1e-3,
        ),
    };
    if let Some(c) = s.encoder_counts_per_rev {
        if c == 1 {
            // One count a revolution is no encoder (as the model's field says).
            return Err(ctx.err(
                &format!("{pre}.encoder_counts_per_rev"),
                "must be 0 (none) or >= 2, got 1",
            ));
        }
        out.encoder_counts_per_rev = if c == 0 { None } else { Some(c) };
    }
    if let Some(v) = s.velocity {
        out.velocity = match v {
            VelocityChoice::BackwardDifference => sim::VelocityMeasurement::BackwardDifference,
            VelocityChoice::Ideal => sim::VelocityMeasurement::Ideal,
        };
    }
    if let Some(v) = s.current_noise_std_a {
        out.current_noise_std = ctx.non_negative(&format!("{pre}.current_noise_std_a"), v)?;
    }
    if let Some(v) = s.current_offset_a {
        out.current_offset = ctx.finite(&format!("{pre}.current_offset_a"), v)?;
    }
    if let Some(b) = s.current_adc_bits {
        if b > 32 {
            return Err(ctx.err(
                &format!("{pre}.current_adc_bits"),
                format!("must be in 0..=32 (0 = no quantization), got {b}"),
            ));
        }
        out.current_adc_bits = if b == 0 { None } else { Some(b) };
    }
    if let Some(v) = s.current_adc_range_a {
        out.current_adc_range = ctx.positive(&format!("{pre}.current_adc_range_a"), v)?;
    }
    out.seed = seed;
    Ok((out, period))
}

/// Convert a signal spec. Shaped signals default to every flexible mode of the chain.
fn signal(
    ctx: &Ctx<'_>,
    path: &str,
    s: &SignalSpec,
    modes: Option<&sim::Modes>,
    nyquist: f64,
    seed: u64,
) -> Result<sim::Signal, ScenarioError> {
    Ok(match s {
        SignalSpec::Constant { value } => {
            sim::Signal::Constant(ctx.finite(&format!("{path}.value"), *value)?)
        }
        SignalSpec::Step {
            time_s,
            before,
            after,
        } => sim::Signal::Step {
            time: *time_s,
            before: *before,
            after: *after,
        },
        SignalSpec::Pulse {
            start_s,
            width_s,
            amplitude,
        } => sim::Signal::Pulse {
            start: *start_s,
            width: ctx.positive(&format!("{path}.width_s"), *width_s)?,
            amplitude: *amplitude,
        },
        SignalSpec::Sine {
            amplitude,
            frequency_rad_per_s,
            phase_rad,
        } => sim::Signal::Sine(Sine {
            amplitude: *amplitude,
            frequency: ctx
                .non_negative(&format!("{path}.frequency_rad_per_s"), *frequency_rad_per_s)?,
            phase: *phase_rad,
        }),
        SignalSpec::SumOfSines { components } => sim::Signal::SumOfSines(
            components
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    Ok(Sine {
                        amplitude: c.amplitude,
                        frequency: ctx.non_negative(
                            &format!("{path}.components[{i}].frequency_rad_per_s"),
                            c.frequency_rad_per_s,
                        )?,
                        phase: c.phase_rad,
                    })
                })
                .collect::<Result<_, ScenarioError>>()?,
        ),
        SignalSpec::Multisine {
            amplitude,
            frequencies_rad_per_s,
        } => {
            if frequencies_rad_per_s.is_empty() {
                return Err(ctx.err(
                    &format!("{path}.frequencies_rad_per_s"),
                    "needs at least one line",
                ));
            }
            sim::Signal::Multisine {
                amplitude: MultisineAmplitude::PerLine(
                    ctx.non_negative(&format!("{path}.amplitude"), *amplitude)?,
                ),
                lines: frequencies_rad_per_s.clone(),
                phases: MultisinePhases::Schroeder,
            }
        }
        SignalSpec::Chirp {
            amplitude,
            start_frequency_rad_per_s,
            end_frequency_rad_per_s,
            duration_s,
            logarithmic,
        } => sim::Signal::Chirp {
            amplitude: *amplitude,
            start_frequency: *start_frequency_rad_per_s,
            end_frequency: *end_frequency_rad_per_s,
            duration: ctx.positive(&format!("{path}.duration_s"), *duration_s)?,
            sweep: if *logarithmic {
                Sweep::Logarithmic
            } else {
                Sweep::Linear
            },
        },
        SignalSpec::Noise {
            std,
            low_rad_per_s,
            high_rad_per_s,
            seed: offset,
        } => sim::Signal::BandLimitedNoise {
            std: ctx.non_negative(&format!("{path}.std"), *std)?,
            low: *low_rad_per_s,
            high: *high_rad_per_s,
            seed: seed
                .wrapping_add(*offset)
                .wrapping_mul(0x9E37_79B9_7F4A_7C15),
        },
        SignalSpec::Csv {
            path: file,
            time_column,
            value_column,
        } => {
            let full = ctx.dir.join(file);
            let here = format!("{path}.path");
            // A scenario reads files of its own directory tree only (no `..`, no absolute
            // path elsewhere), and only regular files of bounded size.
            let root = ctx.dir.canonicalize().map_err(|e| {
                ctx.err(
                    &here,
                    format!(
                        "cannot resolve the scenario's directory {}: {e}",
                        ctx.dir.display()
                    ),
                )
            })?;
            let resolved = full
                .canonicalize()
                .map_err(|e| ctx.err(&here, format!("cannot read {}: {e}", full.display())))?;
            if !resolved.starts_with(&root) {
                return Err(ctx.err(
                    &here,
                    format!(
                        "{} is outside the scenario's directory {}: copy the file next to the scenario",
                        full.display(),
                        root.display()
                    ),
                ));
            }
            crate::limits::check_input_file(&resolved).map_err(|m| ctx.err(&here, m))?;
            let samples = SampledSignal::from_csv(&resolved, time_column, value_column)
                .map_err(|e| ctx.err(&here, e.to_string()))?;
            sim::Signal::Samples(samples)
        }
        SignalSpec::Sum { terms } => sim::Signal::Sum(
            terms
                .iter()
                .enumerate()
                .map(|(i, t)| signal(ctx, &format!("{path}.terms[{i}]"), t, modes, nyquist, seed))
                .collect::<Result<_, _>>()?,
        ),
        SignalSpec::Shaped {
            signal: inner,
            shaper,
            modes_rad_per_s,
            damping_ratio,
        } => {
            let inner = signal(ctx, &format!("{path}.signal"), inner, modes, nyquist, seed)?;
            let targets: Vec<(f64, f64)> = match modes_rad_per_s {
                Some(list) => list
                    .iter()
                    .enumerate()
                    .map(|(i, &w)| {
                        Ok((
                            ctx.positive(&format!("{path}.modes_rad_per_s[{i}]"), w)?,
                            damping_ratio.unwrap_or(0.0),
                        ))
                    })
                    .collect::<Result<_, ScenarioError>>()?,
                None => {
                    let flexible = &modes
                        .ok_or_else(|| {
                            ctx.err(
                                &format!("{path}.modes_rad_per_s"),
                                "the default is every flexible mode of the model's chain, and the model has no stiffness: give model.chain.stiffness_nm_per_rad (and damping_nms_per_rad), or list the modes",
                            )
                        })?
                        .flexible;
                    // A mode at or above Nyquist has no shaper (its impulses would be
                    // closer than a sample): name it, on the key the user left out.
                    if let Some((i, m)) = flexible
                        .iter()
                        .enumerate()
                        .find(|(_, m)| m.natural_frequency >= nyquist)
                    {
                        let below: Vec<String> = flexible
                            .iter()
                            .filter(|m| m.natural_frequency < nyquist)
                            .map(|m| format!("{:.4}", m.natural_frequency))
                            .collect();
                        return Err(ctx.err(
                            &format!("{path}.modes_rad_per_s"),
                            format!(
                                "not given, so every flexible mode of the model's chain is shaped, and its mode {} at {:.4} rad/s is at or above Nyquist ({nyquist:.4} rad/s), where no shaper acts: {}, or a shorter plant.timing.sample_period_s",
                                i + 1,
                                m.natural_frequency,
                                if below.is_empty() {
                                    "no mode of the model is below it: drop the shaper".to_owned()
                                } else {
                                    format!("list the modes to shape (the model's below Nyquist: [{}])", below.join(", "))
                                }
                            ),
                        ));
                    }
                    flexible
                }
                .iter()
                    .map(|m| {
                        (
                            m.natural_frequency,
                            damping_ratio.unwrap_or(m.damping_ratio.max(0.0)),
                        )
                    })
                    .collect(),
            };
            if targets.is_empty() {
                let list = |v: &[f64]| {
                    v.iter()
                        .map(|x| format!("{x:.4}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                // Modes there, all overdamped: say so, with what they are.
                let why = match modes {
                    _ if modes_rad_per_s.is_some() => {
                        "an empty list shapes nothing: list the modes to shape, or drop the shaper"
                            .to_owned()
                    }
                    Some(m) if !m.overdamped.is_empty() => format!(
                        "the model's chain has no underdamped mode to shape for: its modes are overdamped (decay rates [{}] 1/s; undamped natural frequencies [{}] rad/s), and a shaper cancels a ringing mode only: list the frequencies to shape, or drop the shaper",
                        list(&m.overdamped),
                        list(&m.undamped_frequencies)
                    ),
                    _ => "the chain has no flexible mode to shape for: list the frequencies"
                        .to_owned(),
                };
                return Err(ctx.err(&format!("{path}.modes_rad_per_s"), why));
            }
            if let Some(z) = damping_ratio
                && !(0.0..1.0).contains(z)
            {
                return Err(ctx.err(
                    &format!("{path}.damping_ratio"),
                    format!("must be in [0, 1), got {z}"),
                ));
            }
            let shapers = targets
                .into_iter()
                .map(|(frequency, damping_ratio)| match shaper {
                    ShaperKind::Zv => Shaper::Zv {
                        frequency,
                        damping_ratio,
                    },
                    ShaperKind::Zvd => Shaper::Zvd {
                        frequency,
                        damping_ratio,
                    },
                    ShaperKind::Notch => Shaper::Notch {
                        frequency,
                        width: 0.5 * frequency,
                    },
                })
                .collect();
            sim::Signal::Shaped {
                signal: Box::new(inner),
                shapers,
            }
        }
    })
}

/// The sine frequencies a signal is made of (through shaping, sums and scaling), rad/s,
/// ascending, positive, deduplicated.
pub(crate) fn sine_lines(s: &sim::Signal) -> Vec<f64> {
    let mut out: Vec<f64> = match s {
        sim::Signal::Sine(x) => vec![x.frequency],
        sim::Signal::SumOfSines(v) => v.iter().map(|x| x.frequency).collect(),
        sim::Signal::Multisine { lines, .. } => lines.clone(),
        sim::Signal::Shaped { signal, .. }
        | sim::Signal::Scaled { signal, .. }
        | sim::Signal::Delayed { signal, .. } => sine_lines(signal),
        sim::Signal::Sum(v) => v.iter().flat_map(sine_lines).collect(),
        _ => Vec::new(),
    };
    out.retain(|w| *w > 0.0);
    out.sort_by(f64::total_cmp);
    out.dedup();
    out
}

/// Build the simulator once to surface every remaining error (signals,
/// unresolved modes), translated to the scenario's field names.
fn check_sim(ctx: &Ctx<'_>, cfg: &sim::SimConfig, phase: &str) -> Result<(), ScenarioError> {
    match sim::Simulator::new(cfg.clone()) {
        Ok(_) => Ok(()),
        Err(sim::SimError::Signal {
            field,
            source:
                sim::signal::SignalError::InvalidParameter {
                    path,
                    value,
                    requirement,
                },
        }) => {
            // The signal's own path (`Sum[1].Chirp.end_frequency`) as the file's keys.
            let field = scenario_field(&field, phase);
            let key = signal_key(&path);
            Err(ctx.err(
                &format!("{field}{key}"),
                format!("got {value}: {requirement}"),
            ))
        }
        Err(e) => {
            let field = scenario_field(e.field(), phase);
            Err(ctx.err(&field, e.reason()))
        }
    }
}

/// A simulator signal's parameter path (`Sum[1].Chirp.end_frequency`, the signal kinds
/// as types) as the scenario's keys under the signal (`.terms[1].end_frequency_rad_per_s`);
/// a part with no key of its own (a shaper's impulses, an internal wrapper) is left out.
fn signal_key(path: &str) -> String {
    // The simulator's signal kinds, as its paths name them.
    const SIGNAL_KINDS: [&str; 14] = [
        "Constant",
        "Step",
        "Pulse",
        "Sine",
        "SumOfSines",
        "Multisine",
        "Chirp",
        "BandLimitedNoise",
        "Shaped",
        "Samples",
        "Sum",
        "Scaled",
        "Delayed",
        "Window",
    ];
    let mut out = String::new();
    let mut kind = "";
    // Where a shaper's `.modes_rad_per_s[i]` starts in `out`: its damping ratio is the
    // signal's one `damping_ratio` key instead.
    let mut shaper_at = None;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, Some(rest.trim_end_matches(']'))),
            None => (part, None),
        };
        if kind == "Shaped" && name == "damping_ratio" {
            if let Some(at) = shaper_at.take() {
                out.truncate(at);
                out.push_str(".damping_ratio");
            }
            continue;
        }
        if kind == "Shaped" && name == "shapers" {
            shaper_at = Some(out.len());
        }
        let is_kind = SIGNAL_KINDS.contains(&name);
        let key = match (kind, name) {
            (_, "Sum") => Some("terms"),
            (_, "SumOfSines") => Some("components"),
            _ if is_kind => None,
            (_, "signal") => Some("signal"),
            ("Shaped", "shapers") => Some("modes_rad_per_s"),
            ("Constant", "0") => Some("value"),
            ("Step", "time") => Some("time_s"),
            ("Pulse", "start") => Some("start_s"),
            ("Pulse", "width") => Some("width_s"),
            ("Chirp", "start_frequency") => Some("start_frequency_rad_per_s"),
            ("Chirp", "end_frequency") => Some("end_frequency_rad_per_s"),
            ("Chirp", "duration") => Some("duration_s"),
            ("BandLimitedNoise", "low") => Some("low_rad_per_s"),
            ("BandLimitedNoise", "high") => Some("high_rad_per_s"),
            ("Sine" | "SumOfSines", "frequency") => Some("frequency_rad_per_s"),
            ("Sine" | "SumOfSines", "phase") => Some("phase_rad"),
            ("Multisine", "lines") => Some("frequencies_rad_per_s"),
            ("Shaped", _) => None,
            (_, other) => Some(other),
        };
        if is_kind {
            kind = name;
        }
        if let Some(k) = key {
            out.push('.');
            out.push_str(k);
            if let Some(i) = index {
                out.push_str(&format!("[{i}]"));
            }
        }
    }
    out
}

/// Map a simulator field path (`chain.inertias[2]`) to the scenario's (`plant.chain.inertias_kgm2[2]`).
pub fn scenario_field(sim_field: &str, phase: &str) -> String {
    const MAP: &[(&str, &str)] = &[
        ("chain.inertias", "plant.chain.inertias_kgm2"),
        ("chain.gear_ratios", "plant.chain.gear_ratios"),
        ("timing.sample_period", "plant.timing.sample_period_s"),
        ("timing.substeps", "plant.timing.substeps"),
        ("timing", "plant.timing"),
        ("sensors", "plant.sensors"),
        ("actuator.inertia", "plant.actuator.inertia_kgm2"),
        (
            "actuator.torque_constant",
            "plant.actuator.torque_constant_nm_per_a",
        ),
        (
            "actuator.friction.viscous",
            "plant.actuator.viscous_friction_nms_per_rad",
        ),
        (
            "actuator.friction.coulomb",
            "plant.actuator.coulomb_friction_nm",
        ),
        (
            "actuator.current_loop_bandwidth",
            "plant.actuator.current_loop_bandwidth_rad_per_s",
        ),
        ("actuator", "plant.actuator"),
        ("nominal", "plant.nominal"),
    ];
    if let Some(name) = sim_field.strip_prefix("engine.rapier.contact.") {
        let suffixed = match name {
            "lever_length" => "lever_length_m",
            "lever_width" => "lever_width_m",
            "angle" => "angle_rad",
            "natural_frequency" => "natural_frequency_hz",
            other => other,
        };
        return format!("run.contact.{suffixed}");
    }
    if sim_field == "engine.rapier.contact" {
        return "run.contact".to_owned();
    }
    if let Some(rest) = sim_field.strip_prefix("engine.rapier.") {
        return format!("plant.rapier.{rest}");
    }
    if sim_field == "engine" || sim_field.starts_with("engine.") {
        return "plant.engine".to_owned();
    }
    if let Some(rest) = sim_field.strip_prefix("chain.links[") {
        let idx = rest.split(']').next().unwrap_or("0");
        let what = if rest.contains("damping") {
            "damping_nms_per_rad"
        } else {
            "stiffness_nm_per_rad"
        };
        return format!("plant.chain.{what}[{idx}]");
    }
    if let Some(rest) = sim_field.strip_prefix("chain.ground[") {
        let idx = rest.split(']').next().unwrap_or("0");
        let what = if rest.contains("damping") {
            "ground_damping_nms_per_rad"
        } else {
            "ground_stiffness_nm_per_rad"
        };
        return format!("plant.chain.{what}[{idx}]");
    }
    if let Some(rest) = sim_field.strip_prefix("external[") {
        return format!("run.external_torques[{rest}");
    }
    if sim_field == "input" || sim_field.starts_with("input.") {
        return format!("{phase}.input{}", &sim_field[5..]);
    }
    for (from, to) in MAP {
        if let Some(rest) = sim_field.strip_prefix(from) {
            return format!("{to}{rest}");
        }
    }
    format!("{phase}: {sim_field}")
}

/// `message` with the simulator's chain and actuator field names in it
/// (`chain.links[0].stiffness`, `actuator.inertia`) said as the file's, in `section`
/// (`"plant"` or `"model"`: `model.chain.stiffness_nm_per_rad[0]`).
pub fn scenario_words(message: &str, section: &str) -> String {
    let in_word = |c: char| c.is_alphanumeric() || "_.[]".contains(c);
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while !rest.is_empty() {
        let start = rest.find(in_word).unwrap_or(rest.len());
        out.push_str(&rest[..start]);
        rest = &rest[start..];
        let end = rest.find(|c| !in_word(c)).unwrap_or(rest.len());
        let (word, tail) = rest[..end].split_at(rest[..end].trim_end_matches('.').len());
        if word.starts_with("chain.") || word.starts_with("actuator.") {
            let named = scenario_field(word, section);
            match named.strip_prefix("plant.") {
                Some(field) => out.push_str(&format!("{section}.{field}")),
                None => out.push_str(&named),
            }
        } else {
            out.push_str(word);
        }
        out.push_str(tail);
        rest = &rest[end..];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{scenario_words, signal_key, unknown_parameter};

    /// The rate bound's simulator names become the file's, in its section; other words
    /// stay as they are.
    #[test]
    fn simulator_field_names_are_said_as_the_files() {
        let m = "the plant's fastest rate is 2e12 rad/s, set by chain.links[0].stiffness \
            (actuator.inertia = 2e-5 kg·m² with a stiffness of 1e20 N·m/rad around it)";
        assert_eq!(
            scenario_words(m, "model"),
            "the plant's fastest rate is 2e12 rad/s, set by \
            model.chain.stiffness_nm_per_rad[0] (model.actuator.inertia_kgm2 = 2e-5 kg·m² \
            with a stiffness of 1e20 N·m/rad around it)"
        );
        assert_eq!(
            scenario_words("set by chain.inertias[2]. a cat", "plant"),
            "set by plant.chain.inertias_kgm2[2]. a cat"
        );
        assert_eq!(scenario_words("", "plant"), "");
    }

    /// Every parameter row a five-mass run with every phase wrote (with a true value) is
    /// a parameter a `rel_error` bound may name; typos, a link past the chain, link 1
    /// numbered, and a method no phase writes are not.
    #[test]
    fn rel_error_bounds_name_the_parameters_the_phases_write() {
        let check = |key: &str| {
            let b = crate::metrics::Bound::parse(key).unwrap();
            unknown_parameter(&b, 5)
        };
        // From `run --report` on scenarios/fullband_five_mass.toml and the paper scenario.
        let written = "centroid_stiffness.paper coulomb_friction.identified damping.corrected \
            damping.fullband damping.paper damping2.fullband damping5.fullband \
            inertia1.corrected inertia5.corrected inertia1.fullband inertia5.fullband \
            inertia_mismatch.identified ripple6_cos.identified ripple6_sin.identified \
            rotor_inertia.identified stiffness.corrected stiffness.fullband stiffness.paper \
            stiffness2.fullband stiffness5.fullband torque_constant.identified \
            total_inertia.corrected total_inertia.fullband viscous_friction.identified";
        for key in written.split_whitespace() {
            assert_eq!(check(&format!("{key}.rel_error")), None, "{key}");
        }
        for (key, said) in [
            ("stifness.corrected", "did you mean `stiffness`?"),
            ("stiffness6.fullband", "6 is past it"),
            ("stiffness1.fullband", "is not a parameter fullband writes"),
            ("inertia0.corrected", "is not a parameter corrected writes"),
            ("inertia6.fullband", "6 is past it"),
            (
                "stiffness2.corrected",
                "is not a parameter corrected writes",
            ),
            (
                "centroid_stiffness.corrected",
                "is not a parameter corrected writes",
            ),
            ("ripple6_cos.fullband", "is not a parameter fullband writes"),
            (
                "ripple6_coss.identified",
                "is not a parameter identified writes",
            ),
            (
                "stiffness.kalman",
                "no phase identifies parameters by \"kalman\"",
            ),
        ] {
            let m = check(&format!("{key}.rel_error")).unwrap_or_default();
            assert!(m.contains(said), "{key}: {m}");
        }
    }

    /// The simulator's signal paths map onto the scenario's keys; a shaper's frequency is
    /// its entry of `modes_rad_per_s`, its damping ratio the signal's `damping_ratio`.
    #[test]
    fn signal_paths_name_the_scenario_keys() {
        assert_eq!(
            signal_key("Sum[1].Chirp.end_frequency"),
            ".terms[1].end_frequency_rad_per_s"
        );
        assert_eq!(
            signal_key("Shaped.shapers[2].Zvd.frequency"),
            ".modes_rad_per_s[2]"
        );
        assert_eq!(
            signal_key("Shaped.shapers[2].Zvd.damping_ratio"),
            ".damping_ratio"
        );
        assert_eq!(
            signal_key("Shaped.signal.Sine.frequency"),
            ".signal.frequency_rad_per_s"
        );
    }
}
