//! Human and machine outputs of a run: the summary table, the JSON report and the CSV files.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::channels::Source;
use crate::metrics::{Expectation, ParameterResult, SignalResult};
use crate::simulated::Outcome;
use crate::table::{Align, Table};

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
    crate::files::write(path, (text + "\n").as_bytes())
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
    if params.is_empty() {
        return String::new();
    }
    let mut s = parameter_rows(params).to_text();
    s.push_str(&oracle_footnote(params.iter().map(|p| p.oracle.as_slice())));
    s
}

/// The rows of [`parameter_table`], for the console or markdown.
pub fn parameter_rows(params: &[ParameterResult]) -> Table {
    let mut t = Table::new([
        ("parameter", Align::Left),
        ("method", Align::Left),
        ("truth", Align::Right),
        ("model", Align::Right),
        ("estimate", Align::Right),
        ("rel.error", Align::Right),
        ("std.error", Align::Right),
        ("identified", Align::Right),
    ]);
    for p in params {
        t.row([
            p.name.clone(),
            format!("{}{}", p.method, star(&p.oracle)),
            fmt_opt(p.truth, |t| format!("{t:.6e}")),
            fmt_opt(p.model, |t| format!("{t:.6e}")),
            format!("{:.6e}", p.estimate),
            fmt_opt(p.rel_error, |e| format!("{:.3}%", 100.0 * e)),
            fmt_opt(p.std_error, |e| format!("{e:.2e}")),
            (if p.identified { "yes" } else { "NO" }).to_owned(),
        ]);
    }
    t
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{:.3}%", 100.0 * v))
}

/// The columns of every signal-error table, in order (`run`, `check`, `compare`).
pub const SIGNAL_COLUMNS: [&str; 6] = [
    "RMSE",
    "NRMSE",
    "NRMSE vs Q[.]",
    "zero NRMSE",
    "skill",
    "max error",
];

/// The cells of [`SIGNAL_COLUMNS`] for one signal result.
pub fn signal_cells(r: &SignalResult) -> [String; 6] {
    [
        format!("{:.3e}", r.rmse),
        pct(r.nrmse),
        r.nrmse_filtered
            .map_or("-".into(), |v| format!("{:.3}%", 100.0 * v)),
        pct(r.baseline_nrmse),
        r.skill.map_or("n/a".into(), |v| format!("{v:.3}")),
        format!("{:.3e}", r.max_error),
    ]
}

/// The signal-error table: RMSE, NRMSE, NRMSE against the lagged truth, the zero
/// baseline's NRMSE and the skill against it, max error.
pub fn signal_table(signals: &[SignalResult]) -> String {
    if signals.is_empty() {
        return String::new();
    }
    let mut s = signal_rows(signals).to_text();
    s.push_str(&oracle_footnote(
        signals.iter().map(|p| p.oracle.as_slice()),
    ));
    s
}

/// The self-reported uncertainty of the estimates that carry one: the mean σ and the
/// share of samples whose error lies within ±2σ (empty when none does).
pub fn uncertainty_table(signals: &[SignalResult]) -> String {
    let rows: Vec<&SignalResult> = signals
        .iter()
        .filter(|s| s.coverage_2sigma.is_some())
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut t = Table::new([("signal", Align::Left), ("method", Align::Left)]);
    t.column("mean σ", Align::Right);
    t.column("RMSE", Align::Right);
    t.column("within ±2σ", Align::Right);
    for r in rows {
        t.row([
            r.name.clone(),
            r.method.clone(),
            fmt_opt(r.mean_std, |v| format!("{v:.3e}")),
            format!("{:.3e}", r.rmse),
            pct(r.coverage_2sigma),
        ]);
    }
    format!(
        "estimate uncertainty (the σ each method reports for itself; within ±2σ: share of samples after the settling window, 95 % for a Gaussian error and a right σ):\n{}",
        t.to_text()
    )
}

/// The impulse error of each impact, for the external-torque estimates of an
/// impulsive torque (empty otherwise).
pub fn impact_table(signals: &[SignalResult]) -> String {
    let rows: Vec<&SignalResult> = signals
        .iter()
        .filter(|s| !s.impulse_errors.is_empty())
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut t = Table::new([("signal", Align::Left), ("method", Align::Left)]);
    t.column("impacts", Align::Right);
    t.column("worst", Align::Right);
    t.column("impulse error per impact", Align::Left);
    for r in rows {
        t.row([
            r.name.clone(),
            r.method.clone(),
            r.impulse_errors.len().to_string(),
            r.worst_impulse_error()
                .map_or_else(|| "n/a".to_owned(), |w| format!("{:.2}%", 100.0 * w)),
            r.impulse_errors
                .iter()
                .map(|e| format!("{:.1}%", 100.0 * e))
                .collect::<Vec<_>>()
                .join(" "),
        ]);
    }
    format!(
        "impacts (the truth's runs above {:.0} % of its peak, widened by {} ms each side): relative error of each impulse ∫τ dt:\n{}",
        100.0 * crate::metrics::IMPACT_THRESHOLD,
        1000.0 * crate::metrics::IMPACT_MARGIN_S,
        t.to_text()
    )
}

/// The rows of [`signal_table`], for the console or markdown.
pub fn signal_rows(signals: &[SignalResult]) -> Table {
    let mut t = Table::new([("signal", Align::Left), ("method", Align::Left)]);
    for c in SIGNAL_COLUMNS {
        t.column(c, Align::Right);
    }
    for r in signals {
        t.row(
            [r.name.clone(), format!("{}{}", r.method, star(&r.oracle))]
                .into_iter()
                .chain(signal_cells(r)),
        );
    }
    t
}

/// A bound's limit as written for plain numbers (`0.2`, `1.5`), with an exponent where
/// the plain digits would run long (`1e300`, not its 301 digits).
fn limit_text(limit: f64) -> String {
    let plain = format!("{limit}");
    if plain.len() <= 12 {
        plain
    } else {
        format!("{limit:e}")
    }
}

/// The bound table of `check`.
pub fn expectation_table(expect: &[Expectation]) -> String {
    expectation_rows(expect).to_text()
}

/// The rows of [`expectation_table`], for the console or markdown.
pub fn expectation_rows(expect: &[Expectation]) -> Table {
    let mut t = Table::new([
        ("bound", Align::Left),
        ("value", Align::Right),
        ("limit", Align::Right),
        ("result", Align::Left),
    ]);
    for e in expect {
        t.row([
            e.bound.clone(),
            fmt_opt(e.value, |v| format!("{v:.4e}")),
            limit_text(e.limit),
            if e.pass {
                "pass".to_owned()
            } else if let Some(why) = e.absent {
                format!("FAIL ({why})")
            } else {
                "FAIL".to_owned()
            },
        ]);
    }
    t
}

/// Write `DIR/signals.csv` (time, truth, measured, every estimate) and `DIR/identification.csv`.
pub fn write_csv(dir: &Path, outcome: &Outcome) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let data = &outcome.data;
    let path = dir.join("signals.csv");
    let mut w = csv::Writer::from_writer(crate::files::Atomic::create(&path)?);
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
    w.into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write {}: {}", path.display(), e.error()))?
        .commit()?;

    let path = dir.join("identification.csv");
    let mut w = csv::Writer::from_writer(crate::files::Atomic::create(&path)?);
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
                p.phase.as_str().to_owned(),
                format!("{:.9}", p.time[k]),
                format!("{:e}", p.current[k]),
                format!("{:e}", p.angle[k]),
                format!("{:e}", p.velocity[k]),
            ])?;
        }
    }
    w.into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write {}: {}", path.display(), e.error()))?
        .commit()?;
    Ok(())
}

/// Title of the scorecard report (the first report of every run).
pub const SCORECARD: &str = "Scorecard";

/// The first report of a recording: which method is closest, by how much, and against
/// what baseline. Markdown tables with the methods as columns:
///
/// - signals: the NRMSE of each method's estimate and of its naive baseline (`zero`:
///   τ_ext = 0, mass angle = motor angle); without a truth, the RMS of each estimate;
/// - parameters, one table per set of methods (phase 1's `identified`, phase 2's
///   `paper` and `corrected`, ...): the relative error of each method's estimate and,
///   in the `model` column, of the value the engineer wrote down (the baseline an
///   identification must beat); without a truth (`estimate` on a rig) the estimates.
///
/// The closest method of each row is in bold; `*` marks a value that depends on an
/// oracle, `(n.i.)` one the fit could not identify.
pub fn scorecard(params: &[ParameterResult], signals: &[SignalResult]) -> String {
    let mut s = String::new();
    if !signals.is_empty() {
        signal_scores(&mut s, signals);
    }
    if !params.is_empty() {
        let has_truth = params.iter().any(|p| p.truth.is_some());
        s.push_str(if has_truth {
            "## Parameters: relative error |estimate − truth| / |truth|\n\n"
        } else {
            "## Parameters (no truth: the estimates, beside the model's value)\n\n"
        });
        // One table per set of methods (phase 1's `identified`, phase 2's `paper` and
        // `corrected`, ...): no column of blanks.
        let names = ordered(params.iter().map(|p| p.name.as_str()));
        let methods_of = |name: &str| -> Vec<&str> {
            ordered(
                params
                    .iter()
                    .filter(|p| p.name == name)
                    .map(|p| p.method.as_str()),
            )
        };
        let mut groups: Vec<(Vec<&str>, Vec<&str>)> = Vec::new();
        for name in names {
            let m = methods_of(name);
            match groups.iter_mut().find(|(gm, _)| *gm == m) {
                Some((_, g)) => g.push(name),
                None => groups.push((m, vec![name])),
            }
        }
        for (methods, names) in groups {
            parameter_scores(&mut s, params, &methods, &names, has_truth);
        }
    }
    let footnote = oracle_footnote(
        params
            .iter()
            .map(|p| p.oracle.as_slice())
            .chain(signals.iter().map(|r| r.oracle.as_slice())),
    );
    s.push_str(&footnote);
    s
}

fn parameter_scores(
    s: &mut String,
    params: &[ParameterResult],
    methods: &[&str],
    names: &[&str],
    has_truth: bool,
) {
    let mut t = scores_table("parameter", "model", methods);
    for &name in names {
        let rows: Vec<&ParameterResult> = params.iter().filter(|p| p.name == name).collect();
        let model = rows.iter().find_map(|p| p.model);
        let truth = rows.iter().find_map(|p| p.truth);
        let model_cell = match (has_truth, model, truth) {
            (true, Some(m), Some(t)) if t != 0.0 => pct_cell(((m - t) / t).abs()),
            (false, Some(m), _) => format!("{m:.4e}"),
            _ => "-".into(),
        };
        let score = |p: &ParameterResult| if has_truth { p.rel_error } else { None };
        let best = rows
            .iter()
            .filter(|p| p.identified)
            .filter_map(|p| score(p))
            .fold(f64::INFINITY, f64::min);
        let cells: Vec<String> = methods
            .iter()
            .map(|m| match rows.iter().find(|p| p.method == *m) {
                None => String::new(),
                Some(p) => {
                    let mut c = match score(p) {
                        Some(e) => pct_cell(e),
                        None => format!("{:.4e}", p.estimate),
                    };
                    if p.identified && score(p) == Some(best) && best.is_finite() {
                        c = format!("**{c}**");
                    }
                    if !p.identified {
                        c.push_str(" (n.i.)");
                    }
                    c.push_str(star(&p.oracle));
                    c
                }
            })
            .collect();
        t.row([name.to_owned(), model_cell].into_iter().chain(cells));
    }
    s.push_str(&t.to_markdown());
    s.push('\n');
}

fn signal_scores(s: &mut String, signals: &[SignalResult]) {
    let methods = ordered(signals.iter().map(|r| r.method.as_str()));
    let names = ordered(signals.iter().map(|r| r.name.as_str()));
    let with_truth = signals.iter().any(|r| r.nrmse.is_some());
    s.push_str(if with_truth {
        "## Signals: NRMSE (lower is better; `zero`: the naive baseline)\n\n"
    } else {
        "## Signals (no truth: RMS of each estimate)\n\n"
    });
    let mut t = scores_table("signal", "zero", &methods);
    for name in names {
        let rows: Vec<&SignalResult> = signals.iter().filter(|r| r.name == name).collect();
        let baseline = rows
            .iter()
            .find_map(|r| r.baseline_nrmse)
            .map_or("-".into(), pct_cell);
        let best = rows
            .iter()
            .filter_map(|r| r.nrmse)
            .fold(f64::INFINITY, f64::min);
        let cells: Vec<String> = methods
            .iter()
            .map(|m| match rows.iter().find(|r| r.method == *m) {
                None => String::new(),
                Some(r) => {
                    let c = match r.nrmse {
                        Some(e) if e == best => format!("**{}**", pct_cell(e)),
                        Some(e) => pct_cell(e),
                        None if with_truth => "n/a".into(),
                        None => format!("{:.4e}", r.rmse),
                    };
                    format!("{c}{}", star(&r.oracle))
                }
            })
            .collect();
        t.row([name.to_owned(), baseline].into_iter().chain(cells));
    }
    s.push_str(&t.to_markdown());
    s.push('\n');
}

/// The distinct values of `items` in their first-seen order.
fn ordered<'a>(items: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for i in items {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

fn pct_cell(e: f64) -> String {
    if !e.is_finite() {
        "NaN".into()
    } else if e >= 10.0 {
        format!("{:.0} %", 100.0 * e)
    } else {
        format!("{:.2} %", 100.0 * e)
    }
}

/// A scorecard table: the row name, the baseline, one column per method.
fn scores_table(first: &str, baseline: &str, methods: &[&str]) -> Table {
    let mut t = Table::new([(first, Align::Left), (baseline, Align::Right)]);
    for m in methods {
        t.column(m, Align::Right);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scorecard with its tables' padding squeezed out (`| a | b |`, `|---|`), so
    /// the tests read the cells rather than the column widths.
    fn scorecard(params: &[ParameterResult], signals: &[SignalResult]) -> String {
        super::scorecard(params, signals)
            .lines()
            .map(|l| {
                if !l.starts_with('|') {
                    return format!("{l}\n");
                }
                let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
                if cells.iter().all(|c| c.chars().all(|ch| ch == '-')) {
                    format!("|{}\n", "---|".repeat(cells.len()))
                } else {
                    format!("| {} |\n", cells.join(" | "))
                }
            })
            .collect()
    }

    fn param(name: &str, method: &str, truth: f64, model: f64, est: f64) -> ParameterResult {
        ParameterResult::new(name, method, Some(truth), est, None).with_model(Some(model))
    }

    #[test]
    fn scorecard_pivots_methods_into_columns_and_bolds_the_closest() {
        let params = vec![
            param("stiffness", "paper", 2.0, 1.8, 1.0),
            param("stiffness", "corrected", 2.0, 1.8, 2.1),
        ];
        let s = scorecard(&params, &[]);
        assert!(
            s.contains("| parameter | model | paper | corrected |"),
            "{s}"
        );
        // model 10 % off, paper 50 %, corrected 5 % (the closest: bold).
        assert!(
            s.contains("| stiffness | 10.00 % | 50.00 % | **5.00 %** |"),
            "{s}"
        );
    }

    #[test]
    fn scorecard_marks_unidentified_and_oracle_values_and_never_bolds_a_fallback() {
        let mut a = param("damping", "paper", 1.0, 1.2, 1.01);
        a.identified = false;
        let mut b = param("damping", "corrected", 1.0, 1.2, 1.5);
        b.oracle = vec!["model.inertias".into()];
        let s = scorecard(&[a, b], &[]);
        assert!(
            s.contains("| damping | 20.00 % | 1.00 % (n.i.) | **50.00 %*** |"),
            "{s}"
        );
        assert!(s.contains("model.inertias"), "{s}");
    }

    #[test]
    fn scorecard_puts_each_set_of_methods_in_its_own_table_after_the_signals() {
        let params = vec![
            param("viscous_friction", "identified", 2.0, 0.0, 2.1),
            param("stiffness", "paper", 2.0, 1.8, 1.0),
            param("stiffness", "corrected", 2.0, 1.8, 2.1),
            param("rotor_inertia", "identified", 1.0, 0.9, 1.0),
        ];
        let s = scorecard(&params, &[]);
        assert!(s.contains("| parameter | model | identified |\n|---|---|---|\n| viscous_friction | 100.00 % | **5.00 %** |\n| rotor_inertia | 10.00 % | **0.00 %** |\n"), "{s}");
        assert!(
            s.contains(
                "| parameter | model | paper | corrected |\n|---|---|---|---|\n| stiffness |"
            ),
            "{s}"
        );
    }

    #[test]
    fn scorecard_without_truth_lists_the_values() {
        let params =
            vec![ParameterResult::new("stiffness", "paper", None, 1.5, None).with_model(Some(1.4))];
        let s = scorecard(&params, &[]);
        assert!(s.contains("no truth"), "{s}");
        assert!(s.contains("| stiffness | 1.4000e0 | 1.5000e0 |"), "{s}");
    }

    /// A bound without a value says why: not produced, or produced with the metric
    /// undefined (a flat truth); a long limit is written with an exponent.
    #[test]
    fn a_failed_bound_says_why_it_has_no_value() {
        let flat = SignalResult {
            name: "external_torque".into(),
            method: "kalman".into(),
            rmse: 1e-4,
            nrmse: None,
            max_error: 3e-4,
            nrmse_filtered: None,
            baseline: "zero",
            baseline_nrmse: None,
            skill: None,
            coverage_2sigma: None,
            mean_std: None,
            impulse_errors: Vec::new(),
            lag_s: None,
            oracle: Vec::new(),
        };
        let expect = [
            ("external_torque.kalman.nrmse".to_owned(), 0.5),
            ("external_torque.paper.nrmse".to_owned(), 0.5),
            ("external_torque.kalman.max_error".to_owned(), 1e300),
        ];
        let e = crate::metrics::check(&expect, &[], &[flat]);
        assert!(!e[0].pass && !e[1].pass && e[2].pass, "{e:?}");
        let t = expectation_table(&e);
        assert!(
            t.contains("FAIL (undefined in this run: its truth is zero or flat"),
            "{t}"
        );
        assert!(t.contains("FAIL (not produced by this run)"), "{t}");
        assert!(t.contains(" 1e300 "), "{t}");
    }

    #[test]
    fn scorecard_signals_have_the_zero_baseline_beside_the_methods() {
        let sig = |method: &str, nrmse: f64| SignalResult {
            name: "external_torque".into(),
            method: method.into(),
            rmse: nrmse,
            nrmse: Some(nrmse),
            max_error: nrmse,
            nrmse_filtered: None,
            baseline: "zero",
            baseline_nrmse: Some(1.0),
            skill: Some(1.0 - nrmse),
            coverage_2sigma: None,
            mean_std: None,
            impulse_errors: Vec::new(),
            lag_s: None,
            oracle: Vec::new(),
        };
        let s = scorecard(&[], &[sig("rigid", 0.46), sig("kalman", 0.033)]);
        assert!(
            s.contains("| external_torque | 100.00 % | 46.00 % | **3.30 %** |"),
            "{s}"
        );
    }
}
