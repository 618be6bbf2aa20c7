//! The decoder's input as a function of the pose: how many coordinates a
//! pose has (`pose_dim`), how wide its encoding is, and the input tangents
//! of the pose coordinates.
//!
//! - `pose_dim = 2` (the thesis): the input is the normalised position
//!   `(u, v)` itself;
//! - `pose_dim = 3`: the input is `(u, v, cos h, sin h)` (continuous across
//!   `h = +-pi`), `h` the heading in radians.
//!
//! The decoder's derivatives are with respect to the pose coordinates: the
//! input tangent of `u` and `v` is a unit vector, that of the heading
//! `(0, 0, -sin h, cos h)`, read off the input itself (`-u[3], u[2]`), so
//! the decoder never needs `h`. This is the nn side of the agent's
//! `PoseSpace::encode` (the same floats: `cos` and `sin` in f64, then f32).

use crate::error::{AgentError, Result};

/// The pose dimension of the thesis' decoders (and of every checkpoint
/// written before the heading existed).
pub const POSITION_ONLY: usize = 2;

/// The pose dimension with the heading.
pub const WITH_HEADING: usize = 3;

/// `pose_dim` if it is 2 or 3, else [`AgentError::Invalid`].
pub fn check(pose_dim: usize) -> Result<usize> {
    match pose_dim {
        POSITION_ONLY | WITH_HEADING => Ok(pose_dim),
        d => Err(AgentError::Invalid(format!(
            "a pose has 2 (x, y) or 3 (x, y, heading) coordinates, not {d}"
        ))),
    }
}

/// The width of the decoder input of a pose of `pose_dim` coordinates (2
/// or 4).
pub fn input_width(pose_dim: usize) -> usize {
    if pose_dim == WITH_HEADING { 4 } else { 2 }
}

/// The decoder input of one normalised pose (`[u, v]` or `[u, v, h]`) as
/// f32: the position as it is, the heading as `(cos h, sin h)`.
pub fn encode(pose: &[f64]) -> Vec<f32> {
    match *pose {
        [u, v, h] => vec![u as f32, v as f32, h.cos() as f32, h.sin() as f32],
        _ => pose.iter().map(|&x| x as f32).collect(),
    }
}

/// The input tangents of the `pose_dim` pose coordinates at every one of
/// the `k` inputs `u` (`k` rows of [`input_width`]): direction-major,
/// `pose_dim * k` rows, row `c * k + s` the tangent of coordinate `c` at
/// input `s`.
pub(crate) fn tangents(pose_dim: usize, k: usize, u: &[f32]) -> Vec<f32> {
    let w = input_width(pose_dim);
    let mut t = Vec::with_capacity(pose_dim * k * w);
    for c in 0..pose_dim {
        for s in 0..k {
            let row = &u[s * w..][..w];
            t.extend((0..w).map(|i| tangent_entry(pose_dim, c, i, row)));
        }
    }
    t
}

/// Entry `i` of the input tangent of pose coordinate `c` at input `row`.
fn tangent_entry(pose_dim: usize, c: usize, i: usize, row: &[f32]) -> f32 {
    match (pose_dim, c, i) {
        (WITH_HEADING, 2, 2) => -row[3],
        (WITH_HEADING, 2, 3) => row[2],
        _ if c == i => 1.0,
        _ => 0.0,
    }
}

/// The heading's weights in a sum over the input: `d input / d h` restricted
/// to entries 2 and 3, `(-sin h, cos h)`, read off an input row.
pub(crate) fn heading_tangent(row: &[f32]) -> [f32; 2] {
    [-row[3], row[2]]
}

/// `(K, input_width)` products `(dg/du)^T e` -> `(K, pose_dim)` pose
/// gradients at the inputs `u`: the position entries as they are, the
/// heading's `-sin h g_cos + cos h g_sin` (in f64, then f32).
pub(crate) fn pull_back_rows(pose_dim: usize, k: usize, u: &[f32], g: Vec<f32>) -> Vec<f32> {
    if pose_dim == POSITION_ONLY {
        return g;
    }
    let w = input_width(pose_dim);
    (0..k)
        .flat_map(|s| {
            let (row, gs) = (&u[s * w..][..w], &g[s * w..][..w]);
            let [a, b] = heading_tangent(row);
            let h = a as f64 * gs[2] as f64 + b as f64 * gs[3] as f64;
            [gs[0], gs[1], h as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimensions_widths_and_tangents() {
        assert_eq!(check(2).unwrap(), 2);
        assert_eq!(check(3).unwrap(), 3);
        for bad in [0, 1, 4] {
            let e = check(bad).unwrap_err().to_string();
            assert!(e.contains(&bad.to_string()), "{e}");
        }
        assert_eq!((input_width(2), input_width(3)), (2, 4));
        assert_eq!(encode(&[0.25, 0.5]), vec![0.25f32, 0.5]);
        let h = 2.0f64;
        let u = encode(&[0.25, 0.5, h]);
        assert_eq!(u, vec![0.25, 0.5, h.cos() as f32, h.sin() as f32]);
        // Two 2-DoF inputs: unit tangents, direction-major.
        assert_eq!(
            tangents(2, 2, &[0.1, 0.2, 0.3, 0.4]),
            vec![1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0]
        );
        let t = tangents(3, 1, &u);
        assert_eq!(t.len(), 12);
        assert_eq!(&t[..8], &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        assert_eq!(&t[8..], &[0.0, 0.0, -(h.sin() as f32), h.cos() as f32]);
        // The pull-back is the tangents' transpose applied to g.
        let g = vec![1.0f32, 2.0, 3.0, 4.0];
        let p = pull_back_rows(3, 1, &u, g.clone());
        let dot = |r: &[f32]| r.iter().zip(&g).map(|(a, b)| a * b).sum::<f32>();
        assert_eq!(p[0], dot(&t[..4]));
        assert_eq!(p[1], dot(&t[4..8]));
        assert!((p[2] - dot(&t[8..])).abs() < 1e-6);
    }
}
