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
//! reads "elem/s" = control samples per second (its inverse is the cost per sample,
//! the run's setup included). `run_bounded_setup` times the same runs 0.01 s long
//! (100 samples): the setup (the plant's and the estimators' matrices, O(n³) once),
//! so that the cost per sample of a long run is `(run − setup) / 9 900`.
//! `run_bounded_loop` times the 1 s runs' main loop alone (from the progress report
//! of its first sample to that of its end, every sample through the simulator, the
//! estimators and the metrics), so that its time / 9 999 is the cost per sample
//! without the subtraction: at long chains the setup's noise (seconds, ±10 %) would
//! swamp the difference. Its "elem/s" is samples per second of that loop.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

#[path = "../tests/common/long_chain.rs"]
mod long_chain;

use std::time::{Duration, Instant};

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use flexsense::scenario;
use flexsense::simulated;

/// The bench scenario with `n` masses and the given methods, 1 s long, or 0.01 s when
/// `setup_only`.
fn plan(n: usize, methods: &str, setup_only: bool) -> scenario::convert::Plan {
    let (path, text) = long_chain::sweep_small_with_masses(n);
    let text = text
        .replace(
            "[plant.sensors]",
            "[plant.timing]\nsample_period_s = 1e-4\n\n[plant.sensors]",
        )
        .replace(
            "duration_s = 6.0",
            if setup_only {
                "duration_s = 0.01"
            } else {
                "duration_s = 1.0"
            },
        )
        .replace(
            "settle_s = 2.0",
            if setup_only {
                "settle_s = 0.005"
            } else {
                "settle_s = 0.2"
            },
        )
        .replace(
            "methods = [\"paper\", \"rigid\", \"kalman\"]",
            &format!("methods = {methods}"),
        );
    let s = scenario::parse(&path, text.into_bytes()).expect("bench scenario");
    scenario::convert::plan(&s, None).expect("bench plan")
}

fn bench(c: &mut Criterion) {
    let with_kalman = "[\"paper\", \"rigid\", \"kalman\"]";
    let without = "[\"paper\", \"rigid\"]";
    let cases = [
        (3, with_kalman, "paper_rigid_kalman"),
        (3, without, "paper_rigid"),
        (10, with_kalman, "paper_rigid_kalman"),
        (10, without, "paper_rigid"),
        (30, with_kalman, "paper_rigid_kalman"),
        (30, without, "paper_rigid"),
        (100, with_kalman, "paper_rigid_kalman"),
        (100, without, "paper_rigid"),
        (300, with_kalman, "paper_rigid_kalman"),
        (300, without, "paper_rigid"),
    ];
    for (group, setup_only) in [("run_bounded", false), ("run_bounded_setup", true)] {
        let mut g = c.benchmark_group(group);
        g.sample_size(10);
        for (n, methods, label) in cases {
            let p = plan(n, methods, setup_only);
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
    let mut g = c.benchmark_group("run_bounded_loop");
    g.sample_size(10);
    // The same number of runs in every sample (as many as the warm-up's wall time per
    // run allows: one at long chains, whose setup the loop's time leaves out).
    g.sampling_mode(SamplingMode::Flat);
    for (n, methods, label) in cases {
        let p = plan(n, methods, false);
        let samples = simulated::recorded_samples(&p) as u64;
        g.throughput(Throughput::Elements(samples));
        g.bench_with_input(BenchmarkId::new(label, n), &p, |b, p| {
            b.iter_custom(|iters| (0..iters).map(|_| main_loop(p)).sum())
        });
    }
    g.finish();
}

/// The time of `p`'s main loop: from the progress report of its first sample to that of
/// its end (`execute_bounded` reports `("main run", 0.0)` before the first sample and
/// `("main run", 1.0)` after the last).
fn main_loop(p: &scenario::convert::Plan) -> Duration {
    let mut start = None;
    let mut took = None;
    let o = simulated::execute_bounded(p, &mut |what, done| {
        if what == "main run" && done == 0.0 {
            start = Some(Instant::now());
        } else if what == "main run" && done == 1.0 {
            took = start.map(|s| s.elapsed());
        }
    })
    .expect("run");
    assert!(!o.kept && !o.signals.is_empty());
    took.expect("the main run reports its start and its end")
}

criterion_group!(benches, bench);
criterion_main!(benches);
