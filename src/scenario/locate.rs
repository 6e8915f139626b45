//! Located errors for scenario files: file, line, column, field path, and a
//! "did you mean" for misspelled keys.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// An error in a scenario file, located as precisely as the input allows.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The scenario file.
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub column: Option<usize>,
    /// Characters from `column` the problem spans on its line (the caret's width), when
    /// known.
    pub width: Option<usize>,
    /// Field path such as `plant.chain.inertias_kgm2[2]`, when known.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
    /// A suggestion (e.g. the closest valid key).
    pub hint: Option<String>,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        write!(f, ": ")?;
        if let Some(field) = &self.field {
            write!(f, "{field}: ")?;
        }
        write!(f, "{}", self.message)?;
        if let Some(hint) = &self.hint {
            write!(f, " ({hint})")?;
        }
        Ok(())
    }
}

impl std::error::Error for ScenarioError {}

/// Every independent error found in one file (at least one), in the file's order.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioErrors(pub Vec<ScenarioError>);

impl fmt::Display for ScenarioErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ScenarioErrors {}

impl From<ScenarioError> for ScenarioErrors {
    fn from(e: ScenarioError) -> Self {
        ScenarioErrors(vec![e])
    }
}

/// Deserialize `T` from `text`, reporting every unknown (misspelled) key of the file at
/// once, not only the first: each one's line is blanked and the text read again, up to
/// 50 keys; any other error ends the search and is reported after them, unless it is
/// a misspelled key's consequence (the field it was taken for, or its table, missing),
/// which is the same mistake and is not reported twice.
pub fn from_toml_all<T: serde::de::DeserializeOwned>(
    src: &Source<'_>,
) -> Result<T, ScenarioErrors> {
    // A misspelled section first: its keys would otherwise be read as missing from the
    // section it meant (`[runn]` as `run` without `duration_s`).
    ScenarioErrors::check(unknown_sections::<T>(src))?;
    let mut text = src.text.to_owned();
    let mut errors = Vec::new();
    // The names the unknown keys were taken for and the tables holding them: once such a
    // key is blanked, the field it meant is missing (`[plant.chian]`: no `chain`), and so
    // is its table if it was the table's only key (no `plant`): the same mistake, not a
    // second one.
    let mut meant: Vec<String> = Vec::new();
    for _ in 0..50 {
        match toml::from_str::<T>(&text) {
            Ok(v) if errors.is_empty() => return Ok(v),
            Ok(_) => break,
            Err(e) => {
                // Located in the text as blanked so far (its tables' spans moved with
                // the blanked headers; its offsets did not).
                let located = {
                    let current = DeTable::parse(&text).ok();
                    src.toml_error_in(&e, current.as_ref().or(src.table.as_ref()))
                };
                let unknown = e.message().starts_with("unknown field");
                // Paths in full (`plant.chain`), so that a `chain` missing from another
                // table is still said.
                let within =
                    |table: Option<&str>, name: &str| child_path(table.unwrap_or(""), name);
                let missing = between_backticks(&first_line(e.message()), "missing field `")
                    .map(|m| within(located.field.as_deref(), &m));
                if missing.is_some_and(|m| meant.contains(&m)) {
                    break;
                }
                if unknown && let Some(field) = &located.field {
                    let parts: Vec<&str> = field.split('.').collect();
                    let table = parts[..parts.len().saturating_sub(1)].join(".");
                    if let Some(best) = located
                        .hint
                        .as_deref()
                        .and_then(|h| between_backticks(h, "did you mean `"))
                    {
                        meant.push(within(Some(&table), &best));
                    }
                    // Each table holding the key, from the outermost (`plant`, then
                    // `plant.chain` for a key of `[plant.chain]`).
                    for end in 1..parts.len() {
                        meant.push(parts[..end].join("."));
                    }
                }
                errors.push(located);
                let Some(span) = e.span().filter(|_| unknown) else {
                    break;
                };
                // Blank the key's line (keeping every byte offset), then look again.
                let start = text[..span.start].rfind('\n').map_or(0, |i| i + 1);
                let mut end = text[span.start..]
                    .find('\n')
                    .map_or(text.len(), |i| span.start + i);
                if text[start..end].trim_start().starts_with('[') {
                    // A misspelled table: its keys go with it, or they would be read as
                    // the previous table's.
                    let mut at = end;
                    while at < text.len() {
                        let next = text[at + 1..].find('\n').map_or(text.len(), |i| at + 1 + i);
                        if text[at + 1..next].trim_start().starts_with('[') {
                            break;
                        }
                        at = next;
                    }
                    end = at;
                }
                let blank: String = text[start..end]
                    .chars()
                    .map(|c| match c {
                        '\n' | '\r' => c.to_string(),
                        _ => " ".repeat(c.len_utf8()),
                    })
                    .collect();
                text.replace_range(start..end, &blank);
                if DeTable::parse(&text).is_err() {
                    // The key's value spans lines: the rest cannot be read apart from it.
                    break;
                }
            }
        }
    }
    // The loop leaves with at least one error; the fallback only keeps this total.
    Err(ScenarioErrors::check(errors).err().unwrap_or_else(|| {
        ScenarioErrors(vec![src.error_at(
            None,
            None,
            "the file could not be read",
            None,
        )])
    }))
}

/// The file's top-level keys (its sections) that `T` does not have, each located at its
/// key with the closest known name: each key is tried alone, as an empty table, where the
/// only error `T` can give first is that the field is unknown.
fn unknown_sections<T: serde::de::DeserializeOwned>(src: &Source<'_>) -> Vec<ScenarioError> {
    let Some(table) = &src.table else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (key, _) in table.get_ref().iter() {
        let name: &str = key.get_ref();
        let quoted = name.replace('\\', "\\\\").replace('"', "\\\"");
        let Err(e) = toml::from_str::<T>(&format!("[\"{quoted}\"]\n")) else {
            continue;
        };
        let message = first_line(e.message());
        if between_backticks(&message, "unknown field `").as_deref() != Some(name) {
            continue;
        }
        let candidates = expected_list(&message);
        // A rig file given where a scenario goes, or the other way round.
        let other_kind = match name {
            "rig" if candidates.iter().any(|c| c == "scenario") => Some(
                "this is a rig file (measured logs): `flexsense estimate --rig FILE --run LOG.csv`",
            ),
            "scenario" if candidates.iter().any(|c| c == "rig") => Some(
                "this is a scenario (a simulated run): `flexsense run FILE`, `check` or `validate`",
            ),
            _ => None,
        };
        let hint = other_kind
            .map(str::to_owned)
            .or_else(|| closest(name, &candidates).map(|best| format!("did you mean `{best}`?")))
            .or_else(|| {
                (!candidates.is_empty())
                    .then(|| format!("valid sections: {}", candidates.join(", ")))
            });
        let error = src.error_at(
            Some(key.span()),
            Some(name.to_owned()),
            format!("unknown section `{name}`"),
            hint,
        );
        if other_kind.is_some() {
            // The whole file is the other kind: its other sections say nothing more.
            return vec![error];
        }
        out.push(error);
    }
    out
}

impl ScenarioErrors {
    /// `Ok(())` without errors, else all of them, sorted by line.
    pub fn check(mut errors: Vec<ScenarioError>) -> Result<(), ScenarioErrors> {
        if errors.is_empty() {
            return Ok(());
        }
        errors.sort_by_key(|e| (e.line.unwrap_or(usize::MAX), e.column.unwrap_or(0)));
        errors.dedup();
        Err(ScenarioErrors(errors))
    }
}

/// The source text of a scenario with its parsed, spanned table, for locating paths.
pub struct Source<'a> {
    /// File path, for messages.
    pub file: &'a Path,
    /// The text.
    pub text: &'a str,
    /// Parsed table with spans.
    pub table: Option<Spanned<DeTable<'a>>>,
}

impl<'a> Source<'a> {
    /// Parse `text` for locating (syntax errors are reported by [`Self::syntax_error`]).
    pub fn new(file: &'a Path, text: &'a str) -> Self {
        let table = DeTable::parse(text).ok();
        Self { file, text, table }
    }

    /// The first TOML syntax error, located.
    pub fn syntax_error(&self) -> Option<ScenarioError> {
        match DeTable::parse(self.text) {
            Ok(_) => None,
            Err(e) => Some(self.error_at(e.span(), None, first_line(e.message()), None)),
        }
    }

    /// An error at a byte span, with an optional field path.
    pub fn error_at(
        &self,
        span: Option<Range<usize>>,
        field: Option<String>,
        message: impl Into<String>,
        hint: Option<String>,
    ) -> ScenarioError {
        let (line, column, width) = match span {
            Some(s) => {
                let (l, c) = line_col(self.text, s.start);
                let start = s.start.min(self.text.len());
                let line_end = self.text[start..]
                    .find('\n')
                    .map_or(self.text.len(), |i| start + i);
                let end = s.end.clamp(start, line_end);
                let width = self.text.get(start..end).map(|t| t.chars().count());
                (Some(l), Some(c), width)
            }
            None => (None, None, None),
        };
        ScenarioError {
            file: self.file.to_path_buf(),
            line,
            column,
            width,
            field,
            message: message.into(),
            hint,
        }
    }

    /// An error about the field at `path` (e.g. `plant.chain.inertias_kgm2[2]`), located at
    /// that field's value when it is in the file, else at its closest present parent.
    pub fn field_error(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        let span = self.table.as_ref().and_then(|t| locate(t, path));
        self.error_at(span, Some(path.to_owned()), message, None)
    }

    /// Convert a serde/toml deserialization error: locate it, name the field path, and
    /// suggest the closest key for an unknown field.
    pub fn from_toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        self.toml_error_in(e, self.table.as_ref())
    }

    /// [`Source::from_toml_error`] for an error of `text` as `table` parsed it: a text
    /// with lines blanked ([`from_toml_all`]) keeps every offset, but a table without a
    /// header of its own starts at its first remaining subtable.
    fn toml_error_in(
        &self,
        e: &toml::de::Error,
        table: Option<&Spanned<DeTable<'_>>>,
    ) -> ScenarioError {
        let message = first_line(e.message());
        let span = e.span();
        let mut field = match (table, &span) {
            // A missing field's span is its table's: name that table, not a subtable
            // that starts where it does (`[model.actuator]` is where `model` starts);
            // the document's own span is empty (a top-level field: no table).
            (Some(t), Some(s)) if message.starts_with("missing field") => {
                if s.is_empty() {
                    None
                } else {
                    path_of_span(t, s).or_else(|| path_at(t, s.start))
                }
            }
            (Some(t), Some(s)) => path_at(t, s.start),
            _ => None,
        };
        let mut hint = None;
        if let Some(unknown) = between_backticks(&message, "unknown field `") {
            let candidates = expected_list(&message);
            if let Some(best) = closest(&unknown, &candidates) {
                hint = Some(format!("did you mean `{best}`?"));
            } else if !candidates.is_empty() {
                hint = Some(format!("valid fields: {}", candidates.join(", ")));
            }
            // The span points at the unknown key itself; name its parent table.
            if let Some(f) = &field
                && f.ends_with(&unknown)
            {
                let parent = f[..f.len() - unknown.len()].trim_end_matches('.');
                field = Some(if parent.is_empty() {
                    unknown.clone()
                } else {
                    format!("{parent}.{unknown}")
                });
            }
        } else if let Some(variant) = between_backticks(&message, "unknown variant `") {
            let candidates = expected_list(&message);
            if let Some(best) = closest(&variant, &candidates) {
                hint = Some(format!("did you mean `{best}`?"));
            }
        }
        let message = if message.starts_with("data did not match any variant of untagged enum") {
            untagged_explanation(&message, field.as_deref())
        } else {
            message
        };
        self.error_at(span, field, message, hint)
    }
}

fn untagged_explanation(message: &str, field: Option<&str>) -> String {
    let what = message.rsplit(' ').next().unwrap_or("");
    let expect = match what {
        "PerLink" => "expected one number (uniform) or a list with one number per link",
        "SubstepsChoice" => "expected \"auto\" or a positive integer",
        "AnchorSpec" => {
            "expected \"nominal\", \"truth\" (scenarios only), or a table with torque_constant_nm_per_a or inertia_kgm2"
        }
        "KnownChain" => {
            "expected \"prior\" (the model's k and B), \"truth\" (scenarios only), or a table with both stiffness_nm_per_rad and damping_nms_per_rad"
        }
        "Field" => {
            // A model value, or (scenarios only) "truth": what the value is depends on
            // the field.
            let last = field.and_then(|f| f.rsplit('.').next()).unwrap_or("");
            return format!(
                "invalid value: expected {}, or (in a scenario) \"truth\"",
                match last {
                    "pole_pairs" => "a positive whole number",
                    "encoder_counts_per_rev" => "a whole number: 0 (none) or at least 2",
                    "encoder_mass" => "a whole number (0: the motor)",
                    "inertias_kgm2" | "gear_ratios" => "a list of numbers",
                    "basis" =>
                        "a list of basis terms (\"current\", \"velocity\", \"ripple:6\", ...)",
                    "velocity" => "\"backward_difference\" or \"instantaneous\"",
                    "current" => "\"zero_order_hold\" or \"sampled\"",
                    l if l.ends_with("_per_rad") =>
                        "one number (uniform) or a list with one number per link",
                    _ => "a number",
                }
            );
        }
        "TorqueModelSpec" => {
            "expected \"constant_rate\", \"random_walk\", \"harmonic_detect\" or { harmonic_rad_per_s = .. }"
        }
        "FullbandGuess" => {
            "expected \"chain\" or a table with stiffness_nm_per_rad and damping_nms_per_rad"
        }
        _ => "value has the wrong shape",
    };
    match field {
        Some(_) | None => format!("invalid value: {expect}"),
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").trim().to_owned()
}

fn between_backticks(message: &str, prefix: &str) -> Option<String> {
    let rest = &message[message.find(prefix)? + prefix.len()..];
    Some(rest[..rest.find('`')?].to_owned())
}

/// Parse serde's "expected one of `a`, `b`" / "expected `a`" list.
fn expected_list(message: &str) -> Vec<String> {
    let Some(pos) = message.find("expected") else {
        return Vec::new();
    };
    message[pos..]
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_owned)
        .collect()
}

/// The closest candidate to `typed` by normalized Damerau-Levenshtein similarity, if close enough.
pub fn closest(typed: &str, candidates: &[String]) -> Option<String> {
    // Case does not make a name far: `TIME` is `time`.
    let typed = typed.to_lowercase();
    candidates
        .iter()
        .map(|c| {
            let lower = c.to_lowercase();
            let mut score = strsim::normalized_damerau_levenshtein(&typed, &lower);
            if lower.starts_with(&typed) || typed.starts_with(lower.as_str()) {
                score = score.max(0.8);
            }
            (score, c)
        })
        .filter(|(s, _)| *s >= 0.5)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.clone())
}

/// 1-based (line, column) of a byte offset; columns count characters.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[line_start..].chars().count() + 1)
}

enum Step<'p> {
    Key(&'p str),
    Index(usize),
}

fn parse_path(path: &str) -> Vec<Step<'_>> {
    let mut steps = Vec::new();
    let mut rest = path;
    while !rest.is_empty() {
        rest = rest.strip_prefix('.').unwrap_or(rest);
        // A quoted key (`expect."external_torque.paper.nrmse"`) may hold dots.
        if let Some(q) = rest.strip_prefix('"') {
            let end = q.find('"').unwrap_or(q.len());
            steps.push(Step::Key(&q[..end]));
            rest = q.get(end + 1..).unwrap_or("");
        } else {
            let end = rest.find(['.', '[']).unwrap_or(rest.len());
            if end > 0 {
                steps.push(Step::Key(&rest[..end]));
            }
            rest = &rest[end..];
        }
        while let Some(inner) = rest.strip_prefix('[') {
            let close = inner.find(']').unwrap_or(inner.len());
            if let Ok(i) = inner[..close].parse() {
                steps.push(Step::Index(i));
            }
            rest = inner.get(close + 1..).unwrap_or("");
        }
    }
    steps
}

/// Span of the value at `path`, or of the deepest parent present.
fn locate(root: &Spanned<DeTable<'_>>, path: &str) -> Option<Range<usize>> {
    let mut best = None;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut array: Option<&toml::de::DeArray<'_>> = None;
    for step in parse_path(path) {
        let value: &Spanned<DeValue<'_>> = match step {
            // A step into a scalar (an index into a uniform value) stops at the scalar.
            Step::Key(k) => {
                let Some(t) = table else { return best };
                match t.iter().find(|(key, _)| key.get_ref().as_ref() == k) {
                    Some((key, v)) => {
                        best = Some(if v.span().start < v.span().end {
                            v.span()
                        } else {
                            key.span()
                        });
                        v
                    }
                    None => return best,
                }
            }
            Step::Index(i) => {
                let Some(a) = array else { return best };
                match a.get(i) {
                    Some(v) => {
                        best = Some(v.span());
                        v
                    }
                    None => return best,
                }
            }
        };
        table = None;
        array = None;
        match value.get_ref() {
            DeValue::Table(t) => table = Some(t),
            DeValue::Array(a) => array = Some(a),
            _ => {}
        }
    }
    best
}

/// The path of key `name` in the table at `prefix` (`""`: the document).
fn child_path(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_owned()
    } else {
        format!("{prefix}.{name}")
    }
}

/// The shallowest table whose span is exactly `span`: the table a missing field's
/// error points at (a table and its first subtable can share a span; an array of
/// tables shares its first element's, and the element is named, with its index).
fn path_of_span(root: &Spanned<DeTable<'_>>, span: &std::ops::Range<usize>) -> Option<String> {
    // The tables of `t` by level: (path, table), breadth first.
    let mut level: Vec<(String, &DeTable<'_>)> = vec![(String::new(), root.get_ref())];
    while !level.is_empty() {
        let mut next = Vec::new();
        for (prefix, t) in level {
            for (key, value) in t.iter() {
                let path = child_path(&prefix, key.get_ref().as_ref());
                match value.get_ref() {
                    DeValue::Table(inner) => {
                        if value.span() == *span {
                            return Some(path);
                        }
                        next.push((path, inner));
                    }
                    DeValue::Array(items) => {
                        for (i, item) in items.iter().enumerate() {
                            if let DeValue::Table(inner) = item.get_ref() {
                                let path = format!("{path}[{i}]");
                                if item.span() == *span {
                                    return Some(path);
                                }
                                next.push((path, inner));
                            }
                        }
                    }
                    _ => {}
                }
            }
        }
        level = next;
    }
    None
}

/// The field path of the innermost key or value whose span contains `offset`.
fn path_at(root: &Spanned<DeTable<'_>>, offset: usize) -> Option<String> {
    fn walk_table(t: &DeTable<'_>, offset: usize, prefix: &str, out: &mut Option<String>) {
        for (key, value) in t.iter() {
            let path = child_path(prefix, key.get_ref().as_ref());
            if key.span().contains(&offset) {
                *out = Some(path.clone());
            }
            walk_value(value, offset, &path, out);
        }
    }
    fn walk_value(v: &Spanned<DeValue<'_>>, offset: usize, path: &str, out: &mut Option<String>) {
        let span = v.span();
        let inside = span.contains(&offset) || (span.start == span.end && span.start == offset);
        if inside {
            *out = Some(path.to_owned());
        }
        match v.get_ref() {
            DeValue::Table(t) => walk_table(t, offset, path, out),
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    walk_value(item, offset, &format!("{path}[{i}]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = None;
    walk_table(root.get_ref(), offset, "", &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn closest_ignores_case() {
        let c = vec![
            "time".to_owned(),
            "current".to_owned(),
            "position".to_owned(),
        ];
        assert_eq!(closest("TIME", &c).as_deref(), Some("time"));
        assert_eq!(closest("Current", &c).as_deref(), Some("current"));
        assert_eq!(closest("VOLTAGE", &c), None);
    }

    #[test]
    fn closest_suggests_near_misses_only() {
        let c = vec![
            "inertias_kgm2".to_owned(),
            "stiffness_nm_per_rad".to_owned(),
        ];
        assert_eq!(
            closest("inertia_kgm2", &c).as_deref(),
            Some("inertias_kgm2")
        );
        assert_eq!(closest("zzz", &c), None);
    }

    #[test]
    fn locate_finds_array_elements() {
        let text = "[plant.chain]\ninertias_kgm2 = [1.0, -2.0]\n";
        let src = Source::new(Path::new("x.toml"), text);
        let e = src.field_error("plant.chain.inertias_kgm2[1]", "must be > 0");
        assert_eq!((e.line, e.column), (Some(2), Some(23)));
    }
}
