//! Tables for reports, the one renderer behind every table quadloop prints or writes: markdown
//! for documents, aligned plain text for the terminal.

use std::fmt::Display;

/// How a column's cells line up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    Left,
    /// Numbers.
    Right,
}

/// Named columns and rows of cells, already formatted.
#[derive(Debug, Clone, Default)]
pub struct Table {
    columns: Vec<(String, Align)>,
    rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(columns: &[(&str, Align)]) -> Table {
        Table {
            columns: columns.iter().map(|(n, a)| (n.to_string(), *a)).collect(),
            rows: Vec::new(),
        }
    }

    /// A table whose first column is text and every other a number.
    pub fn numeric(first: &str, others: &[&str]) -> Table {
        let mut t = Table::new(&[(first, Align::Left)]);
        t.columns
            .extend(others.iter().map(|n| (n.to_string(), Align::Right)));
        t
    }

    /// Appends a row; missing cells are empty, extra ones are an error of the caller.
    pub fn row<I>(&mut self, cells: I) -> &mut Table
    where
        I: IntoIterator,
        I::Item: Display,
    {
        let mut row: Vec<String> = cells.into_iter().map(|c| c.to_string()).collect();
        assert!(
            row.len() <= self.columns.len(),
            "{} cells for {} columns",
            row.len(),
            self.columns.len()
        );
        row.resize(self.columns.len(), String::new());
        self.rows.push(row);
        self
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// GitHub-flavoured markdown, numbers right-aligned (`---:`).
    pub fn markdown(&self) -> String {
        let line = |cells: &mut dyn Iterator<Item = &str>| {
            let mut s = String::from("|");
            for c in cells {
                s.push(' ');
                s.push_str(c);
                s.push_str(" |");
            }
            s.push('\n');
            s
        };
        let mut out = line(&mut self.columns.iter().map(|(n, _)| n.as_str()));
        out.push('|');
        for (_, align) in &self.columns {
            out.push_str(match align {
                Align::Left => "---|",
                Align::Right => "---:|",
            });
        }
        out.push('\n');
        for row in &self.rows {
            out.push_str(&line(&mut row.iter().map(String::as_str)));
        }
        out
    }

    /// Columns padded to their widest cell, two spaces apart, for the terminal.
    pub fn text(&self) -> String {
        let width = |i: usize| {
            self.rows
                .iter()
                .map(|r| r[i].chars().count())
                .chain(std::iter::once(self.columns[i].0.chars().count()))
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = (0..self.columns.len()).map(width).collect();
        let line = |cells: &[&str]| {
            let mut s = String::new();
            for (i, c) in cells.iter().enumerate() {
                if i > 0 {
                    s.push_str("  ");
                }
                let pad = " ".repeat(widths[i] - c.chars().count());
                match self.columns[i].1 {
                    Align::Left => {
                        s.push_str(c);
                        s.push_str(&pad);
                    }
                    Align::Right => {
                        s.push_str(&pad);
                        s.push_str(c);
                    }
                }
            }
            s.truncate(s.trim_end().len());
            s.push('\n');
            s
        };
        let header: Vec<&str> = self.columns.iter().map(|(n, _)| n.as_str()).collect();
        let mut out = line(&header);
        for row in &self.rows {
            let cells: Vec<&str> = row.iter().map(String::as_str).collect();
            out.push_str(&line(&cells));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::numeric("transport", &["p50", "p99"]);
        t.row(["iceoryx2", "1.97", "3.1"]).row(["unix", "70.7"]);
        t
    }

    #[test]
    fn markdown_aligns_numbers_right_and_fills_missing_cells() {
        assert_eq!(
            sample().markdown(),
            "| transport | p50 | p99 |\n|---|---:|---:|\n| iceoryx2 | 1.97 | 3.1 |\n| unix | 70.7 |  |\n"
        );
    }

    #[test]
    fn text_pads_each_column_to_its_widest_cell() {
        assert_eq!(
            sample().text(),
            "transport   p50  p99\niceoryx2   1.97  3.1\nunix       70.7\n"
        );
    }

    #[test]
    #[should_panic(expected = "3 cells for 2 columns")]
    fn a_row_longer_than_the_header_is_a_bug() {
        Table::numeric("a", &["b"]).row([1, 2, 3]);
    }
}
