//! `flexsense estimate` on a 10-minute 1 kHz run log (600 000 samples): reading the three
//! logs and running every estimator (`paper`, `rigid`, `rigid_motion`, `kalman` with its
//! frequency detected, two passes; and again with the Kalman filter tuned by its
//! innovation likelihood plus its smoother) after both identification phases. The logs are exported from `scenarios/logs_demo.toml` with the run
//! lengthened to 600 s, into a temporary directory, in the setup.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use flexsense::estimate::{self, LogPaths};
use flexsense::rig::{self, LogKind};
use flexsense::{logs, scenario, simulated};

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("scenarios/logs_demo.toml");
    let text = std::fs::read_to_string(&path)
        .expect("logs_demo.toml")
        .replace("[run]\nduration_s = 8.0", "[run]\nduration_s = 600.0")
        .replace(
            "methods = [\"paper\", \"rigid\", \"kalman\"]",
            "methods = [\"paper\", \"rigid\", \"rigid_motion\", \"kalman\"]",
        );
    assert!(
        text.contains("duration_s = 600.0") && text.contains("\"rigid_motion\", \"kalman\"]"),
        "the run length or the methods did not change"
    );
    let s = scenario::parse(&path, text.into_bytes()).expect("scenario");
    let plan = scenario::convert::plan(&s, None).expect("plan");
    let outcome = simulated::execute(&plan, &mut |_, _| {}).expect("simulation");
    let dir = tempfile::tempdir().expect("tempdir");
    estimate::export_logs(dir.path(), &plan, &outcome).expect("export");
    let paths = LogPaths {
        unloaded: Some(dir.path().join("unloaded.csv")),
        rigid: Some(dir.path().join("rigid.csv")),
        run: dir.path().join("run.csv"),
        resample: flexsense::logs::Resample::Refuse,
        band: None,
        detrend: false,
    };
    // The rig file carries the scenario's Kalman tuning (two passes: "harmonic_detect").
    let rig_path = dir.path().join("rig.toml");
    let rig = rig::load(&rig_path).expect("rig");

    let mut g = c.benchmark_group("estimate");
    g.sample_size(10);
    g.bench_function("read_run_log_600k", |b| {
        b.iter(|| logs::read(&paths.run, &rig.log_spec(LogKind::Run)).expect("log"))
    });
    g.bench_function("estimate_10min_1khz_all_methods", |b| {
        b.iter(|| estimate::estimate_logs(&rig, &paths, &mut |_, _| {}).expect("estimate"))
    });
    // The Kalman filter tuned by its innovation likelihood (`torque_model =
    // "likelihood"`: a grid and golden-section search over three torque models and
    // the model-torque floor, about 90 steady-state filter passes over at most
    // 30 000 scored samples each) instead of the two-pass detection, and its
    // smoother (`kalman_rts`) besides.
    let mut tuned = rig.clone();
    tuned.setup.estimators.kalman.detect_frequency_after = None;
    tuned.setup.estimators.kalman.tune_after = Some(rig.setup.settle);
    tuned
        .setup
        .estimators
        .methods
        .push(flexsense::setup::Method::KalmanRts);
    g.bench_function(
        "estimate_10min_1khz_all_methods_kalman_likelihood_and_rts",
        |b| b.iter(|| estimate::estimate_logs(&tuned, &paths, &mut |_, _| {}).expect("estimate")),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
