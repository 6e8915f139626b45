//! `flexsense compare`: every estimator and every identification method side by
//! side on the same run.
//!
//! The scenario is run as written, except that `estimators.methods` lists every
//! method the runner knows ([`Method::ALL`]; those that need a chain are dropped for
//! an unloaded actuator) and `[identification.fullband]` is added with its
//! defaults when the file has none (and phase 2 runs, so there is a chain to
//! fit), and phase 2 is fitted both in the time domain and by phasors (at the
//! sines of its input; the main run's observers use the scenario's choice, the
//! other fit's rows are methods `paper_time`/`corrected_time` or
//! `paper_phasor`/`corrected_phasor`). Every method sees the same measurements: the phases and the main run
//! are simulated once. The tables put the methods in columns:
//! parameters (estimate and relative error against the truth) and signals
//! (RMSE, NRMSE, max error and lag). The lag is the least-squares delay `τ` of
//! `e(t) ≈ a·x(t - τ)` to first order in `τ` (error regressed on the detrended truth
//! and its derivative after the settling window; positive: the estimate is late,
//! exact for `ωτ ≪ 1`), on top of the one-sample latency the
//! runner already aligns.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::estimation::Progress;
use crate::metrics::{Expectation, ParameterResult, SignalResult};
use crate::scenario;
use crate::setup::{ChainSetup, Method};
use crate::simulated::{self, Outcome};
use crate::table::{Align, Table};

/// Errors of one signal of one method, with its lag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareSignal {
    /// RMSE, NRMSE, max error (and NRMSE against the lagged truth), and the lag in
    /// seconds ([`SignalResult::lag_s`]).
    #[serde(flatten)]
    pub errors: SignalResult,
    /// Lag of the estimate behind the truth, samples (`null` when the truth has no variation).
    pub lag_samples: Option<f64>,
}

/// The `compare --report FILE.json` document: the `run --report` one, with lags.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// Scenario name.
    pub scenario: String,
    /// Methods in the run, in column order.
    pub methods: Vec<String>,
    /// Identified parameters.
    pub parameters: Vec<ParameterResult>,
    /// Signal errors and lags.
    pub signals: Vec<CompareSignal>,
    /// `[expect]` outcomes.
    pub expectations: Vec<Expectation>,
}

/// The external-torque error of several comparisons, one row per scenario and one
/// column per method (in the order the methods first appear): the NRMSE, with the
/// worst impulse error where the torque is impulsive; `-` where a method did not
/// estimate it; `*` where the estimate depends on an oracle.
pub fn scenario_table(reports: &[(String, CompareReport)]) -> String {
    let mut methods: Vec<&str> = Vec::new();
    for (_, r) in reports {
        for s in &r.signals {
            if s.errors.name == "external_torque" && !methods.contains(&s.errors.method.as_str()) {
                methods.push(&s.errors.method);
            }
        }
    }
    let mut t = Table::new([("scenario", Align::Left)]);
    for m in &methods {
        t.column(m, Align::Right);
    }
    for (name, r) in reports {
        let cells = methods.iter().map(|m| {
            r.signals
                .iter()
                .find(|s| s.errors.name == "external_torque" && s.errors.method == *m)
                .map_or_else(
                    || "-".to_owned(),
                    |s| {
                        let e = &s.errors;
                        let nrmse = e
                            .nrmse
                            .map_or_else(|| "n/a".to_owned(), |v| format!("{:.1}%", 100.0 * v));
                        let star = if e.oracle.is_empty() { "" } else { "*" };
                        match e.worst_impulse_error() {
                            Some(w) => format!("{nrmse}{star} (impulse {:.1}%)", 100.0 * w),
                            None => format!("{nrmse}{star}"),
                        }
                    },
                )
        });
        t.row(std::iter::once(name.clone()).chain(cells));
    }
    let oracle = reports
        .iter()
        .flat_map(|(_, r)| &r.signals)
        .any(|s| s.errors.name == "external_torque" && !s.errors.oracle.is_empty());
    let mut text = t.to_text();
    if oracle {
        text.push_str("* depends on a model field taken from the simulator's truth (an oracle)\n");
    }
    text
}

/// The scenario at `path`, loaded and planned as written: `compare` runs a re-serialized
/// variant of it ([`scenario_with_everything`]), whose errors' lines and columns would
/// not be the file's, so the file's own errors are found first, where they are.
pub fn check_as_written(path: &Path) -> Result<scenario::Scenario> {
    let base = scenario::load(path)?;
    scenario::convert::plan(&base, None)?;
    Ok(base)
}

/// The sensor presets `compare --sensors` accepts.
pub const SENSOR_PRESETS: [&str; 3] = ["ideal", "lab", "coarse"];

/// The scenario with every method on (module docs), from `base` as
/// [`check_as_written`] gave it. With `sensors`, the plant's
/// `[plant.sensors]` and the model's `[model.sensors]` are replaced by that preset
/// alone (the model then assumes the preset's figures) and the `[expect]` bounds,
/// calibrated on the file's own sensors, are dropped; the sample period stays the
/// file's `[plant.timing]` one (a file that leaves it to the preset gets the new
/// preset's: 1e-4 s ideal, 1e-3 s lab and coarse).
pub fn scenario_with_everything(
    base: &scenario::Scenario,
    sensors: Option<&str>,
) -> Result<scenario::Scenario> {
    let path = base.path.as_path();
    let mut doc: toml::Table = base
        .text
        .parse()
        .with_context(|| format!("{}: not a TOML table", path.display()))?;
    let masses = base.file.plant.chain.inertias_kgm2.len();
    let methods: Vec<toml::Value> = Method::ALL
        .into_iter()
        .filter(|m| masses > 0 || !m.needs_chain())
        .map(|m| toml::Value::String(m.as_str().to_owned()))
        .collect();
    let table = |doc: &mut toml::Table, key: &str| -> Result<toml::Table> {
        match doc.remove(key) {
            None => Ok(toml::Table::new()),
            Some(toml::Value::Table(t)) => Ok(t),
            Some(_) => anyhow::bail!("{}: [{key}] is not a table", path.display()),
        }
    };
    if let Some(preset) = sensors {
        anyhow::ensure!(
            SENSOR_PRESETS.contains(&preset),
            "--sensors {preset}: not a sensor preset (one of {})",
            SENSOR_PRESETS.join(", ")
        );
        let only_preset = || {
            let mut t = toml::Table::new();
            t.insert("preset".into(), toml::Value::String(preset.to_owned()));
            toml::Value::Table(t)
        };
        let mut plant = table(&mut doc, "plant")?;
        plant.insert("sensors".into(), only_preset());
        doc.insert("plant".into(), toml::Value::Table(plant));
        if doc.contains_key("model") {
            let mut model = table(&mut doc, "model")?;
            model.insert("sensors".into(), only_preset());
            doc.insert("model".into(), toml::Value::Table(model));
        }
        doc.remove("expect");
    }
    let mut est = table(&mut doc, "estimators")?;
    est.insert("methods".into(), toml::Value::Array(methods));
    doc.insert("estimators".into(), toml::Value::Table(est));
    // A chain phase that runs an experiment: add the full-band fit beside it.
    let chain_runs = base
        .file
        .identification
        .chain
        .as_ref()
        .is_some_and(|c| c.known.is_none());
    if masses > 0 && chain_runs && base.file.identification.fullband.is_none() {
        let mut ident = table(&mut doc, "identification")?;
        ident.insert("fullband".into(), toml::Value::Table(toml::Table::new()));
        doc.insert("identification".into(), toml::Value::Table(ident));
    }
    let text = toml::to_string(&doc).context("re-serializing the scenario")?;
    Ok(scenario::parse(path, text.into_bytes())?)
}

pub use crate::metrics::lag;

/// The lags of every estimated signal.
pub fn report(outcome: &Outcome, dt: f64) -> CompareReport {
    let data = &outcome.data;
    let signals = outcome
        .signals
        .iter()
        .map(|s| CompareSignal {
            errors: s.clone(),
            lag_samples: s.lag_s.map(|l| l / dt),
        })
        .collect();
    let mut methods: Vec<String> = Vec::new();
    for m in outcome
        .parameters
        .iter()
        .map(|p| &p.method)
        .chain(outcome.signals.iter().map(|s| &s.method))
    {
        if !methods.contains(m) {
            methods.push(m.clone());
        }
    }
    CompareReport {
        scenario: data.scenario.clone(),
        methods,
        parameters: outcome.parameters.clone(),
        signals,
        expectations: outcome.expectations.clone(),
    }
}

impl CompareReport {
    /// The signal row of `name` and `method`.
    pub fn signal(&self, name: &str, method: &str) -> Option<&CompareSignal> {
        self.signals
            .iter()
            .find(|s| s.errors.name == name && s.errors.method == method)
    }

    /// Parameters × methods: `estimate (rel. error)`, with the truth.
    pub fn parameter_table(&self) -> String {
        if self.parameters.is_empty() {
            return String::new();
        }
        let methods: Vec<&str> = ordered(self.parameters.iter().map(|p| p.method.as_str()));
        let names: Vec<&str> = ordered(self.parameters.iter().map(|p| p.name.as_str()));
        let oracle = |m: &str| {
            self.parameters
                .iter()
                .any(|p| p.method == m && !p.oracle.is_empty())
        };
        let mut t = Table::new([("parameter", Align::Left), ("truth", Align::Right)]);
        for m in &methods {
            t.column(
                &format!("{m}{}", if oracle(m) { "*" } else { "" }),
                Align::Right,
            );
        }
        for n in names {
            let truth = self
                .parameters
                .iter()
                .find(|p| p.name == n)
                .and_then(|p| p.truth);
            let cells = methods.iter().map(|m| {
                self.parameters
                    .iter()
                    .find(|p| p.name == n && p.method == *m)
                    .map_or("-".to_owned(), |p| {
                        format!(
                            "{:.5e} ({})",
                            p.estimate,
                            p.rel_error
                                .map_or("-".into(), |e| format!("{:.3}%", 100.0 * e))
                        )
                    })
            });
            t.row(
                [
                    n.to_owned(),
                    truth.map_or("-".into(), |t| format!("{t:.6e}")),
                ]
                .into_iter()
                .chain(cells),
            );
        }
        let mut s = t.to_text();
        s.push_str(&crate::report::oracle_footnote(
            self.parameters.iter().map(|p| p.oracle.as_slice()),
        ));
        s
    }

    /// Signals × methods: the metrics of `run`'s signal table, in its column order
    /// ([`crate::report::SIGNAL_COLUMNS`]), then the lag.
    pub fn signal_table(&self) -> String {
        if self.signals.is_empty() {
            return String::new();
        }
        let methods: Vec<&str> = ordered(self.signals.iter().map(|r| r.errors.method.as_str()));
        let names: Vec<&str> = ordered(self.signals.iter().map(|r| r.errors.name.as_str()));
        let oracle = |m: &str| {
            self.signals
                .iter()
                .any(|r| r.errors.method == m && !r.errors.oracle.is_empty())
        };
        let mut t = Table::new([("signal", Align::Left), ("metric", Align::Left)]);
        for m in &methods {
            t.column(
                &format!("{m}{}", if oracle(m) { "*" } else { "" }),
                Align::Right,
            );
        }
        let metrics: Vec<&str> = crate::report::SIGNAL_COLUMNS
            .into_iter()
            .chain(["lag", "lag ms"])
            .collect();
        let cell = |r: &CompareSignal, i: usize| -> String {
            match i.checked_sub(crate::report::SIGNAL_COLUMNS.len()) {
                None => crate::report::signal_cells(&r.errors)[i].clone(),
                Some(0) => r.lag_samples.map_or("-".into(), |l| format!("{l:.1} smp")),
                Some(_) => r
                    .errors
                    .lag_s
                    .map_or("-".into(), |l| format!("{:.2} ms", 1e3 * l)),
            }
        };
        for n in names {
            for (i, metric) in metrics.iter().enumerate() {
                let cells = methods
                    .iter()
                    .map(|m| self.signal(n, m).map_or(String::new(), |r| cell(r, i)));
                t.row(
                    [
                        if i == 0 { n.to_owned() } else { String::new() },
                        (*metric).to_owned(),
                    ]
                    .into_iter()
                    .chain(cells),
                );
            }
        }
        let mut s = t.to_text();
        s.push_str(&crate::report::oracle_footnote(
            self.signals.iter().map(|r| r.errors.oracle.as_slice()),
        ));
        s
    }
}

/// Distinct values in first-seen order.
fn ordered<'a>(it: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut seen = BTreeSet::new();
    it.filter(|x| seen.insert(*x)).collect()
}

/// Phase 2 fitted both ways (module docs): a time-domain fit gains a phasor fit at the
/// sines of its input (when it has any), a phasor fit gains a time-domain fit.
pub fn add_other_fit(plan: &mut scenario::convert::Plan) {
    if let (Some(ChainSetup::Measured(spec)), Some(sim)) =
        (&mut plan.setup.chain, plan.chain_sim.as_ref())
    {
        let other = match spec.phasor_lines {
            Some(_) => Some(None),
            None => {
                let lines = scenario::convert::sine_lines(&sim.sim.input);
                (lines.len() >= 2).then_some(Some(lines))
            }
        };
        spec.extra_fits.extend(other);
    }
}

/// Run a scenario with everything on; returns the plan's settle and sample period with the
/// outcome. With a `recorder` whose sink is a viewer, the main run streams to it.
pub fn execute(
    path: &Path,
    seed: Option<u64>,
    progress: Progress<'_>,
) -> Result<(scenario::convert::Plan, Outcome, CompareReport)> {
    let base = check_as_written(path)?;
    execute_recorded(&base, seed, None, progress, None)
}

/// [`execute`] on `base` ([`check_as_written`]'s scenario: a file with several
/// presets is checked once) with the sensors replaced by a preset
/// ([`scenario_with_everything`]), streaming to `recorder` (when its sink is a viewer).
pub fn execute_recorded(
    base: &scenario::Scenario,
    seed: Option<u64>,
    sensors: Option<&str>,
    progress: Progress<'_>,
    recorder: Option<&mut crate::recording::Recorder>,
) -> Result<(scenario::convert::Plan, Outcome, CompareReport)> {
    let path = base.path.as_path();
    let s = scenario_with_everything(base, sensors)?;
    let mut plan = scenario::convert::plan(&s, seed)?;
    add_other_fit(&mut plan);
    let outcome =
        simulated::execute_recorded(&plan, &format!("{}_compare", plan.name), recorder, progress)
            .with_context(|| format!("{}: the run failed", path.display()))?;
    let report = report(&outcome, plan.run.timing.sample_period);
    Ok((plan, outcome, report))
}

/// Write the JSON report.
pub fn write_json(path: &Path, report: &CompareReport) -> Result<()> {
    let text = serde_json::to_string_pretty(report)?;
    crate::files::write(path, (text + "\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_of_a_delayed_sine_is_its_delay() {
        let t: Vec<f64> = (0..4000).map(|k| (k as f64 * 0.01).sin()).collect();
        let e: Vec<f64> = (0..4000)
            .map(|k| 0.9 * ((k as f64 - 12.3) * 0.01).sin())
            .collect();
        let l = lag(&e, &t, 100).unwrap();
        assert!((l - 12.3).abs() < 0.1, "lag {l}");
        let early = lag(&t, &e, 100).unwrap();
        assert!((early + 12.3).abs() < 0.1, "lag {early}");
        assert_eq!(lag(&e, &vec![1.0; 4000], 0), None);
        // A drift common to both is not a lag.
        let ramp: Vec<f64> = (0..4000).map(|k| 0.01 * k as f64).collect();
        let te: Vec<f64> = t.iter().zip(&ramp).map(|(a, b)| a + b).collect();
        let ee: Vec<f64> = e.iter().zip(&ramp).map(|(a, b)| a + b).collect();
        let l = lag(&ee, &te, 100).unwrap();
        assert!((l - 12.3).abs() < 0.3, "lag with drift {l}");
    }
}
