//! Context by model evidence (beyond the thesis): on a bank of three or
//! more built-in worlds with a classifier,
//!
//! 1. the calibrations it needs: each decoder's fit statistics
//!    ([`super::calibration`]) and the classifier's temperature with its
//!    expected calibration error and reliability, on held-out frames;
//! 2. the **switching benchmark**: sequences at a random pose whose world
//!    changes at random times with random dwell (one-step visits among
//!    them), every rule on the same frames: the thesis' vote, the filter on
//!    the classifier only, on the evidence only, on both; lag per switch,
//!    spurious switches, context accuracy, false `unknown`;
//! 3. **unknown-world detection**: visits to worlds no decoder was trained
//!    on, between stays in a known one;
//! 4. the fig. 14 replica under both rules (in [`super::context_switch`]).
//!
//! The benchmarks' perception is the global mode's Levenberg-Marquardt
//! step on one belief started at the true pose, for every rule, so that the
//! rules are compared on the same beliefs; the fig. 14 replica runs the
//! thesis' agent.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aifnav_agent::calibration_file::{ClassifierCalibrationFile, classifier_calibration_path};
use aifnav_agent::context::{
    ClassifierCalibration, EvidenceConfig, ReliabilityBin, fit_temperature, reliability,
};
use aifnav_agent::{
    Agent, AgentConfig, AgentModels, ContextModel, ContextRule, GlobalConfig, InferenceMode,
    ObservedImage,
};
use aifnav_env::{EnvBuilder, Frame, Pose, ResetOptions, Scene, World};
use aifnav_nn::model_bank::ModelBank;
use anyhow::{Context, Result, bail};
use candle_core::{DType, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::calibration::{CalibrationResult, calibrate_world};
use super::context_switch::{self, ContextSwitchResult, ContextSwitchSpec};
use super::global_only::bank_worlds;
use super::sampling::free_position;

/// The context rules compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RuleVariant {
    /// The thesis: the mode of the last 10 classifier labels.
    Vote,
    /// The evidence filter on the classifier's probabilities only.
    Classifier,
    /// The evidence filter on the decoders' fits only.
    Evidence,
    /// The evidence filter on both (the global mode's default).
    Both,
}

impl RuleVariant {
    /// Every variant, in report order.
    pub const ALL: [RuleVariant; 4] = [
        RuleVariant::Vote,
        RuleVariant::Classifier,
        RuleVariant::Evidence,
        RuleVariant::Both,
    ];

    /// The report's name.
    pub fn name(self) -> &'static str {
        match self {
            RuleVariant::Vote => "vote (thesis, n = 10)",
            RuleVariant::Classifier => "filter: classifier only",
            RuleVariant::Evidence => "filter: evidence only",
            RuleVariant::Both => "filter: evidence + classifier",
        }
    }

    /// The context rule.
    pub fn rule(self) -> ContextRule {
        let e = EvidenceConfig::default();
        match self {
            RuleVariant::Vote => ContextRule::Vote,
            // Without the fits there is no evidence for `unknown` either.
            RuleVariant::Classifier => ContextRule::Evidence(EvidenceConfig {
                evidence: false,
                unknown: false,
                ..e
            }),
            RuleVariant::Evidence => ContextRule::Evidence(EvidenceConfig {
                classifier: false,
                ..e
            }),
            RuleVariant::Both => ContextRule::Evidence(e),
        }
    }
}

/// What to run.
#[derive(Debug, Clone, Serialize)]
pub struct ContextEvidenceConfig {
    /// The model bank (>= 2 built-in worlds of one pose dimension 2, with a
    /// classifier).
    pub models: PathBuf,
    /// Seed of every pose and schedule.
    pub seed: u64,
    /// Held-out frames per world for the calibrations.
    pub calibration_frames: usize,
    /// Sequences of the switching benchmark.
    pub sequences: usize,
    /// Steps per sequence.
    pub steps: usize,
    /// Worlds no decoder of the bank was trained on (built-in names or
    /// files).
    pub unknown_worlds: Vec<String>,
    /// Visits per unknown world.
    pub unknown_visits: usize,
    /// Positions are drawn in `[-lim, lim]^2`.
    pub lim: f64,
    /// The fig. 14 replica's steps and turn step (thesis: 30, 14).
    pub fig14_steps: (usize, usize),
}

/// One rule's switching-benchmark figures.
#[derive(Debug, Clone, Serialize)]
pub struct SwitchingResult {
    /// The rule.
    pub rule: RuleVariant,
    /// Steps in all sequences.
    pub steps: usize,
    /// World changes (the first step's, when it is not the initial
    /// context, included).
    pub switches: usize,
    /// Lag in steps of every detected switch (0 = the step of the change).
    pub lags: Vec<usize>,
    /// Switches not followed within their dwell.
    pub missed: usize,
    /// Switches of the active context to a context other than the world's.
    pub spurious: usize,
    /// Steps whose active context is the world's.
    pub correct_steps: usize,
    /// Steps called unknown (all in known worlds here).
    pub unknown_steps: usize,
    /// Wall seconds.
    pub seconds: f64,
}

impl SwitchingResult {
    /// The `q`-quantile of the lags (nearest rank), `None` without any.
    pub fn lag_quantile(&self, q: f64) -> Option<usize> {
        let mut l = self.lags.clone();
        l.sort_unstable();
        (!l.is_empty()).then(|| l[((q * l.len() as f64).ceil() as usize).clamp(1, l.len()) - 1])
    }
}

/// One unknown world's detection figures under one rule.
#[derive(Debug, Clone, Serialize)]
pub struct UnknownResult {
    /// The world.
    pub world: String,
    /// The rule.
    pub rule: RuleVariant,
    /// Visits.
    pub visits: usize,
    /// Visits flagged within 3 steps of entering.
    pub detected_within_3: usize,
    /// Frames of the world from a visit's 3rd step on.
    pub late_frames: usize,
    /// Of those, flagged unknown.
    pub late_flagged: usize,
    /// Steps in the known worlds around the visits.
    pub known_steps: usize,
    /// Of those, flagged unknown.
    pub known_flagged: usize,
    /// Steps after the return to the known world until its context was
    /// active and not unknown, per visit.
    pub recovery: Vec<usize>,
}

/// Everything the section measured.
#[derive(Debug, Clone, Serialize)]
pub struct ContextEvidenceReport {
    /// The settings.
    pub config: ContextEvidenceConfig,
    /// The bank's worlds (index = context).
    pub worlds: Vec<String>,
    /// Each decoder's calibration (fit statistics among them).
    pub calibrations: Vec<CalibrationResult>,
    /// The classifier's temperature and measures.
    pub classifier: ClassifierCalibration,
    /// Its reliability diagram at `T = 1` and at the fitted `T`.
    pub reliability: [Vec<ReliabilityBin>; 2],
    /// The switching benchmark, per rule.
    pub switching: Vec<SwitchingResult>,
    /// Unknown-world detection, per world and rule.
    pub unknown: Vec<UnknownResult>,
    /// The fig. 14 replica (two_walls, turned after step 14) under the vote
    /// and under the filter (evidence + classifier).
    pub fig14: [ContextSwitchResult; 2],
    /// Wall seconds of the whole section.
    pub seconds: f64,
}

/// The frame of `world` at the position `p` with the thesis heading
/// (`pi / 2`, facing the wall; also inside a room).
fn frame_at(world: &World, p: [f64; 2]) -> Result<Frame> {
    let mut env = EnvBuilder::new(world.clone()).build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(p[0], p[1], std::f64::consts::FRAC_PI_2)),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)
        .with_context(|| format!("pose {p:?} in `{}`", world.name()))?;
    Ok(env.frame().clone())
}

/// A position free in every one of `worlds`.
fn free_in_all(worlds: &[World], lim: f64, rng: &mut ChaCha8Rng) -> Result<[f64; 2]> {
    let scenes: Vec<Scene> = worlds.iter().map(Scene::new).collect();
    for _ in 0..1000 {
        let p = free_position(&scenes[0], lim, rng)?;
        let yaw = std::f64::consts::FRAC_PI_2;
        if scenes
            .iter()
            .all(|s| s.check_pose(Pose::new(p[0], p[1], yaw)).is_ok())
        {
            return Ok(p);
        }
    }
    bail!("no position in [-{lim}, {lim}]^2 is free in every world")
}

/// The classifier's temperature, fitted on `frames` held-out frames per
/// world (poses from `seed`), or reused from the bank directory when it was
/// fitted on this classifier with the same frames and seed.
fn calibrate_classifier(
    models_dir: &Path,
    bank: &ModelBank,
    classifier: &dyn ContextModel,
    worlds: &[World],
    frames: usize,
    seed: u64,
    lim: f64,
) -> Result<(ClassifierCalibration, [Vec<ReliabilityBin>; 2])> {
    let entry = bank.classifier().context("the bank has no classifier")?;
    let meta = serde_json::to_value(&entry.meta)?;
    let mut logits = Vec::new();
    let mut labels = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (class, w) in worlds.iter().enumerate() {
        for _ in 0..frames {
            let p = free_in_all(std::slice::from_ref(w), lim, &mut rng)?;
            let t = ObservedImage::from(&frame_at(w, p)?).to_tensor()?;
            let row = classifier
                .logits(&t)?
                .to_dtype(DType::F64)?
                .flatten_all()?
                .to_vec1::<f64>()?;
            logits.push(row);
            labels.push(class);
        }
    }
    let path = classifier_calibration_path(models_dir);
    // Reused only when fitted on this classifier, frames and seed.
    let reused = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<ClassifierCalibrationFile>(&t).ok())
        .filter(|f| {
            f.classifier == meta
                && f.frames == frames
                && f.seed == seed
                && f.calibration.validate().is_ok()
        })
        .map(|f| f.calibration);
    let cal = match reused {
        Some(c) => c,
        None => {
            let c = fit_temperature(&logits, &labels)?;
            let file = ClassifierCalibrationFile {
                classifier: meta,
                frames,
                seed,
                calibration: c.clone(),
            };
            std::fs::write(&path, serde_json::to_string_pretty(&file)?)
                .with_context(|| format!("writing {}", path.display()))?;
            c
        }
    };
    let bins = [
        reliability(&logits, &labels, 1.0),
        reliability(&logits, &labels, cal.temperature),
    ];
    Ok((cal, bins))
}

/// The world schedule of one sequence: `steps` world indices among `n`,
/// starting anywhere, each dwell 1 step with probability 0.3, else 2-10.
fn schedule(n: usize, steps: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut out = Vec::with_capacity(steps);
    let mut w = rng.random_range(0..n);
    while out.len() < steps {
        let dwell = if rng.random_bool(0.3) {
            1
        } else {
            rng.random_range(2..=10)
        };
        out.extend(std::iter::repeat_n(w, dwell.min(steps - out.len())));
        w = (w + rng.random_range(1..n)) % n;
    }
    out
}

/// One agent run standing at `p` through `frames[worlds[t]]`: the active
/// context and the unknown flag per step.
fn run_sequence(
    models: &AgentModels,
    config: &AgentConfig,
    frames: &[Tensor],
    worlds: &[usize],
    p: [f64; 2],
) -> Result<Vec<(usize, bool, bool)>> {
    let mut agent = Agent::new(models.clone(), config.clone())?;
    agent.reset_hypotheses(&[p], p)?;
    worlds
        .iter()
        .map(|&w| {
            let r = agent.step(&frames[w], None)?;
            Ok((r.context.active, r.context.switched, r.context.unknown()))
        })
        .collect()
}

/// The agent config of a rule: `base` (the global mode's Levenberg-Marquardt
/// step on one hypothesis, the bank's calibrations) with the rule.
fn rule_config(base: &AgentConfig, rule: RuleVariant) -> AgentConfig {
    base.clone().with_context(rule.rule())
}

fn switching(
    models: &AgentModels,
    base: &AgentConfig,
    worlds: &[World],
    cfg: &ContextEvidenceConfig,
) -> Result<Vec<SwitchingResult>> {
    let n = worlds.len();
    // Every sequence's pose, schedule and frames, shared by the rules.
    let sequences: Vec<([f64; 2], Vec<usize>, Vec<Tensor>)> = (0..cfg.sequences)
        .into_par_iter()
        .map(|s| {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5717_c400 ^ s as u64);
            let p = free_in_all(worlds, cfg.lim, &mut rng)?;
            let sched = schedule(n, cfg.steps, &mut rng);
            let frames = worlds
                .iter()
                .map(|w| Ok(ObservedImage::from(&frame_at(w, p)?).to_tensor()?))
                .collect::<Result<Vec<_>>>()?;
            Ok((p, sched, frames))
        })
        .collect::<Result<_>>()?;
    RuleVariant::ALL
        .iter()
        .map(|&rule| {
            let t0 = Instant::now();
            let config = rule_config(base, rule);
            let runs: Vec<Vec<(usize, bool, bool)>> = sequences
                .par_iter()
                .map(|(p, sched, frames)| run_sequence(models, &config, frames, sched, *p))
                .collect::<Result<_>>()?;
            let mut r = SwitchingResult {
                rule,
                steps: 0,
                switches: 0,
                lags: Vec::new(),
                missed: 0,
                spurious: 0,
                correct_steps: 0,
                unknown_steps: 0,
                seconds: 0.0,
            };
            for ((_, sched, _), run) in sequences.iter().zip(&runs) {
                r.steps += sched.len();
                for (t, &(active, switched, unknown)) in run.iter().enumerate() {
                    let w = sched[t];
                    r.correct_steps += usize::from(active == w && !unknown);
                    r.unknown_steps += usize::from(unknown);
                    if switched && active != w {
                        r.spurious += 1;
                    }
                    let changed = if t == 0 {
                        w != base.initial_context
                    } else {
                        sched[t - 1] != w
                    };
                    if changed {
                        r.switches += 1;
                        let dwell = sched[t..].iter().take_while(|&&x| x == w).count();
                        match run[t..t + dwell].iter().position(|&(a, _, u)| a == w && !u) {
                            Some(lag) => r.lags.push(lag),
                            None => r.missed += 1,
                        }
                    }
                }
            }
            r.seconds = t0.elapsed().as_secs_f64();
            Ok(r)
        })
        .collect()
}

fn unknown_detection(
    models: &AgentModels,
    base: &AgentConfig,
    worlds: &[World],
    cfg: &ContextEvidenceConfig,
) -> Result<Vec<UnknownResult>> {
    let (before, visit, after) = (8usize, 6usize, 6usize);
    let mut out = Vec::new();
    for (ui, name) in cfg.unknown_worlds.iter().enumerate() {
        let unknown = World::builtin_or_file(name)?;
        if worlds.iter().any(|w| w.name() == unknown.name()) {
            bail!("`{name}` is one of the bank's worlds, not an unknown one");
        }
        // Positions free in the known worlds and in the unknown one (a
        // room's area is smaller).
        let mut all = worlds.to_vec();
        all.push(unknown.clone());
        let lim = cfg.lim.min(unknown.area().x[1] - 0.5);
        let visits: Vec<([f64; 2], usize, Vec<Tensor>)> = (0..cfg.unknown_visits)
            .into_par_iter()
            .map(|v| {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    cfg.seed ^ 0x0bad_c0de ^ ((ui as u64) << 32) ^ v as u64,
                );
                let p = free_in_all(&all, lim, &mut rng)?;
                let known = rng.random_range(0..worlds.len());
                let frames = [&worlds[known], &unknown]
                    .iter()
                    .map(|w| Ok(ObservedImage::from(&frame_at(w, p)?).to_tensor()?))
                    .collect::<Result<Vec<_>>>()?;
                Ok((p, known, frames))
            })
            .collect::<Result<_>>()?;
        for rule in [RuleVariant::Evidence, RuleVariant::Both] {
            let config = rule_config(base, rule).with_initial_context(0);
            let runs: Vec<Vec<(usize, bool, bool)>> = visits
                .par_iter()
                .map(|(p, known, frames)| {
                    // Frame 0: the known world, frame 1: the unknown one.
                    let sched: Vec<usize> = std::iter::repeat_n(0, before)
                        .chain(std::iter::repeat_n(1, visit))
                        .chain(std::iter::repeat_n(0, after))
                        .collect();
                    let mut c = config.clone();
                    c.initial_context = *known;
                    run_sequence(models, &c, frames, &sched, *p)
                })
                .collect::<Result<_>>()?;
            let mut r = UnknownResult {
                world: unknown.name().to_string(),
                rule,
                visits: runs.len(),
                detected_within_3: 0,
                late_frames: 0,
                late_flagged: 0,
                known_steps: 0,
                known_flagged: 0,
                recovery: Vec::new(),
            };
            for ((_, known, _), run) in visits.iter().zip(&runs) {
                let inside = &run[before..before + visit];
                if inside[..3].iter().any(|s| s.2) {
                    r.detected_within_3 += 1;
                }
                r.late_frames += visit - 2;
                r.late_flagged += inside[2..].iter().filter(|s| s.2).count();
                for s in run[..before].iter().chain(&run[before + visit..]) {
                    r.known_steps += 1;
                    r.known_flagged += usize::from(s.2);
                }
                let back = &run[before + visit..];
                r.recovery.push(
                    back.iter()
                        .position(|s| s.0 == *known && !s.2)
                        .unwrap_or(back.len()),
                );
            }
            out.push(r);
        }
    }
    Ok(out)
}

/// Runs the section on `cfg.models` (see the module docs); writes the
/// calibrations beside the bank.
pub fn run(cfg: &ContextEvidenceConfig) -> Result<ContextEvidenceReport> {
    let t0 = Instant::now();
    let bank = ModelBank::load(&cfg.models)
        .with_context(|| format!("loading the model bank in {}", cfg.models.display()))?;
    let (worlds, _) = bank_worlds(&bank, &cfg.models, &[])?;
    if worlds.len() < 2 || bank.pose_dim()? != 2 {
        bail!(
            "the context section needs a bank of >= 2 position-only worlds, {} has {} of pose dimension {}",
            cfg.models.display(),
            worlds.len(),
            bank.pose_dim()?
        );
    }
    let models = AgentModels::from_bank(&bank)?;
    let classifier = models
        .classifier
        .clone()
        .context("the context section needs a bank with a classifier")?;
    let calibrations = bank
        .decoders()?
        .iter()
        .zip(&worlds)
        .map(|(d, w)| {
            calibrate_world(
                &cfg.models,
                w,
                d.model.as_ref(),
                serde_json::to_value(&d.meta)?,
                cfg.calibration_frames,
                cfg.seed,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let (classifier_cal, reliability) = calibrate_classifier(
        &cfg.models,
        &bank,
        classifier.as_ref(),
        &worlds,
        cfg.calibration_frames,
        cfg.seed ^ 0xc1a5,
        cfg.lim,
    )?;
    // The thesis' agent for the fig. 14 replica; for the benchmarks one
    // belief refined by Levenberg-Marquardt steps from the true pose (the
    // thesis' gradient step drifts metres away over a sequence, and a
    // drifted belief fits no world: that would measure the perception, not
    // the context rule).
    let thesis = AgentConfig::thesis()
        .with_calibration(calibrations.iter().map(|c| c.calibration.clone()).collect());
    let thesis = AgentConfig {
        classifier_temperature: classifier_cal.temperature,
        ..thesis
    };
    let base = thesis
        .clone()
        .with_mode(InferenceMode::Global)
        .with_global(GlobalConfig {
            hypotheses: 1,
            ..GlobalConfig::default()
        });
    let switching = switching(&models, &base, &worlds, cfg)?;
    let unknown = unknown_detection(&models, &base, &worlds, cfg)?;
    let two_walls = World::builtin("two_walls")?;
    let fig14 = [RuleVariant::Vote, RuleVariant::Both].map(|rule| {
        context_switch::run(
            &two_walls,
            &models,
            &ContextSwitchSpec {
                steps: cfg.fig14_steps.0,
                turn_step: cfg.fig14_steps.1,
                position: [0.0, 0.0],
                config: thesis.clone().with_context(rule.rule()),
            },
        )
    });
    let [a, b] = fig14;
    let fig14 = [a?, b?];
    Ok(ContextEvidenceReport {
        config: cfg.clone(),
        worlds: worlds.iter().map(|w| w.name().to_string()).collect(),
        calibrations,
        classifier: classifier_cal,
        reliability,
        switching,
        unknown,
        fig14,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Writes the section's files into `out`: `report.md`, `context.json` (every
/// figure), `context_switching.csv` (one row per rule), `context_lags.csv`
/// (one row per detected switch), `context_unknown.csv`, and the fig. 14
/// replica's `context_switch_vote.png` and `context_switch_posterior.png`,
/// and the classifier's reliability diagram `classifier_reliability.png`.
pub fn write(out: &Path, r: &ContextEvidenceReport) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = |name: &str| out.join(name);
    let write_text = |name: &str, text: String| {
        std::fs::write(path(name), text)
            .with_context(|| format!("writing {}", path(name).display()))
    };
    write_text("context.json", serde_json::to_string_pretty(r)?)?;
    let mut w = csv::Writer::from_path(path("context_switching.csv"))?;
    w.write_record([
        "rule",
        "steps",
        "switches",
        "missed",
        "spurious",
        "correct_steps",
        "unknown_steps",
        "lag_median",
        "lag_p95",
        "seconds",
    ])?;
    for s in &r.switching {
        let q = |q| s.lag_quantile(q).map_or(String::new(), |l| l.to_string());
        w.write_record([
            format!("{:?}", s.rule).to_lowercase(),
            s.steps.to_string(),
            s.switches.to_string(),
            s.missed.to_string(),
            s.spurious.to_string(),
            s.correct_steps.to_string(),
            s.unknown_steps.to_string(),
            q(0.5),
            q(0.95),
            format!("{:.1}", s.seconds),
        ])?;
    }
    w.flush()?;
    let mut w = csv::Writer::from_path(path("context_lags.csv"))?;
    w.write_record(["rule", "lag"])?;
    for s in &r.switching {
        for l in &s.lags {
            w.write_record([format!("{:?}", s.rule).to_lowercase(), l.to_string()])?;
        }
    }
    w.flush()?;
    let mut w = csv::Writer::from_path(path("context_unknown.csv"))?;
    w.write_record([
        "world",
        "rule",
        "visits",
        "detected_within_3",
        "late_frames",
        "late_flagged",
        "known_steps",
        "known_flagged",
    ])?;
    for u in &r.unknown {
        w.write_record([
            u.world.clone(),
            format!("{:?}", u.rule).to_lowercase(),
            u.visits.to_string(),
            u.detected_within_3.to_string(),
            u.late_frames.to_string(),
            u.late_flagged.to_string(),
            u.known_steps.to_string(),
            u.known_flagged.to_string(),
        ])?;
    }
    w.flush()?;
    let names: Vec<&str> = r.worlds.iter().map(String::as_str).collect();
    let [vote, filter] = &r.fig14;
    crate::report::plots::memory_ratio(
        &path("context_switch_vote.png"),
        &format!(
            "vote: class shares in the memory (n = {}); turned after step {}",
            vote.spec.config.memory, vote.spec.turn_step
        ),
        &names,
        &vote.ratios,
        vote.switch_step,
    )?;
    let mut with_unknown = names.clone();
    with_unknown.push("unknown");
    crate::report::plots::class_shares(
        &path("context_switch_posterior.png"),
        &format!(
            "evidence filter: posterior per step; turned after step {}",
            filter.spec.turn_step
        ),
        "posterior",
        &with_unknown,
        &filter.posterior,
        filter.switch_step,
    )?;
    let curves: Vec<(String, Vec<(f64, f64)>)> = [1.0, r.classifier.temperature]
        .iter()
        .zip(&r.reliability)
        .map(|(t, bins)| {
            (
                format!("T = {t:.3}"),
                bins.iter()
                    .filter(|b| b.count > 0)
                    .map(|b| (b.confidence, b.accuracy))
                    .collect(),
            )
        })
        .collect();
    crate::report::plots::reliability_diagram(
        &path("classifier_reliability.png"),
        "the classifier on held-out frames: reliability",
        &curves,
    )?;
    let models = r.config.models.display().to_string();
    write_text("report.md", super::report::render_context(r, &models)?)?;
    Ok(())
}
