//! Error statistics and the layout of Table 1 ("Absolute error comparison for each
//! model"), as markdown and as plain text, optionally beside printed values.

use std::fmt::Write as _;

/// Mean and maximum absolute error of one force over a run (the error_avg and error_max
/// of Section 5.2 and Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Mean of |e| (same unit as the errors).
    pub avg: f64,
    /// Maximum of |e|.
    pub max: f64,
}

impl ErrorStats {
    /// Builds a pair (a `const fn`, for tables of printed values).
    pub const fn new(avg: f64, max: f64) -> Self {
        Self { avg, max }
    }
}

/// Mean and maximum of |e| over `errors`.
///
/// NaN is not skipped: any NaN error makes both statistics NaN, so a broken sample shows
/// in the table instead of vanishing. An empty slice also gives NaN for both (there is no
/// error to speak of, and 0 would claim a perfect match).
pub fn error_stats(errors: &[f64]) -> ErrorStats {
    if errors.is_empty() || errors.iter().any(|e| e.is_nan()) {
        return ErrorStats::new(f64::NAN, f64::NAN);
    }
    let sum: f64 = errors.iter().map(|e| e.abs()).sum();
    let max = errors.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    ErrorStats::new(sum / errors.len() as f64, max)
}

/// The three forces of Table 1, in its row order: the vehicle driving force and the
/// bucket force's x0 and y0 components.
pub const TABLE1_FORCES: [&str; 3] = ["F_vehicle", "F_buck,x0", "F_buck,y0"];

/// A model's row of statistics, as passed to the Table 1 renderers.
type ModelStats<'a> = (&'a str, [ErrorStats; 3]);

/// One column of the table: its header and its six cells (avg ×3, then max ×3).
struct Column {
    header: String,
    cells: [String; 6],
}

/// Formats a value in N: two decimals like the paper, scientific below 0.01 so that a
/// near-exact model does not show as 0.00.
fn fmt_value(v: f64) -> String {
    if !v.is_finite() {
        format!("{v}")
    } else if v == 0.0 || v.abs() >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.2e}")
    }
}

fn column(header: String, s: &[ErrorStats; 3]) -> Column {
    let cell = |i: usize, avg: bool| fmt_value(if avg { s[i].avg } else { s[i].max });
    Column {
        header,
        cells: [
            cell(0, true),
            cell(1, true),
            cell(2, true),
            cell(0, false),
            cell(1, false),
            cell(2, false),
        ],
    }
}

/// The columns: each model, followed by its paper value (matched by name) when `paper`
/// is given and has the model (Model F and user variants have none: no empty column);
/// then the paper's models that match none of ours.
fn table1_columns(models: &[ModelStats<'_>], paper: Option<&[ModelStats<'_>]>) -> Vec<Column> {
    let mut cols = Vec::new();
    for (name, stats) in models {
        cols.push(column(name.to_string(), stats));
        let p = paper.and_then(|paper| paper.iter().find(|(n, _)| n == name));
        if let Some((_, p)) = p {
            cols.push(column(format!("{name} (paper)"), p));
        }
    }
    for (name, stats) in paper.unwrap_or(&[]) {
        if !models.iter().any(|(n, _)| n == name) {
            cols.push(column(format!("{name} (paper)"), stats));
        }
    }
    cols
}

/// The grid of Table 1: header row and six body rows, first two columns being the
/// statistic and the force.
fn table1_grid(models: &[ModelStats<'_>], paper: Option<&[ModelStats<'_>]>) -> (Vec<String>, Vec<Vec<String>>) {
    let cols = table1_columns(models, paper);
    let mut header = vec!["Error (N)".to_string(), "Force".to_string()];
    header.extend(cols.iter().map(|c| c.header.clone()));
    let rows = (0..6)
        .map(|r| {
            let stat = if r < 3 { "Error_avg" } else { "Error_max" };
            let mut row = vec![stat.to_string(), TABLE1_FORCES[r % 3].to_string()];
            row.extend(cols.iter().map(|c| c.cells[r].clone()));
            row
        })
        .collect();
    (header, rows)
}

/// Table 1 as a markdown table: rows Error_avg and Error_max of F_vehicle, F_buck,x0,
/// F_buck,y0; one column per model, and beside each the paper's value when `paper` is
/// given (models matched by name, e.g. "Model 1" … "Model N" as in [`crate::paper::TABLE1`]).
pub fn table1_markdown(models: &[(&str, [ErrorStats; 3])], paper: Option<&[(&str, [ErrorStats; 3])]>) -> String {
    let (header, rows) = table1_grid(models, paper);
    markdown_table(&header, &rows)
}

/// The same table as [`table1_markdown`], as aligned plain text for the terminal.
pub fn table1_text(models: &[(&str, [ErrorStats; 3])], paper: Option<&[(&str, [ErrorStats; 3])]>) -> String {
    let (header, rows) = table1_grid(models, paper);
    text_table(&header, &rows)
}

/// Escapes the characters that would break a markdown table cell.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// A markdown table; the first column is left-aligned, the others right-aligned.
/// Rows shorter than the header are padded with empty cells.
pub fn markdown_table<S: AsRef<str>>(header: &[S], rows: &[Vec<String>]) -> String {
    let n = header.len();
    let mut out = String::new();
    let head: Vec<String> = header.iter().map(|h| md_cell(h.as_ref())).collect();
    let _ = writeln!(out, "| {} |", head.join(" | "));
    let rule: Vec<&str> = (0..n).map(|i| if i < 2 { ":---" } else { "---:" }).collect();
    let _ = writeln!(out, "|{}|", rule.join("|"));
    for row in rows {
        let cells: Vec<String> = (0..n)
            .map(|i| row.get(i).map_or(String::new(), |c| md_cell(c)))
            .collect();
        let _ = writeln!(out, "| {} |", cells.join(" | "));
    }
    out
}

/// An aligned plain-text table: text columns (the first two) left-aligned, the rest
/// right-aligned, a rule under the header.
pub fn text_table<S: AsRef<str>>(header: &[S], rows: &[Vec<String>]) -> String {
    let n = header.len();
    let cell = |row: &Vec<String>, i: usize| row.get(i).cloned().unwrap_or_default();
    let widths: Vec<usize> = (0..n)
        .map(|i| {
            rows.iter()
                .map(|r| cell(r, i).chars().count())
                .chain(std::iter::once(header[i].as_ref().chars().count()))
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: Vec<String>| {
        let padded: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(i, c)| pad(c, widths[i], i >= 2))
            .collect();
        padded.join("  ").trim_end().to_string()
    };
    let mut out = String::new();
    out.push_str(&line(header.iter().map(|h| h.as_ref().to_string()).collect()));
    out.push('\n');
    let total = widths.iter().sum::<usize>() + 2 * n.saturating_sub(1);
    out.push_str(&"-".repeat(total));
    out.push('\n');
    for row in rows {
        out.push_str(&line((0..n).map(|i| cell(row, i)).collect()));
        out.push('\n');
    }
    out
}

/// Pads `s` to `width` characters (not bytes: "—" is one character).
fn pad(s: &str, width: usize, right: bool) -> String {
    let fill = " ".repeat(width.saturating_sub(s.chars().count()));
    if right {
        format!("{fill}{s}")
    } else {
        format!("{s}{fill}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ours() -> Vec<(&'static str, [ErrorStats; 3])> {
        vec![
            (
                "Model 1",
                [
                    ErrorStats::new(1.0, 2.0),
                    ErrorStats::new(3.0, 4.0),
                    ErrorStats::new(5.0, 6.0),
                ],
            ),
            (
                "Model N",
                [
                    ErrorStats::new(0.5, 0.75),
                    ErrorStats::new(1e-9, 2e-9),
                    ErrorStats::new(7.0, 8.0),
                ],
            ),
        ]
    }

    /// The body rows of a markdown table, split into trimmed cells.
    fn md_rows(md: &str) -> Vec<Vec<String>> {
        md.lines()
            .map(|l| {
                l.trim()
                    .trim_matches('|')
                    .split(" | ")
                    .map(|c| c.trim().to_string())
                    .collect()
            })
            .collect()
    }

    #[test]
    fn error_stats_hand_case() {
        let s = error_stats(&[1.0, -3.0, 2.0, 0.0]);
        assert_eq!(s, ErrorStats::new(1.5, 3.0));
        let s = error_stats(&[-0.25]);
        assert_eq!(s, ErrorStats::new(0.25, 0.25));
    }

    #[test]
    fn error_stats_nan_and_empty_are_nan() {
        assert!(error_stats(&[]).avg.is_nan() && error_stats(&[]).max.is_nan());
        let s = error_stats(&[1.0, f64::NAN]);
        assert!(s.avg.is_nan() && s.max.is_nan());
        assert_eq!(error_stats(&[f64::INFINITY]).max, f64::INFINITY);
    }

    #[test]
    fn table1_markdown_cells_are_in_place() {
        let md = table1_markdown(&ours(), None);
        let rows = md_rows(&md);
        assert_eq!(rows.len(), 8, "{md}");
        assert_eq!(rows[0], ["Error (N)", "Force", "Model 1", "Model N"]);
        assert_eq!(rows[2], ["Error_avg", "F_vehicle", "1.00", "0.50"]);
        assert_eq!(rows[3], ["Error_avg", "F_buck,x0", "3.00", "1.00e-9"]);
        assert_eq!(rows[4], ["Error_avg", "F_buck,y0", "5.00", "7.00"]);
        assert_eq!(rows[5], ["Error_max", "F_vehicle", "2.00", "0.75"]);
        assert_eq!(rows[6], ["Error_max", "F_buck,x0", "4.00", "2.00e-9"]);
        assert_eq!(rows[7], ["Error_max", "F_buck,y0", "6.00", "8.00"]);
    }

    #[test]
    fn table1_markdown_puts_paper_values_beside_ours() {
        let md = table1_markdown(&ours(), Some(&crate::paper::TABLE1));
        let rows = md_rows(&md);
        assert_eq!(
            rows[0],
            [
                "Error (N)",
                "Force",
                "Model 1",
                "Model 1 (paper)",
                "Model N",
                "Model N (paper)",
                "Model 2 (paper)",
                "Model 3 (paper)"
            ]
        );
        // Error_avg F_vehicle; Error_max F_buck,y0 (Table 1's first and last rows).
        assert_eq!(
            rows[2],
            [
                "Error_avg",
                "F_vehicle",
                "1.00",
                "11018.17",
                "0.50",
                "55.72",
                "11314.74",
                "328.40"
            ]
        );
        assert_eq!(
            rows[7],
            [
                "Error_max",
                "F_buck,y0",
                "6.00",
                "7574.14",
                "8.00",
                "110.79",
                "1639.25",
                "1861.56"
            ]
        );
        assert_eq!(rows[3][3], "1271.63");
        assert_eq!(rows[6][7], "1074.77");
    }

    #[test]
    fn table1_unmatched_model_has_no_paper_column() {
        let md = table1_markdown(&[("Model X", ours()[0].1)], Some(&crate::paper::TABLE1));
        let rows = md_rows(&md);
        assert_eq!(rows[0][2], "Model X");
        // Next come the paper's four models, which match none of ours.
        assert_eq!(rows[0][3], "Model 1 (paper)");
        assert_eq!(rows[0].len(), 2 + 1 + 4);
    }

    #[test]
    fn table1_text_is_aligned_and_has_the_numbers() {
        let txt = table1_text(&[], Some(&crate::paper::TABLE1));
        let lines: Vec<&str> = txt.lines().collect();
        assert_eq!(lines.len(), 8, "{txt}");
        assert!(lines[0].starts_with("Error (N)"));
        assert!(lines[1].chars().all(|c| c == '-'));
        // All body lines have the same width since the last column is right-aligned.
        let w = lines[2].chars().count();
        assert!(lines[2..].iter().all(|l| l.chars().count() == w), "{txt}");
        let avg_vehicle: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(
            avg_vehicle,
            ["Error_avg", "F_vehicle", "11018.17", "11314.74", "328.40", "55.72"]
        );
        let max_x: Vec<&str> = lines[6].split_whitespace().collect();
        assert_eq!(
            max_x,
            ["Error_max", "F_buck,x0", "4372.93", "946.42", "1074.77", "63.96"]
        );
    }

    #[test]
    fn markdown_table_escapes_pipes() {
        let md = markdown_table(&["a|b", "c"], &[vec!["1".into()]]);
        assert!(md.starts_with("| a\\|b | c |"));
        assert!(md.ends_with("| 1 |  |\n"), "{md}");
    }
}
