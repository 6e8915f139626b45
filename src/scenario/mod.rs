//! Scenario files: parsing (with located errors), validation and conversion.

pub mod convert;
pub mod file;
pub mod locate;

use std::path::{Path, PathBuf};

pub use file::ScenarioFile;
pub use locate::{ScenarioError, ScenarioErrors};

/// A parsed scenario with its source, ready to be converted.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Where it came from.
    pub path: PathBuf,
    /// The file's text.
    pub text: String,
    /// The typed contents.
    pub file: ScenarioFile,
}

/// Read and parse a scenario file. Errors name the file, line, column and field.
pub fn load(path: &Path) -> Result<Scenario, ScenarioErrors> {
    let whole = |message: String| ScenarioError {
        file: path.to_path_buf(),
        line: None,
        column: None,
        width: None,
        field: None,
        message,
        hint: None,
    };
    crate::limits::check_input_file(path).map_err(whole)?;
    let bytes = std::fs::read(path).map_err(|e| whole(format!("cannot read the file: {e}")))?;
    parse(path, bytes)
}

/// Parse scenario bytes (the text of `path`): every misspelled key at once, else the
/// first other problem.
pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Scenario, ScenarioErrors> {
    let text = text_of(path, bytes)?;
    let source = locate::Source::new(path, &text);
    let file: ScenarioFile = locate::from_toml_all(&source)?;
    drop(source);
    Ok(Scenario {
        path: path.to_path_buf(),
        text,
        file,
    })
}

/// The text of a scenario file, checked: UTF-8, no NUL byte, TOML syntax, not empty.
fn text_of(path: &Path, bytes: Vec<u8>) -> Result<String, ScenarioError> {
    let text = match String::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let valid = e.utf8_error().valid_up_to();
            let text = String::from_utf8_lossy(&e.as_bytes()[..valid]).into_owned();
            let (line, column) = locate::line_col(&text, valid);
            return Err(ScenarioError {
                file: path.to_path_buf(),
                line: Some(line),
                column: Some(column),
                width: None,
                field: None,
                message: format!(
                    "not UTF-8 text (byte {valid} is invalid): is this a binary file?"
                ),
                hint: None,
            });
        }
    };
    if text.contains('\0') {
        let offset = text.find('\0').unwrap_or(0);
        let (line, column) = locate::line_col(&text, offset);
        return Err(ScenarioError {
            file: path.to_path_buf(),
            line: Some(line),
            column: Some(column),
            width: Some(1),
            field: None,
            message: "contains a NUL byte: is this a binary file?".into(),
            hint: None,
        });
    }
    let source = locate::Source::new(path, &text);
    if let Some(e) = source.syntax_error() {
        return Err(e);
    }
    if text.lines().all(|l| {
        let l = l.trim();
        l.is_empty() || l.starts_with('#')
    }) {
        return Err(source.error_at(
            None,
            None,
            "the file is empty: a scenario needs [scenario], [plant] and [run] sections",
            Some("see scenarios/ for examples".into()),
        ));
    }
    drop(source);
    Ok(text)
}
