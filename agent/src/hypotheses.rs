//! Where the `K` belief hypotheses of global inference start and how they
//! are pruned and resampled.
//!
//! - [`Cover`]: a low-discrepancy cover of the normalised area `[0, 1]^2`
//!   (and, for a 3-DoF pose, of the headings `[-pi, pi)`), the Halton
//!   sequence in bases 2 and 3 (and 5 for the heading) with a seeded
//!   Cranley-Patterson rotation (a random shift modulo 1). Any prefix of it
//!   is spread evenly (no clusters, no holes of more than a few
//!   `1/sqrt(K)`), which is what a multi-start needs; the shift makes
//!   different seeds give different, reproducible covers. Continuing the
//!   sequence gives fresh points that avoid the ones already used.
//! - [`select_for_resampling`]: which hypotheses to give up, by free energy
//!   (the prediction error, never the true pose): duplicates that converged
//!   onto a better hypothesis (by the wrapped pose difference,
//!   [`PoseSpace::difference`]) and the worst fraction. They are replaced by
//!   the next cover points, so the batch keeps exploring the area while the
//!   best hypotheses keep refining.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::pose::{PoseSpace, linalg, wrap_angle};

/// The Halton bases of the coordinates: 2 and 3 for the position, 5 for a
/// heading.
const HALTON_BASES: [u64; 3] = [2, 3, 5];

/// The radical inverse of `i` in `base` (van der Corput), in `[0, 1)`.
pub fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    let b = base as f64;
    while i > 0 {
        f /= b;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// A seeded, rotated Halton sequence over the normalised poses of `D`
/// coordinates: Halton(2, 3) over `[0, 1]^2` for `D = 2`, Halton(2, 3, 5)
/// with the third coordinate mapped to a heading `-pi + 2 pi u` in
/// `[-pi, pi)` for `D = 3`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover<const D: usize = 2> {
    shift: [f64; D],
    next: u64,
}

impl Cover<2> {
    /// The cover of the area (`D = 2`) of `seed`: [`Cover::seeded`].
    pub fn new(seed: u64) -> Self {
        Self::seeded(seed)
    }
}

impl<const D: usize> Cover<D> {
    /// The cover of `seed`: the shift is `D` draws from ChaCha8 of the seed,
    /// one per coordinate in order (a 2-D cover's are the first two of a
    /// 3-D one's).
    pub fn seeded(seed: u64) -> Self {
        let () = PoseSpace::<D>::SUPPORTED;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self {
            shift: std::array::from_fn(|_| rng.random::<f64>()),
            next: 1,
        }
    }

    /// The next `n` points.
    pub fn take(&mut self, n: usize) -> Vec<[f64; D]> {
        (0..n)
            .map(|_| {
                let i = self.next;
                self.next += 1;
                std::array::from_fn(|c| {
                    let u = (radical_inverse(i, HALTON_BASES[c]) + self.shift[c]).fract();
                    if PoseSpace::<D>::is_heading(c) {
                        wrap_angle(-std::f64::consts::PI + std::f64::consts::TAU * u)
                    } else {
                        u
                    }
                })
            })
            .collect()
    }

    /// How many points were taken.
    pub fn taken(&self) -> u64 {
        self.next - 1
    }
}

/// When and what to prune.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResampleParams {
    /// Resample after every `every` steps; 0 never.
    pub every: usize,
    /// Share of the hypotheses (the worst by free energy) replaced each time,
    /// in `[0, 1)`.
    pub fraction: f64,
    /// A hypothesis closer than this (normalised; a heading in radians) to
    /// a better one is a duplicate and is replaced.
    pub merge_radius: f64,
}

impl Default for ResampleParams {
    /// Every 4 steps, the worst quarter and duplicates within 0.01 (0.16 m
    /// on the 16 m area).
    fn default() -> Self {
        Self {
            every: 4,
            fraction: 0.25,
            merge_radius: 0.01,
        }
    }
}

impl ResampleParams {
    /// Checks `fraction` in `[0, 1)` and `merge_radius` finite and `>= 0`.
    pub fn validate(&self) -> Result<()> {
        if !(self.fraction >= 0.0 && self.fraction < 1.0) {
            return Err(AgentError::Invalid(format!(
                "resample.fraction must be in [0, 1), got {}",
                self.fraction
            )));
        }
        if !(self.merge_radius.is_finite() && self.merge_radius >= 0.0) {
            return Err(AgentError::Invalid(format!(
                "resample.merge_radius must be finite and >= 0, got {}",
                self.merge_radius
            )));
        }
        Ok(())
    }
}

/// The hypotheses to replace, ascending: every non-finite one, every one
/// within `merge_radius` of a better kept one (the Euclidean length of the
/// wrapped difference, [`PoseSpace::difference`]; a heading counts in
/// radians), and the worst `floor(fraction * K)` of the rest; never the
/// best. `energy` is the free energy (or any monotone function of it, e.g.
/// the squared error) of each belief. Deterministic: ties are broken by
/// index.
pub fn select_for_resampling<const D: usize>(
    beliefs: &[[f64; D]],
    energy: &[f64],
    params: &ResampleParams,
) -> Vec<usize> {
    let k = beliefs.len().min(energy.len());
    let key = |i: usize| {
        if energy[i].is_finite() {
            energy[i]
        } else {
            f64::INFINITY
        }
    };
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    let mut replace = vec![false; k];
    let mut kept: Vec<usize> = Vec::with_capacity(k);
    for (rank, &i) in order.iter().enumerate() {
        let b = beliefs[i];
        let finite = energy[i].is_finite() && linalg::is_finite(&b);
        let duplicate = kept.iter().any(|&j| {
            linalg::norm(&PoseSpace::<D>::difference(beliefs[j], b)) < params.merge_radius
        });
        if rank > 0 && (!finite || duplicate) {
            replace[i] = true;
        } else {
            kept.push(i);
        }
    }
    let mut worst = (params.fraction * k as f64).floor() as usize;
    for &i in order.iter().skip(1).rev() {
        if worst == 0 {
            break;
        }
        if !replace[i] {
            replace[i] = true;
            worst -= 1;
        }
    }
    (0..k).filter(|&i| replace[i]).collect()
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;

    #[test]
    fn a_three_dof_cover_extends_the_planar_one_with_spread_headings() {
        let planar = Cover::new(7).take(64);
        assert_eq!(Cover::<2>::seeded(7).take(64), planar);
        let mut cover = Cover::<3>::seeded(7);
        let poses = cover.take(64);
        assert_eq!(cover.taken(), 64);
        // Its position is the planar cover's, point for point.
        for (p, q) in poses.iter().zip(&planar) {
            assert_eq!([p[0], p[1]], *q);
            assert!((-PI..PI).contains(&p[2]), "{p:?}");
        }
        // Every eighth of the circle holds 5 to 11 of the 64 headings (8 on
        // average).
        let mut sectors = [0usize; 8];
        for p in &poses {
            sectors[(((p[2] + PI) / (2.0 * PI) * 8.0) as usize).min(7)] += 1;
        }
        assert!(
            sectors.iter().all(|&c| (5..=11).contains(&c)),
            "{sectors:?}"
        );
        assert_ne!(Cover::<3>::seeded(8).take(4), poses[..4]);
    }

    #[test]
    fn headings_across_the_seam_are_duplicates() {
        let params = ResampleParams {
            every: 1,
            fraction: 0.0,
            merge_radius: 0.01,
        };
        // 2 is 0.004 rad from 0 the short way (across +-pi); 1 differs by
        // 2 pi - 0.004 the long way round only in name.
        let beliefs = [
            [0.5, 0.5, PI - 0.002],
            [0.5, 0.5, 0.0],
            [0.5, 0.5, -PI + 0.002],
            [0.5, 0.5, f64::NAN],
        ];
        let energy = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(
            select_for_resampling(&beliefs, &energy, &params),
            vec![2, 3]
        );
    }
}
