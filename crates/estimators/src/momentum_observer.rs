//! Generalized momentum observer on the rigid chain (the robotics baseline), streaming.
//!
//! What a robotics user runs today for sensorless external torque: take the
//! whole drive as one rigid body of inertia `J_tot = J_m + ΣJ_i` turning with the
//! motor, its momentum `p = J_tot θ̇_m`, and compare it with the integral of the
//! torque the motor applies:
//!
//! ```text
//! first order:   r = K (p - p(0) - ∫ (u + r) dt)             r = K/(s+K) · τ_ext
//! second order:  ṙ = ω² (p - p̂),  p̂̇ = u + r + 2ζω (p - p̂)   r = ω²/(s²+2ζωs+ω²) · τ_ext
//! u = k_to i - τ̂_par,nl                                       (the actuator model, [`ActuatorReport`])
//! ```
//!
//! `r` is the external torque in the chain's sign (positive drives the chain
//! forward, as the simulator's `external_torque`); it is right below the chain's
//! first mode and wrong above it, like [`crate::external_torque::RigidBaseline`].
//!
//! # Discretization
//!
//! The first-order observer is `Q_K[J_tot θ̈_m - u]` with `Q_K = K/(s+K)`: an
//! identity of the continuous equations (`r = K(p - p̂)` and `p̂̇ = u + r` give
//! `ṙ + K r = K(ṗ - u)`). It is computed that way, with the disturbance
//! observer's exact discretization of `Q` for piecewise-linear signals on the
//! aligned samples ([`crate::sample`]; the second difference of the encoder never
//! leaves the filter, so no differentiated signal is amplified). That makes it
//! the rigid baseline with its own bandwidth `K` instead of the paper's `g`: the
//! two differ only in the gain and in the order. The second-order variant is
//! the critically damped one (`ζ = 1`): a second `Q_K` after the first, so its
//! response to a torque step has no overshoot and its noise falls off as `1/ω²`.
//!
//! # Choosing the gain
//!
//! The rigid assumption holds below the first mode `ω_1` of the chain with a
//! free motor ([`crate::fullband_identification::chain_resonances`] of the
//! model the engineer wrote down); above it the observer reads the chain's
//! modal oscillation as an external torque, and sensor noise grows with the
//! gain. [`MomentumObserver::suggested_gain`] is `ω_1 / 3` (first order) or
//! `ω_1` (second order, which passes half of the mode at `ω_1` and falls off
//! twice as steeply above it), capped at a fifth of the Nyquist rate: a rule
//! from the model alone, stated so the baseline is tuned, not a strawman. Any
//! gain can be given instead. Measured on the Table I chain (`ω_1` = 52 rad/s)
//! with a 2 rad/s tip sine, external-torque NRMSE over `K` = 5..100 rad/s:
//!
//! | sensors | first order: rule (K = 17) | first order: best K | second order: rule (K = 52) | second order: best K |
//! |---|---|---|---|---|
//! | ideal, 10 kHz | 12 % | 9.1 % (K = 30) | 8.7 % | 8.0 % (K = 100) |
//! | `lab`, 1 kHz | 13 % | 11 % (K = 30) | 8.8 % | 8.3 % (K = 100) |
//! | `coarse` | 34 % | 27 % (K = 10) | 9.6 % | 9.6 % (K = 50) |
//!
//! # Timing
//!
//! Like the other streaming observers, the estimate returned for sample `k`
//! refers to `t_{k-1}`.

use crate::actuator_identification::ActuatorReport;
use crate::disturbance_observer::ObserverConfig;
use crate::error::{EstimatorError, positive};
use crate::filters::LowPass;
use crate::reflected_torque_observer::ReflectedTorqueObserver;
use crate::sample::MeasuredSample;

/// The observer's order (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MomentumOrder {
    /// `K/(s+K)`.
    First,
    /// `K²/(s+K)²` (critically damped second order).
    Second,
}

impl MomentumOrder {
    /// The divisor of the first mode in [`MomentumObserver::suggested_gain`].
    const fn mode_divisor(self) -> f64 {
        match self {
            MomentumOrder::First => 3.0,
            MomentumOrder::Second => 1.0,
        }
    }
}

/// The generalized momentum observer (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MomentumObserver {
    reflected: ReflectedTorqueObserver,
    chain_inertia: f64,
    second: Option<LowPass>,
}

impl MomentumObserver {
    /// The observer with gain `gain` (rad/s, > 0; `K` or `ω`) for a chain of
    /// total inertia `ΣJ_i` (kg·m², > 0, without the rotor: the rotor's inertia
    /// comes from the actuator model). `observer` supplies the nominal actuator,
    /// the sample period and the timing; its bandwidth is replaced by `gain`.
    pub fn new(
        observer: ObserverConfig,
        actuator: &ActuatorReport,
        chain_inertia: f64,
        gain: f64,
        order: MomentumOrder,
    ) -> Result<Self, EstimatorError> {
        positive("momentum observer gain", gain)?;
        positive("chain inertia", chain_inertia)?;
        let config = ObserverConfig {
            bandwidth: gain,
            ..observer
        };
        let reflected = ReflectedTorqueObserver::new(config, actuator)?;
        let second = match order {
            MomentumOrder::First => None,
            MomentumOrder::Second => Some(LowPass::new(gain, config.sample_period)?),
        };
        Ok(Self {
            reflected,
            chain_inertia,
            second,
        })
    }

    /// The gain the module docs' rule picks for a chain whose first free-motor
    /// mode is `first_mode` (rad/s, > 0), capped at a fifth of the Nyquist rate
    /// of `sample_period` (s, > 0).
    pub fn suggested_gain(
        first_mode: f64,
        order: MomentumOrder,
        sample_period: f64,
    ) -> Result<f64, EstimatorError> {
        positive("first mode", first_mode)?;
        positive("sample period", sample_period)?;
        let nyquist = std::f64::consts::PI / sample_period;
        Ok((first_mode / order.mode_divisor()).min(nyquist / 5.0))
    }

    /// The gain, rad/s.
    pub fn gain(&self) -> f64 {
        self.reflected.config().bandwidth
    }

    /// The order.
    pub fn order(&self) -> MomentumOrder {
        if self.second.is_some() {
            MomentumOrder::Second
        } else {
            MomentumOrder::First
        }
    }

    /// Take sample `k`; return the external torque at `t_{k-1}`, N·m. No allocation.
    #[inline]
    pub fn step(&mut self, sample: &MeasuredSample) -> f64 {
        let r = self.reflected.step(sample);
        // Q_K[ΣJ θ̈_m - τ_ref] = Q_K[J_tot θ̈_m - u]: the rotor's share is inside τ̂_ref.
        let first = self.chain_inertia * r.dob.motor_acceleration - r.reflected_torque;
        match self.second.as_mut() {
            Some(q) => q.step(first),
            None => first,
        }
    }

    /// Forget the state (the next sample starts a new record).
    pub fn reset(&mut self) {
        self.reflected.reset();
        if let Some(q) = self.second.as_mut() {
            q.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rigid body `J_tot θ̈ = k_t i + τ_ext` with a nominal actuator, sampled
    /// the way the crate expects: sample `k` is the angle at `t_k`, the
    /// backward-difference velocity and the current held over `[t_k, t_{k+1})`.
    fn rigid_record(
        dt: f64,
        n: usize,
        j_tot: f64,
        current: impl Fn(f64) -> f64,
        ext: impl Fn(f64) -> f64,
    ) -> Vec<MeasuredSample> {
        let kt = ObserverConfig::paper(dt).nominal.torque_constant;
        let (mut th, mut v, mut th_before) = (0.0f64, 0.0f64, 0.0f64);
        let mut out = Vec::with_capacity(n);
        let sub = 50;
        let h = dt / sub as f64;
        for k in 0..n {
            let t = k as f64 * dt;
            let i = current(t);
            let th_prev = th;
            for s in 0..sub {
                let ts = t + s as f64 * h;
                // Semi-implicit Euler on a fine grid; the external torque varies within the sample.
                v += (kt * i + ext(ts + 0.5 * h)) / j_tot * h;
                th += v * h;
            }
            out.push(MeasuredSample {
                current: i,
                angle: th_prev,
                velocity: (th_prev - th_before) / dt,
            });
            th_before = th_prev;
        }
        out
    }

    fn observer(
        dt: f64,
        chain: f64,
        gain: f64,
        order: MomentumOrder,
    ) -> (MomentumObserver, ObserverConfig) {
        let obs = ObserverConfig::paper(dt);
        let report = ActuatorReport::nominal(obs);
        (
            MomentumObserver::new(obs, &report, chain, gain, order).unwrap(),
            obs,
        )
    }

    #[test]
    fn a_constant_torque_is_recovered_with_its_sign_and_first_order_lag() {
        let (dt, chain) = (1e-3, 1.6e-3);
        let (mut mo, obs) = observer(dt, chain, 20.0, MomentumOrder::First);
        let j_tot = chain + obs.nominal.inertia;
        let rec = rigid_record(
            dt,
            2000,
            j_tot,
            |t| 0.05 * (3.0 * t).sin(),
            |t| if t >= 0.2 { 0.01 } else { 0.0 },
        );
        let out: Vec<f64> = rec.iter().map(|s| mo.step(s)).collect();
        // Output k refers to t_{k-1}: 1/K = 50 ms after the step (at 0.25 s) it is 1 - e^-1.
        let at = |t: f64| out[(t / dt).round() as usize + 1];
        assert!(
            (at(0.25) / 0.01 - (1.0 - (-1.0f64).exp())).abs() < 0.03,
            "{}",
            at(0.25)
        );
        assert!((at(1.5) - 0.01).abs() < 1e-4, "{}", at(1.5));
        assert!(
            at(0.15).abs() < 1e-5,
            "no torque before the step: {}",
            at(0.15)
        );
    }

    #[test]
    fn the_second_order_observer_has_no_overshoot_and_the_steeper_start() {
        let (dt, chain) = (1e-3, 1.6e-3);
        let (mut first, obs) = observer(dt, chain, 20.0, MomentumOrder::First);
        let (mut second, _) = observer(dt, chain, 20.0, MomentumOrder::Second);
        assert_eq!(second.order(), MomentumOrder::Second);
        let j_tot = chain + obs.nominal.inertia;
        let rec = rigid_record(
            dt,
            2000,
            j_tot,
            |_| 0.0,
            |t| if t >= 0.2 { -0.02 } else { 0.0 },
        );
        let a: Vec<f64> = rec.iter().map(|s| first.step(s)).collect();
        let b: Vec<f64> = rec.iter().map(|s| second.step(s)).collect();
        // K²/(s+K)²: step response 1 - (1 + Kt) e^{-Kt}; at t = 1/K: 1 - 2/e.
        let k50 = (0.25 / dt) as usize + 1;
        assert!(
            (b[k50] / -0.02 - (1.0 - 2.0 / std::f64::consts::E)).abs() < 0.03,
            "{}",
            b[k50]
        );
        assert!(b[k50].abs() < a[k50].abs(), "second order starts slower");
        assert!(b.iter().all(|x| *x >= -0.02 * (1.0 + 1e-3)), "overshoot");
        assert!((b[1999] + 0.02).abs() < 1e-4);
    }

    #[test]
    fn a_wrong_chain_inertia_shows_as_a_torque_proportional_to_acceleration() {
        // With no external torque, J_tot off by δ reads -δ θ̈ low-passed: the test would
        // catch the rotor counted twice or left out.
        let (dt, chain) = (1e-3, 1.6e-3);
        let obs = ObserverConfig::paper(dt);
        let j_tot = chain + obs.nominal.inertia;
        let rec = rigid_record(dt, 4000, j_tot, |t| 0.1 * (2.0 * t).sin(), |_| 0.0);
        let (mut right, _) = observer(dt, chain, 30.0, MomentumOrder::First);
        let (mut wrong, _) = observer(dt, chain + obs.nominal.inertia, 30.0, MomentumOrder::First);
        let r: Vec<f64> = rec.iter().map(|s| right.step(s)).collect();
        let w: Vec<f64> = rec.iter().map(|s| wrong.step(s)).collect();
        let rms = |x: &[f64]| {
            (x[500..].iter().map(|v| v * v).sum::<f64>() / (x.len() - 500) as f64).sqrt()
        };
        let motor_torque = 0.1 * obs.nominal.torque_constant / 2f64.sqrt();
        assert!(rms(&r) < 1e-3 * motor_torque, "{}", rms(&r));
        let share = obs.nominal.inertia / j_tot;
        assert!(
            (rms(&w) / motor_torque - share).abs() < 0.1 * share,
            "{} vs {share}",
            rms(&w) / motor_torque
        );
    }

    #[test]
    fn the_gain_rule_and_bad_settings() {
        let g = MomentumObserver::suggested_gain(90.0, MomentumOrder::First, 1e-3).unwrap();
        assert_eq!(g, 30.0);
        let g = MomentumObserver::suggested_gain(90.0, MomentumOrder::Second, 1e-3).unwrap();
        assert_eq!(g, 90.0);
        let capped = MomentumObserver::suggested_gain(1e5, MomentumOrder::First, 1e-3).unwrap();
        assert!((capped - std::f64::consts::PI / 1e-3 / 5.0).abs() < 1e-9);
        assert!(MomentumObserver::suggested_gain(f64::NAN, MomentumOrder::First, 1e-3).is_err());
        let obs = ObserverConfig::paper(1e-3);
        let report = ActuatorReport::nominal(obs);
        for (chain, gain) in [
            (0.0, 10.0),
            (1e-3, 0.0),
            (1e-3, f64::INFINITY),
            (f64::NAN, 1.0),
        ] {
            assert!(
                MomentumObserver::new(obs, &report, chain, gain, MomentumOrder::First).is_err(),
                "{chain} {gain}"
            );
        }
    }
}
