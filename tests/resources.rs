//! The command line under an address-space limit (`prlimit --as`), on the inputs that
//! once hung, aborted or ate the machine: each must be refused within seconds with a
//! message that names its field or file, never a panic, an abort or a hang.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// 1.5 GiB of address space: far below what the refused inputs would take.
const ADDRESS_SPACE: &str = "--as=1610612736";
const DEADLINE: Duration = Duration::from_secs(30);

/// Run the binary under the limit; its exit code (None: killed at the deadline) and stderr.
fn limited(dir: &Path, args: &[&str]) -> (Option<i32>, String, Duration) {
    let mut c = Command::new("prlimit");
    c.arg(ADDRESS_SPACE)
        .arg(env!("CARGO_BIN_EXE_flexsense"))
        .args(args)
        .arg("--memory-limit")
        .arg("1")
        .current_dir(dir)
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let start = Instant::now();
    let mut child = c.spawn().expect("prlimit (util-linux) runs");
    let mut err = String::new();
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    err.push_str(&reader.join().unwrap_or_default());
    (code, err, start.elapsed())
}

fn base() -> String {
    std::fs::read_to_string(root().join("tests/data/hostile_base.toml")).unwrap()
}

#[test]
fn hostile_inputs_are_refused_quickly_with_the_field_named() {
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("prlimit is not installed: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let masses = |n: usize| {
        let list = vec!["5e-4"; n].join(", ");
        base().replace(
            "inertias_kgm2 = [5e-4, 5e-4]",
            &format!("inertias_kgm2 = [{list}]"),
        )
    };
    let cases: Vec<(&str, String, &[&str], &str)> = vec![
        ("k1e306", base().replacen("stiffness_nm_per_rad = 1.5", "stiffness_nm_per_rad = 1e306", 1), &["validate"], "fastest rate"),
        ("j1e-308", base().replacen("inertias_kgm2 = [5e-4, 5e-4]", "inertias_kgm2 = [1e-308, 5e-4]", 1), &["validate"], "plant.chain.inertias_kgm2[0]"),
        ("b1e306", base().replacen("damping_nms_per_rad = 1e-3", "damping_nms_per_rad = 1e306", 1), &["validate"], "fastest rate"),
        ("m1000", masses(1000), &["validate"], "plant.chain.inertias_kgm2"),
        ("m100000", masses(100_000), &["validate"], "plant.chain.inertias_kgm2"),
        ("substeps", base().replace("sample_period_s = 1e-4", "sample_period_s = 1e-4\nsubsteps = 4000000000"), &["validate"], "plant.timing.substeps"),
        ("rapier", base().replace("[plant.chain]", "[plant]\nengine = \"rapier\"\n\n[plant.rapier]\nsubsteps = 100000000\n\n[plant.chain]"), &["validate"], "plant.rapier.substeps"),
        ("window", base().replace("differentiator = { kind = \"filtered\", bandwidth_rad_per_s = 600.0 }", "differentiator = { kind = \"savitzky_golay\", window = 1000001, order = 3 }"), &["validate"], "estimators.differentiator.window"),
        // Judged sample by sample, 2000 s would fit; kept for a CSV, it would not.
        ("duration", base().replace("duration_s = 1.0", "duration_s = 2e3"), &["run", "--no-rerun", "--csv", "csv"], "run.duration_s"),
        ("duration_kept", base().replace("duration_s = 1.0", "duration_s = 2e3").replace("methods = [\"paper\", \"rigid\"]", "methods = [\"paper\", \"rigid\", \"kalman_rts\"]"), &["check"], "kept whole: kalman_rts smooths"),
        ("devzero", base().replace("input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 3.0 }", "input = { kind = \"csv\", path = \"/dev/zero\", value_column = \"value\" }"), &["run", "--no-rerun"], "run.input.path"),
        ("amplitude", base().replace("amplitude = 0.1,", "amplitude = 1e308,"), &["run", "--no-rerun"], "at most 1e12 in magnitude"),
    ];
    for (name, text, args, expect) in cases {
        let file = dir.path().join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let mut all: Vec<&str> = args.to_vec();
        let f = file.to_string_lossy().into_owned();
        all.push(&f);
        let (code, err, took) = limited(dir.path(), &all);
        assert_eq!(code, Some(2), "{name}: exit {code:?} after {took:?}\n{err}");
        assert!(err.contains(expect), "{name}: no {expect:?} in\n{err}");
        for bad in ["panicked", "memory allocation", "SIGABRT"] {
            assert!(!err.contains(bad), "{name}: {bad}\n{err}");
        }
        assert!(took < Duration::from_secs(10), "{name}: {took:?}");
    }
}

/// A main run longer than the address space would hold kept whole (3 million samples,
/// about 7 GB kept, in 1.5 GiB of address space): `run --no-rerun` judges it sample by
/// sample, and its numbers come out.
#[test]
fn a_run_longer_than_memory_is_judged_sample_by_sample() {
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("prlimit is not installed: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("long.toml");
    std::fs::write(
        &file,
        base().replace("duration_s = 1.0", "duration_s = 300.0"),
    )
    .unwrap();
    let o = Command::new("prlimit")
        .arg(ADDRESS_SPACE)
        .arg(env!("CARGO_BIN_EXE_flexsense"))
        .args(["run", "--no-rerun"])
        .arg(&file)
        .current_dir(dir.path())
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.code().is_some_and(|c| c < 2), "{err}");
    assert!(out.contains("2999999 samples at 0.0001 s"), "{out}");
    assert!(
        out.contains("external_torque") && out.contains("paper"),
        "{out}"
    );
}

#[test]
fn a_log_past_the_memory_limit_is_refused_at_its_row() {
    if Command::new("prlimit").arg("--version").output().is_err() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let logs = root().join("scenarios/logs");
    // A 2 MB log of the rig: more rows than 1 GiB holds at this rig's cost per sample?
    // No: so the limit is lowered to make the point without a huge file.
    let text = std::fs::read_to_string(logs.join("run.csv")).unwrap();
    std::fs::write(dir.path().join("run.csv"), &text).unwrap();
    let mut c = Command::new("prlimit");
    let o = c
        .arg(ADDRESS_SPACE)
        .arg(env!("CARGO_BIN_EXE_flexsense"))
        .args(["--memory-limit", "0.005"])
        .args(common::estimate_shipped_logs(&dir.path().join("run.csv")))
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("rows: the memory limit"), "{err}");
}
