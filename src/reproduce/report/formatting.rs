//! How the report writes numbers and names: every figure is formatted here,
//! in Rust, so the templates only place the text.

/// A share as a whole percentage, `42%`.
pub(super) fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

/// `v` with `digits` decimals, `-` when unknown.
pub(super) fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// A table cell of free text (a name): `|` escaped so it cannot end the
/// cell.
pub(super) fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentages_missing_values_and_escaped_pipes() {
        assert_eq!(pct(0.995), "100%");
        assert_eq!(pct(0.25), "25%");
        assert_eq!(pct(f64::NAN), "NaN%");
        assert_eq!(opt(Some(1.23456), 3), "1.235");
        assert_eq!(opt(None, 3), "-");
        assert_eq!(cell("x|y"), "x\\|y");
    }
}
