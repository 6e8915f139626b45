//! Per-sample cost of the Kalman external-torque estimator (steady-state and
//! time-varying gain) and the cost of one full-band impedance fit.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use flexsense_estimators::actuator_identification::ActuatorReport;
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::fullband_identification::{
    ExcitationDesign, FullbandIdentification, LinePhasor, chain_resonances, driving_point_impedance,
};
use flexsense_estimators::kalman::{GainMode, KalmanConfig, KalmanEstimator};
use flexsense_estimators::sample::MeasuredSample;
use nalgebra::Complex;
use std::hint::black_box;

const TABLE1: [f64; 3] = [5.1529e-4, 5.1529e-4, 6.1927e-4];

fn kalman(c: &mut Criterion) {
    let dt = 1e-3;
    let report = ActuatorReport::nominal(ObserverConfig::paper(dt));
    for n in [3usize, 10] {
        let inertias: Vec<f64> = (0..n).map(|i| TABLE1[i % 3]).collect();
        let chain = ChainParameters::uniform(inertias, 1.5465, 8.433e-4);
        for gain in [GainMode::SteadyState, GainMode::TimeVarying] {
            let mut cfg = KalmanConfig::new(chain.clone(), dt);
            cfg.gain = gain;
            let mut f = KalmanEstimator::new(cfg, &report).unwrap();
            let mut k = 0u64;
            c.bench_function(&format!("kalman step n={n} {gain:?}"), |b| {
                b.iter(|| {
                    k += 1;
                    let t = k as f64 * dt;
                    let s = MeasuredSample {
                        current: 0.1 * (3.0 * t).sin(),
                        angle: 0.01 * (3.0 * t).sin(),
                        velocity: 0.0,
                    };
                    black_box(f.step(black_box(&s)).external_torque)
                })
            });
        }
        let cfg = KalmanConfig::new(chain.clone(), dt);
        c.bench_function(&format!("kalman new (DARE) n={n}"), |b| {
            b.iter(|| black_box(KalmanEstimator::new(cfg.clone(), &report).unwrap()))
        });
    }
}

fn fullband(c: &mut Criterion) {
    let truth = ChainParameters::uniform(TABLE1.to_vec(), 1.5465, 8.433e-4);
    let (free, _) = chain_resonances(2.4e-5, &truth);
    let exc = ExcitationDesign::new(1e-3, 10.0, free, 0.5)
        .design()
        .unwrap();
    let phasors: Vec<LinePhasor> = exc
        .lines
        .iter()
        .map(|&w| {
            let angle = Complex::new(1e-3, 2e-4);
            let z = driving_point_impedance(&truth.inertias, &truth.stiffness, &truth.damping, w);
            LinePhasor {
                frequency: w,
                torque: z * angle,
                angle,
                log_std: 1.0,
            }
        })
        .collect();
    let guess = ChainParameters::uniform(TABLE1.to_vec(), 1.3 * 1.5465, 2.0 * 8.433e-4);
    let ident = FullbandIdentification::new(1e-3, guess, &exc, 0.0);
    c.bench_function(
        &format!("fullband uniform fit, {} lines", exc.lines.len()),
        |b| b.iter(|| black_box(ident.identify_phasors(&phasors).unwrap())),
    );
}

criterion_group!(benches, kalman, fullband);
criterion_main!(benches);
