//! Argument parsers shared by several subcommands.

use aifnav_env::world::MAX_COORD;
use aifnav_env::{Pose, World, WorldError};
use aifnav_nn::jacobian_pass::JacobianPrecision;

/// Parses `X,Y` or `X,Y,YAW` (metres, radians; each finite within
/// `+-MAX_COORD`, the world-file limit); a missing yaw is `None`.
pub fn parse_xy_yaw(s: &str) -> Result<(f64, f64, Option<f64>), String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if !(2..=3).contains(&parts.len()) {
        return Err(format!("`{s}`: expected X,Y or X,Y,YAW"));
    }
    let mut v = Vec::with_capacity(3);
    for p in &parts {
        let x: f64 = p
            .parse()
            .map_err(|_| format!("`{s}`: `{p}` is not a number"))?;
        if !x.is_finite() {
            return Err(format!("`{s}`: `{p}` is not finite"));
        }
        if x.abs() > MAX_COORD {
            return Err(format!("`{s}`: `{p}` is beyond +-{MAX_COORD}"));
        }
        v.push(x);
    }
    Ok((v[0], v[1], v.get(2).copied()))
}

/// A pose from `X,Y[,YAW]`, taking the world's start yaw when none is given.
pub fn pose_in(world: &World, xy: (f64, f64, Option<f64>)) -> Pose {
    Pose::new(xy.0, xy.1, xy.2.unwrap_or(world.spec().start_yaw))
}

/// A built-in world name or a world file path. The error is one line (the
/// I/O reason is part of the world error's message, so it is not chained
/// again) and a missing file also names the built-in worlds.
pub fn load_world(name_or_path: &str) -> anyhow::Result<World> {
    World::builtin_or_file(name_or_path).map_err(|e| match &e {
        WorldError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            anyhow::anyhow!(
                "{e} (nor is it a built-in world: {})",
                aifnav_env::world::BUILTIN_WORLDS.join(", ")
            )
        }
        _ => anyhow::anyhow!("{e}"),
    })
}

/// Parses a finite number `> 0` (variances, `dt`).
pub fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} must be finite and > 0")),
        Err(_) => Err(format!("`{s}` is not a number")),
    }
}

/// Parses a finite number `>= 0` (`beta`).
pub fn parse_non_negative(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} must be finite and >= 0")),
        Err(_) => Err(format!("`{s}` is not a number")),
    }
}

/// Parses a count of at least 1 (epochs, memory length).
pub fn parse_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(0) => Err("must be >= 1".to_string()),
        Ok(v) => Ok(v),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

/// Agent parameters: a config file (TOML or JSON `AgentConfig`) and flags
/// that override single values; defaults are the thesis appendix.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct AgentArgs {
    /// Agent config file (TOML, or JSON by extension); flags override it.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Sensory variance Sigma_o (thesis 5000; its localization runs used 1000).
    #[arg(long, value_parser = parse_positive, allow_negative_numbers = true)]
    pub sigma_o: Option<f64>,
    /// Attractor variance Sigma_mu (thesis 1000).
    #[arg(long, value_parser = parse_positive, allow_negative_numbers = true)]
    pub sigma_mu: Option<f64>,
    /// Attractor weight beta (thesis 1).
    #[arg(long, value_parser = parse_non_negative, allow_negative_numbers = true)]
    pub beta: Option<f64>,
    /// Euler step dt (thesis 0.02).
    #[arg(long, value_parser = parse_positive, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Context memory length n (thesis 10; at most 2^20).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=aifnav_agent::config::MAX_MEMORY as i64), allow_negative_numbers = true)]
    pub memory: Option<u32>,
    /// Inference mode: `thesis` (eqs. 3-7, the default) or `global`
    /// (multi-hypothesis Levenberg-Marquardt from anywhere, beyond the thesis).
    #[arg(long, value_parser = parse_mode)]
    pub mode: Option<aifnav_agent::InferenceMode>,
    /// Global mode: number of hypotheses K (default 32).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=4096), allow_negative_numbers = true)]
    pub hypotheses: Option<u32>,
    /// Global mode: the Jacobian of the LM steps, `auto` (on AMX tiles where
    /// the CPU has them, else f32; the default) or `f32`.
    #[arg(long, value_parser = parse_jacobian)]
    pub jacobian: Option<JacobianPrecision>,
    /// How actions are chosen: `auto` (the mode's own: eqs. 6-7 in the
    /// thesis mode, goal seeking in the global mode) or `efe` (beyond the
    /// thesis: the move of least expected free energy over the global
    /// mode's hypotheses; implies `--mode global` and relative moves).
    #[arg(long, value_parser = ["auto", "efe"])]
    pub policy: Option<String>,
    /// With `--policy efe`: the search depth, 1 (one step, the default) to
    /// 3 (a pruned tree search).
    #[arg(long)]
    pub efe_horizon: Option<usize>,
}

/// Parses `auto` or `f32` (the global mode's Jacobian: `--jacobian` of the
/// agent flags and of `reproduce`).
pub fn parse_jacobian(s: &str) -> Result<JacobianPrecision, String> {
    match s.to_ascii_lowercase().as_str() {
        "auto" => Ok(JacobianPrecision::Auto),
        "f32" => Ok(JacobianPrecision::F32),
        _ => Err(format!("`{s}`: expected `auto` or `f32`")),
    }
}

/// Parses `thesis` or `global`.
pub fn parse_mode(s: &str) -> Result<aifnav_agent::InferenceMode, String> {
    match s.to_ascii_lowercase().as_str() {
        "thesis" => Ok(aifnav_agent::InferenceMode::Thesis),
        "global" => Ok(aifnav_agent::InferenceMode::Global),
        _ => Err(format!("`{s}`: expected `thesis` or `global`")),
    }
}

impl AgentArgs {
    /// The config: file (if any), then flags, validated.
    pub fn resolve(&self) -> anyhow::Result<aifnav_agent::AgentConfig> {
        use anyhow::Context;
        let mut c = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading agent config {}", path.display()))?;
                let json = path
                    .extension()
                    .is_some_and(|e| e.eq_ignore_ascii_case("json"));
                if json {
                    serde_json::from_str(&text)
                        .with_context(|| format!("agent config {}", path.display()))?
                } else {
                    toml::from_str(&text)
                        .with_context(|| format!("agent config {}", path.display()))?
                }
            }
            None => aifnav_agent::AgentConfig::thesis(),
        };
        if let Some(v) = self.sigma_o {
            c.sigma_o = v;
        }
        if let Some(v) = self.sigma_mu {
            c.sigma_mu = v;
        }
        if let Some(v) = self.beta {
            c.beta = v;
        }
        if let Some(v) = self.dt {
            c.dt = v;
        }
        if let Some(v) = self.memory {
            c.memory = v as usize;
        }
        if let Some(m) = self.mode {
            c.mode = m;
        }
        if let Some(k) = self.hypotheses {
            c.global.hypotheses = k as usize;
        }
        if let Some(j) = self.jacobian {
            c.global.jacobian = j;
        }
        match self.policy.as_deref() {
            Some("efe") => {
                if !matches!(c.policy, aifnav_agent::PolicyRule::ExpectedFreeEnergy(_)) {
                    c.policy = aifnav_agent::PolicyRule::ExpectedFreeEnergy(
                        aifnav_agent::policy::EfeConfig::default(),
                    );
                }
                if self.mode.is_none() {
                    c.mode = aifnav_agent::InferenceMode::Global;
                }
                c.action_mode = aifnav_agent::ActionMode::Delta;
            }
            Some(_) => c.policy = aifnav_agent::PolicyRule::Auto,
            None => {}
        }
        if let Some(h) = self.efe_horizon {
            match &mut c.policy {
                aifnav_agent::PolicyRule::ExpectedFreeEnergy(e) => e.horizon = h,
                _ => anyhow::bail!("--efe-horizon needs --policy efe"),
            }
        }
        c.validate()?;
        Ok(c)
    }
}

/// The models directory's calibrations (`calibration-<world>.json` of every
/// decoder, `calibration-classifier.json`; written by `aifnav reproduce`),
/// where `config` has none of its own; a malformed file is an error.
pub fn with_models_calibration(
    config: aifnav_agent::AgentConfig,
    dir: &std::path::Path,
    bank: &aifnav_nn::model_bank::ModelBank,
) -> anyhow::Result<aifnav_agent::AgentConfig> {
    Ok(aifnav_agent::calibration_file::with_bank_calibrations(
        config, dir, bank,
    )?)
}

/// The model bank directory every command defaults to.
pub const DEFAULT_MODELS: &str = aifnav::nn::model_bank::DEFAULT_DIR;

/// Loads a model bank directory with a message that says what to do.
pub fn load_models(dir: &std::path::Path) -> anyhow::Result<aifnav_nn::model_bank::ModelBank> {
    aifnav_nn::model_bank::ModelBank::load(dir).map_err(|e| {
        anyhow::anyhow!(
            "cannot load the models in {}: {e}\n(`./scripts/reproduce.sh` writes {DEFAULT_MODELS}; or train them with `aifnav train --out {}`)",
            dir.display(),
            dir.display()
        )
    })
}

/// Starts the agent in the context of `world`, as the thesis does: its
/// class, whose decoder must have been trained on that world (by name).
/// Refuses a world whose class the bank in `dir` holds another world's
/// decoder for, or none, naming what the bank has and how to train the
/// missing one; a world of no class uses the decoder trained on it, or
/// (`two_walls`, which shows the bank's own walls) the configured context.
pub fn set_world_context(
    config: &mut aifnav_agent::AgentConfig,
    world: &World,
    bank: &aifnav_nn::model_bank::ModelBank,
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    let decoders = bank.decoders()?;
    let have = || {
        decoders
            .iter()
            .enumerate()
            .map(|(i, d)| format!("`{}` (class {i})", d.meta.worlds[0].name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let trained_on = |i: usize| {
        decoders[i]
            .meta
            .worlds
            .iter()
            .any(|w| w.name == world.name())
    };
    let Some(class) = world.class_index() else {
        // A world of no class: the decoder trained on it if the bank has
        // one, else (the context-switch world, shown the bank's own walls)
        // the configured context.
        if let Some(i) = (0..decoders.len()).find(|&i| trained_on(i)) {
            config.initial_context = i;
        }
        return Ok(());
    };
    if class < decoders.len() && trained_on(class) {
        config.initial_context = class;
        return Ok(());
    }
    // A world trained into a new bank alone sits in slot 0 whatever its
    // file's class: its own decoder, found by name, is the right one.
    if let Some(i) = (0..decoders.len()).find(|&i| trained_on(i)) {
        config.initial_context = i;
        return Ok(());
    }
    if class < decoders.len() {
        anyhow::bail!(
            "world `{}` is context class {class}, but the model bank in {} was not trained on it \
             (its decoders: {}): another world's decoder would localize it wrongly; train one \
             with `aifnav train --world {} --out DIR`",
            world.name(),
            dir.display(),
            have(),
            world.name()
        );
    }
    anyhow::bail!(
        "world `{}` is context class {class}, but the model bank in {} has decoders only for {}; train one with `aifnav train --world {} --out DIR`",
        world.name(),
        dir.display(),
        have(),
        world.name()
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_agent::InferenceMode;

    #[test]
    fn mode_and_hypotheses_flags_select_the_global_mode() {
        assert_eq!(parse_mode("global"), Ok(InferenceMode::Global));
        assert_eq!(parse_mode("Thesis"), Ok(InferenceMode::Thesis));
        assert!(parse_mode("fast").is_err());
        let mut a = AgentArgs::default();
        assert_eq!(a.resolve().unwrap().mode, InferenceMode::Thesis);
        a.mode = Some(InferenceMode::Global);
        a.hypotheses = Some(16);
        let c = a.resolve().unwrap();
        assert_eq!(c.mode, InferenceMode::Global);
        assert_eq!(c.global.hypotheses, 16);
        assert_eq!(c.global.jacobian, JacobianPrecision::Auto);
        a.jacobian = Some(parse_jacobian("F32").unwrap());
        assert_eq!(a.resolve().unwrap().global.jacobian, JacobianPrecision::F32);
        assert!(parse_jacobian("bf16").is_err());
    }

    #[test]
    fn the_efe_policy_flag_selects_it_with_its_depth_and_refuses_bad_depths() {
        let mut a = AgentArgs {
            policy: Some("efe".into()),
            efe_horizon: Some(2),
            ..AgentArgs::default()
        };
        let c = a.resolve().unwrap();
        assert_eq!(c.mode, InferenceMode::Global);
        assert_eq!(c.action_mode, aifnav_agent::ActionMode::Delta);
        match c.policy {
            aifnav_agent::PolicyRule::ExpectedFreeEnergy(e) => assert_eq!(e.horizon, 2),
            p => panic!("expected the EFE policy, got {p:?}"),
        }
        for bad in [0, 4] {
            a.efe_horizon = Some(bad);
            let e = a.resolve().unwrap_err().to_string();
            assert!(e.contains("outside the supported depths 1..=3"), "{e}");
        }
        a.efe_horizon = Some(1);
        a.mode = Some(InferenceMode::Thesis);
        assert!(
            a.resolve()
                .unwrap_err()
                .to_string()
                .contains("needs mode = global")
        );
        a.mode = None;
        a.policy = None;
        let e = a.resolve().unwrap_err().to_string();
        assert!(e.contains("--efe-horizon needs --policy efe"), "{e}");
    }
}

/// What every single-run subcommand (`localize`, `navigate`) takes.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Model bank directory (from `aifnav train` or `./scripts/reproduce.sh`).
    #[arg(long, default_value = DEFAULT_MODELS)]
    pub models: std::path::PathBuf,
    /// Built-in world or world file.
    #[arg(long, default_value = "squares")]
    pub world: String,
    /// Number of steps.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub steps: u32,
    /// Write an animated GIF of camera frame | prediction | error.
    #[arg(long)]
    pub gif: Option<std::path::PathBuf>,
    /// Write a Rerun recording of the run (`OUT.rrd`, and the run's steps
    /// as `OUT.run.json`); needs Python with aifnav and rerun-sdk.
    #[arg(long)]
    pub rerun: Option<std::path::PathBuf>,
}

/// On / off / automatic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Toggle {
    /// Decide from the other options.
    Auto,
    /// Always.
    Yes,
    /// Never.
    No,
}
