//! Each signal kind delivers the value, timing, frequency and amplitude it
//! promises: step/pulse/window edges exact at sample instants, sine amplitude,
//! frequency and phase by DFT, multisine lines at their amplitudes with nothing
//! between, chirp instantaneous frequency at start and end, band-limited noise
//! std and a spectrum confined to its band, sample interpolation, composition.

use std::f64::consts::{PI, TAU};

use flexsense_sim::signal::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Signal, Sine, Sweep,
};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

fn run(signal: &Signal, dt: f64, n: usize) -> Vec<f64> {
    let mut g = signal.generator(dt).expect("valid signal");
    (0..n).map(|_| g.next()).collect()
}

/// Complex amplitude `(2/N) Σ x_k e^{-jω t_k}`: the peak amplitude of a line on the DFT grid.
fn line(x: &[f64], w: f64, dt: f64) -> Complex<f64> {
    let s: Complex<f64> = x
        .iter()
        .enumerate()
        .map(|(k, v)| Complex::from_polar(*v, -w * k as f64 * dt))
        .sum();
    s * (2.0 / x.len() as f64)
}

#[test]
fn constant_is_constant() {
    assert!(
        run(&Signal::Constant(-2.5), 1e-3, 100)
            .iter()
            .all(|&v| v == -2.5)
    );
}

#[test]
fn step_switches_exactly_at_its_sample_instant() {
    let x = run(
        &Signal::Step {
            time: 0.01,
            before: 1.0,
            after: 3.0,
        },
        1e-4,
        200,
    );
    assert!(x[..100].iter().all(|&v| v == 1.0));
    assert!(
        x[100..].iter().all(|&v| v == 3.0),
        "0.01 s at 1e-4 s is sample 100 (0.01/1e-4 is not exactly 100 in f64)"
    );
    // Between instants: the first sample at or after the time.
    let x = run(
        &Signal::Step {
            time: 0.01005,
            before: 0.0,
            after: 1.0,
        },
        1e-4,
        200,
    );
    assert_eq!(x.iter().position(|&v| v == 1.0), Some(101));
    // A step at t = 0 is already on at the first sample.
    assert_eq!(
        run(
            &Signal::Step {
                time: 0.0,
                before: 0.0,
                after: 2.0
            },
            1e-3,
            1
        ),
        vec![2.0]
    );
}

#[test]
fn pulse_covers_start_inclusive_to_end_exclusive() {
    let x = run(
        &Signal::Pulse {
            start: 0.002,
            width: 0.003,
            amplitude: -4.0,
        },
        1e-3,
        10,
    );
    assert_eq!(x, vec![0.0, 0.0, -4.0, -4.0, -4.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let x = run(
        &Signal::Pulse {
            start: 0.7,
            width: 0.3,
            amplitude: 1.0,
        },
        0.1,
        12,
    );
    assert_eq!(
        x.iter().filter(|&&v| v == 1.0).count(),
        3,
        "0.7, 0.8, 0.9 — not 1.0"
    );
    assert_eq!(x[7..10], [1.0, 1.0, 1.0]);
}

#[test]
fn sine_has_its_amplitude_frequency_and_phase() {
    let (dt, n) = (1e-3, 4000);
    let w = TAU * 7.0 / (n as f64 * dt); // bin 7
    let x = run(
        &Signal::Sine(Sine {
            amplitude: 2.0,
            frequency: w,
            phase: 0.3,
        }),
        dt,
        n,
    );
    assert!((x[0] - 2.0 * 0.3f64.sin()).abs() < 1e-15, "sin, not cos");
    let c = line(&x, w, dt);
    assert!((c.norm() - 2.0).abs() < 1e-9, "amplitude {}", c.norm());
    // a sin(ωt + φ) = a cos(ωt + φ - π/2): DFT phase φ - π/2.
    assert!(
        (c.arg() - (0.3 - PI / 2.0)).abs() < 1e-9,
        "phase {}",
        c.arg()
    );
    for bin in [5.0, 6.0, 8.0, 14.0] {
        assert!(
            line(&x, TAU * bin / (n as f64 * dt), dt).norm() < 1e-9,
            "energy at bin {bin}"
        );
    }
}

/// The generator turns each sine's phasor sample by sample instead of calling `sin`
/// (afresh every 1024 samples): it stays within rounding of `a sin(ω t_k + φ)`
/// evaluated directly, slow or near Nyquist, over a long run and far from `t = 0`, and
/// a sum of sines adds its lines the same way. Measured: 0.43 of the allowance below;
/// the plain rotation by `(sin ω dt, cos ω dt)`, whose phasor drifts in length by an ulp
/// a turn, measured 5.0 (slow sine).
#[test]
fn sines_by_turning_stay_within_rounding_of_sin() {
    let dt = 1e-4;
    let direct = |s: &Sine, k: usize| s.amplitude * (s.frequency * (k as f64 * dt) + s.phase).sin();
    let sines = [
        Sine {
            amplitude: 0.3,
            frequency: 2.0,
            phase: 0.0,
        },
        Sine {
            amplitude: 1.5,
            frequency: 1234.5,
            phase: -0.7,
        },
        Sine {
            amplitude: 2.0,
            frequency: 0.999 * PI / dt,
            phase: 1.1,
        },
    ];
    // The direct evaluation rounds its argument `ω t + φ` (an ulp of a large angle is
    // far more than an ulp of the sine): the difference is judged beside that.
    let slack = |s: &Sine, k: usize| {
        s.amplitude * (1e-14 + 4.0 * f64::EPSILON * (s.frequency * k as f64 * dt).abs())
    };
    let mut worst = 0.0f64;
    for s in &sines {
        let x = run(&Signal::Sine(*s), dt, 300_000);
        let mut w = 0.0f64;
        for (k, v) in x.iter().enumerate() {
            w = w.max((v - direct(s, k)).abs() / slack(s, k));
        }
        worst = worst.max(w);
    }
    let sum = run(&Signal::SumOfSines(sines.to_vec()), dt, 50_000);
    for (k, v) in sum.iter().enumerate() {
        let d: f64 = sines.iter().map(|s| direct(s, k)).sum();
        let bound: f64 = sines.iter().map(|s| slack(s, k)).sum();
        worst = worst.max((v - d).abs() / bound);
    }
    assert!(worst < 0.8, "worst difference {worst:e} of the allowance");
}

#[test]
fn sum_of_sines_has_each_line() {
    let (dt, n) = (1e-3, 5000);
    let bin = |b: f64| TAU * b / (n as f64 * dt);
    let s = Signal::SumOfSines(vec![
        Sine::new(1.0, bin(3.0)),
        Sine {
            amplitude: 0.25,
            frequency: bin(10.0),
            phase: 1.0,
        },
    ]);
    let x = run(&s, dt, n);
    assert!((line(&x, bin(3.0), dt).norm() - 1.0).abs() < 1e-9);
    assert!((line(&x, bin(10.0), dt).norm() - 0.25).abs() < 1e-9);
    assert!(line(&x, bin(6.0), dt).norm() < 1e-9);
    assert!(
        run(&Signal::SumOfSines(vec![]), dt, 5)
            .iter()
            .all(|&v| v == 0.0)
    );
}

#[test]
fn multisine_lines_are_at_their_amplitude_with_nothing_between() {
    let (dt, n) = (1e-3, 8192);
    let bin = |b: usize| TAU * b as f64 / (n as f64 * dt);
    let bins = [3, 7, 11, 20, 33];
    for phases in [
        MultisinePhases::Schroeder,
        MultisinePhases::Random { seed: 9 },
    ] {
        let s = Signal::Multisine {
            amplitude: MultisineAmplitude::Rms(1.5),
            lines: bins.iter().map(|&b| bin(b)).collect(),
            phases,
        };
        let x = run(&s, dt, n);
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        assert!((rms - 1.5).abs() < 1e-9, "rms {rms}");
        let a = 1.5 * (2.0 / bins.len() as f64).sqrt();
        for b in 1..50 {
            let m = line(&x, bin(b), dt).norm();
            let expected = if bins.contains(&b) { a } else { 0.0 };
            assert!(
                (m - expected).abs() < 1e-9,
                "{phases:?}: bin {b}: {m} vs {expected}"
            );
        }
    }
    // Per-line amplitude; Schroeder phases give a lower crest factor than random ones on many lines.
    let lines: Vec<f64> = (1..=64).map(bin).collect();
    let crest = |phases| {
        let x = run(
            &Signal::Multisine {
                amplitude: MultisineAmplitude::PerLine(0.1),
                lines: lines.clone(),
                phases,
            },
            dt,
            n,
        );
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        assert!((rms - 0.1 * (64.0f64 / 2.0).sqrt()).abs() < 1e-9);
        x.iter().fold(0.0f64, |m, v| m.max(v.abs())) / rms
    };
    let schroeder = crest(MultisinePhases::Schroeder);
    assert!(schroeder < 2.0, "Schroeder crest factor {schroeder}");
    assert!(schroeder < crest(MultisinePhases::Random { seed: 1 }));
}

#[test]
fn multisine_random_phases_follow_the_seed() {
    let s = |seed| Signal::Multisine {
        amplitude: MultisineAmplitude::PerLine(1.0),
        lines: vec![10.0, 20.0, 30.0],
        phases: MultisinePhases::Random { seed },
    };
    assert_eq!(run(&s(3), 1e-3, 300), run(&s(3), 1e-3, 300));
    assert_ne!(run(&s(3), 1e-3, 300), run(&s(4), 1e-3, 300));
}

/// Upward zero crossings `(t_mid, ω)`: between consecutive crossings the phase advances by 2π.
fn instantaneous_frequency(x: &[f64], dt: f64) -> Vec<(f64, f64)> {
    let mut crossings = Vec::new();
    for k in 1..x.len() {
        if x[k - 1] < 0.0 && x[k] >= 0.0 {
            crossings.push((k as f64 - 1.0 + x[k - 1] / (x[k - 1] - x[k])) * dt);
        }
    }
    crossings
        .windows(2)
        .map(|c| (0.5 * (c[0] + c[1]), TAU / (c[1] - c[0])))
        .collect()
}

/// Least-squares line `y = a + b t`.
fn fit_line(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (st, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, y)| (a + t, b + y));
    let (tm, ym) = (st / n, sy / n);
    let b = points.iter().map(|(t, y)| (t - tm) * (y - ym)).sum::<f64>()
        / points.iter().map(|(t, _)| (t - tm).powi(2)).sum::<f64>();
    (ym - b * tm, b)
}

#[test]
fn linear_chirp_sweeps_from_start_to_end_frequency() {
    let (dt, duration) = (1e-4, 2.0);
    let s = Signal::Chirp {
        amplitude: 0.5,
        start_frequency: 20.0,
        end_frequency: 400.0,
        duration,
        sweep: Sweep::Linear,
    };
    let x = run(&s, dt, 25_000);
    assert_eq!(x[0], 0.0);
    assert!(
        x[20_000..].iter().all(|&v| v == 0.0),
        "zero from t = duration on"
    );
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!((peak - 0.5).abs() < 1e-3, "amplitude {peak}");
    let f = instantaneous_frequency(&x[..20_000], dt);
    let (w0, slope) = fit_line(&f);
    assert!((w0 - 20.0).abs() < 0.1, "start frequency {w0}");
    assert!(
        (w0 + slope * duration - 400.0).abs() < 0.5,
        "end frequency {}",
        w0 + slope * duration
    );
    for &(t, w) in &f {
        assert!((w - (20.0 + 190.0 * t)).abs() < 0.05, "ω({t}) = {w}");
    }
}

#[test]
fn logarithmic_chirp_sweeps_exponentially() {
    let (dt, duration) = (1e-4, 3.0);
    let s = Signal::Chirp {
        amplitude: 1.0,
        start_frequency: 30.0,
        end_frequency: 600.0,
        duration,
        sweep: Sweep::Logarithmic,
    };
    let x = run(&s, dt, 30_000);
    let f: Vec<(f64, f64)> = instantaneous_frequency(&x, dt)
        .into_iter()
        .map(|(t, w)| (t, w.ln()))
        .collect();
    let (ln_w0, rate) = fit_line(&f);
    assert!(
        (ln_w0.exp() / 30.0 - 1.0).abs() < 0.005,
        "start frequency {}",
        ln_w0.exp()
    );
    assert!(
        ((ln_w0 + rate * duration).exp() / 600.0 - 1.0).abs() < 0.005,
        "end frequency {}",
        (ln_w0 + rate * duration).exp()
    );
}

fn spectrum(x: &[f64]) -> Vec<f64> {
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::new()
        .plan_fft_forward(buf.len())
        .process(&mut buf);
    buf.iter().map(|c| c.norm_sqr()).collect()
}

#[test]
fn band_limited_noise_has_its_std_and_stays_in_its_band() {
    let (dt, std, low, high) = (1e-3, 0.5, 50.0, 500.0);
    let s = Signal::BandLimitedNoise {
        std,
        low,
        high,
        seed: 11,
    };
    let n = 1 << 20; // one period
    let x = run(&s, dt, n);
    let mean = x.iter().sum::<f64>() / n as f64;
    let full = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    assert!(
        mean.abs() < 1e-12 && (full / std - 1.0).abs() < 1e-9,
        "over a period: mean {mean}, std {full}"
    );
    // Over a 100 s record (not a whole period) the std is within a few %.
    let part = (x[..100_000].iter().map(|v| v * v).sum::<f64>() / 1e5).sqrt();
    assert!(
        (part / std - 1.0).abs() < 0.03,
        "std over 1e5 samples {part}"
    );
    let p = spectrum(&x);
    let resolution = TAU / (n as f64 * dt);
    let (mut inside, mut outside, mut in_band) = (0.0, 0.0, Vec::new());
    for (m, &e) in p.iter().enumerate().take(n / 2 + 1) {
        let w = m as f64 * resolution;
        if w >= low && w <= high {
            inside += e;
            in_band.push(e);
        } else {
            outside += e;
        }
    }
    assert!(
        outside < 1e-20 * inside,
        "out-of-band energy {}",
        outside / inside
    );
    // Flat: every line in the band carries the same power.
    let (lo, hi) = in_band
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    assert!(hi / lo < 1.0 + 1e-6, "band not flat: {lo}..{hi}");
    // Periodic with period 2^20 samples; seeded.
    let mut g = s.generator(dt).unwrap();
    let first: Vec<f64> = (0..10).map(|_| g.next()).collect();
    for _ in 10..n {
        g.next();
    }
    assert_eq!(first, (0..10).map(|_| g.next()).collect::<Vec<_>>());
    let other = run(
        &Signal::BandLimitedNoise {
            std,
            low,
            high,
            seed: 12,
        },
        dt,
        1000,
    );
    assert_ne!(x[..1000], other[..]);
}

#[test]
fn samples_interpolate_linearly_and_hold_the_ends() {
    let s = SampledSignal::new(vec![1.0, 2.0, 4.0], vec![0.0, 2.0, -2.0]).unwrap();
    let x = run(&Signal::Samples(s.clone()), 0.5, 12);
    assert_eq!(
        x,
        vec![
            0.0, 0.0, 0.0, 1.0, 2.0, 1.0, 0.0, -1.0, -2.0, -2.0, -2.0, -2.0
        ]
    );
    assert_eq!(s.value_at(3.0), 0.0);
    assert_eq!(s.value_at(-10.0), 0.0);
    assert_eq!(s.value_at(1.5), 1.0);
    assert_eq!(s.value_at(99.0), -2.0);
    let one = SampledSignal::new(vec![0.5], vec![7.0]).unwrap();
    assert!(
        run(&Signal::Samples(one), 0.25, 6)
            .iter()
            .all(|&v| v == 7.0)
    );
}

#[test]
fn sum_scaled_delayed_and_window_compose() {
    let dt = 1e-3;
    let step = Signal::Step {
        time: 0.01,
        before: 0.0,
        after: 1.0,
    };
    let s = Signal::Sum(vec![
        Signal::Constant(0.5),
        Signal::Scaled {
            gain: -2.0,
            signal: Box::new(Signal::Delayed {
                delay: 0.005,
                signal: Box::new(step.clone()),
            }),
        },
    ]);
    let x = run(&s, dt, 30);
    assert!(x[..15].iter().all(|&v| v == 0.5));
    assert!(
        x[15..].iter().all(|&v| v == 0.5 - 2.0),
        "delayed step at 0.015 s = sample 15"
    );
    assert!(run(&Signal::Sum(vec![]), dt, 3).iter().all(|&v| v == 0.0));
    // Delaying a sine is a phase shift, also before the delay.
    let w = 30.0;
    let d = run(
        &Signal::Delayed {
            delay: 0.0123,
            signal: Box::new(Signal::Sine(Sine::new(1.0, w))),
        },
        dt,
        100,
    );
    for (k, v) in d.iter().enumerate() {
        assert!((v - (w * (k as f64 * dt - 0.0123)).sin()).abs() < 1e-12);
    }
    // Window gates to [start, end).
    let win = Signal::Window {
        start: 0.003,
        end: Some(0.006),
        signal: Box::new(Signal::Constant(2.0)),
    };
    assert_eq!(
        run(&win, dt, 8),
        vec![0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.0]
    );
    let open = Signal::Window {
        start: 0.003,
        end: None,
        signal: Box::new(Signal::Constant(2.0)),
    };
    assert_eq!(run(&open, dt, 5), vec![0.0, 0.0, 0.0, 2.0, 2.0]);
}

#[test]
fn delayed_noise_is_interpolated_between_its_samples() {
    let dt = 1e-3;
    let noise = Signal::BandLimitedNoise {
        std: 1.0,
        low: 1.0,
        high: 100.0,
        seed: 2,
    };
    let x = run(&noise, dt, 200);
    let whole = run(
        &Signal::Delayed {
            delay: 3.0 * dt,
            signal: Box::new(noise.clone()),
        },
        dt,
        200,
    );
    assert_eq!(
        whole[3..],
        x[..197],
        "a whole-sample delay shifts the sequence exactly"
    );
    let half = run(
        &Signal::Delayed {
            delay: 0.5 * dt,
            signal: Box::new(noise),
        },
        dt,
        200,
    );
    for k in 1..200 {
        assert!((half[k] - 0.5 * (x[k] + x[k - 1])).abs() < 1e-12);
    }
}

#[test]
fn reset_restarts_every_kind_bit_identically() {
    let dt = 1e-3;
    let s = Signal::Sum(vec![
        Signal::BandLimitedNoise {
            std: 1.0,
            low: 5.0,
            high: 200.0,
            seed: 1,
        },
        Signal::Samples(SampledSignal::new(vec![0.0, 0.05, 0.2], vec![1.0, -1.0, 3.0]).unwrap()),
        Signal::Chirp {
            amplitude: 1.0,
            start_frequency: 1.0,
            end_frequency: 100.0,
            duration: 0.3,
            sweep: Sweep::Linear,
        },
        Signal::Shaped {
            signal: Box::new(Signal::Pulse {
                start: 0.01,
                width: 0.02,
                amplitude: 1.0,
            }),
            shapers: vec![
                flexsense_sim::signal::Shaper::Zvd {
                    frequency: 93.23,
                    damping_ratio: 0.02,
                },
                flexsense_sim::signal::Shaper::Notch {
                    frequency: 277.71,
                    width: 20.0,
                },
            ],
        },
    ]);
    let mut g = s.generator(dt).unwrap();
    let a: Vec<u64> = (0..400).map(|_| g.next().to_bits()).collect();
    assert_eq!(g.index(), 400);
    g.reset();
    assert_eq!(g.index(), 0);
    let b: Vec<u64> = (0..400).map(|_| g.next().to_bits()).collect();
    assert_eq!(a, b);
    let mut clone = s.generator(dt).unwrap();
    assert_eq!(
        a,
        (0..400).map(|_| clone.next().to_bits()).collect::<Vec<_>>()
    );
}

/// Where a signal's sampled data runs out, through sums, delays and windows.
#[test]
fn samples_end_follows_delays_sums_and_windows() {
    use flexsense_sim::signal::{SampledSignal, Signal};
    let data = || Signal::Samples(SampledSignal::new(vec![0.0, 2.0], vec![1.0, 3.0]).unwrap());
    assert_eq!(data().samples_end(), Some((2.0, None)));
    assert_eq!(Signal::Constant(1.0).samples_end(), None);
    let delayed = Signal::Delayed {
        delay: 0.5,
        signal: Box::new(data()),
    };
    assert_eq!(delayed.samples_end(), Some((2.5, None)));
    let sum = Signal::Sum(vec![Signal::Constant(0.1), delayed, data()]);
    assert_eq!(sum.samples_end(), Some((2.0, None)), "the earliest end");
    let window = |end: Option<f64>| Signal::Window {
        start: 0.0,
        end,
        signal: Box::new(data()),
    };
    assert_eq!(window(Some(3.0)).samples_end(), Some((2.0, Some(3.0))));
    assert_eq!(
        window(Some(1.5)).samples_end(),
        None,
        "closed before it ends"
    );
    assert_eq!(window(None).samples_end(), Some((2.0, None)));
}
