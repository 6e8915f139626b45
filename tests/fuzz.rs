//! Fuzzing of everything that reads a user's file: the scenario parser and converter,
//! the rig parser, the log reader and `sweep merge`. Each case takes a shipped file and
//! mutates it (numbers replaced by hostile values, lines dropped, doubled or swapped,
//! bytes inserted, the text cut short); the reader must answer with a value or an error
//! that names the file, never a panic, and within the declared limits (no case may
//! allocate past them: the limits are checked before allocating).
//!
//! `FUZZ_CASES=N cargo test --test fuzz --release` runs N cases per reader instead of the
//! CI budget (the README gives the longer run's count).

use std::path::{Path, PathBuf};

use flexsense::logs::{self, Encoder, LogSpec};
use flexsense::rig;
use flexsense::scenario;
use proptest::prelude::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn cases(ci: u32) -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(ci)
}

/// Values that have broken parsers and simulators before.
const HOSTILE: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "4294967296",
    "-9223372036854775808",
    "1e18",
    "0.5",
    "3",
    "\"\"",
    "\"truth\"",
    "[]",
    "[1e308, -1]",
    "{}",
    "true",
    "\"../../../etc/passwd\"",
    "\"/dev/zero\"",
    "100000000",
    "1e5",
    "2e3",
];

#[derive(Debug, Clone)]
enum Mutation {
    /// Replace the i-th number of the text by a hostile value.
    Number(usize, usize),
    /// Drop line i.
    Drop(usize),
    /// Repeat line i.
    Double(usize),
    /// Swap lines i and j.
    Swap(usize, usize),
    /// Insert bytes at a position.
    Insert(usize, Vec<u8>),
    /// Cut the text at a position.
    Cut(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..HOSTILE.len()).prop_map(|(i, h)| Mutation::Number(i, h)),
        1 => any::<usize>().prop_map(Mutation::Drop),
        1 => any::<usize>().prop_map(Mutation::Double),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| Mutation::Swap(i, j)),
        1 => (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8)).prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => any::<usize>().prop_map(Mutation::Cut),
    ]
}

/// Byte ranges of the numbers in `text` (a digit run with its sign, point and exponent).
fn numbers(text: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() {
            let start = if i > 0 && text[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            let mut j = i;
            while j < text.len()
                && (text[j].is_ascii_digit()
                    || matches!(text[j], b'.' | b'e' | b'E' | b'_')
                    || (matches!(text[j], b'-' | b'+') && matches!(text[j - 1], b'e' | b'E')))
            {
                j += 1;
            }
            out.push(start..j);
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

fn apply(text: &[u8], ms: &[Mutation]) -> Vec<u8> {
    let mut t = text.to_vec();
    for m in ms {
        let lines =
            |t: &[u8]| -> Vec<Vec<u8>> { t.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect() };
        match m {
            Mutation::Number(i, h) => {
                let nums = numbers(&t);
                if !nums.is_empty() {
                    let r = nums[i % nums.len()].clone();
                    t.splice(r, HOSTILE[*h].bytes());
                }
            }
            Mutation::Drop(i) => {
                let mut l = lines(&t);
                let k = i % l.len();
                l.remove(k);
                t = l.join(&b'\n');
            }
            Mutation::Double(i) => {
                let mut l = lines(&t);
                let k = i % l.len();
                let line = l[k].clone();
                l.insert(k, line);
                t = l.join(&b'\n');
            }
            Mutation::Swap(i, j) => {
                let mut l = lines(&t);
                let n = l.len();
                l.swap(i % n, j % n);
                t = l.join(&b'\n');
            }
            Mutation::Insert(i, bytes) => {
                let k = i % (t.len() + 1);
                t.splice(k..k, bytes.iter().copied());
            }
            Mutation::Cut(i) => {
                let k = i % (t.len() + 1);
                t.truncate(k);
            }
        }
    }
    t
}

fn shipped_scenarios() -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "toml").then(|| {
                let b = std::fs::read(&p).unwrap();
                (p, b)
            })
        })
        .collect();
    v.sort();
    v
}

/// Longest a reader may take on one case.
const WATCHDOG: std::time::Duration = std::time::Duration::from_secs(5);

/// `f()` on its own thread, or `None` when it does not answer within [`WATCHDOG`] (a
/// hang is a failure; the thread is left behind).
fn within<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(WATCHDOG).ok()
}

/// An error must say where: the file's name is in its message.
fn located(file: &Path, message: &str) -> Result<(), TestCaseError> {
    let name = file.file_name().unwrap().to_string_lossy();
    prop_assert!(
        message.contains(name.as_ref()),
        "unlocated error: {message}"
    );
    prop_assert!(!message.is_empty());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(1500), failure_persistence: None, max_shrink_iters: 50, ..ProptestConfig::default() })]

    #[test]
    fn scenario_reader_answers_every_mutation(which in any::<usize>(), ms in prop::collection::vec(mutation(), 1..4)) {
        let all = shipped_scenarios();
        let (path, text) = &all[which % all.len()];
        // Parsed where the shipped file lives, so its relative CSV paths resolve.
        let mutated = apply(text, &ms);
        let shown = String::from_utf8_lossy(&mutated).into_owned();
        let p = path.clone();
        let answer = within(move || match scenario::parse(&p, mutated) {
            Err(e) => Some(e.to_string()),
            Ok(s) => scenario::convert::plan(&s, None).err().map(|e| e.to_string()),
        });
        match answer {
            None => prop_assert!(false, "no answer within {WATCHDOG:?} for\n{shown}"),
            Some(Some(message)) => located(path, &message)?,
            Some(None) => {}
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(1000), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn rig_reader_answers_every_mutation(ms in prop::collection::vec(mutation(), 1..4)) {
        let path = root().join("scenarios/logs/rig.toml");
        let text = std::fs::read(&path).unwrap();
        let mutated = String::from_utf8_lossy(&apply(&text, &ms)).into_owned();
        if let Err(e) = rig::parse(&path, &mutated) {
            located(&path, &e.to_string())?;
        }
    }

    #[test]
    fn log_reader_answers_every_mutation(ms in prop::collection::vec(mutation(), 1..4)) {
        let src = root().join("scenarios/logs/run.csv");
        let text = std::fs::read(&src).unwrap();
        // The first 300 lines: enough for every check, fast to read.
        let head: Vec<u8> = text.split(|&b| b == b'\n').take(300).collect::<Vec<_>>().join(&b'\n');
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.csv");
        std::fs::write(&path, apply(&head, &ms)).unwrap();
        for resample in [logs::Resample::Refuse, logs::Resample::Linear] {
            let spec = LogSpec {
                sample_period: 1e-3,
                tolerance: 1e-6,
                encoder: Encoder::Counts(65536),
                min_duration: 0.05,
                velocity_required: false,
                memory_bytes: 1000 * 2600,
                memory_taken: 0,
                row_bytes: 2600,
                resample,
                input: logs::Input::Current,
                sensors: Vec::new(),
            };
            match logs::read(&path, &spec) {
                Err(e) => located(&path, &e.to_string())?,
                // A resampled log is on the period, every value finite.
                Ok((log, _)) => prop_assert!(
                    log.time.windows(2).all(|w| ((w[1] - w[0]) / 1e-3 - 1.0).abs() < 1e-6)
                        && log.samples.iter().all(|s| s.current.is_finite()
                            && s.angle.is_finite()
                            && s.velocity.is_finite())
                ),
            }
        }
    }

    #[test]
    fn sweep_merge_answers_every_mutation(ms in prop::collection::vec(mutation(), 1..4)) {
        let src = root().join("tests/data/sweep_shard.csv");
        let text = std::fs::read(&src).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("shard.csv");
        std::fs::write(&path, apply(&text, &ms)).unwrap();
        if let Err(e) = flexsense::sweep::merge(std::slice::from_ref(&path)) {
            located(&path, &format!("{e:#}"))?;
        }
    }
}
