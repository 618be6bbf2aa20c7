//! Global localization and calibration on a decoder checkpoint and rendered
//! frames of the squares world (a smoke measurement; the experiments proper
//! are `aifnav reproduce`).
//!
//! `cargo run --release -p aifnav-agent --example global_on_decoder -- <decoder stem> [runs] [K] [nav runs]`
//!
//! With `nav runs > 0`, also navigation from anywhere: start and goal
//! uniform over the area, 40 steps of the global mode with the absolute
//! action, the robot moved to each action's target.

use std::path::PathBuf;
use std::sync::Arc;

use aifnav_agent::global_localize;
use aifnav_agent::uncertainty::{CalibrationConfig, calibrate, calibration_samples, coverage};
use aifnav_agent::{Agent, AgentConfig, AgentModels, GlobalConfig, Goal, Observation};
use aifnav_env::{Frame, Pose, RenderQuality, Renderer, Scene, World};
use aifnav_nn::checkpoint::load_decoder;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

fn frames(world: &World, n: usize, seed: u64) -> (Vec<Frame>, Vec<[f64; 2]>) {
    let scene = Scene::new(world);
    let mut renderer = Renderer::new(&scene, RenderQuality::Default);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a = *world.area();
    let yaw = world.spec().start_yaw;
    (0..n)
        .map(|_| {
            let p = [
                rng.random_range(a.x[0]..a.x[1]),
                rng.random_range(a.y[0]..a.y[1]),
            ];
            let mut f = renderer.new_frame();
            renderer.render(&scene, &Pose::new(p[0], p[1], yaw), &mut f);
            (f, p)
        })
        .unzip()
}

fn main() -> anyhow_free::Result {
    let args: Vec<String> = std::env::args().collect();
    let stem = PathBuf::from(args.get(1).expect("decoder stem"));
    let runs: usize = args.get(2).map_or(40, |s| s.parse().expect("runs"));
    let k: usize = args.get(3).map_or(32, |s| s.parse().expect("K"));
    let (decoder, _) = load_decoder(&stem)?;
    let world = World::builtin("squares").map_err(|e| e.to_string())?;
    let area = *world.area();
    let decoder = Arc::new(decoder);
    let models = AgentModels::single(decoder.clone(), area);
    let config = AgentConfig::global().with_global(GlobalConfig {
        hypotheses: k,
        ..GlobalConfig::default()
    });
    // Calibration on 200 held-out frames, then localization of `runs` others.
    let (cal_frames, cal_truth) = frames(&world, 200, 1);
    let cal_obs: Vec<Observation<'_>> = cal_frames.iter().map(Observation::from).collect();
    let cc = CalibrationConfig::default();
    let cal = calibrate(decoder.as_ref(), &area, &cal_obs, &cal_truth, &cc)?;
    println!("calibration on 200 frames: {cal:?}");
    let config = config.with_calibration(vec![cal.clone()]);
    let (test_frames, truth) = frames(&world, runs, 2);
    let t0 = std::time::Instant::now();
    let recs: Vec<_> = test_frames
        .par_iter()
        .zip(&truth)
        .map(|(f, t)| global_localize(&models, f.into(), &config, 20, Some(*t)))
        .collect::<Result<_, _>>()?;
    let secs = t0.elapsed().as_secs_f64();
    let mut err: Vec<f64> = recs
        .iter()
        .map(|r| r.last().unwrap().pose_error_m.unwrap())
        .collect();
    let within = |d: f64| err.iter().filter(|&&e| e <= d).count() as f64 / err.len() as f64;
    let (w10, w25) = (within(0.10), within(0.25));
    // Steps to converge: first step after which the error stays <= 0.10 m.
    let steps: Vec<usize> = recs
        .iter()
        .map(|r| {
            (0..r.len())
                .find(|&s| r[s..].iter().all(|x| x.pose_error_m.unwrap() <= 0.10))
                .map_or(usize::MAX, |s| s + 1)
        })
        .collect();
    let inside = recs
        .iter()
        .zip(&truth)
        .filter(|(r, t)| {
            let last = r.last().unwrap();
            let e = [last.belief_m[0] - t[0], last.belief_m[1] - t[1]];
            last.covariance_m
                .and_then(|c| aifnav_agent::uncertainty::mahalanobis2(e, c))
                .is_some_and(|d| d <= aifnav_agent::uncertainty::chi2_2_quantile(0.95))
        })
        .count();
    err.sort_by(f64::total_cmp);
    let mut conv: Vec<usize> = steps.iter().copied().filter(|&s| s != usize::MAX).collect();
    conv.sort();
    println!(
        "K {k}, {runs} runs x 20 steps ({secs:.1} s wall, rayon default pool): \
         within 0.10 m {:.1}%, within 0.25 m {:.1}%, median error {:.4} m, max {:.3} m, \
         median steps to stay within 0.10 m {:?}, 95% ellipse coverage {:.1}%",
        100.0 * w10,
        100.0 * w25,
        err[err.len() / 2],
        err[err.len() - 1],
        conv.get(conv.len() / 2),
        100.0 * inside as f64 / runs as f64
    );
    // The local-optimum samples of the test frames: calibrated coverage.
    let test_obs: Vec<Observation<'_>> = test_frames.iter().map(Observation::from).collect();
    let s = calibration_samples(decoder.as_ref(), &area, &test_obs, &truth, &cc)?;
    println!(
        "held-out local optima: naive coverage {:.1}%, calibrated {:.1}%",
        100.0 * coverage(&s, 1.0, 0.95),
        100.0 * coverage(&s, cal.inflation, 0.95)
    );
    let nav: usize = args.get(4).map_or(0, |s| s.parse().expect("nav runs"));
    if nav > 0 {
        let (goals, goal_p) = frames(&world, nav, 3);
        let (_, starts) = frames(&world, nav, 4);
        let yaw = world.spec().start_yaw;
        let t0 = std::time::Instant::now();
        let finals: Vec<f64> = (0..nav)
            .into_par_iter()
            .map(|i| {
                let scene = Scene::new(&world);
                let mut renderer = Renderer::new(&scene, RenderQuality::Default);
                let mut agent = Agent::new(models.clone(), config.clone())?;
                let goal = Goal::new(&goals[i])?;
                let mut robot = starts[i];
                agent.reset(robot)?;
                let mut f = renderer.new_frame();
                for _ in 0..40 {
                    renderer.render(&scene, &Pose::new(robot[0], robot[1], yaw), &mut f);
                    let r = agent.step(&f, Some(&goal))?;
                    if let Some(a) = r.action {
                        let t = a.target_m(robot);
                        let (x, y) = area.clamp(t[0], t[1]);
                        robot = [x, y];
                    }
                }
                Ok((robot[0] - goal_p[i][0]).hypot(robot[1] - goal_p[i][1]))
            })
            .collect::<Result<_, aifnav_agent::AgentError>>()?;
        let ok = finals.iter().filter(|&&d| d <= 0.25).count();
        let mut sorted = finals.clone();
        sorted.sort_by(f64::total_cmp);
        println!(
            "navigation: {nav} runs x 40 steps ({:.1} s): within 0.25 m of the goal {ok}/{nav}, \
             median final distance {:.4} m, max {:.3} m",
            t0.elapsed().as_secs_f64(),
            sorted[nav / 2],
            sorted[nav - 1]
        );
    }
    Ok(())
}

/// A `main` result without extra dependencies.
mod anyhow_free {
    /// Any error, boxed.
    pub type Result = std::result::Result<(), Box<dyn std::error::Error>>;
}
