//! The runnable form of a [`Signal`].

use super::{Signal, SignalError};

/// A validated signal at one sample period: yields `x(t_k)`, `t_k = k·dt`, `k = 0, 1, …`.
///
/// Built by [`Signal::generator`]. [`next`](Self::next) never allocates.
#[derive(Debug, Clone)]
pub struct SignalGenerator {
    sample_period: f64,
    index: u64,
}

impl SignalGenerator {
    pub(super) fn new(signal: &Signal, sample_period: f64) -> Result<Self, SignalError> {
        let _ = signal;
        Ok(Self {
            sample_period,
            index: 0,
        })
    }

    /// The value at `t_k = k·dt`, then advances to `k + 1`. The first call gives `t = 0`.
    #[allow(clippy::should_implement_trait)] // an endless stream: `f64`, not `Option<f64>`
    pub fn next(&mut self) -> f64 {
        todo!()
    }

    /// Back to `k = 0`: the sequence restarts, bit-identical.
    pub fn reset(&mut self) {
        self.index = 0;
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
