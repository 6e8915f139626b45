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
//! derivative; the Taylor path below evaluates `g` once.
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
//! - while the speed is within [`COULOMB_BAND`] `ω_s` of zero ([`TAYLOR_COULOMB_BAND`] for
//!   a plant the Taylor path serves), the Coulomb term's argument `ω/ω_s` changes by at
//!   most [`EXPONENTIAL_COULOMB_STEP`] per substep.
//!
//! A fixed count ([`Substeps::Fixed`](crate::Substeps::Fixed)) is used as given.
//!
//! **The Taylor path.** When the actuator is the plant's one nonlinear channel (no contact
//! stop, no current loop, harmonics on one base angle: the paper's plant), `g` varies over
//! a substep only through the motor's own motion, and every time derivative of it is known
//! at the substep's start: those of the motor angle are its speed and accelerations,
//! `ω⁽ᵏ⁾ = e_ωᵀAᵏ⁻¹(A x + B w) + Σ_{j<k} e_ωᵀA^{k−1−j}G g⁽ʲ⁾` (rows precomputed), the
//! harmonics' derivatives in the angle are closed forms, and those of `τ_c tanh(ω/ω_s)`
//! polynomials in the tanh. With `g` and its first four time derivatives (Faà di Bruno's
//! formula), the forcing's Taylor polynomial is integrated exactly against the linear flow:
//!
//! ```text
//! x_next = E(h) x + Σ_{k=0..4} h^k · hφ_{k+1}(Ah) G g⁽ᵏ⁾
//! ```
//!
//! One evaluation of `g` per substep (on the first, the sample's own, taken for the truth)
//! and no stages: three small mat-vecs and about sixty flops. Its error is the polynomial's
//! remainder, `O(h⁶)` per substep (fifth order; `tests/engines_agree.rs` measures 31× per
//! halved substep). The polynomial follows the chain's motion through `ω⁽ᵏ⁾` as a Taylor
//! series does, so a substep length takes this path only where `|λ|max h ≤`
//! [`AUTO_LAMBDA_H`], RK4's own rule (`|λ|max` of
//! `fastest_rate`): on the paper plant every level at 10 kHz, from 8 substeps on at 1 kHz.
//! Other levels, and every other plant, take ETDRK4. The polynomial extrapolates, so the
//! substep rules below guard it under fixed substeps too: a sample whose fixed substep is
//! too long for them takes ETDRK4. It reaches `tanh` only through its
//! derivatives at the start, still 1e-3 to 1e-2 (in units of `τ_c/ω_sᵏ`) at 4 `ω_s`, so on this plant the Coulomb
//! rule above holds within [`TAYLOR_COULOMB_BAND`] (8 `ω_s`) instead of [`COULOMB_BAND`].
//! [`EngineChoice::Auto`](crate::EngineChoice::Auto) takes this engine where the Taylor
//! path serves the whole sample period (RK4 would take one substep there).
//!
//! Rounding: without a spring to ground, turning every angle by the same amount leaves the
//! linear part unchanged, so each substep propagates the angles relative to the motor's and
//! adds the motor angle back. A spinning rotor's absolute angle (hundreds of rad) would
//! otherwise meet the rounding of `Φ`'s entries at every substep. Both paths store
//! `e^{Ah} − I` rather than `e^{Ah}` (`flow_less_identity`) and add the state back: the
//! stored `e^{Ah}` held a rotor's slow viscous decay `1 − e^{−bh}` in the digits left beside
//! the 1, a fixed relative error of `1e-16/(bh)` in the decay rate that every substep
//! repeated (the unloaded actuator under its identification input at 1 kHz: 1.1e-9 rad
//! from fine RK4 at 128 fixed substeps before, 1.5e-10 now). Open: under a constant
//! current that spins it to 100 rad/s, the error still grows with the substep count
//! (8.5e-10 rad at 8 substeps, 5.6e-9 at 128), on both paths.
//!
//! Accuracy (`tests/engines_agree.rs`, `tests/engines_on_scenarios.rs`): ETDRK4 is fourth
//! order (error ratio 16.1 for a halved substep), the Taylor path fifth (31). Against RK4
//! at 16 substeps: every paper scenario's phase within 2.4e-10 rad (10 kHz, the Taylor
//! path), the unloaded actuator's 1 kHz phases within 8.5e-10, the lab scenarios' 1 kHz
//! main runs (ETDRK4) within 6.8e-9 but two at 1.5e-8 (`lab_torque_noise`,
//! `lab_torque_step`). Contact stops have a kink where no fixed-step method keeps its
//! order. Through one, the engine is as far from fine RK4 as RK4 at its own automatic
//! substeps is (both 2.8e-4 rad in the test).
//!
//! Cost (crate README, benchmark; this machine, 2026-12-24, shared and noisy): the paper
//! plant at 10 kHz 169 ns per sample on the Taylor path against RK4's 189 ns (one substep
//! each; the linear exact engine 91 ns in the same run); at 1 kHz 430 ns (ETDRK4, one
//! substep) against 952 ns (RK4, six).

use nalgebra::DMatrix;

use crate::engine::{
    AUTO_LAMBDA_H, Engine, EngineKind, MAX_AUTO_SUBSTEPS, fastest_rate, integrated_len,
    linear_matrices,
};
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
/// [`COULOMB_BAND`] for a plant the Taylor path serves (module docs): its polynomial in
/// time reaches `tanh` only through its derivatives at the substep's start, which are
/// still 1e-3 to 1e-2 (in units of `τ_c/ω_sᵏ`, first to fourth) at 4 `ω_s`, below 4e-6 at 8.
pub const TAYLOR_COULOMB_BAND: f64 = 8.0;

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
    /// `[e^{Ah} − I, h φ₁(Ah) B]` (d × (d + m)): the exact linear flow of `[x; w]` is `x`
    /// plus this times `[x; w]` (see [`flow_less_identity`]).
    flow: Vec<f64>,
    /// Rows of `[e^{Ah/2} − I, (h/2) φ₁(Ah/2) B]` (r × (d + m)).
    flow_half: Vec<f64>,
    /// Rows of `Q` and of `e^{Ah/2} Q` (r × c).
    q: Vec<f64>,
    phi_q: Vec<f64>,
    /// `[F₁, F₂, F₃]` (d × 3c).
    f: Vec<f64>,
    /// The Taylor path's `[hφ₁(Ah)G, h²φ₂(Ah)G, …, h⁵φ₅(Ah)G]` (d × 5, one channel), what
    /// `g` and its first four time derivatives multiply; empty on the ETDRK4 path.
    taylor: Vec<f64>,
}

/// Terms of the Taylor path's polynomial in time: `g` and its first four derivatives.
const TAYLOR_TERMS: usize = 5;

/// The Taylor path's constants (module docs): the motor acceleration and its first three
/// time derivatives, `ω⁽ᵏ⁺¹⁾ = rows[k]·[x; w] + Σ_{j ≤ k} gain[k − j] g⁽ʲ⁾` for k = 0..3.
#[derive(Debug, Clone)]
struct Taylor {
    /// The rows `e_ωᵀ Aᵏ [A, B]` for k = 0..3 (`e_ω` picks the motor velocity's row), as a
    /// column-major 4 × (d + m) matrix.
    rows: Vec<f64>,
    /// `e_ωᵀ Aᵏ G` for k = 0..3 (1/(kg·m²·sᵏ)).
    gain: [f64; 4],
    /// `1/τ_c` (0 without Coulomb friction) and `τ_c/ω_sᵏ` for k = 1..4.
    inv_coulomb: f64,
    coulomb_scales: [f64; 4],
}

impl Taylor {
    /// The constants for `plant` (linear part `a`, `b`; channel column `g`), or `None` when
    /// the Taylor path does not apply: it needs the actuator as the only nonlinear channel,
    /// without a current loop, and its harmonics by one base angle.
    fn new(
        plant: &Plant,
        channels: &[Channel],
        (a, b, g): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    ) -> Option<Self> {
        if !taylor_applies(plant) {
            return None;
        }
        debug_assert!(matches!(channels, [ch] if ch.actuator));
        let (d, m) = (a.nrows(), b.ncols());
        let mut ab = DMatrix::zeros(d, d + m);
        ab.view_mut((0, 0), (d, d)).copy_from(a);
        ab.view_mut((0, d), (d, m)).copy_from(b);
        let nd = plant.dofs();
        let mut e = DMatrix::zeros(1, d);
        e[(0, nd)] = 1.0;
        let mut rows = DMatrix::zeros(4, d + m);
        let mut gain = [0.0; 4];
        for k in 0..4 {
            rows.row_mut(k).copy_from(&(&e * &ab));
            gain[k] = (&e * g)[(0, 0)];
            e = &e * a;
        }
        let rows = rows.as_slice().to_vec();
        Some(Self {
            rows,
            gain,
            inv_coulomb: if plant.coulomb != 0.0 {
                1.0 / plant.coulomb
            } else {
                0.0
            },
            coulomb_scales: [1, 2, 3, 4].map(|k| plant.coulomb / plant.coulomb_scale.powi(k)),
        })
    }
}

/// True when the Taylor path (module docs) can serve `plant`: its actuator is its one
/// nonlinear channel (ripple, cogging or Coulomb friction; no contact stop), without a
/// current loop, and its harmonics share a base angle (no direct sum).
pub(crate) fn taylor_applies(plant: &Plant) -> bool {
    let actuator = !plant.ripple.is_empty() || !plant.cogging.is_empty() || plant.coulomb != 0.0;
    actuator
        && plant.contacts.is_empty()
        && plant.current_loop.is_none()
        && !plant.harmonics.is_direct()
}

/// A level of the substep ladder: its substeps, whether it takes the Taylor path (its
/// substep is short enough, module docs), and its matrices once a sample has taken it
/// (most runs take one or two of the ladder's levels, and each costs a few matrix
/// exponentials).
#[derive(Debug, Clone)]
struct Rung {
    substeps: u32,
    taylor: bool,
    level: Option<Level>,
}

/// ETDRK4 with the exact linear part; see the module docs.
///
/// `D` is the integrated state's length when fixed at compile time (`exponential` builds
/// one for every chain up to [`crate::engine::EXACT_MAX_MASSES`] masses: the dense mat-vecs are then
/// unrolled), 0 for any. Both give the same numbers.
#[derive(Debug, Clone)]
pub struct ExponentialEngine<const D: usize = 0> {
    plant: Plant,
    d: usize,
    /// Substep lengths, fewest substeps first: one level for fixed substeps; the automatic
    /// count and its doublings up to [`MAX_AUTO_SUBSTEPS`] otherwise. A level's matrices
    /// are built on the first sample that takes it ([`Rung`]).
    levels: Vec<Rung>,
    /// The linear part `A`, `B` and the channels' columns `G`, for the levels not built yet.
    linear: (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
    /// Substeps the ripple's phase rule needs per rad/s of motor speed,
    /// `phase_rate · dt / EXPONENTIAL_PHASE_STEP` (`phase_rate`: rad of ripple/cogging phase
    /// per rad of motor angle, `p·max ripple order` or `max cogging order`), and the Coulomb
    /// rule per rad/s of speed change over the sample, `(1/ω_s) / EXPONENTIAL_COULOMB_STEP`;
    /// 0 when the term is absent. Under fixed substeps they only guard the Taylor path.
    phase_substeps: f64,
    coulomb_substeps: f64,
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
    /// `[x; w]`: the state (shifted, module docs) and the held inputs.
    xw: Vec<f64>,
    lin: Vec<f64>,
    half: Vec<f64>,
    stage: Vec<f64>,
    /// `[g(x); g(a) + g(b); g(c)]` (3c), what `[F₁, F₂, F₃]` multiplies.
    g: Vec<f64>,
    ga: Vec<f64>,
    gb: Vec<f64>,
    /// The actuator harmonics' anchor and the stage row value it was taken at.
    anchor: (Anchor, f64),
    /// The Taylor path's constants, when the plant allows it (module docs); the levels
    /// short enough for it carry its matrix.
    taylor: Option<Taylor>,
    /// Half-width (units of `ω_s`) of the speed band where the Coulomb argument's change per
    /// substep is limited: [`COULOMB_BAND`], or [`TAYLOR_COULOMB_BAND`] for a plant the
    /// Taylor path serves.
    coulomb_band: f64,
    /// Takes the Taylor path on its levels whatever the substep rules say (the unit test
    /// of its order only; always false otherwise).
    unguarded: bool,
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

/// `exp` of `[[τA, τB, τG, 0, …], [0, 0, 0, 0, …], [0, 0, 0, I, 0, …], …, [0; …]]` with
/// `orders` blocks of `G`'s width after `B` (a chain of identities between them): its top
/// block row is `[e^{Aτ}, τφ₁(Aτ)B, τφ₁(Aτ)G, τφ₂(Aτ)G, …, τφ_orders(Aτ)G]` (d rows).
fn phi_blocks(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    g: &DMatrix<f64>,
    tau: f64,
    orders: usize,
) -> DMatrix<f64> {
    let (d, m, c) = (a.nrows(), b.ncols(), g.ncols());
    let size = d + m + orders * c;
    let mut aug = DMatrix::zeros(size, size);
    aug.view_mut((0, 0), (d, d)).copy_from(&(a * tau));
    aug.view_mut((0, d), (d, m)).copy_from(&(b * tau));
    aug.view_mut((0, d + m), (d, c)).copy_from(&(g * tau));
    for j in 1..orders {
        for k in 0..c {
            aug[(d + m + (j - 1) * c + k, d + m + j * c + k)] = 1.0;
        }
    }
    crate::expm::expm(&aug).rows(0, d).into_owned()
}

/// `blocks` ([`phi_blocks`] at `tau`) with its `e^{Aτ}` replaced by `e^{Aτ} − I`, computed
/// as `A · τφ₁(Aτ)`: its entries keep their digits. `e^{Aτ}` itself stores a slow decay
/// `1 − e^{−bτ}` (a rotor's viscous rate `b` ~1/s, τ ~10 µs) with only the digits left
/// beside the 1, a fixed relative error of `1e-16/(bτ)` in the decay rate that every
/// substep repeats (a drift that grows with the substep count).
fn flow_less_identity(a: &DMatrix<f64>, blocks: &DMatrix<f64>, tau: f64) -> DMatrix<f64> {
    let d = a.nrows();
    let mut aug = DMatrix::zeros(2 * d, 2 * d);
    aug.view_mut((0, 0), (d, d)).copy_from(&(a * tau));
    aug.view_mut((0, d), (d, d)).fill_with_identity();
    let phi1 = crate::expm::expm(&aug).view((0, d), (d, d)).into_owned() * tau;
    let mut out = blocks.clone();
    out.view_mut((0, 0), (d, d)).copy_from(&(a * phi1));
    out
}

/// Column-major copy of `rows` × columns `col0..col0 + cols` of `e`.
fn block(e: &DMatrix<f64>, rows: &[usize], col0: usize, cols: usize) -> Vec<f64> {
    let r = rows.len();
    (0..r * cols)
        .map(|i| e[(rows[i % r], col0 + i / r)])
        .collect()
}

impl Level {
    /// The matrices for `substeps` substeps of `dt` (with the Taylor path's when `taylor`).
    fn new(
        (a, b, g): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
        rows: &[usize],
        dt: f64,
        substeps: u32,
        taylor: bool,
    ) -> Self {
        let h = dt / f64::from(substeps);
        let (d, m, c) = (a.nrows(), b.ncols(), g.ncols());
        let full = phi_blocks(a, b, g, h, 3);
        let half = phi_blocks(a, b, g, 0.5 * h, 3);
        let all: Vec<usize> = (0..d).collect();
        let (p1, p2, p3) = (d + m, d + m + c, d + m + 2 * c);
        let cols = |e: &DMatrix<f64>, col0: usize| e.columns(col0, c).into_owned();
        let (phi1, phi2, phi3) = (cols(&full, p1), cols(&full, p2), cols(&full, p3));
        let f1 = &phi1 - &phi2 * 3.0 + &phi3 * 4.0;
        let f2 = (&phi2 - &phi3 * 2.0) * 2.0;
        let f3 = &phi3 * 4.0 - &phi2;
        let q = cols(&half, p1);
        let phi_q = half.columns(0, d) * &q;
        let mut f = DMatrix::zeros(d, 3 * c);
        f.columns_mut(0, c).copy_from(&f1);
        f.columns_mut(c, c).copy_from(&f2);
        f.columns_mut(2 * c, c).copy_from(&f3);
        let taylor = if taylor {
            // Column k of the top block row past [e^{Ah}, hφ₁B] is hφ_{k+1}(Ah)G; scaled by
            // h^k it multiplies the k-th time derivative of g (module docs).
            let e = phi_blocks(a, b, g, h, TAYLOR_TERMS);
            let mut t = DMatrix::zeros(d, TAYLOR_TERMS * c);
            for k in 0..TAYLOR_TERMS {
                let scale = h.powi(k as i32);
                t.columns_mut(k * c, c)
                    .copy_from(&(e.columns(d + m + k * c, c) * scale));
            }
            block(&t, &all, 0, TAYLOR_TERMS * c)
        } else {
            Vec::new()
        };
        Self {
            substeps,
            flow: block(&flow_less_identity(a, &full, h), &all, 0, d + m),
            flow_half: block(&flow_less_identity(a, &half, 0.5 * h), rows, 0, d + m),
            q: block(&q, rows, 0, c),
            phi_q: block(&phi_q, rows, 0, c),
            f: block(&f, &all, 0, 3 * c),
            taylor,
        }
    }
}

/// The exponential engine (arguments as [`ExponentialEngine::new`]), fixed-size for chains
/// of up to [`crate::engine::EXACT_MAX_MASSES`] masses.
pub(crate) fn exponential(
    plant: Plant,
    dt: f64,
    substeps: u32,
    adaptive: bool,
    input_dofs: Vec<usize>,
) -> Box<dyn Engine> {
    macro_rules! sized {
        ($($d:literal)*) => {
            match integrated_len(&plant) {
                $($d => Box::new(ExponentialEngine::<$d>::new(plant, dt, substeps, adaptive, input_dofs)),)*
                _ => Box::new(ExponentialEngine::<0>::new(plant, dt, substeps, adaptive, input_dofs)),
            }
        };
    }
    const _: () = assert!(
        2 * (crate::engine::EXACT_MAX_MASSES + 1) + 1 == 27,
        "an arm per chain"
    );
    sized!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27)
}

impl<const D: usize> ExponentialEngine<D> {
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
        assert!(D == 0 || D == d, "engine built for another chain");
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
        // The rates the substep rules read (module docs, "Substeps"); with fixed substeps
        // they only guard the Taylor path.
        let phase_rate =
            (plant.pole_pairs * max_order(&plant.ripple)).max(max_order(&plant.cogging));
        let coulomb_rate = if plant.coulomb != 0.0 {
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
        let adapts = adaptive && (phase_rate > 0.0 || coulomb_rate > 0.0);
        let counts: Vec<u32> = std::iter::successors(Some(u64::from(substeps)), |s| Some(s * 2))
            .take_while(|&s| s == u64::from(substeps) || (adapts && s <= MAX_AUTO_SUBSTEPS))
            .map(|s| s as u32)
            .collect();
        let taylor = Taylor::new(&plant, &channels, (&a, &b, &g));
        // The Taylor path's polynomial in time follows the chain's motion as RK4 does: it
        // takes a substep only where RK4's automatic rule would (module docs).
        let rate = if taylor.is_some() {
            fastest_rate(&plant)
        } else {
            0.0
        };
        let levels: Vec<Rung> = counts
            .into_iter()
            .map(|substeps| Rung {
                substeps,
                taylor: taylor.is_some() && rate * dt / f64::from(substeps) <= AUTO_LAMBDA_H,
                level: None,
            })
            .collect();
        // No level short enough: ETDRK4 throughout, without the Taylor path's start work.
        let taylor = taylor.filter(|_| levels.iter().any(|l| l.taylor));
        let r = rows.len();
        let mut engine = Self {
            levels,
            linear: (a, b, g),
            phase_substeps: phase_rate * dt / EXPONENTIAL_PHASE_STEP,
            coulomb_substeps: coulomb_rate / EXPONENTIAL_COULOMB_STEP,
            acc_row,
            shift_invariant,
            dt,
            d,
            input_dofs,
            xw: vec![0.0; d + m],
            lin: vec![0.0; d],
            half: vec![0.0; r],
            stage: vec![0.0; r],
            g: vec![0.0; 3 * c],
            ga: vec![0.0; c],
            gb: vec![0.0; c],
            anchor: (plant.harmonics.anchor(0.0), 0.0),
            channels,
            rows,
            plant,
            coulomb_band: if taylor.is_some() {
                TAYLOR_COULOMB_BAND
            } else {
                COULOMB_BAND
            },
            taylor,
            unguarded: false,
        };
        // The first level serves most samples: built now.
        engine.build(0);
        engine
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
    #[inline(always)]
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

impl<const D: usize> ExponentialEngine<D> {
    /// Substeps the sample needs at motor speed `omega` and acceleration `acc` (module
    /// docs, "Substeps"): for the ripple's phase advance at the sample's fastest speed and
    /// for the Coulomb argument's change while the speed is in the steep band.
    #[inline(always)]
    fn needed(&self, acc: f64, omega: f64) -> f64 {
        let change = acc.abs() * self.dt;
        let speed = omega.abs() + change;
        let mut needed = self.phase_substeps * speed;
        if omega.abs() < self.coulomb_band * self.plant.coulomb_scale + change {
            needed = needed.max(self.coulomb_substeps * change);
        }
        needed
    }

    /// Build level `i`'s matrices if no sample has taken it yet.
    fn build(&mut self, i: usize) {
        let rung = &mut self.levels[i];
        if rung.level.is_none() {
            let (a, b, g) = &self.linear;
            rung.level = Some(Level::new(
                (a, b, g),
                &self.rows,
                self.dt,
                rung.substeps,
                rung.taylor,
            ));
        }
    }

    /// The sample's level (index into `levels`) for `needed` substeps: the fewest that
    /// suffice, or the finest.
    #[inline(always)]
    fn level_for(&self, needed: f64) -> usize {
        if self.levels.len() == 1 {
            return 0;
        }
        self.levels
            .iter()
            .position(|l| f64::from(l.substeps) >= needed)
            .unwrap_or(self.levels.len() - 1)
    }

    /// The Taylor path (module docs) over one sample: `level`'s substeps, each
    /// `x ← E(h)[x; w] + Σ_k h^k·hφ_{k+1}(Ah)G g⁽ᵏ⁾` with `g` and its first four time
    /// derivatives at the substep's start. `self.xw[d..]` holds the inputs.
    #[inline(always)]
    /// On entry `self.xw` holds the start state with its angles relative to the motor's
    /// and the inputs, and `y0` the first substep's `rows · xw`.
    fn advance_taylor(
        &mut self,
        x: &mut [f64],
        u: f64,
        start: &SampleStart,
        level: usize,
        y0: [f64; 4],
    ) {
        let d = if D == 0 { self.d } else { D };
        let p = &self.plant;
        let t = self.taylor.as_ref().expect("the Taylor path's constants");
        let level = self.levels[level].level.as_ref().expect("a built level");
        let nd = p.dofs();
        let ku = p.torque_constant * u;
        // With the shift the motor's relative angle is 0: its column adds nothing (exactly).
        let skip = usize::from(self.shift_invariant);
        for step in 0..level.substeps {
            // The harmonics' θ-derivatives and the Coulomb friction at the substep's start:
            // the sample's own (evaluated for the truth) on the first.
            let omega = x[nd];
            let (harm, coulomb) = if step == 0 {
                let harm = if p.harmonics.is_empty() {
                    [[0.0; 2]; 5]
                } else {
                    let mut h = p.harmonics.derivatives_at_anchor(&start.anchor);
                    h[0] = [start.terms[0], start.terms[1]];
                    h
                };
                (harm, start.terms[2])
            } else {
                let harm = if p.harmonics.is_empty() {
                    [[0.0; 2]; 5]
                } else {
                    p.harmonics.derivatives_at_anchor(&p.harmonics.anchor(x[0]))
                };
                let coulomb = if p.coulomb != 0.0 {
                    p.coulomb_friction(omega)
                } else {
                    0.0
                };
                (harm, coulomb)
            };
            // The harmonic torque's θ-derivatives, k_t u R⁽ᵏ⁾ + K⁽ᵏ⁾ (u is held).
            let mut hv = [0.0; 5];
            for (h, [r, k]) in hv.iter_mut().zip(harm) {
                *h = ku * r + k;
            }
            // Coulomb friction F(ω) = τ_c tanh(ω/ω_s) and its ω-derivatives: with T = tanh,
            // S = 1 − T², d/dz T = S, S (−2T), S (6T² − 2), S T (16 − 24T²).
            let f = if p.coulomb != 0.0 {
                let th = coulomb * t.inv_coulomb;
                let t2 = th * th;
                let sech2 = 1.0 - t2;
                let [s1, s2, s3, s4] = t.coulomb_scales;
                [
                    coulomb,
                    s1 * sech2,
                    -2.0 * s2 * th * sech2,
                    s3 * sech2 * (6.0 * t2 - 2.0),
                    s4 * sech2 * th * (16.0 - 24.0 * t2),
                ]
            } else {
                [0.0; 5]
            };
            // The angles relative to the motor's (module docs: rounding); the first
            // substep's are in `xw` already.
            let shift = if self.shift_invariant { x[0] } else { 0.0 };
            let y = if step == 0 {
                y0
            } else {
                for (v, &s) in self.xw[..nd].iter_mut().zip(x.iter()) {
                    *v = s - shift;
                }
                self.xw[nd..d].copy_from_slice(&x[nd..]);
                let mut y = [0.0; 4];
                gemv::<4>(&mut y, &t.rows[4 * skip..], &self.xw[skip..]);
                y
            };
            // The exact linear flow first: it does not wait for the derivatives. With the
            // shift the motor's own relative angle is 0: its column adds nothing.
            x.copy_from_slice(&self.xw[..d]);
            gemv::<D>(x, &level.flow[d * skip..], &self.xw[skip..]);
            let [c1, c2, c3, c4] = t.gain;
            // g = H(θ) − F(ω) and its time derivatives along the motion (Faà di Bruno, with
            // θ' = ω), where ω⁽ᵏ⁾ = y_k + Σ_{j<k} c_{k−j} g⁽ʲ⁾.
            let w = omega;
            let g0 = hv[0] - f[0];
            let w1 = y[0] + c1 * g0;
            let g1 = hv[1] * w - f[1] * w1;
            let w2 = y[1] + c2 * g0 + c1 * g1;
            let g2 = hv[2] * w * w + hv[1] * w1 - (f[2] * w1 * w1 + f[1] * w2);
            let w3 = y[2] + c3 * g0 + c2 * g1 + c1 * g2;
            let g3 = hv[3] * w * w * w + 3.0 * hv[2] * w * w1 + hv[1] * w2
                - (f[3] * w1 * w1 * w1 + 3.0 * f[2] * w1 * w2 + f[1] * w3);
            let w4 = y[3] + c4 * g0 + c3 * g1 + c2 * g2 + c1 * g3;
            let g4 = hv[4] * w * w * w * w
                + 6.0 * hv[3] * w * w * w1
                + hv[2] * (4.0 * w * w2 + 3.0 * w1 * w1)
                + hv[1] * w3
                - (f[4] * w1 * w1 * w1 * w1
                    + 6.0 * f[3] * w1 * w1 * w2
                    + f[2] * (4.0 * w1 * w3 + 3.0 * w2 * w2)
                    + f[1] * w4);
            gemv::<D>(x, &level.taylor, &[g0, g1, g2, g3, g4]);
            for v in &mut x[..nd] {
                *v += shift;
            }
        }
    }
}

/// `out += Σ_c cols[c] v[c]` over column-major `cols` (`R` rows, or `out.len()` when `R` is
/// 0; `v.len()` columns), each entry summed in column order. Four rows at a time are
/// accumulated in registers: every row is an independent chain (no store-to-load
/// dependency from one column to the next).
#[inline(always)]
fn gemv<const R: usize>(out: &mut [f64], cols: &[f64], v: &[f64]) {
    let rows = if R == 0 { out.len() } else { R };
    let out = &mut out[..rows];
    let cols = &cols[..rows * v.len()];
    let mut r = 0;
    while r + 4 <= rows {
        let mut acc = [out[r], out[r + 1], out[r + 2], out[r + 3]];
        for (col, &vc) in cols.chunks_exact(rows).zip(v) {
            let col = &col[r..r + 4];
            for i in 0..4 {
                acc[i] += col[i] * vc;
            }
        }
        out[r..r + 4].copy_from_slice(&acc);
        r += 4;
    }
    if r + 2 <= rows {
        let mut acc = [out[r], out[r + 1]];
        for (col, &vc) in cols.chunks_exact(rows).zip(v) {
            acc[0] += col[r] * vc;
            acc[1] += col[r + 1] * vc;
        }
        out[r..r + 2].copy_from_slice(&acc);
        r += 2;
    }
    if r < rows {
        let mut acc = out[r];
        for (col, &vc) in cols.chunks_exact(rows).zip(v) {
            acc += col[r] * vc;
        }
        out[r] = acc;
    }
}

impl<const D: usize> Engine for ExponentialEngine<D> {
    fn kind(&self) -> EngineKind {
        EngineKind::Exponential {
            substeps: self.levels[0].substeps,
        }
    }

    fn advance(&mut self, x: &mut [f64], u: f64, ext: &[f64], start: &SampleStart) {
        let d = if D == 0 { self.d } else { D };
        let x = &mut x[..d];
        let (p, ch) = (&self.plant, &self.channels);
        let c = ch.len();
        {
            let (state, w) = self.xw.split_at_mut(d);
            state.copy_from_slice(x);
            w[0] = u;
            for (c, &dof) in self.input_dofs.iter().enumerate() {
                w[c + 1] = ext[dof];
            }
        }
        let nd = p.dofs();
        // The Taylor path (module docs) when the sample's substep length allows it.
        let mut taylor_level = None;
        if let Some(t) = &self.taylor {
            let shift = if self.shift_invariant { x[0] } else { 0.0 };
            for (v, &s) in self.xw[..nd].iter_mut().zip(x.iter()) {
                *v = s - shift;
            }
            let mut y = [0.0; 4];
            // The motor's relative angle is 0 with the shift: its column adds nothing.
            let skip = usize::from(self.shift_invariant);
            gemv::<4>(&mut y, &t.rows[4 * skip..], &self.xw[skip..]);
            // The actuator is the only channel: its torque from the terms taken for the truth.
            let [ripple, cogging, coulomb] = start.terms;
            let g0 = p.torque_constant * u * ripple + cogging - coulomb;
            let needed = self.needed(y[0] + t.gain[0] * g0, x[nd]);
            let level = self.level_for(needed);
            // The Taylor polynomial extrapolates: it takes the sample only where the rules
            // hold at this level's substep (under fixed substeps too, which do not adapt).
            let l = &self.levels[level];
            if l.taylor && (f64::from(l.substeps) >= needed || self.unguarded) {
                self.build(level);
                self.advance_taylor(x, u, start, level, y);
                return;
            }
            self.xw[..nd].copy_from_slice(&x[..nd]);
            taylor_level = Some(level);
        }
        // g(x) at the start of the sample, then the substep length (module docs).
        let (p, ch) = (&self.plant, &self.channels);
        for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
            *s = x[r];
        }
        self.anchor = (start.anchor, start.theta);
        Self::nonlinear_at_start(p, ch, &self.stage, u, start, &mut self.g[..c]);
        let level = match taylor_level {
            Some(level) => level,
            None if self.levels.len() > 1 => {
                // More than one level: the substeps adapt to a nonlinear channel.
                let mut acc: f64 = self.acc_row.iter().zip(&self.xw).map(|(a, x)| a * x).sum();
                if self.channels[0].actuator {
                    acc += self.g[0] * self.plant.inv_inertia[0];
                }
                self.level_for(self.needed(acc, x[nd]))
            }
            None => 0,
        };
        self.build(level);
        let (p, ch) = (&self.plant, &self.channels);
        let level = self.levels[level].level.as_ref().expect("a built level");
        for step in 0..level.substeps {
            // Propagate the angles relative to the motor's (module docs: rounding).
            let shift = if self.shift_invariant { x[0] } else { 0.0 };
            for v in &mut x[..nd] {
                *v -= shift;
            }
            self.xw[..d].copy_from_slice(x);
            if step == 0 {
                // The sample's anchor, taken before the shift: its row value in the
                // shifted frame (later substeps take theirs in it).
                self.anchor.1 -= shift;
            }
            // The exact linear flows: E(h) x in full, E(h/2) x on the stage rows.
            self.lin.copy_from_slice(&self.xw[..d]);
            gemv::<D>(&mut self.lin, &level.flow, &self.xw);
            for (v, &r) in self.half.iter_mut().zip(&self.rows) {
                *v = self.xw[r];
            }
            gemv::<0>(&mut self.half, &level.flow_half, &self.xw);
            // g(x) (already evaluated for the first substep), then the stages a, b, c on
            // the stage rows.
            let (g0, rest) = self.g.split_at_mut(c);
            let (gsum, gc) = rest.split_at_mut(c);
            if step > 0 {
                for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
                    *s = x[r];
                }
                self.anchor = Self::anchor(p, ch, &self.stage, shift);
                Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, g0);
            }
            self.stage.copy_from_slice(&self.half);
            gemv::<0>(&mut self.stage, &level.q, g0);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.ga);
            self.stage.copy_from_slice(&self.half);
            gemv::<0>(&mut self.stage, &level.q, &self.ga);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, &mut self.gb);
            // c = E(h) x + e^{Ah/2} Q g(x) + Q (2 g(b) − g(x)) on the stage rows.
            for (s, &r) in self.stage.iter_mut().zip(&self.rows) {
                *s = self.lin[r];
            }
            gemv::<0>(&mut self.stage, &level.phi_q, g0);
            for (t, (gb, g0)) in gc.iter_mut().zip(self.gb.iter().zip(g0.iter())) {
                *t = 2.0 * gb - g0;
            }
            gemv::<0>(&mut self.stage, &level.q, gc);
            Self::nonlinear(p, ch, (&self.stage, shift), u, &self.anchor, gc);
            // x_next = E(h) x + F₁ g(x) + F₂ (g(a) + g(b)) + F₃ g(c).
            for (t, (ga, gb)) in gsum.iter_mut().zip(self.ga.iter().zip(&self.gb)) {
                *t = ga + gb;
            }
            x.copy_from_slice(&self.lin);
            gemv::<D>(x, &level.f, &self.g);
            for v in &mut x[..nd] {
                *v += shift;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ContactStop, ExternalTorque, SimConfig};
    use crate::engine::EXACT_MAX_MASSES;
    use crate::params::{Chain, Ground, Harmonic};
    use crate::signal::Signal;

    /// The fixed-size engines (one per state length up to `EXACT_MAX_MASSES` masses) give
    /// the any-size engine's numbers bit for bit: chains of 0 to 12 masses with a nonlinear
    /// actuator; with a current loop, ground springs and a contact stop; a signal torque on
    /// the tip; fixed and automatic substeps.
    #[test]
    fn fixed_size_engine_is_the_any_size_engine() {
        let h = |order, cos, sin| Harmonic { order, cos, sin };
        for n in 0..=EXACT_MAX_MASSES {
            for variant in 0..2 {
                let inertias: Vec<f64> = (0..n).map(|i| 4e-4 * (1.0 + 0.3 * i as f64)).collect();
                let mut chain = Chain::uniform(inertias, 1.5, 1e-3);
                let mut c = SimConfig::new(chain.clone(), Signal::Constant(0.0));
                if variant == 1 {
                    if n > 0 {
                        chain.ground = vec![
                            Ground {
                                stiffness: 0.2,
                                damping: 1e-4
                            };
                            n
                        ];
                        c.external = vec![ExternalTorque::ContactStop(ContactStop {
                            angle: 0.05,
                            ..ContactStop::default()
                        })];
                    }
                    c.chain = chain;
                    c.actuator.current_loop_bandwidth = Some(2000.0);
                }
                c.actuator.ripple = vec![h(6, 0.02, -0.012)];
                c.actuator.cogging = vec![h(24, 2e-3, 1e-3)];
                c.actuator.friction.coulomb = 1e-3;
                c.actuator.friction.coulomb_velocity_scale = 0.1;
                let p = Plant::new(&c);
                let nd = p.dofs();
                let inputs: Vec<usize> = if n > 0 { vec![n] } else { vec![] };
                let mut ext = vec![0.0; nd];
                for (substeps, adaptive) in [(1, false), (2, true)] {
                    let mut fixed =
                        exponential(p.clone(), 1e-4, substeps, adaptive, inputs.clone());
                    let mut any = ExponentialEngine::<0>::new(
                        p.clone(),
                        1e-4,
                        substeps,
                        adaptive,
                        inputs.clone(),
                    );
                    let mut x = vec![0.0; p.state_len()];
                    x[nd] = 3.0;
                    let mut y = x.clone();
                    for k in 0..2000 {
                        let u = 0.8 * (k as f64 * 3e-3).sin();
                        if n > 0 {
                            ext[n] = 0.01 * (k as f64 * 1e-3).cos();
                        }
                        let (sx, sy) = (p.sample_start(&x), p.sample_start(&y));
                        fixed.advance(&mut x, u, &ext, &sx);
                        any.advance(&mut y, u, &ext, &sy);
                    }
                    assert!(x.iter().all(|v| v.is_finite()) && x[nd] != 3.0);
                    assert_eq!(x, y, "n = {n}, variant {variant}, {substeps} substeps");
                }
            }
        }
    }

    /// The Taylor path's matrices exist on exactly the levels where `fastest_rate · h ≤
    /// AUTO_LAMBDA_H` (RK4's automatic rule would take one substep of that length), and only
    /// for plants whose one nonlinear channel is the actuator without a current loop.
    #[test]
    fn the_taylor_path_serves_the_short_substeps_of_an_actuator_only_plant() {
        let h = |order, cos, sin| Harmonic { order, cos, sin };
        let mut c = SimConfig::new(
            Chain::uniform(vec![5.1529e-4; 3], 1.5465, 8.433e-4),
            Signal::Constant(0.0),
        );
        c.actuator.ripple = vec![h(6, 0.02, -0.012), h(12, 0.006, 0.004)];
        c.actuator.friction.coulomb = 1e-4;
        c.actuator.friction.coulomb_velocity_scale = 0.1;
        let rate = fastest_rate(&Plant::new(&c));
        for dt in [1e-4, 1e-3] {
            let mut e = ExponentialEngine::<0>::new(Plant::new(&c), dt, 1, true, vec![]);
            assert!(e.taylor.is_some());
            for i in 0..e.levels.len() {
                e.build(i);
            }
            for l in e.levels.iter().map(|r| r.level.as_ref().expect("built")) {
                let short = rate * dt / f64::from(l.substeps) <= AUTO_LAMBDA_H;
                assert_eq!(
                    !l.taylor.is_empty(),
                    short,
                    "dt {dt}, {} substeps",
                    l.substeps
                );
            }
            // 10 kHz: every level; 1 kHz (rate·dt ≈ 0.3): from 8 substeps on.
            let first = e.levels.iter().position(|l| l.taylor);
            assert_eq!(first, Some(if dt < 1e-3 { 0 } else { 3 }), "dt {dt}");
        }
        let mut looped = c.clone();
        looped.actuator.current_loop_bandwidth = Some(2000.0);
        let mut stopped = c.clone();
        stopped.external = vec![ExternalTorque::ContactStop(ContactStop::default())];
        for other in [looped, stopped] {
            let mut e = ExponentialEngine::<0>::new(Plant::new(&other), 1e-4, 1, true, vec![]);
            for i in 0..e.levels.len() {
                e.build(i);
            }
            assert!(e.taylor.is_none());
            assert!(
                e.levels
                    .iter()
                    .all(|l| !l.taylor && l.level.as_ref().is_some_and(|l| l.taylor.is_empty()))
            );
        }
    }

    /// The Taylor path alone is fifth order. The paper's actuator unloaded, spinning at
    /// 40 rad/s under a 0.2 A sine at 1 kHz, at 2, 4 and 8 fixed substeps with the substep
    /// rules set aside (they send these substeps to ETDRK4: the 12th ripple harmonic turns
    /// ~1 rad per substep), against RK4 at 1024: the velocity error over 20 samples falls
    /// ~32x per halved substep (ETDRK4's falls 16x).
    #[test]
    fn the_taylor_path_is_fifth_order() {
        let h = |order, cos, sin| Harmonic { order, cos, sin };
        let mut c = SimConfig::new(Chain::uniform(vec![], 1.0, 0.0), Signal::Constant(0.0));
        c.actuator.inertia = 2.4035e-5;
        c.actuator.torque_constant = 0.0418;
        c.actuator.ripple = vec![h(6, 0.02, -0.012), h(12, 0.006, 0.004)];
        c.actuator.friction.viscous = 2e-5;
        c.actuator.friction.coulomb = 1e-4;
        c.actuator.friction.coulomb_velocity_scale = 0.1;
        let p = Plant::new(&c);
        let (dt, steps) = (1e-3, 20);
        let run = |engine: &mut dyn Engine| {
            let mut x = vec![0.0; p.state_len()];
            x[p.dofs()] = 40.0;
            let ext = vec![0.0; p.dofs()];
            (0..steps)
                .map(|k| {
                    let u = 0.2 * (20.0 * dt * k as f64).sin();
                    let start = p.sample_start(&x);
                    engine.advance(&mut x, u, &ext, &start);
                    x[p.dofs()]
                })
                .collect::<Vec<f64>>()
        };
        let worst = |got: &[f64], want: &[f64]| {
            got.iter()
                .zip(want)
                .fold(0.0f64, |w, (a, b)| w.max((a - b).abs()))
        };
        let reference = run(crate::engine::substepped(p.clone(), dt, 1024).as_mut());
        let errors: Vec<f64> = [2, 4, 8]
            .iter()
            .map(|&s| {
                let mut e = ExponentialEngine::<0>::new(p.clone(), dt, s, false, vec![]);
                let first = e.levels[0].level.as_ref().expect("the first level, built");
                assert_eq!(first.taylor.len(), e.d * TAYLOR_TERMS);
                e.unguarded = true;
                worst(&run(&mut e), &reference)
            })
            .collect();
        for pair in errors.windows(2) {
            let ratio = pair[0] / pair[1];
            assert!(
                (20.0..48.0).contains(&ratio),
                "{errors:?}: ratio {ratio} for a halved substep (fifth order: 32)"
            );
        }
        // With the rules in force the same 2 substeps go to ETDRK4, which is closer here.
        let mut e = ExponentialEngine::<0>::new(p.clone(), dt, 2, false, vec![]);
        let etd = worst(&run(&mut e), &reference);
        assert!(
            etd < errors[0],
            "guarded {etd:e} vs unguarded {:e}",
            errors[0]
        );
    }
}
