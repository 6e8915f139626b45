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
//!
//! The primary encoder reads the body [`Sensors::encoder_dof`] (the motor by default);
//! the [`ExtraSensor`]s of [`crate::SimConfig::extra_sensors`] read the truth of their own
//! body or link, extra sensor `j` drawing its noise from stream
//! [`EXTRA_NOISE_STREAM`]` + j`.

use std::f64::consts::TAU;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;

use crate::params::{ExtraSensor, Sensors, VelocityMeasurement};
use crate::sample::{Measured, Truth};

/// ChaCha stream of the current-sensor noise (other sources get other streams).
const CURRENT_NOISE_STREAM: u64 = 1;
/// ChaCha stream of extra sensor 0's noise; extra sensor `j` uses `EXTRA_NOISE_STREAM + j`.
pub const EXTRA_NOISE_STREAM: u64 = 100;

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
    /// Encoder step, rad (0: none).
    angle_step: f64,
    /// ADC step, A (0: none).
    current_step: f64,
    /// Lowest and highest ADC code.
    code_range: (f64, f64),
    previous_angle: Option<f64>,
    current_rng: ChaCha20Rng,
}

fn current_rng(seed: u64) -> ChaCha20Rng {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    rng.set_stream(CURRENT_NOISE_STREAM);
    rng
}

impl SensorModel {
    /// Validates `params` (counts ≥ 1, noise finite ≥ 0, offset finite, ADC bits
    /// `1..=32` with a finite range > 0) and the sample period (s, finite, > 0).
    pub fn new(params: &Sensors, sample_period: f64) -> Result<Self, SensorError> {
        let invalid = |field, value: String, requirement| {
            Err(SensorError::InvalidParameter {
                field,
                value,
                requirement,
            })
        };
        if !(sample_period.is_finite() && sample_period > 0.0) {
            return invalid(
                "sample_period",
                sample_period.to_string(),
                "must be finite and > 0 s",
            );
        }
        let angle_step = match params.encoder_counts_per_rev {
            None => 0.0,
            Some(0) => return invalid("encoder_counts_per_rev", "0".into(), "must be ≥ 1 count"),
            Some(counts) => TAU / counts as f64,
        };
        let std = params.current_noise_std;
        if !(std.is_finite() && std >= 0.0) {
            return invalid(
                "current_noise_std",
                std.to_string(),
                "must be finite and ≥ 0 A",
            );
        }
        if !params.current_offset.is_finite() {
            return invalid(
                "current_offset",
                params.current_offset.to_string(),
                "must be finite",
            );
        }
        let (current_step, code_range) = match params.current_adc_bits {
            None => (0.0, (0.0, 0.0)),
            Some(bits) => {
                if !(1..=32).contains(&bits) {
                    return invalid("current_adc_bits", bits.to_string(), "must be in 1..=32");
                }
                let range = params.current_adc_range;
                if !(range.is_finite() && range > 0.0) {
                    return invalid(
                        "current_adc_range",
                        range.to_string(),
                        "must be finite and > 0 A when current_adc_bits is set",
                    );
                }
                let half = 2f64.powi(bits as i32 - 1);
                (range / half, (-half, half - 1.0))
            }
        };
        Ok(Self {
            params: *params,
            sample_period,
            angle_step,
            current_step,
            code_range,
            previous_angle: None,
            current_rng: current_rng(params.seed),
        })
    }

    /// Measures one control sample from the true motor angle (rad), velocity (rad/s) and current (A).
    pub fn measure(&mut self, true_angle: f64, true_velocity: f64, true_current: f64) -> Measured {
        let angle = self.quantize_angle(true_angle);
        let velocity = match self.params.velocity {
            VelocityMeasurement::Ideal => true_velocity,
            VelocityMeasurement::BackwardDifference => match self.previous_angle {
                None => 0.0,
                Some(previous) => (angle - previous) / self.sample_period,
            },
        };
        self.previous_angle = Some(angle);
        let mut current = true_current + self.params.current_offset;
        if self.params.current_noise_std > 0.0 {
            let n: f64 = self.current_rng.sample(StandardNormal);
            current += self.params.current_noise_std * n;
        }
        Measured {
            current: self.quantize_current(current),
            angle,
            velocity,
        }
    }

    /// The encoder reading of `angle` (rad): `floor(angle / q) · q`, or `angle` without quantization.
    pub fn quantize_angle(&self, angle: f64) -> f64 {
        if self.angle_step > 0.0 {
            (angle / self.angle_step).floor() * self.angle_step
        } else {
            angle
        }
    }

    /// The ADC reading of `current` (A, noise and offset already added), saturated; or `current`.
    pub fn quantize_current(&self, current: f64) -> f64 {
        if self.current_step > 0.0 {
            let (lo, hi) = self.code_range;
            (current / self.current_step).round().clamp(lo, hi) * self.current_step
        } else {
            current
        }
    }

    /// Back to the first sample: forgets the previous angle and restarts the noise streams.
    pub fn reset(&mut self) {
        self.previous_angle = None;
        self.current_rng = current_rng(self.params.seed);
    }

    /// Encoder quantization step `2π / counts_per_rev`, rad; 0 without quantization.
    pub fn angle_resolution(&self) -> f64 {
        self.angle_step
    }

    /// Current ADC step `2·range / 2^bits`, A; 0 without quantization.
    pub fn current_resolution(&self) -> f64 {
        self.current_step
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

/// The extra sensors of a simulator, running: each reads its body's angle or its link's
/// torque from the truth. The configuration is validated by [`crate::Simulator::new`]
/// (`extra_sensors[j].*` fields).
#[derive(Debug, Clone)]
pub(crate) struct ExtraSensorModel {
    sensors: Vec<ExtraSensor>,
    /// Encoder step per sensor, rad (0: none or not an encoder).
    steps: Vec<f64>,
    rngs: Vec<ChaCha20Rng>,
    seed: u64,
}

fn extra_rng(seed: u64, index: usize) -> ChaCha20Rng {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    rng.set_stream(EXTRA_NOISE_STREAM + index as u64);
    rng
}

impl ExtraSensorModel {
    pub(crate) fn new(sensors: &[ExtraSensor], seed: u64) -> Self {
        let steps = sensors
            .iter()
            .map(|s| match s {
                ExtraSensor::Encoder {
                    counts_per_rev: Some(c),
                    ..
                } if *c > 0 => TAU / *c as f64,
                _ => 0.0,
            })
            .collect();
        Self {
            sensors: sensors.to_vec(),
            steps,
            rngs: (0..sensors.len()).map(|j| extra_rng(seed, j)).collect(),
            seed,
        }
    }

    /// Number of extra sensors.
    pub(crate) fn len(&self) -> usize {
        self.sensors.len()
    }

    /// One reading per sensor from the truth of the sample, into `out` (one entry each).
    pub(crate) fn measure(&mut self, t: &Truth, out: &mut [f64]) {
        for (j, (s, o)) in self.sensors.iter().zip(out.iter_mut()).enumerate() {
            *o = match *s {
                ExtraSensor::Encoder { dof, .. } => {
                    let angle = if dof == 0 {
                        t.motor_angle
                    } else {
                        t.angles[dof - 1]
                    };
                    let q = self.steps[j];
                    if q > 0.0 {
                        (angle / q).floor() * q
                    } else {
                        angle
                    }
                }
                ExtraSensor::LinkTorque { link, noise_std } => {
                    let mut torque = t.link_torques[link - 1];
                    if noise_std > 0.0 {
                        let n: f64 = self.rngs[j].sample(StandardNormal);
                        torque += noise_std * n;
                    }
                    torque
                }
            };
        }
    }

    /// Back to the first sample: restarts the noise streams.
    pub(crate) fn reset(&mut self) {
        for (j, r) in self.rngs.iter_mut().enumerate() {
            *r = extra_rng(self.seed, j);
        }
    }
}
