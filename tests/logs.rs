//! Measured logs: `run --export-logs` then `estimate` reproduces the run's estimates (same
//! samples, same code path); malformed logs (`tests/malformed_logs/`) each give the located
//! error listed here, never a panic; the `estimate` command's exit statuses.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use flexsense::channels::Source;
use flexsense::estimate::{self, LogPaths};
use flexsense::logs::{self, Encoder, LogSpec};
use flexsense::rig::{self, Rig};
use flexsense::scenario::{self, convert};
use flexsense::simulated;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn paths(dir: &Path) -> LogPaths {
    LogPaths {
        unloaded: Some(dir.join("unloaded.csv")),
        rigid: Some(dir.join("rigid.csv")),
        run: dir.join("run.csv"),
        resample: flexsense::logs::Resample::Refuse,
        band: None,
        detrend: false,
    }
}

/// The round trip, and the shipped `scenarios/logs/` set is what the scenario exports today.
#[test]
fn exported_logs_reproduce_the_run_estimates() {
    round_trip("logs_demo", "logs");
}

/// The same for the geared joint with its tip encoder and bearing drag
/// (`scenarios/logs_geared/`): the gears, the ground terms and the extra sensor's
/// column survive the rig file and the logs, number for number.
#[test]
fn exported_geared_logs_with_a_tip_encoder_reproduce_the_run_estimates() {
    round_trip("geared_joint", "logs_geared");
    let rig = rig::load(&root().join("scenarios/logs_geared/rig.toml")).unwrap();
    let model = &rig.setup.model;
    assert_eq!(model.physical.gear_ratios, [1.0, 4.0, 2.0]);
    assert_eq!(model.extra_sensors.len(), 1);
    // Referred to the motor: J/G², the drag /G².
    assert!((model.inertias[2] - 0.040624 / 64.0).abs() < 1e-15);
    assert!((model.ground_damping[1] - 1.65e-3 / 16.0).abs() < 1e-15);
}

fn round_trip(name: &str, shipped_dir: &str) {
    let s = scenario::load(&root().join(format!("scenarios/{name}.toml"))).unwrap();
    let plan = convert::plan(&s, None).unwrap();
    let outcome = simulated::execute(&plan, &mut |_, _| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let files = estimate::export_logs(dir.path(), &plan, &outcome).unwrap();
    assert_eq!(files.len(), 4);

    let rig = rig::load(&dir.path().join("rig.toml")).unwrap();
    assert_eq!(
        rig,
        Rig::of_plan(&plan).unwrap(),
        "the rig file round-trips"
    );
    let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
    assert!(est.warnings.is_empty(), "{:?}", est.warnings);
    assert_eq!(est.data.time, outcome.data.time);

    let mut worst = 0.0_f64;
    let mut compared = 0;
    for c in &outcome.data.channels {
        if !matches!(c.source, Source::Estimate(_) | Source::Measured) {
            continue;
        }
        let e = est
            .data
            .channel(&c.quantity, &c.source)
            .unwrap_or_else(|| panic!("estimate lacks {} {:?}", c.quantity, c.source));
        assert_eq!(e.values.len(), c.values.len());
        for (a, b) in e.values.iter().zip(&c.values) {
            worst = worst.max((a - b).abs());
        }
        compared += 1;
    }
    assert!(compared >= 10, "only {compared} channels compared");
    for p in &outcome.parameters {
        let q = est
            .parameters
            .iter()
            .find(|q| q.name == p.name && q.method == p.method)
            .unwrap_or_else(|| panic!("estimate lacks parameter {} {}", p.name, p.method));
        assert!(q.truth.is_none() && q.rel_error.is_none());
        worst = worst.max((p.estimate - q.estimate).abs());
    }
    println!("round trip: largest difference {worst:e}");
    assert!(worst <= 1e-9, "round trip differs by {worst:e}");
    // The run log carries its truth (external torque, deflections, twists): estimate
    // reports run's errors of those, number for number.
    let judged = |q: &str| {
        q == "external_torque"
            || q.ends_with(".deflection") && q.starts_with("mass")
            || q.ends_with(".twist")
    };
    let mut matched = 0;
    for r in outcome.signals.iter().filter(|r| judged(&r.name)) {
        let e = est
            .errors
            .iter()
            .find(|e| e.name == r.name && e.method == r.method)
            .unwrap_or_else(|| panic!("estimate lacks the error of {} {}", r.name, r.method));
        assert_eq!(
            (e.rmse, e.nrmse, e.max_error),
            (r.rmse, r.nrmse, r.max_error),
            "{}",
            r.name
        );
        assert_eq!(
            (e.skill, e.coverage_2sigma, e.lag_s),
            (r.skill, r.coverage_2sigma, r.lag_s),
            "{}",
            r.name
        );
        matched += 1;
    }
    assert!(matched >= 10, "only {matched} errors matched");
    assert!(est.errors.iter().all(|e| judged(&e.name)));

    for file in estimate::EXPORTED {
        let shipped = std::fs::read(root().join("scenarios").join(shipped_dir).join(file)).unwrap();
        let fresh = std::fs::read(dir.path().join(file)).unwrap();
        assert!(
            shipped == fresh,
            "scenarios/{shipped_dir}/{file} is stale: re-export with `flexsense run scenarios/{name}.toml --export-logs scenarios/{shipped_dir}`"
        );
    }
}

/// The malformed logs and the substrings their error must contain (file:line, column, reason).
const MALFORMED: &[(&str, &[&str])] = &[
    (
        "absurd_velocity.csv",
        &[
            ":31:",
            "column `velocity`",
            "1e300 rad/s is beyond any drive",
        ],
    ),
    (
        "binary_garbage.csv",
        &["binary_garbage.csv:2:", "not UTF-8"],
    ),
    (
        "comment_after_header.csv",
        &[":122:", "only before the header"],
    ),
    (
        "duplicate_column.csv",
        &[":1:", "column `position`", "appears twice"],
    ),
    (
        "empty_cell.csv",
        &[":112:", "column `current`", "empty cell"],
    ),
    ("empty_file.csv", &["empty_file.csv:", "the log is empty"]),
    (
        "empty_line_inside.csv",
        &[":102:", "empty line inside the data"],
    ),
    (
        "encoder_jump.csv",
        &[":72:", "column `position`", "more than half a revolution"],
    ),
    (
        "fractional_counts.csv",
        &[":82:", "column `position`", "must be integers"],
    ),
    (
        "gap.csv",
        &[":62:", "column `time`", "gap: 5 missing samples"],
    ),
    ("header_only.csv", &[":1:", "too short", "0 samples"]),
    (
        "infinite_current.csv",
        &[":32:", "column `current`", "not a finite number"],
    ),
    (
        "irregular_sampling.csv",
        &[":52:", "column `time`", "irregular sampling"],
    ),
    (
        "jittered_time.csv",
        &[
            "column `time`",
            "the time stamps jitter",
            "% of the period",
            "--resample linear",
        ],
    ),
    (
        "misnamed_column.csv",
        &[":1:", "column `current`", "missing column", "`curent`"],
    ),
    (
        "missing_column.csv",
        &[
            "missing_column.csv:1:",
            "column `position`",
            "missing column",
        ],
    ),
    (
        "nan_velocity.csv",
        &[":22:", "column `velocity`", "not a finite number"],
    ),
    (
        "non_numeric_current.csv",
        &[":12:", "column `current`", "not a number: \"abc\""],
    ),
    ("short_row.csv", &[":92:", "3 cells, the header has 4"]),
    (
        "time_not_increasing.csv",
        &[":42:", "column `time`", "must increase strictly"],
    ),
    ("too_short.csv", &[":21:", "too short", "20 samples"]),
];

fn malformed_spec() -> LogSpec {
    LogSpec {
        memory_bytes: u64::MAX,
        memory_taken: 0,
        row_bytes: 1,
        sample_period: 1e-3,
        tolerance: 0.01,
        encoder: Encoder::Counts(65536),
        min_duration: 0.1,
        velocity_required: false,
        resample: flexsense::logs::Resample::Refuse,
        input: flexsense::logs::Input::Current,
        sensors: Vec::new(),
    }
}

#[test]
fn every_malformed_log_gives_its_located_error() {
    let dir = root().join("tests/malformed_logs");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| Some(e.ok()?.file_name().to_string_lossy().into_owned()))
        .collect();
    on_disk.sort();
    let listed: Vec<String> = MALFORMED.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(
        on_disk, listed,
        "tests/malformed_logs/ and MALFORMED differ"
    );
    assert!(MALFORMED.len() >= 15);
    let mut failures = Vec::new();
    for (name, expect) in MALFORMED {
        let path = dir.join(name);
        let result = std::panic::catch_unwind(|| logs::read(&path, &malformed_spec()));
        match result {
            Err(_) => failures.push(format!("{name}: panicked")),
            Ok(Ok(_)) => failures.push(format!("{name}: accepted")),
            Ok(Err(e)) => {
                let msg = e.to_string();
                for x in *expect {
                    if !msg.contains(x) {
                        failures.push(format!("{name}: {msg:?} lacks {x:?}"));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn tolerated_oddities_are_warnings() {
    let mut text = String::from("# a comment\ntime,current,position,temperature\n");
    for k in 0..200 {
        text.push_str(&format!("{},0.1,{k},25\n", k as f64 * 1e-3));
    }
    text.push_str("\n\n");
    let (log, warnings) =
        logs::parse(Path::new("w.csv"), &text, &malformed_spec()).expect("accepted");
    assert!(log.velocity_differenced);
    assert_eq!(log.samples.len(), 200);
    let all: Vec<String> = warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(all.len(), 2, "{all:?}");
    assert!(all[0].contains("w.csv:2: column `temperature`: column not used"));
    assert!(all[1].contains("2 trailing empty line(s)"));
    // A spreadsheet's byte order mark, and whole counts written as floats, read as the
    // plain file does.
    let plain: String = text
        .lines()
        .filter(|l| !l.is_empty())
        .fold(String::new(), |s, l| s + l + "\n");
    let floats = plain
        .replace(",0.1,17,", ",0.1,17.0,")
        .replace(",0.1,18,", ",0.1,1.8e1,");
    assert_ne!(floats, plain);
    let (a, _) = logs::parse(Path::new("w.csv"), &plain, &malformed_spec()).unwrap();
    let (b, _) = logs::parse(
        Path::new("w.csv"),
        &format!("\u{feff}{floats}"),
        &malformed_spec(),
    )
    .unwrap();
    assert_eq!(a.samples, b.samples);
}

/// Semicolon- and tab-separated exports and quoted cells read as the comma-separated log;
/// a decimal comma is refused and named, with the cell located on its own separator.
#[test]
fn other_separators_and_quoted_cells_read_as_commas_and_a_decimal_comma_is_named() {
    let mut plain = String::from("time,current,position,velocity\n");
    for k in 0..200 {
        plain.push_str(&format!(
            "{},{},{k},{}\n",
            k as f64 * 1e-3,
            0.1 + 1e-3 * k as f64,
            0.5
        ));
    }
    let (a, _) = logs::parse(Path::new("w.csv"), &plain, &malformed_spec()).unwrap();
    let quoted: String = plain
        .lines()
        .map(|l| {
            l.split(',')
                .map(|c| format!("\"{c}\""))
                .collect::<Vec<_>>()
                .join(",")
                + "\n"
        })
        .collect();
    for (what, text) in [
        ("semicolons", plain.replace(',', ";")),
        ("tabs", plain.replace(',', "\t")),
        ("quoted", quoted.clone()),
        ("quoted, semicolons", quoted.replace(',', ";")),
    ] {
        let (b, _) = logs::parse(Path::new("w.csv"), &text, &malformed_spec())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(a.samples, b.samples, "{what}");
    }
    // A European export: semicolons and decimal commas.
    let european = plain.replace(',', ";").replace('.', ",");
    let e = logs::parse(Path::new("w.csv"), &european, &malformed_spec())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("w.csv:2: column `current`") && e.contains("\"0,1\" has a decimal comma"),
        "{e}"
    );
    // Decimal commas in a comma-separated file: more cells than the header names.
    let mut broken = plain.clone();
    broken = broken.replacen("0.101", "0,101", 1);
    let e = logs::parse(Path::new("w.csv"), &broken, &malformed_spec())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("5 cells, the header has 4 columns (decimal commas?"),
        "{e}"
    );
}

#[test]
fn a_bad_rig_file_gives_a_located_error() {
    let text = std::fs::read_to_string(root().join("scenarios/logs/rig.toml"))
        .unwrap()
        .replace("sample_period_s", "sample_periode_s");
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rig.toml:") && e.contains("did you mean `sample_period_s`"),
        "{e}"
    );
    // A phasor line given twice: named where it is (the fit was rank-deficient).
    let text = std::fs::read_to_string(root().join("scenarios/logs/rig.toml"))
        .unwrap()
        .replace(
            "lines_rad_per_s = [2.0, 4.0, 6.0]",
            "lines_rad_per_s = [2.0, 4.0, 2.0]",
        );
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rig.toml:41:") && e.contains("lines_rad_per_s[2]: 2 rad/s is line [0] again"),
        "{e}"
    );
    // Known values that would make the rotor inertia negative are refused where they are.
    let text = std::fs::read_to_string(root().join("scenarios/logs/rig.toml"))
        .unwrap()
        .replace(
            "settle_s = 0.5\nanchor = \"nominal\"",
            "known = \"values\"\nvalues = [{ term = \"inertia_mismatch\", value = -1 }]",
        );
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("values[0].value") && e.contains("the rotor inertia would be"),
        "{e}"
    );
    // A scenario given as the rig file: said once, with the command it belongs to.
    let text =
        std::fs::read_to_string(root().join("scenarios/paper_ivd_external_torque.toml")).unwrap();
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("this is a scenario (a simulated run)")
            && e.matches("unknown section").count() == 1,
        "{e}"
    );
}

/// The three logs share the memory limit, and `--band` counts the conditioned copy of
/// the run. On the shipped logs (3 masses, 2600 bytes a row; 6000 + 40 000 rows in the
/// phase logs, 0.111 GiB, and 8000 in the run log at 2712 bytes with its 7 truth
/// columns, 0.020 GiB): 0.15 GiB holds all three, not with `--band`'s second copy;
/// 0.12 GiB does not hold the run after the phase logs (each log alone would fit).
#[test]
fn the_logs_share_the_memory_limit_and_band_counts_its_copy() {
    let run = |limit: &str, band: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_flexsense"));
        c.args(common::estimate_shipped_logs(
            &root().join("scenarios/logs/run.csv"),
        ))
        .args(["--memory-limit", limit]);
        if band {
            c.args(["--band", "1..100"]);
        }
        let o = c.output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (code, err) = run("0.15", false);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = run("0.15", true);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("run.csv: 8000 rows fit the memory limit of 0.150 GiB once (0.111 GiB taken by the logs read before)")
            && err.contains("--band and --detrend keep a second copy"),
        "{err}"
    );
    let (code, err) = run("0.12", false);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("more than 3410 rows"), "{err}");
}

/// An encoder jump names its likely cause: a single-turn wrap (one revolution), counts
/// logged as rad (whole numbers), degrees logged as rad.
#[test]
fn an_encoder_jump_names_its_likely_cause() {
    let spec = LogSpec {
        encoder: Encoder::Rad,
        ..malformed_spec()
    };
    let log = |position: &dyn Fn(usize) -> f64| {
        let mut text = String::from("time,current,position\n");
        for k in 0..200 {
            text.push_str(&format!("{:?},0.01,{:?}\n", k as f64 * 1e-3, position(k)));
        }
        text
    };
    let error = |text: String| {
        logs::parse(Path::new("j.csv"), &text, &spec)
            .unwrap_err()
            .to_string()
    };
    // A single-turn position: 5.5 rad, 0.05 rad a sample, wrapping past 2π at sample 16.
    let e = error(log(&|k| (5.5 + 0.05 * k as f64) % std::f64::consts::TAU));
    assert!(
        e.contains("j.csv:18:") && e.contains("about one revolution") && !e.contains("degrees"),
        "{e}"
    );
    // Counts logged as rad: 7 counts a sample.
    let e = error(log(&|k| (7 * k) as f64));
    assert!(
        e.contains("encoder counts logged as rad") && !e.contains("degrees"),
        "{e}"
    );
    // Degrees logged as rad: 4.5° a sample.
    let e = error(log(&|k| 4.5 * k as f64 + 0.25));
    assert!(e.contains("degrees logged as rad"), "{e}");
}

/// One corrupt cell under the magnitude cap is warned about at its line; a column of
/// zeros with pulses, and an ordinary signal, are not. An integer count too large for an
/// f64 is named as such.
#[test]
fn a_spike_is_named_at_its_line_and_a_huge_count_is_too_large_not_fractional() {
    let log = |velocity: &dyn Fn(usize) -> f64| {
        let mut text = String::from("time,current,position,velocity\n");
        for k in 0..400 {
            let v = velocity(k);
            text.push_str(&format!(
                "{:?},{:?},{},{v:?}\n",
                k as f64 * 1e-3,
                0.1 + 0.01 * (k % 7) as f64,
                k % 3
            ));
        }
        text
    };
    let spikes = |text: String| -> Vec<String> {
        let (_, w) = logs::parse(Path::new("s.csv"), &text, &malformed_spec()).unwrap();
        w.iter()
            .map(|w| w.to_string())
            .filter(|w| w.contains("typical magnitude"))
            .collect()
    };
    let sine = |k: usize| (0.01 * k as f64).sin();
    assert!(spikes(log(&sine)).is_empty());
    // Pulses on a zero background: the percentile is 0, nothing is judged.
    assert!(spikes(log(&|k| if k % 100 == 0 { 50.0 } else { 0.0 })).is_empty());
    let w = spikes(log(&|k| if k == 250 { 1e11 } else { sine(k) }));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("s.csv:252: column `velocity`: 1e11 is") && w[0].contains("a corrupt cell?"),
        "{w:?}"
    );
    // A whole count past 2^53.
    let mut text = String::from("time,current,position\n");
    for k in 0..200 {
        let p = if k == 50 {
            "100000000000000000000".to_owned()
        } else {
            k.to_string()
        };
        text.push_str(&format!("{:?},0.1,{p}\n", k as f64 * 1e-3));
    }
    let e = logs::parse(Path::new("c.csv"), &text, &malformed_spec())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("c.csv:52: column `position`") && e.contains("beyond 2^53"),
        "{e}"
    );
}

#[test]
fn estimate_command_exit_statuses() {
    let bin = env!("CARGO_BIN_EXE_flexsense");
    let logs = root().join("scenarios/logs");
    let out_dir = tempfile::tempdir().unwrap();
    let report = out_dir.path().join("r.json");
    let rrd = out_dir.path().join("r.rrd");
    let ok = Command::new(bin)
        .current_dir(&logs)
        .args([
            "estimate",
            "--rig",
            "rig.toml",
            "--unloaded",
            "unloaded.csv",
            "--rigid",
            "rigid.csv",
            "--run",
            "run.csv",
        ])
        .arg("--report")
        .arg(&report)
        .arg("--save")
        .arg(&rrd)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(stdout.contains("stiffness") && stdout.contains("external_torque"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(json["parameters"][0]["truth"].is_null());
    assert!(json["signals"][0]["rms"].is_number());
    let rec = flexsense::recording::readback::load(&rrd).unwrap();
    let entities = rec.entities();
    assert!(
        entities
            .iter()
            .any(|e| e == "/signals/external_torque/paper"),
        "{entities:?}"
    );
    // The shipped run log carries its truth columns: drawn against the estimates, and
    // the report has run's errors of them.
    for e in [
        "/signals/external_torque/truth",
        "/world/external_torque/truth",
        "/signals/mass3/deflection/truth",
    ] {
        assert!(entities.iter().any(|x| x == e), "{e}: {entities:?}");
    }
    assert!(json["errors"][0]["nrmse"].is_number(), "{json}");
    assert!(
        stdout.contains("errors against the log's truth columns"),
        "{stdout}"
    );

    let bad = Command::new(bin)
        .args(common::estimate_shipped_logs(
            &root().join("tests/malformed_logs/nan_velocity.csv"),
        ))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{stderr}");
    // Drawn with the offending line and a caret under the cell (src/diagnostics.rs).
    assert!(
        stderr.contains("error: column `velocity`: NaN is not a finite number"),
        "{stderr}"
    );
    assert!(stderr.contains("nan_velocity.csv:22:14"), "{stderr}");
    assert!(stderr.contains("0.02,0.01,20,NaN"), "{stderr}");
    assert!(stderr.contains("^^^"), "{stderr}");
}

/// A rig file's Kalman tuning is validated and located like a scenario's.
#[test]
fn a_bad_kalman_tuning_in_a_rig_file_gives_a_located_error() {
    let shipped = std::fs::read_to_string(root().join("scenarios/logs/rig.toml")).unwrap();
    let text = shipped.replace(
        "model_torque_std_nm = 0.00001",
        "model_torque_std_nm = -0.00001",
    );
    assert_ne!(text, shipped);
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rig.toml:")
            && e.contains("estimators.kalman.model_torque_std_nm")
            && e.contains(">= 0"),
        "{e}"
    );
    let text = shipped.replace(
        "torque_model = \"harmonic_detect\"",
        "torque_model = \"harmonic_detekt\"",
    );
    assert_ne!(text, shipped);
    let e = rig::parse(Path::new("rig.toml"), &text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("rig.toml:") && e.contains("torque_model"), "{e}");
}

/// The shipped log set copied to `dir` with every position rewritten by `convert` (from
/// counts, 65536 per revolution), every time stamp by `time`, and the rig file's
/// `log.position` set to `position`.
fn converted_set(
    dir: &Path,
    position: &str,
    convert: &dyn Fn(f64) -> f64,
    time: &dyn Fn(f64) -> f64,
) {
    let shipped = root().join("scenarios/logs");
    for f in ["unloaded.csv", "rigid.csv", "run.csv"] {
        let text = std::fs::read_to_string(shipped.join(f)).unwrap();
        let mut out = String::new();
        for line in text.lines() {
            let cells: Vec<&str> = line.split(',').collect();
            match cells[0].parse::<f64>() {
                Ok(t) if !line.starts_with('#') => {
                    let p: f64 = cells[2].parse().unwrap();
                    let position = if position == "counts" {
                        cells[2].to_owned()
                    } else {
                        format!("{:?}", convert(p))
                    };
                    out.push_str(&format!(
                        "{:?},{},{position},{}\n",
                        time(t),
                        cells[1],
                        cells[3..].join(",")
                    ));
                }
                _ => {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
        std::fs::write(dir.join(f), out).unwrap();
    }
    let rig = std::fs::read_to_string(shipped.join("rig.toml")).unwrap();
    assert!(rig.contains("position = \"counts\""));
    std::fs::write(
        dir.join("rig.toml"),
        rig.replace(
            "position = \"counts\"",
            &format!("position = \"{position}\""),
        ),
    )
    .unwrap();
}

/// The shipped logs written into `dir` with the current column renamed `header` and
/// each current `i` written as `value(i)` (the rig file is not copied).
fn current_rewritten(dir: &Path, header: &str, value: &dyn Fn(f64) -> f64) {
    let shipped = root().join("scenarios/logs");
    for f in ["unloaded.csv", "rigid.csv", "run.csv"] {
        let text = std::fs::read_to_string(shipped.join(f)).unwrap();
        let mut out = String::new();
        for line in text.lines() {
            let mut cells: Vec<String> = line.split(',').map(str::to_owned).collect();
            if line.starts_with('#') {
            } else if cells[1] == "current" {
                cells[1] = header.to_owned();
            } else {
                cells[1] = format!("{:?}", value(cells[1].parse::<f64>().unwrap()));
            }
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        std::fs::write(dir.join(f), out).unwrap();
    }
}

fn kalman_torque(dir: &Path, resample: logs::Resample) -> anyhow::Result<(Vec<f64>, Vec<String>)> {
    let rig = rig::load(&dir.join("rig.toml"))?;
    let mut p = paths(dir);
    p.resample = resample;
    let est = estimate::estimate_logs(&rig, &p, &mut |_, _| {})?;
    let torque = est
        .data
        .channel("external_torque", &Source::Estimate("kalman".into()))
        .expect("kalman torque")
        .values
        .clone();
    Ok((torque, est.warnings.iter().map(|w| w.to_string()).collect()))
}

#[test]
fn angles_in_degrees_or_revolutions_give_the_same_estimates_and_a_wrong_unit_is_named() {
    let step = std::f64::consts::TAU / 65536.0;
    let counts = tempfile::tempdir().unwrap();
    converted_set(counts.path(), "counts", &|p| p, &|t| t);
    let (reference, w) = kalman_torque(counts.path(), logs::Resample::Refuse).unwrap();
    assert!(w.is_empty(), "{w:?}");
    for (unit, scale) in [
        ("deg", 180.0 / std::f64::consts::PI),
        ("rev", 1.0 / std::f64::consts::TAU),
        ("rad", 1.0),
    ] {
        let dir = tempfile::tempdir().unwrap();
        converted_set(dir.path(), unit, &|p| p * step * scale, &|t| t);
        let (torque, w) = kalman_torque(dir.path(), logs::Resample::Refuse).unwrap();
        assert!(w.is_empty(), "{unit}: {w:?}");
        let worst = torque
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let size = reference.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        assert!(worst <= 1e-6 * size, "{unit}: {worst} of {size}");
    }
    // Degrees declared as rad: the unloaded actuator turns more than π "rad" in a sample,
    // and the error names degrees (a slower log gets the velocity-scale warning: the
    // unit tests in src/logs.rs).
    let dir = tempfile::tempdir().unwrap();
    converted_set(
        dir.path(),
        "rad",
        &|p| p * step * 180.0 / std::f64::consts::PI,
        &|t| t,
    );
    let e = format!(
        "{:#}",
        kalman_torque(dir.path(), logs::Resample::Refuse).unwrap_err()
    );
    assert!(
        e.contains("more than half a revolution") && e.contains("log.position = \"deg\""),
        "{e}"
    );
}

/// `estimate` on the shipped log set as it is.
fn shipped_estimate() -> estimate::Estimated {
    let shipped = root().join("scenarios/logs");
    let rig = rig::load(&shipped.join("rig.toml")).unwrap();
    estimate::estimate_logs(&rig, &paths(&shipped), &mut |_, _| {}).unwrap()
}

/// The shipped set with positions in rad, on the rig's period.
fn same_period(step: &f64) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let step = *step;
    converted_set(dir.path(), "rad", &|p| p * step, &|t| t);
    dir
}

#[test]
fn a_log_on_its_own_clock_is_named_and_resampled_only_when_asked() {
    let step = std::f64::consts::TAU / 65536.0;
    // Time stamps of a clock 1.3 % slow: every step 1.013 ms.
    let dir = tempfile::tempdir().unwrap();
    converted_set(dir.path(), "rad", &|p| p * step, &|t| t * 1.013);
    let e = kalman_torque(dir.path(), logs::Resample::Refuse).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("time base is not the rig's")
            && e.contains("+1.30 %")
            && e.contains("--resample linear"),
        "{e}"
    );
    let (torque, w) = kalman_torque(dir.path(), logs::Resample::Linear).unwrap();
    // Said, per log, with the rows read and the samples made: 8000 rows over 8.1 s.
    let run = w
        .iter()
        .find(|w| w.contains("run.csv") && w.contains("resampled (--resample linear): 8000 rows"))
        .unwrap_or_else(|| panic!("{w:?}"));
    assert!(run.contains("onto 8103 samples at 0.001 s"), "{run}");
    // The estimate's channel has as many values per sample as the unresampled one's.
    let (reference, _) = kalman_torque(same_period(&step).path(), logs::Resample::Refuse).unwrap();
    assert_eq!(torque.len(), 8103 - (8000 - reference.len()));
    assert!(torque.iter().all(|v| v.is_finite()));
    // A log on the rig's period is left alone, and that is said too.
    let same = same_period(&step);
    let (_, w) = kalman_torque(same.path(), logs::Resample::Linear).unwrap();
    assert!(
        w.iter().filter(|w| w.contains("not resampled")).count() == 3,
        "{w:?}"
    );
    // A hole in the record is refused even when resampling: 5 ms missing after 1 s.
    let gap = tempfile::tempdir().unwrap();
    converted_set(gap.path(), "rad", &|p| p * step, &|t| {
        if t > 1.0 { t + 0.0047 } else { t }
    });
    let e = format!(
        "{:#}",
        kalman_torque(gap.path(), logs::Resample::Linear).unwrap_err()
    );
    assert!(e.contains("resampling does not fill gaps"), "{e}");
}

#[test]
fn a_mass_angle_truth_gives_its_deflection_and_an_unknown_truth_is_a_note() {
    // The shipped set with truth.mass3.deflection replaced by truth.mass3.angle
    // (θ_3 = θ_m - deflection, θ_m the true motor angle, which the log does not carry),
    // and a truth column of a quantity no method estimates.
    let shipped = root().join("scenarios/logs");
    let dir = tempfile::tempdir().unwrap();
    for f in ["unloaded.csv", "rigid.csv", "rig.toml"] {
        std::fs::copy(shipped.join(f), dir.path().join(f)).unwrap();
    }
    let step = std::f64::consts::TAU / 65536.0;
    let text = std::fs::read_to_string(shipped.join("run.csv")).unwrap();
    let mut out = String::new();
    let mut col = None;
    for line in text.lines() {
        if line.starts_with('#') {
            out.push_str(line);
            out.push('\n');
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        let Some(c) = col else {
            col = Some(
                cells
                    .iter()
                    .position(|h| *h == "truth.mass3.deflection")
                    .unwrap(),
            );
            let header: Vec<&str> = cells
                .iter()
                .map(|h| {
                    if *h == "truth.mass3.deflection" {
                        "truth.mass3.angle"
                    } else {
                        h
                    }
                })
                .collect();
            out.push_str(&format!("{},truth.gearbox.angle\n", header.join(",")));
            continue;
        };
        // The encoder's angle stands in for the true motor angle (within a count).
        let motor = cells[2].parse::<f64>().unwrap() * step;
        let d: f64 = cells[c].parse().unwrap();
        let mut row: Vec<String> = cells.iter().map(|s| (*s).to_owned()).collect();
        row[c] = format!("{:?}", motor - d);
        out.push_str(&format!("{},0\n", row.join(",")));
    }
    std::fs::write(dir.path().join("run.csv"), out).unwrap();
    let rig = rig::load(&dir.path().join("rig.toml")).unwrap();
    let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
    let reference = shipped_estimate();
    let nrmse = |e: &estimate::Estimated, name: &str| {
        e.errors
            .iter()
            .find(|r| r.name == name && r.method == "kalman")
            .and_then(|r| r.nrmse)
            .unwrap_or_else(|| panic!("{name}"))
    };
    // The derived truth is the encoder's angle minus θ_3: the same deflection but for the
    // encoder's quantization (the same in the estimate: it starts from the encoder too).
    let (derived, exact) = (
        nrmse(&est, "mass3.deflection"),
        nrmse(&reference, "mass3.deflection"),
    );
    assert!((derived / exact - 1.0).abs() < 0.1, "{derived} vs {exact}");
    assert!(
        est.notes
            .iter()
            .any(|n| n.contains("truth.mass3.angle") && n.contains("quantization")),
        "{:?}",
        est.notes
    );
    assert!(
        est.notes
            .iter()
            .any(|n| n.contains("truth.gearbox.angle") && n.contains("not used")),
        "{:?}",
        est.notes
    );
}

#[test]
fn errors_in_a_band_and_detrended_are_on_request() {
    // The DFT mask: of two sines, the one in the band stays (whole periods: exact).
    let dt = 1e-3;
    let n = 6283; // 2 rad/s: 2 periods in 6.283 s, 40 rad/s: 40
    let t = |k: usize| k as f64 * dt;
    let two: Vec<f64> = (0..n).map(|k| (2.0 * t(k)).sin()).collect();
    let both: Vec<f64> = (0..n)
        .map(|k| two[k] + 0.5 * (40.0 * t(k)).cos() + 0.3)
        .collect();
    let kept = estimate::condition(&both, dt, Some((1.0, 10.0)), false);
    let worst = kept
        .iter()
        .zip(&two)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 2e-3, "{worst}");
    let ramp: Vec<f64> = (0..100).map(|k| 3.0 + 0.5 * k as f64).collect();
    assert!(
        estimate::condition(&ramp, dt, None, true)
            .iter()
            .all(|v| v.abs() < 1e-9)
    );

    // On the shipped set: the band changes the errors, and its bounds are checked.
    let shipped = root().join("scenarios/logs");
    let rig = rig::load(&shipped.join("rig.toml")).unwrap();
    let nrmse = |p: &LogPaths| {
        let e = estimate::estimate_logs(&rig, p, &mut |_, _| {}).unwrap();
        let r = e
            .errors
            .iter()
            .find(|r| r.name == "external_torque" && r.method == "kalman")
            .unwrap()
            .clone();
        assert!(
            e.errors.iter().all(|r| r.coverage_2sigma.is_none()) || p.band.is_none() && !p.detrend
        );
        r.nrmse.unwrap()
    };
    let plain = nrmse(&paths(&shipped));
    let mut banded = paths(&shipped);
    banded.band = Some((0.5, 25.0));
    banded.detrend = true;
    let in_band = nrmse(&banded);
    assert!(in_band != plain && in_band.is_finite(), "{in_band} {plain}");
    let mut above = paths(&shipped);
    above.band = Some((1.0, 5000.0));
    let e = estimate::estimate_logs(&rig, &above, &mut |_, _| {}).unwrap_err();
    assert!(format!("{e:#}").contains("Nyquist"), "{e:#}");
    // A band between two of the 8 s log's bins (0.785 rad/s apart) would zero every
    // series, and every error with it.
    // So would one that holds the DC bin alone (each series its mean).
    for band in [(0.001, 0.002), (0.0, 0.5)] {
        let mut empty = paths(&shipped);
        empty.band = Some(band);
        let e = estimate::estimate_logs(&rig, &empty, &mut |_, _| {}).unwrap_err();
        assert!(
            format!("{e:#}").contains("holds none of the run log's frequencies above 0"),
            "{band:?}: {e:#}"
        );
    }
}

#[test]
fn a_drive_that_logs_torque_gives_the_same_estimates() {
    let shipped = root().join("scenarios/logs");
    let rig_text = std::fs::read_to_string(shipped.join("rig.toml")).unwrap();
    let kt: f64 = rig_text
        .lines()
        .find_map(|l| l.strip_prefix("torque_constant_nm_per_a = "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    current_rewritten(dir.path(), "torque", &|i| kt * i);
    let rig_path = dir.path().join("rig.toml");
    std::fs::write(&rig_path, &rig_text).unwrap();
    // The rig file still says current: the error names the way out.
    let e = format!(
        "{:#}",
        estimate::estimate_logs(
            &rig::load(&rig_path).unwrap(),
            &paths(dir.path()),
            &mut |_, _| {}
        )
        .unwrap_err()
    );
    assert!(
        e.contains("missing column") && e.contains("log.input = \"torque\""),
        "{e}"
    );
    std::fs::write(
        &rig_path,
        rig_text.replace("[log]\n", "[log]\ninput = \"torque\"\n"),
    )
    .unwrap();
    let rig = rig::load(&rig_path).unwrap();
    let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
    let reference = shipped_estimate();
    for (a, b) in est.errors.iter().zip(&reference.errors) {
        assert_eq!((&a.name, &a.method), (&b.name, &b.method));
        let (x, y) = (a.nrmse.unwrap(), b.nrmse.unwrap());
        assert!(
            (x - y).abs() <= 1e-9 * y.abs().max(1e-12),
            "{} {}: {x} vs {y}",
            a.name,
            a.method
        );
    }
    assert!(est.errors.len() >= 10);
    // And the rig file round-trips its input.
    assert!(rig.to_toml().unwrap().contains("input = \"torque\""));
}

/// Current logged in mA (every log ×1000): phase 1's motor is 1000× off its datasheet,
/// which no drive is, so it is reported, not identified and not used (the nominal
/// actuator is); phase 2's k, 100× off the model's, is not used either. Without the
/// guard the estimators ran on a rotor 1120× its datasheet's inertia.
#[test]
fn a_log_no_motor_could_give_is_rejected_with_its_likely_cause() {
    let shipped = root().join("scenarios/logs");
    let dir = tempfile::tempdir().unwrap();
    current_rewritten(dir.path(), "current", &|i| 1e3 * i);
    std::fs::copy(shipped.join("rig.toml"), dir.path().join("rig.toml")).unwrap();
    let rig = rig::load(&dir.path().join("rig.toml")).unwrap();
    let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
    let notes = est.notes.join("\n");
    assert!(
        notes.contains("no motor within 10x of its datasheet") && notes.contains("mA"),
        "{notes}"
    );
    assert!(notes.contains("more than 10x from the model's"), "{notes}");
    let row = |name: &str, method: &str| {
        est.parameters
            .iter()
            .find(|p| p.name == name && p.method == method)
            .unwrap_or_else(|| panic!("{name} {method}"))
    };
    let j = row("rotor_inertia", "identified");
    assert!(!j.identified && j.estimate > 100.0 * 2.09e-5, "{j:?}");
    assert!(!row("stiffness", "corrected").identified);
    // The shipped logs pass both guards: phase 1's inertia is identified.
    let shipped_est = shipped_estimate();
    assert!(shipped_est.notes.iter().all(|n| !n.contains("no motor")));
    assert!(
        shipped_est
            .parameters
            .iter()
            .any(|p| p.name == "rotor_inertia" && p.identified)
    );
}

/// A run log alone (the rig file knows the actuator and the chain, so no identification
/// guard sees the logs) with its current in mA: the log's noise, 1000× what the model
/// declares, is named with the likely slip. The shipped logs are not warned about.
#[test]
fn a_current_in_milliamps_is_named_from_its_noise_in_the_run_log_alone() {
    let shipped = root().join("scenarios/logs");
    let known = |rig: &str| {
        let start = rig.find("[identification.actuator]").unwrap();
        let end = rig.find("[run]").unwrap();
        format!(
            "{}[identification.actuator]\nknown = \"nominal\"\n\n[identification.chain]\nknown = \"prior\"\n\n{}",
            &rig[..start],
            &rig[end..]
        )
    };
    let rig_text = known(&std::fs::read_to_string(shipped.join("rig.toml")).unwrap());
    let run_alone = |dir: &Path| LogPaths {
        unloaded: None,
        rigid: None,
        ..paths(dir)
    };
    let warned = |dir: &Path| {
        std::fs::write(dir.join("rig.toml"), &rig_text).unwrap();
        let rig = rig::load(&dir.join("rig.toml")).unwrap();
        let est = estimate::estimate_logs(&rig, &run_alone(dir), &mut |_, _| {}).unwrap();
        est.warnings
            .iter()
            .map(|w| w.to_string())
            .filter(|w| w.contains("sample-to-sample noise"))
            .collect::<Vec<_>>()
    };
    let milli = tempfile::tempdir().unwrap();
    current_rewritten(milli.path(), "current", &|i| 1e3 * i);
    let w = warned(milli.path());
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("run.csv") && w[0].contains("mA rather than A") && w[0].contains("current"),
        "{}",
        w[0]
    );
    let plain = tempfile::tempdir().unwrap();
    current_rewritten(plain.path(), "current", &|i| i);
    assert!(warned(plain.path()).is_empty());
}

/// A tip encoder mounted the other way, in the wrong unit or dead is named and left out
/// of the Kalman methods, which then run on the motor's encoder: before, the filter
/// fused it and gave 3e1 N·m of external torque (220 000 % NRMSE) without a word. So
/// is one not zeroed with the motor's (12 345 counts off) or 0.7 % off in scale (its
/// counts per revolution 66 000 for 65 536), which had given 66 000 % and 940 %.
#[test]
fn an_extra_encoder_that_does_not_follow_the_motor_is_named_and_left_out() {
    let shipped = root().join("scenarios/logs_geared");
    let run = |reading: &dyn Fn(f64) -> f64| {
        let dir = tempfile::tempdir().unwrap();
        for f in ["rig.toml", "unloaded.csv", "rigid.csv"] {
            std::fs::copy(shipped.join(f), dir.path().join(f)).unwrap();
        }
        let text = std::fs::read_to_string(shipped.join("run.csv")).unwrap();
        let mut column = None;
        let mut out = String::new();
        for line in text.lines() {
            let mut cells: Vec<String> = line.split(',').map(str::to_owned).collect();
            if !line.starts_with('#') {
                match column {
                    None => column = cells.iter().position(|c| c == "mass3.position"),
                    Some(j) => {
                        let v: f64 = cells[j].parse().unwrap();
                        cells[j] = format!("{}", reading(v).round());
                    }
                }
            }
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        std::fs::write(dir.path().join("run.csv"), out).unwrap();
        let rig = rig::load(&dir.path().join("rig.toml")).unwrap();
        let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
        let nrmse = est
            .errors
            .iter()
            .find(|e| e.name == "external_torque" && e.method == "kalman")
            .and_then(|e| e.nrmse)
            .unwrap();
        let notes: Vec<String> = est
            .notes
            .into_iter()
            .filter(|n| n.contains("the extra encoder `mass3.position`"))
            .collect();
        (nrmse, notes)
    };
    let (fused, notes) = run(&|v| v);
    assert!(notes.is_empty(), "{notes:?}");
    for (factor, slope) in [(-1.0, "-0.9997"), (8.0, "7.9977"), (0.0, "0.0000")] {
        let (alone, notes) = run(&|v| factor * v);
        assert_eq!(notes.len(), 1, "{factor}: {notes:?}");
        assert!(
            notes[0].contains("does not follow the main encoder") && notes[0].contains(slope),
            "{}",
            notes[0]
        );
        // Measured: 1.96 % fused, 3.02 % without it (220 000 % when the flipped one was
        // fused).
        assert!(
            alone < 0.045 && fused < alone,
            "{factor}: {alone} (fused {fused})"
        );
    }
    for (reading, said) in [
        (
            &(|v: f64| v + 12345.0) as &dyn Fn(f64) -> f64,
            "not zeroed with the motor's",
        ),
        (&|v: f64| v * 66000.0 / 65536.0, "slope 1.006"),
    ] {
        let (alone, notes) = run(reading);
        assert_eq!(notes.len(), 1, "{said}: {notes:?}");
        assert!(
            notes[0].contains(said) && notes[0].contains("left out"),
            "{}",
            notes[0]
        );
        assert!(
            alone < 0.045 && fused < alone,
            "{said}: {alone} (fused {fused})"
        );
    }
}

/// The row cap counts a log's truth columns: each keeps 16 bytes a row. Before, a log
/// of 400 truth columns took 8 GB under a 2 GiB limit.
#[test]
fn the_row_cap_counts_the_truth_columns() {
    let log = |truths: usize| {
        let mut text = String::from("time,current,position,velocity");
        for q in 0..truths {
            text.push_str(&format!(",truth.q{q}"));
        }
        text.push('\n');
        for k in 0..150 {
            text.push_str(&format!("{},0.01,{},0", k as f64 * 1e-3, k % 3));
            text.push_str(&",0".repeat(truths));
            text.push('\n');
        }
        text
    };
    let spec = LogSpec {
        memory_bytes: 200 * 2600,
        memory_taken: 0,
        row_bytes: 2600,
        ..malformed_spec()
    };
    let path = Path::new("wide.csv");
    assert!(logs::parse(path, &log(0), &spec).is_ok());
    // 520000 / (2600 + 200 · 16) = 89 rows.
    let e = logs::parse(path, &log(200), &spec).unwrap_err().to_string();
    assert!(
        e.contains("more than 89 rows") && e.contains("200 truth and sensor columns"),
        "{e}"
    );
}

/// A log on another time base is named for its likely cause, not as a gap at its
/// first step: a log at half the rig's rate, time stamps in ms, stamps from an epoch
/// (which keep too few digits in an f64 for a 1 ms period).
#[test]
fn a_log_on_another_time_base_is_named_for_its_cause() {
    let log = |time: &dyn Fn(usize) -> f64| {
        let mut text = String::from("time,current,position\n");
        for k in 0..400 {
            text.push_str(&format!("{:?},0.01,{}\n", time(k), k % 5));
        }
        text
    };
    let error_at = |text: String, tolerance: f64| {
        let spec = LogSpec {
            tolerance,
            ..malformed_spec()
        };
        match logs::parse(Path::new("t.csv"), &text, &spec) {
            Ok(_) => panic!("accepted"),
            Err(e) => e.to_string(),
        }
    };
    let error = |text: String| error_at(text, 0.01);
    let e = error(log(&|k| 2e-3 * k as f64));
    assert!(e.contains("a log at 1/2 of the rig's rate"), "{e}");
    let e = error(log(&|k| k as f64));
    assert!(e.contains("time stamps in ms"), "{e}");
    let e = error(log(&|k| 1e3 * k as f64));
    assert!(e.contains("time stamps in µs"), "{e}");
    let e = error(log(&|k| 1e6 * k as f64));
    assert!(e.contains("time stamps in ns"), "{e}");
    // The shipped rig's tolerance, 1e-6 of the period (at 0.01 the stamps would do).
    let e = error_at(log(&|k| 1.735e9 + 1e-3 * k as f64), 1e-6);
    assert!(
        e.contains("t.csv:2:") && e.contains("time from an epoch"),
        "{e}"
    );
    // One gap in a log on the rig's period is still a gap, at its line.
    let e = error(log(&|k| 1e-3 * (k + usize::from(k >= 100) * 3) as f64));
    assert!(
        e.contains("t.csv:102:") && e.contains("gap: 3 missing samples"),
        "{e}"
    );
}

/// A header of many unused columns gives a bounded number of warnings: eight by name,
/// one for the rest.
#[test]
fn unused_columns_are_warned_about_in_bounded_number() {
    let mut text = String::from("time,current,position");
    for c in 0..20 {
        text.push_str(&format!(",x{c}"));
    }
    text.push('\n');
    for k in 0..150 {
        text.push_str(&format!("{},0.01,{}", k as f64 * 1e-3, k % 3));
        text.push_str(&",0".repeat(20));
        text.push('\n');
    }
    let (_, warnings) = logs::parse(Path::new("w.csv"), &text, &malformed_spec()).unwrap();
    let all: Vec<String> = warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(all.len(), 9, "{all:#?}");
    assert!(all[0].contains("column `x0`"), "{}", all[0]);
    assert!(
        all[8].contains("and 12 more columns not used"),
        "{}",
        all[8]
    );
}

/// A rig's clock need not start at 0: the settling window counts from the log's first
/// stamp, so the errors of a log shifted by 100 s are those of the log (they took the
/// start-up transient in before).
#[test]
fn the_settling_window_counts_from_the_logs_first_stamp() {
    let dir = tempfile::tempdir().unwrap();
    converted_set(dir.path(), "counts", &|p| p, &|t| t + 100.0);
    let rig = rig::load(&dir.path().join("rig.toml")).unwrap();
    let shifted = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
    let reference = shipped_estimate();
    assert_eq!(shifted.errors.len(), reference.errors.len());
    for (a, b) in shifted.errors.iter().zip(&reference.errors) {
        assert_eq!((&a.name, &a.method), (&b.name, &b.method));
        assert!(
            (a.max_error - b.max_error).abs() <= 1e-9 * b.max_error.abs().max(1e-12),
            "{} {}: {} vs {}",
            a.name,
            a.method,
            a.max_error,
            b.max_error
        );
    }
}

/// A gap across which the motor turned more than half a revolution is a gap (it was
/// called an encoder wrap), and a clock that started long ago (5e5 s, 5.8 days) is read
/// when its f64 spacing holds the step tolerance.
#[test]
fn a_gap_stays_a_gap_and_a_late_clock_is_read() {
    let mut text = String::from("time,current,position\n");
    for k in 0..400usize {
        let (t, p) = if k < 100 {
            (k, k)
        } else {
            (k + 50, k + 40_000)
        };
        text.push_str(&format!("{:?},0.01,{p}\n", t as f64 * 1e-3));
    }
    let e = match logs::parse(Path::new("g.csv"), &text, &malformed_spec()) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("g.csv:102:") && e.contains("gap: 50 missing samples"),
        "{e}"
    );
    let mut late = String::from("time,current,position\n");
    for k in 0..400 {
        late.push_str(&format!("{:?},0.01,{}\n", 5e5 + k as f64 * 1e-3, k % 5));
    }
    let tight = LogSpec {
        tolerance: 1e-6,
        ..malformed_spec()
    };
    assert!(logs::parse(Path::new("l.csv"), &late, &tight).is_ok());
}

/// Counts logged at 4× the rig file's counts per revolution (quadrature decoded once more
/// than the rig says) in every log, without a velocity column to compare with: the phases
/// absorb it (the torques stay right, every angle is 4× off), and phase 1's rotor
/// inertia, about a quarter of the datasheet's, says so. The same logs with the right
/// counts get no such warning.
#[test]
fn counts_per_revolution_4x_off_in_every_log_is_named_by_the_rotor_inertia() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = root().join("scenarios/logs");
    for f in ["unloaded.csv", "rigid.csv", "run.csv"] {
        let text = std::fs::read_to_string(shipped.join(f)).unwrap();
        let out: String = text
            .lines()
            .map(|line| {
                if line.starts_with('#') {
                    return format!("{line}\n");
                }
                let mut cells: Vec<&str> = line.split(',').collect();
                cells.remove(3); // velocity
                format!("{}\n", cells.join(","))
            })
            .collect();
        assert!(text.contains("time,current,position,velocity"));
        std::fs::write(dir.path().join(f), out).unwrap();
    }
    let said = |counts: &str| -> Vec<String> {
        let text = std::fs::read_to_string(shipped.join("rig.toml")).unwrap();
        assert!(text.contains("encoder_counts_per_rev = 65536"));
        let text = text.replace("encoder_counts_per_rev = 65536", counts);
        let rig = rig::parse(Path::new("rig.toml"), &text).unwrap();
        let est = estimate::estimate_logs(&rig, &paths(dir.path()), &mut |_, _| {}).unwrap();
        est.notes
            .iter()
            .cloned()
            .chain(est.warnings.iter().map(|w| w.to_string()))
            .collect()
    };
    let notes = said("encoder_counts_per_rev = 65536");
    assert!(
        !notes.iter().any(|n| n.contains("rarely more")),
        "{notes:?}"
    );
    let notes = said("encoder_counts_per_rev = 16384");
    assert!(
        notes
            .iter()
            .any(|n| n.contains("rotor inertia 0.2") && n.contains("quadrature")),
        "{notes:?}"
    );
}

/// A corrupt cell thousands of characters long is quoted clipped, with its length: the
/// error stays a few lines, not the cell twice.
#[test]
fn a_huge_cell_is_quoted_clipped() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(root().join("tests/malformed_logs/infinite_current.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    lines[5] = format!("0.004,{},4,1.0", "7".repeat(5000));
    let path = dir.path().join("huge.csv");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let msg = logs::read(&path, &malformed_spec())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("huge.csv:6:"), "{msg}");
    assert!(
        msg.contains("(5000 characters) is not a finite number"),
        "{msg}"
    );
    assert!(msg.len() < 300, "{} bytes: {msg}", msg.len());
}
