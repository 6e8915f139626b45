//! The built `flexsense` binary, as a user runs it: exit statuses and output of
//! `validate`, `check` and `run`, and the files `run` writes (JSON report, CSV,
//! a recording that reads back with one row per control sample).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use flexsense::recording::readback;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flexsense"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(format!("{name}.toml"))
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn validate_accepts_every_shipped_scenario() {
    let mut cmd = bin();
    cmd.arg("validate");
    for e in std::fs::read_dir(root().join("scenarios")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            cmd.arg(p);
        }
    }
    let o = cmd.output().unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}{err}");
    assert!(out.contains("paper_ivd_external_torque.toml: ok"), "{out}");
}

#[test]
fn validate_reports_a_located_error_with_status_2() {
    let bad = root().join("tests/malformed/negative_inertia.toml");
    let o = bin().arg("validate").arg(&bad).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("negative_inertia.toml:7:"), "{err}");
    assert!(
        err.contains("plant.chain.inertias_kgm2[1]: must be > 0, got -1e-4"),
        "{err}"
    );
}

#[test]
fn usage_errors_exit_2() {
    let o = bin().arg("run").output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = bin().arg("frobnicate").output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = bin().args(["run", "does/not/exist.toml"]).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("does/not/exist.toml") && err.contains("cannot read"),
        "{err}"
    );
}

/// A copy of the one-mass scenario with one bound made impossible.
fn failing_copy(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario("one_mass_sanity")).unwrap();
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("\"mass1.deflection.paper.nrmse\" = ") {
                "\"mass1.deflection.paper.nrmse\" = 1e-15".to_owned()
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(text.contains("1e-15"));
    let p = dir.join("failing.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn check_passes_and_fails_with_the_right_status() {
    let o = bin()
        .arg("check")
        .arg(scenario("one_mass_sanity"))
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}{err}");
    assert!(out.contains("one_mass_sanity: PASS"), "{out}");
    assert!(out.contains("mass1.deflection.paper.nrmse"), "{out}");

    let dir = tempfile::tempdir().unwrap();
    let bad = failing_copy(dir.path());
    let o = bin()
        .arg("check")
        .arg(scenario("one_mass_sanity"))
        .arg(&bad)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}{err}");
    assert!(
        out.contains("one_mass_sanity: PASS") && out.contains("FAIL"),
        "{out}"
    );

    // A scenario that cannot run does not stop the ones after it: its error, the
    // others' results, and status 2.
    let invalid = root().join("tests/malformed/settle_longer_than_run.toml");
    let o = bin()
        .arg("check")
        .arg(&invalid)
        .arg(scenario("one_mass_sanity"))
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}{err}");
    assert!(err.contains("run.settle_s"), "{err}");
    assert!(out.contains("one_mass_sanity: PASS"), "{out}");
    assert!(out.contains("1 of 2 scenarios did not run"), "{out}");
}

#[test]
fn run_prints_the_summary_and_writes_report_csv_and_recording() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let json = dir.path().join("report.json");
    let csv = dir.path().join("csv");
    let o = bin()
        .arg("run")
        .arg(scenario("one_mass_sanity"))
        .arg("--save")
        .arg(&rrd)
        .arg("--report")
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}{err}");
    for needle in [
        "estimated signals",
        "external_torque",
        "NRMSE",
        "recording written to",
        "bounds:",
    ] {
        assert!(out.contains(needle), "summary lacks {needle:?}:\n{out}");
    }

    // JSON report: the documented schema.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["scenario"], "one_mass_sanity");
    let signals = report["signals"].as_array().unwrap();
    let ext = signals
        .iter()
        .find(|s| s["name"] == "external_torque" && s["method"] == "paper")
        .expect("paper external torque");
    for f in ["rmse", "nrmse", "max_error"] {
        assert!(ext[f].as_f64().is_some(), "signals[].{f}");
    }
    let exp = report["expectations"].as_array().unwrap();
    assert!(
        !exp.is_empty() && exp.iter().all(|e| e["pass"] == true),
        "{exp:?}"
    );
    for f in ["bound", "value", "limit", "pass"] {
        assert!(!exp[0][f].is_null(), "expectations[].{f}");
    }
    assert!(report["parameters"].is_array());

    // CSV: the documented columns, one row per estimated sample.
    let signals_csv = std::fs::read_to_string(csv.join("signals.csv")).unwrap();
    let header: Vec<&str> = signals_csv.lines().next().unwrap().split(',').collect();
    for col in [
        "time",
        "truth.motor.angle",
        "truth.motor.velocity",
        "truth.motor.current",
        "truth.mass1.angle",
        "truth.mass1.velocity",
        "truth.reflected_torque",
        "truth.external_torque",
        "measured.current",
        "measured.angle",
        "measured.velocity",
        "estimate.paper.mass1.angle",
        "estimate.paper.external_torque",
        "estimate.rigid.external_torque",
        "estimate.observer.reflected_torque",
    ] {
        assert!(header.contains(&col), "signals.csv lacks {col}: {header:?}");
    }
    let rows = signals_csv.lines().count() - 1;
    // 5 s at 10 kHz = 50000 samples; estimates refer to t_{k-1}, so 49999 rows.
    assert_eq!(rows, 49_999);
    assert!(
        std::fs::read_to_string(csv.join("identification.csv"))
            .unwrap()
            .starts_with("phase,time")
    );

    // The recording, at the default rates: the absolute angles at 100 Hz (49999 samples
    // in blocks of 100: 500 points), every other series at 500 Hz (blocks of 20: 2500).
    let rec = readback::load(&rrd).expect("the recording reads back");
    let counts = rec.row_counts();
    for (entity, points) in [
        ("/signals/mass1/angle/truth", 500),
        ("/signals/mass1/angle/paper", 500),
        ("/signals/mass1/deflection/paper", 2500),
        ("/signals/external_torque/truth", 2500),
        ("/signals/external_torque/paper", 2500),
        ("/signals/external_torque/rigid", 2500),
        ("/errors/external_torque/paper", 2500),
        ("/signals/reflected_torque/observer", 2500),
    ] {
        assert_eq!(counts.get(entity), Some(&points), "{entity}");
    }
    assert!(rec.has_blueprint);
    assert!(
        rec.text("/reports/scorecard")
            .unwrap()
            .is_some_and(|t| t.contains("NRMSE")),
        "the scorecard report"
    );
}

/// An oracle run marks every output that depends on the truth it was given: `*` and a
/// footnote naming the fields in the console tables, an `oracle` list in the JSON rows,
/// `_oracle` in the CSV columns and the Rerun entities; the summary says so. An honest
/// run marks nothing.
#[test]
fn an_oracle_run_is_marked_in_the_console_json_csv_and_recording() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("oracle.rrd");
    let json = dir.path().join("oracle.json");
    let csv = dir.path().join("csv");
    let o = bin()
        .arg("run")
        .arg(scenario("sensors_lab_oracle"))
        .arg("--save")
        .arg(&rrd)
        .arg("--report")
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}{err}");
    assert!(
        out.contains("kalman*") && out.contains("corrected*"),
        "{out}"
    );
    assert!(
        out.contains("* depends on an oracle") && out.contains("model.chain.inertias_kgm2"),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let kalman = report["signals"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "external_torque" && s["method"] == "kalman")
        .unwrap();
    let fields: Vec<&str> = kalman["oracle"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(
        fields.contains(&"model.sensors.current_noise_std_a")
            && fields.contains(&"model.chain.inertias_kgm2"),
        "{fields:?}"
    );
    let header = std::fs::read_to_string(csv.join("signals.csv")).unwrap();
    let header = header.lines().next().unwrap();
    assert!(
        header.contains("estimate.kalman_oracle.external_torque"),
        "{header}"
    );
    let rec = readback::load(&rrd).expect("the recording reads back");
    assert!(
        rec.entities()
            .iter()
            .any(|e| e == "/signals/external_torque/kalman_oracle"),
        "{:?}",
        rec.entities()
    );
    let summary = rec
        .text("/reports/run_summary")
        .unwrap()
        .unwrap_or_default();
    assert!(summary.contains("Oracle run"), "{summary}");

    // The honest twin marks nothing.
    let o = bin()
        .args(["run", "--no-rerun"])
        .arg(scenario("sensors_lab"))
        .output()
        .unwrap();
    let (out, _) = text(&o);
    assert!(!out.contains("oracle") && !out.contains("kalman*"), "{out}");
}

#[test]
fn compare_of_several_scenarios_ends_with_a_table_by_scenario_and_method() {
    let files = [scenario("lab_torque_sine"), scenario("lab_torque_pulses")];
    // A bad file among them: its error, located in the file as written (compare runs a
    // re-serialized variant of each), then the others and their table, and status 2.
    let bad = root().join("tests/malformed/model_absurdly_stiff.toml");
    let o = bin()
        .arg("compare")
        .arg("--no-rerun")
        .arg(&files[0])
        .arg(&bad)
        .arg(&files[1])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("model_absurdly_stiff.toml:21:24"), "{err}");
    assert!(
        out.contains("1 of 3 runs could not be compared (errors above): ")
            && out.contains("model_absurdly_stiff.toml"),
        "{out}"
    );
    let table = out
        .split("external torque by scenario")
        .nth(1)
        .expect("the closing table");
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with(" lab_torque_"))
        .collect();
    assert_eq!(rows.len(), 2, "{table}");
    assert!(rows[0].starts_with(" lab_torque_sine") && rows[1].starts_with(" lab_torque_pulses"));
    for m in [
        "rigid",
        "momentum",
        "momentum2",
        "paper",
        "kalman",
        "kalman_rts",
    ] {
        assert!(table.lines().nth(1).unwrap().contains(m), "{m}: {table}");
    }
    // The pulses are impulsive, the sine is not.
    assert!(
        rows[1].contains("(impulse ") && !rows[0].contains("(impulse "),
        "{table}"
    );
    // One --report file for two scenarios is refused, naming the way out.
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .arg("compare")
        .arg("--no-rerun")
        .arg("--report")
        .arg(dir.path().join("r.json"))
        .args(&files)
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("one at a time"), "{err}");
    assert!(!dir.path().join("r.json").exists());
}

/// The cell of `method` (a column of the closing table) in the row starting with `label`,
/// as a fraction (the NRMSE before any impulse figure).
fn table_cell(out: &str, label: &str, method: &str) -> f64 {
    let table = out
        .split("external torque by scenario")
        .nth(1)
        .expect("the closing table");
    let header: Vec<&str> = table.lines().nth(1).unwrap().split_whitespace().collect();
    let col = header.iter().position(|h| *h == method).expect(method);
    let row = table
        .lines()
        .find(|l| l.trim_start().starts_with(label))
        .unwrap_or_else(|| panic!("no row {label}: {table}"));
    // The label holds spaces ("name @ preset"); cells are the NRMSEs that end in '%'
    // and are not inside an impulse parenthesis.
    let cells: Vec<f64> = row[label.len() + 1..]
        .split_whitespace()
        .filter(|c| !c.starts_with('(') && !c.ends_with(')'))
        .map(|c| c.trim_end_matches(['%', '*']).parse::<f64>().unwrap() / 100.0)
        .collect();
    assert_eq!(cells.len(), header.len() - 1, "{row}");
    cells[col - 1]
}

#[test]
fn compare_runs_each_scenario_on_each_sensor_preset_and_refuses_likelihood_tuning_without_noise() {
    let o = bin()
        .arg("compare")
        .arg("--no-rerun")
        .arg("--sensors")
        .arg("ideal,coarse")
        .arg(scenario("lab_torque_noise"))
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("sensors: the coarse preset in the plant and in the model"),
        "{out}"
    );
    // The file's bounds (calibrated on lab sensors) are set aside.
    assert!(!out.contains("bounds:"), "{out}");
    // The presets reach the plant: the rigid baseline, which differentiates the encoder
    // twice, is 20 % on ideal sensors and 800 % on coarse ones (measured).
    let ideal = table_cell(&out, "lab_torque_noise @ ideal", "rigid");
    let coarse = table_cell(&out, "lab_torque_noise @ coarse", "rigid");
    assert!(ideal < 0.4 && coarse > 4.0, "{ideal} {coarse}");
    // On ideal sensors the likelihood has no noise to weigh the innovations against:
    // refused once, by name, and the configured tuning runs (measured 42 % and 3.6 %;
    // tuned, 233 % and 176 %).
    assert_eq!(err.matches("needs the sensors' noise").count(), 1, "{err}");
    let filter = table_cell(&out, "lab_torque_noise @ ideal", "kalman");
    let smoother = table_cell(&out, "lab_torque_noise @ ideal", "kalman_rts");
    assert!(filter < 0.84 && smoother < 0.072, "{filter} {smoother}");
    // An unknown preset is refused by clap, naming the choices.
    let o = bin()
        .args(["compare", "--no-rerun", "--sensors", "lab,perfect"])
        .arg(scenario("lab_torque_noise"))
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(err.contains("perfect") && err.contains("coarse"), "{err}");
}

#[test]
fn a_kalman_torque_sigma_without_the_anchors_tolerance_is_a_warning() {
    let shipped = std::fs::read_to_string(scenario("sensors_lab_fullband")).unwrap();
    let line = "kalman = { torque_scale_uncertainty = 0.05 }";
    assert!(shipped.contains(line));
    let dir = tempfile::tempdir().unwrap();
    let without = dir.path().join("no_tolerance.toml");
    std::fs::write(&without, shipped.replace(line, "")).unwrap();
    let run = |path: &Path| {
        let o = bin()
            .args(["run", "--no-rerun"])
            .arg(path)
            .output()
            .unwrap();
        let (out, err) = text(&o);
        assert!(o.status.success(), "{err}");
        (out, err)
    };
    let (_, err) = run(&without);
    assert!(
        err.contains("torque_scale_uncertainty") && err.contains("datasheet torque constant"),
        "{err}"
    );
    let (_, err) = run(&scenario("sensors_lab_fullband"));
    assert!(!err.contains("torque_scale_uncertainty"), "{err}");
    // With the torque constant taken from the truth (an oracle) the anchor is exact: no warning.
    let (_, err) = run(&scenario("sensors_lab_oracle"));
    assert!(!err.contains("torque_scale_uncertainty"), "{err}");
}
