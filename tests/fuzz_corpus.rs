//! Replays every file of the committed fuzz corpus (`fuzz/corpus/<target>/`)
//! through the same entry points the cargo-fuzz targets call
//! (`aifnav::fuzz_entry`): each must end in `Ok` or a clean error, never a
//! panic or a violated invariant. This is how CI exercises the fuzz targets
//! on the stable toolchain.

use std::path::{Path, PathBuf};

use aifnav::fuzz_entry::{
    CheckpointOutcome, FuzzInputError, checkpoint_bundle, scratch_dir, world_bytes,
};

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} is empty", dir.display());
    files
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn world_corpus_is_accepted_or_cleanly_refused() {
    let mut accepted = Vec::new();
    for path in corpus("world") {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        match world_bytes(&read(&path)) {
            Ok(out) => {
                assert_eq!(out.frame_shape[2], 3, "{name}");
                // The built-in worlds' frames show a grey ground at least.
                let builtin = !name.chars().all(|c| c.is_ascii_hexdigit());
                assert!(!builtin || out.frame_sum > 0, "{name}: a blank first frame");
                accepted.push(name);
            }
            Err(FuzzInputError::Invariant(m)) => panic!("{name}: {m}"),
            Err(e) => assert!(!e.to_string().is_empty(), "{name}: an empty message"),
        }
    }
    // The built-in worlds, TOML and JSON, are seeds and must load and render.
    for w in ["squares", "circles", "two_walls"] {
        for ext in ["toml", "json"] {
            let f = format!("{w}.{ext}");
            assert!(accepted.contains(&f), "{f} not accepted: {accepted:?}");
        }
    }
}

#[test]
fn checkpoint_corpus_is_accepted_or_cleanly_refused() {
    let scratch = scratch_dir().expect("scratch dir");
    let mut classifiers = 0;
    for path in corpus("checkpoint") {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        match checkpoint_bundle(&read(&path), &scratch) {
            Ok(CheckpointOutcome::Classifier(n)) => {
                assert!(n >= 1, "{name}");
                classifiers += 1;
            }
            Ok(CheckpointOutcome::Decoder) => {}
            Err(FuzzInputError::Invariant(m)) => panic!("{name}: {m}"),
            Err(e) => assert!(!e.to_string().is_empty(), "{name}: an empty message"),
        }
    }
    assert!(classifiers >= 1, "the quick classifier seed must load");
    std::fs::remove_dir_all(&scratch).expect("remove scratch dir");
}

#[test]
fn broken_inputs_are_clean_errors() {
    // Not UTF-8, empty, and a truncated built-in world.
    assert!(matches!(
        world_bytes(&[0xff, 0xfe, 0x00]),
        Err(FuzzInputError::NotUtf8 { valid_up_to: 0 })
    ));
    assert!(matches!(world_bytes(b""), Err(FuzzInputError::World(_))));
    let squares = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("env/worlds/squares.toml"));
    assert!(matches!(
        world_bytes(&squares[..squares.len() / 2]),
        Err(FuzzInputError::World(_))
    ));
    let scratch = scratch_dir().expect("scratch dir");
    assert!(matches!(
        checkpoint_bundle(b"", &scratch),
        Err(FuzzInputError::Bundle(_))
    ));
    assert!(matches!(
        checkpoint_bundle(b"c{}", &scratch),
        Err(FuzzInputError::Bundle(_))
    ));
    assert!(matches!(
        checkpoint_bundle(b"c{}\0", &scratch),
        Err(FuzzInputError::Agent(_))
    ));
    assert!(matches!(
        checkpoint_bundle(b"x{}\0", &scratch),
        Err(FuzzInputError::Bundle(_))
    ));
    // The classifier seed, truncated: the weights no longer parse.
    let cls = read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/checkpoint/classifier_quick.bin"),
    );
    assert!(matches!(
        checkpoint_bundle(&cls[..cls.len() - 100], &scratch),
        Err(FuzzInputError::Agent(_))
    ));
    std::fs::remove_dir_all(&scratch).expect("remove scratch dir");
}
