//! Integrators that advance the plant state over one control sample with the
//! inputs (current command, signal torques) held constant (zero-order hold).
//!
//! State layout, shared by every engine: with `N = n + 1` degrees of freedom
//! (index 0 is the motor), `x[0..N]` are the angles `θ_m, θ_1..θ_n` (rad),
//! `x[N..2N]` the velocities (rad/s), `x[2N]` the true motor current (A; only
//! integrated with a current loop, otherwise set to the command each sample).
//! With gears the engines integrate the chain referred to the motor side
//! ([`crate::Chain::referred`]): `x[i] = G_i θ_i`, and the signal torques they take are
//! `τ / G_i`; the simulator converts to and from physical units. Ground terms
//! ([`crate::Chain::ground`]) are part of the linear plant of every engine.
//!
//! - [`ExactEngine`]: linear plant only. `x_{k+1} = Φ x_k + Γ w_k` with
//!   `Φ = e^{A dt}`, `Γ = ∫_0^dt e^{As} ds B`, computed once from the matrix
//!   exponential of `[[A, B], [0, 0]] dt`. Exact up to rounding for any `dt`;
//!   cost `(2N)² + 2N·m` multiply-adds per sample (`m` = 1 + masses driven by
//!   a signal torque), so it is used for `n ≤` [`EXACT_MAX_MASSES`].
//! - [`SubsteppedEngine`]: classical RK4 with `s` substeps per sample, O(n)
//!   per substep (the tridiagonal chain is never assembled). `Auto` uses it for the
//!   nonlinear plants the exponential engine's Taylor path does not serve at one substep
//!   (below) and for chains longer than [`EXACT_MAX_MASSES`]. With
//!   [`Substeps::Auto`], `s = ⌈|λ|max dt / AUTO_LAMBDA_H⌉`, from the fastest
//!   eigenvalue `λ` of the plant linearised with every nonlinear term at its
//!   stiffest (Coulomb slope at zero speed, cogging slope, contact stops
//!   engaged, current-loop pole): RK4's local relative error is then below
//!   `(0.05)⁵/120 ≈ 3e-9` per substep. The actuator's ripple and cogging take one
//!   `sin_cos` per substep (on the first, the one the simulator took for the truth,
//!   [`SampleStart`]); the later stages turn it by the stage's small angle step
//!   (a Taylor polynomial, exact to rounding within 0.25 rad of base angle,
//!   `Harmonics::NEAR`). For chains of up to [`EXACT_MAX_MASSES`] masses it is built
//!   fixed-size (`SubsteppedEngine<N>`, every loop unrolled; the exponential engine and
//!   the truth likewise), with the any-size code's numbers bit for bit.
//!
//! - `ExponentialEngine` (module `exponential_engine`): the nonlinear plant (ripple,
//!   cogging, Coulomb friction, contact stops) with the exact linear part and the
//!   nonlinear torques as an input over each substep: fourth-order exponential
//!   Runge-Kutta, or, when the actuator is the only nonlinear channel and the substep is
//!   short enough for RK4's rule, the torque's degree-4 Taylor polynomial in time (fifth
//!   order, one evaluation per substep). `Auto` takes it for a chain of up to [`EXACT_MAX_MASSES`]
//!   masses when that Taylor path serves the whole sample (`|λ|max dt ≤`
//!   [`AUTO_LAMBDA_H`], where RK4 would take one substep): the paper's plant at 10 kHz,
//!   the unloaded actuator at 1 kHz (crate README, "Engines").
//!
//! - `RapierEngine` (module `rapier_engine`, crate feature `rapier`): the chain as
//!   rapier3d-f64 rigid disks, with an optional lever-and-obstacle contact. It keeps
//!   its own bodies, writes the state back after each sample, is re-synchronised by
//!   [`Engine::reset`], and reports the contact torque it generated
//!   ([`Engine::environment_torques`]) and the poses of its bodies ([`Engine::bodies`]).

use nalgebra::DMatrix;

use crate::error::SimError;
use crate::modal::spectral_radius;
use crate::params::Substeps;
pub use crate::plant::SampleStart;
use crate::plant::{Anchor, Plant};

/// Largest chain (masses) integrated by the exact engine under [`crate::EngineChoice::Auto`];
/// above it the O(n) substepped engine is cheaper (see the crate README's benchmark).
pub const EXACT_MAX_MASSES: usize = 12;
/// Target `|λ|max h` of the automatic substep choice.
pub const AUTO_LAMBDA_H: f64 = 0.05;
/// Largest `|λ|max h` accepted for [`Substeps::Fixed`]; RK4's per-step amplitude
/// error on an oscillation is then about `(λh)⁶/144 ≈ 1.1e-4`.
pub const MAX_LAMBDA_H: f64 = 0.5;
/// Cap on the automatic substep count per control sample.
pub const MAX_AUTO_SUBSTEPS: u64 = 10_000;

/// Which engine a simulator runs, as built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineKind {
    /// Exact ZOH discretisation of the linear plant.
    Exact,
    /// The exact linear part with the nonlinear terms as an input (ETDRK4 or the Taylor
    /// path), this many
    /// substeps per control sample (module `exponential_engine`).
    Exponential {
        /// Substeps per control sample.
        substeps: u32,
    },
    /// RK4 with this many substeps per control sample.
    Substepped {
        /// Substeps per control sample.
        substeps: u32,
    },
    /// rapier3d-f64 rigid bodies, this many rapier steps per control sample.
    Rapier {
        /// rapier steps per control sample.
        substeps: u32,
        /// How the springs are modelled.
        springs: crate::config::RapierSprings,
    },
}

/// What a body of the rapier engine's scene stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyRole {
    /// The actuator rotor (degree of freedom 0).
    Motor,
    /// Lumped mass `i`, 1-based.
    Mass(usize),
    /// The lever on the last disk (moves with it).
    Lever,
    /// The fixed obstacle.
    Obstacle,
}

/// The shape drawn for a body (the dynamics depend only on the inertias; sizes are visual,
/// except the lever's and the obstacle's, which are the colliders).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BodyShape {
    /// A cylinder (disk) along the body's local +z axis.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half of the length along z, m.
        half_height: f64,
    },
    /// A box centred on the body's pose.
    Cuboid {
        /// Half extents along the local x, y, z axes, m.
        half_extents: [f64; 3],
    },
}

/// The world pose of one body at the sample instant `t_k` (the common axis is world +z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// What the body is.
    pub role: BodyRole,
    /// Its shape, in its own frame.
    pub shape: BodyShape,
    /// Position of the shape's centre, m.
    pub translation: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// One contact point rapier solved in the last rapier step of the control interval
/// `[t_k, t_{k+1})` in which the lever touched the obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// The solver contact point (midpoint of the two surface points), world frame, m.
    pub point: [f64; 3],
    /// Unit normal of the force on the lever, world frame.
    pub normal: [f64; 3],
    /// Normal force on the lever in that rapier step (impulse / step), N (≥ 0).
    pub force: f64,
    /// Its torque about the axis (+z), N·m.
    pub torque: f64,
}

/// Advances the plant state over one control sample with the inputs held.
pub trait Engine: std::fmt::Debug + Send {
    /// What this engine is.
    fn kind(&self) -> EngineKind;
    /// Integrates `state` (layout in the module docs) from `t_k` to `t_{k+1}`
    /// with current command `command` (A) and signal torques `external`
    /// (N·m referred to the motor side, `τ / G_i`, one per degree of freedom,
    /// `external[0]` = motor = 0) held constant.
    /// `start` holds the actuator's nonlinear terms at `state`, already evaluated for the
    /// ground truth (engines that need them start from it instead of evaluating them
    /// again). Must not allocate.
    fn advance(&mut self, state: &mut [f64], command: f64, external: &[f64], start: &SampleStart);
    /// Re-synchronises any internal state with `state` (called on reset).
    fn reset(&mut self, state: &[f64]) {
        let _ = state;
    }
    /// True when the engine generates external torques of its own (contact with an
    /// environment it simulates); the simulator then advances before filling the truth,
    /// so that the sample carries the torque acting over `[t_k, t_{k+1})`.
    fn has_environment(&self) -> bool {
        false
    }
    /// Adds to `out` (N·m referred to the motor side, one per degree of freedom) the mean
    /// external torque the engine's environment applied over the last
    /// [`advance`](Self::advance). Default: none.
    fn environment_torques(&self, out: &mut [f64]) {
        let _ = out;
    }
    /// The poses of the engine's bodies at the start of the last advance (`t_k`); empty for
    /// engines without bodies.
    fn bodies(&self) -> &[BodyPose] {
        &[]
    }
    /// The contact points solved during the last advance; empty without contact.
    fn contacts(&self) -> &[ContactPoint] {
        &[]
    }
}

/// The dimension of the integrated state: `2N`, plus 1 with a current loop.
pub(crate) fn integrated_len(plant: &Plant) -> usize {
    2 * plant.dofs() + usize::from(plant.current_loop.is_some())
}

/// The state matrix `A` (d × d) and input matrix `B` (d × m) of a linear plant,
/// read off its own derivative function (so both engines share one model).
/// Input 0 is the current command; input `c ≥ 1` is a signal torque on dof `input_dofs[c-1]`.
pub(crate) fn linear_matrices(plant: &Plant, input_dofs: &[usize]) -> (DMatrix<f64>, DMatrix<f64>) {
    let d = integrated_len(plant);
    let len = plant.state_len();
    let nd = plant.dofs();
    let mut x = vec![0.0; len];
    let mut dx = vec![0.0; len];
    let mut ext = vec![0.0; nd];
    let mut a = DMatrix::zeros(d, d);
    for c in 0..d {
        x.fill(0.0);
        x[c] = 1.0;
        plant.derivative(&x, 0.0, &ext, &mut dx);
        for r in 0..d {
            a[(r, c)] = dx[r];
        }
    }
    let m = 1 + input_dofs.len();
    let mut b = DMatrix::zeros(d, m);
    x.fill(0.0);
    plant.derivative(&x, 1.0, &ext, &mut dx);
    for r in 0..d {
        b[(r, 0)] = dx[r];
    }
    for (c, &dof) in input_dofs.iter().enumerate() {
        ext.fill(0.0);
        ext[dof] = 1.0;
        plant.derivative(&x, 0.0, &ext, &mut dx);
        for r in 0..d {
            b[(r, c + 1)] = dx[r];
        }
    }
    (a, b)
}

/// Fastest eigenvalue magnitude `|λ|` (rad/s) of the plant linearised with its
/// nonlinear terms at their stiffest (see the module docs).
pub(crate) fn fastest_rate(plant: &Plant) -> f64 {
    let mut lin = plant.clone();
    let (k_cog, b_coul) = lin.nonlinear_slopes();
    lin.ripple.clear();
    lin.cogging.clear();
    lin.harmonics = crate::plant::Harmonics::default();
    lin.coulomb = 0.0;
    lin.viscous += b_coul;
    let contacts = std::mem::take(&mut lin.contacts);
    let (mut a, _) = linear_matrices(&lin, &[]);
    let nd = lin.dofs();
    a[(nd, 0)] -= k_cog * lin.inv_inertia[0];
    for c in &contacts {
        a[(nd + c.dof, c.dof)] -= c.stiffness * lin.inv_inertia[c.dof];
        a[(nd + c.dof, nd + c.dof)] -= c.damping * lin.inv_inertia[c.dof];
    }
    spectral_radius(a)
}

/// Substeps per control sample for an engine whose step is limited by `rate` (1/s),
/// aiming at `rate h = target` under [`Substeps::Auto`], or the error that refuses them.
pub(crate) fn choose_substeps(
    rate: f64,
    dt: f64,
    substeps: Substeps,
    target: f64,
) -> Result<u32, SimError> {
    let field = || "timing.substeps".to_owned();
    match substeps {
        Substeps::Auto => {
            let needed = ((rate * dt / target).ceil() as u64).max(1);
            if needed > MAX_AUTO_SUBSTEPS {
                return Err(SimError::TooManySubsteps {
                    field: field(),
                    frequency: rate,
                    step_needed: target / rate,
                    substeps_needed: needed,
                    cap: MAX_AUTO_SUBSTEPS,
                });
            }
            Ok(needed as u32)
        }
        Substeps::Fixed(s) => {
            let h = dt / f64::from(s);
            let lambda_h = rate * h;
            if lambda_h > MAX_LAMBDA_H {
                return Err(SimError::UnresolvedMode {
                    field: field(),
                    frequency: rate,
                    lambda_h,
                    step: h,
                    step_needed: MAX_LAMBDA_H / rate,
                    substeps_needed: (rate * dt / MAX_LAMBDA_H).ceil() as u64,
                });
            }
            Ok(s)
        }
    }
}

/// Exact zero-order-hold engine for the linear plant.
#[derive(Debug, Clone)]
pub struct ExactEngine {
    d: usize,
    /// `Φ`, d × d, column-major.
    phi: Vec<f64>,
    /// `Γ`, d × m, column-major.
    gamma: Vec<f64>,
    /// Degrees of freedom driven by inputs 1..m.
    input_dofs: Vec<usize>,
    w: Vec<f64>,
    next: Vec<f64>,
}

impl ExactEngine {
    /// Discretises the linear `plant` exactly at sample period `dt`; the signal
    /// torques act on `input_dofs` (other entries of `external` are ignored).
    pub(crate) fn new(plant: &Plant, dt: f64, input_dofs: Vec<usize>) -> Self {
        let (a, b) = linear_matrices(plant, &input_dofs);
        let d = a.nrows();
        let m = b.ncols();
        let mut aug = DMatrix::zeros(d + m, d + m);
        aug.view_mut((0, 0), (d, d)).copy_from(&(a * dt));
        aug.view_mut((0, d), (d, m)).copy_from(&(b * dt));
        let e = crate::expm::expm(&aug);
        // Column-major, as `advance` reads them.
        let phi = (0..d * d).map(|i| e[(i % d, i / d)]).collect();
        let gamma = (0..d * m).map(|i| e[(i % d, d + i / d)]).collect();
        Self {
            d,
            phi,
            gamma,
            input_dofs,
            w: vec![0.0; m],
            next: vec![0.0; d],
        }
    }

    /// The state-transition matrix `Φ = e^{A dt}` (column-major, d × d).
    pub fn transition(&self) -> &[f64] {
        &self.phi
    }
}

impl Engine for ExactEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Exact
    }

    #[inline]
    fn advance(&mut self, state: &mut [f64], command: f64, external: &[f64], _: &SampleStart) {
        self.w[0] = command;
        for (c, &dof) in self.input_dofs.iter().enumerate() {
            self.w[c + 1] = external[dof];
        }
        // Column-major axpy form: independent rows vectorise (no serial dependency chain).
        let d = self.d;
        self.next.fill(0.0);
        for (c, &xc) in state[..d].iter().enumerate() {
            let col = &self.phi[c * d..(c + 1) * d];
            for (o, p) in self.next.iter_mut().zip(col) {
                *o += p * xc;
            }
        }
        for (c, &wc) in self.w.iter().enumerate() {
            let col = &self.gamma[c * d..(c + 1) * d];
            for (o, g) in self.next.iter_mut().zip(col) {
                *o += g * wc;
            }
        }
        state[..self.d].copy_from_slice(&self.next);
    }
}

/// Classical RK4 with a fixed number of substeps per control sample; O(n) per substep.
///
/// `N` is the plant's degrees of freedom when fixed at compile time (`substepped` builds
/// one for every chain up to [`EXACT_MAX_MASSES`] masses: its loops are then unrolled), 0
/// for any chain. Both give the same numbers.
#[derive(Debug, Clone)]
pub struct SubsteppedEngine<const N: usize = 0> {
    plant: Plant,
    substeps: u32,
    h: f64,
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

/// The RK4 engine for `plant`, `substeps` per sample period `dt`: fixed-size for chains
/// of up to [`EXACT_MAX_MASSES`] masses (see [`SubsteppedEngine`]).
pub(crate) fn substepped(plant: Plant, dt: f64, substeps: u32) -> Box<dyn Engine> {
    macro_rules! sized {
        ($($n:literal)*) => {
            match plant.dofs() {
                $($n => Box::new(SubsteppedEngine::<$n>::new(plant, dt, substeps)),)*
                _ => Box::new(SubsteppedEngine::<0>::new(plant, dt, substeps)),
            }
        };
    }
    const _: () = assert!(
        EXACT_MAX_MASSES + 1 == 13,
        "one arm per chain up to the cap"
    );
    sized!(1 2 3 4 5 6 7 8 9 10 11 12 13)
}

impl<const N: usize> SubsteppedEngine<N> {
    pub(crate) fn new(plant: Plant, dt: f64, substeps: u32) -> Self {
        assert!(
            N == 0 || N == plant.dofs(),
            "engine built for another chain"
        );
        let len = plant.state_len();
        Self {
            plant,
            substeps,
            h: dt / f64::from(substeps),
            k1: vec![0.0; len],
            k2: vec![0.0; len],
            k3: vec![0.0; len],
            k4: vec![0.0; len],
            tmp: vec![0.0; len],
        }
    }
}

impl<const N: usize> Engine for SubsteppedEngine<N> {
    fn kind(&self) -> EngineKind {
        EngineKind::Substepped {
            substeps: self.substeps,
        }
    }

    fn advance(&mut self, x: &mut [f64], u: f64, ext: &[f64], start: &SampleStart) {
        let h = self.h;
        let p = &self.plant;
        let nd = if N == 0 { p.dofs() } else { N };
        let len = 2 * nd + 1;
        let x = &mut x[..len];
        let (k1, k2, k3, k4) = (
            &mut self.k1[..len],
            &mut self.k2[..len],
            &mut self.k3[..len],
            &mut self.k4[..len],
        );
        let tmp = &mut self.tmp[..len];
        // The harmonics at a stage: a small turn of the substep's anchor by the stage's
        // angle step (passed apart from the angle, module `plant`: `Harmonics::eval_near`).
        #[inline(always)]
        fn stage(p: &Plant, anchor: &Anchor, theta: f64, delta: f64, omega: f64) -> [f64; 3] {
            p.actuator_terms(p.harmonics.eval_near(theta, (anchor, delta)), omega)
        }
        for step in 0..self.substeps {
            // k₁ at the sample's start comes with the truth's evaluation of the same state.
            let SampleStart { anchor, terms, .. } =
                if step == 0 { *start } else { p.sample_start(x) };
            p.derivative_sized::<N>(x, u, ext, terms, k1);
            for ((t, xi), k) in tmp.iter_mut().zip(x.iter()).zip(k1.iter()) {
                *t = xi + 0.5 * h * k;
            }
            let terms = stage(p, &anchor, tmp[0], 0.5 * h * k1[0], tmp[nd]);
            p.derivative_sized::<N>(tmp, u, ext, terms, k2);
            for ((t, xi), k) in tmp.iter_mut().zip(x.iter()).zip(k2.iter()) {
                *t = xi + 0.5 * h * k;
            }
            let terms = stage(p, &anchor, tmp[0], 0.5 * h * k2[0], tmp[nd]);
            p.derivative_sized::<N>(tmp, u, ext, terms, k3);
            for ((t, xi), k) in tmp.iter_mut().zip(x.iter()).zip(k3.iter()) {
                *t = xi + h * k;
            }
            let terms = stage(p, &anchor, tmp[0], h * k3[0], tmp[nd]);
            p.derivative_sized::<N>(tmp, u, ext, terms, k4);
            for ((((xi, a), b), c), d) in x
                .iter_mut()
                .zip(k1.iter())
                .zip(k2.iter())
                .zip(k3.iter())
                .zip(k4.iter())
            {
                *xi += h / 6.0 * (a + 2.0 * (b + c) + d);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;
    use crate::params::{Chain, Harmonic};
    use crate::signal::Signal;

    /// RK4 with every stage's harmonics by their own `sin_cos` and `tanh` (`Plant::derivative`).
    fn reference_rk4(p: &Plant, x: &mut [f64], u: f64, ext: &[f64], h: f64, substeps: u32) {
        let len = x.len();
        let (mut k1, mut k2, mut k3, mut k4, mut t) = (
            vec![0.0; len],
            vec![0.0; len],
            vec![0.0; len],
            vec![0.0; len],
            vec![0.0; len],
        );
        for _ in 0..substeps {
            p.derivative(x, u, ext, &mut k1);
            (0..len).for_each(|j| t[j] = x[j] + 0.5 * h * k1[j]);
            p.derivative(&t, u, ext, &mut k2);
            (0..len).for_each(|j| t[j] = x[j] + 0.5 * h * k2[j]);
            p.derivative(&t, u, ext, &mut k3);
            (0..len).for_each(|j| t[j] = x[j] + h * k3[j]);
            p.derivative(&t, u, ext, &mut k4);
            (0..len).for_each(|j| x[j] += h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]));
        }
    }

    /// The fixed-size RK4 engines (one per chain up to `EXACT_MAX_MASSES` masses) give the
    /// any-size engine's numbers bit for bit: chains of 0 to 12 masses with a nonlinear
    /// actuator, a current loop, ground springs and a contact stop, a signal torque on the
    /// tip, one and three substeps.
    #[test]
    fn fixed_size_rk4_is_the_any_size_engine() {
        use crate::config::{ContactStop, ExternalTorque};
        use crate::params::Ground;
        for n in 0..=EXACT_MAX_MASSES {
            let inertias: Vec<f64> = (0..n).map(|i| 4e-4 * (1.0 + 0.3 * i as f64)).collect();
            let mut chain = Chain::uniform(inertias, 1.5, 1e-3);
            let h = |order, cos, sin| Harmonic { order, cos, sin };
            for variant in 0..2 {
                if variant == 1 && n > 0 {
                    chain.ground = vec![
                        Ground {
                            stiffness: 0.2,
                            damping: 1e-4
                        };
                        n
                    ];
                }
                let mut c = SimConfig::new(chain.clone(), Signal::Constant(0.0));
                c.actuator.ripple = vec![h(6, 0.02, -0.012)];
                c.actuator.cogging = vec![h(24, 2e-3, 1e-3)];
                c.actuator.friction.coulomb = 1e-3;
                c.actuator.friction.coulomb_velocity_scale = 0.1;
                if variant == 1 {
                    c.actuator.current_loop_bandwidth = Some(2000.0);
                    if n > 0 {
                        c.external = vec![ExternalTorque::ContactStop(ContactStop {
                            angle: 0.05,
                            ..ContactStop::default()
                        })];
                    }
                }
                let p = Plant::new(&c);
                let nd = p.dofs();
                let mut ext = vec![0.0; nd];
                for substeps in [1, 3] {
                    let mut fixed = substepped(p.clone(), 1e-4, substeps);
                    let mut any = SubsteppedEngine::<0>::new(p.clone(), 1e-4, substeps);
                    let mut x = vec![0.0; p.state_len()];
                    x[nd] = 3.0;
                    let mut y = x.clone();
                    for k in 0..2000 {
                        let u = 0.8 * (k as f64 * 3e-3).sin();
                        ext[nd - 1] = if nd > 1 {
                            0.01 * (k as f64 * 1e-3).cos()
                        } else {
                            0.0
                        };
                        let (sx, sy) = (p.sample_start(&x), p.sample_start(&y));
                        fixed.advance(&mut x, u, &ext, &sx);
                        any.advance(&mut y, u, &ext, &sy);
                    }
                    assert!(x.iter().all(|v| v.is_finite()));
                    assert_eq!(x, y, "n = {n}, variant {variant}, {substeps} substeps");
                }
            }
        }
    }

    /// The engine's shortcuts (the first stage from the truth's `SampleStart`, the later
    /// stages' harmonics by a turn of the anchor, `tanh` by `exp`) give RK4's answer: a
    /// spinning rotor with ripple, cogging and Coulomb friction, through zero speed, on one
    /// and on three substeps per sample, stays within rounding of RK4 evaluated afresh.
    #[test]
    fn rk4_with_anchored_stages_is_rk4() {
        let mut c = SimConfig::new(Chain::paper_table1(8.433e-4), Signal::Constant(0.0));
        let h = |order, cos, sin| Harmonic { order, cos, sin };
        c.actuator.ripple = vec![h(6, 0.02, -0.012), h(12, 0.006, 0.004)];
        c.actuator.cogging = vec![h(24, 2e-3, 1e-3)];
        c.actuator.friction.coulomb = 1e-3;
        c.actuator.friction.coulomb_velocity_scale = 0.1;
        let p = Plant::new(&c);
        let (dt, nd) = (1e-4, p.dofs());
        for substeps in [1, 3] {
            let mut engine = substepped(p.clone(), dt, substeps);
            let mut x = vec![0.0; p.state_len()];
            x[nd] = 40.0; // rad/s: the base angle turns ~0.1 rad per stage
            let mut reference = x.clone();
            let ext = vec![0.0; nd];
            let (mut worst, mut crossed) = (0.0f64, false);
            for k in 0..20_000 {
                // A current that brakes the rotor through zero speed and back.
                let u = -0.8 * (2.0 * std::f64::consts::PI * k as f64 / 20_000.0).cos();
                let start = p.sample_start(&x);
                engine.advance(&mut x, u, &ext, &start);
                reference_rk4(
                    &p,
                    &mut reference,
                    u,
                    &ext,
                    dt / f64::from(substeps),
                    substeps,
                );
                crossed |= x[nd].abs() < 0.5;
                for (a, b) in x.iter().zip(&reference) {
                    worst = worst.max((a - b).abs() / (1.0 + b.abs()));
                }
            }
            assert!(crossed, "the run must cross the Coulomb band");
            // Measured 4.4e-13 (1 substep) and 4.5e-13 (3); a stage that took the wrong
            // step's angle is off by 4e-5.
            assert!(
                worst < 9e-13,
                "{substeps} substeps: worst relative difference {worst:e}"
            );
        }
    }
}
