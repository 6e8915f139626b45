//! Modal analysis of the free chain (motor free, no friction): natural
//! frequencies and damping ratios from the eigenvalues of the equations of motion.
//!
//! The rigid-body mode is removed exactly by writing the free chain in link
//! deflections `δ_i = θ_{i-1} - θ_i`: `δ̈ = -G (K δ + B δ̇)` with
//! `G = D M⁻¹ Dᵀ` (tridiagonal, `D` the difference matrix). The `2n`
//! eigenvalues of `[[0, I], [-G K, -G B]]` are the flexible poles; complex
//! pairs `λ = -ζ ω_n ± j ω_n √(1-ζ²)` are underdamped modes, real eigenvalues
//! are overdamped (non-oscillating) poles and are reported apart.
//!
//! A geared chain is analysed referred to the motor side ([`Chain::referred`]; the
//! frequencies are the physical ones). With ground terms ([`Chain::ground`]) the chain is
//! written in absolute angles instead, `M θ̈ + B θ̇ + K θ = 0`, and only the motions that
//! neither `K` nor `B` resists (each sub-chain with no ground term, turning as one) are
//! removed exactly, by deflection coordinates within it; a chain with a ground stiffness
//! on a mass connected to the motor has no rigid mode.

use nalgebra::{DMatrix, SymmetricEigen};

use crate::params::Chain;

/// One underdamped (oscillating) mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Natural frequency `ω_n = |λ|`, rad/s.
    pub natural_frequency: f64,
    /// Damping ratio `ζ = -Re λ / |λ|` (0 ≤ ζ < 1), dimensionless.
    pub damping_ratio: f64,
    /// Damped frequency `ω_d = Im λ = ω_n √(1-ζ²)`, rad/s.
    pub damped_frequency: f64,
}

/// The modes of a chain driven by a free motor.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Modes {
    /// Rigid-body modes (zero frequency): 1 for a connected chain, plus one for
    /// each link with zero stiffness and damping (a detached sub-chain).
    pub rigid_modes: usize,
    /// Underdamped modes, sorted by natural frequency.
    pub flexible: Vec<Mode>,
    /// Overdamped poles, as decay rates `σ = -λ > 0` (1/s), sorted ascending.
    /// A critically or over-damped mode contributes two of them.
    pub overdamped: Vec<f64>,
    /// Undamped natural frequencies (rad/s) of the conservative chain (`B = 0`),
    /// non-zero ones only, sorted: `n` entries for a connected chain with all `k > 0`.
    pub undamped_frequencies: Vec<f64>,
}

impl Modes {
    /// The largest eigenvalue magnitude `|λ|` among the flexible and
    /// overdamped poles, rad/s (0 for `n = 0`).
    pub fn fastest_rate(&self) -> f64 {
        let f = self
            .flexible
            .iter()
            .map(|m| m.natural_frequency)
            .fold(0.0, f64::max);
        self.overdamped.iter().copied().fold(f, f64::max)
    }

    /// The natural frequencies of the underdamped modes, rad/s, ascending.
    pub fn natural_frequencies(&self) -> Vec<f64> {
        self.flexible.iter().map(|m| m.natural_frequency).collect()
    }
}

/// Modal analysis of `chain` driven by a free motor of inertia `motor_inertia`
/// (kg·m²): no motor friction, no current loop, no contact; a geared chain referred to the
/// motor side, ground terms included (module docs).
///
/// Cost: a dense `2n × 2n` eigenvalue problem (O(n³)), done once; about
/// 0.1 s for `n = 300`. Inputs are assumed validated (positive inertias,
/// non-negative links).
pub fn modal_analysis(motor_inertia: f64, chain: &Chain) -> Modes {
    let n = chain.len();
    if n == 0 {
        return Modes {
            rigid_modes: 1,
            ..Modes::default()
        };
    }
    let chain = &chain.referred();
    if chain.is_grounded() {
        return grounded_analysis(motor_inertia, chain);
    }
    let mut inertia = Vec::with_capacity(n + 1);
    inertia.push(motor_inertia);
    inertia.extend_from_slice(&chain.inertias);
    let k: Vec<f64> = chain.links.iter().map(|l| l.stiffness).collect();
    let b: Vec<f64> = chain.links.iter().map(|l| l.damping).collect();
    // G = D M^-1 D^T: G[i][i] = 1/J_i + 1/J_{i+1}, G[i][i+1] = G[i+1][i] = -1/J_{i+1} (dof indices).
    let g = |r: usize, c: usize| -> f64 {
        if r == c {
            1.0 / inertia[r] + 1.0 / inertia[r + 1]
        } else if c == r + 1 {
            -1.0 / inertia[r + 1]
        } else if r == c + 1 {
            -1.0 / inertia[r]
        } else {
            0.0
        }
    };

    // Undamped: eigenvalues of K^1/2 G K^1/2 (symmetric, similar to G K).
    let s = DMatrix::from_fn(n, n, |r, c| k[r].sqrt() * g(r, c) * k[c].sqrt());
    // Bounded iterations: a matrix of denormal or overflowing entries (inputs outside the
    // validated range) gives up instead of iterating forever.
    let Some(sym) = SymmetricEigen::try_new(s, f64::EPSILON, MAX_EIGEN_ITERATIONS) else {
        return Modes {
            rigid_modes: 1,
            ..Modes::default()
        };
    };
    let mut undamped: Vec<f64> = sym
        .eigenvalues
        .iter()
        .map(|&w2| w2.max(0.0).sqrt())
        .collect();
    undamped.sort_by(f64::total_cmp);
    let scale = undamped.last().copied().unwrap_or(0.0).max(
        // a chain with only dampers: use the damping rates for the scale
        (0..n).map(|i| b[i] * g(i, i)).fold(0.0, f64::max),
    );
    let zero_tol = 1e-9 * scale;

    // Damped: first-order form in deflections.
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    for r in 0..n {
        a[(r, n + r)] = 1.0;
        for c in r.saturating_sub(1)..(r + 2).min(n) {
            a[(n + r, c)] = -g(r, c) * k[c];
            a[(n + r, n + c)] = -g(r, c) * b[c];
        }
    }
    // The rigid (zero) poles of detached sub-chains are counted below.
    let mut modes = Modes {
        rigid_modes: 1,
        ..classify(&bounded_eigenvalues(a), zero_tol)
    };
    // Each link with k = 0 leaves a sub-chain free to drift: one more rigid mode.
    modes.rigid_modes += undamped.iter().filter(|&&w| w <= zero_tol).count();
    modes.undamped_frequencies = undamped.into_iter().filter(|&w| w > zero_tol).collect();
    modes
}

/// [`modal_analysis`] of a (referred, gearless) chain with ground terms, in absolute angles.
fn grounded_analysis(motor_inertia: f64, chain: &Chain) -> Modes {
    let n = chain.len();
    let nd = n + 1;
    let mut inertia = Vec::with_capacity(nd);
    inertia.push(motor_inertia);
    inertia.extend_from_slice(&chain.inertias);
    let ground = |j: usize| {
        (j > 0)
            .then(|| chain.ground.get(j - 1))
            .flatten()
            .copied()
            .unwrap_or_default()
    };
    // K and B, (n+1) × (n+1) tridiagonal: links between dof l and l+1, ground on the diagonal.
    let mut k: DMatrix<f64> = DMatrix::zeros(nd, nd);
    let mut b: DMatrix<f64> = DMatrix::zeros(nd, nd);
    for (l, link) in chain.links.iter().enumerate().take(n) {
        for (m, v) in [(&mut k, link.stiffness), (&mut b, link.damping)] {
            m[(l, l)] += v;
            m[(l + 1, l + 1)] += v;
            m[(l, l + 1)] -= v;
            m[(l + 1, l)] -= v;
        }
    }
    for j in 1..nd {
        k[(j, j)] += ground(j).stiffness;
        b[(j, j)] += ground(j).damping;
    }

    // Undamped: eigenvalues of M^-1/2 K M^-1/2; its zeros are the rigid modes.
    let s = DMatrix::from_fn(nd, nd, |r, c| {
        k[(r, c)] / (inertia[r].sqrt() * inertia[c].sqrt())
    });
    let Some(sym) = SymmetricEigen::try_new(s, f64::EPSILON, MAX_EIGEN_ITERATIONS) else {
        return Modes::default();
    };
    let mut undamped: Vec<f64> = sym
        .eigenvalues
        .iter()
        .map(|&w2| w2.max(0.0).sqrt())
        .collect();
    undamped.sort_by(f64::total_cmp);
    let scale = undamped
        .last()
        .copied()
        .unwrap_or(0.0)
        .max((0..nd).map(|j| b[(j, j)] / inertia[j]).fold(0.0, f64::max));
    let zero_tol = 1e-9 * scale;

    // The motions neither K nor B resists: each sub-chain joined by links with k or B > 0
    // and without any ground term turns freely as one (a double, defective zero eigenvalue).
    // They are removed exactly: p = R θ with R the deflections inside each free sub-chain
    // and the angle of every other dof, θ = S p + (free motions) with R S = I; then
    // p̈ = -R M⁻¹ (K S p + B S ṗ).
    let joined = |l: usize| {
        chain
            .links
            .get(l)
            .is_some_and(|x| x.stiffness > 0.0 || x.damping > 0.0)
    };
    let mut segments: Vec<(usize, usize)> = Vec::new(); // [start, end] dofs
    let mut start = 0;
    for j in 0..nd {
        if j + 1 == nd || !joined(j) {
            segments.push((start, j));
            start = j + 1;
        }
    }
    let mut r_rows: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut s_cols: Vec<Vec<(usize, f64)>> = Vec::new();
    for &(a, e) in &segments {
        let free = (a..=e).all(|j| {
            let g = ground(j);
            g.stiffness == 0.0 && g.damping == 0.0
        });
        if free {
            for j in a..e {
                r_rows.push(vec![(j, 1.0), (j + 1, -1.0)]);
                s_cols.push((a..=j).map(|i| (i, 1.0)).collect());
            }
        } else {
            for j in a..=e {
                r_rows.push(vec![(j, 1.0)]);
                s_cols.push(vec![(j, 1.0)]);
            }
        }
    }
    let m = r_rows.len();
    let mut rmi = DMatrix::zeros(m, nd); // R M⁻¹
    for (row, entries) in r_rows.iter().enumerate() {
        for &(j, v) in entries {
            rmi[(row, j)] = v / inertia[j];
        }
    }
    let mut sm = DMatrix::zeros(nd, m);
    for (col, entries) in s_cols.iter().enumerate() {
        for &(j, v) in entries {
            sm[(j, col)] = v;
        }
    }
    let ks = &rmi * &k * &sm;
    let bs = &rmi * &b * &sm;
    let mut a = DMatrix::zeros(2 * m, 2 * m);
    for r in 0..m {
        a[(r, m + r)] = 1.0;
        for c in 0..m {
            a[(m + r, c)] = -ks[(r, c)];
            a[(m + r, m + c)] = -bs[(r, c)];
        }
    }
    let mut modes = classify(&bounded_eigenvalues(a), zero_tol);
    // Zero frequencies, counted exactly: one per sub-chain joined by stiff links (k > 0)
    // without a ground stiffness (the eigenvalue problem puts them near √ε of the fastest).
    let stiff = |l: usize| chain.links.get(l).is_some_and(|x| x.stiffness > 0.0);
    let mut rigid = 0;
    let mut free = true;
    for j in 0..nd {
        free &= ground(j).stiffness == 0.0;
        if j + 1 == nd || !stiff(j) {
            rigid += usize::from(free);
            free = true;
        }
    }
    modes.rigid_modes = rigid;
    modes.undamped_frequencies = undamped.into_iter().skip(rigid).collect();
    modes
}

/// Flexible modes and overdamped poles of the eigenvalues `eig` (zeros dropped), sorted.
fn classify(eig: &[nalgebra::Complex<f64>], zero_tol: f64) -> Modes {
    let mut modes = Modes::default();
    for l in eig {
        let mag = l.norm();
        if mag <= zero_tol {
            // a rigid (zero) pole: counted from the undamped problem
        } else if l.im.abs() <= 1e-12 * mag {
            modes.overdamped.push(-l.re);
        } else if l.im > 0.0 {
            modes.flexible.push(Mode {
                natural_frequency: mag,
                damping_ratio: -l.re / mag,
                damped_frequency: l.im,
            });
        }
    }
    modes
        .flexible
        .sort_by(|x, y| x.natural_frequency.total_cmp(&y.natural_frequency));
    modes.overdamped.sort_by(f64::total_cmp);
    modes
}

/// Most QR iterations of an eigenvalue problem (nalgebra's default is unbounded).
const MAX_EIGEN_ITERATIONS: usize = 100_000;

/// The complex eigenvalues of `a`, or none when the Schur iteration does not converge
/// within [`MAX_EIGEN_ITERATIONS`] (non-finite or wildly scaled entries).
fn bounded_eigenvalues(a: DMatrix<f64>) -> Vec<nalgebra::Complex<f64>> {
    if a.iter().any(|x| !x.is_finite()) {
        return Vec::new();
    }
    nalgebra::Schur::try_new(a, f64::EPSILON, MAX_EIGEN_ITERATIONS)
        .map(|s| s.complex_eigenvalues().iter().copied().collect())
        .unwrap_or_default()
}

/// Magnitude of the fastest eigenvalue of a dense state matrix (rad/s); infinite when
/// the eigenvalue problem does not converge (the caller then refuses the plant).
pub(crate) fn spectral_radius(a: DMatrix<f64>) -> f64 {
    if a.nrows() == 0 {
        return 0.0;
    }
    let eig = bounded_eigenvalues(a);
    if eig.is_empty() {
        return f64::INFINITY;
    }
    eig.iter().map(|l| l.norm()).fold(0.0, f64::max)
}
