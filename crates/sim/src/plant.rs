//! The plant's equations of motion, evaluated in O(n) (the chain is tridiagonal).
//!
//! State layout (shared by every engine): with `N = n + 1` degrees of freedom
//! (index 0 is the motor), `x[0..N]` are the angles `θ_m, θ_1..θ_n` (rad),
//! `x[N..2N]` the velocities (rad/s) and `x[2N]` the true motor current (A).
//! Without a current loop `x[2N]` is not integrated: it is set to the command
//! at each sample.
//!
//! With gears the state is the chain referred to the motor ([`crate::Chain::referred`]):
//! `x[i] = θ'_i = G_i θ_i`, and the signal torques the engines take are referred too
//! (`τ / G_i`). [`Plant::truth`] takes the physical signal torques and reports every
//! quantity in its body's own units.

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
    /// The stop referred to the motor side: on dof `i` with cumulative ratio `G_i`
    /// (`ratios[i]`), angle `G_i θ_stop`, stiffness `k / G_i²`, damping `c / G_i²`. The
    /// penetration scales by `G_i > 0`, so the stop engages and pushes exactly when the
    /// physical one does, with the physical torque over `G_i`.
    pub(crate) fn new(stop: &ContactStop, masses: usize, ratios: &[f64]) -> Self {
        let dof = stop.mass.unwrap_or(masses);
        let g = ratios[dof];
        let (angle, stiffness, damping) = if g == 1.0 {
            (stop.angle, stop.stiffness, stop.damping)
        } else {
            (
                g * stop.angle,
                stop.stiffness / (g * g),
                stop.damping / (g * g),
            )
        };
        Self {
            dof,
            angle,
            sign: match stop.side {
                StopSide::Positive => 1.0,
                StopSide::Negative => -1.0,
            },
            stiffness,
            damping,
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
    /// `J_m, J_1..J_n`, referred to the motor side (`J_i / G_i²`).
    pub inertia: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    /// Link `l` (0-based) joins dof `l` and `l + 1`; referred (`k / G²`, `B / G²`).
    pub stiffness: Vec<f64>,
    pub damping: Vec<f64>,
    /// Cumulative gear ratio of each dof, `G_0 = 1, G_1..G_n`.
    pub ratios: Vec<f64>,
    /// True when some `G_i ≠ 1` (the truth is then converted back to physical units).
    pub geared: bool,
    /// Referred ground stiffness and damping per dof (`[0]`, the motor, is 0); empty
    /// without ground terms.
    pub ground_stiffness: Vec<f64>,
    pub ground_damping: Vec<f64>,
    pub torque_constant: f64,
    pub pole_pairs: f64,
    pub ripple: Vec<Harmonic>,
    pub cogging: Vec<Harmonic>,
    pub viscous: f64,
    pub coulomb: f64,
    pub coulomb_scale: f64,
    pub current_loop: Option<f64>,
    pub contacts: Vec<Contact>,
    /// Ripple and cogging as harmonics of one base angle, for the exponential engine's
    /// nonlinear torque (see [`Harmonics`]).
    pub harmonics: Harmonics,
    pub nominal_inertia: f64,
    pub nominal_torque_constant: f64,
}

impl Plant {
    pub(crate) fn new(c: &SimConfig) -> Self {
        let chain = c.chain.referred();
        let n = chain.len();
        let mut ratios = Vec::with_capacity(n + 1);
        ratios.push(1.0);
        ratios.extend(c.chain.cumulative_ratios());
        let geared = ratios.iter().any(|&g| g != 1.0);
        let mut inertia = Vec::with_capacity(n + 1);
        inertia.push(c.actuator.inertia);
        inertia.extend_from_slice(&chain.inertias);
        let inv_inertia = inertia.iter().map(|j| 1.0 / j).collect();
        let contacts = c
            .external
            .iter()
            .filter_map(|e| match e {
                ExternalTorque::ContactStop(s) => Some(Contact::new(s, n, &ratios)),
                ExternalTorque::Signal { .. } => None,
            })
            .collect();
        let (ground_stiffness, ground_damping) = if c.chain.is_grounded() {
            (
                std::iter::once(0.0)
                    .chain(chain.ground.iter().map(|g| g.stiffness))
                    .collect(),
                std::iter::once(0.0)
                    .chain(chain.ground.iter().map(|g| g.damping))
                    .collect(),
            )
        } else {
            (Vec::new(), Vec::new())
        };
        let a = &c.actuator;
        Self {
            n,
            inertia,
            inv_inertia,
            stiffness: chain.links.iter().map(|l| l.stiffness).collect(),
            damping: chain.links.iter().map(|l| l.damping).collect(),
            ratios,
            geared,
            ground_stiffness,
            ground_damping,
            torque_constant: a.effective_torque_constant(),
            pole_pairs: f64::from(a.pole_pairs),
            ripple: a.ripple.clone(),
            cogging: a.cogging.clone(),
            viscous: a.friction.viscous,
            coulomb: a.friction.coulomb,
            coulomb_scale: a.friction.coulomb_velocity_scale,
            current_loop: a.current_loop_bandwidth,
            contacts,
            harmonics: Harmonics::new(a.pole_pairs, &a.ripple, &a.cogging),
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

    /// The motor torque's nonlinear part `k_t i · ripple + cogging`, N·m, by [`Harmonics`]
    /// (one `sin_cos` for every harmonic; the exponential engine's nonlinear torque).
    #[inline]
    pub(crate) fn motor_torque_nonlinear(&self, i: f64, theta_m: f64) -> f64 {
        if self.harmonics.is_empty() {
            return 0.0;
        }
        let (ripple, cogging) = self.harmonics.eval(theta_m);
        self.torque_constant * i * ripple + cogging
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
        let grounded = !self.ground_stiffness.is_empty();
        for j in 1..nd {
            let next = if j < self.n {
                self.link_torque(x, j)
            } else {
                0.0
            };
            acc[j] = if grounded {
                (tau - next + ext[j] + self.ground_torque(x, j)) * self.inv_inertia[j]
            } else {
                (tau - next + ext[j]) * self.inv_inertia[j]
            };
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

    /// Ground torque on dof `j` (referred), N·m; 0 without ground terms.
    #[inline]
    fn ground_torque(&self, x: &[f64], j: usize) -> f64 {
        if self.ground_stiffness.is_empty() {
            0.0
        } else {
            -(self.ground_stiffness[j] * x[j] + self.ground_damping[j] * x[self.dofs() + j])
        }
    }

    /// Fills the ground truth at state `x` (sample `t_k`, referred coordinates) with
    /// command `u_k` and held signal torques `ext` (physical, N·m on each body). Every
    /// reported quantity is in its body's own physical units. O(n), no allocation.
    pub(crate) fn truth(&self, x: &[f64], u: f64, ext: &[f64], t: &mut Truth) {
        let nd = self.dofs();
        let n = self.n;
        let i = self.current(x, u);
        t.motor_angle = x[0];
        t.motor_velocity = x[nd];
        t.current_command = u;
        t.current = i;
        // Referred first (the equations of motion), converted back below when geared.
        t.angles.copy_from_slice(&x[1..nd]);
        t.velocities.copy_from_slice(&x[nd + 1..2 * nd]);
        for l in 0..n {
            t.link_torques[l] = self.link_torque(x, l);
        }
        if self.geared {
            for j in 1..nd {
                t.external_torques[j - 1] = ext[j] / self.ratios[j];
            }
        } else {
            t.external_torques.copy_from_slice(&ext[1..nd]);
        }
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
        if self.ground_stiffness.is_empty() {
            for j in 1..nd {
                let next = if j < n { t.link_torques[j] } else { 0.0 };
                t.accelerations[j - 1] = (t.link_torques[j - 1] - next + t.external_torques[j - 1])
                    * self.inv_inertia[j];
            }
            t.ground_torques.fill(0.0);
        } else {
            for j in 1..nd {
                let next = if j < n { t.link_torques[j] } else { 0.0 };
                let ground = self.ground_torque(x, j);
                t.ground_torques[j - 1] = ground;
                t.accelerations[j - 1] =
                    (t.link_torques[j - 1] - next + t.external_torques[j - 1] + ground)
                        * self.inv_inertia[j];
            }
        }
        if self.geared {
            // Physical units: θ_i = θ'_i / G_i, τ_l = G_l τ'_l, a torque on mass i = G_i τ'.
            for j in 1..nd {
                let g = self.ratios[j];
                t.angles[j - 1] /= g;
                t.velocities[j - 1] /= g;
                t.accelerations[j - 1] /= g;
                t.link_torques[j - 1] *= g;
                t.ground_torques[j - 1] *= g;
            }
            t.external_torques.copy_from_slice(&ext[1..nd]);
            for c in &self.contacts {
                t.external_torques[c.dof - 1] +=
                    self.ratios[c.dof] * c.torque(x[c.dof], x[nd + c.dof]);
            }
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

/// Torque ripple and cogging as harmonics of one base angle `g θ_m`, `g` the greatest
/// common divisor of every mechanical order (`p·h` for ripple order `h`, `h` for cogging):
/// one `sin_cos` per evaluation and the rest by complex multiplication
/// (`e^{i k g θ} = (e^{i g θ})^k`), instead of one `sin_cos` per harmonic. With a highest
/// multiple above [`Harmonics::MAX_MULTIPLE`] (orders with a small common divisor) each
/// harmonic gets its own `sin_cos`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Harmonics {
    /// Base order `g` (mechanical), 0 without harmonics.
    base: f64,
    /// `(multiple k, ripple cos, ripple sin, cogging cos, cogging sin)`, ascending `k`,
    /// one entry per multiple that carries a coefficient.
    terms: Vec<(u64, f64, f64, f64, f64)>,
    /// Each harmonic by its own `sin_cos` (too many multiples for the recurrence).
    direct: bool,
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

impl Harmonics {
    /// Largest multiple `k` evaluated by the recurrence.
    pub(crate) const MAX_MULTIPLE: u64 = 64;

    pub(crate) fn new(pole_pairs: u32, ripple: &[Harmonic], cogging: &[Harmonic]) -> Self {
        let orders = ripple
            .iter()
            .map(|h| (u64::from(pole_pairs) * u64::from(h.order), h, true))
            .chain(cogging.iter().map(|h| (u64::from(h.order), h, false)));
        let base = orders.clone().fold(0, |g, (o, _, _)| gcd(g, o));
        if base == 0 {
            return Self::default();
        }
        let mut terms: Vec<(u64, f64, f64, f64, f64)> = Vec::new();
        for (order, h, is_ripple) in orders {
            let k = order / base;
            let i = match terms.iter().position(|t| t.0 == k) {
                Some(i) => i,
                None => {
                    terms.push((k, 0.0, 0.0, 0.0, 0.0));
                    terms.len() - 1
                }
            };
            if is_ripple {
                terms[i].1 += h.cos;
                terms[i].2 += h.sin;
            } else {
                terms[i].3 += h.cos;
                terms[i].4 += h.sin;
            }
        }
        terms.sort_by_key(|t| t.0);
        let direct = terms.last().is_some_and(|t| t.0 > Self::MAX_MULTIPLE);
        Self {
            base: base as f64,
            terms,
            direct,
        }
    }

    /// True without ripple and cogging.
    #[inline]
    pub(crate) fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// `(ripple factor, cogging torque)` at motor angle `theta_m`.
    #[inline]
    pub(crate) fn eval(&self, theta_m: f64) -> (f64, f64) {
        let (mut ripple, mut cogging) = (0.0, 0.0);
        if self.terms.is_empty() {
            return (ripple, cogging);
        }
        let angle = self.base * theta_m;
        if self.direct {
            for &(k, rc, rs, cc, cs) in &self.terms {
                let (s, c) = (k as f64 * angle).sin_cos();
                ripple += rc * c + rs * s;
                cogging += cc * c + cs * s;
            }
            return (ripple, cogging);
        }
        let (s1, c1) = angle.sin_cos();
        let (mut s, mut c, mut at) = (s1, c1, 1u64);
        for &(k, rc, rs, cc, cs) in &self.terms {
            while at < k {
                (c, s) = (c * c1 - s * s1, s * c1 + c * s1);
                at += 1;
            }
            ripple += rc * c + rs * s;
            cogging += cc * c + cs * s;
        }
        (ripple, cogging)
    }
}
