//! Rigid-motion estimate (paper eq. 24-26), offline.
//!
//! With no external torque, the chain's sum equation `Σ J_i θ̈_i = τ_ref` gives
//!
//! ```text
//! θ̂_c(t) = (1/ΣJ) ∬ τ̂_ref + c1 t + c2,
//! ```
//!
//! the **inertia-weighted centroid** `θ_c = Σ J_i θ_i / ΣJ` of the chain (not
//! `θ_1`: the paper's eq. 25 identifies the two, which holds only for a rigid
//! chain). The relation itself holds at every frequency; what needs the rigid
//! band is the stiffness fit that compares `θ̂_c` with `θ_m`
//! ([`crate::stiffness_identification`]), which also solves `c1, c2` jointly
//! with `k, B`. The double integral uses the trapezoidal rule, whose frequency
//! response has no phase error (a rectangle rule's half-sample phase error is
//! as large as the deflection being measured).

use crate::error::{EstimatorError, positive};
use crate::filters::TrapezoidalIntegrator;

/// `(1/ΣJ)∫τ̂_ref` and `(1/ΣJ)∬τ̂_ref` over a record, both starting at zero
/// (the integration constants are not included).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidMotion {
    /// `(1/ΣJ)∬τ̂_ref`, rad (one entry per sample).
    pub angle: Vec<f64>,
    /// `(1/ΣJ)∫τ̂_ref`, rad/s.
    pub velocity: Vec<f64>,
    /// Sample period, s.
    pub sample_period: f64,
}

impl RigidMotion {
    /// Integrate a reflected-torque record (N·m, one entry per sample at `dt`)
    /// for a chain of total inertia `ΣJ` (kg·m², > 0).
    pub fn integrate(
        reflected_torque: &[f64],
        total_inertia: f64,
        dt: f64,
    ) -> Result<Self, EstimatorError> {
        positive("total inertia", total_inertia)?;
        let acc: Vec<f64> = reflected_torque.iter().map(|t| t / total_inertia).collect();
        let velocity = TrapezoidalIntegrator::integrate(&acc, dt)?;
        let angle = TrapezoidalIntegrator::integrate(&velocity, dt)?;
        Ok(Self {
            angle,
            velocity,
            sample_period: dt,
        })
    }

    /// `θ̂_c = ∬ + c1 t + c2` and `θ̂̇_c = ∫ + c1` with the given constants (`t = 0` at the first sample).
    pub fn with_constants(&self, c1: f64, c2: f64) -> (Vec<f64>, Vec<f64>) {
        let angle = self
            .angle
            .iter()
            .enumerate()
            .map(|(k, a)| a + c1 * k as f64 * self.sample_period + c2)
            .collect();
        let velocity = self.velocity.iter().map(|v| v + c1).collect();
        (angle, velocity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integral_of_rigid_torque_recovers_the_motion() {
        let (dt, j, w) = (1e-3, 2.0, 1.5);
        // θ = sin(w t) + 0.3 t + 0.1 → τ = -J w² sin(w t).
        let tau: Vec<f64> = (0..5000)
            .map(|k| -j * w * w * (w * k as f64 * dt).sin())
            .collect();
        let r = RigidMotion::integrate(&tau, j, dt).unwrap();
        // ∬ from 0 with zero constants: sin(wt) - w t; add c1 = w + 0.3, c2 = 0.1.
        let (a, v) = r.with_constants(w + 0.3, 0.1);
        for k in (0..5000).step_by(97) {
            let t = k as f64 * dt;
            assert!((a[k] - ((w * t).sin() + 0.3 * t + 0.1)).abs() < 1e-5, "{k}");
            assert!((v[k] - (w * (w * t).cos() + 0.3)).abs() < 1e-5, "{k}");
        }
    }
}
