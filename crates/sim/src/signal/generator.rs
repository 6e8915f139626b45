//! The runnable form of a [`Signal`]: validation, precomputation and the per-sample evaluation.

use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

use super::fft::fft_in_place;
use super::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Shaper, Signal, SignalError, Sine, Sweep,
};

/// Samples in one period of [`Signal::BandLimitedNoise`].
pub(super) const NOISE_PERIOD_SAMPLES: usize = 1 << 20;

/// A time within this many sample periods of a sample instant counts as that instant.
const INSTANT_TOLERANCE: f64 = 1e-9;

/// A validated signal at one sample period: yields `x(t_k)`, `t_k = k·dt`, `k = 0, 1, …`.
///
/// Built by [`Signal::generator`]. [`next`](Self::next) never allocates.
#[derive(Debug, Clone)]
pub struct SignalGenerator {
    sample_period: f64,
    index: u64,
    root: Node,
}

impl SignalGenerator {
    pub(super) fn new(signal: &Signal, sample_period: f64) -> Result<Self, SignalError> {
        if !(sample_period.is_finite() && sample_period > 0.0) {
            return Err(invalid(
                "sample_period",
                sample_period,
                "must be finite and > 0 s",
            ));
        }
        let root = build(signal, "", sample_period)?;
        Ok(Self {
            sample_period,
            index: 0,
            root,
        })
    }

    /// The value at `t_k = k·dt`, then advances to `k + 1`. The first call gives `t = 0`.
    #[allow(clippy::should_implement_trait)] // an endless stream: `f64`, not `Option<f64>`
    pub fn next(&mut self) -> f64 {
        let t = self.index as f64 * self.sample_period;
        self.index += 1;
        self.root.next(t, self.sample_period)
    }

    /// Back to `k = 0`: the sequence restarts, bit-identical.
    pub fn reset(&mut self) {
        self.index = 0;
        self.root.reset();
    }

    /// The sample period `dt`, s.
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// The index `k` of the value the next call to [`next`](Self::next) returns.
    pub fn index(&self) -> u64 {
        self.index
    }
}

#[derive(Debug, Clone)]
enum Node {
    Constant(f64),
    Step {
        time: f64,
        before: f64,
        after: f64,
    },
    Pulse {
        start: f64,
        end: f64,
        amplitude: f64,
    },
    /// `Σ a sin(ω t + φ)`.
    Sines(Vec<Rotor>),
    Chirp {
        amplitude: f64,
        w0: f64,
        w1: f64,
        duration: f64,
        log: bool,
    },
    /// One period of noise, `table[k]` at `t = k·dt`.
    Noise(NoiseTable),
    Samples {
        signal: SampledSignal,
        cursor: usize,
    },
    Shaped(Box<Shaped>),
    Sum(Vec<Node>),
    Scaled {
        gain: f64,
        inner: Box<Node>,
    },
    Delayed {
        delay: f64,
        inner: Box<Node>,
    },
    Window {
        start: f64,
        end: f64,
        inner: Box<Node>,
    },
}

/// One precomputed noise period, shared by clones (its `Debug` shows only the length).
#[derive(Clone)]
struct NoiseTable(Arc<[f64]>);

impl std::fmt::Debug for NoiseTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "NoiseTable({} samples)", self.0.len())
    }
}

/// `t` at or after `instant`, with the sample-instant tolerance.
fn reached(t: f64, instant: f64, dt: f64) -> bool {
    t >= instant - INSTANT_TOLERANCE * dt
}

impl Node {
    fn next(&mut self, t: f64, dt: f64) -> f64 {
        match self {
            Node::Constant(c) => *c,
            Node::Step {
                time,
                before,
                after,
            } => {
                if reached(t, *time, dt) {
                    *after
                } else {
                    *before
                }
            }
            Node::Pulse {
                start,
                end,
                amplitude,
            } => {
                if reached(t, *start, dt) && !reached(t, *end, dt) {
                    *amplitude
                } else {
                    0.0
                }
            }
            Node::Sines(sines) => sines.iter_mut().map(|s| s.next(t, dt)).sum(),
            Node::Chirp {
                amplitude,
                w0,
                w1,
                duration,
                log,
            } => {
                if t < 0.0 || t >= *duration {
                    return 0.0;
                }
                let phase = if !*log {
                    *w0 * t + (*w1 - *w0) * t * t / (2.0 * *duration)
                } else if w1 == w0 {
                    *w0 * t
                } else {
                    let ln_r = (*w1 / *w0).ln();
                    *w0 * *duration / ln_r * (ln_r * t / *duration).exp_m1()
                };
                *amplitude * phase.sin()
            }
            Node::Noise(NoiseTable(table)) => {
                let n = table.len() as f64;
                let x = t / dt;
                let r = x.round();
                if (x - r).abs() <= 1e-6 {
                    table[r.rem_euclid(n) as usize]
                } else {
                    let f = x.floor();
                    let s = x - f;
                    let i = f.rem_euclid(n) as usize;
                    let j = (i + 1) % table.len();
                    table[i] + s * (table[j] - table[i])
                }
            }
            Node::Samples { signal, cursor } => signal.value_at_from(t, cursor),
            Node::Shaped(shaped) => shaped.next(t, dt),
            Node::Sum(nodes) => nodes.iter_mut().map(|n| n.next(t, dt)).sum(),
            Node::Scaled { gain, inner } => *gain * inner.next(t, dt),
            Node::Delayed { delay, inner } => inner.next(t - *delay, dt),
            Node::Window { start, end, inner } => {
                let x = inner.next(t, dt);
                if reached(t, *start, dt) && !reached(t, *end, dt) {
                    x
                } else {
                    0.0
                }
            }
        }
    }

    fn reset(&mut self) {
        match self {
            Node::Samples { cursor, .. } => *cursor = 0,
            Node::Sines(sines) => sines.iter_mut().for_each(Rotor::reset),
            Node::Shaped(shaped) => shaped.reset(),
            Node::Sum(nodes) => nodes.iter_mut().for_each(Node::reset),
            Node::Scaled { inner, .. }
            | Node::Delayed { inner, .. }
            | Node::Window { inner, .. } => inner.reset(),
            Node::Constant(_)
            | Node::Step { .. }
            | Node::Pulse { .. }
            | Node::Chirp { .. }
            | Node::Noise(_) => {}
        }
    }
}

/// One sine `a sin(ω t + φ)` evaluated sample after sample by turning its phasor
/// `(sin, cos)` by the sample's angle `ω dt` (four multiplies and adds instead of a
/// `sin`), from a fresh `sin_cos` every [`Rotor::RESYNC`] samples and whenever the times
/// do not come one sample period apart (a delay, a reset). The turn is applied as a
/// correction, `s' = s + (c sin ω dt - s v)`, `c' = c - (s sin ω dt + c v)` with the
/// versine `v = 1 - cos ω dt = 2 sin²(ω dt / 2)`: the turn's own rounding then hardly
/// changes the phasor's length, and what is left is each sample's rounding to `f64`
/// (about `10⁻¹³` of the amplitude after 1024 turns, below the rounding of the direct
/// `sin`'s argument `ω t + φ` once `|ω t|` passes a few hundred radians;
/// `tests/signal_kinds.rs`). The times count as one period apart within the rounding
/// of `t` itself (`4 ε |t|`), so that a long run, whose `t` rounds to more than
/// `10⁻⁹ dt`, still turns.
#[derive(Debug, Clone)]
struct Rotor {
    sine: Sine,
    /// `(sin ω dt, 1 - cos ω dt)`.
    turn: (f64, f64),
    /// `(sin, cos)` of the phase at `next_t`.
    phasor: (f64, f64),
    /// The time the phasor is at, s.
    next_t: f64,
    /// Turns left before the next fresh `sin_cos` (0: evaluate afresh).
    left: u32,
}

impl Rotor {
    /// Turns between two fresh evaluations.
    const RESYNC: u32 = 1024;

    fn new(sine: Sine, dt: f64) -> Self {
        Self {
            turn: {
                let half = 0.5 * sine.frequency * dt;
                ((2.0 * half).sin(), 2.0 * half.sin().powi(2))
            },
            sine,
            phasor: (0.0, 1.0),
            next_t: f64::NAN,
            left: 0,
        }
    }

    fn reset(&mut self) {
        self.left = 0;
    }

    #[inline]
    fn next(&mut self, t: f64, dt: f64) -> f64 {
        let Sine {
            amplitude,
            frequency,
            phase,
        } = self.sine;
        let tolerance = INSTANT_TOLERANCE * dt + 4.0 * f64::EPSILON * t.abs();
        let (s, c) = if self.left > 0 && (t - self.next_t).abs() <= tolerance {
            self.left -= 1;
            self.phasor
        } else {
            self.left = Self::RESYNC;
            (frequency * t + phase).sin_cos()
        };
        let (ts, v) = self.turn;
        self.phasor = (s + (c * ts - s * v), c - (s * ts + c * v));
        self.next_t = t + dt;
        amplitude * s
    }
}

/// An impulse shaper (taps with fractional delays) followed by a cascade of biquads.
#[derive(Debug, Clone)]
struct Shaped {
    inner: Node,
    /// `(amplitude, whole samples m, fraction f)`: `a·((1-f) x[k-m] + f x[k-m-1])`.
    taps: Vec<(f64, usize, f64)>,
    /// Ring buffer of the last inner samples.
    history: Vec<f64>,
    /// Samples seen since the start.
    count: usize,
    /// The first inner sample: the history before the start.
    first: f64,
    biquads: Vec<Biquad>,
}

impl Shaped {
    fn next(&mut self, t: f64, dt: f64) -> f64 {
        let x = self.inner.next(t, dt);
        if self.count == 0 {
            self.first = x;
        }
        let len = self.history.len();
        self.history[self.count % len] = x;
        let past = |back: usize| {
            if back > self.count {
                self.first
            } else {
                self.history[(self.count - back) % len]
            }
        };
        let mut y: f64 = self
            .taps
            .iter()
            .map(|&(a, m, f)| a * ((1.0 - f) * past(m) + f * past(m + 1)))
            .sum();
        self.count += 1;
        for biquad in &mut self.biquads {
            y = biquad.next(y);
        }
        y
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.count = 0;
        self.first = 0.0;
        self.biquads.iter_mut().for_each(|b| b.primed = false);
    }
}

/// Direct form II transposed, `a0 = 1`, unit DC gain.
#[derive(Debug, Clone)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    state: [f64; 2],
    primed: bool,
}

impl Biquad {
    /// The notch `(s² + ω0²)/(s² + w s + ω0²)`, bilinear transform prewarped at `ω0`.
    fn notch(w0: f64, width: f64, dt: f64) -> Self {
        let c = w0 / (w0 * dt / 2.0).tan();
        let (c2, w02) = (c * c, w0 * w0);
        let a0 = c2 + c * width + w02;
        let b0 = (c2 + w02) / a0;
        let b1 = 2.0 * (w02 - c2) / a0;
        let a2 = (c2 - c * width + w02) / a0;
        Self {
            b: [b0, b1, b0],
            a: [b1, a2],
            state: [0.0; 2],
            primed: false,
        }
    }

    fn next(&mut self, x: f64) -> f64 {
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        if !self.primed {
            // Steady state for a constant input x (output x, unit DC gain).
            self.state = [(b1 - a1 + b2 - a2) * x, (b2 - a2) * x];
            self.primed = true;
        }
        let y = b0 * x + self.state[0];
        self.state = [b1 * x - a1 * y + self.state[1], b2 * x - a2 * y];
        y
    }
}

fn invalid(path: &str, value: impl std::fmt::Display, requirement: &str) -> SignalError {
    SignalError::InvalidParameter {
        path: path.to_owned(),
        value: value.to_string(),
        requirement: requirement.to_owned(),
    }
}

/// Checks that `value` is finite and satisfies `ok`.
fn check(
    path: &str,
    field: &str,
    value: f64,
    ok: bool,
    requirement: &str,
) -> Result<f64, SignalError> {
    if value.is_finite() && value.abs() > MAX_MAGNITUDE {
        return Err(invalid(
            &format!("{path}.{field}"),
            format!("{value:e}"),
            &format!(
                "must be at most {MAX_MAGNITUDE:e} in magnitude (no drive's current, torque or time is near it, and the squares of the errors of such a run overflow)"
            ),
        ));
    }
    if value.is_finite() && ok {
        Ok(value)
    } else {
        Err(invalid(&format!("{path}.{field}"), value, requirement))
    }
}

/// The largest magnitude a signal parameter may have (A, N·m, s, rad/s, a gain): an
/// amplitude of 1e160 ran, and every error came out `inf`, every NRMSE `n/a`.
pub const MAX_MAGNITUDE: f64 = 1e12;

fn finite(path: &str, field: &str, value: f64) -> Result<f64, SignalError> {
    check(path, field, value, true, "must be finite")
}

/// A frequency `0 ≤ ω < π/dt` (or `> 0` when `positive`).
fn frequency(
    path: &str,
    field: &str,
    value: f64,
    dt: f64,
    positive: bool,
) -> Result<f64, SignalError> {
    let nyquist = PI / dt;
    let lower_ok = if positive { value > 0.0 } else { value >= 0.0 };
    let requirement = format!(
        "must be {} and below the Nyquist frequency π/dt = {nyquist} rad/s",
        if positive { "> 0 rad/s" } else { "≥ 0 rad/s" }
    );
    check(
        path,
        field,
        value,
        lower_ok && value < nyquist,
        &requirement,
    )
}

fn build(signal: &Signal, parent: &str, dt: f64) -> Result<Node, SignalError> {
    let name = match signal {
        Signal::Constant(_) => "Constant",
        Signal::Step { .. } => "Step",
        Signal::Pulse { .. } => "Pulse",
        Signal::Sine(_) => "Sine",
        Signal::SumOfSines(_) => "SumOfSines",
        Signal::Multisine { .. } => "Multisine",
        Signal::Chirp { .. } => "Chirp",
        Signal::BandLimitedNoise { .. } => "BandLimitedNoise",
        Signal::Shaped { .. } => "Shaped",
        Signal::Samples(_) => "Samples",
        Signal::Sum(_) => "Sum",
        Signal::Scaled { .. } => "Scaled",
        Signal::Delayed { .. } => "Delayed",
        Signal::Window { .. } => "Window",
    };
    let here = if parent.is_empty() {
        name.to_owned()
    } else {
        format!("{parent}.{name}")
    };
    let p = here.as_str();
    let sine = |path: &str, s: &Sine| -> Result<Sine, SignalError> {
        Ok(Sine {
            amplitude: finite(path, "amplitude", s.amplitude)?,
            frequency: frequency(path, "frequency", s.frequency, dt, false)?,
            phase: finite(path, "phase", s.phase)?,
        })
    };
    Ok(match signal {
        Signal::Constant(c) => Node::Constant(check(p, "0", *c, true, "must be finite")?),
        &Signal::Step {
            time,
            before,
            after,
        } => Node::Step {
            time: finite(p, "time", time)?,
            before: finite(p, "before", before)?,
            after: finite(p, "after", after)?,
        },
        &Signal::Pulse {
            start,
            width,
            amplitude,
        } => {
            let start = finite(p, "start", start)?;
            let width = check(p, "width", width, width > 0.0, "must be finite and > 0 s")?;
            Node::Pulse {
                start,
                end: start + width,
                amplitude: finite(p, "amplitude", amplitude)?,
            }
        }
        Signal::Sine(s) => Node::Sines(vec![Rotor::new(sine(p, s)?, dt)]),
        Signal::SumOfSines(sines) => Node::Sines(
            sines
                .iter()
                .enumerate()
                .map(|(i, s)| Ok(Rotor::new(sine(&format!("{p}[{i}]"), s)?, dt)))
                .collect::<Result<_, _>>()?,
        ),
        Signal::Multisine {
            amplitude,
            lines,
            phases,
        } => {
            if lines.is_empty() {
                return Err(invalid(
                    &format!("{p}.lines"),
                    "[]",
                    "needs at least one line",
                ));
            }
            let n = lines.len();
            let a = match *amplitude {
                MultisineAmplitude::Rms(rms) => {
                    check(
                        p,
                        "amplitude.Rms",
                        rms,
                        rms >= 0.0,
                        "must be finite and ≥ 0",
                    )? * (2.0 / n as f64).sqrt()
                }
                MultisineAmplitude::PerLine(a) => check(
                    p,
                    "amplitude.PerLine",
                    a,
                    a >= 0.0,
                    "must be finite and ≥ 0",
                )?,
            };
            let mut rng = match phases {
                MultisinePhases::Schroeder => None,
                MultisinePhases::Random { seed } => Some(ChaCha20Rng::seed_from_u64(*seed)),
            };
            let mut sines = Vec::with_capacity(n);
            for (i, &w) in lines.iter().enumerate() {
                let w = frequency(p, &format!("lines[{i}]"), w, dt, true)?;
                let phi = match &mut rng {
                    None => -PI * ((i + 1) * i) as f64 / n as f64,
                    Some(rng) => TAU * rng.random::<f64>(),
                };
                // cos(x + φ) = sin(x + φ + π/2)
                sines.push(Sine {
                    amplitude: a,
                    frequency: w,
                    phase: phi + PI / 2.0,
                });
            }
            Node::Sines(sines.into_iter().map(|s| Rotor::new(s, dt)).collect())
        }
        &Signal::Chirp {
            amplitude,
            start_frequency,
            end_frequency,
            duration,
            sweep,
        } => {
            let log = sweep == Sweep::Logarithmic;
            Node::Chirp {
                amplitude: finite(p, "amplitude", amplitude)?,
                w0: frequency(p, "start_frequency", start_frequency, dt, log)?,
                w1: frequency(p, "end_frequency", end_frequency, dt, log)?,
                duration: check(
                    p,
                    "duration",
                    duration,
                    duration > 0.0,
                    "must be finite and > 0 s",
                )?,
                log,
            }
        }
        &Signal::BandLimitedNoise {
            std,
            low,
            high,
            seed,
        } => {
            let std = check(p, "std", std, std >= 0.0, "must be finite and ≥ 0")?;
            let low = check(p, "low", low, low >= 0.0, "must be finite and ≥ 0 rad/s")?;
            let nyquist = PI / dt;
            let high = check(
                p,
                "high",
                high,
                high > low && high <= nyquist,
                &format!(
                    "must be > low = {low} rad/s and ≤ the Nyquist frequency π/dt = {nyquist} rad/s"
                ),
            )?;
            let n = NOISE_PERIOD_SAMPLES;
            let resolution = TAU / (n as f64 * dt);
            let first = ((low / resolution) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
            let last = (((high / resolution) * (1.0 + 1e-12)).floor() as usize).min(n / 2 - 1);
            if first > last {
                return Err(invalid(
                    &format!("{p}.high"),
                    high,
                    &format!(
                        "the band [{low}, {high}] rad/s holds no line of the noise grid 2π/(2^20·dt) = {resolution} rad/s"
                    ),
                ));
            }
            if std == 0.0 {
                Node::Constant(0.0)
            } else {
                Node::Noise(NoiseTable(noise_table(std, first, last, seed)))
            }
        }
        Signal::Shaped { signal, shapers } => {
            let inner = build(signal, &format!("{p}.signal"), dt)?;
            build_shaped(inner, shapers, p, dt)?
        }
        Signal::Samples(samples) => Node::Samples {
            signal: samples.clone(),
            cursor: 0,
        },
        Signal::Sum(signals) => Node::Sum(
            signals
                .iter()
                .enumerate()
                .map(|(i, s)| build(s, &format!("{p}[{i}]"), dt))
                .collect::<Result<_, _>>()?,
        ),
        Signal::Scaled { gain, signal } => Node::Scaled {
            gain: finite(p, "gain", *gain)?,
            inner: Box::new(build(signal, &format!("{p}.signal"), dt)?),
        },
        Signal::Delayed { delay, signal } => Node::Delayed {
            delay: check(
                p,
                "delay",
                *delay,
                *delay >= 0.0,
                "must be finite and ≥ 0 s",
            )?,
            inner: Box::new(build(signal, &format!("{p}.signal"), dt)?),
        },
        Signal::Window { start, end, signal } => {
            let start = finite(p, "start", *start)?;
            let end = match *end {
                None => f64::INFINITY,
                Some(end) => check(
                    p,
                    "end",
                    end,
                    end > start,
                    &format!("must be finite and > start = {start} s"),
                )?,
            };
            Node::Window {
                start,
                end,
                inner: Box::new(build(signal, &format!("{p}.signal"), dt)?),
            }
        }
    })
}

/// `x_n = Σ_{m=first}^{last} a cos(2π m n / N + φ_m)`, `a = std·√(2/M)`, seeded uniform phases.
fn noise_table(std: f64, first: usize, last: usize, seed: u64) -> Arc<[f64]> {
    let n = NOISE_PERIOD_SAMPLES;
    let a = std * (2.0 / (last - first + 1) as f64).sqrt();
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
    for m in first..=last {
        let (s, c) = (TAU * rng.random::<f64>()).sin_cos();
        re[m] = a * c;
        im[m] = a * s;
    }
    fft_in_place(&mut re, &mut im, 1.0);
    re.into()
}

/// The most impulses a cascade of shapers keeps at their exact times: past it (3^8 for
/// eight ZVD shapers) the train is built on the sample grid instead: each stage's
/// impulses split between their two neighbouring samples and summed per delay, which
/// bounds the taps by the train's duration in samples and smooths it by under a sample
/// per stage.
pub const MAX_EXACT_IMPULSES: usize = 4096;

/// The longest shaper train on the sample grid, samples: past it the signal is refused.
pub const MAX_SHAPER_SAMPLES: usize = 1 << 20;

/// `a` at `t` s as taps on the sample grid: `a(1-f)` at `m`, `a f` at `m + 1` (the
/// exact taps' interpolation).
fn grid_taps(t: f64, a: f64, dt: f64) -> [(usize, f64); 2] {
    let d = t / dt;
    let m = (d + INSTANT_TOLERANCE).floor();
    let f = (d - m).max(0.0);
    let f = if f < INSTANT_TOLERANCE { 0.0 } else { f };
    [(m as usize, a * (1.0 - f)), (m as usize + 1, a * f)]
}

/// Impulse shapers followed by notches. The impulse train of the cascade is kept at its
/// exact times while it has at most [`MAX_EXACT_IMPULSES`] impulses (each stage
/// multiplies their number: 3^n for n ZVD shapers). Past that it is built on the sample
/// grid: every stage's impulse split between its two neighbouring samples, the
/// coefficients at each delay summed, so the train has at most as many taps as its
/// duration in samples, at the price of a smoothing under one sample per stage (each
/// stage interpolates once, not the whole train). A train longer than
/// [`MAX_SHAPER_SAMPLES`] is refused, on either path, before it is allocated.
fn build_shaped(inner: Node, shapers: &[Shaper], p: &str, dt: f64) -> Result<Node, SignalError> {
    // Impulse train (time s, amplitude) of the cascade of impulse shapers; on the sample
    // grid (coefficient per whole-sample delay) once it is too long.
    let mut train = vec![(0.0, 1.0)];
    let mut grid: Option<Vec<f64>> = None;
    // The train's duration so far, s: refused past MAX_SHAPER_SAMPLES before anything
    // that long is allocated (a mode at 1e-6 rad/s spans days).
    let mut span = 0.0;
    let mut biquads = Vec::new();
    for (i, shaper) in shapers.iter().enumerate() {
        let sp = format!("{p}.shapers[{i}]");
        match *shaper {
            Shaper::Zv {
                frequency: w,
                damping_ratio: z,
            }
            | Shaper::Zvd {
                frequency: w,
                damping_ratio: z,
            } => {
                let kind = if matches!(shaper, Shaper::Zv { .. }) {
                    "Zv"
                } else {
                    "Zvd"
                };
                let sp = format!("{sp}.{kind}");
                let w = frequency(&sp, "frequency", w, dt, true)?;
                let z = check(
                    &sp,
                    "damping_ratio",
                    z,
                    (0.0..1.0).contains(&z),
                    "must be in [0, 1)",
                )?;
                let root = (1.0 - z * z).sqrt();
                let half_period = PI / (w * root);
                let k = (-z * PI / root).exp();
                let impulses: Vec<(f64, f64)> = if kind == "Zv" {
                    let s = 1.0 + k;
                    vec![(0.0, 1.0 / s), (half_period, k / s)]
                } else {
                    let s = (1.0 + k) * (1.0 + k);
                    vec![
                        (0.0, 1.0 / s),
                        (half_period, 2.0 * k / s),
                        (2.0 * half_period, k * k / s),
                    ]
                };
                span += impulses.last().map_or(0.0, |i| i.0);
                if span / dt > MAX_SHAPER_SAMPLES as f64 {
                    return Err(SignalError::InvalidParameter {
                        path: sp,
                        value: format!("{w} rad/s"),
                        requirement: format!(
                            "the shapers' impulse train would span {:.3e} samples, more than {MAX_SHAPER_SAMPLES}: shape fewer or faster modes",
                            span / dt
                        ),
                    });
                }
                if grid.is_none() && train.len() * impulses.len() > MAX_EXACT_IMPULSES {
                    let mut g = Vec::new();
                    for &(t, a) in &train {
                        for (m, c) in grid_taps(t, a, dt) {
                            if g.len() <= m {
                                g.resize(m + 1, 0.0);
                            }
                            g[m] += c;
                        }
                    }
                    grid = Some(g);
                }
                if let Some(g) = grid.as_mut() {
                    let stage: Vec<(usize, f64)> = impulses
                        .iter()
                        .flat_map(|&(t, a)| grid_taps(t, a, dt))
                        .collect();
                    let longest = stage.iter().map(|s| s.0).max().unwrap_or(0);
                    let len = g.len() + longest;
                    if len > MAX_SHAPER_SAMPLES {
                        return Err(SignalError::InvalidParameter {
                            path: sp,
                            value: format!("{} shapers", shapers.len()),
                            requirement: format!(
                                "the cascade's impulse train would span {len} samples, more than {MAX_SHAPER_SAMPLES}: shape fewer or faster modes"
                            ),
                        });
                    }
                    let mut out = vec![0.0; len];
                    for (m1, &c1) in g.iter().enumerate() {
                        if c1 != 0.0 {
                            for &(m2, c2) in &stage {
                                out[m1 + m2] += c1 * c2;
                            }
                        }
                    }
                    *g = out;
                } else {
                    train = train
                        .iter()
                        .flat_map(|&(t1, a1)| {
                            impulses.iter().map(move |&(t2, a2)| (t1 + t2, a1 * a2))
                        })
                        .collect();
                }
            }
            Shaper::Notch {
                frequency: w,
                width,
            } => {
                let sp = format!("{sp}.Notch");
                let w = frequency(&sp, "frequency", w, dt, true)?;
                let width = check(
                    &sp,
                    "width",
                    width,
                    width > 0.0,
                    "must be finite and > 0 rad/s",
                )?;
                biquads.push(Biquad::notch(w, width, dt));
            }
        }
    }
    let taps: Vec<(f64, usize, f64)> = match grid {
        Some(g) => g
            .iter()
            .enumerate()
            .filter(|(_, c)| **c != 0.0)
            .map(|(m, &c)| (c, m, 0.0))
            .collect(),
        None => train
            .iter()
            .map(|&(t, a)| {
                let d = t / dt;
                let m = (d + INSTANT_TOLERANCE).floor();
                let f = (d - m).max(0.0);
                (a, m as usize, if f < INSTANT_TOLERANCE { 0.0 } else { f })
            })
            .collect(),
    };
    let longest = taps.iter().map(|&(_, m, _)| m).max().unwrap_or(0);
    Ok(Node::Shaped(Box::new(Shaped {
        inner,
        taps,
        history: vec![0.0; longest + 2],
        count: 0,
        first: 0.0,
        biquads,
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parameter past [`MAX_MAGNITUDE`] is refused by name, at its limit it is not.
    #[test]
    fn a_parameter_past_the_magnitude_limit_is_refused() {
        let sine = |amplitude: f64| {
            Signal::Sine(Sine {
                amplitude,
                frequency: 3.0,
                phase: 0.0,
            })
        };
        assert!(SignalGenerator::new(&sine(MAX_MAGNITUDE), 1e-3).is_ok());
        for bad in [1e160, -2e12] {
            let e = SignalGenerator::new(&sine(bad), 1e-3)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("Sine.amplitude") && e.contains("at most 1e12"),
                "{e}"
            );
        }
        let e = SignalGenerator::new(&Signal::Constant(-1e13), 1e-3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("at most 1e12"), "{e}");
    }

    /// An hour into a 10 kHz run `t = k·dt` rounds to more than `10⁻⁹ dt` from the last
    /// time plus `dt`: the rotor still counts the samples as consecutive and turns (no
    /// `sin_cos` each sample), and stays within the rounding of the direct `sin`.
    #[test]
    fn the_rotor_turns_far_from_t_zero() {
        let dt = 1e-4;
        let sine = Sine {
            amplitude: 1.0,
            frequency: 3.0,
            phase: 0.2,
        };
        let mut r = Rotor::new(sine, dt);
        let start = 36_000_000u64; // t = 3600 s
        let mut irregular = 0;
        for k in 0..Rotor::RESYNC as u64 {
            let t = (start + k) as f64 * dt;
            let before = (start + k).saturating_sub(1) as f64 * dt;
            irregular += usize::from(k > 0 && (t - (before + dt)).abs() > INSTANT_TOLERANCE * dt);
            let v = r.next(t, dt);
            assert_eq!(
                r.left,
                Rotor::RESYNC - k as u32,
                "sample {k}: evaluated afresh"
            );
            let direct = (sine.frequency * t + sine.phase).sin();
            assert!(
                (v - direct).abs() < 1e-11,
                "sample {k}: {v} against {direct}"
            );
        }
        assert!(irregular > 0, "the times must round irregularly here");
    }
}
