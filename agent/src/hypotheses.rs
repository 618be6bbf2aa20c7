//! Where the `K` belief hypotheses of global inference start and how they
//! are pruned and resampled.
//!
//! - [`Cover`]: a low-discrepancy cover of the normalised area `[0, 1]^2`,
//!   the Halton sequence in bases 2 and 3 with a seeded Cranley-Patterson
//!   rotation (a random shift modulo 1). Any prefix of it is spread evenly
//!   (no clusters, no holes of more than a few `1/sqrt(K)`), which is what a
//!   multi-start needs; the shift makes different seeds give different,
//!   reproducible covers. Continuing the sequence gives fresh points that
//!   avoid the ones already used.
//! - [`select_for_resampling`]: which hypotheses to give up, by free energy
//!   (the prediction error, never the true pose): duplicates that converged
//!   onto a better hypothesis and the worst fraction. They are replaced by
//!   the next cover points, so the batch keeps exploring the area while the
//!   best hypotheses keep refining.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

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

/// A seeded, rotated Halton(2, 3) sequence over `[0, 1]^2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover {
    shift: [f64; 2],
    next: u64,
}

impl Cover {
    /// The cover of `seed` (the shift is drawn from ChaCha8 of the seed).
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self {
            shift: [rng.random::<f64>(), rng.random::<f64>()],
            next: 1,
        }
    }

    /// The next `n` points.
    pub fn take(&mut self, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|_| {
                let i = self.next;
                self.next += 1;
                [
                    (radical_inverse(i, 2) + self.shift[0]).fract(),
                    (radical_inverse(i, 3) + self.shift[1]).fract(),
                ]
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
    /// A hypothesis closer than this (normalised) to a better one is a
    /// duplicate and is replaced.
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
/// within `merge_radius` of a better kept one, and the worst
/// `floor(fraction * K)` of the rest; never the best. `energy` is the free
/// energy (or any monotone function of it, e.g. the squared error) of each
/// belief. Deterministic: ties are broken by index.
pub fn select_for_resampling(
    beliefs: &[[f64; 2]],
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
        let finite = energy[i].is_finite() && b[0].is_finite() && b[1].is_finite();
        let duplicate = kept
            .iter()
            .any(|&j| (beliefs[j][0] - b[0]).hypot(beliefs[j][1] - b[1]) < params.merge_radius);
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
