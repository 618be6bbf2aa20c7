//! Decoder training from Python, one world at a time (`aifnav._core.train_decoder`),
//! the context classifier over several (`aifnav._core.train_classifier`), and
//! a model bank assembled from models trained apart
//! (`aifnav._core.assemble_bank`): what `aifnav.bank_training` runs as one
//! Ray task per world, and one for the classifier. The loops are
//! `aifnav-train`'s, the ones `aifnav train` runs.

use std::path::PathBuf;
use std::sync::Arc;

use aifnav_agent::AgentError;
use aifnav_nn::checkpoint::{self, ModelKind, TrainingSummary, WorldInfo, new_meta};
use aifnav_nn::model_bank::{ClassifierEntry, DecoderEntry, ModelBank};
use aifnav_train::dataset::{EnvSource, FrameSource};
use aifnav_train::profile::{Profile, ProfileSpecs};
use aifnav_train::training::{
    TrainConfig, train_classifier as train_classifier_loop, train_decoder as train_decoder_loop,
};
use aifnav_train::world_data::WorldData;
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
                let data = WorldData::sample(&src, &spec, seed, None)?;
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
                let (decoder, summary) = train_decoder_loop(&data.train, &data.val, &cfg)?;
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
                Ok((summary, info, stem_name, data.views_warning))
            })
            .map_err(agent_err)?;
        let d = summary_dict(py, &summary, &views_warning.into_iter().collect::<Vec<_>>())?;
        d.set_item("world", info.name)?;
        d.set_item("class", info.class)?;
        d.set_item("stem", stem)?;
        Ok(d)
    })
}

/// The training summary as a dict (`epochs`, `train_samples`,
/// `val_samples`, `final_train_loss`, `final_val_loss`, `val_accuracy`,
/// `seconds`, `views_warning`), each of `views_warnings` issued as a
/// `UserWarning` (joined into `views_warning`; `None` without any).
fn summary_dict<'py>(
    py: Python<'py>,
    summary: &TrainingSummary,
    views_warnings: &[String],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("epochs", summary.epochs)?;
    d.set_item("train_samples", summary.train_samples)?;
    d.set_item("val_samples", summary.val_samples)?;
    d.set_item("final_train_loss", summary.final_train_loss)?;
    d.set_item("final_val_loss", summary.final_val_loss)?;
    d.set_item("val_accuracy", summary.val_accuracy)?;
    d.set_item("seconds", summary.seconds)?;
    for w in views_warnings {
        PyErr::warn(
            py,
            &py.get_type::<PyUserWarning>(),
            &std::ffi::CString::new(w.as_str())?,
            1,
        )?;
    }
    let joined = (!views_warnings.is_empty()).then(|| views_warnings.join("; "));
    d.set_item("views_warning", joined)?;
    Ok(d)
}

/// Trains the context classifier of the worlds `worlds`, world `i` as class
/// `classes[i]` (the bank slots of their decoders: together `0..N-1`), with
/// a training profile's classifier recipe and the same frames its decoders
/// train on (each world's dataset by `seed`), the loop `aifnav train
/// --classifier yes` runs, the GIL released; writes `classifier.safetensors`
/// / `.json` and the per-epoch log `classifier.csv` into `out`. Returns the
/// summary dict of [`train_decoder`] with `worlds` (in class order), `stem`
/// and `val_accuracy`.
///
/// Raises `ValueError` (fewer than 2 worlds, `classes` not a permutation of
/// `0..N-1` or not one per world, an unknown profile, a bad quality, a world
/// most of whose views show nothing of it) or `FileNotFoundError`.
#[pyfunction]
#[pyo3(signature = (worlds, classes, out, profile = "accurate", seed = 0, quality = "default"))]
pub fn train_classifier<'py>(
    py: Python<'py>,
    worlds: Vec<String>,
    classes: Vec<usize>,
    out: PathBuf,
    profile: &str,
    seed: u64,
    quality: &str,
) -> PyResult<Bound<'py, PyDict>> {
    catch_panic("train_classifier", || {
        if worlds.len() < 2 {
            return Err(PyValueError::new_err(format!(
                "a classifier needs at least 2 worlds, got {}",
                worlds.len()
            )));
        }
        let mut sorted = classes.clone();
        sorted.sort_unstable();
        if classes.len() != worlds.len() || sorted != (0..worlds.len()).collect::<Vec<_>>() {
            return Err(PyValueError::new_err(format!(
                "classes {classes:?} must give each of the {} worlds one of 0..{}",
                worlds.len(),
                worlds.len()
            )));
        }
        let loaded = worlds
            .iter()
            .map(|w| load_world(w))
            .collect::<PyResult<Vec<_>>>()?;
        let profile = Profile::parse(profile).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let spec = profile.spec();
        let quality = parse_quality(quality)?;
        let (summary, infos, warnings) = py
            .detach(|| -> Result<_, AgentError> {
                aifnav_nn::ops::heap_retention::retain_freed_memory();
                let mut srcs = loaded
                    .into_iter()
                    .zip(&classes)
                    .map(|(w, &c)| EnvSource::new(w, Some(c), quality))
                    .collect::<Result<Vec<_>, _>>()?;
                srcs.sort_by_key(|s| s.class());
                std::fs::create_dir_all(&out)
                    .map_err(|e| AgentError::file(&out, format!("cannot create: {e}")))?;
                let (mut train, mut val, mut warnings) = (Vec::new(), Vec::new(), Vec::new());
                for src in &srcs {
                    let data = WorldData::sample(src, &spec, seed, None)?;
                    train.push(data.train);
                    val.push(data.val);
                    warnings.extend(data.views_warning);
                }
                let cfg = TrainConfig {
                    profile,
                    spec,
                    seed,
                    progress: false,
                    csv: Some(out.join("classifier.csv")),
                    label: "classifier".into(),
                    resume_stem: None,
                    resume: false,
                    init: None,
                };
                let (classifier, summary) = train_classifier_loop(&train, &val, &cfg)?;
                let infos: Vec<WorldInfo> = srcs.iter().map(FrameSource::world_info).collect();
                let params = classifier.params().num_elements();
                let meta = new_meta(
                    ModelKind::Classifier,
                    infos.clone(),
                    params,
                    summary.clone(),
                );
                checkpoint::save_classifier(&out.join(CLASSIFIER_STEM), &classifier, &meta)?;
                Ok((summary, infos, warnings))
            })
            .map_err(agent_err)?;
        let d = summary_dict(py, &summary, &warnings)?;
        let names: Vec<String> = infos.into_iter().map(|w| w.name).collect();
        d.set_item("worlds", names)?;
        d.set_item("stem", CLASSIFIER_STEM)?;
        Ok(d)
    })
}

/// The classifier's checkpoint stem in `train_classifier`'s `out`.
const CLASSIFIER_STEM: &str = "classifier";

/// Writes the model bank `out` (`bank.json` and a copy of every model)
/// from checkpoints trained apart: `decoders` (their stems, e.g.
/// `parts/0/decoder-squares`), each in the slot of its world's class, and
/// optionally the `classifier` of [`train_classifier`] (its stem), whose
/// classes must be the decoders' worlds in class order. The GIL is
/// released.
///
/// Raises `FileNotFoundError` for a missing checkpoint, `ValueError` for a
/// corrupt one, two decoders of one class, a class slot left empty below the
/// highest, decoders of different pose dimensions, or a classifier of other
/// worlds.
#[pyfunction]
#[pyo3(signature = (out, decoders, classifier = None))]
pub fn assemble_bank(
    py: Python<'_>,
    out: PathBuf,
    decoders: Vec<PathBuf>,
    classifier: Option<PathBuf>,
) -> PyResult<()> {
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
            if let Some(stem) = &classifier {
                let (model, meta) = checkpoint::load_classifier(stem)?;
                if let Some(why) = bank.classifier_mismatch(&meta)? {
                    return Err(AgentError::Invalid(format!("{}: {why}", stem.display())));
                }
                bank.set_classifier(ClassifierEntry {
                    model: Arc::new(model),
                    meta,
                });
            }
            bank.save(&out)
        })
        .map_err(agent_err)
    })
}
