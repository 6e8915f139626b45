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
//! ("n/a") when that RMS is zero; max error; where a lagged truth exists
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
    /// RMSE / RMS of the (detrended) truth; `null` when that is zero.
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
    /// RMSE / normaliser (`None` for a zero normaliser).
    pub nrmse: Option<f64>,
    /// Largest absolute error (NaN when any error is not finite).
    pub max_error: f64,
    /// The zero estimate's NRMSE (`RMS(truth)/normaliser`).
    pub baseline_nrmse: Option<f64>,
}

/// RMSE, NRMSE, max error and the zero baseline of `estimate` against `truth` from index
/// `start`; `detrend`: normalise by the RMS of the detrended truth (module docs).
pub fn errors(estimate: &[f64], truth: &[f64], start: usize, detrend: bool) -> Errors {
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
    let ratio = |x: f64| (norm > 0.0 && norm.is_finite()).then(|| x / norm);
    Errors {
        rmse: if finite { rmse } else { f64::NAN },
        nrmse: ratio(if finite { rmse } else { f64::NAN }),
        max_error: if finite { max } else { f64::NAN },
        baseline_nrmse: ratio(rms),
    }
}

/// Lag of `estimate` behind `truth` from index `start`, samples (`compare`'s module docs): the
/// least-squares fit `e ≈ g x + c ẋ` (`e ≈ a x(t - τ)` to first order in `τ`: `g = a`,
/// `c = -a τ`), `τ = -c/g`, `x` the detrended truth, `ẋ` its central difference. `None` when the truth does
/// not vary or an estimate is not finite.
pub fn lag(estimate: &[f64], truth: &[f64], start: usize) -> Option<f64> {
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
        let detrend = is_kinematic(&c.quantity);
        let e = errors(&c.values, &truth.values, start, detrend);
        let nrmse_filtered = data
            .channel(&c.quantity, &Source::TruthFiltered)
            .filter(|_| data.filtered_for.iter().any(|m| m == method))
            .and_then(|f| errors(&c.values, &f.values, start, detrend).nrmse);
        let skill = match (e.nrmse, e.baseline_nrmse) {
            (Some(n), Some(b)) if b > 0.0 => Some(1.0 - n / b),
            _ => None,
        };
        let impulse_errors = if c.quantity == "external_torque" {
            let windows = impacts(&truth.values, &data.time, start);
            impulse_errors(&c.values, &truth.values, &windows)
        } else {
            Vec::new()
        };
        let (coverage_2sigma, mean_std) = data
            .channel(&format!("{}.std", c.quantity), &c.source)
            .and_then(|std| coverage(&c.values, &truth.values, &std.values, start))
            .unzip();
        out.push(SignalResult {
            name: c.quantity.clone(),
            method: method.clone(),
            rmse: e.rmse,
            nrmse: e.nrmse,
            max_error: e.max_error,
            nrmse_filtered,
            baseline: "zero",
            baseline_nrmse: e.baseline_nrmse,
            skill,
            coverage_2sigma,
            mean_std,
            impulse_errors,
            lag_s: lag(&c.values, &truth.values, start).map(|l| l * dt),
            oracle: oracle_of(method),
        });
    }
    out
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

/// The share of samples from `start` with `|estimate - truth| ≤ 2σ`, and the mean σ;
/// `None` without samples or with a non-finite value (never a pass by default).
pub fn coverage(estimate: &[f64], truth: &[f64], std: &[f64], start: usize) -> Option<(f64, f64)> {
    let n = estimate.len().min(truth.len()).min(std.len());
    if start >= n {
        return None;
    }
    let (mut inside, mut sum) = (0usize, 0.0);
    for k in start..n {
        let (e, s) = (estimate[k] - truth[k], std[k]);
        if !(e.is_finite() && s.is_finite()) {
            return None;
        }
        inside += usize::from(e.abs() <= 2.0 * s);
        sum += s;
    }
    let count = (n - start) as f64;
    Some((inside as f64 / count, sum / count))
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
                    "{key:?}: {quantity:?} is not a judged signal; known: external_torque, reflected_torque, centroid.deflection, mass<i>.deflection, mass<i>.deflection_rate, link<i>.twist"
                ));
            }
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
            let value = Bound::parse(key)
                .ok()
                .and_then(|b| bound_value(&b, params, signals));
            let pass = value.is_some_and(|v| v.is_finite() && v <= *limit);
            Expectation {
                bound: key.clone(),
                value,
                limit: *limit,
                pass,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let mut p = ParameterResult::new("stiffness", "paper", Some(1.0), f64::NAN, None);
        assert!(p.rel_error.unwrap().is_nan());
        p.set_truth(Some(0.0));
        assert_eq!(p.rel_error, None);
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
