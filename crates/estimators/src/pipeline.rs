//! The whole streaming chain: DOB → reflected torque → chain observers →
//! external torque (and the rigid baseline), one [`MeasuredSample`] at a time.

use crate::actuator_identification::ActuatorReport;
use crate::disturbance_observer::ObserverConfig;
use crate::error::EstimatorError;
use crate::external_torque::RigidBaseline;
use crate::filters::Differentiator;
use crate::flexible_motion_observer::{
    ChainEstimate, ChainInput, ChainParameters, FlexibleMotionObserver,
};
use crate::reflected_torque_observer::{ReflectedTorqueEstimate, ReflectedTorqueObserver};
use crate::sample::MeasuredSample;

/// Everything the pipeline needs besides the actuator report.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// Nominal actuator, `Q`, sample period, timing (as in the identification).
    pub observer: ObserverConfig,
    /// The chain (inertias known; `k, B` from [`crate::stiffness_identification`] or known).
    pub chain: ChainParameters,
    /// The chain's differentiator (causal).
    pub differentiator: Differentiator,
}

/// One pipeline output; every value refers to `t_{k-1}` (one sample latency).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Estimate {
    /// Reflected torque, DOB and `Q`-filtered motor signals.
    pub reflected: ReflectedTorqueEstimate,
    /// Every mass's angle, velocity, acceleration, link torque (lags: see `flexible_motion_observer`).
    pub chain: ChainEstimate,
    /// `τ̂_ext` (eq. 37), N·m, lag `Q·P^{2n}`.
    pub external_torque: f64,
    /// Rigid baseline `ΣJ Q[θ̈_m] - τ̂_ref`, N·m, lag `Q`.
    pub rigid_baseline: f64,
}

/// The streaming estimator (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Pipeline {
    reflected: ReflectedTorqueObserver,
    chain: FlexibleMotionObserver,
    baseline: RigidBaseline,
    estimate: Estimate,
}

impl Pipeline {
    /// Build the pipeline.
    pub fn new(config: PipelineConfig, report: &ActuatorReport) -> Result<Self, EstimatorError> {
        let reflected = ReflectedTorqueObserver::new(config.observer, report)?;
        let baseline = RigidBaseline::new(config.chain.total_inertia())?;
        let n = config.chain.len();
        let chain = FlexibleMotionObserver::new(
            config.chain,
            config.differentiator,
            config.observer.sample_period,
        )?;
        let estimate = Estimate {
            chain: chain.estimate().clone(),
            ..Estimate::default()
        };
        debug_assert_eq!(estimate.chain.angles.len(), n);
        Ok(Self {
            reflected,
            chain,
            baseline,
            estimate,
        })
    }

    /// The reflected torque observer.
    pub fn reflected_torque_observer(&self) -> &ReflectedTorqueObserver {
        &self.reflected
    }

    /// The chain observer (for its reference filters).
    pub fn chain_observer(&self) -> &FlexibleMotionObserver {
        &self.chain
    }

    /// Take sample `k`; return the estimate at `t_{k-1}`. No allocation.
    #[inline]
    pub fn step(&mut self, sample: &MeasuredSample) -> &Estimate {
        let r = self.reflected.step(sample);
        let c = self.chain.step(&ChainInput {
            motor_angle: r.dob.motor_angle,
            reflected_torque: r.reflected_torque,
        });
        let e = &mut self.estimate;
        e.chain.angles.copy_from_slice(&c.angles);
        e.chain.velocities.copy_from_slice(&c.velocities);
        e.chain.accelerations.copy_from_slice(&c.accelerations);
        e.chain.link_torques.copy_from_slice(&c.link_torques);
        e.chain.external_torque = c.external_torque;
        e.external_torque = c.external_torque;
        e.rigid_baseline = self.baseline.step(&r);
        e.reflected = r;
        &self.estimate
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.reflected.reset();
        self.chain.reset();
        self.baseline.reset();
        self.estimate.external_torque = 0.0;
        self.estimate.rigid_baseline = 0.0;
    }
}
