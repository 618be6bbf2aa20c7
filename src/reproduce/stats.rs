//! Summary statistics of errors: shares, medians and the success radii the
//! experiments count against.

use serde::Serialize;

/// The global mode's localization success radius, metres.
pub const TOL_TIGHT_M: f64 = 0.10;
/// The thesis-style success radius, metres.
pub const TOL_M: f64 = 0.25;

/// Share of `true` in `flags` (NaN when empty).
pub fn share(flags: &[bool]) -> f64 {
    flags.iter().filter(|&&f| f).count() as f64 / flags.len() as f64
}

/// The median of `v` (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Mean, spread and success rates of errors in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of runs.
    pub n: usize,
    /// Mean error.
    pub mean: f64,
    /// Population standard deviation.
    pub sd: f64,
    /// Median error.
    pub median: f64,
    /// Share of runs within 0.25 m.
    pub within_0_25: f64,
    /// Share of runs within 1 m.
    pub within_1: f64,
}

impl Summary {
    /// Summarises `errors` (NaN-free; an empty slice gives NaNs and n = 0).
    pub fn of(errors: &[f64]) -> Summary {
        let n = errors.len();
        let nf = n as f64;
        let mean = errors.iter().sum::<f64>() / nf;
        let sd = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / nf).sqrt();
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let median = match n {
            0 => f64::NAN,
            _ if n % 2 == 1 => sorted[n / 2],
            _ => (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0,
        };
        let share = |r: f64| errors.iter().filter(|&&e| e <= r).count() as f64 / nf;
        Summary {
            n,
            mean,
            sd,
            median,
            within_0_25: share(0.25),
            within_1: share(1.0),
        }
    }

    /// Summarises the last error of every run (`runs[i]`: run `i`'s errors
    /// per step; a run without any is left out).
    pub fn of_last(runs: &[Vec<f64>]) -> Summary {
        Summary::of(
            &runs
                .iter()
                .filter_map(|e| e.last().copied())
                .collect::<Vec<_>>(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_and_medians_of_odd_even_and_empty_sets() {
        assert_eq!(share(&[true, false, true, true]), 0.75);
        assert!(share(&[]).is_nan());
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn summary_of_known_values() {
        let s = Summary::of(&[0.1, 0.5, 2.0, 5.0]);
        assert_eq!(s.n, 4);
        assert!((s.mean - 1.9).abs() < 1e-12);
        assert!((s.median - 1.25).abs() < 1e-12);
        assert_eq!(s.within_0_25, 0.25);
        assert_eq!(s.within_1, 0.5);
        let sd = ((1.8f64.powi(2) + 1.4f64.powi(2) + 0.1f64.powi(2) + 3.1f64.powi(2)) / 4.0).sqrt();
        assert!((s.sd - sd).abs() < 1e-12);
    }
}
