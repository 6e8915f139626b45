//! The command line: one clap definition per command, the shared recording arguments,
//! and the dispatch. The command bodies are in [`commands`], the console and progress
//! helpers in [`output`].

mod commands;
mod output;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use flexsense::recording::{RecordOptions, Recorder, Sink};

pub use output::exit;

/// Sensorless torque estimation workbench for flexible multi-DoF chains.
#[derive(Parser, Debug)]
#[command(name = "flexsense", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Memory a run may plan to use, GiB: `validate` and every command refuse an experiment
    /// whose records would not fit, naming the phase to shorten [default: 8].
    #[arg(long, global = true, value_name = "GiB", value_parser = gib, allow_negative_numbers = true)]
    pub memory_limit: Option<u64>,
}

fn gib(s: &str) -> Result<u64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 1e6 {
        Ok((v * (1u64 << 30) as f64) as u64)
    } else {
        Err(format!("must be a number of GiB in (0, 1e6], got {s}"))
    }
}

/// The recording of `run`, `compare` and `estimate` (one set, shared).
#[derive(Args, Debug, Clone)]
pub struct RecordingArgs {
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

/// The report and CSV files of `run` and `estimate` (one set, shared).
#[derive(Args, Debug, Clone)]
pub struct FileArgs {
    /// Write the JSON report here.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Write signals.csv and identification.csv into this directory.
    #[arg(long, value_name = "DIR")]
    csv: Option<PathBuf>,
}

/// `run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    #[command(flatten)]
    recording: RecordingArgs,
    #[command(flatten)]
    files: FileArgs,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Also write the run as measured logs plus a matching rig file into DIR (for `estimate`).
    #[arg(long, value_name = "DIR")]
    export_logs: Option<PathBuf>,
}

/// `estimate`.
#[derive(Args, Debug)]
pub struct EstimateArgs {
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
    /// Interpolate logs whose time stamps are off the rig's sample period onto it
    /// (a warning says so; gaps are still refused). Default: refuse them.
    #[arg(long, value_enum, value_name = "METHOD")]
    resample: Option<ResampleWord>,
    /// Judge the estimates against the run log's truth columns in this band only,
    /// rad/s (both band-passed by a zero-phase DFT mask first), e.g. 0.5..25.
    #[arg(long, value_name = "LO..HI", value_parser = parse_band)]
    band: Option<(f64, f64)>,
    /// Remove every judged signal's least-squares line before its errors are computed.
    #[arg(long)]
    detrend: bool,
    #[command(flatten)]
    recording: RecordingArgs,
    #[command(flatten)]
    files: FileArgs,
}

/// `--band LO..HI`: finite, `0 <= LO < HI`, rad/s.
fn parse_band(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s
        .split_once("..")
        .ok_or_else(|| format!("{s:?}: expected LO..HI in rad/s, e.g. 0.5..25"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{v:?} is not a finite number (in {s:?})"))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    if !(0.0 <= lo && lo < hi) {
        return Err(format!("{s:?}: need 0 <= LO < HI"));
    }
    Ok((lo, hi))
}

/// `estimate --resample`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResampleWord {
    /// Linear interpolation of every column.
    Linear,
}

/// `check`.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Scenario files.
    #[arg(required = true)]
    scenarios: Vec<PathBuf>,
    /// Override every scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
}

/// `compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Scenario files (TOML). With several, each is compared in turn, then a table of
    /// the external-torque error by scenario and method closes the output (one that
    /// cannot be compared is reported and left out of it: exit status 2).
    #[arg(required = true)]
    scenarios: Vec<PathBuf>,
    #[command(flatten)]
    recording: RecordingArgs,
    /// Write the JSON report (the `run --report` document with each signal's lag).
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Run every scenario once per sensor preset (ideal, lab, coarse; comma-separated):
    /// the plant's and the model's sensors become that preset alone, the sample period
    /// stays the file's (or, left to the preset, becomes the new preset's), and the
    /// file's bounds are not checked. The file must still be valid as written (its own
    /// sensors and bounds included): its errors are reported where they are.
    #[arg(long, value_delimiter = ',', value_name = "PRESET,...", value_parser = flexsense::compare::SENSOR_PRESETS)]
    sensors: Vec<String>,
}

/// `sweep`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `sweep merge`: join shard CSVs.
    #[command(subcommand)]
    merge: Option<SweepCommand>,
    /// Scenario file (TOML).
    #[arg(required = true)]
    scenario: Option<PathBuf>,
    /// FIELD=LO..HI or FIELD=-30%..+30% (a scenario TOML path, e.g. plant.chain.stiffness_nm_per_rad).
    #[arg(long, value_name = "FIELD=RANGE")]
    vary: Vec<String>,
    /// Number of runs (at most 1 000 000).
    #[arg(long, default_value_t = 100, value_parser = clap::builder::RangedU64ValueParser::<u64>::new().range(1..=flexsense::limits::MAX_SWEEP_RUNS))]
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
}

/// `sweep merge`.
#[derive(Subcommand, Debug)]
pub enum SweepCommand {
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

/// `validate`.
#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Scenario files.
    #[arg(required = true)]
    scenarios: Vec<PathBuf>,
}

/// `completions`.
#[derive(Args, Debug)]
pub struct CompletionsArgs {
    /// The shell.
    shell: clap_complete::Shell,
}

/// `man`.
#[derive(Args, Debug)]
pub struct ManArgs {
    /// Write one page per command (flexsense.1, flexsense-run.1, ...) into DIR instead of
    /// printing the main page.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scenario: identification phases, main run, estimators; print the summary, write a recording.
    Run(RunArgs),
    /// Run the estimators on measured logs from a rig: the two identification phases from their
    /// logs (or the rig file's known values), then every selected estimator on the run log.
    Estimate(EstimateArgs),
    /// Run scenarios without Rerun and check their [expect] bounds (exit 1 if any fails).
    Check(CheckArgs),
    /// Every estimator and identification method side by side on one run of each scenario.
    Compare(CompareArgs),
    /// Monte Carlo over parameter perturbations and noise seeds, parallel; one CSV row per run.
    Sweep(SweepArgs),
    /// Parse and validate scenarios only.
    Validate(ValidateArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell) to stdout.
    Completions(CompletionsArgs),
    /// Print the man page (roff) to stdout, or write every command's page into a directory.
    Man(ManArgs),
}

impl Command {
    /// Run the command: its exit status, or the error that ended it.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let mut out = output::Out::stdout();
        match self {
            Command::Run(a) => commands::run(a, &mut out),
            Command::Estimate(a) => commands::estimate(a, &mut out),
            Command::Check(a) => commands::check(a, &mut out),
            Command::Compare(a) => commands::compare(a, &mut out),
            Command::Sweep(a) => commands::sweep(a, &mut out),
            Command::Validate(a) => commands::validate(a, &mut out),
            Command::Completions(a) => commands::completions(a, &mut out),
            Command::Man(a) => commands::man(a, &mut out),
        }
    }
}
