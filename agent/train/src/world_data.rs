//! A world's training data as every trainer takes it: `samples_per_world`
//! frames sampled (or read from the cache), checked for empty views
//! ([`view_check`](crate::view_check)), and split into the first
//! `train_per_world` for training and the rest for validation. `aifnav
//! train`, Python's `train_decoder` and `train_classifier` (Ray tasks) all
//! take it from here, so their splits are the same frames.

use std::path::Path;

use crate::dataset::{Dataset, EnvSource, sample};
use crate::error::Result;
use crate::profile::ProfileSpec;
use crate::view_check::check_views;

/// One world's training and validation sets.
#[derive(Debug)]
pub struct WorldData {
    /// The first `train_per_world` frames.
    pub train: Dataset,
    /// The rest.
    pub val: Dataset,
    /// The views check's warning, if some views show nothing of the world.
    pub views_warning: Option<String>,
}

impl WorldData {
    /// Samples `src` by `spec` and `seed` (through the cache in `cache`,
    /// if any), refuses degenerate views, and splits.
    pub fn sample(
        src: &EnvSource,
        spec: &ProfileSpec,
        seed: u64,
        cache: Option<&Path>,
    ) -> Result<Self> {
        let ds = sample(src, spec.samples_per_world, seed, cache)?;
        let views_warning = check_views(src, &ds)?;
        Ok(Self {
            train: ds.slice(0, spec.train_per_world),
            val: ds.slice(spec.train_per_world, ds.len()),
            views_warning,
        })
    }
}
