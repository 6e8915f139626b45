//! Physical parameters of the plant, in SI units.
//!
//! Every field documents its unit and its default. Scenario files are converted
//! into these structs once, by the runner; the simulator never parses text.

/// The actuator model the estimators are told about (what a datasheet gives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalActuator {
    /// Nominal rotor inertia `J_mo`, kg·m². Default: 2.09e-5 (paper Table I, 209 g·cm²).
    pub inertia: f64,
    /// Nominal torque constant `k_to`, N·m/A. Default: 0.0406 (paper Table I, 40.6 mN·m/A).
    pub torque_constant: f64,
}

impl Default for NominalActuator {
    fn default() -> Self {
        Self {
            inertia: 2.09e-5,
            torque_constant: 0.0406,
        }
    }
}

/// One harmonic `a cos(h x) + b sin(h x)` of a periodic function of an angle `x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Harmonic order `h` (≥ 1), dimensionless. No default.
    pub order: u32,
    /// Cosine coefficient `a`. Unit: see the field holding the harmonic.
    pub cos: f64,
    /// Sine coefficient `b`. Unit: see the field holding the harmonic.
    pub sin: f64,
}

/// Motor friction `τ_f(ω) = B_m ω + τ_c tanh(ω / ω_s)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Friction {
    /// Viscous coefficient `B_m`, N·m·s/rad (≥ 0). Default: 0.
    pub viscous: f64,
    /// Coulomb level `τ_c`, N·m (≥ 0). Default: 0.
    pub coulomb: f64,
    /// Velocity scale `ω_s` of the smooth Coulomb term, rad/s (> 0 when `coulomb > 0`). Default: 0.01.
    pub coulomb_velocity_scale: f64,
}

/// The true actuator: deliberately different from [`NominalActuator`].
///
/// Electromagnetic torque:
/// `τ_m = k_t i (1 + Σ_h a_h cos(h θ_e) + b_h sin(h θ_e)) + Σ_h c_h cos(h θ_m) + d_h sin(h θ_m)`
/// with `θ_e = p θ_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuator {
    /// True rotor inertia `J_m`, kg·m² (> 0). Default: nominal inertia.
    pub inertia: f64,
    /// True mean torque constant `k_t`, N·m/A (> 0). Default: nominal torque constant.
    pub torque_constant: f64,
    /// Pole pairs `p` (≥ 1): electrical angle `θ_e = p θ_m`. Default: 4.
    pub pole_pairs: u32,
    /// Torque-ripple harmonics on the electrical angle; coefficients are
    /// relative to the mean torque (dimensionless, e.g. 0.02 = 2 %). Default: none.
    pub ripple: Vec<Harmonic>,
    /// Cogging harmonics on the mechanical angle; coefficients in N·m,
    /// independent of current. Default: none.
    pub cogging: Vec<Harmonic>,
    /// Motor-side friction. Default: none.
    pub friction: Friction,
    /// Bandwidth of a first-order current loop, rad/s: the true current obeys
    /// `di/dt = ω_c (i_cmd - i)`. `None` (default): the current equals the command.
    pub current_loop_bandwidth: Option<f64>,
}

impl Actuator {
    /// The ideal actuator: exactly the nominal model, no ripple, no friction.
    pub fn ideal(nominal: &NominalActuator) -> Self {
        Self {
            inertia: nominal.inertia,
            torque_constant: nominal.torque_constant,
            pole_pairs: 4,
            ripple: Vec::new(),
            cogging: Vec::new(),
            friction: Friction {
                coulomb_velocity_scale: 0.01,
                ..Friction::default()
            },
            current_loop_bandwidth: None,
        }
    }

    /// True when every term of the actuator is linear in the state and input
    /// (no ripple, no cogging, no Coulomb friction): the exact ZOH engine applies.
    pub fn is_linear(&self) -> bool {
        self.ripple.is_empty() && self.cogging.is_empty() && self.friction.coulomb == 0.0
    }
}

/// One torsional link between mass `i-1` and mass `i` (link 1 joins motor and mass 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// Stiffness `k_i`, N·m/rad (≥ 0). No default.
    pub stiffness: f64,
    /// Damping `B_i`, N·m·s/rad (≥ 0). No default.
    pub damping: f64,
}

/// The driven chain: `n ≥ 0` lumped inertias, `links[i]` joining mass `i` (0 = motor) to mass `i+1`.
///
/// `n = 0` is the unloaded actuator.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Chain {
    /// Inertia of each mass `J_1..J_n`, kg·m² (> 0).
    pub inertias: Vec<f64>,
    /// One link per mass: `links[i]` joins mass `i` (0 = motor) to mass `i+1`.
    pub links: Vec<Link>,
}

impl Chain {
    /// A chain with the same stiffness `k` (N·m/rad) and damping `b` (N·m·s/rad) on every link.
    pub fn uniform(inertias: Vec<f64>, stiffness: f64, damping: f64) -> Self {
        let links = vec![Link { stiffness, damping }; inertias.len()];
        Self { inertias, links }
    }

    /// Number of masses `n` (the motor not counted).
    pub fn len(&self) -> usize {
        self.inertias.len()
    }

    /// True for the unloaded actuator (`n = 0`).
    pub fn is_empty(&self) -> bool {
        self.inertias.is_empty()
    }

    /// The paper's Table I chain: `J1 = J2 = 5.1529e-4`, `J3 = 6.1927e-4` kg·m²,
    /// uniform `k = 1.5465` N·m/rad and the given damping (N·m·s/rad; docs/DESIGN.md §4
    /// discusses the two readings, 0.08433 as printed and 8.433e-4).
    pub fn paper_table1(damping: f64) -> Self {
        Self::uniform(vec![5.1529e-4, 5.1529e-4, 6.1927e-4], 1.5465, damping)
    }
}

/// How the drive obtains the motor velocity it reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VelocityMeasurement {
    /// `(θq_k - θq_{k-1}) / dt` of the quantized encoder angle (default):
    /// the average velocity over the last sample, i.e. half a sample late.
    #[default]
    BackwardDifference,
    /// The true velocity at the sample instant (an ideal tachometer).
    Ideal,
}

/// The drive's sensors. Defaults are ideal (no quantization, no noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// Encoder counts per mechanical revolution; `None` (default) = no quantization.
    /// Quantization step `2π / counts_per_rev` rad, angle rounded down (floor) as an incremental encoder counts.
    pub encoder_counts_per_rev: Option<u64>,
    /// Velocity measurement. Default: backward difference.
    pub velocity: VelocityMeasurement,
    /// Standard deviation of white Gaussian current-sensor noise, A (≥ 0). Default: 0.
    pub current_noise_std: f64,
    /// Constant current-sensor offset, A. Default: 0.
    pub current_offset: f64,
    /// Current ADC resolution in bits; `None` (default) = no quantization.
    pub current_adc_bits: Option<u32>,
    /// Current ADC full range ±`current_adc_range`, A (> 0 when bits are set); readings saturate. Default: 10.
    pub current_adc_range: f64,
    /// Seed of the sensor noise generator. Default: 0. Same seed, bit-identical stream.
    pub seed: u64,
    /// Degree of freedom the primary encoder sits on: 0 (default) = the motor, `i` = mass `i`
    /// (1-based, `0..=n`). [`Measured::angle`](crate::Measured::angle) and
    /// [`Measured::velocity`](crate::Measured::velocity) are then that body's encoder
    /// reading and velocity (same quantization and velocity rules), in its own physical
    /// units (rad, rad/s; with gears, the body's own angle, not the motor-side one).
    pub encoder_dof: usize,
}

impl Default for Sensors {
    fn default() -> Self {
        Self {
            encoder_counts_per_rev: None,
            velocity: VelocityMeasurement::BackwardDifference,
            current_noise_std: 0.0,
            current_offset: 0.0,
            current_adc_bits: None,
            current_adc_range: 10.0,
            seed: 0,
            encoder_dof: 0,
        }
    }
}

/// An extra sensor beside the drive's own ([`crate::SimConfig::extra_sensors`]): each
/// sample yields one reading per extra sensor, in order ([`crate::Sample::extra`]).
///
/// Noise: one ChaCha20 stream per extra sensor, seeded by [`Sensors::seed`] on stream
/// `100 + index` (index in [`crate::SimConfig::extra_sensors`]), so adding a sensor shifts
/// no other noise stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExtraSensor {
    /// An extra encoder on degree of freedom `dof` (0 = motor, `i` = mass `i`, `0..=n`):
    /// the body's own angle, rad (unwrapped), floor-quantized like the main encoder
    /// (`floor(θ / q) · q`, `q = 2π / counts_per_rev`).
    Encoder {
        /// Degree of freedom, `0..=n` (0 = motor). No default.
        dof: usize,
        /// Counts per revolution (≥ 1); `None` = no quantization (the truth angle exactly).
        counts_per_rev: Option<u64>,
    },
    /// A torque transducer on link `link` (1-based, `1..=n`; link `l` joins dof `l-1` and
    /// `l`) reading the link torque `τ_l`, N·m (the same `τ_l` as
    /// [`crate::Truth::link_torques`]: with gears, the torque in the physical spring) plus
    /// white Gaussian noise of `noise_std` N·m.
    LinkTorque {
        /// Link, `1..=n`. No default.
        link: usize,
        /// Noise standard deviation, N·m (finite, ≥ 0). No default.
        noise_std: f64,
    },
}

/// Engine substeps per control sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Substeps {
    /// Chosen from the fastest mode so the integrator resolves it (default).
    #[default]
    Auto,
    /// A fixed number of substeps (≥ 1); validation refuses one too coarse for the fastest mode.
    Fixed(u32),
}

/// Sampling and integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Control sample period `dt`, s (> 0). Default: 1e-4 (10 kHz).
    pub sample_period: f64,
    /// Integrator substeps per control sample. Default: automatic.
    pub substeps: Substeps,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            sample_period: 1e-4,
            substeps: Substeps::Auto,
        }
    }
}
