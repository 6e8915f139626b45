//! Stiffness and damping identification (paper eq. 27-30), offline, on a
//! record taken under an input with no energy at the chain's resonances.
//!
//! The fit regresses `τ̂_ref` on
//! `[Q[θ_m] - ∬τ̂_ref/ΣJ,  Q[θ̇_m] - ∫τ̂_ref/ΣJ,  t,  1]`, which is eq. 27 with the
//! rigid-motion estimate of eq. 26 substituted, so the integration constants
//! `c1, c2` are solved jointly with `k', B'` (coefficients `-k'c1` and
//! `-k'c2 - B'c1` of the last two columns), and by default a fifth column
//! `∬τ̂_ref/ΣJ` that fits ΣJ too ("Total inertia" below). `θ_m` passes through the same `Q`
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
//! cascade ([`BandLimit`], default `(5/(s+5))⁴`) before the least squares:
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
//! # Total inertia
//!
//! The centroid `θ_c = ∬τ̂_ref/ΣJ` takes `ΣJ` from the given inertias, and the
//! deflection `θ_m - θ_c` is (ω/ω_1)²-small beside the motion: a CAD model 0.1 %
//! off in `ΣJ` leaves 0.1 % of the motion in the "deflection", several times the
//! deflection itself at 1-2 rad/s (measured through the runner on the paper's chain:
//! k +50 % at +0.1 %, negative at +0.3 %). So by default
//! ([`StiffnessIdentification::fit_total_inertia`]) `ΣJ` is fitted with `k'` and
//! `B'`: with `θ_c = (1+α) θ̂_c + c1 t + c2`, the time-domain fit gets a column
//! `θ̂_c` (coefficient `-k'α`), the phasor fit solves, per line,
//! `Δ_l = r_l T_l (z0 - jω z1) + α P_l` (`P_l` the phasor of `θ̂_c`, `z0 ≈ 1/k'`,
//! `z1 ≈ B'/k'²`), and `ΣJ ← ΣJ/(1+α)` is repeated until `α` vanishes, so the
//! final fit is the fixed-inertia one at the fitted `ΣJ`. `∬τ` and `τ` scale
//! differently across the lines (`1/ω²` against 1), so two or more lines separate
//! them; one sine does not (`τ` and its double integral are proportional), and the
//! fit then keeps the given `ΣJ` and says so in [`StiffnessReport::notes`]. The
//! given inertias still set the shape `J_i/ΣJ` (and so `C`, which depends on the
//! shape only). Measured on the `lab` preset (1 kHz, 16-bit encoder, 5 mA), lines at
//! 2, 4 and 6 rad/s, three seeds: k within 0.35 % and ΣJ within 0.05 % for inertias
//! given exactly or 5 % off (the fitted values do not depend on the given total);
//! with `ΣJ` held at the exact value, 0.9-2.9 %; held 5 % off, -118 %. Like every
//! torque, `ΣJ` is in the actuator anchor's torque scale.
//!
//! # Dynamic correction
//!
//! The quasi-static relation `θ_m - θ_c = C τ_ref/k` has an error of order
//! `(ω/ω_1)²` (0.4 % in k at 2-6 rad/s on the paper's chain). The phasor fit divides
//! it out: at each line, `r_l` is the deflection compliance `1/Z'_1 + 1/(ΣJω²)` of
//! the undamped chain of the given shape at the fitted `k` and `ΣJ`
//! ([`crate::fullband_identification::driving_point_impedance`]) over `C/k`, and the
//! fit is repeated three times with the updated `r_l`
//! ([`StiffnessIdentification::dynamic_correction`]). On the chain's own impedance
//! the k error falls from 0.24 % to the 1e-4 floor of the trapezoidal double integral.
//!
//! # Sensitivity
//!
//! The deflection `θ_m - θ_c` is 0.2-1.5 % of the motion, so the estimate needs
//! `τ̂_ref` and `Q[θ_m]` aligned to the same instants (the crate's
//! [`crate::sample::SampleAligner`] and one `Q`), and noise-free enough that
//! the double integral does not drift (noise integrated twice grows like
//! `T^{3/2}`; the constants cannot remove it). With noisy data use the phasor
//! fit. What is left at the `lab` preset is the actuator model: `τ̂_ref` is
//! 1-2e-4 off at the lines even noise-free (phase 1's fit), and a torque error
//! that varies across the lines maps onto `k` through the deflection ratio; lines
//! from 2 to 6 rad/s, where the deflection is 0.7-6 % of the motion, keep it
//! below 0.4 % (1 to 5 rad/s at low amplitude: 9 %). In the rigid band `B` is
//! rarely identified under noise ([`StiffnessReport::damping_identified`]).

use crate::error::{EstimatorError, positive};
use crate::filters::{LowPass, LowPassCascade};
use crate::fit::{self, LeastSquaresReport};
use crate::fullband_identification::driving_point_impedance;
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

impl Mode {
    /// `paper` or `corrected`: the mode's name in files and the label of its results.
    pub const fn as_str(self) -> &'static str {
        match self {
            Mode::Paper => "paper",
            Mode::Corrected => "corrected",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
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

    /// Takes a known torque to ground out of the reflected torque: `k_g Q[θ_m] + c_g Q[θ̇_m]`
    /// for the chain's total ground stiffness `k_g` (N·m/rad) and damping `c_g`
    /// (N·m·s/rad), referred to the motor. In the rigid band every mass turns with the
    /// motor, so that is the ground's torque up to the deflections' share (`k_g`, `c_g`
    /// times the mass's deflection): what the fit's chain model leaves out.
    pub fn remove_ground_torque(&mut self, stiffness: f64, damping: f64) {
        for ((t, a), v) in self
            .reflected_torque
            .iter_mut()
            .zip(&self.motor_angle)
            .zip(&self.motor_velocity)
        {
            *t -= stiffness * a + damping * v;
        }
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
    /// Chain inertias `J_1..J_n`, kg·m², as given (a CAD model): their shape `J_i/ΣJ`
    /// always, their total only when [`Self::fit_total_inertia`] is off (else the start
    /// of the fit).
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
    /// Fit the chain's total inertia `ΣJ` jointly with `k` and `B` (module docs, "Total
    /// inertia"); `inertias` then give only the shape (`J_i/ΣJ`) and the starting value.
    /// Default true. With one excitation line (or a fit that cannot separate the two) the
    /// report keeps `ΣJ` of `inertias` and says so in [`StiffnessReport::notes`].
    pub fit_total_inertia: bool,
    /// Phasor fit: divide out the chain's own departure from the quasi-static relation at
    /// each line, computed from the given shape (inertias and stiffness ratios) at the
    /// fitted `k` and `ΣJ` (module docs, "Dynamic correction"). Default true.
    pub dynamic_correction: bool,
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
            fit_total_inertia: true,
            dynamic_correction: true,
        }
    }

    /// Set whether the total inertia is fitted (builder style).
    pub fn fit_total_inertia(mut self, fit: bool) -> Self {
        self.fit_total_inertia = fit;
        self
    }

    /// Set the mode (builder style).
    pub fn mode(mut self, mode: Mode) -> Self {
        self.mode = mode;
        self
    }

    /// Fit a rigid-excitation record, with the centroid from eq. 26 (and, when
    /// [`Self::fit_total_inertia`], the total inertia with it).
    pub fn identify(&self, record: &RigidRecord) -> Result<StiffnessReport, EstimatorError> {
        record.validate()?;
        let model_total = self.model_total()?;
        if !self.fit_total_inertia {
            return self.time_domain(record, model_total, false);
        }
        // The centroid is ∬τ̂_ref/ΣJ: a wrong ΣJ leaves a part of the motion, a hundred
        // times the deflection, in θ_m - θ̂_c. Fit the correction α of θ_c = (1+α) θ̂_c
        // beside k', B', rescale ΣJ and refit until α vanishes.
        let mut total = model_total;
        let mut last = None;
        for _ in 0..MAX_INERTIA_ITERATIONS {
            let r = match self.time_domain(record, total, true) {
                Ok(r) => r,
                Err(e @ EstimatorError::RankDeficient { .. }) => {
                    return self.fixed_inertia_fallback(
                        record,
                        model_total,
                        format!("the total inertia could not be fitted ({e})"),
                    );
                }
                Err(e) => return Err(e),
            };
            let alpha = r.inertia_correction;
            if !(alpha.is_finite() && alpha > -0.9) {
                return self.fixed_inertia_fallback(
                    record,
                    model_total,
                    format!("the total-inertia fit diverged (correction {alpha:e})"),
                );
            }
            total /= 1.0 + alpha;
            let done = alpha.abs() < 1e-10;
            last = Some(r);
            if done {
                break;
            }
        }
        let mut r = last.expect("at least one iteration");
        r.total_inertia = total;
        r.model_total_inertia = model_total;
        Ok(r)
    }

    /// The same fit with the centroid angle and velocity supplied (e.g. the true,
    /// `Q`-filtered centroid: the self-check that separates fit error from
    /// observer error). The constants `c1, c2` are still fitted; the total inertia is not.
    pub fn identify_with_centroid(
        &self,
        record: &RigidRecord,
        centroid_angle: &[f64],
        centroid_velocity: &[f64],
    ) -> Result<StiffnessReport, EstimatorError> {
        let total = self.model_total()?;
        self.fit(record, centroid_angle, centroid_velocity, total, false)
    }

    /// The drift-free alternative for noisy records: fit phasors of `τ̂_ref` and of the
    /// deflection at the known excitation `lines` (rad/s) (module docs, "Phasor fit"),
    /// with the total inertia when [`Self::fit_total_inertia`]. Needs at least two lines
    /// (one line's two real rows determine `k'` and `B'` exactly, with nothing left for
    /// a standard error or `ΣJ`). The record's settle window is left out as in
    /// [`Self::identify`].
    pub fn identify_phasor(
        &self,
        record: &RigidRecord,
        lines: &[f64],
    ) -> Result<StiffnessReport, EstimatorError> {
        let n = record.validate()?;
        let dt = self.sample_period;
        positive("sample period", dt)?;
        if lines.len() < 2 {
            return Err(EstimatorError::InvalidParameter {
                name: "number of excitation lines",
                value: lines.len() as f64,
                requirement: "at least 2 (k' and B', and the total inertia, from two real rows per line)",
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
        let model_total = self.model_total()?;
        let skip = (self.settle_time.max(0.0) / dt).round() as usize;
        let m = n.saturating_sub(skip);
        if m < 2 * lines.len() + 8 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + 2 * lines.len() + 8,
                got: n,
            });
        }
        // Lines closer than the record resolves share their columns' variance: the fit
        // is then rank-deficient or lands anywhere (a 2.5 s record of 2, 4 and 6 rad/s
        // gave a k 10x off). One period of the lowest line and of the closest spacing
        // (the Rayleigh criterion, Δω T ≥ 2π).
        let mut sorted = lines.to_vec();
        sorted.sort_by(f64::total_cmp);
        let resolution = sorted
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(sorted[0], f64::min);
        let needed_s = std::f64::consts::TAU / resolution;
        let got_s = m as f64 * dt;
        if resolution.is_nan() || resolution <= 0.0 || got_s < needed_s {
            return Err(EstimatorError::LinesUnresolved {
                needed_s,
                got_s,
                resolution,
            });
        }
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
        let phasors = |x: &[f64], degree: i32| -> Result<Vec<Complex>, EstimatorError> {
            let (names, columns) = design(degree);
            let f = fit::least_squares(&names, &columns, &x[skip..n], self.rcond)?;
            // x = a cos + b sin = Re(X e^{jωt}) with X = a - j b.
            Ok((0..lines.len())
                .map(|l| Complex(f.values[2 * l], -f.values[2 * l + 1]))
                .collect())
        };
        let tau = phasors(&record.reflected_torque, 0)?;
        // ∬τ̂_ref (the centroid times ΣJ), once: every total inertia tried divides it.
        let integral = RigidMotion::integrate(&record.reflected_torque, 1.0, dt)?;
        // The deflection in the time domain, Δ(t) = Q[θ_m] - ∬τ̂_ref/ΣJ: the rigid motion
        // cancels there exactly (whatever its drift) when ΣJ is right; what is left is the
        // deflection, the integration constants c1 t + c2 and the integrated noise, smooth
        // and slow: a polynomial drift beside the lines takes both.
        let deflection_at = |total: f64| -> Result<Vec<Complex>, EstimatorError> {
            let delta: Vec<f64> = (0..n)
                .map(|k| record.motor_angle[k] - integral.angle[k] / total)
                .collect();
            phasors(&delta, DRIFT_DEGREE)
        };
        let centroid = if self.fit_total_inertia {
            phasors(&integral.angle, DRIFT_DEGREE)?
        } else {
            Vec::new()
        };
        let mut notes = Vec::new();
        let mut total = model_total;
        let mut total_se = 0.0;
        let mut fitted = false;
        // r_l: the chain's deflection compliance at each line relative to the quasi-static
        // C/k (module docs, "Dynamic correction"); 1 on the first pass.
        let mut ratio = vec![1.0; lines.len()];
        let passes = if self.dynamic_correction { 3 } else { 1 };
        let mut report = None;
        for _ in 0..passes {
            if self.fit_total_inertia && !centroid.is_empty() {
                // Per line, in compliance form: Δ_l = r_l T_l (z0 - jω z1) + α P_l, P_l the
                // phasor of ∬τ̂_ref/ΣJ and θ_c = (1+α) ∬τ̂_ref/ΣJ + c1 t + c2; linear in
                // z0 ≈ 1/k', z1 ≈ B'/k'², α. Rescale ΣJ by 1/(1+α) and repeat until α vanishes.
                let mut outcome: Result<(), String> = Ok(());
                for _ in 0..MAX_INERTIA_ITERATIONS {
                    let delta = deflection_at(total)?;
                    let (mut cz0, mut cz1, mut ca, mut rhs) =
                        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                    for (l, &w) in lines.iter().enumerate() {
                        let p = centroid[l].scale(1.0 / total);
                        let t = tau[l].scale(ratio[l]);
                        let jwt = Complex(w * t.1, -w * t.0); // -jω r T
                        cz0.extend([t.0, t.1]);
                        cz1.extend([jwt.0, jwt.1]);
                        ca.extend([p.0, p.1]);
                        rhs.extend([delta[l].0, delta[l].1]);
                    }
                    let names = vec![
                        "compliance z0 [r T]".to_owned(),
                        "damping z1 [-jω r T]".to_owned(),
                        "centroid correction α [P]".to_owned(),
                    ];
                    match fit::least_squares(&names, &[cz0, cz1, ca], &rhs, self.rcond) {
                        Ok(f) => {
                            let alpha = f.values[2];
                            if !(alpha.is_finite() && alpha > -0.9 && f.values[0] > 0.0) {
                                outcome = Err(format!(
                                    "the total-inertia fit diverged (correction {alpha:e}, compliance {:e})",
                                    f.values[0]
                                ));
                                break;
                            }
                            total /= 1.0 + alpha;
                            // se of ΣJ/(1+α) at α ≈ 0.
                            total_se = total * f.standard_errors[2];
                            if alpha.abs() < 1e-10 {
                                break;
                            }
                        }
                        Err(e) => {
                            outcome = Err(format!("the total inertia could not be fitted ({e})"));
                            break;
                        }
                    }
                }
                // The last pass decides: its note (or none) is the report's.
                notes.clear();
                match outcome {
                    Ok(()) => fitted = true,
                    Err(why) => {
                        notes.push(format!(
                            "{why}; ΣJ = {model_total:e} kg·m² of the given inertias is used"
                        ));
                        total = model_total;
                        total_se = 0.0;
                        fitted = false;
                    }
                }
            }
            let deflection = deflection_at(total)?;
            // Per line: T = (k' + jωB') Δ/r, two real rows.
            let (mut col_k, mut col_b, mut rhs) = (Vec::new(), Vec::new(), Vec::new());
            for (l, &w) in lines.iter().enumerate() {
                let Complex(tr, ti) = tau[l];
                let Complex(dr, di) = deflection[l].scale(1.0 / ratio[l]);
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
            let k_link = c * fit.values[0];
            report = Some(self.report(c, fit, 0.0, 0.0, 0.0));
            if !(k_link.is_finite() && k_link > 0.0) {
                break;
            }
            ratio = self.dynamic_ratio(total, k_link, lines);
        }
        let mut r = report.expect("at least one pass");
        r.total_inertia = total;
        r.total_inertia_se = total_se;
        r.total_inertia_fitted = fitted;
        r.model_total_inertia = model_total;
        r.notes = notes;
        Ok(r)
    }

    /// `r_l`: the deflection compliance `1/Z'_1 + 1/(ΣJ ω²)` of the undamped chain of the
    /// given shape at total inertia `total` and link-1 stiffness `k`, over its quasi-static
    /// value `C/k`, at each line (module docs, "Dynamic correction"; 1 for one mass).
    fn dynamic_ratio(&self, total: f64, k: f64, lines: &[f64]) -> Vec<f64> {
        let shape_total: f64 = self.inertias.iter().sum();
        let inertias: Vec<f64> = self
            .inertias
            .iter()
            .map(|j| j * total / shape_total)
            .collect();
        let stiffness: Vec<f64> = self.stiffness_ratios.iter().map(|r| r * k).collect();
        let damping = vec![0.0; inertias.len()];
        let c = compliance_factor(&self.inertias, &self.stiffness_ratios).unwrap_or(1.0);
        lines
            .iter()
            .map(|&w| {
                let z = driving_point_impedance(&inertias, &stiffness, &damping, w);
                let compliance = 1.0 / z.re + 1.0 / (total * w * w);
                let r = compliance * k / c;
                if r.is_finite() && r > 0.0 { r } else { 1.0 }
            })
            .collect()
    }

    fn model_total(&self) -> Result<f64, EstimatorError> {
        if self.inertias.is_empty() {
            return Err(EstimatorError::InvalidChain(
                "a chain needs at least one mass".into(),
            ));
        }
        let total: f64 = self.inertias.iter().sum();
        positive("total inertia", total)?;
        Ok(total)
    }

    /// The time-domain fit with the centroid `∬τ̂_ref/total`.
    fn time_domain(
        &self,
        record: &RigidRecord,
        total: f64,
        with_inertia: bool,
    ) -> Result<StiffnessReport, EstimatorError> {
        let rigid = RigidMotion::integrate(&record.reflected_torque, total, self.sample_period)?;
        let mut r = self.fit(record, &rigid.angle, &rigid.velocity, total, with_inertia)?;
        r.total_inertia = total;
        Ok(r)
    }

    fn fixed_inertia_fallback(
        &self,
        record: &RigidRecord,
        model_total: f64,
        why: String,
    ) -> Result<StiffnessReport, EstimatorError> {
        let mut r = self.time_domain(record, model_total, false)?;
        r.model_total_inertia = model_total;
        r.notes.push(format!(
            "{why}; ΣJ = {model_total:e} kg·m² of the given inertias is used"
        ));
        Ok(r)
    }

    fn report(
        &self,
        c: f64,
        fit: LeastSquaresReport,
        c1: f64,
        c2: f64,
        inertia_correction: f64,
    ) -> StiffnessReport {
        let (kp, bp) = (fit.values[0], fit.values[1]);
        let (kp_se, bp_se) = (fit.standard_errors[0], fit.standard_errors[1]);
        let factor = match self.mode {
            Mode::Paper => 1.0,
            Mode::Corrected => c,
        };
        let stiffness = factor * kp;
        let damping = factor * bp;
        let total: f64 = self.inertias.iter().sum();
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
            total_inertia: total,
            total_inertia_se: 0.0,
            total_inertia_fitted: false,
            model_total_inertia: total,
            inertia_shape: self.inertias.iter().map(|j| j / total).collect(),
            inertia_correction,
            notes: Vec::new(),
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
        total: f64,
        with_inertia: bool,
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
        if n <= skip + 6 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + 7,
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
        let mut motion: Vec<f64> = if with_inertia {
            centroid[range.clone()].to_vec()
        } else {
            Vec::new()
        };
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
            // The filter's own start-up (5 time constants per stage) is left out too.
            let warm = ((5.0 * b.order as f64 / b.bandwidth) / dt).ceil() as usize;
            if xi.len() <= warm + 6 {
                return Err(EstimatorError::RecordTooShort {
                    needed: skip + warm + 7,
                    got: n,
                });
            }
            for col in [&mut xi, &mut eta, &mut t, &mut one, &mut rhs, &mut motion] {
                if col.is_empty() {
                    continue;
                }
                *col = cascade.filter(col);
                col.drain(..warm);
            }
        }
        let mut names: Vec<String> = [
            "stiffness k' [θ_m - θ̂_c]",
            "damping B' [θ̇_m - θ̂̇_c]",
            "-k' c1 [t]",
            "-k' c2 - B' c1 [1]",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let mut columns = vec![xi, eta, t, one];
        if with_inertia {
            names.push("-k' α [θ̂_c]".to_owned());
            columns.push(motion);
        }
        let fit = fit::least_squares(&names, &columns, &rhs, self.rcond)?;
        let kp = fit.values[0];
        let alpha = if with_inertia {
            -fit.values[4] / kp
        } else {
            0.0
        };
        let c1 = -fit.values[2] / kp;
        let c2 = -(fit.values[3] + fit.values[1] * c1) / kp;
        let mut r = self.report(c, fit, c1, c2, alpha);
        r.total_inertia = total;
        if with_inertia {
            // θ_c = (1+α) θ̂_c: ΣJ_fit = total/(1+α), its relative se that of α.
            let se_alpha = r.fit.standard_errors[4] / kp.abs();
            r.total_inertia_se = total * se_alpha;
            r.total_inertia_fitted = true;
        }
        Ok(r)
    }
}

/// Most rescalings of the total inertia (each converges the correction by orders of
/// magnitude; 8 is far more than the fits need).
pub const MAX_INERTIA_ITERATIONS: usize = 8;

/// A complex number as (re, im), for the per-line algebra of the phasor fit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Complex(f64, f64);

impl Complex {
    fn scale(self, s: f64) -> Self {
        Complex(self.0 * s, self.1 * s)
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
    /// Total inertia `ΣJ` of the centroid the fit used, kg·m² (in the anchor's torque
    /// scale, like `k`): fitted when [`Self::total_inertia_fitted`], else the given one.
    pub total_inertia: f64,
    /// Its standard error, kg·m² (0 when not fitted).
    pub total_inertia_se: f64,
    /// True when `ΣJ` was fitted with `k` and `B`.
    pub total_inertia_fitted: bool,
    /// `ΣJ` of the inertias the fit was given (the model's), kg·m².
    pub model_total_inertia: f64,
    /// The given inertias' shape `J_i/ΣJ` (sums to 1): [`Self::inertias`] scales it.
    pub inertia_shape: Vec<f64>,
    /// The last centroid correction `α` of the time-domain fit (`θ_c = (1+α) θ̂_c`; 0 when
    /// converged or not fitted), dimensionless.
    pub inertia_correction: f64,
    /// What the fit could not do and what it used instead (e.g. a total inertia that one
    /// excitation line cannot separate from the deflection).
    pub notes: Vec<String>,
    /// Integration constant `c1` of eq. 26, rad/s.
    pub c1: f64,
    /// Integration constant `c2` of eq. 26, rad.
    pub c2: f64,
    /// The least-squares report (columns `k'`, `B'`, constants).
    pub fit: LeastSquaresReport,
}

impl StiffnessReport {
    /// The chain inertias `J_i` the fit implies: the given shape at the fitted total, kg·m².
    pub fn inertias(&self) -> Vec<f64> {
        self.inertia_shape
            .iter()
            .map(|s| s * self.total_inertia)
            .collect()
    }

    /// `k` is identified: finite, positive and more than [`STIFFNESS_Z`] standard
    /// errors from zero.
    pub fn stiffness_identified(&self) -> bool {
        significant(self.stiffness, STIFFNESS_Z * self.stiffness_se)
    }

    /// `B` is identified: finite, positive and larger than its standard error. In the
    /// rigid band `Bω/k` is about 1e-3, so under sensor noise it often is not.
    pub fn damping_identified(&self) -> bool {
        significant(self.damping, self.damping_se)
    }
}

/// How many of its standard errors a fitted `k` must lie from zero to be identified.
/// One (as for B) let a `k` of 664 ± 630 N·m/rad replace a prior 4 % off (a one-mass
/// chain with a stiff link under noise: deflection NRMSE 658 %); the standard errors
/// assume white residuals and are lower bounds. The shipped scenarios' k lie 7 to 1000
/// standard errors from zero (the coarse preset's 7.2).
pub const STIFFNESS_Z: f64 = 3.0;

/// A fitted value that means something: finite, positive and above its standard error.
pub fn significant(value: f64, standard_error: f64) -> bool {
    value.is_finite() && value > 0.0 && standard_error.is_finite() && standard_error < value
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
        if self.total_inertia_fitted {
            writeln!(
                f,
                "total inertia ΣJ = {:.6e} ± {:.2e} kg·m² (given {:.6e}, {:+.3} %)",
                self.total_inertia,
                self.total_inertia_se,
                self.model_total_inertia,
                100.0 * (self.total_inertia / self.model_total_inertia - 1.0)
            )?;
        }
        for n in &self.notes {
            writeln!(f, "note: {n}")?;
        }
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

    /// The record of [`recovers_exact_stiffness_damping_and_constants_from_analytic_signals`]:
    /// eq. 27 exact in paper form, three lines.
    fn analytic_record(kp: f64, bp: f64, dt: f64, n: usize) -> (RigidRecord, Vec<f64>) {
        let total: f64 = TABLE1.iter().sum();
        let (c1, c2) = (0.7, -0.2);
        let lines = [(1.0, 2e-3, 0.3), (1.7, 1.2e-3, 1.1), (2.4, 0.8e-3, 2.0)];
        let mut rec = RigidRecord::default();
        for k in 0..n {
            let t = k as f64 * dt;
            let (mut d, mut dd, mut th, mut thd) = (0.0, 0.0, 0.0, 0.0);
            for &(w, a, ph) in &lines {
                let s: f64 = w * t + ph;
                d += a * s.sin();
                dd += a * w * s.cos();
                let (s0, c0) = ph.sin_cos();
                let ii_sin = -s.sin() / (w * w) + c0 * t / w + s0 / (w * w);
                let ii_cos = -s.cos() / (w * w) - s0 * t / w + c0 / (w * w);
                th += a * (kp * ii_sin + bp * w * ii_cos) / total;
                thd += a * (kp * (c0 - s.cos()) / w + bp * w * (s.sin() - s0) / w) / total;
            }
            rec.reflected_torque.push(kp * d + bp * dd);
            rec.motor_angle.push(th + c1 * t + c2 + d);
            rec.motor_velocity.push(thd + c1 + dd);
        }
        (rec, lines.iter().map(|l| l.0).collect())
    }

    /// The given inertias 5 % high or 10 % low (a CAD model): with ΣJ fixed the
    /// deflection is swamped by the motion left in θ_m - θ̂_c; fitted, k, B and ΣJ come
    /// back exactly, in the time domain and by phasors.
    #[test]
    fn a_wrong_total_inertia_is_fitted_in_both_forms() {
        let (dt, n) = (1e-3, 40_000);
        let (kp, bp) = (0.958, 5.2e-4);
        let (rec, lines) = analytic_record(kp, bp, dt, n);
        let total: f64 = TABLE1.iter().sum();
        for scale in [1.05, 0.9] {
            let model: Vec<f64> = TABLE1.iter().map(|j| j * scale).collect();
            let mut ident = StiffnessIdentification::new(model.clone(), dt).mode(Mode::Paper);
            // The record is quasi-static by construction (no chain behind it).
            ident.dynamic_correction = false;
            for (form, r) in [
                ("time domain", ident.identify(&rec).unwrap()),
                ("phasor", ident.identify_phasor(&rec, &lines).unwrap()),
            ] {
                assert!(r.total_inertia_fitted, "{form}: {r}");
                assert!(
                    ((r.total_inertia - total) / total).abs() < 1e-6,
                    "{form} ×{scale}: {r}"
                );
                assert!(
                    ((r.stiffness - kp) / kp).abs() < 1e-4,
                    "{form} ×{scale}: {r}"
                );
                assert!(((r.damping - bp) / bp).abs() < 2e-2, "{form} ×{scale}: {r}");
                let sum: f64 = r.inertias().iter().sum();
                assert!((sum / total - 1.0).abs() < 1e-6);
                assert!(r.stiffness_identified() && r.damping_identified());
            }
            // Held at the given ΣJ, the same record gives a k far off.
            let fixed = ident
                .clone()
                .fit_total_inertia(false)
                .identify(&rec)
                .unwrap();
            assert!(((fixed.stiffness - kp) / kp).abs() > 0.5, "{fixed}");
        }
    }

    /// A record from the chain itself (Table I, its exact driving-point impedance at
    /// lines up to 6 rad/s, where the quasi-static relation is 0.4 % off): with the
    /// dynamic correction k comes back within 3e-4 (the trapezoidal double integral at
    /// 1 kHz is (ω dt)²/6 off the motion, 1e-4 of the deflection at 2 rad/s) and ΣJ
    /// within 1e-5, from inertias 5 % high; without it k carries the (ω/ω_1)² error.
    #[test]
    fn the_dynamic_correction_removes_the_quasi_static_error_of_a_real_chain() {
        let dt = 1e-3;
        let (k, b) = (1.5465, 8.433e-4);
        let lines = [2.0, 4.0, 6.0];
        let mut rec = RigidRecord::default();
        for n in 0..60_000 {
            let t = n as f64 * dt;
            let (mut th, mut tau) = (0.0, 0.0);
            for (l, &w) in lines.iter().enumerate() {
                let z = driving_point_impedance(&TABLE1, &[k; 3], &[b; 3], w);
                let x = nalgebra::Complex::from_polar(1.0 / (1.0 + l as f64), 0.7 * l as f64)
                    * nalgebra::Complex::from_polar(1.0, w * t);
                th += x.re;
                tau += (z * x).re;
            }
            rec.reflected_torque.push(tau);
            rec.motor_angle.push(th);
            rec.motor_velocity.push(0.0);
        }
        let total: f64 = TABLE1.iter().sum();
        let model: Vec<f64> = TABLE1.iter().map(|j| 1.05 * j).collect();
        let mut ident = StiffnessIdentification::new(model, dt);
        let r = ident.identify_phasor(&rec, &lines).unwrap();
        assert!((r.stiffness / k - 1.0).abs() < 3e-4, "{r}");
        // A record shorter than a period of its closest lines is refused, saying so: the
        // lines 2, 4 and 6 rad/s are 2 rad/s apart, so the fit needs 2π/2 = π s.
        let keep = (0.9 * std::f64::consts::PI / dt) as usize;
        let mut short = rec.clone();
        for v in [
            &mut short.reflected_torque,
            &mut short.motor_angle,
            &mut short.motor_velocity,
        ] {
            v.truncate(keep);
        }
        match ident.identify_phasor(&short, &lines) {
            Err(EstimatorError::LinesUnresolved {
                needed_s,
                got_s,
                resolution,
            }) => {
                assert_eq!(resolution, 2.0);
                assert!(
                    (needed_s - std::f64::consts::PI).abs() < 1e-12,
                    "{needed_s}"
                );
                assert!(got_s < needed_s && got_s > 0.85 * needed_s, "{got_s}");
            }
            other => panic!("{other:?}"),
        }
        assert!((r.total_inertia / total - 1.0).abs() < 1e-5, "{r}");
        ident.dynamic_correction = false;
        let r = ident.identify_phasor(&rec, &lines).unwrap();
        let e = r.stiffness / k - 1.0;
        assert!(e.abs() > 2e-3 && e.abs() < 1e-2, "{e}: {r}");
    }

    /// One sine cannot separate ∬τ/ΣJ from the deflection (τ and its double integral
    /// are proportional): the time-domain fit keeps the given ΣJ and says so; the phasor
    /// fit refuses one line. A negative or noise-sized value is not "identified".
    #[test]
    fn one_line_keeps_the_given_inertia_with_a_note_and_significance_is_checked() {
        let (dt, total) = (1e-3, TABLE1.iter().sum::<f64>());
        let (kp, w, a) = (0.958, 1.7, 2e-3);
        let mut rec = RigidRecord::default();
        for k in 0..40_000 {
            let t = k as f64 * dt;
            let d = a * (w * t).sin();
            let tau = kp * d;
            // θ_c = ∬τ/ΣJ (from rest at sin, so the constants are c1 = kp a/(w ΣJ), c2 = 0).
            let th = kp * a * (-(w * t).sin() / (w * w) + t / w) / total;
            rec.reflected_torque.push(tau);
            rec.motor_angle.push(th + d);
            rec.motor_velocity
                .push(kp * a * (1.0 - (w * t).cos()) / (w * total) + a * w * (w * t).cos());
        }
        let ident = StiffnessIdentification::new(TABLE1.to_vec(), dt).mode(Mode::Paper);
        let r = ident.identify(&rec).unwrap();
        assert!(!r.total_inertia_fitted, "{r}");
        assert!(r.notes[0].contains("could not be fitted"), "{:?}", r.notes);
        assert!(((r.stiffness - kp) / kp).abs() < 1e-4, "{r}");
        assert!(ident.identify_phasor(&rec, &[w]).is_err());
        assert!(!significant(-1.0, 0.1));
        assert!(!significant(1.0, 1.0));
        assert!(!significant(f64::NAN, 0.1));
        assert!(significant(1.0, 0.5));
    }
}
