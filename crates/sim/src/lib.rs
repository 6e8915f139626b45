//! flexsense-sim: the plant simulator, the ground truth every estimate in
//! flexsense is judged against.
//!
//! # What it does
//!
//! It simulates a motor (rotor inertia `J_m`) driving a chain of `n` lumped
//! inertias joined by torsional springs and dampers, and yields one
//! [`Sample`] per control period: what a drive measures (current, encoder
//! angle, velocity, through [`sensors`]) and the full ground truth (every
//! angle, velocity and acceleration, every link torque, the reflected torque,
//! the external torque on each mass, the motor torque and each part of the
//! actuator disturbance).
//!
//! # Primer: the plant (Ohnishi's sign convention, docs/DESIGN.md §2)
//!
//! ```text
//! link torque   τ_i = k_i (θ_{i-1} - θ_i) + B_i (θ̇_{i-1} - θ̇_i)      θ_0 ≡ θ_m, τ_ref = τ_1
//! motor         J_m θ̈_m = τ_m(i, θ_m) - τ_f(θ̇_m) - τ_1
//! mass i        J_i θ̈_i = τ_i - τ_{i+1} + τ_ext,i                    τ_{n+1} = 0
//! motor torque  τ_m = k_t i (1 + Σ_h a_h cos hθ_e + b_h sin hθ_e) + Σ_h c_h cos hθ_m + d_h sin hθ_m,  θ_e = p θ_m
//! friction      τ_f = B_m θ̇ + τ_c tanh(θ̇/ω_s)
//! current loop  di/dt = ω_c (u - i)     (optional; otherwise i = u)
//! disturbance   τ_dis = k_to i - J_mo θ̈_m = τ_ref + τ_par           (paper's d = -τ_dis)
//! ```
//!
//! **Drivetrain as built** ([`Chain::gear_ratios`], [`Chain::ground`],
//! [`params::ActuatorInput`]). With an ideal gear of ratio `r_l` on link `l` (between mass
//! `l-1` and the spring; `r > 1` a reduction) and a ground spring-damper `k_g, c_g` on each
//! mass, in each body's own physical units:
//!
//! ```text
//! link torque   τ_l = k_l (θ_{l-1}/r_l - θ_l) + B_l (θ̇_{l-1}/r_l - θ̇_l)    τ_ref = τ_1 / r_1
//! motor         J_m θ̈_m = τ_m - τ_f - τ_1 / r_1
//! mass i        J_i θ̈_i = τ_i - τ_{i+1} / r_{i+1} + τ_ext,i + τ_g,i          τ_g,i = -(k_g θ_i + c_g θ̇_i)
//! ```
//!
//! (so eq. 2, `Σ J_i θ̈_i = τ_ref + Σ τ_ext,i`, holds only ungeared and ungrounded). Inside, the
//! simulator integrates the chain referred to the motor ([`Chain::referred`]): cumulative ratio
//! `G_0 = 1`, `G_i = Π_{l≤i} r_l` ([`Chain::cumulative_ratios`]), `θ'_i = G_i θ_i`,
//! `J'_i = J_i / G_i²`, `k'_l = k_l / G_l²`, `B'_l = B_l / G_l²`, ground `k_g / G_i²`,
//! `c_g / G_i²`, a signal torque `τ / G_i`, a contact stop at `G_i θ_stop` with `k / G_i²`,
//! `c / G_i²`. Everything it takes and reports is physical: [`InitialState`] angles and
//! velocities, every [`Truth`] angle, velocity and acceleration (the mass's own), link torque
//! (`G_l τ'_l`, the torque in the physical spring), external and ground torque (on the mass),
//! the encoder on a mass and the extra sensors. [`Simulator::modes`] are those of the referred
//! chain (physical frequencies). Without gears and ground every number is bit-identical to the
//! plain chain. With [`params::ActuatorInput::Torque`] the input is the motor torque command
//! (N·m): `k_t = 1` and every "current" (command, truth, reading) is a torque in N·m.
//!
//! Timing (see [`sample`]): sample `k` is the state at `t_k = k·dt`; the
//! command `u_k` and the signal torques are held (ZOH) over `[t_k, t_{k+1})`;
//! accelerations and torques at `t_k` are those acting just after `t_k`
//! (with `u_k` applied), so the equations above hold exactly on each sample.
//!
//! # Sensors ([`sensors`])
//!
//! The drive's own sensors ([`Sensors`]) give [`Measured`]: the current reading and one
//! encoder, on the motor by default or on any body ([`Sensors::encoder_dof`]: 0 = motor,
//! `i` = mass `i`), with its velocity. Extra sensors ([`SimConfig::extra_sensors`],
//! [`ExtraSensor`]: encoders on any body, torque transducers on any link) give one reading
//! each per sample in [`Sample::extra`] and [`record::MeasuredRecord::extra`]
//! (`[sensor][sample]`), each with its own noise stream (`Sensors::seed`, stream
//! `100 + index`), so adding one leaves every other reading bit-identical.
//!
//! # Engines ([`engine`])
//!
//! - **Exact** (linear plant: [`params::Actuator::is_linear`] and no contact
//!   stop): the state is advanced by the exact ZOH discretisation
//!   `x_{k+1} = Φ x_k + Γ w_k` (matrix exponential computed once). Exact up
//!   to rounding at any sample period.
//! - **Exponential** ([`EngineChoice::Exponential`]): the linear chain propagated exactly
//!   and the nonlinear torques (ripple, cogging, Coulomb friction, stops) treated as an
//!   input over each substep ([`exponential_engine`]): fourth-order exponential
//!   Runge-Kutta, or, where the actuator is the one nonlinear channel and the substep
//!   short enough, the torque's degree-4 Taylor polynomial in time (fifth order, one
//!   evaluation per substep). Substeps adapt per sample to the ripple's phase advance and
//!   to the Coulomb term near zero speed. Within 1e-8 rad of fine RK4 on the shipped
//!   scenarios' non-chaotic phases but two (1.5e-8). `Auto` takes it where the Taylor path
//!   serves the whole sample period: the paper plant at 10 kHz (0.86× RK4's cost), the
//!   unloaded actuator at 1 kHz.
//! - **Substepped**: RK4 with substeps chosen from the fastest eigenvalue of
//!   the plant linearised at its stiffest, O(n) per substep (the tridiagonal
//!   chain is never assembled). Used for the other nonlinear plants (contact stop,
//!   current loop, coarser sample periods) and for chains longer than
//!   [`engine::EXACT_MAX_MASSES`] masses.
//!
//! [`EngineChoice::Auto`] picks between them; they hold the inputs the same
//! way, and exact and RK4 agree to 1e-10 rad on Table I's chain.
//!
//! - **Rapier** ([`EngineChoice::Rapier`], crate feature `rapier`, on by default): the
//!   chain as rapier3d-f64 rigid disks, spring torques applied per rapier step (or rapier
//!   joint motors), and optionally a lever on the last disk striking a fixed compliant
//!   obstacle ([`RapierContact`]), whose reported contact impulses give the truth external
//!   torque. Never chosen by `Auto`. It refuses gear ratios other than 1
//!   (`chain.gear_ratios`) and ground terms (`chain.ground`); torque input, contact stops,
//!   a current loop, the encoder on any body and the extra sensors work as elsewhere. [`Simulator::bodies`] and [`Simulator::contacts`]
//!   give its poses and contact points for a 3D view.
//!
//! # Example
//!
//! ```
//! use flexsense_sim::{Chain, Signal, SimConfig, Simulator};
//!
//! let mut config = SimConfig::new(Chain::paper_table1(8.433e-4), Signal::Constant(0.1));
//! config.timing.sample_period = 1e-3;
//! let mut sim = Simulator::new(config)?;
//! let first = sim.modes().flexible[0].natural_frequency; // ≈ 51.79 rad/s
//! assert!((first - 51.79).abs() < 0.01);
//! let record = sim.run(1000); // 1 s
//! // Paper eq. 2 on the truth: Σ J_i θ̈_i = τ_ref + Σ τ_ext,i
//! let k = 500;
//! let sum: f64 = (0..3).map(|i| sim.config().chain.inertias[i] * record.truth.accelerations[i][k]).sum();
//! assert!((sum - record.truth.reflected_torque[k]).abs() < 1e-12);
//! # Ok::<(), flexsense_sim::SimError>(())
//! ```
//!
//! # What it does NOT do
//!
//! - No electrical dynamics beyond the optional first-order current loop (no
//!   voltage limits, back-EMF, PWM); no current saturation.
//! - No 3-D geometry or contact detection in the exact and RK4 engines: their only
//!   contact is the penalty [`ContactStop`] on one rotation angle. The rapier engine
//!   has one lever and one obstacle, nothing more general.
//! - No backlash, stiction (friction is smooth), or nonlinear springs. Gears are ideal:
//!   no gear inertia, losses or compliance of their own (put those in the masses and links).
//! - It never parses files (except CSV samples in [`signal`]); scenario
//!   files are the runner's job.
//!
//! # Limitations
//!
//! - The automatic substep count ignores the ripple's position slope (it
//!   scales with the unknown current, `k_t |i| p Σ h |(a_h, b_h)|`, small next
//!   to any realistic chain stiffness); cogging, Coulomb and contact slopes
//!   are included at their worst.
//! - A stiff smooth-Coulomb term (small `ω_s`) makes a fast real pole
//!   `τ_c / (ω_s J_m)`, which can require many substeps.
//! - Contact impacts are kinks in the dynamics; RK4 is only first-order
//!   accurate across the instant of impact (the substep count bounds it).
//! - `Simulator::new` does two dense eigenvalue problems (O(n³)): about 1 s
//!   for `n = 300`.

pub mod config;
pub mod engine;
pub mod error;
mod expm;
pub mod exponential_engine;
pub mod modal;
pub mod params;
mod plant;
#[cfg(feature = "rapier")]
mod rapier_engine;
pub mod record;
pub mod sample;
pub mod sensors;
pub mod signal;
pub mod simulator;

pub use config::{
    ContactStop, EngineChoice, ExternalTorque, InitialState, MAX_MASSES, MAX_RATE, RapierContact,
    RapierSettings, RapierSprings, SimConfig, StopSide, rate_bound, rate_bound_of,
};
pub use engine::{BodyPose, BodyRole, BodyShape, ContactPoint, Engine, EngineKind};
pub use error::SimError;
pub use modal::{Mode, Modes, modal_analysis};
pub use params::*;
pub use record::Record;
pub use sample::{ActuatorTruth, Measured, Sample, Truth};
pub use signal::Signal;
pub use simulator::Simulator;
