//! The bank's own check after training (`aifnav train` ends with it): a
//! calibration, a short global localization and the bias floor per trained
//! 2-DoF decoder, written as `check-<world>.json`; the same bank gives the
//! same numbers on a second check, which reuses the calibration file.

use aifnav::bank_check::{BankCheckSpec, WorldCheck, check_bank, check_path};
use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav::env::World;
use aifnav::train::profile::{Profile, ProfileSpecs};

fn tiny_bank(out: &std::path::Path) -> aifnav::nn::model_bank::ModelBank {
    let mut spec = Profile::Tiny.spec();
    spec.decoder_epochs = 1;
    let req = TrainRequest {
        spec,
        seed: 3,
        ..TrainRequest::new(vec![World::builtin("squares").unwrap()], Profile::Tiny, out)
    };
    train_bank(&req).unwrap().0
}

fn small_spec() -> BankCheckSpec {
    BankCheckSpec {
        runs: 3,
        hypotheses: 4,
        steps: 2,
        calibration_frames: 6,
        seed: 3,
    }
}

#[test]
fn the_check_writes_what_it_measured_and_repeats_it() {
    let dir = std::env::temp_dir().join(format!("aifnav-bank-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let bank = tiny_bank(&dir);
    let squares = World::builtin("squares").unwrap();
    let spec = small_spec();
    let first = check_bank(&dir, &bank, &[(squares.clone(), 0)], &spec).unwrap();
    assert_eq!(first.len(), 1);
    let c = &first[0];
    assert_eq!(c.world, "squares");
    assert!(!c.calibration_reused);
    assert_eq!((c.global.n, c.floor.n), (3, 3));
    for share in [
        c.global.within_0_10,
        c.global.within_0_25,
        c.global.coverage,
    ] {
        assert!((0.0..=1.0).contains(&share), "{c:?}");
    }
    assert!(c.global.within_0_10 <= c.global.within_0_25);
    assert!(c.global.median.is_finite() && c.floor.floor_median_m.is_finite());
    assert!(c.inflation > 0.0 && c.validation_mse > 0.0);
    assert!(dir.join("calibration-squares.json").is_file());
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(check_path(&dir, "squares")).unwrap())
            .unwrap();
    assert_eq!(written["global"]["n"], 3);
    assert_eq!(written["spec"]["hypotheses"], 4);

    // A second check of the same bank: the calibration is reused and every
    // number repeats.
    let second = check_bank(&dir, &bank, &[(squares, 0)], &spec).unwrap();
    let same = |c: &WorldCheck| {
        (
            c.global.within_0_10,
            c.global.median,
            c.floor.floor_median_m,
            c.inflation,
        )
    };
    assert!(second[0].calibration_reused);
    assert_eq!(same(&second[0]), same(c));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn empty_sizes_and_missing_decoders_are_refused() {
    let dir = std::env::temp_dir().join(format!("aifnav-bank-check-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let bank = tiny_bank(&dir);
    let squares = World::builtin("squares").unwrap();
    let none = BankCheckSpec {
        runs: 0,
        ..small_spec()
    };
    let e = check_bank(&dir, &bank, &[(squares.clone(), 0)], &none).unwrap_err();
    assert!(
        e.to_string().contains("needs runs, K and steps >= 1"),
        "{e}"
    );
    let e = check_bank(&dir, &bank, &[(squares, 1)], &small_spec()).unwrap_err();
    assert!(e.to_string().contains("no decoder of class 1"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `aifnav train --world <world> --profile tiny --check-runs 2` into a
/// fresh scratch folder `aifnav-<tag>-<pid>`: its output and the folder.
fn train_tiny_with_check(world: &str, tag: &str) -> (std::process::Output, std::path::PathBuf) {
    let out = std::env::temp_dir().join(format!("aifnav-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["train", "--world", world, "--profile", "tiny"])
        .args(["--no-cache", "--quiet", "--check-runs", "2", "--out"])
        .arg(&out)
        .output()
        .expect("the aifnav binary runs");
    (run, out)
}

/// `aifnav train` of one world whose file says class 2 into a new bank: the
/// bank's own check runs on the slot the decoder went into (0).
#[test]
fn the_cli_checks_a_world_trained_alone_at_its_bank_slot() {
    let (status, out) = train_tiny_with_check("stripes", "check-cli");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    assert!(out.join("check-stripes.json").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

/// A world with a heading is trained but not checked, and the CLI says so
/// (the check's global mode is the position-only one).
#[test]
fn the_cli_says_a_world_with_a_heading_is_not_checked() {
    let (run, out) = train_tiny_with_check("sparse_room", "check-heading");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "world `sparse_room` has a heading; the bank check covers position-only worlds"
        ),
        "{stderr}"
    );
    assert!(out.join("bank.json").is_file());
    assert!(!out.join("check-sparse_room.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}
