//! The bounded path (`simulated::execute_bounded`: the main run estimated and judged
//! sample by sample, nothing of it kept) against the batch path (`simulated::execute`),
//! run against run: the same signals, parameters, bounds and warnings.

use std::path::Path;

#[path = "common/long_chain.rs"]
mod long_chain;

use flexsense::metrics::SignalResult;
use flexsense::scenario;
use flexsense::simulated::{self, Outcome};

fn plan(name: &str) -> scenario::convert::Plan {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"));
    let s = scenario::load(&path).unwrap();
    scenario::convert::plan(&s, None).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12) || (a.is_nan() && b.is_nan())
}

fn close_opt(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(x), Some(y)) => close(x, y),
        (x, y) => x == y,
    }
}

fn same_signal(a: &SignalResult, b: &SignalResult) -> bool {
    a.name == b.name
        && a.method == b.method
        && close(a.rmse, b.rmse)
        && close_opt(a.nrmse, b.nrmse)
        && close(a.max_error, b.max_error)
        && close_opt(a.nrmse_filtered, b.nrmse_filtered)
        && close_opt(a.baseline_nrmse, b.baseline_nrmse)
        && close_opt(a.skill, b.skill)
        && close_opt(a.coverage_2sigma, b.coverage_2sigma)
        && close_opt(a.mean_std, b.mean_std)
        && a.impulse_errors.len() == b.impulse_errors.len()
        && a.impulse_errors
            .iter()
            .zip(&b.impulse_errors)
            .all(|(x, y)| close(*x, *y))
        && close_opt(a.lag_s, b.lag_s)
        && a.oracle == b.oracle
}

fn assert_same(name: &str, bounded: &Outcome, batch: &Outcome) {
    assert!(!bounded.kept, "{name}: the bounded path kept the run");
    assert!(bounded.data.channels.is_empty() && bounded.run_record.time.is_empty());
    assert_eq!(bounded.samples, batch.samples, "{name}");
    let names = |o: &Outcome| {
        o.signals
            .iter()
            .map(|s| format!("{}.{}", s.name, s.method))
            .collect::<Vec<_>>()
    };
    assert_eq!(names(bounded), names(batch), "{name}: the signals differ");
    for (a, b) in bounded.signals.iter().zip(&batch.signals) {
        assert!(same_signal(a, b), "{name}: {a:#?}\nbatch: {b:#?}");
    }
    assert_eq!(bounded.parameters, batch.parameters, "{name}");
    assert_eq!(bounded.warnings, batch.warnings, "{name}");
    let passes = |o: &Outcome| o.expectations.iter().map(|e| e.pass).collect::<Vec<_>>();
    assert_eq!(passes(bounded), passes(batch), "{name}");
}

/// Every shipped scenario whose methods are causal: the bounded path's results are the
/// batch path's; the others are run whole, and say so.
#[test]
fn the_bounded_path_scores_every_causal_scenario_as_the_batch_path() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut streamed = Vec::new();
    let mut kept = Vec::new();
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    for path in paths {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let p = plan(&name);
        if flexsense::online::refusal(&p.setup).is_some() {
            kept.push(name);
            continue;
        }
        let bounded = simulated::execute_bounded(&p, &mut |_, _| {}).unwrap();
        let batch = simulated::execute(&p, &mut |_, _| {}).unwrap();
        assert_same(&name, &bounded, &batch);
        streamed.push(name);
    }
    eprintln!("streamed: {streamed:?}\nkept: {kept:?}");
    assert!(streamed.len() >= 8, "{streamed:?}");
}

/// A shipped scenario with its methods and Kalman settings replaced, the causal
/// differentiator, its bounds left out, and `edit` applied.
fn variant(
    name: &str,
    methods: &str,
    kalman: Option<&str>,
    edit: &dyn Fn(String) -> String,
) -> scenario::convert::Plan {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"));
    let mut text = String::new();
    for line in std::fs::read_to_string(&path).unwrap().lines() {
        let line = if line.starts_with("methods = ") {
            format!("methods = {methods}")
        } else if line.starts_with("differentiator = ") && line.contains("savitzky_golay") {
            // The causal differentiator (the zero-phase one needs the whole run).
            "differentiator = { kind = \"filtered\", bandwidth_rad_per_s = 100.0 }".to_owned()
        } else if line.starts_with("kalman = ") {
            kalman.map_or(String::new(), str::to_owned)
        } else {
            line.to_owned()
        };
        text.push_str(&line);
        text.push('\n');
    }
    // The bounds name the methods left out: not this test's concern.
    let text = text[..text.find("[expect]").unwrap_or(text.len())].to_owned();
    let s = scenario::parse(&path, edit(text).into_bytes()).unwrap();
    scenario::convert::plan(&s, None).unwrap()
}

/// A scenario's text with its identification phases replaced by known parameters (the
/// nominal actuator, the model's chain).
fn phases_known(t: &str) -> String {
    let start = t.find("[identification.actuator]").unwrap();
    let end = t.find("[run]").unwrap();
    format!(
        "{}[identification.actuator]\nknown = \"none\"\n\n[identification.chain]\nknown = \"prior\"\n\n{}",
        &t[..start],
        &t[end..]
    )
}

/// The paths agree where the shipped causal scenarios do not go: momentum observers on
/// pulses and contacts (impulse errors), a geared chain with bearing drag and a tip
/// encoder fused by the Kalman filter, and the main encoder behind the first coupling
/// (the Kalman filter alone).
#[test]
fn the_bounded_path_agrees_on_momentum_gears_extra_sensors_and_an_encoder_off_the_motor() {
    let all = "[\"paper\", \"rigid\", \"momentum\", \"momentum2\", \"kalman\"]";
    let kalman = Some("kalman = { torque_scale_uncertainty = 0.05 }");
    let same = |t: String| t;
    // The phases known (they need the motor's angle), the encoder on mass 1.
    let behind = |t: String| {
        phases_known(&t)
            .replace("[plant.sensors]", "[plant.sensors]\nencoder_mass = 1")
            .replace("[model.sensors]", "[model.sensors]\nencoder_mass = 1")
    };
    for (label, p) in [
        ("pulses", variant("lab_torque_pulses", all, kalman, &same)),
        ("contact", variant("lab_torque_contact", all, kalman, &same)),
        (
            "geared",
            variant(
                "geared_joint",
                "[\"paper\", \"rigid\", \"momentum\", \"kalman\"]",
                kalman,
                &same,
            ),
        ),
        (
            "encoder_on_mass_1",
            variant("geared_joint", "[\"rigid\", \"kalman\"]", kalman, &behind),
        ),
    ] {
        let bounded = simulated::execute_bounded(&p, &mut |_, _| {}).unwrap();
        let batch = simulated::execute(&p, &mut |_, _| {}).unwrap();
        assert_same(label, &bounded, &batch);
        if label != "encoder_on_mass_1" {
            assert!(
                bounded
                    .signals
                    .iter()
                    .any(|s| s.method == "momentum2" || s.method == "momentum"),
                "{label}: no momentum observer"
            );
        }
        if label == "pulses" {
            assert!(
                bounded.signals.iter().any(|s| !s.impulse_errors.is_empty()),
                "{label}: no impacts judged"
            );
        }
    }
}

/// `torque_model = "likelihood"` with ideal sensors does not tune (no declared noise to
/// weigh the innovations against: the configured tuning, with a warning), so the filter
/// is causal and the run streams, with the batch path's results and warning; with the
/// lab sensors the same scenario tunes on the whole run and is kept.
#[test]
fn a_likelihood_tuning_that_cannot_run_does_not_keep_the_run() {
    let methods = "[\"rigid\", \"kalman\"]";
    let kalman = Some("kalman = { torque_model = \"likelihood\" }");
    let ideal = |t: String| {
        phases_known(&t)
            .replace("preset = \"lab\"", "preset = \"ideal\"")
            .replace("current_noise_std_a = 0.004", "")
    };
    let p = variant("lab_torque_sine", methods, kalman, &ideal);
    assert_eq!(flexsense::online::refusal(&p.setup), None);
    let bounded = simulated::execute_bounded(&p, &mut |_, _| {}).unwrap();
    let batch = simulated::execute(&p, &mut |_, _| {}).unwrap();
    assert_same("likelihood, ideal sensors", &bounded, &batch);
    assert!(
        bounded
            .warnings
            .iter()
            .any(|w| w.contains("needs the sensors' noise") && w.contains("configured tuning")),
        "{:?}",
        bounded.warnings
    );
    let lab = variant("lab_torque_sine", methods, kalman, &|t| phases_known(&t));
    let why = flexsense::online::refusal(&lab.setup).expect("tuned on the whole run");
    assert!(why.contains("likelihood"), "{why}");
}

/// Impacts that outgrow the one-pass windows: 30 equal pulses, each with a low shoulder
/// (6 % of its height, above the 5 % threshold), fill more than the 2^18 samples the
/// accumulator keeps near the peaks, so it fixes their windows; then a pulse 1.5 times
/// taller raises the threshold above the shoulders, which moves every window. The
/// bounded path runs the main run again knowing the peak and judges every impact as the
/// batch path does.
#[test]
fn impacts_that_outgrow_the_one_pass_windows_are_judged_on_a_second_pass() {
    let mut terms = String::new();
    for k in 0..30 {
        let t = 3.0 + 2.5 * k as f64;
        terms.push_str(&format!(
            "    {{ kind = \"pulse\", start_s = {t}, width_s = 0.8, amplitude = 0.04 }},\n    \
             {{ kind = \"pulse\", start_s = {}, width_s = 0.1, amplitude = 0.0024 }},\n",
            t + 0.8
        ));
    }
    terms.push_str("    { kind = \"pulse\", start_s = 78.0, width_s = 0.5, amplitude = 0.06 },\n");
    let edit = |t: String| {
        let t = phases_known(&t);
        let torques = t.find("[[run.external_torques]]").unwrap();
        let after = torques + t[torques..].find("\n[estimators]").unwrap();
        format!(
            "{}[[run.external_torques]]\nmass = 3\nsignal = {{ kind = \"sum\", terms = [\n{terms}] }}\n{}",
            &t[..torques],
            &t[after..]
        )
        .replace("duration_s = 20.0", "duration_s = 80.0")
        // 10 kHz: the run holds more samples near its peaks than the accumulator keeps.
        .replace("sample_period_s = 1e-3", "sample_period_s = 1e-4")
    };
    let p = variant(
        "lab_torque_pulses",
        "[\"rigid\", \"momentum\"]",
        None,
        &edit,
    );
    assert!(p.run_samples > 750_000, "{} samples", p.run_samples);
    let mut bounded = simulated::execute_bounded(&p, &mut |_, _| {}).unwrap();
    let batch = simulated::execute(&p, &mut |_, _| {}).unwrap();
    let twice = "memory: the main run was simulated twice: its impacts were judged";
    let before = bounded.warnings.len();
    bounded.warnings.retain(|w| !w.starts_with(twice));
    assert_eq!(bounded.warnings.len(), before - 1, "{:?}", bounded.warnings);
    assert_same("impacts that outgrow the windows", &bounded, &batch);
    let impacts = |o: &Outcome| {
        o.signals
            .iter()
            .find(|s| s.name == "external_torque" && s.method == "momentum")
            .map(|s| s.impulse_errors.len())
    };
    assert_eq!(impacts(&batch), Some(31), "every pulse is an impact");
    assert_eq!(impacts(&bounded), impacts(&batch));
}

/// A 40-mass chain: the lagged truths with a lag of more than 64 differentiator
/// low-passes (from mass 33's deflection rate on) are left out on both paths, which say
/// so alike; the external torque's (80 low-passes) is kept.
#[test]
fn a_long_chains_lagged_truths_stop_at_64_low_passes_on_both_paths() {
    let (path, text) = long_chain::sweep_small_with_masses(40);
    let text = text
        .replace("duration_s = 6.0", "duration_s = 0.3")
        .replace("settle_s = 2.0", "settle_s = 0.1");
    let s = scenario::parse(&path, text.into_bytes()).unwrap();
    let p = scenario::convert::plan(&s, None).unwrap();
    let bounded = simulated::execute_bounded(&p, &mut |_, _| {}).unwrap();
    let batch = simulated::execute(&p, &mut |_, _| {}).unwrap();
    assert_same("40 masses", &bounded, &batch);
    let filtered = |name: &str| {
        bounded
            .signals
            .iter()
            .find(|s| s.name == name && s.method == "paper")
            .unwrap_or_else(|| panic!("no {name}"))
            .nrmse_filtered
    };
    assert!(filtered("mass1.deflection").is_some());
    assert!(
        filtered("mass33.deflection").is_some(),
        "64 low-passes: kept"
    );
    assert!(filtered("mass33.deflection_rate").is_none(), "65: left out");
    assert!(filtered("mass40.deflection").is_none());
    assert!(filtered("external_torque").is_some(), "always kept");
    assert!(
        bounded
            .warnings
            .iter()
            .any(|w| w.contains("not computed from mass33.deflection_rate on")),
        "{:?}",
        bounded.warnings
    );
}
