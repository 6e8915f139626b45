//! Human and machine outputs of a run: the summary table, the JSON report and the CSV files.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::channels::Source;
use crate::metrics::{Expectation, ParameterResult, SignalResult};
use crate::simulated::Outcome;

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

/// The warnings of a run, one line each, for the console (stderr).
pub fn warning_lines(warnings: &[String]) -> String {
    warnings.iter().map(|w| format!("warning: {w}\n")).collect()
}

/// `*` for a row that depends on an oracle.
fn star(oracle: &[String]) -> &'static str {
    if oracle.is_empty() { "" } else { "*" }
}

/// The footnote that names the oracle fields of starred rows (empty without any).
pub fn oracle_footnote<'a>(oracles: impl Iterator<Item = &'a [String]>) -> String {
    let mut fields: Vec<&str> = Vec::new();
    for o in oracles {
        for f in o {
            if !fields.contains(&f.as_str()) {
                fields.push(f);
            }
        }
    }
    if fields.is_empty() {
        String::new()
    } else {
        format!(
            "* depends on an oracle (the simulator's truth given to the estimators): {}\n",
            fields.join(", ")
        )
    }
}

/// The parameter table: truth, the model's value, estimate, relative error, standard
/// error, whether it was identified.
pub fn parameter_table(params: &[ParameterResult]) -> String {
    let mut s = String::new();
    if params.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<22} {:<12} {:>13} {:>13} {:>13} {:>10} {:>10} {:>10}",
        "parameter", "method", "truth", "model", "estimate", "rel.error", "std.error", "identified"
    );
    for p in params {
        let _ = writeln!(
            s,
            "{:<22} {:<12} {:>13} {:>13} {:>13.6e} {:>10} {:>10} {:>10}",
            p.name,
            format!("{}{}", p.method, star(&p.oracle)),
            fmt_opt(p.truth, |t| format!("{t:.6e}")),
            fmt_opt(p.model, |t| format!("{t:.6e}")),
            p.estimate,
            fmt_opt(p.rel_error, |e| format!("{:.3}%", 100.0 * e)),
            fmt_opt(p.std_error, |e| format!("{e:.2e}")),
            if p.identified { "yes" } else { "NO" },
        );
    }
    s.push_str(&oracle_footnote(params.iter().map(|p| p.oracle.as_slice())));
    s
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{:.3}%", 100.0 * v))
}

/// The signal-error table: RMSE, NRMSE, NRMSE against the lagged truth, the zero
/// baseline's NRMSE and the skill against it, max error.
pub fn signal_table(signals: &[SignalResult]) -> String {
    let mut s = String::new();
    if signals.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<22} {:<13} {:>10} {:>9} {:>13} {:>10} {:>7} {:>10}",
        "signal", "method", "RMSE", "NRMSE", "NRMSE vs Q[.]", "zero NRMSE", "skill", "max error"
    );
    for r in signals {
        let _ = writeln!(
            s,
            "{:<22} {:<13} {:>10.3e} {:>9} {:>13} {:>10} {:>7} {:>10.3e}",
            r.name,
            format!("{}{}", r.method, star(&r.oracle)),
            r.rmse,
            pct(r.nrmse),
            r.nrmse_filtered
                .map_or("-".into(), |v| format!("{:.3}%", 100.0 * v)),
            pct(r.baseline_nrmse),
            r.skill.map_or("n/a".into(), |v| format!("{v:.3}")),
            r.max_error,
        );
    }
    s.push_str(&oracle_footnote(
        signals.iter().map(|p| p.oracle.as_slice()),
    ));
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
            // `estimate.paper_oracle.external_torque` when it depends on an oracle.
            Source::Estimate(_) => format!("estimate.{}.{}", data.label(&c.source), c.quantity),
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
