//! `aifnav reproduce --only active` at the tiny profile: the aliased
//! world's bank is trained (then reused), every strategy's localization
//! runs, navigation under both policies and the decision cost are measured,
//! and the CSVs and the report hold them. Numbers are meaningless at this
//! size.

use aifnav::agent::hypothesis_weights::HypothesisFilter;
use aifnav::env::World;
use aifnav::reproduce::active_localization::{ActiveConfig, ActiveSpec, Strategy, figure_run, run};
use aifnav::reproduce::section_training::SectionTraining;
use aifnav::train::profile::Profile;

#[test]
fn the_active_section_trains_its_bank_and_runs_every_strategy() {
    let root = std::env::temp_dir().join(format!("aifnav-active-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cfg = ActiveConfig {
        training: SectionTraining {
            profile: Profile::Tiny,
            out: root.clone(),
            seed: 3,
            cache: None,
            progress: false,
            decoder_epochs: Some(2),
        },
        world: World::builtin("aliased_wall").unwrap(),
        models: None,
        runs: None,
        horizon: 2,
        reach: None,
        lm_steps_per_frame: Some(2),
        hypothesis_filter: Some(Some(HypothesisFilter::default())),
    };
    let r = run(&cfg).unwrap();
    assert_eq!(r.trained.len(), 1, "one decoder, no classifier");
    assert_eq!(r.spec.lm_steps_per_frame, 2);
    let res = &r.result;
    assert_eq!(res.world, "aliased_wall");
    assert_eq!(
        res.localization.len(),
        Strategy::ALL.len() * r.spec.localization_runs
    );
    for s in Strategy::ALL {
        let runs: Vec<_> = res
            .localization
            .iter()
            .filter(|l| l.strategy == s)
            .collect();
        assert_eq!(runs.len(), r.spec.localization_runs);
        for l in runs {
            // Every strategy starts from the same pose of its run index.
            let same = res
                .localization
                .iter()
                .find(|o| o.run == l.run && o.strategy == Strategy::Still)
                .unwrap();
            assert_eq!(l.start, same.start);
            assert!((0.0..=1.0 + 1e-9).contains(&l.first_weight), "{l:?}");
            assert!(l.first_entropy >= 0.0);
            assert!(
                l.steps_to_resolve
                    .is_none_or(|s| s <= r.spec.localization_steps)
            );
        }
    }
    // The bound on the frames to resolve: one per start, at least the
    // first frame.
    assert_eq!(res.reach_frames.len(), r.spec.localization_runs);
    assert!(res.reach_frames.iter().all(|f| f.is_none_or(|f| f >= 1)));
    assert!((0.0..=1.0).contains(&res.unique_share) && res.unique_share > 0.0);
    assert_eq!(res.navigation.len(), 2 * r.spec.navigation_runs);
    for n in &res.navigation {
        assert!(n.start[1] >= r.spec.start_min_y && n.goal[1] <= r.spec.goal_max_y);
        assert!(n.steps >= 1 && n.steps <= r.spec.navigation_steps && n.distance_m.is_finite());
    }
    let cost = res.cost.as_ref().expect("the decision cost");
    assert!(cost.efe_step_ms > 0.0 && cost.anchor_step_ms > 0.0 && cost.modes >= 1.0);
    for f in [
        "localization.csv",
        "navigation.csv",
        "summary.json",
        "report.md",
        "one_run.png",
    ] {
        assert!(root.join(f).exists(), "missing {f}");
    }
    // The figure shows an expected-free-energy run the experiments measured.
    let fig = r.figure.as_ref().expect("the figure of one run");
    assert_eq!(fig.run, figure_run(&res.localization));
    assert!(fig.run < r.spec.localization_runs);
    let md = std::fs::read_to_string(root.join("report.md")).unwrap();
    for s in [
        "## Targets",
        "| efe |",
        "| random |",
        "| sweep |",
        "| still |",
        "| bound: the first frame that can name the pose |",
        "![one run](one_run.png)",
    ] {
        assert!(md.contains(s), "report lacks {s}");
    }
    // A second run reuses the bank and measures the same runs (seeded).
    let again = run(&cfg).unwrap();
    assert!(again.trained.is_empty());
    for (a, b) in res.localization.iter().zip(&again.result.localization) {
        assert_eq!(a.steps_to_resolve, b.steps_to_resolve);
        assert_eq!(a.first_weight.to_bits(), b.first_weight.to_bits());
        assert_eq!(a.final_error_m.to_bits(), b.final_error_m.to_bits());
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The section's bands follow the world's area: `aliased_wall` keeps the
/// bands it was first measured with, `marked_wall` (4 m deep) gets its own.
#[test]
fn the_bands_are_fractions_of_the_area_depth() {
    let a = ActiveSpec::new(Profile::Quick, &World::builtin("aliased_wall").unwrap());
    assert_eq!(
        (a.start_min_y, a.goal_max_y, a.cost_pose),
        (2.0, -6.0, [0.7, 4.0])
    );
    let m = ActiveSpec::new(Profile::Quick, &World::builtin("marked_wall").unwrap());
    assert_eq!(
        (m.start_min_y, m.goal_max_y, m.cost_pose),
        (0.5, -1.5, [0.7, 1.0])
    );
}

#[test]
fn a_world_with_a_heading_is_refused_before_training() {
    let root = std::env::temp_dir().join(format!("aifnav-active-room-{}", std::process::id()));
    let cfg = ActiveConfig {
        training: SectionTraining {
            profile: Profile::Tiny,
            out: root.clone(),
            seed: 0,
            cache: None,
            progress: false,
            decoder_epochs: Some(1),
        },
        world: World::builtin("sparse_room").unwrap(),
        models: None,
        runs: None,
        horizon: 1,
        reach: Some(12),
        lm_steps_per_frame: None,
        hypothesis_filter: None,
    };
    let err = format!("{:#}", run(&cfg).unwrap_err());
    assert!(err.contains("sparse_room samples the heading"), "{err}");
    assert!(!root.join("models").exists(), "nothing trained");
    let _ = std::fs::remove_dir_all(&root);
}
