//! `aifnav reproduce --only rooms` at the tiny profile: the rooms' own
//! 3-DoF bank is trained (then reused), every room's experiments run with
//! poses and headings, and the CSVs and the report hold them. Numbers are
//! meaningless at this size.

use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::rooms::{RoomsConfig, run};
use aifnav::reproduce::section_training::SectionTraining;
use aifnav::train::profile::Profile;

#[test]
fn the_rooms_section_trains_its_bank_and_runs_every_room() {
    let root = std::env::temp_dir().join(format!("aifnav-rooms-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cfg = RoomsConfig {
        training: SectionTraining {
            profile: Profile::Tiny,
            out: root.clone(),
            seed: 2,
            cache: None,
            progress: false,
            decoder_epochs: Some(2),
        },
        sizes: ExperimentSizes::TINY,
        jacobian: aifnav_nn::jacobian_pass::JacobianPrecision::Auto,
        hypotheses: None,
        runs: None,
        models: None,
    };
    let r = run(&cfg).unwrap();
    assert_eq!(r.trained.len(), 3, "two 3-DoF decoders and the classifier");
    let names: Vec<&str> = r.rooms.iter().map(|x| x.world.as_str()).collect();
    assert_eq!(names, ["busy_room", "sparse_room"]);
    let pi = std::f64::consts::PI;
    for room in &r.rooms {
        assert_eq!(
            room.localization.len(),
            ExperimentSizes::TINY.localization_runs
        );
        assert_eq!(room.navigation.len(), ExperimentSizes::TINY.navigation_runs);
        for run in &room.localization {
            assert_eq!(run.position_error_m.len(), r.spec.localization_steps);
            assert_eq!(run.heading_error_rad.len(), r.spec.localization_steps);
            assert!((-pi..pi).contains(&run.truth[2]) && (-pi..pi).contains(&run.belief[2]));
            assert!(run.heading_error_rad.iter().all(|h| (0.0..=pi).contains(h)));
        }
        for nav in &room.navigation {
            assert!(nav.steps >= 1 && nav.steps <= r.spec.navigation_steps);
            assert!(nav.distance_m.is_finite() && (0.0..=pi).contains(&nav.heading_error_rad));
        }
        assert!((0.0..=1.0).contains(&room.coverage_95) && room.inflation > 0.0);
        assert!(room.one_core.is_some());
        for f in [
            format!("rooms_localization_{}.csv", room.world),
            format!("rooms_navigation_{}.csv", room.world),
        ] {
            assert!(root.join(&f).exists(), "missing {f}");
        }
    }
    let md = std::fs::read_to_string(root.join("report.md")).unwrap();
    for s in [
        "## Targets",
        "busy_room",
        "sparse_room",
        "navigation by driving",
    ] {
        assert!(md.contains(s), "report lacks {s}");
    }
    // A second run reuses the bank (its metadata matches) and measures the
    // same numbers (seeded).
    let again = run(&cfg).unwrap();
    assert!(again.trained.is_empty());
    for (a, b) in r.rooms.iter().zip(&again.rooms) {
        let (sa, sb) = (a.summary(), b.summary());
        assert_eq!(
            sa.median_position_m.to_bits(),
            sb.median_position_m.to_bits()
        );
        assert_eq!(a.coverage_95.to_bits(), b.coverage_95.to_bits());
    }
    // The same bank given as `models` (another output directory): nothing
    // trained, the same numbers.
    let mut given = cfg.clone();
    given.training.out = root.join("given");
    given.models = Some(root.join("models"));
    let g = run(&given).unwrap();
    assert!(g.trained.is_empty());
    assert_eq!(g.models_dir, root.join("models").display().to_string());
    for (a, b) in r.rooms.iter().zip(&g.rooms) {
        assert_eq!(
            a.summary().median_position_m.to_bits(),
            b.summary().median_position_m.to_bits()
        );
    }
    // A given bank without both rooms is refused, naming what it holds.
    let one = root.join("one");
    std::fs::create_dir_all(&one).unwrap();
    for e in std::fs::read_dir(root.join("models")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), one.join(e.file_name())).unwrap();
    }
    std::fs::write(
        one.join("bank.json"),
        r#"{"format": "aifnav-model-bank-1", "decoders": ["decoder-busy_room"], "classifier": null}"#,
    )
    .unwrap();
    given.models = Some(one);
    let err = format!("{:#}", run(&given).unwrap_err());
    assert!(
        err.contains("holds the decoders of [\"busy_room\"]")
            && err.contains("[\"busy_room\", \"sparse_room\"]"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
