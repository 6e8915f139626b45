//! Estimation from measured samples and a [`Setup`] only: phase 1 (the actuator),
//! phase 2 (stiffness, damping and the total inertia), the full-band fit, the choice
//! of the chain the observers use (with its fallbacks), and every selected estimator
//! on the main run.
//!
//! This module imports the estimator crate and [`crate::setup`], nothing of the
//! simulator or of a file format: `run` (simulated, [`crate::simulated`]) and
//! `estimate` (rig logs, [`crate::estimate`]) both go through it, stage by stage. The
//! full-band phase needs an experiment between design and fit, so it is two calls
//! ([`design_fullband`], [`fit_fullband`]) with the experiment, simulated or measured,
//! in between.

use anyhow::{Context, Result};
use flexsense_estimators::actuator_identification::{
    ActuatorIdentification, ActuatorReport, Anchor, Basis, Regressor,
};
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::external_torque::RigidBaseline;
use flexsense_estimators::filters::{
    Differentiator, LowPass, LowPassCascade, LowPassDerivative, SavitzkyGolay,
};
use flexsense_estimators::flexible_motion_observer::{
    ChainInput, ChainParameters, external_noise_gain_exceeds, observe_offline, torque_noise_gains,
};
use flexsense_estimators::fullband_identification::{
    Excitation, ExcitationDesign, FullbandIdentification, FullbandReport, Parameterization,
    chain_resonances, first_free_mode,
};
use flexsense_estimators::kalman::{
    GainMode, KalmanConfig, KalmanError, KalmanEstimate, KalmanEstimator, KalmanTuning, TorqueModel,
};
use flexsense_estimators::kalman_tuning::{TuningSearch, tune_by_likelihood};
use flexsense_estimators::momentum_observer::{MomentumObserver, MomentumOrder};
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_estimators::rigid_motion::RigidMotion;
use flexsense_estimators::sample::MeasuredSample;
use flexsense_estimators::stiffness_identification::{
    Mode, RigidRecord, STIFFNESS_Z, StiffnessIdentification, StiffnessReport, significant,
};

use crate::channels::{Channel, Source, TextReport};
use crate::metrics::ParameterResult;
use crate::setup::{
    ActuatorSetup, AnchorPlan, ChainFitSpec, ChainSetup, FullbandSetup, IDENTIFICATION_BANDWIDTH,
    Method, Model, OBSERVER, Setup, build_basis,
};

/// The label of the full-band fit's parameter rows.
pub const FULLBAND: &str = "fullband";

/// Progress callback: phase name and fraction done.
pub type Progress<'a> = &'a mut dyn FnMut(&str, f64);

/// The damping ratio the fallback damping and the full-band guess assume at the first
/// free-motor mode when nothing better is known (lightly damped steel couplings).
pub const FALLBACK_DAMPING_RATIO: f64 = 0.01;

/// The observer of the identification phases (bandwidth [`IDENTIFICATION_BANDWIDTH`]).
pub fn identification_observer(setup: &Setup) -> ObserverConfig {
    ObserverConfig {
        nominal: setup.model.nominal,
        bandwidth: IDENTIFICATION_BANDWIDTH,
        sample_period: setup.sample_period,
        timing: setup.model.timing,
    }
}

/// Phase 1's outcome: the actuator model of the reflected torque observer.
#[derive(Debug, Clone)]
pub struct ActuatorModel {
    /// The model.
    pub report: ActuatorReport,
    /// True when it was fitted to a record (its rows go in the parameter table).
    pub identified: bool,
    /// A fit no motor could have (a rotor inertia or torque constant not positive, or
    /// more than [`PLAUSIBLE_RATIO`] from the datasheet's), which the estimators
    /// do not use: the rejected fit (its rows are reported, not identified) and why.
    /// `report` is then the nominal actuator.
    pub rejected: Option<(ActuatorReport, String)>,
    /// A fit that is used but lies more than [`DOUBTFUL_RATIO`] from the datasheet
    /// (rotor inertia or torque constant): what it may mean (`doubtful_actuator`).
    pub doubt: Option<String>,
}

/// How far (a factor either way) phase 1's fitted rotor inertia or torque constant may
/// lie from the datasheet's without a warning. Within [`PLAUSIBLE_RATIO`] it is still
/// used (a rotor with a brake or a coupling on the shaft is heavier than its
/// datasheet), but a drive is rarely more than tens of percent off: a factor of 4 is
/// more often the log's (quadrature counts, a current scale).
pub const DOUBTFUL_RATIO: f64 = 2.0;

/// A link's parameter as the full-band report names it: `stiffness` for the first
/// link's, `stiffness2` for the second's (likewise `damping`).
fn link_name(parameter: &str, link: usize) -> String {
    if link == 0 {
        parameter.to_owned()
    } else {
        format!("{parameter}{}", link + 1)
    }
}

/// A used full-band fit's damping: each link's B it identified ([`significant`]), and
/// for one it did not (a link damped below what the record resolves drives its B to the
/// boundary, 0) the model's prior for that link, or the fit's own value without a prior;
/// with the warning that names them.
fn fullband_damping(fb: &FullbandReport, model: &Model) -> (Vec<f64>, Option<String>) {
    let mut damping = fb.damping.clone();
    let mut said = Vec::new();
    for (i, b) in damping.iter_mut().enumerate() {
        if significant(*b, fb.damping_se[i]) {
            continue;
        }
        let name = link_name("damping", i);
        let prior = model.damping_prior.as_ref().and_then(|p| p.get(i).copied());
        said.push(match prior {
            Some(p) => {
                let fitted = *b;
                *b = p;
                format!(
                    "{name} ({fitted:.4e} ± {:.2e}): the model prior {p:.4e}",
                    fb.damping_se[i]
                )
            }
            None => format!(
                "{name} ({b:.4e} ± {:.2e}): the fit's value, no prior being given",
                fb.damping_se[i]
            ),
        });
    }
    let warning = (!said.is_empty()).then(|| {
        format!(
            "identification.fullband: the fit does not identify every damping (a standard error finite and below the value); its stiffness and inertias are used, and for {}",
            said.join("; ")
        )
    });
    (damping, warning)
}

/// `what` itself for a significance `z` of 1, else `1/z of what`: how far below a value
/// its standard error must be to count as identified.
fn fraction_of(z: f64, what: &str) -> String {
    if z == 1.0 {
        what.to_owned()
    } else {
        format!("1/{z} of {what}")
    }
}

/// Whether phase 1's rotor inertia and torque constant are the engineer's (the anchor
/// they gave), not the log's: those are never judged against the datasheet.
fn anchored(report: &ActuatorReport) -> (bool, bool) {
    match report.anchor {
        Anchor::Inertia(_) => (true, false),
        Anchor::TorqueConstant(_) => (false, true),
        Anchor::NominalTorqueConstant | Anchor::None => (false, false),
    }
}

/// The warning for a used phase-1 fit more than [`DOUBTFUL_RATIO`] from the datasheet.
fn doubtful_actuator(report: &ActuatorReport) -> Option<String> {
    let (j_given, kt_given) = anchored(report);
    let off = |x: f64, given: f64| {
        (given > 0.0 && x > 0.0 && !(given / DOUBTFUL_RATIO..=given * DOUBTFUL_RATIO).contains(&x))
            .then_some(x / given)
    };
    let j = (!j_given)
        .then(|| off(report.rotor_inertia(), report.nominal.inertia))
        .flatten();
    let kt = (!kt_given)
        .then(|| off(report.torque_constant(), report.nominal.torque_constant))
        .flatten();
    let figure = crate::diagnostics::figure;
    let what: Vec<String> = [("rotor inertia", j), ("torque constant", kt)]
        .into_iter()
        .filter_map(|(w, r)| r.map(|r| format!("{w} {}× the datasheet's", figure(r))))
        .collect();
    (!what.is_empty()).then(|| {
        format!(
            "identification.actuator: the fit gives a {}: used, but a drive is rarely more than tens of percent off its datasheet. If the motor is not loaded by more than its rotor (a brake, a coupling), the log may be off by that factor: the counts per revolution (×4 quadrature decoding?), the position's unit, or the current's scale",
            what.join(" and a ")
        )
    })
}

/// How far (a factor either way) a fitted value may lie from the engineer's (phase 1's
/// rotor inertia and torque constant from the datasheet's, phase 2's k from the model's
/// prior) before the fit is taken for a wrong log (current in mA, a flipped sign, the
/// loaded log for the unloaded one) and not used. Real drives differ from their
/// datasheets by tens of percent.
pub const PLAUSIBLE_RATIO: f64 = 10.0;

/// True when `x` is positive and within [`PLAUSIBLE_RATIO`] of `given` (any positive `x`
/// when `given` is not positive: nothing to hold it to).
fn plausible(x: f64, given: f64) -> bool {
    x.is_finite()
        && x > 0.0
        && (!(given.is_finite() && given > 0.0)
            || (given / PLAUSIBLE_RATIO..=given * PLAUSIBLE_RATIO).contains(&x))
}

/// Why a full-band fit cannot be used, if it cannot: a link's k that is not
/// [`significant`] (finite, positive, its standard error finite and below 1/z of it),
/// an inertia scale that is not, or a k or total inertia more than [`PLAUSIBLE_RATIO`]
/// from the model's (a fit that wandered off: a 1-mass chain's inertia came out 67×
/// below the model's, its standard errors infinite). A B it did not identify does not
/// stop the rest ([`fullband_damping`]).
fn fullband_doubt(fb: &FullbandReport, model: &Model) -> Option<String> {
    for i in 0..fb.stiffness.len() {
        let (v, se, z) = (fb.stiffness[i], fb.stiffness_se[i], STIFFNESS_Z);
        if !significant(v, z * se) {
            return Some(format!(
                "{} = {v:.4e} ± {se:.2e} is not identified (a standard error finite and below {})",
                link_name("stiffness", i),
                fraction_of(z, "the value")
            ));
        }
        if let Some(why) = far_from_prior(
            fb.stiffness[i],
            model.stiffness_prior.as_deref().and_then(|p| p.get(i..)),
            "N·m/rad",
            "a fit that wandered off",
        ) {
            return Some(format!("{}: {why}", link_name("stiffness", i)));
        }
    }
    if fb.inertia_fitted {
        if !significant(fb.inertia_scale, fb.inertia_scale_se) {
            return Some(format!(
                "its inertia scale {:.4e} ± {:.2e} is not identified",
                fb.inertia_scale, fb.inertia_scale_se
            ));
        }
        let (fitted, given) = (fb.inertias.iter().sum::<f64>(), model.total_inertia());
        if !plausible(fitted, given) {
            return Some(format!(
                "its total inertia {fitted:.4e} kg·m² is more than {PLAUSIBLE_RATIO}x from the model's {given:.4e}"
            ));
        }
    }
    None
}

/// Why phase 2's fit is not used although it identified k, if it is not: its corrected
/// `k` (link 1's, the physical one whichever form the observers use) more than
/// [`PLAUSIBLE_RATIO`] from the model's prior (a wrong log, or a restraint the model
/// lacks). `None` without a prior. (The printed eq. 30's `k/C` is not held to it: the
/// centroid's compliance `C` grows with the chain.) Its B and ΣJ come from the same
/// record, so none of the fit is used.
fn rejected_fit(model: &Model, fit: &StiffnessFit) -> Option<String> {
    // Above one standard error (not the STIFFNESS_Z that identifies it): a k 100x off
    // its prior says more about the log than about its noise.
    if !significant(fit.corrected.stiffness, fit.corrected.stiffness_se) {
        return None;
    }
    far_from_prior(
        fit.corrected.stiffness,
        model.stiffness_prior.as_deref(),
        "N·m/rad",
        if fit.phasor_lines.is_none() {
            "a wrong log (current in mA? a sign flipped?), a restraint the model lacks (a spring to ground?), or the time-domain fit itself: it differentiates the quantized encoder twice and takes every unmodelled actuator torque (a ripple harmonic the basis lacks) into k; with an excitation of known lines, fit = \"phasor\" reads k at them alone"
        } else {
            "a wrong log (current in mA? a sign flipped?), or a restraint the model lacks (a spring to ground?)"
        },
    )
}

/// Why phase 2's identified B (`b`, link 1's physical one: the corrected fit's) is not
/// used, if it is not:
/// more than [`PLAUSIBLE_RATIO`] from the model's prior (`None` without a prior). Its k
/// may still be used: the damping is the fit's weakest part (a tenth of a percent of
/// the spring's torque in the rigid band), and a drag the model leaves out lands in it.
fn implausible_damping(model: &Model, b: f64) -> Option<String> {
    far_from_prior(
        b,
        model.damping_prior.as_deref(),
        "N·m·s/rad",
        "a drag the model lacks (bearing or ground damping?), or a fit the noise carried",
    )
}

/// "`value` `unit` is more than 10x from the model's prior: `causes`" when link 1's
/// `prior` is positive and `value` is not [`plausible`] against it; `None` otherwise.
fn far_from_prior(value: f64, prior: Option<&[f64]>, unit: &str, causes: &str) -> Option<String> {
    let p = *prior?.first()?;
    (p.is_finite() && p > 0.0 && !plausible(value, p)).then(|| {
        format!(
            "{value:.4e} {unit} is more than {PLAUSIBLE_RATIO}x from the model's {p:.4e}: {causes}"
        )
    })
}

/// Why phase 1's fit cannot be a motor's, if it cannot ([`ActuatorModel::rejected`]).
fn implausible_actuator(report: &ActuatorReport) -> Option<String> {
    let (j, kt) = (report.rotor_inertia(), report.torque_constant());
    let (j0, kt0) = (report.nominal.inertia, report.nominal.torque_constant);
    let (j_given, kt_given) = anchored(report);
    ((!j_given && !plausible(j, j0)) || (!kt_given && !plausible(kt, kt0))).then(|| {
        format!(
            "identification.actuator: the fit gave a rotor inertia of {j:.4e} kg·m² (datasheet {j0:.4e}) and a torque constant of {kt:.4e} N·m/A (datasheet {kt0:.4e}): no motor within {PLAUSIBLE_RATIO}x of its datasheet, so the log is likely not what the rig says (current in mA, not A? the current's or the encoder's sign flipped? the loaded run's log given as the unloaded one?); not used: the estimators use the model's nominal actuator"
        )
    })
}

/// The most distinct velocities a record may take and still be called too coarse for a fit
/// ([`coarse_velocity_hint`]).
const COARSE_VELOCITIES: usize = 64;

/// A failed fit's hint when its record's velocity takes fewer than [`COARSE_VELOCITIES`]
/// distinct values (an encoder of few counts per sample of motion, differenced): the
/// velocity terms of the basis (viscous, Coulomb) cannot then be told apart; a record
/// whose velocity never changes says that the motor did not move. Empty otherwise.
fn coarse_velocity_hint(samples: &[MeasuredSample], counts_per_rev: Option<u64>) -> String {
    let mut seen = std::collections::BTreeSet::new();
    for s in samples {
        // 0.0 and -0.0 are one velocity.
        seen.insert((s.velocity + 0.0).to_bits());
        if seen.len() >= COARSE_VELOCITIES {
            return String::new();
        }
    }
    if seen.len() <= 1 {
        return " (the record's velocity never changes: did the motor move? Check the phase's input and the position column)".to_owned();
    }
    let (encoder, finer) = match counts_per_rev {
        Some(c) => (
            format!(" ([model.sensors] encoder_counts_per_rev = {c})"),
            "too few counts per sample to tell the velocity terms apart; a finer encoder, ",
        ),
        None => (String::new(), "too few to tell the velocity terms apart; "),
    };
    format!(
        " (the record's velocity takes only {} distinct values{encoder}: {finer}a faster motion in the phase's input, or fewer velocity terms in model.actuator.basis)",
        seen.len()
    )
}

/// Phase 1 from its record (`samples`, required when the setup measures it).
pub fn identify_actuator(
    setup: &Setup,
    samples: Option<&[MeasuredSample]>,
) -> Result<ActuatorModel> {
    let observer = identification_observer(setup);
    let model = &setup.model;
    Ok(match &setup.actuator {
        ActuatorSetup::Nominal => ActuatorModel {
            report: ActuatorReport::nominal(observer),
            identified: false,
            rejected: None,
            doubt: None,
        },
        ActuatorSetup::Known { regressors, values } => {
            let mut report = ActuatorReport::nominal(observer);
            report.coefficients = values.clone();
            report.standard_errors = vec![0.0; regressors.len()];
            report.fixed = vec![true; regressors.len()];
            report.basis = Basis {
                regressors: regressors.clone(),
                pole_pairs: model.pole_pairs,
            };
            ActuatorModel {
                report,
                identified: false,
                rejected: None,
                doubt: None,
            }
        }
        ActuatorSetup::Measured { settle, anchor } => {
            let samples = samples.context(
                "identification.actuator: the phase is measured and no unloaded record was given",
            )?;
            let mut ident =
                ActuatorIdentification::new(observer, build_basis(&model.basis, model.pole_pairs));
            ident.anchor = match anchor {
                AnchorPlan::Nominal => Anchor::NominalTorqueConstant,
                AnchorPlan::TorqueConstant(k) => Anchor::TorqueConstant(*k),
                AnchorPlan::Inertia(j) => Anchor::Inertia(*j),
            };
            ident.settle_time = *settle;
            let report = ident.identify(samples).map_err(|e| {
                let hint = coarse_velocity_hint(samples, model.encoder_counts_per_rev);
                anyhow::Error::from(e).context(format!(
                    "identification.actuator: the actuator fit failed{hint}"
                ))
            })?;
            match implausible_actuator(&report) {
                None => ActuatorModel {
                    doubt: doubtful_actuator(&report),
                    report,
                    identified: true,
                    rejected: None,
                },
                Some(why) => ActuatorModel {
                    report: ActuatorReport::nominal(observer),
                    identified: false,
                    rejected: Some((report, why)),
                    doubt: None,
                },
            }
        }
    })
}

/// The two stiffness fits of phase 2.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessFit {
    /// The printed eq. 30.
    pub paper: StiffnessReport,
    /// The corrected form.
    pub corrected: StiffnessReport,
    /// Which one the observers use.
    pub use_mode: Mode,
    /// The phasor lines, if the phasor fit was used.
    pub phasor_lines: Option<Vec<f64>>,
    /// The extra fits: method suffix (`time` or `phasor`), paper and corrected report.
    pub extra: Vec<(&'static str, StiffnessReport, StiffnessReport)>,
    /// Why an extra fit failed (they are only reported, so this is not an error).
    pub extra_failed: Vec<String>,
}

impl StiffnessFit {
    /// The fit the observers use.
    pub fn chosen(&self) -> &StiffnessReport {
        match self.use_mode {
            Mode::Paper => &self.paper,
            Mode::Corrected => &self.corrected,
        }
    }
}

/// The method suffix of a phase-2 fit: `time` (time domain) or `phasor`.
pub fn fit_suffix(phasor_lines: Option<&Vec<f64>>) -> &'static str {
    if phasor_lines.is_some() {
        "phasor"
    } else {
        "time"
    }
}

/// An identification phase's record as its fit needs it: the reflected torque observer
/// over `samples` (`phase` names it in errors), with the model's ground stiffness and
/// damping taken out at the motor's motion (exact in the rigid band, where every mass
/// turns with the motor; the full-band fit gets the same approximation away from it).
fn identification_record(
    setup: &Setup,
    actuator: &ActuatorReport,
    samples: &[MeasuredSample],
    phase: &str,
) -> Result<RigidRecord> {
    let mut obs = ReflectedTorqueObserver::new(identification_observer(setup), actuator)
        .with_context(|| format!("{phase}: building the reflected torque observer"))?;
    let mut rigid = RigidRecord::from_measurements(&mut obs, samples);
    let (kg, cg): (f64, f64) = (
        setup.model.ground_stiffness.iter().sum(),
        setup.model.ground_damping.iter().sum(),
    );
    if kg != 0.0 || cg != 0.0 {
        rigid.remove_ground_torque(kg, cg);
    }
    Ok(rigid)
}

/// Phase 2 from its record (`samples`, required when the setup measures it). `None` for
/// known values or the model's priors (nothing is fitted).
pub fn identify_chain(
    setup: &Setup,
    actuator: &ActuatorReport,
    samples: Option<&[MeasuredSample]>,
) -> Result<Option<StiffnessFit>> {
    let Some(ChainSetup::Measured(spec)) = &setup.chain else {
        return Ok(None);
    };
    let samples = samples.context(
        "identification.chain: the phase is measured and no rigid-band record was given",
    )?;
    // A spring to ground holds the chain in the rigid band: the fit's rigid chain
    // model does not hold, and the k it returned would pass as identified (measured
    // on the geared joint: 4e-4 N·m/rad referred, 0.03 % of the coupling's, put k 22 %
    // off with the ground stiffness known exactly).
    let kg: f64 = setup.model.ground_stiffness.iter().sum();
    anyhow::ensure!(
        kg == 0.0,
        "identification.chain: not fitted: the model has a ground stiffness ({kg:e} N·m/rad referred to the motor), and the rigid-band fit models a free chain (its k comes out 20-98 % off, yet within its standard error); the chain falls back to the full-band fit or the model's priors"
    );
    let ChainFitSpec {
        settle,
        use_mode,
        phasor_lines,
        extra_fits,
    } = spec;
    let model = &setup.model;
    let rigid = identification_record(setup, actuator, samples, "identification.chain")?;
    let fit = |mode: Mode, lines: Option<&Vec<f64>>| -> Result<StiffnessReport> {
        let mut id =
            StiffnessIdentification::new(model.inertias.clone(), setup.sample_period).mode(mode);
        id.stiffness_ratios = model.stiffness_ratios.clone();
        id.settle_time = *settle;
        match lines {
            None => id.identify(&rigid),
            Some(lines) => id.identify_phasor(&rigid, lines),
        }
        .map_err(|e| {
            // A short record is the phase's length: say which field sets it.
            let fix = match e {
                flexsense_estimators::EstimatorError::RecordTooShort { .. } => {
                    " (lengthen identification.chain.duration_s, or the rigid-band log)"
                }
                _ => "",
            };
            anyhow::Error::new(e).context(format!(
                "identification.chain: the {mode:?} stiffness fit ({}) failed{fix}",
                fit_suffix(lines)
            ))
        })
    };
    let paper = fit(Mode::Paper, phasor_lines.as_ref())?;
    let corrected = fit(Mode::Corrected, phasor_lines.as_ref())?;
    // The extra fits are only reported: one that fails is a note, not an error.
    let mut extra = Vec::new();
    let mut extra_failed = Vec::new();
    for lines in extra_fits {
        let both = fit(Mode::Paper, lines.as_ref())
            .and_then(|p| Ok((p, fit(Mode::Corrected, lines.as_ref())?)));
        match both {
            Ok((p, c)) => extra.push((fit_suffix(lines.as_ref()), p, c)),
            Err(e) => extra_failed.push(format!("{e:#}")),
        }
    }
    Ok(Some(StiffnessFit {
        paper,
        corrected,
        use_mode: *use_mode,
        phasor_lines: phasor_lines.clone(),
        extra,
        extra_failed,
    }))
}

/// The damping of a [`FALLBACK_DAMPING_RATIO`] at the first free-motor mode of `chain`
/// (its stiffness and inertias) on a rotor of `rotor_inertia`: `B_i = 2ζ k_i/ω_1`.
pub fn fallback_damping(rotor_inertia: f64, chain: &ChainParameters) -> Vec<f64> {
    let w1 = first_free_mode(rotor_inertia, chain).unwrap_or(1.0);
    chain
        .stiffness
        .iter()
        .map(|k| 2.0 * FALLBACK_DAMPING_RATIO * k / w1)
        .collect()
}

/// The chain the observers use, and how it was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainChoice {
    /// Inertias, stiffness and damping (`None`: nothing gives k, so the chain methods are
    /// left out).
    pub params: Option<ChainParameters>,
    /// The total inertia the rigid methods (`rigid`, `rigid_motion`) use, kg·m²: the
    /// identified one where a phase identified it, else the model's.
    pub total_inertia: f64,
    /// Where k came from (`"phase 2 (corrected)"`, `"full-band fit"`, `"model prior"`, ...).
    pub stiffness_from: String,
    /// Where B came from.
    pub damping_from: String,
    /// Where the inertias came from.
    pub inertias_from: String,
    /// What could not be identified and what is used instead.
    pub warnings: Vec<String>,
}

/// Phase 2's inertias, when it fitted ΣJ significantly (its shape from the model).
fn fitted_inertias(fit: Option<&StiffnessFit>) -> Option<Vec<f64>> {
    let r = fit?.chosen();
    (r.total_inertia_fitted && significant(r.total_inertia, r.total_inertia_se))
        .then(|| r.inertias())
}

/// The link stiffness a fit implies, in link (corrected) units whatever its mode.
fn link_stiffness(fit: &StiffnessFit) -> Vec<f64> {
    fit.corrected.link_stiffness.clone()
}

/// Decide the chain of the main run's observers (module docs). In order: the full-band
/// values throughout when the setup says `use_for_estimators`; else, per parameter,
/// phase 2's fit where it identified it (known values where the setup gives them), the
/// full-band fit's when that phase ran, the model's prior, and for B a
/// [`FALLBACK_DAMPING_RATIO`] at the first mode. Every substitution is a warning.
pub fn choose_chain(
    setup: &Setup,
    actuator: &ActuatorReport,
    fit: Option<&StiffnessFit>,
    fullband: Option<&FullbandReport>,
) -> ChainChoice {
    let model = &setup.model;
    let n = model.masses();
    let mut warnings = Vec::new();
    // A fit whose k no chain near the model's could give is not used at all (its B and
    // ΣJ come from the same wrong record).
    let rejected = fit
        .and_then(|f| rejected_fit(model, f))
        .map(|why| format!("the fitted k is not used, nor the B and ΣJ of the same fit: {why}"));
    let fit = fit.filter(|_| rejected.is_none());
    // A full-band fit with a parameter it did not identify is not used, nor offered as
    // a fallback.
    let fullband = match fullband.map(|fb| (fb, fullband_doubt(fb, model))) {
        Some((_, Some(why))) => {
            warnings.push(format!(
                "identification.fullband: the fit is not used by the observers: {why}"
            ));
            None
        }
        other => other.map(|(fb, _)| fb),
    };
    let fullband_b = fullband.map(|fb| {
        let (b, warning) = fullband_damping(fb, model);
        warnings.extend(warning);
        b
    });
    let use_fullband = setup
        .fullband
        .as_ref()
        .is_some_and(|f| f.use_for_estimators);
    if n == 0 {
        return ChainChoice {
            params: None,
            total_inertia: 0.0,
            stiffness_from: "-".into(),
            damping_from: "-".into(),
            inertias_from: "-".into(),
            warnings,
        };
    }
    if let (true, Some(fb)) = (use_fullband, fullband) {
        let mut params = fb.chain();
        if let Some(b) = &fullband_b {
            params.damping.clone_from(b);
        }
        return ChainChoice {
            total_inertia: params.inertias.iter().sum(),
            params: Some(params),
            stiffness_from: "full-band fit".into(),
            damping_from: "full-band fit".into(),
            inertias_from: "full-band fit".into(),
            warnings,
        };
    }
    if let Some(r) = fit.map(|f| f.chosen()) {
        for note in &r.notes {
            warnings.push(format!("identification.chain: {note}"));
        }
        if r.total_inertia_fitted && !significant(r.total_inertia, r.total_inertia_se) {
            warnings.push(format!(
                "identification.chain: the fitted total inertia {:.4e} ± {:.2e} kg·m² is not identified; the observers use the model's inertias",
                r.total_inertia, r.total_inertia_se
            ));
        }
    }
    let (inertias, inertias_from) = match (fitted_inertias(fit), fullband) {
        (Some(j), _) => (j, "phase 2: the model's shape at the fitted ΣJ".to_owned()),
        (None, Some(fb)) if fb.inertia_fitted => (fb.inertias.clone(), "full-band fit".to_owned()),
        _ => (model.inertias.clone(), "model".to_owned()),
    };
    let total_inertia = inertias.iter().sum();
    let mode = fit.map_or(Mode::Corrected, |f| f.use_mode).as_str();
    // One parameter: its identified value, or the first fallback that exists.
    let mut pick = |what: &str,
                    identified: Option<(Vec<f64>, String)>,
                    why: Option<String>,
                    full: Option<Vec<f64>>,
                    prior: Option<Vec<f64>>|
     -> (Option<Vec<f64>>, String) {
        if let Some((v, from)) = identified {
            return (Some(v), from);
        }
        let (v, from) = match (full, prior) {
            (Some(v), _) => (Some(v), "full-band fit"),
            (None, Some(v)) => (Some(v), "model prior"),
            (None, None) => (None, "nothing"),
        };
        let head = match &why {
            Some(why) => {
                format!("identification.chain: the rigid-band {what} is not identified ({why})")
            }
            None => format!("identification.chain: no phase identifies the {what}"),
        };
        match (from, what) {
            ("nothing", "damping") => {}
            ("nothing", _) => {
                warnings.push(format!("{head}, and neither a full-band fit nor the model gives it: the chain methods are left out"))
            }
            // A prior the setup asked for ("prior" or no phase 2) is not a substitution.
            ("model prior", _) if why.is_none() => {}
            (from, _) => warnings.push(format!("{head}; the observers use the {from}")),
        }
        (v, from.to_owned())
    };
    let why = |value: f64, se: f64, z: f64| {
        if value.is_finite() && value > 0.0 {
            format!(
                "{value:.4e}: its standard error {se:.2e} is not below {}",
                fraction_of(z, if z == 1.0 { "its magnitude" } else { "it" })
            )
        } else {
            format!("{value:.4e}: it is not positive")
        }
    };
    let full_k = fullband.map(|f| f.stiffness.clone());
    let full_b = fullband_b;
    let ((stiffness, stiffness_from), (damping, damping_from)) = match (&setup.chain, fit) {
        (Some(ChainSetup::Known { stiffness, damping }), _) => (
            (Some(stiffness.clone()), "known values".to_owned()),
            (Some(damping.clone()), "known values".to_owned()),
        ),
        (Some(ChainSetup::Measured(_)), Some(f)) => {
            let r = f.chosen();
            let k = pick(
                "stiffness",
                r.stiffness_identified()
                    .then(|| (r.link_stiffness.clone(), format!("phase 2 ({mode})"))),
                Some(why(r.stiffness, r.stiffness_se, STIFFNESS_Z)),
                full_k,
                model.stiffness_prior.clone(),
            );
            // The physical B (the corrected fit's, as `rejected_fit` reads the corrected
            // k): the paper's B' = B/C is not the prior's quantity.
            let b_off = r
                .damping_identified()
                .then(|| implausible_damping(model, f.corrected.damping))
                .flatten();
            let b = pick(
                "damping",
                (r.damping_identified() && b_off.is_none())
                    .then(|| (r.link_damping.clone(), format!("phase 2 ({mode})"))),
                Some(b_off.unwrap_or_else(|| why(r.damping, r.damping_se, 1.0))),
                full_b,
                model.damping_prior.clone(),
            );
            (k, b)
        }
        (Some(ChainSetup::Measured(_)), None) => (
            pick(
                "stiffness",
                None,
                Some(rejected.clone().unwrap_or_else(|| "the fit failed".into())),
                full_k,
                model.stiffness_prior.clone(),
            ),
            pick(
                "damping",
                None,
                Some(if rejected.is_some() {
                    "the fit is rejected with its k: see the stiffness".into()
                } else {
                    "the fit failed".into()
                }),
                full_b,
                model.damping_prior.clone(),
            ),
        ),
        _ => (
            pick(
                "stiffness",
                None,
                None,
                full_k,
                model.stiffness_prior.clone(),
            ),
            pick("damping", None, None, full_b, model.damping_prior.clone()),
        ),
    };
    let Some(stiffness) = stiffness else {
        return ChainChoice {
            params: None,
            total_inertia,
            stiffness_from,
            damping_from,
            inertias_from,
            warnings,
        };
    };
    // An identified k used although far from the datasheet's: said (a fit biased by
    // something the model lacks looks like this; its standard error does not show it).
    if stiffness_from.starts_with("phase 2")
        && let (Some(k), Some(p)) = (
            stiffness.first(),
            model.stiffness_prior.as_ref().and_then(|p| p.first()),
        )
        && *p > 0.0
        && !(p / DOUBTFUL_RATIO..=p * DOUBTFUL_RATIO).contains(k)
    {
        warnings.push(format!(
            "identification.chain: the fitted k, {k:.4e} N·m/rad, is {}× the model's prior {p:.4e}: used, but a coupling is rarely that far off its datasheet. Something the model lacks (a spring or drag to ground, backlash, a load on the motor) or too little excitation in the rigid band may bias the fit; compare with the prior",
            crate::diagnostics::figure(k / p)
        ));
    }
    let (damping, damping_from) = match damping {
        Some(d) => (d, damping_from),
        None => {
            let c = ChainParameters {
                inertias: inertias.clone(),
                stiffness: stiffness.clone(),
                damping: vec![0.0; n],
            };
            let from = format!(
                "fallback damping ratio ({} % at the first mode)",
                100.0 * FALLBACK_DAMPING_RATIO
            );
            warnings.push(format!(
                "identification.chain: no phase identifies the damping and neither a full-band fit nor the model gives it; the observers use a fallback damping ratio, {} % at the first mode",
                100.0 * FALLBACK_DAMPING_RATIO
            ));
            (fallback_damping(actuator.rotor_inertia(), &c), from)
        }
    };
    ChainChoice {
        params: Some(ChainParameters {
            inertias,
            stiffness,
            damping,
        }),
        total_inertia,
        stiffness_from,
        damping_from,
        inertias_from,
        warnings,
    }
}

/// The first guess of the full-band fit: the setup's explicit guess, else phase 2's k
/// (in link units whatever its mode; or the model's prior where phase 2 did not
/// identify it) and B for a [`FALLBACK_DAMPING_RATIO`] at the first mode (phase 2's B
/// is barely observable, and a guess 10× off lands the fit in the wrong valley), on
/// phase 2's inertias where it identified ΣJ. `None`, with the reason, when nothing
/// gives k.
pub fn fullband_guess(
    setup: &Setup,
    fb: &FullbandSetup,
    actuator: &ActuatorReport,
    fit: Option<&StiffnessFit>,
) -> Result<ChainParameters, String> {
    let model = &setup.model;
    let fit = fit.filter(|f| rejected_fit(model, f).is_none());
    let inertias = fitted_inertias(fit).unwrap_or_else(|| model.inertias.clone());
    let stiffness = match fb.guess {
        // The guess is link 1's, on its own side: referred by G_1².
        Some((k, _)) => model
            .stiffness_ratios
            .iter()
            .map(|r| r * k / model.physical.ratio_of(1).powi(2))
            .collect(),
        None => match (&setup.chain, fit) {
            (Some(ChainSetup::Known { stiffness, .. }), _) => stiffness.clone(),
            (_, Some(f)) if f.corrected.stiffness_identified() => link_stiffness(f),
            _ => model.stiffness_prior.clone().ok_or_else(|| {
                "phase 2 did not identify k and the model has no prior (model.chain.stiffness_nm_per_rad): give identification.fullband.guess = { stiffness_nm_per_rad, damping_nms_per_rad }".to_owned()
            })?,
        },
    };
    let mut chain = ChainParameters {
        inertias,
        stiffness,
        damping: vec![0.0; model.masses()],
    };
    chain.damping = match fb.guess {
        Some((_, b)) => model
            .stiffness_ratios
            .iter()
            .map(|r| r * b / model.physical.ratio_of(1).powi(2))
            .collect(),
        None => fallback_damping(actuator.rotor_inertia(), &chain),
    };
    Ok(chain)
}

/// Phase 2b, step 1: the multisine through the guess's free-motor modes (at the
/// clamped-motor modes the motor barely moves and the impedance ratio is encoder noise).
pub fn design_fullband(
    setup: &Setup,
    fb: &FullbandSetup,
    actuator: &ActuatorReport,
    guess: &ChainParameters,
) -> Result<Excitation> {
    let (free, _clamped) = chain_resonances(actuator.rotor_inertia(), guess);
    let mut design = ExcitationDesign::new(setup.sample_period, fb.period, free, fb.peak_current);
    design.resonance_span = fb.resonance_span;
    design.lines_per_resonance = fb.lines_per_resonance;
    design
        .design()
        .context("identification.fullband: designing the multisine")
}

/// Phase 2b, step 2: fit the driving-point impedance of the measured response to `exc`.
pub fn fit_fullband(
    setup: &Setup,
    fb: &FullbandSetup,
    actuator: &ActuatorReport,
    guess: &ChainParameters,
    exc: &Excitation,
    samples: &[MeasuredSample],
) -> Result<FullbandReport> {
    let rigid = identification_record(setup, actuator, samples, "identification.fullband")?;
    FullbandIdentification::new(setup.sample_period, guess.clone(), exc, fb.settle)
        .parameterization(fb.parameterization)
        .identify(&rigid)
        .context("identification.fullband: the impedance fit failed")
}

/// What the estimators produced on the main run.
#[derive(Debug, Clone)]
pub struct Estimation {
    /// Estimate times, s: the run's times without the last sample (one sample latency).
    pub time: Vec<f64>,
    /// The measured channels and every estimate, sampled at [`Estimation::time`].
    pub channels: Vec<Channel>,
    /// The main run's low-pass `Q`.
    pub q: LowPass,
    /// The chain observers' differentiator.
    pub differentiator: Differentiator,
    /// The settings the methods chose for themselves on this run, as parameter rows
    /// (method and name): the Kalman method's detected `torque_frequency`, rad/s
    /// (`torque_model = "harmonic_detect"`; 0: none found, the constant-rate pass
    /// kept), the momentum observers' `gain`, rad/s (with how it was chosen).
    pub tuned: Vec<ParameterResult>,
    /// Methods left out, and why (e.g. no k for the chain observers).
    pub warnings: Vec<String>,
}

fn est(quantity: &str, method: &str, unit: &'static str, values: Vec<f64>) -> Channel {
    Channel {
        quantity: quantity.into(),
        source: Source::Estimate(method.into()),
        unit,
        values,
    }
}

/// Least-squares `c1, c2` of `y - x ≈ c1 t + c2`.
fn fit_line(t: &[f64], y: &[f64], x: &[f64]) -> (f64, f64) {
    let n = t.len() as f64;
    let (mut st, mut sr, mut stt, mut str_) = (0.0, 0.0, 0.0, 0.0);
    for k in 0..t.len() {
        let r = y[k] - x[k];
        st += t[k];
        sr += r;
        stt += t[k] * t[k];
        str_ += t[k] * r;
    }
    let den = n * stt - st * st;
    if den.abs() < f64::MIN_POSITIVE {
        return (0.0, sr / n);
    }
    let c1 = (n * str_ - st * sr) / den;
    (c1, (sr - c1 * st) / n)
}

/// The chain-relative channels of a method from its mass angles and velocities and its
/// own motor reference at the same lag: `mass<i>.deflection` (reference − θ̂_i),
/// `mass<i>.deflection_rate`, `link<i>.twist` (θ̂_{i-1} − θ̂_i at θ̂_i's lag).
fn relative_channels(
    method: &str,
    references: &[Vec<f64>],
    angles: &[Vec<f64>],
    rates: impl Fn(usize, &[f64]) -> Vec<f64>,
    twist_references: &[Vec<f64>],
    out: &mut Vec<Channel>,
) {
    for i in 0..angles.len() {
        let defl: Vec<f64> = references[i]
            .iter()
            .zip(&angles[i])
            .map(|(r, a)| r - a)
            .collect();
        let twist: Vec<f64> = twist_references[i]
            .iter()
            .zip(&angles[i])
            .map(|(r, a)| r - a)
            .collect();
        out.push(est(
            &format!("mass{}.deflection_rate", i + 1),
            method,
            "rad/s",
            rates(i, &defl),
        ));
        out.push(est(
            &format!("mass{}.deflection", i + 1),
            method,
            "rad",
            defl,
        ));
        out.push(est(&format!("link{}.twist", i + 1), method, "rad", twist));
    }
}

/// What the run says about the model before any method runs: where the extra sensors
/// go, the gears' referral, the ground terms only the Kalman methods model.
pub fn setup_notes(setup: &Setup) -> Vec<String> {
    let settings = &setup.estimators;
    let mut warnings = Vec::new();
    if !setup.model.extra_sensors.is_empty() {
        let used: Vec<&str> = [Method::Kalman, Method::KalmanRts]
            .into_iter()
            .filter(|m| settings.has(*m))
            .map(|m| m.as_str())
            .collect();
        warnings.push(format!(
            "the extra sensors ({}) are fused by {}; the paper's chain and the observers keep to the motor's encoder and current",
            setup
                .model
                .extra_sensors
                .iter()
                .map(|e| e.column())
                .collect::<Vec<_>>()
                .join(", "),
            if used.is_empty() {
                "no selected method (add kalman or kalman_rts)".to_owned()
            } else {
                used.join(" and ")
            }
        ));
    }

    let model = &setup.model;
    if model.physical.is_geared() {
        warnings.push(format!(
            "geared chain (ratios {:?}): every mass quantity is referred to the motor side (θ' = G θ, ω' = G ω, a torque τ/G, J/G², k/G²; G the product of the ratios up to the mass), its truth as well; the NRMSE and skill do not depend on it",
            model.physical.gear_ratios
        ));
    }
    if model
        .ground_stiffness
        .iter()
        .chain(&model.ground_damping)
        .any(|&g| g != 0.0)
    {
        warnings.push(
            "the model's ground stiffness and damping are in the Kalman methods' model only: the paper's chain and the observers leave them out, so their torque reads as external torque there (phase 2 takes the damping's torque out at the motor's motion, and is not fitted with a ground stiffness)".to_owned(),
        );
    }
    warnings
}

/// Every selected estimator on the main run (`time` and `run` sample by sample; `extra`
/// the readings of the model's extra sensors, one column each in
/// [`crate::setup::Model::extra_sensors`]' order, rad or N·m), with the actuator model of
/// phase 1 and the chain (and total inertia) of [`choose_chain`]. A method that cannot
/// run (no chain, a constructor refusing the chain) is left out with a warning. Only
/// the Kalman methods use the extra sensors; the paper's chain keeps to the motor side,
/// and a note says so.
pub fn run_estimators(
    setup: &Setup,
    actuator: &ActuatorReport,
    choice: &ChainChoice,
    time: &[f64],
    run: &[MeasuredSample],
    extra: &[Vec<f64>],
    progress: Progress<'_>,
) -> Result<Estimation> {
    anyhow::ensure!(
        run.len() >= 2 && time.len() == run.len(),
        "estimators: the main run needs at least two samples and one time per sample (got {} samples, {} times)",
        run.len(),
        time.len()
    );
    anyhow::ensure!(
        extra.len() == setup.model.extra_sensors.len()
            && extra.iter().all(|c| c.len() == run.len()),
        "estimators: the model declares {} extra sensor(s) and the run has {} column(s) of readings (one per sensor, one reading per sample)",
        setup.model.extra_sensors.len(),
        extra.len()
    );
    let extra: Vec<&[f64]> = extra.iter().map(Vec::as_slice).collect();
    let dt = setup.sample_period;
    let settings = &setup.estimators;
    let observer = ObserverConfig {
        bandwidth: settings.bandwidth,
        ..identification_observer(setup)
    };
    let mut warnings = Vec::new();
    let n = setup.model.masses();
    progress("estimators", 0.0);
    let len = run.len() - 1; // estimates refer to t_{k-1}: one sample latency
    let time = time[..len].to_vec();
    let mut channels = Vec::new();
    let encoder = setup.model.encoder_mass;
    let encoder_channel = setup.model.encoder_channel();
    for (quantity, unit, values) in [
        (
            encoder_channel.as_str(),
            "rad",
            run[..len].iter().map(|s| s.angle).collect::<Vec<_>>(),
        ),
        (
            "motor.velocity",
            "rad/s",
            run[..len].iter().map(|s| s.velocity).collect(),
        ),
        (
            "motor.current",
            "A",
            run[..len].iter().map(|s| s.current).collect(),
        ),
    ] {
        channels.push(Channel {
            quantity: quantity.into(),
            source: Source::Measured,
            unit,
            values,
        });
    }
    // Referred to the motor like the estimates they are drawn with.
    for (spec, column) in setup.model.extra_sensors.iter().zip(&extra) {
        let f = setup
            .model
            .physical
            .referred_factor(&spec.column(), setup.external_mass());
        channels.push(Channel {
            quantity: spec.column(),
            source: Source::Measured,
            unit: spec.unit(),
            values: column[..len].iter().map(|x| x * f).collect(),
        });
    }
    warnings.extend(setup_notes(setup));
    let mut reflected = ReflectedTorqueObserver::new(observer, actuator)
        .context("estimators: reflected torque observer")?;
    let q = reflected.q();
    if encoder != 0 {
        // Every method but the Kalman filter and smoother reads the motor's angle.
        let mut tuned = Vec::new();
        for m in &settings.methods {
            if !matches!(m, Method::Kalman | Method::KalmanRts) {
                warnings.push(format!(
                    "method \"{m}\" left out: the main encoder sits on mass {encoder}, and it needs the motor's angle (the Kalman methods take the encoder where it is)"
                ));
            }
        }
        if choice.params.is_none() {
            for m in [Method::Kalman, Method::KalmanRts]
                .iter()
                .filter(|m| settings.has(**m))
            {
                warnings.push(format!("method \"{m}\" left out: no chain stiffness"));
            }
        }
        let mut out = Outputs {
            tuned: &mut tuned,
            warnings: &mut warnings,
            channels: &mut channels,
        };
        add_kalman_methods(
            setup,
            actuator,
            choice.params.as_ref(),
            run,
            &extra,
            len,
            &mut out,
        );
        check_finite(&channels, &time)?;
        progress("estimators", 1.0);
        return Ok(Estimation {
            time,
            channels,
            q,
            differentiator: settings.differentiator,
            tuned,
            warnings,
        });
    }
    let mut tau_ref = Vec::with_capacity(len + 1);
    let mut inputs = Vec::with_capacity(len + 1);
    let mut motor_velocity = Vec::with_capacity(len + 1);
    let mut rigid_out = Vec::with_capacity(len + 1);
    let chain = choice.params.as_ref();
    let total_inertia = if choice.total_inertia > 0.0 {
        choice.total_inertia
    } else {
        setup.model.total_inertia()
    };
    let mut rigid = if n > 0 && settings.has(Method::Rigid) {
        match RigidBaseline::new(total_inertia) {
            Ok(b) => Some(b),
            Err(e) => {
                warnings.push(format!("method \"{}\" left out: {e}", Method::Rigid));
                None
            }
        }
    } else {
        None
    };
    let mut tuned = Vec::new();
    let mut momentum = Vec::new();
    for (method, order) in [
        (Method::Momentum, MomentumOrder::First),
        (Method::Momentum2, MomentumOrder::Second),
    ] {
        if n == 0 || !settings.has(method) {
            continue;
        }
        match momentum_observer(setup, actuator, choice, total_inertia, order) {
            Ok((observer, note)) => {
                tuned.push(
                    ParameterResult::new("gain", method.as_str(), None, observer.gain(), None)
                        .with_identified(true, Some(note)),
                );
                momentum.push((method, observer, Vec::with_capacity(len + 1)));
            }
            Err(e) => warnings.push(format!("method \"{method}\" left out: {e:#}")),
        }
    }
    for s in run {
        for (_, observer, out) in momentum.iter_mut() {
            out.push(observer.step(s));
        }
        let r = reflected.step(s);
        tau_ref.push(r.reflected_torque);
        inputs.push(ChainInput {
            motor_angle: r.dob.motor_angle,
            reflected_torque: r.reflected_torque,
        });
        motor_velocity.push(r.dob.motor_velocity);
        if let Some(b) = rigid.as_mut() {
            rigid_out.push(b.step(&r));
        }
    }
    let shift = |v: &[f64]| v[1..=len].to_vec();
    channels.push(est("reflected_torque", OBSERVER, "N·m", shift(&tau_ref)));
    let qm: Vec<f64> = inputs[1..=len].iter().map(|i| i.motor_angle).collect();

    if settings.has(Method::RigidMotion) && n > 0 {
        // Eq. 26: θ̂_c = ∬τ̂_ref/ΣJ + c1 t + c2, the constants fitted to Q[θ_m]
        // (θ_m - θ_c is small where this estimate is meant to be used).
        let tau = shift(&tau_ref);
        match RigidMotion::integrate(&tau, total_inertia, dt) {
            Ok(rigid) => {
                let (c1, c2) = fit_line(&time, &qm, &rigid.angle);
                let (angle, _) = rigid.with_constants(c1, c2 + c1 * time[0]);
                let defl: Vec<f64> = qm.iter().zip(&angle).map(|(m, c)| m - c).collect();
                channels.push(est(
                    "centroid.angle",
                    Method::RigidMotion.as_str(),
                    "rad",
                    angle,
                ));
                channels.push(est(
                    "centroid.deflection",
                    Method::RigidMotion.as_str(),
                    "rad",
                    defl,
                ));
            }
            Err(e) => warnings.push(format!("method \"{}\" left out: {e}", Method::RigidMotion)),
        }
    }
    if rigid.is_some() {
        channels.push(est(
            "external_torque",
            Method::Rigid.as_str(),
            "N·m",
            shift(&rigid_out),
        ));
    }
    for (method, _, out) in &momentum {
        channels.push(est("external_torque", method.as_str(), "N·m", shift(out)));
    }
    let differentiator = settings.differentiator;
    let chain_methods = settings.has(Method::Paper)
        || settings.has(Method::Kalman)
        || settings.has(Method::KalmanRts);
    if chain.is_none() && n > 0 && chain_methods {
        warnings.push(
            "the chain methods (paper, kalman, kalman_rts) are left out: no phase gave k (see the identification warnings)"
                .to_owned(),
        );
    }
    if let (true, Some(params)) = (settings.has(Method::Paper), chain) {
        if let Differentiator::SavitzkyGolay { half_window, .. } = differentiator {
            // The window the chain's zero-phase differentiator used, samples.
            tuned.push(ParameterResult::new(
                "differentiator_window",
                Method::Paper.as_str(),
                None,
                (2 * half_window + 1) as f64,
                None,
            ));
        }
        let (row, warning) = paper_noise_gain(params, differentiator, dt);
        tuned.extend(row);
        warnings.extend(warning);
        match observe_offline(params, differentiator, &inputs, dt) {
            Ok(out) => {
                for i in 0..n {
                    channels.push(est(
                        &format!("mass{}.angle", i + 1),
                        Method::Paper.as_str(),
                        "rad",
                        shift(&out.angles[i]),
                    ));
                    channels.push(est(
                        &format!("mass{}.velocity", i + 1),
                        Method::Paper.as_str(),
                        "rad/s",
                        shift(&out.velocities[i]),
                    ));
                }
                // Each stage's angle carries the lag of the stages before it (P² each for
                // the filtered differentiator): the motor reference of mass i carries the same.
                let motor: Vec<f64> = inputs.iter().map(|i| i.motor_angle).collect();
                let angles: Vec<Vec<f64>> = out.angles.iter().map(|a| shift(a)).collect();
                let (references, twist_references): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
                    match differentiator {
                        Differentiator::Filtered { bandwidth } => {
                            let p = LowPass::new(bandwidth, dt)
                                .context("estimators: the chain's differentiator")?;
                            let lag2 = LowPassCascade::new(vec![p.clone(), p]);
                            let mut reference = motor.clone();
                            let mut refs = Vec::new();
                            let mut twists = Vec::new();
                            let mut previous = motor.clone();
                            for i in 0..n {
                                if i > 0 {
                                    reference = lag2.filter(&reference);
                                    previous = lag2.filter(&out.angles[i - 1]);
                                }
                                refs.push(shift(&reference));
                                twists.push(shift(&previous));
                            }
                            (refs, twists)
                        }
                        Differentiator::SavitzkyGolay { .. } => {
                            let mut twists = vec![shift(&motor)];
                            twists.extend(angles.iter().take(n.saturating_sub(1)).cloned());
                            (vec![shift(&motor); n], twists)
                        }
                    };
                let rate = |_: usize, x: &[f64]| -> Vec<f64> {
                    match differentiator {
                        Differentiator::Filtered { bandwidth } => {
                            match LowPassDerivative::new(bandwidth, dt) {
                                Ok(mut d) => x.iter().map(|v| d.step(*v)).collect(),
                                Err(_) => vec![f64::NAN; x.len()],
                            }
                        }
                        Differentiator::SavitzkyGolay { half_window, order } => {
                            SavitzkyGolay::new(half_window, order)
                                .and_then(|sg| sg.apply(x, 1, dt))
                                .unwrap_or_else(|_| vec![f64::NAN; x.len()])
                        }
                    }
                };
                relative_channels(
                    Method::Paper.as_str(),
                    &references,
                    &angles,
                    rate,
                    &twist_references,
                    &mut channels,
                );
                channels.push(est(
                    "external_torque",
                    Method::Paper.as_str(),
                    "N·m",
                    shift(&out.external_torque),
                ));
            }
            Err(e) => warnings.push(format!(
                "method \"paper\" left out: the flexible-motion observer chain refused the chain ({e})"
            )),
        }
    }
    let mut out = Outputs {
        tuned: &mut tuned,
        warnings: &mut warnings,
        channels: &mut channels,
    };
    add_kalman_methods(setup, actuator, chain, run, &extra, len, &mut out);
    let _ = motor_velocity;
    check_finite(&channels, &time)?;
    progress("estimators", 1.0);
    Ok(Estimation {
        time,
        channels,
        q,
        differentiator,
        tuned,
        warnings,
    })
}

/// Where the estimators' results go: parameter rows, warnings, channels.
struct Outputs<'a> {
    tuned: &'a mut Vec<ParameterResult>,
    warnings: &'a mut Vec<String>,
    channels: &'a mut Vec<Channel>,
}

/// The selected Kalman methods on the main run (`len` estimates) into `out`; nothing
/// without a chain, and a method that fails is left out with a warning.
fn add_kalman_methods(
    setup: &Setup,
    actuator: &ActuatorReport,
    chain: Option<&ChainParameters>,
    run: &[MeasuredSample],
    extra: &[&[f64]],
    len: usize,
    out: &mut Outputs<'_>,
) {
    let methods: Vec<Method> = [Method::Kalman, Method::KalmanRts]
        .into_iter()
        .filter(|m| setup.estimators.has(*m))
        .collect();
    let (false, Some(params)) = (methods.is_empty(), chain) else {
        return;
    };
    match kalman_estimates(
        setup,
        actuator,
        params,
        run,
        extra,
        &methods,
        out.tuned,
        out.warnings,
    ) {
        Ok(outputs) => {
            for (method, estimates, torque_offset) in outputs {
                kalman_channels(method, &estimates, torque_offset, params, len, out.channels);
            }
        }
        Err(e) => {
            for m in &methods {
                out.warnings
                    .push(format!("method \"{m}\" left out: {e}{}", kalman_hint(&e)));
            }
        }
    }
}

/// The scenario's (and rig file's) words for what a Kalman error asks for.
pub fn kalman_hint(e: &KalmanError) -> &'static str {
    match e {
        KalmanError::RiccatiNotConverged { .. } => {
            " ([estimators.kalman] model_torque_std_nm sets the model torque σ; gain = \"time_varying\" needs no steady-state solution, except for kalman_rts)"
        }
        _ => "",
    }
}

/// An estimate that is no longer finite is refused, never summarized as a number.
fn check_finite(channels: &[Channel], time: &[f64]) -> Result<()> {
    for c in channels {
        if let Some(k) = c.values.iter().position(|v| !v.is_finite()) {
            return Err(not_finite(
                c.source.label(),
                &c.quantity,
                k,
                time.get(k).copied().unwrap_or(f64::NAN),
            ));
        }
    }
    Ok(())
}

/// The error of an estimate (`method`'s `quantity`) no longer finite from sample `k`
/// (time `t`, s) on.
pub fn not_finite(method: &str, quantity: &str, k: usize, t: f64) -> anyhow::Error {
    anyhow::anyhow!(
        "estimators: the {method} estimate of {quantity} is not finite from sample {k} (t = {t:.6} s) on: \
         the run's measurements are out of the drive's range (a current or angle far beyond \
         the model's), or the model is far from the drive"
    )
}

/// The Kalman methods' configuration from the setup and the chain, before any tuning.
pub(crate) fn kalman_config(setup: &Setup, params: &ChainParameters) -> KalmanConfig {
    let kalman = &setup.estimators.kalman;
    KalmanConfig {
        sample_period: setup.sample_period,
        chain: params.clone(),
        external_mass: kalman.external_mass,
        tuning: kalman.tuning,
        gain: kalman.gain,
        extra_sensors: setup
            .model
            .extra_sensors
            .iter()
            .map(|e| e.fused(&setup.model.physical))
            .collect(),
        ground_stiffness: setup.model.ground_stiffness.clone(),
        ground_damping: setup.model.ground_damping.clone(),
        encoder_dof: setup.model.encoder_mass,
        encoder_scale: 1.0 / setup.model.physical.ratio_of(setup.model.encoder_mass),
    }
}

/// True when the Kalman filter's torque model is chosen by the innovation likelihood
/// over the main run (which then has to be kept whole): asked for
/// (`torque_model = "likelihood"`), and the sensors' noise declared. The likelihood
/// weighs the innovations against that noise: with none declared they are the model's
/// own errors, which a fast torque model buys, so the configured tuning is used
/// ([`kalman_notes`] says so).
pub(crate) fn tunes_by_likelihood(setup: &Setup) -> bool {
    let kalman = &setup.estimators.kalman;
    kalman.tune_after.is_some() && !declares_no_noise(&kalman.tuning)
}

/// No encoder quantization and no current noise (ideal sensors).
fn declares_no_noise(tuning: &KalmanTuning) -> bool {
    tuning.encoder.counts_per_rev.is_none() && tuning.current_noise_std == 0.0
}

/// What the Kalman methods' σ leaves out under this setup, and a likelihood tuning
/// that cannot run, as warnings.
pub(crate) fn kalman_notes(setup: &Setup, config: &KalmanConfig) -> Vec<String> {
    let mut warnings = Vec::new();
    // The datasheet torque constant scales every torque estimate by an error no
    // measurement reveals: without its tolerance the torque σ covers the noise only.
    let datasheet_anchor = matches!(
        setup.actuator,
        ActuatorSetup::Nominal
            | ActuatorSetup::Measured {
                anchor: AnchorPlan::Nominal,
                ..
            }
    );
    let exact_constant = setup
        .model
        .oracles
        .iter()
        .any(|o| o.field == crate::setup::TORQUE_CONSTANT_FIELD);
    if datasheet_anchor && !exact_constant && config.tuning.torque_scale_uncertainty == 0.0 {
        warnings.push(
            "kalman: the external torque's σ covers the noise and the model only: the datasheet torque constant's tolerance, which scales every torque estimate, is not in it (measured on the coarse preset: the truth inside ±2σ on 6-12 % of the samples); declare it as [estimators.kalman] torque_scale_uncertainty (e.g. 0.05 for ±5 %)".to_owned(),
        );
    }
    if setup.estimators.kalman.tune_after.is_some() && declares_no_noise(&config.tuning) {
        warnings.push(
            "kalman: torque_model = \"likelihood\" needs the sensors' noise, and the model declares none (no encoder quantization, no current noise: ideal sensors), so the innovations are the model's own errors, which the likelihood would buy with a fast torque model (measured on the ideal preset, band-limited noise: 233 % NRMSE tuned, with a bank of lines at the chain's top mode, 212-230 rad/s; 42 % with the default tuning); the configured tuning is used instead".to_owned(),
        );
    }
    warnings
}

/// The Kalman methods' estimates on the main run: the configuration tuned once (by
/// likelihood, or by frequency detection, as the settings say) and shared by the filter
/// (`kalman`) and the smoother (`kalman_rts`); with each method, the sample offset of
/// its external torque (1 for the filter, whose torque at `t_k` is the one held over
/// `[t_{k-1}, t_k)`; 0 for the smoother's, the one held over `[t_k, t_{k+1})`).
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn kalman_estimates(
    setup: &Setup,
    actuator: &ActuatorReport,
    params: &ChainParameters,
    run: &[MeasuredSample],
    extra: &[&[f64]],
    methods: &[Method],
    tuned: &mut Vec<ParameterResult>,
    warnings: &mut Vec<String>,
) -> std::result::Result<Vec<(Method, Vec<KalmanEstimate>, usize)>, KalmanError> {
    let dt = setup.sample_period;
    let kalman = &setup.estimators.kalman;
    let label = Method::Kalman.as_str();
    let mut config = kalman_config(setup, params);
    warnings.extend(kalman_notes(setup, &config));
    // A settling time in s as a sample count of the run.
    let samples = |seconds: f64| ((seconds / dt).round() as usize).min(run.len());
    if let (Some(skip), true) = (kalman.tune_after, tunes_by_likelihood(setup)) {
        let t = tune_by_likelihood(&config, actuator, run, &TuningSearch::new(samples(skip)))?;
        let c = t.chosen;
        let name = c.family.intensity_name();
        let how = format!(
            "{} model by the innovation likelihood over {} samples ({} evaluations; mean log-likelihood {:.6}, NIS {:.3})",
            c.family.as_str(),
            t.samples,
            t.evaluated.len(),
            c.log_likelihood,
            c.nis
        );
        if t.at_range_edge {
            // The range, not the data, chose it: keep the configured tuning.
            warnings.push(format!(
                "kalman: the innovation likelihood is largest at the edge of the searched range ({} {name} = {:.3e} {}): the measurements do not pin the torque model (innovations dominated by what the model leaves out?); the configured tuning is used instead",
                c.family.as_str(),
                c.intensity(),
                c.family.unit()
            ));
            tuned.push(
                ParameterResult::new(name, label, None, c.intensity(), None)
                    .with_identified(false, Some(format!("{how}; at the range edge, not used"))),
            );
        } else {
            tuned.push(
                ParameterResult::new(name, label, None, c.intensity(), None)
                    .with_identified(true, Some(how)),
            );
            match c.model {
                TorqueModel::Harmonic { frequency, .. } if frequency > 0.0 => {
                    tuned.push(ParameterResult::new(
                        "torque_frequency",
                        label,
                        None,
                        frequency,
                        None,
                    ));
                }
                TorqueModel::Harmonics {
                    frequencies, lines, ..
                } => {
                    // The bank's lines, its constant-rate line at 0 left out.
                    for (j, &w) in frequencies[..lines]
                        .iter()
                        .filter(|w| **w > 0.0)
                        .enumerate()
                    {
                        tuned.push(ParameterResult::new(
                            &format!("torque_frequency_{}", j + 1),
                            label,
                            None,
                            w,
                            None,
                        ));
                    }
                }
                _ => {}
            }
            tuned.push(
                ParameterResult::new("model_torque_std", label, None, c.model_torque_std, None)
                    .with_model(Some(config.tuning.model_torque_std)),
            );
            config = t.config;
        }
    }
    // Both methods on the same steady-state filter: one forward pass serves both (the
    // smoother's forward pass is the filter).
    if methods.contains(&Method::Kalman)
        && methods.contains(&Method::KalmanRts)
        && kalman.detect_frequency_after.is_none()
        && config.gain == GainMode::SteadyState
    {
        let (filtered, smoothed) =
            KalmanEstimator::new(config, actuator)?.filter_and_smooth_with(run, extra)?;
        return Ok(vec![
            (Method::Kalman, filtered, 1),
            (Method::KalmanRts, smoothed, 0),
        ]);
    }
    // The filter's pass: the `kalman` method's output, and the first stage of the
    // frequency detection; not run for the smoother alone without detection (its own
    // forward pass is the filter).
    let filtered = match kalman.detect_frequency_after {
        None if !methods.contains(&Method::Kalman) => None,
        None => Some(KalmanEstimator::new(config.clone(), actuator)?.filter_with(run, extra)?),
        Some(skip) => {
            let (out, w) = KalmanEstimator::filter_detecting_frequency(
                &config,
                actuator,
                run,
                extra,
                samples(skip),
            )?;
            tuned.push(ParameterResult::new(
                "torque_frequency",
                label,
                None,
                w,
                None,
            ));
            if let (true, TorqueModel::Harmonic { frequency, .. }) =
                (w > 0.0, &mut config.tuning.torque_model)
            {
                *frequency = w;
            }
            Some(out)
        }
    };
    let mut out = Vec::new();
    if let (true, Some(filtered)) = (methods.contains(&Method::Kalman), filtered) {
        out.push((Method::Kalman, filtered, 1));
    }
    if methods.contains(&Method::KalmanRts) {
        let mut c = config;
        c.gain = GainMode::SteadyState;
        let smoothed = KalmanEstimator::new(c, actuator)?.smooth_with(run, extra)?;
        out.push((Method::KalmanRts, smoothed, 0));
    }
    Ok(out)
}

/// The channels of one Kalman method: every mass's angle, velocity and the relative
/// channels, the external torque, and the σ the method believes for the torque and
/// each deflection (`<quantity>.std`: the recording draws ±2σ, the report its coverage).
fn kalman_channels(
    method: Method,
    out: &[KalmanEstimate],
    torque_offset: usize,
    chain: &ChainParameters,
    len: usize,
    channels: &mut Vec<Channel>,
) {
    let n = chain.len();
    let label = method.as_str();
    let angle = |i: usize| -> Vec<f64> { out[..len].iter().map(|e| e.angles[i]).collect() };
    let angles: Vec<Vec<f64>> = (0..n).map(angle).collect();
    for i in 0..n {
        channels.push(est(
            &format!("mass{}.angle", i + 1),
            label,
            "rad",
            angles[i].clone(),
        ));
        channels.push(est(
            &format!("mass{}.velocity", i + 1),
            label,
            "rad/s",
            out[..len].iter().map(|e| e.velocities[i]).collect(),
        ));
    }
    let motor: Vec<f64> = out[..len].iter().map(|e| e.motor_angle).collect();
    let references = vec![motor.clone(); n];
    let mut twists = vec![motor];
    twists.extend(angles.iter().take(n.saturating_sub(1)).cloned());
    let rate = |i: usize, _: &[f64]| -> Vec<f64> {
        out[..len]
            .iter()
            .map(|e| e.motor_velocity - e.velocities[i])
            .collect()
    };
    relative_channels(label, &references, &angles, rate, &twists, channels);
    // Each link's torque through the chain the filter runs on: what a link torque
    // transducer (a log's truth.link<l>.torque) reads, referred to the motor.
    for l in 0..n {
        let (k, b) = (chain.stiffness[l], chain.damping[l]);
        channels.push(est(
            &format!("link{}.torque", l + 1),
            label,
            "N·m",
            out[..len]
                .iter()
                .map(|e| {
                    let (a0, v0) = if l == 0 {
                        (e.motor_angle, e.motor_velocity)
                    } else {
                        (e.angles[l - 1], e.velocities[l - 1])
                    };
                    k * (a0 - e.angles[l]) + b * (v0 - e.velocities[l])
                })
                .collect(),
        ));
    }
    for i in 0..n {
        channels.push(est(
            &format!("mass{}.deflection.std", i + 1),
            label,
            "rad",
            out[..len].iter().map(|e| e.deflection_std[i]).collect(),
        ));
    }
    let torque = &out[torque_offset..len + torque_offset];
    channels.push(est(
        "external_torque",
        label,
        "N·m",
        torque.iter().map(|e| e.external_torque).collect(),
    ));
    channels.push(est(
        "external_torque.std",
        label,
        "N·m",
        torque.iter().map(|e| e.external_torque_std).collect(),
    ));
}

/// Above this peak noise gain of the paper chain (its external torque's, from the
/// reflected torque) the run warns. Measured on the shipped scenarios: see
/// [`paper_noise_gain`].
pub(crate) const PAPER_NOISE_GAIN_WARNING: f64 = 100.0;

/// The paper chain's noise gain (`torque_noise_gains`: the peak over frequency of the
/// transfer from `τ̂_ref` to each mass's passed-on torque) as a row of the tuned
/// settings, and a warning when the external torque's exceeds
/// [`PAPER_NOISE_GAIN_WARNING`]: where along the chain it is crossed and the
/// differentiator bandwidth that would bring it back.
pub(crate) fn paper_noise_gain(
    params: &ChainParameters,
    differentiator: Differentiator,
    dt: f64,
) -> (Option<ParameterResult>, Option<String>) {
    let gains = match torque_noise_gains(params, differentiator, dt) {
        Ok(g) => g,
        Err(e) => {
            return (
                None,
                Some(format!("paper: its noise gain is not available ({e})")),
            );
        }
    };
    let Some(last) = gains.last() else {
        return (None, None);
    };
    let per_mass = gains
        .iter()
        .enumerate()
        .map(|(i, g)| format!("mass {} {}", i + 1, crate::diagnostics::figure(g.gain)))
        .collect::<Vec<_>>()
        .join(", ");
    let note = format!(
        "peak over frequency of |τ̂_ext/τ̂_ref|, from the chain's k, B, J and the differentiator (at {:.0} rad/s); per mass: {per_mass}",
        last.frequency
    );
    let row = ParameterResult::new("noise_gain", Method::Paper.as_str(), None, last.gain, None)
        .with_identified(true, Some(note));
    let warning = (last.gain > PAPER_NOISE_GAIN_WARNING).then(|| {
        let first = gains
            .iter()
            .position(|g| g.gain > PAPER_NOISE_GAIN_WARNING)
            .unwrap_or(gains.len() - 1);
        let remedy = match differentiator {
            Differentiator::Filtered { bandwidth } => match quiet_bandwidth(params, bandwidth, dt) {
                // Rounded down, so the value as printed keeps the gain at or below the mark.
                Some(g) => format!(
                    "A lower differentiator bandwidth lowers the gain ([estimators] differentiator = {{ kind = \"filtered\", bandwidth_rad_per_s = {g:.3} }} gives {PAPER_NOISE_GAIN_WARNING}; now {bandwidth}) but adds lag (the differentiator's low-pass, twice per stage), which can cost more than the noise: where a truth exists, the NRMSE against the lagged truth (NRMSE vs Q[.]) shows how much of the error is lag; the kalman method does not differentiate"
                ),
                None => format!(
                    "No differentiator bandwidth down to {:.3} rad/s brings the gain to {PAPER_NOISE_GAIN_WARNING}; the kalman method does not differentiate",
                    bandwidth * 1e-3
                ),
            },
            Differentiator::SavitzkyGolay { .. } => {
                "A longer Savitzky-Golay window lowers the gain; the kalman method does not differentiate".to_owned()
            }
        };
        format!(
            "paper: its chain amplifies the reflected torque up to {} times in the external torque (at {:.0} rad/s; past {PAPER_NOISE_GAIN_WARNING} from mass {} on), because each stage differentiates twice: where the reflected torque carries noise or unmodelled torque there, the paper's estimates from mass {} on are dominated by it. {remedy}",
            crate::diagnostics::figure(last.gain),
            last.frequency,
            first + 1,
            first + 1
        )
    });
    (Some(row), warning)
}

/// The largest filtered-differentiator bandwidth in `[g_d/1000, g_d]` whose external-torque
/// noise gain is at most [`PAPER_NOISE_GAIN_WARNING`] (bisection on `log g_d`, at most 40
/// steps, stopping once both ends print the same three decimals); `None` when even the
/// lowest is above it.
fn quiet_bandwidth(params: &ChainParameters, bandwidth: f64, dt: f64) -> Option<f64> {
    let loud = |g: f64| {
        external_noise_gain_exceeds(
            params,
            Differentiator::Filtered { bandwidth: g },
            dt,
            PAPER_NOISE_GAIN_WARNING,
        )
    };
    let (mut lo, mut hi) = ((bandwidth * 1e-3).ln(), bandwidth.ln());
    if loud(lo.exp()) {
        return None;
    }
    // Three decimals, rounded down (the message prints it so): the bisection stops when
    // both ends round down to the same, which no further halving can change.
    let printed = |x: f64| (x.exp() * 1e3).floor();
    for _ in 0..40 {
        if printed(lo) == printed(hi) {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if loud(mid.exp()) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(printed(lo) / 1e3).filter(|g| *g > 0.0)
}

/// A momentum observer of `order` on the main run's observer settings, with the
/// scenario's gain or the rule's gain from the first free-motor mode of the chain the
/// estimators use; and how the gain was chosen.
pub(crate) fn momentum_observer(
    setup: &Setup,
    actuator: &ActuatorReport,
    choice: &ChainChoice,
    total_inertia: f64,
    order: MomentumOrder,
) -> Result<(MomentumObserver, String)> {
    let dt = setup.sample_period;
    let (gain, note) = match setup.estimators.momentum_gain {
        Some(g) => (g, "estimators.momentum_gain_rad_per_s".to_owned()),
        None => {
            let params = choice.params.as_ref().context(
                "no chain stiffness to place its gain below the first mode (set estimators.momentum_gain_rad_per_s)",
            )?;
            let w1 = first_free_mode(actuator.rotor_inertia(), params).context(
                "the chain has no finite first mode (set estimators.momentum_gain_rad_per_s)",
            )?;
            let g = MomentumObserver::suggested_gain(w1, order, dt)?;
            let rule = match order {
                MomentumOrder::First => "ω_1/3",
                MomentumOrder::Second => "ω_1",
            };
            (
                g,
                format!(
                    "{rule}, at most a fifth of Nyquist; ω_1 = {w1:.4} rad/s, the first free-motor mode (k from {})",
                    choice.stiffness_from
                ),
            )
        }
    };
    // The observer's bandwidth is the gain (MomentumObserver::new sets it).
    Ok((
        MomentumObserver::new(
            identification_observer(setup),
            actuator,
            total_inertia,
            gain,
            order,
        )?,
        note,
    ))
}

/// What the identification phases produced, in one place for the tables and reports.
#[derive(Debug, Clone)]
pub struct Identified {
    /// Phase 1.
    pub actuator: ActuatorModel,
    /// Phase 2's fits (when measured).
    pub stiffness: Option<StiffnessFit>,
    /// Phase 2b's fit.
    pub fullband: Option<FullbandReport>,
    /// The chain the observers used.
    pub chain: ChainChoice,
}

fn fenced(s: &str) -> String {
    format!("```text\n{}\n```\n", s.trim_end())
}

/// The parameter rows (truth empty: [`crate::simulated`] fills it where there is one),
/// with the model's values beside them, and the report texts of the identification phases.
pub fn identification_results(
    id: &Identified,
    tuned: &[ParameterResult],
    model: &Model,
) -> (Vec<ParameterResult>, Vec<TextReport>) {
    let mut parameters = Vec::new();
    let mut reports = Vec::new();
    let fitted = match &id.actuator.rejected {
        Some((report, _)) => Some((report, false)),
        None => id
            .actuator
            .identified
            .then_some((&id.actuator.report, true)),
    };
    if let Some((actuator, used)) = fitted {
        let rejected = (!used).then(|| "not used: no motor's (see the warnings)".to_owned());
        // A coefficient is identified when its standard error is below its magnitude.
        for (j, r) in actuator.basis.regressors.iter().enumerate() {
            if actuator.fixed[j] {
                continue;
            }
            let (c, se) = (actuator.coefficients[j], actuator.standard_errors[j]);
            let ok = c.is_finite() && se.is_finite() && se < c.abs();
            let note = rejected
                .clone()
                .or_else(|| (!ok).then(|| "within its standard error of zero".to_owned()));
            parameters.push(
                ParameterResult::new(&r.key(), "identified", None, c, Some(se))
                    .with_model(Some(0.0))
                    .with_identified(used && ok, note),
            );
        }
        // The derived values are identified when their term was fitted.
        let fit_of = |r: Regressor| {
            (actuator.basis.regressors.iter().zip(&actuator.fixed)).any(|(q, f)| *q == r && !f)
        };
        let derived = |fitted: bool, anchored: bool, datasheet: &str| {
            let note = rejected.clone().or_else(|| {
                (!fitted).then(|| {
                    if anchored {
                        "not fitted: the anchor given (identification.actuator.anchor)".to_owned()
                    } else {
                        format!("not fitted: the datasheet's {datasheet}")
                    }
                })
            });
            (used && fitted, note)
        };
        let (ok, note) = derived(
            fit_of(Regressor::InertiaMismatch),
            matches!(actuator.anchor, Anchor::Inertia(_)),
            "rotor inertia",
        );
        parameters.push(
            ParameterResult::new(
                "rotor_inertia",
                "identified",
                None,
                actuator.rotor_inertia(),
                None,
            )
            .with_model(Some(model.nominal.inertia))
            .with_identified(ok, note),
        );
        let (ok, note) = derived(
            fit_of(Regressor::TorqueConstantError),
            matches!(actuator.anchor, Anchor::TorqueConstant(_)),
            "torque constant (the fit's anchor)",
        );
        parameters.push(
            ParameterResult::new(
                "torque_constant",
                "identified",
                None,
                actuator.torque_constant(),
                None,
            )
            .with_model(Some(model.nominal.torque_constant))
            .with_identified(ok, note),
        );
        reports.push(TextReport {
            title: "Actuator identification".into(),
            markdown: fenced(&actuator.to_string()),
        });
    }
    let prior_k = model
        .stiffness_prior
        .as_ref()
        .and_then(|k| k.first().copied());
    let prior_b = model
        .damping_prior
        .as_ref()
        .and_then(|b| b.first().copied());
    let total = model.total_inertia();
    if let Some(fit) = &id.stiffness {
        let (paper, corrected) = (&fit.paper, &fit.corrected);
        // The printed eq. 30 measures the compliance from the motor to the centroid: k/C.
        // A rejected fit's rows are reported, none identified.
        let off = rejected_fit(model, fit);
        let centroid_ok = paper.stiffness_identified() && off.is_none();
        parameters.push(
            ParameterResult::new(
                "centroid_stiffness",
                Method::Paper.as_str(),
                None,
                paper.stiffness,
                Some(paper.stiffness_se),
            )
            .with_identified(
                centroid_ok,
                (!centroid_ok).then(|| match &off {
                    Some(off) => format!("not used: {off}"),
                    None => "not identified".to_owned(),
                }),
            ),
        );
        let mut rows = |name: &str, method: &str, r: &StiffnessReport, physical_b: f64| {
            let note = |identified: bool| match &off {
                Some(off) => Some(format!("not used: {off}")),
                None => (!identified).then(|| "not identified".to_owned()),
            };
            let k_ok = r.stiffness_identified() && off.is_none();
            let b_off = implausible_damping(model, physical_b);
            let b_ok = r.damping_identified() && off.is_none() && b_off.is_none();
            let k_note = note(r.stiffness_identified());
            let b_note = match (&off, b_off) {
                (None, Some(b_off)) if r.damping_identified() => Some(format!("not used: {b_off}")),
                _ => note(r.damping_identified()),
            };
            parameters.push(
                ParameterResult::new("stiffness", method, None, r.stiffness, Some(r.stiffness_se))
                    .with_model(prior_k)
                    .with_identified(k_ok, k_note),
            );
            parameters.push(
                ParameterResult::new("damping", method, None, r.damping, Some(r.damping_se))
                    .with_model(prior_b)
                    .with_identified(b_ok, b_note),
            );
            if name == Mode::Corrected.as_str() && r.total_inertia_fitted {
                let ok = significant(r.total_inertia, r.total_inertia_se) && off.is_none();
                for (i, j) in r.inertias().iter().enumerate() {
                    parameters.push(
                        ParameterResult::new(&format!("inertia{}", i + 1), method, None, *j, None)
                            .with_model(model.inertias.get(i).copied())
                            .with_identified(ok, (!ok).then(|| "not identified".to_owned())),
                    );
                }
                parameters.push(
                    ParameterResult::new(
                        "total_inertia",
                        method,
                        None,
                        r.total_inertia,
                        Some(r.total_inertia_se),
                    )
                    .with_model(Some(total))
                    .with_identified(ok, (!ok).then(|| "not identified".to_owned())),
                );
            }
        };
        let (p, c) = (Mode::Paper.as_str(), Mode::Corrected.as_str());
        rows(p, p, paper, corrected.damping);
        rows(c, c, corrected, corrected.damping);
        for (suffix, paper, corrected) in &fit.extra {
            rows(p, &format!("{p}_{suffix}"), paper, corrected.damping);
            rows(c, &format!("{c}_{suffix}"), corrected, corrected.damping);
        }
        let failed: String = fit
            .extra_failed
            .iter()
            .map(|e| format!("\n\nAn extra fit was left out: {e}"))
            .collect();
        reports.push(TextReport {
            title: "Stiffness identification".into(),
            markdown: format!(
                "Fit: {}.\n\n{}{failed}",
                match &fit.phasor_lines {
                    None => "time domain (trapezoidal double integration, eq. 26-30)".to_owned(),
                    Some(l) => format!("phasors at the excitation lines {l:?} rad/s"),
                },
                stiffness_markdown(paper, corrected, fit.use_mode)
            ),
        });
    }
    if let Some(fb) = &id.fullband {
        let per_link = fb.parameterization == Parameterization::PerLink;
        let links = if per_link { fb.stiffness.len() } else { 1 };
        for i in 0..links {
            let pk = model
                .stiffness_prior
                .as_ref()
                .and_then(|k| k.get(i).copied());
            let pb = model.damping_prior.as_ref().and_then(|b| b.get(i).copied());
            parameters.push(
                ParameterResult::new(
                    &link_name("stiffness", i),
                    FULLBAND,
                    None,
                    fb.stiffness[i],
                    Some(fb.stiffness_se[i]),
                )
                .with_model(pk)
                .with_identified(
                    significant(fb.stiffness[i], STIFFNESS_Z * fb.stiffness_se[i]),
                    (!significant(fb.stiffness[i], STIFFNESS_Z * fb.stiffness_se[i]))
                        .then(|| "not identified".to_owned()),
                ),
            );
            parameters.push(
                ParameterResult::new(
                    &link_name("damping", i),
                    FULLBAND,
                    None,
                    fb.damping[i],
                    Some(fb.damping_se[i]),
                )
                .with_model(pb)
                .with_identified(
                    significant(fb.damping[i], fb.damping_se[i]),
                    (!significant(fb.damping[i], fb.damping_se[i]))
                        .then(|| "not identified".to_owned()),
                ),
            );
        }
        if fb.inertia_fitted {
            // Per mass: the model's shape at the fitted scale, beside the model's values.
            for (i, j) in fb.inertias.iter().enumerate() {
                parameters.push(
                    ParameterResult::new(&format!("inertia{}", i + 1), FULLBAND, None, *j, None)
                        .with_model(model.inertias.get(i).copied())
                        .with_identified(
                            significant(fb.inertia_scale, fb.inertia_scale_se),
                            (!significant(fb.inertia_scale, fb.inertia_scale_se))
                                .then(|| "not identified: the inertia scale is not".to_owned()),
                        ),
                );
            }
            parameters.push(
                ParameterResult::new(
                    "total_inertia",
                    FULLBAND,
                    None,
                    fb.inertias.iter().sum(),
                    // se of ΣJ_fit = scale · ΣJ_initial: se(scale) · ΣJ_initial.
                    Some(fb.inertia_scale_se * fb.inertias.iter().sum::<f64>() / fb.inertia_scale),
                )
                .with_model(Some(total))
                .with_identified(
                    significant(fb.inertia_scale, fb.inertia_scale_se),
                    (!significant(fb.inertia_scale, fb.inertia_scale_se))
                        .then(|| "not identified".to_owned()),
                ),
            );
        }
        reports.push(TextReport {
            title: "Full-band identification".into(),
            markdown: fenced(&fb.to_string()),
        });
    }
    if let Some(c) = &id.chain.params {
        let mut s = format!(
            "The chain observers use: stiffness from the {}, damping from the {}, inertias from the {}.\n\n\
             | link | J (kg·m²) | k (N·m/rad) | B (N·m·s/rad) |\n|---|---|---|---|\n",
            id.chain.stiffness_from, id.chain.damping_from, id.chain.inertias_from
        );
        for i in 0..c.len() {
            s.push_str(&format!(
                "| {} | {:.6e} | {:.6e} | {:.4e} |\n",
                i + 1,
                c.inertias[i],
                c.stiffness[i],
                c.damping[i]
            ));
        }
        for w in &id.chain.warnings {
            s.push_str(&format!("\nWarning: {w}\n"));
        }
        reports.push(TextReport {
            title: "Chain used by the observers".into(),
            markdown: s,
        });
    }
    parameters.extend(tuned.iter().cloned());
    (parameters, reports)
}

fn stiffness_markdown(paper: &StiffnessReport, corrected: &StiffnessReport, used: Mode) -> String {
    let row = |name: &str, r: &StiffnessReport| {
        format!(
            "| {name} | {:.6} ± {:.2e} | {:.4e} ± {:.2e} | {} | {:.6e} ± {:.1e} | {:.4} | {:.3e} |\n",
            r.stiffness,
            r.stiffness_se,
            r.damping,
            r.damping_se,
            if r.damping_identified() {
                "yes"
            } else {
                "**no**"
            },
            r.total_inertia,
            r.total_inertia_se,
            r.compliance_factor,
            r.fit.condition_number,
        )
    };
    let notes: String = corrected
        .notes
        .iter()
        .map(|n| format!("\nNote: {n}\n"))
        .collect();
    format!(
        "The chain observers use the **{used:?}** values (where identified).\n\n\
         | mode | k (N·m/rad) | B (N·m·s/rad) | B identified | ΣJ (kg·m²) | C | cond |\n|---|---|---|---|---|---|---|\n{}{}\n\
         The paper's eq. 30 measures the compliance from the motor to the inertia centroid, so it returns about k/C. \
         ΣJ is fitted with k and B (the model gives {:.6e} kg·m²). \
         B is barely observable in the rigid band (Bω/k is tiny): its standard error is a lower bound.\n{notes}",
        row(Mode::Paper.as_str(), paper),
        row(Mode::Corrected.as_str(), corrected),
        corrected.model_total_inertia,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A differenced velocity of a 16-count encoder takes a handful of values and gets
    /// the hint, naming the counts; a fine one's takes thousands and gets none.
    #[test]
    fn a_failed_fit_on_a_coarse_encoder_says_so() {
        let record = |counts: f64| -> Vec<MeasuredSample> {
            let q = std::f64::consts::TAU / counts;
            let angle = |k: usize| ((20.0 * (k as f64 * 1e-3).sin()) / q).round() * q;
            (1..5000)
                .map(|k| MeasuredSample {
                    current: 0.0,
                    angle: angle(k),
                    velocity: (angle(k) - angle(k - 1)) / 1e-3,
                })
                .collect()
        };
        let hint = coarse_velocity_hint(&record(16.0), Some(16));
        assert!(
            hint.contains("distinct values ([model.sensors] encoder_counts_per_rev = 16)"),
            "{hint}"
        );
        assert_eq!(coarse_velocity_hint(&record(65536.0), Some(65536)), "");
        let still: Vec<MeasuredSample> = (0..100)
            .map(|k| MeasuredSample {
                current: 0.0,
                angle: 0.0,
                velocity: if k % 2 == 0 { 0.0 } else { -0.0 },
            })
            .collect();
        let hint = coarse_velocity_hint(&still, Some(16));
        assert!(
            hint.contains("never changes: did the motor move?"),
            "{hint}"
        );
    }

    /// A full-band fit that identified every k and the inertias but not one B (driven to
    /// the boundary) is used, that B replaced by the model's prior for its link (kept,
    /// and said, without a prior); an unidentified k still rejects the fit.
    #[test]
    fn a_full_band_damping_it_did_not_identify_takes_the_prior() {
        // Built field by field: this module reads no format (tests/layout.rs).
        let model = |damping_prior: Option<Vec<f64>>| {
            let (inertias, stiffness) = (vec![2e-4, 3e-4], Some(vec![3.0, 2.0]));
            Model {
                nominal: flexsense_estimators::disturbance_observer::NominalActuator {
                    inertia: 2e-5,
                    torque_constant: 0.04,
                },
                pole_pairs: 4,
                basis: Vec::new(),
                inertias: inertias.clone(),
                stiffness_ratios: vec![1.0, 2.0 / 3.0],
                stiffness_prior: stiffness.clone(),
                damping_prior: damping_prior.clone(),
                ground_stiffness: Vec::new(),
                ground_damping: Vec::new(),
                physical: crate::setup::PhysicalChain {
                    gear_ratios: vec![1.0; 2],
                    inertias,
                    stiffness_ratios: vec![1.0, 2.0 / 3.0],
                    stiffness_prior: stiffness,
                    damping_prior,
                    ground_stiffness: Vec::new(),
                    ground_damping: Vec::new(),
                },
                timing: flexsense_estimators::sample::SampleTiming::default(),
                encoder_counts_per_rev: None,
                current_noise_std: 5e-3,
                encoder_mass: 0,
                extra_sensors: Vec::new(),
                oracles: Vec::new(),
            }
        };
        let fb = FullbandReport {
            parameterization:
                flexsense_estimators::fullband_identification::Parameterization::PerLink,
            inertias: vec![2e-4, 3e-4],
            inertia_scale: 1.0,
            inertia_scale_se: 1e-3,
            inertia_fitted: true,
            stiffness: vec![3.1, 1.9],
            stiffness_se: vec![0.01, 0.01],
            damping: vec![1.1e-3, 1e-240],
            damping_se: vec![1e-5, f64::INFINITY],
            condition_number: 1e3,
            weighted_residual_variance: 1.0,
            log_residual_rms: 1e-3,
            iterations: 10,
            converged: true,
            periods: 5,
            lines: Vec::new(),
            model: Vec::new(),
        };
        let with_prior = model(Some(vec![1e-3, 2e-3]));
        assert_eq!(fullband_doubt(&fb, &with_prior), None);
        let (b, warning) = fullband_damping(&fb, &with_prior);
        assert_eq!(b, vec![1.1e-3, 2e-3]);
        let warning = warning.expect("the replaced row is said");
        assert!(
            warning.contains("damping2 (1.0000e-240 ± inf): the model prior 2.0000e-3"),
            "{warning}"
        );
        let without = model(None);
        let (b, warning) = fullband_damping(&fb, &without);
        assert_eq!(b, fb.damping);
        assert!(
            warning
                .unwrap()
                .contains("the fit's value, no prior being given")
        );
        // Every B identified: as fitted, nothing said.
        let good = FullbandReport {
            damping_se: vec![1e-5, 1e-245],
            ..fb.clone()
        };
        assert_eq!(
            fullband_damping(&good, &with_prior),
            (good.damping.clone(), None)
        );
        // A k not identified rejects the whole fit, B or not.
        let bad_k = FullbandReport {
            stiffness_se: vec![0.01, 1.0],
            ..fb.clone()
        };
        assert!(
            fullband_doubt(&bad_k, &with_prior).is_some_and(|w| w.starts_with("stiffness2 = ")),
            "{:?}",
            fullband_doubt(&bad_k, &with_prior)
        );
    }

    /// A channel that stops being finite is refused at its first bad sample.
    #[test]
    fn an_estimate_that_is_not_finite_is_refused_at_its_sample() {
        let time = [0.0, 0.001, 0.002, 0.003];
        let ok = Channel {
            quantity: "external_torque".into(),
            source: Source::Estimate("paper".into()),
            unit: "N·m",
            values: vec![0.0, 1.0, 2.0, 3.0],
        };
        assert!(check_finite(std::slice::from_ref(&ok), &time).is_ok());
        let bad = Channel {
            values: vec![0.0, 1.0, f64::INFINITY, f64::NAN],
            ..ok.clone()
        };
        let e = check_finite(&[ok, bad], &time).unwrap_err().to_string();
        assert!(
            e.contains(
                "paper estimate of external_torque is not finite from sample 2 (t = 0.002000 s)"
            ),
            "{e}"
        );
    }

    /// The bandwidth the noise-gain warning names, as printed, keeps the gain at the mark.
    #[test]
    fn the_named_bandwidth_as_printed_keeps_the_gain_at_the_mark() {
        let params = ChainParameters::uniform(vec![5.2e-4; 13], 1.454, 1.012e-3);
        let dt = 1e-3;
        let g = quiet_bandwidth(&params, 150.0, dt).expect("a bandwidth");
        let printed: f64 = format!("{g:.3}").parse().unwrap();
        let gain = |g: f64| {
            torque_noise_gains(&params, Differentiator::Filtered { bandwidth: g }, dt).unwrap()[12]
                .gain
        };
        assert!(
            gain(printed) <= PAPER_NOISE_GAIN_WARNING,
            "{printed}: {}",
            gain(printed)
        );
        assert!(gain(printed + 0.01) > PAPER_NOISE_GAIN_WARNING, "{printed}");
        // A chain so soft (its modes far below g_d/1000: each stage J g²/k ≈ 1e7 even
        // there) that no bandwidth down to g_d/1000 quiets it.
        let soft = ChainParameters::uniform(vec![5.2e-4; 3], 1e-12, 0.0);
        assert_eq!(quiet_bandwidth(&soft, 150.0, dt), None);
    }
}
