//! ns per control sample of the rapier engine beside the exact engine, on the same chain
//! (Table I, `dt = 1e-4`, sine current), with and without the lever contact.
#![allow(missing_docs)] // criterion_group!/criterion_main! generate undocumented public items

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use flexsense_sim::signal::Sine;
use flexsense_sim::{
    Chain, EngineChoice, RapierContact, RapierSettings, RapierSprings, Signal, SimConfig, Simulator,
};

fn config(engine: EngineChoice) -> SimConfig {
    let mut c = SimConfig::new(
        Chain::paper_table1(8.433e-4),
        Signal::Sine(Sine::new(0.3, 3.0)),
    );
    c.engine = engine;
    c
}

fn bench(cr: &mut Criterion) {
    let rapier = |substeps, springs, contact| {
        EngineChoice::Rapier(RapierSettings {
            substeps,
            springs,
            contact,
        })
    };
    let cases = [
        ("exact", EngineChoice::Exact),
        ("substepped", EngineChoice::Substepped),
        ("rapier x1", rapier(1, RapierSprings::AppliedTorques, None)),
        (
            "rapier x10",
            rapier(10, RapierSprings::AppliedTorques, None),
        ),
        (
            "rapier x10 joint motors",
            rapier(10, RapierSprings::JointMotors, None),
        ),
        (
            "rapier x10 contact",
            rapier(
                10,
                RapierSprings::AppliedTorques,
                Some(RapierContact::default()),
            ),
        ),
    ];
    for (name, engine) in cases {
        let mut sim = Simulator::new(config(engine)).unwrap();
        // Past the first impact, so the contact case measures touching and free phases.
        for _ in 0..5_000 {
            sim.step();
        }
        cr.bench_function(&format!("table1/{name}"), |b| {
            b.iter(|| black_box(sim.step().truth.motor_angle))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
