//! End-to-end: the whole reproduction on the tiny profile (numbers are
//! meaningless at this size; the test checks that every artefact is
//! produced, consistent, and that cached models are reused).

use aifnav::agent::profile::Profile;
use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::pipeline::{ReproduceConfig, run};

#[test]
fn tiny_reproduction_writes_every_artefact_and_reuses_models() {
    let out = std::env::temp_dir().join(format!("aifnav-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let cfg = ReproduceConfig {
        profile: Profile::Tiny,
        sizes: ExperimentSizes::TINY,
        out: out.clone(),
        seed: 5,
        experiment_worlds: vec!["squares".into()],
        cache: None,
        progress: false,
        decoder_epochs: Some(2),
    };
    let first = run(&cfg).unwrap();
    assert!(!first.reused_models);
    assert_eq!(first.trained.len(), 3);
    assert_eq!(first.localizations.len(), 4);
    assert_eq!(first.navigations.len(), 2);
    for l in &first.localizations {
        assert_eq!(l.errors.len(), ExperimentSizes::TINY.localization_runs);
        assert!(
            l.errors
                .iter()
                .all(|e| e.len() == ExperimentSizes::TINY.localization_steps + 1)
        );
    }
    assert_eq!(
        first.switch.labels.len(),
        ExperimentSizes::TINY.switch_steps.0
    );
    assert_eq!(
        first.classification.frames,
        2 * ExperimentSizes::TINY.classification_frames
    );
    for f in [
        "report.md",
        "fig5_predictions.png",
        "localization_squares_camera_error.png",
        "localization_squares_synthetic_lim8.csv",
        "localization_squares_camera_lim4_scatter.png",
        "localization_squares_camera_lim8_x.png",
        "navigation_squares_error.png",
        "navigation_squares_lim8_y.png",
        "navigation_squares_lim4.csv",
        "context_switch.png",
        "context_switch.csv",
        "models/bank.json",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## 2. Localization",
        "## 3. Navigation",
        "## 4. Classification",
        "## 5. Context switch",
    ] {
        assert!(report.contains(section), "report lacks {section}");
    }
    let csv = std::fs::read_to_string(out.join("navigation_squares_lim4.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + ExperimentSizes::TINY.navigation_runs * (ExperimentSizes::TINY.navigation_steps + 1)
    );

    // A second run with the same settings reuses the models and, being
    // seeded, measures the same numbers.
    let second = run(&cfg).unwrap();
    assert!(second.reused_models);
    assert_eq!(
        second.localizations[0].errors,
        first.localizations[0].errors
    );
    assert_eq!(second.navigations[1].errors, first.navigations[1].errors);
    std::fs::remove_dir_all(&out).unwrap();
}
