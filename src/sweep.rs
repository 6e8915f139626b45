//! Monte Carlo sweeps: one scenario, many runs with perturbed parameters and
//! noise seeds, one CSV row per run, percentiles per method and metric.
//!
//! # Design
//!
//! - **What varies.** Each `--vary FIELD=RANGE` names a scenario TOML path
//!   (`plant.chain.stiffness_nm_per_rad`, `plant.chain.inertias_kgm2[2]`,
//!   `run.external_torques[0].signal.amplitude`; indices 0-based as in the
//!   scenario errors) and a range: absolute `LO..HI`, or relative to the
//!   file's value `-30%..+30%` (the value times `1 + u`, `u` uniform in
//!   `[-0.3, 0.3]`). A relative range on a list (a per-link stiffness) scales
//!   every element by the same factor; an absolute one sets every element. An
//!   absolute range may create a field the file leaves at its default; a
//!   relative one needs the value in the file. Each field is drawn in the type
//!   the scenario reads there, whatever the file's literal: a whole number
//!   (the draw rounded) for an integer field, a float otherwise
//!   (`duration_s = 6` varies continuously).
//! - **Sampling.** Run `i` of `--samples N` draws its values, in `--vary`
//!   order, from ChaCha8 seeded with `--seed S` on stream `i`: the draw of a
//!   run depends only on `(S, i)`, never on the thread or the shard that runs it.
//! - **Noise seeds.** Run `i` uses the scenario seed (sensor noise, noise
//!   inputs) `noise_seed(S, i mod M)` with `M = --seeds` (default `N`: every
//!   run its own seed); `--seeds 20` gives 20 noise realisations, cycled, each
//!   meeting a different perturbation.
//! - **Shards.** `--shard K/N` runs the indices `i` with `i mod N = K - 1`; the
//!   shards' CSV files carry the same header line (plus `shard=K/N`) and
//!   `sweep merge` joins them, checks that every index `0..samples` is present
//!   exactly once (naming the missing or duplicated ones), and writes the CSV
//!   and summary an unsharded sweep writes, byte for byte.
//! - **Failures.** A run that fails (a perturbation that makes the plant
//!   invalid, a fit that does not converge, even a panic) is a row with its
//!   `error` and no metrics; it does not stop the sweep.
//!
//! # CSV
//!
//! A first comment line `# flexsense sweep scenario=<name> samples=N seed=S
//! seeds=M vary=<spec>;<spec>...` (read it with e.g. pandas'
//! `read_csv(f, comment="#")`), then a header: `index`, `noise_seed`, each
//! varied field (its TOML path), `pass` (every `[expect]` bound held; empty
//! without bounds or on error), `error`, then one column per metric, named like
//! an `[expect]` bound: `<parameter>.<method>.rel_error` for identified
//! parameters, `<signal>.<method>.{rmse,nrmse,max_error}` for estimated
//! signals, sorted by method, then quantity, then metric. Rows in index order;
//! numbers in Rust's shortest round-trip form; a metric a run did not produce
//! is empty.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::scenario;
use crate::simulated;
use crate::table::{Align, Table};

/// One segment of a TOML path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// The range of a varied field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// Uniform in `[lo, hi]`.
    Absolute(f64, f64),
    /// The file's value times `1 + u`, `u` uniform in `[lo, hi]` (fractions: -0.3 for -30 %).
    Relative(f64, f64),
}

/// A `--vary FIELD=RANGE` argument.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// The TOML path as written.
    pub field: String,
    path: Vec<Segment>,
    /// The range.
    pub range: Range,
    spec: String,
    /// Whether the scenario reads the field as a whole number (found by [`run`]'s probe:
    /// its draws are then rounded) or a float; `None` before the probe: as the file's
    /// literal (a float for a field it leaves out).
    whole: Option<bool>,
}

impl Vary {
    /// Parse `FIELD=LO..HI` or `FIELD=-30%..+30%`.
    pub fn parse(spec: &str) -> Result<Self> {
        let (field, range) = spec
            .split_once('=')
            .ok_or_else(|| anyhow!("--vary {spec:?}: expected FIELD=LO..HI or FIELD=-30%..+30%"))?;
        let field = field.trim();
        let path = parse_path(field).with_context(|| format!("--vary {spec:?}"))?;
        let (lo, hi) = range
            .split_once("..")
            .ok_or_else(|| anyhow!("--vary {spec:?}: the range must read LO..HI"))?;
        let (lo, hi) = (lo.trim(), hi.trim());
        fn pct(s: &str) -> Option<&str> {
            s.strip_suffix('%')
        }
        let num = |s: &str| -> Result<f64> {
            let v: f64 = s
                .trim_start_matches('+')
                .parse()
                .map_err(|_| anyhow!("--vary {spec:?}: {s:?} is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                bail!("--vary {spec:?}: {s:?} is not finite")
            }
        };
        let range = match (pct(lo), pct(hi)) {
            (Some(a), Some(b)) => Range::Relative(num(a)? / 100.0, num(b)? / 100.0),
            (None, None) => Range::Absolute(num(lo)?, num(hi)?),
            _ => bail!("--vary {spec:?}: both ends relative (%) or both absolute"),
        };
        let (a, b) = match range {
            Range::Absolute(a, b) | Range::Relative(a, b) => (a, b),
        };
        if a > b {
            bail!("--vary {spec:?}: LO must be <= HI");
        }
        if !(b - a).is_finite() {
            bail!("--vary {spec:?}: HI - LO overflows (past 1.8e308): give a narrower range");
        }
        Ok(Self {
            field: field.to_owned(),
            path,
            range,
            spec: format!("{field}={lo}..{hi}"),
            whole: None,
        })
    }
}

fn parse_path(field: &str) -> Result<Vec<Segment>> {
    let mut out = Vec::new();
    for part in field.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(p) => (&part[..p], &part[p..]),
            None => (part, ""),
        };
        if key.is_empty() {
            bail!("empty key in the field path {field:?}");
        }
        out.push(Segment::Key(key.to_owned()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| anyhow!("bad index in the field path {field:?}"))?;
            let i: usize = rest[1..close].parse().map_err(|_| {
                anyhow!(
                    "bad index {:?} in the field path {field:?}",
                    &rest[1..close]
                )
            })?;
            out.push(Segment::Index(i));
            rest = &rest[close + 1..];
        }
    }
    Ok(out)
}

/// Draw and set one field in a TOML document (`u` in `[0, 1)` across the range); returns
/// the value set (the first, for a list). `plant.*` fields reach the simulator only and
/// `model.*` fields the estimators only: the two are separate sections of the scenario.
pub fn apply(doc: &mut toml::Table, vary: &Vary, u: f64) -> Result<f64> {
    let mut root = toml::Value::Table(std::mem::take(doc));
    let r = apply_value(&mut root, vary, u);
    if let toml::Value::Table(t) = root {
        *doc = t;
    }
    r
}

fn apply_value(root: &mut toml::Value, vary: &Vary, u: f64) -> Result<f64> {
    let field = &vary.field;
    let (last, parents) = vary.path.split_last().expect("a path has a segment");
    // Walk to the parent, creating tables for an absolute range.
    let create = matches!(vary.range, Range::Absolute(..));
    let mut node = root;
    for seg in parents {
        node = match seg {
            Segment::Key(k) => {
                let t = node
                    .as_table_mut()
                    .ok_or_else(|| anyhow!("{field}: {k:?} is not inside a table"))?;
                if create && !t.contains_key(k.as_str()) {
                    t.insert(k.clone(), toml::Value::Table(toml::Table::new()));
                }
                t.get_mut(k.as_str())
                    .ok_or_else(|| anyhow!("{field}: the scenario has no {k:?} there"))?
            }
            Segment::Index(i) => node
                .as_array_mut()
                .and_then(|a| a.get_mut(*i))
                .ok_or_else(|| anyhow!("{field}: no element [{i}]"))?,
        };
    }
    match last {
        Segment::Key(k) => {
            let t = node
                .as_table_mut()
                .ok_or_else(|| anyhow!("{field}: the parent of {k:?} is not a table"))?;
            let existing = t.get_mut(k.as_str());
            let mut inserted = None;
            let v = set_leaf(existing, vary, u, |v| inserted = Some(v))?;
            if let Some(v) = inserted {
                t.insert(k.clone(), v);
            }
            Ok(v)
        }
        Segment::Index(i) => {
            let a = node
                .as_array_mut()
                .ok_or_else(|| anyhow!("{field}: not a list"))?;
            let len = a.len();
            let slot = a
                .get_mut(*i)
                .ok_or_else(|| anyhow!("{field}: index {i} out of range (the list has {len})"))?;
            set_leaf(Some(slot), vary, u, |_| {})
        }
    }
}

/// Set a number (or every number of a list) from the draw `u` in `[0, 1)`.
fn set_leaf(
    slot: Option<&mut toml::Value>,
    vary: &Vary,
    u: f64,
    insert: impl FnOnce(toml::Value),
) -> Result<f64> {
    let field = &vary.field;
    let draw = |base: f64| {
        let x = match vary.range {
            Range::Absolute(lo, hi) => lo + u * (hi - lo),
            Range::Relative(lo, hi) => base * (1.0 + lo + u * (hi - lo)),
        };
        if x.is_finite() {
            Ok(x)
        } else {
            Err(anyhow!(
                "{field}: the draw from {base:e} is {x} (the range overflows a float)"
            ))
        }
    };
    let number = |v: &toml::Value| -> Option<(f64, bool)> {
        match v {
            toml::Value::Float(x) => Some((*x, false)),
            toml::Value::Integer(i) => Some((*i as f64, true)),
            _ => None,
        }
    };
    let make = |x: f64, integer: bool| -> Result<toml::Value> {
        if !integer {
            Ok(toml::Value::Float(x))
        } else if x.round().abs() < i64::MAX as f64 {
            Ok(toml::Value::Integer(x.round() as i64))
        } else {
            bail!("{field}: the draw {x:e} is past the largest whole number a scenario holds")
        }
    };
    match slot {
        None => match vary.range {
            Range::Absolute(..) => {
                let v = make(draw(0.0)?, vary.whole.unwrap_or(false))?;
                let x = number(&v).expect("just made").0;
                insert(v);
                Ok(x)
            }
            Range::Relative(..) => bail!(
                "{field}: not in the scenario file, so a relative range has nothing to scale (give LO..HI)"
            ),
        },
        Some(toml::Value::Array(items)) => {
            let mut first = None;
            for (i, item) in items.iter_mut().enumerate() {
                let (base, integer) =
                    number(item).ok_or_else(|| anyhow!("{field}[{i}]: not a number"))?;
                let x = draw(base)?;
                *item = make(x, vary.whole.unwrap_or(integer))?;
                first.get_or_insert(number(item).expect("just set").0);
            }
            first.ok_or_else(|| anyhow!("{field}: an empty list"))
        }
        Some(v) => {
            let (base, integer) = number(v).ok_or_else(|| anyhow!("{field}: not a number"))?;
            *v = make(draw(base)?, vary.whole.unwrap_or(integer))?;
            Ok(number(v).expect("just set").0)
        }
    }
}

/// The scenario seed of noise realisation `j` of a sweep seeded with `seed`.
pub fn noise_seed(seed: u64, j: u64) -> u64 {
    // splitmix64 of (seed, j): distinct, well-mixed seeds for consecutive j.
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(j.wrapping_add(1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) >> 1 // below 2^63: fits the scenario's TOML integer seed
}

/// A sweep's definition.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Varied fields.
    pub vary: Vec<Vary>,
    /// Number of runs.
    pub samples: u64,
    /// Sweep seed.
    pub seed: u64,
    /// Number of distinct noise seeds (`None` = one per run).
    pub seeds: Option<u64>,
    /// `(K, N)`: run only the indices `i mod N = K - 1`.
    pub shard: Option<(u64, u64)>,
}

/// Parse `K/N` (1 <= K <= N).
pub fn parse_shard(s: &str) -> Result<(u64, u64)> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| anyhow!("--shard {s:?}: expected K/N, e.g. 3/8"))?;
    let k: u64 = k
        .trim()
        .parse()
        .map_err(|_| anyhow!("--shard {s:?}: K is not a number"))?;
    let n: u64 = n
        .trim()
        .parse()
        .map_err(|_| anyhow!("--shard {s:?}: N is not a number"))?;
    if n == 0 || k == 0 || k > n {
        bail!("--shard {s:?}: need 1 <= K <= N");
    }
    Ok((k, n))
}

/// One run's row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Run index.
    pub index: u64,
    /// The scenario seed used.
    pub noise_seed: u64,
    /// The varied values, in `--vary` order (as formatted in the CSV; empty on a draw error).
    pub values: Vec<String>,
    /// `pass` cell.
    pub pass: String,
    /// `error` cell.
    pub error: String,
    /// Metric column -> value cell.
    pub metrics: BTreeMap<Column, String>,
}

/// A metric column: quantity, method, metric.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Column {
    /// Method (sort key first: grouped by method).
    pub method: String,
    /// Quantity or parameter.
    pub quantity: String,
    /// Metric order index (`rel_error`, `rmse`, `nrmse`, `max_error`, `baseline_nrmse`, `skill`).
    pub metric: u8,
}

const METRICS: [&str; 6] = [
    "rel_error",
    "rmse",
    "nrmse",
    "max_error",
    "baseline_nrmse",
    "skill",
];

impl Column {
    fn new(quantity: &str, method: &str, metric: &str) -> Self {
        Self {
            method: method.to_owned(),
            quantity: quantity.to_owned(),
            metric: METRICS
                .iter()
                .position(|m| *m == metric)
                .expect("known metric") as u8,
        }
    }
    /// `quantity.method.metric`.
    pub fn key(&self) -> String {
        format!(
            "{}.{}.{}",
            self.quantity, self.method, METRICS[self.metric as usize]
        )
    }
    fn parse(key: &str) -> Result<Self> {
        let mut parts: Vec<&str> = key.split('.').collect();
        if parts.len() < 3 {
            bail!("column {key:?} is not <quantity>.<method>.<metric>");
        }
        let metric = parts.pop().expect("len >= 3");
        let method = parts.pop().expect("len >= 2");
        if !METRICS.contains(&metric) {
            bail!("column {key:?}: unknown metric {metric:?}");
        }
        Ok(Self::new(&parts.join("."), method, metric))
    }
}

/// A sweep's result (or a merge of shards).
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The header comment without `# ` and without the shard.
    pub header: String,
    /// The varied fields.
    pub fields: Vec<String>,
    /// Rows, in index order.
    pub rows: Vec<Row>,
    /// The shard, if any.
    pub shard: Option<(u64, u64)>,
}

fn header_line(name: &str, spec: &SweepSpec) -> String {
    format!(
        "flexsense sweep scenario={name} samples={} seed={} seeds={} vary={}",
        spec.samples,
        spec.seed,
        spec.seeds.unwrap_or(spec.samples),
        spec.vary
            .iter()
            .map(|v| v.spec.as_str())
            .collect::<Vec<_>>()
            .join(";")
    )
}

fn num(x: f64) -> String {
    format!("{x:e}")
}

/// Run the sweep (the selected shard), in parallel on rayon's pool; `tick` is called after each run.
pub fn run(spec: &SweepSpec, tick: &(dyn Fn() + Sync)) -> Result<Sweep> {
    if spec.samples == 0 {
        bail!("--samples must be >= 1");
    }
    if spec.seeds == Some(0) {
        bail!("--seeds must be >= 1");
    }
    for (i, v) in spec.vary.iter().enumerate() {
        // The same field, or one inside the other (`a.b` and `a.b[1]`: the second
        // would override the first's draw unseen).
        if let Some(w) = spec.vary[..i].iter().find(|w| {
            let n = w.path.len().min(v.path.len());
            w.path[..n] == v.path[..n]
        }) {
            bail!(
                "--vary {}: {} (one range per field, and no field inside another)",
                v.field,
                if w.field == v.field {
                    "given twice".to_owned()
                } else {
                    format!("overlaps --vary {}", w.field)
                }
            );
        }
        if v.field == "scenario.seed" {
            bail!(
                "--vary scenario.seed: each run's seed is the sweep's (run i takes seed i mod M of M = --seeds, derived from --seed): give --seeds and --seed instead"
            );
        }
    }
    let base = scenario::load(&spec.scenario)?;
    // Validate the unperturbed scenario up front: its errors are the user's, not a run's.
    scenario::convert::plan(&base, None)?;
    let doc: toml::Table = base
        .text
        .parse()
        .with_context(|| format!("{}: not a TOML table", spec.scenario.display()))?;
    // Each field is drawn in the type the scenario reads, whatever the file's literal
    // (`duration_s = 6` is a float, `pole_pairs` a whole number; a field the file leaves
    // out has no literal): a float if the scenario reads one there, else a whole number
    // if it reads that, else as the literal (the check below then refuses the field).
    let mut vary = spec.vary.clone();
    for v in vary.iter_mut() {
        let reads = |v: &Vary| -> Result<bool> {
            let mut probe = doc.clone();
            apply(&mut probe, v, 0.5)?;
            let text = toml::to_string(&probe).context("writing the varied scenario")?;
            Ok(scenario::parse(&spec.scenario, text.into_bytes()).is_ok())
        };
        v.whole = [false, true].into_iter().find_map(|whole| {
            let probe = Vary {
                whole: Some(whole),
                ..v.clone()
            };
            reads(&probe).ok()?.then_some(whole)
        });
    }
    let spec = &SweepSpec {
        vary,
        ..spec.clone()
    };
    // Check every path against the file once (a typo would otherwise fail every run).
    {
        let mut probe = doc.clone();
        for v in &spec.vary {
            apply(&mut probe, v, 0.5)?;
        }
        // The scenario at the middle of every range must read: a misspelled field (which
        // an absolute range would add as a new key) is refused here, with the valid
        // fields, instead of failing every run.
        let text = toml::to_string(&probe).context("writing the varied scenario")?;
        let fields: Vec<&str> = spec.vary.iter().map(|v| v.field.as_str()).collect();
        // Only the file's shape is checked here: a value out of range is a run's error
        // row, as the sweep means to find them.
        let varied = scenario::parse(&spec.scenario, text.into_bytes())
            .map(drop)
            .map_err(anyhow::Error::from);
        if let Err(e) = varied {
            let why = fields_not_lines(&e);
            bail!(
                "--vary {}: the scenario with the varied values is refused: {why}",
                fields.join(", ")
            );
        }
    }
    let indices: Vec<u64> = (0..spec.samples)
        .filter(|i| spec.shard.is_none_or(|(k, n)| i % n == k - 1))
        .collect();
    let seeds = spec.seeds.unwrap_or(spec.samples);
    let rows: Vec<Row> = indices
        .par_iter()
        .map(|&index| {
            let row = one_run(
                spec,
                &base.path,
                &doc,
                index,
                noise_seed(spec.seed, index % seeds),
            );
            tick();
            row
        })
        .collect();
    Ok(Sweep {
        header: header_line(&base.file.scenario.name, spec),
        fields: spec.vary.iter().map(|v| v.field.clone()).collect(),
        rows,
        shard: spec.shard,
    })
}

/// A varied scenario's error, by field and without a line: the lines are those of the
/// rewritten text, not of the user's file.
fn fields_not_lines(e: &anyhow::Error) -> String {
    let one = |x: &scenario::ScenarioError| {
        let field = x
            .field
            .as_deref()
            .map_or(String::new(), |f| format!("{f}: "));
        let hint = x
            .hint
            .as_deref()
            .map_or(String::new(), |h| format!(" ({h})"));
        format!("{field}{}{hint}", x.message)
    };
    if let Some(all) = e.downcast_ref::<scenario::ScenarioErrors>() {
        all.0.iter().map(one).collect::<Vec<_>>().join("; ")
    } else if let Some(x) = e.downcast_ref::<scenario::ScenarioError>() {
        one(x)
    } else {
        format!("{e:#}")
    }
}

fn one_run(spec: &SweepSpec, path: &Path, doc: &toml::Table, index: u64, seed: u64) -> Row {
    let mut row = Row {
        index,
        noise_seed: seed,
        values: vec![String::new(); spec.vary.len()],
        pass: String::new(),
        error: String::new(),
        metrics: BTreeMap::new(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    rng.set_stream(index);
    let mut doc = doc.clone();
    for (i, v) in spec.vary.iter().enumerate() {
        let u: f64 = rng.random();
        match apply(&mut doc, v, u) {
            Ok(x) => row.values[i] = num(x),
            Err(e) => {
                row.error = format!("{e:#}");
                return row;
            }
        }
    }
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_> {
        let text = toml::to_string(&doc).context("re-serializing the scenario")?;
        let s = scenario::parse(path, text.into_bytes())?;
        let plan = scenario::convert::plan(&s, Some(seed))?;
        let outcome = simulated::execute_bounded(&plan, &mut |_, _| {})?;
        Ok((outcome.parameters, outcome.signals, outcome.expectations))
    }));
    match result {
        Ok(Ok((params, signals, expect))) => {
            // A metric that is not finite is no number to summarise: the run failed
            // there, and the row names it in its error.
            let mut not_finite = Vec::new();
            let mut put = |c: Column, v: f64| {
                if v.is_finite() {
                    row.metrics.insert(c, num(v));
                } else {
                    not_finite.push(format!("{} = {v}", c.key()));
                }
            };
            for p in &params {
                if let Some(e) = p.rel_error {
                    put(Column::new(&p.name, &p.method, "rel_error"), e);
                }
            }
            for s in &signals {
                for (m, v) in [
                    ("rmse", Some(s.rmse)),
                    ("nrmse", s.nrmse),
                    ("max_error", Some(s.max_error)),
                    ("baseline_nrmse", s.baseline_nrmse),
                    ("skill", s.skill),
                ] {
                    // A zero truth has no NRMSE or skill: the cell stays empty ("n/a").
                    if let Some(v) = v {
                        put(Column::new(&s.name, &s.method, m), v);
                    }
                }
            }
            if !not_finite.is_empty() {
                // A failed run, like any other: its error, no metrics and no `pass`.
                row.error = format!("metrics not finite: {}", not_finite.join(", "));
                row.metrics.clear();
            } else if !expect.is_empty() {
                row.pass = expect.iter().all(|e| e.pass).to_string();
            }
        }
        Ok(Err(e)) => row.error = fields_not_lines(&e),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "unknown panic".into());
            row.error = format!("panic: {msg}");
        }
    }
    row
}

impl Sweep {
    /// The metric columns: the union over the rows, sorted.
    pub fn columns(&self) -> Vec<Column> {
        let set: BTreeSet<&Column> = self.rows.iter().flat_map(|r| r.metrics.keys()).collect();
        set.into_iter().cloned().collect()
    }

    /// The CSV text (module docs).
    pub fn to_csv(&self) -> Result<String> {
        let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
        let columns = self.columns();
        let mut head = vec!["index".to_owned(), "noise_seed".to_owned()];
        head.extend(self.fields.iter().cloned());
        head.extend(["pass".to_owned(), "error".to_owned()]);
        head.extend(columns.iter().map(Column::key));
        w.write_record(&head)?;
        for r in &self.rows {
            let mut rec = vec![r.index.to_string(), r.noise_seed.to_string()];
            rec.extend(r.values.iter().cloned());
            rec.extend([r.pass.clone(), r.error.clone()]);
            rec.extend(
                columns
                    .iter()
                    .map(|c| r.metrics.get(c).cloned().unwrap_or_default()),
            );
            w.write_record(&rec)?;
        }
        let body = String::from_utf8(w.into_inner().map_err(|e| anyhow!("{e}"))?)?;
        let shard = self
            .shard
            .map_or(String::new(), |(k, n)| format!(" shard={k}/{n}"));
        Ok(format!("# {}{shard}\n{body}", self.header))
    }

    /// Read a CSV written by [`Sweep::to_csv`].
    pub fn from_csv(path: &Path) -> Result<Self> {
        crate::limits::check_input_file(path).map_err(anyhow::Error::msg)?;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let ctx = || format!("{}", path.display());
        // A shard opened and saved in a spreadsheet may have gained a byte-order mark.
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
        let (first, rest) = text
            .split_once('\n')
            .ok_or_else(|| anyhow!("{}: empty file", ctx()))?;
        let meta = first
            .trim_end_matches('\r')
            .strip_prefix("# ")
            .filter(|m| m.starts_with("flexsense sweep "))
            .ok_or_else(|| anyhow!("{}: not a flexsense sweep CSV (no header comment)", ctx()))?;
        let (header, shard) = match meta.rsplit_once(" shard=") {
            Some((h, s)) => (h.to_owned(), Some(parse_shard(s).with_context(ctx)?)),
            None => (meta.to_owned(), None),
        };
        let mut rd = csv::ReaderBuilder::new().from_reader(rest.as_bytes());
        let head: Vec<String> = rd
            .headers()
            .with_context(ctx)?
            .iter()
            .map(str::to_owned)
            .collect();
        let pass_at = head
            .iter()
            .position(|h| h == "pass")
            .filter(|&p| p >= 2 && head.get(p + 1).is_some_and(|e| e == "error"))
            .ok_or_else(|| anyhow!("{}: header lacks pass,error", ctx()))?;
        let fields = head[2..pass_at].to_vec();
        let columns: Vec<Column> = head[pass_at + 2..]
            .iter()
            .map(|k| Column::parse(k))
            .collect::<Result<_>>()
            .with_context(ctx)?;
        let mut rows = Vec::new();
        for rec in rd.records() {
            let rec = rec.with_context(ctx)?;
            let line = rec.position().map_or(0, |p| p.line() + 1);
            // Every varied value and metric is a finite number (or empty: not
            // applicable), and `pass` is empty, `true` or `false`, as a sweep writes them.
            for (i, v) in rec.iter().enumerate() {
                let numeric = (2..pass_at).contains(&i) || i >= pass_at + 2;
                let bad = if numeric {
                    !v.is_empty() && !v.parse::<f64>().is_ok_and(f64::is_finite)
                } else {
                    i == pass_at && !matches!(v, "" | "true" | "false")
                };
                if bad {
                    bail!(
                        "{}:{line}: column `{}`: {:?} is not {}",
                        ctx(),
                        head.get(i).map_or("?", String::as_str),
                        v.chars().take(40).collect::<String>(),
                        if numeric {
                            "a finite number"
                        } else {
                            "empty, true or false"
                        }
                    );
                }
            }
            let cell = |i: usize| rec.get(i).unwrap_or("").to_owned();
            let parse_u = |i: usize, what: &str| -> Result<u64> {
                rec.get(i)
                    .and_then(|s| s.parse().ok())
                    .ok_or_else(|| anyhow!("{}: bad {what} {:?}", ctx(), rec.get(i)))
            };
            let mut metrics = BTreeMap::new();
            for (j, c) in columns.iter().enumerate() {
                let v = cell(pass_at + 2 + j);
                if !v.is_empty() {
                    metrics.insert(c.clone(), v);
                }
            }
            rows.push(Row {
                index: parse_u(0, "index")?,
                noise_seed: parse_u(1, "noise_seed")?,
                values: (2..pass_at).map(cell).collect(),
                pass: cell(pass_at),
                error: cell(pass_at + 1),
                metrics,
            });
        }
        Ok(Self {
            header,
            fields,
            rows,
            shard,
        })
    }

    /// `samples=N` from the header.
    fn samples(&self) -> Result<u64> {
        self.header
            .split(' ')
            .find_map(|w| w.strip_prefix("samples="))
            .and_then(|s| s.parse().ok())
            .filter(|&n| (1..=crate::limits::MAX_SWEEP_RUNS).contains(&n))
            .ok_or_else(|| {
                anyhow!(
                    "the sweep header has no samples=N with N in 1..={}",
                    crate::limits::MAX_SWEEP_RUNS
                )
            })
    }

    /// An error when every run failed (the CSV and summary are written first): a
    /// sweep with no result is not a success.
    pub fn refuse_all_failed(&self) -> Result<()> {
        match self.rows.iter().find(|r| r.error.is_empty()) {
            None if !self.rows.is_empty() => bail!(
                "every one of the {} runs failed; the first (run {}): {}",
                self.rows.len(),
                self.rows[0].index,
                self.rows[0].error
            ),
            _ => Ok(()),
        }
    }

    /// The percentile summary (p5, p50, p95, max per metric column, grouped by method).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let failed = self.rows.iter().filter(|r| !r.error.is_empty()).count();
        let bounded: Vec<&Row> = self.rows.iter().filter(|r| !r.pass.is_empty()).collect();
        let _ = writeln!(s, "{}", self.header);
        let _ = write!(s, "{} runs, {} failed", self.rows.len(), failed);
        if !bounded.is_empty() {
            let pass = bounded.iter().filter(|r| r.pass == "true").count();
            let _ = write!(s, ", [expect] bounds held in {pass} of {}", bounded.len());
        }
        let _ = writeln!(s);
        for (i, f) in self.fields.iter().enumerate() {
            let v: Vec<f64> = self
                .rows
                .iter()
                .filter_map(|r| r.values.get(i).and_then(|x| x.parse().ok()))
                .collect();
            if let (Some(lo), Some(hi)) = (
                v.iter().copied().reduce(f64::min),
                v.iter().copied().reduce(f64::max),
            ) {
                let _ = writeln!(s, "varied {f}: {lo:.6e} .. {hi:.6e}");
            }
        }
        let mut t = Table::new([
            ("method", Align::Left),
            ("quantity", Align::Left),
            ("metric", Align::Left),
            ("runs", Align::Right),
            ("p5", Align::Right),
            ("p50", Align::Right),
            ("p95", Align::Right),
            ("max", Align::Right),
        ]);
        let mut last_method = String::new();
        for c in self.columns() {
            let mut v: Vec<f64> = self
                .rows
                .iter()
                .filter_map(|r| r.metrics.get(&c).and_then(|x| x.parse().ok()))
                .filter(|x: &f64| !x.is_nan())
                .collect();
            v.sort_by(f64::total_cmp);
            let pct = |p: f64| percentile(&v, p);
            let fmt = |x: f64| {
                // The relative error and both NRMSEs are ratios: in percent.
                if matches!(c.metric, 0 | 2 | 4) {
                    format!("{:.3}%", 100.0 * x)
                } else {
                    format!("{x:.3e}")
                }
            };
            let method = if c.method == last_method {
                String::new()
            } else {
                c.method.clone()
            };
            last_method.clone_from(&c.method);
            t.row([
                method,
                c.quantity.clone(),
                METRICS[c.metric as usize].to_owned(),
                v.len().to_string(),
                fmt(pct(0.05)),
                fmt(pct(0.5)),
                fmt(pct(0.95)),
                fmt(v.last().copied().unwrap_or(f64::NAN)),
            ]);
        }
        s.push('\n');
        s.push_str(&t.to_text());
        let errors: BTreeMap<&str, usize> =
            self.rows
                .iter()
                .filter(|r| !r.error.is_empty())
                .fold(BTreeMap::new(), |mut m, r| {
                    *m.entry(r.error.as_str()).or_default() += 1;
                    m
                });
        if !errors.is_empty() {
            let _ = writeln!(s, "\nerrors:");
            for (e, n) in errors {
                let _ = writeln!(s, "  {n} x {e}");
            }
        }
        s
    }
}

/// Linear-interpolation percentile of sorted data (NaN when empty).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let x = p * (n - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            if i + 1 >= n {
                sorted[n - 1]
            } else {
                sorted[i] + f * (sorted[i + 1] - sorted[i])
            }
        }
    }
}

/// Join shard CSVs into the unsharded sweep: same header, every index exactly once.
/// Errors name the files.
pub fn merge(files: &[PathBuf]) -> Result<Sweep> {
    // One message, not a context: `to_string` shows the files and the reason together.
    merge_files(files).map_err(|e| anyhow!("sweep merge of {}: {e:#}", names(files)))
}

fn merge_files(files: &[PathBuf]) -> Result<Sweep> {
    if files.is_empty() {
        bail!("sweep merge: no files");
    }
    let parts: Vec<Sweep> = files
        .iter()
        .map(|f| Sweep::from_csv(f))
        .collect::<Result<_>>()?;
    let first = &parts[0];
    for (p, f) in parts.iter().zip(files).skip(1) {
        if p.header != first.header || p.fields != first.fields {
            bail!(
                "{} is from another sweep:\n  {}\nvs {}:\n  {}",
                f.display(),
                p.header,
                files[0].display(),
                first.header
            );
        }
    }
    let samples = first.samples()?;
    let (header, fields) = (first.header.clone(), first.fields.clone());
    let mut rows: Vec<Row> = parts.into_iter().flat_map(|p| p.rows).collect();
    rows.sort_by_key(|r| r.index);
    let mut count = vec![0usize; samples as usize];
    for r in &rows {
        match count.get_mut(r.index as usize) {
            Some(c) => *c += 1,
            None => bail!("run index {} is outside 0..{samples}", r.index),
        }
    }
    let list = |pred: &dyn Fn(usize) -> bool| -> Vec<usize> {
        (0..count.len()).filter(|&i| pred(count[i])).collect()
    };
    let dup = list(&|c| c > 1);
    if !dup.is_empty() {
        bail!("runs present more than once: {}", ranges(&dup));
    }
    let missing = list(&|c| c == 0);
    if !missing.is_empty() {
        bail!(
            "{} of {samples} runs missing (a shard not given or not finished): {}",
            missing.len(),
            ranges(&missing)
        );
    }
    Ok(Sweep {
        header,
        fields,
        rows,
        shard: None,
    })
}

/// `0-3, 7, 9-12`.
fn ranges(v: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            v[i].to_string()
        } else {
            format!("{}-{}", v[i], v[j])
        });
        i = j + 1;
    }
    if out.len() > 30 {
        format!(
            "{}, ... ({} more ranges)",
            out[..30].join(", "),
            out.len() - 30
        )
    } else {
        out.join(", ")
    }
}

/// The files of a merge, for messages.
fn names(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The default CSV of a sweep of `scenario`: `out/<stem>_sweep.csv`, with `_K_of_N` for
/// shard K of N.
pub fn default_out(scenario: &Path, shard: Option<(u64, u64)>) -> PathBuf {
    let stem = scenario
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let shard = shard.map_or(String::new(), |(k, n)| format!("_{k}_of_{n}"));
    PathBuf::from("out").join(format!("{stem}_sweep{shard}.csv"))
}

/// The number of runs of `spec` (those of its shard).
pub fn runs_of(spec: &SweepSpec) -> u64 {
    match spec.shard {
        None => spec.samples,
        Some((k, n)) => (0..spec.samples).filter(|i| i % n == k - 1).count() as u64,
    }
}

/// Write `text` to `path`, creating its directory.
pub fn write_file(path: &Path, text: &str) -> Result<()> {
    crate::files::write(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_specs_parse() {
        let v = Vary::parse("plant.chain.inertias_kgm2[2]=-30%..+30%").unwrap();
        assert_eq!(v.range, Range::Relative(-0.3, 0.3));
        assert_eq!(
            v.path,
            vec![
                Segment::Key("plant".into()),
                Segment::Key("chain".into()),
                Segment::Key("inertias_kgm2".into()),
                Segment::Index(2)
            ]
        );
        assert_eq!(
            Vary::parse("a.b=1..2e-3").unwrap_err().to_string(),
            "--vary \"a.b=1..2e-3\": LO must be <= HI"
        );
        assert!(Vary::parse("a.b=1%..2").is_err());
        assert!(Vary::parse("a.b").is_err());
    }

    #[test]
    fn apply_scales_numbers_lists_and_creates_absent_fields() {
        let mut doc: toml::Table = "[p]\nk = 2.0\nl = [1.0, 2.0]\nn = 10\n".parse().unwrap();
        let set = |doc: &mut toml::Table, s: &str, u: f64| apply(doc, &Vary::parse(s).unwrap(), u);
        assert_eq!(set(&mut doc, "p.k=-50%..+50%", 1.0).unwrap(), 3.0);
        assert_eq!(set(&mut doc, "p.l=-50%..50%", 0.0).unwrap(), 0.5);
        assert_eq!(doc["p"]["l"].as_array().unwrap()[1].as_float(), Some(1.0));
        assert_eq!(set(&mut doc, "p.l[1]=5..7", 0.5).unwrap(), 6.0);
        assert_eq!(set(&mut doc, "p.n=0..3", 0.5).unwrap(), 2.0);
        assert_eq!(doc["p"]["n"].as_integer(), Some(2));
        assert_eq!(set(&mut doc, "q.r.s=1..1", 0.3).unwrap(), 1.0);
        assert!(set(&mut doc, "p.absent=-1%..1%", 0.3).is_err());
        assert!(set(&mut doc, "p.l[5]=0..1", 0.3).is_err());
        // A range whose width, or a draw, overflows a float is refused, not written as inf.
        let wide = Vary::parse("p.k=-1e308..1e308").unwrap_err().to_string();
        assert!(wide.contains("HI - LO overflows"), "{wide}");
        let mut big: toml::Table = "[p]\nk = 1e308\nn = 9000000000000000000\n".parse().unwrap();
        let e = set(&mut big, "p.k=+80%..+99%", 0.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.k: the draw from 1e308 is inf"), "{e}");
        let e = set(&mut big, "p.n=+50%..+90%", 0.5)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.n: the draw") && e.contains("largest whole number"),
            "{e}"
        );
    }

    /// A shard saved by a spreadsheet (a byte-order mark, CRLF line ends) reads as the
    /// file flexsense wrote.
    #[test]
    fn a_shard_with_a_byte_order_mark_and_crlf_reads_alike() {
        let dir = tempfile::tempdir().unwrap();
        let original =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_shard.csv");
        let text = std::fs::read_to_string(&original).unwrap();
        let want = Sweep::from_csv(&original).unwrap();
        for (name, variant) in [
            ("bom.csv", format!("\u{feff}{text}")),
            (
                "crlf.csv",
                format!("\u{feff}{}", text.replace('\n', "\r\n")),
            ),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, variant).unwrap();
            let got = Sweep::from_csv(&p).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert_eq!(got, want, "{name}");
        }
    }

    #[test]
    fn shard_and_ranges_format() {
        assert_eq!(parse_shard("2/4").unwrap(), (2, 4));
        assert!(parse_shard("5/4").is_err());
        assert!(parse_shard("0/4").is_err());
        assert_eq!(ranges(&[0, 1, 2, 5, 7, 8]), "0-2, 5, 7-8");
        assert_eq!(percentile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(percentile(&[1.0, 2.0], 0.25), 1.25);
    }
}
