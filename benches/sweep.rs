//! Sweep throughput: runs per second of `flexsense sweep` on the short
//! scenario of `tests/data/sweep_small.toml` (6 s at 1 kHz, Table I chain,
//! paper, rigid and Kalman estimators, phases skipped), 16 runs per iteration on
//! rayon's pool.
//!
//! `cargo bench -p flexsense --bench sweep`; criterion's throughput line reads
//! "elem/s" = runs per second.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use flexsense::sweep::{self, SweepSpec, Vary};

const RUNS: u64 = 16;

fn bench(c: &mut Criterion) {
    let spec = SweepSpec {
        scenario: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml"),
        vary: vec![Vary::parse("plant.chain.stiffness_nm_per_rad=-30%..+30%").unwrap()],
        samples: RUNS,
        seed: 7,
        seeds: Some(4),
        shard: None,
    };
    let mut g = c.benchmark_group("sweep");
    g.throughput(Throughput::Elements(RUNS));
    g.sample_size(10);
    g.bench_function("sweep_small_runs", |b| {
        b.iter(|| {
            let s = sweep::run(&spec, &|| {}).expect("sweep");
            assert_eq!(s.rows.len(), RUNS as usize);
            s
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
