//! Property tests of the env: whatever the actions, the robot stays in the
//! area and out of geometry, and observations keep their shape.

use aifnav::env::{Action, ActionMode, EnvBuilder, ObjectSpec, ResetOptions, Shape, Task, World};
use proptest::prelude::*;

/// The squares world plus a few pillars inside the area, so that moves hit
/// geometry.
fn cluttered() -> World {
    let mut spec = World::builtin("squares").unwrap().spec().clone();
    for (i, (x, y)) in [(0.0, 2.0), (-3.0, -1.0), (4.0, 4.0), (2.0, -5.0)]
        .iter()
        .enumerate()
    {
        spec.objects.push(ObjectSpec {
            name: format!("pillar {i}"),
            shape: if i % 2 == 0 {
                Shape::Box {
                    size: [1.0, 1.5, 1.0],
                }
            } else {
                Shape::Cylinder {
                    radius: 0.6,
                    length: 1.0,
                }
            },
            center: [*x, *y, 0.5],
            rpy: [0.0, 0.0, 0.3 * i as f64],
            rgb: [40 * i as u8, 90, 200],
        });
    }
    World::from_spec(spec, "cluttered").unwrap()
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        (-3.0..3.0f64, -3.0..3.0f64, -4.0..4.0f64).prop_map(|(dx, dy, dyaw)| Action::Delta {
            dx,
            dy,
            dyaw
        }),
        (-20.0..20.0f64, -20.0..20.0f64).prop_map(|(x, y)| Action::Goto { x, y, yaw: None }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn robot_stays_in_area_and_out_of_geometry(
        seed in 0u64..1000,
        actions in prop::collection::vec(action(), 1..40),
    ) {
        let world = cluttered();
        let mut env = EnvBuilder::new(world.clone())
            .task(Task::Localization)
            .max_step(1.5)
            .max_turn(1.0)
            .max_episode_steps(1000)
            .build()
            .unwrap();
        env.reset(Some(seed), ResetOptions::default()).unwrap();
        for a in actions {
            let s = env.step(a).unwrap();
            let p = s.info.pose;
            prop_assert!(world.area().contains(p.x, p.y), "left the area: {p:?}");
            prop_assert!(env.scene().check_pose(p).is_ok(), "inside geometry: {p:?}");
            prop_assert_eq!(s.obs.image.shape(), [80, 80, 3]);
            prop_assert_eq!(s.obs.image.as_bytes().len(), 80 * 80 * 3);
        }
    }

    #[test]
    fn normalized_actions_in_range_always_step(
        seed in 0u64..1000,
        raw in prop::collection::vec((-1.0..=1.0f64, -1.0..=1.0f64), 1..30),
        pose_mode in any::<bool>(),
    ) {
        let mode = if pose_mode { ActionMode::Absolute } else { ActionMode::Delta };
        let mut env = EnvBuilder::new(cluttered())
            .task(Task::Navigation)
            .action_mode(mode)
            .max_episode_steps(1000)
            .build()
            .unwrap();
        let (obs, _) = env.reset(Some(seed), ResetOptions::default()).unwrap();
        prop_assert_eq!(obs.goal.as_ref().map(|g| g.shape()), Some([80, 80, 3]));
        for (x, y) in raw {
            let s = env.step(env.action_from_normalized(&[x, y]).unwrap()).unwrap();
            prop_assert!(env.scene().check_pose(s.info.pose).is_ok());
            prop_assert!(s.reward.is_finite());
            if s.terminated {
                break;
            }
        }
    }
}
