//! Measured logs from a rig: reading (with located errors and warnings) and writing.
//!
//! A log is CSV text with a header row; the README gives the format field by field:
//!
//! ```text
//! # optional comment lines, before the header only
//! time,current,position,velocity
//! 0,0.0123,15,0
//! 0.001,0.0125,16,0.0958737992428526
//! ```
//!
//! `time` in s, `current` in A, `position` in encoder counts, rad, deg or rev (the rig
//! file says which), `velocity` in rad/s (optional: without it the velocity is the backward
//! difference of the position, exactly as the simulator's sensor computes it, 0 at the
//! first sample). Cells are separated by commas, or, when the header has no comma, by
//! semicolons or tabs ([`separator`]); surrounding spaces and one pair of surrounding
//! double quotes are ignored ([`cell_text`]); decimals are `.` (a decimal comma is
//! refused, named as such).
//!
//! Every problem is an error located at file, line (the file's own 1-based line numbers:
//! the header is line 1 unless comment lines precede it), column name and reason. What is
//! tolerated (trailing empty lines, columns the estimators do not use, a position whose
//! scale disagrees with the velocity column's) is returned as a [`Warning`], never
//! dropped silently. The reader does not unwrap, filter or fill gaps, and resamples only
//! when [`LogSpec::resample`] asks (linear interpolation onto the period, said in a
//! warning): a log that needs any of the rest is refused with the reason.

use std::f64::consts::{PI, TAU};
use std::fmt;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use flexsense_estimators::sample::MeasuredSample;

/// The columns a log may have, in the order [`write()`] emits them.
pub const COLUMNS: &[&str] = &["time", "current", "position", "velocity"];

/// A log's cell separator, read off its header: `,`, unless the header has none and has
/// `;` (a spreadsheet export where the decimal separator is a comma) or a tab (TSV).
pub fn separator(header: &str) -> char {
    if header.contains(',') {
        ','
    } else if header.contains(';') {
        ';'
    } else if header.contains('\t') {
        '\t'
    } else {
        ','
    }
}

/// A cell's text: trimmed, and without one pair of surrounding double quotes (a quoted
/// header or number, as some exports write them; a quote inside a cell is not unescaped).
pub fn cell_text(cell: &str) -> &str {
    let c = cell.trim();
    c.strip_prefix('"')
        .and_then(|c| c.strip_suffix('"'))
        .map_or(c, str::trim)
}

/// Largest magnitude a log's current (A), velocity (rad/s), truth or non-encoder sensor
/// cell (SI) may have: no drive comes near it (a velocity logged in counts/s by a
/// 24-bit encoder at 10 000 rev/s is 1.7e11, and gets the unit warning instead), and
/// below it no sum of squares over a run can overflow. A cell past it is refused with its line and column.
pub const CELL_MAGNITUDE_CAP: f64 = 1e12;

/// The unit of the `position` column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Encoder {
    /// Integer encoder counts, `counts_per_rev` per mechanical revolution; the angle is
    /// `counts · 2π / counts_per_rev`.
    Counts(u64),
    /// Radians.
    Rad,
    /// Degrees.
    Deg,
    /// Revolutions (turns).
    Rev,
}

impl Encoder {
    /// Half a revolution in the column's unit.
    fn half_revolution(self) -> f64 {
        PI / self.to_rad()
    }

    /// One unit of the column in rad.
    pub fn to_rad(self) -> f64 {
        match self {
            Encoder::Counts(c) => TAU / c as f64,
            Encoder::Rad => 1.0,
            Encoder::Deg => PI / 180.0,
            Encoder::Rev => TAU,
        }
    }

    /// The unit's name, as the rig file's `log.position` spells it.
    pub fn word(self) -> &'static str {
        match self {
            Encoder::Counts(_) => "counts",
            Encoder::Rad => "rad",
            Encoder::Deg => "deg",
            Encoder::Rev => "rev",
        }
    }
}

/// What `estimate --resample` does with a log whose time stamps are off the rig's period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resample {
    /// Refuse it, saying why (the default).
    #[default]
    Refuse,
    /// Interpolate every column linearly onto `t_0 + k·T` (the rig's period `T`), and
    /// say so in a warning; gaps are still refused (no sample is made up across one).
    Linear,
}

/// What a log must satisfy, from the rig file.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSpec {
    /// Nominal sample period `T`, s.
    pub sample_period: f64,
    /// Largest accepted `|Δt - T| / T` between consecutive samples.
    pub tolerance: f64,
    /// Unit of the position column.
    pub encoder: Encoder,
    /// Shortest accepted log, s (the filters must settle: see [`crate::rig`]).
    pub min_duration: f64,
    /// True when the estimators expect an instantaneous velocity: a log without a
    /// velocity column (which would be differenced) is then refused.
    pub velocity_required: bool,
    /// The memory the log's rows may take, bytes (the memory limit): the most rows
    /// accepted are this over a row's bytes, [`LogSpec::row_bytes`] plus 16 for each
    /// truth and sensor column (8 as read, 8 as the run's channel).
    pub memory_bytes: u64,
    /// The part of [`LogSpec::memory_bytes`] already taken by the logs read before this
    /// one (the identification phases' logs, for the run log), bytes.
    pub memory_taken: u64,
    /// What a row costs without its truth and sensor columns, bytes (the estimators'
    /// memory per sample: [`crate::limits::bytes_per_sample`]).
    pub row_bytes: u64,
    /// What to do with time stamps off the sample period.
    pub resample: Resample,
    /// What the drive logs as its input.
    pub input: Input,
    /// The extra sensors' columns the log must have (the model's
    /// `[[model.sensors.extra]]`, in order). Default: none.
    pub sensors: Vec<SensorColumn>,
}

/// A column of an extra sensor: its name and the scale that turns a cell into SI.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorColumn {
    /// The column's name (`mass3.position`, `link2.torque`).
    pub name: String,
    /// SI units (rad or N·m) per unit of the column.
    pub scale: f64,
    /// `Some(counts)` for an encoder's column: unwrapped (a step of more than half a
    /// revolution is refused) and, with `counts`, whole numbers.
    pub encoder: Option<bool>,
    /// The model entry that declares it, for messages (`model.sensors.extra[0]`).
    pub declared_by: String,
}

/// The actuator input a log carries.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Input {
    /// The `current` column, A (the default).
    #[default]
    Current,
    /// A `torque` column, N·m: the drive's own torque figure, read as the current
    /// `τ / k_to` of the model's nominal torque constant (so `k_to·i = τ` exactly, and
    /// the drive's torque is the anchor of every torque estimate).
    Torque {
        /// The model's nominal torque constant, N·m/A (> 0).
        torque_constant: f64,
    },
}

impl Input {
    /// The column's name.
    pub fn column(self) -> &'static str {
        match self {
            Input::Current => "current",
            Input::Torque { .. } => "torque",
        }
    }
}

/// A log problem, located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct LogError {
    /// The log file.
    pub file: PathBuf,
    /// 1-based line of the file, when the problem has one.
    pub line: Option<usize>,
    /// Column name, when the problem is in one column (empty for a header cell without
    /// a name: the message says which).
    pub column: Option<String>,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        located(
            f,
            &self.file,
            self.line,
            self.column.as_deref(),
            &self.reason,
        )
    }
}

/// Something a log has that the reader tolerated.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// The log file.
    pub file: PathBuf,
    /// 1-based line, when it has one.
    pub line: Option<usize>,
    /// Column name, when it concerns one.
    pub column: Option<String>,
    /// What was tolerated.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        located(
            f,
            &self.file,
            self.line,
            self.column.as_deref(),
            &self.message,
        )
    }
}

fn located(
    f: &mut fmt::Formatter<'_>,
    file: &Path,
    line: Option<usize>,
    column: Option<&str>,
    text: &str,
) -> fmt::Result {
    write!(f, "{}", file.display())?;
    if let Some(l) = line {
        write!(f, ":{l}")?;
    }
    write!(f, ": ")?;
    if let Some(c) = column.filter(|c| !c.is_empty()) {
        write!(f, "column `{c}`: ")?;
    }
    write!(f, "{text}")
}

/// A cell as an error quotes it: whole when short, else its first 24 and last 8
/// characters and its length (a corrupt 100 000-digit cell is not echoed whole).
fn clipped(cell: &str) -> String {
    const MAX: usize = 40;
    let count = cell.chars().count();
    if count <= MAX {
        return cell.to_owned();
    }
    let head: String = cell.chars().take(24).collect();
    let tail: String = cell.chars().skip(count - 8).collect();
    format!("{head}…{tail} ({count} characters)")
}

/// A log, read and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// Sample times, s.
    pub time: Vec<f64>,
    /// The drive's samples: current (A), angle (rad), velocity (rad/s).
    pub samples: Vec<MeasuredSample>,
    /// True when the velocity was differenced from the position (no `velocity` column).
    pub velocity_differenced: bool,
    /// The `truth.<quantity>` columns, in header order: the quantity (`external_torque`,
    /// `mass3.deflection`, ...) and its values, one per sample (SI units).
    pub truth: Vec<(String, Vec<f64>)>,
    /// The extra sensors' readings, one column per [`LogSpec::sensors`] entry, in SI
    /// units (rad, N·m).
    pub sensors: Vec<Vec<f64>>,
}

impl LogSpec {
    /// The memory `log` is charged against [`LogSpec::memory_bytes`] under this spec,
    /// bytes: its rows at [`LogSpec::row_bytes`] plus 16 per truth and sensor column.
    pub fn charged_bytes(&self, log: &Log) -> u64 {
        let columns = (log.truth.len() + log.sensors.len()) as u64;
        (log.time.len() as u64).saturating_mul(self.row_bytes.saturating_add(16 * columns))
    }
}

/// The prefix of a truth column's name.
pub const TRUTH_PREFIX: &str = "truth.";

/// Read and check the log at `path`.
pub fn read(path: &Path, spec: &LogSpec) -> Result<(Log, Vec<Warning>), LogError> {
    crate::limits::check_input_file(path).map_err(|reason| LogError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        reason,
    })?;
    let bytes = std::fs::read(path).map_err(|e| LogError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        reason: format!("cannot read the log: {e}"),
    })?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let bytes = e.as_bytes();
        let valid = e.utf8_error().valid_up_to();
        let before = std::str::from_utf8(&bytes[..valid]).unwrap_or_default();
        let line = lines(before).count();
        let column = 1 + lines(before).last().map_or(0, |l| l.chars().count());
        let byte = bytes[valid];
        // What the file is likely to be: UTF-16 (a spreadsheet's "Unicode text"), a
        // single-byte code page (a ° or µ in Latin-1 or Windows-1252), or not text.
        let sample = &bytes[..bytes.len().min(1 << 16)];
        let controls = sample
            .iter()
            .filter(|&&b| b < 0x20 && !matches!(b, b'\n' | b'\r' | b'\t'))
            .count();
        let reason = if bytes.starts_with(&[0xff, 0xfe]) || bytes.starts_with(&[0xfe, 0xff]) {
            "UTF-16 text (a spreadsheet's \"Unicode text\" export?): save it as UTF-8 CSV".to_owned()
        } else if controls * 100 < sample.len() && byte >= 0x80 {
            format!(
                "byte 0x{byte:02x} at character {column} of the line is not UTF-8: Latin-1 or Windows-1252 text (a ° or µ in a comment or a header?); save the file as UTF-8"
            )
        } else {
            format!("not UTF-8 text (byte {valid} is invalid): is this a binary file?")
        };
        LogError {
            file: path.to_path_buf(),
            line: Some(line),
            column: None,
            reason,
        }
    })?;
    parse(path, &text, spec)
}

/// The lines of log text. A line ends at LF, at CRLF or at a lone CR (the old Mac line
/// end), so a file that mixes them is still read line by line. Every line number in a
/// log's messages counts lines this way. Like `str::split`, text that ends in a line
/// end yields an empty last line.
pub(crate) fn lines(text: &str) -> impl Iterator<Item = &str> {
    let mut rest = Some(text);
    std::iter::from_fn(move || {
        let t = rest?;
        match t.find(['\r', '\n']) {
            None => {
                rest = None;
                Some(t)
            }
            Some(i) => {
                let end = if t[i..].starts_with("\r\n") { 2 } else { 1 };
                rest = Some(&t[i + end..]);
                Some(&t[..i])
            }
        }
    })
}

/// Parse and check log text (the contents of `path`, named in messages). A UTF-8 byte
/// order mark (spreadsheets write one) is skipped.
pub fn parse(path: &Path, text: &str, spec: &LogSpec) -> Result<(Log, Vec<Warning>), LogError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let err = |line: Option<usize>, column: Option<&str>, reason: String| LogError {
        file: path.to_path_buf(),
        line,
        column: column.map(str::to_owned),
        reason,
    };
    let columns: [&str; 4] = [COLUMNS[0], spec.input.column(), COLUMNS[2], COLUMNS[3]];
    if text.trim().is_empty() {
        return Err(err(
            None,
            None,
            format!(
                "the log is empty: it needs a header row ({}) and samples",
                columns.join(",")
            ),
        ));
    }
    let mut warnings = Vec::new();
    let mut lines = lines(text).enumerate().map(|(i, l)| (i + 1, l));

    // Comment lines, then the header.
    let (header_line, header) = loop {
        match lines.next() {
            None => {
                return Err(err(
                    None,
                    None,
                    format!(
                        "the log is empty: it needs a header row ({}) and samples",
                        columns.join(",")
                    ),
                ));
            }
            Some((_, l)) if l.trim_start().starts_with('#') => continue,
            Some((n, l)) if l.trim().is_empty() => {
                return Err(err(
                    Some(n),
                    None,
                    "empty line before the header (comment lines start with `#`)".into(),
                ));
            }
            Some((n, l)) => break (n, l),
        }
    };
    let separator = separator(header);
    let names: Vec<&str> = header.split(separator).map(cell_text).collect();
    let mut index = [None::<usize>; 4];
    // `truth.<quantity>` columns: the rig's own truth sensors, for `estimate`'s errors.
    let mut truth_columns: Vec<(usize, String)> = Vec::new();
    let mut truth_seen = std::collections::HashSet::new();
    let mut unused = 0;
    let mut sensor_index: Vec<Option<usize>> = vec![None; spec.sensors.len()];
    for (c, name) in names.iter().enumerate() {
        if let Some(j) = spec.sensors.iter().position(|s| s.name == *name) {
            if sensor_index[j].is_some() {
                return Err(err(
                    Some(header_line),
                    Some(name),
                    "the column appears twice in the header".into(),
                ));
            }
            sensor_index[j] = Some(c);
            continue;
        }
        if let Some(q) = name.strip_prefix(TRUTH_PREFIX) {
            if q.is_empty() || !truth_seen.insert(q) {
                return Err(err(
                    Some(header_line),
                    Some(name),
                    if q.is_empty() {
                        "a truth column names its quantity: truth.external_torque, truth.mass3.deflection, ...".into()
                    } else {
                        "the column appears twice in the header".into()
                    },
                ));
            }
            truth_columns.push((c, q.to_owned()));
            continue;
        }
        match columns.iter().position(|k| k == name) {
            Some(k) if index[k].is_some() => {
                return Err(err(
                    Some(header_line),
                    Some(name),
                    "the column appears twice in the header".into(),
                ));
            }
            Some(k) => index[k] = Some(c),
            None if name.is_empty() => {
                // The empty name as the column: the excerpt's caret goes to that cell.
                return Err(err(
                    Some(header_line),
                    Some(""),
                    format!("header cell {} is empty", c + 1),
                ));
            }
            None => {
                // Past the first few, unused columns are only counted.
                unused += 1;
                if unused > UNUSED_WARNINGS {
                    continue;
                }
                let known: Vec<String> = columns
                    .iter()
                    .map(|s| s.to_string())
                    .chain(spec.sensors.iter().map(|s| s.name.clone()))
                    .collect();
                let mut message = format!(
                    "column not used by the estimators (known: {}), ignored",
                    known.join(", ")
                );
                let sensor_like = (name.starts_with("mass") || name.starts_with("motor."))
                    && name.ends_with(".position")
                    || name.starts_with("link") && name.ends_with(".torque");
                if sensor_like {
                    let _ = write!(
                        message,
                        "; a sensor's readings are used when [[model.sensors.extra]] declares it"
                    );
                } else if let Some(best) = crate::scenario::locate::closest(name, &known) {
                    let _ = write!(message, "; did you mean `{best}`?");
                }
                warnings.push(Warning {
                    file: path.to_path_buf(),
                    line: Some(header_line),
                    column: Some((*name).to_owned()),
                    message,
                });
            }
        }
    }
    if unused > UNUSED_WARNINGS {
        warnings.push(Warning {
            file: path.to_path_buf(),
            line: Some(header_line),
            column: None,
            message: format!(
                "and {} more columns not used by the estimators, ignored",
                unused - UNUSED_WARNINGS
            ),
        });
    }
    for k in 0..3 {
        if index[k].is_none() {
            let known: Vec<String> = names.iter().map(|s| s.to_string()).collect();
            let hint = crate::scenario::locate::closest(columns[k], &known)
                .filter(|h| !columns.contains(&h.as_str()))
                .map(|h| format!(" (is `{h}` meant to be `{}`?)", columns[k]))
                .unwrap_or_default();
            return Err(err(
                Some(header_line),
                Some(columns[k]),
                format!(
                    "missing column; the header must name time, {}, position and optionally velocity, got {header:?}{hint}{}",
                    columns[1],
                    match (k, spec.input) {
                        (1, Input::Current) if names.contains(&"torque") =>
                            " (a drive that logs torque: log.input = \"torque\" in the rig file)",
                        (1, Input::Torque { .. }) if names.contains(&"current") =>
                            " (the rig file says log.input = \"torque\"; this log has current)",
                        _ => "",
                    }
                ),
            ));
        }
    }
    let [Some(ti), Some(ci), Some(pi), vi] = index else {
        unreachable!("checked above")
    };
    let mut sensor_columns = Vec::with_capacity(spec.sensors.len());
    for (s, c) in spec.sensors.iter().zip(&sensor_index) {
        match c {
            Some(c) => sensor_columns.push(*c),
            None => {
                let known: Vec<String> = names.iter().map(|s| s.to_string()).collect();
                let hint = crate::scenario::locate::closest(&s.name, &known)
                    .map(|h| format!(" (is `{h}` meant to be `{}`?)", s.name))
                    .unwrap_or_default();
                return Err(err(
                    Some(header_line),
                    Some(&s.name),
                    format!(
                        "missing column: {} declares this sensor, so its readings must be in the log (or remove the sensor from the rig file){hint}",
                        s.declared_by
                    ),
                ));
            }
        }
    }
    if vi.is_none() && spec.velocity_required {
        return Err(err(
            Some(header_line),
            Some("velocity"),
            "missing column: the rig file says the velocity is instantaneous \
             (model.sensors.velocity = \"instantaneous\"), and differencing the position would give a \
             backward difference"
                .into(),
        ));
    }

    // The row cap ([`LogSpec::memory_bytes`]): each truth and sensor column adds its
    // own 8 bytes a row, kept twice (as read, then as the run's channel).
    let columns = truth_columns.len() + spec.sensors.len();
    let max_rows = usize::try_from(
        spec.memory_bytes.saturating_sub(spec.memory_taken)
            / spec.row_bytes.saturating_add(16 * columns as u64).max(1),
    )
    .unwrap_or(usize::MAX);
    // Rows.
    let mut time = Vec::new();
    let mut samples: Vec<MeasuredSample> = Vec::new();
    let mut positions: Vec<f64> = Vec::new();
    let mut last_data_line = header_line;
    let mut trailing_empty: Option<usize> = None;
    let half_rev = spec.encoder.half_revolution();
    let t_step = spec.encoder.to_rad();
    // The first sample off the period (line, reason): an error unless resampled, and
    // then said as a time-base mismatch if the whole log runs on another period.
    let mut off_period: Option<(usize, String)> = None;
    let mut gap: Option<(usize, String)> = None;
    let mut truth: Vec<Vec<f64>> = vec![Vec::new(); truth_columns.len()];
    let mut sensors: Vec<Vec<f64>> = vec![Vec::new(); sensor_columns.len()];
    let mut cells: Vec<&str> = Vec::with_capacity(names.len());
    for (n, l) in lines {
        if l.trim().is_empty() {
            trailing_empty.get_or_insert(n);
            continue;
        }
        if let Some(first) = trailing_empty {
            return Err(err(
                Some(first),
                None,
                "empty line inside the data (a gap or a truncated write?)".into(),
            ));
        }
        if l.trim_start().starts_with('#') {
            return Err(err(
                Some(n),
                None,
                "comment lines are allowed only before the header".into(),
            ));
        }
        last_data_line = n;
        cells.clear();
        cells.extend(l.split(separator).map(cell_text));
        if cells.len() != names.len() {
            return Err(err(
                Some(n),
                None,
                format!(
                    "{} cells, the header has {} columns{}",
                    cells.len(),
                    names.len(),
                    if separator == ',' && cells.len() > names.len() {
                        " (decimal commas? the reader needs '.' decimals)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let number = |c: usize| -> Result<f64, LogError> {
            let cell = cells[c];
            let v: f64 = cell.parse().map_err(|_| {
                err(
                    Some(n),
                    Some(names[c]),
                    if cell.is_empty() {
                        "empty cell".to_owned()
                    } else if cell.contains(',') && cell.replacen(',', ".", 1).parse::<f64>().is_ok()
                    {
                        format!(
                            "not a number: {:?} has a decimal comma; the reader needs '.' decimals (export the log with '.' as the decimal separator)",
                            clipped(cell)
                        )
                    } else {
                        format!("not a number: {:?}", clipped(cell))
                    },
                )
            })?;
            if !v.is_finite() {
                return Err(err(
                    Some(n),
                    Some(names[c]),
                    format!("{} is not a finite number", clipped(cell)),
                ));
            }
            Ok(v)
        };
        // A current, velocity, torque or deflection past this is a corrupt cell, not a drive:
        // refused here, where its line is known, instead of overflowing a sum of squares
        // into an `inf` RMS later.
        let physical = |c: usize, v: f64, unit: &str| -> Result<f64, LogError> {
            if v.abs() > CELL_MAGNITUDE_CAP {
                return Err(err(
                    Some(n),
                    Some(names[c]),
                    format!(
                        "{}{unit} is beyond any drive (the reader refuses magnitudes past {CELL_MAGNITUDE_CAP:e} in SI units): a corrupt cell?",
                        clipped(cells[c])
                    ),
                ));
            }
            Ok(v)
        };
        let t = number(ti)?;
        let current = match spec.input {
            Input::Current => physical(ci, number(ci)?, " A")?,
            Input::Torque { torque_constant } => {
                let v = number(ci)? / torque_constant;
                physical(ci, v, &format!(" N·m ({v:e} A after the torque constant)"))?
            }
        };
        let position = match spec.encoder {
            Encoder::Counts(_) => {
                let cell = cells[pi];
                match cell.parse::<i64>() {
                    Ok(c) => c as f64,
                    // A whole number written as a float (`298683.0`, `2.98683e5`), as the
                    // extra sensors' counts are accepted; exact below 2^53.
                    Err(_)
                        if number(pi)
                            .is_ok_and(|v| v.fract() == 0.0 && v.abs() < 2f64.powi(53)) =>
                    {
                        number(pi)?
                    }
                    Err(_) => {
                        let v = number(pi)?; // non-numeric or non-finite: say so first
                        if v.fract() == 0.0 {
                            return Err(err(
                                Some(n),
                                Some("position"),
                                format!(
                                    "{} counts: beyond 2^53, where a count is no longer exact in an f64 (a corrupt cell, or a position that was never reset?)",
                                    clipped(cell)
                                ),
                            ));
                        }
                        return Err(err(
                            Some(n),
                            Some("position"),
                            format!(
                                "encoder counts must be integers, got {:?} (the rig file says log.position = \"counts\")",
                                clipped(cell)
                            ),
                        ));
                    }
                }
            }
            Encoder::Rad | Encoder::Deg | Encoder::Rev => number(pi)?,
        };
        let velocity = match vi {
            Some(v) => Some(physical(v, number(v)?, " rad/s")?),
            None => None,
        };
        for ((c, _), column) in truth_columns.iter().zip(truth.iter_mut()) {
            column.push(physical(*c, number(*c)?, "")?);
        }
        for ((c, s), column) in sensor_columns
            .iter()
            .zip(&spec.sensors)
            .zip(sensors.iter_mut())
        {
            let v = number(*c)?;
            if let Some(counts) = s.encoder {
                if counts && v.fract() != 0.0 {
                    return Err(err(
                        Some(n),
                        Some(&s.name),
                        format!(
                            "encoder counts must be integers, got {:?} (the rig file says log.position = \"counts\")",
                            clipped(cells[*c])
                        ),
                    ));
                }
                if let Some(prev) = column.last()
                    && (v * s.scale - prev).abs() > PI
                {
                    // The column's own unit (its scale to rad), not the main encoder's.
                    let near = |x: f64| (s.scale / x - 1.0).abs() < 1e-9;
                    let word = if counts {
                        "counts"
                    } else if near(1.0) {
                        "rad"
                    } else if near(PI / 180.0) {
                        "deg"
                    } else if near(TAU) {
                        "rev"
                    } else {
                        "units"
                    };
                    // The readings so far back in the column's unit (within rounding).
                    let is_whole = |x: f64| (x - x.round()).abs() <= 1e-9 * x.abs().max(1.0);
                    let whole =
                        !counts && is_whole(v) && column.iter().all(|c| is_whole(c / s.scale));
                    let hint = if whole {
                        format!(
                            " (or encoder counts logged as {word}: every reading so far is a whole number; {} takes unit = \"counts\" and counts_per_rev)",
                            s.declared_by
                        )
                    } else {
                        String::new()
                    };
                    return Err(err(
                        Some(n),
                        Some(&s.name),
                        format!(
                            "the encoder jumps by {} {word} in one sample, more than half a revolution: a wrap-around or a glitch (unwrap the position before logging it){hint}",
                            v - prev / s.scale,
                        ),
                    ));
                }
            }
            if s.encoder.is_none() {
                let si = v * s.scale;
                if si == v {
                    physical(*c, si, "")?;
                } else {
                    physical(*c, si, &format!(" ({si:e} after the sensor's scale)"))?;
                }
            }
            column.push(v * s.scale);
        }
        if time.is_empty() {
            // Stamps from an epoch (1.7e9 s) keep too few digits for the period: a step,
            // the difference of two stamps, is off by up to their spacing in f64.
            let spacing = t.abs().next_up() - t.abs();
            let allowed = spec.tolerance * spec.sample_period;
            if 2.0 * spacing > allowed {
                return Err(err(
                    Some(n),
                    Some("time"),
                    format!(
                        "time {t} s: f64 values this large are {spacing:.1e} s apart, so a step between two stamps is off by up to {:.1e} s, more than the tolerance allows on the {} s period ({allowed:.1e} s): time from an epoch? log the time since the start",
                        2.0 * spacing,
                        spec.sample_period
                    ),
                ));
            }
        }
        if let Some(&prev_t) = time.last() {
            let dt: f64 = t - prev_t;
            let period = spec.sample_period;
            let mut is_gap = false;
            if dt <= 0.0 {
                return Err(err(
                    Some(n),
                    Some("time"),
                    format!(
                        "time must increase strictly: {t} s after {prev_t} s on line {}",
                        n - 1
                    ),
                ));
            }
            if ((dt - period) / period).abs() > spec.tolerance {
                let missing = (dt / period).round();
                is_gap = missing >= 2.0;
                if missing >= 2.0 && ((dt - missing * period) / period).abs() <= spec.tolerance {
                    // Reported at the end, unless the whole log is on another time base
                    // (every step a gap: another rate, or stamps in ms).
                    gap.get_or_insert_with(|| {
                        (
                            n,
                            format!(
                                "gap: {} missing samples between {prev_t} s and {t} s (sample period {period} s)",
                                missing - 1.0
                            ),
                        )
                    });
                } else if spec.resample == Resample::Linear && dt > 1.5 * period {
                    // Nothing is made up across a hole in the record.
                    return Err(err(
                        Some(n),
                        Some("time"),
                        format!(
                            "gap: {dt:e} s between {prev_t} s and {t} s, more than 1.5 sample periods ({period} s): resampling does not fill gaps; split the log"
                        ),
                    ));
                }
                off_period.get_or_insert_with(|| {
                    (
                        n,
                        format!(
                            "irregular sampling: {dt:e} s since the previous sample, the sample period is {period} s (tolerance ±{} %; `estimate --resample linear` interpolates onto the period)",
                            crate::diagnostics::figure(100.0 * spec.tolerance)
                        ),
                    )
                });
            }
            let prev_p = *positions.last().expect("one per sample");
            // Across a gap the motor may have turned any amount: the gap is the error.
            if !is_gap && (position - prev_p).abs() > half_rev {
                let jump = position - prev_p;
                let whole = positions
                    .iter()
                    .chain([&position])
                    .all(|p| p.fract() == 0.0);
                let one_rev = (jump.abs() / (2.0 * half_rev) - 1.0).abs() < 0.05;
                // Whole numbers in rev are whole turns only: counts, whatever the jump.
                let counts_hint = whole && (spec.encoder == Encoder::Rev || !one_rev);
                let counts_hint_text = format!(
                    " (or encoder counts logged as {}: every position so far is a whole number; log.position = \"counts\")",
                    spec.encoder.word()
                );
                let hint = if counts_hint && !matches!(spec.encoder, Encoder::Counts(_)) {
                    counts_hint_text.as_str()
                } else if one_rev {
                    // About one revolution: the wrap of a single-turn encoder.
                    " (it jumps by about one revolution: a single-turn position)"
                } else if spec.encoder == Encoder::Rad && jump.abs() <= 180.0 {
                    " (or degrees logged as rad: log.position = \"deg\")"
                } else {
                    ""
                };
                return Err(err(
                    Some(n),
                    Some("position"),
                    format!(
                        "the encoder jumps by {jump} {} in one sample, more than half a revolution: \
                         a wrap-around or a glitch (unwrap the position before logging it){hint}",
                        spec.encoder.word()
                    ),
                ));
            }
        }
        let angle = position * t_step;
        let velocity = velocity.unwrap_or(0.0); // differenced below when not logged
        if time.len() >= max_rows {
            return Err(err(
                Some(n),
                None,
                format!(
                    "more than {max_rows} rows: the memory limit of {}{} holds no more for this rig{} (split the log, or raise the limit with --memory-limit)",
                    crate::limits::gib(spec.memory_bytes),
                    if spec.memory_taken > 0 {
                        format!(
                            ", {} of it taken by the logs read before,",
                            crate::limits::gib(spec.memory_taken)
                        )
                    } else {
                        String::new()
                    },
                    if columns > 0 {
                        format!(" and the log's {columns} truth and sensor columns")
                    } else {
                        String::new()
                    }
                ),
            ));
        }
        time.push(t);
        positions.push(position);
        samples.push(MeasuredSample {
            current,
            angle,
            velocity,
        });
    }
    if let Some(first) = trailing_empty {
        // An empty last line is just the final newline; more are tolerated, and said.
        let count = empty_lines_from(text, first);
        if count > 0 {
            warnings.push(Warning {
                file: path.to_path_buf(),
                line: Some(first),
                column: None,
                message: format!("{count} trailing empty line(s) ignored"),
            });
        }
    }
    // One corrupt cell under the magnitude cap still ruins every estimate after it: said,
    // with its line (rows are consecutive lines after the header).
    let mut spiky = |column: &str, values: &mut dyn Iterator<Item = f64>| {
        if let Some((k, v, typical)) = spike(values) {
            // A truth column feeds no estimate, only the errors against it.
            let affected = if column.starts_with(TRUTH_PREFIX) {
                "every error against this truth is affected (the estimates are not)"
            } else {
                "every estimate after it is affected"
            };
            warnings.push(Warning {
                file: path.to_path_buf(),
                line: Some(header_line + 1 + k),
                column: Some(column.to_owned()),
                message: format!(
                    "{v:e} is {:.1e} times the column's typical magnitude (its 99th percentile, {typical:.4e}): a corrupt cell? {affected}",
                    v.abs() / typical
                ),
            });
        }
    };
    spiky(spec.input.column(), &mut samples.iter().map(|s| s.current));
    if vi.is_some() {
        spiky("velocity", &mut samples.iter().map(|s| s.velocity));
    }
    for ((_, q), column) in truth_columns.iter().zip(&truth) {
        spiky(&format!("{TRUTH_PREFIX}{q}"), &mut column.iter().copied());
    }
    for (s, column) in spec.sensors.iter().zip(&sensors) {
        if s.encoder.is_none() {
            spiky(&s.name, &mut column.iter().copied());
        }
    }
    if let Some((line, reason)) = gap {
        let period = spec.sample_period;
        let median = median_step(&time);
        return Err(if ((median - period) / period).abs() > spec.tolerance {
            err(None, Some("time"), time_base_error(median, period))
        } else {
            err(Some(line), Some("time"), reason)
        });
    }
    if let Some((line, reason)) = off_period {
        let period = spec.sample_period;
        let median = median_step(&time);
        if spec.resample == Resample::Linear {
            let rows = time.len();
            // The sensors' columns are interpolated with the truth's.
            let truths = truth.len();
            truth.append(&mut sensors);
            let (t, s, mut tr) = resample_linear(&time, &samples, &truth, period);
            sensors = tr.split_off(truths);
            truth = tr;
            warnings.push(Warning {
                file: path.to_path_buf(),
                line: None,
                column: Some("time".into()),
                message: format!(
                    "resampled (--resample linear): {rows} rows, median step {median:e} s (first off the {period} s period on line {line}), interpolated onto {} samples at {period} s",
                    t.len()
                ),
            });
            time = t;
            samples = s;
        } else if let Some(why) = jitter(&time, period, spec.tolerance) {
            return Err(err(None, Some("time"), why));
        } else if ((median - period) / period).abs() > spec.tolerance {
            return Err(err(None, Some("time"), time_base_error(median, period)));
        } else {
            return Err(err(Some(line), Some("time"), reason));
        }
    } else if spec.resample == Resample::Linear {
        warnings.push(Warning {
            file: path.to_path_buf(),
            line: None,
            column: Some("time".into()),
            message: format!(
                "--resample linear: every step is within the tolerance of the {} s period; not resampled",
                spec.sample_period
            ),
        });
    }
    if vi.is_none() {
        // The backward difference of the position, as the simulator's sensor computes it.
        for k in (1..samples.len()).rev() {
            samples[k].velocity = (samples[k].angle - samples[k - 1].angle) / spec.sample_period;
        }
        if let Some(first) = samples.first_mut() {
            first.velocity = 0.0;
        }
    } else if let Some(w) = unit_check(&samples, spec) {
        warnings.push(Warning {
            file: path.to_path_buf(),
            line: None,
            column: Some("position".into()),
            message: w,
        });
    }
    if matches!(spec.encoder, Encoder::Rad | Encoder::Deg)
        && positions.len() > 10
        && positions.iter().all(|p| p.fract() == 0.0)
        && positions.iter().any(|p| p.abs() > 1000.0)
    {
        warnings.push(Warning {
            file: path.to_path_buf(),
            line: None,
            column: Some("position".into()),
            message: format!(
                "every position is a whole number and some exceed 1000 {}: encoder counts? (log.position = \"counts\" with model.sensors.encoder_counts_per_rev)",
                spec.encoder.word()
            ),
        });
    }
    let duration = match (time.first(), time.last()) {
        (Some(a), Some(b)) => b - a + spec.sample_period,
        _ => 0.0,
    };
    if duration < spec.min_duration || samples.len() < 3 {
        return Err(err(
            Some(last_data_line),
            None,
            format!(
                "the log is too short for the filters to settle: {} samples ({duration:.4} s), at least {:.4} s needed (the phase's settle_s plus five time constants of the slowest filter)",
                samples.len(),
                spec.min_duration
            ),
        ));
    }
    Ok((
        Log {
            time,
            samples,
            velocity_differenced: vi.is_none(),
            truth: truth_columns
                .into_iter()
                .map(|(_, q)| q)
                .zip(truth)
                .collect(),
            sensors,
        },
        warnings,
    ))
}

/// A cell this many times a column's 99th-percentile magnitude is warned about as a
/// likely corrupt cell, with its line.
pub const SPIKE_FACTOR: f64 = 1e4;

/// The largest-magnitude value of `values` when it is more than [`SPIKE_FACTOR`] times the
/// 99th percentile of the magnitudes (which must be positive: a column of zeros with a
/// few pulses is not judged): `(index, value, percentile)`.
fn spike(values: &mut dyn Iterator<Item = f64>) -> Option<(usize, f64, f64)> {
    let mut largest: Option<(usize, f64)> = None;
    let mut magnitudes: Vec<f64> = values
        .enumerate()
        .map(|(k, v)| {
            if largest.is_none_or(|(_, l)| v.abs() >= l.abs()) {
                largest = Some((k, v));
            }
            v.abs()
        })
        .collect();
    let (k, value) = largest?;
    let at = (magnitudes.len() - 1) * 99 / 100;
    let typical = *magnitudes.select_nth_unstable_by(at, f64::total_cmp).1;
    (typical > 0.0 && value.abs() > SPIKE_FACTOR * typical).then_some((k, value, typical))
}

/// The message for a log whose median step is not the rig's sample period, with the likely
/// cause: time stamps in ms, µs or ns, a log at a whole fraction of the rig's rate, or a clock of
/// its own (the one `--resample linear` fixes).
fn time_base_error(median: f64, period: f64) -> String {
    let ratio = median / period;
    let near = |x: f64, k: f64| (x / k - 1.0).abs() < 0.01;
    let cause = if near(median, 1000.0 * period) {
        "time stamps in ms? the time column is in s".to_owned()
    } else if near(median, 1e6 * period) {
        "time stamps in µs? the time column is in s".to_owned()
    } else if near(median, 1e9 * period) {
        "time stamps in ns? the time column is in s".to_owned()
    } else if (1.5..=1e4).contains(&ratio) && near(ratio, ratio.round()) {
        format!(
            "a log at 1/{} of the rig's rate? log at the rig's period, or give the rig file the log's period",
            ratio.round()
        )
    } else if (ratio - 1.0).abs() < 0.5 {
        "a clock of its own, another rig's log, or time stamps that jitter (their median step then moves off the period by more than log.sample_tolerance)? `estimate --resample linear` interpolates it onto the rig's period".to_owned()
    } else {
        "another rig's log? give the rig file the log's sample period".to_owned()
    };
    // Times to the picosecond where that reads well, else four digits and an exponent.
    let seconds = |x: f64| {
        if (1e-6..=1e3).contains(&x.abs()) {
            format!("{}", (x * 1e12).round() / 1e12)
        } else {
            format!("{x:.4e}")
        }
    };
    let off = 100.0 * (ratio - 1.0);
    let off = if (0.01..1e4).contains(&off.abs()) {
        format!("{off:+.2} %")
    } else {
        format!("{off:+.2e} %")
    };
    format!(
        "the log's time base is not the rig's: its median sample step is {} s, the rig file's sample period {} s ({off}): {cause}",
        seconds(median),
        seconds(period)
    )
}

/// The message for a log whose time stamps jitter around the rig's period, if they do:
/// the robust spread of its steps (1.4826 times their median absolute deviation, from at
/// most 65 536 evenly spaced steps) is more than the tolerance allows and more than three
/// times what its mean step (first to last stamp over the rows) is off the period. A
/// clock of its own moves the mean step with the median; jitter leaves the mean on the
/// period and spreads the steps (time stamps taken when a row was written, not when it
/// was sampled).
fn jitter(time: &[f64], period: f64, tolerance: f64) -> Option<String> {
    const TAKEN: usize = 1 << 16;
    let steps = time.len().checked_sub(1).filter(|&n| n >= 16)?;
    let stride = steps.div_ceil(TAKEN);
    let mut d: Vec<f64> = (0..steps)
        .step_by(stride)
        .map(|k| time[k + 1] - time[k])
        .collect();
    if d.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let mid = d.len() / 2;
    let median = *d.select_nth_unstable_by(mid, f64::total_cmp).1;
    let mut deviations: Vec<f64> = d.iter().map(|x| (x - median).abs()).collect();
    let spread = 1.4826 * *deviations.select_nth_unstable_by(mid, f64::total_cmp).1;
    let mean = (time[steps] - time[0]) / steps as f64;
    let mean_off = (mean - period).abs();
    if !(spread > tolerance * period && spread > 3.0 * mean_off) {
        return None;
    }
    let (smallest, largest) = time
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
    let figure = crate::diagnostics::figure;
    Some(format!(
        "the time stamps jitter: their steps spread by {} s (σ, robust; {} % of the period; from {} to {} s) around a mean step of {} s, the rig file's sample period {} s within {} %, which log.sample_tolerance ({tolerance:e} of the period) does not allow. If they are the sampling instants, `estimate --resample linear` interpolates the log onto the period; if they are when each row was written and the drive sampled on its own clock, log the drive's sample counter or its time instead",
        figure(spread),
        figure(100.0 * spread / period),
        figure(smallest),
        figure(largest),
        figure(mean),
        figure(period),
        figure(100.0 * mean_off / period),
    ))
}

/// Unused columns warned about one by one; the rest are counted in one warning (also
/// `estimate`'s unused truth columns).
pub const UNUSED_WARNINGS: usize = 8;

/// The median of the steps between consecutive times, s.
fn median_step(time: &[f64]) -> f64 {
    let mut d: Vec<f64> = time.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return f64::NAN;
    }
    let mid = d.len() / 2;
    *d.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Every column interpolated linearly onto `t_0 + k·period` up to the last time.
fn resample_linear(
    time: &[f64],
    samples: &[MeasuredSample],
    truth: &[Vec<f64>],
    period: f64,
) -> (Vec<f64>, Vec<MeasuredSample>, Vec<Vec<f64>>) {
    let (t0, t_end) = (time[0], time[time.len() - 1]);
    // A tiny allowance so that a last stamp on the grid up to rounding is kept.
    let count = ((t_end - t0) / period * (1.0 + 1e-12)).floor() as usize + 1;
    let mut t_out = Vec::with_capacity(count);
    let mut s_out = Vec::with_capacity(count);
    let mut truth_out: Vec<Vec<f64>> = vec![Vec::with_capacity(count); truth.len()];
    let mut j = 0;
    for k in 0..count {
        let t = t0 + k as f64 * period;
        while j + 2 < time.len() && time[j + 1] < t {
            j += 1;
        }
        let (ta, tb) = (time[j], time[j + 1]);
        let u = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
        let (a, b) = (&samples[j], &samples[j + 1]);
        let lerp = |x: f64, y: f64| x + u * (y - x);
        t_out.push(t);
        s_out.push(MeasuredSample {
            current: lerp(a.current, b.current),
            angle: lerp(a.angle, b.angle),
            velocity: lerp(a.velocity, b.velocity),
        });
        for (out, column) in truth_out.iter_mut().zip(truth) {
            out.push(lerp(column[j], column[j + 1]));
        }
    }
    (t_out, s_out, truth_out)
}

/// A warning when the logged velocity is not on the position's scale: the
/// least-squares ratio of the integrated velocity `T Σ v` to the position's change
/// `θ_k - θ_0` (integrated, so that encoder steps and velocity noise average out
/// instead of biasing it), which is 1 for any correctly scaled pair, names the unit
/// the position would then be in. Nothing is said of a log whose position moves by
/// less than 100 encoder steps (or 0.01 rad).
fn unit_check(samples: &[MeasuredSample], spec: &LogSpec) -> Option<String> {
    if samples.len() < 10 {
        return None;
    }
    let theta0 = samples[0].angle;
    let (mut integral, mut xy, mut yy, mut moved) = (0.0, 0.0, 0.0, 0.0_f64);
    for s in &samples[1..] {
        integral += s.velocity * spec.sample_period;
        let y = s.angle - theta0;
        xy += integral * y;
        yy += y * y;
        moved = moved.max(y.abs());
    }
    let resolution = match spec.encoder {
        Encoder::Counts(_) => 100.0 * spec.encoder.to_rad(),
        _ => 0.01,
    };
    if !(moved > resolution && xy.is_finite()) {
        return None;
    }
    let ratio = xy / yy;
    if (0.8..1.25).contains(&ratio) {
        return None;
    }
    // The position's unit if the velocity is in rad/s: one unit = ratio × the declared one.
    let actual = ratio * spec.encoder.to_rad();
    let named = [("rad", 1.0), ("deg", PI / 180.0), ("rev", TAU)]
        .into_iter()
        .find(|(_, v)| (actual / v - 1.0).abs() < 0.05)
        .map(|(w, _)| format!(": the position looks like {w} (log.position = \"{w}\")"))
        .unwrap_or_else(|| ": check the units of both columns".to_owned());
    Some(format!(
        "the velocity column is {} times the differenced position (log.position = \"{}\"){named}",
        crate::diagnostics::figure(ratio),
        spec.encoder.word()
    ))
}

/// Number of [`lines`] of `text` from line `first` on (a final line end ends the last
/// line, it does not start an empty one).
fn empty_lines_from(text: &str, first: usize) -> usize {
    let pieces = lines(text).count();
    (pieces + 1).saturating_sub(first + usize::from(text.ends_with(['\r', '\n'])))
}

/// Write a log: a comment line, the header, one row per sample. Every number is written in
/// Rust's shortest round-trip form, so reading it back gives the same `f64`s; with
/// [`Encoder::Counts`] the angles (which must be whole multiples of the count) are written
/// as integer counts.
#[allow(clippy::too_many_arguments)] // the log's parts, each its own column group
pub fn write(
    path: &Path,
    comment: &str,
    time: &[f64],
    samples: &[MeasuredSample],
    encoder: Encoder,
    input: Input,
    sensors: &[(&str, &[f64])],
    truth: &[(&str, &[f64])],
) -> anyhow::Result<()> {
    for (q, v) in sensors.iter().chain(truth) {
        anyhow::ensure!(
            v.len() == samples.len(),
            "truth column {q}: {} values for {} samples",
            v.len(),
            samples.len()
        );
    }
    let mut head = String::new();
    for line in comment.lines() {
        let _ = writeln!(head, "# {line}");
    }
    let step = encoder.to_rad();
    // The comment lines, then the table through the csv crate.
    let mut file = crate::files::Atomic::create(path)?;
    std::io::Write::write_all(&mut file, head.as_bytes())?;
    let mut w = csv::Writer::from_writer(file);
    let header: Vec<String> = COLUMNS
        .iter()
        .map(|c| if *c == "current" { input.column() } else { c })
        .map(|c| c.to_owned())
        .chain(sensors.iter().map(|(q, _)| (*q).to_owned()))
        .chain(truth.iter().map(|(q, _)| format!("{TRUTH_PREFIX}{q}")))
        .collect();
    w.write_record(&header)?;
    for (k, (t, m)) in time.iter().zip(samples).enumerate() {
        let position = match encoder {
            Encoder::Counts(_) => {
                let counts = (m.angle / step).round();
                if counts * step != m.angle {
                    anyhow::bail!(
                        "angle {} rad at t = {t} s is not a whole number of encoder counts",
                        m.angle
                    );
                }
                (counts as i64).to_string()
            }
            Encoder::Rad | Encoder::Deg | Encoder::Rev => (m.angle / step).to_string(),
        };
        let row = [
            t.to_string(),
            match input {
                Input::Current => m.current.to_string(),
                Input::Torque { torque_constant } => (m.current * torque_constant).to_string(),
            },
            position,
            m.velocity.to_string(),
        ];
        w.write_record(
            row.into_iter()
                .chain(sensors.iter().map(|(_, v)| v[k].to_string()))
                .chain(truth.iter().map(|(_, v)| v[k].to_string())),
        )?;
    }
    w.into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write {}: {}", path.display(), e.error()))?
        .commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> LogSpec {
        LogSpec {
            memory_bytes: u64::MAX,
            memory_taken: 0,
            row_bytes: 1,
            sample_period: 0.001,
            tolerance: 0.01,
            encoder: Encoder::Counts(4096),
            min_duration: 0.0,
            velocity_required: false,
            resample: Resample::Refuse,
            input: Input::Current,
            sensors: Vec::new(),
        }
    }

    #[test]
    fn a_written_log_reads_back_bit_for_bit() {
        let step = TAU / 4096.0;
        let time: Vec<f64> = (0..50).map(|k| k as f64 * 0.001).collect();
        let angle = |k: usize| (k as f64 * 7.3).floor() * step;
        let samples: Vec<MeasuredSample> = (0..50)
            .map(|k| MeasuredSample {
                current: (k as f64 * 0.37).sin() / 3.0,
                angle: angle(k),
                // A velocity on the position's scale (another would be a warning).
                velocity: if k == 0 {
                    0.0
                } else {
                    (angle(k) - angle(k - 1)) / 0.001 + 1.0 / (k as f64 + 3.0)
                },
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("log.csv");
        write(
            &p,
            "test",
            &time,
            &samples,
            Encoder::Counts(4096),
            Input::Current,
            &[],
            &[],
        )
        .unwrap();
        let (log, warnings) = read(&p, &spec()).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(log.time, time);
        assert_eq!(log.samples, samples);
    }

    /// LF, CRLF and CR-only (old Mac) line ends read the same samples; a CR-only file's
    /// trailing empty lines are counted in CRs.
    #[test]
    fn lf_crlf_and_cr_only_logs_read_the_same() {
        let mut lf = String::from("# a comment\ntime,current,position,velocity\n");
        for k in 0..20 {
            lf.push_str(&format!(
                "{:?},{:?},{k},0\n",
                k as f64 * 0.001,
                k as f64 * 0.1
            ));
        }
        let path = Path::new("log.csv");
        let (want, warnings) = parse(path, &lf, &spec()).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(want.samples.len(), 20);
        for text in [lf.replace('\n', "\r\n"), lf.replace('\n', "\r")] {
            let (got, warnings) = parse(path, &text, &spec()).unwrap();
            assert!(warnings.is_empty(), "{warnings:?}");
            assert_eq!((&got.time, &got.samples), (&want.time, &want.samples));
        }
        // A CR file with one stray LF (an editor's last line) is still read at its CRs.
        let mut mixed = lf.replace('\n', "\r");
        mixed.truncate(mixed.len() - 1);
        mixed.push('\n');
        let (got, _) = parse(path, &mixed, &spec()).unwrap();
        assert_eq!((&got.time, &got.samples), (&want.time, &want.samples));
        // A byte that is not UTF-8 on line 5 of a CR file is said to be on line 5.
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.csv");
        let mut bytes = lf.replace('\n', "\r").into_bytes();
        let at = (0..bytes.len())
            .filter(|&i| bytes[i] == b'\r')
            .nth(3)
            .unwrap();
        bytes.insert(at + 2, 0xff);
        std::fs::write(&file, bytes).unwrap();
        let e = read(&file, &spec()).unwrap_err();
        assert_eq!(e.line, Some(5), "{e}");
        // A ° in Latin-1 in the comment, and UTF-16, are named as such.
        let mut latin1 = lf.clone().into_bytes();
        latin1.splice(3..3, [0xb0u8]);
        std::fs::write(&file, latin1).unwrap();
        let e = read(&file, &spec()).unwrap_err();
        assert!(
            e.line == Some(1) && e.reason.contains("Latin-1") && e.reason.contains("character 4"),
            "{e}"
        );
        let utf16: Vec<u8> = [0xffu8, 0xfe]
            .into_iter()
            .chain(lf.encode_utf16().flat_map(u16::to_le_bytes))
            .collect();
        std::fs::write(&file, utf16).unwrap();
        let e = read(&file, &spec()).unwrap_err();
        assert!(e.reason.contains("UTF-16"), "{e}");
        let (_, warnings) = parse(path, &(lf.replace('\n', "\r") + "\r\r"), &spec()).unwrap();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].message.starts_with("2 trailing"),
            "{warnings:?}"
        );
    }

    /// Whole-count positions read as rev or deg jump by "a revolution" at the first
    /// count: named as counts, not as a single-turn wrap.
    #[test]
    fn counts_read_as_rev_or_deg_are_named_as_counts() {
        let mut t = String::from("time,current,position,velocity\n");
        for k in 0..20 {
            t.push_str(&format!("{:?},0,{},0\n", k as f64 * 0.001, k * 200));
        }
        for encoder in [Encoder::Rev, Encoder::Deg] {
            let spec = LogSpec { encoder, ..spec() };
            let e = parse(Path::new("x.csv"), &t, &spec).unwrap_err();
            assert!(
                e.reason
                    .contains(&format!("counts logged as {}", encoder.word())),
                "{e}"
            );
        }
    }

    #[test]
    fn a_position_whose_unit_disagrees_with_the_velocity_is_named() {
        // A slow sine with its velocity in rad/s, the position in another unit.
        let rows = |unit_scale: f64| -> String {
            let mut t = String::from("time,current,position,velocity\n");
            for k in 0..200 {
                let x = k as f64 * 0.001;
                let angle = 0.3 * (20.0 * x).sin(); // rad
                let velocity = 6.0 * (20.0 * x).cos();
                t.push_str(&format!("{x:?},0,{:?},{velocity:?}\n", angle * unit_scale));
            }
            t
        };
        let spec = |encoder| LogSpec { encoder, ..spec() };
        let deg = rows(180.0 / PI);
        let (_, w) = parse(Path::new("x.csv"), &deg, &spec(Encoder::Rad)).unwrap();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].message.contains("looks like deg"), "{}", w[0]);
        let (log, w) = parse(Path::new("x.csv"), &deg, &spec(Encoder::Deg)).unwrap();
        assert!(w.is_empty(), "{w:?}");
        assert!((log.samples[100].angle - 0.3 * 2.0f64.sin()).abs() < 1e-12);
        let (_, w) = parse(Path::new("x.csv"), &rows(1.0 / TAU), &spec(Encoder::Rad)).unwrap();
        assert!(w[0].message.contains("looks like rev"), "{w:?}");
        // Whole numbers above 1000 declared as rad, no velocity: counts?
        let mut counts = String::from("time,current,position\n");
        for k in 0..50 {
            counts.push_str(&format!("{:?},0,{}\n", k as f64 * 0.001, 2000 + k));
        }
        let (_, w) = parse(Path::new("x.csv"), &counts, &spec(Encoder::Rad)).unwrap();
        assert!(
            w.iter().any(|w| w.message.contains("encoder counts?")),
            "{w:?}"
        );
    }

    #[test]
    fn resampling_interpolates_onto_the_period_and_keeps_a_line_exact() {
        // A ramp in every column on a clock 2 % fast, resampled: exact on the ramp.
        let mut text = String::from("time,current,position,velocity\n");
        for k in 0..100 {
            let t = k as f64 * 0.00098;
            text.push_str(&format!(
                "{t:?},{:?},{:?},{:?}\n",
                2.0 * t,
                3.0 * t,
                4.0 * t
            ));
        }
        let strict = LogSpec {
            encoder: Encoder::Rad,
            ..spec()
        };
        let e = parse(Path::new("x.csv"), &text, &strict).unwrap_err();
        assert!(
            e.reason.contains("time base") && e.reason.contains("-2.00 %"),
            "{e}"
        );
        let linear = LogSpec {
            resample: Resample::Linear,
            ..strict
        };
        let (log, w) = parse(Path::new("x.csv"), &text, &linear).unwrap();
        assert!(
            w[0].message.contains("100 rows") && w[0].message.contains("onto 98 samples"),
            "{w:?}"
        );
        for (k, (t, s)) in log.time.iter().zip(&log.samples).enumerate() {
            assert_eq!(*t, k as f64 * 0.001);
            assert!((s.current - 2.0 * t).abs() < 1e-12 && (s.angle - 3.0 * t).abs() < 1e-12);
            assert!((s.velocity - 4.0 * t).abs() < 1e-12);
        }
    }

    #[test]
    fn without_velocity_the_position_is_differenced_like_the_sensor() {
        let text = "time,current,position\n0,0,0\n0.001,0,2\n0.002,0,5\n";
        let (log, _) = parse(Path::new("x.csv"), text, &spec()).unwrap();
        let step = TAU / 4096.0;
        assert!(log.velocity_differenced);
        assert_eq!(log.samples[0].velocity, 0.0);
        assert_eq!(log.samples[2].velocity, (5.0 * step - 2.0 * step) / 0.001);
    }
}
