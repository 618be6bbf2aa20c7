//! Decoder training from Python, one world at a time (`aifnav._core.train_decoder`),
//! and a model bank assembled from decoders trained apart
//! (`aifnav._core.assemble_bank`): what `aifnav.bank_training` runs as one
//! Ray task per world. The loops are `aifnav-train`'s, the ones `aifnav
//! train` runs.

use std::path::PathBuf;
use std::sync::Arc;

use aifnav_agent::AgentError;
use aifnav_nn::checkpoint::{self, ModelKind, new_meta};
use aifnav_nn::model_bank::{DecoderEntry, ModelBank};
use aifnav_train::dataset::{EnvSource, FrameSource, sample};
use aifnav_train::profile::{Profile, ProfileSpecs};
use aifnav_train::training::{TrainConfig, train_decoder as train_decoder_loop};
use aifnav_train::view_check::check_views;
use pyo3::exceptions::{PyUserWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::agent::agent_err;
use crate::config::{load_world, parse_quality};
use crate::errors::catch_panic;

/// Trains the decoder of one world with a training profile (`thesis`,
/// `quick`, `tiny`; `epochs` overrides its decoder epochs) and writes its
/// checkpoint into the directory `out` (`decoder-<world>.safetensors` and
/// `.json`, the per-epoch log `decoder-<world>.csv`), the GIL released
/// throughout. The world's class (its bank slot) is `class_index`, else the
/// world file's own, else 0. Returns the training summary as a dict
/// (`world`, `class`, `stem`, `epochs`, `train_samples`, `val_samples`,
/// `final_train_loss`, `final_val_loss`, `seconds`, and `views_warning`:
/// the warning of a world some of whose sampled views show nothing of it,
/// also issued as a `UserWarning`, else `None`).
///
/// A world most of whose sampled views show nothing of it is refused with a
/// `ValueError` before training (the check of `aifnav train`).
///
/// Raises `ValueError` (an unknown profile, `epochs` 0, a bad quality),
/// `FileNotFoundError` (no such world file) or `OSError`-like `ValueError`s
/// for files that cannot be written.
#[pyfunction]
#[pyo3(signature = (world, out, profile = "accurate", seed = 0, class_index = None, epochs = None, quality = "default"))]
#[allow(clippy::too_many_arguments)]
pub fn train_decoder<'py>(
    py: Python<'py>,
    world: &str,
    out: PathBuf,
    profile: &str,
    seed: u64,
    class_index: Option<usize>,
    epochs: Option<usize>,
    quality: &str,
) -> PyResult<Bound<'py, PyDict>> {
    catch_panic("train_decoder", || {
        let world = load_world(world)?;
        let profile = Profile::parse(profile).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let mut spec = profile.spec();
        match epochs {
            Some(0) => return Err(PyValueError::new_err("epochs = 0 must be >= 1")),
            Some(n) => spec = spec.with_decoder_epochs(n),
            None => {}
        }
        let quality = parse_quality(quality)?;
        let class = class_index.or(world.class_index()).unwrap_or(0);
        let (summary, info, stem, views_warning) = py
            .detach(|| -> Result<_, AgentError> {
                aifnav_nn::ops::heap_retention::retain_freed_memory();
                let src = EnvSource::new(world, Some(class), quality)?;
                std::fs::create_dir_all(&out)
                    .map_err(|e| AgentError::file(&out, format!("cannot create: {e}")))?;
                let ds = sample(&src, spec.samples_per_world, seed, None)?;
                let views_warning = check_views(&src, &ds)?;
                let (train, val) = (
                    ds.slice(0, spec.train_per_world),
                    ds.slice(spec.train_per_world, ds.len()),
                );
                let stem_name = ModelBank::decoder_stem(src.name());
                let stem = out.join(&stem_name);
                let cfg = TrainConfig {
                    profile,
                    spec,
                    seed,
                    progress: false,
                    csv: Some(out.join(format!("{stem_name}.csv"))),
                    label: format!("decoder {}", src.name()),
                    resume_stem: None,
                    resume: false,
                    init: None,
                };
                let (decoder, summary) = train_decoder_loop(&train, &val, &cfg)?;
                let info = src.world_info();
                let params = decoder.params().num_elements();
                let meta = new_meta(
                    ModelKind::Decoder,
                    vec![info.clone()],
                    params,
                    summary.clone(),
                )
                .with_pose_dim(decoder.pose_dim());
                checkpoint::save_decoder(&stem, &decoder, &meta)?;
                Ok((summary, info, stem_name, views_warning))
            })
            .map_err(agent_err)?;
        let d = PyDict::new(py);
        d.set_item("world", info.name)?;
        d.set_item("class", info.class)?;
        d.set_item("stem", stem)?;
        d.set_item("epochs", summary.epochs)?;
        d.set_item("train_samples", summary.train_samples)?;
        d.set_item("val_samples", summary.val_samples)?;
        d.set_item("final_train_loss", summary.final_train_loss)?;
        d.set_item("final_val_loss", summary.final_val_loss)?;
        d.set_item("seconds", summary.seconds)?;
        if let Some(w) = &views_warning {
            PyErr::warn(
                py,
                &py.get_type::<PyUserWarning>(),
                &std::ffi::CString::new(w.as_str())?,
                1,
            )?;
        }
        d.set_item("views_warning", views_warning)?;
        Ok(d)
    })
}

/// Writes the model bank `out` (`bank.json` and a copy of every decoder)
/// from decoder checkpoints trained apart (`decoders`: their stems, e.g.
/// `parts/squares/decoder-squares`), each in the slot of its world's class;
/// no classifier (a classifier trains on every world's frames at once). The
/// GIL is released.
///
/// Raises `FileNotFoundError` for a missing checkpoint, `ValueError` for a
/// corrupt one, two decoders of one class, a class slot left empty below the
/// highest, or decoders of different pose dimensions.
#[pyfunction]
pub fn assemble_bank(py: Python<'_>, out: PathBuf, decoders: Vec<PathBuf>) -> PyResult<()> {
    if decoders.is_empty() {
        return Err(PyValueError::new_err("at least one decoder is needed"));
    }
    catch_panic("assemble_bank", || {
        py.detach(|| -> Result<(), AgentError> {
            let mut bank = ModelBank::new();
            let mut held: Vec<(usize, String)> = Vec::new();
            for stem in &decoders {
                let (decoder, meta) = checkpoint::load_decoder(stem)?;
                let (class, name) = (meta.worlds[0].class, meta.worlds[0].name.clone());
                if let Some((_, other)) = held.iter().find(|(c, _)| *c == class) {
                    return Err(AgentError::Invalid(format!(
                        "the decoders of `{other}` and `{name}` are both of class {class}; \
                     a bank holds one decoder per class"
                    )));
                }
                held.push((class, name));
                bank.insert_decoder(DecoderEntry {
                    model: Arc::new(decoder),
                    meta,
                });
            }
            bank.decoders()?;
            bank.pose_dim()?;
            bank.save(&out)
        })
        .map_err(agent_err)
    })
}
