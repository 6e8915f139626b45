//! The crate's error type: bad configuration or data is an error value, never a panic.

/// Everything that can go wrong when building an estimator or fitting a record.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// A parameter is out of its domain.
    #[error("invalid {name} = {}: must be {requirement}", readable(*.value))]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// A record is too short for the operation.
    #[error("record too short: need at least {needed} samples, got {got}")]
    RecordTooShort {
        /// Samples needed.
        needed: usize,
        /// Samples given.
        got: usize,
    },
    /// A phasor fit's record is too short to tell its lines apart.
    #[error(
        "the record's fitted window ({got_s:.3} s after the settle window) is shorter than a period of its lowest line or closest line spacing ({resolution:.4} rad/s: {needed_s:.3} s), so the lines cannot be told apart: record longer, or space the lines wider"
    )]
    LinesUnresolved {
        /// Seconds the fit needs.
        needed_s: f64,
        /// Seconds it has.
        got_s: f64,
        /// The smallest of the lowest line and the line spacings, rad/s.
        resolution: f64,
    },
    /// Two series that must have one entry per sample differ in length.
    #[error("length mismatch: {what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which series.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A chain description is inconsistent (e.g. one stiffness per link is required).
    #[error("invalid chain: {0}")]
    InvalidChain(String),
    /// A least-squares problem whose columns are linearly dependent: the
    /// parameters along the dependent direction are not identifiable from the data.
    #[error(
        "rank-deficient least squares ({rank} of {columns} columns independent): dependent columns [{}]; {note}", .dependent.join("; ")
    )]
    RankDeficient {
        /// Numerical rank found (for a structural refusal: the column count minus one).
        rank: usize,
        /// Number of columns.
        columns: usize,
        /// Names of the columns that take part in the dependence.
        dependent: Vec<String>,
        /// Why, and what to do about it.
        note: &'static str,
    },
    /// The operation needs a causal (streaming) component and was given a non-causal one.
    #[error("{0}")]
    Unsupported(&'static str),
}

/// A value as a message shows it: plainly between 1e-4 and 1e6 in magnitude (and 0, NaN,
/// infinities), with an exponent otherwise (a 1.6e299 had printed its 300 digits).
fn readable(value: f64) -> String {
    if value == 0.0 || !value.is_finite() || (1e-4..1e6).contains(&value.abs()) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// `Ok` for a finite `value > 0`; else [`EstimatorError::InvalidParameter`] naming it
/// (the check every estimator runs on its periods, bandwidths and inertias).
pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), EstimatorError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(EstimatorError::InvalidParameter {
            name,
            value,
            requirement: "finite and > 0",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A huge or tiny value is printed with an exponent, an ordinary one plainly.
    #[test]
    fn invalid_values_print_readably() {
        let e = |value: f64| {
            EstimatorError::InvalidParameter {
                name: "x",
                value,
                requirement: "finite and > 0",
            }
            .to_string()
        };
        assert_eq!(e(1.6e299), "invalid x = 1.6e299: must be finite and > 0");
        assert_eq!(e(-2.5e-9), "invalid x = -2.5e-9: must be finite and > 0");
        assert_eq!(e(-3.0), "invalid x = -3: must be finite and > 0");
        assert_eq!(e(0.0), "invalid x = 0: must be finite and > 0");
        assert_eq!(e(f64::NAN), "invalid x = NaN: must be finite and > 0");
    }
}
