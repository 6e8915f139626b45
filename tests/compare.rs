//! `flexsense compare`: every estimator and identification method on one run.
//!
//! Pinned on the paper's IV.D scenario at 4 rad/s (the fastest of the paper's
//! external torques) and on the `lab` preset: the ordering the physics predicts,
//! not fixed numbers. The Kalman estimator models the chain and differentiates
//! nothing, so it is the best of the three; the rigid baseline ignores the
//! chain's flexibility (the modes the torque ripple keeps ringing, the deflection
//! the torque builds). With the honest model the paper's observer chain needs a
//! slow differentiator (g_d = 100 rad/s: at 600 it amplifies the unmodelled 12th
//! ripple 8000 %), whose lag costs it more than the rigid baseline loses at
//! 4 rad/s (measured: paper 23.7 %, rigid 21.6 %, Kalman 2.6 %); at 2 rad/s on
//! the `lab` preset the rigid baseline is the worst (paper 16 %, rigid 75 %,
//! Kalman 2.1 %). The table has every method's column, phase 2 fitted both by
//! phasors and in the time domain, the full-band fit's k and B rows, a lag per
//! signal, and the JSON report carries the lags.

use std::path::{Path, PathBuf};

use flexsense::compare::{self, CompareReport};

fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper_ivd_external_torque_4rad.toml")
}

fn run(path: &Path) -> CompareReport {
    let (_, _, report) = compare::execute(path, None, &mut |_, _| {}).expect("compare");
    report
}

fn ordering(report: &CompareReport) -> (f64, f64) {
    let e = |m: &str| {
        report
            .signal("external_torque", m)
            .unwrap_or_else(|| panic!("no external_torque for {m}"))
            .errors
            .nrmse
            .expect("a non-zero truth")
    };
    let (paper, rigid, kalman) = (e("paper"), e("rigid"), e("kalman"));
    println!(
        "external torque NRMSE: paper {:.3} %, rigid {:.3} %, kalman {:.3} %",
        100.0 * paper,
        100.0 * rigid,
        100.0 * kalman
    );
    assert!(kalman < paper && kalman < rigid, "Kalman is not the best");
    (paper, rigid)
}

#[test]
fn compare_on_ivd_puts_every_method_side_by_side_with_kalman_first() {
    let report = run(&scenario());
    print!("{}\n{}", report.parameter_table(), report.signal_table());
    for m in [
        "identified",
        "paper",
        "corrected",
        "paper_time",
        "corrected_time",
        "fullband",
        "observer",
        "rigid",
        "kalman",
    ] {
        assert!(report.methods.iter().any(|x| x == m), "method {m} missing");
    }
    let fullband = report
        .parameters
        .iter()
        .find(|p| p.name == "stiffness" && p.method == "fullband")
        .expect("full-band stiffness row");
    assert!(fullband.rel_error.unwrap() < 0.05, "{fullband:?}");
    let table = report.signal_table();
    assert!(
        table.contains("lag ms") && table.contains("NRMSE vs Q[.]") && table.contains("kalman")
    );
    // The lags the filters predict: the chain observers' differentiators delay each
    // stage, so mass 3 lags mass 1; the Kalman filter has no differentiator.
    let lag = |q: &str, m: &str| report.signal(q, m).unwrap().errors.lag_s.unwrap();
    assert!(lag("mass3.deflection", "paper") > lag("mass1.deflection", "paper"));
    assert!(lag("mass3.deflection", "kalman").abs() < lag("mass3.deflection", "paper"));
    ordering(&report);

    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("compare.json");
    compare::write_json(&json, &report).unwrap();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let sig = doc["signals"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "external_torque" && s["method"] == "kalman")
        .expect("kalman row in the JSON");
    assert!(sig["nrmse"].is_number() && sig["lag_s"].is_number());
}

#[test]
fn compare_at_the_lab_preset_fits_the_full_band_and_keeps_the_ordering() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/sensors_lab.toml");
    let report = run(&path);
    print!("{}", report.parameter_table());
    let row = |name: &str, method: &str| {
        report
            .parameters
            .iter()
            .find(|p| p.name == name && p.method == method)
            .unwrap_or_else(|| panic!("no {name} {method}"))
            .rel_error
            .unwrap()
    };
    // Phase 2's B is far off at this preset (rigid band); the full-band fit is not.
    println!(
        "damping: corrected {:.1} %, fullband {:.2} %",
        100.0 * row("damping", "corrected"),
        100.0 * row("damping", "fullband")
    );
    // Both carry the anchor's 2.9 % (the true k_t is 3 % above the nominal).
    assert!(row("stiffness", "fullband") < 0.04);
    assert!(row("damping", "fullband") < 0.04);
    assert!(row("damping", "fullband") < row("damping", "corrected"));
    // The scenario fits phase 2 by phasors because the time-domain fit drowns in
    // the integrated current noise here; compare shows both (measured: k 1.4 %
    // against 96 %).
    println!(
        "stiffness: corrected (phasor) {:.2} %, corrected_time {:.1} %",
        100.0 * row("stiffness", "corrected"),
        100.0 * row("stiffness", "corrected_time")
    );
    assert!(row("stiffness", "corrected") < row("stiffness", "corrected_time"));
    let (paper, rigid) = ordering(&report);
    assert!(rigid > paper, "rigid is not the worst at the lab preset");
}
