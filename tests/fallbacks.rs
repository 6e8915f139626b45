//! A phase that cannot identify a parameter says so, and the run goes on with a stated
//! fallback.
//!
//! The case from the issue: five masses with non-uniform inertias at the `lab` preset,
//! phase 2's phasor fit finds k but a B that is negative or within its standard error
//! (on main before this, the run then ended with `flexible-motion observer chain:
//! invalid chain ... B = -0.0158`: no report, no recording). Now the B row is marked
//! not identified, a warning names the fallback, and the observers use, in order: the
//! full-band B when that phase runs, else the model's prior, else a 1 % damping ratio
//! at the first mode. Every method still reports.

use flexsense::scenario::{self, convert};
use flexsense::simulated::{self, Outcome};

fn base() -> String {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/fullband_five_mass.toml");
    let text = std::fs::read_to_string(path).unwrap();
    // The paper chain too, the method whose constructor refused a negative B.
    let text = text.replace(
        "methods = [\"rigid\", \"kalman\"]",
        "methods = [\"paper\", \"rigid\", \"kalman\"]",
    );
    assert!(text.contains("\"paper\", \"rigid\", \"kalman\""));
    text
}

/// [`base`] without its full-band phase, and so without its bounds on it (which
/// `validate` refuses when no phase 2b runs).
fn without_fullband() -> String {
    without(&base(), "[identification.fullband]")
        .lines()
        .filter(|l| !l.contains(".fullband."))
        .collect::<Vec<_>>()
        .join("\n")
}

fn without(text: &str, section: &str) -> String {
    let start = text.find(section).unwrap_or_else(|| panic!("no {section}"));
    let rest = &text[start + section.len()..];
    let end = rest
        .find("\n[")
        .map_or(text.len(), |e| start + section.len() + e + 1);
    format!("{}{}", &text[..start], &text[end..])
}

fn run(text: &str) -> Outcome {
    let s = scenario::parse(
        std::path::Path::new("fallback.toml"),
        text.as_bytes().to_vec(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
    simulated::execute(&plan, &mut |_, _| {}).unwrap_or_else(|e| panic!("the run failed: {e:#}"))
}

fn chain_report(o: &Outcome) -> &str {
    &o.data
        .reports
        .iter()
        .find(|r| r.title == "Chain used by the observers")
        .expect("the chain report")
        .markdown
}

/// Phase 2's corrected damping row.
fn damping_row(o: &Outcome) -> &flexsense::metrics::ParameterResult {
    o.parameters
        .iter()
        .find(|p| p.name == "damping" && p.method == "corrected")
        .expect("the corrected damping row")
}

fn assert_every_method_reports(o: &Outcome) {
    for m in ["paper", "rigid", "kalman"] {
        let s = o
            .signals
            .iter()
            .find(|s| s.name == "external_torque" && s.method == m)
            .unwrap_or_else(|| panic!("no external torque from {m}"));
        assert!(s.nrmse.is_some_and(f64::is_finite), "{s:?}");
    }
}

#[test]
fn an_unidentified_damping_falls_back_to_full_band_then_prior_then_a_damping_ratio() {
    // The full-band fit runs (but is not the estimators' chain): its B is the fallback.
    let text = base().replace("use_for_estimators = true", "use_for_estimators = false");
    let o = run(&text);
    let b = damping_row(&o);
    assert!(!b.identified, "{b:?}");
    assert_eq!(b.note.as_deref(), Some("not identified"));
    let w = o
        .warnings
        .iter()
        .find(|w| w.contains("rigid-band damping"))
        .expect("a warning");
    assert!(
        w.contains("not identified") && w.contains("full-band fit"),
        "{w}"
    );
    assert!(
        chain_report(&o).contains("damping from the full-band fit"),
        "{}",
        chain_report(&o)
    );
    assert_every_method_reports(&o);

    // No full-band phase: the model's prior.
    let text = without_fullband();
    let o = run(&text);
    assert!(
        o.warnings.iter().any(|w| w.contains("model prior")),
        "{:?}",
        o.warnings
    );
    assert!(chain_report(&o).contains("damping from the model prior"));
    assert_every_method_reports(&o);

    // No prior either: a 1 % damping ratio at the first mode.
    let text = without_fullband()
        .lines()
        .filter(|l| !l.starts_with("damping_nms_per_rad = [1.800e-3"))
        .collect::<Vec<_>>()
        .join("\n");
    let o = run(&text);
    assert!(
        o.warnings
            .iter()
            .any(|w| w.contains("fallback damping ratio, 1 % at the first mode")),
        "{:?}",
        o.warnings
    );
    assert!(
        chain_report(&o).contains("damping from the fallback damping ratio"),
        "{}",
        chain_report(&o)
    );
    assert_every_method_reports(&o);
}

/// Phase 2 fails outright (a 3 s rigid-band record is shorter than the time-domain fit's
/// band limit needs: it validates, then the fit refuses it): a warning, and the run goes
/// on with what the other phases and the model give (here the full-band fit, whose
/// guess starts from the model's prior).
#[test]
fn a_failed_phase_is_a_warning_and_the_run_goes_on() {
    let text = base().replace("use_for_estimators = true", "use_for_estimators = false");
    let start = text.find("[identification.chain]").unwrap();
    let end = start + text[start..].find("\n[").unwrap() + 1;
    let text = format!(
        "{}[identification.chain]\nduration_s = 3.0\ninput = {{ kind = \"sum_of_sines\", components = [{{ amplitude = 0.6, frequency_rad_per_s = 2.0 }}, {{ amplitude = 0.6, frequency_rad_per_s = 4.0 }}] }}\n{}",
        &text[..start],
        &text[end..]
    );
    let o = run(&text);
    assert!(
        o.warnings
            .iter()
            .any(|w| w.contains("identification.chain") && w.contains("record too short")),
        "{:?}",
        o.warnings
    );
    assert!(
        o.warnings.iter().any(|w| w.contains("the fit failed")),
        "{:?}",
        o.warnings
    );
    assert_every_method_reports(&o);
}

/// Phase 2's link damping more than 10× from the model's is reported, marked not used,
/// and the estimators keep the model's: on the geared joint, the rigid-band fit's B
/// absorbs the bearing drag the model gets slightly wrong (33× the model's guess). The
/// guard reads the ratio, not the value: with the model's guess 20× higher, about the
/// same fitted B is within 10× and used.
#[test]
fn a_damping_far_from_the_models_is_reported_and_not_used() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/geared_joint.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let o = run(&text);
    let b = damping_row(&o);
    assert!(!b.identified, "{b:?}");
    let note = b.note.as_deref().unwrap_or_default();
    assert!(
        note.starts_with("not used: ") && note.contains("more than 10x from the model's 1.0120e-3"),
        "{note}"
    );
    assert!(b.estimate > 10.0 * 1.012e-3, "{b:?}");
    assert!(
        o.warnings.iter().any(
            |w| w.contains("rigid-band damping is not identified") && w.contains("model prior")
        ),
        "{:?}",
        o.warnings
    );
    assert!(
        chain_report(&o).contains("damping from the model prior"),
        "{}",
        chain_report(&o)
    );
    let fitted = b.estimate;

    let line = "damping_nms_per_rad = [1.012e-3, 1.619e-2, 6.477e-2]";
    assert!(text.contains(line));
    let o = run(&text.replace(line, "damping_nms_per_rad = [2.024e-2, 3.238e-1, 1.2954]"));
    let b = damping_row(&o);
    assert!(b.identified && b.note.is_none(), "{b:?}");
    // The fit takes the model's damping ratios into account: B moves by 10 %, still
    // 30× the old guess.
    assert!(
        (b.estimate - fitted).abs() < 0.2 * fitted && b.estimate > 10.0 * 1.012e-3,
        "{} vs {fitted}",
        b.estimate
    );
    assert!(
        chain_report(&o).contains("damping from the phase 2 (corrected)"),
        "{}",
        chain_report(&o)
    );
}

/// A full-band fit whose standard errors are infinite (a one-mass chain with a very
/// stiff link) is marked not identified, row by row, and the observers fall back to
/// phase 2 or the prior, with a warning. Before, its rows read "yes" and the observers
/// used k 5× off: the deflection's NRMSE went from 2.4 % (paper) and 4.3 % (Kalman) on
/// the prior to 85 % and 139 %.
#[test]
fn a_full_band_fit_it_could_not_identify_is_marked_and_not_used() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/fullband_unidentified.toml"),
    )
    .unwrap();
    let o = run(&text);
    assert!(
        o.warnings
            .iter()
            .any(|w| w.starts_with("identification.fullband: the fit is not used")),
        "{:?}",
        o.warnings
    );
    let row = o
        .parameters
        .iter()
        .find(|p| p.name == "stiffness" && p.method == "fullband")
        .expect("the full-band stiffness row");
    assert!(!row.identified, "{row:?}");
    assert!(
        !chain_report(&o).contains("full-band fit"),
        "{}",
        chain_report(&o)
    );
    // Measured: 2.4 % and 4.3 %; bounds within 2x.
    for (m, bound) in [("paper", 0.045), ("kalman", 0.08)] {
        let s = o
            .signals
            .iter()
            .find(|s| s.name == "mass1.deflection" && s.method == m)
            .unwrap();
        let e = s.nrmse.unwrap();
        assert!(e < bound, "{m}: {e}");
    }
}

/// A CSV input that ends before the run: its last value is held to the end, and both
/// run paths say so, with where and for how long; one that covers the run says nothing.
#[test]
fn a_csv_input_shorter_than_the_run_is_held_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let rows: String = (0..=200)
        .map(|k| format!("{},{}\n", k as f64 * 0.01, 0.05 * (k as f64 * 0.03).sin()))
        .collect();
    std::fs::write(dir.path().join("u.csv"), format!("time,current\n{rows}")).unwrap();
    let scenario = |duration: f64| {
        format!(
            "[scenario]\nname = \"held\"\n\n[plant.chain]\ninertias_kgm2 = []\n\n\
             [run]\nduration_s = {duration}\nsettle_s = 0.1\n\
             input = {{ kind = \"csv\", path = \"u.csv\", value_column = \"current\" }}\n\n\
             [model.actuator]\ninertia_kgm2 = 2.09e-5\ntorque_constant_nm_per_a = 0.0406\n\n\
             [model.chain]\ninertias_kgm2 = []\n"
        )
    };
    let warnings = |duration: f64| {
        let path = dir.path().join("held.toml");
        let text = scenario(duration);
        std::fs::write(&path, &text).unwrap();
        let s = scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
        let batch = simulated::execute(&plan, &mut |_, _| {}).unwrap().warnings;
        let bounded = simulated::execute_bounded(&plan, &mut |_, _| {})
            .unwrap()
            .warnings;
        assert_eq!(batch, bounded, "both paths say the same");
        batch
    };
    let held = warnings(5.0);
    assert!(
        held.iter()
            .any(|w| w.starts_with("run.input: its samples end at 2 s")
                && w.contains("held for the remaining 2.9999 s")),
        "{held:?}"
    );
    assert!(
        !warnings(2.0).iter().any(|w| w.contains("held")),
        "a file that reaches the last sample holds nothing"
    );
}
