//! `flexsense`: run scenario files, check their bounds, validate them.
//!
//! Exit status: 0 success; 1 a bound failed (`check`); 2 a usage or scenario error.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use flexsense::recording::{RecordOptions, Recorder, Sink};
use flexsense::simulated::{self, Outcome};
use flexsense::{report, scenario};

#[derive(Parser)]
#[command(
    name = "flexsense",
    version,
    about = "Sensorless torque estimation workbench for flexible multi-DoF chains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The recording of `run`, `compare` and `estimate` (one set, shared).
#[derive(clap::Args, Debug, Clone)]
struct RecordingArgs {
    /// Write the Rerun recording here (default: out/<name>.rrd).
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect", "no_rerun"])]
    save: Option<PathBuf>,
    /// Open the Rerun viewer (`rerun` must be on PATH) and stream the run to it while it computes.
    #[arg(long, conflicts_with_all = ["connect", "no_rerun"])]
    spawn: bool,
    /// Stream to a running viewer while the run computes, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL", conflicts_with = "no_rerun")]
    connect: Option<String>,
    /// Write no recording at all.
    #[arg(long)]
    no_rerun: bool,
    /// Rate of the 3D view's poses, ghosts and arrows, and of the absolute-angle plots, in
    /// the recording, Hz.
    #[arg(long, value_name = "HZ", default_value_t = RecordOptions::DISPLAY_RATE, value_parser = rate)]
    display_rate: f64,
    /// Rate of the recorded signal plots, Hz (box means of the samples; a rate at or above
    /// the control rate records every sample; a low one keeps a long run's file small).
    #[arg(long, value_name = "HZ", default_value_t = RecordOptions::SIGNAL_RATE, value_parser = rate)]
    signal_rate: f64,
    /// Most points of one recorded series: a longer run is recorded at a lower rate
    /// (the CSV and the report keep every sample).
    #[arg(long, value_name = "N", default_value_t = RecordOptions::MAX_POINTS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    max_points: usize,
}

fn rate(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite rate > 0 Hz, got {s}"))
    }
}

impl RecordingArgs {
    /// The recorder these arguments ask for (`None`: `--no-rerun`).
    fn recorder(&self) -> Option<Recorder> {
        let sink = if self.no_rerun {
            return None;
        } else if self.spawn {
            Sink::Spawn
        } else if let Some(url) = &self.connect {
            Sink::Connect(url.clone())
        } else {
            Sink::File(self.save.clone().unwrap_or_default())
        };
        Some(Recorder::new(
            sink,
            RecordOptions {
                display_rate: self.display_rate,
                signal_rate: self.signal_rate,
                max_points: self.max_points,
            },
        ))
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario: identification phases, main run, estimators; print the summary, write a recording.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        #[command(flatten)]
        recording: RecordingArgs,
        /// Write the JSON report here.
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
        /// Write signals.csv and identification.csv into this directory.
        #[arg(long, value_name = "DIR")]
        csv: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Also write the run as measured logs plus a matching rig file into DIR (for `estimate`).
        #[arg(long, value_name = "DIR")]
        export_logs: Option<PathBuf>,
    },
    /// Run the estimators on measured logs from a rig: the two identification phases from their
    /// logs (or the rig file's known values), then every selected estimator on the run log.
    Estimate {
        /// Rig file (TOML): nominal actuator, inertias, encoder, sampling, estimator settings.
        #[arg(long, value_name = "RIG.toml")]
        rig: PathBuf,
        /// Phase 1 log: the unloaded actuator.
        #[arg(long, value_name = "LOG.csv")]
        unloaded: Option<PathBuf>,
        /// Phase 2 log: the rigid-band excitation.
        #[arg(long, value_name = "LOG.csv")]
        rigid: Option<PathBuf>,
        /// The main run's log.
        #[arg(long, value_name = "LOG.csv")]
        run: PathBuf,
        #[command(flatten)]
        recording: RecordingArgs,
        /// Write the JSON report here.
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
        /// Write signals.csv and identification.csv into this directory.
        #[arg(long, value_name = "DIR")]
        csv: Option<PathBuf>,
    },
    /// Run scenarios without Rerun and check their [expect] bounds (exit 1 if any fails).
    Check {
        /// Scenario files.
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// Override every scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Every estimator and identification method side by side on one run of a scenario.
    Compare {
        /// Scenario file (TOML).
        scenario: PathBuf,
        #[command(flatten)]
        recording: RecordingArgs,
        /// Write the JSON report (the `run --report` document with each signal's lag).
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Monte Carlo over parameter perturbations and noise seeds, parallel; one CSV row per run.
    #[command(args_conflicts_with_subcommands = true)]
    Sweep {
        /// `sweep merge`: join shard CSVs.
        #[command(subcommand)]
        merge: Option<SweepCommand>,
        /// Scenario file (TOML).
        #[arg(required = true)]
        scenario: Option<PathBuf>,
        /// FIELD=LO..HI or FIELD=-30%..+30% (a scenario TOML path, e.g. plant.chain.stiffness_nm_per_rad).
        #[arg(long, value_name = "FIELD=RANGE")]
        vary: Vec<String>,
        /// Number of runs.
        #[arg(long, default_value_t = 100)]
        samples: u64,
        /// Sweep seed (perturbations and noise seeds derive from it and the run index).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Number of distinct noise seeds, cycled over the runs (default: one per run).
        #[arg(long)]
        seeds: Option<u64>,
        /// Run only the slice K of N (indices i with i mod N = K-1).
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Write the rows here (default: out/<scenario>_sweep.csv, with _K_of_N for a shard).
        #[arg(long, value_name = "FILE.csv")]
        out: Option<PathBuf>,
    },
    /// Parse and validate scenarios only.
    Validate {
        /// Scenario files.
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
    },
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Join the CSVs of a sharded sweep; prints the same summary as the unsharded sweep.
    Merge {
        /// Shard CSV files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Write the merged CSV here.
        #[arg(long, value_name = "FILE.csv")]
        out: Option<PathBuf>,
    },
}

/// A scenario problem (exit 2) as opposed to a failed bound (exit 1).
struct ScenarioFailure(anyhow::Error);

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(ScenarioFailure(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(command: Command) -> Result<ExitCode, ScenarioFailure> {
    match command {
        Command::Run {
            scenario,
            recording,
            report,
            csv,
            seed,
            export_logs,
        } => {
            run(
                &scenario,
                recording.recorder(),
                report.as_deref(),
                csv.as_deref(),
                seed,
            )
            .and_then(|(plan, outcome)| {
                let Some(dir) = export_logs else {
                    return Ok(());
                };
                let files = flexsense::estimate::export_logs(&dir, &plan, &outcome)?;
                println!("logs and rig file written to {}: {}", dir.display(), {
                    let names: Vec<String> = files
                        .iter()
                        .filter_map(|f| Some(f.file_name()?.to_string_lossy().into_owned()))
                        .collect();
                    names.join(", ")
                });
                Ok(())
            })
            .map_err(ScenarioFailure)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Estimate {
            rig,
            unloaded,
            rigid,
            run,
            recording,
            report,
            csv,
        } => {
            let paths = flexsense::estimate::LogPaths {
                unloaded,
                rigid,
                run,
            };
            flexsense::estimate::run_cli(
                &rig,
                &paths,
                recording.recorder(),
                report.as_deref(),
                csv.as_deref(),
            )
            .map_err(ScenarioFailure)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Check { scenarios, seed } => {
            let mut all_pass = true;
            for path in &scenarios {
                let (plan, outcome) = execute(path, seed, None).map_err(ScenarioFailure)?;
                println!("== {} ({})", plan.name, path.display());
                if outcome.expectations.is_empty() {
                    println!("no [expect] bounds in this scenario");
                } else {
                    print!("{}", report::expectation_table(&outcome.expectations));
                }
                let pass = outcome.passed();
                println!("{}: {}\n", plan.name, if pass { "PASS" } else { "FAIL" });
                all_pass &= pass;
            }
            Ok(if all_pass {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Compare {
            scenario,
            recording,
            report,
            seed,
        } => {
            flexsense::compare::run_cli(&scenario, recording.recorder(), report.as_deref(), seed)
                .map_err(ScenarioFailure)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep {
            merge: Some(SweepCommand::Merge { files, out }),
            ..
        } => {
            flexsense::sweep::merge_cli(&files, out.as_deref()).map_err(ScenarioFailure)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep {
            merge: None,
            scenario,
            vary,
            samples,
            seed,
            seeds,
            shard,
            out,
        } => {
            let scenario = scenario.expect("clap requires the scenario");
            flexsense::sweep::run_cli(&scenario, &vary, samples, seed, seeds, shard, out)
                .map_err(ScenarioFailure)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Validate { scenarios } => {
            for path in &scenarios {
                let plan = load(path, None).map_err(ScenarioFailure)?;
                println!("{}: ok ({})", path.display(), plan.name);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn load(path: &Path, seed: Option<u64>) -> Result<scenario::convert::Plan> {
    let s = scenario::load(path)?;
    Ok(scenario::convert::plan(&s, seed)?)
}

fn execute(
    path: &Path,
    seed: Option<u64>,
    recorder: Option<&mut Recorder>,
) -> Result<(scenario::convert::Plan, Outcome)> {
    let plan = load(path, seed)?;
    let bar = flexsense::report::progress_bar();
    let mut progress = |what: &str, frac: f64| {
        bar.set_message(what.to_owned());
        bar.set_position((frac * 1000.0) as u64);
    };
    let outcome = simulated::execute_recorded(&plan, &plan.name, recorder, &mut progress)
        .with_context(|| format!("{}: the run failed", path.display()))?;
    bar.finish_and_clear();
    eprint!("{}", report::warning_lines(&outcome.warnings));
    Ok((plan, outcome))
}

fn run(
    path: &Path,
    mut recorder: Option<Recorder>,
    report_path: Option<&Path>,
    csv: Option<&Path>,
    seed: Option<u64>,
) -> Result<(scenario::convert::Plan, Outcome)> {
    let (plan, outcome) = execute(path, seed, recorder.as_mut())?;
    println!("scenario {}: {}", plan.name, plan.description);
    println!(
        "{} samples at {} s ({} masses), seed {}\n",
        outcome.data.time.len(),
        plan.run.timing.sample_period,
        outcome.data.masses(),
        plan.seed
    );
    let params = report::parameter_table(&outcome.parameters);
    if !params.is_empty() {
        println!(
            "identified parameters (rel.error against the simulator's truth; model: the estimators' prior or nominal):\n{params}"
        );
    }
    println!(
        "estimated signals (errors after the {} s settling window; NRMSE = RMSE / RMS of the truth, detrended for motion; zero NRMSE: the estimate 0, i.e. τ_ext = 0 or mass angle = motor angle; skill = 1 - NRMSE/zero NRMSE):\n{}",
        plan.settle(),
        report::signal_table(&outcome.signals)
    );
    if !outcome.expectations.is_empty() {
        println!(
            "bounds:\n{}",
            report::expectation_table(&outcome.expectations)
        );
    }
    if let Some(p) = report_path {
        report::write_json(p, &outcome)?;
        println!("report written to {}", p.display());
    }
    if let Some(dir) = csv {
        report::write_csv(dir, &outcome)?;
        println!(
            "CSV written to {}/signals.csv and identification.csv",
            dir.display()
        );
    }
    if let Some(r) = recorder {
        println!(
            "{}",
            r.finish(&outcome.data, &format!("{}.rrd", plan.name))?
        );
    }
    Ok((plan, outcome))
}
