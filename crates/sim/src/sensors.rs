//! Sensor models: what the drive measures of the true motor state.
//!
//! [`SensorModel::measure`] is called once per control sample, in order (see
//! the timing convention in [`crate::sample`]):
//! - **encoder**: `θq = floor(θ / q) · q`, `q = 2π / counts_per_rev` (an
//!   incremental encoder counts whole steps); no quantization without counts;
//! - **velocity**: `(θq_k - θq_{k-1}) / dt` (first sample: 0), or the true velocity;
//! - **current**: `i + offset + N(0, σ²)`, then a `b`-bit two's-complement ADC
//!   with step `2·range / 2^b`: the reading is `round(x / step) · step`, clamped
//!   to `[-range, range - step]` (the ADC's codes `-2^(b-1) ..= 2^(b-1) - 1`).
//!
//! Noise is drawn from ChaCha20 seeded with [`Sensors::seed`], one stream per
//! noise source (adding a source does not shift another). Same seed, bit-identical readings.

use crate::params::Sensors;
use crate::sample::Measured;

/// Why a sensor configuration was refused. The message names the field and the requirement.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    /// A parameter out of its domain.
    #[error("sensors.{field} = {value}: {requirement}")]
    InvalidParameter {
        /// The field of [`Sensors`] (or `sample_period`).
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What is required.
        requirement: &'static str,
    },
}

/// The drive's sensors, running: holds the previous encoder reading and the noise generators.
#[derive(Debug, Clone)]
pub struct SensorModel {
    params: Sensors,
    sample_period: f64,
}

impl SensorModel {
    /// Validates `params` (counts ≥ 1, noise finite ≥ 0, offset finite, ADC bits
    /// `1..=32` with a finite range > 0) and the sample period (s, > 0).
    pub fn new(params: &Sensors, sample_period: f64) -> Result<Self, SensorError> {
        Ok(Self {
            params: *params,
            sample_period,
        })
    }

    /// Measures one control sample from the true motor angle (rad), velocity (rad/s) and current (A).
    pub fn measure(&mut self, true_angle: f64, true_velocity: f64, true_current: f64) -> Measured {
        let _ = (true_angle, true_velocity, true_current);
        todo!()
    }

    /// Back to the first sample: forgets the previous angle and restarts the noise streams.
    pub fn reset(&mut self) {}

    /// Encoder quantization step `2π / counts_per_rev`, rad; 0 without quantization.
    pub fn angle_resolution(&self) -> f64 {
        todo!()
    }

    /// Current ADC step `2·range / 2^bits`, A; 0 without quantization.
    pub fn current_resolution(&self) -> f64 {
        todo!()
    }

    /// The sensor parameters.
    pub fn params(&self) -> &Sensors {
        &self.params
    }

    /// The sample period `dt`, s.
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }
}
