//! Discrete filters shared by every estimator: the low-pass `Q = g/(s+g)`, the
//! filtered derivative `Q[s·x]`, the first-order compliance stage, the
//! trapezoidal integrator, and the differentiator choice.
//!
//! # Discretization
//!
//! Every first-order stage is discretized **exactly for a piecewise-linear
//! input** (first-order hold, "triangle hold"): between two samples the input
//! is taken as the straight line joining them, and the continuous filter is
//! integrated exactly over the interval. For `ẏ = λ (G x - y)`:
//!
//! ```text
//! y_k = a y_{k-1} + G (b0 x_k + b1 x_{k-1}),   a = e^{-λ dt},
//! b0 = 1 - (1 - a)/(λ dt),   b1 = (1 - a)/(λ dt) - a.
//! ```
//!
//! Unlike the zero-order-hold form (`y_k = a y_{k-1} + (1-a) x_{k-1}`), this one
//! adds no half-sample delay, so a filtered signal and the same signal's filtered
//! derivative stay aligned to the sample instants. It is stable for every
//! `λ dt > 0` (`|a| < 1`, and `b0 → 1`, `b1 → 0` as `λ dt → ∞`, the static gain).
//!
//! Every stage primes itself on its first input (state set to the steady state
//! for that input), so a record that does not start at zero does not start with
//! a filter transient.

use crate::error::{EstimatorError, positive};
use nalgebra::Complex;

/// Coefficients `(a, b0, b1)` of the exact first-order-hold discretization of
/// `λ/(s+λ)` with sample period `dt` (see the module docs).
fn foh_coefficients(lambda: f64, dt: f64) -> (f64, f64, f64) {
    let x = lambda * dt;
    let a = (-x).exp();
    if x < 1e-4 {
        // Series: avoids the cancellation in 1 - (1-a)/x for tiny λ dt.
        let x2 = x * x;
        let b0 = x / 2.0 - x2 / 6.0 + x2 * x / 24.0 - x2 * x2 / 120.0;
        let b1 = x / 2.0 - x2 / 3.0 + x2 * x / 8.0 - x2 * x2 / 30.0;
        (a, b0, b1)
    } else {
        let one_minus_a = -(-x).exp_m1();
        let r = one_minus_a / x;
        (a, 1.0 - r, r - a)
    }
}

/// The first-order low-pass `Q(s) = g/(s+g)`, discretized exactly for a
/// piecewise-linear input (module docs). Also used, with a static gain, for the
/// compliance stage `1/(Bs+k)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPass {
    a: f64,
    b0: f64,
    b1: f64,
    gain: f64,
    bandwidth: f64,
    y: f64,
    x_prev: f64,
    primed: bool,
}

impl LowPass {
    /// Low-pass of bandwidth `g` (rad/s, > 0) at sample period `dt` (s, > 0), unit static gain.
    pub fn new(bandwidth: f64, dt: f64) -> Result<Self, EstimatorError> {
        Self::with_gain(bandwidth, 1.0, dt)
    }

    /// `gain · g/(s+g)`: bandwidth `g` (rad/s, > 0), static gain (finite), sample period `dt` (s, > 0).
    pub fn with_gain(bandwidth: f64, gain: f64, dt: f64) -> Result<Self, EstimatorError> {
        positive("low-pass bandwidth", bandwidth)?;
        positive("sample period", dt)?;
        if !gain.is_finite() {
            return Err(EstimatorError::InvalidParameter {
                name: "low-pass gain",
                value: gain,
                requirement: "finite",
            });
        }
        let (a, b0, b1) = foh_coefficients(bandwidth, dt);
        Ok(Self {
            a,
            b0,
            b1,
            gain,
            bandwidth,
            y: 0.0,
            x_prev: 0.0,
            primed: false,
        })
    }

    /// Bandwidth `g`, rad/s.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// Filter one input sample; returns the output at the same instant.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if !self.primed {
            self.primed = true;
            self.x_prev = x;
            self.y = self.gain * x;
            return self.y;
        }
        self.y = self.a * self.y + self.gain * (self.b0 * x + self.b1 * self.x_prev);
        self.x_prev = x;
        self.y
    }

    /// The last output (0 before the first step).
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Forget the state: the next input primes the filter again.
    pub fn reset(&mut self) {
        self.y = 0.0;
        self.x_prev = 0.0;
        self.primed = false;
    }

    /// Filter a whole record with a fresh copy of this filter (its state is untouched).
    pub fn filter(&self, input: &[f64]) -> Vec<f64> {
        let mut f = self.clone();
        f.reset();
        input.iter().map(|&x| f.step(x)).collect()
    }

    /// Frequency response of the discrete filter at `z⁻¹` (`e^{-jω dt}` on the unit circle):
    /// `gain (b0 + b1 z⁻¹)/(1 - a z⁻¹)`.
    pub fn response(&self, z_inv: Complex<f64>) -> Complex<f64> {
        (z_inv * self.b1 + self.b0) * self.gain / (-z_inv * self.a + 1.0)
    }
}

/// `Q[s·x] = g (x - Q[x])`: the derivative of `x` seen through `Q`, computed
/// without differentiating `x` (the paper's eq. 13 structure). Its gain is
/// bounded by `g` at every frequency. Also the causal filtered differentiator.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPassDerivative {
    low_pass: LowPass,
}

impl LowPassDerivative {
    /// Filtered derivative with bandwidth `g` (rad/s, > 0) at sample period `dt` (s, > 0).
    pub fn new(bandwidth: f64, dt: f64) -> Result<Self, EstimatorError> {
        Ok(Self {
            low_pass: LowPass::new(bandwidth, dt)?,
        })
    }

    /// Bandwidth `g`, rad/s.
    pub fn bandwidth(&self) -> f64 {
        self.low_pass.bandwidth
    }

    /// One sample of `x`; returns `Q[s·x]` at the same instant (0 on the first sample).
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let q = self.low_pass.step(x);
        self.low_pass.bandwidth * (x - q)
    }

    /// `Q[x]` after the last step (the filter's own state).
    pub fn low_passed(&self) -> f64 {
        self.low_pass.output()
    }

    /// Frequency response at `z⁻¹` (as [`LowPass::response`]): `g (1 - Q(z))`.
    pub fn response(&self, z_inv: Complex<f64>) -> Complex<f64> {
        (-self.low_pass.response(z_inv) + 1.0) * self.low_pass.bandwidth
    }

    /// Forget the state.
    pub fn reset(&mut self) {
        self.low_pass.reset();
    }
}

/// The link compliance `y = x/(B s + k)` (eq. 32-36), i.e. a low-pass with pole
/// `k/B` and static gain `1/k`, discretized exactly (stable for any `k/B · dt`,
/// including `B = 0`, where it is the static gain `1/k`).
#[derive(Debug, Clone, PartialEq)]
pub struct Compliance {
    stage: Option<LowPass>,
    inv_k: f64,
}

impl Compliance {
    /// Stiffness `k` (N·m/rad, > 0), damping `B` (N·m·s/rad, ≥ 0), sample period `dt` (s, > 0).
    pub fn new(stiffness: f64, damping: f64, dt: f64) -> Result<Self, EstimatorError> {
        positive("stiffness", stiffness)?;
        positive("sample period", dt)?;
        if !(damping.is_finite() && damping >= 0.0) {
            return Err(EstimatorError::InvalidParameter {
                name: "damping",
                value: damping,
                requirement: "finite and >= 0",
            });
        }
        let inv_k = 1.0 / stiffness;
        let pole = stiffness / damping;
        let stage = if damping == 0.0 || !pole.is_finite() {
            None
        } else {
            Some(LowPass::with_gain(pole, inv_k, dt)?)
        };
        Ok(Self { stage, inv_k })
    }

    /// Frequency response at `z⁻¹` (as [`LowPass::response`]), rad per N·m.
    pub fn response(&self, z_inv: Complex<f64>) -> Complex<f64> {
        match &self.stage {
            Some(s) => s.response(z_inv),
            None => Complex::new(self.inv_k, 0.0),
        }
    }

    /// One sample of the link torque; returns the deflection at the same instant.
    #[inline]
    pub fn step(&mut self, torque: f64) -> f64 {
        match &mut self.stage {
            Some(s) => s.step(torque),
            None => torque * self.inv_k,
        }
    }

    /// Forget the state.
    pub fn reset(&mut self) {
        if let Some(s) = &mut self.stage {
            s.reset();
        }
    }
}

/// Trapezoidal integrator `y_k = y_{k-1} + dt (x_k + x_{k-1}) / 2`, starting at `y_0 = 0`.
///
/// Its frequency response is `1/(jω)` times the real factor `(ω dt/2)/tan(ω dt/2)`:
/// no phase error, which matters when the result is compared with a deflection a
/// hundred times smaller than the motion (docs/DESIGN.md §3 step 4).
#[derive(Debug, Clone, PartialEq)]
pub struct TrapezoidalIntegrator {
    dt: f64,
    y: f64,
    x_prev: f64,
    primed: bool,
}

impl TrapezoidalIntegrator {
    /// Integrator at sample period `dt` (s, > 0).
    pub fn new(dt: f64) -> Result<Self, EstimatorError> {
        positive("sample period", dt)?;
        Ok(Self {
            dt,
            y: 0.0,
            x_prev: 0.0,
            primed: false,
        })
    }

    /// One sample; returns the integral from the first sample to this one.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if self.primed {
            self.y += 0.5 * self.dt * (x + self.x_prev);
        }
        self.primed = true;
        self.x_prev = x;
        self.y
    }

    /// Restart at zero.
    pub fn reset(&mut self) {
        self.y = 0.0;
        self.x_prev = 0.0;
        self.primed = false;
    }

    /// Integrate a whole record from zero.
    pub fn integrate(input: &[f64], dt: f64) -> Result<Vec<f64>, EstimatorError> {
        let mut i = Self::new(dt)?;
        Ok(input.iter().map(|&x| i.step(x)).collect())
    }
}

/// A cascade of identical low-passes `P^m`, `P = g/(s+g)` (possibly preceded by
/// one of another bandwidth): the lag an estimate carries relative to the truth.
/// Pass the truth through it to compare like with like.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPassCascade {
    stages: Vec<LowPass>,
}

impl LowPassCascade {
    /// The cascade of the given stages, applied in order.
    pub fn new(stages: Vec<LowPass>) -> Self {
        Self { stages }
    }

    /// One sample through every stage.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        self.stages.iter_mut().fold(x, |acc, s| s.step(acc))
    }

    /// Number of first-order stages.
    pub fn order(&self) -> usize {
        self.stages.len()
    }

    /// Forget the state.
    pub fn reset(&mut self) {
        self.stages.iter_mut().for_each(LowPass::reset);
    }

    /// Filter a whole record with a fresh copy (this cascade's state is untouched).
    pub fn filter(&self, input: &[f64]) -> Vec<f64> {
        let mut f = self.clone();
        f.reset();
        input.iter().map(|&x| f.step(x)).collect()
    }
}

/// Many signals stepped together, each through the same first low-pass and then its
/// own number of one repeated low-pass: signal `c` sees `first · rest^{orders[c]}`, what
/// [`LowPassCascade`] `[first, rest × orders[c]]` gives it, bit for bit (each stage is
/// [`LowPass::step`]'s arithmetic). The lagged truths of a chain of `n` masses are up to
/// `3n` such cascades of up to 64 stages each (and one of `2n`, the external torque's);
/// a cascade steps its stages one after the other,
/// each waiting for the one before, while this steps stage `j` of every signal at once
/// (independent, so they pipeline and vectorise). O(Σ orders) per sample, no
/// allocation.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPassBank {
    /// `(a, b0, b1, gain)` of the first stage and of the repeated one.
    first: (f64, f64, f64, f64),
    rest: (f64, f64, f64, f64),
    /// The signals by decreasing order (`sorted[r]` = the signal at rank `r`).
    sorted: Vec<usize>,
    /// `active[j]`: how many signals have a stage `j` (the first `active[j]` ranks).
    active: Vec<usize>,
    /// Each stage's output and last input, by stage, then rank.
    y: Vec<f64>,
    x_prev: Vec<f64>,
    /// Each rank's value as it goes through the stages of a sample.
    work: Vec<f64>,
    primed: bool,
}

impl LowPassBank {
    /// The signals `orders.len()`, signal `c` through `first` then `orders[c]` times
    /// `rest` (both from their coefficients; their state is not used).
    pub fn new(first: &LowPass, rest: &LowPass, orders: &[usize]) -> Self {
        let coefficients = |p: &LowPass| (p.a, p.b0, p.b1, p.gain);
        let mut sorted: Vec<usize> = (0..orders.len()).collect();
        sorted.sort_by_key(|&c| std::cmp::Reverse(orders[c]));
        let stages = orders.iter().max().map_or(0, |m| m + 1);
        let active: Vec<usize> = (0..stages)
            .map(|j| orders.iter().filter(|&&o| o + 1 > j).count())
            .collect();
        Self {
            first: coefficients(first),
            rest: coefficients(rest),
            sorted,
            y: vec![0.0; active.iter().sum()],
            x_prev: vec![0.0; active.iter().sum()],
            active,
            work: vec![0.0; orders.len()],
            primed: false,
        }
    }

    /// Number of signals.
    pub fn len(&self) -> usize {
        self.work.len()
    }

    /// True without signals.
    pub fn is_empty(&self) -> bool {
        self.work.is_empty()
    }

    /// One sample of every signal: `inputs[c]` in, `outputs[c]` out (both as long as
    /// the orders).
    pub fn step(&mut self, inputs: &[f64], outputs: &mut [f64]) {
        for (w, &c) in self.work.iter_mut().zip(&self.sorted) {
            *w = inputs[c];
        }
        let mut offset = 0;
        for (j, &m) in self.active.iter().enumerate() {
            let (a, b0, b1, gain) = if j == 0 { self.first } else { self.rest };
            let y = &mut self.y[offset..offset + m];
            let x_prev = &mut self.x_prev[offset..offset + m];
            let work = &mut self.work[..m];
            if self.primed {
                for ((y, x_prev), w) in y.iter_mut().zip(x_prev.iter_mut()).zip(work.iter_mut()) {
                    let x = *w;
                    *y = a * *y + gain * (b0 * x + b1 * *x_prev);
                    *x_prev = x;
                    *w = *y;
                }
            } else {
                for ((y, x_prev), w) in y.iter_mut().zip(x_prev.iter_mut()).zip(work.iter_mut()) {
                    *x_prev = *w;
                    *y = gain * *w;
                    *w = *y;
                }
            }
            offset += m;
        }
        self.primed = true;
        for (w, &c) in self.work.iter().zip(&self.sorted) {
            outputs[c] = *w;
        }
    }
}

/// How the flexible-motion observers differentiate an estimated angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Differentiator {
    /// Causal filtered derivative `D = s·P`, `P = g_d/(s+g_d)`, applied once for
    /// the velocity and twice for the acceleration (`s² P²`). Usable in a
    /// control loop; the price is the lag `P²` per chain stage, which the
    /// observer chain carries consistently (see `flexible_motion_observer`).
    Filtered {
        /// Bandwidth `g_d`, rad/s (> 0). No default; 5-20× the highest frequency of interest.
        bandwidth: f64,
    },
    /// Zero-phase Savitzky-Golay: a local polynomial fit over a centred window of
    /// `2·half_window + 1` samples. Non-causal: offline records only.
    SavitzkyGolay {
        /// Half window `M` (samples, ≥ 1): the window spans `2M+1` samples.
        half_window: usize,
        /// Polynomial order (≥ 2 so the second derivative exists, < 2M+1).
        order: usize,
    },
}

/// Savitzky-Golay smoothing and differentiation of a whole record (zero phase).
///
/// Interior points use the centred window; the `M` points at each end use the
/// polynomial fitted to the first (last) `2M+1` samples, evaluated at the point,
/// so the output has the input's length and no edge padding.
#[derive(Debug, Clone, PartialEq)]
pub struct SavitzkyGolay {
    half_window: usize,
    order: usize,
    /// `weights[d][j][w]`: weight of window sample `w` for derivative `d` at window position `j`.
    weights: [Vec<Vec<f64>>; 3],
}

impl SavitzkyGolay {
    /// Filter with half window `M ≥ 1` and polynomial order `2 ≤ order < 2M+1`.
    pub fn new(half_window: usize, order: usize) -> Result<Self, EstimatorError> {
        let len = half_window.saturating_mul(2).saturating_add(1);
        if half_window == 0 || order < 2 || order >= len {
            return Err(EstimatorError::InvalidParameter {
                name: "Savitzky-Golay order",
                value: order as f64,
                requirement: "2 <= order < 2*half_window + 1, half_window >= 1",
            });
        }
        // Vandermonde on window offsets u = w - M (dimensionless, dt = 1).
        let v = nalgebra::DMatrix::from_fn(len, order + 1, |w, p| {
            (w as f64 - half_window as f64).powi(p as i32)
        });
        // Least-squares projector onto polynomial coefficients: c = pinv(V) y.
        let pinv = v
            .clone()
            .pseudo_inverse(1e-12)
            .expect("Savitzky-Golay Vandermonde pseudo-inverse (non-degenerate by construction)");
        let mut weights: [Vec<Vec<f64>>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for (d, wd) in weights.iter_mut().enumerate() {
            for j in 0..len {
                let u = j as f64 - half_window as f64;
                // d-th derivative of Σ c_p u^p at u.
                let mut row = vec![0.0; len];
                for p in d..=order {
                    let mut coef = 1.0;
                    for q in 0..d {
                        coef *= (p - q) as f64;
                    }
                    let upow = u.powi((p - d) as i32) * coef;
                    for (w, r) in row.iter_mut().enumerate() {
                        *r += upow * pinv[(p, w)];
                    }
                }
                wd.push(row);
            }
        }
        Ok(Self {
            half_window,
            order,
            weights,
        })
    }

    /// The half window `M` whose smoothing passband ends near `cutoff` (rad/s, > 0,
    /// below Nyquist) for polynomial `order` (≥ 2) at sample period `dt` (s, > 0), by
    /// Schafer's approximation of the −3 dB point, `f_c/f_Nyquist ≈ (order + 1)/(3.2 M − 4.6)`
    /// (R. W. Schafer, "What is a Savitzky-Golay filter?", IEEE Signal Processing
    /// Magazine 28(4), 2011); at least `order/2 + 1` so the window exceeds the order.
    pub fn half_window_for_cutoff(
        cutoff: f64,
        order: usize,
        dt: f64,
    ) -> Result<usize, EstimatorError> {
        positive("sample period", dt)?;
        positive("Savitzky-Golay cutoff", cutoff)?;
        let nyquist = std::f64::consts::PI / dt;
        if cutoff >= nyquist || order < 2 {
            return Err(EstimatorError::InvalidParameter {
                name: "Savitzky-Golay cutoff",
                value: cutoff,
                requirement: "below the Nyquist rate, with order >= 2",
            });
        }
        // In f64 and saturating: an absurd order or cutoff gives a huge window, not an overflow.
        let m = (((order as f64 + 1.0) * nyquist / cutoff + 4.6) / 3.2).ceil();
        Ok((m as usize).max(order / 2 + 1))
    }

    /// Half window `M`, samples.
    pub fn half_window(&self) -> usize {
        self.half_window
    }

    /// Polynomial order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Frequency response of the interior (centred) window for the `derivative`-th
    /// derivative (0, 1 or 2; others give 0) at `ω` (rad/s) and sample period `dt` (s):
    /// `Σ_w c_w e^{jω (w - M) dt} / dt^d`, the filter the record's inside sees.
    pub fn response(&self, derivative: usize, omega: f64, dt: f64) -> Complex<f64> {
        let Some(w) = self.weights.get(derivative) else {
            return Complex::new(0.0, 0.0);
        };
        let m = self.half_window;
        let sum: Complex<f64> = w[m]
            .iter()
            .enumerate()
            .map(|(i, c)| Complex::from_polar(*c, omega * (i as f64 - m as f64) * dt))
            .sum();
        sum * dt.powi(-(derivative as i32))
    }

    /// The `derivative`-th derivative (0, 1 or 2) of `input` sampled at `dt`.
    pub fn apply(
        &self,
        input: &[f64],
        derivative: usize,
        dt: f64,
    ) -> Result<Vec<f64>, EstimatorError> {
        positive("sample period", dt)?;
        if derivative > 2 {
            return Err(EstimatorError::InvalidParameter {
                name: "Savitzky-Golay derivative",
                value: derivative as f64,
                requirement: "0, 1 or 2",
            });
        }
        let len = 2 * self.half_window + 1;
        if input.len() < len {
            return Err(EstimatorError::RecordTooShort {
                needed: len,
                got: input.len(),
            });
        }
        let m = self.half_window;
        let scale = dt.powi(-(derivative as i32));
        let w = &self.weights[derivative];
        let n = input.len();
        let dot = |row: &[f64], start: usize| -> f64 {
            row.iter()
                .zip(&input[start..start + len])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                * scale
        };
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let v = if k < m {
                dot(&w[k], 0)
            } else if k + m >= n {
                dot(&w[len - (n - k)], n - len)
            } else {
                dot(&w[m], k - m)
            };
            out.push(v);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bank gives each signal what its own cascade gives, bit for bit, orders 0 to
    /// 7 in any order, from a start that is not zero.
    #[test]
    fn the_bank_is_its_cascades() {
        let dt = 1e-4;
        let q = LowPass::new(300.0, dt).unwrap();
        let p = LowPass::with_gain(2000.0, 1.5, dt).unwrap();
        let orders = [3, 0, 7, 1, 3, 5];
        let mut bank = LowPassBank::new(&q, &p, &orders);
        let mut cascades: Vec<LowPassCascade> = orders
            .iter()
            .map(|&o| {
                let mut stages = vec![q.clone()];
                stages.extend(std::iter::repeat_n(p.clone(), o));
                LowPassCascade::new(stages)
            })
            .collect();
        let mut out = vec![0.0; orders.len()];
        for k in 0..500 {
            let inputs: Vec<f64> = (0..orders.len())
                .map(|c| 1.0 + (0.01 * k as f64 * (c + 1) as f64).sin())
                .collect();
            bank.step(&inputs, &mut out);
            for (c, f) in cascades.iter_mut().enumerate() {
                assert_eq!(
                    out[c].to_bits(),
                    f.step(inputs[c]).to_bits(),
                    "signal {c} at {k}"
                );
            }
        }
        assert_eq!(bank.len(), 6);
        assert!(LowPassBank::new(&q, &p, &[]).is_empty());
    }

    #[test]
    fn the_savitzky_golay_window_for_a_cutoff_passes_about_half_power_there() {
        let dt = 1e-3;
        for (cutoff, order) in [(52.0, 2), (52.0, 4), (200.0, 2), (20.0, 4)] {
            let m = SavitzkyGolay::half_window_for_cutoff(cutoff, order, dt).unwrap();
            let sg = SavitzkyGolay::new(m, order).unwrap();
            let gain = |w: f64| {
                let x: Vec<f64> = (0..20 * m + 4000)
                    .map(|k| (w * k as f64 * dt).sin())
                    .collect();
                let y = sg.apply(&x, 0, dt).unwrap();
                let inner = m..x.len() - m;
                let rms = |v: &[f64]| (inner.clone().map(|k| v[k] * v[k]).sum::<f64>()).sqrt();
                rms(&y) / rms(&x)
            };
            let (at, below, above) = (gain(cutoff), gain(0.3 * cutoff), gain(3.0 * cutoff));
            assert!(
                (0.55..0.85).contains(&at),
                "cutoff {cutoff} order {order}: M {m}, gain {at}"
            );
            assert!(below > 0.95 && above < 0.3, "{below} {above}");
        }
        assert!(SavitzkyGolay::half_window_for_cutoff(4000.0, 2, dt).is_err());
        assert!(SavitzkyGolay::half_window_for_cutoff(f64::NAN, 2, dt).is_err());
        // Absurd orders and cutoffs (a fuzzed scenario) saturate instead of overflowing.
        assert!(SavitzkyGolay::half_window_for_cutoff(1.0, usize::MAX, dt).unwrap() > 1 << 60);
        assert!(SavitzkyGolay::half_window_for_cutoff(1e-300, 2, dt).unwrap() > 1 << 60);
        assert!(SavitzkyGolay::new(usize::MAX, usize::MAX).is_err());
    }

    #[test]
    fn low_pass_step_response_is_exact_for_piecewise_linear_input() {
        // A ramp from 0 to 1 over the first sample, then 1: FOH is exact for it.
        let (g, dt) = (100.0, 1e-4);
        let mut q = LowPass::new(g, dt).unwrap();
        q.step(0.0);
        for k in 1..2000 {
            let y = q.step(1.0);
            let t = k as f64 * dt;
            // Exact response to the ramp-then-step input.
            let ramp = |t: f64| t - (1.0 - (-g * t).exp()) / g;
            let exact = (ramp(t) - ramp(t - dt)) / dt;
            assert!((y - exact).abs() < 1e-12, "k={k}: {y} vs {exact}");
        }
    }

    #[test]
    fn low_pass_matches_continuous_sine_response() {
        let (g, dt, w) = (100.0, 1e-4, 30.0);
        let mut q = LowPass::new(g, dt).unwrap();
        let h = nalgebra::Complex::new(g, 0.0) / nalgebra::Complex::new(g, w);
        let mut max_err: f64 = 0.0;
        for k in 0..100_000 {
            let t = k as f64 * dt;
            let y = q.step((w * t).sin());
            if t > 0.2 {
                let exact = (h * nalgebra::Complex::new(0.0, w * t).exp()).im;
                max_err = max_err.max((y - exact).abs());
            }
        }
        assert!(max_err < 1e-6, "{max_err}");
    }

    #[test]
    fn low_pass_derivative_of_ramp_converges_to_slope() {
        let (g, dt) = (200.0, 1e-4);
        let mut d = LowPassDerivative::new(g, dt).unwrap();
        let mut y = 0.0;
        for k in 0..10_000 {
            y = d.step(3.0 * k as f64 * dt);
        }
        assert!((y - 3.0).abs() < 1e-9, "{y}");
    }

    #[test]
    fn trapezoid_integrates_quadratic_exactly_up_to_rule_error() {
        let dt = 1e-3;
        let xs: Vec<f64> = (0..=1000).map(|k| (k as f64 * dt).cos()).collect();
        let y = TrapezoidalIntegrator::integrate(&xs, dt).unwrap();
        assert!((y[1000] - 1f64.sin()).abs() < 1e-7);
    }

    #[test]
    fn savitzky_golay_differentiates_polynomials_exactly() {
        let dt = 0.01;
        let sg = SavitzkyGolay::new(5, 3).unwrap();
        let f = |t: f64| 1.0 + 2.0 * t - 0.5 * t * t + 0.25 * t * t * t;
        let x: Vec<f64> = (0..50).map(|k| f(k as f64 * dt)).collect();
        let d1 = sg.apply(&x, 1, dt).unwrap();
        let d2 = sg.apply(&x, 2, dt).unwrap();
        for k in 0..50 {
            let t = k as f64 * dt;
            assert!((d1[k] - (2.0 - t + 0.75 * t * t)).abs() < 1e-8, "d1 {k}");
            assert!((d2[k] - (-1.0 + 1.5 * t)).abs() < 1e-6, "d2 {k}");
        }
    }

    #[test]
    fn compliance_static_gain_with_zero_damping() {
        let mut c = Compliance::new(2.0, 0.0, 1e-3).unwrap();
        assert_eq!(c.step(4.0), 2.0);
        assert!(Compliance::new(0.0, 1.0, 1e-3).is_err());
    }
}
