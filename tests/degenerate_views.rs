//! A world whose views are degenerate (nothing of it visible from most
//! poses) is refused before any training, naming the cause; the built-in
//! worlds have no such views.

use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav_env::world::BUILTIN_WORLDS;
use aifnav_env::{RenderQuality, World};
use aifnav_train::dataset::{EnvSource, sample};
use aifnav_train::profile::Profile;
use aifnav_train::view_check::MAX_EMPTY_VIEW_SHARE;

#[test]
fn a_world_seen_from_nowhere_is_refused_before_training() {
    let mut spec = World::builtin("squares").unwrap().spec().clone();
    // The wall moved behind the robot: the camera faces +y (the world's
    // start_yaw), so every pose sees floor and sky only.
    for o in &mut spec.objects {
        o.center[1] = -o.center[1];
    }
    spec.name = "behind".into();
    let world = World::from_spec(spec, "test: the squares wall behind the robot").unwrap();
    let out = std::env::temp_dir().join(format!("aifnav-degenerate-{}", std::process::id()));
    let req = TrainRequest::new(vec![world], Profile::Tiny, &out);
    let err = format!("{:#}", train_bank(&req).unwrap_err());
    assert!(
        err.contains("world `behind`")
            && err.contains("show nothing of the world")
            && err.contains("(100%)"),
        "{err}"
    );
    assert!(err.contains("put objects in view of the area"), "{err}");
    // Refused before anything was trained or saved.
    assert!(!out.join("bank.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// The built-in worlds and the example world files, low-contrast `pastel`
/// included.
#[test]
fn the_builtin_and_example_worlds_have_no_empty_views() {
    let examples = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/worlds"))
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .filter(|p| p.ends_with(".toml"));
    let names: Vec<String> = BUILTIN_WORLDS
        .iter()
        .map(|s| s.to_string())
        .chain(examples)
        .collect();
    assert!(names.len() > BUILTIN_WORLDS.len());
    for name in &names {
        let src = EnvSource::new(
            World::builtin_or_file(name).unwrap(),
            None,
            RenderQuality::Default,
        )
        .unwrap();
        let ds = sample(&src, 120, 3, None).unwrap();
        let views = src.empty_view_share(&ds, 120).unwrap();
        assert_eq!(views.checked, 120, "{name}");
        assert!(
            views.share() < MAX_EMPTY_VIEW_SHARE / 10.0,
            "{name}: {views:?}"
        );
    }
}
