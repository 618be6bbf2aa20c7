//! Argument parsers shared by several subcommands.

use aifnav_env::{Pose, World};

/// Parses `X,Y` or `X,Y,YAW` (metres, radians); a missing yaw is `None`.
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
        v.push(x);
    }
    Ok((v[0], v[1], v.get(2).copied()))
}

/// A pose from `X,Y[,YAW]`, taking the world's start yaw when none is given.
pub fn pose_in(world: &World, xy: (f64, f64, Option<f64>)) -> Pose {
    Pose::new(xy.0, xy.1, xy.2.unwrap_or(world.spec().start_yaw))
}

/// A built-in world name or a world file path.
pub fn load_world(name_or_path: &str) -> anyhow::Result<World> {
    Ok(World::builtin_or_file(name_or_path)?)
}

/// Agent parameters: a config file (TOML or JSON `AgentConfig`) and flags
/// that override single values; defaults are the thesis appendix.
#[derive(Debug, Clone, clap::Args)]
pub struct AgentArgs {
    /// Agent config file (TOML, or JSON by extension); flags override it.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Sensory variance Sigma_o (thesis 5000; its localization runs used 1000).
    #[arg(long)]
    pub sigma_o: Option<f64>,
    /// Attractor variance Sigma_mu (thesis 1000).
    #[arg(long)]
    pub sigma_mu: Option<f64>,
    /// Attractor weight beta (thesis 1).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Euler step dt (thesis 0.02).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Context memory length n (thesis 10).
    #[arg(long)]
    pub memory: Option<usize>,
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
            c.memory = v;
        }
        c.validate()?;
        Ok(c)
    }
}

/// Loads a model bank directory with a message that says what to do.
pub fn load_models(dir: &std::path::Path) -> anyhow::Result<aifnav_agent::model_bank::ModelBank> {
    aifnav_agent::model_bank::ModelBank::load(dir).map_err(|e| {
        anyhow::anyhow!(
            "cannot load the models in {}: {e}\n(train them with `aifnav train --out {}` or `aifnav reproduce`)",
            dir.display(),
            dir.display()
        )
    })
}
