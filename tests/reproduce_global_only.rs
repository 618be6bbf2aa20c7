//! `aifnav reproduce --only global[-localization] --models DIR` on a tiny
//! bank with only the squares decoder and no classifier (as a long-trained
//! single-world bank): the section runs, its calibration is fitted for this
//! decoder (not borrowed) and reused on a second run, and a world without a
//! decoder is refused with a message naming what the bank has. Numbers are
//! meaningless at this size.

use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav::env::World;
use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::global_only::{GlobalOnlyConfig, run};
use aifnav::train::profile::{Profile, ProfileSpecs};

#[test]
fn global_section_alone_on_a_single_world_bank() {
    let root = std::env::temp_dir().join(format!("aifnav-global-only-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let models = root.join("models");
    let mut spec = Profile::Tiny.spec();
    spec.decoder_epochs = 2;
    train_bank(&TrainRequest {
        spec,
        seed: 3,
        ..TrainRequest::new(
            vec![World::builtin("squares").unwrap()],
            Profile::Tiny,
            &models,
        )
    })
    .unwrap();
    let cfg = GlobalOnlyConfig {
        profile: Profile::Tiny,
        sizes: ExperimentSizes::TINY,
        models: models.clone(),
        out: root.join("full"),
        seed: 1,
        experiment_worlds: vec!["squares".into()],
        hypotheses: Some(vec![4, 8]),
        cost_hypotheses: None,
        localization_only: false,
        jacobian: aifnav_nn::jacobian_pass::JacobianPrecision::Auto,
        global_runs: None,
    };
    let r = run(&cfg).unwrap();
    assert_eq!(r.localizations.len(), 1);
    assert_eq!(r.navigations.len(), 1);
    assert_eq!(r.global.localizations.len(), 2);
    assert_eq!(r.global.navigations.len(), 1);
    assert!(!r.global.calibrations[0].reused, "fitted for this decoder");
    for l in &r.global.localizations {
        assert_eq!(l.floor.len(), ExperimentSizes::TINY.localization_runs);
    }
    for f in [
        "report.md",
        "global_localization_squares_k4.csv",
        "global_localization_squares_k8_floor.csv",
        "global_navigation_squares.csv",
        "localization_squares_camera_lim8.csv",
    ] {
        assert!(cfg.out.join(f).exists(), "missing {f}");
    }
    assert!(models.join("calibration-squares.json").exists());
    let md = std::fs::read_to_string(cfg.out.join("report.md")).unwrap();
    for s in [
        "## 6. Beyond the thesis: global mode",
        "Inference or decoder",
        "global K = 8",
    ] {
        assert!(md.contains(s), "report lacks {s}");
    }

    // Localization only: no comparison, no navigation; the calibration of
    // the same decoder is reused.
    let cheap = GlobalOnlyConfig {
        out: root.join("loc"),
        localization_only: true,
        hypotheses: None,
        cost_hypotheses: Some(vec![2, 16]),
        ..cfg.clone()
    };
    let r2 = run(&cheap).unwrap();
    assert!(r2.localizations.is_empty() && r2.navigations.is_empty());
    assert!(r2.global.navigations.is_empty());
    assert!(r2.global.calibrations[0].reused);
    let ks: Vec<usize> = r2.global.costs[0].1.iter().map(|c| c.hypotheses).collect();
    assert_eq!(ks, [2, 16]);
    assert_eq!(
        r2.global.calibrations[0].calibration,
        r.global.calibrations[0].calibration
    );
    // The out-of-sample check runs on reused calibrations too, on as many
    // frames as the fit, and gives the same share for the same decoder.
    let (c1, c2) = (&r.global.calibrations[0], &r2.global.calibrations[0]);
    assert_eq!(c1.validation_frames, c1.calibration.samples);
    assert!((0.0..=1.0).contains(&c1.validation_coverage));
    assert_eq!(c1.validation_coverage, c2.validation_coverage);
    let md2 = std::fs::read_to_string(cheap.out.join("report.md")).unwrap();
    assert!(md2.contains(&format!(
        "{:.1}% of {}",
        100.0 * c1.validation_coverage,
        c1.validation_frames
    )));
    // No navigation experiment, no navigation figure in the report.
    assert!(!md2.contains("global_navigation_squares_error.png"));
    assert!(md.contains("global_navigation_squares_error.png"));

    let missing = GlobalOnlyConfig {
        experiment_worlds: vec!["circles".into()],
        ..cheap
    };
    let e = format!("{:#}", run(&missing).unwrap_err());
    assert!(
        e.contains("no decoder for `circles`") && e.contains("it has: squares"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
