//! Error metrics against a truth, and `[expect]` bounds.
//!
//! **What is judged.** The chain observers exist to estimate how the chain deflects
//! from the motor, not the rigid motion (tens of radians, which the motor encoder
//! already measures): mass motion is judged on `mass<i>.deflection` (`θ_m - θ_i`),
//! `mass<i>.deflection_rate` (`θ̇_m - θ̇_i`) and `link<i>.twist` (`θ_{i-1} - θ_i`), the
//! centroid estimate on `centroid.deflection` (`θ_m - θ_c`), torques as they are
//! ([`JUDGED`]; each link's spring torque `link<i>.torque` too, what a transducer reads). Absolute mass angles stay in the recording and the CSV, unjudged.
//!
//! **The numbers.** Over the samples after the settling window: RMSE; NRMSE = RMSE /
//! RMS of the truth, the truth detrended (its least-squares line removed) for the
//! kinematic quantities, so a static offset does not inflate the denominator; `None`
//! ("n/a") when that RMS is zero or flat at rounding level ([`FLAT_TRUTH`]); max error; where a lagged truth exists
//! (`Source::TruthFiltered`), the NRMSE against it. Every signal has its naive
//! **baseline** beside it: zero (external torque = 0; mass angle = motor angle, the
//! rigid assumption, so zero deflection), whose NRMSE is `RMS(truth)/normaliser` (1
//! for a torque), and a **skill** `1 - NRMSE/NRMSE_baseline` (1 perfect, 0 no better
//! than the baseline, negative worse). A non-finite estimate gives NaN metrics, which
//! fail every bound: a NaN is never a pass. Parameters: relative error
//! `|estimate - truth| / |truth|`.

use serde::Serialize;

use crate::channels::{RunData, Source};

/// One identified parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterResult {
    /// Parameter name (`stiffness`, `damping`, `total_inertia`, `inertia_mismatch`, ...).
    pub name: String,
    /// Method (`paper`, `corrected`, `identified`, `fullband`, ...).
    pub method: String,
    /// True value, when the truth is known.
    pub truth: Option<f64>,
    /// The model's value (its prior, or the nominal), when it has one.
    pub model: Option<f64>,
    /// Estimate.
    pub estimate: f64,
    /// `|estimate - truth| / |truth|`, when the truth is known and non-zero.
    pub rel_error: Option<f64>,
    /// Standard error of the estimate, when the fit provides one.
    pub std_error: Option<f64>,
    /// False when the fit could not identify it (negative, or its standard error not below
    /// its magnitude): the estimators then used a fallback (see `note`).
    pub identified: bool,
    /// Why it is not identified, or what was used instead.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// The oracle fields (taken from the simulator's truth) this value depends on.
    pub oracle: Vec<String>,
}

impl ParameterResult {
    /// A row; the relative error is derived.
    pub fn new(
        name: &str,
        method: &str,
        truth: Option<f64>,
        estimate: f64,
        std_error: Option<f64>,
    ) -> Self {
        let mut r = Self {
            name: name.into(),
            method: method.into(),
            truth: None,
            model: None,
            estimate,
            rel_error: None,
            std_error,
            identified: true,
            note: None,
            oracle: Vec::new(),
        };
        r.set_truth(truth);
        r
    }

    /// Set the truth and the relative error.
    pub fn set_truth(&mut self, truth: Option<f64>) {
        self.truth = truth;
        self.rel_error = truth.filter(|t| *t != 0.0).map(|t| {
            let e = ((self.estimate - t) / t).abs();
            if self.estimate.is_finite() {
                e
            } else {
                f64::NAN
            }
        });
    }

    /// The model's value (builder style).
    pub fn with_model(mut self, model: Option<f64>) -> Self {
        self.model = model;
        self
    }

    /// Whether it was identified, and why not (builder style).
    pub fn with_identified(mut self, identified: bool, note: Option<String>) -> Self {
        self.identified = identified;
        self.note = note;
        self
    }
}

impl SignalResult {
    /// The result of one estimate of `name` by `method` from its sums (the batch and the
    /// streamed paths both build it here): the RMSE, NRMSE, maximum, baseline, skill and
    /// lag (`dt` the sample period, s). The filtered NRMSE, the coverage and the impulse
    /// errors are left empty for the caller, who knows whether it has them.
    fn from_sums(
        name: &str,
        method: &str,
        sums: &ErrorAccumulator,
        dt: f64,
        oracle: Vec<String>,
    ) -> Self {
        let e = sums.errors(is_kinematic(name));
        let skill = match (e.nrmse, e.baseline_nrmse) {
            (Some(n), Some(b)) if b > 0.0 => Some(1.0 - n / b),
            _ => None,
        };
        Self {
            name: name.to_string(),
            method: method.to_string(),
            rmse: e.rmse,
            nrmse: e.nrmse,
            max_error: e.max_error,
            nrmse_filtered: None,
            baseline: "zero",
            baseline_nrmse: e.baseline_nrmse,
            skill,
            coverage_2sigma: None,
            mean_std: None,
            impulse_errors: Vec::new(),
            lag_s: sums.lag().map(|l| l * dt),
            oracle,
        }
    }

    /// The worst impact's impulse error (`None` without impacts; NaN if any is NaN,
    /// so a bound on it fails).
    pub fn worst_impulse_error(&self) -> Option<f64> {
        (!self.impulse_errors.is_empty()).then(|| {
            self.impulse_errors.iter().fold(0.0f64, |m, e| {
                if e.is_nan() || m.is_nan() {
                    f64::NAN
                } else {
                    m.max(*e)
                }
            })
        })
    }
}

/// Errors of one estimated signal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignalResult {
    /// Quantity (`mass2.deflection`, `external_torque`, ...).
    pub name: String,
    /// Method.
    pub method: String,
    /// Root-mean-square error against the truth, SI unit of the quantity.
    pub rmse: f64,
    /// RMSE / RMS of the (detrended) truth; `null` when that is zero or flat
    /// ([`FLAT_TRUTH`]).
    pub nrmse: Option<f64>,
    /// Largest absolute error.
    pub max_error: f64,
    /// NRMSE against the truth passed through the estimator's low-pass, when logged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nrmse_filtered: Option<f64>,
    /// The naive baseline (`zero`: τ_ext = 0, or mass angle = motor angle).
    pub baseline: &'static str,
    /// NRMSE of the baseline (1 for a torque; `null` for a zero truth).
    pub baseline_nrmse: Option<f64>,
    /// `1 - nrmse / baseline_nrmse`: 1 perfect, 0 no better than the baseline.
    pub skill: Option<f64>,
    /// Share of the samples after the settling window whose error lies within ±2σ of
    /// the σ the method reports for itself (a `<quantity>.std` channel; 0.95 for a
    /// Gaussian error whose σ is right, less when the method claims too much).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coverage_2sigma: Option<f64>,
    /// The mean of that σ after the settling window, the quantity's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_std: Option<f64>,
    /// For an impulsive external torque (contacts, pulses: [`impacts`]), the relative
    /// error of each impact's impulse `∫τ dt` over its window, in time order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub impulse_errors: Vec<f64>,
    /// The least-squares delay of the estimate behind its truth after the settling
    /// window, s ([`lag`]: the one-sample latency already aligned); `null` when the
    /// truth does not vary.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lag_s: Option<f64>,
    /// The oracle fields (taken from the simulator's truth) this estimate depends on.
    pub oracle: Vec<String>,
}

/// The quantities a run is judged on (module docs): torques and chain-relative motion.
pub const JUDGED: &[&str] = &[
    "external_torque",
    "reflected_torque",
    "centroid.deflection",
    "deflection",
    "deflection_rate",
    "twist",
];

/// True when `quantity` is judged (module docs).
pub fn is_judged(quantity: &str) -> bool {
    let last = quantity.rsplit('.').next().unwrap_or(quantity);
    JUDGED.contains(&quantity)
        || matches!(last, "deflection" | "deflection_rate" | "twist")
        || last == "torque" && quantity.starts_with("link")
}

/// True for the kinematic quantities whose NRMSE normaliser is the detrended truth.
pub fn is_kinematic(quantity: &str) -> bool {
    !quantity.ends_with("torque")
}

/// The least-squares line through `v` (against the index), sampled at its indices.
pub fn trend(v: &[f64]) -> Vec<f64> {
    let n = v.len() as f64;
    if v.is_empty() {
        return Vec::new();
    }
    let tm = (n - 1.0) / 2.0;
    let vm = v.iter().sum::<f64>() / n;
    let (mut stv, mut stt) = (0.0, 0.0);
    for (k, x) in v.iter().enumerate() {
        let d = k as f64 - tm;
        stv += d * (x - vm);
        stt += d * d;
    }
    let slope = if stt > 0.0 { stv / stt } else { 0.0 };
    (0..v.len()).map(|k| vm + slope * (k as f64 - tm)).collect()
}

/// Errors of `estimate` against `truth` from index `start`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    /// RMSE.
    pub rmse: f64,
    /// RMSE / normaliser (`None` for a zero or flat normaliser, [`FLAT_TRUTH`]).
    pub nrmse: Option<f64>,
    /// Largest absolute error (NaN when any error is not finite).
    pub max_error: f64,
    /// The zero estimate's NRMSE (`RMS(truth)/normaliser`).
    pub baseline_nrmse: Option<f64>,
}

/// A truth is flat, and has no NRMSE, when what it varies by (the RMS of its detrended
/// values) is at most this share of its own RMS: rounding, as a chain settled onto a
/// static deflection (measured: 2.5e-11 of it, 1.5 s after a step). Only the truth
/// decides: an estimate however far off (a diverging one) keeps its NRMSE.
pub const FLAT_TRUTH: f64 = 1e-9;

/// `x / norm`, or `None` when `norm` is zero, not finite or flat ([`FLAT_TRUTH`]) for a
/// truth of RMS `rms`.
fn normaliser(rms: f64, norm: f64) -> impl Fn(f64) -> Option<f64> {
    let flat = norm <= FLAT_TRUTH * rms;
    move |x: f64| (norm > 0.0 && norm.is_finite() && !flat).then(|| x / norm)
}

/// RMSE, NRMSE, max error and the zero baseline of `estimate` against `truth` from index
/// `start`; `detrend`: normalise by the RMS of the detrended truth (module docs).
pub fn errors(estimate: &[f64], truth: &[f64], start: usize, detrend: bool) -> Errors {
    accumulated(ErrorAccumulator::without_lag(), estimate, truth, start).errors(detrend)
}

/// `acc` after `estimate` against `truth` from index `start`.
fn accumulated(
    mut acc: ErrorAccumulator,
    estimate: &[f64],
    truth: &[f64],
    start: usize,
) -> ErrorAccumulator {
    let start = start.min(estimate.len()).min(truth.len());
    let len = estimate.len().min(truth.len());
    acc.extend(&estimate[start..len], &truth[start..len], None);
    acc
}

/// Samples a [`Moments`] sums before it merges them into its centred moments.
const MOMENTS_BLOCK: usize = 128;

/// Running means and co-moments of a `D`-vector, stable against offsets: the samples
/// are summed in blocks of [`MOMENTS_BLOCK`], each block relative to its first sample
/// (so the sums never subtract two large numbers), and each block is merged into the
/// centred moments by Chan, Golub and LeVeque's pairwise update. That costs a few
/// multiply-adds per sample and no division; read the moments through
/// [`Moments::merged`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Moments<const D: usize> {
    count: f64,
    mean: [f64; D],
    /// `Σ (z_i - mean_i)(z_j - mean_j)`, kept for `i ≤ j` only (it is symmetric; read it
    /// through [`Moments::co`]).
    co: [[f64; D]; D],
    /// The block not yet merged: its sample count, its first sample, and the sums of
    /// `d = z - shift` and of `d_i d_j` (`i ≤ j`).
    pending: usize,
    shift: [f64; D],
    sum: [f64; D],
    products: [[f64; D]; D],
}

impl<const D: usize> Default for Moments<D> {
    fn default() -> Self {
        Self {
            count: 0.0,
            mean: [0.0; D],
            co: [[0.0; D]; D],
            pending: 0,
            shift: [0.0; D],
            sum: [0.0; D],
            products: [[0.0; D]; D],
        }
    }
}

impl<const D: usize> Moments<D> {
    /// Samples the pending block can still take before [`Moments::merge_block`].
    #[inline]
    fn room(&self) -> usize {
        MOMENTS_BLOCK - self.pending
    }

    /// The next sample, into the pending block; the caller merges the block when it is
    /// full ([`Moments::room`] is 0).
    #[inline(always)]
    fn add(&mut self, z: [f64; D]) {
        if self.pending == 0 {
            self.shift = z;
        }
        let mut d = [0.0; D];
        for i in 0..D {
            d[i] = z[i] - self.shift[i];
            self.sum[i] += d[i];
        }
        for i in 0..D {
            for j in i..D {
                self.products[i][j] += d[i] * d[j];
            }
        }
        self.pending += 1;
    }

    /// Merge the pending block into the centred moments.
    fn merge_block(&mut self) {
        if self.pending == 0 {
            return;
        }
        let nb = self.pending as f64;
        let na = self.count;
        let n = na + nb;
        let mut delta = [0.0; D];
        for (i, d) in delta.iter_mut().enumerate() {
            *d = self.shift[i] + self.sum[i] / nb - self.mean[i];
        }
        let cross = na * nb / n;
        for i in 0..D {
            for j in i..D {
                let block = self.products[i][j] - self.sum[i] * self.sum[j] / nb;
                self.co[i][j] += block + delta[i] * delta[j] * cross;
            }
        }
        for (m, d) in self.mean.iter_mut().zip(delta) {
            *m += d * nb / n;
        }
        self.count = n;
        self.pending = 0;
        self.sum = [0.0; D];
        self.products = [[0.0; D]; D];
    }

    /// These moments with the pending block merged: the ones to read.
    fn merged(&self) -> Self {
        let mut m = *self;
        m.merge_block();
        m
    }

    /// `Σ (z_i - mean_i)(z_j - mean_j)`, of the merged samples.
    #[inline]
    fn co(&self, i: usize, j: usize) -> f64 {
        self.co[i.min(j)][i.max(j)]
    }

    /// `Σ u v` over the merged samples for the linear forms `u = α·z + a`,
    /// `v = β·z + b`.
    fn sum_of_products(&self, alpha: [f64; D], a: f64, beta: [f64; D], b: f64) -> f64 {
        let mut s = 0.0;
        for i in 0..D {
            for j in 0..D {
                s += alpha[i] * self.co(i, j) * beta[j];
            }
        }
        let mean = |w: [f64; D], c: f64| c + (0..D).map(|i| w[i] * self.mean[i]).sum::<f64>();
        s + self.count * mean(alpha, a) * mean(beta, b)
    }

    /// The moments of `z' = M z + c` (every sample merged first).
    fn transform(&mut self, m: [[f64; D]; D], c: [f64; D]) {
        self.merge_block();
        let mut mean = c;
        let mut co = [[0.0; D]; D];
        for i in 0..D {
            for j in 0..D {
                mean[i] += m[i][j] * self.mean[j];
                for p in 0..D {
                    for q in 0..D {
                        co[i][j] += m[i][p] * self.co(p, q) * m[j][q];
                    }
                }
            }
        }
        self.mean = mean;
        self.co = co;
    }
}

/// The co-moments of one scalar `w` with the coordinates of a [`Moments<D>`] it is
/// pushed beside, sample for sample: `Σ (w - mean_w)(z_j - mean_j)` and `mean_w`, summed
/// in the same blocks as those moments and merged with them ([`Cross::merge_with`]):
/// what an estimate adds to the moments its truth keeps once for all its estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cross<const D: usize> {
    mean: f64,
    co: [f64; D],
    /// The block not yet merged (as [`Moments`]' own).
    pending: usize,
    shift: f64,
    sum: f64,
    products: [f64; D],
}

impl<const D: usize> Default for Cross<D> {
    fn default() -> Self {
        Self {
            mean: 0.0,
            co: [0.0; D],
            pending: 0,
            shift: 0.0,
            sum: 0.0,
            products: [0.0; D],
        }
    }
}

impl<const D: usize> Cross<D> {
    /// The next sample: `w`, beside the coordinates' offsets `d` from their block's
    /// first sample (what [`Moments::add`] summed).
    #[inline(always)]
    fn add(&mut self, w: f64, d: [f64; D]) {
        if self.pending == 0 {
            self.shift = w;
        }
        let dw = w - self.shift;
        self.sum += dw;
        for (p, d) in self.products.iter_mut().zip(d) {
            *p += dw * d;
        }
        self.pending += 1;
    }

    /// Merge the pending block; `z` is the coordinates' moments before they merge theirs
    /// (the same block: call this first).
    fn merge_with(&mut self, z: &Moments<D>) {
        debug_assert_eq!(self.pending, z.pending, "a cross block out of step");
        if self.pending == 0 {
            return;
        }
        let nb = self.pending as f64;
        let na = z.count;
        let n = na + nb;
        let delta = self.shift + self.sum / nb - self.mean;
        let cross = na * nb / n;
        for j in 0..D {
            let delta_j = z.shift[j] + z.sum[j] / nb - z.mean[j];
            let block = self.products[j] - self.sum * z.sum[j] / nb;
            self.co[j] += block + delta * delta_j * cross;
        }
        self.mean += delta * nb / n;
        self.pending = 0;
        self.sum = 0.0;
        self.products = [0.0; D];
    }

    /// These co-moments with the pending block merged, beside `z` (not yet merged).
    fn merged(&self, z: &Moments<D>) -> Self {
        let mut c = *self;
        c.merge_with(z);
        c
    }

    /// The co-moments with `z' = M z + c` (both merged).
    fn transform(&mut self, m: [[f64; D]; D]) {
        debug_assert_eq!(self.pending, 0, "transform a merged cross only");
        let mut co = [0.0; D];
        for (i, c) in co.iter_mut().enumerate() {
            *c = (0..D).map(|j| m[i][j] * self.co[j]).sum();
        }
        self.co = co;
    }
}

/// The truth's half of an [`ErrorAccumulator`], the same for every estimate of that
/// truth (a [`SignalStream`] keeps one per truth).
#[derive(Debug, Clone, PartialEq)]
struct TruthSums {
    samples: usize,
    /// `Σ t²`.
    squared_truth: f64,
    /// (sample index, truth) over every sample: the truth's least-squares line.
    line: Moments<2>,
    /// (index, truth, central difference of the truth) over the samples that have both
    /// neighbours: the truth's part of the lag's normal equations; not kept when
    /// `with_lag` is false ([`ErrorAccumulator::without_lag`]).
    inner: Moments<3>,
    with_lag: bool,
    /// The two truths before the current one.
    previous: [f64; 2],
    /// The moments are of the truth less this line `a + b k` (re-fitted as the samples
    /// come: a truth that is a steep line plus a small oscillation keeps its digits).
    reference: (f64, f64),
}

/// The estimate's half of an [`ErrorAccumulator`].
#[derive(Debug, Clone, PartialEq)]
struct ErrorSums {
    /// `Σ e²` (e the error).
    squared_error: f64,
    max_error: f64,
    finite: bool,
    /// The error at the samples of [`TruthSums::inner`], with its coordinates.
    inner: Cross<3>,
    /// The error of the sample before.
    previous: f64,
    /// Samples inside ±2σ, and `Σ σ`, of the samples pushed with a σ.
    inside: usize,
    std_sum: f64,
    std_samples: usize,
    std_finite: bool,
}

impl TruthSums {
    fn new(with_lag: bool) -> Self {
        Self {
            samples: 0,
            squared_truth: 0.0,
            line: Moments::default(),
            inner: Moments::default(),
            with_lag,
            previous: [0.0; 2],
            reference: (0.0, 0.0),
        }
    }

    /// How many of the next `left` samples can be pushed before an event: a re-fit, a
    /// full block of moments, or (in the first two samples) the start of the lag's
    /// moments.
    fn quiet_run(&self, left: usize) -> usize {
        let s = self.samples;
        if s < 2 {
            return 1;
        }
        let refit = (s + 1).next_power_of_two().min((s / (1 << 16) + 1) << 16);
        let mut run = left.min(refit - s).min(self.line.room());
        if self.with_lag {
            run = run.min(self.inner.room());
        }
        run
    }

    /// True when the samples pushed next add to the lag's moments.
    fn lags(&self) -> bool {
        self.with_lag && self.samples >= 2
    }

    /// Samples without an event in them ([`TruthSums::quiet_run`]); when
    /// [`TruthSums::lags`], `offsets` gets each sample's offsets of the lag's coordinates
    /// from their block's first sample, for the estimates' [`Cross`].
    #[inline(always)]
    fn push_quiet(&mut self, truths: &[f64], offsets: &mut [[f64; 3]]) {
        let (ra, rb) = self.reference;
        let at = |k: f64| ra + rb * k;
        let mut line = self.line;
        let mut inner = self.inner;
        let mut squared_truth = self.squared_truth;
        let mut previous = self.previous;
        let lag = self.lags();
        let mut k = self.samples as f64;
        for (&truth, offset) in truths.iter().zip(offsets.iter_mut()) {
            squared_truth += truth * truth;
            line.add([k, truth - at(k)]);
            if lag {
                // The sample before this one now has both neighbours.
                let z = [
                    k - 1.0,
                    previous[1] - at(k - 1.0),
                    0.5 * (truth - previous[0]) - rb,
                ];
                inner.add(z);
                for j in 0..3 {
                    offset[j] = z[j] - inner.shift[j];
                }
            }
            previous = [previous[1], truth];
            k += 1.0;
        }
        self.line = line;
        self.inner = inner;
        self.squared_truth = squared_truth;
        self.previous = previous;
        self.samples += truths.len();
    }

    /// After a quiet run: merge the full blocks (the estimates' first), and re-fit the
    /// reference line at the sample counts that are a power of two or a multiple of
    /// 2¹⁶.
    fn after_run(&mut self, errors: &mut [Member<'_>]) {
        let refit = self.samples.is_power_of_two() || self.samples.is_multiple_of(1 << 16);
        if refit || self.inner.room() == 0 {
            for e in errors.iter_mut() {
                e.sums.inner.merge_with(&self.inner);
            }
            self.inner.merge_block();
        }
        if refit || self.line.room() == 0 {
            self.line.merge_block();
        }
        if refit {
            self.refit_reference(errors);
        }
    }

    /// Move the reference line onto the truth's current least-squares line: the moments
    /// are then of what is left, which is small when the truth is nearly a line. Every
    /// block merged.
    fn refit_reference(&mut self, errors: &mut [Member<'_>]) {
        let (a, b) = self.line_fit();
        if !(a.is_finite() && b.is_finite()) {
            return;
        }
        self.reference.0 += a;
        self.reference.1 += b;
        self.line.transform([[1.0, 0.0], [-b, 1.0]], [0.0, -a]);
        let m = [[1.0, 0.0, 0.0], [-b, 1.0, 0.0], [0.0, 0.0, 1.0]];
        self.inner.transform(m, [0.0, -a, -b]);
        for e in errors.iter_mut() {
            e.sums.inner.transform(m);
        }
    }

    /// The least-squares line of the truth less the reference line, against the sample
    /// index, `t - reference ≈ a + b k`: `(a, b)`.
    fn line_fit(&self) -> (f64, f64) {
        let l = &self.line.merged();
        let slope = if l.co[0][0] > 0.0 {
            l.co[0][1] / l.co[0][0]
        } else {
            0.0
        };
        (l.mean[1] - slope * l.mean[0], slope)
    }
}

impl ErrorSums {
    fn new() -> Self {
        Self {
            squared_error: 0.0,
            max_error: 0.0,
            finite: true,
            inner: Cross::default(),
            previous: 0.0,
            inside: 0,
            std_sum: 0.0,
            std_samples: 0,
            std_finite: true,
        }
    }

    /// The quiet run [`TruthSums::push_quiet`] just took, `truths`, with these
    /// `estimates`; `offsets` its offsets when it [`TruthSums::lags`].
    #[inline(always)]
    fn push_quiet(&mut self, estimates: &[f64], truths: &[f64], offsets: Option<&[[f64; 3]]>) {
        let mut squared_error = self.squared_error;
        let mut max_error = self.max_error;
        let mut finite = self.finite;
        let mut previous = self.previous;
        match offsets {
            Some(offsets) => {
                let mut inner = self.inner;
                for ((&estimate, &truth), &d) in estimates.iter().zip(truths).zip(offsets) {
                    let e = estimate - truth;
                    // A finite difference has finite operands.
                    finite &= e.is_finite();
                    squared_error += e * e;
                    max_error = max_error.max(e.abs());
                    // The sample before this one, where the truth's lag moments are.
                    inner.add(previous, d);
                    previous = e;
                }
                self.inner = inner;
            }
            None => {
                for (&estimate, &truth) in estimates.iter().zip(truths) {
                    let e = estimate - truth;
                    finite &= e.is_finite();
                    squared_error += e * e;
                    max_error = max_error.max(e.abs());
                    previous = e;
                }
            }
        }
        self.squared_error = squared_error;
        self.max_error = max_error;
        self.finite = finite;
        self.previous = previous;
    }

    /// The σ the method reports for each sample ([`coverage`]).
    fn push_stds(&mut self, estimates: &[f64], truths: &[f64], stds: &[f64]) {
        for ((&estimate, &truth), &std) in estimates.iter().zip(truths).zip(stds) {
            let e = estimate - truth;
            self.std_finite &= e.is_finite() && std.is_finite();
            self.inside += usize::from(e.abs() <= 2.0 * std);
            self.std_sum += std;
        }
        self.std_samples += stds.len();
    }
}

/// One estimate of a shared truth, for [`extend_shared`]: its sums and its samples.
struct Member<'a> {
    sums: &'a mut ErrorSums,
    estimates: &'a [f64],
    stds: Option<&'a [f64]>,
}

/// The next samples of one truth and of every estimate of it, in time order (each
/// slice as long as `truths`): the truth's sums are kept once. `offsets` is scratch
/// (not empty; runs are no longer than it, which changes no bit).
fn extend_shared(
    truth: &mut TruthSums,
    truths: &[f64],
    members: &mut [Member<'_>],
    offsets: &mut [[f64; 3]],
) {
    // A run is at most `offsets.len()` samples long: none would never advance.
    assert!(
        !offsets.is_empty(),
        "extend_shared needs scratch for offsets"
    );
    for m in members.iter_mut() {
        assert_eq!(
            m.estimates.len(),
            truths.len(),
            "estimates and truths differ in length"
        );
        if let Some(stds) = m.stds {
            assert_eq!(stds.len(), truths.len(), "stds and truths differ in length");
            m.sums.push_stds(m.estimates, truths, stds);
        }
    }
    let mut from = 0;
    while from < truths.len() {
        let run = truth.quiet_run(truths.len() - from).min(offsets.len());
        let to = from + run;
        let lags = truth.lags();
        truth.push_quiet(&truths[from..to], &mut offsets[..run]);
        for m in members.iter_mut() {
            m.sums.push_quiet(
                &m.estimates[from..to],
                &truths[from..to],
                lags.then_some(&offsets[..run]),
            );
        }
        truth.after_run(members);
        from = to;
    }
}

/// The errors of one estimate against its truth in a single pass, sample by sample,
/// without keeping the samples: what [`errors`], [`lag`] and [`coverage`] compute
/// (they are this accumulator over a slice), for runs too long to keep. Push the
/// samples after the settling window, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorAccumulator {
    truth: TruthSums,
    error: ErrorSums,
}

impl Default for ErrorAccumulator {
    fn default() -> Self {
        Self::new()
    }
}

impl ErrorAccumulator {
    /// No samples yet.
    pub fn new() -> Self {
        Self {
            truth: TruthSums::new(true),
            error: ErrorSums::new(),
        }
    }

    /// No samples yet, and no lag: [`ErrorAccumulator::lag`] is `None`. It keeps no lag
    /// moments, for the errors against a lagged truth (NRMSE vs Q[.]), where only the
    /// errors are reported.
    pub fn without_lag() -> Self {
        Self {
            truth: TruthSums::new(false),
            error: ErrorSums::new(),
        }
    }

    /// The next sample: an estimate and its truth.
    pub fn push(&mut self, estimate: f64, truth: f64) {
        self.extend(&[estimate], &[truth], None);
    }

    /// The next sample with the σ the method reports for it ([`coverage`]).
    pub fn push_with_std(&mut self, estimate: f64, truth: f64, std: f64) {
        self.extend(&[estimate], &[truth], Some(&[std]));
    }

    /// The next samples, in time order: `estimates[i]` against `truths[i]` and, with
    /// `stds`, the σ the method reports for each ([`ErrorAccumulator::push_with_std`]).
    /// The same as pushing them one at a time, bit for bit, and several times faster:
    /// between a re-fit of the reference line and a merge of a block of moments, the
    /// sums stay in registers.
    ///
    /// # Panics
    /// When the slices differ in length.
    pub fn extend(&mut self, estimates: &[f64], truths: &[f64], stds: Option<&[f64]>) {
        let mut offsets = [[0.0; 3]; MOMENTS_BLOCK];
        extend_shared(
            &mut self.truth,
            truths,
            &mut [Member {
                sums: &mut self.error,
                estimates,
                stds,
            }],
            &mut offsets,
        );
    }

    /// Samples pushed.
    pub fn samples(&self) -> usize {
        self.truth.samples
    }

    /// RMSE, NRMSE, max error and the zero baseline ([`errors`]); `detrend`: normalise
    /// by the RMS of the detrended truth.
    pub fn errors(&self, detrend: bool) -> Errors {
        let (truth, error) = (&self.truth, &self.error);
        if truth.samples == 0 {
            // Nothing judged: no error is known, and NaN fails every bound.
            return Errors {
                rmse: f64::NAN,
                nrmse: Some(f64::NAN),
                max_error: f64::NAN,
                baseline_nrmse: Some(f64::NAN),
            };
        }
        let count = truth.samples as f64;
        let sd = if detrend {
            let l = &truth.line.merged();
            if l.co[0][0] > 0.0 {
                (l.co[1][1] - l.co[0][1] * l.co[0][1] / l.co[0][0]).max(0.0)
            } else {
                l.co[1][1]
            }
        } else {
            truth.squared_truth
        };
        let rmse = (error.squared_error / count).sqrt();
        let rms = (truth.squared_truth / count).sqrt();
        let norm = (sd / count).sqrt();
        let ratio = normaliser(rms, norm);
        let finite = error.finite;
        Errors {
            rmse: if finite { rmse } else { f64::NAN },
            nrmse: ratio(if finite { rmse } else { f64::NAN }),
            max_error: if finite { error.max_error } else { f64::NAN },
            baseline_nrmse: ratio(rms),
        }
    }

    /// The lag of the estimate behind its truth, samples ([`lag`]).
    pub fn lag(&self) -> Option<f64> {
        let (truth, error) = (&self.truth, &self.error);
        if truth.samples < 8 || !error.finite || !truth.with_lag {
            return None;
        }
        let (a, b) = truth.line_fit();
        // The moments of z = (k, x, d, w) over the samples with both neighbours: k the
        // index, x = t - reference, d the truth's central difference less the
        // reference's slope, w = ε the error (the truth's three, and the error's with
        // them; the error's own co-moment is not kept, and no sum below reads it).
        let t = truth.inner.merged();
        let w = error.inner.merged(&truth.inner);
        let mut z = Moments::<4> {
            count: t.count,
            ..Moments::default()
        };
        for i in 0..3 {
            z.mean[i] = t.mean[i];
            z.co[i][..3].copy_from_slice(&t.co[i]);
            z.co[i][3] = w.co[i];
        }
        z.mean[3] = w.mean;
        // x = t - a - b k and y = ŷ - a - b k = x + ε (ŷ the estimate; both detrended by
        // the truth's line), and ẋ = d - b.
        let x = ([-b, 1.0, 0.0, 0.0], -a);
        let y = ([-b, 1.0, 0.0, 1.0], -a);
        let d = ([0.0, 0.0, 1.0, 0.0], -b);
        let s = |u: ([f64; 4], f64), v: ([f64; 4], f64)| z.sum_of_products(u.0, u.1, v.0, v.1);
        let (sxx, sxd, sdd, sxy, sdy) = (s(x, x), s(x, d), s(d, d), s(x, y), s(d, y));
        let det = sxx * sdd - sxd * sxd;
        if !(sdd > 0.0 && det > 1e-12 * sxx * sdd) {
            return None;
        }
        // [sxx sxd; sxd sdd] [g; c] = [sxy; sdy]: e ≈ g x + c ẋ, and for e = a x(t - τ),
        // g ≈ a, c ≈ -a τ (exactly a cos ωτ and -a sin(ωτ)/ω for a sine): τ = -c/g.
        let g = (sdd * sxy - sxd * sdy) / det;
        let c = (sxx * sdy - sxd * sxy) / det;
        (g > 0.0).then(|| -c / g)
    }

    /// The share of the samples pushed with a σ whose error lies within ±2σ, and the
    /// mean σ ([`coverage`]).
    pub fn coverage(&self) -> Option<(f64, f64)> {
        let e = &self.error;
        if e.std_samples == 0 || !e.std_finite {
            return None;
        }
        let count = e.std_samples as f64;
        Some((e.inside as f64 / count, e.std_sum / count))
    }
}

/// Lag of `estimate` behind `truth` from index `start`, samples (`compare`'s module docs): the
/// least-squares fit `e ≈ g x + c ẋ` (`e ≈ a x(t - τ)` to first order in `τ`: `g = a`,
/// `c = -a τ`), `τ = -c/g`, `x` the detrended truth, `ẋ` its central difference. `None` when the truth does
/// not vary or an estimate is not finite.
pub fn lag(estimate: &[f64], truth: &[f64], start: usize) -> Option<f64> {
    accumulated(ErrorAccumulator::new(), estimate, truth, start).lag()
}

/// The first index at or after `settle` seconds.
pub fn settle_index(time: &[f64], settle: f64) -> usize {
    time.iter().position(|&t| t >= settle).unwrap_or(time.len())
}

/// Errors of every judged estimate that has a truth of the same quantity, after `settle`
/// seconds; `oracle_of(method)` lists the oracle fields an estimate depends on.
pub fn signal_results(
    data: &RunData,
    settle: f64,
    oracle_of: &dyn Fn(&str) -> Vec<String>,
) -> Vec<SignalResult> {
    let start = settle_index(&data.time, settle);
    let dt = match data.time.as_slice() {
        [a, b, ..] => b - a,
        _ => 0.0,
    };
    let mut out = Vec::new();
    for c in &data.channels {
        let Source::Estimate(method) = &c.source else {
            continue;
        };
        if !is_judged(&c.quantity) {
            continue;
        }
        let Some(truth) = data.channel(&c.quantity, &Source::Truth) else {
            continue;
        };
        let acc = accumulated(ErrorAccumulator::new(), &c.values, &truth.values, start);
        let mut result = SignalResult::from_sums(&c.quantity, method, &acc, dt, oracle_of(method));
        // Not applicable where the plain NRMSE is not ([`SignalStream::finish`]).
        result.nrmse_filtered = data
            .channel(&c.quantity, &Source::TruthFiltered)
            .filter(|_| result.nrmse.is_some() && data.filtered_for.iter().any(|m| m == method))
            .and_then(|f| errors(&c.values, &f.values, start, is_kinematic(&c.quantity)).nrmse);
        if c.quantity == "external_torque" {
            let windows = impacts(&truth.values, &data.time, start);
            result.impulse_errors = impulse_errors(&c.values, &truth.values, &windows);
        }
        (result.coverage_2sigma, result.mean_std) = data
            .channel(&format!("{}.std", c.quantity), &c.source)
            .and_then(|std| coverage(&c.values, &truth.values, &std.values, start))
            .unzip();
        out.push(result);
    }
    out
}

/// One judged estimate of a [`SignalStream`]: where its values sit in the rows.
#[derive(Debug, Clone)]
struct StreamedSignal {
    quantity: String,
    method: String,
    estimate: usize,
    truth: usize,
    std: Option<usize>,
    /// Where the sums of its truth, and of its lagged truth, are: the truth's, and the
    /// slot of its own errors ([`SignalStream::truth_sums`], [`SignalStream::lagged_sums`]).
    group: usize,
    slot: usize,
    lagged: Option<(usize, usize)>,
    impulses: Option<ImpulseAccumulator>,
}

/// Column `j` of a [`SignalStream`]'s block: its first `len` rows, columns `b` apart.
fn column(columns: &[f64], j: usize, b: usize, len: usize) -> &[f64] {
    &columns[j * b..j * b + len]
}

/// Truths shared by estimates: each truth's column and sums, and the sums of its
/// estimates' errors side by side (`ranges[g]`, the slots of truth `g`'s; `signal`,
/// the signal of each slot), so that a block judges each truth once, then its
/// estimates, without a search.
#[derive(Debug, Clone, Default)]
struct SharedTruths {
    truths: Vec<(usize, TruthSums)>,
    ranges: Vec<std::ops::Range<usize>>,
    errors: Vec<ErrorSums>,
    signal: Vec<usize>,
    /// Scratch for [`extend_shared`].
    offsets: Vec<[f64; 3]>,
}

impl SharedTruths {
    /// A truth's index among these for the truth in `column` (added if new).
    fn group(&mut self, column: usize, with_lag: bool) -> usize {
        self.truths
            .iter()
            .position(|g| g.0 == column)
            .unwrap_or_else(|| {
                self.truths.push((column, TruthSums::new(with_lag)));
                self.truths.len() - 1
            })
    }

    /// Slots for `members` (signal, group), in their groups' order (each group's in the
    /// members' order); the slot of each member.
    fn place(&mut self, members: &[(usize, usize)]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..members.len()).collect();
        order.sort_by_key(|&m| members[m].1);
        self.ranges = vec![0..0; self.truths.len()];
        let mut slots = vec![0; members.len()];
        for (slot, &m) in order.iter().enumerate() {
            let range = &mut self.ranges[members[m].1];
            if range.start == range.end {
                *range = slot..slot;
            }
            range.end = slot + 1;
            slots[m] = slot;
        }
        self.errors = vec![ErrorSums::new(); members.len()];
        self.signal = order.iter().map(|&m| members[m].0).collect();
        self.offsets = vec![[0.0; 3]; MOMENTS_BLOCK];
        slots
    }

    /// `len` rows of a block (columns `b` apart): every truth, then its estimates (with
    /// their σ when `stds`).
    fn judge(
        &mut self,
        signals: &[StreamedSignal],
        truths: &[f64],
        estimates: &[f64],
        (b, len): (usize, usize),
        stds: bool,
    ) {
        let Self {
            truths: sums,
            ranges,
            errors,
            signal,
            offsets,
        } = self;
        for ((truth, sums), range) in sums.iter_mut().zip(ranges.iter()) {
            let mut members: Vec<Member<'_>> = errors[range.clone()]
                .iter_mut()
                .zip(&signal[range.clone()])
                .map(|(e, &i)| {
                    let s = &signals[i];
                    Member {
                        sums: e,
                        estimates: column(estimates, s.estimate, b, len),
                        stds: s.std.filter(|_| stds).map(|j| column(estimates, j, b, len)),
                    }
                })
                .collect();
            extend_shared(sums, column(truths, *truth, b, len), &mut members, offsets);
        }
    }
}

/// [`signal_results`] without the samples: rows of estimates, truths and lagged truths
/// go in one sample at a time and the same results come out at the end. Memory is
/// bounded by the number of signals: a block of at most [`STREAM_BLOCK`] rows (and
/// at most about [`STREAM_BUFFER`] values) waits to be judged column by column, and
/// per external torque, [`IMPULSE_BUDGET`] samples and one sum per impact once past
/// it.
#[derive(Debug, Clone)]
pub struct SignalStream {
    signals: Vec<StreamedSignal>,
    /// Each judged truth's sums, kept once for all its estimates, and theirs; and each
    /// lagged truth's.
    truth_sums: SharedTruths,
    lagged_sums: SharedTruths,
    settle: f64,
    sample_period: f64,
    samples: usize,
    first_times: [f64; 2],
    /// The rows not yet judged, by column: estimate `j` at `estimates[j * block..]`,
    /// and likewise the truths and the lagged truths; `filled` rows of `block`.
    block: usize,
    filled: usize,
    times: Vec<f64>,
    estimates: Vec<f64>,
    truths: Vec<f64>,
    filtered: Vec<f64>,
}

/// The values between a [`SignalStream`]'s columns: columns a power of two apart
/// would share cache sets, and writing a row would then evict its own columns.
const STREAM_PAD: usize = 8;

/// The most rows a [`SignalStream`] keeps before it judges them.
pub const STREAM_BLOCK: usize = 256;
/// About the most values a [`SignalStream`] keeps before it judges them (fewer rows
/// for wide rows, down to 16).
pub const STREAM_BUFFER: usize = 1 << 16;

impl SignalStream {
    /// The pairing of `estimates` (quantity, method; `<quantity>.std` a method's σ)
    /// with `truths` and the lagged `filtered` truths (for the methods `filtered_for`),
    /// as [`signal_results`] pairs channels; metrics after `settle` s of samples
    /// `sample_period` s apart.
    pub fn new(
        estimates: &[(String, String)],
        truths: &[String],
        filtered: &[String],
        filtered_for: &[String],
        settle: f64,
        sample_period: f64,
    ) -> Self {
        let position = |names: &[String], q: &str| names.iter().position(|n| n == q);
        let mut signals = Vec::new();
        let mut truth_sums = SharedTruths::default();
        let mut lagged_sums = SharedTruths::default();
        // (signal, group) of every signal, and of those judged against a lagged truth.
        let mut members = Vec::new();
        let mut lagged_members = Vec::new();
        for (j, (quantity, method)) in estimates.iter().enumerate() {
            if !is_judged(quantity) {
                continue;
            }
            let Some(truth) = position(truths, quantity) else {
                continue;
            };
            let std_name = format!("{quantity}.std");
            let filtered =
                position(filtered, quantity).filter(|_| filtered_for.iter().any(|m| m == method));
            let group = truth_sums.group(truth, true);
            members.push((signals.len(), group));
            let lagged = filtered.map(|f| {
                let g = lagged_sums.group(f, false);
                lagged_members.push((signals.len(), g));
                g
            });
            signals.push(StreamedSignal {
                quantity: quantity.clone(),
                method: method.clone(),
                estimate: j,
                truth,
                std: estimates
                    .iter()
                    .position(|(q, m)| *q == std_name && m == method),
                group,
                slot: 0,
                lagged: lagged.map(|g| (g, 0)),
                impulses: (quantity == "external_torque")
                    .then(|| ImpulseAccumulator::new(sample_period, IMPULSE_BUDGET)),
            });
        }
        for (&(i, _), slot) in members.iter().zip(truth_sums.place(&members)) {
            signals[i].slot = slot;
        }
        for (&(i, _), slot) in lagged_members
            .iter()
            .zip(lagged_sums.place(&lagged_members))
        {
            if let Some(l) = signals[i].lagged.as_mut() {
                l.1 = slot;
            }
        }
        let columns = 1 + estimates.len() + truths.len() + filtered.len();
        let block = (STREAM_BUFFER / columns).clamp(16, STREAM_BLOCK);
        Self {
            signals,
            truth_sums,
            lagged_sums,
            settle,
            sample_period,
            samples: 0,
            first_times: [f64::NAN; 2],
            block,
            filled: 0,
            times: vec![0.0; block],
            estimates: vec![0.0; (block + STREAM_PAD) * estimates.len()],
            truths: vec![0.0; (block + STREAM_PAD) * truths.len()],
            filtered: vec![0.0; (block + STREAM_PAD) * filtered.len()],
        }
    }

    /// True when some signal's impacts could not be judged in this pass only because a
    /// larger peak came after their windows were fixed
    /// ([`ImpulseAccumulator::needs_peak`]): a second pass at
    /// [`SignalStream::impulse_peaks`] judges them. Read after
    /// [`SignalStream::finish`].
    pub fn impacts_need_peaks(&self) -> bool {
        self.signals.iter().any(|s| {
            s.impulses
                .as_ref()
                .is_some_and(ImpulseAccumulator::needs_peak)
        })
    }

    /// The largest `|τ|` of each signal's truth so far, for the signals judged by their
    /// impacts (`None` for the others), in the signals' order. Read after
    /// [`SignalStream::finish`].
    pub fn impulse_peaks(&self) -> Vec<Option<f64>> {
        self.signals
            .iter()
            .map(|s| s.impulses.as_ref().map(ImpulseAccumulator::peak))
            .collect()
    }

    /// This stream, unused, with the impacts judged at the given peaks from the first
    /// sample on ([`ImpulseAccumulator::with_peak`]): for a second pass over the same
    /// run when the first could not judge them ([`SignalStream::finish`]'s notes), with
    /// the peaks [`SignalStream::impulse_peaks`] gave at its end.
    pub fn with_impulse_peaks(mut self, peaks: &[Option<f64>]) -> Self {
        for (s, peak) in self.signals.iter_mut().zip(peaks) {
            if let (Some(i), Some(peak)) = (s.impulses.as_mut(), peak) {
                *i = ImpulseAccumulator::with_peak(self.sample_period, IMPULSE_BUDGET, *peak);
            }
        }
        self
    }

    /// The next sample: its time and its rows, as long as the names
    /// [`SignalStream::new`] was given.
    ///
    /// # Panics
    /// When a row is shorter than its names.
    pub fn push(&mut self, time: f64, estimates: &[f64], truths: &[f64], filtered: &[f64]) {
        if self.samples < 2 {
            self.first_times[self.samples] = time;
        }
        self.samples += 1;
        if time < self.settle {
            return;
        }
        let (b, i) = (self.block + STREAM_PAD, self.filled);
        self.times[i] = time;
        let put = |columns: &mut [f64], row: &[f64]| {
            for (column, &v) in columns.chunks_exact_mut(b).zip(row) {
                column[i] = v;
            }
        };
        assert!(
            estimates.len() * b >= self.estimates.len(),
            "a short row of estimates"
        );
        assert!(
            truths.len() * b >= self.truths.len(),
            "a short row of truths"
        );
        assert!(
            filtered.len() * b >= self.filtered.len(),
            "a short row of lagged truths"
        );
        put(&mut self.estimates, estimates);
        put(&mut self.truths, truths);
        put(&mut self.filtered, filtered);
        self.filled += 1;
        if self.filled == self.block {
            self.judge_block();
        }
    }

    /// Judge the rows kept so far, truth by truth.
    fn judge_block(&mut self) {
        let (b, len) = (self.block + STREAM_PAD, self.filled);
        let Self {
            signals,
            truth_sums,
            lagged_sums,
            times,
            estimates,
            truths,
            filtered,
            ..
        } = self;
        truth_sums.judge(signals, truths, estimates, (b, len), true);
        lagged_sums.judge(signals, filtered, estimates, (b, len), false);
        for s in signals.iter_mut() {
            if let Some(imp) = s.impulses.as_mut() {
                let e = column(estimates, s.estimate, b, len);
                let t = column(truths, s.truth, b, len);
                for ((&time, &e), &t) in times[..len].iter().zip(e).zip(t) {
                    imp.push(time, e, t);
                }
            }
        }
        self.filled = 0;
    }

    /// The results, in the estimates' order, and what could not be computed;
    /// `oracle_of(method)` lists the oracle fields an estimate depends on.
    pub fn finish(
        &mut self,
        oracle_of: &dyn Fn(&str) -> Vec<String>,
    ) -> (Vec<SignalResult>, Vec<String>) {
        self.judge_block();
        let dt = if self.samples >= 2 {
            self.first_times[1] - self.first_times[0]
        } else {
            0.0
        };
        let mut warnings = Vec::new();
        let results = self
            .signals
            .iter()
            .map(|s| {
                let accumulator =
                    |shared: &SharedTruths, group: usize, slot: usize| ErrorAccumulator {
                        truth: shared.truths[group].1.clone(),
                        error: shared.errors[slot].clone(),
                    };
                let errors = accumulator(&self.truth_sums, s.group, s.slot);
                let mut result = SignalResult::from_sums(
                    &s.quantity,
                    &s.method,
                    &errors,
                    dt,
                    oracle_of(&s.method),
                );
                match s.impulses.as_ref().map(ImpulseAccumulator::finish) {
                    Some(Ok(v)) => result.impulse_errors = v,
                    Some(Err(why)) => {
                        warnings.push(format!("{} ({}): {why}", s.quantity, s.method))
                    }
                    None => {}
                }
                (result.coverage_2sigma, result.mean_std) = errors.coverage().unzip();
                // Not applicable where the plain NRMSE is not (a zero truth: its lagged
                // copy's RMS is no scale either).
                result.nrmse_filtered =
                    s.lagged
                        .filter(|_| result.nrmse.is_some())
                        .and_then(|(g, slot)| {
                            accumulator(&self.lagged_sums, g, slot)
                                .errors(is_kinematic(&s.quantity))
                                .nrmse
                        });
                result
            })
            .collect();
        (results, warnings)
    }
}

/// The fraction of the largest `|τ|` above which a torque sample belongs to an impact.
pub const IMPACT_THRESHOLD: f64 = 0.05;
/// The time an impact's window reaches before and after it, s: long enough to hold
/// an estimate that smears the impact (a smoother's, a low-pass's).
pub const IMPACT_MARGIN_S: f64 = 0.1;

/// The impacts of a torque record after sample `start`: the runs of samples above
/// [`IMPACT_THRESHOLD`] of the largest `|τ|`, each widened by [`IMPACT_MARGIN_S`] on both
/// sides, overlapping windows merged; `(first, end)` sample ranges. Empty when the
/// torque is not impulsive (no torque, or windows covering more than half the record:
/// a sine, noise, a step's lasting torque).
pub fn impacts(truth: &[f64], time: &[f64], start: usize) -> Vec<(usize, usize)> {
    let n = truth.len().min(time.len());
    if n < start + 3 {
        return Vec::new();
    }
    let peak = truth[start..n].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(peak.is_finite() && peak > 0.0) {
        return Vec::new();
    }
    let dt = (time[n - 1] - time[start]) / (n - 1 - start) as f64;
    let pad = (IMPACT_MARGIN_S / dt).round() as usize;
    let mut windows: Vec<(usize, usize)> = Vec::new();
    let mut k = start;
    while k < n {
        if truth[k].abs() > IMPACT_THRESHOLD * peak {
            let mut end = k;
            while end < n && truth[end].abs() > IMPACT_THRESHOLD * peak {
                end += 1;
            }
            let w = (k.saturating_sub(pad).max(start), (end + pad).min(n));
            match windows.last_mut() {
                Some(last) if w.0 <= last.1 => last.1 = w.1,
                _ => windows.push(w),
            }
            k = end;
        } else {
            k += 1;
        }
    }
    let covered: usize = windows.iter().map(|(a, b)| b - a).sum();
    if 2 * covered > n - start {
        return Vec::new();
    }
    windows
}

/// The relative error of the impulse `∫τ dt` of `estimate` against `truth` over each
/// window (uniform samples: the ratio of the sums); NaN for an impact whose truth
/// impulse is 0.
pub fn impulse_errors(estimate: &[f64], truth: &[f64], windows: &[(usize, usize)]) -> Vec<f64> {
    windows
        .iter()
        .map(|&(a, b)| {
            let b = b.min(estimate.len()).min(truth.len());
            let (mut ie, mut it) = (0.0, 0.0);
            for k in a..b {
                ie += estimate[k];
                it += truth[k];
            }
            if it != 0.0 {
                ((ie - it) / it).abs()
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// The impulse errors of one external-torque estimate in one pass (what [`impacts`] and
/// [`impulse_errors`] give on the whole record), without keeping the record.
///
/// The windows need the record's peak, known only at its end. The accumulator first
/// keeps the samples that may lie in a window: those within [`IMPACT_MARGIN_S`] of a
/// sample above [`IMPACT_THRESHOLD`] of the largest `|τ|` so far (a superset of the
/// final windows, whose threshold can only rise). Past `budget` kept samples it
/// re-thresholds at the current peak, and if half the budget still stays it fixes the
/// threshold there and sums the windows as they come. A larger peak later keeps the
/// windows exact when the higher threshold passes no summed sample above the old one
/// (the windows are the same), or when it is twenty times all before it (nothing before
/// reaches its threshold: the windows start again); otherwise the errors are not
/// computed, and [`ImpulseAccumulator::finish`] says so.
#[derive(Debug, Clone)]
pub struct ImpulseAccumulator {
    /// Samples kept on each side of a candidate (at least the final window's margin).
    pad: usize,
    budget: usize,
    samples: usize,
    peak: f64,
    first_time: f64,
    last_time: f64,
    /// The last `pad` samples not kept, (index, truth, estimate); the last samples
    /// whatever they are once the windows are summed.
    recent: std::collections::VecDeque<(usize, f64, f64)>,
    kept: Vec<(usize, f64, f64)>,
    /// Samples still to keep after the last candidate.
    tail: usize,
    sums: Option<WindowSums>,
}

/// The windows at a fixed threshold, summed as the samples come.
#[derive(Debug, Clone)]
struct WindowSums {
    peak: f64,
    threshold: f64,
    pad: usize,
    /// `(first, end, Σ estimate, Σ truth)`; `end` may lie past the record.
    closed: Vec<(usize, usize, f64, f64)>,
    open: Option<OpenWindow>,
    /// The smallest `|τ|` of the summed samples above the threshold: a higher threshold
    /// below it changes no window.
    smallest_above: f64,
    /// A larger peak came after the threshold was fixed, and moved a window.
    broken: bool,
}

#[derive(Debug, Clone, Copy)]
struct OpenWindow {
    first: usize,
    /// The next sample to add.
    next: usize,
    end: usize,
    estimate: f64,
    truth: f64,
}

/// The samples an [`ImpulseAccumulator`] keeps at most before it sums (24 bytes each).
pub const IMPULSE_BUDGET: usize = 1 << 18;

impl ImpulseAccumulator {
    /// For samples `sample_period` s apart, keeping at most `budget` samples.
    pub fn new(sample_period: f64, budget: usize) -> Self {
        let pad = if sample_period > 0.0 && sample_period.is_finite() {
            ((IMPACT_MARGIN_S / sample_period) * 1.01).ceil() as usize + 2
        } else {
            0
        };
        Self {
            pad,
            budget: budget.max(2),
            samples: 0,
            peak: 0.0,
            first_time: f64::NAN,
            last_time: f64::NAN,
            recent: std::collections::VecDeque::with_capacity(pad + 1),
            kept: Vec::new(),
            tail: 0,
            sums: None,
        }
    }

    /// For samples `sample_period` s apart whose largest `|τ|` is known to be `peak` (a
    /// first pass over the same deterministic run measured it): the windows are summed
    /// from the first sample at their final threshold, so nothing is kept but one sum per
    /// impact, and the errors are exact however the impacts come.
    pub fn with_peak(sample_period: f64, budget: usize, peak: f64) -> Self {
        let mut acc = Self::new(sample_period, budget);
        if sample_period > 0.0 && sample_period.is_finite() && peak.is_finite() && peak > 0.0 {
            acc.peak = peak;
            let pad = (IMPACT_MARGIN_S / sample_period).round() as usize;
            acc.sums = Some(WindowSums::new(peak, pad));
        }
        acc
    }

    /// True when [`ImpulseAccumulator::finish`] fails only because a larger peak came
    /// after the windows were fixed: [`ImpulseAccumulator::with_peak`] at
    /// [`ImpulseAccumulator::peak`] judges the same samples exactly.
    pub fn needs_peak(&self) -> bool {
        self.sums.as_ref().is_some_and(|s| s.broken)
    }

    /// The largest `|τ|` of the truth pushed so far (or given to
    /// [`ImpulseAccumulator::with_peak`]).
    pub fn peak(&self) -> f64 {
        self.peak
    }

    /// The next sample after the settling window: its time, the estimate and the truth.
    pub fn push(&mut self, time: f64, estimate: f64, truth: f64) {
        let k = self.samples;
        self.samples += 1;
        if k == 0 {
            self.first_time = time;
        }
        self.last_time = time;
        let entry = (k, truth, estimate);
        if let Some(s) = self.sums.as_mut() {
            let a = truth.abs();
            let mut restart = false;
            if a > s.peak {
                if self.peak <= IMPACT_THRESHOLD * a {
                    // A peak twenty times all before it: nothing before reaches the new
                    // threshold, so the windows start again, the last samples kept.
                    restart = true;
                } else if !s.broken && IMPACT_THRESHOLD * a < s.smallest_above {
                    // A higher threshold that no summed sample above the old one falls
                    // under: the windows stay as they are.
                    s.peak = a;
                    s.threshold = IMPACT_THRESHOLD * a;
                } else {
                    // Some summed sample may fall under the new threshold: its window
                    // is lost (until a peak twenty times all before it).
                    s.broken = true;
                    s.peak = a;
                }
            }
            if !restart {
                self.peak = self.peak.max(a);
                s.push(entry, &mut self.recent);
                return;
            }
            self.sums = None;
            self.kept.clear();
        }
        self.peak = self.peak.max(truth.abs());
        if truth.abs() > IMPACT_THRESHOLD * self.peak {
            self.kept.extend(self.recent.drain(..));
            self.kept.push(entry);
            self.tail = self.pad;
        } else if self.tail > 0 {
            self.kept.push(entry);
            self.tail -= 1;
        } else {
            self.recent.push_back(entry);
            if self.recent.len() > self.pad {
                self.recent.pop_front();
            }
        }
        if self.kept.len() > self.budget {
            self.prune();
        }
    }

    /// Keep only the samples within `pad` of one above the threshold at the current peak;
    /// if half the budget still stays, sum from here on.
    fn prune(&mut self) {
        let threshold = IMPACT_THRESHOLD * self.peak;
        let near = near_marks(&self.kept, threshold, self.pad);
        let mut i = 0;
        self.kept.retain(|_| {
            i += 1;
            near[i - 1]
        });
        if 2 * self.kept.len() > self.budget {
            self.start_sums();
        }
    }

    /// True once the windows are summed rather than kept.
    pub fn summing(&self) -> bool {
        self.sums.is_some()
    }

    /// The window margin in samples for the samples so far.
    fn final_pad(&self) -> usize {
        let dt = (self.last_time - self.first_time) / (self.samples - 1) as f64;
        (IMPACT_MARGIN_S / dt).round() as usize
    }

    /// Fix the threshold at the current peak: the kept samples become window sums (the
    /// last window may still be open) and the last samples the running buffer.
    fn start_sums(&mut self) {
        let n = self.samples;
        let pad = self.final_pad().min(self.pad);
        let mut s = WindowSums::new(self.peak, pad);
        let mut recent: Vec<(usize, f64, f64)> = self
            .kept
            .iter()
            .chain(self.recent.iter())
            .filter(|e| e.0 + pad >= n)
            .copied()
            .collect();
        recent.sort_by_key(|e| e.0);
        // Replay the kept samples through the summing rule: every sample a window
        // needs is among them.
        let mut ring = std::collections::VecDeque::with_capacity(pad + 1);
        let kept = std::mem::take(&mut self.kept);
        let mut previous: Option<usize> = None;
        for e in kept {
            if previous.is_some_and(|p| e.0 != p + 1) {
                ring.clear();
            }
            previous = Some(e.0);
            s.push(e, &mut ring);
        }
        self.recent = recent.into_iter().collect();
        self.sums = Some(s);
    }

    /// The relative impulse error of each impact, in time order (empty when the torque
    /// is not impulsive, as [`impacts`] decides); an error when the windows could not be
    /// kept.
    pub fn finish(&self) -> Result<Vec<f64>, String> {
        let n = self.samples;
        if n < 3 || !(self.peak.is_finite() && self.peak > 0.0) {
            return Ok(Vec::new());
        }
        let pad = self.final_pad();
        if let Some(s) = &self.sums {
            if s.broken {
                return Err(format!(
                    "a larger peak came after the impact windows were fixed (past {} samples near the peaks): the impulse errors are not computed",
                    self.budget / 2
                ));
            }
            if s.pad != pad {
                return Err("the samples' spacing changed after the impact windows were fixed: the impulse errors are not computed".to_owned());
            }
            let windows: Vec<(usize, usize, f64, f64)> = s
                .closed
                .iter()
                .copied()
                .chain(s.open.map(|w| (w.first, w.end, w.estimate, w.truth)))
                .collect();
            let covered: usize = windows.iter().map(|w| w.1.min(n) - w.0).sum();
            if 2 * covered > n {
                return Ok(Vec::new());
            }
            return Ok(windows.iter().map(|w| relative_impulse(w.2, w.3)).collect());
        }
        if pad > self.pad {
            return Err(format!(
                "the samples are {:e} s apart, wider than the sample period the impulse errors were set up for: not computed",
                (self.last_time - self.first_time) / (n - 1) as f64
            ));
        }
        let threshold = IMPACT_THRESHOLD * self.peak;
        let mut windows: Vec<(usize, usize)> = Vec::new();
        let mut j = 0;
        while j < self.kept.len() {
            let (k, t, _) = self.kept[j];
            if t.abs() <= threshold {
                j += 1;
                continue;
            }
            let mut end = j;
            while end < self.kept.len()
                && self.kept[end].0 == k + (end - j)
                && self.kept[end].1.abs() > threshold
            {
                end += 1;
            }
            let last = k + (end - j);
            let w = (k.saturating_sub(pad), (last + pad).min(n));
            match windows.last_mut() {
                Some(prev) if w.0 <= prev.1 => prev.1 = w.1,
                _ => windows.push(w),
            }
            j = end;
        }
        let covered: usize = windows.iter().map(|(a, b)| b - a).sum();
        if 2 * covered > n {
            return Ok(Vec::new());
        }
        windows
            .iter()
            .map(|&(a, b)| {
                let from = self.kept.partition_point(|e| e.0 < a);
                let to = self.kept.partition_point(|e| e.0 < b);
                if to - from != b - a {
                    return Err(format!(
                        "an impact's window (samples {a}..{b} after the settling window) was not kept whole: the impulse errors are not computed"
                    ));
                }
                let (ie, it) = self.kept[from..to]
                    .iter()
                    .fold((0.0, 0.0), |(ie, it), e| (ie + e.2, it + e.1));
                Ok(relative_impulse(ie, it))
            })
            .collect()
    }
}

/// `|∫τ̂ - ∫τ| / |∫τ|`; NaN for a zero truth impulse.
fn relative_impulse(estimate: f64, truth: f64) -> f64 {
    if truth != 0.0 {
        ((estimate - truth) / truth).abs()
    } else {
        f64::NAN
    }
}

impl WindowSums {
    /// No windows yet, at the threshold of `peak`, `pad` samples each side.
    fn new(peak: f64, pad: usize) -> Self {
        Self {
            peak,
            threshold: IMPACT_THRESHOLD * peak,
            pad,
            closed: Vec::new(),
            open: None,
            smallest_above: f64::INFINITY,
            broken: false,
        }
    }

    /// The next sample, `ring` the samples before it (at most `pad`, consecutive).
    fn push(
        &mut self,
        (k, t, e): (usize, f64, f64),
        ring: &mut std::collections::VecDeque<(usize, f64, f64)>,
    ) {
        if !self.broken && t.abs() > self.threshold {
            self.smallest_above = self.smallest_above.min(t.abs());
            match self.open.as_mut() {
                Some(w) if k.saturating_sub(self.pad) <= w.end => {
                    // The ring ends at sample k-1: its last k - next samples are the
                    // window's missing ones.
                    for r in ring.iter().rev().take(k - w.next) {
                        w.estimate += r.2;
                        w.truth += r.1;
                    }
                    w.estimate += e;
                    w.truth += t;
                    w.next = k + 1;
                    w.end = k + 1 + self.pad;
                }
                _ => {
                    if let Some(w) = self.open.take() {
                        self.closed.push((w.first, w.end, w.estimate, w.truth));
                    }
                    let first = k.saturating_sub(self.pad);
                    let mut w = OpenWindow {
                        first,
                        next: k + 1,
                        end: k + 1 + self.pad,
                        estimate: e,
                        truth: t,
                    };
                    for r in ring.iter().rev().take(k - first) {
                        w.estimate += r.2;
                        w.truth += r.1;
                    }
                    self.open = Some(w);
                }
            }
        } else if let Some(w) = self.open.as_mut()
            && k < w.end
        {
            w.estimate += e;
            w.truth += t;
            w.next = k + 1;
        }
        ring.push_back((k, t, e));
        if ring.len() > self.pad {
            ring.pop_front();
        }
    }
}

/// For each kept sample (index order), whether it lies within `pad` samples of one whose
/// `|truth|` exceeds `threshold`.
fn near_marks(kept: &[(usize, f64, f64)], threshold: f64, pad: usize) -> Vec<bool> {
    let mut near = vec![false; kept.len()];
    let mut last_above: Option<usize> = None;
    for (i, e) in kept.iter().enumerate() {
        if e.1.abs() > threshold {
            last_above = Some(e.0);
        }
        near[i] = last_above.is_some_and(|a| e.0 - a <= pad);
    }
    let mut next_above: Option<usize> = None;
    for (i, e) in kept.iter().enumerate().rev() {
        if e.1.abs() > threshold {
            next_above = Some(e.0);
        }
        near[i] |= next_above.is_some_and(|a| a - e.0 <= pad);
    }
    near
}

/// The share of samples from `start` with `|estimate - truth| ≤ 2σ`, and the mean σ;
/// `None` without samples or with a non-finite value (never a pass by default).
pub fn coverage(estimate: &[f64], truth: &[f64], std: &[f64], start: usize) -> Option<(f64, f64)> {
    let len = estimate.len().min(truth.len()).min(std.len());
    let start = start.min(len);
    let mut acc = ErrorAccumulator::without_lag();
    acc.extend(
        &estimate[start..len],
        &truth[start..len],
        Some(&std[start..len]),
    );
    acc.coverage()
}

/// Which number a bound limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Parameter relative error.
    RelError,
    /// Signal RMSE.
    Rmse,
    /// Signal NRMSE against the raw truth.
    Nrmse,
    /// Signal NRMSE against the Q-filtered truth.
    NrmseFiltered,
    /// Signal max error.
    MaxError,
    /// The largest relative impulse error over the impacts of an impulsive external
    /// torque ([`impacts`]).
    ImpulseError,
}

/// An `[expect]` bound: `"<quantity>.<method>.<metric>" = limit`, e.g.
/// `"stiffness.corrected.rel_error" = 0.01` or `"mass3.deflection.paper.nrmse" = 0.05`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bound {
    /// Quantity or parameter name (may contain dots).
    pub quantity: String,
    /// Method.
    pub method: String,
    /// Metric.
    pub metric: Metric,
}

impl Bound {
    /// Parse a bound key.
    pub fn parse(key: &str) -> Result<Self, String> {
        let parts: Vec<&str> = key.split('.').collect();
        if parts.len() < 3 || parts.iter().any(|p| p.is_empty()) {
            return Err(format!(
                "bound {key:?} must read \"<quantity>.<method>.<metric>\""
            ));
        }
        let metric = match parts[parts.len() - 1] {
            "rel_error" => Metric::RelError,
            "rmse" => Metric::Rmse,
            "nrmse" => Metric::Nrmse,
            "nrmse_filtered" => Metric::NrmseFiltered,
            "max_error" => Metric::MaxError,
            "impulse_error" => Metric::ImpulseError,
            other => {
                return Err(format!(
                    "unknown metric {other:?} in {key:?}; known: rel_error, rmse, nrmse, nrmse_filtered, max_error, impulse_error"
                ));
            }
        };
        let quantity = parts[..parts.len() - 2].join(".");
        if metric != Metric::RelError {
            let last = quantity.rsplit('.').next().unwrap_or(&quantity);
            if matches!(last, "angle" | "velocity") && quantity != "centroid.angle" {
                return Err(format!(
                    "{key:?}: mass angles and velocities are judged on the deflection from the motor: use {}.deflection or .deflection_rate (or link<i>.twist)",
                    quantity
                        .rsplit_once('.')
                        .map_or(quantity.as_str(), |(m, _)| m)
                ));
            }
            if !is_judged(&quantity) {
                return Err(format!(
                    "{key:?}: {quantity:?} is not a judged signal; known: external_torque, reflected_torque, centroid.deflection, mass<i>.deflection, mass<i>.deflection_rate, link<i>.twist, link<i>.torque"
                ));
            }
        } else if is_judged(&quantity) {
            return Err(format!(
                "{key:?}: rel_error is an identified parameter's metric, and {quantity} is an estimated signal: bound its rmse, nrmse or max_error"
            ));
        }
        Ok(Self {
            quantity,
            method: parts[parts.len() - 2].to_owned(),
            metric,
        })
    }
}

/// The outcome of one bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Expectation {
    /// The bound key.
    pub bound: String,
    /// The measured value (`null` when the run produced no such quantity).
    pub value: Option<f64>,
    /// The limit.
    pub limit: f64,
    /// `value <= limit` (false for a missing or non-finite value).
    pub pass: bool,
    /// Why there is no value, when there is none: the run did not produce the
    /// quantity, or produced it with the metric undefined (a zero or flat truth).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub absent: Option<&'static str>,
}

/// Why `b` has no value in these results ([`Expectation::absent`]).
fn absent_reason(b: &Bound, params: &[ParameterResult], signals: &[SignalResult]) -> &'static str {
    const NOT_PRODUCED: &str = "not produced by this run";
    match b.metric {
        Metric::RelError => match params
            .iter()
            .find(|p| p.name == b.quantity && p.method == b.method)
        {
            Some(_) => "undefined in this run: the truth is zero or unknown",
            None => NOT_PRODUCED,
        },
        m => match signals
            .iter()
            .find(|s| s.name == b.quantity && s.method == b.method)
        {
            None => NOT_PRODUCED,
            Some(_) => match m {
                Metric::NrmseFiltered => {
                    "undefined in this run: no lagged truth for it, or its truth is zero or flat"
                }
                Metric::ImpulseError => "undefined in this run: no impact was judged",
                _ => "undefined in this run: its truth is zero or flat, the NRMSE n/a",
            },
        },
    }
}

/// The value a bound reads from the results.
pub fn bound_value(b: &Bound, params: &[ParameterResult], signals: &[SignalResult]) -> Option<f64> {
    match b.metric {
        Metric::RelError => params
            .iter()
            .find(|p| p.name == b.quantity && p.method == b.method)
            .and_then(|p| p.rel_error),
        m => signals
            .iter()
            .find(|s| s.name == b.quantity && s.method == b.method)
            .and_then(|s| match m {
                Metric::Rmse => Some(s.rmse),
                Metric::Nrmse => s.nrmse,
                Metric::NrmseFiltered => s.nrmse_filtered,
                Metric::MaxError => Some(s.max_error),
                Metric::ImpulseError => s.worst_impulse_error(),
                Metric::RelError => None,
            }),
    }
}

/// Evaluate every bound against the results.
pub fn check(
    expect: &[(String, f64)],
    params: &[ParameterResult],
    signals: &[SignalResult],
) -> Vec<Expectation> {
    expect
        .iter()
        .map(|(key, limit)| {
            let bound = Bound::parse(key).ok();
            let value = bound.as_ref().and_then(|b| bound_value(b, params, signals));
            let pass = value.is_some_and(|v| v.is_finite() && v <= *limit);
            let absent = match (&bound, value) {
                (_, Some(_)) => None,
                (Some(b), None) => Some(absent_reason(b, params, signals)),
                (None, None) => Some("not produced by this run"),
            };
            Expectation {
                bound: key.clone(),
                value,
                limit: *limit,
                pass,
                absent,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    // The two-pass definitions the one-pass accumulator replaced, kept as the reference
    // it is checked against.
    fn two_pass_errors(estimate: &[f64], truth: &[f64], start: usize, detrend: bool) -> Errors {
        let n = estimate.len().min(truth.len());
        let start = start.min(n);
        let count = (n - start).max(1) as f64;
        let t = &truth[start..n];
        let line = if detrend {
            trend(t)
        } else {
            vec![0.0; t.len()]
        };
        let (mut se, mut st, mut sd, mut max) = (0.0, 0.0, 0.0, 0.0_f64);
        let mut finite = true;
        for k in start..n {
            let e = estimate[k] - truth[k];
            finite &= e.is_finite();
            se += e * e;
            st += truth[k] * truth[k];
            let d = truth[k] - line[k - start];
            sd += d * d;
            max = max.max(e.abs());
        }
        let rmse = (se / count).sqrt();
        let rms = (st / count).sqrt();
        let norm = (sd / count).sqrt();
        let ratio = normaliser(rms, norm);
        Errors {
            rmse: if finite { rmse } else { f64::NAN },
            nrmse: ratio(if finite { rmse } else { f64::NAN }),
            max_error: if finite { max } else { f64::NAN },
            baseline_nrmse: ratio(rms),
        }
    }
    fn two_pass_lag(estimate: &[f64], truth: &[f64], start: usize) -> Option<f64> {
        let n = estimate.len().min(truth.len());
        if start >= n || n - start < 8 {
            return None;
        }
        let (e, t) = (&estimate[start..n], &truth[start..n]);
        if !e.iter().chain(t).all(|x| x.is_finite()) {
            return None;
        }
        // Detrend both with the truth's line (a drift common to both is not a lag).
        let line = trend(t);
        let x: Vec<f64> = t.iter().zip(&line).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = e.iter().zip(&line).map(|(a, b)| a - b).collect();
        let (mut sxx, mut sxd, mut sdd, mut sxy, mut sdy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 1..x.len() - 1 {
            let d = 0.5 * (x[k + 1] - x[k - 1]);
            sxx += x[k] * x[k];
            sxd += x[k] * d;
            sdd += d * d;
            sxy += x[k] * y[k];
            sdy += d * y[k];
        }
        let det = sxx * sdd - sxd * sxd;
        if !(sdd > 0.0 && det > 1e-12 * sxx * sdd) {
            return None;
        }
        // [sxx sxd; sxd sdd] [g; c] = [sxy; sdy]: e ≈ g x + c ẋ, and for e = a x(t - τ),
        // g ≈ a, c ≈ -a τ (exactly a cos ωτ and -a sin(ωτ)/ω for a sine): τ = -c/g.
        let g = (sdd * sxy - sxd * sdy) / det;
        let c = (sxx * sdy - sxd * sxy) / det;
        (g > 0.0).then(|| -c / g)
    }

    /// The accumulator against the two-pass definitions on signals that make a naive
    /// one-pass sum lose digits: a large offset, a steep ramp, a small oscillation, a
    /// lagged and noisy estimate, several start indices and lengths.
    /// (1e-7: at an offset 2·10⁹ times the oscillation the two-pass sums themselves
    /// carry errors of that order.)
    #[test]
    fn one_pass_errors_and_lag_match_the_two_pass_definitions() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..42 {
            // Two long cases: past the re-fit at 2¹⁶ samples.
            let n = if case >= 40 {
                140_001
            } else {
                rng.random_range(8..5000)
            };
            let offset = [0.0, 1e3, -4e4][case % 3];
            let ramp = [0.0, 1e-2, -3.0][case % 3] / n as f64;
            let amp = [1.0, 1e-3, 2e-5][case / 3 % 3];
            let w = rng.random_range(0.001..0.5);
            let delay = rng.random_range(0.0..5.0);
            let truth: Vec<f64> = (0..n)
                .map(|k| offset + ramp * k as f64 * 1e3 + amp * (w * k as f64).sin())
                .collect();
            let estimate: Vec<f64> = (0..n)
                .map(|k| {
                    offset
                        + ramp * k as f64 * 1e3
                        + 0.9 * amp * (w * (k as f64 - delay)).sin()
                        + amp * 1e-2 * rng.random_range(-1.0..1.0)
                })
                .collect();
            let start = [0, 3, n / 2][case % 3].min(n);
            for detrend in [false, true] {
                let (a, b) = (
                    errors(&estimate, &truth, start, detrend),
                    two_pass_errors(&estimate, &truth, start, detrend),
                );
                let close = |x: f64, y: f64, tol: f64| (x - y).abs() <= tol * y.abs().max(1e-300);
                assert!(close(a.rmse, b.rmse, 1e-12), "case {case}: {a:?} {b:?}");
                // Keeping the lag's moments does not change the errors.
                let with_lag = accumulated(ErrorAccumulator::new(), &estimate, &truth, start);
                assert_eq!(with_lag.errors(detrend), a, "case {case}");
                let no_lag = accumulated(ErrorAccumulator::without_lag(), &estimate, &truth, start);
                assert_eq!(no_lag.lag(), None, "case {case}");
                assert_eq!(a.max_error, b.max_error);
                match (a.nrmse, b.nrmse) {
                    (Some(x), Some(y)) => assert!(close(x, y, 1e-7), "case {case}: {x} {y}"),
                    (x, y) => assert_eq!(x, y, "case {case}"),
                }
                match (a.baseline_nrmse, b.baseline_nrmse) {
                    (Some(x), Some(y)) => assert!(close(x, y, 1e-7), "case {case}: {x} {y}"),
                    (x, y) => assert_eq!(x, y, "case {case}"),
                }
            }
            match (
                lag(&estimate, &truth, start),
                two_pass_lag(&estimate, &truth, start),
            ) {
                (Some(x), Some(y)) => assert!(
                    (x - y).abs() <= 1e-7 * y.abs().max(1.0),
                    "case {case}: {x} {y}"
                ),
                (x, y) => assert_eq!(x, y, "case {case}"),
            }
        }
    }

    /// The one-pass impulse errors against [`impacts`] and [`impulse_errors`] on the
    /// whole record: pulses of random heights and widths on a noise floor (a late tall
    /// pulse raises the threshold after the early ones were kept), a sine (not
    /// impulsive: no impacts), and a budget too small to keep the impacts (an error).
    #[test]
    fn one_pass_impulse_errors_match_the_whole_record() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let dt = 1e-3;
        let (mut judged, mut summed, mut refused) = (0, 0, 0);
        for case in 0..30 {
            let n = rng.random_range(500..8000);
            let start = rng.random_range(0..200);
            let mut truth: Vec<f64> = (0..n).map(|_| 0.01 * rng.random_range(-1.0..1.0)).collect();
            for _ in 0..rng.random_range(1..5) {
                let at = rng.random_range(0..n);
                let width = rng.random_range(1..60);
                let height = rng.random_range(-20.0..20.0) * if case % 2 == 0 { 1.0 } else { 0.1 };
                for v in truth.iter_mut().skip(at).take(width) {
                    *v += height;
                }
            }
            if case % 7 == 0 {
                truth = (0..n).map(|k| (k as f64 * 0.01).sin()).collect();
            }
            let estimate: Vec<f64> = truth
                .iter()
                .map(|t| 0.9 * t + 0.02 * rng.random_range(-1.0..1.0))
                .collect();
            let time: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
            let windows = impacts(&truth, &time, start);
            let whole = impulse_errors(&estimate, &truth, &windows);
            // The budget as shipped (everything kept), and one so small that the
            // windows are summed early: the same numbers, or (a larger peak after the
            // threshold was fixed) a refusal.
            for budget in [IMPULSE_BUDGET, 256] {
                let mut acc = ImpulseAccumulator::new(dt, budget);
                for k in start..n {
                    acc.push(time[k], estimate[k], truth[k]);
                }
                // A second pass at the peak the first one measured: exact whatever the
                // first pass did, with one sum per impact kept.
                let mut second = ImpulseAccumulator::with_peak(dt, budget, acc.peak());
                assert!(second.summing());
                for k in start..n {
                    second.push(time[k], estimate[k], truth[k]);
                }
                let two_pass = second.finish().unwrap();
                assert_eq!(two_pass.len(), whole.len(), "case {case}, budget {budget}");
                for (a, b) in two_pass.iter().zip(&whole) {
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs().max(1e-3),
                        "case {case}, budget {budget}, second pass: {a} {b}"
                    );
                }
                let one_pass = match acc.finish() {
                    Ok(v) => v,
                    Err(e) if budget == 256 => {
                        assert!(e.contains("larger peak"), "case {case}: {e}");
                        assert!(acc.needs_peak(), "case {case}");
                        refused += 1;
                        continue;
                    }
                    Err(e) => panic!("case {case}: {e}"),
                };
                summed += usize::from(budget == 256 && acc.summing());
                assert!(
                    !acc.needs_peak(),
                    "case {case}: judged, yet asks for a peak"
                );
                assert_eq!(one_pass.len(), whole.len(), "case {case}, budget {budget}");
                for (a, b) in one_pass.iter().zip(&whole) {
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs().max(1e-3),
                        "case {case}, budget {budget}: {a} {b}"
                    );
                }
            }
            if case % 7 == 0 {
                assert!(whole.is_empty());
            }
            judged += whole.len();
        }
        assert!(judged > 20, "{judged} impacts judged");
        assert!(
            summed >= 3 && refused > 0,
            "{summed} summed, {refused} refused"
        );
        // Fourteen near-equal impacts, far more samples near them than the budget: summed,
        // every impact judged as on the whole record.
        let n = 9000;
        let truth: Vec<f64> = (0..n)
            .map(|k| {
                if k % 600 < 30 && k > 500 {
                    1.0 + 0.001 * (k % 7) as f64
                } else {
                    0.0
                }
            })
            .collect();
        let estimate: Vec<f64> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| 0.8 * t + 1e-3 * (k % 5) as f64)
            .collect();
        let time: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let whole = impulse_errors(&estimate, &truth, &impacts(&truth, &time, 0));
        let mut acc = ImpulseAccumulator::new(dt, 256);
        for k in 0..n {
            acc.push(time[k], estimate[k], truth[k]);
        }
        assert!(acc.summing());
        let one_pass = acc.finish().unwrap();
        assert!(one_pass.len() > 10, "{one_pass:?}");
        assert_eq!(one_pass.len(), whole.len());
        for (a, b) in one_pass.iter().zip(&whole) {
            assert!((a - b).abs() < 1e-12, "{a} {b}");
        }
        // A long pulse and a budget smaller than its window: summed, exact.
        let truth: Vec<f64> = (0..5000)
            .map(|k| if (1000..3000).contains(&k) { 1.0 } else { 0.0 })
            .collect();
        let estimate: Vec<f64> = truth.iter().map(|t| 1.1 * t).collect();
        let mut acc = ImpulseAccumulator::new(dt, 500);
        for k in 0..truth.len() {
            acc.push(k as f64 * dt, estimate[k], truth[k]);
        }
        let e = acc.finish().unwrap();
        assert_eq!(e.len(), 1);
        assert!((e[0] - 0.1).abs() < 1e-9, "{e:?}");
        // After the windows were fixed, a taller pulse than a first one that ramps up
        // from 0 to 1 in 100 samples and stays: 1.005 (the new threshold passes no sample above the old one: the
        // windows stand); ten times taller (the ramp's window at the new threshold is
        // lost: refused); fifty times (the ramp is under 5 % of it: the windows start
        // again). Where it answers, the whole record agrees.
        // Last, ten times and then 250 times: refused at the first, exact again at the
        // second (twenty times all before it).
        for (height, later, refused) in [
            (1.005, 0.0, false),
            (10.0, 0.0, true),
            (50.0, 0.0, false),
            (10.0, 250.0, false),
        ] {
            let t: Vec<f64> = (0..8000)
                .map(|k| match k {
                    1000..3000 => ((k - 1000) as f64 / 100.0).min(1.0),
                    0..5000 => 0.0,
                    6000..6010 => height,
                    7000..7005 => later,
                    _ => 0.0,
                })
                .collect();
            let e: Vec<f64> = t.iter().map(|x| 0.7 * x).collect();
            let time: Vec<f64> = (0..t.len()).map(|k| k as f64 * dt).collect();
            let mut acc = ImpulseAccumulator::new(dt, 500);
            for k in 0..t.len() {
                acc.push(time[k], e[k], t[k]);
            }
            match acc.finish() {
                Err(why) => assert!(refused && why.contains("not computed"), "{height}: {why}"),
                Ok(v) => {
                    assert!(!refused, "{height}: {v:?}");
                    let whole = impulse_errors(&e, &t, &impacts(&t, &time, 0));
                    assert_eq!(v.len(), whole.len());
                    for (a, b) in v.iter().zip(&whole) {
                        assert!((a - b).abs() < 1e-12, "{height}: {a} {b}");
                    }
                }
            }
        }
    }

    /// A NaN anywhere after the start makes every error NaN and the lag unknown, however
    /// the samples are pushed.
    #[test]
    fn a_nan_poisons_the_one_pass_errors() {
        let t: Vec<f64> = (0..100).map(|k| (k as f64 * 0.1).sin()).collect();
        let mut e = t.clone();
        e[60] = f64::NAN;
        let r = errors(&e, &t, 10, true);
        assert!(r.rmse.is_nan() && r.max_error.is_nan() && r.nrmse.unwrap().is_nan());
        assert_eq!(lag(&e, &t, 10), None);
        assert!(!errors(&e, &t, 61, true).rmse.is_nan());
    }

    #[test]
    fn nrmse_of_a_scaled_signal_is_the_scale_error_and_zero_scores_one() {
        let t: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        let e: Vec<f64> = t.iter().map(|x| 1.1 * x).collect();
        let r = errors(&e, &t, 0, false);
        assert!((r.nrmse.unwrap() - 0.1).abs() < 1e-12);
        assert!((r.max_error - 0.1).abs() < 1e-3);
        assert!((r.baseline_nrmse.unwrap() - 1.0).abs() < 1e-12);
        let zero = errors(&vec![0.0; 1000], &t, 0, false);
        assert!((zero.nrmse.unwrap() - 1.0).abs() < 1e-12);
    }

    /// A drifting truth: the detrended normaliser is the oscillation's RMS, not the
    /// drift's, so an error the size of the oscillation scores about 1, not 0.01.
    #[test]
    fn kinematic_nrmse_normalises_by_the_detrended_truth() {
        let t: Vec<f64> = (0..2000)
            .map(|k| 0.05 * k as f64 + 0.01 * (k as f64 * 0.05).sin())
            .collect();
        let e: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, x)| x - 0.01 * (k as f64 * 0.05).sin())
            .collect();
        let raw = errors(&e, &t, 0, false).nrmse.unwrap();
        let det = errors(&e, &t, 0, true);
        assert!(raw < 1e-3, "{raw}");
        assert!((det.nrmse.unwrap() - 1.0).abs() < 0.05, "{det:?}");
        assert!(det.baseline_nrmse.unwrap() > 100.0);
    }

    #[test]
    fn impacts_are_found_widened_merged_and_judged_by_their_impulse() {
        let dt = 1e-3;
        let time: Vec<f64> = (0..4000).map(|k| k as f64 * dt).collect();
        let mut truth = vec![0.0; 4000];
        // Two pulses 150 ms apart (their 100 ms margins overlap: one window), one apart.
        for k in 1000..1010 {
            truth[k] = 2.0;
        }
        for k in 1160..1170 {
            truth[k] = -1.0;
        }
        for k in 3000..3050 {
            truth[k] = 0.5;
        }
        let w = impacts(&truth, &time, 100);
        assert_eq!(w, vec![(900, 1270), (2900, 3150)]);
        // An estimate smeared over 60 ms keeps the impulse; one 10 % low is 10 % off.
        let mut est = vec![0.0; 4000];
        for k in 2980..3100 {
            est[k] = 0.5 * 50.0 / 120.0;
        }
        let e = impulse_errors(&est, &truth, &w);
        assert!((e[1]).abs() < 1e-12, "{e:?}");
        let scaled: Vec<f64> = truth.iter().map(|t| 0.9 * t).collect();
        let e = impulse_errors(&scaled, &truth, &w);
        assert!(e.iter().all(|x| (x - 0.1).abs() < 1e-12), "{e:?}");
        // A sine is not impulsive.
        let sine: Vec<f64> = time.iter().map(|t| (2.0 * t).sin()).collect();
        assert!(impacts(&sine, &time, 0).is_empty());
        assert!(impacts(&[0.0; 10], &time[..10], 0).is_empty());
    }

    #[test]
    fn coverage_counts_the_errors_inside_two_sigma() {
        let truth = [0.0; 6];
        let est = [0.0, 0.5, 1.0, 2.0, 2.5, -3.0];
        let std = [1.0; 6];
        // From sample 1: 0.5, 1.0, 2.0 inside; 2.5 and -3.0 outside.
        let (c, m) = coverage(&est, &truth, &std, 1).unwrap();
        assert!(
            (c - 0.6).abs() < 1e-12 && (m - 1.0).abs() < 1e-12,
            "{c} {m}"
        );
        // A σ twice too small halves what is inside.
        let (c, _) = coverage(&est, &truth, &[0.5; 6], 1).unwrap();
        assert!((c - 0.4).abs() < 1e-12, "{c}");
        assert!(coverage(&est, &truth, &[f64::NAN; 6], 0).is_none());
        assert!(coverage(&est, &truth, &std, 6).is_none());
    }

    #[test]
    fn zero_truth_is_not_applicable_and_nan_never_passes() {
        let r = errors(&[1.0, 2.0], &[0.0, 0.0], 0, false);
        assert_eq!(r.nrmse, None);
        assert_eq!(r.baseline_nrmse, None);
        let nan = errors(&[1.0, f64::NAN, 0.0], &[1.0, 1.0, 1.0], 0, false);
        assert!(nan.rmse.is_nan() && nan.max_error.is_nan() && nan.nrmse.unwrap().is_nan());
        let s = SignalResult {
            name: "external_torque".into(),
            method: "paper".into(),
            rmse: nan.rmse,
            nrmse: nan.nrmse,
            max_error: nan.max_error,
            nrmse_filtered: None,
            baseline: "zero",
            baseline_nrmse: Some(1.0),
            skill: None,
            coverage_2sigma: None,
            mean_std: None,
            impulse_errors: Vec::new(),
            lag_s: None,
            oracle: Vec::new(),
        };
        for metric in ["rmse", "nrmse", "max_error"] {
            let r = check(
                &[(format!("external_torque.paper.{metric}"), 1e9)],
                &[],
                std::slice::from_ref(&s),
            );
            assert!(!r[0].pass, "{metric}");
        }
        // Nothing after the settling window: no error is zero, every bound fails.
        let none = errors(&[1.0, 2.0], &[1.0, 2.0], 2, false);
        assert!(none.rmse.is_nan() && none.max_error.is_nan() && none.nrmse.unwrap().is_nan());
        let mut p = ParameterResult::new("stiffness", "paper", Some(1.0), f64::NAN, None);
        assert!(p.rel_error.unwrap().is_nan());
        p.set_truth(Some(0.0));
        assert_eq!(p.rel_error, None);
    }

    /// A truth flat at rounding level has no NRMSE (it would be 1e10 %): a static
    /// deflection with 1e-14 of wobble. One that varies, however small against its
    /// offset, keeps it, and so does an estimate however far off (a diverging one).
    #[test]
    fn a_flat_truth_has_no_nrmse_and_a_varying_one_keeps_it() {
        let n = 2000;
        let wobble = |k: usize, a: f64| a * (k as f64 * 0.37).sin();
        let settled: Vec<f64> = (0..n).map(|k| 2.8e-3 + wobble(k, 7e-14)).collect();
        let estimate: Vec<f64> = settled.iter().map(|t| t + 4.5e-5).collect();
        let e = errors(&estimate, &settled, 0, true);
        assert_eq!((e.nrmse, e.baseline_nrmse), (None, None), "{e:?}");
        assert!((e.rmse - 4.5e-5).abs() < 1e-12, "the RMSE stays: {e:?}");
        // Varying at 1e-6 of its offset (well above rounding): judged.
        let small: Vec<f64> = (0..n).map(|k| 2.8e-3 + wobble(k, 2.8e-9)).collect();
        let e = errors(&estimate, &small, 0, true);
        let nrmse = e.nrmse.expect("a varying truth has an NRMSE");
        assert!(
            (nrmse / (4.5e-5 / (2.8e-9 / 2f64.sqrt())) - 1.0).abs() < 0.01,
            "{e:?}"
        );
        // A diverging estimate of a truth that varies: its NRMSE (4e14) is said.
        let truth: Vec<f64> = (0..n).map(|k| wobble(k, 3.7e-4)).collect();
        let diverged: Vec<f64> = truth.iter().map(|t| t + 1e11).collect();
        let nrmse = errors(&diverged, &truth, 0, true).nrmse.expect("judged");
        assert!(nrmse > 1e14, "{nrmse}");
        // A truth at rounding level throughout is no flatter than itself: kept.
        let rate: Vec<f64> = (0..n).map(|k| wobble(k, 1.8e-11)).collect();
        let noisy: Vec<f64> = (0..n).map(|k| rate[k] + wobble(k * 7 + 1, 5e-3)).collect();
        assert!(errors(&noisy, &rate, 0, true).nrmse.is_some());
    }

    /// A truth that is zero after the settling window has no NRMSE, and none against its
    /// lagged copy either, however small that copy's RMS is (a torque that died out:
    /// the ratio would be any size).
    #[test]
    fn a_zero_truth_has_no_nrmse_against_its_lagged_copy() {
        let name = |s: &str| vec![s.to_owned()];
        let mut stream = SignalStream::new(
            &[("external_torque".to_owned(), "paper".to_owned())],
            &name("external_torque"),
            &name("external_torque"),
            &name("paper"),
            0.0,
            1e-3,
        );
        for k in 0..200 {
            let decaying = 1e-30 * (-(k as f64)).exp2();
            stream.push(k as f64 * 1e-3, &[0.1], &[0.0], &[decaying]);
        }
        let (results, _) = stream.finish(&|_| Vec::new());
        assert_eq!(results[0].nrmse, None);
        assert_eq!(results[0].nrmse_filtered, None);
        assert!((results[0].rmse - 0.1).abs() < 1e-15);
    }

    /// A steep ramp with a small sine on it, and three estimates of it: its sine two
    /// samples late, scaled with noise, and one that turns NaN near the end (after a
    /// re-fit at 2¹⁶).
    fn ramp_and_estimates(n: usize) -> (Vec<f64>, [Vec<f64>; 3], Vec<f64>) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let truth: Vec<f64> = (0..n)
            .map(|k| 3e3 + 0.02 * k as f64 + 1e-3 * (0.01 * k as f64).sin())
            .collect();
        let late: Vec<f64> = (0..n)
            .map(|k| 3e3 + 0.02 * k as f64 + 1e-3 * (0.01 * (k as f64 - 2.0)).sin())
            .collect();
        let noisy: Vec<f64> = truth
            .iter()
            .map(|t| t * (1.0 + 1e-9 * rng.random_range(-1.0..1.0)))
            .collect();
        let mut poisoned = noisy.clone();
        poisoned[n - 5] = f64::NAN;
        let std: Vec<f64> = (0..n).map(|k| 1e-6 * (1.0 + (k % 7) as f64)).collect();
        (truth, [late, noisy, poisoned], std)
    }

    /// `extend` over any split of the samples is pushing them one at a time, bit for
    /// bit: its runs end where the sample count says, not where a slice does.
    #[test]
    fn extending_in_any_chunks_is_pushing_one_at_a_time() {
        let n = 70_001;
        let (truth, [late, noisy, _], std) = ramp_and_estimates(n);
        for estimate in [&late, &noisy] {
            let mut one = ErrorAccumulator::new();
            for k in 0..n {
                one.push_with_std(estimate[k], truth[k], std[k]);
            }
            for chunk in [1, 2, 3, 127, 128, 129, 1000, 65_537, n] {
                let mut chunked = ErrorAccumulator::new();
                for ((e, t), s) in estimate
                    .chunks(chunk)
                    .zip(truth.chunks(chunk))
                    .zip(std.chunks(chunk))
                {
                    chunked.extend(e, t, Some(s));
                }
                assert_eq!(chunked, one, "chunks of {chunk}");
            }
            assert!(one.lag().is_some());
        }
    }

    /// The stream keeps a truth's sums once for all its estimates: each estimate's
    /// results are those of its own accumulator over the same samples, bit for bit
    /// (lag, coverage, the NRMSE against a lagged truth), and a NaN in one estimate
    /// leaves the others of its truth judged.
    #[test]
    fn a_shared_truth_judges_each_estimate_as_its_own_accumulator() {
        let n = 70_001;
        let (truth, estimates, std) = ramp_and_estimates(n);
        let lagged: Vec<f64> = (0..n).map(|k| truth[k.saturating_sub(3)]).collect();
        let q = |s: &str| s.to_owned();
        let names = [
            (q("mass1.deflection"), q("paper")),
            (q("mass1.deflection"), q("kalman")),
            (q("mass1.deflection.std"), q("kalman")),
            (q("mass1.deflection"), q("rigid")),
        ];
        let mut stream = SignalStream::new(
            &names,
            &[q("mass1.deflection")],
            &[q("mass1.deflection")],
            &[q("paper"), q("kalman")],
            0.0,
            1e-3,
        );
        for k in 0..n {
            let row = [estimates[0][k], estimates[1][k], std[k], estimates[2][k]];
            stream.push(k as f64 * 1e-3, &row, &[truth[k]], &[lagged[k]]);
        }
        let (results, _) = stream.finish(&|_| Vec::new());
        assert_eq!(results.len(), 3);
        for (r, (estimate, stds)) in results.iter().zip([
            (&estimates[0], None),
            (&estimates[1], Some(&std)),
            (&estimates[2], None),
        ]) {
            let mut own = ErrorAccumulator::new();
            own.extend(estimate, &truth, stds.map(Vec::as_slice));
            let e = own.errors(true);
            // Bit for bit, NaN included.
            let bits =
                |x: f64, y: Option<f64>, z: f64| (x.to_bits(), y.map(f64::to_bits), z.to_bits());
            assert_eq!(
                bits(r.rmse, r.nrmse, r.max_error),
                bits(e.rmse, e.nrmse, e.max_error),
                "{}",
                r.method
            );
            assert_eq!(r.lag_s, own.lag().map(|l| l * 1e-3), "{}", r.method);
            assert_eq!(r.coverage_2sigma, own.coverage().map(|c| c.0));
            let mut against_lagged = ErrorAccumulator::without_lag();
            against_lagged.extend(estimate, &lagged, None);
            let filtered = (r.method != "rigid")
                .then(|| against_lagged.errors(true).nrmse)
                .flatten();
            assert_eq!(r.nrmse_filtered, filtered, "{}", r.method);
        }
        // And the definition's: the stream's lag is the two-pass fit's, two samples.
        let want = two_pass_lag(&estimates[0], &truth, 0).expect("a lag") * 1e-3;
        assert!((want / 2e-3 - 1.0).abs() < 1e-3, "{want}");
        assert!(
            results[0]
                .lag_s
                .is_some_and(|l| (l / want - 1.0).abs() < 1e-7),
            "{:?} against {want}",
            results[0].lag_s
        );
        assert!(results[1].coverage_2sigma.is_some());
        assert!(results[2].rmse.is_nan() && results[2].lag_s.is_none());
    }

    #[test]
    fn bound_keys_split_quantity_method_metric() {
        let b = Bound::parse("mass3.deflection.paper.nrmse").unwrap();
        assert_eq!(
            (b.quantity.as_str(), b.method.as_str(), b.metric),
            ("mass3.deflection", "paper", Metric::Nrmse)
        );
        assert!(Bound::parse("stiffness.rel_error").is_err());
        assert!(
            Bound::parse("k.paper.nrmsee")
                .unwrap_err()
                .contains("unknown metric")
        );
        assert!(
            Bound::parse("mass3.angle.paper.nrmse")
                .unwrap_err()
                .contains("deflection")
        );
        assert!(Bound::parse("link2.twist.kalman.rmse").is_ok());
    }

    #[test]
    fn a_missing_quantity_fails_its_bound() {
        let r = check(&[("external_torque.kalman.nrmse".into(), 0.1)], &[], &[]);
        assert!(!r[0].pass);
        assert_eq!(r[0].value, None);
    }
}
