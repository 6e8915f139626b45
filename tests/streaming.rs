//! Live streaming (`--spawn`, `--connect`): the main run's truth and measurements go to
//! the sink chunk by chunk while the run is simulated, before the estimators run, and the
//! recording that results is the same as one written at the end: every series once, at
//! its rate. A live memory sink stands in for the viewer.

use std::cell::RefCell;
use std::path::Path;

use flexsense::channels::Source;
use flexsense::recording::{RecordOptions, Recorder, Sink, readback};
use flexsense::{scenario, simulated};

#[test]
fn the_main_run_streams_while_it_computes_and_the_recording_is_whole() {
    streams("one_mass_sanity");
    // Three masses, every estimator, 10 kHz.
    streams("paper_ivd_external_torque");
}

fn streams(name: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join(format!("scenarios/{name}.toml"));
    let s = scenario::parse(&path, std::fs::read(&path).unwrap()).unwrap();
    let plan = scenario::convert::plan(&s, None).unwrap();
    let options = RecordOptions::default();
    let mut recorder = Recorder::new(Sink::Memory, options);
    let samples = simulated::recorded_samples(&plan);
    recorder
        .start(&plan.name, plan.setup.sample_period, samples)
        .unwrap();
    let chunk = recorder.chunk().expect("a live sink streams");
    assert!(chunk < samples / 4, "chunk {chunk} of {samples} samples");

    // What happened, in order: streamed chunks and the phases' progress.
    let events = RefCell::new(Vec::<String>::new());
    let outcome = {
        let mut sink = |t: &[f64], c: &[flexsense::channels::Channel]| {
            assert!(c.iter().all(|c| c.values.len() == t.len()));
            assert!(c.iter().any(|c| c.source == Source::Truth));
            assert!(c.iter().any(|c| c.source == Source::Measured));
            events.borrow_mut().push(format!("chunk {}", t.len()));
            recorder.stream(t, c)
        };
        let mut stream = simulated::Stream {
            chunk,
            sink: &mut sink,
        };
        let mut progress = |what: &str, _: f64| {
            let mut e = events.borrow_mut();
            if e.last().map(String::as_str) != Some(what) {
                e.push(what.to_owned());
            }
        };
        simulated::execute_streaming(&plan, &mut progress, Some(&mut stream)).unwrap()
    };
    let events = events.into_inner();
    let chunks: Vec<usize> = events
        .iter()
        .filter_map(|e| e.strip_prefix("chunk ")?.parse().ok())
        .collect();
    assert!(chunks.len() >= 4, "{events:?}");
    assert_eq!(chunks.iter().sum::<usize>(), samples);
    assert!(chunks[..chunks.len() - 1].iter().all(|&c| c == chunk));
    // Every chunk arrives before the estimators start.
    let last_chunk = events.iter().rposition(|e| e.starts_with("chunk")).unwrap();
    let estimators = events
        .iter()
        .position(|e| e == "estimators")
        .expect("the estimators report progress");
    assert!(last_chunk < estimators, "{events:?}");

    let bytes = recorder.finish_to_bytes(&outcome.data).unwrap();
    assert_eq!(outcome.data.time.len(), samples);
    check_whole(&bytes, &outcome.data, options);
}

/// The recording in `bytes` holds every plotted series of `data` once, at its rate.
fn check_whole(bytes: &[u8], data: &flexsense::channels::RunData, options: RecordOptions) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("streamed.rrd");
    std::fs::write(&file, bytes).unwrap();
    let rec = readback::load(&file).unwrap();
    assert!(rec.has_blueprint);
    let dt = data.time[1] - data.time[0];
    let samples = data.time.len();
    let counts = rec.row_counts();
    for c in &data.channels {
        if c.quantity.ends_with(".std") {
            continue;
        }
        let entity = format!(
            "/{}",
            flexsense::recording::series_entity(&c.quantity, &data.label(&c.source))
        );
        let m = options.samples_per_point(&c.quantity, dt, samples);
        // Streamed chunk by chunk or sent at the end: once, one row per block.
        assert_eq!(
            counts.get(&entity),
            Some(&(samples.div_ceil(m) as u64)),
            "{entity}"
        );
        let got = rec.scalars(&entity).unwrap();
        let want = flexsense::recording::block_means(&c.values, m);
        for k in [0, got.len() / 3, got.len() - 1] {
            assert!(
                (got[k].1 - want[k]).abs() <= 1e-12 * want[k].abs().max(1.0),
                "{entity}[{k}]: {} vs {}",
                got[k].1,
                want[k]
            );
        }
    }
}

#[test]
fn estimate_streams_the_run_log_before_estimating() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/logs");
    let rig = flexsense::rig::load(&root.join("rig.toml")).unwrap();
    let paths = flexsense::estimate::LogPaths {
        unloaded: Some(root.join("unloaded.csv")),
        rigid: Some(root.join("rigid.csv")),
        run: root.join("run.csv"),
        resample: flexsense::logs::Resample::Refuse,
        band: None,
        detrend: false,
    };
    let options = RecordOptions::default();
    let mut recorder = Recorder::new(Sink::Memory, options);
    recorder
        .start(&rig.name, rig.setup.sample_period, 0)
        .unwrap();
    let events = RefCell::new(Vec::<String>::new());
    let e = {
        let mut shown = |t: &[f64], c: &[flexsense::channels::Channel]| {
            assert!(!c.is_empty() && c.iter().all(|c| c.source == Source::Measured));
            events.borrow_mut().push(format!("log {}", t.len()));
            recorder.stream(t, c)
        };
        let mut progress = |what: &str, _: f64| {
            let mut e = events.borrow_mut();
            if e.last().map(String::as_str) != Some(what) {
                e.push(what.to_owned());
            }
        };
        flexsense::estimate::estimate_logs_streaming(&rig, &paths, &mut progress, &mut shown)
            .unwrap()
    };
    let events = events.into_inner();
    let log = events
        .iter()
        .position(|e| e.starts_with("log "))
        .expect("streamed");
    let estimators = events
        .iter()
        .position(|e| e == "estimators")
        .expect("progress");
    assert!(log < estimators, "{events:?}");
    let bytes = recorder.finish_to_bytes(&e.data).unwrap();
    check_whole(&bytes, &e.data, options);
}
