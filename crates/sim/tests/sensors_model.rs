//! Sensor model: encoder floor quantization, backward-difference velocity,
//! current offset, noise and ADC quantization/saturation, seeded reproducibility,
//! and the validation errors. Each check would catch a sign error or a factor of two.

use std::f64::consts::TAU;

use flexsense_sim::params::{Sensors, VelocityMeasurement};
use flexsense_sim::sensors::{SensorError, SensorModel};
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn model(params: Sensors) -> SensorModel {
    SensorModel::new(&params, DT).expect("valid sensors")
}

#[test]
fn ideal_defaults_pass_the_truth_through() {
    let mut s = SensorModel::new(
        &Sensors {
            velocity: VelocityMeasurement::Ideal,
            ..Sensors::default()
        },
        DT,
    )
    .unwrap();
    assert_eq!(s.angle_resolution(), 0.0);
    assert_eq!(s.current_resolution(), 0.0);
    let m = s.measure(1.234, -5.6, 0.789);
    assert_eq!((m.angle, m.velocity, m.current), (1.234, -5.6, 0.789));
}

#[test]
fn encoder_step_is_two_pi_over_counts_and_rounds_down() {
    let counts = 4096;
    let s = model(Sensors {
        encoder_counts_per_rev: Some(counts),
        ..Sensors::default()
    });
    let q = TAU / counts as f64;
    assert_eq!(s.angle_resolution(), q);
    assert_eq!(s.quantize_angle(2.5 * q), 2.0 * q);
    assert_eq!(
        s.quantize_angle(-0.5 * q),
        -q,
        "floor, not truncation toward zero"
    );
    assert_eq!(s.quantize_angle(TAU + 0.25 * q), counts as f64 * q);
    // 1000 readings over one revolution hit exactly multiples of q, each within one count below the truth.
    for i in 0..1000 {
        let theta = -3.0 + 6.0 * i as f64 / 1000.0;
        let r = s.quantize_angle(theta);
        let n = r / q;
        assert!((n - n.round()).abs() < 1e-9, "not a whole count: {n}");
        assert!(r <= theta && theta - r < q * (1.0 + 1e-12));
    }
}

#[test]
fn backward_difference_velocity_is_the_difference_of_quantized_angles_over_dt() {
    let mut s = model(Sensors {
        encoder_counts_per_rev: Some(1000),
        ..Sensors::default()
    });
    let mut previous = None;
    for k in 0..500 {
        let t = k as f64 * DT;
        let theta = 2.0 * (5.0 * t).sin();
        let m = s.measure(theta, 10.0 * (5.0 * t).cos(), 0.0);
        assert_eq!(m.angle, s.quantize_angle(theta));
        match previous {
            None => assert_eq!(m.velocity, 0.0, "first sample reports 0"),
            Some(p) => assert_eq!(m.velocity, (m.angle - p) / DT),
        }
        previous = Some(m.angle);
    }
    // A constant true velocity of 1 count per sample reads exactly that (not half, not negative).
    let mut s = model(Sensors {
        encoder_counts_per_rev: Some(1000),
        ..Sensors::default()
    });
    let q = s.angle_resolution();
    s.measure(0.5 * q, 0.0, 0.0);
    assert!((s.measure(1.5 * q, 0.0, 0.0).velocity - q / DT).abs() < 1e-9);
    s.reset();
    assert_eq!(
        s.measure(7.5 * q, 0.0, 0.0).velocity,
        0.0,
        "reset forgets the previous angle"
    );
}

#[test]
fn ideal_velocity_is_the_true_velocity() {
    let mut s = model(Sensors {
        encoder_counts_per_rev: Some(16),
        velocity: VelocityMeasurement::Ideal,
        ..Sensors::default()
    });
    assert_eq!(s.measure(0.1, 3.25, 0.0).velocity, 3.25);
    assert_eq!(s.measure(0.2, -1.5, 0.0).velocity, -1.5);
}

#[test]
fn current_offset_is_added() {
    let mut s = model(Sensors {
        current_offset: 0.3,
        ..Sensors::default()
    });
    assert_eq!(s.measure(0.0, 0.0, 1.0).current, 1.0 + 0.3);
    assert_eq!(s.measure(0.0, 0.0, -2.0).current, -2.0 + 0.3);
}

#[test]
fn current_noise_has_the_configured_std_and_zero_mean() {
    let sigma = 0.02;
    let offset = -0.1;
    let mut s = model(Sensors {
        current_noise_std: sigma,
        current_offset: offset,
        seed: 7,
        ..Sensors::default()
    });
    let n = 100_000;
    let x: Vec<f64> = (0..n)
        .map(|_| s.measure(0.0, 0.0, 0.5).current - 0.5)
        .collect();
    let mean = x.iter().sum::<f64>() / n as f64;
    let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    assert!((std / sigma - 1.0).abs() < 0.05, "std {std} vs {sigma}");
    assert!(
        (mean - offset).abs() < 5.0 * sigma / (n as f64).sqrt(),
        "mean {mean} vs offset {offset}"
    );
    // Consecutive samples are uncorrelated (white).
    let lag1 = x
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / (n as f64 * std * std);
    assert!(lag1.abs() < 0.02, "lag-1 correlation {lag1}");
}

#[test]
fn adc_step_is_two_range_over_two_to_the_bits_and_saturates() {
    let (bits, range) = (12, 10.0);
    let mut s = model(Sensors {
        current_adc_bits: Some(bits),
        current_adc_range: range,
        ..Sensors::default()
    });
    let q = 2.0 * range / 4096.0;
    assert_eq!(s.current_resolution(), q);
    assert_eq!(s.quantize_current(3.4 * q), 3.0 * q);
    assert_eq!(s.quantize_current(-3.6 * q), -4.0 * q);
    assert_eq!(
        s.measure(0.0, 0.0, 100.0).current,
        range - q,
        "positive full scale is code 2^(b-1)-1"
    );
    assert_eq!(
        s.measure(0.0, 0.0, -100.0).current,
        -range,
        "negative full scale is code -2^(b-1)"
    );
    assert_eq!(s.measure(0.0, 0.0, 9.999).current, range - q);
    for i in 0..2000 {
        let x = -9.9 + 19.8 * i as f64 / 2000.0;
        let r = s.quantize_current(x);
        assert!(
            (r - x).abs() <= q / 2.0 + 1e-12,
            "ADC error beyond half a step at {x}"
        );
    }
    // Offset and noise come before the ADC: the noisy reading is still on the ADC grid.
    let mut s = model(Sensors {
        current_adc_bits: Some(8),
        current_adc_range: 1.0,
        current_noise_std: 0.05,
        current_offset: 0.01,
        ..Sensors::default()
    });
    let q = s.current_resolution();
    assert_eq!(q, 2.0 / 256.0);
    for _ in 0..100 {
        let c = s.measure(0.0, 0.0, 0.2).current / q;
        assert_eq!(c, c.round());
    }
}

#[test]
fn one_bit_adc_has_two_levels() {
    let s = model(Sensors {
        current_adc_bits: Some(1),
        current_adc_range: 2.0,
        ..Sensors::default()
    });
    assert_eq!(s.current_resolution(), 2.0);
    assert_eq!(s.quantize_current(5.0), 0.0);
    assert_eq!(s.quantize_current(-5.0), -2.0);
    let s = model(Sensors {
        current_adc_bits: Some(32),
        current_adc_range: 1.0,
        ..Sensors::default()
    });
    assert_eq!(s.current_resolution(), 2.0 / 2f64.powi(32));
}

fn stream(params: Sensors, n: usize) -> Vec<u64> {
    let mut s = model(params);
    (0..n)
        .map(|k| {
            s.measure(0.0, 0.0, (k as f64 * 0.01).sin())
                .current
                .to_bits()
        })
        .collect()
}

#[test]
fn same_seed_gives_a_bit_identical_stream_and_different_seeds_differ() {
    let p = Sensors {
        current_noise_std: 0.1,
        seed: 42,
        ..Sensors::default()
    };
    let a = stream(p, 1000);
    assert_eq!(a, stream(p, 1000));
    let b = stream(Sensors { seed: 43, ..p }, 1000);
    assert!(
        a.iter().zip(&b).filter(|(x, y)| x != y).count() > 990,
        "seeds 42 and 43 give the same noise"
    );
    // reset restarts the noise stream.
    let mut s = model(p);
    let first: Vec<f64> = (0..50).map(|_| s.measure(0.0, 0.0, 0.0).current).collect();
    s.reset();
    let again: Vec<f64> = (0..50).map(|_| s.measure(0.0, 0.0, 0.0).current).collect();
    assert_eq!(first, again);
}

#[test]
fn current_noise_stream_does_not_depend_on_the_other_sensors() {
    let p = Sensors {
        current_noise_std: 0.1,
        seed: 5,
        ..Sensors::default()
    };
    let mut plain = model(p);
    let mut with_encoder = model(Sensors {
        encoder_counts_per_rev: Some(512),
        velocity: VelocityMeasurement::Ideal,
        current_offset: 0.5,
        ..p
    });
    for k in 0..200 {
        let theta = k as f64 * 0.01;
        let a = plain.measure(theta, 1.0, 0.0).current;
        let b = with_encoder.measure(theta, 1.0, 0.0).current - 0.5;
        assert!((a - b).abs() < 1e-12);
    }
}

fn refused(params: Sensors, dt: f64) -> SensorError {
    SensorModel::new(&params, dt).expect_err("must be refused")
}

#[test]
fn invalid_parameters_are_refused_with_the_field_named() {
    let d = Sensors::default();
    let cases: [(Sensors, f64, &str); 9] = [
        (
            Sensors {
                encoder_counts_per_rev: Some(0),
                ..d
            },
            DT,
            "sensors.encoder_counts_per_rev = 0: must be ≥ 1 count",
        ),
        (
            Sensors {
                current_noise_std: -0.1,
                ..d
            },
            DT,
            "sensors.current_noise_std = -0.1: must be finite and ≥ 0 A",
        ),
        (
            Sensors {
                current_noise_std: f64::NAN,
                ..d
            },
            DT,
            "sensors.current_noise_std = NaN",
        ),
        (
            Sensors {
                current_offset: f64::INFINITY,
                ..d
            },
            DT,
            "sensors.current_offset = inf: must be finite",
        ),
        (
            Sensors {
                current_adc_bits: Some(0),
                ..d
            },
            DT,
            "sensors.current_adc_bits = 0: must be in 1..=32",
        ),
        (
            Sensors {
                current_adc_bits: Some(33),
                ..d
            },
            DT,
            "sensors.current_adc_bits = 33",
        ),
        (
            Sensors {
                current_adc_bits: Some(12),
                current_adc_range: 0.0,
                ..d
            },
            DT,
            "sensors.current_adc_range = 0: must be finite and > 0 A",
        ),
        (
            d,
            0.0,
            "sensors.sample_period = 0: must be finite and > 0 s",
        ),
        (d, f64::NAN, "sensors.sample_period = NaN"),
    ];
    for (params, dt, message) in cases {
        let e = refused(params, dt);
        assert!(matches!(e, SensorError::InvalidParameter { .. }));
        assert!(e.to_string().starts_with(message), "{e}");
    }
    // The range is not checked when there is no ADC.
    assert!(
        SensorModel::new(
            &Sensors {
                current_adc_range: -1.0,
                ..d
            },
            DT
        )
        .is_ok()
    );
}

proptest! {
    #[test]
    fn encoder_error_is_within_one_count_below(theta in -1e3f64..1e3, counts in 1u64..2_000_000) {
        let s = model(Sensors { encoder_counts_per_rev: Some(counts), ..Sensors::default() });
        let q = s.angle_resolution();
        let r = s.quantize_angle(theta);
        prop_assert!(r <= theta + 1e-9 * q);
        prop_assert!(theta - r < q * (1.0 + 1e-9));
    }

    #[test]
    fn adc_error_is_within_half_a_step_inside_the_range(x in -0.99f64..0.99, bits in 2u32..=24, range in 0.1f64..100.0) {
        let s = model(Sensors { current_adc_bits: Some(bits), current_adc_range: range, ..Sensors::default() });
        let q = s.current_resolution();
        let v = x * range;
        if v < range - q {
            prop_assert!((s.quantize_current(v) - v).abs() <= q / 2.0 * (1.0 + 1e-12));
        }
    }

    #[test]
    fn sensor_streams_are_deterministic(seed in any::<u64>(), std in 0.0f64..1.0) {
        let p = Sensors { current_noise_std: std, encoder_counts_per_rev: Some(1024), current_adc_bits: Some(16), seed, ..Sensors::default() };
        prop_assert_eq!(stream(p, 64), stream(p, 64));
    }
}
