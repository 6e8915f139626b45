//! The one table renderer of the runner's console output and of the recording's markdown
//! reports: columns with a header and an alignment, rows of preformatted cells, drawn by
//! [`comfy_table`] (no terminal styling, no width detection: the same text on a terminal,
//! in a pipe and in a snapshot test).

use comfy_table::{CellAlignment, ColumnConstraint, ContentArrangement, presets};

/// How a column's cells are aligned: text left, numbers right.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Names, methods, words.
    Left,
    /// Numbers.
    Right,
}

/// A table of preformatted cells.
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these columns (header text, alignment).
    pub fn new<'a>(columns: impl IntoIterator<Item = (&'a str, Align)>) -> Self {
        let (header, align) = columns.into_iter().map(|(h, a)| (h.to_owned(), a)).unzip();
        Self {
            header,
            align,
            rows: Vec::new(),
        }
    }

    /// Add a column after the ones given to [`Table::new`].
    pub fn column(&mut self, header: &str, align: Align) -> &mut Self {
        self.header.push(header.to_owned());
        self.align.push(align);
        self
    }

    /// Add a row (missing cells are blank, extra cells dropped).
    pub fn row(&mut self, cells: impl IntoIterator<Item = String>) -> &mut Self {
        let mut cells: Vec<String> = cells.into_iter().take(self.header.len()).collect();
        cells.resize(self.header.len(), String::new());
        self.rows.push(cells);
        self
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Console text: a header, a rule under it, one line per row, every line ending
    /// in a newline, no trailing spaces.
    pub fn to_text(&self) -> String {
        self.render(presets::ASCII_HORIZONTAL_ONLY)
            .lines()
            // The preset draws rules above and below the table too; keep the header's.
            .enumerate()
            .filter(|(i, l)| *i == 2 || !is_rule(l))
            .map(|(_, l)| format!("{}\n", l.trim_end()))
            .collect()
    }

    /// A GitHub-flavoured markdown table (the recording's reports).
    pub fn to_markdown(&self) -> String {
        let mut s: String = self
            .render(presets::ASCII_MARKDOWN)
            .lines()
            .map(|l| format!("{}\n", l.trim_end()))
            .collect();
        if s.is_empty() {
            s.push('\n');
        }
        s
    }

    fn render(&self, preset: &str) -> String {
        let mut t = comfy_table::Table::new();
        t.load_preset(preset)
            .set_content_arrangement(ContentArrangement::Disabled)
            .set_header(self.header.clone());
        for row in &self.rows {
            t.add_row(row.clone());
        }
        for (i, a) in self.align.iter().enumerate() {
            if let Some(c) = t.column_mut(i) {
                c.set_cell_alignment(match a {
                    Align::Left => CellAlignment::Left,
                    Align::Right => CellAlignment::Right,
                });
                c.set_constraint(ColumnConstraint::ContentWidth);
            }
        }
        t.to_string()
    }
}

fn is_rule(line: &str) -> bool {
    let l = line.trim();
    !l.is_empty() && l.chars().all(|c| matches!(c, '-' | '=' | '+' | ' ' | '|'))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new([("signal", Align::Left), ("NRMSE", Align::Right)]);
        t.row(["external_torque".to_owned(), "3.31%".to_owned()]);
        t.row(["mass1.deflection".to_owned(), "12.5%".to_owned()]);
        t
    }

    #[test]
    fn text_has_the_header_a_rule_and_right_aligned_numbers() {
        let s = sample().to_text();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 4, "{s}");
        assert!(
            lines[0].contains("signal") && lines[0].contains("NRMSE"),
            "{s}"
        );
        assert!(is_rule(lines[1]), "{s}");
        // Right alignment: both numbers end in the same column.
        let end = |l: &str| l.trim_end().len();
        assert_eq!(end(lines[2]), end(lines[3]), "{s}");
        assert!(s.lines().all(|l| l == l.trim_end()));
    }

    #[test]
    fn markdown_is_a_pipe_table_with_a_separator_row() {
        let s = sample().to_markdown();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 4, "{s}");
        assert!(lines[0].starts_with('|') && lines[0].contains("signal"));
        assert!(lines[1].starts_with('|') && lines[1].contains("---"));
        assert!(lines[3].contains("mass1.deflection") && lines[3].contains("12.5%"));
    }

    #[test]
    fn short_rows_are_padded_and_long_rows_cut() {
        let mut t = Table::new([("a", Align::Left), ("b", Align::Right)]);
        t.row(["x".to_owned()]);
        t.row(["1".to_owned(), "2".to_owned(), "3".to_owned()]);
        let s = t.to_text();
        assert!(!s.contains('3'), "{s}");
    }
}
