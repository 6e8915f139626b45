//! The whole `run` path without sinks, per control sample: the simulator, the paper's
//! pipeline, the Kalman filter and the metrics, judged sample by sample
//! (`simulated::execute_bounded`, what `check`, `sweep` and `run --no-rerun` use), on
//! the plant of `tests/data/sweep_small.toml` (ripple, Coulomb friction, `lab` sensors;
//! identification phases skipped, so the main run is all there is) at 10 kHz, 1 s,
//! with `n` equal masses and a plain sine input (a ZVD shaper at every mode is a FIR as
//! long as the modes' periods together: 12 000 taps at n = 10, which would be what this
//! measures).
//!
//! `cargo bench --profile dev -p flexsense --bench run`; criterion's throughput line
//! reads "elem/s" = control samples per second (its inverse is the cost per sample).

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use flexsense::scenario;
use flexsense::simulated;

/// The bench scenario with `n` masses and the given methods.
fn plan(n: usize, methods: &str) -> scenario::convert::Plan {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let list = |v: &str| vec![v; n].join(", ");
    let text = text
        .replace(
            "inertias_kgm2 = [5.1529e-4, 5.1529e-4, 6.1927e-4]",
            &format!("inertias_kgm2 = [{}]", list("5.1529e-4")),
        )
        .replace(
            "inertias_kgm2 = [5.2508e-4, 5.0498e-4, 6.3475e-4]",
            &format!("inertias_kgm2 = [{}]", list("5.2508e-4")),
        )
        .replace("mass = 3", &format!("mass = {n}"))
        .replace(
            "[plant.sensors]",
            "[plant.timing]\nsample_period_s = 1e-4\n\n[plant.sensors]",
        )
        .replace("duration_s = 6.0", "duration_s = 1.0")
        .replace("settle_s = 2.0", "settle_s = 0.2")
        .replace(
            "input = { kind = \"shaped\", shaper = \"zvd\", signal = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 1.3 } }",
            "input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 1.3 }",
        )
        .replace(
            "methods = [\"paper\", \"rigid\", \"kalman\"]",
            &format!("methods = {methods}"),
        )
        .replace("\"external_torque.rigid.nrmse\" = 0.75", "");
    let s = scenario::parse(&path, text.into_bytes()).expect("bench scenario");
    scenario::convert::plan(&s, None).expect("bench plan")
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("run_bounded");
    g.sample_size(10);
    for (n, methods, label) in [
        (
            3,
            "[\"paper\", \"rigid\", \"kalman\"]",
            "paper_rigid_kalman",
        ),
        (3, "[\"paper\", \"rigid\"]", "paper_rigid"),
        (
            10,
            "[\"paper\", \"rigid\", \"kalman\"]",
            "paper_rigid_kalman",
        ),
        (
            30,
            "[\"paper\", \"rigid\", \"kalman\"]",
            "paper_rigid_kalman",
        ),
        (10, "[\"paper\", \"rigid\"]", "paper_rigid"),
        (30, "[\"paper\", \"rigid\"]", "paper_rigid"),
        (
            100,
            "[\"paper\", \"rigid\", \"kalman\"]",
            "paper_rigid_kalman",
        ),
        (100, "[\"paper\", \"rigid\"]", "paper_rigid"),
    ] {
        let p = plan(n, methods);
        let samples = simulated::recorded_samples(&p) as u64;
        g.throughput(Throughput::Elements(samples));
        g.bench_with_input(BenchmarkId::new(label, n), &p, |b, p| {
            b.iter(|| {
                let o = simulated::execute_bounded(p, &mut |_, _| {}).expect("run");
                assert!(!o.kept && !o.signals.is_empty());
                o
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
