//! The body of each command: call the library, print what it returns. Every line goes
//! through [`Out`], so an output error ends the command with an error, never a panic.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::CommandFactory;
use flexsense::channels::Channel;
use flexsense::recording::Recorder;
use flexsense::scenario::convert::Plan;
use flexsense::simulated::{self, Outcome};
use flexsense::{compare, estimate, report, rig, scenario, sweep};

use super::output::{Out, Progress};
use super::{
    CheckArgs, CompareArgs, CompletionsArgs, EstimateArgs, FileArgs, ManArgs, ResampleWord,
    RunArgs, SweepArgs, SweepCommand, ValidateArgs,
};

fn load(path: &Path, seed: Option<u64>) -> Result<Plan> {
    let s = scenario::load(path)?;
    Ok(scenario::convert::plan(&s, seed)?)
}

/// How much of the main run a command needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// Every sample (a recording, a CSV, an export).
    Samples,
    /// Only the results: the main run is judged sample by sample when its methods allow
    /// (`simulated::execute_bounded`), in memory independent of its length.
    Results,
}

/// Load and run a scenario (streaming to `recorder` when it is a viewer), warnings on stderr.
fn execute(
    path: &Path,
    seed: Option<u64>,
    recorder: Option<&mut Recorder>,
    keep: Keep,
) -> Result<(Plan, Outcome)> {
    let plan = load(path, seed)?;
    let bar = Progress::phases();
    let mut progress = |w: &str, f: f64| bar.phase(w, f);
    let outcome = match (keep, recorder) {
        (Keep::Results, None) => simulated::execute_bounded(&plan, &mut progress),
        (_, recorder) => simulated::execute_recorded(&plan, &plan.name, recorder, &mut progress),
    }
    .with_context(|| format!("{}: the run failed", path.display()))?;
    drop(bar);
    eprint!("{}", report::warning_lines(&outcome.warnings));
    Ok((plan, outcome))
}

/// The bounds of a run, when it has any.
/// The uncertainty and impact tables of `signals`, those that have rows.
fn uncertainty_and_impacts(
    out: &mut Out,
    signals: &[flexsense::metrics::SignalResult],
) -> Result<()> {
    for table in [
        report::uncertainty_table(signals),
        report::impact_table(signals),
    ] {
        if !table.is_empty() {
            writeln!(out, "{table}")?;
        }
    }
    Ok(())
}

fn bounds(out: &mut Out, outcome: &Outcome) -> Result<()> {
    if !outcome.expectations.is_empty() {
        writeln!(
            out,
            "bounds:\n{}",
            report::expectation_table(&outcome.expectations)
        )?;
    }
    Ok(())
}

impl FileArgs {
    /// The files these arguments write.
    fn paths(&self) -> Vec<PathBuf> {
        let mut p: Vec<PathBuf> = self.report.iter().cloned().collect();
        if let Some(d) = &self.csv {
            p.extend([d.join("signals.csv"), d.join("identification.csv")]);
        }
        p
    }

    /// Write the JSON report and the CSV files that were asked for, and say where.
    fn write(
        &self,
        out: &mut Out,
        write_report: impl FnOnce(&Path) -> Result<()>,
        write_csv: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<()> {
        if let Some(p) = &self.report {
            write_report(p)?;
            writeln!(out, "report written to {}", p.display())?;
        }
        if let Some(dir) = &self.csv {
            write_csv(dir)?;
            writeln!(
                out,
                "CSV written to {}/signals.csv and identification.csv",
                dir.display()
            )?;
        }
        Ok(())
    }
}

pub fn run(a: RunArgs, out: &mut Out) -> Result<ExitCode> {
    let mut outputs = a.files.paths();
    outputs.extend(a.recording.save.clone());
    if let Some(d) = &a.export_logs {
        outputs.extend(estimate::EXPORTED.iter().map(|f| d.join(f)));
    }
    let outputs: Vec<&Path> = outputs.iter().map(|p| p.as_path()).collect();
    flexsense::files::refuse_inputs_as_outputs(&[&a.scenario], &outputs)?;
    let mut recorder = a.recording.recorder();
    let keep = if a.files.csv.is_some() || a.export_logs.is_some() {
        Keep::Samples
    } else {
        Keep::Results
    };
    let (plan, outcome) = execute(&a.scenario, a.seed, recorder.as_mut(), keep)?;
    writeln!(out, "scenario {}: {}", plan.name, plan.description)?;
    writeln!(
        out,
        "{} samples at {} s ({}), seed {}\n",
        outcome.samples,
        plan.run.timing.sample_period,
        masses(outcome.data.masses()),
        plan.seed
    )?;
    let params = report::parameter_table(&outcome.parameters);
    if !params.is_empty() {
        writeln!(
            out,
            "identified parameters (rel.error against the simulator's truth; model: the estimators' prior or nominal):\n{params}"
        )?;
    }
    writeln!(
        out,
        "estimated signals (errors after the {} s settling window; NRMSE = RMSE / RMS of the truth, detrended for motion; zero NRMSE: the estimate 0, i.e. τ_ext = 0 or mass angle = motor angle; skill = 1 - NRMSE/zero NRMSE):\n{}",
        plan.settle(),
        report::signal_table(&outcome.signals)
    )?;
    uncertainty_and_impacts(out, &outcome.signals)?;
    bounds(out, &outcome)?;
    a.files.write(
        out,
        |p| report::write_json(p, &outcome),
        |d| report::write_csv(d, &outcome),
    )?;
    if let Some(r) = recorder {
        writeln!(
            out,
            "{}",
            r.finish(&outcome.data, &format!("{}.rrd", plan.name))?
        )?;
    }
    if let Some(dir) = &a.export_logs {
        let files = estimate::export_logs(dir, &plan, &outcome)?;
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| Some(f.file_name()?.to_string_lossy().into_owned()))
            .collect();
        writeln!(
            out,
            "logs and rig file written to {}: {}",
            dir.display(),
            names.join(", ")
        )?;
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

pub fn estimate(a: EstimateArgs, out: &mut Out) -> Result<ExitCode> {
    let mut outputs = a.files.paths();
    outputs.extend(a.recording.save.clone());
    let outputs: Vec<&Path> = outputs.iter().map(|p| p.as_path()).collect();
    let mut inputs: Vec<&Path> = vec![&a.rig, &a.run];
    inputs.extend(a.unloaded.as_deref());
    inputs.extend(a.rigid.as_deref());
    flexsense::files::refuse_inputs_as_outputs(&inputs, &outputs)?;
    let rig = rig::load(&a.rig)?;
    let paths = estimate::LogPaths {
        unloaded: a.unloaded,
        rigid: a.rigid,
        run: a.run,
        resample: match a.resample {
            None => flexsense::logs::Resample::Refuse,
            Some(ResampleWord::Linear) => flexsense::logs::Resample::Linear,
        },
        band: a.band,
        detrend: a.detrend,
    };
    let mut recorder = a.recording.recorder();
    if let Some(r) = recorder.as_mut() {
        // The run log's length is known once read: it streams in one chunk.
        r.start(&rig.name, rig.setup.sample_period, 0)?;
    }
    let bar = Progress::phases();
    // A viewer sink sees the run log before the estimators run on it.
    let mut shown = |time: &[f64], channels: &[Channel]| -> Result<()> {
        match recorder.as_mut() {
            Some(r) => r.stream(time, channels),
            None => Ok(()),
        }
    };
    let e =
        estimate::estimate_logs_streaming(&rig, &paths, &mut |w, f| bar.phase(w, f), &mut shown)?;
    drop(bar);
    for w in &e.warnings {
        eprintln!("warning: {w}");
    }
    for n in &e.notes {
        eprintln!("warning: {n}");
    }
    writeln!(out, "rig {}: {}", rig.name, rig.description)?;
    writeln!(
        out,
        "{} samples at {} s ({}), measured logs ({})\n",
        e.data.time.len(),
        rig.setup.sample_period,
        masses(e.data.masses()),
        if e.errors.is_empty() {
            "no truth"
        } else {
            "with truth columns: errors below"
        }
    )?;
    let params = report::parameter_table(&e.parameters);
    if !params.is_empty() {
        writeln!(
            out,
            "identified parameters (no truth: no errors):\n{params}"
        )?;
    }
    writeln!(
        out,
        "estimated signals (RMS and largest magnitude after the {} s settling window):\n{}",
        rig.setup.settle,
        estimate::signal_table(&e.signals)
    )?;
    if !e.errors.is_empty() {
        writeln!(
            out,
            "errors against the log's truth columns (after the {} s settling window{}{}; NRMSE = RMSE / RMS of the truth, detrended for motion; zero NRMSE: the estimate 0; skill = 1 - NRMSE/zero NRMSE):\n{}",
            rig.setup.settle,
            paths.band.map_or_else(String::new, |(lo, hi)| format!(
                "; truth and estimates in the band {lo}..{hi} rad/s"
            )),
            if paths.detrend {
                "; each detrended"
            } else {
                ""
            },
            report::signal_table(&e.errors)
        )?;
        uncertainty_and_impacts(out, &e.errors)?;
    }
    a.files.write(
        out,
        |p| estimate::write_json(p, &e),
        |d| estimate::write_csv(d, &e),
    )?;
    if let Some(r) = recorder {
        writeln!(out, "{}", r.finish(&e.data, &format!("{}.rrd", rig.name))?)?;
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// `1 mass`, `3 masses`.
fn masses(n: usize) -> String {
    format!("{n} mass{}", if n == 1 { "" } else { "es" })
}

pub fn check(a: CheckArgs, out: &mut Out) -> Result<ExitCode> {
    let mut all_pass = true;
    let mut failed = Vec::new();
    for path in &a.scenarios {
        let (plan, outcome) = match execute(path, a.seed, None, Keep::Results) {
            Ok(r) => r,
            // One scenario that cannot run does not stop the others: its error now,
            // and exit status 2 at the end.
            Err(e) if a.scenarios.len() > 1 && !super::output::is_broken_pipe(&e) => {
                out.flush()?;
                super::output::print_error(&e);
                failed.push(path.display().to_string());
                continue;
            }
            Err(e) => return Err(e),
        };
        writeln!(out, "== {} ({})", plan.name, path.display())?;
        if outcome.expectations.is_empty() {
            writeln!(out, "no [expect] bounds in this scenario")?;
        } else {
            write!(out, "{}", report::expectation_table(&outcome.expectations))?;
        }
        let pass = outcome.passed();
        writeln!(
            out,
            "{}: {}\n",
            plan.name,
            if pass { "PASS" } else { "FAIL" }
        )?;
        out.flush()?;
        all_pass &= pass;
    }
    if !failed.is_empty() {
        writeln!(
            out,
            "{} of {} scenarios did not run (errors above): {}",
            failed.len(),
            a.scenarios.len(),
            failed.join(", ")
        )?;
        return Ok(ExitCode::from(2));
    }
    Ok(if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

pub fn compare(a: CompareArgs, out: &mut Out) -> Result<ExitCode> {
    let presets: Vec<Option<&str>> = if a.sensors.is_empty() {
        vec![None]
    } else {
        a.sensors.iter().map(|p| Some(p.as_str())).collect()
    };
    let runs = a.scenarios.len() * presets.len();
    anyhow::ensure!(
        runs == 1 || (a.report.is_none() && a.recording.save.is_none()),
        "compare: --report and --save name one file, and {runs} runs were asked for ({} scenarios, {} sensor presets): compare them one at a time, or drop --report/--save (each recording then goes to out/<name>_compare.rrd)",
        a.scenarios.len(),
        presets.len()
    );
    let outputs: Vec<&Path> = a
        .report
        .iter()
        .chain(a.recording.save.iter())
        .map(|p| p.as_path())
        .collect();
    let inputs: Vec<&Path> = a.scenarios.iter().map(|p| p.as_path()).collect();
    flexsense::files::refuse_inputs_as_outputs(&inputs, &outputs)?;
    let mut summary = Vec::new();
    let mut failed = Vec::new();
    let mut failed_runs = 0;
    for path in &a.scenarios {
        // A file that is not valid as written fails every preset alike: said once, and
        // checked once.
        let base = match compare::check_as_written(path) {
            Ok(base) => base,
            Err(e) if runs > 1 && !super::output::is_broken_pipe(&e) => {
                out.flush()?;
                super::output::print_error(&e);
                failed_runs += presets.len();
                failed.push(if presets.len() > 1 {
                    format!("{} (every preset)", path.display())
                } else {
                    path.display().to_string()
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        for &preset in &presets {
            if !summary.is_empty() {
                writeln!(out)?;
            }
            match compare_one(&a, &base, preset, out) {
                Ok(one) => summary.push(one),
                // One run that cannot be compared does not stop the others (as `check`):
                // its error now, the closing table of the rest, and exit status 2.
                Err(e) if runs > 1 && !super::output::is_broken_pipe(&e) => {
                    out.flush()?;
                    super::output::print_error(&e);
                    let label = match preset {
                        Some(p) => format!("{} @ {p}", path.display()),
                        None => path.display().to_string(),
                    };
                    failed_runs += 1;
                    failed.push(label);
                }
                Err(e) => return Err(e),
            }
        }
    }
    if runs > 1 && !summary.is_empty() {
        writeln!(
            out,
            "\nexternal torque by scenario: NRMSE after each settling window (worst impulse error where the torque is impulsive):\n{}",
            compare::scenario_table(&summary)
        )?;
    }
    if !failed.is_empty() {
        writeln!(
            out,
            "{failed_runs} of {runs} runs could not be compared (errors above): {}",
            failed.join(", ")
        )?;
        out.flush()?;
        return Ok(ExitCode::from(2));
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// One scenario of `compare`: its tables, report and recording; its name and report.
fn compare_one(
    a: &CompareArgs,
    base: &flexsense::scenario::Scenario,
    sensors: Option<&str>,
    out: &mut Out,
) -> Result<(String, compare::CompareReport)> {
    let mut recorder = a.recording.recorder();
    let bar = Progress::phases();
    let (plan, outcome, cmp) = compare::execute_recorded(
        base,
        a.seed,
        sensors,
        &mut |w, f| bar.phase(w, f),
        recorder.as_mut(),
    )?;
    drop(bar);
    eprint!("{}", report::warning_lines(&outcome.warnings));
    let (label, file) = match sensors {
        Some(p) => (format!("{} @ {p}", plan.name), format!("{}_{p}", plan.name)),
        None => (plan.name.clone(), plan.name.clone()),
    };
    writeln!(out, "scenario {label}: {}", plan.description)?;
    if let Some(p) = sensors {
        writeln!(
            out,
            "sensors: the {p} preset in the plant and in the model (the file's sensors and bounds set aside)"
        )?;
    }
    writeln!(
        out,
        "compare: methods {} on the same measurements; seed {}\n",
        cmp.methods.join(", "),
        plan.seed
    )?;
    let params = cmp.parameter_table();
    if !params.is_empty() {
        writeln!(
            out,
            "identified parameters: estimate (rel. error against the truth)\n{params}"
        )?;
    }
    for r in &outcome.data.reports {
        for line in r.markdown.lines().filter(|l| l.starts_with("An extra fit")) {
            eprintln!("note: {line}");
        }
    }
    writeln!(
        out,
        "estimated signals (after the {} s settling window; NRMSE = RMSE / RMS of the truth; lag = least-squares delay of the estimate behind the truth):\n{}",
        plan.settle(),
        cmp.signal_table()
    )?;
    bounds(out, &outcome)?;
    if let Some(p) = &a.report {
        compare::write_json(p, &cmp)?;
        writeln!(out, "report written to {}", p.display())?;
    }
    if let Some(r) = recorder {
        writeln!(
            out,
            "{} (every method overlaid)",
            r.finish(&outcome.data, &format!("{file}_compare.rrd"))?
        )?;
    }
    Ok((label, cmp))
}

pub fn sweep(a: SweepArgs, out: &mut Out) -> Result<ExitCode> {
    if let Some(SweepCommand::Merge { files, out: csv }) = a.merge {
        let inputs: Vec<&Path> = files.iter().map(|p| p.as_path()).collect();
        flexsense::files::refuse_inputs_as_outputs(
            &inputs,
            &csv.iter().map(|p| p.as_path()).collect::<Vec<_>>(),
        )?;
        let merged = sweep::merge(&files)?;
        if let Some(csv) = &csv {
            sweep::write_file(csv, &merged.to_csv()?)?;
        }
        write!(out, "{}", merged.summary())?;
        if let Some(csv) = &csv {
            writeln!(
                out,
                "\nmerged {} files; rows written to {}",
                files.len(),
                csv.display()
            )?;
        }
        out.flush()?;
        merged.refuse_all_failed()?;
        return Ok(ExitCode::SUCCESS);
    }
    let scenario = a.scenario.context("sweep needs a scenario file")?;
    let spec = sweep::SweepSpec {
        scenario: scenario.clone(),
        vary: a
            .vary
            .iter()
            .map(|v| sweep::Vary::parse(v))
            .collect::<Result<_>>()?,
        samples: a.samples,
        seed: a.seed,
        seeds: a.seeds,
        shard: a.shard.as_deref().map(sweep::parse_shard).transpose()?,
    };
    let csv = a
        .out
        .clone()
        .unwrap_or_else(|| sweep::default_out(&scenario, spec.shard));
    flexsense::files::refuse_inputs_as_outputs(&[&scenario], &[&csv])?;
    let bar = Progress::runs(sweep::runs_of(&spec));
    let start = std::time::Instant::now();
    let result = sweep::run(&spec, &|| bar.tick())?;
    drop(bar);
    let secs = start.elapsed().as_secs_f64();
    sweep::write_file(&csv, &result.to_csv()?)?;
    write!(out, "{}", result.summary())?;
    writeln!(
        out,
        "\n{} runs in {secs:.1} s ({:.2} runs/s on {} threads); rows written to {}",
        result.rows.len(),
        result.rows.len() as f64 / secs,
        rayon::current_num_threads(),
        csv.display()
    )?;
    out.flush()?;
    result.refuse_all_failed()?;
    Ok(ExitCode::SUCCESS)
}

pub fn validate(a: ValidateArgs, out: &mut Out) -> Result<ExitCode> {
    for path in &a.scenarios {
        let plan = load(path, None)?;
        writeln!(out, "{}: ok ({})", path.display(), plan.name)?;
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

pub fn completions(a: CompletionsArgs, out: &mut Out) -> Result<ExitCode> {
    let mut cmd = super::Cli::command();
    // Into memory first: `generate` panics on a write error, `Out` reports it.
    let mut script = Vec::new();
    clap_complete::generate(a.shell, &mut cmd, "flexsense", &mut script);
    out.write_all(&script)?;
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

pub fn man(a: ManArgs, out: &mut Out) -> Result<ExitCode> {
    let cmd = super::Cli::command();
    match a.out {
        None => {
            let mut page = Vec::new();
            clap_mangen::Man::new(cmd).render(&mut page)?;
            out.write_all(&page)?;
            out.flush()?;
        }
        Some(dir) => {
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            clap_mangen::generate_to(cmd, &dir)
                .with_context(|| format!("cannot write the man pages into {}", dir.display()))?;
            writeln!(out, "man pages written to {}", dir.display())?;
            out.flush()?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
