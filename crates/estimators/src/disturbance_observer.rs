//! Disturbance observer (paper eq. 8/13), streaming.
//!
//! `τ̂_dis = Q[k_to i_m - J_mo θ̈_m]`, which in continuous time is eq. 13,
//! `Q[k_to i_m + g J_mo θ̇_m] - g J_mo θ̇_m`, up to the sign (module [`crate`]
//! docs: `τ_dis = -d`). In discrete time the acceleration is the second
//! difference of the aligned stream ([`crate::sample`]); it never leaves the
//! filter, and the filter's gain on it falls to `≈ g² dt/6 · J_mo` at Nyquist,
//! so no differentiated signal is amplified.
//!
//! The observer also returns the motor angle, velocity and acceleration through
//! the same `Q`, since everything downstream compares against `τ̂_dis` and must
//! carry the same lag.

use crate::error::{EstimatorError, positive};
use crate::filters::LowPass;
use crate::sample::{AlignedSample, MeasuredSample, SampleAligner, SampleTiming};

/// The actuator model the estimators are told (datasheet values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalActuator {
    /// Nominal rotor inertia `J_mo`, kg·m² (> 0). Paper Table I: 2.09e-5.
    pub inertia: f64,
    /// Nominal torque constant `k_to`, N·m/A (> 0). Paper Table I: 0.0406.
    pub torque_constant: f64,
}

impl NominalActuator {
    /// The paper's Table I actuator: `J_mo = 2.09e-5` kg·m², `k_to = 0.0406` N·m/A.
    pub const PAPER_TABLE1: Self = Self {
        inertia: 2.09e-5,
        torque_constant: 0.0406,
    };

    pub(crate) fn validate(&self) -> Result<(), EstimatorError> {
        for (name, v) in [
            ("nominal inertia", self.inertia),
            ("nominal torque constant", self.torque_constant),
        ] {
            positive(name, v)?;
        }
        Ok(())
    }
}

/// Configuration shared by the DOB and the reflected-torque observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverConfig {
    /// Nominal actuator.
    pub nominal: NominalActuator,
    /// Bandwidth `g` of `Q`, rad/s (> 0). Paper: `g_dist = 100`.
    pub bandwidth: f64,
    /// Control sample period `dt`, s (> 0).
    pub sample_period: f64,
    /// Sampling convention of the measured stream.
    pub timing: SampleTiming,
}

impl ObserverConfig {
    /// Paper Table I actuator and `g = 100` rad/s at the given sample period, default timing.
    pub fn paper(sample_period: f64) -> Self {
        Self {
            nominal: NominalActuator::PAPER_TABLE1,
            bandwidth: 100.0,
            sample_period,
            timing: SampleTiming::default(),
        }
    }

    pub(crate) fn validate(&self) -> Result<(), EstimatorError> {
        self.nominal.validate()?;
        LowPass::new(self.bandwidth, self.sample_period).map(|_| ())
    }
}

/// One DOB output; every value refers to `t_{k-1}` (see [`SampleAligner`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DisturbanceEstimate {
    /// `τ̂_dis = Q[k_to i - J_mo θ̈_m]`, N·m.
    pub disturbance: f64,
    /// `Q[θ_m]`, rad.
    pub motor_angle: f64,
    /// `Q[θ̇_m]`, rad/s.
    pub motor_velocity: f64,
    /// `Q[θ̈_m]` (= `Q[s θ̇_m]`), rad/s².
    pub motor_acceleration: f64,
    /// The aligned raw measurements the filters were fed.
    pub aligned: AlignedSample,
}

/// The disturbance observer (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceObserver {
    config: ObserverConfig,
    aligner: SampleAligner,
    q_dis: LowPass,
    q_angle: LowPass,
    q_velocity: LowPass,
    q_accel: LowPass,
}

impl DisturbanceObserver {
    /// Build the observer; refuses non-positive parameters.
    pub fn new(config: ObserverConfig) -> Result<Self, EstimatorError> {
        config.validate()?;
        let q = LowPass::new(config.bandwidth, config.sample_period)?;
        Ok(Self {
            config,
            aligner: SampleAligner::new(config.timing, config.sample_period),
            q_dis: q.clone(),
            q_angle: q.clone(),
            q_velocity: q.clone(),
            q_accel: q,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ObserverConfig {
        &self.config
    }

    /// The low-pass `Q` every output carries (fresh state), to filter a reference signal the same way.
    pub fn q(&self) -> LowPass {
        let mut q = self.q_dis.clone();
        q.reset();
        q
    }

    /// Raw (unfiltered) disturbance `k_to i - J_mo θ̈` of one aligned sample, N·m.
    #[inline]
    pub fn raw_disturbance(&self, a: &AlignedSample) -> f64 {
        self.config.nominal.torque_constant * a.current
            - self.config.nominal.inertia * a.acceleration
    }

    /// Take sample `k`; return the estimate at `t_{k-1}`. No allocation.
    #[inline]
    pub fn step(&mut self, sample: &MeasuredSample) -> DisturbanceEstimate {
        let a = self.aligner.step(sample);
        let raw = self.raw_disturbance(&a);
        DisturbanceEstimate {
            disturbance: self.q_dis.step(raw),
            motor_angle: self.q_angle.step(a.angle),
            motor_velocity: self.q_velocity.step(a.velocity),
            motor_acceleration: self.q_accel.step(a.acceleration),
            aligned: a,
        }
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.aligner.reset();
        self.q_dis.reset();
        self.q_angle.reset();
        self.q_velocity.reset();
        self.q_accel.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simulate a rigid motor `J θ̈ = k_t i - d(t)` exactly between samples
    /// (piecewise-constant current and disturbance), backward-difference velocity.
    #[test]
    fn step_disturbance_estimate_follows_one_minus_exp() {
        let dt = 1e-4;
        let cfg = ObserverConfig::paper(dt);
        let (j, kt, g) = (
            cfg.nominal.inertia,
            cfg.nominal.torque_constant,
            cfg.bandwidth,
        );
        let mut dob = DisturbanceObserver::new(cfg).unwrap();
        let d0 = 0.01; // N·m load step at t = t_s
        let t_s = 0.05;
        let (mut th, mut om) = (0.0f64, 0.0f64);
        let mut th_prev = 0.0;
        let mut worst = 0.0f64;
        for k in 0..5000usize {
            let t = k as f64 * dt;
            // Arbitrary current, zero at t = 0: the observer assumes equilibrium before the first sample.
            let i = 0.3 * (7.0 * t).sin() + 0.1 * (1.0 - (30.0 * t).cos());
            let v = (th - th_prev) / dt;
            let est = dob.step(&MeasuredSample {
                current: i,
                angle: th,
                velocity: v,
            });
            // Estimate refers to t_{k-1}; the disturbance acts from t_s on (τ_dis = +d).
            let t_est = t - dt;
            if k > 2 {
                let expect = if t_est < t_s {
                    0.0
                } else {
                    d0 * (1.0 - (-g * (t_est - t_s)).exp())
                };
                worst = worst.max((est.disturbance - expect).abs() / d0);
            }
            // Advance the exact plant over [t, t+dt): the load steps exactly at a sample.
            let d = if t >= t_s - 1e-12 { d0 } else { 0.0 };
            let acc = (kt * i - d) / j;
            th_prev = th;
            th += om * dt + 0.5 * acc * dt * dt;
            om += acc * dt;
        }
        eprintln!("DOB step: worst deviation from 1 - e^(-g t) = {worst:.3e} of the step");
        assert!(worst < 0.01, "worst relative deviation {worst}");
    }
}
