//! A tiny builder of markdown documents (headings, paragraphs, tables).

use std::fmt::Write;

/// A markdown document built section by section.
#[derive(Debug, Default, Clone)]
pub struct Markdown {
    text: String,
}

impl Markdown {
    /// An empty document.
    pub fn new() -> Self {
        Self::default()
    }

    /// A heading of `level` (1-6).
    pub fn heading(&mut self, level: usize, title: &str) -> &mut Self {
        let _ = writeln!(self.text, "{} {title}\n", "#".repeat(level.clamp(1, 6)));
        self
    }

    /// A paragraph.
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.text, "{}\n", text.trim());
        self
    }

    /// A table with a header row.
    pub fn table<R: AsRef<[String]>>(&mut self, header: &[&str], rows: &[R]) -> &mut Self {
        let _ = writeln!(self.text, "| {} |", header.join(" | "));
        let _ = writeln!(self.text, "|{}", "---|".repeat(header.len()));
        for r in rows {
            let cells: Vec<String> = r.as_ref().iter().map(|c| c.replace('|', "\\|")).collect();
            let _ = writeln!(self.text, "| {} |", cells.join(" | "));
        }
        self.text.push('\n');
        self
    }

    /// An image link.
    pub fn image(&mut self, alt: &str, path: &str) -> &mut Self {
        let _ = writeln!(self.text, "![{alt}]({path})\n");
        self
    }

    /// The document.
    pub fn as_str(&self) -> &str {
        &self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_headings_tables_and_escapes_pipes() {
        let mut md = Markdown::new();
        md.heading(2, "T")
            .paragraph("p")
            .table(&["a", "b"], &[vec!["1".to_string(), "x|y".to_string()]]);
        assert_eq!(
            md.as_str(),
            "## T\n\np\n\n| a | b |\n|---|---|\n| 1 | x\\|y |\n\n"
        );
    }
}
