//! Stiffness and damping identification (paper eq. 27-30), offline, on a
//! record taken under an input with no energy at the chain's resonances.
//!
//! The fit regresses `τ̂_ref` on
//! `[Q[θ_m] - ∬τ̂_ref/ΣJ,  Q[θ̇_m] - ∫τ̂_ref/ΣJ,  t,  1]`, which is eq. 27 with the
//! rigid-motion estimate of eq. 26 substituted, so the integration constants
//! `c1, c2` are solved jointly with `k', B'` (coefficients `-k'c1` and
//! `-k'c2 - B'c1` of the last two columns). `θ_m` passes through the same `Q`
//! as `τ̂_ref`, so both sides carry the same lag.
//!
//! # Paper vs corrected
//!
//! `θ̂` is the centroid `θ_c` ([`crate::rigid_motion`]), not `θ_1`. In quasi-static
//! motion every mass has the same acceleration and link `j` carries
//! `τ_ref S_j/ΣJ`, `S_j = Σ_{l≥j} J_l`, so `θ_m - θ_c = C τ_ref/k` with the
//! compliance factor
//!
//! ```text
//! C = Σ_i J_i Σ_{j≤i} S_j/r_j / (ΣJ)²,     r_j = k_j/k  (1 for a uniform chain)
//! ```
//!
//! ([`compliance_factor`]). The printed eq. 30 therefore returns `k' = k/C`
//! (about `0.62 k` for Table I's chain, `C ≈ 1.614`): [`Mode::Paper`] reports
//! that, [`Mode::Corrected`] reports `k = C k'`, `B = C B'` (damping assumed
//! proportional to stiffness link by link). The quasi-static relation has a
//! dynamic error of order `(ω/ω_1)²`: about 0.05 % in `k` at 2 rad/s and 0.12 %
//! at 3 rad/s for Table I (first mode 51.8 rad/s). The same relation holds
//! for `B` exactly (checked against the chain's frequency response: `C·B'`
//! equals `B` to 1e-6 at 1-3 rad/s), but `Bω/k` is about 1e-3 in the rigid
//! band, so `B` is sensitive to anything else in the record.
//!
//! # Band limit
//!
//! Whatever the rigid relation does not describe (residual modal vibration
//! from the input's start, from torque ripple or cogging) biases `B'` first.
//! Both sides of the fit are therefore passed through the same low-pass
//! cascade ([`BandLimit`], default `(10/(s+10))⁴`) before the least squares:
//! the relation is LTI, so it survives the filter exactly, and the modes
//! (51.8 rad/s and up for Table I) are attenuated by ~57 dB. Measured on the
//! Table I chain at 10 kHz with the true signals: `B` error +74 % without the
//! band limit, −2.3 % with it (−1.3 % from the estimated signals), `k` error
//! −0.046 % → −0.022 %.
//!
//! # Phasor fit
//!
//! Noise integrated twice drifts like `T^{3/2}`, which `c1 t + c2` cannot
//! remove: on a real drive (quantized encoder, current noise) the time-domain
//! fit fails (measured, `lab` preset at 1 kHz: `k` 76 % off).
//! [`StiffnessIdentification::identify_phasor`] instead computes the deflection
//! `Δ(t) = Q[θ_m] - ∬τ̂_ref/ΣJ` in the time domain (the rigid motion cancels
//! there exactly, whatever its drift), fits the phasors `T` of `τ̂_ref` and `Δ`
//! of the deflection at the known excitation lines, the latter jointly with a
//! polynomial ([`DRIFT_DEGREE`]) that takes the integration constants and the
//! slow drift of the twice-integrated noise, and solves `T = (k' + jωB') Δ` over
//! the lines by least squares. `Q` multiplies both sides and cancels; the
//! phasor at a line rejects modal content, so no band limit is needed.
//! (Fitting phasors of `θ_m` and `τ̂_ref` separately and integrating by
//! `-1/(ΣJω²)` does not work: the deflection is 0.3 % of the motion, and the
//! motion's drift, exponential through the motor friction, leaks into the low
//! lines far above that.)
//!
//! # Sensitivity
//!
//! The deflection `θ_m - θ_c` is 0.2-1.5 % of the motion, so the estimate needs
//! `τ̂_ref` and `Q[θ_m]` aligned to the same instants (the crate's
//! [`crate::sample::SampleAligner`] and one `Q`), and noise-free enough that
//! the double integral does not drift (noise integrated twice grows like
//! `T^{3/2}`; the constants cannot remove it). With noisy data, fit short
//! records, or a phasor fit at the excitation lines (not implemented yet).

use crate::error::{EstimatorError, positive};
use crate::filters::{LowPass, LowPassCascade};
use crate::fit::{self, LeastSquaresReport};
use crate::reflected_torque_observer::ReflectedTorqueObserver;
use crate::rigid_motion::RigidMotion;
use crate::sample::MeasuredSample;

/// Which form of eq. 30 to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// The printed equations: `k'`, `B'`, the compliance to the centroid.
    Paper,
    /// `k = C k'`, `B = C B'`: the link stiffness and damping. Default.
    #[default]
    Corrected,
}

/// The compliance factor `C` from the chain inertias `J_1..J_n` (kg·m², > 0)
/// and per-link stiffness ratios `r_j = k_j/k` (> 0; all 1 for a uniform chain).
pub fn compliance_factor(
    inertias: &[f64],
    stiffness_ratios: &[f64],
) -> Result<f64, EstimatorError> {
    if inertias.is_empty() {
        return Err(EstimatorError::InvalidChain(
            "a chain needs at least one mass".into(),
        ));
    }
    if stiffness_ratios.len() != inertias.len() {
        return Err(EstimatorError::LengthMismatch {
            what: "stiffness ratios",
            expected: inertias.len(),
            got: stiffness_ratios.len(),
        });
    }
    for (i, (&j, &r)) in inertias.iter().zip(stiffness_ratios).enumerate() {
        if !(j.is_finite() && j > 0.0 && r.is_finite() && r > 0.0) {
            return Err(EstimatorError::InvalidChain(format!(
                "mass {}: inertia {j} and stiffness ratio {r} must be finite and > 0",
                i + 1
            )));
        }
    }
    let total: f64 = inertias.iter().sum();
    let n = inertias.len();
    // S_j = Σ_{l≥j} J_l; cumulative compliance to mass i = Σ_{j≤i} S_j / r_j.
    let mut s = vec![0.0; n];
    let mut acc = 0.0;
    for j in (0..n).rev() {
        acc += inertias[j];
        s[j] = acc;
    }
    let mut cum = 0.0;
    let mut c = 0.0;
    for i in 0..n {
        cum += s[i] / stiffness_ratios[i];
        c += inertias[i] * cum;
    }
    Ok(c / (total * total))
}

/// A rigid-excitation record as the fit needs it: `Q`-filtered, aligned series,
/// one entry per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigidRecord {
    /// `τ̂_ref`, N·m.
    pub reflected_torque: Vec<f64>,
    /// `Q[θ_m]`, rad.
    pub motor_angle: Vec<f64>,
    /// `Q[θ̇_m]`, rad/s.
    pub motor_velocity: Vec<f64>,
}

impl RigidRecord {
    /// Run `observer` (from a fresh state) over measured samples and collect the series.
    /// The first output (warm-up, for `t_{-1}`) is dropped.
    pub fn from_measurements(
        observer: &mut ReflectedTorqueObserver,
        samples: &[MeasuredSample],
    ) -> Self {
        observer.reset();
        let mut r = Self::default();
        for (k, s) in samples.iter().enumerate() {
            let e = observer.step(s);
            if k == 0 {
                continue;
            }
            r.reflected_torque.push(e.reflected_torque);
            r.motor_angle.push(e.dob.motor_angle);
            r.motor_velocity.push(e.dob.motor_velocity);
        }
        r
    }

    fn validate(&self) -> Result<usize, EstimatorError> {
        let n = self.reflected_torque.len();
        for (what, len) in [
            ("motor angle", self.motor_angle.len()),
            ("motor velocity", self.motor_velocity.len()),
        ] {
            if len != n {
                return Err(EstimatorError::LengthMismatch {
                    what,
                    expected: n,
                    got: len,
                });
            }
        }
        Ok(n)
    }
}

/// Offline stiffness/damping identification (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessIdentification {
    /// Chain inertias `J_1..J_n`, kg·m² (known).
    pub inertias: Vec<f64>,
    /// Per-link stiffness ratios `k_j/k` (default all 1: uniform chain). The fit returns the scale `k`.
    pub stiffness_ratios: Vec<f64>,
    /// Paper or corrected.
    pub mode: Mode,
    /// Sample period `dt`, s.
    pub sample_period: f64,
    /// Time at the start left out of the fit (integration still starts at the first sample), s. Default 0.
    pub settle_time: f64,
    /// Rank tolerance. Default [`fit::DEFAULT_RCOND`].
    pub rcond: f64,
    /// Band limit applied to the regressors and the reflected torque alike
    /// before the fit (module docs, "Band limit"). Default: 4th order at 5 rad/s.
    pub band_limit: Option<BandLimit>,
}

/// A low-pass cascade `(g/(s+g))^order` applied identically to every column
/// and to the right-hand side of the rigid-band fit.
///
/// The rigid-band relation `τ_ref = k'(θ_m - θ_c) + B'(θ̇_m - θ̇_c)` is linear
/// and time-invariant, so filtering both sides with the same filter keeps it
/// exact, while it removes what the relation does not describe: residual
/// modal vibration (excited by the start of the input, by torque ripple or
/// cogging), where `τ_ref / (θ_m - θ_c)` is far from `(k + jωB)/C`. `B'` is a
/// term a thousand times smaller than `k'` in the rigid band, so even a little
/// modal content biases it badly (measured on the Table I chain: +74 % with no
/// band limit, with the true signals; see the e2e tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandLimit {
    /// Bandwidth `g` of each stage, rad/s (> 0): above the rigid-band excitation (the paper: below 3 rad/s), well below the first mode.
    pub bandwidth: f64,
    /// Number of first-order stages (≥ 1).
    pub order: usize,
}

impl Default for BandLimit {
    fn default() -> Self {
        Self {
            bandwidth: 5.0,
            order: 4,
        }
    }
}

impl StiffnessIdentification {
    /// Uniform chain of the given inertias, corrected mode.
    pub fn new(inertias: Vec<f64>, sample_period: f64) -> Self {
        let n = inertias.len();
        Self {
            inertias,
            stiffness_ratios: vec![1.0; n],
            mode: Mode::Corrected,
            sample_period,
            settle_time: 0.0,
            rcond: fit::DEFAULT_RCOND,
            band_limit: Some(BandLimit::default()),
        }
    }

    /// Set the mode (builder style).
    pub fn mode(mut self, mode: Mode) -> Self {
        self.mode = mode;
        self
    }

    /// Fit a rigid-excitation record, with the centroid from eq. 26.
    pub fn identify(&self, record: &RigidRecord) -> Result<StiffnessReport, EstimatorError> {
        let n = record.validate()?;
        let total: f64 = self.inertias.iter().sum();
        let rigid = RigidMotion::integrate(&record.reflected_torque, total, self.sample_period)?;
        let _ = n;
        self.fit(record, &rigid.angle, &rigid.velocity)
    }

    /// The same fit with the centroid angle and velocity supplied (e.g. the true,
    /// `Q`-filtered centroid: the self-check that separates fit error from
    /// observer error). The constants `c1, c2` are still fitted.
    pub fn identify_with_centroid(
        &self,
        record: &RigidRecord,
        centroid_angle: &[f64],
        centroid_velocity: &[f64],
    ) -> Result<StiffnessReport, EstimatorError> {
        self.fit(record, centroid_angle, centroid_velocity)
    }

    /// The drift-free alternative for noisy records: fit phasors of `τ̂_ref` and
    /// `Q[θ_m]` at the known excitation `lines` (rad/s), and do the double
    /// integration there, where it is the division `Θ_c = -T/(ΣJ ω²)`
    /// (module docs, "Phasor fit"). Needs at least one line; two or more give
    /// standard errors. The record's settle window is left out as in [`Self::identify`].
    pub fn identify_phasor(
        &self,
        record: &RigidRecord,
        lines: &[f64],
    ) -> Result<StiffnessReport, EstimatorError> {
        let n = record.validate()?;
        let dt = self.sample_period;
        positive("sample period", dt)?;
        if lines.is_empty() {
            return Err(EstimatorError::InvalidParameter {
                name: "number of excitation lines",
                value: 0.0,
                requirement: "at least 1",
            });
        }
        for &w in lines {
            if !(w.is_finite() && w > 0.0 && w * dt < std::f64::consts::PI) {
                return Err(EstimatorError::InvalidParameter {
                    name: "excitation line (rad/s)",
                    value: w,
                    requirement: "finite, > 0 and below Nyquist",
                });
            }
        }
        let c = compliance_factor(&self.inertias, &self.stiffness_ratios)?;
        let total: f64 = self.inertias.iter().sum();
        let skip = (self.settle_time.max(0.0) / dt).round() as usize;
        let m = n.saturating_sub(skip);
        if m < 2 * lines.len() + 8 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + 2 * lines.len() + 8,
                got: n,
            });
        }
        // The deflection in the time domain: Δ(t) = Q[θ_m] - ∬τ̂_ref/ΣJ. The rigid
        // motion cancels exactly here (whatever its drift); what is left is the
        // deflection, the integration constants c1 t + c2 and the integrated
        // noise, smooth and slow: a polynomial drift beside the lines takes both.
        let rigid = RigidMotion::integrate(&record.reflected_torque, total, dt)?;
        let delta: Vec<f64> = (0..n)
            .map(|k| record.motor_angle[k] - rigid.angle[k])
            .collect();
        let t0 = (skip + n - 1) as f64 * dt / 2.0;
        let span = (m as f64 * dt / 2.0).max(dt);
        let tk = |k: usize| (k as f64 * dt - t0) / span;
        let design = |degree: i32| {
            let mut columns: Vec<Vec<f64>> = Vec::new();
            let mut names: Vec<String> = Vec::new();
            for &w in lines {
                columns.push((skip..n).map(|k| (w * k as f64 * dt).cos()).collect());
                columns.push((skip..n).map(|k| (w * k as f64 * dt).sin()).collect());
                names.push(format!("cos({w} t)"));
                names.push(format!("sin({w} t)"));
            }
            for p in 0..=degree {
                columns.push((skip..n).map(|k| tk(k).powi(p)).collect());
                names.push(format!("t^{p}"));
            }
            (names, columns)
        };
        let phasors = |x: &[f64], degree: i32| -> Result<Vec<(f64, f64)>, EstimatorError> {
            let (names, columns) = design(degree);
            let f = fit::least_squares(&names, &columns, &x[skip..n], self.rcond)?;
            // x = a cos + b sin = Re(X e^{jωt}) with X = a - j b.
            Ok((0..lines.len())
                .map(|l| (f.values[2 * l], -f.values[2 * l + 1]))
                .collect())
        };
        let tau = phasors(&record.reflected_torque, 0)?;
        let deflection = phasors(&delta, DRIFT_DEGREE)?;
        // Per line: T = (k' + jωB') Δ, two real rows.
        let (mut col_k, mut col_b, mut rhs) = (Vec::new(), Vec::new(), Vec::new());
        for (l, &w) in lines.iter().enumerate() {
            let (tr, ti) = tau[l];
            let (dr, di) = deflection[l];
            col_k.push(dr);
            col_b.push(-w * di);
            rhs.push(tr);
            col_k.push(di);
            col_b.push(w * dr);
            rhs.push(ti);
        }
        let fit_names = vec![
            "stiffness k' [Re/Im Δ]".to_owned(),
            "damping B' [jω Δ]".to_owned(),
        ];
        let fit = fit::least_squares(&fit_names, &[col_k, col_b], &rhs, self.rcond)?;
        Ok(self.report(c, fit, 0.0, 0.0))
    }

    fn report(&self, c: f64, fit: LeastSquaresReport, c1: f64, c2: f64) -> StiffnessReport {
        let (kp, bp) = (fit.values[0], fit.values[1]);
        let (kp_se, bp_se) = (fit.standard_errors[0], fit.standard_errors[1]);
        let factor = match self.mode {
            Mode::Paper => 1.0,
            Mode::Corrected => c,
        };
        let stiffness = factor * kp;
        let damping = factor * bp;
        StiffnessReport {
            mode: self.mode,
            compliance_factor: c,
            stiffness,
            stiffness_se: factor * kp_se,
            damping,
            damping_se: factor * bp_se,
            link_stiffness: self
                .stiffness_ratios
                .iter()
                .map(|r| r * stiffness)
                .collect(),
            link_damping: self.stiffness_ratios.iter().map(|r| r * damping).collect(),
            c1,
            c2,
            fit,
        }
    }

    fn fit(
        &self,
        record: &RigidRecord,
        centroid: &[f64],
        centroid_velocity: &[f64],
    ) -> Result<StiffnessReport, EstimatorError> {
        let n = record.validate()?;
        for (what, len) in [
            ("centroid angle", centroid.len()),
            ("centroid velocity", centroid_velocity.len()),
        ] {
            if len != n {
                return Err(EstimatorError::LengthMismatch {
                    what,
                    expected: n,
                    got: len,
                });
            }
        }
        let c = compliance_factor(&self.inertias, &self.stiffness_ratios)?;
        let dt = self.sample_period;
        positive("sample period", dt)?;
        let skip = (self.settle_time.max(0.0) / dt).round() as usize;
        if n <= skip + 5 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + 6,
                got: n,
            });
        }
        let range = skip..n;
        let mut xi: Vec<f64> = range
            .clone()
            .map(|k| record.motor_angle[k] - centroid[k])
            .collect();
        let mut eta: Vec<f64> = range
            .clone()
            .map(|k| record.motor_velocity[k] - centroid_velocity[k])
            .collect();
        let mut t: Vec<f64> = range.clone().map(|k| k as f64 * dt).collect();
        let mut one = vec![1.0; t.len()];
        let mut rhs: Vec<f64> = record.reflected_torque[range].to_vec();
        if let Some(b) = self.band_limit {
            if !(b.bandwidth.is_finite() && b.bandwidth > 0.0) || b.order == 0 {
                return Err(EstimatorError::InvalidParameter {
                    name: "band-limit bandwidth (with order >= 1)",
                    value: b.bandwidth,
                    requirement: "finite and > 0",
                });
            }
            let stage = LowPass::new(b.bandwidth, dt)?;
            let cascade = LowPassCascade::new(vec![stage; b.order]);
            for col in [&mut xi, &mut eta, &mut t, &mut one, &mut rhs] {
                *col = cascade.filter(col);
            }
            // The filter's own start-up (5 time constants per stage) is left out too.
            let warm = ((5.0 * b.order as f64 / b.bandwidth) / dt).ceil() as usize;
            if xi.len() <= warm + 5 {
                return Err(EstimatorError::RecordTooShort {
                    needed: skip + warm + 6,
                    got: n,
                });
            }
            for col in [&mut xi, &mut eta, &mut t, &mut one, &mut rhs] {
                col.drain(..warm);
            }
        }
        let names: Vec<String> = [
            "stiffness k' [θ_m - θ̂_c]",
            "damping B' [θ̇_m - θ̂̇_c]",
            "-k' c1 [t]",
            "-k' c2 - B' c1 [1]",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let fit = fit::least_squares(&names, &[xi, eta, t, one], &rhs, self.rcond)?;
        let kp = fit.values[0];
        let c1 = -fit.values[2] / kp;
        let c2 = -(fit.values[3] + fit.values[1] * c1) / kp;
        Ok(self.report(c, fit, c1, c2))
    }
}

/// Degree of the polynomial fitted beside the lines to the time-domain
/// deflection `Q[θ_m] - ∬τ̂_ref/ΣJ` in the phasor fit: it takes the
/// integration constants (degree 1) and the slow drift of twice-integrated noise.
pub const DRIFT_DEGREE: i32 = 3;

/// Identified stiffness and damping, and how far to trust them.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessReport {
    /// The mode the values are reported in.
    pub mode: Mode,
    /// The compliance factor `C` of the chain (reported in both modes).
    pub compliance_factor: f64,
    /// `k` (corrected) or `k'` (paper), N·m/rad (in the anchor's torque scale).
    pub stiffness: f64,
    /// Its standard error, N·m/rad.
    pub stiffness_se: f64,
    /// `B` (corrected) or `B'` (paper), N·m·s/rad.
    pub damping: f64,
    /// Its standard error, N·m·s/rad.
    pub damping_se: f64,
    /// Per-link stiffness `r_j · k`, N·m/rad.
    pub link_stiffness: Vec<f64>,
    /// Per-link damping `r_j · B`, N·m·s/rad.
    pub link_damping: Vec<f64>,
    /// Integration constant `c1` of eq. 26, rad/s.
    pub c1: f64,
    /// Integration constant `c2` of eq. 26, rad.
    pub c2: f64,
    /// The least-squares report (columns `k'`, `B'`, constants).
    pub fit: LeastSquaresReport,
}

impl std::fmt::Display for StiffnessReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "stiffness identification ({:?}, C = {:.5}): k = {:.6e} ± {:.2e} N·m/rad, B = {:.6e} ± {:.2e} N·m·s/rad",
            self.mode,
            self.compliance_factor,
            self.stiffness,
            self.stiffness_se,
            self.damping,
            self.damping_se
        )?;
        write!(f, "{}", self.fit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE1: [f64; 3] = [5.1529e-4, 5.1529e-4, 6.1927e-4];

    #[test]
    fn compliance_factor_is_one_for_one_mass_and_1_614_for_table1() {
        assert!((compliance_factor(&[3.0e-4], &[1.0]).unwrap() - 1.0).abs() < 1e-15);
        let c = compliance_factor(&TABLE1, &[1.0; 3]).unwrap();
        assert!((c - 1.613_783_484).abs() < 1e-8, "{c}");
        // A stiffer first link lowers C: its compliance weighs on every mass.
        assert!(compliance_factor(&TABLE1, &[2.0, 1.0, 1.0]).unwrap() < c);
        assert!(compliance_factor(&TABLE1, &[1.0; 2]).is_err());
    }

    /// Analytic signals on which eq. 27 holds exactly in paper form:
    /// deflection δ, τ = k'δ + B'δ̇, centroid = ∬τ/ΣJ + c1 t + c2, θ_m = θ_c + δ.
    #[test]
    fn recovers_exact_stiffness_damping_and_constants_from_analytic_signals() {
        let dt = 1e-4;
        let total: f64 = TABLE1.iter().sum();
        let (kp, bp, c1, c2) = (0.958, 5.2e-4, 0.7, -0.2);
        let lines = [(1.0, 2e-3, 0.3), (1.7, 1.2e-3, 1.1), (2.4, 0.8e-3, 2.0)];
        let n = 200_000;
        let mut rec = RigidRecord::default();
        for k in 0..n {
            let t = k as f64 * dt;
            let (mut d, mut dd, mut th, mut thd) = (0.0, 0.0, 0.0, 0.0);
            for &(w, a, ph) in &lines {
                let s: f64 = w * t + ph;
                d += a * s.sin();
                dd += a * w * s.cos();
                // τ = k'δ + B'δ̇ = a(k' sin + B' w cos); ∬ of sin(wt+φ) = -sin/w² + cos(φ) t/w + sin(φ)/w².
                let (s0, c0) = ph.sin_cos();
                let i2 = |f: fn(f64) -> f64, f0: f64, f0d: f64| -> f64 {
                    -f(s) / (w * w) + f0d * t / w + f0 / (w * w)
                };
                let ii_sin = i2(f64::sin, s0, c0);
                let ii_cos = i2(f64::cos, c0, -s0);
                th += a * (kp * ii_sin + bp * w * ii_cos) / total;
                // ∫ of sin = (cos φ - cos s)/w ; ∫ of cos = (sin s - sin φ)/w
                thd += a * (kp * (c0 - s.cos()) / w + bp * w * (s.sin() - s0) / w) / total;
            }
            let tau = kp * d + bp * dd;
            rec.reflected_torque.push(tau);
            rec.motor_angle.push(th + c1 * t + c2 + d);
            rec.motor_velocity.push(thd + c1 + dd);
        }
        let paper = StiffnessIdentification::new(TABLE1.to_vec(), dt)
            .mode(Mode::Paper)
            .identify(&rec)
            .unwrap();
        assert!(((paper.stiffness - kp) / kp).abs() < 1e-6, "{}", paper);
        assert!(((paper.damping - bp) / bp).abs() < 1e-4, "{}", paper);
        assert!(
            (paper.c1 - c1).abs() < 1e-6 && (paper.c2 - c2).abs() < 1e-6,
            "{} {}",
            paper.c1,
            paper.c2
        );
        let corr = StiffnessIdentification::new(TABLE1.to_vec(), dt)
            .identify(&rec)
            .unwrap();
        assert!((corr.stiffness / paper.stiffness - corr.compliance_factor).abs() < 1e-12);
    }
}
