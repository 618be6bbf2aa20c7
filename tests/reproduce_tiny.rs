//! End-to-end: the whole reproduction on the tiny profile (numbers are
//! meaningless at this size; the test checks that every artefact is
//! produced, consistent, and that cached models are reused).

use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::pipeline::{ReproduceConfig, run};
use aifnav::train::profile::Profile;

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
        jacobian: aifnav_nn::jacobian_pass::JacobianPrecision::Auto,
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
        "models/calibration-squares.json",
        "global_localization_squares_k8.csv",
        "global_localization_squares_error.png",
        "global_localization_squares_ellipses.png",
        "global_navigation_squares.csv",
        "global_navigation_squares_error.png",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## 2. Localization",
        "## 3. Navigation",
        "## 4. Classification",
        "## 5. Context switch",
        "## 6. Beyond the thesis: global mode",
    ] {
        assert!(report.contains(section), "report lacks {section}");
    }
    let csv = std::fs::read_to_string(out.join("navigation_squares_lim4.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + ExperimentSizes::TINY.navigation_runs * (ExperimentSizes::TINY.navigation_steps + 1)
    );

    // The global mode: calibration, one localization experiment per K (8
    // in tiny) with a covariance every step, one navigation experiment.
    let g = first.global.as_ref().expect("the global mode ran");
    assert_eq!(g.calibrations.len(), 1);
    assert!(!g.calibrations[0].reused);
    assert!(g.calibrations[0].calibration.inflation > 0.0);
    assert_eq!(
        g.calibrations[0].calibration.samples,
        g.spec.calibration_frames
    );
    assert_eq!(g.localizations.len(), g.spec.hypotheses.len());
    let gl = &g.localizations[0];
    assert_eq!(gl.hypotheses, 8);
    assert_eq!(gl.errors.len(), ExperimentSizes::TINY.localization_runs);
    assert!(
        gl.errors
            .iter()
            .all(|e| e.len() == g.spec.localization_steps)
    );
    assert!(gl.covariances.iter().flatten().any(Option::is_some));
    assert!(gl.one_core.is_some_and(|c| c.ms_per_hypothesis_step > 0.0));
    let s = gl.summary();
    assert!((0.0..=1.0).contains(&s.coverage) && s.median.is_finite());
    assert_eq!(g.navigations.len(), 1);
    assert_eq!(
        g.navigations[0].errors.len(),
        ExperimentSizes::TINY.navigation_runs
    );
    let csv = std::fs::read_to_string(out.join("global_localization_squares_k8.csv")).unwrap();
    assert!(csv.starts_with("run,step,truth_x,truth_y,belief_x,belief_y,error_m,cov_xx"));
    assert_eq!(
        csv.lines().count(),
        1 + ExperimentSizes::TINY.localization_runs * g.spec.localization_steps
    );
    assert!(report.contains("ms per hypothesis-step, one core"));

    // A second run with the same settings reuses the models and, being
    // seeded, measures the same numbers.
    let second = run(&cfg).unwrap();
    assert!(second.reused_models);
    assert_eq!(
        second.localizations[0].errors,
        first.localizations[0].errors
    );
    assert_eq!(second.navigations[1].errors, first.navigations[1].errors);
    let g2 = second.global.as_ref().unwrap();
    assert!(g2.calibrations[0].reused, "the calibration file is reused");
    // (JSON may round the last bit of an f64.)
    let (c1, c2) = (
        &g.calibrations[0].calibration,
        &g2.calibrations[0].calibration,
    );
    assert!((c1.inflation - c2.inflation).abs() <= 1e-12 * c1.inflation);
    assert_eq!(c1.samples, c2.samples);
    assert_eq!(g2.localizations[0].errors, gl.errors);
    assert_eq!(g2.navigations[0].errors, g.navigations[0].errors);
    std::fs::remove_dir_all(&out).unwrap();
}
