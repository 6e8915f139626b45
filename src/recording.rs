//! The Rerun sink: one run ([`RunData`]) as a Rerun recording with a default
//! blueprint.
//!
//! Layout of the recording (one timeline, `sim_time`, duration seconds):
//!
//! * `signals/<quantity with '.' → '/'>/<source label>`: [`rerun::Scalars`]
//!   sent as one column per series ([`rerun::RecordingStream::send_columns`]),
//!   plus a static [`rerun::SeriesLines`] (name, colour, width). Truth and all
//!   estimates of a quantity share the parent, so one time-series view with
//!   origin `signals/mass2/angle` overlays them. See [`series_entity`]. A method's
//!   `<quantity>.std` channel (the Kalman filter's σ of τ̂_ext) is drawn as
//!   `<label>_plus_2sigma` and `<label>_minus_2sigma` beside its estimate.
//! * `errors/<quantity>/<label>`: estimate − truth of every judged quantity
//!   ([`crate::metrics::is_judged`]) that has a truth. See [`error_entity`].
//! * `world/`: the 3D chain along +X. `world/motor` and `world/mass<i>` are
//!   solid disks ([`rerun::Cylinders3D`], radius ∝ J^¼, the size of a steel
//!   disk of constant thickness) with a box marker on the rim, rotated about
//!   +X by the true angle ([`rerun::Transform3D`] columns). Translucent ghosts
//!   at the estimated angles sit under `world/ghosts/<source>/mass<i>` (and
//!   `world/ghosts/measured/motor` for the measured motor angle). The external
//!   torque is drawn at `world/external_torque/<source>` as a tangential
//!   arrow above the last disk, one arrow per pose, length ∝ torque (the
//!   arrow points where a positive torque pushes the rim).
//! * `world/rapier/`: with the rapier engine, its own scene (its axis turned onto +X,
//!   scaled ×4, beside the chain): `motor`, `mass<i>`, `lever` posed at the display
//!   rate (translation and quaternion columns), the fixed `obstacle`, and `contacts`,
//!   the solved contact points ([`rerun::Points3D`], one batch per pose).
//! * `reports/<title slug>`: each [`TextReport`] as a static markdown
//!   [`rerun::TextDocument`], the scorecard ([`crate::report::scorecard`]) first.
//!
//! Nothing is recorded at the full control rate by default ([`RecordOptions`]): the
//! 3D view and the absolute angles at 100 Hz, every other series at 500 Hz as block
//! means, at most 100 000 points a series. A viewer sink streams the main run while
//! it computes ([`Recorder`]). The default layout is [`blueprint`].
//!
//! A file sink writes its footer only when the stream is disconnected or
//! every clone is dropped; [`record`] does that before it returns.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, ensure};
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial3DView, Tabs,
    TextDocumentView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{
    Arrows3D, Boxes3D, Color, Cylinders3D, FillMode, LineStrips3D, Points3D, RecordingStream,
    RecordingStreamBuilder, RotationAxisAngle, Scalars, SeriesLines, TextDocument, TimeColumn,
    Transform3D, ViewCoordinates,
};

use crate::channels::{Channel, RunData, Source, TextReport};
use crate::setup::{Method, OBSERVER};
use flexsense_estimators::stiffness_identification::Mode;

/// The one timeline of a recording (duration, seconds).
pub const TIMELINE: &str = "sim_time";

/// How long [`record`] waits for a file or memory sink to take all data.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(120);
/// How long a viewer sink (`--spawn`, `--connect`) may take the data before the command
/// gives up with a message (a closed port, a viewer that never started).
const VIEWER_TIMEOUT: Duration = Duration::from_secs(20);
/// How long `--connect` waits for the viewer's port to answer.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// How densely a run is recorded. A viewer draws about 60 frames a second and a plot a
/// few thousand points across, so neither needs every control sample of a 10 kHz run:
/// the 3D view's poses, ghosts and arrows go in at [`Self::display_rate`] (the pose at
/// that instant), and every plotted signal at [`Self::signal_rate`] as the mean of each
/// interval's samples (a box filter: a one-sample spike keeps its area, not its peak).
/// Absolute angles (`motor.angle`, `mass<i>.angle`, `centroid.angle`: tens of radians
/// of drift, their vibration is in the deflections) are plotted at the display rate.
/// No series gets more than [`Self::max_points`] points: a longer run is recorded at a
/// lower rate (a decimated copy; the CSV and the JSON report keep every sample). A run at
/// or below a rate is recorded at its own rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordOptions {
    /// Rate of the 3D view and of the absolute angles, Hz (> 0). Default [`Self::DISPLAY_RATE`].
    pub display_rate: f64,
    /// Rate of the plotted signals, Hz (> 0). Default [`Self::SIGNAL_RATE`].
    pub signal_rate: f64,
    /// Most points of one series (≥ 1). Default [`Self::MAX_POINTS`].
    pub max_points: usize,
}

impl RecordOptions {
    /// The default rate of the 3D view, Hz.
    pub const DISPLAY_RATE: f64 = 100.0;
    /// The default rate of the plotted signals, Hz: five times the chain's highest mode
    /// in the shipped scenarios (277.7 rad/s = 44 Hz), with room above it.
    pub const SIGNAL_RATE: f64 = 500.0;
    /// The default most points of one series: 200 s of a run at the default signal rate.
    pub const MAX_POINTS: usize = 100_000;

    /// Every sample of the run (tests, short runs).
    pub const FULL: Self = Self {
        display_rate: f64::INFINITY,
        signal_rate: f64::INFINITY,
        max_points: usize::MAX,
    };

    /// Samples per recorded point of `quantity` in a run of `samples` samples every
    /// `dt` s (≥ 1).
    pub fn samples_per_point(&self, quantity: &str, dt: f64, samples: usize) -> usize {
        let rate = if is_absolute_angle(quantity) {
            self.display_rate
        } else {
            self.signal_rate
        };
        self.per_point(rate, dt, samples)
    }

    /// Samples per pose of the 3D view (≥ 1).
    pub fn samples_per_pose(&self, dt: f64, samples: usize) -> usize {
        self.per_point(self.display_rate, dt, samples)
    }

    fn per_point(&self, rate: f64, dt: f64, samples: usize) -> usize {
        let by_rate = if rate.is_finite() && rate > 0.0 && dt > 0.0 && dt.is_finite() {
            ((1.0 / rate) / dt).round().max(1.0) as usize
        } else {
            1
        };
        by_rate.max(samples.div_ceil(self.max_points.max(1)))
    }
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            display_rate: Self::DISPLAY_RATE,
            signal_rate: Self::SIGNAL_RATE,
            max_points: Self::MAX_POINTS,
        }
    }
}

/// An absolute angle (plotted at the display rate, [`RecordOptions`]).
fn is_absolute_angle(quantity: &str) -> bool {
    quantity.ends_with(".angle")
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a.max(1) } else { gcd(b, a % b) }
}

/// The sample period of `time` (its first step; 0 for fewer than two samples).
fn sample_period(time: &[f64]) -> f64 {
    match time {
        [a, b, ..] if b > a => b - a,
        _ => 0.0,
    }
}

/// The mean of each block of `m` values (the last block may be shorter).
pub fn block_means(values: &[f64], m: usize) -> Vec<f64> {
    values
        .chunks(m.max(1))
        .map(|c| c.iter().sum::<f64>() / c.len() as f64)
        .collect()
}

/// Every `m`-th element, from the first.
fn every<T: Clone>(values: &[T], m: usize) -> Vec<T> {
    values.iter().step_by(m.max(1)).cloned().collect()
}

/// The time bases of a recording.
struct Sampling {
    options: RecordOptions,
    dt: f64,
    samples: usize,
    /// Samples per 3D pose.
    display: usize,
    /// The poses' times, s.
    display_time: Vec<f64>,
    /// The plotted points' times (block means) by samples per point, s.
    series_times: std::cell::RefCell<std::collections::BTreeMap<usize, std::rc::Rc<Vec<f64>>>>,
    time: Vec<f64>,
}

impl Sampling {
    fn new(data: &RunData, options: RecordOptions) -> Self {
        let dt = sample_period(&data.time);
        let samples = data.time.len();
        let display = options.samples_per_pose(dt, samples);
        Self {
            options,
            dt,
            samples,
            display,
            display_time: every(&data.time, display),
            series_times: Default::default(),
            time: data.time.clone(),
        }
    }

    /// Samples per point of `quantity` and the points' times.
    fn series(&self, quantity: &str) -> (usize, std::rc::Rc<Vec<f64>>) {
        let m = self
            .options
            .samples_per_point(quantity, self.dt, self.samples);
        let t = self
            .series_times
            .borrow_mut()
            .entry(m)
            .or_insert_with(|| std::rc::Rc::new(block_means(&self.time, m)))
            .clone();
        (m, t)
    }

    fn display_column(&self) -> TimeColumn {
        TimeColumn::new_duration_secs(TIMELINE, self.display_time.iter().copied())
    }
}

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file (created or truncated).
    File(PathBuf),
    /// A viewer spawned from `rerun` on `PATH` (or one already listening on
    /// the default port).
    Spawn,
    /// A running viewer or server, `rerun+http://HOST:PORT/proxy`.
    Connect(String),
    /// An in-memory sink whose contents are discarded (tests, dry runs). See
    /// [`record_to_bytes`] to keep the bytes.
    Memory,
}

/// The Rerun application id for a scenario: `flexsense: <scenario>`, with
/// every character Rerun rejects replaced by `_`, at most 180 characters.
pub fn app_id(scenario: &str) -> String {
    sanitize_app_id(&format!("flexsense: {scenario}"))
}

/// The entity path of one series: `signals/<quantity>/<source label>`, dots
/// in the quantity becoming path separators (`mass2.angle` from `paper` →
/// `signals/mass2/angle/paper`; an estimate that depends on an oracle has the label
/// `paper_oracle`, [`RunData::label`]). Characters other than ASCII letters, digits,
/// `_` and `-` become `_`.
pub fn series_entity(quantity: &str, label: &str) -> String {
    format!("{}/{}", quantity_entity(quantity), sanitize_part(label))
}

/// The parent entity of every series of a quantity (`signals/mass2/angle`).
pub fn quantity_entity(quantity: &str) -> String {
    format!("signals/{}", quantity_path(quantity))
}

/// The parent entity of every error series of a quantity (`errors/mass2/deflection`).
pub fn error_parent(quantity: &str) -> String {
    format!("errors/{}", quantity_path(quantity))
}

/// `mass2.deflection` → `mass2/deflection`, each part sanitized.
fn quantity_path(quantity: &str) -> String {
    let parts: Vec<String> = quantity.split('.').map(sanitize_part).collect();
    parts.join("/")
}

/// The entity of a report: `reports/<slug of the title>`.
pub fn report_entity(title: &str) -> String {
    let slug: String = title
        .trim()
        .to_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let slug = slug.trim_matches('_');
    format!("reports/{}", if slug.is_empty() { "report" } else { slug })
}

fn sanitize_part(s: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() { "_".to_owned() } else { out }
}

/// The colour of a source in plots and in the 3D view, chosen to read on the
/// viewer's light and dark themes alike: truth green (the widest line),
/// filtered truth light green, measured grey, known methods fixed colours
/// (`paper` orange, `corrected` sky blue, `observer` blue, `rigid` red,
/// `kalman` violet, `kalman_rts` dark violet), other methods a palette colour chosen by a hash of the
/// name (stable across runs).
pub fn source_color(source: &Source) -> [u8; 3] {
    match source {
        Source::Truth => [20, 160, 75],
        Source::TruthFiltered => [130, 205, 150],
        Source::Measured => [140, 140, 140],
        Source::Estimate(m) => match (m.parse::<Method>(), m.as_str()) {
            (Ok(Method::Paper), _) => [255, 145, 30],
            (Ok(Method::Rigid), _) => [235, 70, 70],
            (Ok(Method::Kalman), _) => [185, 110, 255],
            (Ok(Method::KalmanRts), _) => [120, 60, 200],
            (_, OBSERVER) => [40, 110, 230],
            _ if m == Mode::Corrected.as_str() => [40, 190, 255],
            (_, other) => {
                const PALETTE: [[u8; 3]; 6] = [
                    [250, 215, 40],
                    [255, 105, 200],
                    [0, 200, 185],
                    [175, 135, 75],
                    [120, 140, 255],
                    [160, 220, 60],
                ];
                // FNV-1a: stable, unlike `DefaultHasher`.
                let h = other.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
                });
                PALETTE[(h % PALETTE.len() as u64) as usize]
            }
        },
    }
}

/// Line width of a source in the plots (truth widest, measured thinnest).
fn source_width(source: &Source) -> f32 {
    match source {
        Source::Truth => 2.5,
        Source::TruthFiltered => 1.0,
        Source::Measured => 1.0,
        Source::Estimate(_) => 1.5,
    }
}

fn rgb(c: [u8; 3]) -> Color {
    Color::from_rgb(c[0], c[1], c[2])
}

fn rgba(c: [u8; 3], alpha: f32) -> Color {
    Color::from_unmultiplied_rgba(
        c[0],
        c[1],
        c[2],
        (alpha.clamp(0.0, 1.0) * 255.0).round() as u8,
    )
}

/// Opens a recording stream on `sink` with the [`blueprint`] of `data`
/// attached, both as the active and as the default layout of the app id
/// (`RecordingStreamBuilder::with_blueprint`). Default-only
/// (`with_default_blueprint`) was ignored by the 0.36.3 web viewer when it
/// loaded a file: the recording arrives before the blueprint, the viewer
/// builds its heuristic layout first and keeps it. `app_id` is sanitized with
/// the rules of [`app_id`] (without the prefix).
pub fn open(app_id: &str, sink: &Sink, data: &RunData) -> anyhow::Result<RecordingStream> {
    let builder =
        RecordingStreamBuilder::new(application_id(app_id)?).with_blueprint(blueprint(data));
    Ok(open_sink(builder, sink)?.0)
}

/// A stream on `sink`, with the storage of a memory sink.
fn open_sink(
    builder: RecordingStreamBuilder,
    sink: &Sink,
) -> anyhow::Result<(RecordingStream, Option<rerun::sink::MemorySinkStorage>)> {
    Ok(match sink {
        Sink::File(path) => (
            builder
                .save(path)
                .with_context(|| format!("opening the Rerun file sink {}", path.display()))?,
            None,
        ),
        Sink::Spawn => (
            builder
                .spawn()
                .context("spawning a Rerun viewer (is `rerun` on PATH?)")?,
            None,
        ),
        Sink::Connect(url) => (
            {
                reachable(url)?;
                builder
            }
            .connect_grpc_opts(url.clone())
            .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
            None,
        ),
        Sink::Memory => {
            let (rec, storage) = builder.memory().context("opening a Rerun memory sink")?;
            (rec, Some(storage))
        }
    })
}

/// Refuse a viewer URL nobody listens on, within [`CONNECT_TIMEOUT`]: the SDK would
/// otherwise retry in the background while the run blocks on its full buffers.
fn reachable(url: &str) -> anyhow::Result<()> {
    use std::net::ToSocketAddrs;
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or(rest);
    let with_port = if authority
        .rsplit_once(':')
        .is_some_and(|(_, p)| p.parse::<u16>().is_ok())
    {
        authority.to_owned()
    } else {
        format!("{authority}:9876")
    };
    let addrs: Vec<std::net::SocketAddr> = with_port
        .to_socket_addrs()
        .with_context(|| format!("the viewer URL {url}: cannot resolve {with_port}"))?
        .collect();
    let mut last = None;
    for a in &addrs {
        match std::net::TcpStream::connect_timeout(a, CONNECT_TIMEOUT) {
            Ok(_) => return Ok(()),
            Err(e) => last = Some(e),
        }
    }
    anyhow::bail!(
        "no Rerun viewer answers at {url} ({}): start one with `rerun` (it listens on port 9876), or use --save",
        last.map_or("no address".to_owned(), |e| e.to_string())
    )
}

fn application_id(s: &str) -> anyhow::Result<rerun::ApplicationId> {
    let id = sanitize_app_id(s);
    let id = if id.is_empty() {
        "flexsense".to_owned()
    } else {
        id
    };
    rerun::ApplicationId::try_new(id.clone())
        .map_err(|e| anyhow::anyhow!("invalid Rerun application id {id:?}: {e:?}"))
}

fn sanitize_app_id(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | ':' | ' ' | '[' | ']') {
                c
            } else {
                '_'
            }
        })
        .take(180)
        .collect()
}

/// A command's recording: where it goes and how densely. A viewer sink (`--spawn`,
/// `--connect`) is opened at [`Recorder::start`], so that the run streams to it while it
/// computes ([`Recorder::stream`]: the main run's truth and measurements chunk by chunk),
/// and the rest (estimates, errors, the 3D chain, the reports, the layout) follows at
/// [`Recorder::finish`]. A file is written at the end in one go.
pub struct Recorder {
    sink: Sink,
    options: RecordOptions,
    live: Option<RecordingStream>,
    /// The bytes of a live [`Sink::Memory`] recording (tests of the streaming path).
    memory: Option<rerun::sink::MemorySinkStorage>,
    streamed: BTreeSet<String>,
    styled: BTreeSet<String>,
    chunk: usize,
    dt: f64,
    samples: usize,
}

impl Recorder {
    /// A recording to `sink` at the rates of `options`.
    pub fn new(sink: Sink, options: RecordOptions) -> Self {
        Self {
            sink,
            options,
            live: None,
            memory: None,
            streamed: BTreeSet::new(),
            styled: BTreeSet::new(),
            chunk: 0,
            dt: 1.0,
            samples: 0,
        }
    }

    /// The sink.
    pub fn sink(&self) -> &Sink {
        &self.sink
    }

    /// Open a viewer sink now (the run `name`, `samples` samples every `sample_period` s,
    /// will stream to it; `samples` 0 when not known yet: the first chunk streamed is then
    /// the whole run); a file sink waits for [`Self::finish`].
    pub fn start(&mut self, name: &str, sample_period: f64, samples: usize) -> anyhow::Result<()> {
        // A file is written at the end; a memory sink streams like a viewer (its bytes:
        // [`Self::finish_to_bytes`]).
        if matches!(self.sink, Sink::File(_)) {
            return Ok(());
        }
        let builder = RecordingStreamBuilder::new(application_id(&app_id(name))?);
        let (rec, memory) = open_sink(builder, &self.sink)?;
        self.memory = memory;
        let dt = if sample_period > 0.0 {
            sample_period
        } else {
            1.0
        };
        self.dt = dt;
        self.samples = samples;
        // About half a second of the run per chunk, a whole number of points of every series.
        let a = self.options.samples_per_point("signal", dt, samples);
        let b = self.options.samples_per_point("x.angle", dt, samples);
        let lcm = a / gcd(a, b) * b;
        let per_half_second = ((0.5 / dt).round() as usize).max(1);
        self.chunk = per_half_second.div_ceil(lcm) * lcm;
        self.live = Some(rec);
        Ok(())
    }

    /// Samples per streamed chunk, when the sink streams (`None` for a file).
    pub fn chunk(&self) -> Option<usize> {
        self.live.as_ref().map(|_| self.chunk)
    }

    /// Stream one chunk of series (their times and channels; a no-op for a file sink).
    pub fn stream(&mut self, time: &[f64], channels: &[Channel]) -> anyhow::Result<()> {
        let Some(rec) = &self.live else {
            return Ok(());
        };
        if time.is_empty() {
            return Ok(());
        }
        if self.samples == 0 {
            self.samples = time.len();
        }
        for c in channels {
            let m = self
                .options
                .samples_per_point(&c.quantity, self.dt, self.samples);
            let t = block_means(time, m);
            let label = c.source.label().to_owned();
            let entity = series_entity(&c.quantity, &label);
            if self.styled.insert(entity.clone()) {
                source_style(rec, &entity, &c.source, label)?;
            }
            rec.send_columns(
                entity.as_str(),
                [TimeColumn::new_duration_secs(TIMELINE, t.iter().copied())],
                Scalars::new(block_means(&c.values, m)).columns_of_unit_batches()?,
            )
            .with_context(|| format!("streaming {entity}"))?;
            self.streamed.insert(entity);
        }
        Ok(())
    }

    /// Log the rest of the run and its layout, flush and close; returns what happened, for
    /// the user (`default_file`: the file name when the sink is a file without a path).
    pub fn finish(self, data: &RunData, default_file: &str) -> anyhow::Result<String> {
        match (&self.sink, self.live) {
            (Sink::File(path), _) => {
                let p = if path.as_os_str().is_empty() {
                    PathBuf::from("out").join(default_file)
                } else {
                    path.clone()
                };
                match crate::files::target(&p)? {
                    // A pipe or a device: written into, as it is (nothing to open after).
                    crate::files::Target::Direct(to) => {
                        record(&Sink::File(to), data, self.options).with_context(|| {
                            format!("cannot write the recording {}", p.display())
                        })?;
                        return Ok(format!("recording written into {}", p.display()));
                    }
                    crate::files::Target::Replace(to) => {
                        if let Some(dir) = to.parent().filter(|d| !d.as_os_str().is_empty()) {
                            std::fs::create_dir_all(dir)
                                .with_context(|| format!("cannot create {}", dir.display()))?;
                        }
                        // Whole or not at all: into a temporary file, renamed into place
                        // (through a link, over the file it names).
                        let tmp = crate::files::temporary(&to);
                        if let Err(e) = record(&Sink::File(tmp.clone()), data, self.options) {
                            let _ = std::fs::remove_file(&tmp);
                            return Err(
                                e.context(format!("cannot write the recording {}", p.display()))
                            );
                        }
                        std::fs::rename(&tmp, &to).with_context(|| {
                            format!("cannot write the recording {}", p.display())
                        })?;
                    }
                }
                Ok(format!(
                    "recording written to {} (open it with: rerun {})",
                    p.display(),
                    p.display()
                ))
            }
            (sink, Some(rec)) => {
                finish_live(&rec, sink, data, self.options, &self.streamed)?;
                rec.disconnect();
                Ok("recording streamed to the viewer".to_owned())
            }
            (sink, None) => {
                record(sink, data, self.options)?;
                Ok("recording streamed to the viewer".to_owned())
            }
        }
    }

    /// [`Self::finish`] for a [`Sink::Memory`] recorder: the `.rrd` bytes of what was
    /// streamed and what followed (the whole run if nothing was streamed).
    pub fn finish_to_bytes(self, data: &RunData) -> anyhow::Result<Vec<u8>> {
        match (self.live, self.memory) {
            (Some(rec), Some(storage)) => {
                finish_live(&rec, &self.sink, data, self.options, &self.streamed)?;
                let bytes = storage
                    .drain_as_bytes()
                    .context("encoding the Rerun recording")?;
                drop(rec);
                Ok(bytes)
            }
            _ => record_to_bytes(data, self.options),
        }
    }
}

/// The end of a streamed recording: the rest of the run, the layout, a flush.
fn finish_live(
    rec: &RecordingStream,
    sink: &Sink,
    data: &RunData,
    options: RecordOptions,
    streamed: &BTreeSet<String>,
) -> anyhow::Result<()> {
    log_run_except(rec, data, options, streamed)?;
    blueprint(data)
        .send(
            rec,
            rerun::blueprint::BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .context("sending the layout to the viewer")?;
    rec.flush_with_timeout(VIEWER_TIMEOUT).map_err(|e| {
        anyhow::anyhow!(
            "the Rerun viewer did not take the recording within {} s ({e}): is it running{}?",
            VIEWER_TIMEOUT.as_secs(),
            match sink {
                Sink::Connect(url) => format!(" and listening at {url}"),
                _ => String::new(),
            }
        )
    })?;
    Ok(())
}

/// Opens [`Sink`], logs the run, flushes, and disconnects (which writes the
/// `.rrd` footer of a file sink) before returning.
pub fn record(sink: &Sink, data: &RunData, options: RecordOptions) -> anyhow::Result<()> {
    let rec = open(&app_id(&data.scenario), sink, data)?;
    log_run(&rec, data, options)?;
    let timeout = match sink {
        Sink::Spawn | Sink::Connect(_) => VIEWER_TIMEOUT,
        _ => FLUSH_TIMEOUT,
    };
    rec.flush_with_timeout(timeout)
        .context("flushing the Rerun recording (is the viewer running?)")?;
    rec.disconnect();
    drop(rec);
    Ok(())
}

/// The whole run as the bytes of an `.rrd` file (recording and default
/// blueprint), through an in-memory sink.
pub fn record_to_bytes(data: &RunData, options: RecordOptions) -> anyhow::Result<Vec<u8>> {
    let (rec, storage) = RecordingStreamBuilder::new(application_id(&app_id(&data.scenario))?)
        .with_blueprint(blueprint(data))
        .memory()
        .context("opening a Rerun memory sink")?;
    log_run(&rec, data, options)?;
    rec.flush_with_timeout(FLUSH_TIMEOUT)
        .context("flushing the Rerun recording")?;
    let bytes = storage
        .drain_as_bytes()
        .context("encoding the Rerun recording")?;
    drop(rec);
    Ok(bytes)
}

/// Logs a whole run to `rec`: every series, the error of every judged estimate, the 3D
/// chain, the reports, at the rates of `options`.
///
/// Fails if a channel's length differs from the number of samples.
pub fn log_run(
    rec: &RecordingStream,
    data: &RunData,
    options: RecordOptions,
) -> anyhow::Result<()> {
    log_run_except(rec, data, options, &BTreeSet::new())
}

/// [`log_run`] without the series already streamed to `rec` (their entities in `streamed`).
fn log_run_except(
    rec: &RecordingStream,
    data: &RunData,
    options: RecordOptions,
    streamed: &BTreeSet<String>,
) -> anyhow::Result<()> {
    let n = data.time.len();
    for c in &data.channels {
        ensure!(
            c.values.len() == n,
            "channel {} ({}) has {} values for {} samples",
            c.quantity,
            c.source.label(),
            c.values.len(),
            n
        );
    }
    let sampling = Sampling::new(data, options);
    log_signals(rec, data, &sampling, streamed)?;
    log_errors(rec, data, &sampling)?;
    log_world(rec, data, &sampling)?;
    log_reports(rec, &data.reports)?;
    Ok(())
}

/// The entity of an estimate's error (`errors/mass2/deflection/paper`).
pub fn error_entity(quantity: &str, label: &str) -> String {
    format!("{}/{}", error_parent(quantity), sanitize_part(label))
}

/// Whether a quantity is plotted among the signals (`.std` channels become the bands of
/// their estimate instead).
fn plotted(quantity: &str) -> bool {
    !quantity.ends_with(".std")
}

fn series_style(
    rec: &RecordingStream,
    entity: &str,
    name: String,
    color: [u8; 3],
    width: f32,
) -> anyhow::Result<()> {
    rec.log_static(
        entity,
        &SeriesLines::new()
            .with_names([name])
            .with_colors([rgb(color)])
            .with_widths([width]),
    )?;
    Ok(())
}

/// The style of a source's series, named by its label (the unit is in the plot's title:
/// short legends cover less of a small plot).
fn source_style(
    rec: &RecordingStream,
    entity: &str,
    source: &Source,
    label: String,
) -> anyhow::Result<()> {
    series_style(
        rec,
        entity,
        label,
        source_color(source),
        source_width(source),
    )
}

fn send_series(
    rec: &RecordingStream,
    entity: &str,
    sampling: &Sampling,
    quantity: &str,
    values: &[f64],
) -> anyhow::Result<()> {
    if values.is_empty() {
        return Ok(());
    }
    let (m, time) = sampling.series(quantity);
    rec.send_columns(
        entity,
        [TimeColumn::new_duration_secs(
            TIMELINE,
            time.iter().copied(),
        )],
        Scalars::new(block_means(values, m)).columns_of_unit_batches()?,
    )
    .with_context(|| format!("sending {entity}"))?;
    Ok(())
}

/// `errors/<quantity>/<method>`: estimate − truth of every judged estimate that has a
/// truth, one plot per quantity with every method (docs/DESIGN.md §5).
fn log_errors(rec: &RecordingStream, data: &RunData, sampling: &Sampling) -> anyhow::Result<()> {
    for c in &data.channels {
        let Source::Estimate(_) = &c.source else {
            continue;
        };
        if !crate::metrics::is_judged(&c.quantity) {
            continue;
        }
        let Some(truth) = data.channel(&c.quantity, &Source::Truth) else {
            continue;
        };
        let label = data.label(&c.source);
        let entity = error_entity(&c.quantity, &label);
        series_style(
            rec,
            &entity,
            format!("{label} − truth"),
            source_color(&c.source),
            1.5,
        )?;
        let e: Vec<f64> = c
            .values
            .iter()
            .zip(&truth.values)
            .map(|(a, b)| a - b)
            .collect();
        send_series(rec, &entity, sampling, &c.quantity, &e)?;
    }
    Ok(())
}

fn log_signals(
    rec: &RecordingStream,
    data: &RunData,
    sampling: &Sampling,
    streamed: &BTreeSet<String>,
) -> anyhow::Result<()> {
    for c in &data.channels {
        if !plotted(&c.quantity) {
            continue;
        }
        let label = data.label(&c.source);
        let entity = series_entity(&c.quantity, &label);
        if streamed.contains(&entity) {
            continue;
        }
        source_style(rec, &entity, &c.source, label.clone())?;
        send_series(rec, &entity, sampling, &c.quantity, &c.values)?;
        // The ±2σ band the estimator reports for itself (`<quantity>.std`).
        if let Some(std) = data.channel(&format!("{}.std", c.quantity), &c.source) {
            let color = source_color(&c.source);
            let pale = [
                ((u16::from(color[0]) + 255) / 2) as u8,
                ((u16::from(color[1]) + 255) / 2) as u8,
                ((u16::from(color[2]) + 255) / 2) as u8,
            ];
            for (sign, suffix) in [(1.0, "plus_2sigma"), (-1.0, "minus_2sigma")] {
                let band = series_entity(&c.quantity, &format!("{label}_{suffix}"));
                series_style(
                    rec,
                    &band,
                    format!("{label} {}2σ", if sign > 0.0 { "+" } else { "−" }),
                    pale,
                    1.0,
                )?;
                let v: Vec<f64> = c
                    .values
                    .iter()
                    .zip(&std.values)
                    .map(|(x, s)| x + sign * 2.0 * s)
                    .collect();
                send_series(rec, &band, sampling, &c.quantity, &v)?;
            }
        }
    }
    Ok(())
}

/// Geometry of the 3D chain: disk centres along +X and radii.
struct ChainGeometry {
    /// x of the motor (index 0) and of each mass (1..=n).
    x: Vec<f32>,
    /// Radius of the motor and of each mass.
    r: Vec<f32>,
}

/// Spacing between disks along the chain.
const SPACING: f32 = 1.0;
/// Axial thickness of a mass disk.
const THICKNESS: f32 = 0.08;
/// Scale of the engine's scene (metres) in the 3D view (`world/rapier`).
const ENGINE_SCENE_SCALE: f32 = 4.0;
/// Axial length of the motor rotor.
const ROTOR_LENGTH: f32 = 0.3;

impl ChainGeometry {
    fn new(data: &RunData) -> Self {
        let all: Vec<f64> = std::iter::once(data.motor_inertia)
            .chain(data.inertias.iter().copied())
            .collect();
        let jmax = all
            .iter()
            .copied()
            .filter(|j| j.is_finite() && *j > 0.0)
            .fold(0.0, f64::max);
        let r = all
            .iter()
            .map(|&j| {
                // Constant-thickness disk: J = ½ ρ π t r⁴ → r ∝ J^¼; the largest has radius 0.45.
                let rel = if jmax > 0.0 && j.is_finite() && j > 0.0 {
                    (j / jmax).powf(0.25)
                } else {
                    0.0
                };
                (0.45 * rel).max(0.12) as f32
            })
            .collect();
        let x = (0..all.len()).map(|i| i as f32 * SPACING).collect();
        Self { x, r }
    }
}

/// The axis-angle rotation of a disk about the chain axis (+X).
fn rotations(angles: &[f64]) -> impl Iterator<Item = RotationAxisAngle> + '_ {
    angles
        .iter()
        .map(|&a| RotationAxisAngle::new([1.0, 0.0, 0.0], rerun::Angle::from_radians(a as f32)))
}

/// A disk (cylinder along +X) and its rim marker, static, at `entity`.
fn log_disk(
    rec: &RecordingStream,
    entity: &str,
    x: f32,
    radius: f32,
    length: f32,
    color: Color,
    marker_color: Color,
) -> anyhow::Result<()> {
    // Cylinders are along +Z; a quarter turn about +Y puts them along +X.
    rec.log_static(
        entity,
        &Cylinders3D::from_lengths_and_radii([length], [radius])
            .with_centers([[x, 0.0, 0.0]])
            .with_rotation_axis_angles([RotationAxisAngle::new(
                [0.0, 1.0, 0.0],
                rerun::Angle::from_degrees(90.0),
            )])
            .with_colors([color])
            .with_fill_mode(FillMode::Solid),
    )?;
    // The marker sticks out of both faces and past the rim, so it shows from any side.
    rec.log_static(
        format!("{entity}/marker").as_str(),
        &Boxes3D::from_centers_and_half_sizes(
            [[x, 0.0, radius * 0.92]],
            [[
                length * 0.5 + 0.02,
                radius * 0.09 + 0.01,
                radius * 0.14 + 0.01,
            ]],
        )
        .with_colors([marker_color])
        .with_fill_mode(FillMode::Solid),
    )?;
    Ok(())
}

fn send_rotation(
    rec: &RecordingStream,
    sampling: &Sampling,
    entity: &str,
    angles: &[f64],
) -> anyhow::Result<()> {
    if sampling.display_time.is_empty() {
        return Ok(());
    }
    let angles = every(angles, sampling.display);
    rec.send_columns(
        entity,
        [sampling.display_column()],
        Transform3D::update_fields()
            .with_many_rotation_axis_angle(rotations(&angles))
            .columns_of_unit_batches()?,
    )
    .with_context(|| format!("sending the rotation of {entity}"))?;
    Ok(())
}

fn body_name(i: usize) -> String {
    if i == 0 {
        "motor".to_owned()
    } else {
        format!("mass{i}")
    }
}

fn log_world(rec: &RecordingStream, data: &RunData, sampling: &Sampling) -> anyhow::Result<()> {
    let geo = ChainGeometry::new(data);
    let n = data.masses();
    rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(
        "world/shaft",
        &LineStrips3D::new([[[0.0_f32, 0.0, 0.0], [geo.x[n], 0.0, 0.0]]])
            .with_colors([Color::from_rgb(110, 110, 110)])
            .with_radii([0.015_f32]),
    )?;

    // Bodies at the true angles.
    for i in 0..=n {
        let name = body_name(i);
        let entity = format!("world/{name}");
        let (len, color) = if i == 0 {
            (ROTOR_LENGTH, Color::from_rgb(95, 120, 160))
        } else {
            (THICKNESS, Color::from_rgb(175, 175, 180))
        };
        log_disk(
            rec,
            &entity,
            geo.x[i],
            geo.r[i],
            len,
            color,
            Color::from_rgb(255, 200, 0),
        )?;
        if let Some(c) = data.channel(&format!("{name}.angle"), &Source::Truth) {
            send_rotation(rec, sampling, &entity, &c.values)?;
        }
    }

    // Ghosts at every non-truth angle: estimates of the masses, the measured motor angle.
    for c in &data.channels {
        let Some(i) = body_index(&c.quantity) else {
            continue;
        };
        if i > n || matches!(c.source, Source::Truth | Source::TruthFiltered) {
            continue;
        }
        let name = body_name(i);
        let entity = format!(
            "world/ghosts/{}/{name}",
            sanitize_part(&data.label(&c.source))
        );
        let col = source_color(&c.source);
        let (len, rad) = if i == 0 {
            (ROTOR_LENGTH * 1.1, geo.r[i] * 1.08)
        } else {
            (THICKNESS * 0.6, geo.r[i] * 1.08)
        };
        log_disk(
            rec,
            &entity,
            geo.x[i],
            rad,
            len,
            rgba(col, 0.35),
            rgba(col, 0.8),
        )?;
        send_rotation(rec, sampling, &entity, &c.values)?;
    }

    log_torque_arrows(rec, data, &geo, sampling)?;
    log_engine_scene(rec, data, &geo, sampling)?;
    Ok(())
}

/// The physics engine's scene ([`RunData::bodies`], [`RunData::contacts`]: the rapier
/// engine) under `world/rapier`: each body a solid shape posed per sample
/// (translation + quaternion columns; a body that never moves, the obstacle, gets one
/// static pose), and the contact points as [`rerun::Points3D`], one batch per sample
/// (empty while not touching). The engine's axis is its +z: `world/rapier` turns it onto
/// the chain's +X, scales it ×[`ENGINE_SCENE_SCALE`] and sets it beyond the last disk.
fn log_engine_scene(
    rec: &RecordingStream,
    data: &RunData,
    geo: &ChainGeometry,
    sampling: &Sampling,
) -> anyhow::Result<()> {
    if data.bodies.is_empty() || data.time.is_empty() {
        return Ok(());
    }
    let n = data.masses();
    rec.log_static(
        "world/rapier",
        &Transform3D::from_translation([geo.x[n] + 1.5 * SPACING, 0.0, 0.0])
            .with_quaternion(rerun::Quaternion::from_xyzw([
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
            ]))
            .with_scale(ENGINE_SCENE_SCALE),
    )?;
    let len = data.time.len();
    for b in &data.bodies {
        ensure!(
            b.translations.len() == len && b.rotations.len() == len,
            "body {} has {} poses for {} samples",
            b.name,
            b.translations.len(),
            len
        );
        let entity = format!("world/rapier/{}", sanitize_part(&b.name));
        let color = match b.name.as_str() {
            "lever" => Color::from_rgb(255, 140, 0),
            "obstacle" => Color::from_rgb(150, 60, 60),
            "motor" => Color::from_rgb(95, 120, 160),
            _ => Color::from_rgb(175, 175, 180),
        };
        match b.shape {
            crate::channels::BodyShape::Cylinder {
                radius,
                half_height,
            } => rec.log_static(
                entity.as_str(),
                &Cylinders3D::from_lengths_and_radii([2.0 * half_height as f32], [radius as f32])
                    .with_colors([color])
                    .with_fill_mode(FillMode::Solid),
            )?,
            crate::channels::BodyShape::Cuboid { half_extents } => rec.log_static(
                entity.as_str(),
                &Boxes3D::from_half_sizes([half_extents.map(|h| h as f32)])
                    .with_colors([color])
                    .with_fill_mode(FillMode::Solid),
            )?,
        }
        let quat = |q: &[f64; 4]| rerun::Quaternion::from_xyzw(q.map(|x| x as f32));
        let fixed = b.translations.iter().all(|t| *t == b.translations[0])
            && b.rotations.iter().all(|r| *r == b.rotations[0]);
        if fixed {
            rec.log_static(
                entity.as_str(),
                &Transform3D::from_translation(b.translations[0].map(|x| x as f32))
                    .with_quaternion(quat(&b.rotations[0])),
            )?;
            continue;
        }
        let m = sampling.display;
        rec.send_columns(
            entity.as_str(),
            [sampling.display_column()],
            Transform3D::update_fields()
                .with_many_translation(
                    b.translations
                        .iter()
                        .step_by(m)
                        .map(|t| t.map(|x| x as f32)),
                )
                .with_many_quaternion(b.rotations.iter().step_by(m).map(quat))
                .columns_of_unit_batches()?,
        )
        .with_context(|| format!("sending the poses of {entity}"))?;
    }
    let c = &data.contacts;
    if c.points.len() == len && c.touching_samples() > 0 {
        let entity = "world/rapier/contacts";
        rec.log_static(
            entity,
            &Points3D::update_fields()
                .with_colors([Color::from_rgb(255, 40, 40)])
                .with_radii([0.004_f32]),
        )?;
        // Contacts last a few samples: each pose interval shows every point solved in it.
        let m = sampling.display;
        let batches: Vec<Vec<[f32; 3]>> = c
            .points
            .chunks(m)
            .map(|block| {
                block
                    .iter()
                    .flatten()
                    .map(|p| p.map(|x| x as f32))
                    .collect()
            })
            .collect();
        rec.send_columns(
            entity,
            [sampling.display_column()],
            Points3D::update_fields()
                .with_positions(batches.iter().flatten().copied())
                .columns(batches.iter().map(Vec::len))?,
        )
        .with_context(|| format!("sending {entity}"))?;
    }
    Ok(())
}

/// `motor.angle` → 0, `mass<i>.angle` → i.
fn body_index(quantity: &str) -> Option<usize> {
    let body = quantity.strip_suffix(".angle")?;
    if body == "motor" {
        return Some(0);
    }
    body.strip_prefix("mass")?.parse().ok().filter(|&i| i >= 1)
}

fn log_torque_arrows(
    rec: &RecordingStream,
    data: &RunData,
    geo: &ChainGeometry,
    sampling: &Sampling,
) -> anyhow::Result<()> {
    let torques: Vec<&Channel> = data
        .channels
        .iter()
        .filter(|c| c.quantity == "external_torque")
        .collect();
    if torques.is_empty() || data.time.is_empty() {
        return Ok(());
    }
    let n = data.masses();
    let reference = torques
        .iter()
        .find(|c| c.source == Source::Truth)
        .map(|c| vec![*c])
        .unwrap_or_else(|| torques.clone());
    let peak = reference
        .iter()
        .flat_map(|c| c.values.iter())
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    let r = geo.r[n];
    // The largest true torque draws an arrow 1.5 radii long.
    let scale = if peak > 0.0 {
        1.5 * f64::from(r) / peak
    } else {
        0.0
    };
    for (k, c) in torques.iter().enumerate() {
        let entity = format!(
            "world/external_torque/{}",
            sanitize_part(&data.label(&c.source))
        );
        let origin = [geo.x[n] + 0.1 * k as f32, 0.0, r * 1.25];
        rec.log_static(
            entity.as_str(),
            &Arrows3D::update_fields()
                .with_origins([origin])
                .with_colors([rgb(source_color(&c.source))])
                .with_radii([0.02_f32])
                .with_labels([c.source.label()])
                .with_show_labels(false),
        )?;
        // A positive torque about +X turns the top of the disk towards −Y.
        let vectors = c
            .values
            .iter()
            .step_by(sampling.display)
            .map(|&t| [0.0, -(t * scale) as f32, 0.0]);
        rec.send_columns(
            entity.as_str(),
            [sampling.display_column()],
            Arrows3D::update_fields()
                .with_vectors(vectors)
                .columns_of_unit_batches()?,
        )
        .with_context(|| format!("sending {entity}"))?;
    }
    Ok(())
}

/// The entity of each report ([`report_entity`]), made unique with `_2`, `_3`, ...
/// when titles share a slug.
pub fn report_entities(reports: &[TextReport]) -> Vec<String> {
    let mut used: Vec<String> = Vec::new();
    for r in reports {
        let base = report_entity(&r.title);
        let mut entity = base.clone();
        let mut k = 2;
        while used.contains(&entity) {
            entity = format!("{base}_{k}");
            k += 1;
        }
        used.push(entity);
    }
    used
}

fn log_reports(rec: &RecordingStream, reports: &[TextReport]) -> anyhow::Result<()> {
    for (r, entity) in reports.iter().zip(report_entities(reports)) {
        let text = format!("# {}\n\n{}", r.title, r.markdown);
        rec.log_static(
            entity.as_str(),
            &TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
        )?;
    }
    Ok(())
}

/// True for the label of a naive baseline ([`Method::is_baseline`]): drawn in its own
/// panel, not over the estimates.
fn is_baseline(label: &str) -> bool {
    label.parse::<Method>().is_ok_and(Method::is_baseline)
}

/// The title of a quantity's plot, with its unit.
fn titled(data: &RunData, quantity: &str, prefix: &str) -> String {
    let unit = data
        .channels
        .iter()
        .find(|c| c.quantity == quantity)
        .map(|c| c.unit)
        .unwrap_or("");
    if unit.is_empty() {
        format!("{prefix}{quantity}")
    } else {
        format!("{prefix}{quantity} [{unit}]")
    }
}

/// The entity labels of the baseline methods present for `quantity` (`rigid`,
/// `rigid_oracle`, ...).
fn baseline_labels(data: &RunData, quantity: &str) -> Vec<String> {
    data.channels
        .iter()
        .filter(|c| c.quantity == quantity)
        .filter(|c| matches!(&c.source, Source::Estimate(m) if is_baseline(m)))
        .map(|c| data.label(&c.source))
        .collect()
}

/// Whether `quantity` has an estimate other than a baseline.
fn has_estimate(data: &RunData, quantity: &str) -> bool {
    data.channels.iter().any(|c| {
        c.quantity == quantity && matches!(&c.source, Source::Estimate(m) if !is_baseline(m))
    })
}

/// Whether the recording holds `errors/<quantity>/...` (a judged estimate with a truth).
fn has_errors(data: &RunData, quantity: &str) -> bool {
    crate::metrics::is_judged(quantity)
        && data.channel(quantity, &Source::Truth).is_some()
        && data
            .channels
            .iter()
            .any(|c| c.quantity == quantity && matches!(c.source, Source::Estimate(_)))
}

/// The plot of `quantity` under `root` (`signals` or `errors`), the baselines left out
/// unless `baselines`.
fn plot(data: &RunData, root: &str, quantity: &str, baselines: bool) -> ContainerLike {
    let origin = if root == "errors" {
        error_parent(quantity)
    } else {
        quantity_entity(quantity)
    };
    let title = titled(
        data,
        quantity,
        if root == "errors" { "error of " } else { "" },
    );
    let mut contents = vec!["+ $origin/**".to_owned()];
    if !baselines {
        for l in baseline_labels(data, quantity) {
            contents.push(format!("- $origin/{}", sanitize_part(&l)));
        }
    }
    TimeSeriesView::new(title)
        .with_origin(origin)
        .with_contents(contents)
        .into()
}

/// A quantity's plot beside its error plot (the error left out without a truth).
fn with_error(data: &RunData, quantity: &str, baselines: bool) -> Vec<ContainerLike> {
    let mut v = vec![plot(data, "signals", quantity, baselines)];
    if has_errors(data, quantity) {
        v.push(plot(data, "errors", quantity, baselines));
    }
    v
}

/// One tab for a per-mass family (`mass<i>.deflection`, `link<i>.twist`): each plot beside
/// its error, one row per mass for up to four masses; beyond, one tab per mass.
fn family(data: &RunData, name: &str, quantities: &[String]) -> Option<ContainerLike> {
    if quantities.is_empty() {
        return None;
    }
    let row = |q: &String| -> ContainerLike {
        Horizontal::new(with_error(data, q, false))
            .with_name(q.clone())
            .into()
    };
    if quantities.len() <= 4 {
        // One row per mass (or link): where along the chain, at a glance.
        let rows: Vec<ContainerLike> = quantities.iter().map(row).collect();
        Some(Vertical::new(rows).with_name(name.to_owned()).into())
    } else {
        let tabs: Vec<ContainerLike> = quantities.iter().map(row).collect();
        Some(Tabs::new(tabs).with_name(name.to_owned()).into())
    }
}

/// The default layout for `data`. The first screen answers "which method is closest,
/// where, and by how much":
///
/// ```text
/// Horizontal[ Vertical[ Horizontal[external torque, its error]      (baselines left out)
///                       Tabs[ mass deflections + errors, link twists + errors,
///                             rigid baseline (external torque and error with it),
///                             reflected torque + error, deflection rates + errors ]
///                       Tabs[ motor current, motor angle, every other quantity ] ],
///             Vertical[ scorecard (parameters' relative errors and signals' NRMSE,
///                       methods as columns), 3D chain, Tabs[other reports] ] ]
/// ```
///
/// Views of absent quantities are left out.
pub fn blueprint(data: &RunData) -> Blueprint {
    let quantities = data.quantities();
    let has = |q: &str| quantities.contains(&q);
    let mut shown: Vec<String> = Vec::new();

    let mut left: Vec<ContainerLike> = Vec::new();
    let mut row_shares: Vec<f32> = Vec::new();

    if has("external_torque") {
        shown.push("external_torque".into());
        let baselines_only = !has_estimate(data, "external_torque");
        left.push(
            Horizontal::new(with_error(data, "external_torque", baselines_only))
                .with_name("external torque")
                .into(),
        );
        row_shares.push(2.0);
    }

    let per_mass = |suffix: &str, prefix: &str| -> Vec<String> {
        (1..=data.masses())
            .map(|i| format!("{prefix}{i}.{suffix}"))
            .filter(|q| has(q))
            .collect()
    };
    let mut tabs: Vec<ContainerLike> = Vec::new();
    for (name, prefix, suffix) in [
        ("mass deflections", "mass", "deflection"),
        ("link twists", "link", "twist"),
    ] {
        let qs = per_mass(suffix, prefix);
        if let Some(t) = family(data, name, &qs) {
            tabs.push(t);
        }
        shown.extend(qs);
    }
    if has("external_torque") && !baseline_labels(data, "external_torque").is_empty() {
        tabs.push(
            Horizontal::new(with_error(data, "external_torque", true))
                .with_name("rigid baseline")
                .into(),
        );
    }
    for q in ["reflected_torque", "centroid.deflection"] {
        if has(q) {
            tabs.push(
                Horizontal::new(with_error(data, q, true))
                    .with_name(q)
                    .into(),
            );
            shown.push(q.into());
        }
    }
    let rates = per_mass("deflection_rate", "mass");
    if let Some(t) = family(data, "deflection rates", &rates) {
        tabs.push(t);
    }
    shown.extend(rates);
    if !tabs.is_empty() {
        left.push(Tabs::new(tabs).with_name("chain").into());
        row_shares.push(3.0);
    }

    let mut rest: Vec<ContainerLike> = ["motor.current", "motor.angle"]
        .into_iter()
        .filter(|q| has(q))
        .map(|q| plot(data, "signals", q, true))
        .collect();
    shown.extend(["motor.current".into(), "motor.angle".into()]);
    rest.extend(
        quantities
            .iter()
            .filter(|q| plotted(q) && !shown.iter().any(|s| s == *q))
            .map(|q| plot(data, "signals", q, true)),
    );
    if !rest.is_empty() {
        left.push(Tabs::new(rest).with_name("motor and other signals").into());
        row_shares.push(1.5);
    }

    let world: ContainerLike = Spatial3DView::new("chain (truth solid, estimates translucent)")
        .with_origin("world")
        .into();
    let entities = report_entities(&data.reports);
    let doc = |i: usize| -> ContainerLike {
        TextDocumentView::new(data.reports[i].title.clone())
            .with_origin(entities[i].clone())
            .into()
    };
    let scorecard = data
        .reports
        .iter()
        .position(|r| r.title == crate::report::SCORECARD);
    let mut right = Vec::new();
    let mut right_shares = Vec::new();
    if let Some(i) = scorecard {
        right.push(doc(i));
        right_shares.push(3.0);
    }
    right.push(world);
    right_shares.push(2.0);
    let others: Vec<ContainerLike> = (0..data.reports.len())
        .filter(|&i| Some(i) != scorecard)
        .map(doc)
        .collect();
    match others.len() {
        0 => {}
        1 => {
            right.extend(others);
            right_shares.push(1.5);
        }
        _ => {
            right.push(Tabs::new(others).with_name("reports").into());
            right_shares.push(1.5);
        }
    }

    let right = Vertical::new(right).with_row_shares(right_shares);
    let root: ContainerLike = if left.is_empty() {
        right.into()
    } else {
        Horizontal::new([
            Vertical::new(left).with_row_shares(row_shares).into(),
            right.into(),
        ])
        .with_column_shares(vec![3.0, 2.0])
        .into()
    };
    Blueprint::new(root)
        // The plots need the room: the time panel shows its play bar only, the blueprint
        // and selection panels open on a click.
        .with_time_panel(
            TimePanel::new()
                .with_timeline(TIMELINE)
                .with_state(PanelState::Collapsed),
        )
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

/// Reading a recording back: which entities it holds, how many rows each has
/// on [`TIMELINE`], the scalar series and text documents. Used by the tests
/// and usable by an `inspect` command.
pub mod readback {
    use std::collections::{BTreeSet, HashMap};
    use std::path::Path;

    use anyhow::{Context as _, bail};
    use rerun::dataframe::external::arrow::array::{
        Array, ArrayRef, DurationNanosecondArray, Float64Array, Int64Array, ListArray, StringArray,
    };
    use rerun::dataframe::external::re_chunk_store::ColumnDescriptor;
    use rerun::dataframe::{
        ChunkStoreConfig, EntityPath, EntityPathFilter, QueryEngine, QueryExpression,
        StorageEngine, TimelineName,
    };

    use super::TIMELINE;

    /// The recording store of an `.rrd` file, plus what else the file held.
    pub struct Recording {
        engine: QueryEngine<StorageEngine>,
        /// The recording's application id.
        pub app_id: String,
        /// Whether the file also carries a blueprint store (the default layout).
        pub has_blueprint: bool,
    }

    /// Loads the (single) recording of an `.rrd` file.
    pub fn load(path: impl AsRef<Path>) -> anyhow::Result<Recording> {
        let path = path.as_ref();
        let engines = QueryEngine::from_rrd_filepath(&ChunkStoreConfig::DEFAULT, path)
            .with_context(|| format!("reading {}", path.display()))?;
        let has_blueprint = engines.keys().any(|id| id.is_blueprint());
        let mut recordings = engines.into_iter().filter(|(id, _)| id.is_recording());
        let Some((id, engine)) = recordings.next() else {
            bail!("{} holds no recording", path.display());
        };
        if recordings.next().is_some() {
            bail!("{} holds more than one recording", path.display());
        }
        Ok(Recording {
            engine,
            app_id: id.application_id().to_string(),
            has_blueprint,
        })
    }

    /// One component column of one entity: per row, the time on `sim_time`
    /// (nanoseconds; `None` for static data) and the row's instances.
    type Rows = Vec<(Option<i64>, ArrayRef)>;

    impl Recording {
        /// Every entity path in the recording (`/signals/mass2/angle/truth`, ...), sorted.
        pub fn entities(&self) -> Vec<String> {
            let all = EntityPathFilter::parse_forgiving("/**");
            self.engine
                .iter_entity_paths_sorted(&all)
                .map(|e| e.to_string())
                .collect()
        }

        /// The number of rows of `entity` on `sim_time` (0 for static-only entities).
        pub fn rows(&self, entity: &str) -> u64 {
            let query = QueryExpression {
                view_contents: Some([(EntityPath::from(entity), None)].into_iter().collect()),
                filtered_index: Some(TimelineName::from_static_str(TIMELINE)),
                ..Default::default()
            };
            self.engine.query(query).num_rows()
        }

        /// The row count on `sim_time` of every entity.
        pub fn row_counts(&self) -> HashMap<String, u64> {
            self.entities()
                .into_iter()
                .map(|e| (e.clone(), self.rows(&e)))
                .collect()
        }

        fn component_rows(
            &self,
            entity: &str,
            component: &'static str,
            temporal: bool,
        ) -> anyhow::Result<Rows> {
            let query = QueryExpression {
                view_contents: Some(
                    [(
                        EntityPath::from(entity),
                        Some(BTreeSet::from([component.into()])),
                    )]
                    .into_iter()
                    .collect(),
                ),
                filtered_index: temporal.then(|| TimelineName::from_static_str(TIMELINE)),
                ..Default::default()
            };
            let mut handle = self.engine.query(query);
            let mut time_col = None;
            let mut data_col = None;
            for (i, (_, desc)) in handle.selected_contents().iter().enumerate() {
                match desc {
                    ColumnDescriptor::Time(t) if t.timeline_name().as_str() == TIMELINE => {
                        time_col = Some(i)
                    }
                    ColumnDescriptor::Component(c) if c.component.as_str() == component => {
                        data_col = Some(i)
                    }
                    _ => {}
                }
            }
            let Some(data_col) = data_col else {
                return Ok(Vec::new());
            };
            let mut out = Vec::new();
            for batch in handle.batch_iter() {
                let data = batch
                    .column(data_col)
                    .as_any()
                    .downcast_ref::<ListArray>()
                    .with_context(|| format!("{entity} {component}: not a list column"))?
                    .clone();
                let times: Vec<Option<i64>> = match time_col.map(|i| batch.column(i).clone()) {
                    Some(col) => {
                        if let Some(a) = col.as_any().downcast_ref::<DurationNanosecondArray>() {
                            (0..a.len())
                                .map(|r| a.is_valid(r).then(|| a.value(r)))
                                .collect()
                        } else if let Some(a) = col.as_any().downcast_ref::<Int64Array>() {
                            (0..a.len())
                                .map(|r| a.is_valid(r).then(|| a.value(r)))
                                .collect()
                        } else {
                            bail!("{TIMELINE}: unexpected column type {}", col.data_type());
                        }
                    }
                    None => vec![None; data.len()],
                };
                for (r, t) in times.into_iter().enumerate() {
                    if data.is_valid(r) {
                        out.push((t, data.value(r)));
                    }
                }
            }
            Ok(out)
        }

        /// The scalar series of `entity`: `(time in s, value)` per row on `sim_time`.
        pub fn scalars(&self, entity: &str) -> anyhow::Result<Vec<(f64, f64)>> {
            let mut out = Vec::new();
            for (t, values) in self.component_rows(entity, "Scalars:scalars", true)? {
                let values = values
                    .as_any()
                    .downcast_ref::<Float64Array>()
                    .with_context(|| format!("{entity}: scalars are not f64"))?;
                let t = t.with_context(|| format!("{entity}: a row without {TIMELINE}"))?;
                for v in values.iter() {
                    out.push((t as f64 * 1e-9, v.unwrap_or(f64::NAN)));
                }
            }
            Ok(out)
        }

        /// The static text document at `entity`, if there is one.
        pub fn text(&self, entity: &str) -> anyhow::Result<Option<String>> {
            let rows = self.component_rows(entity, "TextDocument:text", false)?;
            let Some((_, values)) = rows.last() else {
                return Ok(None);
            };
            let values = values
                .as_any()
                .downcast_ref::<StringArray>()
                .with_context(|| format!("{entity}: text is not UTF-8"))?;
            Ok((!values.is_empty()).then(|| values.value(0).to_owned()))
        }
    }
}
