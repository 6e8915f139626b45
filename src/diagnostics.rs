//! Errors as a person reads them: a scenario, rig or log error is drawn with its file,
//! line and column, the offending source line and a caret under the span, and its hint
//! (rendered by [`annotate_snippets`], the renderer of rustc's own diagnostics); colour
//! only when asked for (a terminal). Every error of a file that [`ScenarioErrors`]
//! carries is drawn, one after the other. Other errors print as the chain of their
//! causes.
//!
//! The source line is read back from the file when the error is drawn, at most
//! [`MAX_SHOWN`] characters of it around the span, so an error never echoes more of a
//! file than the offending line.

use std::io::Read;
use std::ops::Range;
use std::path::Path;

use annotate_snippets::{Level, Renderer, Snippet};

use crate::logs::LogError;
use crate::scenario::locate::{ScenarioError, ScenarioErrors};

/// Most characters of a source line shown.
pub const MAX_SHOWN: usize = 160;

/// Every located error of `e`'s chain, drawn; or `error: <the chain>` when none is.
pub fn render(e: &anyhow::Error, color: bool) -> String {
    let renderer = if color {
        Renderer::styled()
    } else {
        Renderer::plain()
    };
    // The contexts above the located error (e.g. "x.toml: the run failed").
    let mut context = Vec::new();
    for cause in e.chain() {
        if let Some(all) = cause.downcast_ref::<ScenarioErrors>() {
            return render_all(&all.0, &context, &renderer);
        }
        if let Some(one) = cause.downcast_ref::<ScenarioError>() {
            return render_all(std::slice::from_ref(one), &context, &renderer);
        }
        if let Some(log) = cause.downcast_ref::<LogError>() {
            let title = match &log.column {
                Some(c) if !c.is_empty() => format!("column `{c}`: {}", log.reason),
                _ => log.reason.clone(),
            };
            let place = log
                .line
                .and_then(|l| log_excerpt(&log.file, l, log.column.as_deref()));
            return draw(
                &renderer, &title, &log.file, log.line, place, None, &context,
            );
        }
        context.push(cause.to_string());
    }
    let plain = format!("{e:#}");
    let message = Level::Error.title(&plain);
    renderer.render(message).to_string()
}

fn render_all(errors: &[ScenarioError], context: &[String], renderer: &Renderer) -> String {
    let mut out: Vec<String> = errors
        .iter()
        .map(|e| {
            let title = match &e.field {
                Some(f) => format!("{f}: {}", e.message),
                None => e.message.clone(),
            };
            let place = e.line.and_then(|l| {
                scenario_excerpt(&e.file, l, e.column.unwrap_or(1), e.width.unwrap_or(1))
            });
            draw(
                renderer,
                &title,
                &e.file,
                e.line,
                place,
                e.hint.as_deref(),
                context,
            )
        })
        .collect();
    if errors.len() > 1 {
        out.push(format!(
            "{} problems in {}",
            errors.len(),
            errors[0].file.display()
        ));
    }
    out.join("\n\n")
}

/// One line of a file around a span: the text shown and the span's byte range in it.
struct Excerpt {
    text: String,
    span: Range<usize>,
}

fn draw(
    renderer: &Renderer,
    title: &str,
    file: &Path,
    line: Option<usize>,
    place: Option<Excerpt>,
    hint: Option<&str>,
    context: &[String],
) -> String {
    let origin = file.display().to_string();
    let notes: Vec<String> = context.iter().map(|c| format!("while: {c}")).collect();
    let mut message = Level::Error.title(title);
    let located;
    match (&place, line) {
        (Some(p), Some(l)) => {
            message = message.snippet(
                Snippet::source(&p.text)
                    .line_start(l)
                    .origin(&origin)
                    .annotation(Level::Error.span(p.span.clone())),
            );
        }
        _ => {
            located = match line {
                Some(l) => format!("in {origin}, line {l}"),
                None => format!("in {origin}"),
            };
            message = message.footer(Level::Note.title(&located));
        }
    }
    if let Some(h) = hint {
        message = message.footer(Level::Help.title(h));
    }
    for n in &notes {
        message = message.footer(Level::Note.title(n));
    }
    renderer.render(message).to_string()
}

/// The start of `file` (at most 64 MiB of it) as text, invalid UTF-8 replaced.
fn read_start(file: &Path) -> Option<String> {
    const MAX_READ: u64 = 64 << 20;
    let f = std::fs::File::open(file).ok()?;
    let mut bytes = Vec::new();
    f.take(MAX_READ).read_to_end(&mut bytes).ok()?;
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

/// Line `line` (1-based) of a scenario: TOML lines end in LF (a CR before it is dropped).
fn read_line(file: &Path, line: usize) -> Option<String> {
    let text = read_start(file)?;
    let l = text.split('\n').nth(line.checked_sub(1)?)?;
    Some(l.trim_end_matches('\r').to_owned())
}

/// The window of at most [`MAX_SHOWN`] characters of `text` around characters
/// `start..start + width` (0-based), as an excerpt with a byte span. A tab is shown as
/// a space and every other control character (an escape sequence's ESC, a NUL, a
/// binary file's bytes) as U+FFFD, one for one, so a line never drives the terminal it
/// is printed on.
fn window(text: &str, start: usize, width: usize) -> Excerpt {
    let chars: Vec<char> = text
        .chars()
        .map(|c| match c {
            '\t' => ' ',
            c if c.is_control() => '\u{fffd}',
            c => c,
        })
        .collect();
    let start = start.min(chars.len());
    let width = width.clamp(1, MAX_SHOWN);
    let from = start.saturating_sub(MAX_SHOWN / 3);
    let to = (from + MAX_SHOWN).min(chars.len());
    let shown: String = chars[from..to].iter().collect();
    let byte = |c: usize| -> usize {
        chars[from..from + c.min(to - from)]
            .iter()
            .map(|ch| ch.len_utf8())
            .sum()
    };
    let a = byte(start - from);
    let b = byte(start - from + width).max(a);
    let (text, span) = if b == a {
        // A span past the end of the line: a caret after its last character.
        (format!("{shown} "), a..a + 1)
    } else {
        (shown, a..b)
    };
    Excerpt { text, span }
}

fn scenario_excerpt(file: &Path, line: usize, column: usize, width: usize) -> Option<Excerpt> {
    let text = read_line(file, line)?;
    Some(window(&text, column.saturating_sub(1), width))
}

/// A dimensionless figure (a gain, a ratio) for a message: four decimals, or four
/// significant digits in exponent form from 10⁴ up and below 10⁻³.
pub fn figure(x: f64) -> String {
    if x.abs() >= 1e4 || (x != 0.0 && x.abs() < 1e-3) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// The cell of `column` on `line` of a log (the whole line when the column is unknown).
fn log_excerpt(file: &Path, line: usize, column: Option<&str>) -> Option<Excerpt> {
    // A log's lines end as the log reader splits them (LF, CRLF or a lone CR).
    let contents = read_start(file)?;
    let text = crate::logs::lines(&contents).nth(line.checked_sub(1)?)?;
    let whole = window(text, 0, text.chars().count());
    let Some(column) = column else {
        return Some(whole);
    };
    // The header: the first line that is neither blank nor a comment.
    let header = crate::logs::lines(&contents).take(line).find(|h| {
        let t = h.trim();
        !t.is_empty() && !t.starts_with('#')
    })?;
    let separator = crate::logs::separator(header);
    let Some(index) = header
        .split(separator)
        .position(|c| crate::logs::cell_text(c) == column)
    else {
        return Some(whole);
    };
    let mut start = 0;
    for (i, cell) in text.split(separator).enumerate() {
        let n = cell.chars().count();
        if i == index {
            return Some(window(text, start, n));
        }
        start += n + 1;
    }
    Some(whole)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error(file: &Path, line: usize, column: usize, width: usize) -> ScenarioError {
        ScenarioError {
            file: file.to_path_buf(),
            line: Some(line),
            column: Some(column),
            width: Some(width),
            field: Some("plant.chain.inertias_kgm2[1]".into()),
            message: "must be a finite number > 0, got -5e-4".into(),
            hint: Some("did you mean `5e-4`?".into()),
        }
    }

    #[test]
    fn a_scenario_error_shows_its_line_and_a_caret_under_the_span() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("s.toml");
        std::fs::write(&f, "[plant.chain]\ninertias_kgm2 = [5e-4, -5e-4]\n").unwrap();
        let e = anyhow::Error::new(error(&f, 2, 24, 5));
        let s = render(&e, false);
        assert!(
            s.contains("error: plant.chain.inertias_kgm2[1]: must be"),
            "{s}"
        );
        assert!(s.contains("inertias_kgm2 = [5e-4, -5e-4]"), "{s}");
        assert!(s.contains(&format!("{}:2:24", f.display())), "{s}");
        // The caret line: five carets under `-5e-4`.
        let source = s.lines().find(|l| l.contains("inertias_kgm2 =")).unwrap();
        let carets = s.lines().find(|l| l.contains("^^^^^")).unwrap();
        let at = |l: &str, pat: &str| l.find(pat).unwrap();
        assert_eq!(at(carets, "^"), at(source, "-5e-4"), "{s}");
        assert!(!carets.contains("^^^^^^"), "{s}");
        assert!(s.contains("help: did you mean"), "{s}");
        assert!(!s.contains('\u{1b}'), "plain: no escape codes\n{s}");
        assert!(render(&e, true).contains('\u{1b}'), "styled: colour");
    }

    #[test]
    fn every_error_of_a_file_is_drawn_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("s.toml");
        std::fs::write(&f, "a = 1\nb = 2\n").unwrap();
        let all = ScenarioErrors(vec![error(&f, 1, 5, 1), error(&f, 2, 5, 1)]);
        let s = render(&anyhow::Error::new(all), false);
        assert!(s.contains("a = 1") && s.contains("b = 2"), "{s}");
        assert!(s.contains("2 problems in"), "{s}");
    }

    /// An empty header cell (what the log reader reports for `time,current,,velocity`):
    /// one caret at that cell, not under the whole header, and no "column ``" title.
    #[test]
    fn an_empty_header_cell_gets_its_own_caret() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("run.csv");
        std::fs::write(
            &f,
            "time,current,,velocity
0,0.1,0,0
",
        )
        .unwrap();
        let log = crate::logs::read(
            &f,
            &crate::logs::LogSpec {
                memory_bytes: u64::MAX,
                memory_taken: 0,
                row_bytes: 1,
                sample_period: 1e-3,
                tolerance: 0.01,
                encoder: crate::logs::Encoder::Counts(65536),
                min_duration: 0.0,
                velocity_required: false,
                resample: crate::logs::Resample::Refuse,
                input: crate::logs::Input::Current,
                sensors: Vec::new(),
            },
        );
        let e = anyhow::Error::new(log.expect_err("an empty header cell"));
        let s = render(&e, false);
        assert!(
            s.contains("header cell 3 is empty") && !s.contains("column ``"),
            "{s}"
        );
        let source = s
            .lines()
            .find(|l| l.contains("time,current,,velocity"))
            .unwrap();
        let carets = s.lines().find(|l| l.trim_end().ends_with('^')).unwrap();
        assert_eq!(carets.matches('^').count(), 1, "{s}");
        assert_eq!(carets.find('^'), source.find(",,").map(|i| i + 1), "{s}");
    }

    #[test]
    fn a_log_error_underlines_the_cell_of_its_column() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("run.csv");
        std::fs::write(&f, "# c\ntime,current,position\n0,0.1,0\n0.001,abc,0\n").unwrap();
        let e = anyhow::Error::new(LogError {
            file: f.clone(),
            line: Some(4),
            column: Some("current".into()),
            reason: "not a number".into(),
        });
        let s = render(&e, false);
        let source = s.lines().find(|l| l.contains("0.001,abc,0")).unwrap();
        let carets = s.lines().find(|l| l.contains("^^^")).unwrap();
        assert_eq!(carets.find('^'), source.find("abc"), "{s}");
        // On a semicolon-separated log with a quoted header, the same cell.
        std::fs::write(
            &f,
            "# c\n\"time\";\"current\";\"position\"\n0;0,1;0\n0,001;abc;0\n",
        )
        .unwrap();
        let s = render(&e, false);
        let source = s.lines().find(|l| l.contains("0,001;abc;0")).unwrap();
        let carets = s.lines().find(|l| l.contains("^^^")).unwrap();
        assert_eq!(carets.find('^'), source.find("abc"), "{s}");
        // CR-only line ends (the old Mac ones), and a file mixing all three: line 4 is
        // the same line the log reader numbers 4.
        for text in [
            "# c\rtime,current,position\r0,0.1,0\r0.001,abc,0\r",
            "# c\r\ntime,current,position\n0,0.1,0\r0.001,abc,0\n",
        ] {
            std::fs::write(&f, text).unwrap();
            let s = render(&e, false);
            let source = s.lines().find(|l| l.contains("0.001,abc,0"));
            let carets = s.lines().find(|l| l.contains("^^^"));
            assert!(source.is_some() && carets.is_some(), "{text:?}: {s}");
            assert_eq!(
                carets.unwrap().find('^'),
                source.unwrap().find("abc"),
                "{s}"
            );
        }
    }

    #[test]
    fn control_characters_are_never_echoed() {
        // An escape sequence that would retitle the terminal and clear it, a NUL and a
        // backspace: shown as U+FFFD, the caret still under the same characters.
        let text = "1.0,\u{1b}]0;PWNED\u{7}\u{1b}[2J0,\u{0}\u{8}x";
        let e = window(text, 4, 15);
        assert!(!e.text.chars().any(char::is_control), "{:?}", e.text);
        assert_eq!(e.text.chars().count(), text.chars().count());
        assert_eq!(
            &e.text[e.span.clone()],
            "\u{fffd}]0;PWNED\u{fffd}\u{fffd}[2J0"
        );
    }

    #[test]
    fn a_long_line_is_cut_to_a_window_around_the_span() {
        let text = format!("{}BAD{}", "x".repeat(1000), "y".repeat(1000));
        let w = window(&text, 1000, 3);
        assert!(w.text.chars().count() <= MAX_SHOWN);
        assert_eq!(&w.text[w.span.clone()], "BAD");
    }

    #[test]
    fn an_error_without_a_place_prints_its_chain() {
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(render(&e, false).trim(), "error: outer: inner");
    }
}
