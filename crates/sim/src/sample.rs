//! What one control sample yields: the drive's measurements and the full ground truth.
//!
//! Timing convention (the estimators rely on it, see their crate docs):
//! sample `k` is taken at `t_k = k·dt`. The truth is the state at `t_k`.
//! The current command `u_k` is held (zero-order hold) over `[t_k, t_{k+1})`;
//! `measured.current` is the sensor reading of the true motor current at `t_k`
//! (with no current loop that is `u_k`, the current that drives the coming interval).
//! `measured.angle` is the encoder reading of `θ_m(t_k)` (of the body
//! [`crate::Sensors::encoder_dof`] when the encoder sits elsewhere); `measured.velocity` is
//! as configured in [`crate::params::VelocityMeasurement`]. `extra` holds the readings of
//! the extra sensors at `t_k` (from the truth below, a link transducer's torque being
//! the truth link torque just after `t_k`).
//! Accelerations, torques and disturbance parts in the truth are those acting
//! just after `t_k` (with `u_k` and the held external torques applied), so the
//! equations of motion hold exactly on every sample; a contact-stop torque is
//! evaluated at the state at `t_k`. With the rapier engine's lever contact, the
//! external torque on the last mass is the mean contact torque over `[t_k, t_{k+1})`
//! (its impulse over the sample divided by `dt`), held like a signal torque.

/// What a real drive measures at one control sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measured {
    /// Motor current reading, A.
    pub current: f64,
    /// Encoder angle of the motor (or of the body [`crate::Sensors::encoder_dof`]), rad (unwrapped).
    pub angle: f64,
    /// Velocity reading of the motor (or of the body [`crate::Sensors::encoder_dof`]), rad/s.
    pub velocity: f64,
}

/// Ground truth at one control sample. Vectors have one entry per mass (`n`).
///
/// Every quantity is in the physical units of its own body, gears or not
/// ([`crate::Chain::gear_ratios`]): a mass's angle, velocity and acceleration are its own
/// (not referred to the motor), a link torque is the torque in the physical spring, an
/// external or ground torque is the one acting on that mass.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Truth {
    /// Motor angle `θ_m`, rad.
    pub motor_angle: f64,
    /// Motor velocity `θ̇_m`, rad/s.
    pub motor_velocity: f64,
    /// Motor acceleration `θ̈_m`, rad/s².
    pub motor_acceleration: f64,
    /// Current command `u_k`, A.
    pub current_command: f64,
    /// True motor current, A.
    pub current: f64,
    /// Angles `θ_1..θ_n`, rad.
    pub angles: Vec<f64>,
    /// Velocities, rad/s.
    pub velocities: Vec<f64>,
    /// Accelerations, rad/s².
    pub accelerations: Vec<f64>,
    /// Link torques `τ_1..τ_n`, N·m: `τ_i = k_i (θ_{i-1} - θ_i) + B_i (θ̇_{i-1} - θ̇_i)`;
    /// with a gear of ratio `r_i` on link `i`, `τ_i = k_i (θ_{i-1}/r_i - θ_i) + B_i (θ̇_{i-1}/r_i - θ̇_i)`
    /// (the torque in the physical spring).
    pub link_torques: Vec<f64>,
    /// Reflected torque: the load torque on the motor, `τ_ref = τ_1 / r_1` (`= τ_1` without a
    /// gear on link 1; 0 for `n = 0`), N·m.
    pub reflected_torque: f64,
    /// External torque on each mass (signals and contact stops), N·m.
    pub external_torques: Vec<f64>,
    /// Torque of each mass's ground spring-damper ([`crate::Chain::ground`]),
    /// `-(k_g θ_i + c_g θ̇_i)`, N·m; 0 without ground terms.
    pub ground_torques: Vec<f64>,
    /// Electromagnetic motor torque `τ_m` (mean + ripple + cogging), N·m.
    pub motor_torque: f64,
    /// Parts of the actuator disturbance, N·m.
    pub actuator: ActuatorTruth,
}

impl Truth {
    /// Every quantity 0, sized for `masses` masses (what the simulator fills each sample).
    pub(crate) fn zeroed(masses: usize) -> Self {
        let zeros = || vec![0.0; masses];
        Self {
            angles: zeros(),
            velocities: zeros(),
            accelerations: zeros(),
            link_torques: zeros(),
            external_torques: zeros(),
            ground_torques: zeros(),
            ..Self::default()
        }
    }
}

/// The actuator-only part of the disturbance, term by term (all N·m), with
/// `τ_par = inertia_mismatch + friction - (torque_constant_error + ripple + cogging)`
/// and `τ_dis = k_to i - J_mo θ̈_m = τ_ref + τ_par` (Ohnishi's sign convention).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorTruth {
    /// `(J_m - J_mo) θ̈_m`.
    pub inertia_mismatch: f64,
    /// `(k_t - k_to) i`.
    pub torque_constant_error: f64,
    /// `k_t i Σ_h (a_h cos hθ_e + b_h sin hθ_e)`.
    pub ripple: f64,
    /// `Σ_h (c_h cos hθ_m + d_h sin hθ_m)`.
    pub cogging: f64,
    /// `τ_f(θ̇_m)` (viscous + Coulomb).
    pub friction: f64,
    /// `τ_par`, the sum above with its signs.
    pub parameter_variation: f64,
    /// `τ_dis = τ_ref + τ_par`.
    pub total_disturbance: f64,
}

/// One control sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sample {
    /// Sample index `k`.
    pub index: u64,
    /// Sample time `t_k = k·dt`, s.
    pub time: f64,
    /// What the drive measures.
    pub measured: Measured,
    /// One reading per extra sensor ([`crate::SimConfig::extra_sensors`]), in order:
    /// an encoder's angle (rad) or a link transducer's torque (N·m). Empty (default) without.
    pub extra: Vec<f64>,
    /// Ground truth.
    pub truth: Truth,
}
