//! The rapier3d-f64 engine: the actuator rotor and every lumped mass as a rigid
//! disk on the common world +z axis, integrated by rapier's `PhysicsPipeline`,
//! with an optional lever on the last disk striking a fixed compliant obstacle
//! (a rapier contact).
//!
//! # Model
//!
//! - **Bodies.** Degree of freedom `j` is a dynamic body at `z = j·SPACING` with the
//!   exact rotational inertia `J_j` about z (principal inertia `(J/2, J/2, J)`, mass 1 kg),
//!   `allow_fast_rotation(true)`, `can_sleep(false)`, gyroscopic forces off, no damping,
//!   zero gravity. The disks carry no colliders (they never touch each other).
//! - **Axis.** With [`RapierSprings::AppliedTorques`] every body has its translations and
//!   its x/y rotations locked (`LockedAxes`): each is a revolute joint to the ground with no
//!   constraint error. With [`RapierSprings::JointMotors`] the motor disk is a revolute impulse
//!   joint to a fixed ground body and disk `i` a revolute impulse joint to disk `i-1`.
//! - **Springs and dampers.** [`RapierSprings::AppliedTorques`] (default): at the start of each
//!   rapier step the link torques `k_i Δθ + B_i Δω` are computed from the bodies' unwrapped
//!   angles and velocities and applied with `add_torque` (after `reset_torques`); rapier then
//!   integrates semi-implicit (symplectic) Euler: no numerical damping, frequency error about
//!   `(ωh)²/24`, stable for `ωh < 2`. [`RapierSprings::JointMotors`]: each link is a
//!   `MotorModel::ForceBased` position motor (`motor_position(0, k, B)`) solved implicitly
//!   by rapier, which damps every mode numerically by about `ωh/2`. The README has both
//!   measured on Table I's chain.
//! - **Actuator and signals.** The motor torque (mean, ripple, cogging), the friction, a
//!   contact stop of the configuration ([`crate::ContactStop`], a penalty) and the held
//!   signal torques are evaluated by the shared plant model at the start of every rapier
//!   step from the current state, with the command `u_k` held over the sample; a current
//!   loop is integrated exactly per step (`i ← u + (i - u) e^{-ω_c h}`).
//! - **Contact** ([`RapierContact`]): a lever box on the last disk, a fixed obstacle box,
//!   friction 0, the configured restitution, `contact_softness` and
//!   `static_contact_softness` set to the configured natural frequency and damping ratio.
//!   After every rapier step the torque about the axis of the contact impulses is summed
//!   over the solver contacts rapier reports (narrow phase, solver manifolds: point
//!   `p` = midpoint of the two surface points, force on the lever `-n·λ` if the lever is
//!   collider 1, `+n·λ` otherwise, torque `((p - axis) × f)_z`); the mean over the sample
//!   (`Σ λ-torques / dt`) is the truth external torque on the last mass for `[t_k, t_{k+1})`.
//!
//! Not modelled (refused by [`crate::Simulator::new`], naming the field): gear ratios other
//! than 1 (`chain.gear_ratios`) and ground springs or dampers (`chain.ground`).
//!
//! Angles are read as `2 atan2(q_z, q_w)` of each body's rotation and unwrapped step by
//! step (a body must turn less than π per rapier step).

use rapier3d_f64::prelude as rp;
use rp::{Vector, nalgebra as _};

use crate::config::{RapierContact, RapierSettings, RapierSprings, StopSide};
use crate::engine::{BodyPose, BodyRole, BodyShape, ContactPoint, Engine, EngineKind, SampleStart};
use crate::plant::Plant;

/// Distance between consecutive disks along the axis, m (visual only).
pub const SPACING: f64 = 0.05;
/// Radius drawn for the disks, m (visual only).
pub const DISK_RADIUS: f64 = 0.04;
/// Half thickness drawn for the disks, m (visual only).
pub const DISK_HALF_HEIGHT: f64 = 0.005;
/// Inner end of the lever as a fraction of its length.
pub const LEVER_HUB: f64 = 0.2;
/// The obstacle covers the lever from this fraction of its length outwards.
pub const OBSTACLE_START: f64 = 0.75;

/// The rapier engine (see the module docs).
pub(crate) struct RapierEngine {
    /// The full plant (springs included): what the sampled truth is computed from.
    plant: Plant,
    /// The plant whose torques are applied each step: `plant` with applied torques,
    /// `plant` without its links with joint motors.
    applied: Plant,
    settings: RapierSettings,
    h: f64,
    dt: f64,
    world: rp::PhysicsWorld,
    handles: Vec<rp::RigidBodyHandle>,
    lever: Option<rp::ColliderHandle>,
    obstacle: Option<rp::ColliderHandle>,
    /// Engine state (layout of the engine module), unwrapped angles.
    x: Vec<f64>,
    dx: Vec<f64>,
    /// Last wrapped angle read from each body, rad.
    raw: Vec<f64>,
    /// Mean contact torque on the last mass over the last advance, N·m.
    contact_torque: f64,
    bodies: Vec<BodyPose>,
    contacts: Vec<ContactPoint>,
    /// Current-loop decay per step `e^{-ω_c h}`.
    decay: Option<f64>,
}

impl std::fmt::Debug for RapierEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierEngine")
            .field("settings", &self.settings)
            .field("h", &self.h)
            .field("bodies", &self.handles.len())
            .finish_non_exhaustive()
    }
}

/// Wraps an angle difference to `(-π, π]`.
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut r = a.rem_euclid(TAU);
    if r > PI {
        r -= TAU;
    }
    r
}

/// Rotation angle about +z of a body rotation (wrapped).
fn angle_z(q: &rp::Rotation) -> f64 {
    2.0 * q.z.atan2(q.w)
}

fn pose_of(role: BodyRole, shape: BodyShape, p: &rp::Pose) -> BodyPose {
    BodyPose {
        role,
        shape,
        translation: [p.translation.x, p.translation.y, p.translation.z],
        rotation: [p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w],
    }
}

/// Geometry of the lever and the obstacle: (lever half extents, lever centre in the
/// last disk's frame, obstacle half extents, obstacle centre in the frame rotated by the
/// contact angle).
fn contact_geometry(c: &RapierContact) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
    let l = c.lever_length;
    let w = c.lever_width;
    let s = match c.side {
        StopSide::Positive => 1.0,
        StopSide::Negative => -1.0,
    };
    let lever_half = [0.5 * (1.0 - LEVER_HUB) * l, 0.5 * w, 0.5 * w];
    let lever_centre = [0.5 * (1.0 + LEVER_HUB) * l, 0.0, 0.0];
    let obstacle_half = [0.5 * (1.0 - OBSTACLE_START) * l, 0.5 * w, 0.5 * w];
    let obstacle_centre = [0.5 * (1.0 + OBSTACLE_START) * l, s * w, 0.0];
    (lever_half, lever_centre, obstacle_half, obstacle_centre)
}

impl RapierEngine {
    /// Builds the engine for `plant` at sample period `dt` (validated by the caller).
    pub(crate) fn new(plant: Plant, dt: f64, settings: RapierSettings) -> Self {
        let mut applied = plant.clone();
        if settings.springs == RapierSprings::JointMotors {
            applied.stiffness.fill(0.0);
            applied.damping.fill(0.0);
        }
        let h = dt / f64::from(settings.substeps);
        let nd = plant.dofs();
        let len = plant.state_len();
        let decay = plant.current_loop.map(|wc| (-wc * h).exp());
        let mut e = Self {
            plant,
            applied,
            settings,
            h,
            dt,
            world: rp::PhysicsWorld::new(),
            handles: Vec::with_capacity(nd),
            lever: None,
            obstacle: None,
            x: vec![0.0; len],
            dx: vec![0.0; len],
            raw: vec![0.0; nd],
            contact_torque: 0.0,
            bodies: Vec::with_capacity(nd + 2),
            contacts: Vec::with_capacity(16),
            decay,
        };
        let zero = vec![0.0; len];
        e.build(&zero);
        e
    }

    /// (Re)builds the rapier world with the bodies at `state`.
    fn build(&mut self, state: &[f64]) {
        let nd = self.plant.dofs();
        let mut world = rp::PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        let p = &mut world.integration_parameters;
        p.dt = self.h;
        p.num_solver_iterations = 1;
        p.max_ccd_substeps = 0;
        if let Some(c) = &self.settings.contact {
            let soft = rp::SpringCoefficients::new(c.natural_frequency, c.damping_ratio);
            p.contact_softness = soft;
            p.static_contact_softness = soft;
        }
        let joints = self.settings.springs == RapierSprings::JointMotors;
        self.handles.clear();
        for j in 0..nd {
            let inertia = self.plant.inertia[j];
            let mut b = rp::RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, j as f64 * SPACING))
                .rotation(Vector::Z * state[j])
                .angvel(Vector::Z * state[nd + j])
                .additional_mass_properties(rp::MassProperties::new(
                    Vector::ZERO,
                    1.0,
                    Vector::new(0.5 * inertia, 0.5 * inertia, inertia),
                ))
                .allow_fast_rotation(true)
                .can_sleep(false)
                .gyroscopic_forces_enabled(false);
            if !joints {
                b = b.locked_axes(
                    rp::LockedAxes::TRANSLATION_LOCKED
                        | rp::LockedAxes::ROTATION_LOCKED_X
                        | rp::LockedAxes::ROTATION_LOCKED_Y,
                );
            }
            self.handles.push(world.insert_body(b));
            self.raw[j] = wrap(state[j]);
        }
        if joints {
            let half = Vector::new(0.0, 0.0, 0.5 * SPACING);
            let ground = world.insert_body(
                rp::RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -SPACING)),
            );
            let axle = rp::RevoluteJointBuilder::new(Vector::Z)
                .local_anchor1(half)
                .local_anchor2(-half);
            world.insert_impulse_joint(ground, self.handles[0], axle);
            for l in 0..self.plant.n {
                let joint = rp::RevoluteJointBuilder::new(Vector::Z)
                    .local_anchor1(half)
                    .local_anchor2(-half)
                    .motor_model(rp::MotorModel::ForceBased)
                    .motor_position(0.0, self.plant.stiffness[l], self.plant.damping[l]);
                world.insert_impulse_joint(self.handles[l], self.handles[l + 1], joint);
            }
        }
        self.lever = None;
        self.obstacle = None;
        if let Some(c) = &self.settings.contact {
            let (lh, lc, oh, oc) = contact_geometry(c);
            let lever = rp::ColliderBuilder::cuboid(lh[0], lh[1], lh[2])
                .translation(Vector::new(lc[0], lc[1], lc[2]))
                .density(0.0)
                .friction(0.0)
                .restitution(c.restitution)
                .build();
            let last = *self.handles.last().expect("contact needs a mass");
            self.lever = Some(world.insert_collider(lever, Some(last)));
            let (s, co) = c.angle.sin_cos();
            let z = (nd - 1) as f64 * SPACING;
            let centre = Vector::new(co * oc[0] - s * oc[1], s * oc[0] + co * oc[1], z);
            let obstacle = rp::ColliderBuilder::cuboid(oh[0], oh[1], oh[2])
                .translation(centre)
                .rotation(Vector::Z * c.angle)
                .friction(0.0)
                .restitution(c.restitution)
                .build();
            self.obstacle = Some(world.insert_collider(obstacle, None));
        }
        self.world = world;
        self.x.copy_from_slice(state);
        self.contact_torque = 0.0;
        self.contacts.clear();
        self.snapshot();
    }

    /// Records the poses of every body (at the current instant).
    fn snapshot(&mut self) {
        self.bodies.clear();
        let disk = BodyShape::Cylinder {
            radius: DISK_RADIUS,
            half_height: DISK_HALF_HEIGHT,
        };
        for (j, h) in self.handles.iter().enumerate() {
            let role = if j == 0 {
                BodyRole::Motor
            } else {
                BodyRole::Mass(j)
            };
            self.bodies
                .push(pose_of(role, disk, self.world.bodies[*h].position()));
        }
        for (role, handle) in [
            (BodyRole::Lever, self.lever),
            (BodyRole::Obstacle, self.obstacle),
        ] {
            if let Some(h) = handle {
                let c = &self.world.colliders[h];
                let he = c.shape().as_cuboid().map_or([0.0; 3], |b| {
                    [b.half_extents.x, b.half_extents.y, b.half_extents.z]
                });
                let shape = BodyShape::Cuboid { half_extents: he };
                self.bodies.push(pose_of(role, shape, c.position()));
            }
        }
    }

    /// The torque impulse about the axis on the last disk of the contact impulses of the
    /// last rapier step, N·m·s; records that step's contact points if it had any.
    fn read_contacts(&mut self) -> f64 {
        let (Some(lever), Some(obstacle)) = (self.lever, self.obstacle) else {
            return 0.0;
        };
        let Some(pair) = self.world.narrow_phase.contact_pair(lever, obstacle) else {
            return 0.0;
        };
        let rp::PairContacts::Rigid(rigid) = &pair.contacts else {
            return 0.0;
        };
        let sign = if pair.collider1 == lever { -1.0 } else { 1.0 };
        let mut torque_impulse = 0.0;
        let mut fresh = false;
        for m in rigid.solver_manifolds() {
            let n = m.data.normal * sign;
            for sc in &m.data.solver_contacts {
                let id = (sc.contact_id[0] & !rp::NEW_CONTACT_BIT) as usize;
                let Some(point) = m.points.get(id) else {
                    continue;
                };
                let impulse = point.data.impulse;
                if impulse == 0.0 {
                    continue;
                }
                let (p1, p2) = m.data.solver_contact_world_points(sc, &self.world.bodies);
                let p = (p1 + p2) * 0.5;
                let f = n * impulse;
                let tz = p.x * f.y - p.y * f.x;
                torque_impulse += tz;
                if !fresh {
                    self.contacts.clear();
                    fresh = true;
                }
                if self.contacts.len() < self.contacts.capacity() {
                    self.contacts.push(ContactPoint {
                        point: [p.x, p.y, p.z],
                        normal: [n.x, n.y, n.z],
                        force: impulse / self.h,
                        torque: tz / self.h,
                    });
                }
            }
        }
        torque_impulse
    }
}

impl Engine for RapierEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Rapier {
            substeps: self.settings.substeps,
            springs: self.settings.springs,
        }
    }

    fn advance(&mut self, state: &mut [f64], command: f64, external: &[f64], _: &SampleStart) {
        let nd = self.plant.dofs();
        // The simulator may have set the current slot (no current loop): take it.
        self.x[2 * nd] = state[2 * nd];
        self.snapshot();
        self.contacts.clear();
        let mut contact_impulse = 0.0;
        for _ in 0..self.settings.substeps {
            self.applied
                .derivative(&self.x, command, external, &mut self.dx);
            for (j, h) in self.handles.iter().enumerate() {
                let torque = self.plant.inertia[j] * self.dx[nd + j];
                let b = &mut self.world.bodies[*h];
                b.reset_torques(false);
                b.add_torque(Vector::Z * torque, false);
            }
            self.world.step();
            for (j, h) in self.handles.iter().enumerate() {
                let b = &self.world.bodies[*h];
                let raw = angle_z(b.rotation());
                self.x[j] += wrap(raw - self.raw[j]);
                self.raw[j] = raw;
                self.x[nd + j] = b.angvel().z;
            }
            contact_impulse += self.read_contacts();
            if let Some(decay) = self.decay {
                let i = &mut self.x[2 * nd];
                *i = command + (*i - command) * decay;
            }
        }
        self.contact_torque = contact_impulse / self.dt;
        state.copy_from_slice(&self.x);
    }

    fn reset(&mut self, state: &[f64]) {
        self.build(state);
    }

    fn has_environment(&self) -> bool {
        self.settings.contact.is_some()
    }

    fn environment_torques(&self, out: &mut [f64]) {
        if self.settings.contact.is_some() {
            out[self.plant.dofs() - 1] += self.contact_torque;
        }
    }

    fn bodies(&self) -> &[BodyPose] {
        &self.bodies
    }

    fn contacts(&self) -> &[ContactPoint] {
        &self.contacts
    }
}
