//! The plant's equations of motion, evaluated in O(n) (the chain is tridiagonal).
//!
//! State layout (shared by every engine): with `N = n + 1` degrees of freedom
//! (index 0 is the motor), `x[0..N]` are the angles `θ_m, θ_1..θ_n` (rad),
//! `x[N..2N]` the velocities (rad/s) and `x[2N]` the true motor current (A).
//! Without a current loop `x[2N]` is not integrated: it is set to the command
//! at each sample.

use crate::config::{ContactStop, ExternalTorque, SimConfig, StopSide};
use crate::params::Harmonic;
use crate::sample::Truth;

/// A contact stop resolved to a degree-of-freedom index.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Contact {
    /// Degree of freedom (1..=n).
    pub dof: usize,
    pub angle: f64,
    /// +1 positive side, -1 negative side.
    pub sign: f64,
    pub stiffness: f64,
    pub damping: f64,
}

impl Contact {
    pub(crate) fn new(stop: &ContactStop, masses: usize) -> Self {
        Self {
            dof: stop.mass.unwrap_or(masses),
            angle: stop.angle,
            sign: match stop.side {
                StopSide::Positive => 1.0,
                StopSide::Negative => -1.0,
            },
            stiffness: stop.stiffness,
            damping: stop.damping,
        }
    }

    /// Torque on the mass at angle `theta`, velocity `omega`.
    #[inline]
    pub(crate) fn torque(&self, theta: f64, omega: f64) -> f64 {
        let p = self.sign * (theta - self.angle);
        if p > 0.0 {
            let push = self.stiffness * p + self.damping * self.sign * omega;
            -self.sign * push.max(0.0)
        } else {
            0.0
        }
    }
}

/// The plant parameters in the form the engines use.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    /// Number of masses `n`.
    pub n: usize,
    /// `J_m, J_1..J_n`.
    pub inertia: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    /// Link `l` (0-based) joins dof `l` and `l + 1`.
    pub stiffness: Vec<f64>,
    pub damping: Vec<f64>,
    pub torque_constant: f64,
    pub pole_pairs: f64,
    pub ripple: Vec<Harmonic>,
    pub cogging: Vec<Harmonic>,
    pub viscous: f64,
    pub coulomb: f64,
    pub coulomb_scale: f64,
    pub current_loop: Option<f64>,
    pub contacts: Vec<Contact>,
    pub nominal_inertia: f64,
    pub nominal_torque_constant: f64,
}

impl Plant {
    pub(crate) fn new(c: &SimConfig) -> Self {
        let n = c.chain.len();
        let mut inertia = Vec::with_capacity(n + 1);
        inertia.push(c.actuator.inertia);
        inertia.extend_from_slice(&c.chain.inertias);
        let inv_inertia = inertia.iter().map(|j| 1.0 / j).collect();
        let contacts = c
            .external
            .iter()
            .filter_map(|e| match e {
                ExternalTorque::ContactStop(s) => Some(Contact::new(s, n)),
                ExternalTorque::Signal { .. } => None,
            })
            .collect();
        let a = &c.actuator;
        Self {
            n,
            inertia,
            inv_inertia,
            stiffness: c.chain.links.iter().map(|l| l.stiffness).collect(),
            damping: c.chain.links.iter().map(|l| l.damping).collect(),
            torque_constant: a.torque_constant,
            pole_pairs: f64::from(a.pole_pairs),
            ripple: a.ripple.clone(),
            cogging: a.cogging.clone(),
            viscous: a.friction.viscous,
            coulomb: a.friction.coulomb,
            coulomb_scale: a.friction.coulomb_velocity_scale,
            current_loop: a.current_loop_bandwidth,
            contacts,
            nominal_inertia: c.nominal.inertia,
            nominal_torque_constant: c.nominal.torque_constant,
        }
    }

    /// Degrees of freedom `N = n + 1`.
    #[inline]
    pub(crate) fn dofs(&self) -> usize {
        self.n + 1
    }

    /// Length of the state vector, `2N + 1`.
    #[inline]
    pub(crate) fn state_len(&self) -> usize {
        2 * self.dofs() + 1
    }

    /// The motor current acting at state `x` under command `u`.
    #[inline]
    pub(crate) fn current(&self, x: &[f64], u: f64) -> f64 {
        if self.current_loop.is_some() {
            x[2 * self.dofs()]
        } else {
            u
        }
    }

    /// Ripple factor `Σ_h a_h cos(h θ_e) + b_h sin(h θ_e)`.
    #[inline]
    pub(crate) fn ripple_factor(&self, theta_m: f64) -> f64 {
        let theta_e = self.pole_pairs * theta_m;
        self.ripple
            .iter()
            .map(|h| {
                let (s, c) = (f64::from(h.order) * theta_e).sin_cos();
                h.cos * c + h.sin * s
            })
            .sum()
    }

    /// Cogging torque `Σ_h c_h cos(h θ_m) + d_h sin(h θ_m)`, N·m.
    #[inline]
    pub(crate) fn cogging_torque(&self, theta_m: f64) -> f64 {
        self.cogging
            .iter()
            .map(|h| {
                let (s, c) = (f64::from(h.order) * theta_m).sin_cos();
                h.cos * c + h.sin * s
            })
            .sum()
    }

    /// Friction `B_m ω + τ_c tanh(ω / ω_s)`, N·m.
    #[inline]
    pub(crate) fn friction(&self, omega: f64) -> f64 {
        let mut f = self.viscous * omega;
        if self.coulomb != 0.0 {
            f += self.coulomb * (omega / self.coulomb_scale).tanh();
        }
        f
    }

    /// Motor torque `k_t i (1 + ripple) + cogging`, N·m.
    #[inline]
    pub(crate) fn motor_torque(&self, i: f64, theta_m: f64) -> f64 {
        let mut t = self.torque_constant * i;
        if !self.ripple.is_empty() {
            t *= 1.0 + self.ripple_factor(theta_m);
        }
        if !self.cogging.is_empty() {
            t += self.cogging_torque(theta_m);
        }
        t
    }

    /// Link torque `τ_{l+1}` of link `l` (0-based).
    #[inline]
    fn link_torque(&self, x: &[f64], l: usize) -> f64 {
        let nd = self.dofs();
        self.stiffness[l] * (x[l] - x[l + 1]) + self.damping[l] * (x[nd + l] - x[nd + l + 1])
    }

    /// The state derivative `dx = f(x, u, τ_ext)`, O(n). `ext[j]` is the held
    /// signal torque on dof `j` (`ext[0]`, the motor, is 0); contact torques are
    /// added here from the state.
    #[inline]
    pub(crate) fn derivative(&self, x: &[f64], u: f64, ext: &[f64], dx: &mut [f64]) {
        let nd = self.dofs();
        let (pos, rest) = dx.split_at_mut(nd);
        let (acc, di) = rest.split_at_mut(nd);
        pos.copy_from_slice(&x[nd..2 * nd]);
        let i = self.current(x, u);
        let mut tau = if self.n > 0 {
            self.link_torque(x, 0)
        } else {
            0.0
        };
        acc[0] = (self.motor_torque(i, x[0]) - self.friction(x[nd]) - tau) * self.inv_inertia[0];
        for j in 1..nd {
            let next = if j < self.n {
                self.link_torque(x, j)
            } else {
                0.0
            };
            acc[j] = (tau - next + ext[j]) * self.inv_inertia[j];
            tau = next;
        }
        for c in &self.contacts {
            acc[c.dof] += c.torque(x[c.dof], x[nd + c.dof]) * self.inv_inertia[c.dof];
        }
        di[0] = match self.current_loop {
            Some(wc) => wc * (u - x[2 * nd]),
            None => 0.0,
        };
    }

    /// Fills the ground truth at state `x` (sample `t_k`) with command `u_k`
    /// and held signal torques `ext`. O(n), no allocation.
    pub(crate) fn truth(&self, x: &[f64], u: f64, ext: &[f64], t: &mut Truth) {
        let nd = self.dofs();
        let n = self.n;
        let i = self.current(x, u);
        t.motor_angle = x[0];
        t.motor_velocity = x[nd];
        t.current_command = u;
        t.current = i;
        t.angles.copy_from_slice(&x[1..nd]);
        t.velocities.copy_from_slice(&x[nd + 1..2 * nd]);
        for l in 0..n {
            t.link_torques[l] = self.link_torque(x, l);
        }
        t.external_torques.copy_from_slice(&ext[1..nd]);
        for c in &self.contacts {
            t.external_torques[c.dof - 1] += c.torque(x[c.dof], x[nd + c.dof]);
        }
        t.reflected_torque = if n > 0 { t.link_torques[0] } else { 0.0 };

        let mean = self.torque_constant * i;
        let ripple = if self.ripple.is_empty() {
            0.0
        } else {
            mean * self.ripple_factor(x[0])
        };
        let cogging = if self.cogging.is_empty() {
            0.0
        } else {
            self.cogging_torque(x[0])
        };
        let motor_torque = mean + ripple + cogging;
        let friction = self.friction(x[nd]);
        let acc_m = (motor_torque - friction - t.reflected_torque) * self.inv_inertia[0];
        t.motor_torque = motor_torque;
        t.motor_acceleration = acc_m;
        for j in 1..nd {
            let next = if j < n { t.link_torques[j] } else { 0.0 };
            t.accelerations[j - 1] =
                (t.link_torques[j - 1] - next + t.external_torques[j - 1]) * self.inv_inertia[j];
        }

        let a = &mut t.actuator;
        a.inertia_mismatch = (self.inertia[0] - self.nominal_inertia) * acc_m;
        a.torque_constant_error = (self.torque_constant - self.nominal_torque_constant) * i;
        a.ripple = ripple;
        a.cogging = cogging;
        a.friction = friction;
        a.parameter_variation =
            a.inertia_mismatch + a.friction - (a.torque_constant_error + a.ripple + a.cogging);
        a.total_disturbance = self.nominal_torque_constant * i - self.nominal_inertia * acc_m;
    }

    /// Worst-case extra motor-to-ground stiffness (N·m/rad) and damping (N·m·s/rad)
    /// that the nonlinear terms add to the linearisation: the cogging slope
    /// `Σ h |(c_h, d_h)|` and the Coulomb slope at zero speed `τ_c / ω_s`.
    /// (Ripple's slope scales with the current, unknown in advance; it is
    /// `k_t |i| p Σ h |(a_h, b_h)|` and is small next to any chain stiffness
    /// for realistic ripple.)
    pub(crate) fn nonlinear_slopes(&self) -> (f64, f64) {
        let k_cog: f64 = self
            .cogging
            .iter()
            .map(|h| f64::from(h.order) * h.cos.hypot(h.sin))
            .sum();
        let b_coul = if self.coulomb > 0.0 {
            self.coulomb / self.coulomb_scale
        } else {
            0.0
        };
        (k_cog, b_coul)
    }
}
