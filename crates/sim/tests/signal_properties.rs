//! Laws of the signal generators, by property test: the same signal gives a
//! bit-identical stream (and `reset` replays it), steps switch exactly at their
//! sample instant for any sample period, shapers have unit DC gain, and sampled
//! signals pass through their knots and stay between neighbouring values.

use flexsense_sim::signal::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Shaper, Signal, Sine, Sweep,
};
use proptest::prelude::*;

fn bits(signal: &Signal, dt: f64, n: usize) -> Vec<u64> {
    let mut g = signal.generator(dt).unwrap();
    (0..n).map(|_| g.next().to_bits()).collect()
}

/// Signals with random parameters, all valid at `dt = 1e-3` (Nyquist 3141 rad/s).
fn signal() -> impl Strategy<Value = Signal> {
    let leaf = prop_oneof![
        (-10.0f64..10.0).prop_map(Signal::Constant),
        (0.0f64..0.2, -5.0f64..5.0, -5.0f64..5.0).prop_map(|(time, before, after)| Signal::Step {
            time,
            before,
            after
        }),
        (0.1f64..3.0, 0.0f64..1000.0, -3.0f64..3.0).prop_map(|(a, w, p)| Signal::Sine(Sine {
            amplitude: a,
            frequency: w,
            phase: p
        })),
        (any::<u64>(), prop::collection::vec(1.0f64..1000.0, 1..6)).prop_map(|(seed, lines)| {
            Signal::Multisine {
                amplitude: MultisineAmplitude::Rms(1.0),
                lines,
                phases: MultisinePhases::Random { seed },
            }
        }),
        (1.0f64..100.0, 100.0f64..1000.0, 0.05f64..0.5, any::<bool>()).prop_map(
            |(w0, w1, duration, log)| Signal::Chirp {
                amplitude: 1.0,
                start_frequency: w0,
                end_frequency: w1,
                duration,
                sweep: if log {
                    Sweep::Logarithmic
                } else {
                    Sweep::Linear
                },
            }
        ),
    ];
    leaf.prop_recursive(2, 8, 3, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..3).prop_map(Signal::Sum),
            (0.0f64..0.05, inner.clone()).prop_map(|(delay, s)| Signal::Delayed {
                delay,
                signal: Box::new(s)
            }),
            (10.0f64..500.0, 0.0f64..0.3, inner).prop_map(|(w, z, s)| Signal::Shaped {
                signal: Box::new(s),
                shapers: vec![
                    Shaper::Zvd {
                        frequency: w,
                        damping_ratio: z
                    },
                    Shaper::Notch {
                        frequency: w * 1.7,
                        width: 10.0
                    }
                ],
            }),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn generators_are_deterministic_and_reset_replays(s in signal()) {
        let dt = 1e-3;
        let a = bits(&s, dt, 300);
        prop_assert_eq!(&a, &bits(&s, dt, 300));
        let mut g = s.generator(dt).unwrap();
        for _ in 0..137 { g.next(); }
        g.reset();
        prop_assert_eq!(a, (0..300).map(|_| g.next().to_bits()).collect::<Vec<_>>());
    }

    #[test]
    fn step_switches_exactly_at_its_sample(dt in 1e-5f64..1e-2, m in 0u32..5000) {
        let time = m as f64 * dt;
        let mut g = Signal::Step { time, before: 0.0, after: 1.0 }.generator(dt).unwrap();
        let first = (0..m as usize + 2).position(|_| g.next() == 1.0);
        prop_assert_eq!(first, Some(m as usize));
    }

    #[test]
    fn shapers_have_unit_dc_gain(c in -100.0f64..100.0, w in 5.0f64..2000.0, z in 0.0f64..0.9, width in 1.0f64..200.0) {
        let s = Signal::Shaped {
            signal: Box::new(Signal::Constant(c)),
            shapers: vec![Shaper::Zv { frequency: w, damping_ratio: z }, Shaper::Zvd { frequency: w / 2.0, damping_ratio: z }, Shaper::Notch { frequency: w, width }],
        };
        let mut g = s.generator(1e-4).unwrap();
        for _ in 0..2000 {
            let v = g.next();
            prop_assert!((v - c).abs() <= 1e-9 * (1.0 + c.abs()), "{} vs {}", v, c);
        }
    }

    #[test]
    fn samples_pass_through_knots_and_stay_between_neighbours(
        steps in prop::collection::vec((0.01f64..1.0, -10.0f64..10.0), 1..20), t in -1.0f64..25.0
    ) {
        let mut time = 0.0;
        let (times, values): (Vec<f64>, Vec<f64>) = steps.iter().map(|&(dt, v)| { time += dt; (time, v) }).unzip();
        let s = SampledSignal::new(times.clone(), values.clone()).unwrap();
        for (ti, vi) in times.iter().zip(&values) {
            prop_assert_eq!(s.value_at(*ti), *vi);
        }
        let v = s.value_at(t);
        let i = times.partition_point(|&ti| ti <= t);
        let (lo, hi) = if i == 0 { (values[0], values[0]) } else if i == times.len() { (values[i - 1], values[i - 1]) } else { (values[i - 1].min(values[i]), values[i - 1].max(values[i])) };
        prop_assert!(v >= lo - 1e-12 && v <= hi + 1e-12);
    }
}
