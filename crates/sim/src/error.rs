//! Typed configuration errors. Every variant names the offending field as a
//! Rust path into [`crate::SimConfig`] (e.g. `chain.inertias[2]`, 0-based
//! vector indices) and says why it was refused.

use crate::sensors::SensorError;
use crate::signal::SignalError;

/// Why a [`crate::SimConfig`] was refused by [`crate::Simulator::new`].
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A value that must be strictly positive (inertia, sample period, bandwidth, ...).
    #[error("{field}: must be > 0, got {value:e}")]
    NotPositive {
        /// Path of the field, e.g. `chain.inertias[2]`.
        field: String,
        /// The refused value.
        value: f64,
    },
    /// A value that must be non-negative (stiffness, damping, friction, ...).
    #[error("{field}: must be >= 0, got {value:e}")]
    Negative {
        /// Path of the field, e.g. `chain.links[1].damping`.
        field: String,
        /// The refused value.
        value: f64,
    },
    /// A NaN or infinite value.
    #[error("{field}: must be finite, got {value}")]
    NotFinite {
        /// Path of the field.
        field: String,
        /// The refused value.
        value: f64,
    },
    /// Two vectors that must have the same length do not.
    #[error("{field}: expected {expected} entries, got {got}")]
    LengthMismatch {
        /// Path of the field.
        field: String,
        /// Expected number of entries.
        expected: usize,
        /// Number of entries found.
        got: usize,
    },
    /// A 1-based mass index outside `1..=n`.
    #[error("{field}: mass index must be in 1..={masses} (1-based), got {index}")]
    MassIndex {
        /// Path of the field, e.g. `external[0].mass`.
        field: String,
        /// The refused index.
        index: usize,
        /// Number of masses `n` in the chain.
        masses: usize,
    },
    /// Any other refused value, with the reason.
    #[error("{field}: {reason}")]
    Invalid {
        /// Path of the field.
        field: String,
        /// Why it was refused.
        reason: String,
    },
    /// The substepped integrator's step does not resolve the fastest mode
    /// (`|λ| h` above [`crate::engine::MAX_LAMBDA_H`]).
    #[error(
        "{field}: the fastest mode ({frequency:.6e} rad/s, |lambda|*h = {lambda_h:.3}) is not resolved by the \
         integrator step h = {step:.3e} s; it needs h <= {step_needed:.3e} s, i.e. >= {substeps_needed} substeps per sample"
    )]
    UnresolvedMode {
        /// Path of the field (`timing.substeps`).
        field: String,
        /// Magnitude `|λ|` of the fastest eigenvalue of the (linearised) plant, rad/s.
        frequency: f64,
        /// `|λ| h` with the configured step.
        lambda_h: f64,
        /// The configured integrator step `h = dt / substeps`, s.
        step: f64,
        /// The largest step that resolves the mode, s.
        step_needed: f64,
        /// The smallest substep count per control sample that resolves it.
        substeps_needed: u64,
    },
    /// The automatic substep choice exceeds [`crate::engine::MAX_AUTO_SUBSTEPS`].
    #[error(
        "{field}: the fastest mode ({frequency:.6e} rad/s) needs h <= {step_needed:.3e} s, i.e. {substeps_needed} \
         substeps per sample, above the cap of {cap}: reduce timing.sample_period or the stiffness that makes the mode"
    )]
    TooManySubsteps {
        /// Path of the field (`timing.substeps`).
        field: String,
        /// Magnitude `|λ|` of the fastest eigenvalue, rad/s.
        frequency: f64,
        /// The largest step that resolves the mode, s.
        step_needed: f64,
        /// Substeps per control sample that the mode needs.
        substeps_needed: u64,
        /// The cap.
        cap: u64,
    },
    /// A signal source (input or external torque) was refused by
    /// [`crate::signal::Signal::generator`], e.g. a CSV file with a bad row
    /// (the source names file, line and column).
    #[error("{field}: {source}")]
    Signal {
        /// Path of the field (`input`, `external[1].signal`).
        field: String,
        /// The signal module's error.
        #[source]
        source: SignalError,
    },
    /// The sensor configuration was refused by [`crate::sensors::SensorModel::new`].
    #[error("sensors: {0}")]
    Sensor(#[from] SensorError),
}

impl From<SignalError> for SimError {
    /// A signal error whose field is not known; [`crate::Simulator::new`]
    /// always names the field (`input`, `external[i].signal`) instead.
    fn from(source: SignalError) -> Self {
        SimError::Signal {
            field: "signal".to_owned(),
            source,
        }
    }
}

impl SimError {
    /// The path of the refused field, e.g. `chain.inertias[2]`.
    pub fn field(&self) -> &str {
        match self {
            SimError::NotPositive { field, .. }
            | SimError::Negative { field, .. }
            | SimError::NotFinite { field, .. }
            | SimError::LengthMismatch { field, .. }
            | SimError::MassIndex { field, .. }
            | SimError::Invalid { field, .. }
            | SimError::UnresolvedMode { field, .. }
            | SimError::TooManySubsteps { field, .. }
            | SimError::Signal { field, .. } => field,
            SimError::Sensor(_) => "sensors",
        }
    }

    /// What is wrong, without the field's path: the message after
    /// `"{field}: "`, for a caller that names the field its own way (a scenario
    /// file's key instead of the simulator's path).
    pub fn reason(&self) -> String {
        let full = self.to_string();
        match full
            .strip_prefix(self.field())
            .and_then(|r| r.strip_prefix(": "))
        {
            Some(reason) => reason.to_owned(),
            None => full,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reason_is_the_message_without_its_field() {
        let e = SimError::NotPositive {
            field: "chain.inertias[2]".to_owned(),
            value: -1.5,
        };
        assert_eq!(e.to_string(), "chain.inertias[2]: must be > 0, got -1.5e0");
        assert_eq!(e.reason(), "must be > 0, got -1.5e0");
        // A field that appears again inside the message keeps that occurrence.
        let e = SimError::Invalid {
            field: "input".to_owned(),
            reason: "input: twice".to_owned(),
        };
        assert_eq!(e.reason(), "input: twice");
        // A sensor error keeps its own path (`sensors.<field>`) after the prefix.
        let e = SimError::Sensor(SensorError::InvalidParameter {
            field: "encoder_cpr",
            value: "0".to_owned(),
            requirement: "must be > 0",
        });
        assert_eq!(e.reason(), "sensors.encoder_cpr = 0: must be > 0");
    }
}
