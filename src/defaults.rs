//! The defaults of scenario and rig files, defined once. Each field's doc on the file
//! types links here, the validators apply these and nothing else, and the README's
//! scenario-format section states the same values.

/// `identification.actuator.settle_s`: phase 1's settling time before the fit, s.
pub const ACTUATOR_SETTLE_S: f64 = 0.5;
/// `identification.chain.settle_s`: phase 2's settling time before the fit, s.
pub const CHAIN_SETTLE_S: f64 = 1.0;
/// `run.settle_s` of a rig file: the main run's settling window before the metrics, s.
pub const RUN_SETTLE_S: f64 = 1.0;
/// `log.sample_tolerance`: the accepted relative sampling jitter `|Δt - T| / T`.
pub const LOG_SAMPLE_TOLERANCE: f64 = 0.01;

/// `identification.fullband.period_s`: the multisine's period, s.
pub const FULLBAND_PERIOD_S: f64 = 10.0;
/// `identification.fullband.periods`: periods recorded after settling.
pub const FULLBAND_PERIODS: usize = 3;
/// `identification.fullband.peak_current_a`: the multisine's peak current, A.
pub const FULLBAND_PEAK_CURRENT_A: f64 = 0.5;
/// `identification.fullband.resonance_span`: relative width of the band of lines around
/// each expected resonance.
pub const FULLBAND_RESONANCE_SPAN: f64 = 0.2;
/// `identification.fullband.lines_per_resonance`: lines in each resonance band.
pub const FULLBAND_LINES_PER_RESONANCE: usize = 15;

/// `plant.actuator.pole_pairs`.
pub const POLE_PAIRS: u32 = 4;
/// `plant.actuator.coulomb_velocity_scale_rad_per_s` and the model's: `ω_s` of
/// `tanh(θ̇/ω_s)`, rad/s.
pub const COULOMB_VELOCITY_SCALE_RAD_PER_S: f64 = 0.01;

/// `estimators.bandwidth_rad_per_s`: the DOB / Q bandwidth `g` (paper Table I), rad/s.
pub const ESTIMATOR_BANDWIDTH_RAD_PER_S: f64 = 100.0;
/// `estimators.differentiator`: a filtered derivative of this bandwidth, rad/s.
pub const DIFFERENTIATOR_BANDWIDTH_RAD_PER_S: f64 = 300.0;
/// `estimators.kalman.torque_acceleration_nm_per_s2`: RMS torque acceleration of the
/// constant-rate and harmonic models, N·m/s².
pub const KALMAN_TORQUE_ACCELERATION_NM_PER_S2: f64 = 1.0;
/// `estimators.kalman.torque_rate_nm_per_s`: RMS rate of the random walk, N·m/s.
pub const KALMAN_TORQUE_RATE_NM_PER_S: f64 = 0.5;
/// `estimators.kalman.model_torque_std_nm`: unmodelled torque on every body, N·m RMS per
/// sample.
pub const KALMAN_MODEL_TORQUE_STD_NM: f64 = 1e-5;
