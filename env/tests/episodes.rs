//! Episodes of the env through its public API: seeding, step errors,
//! truncation, bad configs and poses, world switches, the rooms' headings,
//! driving and the heading tolerance.

use std::f64::consts::{FRAC_PI_4, PI};

use aifnav_env::{
    Action, ActionMode, DEFAULT_HEADING_TOLERANCE, Env, EnvBuilder, EnvError, Pose, ResetOptions,
    Task, World,
};

fn nav() -> Env {
    EnvBuilder::new(World::builtin("squares").unwrap())
        .task(Task::Navigation)
        .build()
        .unwrap()
}

#[test]
fn same_seed_same_episode() {
    let run = |seed| {
        let mut env = nav();
        let (obs, info) = env.reset(Some(seed), ResetOptions::default()).unwrap();
        let mut poses = vec![info.pose];
        for i in 0..10 {
            let a = env
                .action_from_normalized(&[((i as f64) * 0.37).sin(), 0.3])
                .unwrap();
            poses.push(env.step(a).unwrap().info.pose);
        }
        (obs, poses)
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7).1, run(8).1);
}

#[test]
fn step_before_reset_and_after_end_is_an_error() {
    let mut env = nav();
    let a = Action::Delta {
        dx: 0.1,
        dy: 0.0,
        dyaw: 0.0,
    };
    assert!(matches!(env.step(a), Err(EnvError::State(_))));
    let opts = ResetOptions {
        pose: Some(Pose::new(0.0, 0.0, 1.0)),
        goal: Some(Pose::new(0.3, 0.0, 1.0)),
        world: None,
    };
    env.reset(Some(1), opts).unwrap();
    let s = env.step(a).unwrap();
    assert!(s.terminated && !s.truncated);
    assert!((s.reward - 0.1).abs() < 1e-9, "{}", s.reward);
    assert!(matches!(env.step(a), Err(EnvError::State(_))));
}

#[test]
fn nan_actions_are_refused_and_leave_the_env_usable() {
    let mut env = nav();
    env.reset(Some(3), ResetOptions::default()).unwrap();
    let before = env.info();
    let e = env.step(Action::Goto {
        x: f64::NAN,
        y: 0.0,
        yaw: None,
    });
    assert!(matches!(e, Err(EnvError::Action(_))));
    assert_eq!(env.info(), before);
    env.step(Action::Goto {
        x: 1.0,
        y: 1.0,
        yaw: None,
    })
    .unwrap();
}

#[test]
fn truncates_at_max_steps() {
    let mut env = EnvBuilder::new(World::builtin("circles").unwrap())
        .max_episode_steps(3)
        .build()
        .unwrap();
    env.reset(Some(0), ResetOptions::default()).unwrap();
    let a = Action::Delta {
        dx: 0.0,
        dy: 0.0,
        dyaw: 0.0,
    };
    let flags: Vec<_> = (0..3)
        .map(|_| {
            let s = env.step(a).unwrap();
            (s.terminated, s.truncated, s.reward)
        })
        .collect();
    assert_eq!(
        flags,
        vec![(false, false, 0.0), (false, false, 0.0), (false, true, 0.0)]
    );
}

#[test]
fn bad_config_and_bad_reset_poses_are_errors() {
    let b = EnvBuilder::new(World::builtin("squares").unwrap());
    assert!(matches!(
        b.clone().max_step(-1.0).build(),
        Err(EnvError::Config(_))
    ));
    assert!(matches!(
        b.clone().max_episode_steps(0).build(),
        Err(EnvError::Config(_))
    ));
    let mut env = b.build().unwrap();
    let opts = ResetOptions {
        pose: Some(Pose::new(50.0, 0.0, 0.0)),
        ..Default::default()
    };
    assert!(matches!(env.reset(Some(0), opts), Err(EnvError::Pose(_))));
    env.reset(Some(0), ResetOptions::default()).unwrap();
}

#[test]
fn reset_can_switch_worlds() {
    let mut env = nav();
    let opts = ResetOptions {
        world: Some(World::builtin("circles").unwrap()),
        ..Default::default()
    };
    let (_, info) = env.reset(Some(0), opts).unwrap();
    assert_eq!(info.world, "circles");
    assert_eq!(info.world_class, Some(1));
    assert!(info.goal.is_some());
}

fn room_nav() -> Env {
    EnvBuilder::new(World::builtin("busy_room").unwrap())
        .task(Task::Navigation)
        .action_mode(ActionMode::Drive)
        .build()
        .unwrap()
}

#[test]
fn rooms_sample_headings_and_take_pose_actions_with_one() {
    let mut env = EnvBuilder::new(World::builtin("sparse_room").unwrap())
        .action_mode(ActionMode::Absolute)
        .build()
        .unwrap();
    // Absolute actions carry the heading in a room without `turn`.
    assert_eq!(env.action_dim(), 3);
    let yaws: Vec<f64> = (0..200)
        .map(|seed| {
            env.reset(Some(seed), ResetOptions::default())
                .unwrap()
                .1
                .pose
                .yaw
        })
        .collect();
    assert!(yaws.iter().all(|y| (-PI..PI).contains(y)));
    // Roughly uniform: every quarter of the circle holds 15-35% of them.
    for q in 0..4 {
        let lo = -PI + q as f64 * PI / 2.0;
        let n = yaws
            .iter()
            .filter(|&&y| y >= lo && y < lo + PI / 2.0)
            .count();
        assert!((30..=70).contains(&n), "quarter {q}: {n} of 200");
    }
    let a = env.action_from_normalized(&[0.5, -0.5, -0.5]).unwrap();
    let s = env.step(a).unwrap();
    assert_eq!(s.info.pose, Pose::new(2.0, -2.0, -PI / 2.0));
}

#[test]
fn driving_turns_then_moves_and_stops_at_a_pillar() {
    let mut env = room_nav();
    assert_eq!(env.action_dim(), 2);
    // Pillar 1 stands at (2.6, 2.2), radius 0.25: start 1 m to its west,
    // facing south, and ask for a quarter turn left (to face east)
    // followed by a long drive.
    let opts = ResetOptions {
        pose: Some(Pose::new(1.6, 2.2, -PI / 2.0)),
        goal: Some(Pose::new(-3.0, -3.0, 0.0)),
        world: None,
    };
    env.reset(Some(0), opts).unwrap();
    let turn = env.action_from_normalized(&[0.0, 1.0]).unwrap();
    let s = env.step(turn).unwrap();
    assert!((s.info.pose.yaw - (-PI / 2.0 + FRAC_PI_4)).abs() < 1e-12);
    assert_eq!((s.info.pose.x, s.info.pose.y), (1.6, 2.2));
    env.step(turn).unwrap();
    let forward = env.action_from_normalized(&[1.0, 0.0]).unwrap();
    let mut blocked = false;
    for _ in 0..4 {
        let s = env.step(forward).unwrap();
        blocked |= s.info.blocked;
    }
    let p = env.info().pose;
    assert!(blocked, "{p:?}");
    // Stopped by rapier at contact: the footprint's half length (0.1405
    // m) plus the contact margin short of the pillar's face.
    assert!(p.yaw.abs() < 1e-12 && (p.y - 2.2).abs() < 1e-9, "{p:?}");
    assert!(p.x < 2.6 - 0.25 - 0.14 && p.x > 2.6 - 0.25 - 0.2, "{p:?}");
}

#[test]
fn navigation_success_needs_the_heading_too() {
    let mut env = room_nav();
    let opts = ResetOptions {
        pose: Some(Pose::new(0.0, 0.0, 0.0)),
        goal: Some(Pose::new(0.1, 0.0, 0.5)),
        world: None,
    };
    let (_, info) = env.reset(Some(0), opts).unwrap();
    assert_eq!(info.success, Some(false));
    assert!((info.heading_error.unwrap() - 0.5).abs() < 1e-12);
    // Turning the 0.5 rad (max_turn is pi/4) reaches the goal.
    let s = env
        .step(Action::Drive {
            forward: 0.0,
            turn: 0.5,
        })
        .unwrap();
    assert!(s.terminated && s.info.success == Some(true));
    // The reward counts the heading in success_radius per heading_tolerance.
    let scale = 0.25 / DEFAULT_HEADING_TOLERANCE;
    assert!((s.reward - 0.5 * scale).abs() < 1e-9, "{}", s.reward);
}

#[test]
fn headings_out_of_range_and_turning_drive_configs_are_errors() {
    let mut env = room_nav();
    for yaw in [4.0, -3.2, f64::NAN] {
        let opts = ResetOptions {
            pose: Some(Pose::new(0.0, 0.0, yaw)),
            ..Default::default()
        };
        assert!(
            matches!(env.reset(Some(0), opts), Err(EnvError::Pose(_))),
            "{yaw}"
        );
    }
    let b = EnvBuilder::new(World::builtin("busy_room").unwrap()).action_mode(ActionMode::Drive);
    assert!(matches!(
        b.clone().turn(true).build(),
        Err(EnvError::Config(_))
    ));
    assert!(matches!(
        b.heading_tolerance(4.0).build(),
        Err(EnvError::Config(_))
    ));
}
