//! The drivetrain as built, end to end (scenario → simulator → estimators → metrics):
//! a geared chain gives the NRMSE of its hand-referred gearless twin; what the tip
//! encoder of `scenarios/geared_joint.toml` buys, method by method (README "A geared
//! joint"); a model sensor the plant lacks, bad gear ratios and gears on the rapier
//! engine are refused by name.

use std::path::{Path, PathBuf};

use flexsense::metrics::SignalResult;
use flexsense::scenario::{self, convert};
use flexsense::simulated;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The exported logs of `dir`: the run's, and the phases' when `phases`.
fn log_paths(dir: &Path, phases: bool) -> flexsense::estimate::LogPaths {
    flexsense::estimate::LogPaths {
        unloaded: phases.then(|| dir.join("unloaded.csv")),
        rigid: phases.then(|| dir.join("rigid.csv")),
        run: dir.join("run.csv"),
        resample: flexsense::logs::Resample::Refuse,
        band: None,
        detrend: false,
    }
}

fn geared_text() -> String {
    std::fs::read_to_string(root().join("scenarios/geared_joint.toml")).unwrap()
}

/// Run a scenario's text; its signal rows.
fn run(text: &str) -> Vec<SignalResult> {
    let path = Path::new("drivetrain_test.toml");
    let s = scenario::parse(path, text.as_bytes().to_vec()).unwrap_or_else(|e| panic!("{e}"));
    let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
    simulated::execute(&plan, &mut |_, _| {}).unwrap().signals
}

fn nrmse(rows: &[SignalResult], name: &str, method: &str) -> f64 {
    rows.iter()
        .find(|r| r.name == name && r.method == method)
        .and_then(|r| r.nrmse)
        .unwrap_or_else(|| panic!("no NRMSE for {name} {method}"))
}

/// `text` with `old` replaced by `new`, which must occur exactly once.
fn with(text: &str, old: &str, new: &str) -> String {
    assert_eq!(text.matches(old).count(), 1, "{old}");
    text.replacen(old, new, 1)
}

/// The geared joint without its tip encoder: the model's extra sensor removed (the
/// plant keeps it, unused).
fn motor_only(text: &str) -> String {
    with(
        text,
        "extra = [{ type = \"encoder\", mass = 3, counts_per_rev = 65536 }]\n",
        "",
    )
}

#[test]
fn a_geared_chain_scores_as_its_hand_referred_twin() {
    // The plant and the model referred by hand (G = 1, 4, 8: J/G², k/G², B/G², the drag
    // /G², the external torque /G), gears removed; without the tip encoder, whose
    // quantization differs (its counts are on its own shaft), the estimators see the
    // same motor signals up to rounding, and every NRMSE must agree.
    let geared = motor_only(&geared_text());
    let mut twin = geared.clone();
    for (old, new) in [
        (
            "inertias_kgm2 = [5.1529e-4, 8.24464e-3, 3.963328e-2]",
            "inertias_kgm2 = [5.1529e-4, 5.1529e-4, 6.1927e-4]",
        ),
        (
            "stiffness_nm_per_rad = [1.5465, 24.744, 98.976]",
            "stiffness_nm_per_rad = [1.5465, 1.5465, 1.5465]",
        ),
        (
            "damping_nms_per_rad = [8.433e-4, 1.34928e-2, 5.39712e-2]",
            "damping_nms_per_rad = [8.433e-4, 8.433e-4, 8.433e-4]",
        ),
        ("gear_ratios = [1.0, 4.0, 2.0]        # link 2", "# link 2"),
        (
            "ground_damping_nms_per_rad = [0.0, 1.6e-3, 2.56e-2]",
            "ground_damping_nms_per_rad = [0.0, 1e-4, 4e-4]",
        ),
        (
            "inertias_kgm2 = [5.2508e-4, 8.0797e-3, 4.0624e-2]",
            "inertias_kgm2 = [5.2508e-4, 5.0498125e-4, 6.3475e-4]",
        ),
        (
            "stiffness_ratios = [1.0, 16.0, 64.0]",
            "stiffness_ratios = [1.0, 1.0, 1.0]",
        ),
        (
            "stiffness_nm_per_rad = [1.454, 23.26, 93.04]",
            "stiffness_nm_per_rad = [1.454, 1.45375, 1.45375]",
        ),
        (
            "damping_nms_per_rad = [1.012e-3, 1.619e-2, 6.477e-2]",
            "damping_nms_per_rad = [1.012e-3, 1.011875e-3, 1.01203125e-3]",
        ),
        (
            "gear_ratios = [1.0, 4.0, 2.0]                       # tooth",
            "# tooth",
        ),
        (
            "ground_damping_nms_per_rad = [0.0, 1.65e-3, 2.5e-2]",
            "ground_damping_nms_per_rad = [0.0, 1.03125e-4, 3.90625e-4]",
        ),
        (
            "amplitude = 0.16, frequency_rad_per_s = 2.0 }",
            "amplitude = 0.02, frequency_rad_per_s = 2.0 }",
        ),
    ] {
        twin = with(&twin, old, new);
    }
    let (a, b) = (run(&geared), run(&twin));
    let mut compared = 0;
    for r in &a {
        let Some(x) = r.nrmse else { continue };
        let y = nrmse(&b, &r.name, &r.method);
        assert!(
            (x - y).abs() <= 1e-6 * x.max(1e-3),
            "{} {}: geared {x} vs referred twin {y}",
            r.name,
            r.method
        );
        compared += 1;
    }
    assert!(compared >= 30, "only {compared} rows compared");
}

#[test]
fn what_the_tip_encoder_buys_on_the_geared_joint() {
    let text = geared_text();
    let (with_tip, without) = (run(&text), run(&motor_only(&text)));
    println!(
        "| method | external torque, motor encoder | + tip encoder | mass 3 deflection, motor encoder | + tip encoder |"
    );
    for method in ["rigid", "momentum", "paper", "kalman", "kalman_rts"] {
        let deflection = |rows: &[SignalResult]| {
            rows.iter()
                .find(|r| r.name == "mass3.deflection" && r.method == method)
                .and_then(|r| r.nrmse)
        };
        println!(
            "| {method} | {:.2} % | {:.2} % | {} | {} |",
            100.0 * nrmse(&without, "external_torque", method),
            100.0 * nrmse(&with_tip, "external_torque", method),
            deflection(&without).map_or("-".into(), |x| format!("{:.2} %", 100.0 * x)),
            deflection(&with_tip).map_or("-".into(), |x| format!("{:.2} %", 100.0 * x)),
        );
    }
    // The methods that keep to the motor side are untouched by it.
    for method in ["rigid", "momentum", "paper"] {
        assert_eq!(
            nrmse(&with_tip, "external_torque", method),
            nrmse(&without, "external_torque", method),
            "{method}"
        );
    }
    // The Kalman methods: the load's motion 2.6 to 3.2 times better (measured 0.62 % vs
    // 1.97 % filtered, 0.37 % vs 0.96 % smoothed); the torque less (1.96 % vs 3.02 %,
    // 2.60 % vs 2.82 %).
    for method in ["kalman", "kalman_rts"] {
        let (a, b) = (
            nrmse(&with_tip, "mass3.deflection", method),
            nrmse(&without, "mass3.deflection", method),
        );
        assert!(
            a < 0.5 * b,
            "{method}: mass 3 deflection {a} with, {b} without"
        );
        let (a, b) = (
            nrmse(&with_tip, "external_torque", method),
            nrmse(&without, "external_torque", method),
        );
        assert!(a <= b, "{method}: torque {a} with, {b} without");
    }
}

fn refused(text: &str) -> String {
    let path = Path::new("drivetrain_test.toml");
    match scenario::parse(path, text.as_bytes().to_vec()) {
        Err(e) => e.to_string(),
        Ok(s) => match convert::plan(&s, None) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted"),
        },
    }
}

#[test]
fn bad_drivetrains_and_sensors_are_refused_by_name() {
    let text = geared_text();
    for (old, new, expect) in [
        (
            "extra = [{ type = \"encoder\", mass = 3 }]   # the load's",
            "extra = []   # the load's",
            "model.sensors.extra[0]",
        ),
        (
            "gear_ratios = [1.0, 4.0, 2.0]        # link 2",
            "gear_ratios = [1.0, 4.0]        # link 2",
            "plant.chain.gear_ratios",
        ),
        (
            "gear_ratios = [1.0, 4.0, 2.0]        # link 2",
            "gear_ratios = [1.0, -4.0, 2.0]        # link 2",
            "plant.chain.gear_ratios[1]",
        ),
        (
            "gear_ratios = [1.0, 4.0, 2.0]                       # tooth",
            "gear_ratios = [1.0, 0.0, 2.0]                       # tooth",
            "model.chain.gear_ratios[1]",
        ),
        (
            "extra = [{ type = \"encoder\", mass = 3, counts_per_rev = 65536 }]",
            "extra = [{ type = \"encoder\", mass = 4, counts_per_rev = 65536 }]",
            "model.sensors.extra[0].mass",
        ),
        (
            "extra = [{ type = \"encoder\", mass = 3 }]   # the load's",
            "extra = [{ type = \"link_torque\", link = 0 }]   # the load's",
            "plant.sensors.extra[0].link",
        ),
        (
            "[plant.actuator]",
            "[plant]\nengine = \"rapier\"\n\n[plant.actuator]",
            "gear_ratios",
        ),
    ] {
        let message = refused(&with(&text, old, new));
        assert!(message.contains(expect), "{expect}: {message}");
    }
}

/// The geared joint with its only motor-side angle behind the first coupling (the
/// main encoder on mass 1): the phases known (they need the motor's angle), the
/// Kalman methods alone; its exported rig estimates the same.
#[test]
fn an_encoder_behind_the_coupling_runs_the_kalman_methods_alone() {
    let text = geared_text();
    let start = text.find("[identification.actuator]").unwrap();
    let end = text.find("[run]").unwrap();
    let mut t = format!(
        "{}[identification.actuator]\nknown = \"none\"\n\n[identification.chain]\nknown = \"prior\"\n\n{}",
        &text[..start],
        &text[end..text.find("[expect]").unwrap()]
    );
    for section in [
        "[plant.sensors]\npreset = \"lab\"\n",
        "[model.sensors]\npreset = \"lab\"\n",
    ] {
        t = with(&t, section, &format!("{section}encoder_mass = 1\n"));
    }
    let t = motor_only(&t);
    let path = Path::new("drivetrain_test.toml");
    let s = scenario::parse(path, t.as_bytes().to_vec()).unwrap();
    let plan = convert::plan(&s, None).unwrap();
    let outcome = simulated::execute(&plan, &mut |_, _| {}).unwrap();
    for m in ["paper", "rigid", "momentum"] {
        assert!(
            outcome
                .warnings
                .iter()
                .any(|w| w.contains(&format!("method \"{m}\" left out")) && w.contains("mass 1")),
            "{m}: {:?}",
            outcome.warnings
        );
        assert!(outcome.signals.iter().all(|r| r.method != m));
    }
    // Measured 2.62 % (filter; the anchor's 2.9 % is most of it) and 8.9 % for the
    // coupling's own deflection, now seen from the other side.
    let tau = nrmse(&outcome.signals, "external_torque", "kalman");
    assert!(tau < 0.052, "{tau}");
    let d1 = nrmse(&outcome.signals, "mass1.deflection", "kalman");
    assert!(d1 < 0.18, "{d1}");
    // The rig it exports says where the encoder is, and estimates the same.
    let dir = tempfile::tempdir().unwrap();
    flexsense::estimate::export_logs(dir.path(), &plan, &outcome).unwrap();
    let rig = flexsense::rig::load(&dir.path().join("rig.toml")).unwrap();
    assert_eq!(rig.setup.model.encoder_mass, 1);
    let est =
        flexsense::estimate::estimate_logs(&rig, &log_paths(dir.path(), false), &mut |_, _| {})
            .unwrap();
    let e = est
        .errors
        .iter()
        .find(|e| e.name == "external_torque" && e.method == "kalman")
        .unwrap();
    assert_eq!(e.nrmse, Some(tau));
    // A measured phase needs the motor's angle: refused by name.
    let measured_phase = with(
        &t,
        "[identification.actuator]\nknown = \"none\"\n",
        "[identification.actuator]\nduration_s = 6.0\ninput = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 3.0 }\n",
    );
    let message = refused(&measured_phase);
    assert!(
        message.contains("identification.actuator") && message.contains("mass 1"),
        "{message}"
    );
    // The model must say where the plant's encoder is.
    let message = refused(&with(
        &t,
        "[model.sensors]\npreset = \"lab\"\nencoder_mass = 1\n",
        "[model.sensors]\npreset = \"lab\"\n",
    ));
    assert!(message.contains("model.sensors.encoder_mass"), "{message}");
}

/// A torque-commanded drive: `plant.actuator.input = "torque"`, its current channel the
/// drive's torque in N·m, the model's torque constant 1. The anchor is then exact, its
/// exported run log has a `torque` column, and `estimate` on it is the run's.
#[test]
fn a_torque_commanded_drive_is_its_own_anchor() {
    let mut t = geared_text();
    t.truncate(t.find("[expect]").unwrap());
    for (old, new) in [
        (
            "torque_constant_nm_per_a = 0.0418    # +3 % over the datasheet k_to\n",
            "input = \"torque\"\n",
        ),
        (
            "torque_constant_nm_per_a = 0.0406    # k_to, datasheet (40.6 mN·m/A)\n",
            "torque_constant_nm_per_a = 1.0\n",
        ),
        (
            "[plant.sensors]\npreset = \"lab\"\n",
            // The lab sensor's 5 mA and ±5 A in N·m at the plant's 0.0418 N·m/A.
            "[plant.sensors]\npreset = \"lab\"\ncurrent_noise_std_a = 2.09e-4\ncurrent_adc_range_a = 0.209\n",
        ),
        (
            "current_noise_std_a = 0.004 ",
            "current_noise_std_a = 1.672e-4 ",
        ),
        (
            "amplitude = 0.1, frequency_rad_per_s = 1.3",
            "amplitude = 0.00418, frequency_rad_per_s = 1.3",
        ),
    ] {
        t = with(&t, old, new);
    }
    // Every current amplitude of the phases as the same torque.
    for (a, b) in [
        ("amplitude = 0.03,", "amplitude = 0.001254,"),
        ("amplitude = 0.08,", "amplitude = 0.003344,"),
        ("amplitude = 0.05,", "amplitude = 0.00209,"),
        ("amplitude = 0.04,", "amplitude = 0.001672,"),
    ] {
        t = with(&t, a, b);
    }
    let t = t.replace("amplitude = 0.6,", "amplitude = 0.02508,");
    let path = Path::new("drivetrain_test.toml");
    let s = scenario::parse(path, t.as_bytes().to_vec()).unwrap();
    let plan = convert::plan(&s, None).unwrap();
    let outcome = simulated::execute(&plan, &mut |_, _| {}).unwrap();
    let kt = outcome
        .parameters
        .iter()
        .find(|p| p.name == "torque_constant" && p.method == "identified")
        .unwrap();
    assert_eq!((kt.truth, kt.estimate), (Some(1.0), 1.0));
    let dir = tempfile::tempdir().unwrap();
    flexsense::estimate::export_logs(dir.path(), &plan, &outcome).unwrap();
    let run_log = std::fs::read_to_string(dir.path().join("run.csv")).unwrap();
    let header = run_log.lines().find(|l| !l.starts_with('#')).unwrap();
    assert!(header.starts_with("time,torque,position,"), "{header}");
    let rig = flexsense::rig::load(&dir.path().join("rig.toml")).unwrap();
    let est =
        flexsense::estimate::estimate_logs(&rig, &log_paths(dir.path(), true), &mut |_, _| {})
            .unwrap();
    for method in ["paper", "kalman", "kalman_rts"] {
        let e = est
            .errors
            .iter()
            .find(|e| e.name == "external_torque" && e.method == method)
            .unwrap();
        assert_eq!(
            e.nrmse,
            Some(nrmse(&outcome.signals, "external_torque", method)),
            "{method}"
        );
    }
    // A torque constant on a torque drive, or a model that does not know it, is refused.
    let message = refused(&with(
        &t,
        "input = \"torque\"\n",
        "input = \"torque\"\ntorque_constant_nm_per_a = 0.0418\n",
    ));
    assert!(
        message.contains("plant.actuator.torque_constant_nm_per_a"),
        "{message}"
    );
    let message = refused(&with(
        &t,
        "torque_constant_nm_per_a = 1.0\n",
        "torque_constant_nm_per_a = 0.0406\n",
    ));
    assert!(
        message.contains("model.actuator.torque_constant_nm_per_a"),
        "{message}"
    );
}

/// What phase 2 cannot fit is said, and the run goes on: a model with a ground
/// stiffness falls back to the priors. `known = "truth"` on a geared chain is the
/// referred truth (an oracle): the Kalman filter is then at the anchor's floor.
#[test]
fn ground_stiffness_and_known_truth_on_a_geared_chain() {
    let mut t = geared_text();
    t.truncate(t.find("[expect]").unwrap());
    let stiff = with(
        &t,
        "ground_damping_nms_per_rad = [0.0, 1.6e-3, 2.56e-2]",
        "ground_damping_nms_per_rad = [0.0, 1.6e-3, 2.56e-2]\nground_stiffness_nm_per_rad = [0.0, 6.4e-3, 0.0]",
    );
    let stiff = with(
        &stiff,
        "ground_damping_nms_per_rad = [0.0, 1.65e-3, 2.5e-2]",
        "ground_damping_nms_per_rad = [0.0, 1.65e-3, 2.5e-2]\nground_stiffness_nm_per_rad = [0.0, 6.4e-3, 0.0]",
    );
    let path = Path::new("drivetrain_test.toml");
    let plan = convert::plan(&scenario::parse(path, stiff.into_bytes()).unwrap(), None).unwrap();
    let o = simulated::execute(&plan, &mut |_, _| {}).unwrap();
    assert!(
        o.warnings
            .iter()
            .any(|w| w.contains("identification.chain: not fitted")
                && w.contains("ground stiffness")),
        "{:?}",
        o.warnings
    );
    // Measured 3.38 % on the model's priors.
    let tau = nrmse(&o.signals, "external_torque", "kalman");
    assert!(tau < 0.068, "{tau}");

    let start = t.find("[identification.chain]").unwrap();
    let end = t.find("[run]").unwrap();
    let truth = format!(
        "{}[identification.chain]\nknown = \"truth\"\n\n{}",
        &t[..start],
        &t[end..]
    );
    let rows = run(&truth);
    // Measured 1.47 % (the anchor's 2.9 % bias partly cancels); unreferred it was 48 %.
    let tau = nrmse(&rows, "external_torque", "kalman");
    assert!(tau < 0.03, "{tau}");
}

/// The extra encoder's column is checked as the main one is: unwrapped, whole counts.
#[test]
fn an_extra_encoder_column_is_checked_like_the_position() {
    let shipped = root().join("scenarios/logs_geared");
    let text = std::fs::read_to_string(shipped.join("run.csv")).unwrap();
    let rig = flexsense::rig::load(&shipped.join("rig.toml")).unwrap();
    let spec = rig.log_spec(flexsense::rig::LogKind::Run);
    let header = text.lines().position(|l| !l.starts_with('#')).unwrap();
    let column = text
        .lines()
        .nth(header)
        .unwrap()
        .split(',')
        .position(|c| c == "mass3.position")
        .unwrap();
    for (value, expect) in [(98_304.0_f64, "half a revolution"), (12.5, "integers")] {
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let row = header + 4000;
        let mut cells: Vec<String> = lines[row].split(',').map(str::to_owned).collect();
        let old: f64 = cells[column].parse().unwrap();
        cells[column] = format!("{}", old + value);
        lines[row] = cells.join(",");
        let e = flexsense::logs::parse(Path::new("run.csv"), &lines.join("\n"), &spec).unwrap_err();
        let message = e.to_string();
        assert!(
            message.contains("mass3.position")
                && message.contains(expect)
                && message.contains(&format!(":{}:", row + 1)),
            "{message}"
        );
    }
}

/// An extra encoder logged in its own unit (degrees, beside a main position in counts)
/// gives the same estimates; `unit = "counts"` without counts is refused by name.
#[test]
fn an_extra_encoder_in_its_own_unit() {
    let shipped = root().join("scenarios/logs_geared");
    let dir = tempfile::tempdir().unwrap();
    for f in ["unloaded.csv", "rigid.csv"] {
        std::fs::copy(shipped.join(f), dir.path().join(f)).unwrap();
    }
    let rig_text = std::fs::read_to_string(shipped.join("rig.toml")).unwrap();
    let entry = "[[model.sensors.extra]]\ntype = \"encoder\"\nmass = 3\ncounts_per_rev = 65536\n";
    std::fs::write(
        dir.path().join("rig.toml"),
        with(&rig_text, entry, &format!("{entry}unit = \"deg\"\n")),
    )
    .unwrap();
    let text = std::fs::read_to_string(shipped.join("run.csv")).unwrap();
    let mut column = None;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with('#') {
                return l.to_owned();
            }
            let mut cells: Vec<String> = l.split(',').map(str::to_owned).collect();
            match column {
                None => column = cells.iter().position(|c| c == "mass3.position"),
                Some(c) => {
                    let counts: f64 = cells[c].parse().unwrap();
                    cells[c] = (counts * 360.0 / 65536.0).to_string();
                }
            }
            cells.join(",")
        })
        .collect();
    std::fs::write(dir.path().join("run.csv"), lines.join("\n") + "\n").unwrap();
    let estimate = |d: &Path| {
        let rig = flexsense::rig::load(&d.join("rig.toml")).unwrap();
        flexsense::estimate::estimate_logs(&rig, &log_paths(d, true), &mut |_, _| {}).unwrap()
    };
    let (a, b) = (estimate(&shipped), estimate(dir.path()));
    let tau = |e: &flexsense::estimate::Estimated, m: &str| {
        e.errors
            .iter()
            .find(|r| r.name == "external_torque" && r.method == m)
            .and_then(|r| r.nrmse)
            .unwrap()
    };
    for m in ["kalman", "kalman_rts"] {
        assert!(
            (tau(&a, m) - tau(&b, m)).abs() < 1e-9,
            "{m}: {} vs {}",
            tau(&a, m),
            tau(&b, m)
        );
    }
    let bad = with(
        &rig_text,
        entry,
        "[[model.sensors.extra]]\ntype = \"encoder\"\nmass = 3\ncounts_per_rev = 0\nunit = \"counts\"\n",
    );
    std::fs::write(dir.path().join("rig.toml"), bad).unwrap();
    let e = flexsense::rig::load(&dir.path().join("rig.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.sensors.extra[0].unit"), "{e}");
}
