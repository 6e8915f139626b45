//! A small in-place radix-2 complex FFT (used once, to precompute band-limited noise).

/// In-place FFT of `re + i·im` (length a power of two): `X_k = Σ_n x_n e^{sign·2πi kn/N}`,
/// `sign = +1.0` for the (unnormalised) inverse transform.
pub(super) fn fft_in_place(re: &mut [f64], im: &mut [f64], sign: f64) {
    let n = re.len();
    assert!(
        n.is_power_of_two() && im.len() == n,
        "fft: length must be a power of two"
    );
    let bits = n.trailing_zeros();
    if bits == 0 {
        return;
    }
    for i in 0..n {
        let j = i.reverse_bits() >> (usize::BITS - bits);
        if j > i {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let half = len / 2;
        let angle = sign * std::f64::consts::TAU / len as f64;
        // Twiddles computed directly (not by recurrence) to keep rounding small.
        for k in 0..half {
            let (s, c) = (angle * k as f64).sin_cos();
            let mut start = 0;
            while start < n {
                let (a, b) = (start + k, start + k + half);
                let (br, bi) = (re[b] * c - im[b] * s, re[b] * s + im[b] * c);
                re[b] = re[a] - br;
                im[b] = im[a] - bi;
                re[a] += br;
                im[a] += bi;
                start += len;
            }
        }
        len *= 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_direct_dft() {
        let n = 16;
        let x: Vec<f64> = (0..n).map(|i| ((i * 7 + 3) % 5) as f64 - 2.0).collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; n]);
        fft_in_place(&mut re, &mut im, -1.0);
        for k in 0..n {
            let (mut dr, mut di) = (0.0, 0.0);
            for (i, v) in x.iter().enumerate() {
                let a = -std::f64::consts::TAU * (k * i) as f64 / n as f64;
                dr += v * a.cos();
                di += v * a.sin();
            }
            assert!(
                (re[k] - dr).abs() < 1e-12 && (im[k] - di).abs() < 1e-12,
                "bin {k}"
            );
        }
    }
}
