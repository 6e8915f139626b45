//! Contact with the environment: the lever scenarios on both engines.
//!
//! `contact_lever_rapier.toml` runs the main run on the rapier engine with a lever on
//! mass 3 striking a compliant obstacle; `contact_lever_exact.toml` is the same contact as
//! the exact engine's equivalent penalty stop. Their `[expect]` bounds are checked in
//! `tests/scenarios.rs`; here: what the recording holds, and where the truth torque is.

use std::path::Path;

use flexsense::channels::{RunData, Source};
use flexsense::recording::{RecordOptions, Sink, readback, record};
use flexsense::scenario::{self, convert};
use flexsense::simulated::{self as experiment, Outcome};

/// The stop angle of both scenarios' `[run.contact]`, rad.
const CONTACT_ANGLE: f64 = 0.2;

fn run(name: &str) -> Outcome {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"));
    let s = scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
    experiment::execute(&plan, &mut |_, _| {}).unwrap_or_else(|e| panic!("{name}: {e:#}"))
}

fn truth<'a>(data: &'a RunData, quantity: &str) -> &'a [f64] {
    &data
        .channel(quantity, &Source::Truth)
        .unwrap_or_else(|| panic!("no truth {quantity}"))
        .values
}

/// Runs of consecutive non-zero samples.
fn episodes(v: &[f64]) -> usize {
    let mut count = 0;
    let mut on = false;
    for &x in v {
        if x != 0.0 && !on {
            count += 1;
        }
        on = x != 0.0;
    }
    count
}

#[test]
fn rapier_contact_recording_has_the_lever_obstacle_and_contact_points() {
    let outcome = run("contact_lever_rapier");
    let data = &outcome.data;
    let samples = data.time.len();
    let names: Vec<&str> = data.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        ["motor", "mass1", "mass2", "mass3", "lever", "obstacle"]
    );
    for b in &data.bodies {
        assert_eq!(b.translations.len(), samples, "{}", b.name);
        assert_eq!(b.rotations.len(), samples, "{}", b.name);
    }
    assert_eq!(data.contacts.points.len(), samples);
    assert!(data.contacts.touching_samples() > 0);

    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("contact.rrd");
    record(&Sink::File(file.clone()), data, RecordOptions::FULL).expect("recording written");
    let rec = readback::load(&file).expect("recording read back");
    let entities = rec.entities();
    for e in [
        "/world/rapier",
        "/world/rapier/lever",
        "/world/rapier/obstacle",
        "/world/rapier/mass3",
        "/world/rapier/contacts",
    ] {
        assert!(
            entities.iter().any(|x| x == e),
            "{e} missing from the recording; entities: {entities:?}"
        );
    }
    // The lever and the disks move: one pose per sample; the obstacle never moves (static
    // pose only); the contact points: one batch per sample (empty while not touching).
    assert_eq!(rec.rows("/world/rapier/lever"), samples as u64);
    assert_eq!(rec.rows("/world/rapier/mass3"), samples as u64);
    assert_eq!(rec.rows("/world/rapier/obstacle"), 0);
    assert_eq!(rec.rows("/world/rapier/contacts"), samples as u64);
}

#[test]
fn rapier_contact_torque_is_nonzero_only_during_impacts() {
    let outcome = run("contact_lever_rapier");
    let data = &outcome.data;
    let tau = truth(data, "external_torque");
    let tip = truth(data, "mass3.angle");
    let touching = &data.contacts.points;
    let active: Vec<usize> = (0..tau.len()).filter(|&k| tau[k] != 0.0).collect();
    assert!(
        episodes(tau) >= 10,
        "several impacts expected, got {} contact episodes",
        episodes(tau)
    );
    // Impacts are short: the torque is zero on most of the run.
    assert!(
        (active.len() as f64) < 0.05 * tau.len() as f64,
        "{} of {} samples carry a contact torque",
        active.len(),
        tau.len()
    );
    for &k in &active {
        // Only while rapier reports contact points, only near the obstacle, only pushing back.
        assert!(
            !touching[k].is_empty(),
            "torque {} at sample {k} without contact points",
            tau[k]
        );
        assert!(
            tip[k] > CONTACT_ANGLE - 0.02,
            "torque {} at sample {k} with the tip at {} rad, away from the obstacle",
            tau[k],
            tip[k]
        );
        assert!(
            tau[k] < 0.0,
            "the obstacle pulled: {} at sample {k}",
            tau[k]
        );
    }
    // And the lever never turns round to meet the obstacle's back face.
    assert!(tip.iter().all(|&a| a.abs() < 2.0));
}

#[test]
fn exact_engine_penalty_stop_acts_only_past_the_contact_angle() {
    let outcome = run("contact_lever_exact");
    let data = &outcome.data;
    assert!(data.bodies.is_empty() && data.contacts.points.is_empty());
    let tau = truth(data, "external_torque");
    let tip = truth(data, "mass3.angle");
    assert!(episodes(tau) >= 5, "got {} contact episodes", episodes(tau));
    for k in 0..tau.len() {
        if tau[k] != 0.0 {
            assert!(
                tip[k] > CONTACT_ANGLE,
                "torque at {} rad (sample {k})",
                tip[k]
            );
            assert!(tau[k] < 0.0, "the stop pulled at sample {k}");
        }
    }
}

/// A penalty stop whose contact is shorter than a few samples is named, with what to
/// change: its truth is the stop's torque at the sample instants, which misses the
/// impacts (1e6 N·m/rad on the last mass: about 78 µs at 1 kHz, and the truth reads 0
/// on nearly every sample). The same stop at 100 N·m/rad (about 7.8 ms) is not named.
#[test]
fn a_contact_shorter_than_the_samples_is_named() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/stiff_stop.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let go = |text: &str| {
        let s = scenario::parse(&path, text.as_bytes().to_vec()).unwrap_or_else(|e| panic!("{e}"));
        let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
        experiment::execute(&plan, &mut |_, _| {}).unwrap_or_else(|e| panic!("{e:#}"))
    };
    let o = go(&text);
    let w: Vec<&String> = o
        .warnings
        .iter()
        .filter(|w| w.contains("a contact lasts about"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", o.warnings);
    assert!(
        w[0].starts_with("run.external_torques[0].contact: a contact lasts about 7.8")
            && w[0].contains("mass 3"),
        "{}",
        w[0]
    );
    let tau = truth(&o.data, "external_torque");
    let touching = tau.iter().filter(|t| **t != 0.0).count();
    assert!(touching * 100 < tau.len(), "{touching} of {}", tau.len());

    let soft = text.replace("stiffness_nm_per_rad = 1e6", "stiffness_nm_per_rad = 1e2");
    assert_ne!(soft, text);
    let o = go(&soft);
    assert!(
        !o.warnings
            .iter()
            .any(|w| w.contains("a contact lasts about")),
        "{:?}",
        o.warnings
    );
}
