//! The one env + agent loop: a rollout steps the agent on the env's frames
//! and executes its actions through `Env::step`, exactly as a hand-written
//! loop over the public API would.

use std::sync::Arc;

use aifnav_agent::{Agent, AgentConfig, AgentModels, InferenceMode, fixed_length_env, rollout};
use aifnav_env::{Pose, ResetOptions, Task, World};
use aifnav_nn::decoder::Decoder;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// An agent on one seeded, untrained decoder of the thesis' shape.
fn agent(world: &World, mode: InferenceMode) -> Agent {
    let decoder = Decoder::new(&mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let models = AgentModels::single(Arc::new(decoder), *world.area());
    let mut config = AgentConfig::default().with_mode(mode);
    config.global.hypotheses = 4;
    config.global.settle_steps = 0;
    Agent::new(models, config).unwrap()
}

fn options(start: Pose, goal: Option<Pose>) -> ResetOptions {
    ResetOptions {
        pose: Some(start),
        goal,
        ..ResetOptions::default()
    }
}

#[test]
fn navigation_rollout_is_the_hand_written_loop() {
    let world = World::builtin("squares").unwrap();
    let yaw = world.spec().start_yaw;
    let (start, goal) = (Pose::new(-3.0, -2.0, yaw), Pose::new(2.0, 3.0, yaw));
    for mode in [InferenceMode::Thesis, InferenceMode::Global] {
        let steps = 4;
        let mut env = fixed_length_env(world.clone(), Task::Navigation, steps)
            .build()
            .unwrap();
        env.reset_in_place(None, options(start, Some(goal)))
            .unwrap();
        let mut a = agent(&world, mode);
        a.reset([start.x, start.y]).unwrap();
        let run: Vec<_> = rollout(&mut a, &mut env, steps)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(run.len(), steps, "{mode:?}");

        // The same loop by hand.
        let mut env2 = fixed_length_env(world.clone(), Task::Navigation, steps)
            .build()
            .unwrap();
        env2.reset_in_place(None, options(start, Some(goal)))
            .unwrap();
        let goal_image = aifnav_agent::Goal::new(env2.goal_frame().unwrap()).unwrap();
        let mut b = agent(&world, mode);
        b.reset([start.x, start.y]).unwrap();
        for s in &run {
            let pose = env2.scene().pose();
            assert_eq!(s.pose, pose, "{mode:?}");
            assert_eq!(&s.observation, env2.frame(), "{mode:?}");
            let rec = b
                .step_with_truth(env2.frame(), Some(&goal_image), [pose.x, pose.y])
                .unwrap();
            assert_eq!(s.record, rec, "{mode:?}");
            let action = rec.action.expect("navigation steps act");
            let t = env2.step_in_place(action.to_env()).unwrap();
            assert_eq!(s.transition.as_ref(), Some(&t), "{mode:?}");
            assert_eq!(s.pose_after, env2.scene().pose(), "{mode:?}");
            assert!(!t.terminated, "fixed-length runs do not end at the goal");
        }
    }
}

#[test]
fn localization_rollout_leaves_the_robot_in_place_and_drive_moves_it() {
    let world = World::builtin("two_walls").unwrap();
    let yaw = world.spec().start_yaw;
    let start = Pose::new(0.0, 0.0, yaw);
    let mut env = fixed_length_env(world.clone(), Task::Localization, 3)
        .max_turn(std::f64::consts::PI)
        .build()
        .unwrap();
    env.reset_in_place(None, options(start, None)).unwrap();
    let mut a = agent(&world, InferenceMode::Thesis);
    a.reset([1.0, 1.0]).unwrap();
    let mut run = rollout(&mut a, &mut env, 3).unwrap();
    let first = run.step().unwrap().unwrap();
    assert!(first.record.action.is_none() && first.transition.is_none());
    assert_eq!(first.pose, first.pose_after);
    let before = run.env().frame().clone();
    run.drive(aifnav_env::Action::Delta {
        dx: 0.0,
        dy: 0.0,
        dyaw: std::f64::consts::PI,
    })
    .unwrap();
    let second = run.step().unwrap().unwrap();
    assert_ne!(second.observation, before, "the turn shows the other wall");
    assert!(run.step().unwrap().is_some());
    assert!(run.step().unwrap().is_none(), "three steps, then the end");
}
