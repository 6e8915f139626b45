//! Full-band stiffness and damping identification (docs/DESIGN.md §3 "Beyond the
//! paper"), offline: a fit of the chain's **driving-point impedance** at the
//! lines of a periodic multisine, which needs no rigid assumption, no double
//! integration and so has no drift.
//!
//! # The model
//!
//! With the motor angle as the input, the chain is a passive load whose
//! impedance seen from the motor is built mass by mass from the tip
//! ([`driving_point_impedance`]):
//!
//! ```text
//! Z_n = -J_n ω²,   through link i: Z'_i = Z_i K_i/(K_i + Z_i),  K_i = k_i + jωB_i,
//! at mass i-1:  Z_{i-1} = -J_{i-1} ω² + Z'_i,        τ_ref(jω) = Z'_1(jω) θ_m(jω).
//! ```
//!
//! # The measurement
//!
//! `τ̂_ref` (the crate's reflected-torque observer) and `Q[θ_m]` carry the same
//! `Q`, so their ratio at each line is `Z'_1` with `Q` cancelled exactly. The
//! discrete observer estimates the **hat-weighted mean** of `τ_ref` over
//! `[t_{k-2}, t_k]` ([`crate::sample`]), whose response to a line at `ω` is
//! `sinc²(ω dt/2)` (real, 0.6 % at 277 rad/s and 1 kHz): it is divided out.
//! Phasors are taken over whole periods of the multisine after a settling
//! window, of the **first differences** of both signals ([`DIFFERENCES`];
//! the ratio is unchanged, and each phasor is divided by `1 - e^{-jω dt}` to
//! restore it). The motor wanders: its rigid mode creeps under the rectified
//! ripple and friction torques, a non-periodic drift of tenths of a radian,
//! a thousand times the response at the mid lines, and its leakage onto the
//! lines ruined the fit (k off by 7 %). Differencing cuts that leakage by
//! `ω_drift/ω`; the chain is linear, so `τ_ref = Z'_1 θ_m` holds for the
//! drift as well and nothing else is lost. A linear trend of the differenced
//! signals (a quadratic drift) is removed jointly with the lines (it is not
//! orthogonal to them). With two or more periods, the spread
//! of the per-period impedances gives each line its own noise level, which
//! weights the fit; with one period every line counts the same.
//!
//! # The fit
//!
//! Levenberg-Marquardt on the log-parameters (`ln k_i`, `ln B_i`: positive by
//! construction, relative steps), residual `ln(Z_model/Z_measured)` (real part:
//! log-magnitude error, imaginary part: phase error) at every line, uniform or
//! per-link values ([`Parameterization`]), and by default one scale of all the
//! inertias ([`FullbandIdentification::fit_inertia`]: the initial inertias give
//! the shape; the mass line below the first mode fixes `ΣJ`, the resonances
//! `k/J`), started from the best point of a
//! coarse scan of the overall stiffness scale so a guess off by a factor of
//! two still lands in the right valley. Standard errors come from the Jacobian
//! at the optimum (`σ̂² (JᵀJ)⁻¹`, `σ̂²` the weighted residual variance), with
//! its condition number.
//!
//! # Excitation
//!
//! [`ExcitationDesign`] builds the matching multisine: lines on the record's
//! DFT grid (`2π m/T`, integer periods), log-spaced from below the first mode
//! to above the last, plus dense lines through each resonance of the expected
//! chain (free-motor modes, where `Z'_1` has its zeros, and clamped-motor
//! modes, its poles), Schroeder phases, amplitude set for a given peak current.

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{EstimatorError, positive};
use crate::flexible_motion_observer::ChainParameters;
use crate::stiffness_identification::RigidRecord;

fn invalid(name: &'static str, value: f64, requirement: &'static str) -> EstimatorError {
    EstimatorError::InvalidParameter {
        name,
        value,
        requirement,
    }
}

/// `Z'_1(jω) = τ_ref/θ_m` of a chain at `ω` (rad/s), N·m/rad (module docs).
pub fn driving_point_impedance(
    inertias: &[f64],
    stiffness: &[f64],
    damping: &[f64],
    omega: f64,
) -> Complex<f64> {
    let n = inertias.len();
    let w2 = omega * omega;
    let mut z = Complex::new(-inertias[n - 1] * w2, 0.0);
    for i in (0..n).rev() {
        let k = Complex::new(stiffness[i], omega * damping[i]);
        let zp = z * k / (k + z);
        if i == 0 {
            return zp;
        }
        z = Complex::new(-inertias[i - 1] * w2, 0.0) + zp;
    }
    unreachable!("loop returns at i = 0")
}

/// The first free-motor mode of `chain` on a rotor of `rotor_inertia` (rad/s; the
/// first of [`chain_resonances`]), `None` when there is no finite positive one.
pub fn first_free_mode(rotor_inertia: f64, chain: &ChainParameters) -> Option<f64> {
    let (free, _) = chain_resonances(rotor_inertia, chain);
    free.first().copied().filter(|w| w.is_finite() && *w > 0.0)
}

/// Undamped natural frequencies (rad/s, ascending) of the chain driven by a
/// free motor of inertia `rotor_inertia` (kg·m²; the zeros of `J_m s² + Z'_1`,
/// rigid mode excluded), and with the motor clamped (the poles of `Z'_1`).
pub fn chain_resonances(rotor_inertia: f64, chain: &ChainParameters) -> (Vec<f64>, Vec<f64>) {
    let n = chain.len();
    let modes = |masses: &[f64], first_link_to_ground: bool| -> Vec<f64> {
        // K: links between consecutive masses; if the first mass is the chain's
        // mass 1 with the motor clamped, link 1 goes to ground.
        let m = masses.len();
        let mut k = DMatrix::<f64>::zeros(m, m);
        let offset = usize::from(!first_link_to_ground);
        for l in 0..n {
            // link l joins body l and body l+1 of the full system (0 = motor).
            let (a, b) = (
                l as isize - 1 + offset as isize,
                l as isize + offset as isize,
            );
            let kl = chain.stiffness[l];
            for (p, q) in [(a, a), (b, b)] {
                if p >= 0 {
                    k[(p as usize, q as usize)] += kl;
                }
            }
            if a >= 0 {
                k[(a as usize, b as usize)] -= kl;
                k[(b as usize, a as usize)] -= kl;
            }
        }
        let s = DMatrix::from_fn(m, m, |i, j| k[(i, j)] / (masses[i] * masses[j]).sqrt());
        let Some(eig) = nalgebra::SymmetricEigen::try_new(s, f64::EPSILON, 100_000) else {
            return Vec::new();
        };
        let mut w: Vec<f64> = eig
            .eigenvalues
            .iter()
            .filter(|&&l| l > 1e-9 * k.norm() / masses.iter().cloned().fold(f64::MAX, f64::min))
            .map(|l| l.sqrt())
            .collect();
        w.sort_by(f64::total_cmp);
        w
    };
    let mut all = vec![rotor_inertia];
    all.extend_from_slice(&chain.inertias);
    (modes(&all, false), modes(&chain.inertias, true))
}

/// A periodic multisine excitation on the record's DFT grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    /// Period `T`, s (every line makes a whole number of cycles in it).
    pub period: f64,
    /// Line frequencies, rad/s, ascending, multiples of `2π/T`.
    pub lines: Vec<f64>,
    /// Amplitude of every line, A.
    pub amplitude: f64,
    /// Phase of each line, rad: the current is `Σ a sin(ω_i t + φ_i)`.
    pub phases: Vec<f64>,
    /// Peak of the current over one period at the sample instants, A.
    pub peak: f64,
}

impl Excitation {
    /// The current at time `t`, A.
    pub fn value(&self, t: f64) -> f64 {
        self.lines
            .iter()
            .zip(&self.phases)
            .map(|(w, p)| self.amplitude * (w * t + p).sin())
            .sum()
    }
}

/// Design of a multisine for [`FullbandIdentification`] (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationDesign {
    /// Sample period `dt`, s (> 0).
    pub sample_period: f64,
    /// Multisine period `T`, s (> 0, a whole number of samples): line spacing `2π/T`.
    pub period: f64,
    /// Lowest log-spaced line, rad/s (> 0).
    pub low: f64,
    /// Highest log-spaced line, rad/s (< π/dt).
    pub high: f64,
    /// Number of log-spaced lines from `low` to `high`. Default 24.
    pub log_lines: usize,
    /// Expected resonances, rad/s (e.g. from [`chain_resonances`] of a first guess).
    pub resonances: Vec<f64>,
    /// Lines spread evenly through `[ω_r(1 - span), ω_r(1 + span)]` for each resonance. Default 9.
    pub lines_per_resonance: usize,
    /// Relative half-width of the band around each resonance. Default 0.1.
    pub resonance_span: f64,
    /// Peak current, A (> 0).
    pub peak_current: f64,
}

impl ExcitationDesign {
    /// A design with the defaults above, lines from `0.1 ω_min` to `2 ω_max` of the given resonances.
    pub fn new(sample_period: f64, period: f64, resonances: Vec<f64>, peak_current: f64) -> Self {
        let lo = resonances.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = resonances.iter().cloned().fold(0.0, f64::max);
        Self {
            sample_period,
            period,
            low: 0.1 * lo,
            high: (2.0 * hi).min(0.5 * std::f64::consts::PI / sample_period),
            log_lines: 24,
            resonances,
            lines_per_resonance: 9,
            resonance_span: 0.1,
            peak_current,
        }
    }

    /// Build the excitation.
    pub fn design(&self) -> Result<Excitation, EstimatorError> {
        positive("sample period", self.sample_period)?;
        positive("multisine period", self.period)?;
        positive("peak current", self.peak_current)?;
        positive("lowest line", self.low)?;
        let samples = self.period / self.sample_period;
        if (samples - samples.round()).abs() > 1e-6 * samples {
            return Err(invalid(
                "multisine period / sample period",
                samples,
                "a whole number of samples",
            ));
        }
        let nyquist = std::f64::consts::PI / self.sample_period;
        if !(self.high > self.low && self.high < nyquist) {
            return Err(invalid(
                "highest line",
                self.high,
                "above low and below π/dt",
            ));
        }
        let grid = std::f64::consts::TAU / self.period;
        let max_m = ((nyquist / grid).ceil() as u64).saturating_sub(1);
        let mut ms: Vec<u64> = Vec::new();
        let mut push = |w: f64| {
            let m = (w / grid).round().max(1.0) as u64;
            if m <= max_m && !ms.contains(&m) {
                ms.push(m);
            }
        };
        let nl = self.log_lines.max(2);
        for i in 0..nl {
            let f = i as f64 / (nl - 1) as f64;
            push(self.low * (self.high / self.low).powf(f));
        }
        for &r in &self.resonances {
            positive("resonance", r)?;
            let np = self.lines_per_resonance.max(1);
            for i in 0..np {
                let f = if np == 1 {
                    0.0
                } else {
                    -1.0 + 2.0 * i as f64 / (np - 1) as f64
                };
                push(r * (1.0 + self.resonance_span * f));
            }
        }
        ms.sort_unstable();
        let lines: Vec<f64> = ms.iter().map(|&m| m as f64 * grid).collect();
        let l = lines.len() as f64;
        let phases: Vec<f64> = (1..=lines.len())
            .map(|i| -std::f64::consts::PI * (i * (i - 1)) as f64 / l)
            .collect();
        let mut unit = Excitation {
            period: self.period,
            lines,
            amplitude: 1.0,
            phases,
            peak: 0.0,
        };
        let n = samples.round() as usize;
        let peak = (0..n)
            .map(|k| unit.value(k as f64 * self.sample_period).abs())
            .fold(0.0, f64::max);
        unit.amplitude = self.peak_current / peak;
        unit.peak = self.peak_current;
        Ok(unit)
    }
}

/// How many times both signals are differenced before their phasors are taken
/// (the settling window is at least this many samples, since each difference
/// needs the sample before)
/// (module docs, "The measurement"): 1. Measured on the 5-mass chain of
/// `tests/beyond_fullband.rs` at the `lab` preset: none, k_1 -6.7 %; once, -0.07 %;
/// twice, the same k but the lowest lines 10× noisier (encoder quantization).
pub const DIFFERENCES: usize = 1;

/// Measured phasors at one excited line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePhasor {
    /// Line frequency, rad/s.
    pub frequency: f64,
    /// `τ_ref` phasor (hat window divided out), N·m (complex amplitude: `x = Re(X e^{jωt})`).
    pub torque: Complex<f64>,
    /// `θ_m` phasor, rad.
    pub angle: Complex<f64>,
    /// Standard deviation of `ln(τ/θ)` at this line (dimensionless; 1 when unknown): the fit's weight is its inverse.
    pub log_std: f64,
}

impl LinePhasor {
    /// Measured impedance `τ/θ`, N·m/rad.
    pub fn impedance(&self) -> Complex<f64> {
        self.torque / self.angle
    }
}

/// Which parameters the fit estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Parameterization {
    /// One scale for all stiffnesses and one for all dampings, keeping the initial
    /// guess's link-to-link ratios (uniform chain: all ratios 1). Default.
    #[default]
    Uniform,
    /// `k_i`, `B_i` for every link.
    PerLink,
}

/// Offline full-band identification (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FullbandIdentification {
    /// Sample period `dt`, s (> 0).
    pub sample_period: f64,
    /// Chain inertias are `initial.inertias` (known); `initial.stiffness`, `.damping`
    /// are the first guess (and the link ratios for [`Parameterization::Uniform`]).
    pub initial: ChainParameters,
    /// Excited lines, rad/s (multiples of `2π/period`).
    pub lines: Vec<f64>,
    /// Multisine period `T`, s.
    pub period: f64,
    /// Time at the start left out (transients), s (≥ 0).
    pub settle_time: f64,
    /// Uniform or per-link values. Default uniform.
    pub parameterization: Parameterization,
    /// Levenberg-Marquardt iteration limit. Default 200.
    pub max_iterations: usize,
    /// Divide out the observer's hat window `sinc²(ω dt/2)` from the torque phasors. Default true.
    pub hat_window_correction: bool,
    /// Fit one scale of every inertia (`initial.inertias` give the shape) beside the
    /// stiffness and damping: below the first mode `Z'_1 → -ΣJ ω²` fixes it, and a
    /// CAD model's inertias are a few percent off. Default true.
    pub fit_inertia: bool,
}

impl FullbandIdentification {
    /// Identification of the lines of `excitation` with the first guess `initial`.
    pub fn new(
        sample_period: f64,
        initial: ChainParameters,
        excitation: &Excitation,
        settle_time: f64,
    ) -> Self {
        Self {
            sample_period,
            initial,
            lines: excitation.lines.clone(),
            period: excitation.period,
            settle_time,
            parameterization: Parameterization::Uniform,
            max_iterations: 200,
            hat_window_correction: true,
            fit_inertia: true,
        }
    }

    /// Set the parameterization (builder style).
    pub fn parameterization(mut self, p: Parameterization) -> Self {
        self.parameterization = p;
        self
    }

    /// Phasors of `τ̂_ref` and `Q[θ_m]` at every line over the whole periods after `settle_time`.
    pub fn phasors(
        &self,
        record: &RigidRecord,
    ) -> Result<(Vec<LinePhasor>, usize), EstimatorError> {
        let dt = self.sample_period;
        positive("sample period", dt)?;
        positive("multisine period", self.period)?;
        let n_all = record.reflected_torque.len();
        if record.motor_angle.len() != n_all {
            return Err(EstimatorError::LengthMismatch {
                what: "motor angle",
                expected: n_all,
                got: record.motor_angle.len(),
            });
        }
        let p = (self.period / dt).round() as usize;
        let skip = ((self.settle_time.max(0.0) / dt).round() as usize).max(DIFFERENCES);
        let periods = n_all.saturating_sub(skip) / p.max(1);
        if periods == 0 || p < 4 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + p.max(4),
                got: n_all,
            });
        }
        let grid = std::f64::consts::TAU / self.period;
        for &w in &self.lines {
            let m = w / grid;
            if !(w > 0.0
                && (m - m.round()).abs() < 1e-6 * m.max(1.0)
                && w < std::f64::consts::PI / dt)
            {
                return Err(invalid(
                    "line frequency",
                    w,
                    "a positive multiple of 2π/period below π/dt",
                ));
            }
        }
        let n = periods * p;
        let l = self.lines.len();
        if l == 0 {
            return Err(invalid("number of lines", 0.0, "at least one excited line"));
        }
        // Basis values: cos/sin of every line over one period (the same in every period).
        let (cosb, sinb): (Vec<Vec<f64>>, Vec<Vec<f64>>) = self
            .lines
            .iter()
            .map(|w| {
                (0..p)
                    .map(|k| (w * k as f64 * dt).sin_cos())
                    .map(|(s, c)| (c, s))
                    .unzip()
            })
            .unzip();
        // Trend removal (Frisch-Waugh): t̃ = t minus its projection on {1, lines}.
        let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let project = |x: &[f64]| -> (f64, Vec<(f64, f64)>) {
            let mean = x.iter().sum::<f64>() / n as f64;
            let cs = (0..l)
                .map(|j| {
                    let (mut c, mut s) = (0.0, 0.0);
                    for (k, v) in x.iter().enumerate() {
                        c += v * cosb[j][k % p];
                        s += v * sinb[j][k % p];
                    }
                    (2.0 * c / n as f64, 2.0 * s / n as f64)
                })
                .collect();
            (mean, cs)
        };
        let (tm, tcs) = project(&t);
        let t_res: Vec<f64> = (0..n)
            .map(|k| {
                t[k] - tm
                    - (0..l)
                        .map(|j| tcs[j].0 * cosb[j][k % p] + tcs[j].1 * sinb[j][k % p])
                        .sum::<f64>()
            })
            .collect();
        let tt: f64 = t_res.iter().map(|x| x * x).sum();
        let detrend = |x: &[f64]| -> Vec<f64> {
            let b = x.iter().zip(&t_res).map(|(a, b)| a * b).sum::<f64>() / tt;
            x.iter().zip(&t).map(|(v, t)| v - b * t).collect()
        };
        let d = DIFFERENCES;
        let difference = |x: &[f64]| -> Vec<f64> {
            (skip..skip + n)
                .map(|k| {
                    let mut c = 1.0;
                    let mut acc = 0.0;
                    for i in 0..=d {
                        acc += c * x[k - i];
                        c *= -((d - i) as f64) / (i + 1) as f64;
                    }
                    acc
                })
                .collect()
        };
        let tau = detrend(&difference(&record.reflected_torque));
        let th = detrend(&difference(&record.motor_angle));
        // Per-period phasors X = c - j s (x = c cos + s sin).
        let phasor = |x: &[f64], j: usize| -> Complex<f64> {
            let (mut c, mut s) = (0.0, 0.0);
            for k in 0..x.len() {
                c += x[k] * cosb[j][k % p];
                s += x[k] * sinb[j][k % p];
            }
            let f = 2.0 / x.len() as f64;
            Complex::new(f * c, -f * s)
        };
        let mut out = Vec::with_capacity(l);
        for (j, &w) in self.lines.iter().enumerate() {
            let hat = if self.hat_window_correction {
                let x = 0.5 * w * dt;
                let s = x.sin() / x;
                s * s
            } else {
                1.0
            };
            let undo = (Complex::new(1.0, 0.0) - Complex::from_polar(1.0, -w * dt)).powi(d as i32);
            let torque = phasor(&tau, j) / hat / undo;
            let angle = phasor(&th, j) / undo;
            let log_std = if periods >= 2 {
                // ln(z_q / z̄), not ln z_q - ln z̄: the difference of two logs wraps by
                // 2πj when z sits near the negative real axis.
                let z_mean = torque / angle;
                let var: f64 = (0..periods)
                    .map(|q| {
                        let r = q * p..(q + 1) * p;
                        let zq = (phasor(&tau[r.clone()], j) / hat) / phasor(&th[r], j);
                        (zq / z_mean).ln().norm_sqr()
                    })
                    .sum::<f64>()
                    / ((periods - 1) * periods) as f64;
                var.sqrt()
            } else {
                1.0
            };
            out.push(LinePhasor {
                frequency: w,
                torque,
                angle,
                log_std,
            });
        }
        if periods >= 2 {
            // Floor the noise estimates (a line with a lucky zero spread must not dominate).
            let mut s: Vec<f64> = out.iter().map(|x| x.log_std).collect();
            s.sort_by(f64::total_cmp);
            let floor = 0.1 * s[s.len() / 2];
            for x in &mut out {
                x.log_std = x.log_std.max(floor).max(1e-12);
            }
        }
        Ok((out, periods))
    }

    /// Fit a record (`τ̂_ref` and `Q[θ_m]` from the reflected-torque observer).
    pub fn identify(&self, record: &RigidRecord) -> Result<FullbandReport, EstimatorError> {
        let (phasors, periods) = self.phasors(record)?;
        let mut r = self.identify_phasors(&phasors)?;
        r.periods = periods;
        Ok(r)
    }

    /// Number of stiffness and damping parameters.
    fn chain_parameters(&self) -> usize {
        match self.parameterization {
            Parameterization::Uniform => 2,
            Parameterization::PerLink => 2 * self.initial.len(),
        }
    }

    /// Inertias, stiffnesses and dampings of the log-parameters `theta`.
    fn expand(&self, theta: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = self.initial.len();
        let (k, b) = match self.parameterization {
            Parameterization::Uniform => (
                self.initial
                    .stiffness
                    .iter()
                    .map(|k| k * theta[0].exp())
                    .collect(),
                self.initial
                    .damping
                    .iter()
                    .map(|b| b * theta[1].exp())
                    .collect(),
            ),
            Parameterization::PerLink => (
                (0..n).map(|i| theta[i].exp()).collect(),
                (0..n).map(|i| theta[n + i].exp()).collect(),
            ),
        };
        let scale = if self.fit_inertia {
            theta[self.chain_parameters()].exp()
        } else {
            1.0
        };
        let j = self.initial.inertias.iter().map(|j| j * scale).collect();
        (j, k, b)
    }

    fn residuals(&self, phasors: &[LinePhasor], theta: &[f64], out: &mut DVector<f64>) {
        let (j, k, b) = self.expand(theta);
        for (l, ph) in phasors.iter().enumerate() {
            let z = driving_point_impedance(&j, &k, &b, ph.frequency);
            let r = (z / ph.impedance()).ln() / ph.log_std;
            out[2 * l] = r.re;
            out[2 * l + 1] = r.im;
        }
    }

    /// Fit measured phasors directly (e.g. from another phasor estimator).
    pub fn identify_phasors(
        &self,
        phasors: &[LinePhasor],
    ) -> Result<FullbandReport, EstimatorError> {
        let c = &self.initial;
        let n = c.len();
        if n == 0 || c.stiffness.len() != n || c.damping.len() != n {
            return Err(EstimatorError::InvalidChain(format!(
                "{n} masses need {n} initial stiffness and damping values"
            )));
        }
        for i in 0..n {
            positive("inertia", c.inertias[i])?;
            positive("initial stiffness", c.stiffness[i])?;
            positive("initial damping (the fit is on ln B)", c.damping[i])?;
        }
        let np = self.chain_parameters() + usize::from(self.fit_inertia);
        let m = 2 * phasors.len();
        if m <= np {
            return Err(EstimatorError::RecordTooShort {
                needed: np / 2 + 1,
                got: phasors.len(),
            });
        }
        for ph in phasors {
            let z = ph.impedance();
            if !(z.re.is_finite() && z.im.is_finite() && z.norm() > 0.0 && ph.log_std > 0.0) {
                return Err(invalid(
                    "line impedance",
                    ph.frequency,
                    "finite, non-zero torque and angle phasors with a positive noise level",
                ));
            }
        }
        let mut theta: Vec<f64> = match self.parameterization {
            Parameterization::Uniform => vec![0.0, 0.0],
            Parameterization::PerLink => c
                .stiffness
                .iter()
                .chain(&c.damping)
                .map(|v| v.ln())
                .collect(),
        };
        if self.fit_inertia {
            theta.push(0.0);
        }
        let mut r = DVector::<f64>::zeros(m);
        let cost = |s: &Self, th: &[f64], r: &mut DVector<f64>| -> f64 {
            s.residuals(phasors, th, r);
            r.norm_squared()
        };
        // Coarse scan of the overall stiffness scale (damping ratio kept: B ∝ √k).
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..=80 {
            let ls = (-2.0 + 4.0 * i as f64 / 80.0) * std::f64::consts::LN_2;
            let mut th = theta.clone();
            match self.parameterization {
                Parameterization::Uniform => {
                    th[0] += ls;
                    th[1] += 0.5 * ls;
                }
                Parameterization::PerLink => {
                    for j in 0..n {
                        th[j] += ls;
                        th[n + j] += 0.5 * ls;
                    }
                }
            }
            let cst = cost(self, &th, &mut r);
            if cst < best.0 {
                best = (cst, ls);
            }
        }
        match self.parameterization {
            Parameterization::Uniform => {
                theta[0] += best.1;
                theta[1] += 0.5 * best.1;
            }
            Parameterization::PerLink => {
                for j in 0..n {
                    theta[j] += best.1;
                    theta[n + j] += 0.5 * best.1;
                }
            }
        }
        // Levenberg-Marquardt.
        let jacobian = |s: &Self, th: &[f64]| -> DMatrix<f64> {
            let mut jm = DMatrix::<f64>::zeros(m, np);
            let (mut rp, mut rm) = (DVector::zeros(m), DVector::zeros(m));
            let h = 1e-6;
            for q in 0..np {
                let mut tp = th.to_vec();
                tp[q] += h;
                s.residuals(phasors, &tp, &mut rp);
                tp[q] -= 2.0 * h;
                s.residuals(phasors, &tp, &mut rm);
                jm.set_column(q, &((&rp - &rm) / (2.0 * h)));
            }
            jm
        };
        let mut f = cost(self, &theta, &mut r);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < self.max_iterations {
            iterations += 1;
            let jm = jacobian(self, &theta);
            self.residuals(phasors, &theta, &mut r);
            let jtj = jm.transpose() * &jm;
            let g = jm.transpose() * &r;
            let mut improved = false;
            for _ in 0..30 {
                let mut a = jtj.clone();
                for q in 0..np {
                    a[(q, q)] += lambda * jtj[(q, q)].max(1e-12);
                }
                let Some(step) = a.cholesky().map(|ch| ch.solve(&(-&g))) else {
                    lambda *= 10.0;
                    continue;
                };
                let trial: Vec<f64> = theta.iter().zip(step.iter()).map(|(t, s)| t + s).collect();
                let mut rt = DVector::zeros(m);
                let ft = cost(self, &trial, &mut rt);
                if ft < f {
                    let rel = (f - ft) / f.max(f64::MIN_POSITIVE);
                    let small = step.amax() < 1e-10;
                    theta = trial;
                    f = ft;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    if rel < 1e-14 || small {
                        converged = true;
                    }
                    break;
                }
                lambda *= 4.0;
            }
            if !improved || converged {
                converged = true;
                break;
            }
        }
        // Standard errors and conditioning at the optimum.
        let jm = jacobian(self, &theta);
        let svd = nalgebra::SVD::try_new(jm, false, true, f64::EPSILON, 100_000).ok_or(
            EstimatorError::InvalidParameter {
                name: "full-band Jacobian",
                value: f64::NAN,
                requirement: "within floating-point range (its SVD did not converge)",
            },
        )?;
        let sv = &svd.singular_values;
        let smax = sv.iter().cloned().fold(0.0, f64::max);
        let smin = sv.iter().cloned().fold(f64::INFINITY, f64::min);
        let condition_number = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        let dof = (m - np) as f64;
        let sigma2 = f / dof;
        // The covariance σ² (JᵀJ)⁺ from the SVD J = U S Vᵀ: the variance of parameter q
        // is σ² Σ_i V_qi² / s_i² over the resolved directions; a direction the record
        // does not resolve (s_i at rounding level: a damping driven to the boundary,
        // where its log parameter's column vanishes) makes every parameter in it
        // unidentified (infinite), and only those: the inverse of the singular JᵀJ had
        // made every standard error infinite.
        let resolved = smax * (m.max(np) as f64) * f64::EPSILON;
        let vt = svd.v_t.as_ref();
        let se = |q: usize| -> f64 {
            let Some(vt) = vt else {
                return f64::INFINITY;
            };
            let mut var = 0.0;
            for (i, &s) in sv.iter().enumerate() {
                let c = vt[(i, q)];
                if s > resolved {
                    var += (c / s) * (c / s);
                } else if c.abs() > 1e-6 {
                    return f64::INFINITY;
                }
            }
            (var * sigma2).max(0.0).sqrt()
        };
        let (inertias, stiffness, damping) = self.expand(&theta);
        let (inertia_scale, inertia_scale_se) = if self.fit_inertia {
            let q = self.chain_parameters();
            (theta[q].exp(), theta[q].exp() * se(q))
        } else {
            (1.0, 0.0)
        };
        let (stiffness_se, damping_se): (Vec<f64>, Vec<f64>) = match self.parameterization {
            Parameterization::Uniform => (
                stiffness.iter().map(|k| k * se(0)).collect(),
                damping.iter().map(|b| b * se(1)).collect(),
            ),
            Parameterization::PerLink => (
                (0..n).map(|i| stiffness[i] * se(i)).collect(),
                (0..n).map(|i| damping[i] * se(n + i)).collect(),
            ),
        };
        let model: Vec<Complex<f64>> = phasors
            .iter()
            .map(|ph| driving_point_impedance(&inertias, &stiffness, &damping, ph.frequency))
            .collect();
        let rel_err: f64 = phasors
            .iter()
            .zip(&model)
            .map(|(ph, z)| (z / ph.impedance()).ln().norm_sqr())
            .sum::<f64>()
            / phasors.len() as f64;
        Ok(FullbandReport {
            parameterization: self.parameterization,
            inertias,
            inertia_scale,
            inertia_scale_se,
            inertia_fitted: self.fit_inertia,
            stiffness,
            stiffness_se,
            damping,
            damping_se,
            condition_number,
            weighted_residual_variance: sigma2,
            log_residual_rms: rel_err.sqrt(),
            iterations,
            converged,
            periods: 0,
            lines: phasors.to_vec(),
            model,
        })
    }
}

/// Identified stiffness and damping and how far to trust them.
#[derive(Debug, Clone, PartialEq)]
pub struct FullbandReport {
    /// Uniform or per-link.
    pub parameterization: Parameterization,
    /// `J_1..J_n`, kg·m²: the initial inertias times [`Self::inertia_scale`] (in the
    /// actuator anchor's torque scale, like `k` and `B`).
    pub inertias: Vec<f64>,
    /// The fitted scale of the initial inertias (1 when not fitted), dimensionless.
    pub inertia_scale: f64,
    /// Its standard error (0 when not fitted).
    pub inertia_scale_se: f64,
    /// True when the inertia scale was fitted.
    pub inertia_fitted: bool,
    /// `k_1..k_n`, N·m/rad (in the actuator anchor's torque scale).
    pub stiffness: Vec<f64>,
    /// Standard error of each `k_i`, N·m/rad.
    pub stiffness_se: Vec<f64>,
    /// `B_1..B_n`, N·m·s/rad.
    pub damping: Vec<f64>,
    /// Standard error of each `B_i`, N·m·s/rad.
    pub damping_se: Vec<f64>,
    /// 2-norm condition number of the Jacobian in log-parameters.
    pub condition_number: f64,
    /// Weighted residual sum of squares per degree of freedom (≈ 1 when the noise
    /// weights are right and the model fits), dimensionless.
    pub weighted_residual_variance: f64,
    /// RMS over the lines of `|ln(Z_model/Z_measured)|` (unweighted), dimensionless.
    pub log_residual_rms: f64,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// True when the fit stopped on a small step rather than the iteration limit.
    pub converged: bool,
    /// Whole multisine periods averaged (0 when phasors were given directly).
    pub periods: usize,
    /// The measured phasors.
    pub lines: Vec<LinePhasor>,
    /// The fitted impedance at every line, N·m/rad.
    pub model: Vec<Complex<f64>>,
}

impl FullbandReport {
    /// The identified chain: fitted inertias, stiffness and damping.
    pub fn chain(&self) -> ChainParameters {
        ChainParameters {
            inertias: self.inertias.clone(),
            stiffness: self.stiffness.clone(),
            damping: self.damping.clone(),
        }
    }
}

impl std::fmt::Display for FullbandReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "full-band identification ({:?}): {} lines, {} periods, {} iterations{}, condition {:.3e}, \
             weighted residual variance {:.3e}, log-impedance residual rms {:.3e}",
            self.parameterization,
            self.lines.len(),
            self.periods,
            self.iterations,
            if self.converged {
                ""
            } else {
                " (iteration limit)"
            },
            self.condition_number,
            self.weighted_residual_variance,
            self.log_residual_rms
        )?;
        if self.inertia_fitted {
            writeln!(
                f,
                "  inertia scale {:.6} ± {:.2e} (ΣJ = {:.6e} kg·m²)",
                self.inertia_scale,
                self.inertia_scale_se,
                self.inertias.iter().sum::<f64>()
            )?;
        }
        for i in 0..self.stiffness.len() {
            writeln!(
                f,
                "  link {}: k = {:.6e} ± {:.2e} N·m/rad, B = {:.6e} ± {:.2e} N·m·s/rad",
                i + 1,
                self.stiffness[i],
                self.stiffness_se[i],
                self.damping[i],
                self.damping_se[i]
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE1: [f64; 3] = [5.1529e-4, 5.1529e-4, 6.1927e-4];

    /// The multisine designed at `chain`'s free and clamped resonances on the paper's
    /// rotor, 1 ms, 10 s periods.
    fn excitation_at_resonances(chain: &ChainParameters) -> Excitation {
        let (free, clamped) = chain_resonances(2.4e-5, chain);
        let mut res = free.clone();
        res.extend(&clamped);
        ExcitationDesign::new(1e-3, 10.0, res, 1.0)
            .design()
            .unwrap()
    }

    fn synthetic(chain: &ChainParameters, lines: &[f64]) -> Vec<LinePhasor> {
        lines
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let angle = Complex::from_polar(1e-3 * (1.0 + 0.1 * i as f64), 0.3 * i as f64);
                let z =
                    driving_point_impedance(&chain.inertias, &chain.stiffness, &chain.damping, w);
                LinePhasor {
                    frequency: w,
                    torque: z * angle,
                    angle,
                    log_std: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn impedance_is_the_rigid_inertia_at_low_frequency_and_one_mass_exact() {
        let z = driving_point_impedance(&TABLE1, &[1.5; 3], &[1e-3; 3], 1e-3);
        let total: f64 = TABLE1.iter().sum();
        assert!(((z.re / (-total * 1e-6)) - 1.0).abs() < 1e-5, "{z}");
        let (j, k, b, w) = (4e-4, 2.0, 3e-3, 40.0);
        let kk = Complex::new(k, w * b);
        let zj = Complex::new(-j * w * w, 0.0);
        let expect = zj * kk / (zj + kk);
        assert!((driving_point_impedance(&[j], &[k], &[b], w) - expect).norm() < 1e-12);
    }

    #[test]
    fn resonances_of_table1_match_the_simulator_modes() {
        let chain = ChainParameters::uniform(TABLE1.to_vec(), 1.5465, 0.0);
        let (free, clamped) = chain_resonances(2.09e-5, &chain);
        assert_eq!(free.len(), 3);
        assert_eq!(clamped.len(), 3);
        // |Z'_1| is infinite at the clamped modes.
        for w in &clamped {
            let z = driving_point_impedance(&TABLE1, &[1.5465; 3], &[0.0; 3], *w * (1.0 + 1e-9));
            assert!(z.norm() > 1e6, "{w}: {z}");
        }
        // -J_m ω² + Z'_1 = 0 (free motor) at the free modes.
        for w in &free {
            let z = driving_point_impedance(&TABLE1, &[1.5465; 3], &[0.0; 3], *w);
            assert!(
                (z.re - 2.09e-5 * w * w).abs() < 1e-6 * (2.09e-5 * w * w),
                "{w}: {z}"
            );
        }
    }

    /// A link without damping: the fit drives its B to the boundary (its log parameter
    /// down, its Jacobian column to nothing), and that row alone is unidentified; the
    /// other rows keep finite standard errors below their values (the inverse of the
    /// singular JᵀJ had made every one infinite, and the whole fit was thrown away).
    #[test]
    fn a_damping_at_the_boundary_leaves_the_other_rows_identified() {
        let truth = ChainParameters {
            inertias: vec![2e-4, 4e-4, 3e-4],
            stiffness: vec![3.0, 2.0, 2.5],
            damping: vec![1.5e-3, 0.0, 1.2e-3],
        };
        let exc = excitation_at_resonances(&truth);
        // Noise of 1e-4 in log magnitude on every line, so the standard errors are finite.
        let mut ph = synthetic(&truth, &exc.lines);
        for (i, p) in ph.iter_mut().enumerate() {
            p.torque *= Complex::from_polar(1.0 + 1e-4 * ((i * 7919) % 13) as f64 / 13.0, 1e-4);
        }
        let guess = ChainParameters {
            inertias: truth.inertias.clone(),
            stiffness: truth.stiffness.iter().map(|k| 1.3 * k).collect(),
            damping: vec![2e-3; 3],
        };
        let ident = FullbandIdentification::new(1e-3, guess, &exc, 0.0)
            .parameterization(Parameterization::PerLink);
        let r = ident.identify_phasors(&ph).unwrap();
        for i in 0..3 {
            assert!(
                (r.stiffness[i] / truth.stiffness[i] - 1.0).abs() < 1e-3,
                "{r}"
            );
            assert!(
                r.stiffness_se[i].is_finite() && r.stiffness_se[i] < 0.01 * r.stiffness[i],
                "k{i}: {r}"
            );
        }
        for i in [0, 2] {
            assert!((r.damping[i] / truth.damping[i] - 1.0).abs() < 0.05, "{r}");
            assert!(
                r.damping_se[i].is_finite() && r.damping_se[i] < r.damping[i],
                "{r}"
            );
        }
        assert!(r.damping[1] < 1e-5, "{r}");
        assert!(
            !crate::stiffness_identification::significant(r.damping[1], r.damping_se[1]),
            "B2 is not identified: {r}"
        );
        assert!(
            r.inertia_scale_se.is_finite() && r.inertia_scale_se < 1e-3,
            "{r}"
        );
    }

    #[test]
    fn exact_recovery_from_noise_free_phasors_uniform_and_per_link() {
        let truth = ChainParameters {
            inertias: vec![2e-4, 4e-4, 3e-4, 5e-4, 2.5e-4],
            stiffness: vec![3.0, 2.0, 2.5, 1.5, 1.0],
            damping: vec![1.5e-3, 1.0e-3, 1.2e-3, 8e-4, 5e-4],
        };
        let exc = excitation_at_resonances(&truth);
        let lines = exc.lines.clone();
        let ph = synthetic(&truth, &lines);
        let guess = ChainParameters {
            inertias: truth.inertias.clone(),
            stiffness: truth.stiffness.iter().map(|k| 1.6 * k).collect(),
            damping: truth.damping.iter().map(|b| 2.5 * b).collect(),
        };
        let mut ident = FullbandIdentification::new(1e-3, guess, &exc, 0.0)
            .parameterization(Parameterization::PerLink);
        let r = ident.identify_phasors(&ph).unwrap();
        for i in 0..5 {
            assert!(
                (r.stiffness[i] / truth.stiffness[i] - 1.0).abs() < 1e-8,
                "{r}"
            );
            assert!((r.damping[i] / truth.damping[i] - 1.0).abs() < 1e-6, "{r}");
        }
        assert!(r.condition_number.is_finite());
        // Uniform: a uniform truth, guess off by a factor 1.8 in k and 3 in B.
        let uniform = ChainParameters::uniform(TABLE1.to_vec(), 1.5465, 8.433e-4);
        let ph = synthetic(&uniform, &lines);
        ident.initial = ChainParameters::uniform(TABLE1.to_vec(), 1.8 * 1.5465, 3.0 * 8.433e-4);
        ident.parameterization = Parameterization::Uniform;
        let r = ident.identify_phasors(&ph).unwrap();
        assert!((r.stiffness[0] / 1.5465 - 1.0).abs() < 1e-9, "{r}");
        assert!((r.damping[0] / 8.433e-4 - 1.0).abs() < 1e-7, "{r}");
        assert!(r.stiffness_se[0] < 1e-9, "{r}");
        // Inertias given 7 % high (a CAD model): the scale is fitted with k and B.
        ident.initial.inertias = TABLE1.iter().map(|j| 1.07 * j).collect();
        let r = ident.identify_phasors(&ph).unwrap();
        assert!((r.inertia_scale * 1.07 - 1.0).abs() < 1e-9, "{r}");
        assert!((r.stiffness[0] / 1.5465 - 1.0).abs() < 1e-8, "{r}");
        assert!((r.inertias[2] / TABLE1[2] - 1.0).abs() < 1e-9, "{r}");
        // Held at the given inertias, the same phasors give a k off by about as much.
        ident.fit_inertia = false;
        let r = ident.identify_phasors(&ph).unwrap();
        assert!((r.stiffness[0] / 1.5465 - 1.0).abs() > 0.02, "{r}");
    }

    #[test]
    fn design_puts_lines_on_the_grid_with_the_requested_peak() {
        let d = ExcitationDesign::new(1e-3, 8.0, vec![51.8, 93.2, 277.7], 0.5);
        let e = d.design().unwrap();
        let grid = std::f64::consts::TAU / 8.0;
        for w in &e.lines {
            assert!(((w / grid) - (w / grid).round()).abs() < 1e-9);
        }
        assert!(e.lines.windows(2).all(|p| p[1] > p[0]));
        let peak = (0..8000)
            .map(|k| e.value(k as f64 * 1e-3).abs())
            .fold(0.0, f64::max);
        assert!((peak - 0.5).abs() < 1e-12, "{peak}");
        assert!(e.lines.iter().any(|w| (w - 51.8).abs() < 1.0));
        assert!(
            ExcitationDesign::new(1e-3, 8.0005, vec![50.0], 0.5)
                .design()
                .is_err()
        );
    }

    #[test]
    fn phasors_recover_lines_and_ignore_a_linear_trend() {
        let dt = 1e-3;
        let exc = ExcitationDesign::new(dt, 4.0, vec![60.0], 1.0)
            .design()
            .unwrap();
        let chain = ChainParameters::uniform(vec![4e-4], 2.0, 1e-3);
        let mut rec = RigidRecord::default();
        let n = 4 * 4000 + 500;
        for k in 0..n {
            let t = k as f64 * dt;
            let (mut th, mut tau) = (0.3 + 0.7 * t, 1e-3);
            for (w, p) in exc.lines.iter().zip(&exc.phases) {
                let x = Complex::from_polar(1e-3, *p - std::f64::consts::FRAC_PI_2);
                let z =
                    driving_point_impedance(&chain.inertias, &chain.stiffness, &chain.damping, *w);
                let e = Complex::from_polar(1.0, w * t);
                th += (x * e).re;
                tau += (z * x * e).re;
            }
            rec.reflected_torque.push(tau);
            rec.motor_angle.push(th);
            rec.motor_velocity.push(0.0);
        }
        let mut ident = FullbandIdentification::new(dt, chain.clone(), &exc, 0.5);
        ident.hat_window_correction = false;
        let (ph, periods) = ident.phasors(&rec).unwrap();
        assert_eq!(periods, 4);
        for p in &ph {
            let z = driving_point_impedance(
                &chain.inertias,
                &chain.stiffness,
                &chain.damping,
                p.frequency,
            );
            assert!(
                (p.impedance() / z - 1.0).norm() < 1e-9,
                "{}: {}",
                p.frequency,
                p.impedance() / z
            );
            // Z is near the negative real axis here: the per-period spread must not
            // see the 2π wrap of ln (it did: log_std 2π/√12).
            assert!(p.log_std < 1e-6, "{}: log_std {}", p.frequency, p.log_std);
        }
    }

    /// The motor creeps: a slow, non-periodic motion 200× the line amplitude, to
    /// which the chain responds with its own impedance. Differencing keeps most of
    /// its leakage off the lines.
    #[test]
    fn phasors_ignore_a_slow_non_periodic_drift() {
        let dt = 1e-3;
        let exc = ExcitationDesign::new(dt, 4.0, vec![60.0], 1.0)
            .design()
            .unwrap();
        let chain = ChainParameters::uniform(vec![4e-4, 3e-4], 2.0, 1e-3);
        let z_of =
            |w: f64| driving_point_impedance(&chain.inertias, &chain.stiffness, &chain.damping, w);
        let drift = [(0.2, 0.37), (0.05, 0.81)];
        let mut rec = RigidRecord::default();
        for k in 0..(4 * 4000 + 500) {
            let t = k as f64 * dt;
            let (mut th, mut tau) = (0.0, 0.0);
            let lines = exc
                .lines
                .iter()
                .zip(&exc.phases)
                .map(|(w, p)| (1e-3, *w, *p));
            for (a, w, p) in lines.chain(drift.iter().map(|&(a, w)| (a, w, 0.3))) {
                let x = Complex::from_polar(a, p) * Complex::from_polar(1.0, w * t);
                th += x.re;
                tau += (z_of(w) * x).re;
            }
            rec.reflected_torque.push(tau);
            rec.motor_angle.push(th);
            rec.motor_velocity.push(0.0);
        }
        let mut ident = FullbandIdentification::new(dt, chain.clone(), &exc, 0.5);
        ident.hat_window_correction = false;
        let (ph, _) = ident.phasors(&rec).unwrap();
        // The leakage left falls like (ω_drift/ω)²: measured 0.40 at 6 rad/s, 8e-3 at
        // 49 rad/s, 1.4e-3 at 119 rad/s; without differencing 1.7, 0.51 and 0.16.
        for p in &ph {
            let e = (p.impedance() / z_of(p.frequency)).ln().norm();
            let bound = 0.7 * (6.0 / p.frequency).powi(2);
            assert!(
                e < bound,
                "{} rad/s: |ln Z/Z_true| {e} > {bound}",
                p.frequency
            );
        }
    }
}
