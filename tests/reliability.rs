//! Regression tests of the defect classes of the reliability issue that are not covered
//! by `tests/resources.rs` (limits) and `tests/cli_surface.rs` (output errors): an
//! output over an input, a CSV path out of the scenario's tree, a misspelled sweep
//! field, a non-numeric merge cell, a viewer that does not answer, a log whose values
//! would make the estimators diverge, and no partial file after a failure.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_flexsense"));
    c.env("NO_COLOR", "1");
    c
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn base() -> String {
    std::fs::read_to_string(root().join("tests/data/hostile_base.toml")).unwrap()
}

#[test]
fn an_output_is_never_one_of_the_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s.toml");
    std::fs::write(&s, base()).unwrap();
    // The same file by another spelling.
    let o = bin()
        .current_dir(dir.path())
        .args(["run", "s.toml", "--no-rerun", "--report", "./s.toml"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("refusing to overwrite it"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(&s).unwrap(),
        base(),
        "the input is intact"
    );
}

#[test]
fn a_csv_signal_may_not_leave_the_scenario_directory() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("secret.csv"),
        "SECRET-LINE-do-not-echo\n1,2\n",
    )
    .unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let s = dir.path().join("sub/s.toml");
    std::fs::write(
        &s,
        base().replace(
            "input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 3.0 }",
            "input = { kind = \"csv\", path = \"../secret.csv\", value_column = \"value\" }",
        ),
    )
    .unwrap();
    let o = bin().arg("validate").arg(&s).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("run.input.path") && err.contains("outside the scenario's directory"),
        "{err}"
    );
    assert!(!err.contains("SECRET-LINE"), "{err}");
    // The same scenario named by its bare file name, from its own directory (whose
    // parent path is empty): still refused, for a relative and an absolute path.
    for path in [
        "../secret.csv".to_owned(),
        dir.path().join("secret.csv").display().to_string(),
    ] {
        std::fs::write(
            &s,
            base().replace(
                "input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 3.0 }",
                &format!(
                    "input = {{ kind = \"csv\", path = \"{path}\", value_column = \"value\" }}"
                ),
            ),
        )
        .unwrap();
        let o = bin()
            .current_dir(dir.path().join("sub"))
            .arg("validate")
            .arg("s.toml")
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{path}: {err}");
        assert!(
            err.contains("outside the scenario's directory"),
            "{path}: {err}"
        );
    }
    // A foreign file inside the tree: its line is not echoed either.
    std::fs::copy(
        dir.path().join("secret.csv"),
        dir.path().join("sub/notcsv.csv"),
    )
    .unwrap();
    std::fs::write(
        &s,
        base().replace(
            "input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 3.0 }",
            "input = { kind = \"csv\", path = \"notcsv.csv\", value_column = \"value\" }",
        ),
    )
    .unwrap();
    let o = bin().arg("validate").arg(&s).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("SECRET-LINE"), "{}", stderr(&o));
}

#[test]
fn a_misspelled_sweep_field_and_a_bad_merge_cell_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s.toml");
    std::fs::write(&s, base()).unwrap();
    let o = bin()
        .current_dir(dir.path())
        .args([
            "sweep",
            "s.toml",
            "--vary",
            "plant.chain.stifness=1..2",
            "--samples",
            "2",
        ])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--vary plant.chain.stifness") && err.contains("stiffness_nm_per_rad"),
        "{err}"
    );

    let shard = dir.path().join("shard.csv");
    let text = std::fs::read_to_string(root().join("tests/data/sweep_shard.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[2].split(',').map(str::to_owned).collect();
    cells[6] = "hello".into();
    lines[2] = cells.join(",");
    std::fs::write(&shard, lines.join("\n") + "\n").unwrap();
    let o = bin().args(["sweep", "merge"]).arg(&shard).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("shard.csv:3") && err.contains("\"hello\" is not a finite number"),
        "{err}"
    );
}

#[test]
fn a_viewer_that_does_not_answer_is_an_error_within_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s.toml");
    std::fs::write(&s, base()).unwrap();
    let start = Instant::now();
    let o = bin()
        .arg("run")
        .arg(&s)
        .args(["--connect", "rerun+http://127.0.0.1:1/proxy"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no Rerun viewer answers"),
        "{}",
        stderr(&o)
    );
    assert!(start.elapsed() < Duration::from_secs(15));
}

/// Currents of 1e308 A (which made the estimators diverge, refused then at the first
/// non-finite estimate) are now refused by the log reader, at their cell; either way no
/// report is left. The estimators' own guard is `estimation::tests`.
#[test]
fn a_log_that_makes_the_estimators_diverge_is_refused_and_no_partial_file_is_left() {
    let dir = tempfile::tempdir().unwrap();
    let logs = root().join("scenarios/logs");
    let text = std::fs::read_to_string(logs.join("run.csv")).unwrap();
    let huge: String = text
        .lines()
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            if l.starts_with('#') || l.starts_with("time") || c.len() < 2 {
                format!("{l}\n")
            } else {
                let mut c: Vec<String> = c.iter().map(|s| s.to_string()).collect();
                c[1] = "1e308".into();
                c.join(",") + "\n"
            }
        })
        .collect();
    let run = dir.path().join("run.csv");
    std::fs::write(&run, huge).unwrap();
    let report = dir.path().join("out/report.json");
    let o = bin()
        .args(common::estimate_shipped_logs(&run))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("column `current`: 1e308 A is beyond any drive")
            && err.contains("run.csv:4:3"),
        "{err}"
    );
    assert!(!report.exists(), "no report of a failed run");
}

/// An external torque on a mass the estimators do not put it on is named: their
/// deflections carry the chain's response between the two masses.
#[test]
fn a_torque_where_the_estimators_do_not_look_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s.toml");
    let run = |text: &str| {
        std::fs::write(&s, text).unwrap();
        let o = bin().args(["run", "--no-rerun"]).arg(&s).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        stderr(&o)
    };
    let note = "acts on mass 1, and the estimators put it elsewhere: the paper's chain on mass 2, the last";
    assert!(!run(&base()).contains("the estimators put it elsewhere"));
    let moved = base().replace(
        "[[run.external_torques]]\nmass = 2",
        "[[run.external_torques]]\nmass = 1",
    );
    assert_ne!(moved, base());
    assert!(run(&moved).contains(note), "{}", run(&moved));
}
