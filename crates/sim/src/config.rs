//! The simulator's configuration: plant parameters, timing, input and external torques.

use crate::error::SimError;
use crate::params::{
    Actuator, Chain, ExtraSensor, Harmonic, NominalActuator, Sensors, Substeps, Timing,
};
use crate::signal::Signal;

/// Which side of its stop angle a [`ContactStop`] blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StopSide {
    /// The stop engages when the angle exceeds the stop angle (`θ > θ_stop`) and pushes back negatively (default).
    #[default]
    Positive,
    /// The stop engages when the angle is below the stop angle (`θ < θ_stop`) and pushes back positively.
    Negative,
}

/// A compliant end stop: a unilateral penalty spring-damper on one mass.
///
/// With penetration `p = s (θ - θ_stop)` (`s = +1` for [`StopSide::Positive`],
/// `-1` for [`StopSide::Negative`]), the torque on the mass is
/// `τ = -s max(0, k p + c ṗ)` while `p > 0`, and `0` otherwise: the stop pushes,
/// it never pulls (the damper cannot glue the mass to the stop).
/// Angle, stiffness and damping are the mass's own (physical); on a geared chain the
/// simulator refers them (`G θ_stop`, `k / G²`, `c / G²`), which keeps the same engagement.
/// The torque is a function of the state, so it acts *within* each sample
/// (it is not held over the sample like signal torques) and the plant is
/// integrated by the substepped engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactStop {
    /// The mass the stop acts on, 1-based (`1..=n`); `None` (default): the last mass (the tip).
    pub mass: Option<usize>,
    /// Stop angle `θ_stop`, rad. Default: 0.
    pub angle: f64,
    /// Which side is blocked. Default: positive.
    pub side: StopSide,
    /// Contact stiffness `k`, N·m/rad (> 0). Default: 100.
    pub stiffness: f64,
    /// Contact damping `c`, N·m·s/rad (≥ 0). Default: 0.1.
    pub damping: f64,
}

impl Default for ContactStop {
    fn default() -> Self {
        Self {
            mass: None,
            angle: 0.0,
            side: StopSide::Positive,
            stiffness: 100.0,
            damping: 0.1,
        }
    }
}

/// An external torque acting on one mass of the chain.
#[derive(Debug, Clone, PartialEq)]
pub enum ExternalTorque {
    /// A prescribed torque (N·m) on `mass`, sampled at `t_k` and held (ZOH) over `[t_k, t_{k+1})`
    /// like the current command. Several sources on the same mass add up.
    Signal {
        /// The mass, 1-based (`1..=n`).
        mass: usize,
        /// The torque on the mass itself, N·m (physical, gears or not).
        signal: Signal,
    },
    /// A compliant end stop (state-dependent torque).
    ContactStop(ContactStop),
}

/// The plant state at `t = 0`. Empty vectors mean "all zero". Default: rest at zero.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InitialState {
    /// Motor angle `θ_m(0)`, rad. Default: 0.
    pub motor_angle: f64,
    /// Motor velocity `θ̇_m(0)`, rad/s. Default: 0.
    pub motor_velocity: f64,
    /// Angles `θ_1..θ_n` at `t = 0`, rad, each mass's own (physical, gears or not); empty
    /// (default) or `n` entries.
    pub angles: Vec<f64>,
    /// Velocities at `t = 0`, rad/s, each mass's own; empty (default) or `n` entries.
    pub velocities: Vec<f64>,
    /// True motor current at `t = 0`, A (N·m with a torque input); used only with a current
    /// loop. Default: 0.
    pub current: f64,
}

/// How the rapier engine models the chain's springs and dampers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RapierSprings {
    /// Link torques `k Δθ + B Δω` computed from the bodies' angles and velocities at the start of
    /// every rapier step and applied with `add_torque` (symplectic Euler: no numerical damping,
    /// frequency error `≈ (ωh)²/24`). Default: the accurate choice (crate README, "rapier engine").
    #[default]
    AppliedTorques,
    /// Each link a revolute impulse joint with a `MotorModel::ForceBased` position motor of
    /// stiffness `k` and damping `B`: rapier's own implicit spring, which adds numerical damping
    /// of about `ωh/2` per mode (kept for comparison; see the README for its measured error).
    JointMotors,
}

/// The environment of the rapier engine: a lever on the last disk that strikes a fixed,
/// compliant obstacle (a rapier contact). The truth external torque on the last mass is the
/// torque about the axis of the contact impulses rapier reports, averaged over each sample.
///
/// Geometry (metres, visual scale only: the dynamics depend on the angles): the lever is a box
/// from `0.2·lever_length` to `lever_length` along the disk's +x axis, `lever_width` thick;
/// the obstacle is a fixed box whose face meets the lever's leading face when the last mass
/// is at `angle`, covering the outer quarter of the lever.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RapierContact {
    /// Lever length (tip radius), m (> 0). Default: 0.1.
    pub lever_length: f64,
    /// Lever thickness (and height along the axis), m (> 0, < `lever_length`). Default: 0.01.
    pub lever_width: f64,
    /// Last-mass angle at which the lever touches the obstacle, rad (|angle| < π). Default: 0.2.
    pub angle: f64,
    /// Which way the lever must turn to strike (positive: `θ_n` increasing). Default: positive.
    pub side: StopSide,
    /// Contact softness natural frequency, Hz (> 0): rapier's `contact_softness` and
    /// `static_contact_softness`. Default: 100.
    pub natural_frequency: f64,
    /// Contact softness damping ratio (≥ 0). Default: 1.
    pub damping_ratio: f64,
    /// Restitution coefficient of both colliders, in `[0, 1]`. Default: 0. Friction is always 0.
    pub restitution: f64,
}

impl Default for RapierContact {
    fn default() -> Self {
        Self {
            lever_length: 0.1,
            lever_width: 0.01,
            angle: 0.2,
            side: StopSide::Positive,
            natural_frequency: 100.0,
            damping_ratio: 1.0,
            restitution: 0.0,
        }
    }
}

impl RapierContact {
    /// The exact engine's penalty [`ContactStop`] matching this contact on a mass of inertia
    /// `inertia` (kg·m², the last mass's): stiffness `k = J (2πf)²` (the softness frequency),
    /// damping `c = 2 ζ_e J (2πf)` with `ζ_e = -ln e / √(π² + ln² e)` the damping ratio whose
    /// free bounce has rapier's restitution `e` (`e = 0`: `ζ_e = 1`). rapier's contact is not
    /// this spring (it removes the approach velocity in the velocity solve and corrects the
    /// penetration softly); the README reports how close the two runs come.
    pub fn equivalent_stop(&self, inertia: f64) -> ContactStop {
        let w = std::f64::consts::TAU * self.natural_frequency;
        let zeta = if self.restitution <= 0.0 {
            1.0
        } else {
            let l = -self.restitution.ln();
            l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
        };
        ContactStop {
            mass: None,
            angle: self.angle,
            side: self.side,
            stiffness: inertia * w * w,
            damping: 2.0 * zeta * inertia * w,
        }
    }
}

/// Settings of the rapier3d-f64 engine ([`EngineChoice::Rapier`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RapierSettings {
    /// rapier steps per control sample (≥ 1); each is one `PhysicsPipeline` step of
    /// `h = dt / substeps` with one solver iteration. Default: 10 (h = 10 µs at 10 kHz; the
    /// README's table shows agreement and cost against this).
    pub substeps: u32,
    /// How the springs and dampers are modelled. Default: applied torques.
    pub springs: RapierSprings,
    /// The lever-and-obstacle contact; `None` (default): no environment.
    pub contact: Option<RapierContact>,
}

impl Default for RapierSettings {
    fn default() -> Self {
        Self {
            substeps: 10,
            springs: RapierSprings::AppliedTorques,
            contact: None,
        }
    }
}

/// Which integrator the simulator uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum EngineChoice {
    /// [`EngineChoice::Exact`] when the plant is linear (actuator linear, no contact stop)
    /// and `n ≤` [`crate::engine::EXACT_MAX_MASSES`]; [`EngineChoice::Exponential`] when
    /// its Taylor path can serve the whole sample period (`n ≤ 12`, the actuator the only
    /// nonlinear channel, no current loop, harmonics on one base angle, automatic
    /// substeps, `|λ|max dt ≤` [`crate::engine::AUTO_LAMBDA_H`]: where RK4 would take one
    /// substep); otherwise [`EngineChoice::Substepped`] (default; crate README, "Engines").
    #[default]
    Auto,
    /// Exact zero-order-hold discretisation (matrix exponential). Refused for a nonlinear plant.
    Exact,
    /// The exact linear part with the nonlinear terms (ripple, cogging, Coulomb friction,
    /// contact stops) as an input over each substep: fourth-order exponential Runge-Kutta
    /// (ETDRK4), or the actuator torque's degree-4 Taylor polynomial in time (fifth order)
    /// where the actuator is the only nonlinear channel and the substep short enough; substeps
    /// ([`Timing::substeps`]) chosen from the nonlinear terms alone. Dense in the state:
    /// `(2n + 2)²` multiply-adds per substep.
    Exponential,
    /// Classical fourth-order Runge-Kutta with substeps ([`Timing::substeps`]), O(n) per substep.
    Substepped,
    /// The chain as rapier3d-f64 rigid disks (crate feature `rapier`, on by default; without it
    /// [`crate::Simulator::new`] refuses this choice). [`Timing::substeps`] is not used.
    Rapier(RapierSettings),
}

/// Everything the simulator needs. Build it in code (the runner converts scenario files into it).
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The actuator model the estimators are told about.
    pub nominal: NominalActuator,
    /// The true actuator.
    pub actuator: Actuator,
    /// The driven chain (`n = 0`: unloaded actuator).
    pub chain: Chain,
    /// The drive's sensors.
    pub sensors: Sensors,
    /// Sample period and substeps.
    pub timing: Timing,
    /// Current command `u`, A (a torque command, N·m, with
    /// [`ActuatorInput::Torque`](crate::ActuatorInput::Torque)), sampled at `t_k` and held
    /// over the sample.
    pub input: Signal,
    /// External torques (signals and contact stops). Default: none.
    pub external: Vec<ExternalTorque>,
    /// State at `t = 0`. Default: rest.
    pub initial: InitialState,
    /// Integrator. Default: automatic.
    pub engine: EngineChoice,
    /// Sensors beside the drive's own, one reading each per sample
    /// ([`crate::Sample::extra`], [`crate::record::MeasuredRecord::extra`]), in this order.
    /// Default: none.
    pub extra_sensors: Vec<ExtraSensor>,
}

impl SimConfig {
    /// A configuration with the given chain and input, the ideal (nominal) actuator,
    /// ideal sensors, default timing, no external torque, starting at rest.
    pub fn new(chain: Chain, input: Signal) -> Self {
        let nominal = NominalActuator::default();
        Self {
            nominal,
            actuator: Actuator::ideal(&nominal),
            chain,
            sensors: Sensors::default(),
            timing: Timing::default(),
            input,
            external: Vec::new(),
            initial: InitialState::default(),
            engine: EngineChoice::Auto,
            extra_sensors: Vec::new(),
        }
    }

    /// True when the plant is linear: linear actuator and no contact stop.
    pub fn is_linear(&self) -> bool {
        self.actuator.is_linear()
            && !self
                .external
                .iter()
                .any(|e| matches!(e, ExternalTorque::ContactStop(_)))
    }
}

fn finite(field: impl FnOnce() -> String, value: f64) -> Result<(), SimError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SimError::NotFinite {
            field: field(),
            value,
        })
    }
}

fn positive(field: impl Fn() -> String, value: f64) -> Result<(), SimError> {
    finite(&field, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(SimError::NotPositive {
            field: field(),
            value,
        })
    }
}

fn non_negative(field: impl Fn() -> String, value: f64) -> Result<(), SimError> {
    finite(&field, value)?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(SimError::Negative {
            field: field(),
            value,
        })
    }
}

fn harmonics(field: &str, hs: &[Harmonic]) -> Result<(), SimError> {
    for (j, h) in hs.iter().enumerate() {
        if h.order == 0 {
            return Err(SimError::Invalid {
                field: format!("{field}[{j}].order"),
                reason: "harmonic order must be >= 1, got 0".to_owned(),
            });
        }
        finite(|| format!("{field}[{j}].cos"), h.cos)?;
        finite(|| format!("{field}[{j}].sin"), h.sin)?;
    }
    Ok(())
}

/// The largest torque constant a plant or its nominal actuator may have, N·m/A: past
/// any motor's (tens of N·m/A) by far, and below where the exact engine's discretisation
/// loses the plant's own rates to the input column's size.
pub const MAX_TORQUE_CONSTANT: f64 = 1e4;

/// The largest relative torque ripple of one harmonic, `|cos| + |sin|`: a ripple past 1
/// would reverse the motor's torque.
pub const MAX_RIPPLE: f64 = 1.0;

/// Checks every parameter that does not need the signal/sensor modules or the
/// eigenvalues (those are checked by [`crate::Simulator::new`]).
pub(crate) fn validate_parameters(c: &SimConfig) -> Result<(), SimError> {
    positive(|| "nominal.inertia".into(), c.nominal.inertia)?;
    positive(
        || "nominal.torque_constant".into(),
        c.nominal.torque_constant,
    )?;
    let a = &c.actuator;
    positive(|| "actuator.inertia".into(), a.inertia)?;
    positive(|| "actuator.torque_constant".into(), a.torque_constant)?;
    for (field, kt) in [
        ("nominal.torque_constant", c.nominal.torque_constant),
        ("actuator.torque_constant", a.torque_constant),
    ] {
        if kt > MAX_TORQUE_CONSTANT {
            return Err(SimError::Invalid {
                field: field.into(),
                reason: format!(
                    "{kt:e} N·m/A: at most {MAX_TORQUE_CONSTANT:e} N·m/A (is a value off by orders of magnitude?)"
                ),
            });
        }
    }
    for (j, h) in a.ripple.iter().enumerate() {
        if h.cos.abs() + h.sin.abs() > MAX_RIPPLE {
            return Err(SimError::Invalid {
                field: format!("actuator.ripple[{j}]"),
                reason: format!(
                    "cos {:e}, sin {:e}: a ripple is relative to the torque constant, |cos| + |sin| at most {MAX_RIPPLE} (a torque swinging {:.0} % either way)",
                    h.cos,
                    h.sin,
                    100.0 * MAX_RIPPLE
                ),
            });
        }
    }
    if a.pole_pairs == 0 {
        return Err(SimError::Invalid {
            field: "actuator.pole_pairs".into(),
            reason: "must be >= 1, got 0".into(),
        });
    }
    harmonics("actuator.ripple", &a.ripple)?;
    harmonics("actuator.cogging", &a.cogging)?;
    non_negative(|| "actuator.friction.viscous".into(), a.friction.viscous)?;
    non_negative(|| "actuator.friction.coulomb".into(), a.friction.coulomb)?;
    if a.friction.coulomb > 0.0 {
        positive(
            || "actuator.friction.coulomb_velocity_scale".into(),
            a.friction.coulomb_velocity_scale,
        )?;
    }
    if let Some(wc) = a.current_loop_bandwidth {
        positive(|| "actuator.current_loop_bandwidth".into(), wc)?;
    }

    let n = c.chain.len();
    if n > MAX_MASSES {
        return Err(SimError::Invalid {
            field: "chain.inertias".into(),
            reason: format!(
                "{n} masses: at most {MAX_MASSES} (the simulator's matrices grow as n², its eigenvalue problems as n³)"
            ),
        });
    }
    if c.chain.links.len() != n {
        return Err(SimError::LengthMismatch {
            field: "chain.links".into(),
            expected: n,
            got: c.chain.links.len(),
        });
    }
    for (i, &j) in c.chain.inertias.iter().enumerate() {
        positive(|| format!("chain.inertias[{i}]"), j)?;
    }
    for (i, l) in c.chain.links.iter().enumerate() {
        non_negative(|| format!("chain.links[{i}].stiffness"), l.stiffness)?;
        non_negative(|| format!("chain.links[{i}].damping"), l.damping)?;
    }
    gear_ratios(&c.chain)?;
    if !c.chain.ground.is_empty() && c.chain.ground.len() != n {
        return Err(SimError::LengthMismatch {
            field: "chain.ground".into(),
            expected: n,
            got: c.chain.ground.len(),
        });
    }
    for (i, g) in c.chain.ground.iter().enumerate() {
        non_negative(|| format!("chain.ground[{i}].stiffness"), g.stiffness)?;
        non_negative(|| format!("chain.ground[{i}].damping"), g.damping)?;
    }

    positive(|| "timing.sample_period".into(), c.timing.sample_period)?;
    if c.timing.substeps == Substeps::Fixed(0) {
        return Err(SimError::Invalid {
            field: "timing.substeps".into(),
            reason: "Fixed(0): must be >= 1".into(),
        });
    }

    for (e, ext) in c.external.iter().enumerate() {
        match ext {
            ExternalTorque::Signal { mass, .. } => {
                if *mass == 0 || *mass > n {
                    return Err(SimError::MassIndex {
                        field: format!("external[{e}].mass"),
                        index: *mass,
                        masses: n,
                    });
                }
            }
            ExternalTorque::ContactStop(s) => {
                match s.mass {
                    Some(m) if m == 0 || m > n => {
                        return Err(SimError::MassIndex {
                            field: format!("external[{e}].mass"),
                            index: m,
                            masses: n,
                        });
                    }
                    None if n == 0 => {
                        return Err(SimError::Invalid {
                            field: format!("external[{e}]"),
                            reason: "a contact stop needs a mass, and the chain has none (n = 0)"
                                .into(),
                        });
                    }
                    _ => {}
                }
                finite(|| format!("external[{e}].angle"), s.angle)?;
                positive(|| format!("external[{e}].stiffness"), s.stiffness)?;
                non_negative(|| format!("external[{e}].damping"), s.damping)?;
            }
        }
    }

    if c.sensors.encoder_dof > n {
        return Err(SimError::Invalid {
            field: "sensors.encoder_dof".into(),
            reason: format!(
                "must be in 0..={n} (0 = the motor, i = mass i, 1-based), got {}",
                c.sensors.encoder_dof
            ),
        });
    }
    for (i, s) in c.extra_sensors.iter().enumerate() {
        match *s {
            ExtraSensor::Encoder {
                dof,
                counts_per_rev,
            } => {
                if dof > n {
                    return Err(SimError::Invalid {
                        field: format!("extra_sensors[{i}].dof"),
                        reason: format!(
                            "must be in 0..={n} (0 = the motor, i = mass i, 1-based), got {dof}"
                        ),
                    });
                }
                if counts_per_rev == Some(0) {
                    return Err(SimError::Invalid {
                        field: format!("extra_sensors[{i}].counts_per_rev"),
                        reason: "must be >= 1 count (None: no quantization), got 0".into(),
                    });
                }
            }
            ExtraSensor::LinkTorque { link, noise_std } => {
                if link == 0 || link > n {
                    return Err(SimError::Invalid {
                        field: format!("extra_sensors[{i}].link"),
                        reason: if n == 0 {
                            format!("the chain has no link (n = 0), got {link}")
                        } else {
                            format!(
                                "must be in 1..={n} (1-based, link l joins dof l-1 and l), got {link}"
                            )
                        },
                    });
                }
                non_negative(|| format!("extra_sensors[{i}].noise_std"), noise_std)?;
            }
        }
    }

    let init = &c.initial;
    finite(|| "initial.motor_angle".into(), init.motor_angle)?;
    finite(|| "initial.motor_velocity".into(), init.motor_velocity)?;
    finite(|| "initial.current".into(), init.current)?;
    for (name, v) in [("angles", &init.angles), ("velocities", &init.velocities)] {
        if !v.is_empty() && v.len() != n {
            return Err(SimError::LengthMismatch {
                field: format!("initial.{name}"),
                expected: n,
                got: v.len(),
            });
        }
        for (i, &x) in v.iter().enumerate() {
            finite(|| format!("initial.{name}[{i}]"), x)?;
        }
    }

    rate_bound(&c.actuator, &c.chain)?;
    if let Substeps::Fixed(s) = c.timing.substeps
        && u64::from(s) > crate::engine::MAX_AUTO_SUBSTEPS
    {
        return Err(SimError::Invalid {
            field: "timing.substeps".into(),
            reason: format!(
                "{s} substeps per sample: at most {} (a plant that needs more is too stiff for the sample period)",
                crate::engine::MAX_AUTO_SUBSTEPS
            ),
        });
    }
    if let EngineChoice::Rapier(_) = &c.engine {
        if c.chain.is_geared() {
            return Err(SimError::Invalid {
                field: "chain.gear_ratios".into(),
                reason: "the rapier engine models ungeared chains only; use the exact or substepped engine"
                    .into(),
            });
        }
        if c.chain.is_grounded() {
            return Err(SimError::Invalid {
                field: "chain.ground".into(),
                reason: "the rapier engine models no spring or damper to ground; use the exact or substepped engine"
                    .into(),
            });
        }
    }
    if let EngineChoice::Rapier(r) = &c.engine
        && u64::from(r.substeps) > crate::engine::MAX_AUTO_SUBSTEPS
    {
        return Err(SimError::Invalid {
            field: "engine.rapier.substeps".into(),
            reason: format!(
                "{} substeps per sample: at most {}",
                r.substeps,
                crate::engine::MAX_AUTO_SUBSTEPS
            ),
        });
    }

    if c.engine == EngineChoice::Exact && !c.is_linear() {
        return Err(SimError::Invalid {
            field: "engine".into(),
            reason:
                "the exact (ZOH) engine needs a linear plant: no ripple, cogging, Coulomb friction \
                     or contact stop; use EngineChoice::Exponential, Substepped or Auto"
                    .into(),
        });
    }
    Ok(())
}

/// Most masses a chain may have.
pub const MAX_MASSES: usize = 300;

/// Fastest rate a plant may have, rad/s: `√(k/J)`, `B/J`, the current loop. Beyond it
/// no sample period this workbench simulates resolves the plant (and the eigenvalue and
/// matrix-exponential routines lose their meaning before they lose their precision).
pub const MAX_RATE: f64 = 1e8;

/// Refuse gear ratios that are not one per link, not finite or not > 0, or whose
/// cumulative product makes a referred inertia ([`Chain::referred`]) unrepresentable.
fn gear_ratios(chain: &Chain) -> Result<(), SimError> {
    let n = chain.len();
    if chain.gear_ratios.is_empty() {
        return Ok(());
    }
    if chain.gear_ratios.len() != n {
        return Err(SimError::LengthMismatch {
            field: "chain.gear_ratios".into(),
            expected: n,
            got: chain.gear_ratios.len(),
        });
    }
    for (l, &r) in chain.gear_ratios.iter().enumerate() {
        positive(|| format!("chain.gear_ratios[{l}]"), r)?;
    }
    for (i, &g) in chain.cumulative_ratios().iter().enumerate() {
        let referred = chain.inertias.get(i).map_or(1.0, |j| j / (g * g));
        if !(g * g).is_finite() || !referred.is_normal() {
            return Err(SimError::Invalid {
                field: format!("chain.gear_ratios[{i}]"),
                reason: format!(
                    "the cumulative ratio G_{} = {g:e} refers mass {} to {referred:e} kg·m² on the motor side: not representable",
                    i + 1,
                    i + 1
                ),
            });
        }
    }
    Ok(())
}

/// Refuse a plant whose fastest rate, bounded from above without an eigenvalue problem
/// (each body's `√(Σk/J)` and `ΣB/J` on the chain referred to the motor side, ground terms
/// included, the current loop, Coulomb and cogging slopes), is not finite or above
/// [`MAX_RATE`]: the field that sets it is named.
pub fn rate_bound(a: &Actuator, chain: &Chain) -> Result<(), SimError> {
    rate_bound_of("plant", a, chain)
}

/// [`rate_bound`] for a drive the message calls `subject` (`"plant"`, `"model"`: "the
/// model's fastest rate is ..."), e.g. the engineer's model of it, whose rates the
/// estimators' discretisations take.
pub fn rate_bound_of(subject: &str, a: &Actuator, chain: &Chain) -> Result<(), SimError> {
    gear_ratios(chain)?;
    // With gears the values are the motor side's (`J/G²`, `k/G²`), not the file's.
    let referred = if chain.gear_ratios.iter().any(|&r| r != 1.0) {
        ", referred to the motor side"
    } else {
        ""
    };
    let chain = &chain.referred();
    let n = chain.len();
    let link = |i: usize| chain.links.get(i);
    let mut worst = (0.0_f64, String::new());
    let mut see = |rate: f64, field: String| {
        if rate.is_nan() || rate > worst.0 {
            worst = (rate, field);
        }
    };
    let mut inertias: Vec<f64> = std::iter::once(a.inertia)
        .chain(chain.inertias.iter().copied())
        .collect();
    inertias.sort_by(f64::total_cmp);
    let median = inertias[inertias.len() / 2];
    // Body 0 is the motor; body i the chain's mass i (1-based), links i-1 and i around it.
    for body in 0..=n {
        let (j, jname) = if body == 0 {
            (a.inertia, "actuator.inertia".to_owned())
        } else {
            (
                chain.inertias[body - 1],
                format!("chain.inertias[{}]", body - 1),
            )
        };
        // Each sum with its largest term's field, which the message and the error's
        // field name (a stiffness of 1e20 is that stiffness's fault, not the inertia's).
        let (mut k, mut b) = (0.0, 0.0);
        let (mut k_top, mut b_top) = ((0.0_f64, jname.clone()), (0.0_f64, jname.clone()));
        let add = |sum: &mut f64, top: &mut (f64, String), v: f64, field: String| {
            *sum += v;
            if v.is_nan() || v.abs() > top.0 {
                *top = (v.abs(), field);
            }
        };
        for l in [body.checked_sub(1), Some(body)].into_iter().flatten() {
            if let Some(link) = link(l) {
                add(
                    &mut k,
                    &mut k_top,
                    link.stiffness,
                    format!("chain.links[{l}].stiffness"),
                );
                add(
                    &mut b,
                    &mut b_top,
                    link.damping,
                    format!("chain.links[{l}].damping"),
                );
            }
        }
        if body > 0
            && let Some(g) = chain.ground.get(body - 1)
        {
            let i = body - 1;
            add(
                &mut k,
                &mut k_top,
                g.stiffness,
                format!("chain.ground[{i}].stiffness"),
            );
            add(
                &mut b,
                &mut b_top,
                g.damping,
                format!("chain.ground[{i}].damping"),
            );
        }
        if body == 0 {
            add(
                &mut b,
                &mut b_top,
                a.friction.viscous,
                "actuator.friction.viscous".into(),
            );
            if a.friction.coulomb > 0.0 {
                add(
                    &mut b,
                    &mut b_top,
                    a.friction.coulomb / a.friction.coulomb_velocity_scale,
                    "actuator.friction.coulomb".into(),
                );
            }
            for (h, c) in a.cogging.iter().enumerate() {
                add(
                    &mut k,
                    &mut k_top,
                    (c.cos.abs() + c.sin.abs()) * f64::from(c.order),
                    format!("actuator.cogging[{h}]"),
                );
            }
        }
        // The inertia is to blame when the same terms on the bodies' median inertia
        // would be within the limit (a 1e-308 kg·m² mass), the term otherwise.
        let blame = |rate_on_median: f64, top: &str| {
            if rate_on_median <= MAX_RATE {
                jname.clone()
            } else {
                top.to_owned()
            }
        };
        see(
            (k / j).sqrt(),
            format!(
                "{} ({jname} = {j:e} kg·m² with a stiffness of {k:.4e} N·m/rad around it{referred})",
                blame((k / median).sqrt(), &k_top.1)
            ),
        );
        see(
            b / j,
            format!(
                "{} ({jname} = {j:e} kg·m² with a damping of {b:.4e} N·m·s/rad around it{referred}{})",
                blame(b / median, &b_top.1),
                if b_top.1 == "actuator.friction.coulomb" {
                    ", the Coulomb friction counted at its slope, the friction over its velocity scale"
                } else {
                    ""
                }
            ),
        );
    }
    if let Some(wc) = a.current_loop_bandwidth {
        see(
            wc,
            format!("actuator.current_loop_bandwidth = {wc:e} rad/s"),
        );
    }
    let (rate, field) = worst;
    if !rate.is_finite() || rate > MAX_RATE {
        return Err(SimError::Invalid {
            field: field.split(' ').next().unwrap_or("chain").to_owned(),
            reason: format!(
                "the {subject}'s fastest rate is {rate:.3e} rad/s, set by {field}: at most {MAX_RATE:e} rad/s (is a value off by orders of magnitude?)"
            ),
        });
    }
    Ok(())
}

/// Largest `|λ|max h` the rapier engine accepts: with applied spring torques rapier's
/// symplectic Euler is stable for `ωh < 2` and its frequency error is `(ωh)²/24` (1 % here).
pub const RAPIER_MAX_LAMBDA_H: f64 = 0.5;

/// Checks the rapier settings against the plant: `rate` is the fastest eigenvalue magnitude
/// of the linearised plant (rad/s), `dt` the sample period (s).
pub(crate) fn validate_rapier(
    plant: &crate::plant::Plant,
    dt: f64,
    rate: f64,
    s: &RapierSettings,
) -> Result<(), SimError> {
    if s.substeps == 0 {
        return Err(SimError::Invalid {
            field: "engine.rapier.substeps".into(),
            reason: "must be >= 1, got 0".into(),
        });
    }
    let mut fastest = rate;
    if let Some(c) = &s.contact {
        let f = |name: &str| format!("engine.rapier.contact.{name}");
        if plant.n == 0 {
            return Err(SimError::Invalid {
                field: "engine.rapier.contact".into(),
                reason: "the lever sits on the last mass, and the chain has none (n = 0)".into(),
            });
        }
        positive(|| f("lever_length"), c.lever_length)?;
        positive(|| f("lever_width"), c.lever_width)?;
        if c.lever_width >= c.lever_length {
            return Err(SimError::Invalid {
                field: f("lever_width"),
                reason: format!(
                    "must be below lever_length ({} m), got {} m",
                    c.lever_length, c.lever_width
                ),
            });
        }
        finite(|| f("angle"), c.angle)?;
        if c.angle.abs() >= std::f64::consts::PI {
            return Err(SimError::Invalid {
                field: f("angle"),
                reason: format!("must be in (-pi, pi), got {}", c.angle),
            });
        }
        positive(|| f("natural_frequency"), c.natural_frequency)?;
        non_negative(|| f("damping_ratio"), c.damping_ratio)?;
        non_negative(|| f("restitution"), c.restitution)?;
        if c.restitution > 1.0 {
            return Err(SimError::Invalid {
                field: f("restitution"),
                reason: format!("must be <= 1, got {}", c.restitution),
            });
        }
        fastest = fastest.max(std::f64::consts::TAU * c.natural_frequency);
    }
    let h = dt / f64::from(s.substeps);
    let lambda_h = fastest * h;
    if lambda_h > RAPIER_MAX_LAMBDA_H {
        return Err(SimError::UnresolvedMode {
            field: "engine.rapier.substeps".into(),
            frequency: fastest,
            lambda_h,
            step: h,
            step_needed: RAPIER_MAX_LAMBDA_H / fastest,
            substeps_needed: (fastest * dt / RAPIER_MAX_LAMBDA_H).ceil() as u64,
        });
    }
    Ok(())
}
