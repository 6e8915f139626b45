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
    /// With [`ActuatorInput::Torque`] it is the drive's torque loop (`i` is then a torque).
    pub current_loop_bandwidth: Option<f64>,
    /// What the input signal commands. Default: [`ActuatorInput::Current`].
    pub input: ActuatorInput,
}

/// What the input signal ([`crate::SimConfig::input`]) commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActuatorInput {
    /// The motor current, A (default): mean torque `k_t i` with `k_t` =
    /// [`Actuator::torque_constant`].
    #[default]
    Current,
    /// The motor torque, N·m: the drive closes its own torque loop, so the mean torque
    /// constant is exactly 1 N·m per unit ([`Actuator::torque_constant`] is not used) and
    /// every "current" of the simulator is a torque in N·m: the command and the true
    /// current of [`crate::Truth`], [`crate::Measured::current`] (the drive's torque reading,
    /// same offset/noise/ADC model with [`Sensors`]' values read in N·m),
    /// [`InitialState::current`](crate::InitialState::current). Ripple is still relative
    /// to the mean torque, cogging still adds to it, and a current loop
    /// ([`Actuator::current_loop_bandwidth`]) is then the torque loop's first-order lag.
    /// The truth's disturbance split uses `k_t = 1`: set
    /// [`NominalActuator::torque_constant`] to 1 for a model that knows it.
    Torque,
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
            input: ActuatorInput::Current,
        }
    }

    /// The mean torque constant in effect, N·m per unit of input: [`Actuator::torque_constant`]
    /// for a current input, 1 for a torque input.
    pub fn effective_torque_constant(&self) -> f64 {
        match self.input {
            ActuatorInput::Current => self.torque_constant,
            ActuatorInput::Torque => 1.0,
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

/// A spring and damper from one mass to the fixed frame: torque `-(k_g θ_i + c_g θ̇_i)` on mass `i`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ground {
    /// Stiffness to the fixed frame `k_g`, N·m/rad (finite, ≥ 0). Default: 0.
    pub stiffness: f64,
    /// Damping to the fixed frame `c_g`, N·m·s/rad (finite, ≥ 0). Default: 0.
    pub damping: f64,
}

/// The driven chain: `n ≥ 0` lumped inertias, `links[i]` joining mass `i` (0 = motor) to mass `i+1`.
///
/// `n = 0` is the unloaded actuator.
///
/// **Gears.** Link `l` (1-based) may carry an ideal gear of ratio `r_l`
/// ([`Chain::gear_ratios`]) between mass `l-1` and its spring: the spring's input end turns at
/// `θ_{l-1} / r_l` (`r > 1` a reduction), so the link torque is
/// `τ_l = k_l (θ_{l-1}/r_l - θ_l) + B_l (θ̇_{l-1}/r_l - θ̇_l)` and mass `l-1` feels
/// `τ_l / r_l`. Every value (inertias, stiffness, damping, ground terms) is the physical one
/// on its own side. The simulator refers the chain to the motor ([`Chain::referred`],
/// cumulative ratio `G_i` = [`Chain::cumulative_ratios`]) and reports everything back in
/// each body's own units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Chain {
    /// Inertia of each mass `J_1..J_n`, kg·m² (> 0).
    pub inertias: Vec<f64>,
    /// One link per mass: `links[i]` joins mass `i` (0 = motor) to mass `i+1`.
    pub links: Vec<Link>,
    /// Gear ratio of each link, dimensionless: empty (default) = every ratio 1; else one per
    /// link (`gear_ratios[i]` on `links[i]`), each finite and > 0 (`r > 1`: a reduction).
    pub gear_ratios: Vec<f64>,
    /// A spring-damper from each mass to the fixed frame: empty (default) = none; else one per
    /// mass (`ground[i]` on mass `i+1`).
    pub ground: Vec<Ground>,
}

impl Chain {
    /// A chain with the same stiffness `k` (N·m/rad) and damping `b` (N·m·s/rad) on every link.
    pub fn uniform(inertias: Vec<f64>, stiffness: f64, damping: f64) -> Self {
        let links = vec![Link { stiffness, damping }; inertias.len()];
        Self {
            inertias,
            links,
            ..Self::default()
        }
    }

    /// Cumulative gear ratios `G_1..G_n` (`G_i = Π_{l≤i} r_l`, multiplied from `r_1` on;
    /// `G_0 = 1` for the motor is not included): all 1 without gears. A missing ratio counts
    /// as 1.
    pub fn cumulative_ratios(&self) -> Vec<f64> {
        let mut g = 1.0;
        (0..self.len())
            .map(|l| {
                if let Some(r) = self.gear_ratios.get(l) {
                    g *= r;
                }
                g
            })
            .collect()
    }

    /// True when some gear ratio is not 1.
    pub fn is_geared(&self) -> bool {
        self.gear_ratios.iter().any(|&r| r != 1.0)
    }

    /// True when some mass has a non-zero ground stiffness or damping.
    pub fn is_grounded(&self) -> bool {
        self.ground
            .iter()
            .any(|g| g.stiffness != 0.0 || g.damping != 0.0)
    }

    /// The equivalent gearless chain, referred to the motor side: coordinates
    /// `θ'_i = G_i θ_i`, inertias `J_i / G_i²`, link stiffness and damping `k_l / G_l²`,
    /// `B_l / G_l²`, ground terms `k_g / G_i²`, `c_g / G_i²` (empty when `self.ground` is);
    /// `gear_ratios` empty. A torque `τ` on mass `i` enters it as `τ / G_i`; its link torque
    /// `τ'_l` is the physical one over `G_l`. Without gears it is `self` value for value.
    pub fn referred(&self) -> Chain {
        let g = self.cumulative_ratios();
        // Robust to unvalidated lengths: an entry without a ratio is ungeared.
        let sq = |i: usize| g.get(i).map_or(1.0, |x| x * x);
        Chain {
            inertias: self
                .inertias
                .iter()
                .enumerate()
                .map(|(i, j)| j / sq(i))
                .collect(),
            links: self
                .links
                .iter()
                .enumerate()
                .map(|(l, k)| Link {
                    stiffness: k.stiffness / sq(l),
                    damping: k.damping / sq(l),
                })
                .collect(),
            gear_ratios: Vec::new(),
            ground: self
                .ground
                .iter()
                .enumerate()
                .map(|(i, gr)| Ground {
                    stiffness: gr.stiffness / sq(i),
                    damping: gr.damping / sq(i),
                })
                .collect(),
        }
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
