//! Measured data: the estimators on logs from a real rig (`flexsense estimate`), and the
//! simulated experiment written as such logs (`flexsense run --export-logs`).
//!
//! [`estimate_logs`] reads the rig file's settings and the logs, and hands the measured
//! samples to the stages of [`crate::estimation`], the ones the simulated `run` uses, so
//! that exported logs reproduce a run's estimates exactly. Without a truth there are no errors:
//! the parameters carry `truth: null`, and each estimated signal is summarised by its RMS
//! and largest magnitude after the rig's `run.settle_s`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use flexsense_estimators::sample::MeasuredSample;
use serde::Serialize;

use crate::channels::{Channel, Phase, PhaseRecord, RunData, Source, TextReport};
use crate::estimation::{self, Identified, Progress};
use crate::logs::{self, Encoder, Warning};
use crate::metrics::{ParameterResult, SignalResult};
use crate::rig::{self, LogKind, Rig};
use crate::scenario::convert::Plan;
use crate::setup::{ActuatorSetup, ChainSetup, FILTERED_LABELS};
use crate::simulated::Outcome;
use crate::table::{Align, Table};

/// The logs of one experiment on a rig.
#[derive(Debug, Clone, Default)]
pub struct LogPaths {
    /// Phase 1: the unloaded actuator (required unless the rig file knows the actuator).
    pub unloaded: Option<PathBuf>,
    /// Phase 2: the rigid-band excitation (required unless the rig file knows k and B).
    pub rigid: Option<PathBuf>,
    /// The main run.
    pub run: PathBuf,
    /// What to do with a log whose time stamps are off the rig's period.
    pub resample: logs::Resample,
    /// Judge the estimates against the log's truth columns only in this band, rad/s
    /// (`lo < hi`; both signals band-passed first: [`condition`]).
    pub band: Option<(f64, f64)>,
    /// Remove each signal's least-squares line before judging it.
    pub detrend: bool,
}

/// One estimated signal on measured data: no truth, so its size instead of its error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignalSummary {
    /// Quantity (`mass2.angle`, `external_torque`, ...).
    pub name: String,
    /// Method.
    pub method: String,
    /// RMS of the estimate after the settling window, SI unit of the quantity.
    pub rms: f64,
    /// Largest magnitude after the settling window.
    pub max_abs: f64,
}

/// What `estimate` produced.
#[derive(Debug, Clone)]
pub struct Estimated {
    /// The run's series (measured and estimated; no truth) and the reports, for the sinks.
    pub data: RunData,
    /// Identified parameters (`truth: null`).
    pub parameters: Vec<ParameterResult>,
    /// RMS of every estimate.
    pub signals: Vec<SignalSummary>,
    /// With `truth.*` columns in the run log: every judged estimate's errors against
    /// them, as `run` reports them (empty without).
    pub errors: Vec<SignalResult>,
    /// The identification logs' samples, for `identification.csv`.
    pub phases: Vec<PhaseRecord>,
    /// What the log reader tolerated.
    pub warnings: Vec<Warning>,
    /// What could not be identified or run, and what was used instead.
    pub notes: Vec<String>,
}

/// The `--report FILE.json` document of `estimate`: the schema of `run`'s report, where
/// every `truth` and `rel_error` is `null`, signals give `rms` and `max_abs` instead of
/// errors, and there are no bounds.
#[derive(Debug, Serialize)]
struct JsonReport<'a> {
    scenario: &'a str,
    parameters: &'a [ParameterResult],
    signals: &'a [SignalSummary],
    /// `run`'s `signals` entries, against the log's truth columns (absent without them).
    #[serde(skip_serializing_if = "<[SignalResult]>::is_empty")]
    errors: &'a [SignalResult],
    expectations: [(); 0],
}

/// Read one log. The logs share the memory limit: `taken` holds what the logs read
/// before took, and gets this one's.
fn read_log(
    rig: &Rig,
    path: &Path,
    kind: LogKind,
    resample: logs::Resample,
    taken: &mut u64,
    warnings: &mut Vec<Warning>,
) -> Result<logs::Log> {
    let mut spec = rig.log_spec(kind);
    spec.resample = resample;
    spec.memory_taken = *taken;
    let (log, w) = logs::read(path, &spec)?;
    *taken = taken.saturating_add(spec.charged_bytes(&log));
    // The reader has already named a unit slip of the position (against the velocity
    // column, or integer angles): one warning for one mistake.
    let position_named = w.iter().any(|w| w.column.as_deref() == Some("position"));
    warnings.extend(w);
    warnings.extend(current_noise_warning(
        path,
        &log.samples,
        spec.input,
        rig.setup.model.current_noise_std,
    ));
    if !position_named {
        warnings.extend(position_unit_warning(
            path,
            &log.samples,
            spec.encoder,
            rig.setup.model.encoder_counts_per_rev,
        ));
    }
    Ok(log)
}

/// The least-squares slope an extra encoder's motor-side angle may have against the main
/// encoder's over the run log and still be fused: a sensor that moves with the chain
/// gives about 1 (its mass's deflection is what is left), a sign flip −1, a wrong unit
/// or gear ratio their factor, a dead sensor 0. Outside this range the sensor is left
/// out of the Kalman methods, with a note.
pub const EXTRA_ENCODER_SLOPE: (f64, f64) = (0.5, 2.0);

/// The least-squares slope of `y` on `x` over the `len` pairs `at(i) = (x, y)` where both
/// are finite (`None` with fewer than two such pairs, or when `x` does not vary over
/// them). Three passes, no copy.
pub fn follow_slope(len: usize, at: impl Fn(usize) -> (f64, f64)) -> Option<f64> {
    let pairs = || {
        (0..len)
            .map(&at)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
    };
    let count = pairs().count();
    if count < 2 {
        return None;
    }
    let (sx, sy) = pairs().fold((0.0, 0.0), |(sx, sy), (a, b)| (sx + a, sy + b));
    let (mx, my) = (sx / count as f64, sy / count as f64);
    let (sxx, sxy) = pairs().fold((0.0, 0.0), |(sxx, sxy), (a, b)| {
        (sxx + (a - mx) * (a - mx), sxy + (a - mx) * (b - my))
    });
    let slope = sxy / sxx;
    (sxx > 0.0 && slope.is_finite()).then_some(slope)
}

/// The setup and the extra sensors' columns (`sensors`, the run log's) the run log's
/// estimators get: `setup`'s, less every extra encoder whose motor-side angle does not
/// follow the main encoder's ([`EXTRA_ENCODER_SLOPE`]; a note for each, naming its
/// slope). The link-torque transducers are not checked (what they read depends on the
/// stiffness being identified), nor is an encoder when the main one does not move.
fn checked_extra_sensors(
    setup: &crate::setup::Setup,
    samples: &[MeasuredSample],
    sensors: Vec<Vec<f64>>,
    path: &Path,
    notes: &mut Vec<String>,
) -> (Option<crate::setup::Setup>, Vec<Vec<f64>>) {
    let model = &setup.model;
    let chain = &model.physical;
    let main_ratio = chain.ratio_of(model.encoder_mass);
    let main = |i: usize| samples[i].angle * main_ratio;
    let len = samples.len();
    let main_moves = follow_slope(len, |i| (main(i), main(i))).is_some();
    let motor = MotorExtent::of(samples, main_ratio);
    let mut kept_specs = Vec::new();
    let mut kept = Vec::new();
    for (spec, column) in model.extra_sensors.iter().zip(sensors) {
        if let crate::setup::SensorSpec::Encoder { mass, .. } = *spec {
            let ratio = chain.ratio_of(mass);
            let (low, high) = EXTRA_ENCODER_SLOPE;
            let slope = follow_slope(len.min(column.len()), |i| (main(i), column[i] * ratio));
            let follows = match slope {
                Some(s) => (low..=high).contains(&s),
                None => !main_moves,
            };
            let doubt = if follows {
                slope.and_then(|s| {
                    let resolution = |counts: Option<u64>| {
                        counts.map_or(0.0, |c| std::f64::consts::TAU / c.max(1) as f64)
                    };
                    let counts = match *spec {
                        crate::setup::SensorSpec::Encoder { counts_per_rev, .. } => counts_per_rev,
                        _ => None,
                    };
                    implausible_deflection(
                        model,
                        samples,
                        &motor,
                        &column,
                        mass,
                        s,
                        main_ratio,
                        ratio,
                        resolution(counts) * ratio
                            + resolution(model.encoder_counts_per_rev) * main_ratio,
                    )
                })
            } else {
                None
            };
            if let Some(why) = doubt {
                notes.push(format!(
                    "{}: the extra encoder `{}` {why}; it is left out of the Kalman methods, which run without it",
                    path.display(),
                    spec.column(),
                ));
                continue;
            }
            if !follows {
                notes.push(format!(
                    "{}: the extra encoder `{}` does not follow the main encoder: the least-squares slope of its angle against the motor's, both referred to the motor side, is {} where a sensor on the chain gives about 1 (accepted: {low}..{high}); a sign, a unit, a gear ratio or the counts per revolution off, or a dead sensor? It is left out of the Kalman methods, which run without it",
                    path.display(),
                    spec.column(),
                    slope.map_or_else(
                        || "undefined (it never moves or has no finite reading)".to_owned(),
                        crate::diagnostics::figure
                    ),
                ));
                continue;
            }
        }
        kept_specs.push(*spec);
        kept.push(column);
    }
    if kept_specs.len() == model.extra_sensors.len() {
        return (None, kept);
    }
    let mut checked = setup.clone();
    checked.model.extra_sensors = kept_specs;
    (Some(checked), kept)
}

/// What the run log's motor did, once for every extra encoder: its largest finite
/// current, A, and its travel (largest less smallest angle, referred to the motor), rad.
struct MotorExtent {
    largest_current: f64,
    travel: f64,
}

impl MotorExtent {
    fn of(samples: &[MeasuredSample], main_ratio: f64) -> Self {
        let largest_current = samples
            .iter()
            .map(|s| s.current.abs())
            .filter(|c| c.is_finite())
            .fold(0.0, f64::max);
        let (low, high) = samples
            .iter()
            .map(|s| s.angle * main_ratio)
            .filter(|a| a.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), a| {
                (l.min(a), h.max(a))
            });
        Self {
            largest_current,
            travel: (high - low).max(0.0),
        }
    }
}

/// How many times the largest deflection the run's motor torque could give an extra
/// encoder's apparent deflection (its motor-side angle less the main encoder's) may
/// reach, at the log's start or through a scale error, before the sensor is taken for
/// unzeroed or mis-scaled (`implausible_deflection`). Measured on the shipped geared
/// joint's run log: the tip deflection reaches 1.8× that bound (the environment's
/// torque and the motion add to the motor's).
pub const EXTRA_ENCODER_DEFLECTION: f64 = 4.0;

/// Why an extra encoder on `mass` that follows the main one (least-squares slope `slope`
/// of its motor-side angle against the main encoder's) cannot be fused, if it cannot:
/// its apparent deflection `d = θ_extra·r − θ_main` at the log's start (an absolute
/// encoder not zeroed with the motor's), or the part of it its slope carries over the
/// run's motion (`|slope − 1|` times the motor's travel: a counts per revolution or a
/// gear ratio slightly off), is more than [`EXTRA_ENCODER_DEFLECTION`] times the
/// deflection the run's largest motor torque `k_t·max|i|` gives through the links'
/// compliance up to `mass` (the model's prior stiffness), plus ten times `floor` (the
/// two encoders' counts, referred to the motor). The Kalman methods read `d` as the links' twist, so `k·d` lands in
/// every torque. `None` without a stiffness prior, or when nothing is off.
#[allow(clippy::too_many_arguments)] // the sensor, its log column and its referral
fn implausible_deflection(
    model: &crate::setup::Model,
    samples: &[MeasuredSample],
    motor: &MotorExtent,
    column: &[f64],
    mass: usize,
    slope: f64,
    main_ratio: f64,
    ratio: f64,
    floor: f64,
) -> Option<String> {
    let stiffness = model.stiffness_prior.as_ref()?;
    let compliance: f64 = stiffness.iter().take(mass).map(|k| 1.0 / k).sum();
    let torque = model.nominal.torque_constant.abs() * motor.largest_current;
    let bound = torque * compliance;
    if !(bound.is_finite() && compliance > 0.0) {
        return None;
    }
    let limit = EXTRA_ENCODER_DEFLECTION * bound + 10.0 * floor;
    let len = samples.len().min(column.len());
    let deflection = |k: usize| column[k] * ratio - samples[k].angle * main_ratio;
    let start: Vec<f64> = (0..len.min(8))
        .map(deflection)
        .filter(|d| d.is_finite())
        .collect();
    let start = start.iter().sum::<f64>() / start.len().max(1) as f64;
    let drift = (slope - 1.0).abs() * motor.travel;
    let figure = crate::diagnostics::figure;
    let against = format!(
        "where the run's largest motor torque ({} N·m, k_t times the largest current) twists the links up to mass {mass} by at most {} rad (the model's prior stiffness)",
        figure(torque),
        figure(bound)
    );
    if start.abs() > limit {
        return Some(format!(
            "reads {} rad (referred to the motor) from the main encoder at the log's start, {against}: an absolute encoder not zeroed with the motor's? Its reading at rest is taken for a twist of the chain, and k times it for a torque; log it from the same zero as the main encoder",
            figure(start)
        ));
    }
    if drift > limit {
        return Some(format!(
            "follows the main encoder with slope {} (referred to the motor), so its apparent deflection grows by {} rad over the run's {} rad of motion, {against}: its counts per revolution or a gear ratio about {} % off?",
            figure(slope),
            figure(drift),
            figure(motor.travel),
            figure(100.0 * (slope - 1.0))
        ));
    }
    None
}

/// A logged current whose sample-to-sample noise is more than this many times the
/// current noise the model declares is warned about: a unit slip (mA logged as A shows
/// 1000×), or a model whose noise figure, and with it the Kalman filter's weighting, is
/// far from the drive. Measured on the shipped lab logs: 1.1× (4.4 mA seen, 4 mA declared).
pub const CURRENT_NOISE_RATIO_WARNING: f64 = 100.0;

/// The white-noise σ a signal shows from sample to sample: the median absolute second
/// difference over `0.6745·√6` (a white noise's second difference has variance `6σ²`,
/// and the median of its magnitude is `0.6745` of its σ; the median sets steps and
/// spikes aside, and a signal slow against the sample rate adds little to it). From at
/// most 65 536 evenly spaced differences, so its memory is bounded on any log. The
/// signal is `len` samples, sample `k` being `at(k)`. `None` for fewer than 16 samples
/// or a non-finite difference among those taken.
pub fn sample_noise(len: usize, at: impl Fn(usize) -> f64) -> Option<f64> {
    const TAKEN: usize = 1 << 16;
    if len < 16 {
        return None;
    }
    let differences = len - 2;
    let stride = differences.div_ceil(TAKEN);
    let mut d2: Vec<f64> = (0..differences)
        .step_by(stride)
        .map(|k| (at(k + 2) - 2.0 * at(k + 1) + at(k)).abs())
        .collect();
    if d2.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let mid = d2.len() / 2;
    let (_, median, _) = d2.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*median / (0.6745 * 6f64.sqrt()))
}

/// The warning of [`CURRENT_NOISE_RATIO_WARNING`] for a log's samples (`None` when the
/// model declares no current noise, or the noise is within the ratio).
fn current_noise_warning(
    path: &Path,
    samples: &[MeasuredSample],
    input: logs::Input,
    declared: f64,
) -> Option<Warning> {
    if declared.is_nan() || declared <= 0.0 {
        return None;
    }
    let seen = sample_noise(samples.len(), |k| samples[k].current)?;
    let ratio = seen / declared;
    (ratio > CURRENT_NOISE_RATIO_WARNING).then(|| {
        let (what, slip) = match input {
            logs::Input::Current => (
                format!("σ ≈ {} A", crate::diagnostics::figure(seen)),
                "the current logged in mA rather than A?",
            ),
            logs::Input::Torque { torque_constant } => (
                format!(
                    "σ ≈ {} N·m",
                    crate::diagnostics::figure(seen * torque_constant)
                ),
                "the torque logged in mN·m rather than N·m?",
            ),
        };
        Warning {
            file: path.to_path_buf(),
            line: None,
            column: Some(input.column().to_owned()),
            message: format!(
                "its sample-to-sample noise ({what}, from its second differences) is {ratio:.0}× the current noise the model declares ([model.sensors] current_noise_std_a = {declared} A): {slip} Or a model whose noise figure is far from the drive's (the Kalman filter weighs the current by it), or a current with content near the sample rate"
            ),
        }
    })
}

/// How close (relative) a position's smallest step must come to the encoder's resolution
/// times another unit's factor to be reported as logged in that unit
/// ([`position_unit_warning`]).
const POSITION_STEP_MATCH: f64 = 0.03;

/// The share of a position's steps that must be whole multiples of its smallest one
/// (within 1 % of it) for the log to count as quantized ([`position_unit_warning`]).
const POSITION_GRID_SHARE: f64 = 0.9;

/// The warning for a position logged in another unit than the rig file says: a quantized
/// encoder's angle moves in steps of its resolution `2π/N` rad, so the log's smallest
/// nonzero step, read in the declared unit, is that resolution; degrees logged as rad
/// show steps 57.3× it, revolutions 1/2π of it, and the angle (and every torque from its
/// accelerations) is off by that factor, silently. Checked when the position is not in
/// counts and the model gives the counts per revolution, on at most 65 536 evenly spaced
/// steps, once at least 90 % of them are whole multiples of the smallest
/// ([`POSITION_GRID_SHARE`]). A smallest step a power of two (2 to 64) times the
/// resolution is reported too: an encoder coarser than the model's (the Kalman filter's
/// quantization noise is then too small).
fn position_unit_warning(
    path: &Path,
    samples: &[MeasuredSample],
    encoder: Encoder,
    counts_per_rev: Option<u64>,
) -> Option<Warning> {
    const TAKEN: usize = 1 << 16;
    let counts = counts_per_rev.filter(|&c| c > 0)?;
    if matches!(encoder, Encoder::Counts(_)) || samples.len() < 3 {
        return None;
    }
    let resolution = std::f64::consts::TAU / counts as f64;
    let stride = (samples.len() - 1).div_ceil(TAKEN);
    // Steps far below any resolution (rounding in the logger's digits) are not steps.
    let floor = resolution * 1e-3;
    let steps: Vec<f64> = (0..samples.len() - 1)
        .step_by(stride)
        .map(|k| (samples[k + 1].angle - samples[k].angle).abs())
        .filter(|d| d.is_finite() && *d > floor)
        .collect();
    let smallest = steps.iter().copied().fold(f64::INFINITY, f64::min);
    if steps.len() < 16 || !smallest.is_finite() {
        return None;
    }
    let (mut on_grid, mut one_value) = (0, true);
    for d in &steps {
        let m = d / smallest;
        if (m - m.round()).abs() < 0.01 {
            on_grid += 1;
            one_value &= m.round() == 1.0;
        }
    }
    if (on_grid as f64) < POSITION_GRID_SHARE * steps.len() as f64 {
        return None;
    }
    let ratio = smallest / resolution;
    // A shaft turning steadily by the same whole number of counts every sample shows one
    // step, which says nothing of the resolution: only a step no whole number of counts
    // can make (57.3, 2π) is read then.
    if one_value && ratio > 0.5 && (ratio - ratio.round()).abs() < 0.05 {
        return None;
    }
    let near = |want: f64| (ratio / want - 1.0).abs() < POSITION_STEP_MATCH;
    let declared = encoder.to_rad();
    let figure = crate::diagnostics::figure;
    let message = if let Some(unit) = [Encoder::Rad, Encoder::Deg, Encoder::Rev]
        .into_iter()
        .find(|u| *u != encoder && near(declared / u.to_rad()))
    {
        format!(
            "its smallest step is {} rad, {}× the encoder's resolution (2π/{counts} rad, [model.sensors] encoder_counts_per_rev): as if it were logged in {} and read as {} (the rig file's log.position = \"{}\"), which puts every angle and every torque from its accelerations {}× off. Log the unit the rig file says, or set log.position = \"{}\"",
            figure(smallest),
            figure(ratio),
            unit.word(),
            encoder.word(),
            encoder.word(),
            figure(ratio),
            unit.word(),
        )
    } else if let Some(power) = (1..=6).map(|p| (1u64 << p) as f64).find(|&p| near(p)) {
        format!(
            "its smallest step is {} rad, {power}× the encoder's resolution (2π/{counts} rad): an encoder of {} counts per revolution rather than the model's {counts} ([model.sensors] encoder_counts_per_rev), or a logger that rounds the angle? The Kalman filter's quantization noise, from the model's counts, would then be {power}× too small",
            figure(smallest),
            {
                let c = counts as f64 / power;
                if c.fract() == 0.0 {
                    format!("{c:.0}")
                } else {
                    format!("{c:.2}")
                }
            },
        )
    } else {
        return None;
    };
    Some(Warning {
        file: path.to_path_buf(),
        line: None,
        column: Some("position".to_owned()),
        message,
    })
}

/// The chain's lowest natural frequency on the motor `motor_inertia`, rad/s (`None`
/// when it has none: a detached or massless chain).
fn first_mode(
    motor_inertia: f64,
    p: &flexsense_estimators::flexible_motion_observer::ChainParameters,
) -> Option<f64> {
    let chain = crate::model_section::modal_chain(p, &[], &[]);
    flexsense_sim::modal_analysis(motor_inertia, &chain)
        .undamped_frequencies
        .first()
        .copied()
        .filter(|w| w.is_finite() && *w > 0.0)
}

/// The fit of a run log's rigid-body balance: the least-squares slope of the torque the
/// motor puts into the chain (the reflected torque, from the current) on the chain's
/// total inertia times the encoder's acceleration, both averaged over a triangle two
/// first-mode periods wide on each side (its response is zero at the first mode and
/// falls as 1/ω² past it, so what is left is where the chain moves as one body), and its
/// R². `None` when the log is shorter than 20 such widths or barely moves (the RMS of
/// its second differences at most [`BALANCE_COUNTS`] encoder counts).
fn rigid_balance(
    samples: &[MeasuredSample],
    reflected: &[f64],
    total_inertia: f64,
    first_mode: f64,
    dt: f64,
    resolution: f64,
) -> Option<(f64, f64)> {
    let len = samples.len().min(reflected.len());
    let width = (2.0 * std::f64::consts::TAU / first_mode / dt).ceil();
    if !(width.is_finite() && total_inertia > 0.0) || width * 20.0 > len as f64 {
        return None;
    }
    let w = (width as usize).max(4);
    // θ(c+W) − 2θ(c) + θ(c−W) is the triangle-weighted sum (weights W − |j|, |j| < W)
    // of the second differences dt²·θ̈ around c, exactly: the same weights on the torque
    // give its balance, J·θ̈, without differentiating the encoder's noise.
    let theta = |k: usize| samples[k].angle;
    let (mut boxed, mut triangle) = (0.0, 0.0);
    let mut boxes = std::collections::VecDeque::with_capacity(w + 1);
    let (mut n, mut mx, mut my, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..len {
        boxed += reflected[k];
        if k >= w {
            boxed -= reflected[k - w];
        }
        boxes.push_back(boxed);
        triangle += boxed;
        if boxes.len() > w {
            triangle -= boxes.pop_front().unwrap_or(0.0);
        }
        // `triangle` is centred on c = k − (W − 1) once 2W − 1 torques are in.
        let Some(c) = (k + 1).checked_sub(w) else {
            continue;
        };
        if k + 1 < 2 * w || c < w || c + w >= len {
            continue;
        }
        let x = triangle;
        let y = total_inertia * (theta(c + w) - 2.0 * theta(c) + theta(c - w)) / (dt * dt);
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        // Welford's co-moments.
        n += 1.0;
        let (dx, dy) = (x - mx, y - my);
        mx += dx / n;
        my += dy / n;
        sxx += dx * (x - mx);
        syy += dy * (y - my);
        sxy += dx * (y - my);
    }
    // The encoder's quantization alone moves a second difference by a count or two;
    // below BALANCE_COUNTS the fit would be of that (and the R² gate alone would judge
    // it). Measured on a 1-mass coarse-preset log (0.03 to 0.1 A): a flipped current's
    // motion passed 5 counts and was named; at the 20 counts this was first, a flipped
    // 0.1 A log passed unnamed.
    let moved = (syy / n.max(1.0)).sqrt() * dt * dt / total_inertia;
    if n < 16.0 || moved.is_nan() || moved <= BALANCE_COUNTS * resolution.max(1e-9) || sxx <= 0.0 {
        return None;
    }
    Some((sxy / syy, sxy * sxy / (sxx * syy)))
}

/// The motion below which the balance is not judged, encoder counts (RMS of the
/// second differences over the balance's width).
const BALANCE_COUNTS: f64 = 5.0;

/// The R² from which [`rigid_balance_warning`] speaks. Consistent logs measured: the
/// runs the motor drives (paper IV.A, IV.C, on ideal and coarse sensors) fit with R²
/// 0.995 to 0.9998 and slope 0.99 to 1.01, and with the current's sign flipped, ×1000 or
/// the angles ×4, R² 0.995 and up; runs an environment drives fit far worse (IV.D 0.03,
/// the ten-mass chain 0.38, the contact lever 0.23, the geared joint 0.02), which says
/// nothing about the log.
const BALANCE_R2: f64 = 0.8;

/// The warning for a run log whose current and encoder disagree on the rigid-body
/// balance ([`rigid_balance`]): a consistent log gives a slope about 1 (what is off is
/// the environment's torque, which lowers the R² rather than the slope). Said when the
/// fit's R² is at least [`BALANCE_R2`] and the current's apparent factor `h` is
/// outside 0.5..2: a current read `h` times what it is gives the slope
/// `(h·J_all − J_m)/J_tot` (the rotor's share is taken off by the observer with the
/// encoder's acceleration), so `h` is judged and named: about −1 for a sign flipped against the position's, 1000 for mA logged as
/// A, `1/g` for angles `g` times too large (a unit, the counts per revolution). Phases
/// identified from other, correct logs do not absorb it.
#[allow(clippy::too_many_arguments)] // the log, its observer output and the chain's figures
fn rigid_balance_warning(
    path: &Path,
    samples: &[MeasuredSample],
    reflected: &[f64],
    motor_inertia: f64,
    total_inertia: f64,
    first_mode: f64,
    dt: f64,
    counts_per_rev: Option<u64>,
) -> Option<Warning> {
    let resolution = counts_per_rev.map_or(0.0, |c| std::f64::consts::TAU / c.max(1) as f64);
    let (slope, r2) = rigid_balance(
        samples,
        reflected,
        total_inertia,
        first_mode,
        dt,
        resolution,
    )?;
    let scale = (slope * total_inertia + motor_inertia) / (total_inertia + motor_inertia);
    if r2 < BALANCE_R2 || !scale.is_finite() || (0.5..=2.0).contains(&scale) {
        return None;
    }
    let figure = crate::diagnostics::figure;
    let sign = if scale < 0.0 {
        "the current's sign is flipped against the position's, and "
    } else {
        ""
    };
    let cause = if (-2.0..=-0.5).contains(&scale) {
        "the current's sign is flipped against the position's".to_owned()
    } else if scale.abs() < 0.5 {
        format!(
            "{sign}the angles read {}× too large: the position's unit (log.position) or the counts per revolution ([model.sensors] encoder_counts_per_rev)?",
            figure(1.0 / scale.abs())
        )
    } else {
        format!(
            "{sign}the current reads {}× too large (mA logged as A?), or the angles that much too small",
            figure(scale.abs())
        )
    };
    Some(Warning {
        file: path.to_path_buf(),
        line: None,
        column: None,
        message: format!(
            "the current and the position disagree on the chain's rigid-body motion: over the slow part of the run, the torque the current puts into the chain is {}× the total inertia ({} kg·m²) times the encoder's acceleration (R² {:.2}), where a consistent log gives about 1: as if the current were {}× what moves the motor. Likely {cause}; or the inertias are that far off. Every torque estimate is off with it",
            figure(slope),
            figure(total_inertia),
            r2,
            figure(scale),
        ),
    })
}

fn phase_record(phase: Phase, log: &logs::Log) -> PhaseRecord {
    PhaseRecord {
        phase,
        time: log.time.clone(),
        current: log.samples.iter().map(|s| s.current).collect(),
        angle: log.samples.iter().map(|s| s.angle).collect(),
        velocity: log.samples.iter().map(|s| s.velocity).collect(),
        sensors: log.sensors.clone(),
    }
}

/// Run the estimators on measured logs with a rig file's settings: the same stages as a
/// simulated run ([`crate::estimation`]), without the full-band phase.
pub fn estimate_logs(rig: &Rig, paths: &LogPaths, progress: Progress<'_>) -> Result<Estimated> {
    estimate_logs_streaming(rig, paths, progress, &mut |_, _| Ok(()))
}

/// [`estimate_logs`], handing the run log's measured channels to `shown` as soon as the
/// log is read, before the estimators run (a live recording).
pub fn estimate_logs_streaming(
    rig: &Rig,
    paths: &LogPaths,
    progress: Progress<'_>,
    shown: &mut crate::channels::SeriesSink<'_>,
) -> Result<Estimated> {
    let setup = &rig.setup;
    let mut warnings = Vec::new();
    let mut phases = Vec::new();
    let measured_actuator = matches!(setup.actuator, ActuatorSetup::Measured { .. });
    // The memory the logs read so far take (they share the limit).
    let mut taken = 0u64;
    let unloaded = match (measured_actuator, &paths.unloaded) {
        (true, None) => bail!(
            "the rig file fits phase 1 to a log (identification.actuator has no `known`): give --unloaded LOG.csv"
        ),
        (false, Some(p)) => bail!(
            "{}: --unloaded given, but the rig file knows the actuator (identification.actuator.known): drop one",
            p.display()
        ),
        (false, None) => None,
        (true, Some(p)) => {
            let log = read_log(
                rig,
                p,
                LogKind::Unloaded,
                paths.resample,
                &mut taken,
                &mut warnings,
            )?;
            phases.push(phase_record(Phase::Actuator, &log));
            Some(log.samples)
        }
    };
    let measured_chain = matches!(setup.chain, Some(ChainSetup::Measured(_)));
    let rigid = match (&setup.chain, measured_chain, &paths.rigid) {
        (None, _, Some(p)) => bail!(
            "{}: --rigid given, but the rig's chain has no masses",
            p.display()
        ),
        (Some(_), true, None) => bail!(
            "the rig file fits phase 2 to a log (identification.chain has no `known`): give --rigid LOG.csv"
        ),
        (Some(_), false, Some(p)) => bail!(
            "{}: --rigid given, but the rig file knows the chain (identification.chain.known): drop one",
            p.display()
        ),
        (_, true, Some(p)) => {
            let log = read_log(
                rig,
                p,
                LogKind::Rigid,
                paths.resample,
                &mut taken,
                &mut warnings,
            )?;
            phases.push(phase_record(Phase::Chain, &log));
            Some(log.samples)
        }
        _ => None,
    };
    let before_run = taken;
    let mut run = read_log(
        rig,
        &paths.run,
        LogKind::Run,
        paths.resample,
        &mut taken,
        &mut warnings,
    )?;
    // --band and --detrend judge a conditioned copy of the run's data (when the log has
    // truth columns to judge against): it must fit too.
    if (paths.band.is_some() || paths.detrend) && !run.truth.is_empty() {
        let limit = crate::limits::memory_limit();
        let copy = taken - before_run;
        if taken.saturating_add(copy) > limit {
            bail!(
                "{}: {} rows fit the memory limit of {} once ({} taken by the logs read before), but --band and --detrend keep a second copy of the run's data ({} more): split the log, drop the flag, or raise the limit with --memory-limit",
                paths.run.display(),
                run.time.len(),
                crate::limits::gib(limit),
                crate::limits::gib(before_run),
                crate::limits::gib(copy)
            );
        }
    }
    if run.time.len() > 1 {
        let len = run.time.len() - 1;
        let column = |quantity: &str, unit: &'static str, v: Vec<f64>| Channel {
            quantity: quantity.into(),
            source: Source::Measured,
            unit,
            values: v,
        };
        let s = &run.samples[..len];
        shown(
            &run.time[..len],
            &[
                column(
                    &rig.setup.model.encoder_channel(),
                    "rad",
                    s.iter().map(|x| x.angle).collect(),
                ),
                column(
                    "motor.velocity",
                    "rad/s",
                    s.iter().map(|x| x.velocity).collect(),
                ),
                column("motor.current", "A", s.iter().map(|x| x.current).collect()),
            ],
        )?;
    }
    let mut notes = Vec::new();
    let sensors = std::mem::take(&mut run.sensors);
    let (checked_setup, run_sensors) =
        checked_extra_sensors(setup, &run.samples, sensors, &paths.run, &mut notes);
    let actuator = estimation::identify_actuator(setup, unloaded.as_deref())
        .with_context(|| unloaded_context(paths))?;
    for why in actuator
        .rejected
        .iter()
        .map(|(_, w)| w)
        .chain(&actuator.doubt)
    {
        notes.push(match &paths.unloaded {
            Some(p) => format!("{}: {why}", p.display()),
            None => why.clone(),
        });
    }
    let stiffness = match estimation::identify_chain(setup, &actuator.report, rigid.as_deref()) {
        Ok(s) => s,
        Err(e) => {
            notes.push(format!("{}: {e:#}", rigid_context(paths)));
            None
        }
    };
    let chain = estimation::choose_chain(setup, &actuator.report, stiffness.as_ref(), None);
    let est = estimation::run_estimators(
        checked_setup.as_ref().unwrap_or(setup),
        &actuator.report,
        &chain,
        &run.time,
        &run.samples,
        &run_sensors,
        progress,
    )
    .with_context(|| format!("{}: the estimators failed", paths.run.display()))?;
    let reflected = est
        .channels
        .iter()
        .find(|c| c.quantity == "reflected_torque")
        .map(|c| c.values.as_slice());
    let first_mode = chain
        .params
        .as_ref()
        .and_then(|p| first_mode(actuator.report.rotor_inertia(), p));
    if let (Some(reflected), Some(mode)) = (reflected, first_mode) {
        warnings.extend(rigid_balance_warning(
            &paths.run,
            &run.samples,
            reflected,
            actuator.report.rotor_inertia(),
            chain.total_inertia,
            mode,
            setup.sample_period,
            setup.model.encoder_counts_per_rev,
        ));
    }
    notes.extend(chain.warnings.iter().cloned());
    notes.extend(est.warnings.iter().cloned());
    let motor_inertia = actuator.report.rotor_inertia();
    let identified = Identified {
        actuator,
        stiffness,
        fullband: None,
        chain,
    };
    let (parameters, mut reports) =
        estimation::identification_results(&identified, &est.tuned, &setup.model);
    let mut data = RunData {
        scenario: rig.name.clone(),
        time: est.time.clone(),
        inertias: identified
            .chain
            .params
            .as_ref()
            .map_or_else(|| setup.model.inertias.clone(), |c| c.inertias.clone()),
        motor_inertia,
        channels: est.channels,
        reports: Vec::new(),
        filtered_for: FILTERED_LABELS.map(str::to_owned).to_vec(),
        oracle_methods: Vec::new(),
        bodies: Vec::new(),
        contacts: Default::default(),
    };
    add_truth(&mut data, &run.truth, rig, &paths.run, &mut notes);
    let conditioning = paths.band.is_some() || paths.detrend;
    if conditioning && run.truth.is_empty() {
        notes.push(
            "--band and --detrend condition the errors against the run log's truth.* columns, and it has none: ignored"
                .to_owned(),
        );
    }
    // The settling window counts from the log's first stamp, wherever its clock starts.
    let settle = setup.settle + data.time.first().copied().unwrap_or(0.0);
    let errors = if conditioning && !run.truth.is_empty() {
        let judged = conditioned(&data, paths.band, paths.detrend)?;
        crate::metrics::signal_results(&judged, settle, &|_| Vec::new())
    } else {
        crate::metrics::signal_results(&data, settle, &|_| Vec::new())
    };
    let signals = signal_summaries(&data, setup.settle);
    reports.push(TextReport {
        title: "Run summary".into(),
        markdown: summary_markdown(rig, paths, &parameters, &signals, &notes),
    });
    reports.insert(
        0,
        TextReport {
            title: crate::report::SCORECARD.into(),
            markdown: crate::report::scorecard(&parameters, &[]),
        },
    );
    data.reports = reports;
    Ok(Estimated {
        data,
        parameters,
        signals,
        errors,
        phases,
        warnings,
        notes,
    })
}

/// The run log's `truth.<quantity>` columns as truth channels of `data`, cut to its
/// estimates' length; a column no estimate matches is a note. A mass angle's truth
/// without its deflection's gives the deflection's, `θ_m - θ_i`, with `θ_m` from
/// `truth.motor.angle` or, without it, the encoder (its quantization is then in the
/// truth: said in a note). The columns are each body's own (physical) values; with
/// gears they are referred to the motor first, as the estimates are
/// ([`crate::setup::PhysicalChain::referred_factor`]).
fn add_truth(
    data: &mut RunData,
    truth: &[(String, Vec<f64>)],
    rig: &Rig,
    log: &Path,
    notes: &mut Vec<String>,
) {
    let n = data.time.len();
    let chain = &rig.setup.model.physical;
    let loaded = rig.setup.external_mass();
    let truth: Vec<(String, Vec<f64>)> = truth
        .iter()
        .map(|(q, v)| {
            let f = chain.referred_factor(q, loaded);
            (q.clone(), v.iter().map(|x| x * f).collect())
        })
        .collect();
    let given = |q: &str| truth.iter().find(|(t, _)| t == q).map(|(_, v)| v);
    let mut columns: Vec<(String, Vec<f64>)> = truth.clone();
    for (q, v) in &truth {
        let Some(mass) = q.strip_suffix(".angle").filter(|m| m.starts_with("mass")) else {
            continue;
        };
        let deflection = format!("{mass}.deflection");
        if given(&deflection).is_some() {
            continue;
        }
        let motor = match given("motor.angle") {
            Some(m) => m.clone(),
            None => {
                notes.push(format!(
                    "{}: column `truth.{q}`: {deflection}'s truth is the encoder's angle minus it (no truth.motor.angle column): the encoder's quantization is in that truth",
                    log.display()
                ));
                match data.channel("motor.angle", &Source::Measured) {
                    Some(c) => c.values.clone(),
                    None => continue,
                }
            }
        };
        let d: Vec<f64> = motor.iter().zip(v).map(|(m, a)| m - a).collect();
        columns.push((deflection, d));
    }
    let mut unused = Vec::new();
    for (q, mut v) in columns {
        let unit = data
            .channels
            .iter()
            .find(|c| c.quantity == q && c.source != Source::Truth)
            .map(|c| c.unit);
        match unit {
            Some(unit) => {
                v.truncate(n);
                data.channels.push(Channel {
                    quantity: q,
                    source: Source::Truth,
                    unit,
                    values: v,
                });
            }
            None if q == "motor.angle" => {}
            None => unused.push(q),
        }
    }
    // One note a column for the first few, then one for the rest.
    let named = crate::logs::UNUSED_WARNINGS;
    let estimated = estimated_quantities(data).join(", ");
    for q in unused.iter().take(named) {
        notes.push(format!(
            "{}: column `truth.{q}`: no estimate of {q} in this run (the rig's methods give {estimated}); not used",
            log.display(),
        ));
    }
    if unused.len() > named {
        notes.push(format!(
            "{}: and {} more truth columns with no estimate in this run; not used",
            log.display(),
            unused.len() - named
        ));
    }
}

/// A copy of `data` for judging: every quantity that has a truth, its truth and its
/// estimates each [`condition`]ed; the `.std` channels left out (a σ of the unfiltered
/// estimate says nothing of the filtered one, so there is no coverage).
fn conditioned(data: &RunData, band: Option<(f64, f64)>, detrend: bool) -> Result<RunData> {
    let dt = match data.time.as_slice() {
        [a, b, ..] => b - a,
        _ => return Ok(data.clone()),
    };
    if let Some((lo, hi)) = band {
        let nyquist = std::f64::consts::PI / dt;
        anyhow::ensure!(
            hi <= nyquist,
            "--band: {hi} rad/s is above the logs' Nyquist frequency ({nyquist:.1} rad/s)"
        );
        // The record's DFT bins, k·2π/(n dt): one besides the DC bin must fall in the
        // band, or every conditioned series is zero, or a constant (its mean), and every
        // error with it.
        let n = data.time.len();
        let bin = std::f64::consts::TAU / (n as f64 * dt);
        let first = (lo / bin).ceil().max(1.0);
        anyhow::ensure!(
            first * bin <= hi && first <= (n / 2) as f64,
            "--band: {lo}..{hi} rad/s holds none of the run log's frequencies above 0 (its DFT bins are {bin:.4} rad/s apart over its {:.3} s): widen the band",
            n as f64 * dt
        );
    }
    let mut out = data.clone();
    out.channels.retain(|c| !c.quantity.ends_with(".std"));
    let truths: Vec<String> = data
        .channels
        .iter()
        .filter(|c| c.source == Source::Truth)
        .map(|c| c.quantity.clone())
        .collect();
    for c in &mut out.channels {
        if truths.contains(&c.quantity) {
            c.values = condition(&c.values, dt, band, detrend);
        }
    }
    Ok(out)
}

/// `v` (sampled every `dt` s) without its least-squares line when `detrend`, then, with a
/// `band` `(lo, hi)` rad/s, with every DFT bin outside it zeroed (zero phase; over the
/// whole record, so the record's two ends meet: detrending first keeps that step small).
pub fn condition(v: &[f64], dt: f64, band: Option<(f64, f64)>, detrend: bool) -> Vec<f64> {
    let mut x: Vec<f64> = if detrend {
        let line = crate::metrics::trend(v);
        v.iter().zip(&line).map(|(a, b)| a - b).collect()
    } else {
        v.to_vec()
    };
    let Some((lo, hi)) = band else {
        return x;
    };
    let n = x.len();
    if n < 2 {
        return x;
    }
    use rustfft::num_complex::Complex;
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&r| Complex::new(r, 0.0)).collect();
    let mut planner = rustfft::FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut buf);
    let bin = std::f64::consts::TAU / (n as f64 * dt);
    for (k, b) in buf.iter_mut().enumerate() {
        let w = bin * k.min(n - k) as f64;
        if w < lo || w > hi {
            *b = Complex::new(0.0, 0.0);
        }
    }
    planner.plan_fft_inverse(n).process(&mut buf);
    for (r, b) in x.iter_mut().zip(&buf) {
        *r = b.re / n as f64;
    }
    x
}

/// The quantities the run's estimates cover, each once.
fn estimated_quantities(data: &RunData) -> Vec<String> {
    let mut q: Vec<String> = Vec::new();
    for c in &data.channels {
        if matches!(c.source, Source::Estimate(_))
            && crate::metrics::is_judged(&c.quantity)
            && !q.contains(&c.quantity)
        {
            q.push(c.quantity.clone());
        }
    }
    q
}

fn unloaded_context(paths: &LogPaths) -> String {
    match &paths.unloaded {
        Some(p) => format!("{}: phase 1 failed", p.display()),
        None => "phase 1 failed".to_owned(),
    }
}

fn rigid_context(paths: &LogPaths) -> String {
    match &paths.rigid {
        Some(p) => format!("{}: phase 2 failed", p.display()),
        None => "phase 2 failed".to_owned(),
    }
}

/// RMS and largest magnitude of every estimate from `settle` seconds after the first sample.
pub fn signal_summaries(data: &RunData, settle: f64) -> Vec<SignalSummary> {
    let t0 = data.time.first().copied().unwrap_or(0.0);
    let start = data
        .time
        .iter()
        .position(|&t| t - t0 >= settle)
        .unwrap_or(data.time.len());
    data.channels
        .iter()
        .filter_map(|c| {
            let Source::Estimate(method) = &c.source else {
                return None;
            };
            let v = &c.values[start.min(c.values.len())..];
            let count = v.len().max(1) as f64;
            Some(SignalSummary {
                name: c.quantity.clone(),
                method: method.clone(),
                rms: (v.iter().map(|x| x * x).sum::<f64>() / count).sqrt(),
                max_abs: v.iter().fold(0.0, |m, x| m.max(x.abs())),
            })
        })
        .collect()
}

/// The signal table of `estimate` (no truth: each estimate's RMS and largest value).
pub fn signal_table(signals: &[SignalSummary]) -> String {
    signal_rows(signals).to_text()
}

/// The rows of [`signal_table`], for the console or markdown.
pub fn signal_rows(signals: &[SignalSummary]) -> Table {
    let mut t = Table::new([
        ("signal", Align::Left),
        ("method", Align::Left),
        ("RMS", Align::Right),
        ("max |x|", Align::Right),
    ]);
    for r in signals {
        t.row([
            r.name.clone(),
            r.method.clone(),
            format!("{:.4e}", r.rms),
            format!("{:.4e}", r.max_abs),
        ]);
    }
    t
}

fn summary_markdown(
    rig: &Rig,
    paths: &LogPaths,
    params: &[ParameterResult],
    signals: &[SignalSummary],
    notes: &[String],
) -> String {
    let mut s = format!(
        "# {} (measured)\n\n{}\n\nRun log: `{}`. No truth: parameters without errors, signals by their RMS after {} s.\n\n",
        rig.name,
        rig.description,
        paths.run.display(),
        rig.setup.settle
    );
    for n in notes {
        s.push_str(&format!("Warning: {n}\n\n"));
    }
    // The console's tables, as markdown: the same columns in the same order.
    if !params.is_empty() {
        s.push_str(&crate::report::parameter_rows(params).to_markdown());
        s.push('\n');
    }
    s.push_str(&signal_rows(signals).to_markdown());
    s
}

/// Write the JSON report of `estimate`.
pub fn write_json(path: &Path, e: &Estimated) -> Result<()> {
    let doc = JsonReport {
        scenario: &e.data.scenario,
        parameters: &e.parameters,
        signals: &e.signals,
        errors: &e.errors,
        expectations: [],
    };
    let text = serde_json::to_string_pretty(&doc)?;
    crate::files::write(path, (text + "\n").as_bytes())
}

/// Write `signals.csv` and `identification.csv` as `run --csv` does (no truth columns).
pub fn write_csv(dir: &Path, e: &Estimated) -> Result<()> {
    let outcome = Outcome {
        data: e.data.clone(),
        parameters: e.parameters.clone(),
        signals: Vec::new(),
        expectations: Vec::new(),
        phases: e.phases.clone(),
        run_record: PhaseRecord::empty(Phase::Run),
        warnings: e.notes.clone(),
        samples: e.data.time.len(),
        kept: true,
    };
    crate::report::write_csv(dir, &outcome)
}

/// The file names `--export-logs` writes into its directory.
pub const EXPORTED: [&str; 4] = ["rig.toml", "unloaded.csv", "rigid.csv", "run.csv"];

/// Write a simulated experiment as logs plus a matching rig file into `dir`: `rig.toml`,
/// `run.csv`, and `unloaded.csv` / `rigid.csv` for the phases the scenario measures. The
/// logs hold exactly the samples the estimators consumed. Returns the files written.
pub fn export_logs(dir: &Path, plan: &Plan, outcome: &Outcome) -> Result<Vec<PathBuf>> {
    let rig = Rig::of_plan(plan)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    let rig_path = rig::rig_path(dir);
    let header = format!(
        "flexsense rig file, exported by `flexsense run --export-logs` from scenario {:?}\n\
         ({}). In this directory, try:\n\
         flexsense estimate --rig rig.toml{}{} --run run.csv",
        plan.name,
        plan.description.lines().next().unwrap_or(""),
        if outcome.phases.iter().any(|p| p.phase == Phase::Actuator) {
            " --unloaded unloaded.csv"
        } else {
            ""
        },
        if outcome.phases.iter().any(|p| p.phase == Phase::Chain) {
            " --rigid rigid.csv"
        } else {
            ""
        },
    );
    let mut text: String = header.lines().map(|l| format!("# {l}\n")).collect();
    text.push('\n');
    text.push_str(&rig.to_toml()?);
    crate::files::write(&rig_path, text.as_bytes())
        .with_context(|| format!("cannot write {}", rig_path.display()))?;
    written.push(rig_path);
    let mut write = |r: &PhaseRecord| -> Result<()> {
        // A reported-only full-band fit has no rig-file phase (Rig::of_plan).
        let Some(name) = r.phase.log_file() else {
            return Ok(());
        };
        let what = match r.phase {
            Phase::Actuator => "phase 1 (unloaded actuator)",
            Phase::Chain => "phase 2 (rigid-band excitation)",
            Phase::Fullband | Phase::Run => "main run",
        };
        let path = dir.join(name);
        let samples: Vec<MeasuredSample> = (0..r.time.len())
            .map(|k| MeasuredSample {
                current: r.current[k],
                angle: r.angle[k],
                velocity: r.velocity[k],
            })
            .collect();
        let comment = format!(
            "{what} of scenario {:?}, simulated by flexsense (seed {}); position in {}",
            plan.name,
            plan.seed,
            match rig.encoder {
                Encoder::Counts(c) => format!("counts ({c} per revolution)"),
                other => other.word().to_owned(),
            }
        );
        // The main run carries the simulator's truth of the external torque, every mass's
        // deflection and every link's twist, so that `estimate` on it reports run's errors
        // of those. Estimates (and so these channels) stop one sample short of the log:
        // the last row repeats the one before.
        let truth: Vec<(String, Vec<f64>)> = if r.phase == Phase::Run {
            outcome
                .data
                .channels
                .iter()
                .filter(|c| {
                    c.source == Source::Truth
                        && (c.quantity == "external_torque"
                            || (c.quantity.starts_with("mass")
                                && c.quantity.ends_with(".deflection"))
                            || c.quantity.ends_with(".twist"))
                })
                .map(|c| {
                    // Each body's own units, as a rig's truth sensors would log them.
                    let f = plan
                        .setup
                        .model
                        .physical
                        .referred_factor(&c.quantity, plan.setup.external_mass());
                    let mut v: Vec<f64> = c.values.iter().map(|x| x / f).collect();
                    v.truncate(samples.len());
                    while v.len() < samples.len() {
                        v.push(v.last().copied().unwrap_or(0.0));
                    }
                    (c.quantity.clone(), v)
                })
                .collect()
        } else {
            Vec::new()
        };
        let comment = if truth.is_empty() {
            comment
        } else {
            format!(
                "{comment}\ntruth.* columns: the simulator's truth (SI units; the last row repeats the one before)"
            )
        };
        let columns: Vec<(&str, &[f64])> = truth
            .iter()
            .map(|(q, v)| (q.as_str(), v.as_slice()))
            .collect();
        // The extra sensors' readings in the log's units (encoder counts whole).
        let sensor_columns = rig.sensor_columns();
        let raw: Vec<Vec<f64>> = r
            .sensors
            .iter()
            .zip(&sensor_columns)
            .zip(&rig.setup.model.extra_sensors)
            .map(|((v, c), spec)| {
                let counts = matches!(rig.sensor_unit(spec), Some(Encoder::Counts(_)));
                v.iter()
                    .map(|x| {
                        if counts {
                            (x / c.scale).round()
                        } else {
                            x / c.scale
                        }
                    })
                    .collect()
            })
            .collect();
        let sensors: Vec<(&str, &[f64])> = sensor_columns
            .iter()
            .zip(&raw)
            .map(|(c, v)| (c.name.as_str(), v.as_slice()))
            .collect();
        logs::write(
            &path,
            &comment,
            &r.time,
            &samples,
            rig.encoder,
            rig.input,
            &sensors,
            &columns,
        )
        .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
        Ok(())
    };
    for p in outcome.phases.iter().chain([&outcome.run_record]) {
        write(p)?;
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow sine through an encoder of `counts` per revolution, its angle in rad times
    /// `scale` (a log in another unit than the rig file says: `180/π` for degrees read
    /// as rad).
    fn quantized(counts: f64, scale: f64) -> Vec<MeasuredSample> {
        let q = std::f64::consts::TAU / counts;
        (0..5000)
            .map(|k| MeasuredSample {
                current: 0.0,
                angle: ((0.3 * (k as f64 * 2e-3).sin()) / q).round() * q * scale,
                velocity: 0.0,
            })
            .collect()
    }

    /// A run a rigid body makes of the motor's torque: the reflected torque a current
    /// read `h` times what it is gives (the observer takes the rotor's share off with
    /// the encoder's acceleration), with the angles read `g` times what they are, plus an
    /// environment's torque `env(t)`.
    fn balance_log(h: f64, g: f64, env: &dyn Fn(f64) -> f64) -> (Vec<MeasuredSample>, Vec<f64>) {
        let (jm, jt, dt) = (2e-5, 1.6e-3, 1e-3);
        let theta = |t: f64| 0.5 * (1.3 * t).sin() + 0.2 * (3.1 * t).sin();
        let accel = |t: f64| -0.5 * 1.69 * (1.3 * t).sin() - 0.2 * 9.61 * (3.1 * t).sin();
        (0..20_000)
            .map(|k| {
                let t = k as f64 * dt;
                let motor = (jm + jt) * accel(t) + env(t);
                let sample = MeasuredSample {
                    current: 0.0,
                    angle: g * theta(t),
                    velocity: 0.0,
                };
                (sample, h * motor - jm * g * accel(t))
            })
            .unzip()
    }

    /// A consistent log says nothing; a current flipped, in mA, or angles 4× too large
    /// are named with their factor; a run an environment drives (the fit explains little)
    /// says nothing even when flipped, and neither does a log too short for the mode.
    #[test]
    fn the_rigid_body_balance_names_a_flipped_or_scaled_current_or_angle() {
        let path = Path::new("run.csv");
        let warn = |h: f64, g: f64, env: &dyn Fn(f64) -> f64| {
            let (samples, reflected) = balance_log(h, g, env);
            rigid_balance_warning(path, &samples, &reflected, 2e-5, 1.6e-3, 50.0, 1e-3, None)
                .map(|w| w.message)
        };
        let quiet = |_: f64| 0.0;
        assert_eq!(warn(1.0, 1.0, &quiet), None);
        // 30 % of an inertia unmodelled is not a slip.
        assert_eq!(warn(1.3, 1.0, &quiet), None);
        let m = warn(-1.0, 1.0, &quiet).unwrap();
        assert!(
            m.contains("sign is flipped") && m.contains("current were -1.00"),
            "{m}"
        );
        let m = warn(1000.0, 1.0, &quiet).unwrap();
        assert!(m.contains("current reads 1000.0"), "{m}");
        let m = warn(1.0, 4.0, &quiet).unwrap();
        assert!(m.contains("angles read 4.00"), "{m}");
        // mA with the sign flipped: both said.
        let m = warn(-1000.0, 1.0, &quiet).unwrap();
        assert!(
            m.contains("sign is flipped") && m.contains("current reads 1000.0"),
            "{m}"
        );
        // An environment's torque three times the motion's, at its own frequency.
        let env = |t: f64| 3.0 * 1.6e-3 * 2.0 * (0.37 * t + 1.0).sin();
        assert_eq!(warn(-1.0, 1.0, &env), None);
        // A coarse encoder: judged while the motion's second differences pass
        // BALANCE_COUNTS counts (at 800 counts per revolution, which the first gate of
        // 20 counts let pass unnamed: judged there from 1600), not at 200.
        let coarse = |counts: u64| {
            let (samples, reflected) = balance_log(-1.0, 1.0, &quiet);
            rigid_balance_warning(
                path,
                &samples,
                &reflected,
                2e-5,
                1.6e-3,
                50.0,
                1e-3,
                Some(counts),
            )
        };
        let m = coarse(800)
            .expect("5 to 20 counts of motion: judged")
            .message;
        assert!(m.contains("sign is flipped"), "{m}");
        assert_eq!(coarse(200), None, "under 5 counts: not judged");
        // Too short for a 0.5 rad/s first mode: not judged.
        let (samples, reflected) = balance_log(-1.0, 1.0, &quiet);
        assert_eq!(
            rigid_balance_warning(path, &samples, &reflected, 2e-5, 1.6e-3, 0.5, 1e-3, None),
            None
        );
    }

    /// Degrees or revolutions read as rad, and rad read as degrees, are named with their
    /// factor; an encoder 4× coarser than the model's is named; the declared unit, an
    /// unquantized angle, a log in counts and a model without counts give nothing.
    #[test]
    fn a_position_in_another_unit_than_declared_is_named_by_its_smallest_step() {
        let path = Path::new("run.csv");
        let warn = |samples: &[MeasuredSample], encoder: Encoder, counts: Option<u64>| {
            position_unit_warning(path, samples, encoder, counts).map(|w| w.message)
        };
        let deg = 180.0 / std::f64::consts::PI;
        let rad = quantized(65536.0, 1.0);
        assert_eq!(warn(&rad, Encoder::Rad, Some(65536)), None);
        let m = warn(&quantized(65536.0, deg), Encoder::Rad, Some(65536)).unwrap();
        assert!(
            m.contains("logged in deg and read as rad") && m.contains("57.29"),
            "{m}"
        );
        let m = warn(&quantized(65536.0, 1.0 / deg), Encoder::Deg, Some(65536)).unwrap();
        assert!(m.contains("logged in rad and read as deg"), "{m}");
        let rev = 1.0 / std::f64::consts::TAU;
        let m = warn(&quantized(65536.0, rev), Encoder::Rad, Some(65536)).unwrap();
        assert!(m.contains("logged in rev and read as rad"), "{m}");
        let m = warn(&quantized(16384.0, 1.0), Encoder::Rad, Some(65536)).unwrap();
        assert!(
            m.contains("4× the encoder's resolution") && m.contains("16384 counts"),
            "{m}"
        );
        // Not quantized (an interpolating encoder, a filtered angle): no grid, no claim.
        let smooth: Vec<MeasuredSample> = (0..5000)
            .map(|k| MeasuredSample {
                current: 0.0,
                angle: 0.3 * (k as f64 * 2e-3).sin() * deg,
                velocity: 0.0,
            })
            .collect();
        assert_eq!(warn(&smooth, Encoder::Rad, Some(65536)), None);
        // A shaft that never slows below 56 counts a sample (56 to 58, never 57.3 of a
        // grid): no degrees claimed.
        let q = std::f64::consts::TAU / 65536.0;
        let fast: Vec<MeasuredSample> = (0..5000)
            .map(|k| MeasuredSample {
                current: 0.0,
                angle: (57 * k + (k * 7919) % 2) as f64 * q,
                velocity: 0.0,
            })
            .collect();
        assert_eq!(warn(&fast, Encoder::Rad, Some(65536)), None);
        // A shaft turning steadily by 2 or 57 counts every sample (never 1): one step
        // value, a whole number of counts, no claim; a degree log turning one count a
        // sample is still named (57.3 counts is no whole number).
        for n in [2, 4, 57] {
            let steady: Vec<MeasuredSample> = (0..5000)
                .map(|k| MeasuredSample {
                    current: 0.0,
                    angle: (n * k) as f64 * q,
                    velocity: 0.0,
                })
                .collect();
            assert_eq!(warn(&steady, Encoder::Rad, Some(65536)), None, "{n}");
        }
        let steady_deg: Vec<MeasuredSample> = (0..5000)
            .map(|k| MeasuredSample {
                current: 0.0,
                angle: k as f64 * q * deg,
                velocity: 0.0,
            })
            .collect();
        let m = warn(&steady_deg, Encoder::Rad, Some(65536)).unwrap();
        assert!(m.contains("logged in deg"), "{m}");
        assert_eq!(warn(&quantized(65536.0, deg), Encoder::Rad, None), None);
        assert_eq!(
            warn(
                &quantized(65536.0, deg),
                Encoder::Counts(65536),
                Some(65536)
            ),
            None
        );
        assert_eq!(warn(&rad[..2], Encoder::Rad, Some(65536)), None);
    }

    /// The slope of a line, a flipped one and a constant; the non-finite pairs left out;
    /// no slope against a still or too short `x`.
    #[test]
    fn the_follow_slope_is_the_least_squares_slope_of_the_finite_pairs() {
        let x: Vec<f64> = (0..200)
            .map(|i| (i as f64 * 0.05).sin() * 3.0 + 0.01 * i as f64)
            .collect();
        let slope = |f: &dyn Fn(f64) -> f64| follow_slope(x.len(), |i| (x[i], f(x[i])));
        for k in [1.0, -1.0, 8.0, 1.0 / 57.3] {
            let s = slope(&|v| k * v + 4.0).unwrap();
            assert!((s - k).abs() < 1e-12 * k.abs().max(1.0), "{k}: {s}");
        }
        assert_eq!(slope(&|_| 2.5), Some(0.0));
        let mut y: Vec<f64> = x.iter().map(|v| -v).collect();
        y[3] = f64::NAN;
        y[7] = f64::INFINITY;
        assert!((follow_slope(x.len(), |i| (x[i], y[i])).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(follow_slope(x.len(), |i| (1.0, x[i])), None);
        assert_eq!(follow_slope(1, |i| (x[i], x[i])), None);
        assert_eq!(follow_slope(x.len(), |_| (f64::NAN, 1.0)), None);
    }

    /// A Gaussian white noise of unit σ (Box-Muller on a fixed xorshift sequence).
    fn white(n: usize) -> Vec<f64> {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u, v) = (uniform(), uniform());
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect()
    }

    fn noise_of(x: &[f64]) -> Option<f64> {
        sample_noise(x.len(), |k| x[k])
    }

    #[test]
    fn the_sample_noise_is_the_white_noises_sigma_and_ignores_slow_signals_and_steps() {
        // σ recovered within 3 % (measured: 1.3 %, and 1.1 % on the long log below).
        let noise: Vec<f64> = white(20_000).iter().map(|x| 0.005 * x).collect();
        let seen = noise_of(&noise).unwrap();
        assert!((seen / 0.005 - 1.0).abs() < 0.03, "{seen}");
        // A 1 A sine at a hundredth of the sample rate, with steps every 1000 samples,
        // on the same noise: the signal adds little (measured: 3.4 % above the noise's σ).
        let signal: Vec<f64> = noise
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let t = k as f64;
                (std::f64::consts::TAU * t / 100.0).sin() + f64::from((k / 1000) as u32 % 2) + e
            })
            .collect();
        let seen = noise_of(&signal).unwrap();
        assert!(seen < 0.005 * 1.07, "{seen}");
        // The same noise in mA: 1000×, past the warning's ratio.
        let milli: Vec<f64> = noise.iter().map(|x| 1e3 * x).collect();
        assert!(noise_of(&milli).unwrap() / 0.005 > CURRENT_NOISE_RATIO_WARNING);
        // Too short, or not finite: no figure.
        assert_eq!(noise_of(&noise[..15]), None);
        let mut bad = noise.clone();
        bad[7] = f64::NAN;
        assert_eq!(noise_of(&bad), None);
        // A log longer than the differences taken: the same figure from a subsample.
        let long: Vec<f64> = white(300_000).iter().map(|x| 0.005 * x).collect();
        let seen = noise_of(&long).unwrap();
        assert!((seen / 0.005 - 1.0).abs() < 0.03, "{seen}");
    }
}
