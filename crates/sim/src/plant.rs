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
//! (`τ / G_i`). [`Plant::truth_of`] takes the physical signal torques and reports every
//! quantity in its body's own units.

use crate::config::{ContactStop, ExternalTorque, SimConfig, StopSide};
use crate::params::Harmonic;
use crate::sample::Truth;

/// Beyond this argument `tanh` is ±1 in `f64`: `1 − tanh x = 2/(e^{2x} + 1) < 2e^{−2x}`,
/// below half an ulp under 1 (`2⁻⁵⁴`) once `x > (55 ln 2)/2 ≈ 19.06`.
pub(crate) const TANH_SATURATED: f64 = 19.1;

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
    /// Ripple and cogging as harmonics of one base angle, one `sin_cos` per evaluation on
    /// every path (see [`Harmonics`]).
    pub harmonics: Harmonics,
    pub nominal_inertia: f64,
    pub nominal_torque_constant: f64,
}

/// [`Plant::truth_of`]'s signature, for [`Plant::truth_fn`].
pub(crate) type TruthFn = fn(&Plant, &[f64], f64, &[f64], &SampleStart, &mut Truth);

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

    /// The motor torque's nonlinear part `k_t i · ripple + cogging` (N·m) at `theta_m`,
    /// `delta` (rad) past `anchor`'s angle, with [`Harmonics::eval_near`]: no `sin_cos`
    /// when `delta` is small.
    #[inline]
    pub(crate) fn motor_torque_nonlinear_near(
        &self,
        i: f64,
        theta_m: f64,
        (anchor, delta): (&Anchor, f64),
    ) -> f64 {
        if self.harmonics.is_empty() {
            return 0.0;
        }
        let (ripple, cogging) = self.harmonics.eval_near(theta_m, (anchor, delta));
        self.torque_constant * i * ripple + cogging
    }

    /// Motor friction `B_m ω + Coulomb` (N·m) at speed `omega`, the Coulomb term given
    /// ([`Plant::actuator_terms`]).
    #[inline(always)]
    fn friction(&self, omega: f64, coulomb: f64) -> f64 {
        let mut f = self.viscous * omega;
        if self.coulomb != 0.0 {
            f += coulomb;
        }
        f
    }

    /// Coulomb friction `τ_c tanh(ω / ω_s)`, N·m, by [`tanh`].
    #[inline(always)]
    pub(crate) fn coulomb_friction(&self, omega: f64) -> f64 {
        self.coulomb * tanh(omega / self.coulomb_scale)
    }

    /// Link torque `τ_{l+1}` of link `l` (0-based).
    #[inline(always)]
    fn link_torque(&self, x: &[f64], l: usize) -> f64 {
        let nd = self.dofs();
        self.stiffness[l] * (x[l] - x[l + 1]) + self.damping[l] * (x[nd + l] - x[nd + l + 1])
    }

    /// The state derivative `dx = f(x, u, τ_ext)`, O(n). `ext[j]` is the held
    /// signal torque on dof `j` (`ext[0]`, the motor, is 0); contact torques are
    /// added here from the state.
    #[inline]
    pub(crate) fn derivative(&self, x: &[f64], u: f64, ext: &[f64], dx: &mut [f64]) {
        let terms = self.actuator_terms(self.harmonics.eval(x[0]), x[self.dofs()]);
        self.derivative_given(x, u, ext, terms, dx);
    }

    /// The actuator's nonlinear terms from the harmonics `(ripple factor, cogging)` and
    /// the motor speed `omega`: `(ripple factor, cogging torque, Coulomb friction)`.
    #[inline(always)]
    pub(crate) fn actuator_terms(&self, (ripple, cogging): (f64, f64), omega: f64) -> [f64; 3] {
        let coulomb = if self.coulomb != 0.0 {
            self.coulomb_friction(omega)
        } else {
            0.0
        };
        [ripple, cogging, coulomb]
    }

    /// [`Plant::derivative`] with the actuator's nonlinear terms at `x` given
    /// ([`Plant::actuator_terms`]): the engines evaluate them once per stage, by
    /// [`Harmonics::eval_near`] or from a [`SampleStart`].
    #[inline(never)]
    pub(crate) fn derivative_given(
        &self,
        x: &[f64],
        u: f64,
        ext: &[f64],
        terms: [f64; 3],
        dx: &mut [f64],
    ) {
        self.derivative_of::<0>(x, u, ext, terms, dx);
    }

    /// [`Plant::derivative_of`] inlined for a fixed `N`; for `N = 0` (long chains) the
    /// out-of-line [`Plant::derivative_given`], which measured faster there than four
    /// inlined copies of its loops.
    #[inline(always)]
    pub(crate) fn derivative_sized<const N: usize>(
        &self,
        x: &[f64],
        u: f64,
        ext: &[f64],
        terms: [f64; 3],
        dx: &mut [f64],
    ) {
        if N == 0 {
            self.derivative_given(x, u, ext, terms, dx);
        } else {
            self.derivative_of::<N>(x, u, ext, terms, dx);
        }
    }

    /// [`Plant::derivative_given`] for a plant of `N` degrees of freedom (`N = 0`: any,
    /// read from the plant). With `N` fixed every loop has a constant trip count and is
    /// unrolled (the RK4 engine's small chains, [`crate::engine`]); the arithmetic, and so
    /// the result, is the same for every `N`.
    #[inline(always)]
    pub(crate) fn derivative_of<const N: usize>(
        &self,
        x: &[f64],
        u: f64,
        ext: &[f64],
        [ripple, cogging, coulomb]: [f64; 3],
        dx: &mut [f64],
    ) {
        let nd = if N == 0 { self.dofs() } else { N };
        debug_assert_eq!(nd, self.dofs());
        let n = nd - 1;
        let (x, dx) = (&x[..2 * nd + 1], &mut dx[..2 * nd + 1]);
        let (theta, rest) = x.split_at(nd);
        let omega = &rest[..nd];
        let (pos, rest) = dx.split_at_mut(nd);
        let (acc, di) = rest.split_at_mut(nd);
        pos.copy_from_slice(omega);
        // The link torques first (acc[l] = τ_{l+1} of link l), then each mass's balance
        // from the last one down, in place.
        let (stiffness, damping) = (&self.stiffness[..n], &self.damping[..n]);
        for l in 0..n {
            acc[l] =
                stiffness[l] * (theta[l] - theta[l + 1]) + damping[l] * (omega[l] - omega[l + 1]);
        }
        let (inv, ext) = (&self.inv_inertia[..nd], &ext[..nd]);
        let mut next = 0.0;
        if self.ground_stiffness.is_empty() {
            for j in (1..nd).rev() {
                let tau = acc[j - 1];
                acc[j] = (tau - next + ext[j]) * inv[j];
                next = tau;
            }
        } else {
            for j in (1..nd).rev() {
                let tau = acc[j - 1];
                acc[j] = (tau - next + ext[j] + self.ground_torque(x, j)) * inv[j];
                next = tau;
            }
        }
        // `next` is now link 0's torque, the reflected torque (0 without masses).
        let i = self.current(x, u);
        let mean = self.torque_constant * i;
        let motor_torque = if self.harmonics.is_empty() {
            mean
        } else {
            mean + (mean * ripple + cogging)
        };
        acc[0] = (motor_torque - self.friction(omega[0], coulomb) - next) * inv[0];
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
    ///
    /// `N` is the plant's degrees of freedom when fixed at compile time (loops unrolled),
    /// 0 for any; the same numbers for every `N`. [`Plant::truth_fn`] picks it.
    fn truth_of<const N: usize>(
        &self,
        x: &[f64],
        u: f64,
        ext: &[f64],
        start: &SampleStart,
        t: &mut Truth,
    ) {
        let nd = if N == 0 { self.dofs() } else { N };
        debug_assert_eq!(nd, self.dofs());
        let n = nd - 1;
        let (x, ext) = (&x[..2 * nd + 1], &ext[..nd]);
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
        let [ripple_factor, cogging, coulomb] = start.terms;
        let ripple = mean * ripple_factor;
        let motor_torque = mean + ripple + cogging;
        let friction = self.friction(x[nd], coulomb);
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

    /// [`Plant::truth_of`], fixed-size for this plant's chain when it has at most 12 masses
    /// (the simulator calls it once per sample).
    pub(crate) fn truth_fn(&self) -> TruthFn {
        macro_rules! sized {
            ($($n:literal)*) => {
                match self.dofs() {
                    $($n => Self::truth_of::<$n>,)*
                    _ => Self::truth_of::<0>,
                }
            };
        }
        sized!(1 2 3 4 5 6 7 8 9 10 11 12 13)
    }

    /// The actuator's nonlinear terms at a sample's start state `x` (one `sin_cos`, one
    /// `tanh`), shared by the truth and the engine's first stage.
    #[inline]
    pub(crate) fn sample_start(&self, x: &[f64]) -> SampleStart {
        let theta = x[0];
        let (anchor, harmonics) = if self.harmonics.direct {
            (Anchor::default(), self.harmonics.eval(theta))
        } else {
            let a = self.harmonics.anchor(theta);
            (a, self.harmonics.at_anchor(&a))
        };
        SampleStart {
            anchor,
            theta,
            terms: self.actuator_terms(harmonics, x[self.dofs()]),
        }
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
        if self.terms.is_empty() {
            return (0.0, 0.0);
        }
        let angle = self.base * theta_m;
        if self.direct {
            return self.direct_sum(angle);
        }
        let (s1, c1) = angle.sin_cos();
        self.sum(s1, c1)
    }

    /// [`Harmonics::eval`] at the anchor's own angle: the same value, without a second
    /// `sin_cos`. Not for the direct sum (its anchor carries no angle).
    #[inline]
    pub(crate) fn at_anchor(&self, anchor: &Anchor) -> (f64, f64) {
        if self.terms.is_empty() {
            return (0.0, 0.0);
        }
        debug_assert!(!self.direct);
        self.sum(anchor.s, anchor.c)
    }

    /// True when each harmonic takes its own `sin_cos` (no anchor: see the type's docs).
    #[inline]
    pub(crate) fn is_direct(&self) -> bool {
        self.direct
    }

    /// `(ripple factor, cogging torque)` at the anchor's angle and their first four
    /// derivatives in the motor angle: `[value, d/dθ, …, d⁴/dθ⁴]`, each
    /// `[ripple, cogging]` (1/rad^k and N·m/rad^k). A harmonic `a cos wθ + b sin wθ`
    /// (`w` = multiple × base order) gives `V`, `w W`, `−w² V`, `−w³ W`, `w⁴ V` with
    /// `W = b cos wθ − a sin wθ`. The value is [`Harmonics::at_anchor`]'s, bit for bit.
    /// Not for the direct sum.
    #[inline(always)]
    pub(crate) fn derivatives_at_anchor(&self, anchor: &Anchor) -> [[f64; 2]; 5] {
        debug_assert!(!self.direct);
        let mut out = [[0.0; 2]; 5];
        let (s1, c1) = (anchor.s, anchor.c);
        let (mut s, mut c, mut at) = (s1, c1, 1u64);
        for &(k, rc, rs, cc, cs) in &self.terms {
            while at < k {
                (c, s) = (c * c1 - s * s1, s * c1 + c * s1);
                at += 1;
            }
            let w = self.base * k as f64;
            let w2 = w * w;
            let v = [rc * c + rs * s, cc * c + cs * s];
            let d = [rs * c - rc * s, cs * c - cc * s];
            for j in 0..2 {
                out[0][j] += v[j];
                out[1][j] += w * d[j];
                out[2][j] -= w2 * v[j];
                out[3][j] -= w2 * w * d[j];
                out[4][j] += w2 * w2 * v[j];
            }
        }
        out
    }

    /// The anchor for [`Harmonics::eval_near`] at motor angle `theta_m` (one `sin_cos`).
    #[inline]
    pub(crate) fn anchor(&self, theta_m: f64) -> Anchor {
        let (s, c) = if self.terms.is_empty() || self.direct {
            (0.0, 1.0)
        } else {
            (self.base * theta_m).sin_cos()
        };
        Anchor { s, c }
    }

    /// [`Harmonics::eval`] at `theta_m`, which is `delta` past the anchor's angle. The
    /// base angle's `e^{i g δ}` is a Taylor polynomial ([`small_sin_cos`]) when
    /// `|g δ| ≤` [`Harmonics::NEAR`], turned by the anchor's `e^{i g θ_a}`; farther away,
    /// or with [`Harmonics::eval`]'s direct sum, `theta_m` is evaluated afresh. The caller
    /// passes `δ` apart from `theta_m` to keep its digits: a stage's few µrad are not
    /// rounded against a rotor angle of hundreds of rad.
    #[inline(always)]
    pub(crate) fn eval_near(&self, theta_m: f64, (anchor, delta): (&Anchor, f64)) -> (f64, f64) {
        if self.terms.is_empty() {
            return (0.0, 0.0);
        }
        let d = self.base * delta;
        if self.direct || d.abs() > Self::NEAR {
            return self.eval(theta_m);
        }
        let (sd, cd) = small_sin_cos(d);
        let s1 = anchor.s * cd + anchor.c * sd;
        let c1 = anchor.c * cd - anchor.s * sd;
        self.sum(s1, c1)
    }

    /// Largest base-angle step (rad) [`Harmonics::eval_near`] takes by polynomial.
    pub(crate) const NEAR: f64 = 0.25;

    /// Every harmonic by its own `sin_cos` of `k` times the base angle.
    fn direct_sum(&self, angle: f64) -> (f64, f64) {
        let (mut ripple, mut cogging) = (0.0, 0.0);
        for &(k, rc, rs, cc, cs) in &self.terms {
            let (s, c) = (k as f64 * angle).sin_cos();
            ripple += rc * c + rs * s;
            cogging += cc * c + cs * s;
        }
        (ripple, cogging)
    }

    /// The harmonics from the base angle's sine and cosine, by complex multiplication.
    #[inline(always)]
    fn sum(&self, s1: f64, c1: f64) -> (f64, f64) {
        let (mut ripple, mut cogging) = (0.0, 0.0);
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

/// The sine and cosine of a motor angle's base angle ([`Harmonics::anchor`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Anchor {
    s: f64,
    c: f64,
}

impl Default for Anchor {
    /// The base angle 0 (what [`Harmonics::anchor`] returns without harmonics or for the
    /// direct sum, where it is not used).
    fn default() -> Self {
        Self { s: 0.0, c: 1.0 }
    }
}

/// The actuator's nonlinear terms at the state a control sample starts from, evaluated
/// once by the simulator and shared by the ground truth and the engine's first stage
/// (RK4's `k₁`, the exponential engine's `g(x)`), instead of each taking its own `sin_cos`
/// and `tanh` of the same angle and speed. Opaque: built by the simulator only.
#[derive(Debug, Clone, Copy)]
pub struct SampleStart {
    /// The harmonics' anchor at the start angle (later stages turn it by a small step).
    pub(crate) anchor: Anchor,
    /// The motor angle it was taken at, rad (referred state `x[0]`).
    pub(crate) theta: f64,
    /// `[ripple factor, cogging torque (N·m), Coulomb friction (N·m)]` at the start state
    /// ([`Plant::actuator_terms`]).
    pub(crate) terms: [f64; 3],
}

/// `(sin x, cos x)` by their Taylor polynomials, for `|x| ≤` [`Harmonics::NEAR`]:
/// through `x⁷` and `x⁸` when `|x| ≤ 1/32` (the first terms left out are below
/// `x⁹/9! ≤ 2.5·10⁻¹⁸ |x|` and `x¹⁰/10! < 10⁻²¹`), else through `x¹³` and `x¹²` (below
/// `x¹⁴/14! < 5·10⁻²⁰`). Both by Estrin's scheme in `z = x²`, which shortens the chain of
/// dependent operations that bounds a call's latency.
#[inline(always)]
fn small_sin_cos(x: f64) -> (f64, f64) {
    // sin x = x Σ (-z)^k / (2k+1)!, cos x = Σ (-z)^k / (2k)!.
    const S: [f64; 6] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
    ];
    const C: [f64; 6] = [
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
    ];
    let z = x * x;
    let z2 = z * z;
    let (s, c) = if x.abs() <= 1.0 / 32.0 {
        (
            1.0 + z * S[0] + z2 * (S[1] + z * S[2]),
            1.0 + z * C[0] + z2 * ((C[1] + z * C[2]) + z2 * C[3]),
        )
    } else {
        let z4 = z2 * z2;
        (
            1.0 + z * S[0] + z2 * (S[1] + z * S[2]) + z4 * ((S[3] + z * S[4]) + z2 * S[5]),
            1.0 + z * C[0] + z2 * (C[1] + z * C[2]) + z4 * ((C[3] + z * C[4]) + z2 * C[5]),
        )
    };
    (x * s, c)
}

/// `tanh x`: ±1 past [`TANH_SATURATED`], where it rounds to ±1; `1 − 2/(e^{2|x|} + 1)` with
/// the sign of `x` from [`TANH_BY_EXP`] on (within 2 ulp of the library's `tanh`, one `exp`
/// against its `expm1`); the library's `tanh` below it, where that difference would cancel.
#[inline(always)]
pub(crate) fn tanh(x: f64) -> f64 {
    let a = x.abs();
    if a > TANH_SATURATED {
        1.0f64.copysign(x)
    } else if a >= TANH_BY_EXP {
        (1.0 - 2.0 / ((2.0 * a).exp() + 1.0)).copysign(x)
    } else {
        x.tanh()
    }
}

/// Smallest `|x|` [`tanh`] computes by `exp`: `tanh x ≥ 0.5` there, so `1 − 2/(e^{2|x|} + 1)`
/// subtracts at most half of 1 and loses no digits.
pub(crate) const TANH_BY_EXP: f64 = 0.55;

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixed-size truths ([`Plant::truth_fn`], chains up to 12 masses) are the any-size
    /// one's, bit for bit: plain, geared and grounded chains with a nonlinear actuator, a
    /// current loop and a contact stop, at states that engage the stop.
    #[test]
    fn fixed_size_truth_is_the_any_size_truth() {
        use crate::config::ContactStop;
        use crate::params::{Chain, Ground};
        use crate::signal::Signal;
        let h = |order, cos, sin| Harmonic { order, cos, sin };
        for n in 0..=14usize {
            for variant in 0..3 {
                let inertias: Vec<f64> = (0..n).map(|i| 4e-4 * (1.0 + 0.3 * i as f64)).collect();
                let mut chain = Chain::uniform(inertias, 1.5, 1e-3);
                if variant == 1 {
                    chain.gear_ratios = (0..n).map(|i| 1.0 + 0.5 * i as f64).collect();
                }
                if variant == 2 {
                    chain.ground = vec![
                        Ground {
                            stiffness: 0.2,
                            damping: 1e-4
                        };
                        n
                    ];
                }
                let mut c = SimConfig::new(chain, Signal::Constant(0.0));
                c.actuator.ripple = vec![h(6, 0.02, -0.012)];
                c.actuator.cogging = vec![h(24, 2e-3, 1e-3)];
                c.actuator.friction.coulomb = 1e-3;
                c.actuator.friction.coulomb_velocity_scale = 0.1;
                c.actuator.current_loop_bandwidth = (variant > 0).then_some(2000.0);
                if n > 0 {
                    c.external = vec![ExternalTorque::ContactStop(ContactStop::default())];
                }
                let p = Plant::new(&c);
                let nd = p.dofs();
                let fresh = || Truth::zeroed(n);
                let mut x: Vec<f64> = (0..p.state_len())
                    .map(|j| 0.3 * (j as f64 + 1.0).sin())
                    .collect();
                let ext: Vec<f64> = (0..nd).map(|j| 0.01 * j as f64).collect();
                if n > 0 {
                    x[n] = 0.2; // the tip inside its stop (positive side of 0)
                }
                let start = p.sample_start(&x);
                let (mut fixed, mut any) = (fresh(), fresh());
                (p.truth_fn())(&p, &x, 0.7, &ext, &start, &mut fixed);
                p.truth_of::<0>(&x, 0.7, &ext, &start, &mut any);
                assert_eq!(fixed, any, "n = {n}, variant {variant}");
                assert!(fixed.motor_acceleration.is_finite() && fixed.motor_acceleration != 0.0);
                if n > 0 {
                    assert!(
                        fixed.external_torques[n - 1] < ext[n],
                        "the stop pushes back"
                    );
                }
            }
        }
    }

    #[test]
    fn tanh_by_exp_is_within_two_ulp_of_the_library() {
        let ulp = |v: f64| f64::from_bits(v.abs().to_bits() + 1) - v.abs();
        let mut worst: f64 = 0.0;
        for k in 0..=200_000 {
            let x = -20.0 + 40.0 * f64::from(k) / 200_000.0;
            let (got, want) = (tanh(x), x.tanh());
            worst = worst.max((got - want).abs() / ulp(want));
            assert_eq!(got.signum(), want.signum(), "tanh({x})");
        }
        assert!(worst <= 2.0, "worst {worst} ulp");
        // Below the switch the library itself is used; at it, the two agree.
        assert_eq!(tanh(0.3), 0.3f64.tanh());
        assert!((tanh(TANH_BY_EXP) - TANH_BY_EXP.tanh()).abs() <= 2.0 * ulp(0.5));
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(-25.0), -1.0);
    }

    fn h(order: u32, cos: f64, sin: f64) -> Harmonic {
        Harmonic { order, cos, sin }
    }

    /// The harmonics summed one `sin_cos` each, as their definition reads.
    fn reference(p: u32, ripple: &[Harmonic], cogging: &[Harmonic], theta: f64) -> (f64, f64) {
        let sum = |hs: &[Harmonic], angle: f64| -> f64 {
            hs.iter()
                .map(|h| {
                    let (s, c) = (f64::from(h.order) * angle).sin_cos();
                    h.cos * c + h.sin * s
                })
                .sum()
        };
        (sum(ripple, f64::from(p) * theta), sum(cogging, theta))
    }

    #[test]
    fn harmonics_match_their_definition_near_and_far() {
        let cases = [
            // The paper's ripple (orders 6 and 12, 4 pole pairs): base 24, multiples 1, 2.
            (4, vec![h(6, 0.02, -0.012), h(12, 0.006, 0.004)], vec![]),
            // Ripple with cogging of another order: base gcd(12, 18) = 6.
            (2, vec![h(6, 0.02, 0.01)], vec![h(18, 1e-3, -2e-4)]),
            // Coprime orders: the direct sum.
            (1, vec![h(1, 0.01, 0.0)], vec![h(97, 1e-3, 1e-3)]),
        ];
        for (p, ripple, cogging) in cases {
            let hs = Harmonics::new(p, &ripple, &cogging);
            for theta in [0.0, 0.3, -2.0, 123.456, -987.6, 4.0e4] {
                let (r0, c0) = reference(p, &ripple, &cogging, theta);
                let (r, c) = hs.eval(theta);
                let tol = 1e-15 * (1.0 + theta.abs()) * 64.0;
                assert!(
                    (r - r0).abs() < tol && (c - c0).abs() < tol,
                    "eval at {theta}"
                );
                let anchor = hs.anchor(theta);
                // Steps within the polynomial's range, at its edge and past it.
                for delta in [0.0, 1e-7, -3e-4, 0.01, -0.01, 0.2, 1.0] {
                    let (r0, c0) = reference(p, &ripple, &cogging, theta + delta);
                    let (r, c) = hs.eval_near(theta + delta, (&anchor, delta));
                    assert!(
                        (r - r0).abs() < tol && (c - c0).abs() < tol,
                        "p {p}: near {theta} + {delta}: {r} vs {r0}, {c} vs {c0}"
                    );
                }
            }
        }
    }

    /// The exponential engine's Taylor path takes the harmonics' derivatives in the motor
    /// angle from `derivatives_at_anchor`: each against `d^k/dθ^k (a cos wθ + b sin wθ) =
    /// w^k (a cos(wθ + kπ/2) + b sin(wθ + kπ/2))` summed from the definition, and the value
    /// against `at_anchor` bit for bit.
    #[test]
    fn harmonic_derivatives_match_their_definition() {
        let cases = [
            (4, vec![h(6, 0.02, -0.012), h(12, 0.006, 0.004)], vec![]),
            (2, vec![h(6, 0.02, 0.01)], vec![h(18, 1e-3, -2e-4)]),
        ];
        for (p, ripple, cogging) in cases {
            let hs = Harmonics::new(p, &ripple, &cogging);
            for theta in [0.0, 0.3, -2.0, 123.456, -987.6] {
                let anchor = hs.anchor(theta);
                let got = hs.derivatives_at_anchor(&anchor);
                let (r, c) = hs.at_anchor(&anchor);
                assert_eq!(got[0], [r, c], "value at {theta}");
                for (k, got) in got.iter().enumerate() {
                    let term = |hs: &[Harmonic], scale: u32| -> (f64, f64) {
                        hs.iter().fold((0.0, 0.0), |(v, m), h| {
                            let w = f64::from(h.order * scale);
                            let phase = w * theta + k as f64 * std::f64::consts::FRAC_PI_2;
                            let x = w.powi(k as i32) * (h.cos * phase.cos() + h.sin * phase.sin());
                            (v + x, m.max(w.powi(k as i32) * h.cos.hypot(h.sin)))
                        })
                    };
                    for (j, (want, size)) in [term(&ripple, p), term(&cogging, 1)]
                        .into_iter()
                        .enumerate()
                    {
                        let tol = 1e-13 * size * (1.0 + theta.abs());
                        assert!(
                            (got[j] - want).abs() <= tol,
                            "p {p}, θ {theta}, d^{k}: {} vs {want}",
                            got[j]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn small_sin_cos_is_accurate_over_its_range() {
        let n = 20_000;
        // Over the whole range, then densely across the switch between the two degrees.
        let range = (-n..=n).map(|i| Harmonics::NEAR * f64::from(i) / f64::from(n));
        let switch = (-n..=n).map(|i| (1.0 + 1e-3 * f64::from(i) / f64::from(n)) / 32.0);
        for x in range.chain(switch) {
            let (s, c) = small_sin_cos(x);
            assert!(
                (s - x.sin()).abs() <= 2.0 * f64::EPSILON * x.abs(),
                "sin {x}"
            );
            assert!((c - x.cos()).abs() <= 2.0 * f64::EPSILON, "cos {x}");
        }
    }

    #[test]
    fn tanh_is_one_past_the_saturation_threshold() {
        for x in [TANH_SATURATED, 19.5, 21.9, 22.0, 30.0, 1e3] {
            assert_eq!(x.tanh(), 1.0, "tanh({x})");
            assert_eq!((-x).tanh(), -1.0, "tanh(-{x})");
        }
        // Just below it tanh is still under 1, so the threshold is not far too low.
        assert!(18.5f64.tanh() < 1.0);
    }
}
