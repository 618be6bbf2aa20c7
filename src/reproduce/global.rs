//! Beyond the thesis: the agent's `global` mode on real rendered
//! frames at lim = 8 (the whole area), next to the thesis mode.
//!
//! Three experiments per world:
//! 1. **Calibration** ([`super::calibration`]): the Laplace covariance's
//!    inflation of the world's decoder is fitted on held-out rendered frames (seeded poses distinct
//!    from training and from the test poses;
//!    [`aifnav_agent::uncertainty::calibrate`]) and saved next to the models
//!    as `models/calibration-<world>.json`, reused when its decoder and
//!    settings match.
//! 2. **Global localization**: for every `K` of [`GlobalSpec::hypotheses`],
//!    `runs` true poses uniform over the area, each localized from the
//!    seeded cover by one [`aifnav_agent::rollout()`] of `steps` steps in a
//!    localization env reset at the true pose; measured: success within 0.10 m and 0.25 m, median error,
//!    steps to converge ([`steps_to_converge`]), calibration coverage (share
//!    of runs whose truth is inside the last step's 95% ellipse,
//!    [`inside_ellipse`]) and the cost per hypothesis-step (wall and CPU of
//!    the whole parallel experiment, and one core in the steady state by
//!    [`crate::step_cost::step_cost`]).
//! 3. **Global navigation**: starts and goals uniform over the area, the
//!    thesis experiment's loop ([`super::navigation`]) with the global
//!    config; measured: success within 0.25 m and final distance.

use std::path::Path;
use std::time::Instant;

use aifnav_agent::uncertainty::{Calibration, Ellipse, Mat2, chi2_2_quantile, mahalanobis2};
use aifnav_agent::{
    Agent, AgentConfig, AgentModels, ContextRule, GenerativeModel, GlobalConfig, ObservedImage,
    StepRecord, fixed_length_env, rollout,
};
use aifnav_env::{Pose, ResetOptions, Task, World};
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_nn::model_bank::ModelBank;
use aifnav_train::profile::Profile;
use anyhow::{Context, Result};
use rayon::prelude::*;
use serde::Serialize;

use crate::step_cost::{StepCost, step_cost};

use super::ExperimentSizes;
use super::bias_floor::{FloorRun, floor_runs};
use super::calibration::{CalibrationResult, calibrate_world, render_poses};
use super::localization::frames_tensor;
use super::navigation::{self, NavigationResult, NavigationSpec};
use super::stats::{TOL_M, TOL_TIGHT_M, median, share};
use super::stopwatch::process_cpu_ns;

/// Global navigation steps of the quick profile (see [`GlobalSpec::new`]).
pub const QUICK_NAVIGATION_STEPS: usize = 40;

/// Sizes and settings of the global-mode experiments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GlobalSpec {
    /// The `K`s of the localization experiment (one experiment each).
    pub hypotheses: Vec<usize>,
    /// `K` of the navigation experiment.
    pub navigation_hypotheses: usize,
    /// Held-out frames of the calibration.
    pub calibration_frames: usize,
    /// Localization runs per `K` (thesis-sized: 100).
    pub localization_runs: usize,
    /// Localization steps (the global mode's target: <= 20).
    pub localization_steps: usize,
    /// Navigation runs (50; 0 = no navigation experiment).
    pub navigation_runs: usize,
    /// Navigation steps (100).
    pub navigation_steps: usize,
    /// Steps timed by the one-core cost measurement.
    pub cost_steps: usize,
    /// The `K`s of the one-core cost table ([`step_cost`] on the first test
    /// frame; default: [`GlobalSpec::hypotheses`]). Cheap: a way to report
    /// the cost of `K`s whose localization experiment is not run.
    pub cost_hypotheses: Vec<usize>,
    /// How the decoders compute the LM steps' Jacobian (default: on AMX
    /// where present).
    pub jacobian: JacobianPrecision,
}

impl GlobalSpec {
    /// The settings of a profile: K = 32 (quick), K in {16, 32, 64}
    /// (thesis), K = 8 and few frames (tiny); run counts from `sizes`.
    /// Quick navigation runs [`QUICK_NAVIGATION_STEPS`] steps instead of
    /// `sizes.navigation_steps`: the global agent arrives within about 25
    /// (10 of perception, then at most 2 m per step across the 16 m area)
    /// and stands still after; the thesis profile keeps the full count.
    pub fn new(profile: Profile, sizes: &ExperimentSizes) -> Self {
        let (hypotheses, navigation_hypotheses, calibration_frames, cost_steps) = match profile {
            Profile::Tiny => (vec![8], 8, 8, 2),
            Profile::Thesis => (vec![16, 32, 64], 32, 1000, 10),
            _ => (vec![32], 32, 1000, 10),
        };
        Self {
            navigation_hypotheses,
            calibration_frames,
            localization_runs: sizes.localization_runs,
            localization_steps: sizes.localization_steps.min(20),
            navigation_runs: sizes.navigation_runs,
            navigation_steps: match profile {
                Profile::Quick => sizes.navigation_steps.min(QUICK_NAVIGATION_STEPS),
                _ => sizes.navigation_steps,
            },
            cost_steps,
            cost_hypotheses: hypotheses.clone(),
            hypotheses,
            jacobian: JacobianPrecision::default(),
        }
    }
}

/// The global agent config with `K` hypotheses, the Jacobian setting and
/// the calibrations. The context stays the vote: this section measures
/// localization and navigation in one known world, as it always has; the
/// evidence filter (the global mode's default with calibrated fits) is
/// measured in its own section (`--only context`).
pub fn global_config(
    k: usize,
    jacobian: JacobianPrecision,
    calibration: Vec<Calibration>,
) -> AgentConfig {
    AgentConfig::global()
        .with_global(GlobalConfig {
            hypotheses: k,
            jacobian,
            ..GlobalConfig::default()
        })
        .with_calibration(calibration)
        .with_context(ContextRule::Vote)
}

/// The first step (1-based) after which every error stays `<= tol`:
/// `errors[i]` is the error after step `i + 1`. `None` when the last error
/// is above `tol` (or there are no steps).
pub fn steps_to_converge(errors: &[f64], tol: f64) -> Option<usize> {
    let last_bad = errors.iter().rposition(|&e| e.is_nan() || e > tol);
    match last_bad {
        None if errors.is_empty() => None,
        None => Some(1),
        Some(i) if i + 1 == errors.len() => None,
        Some(i) => Some(i + 2),
    }
}

/// Whether `truth_m` lies inside the `confidence` ellipse of
/// `N(belief_m, cov_m)`; `false` without a (positive definite) covariance.
pub fn inside_ellipse(
    belief_m: [f64; 2],
    truth_m: [f64; 2],
    cov_m: Option<Mat2>,
    confidence: f64,
) -> bool {
    let e = [truth_m[0] - belief_m[0], truth_m[1] - belief_m[1]];
    cov_m
        .and_then(|c| mahalanobis2(e, c))
        .is_some_and(|d| d <= chi2_2_quantile(confidence))
}

/// A global-mode agent of `config`, reset for a search from the cover: its
/// hypotheses come from the cover, and its belief (the action state) starts
/// at the area's centre.
pub fn cover_agent(models: &AgentModels, config: AgentConfig) -> Result<Agent> {
    let mut agent = Agent::new(models.clone(), config)?;
    let (x, y) = models.area.denormalize(0.5, 0.5);
    agent.reset([x, y])?;
    Ok(agent)
}

/// One global localization run: the agent of `config` (global mode) from
/// its seeded cover, `steps` steps in a localization env reset at `truth`.
fn localize_run(
    world: &World,
    models: &AgentModels,
    config: &AgentConfig,
    truth: [f64; 2],
    steps: usize,
) -> Result<Vec<StepRecord>> {
    let mut env = fixed_length_env(world.clone(), Task::Localization, steps).build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(truth[0], truth[1], world.spec().start_yaw)),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    let mut agent = cover_agent(models, config.clone())?;
    rollout(&mut agent, &mut env, steps)?
        .map(|s| Ok(s?.record))
        .collect()
}

/// What one global localization experiment (one `K`) measured.
#[derive(Debug, Clone, Serialize)]
pub struct GlobalLocalizationResult {
    /// World.
    pub world: String,
    /// Hypotheses `K`.
    pub hypotheses: usize,
    /// Steps per run.
    pub steps: usize,
    /// True positions, metres.
    pub truth: Vec<[f64; 2]>,
    /// Best belief per run and step (after each step), metres.
    pub beliefs: Vec<Vec<[f64; 2]>>,
    /// Error per run and step, metres.
    pub errors: Vec<Vec<f64>>,
    /// Laplace covariance per run and step, metres^2.
    pub covariances: Vec<Vec<Option<Mat2>>>,
    /// The 95% ellipse of each run's last step.
    pub final_ellipses: Vec<Option<Ellipse>>,
    /// Whether each run's truth is inside its last 95% ellipse.
    pub inside_95: Vec<bool>,
    /// Wall time of the experiment, seconds (runs in parallel).
    pub seconds: f64,
    /// Worker threads the runs were spread over.
    pub threads: usize,
    /// Wall time x threads / hypothesis-steps, ms.
    pub wall_ms_per_hypothesis_step: f64,
    /// Process CPU time / hypothesis-steps, ms.
    pub cpu_ms_per_hypothesis_step: Option<f64>,
    /// One core, steady state ([`step_cost`] in a 1-thread pool).
    pub one_core: Option<StepCost>,
    /// Each run's answer against the decoder's optimum next to the truth
    /// ([`super::bias_floor`]).
    pub floor: Vec<FloorRun>,
}

/// The headline numbers of a [`GlobalLocalizationResult`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GlobalLocalizationSummary {
    /// Runs.
    pub n: usize,
    /// Share within 0.10 m at the last step.
    pub within_0_10: f64,
    /// Share within 0.25 m at the last step.
    pub within_0_25: f64,
    /// Median final error, metres.
    pub median: f64,
    /// Share of runs that converged ([`steps_to_converge`] within 0.10 m).
    pub converged: f64,
    /// Median steps to converge over the converged runs.
    pub median_steps: Option<f64>,
    /// Share of runs whose truth is inside the last 95% ellipse.
    pub coverage: f64,
}

/// Summarises error tracks (`errors[run][i]` after step `i + 1`) and the
/// per-run ellipse flags.
pub fn summarize(errors: &[Vec<f64>], inside_95: &[bool]) -> GlobalLocalizationSummary {
    let finals: Vec<f64> = errors.iter().filter_map(|e| e.last().copied()).collect();
    let within = |r: f64| share(&finals.iter().map(|&e| e <= r).collect::<Vec<_>>());
    let steps: Vec<Option<usize>> = errors
        .iter()
        .map(|e| steps_to_converge(e, TOL_TIGHT_M))
        .collect();
    let conv: Vec<f64> = steps.iter().flatten().map(|&s| s as f64).collect();
    GlobalLocalizationSummary {
        n: finals.len(),
        within_0_10: within(TOL_TIGHT_M),
        within_0_25: within(TOL_M),
        median: median(&finals),
        converged: share(&steps.iter().map(Option::is_some).collect::<Vec<_>>()),
        median_steps: (!conv.is_empty()).then(|| median(&conv)),
        coverage: share(inside_95),
    }
}

impl GlobalLocalizationResult {
    /// The headline numbers.
    pub fn summary(&self) -> GlobalLocalizationSummary {
        summarize(&self.errors, &self.inside_95)
    }
}

/// Runs global localization with `k` hypotheses on `runs` rendered frames
/// at poses uniform over the area (from `seed`).
#[allow(clippy::too_many_arguments)]
pub fn localization(
    world: &World,
    models: &AgentModels,
    calibration: &Calibration,
    k: usize,
    spec: &GlobalSpec,
    seed: u64,
) -> Result<GlobalLocalizationResult> {
    let (runs, steps, cost_steps) = (
        spec.localization_runs,
        spec.localization_steps,
        spec.cost_steps,
    );
    let (frames, truth) = render_poses(world, runs, seed)?;
    let config = global_config(k, spec.jacobian, vec![calibration.clone()]);
    let t0 = Instant::now();
    let cpu0 = process_cpu_ns();
    let records: Vec<Vec<StepRecord>> = truth
        .par_iter()
        .map(|t| localize_run(world, models, &config, *t, steps))
        .collect::<Result<_>>()?;
    let seconds = t0.elapsed().as_secs_f64();
    let cpu = cpu0.zip(process_cpu_ns()).map(|(a, b)| b.saturating_sub(a));
    let threads = rayon::current_num_threads();
    let hyp_steps = (runs * steps * k).max(1) as f64;
    // One core, steady state, on the first frame.
    let one_core = match frames.first() {
        Some(f) if cost_steps > 0 => {
            let obs = ObservedImage::from(f).to_tensor()?;
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
            let c = pool.install(|| {
                step_cost::<2>(
                    models.decoders[0].as_ref(),
                    &obs,
                    &config.global,
                    &[k],
                    cost_steps,
                )
            })?;
            c.into_iter().next()
        }
        _ => None,
    };
    let n: usize = models.decoders[0].image_shape().iter().product();
    let found_m: Vec<[f64; 2]> = records
        .iter()
        .map(|r| r.last().map_or([f64::NAN; 2], |l| l.belief_m))
        .collect();
    let found_sq: Vec<f64> = records
        .iter()
        .map(|r| r.last().map_or(f64::NAN, |l| l.mse * n as f64))
        .collect();
    let floor = floor_runs(
        models.decoders[0].as_ref(),
        world.area(),
        &frames_tensor(&frames)?,
        &truth,
        &found_m,
        &found_sq,
        &config.global.lm,
    )?;
    let inside_95 = records
        .iter()
        .zip(&truth)
        .map(|(r, t)| {
            r.last()
                .is_some_and(|l| inside_ellipse(l.belief_m, *t, l.covariance_m, 0.95))
        })
        .collect();
    Ok(GlobalLocalizationResult {
        world: world.name().to_string(),
        hypotheses: k,
        steps,
        beliefs: records
            .iter()
            .map(|r| r.iter().map(|s| s.belief_m).collect())
            .collect(),
        errors: records
            .iter()
            .map(|r| {
                r.iter()
                    .map(|s| s.pose_error_m.unwrap_or(f64::NAN))
                    .collect()
            })
            .collect(),
        covariances: records
            .iter()
            .map(|r| r.iter().map(|s| s.covariance_m).collect())
            .collect(),
        final_ellipses: records
            .iter()
            .map(|r| r.last().and_then(|s| s.ellipse_95))
            .collect(),
        inside_95,
        truth,
        seconds,
        threads,
        wall_ms_per_hypothesis_step: seconds * 1e3 * threads as f64 / hyp_steps,
        cpu_ms_per_hypothesis_step: cpu.map(|c| c as f64 / 1e6 / hyp_steps),
        one_core,
        floor,
    })
}

/// Runs global navigation: the thesis navigation loop with starts and goals
/// uniform over the area (lim = 8) and the global config.
pub fn navigation(
    world: &World,
    models: &AgentModels,
    calibration: &Calibration,
    k: usize,
    spec: &GlobalSpec,
    seed: u64,
) -> Result<NavigationResult> {
    let spec = NavigationSpec {
        lim: 8.0,
        runs: spec.navigation_runs,
        steps: spec.navigation_steps,
        config: global_config(k, spec.jacobian, vec![calibration.clone()]),
        seed,
    };
    navigation::run(world, models, &spec)
}

/// Everything the global-mode experiments measured.
#[derive(Debug, Clone, Serialize)]
pub struct GlobalResult {
    /// The settings.
    pub spec: GlobalSpec,
    /// One per experiment world.
    pub calibrations: Vec<CalibrationResult>,
    /// One per (world, `K`).
    pub localizations: Vec<GlobalLocalizationResult>,
    /// One per world.
    pub navigations: Vec<NavigationResult>,
    /// Per world: the one-core cost of every `K` of
    /// [`GlobalSpec::cost_hypotheses`].
    pub costs: Vec<(String, Vec<StepCost>)>,
}

#[derive(Serialize)]
struct GlobalLocalizationRow {
    run: usize,
    step: usize,
    truth_x: f64,
    truth_y: f64,
    belief_x: f64,
    belief_y: f64,
    error_m: f64,
    cov_xx: f64,
    cov_xy: f64,
    cov_yy: f64,
}

/// `<stem>.csv`: one row per run and step with the covariance (metres^2;
/// empty when singular).
pub fn write_localization_csv(path: &Path, r: &GlobalLocalizationResult) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| path.display().to_string())?;
    for (run, b) in r.beliefs.iter().enumerate() {
        for (i, p) in b.iter().enumerate() {
            let c = r.covariances[run][i].unwrap_or([[f64::NAN; 2]; 2]);
            w.serialize(GlobalLocalizationRow {
                run,
                step: i + 1,
                truth_x: r.truth[run][0],
                truth_y: r.truth[run][1],
                belief_x: p[0],
                belief_y: p[1],
                error_m: r.errors[run][i],
                cov_xx: c[0][0],
                cov_xy: c[0][1],
                cov_yy: c[1][1],
            })?;
        }
    }
    w.flush().with_context(|| path.display().to_string())?;
    Ok(())
}

#[derive(Serialize)]
struct FloorRow {
    run: usize,
    truth_x: f64,
    truth_y: f64,
    found_x: f64,
    found_y: f64,
    floor_x: f64,
    floor_y: f64,
    found_error_m: f64,
    floor_error_m: f64,
    found_to_floor_m: f64,
    found_sq_error: f64,
    floor_sq_error: f64,
    truth_sq_error: f64,
    verdict: &'static str,
}

/// `<stem>_floor.csv`: one row per run, its answer against the floor
/// ([`super::bias_floor`]).
pub fn write_floor_csv(path: &Path, r: &GlobalLocalizationResult) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| path.display().to_string())?;
    for (run, f) in r.floor.iter().enumerate() {
        let found = r.beliefs[run].last().copied().unwrap_or([f64::NAN; 2]);
        w.serialize(FloorRow {
            run,
            truth_x: r.truth[run][0],
            truth_y: r.truth[run][1],
            found_x: found[0],
            found_y: found[1],
            floor_x: f.floor_m[0],
            floor_y: f.floor_m[1],
            found_error_m: r.errors[run].last().copied().unwrap_or(f64::NAN),
            floor_error_m: f.floor_error_m,
            found_to_floor_m: f.found_to_floor_m,
            found_sq_error: f.found_sq_error,
            floor_sq_error: f.floor_sq_error,
            truth_sq_error: f.truth_sq_error,
            verdict: f.verdict.name(),
        })?;
    }
    w.flush().with_context(|| path.display().to_string())?;
    Ok(())
}

/// Runs the three experiments in every experiment world and writes their
/// CSVs and figures into `out` (see the module docs). `thesis_errors`
/// gives, per world, the thesis mode's lim-8 camera localization errors
/// (with the start as entry 0) for the comparison figure.
#[allow(clippy::too_many_arguments)]
pub fn run(
    out: &Path,
    models_dir: &Path,
    bank: &ModelBank,
    worlds: &[(&World, usize)],
    area: aifnav_env::Area,
    spec: &GlobalSpec,
    seed: u64,
    thesis_errors: &[(&str, &[Vec<f64>])],
) -> Result<GlobalResult> {
    let entries = bank.decoders()?;
    let mut result = GlobalResult {
        spec: spec.clone(),
        calibrations: Vec::new(),
        localizations: Vec::new(),
        navigations: Vec::new(),
        costs: Vec::new(),
    };
    for &(world, class) in worlds {
        let entry = entries
            .get(class)
            .with_context(|| format!("no decoder for class {class}"))?;
        let decoder: std::sync::Arc<dyn GenerativeModel> = entry.model.clone();
        let decoder = decoder
            .with_jacobian_precision(spec.jacobian)
            .unwrap_or(decoder);
        let single = AgentModels::single(decoder.clone(), area);
        let meta = serde_json::to_value(&entry.meta)?;
        let cal = calibrate_world(
            models_dir,
            world,
            decoder.as_ref(),
            meta,
            spec.calibration_frames,
            seed.wrapping_add(700),
        )?;
        eprintln!(
            "global: calibration of {} ({}): inflation {:.2}",
            world.name(),
            if cal.reused { "reused" } else { "fitted" },
            cal.calibration.inflation
        );
        let mut per_k = Vec::new();
        for &k in &spec.hypotheses {
            let r = localization(
                world,
                &single,
                &cal.calibration,
                k,
                spec,
                seed.wrapping_add(800),
            )?;
            let stem = format!("global_localization_{}_k{k}", world.name());
            write_localization_csv(&out.join(format!("{stem}.csv")), &r)?;
            write_floor_csv(&out.join(format!("{stem}_floor.csv")), &r)?;
            eprintln!(
                "global localization, {}, K = {k}: {:.1} s",
                world.name(),
                r.seconds
            );
            per_k.push(r);
        }
        // Figures: the final beliefs with their 95% ellipses (the K of the
        // navigation, or the first), and the error per step next to the
        // thesis mode.
        let main = per_k
            .iter()
            .find(|r| r.hypotheses == spec.navigation_hypotheses)
            .or(per_k.first());
        if let Some(r) = main {
            let shown: Vec<crate::report::plots::BeliefEllipse> = (0..r.truth.len().min(6))
                .map(|i| crate::report::plots::BeliefEllipse {
                    truth: r.truth[i],
                    belief: *r.beliefs[i].last().unwrap_or(&[f64::NAN; 2]),
                    ellipse: r.final_ellipses[i]
                        .map(|e| (e.center_m, e.semi_major_m, e.semi_minor_m, e.angle_rad)),
                })
                .collect();
            crate::report::plots::belief_ellipses(
                &out.join(format!("global_localization_{}_ellipses.png", world.name())),
                &format!(
                    "global localization, {}, K = {}: last belief and 95% ellipse",
                    world.name(),
                    r.hypotheses
                ),
                &shown,
            )?;
            let thesis: Vec<Vec<f64>> = thesis_errors
                .iter()
                .find(|(w, _)| *w == world.name())
                .map(|(_, e)| e.to_vec())
                .unwrap_or_default();
            let label = format!("global, K = {}", r.hypotheses);
            // Global records start after the first step; the thesis runs at
            // their start.
            let mut series: Vec<(&str, &[Vec<f64>], usize)> = vec![(label.as_str(), &r.errors, 1)];
            if !thesis.is_empty() {
                series.push(("thesis mode, lim = 8", &thesis, 0));
            }
            crate::report::plots::error_per_step(
                &out.join(format!("global_localization_{}_error.png", world.name())),
                &format!(
                    "localization from anywhere, {}: error per step",
                    world.name()
                ),
                "error (m)",
                &series,
            )?;
        }
        if spec.cost_steps > 0 && !spec.cost_hypotheses.is_empty() {
            // The first test frame of the localization experiment.
            let (frames, _) = render_poses(world, 1, seed.wrapping_add(800))?;
            let obs = ObservedImage::from(&frames[0]).to_tensor()?;
            let config = global_config(1, spec.jacobian, vec![cal.calibration.clone()]);
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
            let costs = pool.install(|| {
                step_cost::<2>(
                    decoder.as_ref(),
                    &obs,
                    &config.global,
                    &spec.cost_hypotheses,
                    spec.cost_steps,
                )
            })?;
            result.costs.push((world.name().to_string(), costs));
        }
        let calibration = cal.calibration.clone();
        result.calibrations.push(cal);
        result.localizations.extend(per_k);
        if spec.navigation_runs == 0 {
            continue;
        }
        let nav = navigation(
            world,
            &single,
            &calibration,
            spec.navigation_hypotheses,
            spec,
            seed.wrapping_add(900),
        )?;
        let stem = format!("global_navigation_{}", world.name());
        let title = format!(
            "global navigation, {}, K = {}",
            world.name(),
            spec.navigation_hypotheses
        );
        super::output::navigation(out, &stem, &title, world.area(), &nav)?;
        super::output::error_per_step(out, &stem, &title, &[("global", &nav.errors)])?;
        eprintln!("{title}: {:.1} s", nav.seconds);
        result.navigations.push(nav);
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_to_converge_is_the_first_step_after_which_the_error_stays_small() {
        assert_eq!(steps_to_converge(&[], 0.1), None);
        assert_eq!(steps_to_converge(&[0.05, 0.01], 0.1), Some(1));
        assert_eq!(
            steps_to_converge(&[3.0, 0.05, 0.2, 0.05, 0.01], 0.1),
            Some(4)
        );
        assert_eq!(steps_to_converge(&[3.0, 0.05, 0.2], 0.1), None);
        assert_eq!(steps_to_converge(&[3.0, f64::NAN, 0.05], 0.1), Some(3));
    }

    #[test]
    fn ellipse_membership_and_summary_counts() {
        // Cov = diag(0.01, 0.04) m^2: the 95% ellipse has semi-axes
        // sqrt(5.991 * 0.01) = 0.245 m in x and 0.490 m in y.
        let cov = Some([[0.01, 0.0], [0.0, 0.04]]);
        assert!(inside_ellipse([0.0, 0.0], [0.24, 0.0], cov, 0.95));
        assert!(!inside_ellipse([0.0, 0.0], [0.25, 0.0], cov, 0.95));
        assert!(inside_ellipse([1.0, 1.0], [1.0, 1.48], cov, 0.95));
        assert!(!inside_ellipse([0.0, 0.0], [0.0, 0.0], None, 0.95));
        assert!(!inside_ellipse(
            [0.0, 0.0],
            [0.0, 0.0],
            Some([[0.0, 0.0], [0.0, 0.0]]),
            0.95
        ));
        let errors = vec![
            vec![2.0, 0.05, 0.01],
            vec![2.0, 3.0, 0.2],
            vec![0.5, 0.08, 0.09],
            vec![1.0, 1.0, 4.0],
        ];
        let s = summarize(&errors, &[true, false, true, true]);
        assert_eq!(s.n, 4);
        assert_eq!(s.within_0_10, 0.5);
        assert_eq!(s.within_0_25, 0.75);
        assert!((s.median - 0.145).abs() < 1e-12);
        assert_eq!(s.converged, 0.5);
        assert_eq!(s.median_steps, Some(2.0));
        assert_eq!(s.coverage, 0.75);
    }

    #[test]
    fn profiles_cap_localization_at_20_steps() {
        let s = GlobalSpec::new(Profile::Quick, &ExperimentSizes::THESIS);
        assert_eq!(s.localization_steps, 20);
        assert_eq!(s.hypotheses, vec![32]);
        assert_eq!(s.localization_runs, 100);
        assert_eq!((s.navigation_runs, s.navigation_steps), (50, 40));
        let t = GlobalSpec::new(Profile::Thesis, &ExperimentSizes::THESIS);
        assert_eq!(t.hypotheses, vec![16, 32, 64]);
        assert_eq!((t.navigation_runs, t.navigation_steps), (50, 100));
        let tiny = GlobalSpec::new(Profile::Tiny, &ExperimentSizes::TINY);
        assert_eq!(tiny.localization_steps, 5);
    }
}
