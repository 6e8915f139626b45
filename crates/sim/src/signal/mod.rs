//! Signal sources: current-command inputs (A) and external torques (N·m) alike.
//!
//! A [`Signal`] is a description (plain data, cheap to clone and compare); a
//! [`SignalGenerator`] is its validated, ready-to-run form at one sample period:
//! [`SignalGenerator::next`] yields the value at `t_k = k·dt` for `k = 0, 1, 2, …`
//! and never allocates. Everything is deterministic: the same signal (and seed)
//! gives a bit-identical sequence, and [`SignalGenerator::reset`] restarts it.
//!
//! Signals are functions of time defined for every `t` (also `t < 0`, which
//! matters under [`Signal::Delayed`]): see each variant for its value outside
//! its natural interval. [`Signal::Shaped`] is the exception: it is a causal
//! digital filter on the sampled inner sequence, see [`Shaper`].
//!
//! Units: values are in the unit of the quantity driven (A for a current
//! command, N·m for an external torque); times in s; frequencies in rad/s
//! (angular), phases in rad.
//!
//! Switching instants: a time (step time, pulse start/end, window edges) that
//! lies within `1e-9·dt` of a sample instant counts as that instant, so
//! `Step { time: 0.01, .. }` at `dt = 1e-4` switches exactly at `k = 100`.

mod fft;
mod generator;
mod samples;

pub use generator::{MAX_EXACT_IMPULSES, MAX_MAGNITUDE, MAX_SHAPER_SAMPLES, SignalGenerator};
pub use samples::SampledSignal;

use std::path::PathBuf;

/// One sinusoid `amplitude · sin(frequency · t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sine {
    /// Amplitude (peak), unit of the signal (A or N·m); any finite value.
    pub amplitude: f64,
    /// Angular frequency `ω`, rad/s, `0 ≤ ω < π/dt` (below Nyquist).
    pub frequency: f64,
    /// Phase `φ`, rad; any finite value.
    pub phase: f64,
}

impl Sine {
    /// `amplitude · sin(frequency · t)`: zero phase.
    pub fn new(amplitude: f64, frequency: f64) -> Self {
        Self {
            amplitude,
            frequency,
            phase: 0.0,
        }
    }
}

/// How a [`Signal::Multisine`] sets the amplitude of its lines (all lines equal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MultisineAmplitude {
    /// RMS value of the whole multisine, unit of the signal (≥ 0): each of the
    /// `N` lines gets amplitude `rms · √(2/N)`.
    Rms(f64),
    /// Peak amplitude of every line, unit of the signal (≥ 0).
    PerLine(f64),
}

/// Phases of the lines of a [`Signal::Multisine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MultisinePhases {
    /// Schroeder phases `φ_i = -π i (i - 1) / N` (`i = 1..N`, lines in the
    /// given order): a low crest factor for equal-amplitude lines.
    Schroeder,
    /// Independent uniform phases in `[0, 2π)` from a ChaCha generator with this seed.
    Random {
        /// Seed of the phase generator.
        seed: u64,
    },
}

/// Frequency law of a [`Signal::Chirp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sweep {
    /// `ω(t) = ω0 + (ω1 - ω0) t / T` (default).
    #[default]
    Linear,
    /// `ω(t) = ω0 (ω1/ω0)^(t/T)`: equal time per octave; both frequencies > 0.
    Logarithmic,
}

/// An input shaper: a filter that removes the energy of the input at one resonance.
///
/// `Zv` and `Zvd` are impulse shapers (Singer & Seering): the output is a sum
/// of delayed, scaled copies of the input, with the delays and amplitudes
/// that cancel the residual vibration of a mode with natural frequency `ω_n`
/// and damping ratio `ζ` (`ω_d = ω_n √(1-ζ²)`, `K = exp(-ζπ/√(1-ζ²))`):
/// - ZV: amplitudes `[1, K] / (1+K)` at delays `[0, π/ω_d]`;
/// - ZVD: amplitudes `[1, 2K, K²] / (1+K)²` at delays `[0, π/ω_d, 2π/ω_d]`:
///   the square of ZV, a double zero, robust to an error in `ω_n`.
///
/// Delays that are not a whole number of samples are realised by linear
/// interpolation between samples. Several shapers in one [`Signal::Shaped`]
/// are applied in cascade (for impulse shapers this is the convolution of
/// their impulse trains). All shapers have unit DC gain.
///
/// With `ζ > 0` the zeros of ZV/ZVD sit on the mode's pole
/// `-ζω_n ± jω_d`, so the residual vibration of the damped mode is cancelled
/// exactly, while on the frequency axis the attenuation at `ω_n` is about
/// `ζπ/2` for ZV (−36 dB at `ζ = 0.01`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shaper {
    /// Zero-vibration shaper (two impulses, length half a damped period).
    Zv {
        /// Natural frequency `ω_n` of the mode, rad/s (> 0, below Nyquist).
        frequency: f64,
        /// Damping ratio `ζ` of the mode, dimensionless (`0 ≤ ζ < 1`).
        damping_ratio: f64,
    },
    /// Zero-vibration-derivative shaper (three impulses, one damped period).
    Zvd {
        /// Natural frequency `ω_n` of the mode, rad/s (> 0, below Nyquist).
        frequency: f64,
        /// Damping ratio `ζ` of the mode, dimensionless (`0 ≤ ζ < 1`).
        damping_ratio: f64,
    },
    /// Second-order notch `H(s) = (s² + ω0²) / (s² + w s + ω0²)`, discretised by
    /// the bilinear transform prewarped at `ω0` (an exact zero at `ω0` in discrete time).
    /// The filter state starts at the steady state of the first input sample.
    Notch {
        /// Notch frequency `ω0`, rad/s (> 0, below Nyquist).
        frequency: f64,
        /// −3 dB bandwidth `w` of the notch, rad/s (> 0); `Q = ω0 / w`.
        width: f64,
    },
}

/// A signal source. See the module docs for units and timing.
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    /// The same value at every sample.
    Constant(f64),
    /// `before` for `t < time`, `after` for `t ≥ time`.
    Step {
        /// Switching time, s (finite, any sign).
        time: f64,
        /// Value before the step.
        before: f64,
        /// Value from the step on.
        after: f64,
    },
    /// `amplitude` on `[start, start + width)`, 0 elsewhere.
    Pulse {
        /// Start time, s (finite).
        start: f64,
        /// Duration, s (> 0).
        width: f64,
        /// Value during the pulse.
        amplitude: f64,
    },
    /// One sinusoid, for all `t`.
    Sine(Sine),
    /// A sum of sinusoids, for all `t` (empty: 0).
    SumOfSines(Vec<Sine>),
    /// Equal-amplitude lines `Σ_i a cos(ω_i t + φ_i)`, for all `t`.
    ///
    /// Put the lines on the grid `2π m / T` of your record length `T` for a
    /// leakage-free DFT.
    Multisine {
        /// Line amplitude, per line or as total RMS.
        amplitude: MultisineAmplitude,
        /// Line frequencies `ω_i`, rad/s (`0 < ω_i < π/dt`, at least one).
        lines: Vec<f64>,
        /// Line phases.
        phases: MultisinePhases,
    },
    /// `amplitude · sin(φ(t))` with `φ(0) = 0` and `φ̇(t) = ω(t)` swept from
    /// `start_frequency` at `t = 0` to `end_frequency` at `t = duration`;
    /// 0 for `t < 0` and `t ≥ duration`.
    Chirp {
        /// Amplitude (peak), unit of the signal.
        amplitude: f64,
        /// Instantaneous frequency at `t = 0`, rad/s (≥ 0; > 0 for a logarithmic sweep).
        start_frequency: f64,
        /// Instantaneous frequency at `t = duration`, rad/s (same bounds, below Nyquist).
        end_frequency: f64,
        /// Sweep duration `T`, s (> 0).
        duration: f64,
        /// Frequency law.
        sweep: Sweep,
    },
    /// Gaussian-like noise with a flat spectrum on `[low, high]` and nothing outside.
    ///
    /// Realised as a random-phase multisine on every DFT line `2π m / (N dt)`
    /// inside the band, `N = 2^20` samples (period `N·dt`, 104.9 s at 10 kHz),
    /// all lines of equal amplitude so that the standard deviation over one
    /// period is exactly `std`. Precomputed once (8 MiB, shared by clones).
    /// Periodic in `t`, also for `t < 0`. At a time between samples
    /// (under [`Signal::Delayed`]) it is linearly interpolated.
    BandLimitedNoise {
        /// Standard deviation, unit of the signal (≥ 0).
        std: f64,
        /// Lower band edge, rad/s (≥ 0).
        low: f64,
        /// Upper band edge, rad/s (`low < high ≤ π/dt`); the band must contain at least one line.
        high: f64,
        /// Seed of the phase generator: same seed, same signal.
        seed: u64,
    },
    /// The inner signal passed through input shapers in cascade (no shapers: unchanged).
    ///
    /// A causal filter on the sampled inner sequence, which is taken as
    /// constant at its first sample before the generator starts (so a
    /// constant passes unchanged).
    Shaped {
        /// The signal to shape.
        signal: Box<Signal>,
        /// The shapers, one per resonance (any mix).
        shapers: Vec<Shaper>,
    },
    /// Samples `(t_i, v_i)` (e.g. from CSV), linearly interpolated, holding the
    /// first value before `t_0` and the last value after the last time.
    Samples(SampledSignal),
    /// The sum of the signals (empty: 0).
    Sum(Vec<Signal>),
    /// `gain · signal(t)`.
    Scaled {
        /// Gain, dimensionless (or a unit conversion), finite.
        gain: f64,
        /// The signal to scale.
        signal: Box<Signal>,
    },
    /// `signal(t - delay)`: the inner signal is run on the shifted time grid
    /// (for `t < delay` it is evaluated at negative times, by its own definition).
    Delayed {
        /// Delay, s (finite, ≥ 0).
        delay: f64,
        /// The signal to delay.
        signal: Box<Signal>,
    },
    /// `signal(t)` on `[start, end)`, 0 elsewhere (`end = None`: no end).
    Window {
        /// First time of the window, s (finite).
        start: f64,
        /// End of the window (excluded), s (> start); `None` = open-ended.
        end: Option<f64>,
        /// The windowed signal.
        signal: Box<Signal>,
    },
}

impl Signal {
    /// Where sampled data inside this signal ([`Signal::Samples`], e.g. a CSV file)
    /// runs out, in this signal's time: `(end, until)`, its last value held from `end`
    /// s on, until `until` s when a window closes then (`None`: to the end). The
    /// earliest such end over the signal's parts; `None` without sampled data, or when a
    /// window closes before the data ends.
    pub fn samples_end(&self) -> Option<(f64, Option<f64>)> {
        match self {
            Signal::Samples(s) => s.times().last().map(|&t| (t, None)),
            Signal::Sum(terms) => terms
                .iter()
                .filter_map(Signal::samples_end)
                .min_by(|a, b| a.0.total_cmp(&b.0)),
            Signal::Shaped { signal, .. } | Signal::Scaled { signal, .. } => signal.samples_end(),
            Signal::Delayed { delay, signal } => signal
                .samples_end()
                .map(|(t, until)| (t + delay, until.map(|u| u + delay))),
            Signal::Window { end, signal, .. } => {
                signal
                    .samples_end()
                    .and_then(|(t, until)| match (until, *end) {
                        (_, Some(e)) if t >= e => None,
                        (Some(u), Some(e)) => Some((t, Some(u.min(e)))),
                        (None, e) => Some((t, e)),
                        (u, None) => Some((t, u)),
                    })
            }
            _ => None,
        }
    }

    /// Validates the signal for sample period `sample_period` (s, > 0) and
    /// builds its generator (precomputing tables and filters).
    pub fn generator(&self, sample_period: f64) -> Result<SignalGenerator, SignalError> {
        SignalGenerator::new(self, sample_period)
    }
}

/// Why a signal could not be built. Messages name the parameter (as a path
/// into the signal, e.g. `Sum[1].Chirp.end_frequency`) or the file, line and column.
#[derive(Debug, thiserror::Error)]
pub enum SignalError {
    /// A parameter out of its domain.
    #[error("{path} = {value}: {requirement}")]
    InvalidParameter {
        /// Where in the signal, e.g. `Shaped.shapers[0].frequency`.
        path: String,
        /// The offending value, formatted.
        value: String,
        /// What is required, e.g. "must be > 0".
        requirement: String,
    },
    /// `SampledSignal::new` with times and values of different lengths.
    #[error("samples: {times} times but {values} values")]
    SampleLengthMismatch {
        /// Number of times.
        times: usize,
        /// Number of values.
        values: usize,
    },
    /// No samples at all.
    #[error("samples: no samples (at least one is needed)")]
    NoSamples,
    /// A time or value that is NaN or infinite, or past [`MAX_MAGNITUDE`].
    #[error(
        "samples: sample {index}: {what} {value:e} is not finite, or past {max:e} in magnitude",
        max = MAX_MAGNITUDE
    )]
    NonFiniteSample {
        /// Sample index (0-based).
        index: usize,
        /// "time" or "value".
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// Times not strictly increasing.
    #[error("samples: sample {index}: time {time} s is not after the previous time {previous} s")]
    NonMonotonicTime {
        /// Sample index (0-based).
        index: usize,
        /// The previous time, s.
        previous: f64,
        /// This time, s.
        time: f64,
    },
    /// The CSV file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The CSV file has no header line, or no data rows.
    #[error("{}: {what}", path.display())]
    CsvEmpty {
        /// The file.
        path: PathBuf,
        /// "no header line" or "no data rows".
        what: &'static str,
    },
    /// A requested column is not in the header.
    #[error("{}:{line}: no column `{column}` in the header ({available})", path.display())]
    CsvMissingColumn {
        /// The file.
        path: PathBuf,
        /// Header line number (1-based).
        line: usize,
        /// The requested column name.
        column: String,
        /// The header's column names, comma-separated.
        available: String,
    },
    /// A data row shorter than the requested column.
    #[error("{}:{line}: column {number} `{column}`: missing (row has {fields} fields)", path.display())]
    CsvMissingField {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Column name.
        column: String,
        /// Column number (1-based).
        number: usize,
        /// Number of fields in the row.
        fields: usize,
    },
    /// A field that is not a finite number.
    #[error("{}:{line}: column {number} `{column}`: `{text}` is not a number (finite, at most {max:e} in magnitude)", path.display(), max = MAX_MAGNITUDE)]
    CsvBadNumber {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Column name.
        column: String,
        /// Column number (1-based).
        number: usize,
        /// The field text.
        text: String,
    },
    /// Time not strictly increasing in a CSV file.
    #[error("{}:{line}: column {number} `{column}`: time {time} s is not after the previous time {previous} s", path.display())]
    CsvNonMonotonicTime {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Time column name.
        column: String,
        /// Time column number (1-based).
        number: usize,
        /// The previous time, s.
        previous: f64,
        /// This time, s.
        time: f64,
    },
}
