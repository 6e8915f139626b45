//! Kalman external-torque estimator (docs/DESIGN.md §3 "Beyond the paper"), streaming.
//!
//! The plant is linear in the chain (known inertias, identified `k_i`, `B_i`),
//! so the whole drive is one linear state-space model with the external torque
//! appended as a state:
//!
//! ```text
//! x = [θ_m, θ_1..θ_n, θ̇_m, θ̇_1..θ̇_n, τ_ext (, τ̇_ext)]
//! J_m θ̈_m = u - B_m θ̇_m - τ_1,           u = k_to i - τ̂_par,nl
//! J_i θ̈_i = τ_i - τ_{i+1} (- k_g,i θ_i - c_g,i θ̇_i) (+ τ_ext on the loaded mass)
//! y = C x + v,                            v: encoder quantization (+ a floor), transducer noise
//! ```
//!
//! # Sensors ([`KalmanConfig::encoder_dof`], [`KalmanConfig::extra_sensors`])
//!
//! Row 0 of `C` is the main encoder, on the motor by default or on any mass (the
//! ripple and cogging are then evaluated at the filter's own motor angle). Every
//! extra sensor adds a row, with its own variance on the diagonal of `R`: an encoder
//! on any body (`θ_i`, rad), or a link torque transducer (`τ_l = k_l Δθ + B_l Δθ̇`,
//! N·m, through the identified `k_l`, `B_l`). [`KalmanEstimator::step_with`],
//! [`KalmanEstimator::filter_with`] and [`KalmanEstimator::smooth_with`] take their
//! readings; the gains, the Riccati equation and the smoother are the vector
//! measurement's. The ground terms ([`KalmanConfig::ground_stiffness`],
//! [`KalmanConfig::ground_damping`]) are known: the filter does not fit them.
//!
//! `J_m = J_mo + ΔJ` and `B_m` come from the [`ActuatorReport`] (the rotor
//! inertia and viscous friction are linear, so they are part of the model); the
//! remaining identified terms (torque-constant error, Coulomb friction, ripple,
//! cogging, offset) are evaluated by [`ActuatorReport::parameter_variation`] on
//! the measured current, the filter's own motor-velocity estimate and the
//! mid-sample angle `θ_k + θ̂̇ dt/2` (the current is held over the sample while
//! the rotor turns: the midpoint rule for the ripple's mean over the hold; `θ_k`
//! with the encoder's floor offset `q/2` added back, as for the measurement), and
//! subtracted from `k_to i` to give the motor torque `u`. No signal is
//! differentiated.
//!
//! # External-torque model ([`TorqueModel`])
//!
//! - [`TorqueModel::RandomWalk`]: `τ̇_ext = w`. Tracks steps and slow torques;
//!   its error for a sine grows like `ω/ω_b` (first order in frequency).
//! - [`TorqueModel::Harmonic`]: `τ̈_ext = -ω_0² τ_ext + w` (two states). With
//!   `ω_0` at a known forcing frequency it tracks that sine with no lag; with
//!   `ω_0 = 0` it is the constant-rate (integrated random walk) model, whose
//!   error for a sine grows like `(ω/ω_b)²`: the better default for smooth
//!   torques of unknown frequency.
//! - [`TorqueModel::Harmonics`]: a bank of such lines (two states each), `τ_ext`
//!   their sum: several sines at once, a line at 0 adding a constant-rate term.
//! - [`KalmanEstimator::filter_detecting_frequency`]: for a whole record with a
//!   periodic torque of unknown frequency, a constant-rate pass, then the
//!   harmonic model at the [`dominant_frequency`] of its estimate.
//!
//! Only the sum of the external torques is observable from the motor; the
//! model puts it on one mass ([`KalmanConfig::external_mass`], default the last).
//!
//! # Tuning, in physical terms ([`KalmanTuning`])
//!
//! Process noise is specified as white noise held over each sample (the
//! convention of a sampled drive): a quantity with an "RMS rate" `ρ` changes by
//! `ρ·dt` RMS per sample, which is a continuous spectral density `ρ² dt`.
//! - `torque_rate` (random walk, N·m/s) or `torque_acceleration` (harmonic,
//!   N·m/s²): how fast the external torque may change; larger is faster and noisier;
//! - `current_noise_std` (A): current-sensor noise, a torque noise `k_to σ_i` on the motor;
//! - `model_torque_std` (N·m): an unmodelled torque on every mass (model error floor);
//! - the measurement variance is `q²/12 + σ_floor²` for an encoder step `q = 2π/CPR`;
//!   floor quantization (an incremental encoder counts whole steps) also has a
//!   mean of `-q/2`, which is added back.
//!
//! # Discretization and gains
//!
//! The current (and the external torque of a sampled simulation) is held over
//! `[t_k, t_{k+1})` ([`crate::sample`]), so the model is discretized exactly by
//! the matrix exponential with a zero-order hold on `u`; the process noise by
//! Van Loan's method over a substep with `‖A h‖₁ ≤ 1/2`, doubled up to the sample
//! period (exact for a mode however fast and damped: a 1e-6 kg·m² mass on 0.16
//! N·m·s/rad at 1 ms, whose whole-step Van Loan exponential holds `e^{160}`, once
//! gave an indefinite `Q_d` and a diverged filter). [`GainMode::SteadyState`] solves the discrete algebraic
//! Riccati equation once (structured doubling, quadratic convergence; a
//! [`KalmanError::RiccatiNotConverged`] if it does not converge) and the
//! filter is then a fixed gain: `O(N(N + m))` per sample for `N = 2n + 3` states and
//! `m` measurement rows, or `O(N(b + m))` when `Φ` is nearly banded (a long chain at a
//! short sample period: its entries below `2^-60` of their row's largest are dropped
//! when that leaves at most a quarter of them, `b` entries a row, about 17 at 60
//! masses and 10 kHz; within rounding of the dense product, module tests). The
//! Riccati equation itself costs `O(N³)` per doubling step, once.
//! [`GainMode::TimeVarying`] propagates the covariance from
//! [`KalmanTuning`]'s initial uncertainty (`O(N³)` per sample): for short
//! records, where the start-up transient matters.
//!
//! # Tuning from the data, smoothing, uncertainty
//!
//! [`crate::kalman_tuning::tune_by_likelihood`] chooses the torque model, its
//! intensity and `model_torque_std` by the innovation likelihood of a record
//! (no truth). [`KalmanEstimator::smooth`] is the fixed-interval (RTS)
//! smoother of a whole record, offline, with no lag. Every estimate carries
//! the σ the filter (or smoother) believes for the external torque and for
//! each deflection; [`KalmanTuning::torque_scale_uncertainty`] adds the
//! anchor's tolerance to the torque's, which no measurement can reveal.
//!
//! # Timing
//!
//! The estimate returned for sample `k` refers to `t_k` (no latency): it is
//! the filtered state `x̂_{k|k}`. The filter assumes the drive at rest at the
//! first sample's angle, with no external torque.

use nalgebra::{DMatrix, DVector};
use nalgebra_sparse::CsrMatrix;
use nalgebra_sparse::ops::Op;
use nalgebra_sparse::ops::serial::spmm_csr_dense;

use crate::actuator_identification::{ActuatorReport, Regressor};
use crate::error::EstimatorError;
use crate::flexible_motion_observer::ChainParameters;
use crate::sample::{AlignedSample, MeasuredSample};

/// What can go wrong building a Kalman estimator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KalmanError {
    /// Bad configuration (parameter out of its domain, inconsistent chain).
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    /// The discrete algebraic Riccati equation did not converge (the model is
    /// not detectable from the encoder, or the noise does not reach every unstable mode).
    #[error(
        "steady-state Riccati equation did not converge after {iterations} doubling steps (relative residual {residual:.3e}); add process noise (a larger model torque σ) or use the time-varying gain"
    )]
    RiccatiNotConverged {
        /// Doubling steps taken.
        iterations: usize,
        /// Relative residual of the Riccati equation at the last step.
        residual: f64,
    },
}

/// How the external torque evolves in the model (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TorqueModel {
    /// `τ̇_ext = w`; `torque_rate` is the RMS rate of `w`, N·m/s (> 0).
    RandomWalk {
        /// Expected torque rate, N·m/s RMS.
        torque_rate: f64,
    },
    /// `τ̈_ext = -ω_0² τ_ext + w`; `frequency = ω_0` (rad/s, ≥ 0; 0 = constant-rate
    /// model), `torque_acceleration` the RMS of `w`, N·m/s² (> 0).
    Harmonic {
        /// `ω_0`, rad/s.
        frequency: f64,
        /// Expected torque acceleration, N·m/s² RMS.
        torque_acceleration: f64,
    },
    /// A bank of undamped harmonics: `τ_ext = Σ_j τ_j`, `τ̈_j = -ω_j² τ_j + w_j`
    /// (two states per line), every `w_j` with the RMS `torque_acceleration`. A line
    /// at `ω_j = 0` is a constant-rate term (a slow drift beside the lines).
    Harmonics {
        /// `ω_j`, rad/s (≥ 0); the first `lines` are used.
        frequencies: [f64; MAX_HARMONIC_LINES],
        /// Number of lines (1 to [`MAX_HARMONIC_LINES`]).
        lines: usize,
        /// Expected torque acceleration of each line, N·m/s² RMS.
        torque_acceleration: f64,
    },
}

/// Most lines of a [`TorqueModel::Harmonics`] bank.
pub const MAX_HARMONIC_LINES: usize = 4;

impl TorqueModel {
    /// Number of torque states (1, 2, or 2 per line of a bank).
    pub fn states(&self) -> usize {
        match self {
            Self::RandomWalk { .. } => 1,
            Self::Harmonic { .. } => 2,
            Self::Harmonics { lines, .. } => 2 * lines,
        }
    }

    /// Number of torque components summed into `τ_ext` (1, or a bank's lines).
    pub fn lines(&self) -> usize {
        match self {
            Self::RandomWalk { .. } | Self::Harmonic { .. } => 1,
            Self::Harmonics { lines, .. } => *lines,
        }
    }

    /// The intensity: `torque_rate` (N·m/s) or `torque_acceleration` (N·m/s²).
    pub fn intensity(&self) -> f64 {
        match *self {
            Self::RandomWalk { torque_rate } => torque_rate,
            Self::Harmonic {
                torque_acceleration,
                ..
            }
            | Self::Harmonics {
                torque_acceleration,
                ..
            } => torque_acceleration,
        }
    }

    /// The same model with its intensity set to `intensity`.
    pub fn with_intensity(mut self, intensity: f64) -> Self {
        match &mut self {
            Self::RandomWalk { torque_rate } => *torque_rate = intensity,
            Self::Harmonic {
                torque_acceleration,
                ..
            }
            | Self::Harmonics {
                torque_acceleration,
                ..
            } => *torque_acceleration = intensity,
        }
        self
    }
}

impl Default for TorqueModel {
    /// The constant-rate model (`Harmonic` at `ω_0 = 0`) with `torque_acceleration = 1` N·m/s²
    /// (the RMS second derivative of a 0.04 N·m sine at 5 rad/s; chosen on the
    /// `lab` preset with the Table I chain, see `tests/beyond_kalman.rs`).
    fn default() -> Self {
        Self::Harmonic {
            frequency: 0.0,
            torque_acceleration: DEFAULT_TORQUE_ACCELERATION,
        }
    }
}

/// The default model's torque acceleration, N·m/s² RMS ([`TorqueModel::default`]).
pub const DEFAULT_TORQUE_ACCELERATION: f64 = 1.0;

/// The encoder as a measurement (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderNoise {
    /// Counts per mechanical revolution; `None` = no quantization. Default `Some(65536)` (16 bit).
    pub counts_per_rev: Option<u64>,
    /// True when the reading is `floor(θ/q)·q` (default: an incremental encoder), false for rounding.
    pub floor_quantization: bool,
    /// Extra white measurement noise, rad RMS (≥ 0; a floor that keeps `R > 0`). Default 1e-7.
    pub floor_std: f64,
}

impl Default for EncoderNoise {
    fn default() -> Self {
        Self {
            counts_per_rev: Some(65536),
            floor_quantization: true,
            floor_std: 1e-7,
        }
    }
}

impl EncoderNoise {
    /// Quantization step `2π/CPR`, rad (0 without quantization).
    pub fn step(&self) -> f64 {
        self.counts_per_rev
            .map_or(0.0, |c| std::f64::consts::TAU / c as f64)
    }

    /// Measurement variance `q²/12 + floor²`, rad².
    pub fn variance(&self) -> f64 {
        let q = self.step();
        q * q / 12.0 + self.floor_std * self.floor_std
    }

    /// Mean correction added to a reading, rad (`q/2` for floor quantization).
    pub fn offset(&self) -> f64 {
        if self.floor_quantization {
            0.5 * self.step()
        } else {
            0.0
        }
    }
}

/// Noise and uncertainty, in physical units (module docs). `Default` gives the documented defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanTuning {
    /// External-torque model. Default [`TorqueModel::default`] (constant-rate, 1 N·m/s²).
    pub torque_model: TorqueModel,
    /// Encoder measurement model. Default 16 bit, floor quantization, floor 1e-7 rad.
    pub encoder: EncoderNoise,
    /// Current-sensor noise, A RMS (≥ 0). Default 5e-3.
    pub current_noise_std: f64,
    /// Unmodelled torque on every mass (and the motor), N·m RMS per sample (≥ 0). Default 1e-5.
    pub model_torque_std: f64,
    /// Initial uncertainty of the external torque, N·m (> 0; time-varying gain only). Default 0.1.
    pub initial_torque_std: f64,
    /// Initial uncertainty of every angle except the motor's, rad (> 0; time-varying only). Default 1e-2.
    pub initial_angle_std: f64,
    /// Initial uncertainty of every velocity, rad/s (> 0; time-varying only). Default 1e-2.
    pub initial_velocity_std: f64,
    /// Relative uncertainty of the torque scale (≥ 0; default 0): the anchor of the
    /// actuator fit (a datasheet torque constant's tolerance, or a known inertia's).
    /// Every torque the filter estimates is in the anchor's scale, which no
    /// measurement reveals, so it is added to the reported σ of `τ̂_ext` as
    /// `scale·|τ̂_ext|` (in quadrature); it changes no estimate.
    pub torque_scale_uncertainty: f64,
}

impl Default for KalmanTuning {
    fn default() -> Self {
        Self {
            torque_model: TorqueModel::default(),
            encoder: EncoderNoise::default(),
            current_noise_std: 5e-3,
            model_torque_std: 1e-5,
            initial_torque_std: 0.1,
            initial_angle_std: 1e-2,
            initial_velocity_std: 1e-2,
            torque_scale_uncertainty: 0.0,
        }
    }
}

/// Which gain the filter uses (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GainMode {
    /// Fixed gain from the discrete algebraic Riccati equation, solved once. Default.
    #[default]
    SteadyState,
    /// Covariance propagated every sample from the initial uncertainty.
    TimeVarying,
}

/// Everything the Kalman estimator needs besides the actuator report.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanConfig {
    /// Control sample period `dt`, s (> 0).
    pub sample_period: f64,
    /// The chain: known inertias, identified (or known) `k_i`, `B_i`.
    pub chain: ChainParameters,
    /// The mass the external torque acts on, 1-based; `None` (default): the last.
    pub external_mass: Option<usize>,
    /// Noise and uncertainty.
    pub tuning: KalmanTuning,
    /// Steady-state or time-varying gain.
    pub gain: GainMode,
    /// The body the main encoder ([`MeasuredSample::angle`]) sits on: 0 (default) the
    /// motor, `i` mass `i`. Its noise is [`KalmanTuning::encoder`].
    pub encoder_dof: usize,
    /// The main encoder's reading per unit of the model's angle (default 1; `1/G` for an
    /// encoder behind a gear of total ratio `G` on a chain referred to the motor).
    pub encoder_scale: f64,
    /// Further sensors fused with the main encoder, one measurement row each, their
    /// readings given to [`KalmanEstimator::step_with`] in this order. Default: none.
    pub extra_sensors: Vec<FusedSensor>,
    /// Stiffness of each mass to the fixed frame, N·m/rad (≥ 0): a torque
    /// `-k_g,i θ_i` on mass `i`. Empty (default): none; else one per mass.
    pub ground_stiffness: Vec<f64>,
    /// Viscous damping of each mass to the fixed frame, N·m·s/rad (≥ 0): `-c_g,i θ̇_i`.
    /// Empty (default): none; else one per mass.
    pub ground_damping: Vec<f64>,
}

impl KalmanConfig {
    /// Default tuning, steady-state gain, torque on the last mass, the motor encoder alone.
    pub fn new(chain: ChainParameters, sample_period: f64) -> Self {
        Self {
            sample_period,
            chain,
            external_mass: None,
            tuning: KalmanTuning::default(),
            gain: GainMode::SteadyState,
            encoder_dof: 0,
            encoder_scale: 1.0,
            extra_sensors: Vec::new(),
            ground_stiffness: Vec::new(),
            ground_damping: Vec::new(),
        }
    }
}

/// A sensor the Kalman filter fuses besides the main encoder (one measurement row).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FusedSensor {
    /// An encoder on body `dof` (0 = the motor, `i` = mass `i`) reading `scale·θ_dof`, rad.
    Encoder {
        /// The body, 0..=n.
        dof: usize,
        /// Its quantization and noise floor, in the reading's units (a floor-quantized
        /// reading gets `q/2` added back).
        noise: EncoderNoise,
        /// The reading per unit of the model's angle (1; `1/G` for an encoder behind a
        /// gear of total ratio `G` when the chain is referred to the motor).
        scale: f64,
    },
    /// A torque transducer on link `link` (1-based; link `l` joins body `l-1` and `l`)
    /// reading `scale·τ_l`, `τ_l = k_l (θ_{l-1} - θ_l) + B_l (θ̇_{l-1} - θ̇_l)`, N·m.
    LinkTorque {
        /// The link, 1..=n.
        link: usize,
        /// White reading noise, N·m RMS (> 0; its quantization included).
        noise_std: f64,
        /// The reading per unit of the model's link torque (1; `G` for a link behind a
        /// gear of total ratio `G` when the chain is referred to the motor).
        scale: f64,
    },
}

impl FusedSensor {
    /// Its measurement variance (rad² or N·m²).
    pub fn variance(&self) -> f64 {
        match self {
            Self::Encoder { noise, .. } => noise.variance(),
            Self::LinkTorque { noise_std, .. } => noise_std * noise_std,
        }
    }

    /// The mean correction added to its reading (rad or N·m).
    pub fn offset(&self) -> f64 {
        match self {
            Self::Encoder { noise, .. } => noise.offset(),
            Self::LinkTorque { .. } => 0.0,
        }
    }
}

/// The discrete model the filter runs: `x_{k+1} = Φ x_k + Γ u_k + w_k`, `y_k = C x_k + v_k`
/// (row 0 the main encoder, one row per extra sensor).
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteModel {
    /// Number of masses `n`.
    pub masses: usize,
    /// State transition `Φ` (N×N).
    pub transition: DMatrix<f64>,
    /// Input vector `Γ` (N) for the motor torque `u`, N·m (zero-order hold).
    pub input: DVector<f64>,
    /// Process-noise covariance `Q_d` (N×N).
    pub process_noise: DMatrix<f64>,
    /// Measurement variance of the main encoder, rad² (`R[0]`).
    pub measurement_variance: f64,
    /// Measurement matrix `C` (m×N): row 0 the main encoder, then the extra sensors.
    pub measurement: DMatrix<f64>,
    /// Diagonal of the measurement covariance `R` (m): rad² for encoders, N·m² for transducers.
    pub measurement_noise: DVector<f64>,
    /// Index of the (first) external-torque state.
    pub torque_index: usize,
    /// Number of torque components: `τ_ext = Σ_j x[torque_index + 2j]`, `j < torque_lines`
    /// (1 but for a [`TorqueModel::Harmonics`] bank).
    pub torque_lines: usize,
    /// Rotor inertia used, kg·m².
    pub rotor_inertia: f64,
    /// Viscous motor friction used, N·m·s/rad.
    pub motor_viscous: f64,
}

impl DiscreteModel {
    /// Number of states `N`.
    pub fn states(&self) -> usize {
        self.input.len()
    }

    /// The state indices summed into `τ_ext`.
    pub fn torque_states(&self) -> impl Iterator<Item = usize> + use<> {
        let t0 = self.torque_index;
        (0..self.torque_lines).map(move |j| t0 + 2 * j)
    }

    /// `τ_ext` of the state `x`, N·m.
    pub fn torque(&self, x: &DVector<f64>) -> f64 {
        self.torque_states().map(|i| x[i]).sum()
    }

    /// The variance of `τ_ext` under the covariance `p`, N·m².
    pub fn torque_variance(&self, p: &DMatrix<f64>) -> f64 {
        self.torque_states()
            .map(|i| self.torque_states().map(|j| p[(i, j)]).sum::<f64>())
            .sum()
    }
}

/// One Kalman output: the filtered state at `t_k` (no latency). Vectors: index `i-1` for mass `i`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KalmanEstimate {
    /// `θ̂_m`, rad.
    pub motor_angle: f64,
    /// `θ̂̇_m`, rad/s.
    pub motor_velocity: f64,
    /// `θ̂_1..θ̂_n`, rad.
    pub angles: Vec<f64>,
    /// `θ̂̇_1..θ̂̇_n`, rad/s.
    pub velocities: Vec<f64>,
    /// `τ̂_ext`, N·m.
    pub external_torque: f64,
    /// Standard deviation of `τ̂_ext` the filter believes, N·m.
    pub external_torque_std: f64,
    /// Standard deviation of each mass's deflection from the motor `θ̂_m - θ̂_i`
    /// the filter believes, rad (index `i-1` for mass `i`).
    pub deflection_std: Vec<f64>,
    /// Innovation `y - ŷ` of this sample, rad.
    pub innovation: f64,
    /// Motor torque `u = k_to i - τ̂_par,nl` applied over the coming sample, N·m.
    pub motor_torque: f64,
}

/// The Kalman external-torque estimator (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanEstimator {
    config: KalmanConfig,
    model: DiscreteModel,
    report: ActuatorReport,
    torque_constant: f64,
    offset: f64,
    /// Mean corrections added to the readings (`q/2` of floor-quantized encoders).
    offsets: DVector<f64>,
    steady_gain: DMatrix<f64>,
    steady_covariance: DMatrix<f64>,
    gain: DMatrix<f64>,
    x: DVector<f64>,
    x_next: DVector<f64>,
    p: DMatrix<f64>,
    p_tmp: DMatrix<f64>,
    /// The innovations `y - C x̂` of the last sample.
    nu: DVector<f64>,
    transition_t: DMatrix<f64>,
    /// `Φ` without its negligible entries, when that leaves it sparse
    /// ([`sparse_transition`]): the prediction `Φ x̂` in O(n) instead of O(n²).
    transition_sparse: Option<CsrMatrix<f64>>,
    p0: DMatrix<f64>,
    steady_deflection_std: Vec<f64>,
    steady_torque_variance: f64,
    started: bool,
    estimate: KalmanEstimate,
}

/// An entry of `Φ` at most this fraction of its row's largest is dropped by
/// [`sparse_transition`]: its share of `Φ x̂` lies far below the rounding of the sum
/// (the states of a row differ by far less than `2^50` in magnitude).
const TRANSITION_DROP: f64 = 1.0 / (1u64 << 60) as f64;

/// `Φ` as a sparse matrix without the entries below [`TRANSITION_DROP`] of their row's
/// largest, when at most a quarter of the entries are left; `None` (dense) otherwise,
/// and for a `Φ` with an entry that is not finite.
/// The transition of a long chain at a short sample period is nearly banded: mass `i`
/// feels mass `j` over one sample through `(ω dt)^{2|i-j|}/(2|i-j|)!`, which falls
/// below `2^-60` within a few masses at `ω dt ≈ 0.01` (10 kHz, `ω` ≈ 100 rad/s).
fn sparse_transition(phi: &DMatrix<f64>) -> Option<CsrMatrix<f64>> {
    let (rows, cols) = phi.shape();
    let mut offsets = Vec::with_capacity(rows + 1);
    let (mut indices, mut values) = (Vec::new(), Vec::new());
    offsets.push(0);
    for i in 0..rows {
        let row = phi.row(i);
        if row.iter().any(|v| !v.is_finite()) {
            return None; // the dense product carries it into the estimate, as it should
        }
        let largest = row.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (j, &v) in row.iter().enumerate() {
            if v != 0.0 && v.abs() > TRANSITION_DROP * largest {
                indices.push(j);
                values.push(v);
            }
        }
        offsets.push(indices.len());
        if 4 * indices.len() > rows * cols {
            return None;
        }
    }
    CsrMatrix::try_from_csr_data(rows, cols, offsets, indices, values).ok()
}

fn invalid(name: &'static str, value: f64, requirement: &'static str) -> EstimatorError {
    EstimatorError::InvalidParameter {
        name,
        value,
        requirement,
    }
}

fn check(name: &'static str, v: f64, positive: bool) -> Result<(), EstimatorError> {
    let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(invalid(
            name,
            v,
            if positive {
                "finite and > 0"
            } else {
                "finite and >= 0"
            },
        ))
    }
}

fn validate_chain(c: &ChainParameters) -> Result<(), EstimatorError> {
    let n = c.len();
    if n == 0 {
        return Err(EstimatorError::InvalidChain(
            "the Kalman estimator needs at least one mass".into(),
        ));
    }
    if c.stiffness.len() != n || c.damping.len() != n {
        return Err(EstimatorError::InvalidChain(format!(
            "{n} masses need {n} stiffness and damping values, got {} and {}",
            c.stiffness.len(),
            c.damping.len()
        )));
    }
    for i in 0..n {
        let (j, k, b) = (c.inertias[i], c.stiffness[i], c.damping[i]);
        if !(j.is_finite() && j > 0.0 && k.is_finite() && k > 0.0 && b.is_finite() && b >= 0.0) {
            return Err(EstimatorError::InvalidChain(format!(
                "mass/link {}: J = {j}, k = {k}, B = {b} (need J > 0, k > 0, B >= 0)",
                i + 1
            )));
        }
    }
    Ok(())
}

/// Continuous model: `A`, input vector `b`, diagonal of the white-noise PSD `Q_c`, torque-state index.
type ContinuousModel = (DMatrix<f64>, DVector<f64>, DVector<f64>, usize);

/// Continuous model `(A, b, diag-PSD Q_c)` of the augmented system.
fn continuous_model(
    config: &KalmanConfig,
    rotor_inertia: f64,
    motor_viscous: f64,
    torque_constant: f64,
) -> Result<ContinuousModel, EstimatorError> {
    let c = &config.chain;
    let n = c.len();
    let m = config.tuning.torque_model.states();
    let big_n = 2 * (n + 1) + m;
    let dt = config.sample_period;
    let ext = config.external_mass.unwrap_or(n);
    if ext == 0 || ext > n {
        return Err(invalid(
            "external-torque mass",
            ext as f64,
            "between 1 and the number of masses",
        ));
    }
    let mut inertia = vec![rotor_inertia];
    inertia.extend_from_slice(&c.inertias);
    let v0 = n + 1;
    let t0 = 2 * (n + 1);
    let mut a = DMatrix::<f64>::zeros(big_n, big_n);
    for i in 0..=n {
        a[(i, v0 + i)] = 1.0;
    }
    // Link l (1..=n) joins body l-1 and body l (body 0 = motor).
    for l in 1..=n {
        let (k, b) = (c.stiffness[l - 1], c.damping[l - 1]);
        for (body, sign) in [(l - 1, -1.0), (l, 1.0)] {
            let s = sign / inertia[body];
            // τ_l = k (θ_{l-1} - θ_l) + b (θ̇_{l-1} - θ̇_l) acts +τ_l on body l, -τ_l on body l-1.
            a[(v0 + body, l - 1)] += s * k;
            a[(v0 + body, l)] -= s * k;
            a[(v0 + body, v0 + l - 1)] += s * b;
            a[(v0 + body, v0 + l)] -= s * b;
        }
    }
    a[(v0, v0)] -= motor_viscous / rotor_inertia;
    for (terms, name, offset) in [
        (&config.ground_stiffness, "ground stiffness", 0),
        (&config.ground_damping, "ground damping", v0),
    ] {
        if terms.is_empty() {
            continue;
        }
        if terms.len() != n {
            return Err(EstimatorError::InvalidChain(format!(
                "{name}: {n} masses need {n} values (or none), got {}",
                terms.len()
            )));
        }
        for (i, &g) in terms.iter().enumerate() {
            check(name, g, false)?;
            a[(v0 + 1 + i, offset + 1 + i)] -= g / inertia[1 + i];
        }
    }
    let lines = config.tuning.torque_model.lines();
    for j in 0..lines {
        a[(v0 + ext, t0 + 2 * j)] = 1.0 / inertia[ext];
    }
    let mut qc = DVector::<f64>::zeros(big_n);
    let t = &config.tuning;
    let floor2 = t.model_torque_std * t.model_torque_std;
    let cur = torque_constant * t.current_noise_std;
    for body in 0..=n {
        let var = floor2 + if body == 0 { cur * cur } else { 0.0 };
        qc[v0 + body] = var * dt / (inertia[body] * inertia[body]);
    }
    match t.torque_model {
        TorqueModel::RandomWalk { torque_rate } => {
            check("torque rate", torque_rate, true)?;
            qc[t0] = torque_rate * torque_rate * dt;
        }
        TorqueModel::Harmonic {
            frequency,
            torque_acceleration,
        } => {
            check("harmonic frequency", frequency, false)?;
            check("torque acceleration", torque_acceleration, true)?;
            a[(t0, t0 + 1)] = 1.0;
            a[(t0 + 1, t0)] = -frequency * frequency;
            qc[t0 + 1] = torque_acceleration * torque_acceleration * dt;
        }
        TorqueModel::Harmonics {
            frequencies,
            lines,
            torque_acceleration,
        } => {
            if !(1..=MAX_HARMONIC_LINES).contains(&lines) {
                return Err(invalid(
                    "harmonic bank lines",
                    lines as f64,
                    "between 1 and MAX_HARMONIC_LINES (4)",
                ));
            }
            check("torque acceleration", torque_acceleration, true)?;
            for (j, &w) in frequencies[..lines].iter().enumerate() {
                check("harmonic bank frequency", w, false)?;
                let i = t0 + 2 * j;
                a[(i, i + 1)] = 1.0;
                a[(i + 1, i)] = -w * w;
                qc[i + 1] = torque_acceleration * torque_acceleration * dt;
            }
        }
    }
    let mut b = DVector::<f64>::zeros(big_n);
    b[v0] = 1.0 / rotor_inertia;
    Ok((a, b, qc, t0))
}

/// The measurement matrix `C` and the diagonal of `R`: row 0 the main encoder, then
/// every extra sensor.
fn measurement_model(
    config: &KalmanConfig,
) -> Result<(DMatrix<f64>, DVector<f64>), EstimatorError> {
    let c = &config.chain;
    let n = c.len();
    let big_n = 2 * (n + 1) + config.tuning.torque_model.states();
    let v0 = n + 1;
    let rows = 1 + config.extra_sensors.len();
    let mut cm = DMatrix::<f64>::zeros(rows, big_n);
    let mut r = DVector::<f64>::zeros(rows);
    if config.encoder_dof > n {
        return Err(invalid(
            "main encoder body",
            config.encoder_dof as f64,
            "0 (the motor) up to the number of masses",
        ));
    }
    check("main encoder scale", config.encoder_scale, true)?;
    cm[(0, config.encoder_dof)] = config.encoder_scale;
    r[0] = config.tuning.encoder.variance();
    for (j, sensor) in config.extra_sensors.iter().enumerate() {
        let row = 1 + j;
        match *sensor {
            FusedSensor::Encoder { dof, noise, scale } => {
                check("extra sensor scale", scale, true)?;
                if dof > n {
                    return Err(invalid(
                        "extra encoder body",
                        dof as f64,
                        "0 (the motor) up to the number of masses",
                    ));
                }
                check("extra encoder floor std", noise.floor_std, false)?;
                cm[(row, dof)] = scale;
            }
            FusedSensor::LinkTorque {
                link,
                noise_std,
                scale,
            } => {
                check("extra sensor scale", scale, true)?;
                if link == 0 || link > n {
                    return Err(invalid(
                        "torque transducer link",
                        link as f64,
                        "between 1 and the number of masses",
                    ));
                }
                check("torque transducer noise std", noise_std, true)?;
                let (k, b) = (scale * c.stiffness[link - 1], scale * c.damping[link - 1]);
                cm[(row, link - 1)] = k;
                cm[(row, link)] = -k;
                cm[(row, v0 + link - 1)] = b;
                cm[(row, v0 + link)] = -b;
            }
        }
        r[row] = sensor.variance();
        check("extra sensor variance", r[row], true)?;
    }
    Ok((cm, r))
}

/// The largest `max(‖A‖₁, ‖b‖₁)·dt` the filter discretizes ([`KalmanEstimator::new`]):
/// well inside what Van Loan's 60 halvings resolve (`0.5·2⁶⁰ ≈ 5.8e17`) and nalgebra's
/// `exp` survives (about 1e30).
pub const MAX_DISCRETIZED_NORM: f64 = 1e15;

/// Exact ZOH discretization (`Φ`, `Γ`) and the process noise `Q_d = ∫₀^dt e^{Aτ} Q_c
/// e^{Aᵀτ} dτ`: Van Loan's method over a substep `h = dt/2^k` short enough that
/// `‖A h‖₁ ≤ 1/2`, then doubled `k` times (`Q(2h) = Q(h) + Φ(h) Q(h) Φ(h)ᵀ`). Van Loan's
/// block exponential over the whole `dt` holds `e^{-A dt}`: for a fast damped mode
/// (pole `-1.6e5` rad/s at `dt = 1 ms`) that is `e^{160}`, and `Q_d` came out as the
/// difference of numbers 1e69 apart, indefinite, and the filter diverged.
fn discretize(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    qc: &DVector<f64>,
    dt: f64,
) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    m.view_mut((0, n), (n, 1)).copy_from(&(b * dt));
    let e = m.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, 1)).column(0).into_owned();
    // The substep: ‖A h‖₁ ≤ 1/2 (at most 60 halvings, h = dt/2^60: A is finite, checked by
    // the caller, and the plant's rates are bounded, so the cap is never reached).
    let norm1 = (0..n)
        .map(|j| a.column(j).iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        * dt;
    let mut halvings = 0u32;
    while halvings < 60 && norm1 / f64::powi(2.0, halvings as i32) > 0.5 {
        halvings += 1;
    }
    let h = dt / f64::powi(2.0, halvings as i32);
    // Van Loan over h: exp([[-A, Qc], [0, Aᵀ]] h) = [[·, Φ(h)⁻¹Q(h)], [0, Φ(h)ᵀ]].
    let mut v = DMatrix::<f64>::zeros(2 * n, 2 * n);
    v.view_mut((0, 0), (n, n)).copy_from(&(-a * h));
    for i in 0..n {
        v[(i, n + i)] = qc[i] * h;
    }
    v.view_mut((n, n), (n, n)).copy_from(&(a.transpose() * h));
    let ev = v.exp();
    let e12 = ev.view((0, n), (n, n)).into_owned();
    let mut phi_h = ev.view((n, n), (n, n)).transpose();
    let mut qd = &phi_h * e12;
    for _ in 0..halvings {
        qd = &qd + &phi_h * &qd * phi_h.transpose();
        phi_h = &phi_h * &phi_h;
    }
    qd = 0.5 * (&qd + qd.transpose());
    (phi, gamma, qd)
}

/// Solve the filter DARE `P = ΦPΦᵀ - ΦPCᵀ(CPCᵀ+R)⁻¹CPΦᵀ + Q` (a-priori
/// covariance, `R` diagonal) by the structured doubling algorithm.
fn solve_dare(
    phi: &DMatrix<f64>,
    q: &DMatrix<f64>,
    c: &DMatrix<f64>,
    r: &DVector<f64>,
) -> Result<DMatrix<f64>, KalmanError> {
    let n = phi.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    // Control-form DARE with A = Φᵀ, B = Cᵀ: G = Cᵀ R⁻¹ C.
    let mut ak = phi.transpose();
    let mut r_inv_c = c.clone();
    for (i, mut row) in r_inv_c.row_iter_mut().enumerate() {
        row /= r[i];
    }
    let mut gk = c.transpose() * r_inv_c;
    let mut hk = q.clone();
    let max_iter = 80;
    let mut residual = f64::INFINITY;
    for it in 0..max_iter {
        let w = &id + &gk * &hk;
        let lu = w.lu();
        let (Some(wa), Some(wg)) = (lu.solve(&ak), lu.solve(&gk)) else {
            return Err(KalmanError::RiccatiNotConverged {
                iterations: it,
                residual,
            });
        };
        let a_next = &ak * &wa;
        let g_next = &gk + &ak * &wg * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &wa;
        let change = (&h_next - &hk).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = 0.5 * (&g_next + g_next.transpose());
        hk = 0.5 * (&h_next + h_next.transpose());
        if !hk.iter().all(|x| x.is_finite()) {
            break;
        }
        if change < 1e-13 {
            // Check the Riccati residual itself.
            let Some(post) = posterior(&hk, c, r) else {
                break;
            };
            let rhs = phi * post * phi.transpose() + q;
            residual = (&rhs - &hk).norm() / hk.norm();
            if residual < 1e-8 {
                return Ok(hk);
            }
        }
    }
    Err(KalmanError::RiccatiNotConverged {
        iterations: max_iter,
        residual,
    })
}

/// The innovation covariance `S = CPCᵀ + R` of an a-priori covariance `p`.
fn innovation_covariance(p: &DMatrix<f64>, c: &DMatrix<f64>, r: &DVector<f64>) -> DMatrix<f64> {
    let mut s = c * p * c.transpose();
    for i in 0..r.len() {
        s[(i, i)] += r[i];
    }
    s
}

/// The gain `K = PCᵀS⁻¹` of an a-priori covariance (N×m); `None` when `S` is singular.
fn kalman_gain(p: &DMatrix<f64>, c: &DMatrix<f64>, r: &DVector<f64>) -> Option<DMatrix<f64>> {
    let s = innovation_covariance(p, c, r);
    let pct = p * c.transpose();
    // K Sᵀ = P Cᵀ, S symmetric: K = (S⁻¹ (PCᵀ)ᵀ)ᵀ.
    let kt = s.cholesky()?.solve(&pct.transpose());
    Some(kt.transpose())
}

/// `sqrt(var + (scale·τ)²)`: a torque's σ with the anchor's relative uncertainty.
#[inline]
fn with_scale(var: f64, torque: f64, scale: f64) -> f64 {
    (var.max(0.0) + (scale * torque).powi(2)).sqrt()
}

/// The a-posteriori covariance `P⁺ = P⁻ - K C P⁻` of an a-priori one; `None` when
/// the innovation covariance is singular.
fn posterior(prior: &DMatrix<f64>, c: &DMatrix<f64>, r: &DVector<f64>) -> Option<DMatrix<f64>> {
    let k = kalman_gain(prior, c, r)?;
    let mut p = prior - k * (c * prior);
    symmetrize(&mut p);
    Some(p)
}

/// `y ← α A x + β y`, bit for bit what nalgebra's `gemv` gives (column by column,
/// `(α a_ij) x_j + β y_i` for the first and `+ y_i` after it; `β = 0` ignores `y`),
/// without its call per column: for the filter's few rows and columns, those calls cost
/// more than the products.
fn gemv_small(y: &mut DVector<f64>, alpha: f64, a: &DMatrix<f64>, x: &DVector<f64>, beta: f64) {
    assert!(
        a.nrows() == y.len() && a.ncols() == x.len(),
        "gemv_small: dimensions mismatch"
    );
    let rows = a.nrows();
    if rows == 0 {
        return;
    }
    let y = y.as_mut_slice();
    if a.ncols() == 0 {
        for v in y.iter_mut() {
            *v = if beta == 0.0 { 0.0 } else { *v * beta };
        }
        return;
    }
    // Four rows at a time, their sums in registers across the columns (the same
    // operations in the same order per element as column by column).
    let a = a.as_slice();
    let x = x.as_slice();
    let first = |aij: f64, xj: f64, v: f64| {
        if beta == 0.0 {
            alpha * aij * xj
        } else {
            alpha * aij * xj + beta * v
        }
    };
    let mut at = 0;
    for chunk in y.chunks_mut(4) {
        let width = chunk.len();
        if width == 4 {
            let mut acc = [0.0; 4];
            for (i, v) in acc.iter_mut().enumerate() {
                *v = first(a[at + i], x[0], chunk[i]);
            }
            for (column, &xj) in a.chunks_exact(rows).zip(x).skip(1) {
                let c = &column[at..at + 4];
                for i in 0..4 {
                    acc[i] += alpha * c[i] * xj;
                }
            }
            chunk.copy_from_slice(&acc);
        } else {
            for (i, v) in chunk.iter_mut().enumerate() {
                let mut sum = first(a[at + i], x[0], *v);
                for (column, &xj) in a.chunks_exact(rows).zip(x).skip(1) {
                    sum += alpha * column[at + i] * xj;
                }
                *v = sum;
            }
        }
        at += width;
    }
}

/// `P ← (P + Pᵀ)/2` in place.
fn symmetrize(p: &mut DMatrix<f64>) {
    let n = p.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

impl KalmanEstimator {
    /// Build the estimator: discretize, and for [`GainMode::SteadyState`] solve the Riccati equation.
    ///
    /// `report` gives the rotor inertia, viscous friction and the nonlinear
    /// actuator terms; use [`ActuatorReport::nominal`] for a nominal actuator.
    pub fn new(config: KalmanConfig, report: &ActuatorReport) -> Result<Self, KalmanError> {
        check("sample period", config.sample_period, true)?;
        validate_chain(&config.chain)?;
        let t = &config.tuning;
        check("current noise std", t.current_noise_std, false)?;
        check("model torque std", t.model_torque_std, false)?;
        check("encoder floor std", t.encoder.floor_std, false)?;
        check("initial torque std", t.initial_torque_std, true)?;
        check("initial angle std", t.initial_angle_std, true)?;
        check("initial velocity std", t.initial_velocity_std, true)?;
        check(
            "torque scale uncertainty",
            t.torque_scale_uncertainty,
            false,
        )?;
        let (c_mat, r_diag) = measurement_model(&config)?;
        let r = r_diag[0];
        check("measurement variance", r, true)?;
        let rotor_inertia = report.rotor_inertia();
        check("identified rotor inertia", rotor_inertia, true)?;
        let motor_viscous = report
            .coefficient(Regressor::ViscousFriction)
            .map_or(0.0, |c| c.0);
        let torque_constant = report.nominal.torque_constant;
        let (a, b, qc, t0) =
            continuous_model(&config, rotor_inertia, motor_viscous, torque_constant)?;
        // nalgebra's `exp` sizes its squarings from norms of matrix powers, which
        // overflow (and its loop never ends) past a one-norm near 1e30; Van Loan's
        // substep halves at most 60 times. A model this fast is a value off by orders of
        // magnitude (a stiffness, an inertia, the identified rotor), refused here.
        let one_norm = (0..a.ncols())
            .map(|j| a.column(j).iter().map(|x| x.abs()).sum::<f64>())
            .fold(b.iter().map(|x| x.abs()).sum::<f64>(), f64::max);
        let scaled = one_norm * config.sample_period;
        if scaled.is_nan() || scaled > MAX_DISCRETIZED_NORM {
            return Err(invalid(
                "the model's one-norm times the sample period (its fastest rate, or k_t over the rotor inertia, per sample)",
                scaled,
                "at most 1e15: a model value off by orders of magnitude",
            )
            .into());
        }
        let (phi, gamma, qd) = discretize(&a, &b, &qc, config.sample_period);
        let n_states = phi.nrows();
        let n = config.chain.len();
        let model = DiscreteModel {
            masses: n,
            transition: phi,
            input: gamma,
            process_noise: qd,
            measurement_variance: r,
            measurement: c_mat,
            measurement_noise: r_diag,
            torque_index: t0,
            torque_lines: config.tuning.torque_model.lines(),
            rotor_inertia,
            motor_viscous,
        };
        let rows = model.measurement.nrows();
        let singular = || {
            KalmanError::from(EstimatorError::Unsupported(
                "the Kalman filter: the innovation covariance is singular",
            ))
        };
        let (steady_covariance, steady_gain) = match config.gain {
            GainMode::SteadyState => {
                let (c, rd) = (&model.measurement, &model.measurement_noise);
                let p = solve_dare(&model.transition, &model.process_noise, c, rd)?;
                let k = kalman_gain(&p, c, rd).ok_or_else(singular)?;
                (p, k)
            }
            GainMode::TimeVarying => (
                DMatrix::zeros(n_states, n_states),
                DMatrix::zeros(n_states, rows),
            ),
        };
        let mut p0 = DMatrix::<f64>::zeros(n_states, n_states);
        for i in 0..n_states {
            p0[(i, i)] = if i == config.encoder_dof {
                r
            } else if i <= n {
                t.initial_angle_std.powi(2)
            } else if i < t0 {
                t.initial_velocity_std.powi(2)
            } else if (i - t0) % 2 == 0 {
                t.initial_torque_std.powi(2)
            } else {
                // Torque rate of the harmonic model: the initial torque over 0.1 s.
                (10.0 * t.initial_torque_std).powi(2)
            };
        }
        let transition_t = model.transition.transpose();
        let (steady_deflection_std, steady_torque_variance) = match config.gain {
            GainMode::SteadyState => {
                let post = posterior(
                    &steady_covariance,
                    &model.measurement,
                    &model.measurement_noise,
                )
                .ok_or_else(singular)?;
                let deflection = (0..n)
                    .map(|i| {
                        let v = post[(0, 0)] + post[(1 + i, 1 + i)] - 2.0 * post[(0, 1 + i)];
                        v.max(0.0).sqrt()
                    })
                    .collect();
                (deflection, model.torque_variance(&post))
            }
            GainMode::TimeVarying => (vec![0.0; n], 0.0),
        };
        Ok(Self {
            steady_deflection_std,
            steady_torque_variance,
            offset: t.encoder.offset(),
            offsets: DVector::from_iterator(
                rows,
                std::iter::once(t.encoder.offset())
                    .chain(config.extra_sensors.iter().map(FusedSensor::offset)),
            ),
            nu: DVector::zeros(rows),
            gain: steady_gain.clone(),
            steady_gain,
            steady_covariance,
            x: DVector::zeros(n_states),
            x_next: DVector::zeros(n_states),
            p: p0.clone(),
            p_tmp: DMatrix::zeros(n_states, n_states),
            transition_sparse: sparse_transition(&model.transition),
            transition_t,
            p0,
            started: false,
            estimate: KalmanEstimate {
                angles: vec![0.0; n],
                velocities: vec![0.0; n],
                deflection_std: vec![0.0; n],
                ..KalmanEstimate::default()
            },
            report: report.clone(),
            torque_constant,
            config,
            model,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &KalmanConfig {
        &self.config
    }

    /// The discrete model.
    pub fn model(&self) -> &DiscreteModel {
        &self.model
    }

    /// The steady-state gain `K` (N×m, one column per measurement row; zeros in
    /// time-varying mode).
    pub fn steady_state_gain(&self) -> &DMatrix<f64> {
        &self.steady_gain
    }

    /// The steady-state a-priori covariance (zeros in time-varying mode).
    pub fn steady_state_covariance(&self) -> &DMatrix<f64> {
        &self.steady_covariance
    }

    /// The gain used at the last step (the steady-state gain, or the current time-varying gain).
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    /// The current state estimate `x̂_{k+1|k}` (after the last step's prediction).
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// The motor torque `u = k_to i - τ̂_par,nl` for one sample at motor velocity `velocity`, N·m.
    #[inline]
    fn motor_torque(&self, s: &MeasuredSample, motor_angle: f64, velocity: f64) -> f64 {
        // The current is held over the sample while the rotor turns: evaluate the
        // angle-dependent terms (ripple, cogging) at the mid-sample angle, the
        // midpoint rule for their mean over the hold. Measured on the Table I chain,
        // ideal sensors, torque_acceleration 100 N·m/s²: external-torque NRMSE 9.6 %
        // at the sample angle, 0.4 % at the midpoint (a three-point Simpson mean: 0.7 %).
        let a = AlignedSample {
            current: s.current,
            angle: motor_angle + 0.5 * velocity * self.config.sample_period,
            velocity,
            acceleration: 0.0,
        };
        // parameter_variation includes B_m θ̇, which the model already carries.
        let nonlinear = self.report.parameter_variation(&a) - self.model.motor_viscous * velocity;
        self.torque_constant * s.current - nonlinear
    }

    /// Take sample `k` with the main encoder alone; return the filtered state at `t_k`.
    /// With [`KalmanConfig::extra_sensors`] their rows get no reading (see
    /// [`KalmanEstimator::step_with`]).
    pub fn step(&mut self, sample: &MeasuredSample) -> &KalmanEstimate {
        self.step_with(sample, &[])
    }

    /// Take sample `k` and the readings of the extra sensors (`extra[j]` of
    /// [`KalmanConfig::extra_sensors`]`[j]`, rad or N·m); return the filtered state at
    /// `t_k`. A sensor without a reading (`extra` shorter than the list, or a NaN)
    /// gets a zero innovation: the sample is updated from the others, with the gain
    /// that expected it (use [`KalmanEstimator::filter_with`] to have the lengths
    /// checked). No allocation with the steady-state gain.
    pub fn step_with(&mut self, sample: &MeasuredSample, extra: &[f64]) -> &KalmanEstimate {
        let n = self.model.masses;
        let t_scale = self.config.tuning.torque_scale_uncertainty;
        let y = sample.angle + self.offset;
        if !self.started {
            self.started = true;
            self.x.fill(0.0);
            for i in 0..=n {
                self.x[i] = y / self.config.encoder_scale;
            }
            if self.config.gain == GainMode::TimeVarying {
                self.p.copy_from(&self.p0);
            }
        }
        // ν = y - C x̂⁻ (row 0 the main encoder).
        gemv_small(&mut self.nu, -1.0, &self.model.measurement, &self.x, 0.0);
        self.nu[0] += y;
        for j in 1..self.nu.len() {
            match extra.get(j - 1) {
                Some(v) if v.is_finite() => self.nu[j] += v + self.offsets[j],
                _ => self.nu[j] = 0.0,
            }
        }
        let innovation = self.nu[0];
        if self.config.gain == GainMode::TimeVarying {
            let c = &self.model.measurement;
            let r = &self.model.measurement_noise;
            if let Some(k) = kalman_gain(&self.p, c, r) {
                // Joseph form P ← (I - KC) P (I - KC)ᵀ + K R Kᵀ: keeps P symmetric
                // positive semi-definite in floating point, which the short form
                // P - K S Kᵀ does not when the variances span ten decades.
                let big_n = self.p.nrows();
                let ikc = DMatrix::<f64>::identity(big_n, big_n) - &k * c;
                let mut p = &ikc * &self.p * ikc.transpose();
                for (j, &rj) in r.iter().enumerate() {
                    p.ger(rj, &k.column(j), &k.column(j), 1.0);
                }
                self.p = p;
                symmetrize(&mut self.p);
                self.gain = k;
            }
        }
        gemv_small(&mut self.x, 1.0, &self.gain, &self.nu, 1.0);
        let e = &mut self.estimate;
        e.motor_angle = self.x[0];
        e.motor_velocity = self.x[n + 1];
        for i in 0..n {
            e.angles[i] = self.x[1 + i];
            e.velocities[i] = self.x[n + 2 + i];
        }
        e.external_torque = self.model.torque(&self.x);
        let p_tt = match self.config.gain {
            GainMode::TimeVarying => self.model.torque_variance(&self.p),
            GainMode::SteadyState => self.steady_torque_variance,
        };
        e.external_torque_std = with_scale(p_tt, e.external_torque, t_scale);
        // var(θ_m - θ_i) = P_00 + P_ii - 2 P_0i of the a-posteriori covariance.
        match self.config.gain {
            GainMode::TimeVarying => {
                for i in 0..n {
                    let p = &self.p;
                    let v = p[(0, 0)] + p[(1 + i, 1 + i)] - 2.0 * p[(0, 1 + i)];
                    e.deflection_std[i] = v.max(0.0).sqrt();
                }
            }
            GainMode::SteadyState => {
                e.deflection_std
                    .copy_from_slice(&self.steady_deflection_std);
            }
        }
        e.innovation = innovation;
        // The angle the ripple and cogging are evaluated at: the motor encoder's
        // reading, or the filter's motor angle when the encoder sits elsewhere.
        let motor_angle = if self.config.encoder_dof == 0 {
            y
        } else {
            self.x[0]
        };
        let u = self.motor_torque(sample, motor_angle, self.x[n + 1]);
        self.estimate.motor_torque = u;
        match &self.transition_sparse {
            Some(phi) => {
                self.x_next.fill(0.0);
                spmm_csr_dense(0.0, &mut self.x_next, 1.0, Op::NoOp(phi), Op::NoOp(&self.x));
            }
            None => gemv_small(&mut self.x_next, 1.0, &self.model.transition, &self.x, 0.0),
        }
        self.x_next.axpy(u, &self.model.input, 1.0);
        std::mem::swap(&mut self.x, &mut self.x_next);
        if self.config.gain == GainMode::TimeVarying {
            self.p_tmp.gemm(1.0, &self.model.transition, &self.p, 0.0);
            self.p.copy_from(&self.model.process_noise);
            self.p.gemm(1.0, &self.p_tmp, &self.transition_t, 1.0);
            symmetrize(&mut self.p);
        }
        &self.estimate
    }

    /// Checks that `extra` has one column per extra sensor, each as long as `record`.
    fn check_extra(&self, record: &[MeasuredSample], extra: &[&[f64]]) -> Result<(), KalmanError> {
        let want = self.config.extra_sensors.len();
        if extra.len() != want {
            return Err(EstimatorError::InvalidParameter {
                name: "extra sensor columns",
                value: extra.len() as f64,
                requirement: "one per KalmanConfig::extra_sensors entry",
            }
            .into());
        }
        if extra.iter().any(|c| c.len() != record.len()) {
            return Err(EstimatorError::InvalidParameter {
                name: "extra sensor column length",
                value: extra
                    .iter()
                    .map(|c| c.len())
                    .find(|l| *l != record.len())
                    .unwrap_or(0) as f64,
                requirement: "as many readings as samples",
            }
            .into());
        }
        Ok(())
    }

    /// Run a whole record with the extra sensors' columns (`extra[j]` one reading per
    /// sample of sensor `j`), from a fresh state; one estimate per sample.
    pub fn filter_with(
        &mut self,
        record: &[MeasuredSample],
        extra: &[&[f64]],
    ) -> Result<Vec<KalmanEstimate>, KalmanError> {
        self.check_extra(record, extra)?;
        self.reset();
        let mut row = vec![0.0; extra.len()];
        Ok(record
            .iter()
            .enumerate()
            .map(|(k, s)| {
                for (r, c) in row.iter_mut().zip(extra) {
                    *r = c[k];
                }
                self.step_with(s, &row).clone()
            })
            .collect())
    }

    /// Forget all state (the next sample restarts the filter at rest).
    pub fn reset(&mut self) {
        self.started = false;
        self.x.fill(0.0);
        if self.config.gain == GainMode::TimeVarying {
            self.gain.fill(0.0);
        }
    }

    /// Run a whole record from a fresh state; one estimate per sample.
    pub fn filter(&mut self, record: &[MeasuredSample]) -> Vec<KalmanEstimate> {
        self.reset();
        record.iter().map(|s| self.step(s).clone()).collect()
    }

    /// Fixed-interval (Rauch-Tung-Striebel) smoothing of a whole record, offline:
    /// the filter forward, then backward
    /// `x̂_{k|N} = x̂_{k|k} + G (x̂_{k+1|N} - Φ x̂_{k|k} - Γ u_k)` with the
    /// steady-state smoother gain `G = P⁺ Φᵀ (P⁻)⁻¹`, so every estimate uses the
    /// measurements after it as well as before: no lag. One estimate per sample,
    /// referring to `t_k` like [`KalmanEstimator::filter`]'s; its standard
    /// deviations are those of the smoothed covariance
    /// `P_{k|N} = P⁺ + G (P_{k+1|N} - P⁻) Gᵀ` (equal to the filter's at the last
    /// sample, smaller inside the record). Its external torque is the state
    /// that drives the transition from `t_k`, the torque held over `[t_k, t_{k+1})`
    /// (the filter's at `t_k` is informed only up to the encoder at `t_k`, the torque
    /// of `[t_{k-1}, t_k)`). Keeps the filtered states, `N` floats per sample.
    ///
    /// Needs [`GainMode::SteadyState`] (an `Unsupported` error otherwise: the
    /// time-varying covariances would be `N²` floats per sample).
    pub fn smooth(
        &mut self,
        record: &[MeasuredSample],
    ) -> Result<Vec<KalmanEstimate>, KalmanError> {
        self.smooth_with(record, &[])
    }

    /// [`KalmanEstimator::smooth`] with the extra sensors' columns (as
    /// [`KalmanEstimator::filter_with`]).
    pub fn smooth_with(
        &mut self,
        record: &[MeasuredSample],
        extra: &[&[f64]],
    ) -> Result<Vec<KalmanEstimate>, KalmanError> {
        self.smooth_keeping_filter(record, extra, false)
            .map(|(smoothed, _)| smoothed)
    }

    /// The filter's and the smoother's estimates of one record from one forward pass:
    /// `(filter_with, smooth_with)`, the same values as the two calls (the smoother's
    /// forward pass is the filter), for the cost of one pass and a copy of its
    /// estimates. Needs [`GainMode::SteadyState`], as [`KalmanEstimator::smooth`].
    pub fn filter_and_smooth_with(
        &mut self,
        record: &[MeasuredSample],
        extra: &[&[f64]],
    ) -> Result<(Vec<KalmanEstimate>, Vec<KalmanEstimate>), KalmanError> {
        self.smooth_keeping_filter(record, extra, true)
            .map(|(smoothed, filtered)| (filtered, smoothed))
    }

    /// The smoothed estimates, and the filtered ones when `keep_filtered` (else empty).
    fn smooth_keeping_filter(
        &mut self,
        record: &[MeasuredSample],
        extra: &[&[f64]],
        keep_filtered: bool,
    ) -> Result<(Vec<KalmanEstimate>, Vec<KalmanEstimate>), KalmanError> {
        self.check_extra(record, extra)?;
        if self.config.gain != GainMode::SteadyState {
            return Err(EstimatorError::Unsupported(
                "the Kalman smoother uses the steady-state gains: build it with GainMode::SteadyState",
            )
            .into());
        }
        let big_n = self.model.states();
        let n = self.model.masses;
        let t_scale = self.config.tuning.torque_scale_uncertainty;
        let prior = self.steady_covariance.clone();
        let post = posterior(
            &prior,
            &self.model.measurement,
            &self.model.measurement_noise,
        )
        .ok_or(EstimatorError::Unsupported(
            "the Kalman smoother: the innovation covariance is singular",
        ))?;
        // G = P⁺ Φᵀ (P⁻)⁻¹, i.e. Gᵀ = (P⁻)⁻¹ Φ P⁺ (both covariances symmetric).
        let rhs = &self.model.transition * &post;
        let gt = match prior.clone().cholesky() {
            Some(ch) => ch.solve(&rhs),
            None => prior
                .clone()
                .lu()
                .solve(&rhs)
                .ok_or(EstimatorError::Unsupported(
                    "the Kalman smoother: the steady-state prior covariance is singular",
                ))?,
        };
        let g = gt.transpose();
        // Forward: the filtered states x̂_{k|k} and the inputs u_k.
        self.reset();
        let mut filtered = Vec::with_capacity(record.len() * big_n);
        let mut out = Vec::with_capacity(record.len());
        let mut row = vec![0.0; extra.len()];
        for (k, s) in record.iter().enumerate() {
            for (r, c) in row.iter_mut().zip(extra) {
                *r = c[k];
            }
            out.push(self.step_with(s, &row).clone());
            // After `step`, `x_next` holds x̂_{k|k} (swapped with the prediction).
            filtered.extend_from_slice(self.x_next.as_slice());
        }
        let kept = if keep_filtered {
            out.clone()
        } else {
            Vec::new()
        };
        let Some(last) = record.len().checked_sub(1) else {
            return Ok((out, kept));
        };
        // Backward: states, and the smoothed covariance's torque and deflection variances.
        let mut xs = DVector::from_column_slice(&filtered[last * big_n..]);
        let mut pred = DVector::<f64>::zeros(big_n);
        let mut diff = DVector::<f64>::zeros(big_n);
        let mut ps = post.clone();
        let mut converged = false;
        let gtt = g.transpose();
        let model = &self.model;
        let set = |e: &mut KalmanEstimate, x: &DVector<f64>, p: &DMatrix<f64>| {
            e.motor_angle = x[0];
            e.motor_velocity = x[n + 1];
            for i in 0..n {
                e.angles[i] = x[1 + i];
                e.velocities[i] = x[n + 2 + i];
                let v = p[(0, 0)] + p[(1 + i, 1 + i)] - 2.0 * p[(0, 1 + i)];
                e.deflection_std[i] = v.max(0.0).sqrt();
            }
            e.external_torque = model.torque(x);
            e.external_torque_std =
                with_scale(model.torque_variance(p), e.external_torque, t_scale);
        };
        set(&mut out[last], &xs, &ps);
        for k in (0..last).rev() {
            let xf = DVector::from_column_slice(&filtered[k * big_n..(k + 1) * big_n]);
            pred.gemv(1.0, &self.model.transition, &xf, 0.0);
            pred.axpy(out[k].motor_torque, &self.model.input, 1.0);
            diff.copy_from(&xs);
            diff -= &pred;
            xs.copy_from(&xf);
            xs.gemv(1.0, &g, &diff, 1.0);
            if !converged {
                let next = &post + &g * (&ps - &prior) * &gtt;
                let change = (&next - &ps).norm() / next.norm().max(f64::MIN_POSITIVE);
                ps = next;
                symmetrize(&mut ps);
                converged = change < 1e-12;
            }
            set(&mut out[k], &xs, &ps);
        }
        Ok((out, kept))
    }
}

/// Frequency of the strongest line of `x` (rad/s) after its first `skip`
/// samples, sampled every `dt` s: the peak of a Hann-windowed, zero-padded
/// (8×, at most to 2^20 points unless the record is longer) periodogram of the detrended record, refined by a parabola through the peak
/// and its neighbours (log magnitude), searched above one cycle per record.
/// `None` for fewer than 64 samples, a non-finite value or a record with no
/// variation.
pub fn dominant_frequency(x: &[f64], dt: f64, skip: usize) -> Option<f64> {
    let sp = Spectrum::of(x, dt, skip)?;
    let (peak, &top) = sp.mag[sp.padding..sp.mag.len() - 1]
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    sp.refined(peak + sp.padding)
}

/// The strongest lines of `x` (rad/s, strongest first, at most `max_lines`) after its
/// first `skip` samples: the local maxima of [`dominant_frequency`]'s periodogram
/// whose magnitude is at least `min_relative` of the strongest's, each at least
/// two bins of the unpadded transform (the Hann window's main lobe) from a
/// stronger one, refined as there. Empty where `dominant_frequency` is `None`.
pub fn spectral_lines(
    x: &[f64],
    dt: f64,
    skip: usize,
    max_lines: usize,
    min_relative: f64,
) -> Vec<f64> {
    let Some(sp) = Spectrum::of(x, dt, skip) else {
        return Vec::new();
    };
    let mag = &sp.mag;
    let mut peaks: Vec<usize> = (sp.padding..mag.len() - 1)
        .filter(|&i| mag[i] > mag[i - 1] && mag[i] >= mag[i + 1])
        .collect();
    peaks.sort_by(|&a, &b| mag[b].total_cmp(&mag[a]));
    let Some(&top) = peaks.first().map(|&i| &mag[i]) else {
        return Vec::new();
    };
    if top.is_nan() || top <= 0.0 {
        return Vec::new();
    }
    let lobe = 2 * sp.padding;
    let mut kept: Vec<usize> = Vec::new();
    for i in peaks {
        if kept.len() == max_lines || mag[i] < min_relative * top {
            break;
        }
        if kept.iter().all(|&k| k.abs_diff(i) >= lobe) {
            kept.push(i);
        }
    }
    kept.into_iter().filter_map(|i| sp.refined(i)).collect()
}

/// The magnitude of a Hann-windowed, zero-padded transform of a detrended record.
struct Spectrum {
    /// `|X|` up to Nyquist (the first half of the padded transform).
    mag: Vec<f64>,
    /// Padded length over the record's (at least 1): also the bin of one cycle per
    /// record, where the search for lines starts.
    padding: usize,
    /// Bin width, rad/s.
    bin: f64,
}

impl Spectrum {
    fn of(x: &[f64], dt: f64, skip: usize) -> Option<Self> {
        let x = x.get(skip..)?;
        let n = x.len();
        if n < 64 || !(dt.is_finite() && dt > 0.0) || x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // Least-squares line through the record, removed.
        let nf = n as f64;
        let tm = 0.5 * (nf - 1.0);
        let xm = x.iter().sum::<f64>() / nf;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (k, v) in x.iter().enumerate() {
            let t = k as f64 - tm;
            sxy += t * (v - xm);
            sxx += t * t;
        }
        let slope = sxy / sxx;
        // No line: what the trend leaves is rounding (below 1e-9 of the record's size).
        let spread = x
            .iter()
            .enumerate()
            .map(|(k, v)| (v - xm - slope * (k as f64 - tm)).abs())
            .fold(0.0, f64::max);
        let size = x.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        if spread <= 1e-9 * size {
            return None;
        }
        // 8× zero padding, but no more than 2^20 points (16 MiB a buffer) unless the record
        // itself is longer: a long record resolves its lines without padding, and the
        // parabola refines the peak within a bin.
        let m = (8 * n)
            .next_power_of_two()
            .min((1 << 20).max(n.next_power_of_two()));
        let mut buf: Vec<rustfft::num_complex::Complex<f64>> = (0..m)
            .map(|k| {
                let v = if k < n {
                    let w = 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / (nf - 1.0)).cos();
                    w * (x[k] - xm - slope * (k as f64 - tm))
                } else {
                    0.0
                };
                rustfft::num_complex::Complex::new(v, 0.0)
            })
            .collect();
        rustfft::FftPlanner::new()
            .plan_fft_forward(m)
            .process(&mut buf);
        let mag: Vec<f64> = buf[..m / 2].iter().map(|c| c.norm()).collect();
        Some(Self {
            mag,
            padding: (m / n).max(1),
            bin: std::f64::consts::TAU / (m as f64 * dt),
        })
    }

    /// The frequency of bin `i` (1 ≤ i < len - 1), refined by a parabola through the
    /// log magnitudes of `i` and its neighbours.
    fn refined(&self, i: usize) -> Option<f64> {
        let mag = &self.mag;
        let (a, b, c) = (mag[i - 1].ln(), mag[i].ln(), mag[i + 1].ln());
        let den = a - 2.0 * b + c;
        let delta = 0.5 * (a - c) / den;
        let delta = if den < 0.0 && delta.is_finite() {
            delta.clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let w = self.bin * (i as f64 + delta);
        w.is_finite().then_some(w)
    }
}

impl KalmanEstimator {
    /// Filter a whole record whose external torque is a sine of unknown
    /// frequency, in two passes: the constant-rate model (the configured
    /// `torque_acceleration`, or [`DEFAULT_TORQUE_ACCELERATION`] for a random-walk
    /// configuration; `ω_0 = 0`), then the harmonic model at the
    /// [`dominant_frequency`] of the first pass's torque estimate after `skip`
    /// samples. Returns the second pass and the frequency it used (rad/s), if its
    /// mean squared innovation after `skip` is below the first pass's (it predicts
    /// the encoder better); else, or if no frequency is found (a torque with no
    /// variation), the first pass with frequency 0. Measured on a step and a
    /// pulse torque (not periodic): the two passes agree within 0.1 % NRMSE. If
    /// the harmonic model cannot be built (its Riccati equation does not
    /// converge), the first pass is kept too. `extra`: the extra sensors' columns
    /// (as [`KalmanEstimator::filter_with`]; `&[]` without them).
    pub fn filter_detecting_frequency(
        config: &KalmanConfig,
        report: &ActuatorReport,
        record: &[MeasuredSample],
        extra: &[&[f64]],
        skip: usize,
    ) -> Result<(Vec<KalmanEstimate>, f64), KalmanError> {
        let torque_acceleration = match config.tuning.torque_model {
            TorqueModel::Harmonic {
                torque_acceleration,
                ..
            } => torque_acceleration,
            TorqueModel::Harmonics {
                torque_acceleration,
                ..
            } => torque_acceleration,
            TorqueModel::RandomWalk { .. } => DEFAULT_TORQUE_ACCELERATION,
        };
        let with = |frequency: f64| {
            let mut c = config.clone();
            c.tuning.torque_model = TorqueModel::Harmonic {
                frequency,
                torque_acceleration,
            };
            c
        };
        let first = Self::new(with(0.0), report)?.filter_with(record, extra)?;
        let tau: Vec<f64> = first.iter().map(|e| e.external_torque).collect();
        let Some(w) = dominant_frequency(&tau, config.sample_period, skip) else {
            return Ok((first, 0.0));
        };
        // A harmonic model the Riccati equation cannot solve (the line sits where
        // the encoder barely sees the torque) keeps the first pass.
        let Ok(mut harmonic) = Self::new(with(w), report) else {
            return Ok((first, 0.0));
        };
        let second = harmonic.filter_with(record, extra)?;
        // Keep the harmonic pass only if it predicts the encoder better than the
        // constant-rate pass did (a torque that is not periodic: it does not).
        let ms = |e: &[KalmanEstimate]| -> f64 {
            let tail = e.get(skip..).unwrap_or(&[]);
            tail.iter()
                .map(|x| x.innovation * x.innovation)
                .sum::<f64>()
                / tail.len().max(1) as f64
        };
        if ms(&second) < ms(&first) {
            Ok((second, w))
        } else {
            Ok((first, 0.0))
        }
    }
}

#[cfg(test)]
mod tests {

    /// The process noise of a scalar mode `ẋ = -λx + w` is `q (1 - e^{-2λ dt}) / (2λ)`:
    /// to 1e-12 for a slow and a fast mode alike. For `λ dt = 160` (a 1e-6 kg·m² mass on
    /// 0.16 N·m·s/rad at 1 ms), Van Loan's method over the whole step gave a `Q_d` off by
    /// orders of magnitude, and the filter's σ reached 1e25.
    #[test]
    fn the_process_noise_of_a_fast_damped_mode_is_exact() {
        let dt = 1e-3;
        for lambda in [0.0, 3.0, 1e3, 1.6e5, 1e7] {
            let a = DMatrix::from_element(1, 1, -lambda);
            let b = DVector::from_element(1, 1.0);
            let q = DVector::from_element(1, 2.5);
            let (phi, gamma, qd) = discretize(&a, &b, &q, dt);
            let expect = if lambda == 0.0 {
                2.5 * dt
            } else {
                2.5 * (-(-2.0 * lambda * dt).exp_m1()) / (2.0 * lambda)
            };
            assert!(
                (qd[(0, 0)] - expect).abs() <= 1e-12 * expect,
                "λ {lambda}: {} vs {expect}",
                qd[(0, 0)]
            );
            assert!((phi[(0, 0)] - (-lambda * dt).exp()).abs() < 1e-14);
            let g = if lambda == 0.0 {
                dt
            } else {
                -(-lambda * dt).exp_m1() / lambda
            };
            assert!(
                (gamma[0] - g).abs() <= 1e-12 * g,
                "λ {lambda}: Γ {}",
                gamma[0]
            );
        }
        // A two-mass chain with a fast overdamped mode: Q_d symmetric positive
        // semi-definite and within 1e-9 of the sum of 2^20 short Van Loan steps.
        let (j1, j2, k, c) = (1e-3, 1e-6, 2.0, 0.16);
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0,
                0.0,
                1.0,
                0.0, //
                0.0,
                0.0,
                0.0,
                1.0, //
                -k / j1,
                k / j1,
                -c / j1,
                c / j1, //
                k / j2,
                -k / j2,
                c / j2,
                -c / j2,
            ],
        );
        let b = DVector::from_column_slice(&[0.0, 0.0, 1.0 / j1, 0.0]);
        let q = DVector::from_column_slice(&[0.0, 0.0, 1.0, 4.0]);
        let (_, _, qd) = discretize(&a, &b, &q, dt);
        let eig = qd.clone().symmetric_eigen().eigenvalues;
        let scale = eig.amax();
        assert!(eig.iter().all(|e| *e >= -1e-12 * scale), "{eig}");
        let (_, _, fine) = discretize(&a, &b, &q, dt / f64::powi(2.0, 20));
        let (mut phi_h, mut sum) = ((&a * (dt / f64::powi(2.0, 20))).exp(), fine.clone());
        for _ in 0..20 {
            sum = &sum + &phi_h * &sum * phi_h.transpose();
            phi_h = &phi_h * &phi_h;
        }
        assert!((&qd - &sum).amax() <= 1e-9 * scale, "{qd} vs {sum}");
    }
    use super::*;
    use crate::disturbance_observer::ObserverConfig;

    /// The filter's mat-vec against nalgebra's, bit for bit: shapes from empty to wide,
    /// β zero (a NaN in y ignored), one and neither, and a non-finite entry.
    #[test]
    fn gemv_small_is_nalgebra_gemv_bit_for_bit() {
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for (rows, cols) in [(0, 3), (3, 0), (1, 1), (1, 10), (10, 1), (10, 10), (12, 7)] {
            for (alpha, beta) in [(1.0, 0.0), (-1.0, 0.0), (1.0, 1.0), (0.7, -1.3)] {
                let a = DMatrix::from_fn(rows, cols, |_, _| next() * 1e3);
                let mut a_inf = a.clone();
                if rows > 0 && cols > 0 {
                    a_inf[(rows - 1, cols - 1)] = f64::INFINITY;
                }
                for a in [&a, &a_inf] {
                    let x = DVector::from_fn(cols, |_, _| next());
                    let mut y0 = DVector::from_fn(rows, |_, _| next());
                    if beta == 0.0 && rows > 0 {
                        y0[0] = f64::NAN;
                    }
                    let mut want = y0.clone();
                    want.gemv(alpha, a, &x, beta);
                    let mut got = y0.clone();
                    gemv_small(&mut got, alpha, a, &x, beta);
                    let bits = |v: &DVector<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&got), bits(&want), "{rows}x{cols} α {alpha} β {beta}");
                }
            }
        }
    }

    #[test]
    fn dominant_frequency_of_a_sine_in_noise_and_a_trend() {
        let dt = 1e-3;
        for w in [1.3, 5.0, 25.86, 300.0] {
            let x: Vec<f64> = (0..20000)
                .map(|k| {
                    let t = k as f64 * dt;
                    0.02 * (w * t + 0.4).sin() + 0.5 + 0.3 * t + 2e-3 * ((k * 7919) % 13) as f64
                })
                .collect();
            let f = dominant_frequency(&x, dt, 1000).unwrap();
            assert!((f / w - 1.0).abs() < 5e-3, "{w}: found {f}");
        }
        assert_eq!(dominant_frequency(&[1.0; 500], dt, 0), None);
        assert_eq!(dominant_frequency(&[0.1; 500], dt, 0), None);
        assert_eq!(dominant_frequency(&[f64::NAN; 500], dt, 0), None);
        assert_eq!(dominant_frequency(&[0.0; 50], dt, 0), None);
    }

    #[test]
    fn spectral_lines_are_the_strongest_separated_peaks() {
        let dt = 1e-3;
        // Three lines of decreasing size, a fourth below a quarter of the strongest.
        let x: Vec<f64> = (0..20000)
            .map(|k| {
                let t = k as f64 * dt;
                0.03 * (3.0 * t).sin()
                    + 0.02 * (1.0 * t + 0.3).sin()
                    + 0.012 * (5.0 * t).cos()
                    + 0.005 * (9.0 * t).sin()
                    + 0.1 * t
            })
            .collect();
        let lines = spectral_lines(&x, dt, 0, 4, 0.25);
        assert_eq!(lines.len(), 3, "{lines:?}");
        for (found, w) in lines.iter().zip([3.0, 1.0, 5.0]) {
            assert!((found / w - 1.0).abs() < 5e-3, "{lines:?}");
        }
        assert_eq!(spectral_lines(&x, dt, 0, 2, 0.25).len(), 2);
        assert_eq!(spectral_lines(&x, dt, 0, 4, 0.1).len(), 4);
        assert!(spectral_lines(&[0.1; 500], dt, 0, 3, 0.25).is_empty());
        assert_eq!(
            spectral_lines(&x, dt, 0, 1, 0.0).first().copied(),
            dominant_frequency(&x, dt, 0)
        );
    }

    #[test]
    fn a_bank_of_one_line_is_the_harmonic_model_and_a_bank_tracks_its_lines() {
        let dt = 1e-3;
        let chain = three_masses();
        let report = nominal_report(dt);
        let kt = report.nominal.torque_constant;
        // Two sines on the last mass through the model's own dynamics (the torque
        // enters as the input it is: held over the sample), a 16-bit encoder.
        let truth = |t: f64| 0.01 * (1.0 * t).sin() + 0.008 * (4.0 * t + 0.5).sin();
        let mut cfg = KalmanConfig::new(chain, dt);
        cfg.tuning.torque_model = TorqueModel::Harmonic {
            frequency: 0.0,
            torque_acceleration: 1.0,
        };
        let plant = KalmanEstimator::new(cfg.clone(), &report).unwrap();
        let m = plant.model().clone();
        let q = std::f64::consts::TAU / 65536.0;
        let mut x = DVector::<f64>::zeros(m.states());
        let mut record = Vec::new();
        let mut taus = Vec::new();
        for k in 0..20_000 {
            let t = k as f64 * dt;
            let current = 0.2 * (3.0 * t).sin() + 0.05 * (40.0 * t).cos();
            record.push(MeasuredSample {
                current,
                angle: (x[0] / q).floor() * q,
                velocity: 0.0,
            });
            taus.push(truth(t));
            // The constant-rate model's torque state, held at the truth over the sample.
            x[m.torque_index] = truth(t);
            x[m.torque_index + 1] = 0.0;
            x = &m.transition * &x + &m.input * (kt * current);
        }
        let run = |model: TorqueModel| {
            let mut c = cfg.clone();
            c.tuning.torque_model = model;
            KalmanEstimator::new(c, &report).unwrap().filter(&record)
        };
        let err = |e: &[KalmanEstimate]| {
            let (mut se, mut st) = (0.0, 0.0);
            for k in 10_000..record.len() - 1 {
                se += (e[k + 1].external_torque - taus[k]).powi(2);
                st += taus[k].powi(2);
            }
            (se / st).sqrt()
        };
        // One line: the harmonic model, estimate for estimate.
        let single = run(TorqueModel::Harmonic {
            frequency: 1.0,
            torque_acceleration: 0.05,
        });
        let bank1 = run(TorqueModel::Harmonics {
            frequencies: [1.0, 0.0, 0.0, 0.0],
            lines: 1,
            torque_acceleration: 0.05,
        });
        for (a, b) in single.iter().zip(&bank1) {
            assert!((a.external_torque - b.external_torque).abs() < 1e-12);
            assert!((a.external_torque_std - b.external_torque_std).abs() < 1e-12);
        }
        // Both lines: far better than either single line (which must read the other
        // sine as a fast change of its own).
        let bank = run(TorqueModel::Harmonics {
            frequencies: [1.0, 4.0, 0.0, 0.0],
            lines: 2,
            torque_acceleration: 0.05,
        });
        let at4 = run(TorqueModel::Harmonic {
            frequency: 4.0,
            torque_acceleration: 0.05,
        });
        let (e_bank, e1, e4) = (err(&bank), err(&single), err(&at4));
        eprintln!("bank {e_bank:.4e}, line at 1 {e1:.4e}, line at 4 {e4:.4e}");
        assert!(e_bank < 0.2 * e1.min(e4), "{e_bank} {e1} {e4}");
        // Its σ is the sum's: two lines' states, with their covariance.
        let mut c = cfg.clone();
        c.tuning.torque_model = TorqueModel::Harmonics {
            frequencies: [1.0, 4.0, 0.0, 0.0],
            lines: 2,
            torque_acceleration: 0.05,
        };
        let f = KalmanEstimator::new(c, &report).unwrap();
        let m = f.model();
        let p = posterior(
            f.steady_state_covariance(),
            &m.measurement,
            &m.measurement_noise,
        )
        .unwrap();
        let t0 = f.model().torque_index;
        let var = p[(t0, t0)] + p[(t0 + 2, t0 + 2)] + 2.0 * p[(t0, t0 + 2)];
        assert!((bank[100].external_torque_std - var.sqrt()).abs() < 1e-12 * var.sqrt().max(1e-30));
        // A bank with no line, or more than MAX_HARMONIC_LINES, is refused.
        for lines in [0, MAX_HARMONIC_LINES + 1] {
            let mut c = cfg.clone();
            c.tuning.torque_model = TorqueModel::Harmonics {
                frequencies: [1.0; MAX_HARMONIC_LINES],
                lines,
                torque_acceleration: 0.05,
            };
            assert!(KalmanEstimator::new(c, &report).is_err(), "{lines} lines");
        }
    }

    /// A three-mass chain near Table I's, its links unequal.
    fn three_masses() -> ChainParameters {
        ChainParameters {
            inertias: vec![5e-4, 5e-4, 6e-4],
            stiffness: vec![1.5, 2.0, 1.2],
            damping: vec![8e-4, 1e-3, 6e-4],
        }
    }

    /// A model too fast to discretize (a stiffness typed 1e300, where nalgebra's `exp`
    /// would never return) is refused, naming what, before any exponential; one that
    /// is fast but finite is built.
    #[test]
    fn a_model_too_fast_to_discretize_is_refused_not_hung() {
        let dt = 1e-3;
        let report = nominal_report(dt);
        let cfg = |k: f64| KalmanConfig::new(ChainParameters::uniform(vec![4e-4], k, 1e-3), dt);
        let e = KalmanEstimator::new(cfg(1e300), &report)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("one-norm times the sample period") && e.contains("1e15"),
            "{e}"
        );
        assert!(KalmanEstimator::new(cfg(1e6), &report).is_ok());
    }

    fn nominal_report(dt: f64) -> ActuatorReport {
        ActuatorReport::nominal(ObserverConfig::paper(dt))
    }

    fn ideal_encoder() -> EncoderNoise {
        EncoderNoise {
            counts_per_rev: None,
            floor_quantization: false,
            floor_std: 1e-6,
        }
    }

    #[test]
    fn steady_state_gain_equals_the_converged_time_varying_gain() {
        let dt = 1e-3;
        for model in [
            TorqueModel::RandomWalk { torque_rate: 1.0 },
            TorqueModel::default(),
            TorqueModel::Harmonic {
                frequency: 20.0,
                torque_acceleration: 100.0,
            },
        ] {
            let chain = ChainParameters::uniform(vec![5e-4, 6e-4], 1.5, 1e-3);
            let mut cfg = KalmanConfig::new(chain, dt);
            cfg.tuning.torque_model = model;
            let report = nominal_report(dt);
            let ss = KalmanEstimator::new(cfg.clone(), &report).unwrap();
            cfg.gain = GainMode::TimeVarying;
            let mut tv = KalmanEstimator::new(cfg, &report).unwrap();
            let s = MeasuredSample::default();
            for _ in 0..40_000 {
                tv.step(&s);
            }
            let (k_ss, k_tv) = (ss.steady_state_gain(), tv.gain());
            let rel = (k_ss - k_tv).norm() / k_ss.norm();
            eprintln!("{model:?}: |K_ss - K_tv|/|K_ss| = {rel:.3e}");
            assert!(rel < 1e-6, "{model:?}: {rel}");
        }
    }

    /// A long chain at 10 kHz predicts through a sparse `Φ` (a seventh of its
    /// entries at 60 masses) within rounding of the dense product, for states of very
    /// different sizes (angles of 10⁴ rad, deflections of 10⁻³, velocities of 10, a
    /// torque of 0.1), and the filter's estimates over a run stay within rounding of the
    /// dense filter's; a short chain's `Φ` stays dense. Dropping the entries up to
    /// `2^-30` of their row instead of `2^-60` fails the product's check (row 0 off by
    /// 1.3e-8 rad).
    #[test]
    fn a_long_chains_transition_is_sparse_and_predicts_as_the_dense_one() {
        let dt = 1e-4;
        let report = nominal_report(dt);
        let short = KalmanEstimator::new(
            KalmanConfig::new(ChainParameters::uniform(vec![5e-4; 3], 1.5, 1e-3), dt),
            &report,
        )
        .unwrap();
        assert!(short.transition_sparse.is_none());
        let n = 60;
        let chain = ChainParameters::uniform(vec![5e-4; n], 1.5, 1e-3);
        let mut sparse = KalmanEstimator::new(KalmanConfig::new(chain, dt), &report).unwrap();
        let phi = sparse.model().transition.clone();
        let csr = sparse
            .transition_sparse
            .clone()
            .expect("sparse at 60 masses");
        let big = phi.nrows();
        // Measured 2132 of 15 376 (14 %).
        assert!(
            csr.nnz() * 5 < big * big,
            "{} of {} entries",
            csr.nnz(),
            big * big
        );
        let x = DVector::from_fn(big, |i, _| match i {
            i if i <= n => 1e4 + 1e-3 * (i as f64).sin(),
            i if i <= 2 * n + 1 => 10.0 + (i as f64).cos(),
            _ => 0.1,
        });
        let dense = &phi * &x;
        let mut y = DVector::zeros(big);
        spmm_csr_dense(0.0, &mut y, 1.0, Op::NoOp(&csr), Op::NoOp(&x));
        for i in 0..big {
            let scale: f64 = (0..big).map(|j| (phi[(i, j)] * x[j]).abs()).sum();
            assert!(
                (y[i] - dense[i]).abs() <= 4.0 * f64::EPSILON * scale,
                "row {i}: {} against {}",
                y[i],
                dense[i]
            );
        }
        let mut dense_filter = sparse.clone();
        dense_filter.transition_sparse = None;
        let mut worst = 0.0f64;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let s = MeasuredSample {
                current: 0.3 * (20.0 * t).sin(),
                angle: 0.05 * (1.0 - (20.0 * t).cos()) + 1e-6 * (k % 7) as f64,
                velocity: 0.0,
            };
            let (a, b) = (sparse.step(&s).clone(), dense_filter.step(&s).clone());
            worst = worst.max((a.external_torque - b.external_torque).abs() / 1e-3);
            for i in 0..n {
                worst = worst.max((a.angles[i] - b.angles[i]).abs() / 0.05);
            }
        }
        // Measured 3.4e-20 (of 1 mN·m and 50 mrad).
        assert!(worst < 1e-15, "sparse against dense filter: {worst:e}");
    }

    /// Simulate the filter's own discrete model with a constant external torque
    /// and no noise: the estimate converges to the torque, with no bias.
    #[test]
    fn constant_torque_estimate_is_unbiased_on_a_noise_free_model() {
        let dt = 1e-3;
        let tau = 0.0123;
        for model in [
            TorqueModel::RandomWalk { torque_rate: 2.0 },
            TorqueModel::default(),
        ] {
            let chain = ChainParameters {
                inertias: vec![5e-4, 5e-4, 6e-4],
                stiffness: vec![1.5, 2.0, 1.2],
                damping: vec![8e-4, 1e-3, 6e-4],
            };
            let mut cfg = KalmanConfig::new(chain, dt);
            cfg.tuning.torque_model = model;
            cfg.tuning.encoder = ideal_encoder();
            let report = nominal_report(dt);
            let mut f = KalmanEstimator::new(cfg.clone(), &report).unwrap();
            let m = f.model().clone();
            let mut x = DVector::<f64>::zeros(m.states());
            x[m.torque_index] = tau;
            let kt = report.nominal.torque_constant;
            let (mut worst, mut worst_angle) = (0.0f64, 0.0f64);
            for k in 0..20_000 {
                let t = k as f64 * dt;
                let current = 0.2 * (3.0 * t).sin() + 0.05 * (40.0 * t).cos();
                let s = MeasuredSample {
                    current,
                    angle: x[0],
                    velocity: 0.0,
                };
                let e = f.step(&s);
                if k > 15_000 {
                    worst = worst.max((e.external_torque - tau).abs());
                    for i in 0..3 {
                        worst_angle = worst_angle.max((e.angles[i] - x[1 + i]).abs());
                    }
                }
                x = &m.transition * &x + &m.input * (kt * current);
            }
            eprintln!(
                "{model:?}: worst |τ̂ - τ| = {worst:.3e}, worst angle error {worst_angle:.3e} rad"
            );
            assert!(worst_angle < 1e-8, "{model:?}: angle error {worst_angle}");
            // Rounding only: the angles are ~1 rad, the gains up to ~1e4.
            assert!(worst < 1e-6 * tau, "{model:?}: {worst}");
        }
    }

    #[test]
    fn the_smoother_removes_the_filters_lag_and_narrows_its_sigma() {
        // A torque step through the model itself (noise-free dynamics, a quantized
        // encoder): the filter's torque lags the step, the smoother's does not.
        let dt = 1e-3;
        let chain = three_masses();
        let mut cfg = KalmanConfig::new(chain, dt);
        cfg.tuning.torque_model = TorqueModel::RandomWalk { torque_rate: 0.2 };
        cfg.tuning.encoder.floor_quantization = false;
        let report = nominal_report(dt);
        let mut f = KalmanEstimator::new(cfg.clone(), &report).unwrap();
        let m = f.model().clone();
        let q = cfg.tuning.encoder.step();
        let kt = report.nominal.torque_constant;
        let mut x = DVector::<f64>::zeros(m.states());
        let (mut record, mut truth) = (Vec::new(), Vec::new());
        for k in 0..6000 {
            let t = k as f64 * dt;
            x[m.torque_index] = if t >= 3.0 { 0.01 } else { 0.0 };
            truth.push(x[m.torque_index]);
            let current = 0.2 * (3.0 * t).sin();
            record.push(MeasuredSample {
                current,
                angle: (x[0] / q).round() * q,
                velocity: 0.0,
            });
            x = &m.transition * &x + &m.input * (kt * current);
        }
        let filtered = f.filter(&record);
        let smoothed = f.smooth(&record).unwrap();
        // The filter's torque at k is the one held over [t_{k-1}, t_k); the smoother's
        // the one held over [t_k, t_{k+1}).
        let rms = |e: &dyn Fn(usize) -> f64| {
            ((1000..5999).map(|k| e(k).powi(2)).sum::<f64>() / 4999.0).sqrt()
        };
        let e_f = rms(&|k| filtered[k + 1].external_torque - truth[k]);
        let e_s = rms(&|k| smoothed[k].external_torque - truth[k]);
        // Half the smoothed step is reached before it, half after: centred, no lag.
        let before = smoothed[2990].external_torque;
        let after = smoothed[3010].external_torque;
        eprintln!(
            "torque RMS error: filter {e_f:.3e}, smoother {e_s:.3e}; smoothed 10 ms before/after the step {before:.4}/{after:.4}"
        );
        assert!(e_s < 0.6 * e_f, "smoother {e_s} vs filter {e_f}");
        assert!(after > 0.005 && before < 0.005, "{before} {after}");
        let (sf, ss) = (
            filtered[3000].external_torque_std,
            smoothed[3000].external_torque_std,
        );
        assert!(ss < sf && ss > 0.0, "σ: smoother {ss}, filter {sf}");
        assert!(
            (smoothed[5999].external_torque_std - filtered[5999].external_torque_std).abs()
                < 1e-12 * sf.max(1e-30) + 1e-15
        );
        for i in 0..3 {
            assert!(smoothed[3000].deflection_std[i] < filtered[3000].deflection_std[i]);
        }
        // The time-varying filter is refused.
        cfg.gain = GainMode::TimeVarying;
        let mut tv = KalmanEstimator::new(cfg, &report).unwrap();
        assert!(tv.smooth(&record).is_err());
    }

    /// Simulate the filter's own model with a sine external torque; the main encoder
    /// (on `encoder_dof`) and the extra sensors read the state through quantization
    /// (`counts`) and a deterministic pseudo-noise of `torque_noise` N·m RMS. Returns
    /// the filter's (or smoother's) torque RMS error after the first second, and the
    /// torque's own RMS (the zero baseline).
    fn fused_error(
        encoder_dof: usize,
        extra: &[FusedSensor],
        counts: u64,
        smooth: bool,
    ) -> (f64, f64) {
        let dt = 1e-3;
        let mut cfg = KalmanConfig::new(three_masses(), dt);
        cfg.tuning.encoder.counts_per_rev = Some(counts);
        cfg.tuning.torque_model = TorqueModel::Harmonic {
            frequency: 0.0,
            torque_acceleration: 0.5,
        };
        cfg.encoder_dof = encoder_dof;
        cfg.extra_sensors = extra.to_vec();
        let report = nominal_report(dt);
        let mut f = KalmanEstimator::new(cfg.clone(), &report).unwrap();
        let m = f.model().clone();
        let q = cfg.tuning.encoder.step();
        let kt = report.nominal.torque_constant;
        let mut x = DVector::<f64>::zeros(m.states());
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut noise = || {
            // xorshift64*, uniform on [-√3, √3): unit variance.
            seed ^= seed >> 12;
            seed ^= seed << 25;
            seed ^= seed >> 27;
            let u = (seed.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
            (2.0 * u - 1.0) * 3f64.sqrt()
        };
        let (mut record, mut truth) = (Vec::new(), Vec::new());
        let mut columns = vec![Vec::new(); extra.len()];
        for k in 0..8000 {
            let t = k as f64 * dt;
            x[m.torque_index] = 0.02 * (2.0 * t).sin() + 0.01 * (7.0 * t).cos();
            truth.push(x[m.torque_index]);
            let current = 0.2 * (3.0 * t).sin() + 0.05 * (40.0 * t).cos();
            record.push(MeasuredSample {
                current,
                angle: (x[encoder_dof] / q).floor() * q,
                velocity: 0.0,
            });
            for (j, sensor) in extra.iter().enumerate() {
                let reading = match *sensor {
                    FusedSensor::Encoder { dof, noise, scale } => {
                        let q = noise.step();
                        (scale * x[dof] / q).floor() * q
                    }
                    FusedSensor::LinkTorque {
                        link,
                        noise_std,
                        scale,
                    } => {
                        let c = &cfg.chain;
                        let v0 = 4;
                        scale
                            * (c.stiffness[link - 1] * (x[link - 1] - x[link])
                                + c.damping[link - 1] * (x[v0 + link - 1] - x[v0 + link]))
                            + noise_std * noise()
                    }
                };
                columns[j].push(reading);
            }
            x = &m.transition * &x + &m.input * (kt * current);
        }
        let cols: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
        let out = if smooth {
            let smoothed = f.smooth_with(&record, &cols).unwrap();
            // One forward pass gives both, bit for bit.
            let (filtered, both) = f.filter_and_smooth_with(&record, &cols).unwrap();
            assert_eq!(
                both, smoothed,
                "filter_and_smooth_with: the smoother's estimates"
            );
            assert_eq!(
                filtered,
                f.filter_with(&record, &cols).unwrap(),
                "filter_and_smooth_with: the filter's estimates"
            );
            smoothed
        } else {
            f.filter_with(&record, &cols).unwrap()
        };
        // The filter's torque at k is the one held over [t_{k-1}, t_k); the smoother's
        // the one held over [t_k, t_{k+1}).
        let lag = usize::from(!smooth);
        let range = 1000..7999;
        let len = range.len() as f64;
        let err = range
            .clone()
            .map(|k| (out[k + lag].external_torque - truth[k]).powi(2))
            .sum::<f64>();
        let base = range.map(|k| truth[k].powi(2)).sum::<f64>();
        ((err / len).sqrt(), (base / len).sqrt())
    }

    #[test]
    fn fusing_a_tip_encoder_or_a_link_transducer_beats_the_motor_encoder_alone() {
        let counts = 4096;
        let tip = FusedSensor::Encoder {
            dof: 3,
            noise: EncoderNoise {
                counts_per_rev: Some(counts),
                ..EncoderNoise::default()
            },
            scale: 1.0,
        };
        let transducer = FusedSensor::LinkTorque {
            link: 3,
            noise_std: 1e-3,
            scale: 1.0,
        };
        // Behind a 1:4 reduction: the encoder reads θ/4 (four times finer per model
        // radian), the transducer 4τ (the torque in the slow shaft).
        let geared_tip = FusedSensor::Encoder {
            dof: 3,
            noise: EncoderNoise {
                counts_per_rev: Some(counts),
                ..EncoderNoise::default()
            },
            scale: 0.25,
        };
        let geared_transducer = FusedSensor::LinkTorque {
            link: 3,
            noise_std: 4e-3,
            scale: 4.0,
        };
        let (with_geared_tip, _) = fused_error(0, &[geared_tip], counts, false);
        let (with_geared_link, _) = fused_error(0, &[geared_transducer], counts, false);
        let (motor, base) = fused_error(0, &[], counts, false);
        let (with_tip, _) = fused_error(0, &[tip], counts, false);
        let (with_link, _) = fused_error(0, &[transducer], counts, false);
        let (tip_alone, _) = fused_error(3, &[], counts, false);
        let (motor_s, _) = fused_error(0, &[], counts, true);
        let (with_tip_s, _) = fused_error(0, &[tip], counts, true);
        eprintln!(
            "torque RMS error (zero baseline {base:.3e}): motor {motor:.3e}, + tip encoder {with_tip:.3e}, + link-3 transducer {with_link:.3e}, tip encoder alone {tip_alone:.3e}; smoothed: motor {motor_s:.3e}, + tip {with_tip_s:.3e}"
        );
        // Measured (4096 counts): motor 1.90e-3, + tip 8.06e-4 (0.42×), + transducer
        // 1.18e-3 (0.62×), tip alone 1.18e-3; smoothed motor 7.6e-5, + tip 4.6e-5 (0.61×);
        // the zero baseline 1.53e-2.
        assert!(motor < 0.25 * base, "{motor} vs baseline {base}");
        assert!(with_tip < 0.7 * motor, "{with_tip} vs {motor}");
        assert!(with_link < 0.7 * motor, "{with_link} vs {motor}");
        assert!(tip_alone < 0.16 * base, "{tip_alone} vs baseline {base}");
        assert!(with_tip_s < 0.7 * motor_s, "{with_tip_s} vs {motor_s}");
        // A reading per model unit of 1/4 (or 4) is the same sensor, its noise scaled:
        // the transducer's error is the ungeared one's, the encoder's (quantized at
        // θ/4) the ungeared one's with a quarter of the steps.
        eprintln!("geared: + tip {with_geared_tip:.3e}, + transducer {with_geared_link:.3e}");
        assert!(
            (with_geared_link / with_link - 1.0).abs() < 0.05,
            "{with_geared_link} vs {with_link}"
        );
        assert!(
            with_geared_tip < 0.9 * motor && with_geared_tip > with_tip,
            "{with_geared_tip} vs {with_tip}, motor {motor}"
        );
    }

    #[test]
    fn fused_steady_state_gain_equals_the_converged_time_varying_gain() {
        let dt = 1e-3;
        let mut cfg = KalmanConfig::new(three_masses(), dt);
        cfg.extra_sensors = vec![
            FusedSensor::Encoder {
                dof: 3,
                noise: EncoderNoise::default(),
                scale: 1.0,
            },
            FusedSensor::LinkTorque {
                link: 2,
                noise_std: 1e-3,
                scale: 1.0,
            },
        ];
        cfg.ground_stiffness = vec![0.0, 0.1, 0.0];
        cfg.ground_damping = vec![1e-4, 0.0, 2e-4];
        let report = nominal_report(dt);
        let ss = KalmanEstimator::new(cfg.clone(), &report).unwrap();
        assert_eq!(ss.steady_state_gain().shape(), (ss.model().states(), 3));
        cfg.gain = GainMode::TimeVarying;
        let mut tv = KalmanEstimator::new(cfg, &report).unwrap();
        let s = MeasuredSample::default();
        for _ in 0..40_000 {
            tv.step_with(&s, &[0.0, 0.0]);
        }
        let (k_ss, k_tv) = (ss.steady_state_gain(), tv.gain());
        let rel = (k_ss - k_tv).norm() / k_ss.norm();
        eprintln!("fused: |K_ss - K_tv|/|K_ss| = {rel:.3e}");
        assert!(rel < 1e-6, "{rel}");
    }

    #[test]
    fn ground_terms_enter_the_model_with_their_sign() {
        // One mass on a ground spring, a very soft link: the mass's free oscillation
        // is √(k_g/J); Φ's angle-angle block shows the frequency as cos(ωdt).
        let dt = 1e-3;
        let mut cfg = KalmanConfig::new(ChainParameters::uniform(vec![4e-4], 1e-9, 0.0), dt);
        cfg.ground_stiffness = vec![0.4];
        let f = KalmanEstimator::new(cfg.clone(), &nominal_report(dt)).unwrap();
        let w = (0.4f64 / 4e-4).sqrt();
        let phi = &f.model().transition;
        assert!(
            (phi[(1, 1)] - (w * dt).cos()).abs() < 1e-6,
            "{}",
            phi[(1, 1)]
        );
        cfg.ground_stiffness = vec![-0.4];
        assert!(KalmanEstimator::new(cfg.clone(), &nominal_report(dt)).is_err());
        cfg.ground_stiffness = vec![0.4, 0.1];
        assert!(KalmanEstimator::new(cfg, &nominal_report(dt)).is_err());
    }

    #[test]
    fn refuses_sensors_off_the_chain_and_missing_columns() {
        let dt = 1e-3;
        let report = nominal_report(dt);
        let mut cfg = KalmanConfig::new(three_masses(), dt);
        cfg.encoder_dof = 4;
        assert!(KalmanEstimator::new(cfg.clone(), &report).is_err());
        cfg.encoder_dof = 0;
        for bad in [
            FusedSensor::Encoder {
                dof: 4,
                noise: EncoderNoise::default(),
                scale: 1.0,
            },
            FusedSensor::LinkTorque {
                link: 0,
                noise_std: 1e-3,
                scale: 1.0,
            },
            FusedSensor::LinkTorque {
                link: 4,
                noise_std: 1e-3,
                scale: 1.0,
            },
            FusedSensor::LinkTorque {
                link: 1,
                noise_std: 0.0,
                scale: 1.0,
            },
        ] {
            cfg.extra_sensors = vec![bad];
            assert!(
                KalmanEstimator::new(cfg.clone(), &report).is_err(),
                "{bad:?}"
            );
        }
        cfg.extra_sensors = vec![FusedSensor::LinkTorque {
            link: 1,
            noise_std: 1e-3,
            scale: 1.0,
        }];
        let mut f = KalmanEstimator::new(cfg, &report).unwrap();
        let record = vec![MeasuredSample::default(); 10];
        assert!(f.filter_with(&record, &[]).is_err());
        assert!(f.filter_with(&record, &[&[0.0; 9]]).is_err());
        assert!(f.smooth_with(&record, &[&[0.0; 10]]).is_ok());
    }

    #[test]
    fn discretization_matches_the_continuous_rigid_body() {
        // One mass, very stiff link: Γ of the velocity ≈ dt/(J_m + J_1) after many steps;
        // here check one step of a free motor-plus-mass against the exact ZOH formula
        // for the centroid (which sees no spring): Δθ_c = u dt²/(2 ΣJ).
        let dt = 1e-3;
        let cfg = KalmanConfig::new(ChainParameters::uniform(vec![4e-4], 3.0, 1e-3), dt);
        let f = KalmanEstimator::new(cfg, &nominal_report(dt)).unwrap();
        let m = f.model();
        let (jm, j1) = (2.09e-5, 4e-4);
        let dc = (jm * m.input[0] + j1 * m.input[1]) / (jm + j1);
        let dv = (jm * m.input[2] + j1 * m.input[3]) / (jm + j1);
        assert!(
            (dc / (dt * dt / (2.0 * (jm + j1))) - 1.0).abs() < 1e-9,
            "{dc}"
        );
        assert!((dv / (dt / (jm + j1)) - 1.0).abs() < 1e-9, "{dv}");
    }

    #[test]
    fn refuses_bad_configuration() {
        let dt = 1e-3;
        let chain = ChainParameters::uniform(vec![5e-4], 1.0, 0.0);
        let mut cfg = KalmanConfig::new(chain, dt);
        cfg.external_mass = Some(2);
        assert!(KalmanEstimator::new(cfg.clone(), &nominal_report(dt)).is_err());
        cfg.external_mass = None;
        cfg.tuning.torque_model = TorqueModel::RandomWalk { torque_rate: 0.0 };
        assert!(KalmanEstimator::new(cfg, &nominal_report(dt)).is_err());
    }
}
