//! The matrix exponential the exact engines discretise with, safe on any finite input.

use nalgebra::DMatrix;

/// The one-norm above which [`expm`] scales a matrix itself before nalgebra's `exp`.
/// Below it the result is nalgebra's, bit for bit.
const SELF_SCALED_NORM: f64 = 1e6;

/// The largest one-norm [`expm`] takes: past it, entries of ordinary size beside the
/// largest are lost to the scaling (an `e^1000` beside `1e300` came out as 1), so the
/// result would be silently wrong.
const MAX_NORM: f64 = 1e30;

/// `e^M`. nalgebra's `exp` picks its scaling from norms of powers of `M` that overflow
/// once `‖M‖₁` passes about 1e30; its squaring count then saturates to `u64::MAX` and
/// its loop never ends (a plant with a torque constant of 1e300 hung `validate`). Here a
/// matrix with `‖M‖₁` above 1e6 is scaled by `2^-s` to a one-norm of at most 1, its
/// exponential squared `s` times (`s` ≤ 100). A non-finite entry, a one-norm above
/// [`MAX_NORM`], or an exponential that overflows gives a matrix of NaN: the callers'
/// finiteness checks refuse it.
pub fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let nan = || DMatrix::from_element(m.nrows(), m.ncols(), f64::NAN);
    if m.iter().any(|x| !x.is_finite()) {
        return nan();
    }
    let norm = m
        .column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if norm <= SELF_SCALED_NORM {
        return m.exp();
    }
    if norm.is_nan() || norm > MAX_NORM {
        return nan();
    }
    let s = norm.log2().ceil().max(0.0) as i32;
    let scaled = m * f64::powi(2.0, -s);
    let mut x = scaled.exp();
    for _ in 0..s {
        x = &x * &x;
        if x.iter().any(|v| !v.is_finite()) {
            return nan();
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit for bit nalgebra's below the threshold; to 1e-10 above it (a
    /// diagonal matrix, whose exponential is known); NaN, not a hang, for a huge or
    /// non-finite one.
    #[test]
    fn expm_is_nalgebras_when_small_and_finite_or_nan_when_huge() {
        let small = DMatrix::from_row_slice(2, 2, &[-0.3, 1.0, -2.0, -0.1]);
        assert_eq!(expm(&small), small.exp());
        let big = DMatrix::from_row_slice(2, 2, &[-2e6, 0.0, 0.0, 1.0 - 2e6]);
        let e = expm(&big);
        assert_eq!(e[(0, 1)], 0.0);
        assert_eq!(e[(0, 0)], 0.0); // e^-2e6 underflows
        // A stiff stable block with a slow one: the slow one keeps its digits.
        let mixed = DMatrix::from_row_slice(2, 2, &[-3e6, 0.0, 0.0, -0.5]);
        let e = expm(&mixed);
        assert!((e[(1, 1)] - (-0.5f64).exp()).abs() < 1e-10, "{}", e[(1, 1)]);
        let huge = DMatrix::from_row_slice(2, 2, &[0.0, 1e300, 0.0, 1e3]);
        let e = expm(&huge);
        assert!(e.iter().all(|v| v.is_nan()), "{e}");
        let inf = DMatrix::from_row_slice(2, 2, &[0.0, f64::INFINITY, 0.0, 0.0]);
        assert!(expm(&inf).iter().all(|v| v.is_nan()));
    }
}
