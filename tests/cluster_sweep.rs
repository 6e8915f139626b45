//! `deploy/sweep/`: a sweep split over a job array the way a cluster runs it. Each
//! shard is a separate process started through the shipped scripts with the
//! scheduler's variables (SLURM: `slurm.sbatch` and `shard.sh` with
//! `SLURM_ARRAY_TASK_ID` = 1..N; Kubernetes: `shard.sh` with `JOB_COMPLETION_INDEX`
//! = 0..N-1, as in `k8s-indexed-job.yaml`), `merge.sh` joins them, and the result is
//! byte for byte the unsharded `flexsense sweep` with the same arguments, summary
//! included. Each shard file holds exactly its runs `i mod N = K-1` (an index mapped
//! off by one would name or fill the wrong shard); the scripts refuse a missing,
//! non-numeric or out-of-range index and a missing or stray shard, naming it.
#![cfg(unix)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const SHARDS: u64 = 3;
const SAMPLES: u64 = 12;
/// The sweep's arguments, as `SWEEP_ARGS` holds them (split on whitespace).
const SWEEP_ARGS: &str =
    "--vary plant.chain.stiffness_nm_per_rad=-30%..+30% --samples 12 --seed 11 --seeds 4";

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scenario() -> PathBuf {
    root().join("tests/data/sweep_small.toml")
}

fn script(name: &str) -> PathBuf {
    root().join("deploy/sweep").join(name)
}

/// A command with none of the scripts' variables inherited from the test's own
/// environment (it may itself run in a SLURM job or a pod), and `FLEXSENSE` set to
/// the binary under test.
fn command(program: &Path) -> Command {
    let mut c = Command::new(program);
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_CPUS_PER_TASK",
        "SLURM_SUBMIT_DIR",
        "JOB_COMPLETION_INDEX",
        "SHARDS",
        "OUT_DIR",
        "SCENARIO",
        "SWEEP_ARGS",
        "MERGED",
        "SWEEP_DIR",
        "RAYON_NUM_THREADS",
    ] {
        c.env_remove(v);
    }
    c.env("FLEXSENSE", env!("CARGO_BIN_EXE_flexsense"));
    c
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Run every command at once, as the tasks of an array run, and wait for all.
fn run_all(commands: Vec<Command>) -> Vec<Output> {
    let children: Vec<_> = commands
        .into_iter()
        .map(|mut c| {
            c.stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| {
                    panic!("{c:?}: {e} (are the scripts executable? chmod +x deploy/sweep/*.sh)")
                })
        })
        .collect();
    children
        .into_iter()
        .map(|c| c.wait_with_output().unwrap())
        .collect()
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        text(&o.stdout),
        text(&o.stderr)
    );
}

/// A command's summary: its stdout without the last line (`N runs in ...` of a
/// sweep, `merged N files; ...` of a merge) and the blank line before it.
fn summary(stdout: &[u8]) -> String {
    let s = text(stdout);
    let (summary, last) = s
        .trim_end()
        .rsplit_once("\n\n")
        .unwrap_or_else(|| panic!("no summary in:\n{s}"));
    assert!(
        last.contains("rows written to") && !last.contains('\n'),
        "{last}"
    );
    summary.to_owned()
}

/// The shard files' mapping: `shard_K_of_N.csv` is shard K/N and holds the runs
/// `i mod N = K-1`, all of them.
fn check_shard_files(dir: &Path) {
    for k in 1..=SHARDS {
        let f = dir.join(format!("shard_{k}_of_{SHARDS}.csv"));
        let csv = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let first = csv.lines().next().unwrap();
        assert!(
            first.ends_with(&format!(" shard={k}/{SHARDS}")),
            "{}: {first}",
            f.display()
        );
        let indices: Vec<u64> = csv
            .lines()
            .skip(2)
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        let want: Vec<u64> = (0..SAMPLES).filter(|i| i % SHARDS == k - 1).collect();
        assert_eq!(indices, want, "{}", f.display());
    }
}

/// `merge.sh` on `dir`: its output.
fn merge(dir: &Path) -> Output {
    let mut c = command(&script("merge.sh"));
    c.env("SHARDS", SHARDS.to_string()).arg(dir);
    c.output().unwrap()
}

#[test]
fn slurm_and_kubernetes_shards_merge_into_the_unsharded_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let whole_csv = tmp.path().join("whole.csv");
    let whole = command(Path::new(env!("CARGO_BIN_EXE_flexsense")))
        .arg("sweep")
        .arg(scenario())
        .args(SWEEP_ARGS.split_whitespace())
        .arg("--out")
        .arg(&whole_csv)
        .output()
        .unwrap();
    ok(&whole, "the unsharded sweep");
    let whole_csv = std::fs::read(&whole_csv).unwrap();
    let whole_summary = summary(&whole.stdout);
    assert!(
        whole_summary.contains(&format!("{SAMPLES} runs, 0 failed")),
        "{whole_summary}"
    );

    // SLURM, as sbatch runs the array: slurm.sbatch in the submit directory, its
    // settings from the environment (sbatch --export=ALL), tasks 1..N.
    let slurm = tmp.path().join("slurm");
    let tasks: Vec<Command> = (1..=SHARDS)
        .map(|task| {
            let mut c = command(&script("slurm.sbatch"));
            c.current_dir(root())
                .env("SLURM_ARRAY_TASK_ID", task.to_string())
                .env("SLURM_SUBMIT_DIR", root())
                .env("SLURM_CPUS_PER_TASK", "1")
                .env("SHARDS", SHARDS.to_string())
                .env("OUT_DIR", &slurm)
                .env("SCENARIO", scenario())
                .env("SWEEP_ARGS", SWEEP_ARGS);
            c
        })
        .collect();
    // SLURM, shard.sh directly with its options: tasks 1..N.
    let slurm_args = tmp.path().join("slurm_args");
    let tasks_args: Vec<Command> = (1..=SHARDS)
        .map(|task| {
            let mut c = command(&script("shard.sh"));
            c.env("SLURM_ARRAY_TASK_ID", task.to_string())
                .arg("--shards")
                .arg(SHARDS.to_string())
                .arg("--out-dir")
                .arg(&slurm_args)
                .arg(scenario())
                .args(SWEEP_ARGS.split_whitespace());
            c
        })
        .collect();
    // Kubernetes, as the Indexed Job's pods: shard.sh with SHARDS and OUT_DIR in the
    // environment, the scenario and the sweep's arguments as its args, indices 0..N-1.
    let kube = tmp.path().join("kube");
    let pods: Vec<Command> = (0..SHARDS)
        .map(|index| {
            let mut c = command(&script("shard.sh"));
            c.env("JOB_COMPLETION_INDEX", index.to_string())
                .env("SHARDS", SHARDS.to_string())
                .env("OUT_DIR", &kube)
                .arg(scenario())
                .args(SWEEP_ARGS.split_whitespace());
            c
        })
        .collect();

    for (dir, commands, what) in [
        (&slurm, tasks, "slurm.sbatch"),
        (&slurm_args, tasks_args, "shard.sh --shards (SLURM)"),
        (&kube, pods, "shard.sh (Kubernetes)"),
    ] {
        for (i, o) in run_all(commands).iter().enumerate() {
            ok(o, &format!("{what}, task {i}"));
            // Task i (SLURM_ARRAY_TASK_ID = i+1, JOB_COMPLETION_INDEX = i) is shard
            // i+1: a permutation of the shards would merge just as well, but a rerun
            // of failed tasks (--array=3,7) would then redo the wrong shards.
            let out = text(&o.stdout);
            let last = out.trim_end().lines().last().unwrap_or_default();
            let runs = SAMPLES / SHARDS;
            assert!(
                last.starts_with(&format!("{runs} runs in "))
                    && last.ends_with(&format!("/shard_{}_of_{SHARDS}.csv", i + 1)),
                "{what}, task {i}: {last}"
            );
            if what == "slurm.sbatch" {
                // RAYON_NUM_THREADS = SLURM_CPUS_PER_TASK: one core per task here.
                assert!(last.contains(" runs/s on 1 threads)"), "{last}");
            }
        }
        check_shard_files(dir);
        let m = merge(dir);
        ok(&m, &format!("merge.sh after {what}"));
        let merged = std::fs::read(dir.join("merged.csv")).unwrap();
        assert!(
            merged == whole_csv,
            "{what}: merged CSV differs from the unsharded one"
        );
        assert_eq!(summary(&m.stdout), whole_summary, "{what}: summary differs");
    }

    // merge.sh names a missing shard.
    let dir = &kube;
    std::fs::remove_file(dir.join("merged.csv")).unwrap();
    let second = dir.join(format!("shard_2_of_{SHARDS}.csv"));
    let kept = std::fs::read(&second).unwrap();
    std::fs::remove_file(&second).unwrap();
    let m = merge(dir);
    assert_eq!(m.status.code(), Some(2), "{}", text(&m.stderr));
    let err = text(&m.stderr);
    assert!(
        err.contains(&format!("1 of {SHARDS} shards missing"))
            && err.contains(&format!("shard_2_of_{SHARDS}.csv")),
        "{err}"
    );
    assert!(!dir.join("merged.csv").exists());
    // Shard 1 written under shard 2's name too (what two tasks mapped to the same
    // shard would leave): flexsense names the runs present twice.
    std::fs::copy(dir.join(format!("shard_1_of_{SHARDS}.csv")), &second).unwrap();
    let m = merge(dir);
    assert!(!m.status.success());
    let err = text(&m.stderr);
    assert!(err.contains("more than once: 0, 3, 6, 9"), "{err}");
    // A file for a shard K outside 1..N.
    std::fs::write(&second, kept).unwrap();
    std::fs::write(dir.join(format!("shard_0_of_{SHARDS}.csv")), "").unwrap();
    let m = merge(dir);
    assert_eq!(m.status.code(), Some(2));
    let err = text(&m.stderr);
    assert!(err.contains(&format!("shard_0_of_{SHARDS}.csv")), "{err}");
}

#[test]
fn shard_sh_refuses_a_missing_non_numeric_or_out_of_range_index() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let n = SHARDS;
    let cases: &[(&[(&str, &str)], &str)] = &[
        (&[], "no shard index: neither SLURM_ARRAY_TASK_ID"),
        (&[("SLURM_ARRAY_TASK_ID", "")], "no shard index"),
        (
            &[("SLURM_ARRAY_TASK_ID", "0")],
            "SLURM_ARRAY_TASK_ID=0 is out of range 1..3: submit the array 1-based, --array=1-3",
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "4")],
            "SLURM_ARRAY_TASK_ID=4 is out of range 1..3",
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "2a")],
            "SLURM_ARRAY_TASK_ID=\"2a\" is not a non-negative integer",
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "-1")],
            "SLURM_ARRAY_TASK_ID=\"-1\" is not a non-negative integer",
        ),
        (
            &[("JOB_COMPLETION_INDEX", "3")],
            "JOB_COMPLETION_INDEX=3 is out of range 0..2",
        ),
        (
            &[("JOB_COMPLETION_INDEX", "x")],
            "JOB_COMPLETION_INDEX=\"x\" is not a non-negative integer",
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "1"), ("JOB_COMPLETION_INDEX", "0")],
            "both SLURM_ARRAY_TASK_ID=1 and JOB_COMPLETION_INDEX=0 are set",
        ),
    ];
    let run = |vars: &[(&str, &str)], shards: Option<&str>, extra: &[&str]| {
        let mut c = command(&script("shard.sh"));
        c.env("OUT_DIR", &out).envs(vars.iter().copied());
        if let Some(s) = shards {
            c.env("SHARDS", s);
        }
        c.arg(scenario()).args(SWEEP_ARGS.split_whitespace());
        c.args(extra);
        c.output().unwrap()
    };
    let refused = |o: &Output, want: &str| {
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "want {want:?} in:\n{err}");
        assert!(!out.exists(), "{want}: an output was written");
    };
    for (vars, want) in cases {
        refused(&run(vars, Some(&n.to_string()), &[]), want);
    }
    let slurm1: &[(&str, &str)] = &[("SLURM_ARRAY_TASK_ID", "1")];
    refused(&run(slurm1, None, &[]), "the number of shards is missing");
    refused(&run(slurm1, Some("three"), &[]), "SHARDS=\"three\" is not");
    refused(&run(slurm1, Some("0"), &[]), "need at least 1 shard");
    refused(
        &run(slurm1, Some("3"), &["--shard", "1/3"]),
        "must not contain --shard",
    );
}

/// The shipped SLURM and Kubernetes files agree with each other on the shard count,
/// and the SLURM array is 1-based as shard.sh expects.
#[test]
fn the_shipped_job_files_agree_on_the_shard_count() {
    let read = |f: &str| std::fs::read_to_string(script(f)).unwrap();
    let value_after = |text: &str, key: &str| -> Vec<String> {
        text.match_indices(key)
            .map(|(i, _)| {
                text[i + key.len()..]
                    .trim_start_matches(['"', ' '])
                    .chars()
                    .take_while(|c| c.is_ascii_digit())
                    .collect()
            })
            .collect()
    };
    let sbatch = read("slurm.sbatch");
    let array = value_after(&sbatch, "#SBATCH --array=1-");
    let shards = value_after(&sbatch, "${SHARDS:=");
    assert_eq!(array.len(), 1, "one 1-based #SBATCH --array=1-N");
    assert_eq!(shards, array, "SHARDS default vs --array");
    let k8s = read("k8s-indexed-job.yaml");
    assert!(k8s.contains("completionMode: Indexed"));
    let completions = value_after(&k8s, "completions: ");
    let env = value_after(&k8s, "{name: SHARDS, value: ");
    assert_eq!(completions.len(), 1);
    assert_eq!(env, vec![completions[0].clone(); 2], "SHARDS of both Jobs");
}
