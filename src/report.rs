//! Human and machine outputs of a run: the summary table, the JSON report and the CSV files.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::channels::Source;
use crate::experiment::Outcome;
use crate::metrics::{Expectation, ParameterResult, SignalResult};

/// The `--report FILE.json` document (schema in the README).
#[derive(Debug, Serialize)]
pub struct JsonReport<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// Identified parameters.
    pub parameters: &'a [ParameterResult],
    /// Signal errors.
    pub signals: &'a [SignalResult],
    /// `[expect]` outcomes.
    pub expectations: &'a [Expectation],
}

/// Write the JSON report.
pub fn write_json(path: &Path, outcome: &Outcome) -> Result<()> {
    let doc = JsonReport {
        scenario: &outcome.data.scenario,
        parameters: &outcome.parameters,
        signals: &outcome.signals,
        expectations: &outcome.expectations,
    };
    let text = serde_json::to_string_pretty(&doc)?;
    std::fs::write(path, text + "\n")
        .with_context(|| format!("cannot write the report {}", path.display()))
}

fn fmt_opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or_else(|| "-".to_owned(), f)
}

/// The parameter table.
pub fn parameter_table(params: &[ParameterResult]) -> String {
    let mut s = String::new();
    if params.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<22} {:<11} {:>13} {:>13} {:>10} {:>11}",
        "parameter", "method", "truth", "estimate", "rel.error", "std.error"
    );
    for p in params {
        let _ = writeln!(
            s,
            "{:<22} {:<11} {:>13} {:>13.6e} {:>10} {:>11}",
            p.name,
            p.method,
            fmt_opt(p.truth, |t| format!("{t:.6e}")),
            p.estimate,
            fmt_opt(p.rel_error, |e| format!("{:.3}%", 100.0 * e)),
            fmt_opt(p.std_error, |e| format!("{e:.2e}")),
        );
    }
    s
}

/// The signal-error table.
pub fn signal_table(signals: &[SignalResult]) -> String {
    let mut s = String::new();
    if signals.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<20} {:<9} {:>11} {:>9} {:>11} {:>13}",
        "signal", "method", "RMSE", "NRMSE", "max error", "NRMSE vs Q[.]"
    );
    for r in signals {
        let _ = writeln!(
            s,
            "{:<20} {:<9} {:>11.3e} {:>8.3}% {:>11.3e} {:>13}",
            r.name,
            r.method,
            r.rmse,
            100.0 * r.nrmse,
            r.max_error,
            fmt_opt(r.nrmse_filtered, |v| format!("{:.3}%", 100.0 * v)),
        );
    }
    s
}

/// The bound table of `check`.
pub fn expectation_table(expect: &[Expectation]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{:<40} {:>12} {:>10}  result", "bound", "value", "limit");
    for e in expect {
        let _ = writeln!(
            s,
            "{:<40} {:>12} {:>10}  {}",
            e.bound,
            fmt_opt(e.value, |v| format!("{v:.4e}")),
            format!("{}", e.limit),
            if e.pass {
                "pass"
            } else if e.value.is_none() {
                "FAIL (not produced by this run)"
            } else {
                "FAIL"
            }
        );
    }
    s
}

/// Write `DIR/signals.csv` (time, truth, measured, every estimate) and `DIR/identification.csv`.
pub fn write_csv(dir: &Path, outcome: &Outcome) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let data = &outcome.data;
    let path = dir.join("signals.csv");
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    // Column order: time, truth.*, measured.*, estimate.<method>.* (the filtered truth is a reference, named truth_filtered.*).
    let mut cols: Vec<(String, &[f64])> = Vec::new();
    let rank = |s: &Source| match s {
        Source::Truth => 0,
        Source::Measured => 1,
        Source::TruthFiltered => 3,
        Source::Estimate(_) => 2,
    };
    let mut chans: Vec<_> = data.channels.iter().collect();
    chans.sort_by_key(|c| rank(&c.source));
    for c in chans {
        let name = match &c.source {
            Source::Truth => format!("truth.{}", c.quantity),
            Source::Measured => format!("measured.{}", c.quantity.trim_start_matches("motor.")),
            Source::TruthFiltered => format!("truth_filtered.{}", c.quantity),
            Source::Estimate(m) => format!("estimate.{m}.{}", c.quantity),
        };
        cols.push((name, &c.values));
    }
    let mut header = vec!["time".to_owned()];
    header.extend(cols.iter().map(|(n, _)| n.clone()));
    w.write_record(&header)?;
    let mut row = Vec::with_capacity(header.len());
    for k in 0..data.time.len() {
        row.clear();
        row.push(format!("{:.9}", data.time[k]));
        for (_, v) in &cols {
            row.push(format!("{:e}", v[k]));
        }
        w.write_record(&row)?;
    }
    w.flush()?;

    let path = dir.join("identification.csv");
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record([
        "phase",
        "time",
        "measured.current",
        "measured.angle",
        "measured.velocity",
    ])?;
    for p in &outcome.phases {
        for k in 0..p.time.len() {
            w.write_record([
                p.phase.to_owned(),
                format!("{:.9}", p.time[k]),
                format!("{:e}", p.current[k]),
                format!("{:e}", p.angle[k]),
                format!("{:e}", p.velocity[k]),
            ])?;
        }
    }
    w.flush()?;
    Ok(())
}
