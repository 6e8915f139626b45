//! Shared test helpers: the Table I configuration, chain energy, spectra.
#![allow(dead_code)] // each test file uses a subset

use flexsense_sim::{Chain, EngineChoice, Record, Signal, SimConfig, Timing};
use rustfft::{FftPlanner, num_complex::Complex};

/// Table I's chain with the given damping, ideal actuator, `dt`.
pub fn table1(damping: f64, dt: f64, input: Signal) -> SimConfig {
    let mut c = SimConfig::new(Chain::paper_table1(damping), input);
    c.timing = Timing {
        sample_period: dt,
        ..Timing::default()
    };
    c
}

/// The paper's true actuator (the shipped `paper_*` scenarios): +15 % inertia, ripple of
/// orders 6 and 12, viscous and Coulomb friction; Table I's chain, 10 kHz.
pub fn paper_nonlinear(input: Signal) -> SimConfig {
    let mut c = table1(8.433e-4, 1e-4, input);
    c.actuator.inertia = 2.4035e-5;
    c.actuator.torque_constant = 0.0418;
    c.actuator.ripple = vec![
        flexsense_sim::Harmonic {
            order: 6,
            cos: 0.02,
            sin: -0.012,
        },
        flexsense_sim::Harmonic {
            order: 12,
            cos: 0.006,
            sin: 0.004,
        },
    ];
    c.actuator.friction.viscous = 2e-5;
    c.actuator.friction.coulomb = 1e-4;
    c.actuator.friction.coulomb_velocity_scale = 0.1;
    c
}

/// Same configuration, forced engine.
pub fn with_engine(mut c: SimConfig, e: EngineChoice) -> SimConfig {
    c.engine = e;
    c
}

/// Total mechanical energy (kinetic + spring) of sample `k` of a record, J.
pub fn energy(c: &SimConfig, r: &Record, k: usize) -> f64 {
    let t = &r.truth;
    let mut e = 0.5 * c.actuator.inertia * t.motor_velocity[k].powi(2);
    let mut prev = t.motor_angle[k];
    for i in 0..c.chain.len() {
        e += 0.5 * c.chain.inertias[i] * t.velocities[i][k].powi(2);
        let d = prev - t.angles[i][k];
        e += 0.5 * c.chain.links[i].stiffness * d * d;
        prev = t.angles[i][k];
    }
    e
}

/// DFT of `x` (no window).
pub fn dft(x: &[f64]) -> Vec<Complex<f64>> {
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::new()
        .plan_fft_forward(buf.len())
        .process(&mut buf);
    buf
}

/// Hann-windowed magnitude spectrum (first half).
pub fn hann_spectrum(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let w: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| v * (0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos()))
        .collect();
    dft(&w)[..n / 2].iter().map(|c| c.norm()).collect()
}

/// Local maxima of a spectrum, refined by a parabola through the log magnitudes:
/// (fractional bin, magnitude), sorted by magnitude, largest first.
pub fn peaks(s: &[f64]) -> Vec<(f64, f64)> {
    let mut p = Vec::new();
    for i in 2..s.len() - 1 {
        if s[i] > s[i - 1] && s[i] >= s[i + 1] {
            let (a, b, c) = (s[i - 1].ln(), s[i].ln(), s[i + 1].ln());
            let d = 0.5 * (a - c) / (a - 2.0 * b + c);
            p.push((i as f64 + d, s[i]));
        }
    }
    p.sort_by(|x, y| y.1.total_cmp(&x.1));
    p
}
