//! A minimal markdown document builder for the validation report: headings, paragraphs,
//! figures, tables and code blocks, written atomically.

use std::path::Path;

use super::atomic::write_text;
use super::table::markdown_table;
use super::ReportError;

/// A markdown document under construction. Blocks are separated by blank lines.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkdownDoc {
    text: String,
}

impl MarkdownDoc {
    /// An empty document.
    pub fn new() -> Self {
        Self::default()
    }

    fn block(&mut self, s: &str) -> &mut Self {
        if !self.text.is_empty() {
            self.text.push('\n');
        }
        self.text.push_str(s.trim_end_matches('\n'));
        self.text.push('\n');
        self
    }

    /// A heading of `level` 1–6 (clamped).
    pub fn heading(&mut self, level: usize, title: &str) -> &mut Self {
        let hashes = "#".repeat(level.clamp(1, 6));
        self.block(&format!("{hashes} {title}"))
    }

    /// A paragraph of text (written as given).
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        self.block(text)
    }

    /// A bulleted list.
    pub fn bullets<S: AsRef<str>>(&mut self, items: &[S]) -> &mut Self {
        let list: Vec<String> = items.iter().map(|i| format!("- {}", i.as_ref())).collect();
        self.block(&list.join("\n"))
    }

    /// An image with alt text; `rel_path` should be relative to the report's folder,
    /// e.g. `fig9_acc.svg`.
    pub fn image(&mut self, alt: &str, rel_path: &str) -> &mut Self {
        self.block(&format!("![{alt}]({})", rel_path.replace(' ', "%20")))
    }

    /// A table (see [`markdown_table`]).
    pub fn table<S: AsRef<str>>(&mut self, header: &[S], rows: &[Vec<String>]) -> &mut Self {
        self.block(&markdown_table(header, rows))
    }

    /// Already-formatted markdown, e.g. from `table1_markdown`.
    pub fn raw(&mut self, markdown: &str) -> &mut Self {
        self.block(markdown)
    }

    /// A fenced code block (for terminal output, parameters, …).
    pub fn code(&mut self, lang: &str, body: &str) -> &mut Self {
        let fence = if body.contains("```") { "````" } else { "```" };
        self.block(&format!("{fence}{lang}\n{}\n{fence}", body.trim_end_matches('\n')))
    }

    /// The document's text.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Writes the document to `path` (temporary file, then rename).
    pub fn write(&self, path: &Path) -> Result<(), ReportError> {
        write_text(path, &self.text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_blocks_separated_by_blank_lines() {
        let mut doc = MarkdownDoc::new();
        doc.heading(1, "Validation")
            .paragraph("Load: F = ξ sin(πt).")
            .image("Fig. 9", "fig9 acc.svg")
            .code("text", "a\nb\n");
        assert_eq!(
            doc.as_str(),
            "# Validation\n\nLoad: F = ξ sin(πt).\n\n![Fig. 9](fig9%20acc.svg)\n\n```text\na\nb\n```\n"
        );
    }

    #[test]
    fn writes_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("report.md");
        let mut doc = MarkdownDoc::new();
        doc.heading(2, "T").bullets(&["x", "y"]);
        doc.write(&path).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "## T\n\n- x\n- y\n");
    }
}
