//! Sampled signals and their CSV reader.

use std::path::Path;
use std::sync::Arc;

use super::SignalError;

/// A sampled signal `(t_i, v_i)`: strictly increasing finite times (s), finite values.
///
/// Evaluated by linear interpolation, holding `v_0` before `t_0` and the last
/// value after the last time. Clones share the data.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledSignal {
    pub(crate) times: Arc<[f64]>,
    pub(crate) values: Arc<[f64]>,
}

impl SampledSignal {
    /// From times (s, strictly increasing) and values of the same, non-zero length.
    pub fn new(times: Vec<f64>, values: Vec<f64>) -> Result<Self, SignalError> {
        let _ = (times, values);
        todo!()
    }

    /// Reads two numeric columns of a CSV file with a header line.
    ///
    /// Fields are separated by commas and trimmed; header names may be quoted
    /// (`"time"`). Empty lines and lines starting with `#` are skipped. Errors
    /// name the file, the line (1-based) and the column (name and 1-based number).
    pub fn from_csv(
        path: &Path,
        time_column: &str,
        value_column: &str,
    ) -> Result<Self, SignalError> {
        let _ = (path, time_column, value_column);
        todo!()
    }

    /// The sample times, s.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The sample values.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The interpolated value at time `t` (s).
    pub fn value_at(&self, t: f64) -> f64 {
        let _ = t;
        todo!()
    }
}
