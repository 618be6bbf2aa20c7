//! Fixed-size linear algebra on `D`-coordinate poses: row-major `D x D`
//! matrices as arrays, the sums written in one fixed order (first term,
//! then the others in index order, no fused multiply-adds), so that for
//! `D = 2` each is the same expression the 2-D code always wrote (e.g.
//! `dot(a, b) = a0 b0 + a1 b1`). Inverses and solves of other sizes go
//! through nalgebra's Cholesky factorisation.

use nalgebra::SMatrix;

/// A `D x D` matrix, row-major (`m[row][column]`).
pub type Mat<const D: usize> = [[f64; D]; D];

/// `a . b = a0 b0 + a1 b1 + ...`, summed in index order.
pub fn dot<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    (1..D).fold(a[0] * b[0], |s, i| s + a[i] * b[i])
}

/// The Euclidean length `|v|` by repeated `hypot` (`D = 2`: `v0.hypot(v1)`).
pub fn norm<const D: usize>(v: &[f64; D]) -> f64 {
    (1..D).fold(v[0], |s, i| s.hypot(v[i]))
}

/// `m v`.
pub fn mat_vec<const D: usize>(m: &Mat<D>, v: &[f64; D]) -> [f64; D] {
    std::array::from_fn(|i| dot(&m[i], v))
}

/// `v^T m v = v . (m v)`.
pub fn quadratic_form<const D: usize>(v: &[f64; D], m: &Mat<D>) -> f64 {
    dot(v, &mat_vec(m, v))
}

/// `a b`.
pub fn mat_mul<const D: usize>(a: &Mat<D>, b: &Mat<D>) -> Mat<D> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| (1..D).fold(a[i][0] * b[0][j], |s, k| s + a[i][k] * b[k][j]))
    })
}

/// `m^T`.
pub fn transpose<const D: usize>(m: &Mat<D>) -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// The identity matrix.
pub fn identity<const D: usize>() -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| f64::from(u8::from(i == j))))
}

/// `s m`, every entry `m[i][j] * s`.
pub fn scale<const D: usize>(m: &Mat<D>, s: f64) -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[i][j] * s))
}

/// The trace `m00 + m11 + ...`.
pub fn trace<const D: usize>(m: &Mat<D>) -> f64 {
    (1..D).fold(m[0][0], |s, i| s + m[i][i])
}

/// `true` when every entry is finite.
pub fn is_finite<const D: usize>(v: &[f64; D]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn to_nalgebra<const D: usize>(m: &Mat<D>) -> SMatrix<f64, D, D> {
    SMatrix::from_fn(|i, j| m[i][j])
}

fn from_nalgebra<const D: usize>(m: &SMatrix<f64, D, D>) -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// The inverse of a symmetric positive-definite matrix (its lower triangle
/// is read) by Cholesky factorisation; `None` when it is not positive
/// definite or the result is not finite.
pub fn spd_inverse<const D: usize>(m: &Mat<D>) -> Option<Mat<D>> {
    let inv = from_nalgebra(&to_nalgebra(m).cholesky()?.inverse());
    inv.iter().all(is_finite).then_some(inv)
}

/// The solution `x` of `m x = b` for a symmetric positive-definite `m` (its
/// lower triangle is read) by Cholesky factorisation; `None` when `m` is not
/// positive definite or `x` is not finite.
pub fn spd_solve<const D: usize>(m: &Mat<D>, b: &[f64; D]) -> Option<[f64; D]> {
    let x = to_nalgebra(m)
        .cholesky()?
        .solve(&nalgebra::SVector::<f64, D>::from_fn(|i, _| b[i]));
    let x: [f64; D] = std::array::from_fn(|i| x[i]);
    is_finite(&x).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_dimensional_forms_are_the_closed_forms() {
        let (a, b) = ([0.1, -2.3], [4.5, 0.7]);
        assert_eq!(dot(&a, &b), a[0] * b[0] + a[1] * b[1]);
        assert_eq!(norm(&a), a[0].hypot(a[1]));
        let m = [[2.0, 0.3], [0.4, 1.5]];
        let s = [0.2, -0.9];
        assert_eq!(
            quadratic_form(&s, &m),
            s[0] * (m[0][0] * s[0] + m[0][1] * s[1]) + s[1] * (m[1][0] * s[0] + m[1][1] * s[1])
        );
        assert_eq!(trace(&m), m[0][0] + m[1][1]);
        assert_eq!(scale(&m, 3.0)[1][0], m[1][0] * 3.0);
    }

    #[test]
    fn cholesky_inverse_and_solve_of_a_three_by_three() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let inv = spd_inverse(&m).unwrap();
        let p = mat_mul(&m, &inv);
        let eye = identity::<3>();
        assert!(
            p.iter()
                .flatten()
                .zip(eye.iter().flatten())
                .all(|(a, b)| (a - b).abs() < 1e-14),
            "{p:?}"
        );
        let t = transpose(&inv);
        assert!(
            t.iter()
                .flatten()
                .zip(inv.iter().flatten())
                .all(|(a, b)| (a - b).abs() < 1e-15)
        );
        assert_eq!(mat_mul(&eye, &m), m);
        let b = [1.0, -2.0, 0.5];
        let x = spd_solve(&m, &b).unwrap();
        let r = mat_vec(&m, &x);
        assert!((0..3).all(|i| (r[i] - b[i]).abs() < 1e-14), "{r:?}");
        assert_eq!(norm(&[2.0, 3.0, 6.0]), 7.0);
        // Not positive definite.
        let indefinite = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(spd_inverse(&indefinite).is_none() && spd_solve(&indefinite, &b).is_none());
        assert!(spd_inverse(&[[0.0; 3]; 3]).is_none());
        assert!(spd_solve(&[[f64::NAN; 3]; 3], &b).is_none());
    }
}
