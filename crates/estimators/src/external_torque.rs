//! External torque (paper eq. 37) and the rigid baseline.
//!
//! - From the chain: `τ̂_ext = Σ J_i θ̂̈_i - τ̂_ref`. By the chain recursion
//!   `τ_{i+1} = τ_i - J_i θ̈_i` this telescopes to `J_n θ̂̈_n - τ̂_n`, which is
//!   how [`crate::flexible_motion_observer::FlexibleMotionObserver`] computes it
//!   (with every term at the common lag `Q·P^{2n}`); [`chain_external_torque`]
//!   reads it off a [`ChainEstimate`].
//! - The **rigid baseline** `τ̂_ext = ΣJ Q[θ̈_m] - τ̂_ref` treats the chain as one
//!   rigid body moving with the motor: right below the first mode, wrong above.
//!   It is what the observer chain buys (lag `Q`).

use crate::error::{EstimatorError, positive};
use crate::flexible_motion_observer::ChainEstimate;
use crate::reflected_torque_observer::ReflectedTorqueEstimate;

/// The external-torque estimate of eq. 37 from a chain estimate, N·m.
pub fn chain_external_torque(chain: &ChainEstimate) -> f64 {
    chain.external_torque
}

/// The rigid baseline `ΣJ Q[θ̈_m] - τ̂_ref`, streaming.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBaseline {
    total_inertia: f64,
}

impl RigidBaseline {
    /// Baseline for a chain of total inertia `ΣJ` (kg·m², > 0).
    pub fn new(total_inertia: f64) -> Result<Self, EstimatorError> {
        positive("total inertia", total_inertia)?;
        Ok(Self { total_inertia })
    }

    /// One sample: `ΣJ Q[θ̈_m] - τ̂_ref`, N·m (both terms carry the lag `Q`). Stateless.
    #[inline]
    pub fn step(&mut self, r: &ReflectedTorqueEstimate) -> f64 {
        self.total_inertia * r.dob.motor_acceleration - r.reflected_torque
    }

    /// Nothing to forget (the baseline is stateless); present for the common shape.
    pub fn reset(&mut self) {}
}
