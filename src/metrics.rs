//! Error metrics against the simulator's ground truth, and `[expect]` bounds.
//!
//! Signals: RMSE, NRMSE (RMSE / RMS of the truth) and max error over the
//! samples after the settling window; where a Q-filtered truth exists
//! (`Source::TruthFiltered`), also the NRMSE against it. Parameters: relative
//! error `|estimate - truth| / |truth|`.

use serde::Serialize;

use crate::channels::{RunData, Source};

/// One identified parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterResult {
    /// Parameter name (`stiffness`, `damping`, `inertia_mismatch`, `ripple6_cos`, ...).
    pub name: String,
    /// Method (`paper`, `corrected`, `identified`, ...).
    pub method: String,
    /// True value, when the truth is known.
    pub truth: Option<f64>,
    /// Estimate.
    pub estimate: f64,
    /// `|estimate - truth| / |truth|`, when the truth is known and non-zero.
    pub rel_error: Option<f64>,
    /// Standard error of the estimate, when the fit provides one.
    pub std_error: Option<f64>,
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
        let rel_error = truth
            .filter(|t| *t != 0.0)
            .map(|t| ((estimate - t) / t).abs());
        Self {
            name: name.into(),
            method: method.into(),
            truth,
            estimate,
            rel_error,
            std_error,
        }
    }
}

/// Errors of one estimated signal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignalResult {
    /// Quantity (`mass2.angle`, `external_torque`, ...).
    pub name: String,
    /// Method.
    pub method: String,
    /// Root-mean-square error against the truth, SI unit of the quantity.
    pub rmse: f64,
    /// RMSE / RMS of the truth.
    pub nrmse: f64,
    /// Largest absolute error.
    pub max_error: f64,
    /// NRMSE against the truth passed through the estimator's low-pass, when logged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nrmse_filtered: Option<f64>,
}

/// RMSE, NRMSE and max error of `estimate` against `truth` from index `start`.
pub fn errors(estimate: &[f64], truth: &[f64], start: usize) -> (f64, f64, f64) {
    let n = estimate.len().min(truth.len());
    let start = start.min(n);
    let count = (n - start).max(1) as f64;
    let (mut se, mut st, mut max) = (0.0, 0.0, 0.0_f64);
    for k in start..n {
        let e = estimate[k] - truth[k];
        se += e * e;
        st += truth[k] * truth[k];
        max = max.max(e.abs());
    }
    let rmse = (se / count).sqrt();
    let rms = (st / count).sqrt();
    let nrmse = if rms > 0.0 {
        rmse / rms
    } else if rmse == 0.0 {
        0.0
    } else {
        f64::INFINITY
    };
    (rmse, nrmse, max)
}

/// Errors of every estimate that has a truth of the same quantity, after `settle` seconds.
pub fn signal_results(data: &RunData, settle: f64) -> Vec<SignalResult> {
    let start = data
        .time
        .iter()
        .position(|&t| t >= settle)
        .unwrap_or(data.time.len());
    let mut out = Vec::new();
    for c in &data.channels {
        let Source::Estimate(method) = &c.source else {
            continue;
        };
        let Some(truth) = data.channel(&c.quantity, &Source::Truth) else {
            continue;
        };
        let (rmse, nrmse, max_error) = errors(&c.values, &truth.values, start);
        let nrmse_filtered = data
            .channel(&c.quantity, &Source::TruthFiltered)
            .filter(|_| data.filtered_for.iter().any(|m| m == method))
            .map(|f| errors(&c.values, &f.values, start).1);
        out.push(SignalResult {
            name: c.quantity.clone(),
            method: method.clone(),
            rmse,
            nrmse,
            max_error,
            nrmse_filtered,
        });
    }
    out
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
}

/// An `[expect]` bound: `"<quantity>.<method>.<metric>" = limit`, e.g.
/// `"stiffness.corrected.rel_error" = 0.01` or `"mass3.angle.paper.nrmse" = 0.05`.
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
            other => {
                return Err(format!(
                    "unknown metric {other:?} in {key:?}; known: rel_error, rmse, nrmse, nrmse_filtered, max_error"
                ));
            }
        };
        Ok(Self {
            quantity: parts[..parts.len() - 2].join("."),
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
    /// `value <= limit`.
    pub pass: bool,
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
            let value = Bound::parse(key).ok().and_then(|b| match b.metric {
                Metric::RelError => params
                    .iter()
                    .find(|p| p.name == b.quantity && p.method == b.method)
                    .and_then(|p| p.rel_error),
                m => signals
                    .iter()
                    .find(|s| s.name == b.quantity && s.method == b.method)
                    .and_then(|s| match m {
                        Metric::Rmse => Some(s.rmse),
                        Metric::Nrmse => Some(s.nrmse),
                        Metric::NrmseFiltered => s.nrmse_filtered,
                        Metric::MaxError => Some(s.max_error),
                        Metric::RelError => None,
                    }),
            });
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
    fn nrmse_of_a_scaled_signal_is_the_scale_error() {
        let t: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        let e: Vec<f64> = t.iter().map(|x| 1.1 * x).collect();
        let (_, nrmse, max) = errors(&e, &t, 0);
        assert!((nrmse - 0.1).abs() < 1e-12);
        assert!((max - 0.1).abs() < 1e-3);
    }

    #[test]
    fn bound_keys_split_quantity_method_metric() {
        let b = Bound::parse("mass3.angle.paper.nrmse").unwrap();
        assert_eq!(
            (b.quantity.as_str(), b.method.as_str(), b.metric),
            ("mass3.angle", "paper", Metric::Nrmse)
        );
        assert!(Bound::parse("stiffness.rel_error").is_err());
        assert!(
            Bound::parse("k.paper.nrmsee")
                .unwrap_err()
                .contains("unknown metric")
        );
    }

    #[test]
    fn a_missing_quantity_fails_its_bound() {
        let r = check(&[("external_torque.kalman.nrmse".into(), 0.1)], &[], &[]);
        assert!(!r[0].pass);
        assert_eq!(r[0].value, None);
    }
}
