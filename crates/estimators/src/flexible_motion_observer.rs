//! Flexible-motion observer chain (paper eq. 31-36), streaming, any `n`.
//!
//! From the link relations, mass by mass:
//!
//! ```text
//! θ_0 = Q[θ_m],  τ_1 = τ̂_ref,
//! θ_i = θ_{i-1} - τ_i/(B_i s + k_i),      τ_{i+1} = τ_i - J_i θ̈_i,
//! ```
//!
//! assuming no external torque on the intermediate masses (only the sum of the
//! external torques is observable from the motor). `1/(Bs+k)` has its pole at
//! `k/B`, often far above the sample rate: it is discretized exactly
//! ([`Compliance`]), stable for any `k/B·dt`.
//!
//! # Lags, carried consistently
//!
//! `θ̈_i` needs a differentiator. The causal choice
//! ([`Differentiator::Filtered`], `D = s·P`, `P = g_d/(s+g_d)`) returns
//! `θ̈_i` through `P²`. If `τ_i` were used without that lag, `τ_{i+1}` would mix
//! two lags and the error would grow along the chain; so stage `i` passes
//! `P²[θ_i]` and `P²[τ_i]` on, and every output of mass `i` carries a known
//! low-pass relative to the truth:
//!
//! | output | lag relative to the truth |
//! |---|---|
//! | angle `θ̂_i`, link torque `τ̂_i` | `Q·P^{2(i-1)}` |
//! | velocity `θ̂̇_i` | `Q·P^{2(i-1)+1}` |
//! | acceleration `θ̂̈_i` | `Q·P^{2i}` |
//! | external torque | `Q·P^{2n}` |
//!
//! With exact `k, B` and noise-free data the estimates equal the truth passed
//! through that low-pass ([`FlexibleMotionObserver::reference_filter`]) up to
//! discretization error. The chain's gain grows like `(J ω²/k)^i` above the
//! first mode: noise, not bias, is its limit, and `g_d` is its main knob.
//! [`torque_noise_gains`] computes that gain for a given chain and differentiator
//! (the peak over frequency, mass by mass), so a caller can tell before a run
//! whether the chain is too long for the differentiator.
//!
//! The zero-phase [`Differentiator::SavitzkyGolay`] is non-causal: use
//! [`observe_offline`] for it (no lag; the window's smoothing instead).

use crate::error::EstimatorError;
use crate::filters::{
    Compliance, Differentiator, LowPass, LowPassCascade, LowPassDerivative, SavitzkyGolay,
};
use nalgebra::Complex;

/// The chain as the observers know it: inertias, and one link per mass.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainParameters {
    /// `J_1..J_n`, kg·m² (> 0).
    pub inertias: Vec<f64>,
    /// `k_1..k_n`, N·m/rad (> 0); `k_i` joins mass `i-1` (0 = motor) and mass `i`.
    pub stiffness: Vec<f64>,
    /// `B_1..B_n`, N·m·s/rad (≥ 0).
    pub damping: Vec<f64>,
}

impl ChainParameters {
    /// Uniform stiffness `k` and damping `b` on every link.
    pub fn uniform(inertias: Vec<f64>, stiffness: f64, damping: f64) -> Self {
        let n = inertias.len();
        Self {
            inertias,
            stiffness: vec![stiffness; n],
            damping: vec![damping; n],
        }
    }

    /// Number of masses `n`.
    pub fn len(&self) -> usize {
        self.inertias.len()
    }

    /// True for no masses.
    pub fn is_empty(&self) -> bool {
        self.inertias.is_empty()
    }

    /// Sum of the inertias, kg·m².
    pub fn total_inertia(&self) -> f64 {
        self.inertias.iter().sum()
    }

    fn validate(&self) -> Result<(), EstimatorError> {
        let n = self.len();
        if n == 0 {
            return Err(EstimatorError::InvalidChain(
                "the observer chain needs at least one mass".into(),
            ));
        }
        if self.stiffness.len() != n || self.damping.len() != n {
            return Err(EstimatorError::InvalidChain(format!(
                "{n} masses need {n} stiffness and damping values, got {} and {}",
                self.stiffness.len(),
                self.damping.len()
            )));
        }
        for i in 0..n {
            let (j, k, b) = (self.inertias[i], self.stiffness[i], self.damping[i]);
            if !(j.is_finite() && j > 0.0 && k.is_finite() && k > 0.0 && b.is_finite() && b >= 0.0)
            {
                return Err(EstimatorError::InvalidChain(format!(
                    "mass/link {}: J = {j}, k = {k}, B = {b} (need J > 0, k > 0, B >= 0)",
                    i + 1
                )));
            }
        }
        Ok(())
    }
}

/// What the chain takes per sample (both through `Q`, aligned: the reflected-torque observer's output).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChainInput {
    /// `Q[θ_m]`, rad.
    pub motor_angle: f64,
    /// `τ̂_ref`, N·m.
    pub reflected_torque: f64,
}

/// Estimates for every mass (index `i-1` for mass `i`); lags as in the module docs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainEstimate {
    /// `θ̂_1..θ̂_n`, rad.
    pub angles: Vec<f64>,
    /// `θ̂̇_1..θ̂̇_n`, rad/s.
    pub velocities: Vec<f64>,
    /// `θ̂̈_1..θ̂̈_n`, rad/s².
    pub accelerations: Vec<f64>,
    /// `τ̂_1..τ̂_n` (`τ̂_1 = τ̂_ref`), N·m.
    pub link_torques: Vec<f64>,
    /// `τ̂_ext` (eq. 37), N·m.
    pub external_torque: f64,
}

impl ChainEstimate {
    fn zeros(n: usize) -> Self {
        Self {
            angles: vec![0.0; n],
            velocities: vec![0.0; n],
            accelerations: vec![0.0; n],
            link_torques: vec![0.0; n],
            external_torque: 0.0,
        }
    }
}

/// Which output a reference low-pass is wanted for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Angle of mass `i` (1-based).
    Angle(usize),
    /// Velocity of mass `i`.
    Velocity(usize),
    /// Acceleration of mass `i`.
    Acceleration(usize),
    /// Torque of link `i`.
    LinkTorque(usize),
    /// The external torque.
    ExternalTorque,
}

impl Quantity {
    /// How many differentiator low-passes `P` this output of a chain of `masses` masses
    /// carries after `Q` ([`FlexibleMotionObserver::reference_order`], which needs no
    /// observer for it): `2(i-1)` for mass `i`'s angle and link torque, one more for its
    /// velocity, `2i` for its acceleration, `2n` for the external torque.
    pub fn lag_order(self, masses: usize) -> usize {
        match self {
            Quantity::Angle(i) | Quantity::LinkTorque(i) => 2 * (i.max(1) - 1),
            Quantity::Velocity(i) => 2 * (i.max(1) - 1) + 1,
            Quantity::Acceleration(i) => 2 * i.max(1),
            Quantity::ExternalTorque => 2 * masses,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Stage {
    inertia: f64,
    compliance: Compliance,
    d1: LowPassDerivative,
    d2: LowPassDerivative,
    theta_lag2: LowPass,
    tau_lag1: LowPass,
    tau_lag2: LowPass,
}

impl Stage {
    fn reset(&mut self) {
        self.compliance.reset();
        self.d1.reset();
        self.d2.reset();
        self.theta_lag2.reset();
        self.tau_lag1.reset();
        self.tau_lag2.reset();
    }
}

/// The streaming observer chain (module docs). Causal differentiator only.
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleMotionObserver {
    params: ChainParameters,
    differentiator_bandwidth: f64,
    sample_period: f64,
    stages: Vec<Stage>,
    estimate: ChainEstimate,
}

impl FlexibleMotionObserver {
    /// Build the chain; refuses inconsistent parameters and the non-causal differentiator.
    pub fn new(
        params: ChainParameters,
        differentiator: Differentiator,
        dt: f64,
    ) -> Result<Self, EstimatorError> {
        params.validate()?;
        let gd = match differentiator {
            Differentiator::Filtered { bandwidth } => bandwidth,
            Differentiator::SavitzkyGolay { .. } => {
                return Err(EstimatorError::Unsupported(
                    "Savitzky-Golay is zero-phase (non-causal): use flexible_motion_observer::observe_offline",
                ));
            }
        };
        let p = LowPass::new(gd, dt)?;
        let d = LowPassDerivative::new(gd, dt)?;
        let stages = (0..params.len())
            .map(|i| {
                Ok(Stage {
                    inertia: params.inertias[i],
                    compliance: Compliance::new(params.stiffness[i], params.damping[i], dt)?,
                    d1: d.clone(),
                    d2: d.clone(),
                    theta_lag2: p.clone(),
                    tau_lag1: p.clone(),
                    tau_lag2: p.clone(),
                })
            })
            .collect::<Result<Vec<_>, EstimatorError>>()?;
        let n = params.len();
        Ok(Self {
            params,
            differentiator_bandwidth: gd,
            sample_period: dt,
            stages,
            estimate: ChainEstimate::zeros(n),
        })
    }

    /// The chain parameters.
    pub fn parameters(&self) -> &ChainParameters {
        &self.params
    }

    /// Take one input; return every mass's estimate. No allocation.
    #[inline]
    pub fn step(&mut self, input: &ChainInput) -> &ChainEstimate {
        let mut theta_prev = input.motor_angle;
        let mut tau = input.reflected_torque;
        let est = &mut self.estimate;
        for (i, s) in self.stages.iter_mut().enumerate() {
            let theta = theta_prev - s.compliance.step(tau);
            let vel = s.d1.step(theta);
            let acc = s.d2.step(vel);
            // P[θ] is d1's own state; one more P gives P²[θ].
            theta_prev = s.theta_lag2.step(s.d1.low_passed());
            let tau_lagged = s.tau_lag2.step(s.tau_lag1.step(tau));
            est.angles[i] = theta;
            est.velocities[i] = vel;
            est.accelerations[i] = acc;
            est.link_torques[i] = tau;
            tau = tau_lagged - s.inertia * acc;
        }
        // After the last mass, `tau` = P²τ_n - J_n θ̈_n = -τ_ext (eq. 37 by telescoping).
        est.external_torque = -tau;
        &self.estimate
    }

    /// The last estimate.
    pub fn estimate(&self) -> &ChainEstimate {
        &self.estimate
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.stages.iter_mut().for_each(Stage::reset);
        let n = self.params.len();
        self.estimate = ChainEstimate::zeros(n);
    }

    /// The low-pass an output carries relative to the truth (module docs), given
    /// the observers' `Q`: pass the truth through it to compare like with like. It is
    /// `Q` then [`reference_order`](Self::reference_order) times
    /// [`reference_stage`](Self::reference_stage) (a [`crate::filters::LowPassBank`]
    /// steps many of them at once).
    pub fn reference_filter(&self, q: &LowPass, quantity: Quantity) -> LowPassCascade {
        let mut q = q.clone();
        q.reset();
        let mut stages = vec![q];
        stages.extend(std::iter::repeat_n(
            self.reference_stage(),
            self.reference_order(quantity),
        ));
        LowPassCascade::new(stages)
    }

    /// How many differentiator low-passes `P` an output carries after `Q` (module docs):
    /// `2(i-1)` for mass `i`'s angle and link torque, one more for its velocity, `2i`
    /// for its acceleration, `2n` for the external torque.
    pub fn reference_order(&self, quantity: Quantity) -> usize {
        quantity.lag_order(self.params.len())
    }

    /// The differentiator's low-pass `P = g_d/(s+g_d)`, at rest.
    pub fn reference_stage(&self) -> LowPass {
        LowPass::new(self.differentiator_bandwidth, self.sample_period)
            .expect("validated at construction")
    }
}

/// How strongly the chain amplifies what is wrong in its torque input, at one mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseGain {
    /// Peak over frequency of `|H(jω)|`, `H` the transfer from the reflected-torque
    /// input `τ̂_ref` to the torque the stage of this mass passes on (`τ̂_{i+1}`; after
    /// the last mass, `-τ̂_ext`): dimensionless.
    pub gain: f64,
    /// Where that peak is, rad/s.
    pub frequency: f64,
}

/// The chain's noise gain for each mass (module docs: noise, not bias, is its limit),
/// computed from the discrete filters the observer runs (the Savitzky-Golay
/// differentiator: its centred window), on 600 log-spaced frequencies from 10⁻⁶ of
/// the Nyquist rate `π/dt` up to it.
///
/// At low frequency the gain is about 1 (the chain passes a slow torque on); above the
/// differentiator's bandwidth each stage multiplies it by up to about `J_i g_d²/k_i`, so
/// it grows geometrically along the chain. White noise on `τ̂_ref` (and anything the
/// reflected-torque observer gets wrong at high frequency) reaches the torque mass `i`
/// passes on (`τ̂_{i+1}`) scaled by up to `gains[i-1].gain`, and mass `i+1`'s angle
/// through that torque and `1/(B s + k_{i+1})`. Entry `n-1` is the external torque's.
pub fn torque_noise_gains(
    params: &ChainParameters,
    differentiator: Differentiator,
    dt: f64,
) -> Result<Vec<NoiseGain>, EstimatorError> {
    let response = ChainResponse::new(params, differentiator, dt)?;
    let nyquist = std::f64::consts::PI / dt;
    let mut peaks = vec![
        NoiseGain {
            gain: 0.0,
            frequency: nyquist,
        };
        params.len()
    ];
    let mut torques = vec![Complex::new(0.0, 0.0); params.len()];
    for omega in noise_gain_grid(dt) {
        response.torques(omega, &mut torques);
        for (peak, t) in peaks.iter_mut().zip(&torques) {
            let g = noise_gain(t);
            if g > peak.gain {
                *peak = NoiseGain {
                    gain: g,
                    frequency: omega,
                };
            }
        }
    }
    Ok(peaks)
}

/// True when the external torque's gain of [`torque_noise_gains`] exceeds `mark`: the
/// same frequencies, from the Nyquist frequency down, stopping at the first above the
/// mark (a bisection on the differentiator's bandwidth needs no more); true when the
/// gains cannot be computed.
pub fn external_noise_gain_exceeds(
    params: &ChainParameters,
    differentiator: Differentiator,
    dt: f64,
    mark: f64,
) -> bool {
    let Ok(response) = ChainResponse::new(params, differentiator, dt) else {
        return true;
    };
    let mut torques = vec![Complex::new(0.0, 0.0); params.len()];
    noise_gain_grid(dt).any(|omega| {
        response.torques(omega, &mut torques);
        torques.last().is_some_and(|t| noise_gain(t) > mark)
    })
}

/// The frequencies [`torque_noise_gains`] searches, rad/s: 600 log-spaced over six
/// decades below the Nyquist frequency, from the top.
fn noise_gain_grid(dt: f64) -> impl Iterator<Item = f64> {
    const POINTS: usize = 600;
    let nyquist = std::f64::consts::PI / dt;
    (0..POINTS).map(move |k| nyquist * 10f64.powf(-6.0 * k as f64 / (POINTS - 1) as f64))
}

/// `|t|`, an overflowed response (a very long chain) an infinite gain, never a NaN.
fn noise_gain(t: &Complex<f64>) -> f64 {
    let g = t.norm();
    if g.is_nan() { f64::INFINITY } else { g }
}

/// The transfer from the reflected-torque input to each torque the chain passes on
/// (module docs of [`torque_noise_gains`]), at one frequency `omega` (rad/s): entry
/// `i` is mass `i+1`'s (`τ̂_{i+2}/τ̂_ref`; the last, `-τ̂_ext/τ̂_ref`), in the
/// steady state of a sinusoid. The motor-angle input is held at zero.
pub fn torque_response(
    params: &ChainParameters,
    differentiator: Differentiator,
    dt: f64,
    omega: f64,
) -> Result<Vec<Complex<f64>>, EstimatorError> {
    crate::error::positive("frequency", omega)?;
    let mut out = vec![Complex::new(0.0, 0.0); params.len()];
    ChainResponse::new(params, differentiator, dt)?.torques(omega, &mut out);
    Ok(out)
}

/// The chain's discrete filters, for their frequency responses.
struct ChainResponse<'a> {
    params: &'a ChainParameters,
    compliances: Vec<Compliance>,
    differentiator: ResponseDifferentiator,
    dt: f64,
}

enum ResponseDifferentiator {
    Filtered(LowPass, LowPassDerivative),
    SavitzkyGolay(SavitzkyGolay),
}

impl<'a> ChainResponse<'a> {
    fn new(
        params: &'a ChainParameters,
        differentiator: Differentiator,
        dt: f64,
    ) -> Result<Self, EstimatorError> {
        params.validate()?;
        crate::error::positive("sample period", dt)?;
        let compliances = (0..params.len())
            .map(|i| Compliance::new(params.stiffness[i], params.damping[i], dt))
            .collect::<Result<Vec<_>, _>>()?;
        let differentiator = match differentiator {
            Differentiator::Filtered { bandwidth } => ResponseDifferentiator::Filtered(
                LowPass::new(bandwidth, dt)?,
                LowPassDerivative::new(bandwidth, dt)?,
            ),
            Differentiator::SavitzkyGolay { half_window, order } => {
                ResponseDifferentiator::SavitzkyGolay(SavitzkyGolay::new(half_window, order)?)
            }
        };
        Ok(Self {
            params,
            compliances,
            differentiator,
            dt,
        })
    }

    /// The stage recursion of [`FlexibleMotionObserver::step`] (or of
    /// [`observe_offline`]'s zero-phase stages) with `θ_0 = 0`, `τ_1 = 1`.
    fn torques(&self, omega: f64, out: &mut [Complex<f64>]) {
        let z_inv = Complex::from_polar(1.0, -omega * self.dt);
        // Per stage: the acceleration's response to the angle, and the lag passed on.
        let (d2, lag) = match &self.differentiator {
            ResponseDifferentiator::Filtered(p, d) => {
                let (d, p) = (d.response(z_inv), p.response(z_inv));
                (d * d, p * p)
            }
            ResponseDifferentiator::SavitzkyGolay(sg) => {
                (sg.response(2, omega, self.dt), Complex::new(1.0, 0.0))
            }
        };
        let (mut theta_prev, mut tau) = (Complex::new(0.0, 0.0), Complex::new(1.0, 0.0));
        for ((c, j), o) in self
            .compliances
            .iter()
            .zip(&self.params.inertias)
            .zip(out.iter_mut())
        {
            let theta = theta_prev - c.response(z_inv) * tau;
            theta_prev = lag * theta;
            tau = lag * tau - d2 * theta * *j;
            *o = tau;
        }
    }
}

/// A whole record of chain estimates (one entry per input sample).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainRecord {
    /// `angles[i][k]`: mass `i+1` at sample `k`, rad.
    pub angles: Vec<Vec<f64>>,
    /// Velocities, rad/s.
    pub velocities: Vec<Vec<f64>>,
    /// Accelerations, rad/s².
    pub accelerations: Vec<Vec<f64>>,
    /// Link torques, N·m.
    pub link_torques: Vec<Vec<f64>>,
    /// External torque per sample, N·m.
    pub external_torque: Vec<f64>,
}

/// Run the chain over a whole record. With [`Differentiator::Filtered`] this is
/// the streaming observer; with [`Differentiator::SavitzkyGolay`] each stage is
/// differentiated zero-phase over the record (no lag), stage after stage.
pub fn observe_offline(
    params: &ChainParameters,
    differentiator: Differentiator,
    inputs: &[ChainInput],
    dt: f64,
) -> Result<ChainRecord, EstimatorError> {
    let n = params.len();
    let mut rec = ChainRecord {
        angles: vec![Vec::with_capacity(inputs.len()); n],
        velocities: vec![Vec::with_capacity(inputs.len()); n],
        accelerations: vec![Vec::with_capacity(inputs.len()); n],
        link_torques: vec![Vec::with_capacity(inputs.len()); n],
        external_torque: Vec::with_capacity(inputs.len()),
    };
    match differentiator {
        Differentiator::Filtered { .. } => {
            let mut obs = FlexibleMotionObserver::new(params.clone(), differentiator, dt)?;
            for inp in inputs {
                let e = obs.step(inp);
                for i in 0..n {
                    rec.angles[i].push(e.angles[i]);
                    rec.velocities[i].push(e.velocities[i]);
                    rec.accelerations[i].push(e.accelerations[i]);
                    rec.link_torques[i].push(e.link_torques[i]);
                }
                rec.external_torque.push(e.external_torque);
            }
        }
        Differentiator::SavitzkyGolay { half_window, order } => {
            params.validate()?;
            let sg = SavitzkyGolay::new(half_window, order)?;
            let mut theta_prev: Vec<f64> = inputs.iter().map(|x| x.motor_angle).collect();
            let mut tau: Vec<f64> = inputs.iter().map(|x| x.reflected_torque).collect();
            for i in 0..n {
                let mut c = Compliance::new(params.stiffness[i], params.damping[i], dt)?;
                let theta: Vec<f64> = theta_prev
                    .iter()
                    .zip(&tau)
                    .map(|(t, x)| t - c.step(*x))
                    .collect();
                let vel = sg.apply(&theta, 1, dt)?;
                let acc = sg.apply(&theta, 2, dt)?;
                let next: Vec<f64> = tau
                    .iter()
                    .zip(&acc)
                    .map(|(t, a)| t - params.inertias[i] * a)
                    .collect();
                rec.link_torques[i] = std::mem::replace(&mut tau, next);
                rec.velocities[i] = vel;
                rec.accelerations[i] = acc;
                rec.angles[i] = theta.clone();
                theta_prev = theta;
            }
            rec.external_torque = tau.iter().map(|t| -t).collect();
        }
    }
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `y = x/(Bs+k)` for `x = sin(ωt)` from rest: steady state minus its decaying start.
    #[test]
    fn compliance_stage_is_stable_and_accurate_from_1e_minus_3_to_1e3() {
        for &(ratio_dt, dt, w) in &[
            (1e-3, 1e-3, 0.5),
            (1e-2, 1e-3, 0.5),
            (1.0, 1e-4, 2.0),
            (1e2, 1e-4, 3.0),
            (1e3, 1e-4, 3.0),
        ] {
            let k = 1.5;
            let b = k * dt / ratio_dt; // k/B · dt = ratio_dt
            let lam = k / b;
            let h = Complex::new(1.0, 0.0) / Complex::new(k, w * b);
            let mut c = Compliance::new(k, b, dt).unwrap();
            let mut worst: f64 = 0.0;
            let mut scale: f64 = 0.0;
            // Start from y = 0 with x(0) = 0 (the stage primes on its first input: x/k = 0).
            for step in 0..200_000 {
                let t = step as f64 * dt;
                let y = c.step((w * t).sin());
                let ss = |t: f64| (h * Complex::new(0.0, w * t).exp()).im;
                let exact = ss(t) - ss(0.0) * (-lam * t).exp();
                worst = worst.max((y - exact).abs());
                scale = scale.max(exact.abs());
                assert!(y.is_finite());
            }
            eprintln!(
                "k/B·dt = {ratio_dt:e}: max error {:.2e} of the peak",
                worst / scale
            );
            assert!(
                worst / scale < 1e-6,
                "k/B·dt = {ratio_dt}: {worst} / {scale}"
            );
        }
    }

    /// A synthetic chain driven at the motor: analytic motion of a uniform 2-mass
    /// chain at one frequency, fed through the observers' own lag: the estimates
    /// must equal the lagged truth.
    #[test]
    fn chain_matches_reference_filtered_truth_for_an_analytic_mode_shape() {
        let (dt, w) = (1e-4, 20.0);
        let (j1, j2, k, b) = (5e-4, 6e-4, 1.5, 1e-3);
        // Motor motion θ_m = sin(ωt); solve the 2-mass response analytically.
        let s = Complex::new(0.0, w);
        let kk = Complex::new(k, 0.0) + s * b;
        // [J1 s² + 2K, -K; -K, J2 s² + K] θ = [K θ_m; 0]
        let a11 = s * s * j1 + kk * 2.0;
        let a22 = s * s * j2 + kk;
        let det = a11 * a22 - kk * kk;
        let th1 = kk * a22 / det;
        let th2 = kk * kk / det;
        let tau1 = kk * (Complex::new(1.0, 0.0) - th1);
        let params = ChainParameters::uniform(vec![j1, j2], k, b);
        let mut obs =
            FlexibleMotionObserver::new(params, Differentiator::Filtered { bandwidth: 2000.0 }, dt)
                .unwrap();
        let q = LowPass::new(100.0, dt).unwrap();
        let mut ref1 = obs.reference_filter(&q, Quantity::Angle(1));
        let mut ref2 = obs.reference_filter(&q, Quantity::Angle(2));
        let mut refx = obs.reference_filter(&q, Quantity::ExternalTorque);
        let (mut q_m, mut q_t) = (q.clone(), q.clone());
        let mut worst: f64 = 0.0;
        let mut worst_ext: f64 = 0.0;
        for n in 0..100_000 {
            let t = n as f64 * dt;
            let e = Complex::new(0.0, w * t).exp();
            let inp = ChainInput {
                motor_angle: q_m.step(e.im),
                reflected_torque: q_t.step((tau1 * e).im),
            };
            let est = obs.step(&inp).clone();
            let (r1, r2, rx) = (
                ref1.step((th1 * e).im),
                ref2.step((th2 * e).im),
                refx.step(0.0),
            );
            if t > 0.5 {
                worst = worst
                    .max((est.angles[0] - r1).abs())
                    .max((est.angles[1] - r2).abs());
                worst_ext = worst_ext.max((est.external_torque - rx).abs());
            }
        }
        let amp = th2.norm().max(th1.norm());
        assert!(worst / amp < 1e-5, "{worst} vs {amp}");
        assert!(
            worst_ext / tau1.norm() < 1e-4,
            "{worst_ext} vs {}",
            tau1.norm()
        );
    }

    /// The frequency response is the observer's own: a sinusoidal reflected torque
    /// (motor angle held at 0) gives every passed-on torque in the steady state with the
    /// amplitude and phase [`torque_response`] predicts, for both differentiators.
    #[test]
    fn torque_response_is_the_observers_steady_state() {
        let dt = 1e-4;
        let params = ChainParameters {
            inertias: vec![5e-4, 6e-4, 4e-4],
            stiffness: vec![1.5, 1.2, 2.0],
            damping: vec![1e-3, 5e-4, 2e-3],
        };
        let filtered = Differentiator::Filtered { bandwidth: 150.0 };
        let sg = Differentiator::SavitzkyGolay {
            half_window: 40,
            order: 3,
        };
        for &omega in &[3.0, 80.0, 900.0, 6000.0] {
            for differentiator in [filtered, sg] {
                let samples = 200_000;
                let inputs: Vec<ChainInput> = (0..samples)
                    .map(|k| ChainInput {
                        motor_angle: 0.0,
                        reflected_torque: (omega * k as f64 * dt).sin(),
                    })
                    .collect();
                let rec = observe_offline(&params, differentiator, &inputs, dt).unwrap();
                let h = torque_response(&params, differentiator, dt, omega).unwrap();
                // The torque stage i passes on: link torque i+2, the last -τ_ext.
                let mut passed: Vec<Vec<f64>> = rec.link_torques[1..].to_vec();
                passed.push(rec.external_torque.iter().map(|t| -t).collect());
                for (i, (y, h)) in passed.iter().zip(&h).enumerate() {
                    // Steady state only (away from both ends): from 10 s to 18 s.
                    let (from, to) = (100_000, 180_000);
                    let want: f64 = (from..to)
                        .map(|k| {
                            let t = k as f64 * dt;
                            let e = (h * Complex::new(0.0, omega * t).exp()).im;
                            (y[k] - e).abs()
                        })
                        .fold(0.0, f64::max);
                    assert!(
                        want <= 1e-6 * h.norm().max(1.0),
                        "{differentiator:?}, ω = {omega}, stage {}: off by {want:e} (|H| = {:e})",
                        i + 1,
                        h.norm()
                    );
                }
            }
        }
    }

    /// The early-stopping test is the full search's answer: marks just below and just
    /// above the external torque's peak, on chains of 1 to 13 masses and both
    /// differentiators.
    #[test]
    fn the_gain_test_stops_early_with_the_full_searchs_answer() {
        let dt = 1e-3;
        for n in [1, 3, 13] {
            let params = ChainParameters::uniform(vec![5.2e-4; n], 1.454, 1.012e-3);
            for differentiator in [
                Differentiator::Filtered { bandwidth: 150.0 },
                Differentiator::Filtered { bandwidth: 3.0 },
                Differentiator::SavitzkyGolay {
                    half_window: 10,
                    order: 3,
                },
            ] {
                let peak = torque_noise_gains(&params, differentiator, dt).unwrap()[n - 1].gain;
                for mark in [0.5 * peak, peak * (1.0 - 1e-12), peak, 2.0 * peak] {
                    assert_eq!(
                        external_noise_gain_exceeds(&params, differentiator, dt, mark),
                        peak > mark,
                        "{n} masses, {differentiator:?}, peak {peak}, mark {mark}"
                    );
                }
            }
        }
    }

    /// Above the differentiator's bandwidth each stage multiplies the gain by about
    /// `J g_d²/k`, and white noise through the chain comes out no larger than the peak
    /// gain allows (and not far below it: the peak is broad).
    #[test]
    fn noise_gain_grows_by_j_gd2_over_k_per_stage_and_bounds_white_noise() {
        let (dt, gd) = (1e-4, 150.0);
        let (j, k) = (5e-4, 1.5);
        let params = ChainParameters::uniform(vec![j; 5], k, 0.0);
        let differentiator = Differentiator::Filtered { bandwidth: gd };
        let gains = torque_noise_gains(&params, differentiator, dt).unwrap();
        let per_stage = j * gd * gd / k; // 7.5
        for w in gains.windows(2) {
            let ratio = w[1].gain / w[0].gain;
            assert!(
                (ratio / per_stage - 1.0).abs() < 0.1,
                "{ratio} per stage, want about {per_stage} ({gains:?})"
            );
        }
        assert!(gains[0].gain > 0.5 * per_stage && gains[0].gain < 2.0 * per_stage);
        // White noise: the output RMS is at most the peak gain times the input's.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut noise = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let inputs: Vec<ChainInput> = (0..100_000)
            .map(|_| ChainInput {
                motor_angle: 0.0,
                reflected_torque: noise(),
            })
            .collect();
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        let rms_in = rms(&inputs
            .iter()
            .map(|i| i.reflected_torque)
            .collect::<Vec<_>>());
        let rec = observe_offline(&params, differentiator, &inputs, dt).unwrap();
        let ratio = rms(&rec.external_torque[1000..]) / rms_in;
        let peak = gains[4].gain;
        assert!(
            ratio <= peak && ratio > 0.3 * peak,
            "white noise amplified {ratio}, peak gain {peak}"
        );
        // A response that overflows (300 stages of 5e7) is an infinite gain, not a NaN.
        let long = ChainParameters::uniform(vec![5e-4; 300], 1e-3, 1e-6);
        let gains =
            torque_noise_gains(&long, Differentiator::Filtered { bandwidth: 1e4 }, dt).unwrap();
        assert_eq!(gains[299].gain, f64::INFINITY, "{:?}", gains[299]);
    }
}
