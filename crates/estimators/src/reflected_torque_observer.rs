//! Reflected torque observer (paper eq. 22/23), streaming.
//!
//! `τ̂_ref = τ̂_dis - Q[φ]ᵀ p̂` with `p̂` from [`ActuatorReport`] and the
//! regressors filtered by the same `Q` as in the identification. By linearity
//! this is one filter on `k_to i - J_mo θ̈ - φᵀp̂`, which is how it is computed
//! (the paper's eq. 23 adds a second low-pass `G(s)` on top of `τ̂_dis`; with
//! `G = Q` already applied once, a second pass would leave `τ̂_dis` and `Q[φ]`
//! with different lags, so it is not used).

use crate::actuator_identification::{ActuatorReport, Regressor};
use crate::disturbance_observer::{DisturbanceEstimate, DisturbanceObserver, ObserverConfig};
use crate::error::EstimatorError;
use crate::filters::LowPass;
use crate::sample::{AlignedSample, MeasuredSample};

/// One reflected-torque observer output; every value refers to `t_{k-1}`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReflectedTorqueEstimate {
    /// `τ̂_ref`, N·m (in the anchor's scale).
    pub reflected_torque: f64,
    /// `Q[τ_par]`, the identified actuator-only part, N·m.
    pub parameter_variation: f64,
    /// The DOB output and the `Q`-filtered motor signals.
    pub dob: DisturbanceEstimate,
}

/// The parameter-variation model compiled for speed: one `sin_cos` per harmonic.
#[derive(Debug, Clone, PartialEq)]
struct CompiledModel {
    c_acc: f64,
    c_vel: f64,
    c_cur: f64,
    c_one: f64,
    coulomb: Vec<(f64, f64)>,
    /// (angle multiplier, cos coefficient, sin coefficient, multiplied by current?)
    harmonics: Vec<(f64, f64, f64, bool)>,
}

impl CompiledModel {
    fn new(report: &ActuatorReport) -> Self {
        let mut m = Self {
            c_acc: 0.0,
            c_vel: 0.0,
            c_cur: 0.0,
            c_one: 0.0,
            coulomb: Vec::new(),
            harmonics: Vec::new(),
        };
        let p = report.basis.pole_pairs as f64;
        let mut add_h = |mult: f64, c: f64, s: f64, cur: bool| {
            if let Some(h) = m.harmonics.iter_mut().find(|h| h.0 == mult && h.3 == cur) {
                h.1 += c;
                h.2 += s;
            } else {
                m.harmonics.push((mult, c, s, cur));
            }
        };
        let mut lin = (0.0, 0.0, 0.0, 0.0);
        let mut coulomb = Vec::new();
        for (r, &c) in report.basis.regressors.iter().zip(&report.coefficients) {
            match *r {
                Regressor::InertiaMismatch => lin.0 += c,
                Regressor::ViscousFriction => lin.1 += c,
                Regressor::TorqueConstantError => lin.2 -= c,
                Regressor::Offset => lin.3 += c,
                Regressor::CoulombFriction { velocity_scale } => {
                    coulomb.push((c, 1.0 / velocity_scale))
                }
                Regressor::RippleCos { order } => add_h(order as f64 * p, -c, 0.0, true),
                Regressor::RippleSin { order } => add_h(order as f64 * p, 0.0, -c, true),
                Regressor::CoggingCos { order } => add_h(order as f64, -c, 0.0, false),
                Regressor::CoggingSin { order } => add_h(order as f64, 0.0, -c, false),
            }
        }
        (m.c_acc, m.c_vel, m.c_cur, m.c_one) = lin;
        m.coulomb = coulomb;
        m
    }

    #[inline]
    fn eval(&self, a: &AlignedSample) -> f64 {
        let mut y = self.c_acc * a.acceleration
            + self.c_vel * a.velocity
            + self.c_cur * a.current
            + self.c_one;
        for &(c, inv_ws) in &self.coulomb {
            y += c * (a.velocity * inv_ws).tanh();
        }
        for &(mult, cc, cs, cur) in &self.harmonics {
            let (s, co) = (mult * a.angle).sin_cos();
            let h = cc * co + cs * s;
            y += if cur { a.current * h } else { h };
        }
        y
    }
}

/// The reflected torque observer (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ReflectedTorqueObserver {
    dob: DisturbanceObserver,
    model: CompiledModel,
    q_ref: LowPass,
    q_par: LowPass,
}

impl ReflectedTorqueObserver {
    /// Observer using `report`'s model; `config` must match the identification's
    /// `Q`, nominal actuator and timing (checked: an error otherwise).
    pub fn new(config: ObserverConfig, report: &ActuatorReport) -> Result<Self, EstimatorError> {
        if report.observer.nominal != config.nominal || report.observer.timing != config.timing {
            return Err(EstimatorError::InvalidChain(
                "the actuator report was identified with another nominal actuator or sample timing"
                    .into(),
            ));
        }
        let dob = DisturbanceObserver::new(config)?;
        let q = dob.q();
        Ok(Self {
            dob,
            model: CompiledModel::new(report),
            q_ref: q.clone(),
            q_par: q,
        })
    }

    /// The observer configuration.
    pub fn config(&self) -> &ObserverConfig {
        self.dob.config()
    }

    /// The low-pass `Q` the outputs carry (fresh state).
    pub fn q(&self) -> LowPass {
        self.dob.q()
    }

    /// Take sample `k`; return the estimate at `t_{k-1}`. No allocation.
    #[inline]
    pub fn step(&mut self, sample: &MeasuredSample) -> ReflectedTorqueEstimate {
        let dob = self.dob.step(sample);
        let par = self.model.eval(&dob.aligned);
        let raw = self.dob.raw_disturbance(&dob.aligned);
        ReflectedTorqueEstimate {
            reflected_torque: self.q_ref.step(raw - par),
            parameter_variation: self.q_par.step(par),
            dob,
        }
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.dob.reset();
        self.q_ref.reset();
        self.q_par.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actuator_identification::{ActuatorIdentification, Basis};

    #[test]
    fn compiled_model_equals_report_evaluation() {
        let obs = ObserverConfig::paper(1e-4);
        let mut rep = ActuatorReport::nominal(obs);
        rep.basis = Basis::paper()
            .with_coulomb(0.3)
            .with_ripple(6, 4)
            .with_cogging(2)
            .with(Regressor::Offset);
        rep.coefficients = vec![1e-3, 2e-5, 3e-6, 4e-4, 5e-4, -6e-4, 7e-5, 8e-5, 9e-5];
        rep.standard_errors = vec![0.0; 9];
        rep.fixed = vec![false; 9];
        let m = CompiledModel::new(&rep);
        for k in 0..50 {
            let x = k as f64 * 0.37;
            let a = AlignedSample {
                current: x.sin(),
                angle: 3.0 * x,
                velocity: x.cos(),
                acceleration: 40.0 * x.sin(),
            };
            assert!((m.eval(&a) - rep.parameter_variation(&a)).abs() < 1e-15);
        }
        let _ = ActuatorIdentification::new(obs, Basis::paper());
    }

    #[test]
    fn nominal_report_gives_the_dob_estimate() {
        let obs = ObserverConfig::paper(1e-4);
        let mut o = ReflectedTorqueObserver::new(obs, &ActuatorReport::nominal(obs)).unwrap();
        for k in 0..100 {
            let x = k as f64 * 1e-3;
            let e = o.step(&MeasuredSample {
                current: x.sin(),
                angle: x,
                velocity: x.cos(),
            });
            assert!((e.reflected_torque - e.dob.disturbance).abs() < 1e-15);
        }
    }
}
