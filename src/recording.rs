//! The Rerun sink: one run ([`RunData`]) as a Rerun recording with a default
//! blueprint.
//!
//! Layout of the recording (one timeline, `sim_time`, duration seconds):
//!
//! * `signals/<quantity with '.' → '/'>/<source label>`: [`rerun::Scalars`]
//!   sent as one column per series ([`rerun::RecordingStream::send_columns`]),
//!   plus a static [`rerun::SeriesLines`] (name, colour, width). Truth and all
//!   estimates of a quantity share the parent, so one time-series view with
//!   origin `signals/mass2/angle` overlays them. See [`series_entity`].
//! * `world/`: the 3D chain along +X. `world/motor` and `world/mass<i>` are
//!   solid disks ([`rerun::Cylinders3D`], radius ∝ J^¼, the size of a steel
//!   disk of constant thickness) with a box marker on the rim, rotated about
//!   +X by the true angle ([`rerun::Transform3D`] columns). Translucent ghosts
//!   at the estimated angles sit under `world/ghosts/<source>/mass<i>` (and
//!   `world/ghosts/measured/motor` for the measured motor angle). The external
//!   torque is drawn at `world/external_torque/<source>` as a tangential
//!   arrow above the last disk, one arrow per sample, length ∝ torque (the
//!   arrow points where a positive torque pushes the rim).
//! * `world/rapier/`: with the rapier engine, its own scene (its axis turned onto +X,
//!   scaled ×4, beside the chain): `motor`, `mass<i>`, `lever` posed per sample
//!   (translation and quaternion columns), the fixed `obstacle`, and `contacts`, the
//!   solved contact points ([`rerun::Points3D`], one batch per sample).
//! * `reports/<title slug>`: each [`TextReport`] as a static markdown
//!   [`rerun::TextDocument`].
//!
//! A file sink writes its footer only when the stream is disconnected or
//! every clone is dropped; [`record`] does that before it returns.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, ensure};
use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, SelectionPanel, Spatial3DView, Tabs,
    TextDocumentView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{
    Arrows3D, Boxes3D, Color, Cylinders3D, FillMode, LineStrips3D, Points3D, RecordingStream,
    RecordingStreamBuilder, RotationAxisAngle, Scalars, SeriesLines, TextDocument, TimeColumn,
    Transform3D, ViewCoordinates,
};

use crate::channels::{Channel, RunData, Source, TextReport};

/// The one timeline of a recording (duration, seconds).
pub const TIMELINE: &str = "sim_time";

/// How long [`record`] waits for the sink to take all data.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(120);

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
    let parts: Vec<String> = quantity.split('.').map(sanitize_part).collect();
    format!("signals/{}", parts.join("/"))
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
/// `kalman` violet), other methods a palette colour chosen by a hash of the
/// name (stable across runs).
pub fn source_color(source: &Source) -> [u8; 3] {
    match source {
        Source::Truth => [20, 160, 75],
        Source::TruthFiltered => [130, 205, 150],
        Source::Measured => [140, 140, 140],
        Source::Estimate(m) => match m.as_str() {
            "paper" => [255, 145, 30],
            "corrected" => [40, 190, 255],
            "observer" => [40, 110, 230],
            "rigid" => [235, 70, 70],
            "kalman" => [185, 110, 255],
            other => {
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
        Source::TruthFiltered => 1.5,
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
    let rec = match sink {
        Sink::File(path) => builder
            .save(path)
            .with_context(|| format!("opening the Rerun file sink {}", path.display()))?,
        Sink::Spawn => builder
            .spawn()
            .context("spawning a Rerun viewer (is `rerun` on PATH?)")?,
        Sink::Connect(url) => builder
            .connect_grpc_opts(url.clone())
            .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
        Sink::Memory => builder.memory().context("opening a Rerun memory sink")?.0,
    };
    Ok(rec)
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

/// Opens [`Sink`], logs the run, flushes, and disconnects (which writes the
/// `.rrd` footer of a file sink) before returning.
pub fn record(sink: &Sink, data: &RunData) -> anyhow::Result<()> {
    let rec = open(&app_id(&data.scenario), sink, data)?;
    log_run(&rec, data)?;
    rec.flush_with_timeout(FLUSH_TIMEOUT)
        .context("flushing the Rerun recording")?;
    rec.disconnect();
    drop(rec);
    Ok(())
}

/// The whole run as the bytes of an `.rrd` file (recording and default
/// blueprint), through an in-memory sink.
pub fn record_to_bytes(data: &RunData) -> anyhow::Result<Vec<u8>> {
    let (rec, storage) = RecordingStreamBuilder::new(application_id(&app_id(&data.scenario))?)
        .with_blueprint(blueprint(data))
        .memory()
        .context("opening a Rerun memory sink")?;
    log_run(&rec, data)?;
    rec.flush_with_timeout(FLUSH_TIMEOUT)
        .context("flushing the Rerun recording")?;
    let bytes = storage
        .drain_as_bytes()
        .context("encoding the Rerun recording")?;
    drop(rec);
    Ok(bytes)
}

/// Logs a whole run to `rec`: every series, the 3D chain, the reports.
///
/// Fails if a channel's length differs from the number of samples.
pub fn log_run(rec: &RecordingStream, data: &RunData) -> anyhow::Result<()> {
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
    log_signals(rec, data)?;
    log_world(rec, data)?;
    log_reports(rec, &data.reports)?;
    Ok(())
}

fn time_column(data: &RunData) -> TimeColumn {
    TimeColumn::new_duration_secs(TIMELINE, data.time.iter().copied())
}

fn log_signals(rec: &RecordingStream, data: &RunData) -> anyhow::Result<()> {
    for c in &data.channels {
        let label = data.label(&c.source);
        let entity = series_entity(&c.quantity, &label);
        let name = if c.unit.is_empty() {
            label
        } else {
            format!("{label} [{}]", c.unit)
        };
        rec.log_static(
            entity.as_str(),
            &SeriesLines::new()
                .with_names([name])
                .with_colors([rgb(source_color(&c.source))])
                .with_widths([source_width(&c.source)]),
        )?;
        if data.time.is_empty() {
            continue;
        }
        rec.send_columns(
            entity.as_str(),
            [time_column(data)],
            Scalars::new(c.values.iter().copied()).columns_of_unit_batches()?,
        )
        .with_context(|| format!("sending {entity}"))?;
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
    data: &RunData,
    entity: &str,
    angles: &[f64],
) -> anyhow::Result<()> {
    if data.time.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        entity,
        [time_column(data)],
        Transform3D::update_fields()
            .with_many_rotation_axis_angle(rotations(angles))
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

fn log_world(rec: &RecordingStream, data: &RunData) -> anyhow::Result<()> {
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
            send_rotation(rec, data, &entity, &c.values)?;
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
        send_rotation(rec, data, &entity, &c.values)?;
    }

    log_torque_arrows(rec, data, &geo)?;
    log_engine_scene(rec, data, &geo)?;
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
        rec.send_columns(
            entity.as_str(),
            [time_column(data)],
            Transform3D::update_fields()
                .with_many_translation(b.translations.iter().map(|t| t.map(|x| x as f32)))
                .with_many_quaternion(b.rotations.iter().map(quat))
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
        rec.send_columns(
            entity,
            [time_column(data)],
            Points3D::update_fields()
                .with_positions(c.points.iter().flatten().map(|p| p.map(|x| x as f32)))
                .columns(c.points.iter().map(Vec::len))?,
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
        let vectors = c.values.iter().map(|&t| [0.0, -(t * scale) as f32, 0.0]);
        rec.send_columns(
            entity.as_str(),
            [time_column(data)],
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

/// One time-series view of a quantity, titled with its unit.
fn series_view(data: &RunData, quantity: &str) -> ContainerLike {
    let unit = data
        .channels
        .iter()
        .find(|c| c.quantity == quantity)
        .map(|c| c.unit)
        .unwrap_or("");
    let title = if unit.is_empty() {
        quantity.to_owned()
    } else {
        format!("{quantity} [{unit}]")
    };
    TimeSeriesView::new(title)
        .with_origin(quantity_entity(quantity))
        .into()
}

/// The default layout for `data`:
///
/// ```text
/// Horizontal[ Vertical[ mass deflections (Grid for n ≤ 4, Tabs above),
///                       Horizontal[external torque, reflected torque],
///                       Tabs[motor current, motor angle, every other quantity] ],
///             Vertical[ 3D chain (`world`), reports (Tabs if several) ] ]
/// ```
///
/// Views of absent quantities are left out.
pub fn blueprint(data: &RunData) -> Blueprint {
    let quantities = data.quantities();
    let has = |q: &str| quantities.contains(&q);

    let mut left: Vec<ContainerLike> = Vec::new();
    let mut row_shares: Vec<f32> = Vec::new();

    // What the chain observers exist to estimate: each mass's deflection from the motor
    // (the absolute angles, tens of radians where truth and estimates overlap, are in the
    // tabs below).
    let deflections: Vec<ContainerLike> = (1..=data.masses())
        .map(|i| format!("mass{i}.deflection"))
        .filter(|q| has(q))
        .map(|q| series_view(data, &q))
        .collect();
    if !deflections.is_empty() {
        let count = deflections.len();
        left.push(if count <= 4 {
            Grid::new(deflections).with_name("mass deflections").into()
        } else {
            Tabs::new(deflections).with_name("mass deflections").into()
        });
        row_shares.push(3.0);
    }

    let torques: Vec<ContainerLike> = ["external_torque", "reflected_torque"]
        .into_iter()
        .filter(|q| has(q))
        .map(|q| series_view(data, q))
        .collect();
    if !torques.is_empty() {
        left.push(Horizontal::new(torques).with_name("torques").into());
        row_shares.push(2.0);
    }

    let is_main = |q: &str| {
        q == "external_torque"
            || q == "reflected_torque"
            || q == "motor.current"
            || q == "motor.angle"
            || {
                q.strip_prefix("mass")
                    .and_then(|r| r.strip_suffix(".deflection"))
                    .and_then(|i| i.parse::<usize>().ok())
                    .is_some_and(|i| i >= 1 && i <= data.masses())
            }
    };
    let mut rest: Vec<ContainerLike> = ["motor.current", "motor.angle"]
        .into_iter()
        .filter(|q| has(q))
        .map(|q| series_view(data, q))
        .collect();
    rest.extend(
        quantities
            .iter()
            .filter(|q| !is_main(q))
            .map(|q| series_view(data, q)),
    );
    if !rest.is_empty() {
        left.push(Tabs::new(rest).with_name("motor and other signals").into());
        row_shares.push(2.0);
    }

    let world: ContainerLike = Spatial3DView::new("chain (truth solid, estimates translucent)")
        .with_origin("world")
        .into();
    let mut right = vec![world];
    let docs: Vec<ContainerLike> = data
        .reports
        .iter()
        .zip(report_entities(&data.reports))
        .map(|(r, entity)| {
            TextDocumentView::new(r.title.clone())
                .with_origin(entity)
                .into()
        })
        .collect();
    let mut right_shares = vec![3.0];
    match docs.len() {
        0 => {}
        1 => {
            right.extend(docs);
            right_shares.push(2.0);
        }
        _ => {
            right.push(Tabs::new(docs).with_name("reports").into());
            right_shares.push(2.0);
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
        .with_time_panel(TimePanel::new().with_timeline(TIMELINE))
        // The plots need the width; the selection panel opens on a click.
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
