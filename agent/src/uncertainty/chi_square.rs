//! The chi-square distribution with `k` degrees of freedom: its CDF and
//! quantile, for the confidence regions of a `k`-coordinate Gaussian
//! (`{x : d^2(x) <= q_k(p)}` holds probability `p` when `d^2` is the squared
//! Mahalanobis distance).
//!
//! The CDF is the regularised incomplete gamma function `P(k/2, x/2)`, by
//! its series below `x/2 = k/2 + 1` and by its continued fraction (modified
//! Lentz) above, where the upper tail `Q = 1 - P` is the accurate one
//! (Numerical Recipes, 3rd ed., sec. 6.2). The quantile inverts it by
//! bisection to the last bit. `k = 2` has the closed form
//! `-2 ln(1 - p)` ([`crate::uncertainty::chi2_2_quantile`]).

use std::f64::consts::PI;

/// `ln Gamma(k / 2)` for `k >= 1`: from `Gamma(1/2) = sqrt(pi)` or
/// `Gamma(1) = 1` by `Gamma(a + 1) = a Gamma(a)`.
fn ln_gamma_half(k: usize) -> f64 {
    let (mut a, mut lg) = if k.is_multiple_of(2) {
        (1.0, 0.0)
    } else {
        (0.5, 0.5 * PI.ln())
    };
    let target = k as f64 / 2.0;
    while a < target {
        lg += a.ln();
        a += 1.0;
    }
    lg
}

/// `(P(a, x), Q(a, x))`, the regularised lower and upper incomplete gamma
/// functions, with `ln_gamma_a = ln Gamma(a)`.
fn incomplete_gamma(a: f64, ln_gamma_a: f64, x: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    let prefactor = (a * x.ln() - x - ln_gamma_a).exp();
    if x < a + 1.0 {
        // P = e^-x x^a / Gamma(a) * sum_n x^n / (a (a + 1) ... (a + n)).
        let (mut ap, mut term) = (a, 1.0 / a);
        let mut sum = term;
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * f64::EPSILON {
                break;
            }
        }
        let p = sum * prefactor;
        (p, 1.0 - p)
    } else {
        // Q by the continued fraction, modified Lentz.
        let tiny = f64::MIN_POSITIVE / f64::EPSILON;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() <= f64::EPSILON {
                break;
            }
        }
        let q = prefactor * h;
        (1.0 - q, q)
    }
}

/// `(P, Q)`: the CDF `P(X <= x)` of the chi-square distribution with `k`
/// degrees of freedom and its upper tail `Q = 1 - P`.
fn cdf_and_tail(x: f64, k: usize) -> (f64, f64) {
    let a = k as f64 / 2.0;
    incomplete_gamma(a, ln_gamma_half(k), x / 2.0)
}

/// The CDF `P(X <= x)` of the chi-square distribution with `k >= 1`
/// degrees of freedom (NaN for `k = 0` or a NaN `x`).
pub fn cdf(x: f64, k: usize) -> f64 {
    if k == 0 || x.is_nan() {
        return f64::NAN;
    }
    cdf_and_tail(x, k).0
}

/// The `p` quantile of the chi-square distribution with `k >= 1` degrees of
/// freedom: the `x` with `cdf(x, k) = p` (0 for `p <= 0`, infinite for
/// `p >= 1`, NaN for a NaN `p` or `k = 0`).
pub fn quantile(p: f64, k: usize) -> f64 {
    if k == 0 || p.is_nan() {
        return f64::NAN;
    }
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    // Compare on the accurate side: P below the median, Q = 1 - P above.
    let below = |x: f64| {
        let (lower, upper) = cdf_and_tail(x, k);
        if p <= 0.5 { lower < p } else { upper > 1.0 - p }
    };
    let (mut lo, mut hi) = (0.0f64, (k as f64).max(1.0));
    while below(hi) {
        lo = hi;
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::INFINITY;
        }
    }
    loop {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            return mid;
        }
        if below(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(x: f64, y: f64, rel: f64) -> bool {
        (x - y).abs() <= rel * y.abs()
    }

    #[test]
    fn quantiles_match_the_tables() {
        // Reference values: bisection on the closed-form CDFs (erf / erfc
        // for odd k, the finite Poisson sum for even k) in Python floats.
        for (p, k, want) in [
            (0.95, 1, 3.841_458_820_694_124_5),
            (0.95, 2, 5.991_464_547_107_981),
            (0.95, 3, 7.814_727_903_251_178),
            (0.99, 3, 11.344_866_730_144_371),
            (0.5, 3, 2.365_973_884_375_337_7),
            (0.05, 3, 0.351_846_317_749_271_55),
            (0.95, 4, 9.487_729_036_781_154),
            (0.95, 10, 18.307_038_053_275_143),
            (0.999_999, 3, 30.664_849_706_154_27),
        ] {
            let q = quantile(p, k);
            assert!(close(q, want, 1e-11), "q({p}, {k}) = {q}, want {want}");
            assert!(close(cdf(q, k), p, 1e-12));
        }
        // k = 2: the closed form.
        for p in [0.1, 0.5, 0.95, 0.999] {
            assert!(close(quantile(p, 2), -2.0 * (1.0 - p).ln(), 1e-13));
        }
        // k = 4: the closed form 1 - e^(-x/2) (1 + x/2).
        for x in [0.3, 2.0, 7.0, 25.0] {
            let want = 1.0 - (-x / 2.0f64).exp() * (1.0 + x / 2.0);
            assert!(close(cdf(x, 4), want, 1e-13), "{x}");
        }
        assert_eq!(quantile(0.0, 3), 0.0);
        assert_eq!(quantile(1.0, 3), f64::INFINITY);
        assert!(quantile(f64::NAN, 3).is_nan() && quantile(0.5, 0).is_nan());
        assert!(cdf(1.0, 0).is_nan() && cdf(-1.0, 3) == 0.0);
    }
}
