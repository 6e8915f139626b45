//! Conversion of a parsed scenario into simulator and estimator settings, in
//! SI units, with validation that names the scenario field (not the Rust one).
//!
//! This is the one place where scenario files meet the two library crates.

use std::path::Path;

use flexsense_estimators::fullband_identification::Parameterization;
use flexsense_estimators::kalman::{EncoderNoise, GainMode, KalmanTuning, TorqueModel};
use flexsense_sim as sim;
use flexsense_sim::signal::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Shaper, Sine, Sweep,
};

use super::Scenario;
use super::file::*;
use super::locate::{ScenarioError, Source};

/// A term of the actuator regressor basis, as named in scenario files.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BasisTerm {
    /// `current` (torque-constant error, `-i`).
    Current,
    /// `velocity` (viscous friction).
    Velocity,
    /// `acceleration` (inertia mismatch).
    Acceleration,
    /// `coulomb` (smooth Coulomb friction; velocity scale from the plant or 0.01 rad/s).
    Coulomb(f64),
    /// `ripple:<h>` (cos and sin of electrical harmonic h).
    Ripple(u32),
    /// `cogging:<h>` (cos and sin of mechanical harmonic h).
    Cogging(u32),
    /// `offset` (a constant torque).
    Offset,
}

/// The scale anchor of actuator identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnchorPlan {
    /// Nominal torque constant.
    Nominal,
    /// A known torque constant, N·m/A.
    TorqueConstant(f64),
    /// A known rotor inertia, kg·m².
    Inertia(f64),
}

/// Phase 1, ready to run.
#[derive(Debug, Clone)]
pub enum ActuatorPlan {
    /// Simulate the unloaded actuator and identify its parameter variation.
    Experiment {
        /// Unloaded actuator simulation (chain of zero masses).
        sim: Box<sim::SimConfig>,
        /// Number of samples.
        samples: usize,
        /// Settling time excluded from the fit, s.
        settle: f64,
        /// Regressor basis.
        basis: Vec<BasisTerm>,
        /// Scale anchor.
        anchor: AnchorPlan,
    },
    /// Assume the nominal model is exact.
    Nominal,
    /// Use the simulator's true actuator (an oracle).
    Truth,
}

/// How phase 2 fits k and B to its rigid-band record: the same for a simulated
/// experiment, a measured record and a rig file's log.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainFitSpec {
    /// Settling time excluded from the fit, s.
    pub settle: f64,
    /// Which identified values the observers use.
    pub use_mode: ModeChoice,
    /// `None`: time-domain fit; `Some(lines)`: phasor fit at these lines (rad/s).
    pub phasor_lines: Option<Vec<f64>>,
    /// More fits of the same record reported beside it, same meaning as `phasor_lines`
    /// (`compare` adds the other kind). The observers use the main fit.
    pub extra_fits: Vec<Option<Vec<f64>>>,
}

/// Phase 2, ready to run.
#[derive(Debug, Clone)]
pub enum ChainPlan {
    /// Simulate the rigid-band excitation and identify k and B.
    Experiment {
        /// Loaded simulation.
        sim: Box<sim::SimConfig>,
        /// Number of samples.
        samples: usize,
        /// How k and B are fitted.
        spec: ChainFitSpec,
    },
    /// Known uniform values.
    Known {
        /// k, N·m/rad.
        stiffness: f64,
        /// B, N·m·s/rad.
        damping: f64,
    },
    /// The simulator's true per-link values (an oracle).
    Truth,
}

/// Phase 2b, the full-band fit, ready to run (its multisine is designed at run time,
/// from the guess and the identified rotor inertia).
#[derive(Debug, Clone)]
pub struct FullbandPlan {
    /// Loaded simulation; its `input` is replaced by the designed multisine.
    pub sim: Box<sim::SimConfig>,
    /// Multisine period, s.
    pub period: f64,
    /// Whole periods fitted.
    pub periods: usize,
    /// Settling window, s.
    pub settle: f64,
    /// Peak current, A.
    pub peak_current: f64,
    /// Relative half-width of the lines around each resonance.
    pub resonance_span: f64,
    /// Lines per resonance.
    pub lines_per_resonance: usize,
    /// `None`: phase 2's values; `Some((k, B))`: a uniform guess.
    pub guess: Option<(f64, f64)>,
    /// Uniform or per-link.
    pub parameterization: Parameterization,
    /// The main run's estimators use the full-band k and B (else phase 2's).
    pub use_for_estimators: bool,
}

impl FullbandPlan {
    /// Record length, samples.
    pub fn samples(&self) -> usize {
        ((self.settle + self.periods as f64 * self.period) / self.sim.timing.sample_period).round()
            as usize
            + 2
    }
}

/// The Kalman method's settings (defaults resolved against the sensors). `Default`: the
/// estimator crate's default tuning (16-bit encoder, 5 mA), steady-state gain, last mass.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KalmanPlan {
    /// Tuning.
    pub tuning: KalmanTuning,
    /// Gain.
    pub gain: GainMode,
    /// Loaded mass, 1-based (`None`: the last).
    pub external_mass: Option<usize>,
    /// `Some(skip)`: detect the torque's frequency after `skip` s and run the harmonic
    /// model at it (`torque_model = "harmonic_detect"`); `None`: `tuning` as it is.
    pub detect_frequency_after: Option<f64>,
}

/// Estimator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorPlan {
    /// `g`, rad/s.
    pub bandwidth: f64,
    /// Differentiator of the chain observers.
    pub differentiator: DifferentiatorSpec,
    /// Methods to run (`paper`, `rigid`, `rigid_motion`, `kalman`).
    pub methods: Vec<String>,
    /// Settings of `kalman`.
    pub kalman: KalmanPlan,
}

/// The whole experiment, converted and validated.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Scenario name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Seed.
    pub seed: u64,
    /// Phase 1.
    pub actuator: ActuatorPlan,
    /// Phase 2 (`None` for an unloaded actuator, which has no chain).
    pub chain: Option<ChainPlan>,
    /// Phase 2b, the full-band fit.
    pub fullband: Option<FullbandPlan>,
    /// Main run simulation.
    pub run: Box<sim::SimConfig>,
    /// Main run length, samples.
    pub run_samples: usize,
    /// Metrics ignore samples before this time, s.
    pub settle: f64,
    /// Estimators.
    pub estimators: EstimatorPlan,
    /// `[expect]` bounds, in file order (sorted by key).
    pub expect: Vec<(String, f64)>,
}

/// The methods the runner knows.
pub const METHODS: &[&str] = &["paper", "rigid", "rigid_motion", "kalman"];

struct Ctx<'a> {
    src: Source<'a>,
    dir: &'a Path,
}

/// The field checks of [`Ctx`] on a borrowed source (for sections rig files share).
struct FieldCheck<'a, 'b>(&'a Source<'b>);

impl FieldCheck<'_, '_> {
    fn err(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        self.0.field_error(path, message)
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
}

impl Ctx<'_> {
    fn err(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        self.src.field_error(path, message)
    }

    fn positive(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        FieldCheck(&self.src).positive(path, v)
    }

    fn non_negative(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        FieldCheck(&self.src).non_negative(path, v)
    }

    fn finite(&self, path: &str, v: f64) -> Result<f64, ScenarioError> {
        if !v.is_finite() {
            return Err(self.err(path, format!("must be a finite number, got {v}")));
        }
        Ok(v)
    }
}

/// Convert and validate a parsed scenario. `seed_override` replaces `scenario.seed`.
pub fn plan(scenario: &Scenario, seed_override: Option<u64>) -> Result<Plan, ScenarioError> {
    let ctx = Ctx {
        src: Source::new(&scenario.path, &scenario.text),
        dir: scenario.path.parent().unwrap_or(Path::new(".")),
    };
    let f = &scenario.file;
    let name = &f.scenario.name;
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
    let seed = seed_override.unwrap_or(f.scenario.seed);

    let nominal = sim::NominalActuator {
        inertia: ctx.positive("plant.nominal.inertia_kgm2", f.plant.nominal.inertia_kgm2)?,
        torque_constant: ctx.positive(
            "plant.nominal.torque_constant_nm_per_a",
            f.plant.nominal.torque_constant_nm_per_a,
        )?,
    };
    let actuator = actuator(&ctx, &f.plant.actuator, &nominal)?;
    let chain = chain(&ctx, &f.plant.chain)?;
    let (sensors, preset_period) = sensors(&ctx, &f.plant.sensors, seed)?;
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
    let modes = sim::modal_analysis(actuator.inertia, &chain);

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
                format!("{d} s is {n:e} samples: more than 5e8 would not fit in memory"),
            ));
        }
        Ok(n as usize)
    };
    let settle_check = |path: &str, settle: f64, duration: f64| -> Result<f64, ScenarioError> {
        let s = ctx.non_negative(path, settle)?;
        if s >= duration {
            return Err(ctx.err(
                path,
                format!("settling window {s} s leaves nothing of the {duration} s record"),
            ));
        }
        Ok(s)
    };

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
        let settle = settle_check(&format!("{pre}.settle_s"), settle, duration)?;
        let signal = signal(&ctx, &format!("{pre}.input"), input, &modes, seed)?;
        Ok((n, settle, signal))
    };

    // Phase 1.
    let actuator_plan = match &f.identification.actuator {
        None => ActuatorPlan::Nominal,
        Some(p) => match p.known {
            Some(KnownActuator::None) => ActuatorPlan::Nominal,
            Some(KnownActuator::Truth) => ActuatorPlan::Truth,
            None => {
                let pre = "identification.actuator";
                let (n, settle, signal) = experiment(
                    pre,
                    p.duration_s,
                    p.settle_s.unwrap_or(0.5),
                    p.input.as_ref(),
                )?;
                let cfg = base(sim::Chain::default(), signal, seed.wrapping_add(1));
                let basis = basis(&ctx, p.basis.as_deref(), &actuator)?;
                let anchor = anchor(&ctx, p.anchor.as_ref(), &actuator)?;
                check_sim(&ctx, &cfg, pre)?;
                ActuatorPlan::Experiment {
                    sim: Box::new(cfg),
                    samples: n,
                    settle,
                    basis,
                    anchor,
                }
            }
        },
    };

    // Phase 2.
    let chain_plan = if chain.is_empty() {
        if f.identification.chain.is_some() {
            return Err(ctx.err(
                "identification.chain",
                "the chain has zero masses (plant.chain.inertias_kgm2 = []): there is no stiffness to identify",
            ));
        }
        None
    } else {
        Some(match &f.identification.chain {
            None => ChainPlan::Truth,
            Some(p) => match &p.known {
                Some(KnownChain::Word(_)) => ChainPlan::Truth,
                Some(KnownChain::Values {
                    stiffness_nm_per_rad,
                    damping_nms_per_rad,
                }) => ChainPlan::Known {
                    stiffness: ctx.positive(
                        "identification.chain.known.stiffness_nm_per_rad",
                        *stiffness_nm_per_rad,
                    )?,
                    damping: ctx.non_negative(
                        "identification.chain.known.damping_nms_per_rad",
                        *damping_nms_per_rad,
                    )?,
                },
                None => {
                    let pre = "identification.chain";
                    let (n, settle, signal) = experiment(
                        pre,
                        p.duration_s,
                        p.settle_s.unwrap_or(1.0),
                        p.input.as_ref(),
                    )?;
                    let phasor_lines = match p.fit.unwrap_or(ChainFit::TimeDomain) {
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
                            if lines.is_empty() {
                                return Err(ctx.err(
                                    &format!("{pre}.fit"),
                                    "the phasor fit needs excitation lines: the input has no sine to take them from; give lines_rad_per_s",
                                ));
                            }
                            Some(lines)
                        }
                    };
                    let cfg = base(chain.clone(), signal, seed.wrapping_add(2));
                    check_sim(&ctx, &cfg, pre)?;
                    ChainPlan::Experiment {
                        sim: Box::new(cfg),
                        samples: n,
                        spec: ChainFitSpec {
                            settle,
                            use_mode: p.use_mode.unwrap_or(ModeChoice::Corrected),
                            phasor_lines,
                            extra_fits: Vec::new(),
                        },
                    }
                }
            },
        })
    };

    // Main run.
    let run_samples = samples("run.duration_s", f.run.duration_s)?;
    let settle = settle_check("run.settle_s", f.run.settle_s, f.run.duration_s)?;
    let input = signal(&ctx, "run.input", &f.run.input, &modes, seed)?;
    let mut run = base(chain.clone(), input, seed.wrapping_add(3));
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
                signal: signal(&ctx, &format!("{pre}.signal"), s, &modes, seed)?,
            }),
            (None, Some(c)) => {
                run.external
                    .push(sim::ExternalTorque::ContactStop(sim::ContactStop {
                        mass: Some(e.mass),
                        angle: ctx.finite(&format!("{pre}.contact.angle_rad"), c.angle_rad)?,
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

    // Estimators.
    let e = &f.estimators;
    let (bandwidth, differentiator, methods) = estimator_settings(
        &ctx.src,
        e.bandwidth_rad_per_s,
        e.differentiator.as_ref(),
        e.methods.as_deref(),
        sample_period,
    )?;
    let methods = methods.unwrap_or_else(|| vec!["paper".to_owned(), "rigid".to_owned()]);
    if chain.is_empty() && methods.iter().any(|m| m == "paper") && e.methods.is_some() {
        return Err(ctx.err(
            "estimators.methods",
            "method \"paper\" needs a chain with at least one mass",
        ));
    }
    let methods = if chain.is_empty() {
        methods.into_iter().filter(|m| m != "paper").collect()
    } else {
        methods
    };

    let expect: Vec<(String, f64)> = f.expect.iter().map(|(k, v)| (k.clone(), *v)).collect();
    for (k, v) in &expect {
        let path = format!("expect.\"{k}\"");
        ctx.non_negative(&path, *v)?;
        crate::metrics::Bound::parse(k).map_err(|m| ctx.err(&path, m))?;
    }

    if chain.is_empty() && methods.iter().any(|m| m == "kalman") && e.methods.is_some() {
        return Err(ctx.err(
            "estimators.methods",
            "method \"kalman\" needs a chain with at least one mass",
        ));
    }
    let methods: Vec<String> = if chain.is_empty() {
        methods.into_iter().filter(|m| m != "kalman").collect()
    } else {
        methods
    };
    let kalman = kalman_plan(
        &ctx.src,
        e.kalman.as_ref(),
        KalmanDefaults::of_sensors(&sensors),
        chain.len(),
        settle,
    )?;

    // Phase 2b.
    let fullband = match &f.identification.fullband {
        None => None,
        Some(p) => {
            let pre = "identification.fullband";
            if chain.is_empty() {
                return Err(ctx.err(pre, "the chain has zero masses: there is nothing to fit"));
            }
            let period = ctx.positive(&format!("{pre}.period_s"), p.period_s.unwrap_or(10.0))?;
            let per_sample = period / sample_period;
            if (per_sample - per_sample.round()).abs() > 1e-6 * per_sample {
                return Err(ctx.err(
                    &format!("{pre}.period_s"),
                    format!("{period} s is not a whole number of {sample_period} s samples"),
                ));
            }
            let periods = p.periods.unwrap_or(3);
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
            let cfg = base(
                chain.clone(),
                sim::Signal::Constant(0.0),
                seed.wrapping_add(4),
            );
            check_sim(&ctx, &cfg, pre)?;
            Some(FullbandPlan {
                sim: Box::new(cfg),
                period,
                periods,
                settle,
                peak_current: ctx.positive(
                    &format!("{pre}.peak_current_a"),
                    p.peak_current_a.unwrap_or(0.5),
                )?,
                resonance_span: ctx.positive(
                    &format!("{pre}.resonance_span"),
                    p.resonance_span.unwrap_or(0.2),
                )?,
                lines_per_resonance: p.lines_per_resonance.unwrap_or(15).max(1),
                guess,
                parameterization: match p.parameterization {
                    None | Some(ParameterizationChoice::Uniform) => Parameterization::Uniform,
                    Some(ParameterizationChoice::PerLink) => Parameterization::PerLink,
                },
                use_for_estimators: p.use_for_estimators.unwrap_or(false),
            })
        }
    };

    Ok(Plan {
        name: name.clone(),
        description: f.scenario.description.clone(),
        seed,
        actuator: actuator_plan,
        chain: chain_plan,
        fullband,
        run: Box::new(run),
        run_samples,
        settle,
        estimators: EstimatorPlan {
            bandwidth,
            differentiator,
            methods,
            kalman,
        },
        expect,
    })
}

/// What `[estimators.kalman]` defaults to when it does not say: the drive's sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanDefaults {
    /// Encoder resolution, counts per revolution (`None`: no quantization).
    pub encoder_counts_per_rev: Option<u64>,
    /// Current noise, A RMS.
    pub current_noise_std: f64,
}

impl KalmanDefaults {
    /// The simulated sensors': their encoder, their noise with the ADC step (`√(σ² + q²/12)`).
    pub fn of_sensors(sensors: &sim::Sensors) -> Self {
        let adc_step = sensors
            .current_adc_bits
            .map_or(0.0, |b| sensors.current_adc_range / 2f64.powi(b as i32 - 1));
        Self {
            encoder_counts_per_rev: sensors.encoder_counts_per_rev,
            current_noise_std: (sensors.current_noise_std.powi(2) + adc_step * adc_step / 12.0)
                .sqrt(),
        }
    }
}

/// `[estimators.kalman]` of a scenario or rig file (`src`), validated, with its defaults
/// resolved against `defaults`; `run_settle` (s) is where `"harmonic_detect"` starts looking.
pub fn kalman_plan(
    src: &Source<'_>,
    k: Option<&KalmanSpec>,
    defaults: KalmanDefaults,
    masses: usize,
    run_settle: f64,
) -> Result<KalmanPlan, ScenarioError> {
    let ctx = FieldCheck(src);
    let default = KalmanSpec::default();
    let k = k.unwrap_or(&default);
    let pre = "estimators.kalman";
    let acceleration = ctx.positive(
        &format!("{pre}.torque_acceleration_nm_per_s2"),
        k.torque_acceleration_nm_per_s2.unwrap_or(1.0),
    )?;
    let torque_model = match k.torque_model {
        None
        | Some(TorqueModelSpec::Word(
            TorqueModelWord::ConstantRate | TorqueModelWord::HarmonicDetect,
        )) => TorqueModel::Harmonic {
            frequency: 0.0,
            torque_acceleration: acceleration,
        },
        Some(TorqueModelSpec::Word(TorqueModelWord::RandomWalk)) => TorqueModel::RandomWalk {
            torque_rate: ctx.positive(
                &format!("{pre}.torque_rate_nm_per_s"),
                k.torque_rate_nm_per_s.unwrap_or(0.5),
            )?,
        },
        Some(TorqueModelSpec::Harmonic { harmonic_rad_per_s }) => TorqueModel::Harmonic {
            frequency: ctx.non_negative(
                &format!("{pre}.torque_model.harmonic_rad_per_s"),
                harmonic_rad_per_s,
            )?,
            torque_acceleration: acceleration,
        },
    };
    let current_noise_std = match k.current_noise_std_a {
        Some(v) => ctx.non_negative(&format!("{pre}.current_noise_std_a"), v)?,
        None => defaults.current_noise_std,
    };
    let counts = match k.encoder_counts_per_rev {
        Some(0) => None,
        Some(c) => Some(c),
        None => defaults.encoder_counts_per_rev,
    };
    let tuning = KalmanTuning {
        torque_model,
        encoder: EncoderNoise {
            counts_per_rev: counts,
            ..EncoderNoise::default()
        },
        current_noise_std,
        model_torque_std: ctx.non_negative(
            &format!("{pre}.model_torque_std_nm"),
            k.model_torque_std_nm.unwrap_or(1e-5),
        )?,
        ..KalmanTuning::default()
    };
    if let Some(m) = k.external_mass
        && (m == 0 || m > masses)
    {
        return Err(ctx.err(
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
    })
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

/// The estimator settings scenario and rig files share, validated and located:
/// the `Q` bandwidth (default 100 rad/s, `g·dt ≤ 1`), the differentiator
/// (default filtered at 300 rad/s) and the methods (`None` when not given).
pub fn estimator_settings(
    src: &Source<'_>,
    bandwidth: Option<f64>,
    differentiator: Option<&DifferentiatorSpec>,
    methods: Option<&[String]>,
    dt: f64,
) -> Result<(f64, DifferentiatorSpec, Option<Vec<String>>), ScenarioError> {
    let positive = |path: &str, v: f64| {
        if !v.is_finite() {
            return Err(src.field_error(path, format!("must be a finite number, got {v}")));
        }
        if v <= 0.0 {
            return Err(src.field_error(path, format!("must be > 0, got {v:e}")));
        }
        Ok(v)
    };
    let bandwidth = positive("estimators.bandwidth_rad_per_s", bandwidth.unwrap_or(100.0))?;
    if bandwidth * dt > 1.0 {
        return Err(src.field_error(
            "estimators.bandwidth_rad_per_s",
            format!(
                "{bandwidth} rad/s is above the control rate's reach (g·dt = {:.3} > 1)",
                bandwidth * dt
            ),
        ));
    }
    let differentiator = differentiator
        .cloned()
        .unwrap_or(DifferentiatorSpec::Filtered {
            bandwidth_rad_per_s: 300.0,
        });
    match &differentiator {
        DifferentiatorSpec::Filtered {
            bandwidth_rad_per_s,
        } => {
            positive(
                "estimators.differentiator.bandwidth_rad_per_s",
                *bandwidth_rad_per_s,
            )?;
        }
        DifferentiatorSpec::SavitzkyGolay { window, order } => {
            if *window < 3 || window % 2 == 0 {
                return Err(src.field_error(
                    "estimators.differentiator.window",
                    format!("must be an odd number >= 3, got {window}"),
                ));
            }
            if *order < 2 || order >= window {
                return Err(src.field_error(
                    "estimators.differentiator.order",
                    format!(
                        "must be in 2..{window} (second derivatives need order >= 2), got {order}"
                    ),
                ));
            }
        }
    }
    if let Some(m) = methods {
        for (i, name) in m.iter().enumerate() {
            if !METHODS.contains(&name.as_str()) {
                let mut err = src.field_error(
                    &format!("estimators.methods[{i}]"),
                    format!("unknown method {name:?}; known: {}", METHODS.join(", ")),
                );
                err.hint = super::locate::closest(
                    name,
                    &METHODS.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
                )
                .map(|h| format!("did you mean `{h}`?"));
                return Err(err);
            }
        }
    }
    Ok((bandwidth, differentiator, methods.map(<[String]>::to_vec)))
}

fn actuator(
    ctx: &Ctx<'_>,
    a: &Actuator,
    nominal: &sim::NominalActuator,
) -> Result<sim::Actuator, ScenarioError> {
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
    let pole_pairs = a.pole_pairs.unwrap_or(4);
    if pole_pairs == 0 {
        return Err(ctx.err(&format!("{pre}.pole_pairs"), "must be >= 1, got 0"));
    }
    Ok(sim::Actuator {
        inertia: ctx.positive(
            &format!("{pre}.inertia_kgm2"),
            a.inertia_kgm2.unwrap_or(nominal.inertia),
        )?,
        torque_constant: ctx.positive(
            &format!("{pre}.torque_constant_nm_per_a"),
            a.torque_constant_nm_per_a
                .unwrap_or(nominal.torque_constant),
        )?,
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
                a.coulomb_velocity_scale_rad_per_s.unwrap_or(0.01),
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
    let inertias = c
        .inertias_kgm2
        .iter()
        .enumerate()
        .map(|(i, &j)| ctx.positive(&format!("{pre}.inertias_kgm2[{i}]"), j))
        .collect::<Result<Vec<_>, _>>()?;
    let per_link = |name: &str, v: &Option<PerLink>| -> Result<Vec<f64>, ScenarioError> {
        match v {
            None if n == 0 => Ok(Vec::new()),
            None => Err(ctx.err(
                &format!("{pre}.{name}"),
                format!("required: the chain has {n} links"),
            )),
            Some(PerLink::Uniform(x)) => {
                let x = ctx.non_negative(&format!("{pre}.{name}"), *x)?;
                Ok(vec![x; n])
            }
            Some(PerLink::PerLink(list)) => {
                if list.len() != n {
                    return Err(ctx.err(
                        &format!("{pre}.{name}"),
                        format!(
                            "expected one value per link ({n}, as many as inertias_kgm2), got {}",
                            list.len()
                        ),
                    ));
                }
                list.iter()
                    .enumerate()
                    .map(|(i, &x)| ctx.non_negative(&format!("{pre}.{name}[{i}]"), x))
                    .collect()
            }
        }
    };
    let k = per_link("stiffness_nm_per_rad", &c.stiffness_nm_per_rad)?;
    let b = per_link("damping_nms_per_rad", &c.damping_nms_per_rad)?;
    for (i, &ki) in k.iter().enumerate() {
        if ki == 0.0 {
            let path = match c.stiffness_nm_per_rad {
                Some(PerLink::PerLink(_)) => format!("{pre}.stiffness_nm_per_rad[{i}]"),
                _ => format!("{pre}.stiffness_nm_per_rad"),
            };
            return Err(ctx.err(
                &path,
                "must be > 0: a link without stiffness detaches the rest of the chain",
            ));
        }
    }
    Ok(sim::Chain {
        inertias,
        links: k
            .into_iter()
            .zip(b)
            .map(|(stiffness, damping)| sim::Link { stiffness, damping })
            .collect(),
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
            },
            1e-3,
        ),
    };
    if let Some(c) = s.encoder_counts_per_rev {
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

fn basis(
    ctx: &Ctx<'_>,
    names: Option<&[String]>,
    a: &sim::Actuator,
) -> Result<Vec<BasisTerm>, ScenarioError> {
    let path = "identification.actuator.basis";
    let Some(names) = names else {
        let mut out = vec![
            BasisTerm::Current,
            BasisTerm::Velocity,
            BasisTerm::Acceleration,
        ];
        if a.friction.coulomb > 0.0 {
            out.push(BasisTerm::Coulomb(a.friction.coulomb_velocity_scale));
        }
        out.extend(a.ripple.iter().map(|h| BasisTerm::Ripple(h.order)));
        out.extend(a.cogging.iter().map(|h| BasisTerm::Cogging(h.order)));
        return Ok(out);
    };
    const WORDS: &[&str] = &[
        "current",
        "velocity",
        "acceleration",
        "coulomb",
        "offset",
        "ripple:<h>",
        "cogging:<h>",
    ];
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let here = format!("{path}[{i}]");
            let order = |s: &str| -> Result<u32, ScenarioError> {
                match s.parse::<u32>() {
                    Ok(h) if h >= 1 => Ok(h),
                    _ => Err(ctx.err(
                        &here,
                        format!("harmonic order must be an integer >= 1, got {s:?}"),
                    )),
                }
            };
            Ok(match n.as_str() {
                "current" => BasisTerm::Current,
                "velocity" => BasisTerm::Velocity,
                "acceleration" => BasisTerm::Acceleration,
                "coulomb" => BasisTerm::Coulomb(a.friction.coulomb_velocity_scale),
                "offset" => BasisTerm::Offset,
                s if s.starts_with("ripple:") => BasisTerm::Ripple(order(&s[7..])?),
                s if s.starts_with("cogging:") => BasisTerm::Cogging(order(&s[8..])?),
                other => {
                    return Err(ctx.err(
                        &here,
                        format!("unknown regressor {other:?}; known: {}", WORDS.join(", ")),
                    ));
                }
            })
        })
        .collect()
}

fn anchor(
    ctx: &Ctx<'_>,
    a: Option<&AnchorSpec>,
    actuator: &sim::Actuator,
) -> Result<AnchorPlan, ScenarioError> {
    let path = "identification.actuator.anchor";
    Ok(match a {
        None | Some(AnchorSpec::Word(AnchorWord::Nominal)) => AnchorPlan::Nominal,
        Some(AnchorSpec::Word(AnchorWord::Truth)) => {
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

/// Convert a signal spec. Shaped signals default to every flexible mode of the chain.
fn signal(
    ctx: &Ctx<'_>,
    path: &str,
    s: &SignalSpec,
    modes: &sim::Modes,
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
            let samples = SampledSignal::from_csv(&full, time_column, value_column)
                .map_err(|e| ctx.err(&format!("{path}.path"), e.to_string()))?;
            sim::Signal::Samples(samples)
        }
        SignalSpec::Sum { terms } => sim::Signal::Sum(
            terms
                .iter()
                .enumerate()
                .map(|(i, t)| signal(ctx, &format!("{path}.terms[{i}]"), t, modes, seed))
                .collect::<Result<_, _>>()?,
        ),
        SignalSpec::Shaped {
            signal: inner,
            shaper,
            modes_rad_per_s,
            damping_ratio,
        } => {
            let inner = signal(ctx, &format!("{path}.signal"), inner, modes, seed)?;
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
                None => modes
                    .flexible
                    .iter()
                    .map(|m| {
                        (
                            m.natural_frequency,
                            damping_ratio.unwrap_or(m.damping_ratio),
                        )
                    })
                    .collect(),
            };
            if targets.is_empty() {
                return Err(ctx.err(
                    &format!("{path}.modes_rad_per_s"),
                    "the chain has no flexible mode to shape for: list the frequencies",
                ));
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
        Err(e) => {
            let field = scenario_field(e.field(), phase);
            let full = e.to_string();
            let message = full
                .strip_prefix(&format!("{}: ", e.field()))
                .unwrap_or(&full)
                .to_owned();
            Err(ctx.err(&field, message))
        }
    }
}

/// Map a simulator field path (`chain.inertias[2]`) to the scenario's (`plant.chain.inertias_kgm2[2]`).
pub fn scenario_field(sim_field: &str, phase: &str) -> String {
    const MAP: &[(&str, &str)] = &[
        ("chain.inertias", "plant.chain.inertias_kgm2"),
        ("timing.sample_period", "plant.timing.sample_period_s"),
        ("timing.substeps", "plant.timing.substeps"),
        ("timing", "plant.timing"),
        ("sensors", "plant.sensors"),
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
