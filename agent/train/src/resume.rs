//! Resumable decoder training.
//!
//! The thesis profile trains a decoder for an hour or more. After every
//! epoch the decoder's training loop (`training::train_decoder`, which uses
//! this module) can write one file, `<stem>.resume.safetensors`, holding everything the rest of the run
//! depends on: the weights, Adam's moments and step count, the shuffled
//! sample order, the positions of the shuffle and dropout RNG streams, the
//! elapsed time and the last losses (the scalars as safetensors metadata).
//! A run resumed from it continues bit for bit as the uninterrupted run
//! would have, and a finished run can be extended with more epochs. The
//! file is written atomically (temporary file, then rename), so an
//! interruption while saving leaves the previous epoch's state.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use aifnav_nn::decoder::Decoder;
use aifnav_nn::safetensors_io::{Entry, read_file, write_file};
use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};
use crate::optim::Adam;
use crate::profile::ProfileSpec;

/// Format tag of the resume file.
pub const RESUME_FORMAT: &str = "aifnav-decoder-resume-1";

/// `<stem>.resume.safetensors`.
pub fn resume_path(stem: &Path) -> PathBuf {
    let name = stem
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    stem.with_file_name(format!("{name}.resume.safetensors"))
}

/// The run a resume file belongs to: resuming under other settings would
/// not continue that run, so every field must match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunIdentity {
    /// Seed of initialisation, shuffling and dropout.
    pub seed: u64,
    /// Training samples.
    pub train_samples: usize,
    /// Validation samples.
    pub val_samples: usize,
    /// The profile numbers the epochs depend on (batch, learning rate and
    /// its schedule); the number of epochs may differ (extending a run)
    /// unless the run anneals (its rate already reached 0).
    pub spec: ProfileSpec,
    /// FNV-1a of the weights file the run started from (fine-tuning).
    pub init: Option<u64>,
}

impl RunIdentity {
    fn fields(&self) -> Vec<(&'static str, String)> {
        let mut f = vec![
            ("seed", self.seed.to_string()),
            ("train_samples", self.train_samples.to_string()),
            ("val_samples", self.val_samples.to_string()),
            ("batch", self.spec.batch.to_string()),
            ("decoder_lr", format!("{:e}", self.spec.decoder_lr)),
            ("lr_step", self.spec.lr_step.to_string()),
            ("lr_gamma", format!("{:e}", self.spec.lr_gamma)),
        ];
        // Only when set, so files of runs without them still match.
        if self.spec.decoder_anneal_epochs > 0 {
            let a = self.spec.decoder_anneal_epochs;
            f.push(("decoder_anneal_epochs", a.to_string()));
            f.push(("decoder_epochs", self.spec.decoder_epochs.to_string()));
        }
        if let Some(h) = self.init {
            f.push(("init", format!("{h:016x}")));
        }
        f
    }
}

/// The state of a decoder run after `epochs_done` epochs.
#[derive(Debug)]
pub struct ResumePoint {
    /// Epochs completed.
    pub epochs_done: usize,
    /// The sample order after the last epoch's shuffle.
    pub order: Vec<usize>,
    /// The shuffle RNG.
    pub shuffle: ChaCha8Rng,
    /// The dropout RNG.
    pub dropout: ChaCha8Rng,
    /// Seconds of training so far.
    pub seconds: f64,
    /// Mean training loss of the last epoch.
    pub train_loss: f64,
    /// Validation loss after the last epoch.
    pub val_loss: f64,
}

/// Writes the state of a run to `<stem>.resume.safetensors`.
pub fn save(
    stem: &Path,
    id: &RunIdentity,
    decoder: &Decoder,
    adam: &Adam,
    point: &ResumePoint,
) -> Result<()> {
    let path = resume_path(stem);
    let params = decoder.params();
    let (m, v) = adam.moments();
    let mut entries = Vec::new();
    for (i, (name, t)) in params.names().zip(params.detached()).enumerate() {
        let dims = t.dims().to_vec();
        entries.push(Entry::f32(
            &format!("weight.{name}"),
            dims.clone(),
            &aifnav_nn::ops::to_vec(&t)?,
        ));
        entries.push(Entry::f32(&format!("adam_m.{name}"), dims.clone(), &m[i]));
        entries.push(Entry::f32(&format!("adam_v.{name}"), dims, &v[i]));
    }
    let order: Vec<String> = point.order.iter().map(usize::to_string).collect();
    let mut meta: HashMap<String, String> = id
        .fields()
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    for (k, v) in [
        ("format", RESUME_FORMAT.to_string()),
        ("epochs_done", point.epochs_done.to_string()),
        ("adam_steps", adam.steps().to_string()),
        ("shuffle_word_pos", point.shuffle.get_word_pos().to_string()),
        ("dropout_word_pos", point.dropout.get_word_pos().to_string()),
        ("seconds", format!("{:e}", point.seconds)),
        ("train_loss", format!("{:e}", point.train_loss)),
        ("val_loss", format!("{:e}", point.val_loss)),
        ("order", order.join(",")),
    ] {
        meta.insert(k.to_string(), v);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| AgentError::file(dir, format!("cannot create directory: {e}")))?;
    }
    write_file(&path, &entries, meta)
}

/// Loads the state saved by [`save`] into `decoder` and `adam` (fresh ones
/// of the same architecture) and returns the rest of it; `shuffle` and
/// `dropout` are the run's freshly seeded RNGs, moved to the saved
/// positions. `None` when there is no resume file. A file of another run
/// (any [`RunIdentity`] field differs), a corrupt one, or one with missing
/// or misshapen tensors is an error naming the file and what is wrong.
pub fn load(
    stem: &Path,
    id: &RunIdentity,
    decoder: &Decoder,
    adam: &mut Adam,
    mut shuffle: ChaCha8Rng,
    mut dropout: ChaCha8Rng,
) -> Result<Option<ResumePoint>> {
    let path = resume_path(stem);
    if !path.exists() {
        return Ok(None);
    }
    let (raw, meta) = read_file(&path)?;
    let get = |k: &str| {
        meta.get(k)
            .ok_or_else(|| AgentError::file(&path, format!("metadata `{k}` is missing")))
    };
    if get("format")? != RESUME_FORMAT {
        return Err(AgentError::file(
            &path,
            format!("format `{}`, expected `{RESUME_FORMAT}`", get("format")?),
        ));
    }
    for (k, want) in id.fields() {
        let have = get(k)?;
        if *have != want {
            return Err(AgentError::file(
                &path,
                format!(
                    "belongs to another run: `{k}` is {have}, this run's is {want} \
                     (delete the file to start afresh)"
                ),
            ));
        }
    }
    fn parse<T: std::str::FromStr>(path: &Path, k: &str, v: &str) -> Result<T> {
        v.parse().map_err(|_| {
            AgentError::file(path, format!("metadata `{k}` = `{v}` is not a valid value"))
        })
    }
    let num = |k: &str| -> Result<f64> { parse(&path, k, get(k)?) };
    let epochs_done: usize = parse(&path, "epochs_done", get("epochs_done")?)?;
    let adam_steps: u64 = parse(&path, "adam_steps", get("adam_steps")?)?;
    shuffle.set_word_pos(parse(&path, "shuffle_word_pos", get("shuffle_word_pos")?)?);
    dropout.set_word_pos(parse(&path, "dropout_word_pos", get("dropout_word_pos")?)?);
    let order_text = get("order")?;
    let order = if order_text.is_empty() {
        Vec::new()
    } else {
        order_text
            .split(',')
            .map(|v| parse::<usize>(&path, "order", v))
            .collect::<Result<Vec<_>>>()?
    };
    let mut sorted = order.clone();
    sorted.sort_unstable();
    if sorted.iter().enumerate().any(|(i, &v)| i != v) || order.len() != id.train_samples {
        return Err(AgentError::file(
            &path,
            format!(
                "the sample order is not a permutation of the {} training samples",
                id.train_samples
            ),
        ));
    }
    let params = decoder.params();
    let tensor = |key: &str| -> Result<Vec<f32>> {
        let t = raw
            .get(key)
            .ok_or_else(|| AgentError::file(&path, format!("tensor `{key}` is missing")))?;
        let v = t
            .to_f32()
            .map_err(|m| AgentError::file(&path, format!("tensor `{key}`: {m}")))?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(AgentError::file(
                &path,
                format!("tensor `{key}` has non-finite values"),
            ));
        }
        Ok(v)
    };
    let mut weights = HashMap::new();
    let (mut m, mut v) = (Vec::new(), Vec::new());
    for (name, t) in params.names().zip(params.detached()) {
        let w = tensor(&format!("weight.{name}"))?;
        let (mm, vv) = (
            tensor(&format!("adam_m.{name}"))?,
            tensor(&format!("adam_v.{name}"))?,
        );
        let n = t.elem_count();
        if w.len() != n || mm.len() != n || vv.len() != n {
            return Err(AgentError::file(
                &path,
                format!("tensors of `{name}` do not have {n} elements"),
            ));
        }
        weights.insert(
            name.to_string(),
            Tensor::from_vec(w, t.dims(), &Device::Cpu)?,
        );
        m.push(mm);
        v.push(vv);
    }
    params.load_map(&weights, &path.display().to_string())?;
    adam.restore(adam_steps, m, v)?;
    Ok(Some(ResumePoint {
        epochs_done,
        order,
        shuffle,
        dropout,
        seconds: num("seconds")?,
        train_loss: num("train_loss")?,
        val_loss: num("val_loss")?,
    }))
}
