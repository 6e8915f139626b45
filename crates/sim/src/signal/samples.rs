//! Sampled signals and their CSV reader.

use std::path::Path;
use std::sync::Arc;

use super::SignalError;

/// A sampled signal `(t_i, v_i)`: strictly increasing finite times (s), finite values.
///
/// Evaluated by linear interpolation, holding `v_0` before `t_0` and the last
/// value after the last time. Clones share the data.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledSignal {
    times: Arc<[f64]>,
    values: Arc<[f64]>,
}

impl SampledSignal {
    /// From times (s, finite, strictly increasing) and finite values of the same, non-zero
    /// length, each at most [`super::MAX_MAGNITUDE`] in magnitude.
    pub fn new(times: Vec<f64>, values: Vec<f64>) -> Result<Self, SignalError> {
        if times.len() != values.len() {
            return Err(SignalError::SampleLengthMismatch {
                times: times.len(),
                values: values.len(),
            });
        }
        if times.is_empty() {
            return Err(SignalError::NoSamples);
        }
        for (index, (&t, &v)) in times.iter().zip(&values).enumerate() {
            if !(t.is_finite() && t.abs() <= super::MAX_MAGNITUDE) {
                return Err(SignalError::NonFiniteSample {
                    index,
                    what: "time",
                    value: t,
                });
            }
            if !(v.is_finite() && v.abs() <= super::MAX_MAGNITUDE) {
                return Err(SignalError::NonFiniteSample {
                    index,
                    what: "value",
                    value: v,
                });
            }
            if index > 0 && t <= times[index - 1] {
                return Err(SignalError::NonMonotonicTime {
                    index,
                    previous: times[index - 1],
                    time: t,
                });
            }
        }
        Ok(Self {
            times: times.into(),
            values: values.into(),
        })
    }

    /// Reads two numeric columns of a CSV file with a header line.
    ///
    /// Fields are separated by commas (or, when the header has none, by semicolons or
    /// tabs) and trimmed; names and fields may be double-quoted (`"time"`). Lines end
    /// in `\n`, `\r\n` or a lone `\r`; a UTF-8 byte-order mark is skipped. Empty lines
    /// and lines starting with `#` are skipped. Errors name the file, the line (1-based) and the column (name
    /// and 1-based number), e.g. `inputs.csv:17: column 2 `current`: `abc` is not a number`.
    pub fn from_csv(
        path: &Path,
        time_column: &str,
        value_column: &str,
    ) -> Result<Self, SignalError> {
        let text = std::fs::read_to_string(path).map_err(|source| SignalError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse_csv(&text, path, time_column, value_column)
    }

    /// [`from_csv`](Self::from_csv) on text already read; `path` only names the source in errors.
    pub fn parse_csv(
        text: &str,
        path: &Path,
        time_column: &str,
        value_column: &str,
    ) -> Result<Self, SignalError> {
        // A spreadsheet's byte-order mark; line ends LF, CRLF or an old Mac's lone CR, in
        // any mix (each one line).
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let text: std::borrow::Cow<'_, str> = if text.contains('\r') {
            text.replace("\r\n", "\n").replace('\r', "\n").into()
        } else {
            text.into()
        };
        // A line keeps its leading tabs: a tab-separated file's first cell may be empty
        // (a table's unnamed index column), and the fields are trimmed one by one.
        let mut lines = text
            .split('\n')
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_matches(' ')))
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim().starts_with('#'));
        let Some((header_line, header)) = lines.next() else {
            return Err(SignalError::CsvEmpty {
                path: path.to_owned(),
                what: "no header line",
            });
        };
        // The separator the header uses most outside quotes: a comma, a semicolon or a
        // tab (a comma on a tie).
        let outside_quotes = |c: char| {
            let mut quoted = false;
            header
                .chars()
                .filter(|&h| {
                    if h == '"' {
                        quoted = !quoted;
                    }
                    h == c && !quoted
                })
                .count()
        };
        let separator = [',', ';', '\t']
            .into_iter()
            .map(|c| (outside_quotes(c), c))
            .filter(|&(count, _)| count > 0)
            .max_by_key(|&(count, c)| (count, c == ','))
            .map_or(',', |(_, c)| c);
        let names: Vec<&str> = header.split(separator).map(unquote).collect();
        let find = |column: &str| {
            names
                .iter()
                .position(|n| *n == column)
                .ok_or_else(|| SignalError::CsvMissingColumn {
                    path: path.to_owned(),
                    line: header_line,
                    column: column.to_owned(),
                    // Column names are listed only when they look like names: an error never
                    // echoes a line of some other kind of file.
                    available: if (2..=32).contains(&names.len())
                        && names.iter().all(|n| {
                            n.len() <= 32
                                && n.chars()
                                    .all(|c| c.is_ascii_alphanumeric() || "_-. []/".contains(c))
                        }) {
                        format!("columns: {}", names.join(", "))
                    } else {
                        format!(
                            "a header of {} cell(s) that do not read as column names: is this a CSV file with a time and a value column?",
                            names.len()
                        )
                    },
                })
        };
        let columns = [
            (find(time_column)?, time_column),
            (find(value_column)?, value_column),
        ];
        let (mut times, mut values) = (Vec::new(), Vec::new());
        for (line, row) in lines {
            let fields: Vec<&str> = row.split(separator).map(unquote).collect();
            let mut parsed = [0.0; 2];
            for (slot, &(index, column)) in parsed.iter_mut().zip(&columns) {
                let Some(text) = fields.get(index) else {
                    return Err(SignalError::CsvMissingField {
                        path: path.to_owned(),
                        line,
                        column: column.to_owned(),
                        number: index + 1,
                        fields: fields.len(),
                    });
                };
                *slot = text
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && v.abs() <= super::MAX_MAGNITUDE)
                    .ok_or_else(|| SignalError::CsvBadNumber {
                        path: path.to_owned(),
                        line,
                        column: column.to_owned(),
                        number: index + 1,
                        text: (*text).to_owned(),
                    })?;
            }
            if let Some(&previous) = times.last()
                && parsed[0] <= previous
            {
                return Err(SignalError::CsvNonMonotonicTime {
                    path: path.to_owned(),
                    line,
                    column: time_column.to_owned(),
                    number: columns[0].0 + 1,
                    previous,
                    time: parsed[0],
                });
            }
            times.push(parsed[0]);
            values.push(parsed[1]);
        }
        if times.is_empty() {
            return Err(SignalError::CsvEmpty {
                path: path.to_owned(),
                what: "no data rows",
            });
        }
        Ok(Self {
            times: times.into(),
            values: values.into(),
        })
    }

    /// The sample times, s.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The sample values.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The interpolated value at time `t` (s).
    pub fn value_at(&self, t: f64) -> f64 {
        let mut cursor = self.times.partition_point(|&ti| ti <= t).saturating_sub(1);
        self.value_at_from(t, &mut cursor)
    }

    /// The value at `t`, starting the search at `*cursor` (amortised O(1) for increasing `t`).
    pub(super) fn value_at_from(&self, t: f64, cursor: &mut usize) -> f64 {
        let (times, values) = (&*self.times, &*self.values);
        let last = times.len() - 1;
        if t <= times[0] {
            *cursor = 0;
            return values[0];
        }
        if t >= times[last] {
            *cursor = last;
            return values[last];
        }
        let mut i = (*cursor).min(last - 1);
        while times[i] > t {
            i -= 1;
        }
        while times[i + 1] <= t {
            i += 1;
        }
        *cursor = i;
        let s = (t - times[i]) / (times[i + 1] - times[i]);
        values[i] + s * (values[i + 1] - values[i])
    }
}

fn unquote(field: &str) -> &str {
    let field = field.trim();
    field
        .strip_prefix('"')
        .and_then(|f| f.strip_suffix('"'))
        .unwrap_or(field)
        .trim()
}
