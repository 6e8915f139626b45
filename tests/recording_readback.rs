//! The Rerun sink, read back: a synthetic run goes to an `.rrd` file (and to
//! memory), and the dataframe API finds every series, one row per sample on
//! `sim_time`, the values, the 3D transforms, and the report.

use std::f64::consts::PI;

use flexsense::channels::{Channel, RunData, Source, TextReport};
use flexsense::recording::{self, Sink, readback};

const MASSES: usize = 3;
const SAMPLES: usize = 2000;
const DT: f64 = 1e-3;
const METHODS: [&str; 2] = ["paper", "rigid"];

/// A 3-mass run at 1 kHz: truth and two estimates of every mass angle and of
/// the external torque, truth/measured motor signals, the reflected torque,
/// and one report. Each series is a sine whose amplitude and phase encode
/// the quantity and source, so a mix-up shows in the values.
fn synthetic_run() -> RunData {
    let time: Vec<f64> = (0..SAMPLES).map(|k| k as f64 * DT).collect();
    let sine = |amp: f64, hz: f64, phase: f64, offset: f64| -> Vec<f64> {
        time.iter()
            .map(|t| offset + amp * (2.0 * PI * hz * t + phase).sin())
            .collect()
    };
    let mut channels = Vec::new();
    let sources: Vec<Source> = std::iter::once(Source::Truth)
        .chain(METHODS.iter().map(|m| Source::Estimate((*m).to_owned())))
        .collect();
    for (s, source) in sources.iter().enumerate() {
        for i in 1..=MASSES {
            channels.push(Channel {
                quantity: format!("mass{i}.angle"),
                source: source.clone(),
                unit: "rad",
                // Rigid motion of several radians plus a small deflection.
                values: time
                    .iter()
                    .zip(sine(0.01 * i as f64, 3.0, 0.1 * s as f64, 0.0))
                    .map(|(t, d)| 4.0 * t + d)
                    .collect(),
            });
        }
        channels.push(Channel {
            quantity: "external_torque".into(),
            source: source.clone(),
            unit: "N·m",
            values: sine(2.0 + 0.1 * s as f64, 1.5, 0.0, 0.0),
        });
    }
    channels.push(Channel {
        quantity: "external_torque".into(),
        source: Source::TruthFiltered,
        unit: "N·m",
        values: sine(1.9, 1.5, -0.05, 0.0),
    });
    for source in [Source::Truth, Source::Measured] {
        channels.push(Channel {
            quantity: "motor.angle".into(),
            source: source.clone(),
            unit: "rad",
            values: time.iter().map(|t| 4.0 * t).collect(),
        });
    }
    channels.push(Channel {
        quantity: "motor.current".into(),
        source: Source::Measured,
        unit: "A",
        values: sine(1.0, 5.0, 0.0, 0.2),
    });
    channels.push(Channel {
        quantity: "reflected_torque".into(),
        source: Source::Estimate("observer".into()),
        unit: "N·m",
        values: sine(0.5, 3.0, 0.3, 0.0),
    });
    RunData {
        scenario: "readback/three masses (synthetic)".into(),
        time,
        inertias: vec![0.02, 0.01, 0.005],
        motor_inertia: 0.003,
        channels,
        reports: vec![TextReport {
            title: "Stiffness identification".into(),
            markdown: "| spring | k [N·m/rad] |\n|---|---|\n| 1 | 1200 |\n".into(),
        }],
        ..Default::default()
    }
}

/// Everything the sink promises about `data`, checked on the recording read
/// back from `path`. Reusable for an end-to-end test: it only reads `data`.
pub fn check_recording(path: &std::path::Path, data: &RunData) {
    let rec = readback::load(path).expect("the recording reads back");
    assert!(
        rec.has_blueprint,
        "the default blueprint travels in the file"
    );
    assert_eq!(rec.app_id, recording::app_id(&data.scenario));
    let counts = rec.row_counts();
    let n = data.time.len() as u64;

    // Every channel is an entity with one row per sample, values intact.
    for c in &data.channels {
        let entity = format!(
            "/{}",
            recording::series_entity(&c.quantity, &data.label(&c.source))
        );
        assert_eq!(counts.get(&entity), Some(&n), "{entity}: rows on sim_time");
        let series = rec.scalars(&entity).expect("scalars read back");
        assert_eq!(series.len(), data.time.len(), "{entity}");
        for k in [0, 1, data.time.len() / 2, data.time.len() - 1] {
            let (t, v) = series[k];
            assert!(
                (t - data.time[k]).abs() < 1e-9,
                "{entity}[{k}]: time {t} vs {}",
                data.time[k]
            );
            assert_eq!(v, c.values[k], "{entity}[{k}]");
        }
    }

    // The 3D chain: every true disk turns, every estimate has a ghost.
    for i in 1..=data.masses() {
        assert_eq!(
            counts.get(&format!("/world/mass{i}")),
            Some(&n),
            "world/mass{i}"
        );
        assert!(
            counts.contains_key(&format!("/world/mass{i}/marker")),
            "marker of mass{i}"
        );
        for m in data.methods() {
            if data
                .channel(&format!("mass{i}.angle"), &Source::Estimate(m.to_owned()))
                .is_some()
            {
                assert_eq!(
                    counts.get(&format!("/world/ghosts/{m}/mass{i}")),
                    Some(&n),
                    "ghost {m} mass{i}"
                );
            }
        }
    }
    if data.channel("motor.angle", &Source::Truth).is_some() {
        assert_eq!(counts.get("/world/motor"), Some(&n));
    }
    if data.channel("motor.angle", &Source::Measured).is_some() {
        assert_eq!(counts.get("/world/ghosts/measured/motor"), Some(&n));
    }
    for c in data
        .channels
        .iter()
        .filter(|c| c.quantity == "external_torque")
    {
        let entity = format!("/world/external_torque/{}", c.source.label());
        assert_eq!(counts.get(&entity), Some(&n), "{entity}");
    }

    // Reports: static markdown documents.
    for (r, entity) in data
        .reports
        .iter()
        .zip(recording::report_entities(&data.reports))
    {
        let entity = format!("/{entity}");
        let text = rec
            .text(&entity)
            .expect("text reads back")
            .unwrap_or_else(|| panic!("{entity} missing"));
        assert!(
            text.contains(&r.title) && text.contains(&r.markdown),
            "{entity}: {text}"
        );
        assert_eq!(counts.get(&entity), Some(&0), "{entity} is static");
    }
}

#[test]
fn file_sink_round_trips_the_run() {
    let data = synthetic_run();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.rrd");
    recording::record(&Sink::File(path.clone()), &data).unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() > 0);
    check_recording(&path, &data);
    // To look at it (`rerun rrd verify`, the viewer): FLEXSENSE_KEEP_RRD=/some/file.rrd.
    if let Some(keep) = std::env::var_os("FLEXSENSE_KEEP_RRD") {
        std::fs::copy(&path, keep).unwrap();
    }

    // The entity layout of the design: truth and estimates under one parent.
    let rec = readback::load(&path).unwrap();
    let entities = rec.entities();
    for e in [
        "/signals/mass2/angle/truth",
        "/signals/mass2/angle/paper",
        "/signals/mass2/angle/rigid",
        "/signals/external_torque/rigid",
        "/signals/external_torque/truth_filtered",
        "/signals/motor/current/measured",
        "/reports/stiffness_identification",
    ] {
        assert!(
            entities.iter().any(|x| x == e),
            "{e} missing from {entities:?}"
        );
    }
    let s = rec.scalars("/signals/mass2/angle/paper").unwrap();
    let k = 1234;
    assert!((s[k].0 - 1.234).abs() < 1e-12);
    let expected = 4.0 * 1.234 + 0.02 * (2.0 * PI * 3.0 * 1.234 + 0.1).sin();
    assert!(
        (s[k].1 - expected).abs() < 1e-12,
        "{} vs {expected}",
        s[k].1
    );
}

#[test]
fn memory_sink_works_and_bytes_read_back() {
    let data = synthetic_run();
    // The discarding memory sink accepts the whole run.
    recording::record(&Sink::Memory, &data).unwrap();
    // The bytes of a memory recording are a valid .rrd.
    let bytes = recording::record_to_bytes(&data).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory.rrd");
    std::fs::write(&path, bytes).unwrap();
    check_recording(&path, &data);
}

#[test]
fn mismatched_channel_length_is_an_error() {
    let mut data = synthetic_run();
    data.channels[0].values.pop();
    let err = recording::record(&Sink::Memory, &data)
        .unwrap_err()
        .to_string();
    assert!(err.contains("mass1.angle") && err.contains("1999"), "{err}");
}

#[test]
fn names_are_sanitized() {
    let long = "x".repeat(300);
    let id = recording::app_id(&format!("é/{long}"));
    assert!(id.len() <= 180 && id.starts_with("flexsense: _"));
    assert_eq!(
        recording::series_entity("mass2.angle", Source::Truth.label()),
        "signals/mass2/angle/truth"
    );
    assert_eq!(
        recording::series_entity("external_torque", "paper"),
        "signals/external_torque/paper"
    );
    assert_eq!(
        recording::report_entity("Stiffness identification"),
        "reports/stiffness_identification"
    );
}

#[test]
fn blueprint_scales_to_many_masses_and_empty_runs() {
    // Building the layout must not panic for n = 0..=10 or without reports.
    for n in 0..=10 {
        let mut data = synthetic_run();
        data.inertias = vec![0.01; n];
        data.channels.retain(|c| !c.quantity.starts_with("mass"));
        for i in 1..=n {
            data.channels.push(Channel {
                quantity: format!("mass{i}.angle"),
                source: Source::Truth,
                unit: "rad",
                values: vec![0.0; SAMPLES],
            });
        }
        data.reports.clear();
        let _ = recording::blueprint(&data);
        recording::record(&Sink::Memory, &data).unwrap();
    }
    let _ = recording::blueprint(&RunData::default());
    recording::record(&Sink::Memory, &RunData::default()).unwrap();
}
