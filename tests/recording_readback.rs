//! The Rerun sink, read back: a synthetic run goes to an `.rrd` file (and to
//! memory), and the dataframe API finds every series, one row per sample on
//! `sim_time`, the values, the 3D transforms, and the report.

use std::f64::consts::PI;

use flexsense::channels::{Channel, RunData, Source, TextReport};
use flexsense::recording::{self, RecordOptions, Sink, readback};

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

/// Everything the sink promises about `data` recorded with `options`, checked on the
/// recording read back from `path`. Reusable for an end-to-end test: it only reads `data`.
pub fn check_recording(path: &std::path::Path, data: &RunData, options: RecordOptions) {
    let rec = readback::load(path).expect("the recording reads back");
    assert!(
        rec.has_blueprint,
        "the default blueprint travels in the file"
    );
    assert_eq!(rec.app_id, recording::app_id(&data.scenario));
    let counts = rec.row_counts();
    let n = data.time.len();
    let dt = data.time[1] - data.time[0];

    for c in data
        .channels
        .iter()
        .filter(|c| !c.quantity.ends_with(".std"))
    {
        // One row per block of `ms` samples, its time and value the block's means.
        let ms = options.samples_per_point(&c.quantity, dt, n);
        let rows = n.div_ceil(ms) as u64;
        let time = recording::block_means(&data.time, ms);
        let entity = format!(
            "/{}",
            recording::series_entity(&c.quantity, &data.label(&c.source))
        );
        assert_eq!(
            counts.get(&entity),
            Some(&rows),
            "{entity}: rows on sim_time"
        );
        let series = rec.scalars(&entity).expect("scalars read back");
        assert_eq!(series.len() as u64, rows, "{entity}");
        let means = recording::block_means(&c.values, ms);
        for k in [0, 1, series.len() / 2, series.len() - 1] {
            let (t, v) = series[k];
            assert!(
                (t - time[k]).abs() < 1e-9,
                "{entity}[{k}]: time {t} vs {}",
                time[k]
            );
            assert!(
                (v - means[k]).abs() <= 1e-12 * means[k].abs().max(1.0),
                "{entity}[{k}]: {v} vs {}",
                means[k]
            );
        }
    }

    // The 3D chain: every true disk turns, every estimate has a ghost, at the display rate.
    let md = options.samples_per_pose(dt, n);
    let n = n.div_ceil(md) as u64;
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
    recording::record(&Sink::File(path.clone()), &data, RecordOptions::FULL).unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() > 0);
    check_recording(&path, &data, RecordOptions::FULL);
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
    recording::record(&Sink::Memory, &data, RecordOptions::default()).unwrap();
    // The bytes of a memory recording are a valid .rrd.
    let bytes = recording::record_to_bytes(&data, RecordOptions::FULL).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory.rrd");
    std::fs::write(&path, bytes).unwrap();
    check_recording(&path, &data, RecordOptions::FULL);
}

#[test]
fn mismatched_channel_length_is_an_error() {
    let mut data = synthetic_run();
    data.channels[0].values.pop();
    let err = recording::record(&Sink::Memory, &data, RecordOptions::default())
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
        recording::record(&Sink::Memory, &data, RecordOptions::default()).unwrap();
    }
    let _ = recording::blueprint(&RunData::default());
    recording::record(&Sink::Memory, &RunData::default(), RecordOptions::default()).unwrap();
}

#[test]
fn default_rates_decimate_signals_by_block_means_and_poses_by_sampling() {
    // 1 kHz run: 500 Hz signals (blocks of 2), 100 Hz poses and absolute angles (every
    // 10th sample; the angles' blocks of 10).
    let data = synthetic_run();
    let options = RecordOptions::default();
    assert_eq!(options.samples_per_point("external_torque", DT, SAMPLES), 2);
    assert_eq!(
        options.samples_per_point("mass2.deflection", DT, SAMPLES),
        2
    );
    assert_eq!(options.samples_per_point("mass2.angle", DT, SAMPLES), 10);
    assert_eq!(options.samples_per_pose(DT, SAMPLES), 10);
    let bytes = recording::record_to_bytes(&data, options).unwrap();
    let full = recording::record_to_bytes(&data, RecordOptions::FULL).unwrap();
    assert!(
        bytes.len() * 3 < full.len() * 2,
        "decimated {} bytes vs full {} bytes",
        bytes.len(),
        full.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("decimated.rrd");
    std::fs::write(&path, bytes).unwrap();
    check_recording(&path, &data, options);
    let rec = readback::load(&path).unwrap();
    assert_eq!(
        rec.scalars("/signals/mass2/angle/paper").unwrap().len(),
        200
    );
    assert_eq!(
        rec.scalars("/signals/external_torque/paper").unwrap().len(),
        1000
    );

    // An odd block: 7 samples per point, the last block shorter (2000 = 285·7 + 5).
    let odd = RecordOptions {
        display_rate: 1000.0 / 7.0,
        signal_rate: 1000.0 / 7.0,
        ..RecordOptions::default()
    };
    let path = dir.path().join("odd.rrd");
    recording::record(&Sink::File(path.clone()), &data, odd).unwrap();
    check_recording(&path, &data, odd);
    let rec = readback::load(&path).unwrap();
    let s = rec.scalars("/signals/motor/angle/truth").unwrap();
    assert_eq!(s.len(), 286);
    // The last block holds samples 1995..2000: mean time 1.997 s, mean angle 4·1.997.
    let (t, v) = s[285];
    assert!((t - 1.997).abs() < 1e-12, "{t}");
    assert!((v - 4.0 * 1.997).abs() < 1e-12, "{v}");
}

#[test]
fn a_long_run_keeps_at_most_max_points_per_series() {
    let data = synthetic_run();
    // 2000 samples, at most 300 points: blocks of ceil(2000/300) = 7 for every series
    // even at the full rates.
    let capped = RecordOptions {
        max_points: 300,
        ..RecordOptions::FULL
    };
    assert_eq!(capped.samples_per_point("external_torque", DT, SAMPLES), 7);
    assert_eq!(capped.samples_per_pose(DT, SAMPLES), 7);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("capped.rrd");
    recording::record(&Sink::File(path.clone()), &data, capped).unwrap();
    check_recording(&path, &data, capped);
    let rec = readback::load(&path).unwrap();
    assert_eq!(
        rec.scalars("/signals/external_torque/truth").unwrap().len(),
        286
    );
}

#[test]
fn block_means_keep_a_spike_area_and_rates_round() {
    assert_eq!(
        recording::block_means(&[0.0, 4.0, 0.0, 0.0, 2.0], 2),
        vec![2.0, 0.0, 2.0]
    );
    let o = RecordOptions::default();
    // 10 kHz: 500 Hz is 20 samples a point; a rate above the control rate is every sample.
    assert_eq!(o.samples_per_point("external_torque", 1e-4, 1000), 20);
    let fast = RecordOptions {
        signal_rate: 1e9,
        ..o
    };
    assert_eq!(fast.samples_per_point("external_torque", 1e-4, 1000), 1);
    assert_eq!(RecordOptions::FULL.samples_per_point("x", 1e-4, 1000), 1);
    // Without a sample period (one sample), every sample.
    assert_eq!(o.samples_per_point("x", 0.0, 1), 1);
}

#[test]
fn errors_are_estimate_minus_truth_and_bands_are_two_sigma() {
    let mut data = synthetic_run();
    let std: Vec<f64> = (0..SAMPLES).map(|k| 0.1 + 1e-4 * k as f64).collect();
    data.channels.push(Channel {
        quantity: "external_torque.std".into(),
        source: Source::Estimate("paper".into()),
        unit: "N·m",
        values: std.clone(),
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("errors.rrd");
    recording::record(&Sink::File(path.clone()), &data, RecordOptions::FULL).unwrap();
    let rec = readback::load(&path).unwrap();
    let truth = data.channel("external_torque", &Source::Truth).unwrap();
    let paper = data
        .channel("external_torque", &Source::Estimate("paper".into()))
        .unwrap();
    let e = rec
        .scalars(&format!(
            "/{}",
            recording::error_entity("external_torque", "paper")
        ))
        .unwrap();
    assert_eq!(e.len(), SAMPLES);
    for k in [0, 777, SAMPLES - 1] {
        // Sign matters: estimate − truth.
        assert!((e[k].1 - (paper.values[k] - truth.values[k])).abs() < 1e-12);
    }
    let plus = rec
        .scalars("/signals/external_torque/paper_plus_2sigma")
        .unwrap();
    let minus = rec
        .scalars("/signals/external_torque/paper_minus_2sigma")
        .unwrap();
    for k in [0, 1500] {
        assert!((plus[k].1 - (paper.values[k] + 2.0 * std[k])).abs() < 1e-12);
        assert!((minus[k].1 - (paper.values[k] - 2.0 * std[k])).abs() < 1e-12);
    }
    // The σ channel itself is not a plotted signal, and a method without σ has no band.
    let entities = rec.entities();
    assert!(!entities.iter().any(|x| x.contains("std")), "{entities:?}");
    assert!(
        !entities.iter().any(|x| x.contains("rigid_plus")),
        "{entities:?}"
    );
    // Mass angles are judged by deflection: no error entity for the raw angle.
    assert!(
        !entities
            .iter()
            .any(|x| x.starts_with("/errors/mass2/angle")),
        "{entities:?}"
    );
}
