//! `aifnav reproduce --only context` on a tiny bank of squares and circles
//! with a classifier: the calibrations are fitted (then reused), every rule
//! runs on the same sequences, each unknown world is visited, the fig. 14
//! replica runs under both rules, and the report and files hold them; a
//! second run measures the same numbers. Numbers are meaningless at this
//! size; the measured ones are in docs/results/.

use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav::env::World;
use aifnav::reproduce::context_evidence::{ContextEvidenceConfig, RuleVariant, run, write};
use aifnav::train::profile::{Profile, ProfileSpecs};

#[test]
fn the_context_section_runs_every_rule_on_the_same_sequences() {
    let root = std::env::temp_dir().join(format!("aifnav-context-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let models = root.join("models");
    let mut spec = Profile::Tiny.spec();
    spec.decoder_epochs = 2;
    train_bank(&TrainRequest {
        spec,
        seed: 4,
        classifier: true,
        ..TrainRequest::new(
            vec![
                World::builtin("squares").unwrap(),
                World::builtin("circles").unwrap(),
            ],
            Profile::Tiny,
            &models,
        )
    })
    .unwrap();
    let cfg = ContextEvidenceConfig {
        models: models.clone(),
        seed: 5,
        calibration_frames: 6,
        sequences: 3,
        steps: 6,
        unknown_worlds: vec!["sparse_room".into(), "stripes".into()],
        unknown_visits: 2,
        lim: 8.0,
        fig14_steps: (6, 2),
    };
    let r = run(&cfg).unwrap();
    assert_eq!(r.worlds, ["squares", "circles"]);
    let rules: Vec<RuleVariant> = r.switching.iter().map(|s| s.rule).collect();
    assert_eq!(rules, RuleVariant::ALL);
    for s in &r.switching {
        assert_eq!(s.steps, 18);
        // Every rule saw the same schedules.
        assert_eq!(s.switches, r.switching[0].switches);
        assert_eq!(s.lags.len() + s.missed, s.switches);
        assert!(s.correct_steps <= s.steps);
    }
    assert_eq!(r.unknown.len(), 4, "two worlds, two rules");
    for u in &r.unknown {
        assert_eq!(u.visits, 2);
        assert_eq!(u.late_frames, 2 * 4);
        assert_eq!(u.known_steps, 2 * 14);
        assert_eq!(u.recovery.len(), 2);
    }
    assert!(r.classifier.temperature > 0.0 && r.classifier.samples == 12);
    assert_eq!(r.reliability[0].iter().map(|b| b.count).sum::<usize>(), 12);
    let [vote, filter] = &r.fig14;
    assert!(vote.posterior.is_empty() && filter.posterior.len() == 6);
    assert!(
        r.calibrations
            .iter()
            .all(|c| c.calibration.fit_mse.is_some())
    );
    write(&root, &r).unwrap();
    for f in [
        "report.md",
        "context.json",
        "context_switching.csv",
        "context_lags.csv",
        "context_unknown.csv",
        "context_switch_vote.png",
        "context_switch_posterior.png",
        "classifier_reliability.png",
    ] {
        assert!(root.join(f).exists(), "missing {f}");
    }
    let md = std::fs::read_to_string(root.join("report.md")).unwrap();
    for s in [
        "## Switching benchmark",
        "## Unknown worlds",
        "`sparse_room`",
        "## Fig. 14 replica",
    ] {
        assert!(md.contains(s), "report lacks {s}");
    }
    // Reused calibrations, the same numbers.
    let again = run(&cfg).unwrap();
    assert!(again.calibrations.iter().all(|c| c.reused));
    assert_eq!(again.classifier, r.classifier);
    for (a, b) in r.switching.iter().zip(&again.switching) {
        assert_eq!(
            (&a.lags, a.spurious, a.correct_steps),
            (&b.lags, b.spurious, b.correct_steps)
        );
    }
    // A bank world given as unknown is refused.
    let bad = ContextEvidenceConfig {
        unknown_worlds: vec!["circles".into()],
        ..cfg
    };
    let e = run(&bad).unwrap_err();
    assert!(e.to_string().contains("is one of the bank's worlds"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}
