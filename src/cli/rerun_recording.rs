//! `--rerun OUT.rrd` of `localize`, `navigate` and `context`: the run's
//! steps as a run file (`OUT.run.json`, the step dicts of the Python
//! `aifnav.rollout`), recorded by the Python package's Rerun code
//! (`python -m aifnav.recording RUN OUT`), the one recording code of the
//! project (`python_bindings/aifnav/recording.py` documents the entities).
//!
//! Python's `rerun-sdk` installs as a wheel in seconds, where the Rust
//! `rerun` crate's SDK adds its own dependency tree to every build of the
//! CLI; `docs/rerun.md` records the measurement.

use std::path::{Path, PathBuf};
use std::process::Command;

use aifnav_agent::RolloutStep;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde_json::{Value, json};

/// The format tag `aifnav.recording.record_cli_run` checks.
const RUN_FORMAT: &str = "aifnav-run/1";

/// The interpreter to record with: `AIFNAV_PYTHON`, else `python3` (the
/// active venv's, e.g. after `source scripts/python_env.sh`).
fn python() -> String {
    std::env::var("AIFNAV_PYTHON").unwrap_or_else(|_| "python3".into())
}

const NEEDS: &str = "a Rerun recording needs Python with the aifnav package and rerun-sdk \
    (`source scripts/python_env.sh` in the repository, or `pip install 'aifnav[rerun]'`); \
    AIFNAV_PYTHON chooses the interpreter";

/// A run being collected for a recording.
pub struct RerunRun {
    out: PathBuf,
    world: String,
    task: &'static str,
    models: PathBuf,
    steps: Vec<Value>,
}

impl RerunRun {
    /// Checks, before the run, that `out` can be written and that the
    /// recording code is importable, so a long run does not end in an error.
    pub fn start(out: &Path, world: &str, task: &'static str, models: &Path) -> Result<Self> {
        let folder = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let meta = std::fs::metadata(&folder).with_context(|| {
            format!(
                "the folder of the recording {} does not exist",
                out.display()
            )
        })?;
        if !meta.is_dir() || meta.permissions().readonly() {
            bail!(
                "the folder of the recording {} is not a writable folder",
                out.display()
            );
        }
        let check = Command::new(python())
            .args(["-c", "import aifnav.recording as r; r._rerun()"])
            .output()
            .with_context(|| format!("cannot run {}: {NEEDS}", python()))?;
        if !check.status.success() {
            bail!(
                "{NEEDS}\n{}",
                String::from_utf8_lossy(&check.stderr).trim_end()
            );
        }
        Ok(Self {
            out: out.to_path_buf(),
            world: world.to_string(),
            task,
            // The recorder may run elsewhere than the caller's folder.
            models: std::fs::canonicalize(models).unwrap_or_else(|_| models.to_path_buf()),
            steps: Vec::new(),
        })
    }

    /// Adds one step: the agent's record plus the true pose and the env's
    /// outcome, as `aifnav.rollout` gives them.
    pub fn push<const D: usize>(&mut self, step: &RolloutStep<D>) -> Result<()>
    where
        aifnav_agent::StepRecord<D>: Serialize,
    {
        let mut d = serde_json::to_value(&step.record)?;
        let Value::Object(map) = &mut d else {
            bail!("a step record is not a JSON object");
        };
        let p = &step.pose;
        map.insert("pose".into(), json!([p.x, p.y, p.yaw]));
        if let Some(t) = &step.transition {
            map.insert("reward".into(), json!(t.reward));
            let mut info = json!({ "step": t.info.step, "blocked": t.info.blocked });
            if let (Some(g), Some(distance), Some(heading)) =
                (t.info.goal, t.info.distance, t.info.heading_error)
            {
                info["goal"] = json!([g.x, g.y, g.yaw]);
                info["distance"] = json!(distance);
                info["heading_error"] = json!(heading);
            }
            map.insert("info".into(), info);
        }
        self.steps.push(d);
        Ok(())
    }

    /// Writes the run file beside the recording and records it.
    pub fn finish(self) -> Result<()> {
        let run_file = self.out.with_extension("run.json");
        let data = json!({
            "format": RUN_FORMAT,
            "world": self.world,
            "task": self.task,
            "models": self.models,
            "steps": self.steps,
        });
        std::fs::write(&run_file, serde_json::to_vec(&data)?)
            .with_context(|| format!("cannot write {}", run_file.display()))?;
        let status = Command::new(python())
            .args(["-m", "aifnav.recording"])
            .arg(&run_file)
            .arg(&self.out)
            .status()
            .with_context(|| format!("cannot run {}: {NEEDS}", python()))?;
        if !status.success() {
            bail!(
                "recording {} failed ({status}); the run is kept in {}",
                self.out.display(),
                run_file.display()
            );
        }
        println!(
            "wrote {} (open it with `rerun {}`) and {}",
            self.out.display(),
            self.out.display(),
            run_file.display()
        );
        Ok(())
    }
}
