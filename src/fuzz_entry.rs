//! Entry points for untrusted bytes, shared by the cargo-fuzz targets
//! (`fuzz/fuzz_targets/*.rs`) and the corpus replay test
//! (`tests/fuzz_corpus.rs`): one function per target, so CI replays exactly
//! what the fuzzer runs.
//!
//! Each entry returns `Ok` or a clean [`FuzzInputError`]; a panic, an abort
//! or an [`FuzzInputError::Invariant`] is a bug.

use std::path::{Path, PathBuf};

use aifnav_agent::{AgentError, ContextModel, GenerativeModel};
use aifnav_env::{
    Action, EnvBuilder, EnvError, Pose, ResetOptions, World, WorldError, WorldFormat,
};
use aifnav_nn::checkpoint::{load_classifier, load_decoder, paths};
use candle_core::{Device, Tensor};

/// Separates the JSON metadata from the safetensors bytes in a checkpoint
/// bundle (JSON text never holds a raw NUL byte).
pub const BUNDLE_SEPARATOR: u8 = 0;

/// Why an input was refused (clean errors) or what went wrong (`Invariant`).
#[derive(Debug, thiserror::Error)]
pub enum FuzzInputError {
    /// The world text is not UTF-8.
    #[error("not UTF-8 (valid up to byte {valid_up_to})")]
    NotUtf8 {
        /// Length of the valid prefix.
        valid_up_to: usize,
    },
    /// The world file was refused by the parser or the validation.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The env refused the world (building, reset, step).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The checkpoint loader or a model refused the checkpoint.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// The bytes are not a checkpoint bundle (see [`checkpoint_bundle`]).
    #[error("not a checkpoint bundle: {0}")]
    Bundle(String),
    /// The scratch directory could not be written.
    #[error("scratch file {path}: {source}")]
    Scratch {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A property that must hold for every accepted input failed: a bug.
    #[error("invariant violated: {0}")]
    Invariant(String),
}

/// What an accepted world produced.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldOutcome {
    /// Objects in the parsed world.
    pub objects: usize,
    /// `(height, width, 3)` of the rendered frames.
    pub frame_shape: [usize; 3],
    /// Sum of the bytes of the first frame (a cheap witness that it rendered).
    pub frame_sum: u64,
}

/// The world-file target: bytes -> UTF-8 -> TOML or JSON (JSON when the
/// first non-blank character is `{`, as a `.json` file would be read) ->
/// validated [`World`] -> rapier scene and renderer ([`EnvBuilder::build`])
/// -> seeded reset (renders the first frame) -> one step. Also checks that
/// an accepted world round-trips through [`World::to_toml`].
pub fn world_bytes(data: &[u8]) -> Result<WorldOutcome, FuzzInputError> {
    let text = std::str::from_utf8(data).map_err(|e| FuzzInputError::NotUtf8 {
        valid_up_to: e.valid_up_to(),
    })?;
    let format = if text.trim_start().starts_with('{') {
        WorldFormat::Json
    } else {
        WorldFormat::Toml
    };
    let world = World::from_str(text, format, "fuzz-input")?;
    let again = World::from_str(&world.to_toml(), WorldFormat::Toml, "fuzz-input")
        .map_err(|e| FuzzInputError::Invariant(format!("to_toml output refused: {e}")))?;
    if again.spec() != world.spec() {
        return Err(FuzzInputError::Invariant(
            "to_toml does not round-trip the spec".into(),
        ));
    }
    let objects = world.objects().len();
    let mut env = EnvBuilder::new(world).build()?;
    env.reset_in_place(Some(0), ResetOptions::default())?;
    let frame_shape = env.frame_shape();
    let frame_sum = env.frame().as_bytes().iter().map(|&b| u64::from(b)).sum();
    let area = *env.world().area();
    let centre = Pose::new(
        0.5 * (area.x[0] + area.x[1]),
        0.5 * (area.y[0] + area.y[1]),
        env.world().spec().start_yaw,
    );
    let mut frame = env.frame().clone();
    env.render_at(&centre, &mut frame);
    env.step_in_place(Action::Delta {
        dx: 0.3,
        dy: -0.2,
        dyaw: 0.1,
    })?;
    Ok(WorldOutcome {
        objects,
        frame_shape,
        frame_sum,
    })
}

/// What an accepted checkpoint bundle held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckpointOutcome {
    /// A decoder that loaded and predicted one image.
    Decoder,
    /// A classifier with this many classes that loaded and classified one image.
    Classifier(usize),
}

/// The checkpoint target. A bundle is `KIND JSON \0 SAFETENSORS`: one kind
/// byte (`d` decoder, `c` classifier), the checkpoint's JSON metadata, a NUL
/// byte ([`BUNDLE_SEPARATOR`]) and the safetensors file. The two parts are
/// written to `<scratch>/bundle.{json,safetensors}` and loaded with the real
/// loaders ([`load_decoder`] / [`load_classifier`]); an accepted model then
/// runs one forward pass.
pub fn checkpoint_bundle(data: &[u8], scratch: &Path) -> Result<CheckpointOutcome, FuzzInputError> {
    let (&kind, rest) = data
        .split_first()
        .ok_or_else(|| FuzzInputError::Bundle("empty".into()))?;
    let sep = rest
        .iter()
        .position(|&b| b == BUNDLE_SEPARATOR)
        .ok_or_else(|| FuzzInputError::Bundle("no NUL separator".into()))?;
    let (json, weights) = (&rest[..sep], &rest[sep + 1..]);
    let stem = scratch.join("bundle");
    let (weights_path, json_path) = paths(&stem);
    write_scratch(&json_path, json)?;
    write_scratch(&weights_path, weights)?;
    match kind {
        b'd' => {
            let (decoder, _) = load_decoder(&stem)?;
            let mu = Tensor::new(&[[0.5f32, 0.5]], &Device::Cpu).map_err(AgentError::from)?;
            let image = decoder.predict(&mu)?;
            let [c, h, w] = decoder.image_shape();
            if image.dims() != [1, c, h, w] {
                return Err(FuzzInputError::Invariant(format!(
                    "decoder predicted {:?}, expected [1, {c}, {h}, {w}]",
                    image.dims()
                )));
            }
            Ok(CheckpointOutcome::Decoder)
        }
        b'c' => {
            let (classifier, meta) = load_classifier(&stem)?;
            let images = Tensor::zeros((1, 3, 80, 80), candle_core::DType::F32, &Device::Cpu)
                .map_err(AgentError::from)?;
            let logits = classifier.logits(&images)?;
            let n = classifier.num_classes();
            if logits.dims() != [1, n] || n != meta.worlds.len() {
                return Err(FuzzInputError::Invariant(format!(
                    "classifier of {} worlds gave logits {:?}",
                    meta.worlds.len(),
                    logits.dims()
                )));
            }
            Ok(CheckpointOutcome::Classifier(n))
        }
        other => Err(FuzzInputError::Bundle(format!(
            "kind byte {other:#04x}, expected `d` or `c`"
        ))),
    }
}

/// Builds a bundle from a checkpoint on disk (`<stem>.json` and
/// `<stem>.safetensors`), e.g. to seed the corpus.
pub fn bundle_from_checkpoint(kind: u8, stem: &Path) -> std::io::Result<Vec<u8>> {
    let (weights, json) = paths(stem);
    let mut out = vec![kind];
    out.extend(std::fs::read(json)?);
    out.push(BUNDLE_SEPARATOR);
    out.extend(std::fs::read(weights)?);
    Ok(out)
}

/// A scratch directory unique to this process and thread, created on demand.
pub fn scratch_dir() -> Result<PathBuf, FuzzInputError> {
    let dir = std::env::temp_dir().join(format!(
        "aifnav-fuzz-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).map_err(|source| FuzzInputError::Scratch {
        path: dir.display().to_string(),
        source,
    })?;
    Ok(dir)
}

fn write_scratch(path: &Path, bytes: &[u8]) -> Result<(), FuzzInputError> {
    std::fs::write(path, bytes).map_err(|source| FuzzInputError::Scratch {
        path: path.display().to_string(),
        source,
    })
}
