//! What the estimators receive (one [`MeasuredSample`] per control period) and
//! how samples are aligned in time before anything is filtered.
//!
//! # Timing convention (the simulator's, and a typical drive's)
//!
//! Sample `k` is taken at `t_k = k·dt`. The current command is held over
//! `[t_k, t_{k+1})` (zero-order hold) and, with no current loop, the measured
//! current at `k` is the current that drives that interval. The encoder angle is
//! `θ_m(t_k)`. The velocity is either the backward difference
//! `(θ_k - θ_{k-1})/dt`, the mean velocity over `[t_{k-1}, t_k]` (half a sample
//! late), or an instantaneous reading.
//!
//! # Alignment
//!
//! The [`SampleAligner`] turns the stream into values that all refer to the same
//! instant `t_{k-1}` (one sample of latency), chosen so the motor equation holds
//! **exactly** in discrete time. With backward-difference velocity,
//! `(v_{k} - v_{k-1})/dt = (θ_k - 2θ_{k-1} + θ_{k-2})/dt²` is the hat-weighted mean
//! of `θ̈` over `[t_{k-2}, t_k]`, and the hat-weighted mean of the zero-order-held
//! current over the same window is `(i_{k-2} + i_{k-1})/2`: so
//! `J (v_k - v_{k-1})/dt = k_t (i_{k-2}+i_{k-1})/2 - τ̄` holds to rounding for a
//! linear actuator, with `τ̄` the hat-mean of the load torque (equal to its value
//! at `t_{k-1}` up to `dt²·τ̈/12`). Using `i_{k-1}` with `(v_k - v_{k-1})/dt`
//! instead shifts the current by half a sample, which costs tens of percent in
//! the stiffness fit (docs/DESIGN.md §3 step 5).

/// What a real drive measures at one control sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MeasuredSample {
    /// Motor current reading, A.
    pub current: f64,
    /// Encoder angle of the motor, rad (unwrapped).
    pub angle: f64,
    /// Motor velocity reading, rad/s (see [`VelocityTiming`]).
    pub velocity: f64,
}

/// What the current reading at sample `k` represents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CurrentTiming {
    /// The current held over `[t_k, t_{k+1})` (no current loop: the command). Default.
    #[default]
    ZeroOrderHold,
    /// An instantaneous reading of a continuous current at `t_k` (behind a current loop).
    Sampled,
}

/// What the velocity reading at sample `k` represents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VelocityTiming {
    /// `(θ_k - θ_{k-1})/dt`, the mean over the last sample. Default.
    #[default]
    BackwardDifference,
    /// `θ̇(t_k)` (an ideal tachometer or a drive-side observer without lag).
    Instantaneous,
}

/// The sampling convention of the measured stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleTiming {
    /// Current reading convention.
    pub current: CurrentTiming,
    /// Velocity reading convention.
    pub velocity: VelocityTiming,
}

/// Measurements aligned to one instant (`t_{k-1}` when sample `k` arrives).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AlignedSample {
    /// Current, A (window mean consistent with `acceleration`).
    pub current: f64,
    /// Motor angle, rad.
    pub angle: f64,
    /// Motor velocity, rad/s (central difference).
    pub velocity: f64,
    /// Motor acceleration, rad/s² (second difference: the window mean of `θ̈`).
    pub acceleration: f64,
}

/// Streaming alignment of measured samples (module docs). Latency: [`Self::LATENCY_SAMPLES`].
#[derive(Debug, Clone, PartialEq)]
pub struct SampleAligner {
    timing: SampleTiming,
    inv_dt: f64,
    prev: MeasuredSample,
    prev2: MeasuredSample,
    count: u64,
}

impl SampleAligner {
    /// Output of the step for sample `k` refers to `t_{k - LATENCY_SAMPLES}`.
    pub const LATENCY_SAMPLES: u64 = 1;

    /// Aligner for the given convention at sample period `dt` (s, > 0; checked by the caller).
    pub fn new(timing: SampleTiming, dt: f64) -> Self {
        Self {
            timing,
            inv_dt: 1.0 / dt,
            prev: MeasuredSample::default(),
            prev2: MeasuredSample::default(),
            count: 0,
        }
    }

    /// The sampling convention.
    pub fn timing(&self) -> SampleTiming {
        self.timing
    }

    /// Take sample `k`; return the values at `t_{k-1}`. Before the first
    /// sample the drive is assumed at rest with the first sample's readings, so
    /// the first output (for `t_{-1}`) repeats sample 0 with zero acceleration.
    #[inline]
    pub fn step(&mut self, s: &MeasuredSample) -> AlignedSample {
        if self.count == 0 {
            self.prev = *s;
            self.prev2 = *s;
        }
        self.count += 1;
        let (p, p2) = (self.prev, self.prev2);
        let current = match self.timing.current {
            CurrentTiming::ZeroOrderHold => 0.5 * (p2.current + p.current),
            CurrentTiming::Sampled => p.current,
        };
        let (velocity, acceleration) = match self.timing.velocity {
            VelocityTiming::BackwardDifference => (
                0.5 * (s.velocity + p.velocity),
                (s.velocity - p.velocity) * self.inv_dt,
            ),
            VelocityTiming::Instantaneous => {
                (p.velocity, 0.5 * (s.velocity - p2.velocity) * self.inv_dt)
            }
        };
        let out = AlignedSample {
            current,
            angle: p.angle,
            velocity,
            acceleration,
        };
        self.prev2 = p;
        self.prev = *s;
        out
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.count = 0;
    }

    /// Align a whole record (one output per input, the first for `t_{-1}`).
    pub fn align(timing: SampleTiming, dt: f64, record: &[MeasuredSample]) -> Vec<AlignedSample> {
        let mut a = Self::new(timing, dt);
        record.iter().map(|s| a.step(s)).collect()
    }
}
