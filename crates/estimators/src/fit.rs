//! Linear least squares with a report that says how far to trust it.
//!
//! Every offline identification in the crate solves `A p ≈ b` through
//! [`least_squares`]: the columns are equilibrated (scaled to unit norm), `A` is
//! factored by Householder QR, and the small triangular factor by SVD. No normal
//! equations are formed, so the conditioning is that of `A`, not its square.
//!
//! The standard errors assume independent, identically distributed residuals.
//! Residuals of filtered signals are correlated over about `1/g` seconds, so
//! read them as a lower bound, and compare them across fits of the same kind
//! rather than as absolute confidence intervals.

use nalgebra::{DMatrix, DVector};

use crate::error::EstimatorError;

/// Most iterations of the SVD of a fit.
const MAX_SVD_ITERATIONS: usize = 100_000;

/// Default rank tolerance: singular values of the equilibrated matrix below
/// `RCOND · σ_max` count as zero.
pub const DEFAULT_RCOND: f64 = 1e-9;

/// The outcome of a linear least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LeastSquaresReport {
    /// Column names, in order.
    pub names: Vec<String>,
    /// Fitted coefficients, one per column (units: rhs unit / column unit).
    pub values: Vec<f64>,
    /// Standard error of each coefficient (same units), `σ̂ sqrt(diag((AᵀA)⁻¹))`
    /// with `σ̂² = RSS/(m - p)`. Zero-residual fits give zero.
    pub standard_errors: Vec<f64>,
    /// 2-norm condition number of the column-equilibrated regressor matrix.
    pub condition_number: f64,
    /// Singular values of the column-equilibrated regressor matrix, descending.
    pub singular_values: Vec<f64>,
    /// Numerical rank (singular values above `rcond · σ_max`).
    pub rank: usize,
    /// RMS of the residual `b - A p`, rhs unit.
    pub residual_rms: f64,
    /// RMS of the right-hand side `b`, rhs unit (so `residual_rms / rhs_rms` is the unexplained fraction).
    pub rhs_rms: f64,
    /// Number of rows (samples) used.
    pub samples: usize,
}

impl LeastSquaresReport {
    /// Coefficient and standard error of the column called `name`.
    pub fn get(&self, name: &str) -> Option<(f64, f64)> {
        let i = self.names.iter().position(|n| n == name)?;
        Some((self.values[i], self.standard_errors[i]))
    }

    /// `residual_rms / rhs_rms`: the fraction of the rhs the model does not explain.
    pub fn relative_residual(&self) -> f64 {
        if self.rhs_rms > 0.0 {
            self.residual_rms / self.rhs_rms
        } else {
            0.0
        }
    }
}

impl std::fmt::Display for LeastSquaresReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "least squares: {} samples, {} columns, rank {}, condition {:.3e}, residual rms {:.3e} ({:.3e} of rhs)",
            self.samples,
            self.names.len(),
            self.rank,
            self.condition_number,
            self.residual_rms,
            self.relative_residual()
        )?;
        for ((n, v), s) in self
            .names
            .iter()
            .zip(&self.values)
            .zip(&self.standard_errors)
        {
            writeln!(f, "  {n:<32} {v:>14.6e} ± {s:.2e}")?;
        }
        Ok(())
    }
}

/// Solve `columns · p ≈ rhs` in the least-squares sense (module docs).
///
/// `columns[j]` is column `j` (one entry per sample) named `names[j]`. A column
/// of zeros, or a set of columns dependent to within `rcond`, is refused with
/// [`EstimatorError::RankDeficient`] naming the columns involved (those with a
/// weight of at least 1 % of the largest in a null-space direction).
pub fn least_squares(
    names: &[String],
    columns: &[Vec<f64>],
    rhs: &[f64],
    rcond: f64,
) -> Result<LeastSquaresReport, EstimatorError> {
    let p = columns.len();
    let m = rhs.len();
    if names.len() != p {
        return Err(EstimatorError::LengthMismatch {
            what: "column names",
            expected: p,
            got: names.len(),
        });
    }
    if p == 0 {
        return Err(EstimatorError::InvalidParameter {
            name: "number of columns",
            value: 0.0,
            requirement: "at least 1",
        });
    }
    for c in columns {
        if c.len() != m {
            return Err(EstimatorError::LengthMismatch {
                what: "regressor column",
                expected: m,
                got: c.len(),
            });
        }
    }
    if m <= p {
        return Err(EstimatorError::RecordTooShort {
            needed: p + 1,
            got: m,
        });
    }
    let scales: Vec<f64> = columns
        .iter()
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let zero: Vec<String> = scales
        .iter()
        .zip(names)
        .filter(|(s, _)| !(**s > 0.0 && s.is_finite()))
        .map(|(_, n)| n.clone())
        .collect();
    if !zero.is_empty() {
        return Err(EstimatorError::RankDeficient {
            rank: p - zero.len(),
            columns: p,
            dependent: zero,
            note: "these columns are zero (or not finite) over the record: the data do not excite them",
        });
    }
    let a = DMatrix::from_fn(m, p, |i, j| columns[j][i] / scales[j]);
    let b = DVector::from_column_slice(rhs);
    let qr = a.clone().qr();
    let r = qr.r();
    let mut qtb = b.clone();
    qr.q_tr_mul(&mut qtb);
    let qtb = qtb.rows(0, p).into_owned();
    // Bounded iterations (nalgebra's `svd` iterates until convergence): entries out of
    // floating-point range refuse instead of iterating forever.
    let svd = nalgebra::SVD::try_new(r, true, true, f64::EPSILON, MAX_SVD_ITERATIONS).ok_or(
        EstimatorError::InvalidParameter {
            name: "least-squares regressor matrix",
            value: f64::NAN,
            requirement: "within floating-point range (its SVD did not converge)",
        },
    )?;
    let (u, v_t) = (
        svd.u.as_ref().expect("u requested"),
        svd.v_t.as_ref().expect("v_t requested"),
    );
    let sv = &svd.singular_values;
    // nalgebra does not promise an order: sort descending.
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&i, &j| sv[j].total_cmp(&sv[i]));
    let s_max = sv[order[0]];
    let tol = rcond * s_max;
    let rank = order.iter().filter(|&&i| sv[i] > tol).count();
    let singular_values: Vec<f64> = order.iter().map(|&i| sv[i]).collect();
    let s_min = singular_values[p - 1];
    let condition_number = if s_min > 0.0 {
        s_max / s_min
    } else {
        f64::INFINITY
    };
    if rank < p {
        let mut dependent = Vec::new();
        for &i in order.iter().filter(|&&i| sv[i] <= tol) {
            let row = v_t.row(i);
            let big = row.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
            for (j, x) in row.iter().enumerate() {
                if x.abs() >= 0.01 * big && !dependent.contains(&names[j]) {
                    dependent.push(names[j].clone());
                }
            }
        }
        return Err(EstimatorError::RankDeficient {
            rank,
            columns: p,
            dependent,
            note: "the data determine only combinations of these parameters: fix one (an anchor) or drop a column",
        });
    }
    // x_s = V Σ⁻¹ Uᵀ Qᵀb (scaled coordinates).
    let utb = u.transpose() * &qtb;
    let mut x_s = DVector::<f64>::zeros(p);
    for i in 0..p {
        let coef = utb[i] / sv[i];
        for j in 0..p {
            x_s[j] += v_t[(i, j)] * coef;
        }
    }
    let values: Vec<f64> = (0..p).map(|j| x_s[j] / scales[j]).collect();
    let mut rss = 0.0;
    for i in 0..m {
        let mut pred = 0.0;
        for j in 0..p {
            pred += columns[j][i] * values[j];
        }
        let e = rhs[i] - pred;
        rss += e * e;
    }
    let sigma2 = rss / (m - p) as f64;
    let standard_errors: Vec<f64> = (0..p)
        .map(|j| {
            let var_s: f64 = (0..p).map(|i| (v_t[(i, j)] / sv[i]).powi(2)).sum();
            (sigma2 * var_s).sqrt() / scales[j]
        })
        .collect();
    let rhs_rms = (rhs.iter().map(|x| x * x).sum::<f64>() / m as f64).sqrt();
    Ok(LeastSquaresReport {
        names: names.to_vec(),
        values,
        standard_errors,
        condition_number,
        singular_values,
        rank,
        residual_rms: (rss / m as f64).sqrt(),
        rhs_rms,
        samples: m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn exact_on_noise_free_data() {
        let t: Vec<f64> = (0..200).map(|k| k as f64 * 0.01).collect();
        let c0: Vec<f64> = t.iter().map(|t| t.sin()).collect();
        let c1: Vec<f64> = t.iter().map(|t| 1e-4 * t).collect();
        let c2 = vec![1.0; 200];
        let b: Vec<f64> = (0..200).map(|i| 2.0 * c0[i] - 3e3 * c1[i] + 0.5).collect();
        let r = least_squares(&names(&["s", "t", "1"]), &[c0, c1, c2], &b, DEFAULT_RCOND).unwrap();
        assert!((r.values[0] - 2.0).abs() < 1e-12);
        assert!((r.values[1] + 3e3).abs() < 1e-8);
        assert!((r.values[2] - 0.5).abs() < 1e-12);
        assert_eq!(r.rank, 3);
        assert!(r.residual_rms < 1e-12);
    }

    #[test]
    fn rank_deficiency_names_the_dependent_columns() {
        let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
        let a: Vec<f64> = t.iter().map(|t| t.sin()).collect();
        let b: Vec<f64> = t.iter().map(|t| t.cos()).collect();
        let c: Vec<f64> = (0..100).map(|i| 2.0 * a[i] - b[i]).collect();
        let d: Vec<f64> = t.clone();
        let rhs = a.clone();
        let err = least_squares(
            &names(&["a", "b", "c", "d"]),
            &[a, b, c, d],
            &rhs,
            DEFAULT_RCOND,
        )
        .unwrap_err();
        match err {
            EstimatorError::RankDeficient {
                rank, dependent, ..
            } => {
                assert_eq!(rank, 3);
                assert_eq!(dependent, names(&["a", "b", "c"]));
            }
            e => panic!("{e}"),
        }
    }

    #[test]
    fn standard_errors_match_textbook_for_a_line() {
        // y = 1 + 2x + e with known residuals: compare with the closed form.
        let x: Vec<f64> = (0..10).map(|k| k as f64).collect();
        let e = [0.1, -0.2, 0.05, 0.0, 0.3, -0.1, -0.05, 0.2, -0.25, -0.05];
        let y: Vec<f64> = (0..10).map(|i| 1.0 + 2.0 * x[i] + e[i]).collect();
        let r = least_squares(
            &names(&["1", "x"]),
            &[vec![1.0; 10], x.clone()],
            &y,
            DEFAULT_RCOND,
        )
        .unwrap();
        let xm = 4.5;
        let sxx: f64 = x.iter().map(|x| (x - xm).powi(2)).sum();
        let rss = r.residual_rms.powi(2) * 10.0;
        let s2 = rss / 8.0;
        assert!((r.standard_errors[1] - (s2 / sxx).sqrt()).abs() < 1e-12);
        assert!((r.standard_errors[0] - (s2 * (0.1 + xm * xm / sxx)).sqrt()).abs() < 1e-12);
    }

    mod properties {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(256))]

            /// Exact data: every coefficient comes back to rounding, whatever the columns'
            /// scales (1e-6 to 1e6 apart, as inertia and ripple columns are), and the
            /// residual is at rounding too.
            #[test]
            fn exact_data_gives_the_coefficients_back_at_any_column_scale(
                coefficients in prop::collection::vec(-1e3f64..1e3, 1..5),
                log_scales in prop::collection::vec(-6.0f64..6.0, 5),
                frequencies in prop::collection::vec(0.5f64..3.0, 5),
                rows in 40usize..200,
            ) {
                let p = coefficients.len();
                // Columns: sines of distinct frequencies plus a constant, each scaled.
                let columns: Vec<Vec<f64>> = (0..p)
                    .map(|j| {
                        let scale = 10f64.powf(log_scales[j]);
                        let w = frequencies[j] + j as f64; // distinct: never collinear
                        (0..rows)
                            .map(|i| {
                                let t = i as f64 * 0.05;
                                scale * if j == 0 { 1.0 } else { (w * t + j as f64).sin() }
                            })
                            .collect()
                    })
                    .collect();
                let rhs: Vec<f64> = (0..rows)
                    .map(|i| (0..p).map(|j| coefficients[j] * columns[j][i]).sum())
                    .collect();
                let names: Vec<String> = (0..p).map(|j| format!("c{j}")).collect();
                let r = least_squares(&names, &columns, &rhs, DEFAULT_RCOND).unwrap();
                prop_assert_eq!(r.rank, p);
                // Rounding bound: a coefficient is known to the rhs's precision over its
                // column's size (a tiny column beside a huge rhs carries few digits).
                let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
                let rhs_rms = rms(&rhs);
                for j in 0..p {
                    let tol = 1e-9 * (coefficients[j].abs() + rhs_rms / rms(&columns[j]));
                    prop_assert!(
                        (r.values[j] - coefficients[j]).abs() <= tol,
                        "column {}: {} vs {}", j, r.values[j], coefficients[j]
                    );
                }
                prop_assert!(r.relative_residual() < 1e-9);
            }

            /// A column that is another column times a constant is refused as rank
            /// deficient, never solved into two arbitrary halves.
            #[test]
            fn a_scaled_copy_of_a_column_is_refused(
                factor in prop_oneof![-1e3f64..-1e-3, 1e-3f64..1e3],
                rows in 10usize..100,
            ) {
                let a: Vec<f64> = (0..rows).map(|i| (i as f64 * 0.3).sin()).collect();
                let b: Vec<f64> = a.iter().map(|x| factor * x).collect();
                let rhs = a.clone();
                let names = vec!["a".to_owned(), "b".to_owned()];
                let refused = matches!(
                    least_squares(&names, &[a, b], &rhs, DEFAULT_RCOND),
                    Err(EstimatorError::RankDeficient { .. })
                );
                prop_assert!(refused);
            }
        }
    }
}
