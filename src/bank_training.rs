//! Training a model bank from env data: one decoder per world and the
//! context classifier over all of them. Shared by `aifnav train` and
//! `aifnav reproduce` (which reuses a bank whose metadata matches).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aifnav_env::{RenderQuality, World};
use aifnav_nn::checkpoint::{ModelKind, WorldInfo, new_meta, read_meta};
use aifnav_nn::model_bank::{ClassifierEntry, DecoderEntry, ModelBank};
use aifnav_train::dataset::{Dataset, EnvSource, FrameSource};
use aifnav_train::profile::{Profile, ProfileSpec, ProfileSpecs};
use aifnav_train::training::{TrainConfig, train_classifier, train_decoder};
use aifnav_train::world_data::WorldData;
use anyhow::{Context, Result};

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainRequest {
    /// Worlds; their classes are given by [`world_classes`] (the thesis:
    /// squares = 0, circles = 1).
    pub worlds: Vec<World>,
    /// Profile recorded in the checkpoints.
    pub profile: Profile,
    /// Its numbers (possibly overridden).
    pub spec: ProfileSpec,
    /// Seed of sampling, initialisation, shuffling and dropout.
    pub seed: u64,
    /// Model bank directory.
    pub out: PathBuf,
    /// Dataset cache directory, if any.
    pub cache: Option<PathBuf>,
    /// Render quality of the training frames.
    pub quality: RenderQuality,
    /// Train the decoders.
    pub decoders: bool,
    /// Train the classifier.
    pub classifier: bool,
    /// Show progress bars.
    pub progress: bool,
    /// Continue each decoder from its resume file in `out` (written after
    /// every epoch, see `aifnav_train::resume`) when there is one.
    pub resume: bool,
    /// A model bank directory whose decoder of each world starts that
    /// world's training (fine-tuning) instead of a fresh initialisation.
    pub init_from: Option<PathBuf>,
}

impl TrainRequest {
    /// The request to train the decoders of `worlds` by `profile`'s
    /// numbers into `out`: seed 0, no dataset cache, the default renderer,
    /// no classifier, no progress bars, a fresh start. Other settings by
    /// struct update: `TrainRequest { seed: 3, ..TrainRequest::new(..) }`.
    pub fn new(worlds: Vec<World>, profile: Profile, out: impl Into<PathBuf>) -> Self {
        Self {
            worlds,
            profile,
            spec: profile.spec(),
            seed: 0,
            out: out.into(),
            cache: None,
            quality: RenderQuality::Default,
            decoders: true,
            classifier: false,
            progress: false,
            resume: false,
            init_from: None,
        }
    }
}

/// One line per trained model, for logs and the report.
#[derive(Debug, Clone)]
pub struct TrainedModel {
    /// `decoder <world>` or `classifier`.
    pub name: String,
    /// A decoder's world and the bank slot (class) it is in; `None` for the
    /// classifier.
    pub decoder: Option<(String, usize)>,
    /// Training summary as stored in the checkpoint.
    pub summary: aifnav_nn::checkpoint::TrainingSummary,
}

/// The class of each world of `worlds`: the worlds' own `class_index` when
/// every one declares a distinct one (so `--world circles` alone is still
/// class 1 and extends a bank holding squares instead of replacing it), else
/// their order.
pub fn world_classes(worlds: &[World]) -> Vec<usize> {
    let declared: Option<Vec<usize>> = worlds.iter().map(World::class_index).collect();
    match declared {
        Some(c) if c.iter().enumerate().all(|(i, x)| !c[..i].contains(x)) => c,
        _ => (0..worlds.len()).collect(),
    }
}

/// The bank slot of each world of `req`, given the bank it extends:
/// a world the bank already holds (by name) keeps its slot; into a new
/// bank the declared classes are numbered densely from 0 in their order
/// (a world file of `class_index = 2` trained alone is class 0 of its
/// bank, noted on stderr); else [`world_classes`].
fn bank_slots(req: &TrainRequest, existing: &ModelBank) -> Vec<usize> {
    let declared = world_classes(&req.worlds);
    if existing.decoders_len() == 0 && existing.classifier().is_none() {
        let mut sorted = declared.clone();
        sorted.sort_unstable();
        sorted.dedup();
        let dense: Vec<usize> = declared
            .iter()
            .map(|c| sorted.partition_point(|x| x < c))
            .collect();
        for ((w, &d), &c) in req.worlds.iter().zip(&dense).zip(&declared) {
            if d != c {
                eprintln!(
                    "note: world `{}` (class {c} in its file) is class {d} of the new bank in {}",
                    w.name(),
                    req.out.display()
                );
            }
        }
        return dense;
    }
    let held = |name: &str| {
        (0..existing.decoders_len()).find(|&c| {
            existing
                .decoder_slot(c)
                .is_some_and(|d| d.meta.worlds[0].name == name)
        })
    };
    req.worlds
        .iter()
        .zip(declared)
        .map(|(w, c)| held(w.name()).unwrap_or(c))
        .collect()
}

/// The frame sources of `req` in the slots of `existing`'s bank, in class order.
fn sources(req: &TrainRequest, existing: &ModelBank) -> Result<Vec<EnvSource>> {
    let classes = bank_slots(req, existing);
    let mut srcs = req
        .worlds
        .iter()
        .zip(&classes)
        .map(|(w, &class)| Ok(EnvSource::new(w.clone(), Some(class), req.quality)?))
        .collect::<Result<Vec<_>>>()?;
    srcs.sort_by_key(|s| s.class());
    Ok(srcs)
}

/// Refuses, before hours of training, a request whose result could not be
/// saved: a classifier needs classes 0..N-1, and the bank needs a decoder in
/// every class slot up to the highest (from `existing` or this request).
fn check_plan(req: &TrainRequest, srcs: &[EnvSource], existing: &ModelBank) -> Result<()> {
    let name_classes = || {
        srcs.iter()
            .map(|s| format!("{} = {}", s.name(), s.class()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if srcs.is_empty() {
        anyhow::bail!("no worlds to train on");
    }
    if req.classifier && srcs.iter().enumerate().any(|(i, s)| s.class() != i) {
        anyhow::bail!(
            "the classifier needs world classes 0..{} but the worlds declare {}; \
             give every class from 0 up, or worlds without `class_index` (then the order counts)",
            srcs.len() - 1,
            name_classes()
        );
    }
    if let (Some(dir), true) = (&req.init_from, req.decoders) {
        for src in srcs {
            let stem = dir.join(ModelBank::decoder_stem(src.name()));
            let meta = read_meta(&stem, ModelKind::Decoder)
                .with_context(|| format!("--init-from: the decoder of `{}`", src.name()))?;
            let info = src.world_info();
            let ok = meta.worlds.iter().any(|w| {
                w.name == info.name && w.fingerprint == info.fingerprint && w.area == info.area
            });
            if !ok {
                anyhow::bail!(
                    "--init-from: {} was trained on {}, not on `{}` as rendered now ({}); \
                     fine-tuning needs a decoder of the same world and renderer",
                    stem.display(),
                    meta.worlds
                        .iter()
                        .map(|w| format!("`{}` ({})", w.name, w.fingerprint))
                        .collect::<Vec<_>>()
                        .join(", "),
                    info.name,
                    info.fingerprint
                );
            }
        }
    }
    if req.decoders {
        // One pose dimension per bank: the inference runs on one D.
        let held = (0..existing.decoders_len()).filter_map(|c| existing.decoder_slot(c));
        let dims = srcs
            .iter()
            .map(|s| (s.name().to_string(), s.pose_dim()))
            .chain(held.map(|d| (d.meta.worlds[0].name.clone(), d.meta.pose_dim)));
        let mut first: Option<(String, usize)> = None;
        for (name, d) in dims {
            match &first {
                Some((f, fd)) if *fd != d => anyhow::bail!(
                    "pose dimension mismatch: `{f}` has {fd}-coordinate poses, `{name}` {d}; \
                     a model bank holds worlds of one pose dimension (train them into \
                     separate --out directories)"
                ),
                Some(_) => {}
                None => first = Some((name, d)),
            }
        }
        // A slot holding another world is never replaced silently.
        for src in srcs {
            if let Some(held) = existing
                .decoder_slot(src.class())
                .map(|d| d.meta.worlds[0].name.as_str())
                .filter(|&held| held != src.name())
            {
                anyhow::bail!(
                    "class {} of the model bank in {} holds `{held}`, and `{}` would go into that \
                     slot, replacing `{held}`'s decoder; give `{}` a free `class_index` (the bank \
                     has {} slots) or train it into another --out directory",
                    src.class(),
                    req.out.display(),
                    src.name(),
                    src.name(),
                    existing.decoders_len()
                );
            }
        }
        let top = srcs.iter().map(EnvSource::class).max().unwrap_or(0);
        for class in 0..=top {
            let trained = srcs.iter().any(|s| s.class() == class);
            let held = existing.decoder_slot(class).is_some();
            if !trained && !held {
                anyhow::bail!(
                    "a model bank needs a decoder for every class up to {top}, but {} has none \
                     for class {class} and this run trains only {}; train that world too, or \
                     use an --out directory whose bank has it",
                    req.out.display(),
                    name_classes()
                );
            }
        }
    }
    Ok(())
}

/// Which parts of the bank in `dir` were trained exactly as `req` asks
/// (same worlds and renderer fingerprints, profile, seed and sizes; the
/// classifier also by the same recipe), so that `aifnav reproduce` can
/// reuse them instead of training again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BankMatch {
    /// Every decoder `req` asks for matches.
    pub decoders: bool,
    /// The classifier matches, or `req` asks for none.
    pub classifier: bool,
}

impl BankMatch {
    /// The whole bank can be reused.
    pub fn complete(self) -> bool {
        self.decoders && self.classifier
    }
}

/// What of the bank in `dir` matches `req` ([`BankMatch`]); nothing when
/// there is no readable bank.
pub fn bank_match(dir: &Path, req: &TrainRequest) -> BankMatch {
    let none = BankMatch {
        decoders: false,
        classifier: false,
    };
    let Ok(bank) = ModelBank::load(dir) else {
        return none;
    };
    let Ok(srcs) = sources(req, &bank) else {
        return none;
    };
    let same = |m: &aifnav_nn::checkpoint::CheckpointMeta, infos: Vec<WorldInfo>| {
        // A classifier trains on every world's training split.
        let samples = req.spec.train_per_world * infos.len();
        m.worlds == infos
            && m.training.profile == req.profile
            && m.training.seed == req.seed
            && m.training.train_samples == samples
            && m.training.init_from.is_none() == req.init_from.is_none()
    };
    let decoders = bank.decoders().is_ok_and(|ds| {
        ds.len() == srcs.len()
            && ds.iter().zip(&srcs).all(|(d, s)| {
                same(&d.meta, vec![s.world_info()])
                    && d.meta.training.epochs == req.spec.decoder_epochs
                    && d.meta.training.anneal_epochs == req.spec.decoder_anneal_epochs
            })
    });
    let classifier = !req.classifier
        || bank.classifier().is_some_and(|c| {
            same(&c.meta, srcs.iter().map(FrameSource::world_info).collect())
                && c.meta.training.classifier_recipe.unwrap_or_default()
                    == req.spec.classifier_recipe
        });
    BankMatch {
        decoders,
        classifier,
    }
}

/// A classifier covers exactly the bank's decoders' worlds, so a decoder
/// of a new world makes the bank's classifier stale: it leaves the index
/// (its files stay) unless this request trains a new one, and the message
/// says how to train it again.
fn drop_stale_classifier(bank: &mut ModelBank, req: &TrainRequest) {
    let Ok(decoders) = bank.decoders() else {
        return;
    };
    let worlds: Vec<String> = decoders
        .iter()
        .map(|d| d.meta.worlds[0].name.clone())
        .collect();
    let stale = bank
        .classifier()
        .is_some_and(|c| c.meta.worlds.iter().map(|w| &w.name).ne(worlds.iter()));
    if stale && !req.classifier {
        let old = bank.remove_classifier().map(|c| c.meta.worlds);
        let names = |w: &[String]| w.join(", ");
        let old: Vec<String> = old
            .unwrap_or_default()
            .into_iter()
            .map(|w| w.name)
            .collect();
        eprintln!(
            "the bank's classifier covered {}, not {}: it is left out of {} until one is trained over all of them \
             (aifnav train --no-decoders --classifier yes --world ... for each world)",
            names(&old),
            names(&worlds),
            req.out.display()
        );
    }
}

/// Samples the datasets, trains what `req` asks and saves the bank to
/// `req.out` (after every model, so an interrupted run keeps its work). An
/// existing bank in `req.out` is extended.
pub fn train_bank(req: &TrainRequest) -> Result<(ModelBank, Vec<TrainedModel>)> {
    // Before the datasets are rendered: see `retain_freed_memory`.
    aifnav_nn::ops::heap_retention::retain_freed_memory();
    let spec = req.spec;
    let mut bank = if ModelBank::index_path(&req.out).exists() {
        ModelBank::load(&req.out).context("extending the existing model bank")?
    } else {
        ModelBank::new()
    };
    let srcs = sources(req, &bank)?;
    check_plan(req, &srcs, &bank)?;
    let mut splits: Vec<(Dataset, Dataset)> = Vec::new();
    for src in &srcs {
        let t = std::time::Instant::now();
        let data = WorldData::sample(src, &spec, req.seed, req.cache.as_deref())?;
        if let Some(warning) = &data.views_warning {
            eprintln!("warning: {warning}");
        }
        let (tr, va) = (data.train, data.val);
        eprintln!(
            "{}: {} train / {} validation samples ({:.1} s)",
            src.name(),
            tr.len(),
            va.len(),
            t.elapsed().as_secs_f64()
        );
        splits.push((tr, va));
    }
    let cfg = |label: String, csv: PathBuf, resume_stem: Option<PathBuf>, init| TrainConfig {
        profile: req.profile,
        spec,
        seed: req.seed,
        progress: req.progress,
        csv: Some(csv),
        label,
        resume_stem,
        resume: req.resume,
        init,
    };
    let mut trained = Vec::new();
    if req.decoders {
        for (src, (tr, va)) in srcs.iter().zip(&splits) {
            let csv = req.out.join(format!("decoder-{}.csv", src.name()));
            let stem = req.out.join(ModelBank::decoder_stem(src.name()));
            let label = format!("decoder {}", src.name());
            let init = req
                .init_from
                .as_ref()
                .map(|d| d.join(ModelBank::decoder_stem(src.name())));
            let (decoder, summary) = train_decoder(tr, va, &cfg(label, csv, Some(stem), init))?;
            eprintln!(
                "decoder {}: train MSE {:.5}, validation MSE {:.5} ({} epochs, {:.0} s; thesis: 0.0069)",
                src.name(),
                summary.final_train_loss,
                summary.final_val_loss,
                summary.epochs,
                summary.seconds
            );
            let params = decoder.params().num_elements();
            trained.push(TrainedModel {
                name: format!("decoder {}", src.name()),
                decoder: Some((src.name().to_string(), src.class())),
                summary: summary.clone(),
            });
            let pose_dim = decoder.pose_dim();
            bank.insert_decoder(DecoderEntry {
                model: Arc::new(decoder),
                meta: new_meta(ModelKind::Decoder, vec![src.world_info()], params, summary)
                    .with_pose_dim(pose_dim),
            });
            drop_stale_classifier(&mut bank, req);
            if bank.decoders().is_ok() {
                bank.save(&req.out)?;
            }
        }
    }
    if req.classifier {
        let (tr, va): (Vec<Dataset>, Vec<Dataset>) = splits.into_iter().unzip();
        let csv = req.out.join("classifier.csv");
        let (classifier, summary) =
            train_classifier(&tr, &va, &cfg("classifier".into(), csv, None, None))?;
        eprintln!(
            "classifier: validation accuracy {:.2}% on {} images, loss {:.4} ({} epochs, {:.0} s; thesis: 100%)",
            100.0 * summary.val_accuracy.unwrap_or(0.0),
            summary.val_samples,
            summary.final_val_loss,
            summary.epochs,
            summary.seconds
        );
        let params = classifier.params().num_elements();
        trained.push(TrainedModel {
            name: "classifier".into(),
            decoder: None,
            summary: summary.clone(),
        });
        bank.set_classifier(ClassifierEntry {
            model: Arc::new(classifier),
            meta: new_meta(
                ModelKind::Classifier,
                srcs.iter().map(FrameSource::world_info).collect(),
                params,
                summary,
            ),
        });
    }
    bank.save(&req.out)?;
    Ok((bank, trained))
}

/// The bank `req` asks for: the one in `req.out` when its metadata matches
/// ([`bank_match`]; the summaries are then empty); else the parts that do
/// not match are trained into it (a changed classifier recipe retrains the
/// classifier only), with one summary per trained model.
pub fn train_or_reuse(req: &TrainRequest) -> Result<(ModelBank, Vec<TrainedModel>)> {
    let matched = bank_match(&req.out, req);
    if matched.complete() {
        eprintln!(
            "reusing the models in {} (metadata match)",
            req.out.display()
        );
        return Ok((ModelBank::load(&req.out)?, Vec::new()));
    }
    if matched.decoders {
        eprintln!(
            "reusing the decoders in {} (metadata match); training the classifier",
            req.out.display()
        );
    }
    let rest = TrainRequest {
        decoders: req.decoders && !matched.decoders,
        ..req.clone()
    };
    train_bank(&rest)
}
