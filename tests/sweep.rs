//! `flexsense sweep`: a 200-run Monte Carlo over ±30 % stiffness and 20 noise
//! seeds on a short scenario (`tests/data/sweep_small.toml`) finishes, every
//! run produces its metrics, and its four shards merge into exactly the
//! unsharded CSV and summary; merge names missing and duplicated runs; a
//! perturbation that makes the plant invalid is a row with an error.

use std::path::{Path, PathBuf};

use flexsense::sweep::{self, SweepSpec, Vary};

fn spec(shard: Option<(u64, u64)>) -> SweepSpec {
    SweepSpec {
        scenario: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml"),
        vary: vec![Vary::parse("plant.chain.stiffness_nm_per_rad=-30%..+30%").unwrap()],
        samples: 200,
        seed: 7,
        seeds: Some(20),
        shard,
    }
}

#[test]
fn a_200_run_sweep_and_its_shards_merge_into_the_same_result() {
    let start = std::time::Instant::now();
    let whole = sweep::run(&spec(None), &|| {}).expect("sweep");
    let secs = start.elapsed().as_secs_f64();
    println!("200 runs in {secs:.2} s ({:.1} runs/s)", 200.0 / secs);
    assert_eq!(whole.rows.len(), 200);
    assert!(
        whole.rows.iter().all(|r| r.error.is_empty()),
        "a run failed"
    );
    let seeds: std::collections::BTreeSet<u64> = whole.rows.iter().map(|r| r.noise_seed).collect();
    assert_eq!(seeds.len(), 20, "20 noise seeds");
    let k: Vec<f64> = whole
        .rows
        .iter()
        .map(|r| r.values[0].parse().unwrap())
        .collect();
    assert!(
        k.iter()
            .all(|&k| (1.5465 * 0.7..=1.5465 * 1.3).contains(&k))
    );
    assert!(k.iter().cloned().fold(f64::MAX, f64::min) < 1.5465 * 0.75);
    assert!(k.iter().cloned().fold(f64::MIN, f64::max) > 1.5465 * 1.25);
    let csv = whole.to_csv().unwrap();
    for col in [
        "external_torque.paper.nrmse",
        "external_torque.rigid.nrmse",
        "reflected_torque.observer.rmse",
    ] {
        assert!(csv.lines().nth(1).unwrap().contains(col), "column {col}");
    }
    let summary = whole.summary();
    print!("{summary}");

    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for k in 1..=4 {
        let part = sweep::run(&spec(Some((k, 4))), &|| {}).expect("shard");
        assert_eq!(part.rows.len(), 50);
        let f = dir.path().join(format!("shard{k}.csv"));
        std::fs::write(&f, part.to_csv().unwrap()).unwrap();
        files.push(f);
    }
    files.reverse(); // the order of the files does not matter
    let merged = sweep::merge(&files).expect("merge");
    assert_eq!(merged.to_csv().unwrap(), csv, "merged CSV differs");
    assert_eq!(merged.summary(), summary, "merged summary differs");
    // The unsharded CSV read back is the same sweep.
    let f = dir.path().join("whole.csv");
    std::fs::write(&f, &csv).unwrap();
    assert_eq!(sweep::Sweep::from_csv(&f).unwrap().to_csv().unwrap(), csv);

    let err = sweep::merge(&files[..3]).unwrap_err().to_string();
    assert!(err.contains("50 of 200 runs missing"), "{err}");
    assert!(err.contains(": 0, 4, 8, 12,"), "{err}");
    let dup = sweep::merge(&[files[0].clone(), files[0].clone()])
        .unwrap_err()
        .to_string();
    assert!(dup.contains("more than once"), "{dup}");
}

#[test]
fn an_invalid_perturbation_is_a_row_with_an_error() {
    let mut s = spec(None);
    s.samples = 4;
    s.vary = vec![Vary::parse("plant.chain.inertias_kgm2[1]=-1e-3..1e-3").unwrap()];
    let r = sweep::run(&s, &|| {}).expect("sweep");
    let failed: Vec<_> = r.rows.iter().filter(|r| !r.error.is_empty()).collect();
    let ok = r.rows.len() - failed.len();
    println!("{}", r.summary());
    assert!(!failed.is_empty() && ok > 0, "{} failed of 4", failed.len());
    assert!(
        failed[0].error.contains("inertias_kgm2[1]"),
        "{}",
        failed[0].error
    );
    assert!(failed[0].metrics.is_empty());
    // A typo in the field fails the sweep up front, not every run.
    s.vary = vec![Vary::parse("plant.chian.stiffness_nm_per_rad=-1%..1%").unwrap()];
    assert!(sweep::run(&s, &|| {}).is_err());
}

/// A field the file leaves out is inserted as the scenario reads it: a whole number for
/// the encoder's counts (a float had been refused), a float for the sample period.
#[test]
fn a_field_left_out_of_the_file_is_drawn_in_its_own_type() {
    let mut s = spec(None);
    s.samples = 3;
    s.vary = vec![
        Vary::parse("plant.sensors.encoder_counts_per_rev=4096..65536").unwrap(),
        Vary::parse("plant.timing.sample_period_s=5e-4..1e-3").unwrap(),
    ];
    let r = sweep::run(&s, &|| {}).expect("sweep");
    for row in &r.rows {
        assert!(row.error.is_empty(), "{}", row.error);
        let counts: f64 = row.values[0].parse().unwrap();
        assert_eq!(counts.fract(), 0.0, "{}", row.values[0]);
        assert!((4096.0..=65536.0).contains(&counts), "{counts}");
        let period: f64 = row.values[1].parse().unwrap();
        assert!(
            period.fract() != 0.0 && (5e-4..=1e-3).contains(&period),
            "{period}"
        );
    }
    let periods: std::collections::BTreeSet<&str> =
        r.rows.iter().map(|r| r.values[1].as_str()).collect();
    assert_eq!(periods.len(), 3, "the period is drawn, not rounded");
    // A model field (a number or the word "truth") too, and a float field the file writes
    // as a whole number (`duration_s = 6.0` rewritten `6`) varies continuously.
    let text = std::fs::read_to_string(&s.scenario)
        .unwrap()
        .replace("duration_s = 6.0", "duration_s = 6");
    let dir = tempfile::tempdir().unwrap();
    s.scenario = dir.path().join("sweep_small.toml");
    std::fs::write(&s.scenario, text).unwrap();
    s.vary = vec![
        Vary::parse("model.sensors.encoder_counts_per_rev=4096..65536").unwrap(),
        Vary::parse("run.duration_s=-20%..+20%").unwrap(),
    ];
    let r = sweep::run(&s, &|| {}).expect("sweep");
    for row in &r.rows {
        assert!(row.error.is_empty(), "{}", row.error);
        let counts: f64 = row.values[0].parse().unwrap();
        assert_eq!(counts.fract(), 0.0, "{}", row.values[0]);
        let duration: f64 = row.values[1].parse().unwrap();
        assert!(duration.fract() != 0.0, "{duration}: rounded");
    }
}

#[test]
fn the_cli_shards_merges_and_names_missing_runs() {
    let bin = env!("CARGO_BIN_EXE_flexsense");
    let dir = tempfile::tempdir().unwrap();
    let scenario = spec(None).scenario;
    let shard = |k: u32| {
        let out = dir.path().join(format!("s{k}.csv"));
        let o = std::process::Command::new(bin)
            .arg("sweep")
            .arg(&scenario)
            .args(["--vary", "plant.chain.stiffness_nm_per_rad=-30%..+30%"])
            .args(["--samples", "6", "--seed", "7", "--seeds", "2"])
            .args(["--shard", &format!("{k}/2")])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (a, b) = (shard(1), shard(2));
    let merged = dir.path().join("m.csv");
    let o = std::process::Command::new(bin)
        .args(["sweep", "merge"])
        .arg(&a)
        .arg(&b)
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("6 runs, 0 failed"), "{stdout}");
    assert!(stdout.contains("external_torque"), "{stdout}");
    assert_eq!(
        std::fs::read_to_string(&merged).unwrap().lines().count(),
        2 + 6
    );
    let o = std::process::Command::new(bin)
        .args(["sweep", "merge"])
        .arg(&a)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("3 of 6 runs missing") && err.contains("1, 3, 5"),
        "{err}"
    );
}

/// `--vary` reaches the plant and the model separately: a plant field changes the
/// simulator and leaves what the estimators are told alone, and a model field the
/// reverse (on main before the model section, varying the plant's inertias varied the
/// estimators' too, and the corrected k stayed within 0.03 % on every run).
#[test]
fn vary_reaches_the_plant_and_the_model_separately() {
    use flexsense::scenario::{self, convert};
    use flexsense::sweep::apply;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let plan_of = |doc: &toml::Table| {
        let s = scenario::parse(&path, toml::to_string(doc).unwrap().into_bytes()).unwrap();
        convert::plan(&s, None).unwrap()
    };
    let base: toml::Table = text.parse().unwrap();
    let p0 = plan_of(&base);
    for (field, plant_moves) in [
        ("plant.chain.inertias_kgm2=+5%..+5%", true),
        ("model.chain.inertias_kgm2=+5%..+5%", false),
    ] {
        let mut doc = base.clone();
        apply(&mut doc, &Vary::parse(field).unwrap(), 0.5).unwrap();
        let p = plan_of(&doc);
        let plant = p.run.chain.inertias[1] / p0.run.chain.inertias[1];
        let model = p.setup.model.inertias[1] / p0.setup.model.inertias[1];
        let (moved, kept) = if plant_moves {
            (plant, model)
        } else {
            (model, plant)
        };
        assert!((moved - 1.05).abs() < 1e-12, "{field}: {plant} {model}");
        assert_eq!(kept, 1.0, "{field}");
    }
}

/// What a sweep refuses or flags: a field varied twice and `scenario.seed` up front; a
/// run's error names the field, not a line of the rewritten scenario; a sweep whose
/// every run fails writes its CSV and exits 2; `sweep merge` refuses a cell no sweep
/// writes (a metric that is not finite, a `pass` other than empty, true or false).
#[test]
fn a_sweep_refuses_what_it_cannot_mean_and_fails_when_every_run_does() {
    let mut s = spec(None);
    s.samples = 2;
    for (vary, why) in [
        (
            vec![
                "plant.chain.stiffness_nm_per_rad=-1%..1%",
                "plant.chain.stiffness_nm_per_rad=1..2",
            ],
            "given twice",
        ),
        (
            vec![
                "plant.chain.inertias_kgm2=-1%..1%",
                "plant.chain.inertias_kgm2[1]=-1%..1%",
            ],
            "overlaps --vary plant.chain.inertias_kgm2",
        ),
        (
            vec!["scenario.seed=1..100"],
            "each run's seed is the sweep's",
        ),
    ] {
        s.vary = vary.iter().map(|v| Vary::parse(v).unwrap()).collect();
        let err = format!("{:#}", sweep::run(&s, &|| {}).unwrap_err());
        assert!(err.contains(why), "{err}");
    }

    let bin = env!("CARGO_BIN_EXE_flexsense");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fail.csv");
    let o = std::process::Command::new(bin)
        .arg("sweep")
        .arg(&s.scenario)
        .args(["--vary", "run.duration_s=1e9..2e9", "--samples", "2"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("every one of the 2 runs failed"), "{err}");
    let csv = std::fs::read_to_string(&out).unwrap();
    let row = csv.lines().nth(2).unwrap();
    assert!(
        row.contains("run.duration_s: ") && !row.contains(".toml:"),
        "{row}"
    );

    // A good shard, then its cells corrupted.
    let good = dir.path().join("good.csv");
    let o = std::process::Command::new(bin)
        .arg("sweep")
        .arg(&s.scenario)
        .args(["--vary", "plant.chain.stiffness_nm_per_rad=-5%..5%"])
        .args(["--samples", "2"])
        .arg("--out")
        .arg(&good)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&good).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let head: Vec<&str> = lines[1].split(',').collect();
    let (pass, metric) = (
        head.iter().position(|h| *h == "pass").unwrap(),
        head.len() - 1,
    );
    for (col, value, why) in [
        (metric, "inf", "is not a finite number"),
        (metric, "NaN", "is not a finite number"),
        (pass, "maybe", "is not empty, true or false"),
    ] {
        let mut cells: Vec<String> = lines[2].split(',').map(str::to_owned).collect();
        cells[col] = value.to_owned();
        let saved = std::mem::replace(&mut lines[2], cells.join(","));
        let bad = dir.path().join("bad.csv");
        std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
        lines[2] = saved;
        let err = format!("{:#}", sweep::merge(&[bad]).unwrap_err());
        assert!(
            err.contains(why) && err.contains(&format!("{value:?}")),
            "{err}"
        );
    }
}
