//! Running a scenario: the paper's two offline identification phases, then the
//! main run through every selected estimator, then metrics against the truth.
//!
//! The estimators see only [`MeasuredSample`]s, the nominal actuator, the known
//! inertias and the sampling convention of the drive; the simulator's truth
//! reaches only the metrics and the sinks.

use anyhow::{Context, Result};
use flexsense_estimators::actuator_identification::{
    ActuatorIdentification, ActuatorReport, Anchor, Basis, Regressor,
};
use flexsense_estimators::disturbance_observer::{NominalActuator as EstNominal, ObserverConfig};
use flexsense_estimators::external_torque::RigidBaseline;
use flexsense_estimators::filters::{Differentiator, LowPass, LowPassCascade};
use flexsense_estimators::flexible_motion_observer::{
    ChainInput, ChainParameters, FlexibleMotionObserver, Quantity, observe_offline,
};
use flexsense_estimators::fullband_identification::{
    ExcitationDesign, FullbandIdentification, FullbandReport, chain_resonances,
};
use flexsense_estimators::kalman::{KalmanConfig, KalmanEstimator};
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_estimators::rigid_motion::RigidMotion;
use flexsense_estimators::sample::{CurrentTiming, MeasuredSample, SampleTiming, VelocityTiming};
use flexsense_estimators::stiffness_identification::{
    Mode, RigidRecord, StiffnessIdentification, StiffnessReport,
};
use flexsense_sim as sim;

use crate::channels::{BodyTrack, Channel, ContactTrack, RunData, Source, TextReport};
use crate::metrics::{self, Expectation, ParameterResult, SignalResult};
use crate::scenario::convert::{
    ActuatorPlan, AnchorPlan, BasisTerm, ChainFitSpec, ChainPlan, FullbandPlan, KalmanPlan, Plan,
};
use crate::scenario::file::{DifferentiatorSpec, ModeChoice};

/// `Q` bandwidth of the offline identification phases, rad/s (paper Table I).
pub const IDENTIFICATION_BANDWIDTH: f64 = 100.0;

/// A record of one offline phase, for `identification.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseRecord {
    /// `actuator` or `chain`.
    pub phase: &'static str,
    /// Sample times, s.
    pub time: Vec<f64>,
    /// Measured current, A.
    pub current: Vec<f64>,
    /// Measured angle, rad.
    pub angle: Vec<f64>,
    /// Measured velocity, rad/s.
    pub velocity: Vec<f64>,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The main run's series and the reports.
    pub data: RunData,
    /// Identified parameters with their truth.
    pub parameters: Vec<ParameterResult>,
    /// Signal errors.
    pub signals: Vec<SignalResult>,
    /// `[expect]` outcomes.
    pub expectations: Vec<Expectation>,
    /// The offline phases' measured records.
    pub phases: Vec<PhaseRecord>,
    /// The main run's measured record, every sample (phase `run`).
    pub run_record: PhaseRecord,
}

impl Outcome {
    /// True when every bound holds.
    pub fn passed(&self) -> bool {
        self.expectations.iter().all(|e| e.pass)
    }
}

/// Progress callback: phase name and fraction done.
pub type Progress<'a> = &'a mut dyn FnMut(&str, f64);

/// What the estimators are told about the drive and the chain: the sampling convention,
/// the nominal actuator, the known inertias and link stiffness ratios, and the estimator
/// settings. Nothing here is the truth: a rig file ([`crate::rig`]) gives the same.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Sample period of the drive, s.
    pub sample_period: f64,
    /// The nominal actuator `J_mo`, `k_to`.
    pub nominal: EstNominal,
    /// When the drive samples the current and the velocity.
    pub timing: SampleTiming,
    /// Motor pole pairs (ripple regressors act on the electrical angle).
    pub pole_pairs: u32,
    /// Known inertias `J_1..J_n`, kg·m² (`[]`: the unloaded actuator).
    pub inertias: Vec<f64>,
    /// `k_i / k_1` for every link, motor side first (a design input; all 1 for a uniform chain).
    pub stiffness_ratios: Vec<f64>,
    /// Bandwidth `g` of the main run's streaming observers, rad/s.
    pub bandwidth: f64,
    /// Differentiator of the chain observers.
    pub differentiator: DifferentiatorSpec,
    /// Methods to run (`paper`, `rigid`, `rigid_motion`, `kalman`).
    pub methods: Vec<String>,
}

impl Settings {
    /// The settings a scenario's estimators get: the plan's nominal actuator, sampling,
    /// inertias and estimator choices; the stiffness ratios of its chain's links.
    pub fn of_plan(plan: &Plan) -> Self {
        let run_cfg = &plan.run;
        let k: Vec<f64> = run_cfg.chain.links.iter().map(|l| l.stiffness).collect();
        Self {
            sample_period: run_cfg.timing.sample_period,
            nominal: EstNominal {
                inertia: run_cfg.nominal.inertia,
                torque_constant: run_cfg.nominal.torque_constant,
            },
            timing: SampleTiming {
                current: if run_cfg.actuator.current_loop_bandwidth.is_some() {
                    CurrentTiming::Sampled
                } else {
                    CurrentTiming::ZeroOrderHold
                },
                velocity: match run_cfg.sensors.velocity {
                    sim::VelocityMeasurement::BackwardDifference => {
                        VelocityTiming::BackwardDifference
                    }
                    sim::VelocityMeasurement::Ideal => VelocityTiming::Instantaneous,
                },
            },
            pole_pairs: run_cfg.actuator.pole_pairs,
            inertias: run_cfg.chain.inertias.clone(),
            stiffness_ratios: k.iter().map(|ki| ki / k[0]).collect(),
            bandwidth: plan.estimators.bandwidth,
            differentiator: plan.estimators.differentiator.clone(),
            methods: plan.estimators.methods.clone(),
        }
    }

    /// The observer of the identification phases (bandwidth [`IDENTIFICATION_BANDWIDTH`]).
    pub fn identification_observer(&self) -> ObserverConfig {
        ObserverConfig {
            nominal: self.nominal,
            bandwidth: IDENTIFICATION_BANDWIDTH,
            sample_period: self.sample_period,
            timing: self.timing,
        }
    }

    /// True when `method` is selected.
    pub fn has(&self, method: &str) -> bool {
        self.methods.iter().any(|m| m == method)
    }
}

/// Phase 1 (the unloaded actuator), as the estimators receive it.
#[derive(Debug, Clone, PartialEq)]
pub enum ActuatorPhase {
    /// Take the nominal model as exact.
    Nominal,
    /// Known parameter variation: these regressors at these values (SI units), not fitted.
    Known {
        /// The terms.
        regressors: Vec<Regressor>,
        /// Their values.
        values: Vec<f64>,
    },
    /// Fit the parameter variation to a measured unloaded record (paper eq. 15-21).
    Measured {
        /// The record, one sample per period.
        samples: Vec<MeasuredSample>,
        /// Settling time excluded from the fit, s.
        settle: f64,
        /// Regressor basis.
        basis: Vec<BasisTerm>,
        /// Scale anchor.
        anchor: AnchorPlan,
    },
}

/// Phase 2 (stiffness and damping), as the estimators receive it.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainPhase {
    /// Known per-link values, motor side first.
    Known {
        /// `k_i`, N·m/rad.
        stiffness: Vec<f64>,
        /// `B_i`, N·m·s/rad.
        damping: Vec<f64>,
    },
    /// Fit k and B to a measured rigid-band record (paper eq. 24-30).
    Measured {
        /// The record, one sample per period.
        samples: Vec<MeasuredSample>,
        /// How k and B are fitted.
        spec: ChainFitSpec,
    },
}

/// The two stiffness fits of phase 2.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessFit {
    /// The printed eq. 30.
    pub paper: StiffnessReport,
    /// The corrected form.
    pub corrected: StiffnessReport,
    /// Which one the observers use.
    pub use_mode: ModeChoice,
    /// The phasor lines, if the phasor fit was used.
    pub phasor_lines: Option<Vec<f64>>,
    /// The extra fits: method suffix (`time` or `phasor`), paper and corrected report.
    pub extra: Vec<(&'static str, StiffnessReport, StiffnessReport)>,
    /// Why an extra fit failed (they are only reported, so this is not an error).
    pub extra_failed: Vec<String>,
}

/// The method suffix of a phase-2 fit: `time` (time domain) or `phasor`.
pub fn fit_suffix(phasor_lines: Option<&Vec<f64>>) -> &'static str {
    if phasor_lines.is_some() {
        "phasor"
    } else {
        "time"
    }
}

/// What the estimators produced from measured samples alone.
#[derive(Debug, Clone)]
pub struct Estimation {
    /// The actuator model of the reflected torque observer.
    pub actuator: ActuatorReport,
    /// True when phase 1 was fitted to a record (its rows go in the parameter table).
    pub actuator_identified: bool,
    /// Phase 2's fits, when it was measured.
    pub stiffness: Option<StiffnessFit>,
    /// The chain parameters the observers used.
    pub chain: Option<ChainParameters>,
    /// The external torque's frequency the Kalman method found and used, rad/s
    /// (`torque_model = "harmonic_detect"`; 0: none found, the constant-rate pass kept).
    pub kalman_frequency: Option<f64>,
    /// Estimate times, s: the run's times without the last sample (one sample latency).
    pub time: Vec<f64>,
    /// The measured channels and every estimate, sampled at [`Estimation::time`].
    pub channels: Vec<Channel>,
    /// The main run's low-pass `Q`.
    pub q: LowPass,
    /// The chain observers' differentiator.
    pub differentiator: Differentiator,
}

/// The estimation part of an experiment, from measured samples and [`Settings`] only:
/// phase 1 and phase 2 from their records (or known values), then every selected
/// estimator on the main run (`time` and `run` sample by sample). `run` and `estimate`
/// both go through here.
pub fn estimate(
    settings: &Settings,
    actuator_phase: &ActuatorPhase,
    chain_phase: Option<&ChainPhase>,
    time: &[f64],
    run: &[MeasuredSample],
    progress: Progress<'_>,
) -> Result<Estimation> {
    estimate_with(
        settings,
        &KalmanPlan::default(),
        actuator_phase,
        chain_phase,
        None,
        time,
        run,
        progress,
    )
}

/// A step between phase 2 and the main run that replaces the chain parameters the
/// estimators use, given the actuator model and phase 2's values (the full-band fit).
pub type RefineChain<'a> =
    &'a mut dyn FnMut(&ActuatorReport, &ChainParameters, Progress<'_>) -> Result<ChainParameters>;

/// [`estimate`] with the `kalman` method's tuning (`estimate` uses [`KalmanPlan::default`]).
pub fn estimate_with(
    settings: &Settings,
    kalman: &KalmanPlan,
    actuator_phase: &ActuatorPhase,
    chain_phase: Option<&ChainPhase>,
    refine_chain: Option<RefineChain<'_>>,
    time: &[f64],
    run: &[MeasuredSample],
    progress: Progress<'_>,
) -> Result<Estimation> {
    anyhow::ensure!(
        run.len() >= 2 && time.len() == run.len(),
        "estimators: the main run needs at least two samples and one time per sample (got {} samples, {} times)",
        run.len(),
        time.len()
    );
    let dt = settings.sample_period;
    let ident_observer = settings.identification_observer();
    let observer = ObserverConfig {
        bandwidth: settings.bandwidth,
        ..ident_observer
    };
    let inertias = &settings.inertias;

    // Phase 1: the unloaded actuator.
    let (report, actuator_identified) = match actuator_phase {
        ActuatorPhase::Nominal => (ActuatorReport::nominal(ident_observer), false),
        ActuatorPhase::Known { regressors, values } => {
            let mut report = ActuatorReport::nominal(ident_observer);
            report.coefficients = values.clone();
            report.standard_errors = vec![0.0; regressors.len()];
            report.fixed = vec![true; regressors.len()];
            report.basis = Basis {
                regressors: regressors.clone(),
                pole_pairs: settings.pole_pairs,
            };
            (report, false)
        }
        ActuatorPhase::Measured {
            samples,
            settle,
            basis,
            anchor,
        } => {
            let mut ident = ActuatorIdentification::new(
                ident_observer,
                build_basis(basis, settings.pole_pairs),
            );
            ident.anchor = match anchor {
                AnchorPlan::Nominal => Anchor::NominalTorqueConstant,
                AnchorPlan::TorqueConstant(k) => Anchor::TorqueConstant(*k),
                AnchorPlan::Inertia(j) => Anchor::Inertia(*j),
            };
            ident.settle_time = *settle;
            let report = ident
                .identify(samples)
                .context("identification.actuator: the actuator fit failed")?;
            (report, true)
        }
    };

    // Phase 2: stiffness and damping.
    let mut stiffness = None;
    let chain = match chain_phase {
        None => None,
        Some(ChainPhase::Known { stiffness, damping }) => Some(ChainParameters {
            inertias: inertias.clone(),
            stiffness: stiffness.clone(),
            damping: damping.clone(),
        }),
        Some(ChainPhase::Measured {
            samples,
            spec:
                ChainFitSpec {
                    settle,
                    use_mode,
                    phasor_lines,
                    extra_fits,
                },
        }) => {
            let mut obs = ReflectedTorqueObserver::new(ident_observer, &report)
                .context("identification.chain: building the reflected torque observer")?;
            let rigid = RigidRecord::from_measurements(&mut obs, samples);
            let fit = |mode: Mode, lines: Option<&Vec<f64>>| -> Result<StiffnessReport> {
                let mut id = StiffnessIdentification::new(inertias.clone(), dt).mode(mode);
                id.stiffness_ratios = settings.stiffness_ratios.clone();
                id.settle_time = *settle;
                match lines {
                    None => id.identify(&rigid),
                    Some(lines) => id.identify_phasor(&rigid, lines),
                }
                .with_context(|| {
                    format!(
                        "identification.chain: the {mode:?} stiffness fit ({}) failed",
                        fit_suffix(lines)
                    )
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
            let chosen = if *use_mode == ModeChoice::Paper {
                &paper
            } else {
                &corrected
            };
            let params = ChainParameters {
                inertias: inertias.clone(),
                stiffness: chosen.link_stiffness.clone(),
                damping: chosen.link_damping.clone(),
            };
            stiffness = Some(StiffnessFit {
                paper,
                corrected,
                use_mode: *use_mode,
                phasor_lines: phasor_lines.clone(),
                extra,
                extra_failed,
            });
            Some(params)
        }
    };
    let chain = match (chain, refine_chain) {
        (Some(c), Some(refine)) => Some(refine(&report, &c, progress)?),
        (c, _) => c,
    };

    // Main run.
    progress("estimators", 0.0);
    let n = inertias.len();
    let len = run.len() - 1; // estimates refer to t_{k-1}: one sample latency
    let time = time[..len].to_vec();
    let mut channels = Vec::new();
    for (quantity, unit, values) in [
        (
            "motor.angle",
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

    let mut reflected = ReflectedTorqueObserver::new(observer, &report)
        .context("estimators: reflected torque observer")?;
    let q = reflected.q();
    let mut tau_ref = Vec::with_capacity(len + 1);
    let mut inputs = Vec::with_capacity(len + 1);
    let mut rigid_out = Vec::with_capacity(len + 1);
    let total_inertia: f64 = inertias.iter().sum();
    let mut rigid = if n > 0 {
        Some(RigidBaseline::new(total_inertia).context("estimators: rigid baseline")?)
    } else {
        None
    };
    for s in run {
        let r = reflected.step(s);
        tau_ref.push(r.reflected_torque);
        inputs.push(ChainInput {
            motor_angle: r.dob.motor_angle,
            reflected_torque: r.reflected_torque,
        });
        if let Some(b) = rigid.as_mut() {
            rigid_out.push(b.step(&r));
        }
    }
    let shift = |v: &[f64]| v[1..=len].to_vec();
    channels.push(est("reflected_torque", "observer", "N·m", shift(&tau_ref)));

    if settings.has("rigid_motion") && n > 0 {
        // Eq. 26: θ̂_c = ∬τ̂_ref/ΣJ + c1 t + c2, the constants fitted to Q[θ_m]
        // (θ_m - θ_c is small where this estimate is meant to be used).
        let tau = shift(&tau_ref);
        let qm: Vec<f64> = inputs[1..=len].iter().map(|i| i.motor_angle).collect();
        let rigid = RigidMotion::integrate(&tau, total_inertia, dt)
            .context("estimators: rigid motion (eq. 26)")?;
        let (c1, c2) = fit_line(&time, &qm, &rigid.angle);
        let (angle, _) = rigid.with_constants(c1, c2 + c1 * time[0]);
        channels.push(est("centroid.angle", "rigid_motion", "rad", angle));
    }
    if settings.has("rigid") && n > 0 {
        channels.push(est("external_torque", "rigid", "N·m", shift(&rigid_out)));
    }
    let differentiator = match settings.differentiator {
        DifferentiatorSpec::Filtered {
            bandwidth_rad_per_s,
        } => Differentiator::Filtered {
            bandwidth: bandwidth_rad_per_s,
        },
        DifferentiatorSpec::SavitzkyGolay { window, order } => Differentiator::SavitzkyGolay {
            half_window: window / 2,
            order,
        },
    };
    if let (true, Some(params)) = (settings.has("paper"), chain.as_ref()) {
        let out = observe_offline(params, differentiator, &inputs, dt)
            .context("estimators: flexible-motion observer chain")?;
        for i in 0..n {
            channels.push(est(
                &format!("mass{}.angle", i + 1),
                "paper",
                "rad",
                shift(&out.angles[i]),
            ));
            channels.push(est(
                &format!("mass{}.velocity", i + 1),
                "paper",
                "rad/s",
                shift(&out.velocities[i]),
            ));
        }
        channels.push(est(
            "external_torque",
            "paper",
            "N·m",
            shift(&out.external_torque),
        ));
    }
    let mut kalman_frequency = None;
    if let (true, Some(params)) = (settings.has("kalman"), chain.as_ref()) {
        // The filtered state x̂_{k|k} refers to t_k; its torque is the one held over
        // [t_{k-1}, t_k) (the last the encoder has seen): shifted like the observers'.
        let config = KalmanConfig {
            sample_period: dt,
            chain: params.clone(),
            external_mass: kalman.external_mass,
            tuning: kalman.tuning,
            gain: kalman.gain,
        };
        let out = match kalman.detect_frequency_after {
            None => KalmanEstimator::new(config, &report)
                .context("estimators: Kalman estimator")?
                .filter(run),
            Some(skip) => {
                let skip = ((skip / dt).round() as usize).min(run.len());
                let (out, w) =
                    KalmanEstimator::filter_detecting_frequency(&config, &report, run, skip)
                        .context("estimators: Kalman estimator")?;
                kalman_frequency = Some(w);
                out
            }
        };
        for i in 0..n {
            channels.push(est(
                &format!("mass{}.angle", i + 1),
                "kalman",
                "rad",
                out[..len].iter().map(|e| e.angles[i]).collect(),
            ));
            channels.push(est(
                &format!("mass{}.velocity", i + 1),
                "kalman",
                "rad/s",
                out[..len].iter().map(|e| e.velocities[i]).collect(),
            ));
        }
        channels.push(est(
            "external_torque",
            "kalman",
            "N·m",
            out[1..=len].iter().map(|e| e.external_torque).collect(),
        ));
    }
    progress("estimators", 1.0);
    Ok(Estimation {
        actuator: report,
        actuator_identified,
        stiffness,
        chain,
        kalman_frequency,
        time,
        channels,
        q,
        differentiator,
    })
}

/// The simulator's true values of the identified parameters, for the parameter table.
#[derive(Debug, Clone, Copy)]
pub struct PhaseTruth<'a> {
    /// The true actuator.
    pub actuator: &'a sim::Actuator,
    /// The nominal actuator (truth of the variation terms is relative to it).
    pub nominal: &'a sim::NominalActuator,
    /// True `k_1`, N·m/rad.
    pub stiffness: f64,
    /// True `B_1`, N·m·s/rad.
    pub damping: f64,
}

/// The parameter rows and report texts of the identification phases; `truth: None` (measured
/// data) leaves every `truth` and relative error empty.
pub fn identification_results(
    est: &Estimation,
    truth: Option<PhaseTruth<'_>>,
) -> (Vec<ParameterResult>, Vec<TextReport>) {
    let mut parameters = Vec::new();
    let mut reports = Vec::new();
    if est.actuator_identified {
        actuator_parameters(&est.actuator, truth, &mut parameters);
        reports.push(TextReport {
            title: "Actuator identification".into(),
            markdown: fenced(&est.actuator.to_string()),
        });
    }
    if let Some(w) = est.kalman_frequency {
        parameters.push(ParameterResult::new(
            "torque_frequency",
            "kalman",
            None,
            w,
            None,
        ));
    }
    if let Some(fit) = &est.stiffness {
        let (paper, corrected) = (&fit.paper, &fit.corrected);
        let k = truth.map(|t| t.stiffness);
        let b = truth.map(|t| t.damping);
        // The printed eq. 30 measures the compliance from the motor to the centroid: k/C.
        parameters.push(ParameterResult::new(
            "centroid_stiffness",
            "paper",
            k.map(|k| k / paper.compliance_factor),
            paper.stiffness,
            Some(paper.stiffness_se),
        ));
        for (name, r) in [("paper", paper), ("corrected", corrected)] {
            parameters.push(ParameterResult::new(
                "stiffness",
                name,
                k,
                r.stiffness,
                Some(r.stiffness_se),
            ));
            parameters.push(ParameterResult::new(
                "damping",
                name,
                b,
                r.damping,
                Some(r.damping_se),
            ));
        }
        for (suffix, paper, corrected) in &fit.extra {
            for (name, r) in [("paper", paper), ("corrected", corrected)] {
                let method = format!("{name}_{suffix}");
                parameters.push(ParameterResult::new(
                    "stiffness",
                    &method,
                    k,
                    r.stiffness,
                    Some(r.stiffness_se),
                ));
                parameters.push(ParameterResult::new(
                    "damping",
                    &method,
                    b,
                    r.damping,
                    Some(r.damping_se),
                ));
            }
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
                stiffness_markdown(paper, corrected, k.zip(b), fit.use_mode)
            ),
        });
    }
    (parameters, reports)
}

/// Execute a plan: simulate each phase, hand the drive's measurements to [`estimate`], then
/// add the truth channels and the metrics.
pub fn execute(plan: &Plan, progress: Progress<'_>) -> Result<Outcome> {
    let run_cfg = &plan.run;
    let settings = Settings::of_plan(plan);
    let dt = settings.sample_period;
    let mut phases = Vec::new();

    // Phase 1: the unloaded actuator.
    let actuator_phase = match &plan.actuator {
        ActuatorPlan::Nominal => ActuatorPhase::Nominal,
        ActuatorPlan::Truth => truth_phase(&run_cfg.actuator, &run_cfg.nominal),
        ActuatorPlan::Experiment {
            sim: cfg,
            samples,
            settle,
            basis,
            anchor,
        } => {
            let record = simulate(cfg, *samples, "actuator identification", progress, None)?;
            phases.push(phase_record("actuator", &record));
            ActuatorPhase::Measured {
                samples: measured(&record),
                settle: *settle,
                basis: basis.clone(),
                anchor: *anchor,
            }
        }
    };

    // Phase 2: stiffness and damping.
    let inertias = run_cfg.chain.inertias.clone();
    let n = inertias.len();
    let true_k: Vec<f64> = run_cfg.chain.links.iter().map(|l| l.stiffness).collect();
    let true_b: Vec<f64> = run_cfg.chain.links.iter().map(|l| l.damping).collect();
    let chain_phase = match &plan.chain {
        None => None,
        Some(ChainPlan::Truth) => Some(ChainPhase::Known {
            stiffness: true_k.clone(),
            damping: true_b.clone(),
        }),
        Some(ChainPlan::Known { stiffness, damping }) => Some(ChainPhase::Known {
            stiffness: vec![*stiffness; n],
            damping: vec![*damping; n],
        }),
        Some(ChainPlan::Experiment {
            sim: cfg,
            samples,
            spec,
        }) => {
            let record = simulate(cfg, *samples, "stiffness identification", progress, None)?;
            phases.push(phase_record("chain", &record));
            Some(ChainPhase::Measured {
                samples: measured(&record),
                spec: spec.clone(),
            })
        }
    };

    // Main run.
    let mut scene = Scene::default();
    let record = simulate(
        run_cfg,
        plan.run_samples,
        "main run",
        progress,
        Some(&mut scene),
    )?;
    // Phase 2b, the full-band fit: before the main run's estimators when they use its
    // values, else after them (its guess is then the chain they used).
    let mut fullband: Option<(sim::Record, FullbandReport)> = None;
    let early = plan.fullband.as_ref().filter(|fb| fb.use_for_estimators);
    let (slot, settings_ref) = (&mut fullband, &settings);
    let mut refine = early.map(|fb| {
        move |actuator: &ActuatorReport, chain: &ChainParameters, progress: Progress<'_>| {
            let (record, fit) = fullband_phase(settings_ref, fb, actuator, chain, progress)?;
            let used = ChainParameters {
                inertias: chain.inertias.clone(),
                stiffness: fit.stiffness.clone(),
                damping: fit.damping.clone(),
            };
            *slot = Some((record, fit));
            Ok(used)
        }
    });
    let refine_chain = refine.as_mut().map(|r| r as RefineChain<'_>);
    let est = estimate_with(
        &settings,
        &plan.estimators.kalman,
        &actuator_phase,
        chain_phase.as_ref(),
        refine_chain,
        &record.time,
        &measured(&record),
        progress,
    )?;
    let truth = PhaseTruth {
        actuator: &run_cfg.actuator,
        nominal: &run_cfg.nominal,
        stiffness: true_k.first().copied().unwrap_or(0.0),
        damping: true_b.first().copied().unwrap_or(0.0),
    };
    let (mut parameters, mut reports) = identification_results(&est, Some(truth));
    if let (None, Some(fb), Some(chain)) = (&fullband, &plan.fullband, est.chain.as_ref()) {
        fullband = Some(fullband_phase(
            &settings,
            fb,
            &est.actuator,
            chain,
            progress,
        )?);
    }
    if let Some((record, fit)) = &fullband {
        phases.push(phase_record("fullband", record));
        fullband_results(fit, &true_k, &true_b, &mut parameters, &mut reports);
    }
    let len = est.time.len();
    let mut data = RunData {
        scenario: plan.name.clone(),
        time: est.time.clone(),
        inertias: inertias.clone(),
        motor_inertia: run_cfg.actuator.inertia,
        channels: Vec::new(),
        reports,
        filtered_for: vec!["observer".into(), "paper".into(), "rigid_motion".into()],
        bodies: scene.bodies,
        contacts: scene.contacts,
    };
    for b in &mut data.bodies {
        b.translations.truncate(len);
        b.rotations.truncate(len);
    }
    data.contacts.points.truncate(len);
    data.contacts.forces.truncate(len);
    truth_channels(&record, len, &mut data.channels);
    data.channels.extend(est.channels.iter().cloned());

    // References: the truth through the low-pass each estimate carries.
    let q = &est.q;
    data.channels.push(Channel {
        quantity: "reflected_torque".into(),
        source: Source::TruthFiltered,
        unit: "N·m",
        values: LowPassCascade::new(vec![q.clone()]).filter(&record.truth.reflected_torque[..len]),
    });
    if settings.has("rigid_motion") && n > 0 {
        let total_inertia: f64 = inertias.iter().sum();
        let truth: Vec<f64> = (0..len)
            .map(|k| {
                (0..n)
                    .map(|i| inertias[i] * record.truth.angles[i][k])
                    .sum::<f64>()
                    / total_inertia
            })
            .collect();
        data.channels.push(Channel {
            quantity: "centroid.angle".into(),
            source: Source::TruthFiltered,
            unit: "rad",
            values: LowPassCascade::new(vec![q.clone()]).filter(&truth),
        });
        data.channels.push(Channel {
            quantity: "centroid.angle".into(),
            source: Source::Truth,
            unit: "rad",
            values: truth,
        });
    }
    if let (true, Some(params), Differentiator::Filtered { .. }) = (
        settings.has("paper"),
        est.chain.as_ref(),
        est.differentiator,
    ) {
        let observer_chain = FlexibleMotionObserver::new(params.clone(), est.differentiator, dt)?;
        for i in 0..n {
            for (what, qty, unit, truth) in [
                (
                    "angle",
                    Quantity::Angle(i + 1),
                    "rad",
                    &record.truth.angles[i],
                ),
                (
                    "velocity",
                    Quantity::Velocity(i + 1),
                    "rad/s",
                    &record.truth.velocities[i],
                ),
            ] {
                data.channels.push(Channel {
                    quantity: format!("mass{}.{what}", i + 1),
                    source: Source::TruthFiltered,
                    unit,
                    values: observer_chain
                        .reference_filter(q, qty)
                        .filter(&truth[..len]),
                });
            }
        }
        let ext = external_sum(&record, len);
        data.channels.push(Channel {
            quantity: "external_torque".into(),
            source: Source::TruthFiltered,
            unit: "N·m",
            values: observer_chain
                .reference_filter(q, Quantity::ExternalTorque)
                .filter(&ext),
        });
    }

    let signals = metrics::signal_results(&data, plan.settle);
    let expectations = metrics::check(&plan.expect, &parameters, &signals);
    data.reports.push(TextReport {
        title: "Run summary".into(),
        markdown: summary_markdown(plan, &parameters, &signals, &expectations),
    });
    Ok(Outcome {
        data,
        parameters,
        signals,
        expectations,
        phases,
        run_record: phase_record("run", &record),
    })
}

/// Phase 2b: design the multisine from the guess (`plan.guess`, else `chain`, the values
/// phase 2 produced) and the identified rotor inertia, simulate it, fit the driving-point
/// impedance. Returns the record and the fit.
pub fn fullband_phase(
    settings: &Settings,
    plan: &FullbandPlan,
    actuator: &ActuatorReport,
    chain: &ChainParameters,
    progress: Progress<'_>,
) -> Result<(sim::Record, FullbandReport)> {
    let dt = settings.sample_period;
    let guess = match plan.guess {
        // Phase 2's k, but not its B: B is barely observable in the rigid band (its
        // relative error there can be 10x), and a damping guess that far off lands the
        // fit in the wrong valley (measured at the lab preset: k 85 % off). Instead B
        // for a 1 % damping ratio at the guess's first free-motor mode, ζ ≈ Bω/2k.
        None => {
            let (free, _) = chain_resonances(actuator.rotor_inertia(), chain);
            let w1 = free.first().copied().unwrap_or(1.0);
            ChainParameters {
                inertias: chain.inertias.clone(),
                stiffness: chain.stiffness.clone(),
                damping: chain
                    .stiffness
                    .iter()
                    .map(|k| 2.0 * 0.01 * k / w1)
                    .collect(),
            }
        }
        Some((k, b)) => ChainParameters {
            inertias: settings.inertias.clone(),
            stiffness: settings.stiffness_ratios.iter().map(|r| r * k).collect(),
            damping: vec![b; settings.inertias.len()],
        },
    };
    // Lines through the free-motor modes only: at the clamped-motor modes the motor
    // barely moves and the impedance ratio is encoder noise.
    let (free, _clamped) = chain_resonances(actuator.rotor_inertia(), &guess);
    let mut design = ExcitationDesign::new(dt, plan.period, free, plan.peak_current);
    design.resonance_span = plan.resonance_span;
    design.lines_per_resonance = plan.lines_per_resonance;
    let exc = design
        .design()
        .context("identification.fullband: designing the multisine")?;
    let mut cfg = (*plan.sim).clone();
    cfg.input = sim::Signal::SumOfSines(
        exc.lines
            .iter()
            .zip(&exc.phases)
            .map(|(&frequency, &phase)| sim::signal::Sine {
                amplitude: exc.amplitude,
                frequency,
                phase,
            })
            .collect(),
    );
    let record = simulate(
        &cfg,
        plan.samples(),
        "full-band identification",
        progress,
        None,
    )?;
    let mut obs = ReflectedTorqueObserver::new(settings.identification_observer(), actuator)
        .context("identification.fullband: building the reflected torque observer")?;
    let rigid = RigidRecord::from_measurements(&mut obs, &measured(&record));
    let fit = FullbandIdentification::new(dt, guess, &exc, plan.settle)
        .parameterization(plan.parameterization)
        .identify(&rigid)
        .context("identification.fullband: the impedance fit failed")?;
    Ok((record, fit))
}

/// Parameter rows (`stiffness`/`damping`, method `fullband`, link 1; `stiffness<i>` and
/// `damping<i>` for the other links of a per-link fit) and the report text of phase 2b.
fn fullband_results(
    fit: &FullbandReport,
    true_k: &[f64],
    true_b: &[f64],
    parameters: &mut Vec<ParameterResult>,
    reports: &mut Vec<TextReport>,
) {
    let per_link = fit.parameterization
        == flexsense_estimators::fullband_identification::Parameterization::PerLink;
    let links = if per_link { fit.stiffness.len() } else { 1 };
    for i in 0..links {
        let suffix = if i == 0 {
            String::new()
        } else {
            format!("{}", i + 1)
        };
        parameters.push(ParameterResult::new(
            &format!("stiffness{suffix}"),
            "fullband",
            true_k.get(i).copied(),
            fit.stiffness[i],
            Some(fit.stiffness_se[i]),
        ));
        parameters.push(ParameterResult::new(
            &format!("damping{suffix}"),
            "fullband",
            true_b.get(i).copied(),
            fit.damping[i],
            Some(fit.damping_se[i]),
        ));
    }
    reports.push(TextReport {
        title: "Full-band identification".into(),
        markdown: fenced(&fit.to_string()),
    });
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

/// The physics engine's scene over a run (rapier engine only): body poses and contact points.
#[derive(Debug, Default)]
struct Scene {
    bodies: Vec<BodyTrack>,
    contacts: ContactTrack,
}

impl Scene {
    /// Appends the poses of sample `k` (after [`sim::Simulator::step`] returned it) and the
    /// contact points of the interval after it.
    fn push(&mut self, s: &sim::Simulator, samples: usize) {
        let Some(poses) = s.bodies() else {
            return;
        };
        if self.bodies.is_empty() {
            self.bodies = poses
                .iter()
                .map(|p| BodyTrack {
                    name: match p.role {
                        sim::BodyRole::Motor => "motor".to_owned(),
                        sim::BodyRole::Mass(i) => format!("mass{i}"),
                        sim::BodyRole::Lever => "lever".to_owned(),
                        sim::BodyRole::Obstacle => "obstacle".to_owned(),
                    },
                    shape: p.shape,
                    translations: Vec::with_capacity(samples),
                    rotations: Vec::with_capacity(samples),
                })
                .collect();
        }
        for (track, p) in self.bodies.iter_mut().zip(poses) {
            track.translations.push(p.translation);
            track.rotations.push(p.rotation);
        }
        let c = s.contacts();
        self.contacts
            .points
            .push(c.iter().map(|c| c.point).collect());
        self.contacts
            .forces
            .push(c.iter().map(|c| c.force).collect());
    }
}

fn simulate(
    cfg: &sim::SimConfig,
    samples: usize,
    what: &str,
    progress: Progress<'_>,
    mut scene: Option<&mut Scene>,
) -> Result<sim::Record> {
    let mut s = sim::Simulator::new(cfg.clone())
        .with_context(|| format!("{what}: the simulator refused the configuration"))?;
    let mut record = sim::Record::with_capacity(cfg.chain.len(), samples, cfg.timing.sample_period);
    let chunk = (samples / 100).max(1);
    for k in 0..samples {
        record.push(s.step());
        if let Some(scene) = scene.as_deref_mut() {
            scene.push(&s, samples);
        }
        if k % chunk == 0 {
            progress(what, k as f64 / samples as f64);
        }
    }
    progress(what, 1.0);
    Ok(record)
}

fn measured(r: &sim::Record) -> Vec<MeasuredSample> {
    (0..r.len())
        .map(|k| MeasuredSample {
            current: r.measured.current[k],
            angle: r.measured.angle[k],
            velocity: r.measured.velocity[k],
        })
        .collect()
}

fn phase_record(phase: &'static str, r: &sim::Record) -> PhaseRecord {
    PhaseRecord {
        phase,
        time: r.time.clone(),
        current: r.measured.current.clone(),
        angle: r.measured.angle.clone(),
        velocity: r.measured.velocity.clone(),
    }
}

fn est(quantity: &str, method: &str, unit: &'static str, values: Vec<f64>) -> Channel {
    Channel {
        quantity: quantity.into(),
        source: Source::Estimate(method.into()),
        unit,
        values,
    }
}

fn external_sum(r: &sim::Record, len: usize) -> Vec<f64> {
    (0..len)
        .map(|k| r.truth.external_torques.iter().map(|e| e[k]).sum())
        .collect()
}

fn truth_channels(r: &sim::Record, len: usize, out: &mut Vec<Channel>) {
    let ch = |quantity: &str, source: Source, unit: &'static str, v: &[f64]| Channel {
        quantity: quantity.into(),
        source,
        unit,
        values: v[..len].to_vec(),
    };
    out.push(ch(
        "motor.angle",
        Source::Truth,
        "rad",
        &r.truth.motor_angle,
    ));
    out.push(ch(
        "motor.velocity",
        Source::Truth,
        "rad/s",
        &r.truth.motor_velocity,
    ));
    out.push(ch("motor.current", Source::Truth, "A", &r.truth.current));
    for i in 0..r.masses() {
        out.push(ch(
            &format!("mass{}.angle", i + 1),
            Source::Truth,
            "rad",
            &r.truth.angles[i],
        ));
        out.push(ch(
            &format!("mass{}.velocity", i + 1),
            Source::Truth,
            "rad/s",
            &r.truth.velocities[i],
        ));
    }
    out.push(ch(
        "reflected_torque",
        Source::Truth,
        "N·m",
        &r.truth.reflected_torque,
    ));
    if r.masses() > 0 {
        out.push(Channel {
            quantity: "external_torque".into(),
            source: Source::Truth,
            unit: "N·m",
            values: external_sum(r, len),
        });
    }
}

fn build_basis(terms: &[BasisTerm], pole_pairs: u32) -> Basis {
    let mut b = Basis {
        regressors: Vec::new(),
        pole_pairs,
    };
    for t in terms {
        b = match *t {
            BasisTerm::Current => b.with(Regressor::TorqueConstantError),
            BasisTerm::Velocity => b.with(Regressor::ViscousFriction),
            BasisTerm::Acceleration => b.with(Regressor::InertiaMismatch),
            BasisTerm::Coulomb(w) => b.with_coulomb(w),
            BasisTerm::Ripple(h) => b.with_ripple(h, pole_pairs),
            BasisTerm::Cogging(h) => b.with_cogging(h),
            BasisTerm::Offset => b.with(Regressor::Offset),
        };
    }
    b
}

/// The true parameter value of a regressor, in SI units (the anchor-free truth).
fn truth_of(r: Regressor, a: &sim::Actuator, nominal: &sim::NominalActuator) -> f64 {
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

/// The name of a regressor's coefficient in reports and rig files
/// (`inertia_mismatch`, `ripple6_cos`, ...).
pub fn regressor_key(r: Regressor) -> String {
    match r {
        Regressor::InertiaMismatch => "inertia_mismatch".into(),
        Regressor::ViscousFriction => "viscous_friction".into(),
        Regressor::CoulombFriction { .. } => "coulomb_friction".into(),
        Regressor::TorqueConstantError => "torque_constant_error".into(),
        Regressor::RippleCos { order } => format!("ripple{order}_cos"),
        Regressor::RippleSin { order } => format!("ripple{order}_sin"),
        Regressor::CoggingCos { order } => format!("cogging{order}_cos"),
        Regressor::CoggingSin { order } => format!("cogging{order}_sin"),
        Regressor::Offset => "offset".into(),
    }
}

fn actuator_parameters(
    report: &ActuatorReport,
    truth: Option<PhaseTruth<'_>>,
    out: &mut Vec<ParameterResult>,
) {
    for (j, r) in report.basis.regressors.iter().enumerate() {
        if report.fixed[j] {
            continue;
        }
        let se = report.standard_errors[j];
        out.push(ParameterResult::new(
            &regressor_key(*r),
            "identified",
            truth.map(|t| truth_of(*r, t.actuator, t.nominal)),
            report.coefficients[j],
            Some(se),
        ));
    }
    out.push(ParameterResult::new(
        "rotor_inertia",
        "identified",
        truth.map(|t| t.actuator.inertia),
        report.rotor_inertia(),
        None,
    ));
    out.push(ParameterResult::new(
        "torque_constant",
        "identified",
        truth.map(|t| t.actuator.torque_constant),
        report.torque_constant(),
        None,
    ));
}

/// The true actuator as known values: every term the plant has, at its true value (the
/// `known = "truth"` oracle of phase 1).
pub fn truth_phase(a: &sim::Actuator, nominal: &sim::NominalActuator) -> ActuatorPhase {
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
        .map(|r| truth_of(*r, a, nominal))
        .collect();
    ActuatorPhase::Known { regressors, values }
}

fn fenced(s: &str) -> String {
    format!("```text\n{}\n```\n", s.trim_end())
}

fn stiffness_markdown(
    paper: &StiffnessReport,
    corrected: &StiffnessReport,
    truth: Option<(f64, f64)>,
    used: ModeChoice,
) -> String {
    let row = |name: &str, r: &StiffnessReport| {
        let (k_error, b_error) = match truth {
            Some((k, b)) => (
                format!("{:+.3} %", 100.0 * (r.stiffness - k) / k),
                format!("{:+.1} %", 100.0 * (r.damping - b) / b),
            ),
            None => ("-".to_owned(), "-".to_owned()),
        };
        format!(
            "| {name} | {:.6} ± {:.2e} | {k_error} | {:.4e} ± {:.2e} | {b_error} | {:.4} | {:.3e} |\n",
            r.stiffness,
            r.stiffness_se,
            r.damping,
            r.damping_se,
            r.compliance_factor,
            r.fit.condition_number,
        )
    };
    let truth = match truth {
        Some((k, b)) => format!("Truth: k = {k} N·m/rad, B = {b:e} N·m·s/rad. "),
        None => "Measured data: no truth. ".to_owned(),
    };
    format!(
        "{truth}The chain observers use the **{used:?}** values.\n\n\
         | mode | k (N·m/rad) | k error | B (N·m·s/rad) | B error | C | cond |\n|---|---|---|---|---|---|---|\n{}{}\n\
         The paper's eq. 30 measures the compliance from the motor to the inertia centroid, so it returns about k/C. \
         B is barely observable in the rigid band (Bω/k is tiny): its standard error is a lower bound.\n",
        row("paper", paper),
        row("corrected", corrected)
    )
}

fn summary_markdown(
    plan: &Plan,
    params: &[ParameterResult],
    signals: &[SignalResult],
    expect: &[Expectation],
) -> String {
    let mut s = format!("# {}\n\n{}\n\n", plan.name, plan.description);
    if !params.is_empty() {
        s.push_str(
            "| parameter | method | truth | estimate | rel. error |\n|---|---|---|---|---|\n",
        );
        for p in params {
            s.push_str(&format!(
                "| {} | {} | {} | {:.6e} | {} |\n",
                p.name,
                p.method,
                p.truth.map_or("-".into(), |t| format!("{t:.6e}")),
                p.estimate,
                p.rel_error
                    .map_or("-".into(), |e| format!("{:.3} %", 100.0 * e))
            ));
        }
        s.push('\n');
    }
    s.push_str("| signal | method | RMSE | NRMSE | max error |\n|---|---|---|---|---|\n");
    for r in signals {
        s.push_str(&format!(
            "| {} | {} | {:.3e} | {:.3} % | {:.3e} |\n",
            r.name,
            r.method,
            r.rmse,
            100.0 * r.nrmse,
            r.max_error
        ));
    }
    if !expect.is_empty() {
        s.push_str("\n| bound | value | limit | pass |\n|---|---|---|---|\n");
        for e in expect {
            s.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                e.bound,
                e.value.map_or("missing".into(), |v| format!("{v:.4e}")),
                e.limit,
                if e.pass { "yes" } else { "**NO**" }
            ));
        }
    }
    s
}
