//! The bad-input matrix, Rust side: one table of cases, each one
//! bad input to one layer (env actions, poses, env config, world files,
//! model files, agent config, agent inputs, the CLI binary), each ending in a
//! specific error type and a message substring, never a panic, an abort or
//! a hang; after every case the layer is shown to still work (a valid reset
//! and step, a valid load, a valid agent step). `docs/bad-input.md` holds
//! the same table (checked by `docs_list_every_case`). The numerical-safety
//! tests (NaN, huge and diverging models) follow the table.

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use aifnav::agent::context::EvidenceConfig;
use aifnav::agent::policy::{EfeConfig, MovesConfig};
use aifnav::agent::{
    Agent, AgentConfig, AgentError, AgentModels, ContextRule, GenerativeModel, Goal, InferenceMode,
    PolicyRule, rollout,
};
use aifnav::env::{
    Action, ActionMode, Area, Env, EnvBuilder, EnvError, Pose, PoseError, ResetOptions, Task,
    VectorEnv, World, WorldError, WorldFormat,
};
use aifnav::nn::checkpoint::{self, ModelKind, TrainingSummary, WorldInfo, new_meta};
use aifnav::nn::classifier::Classifier;
use aifnav::nn::decoder::Decoder;
use aifnav::nn::model_bank::{ClassifierEntry, DecoderEntry, ModelBank};
use aifnav::nn::safetensors_io::{Entry, read_file, write_file};
use aifnav_testkit::analytic::GaussianBlobModel;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------- outcomes

/// What a case ended in.
enum Failure {
    Env(EnvError),
    World(WorldError),
    Agent(AgentError),
    /// The CLI binary exited with this code and stderr.
    Cli(i32, String),
}

impl From<EnvError> for Failure {
    fn from(e: EnvError) -> Self {
        Failure::Env(e)
    }
}
impl From<WorldError> for Failure {
    fn from(e: WorldError) -> Self {
        Failure::World(e)
    }
}
impl From<AgentError> for Failure {
    fn from(e: AgentError) -> Self {
        Failure::Agent(e)
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Env(e) => write!(f, "{e}"),
            Failure::World(e) => write!(f, "{e}"),
            Failure::Agent(e) => write!(f, "{e}"),
            Failure::Cli(_, stderr) => write!(f, "{stderr}"),
        }
    }
}

fn world_kind(e: &WorldError) -> &'static str {
    match e {
        WorldError::Io { .. } => "WorldError::Io",
        WorldError::NotUtf8 { .. } => "WorldError::NotUtf8",
        WorldError::Parse { .. } => "WorldError::Parse",
        WorldError::Invalid { .. } => "WorldError::Invalid",
        WorldError::UnknownBuiltin(_) => "WorldError::UnknownBuiltin",
    }
}

fn env_kind(e: &EnvError) -> &'static str {
    match e {
        EnvError::World(w) => world_kind(w),
        EnvError::Pose(PoseError::NonFinite(_)) => "PoseError::NonFinite",
        EnvError::Pose(PoseError::OutsideArea { .. }) => "PoseError::OutsideArea",
        EnvError::Pose(PoseError::Collision { .. }) => "PoseError::Collision",
        EnvError::Pose(PoseError::HeadingOutOfRange(_)) => "PoseError::HeadingOutOfRange",
        EnvError::Action(_) => "EnvError::Action",
        EnvError::Config(_) => "EnvError::Config",
        EnvError::State(_) => "EnvError::State",
        EnvError::NoFreePose { .. } => "EnvError::NoFreePose",
    }
}

/// The error type of a failure as the table names it.
fn kind(f: &Failure) -> String {
    match f {
        Failure::Env(e) => env_kind(e).into(),
        Failure::World(e) => world_kind(e).into(),
        Failure::Agent(AgentError::Env(e)) => env_kind(e).into(),
        Failure::Agent(AgentError::File { .. }) => "AgentError::File".into(),
        Failure::Agent(AgentError::Invalid(_)) => "AgentError::Invalid".into(),
        Failure::Agent(AgentError::Tensor(_)) => "AgentError::Tensor".into(),
        Failure::Cli(code, _) => format!("exit {code}"),
    }
}

type Outcome = Result<(), Failure>;

// ---------------------------------------------------------------- fixture

/// The analytic world of the agent cases: a blob on a 3x12x12 image.
const SHAPE: [usize; 3] = [3, 12, 12];
const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};

fn blob() -> Arc<GaussianBlobModel> {
    Arc::new(GaussianBlobModel::new(SHAPE, 0.2, vec![0.8, 0.5, 0.3], vec![0.1; 3]).unwrap())
}

/// What the analytic world shows at a metric position, `(1, C, H, W)`.
fn view(m: &GaussianBlobModel, p: [f64; 2]) -> Tensor {
    m.frame(AREA.normalize(p[0], p[1])).unwrap()
}

/// Variances scaled to the 432-pixel blob (as in `agent/tests/agent_api.rs`).
fn agent_config() -> AgentConfig {
    AgentConfig::default()
        .with_sigma_o(20.0)
        .with_sigma_mu(20.0)
}

/// The global mode under the expected-free-energy policy `e`.
fn efe_config(e: EfeConfig) -> AgentConfig {
    agent_config()
        .with_mode(InferenceMode::Global)
        .with_action_mode(ActionMode::Delta)
        .with_policy(PolicyRule::ExpectedFreeEnergy(e))
}

fn new_agent(config: AgentConfig) -> Result<Agent, AgentError> {
    Agent::new(AgentModels::single(blob(), AREA), config)
}

/// Shared state of the cases: an env, an agent, a scratch directory and a
/// valid model bank to copy and break.
struct Fixture {
    env: Env,
    agent: Agent,
    dir: PathBuf,
    bank: PathBuf,
    /// A fresh copy of `bank` for the current case.
    scratch: PathBuf,
}

fn summary() -> TrainingSummary {
    TrainingSummary::untrained(0)
}

fn world_info(name: &str, class: usize) -> WorldInfo {
    WorldInfo {
        name: name.into(),
        class,
        area: AREA,
        fingerprint: "bad-input".into(),
    }
}

/// A bank of one untrained decoder, of the world `name` at class 0.
fn write_one_decoder_bank(dir: &Path, name: &str) {
    let mut bank = ModelBank::new();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let d = Decoder::new(&mut rng).unwrap();
    let n = d.params().num_elements();
    bank.insert_decoder(DecoderEntry {
        model: Arc::new(d),
        meta: new_meta(ModelKind::Decoder, vec![world_info(name, 0)], n, summary()),
    });
    bank.save(dir).unwrap();
}

/// A bank of untrained decoders for squares and circles plus the classifier.
fn write_bank(dir: &Path) {
    let mut bank = ModelBank::new();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for (class, name) in ["squares", "circles"].into_iter().enumerate() {
        let d = Decoder::new(&mut rng).unwrap();
        let n = d.params().num_elements();
        bank.insert_decoder(DecoderEntry {
            model: Arc::new(d),
            meta: new_meta(
                ModelKind::Decoder,
                vec![world_info(name, class)],
                n,
                summary(),
            ),
        });
    }
    let c = Classifier::new(2, &mut rng).unwrap();
    let n = c.params().num_elements();
    bank.set_classifier(ClassifierEntry {
        model: Arc::new(c),
        meta: new_meta(
            ModelKind::Classifier,
            vec![world_info("squares", 0), world_info("circles", 1)],
            n,
            summary(),
        ),
    });
    bank.save(dir).unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

impl Fixture {
    fn new() -> Fixture {
        let dir = std::env::temp_dir().join(format!("aifnav-bad-input-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let bank = dir.join("bank");
        write_bank(&bank);
        let env = EnvBuilder::new(World::builtin("squares").unwrap())
            .task(Task::Navigation)
            .build()
            .unwrap();
        Fixture {
            env,
            agent: new_agent(agent_config()).unwrap(),
            scratch: dir.join("scratch"),
            dir,
            bank,
        }
    }

    /// A file in the scratch directory.
    fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `bytes` to a scratch file and loads it as a world.
    fn world_file(&self, name: &str, bytes: impl AsRef<[u8]>) -> Outcome {
        let p = self.file(name);
        std::fs::write(&p, bytes).unwrap();
        World::from_file(&p)?;
        Ok(())
    }

    /// A fresh copy of the valid bank in `scratch`.
    fn fresh_bank(&self) -> &Path {
        copy_dir(&self.bank, &self.scratch);
        &self.scratch
    }

    fn reset_env(&mut self) -> Outcome {
        self.env.reset(Some(0), ResetOptions::default())?;
        Ok(())
    }

    /// Proof that `layer` still works after a case.
    fn check_usable(&mut self, layer: Layer) -> Result<(), String> {
        self.use_layer(layer)
            .map_err(|e| format!("not usable afterwards: {} ({e})", kind(&e)))
    }

    /// A valid use of `layer`.
    fn use_layer(&mut self, layer: Layer) -> Outcome {
        {
            match layer {
                Layer::Action | Layer::Pose | Layer::EnvConfig => {
                    self.env.reset(Some(0), ResetOptions::default())?;
                    let a = self.env.action_from_normalized(&[0.5, -0.5])?;
                    self.env.step(a)?;
                    Ok(())
                }
                Layer::WorldFile => {
                    let w = World::from_str(
                        &World::builtin("circles")?.to_toml(),
                        WorldFormat::Toml,
                        "ok.toml",
                    )?;
                    let opts = ResetOptions {
                        world: Some(w),
                        ..Default::default()
                    };
                    self.env.reset(Some(1), opts)?;
                    self.env.step(Action::Goto {
                        x: 1.0,
                        y: 1.0,
                        yaw: None,
                    })?;
                    Ok(())
                }
                Layer::ModelFile => {
                    let bank = ModelBank::load(&self.bank)?;
                    let mut agent =
                        Agent::new(AgentModels::from_bank(&bank)?, AgentConfig::thesis())?;
                    agent.reset([0.0, 0.0])?;
                    Ok(())
                }
                Layer::AgentConfig | Layer::AgentInput => {
                    let m = blob();
                    self.agent.reset([1.0, -1.0])?;
                    let r = self.agent.step(&view(&m, [0.0, 0.0]), None)?;
                    if !r.health.is_ok() {
                        return Err(Failure::Cli(0, format!("unhealthy step {:?}", r.health)));
                    }
                    Ok(())
                }
                Layer::Cli => Ok(()),
            }
        }
    }
}

// ---------------------------------------------------------------- CLI

fn cli(args: &[&str]) -> Outcome {
    cli_env(args, &[])
}

/// `aifnav train --world WORLD --profile tiny --out OUT`, uncached, quiet,
/// without the bank's check.
fn train_tiny(world: &str, out: &str) -> Outcome {
    cli(&[
        "train",
        "--world",
        world,
        "--profile",
        "tiny",
        "--out",
        out,
        "--no-cache",
        "--quiet",
        "--check-runs",
        "0",
    ])
}

/// `cli` with extra environment variables.
fn cli_env(args: &[&str], vars: &[(&str, &str)]) -> Outcome {
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(args)
        .envs(vars.iter().copied())
        .env_remove("RUST_BACKTRACE")
        .current_dir(std::env::temp_dir())
        .output()
        .expect("the aifnav binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    match out.status.code() {
        Some(0) => Ok(()),
        Some(code) => Err(Failure::Cli(code, stderr)),
        None => Err(Failure::Cli(-1, format!("killed by a signal: {stderr}"))),
    }
}

/// `aifnav localize` on the fixture's bank, with extra arguments.
fn localize(fx: &Fixture, extra: &[&str]) -> Outcome {
    let models = fx.bank.display().to_string();
    let mut args = vec![
        "localize",
        "--models",
        models.as_str(),
        "--truth",
        "0,0",
        "--steps",
        "1",
    ];
    args.extend_from_slice(extra);
    cli(&args)
}

// ---------------------------------------------------------------- helpers

/// The squares world with a 1 m pillar at (2, 2) inside the area.
fn pillar_world() -> World {
    let text = World::builtin("squares").unwrap().to_toml()
        + "\n[[objects]]\nname = \"pillar\"\nshape = \"box\"\ncenter = [2.0, 2.0, 0.5]\n\
           size = [1.0, 1.0, 1.0]\nrgb = [10, 10, 10]\n";
    World::from_str(&text, WorldFormat::Toml, "pillar.toml").unwrap()
}

/// The squares world as TOML with `from` replaced by `to` (once).
fn squares_with(from: &str, to: &str) -> String {
    let base = World::builtin("squares").unwrap().to_toml();
    assert!(base.contains(from), "`{from}` not in the squares TOML");
    base.replacen(from, to, 1)
}

fn reset_at(fx: &mut Fixture, pose: Option<Pose>, goal: Option<Pose>) -> Outcome {
    fx.env.reset(
        Some(0),
        ResetOptions {
            pose,
            goal,
            world: None,
        },
    )?;
    Ok(())
}

fn step_normalized(fx: &mut Fixture, a: &[f64]) -> Outcome {
    fx.reset_env()?;
    let a = fx.env.action_from_normalized(a)?;
    fx.env.step(a)?;
    Ok(())
}

fn step_raw(fx: &mut Fixture, a: Action) -> Outcome {
    fx.reset_env()?;
    fx.env.step(a)?;
    Ok(())
}

fn build(b: EnvBuilder) -> Outcome {
    b.build()?;
    Ok(())
}

fn squares() -> EnvBuilder {
    EnvBuilder::new(World::builtin("squares").unwrap())
}

fn agent_with(config: AgentConfig) -> Outcome {
    new_agent(config)?;
    Ok(())
}

fn agent_step(fx: &mut Fixture, obs: &Tensor, goal: Option<&Tensor>) -> Outcome {
    fx.agent.reset([0.0, 0.0])?;
    let goal = goal.map(Goal::new).transpose()?;
    fx.agent.step(obs, goal.as_ref())?;
    Ok(())
}

/// Rewrites the decoder-squares weights with `edit` applied to its tensors
/// (keeping the identity metadata), then loads the bank.
fn edit_weights(
    fx: &Fixture,
    edit: impl FnOnce(&mut Vec<(String, Vec<usize>, Vec<f32>)>),
) -> Outcome {
    let dir = fx.fresh_bank();
    let path = dir.join("decoder-squares.safetensors");
    let (tensors, meta) = read_file(&path)?;
    let mut list: Vec<(String, Vec<usize>, Vec<f32>)> = tensors
        .into_iter()
        .map(|(n, t)| {
            let v = t.to_f32().unwrap();
            (n, t.dims, v)
        })
        .collect();
    list.sort_by(|a, b| a.0.cmp(&b.0));
    edit(&mut list);
    let entries: Vec<Entry> = list
        .iter()
        .map(|(n, d, v)| Entry::f32(n, d.clone(), v))
        .collect();
    write_file(&path, &entries, meta)?;
    ModelBank::load(dir)?;
    Ok(())
}

/// Rewrites the decoder-squares JSON metadata with `edit`, then loads.
fn edit_meta(fx: &Fixture, edit: impl FnOnce(&mut serde_json::Value)) -> Outcome {
    let dir = fx.fresh_bank();
    let path = dir.join("decoder-squares.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&path, v.to_string()).unwrap();
    ModelBank::load(dir)?;
    Ok(())
}

/// Replaces a file of a fresh bank copy with `bytes` (or deletes it), then loads.
fn with_bank_file(fx: &Fixture, name: &str, bytes: Option<&[u8]>) -> Outcome {
    let dir = fx.fresh_bank();
    match bytes {
        Some(b) => std::fs::write(dir.join(name), b).unwrap(),
        None => std::fs::remove_file(dir.join(name)).unwrap(),
    }
    ModelBank::load(dir)?;
    Ok(())
}

fn truncated_weights(fx: &mut Fixture) -> Outcome {
    let bytes = std::fs::read(fx.bank.join("decoder-squares.safetensors")).unwrap();
    with_bank_file(
        fx,
        "decoder-squares.safetensors",
        Some(&bytes[..bytes.len() / 2]),
    )
}

// ---------------------------------------------------------------- the table

/// The layer a case feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layer {
    Action,
    Pose,
    EnvConfig,
    WorldFile,
    ModelFile,
    AgentConfig,
    AgentInput,
    Cli,
}

impl Layer {
    fn name(self) -> &'static str {
        match self {
            Layer::Action => "env action",
            Layer::Pose => "env pose",
            Layer::EnvConfig => "env config",
            Layer::WorldFile => "world file",
            Layer::ModelFile => "model file",
            Layer::AgentConfig => "agent config",
            Layer::AgentInput => "agent input",
            Layer::Cli => "CLI",
        }
    }
}

/// One row of the matrix.
struct Case {
    name: &'static str,
    layer: Layer,
    /// The bad input, in words (the docs table's column).
    input: &'static str,
    /// The expected error type (see [`kind`]).
    error: &'static str,
    /// A substring of the expected message.
    message: &'static str,
    run: fn(&mut Fixture) -> Outcome,
}

macro_rules! case {
    ($name:literal, $layer:ident, $input:literal, $error:literal, $message:literal, $run:expr) => {
        Case {
            name: $name,
            layer: Layer::$layer,
            input: $input,
            error: $error,
            message: $message,
            run: $run,
        }
    };
}

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

fn cases() -> Vec<Case> {
    vec![
        // env actions
        case!(
            "action_nan",
            Action,
            "normalised `[NaN, 0]`",
            "EnvError::Action",
            "action[0] = NaN is not finite",
            |fx| step_normalized(fx, &[NAN, 0.0])
        ),
        case!(
            "action_inf",
            Action,
            "normalised `[0, inf]`",
            "EnvError::Action",
            "action[1] = inf is not finite",
            |fx| step_normalized(fx, &[0.0, INF])
        ),
        case!(
            "action_huge",
            Action,
            "normalised `[1e300, 0]`",
            "EnvError::Action",
            "outside [-1, 1]",
            |fx| step_normalized(fx, &[1e300, 0.0])
        ),
        case!(
            "action_too_long",
            Action,
            "3 components for a 2-d action",
            "EnvError::Action",
            "expected 2 components",
            |fx| step_normalized(fx, &[0.0, 0.0, 0.0])
        ),
        case!(
            "action_empty",
            Action,
            "0 components",
            "EnvError::Action",
            "got 0",
            |fx| step_normalized(fx, &[])
        ),
        case!(
            "goto_nan",
            Action,
            "`Action::Goto { x: NaN }`",
            "EnvError::Action",
            "not finite",
            |fx| step_raw(
                fx,
                Action::Goto {
                    x: NAN,
                    y: 0.0,
                    yaw: None
                }
            )
        ),
        case!(
            "delta_inf_turn",
            Action,
            "`Action::Delta { dyaw: -inf }`",
            "EnvError::Action",
            "not finite",
            |fx| step_raw(
                fx,
                Action::Delta {
                    dx: 0.0,
                    dy: 0.0,
                    dyaw: -INF
                }
            )
        ),
        case!(
            "step_before_reset",
            Action,
            "`step` on a new env",
            "EnvError::State",
            "call reset before step",
            |_| {
                let mut env = squares().build()?;
                env.step(Action::Goto {
                    x: 0.0,
                    y: 0.0,
                    yaw: None,
                })?;
                Ok(())
            }
        ),
        case!(
            "step_after_end",
            Action,
            "`step` after the episode terminated",
            "EnvError::State",
            "the episode has ended",
            |fx| {
                reset_at(
                    fx,
                    Some(Pose::new(0.0, 0.0, 1.0)),
                    Some(Pose::new(0.5, 0.0, 1.0)),
                )?;
                fx.env.step(Action::Goto {
                    x: 0.5,
                    y: 0.0,
                    yaw: None,
                })?;
                fx.env.step(Action::Goto {
                    x: 0.0,
                    y: 0.0,
                    yaw: None,
                })?;
                Ok(())
            }
        ),
        case!(
            "vector_nan_row",
            Action,
            "vector env batch with NaN in env 1",
            "EnvError::Action",
            "env 1",
            |_| {
                let mut v = VectorEnv::new(&squares(), 2)?;
                v.reset(Some(0))?;
                v.step(&[0.5, 0.5, NAN, 0.0])?;
                Ok(())
            }
        ),
        case!(
            "vector_short_batch",
            Action,
            "vector env batch of 3 values for 2 x 2",
            "EnvError::Action",
            "expected 2 x 2 = 4 action values, got 3",
            |_| {
                let mut v = VectorEnv::new(&squares(), 2)?;
                v.reset(Some(0))?;
                v.step(&[0.5, 0.5, 0.0])?;
                Ok(())
            }
        ),
        // env poses
        case!(
            "pose_heading_out_of_range",
            Pose,
            "reset pose (0, 0, heading 4)",
            "PoseError::HeadingOutOfRange",
            "outside [-pi, pi]",
            |fx| reset_at(fx, Some(Pose::new(0.0, 0.0, 4.0)), None)
        ),
        case!(
            "goal_heading_nan",
            Pose,
            "reset goal (1, 1, heading NaN)",
            "PoseError::NonFinite",
            "non-finite",
            |_| {
                let mut env = EnvBuilder::new(World::builtin("busy_room")?)
                    .task(Task::Navigation)
                    .build()?;
                env.reset(
                    Some(0),
                    ResetOptions {
                        goal: Some(Pose::new(1.0, 1.0, NAN)),
                        ..Default::default()
                    },
                )?;
                Ok(())
            }
        ),
        case!(
            "drive_nan_turn",
            Action,
            "`Action::Drive { turn: NaN }`",
            "EnvError::Action",
            "not finite",
            |fx| step_raw(
                fx,
                Action::Drive {
                    forward: 0.1,
                    turn: NAN
                }
            )
        ),
        case!(
            "pose_outside_area",
            Pose,
            "reset pose (50, 0)",
            "PoseError::OutsideArea",
            "outside the robot area",
            |fx| reset_at(fx, Some(Pose::new(50.0, 0.0, 0.0)), None)
        ),
        case!(
            "pose_in_object",
            Pose,
            "reset pose inside a pillar",
            "PoseError::Collision",
            "overlaps object `pillar`",
            |_| {
                let mut env = EnvBuilder::new(pillar_world()).build()?;
                env.reset(
                    Some(0),
                    ResetOptions {
                        pose: Some(Pose::new(2.0, 2.0, 0.0)),
                        ..Default::default()
                    },
                )?;
                Ok(())
            }
        ),
        case!(
            "pose_nan",
            Pose,
            "reset pose (0, NaN)",
            "PoseError::NonFinite",
            "non-finite coordinate",
            |fx| reset_at(fx, Some(Pose::new(0.0, NAN, 0.0)), None)
        ),
        case!(
            "pose_inf_yaw",
            Pose,
            "reset pose with yaw inf",
            "PoseError::NonFinite",
            "non-finite coordinate",
            |fx| reset_at(fx, Some(Pose::new(0.0, 0.0, INF)), None)
        ),
        case!(
            "goal_outside_area",
            Pose,
            "navigation goal (0, -90)",
            "PoseError::OutsideArea",
            "outside the robot area",
            |fx| reset_at(fx, None, Some(Pose::new(0.0, -90.0, 0.0)))
        ),
        case!(
            "goal_in_object",
            Pose,
            "navigation goal inside a pillar",
            "PoseError::Collision",
            "pillar",
            |_| {
                let mut env = EnvBuilder::new(pillar_world())
                    .task(Task::Navigation)
                    .build()?;
                env.reset(
                    Some(0),
                    ResetOptions {
                        goal: Some(Pose::new(2.2, 1.9, 0.0)),
                        ..Default::default()
                    },
                )?;
                Ok(())
            }
        ),
        case!(
            "area_filled",
            Pose,
            "a world whose one object covers the area",
            "EnvError::NoFreePose",
            "could not sample a free pose",
            |_| {
                let w = World::from_str(
                    &squares_with("size = [1.0, 1.0, 21.4855]", "size = [100.0, 100.0, 100.0]")
                        .replacen(
                            "center = [6.56483, 17.8523, 3.01458]",
                            "center = [0.0, 0.0, 0.0]",
                            1,
                        ),
                    WorldFormat::Toml,
                    "filled.toml",
                )?;
                EnvBuilder::new(w)
                    .build()?
                    .reset(Some(0), ResetOptions::default())?;
                Ok(())
            }
        ),
        // env config
        case!(
            "max_step_negative",
            EnvConfig,
            "`max_step = -1`",
            "EnvError::Config",
            "max_step = -1 must be finite and > 0",
            |_| build(squares().max_step(-1.0))
        ),
        case!(
            "success_radius_nan",
            EnvConfig,
            "`success_radius = NaN`",
            "EnvError::Config",
            "success_radius = NaN",
            |_| build(squares().success_radius(NAN))
        ),
        case!(
            "max_turn_inf",
            EnvConfig,
            "`max_turn = inf`",
            "EnvError::Config",
            "max_turn = inf",
            |_| build(squares().max_turn(INF))
        ),
        case!(
            "max_episode_steps_zero",
            EnvConfig,
            "`max_episode_steps = 0`",
            "EnvError::Config",
            "max_episode_steps must be >= 1",
            |_| build(squares().max_episode_steps(0))
        ),
        case!(
            "turn_with_drive_actions",
            EnvConfig,
            "`turn = true` with `action_mode = drive`",
            "EnvError::Config",
            "drive actions always turn",
            |_| build(squares().turn(true).action_mode(ActionMode::Drive))
        ),
        case!(
            "heading_tolerance_too_wide",
            EnvConfig,
            "`heading_tolerance = 4` (> pi)",
            "EnvError::Config",
            "heading_tolerance = 4 must be <= pi",
            |_| build(squares().heading_tolerance(4.0))
        ),
        // world files
        case!(
            "world_empty",
            WorldFile,
            "an empty file",
            "WorldError::Parse",
            "missing field",
            |fx| fx.world_file("empty.toml", "")
        ),
        case!(
            "world_truncated",
            WorldFile,
            "the first 300 bytes of squares.toml",
            "WorldError::Parse",
            "truncated.toml",
            |fx| {
                let t = World::builtin("squares").unwrap().to_toml();
                fx.world_file("truncated.toml", &t.as_bytes()[..300])
            }
        ),
        case!(
            "world_truncated_json",
            WorldFile,
            "half of a JSON world",
            "WorldError::Parse",
            "EOF while parsing",
            |fx| {
                let j = serde_json::to_string(World::builtin("squares").unwrap().spec()).unwrap();
                fx.world_file("truncated.json", &j.as_bytes()[..j.len() / 2])
            }
        ),
        case!(
            "world_unknown_field",
            WorldFile,
            "top-level `colour = 3`",
            "WorldError::Parse",
            "unknown field `colour`",
            |fx| fx.world_file(
                "unknown.toml",
                format!(
                    "colour = 3\n{}",
                    World::builtin("squares").unwrap().to_toml()
                )
            )
        ),
        case!(
            "world_unknown_object_field",
            WorldFile,
            "an object with `wobble = 1`",
            "WorldError::Parse",
            "unknown field `wobble`",
            |fx| fx.world_file(
                "wobble.toml",
                squares_with(
                    "size = [1.0, 1.0, 21.4855]",
                    "size = [1.0, 1.0, 21.4855]\nwobble = 1"
                )
            )
        ),
        case!(
            "world_wrong_type",
            WorldFile,
            "`name = 3`",
            "WorldError::Parse",
            "invalid type",
            |fx| fx.world_file("type.toml", squares_with("name = \"squares\"", "name = 3"))
        ),
        case!(
            "world_box_with_radius",
            WorldFile,
            "a box with `radius`",
            "WorldError::Parse",
            "a box takes `size`",
            |fx| fx.world_file(
                "radius.toml",
                squares_with(
                    "size = [1.0, 1.0, 21.4855]",
                    "size = [1.0, 1.0, 21.4855]\nradius = 1.0"
                )
            )
        ),
        case!(
            "world_negative_size",
            WorldFile,
            "object size `[1, -1, 21.5]`",
            "WorldError::Invalid",
            "objects[0].size`: -1 must be > 0",
            |fx| fx.world_file(
                "negative.toml",
                squares_with("size = [1.0, 1.0, 21.4855]", "size = [1.0, -1.0, 21.4855]")
            )
        ),
        case!(
            "world_nan_coordinate",
            WorldFile,
            "object centre `[nan, 17.9, 3]`",
            "WorldError::Invalid",
            "objects[0].center`: NaN is not a finite value",
            |fx| fx.world_file(
                "nan.toml",
                squares_with("center = [6.56483,", "center = [nan,")
            )
        ),
        case!(
            "world_huge_coordinate",
            WorldFile,
            "object centre x = 1e9",
            "WorldError::Invalid",
            "not a finite value within +-100000",
            |fx| fx.world_file(
                "far.toml",
                squares_with("center = [6.56483,", "center = [1e9,")
            )
        ),
        case!(
            "world_inverted_area",
            WorldFile,
            "`area.x = [8, -8]`",
            "WorldError::Invalid",
            "minimum 8 must be below maximum -8",
            |fx| fx.world_file(
                "area.toml",
                squares_with("x = [-8.0, 8.0]", "x = [8.0, -8.0]")
            )
        ),
        case!(
            "world_repeats_overlap",
            WorldFile,
            "aliased_wall's tile (3.1 m) repeated every 3 m",
            "WorldError::Invalid",
            "repeats[0].step`: the copies overlap",
            |fx| fx.world_file(
                "overlap.toml",
                World::builtin("aliased_wall").unwrap().to_toml().replacen(
                    "step = [4.0, 0.0, 0.0]",
                    "step = [3.0, 0.0, 0.0]",
                    1
                )
            )
        ),
        case!(
            "world_infinite_area",
            WorldFile,
            "`area.y = [-inf, 8]`",
            "WorldError::Invalid",
            "area.y",
            |fx| fx.world_file(
                "inf.toml",
                squares_with("y = [-8.0, 8.0]", "y = [-inf, 8.0]")
            )
        ),
        case!(
            "world_robot_too_big",
            WorldFile,
            "robot 20 m long in a 16 m area",
            "WorldError::Invalid",
            "the robot does not fit",
            |fx| fx.world_file(
                "robot.toml",
                squares_with(
                    "size = [0.281, 0.306, 0.141]",
                    "size = [20.0, 0.306, 0.141]"
                )
            )
        ),
        case!(
            "world_bad_camera",
            WorldFile,
            "`hfov = 3.5` (over pi)",
            "WorldError::Invalid",
            "camera.hfov",
            |fx| fx.world_file("hfov.toml", squares_with("hfov = 1.085595", "hfov = 3.5"))
        ),
        case!(
            "world_zero_output_px",
            WorldFile,
            "`output_px = [0, 80]`",
            "WorldError::Invalid",
            "camera.output_px",
            |fx| fx.world_file(
                "px.toml",
                squares_with("output_px = [80, 80]", "output_px = [0, 80]")
            )
        ),
        case!(
            "world_huge_class_index",
            WorldFile,
            "`class_index = 1000000000`",
            "WorldError::Invalid",
            "exceeds the limit of 1023",
            |fx| fx.world_file(
                "class.toml",
                squares_with("class_index = 0", "class_index = 1000000000")
            )
        ),
        case!(
            "world_zero_objects",
            WorldFile,
            "`objects = []` (JSON)",
            "WorldError::Invalid",
            "a world needs at least one object",
            |fx| {
                let mut v =
                    serde_json::to_value(World::builtin("squares").unwrap().spec()).unwrap();
                v["objects"] = serde_json::json!([]);
                fx.world_file("empty.json", v.to_string())
            }
        ),
        case!(
            "world_too_many_objects",
            WorldFile,
            "5,000 objects (JSON, 1 MB)",
            "WorldError::Invalid",
            "5000 objects exceed the limit of 4096",
            |fx| {
                let mut v =
                    serde_json::to_value(World::builtin("squares").unwrap().spec()).unwrap();
                let o = v["objects"][0].clone();
                v["objects"] = serde_json::Value::Array(vec![o; 5000]);
                fx.world_file("many.json", v.to_string())
            }
        ),
        case!(
            "world_huge_file",
            WorldFile,
            "a 5 MiB file",
            "WorldError::Invalid",
            "exceeds the limit of 4194304 bytes",
            |fx| fx.world_file("huge.toml", vec![b'#'; 5 << 20])
        ),
        case!(
            "world_endless_file",
            WorldFile,
            "`/dev/zero` (never ends)",
            "WorldError::Invalid",
            "exceeds the limit of 4194304 bytes",
            |_| {
                World::from_file("/dev/zero")?;
                Ok(())
            }
        ),
        case!(
            "world_not_utf8",
            WorldFile,
            "bytes `ff fe 00`",
            "WorldError::NotUtf8",
            "not valid UTF-8 (byte 0)",
            |fx| fx.world_file("binary.toml", b"\xff\xfe\x00 not text")
        ),
        case!(
            "world_missing",
            WorldFile,
            "a path that does not exist",
            "WorldError::Io",
            "cannot read world file",
            |fx| {
                World::from_file(fx.file("nowhere.toml"))?;
                Ok(())
            }
        ),
        case!(
            "world_directory",
            WorldFile,
            "a directory",
            "WorldError::Io",
            "Is a directory",
            |fx| {
                World::from_file(&fx.dir)?;
                Ok(())
            }
        ),
        case!(
            "world_unknown_builtin",
            WorldFile,
            "`World::builtin(\"sqares\")`",
            "WorldError::UnknownBuiltin",
            "built-in worlds: squares, circles, two_walls",
            |_| {
                World::builtin("sqares")?;
                Ok(())
            }
        ),
        // model files
        case!(
            "bank_missing_dir",
            ModelFile,
            "a directory that does not exist",
            "AgentError::File",
            "bank.json: cannot read",
            |fx| {
                ModelBank::load(&fx.file("no-bank"))?;
                Ok(())
            }
        ),
        case!(
            "bank_corrupt_index",
            ModelFile,
            "`bank.json` = `{not json`",
            "AgentError::File",
            "bank.json: bad index",
            |fx| with_bank_file(fx, "bank.json", Some(&b"{not json"[..]))
        ),
        case!(
            "bank_wrong_format",
            ModelFile,
            "`bank.json` of another format",
            "AgentError::File",
            "expected `aifnav-model-bank-1`",
            |fx| with_bank_file(
                fx,
                "bank.json",
                Some(&br#"{"format": "other-2", "decoders": [], "classifier": null}"#[..])
            )
        ),
        case!(
            "weights_missing",
            ModelFile,
            "no `decoder-squares.safetensors`",
            "AgentError::File",
            "decoder-squares.safetensors: cannot read",
            |fx| with_bank_file(fx, "decoder-squares.safetensors", None)
        ),
        case!(
            "weights_truncated",
            ModelFile,
            "weights cut to half",
            "AgentError::File",
            "not a valid safetensors file",
            truncated_weights
        ),
        case!(
            "weights_corrupt_header",
            ModelFile,
            "header length `u64::MAX`",
            "AgentError::File",
            "not a valid safetensors file",
            |fx| with_bank_file(
                fx,
                "decoder-squares.safetensors",
                Some(&u64::MAX.to_le_bytes()[..])
            )
        ),
        case!(
            "weights_huge_file",
            ModelFile,
            "a 2 GiB (sparse) weights file",
            "AgentError::File",
            "exceeds the limit of 1073741824 bytes",
            |fx| {
                let dir = fx.fresh_bank();
                std::fs::File::create(dir.join("decoder-squares.safetensors"))
                    .unwrap()
                    .set_len(2 << 30)
                    .unwrap();
                ModelBank::load(dir)?;
                Ok(())
            }
        ),
        case!(
            "weights_wrong_shape",
            ModelFile,
            "`fc1.weight` reshaped",
            "AgentError::File",
            "has shape",
            |fx| edit_weights(fx, |l| {
                let t = l
                    .iter_mut()
                    .find(|t| t.0.starts_with("fc1.weight"))
                    .unwrap();
                let n = t.1.iter().product::<usize>();
                t.1 = vec![n];
            })
        ),
        case!(
            "weights_missing_tensor",
            ModelFile,
            "one tensor removed",
            "AgentError::File",
            "missing tensor",
            |fx| edit_weights(fx, |l| {
                l.remove(0);
            })
        ),
        case!(
            "weights_nan",
            ModelFile,
            "a NaN weight",
            "AgentError::File",
            "1 non-finite values",
            |fx| edit_weights(fx, |l| l[0].2[0] = f32::NAN)
        ),
        case!(
            "meta_missing",
            ModelFile,
            "no `decoder-squares.json`",
            "AgentError::File",
            "decoder-squares.json: cannot read",
            |fx| with_bank_file(fx, "decoder-squares.json", None)
        ),
        case!(
            "meta_corrupt_json",
            ModelFile,
            "`decoder-squares.json` = `{ not json`",
            "AgentError::File",
            "bad metadata",
            |fx| with_bank_file(fx, "decoder-squares.json", Some(&b"{ not json"[..]))
        ),
        case!(
            "meta_unknown_field",
            ModelFile,
            "metadata with `colour`",
            "AgentError::File",
            "unknown field `colour`",
            |fx| edit_meta(fx, |v| v["colour"] = 1.into())
        ),
        case!(
            "meta_other_architecture",
            ModelFile,
            "metadata of another architecture",
            "AgentError::File",
            "is not this build's",
            |fx| edit_meta(fx, |v| v["architecture"] = "resnet-50".into())
        ),
        case!(
            "meta_other_world",
            ModelFile,
            "metadata naming circles for squares' weights",
            "AgentError::File",
            "`worlds` is Some(\"squares\") but the JSON metadata says `circles`",
            |fx| edit_meta(fx, |v| v["worlds"][0]["name"] = "circles".into())
        ),
        case!(
            "meta_other_kind",
            ModelFile,
            "a decoder's metadata saying classifier",
            "AgentError::File",
            "holds a Classifier, expected a Decoder",
            |fx| edit_meta(fx, |v| v["kind"] = "classifier".into())
        ),
        case!(
            "meta_wrong_slot",
            ModelFile,
            "decoder of class 1 listed at slot 0",
            "AgentError::File",
            "class 1 but listed at slot 0",
            |fx| edit_meta(fx, |v| v["worlds"][0]["class"] = 1.into())
        ),
        case!(
            "classifier_other_worlds",
            ModelFile,
            "classifier classes in another order",
            "AgentError::File",
            "differ from the decoders' worlds",
            |fx| {
                let dir = fx.fresh_bank();
                let (c, mut meta) = checkpoint::load_classifier(&dir.join("classifier"))?;
                meta.worlds.swap(0, 1);
                checkpoint::save_classifier(&dir.join("classifier"), &c, &meta)?;
                ModelBank::load(dir)?;
                Ok(())
            }
        ),
        // agent config
        case!(
            "sigma_o_zero",
            AgentConfig,
            "`sigma_o = 0`",
            "AgentError::Invalid",
            "sigma_o must be finite and > 0, got 0",
            |_| agent_with(agent_config().with_sigma_o(0.0))
        ),
        case!(
            "sigma_o_negative",
            AgentConfig,
            "`sigma_o = -5`",
            "AgentError::Invalid",
            "sigma_o must be finite and > 0, got -5",
            |_| agent_with(agent_config().with_sigma_o(-5.0))
        ),
        case!(
            "sigma_mu_nan",
            AgentConfig,
            "`sigma_mu = NaN`",
            "AgentError::Invalid",
            "sigma_mu must be finite and > 0, got NaN",
            |_| agent_with(agent_config().with_sigma_mu(NAN))
        ),
        case!(
            "dt_zero",
            AgentConfig,
            "`dt = 0`",
            "AgentError::Invalid",
            "dt must be finite and > 0, got 0",
            |_| agent_with(agent_config().with_dt(0.0))
        ),
        case!(
            "dt_negative",
            AgentConfig,
            "`dt = -0.02`",
            "AgentError::Invalid",
            "dt must be finite and > 0, got -0.02",
            |_| agent_with(agent_config().with_dt(-0.02))
        ),
        case!(
            "dt_inf",
            AgentConfig,
            "`dt = inf`",
            "AgentError::Invalid",
            "dt must be finite and > 0, got inf",
            |_| agent_with(agent_config().with_dt(INF))
        ),
        case!(
            "beta_negative",
            AgentConfig,
            "`beta = -1`",
            "AgentError::Invalid",
            "beta",
            |_| agent_with(agent_config().with_beta(-1.0))
        ),
        case!(
            "memory_zero",
            AgentConfig,
            "`memory = 0` (n = 0)",
            "AgentError::Invalid",
            "memory = 0 must be within 1..=",
            |_| agent_with(agent_config().with_memory(0))
        ),
        case!(
            "memory_huge",
            AgentConfig,
            "`memory = 2^40`",
            "AgentError::Invalid",
            "memory = 1099511627776 must be within",
            |_| agent_with(agent_config().with_memory(1 << 40))
        ),
        case!(
            "hypotheses_zero",
            AgentConfig,
            "global mode, `hypotheses = 0` (K = 0)",
            "AgentError::Invalid",
            "global.hypotheses must be >= 1",
            |_| {
                let mut c = agent_config().with_mode(InferenceMode::Global);
                c.global.hypotheses = 0;
                agent_with(c)
            }
        ),
        case!(
            "hypotheses_huge",
            AgentConfig,
            "global mode, `hypotheses = 10^12`",
            "AgentError::Invalid",
            "exceeds the limit of 65536",
            |_| {
                let mut c = agent_config().with_mode(InferenceMode::Global);
                c.global.hypotheses = 1_000_000_000_000;
                agent_with(c)
            }
        ),
        case!(
            "action_bounds_inverted",
            AgentConfig,
            "`action_bounds = [1, 0]`",
            "AgentError::Invalid",
            "lo < hi",
            |_| agent_with(agent_config().with_action_bounds(1.0, 0.0))
        ),
        case!(
            "max_delta_zero",
            AgentConfig,
            "`max_delta = 0`",
            "AgentError::Invalid",
            "max_delta must be finite and > 0",
            |_| agent_with(agent_config().with_max_delta(0.0))
        ),
        case!(
            "efe_candidates_empty",
            AgentConfig,
            "`policy = expected_free_energy` with `candidates = []`",
            "AgentError::Invalid",
            "the candidate set is empty",
            |_| agent_with(efe_config(EfeConfig {
                candidates: Some(vec![]),
                ..EfeConfig::default()
            }))
        ),
        case!(
            "efe_candidates_nonfinite",
            AgentConfig,
            "`policy = expected_free_energy` with a candidate `[inf, 0]`",
            "AgentError::Invalid",
            "candidate 1 [inf, 0.0] is not finite",
            |_| agent_with(efe_config(EfeConfig {
                candidates: Some(vec![vec![0.0, 0.0], vec![f64::INFINITY, 0.0]]),
                ..EfeConfig::default()
            }))
        ),
        case!(
            "efe_horizon_zero",
            AgentConfig,
            "`policy = expected_free_energy` with `horizon = 0`",
            "AgentError::Invalid",
            "horizon = 0 is outside the supported depths 1..=3",
            |_| agent_with(efe_config(EfeConfig {
                horizon: 0,
                ..EfeConfig::default()
            }))
        ),
        case!(
            "efe_horizon_too_deep",
            AgentConfig,
            "`policy = expected_free_energy` with `horizon = 4`",
            "AgentError::Invalid",
            "horizon = 4 is outside the supported depths 1..=3",
            |_| agent_with(efe_config(EfeConfig {
                horizon: 4,
                ..EfeConfig::default()
            }))
        ),
        case!(
            "efe_thesis_mode",
            AgentConfig,
            "`policy = expected_free_energy` in `mode = thesis`",
            "AgentError::Invalid",
            "it needs mode = global",
            |_| agent_with(
                agent_config()
                    .with_action_mode(ActionMode::Delta)
                    .with_policy(PolicyRule::ExpectedFreeEnergy(EfeConfig::default()))
            )
        ),
        case!(
            "efe_absolute_actions",
            AgentConfig,
            "`policy = expected_free_energy` with `action_mode = absolute`",
            "AgentError::Invalid",
            "it needs action_mode = delta",
            |_| agent_with(
                agent_config()
                    .with_mode(InferenceMode::Global)
                    .with_policy(PolicyRule::ExpectedFreeEnergy(EfeConfig::default()))
            )
        ),
        case!(
            "scripted_moves_empty",
            AgentConfig,
            "`policy = scripted_moves` with `moves = []`",
            "AgentError::Invalid",
            "the move list is empty",
            |_| agent_with(
                agent_config()
                    .with_action_mode(ActionMode::Delta)
                    .with_policy(PolicyRule::ScriptedMoves(MovesConfig { moves: vec![] }))
            )
        ),
        case!(
            "initial_context_missing",
            AgentConfig,
            "`initial_context = 3` with 1 decoder",
            "AgentError::Invalid",
            "initial_context 3 but only 1 decoders",
            |_| agent_with(agent_config().with_initial_context(3))
        ),
        case!(
            "no_decoders",
            AgentConfig,
            "an empty decoder list",
            "AgentError::Invalid",
            "at least one decoder is needed",
            |_| {
                Agent::new(
                    AgentModels {
                        decoders: vec![],
                        classifier: None,
                        area: AREA,
                    },
                    agent_config(),
                )?;
                Ok(())
            }
        ),
        case!(
            "degenerate_area",
            AgentConfig,
            "area `x = [0, 0]`",
            "AgentError::Invalid",
            "degenerate area",
            |_| {
                Agent::new(
                    AgentModels::single(
                        blob(),
                        Area {
                            x: [0.0, 0.0],
                            y: [0.0, 1.0],
                        },
                    ),
                    agent_config(),
                )?;
                Ok(())
            }
        ),
        // agent inputs
        case!(
            "reset_no_hypotheses",
            AgentInput,
            "`reset_hypotheses(&[])` (K = 0)",
            "AgentError::Invalid",
            "at least one belief hypothesis",
            |fx| {
                fx.agent.reset_hypotheses(&[], [0.0, 0.0])?;
                Ok(())
            }
        ),
        case!(
            "reset_nan",
            AgentInput,
            "reset belief `[NaN, 0]`",
            "AgentError::Invalid",
            "non-finite position",
            |fx| {
                fx.agent.reset([NAN, 0.0])?;
                Ok(())
            }
        ),
        case!(
            "reset_far_outside",
            AgentInput,
            "reset belief `[1e9, 0]` m",
            "AgentError::Invalid",
            "area extents outside the area",
            |fx| {
                fx.agent.reset([1e9, 0.0])?;
                Ok(())
            }
        ),
        case!(
            "obs_wrong_shape",
            AgentInput,
            "a `(1, 3, 8, 8)` observation for 12x12 decoders",
            "AgentError::Invalid",
            "observation is [3, 8, 8], the decoders predict [3, 12, 12]",
            |fx| {
                agent_step(
                    fx,
                    &Tensor::zeros((1, 3, 8, 8), candle_core::DType::F32, &Device::Cpu).unwrap(),
                    None,
                )
            }
        ),
        case!(
            "obs_wrong_rank",
            AgentInput,
            "a `(2, 3, 12, 12)` batch",
            "AgentError::Invalid",
            "must be (C, H, W) or (1, C, H, W)",
            |fx| {
                agent_step(
                    fx,
                    &Tensor::zeros((2, 3, 12, 12), candle_core::DType::F32, &Device::Cpu).unwrap(),
                    None,
                )
            }
        ),
        case!(
            "obs_integer",
            AgentInput,
            "a `u8` observation tensor",
            "AgentError::Invalid",
            "must be float",
            |fx| {
                agent_step(
                    fx,
                    &Tensor::zeros((3, 12, 12), candle_core::DType::U8, &Device::Cpu).unwrap(),
                    None,
                )
            }
        ),
        case!(
            "obs_nan",
            AgentInput,
            "an observation full of NaN",
            "AgentError::Invalid",
            "observation has non-finite values",
            |fx| {
                agent_step(
                    fx,
                    &Tensor::full(f32::NAN, (3, 12, 12), &Device::Cpu).unwrap(),
                    None,
                )
            }
        ),
        case!(
            "goal_wrong_shape",
            AgentInput,
            "a goal of `(3, 12, 11)`",
            "AgentError::Invalid",
            "goal is [3, 12, 11]",
            |fx| {
                let obs = view(&blob(), [0.0, 0.0]);
                agent_step(
                    fx,
                    &obs,
                    Some(
                        &Tensor::zeros((3, 12, 11), candle_core::DType::F32, &Device::Cpu).unwrap(),
                    ),
                )
            }
        ),
        case!(
            "truth_inf",
            AgentInput,
            "`step_with_truth` at `[inf, 0]`",
            "AgentError::Invalid",
            "non-finite true position",
            |fx| {
                fx.agent
                    .step_with_truth(&view(&blob(), [0.0, 0.0]), None, [INF, 0.0])?;
                Ok(())
            }
        ),
        case!(
            "rollout_before_reset",
            AgentInput,
            "`rollout` on an env never reset",
            "EnvError::State",
            "call reset before step",
            |fx| {
                let mut env = squares().build()?;
                rollout(&mut fx.agent, &mut env, 1)?;
                Ok(())
            }
        ),
        case!(
            "rollout_in_a_heading_world",
            AgentInput,
            "`rollout` of a 2-DoF agent in a room (heading sampled)",
            "AgentError::Invalid",
            "pose dimension mismatch",
            |fx| {
                let mut env = EnvBuilder::new(World::builtin("busy_room")?).build()?;
                env.reset(Some(0), ResetOptions::default())?;
                rollout(&mut fx.agent, &mut env, 1)?;
                Ok(())
            }
        ),
        case!(
            "rollout_after_episode_end",
            AgentInput,
            "`rollout` on an episode that ended",
            "EnvError::State",
            "the episode has ended",
            |fx| {
                let mut env = squares().max_episode_steps(1).build()?;
                env.reset(Some(0), ResetOptions::default())?;
                env.step(Action::Goto {
                    x: 0.0,
                    y: 0.0,
                    yaw: None,
                })?;
                rollout(&mut fx.agent, &mut env, 1)?;
                Ok(())
            }
        ),
        // CLI (the built binary)
        case!(
            "cli_unknown_subcommand",
            Cli,
            "`aifnav fly`",
            "exit 2",
            "unrecognized subcommand 'fly'",
            |_| cli(&["fly"])
        ),
        case!(
            "cli_pose_nan",
            Cli,
            "`render --pose nan,0`",
            "exit 2",
            "`nan` is not finite",
            |_| cli(&["render", "--pose", "nan,0"])
        ),
        case!(
            "cli_pose_huge",
            Cli,
            "`render --pose 1e6,0`",
            "exit 2",
            "is beyond +-100000",
            |_| cli(&["render", "--pose", "1e6,0"])
        ),
        case!(
            "cli_pose_outside",
            Cli,
            "`render --pose 100,0`",
            "exit 1",
            "outside the robot area",
            |_| cli(&["render", "--pose", "100,0", "--out", "/dev/null"])
        ),
        case!(
            "cli_pose_garbage",
            Cli,
            "`render --pose 1,2,3,4`",
            "exit 2",
            "expected X,Y or X,Y,YAW",
            |_| cli(&["render", "--pose", "1,2,3,4"])
        ),
        case!(
            "cli_world_missing",
            Cli,
            "`render --world nowhere.toml`",
            "exit 1",
            "nor is it a built-in world",
            |_| cli(&["render", "--pose", "0,0", "--world", "nowhere.toml"])
        ),
        case!(
            "cli_steps_zero",
            Cli,
            "`localize --steps 0`",
            "exit 2",
            "0 is not in 1..=100000",
            |fx| localize(fx, &["--steps", "0"])
        ),
        case!(
            "cli_sigma_negative",
            Cli,
            "`localize --sigma-o -1`",
            "exit 2",
            "-1 must be finite and > 0",
            |fx| localize(fx, &["--sigma-o", "-1"])
        ),
        case!(
            "cli_dt_nan",
            Cli,
            "`localize --dt nan`",
            "exit 2",
            "NaN must be finite and > 0",
            |fx| localize(fx, &["--dt", "nan"])
        ),
        case!(
            "cli_beta_negative",
            Cli,
            "`localize --beta -0.5`",
            "exit 2",
            "-0.5 must be finite and >= 0",
            |fx| localize(fx, &["--beta", "-0.5"])
        ),
        case!(
            "cli_bank_of_another_world",
            Cli,
            "`localize --world squares` on a bank whose only decoder (class 0) is of `circles`",
            "exit 1",
            "was not trained on it",
            |fx| {
                let dir = fx.dir.join("circles-only");
                write_one_decoder_bank(&dir, "circles");
                let models = dir.display().to_string();
                cli(&[
                    "localize", "--models", &models, "--world", "squares", "--truth", "0,0",
                    "--steps", "1",
                ])
            }
        ),
        case!(
            "agent_evidence_without_fit_statistics",
            AgentConfig,
            "`context = evidence` with decoders whose calibration lacks the fit statistics",
            "AgentError::Invalid",
            "context 0 has none",
            |_| agent_with(AgentConfig {
                context: ContextRule::Evidence(EvidenceConfig::default()),
                ..AgentConfig::global()
            })
        ),
        case!(
            "agent_evidence_hazard_out_of_range",
            AgentConfig,
            "`context = evidence` with `hazard = 1`",
            "AgentError::Invalid",
            "context.hazard must be in (0, 1)",
            |_| agent_with(AgentConfig {
                context: ContextRule::Evidence(EvidenceConfig {
                    hazard: 1.0,
                    ..EvidenceConfig::default()
                }),
                ..AgentConfig::global()
            })
        ),
        case!(
            "cli_memory_zero",
            Cli,
            "`localize --memory 0`",
            "exit 2",
            "0 is not in 1..=1048576",
            |fx| localize(fx, &["--memory", "0"])
        ),
        case!(
            "cli_hypotheses_zero",
            Cli,
            "`localize --mode global --hypotheses 0`",
            "exit 2",
            "0 is not in 1..=4096",
            |fx| localize(fx, &["--mode", "global", "--hypotheses", "0"])
        ),
        case!(
            "cli_kernels_unknown",
            Cli,
            "`AIFNAV_KERNELS=sse9 aifnav render` (the kernel copies are `auto`, `amx`, `avx512`, `avx2`, `generic`)",
            "exit 1",
            "expected auto, amx, avx512, avx2 or generic",
            |_| cli_env(&["render"], &[("AIFNAV_KERNELS", "sse9")])
        ),
        case!(
            "kernels_beyond_the_cpu",
            AgentConfig,
            "`AIFNAV_KERNELS=amx` on a CPU whose best kernels are `avx512` (the check the CLI and the Python module run at start, given that CPU so that it fails on every machine; on this one `kernel_isa::force` of a copy beyond it fails the same way)",
            "AgentError::Invalid",
            "this CPU has no amx",
            |_| {
                use aifnav::nn::ops::kernel_isa::{self, KernelIsa};
                // A copy beyond this CPU, where there is one, is refused too.
                let detected = KernelIsa::detected();
                if let Some(&beyond) = KernelIsa::ALL.iter().find(|&&i| i > detected) {
                    let e = kernel_isa::force(beyond).expect_err("a copy beyond the CPU");
                    assert!(e.to_string().contains("this CPU has no"), "{e}");
                    assert_eq!(kernel_isa::allowed(), detected);
                }
                kernel_isa::parse("amx", KernelIsa::Avx512)?;
                Ok(())
            }
        ),
        case!(
            "cli_efe_horizon_zero",
            Cli,
            "`localize --policy efe --efe-horizon 0`",
            "exit 1",
            "horizon = 0 is outside the supported depths 1..=3",
            |fx| localize(fx, &["--policy", "efe", "--efe-horizon", "0"])
        ),
        case!(
            "cli_efe_horizon_without_policy",
            Cli,
            "`localize --efe-horizon 2` (no `--policy efe`)",
            "exit 1",
            "--efe-horizon needs --policy efe",
            |fx| localize(fx, &["--efe-horizon", "2"])
        ),
        case!(
            "cli_mode_unknown",
            Cli,
            "`localize --mode fast`",
            "exit 2",
            "expected `thesis` or `global`",
            |fx| localize(fx, &["--mode", "fast"])
        ),
        case!(
            "cli_models_missing",
            Cli,
            "`localize --models /nonexistent`",
            "exit 1",
            "cannot load the models in /nonexistent",
            |_| cli(&["localize", "--models", "/nonexistent", "--truth", "0,0"])
        ),
        case!(
            "cli_models_default_missing",
            Cli,
            "`localize` without `--models` where no main job ran",
            "exit 1",
            "(`./scripts/reproduce.sh` writes runs/quick/models; or train them with `aifnav train --out runs/quick/models`)",
            |_| cli(&["localize", "--truth", "0,0"])
        ),
        case!(
            "cli_world_without_decoder",
            Cli,
            "`localize --world` a world of context class 2 on a bank with classes 0-1",
            "exit 1",
            "is context class 2, but the model bank in",
            |fx| {
                let p = fx.file("class2.toml");
                let squares = include_str!("../env/worlds/squares.toml");
                // Another world (by name): the bank's squares decoder is not its own.
                let text = squares
                    .replace("class_index = 0", "class_index = 2")
                    .replace("name = \"squares\"", "name = \"class2\"");
                std::fs::write(&p, text).unwrap();
                localize(fx, &["--world", p.to_str().unwrap()])
            }
        ),
        case!(
            "cli_bench_poses_zero",
            Cli,
            "`bench env --poses 0`",
            "exit 2",
            "must be >= 1",
            |_| cli(&["bench", "env", "--poses", "0"])
        ),
        case!(
            "cli_bench_threads_zero",
            Cli,
            "`bench models --threads 0`",
            "exit 2",
            "must be >= 1",
            |_| cli(&["bench", "models", "--threads", "0"])
        ),
        case!(
            "cli_config_unknown_key",
            Cli,
            "`--config` file with `colour = 1`",
            "exit 1",
            "unknown field `colour`",
            |fx| {
                let p = fx.file("agent.toml");
                std::fs::write(&p, "colour = 1\n").unwrap();
                localize(fx, &["--config", p.to_str().unwrap()])
            }
        ),
        case!(
            "cli_config_bad_value",
            Cli,
            "`--config` file with `dt = -1.0`",
            "exit 1",
            "dt must be finite and > 0, got -1",
            |fx| {
                let p = fx.file("agent-dt.toml");
                std::fs::write(&p, "dt = -1.0\n").unwrap();
                localize(fx, &["--config", p.to_str().unwrap()])
            }
        ),
        case!(
            "cli_epochs_zero",
            Cli,
            "`train --epochs 0`",
            "exit 2",
            "must be >= 1",
            |_| cli(&["train", "--world", "squares", "--epochs", "0"])
        ),
        case!(
            "cli_train_lr_range",
            Cli,
            "`train --lr 2`",
            "exit 2",
            "2 is not a learning rate in (0, 1)",
            |_| cli(&["train", "--world", "squares", "--lr", "2"])
        ),
        case!(
            "cli_train_anneal_too_long",
            Cli,
            "`train --epochs 3 --anneal-epochs 5`",
            "exit 1",
            "--anneal-epochs 5 is more than the 3 decoder epochs",
            |_| cli(&[
                "train",
                "--world",
                "squares",
                "--epochs",
                "3",
                "--anneal-epochs",
                "5"
            ])
        ),
        case!(
            "cli_train_init_missing",
            Cli,
            "`train --init-from` a directory without the world's decoder",
            "exit 1",
            "--init-from: the decoder of `squares`",
            |_| {
                let dir =
                    std::env::temp_dir().join(format!("aifnav-bad-init-{}", std::process::id()));
                let _ = std::fs::remove_dir_all(&dir);
                let (init, out) = (
                    dir.join("none").to_string_lossy().into_owned(),
                    dir.join("out").to_string_lossy().into_owned(),
                );
                let args = [
                    "train",
                    "--world",
                    "squares",
                    "--profile",
                    "tiny",
                    "--init-from",
                    &init,
                    "--out",
                    &out,
                ];
                cli(&[&args[..], &["--no-cache", "--quiet"]].concat())
            }
        ),
        case!(
            "cli_train_class_gap",
            Cli,
            "`train --world stripes` (class 2) into a bank holding only squares (class 0)",
            "exit 1",
            "has none for class 1 and this run trains only stripes = 2",
            |_| {
                let out = std::env::temp_dir()
                    .join(format!("aifnav-bad-train-gap-{}", std::process::id()));
                let _ = std::fs::remove_dir_all(&out);
                let out = out.to_string_lossy().into_owned();
                let train = |world: &str| train_tiny(world, &out);
                // A world alone into a new bank is class 0 of it, whatever its file says.
                train("stripes").unwrap_or_else(|e| panic!("stripes alone into a new bank: {e}"));
                std::fs::remove_dir_all(&out).unwrap();
                train("squares").unwrap_or_else(|e| panic!("squares: {e}"));
                train("stripes")
            }
        ),
        case!(
            "cli_train_slot_of_another_world",
            Cli,
            "`train --world` a file of `class_index = 0` named `other` into a bank whose class 0 is squares",
            "exit 1",
            "class 0 of the model bank in",
            |_| {
                let dir = std::env::temp_dir()
                    .join(format!("aifnav-bad-train-slot-{}", std::process::id()));
                let _ = std::fs::remove_dir_all(&dir);
                std::fs::create_dir_all(&dir).unwrap();
                let text = World::builtin("squares").unwrap().to_toml().replacen(
                    "name = \"squares\"",
                    "name = \"other\"",
                    1,
                );
                let file = dir.join("other.toml");
                std::fs::write(&file, text).unwrap();
                let out = dir.join("bank").to_string_lossy().into_owned();
                let train = |world: &str| train_tiny(world, &out);
                train("squares").unwrap_or_else(|e| panic!("squares: {e}"));
                train(&file.to_string_lossy())
            }
        ),
        case!(
            "cli_profile_unknown",
            Cli,
            "`reproduce --profile nope`",
            "exit 2",
            "unknown profile `nope`",
            |_| cli(&["reproduce", "--profile", "nope"])
        ),
        case!(
            "cli_jacobian_unknown",
            Cli,
            "`reproduce --jacobian bf16`",
            "exit 2",
            "`bf16`: expected `auto` or `f32`",
            |_| cli(&["reproduce", "--jacobian", "bf16"])
        ),
        case!(
            "cli_active_two_worlds",
            Cli,
            "`reproduce --only active --worlds aliased_wall,marked_wall`",
            "exit 1",
            "--only active runs in one aliased world at a time",
            |_| cli(&[
                "reproduce",
                "--only",
                "active",
                "--worlds",
                "aliased_wall,marked_wall",
                "--quiet"
            ])
        ),
        case!(
            "cli_active_heading_world",
            Cli,
            "`reproduce --only active --worlds sparse_room` (a world that samples the heading)",
            "exit 1",
            "sparse_room samples the heading at reset",
            |_| cli(&[
                "reproduce",
                "--only",
                "active",
                "--worlds",
                "sparse_room",
                "--profile",
                "tiny",
                "--out",
                "aifnav-bad-input-active",
                "--quiet"
            ])
        ),
        case!(
            "cli_active_lm_steps_zero",
            Cli,
            "`reproduce --only active --lm-steps-per-frame 0` (refused before the decoder is trained)",
            "exit 1",
            "global.lm_steps_per_frame must be in 1..=100, got 0",
            |_| cli(&[
                "reproduce",
                "--only",
                "active",
                "--lm-steps-per-frame",
                "0",
                "--profile",
                "tiny",
                "--out",
                "aifnav-bad-input-active-lm",
                "--quiet"
            ])
        ),
        case!(
            "cli_global_runs_without_only",
            Cli,
            "`reproduce --global-runs 1000` without `--only global`",
            "exit 1",
            "--global-runs go with --only global",
            |_| cli(&["reproduce", "--global-runs", "1000", "--quiet"])
        ),
    ]
}

/// Runs one case: its error type and message, no panic, and the layer still
/// usable afterwards. `Err` describes what went wrong.
fn run_case(fx: &mut Fixture, c: &Case) -> Result<(), String> {
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (c.run)(fx)))
        .map_err(|_| "panicked".to_string())?;
    match outcome {
        Ok(()) => return Err("succeeded; expected an error".into()),
        Err(f) => {
            let (k, msg) = (kind(&f), f.to_string());
            if k != c.error || !msg.contains(c.message) {
                return Err(format!(
                    "got {k}: {msg:?}; expected {}: ...{:?}...",
                    c.error, c.message
                ));
            }
            if let Failure::Cli(_, stderr) = &f
                && (stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE"))
            {
                return Err(format!("the CLI panicked: {stderr}"));
            }
        }
    }
    fx.check_usable(c.layer)
}

#[test]
fn every_bad_input_is_a_specific_error_and_leaves_the_layer_usable() {
    let mut fx = Fixture::new();
    let cases = cases();
    let mut names: Vec<&str> = cases.iter().map(|c| c.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), cases.len(), "case names are unique");
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|c| {
            run_case(&mut fx, c)
                .err()
                .map(|e| format!("{}: {e}", c.name))
        })
        .collect();
    let _ = std::fs::remove_dir_all(&fx.dir);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
    assert!(cases.len() >= 30);
}

/// The docs table row of a case.
fn doc_row(c: &Case) -> String {
    format!(
        "| `{}` | {} | {} | `{}` | `` {} `` |",
        c.name,
        c.layer.name(),
        c.input,
        c.error,
        c.message
    )
}

#[test]
fn docs_list_every_case() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/bad-input.md");
    let doc = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<String> = cases().iter().map(doc_row).collect();
    let missing: Vec<&String> = rows.iter().filter(|r| !doc.contains(r.as_str())).collect();
    assert!(
        missing.is_empty(),
        "docs/bad-input.md lacks these rows (the Rust table is the source):\n{}",
        missing
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

// ---------------------------------------------------------------- numerical safety

/// How a [`Faulty`] model misbehaves.
#[derive(Debug, Clone, Copy)]
enum Fault {
    /// `g(mu)` is NaN everywhere.
    PredictNan,
    /// `g(mu)` is `f32::MAX` (the squared error overflows).
    PredictHuge,
    /// The VJP (the gradient `J^T e`) is NaN.
    GradientNan,
    /// The VJP is scaled by 1e12 (a finite step far out of the area).
    GradientHuge,
}

/// The analytic blob with one fault switched on for `mu_x > from` (normalised).
struct Faulty {
    inner: GaussianBlobModel,
    fault: Fault,
    from: f32,
}

impl Faulty {
    fn rows(mu: &Tensor) -> Vec<Vec<f32>> {
        mu.to_dtype(candle_core::DType::F32)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap()
    }
}

impl GenerativeModel for Faulty {
    fn image_shape(&self) -> [usize; 3] {
        SHAPE
    }
    fn predict(&self, mu: &Tensor) -> aifnav::agent::Result<Tensor> {
        let p = self.inner.predict(mu)?;
        let n: usize = SHAPE.iter().product();
        let rows = Self::rows(mu);
        let mut v = p.flatten_all()?.to_vec1::<f32>()?;
        for (k, r) in rows.iter().enumerate() {
            if r[0] > self.from {
                let bad = match self.fault {
                    Fault::PredictNan => f32::NAN,
                    Fault::PredictHuge => f32::MAX,
                    _ => continue,
                };
                v[k * n..(k + 1) * n].fill(bad);
            }
        }
        Ok(Tensor::from_vec(v, p.dims(), &Device::Cpu)?)
    }
    fn vjp(&self, mu: &Tensor, e: &Tensor) -> aifnav::agent::Result<Tensor> {
        let g = self.inner.vjp(mu, e)?.to_vec2::<f32>()?;
        let rows = Self::rows(mu);
        let out: Vec<f32> = g
            .iter()
            .zip(&rows)
            .flat_map(|(g, r)| match self.fault {
                Fault::GradientNan if r[0] > self.from => [f32::NAN, g[1]],
                Fault::GradientHuge if r[0] > self.from => [g[0] * 1e12, g[1] * 1e12],
                _ => [g[0], g[1]],
            })
            .collect();
        Ok(Tensor::from_vec(out, (rows.len(), 2), &Device::Cpu)?)
    }
    fn jacobian(&self, mu: &Tensor) -> aifnav::agent::Result<(Tensor, Tensor)> {
        let (img, j) = self.inner.jacobian(mu)?;
        let rows = Self::rows(mu);
        let n: usize = SHAPE.iter().product();
        let mut jv = j.flatten_all()?.to_vec1::<f32>()?;
        if matches!(self.fault, Fault::GradientNan) {
            for (k, r) in rows.iter().enumerate() {
                if r[0] > self.from {
                    jv[k * n * 2..(k + 1) * n * 2].fill(f32::NAN);
                }
            }
        }
        let img = self.predict(mu).unwrap_or(img);
        Ok((img, Tensor::from_vec(jv, j.dims(), &Device::Cpu)?))
    }
}

fn faulty_agent(fault: Fault, from: f32, config: AgentConfig) -> Agent {
    let m = Faulty {
        inner: (*blob()).clone(),
        fault,
        from,
    };
    Agent::new(AgentModels::single(Arc::new(m), AREA), config).unwrap()
}

/// Thesis mode: every fault is caught in the step's health, the faulty
/// hypothesis keeps its belief, the healthy one moves on, and nothing
/// non-finite reaches the next step's belief.
#[test]
fn faults_are_reported_and_never_reach_the_next_belief() {
    let m = blob();
    let obs = view(&m, [0.0, 0.0]);
    for fault in [
        Fault::PredictNan,
        Fault::PredictHuge,
        Fault::GradientNan,
        Fault::GradientHuge,
    ] {
        // Hypothesis 0 at x = 1 m (0.5625 normalised) is healthy, 1 at x = 5 m faulty.
        let mut agent = faulty_agent(fault, 0.7, agent_config());
        agent
            .reset_hypotheses(&[[1.0, 0.0], [5.0, 0.0]], [1.0, 0.0])
            .unwrap();
        let stuck = agent.hypotheses()[1];
        for step in 0..4 {
            let r = agent.step(&obs, None).unwrap();
            let flagged = match fault {
                Fault::GradientHuge => &r.health.diverged_hypotheses,
                _ => &r.health.nonfinite_hypotheses,
            };
            assert_eq!(flagged, &vec![1], "{fault:?} step {step}: {:?}", r.health);
            assert!(!r.health.is_ok() && !r.hypotheses[1].finite && r.hypotheses[0].finite);
            assert_eq!(r.hypotheses[1].belief, stuck, "{fault:?}: kept");
            assert_eq!(r.best, 0, "{fault:?}: the healthy hypothesis is reported");
            assert!(r.belief_m.iter().all(|v| v.is_finite()));
            assert!(
                agent.hypotheses().iter().flatten().all(|v| v.is_finite()),
                "{fault:?}: finite state"
            );
        }
        assert!(
            (agent.belief_m()[0] - 1.0).abs() > 1e-3,
            "{fault:?}: the healthy hypothesis moved"
        );
        // The only hypothesis faulty: nothing is committed, no action.
        let goal = Goal::new(&obs).unwrap();
        agent.reset([5.0, 0.0]).unwrap();
        let (a0, mu0) = (agent.action(), agent.belief());
        let r = agent.step(&obs, Some(&goal)).unwrap();
        assert!(
            r.action.is_none() && r.health.nonfinite_action,
            "{fault:?}: {:?}",
            r.health
        );
        assert_eq!((agent.action(), agent.belief()), (a0, mu0), "{fault:?}");
        // And the agent recovers from a healthy start.
        agent.reset([0.5, 0.0]).unwrap();
        let r = agent.step(&obs, Some(&goal)).unwrap();
        assert!(r.health.is_ok() && r.action.is_some(), "{fault:?}");
    }
}

/// Global mode: non-finite hypotheses are flagged, resampled or kept, and
/// every belief stays finite and inside the LM bounds.
#[test]
fn global_mode_keeps_every_belief_finite_under_faults() {
    let m = blob();
    let obs = view(&m, [-2.0, 1.0]);
    for fault in [Fault::PredictNan, Fault::GradientNan, Fault::PredictHuge] {
        let mut c = agent_config().with_mode(InferenceMode::Global);
        c.global.hypotheses = 8;
        let mut agent = faulty_agent(fault, 0.6, c);
        agent.reset([0.0, 0.0]).unwrap();
        let mut flagged = 0;
        for _ in 0..5 {
            let r = agent.step(&obs, None).unwrap();
            flagged += r.health.nonfinite_hypotheses.len();
            assert!(r.belief_m.iter().all(|v| v.is_finite()), "{fault:?}");
            assert!(
                agent.hypotheses().iter().flatten().all(|v| v.is_finite()),
                "{fault:?}: {:?}",
                agent.hypotheses()
            );
        }
        assert!(
            agent.belief()[0] <= 0.6,
            "{fault:?}: the reported belief is healthy"
        );
        // NaN images and gradients are flagged; an `f32::MAX` image is a
        // finite (huge) error in the f64 linearisation: a bad hypothesis,
        // outranked, not a non-finite one.
        if !matches!(fault, Fault::PredictHuge) {
            assert!(flagged > 0, "{fault:?}: the faulty region was flagged");
        }
    }
}

/// Huge but valid actions are not errors: absolute moves stop at the area
/// boundary (`blocked`), delta moves are clipped to `max_step`.
#[test]
fn huge_valid_actions_are_clamped() {
    let mut env = squares().build().unwrap();
    env.reset(
        Some(0),
        ResetOptions {
            pose: Some(Pose::new(0.0, 0.0, 0.0)),
            ..Default::default()
        },
    )
    .unwrap();
    let s = env
        .step(Action::Goto {
            x: 1e300,
            y: -1e300,
            yaw: None,
        })
        .unwrap();
    assert!(s.info.blocked);
    assert!(s.info.pose.x <= 8.0 && s.info.pose.y >= -8.0 && s.info.pose.is_finite());
    let before = env.info().pose;
    let s = env
        .step(Action::Delta {
            dx: -1e300,
            dy: 0.0,
            dyaw: 1e300,
        })
        .unwrap();
    assert!(
        (before.x - s.info.pose.x - 0.5).abs() < 1e-9,
        "{:?}",
        s.info.pose
    );
    assert!(s.info.pose.yaw.is_finite());
}
