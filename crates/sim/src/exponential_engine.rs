//! The exponential engine: the linear chain propagated exactly, the actuator's nonlinear
//! terms (ripple, cogging, Coulomb friction) and the contact stops treated as an input
//! over each substep.
//!
//! Split the plant as `ẋ = A x + B w + G g(x, w)`: `A`, `B` are the plant with every
//! nonlinear term removed (the exact engine's matrices), `g` holds the nonlinear torques,
//! one per *channel* (the motor, each mass with a contact stop), and column `c` of `G`
//! is `e_{N + dof_c} / J_{dof_c}` (the torque enters that mass's acceleration only).
//! Over a substep `h` with the inputs held, the fourth-order exponential Runge-Kutta
//! scheme of Cox & Matthews (2002, "ETDRK4"), with `E(τ) x = e^{Aτ} x + τ φ₁(Aτ) B w` the
//! exact linear flow over `τ` (inputs included), is
//!
//! ```text
//! a      = E(h/2) x + Q g(x)                       Q = (h/2) φ₁(Ah/2) G
//! b      = E(h/2) x + Q g(a)
//! c      = E(h/2) a + Q (2 g(b) − g(x))
//! x_next = E(h) x + F₁ g(x) + F₂ (g(a) + g(b)) + F₃ g(c)
//! F₁ = h (φ₁ − 3φ₂ + 4φ₃)(Ah) G,  F₂ = 2h (φ₂ − 2φ₃)(Ah) G,  F₃ = h (4φ₃ − φ₂)(Ah) G
//! φ₁(z) = (e^z − 1)/z,  φ₂(z) = (e^z − 1 − z)/z²,  φ₃(z) = (e^z − 1 − z − z²/2)/z³
//! ```
//!
//! Every matrix comes from two matrix exponentials of augmented matrices (computed once).
//! `g` depends only on the channels' own angle, velocity (and the current, with a current
//! loop), so the stages `a`, `b`, `c` are computed on those few rows alone; only `x_next`
//! is a full `d × d` mat-vec (`d = 2N`, or `2N + 1` with a current loop). The linear part
//! is exact for any `h`, so the chain's fast modes do not limit the step: only the
//! nonlinear terms do. The local error is `O(h⁵)` in the nonlinear terms' time derivatives
//! (global `O(h⁴)`; `tests/engines_agree.rs` measures the order), zero when `g` is
//! constant; with `g = 0` the engine *is* the exact engine. Cost per substep: one dense
//! mat-vec and four evaluations of `g`, against RK4's four evaluations of the whole
//! derivative.
//!
//! Substeps. The base count is `⌈L dt / EXPONENTIAL_LAMBDA_H⌉`, `L` the fastest rate of
//! the nonlinear terms alone at their stiffest (the Coulomb slope at zero speed over `J_m`,
//! `√(cogging slope / J_m)`, for a stop `√(k_c / J)` and `c_c / J`): the explicit treatment
//! of `g` stays stable. Under [`Substeps::Auto`](crate::Substeps::Auto) each sample then takes
//! the fewest of `base·2^k` substeps (all precomputed, up to `MAX_AUTO_SUBSTEPS`) such that,
//! at the motor speed and acceleration at the start of the sample,
//!
//! - the fastest ripple or cogging harmonic advances at most [`EXPONENTIAL_PHASE_STEP`] rad
//!   per substep (its frequency is `p·h·|ω_m|`, unknown before the run), and
//! - while the speed is within [`COULOMB_BAND`] `ω_s` of zero, the Coulomb term's argument
//!   `ω/ω_s` changes by at most [`EXPONENTIAL_COULOMB_STEP`] per substep.
//!
//! A fixed count ([`Substeps::Fixed`](crate::Substeps::Fixed)) is used as given.
//!
//! Rounding: without a spring to ground, turning every angle by the same amount leaves the
//! linear part unchanged, so each substep propagates the angles relative to the motor's and
//! adds the motor angle back. A spinning rotor's absolute angle (hundreds of rad) would
//! otherwise meet the rounding of `Φ`'s entries at every substep.
//!
//! Accuracy (`tests/engines_agree.rs`, `tests/engines_on_scenarios.rs`): fourth order (the
//! error ratio for a halved substep is 16.1); on every shipped phase that is not
//! chaotic, within 1e-8 rad of RK4 at 16 substeps (at most 8.0e-9). Contact stops have a
//! kink where no fixed-step method keeps its order. Through one, the engine is as far from
//! fine RK4 as RK4 at its own automatic substeps is (both 2.8e-4 rad in the test).
//!
//! Cost (crate README, benchmark): 283 ns against RK4's 207 ns per 10 kHz sample on the
//! paper plant (one substep each); at 1 kHz 482 ns against 1.07 µs, RK4 taking 6
//! substeps. [`EngineChoice::Auto`](crate::EngineChoice::Auto) keeps RK4 (the crate
//! README says why); this engine is chosen explicitly.

use nalgebra::DMatrix;

use crate::engine::{Engine, EngineKind, MAX_AUTO_SUBSTEPS, integrated_len, linear_matrices};
use crate::plant::{Anchor, Contact, Plant, SampleStart};

/// Target `L h` of the automatic substep choice (see the module docs).
pub const EXPONENTIAL_LAMBDA_H: f64 = 0.25;
/// Largest phase advance (rad) of the fastest ripple or cogging harmonic per substep under
/// automatic substeps, at the motor's speed at the start of the sample.
pub const EXPONENTIAL_PHASE_STEP: f64 = 0.1;
/// Largest change of the Coulomb friction's argument `ω/ω_s` per substep under automatic
/// substeps, while the motor speed is within [`COULOMB_BAND`] `ω_s` of zero (beyond it,
/// `tanh` is flat to 1e-3).
pub const EXPONENTIAL_COULOMB_STEP: f64 = 0.1;
/// Half-width, in units of `ω_s`, of the speed band where the Coulomb term is steep.
pub const COULOMB_BAND: f64 = 4.0;

/// A nonlinear torque channel: the degree of freedom it acts on, what acts there, and
/// where its inputs sit among the stage rows.
#[derive(Debug, Clone)]
struct Channel {
    /// Degree of freedom (0 = motor).
    dof: usize,
    /// The actuator's nonlinear torque (motor channel only).
    actuator: bool,
    /// The contact stops on this dof.
    contacts: Vec<Contact>,
    /// Indices into the stage rows of this dof's angle and velocity, and of the current
    /// (motor channel with a current loop).
    angle: usize,
    velocity: usize,
    current: Option<usize>,
}

/// The matrices of one substep length (module docs), column-major; `r` = stage rows,
/// `c` = channels, `m` = inputs.
#[derive(Debug, Clone)]
struct Level {
    /// Substeps per control sample.
    substeps: u32,
    /// `e^{Ah}` (d × d) and `h φ₁(Ah) B` (d × m).
    phi: Vec<f64>,
    gamma: Vec<f64>,
    /// Rows of `e^{Ah/2}` (r × d) and of `(h/2) φ₁(Ah/2) B` (r × m).
    phi_half: Vec<f64>,
    gamma_half: Vec<f64>,
    /// Rows of `Q` and of `e^{Ah/2} Q` (r × c).
    q: Vec<f64>,
    phi_q: Vec<f64>,
    /// `F₁`, `F₂`, `F₃` (d × c).
    f1: Vec<f64>,
    f2: Vec<f64>,
    f3: Vec<f64>,
}

/// ETDRK4 with the exact linear part; see the module docs.
#[derive(Debug, Clone)]
pub struct ExponentialEngine {
    plant: Plant,
    d: usize,
    /// Substep lengths, fewest substeps first: one level for fixed substeps; the automatic
    /// count and its doublings up to [`MAX_AUTO_SUBSTEPS`] otherwise.
    levels: Vec<Level>,
    /// Rad of ripple/cogging phase per rad of motor angle (`p·max ripple order`, `max
    /// cogging order`); 0 when the substeps are fixed or nothing rotates with the angle.
    phase_rate: f64,
    /// `1/ω_s` when the substeps adapt to the Coulomb term, else 0.
    coulomb_rate: f64,
    /// The motor acceleration's row of `[A, B]` (d + m), for the substep choice.
    acc_row: Vec<f64>,
    /// True when the linear part is unchanged by turning every angle by the same amount
    /// (no spring to ground): the angles are then propagated relative to the motor's.
    shift_invariant: bool,
    dt: f64,
    channels: Vec<Channel>,
    /// The state rows the stages need (each channel's angle, velocity, current).
    rows: Vec<usize>,
    input_dofs: Vec<usize>,
    // Scratch.
    w: Vec<f64>,
    lin: Vec<f64>,
    half: Vec<f64>,
    stage: Vec<f64>,
    g0: Vec<f64>,
    ga: Vec<f64>,
    gb: Vec<f64>,
    gc: Vec<f64>,
    /// The actuator harmonics' anchor and the stage row value it was taken at.
    anchor: (Anchor, f64),
}

/// The plant with every nonlinear term removed (ripple, cogging, Coulomb, contacts).
fn linear_part(plant: &Plant) -> Plant {
    let mut lin = plant.clone();
    lin.ripple.clear();
    lin.cogging.clear();
    lin.harmonics = crate::plant::Harmonics::default();
    lin.coulomb = 0.0;
    lin.contacts.clear();
    lin
}

/// The nonlinear channels of `plant` (the motor when its actuator is nonlinear, then every
/// dof with a contact stop, in dof order) and the stage rows they read.
fn channels(plant: &Plant) -> (Vec<Channel>, Vec<usize>) {
    let nd = plant.dofs();
    let mut dofs: Vec<(usize, bool)> = Vec::new();
    if !plant.ripple.is_empty() || !plant.cogging.is_empty() || plant.coulomb != 0.0 {
        dofs.push((0, true));
    }
    let mut stops: Vec<usize> = plant.contacts.iter().map(|c| c.dof).collect();
    stops.sort_unstable();
    stops.dedup();
    dofs.extend(stops.into_iter().map(|d| (d, false)));
    let mut rows = Vec::new();
    let channels = dofs
        .into_iter()
        .map(|(dof, actuator)| {
            let angle = rows.len();
            rows.extend([dof, nd + dof]);
            let current = (actuator && plant.current_loop.is_some()).then(|| {
                rows.push(2 * nd);
                angle + 2
            });
            Channel {
                dof,
                actuator,
                contacts: plant
                    .contacts
                    .iter()
                    .filter(|c| c.dof == dof)
                    .copied()
                    .collect(),
                angle,
                velocity: angle + 1,
                current,
            }
        })
        .collect();
    (channels, rows)
}

/// Fastest rate (1/s) of the nonlinear terms alone at their stiffest: the `L` of the
/// module docs. Zero for a linear plant.
pub(crate) fn nonlinear_rate(plant: &Plant) -> f64 {
    let (k_cog, b_coul) = plant.nonlinear_slopes();
    let jm = plant.inertia[0];
    let mut rate = (b_coul / jm).max((k_cog / jm).sqrt());
    for c in &plant.contacts {
        let j = plant.inertia[c.dof];
        rate = rate.max((c.stiffness / j).sqrt()).max(c.damping / j);
    }
    rate
}

/// `exp` of `[[τA, τB, τG, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, I, 0], [0, 0, 0, 0, I], [0; 5]]`:
/// its top block row is `[e^{Aτ}, τφ₁(Aτ)B, τφ₁(Aτ)G, τφ₂(Aτ)G, τφ₃(Aτ)G]` (d rows).
fn phi_blocks(a: &DMatrix<f64>, b: &DMatrix<f64>, g: &DMatrix<f64>, tau: f64) -> DMatrix<f64> {
    let (d, m, c) = (a.nrows(), b.ncols(), g.ncols());
    let size = d + m + 3 * c;
    let mut aug = DMatrix::zeros(size, size);
    aug.view_mut((0, 0), (d, d)).copy_from(&(a * tau));
    aug.view_mut((0, d), (d, m)).copy_from(&(b * tau));
    aug.view_mut((0, d + m), (d, c)).copy_from(&(g * tau));
    for k in 0..c {
        aug[(d + m + k, d + m + c + k)] = 1.0;
        aug[(d + m + c + k, d + m + 2 * c + k)] = 1.0;
    }
    aug.exp().rows(0, d).into_owned()
}

/// Column-major copy of `rows` × columns `col0..col0 + cols` of `e`.
fn block(e: &DMatrix<f64>, rows: &[usize], col0: usize, cols: usize) -> Vec<f64> {
    let r = rows.len();
    (0..r * cols)
        .map(|i| e[(rows[i % r], col0 + i / r)])
        .collect()
}

impl Level {
    /// The matrices for `substeps` substeps of `dt`.
    fn new(
        (a, b, g): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
        rows: &[usize],
        dt: f64,
        substeps: u32,
    ) -> Self {
        let h = dt / f64::from(substeps);
        let (d, m, c) = (a.nrows(), b.ncols(), g.ncols());
        let full = phi_blocks(a, b, g, h);
        let half = phi_blocks(a, b, g, 0.5 * h);
        let all: Vec<usize> = (0..d).collect();
        let (p1, p2, p3) = (d + m, d + m + c, d + m + 2 * c);
        let cols = |e: &DMatrix<f64>, col0: usize| e.columns(col0, c).into_owned();
        let (phi1, phi2, phi3) = (cols(&full, p1), cols(&full, p2), cols(&full, p3));
        let f1 = &phi1 - &phi2 * 3.0 + &phi3 * 4.0;
        let f2 = (&phi2 - &phi3 * 2.0) * 2.0;
        let f3 = &phi3 * 4.0 - &phi2;
        let q = cols(&half, p1);
        let phi_q = half.columns(0, d) * &q;
        Self {
            substeps,
            phi: block(&full, &all, 0, d),
            gamma: block(&full, &all, d, m),
            phi_half: block(&half, rows, 0, d),
            gamma_half: block(&half, rows, d, m),
            q: block(&q, rows, 0, c),
            phi_q: block(&phi_q, rows, 0, c),
            f1: block(&f1, &all, 0, c),
            f2: block(&f2, &all, 0, c),
            f3: block(&f3, &all, 0, c),
        }
    }
}

impl ExponentialEngine {
    /// Discretises `plant` for `substeps` substeps per sample period `dt`; the signal
    /// torques act on `input_dofs`. `adaptive` (automatic substeps): each sample takes the
    /// fewest of `substeps·2^k` substeps that keep the ripple's and the cogging's phase
    /// advance per substep within [`EXPONENTIAL_PHASE_STEP`] at the motor's speed.
    pub(crate) fn new(
        plant: Plant,
        dt: f64,
        substeps: u32,
        adaptive: bool,
        input_dofs: Vec<usize>,
    ) -> Self {
        let (a, b) = linear_matrices(&linear_part(&plant), &input_dofs);
        let d = integrated_len(&plant);
        let m = b.ncols();
        let nd = plant.dofs();
        let (channels, rows) = channels(&plant);
        let c = channels.len();
        let mut g = DMatrix::zeros(d, c);
        for (k, ch) in channels.iter().enumerate() {
            g[(nd + ch.dof, k)] = plant.inv_inertia[ch.dof];
        }
        let max_order = |h: &[crate::params::Harmonic]| {
            h.iter().map(|h| f64::from(h.order)).fold(0.0, f64::max)
        };
        let phase_rate = if adaptive {
            (plant.pole_pairs * max_order(&plant.ripple)).max(max_order(&plant.cogging))
        } else {
            0.0
        };
        let coulomb_rate = if adaptive && plant.coulomb != 0.0 {
            1.0 / plant.coulomb_scale
        } else {
            0.0
        };
        let acc_row = (0..d)
            .map(|j| a[(nd, j)])
            .chain((0..m).map(|j| b[(nd, j)]))
            .collect();
        // A · (1 on every angle): zero (to rounding) without a spring to ground.
        let scale = a.amax().max(f64::MIN_POSITIVE);
        let shift_invariant =
            (0..d).all(|r| (0..nd).map(|j| a[(r, j)]).sum::<f64>().abs() <= 1e-12 * scale);
        // The automatic ladder: substeps, 2·substeps, 4·substeps, ... up to the cap.
        let adapts = phase_rate > 0.0 || coulomb_rate > 0.0;
        let counts: Vec<u32> = std::iter::successors(Some(u64::from(substeps)), |s| Some(s * 2))
            .take_while(|&s| s == u64::from(substeps) || (adapts && s <= MAX_AUTO_SUBSTEPS))
            .map(|s| s as u32)
            .collect();
        let levels = counts
            .into_iter()
            .map(|s| Level::new((&a, &b, &g), &rows, dt, s))
            .collect();
        let r = rows.len();
        Self {
            levels,
            phase_rate,
            coulomb_rate,
            acc_row,
            shift_invariant,
            dt,
            d,
            input_dofs,
            w: vec![0.0; m],
            lin: vec![0.0; d],
            half: vec![0.0; r],
            stage: vec![0.0; r],
            g0: vec![0.0; c],
            ga: vec![0.0; c],
            gb: vec![0.0; c],
            gc: vec![0.0; c],
            anchor: (plant.harmonics.anchor(0.0), 0.0),
            channels,
            rows,
            plant,
        }
    }

    /// Takes the anchor of the actuator's harmonics at the stage rows `s` (angles `shift`
    /// below the plant's): the stages of a substep evaluate them by a small turn from it.
    #[inline]
    fn anchor(plant: &Plant, channels: &[Channel], s: &[f64], shift: f64) -> (Anchor, f64) {
        let rel = channels
            .first()
            .filter(|ch| ch.actuator)
            .map_or(0.0, |ch| s[ch.angle]);
        (plant.harmonics.anchor(rel + shift), rel)
    }

    /// The nonlinear torques `g` (N·m), one per channel, from the stage rows `s` whose
    /// angles are `shift` below the plant's. The actuator's harmonics are evaluated from
    /// `anchor` (its [`Anchor`] and the stage row value it was taken at).
    #[inline]
    fn nonlinear(
        plant: &Plant,
        channels: &[Channel],
        (s, shift): (&[f64], f64),
        u: f64,
        anchor: &(Anchor, f64),
        g: &mut [f64],
    ) {
        for (out, ch) in g.iter_mut().zip(channels) {
            let (theta, omega) = (s[ch.angle] + shift, s[ch.velocity]);
            let mut t = 0.0;
            if ch.actuator {
                let i = ch.current.map_or(u, |k| s[k]);
                t += plant.motor_torque_nonlinear_near(
                    i,
                    theta,
                    (&anchor.0, s[ch.angle] - anchor.1),
                );
                if plant.coulomb != 0.0 {
                    t -= plant.coulomb_friction(omega);
                }
            }
            for c in &ch.contacts {
                t += c.torque(theta, omega);
            }
            *out = t;
        }
    }

    /// [`ExponentialEngine::nonlinear`] at the sample's start state (stage rows `s`, no
    /// shift), the actuator's terms taken from `start` (evaluated for the truth).
    #[inline]
    fn nonlinear_at_start(
        plant: &Plant,
        channels: &[Channel],
        s: &[f64],
        u: f64,
        start: &SampleStart,
        g: &mut [f64],
    ) {
        let [ripple, cogging, coulomb] = start.terms;
        for (out, ch) in g.iter_mut().zip(channels) {
            let (theta, omega) = (s[ch.angle], s[ch.velocity]);
            let mut t = 0.0;
            if ch.actuator {
                if !plant.harmonics.is_empty() {
                    let i = ch.current.map_or(u, |k| s[k]);
                    t += plant.torque_constant * i * ripple + cogging;
                }
                if plant.coulomb != 0.0 {
                    t -= coulomb;
                }
            }
            for c in &ch.contacts {
                t += c.torque(theta, omega);
            }
            *out = t;
        }
    }
}

/// `out += Σ_c cols[c] v[c]` over column-major `cols` (out.len() × v.len()).
#[inline]
fn add_columns(out: &mut [f64], cols: &[f64], v: &[f64]) {
    let d = out.len();
    for (c, &vc) in v.iter().enumerate() {
        for (o, p) in out.iter_mut().zip(&cols[c * d..(c + 1) * d]) {
            *o += p * vc;
        }
    }
}

impl Engine for ExponentialEngine {
    fn kind(&self) -> EngineKind {
        EngineKind::Exponential {
            substeps: self.levels[0].substeps,
        }
    }

    fn advance(&mut self, x: &mut [f64], u: f64, ext: &[f64], start: &SampleStart) {
        let d = self.d;
        self.w[0] = u;
        for (c, &dof) in self.input_dofs.iter().enumerate() {
            self.w[c + 1] = ext[dof];
        }
        // g(x) at the start of the sample, then the substep length (module docs).
        let (p, ch) = (&self.plant, &self.channels);
        for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
            *s = x[r];
        }
        self.anchor = (start.anchor, start.theta);
        Self::nonlinear_at_start(p, ch, &self.stage, u, start, &mut self.g0);
        let nd = p.dofs();
        let level = if self.levels.len() > 1 {
            let (row_x, row_w) = self.acc_row.split_at(d);
            let mut acc: f64 = row_x.iter().zip(&x[..d]).map(|(a, x)| a * x).sum();
            acc += row_w.iter().zip(&self.w).map(|(b, w)| b * w).sum::<f64>();
            if ch[0].actuator {
                acc += self.g0[0] * p.inv_inertia[0];
            }
            let change = acc.abs() * self.dt;
            let speed = x[nd].abs() + change;
            // Substeps for the ripple's phase advance at the sample's fastest speed, and for
            // the Coulomb argument's change while the speed is in the steep band.
            let mut needed = self.phase_rate * speed * self.dt / EXPONENTIAL_PHASE_STEP;
            if x[nd].abs() < COULOMB_BAND * p.coulomb_scale + change {
                needed = needed.max(self.coulomb_rate * change / EXPONENTIAL_COULOMB_STEP);
            }
            self.levels
                .iter()
                .find(|l| f64::from(l.substeps) >= needed)
                .unwrap_or(&self.levels[self.levels.len() - 1])
        } else {
            &self.levels[0]
        };
        for step in 0..level.substeps {
            // Propagate the angles relative to the motor's (module docs: rounding).
            let shift = if self.shift_invariant { x[0] } else { 0.0 };
            for v in &mut x[..nd] {
                *v -= shift;
            }
            if step == 0 {
                // The sample's anchor, taken before the shift: its row value in the
                // shifted frame (later substeps take theirs in it).
                self.anchor.1 -= shift;
            }
            // The exact linear flows: E(h) x in full, E(h/2) x on the stage rows.
            self.lin.fill(0.0);
            add_columns(&mut self.lin, &level.phi, &x[..d]);
            add_columns(&mut self.lin, &level.gamma, &self.w);
            self.half.fill(0.0);
            add_columns(&mut self.half, &level.phi_half, &x[..d]);
            add_columns(&mut self.half, &level.gamma_half, &self.w);
            // g(x) (already evaluated for the first substep), then the stages a, b, c on
            // the stage rows.
            if step > 0 {
                for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
                    *s = x[r];
                }
                self.anchor = Self::anchor(p, ch, &self.stage, shift);
                Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.g0);
            }
            self.stage.copy_from_slice(&self.half);
            add_columns(&mut self.stage, &level.q, &self.g0);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.ga);
            self.stage.copy_from_slice(&self.half);
            add_columns(&mut self.stage, &level.q, &self.ga);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.gb);
            // c = E(h) x + e^{Ah/2} Q g(x) + Q (2 g(b) − g(x)) on the stage rows.
            for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
                *s = self.lin[r];
            }
            add_columns(&mut self.stage, &level.phi_q, &self.g0);
            for (gc, (gb, g0)) in self.gc.iter_mut().zip(self.gb.iter().zip(&self.g0)) {
                *gc = 2.0 * gb - g0;
            }
            add_columns(&mut self.stage, &level.q, &self.gc);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.gc);
            // x_next = E(h) x + F₁ g(x) + F₂ (g(a) + g(b)) + F₃ g(c).
            for (ga, gb) in self.ga.iter_mut().zip(&self.gb) {
                *ga += gb;
            }
            x[..d].copy_from_slice(&self.lin);
            add_columns(&mut x[..d], &level.f1, &self.g0);
            add_columns(&mut x[..d], &level.f2, &self.ga);
            add_columns(&mut x[..d], &level.f3, &self.gc);
            for v in &mut x[..nd] {
                *v += shift;
            }
        }
    }
}
