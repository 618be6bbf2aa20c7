//! The report's templates (`templates/*.md`, compiled into the binary) and
//! the minijinja environment that renders them.
//!
//! Block tags on a line of their own leave no trace in the output
//! (`trim_blocks`, `lstrip_blocks`), and a template's last newline is kept,
//! so each file reads like the markdown it produces. The templates' prose is
//! wrapped; `{% filter paragraph %}` joins a paragraph back into the one
//! line the report has.

use anyhow::{Context, Result};
use minijinja::syntax::SyntaxConfig;
use minijinja::value::Serde;
use minijinja::{AutoEscape, Environment, UndefinedBehavior};
use serde::Serialize;

/// Every template by name: the two reports and the sections they share.
const TEMPLATES: [(&str, &str); 8] = [
    ("report.md", include_str!("templates/report.md")),
    (
        "global_report.md",
        include_str!("templates/global_report.md"),
    ),
    ("models.md", include_str!("templates/models.md")),
    (
        "global_section.md",
        include_str!("templates/global_section.md"),
    ),
    ("timings.md", include_str!("templates/timings.md")),
    ("rooms_report.md", include_str!("templates/rooms_report.md")),
    (
        "context_report.md",
        include_str!("templates/context_report.md"),
    ),
    (
        "active_report.md",
        include_str!("templates/active_report.md"),
    ),
];

/// The `paragraph` filter: the lines of a wrapped paragraph as one line
/// (ends trimmed), followed by its newline.
fn paragraph(text: String) -> String {
    format!("{}\n", text.trim().replace('\n', " "))
}

/// The environment holding [`TEMPLATES`].
fn environment() -> Result<Environment<'static>> {
    let mut env = Environment::new();
    env.set_syntax(
        SyntaxConfig::builder()
            .trim_blocks(true)
            .lstrip_blocks(true)
            .keep_trailing_newline(true)
            .build()?,
    );
    // Markdown: values go in as they are.
    env.set_auto_escape_callback(|_| AutoEscape::None);
    // A misspelt field is an error, not an empty cell.
    env.set_undefined_behavior(UndefinedBehavior::Strict);
    env.add_filter("paragraph", paragraph);
    for (name, source) in TEMPLATES {
        env.add_template(name, source)
            .with_context(|| format!("report template {name}"))?;
    }
    Ok(env)
}

/// Renders the template `name` with `context`.
pub(super) fn render(name: &str, context: &impl Serialize) -> Result<String> {
    let env = environment()?;
    env.get_template(name)?
        .render(Serde(context))
        .with_context(|| format!("rendering report template {name}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_template_parses() {
        let env = environment().unwrap();
        for (name, _) in TEMPLATES {
            env.get_template(name).unwrap();
        }
    }

    #[test]
    fn paragraphs_are_one_line_and_block_lines_vanish() {
        let mut env = environment().unwrap();
        env.add_template(
            "t.md",
            "## T\n\n{% filter paragraph %}\nwrapped\ntext {{ x }}.\n{% endfilter %}\n\n\
             | a |\n|---|\n{% for r in rows %}\n| {{ r }} |\n{% endfor %}\n\n",
        )
        .unwrap();
        let out = env
            .get_template("t.md")
            .unwrap()
            .render(minijinja::context!(x => 7, rows => ["1", "2"]))
            .unwrap();
        assert_eq!(
            out,
            "## T\n\nwrapped text 7.\n\n| a |\n|---|\n| 1 |\n| 2 |\n\n"
        );
    }

    #[test]
    fn a_missing_field_is_an_error() {
        #[derive(Serialize)]
        struct Empty {}
        assert!(render("timings.md", &Empty {}).is_err());
    }
}
