//! Checkpoints: weights as safetensors (`<stem>.safetensors`) plus a JSON
//! metadata file (`<stem>.json`) describing the architecture (with a
//! decoder's pose dimension), the world(s), the pose normalisation, the
//! training profile and seed, and the final losses. Loading validates all of it; every problem is an
//! [`AgentError::File`] naming the file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use aifnav_env::Area;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::classifier::{CLASSIFIER_ARCH, Classifier};
use crate::decoder::{Decoder, decoder_arch};
use crate::error::{AgentError, Result};
use crate::init::ParamSet;
use crate::pose_input::{self, POSITION_ONLY};
use crate::profile::{ClassifierRecipe, Profile};
use crate::safetensors_io::{Entry, read_file, read_json_text, stage_file};
use crate::staged_file::StagedFile;

/// Version tag of the checkpoint format.
pub const FORMAT: &str = "aifnav-checkpoint-1";

/// Which network a checkpoint holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// A pose -> image decoder of one world.
    Decoder,
    /// The context classifier over several worlds.
    Classifier,
}

/// A world a model was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldInfo {
    /// World name.
    pub name: String,
    /// Class index (decoder bank slot / classifier output).
    pub class: usize,
    /// The area poses are normalised over: `u = (x - x_min) / (x_max - x_min)`.
    pub area: Area,
    /// Fingerprint of the world and renderer the data came from.
    pub fingerprint: String,
}

/// What a training run reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Profile name.
    pub profile: Profile,
    /// Seed of data sampling, initialisation, shuffling and dropout.
    pub seed: u64,
    /// Epochs run.
    pub epochs: usize,
    /// Training samples.
    pub train_samples: usize,
    /// Validation samples.
    pub val_samples: usize,
    /// Mean training loss of the last epoch (MSE or cross-entropy).
    pub final_train_loss: f64,
    /// Validation loss after the last epoch.
    pub final_val_loss: f64,
    /// Validation accuracy after the last epoch (classifier only).
    pub val_accuracy: Option<f64>,
    /// Wall time of training in seconds.
    pub seconds: f64,
    /// Final epochs whose learning rate annealed to 0 (decoder; 0: none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub anneal_epochs: usize,
    /// The checkpoint the run started from (fine-tuning), if not a fresh
    /// initialisation: its path and what it had reached.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
    /// The classifier's recipe (classifier only; absent in checkpoints
    /// written before it was recorded, which were all the thesis').
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classifier_recipe: Option<ClassifierRecipe>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn position_only() -> usize {
    POSITION_ONLY
}

fn is_position_only(d: &usize) -> bool {
    *d == POSITION_ONLY
}

impl TrainingSummary {
    /// The summary of freshly initialised, untrained weights (tests,
    /// benchmarks and bindings that build a bank without training).
    pub fn untrained(seed: u64) -> Self {
        Self {
            profile: Profile::Tiny,
            seed,
            epochs: 0,
            train_samples: 0,
            val_samples: 0,
            final_train_loss: 0.0,
            final_val_loss: 0.0,
            val_accuracy: None,
            seconds: 0.0,
            anneal_epochs: 0,
            init_from: None,
            classifier_recipe: None,
        }
    }
}

/// The JSON metadata of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// [`FORMAT`].
    pub format: String,
    /// Decoder or classifier.
    pub kind: ModelKind,
    /// Architecture tag ([`decoder_arch`] of [`Self::pose_dim`] or
    /// [`CLASSIFIER_ARCH`]).
    pub architecture: String,
    /// The number of pose coordinates a decoder takes: 2 `(x, y)` (the
    /// default: absent from the JSON, as in every file written before the
    /// heading) or 3 `(x, y, heading)`; 2 for a classifier.
    #[serde(default = "position_only", skip_serializing_if = "is_position_only")]
    pub pose_dim: usize,
    /// Version of `aifnav-nn` (the workspace's version) that wrote it.
    pub crate_version: String,
    /// The world of a decoder, or the classes of a classifier in order.
    pub worlds: Vec<WorldInfo>,
    /// Number of scalar parameters.
    pub parameters: usize,
    /// Training run.
    pub training: TrainingSummary,
}

/// `<stem>.safetensors` and `<stem>.json`.
pub fn paths(stem: &Path) -> (PathBuf, PathBuf) {
    (
        stem.with_extension("safetensors"),
        stem.with_extension("json"),
    )
}

fn save(stem: &Path, params: &ParamSet, meta: &CheckpointMeta) -> Result<()> {
    let (weights, json) = paths(stem);
    if let Some(dir) = stem.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| AgentError::file(dir, format!("cannot create directory: {e}")))?;
    }
    let mut entries = Vec::new();
    for (name, t) in params.names().zip(params.detached()) {
        let v = crate::ops::to_vec(&t)?;
        entries.push(Entry::f32(name, t.dims().to_vec(), &v));
    }
    // The weights carry the identity of their JSON, so a mismatched pair is caught.
    let text = serde_json::to_string_pretty(meta)
        .map_err(|e| AgentError::file(&json, format!("cannot serialise metadata: {e}")))?;
    // Both files are written before either replaces the old pair: a failed
    // write (a full disk) leaves the previous checkpoint whole.
    let staged_weights = stage_file(&weights, &entries, identity(meta))?;
    let staged_json = StagedFile::bytes(&json, text.as_bytes())?;
    staged_weights.commit()?;
    staged_json.commit()
}

fn identity(meta: &CheckpointMeta) -> HashMap<String, String> {
    let worlds: Vec<&str> = meta.worlds.iter().map(|w| w.name.as_str()).collect();
    let mut id = HashMap::from([
        ("format".to_string(), meta.format.clone()),
        ("architecture".to_string(), meta.architecture.clone()),
        ("worlds".to_string(), worlds.join(",")),
        ("seed".to_string(), meta.training.seed.to_string()),
    ]);
    // Only beyond the default, so 2-DoF files stay what they were.
    if !is_position_only(&meta.pose_dim) {
        id.insert("pose_dim".to_string(), meta.pose_dim.to_string());
    }
    id
}

/// Reads and checks the JSON metadata of a checkpoint.
pub fn read_meta(stem: &Path, kind: ModelKind) -> Result<CheckpointMeta> {
    let (_, json) = paths(stem);
    let text = read_json_text(&json)?;
    let meta: CheckpointMeta = serde_json::from_str(&text)
        .map_err(|e| AgentError::file(&json, format!("bad metadata: {e}")))?;
    if meta.format != FORMAT {
        return Err(AgentError::file(
            &json,
            format!("format `{}`, expected `{FORMAT}`", meta.format),
        ));
    }
    if meta.kind != kind {
        return Err(AgentError::file(
            &json,
            format!("holds a {:?}, expected a {kind:?}", meta.kind),
        ));
    }
    let pose_dim = match (kind, pose_input::check(meta.pose_dim)) {
        (ModelKind::Decoder, Ok(d)) | (ModelKind::Classifier, Ok(d @ POSITION_ONLY)) => d,
        (_, Ok(d)) => {
            return Err(AgentError::file(
                &json,
                format!("a classifier takes images, not poses (pose_dim {d})"),
            ));
        }
        (_, Err(e)) => return Err(AgentError::file(&json, e)),
    };
    let arch = match kind {
        ModelKind::Decoder => decoder_arch(pose_dim),
        ModelKind::Classifier => CLASSIFIER_ARCH.to_string(),
    };
    if meta.architecture != arch {
        return Err(AgentError::file(
            &json,
            format!(
                "architecture `{}` is not this build's `{arch}`",
                meta.architecture
            ),
        ));
    }
    let expected_worlds = match kind {
        ModelKind::Decoder => meta.worlds.len() == 1,
        ModelKind::Classifier => !meta.worlds.is_empty(),
    };
    if !expected_worlds {
        return Err(AgentError::file(
            &json,
            format!("{} worlds listed", meta.worlds.len()),
        ));
    }
    Ok(meta)
}

fn load_weights(stem: &Path, params: &ParamSet, meta: &CheckpointMeta) -> Result<()> {
    let (weights, _) = paths(stem);
    let (raw, file_meta) = read_file(&weights)?;
    for (k, v) in identity(meta) {
        if file_meta.get(&k) != Some(&v) {
            return Err(AgentError::file(
                &weights,
                format!(
                    "`{k}` is {:?} but the JSON metadata says `{v}`",
                    file_meta.get(&k)
                ),
            ));
        }
    }
    let mut map = HashMap::new();
    for (name, t) in raw {
        let v = t
            .to_f32()
            .map_err(|m| AgentError::file(&weights, format!("tensor `{name}`: {m}")))?;
        let bad = v.iter().filter(|x| !x.is_finite()).count();
        if bad > 0 {
            return Err(AgentError::file(
                &weights,
                format!("tensor `{name}` has {bad} non-finite values (NaN or infinite weights)"),
            ));
        }
        map.insert(name, Tensor::from_vec(v, t.dims, &Device::Cpu)?);
    }
    params.load_map(&map, &weights.display().to_string())
}

/// Saves a decoder to `<stem>.safetensors` + `<stem>.json`.
pub fn save_decoder(stem: &Path, decoder: &Decoder, meta: &CheckpointMeta) -> Result<()> {
    save(stem, decoder.params(), meta)
}

/// Loads and validates a decoder checkpoint (of the pose dimension its
/// metadata gives).
pub fn load_decoder(stem: &Path) -> Result<(Decoder, CheckpointMeta)> {
    let meta = read_meta(stem, ModelKind::Decoder)?;
    let decoder = Decoder::with_pose_dim(meta.pose_dim, &mut ChaCha8Rng::seed_from_u64(0))?;
    load_weights(stem, decoder.params(), &meta)?;
    Ok((decoder, meta))
}

/// Loads and validates a decoder checkpoint's weights into `decoder` (its
/// variables keep their identity, e.g. for an optimizer holding them); a
/// checkpoint of another pose dimension is an [`AgentError::File`] naming
/// both.
pub fn load_decoder_weights(stem: &Path, decoder: &Decoder) -> Result<CheckpointMeta> {
    let meta = read_meta(stem, ModelKind::Decoder)?;
    if meta.pose_dim != decoder.pose_dim() {
        return Err(AgentError::file(
            &paths(stem).1,
            format!(
                "pose dimension mismatch: the checkpoint's decoder takes {}-coordinate poses, \
                 this decoder {}",
                meta.pose_dim,
                decoder.pose_dim()
            ),
        ));
    }
    load_weights(stem, decoder.params(), &meta)?;
    Ok(meta)
}

/// Saves a classifier to `<stem>.safetensors` + `<stem>.json`.
pub fn save_classifier(stem: &Path, classifier: &Classifier, meta: &CheckpointMeta) -> Result<()> {
    save(stem, classifier.params(), meta)
}

/// Loads and validates a classifier checkpoint.
pub fn load_classifier(stem: &Path) -> Result<(Classifier, CheckpointMeta)> {
    let meta = read_meta(stem, ModelKind::Classifier)?;
    let classifier = Classifier::new(meta.worlds.len(), &mut ChaCha8Rng::seed_from_u64(0))?;
    load_weights(stem, classifier.params(), &meta)?;
    Ok((classifier, meta))
}

impl CheckpointMeta {
    /// This decoder metadata for `pose_dim`-coordinate poses: the pose
    /// dimension and the architecture tag that goes with it.
    pub fn with_pose_dim(mut self, pose_dim: usize) -> Self {
        self.pose_dim = pose_dim;
        if self.kind == ModelKind::Decoder {
            self.architecture = decoder_arch(pose_dim);
        }
        self
    }
}

/// Metadata for a freshly trained model (a decoder of 2-coordinate poses;
/// [`CheckpointMeta::with_pose_dim`] for others).
pub fn new_meta(
    kind: ModelKind,
    worlds: Vec<WorldInfo>,
    parameters: usize,
    training: TrainingSummary,
) -> CheckpointMeta {
    CheckpointMeta {
        format: FORMAT.to_string(),
        kind,
        architecture: match kind {
            ModelKind::Decoder => decoder_arch(POSITION_ONLY),
            ModelKind::Classifier => CLASSIFIER_ARCH.to_string(),
        },
        pose_dim: POSITION_ONLY,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        worlds,
        parameters,
        training,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{ContextModel, GenerativeModel};
    use crate::ops::tests_util::assert_close;

    fn meta(kind: ModelKind, n_worlds: usize, parameters: usize) -> CheckpointMeta {
        let worlds = (0..n_worlds)
            .map(|c| WorldInfo {
                name: format!("w{c}"),
                class: c,
                area: Area {
                    x: [-8.0, 8.0],
                    y: [-8.0, 8.0],
                },
                fingerprint: "test".into(),
            })
            .collect();
        let training = TrainingSummary {
            profile: Profile::Tiny,
            seed: 3,
            epochs: 1,
            train_samples: 1,
            val_samples: 1,
            final_train_loss: 0.5,
            final_val_loss: 0.25,
            val_accuracy: None,
            seconds: 0.0,
            anneal_epochs: 0,
            init_from: None,
            classifier_recipe: None,
        };
        new_meta(kind, worlds, parameters, training)
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("aifnav-ckpt-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn expect_file_err<T: std::fmt::Debug>(r: Result<T>, file: &Path, what: &str) {
        match r {
            Err(AgentError::File { path, message }) => {
                assert_eq!(path, file.display().to_string(), "{what}: {message}");
            }
            other => panic!("{what}: expected a file error, got {other:?}"),
        }
    }

    #[test]
    fn decoder_round_trip_is_exact() {
        let dir = tmp("dec");
        let stem = dir.join("decoder-w0");
        let d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let m = meta(ModelKind::Decoder, 1, d.params().num_elements());
        save_decoder(&stem, &d, &m).unwrap();
        let (d2, m2) = load_decoder(&stem).unwrap();
        assert_eq!(m, m2);
        let mu = Tensor::new(&[[0.25f32, 0.75]], &Device::Cpu).unwrap();
        assert_close(
            &d2.predict(&mu).unwrap(),
            &d.predict(&mu).unwrap(),
            0.0,
            "predict",
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn classifier_round_trip_is_exact() {
        let dir = tmp("cls");
        let stem = dir.join("classifier");
        let c = Classifier::new(3, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        save_classifier(
            &stem,
            &c,
            &meta(ModelKind::Classifier, 3, c.params().num_elements()),
        )
        .unwrap();
        let (c2, _) = load_classifier(&stem).unwrap();
        assert_eq!(c2.num_classes(), 3);
        let x = Tensor::full(0.5f32, (1, 3, 80, 80), &Device::Cpu).unwrap();
        assert_close(
            &c2.logits(&x).unwrap(),
            &c.logits(&x).unwrap(),
            0.0,
            "logits",
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A disk that fills while a checkpoint is written (Linux's `/dev/full`
    /// behind either file's temporary name): an error naming the cause, and
    /// the previous checkpoint loads as it was.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_during_a_checkpoint_write_keeps_the_previous_checkpoint() {
        use crate::staged_file::staging_path;
        let dir = tmp("full");
        let stem = dir.join("decoder-w0");
        let (weights, json) = paths(&stem);
        let old = Decoder::new(&mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let new = Decoder::new(&mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        let m = meta(ModelKind::Decoder, 1, old.params().num_elements());
        save_decoder(&stem, &old, &m).unwrap();
        let before = (
            std::fs::read(&weights).unwrap(),
            std::fs::read(&json).unwrap(),
        );
        for file in [&weights, &json] {
            std::os::unix::fs::symlink("/dev/full", staging_path(file)).unwrap();
            let err = save_decoder(&stem, &new, &m).unwrap_err().to_string();
            assert!(err.contains("No space left on device"), "{err}");
            assert_eq!(
                (
                    std::fs::read(&weights).unwrap(),
                    std::fs::read(&json).unwrap()
                ),
                before
            );
            assert!(!staging_path(&weights).exists() && !staging_path(&json).exists());
            assert!(load_decoder(&stem).is_ok());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_broken_file_is_a_file_error() {
        let dir = tmp("bad");
        let stem = dir.join("decoder-w0");
        let (weights, json) = paths(&stem);
        let d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let m = meta(ModelKind::Decoder, 1, d.params().num_elements());
        let reset = || save_decoder(&stem, &d, &m).unwrap();

        reset();
        std::fs::remove_file(&weights).unwrap();
        expect_file_err(load_decoder(&stem), &weights, "missing weights");

        reset();
        std::fs::remove_file(&json).unwrap();
        expect_file_err(load_decoder(&stem), &json, "missing json");

        reset();
        let bytes = std::fs::read(&weights).unwrap();
        std::fs::write(&weights, &bytes[..bytes.len() - 1000]).unwrap();
        expect_file_err(load_decoder(&stem), &weights, "truncated weights");

        reset();
        let mut bytes = std::fs::read(&weights).unwrap();
        bytes[0..8].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(&weights, &bytes).unwrap();
        expect_file_err(load_decoder(&stem), &weights, "corrupt header");

        reset();
        std::fs::write(&json, "{ not json").unwrap();
        expect_file_err(load_decoder(&stem), &json, "corrupt json");

        reset();
        let mut bad = m.clone();
        bad.architecture = "something else".into();
        std::fs::write(&json, serde_json::to_string(&bad).unwrap()).unwrap();
        expect_file_err(load_decoder(&stem), &json, "wrong architecture");

        reset();
        expect_file_err(
            load_classifier(&stem),
            &json,
            "decoder loaded as classifier",
        );

        // Weights of another world under this JSON: caught by the embedded identity.
        reset();
        let other = dir.join("decoder-w1");
        let mut m1 = m.clone();
        m1.worlds[0].name = "w1".into();
        save_decoder(&other, &d, &m1).unwrap();
        std::fs::copy(paths(&other).0, &weights).unwrap();
        expect_file_err(load_decoder(&stem), &weights, "mismatched pair");

        // Wrong shapes: a classifier's weights with a decoder's identity.
        reset();
        let c = Classifier::new(2, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let stem_c = dir.join("fake");
        save(&stem_c, c.params(), &m).unwrap();
        std::fs::copy(paths(&stem_c).0, &weights).unwrap();
        expect_file_err(load_decoder(&stem), &weights, "wrong tensors");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_three_dof_decoder_round_trips_and_dimensions_are_checked() {
        let dir = tmp("dec3");
        let stem = dir.join("decoder-w0");
        // Seed 10: a decoder whose image is not all zero (a live comparison).
        let d = Decoder::with_pose_dim(3, &mut ChaCha8Rng::seed_from_u64(10)).unwrap();
        let m = meta(ModelKind::Decoder, 1, d.params().num_elements()).with_pose_dim(3);
        assert_eq!(m.architecture, decoder_arch(3));
        assert_ne!(m.architecture, decoder_arch(2));
        save_decoder(&stem, &d, &m).unwrap();
        let text = std::fs::read_to_string(paths(&stem).1).unwrap();
        assert!(text.contains("\"pose_dim\": 3"), "{text}");
        let (d2, m2) = load_decoder(&stem).unwrap();
        assert_eq!((m2.pose_dim, d2.pose_dim(), d2.input_width()), (3, 3, 4));
        assert_eq!(m, m2);
        let mu = Tensor::new(&[[0.25f32, 0.75, 0.6, 0.8]], &Device::Cpu).unwrap();
        let img = d
            .predict(&mu)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(img.iter().any(|v| *v > 0.0));
        assert_close(
            &d2.predict(&mu).unwrap(),
            &d.predict(&mu).unwrap(),
            0.0,
            "predict",
        );
        // Into a 2-DoF decoder (fine-tuning across dimensions): refused,
        // naming both dimensions.
        let two = Decoder::new(&mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        match load_decoder_weights(&stem, &two) {
            Err(AgentError::File { path, message }) => {
                assert!(path.ends_with(".json"), "{path}");
                assert!(
                    message.contains("pose dimension") && message.contains('3'),
                    "{message}"
                );
                assert!(message.contains("this decoder 2"), "{message}");
            }
            other => panic!("expected a file error, got {other:?}"),
        }
        // A 2-DoF JSON has no pose_dim key (files from before the heading).
        let stem2 = dir.join("decoder-w1");
        let m2d = meta(ModelKind::Decoder, 1, two.params().num_elements());
        save_decoder(&stem2, &two, &m2d).unwrap();
        let text = std::fs::read_to_string(paths(&stem2).1).unwrap();
        assert!(!text.contains("pose_dim"), "{text}");
        assert_eq!(load_decoder(&stem2).unwrap().1.pose_dim, 2);
        // A pose dimension the architecture tag does not match, one that
        // does not exist, and a classifier claiming one.
        let (_, json) = paths(&stem);
        for (pose_dim, arch) in [
            (2, decoder_arch(3)),
            (3, decoder_arch(2)),
            (5, decoder_arch(3)),
        ] {
            let mut bad = m.clone();
            bad.pose_dim = pose_dim;
            bad.architecture = arch;
            std::fs::write(&json, serde_json::to_string(&bad).unwrap()).unwrap();
            expect_file_err(load_decoder(&stem), &json, "pose_dim vs architecture");
        }
        let c = Classifier::new(2, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let stem_c = dir.join("classifier");
        let mut mc = meta(ModelKind::Classifier, 2, c.params().num_elements());
        mc.pose_dim = 3;
        save_classifier(&stem_c, &c, &mc).unwrap();
        expect_file_err(
            load_classifier(&stem_c),
            &paths(&stem_c).1,
            "classifier pose_dim",
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
