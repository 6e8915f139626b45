//! Modal analysis of the free chain (motor free, no friction): natural
//! frequencies and damping ratios from the eigenvalues of the equations of motion.
//!
//! The rigid-body mode is removed exactly by writing the free chain in link
//! deflections `δ_i = θ_{i-1} - θ_i`: `δ̈ = -G (K δ + B δ̇)` with
//! `G = D M⁻¹ Dᵀ` (tridiagonal, `D` the difference matrix). The `2n`
//! eigenvalues of `[[0, I], [-G K, -G B]]` are the flexible poles; complex
//! pairs `λ = -ζ ω_n ± j ω_n √(1-ζ²)` are underdamped modes, real eigenvalues
//! are overdamped (non-oscillating) poles and are reported apart.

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
/// (kg·m²): no motor friction, no current loop, no contact.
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
    let eig = bounded_eigenvalues(a);
    let mut modes = Modes {
        rigid_modes: 1,
        ..Modes::default()
    };
    for l in eig.iter() {
        let mag = l.norm();
        if mag <= zero_tol {
            // rigid (zero) pole of a detached sub-chain: counted below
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
    // Each link with k = 0 leaves a sub-chain free to drift: one more rigid mode.
    modes.rigid_modes += undamped.iter().filter(|&&w| w <= zero_tol).count();
    modes.undamped_frequencies = undamped.into_iter().filter(|&w| w > zero_tol).collect();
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
