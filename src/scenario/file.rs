//! The scenario file format: typed serde structs mirroring the TOML, field by field.
//!
//! Every quantity is SI; a unit suffix in the field name says which unit
//! (`_s`, `_kgm2`, `_nm_per_rad`, `_rad_per_s`, `_a`, ...). Defaults exist only
//! where they are documented here (and in the README's format section).
//! Conversion into simulator and estimator parameters happens once, in
//! [`super::convert`].

use serde::{Deserialize, Serialize};

pub use crate::estimators_section::{
    DifferentiatorSpec, EstimatorsSection as Estimators, GainChoice, KalmanSpec, TorqueModelSpec,
    TorqueModelWord,
};
pub use crate::model_section::{ModelSection, PerLink};

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name, description, duration of the main run, settling window.
    pub scenario: Meta,
    /// The simulated plant: the truth.
    pub plant: Plant,
    /// What the estimators are told: the engineer's model of the drive and the chain
    /// (datasheet and CAD), apart from the plant ([`crate::model_section`]).
    pub model: ModelSection,
    /// The two offline identification phases (each may be replaced by known values).
    #[serde(default)]
    pub identification: Identification,
    /// The main run: current input and external torques.
    pub run: Run,
    /// Estimator settings.
    #[serde(default)]
    pub estimators: Estimators,
    /// Expected error bounds: `"<quantity>.<method>.<metric>" = limit`.
    #[serde(default)]
    pub expect: std::collections::BTreeMap<String, f64>,
}

/// `[scenario]`: what the file is.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Short identifier (letters, digits, `_`, `-`), used in file names and the recording id.
    pub name: String,
    /// One or two sentences: what the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Seed for every random source (sensor noise, noise inputs). Default 0; `--seed` overrides.
    #[serde(default)]
    pub seed: u64,
}

/// `[plant]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plant {
    /// Simulation engine of the main run: `"exact"` (default: the simulator's automatic
    /// choice, exact, exponential or RK4 by the plant) or `"rapier"`. The identification
    /// phases always run on the automatic choice.
    #[serde(default)]
    pub engine: EngineChoice,
    /// `[plant.rapier]`: settings of the rapier engine. Ignored by the exact engine, so a
    /// file switches engine with its `engine` line alone. Default: every field's default.
    #[serde(default)]
    pub rapier: RapierPlant,
    /// The true actuator.
    #[serde(default)]
    pub actuator: Actuator,
    /// The driven chain.
    pub chain: Chain,
    /// The drive's sensors.
    #[serde(default)]
    pub sensors: Sensors,
    /// Control rate and integrator substeps.
    #[serde(default)]
    pub timing: Timing,
}

/// Simulation engine.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum EngineChoice {
    /// The simulator's automatic choice (default): exact ZOH for a linear plant, the
    /// exponential engine or RK4 for a nonlinear one (`crates/sim/README.md`, "Engines").
    #[default]
    Exact,
    /// The chain as rapier3d-f64 rigid disks (`[plant.rapier]`); with `[run.contact]`, a
    /// lever on the last disk striking a compliant obstacle (a real rapier contact).
    Rapier,
}

/// `[plant.rapier]`: the rapier engine (used only with `engine = "rapier"`).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RapierPlant {
    /// rapier steps per control sample (≥ 1). Default 10 (10 µs at 10 kHz).
    pub substeps: Option<u32>,
    /// `"applied_torques"` (default: link torques applied every rapier step, no numerical
    /// damping) or `"joint_motors"` (rapier's implicit joint springs, which damp each mode
    /// numerically by about ωh/2).
    #[serde(default)]
    pub springs: RapierSpringsChoice,
}

/// How the rapier engine models the links.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RapierSpringsChoice {
    /// Link torques applied with `add_torque` (default).
    #[default]
    AppliedTorques,
    /// Revolute joints with force-based position motors.
    JointMotors,
}

/// `[plant.actuator]`: the true actuator.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// True `J_m`, kg·m². Default 2.09e-5 (paper Table I, 209 g·cm²).
    pub inertia_kgm2: Option<f64>,
    /// True mean `k_t`, N·m/A. Default 0.0406 (paper Table I).
    pub torque_constant_nm_per_a: Option<f64>,
    /// Pole pairs. Default [`crate::defaults::POLE_PAIRS`].
    pub pole_pairs: Option<u32>,
    /// Ripple harmonics on the electrical angle, relative to the mean torque.
    #[serde(default)]
    pub ripple: Vec<Harmonic>,
    /// Cogging harmonics on the mechanical angle, N·m.
    #[serde(default)]
    pub cogging: Vec<Harmonic>,
    /// Viscous friction `B_m`, N·m·s/rad. Default 0.
    #[serde(default)]
    pub viscous_friction_nms_per_rad: f64,
    /// Coulomb friction level, N·m. Default 0.
    #[serde(default)]
    pub coulomb_friction_nm: f64,
    /// Velocity scale of the smooth Coulomb term `tanh(ω/ω_s)`, rad/s. Default
    /// [`crate::defaults::COULOMB_VELOCITY_SCALE_RAD_PER_S`].
    pub coulomb_velocity_scale_rad_per_s: Option<f64>,
    /// First-order current-loop bandwidth, rad/s. Default: none (current = command).
    pub current_loop_bandwidth_rad_per_s: Option<f64>,
    /// What the input signals command: `"current"` (default; A) or `"torque"` (N·m: the
    /// drive closes its own torque loop; its "current" channel is then its torque
    /// reading in N·m, the sensor figures read in N·m, and the model's torque constant
    /// must be 1).
    #[serde(default)]
    pub input: InputChoice,
}

/// What a drive's input commands.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum InputChoice {
    /// The motor current, A.
    #[default]
    Current,
    /// The motor torque, N·m.
    Torque,
}

/// One harmonic `cos·cos(h x) + sin·sin(h x)`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// Order `h` (≥ 1).
    pub order: u32,
    /// Cosine coefficient (ripple: relative; cogging: N·m). Default 0.
    #[serde(default)]
    pub cos: f64,
    /// Sine coefficient (ripple: relative; cogging: N·m). Default 0.
    #[serde(default)]
    pub sin: f64,
}

/// `[plant.chain]`: uniform shorthand or per-link lists.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chain {
    /// `J_1..J_n`, kg·m². An empty list is the unloaded actuator.
    pub inertias_kgm2: Vec<f64>,
    /// Link stiffness, N·m/rad: one number (uniform) or one per link.
    pub stiffness_nm_per_rad: Option<PerLink>,
    /// Link damping, N·m·s/rad: one number (uniform) or one per link.
    pub damping_nms_per_rad: Option<PerLink>,
    /// Gear ratio of each link (> 0; `r > 1` a reduction): an ideal gear between mass
    /// `l-1` and the link's spring, which turns at `θ_{l-1}/r_l`. Inertias, stiffness and
    /// damping are each on their own side. Default: every ratio 1.
    pub gear_ratios: Option<Vec<f64>>,
    /// Stiffness of each mass to the fixed frame, N·m/rad (≥ 0): one number or one per
    /// mass. Default 0.
    pub ground_stiffness_nm_per_rad: Option<PerLink>,
    /// Viscous damping of each mass to the fixed frame (bearing drag), N·m·s/rad (≥ 0):
    /// one number or one per mass. Default 0.
    pub ground_damping_nms_per_rad: Option<PerLink>,
}

/// `[plant.sensors]`: a preset, then individual overrides.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// `"ideal"` (default), `"lab"` or `"coarse"` (README lists their values).
    #[serde(default)]
    pub preset: SensorPreset,
    /// Encoder counts per revolution (0 = no quantization). Default: from the preset.
    pub encoder_counts_per_rev: Option<u64>,
    /// `"backward_difference"` or `"ideal"`. Default: from the preset.
    pub velocity: Option<VelocityChoice>,
    /// Current noise standard deviation, A. Default: from the preset.
    pub current_noise_std_a: Option<f64>,
    /// Current sensor offset, A. Default: from the preset.
    pub current_offset_a: Option<f64>,
    /// Current ADC bits (0 = no quantization). Default: from the preset.
    pub current_adc_bits: Option<u32>,
    /// Current ADC range ±A. Default: from the preset.
    pub current_adc_range_a: Option<f64>,
    /// The mass the main encoder sits on (0, the default: the motor): a drive whose only
    /// angle is behind a coupling. Only the main run has it there; the identification
    /// phases then must be `known`.
    pub encoder_mass: Option<usize>,
    /// `[[plant.sensors.extra]]`: sensors besides the motor's encoder and current, on
    /// the main run (the identification phases log the motor alone). The estimators
    /// use those `[[model.sensors.extra]]` lists. Default: none.
    #[serde(default)]
    pub extra: Vec<PlantExtraSensor>,
}

/// `[[plant.sensors.extra]]`: a sensor of the simulated drive besides the motor's.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlantExtraSensor {
    /// `type = "encoder"`: an encoder on `mass` (1-based; 0 the motor), floor-quantized.
    Encoder {
        /// The mass, 0..=n.
        mass: usize,
        /// Counts per revolution (0: none). Default: the main encoder's.
        counts_per_rev: Option<u64>,
    },
    /// `type = "link_torque"`: a torque transducer on `link` (1-based), reading the
    /// spring's torque plus white noise.
    LinkTorque {
        /// The link, 1..=n.
        link: usize,
        /// Reading noise, N·m RMS (≥ 0). Default 0.
        #[serde(default)]
        noise_std_nm: f64,
    },
}

/// Sensor presets.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SensorPreset {
    /// No quantization, no noise, ideal velocity, 10 kHz.
    #[default]
    Ideal,
    /// 16-bit encoder, 1 kHz, backward-difference velocity, 5 mA current noise, 12-bit ADC ±5 A.
    Lab,
    /// 2000-line encoder (8000 counts with quadrature), 1 kHz, 20 mA noise, 10-bit ADC ±5 A.
    Coarse,
}

/// Velocity measurement.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum VelocityChoice {
    /// Backward difference of the quantized angle.
    BackwardDifference,
    /// The true velocity.
    Ideal,
}

/// `[plant.timing]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Control sample period, s. Default: from the sensor preset (1e-4 ideal, 1e-3 lab/coarse).
    pub sample_period_s: Option<f64>,
    /// Integrator substeps per sample: `"auto"` (default) or a number.
    #[serde(default)]
    pub substeps: SubstepsChoice,
}

/// Substeps: `"auto"` or a positive integer.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(untagged)]
pub enum SubstepsChoice {
    /// A fixed count (≥ 1).
    Fixed(u32),
    /// The word `"auto"` (default).
    Word(AutoWord),
    /// Not given: automatic.
    #[default]
    #[serde(skip)]
    Default,
}

/// The word `auto`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AutoWord {
    /// `"auto"`.
    Auto,
}

/// A signal (current command in A, or torque in N·m), tagged by `kind`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SignalSpec {
    /// A constant.
    Constant {
        /// Value.
        value: f64,
    },
    /// A step from `before` to `after` at `time_s`.
    Step {
        /// Step time, s.
        time_s: f64,
        /// Value before, default 0.
        #[serde(default)]
        before: f64,
        /// Value after.
        after: f64,
    },
    /// A rectangular pulse.
    Pulse {
        /// Start, s.
        start_s: f64,
        /// Width, s.
        width_s: f64,
        /// Amplitude.
        amplitude: f64,
    },
    /// `amplitude sin(ω t + phase)`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// ω, rad/s.
        frequency_rad_per_s: f64,
        /// Phase, rad. Default 0.
        #[serde(default)]
        phase_rad: f64,
    },
    /// A sum of sines.
    SumOfSines {
        /// The components.
        components: Vec<SineSpec>,
    },
    /// Equal-amplitude lines with Schroeder phases.
    Multisine {
        /// Amplitude of each line.
        amplitude: f64,
        /// Line frequencies, rad/s.
        frequencies_rad_per_s: Vec<f64>,
    },
    /// A linear or logarithmic chirp.
    Chirp {
        /// Amplitude.
        amplitude: f64,
        /// Start frequency, rad/s.
        start_frequency_rad_per_s: f64,
        /// End frequency, rad/s.
        end_frequency_rad_per_s: f64,
        /// Sweep duration, s.
        duration_s: f64,
        /// Logarithmic sweep (default linear).
        #[serde(default)]
        logarithmic: bool,
    },
    /// Band-limited Gaussian noise.
    Noise {
        /// Standard deviation.
        std: f64,
        /// Lower band edge, rad/s.
        low_rad_per_s: f64,
        /// Upper band edge, rad/s.
        high_rad_per_s: f64,
        /// Seed offset (added to the scenario seed). Default 0.
        #[serde(default)]
        seed: u64,
    },
    /// Samples from a CSV file (path relative to the scenario file).
    Csv {
        /// File path.
        path: String,
        /// Time column name. Default `time`.
        #[serde(default = "default_time_column")]
        time_column: String,
        /// Value column name.
        value_column: String,
    },
    /// A sum of signals.
    Sum {
        /// Terms.
        terms: Vec<SignalSpec>,
    },
    /// The inner signal shaped to carry no energy at resonances.
    Shaped {
        /// The signal to shape.
        signal: Box<SignalSpec>,
        /// `"zv"`, `"zvd"` or `"notch"`.
        shaper: ShaperKind,
        /// Mode frequencies to cancel, rad/s. Default: every flexible mode of the *model*
        /// (its rotor inertia, inertias and prior stiffness and damping: the experimenter
        /// designs the input from what they know, not from the plant).
        modes_rad_per_s: Option<Vec<f64>>,
        /// Damping ratio assumed for the shaper. Default: each model mode's damping ratio.
        damping_ratio: Option<f64>,
    },
}

fn default_time_column() -> String {
    "time".to_owned()
}

/// One sine of a sum.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SineSpec {
    /// Amplitude.
    pub amplitude: f64,
    /// ω, rad/s.
    pub frequency_rad_per_s: f64,
    /// Phase, rad. Default 0.
    #[serde(default)]
    pub phase_rad: f64,
}

/// Input shaper kinds.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShaperKind {
    /// Zero-vibration shaper (two impulses).
    Zv,
    /// Zero-vibration-derivative shaper (three impulses, robust).
    Zvd,
    /// Notch filter.
    Notch,
}

/// `[identification]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Identification {
    /// Phase 1: the unloaded actuator.
    pub actuator: Option<ActuatorPhase>,
    /// Phase 2: stiffness and damping in the rigid band.
    pub chain: Option<ChainPhase>,
    /// Phase 2b: full-band stiffness and damping (driving-point impedance fit at multisine lines).
    pub fullband: Option<FullbandPhase>,
}

/// `[identification.fullband]`: a multisine designed around the chain's resonances
/// (from a first guess), and a fit of the driving-point impedance at its lines (k, B and
/// one scale of the model's inertias). Its values are reported beside phase 2's (method
/// `fullband`); the estimators use phase 2's where it identified them, the full-band
/// values where it did not, and the full-band values throughout with
/// `use_for_estimators = true`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FullbandPhase {
    /// Multisine period `T`, s (line spacing `2π/T`; a whole number of samples). Default
    /// [`crate::defaults::FULLBAND_PERIOD_S`].
    pub period_s: Option<f64>,
    /// Whole periods fitted after the settling window (>= 1; two or more weight the lines by
    /// their spread). Default [`crate::defaults::FULLBAND_PERIODS`].
    pub periods: Option<usize>,
    /// Settling window before the first fitted period, s. Default one period.
    pub settle_s: Option<f64>,
    /// Peak current of the multisine, A. Default [`crate::defaults::FULLBAND_PEAK_CURRENT_A`].
    pub peak_current_a: Option<f64>,
    /// Relative half-width of the band of lines around each expected resonance. Default
    /// [`crate::defaults::FULLBAND_RESONANCE_SPAN`].
    pub resonance_span: Option<f64>,
    /// Lines through each expected resonance. Default
    /// [`crate::defaults::FULLBAND_LINES_PER_RESONANCE`].
    pub lines_per_resonance: Option<usize>,
    /// First guess of k and B (it places the resonance lines): `"chain"` (default: phase
    /// 2's k, and B for a 1 % damping ratio at the first mode, since phase 2's B is barely
    /// observable) or `{ stiffness_nm_per_rad, damping_nms_per_rad }`.
    pub guess: Option<FullbandGuess>,
    /// `"uniform"` (default: one scale for every k and one for every B) or `"per_link"`.
    pub parameterization: Option<ParameterizationChoice>,
    /// `true`: the estimators of the main run (flexible motion observer, external torque,
    /// Kalman) use the full-band k and B instead of phase 2's. Default `false`.
    pub use_for_estimators: Option<bool>,
}

/// First guess of the full-band fit.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum FullbandGuess {
    /// `"chain"`: phase 2's values.
    Word(ChainWord),
    /// Explicit uniform values.
    Values {
        /// k, N·m/rad.
        stiffness_nm_per_rad: f64,
        /// B, N·m·s/rad.
        damping_nms_per_rad: f64,
    },
}

/// The word `chain`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ChainWord {
    /// `"chain"`.
    Chain,
}

/// Uniform or per-link full-band values.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ParameterizationChoice {
    /// One scale for all k, one for all B.
    Uniform,
    /// `k_i`, `B_i` per link.
    PerLink,
}

/// `[identification.actuator]`: excite the unloaded actuator, or give known values.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorPhase {
    /// Record length, s.
    pub duration_s: Option<f64>,
    /// Samples discarded at the start (filter settling), s. Default [`crate::defaults::ACTUATOR_SETTLE_S`].
    pub settle_s: Option<f64>,
    /// Current input of the unloaded actuator.
    pub input: Option<SignalSpec>,
    /// Scale anchor: `"nominal"` (default), `"truth"` (the simulator's true mean k_t),
    /// or a table `{ torque_constant_nm_per_a = .. }` / `{ inertia_kgm2 = .. }`.
    pub anchor: Option<AnchorSpec>,
    /// Skip the phase: `"truth"` uses the simulator's true actuator disturbance
    /// model (an oracle); `"none"` assumes the nominal model is exact.
    pub known: Option<KnownActuator>,
}

/// Scale anchor.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum AnchorSpec {
    /// `"nominal"` or `"truth"`.
    Word(AnchorWord),
    /// An explicit value.
    Value(AnchorValue),
}

/// Anchor words.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AnchorWord {
    /// The nominal torque constant.
    Nominal,
    /// The simulator's true mean torque constant (an oracle, for tests).
    Truth,
}

/// An explicit anchor value.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnchorValue {
    /// Known mean torque constant, N·m/A.
    pub torque_constant_nm_per_a: Option<f64>,
    /// Known rotor inertia, kg·m².
    pub inertia_kgm2: Option<f64>,
}

/// Known actuator in place of phase 1.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KnownActuator {
    /// The nominal model is taken as exact (no correction).
    None,
    /// The simulator's true parameters (oracle).
    Truth,
}

/// `[identification.chain]`: rigid-band excitation, or known `k`, `B`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainPhase {
    /// Record length, s.
    pub duration_s: Option<f64>,
    /// Samples discarded at the start, s. Default [`crate::defaults::CHAIN_SETTLE_S`].
    pub settle_s: Option<f64>,
    /// Rigid-band current input (should carry no energy at the resonances).
    pub input: Option<SignalSpec>,
    /// Which `k`, `B` the chain observers use: `"corrected"` (default) or `"paper"`.
    pub use_mode: Option<ModeChoice>,
    /// `"time_domain"` (default: the paper's double integration, eq. 26-30) or
    /// `"phasor"` (fit at the excitation lines: drift-free, for noisy sensors).
    pub fit: Option<ChainFit>,
    /// Excitation lines for the phasor fit, rad/s. Default: the sine
    /// frequencies of `input` (sines, sums of sines, multisines, through shaping).
    pub lines_rad_per_s: Option<Vec<f64>>,
    /// Known values instead of the experiment: `"prior"` (the model's), `"truth"` (an
    /// oracle) or `{ stiffness_nm_per_rad, damping_nms_per_rad }`. Absent section: `"prior"`.
    pub known: Option<KnownChain>,
}

/// How the rigid-band fit integrates.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ChainFit {
    /// Trapezoidal double integration in the time domain (paper eq. 26). Default.
    #[default]
    TimeDomain,
    /// Phasors at the excitation lines.
    Phasor,
}

/// Paper or corrected stiffness identification.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ModeChoice {
    /// The printed eq. 27-30.
    Paper,
    /// With the centroid compliance factor. Default.
    #[default]
    Corrected,
}

/// Known chain parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum KnownChain {
    /// `"truth"`: the simulator's true values (an oracle); `"prior"`: the model's priors.
    Word(KnownChainWord),
    /// Explicit uniform values.
    Values {
        /// k, N·m/rad.
        stiffness_nm_per_rad: f64,
        /// B, N·m·s/rad.
        damping_nms_per_rad: f64,
    },
}

/// The words of [`KnownChain`].
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KnownChainWord {
    /// The simulator's values (an oracle).
    Truth,
    /// `model.chain.stiffness_nm_per_rad` and `damping_nms_per_rad`.
    Prior,
}

/// `[run]`: the main experiment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Length, s.
    pub duration_s: f64,
    /// Metrics ignore samples before this time, s. Default 1.
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    /// Current command, A.
    pub input: SignalSpec,
    /// External torques.
    #[serde(default)]
    pub external_torques: Vec<ExternalTorqueSpec>,
    /// `[run.contact]`: a lever on the last mass striking a fixed, compliant obstacle.
    /// Default: none.
    pub contact: Option<LeverContactSpec>,
}

/// `[run.contact]`: a lever on the last mass that strikes a fixed, compliant obstacle.
///
/// With `engine = "rapier"` it is a rapier contact between two boxes (the truth external
/// torque comes from rapier's contact impulses); with `engine = "exact"` it is the
/// equivalent penalty stop on the last mass: stiffness `J_n (2πf)²`, and the damping whose
/// free bounce has restitution `e` (`e = 0`: critical). The same table runs on both.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeverContactSpec {
    /// Lever length (tip radius), m (> 0). Default 0.1. Geometry only (rapier engine).
    #[serde(default = "default_lever_length")]
    pub lever_length_m: f64,
    /// Lever thickness, m (> 0, < `lever_length_m`). Default 0.01. Geometry only (rapier engine).
    #[serde(default = "default_lever_width")]
    pub lever_width_m: f64,
    /// Last-mass angle at which the lever touches the obstacle, rad (|angle| < π). Default 0.2.
    #[serde(default = "default_lever_angle")]
    pub angle_rad: f64,
    /// `"positive"` (default: struck while the angle increases past `angle_rad`) or `"negative"`.
    #[serde(default)]
    pub side: ContactSide,
    /// Contact softness natural frequency, Hz (> 0). Default 100.
    #[serde(default = "default_contact_frequency")]
    pub natural_frequency_hz: f64,
    /// Contact softness damping ratio (≥ 0). Default 1. Used by the rapier engine only (the
    /// exact engine's penalty damping follows from `restitution`).
    #[serde(default = "default_contact_damping_ratio")]
    pub damping_ratio: f64,
    /// Restitution coefficient, in [0, 1]. Default 0.
    #[serde(default)]
    pub restitution: f64,
}

fn default_lever_length() -> f64 {
    0.1
}
fn default_lever_width() -> f64 {
    0.01
}
fn default_lever_angle() -> f64 {
    0.2
}
fn default_contact_frequency() -> f64 {
    100.0
}
fn default_contact_damping_ratio() -> f64 {
    1.0
}

fn default_settle() -> f64 {
    1.0
}

/// One external torque on a mass.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalTorqueSpec {
    /// Mass index, 1..=n.
    pub mass: usize,
    /// A signal (N·m) ...
    pub signal: Option<SignalSpec>,
    /// ... or a penalty contact stop.
    pub contact: Option<ContactSpec>,
}

/// A penalty spring-damper stop.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Stop angle, rad.
    pub angle_rad: f64,
    /// Contact stiffness, N·m/rad.
    pub stiffness_nm_per_rad: f64,
    /// Contact damping, N·m·s/rad. Default 0.
    #[serde(default)]
    pub damping_nms_per_rad: f64,
    /// `"positive"` (default: contact while angle > stop) or `"negative"`.
    #[serde(default)]
    pub side: ContactSide,
}

/// Which side of the stop is inside the obstacle.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ContactSide {
    /// Contact while the angle exceeds the stop.
    #[default]
    Positive,
    /// Contact while the angle is below the stop.
    Negative,
}
