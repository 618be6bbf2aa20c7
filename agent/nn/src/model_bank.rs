//! A directory of trained models: one decoder per world (indexed by class)
//! and optionally the context classifier, with an index file `bank.json`.
//! The decoders of a bank share one pose dimension ([`ModelBank::pose_dim`]).
//!
//! Layout: `bank.json`, `decoder-<world>.{safetensors,json}`,
//! `classifier.{safetensors,json}`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aifnav_env::Area;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, CheckpointMeta};

/// The model bank directory the main job (`./scripts/reproduce.sh`,
/// `aifnav reproduce --profile quick`) writes: the default of every command
/// and call that reads a bank.
pub const DEFAULT_DIR: &str = "runs/quick/models";
use crate::classifier::Classifier;
use crate::decoder::Decoder;
use crate::error::{AgentError, Result};
use crate::models::{ContextModel, GenerativeModel};

const INDEX: &str = "bank.json";
const INDEX_FORMAT: &str = "aifnav-model-bank-1";

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Index {
    format: String,
    /// Decoder checkpoint stems, index = class.
    decoders: Vec<String>,
    classifier: Option<String>,
}

/// A trained decoder with its metadata.
#[derive(Debug, Clone)]
pub struct DecoderEntry {
    /// The network.
    pub model: Arc<Decoder>,
    /// Its checkpoint metadata (world, area, training).
    pub meta: CheckpointMeta,
}

/// A trained classifier with its metadata.
#[derive(Debug, Clone)]
pub struct ClassifierEntry {
    /// The network.
    pub model: Arc<Classifier>,
    /// Its checkpoint metadata (classes, training).
    pub meta: CheckpointMeta,
}

/// One decoder per world class plus an optional classifier.
#[derive(Debug, Clone, Default)]
pub struct ModelBank {
    /// Index = class; `None` until that class's decoder is inserted.
    decoders: Vec<Option<DecoderEntry>>,
    classifier: Option<ClassifierEntry>,
}

/// The decoders' shared pose dimension, else the first decoder that
/// differs from the first.
fn same_pose_dim<'a>(
    decoders: &[&'a DecoderEntry],
) -> std::result::Result<usize, &'a DecoderEntry> {
    let d = decoders.first().map_or(0, |d| d.meta.pose_dim);
    match decoders.iter().find(|e| e.meta.pose_dim != d) {
        Some(e) => Err(e),
        None => Ok(d),
    }
}

/// What differs between two decoders of a bank: both worlds, both dimensions.
fn mismatch(a: &DecoderEntry, b: &DecoderEntry) -> String {
    format!(
        "the decoder of `{}` takes {}-coordinate poses, that of `{}` {}",
        a.meta.worlds[0].name, a.meta.pose_dim, b.meta.worlds[0].name, b.meta.pose_dim
    )
}

fn stem_name(world: &str) -> String {
    let safe: String = world
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("decoder-{safe}")
}

impl ModelBank {
    /// The checkpoint stem of the decoder of world `world` in a bank
    /// directory (`decoder-<name>`, the name made file-safe).
    pub fn decoder_stem(world: &str) -> String {
        stem_name(world)
    }

    /// An empty bank.
    pub fn new() -> Self {
        Self::default()
    }

    /// Puts a decoder into the slot of its world's class (replacing any).
    pub fn insert_decoder(&mut self, entry: DecoderEntry) {
        let class = entry.meta.worlds[0].class;
        if self.decoders.len() <= class {
            self.decoders.resize_with(class + 1, || None);
        }
        self.decoders[class] = Some(entry);
    }

    /// Sets the classifier.
    pub fn set_classifier(&mut self, entry: ClassifierEntry) {
        self.classifier = Some(entry);
    }

    /// Takes the classifier out of the bank (its files, if saved, stay
    /// where they are; the next save's index no longer lists it).
    pub fn remove_classifier(&mut self) -> Option<ClassifierEntry> {
        self.classifier.take()
    }

    /// The classifier, if any.
    pub fn classifier(&self) -> Option<&ClassifierEntry> {
        self.classifier.as_ref()
    }

    /// The number of decoder slots (the highest class held + 1; some may be
    /// empty).
    pub fn decoders_len(&self) -> usize {
        self.decoders.len()
    }

    /// The decoder of class `class`, if the bank holds one.
    pub fn decoder_slot(&self, class: usize) -> Option<&DecoderEntry> {
        self.decoders.get(class).and_then(Option::as_ref)
    }

    /// The decoders, index = class; an error if a class has none.
    pub fn decoders(&self) -> Result<Vec<&DecoderEntry>> {
        self.decoders
            .iter()
            .enumerate()
            .map(|(i, d)| {
                d.as_ref().ok_or_else(|| {
                    AgentError::Invalid(format!("model bank has no decoder for class {i}"))
                })
            })
            .collect()
    }

    /// The area shared by all decoders (pose normalisation).
    pub fn area(&self) -> Result<Area> {
        let decoders = self.decoders()?;
        let first = decoders
            .first()
            .ok_or_else(|| AgentError::Invalid("model bank has no decoders".into()))?
            .meta
            .worlds[0]
            .area;
        if let Some(d) = decoders.iter().find(|d| d.meta.worlds[0].area != first) {
            return Err(AgentError::Invalid(format!(
                "decoder of `{}` normalises over a different area",
                d.meta.worlds[0].name
            )));
        }
        Ok(first)
    }

    /// The number of pose coordinates the decoders take (2, or 3 with the
    /// heading); an error if there are none or they differ.
    pub fn pose_dim(&self) -> Result<usize> {
        let decoders = self.decoders()?;
        let first = decoders
            .first()
            .ok_or_else(|| AgentError::Invalid("model bank has no decoders".into()))?;
        same_pose_dim(&decoders).map_err(|d| {
            AgentError::Invalid(format!(
                "pose dimension mismatch in the model bank: {}",
                mismatch(first, d)
            ))
        })
    }

    /// The decoders as trait objects, index = class.
    pub fn generative_models(&self) -> Result<Vec<Arc<dyn GenerativeModel>>> {
        Ok(self
            .decoders()?
            .into_iter()
            .map(|d| d.model.clone() as Arc<dyn GenerativeModel>)
            .collect())
    }

    /// The classifier as a trait object.
    pub fn context_model(&self) -> Option<Arc<dyn ContextModel>> {
        self.classifier
            .as_ref()
            .map(|c| c.model.clone() as Arc<dyn ContextModel>)
    }

    /// Writes every model and `bank.json` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let decoders = self.decoders()?;
        std::fs::create_dir_all(dir)
            .map_err(|e| AgentError::file(dir, format!("cannot create: {e}")))?;
        let mut index = Index {
            format: INDEX_FORMAT.into(),
            decoders: Vec::new(),
            classifier: None,
        };
        for d in decoders {
            let stem = stem_name(&d.meta.worlds[0].name);
            checkpoint::save_decoder(&dir.join(&stem), &d.model, &d.meta)?;
            index.decoders.push(stem);
        }
        if let Some(c) = &self.classifier {
            checkpoint::save_classifier(&dir.join("classifier"), &c.model, &c.meta)?;
            index.classifier = Some("classifier".into());
        }
        let path = dir.join(INDEX);
        let text = serde_json::to_string_pretty(&index).expect("index serialises");
        crate::staged_file::write_bytes(&path, text.as_bytes())
    }

    /// Loads a bank written by [`ModelBank::save`] and checks that the
    /// classifier's classes are the decoders' worlds.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(INDEX);
        let text = crate::safetensors_io::read_json_text(&path)?;
        let index: Index = serde_json::from_str(&text)
            .map_err(|e| AgentError::file(&path, format!("bad index: {e}")))?;
        if index.format != INDEX_FORMAT {
            return Err(AgentError::file(
                &path,
                format!("format `{}`, expected `{INDEX_FORMAT}`", index.format),
            ));
        }
        let mut bank = ModelBank::new();
        for (class, stem) in index.decoders.iter().enumerate() {
            let stem_path = dir.join(stem);
            let (model, meta) = checkpoint::load_decoder(&stem_path)?;
            if meta.worlds[0].class != class {
                return Err(AgentError::file(
                    &checkpoint::paths(&stem_path).1,
                    format!(
                        "class {} but listed at slot {class} in {INDEX}",
                        meta.worlds[0].class
                    ),
                ));
            }
            bank.decoders.push(Some(DecoderEntry {
                model: Arc::new(model),
                meta,
            }));
        }
        let loaded: Vec<&DecoderEntry> = bank.decoders.iter().flatten().collect();
        if let Err(d) = same_pose_dim(&loaded) {
            return Err(AgentError::file(
                &path,
                format!("pose dimension mismatch: {}", mismatch(loaded[0], d)),
            ));
        }
        if let Some(stem) = &index.classifier {
            let stem_path = dir.join(stem);
            let (model, meta) = checkpoint::load_classifier(&stem_path)?;
            if let Some(why) = bank.classifier_mismatch(&meta)? {
                return Err(AgentError::file(&checkpoint::paths(&stem_path).1, why));
            }
            bank.classifier = Some(ClassifierEntry {
                model: Arc::new(model),
                meta,
            });
        }
        Ok(bank)
    }

    /// Why a classifier of metadata `meta` does not fit this bank's
    /// decoders (its classes are not their worlds, in class order), or
    /// `None` when it does (or the bank has no decoders yet).
    pub fn classifier_mismatch(&self, meta: &CheckpointMeta) -> Result<Option<String>> {
        if self.decoders.is_empty() {
            return Ok(None);
        }
        let names: Vec<&str> = meta.worlds.iter().map(|w| w.name.as_str()).collect();
        let decoders: Vec<&str> = self
            .decoders()?
            .into_iter()
            .map(|d| d.meta.worlds[0].name.as_str())
            .collect();
        Ok((names != decoders).then(|| {
            format!("classifier classes {names:?} differ from the decoders' worlds {decoders:?}")
        }))
    }

    /// Path of the index file of a bank directory.
    pub fn index_path(dir: &Path) -> PathBuf {
        dir.join(INDEX)
    }
}
