//! ns per control sample (`Simulator::step`: signals, engine, truth, sensors)
//! for n = 3, 30, 100, 300 masses (the simulator's maximum), linear and nonlinear actuator, and the paper scenarios'
//! nonlinear plant on the exponential and the RK4 engine.
#![allow(missing_docs)] // criterion_group!/criterion_main! generate undocumented public items

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use flexsense_sim::signal::Sine;
use flexsense_sim::{Chain, EngineChoice, Harmonic, Signal, SimConfig, Simulator, Substeps};

fn config(n: usize, nonlinear: bool, engine: EngineChoice) -> SimConfig {
    // Table I's links and masses, repeated: the fastest mode (the motor's, ~277 rad/s)
    // does not change with n, so neither does the automatic substep count.
    let chain = Chain::uniform(vec![5.1529e-4; n], 1.5465, 8.433e-4);
    let mut c = SimConfig::new(chain, Signal::Sine(Sine::new(0.5, 3.0)));
    c.engine = engine;
    if nonlinear {
        c.actuator.ripple = vec![Harmonic {
            order: 6,
            cos: 0.02,
            sin: 0.01,
        }];
        c.actuator.cogging = vec![Harmonic {
            order: 24,
            cos: 1e-3,
            sin: 0.0,
        }];
        c.actuator.friction.coulomb = 2e-3;
        c.actuator.friction.coulomb_velocity_scale = 0.1;
    }
    c
}

/// The `paper_*` scenarios' plant (`scenarios/paper_ivd_external_torque.toml`), 10 kHz.
fn paper(engine: EngineChoice) -> SimConfig {
    let mut c = common::paper_nonlinear(Signal::Sine(Sine::new(0.3, 2.0)));
    c.engine = engine;
    c
}

fn bench(cr: &mut Criterion) {
    for n in [3usize, 30, 100, 300] {
        for (name, nonlinear, engine) in [
            ("linear_auto", false, EngineChoice::Auto),
            ("linear_exact", false, EngineChoice::Exact),
            ("linear_substepped", false, EngineChoice::Substepped),
            ("nonlinear", true, EngineChoice::Auto),
            ("nonlinear_exponential", true, EngineChoice::Exponential),
        ] {
            if name == "nonlinear_exponential" && n > 12 {
                continue; // dense in the state, like the exact engine
            }
            if n >= 100 && engine == EngineChoice::Exact {
                continue; // dense 202 x 202 mat-vec: not a configuration anyone should run
            }
            let mut sim = Simulator::new(config(n, nonlinear, engine)).unwrap();
            let id = format!("step/n={n}/{name} ({:?})", sim.engine_kind());
            cr.bench_function(&id, |b| b.iter(|| black_box(sim.step().truth.motor_angle)));
        }
    }
    // The paper scenarios' true actuator (ripple 6 and 12, viscous and Coulomb friction,
    // +15 % inertia) on Table I's chain at 10 kHz: the exponential engine (its Taylor path;
    // what `Auto` takes there) against RK4 at its automatic substeps.
    // The same at 1 kHz, where RK4's rule (from the linear modes) takes 6 substeps and the
    // exponential engine's one substep is ETDRK4 (`Auto` takes RK4 there).
    for (rate, dt) in [("", 1e-4), (" 1 kHz", 1e-3)] {
        for engine in [
            EngineChoice::Auto,
            EngineChoice::Exponential,
            EngineChoice::Substepped,
        ] {
            if engine == EngineChoice::Auto && dt > 1e-4 {
                continue; // RK4 there, the Substepped row
            }
            let mut c = paper(engine);
            c.timing.sample_period = dt;
            let mut sim = Simulator::new(c).unwrap();
            let auto = if engine == EngineChoice::Auto {
                ", Auto"
            } else {
                ""
            };
            let id = format!(
                "step/n=3/paper_nonlinear{rate} ({:?}{auto})",
                sim.engine_kind()
            );
            cr.bench_function(&id, |b| b.iter(|| black_box(sim.step().truth.motor_angle)));
        }
    }
    // Overhead without the sine: constant input.
    let mut c = config(3, false, EngineChoice::Exact);
    c.input = Signal::Constant(0.5);
    let mut sim = Simulator::new(c).unwrap();
    cr.bench_function("step/n=3/linear_exact constant input", |b| {
        b.iter(|| black_box(sim.step().truth.motor_angle))
    });
    // Cost of a single RK4 substep, for the threshold between engines.
    let mut c = config(3, false, EngineChoice::Substepped);
    c.timing.substeps = Substeps::Fixed(10);
    let mut sim = Simulator::new(c).unwrap();
    cr.bench_function("step/n=3/linear_substepped x10", |b| {
        b.iter(|| black_box(sim.step().truth.motor_angle))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
