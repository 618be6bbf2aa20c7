//! `train_bank` class assignment and bank extension: worlds keep their
//! declared classes (so training `circles` alone extends a bank holding
//! `squares` instead of overwriting it), and a run whose result could not be
//! saved as a complete bank is refused before any training; a bank whose
//! classifier alone was trained by another recipe has only its classifier
//! trained again.

use aifnav::bank_training::{TrainRequest, bank_match, train_bank, train_or_reuse, world_classes};
use aifnav::env::World;
use aifnav::nn::model_bank::ModelBank;
use aifnav::train::profile::{ClassifierRecipe, Profile, ProfileSpecs};

fn world(name: &str) -> World {
    World::builtin(name).unwrap()
}

fn request(worlds: &[&str], out: &std::path::Path, classifier: bool) -> TrainRequest {
    let mut spec = Profile::Tiny.spec();
    spec.decoder_epochs = 1;
    spec.classifier_max_epochs = 1;
    TrainRequest {
        spec,
        seed: 5,
        classifier,
        ..TrainRequest::new(
            worlds.iter().map(|w| world(w)).collect(),
            Profile::Tiny,
            out,
        )
    }
}

fn scratch(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("aifnav-train-bank-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The squares decoder's image at one pose.
fn squares_prediction(bank: &ModelBank) -> Vec<f32> {
    use aifnav::nn::models::GenerativeModel;
    let mu = candle_core::Tensor::new(&[[0.3f32, 0.6]], &candle_core::Device::Cpu).unwrap();
    let d = &bank.decoders().unwrap()[0];
    assert_eq!(d.meta.worlds[0].name, "squares");
    d.model
        .predict(&mu)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn declared_classes_win_over_the_order_given() {
    assert_eq!(world_classes(&[world("circles")]), vec![1]);
    assert_eq!(
        world_classes(&[world("circles"), world("squares")]),
        vec![1, 0]
    );
    assert_eq!(
        world_classes(&[world("squares"), world("circles")]),
        vec![0, 1]
    );
    // two_walls declares no class: the order counts for all.
    assert_eq!(
        world_classes(&[world("circles"), world("two_walls")]),
        vec![0, 1]
    );
    // Duplicates fall back to the order as well.
    assert_eq!(
        world_classes(&[world("circles"), world("circles")]),
        vec![0, 1]
    );
}

#[test]
fn circles_alone_extends_a_squares_bank() {
    let out = scratch("extend");
    train_bank(&request(&["squares"], &out, false)).unwrap();
    let before = squares_prediction(&ModelBank::load(&out).unwrap());
    let (bank, _) = train_bank(&request(&["circles"], &out, false)).unwrap();
    let names: Vec<String> = bank
        .decoders()
        .unwrap()
        .iter()
        .map(|d| d.meta.worlds[0].name.clone())
        .collect();
    assert_eq!(names, ["squares", "circles"]);
    let loaded = ModelBank::load(&out).unwrap();
    assert_eq!(loaded.decoders().unwrap().len(), 2);
    assert_eq!(loaded.decoders().unwrap()[1].meta.worlds[0].class, 1);
    // The squares decoder was kept as it was.
    assert!(
        squares_prediction(&loaded) == before,
        "squares decoder changed"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_world_alone_into_a_new_bank_is_its_class_0() {
    // circles' file says class 1; alone in a new bank it is class 0.
    let out = scratch("alone");
    let (bank, _) = train_bank(&request(&["circles"], &out, false)).unwrap();
    let decoders = bank.decoders().unwrap();
    assert_eq!(decoders.len(), 1);
    assert_eq!(decoders[0].meta.worlds[0].name, "circles");
    assert_eq!(decoders[0].meta.worlds[0].class, 0);
    assert!(ModelBank::load(&out).is_ok());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_bank_with_a_missing_class_is_refused_before_training() {
    let out = scratch("gap");
    train_bank(&request(&["squares"], &out, false)).unwrap();
    let before = std::fs::read(out.join("bank.json")).unwrap();
    // stripes is class 2: the bank would have no decoder for class 1.
    let err = train_bank(&request(&["stripes"], &out, false)).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("has none for class 1"), "{msg}");
    assert!(msg.contains("stripes = 2"), "{msg}");
    assert_eq!(
        std::fs::read(out.join("bank.json")).unwrap(),
        before,
        "nothing was trained or written"
    );
    assert!(!out.join("decoder-stripes.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_classifier_over_non_contiguous_classes_is_refused() {
    let out = scratch("classifier");
    train_bank(&request(&["squares"], &out, false)).unwrap();
    let mut req = request(&["stripes"], &out, true);
    req.decoders = false;
    let msg = format!("{:#}", train_bank(&req).unwrap_err());
    assert!(msg.contains("classifier needs world classes 0..0"), "{msg}");
    assert!(!out.join("classifier.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn fine_tuning_starts_from_the_banks_decoder_of_the_same_world() {
    let base = scratch("init-base");
    train_bank(&request(&["squares", "circles"], &base, false)).unwrap();
    let out = scratch("init-out");
    let mut req = request(&["squares"], &out, false);
    req.init_from = Some(base.clone());
    req.spec.decoder_epochs = 0;
    let (bank, _) = train_bank(&req).unwrap();
    // No epochs: exactly the base decoder, recorded as the start.
    let base_bank = ModelBank::load(&base).unwrap();
    assert!(squares_prediction(&bank) == squares_prediction(&base_bank));
    let meta = &bank.decoders().unwrap()[0].meta;
    assert!(
        meta.training
            .init_from
            .as_deref()
            .is_some_and(|s| s.contains("decoder-squares")),
        "{:?}",
        meta.training.init_from
    );
    // A bank whose `squares` decoder was trained on circles is refused
    // before training, naming both worlds.
    let wrong = scratch("init-wrong");
    std::fs::create_dir_all(&wrong).unwrap();
    for ext in ["json", "safetensors"] {
        std::fs::copy(
            base.join(format!("decoder-circles.{ext}")),
            wrong.join(format!("decoder-squares.{ext}")),
        )
        .unwrap();
    }
    let out2 = scratch("init-out2");
    let mut req = request(&["squares"], &out2, false);
    req.init_from = Some(wrong.clone());
    let msg = format!("{:#}", train_bank(&req).unwrap_err());
    assert!(
        msg.contains("`circles`") && msg.contains("not on `squares`"),
        "{msg}"
    );
    // A directory without that decoder: refused, naming the file.
    req.init_from = Some(out2.join("nowhere"));
    let msg = format!("{:#}", train_bank(&req).unwrap_err());
    assert!(
        msg.contains("decoder of `squares`") && msg.contains("nowhere"),
        "{msg}"
    );
    assert!(!out2.exists(), "nothing was trained or written");
    for d in [base, out, wrong] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn another_classifier_recipe_retrains_the_classifier_only() {
    let dir = scratch("recipe");
    let req = request(&["squares", "circles"], &dir, true);
    train_bank(&req).unwrap();
    let before = squares_prediction(&ModelBank::load(&dir).unwrap());
    let m = bank_match(&dir, &req);
    assert!(m.complete(), "{m:?}");
    let (_, trained) = train_or_reuse(&req).unwrap();
    assert!(trained.is_empty());

    let mut calibrated = request(&["squares", "circles"], &dir, true);
    calibrated.spec.classifier_recipe = ClassifierRecipe::Calibrated;
    let m = bank_match(&dir, &calibrated);
    assert!(m.decoders && !m.classifier, "{m:?}");
    let (bank, trained) = train_or_reuse(&calibrated).unwrap();
    let names: Vec<&str> = trained.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["classifier"]);
    // The decoders are the ones trained before, bit for bit; the classifier
    // records its recipe, so the bank now matches the calibrated request.
    assert_eq!(squares_prediction(&bank), before);
    let recipe = bank.classifier().unwrap().meta.training.classifier_recipe;
    assert_eq!(recipe, Some(ClassifierRecipe::Calibrated));
    assert!(bank_match(&dir, &calibrated).complete());
    assert!(!bank_match(&dir, &req).classifier);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_new_worlds_decoder_leaves_a_stale_classifier_out_of_the_bank() {
    let dir = scratch("stale-classifier");
    train_bank(&request(&["squares", "circles"], &dir, true)).unwrap();
    // stripes declares class 2: the bank now has three decoders, and its
    // two-world classifier no longer covers them.
    train_bank(&request(&["stripes"], &dir, false)).unwrap();
    let bank = ModelBank::load(&dir).unwrap();
    assert_eq!(bank.decoders().unwrap().len(), 3);
    assert!(bank.classifier().is_none());
    // A classifier over all three worlds makes it whole again.
    let mut all = request(&["squares", "circles", "stripes"], &dir, true);
    all.decoders = false;
    train_bank(&all).unwrap();
    let bank = ModelBank::load(&dir).unwrap();
    let names: Vec<String> = bank
        .classifier()
        .unwrap()
        .meta
        .worlds
        .iter()
        .map(|w| w.name.clone())
        .collect();
    assert_eq!(names, ["squares", "circles", "stripes"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
