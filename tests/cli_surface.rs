//! The command line's surface: diagnostics drawn with the source line and a caret and
//! every independent error of a file at once, clap's own refusals of conflicting
//! recording flags, shell completions and man pages from the clap definition, output
//! errors (a closed pipe, a full disk) as exit statuses rather than panics, and the
//! console tables pinned as snapshots.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_flexsense"));
    c.current_dir(root()).env("NO_COLOR", "1");
    c
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

const BAD: &str = r#"[scenario]
name = "two words"
descripton = "typo"

[plant.actuator]
inertia_kgm2 = -2e-5

[plant.chain]
inertias_kgm2 = [5e-4, 5e-4]
stifness_nm_per_rad = 1.5
stiffness_nm_per_rad = 1.5
damping_nms_per_rad = 1e-3

[model.actuator]
inertia_kgm2 = 2e-5
torque_constant_nm_per_a = 0.04

[model.chain]
inertias_kgm2 = [5e-4, 5e-4]

[run]
duration_s = 1.0
input = { kind = "sine", amplitude = 0.1, frequency_rad_per_s = 5.0 }

[expect]
"external_torque.paper.nrmse" = -1
"#;

#[test]
fn validate_draws_every_misspelled_key_at_once_with_its_line_and_caret() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.toml");
    std::fs::write(&f, BAD).unwrap();
    let o = bin().arg("validate").arg(&f).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // Both typos, each at its line, with its source line, a caret and the suggestion.
    assert!(err.contains("bad.toml:3:1"), "{err}");
    assert!(err.contains("bad.toml:10:1"), "{err}");
    assert!(err.contains("descripton = \"typo\""), "{err}");
    assert!(err.contains("^^^^^^^^^^^^^^^^^^^"), "{err}"); // under stifness_nm_per_rad
    assert!(err.contains("help: did you mean `description`?"), "{err}");
    assert!(
        err.contains("help: did you mean `stiffness_nm_per_rad`?"),
        "{err}"
    );
    assert!(err.contains("2 problems in"), "{err}");
    assert!(!err.contains('\u{1b}'), "no colour off a terminal:\n{err}");
}

#[test]
fn validate_reports_the_independent_sections_together() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.toml");
    let fixed = BAD
        .replace("descripton = \"typo\"\n", "")
        .replace("stifness_nm_per_rad = 1.5\n", "");
    std::fs::write(&f, fixed).unwrap();
    let o = bin().arg("validate").arg(&f).output().unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for what in [
        "scenario.name: must be 1-100 letters",
        "plant.actuator.inertia_kgm2: must be > 0",
        "expect.\"external_torque.paper.nrmse\": must be >= 0",
        "3 problems in",
    ] {
        assert!(err.contains(what), "missing {what:?} in\n{err}");
    }
    // The caret sits under the offending value.
    let line = err
        .lines()
        .find(|l| l.contains("inertia_kgm2 = -2e-5"))
        .unwrap();
    let next = err.lines().skip_while(|l| *l != line).nth(1).unwrap();
    assert_eq!(next.find('^'), line.find("-2e-5"), "{err}");
}

#[test]
fn conflicting_recording_flags_are_refused_by_clap() {
    for flags in [
        &["--save", "x.rrd", "--no-rerun"][..],
        &["--spawn", "--connect", "rerun+http://127.0.0.1:9876/proxy"],
        &["--save", "x.rrd", "--spawn"],
    ] {
        for cmd in ["run", "compare"] {
            let o = bin()
                .args([cmd, "scenarios/paper_ivb_stiffness.toml"])
                .args(flags)
                .output()
                .unwrap();
            let (_, err) = text(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd} {flags:?}: {err}");
            assert!(
                err.contains("cannot be used with"),
                "{cmd} {flags:?}: {err}"
            );
        }
    }
}

#[test]
fn completions_and_man_pages_come_from_the_clap_definition() {
    for (shell, marker) in [
        ("bash", "_flexsense"),
        ("zsh", "#compdef flexsense"),
        ("fish", "complete -c flexsense"),
    ] {
        let o = bin().args(["completions", shell]).output().unwrap();
        let (out, err) = text(&o);
        assert!(o.status.success(), "{shell}: {err}");
        assert!(out.contains(marker), "{shell}:\n{out}");
        for sub in ["run", "estimate", "compare", "sweep", "validate"] {
            assert!(out.contains(sub), "{shell} lacks {sub}");
        }
    }
    let o = bin().arg("man").output().unwrap();
    let (out, _) = text(&o);
    assert!(
        out.starts_with(".ie") || out.contains(".TH flexsense"),
        "{out}"
    );
    assert!(out.contains("estimate"), "{out}");
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .arg("man")
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    for page in [
        "flexsense.1",
        "flexsense-run.1",
        "flexsense-estimate.1",
        "flexsense-sweep.1",
    ] {
        let p = dir.path().join(page);
        let t = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(t.contains(".TH"), "{page}");
    }
}

#[test]
fn a_closed_pipe_exits_quietly_and_a_full_disk_with_a_message() {
    // The reader is gone before the first write: every write fails with EPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = bin()
        .args(["completions", "bash"])
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(141), "{err}");
    assert!(err.is_empty(), "quiet: {err}");
    assert!(!err.contains("panicked"), "{err}");

    if std::path::Path::new("/dev/full").exists() {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = bin()
            .args(["validate", "scenarios/paper_ivb_stiffness.toml"])
            .stdout(Stdio::from(full))
            .output()
            .unwrap();
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("No space left on device"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// The console tables of `check` and `estimate`, pinned: a change of format or number
/// shows as a snapshot diff (`cargo insta review`, or `INSTA_UPDATE=always`).
#[test]
fn console_tables_are_pinned() {
    let o = bin()
        .args(["check", "scenarios/paper_ivb_stiffness.toml"])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    insta::assert_snapshot!("check_paper_ivb_stiffness", out);

    let o = bin()
        .args([
            "estimate",
            "--no-rerun",
            "--rig",
            "scenarios/logs/rig.toml",
            "--unloaded",
            "scenarios/logs/unloaded.csv",
            "--rigid",
            "scenarios/logs/rigid.csv",
            "--run",
            "scenarios/logs/run.csv",
        ])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    insta::assert_snapshot!("estimate_shipped_logs", out);

    let o = bin()
        .args([
            "compare",
            "--no-rerun",
            "scenarios/paper_ivb_stiffness.toml",
        ])
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    insta::assert_snapshot!("compare_paper_ivb_stiffness", out);
}
