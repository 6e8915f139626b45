//! ns per sample of the streaming pipeline: DOB + reflected torque observer
//! (inertia, viscous, Coulomb, one ripple harmonic) + chain observers +
//! external torque (+ rigid baseline), for n = 3 and n = 10. Each iteration
//! runs 10 000 samples; criterion reports the time per iteration and the
//! throughput in samples/s.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use flexsense_estimators::actuator_identification::{ActuatorReport, Basis};
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::filters::Differentiator;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::pipeline::{Pipeline, PipelineConfig};
use flexsense_estimators::sample::MeasuredSample;

const SAMPLES: usize = 10_000;

fn pipeline(n: usize) -> Pipeline {
    let obs = ObserverConfig::paper(1e-4);
    let mut r = ActuatorReport::nominal(obs);
    r.basis = Basis::paper().with_coulomb(0.1).with_ripple(6, 4);
    r.coefficients = vec![0.0, 2e-5, 3e-6, 1e-4, 8e-4, -5e-4];
    r.standard_errors = vec![0.0; 6];
    r.fixed = vec![true, false, false, false, false, false];
    Pipeline::new(
        PipelineConfig {
            observer: obs,
            chain: ChainParameters::uniform(vec![5e-4; n], 1.5465, 8.433e-4),
            differentiator: Differentiator::Filtered { bandwidth: 600.0 },
        },
        &r,
    )
    .expect("valid pipeline")
}

fn bench(c: &mut Criterion) {
    let samples: Vec<MeasuredSample> = (0..SAMPLES)
        .map(|k| {
            let t = k as f64 * 1e-4;
            MeasuredSample {
                current: (3.0 * t).sin(),
                angle: (2.0 * t).sin() + 5.0 * t,
                velocity: 5.0,
            }
        })
        .collect();
    let mut g = c.benchmark_group("pipeline_per_10k_samples");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    for n in [3usize, 10] {
        let mut p = pipeline(n);
        g.bench_function(format!("n={n}"), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for s in &samples {
                    acc += p.step(black_box(s)).external_torque;
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
