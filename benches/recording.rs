//! The recording step (docs/DESIGN.md §6): building the whole `.rrd` of a finished run in
//! memory, with the default rates (100 Hz 3D view, 500 Hz signal plots), on
//!
//! - the flagship `paper_ivd_external_torque` (10 s at 10 kHz: 100 000 samples, paper,
//!   rigid and Kalman), and
//! - `sensors_ideal` lengthened to 60 s (600 000 samples at 10 kHz, paper and rigid).
//!
//! The setup prints each recording's size per control sample and the run's compute time
//! (`simulated::execute`, for the "recording adds at most 50 %" comparison).

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::path::Path;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use flexsense::recording::{self, RecordOptions};
use flexsense::{scenario, simulated};

fn outcome(file: &str, edit: impl Fn(String) -> String) -> simulated::Outcome {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("scenarios").join(file);
    let text = edit(std::fs::read_to_string(&path).expect("scenario"));
    let s = scenario::parse(&path, text.into_bytes()).expect("scenario");
    let plan = scenario::convert::plan(&s, None).expect("plan");
    let start = Instant::now();
    let outcome = simulated::execute(&plan, &mut |_, _| {}).expect("simulation");
    let compute = start.elapsed().as_secs_f64();
    let bytes =
        recording::record_to_bytes(&outcome.data, RecordOptions::default()).expect("recording");
    let samples = outcome.data.time.len();
    eprintln!(
        "{file}: {samples} samples, compute {compute:.2} s, recording {} bytes = {:.1} bytes/sample",
        bytes.len(),
        bytes.len() as f64 / samples as f64
    );
    outcome
}

fn bench(c: &mut Criterion) {
    let flagship = outcome("paper_ivd_external_torque.toml", |t| t);
    let long = outcome("sensors_ideal.toml", |t| {
        let t = t.replace("[run]\nduration_s = 10.0", "[run]\nduration_s = 60.0");
        assert!(
            t.contains("[run]\nduration_s = 60.0"),
            "the run length did not change"
        );
        t
    });
    let mut g = c.benchmark_group("recording");
    g.sample_size(10);
    g.bench_function("flagship_10s_10khz", |b| {
        b.iter(|| recording::record_to_bytes(&flagship.data, RecordOptions::default()).unwrap())
    });
    g.bench_function("table1_60s_10khz_paper_rigid", |b| {
        b.iter(|| recording::record_to_bytes(&long.data, RecordOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
