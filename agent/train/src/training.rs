//! Training loops of the decoder (Adam + StepLR, optionally annealed to 0
//! over the last epochs, MSE; fresh or from a checkpoint's weights) and the
//! classifier (SGD with momentum, cross-entropy), with indicatif progress
//! bars and a per-epoch CSV log.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::profile::{ClassifierRecipe, Profile, ProfileSpec};
use aifnav_nn::checkpoint::TrainingSummary;
use aifnav_nn::classifier::Classifier;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::models::{ContextModel, GenerativeModel};
use candle_core::{DType, Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::dataset::Dataset;
use crate::error::{AgentError, Result};
use crate::optim::{Adam, AnnealedStepLr, Optimizer, Sgd, StepLr};
use crate::resume;

/// Samples per evaluation batch (no autograd, so memory is the only limit).
const EVAL_BATCH: usize = 500;

/// How to train.
#[derive(Debug, Clone)]
pub struct TrainConfig {
    /// The profile (recorded in checkpoints).
    pub profile: Profile,
    /// Its numbers (may be overridden, e.g. fewer epochs).
    pub spec: ProfileSpec,
    /// Seed of initialisation, shuffling and dropout.
    pub seed: u64,
    /// Show indicatif progress bars.
    pub progress: bool,
    /// Where to write the per-epoch CSV log, if anywhere.
    pub csv: Option<PathBuf>,
    /// Label of the progress bar.
    pub label: String,
    /// Checkpoint stem of the decoder: its run state is written to
    /// `<stem>.resume.safetensors` after every epoch ([`crate::resume`]).
    /// `None`: no resume file.
    pub resume_stem: Option<PathBuf>,
    /// Continue from the resume file of `resume_stem` if there is one (the
    /// settings must match; the number of epochs may be larger).
    pub resume: bool,
    /// Decoder checkpoint stem whose weights start the run (fine-tuning)
    /// instead of a fresh initialisation; `None`: fresh.
    pub init: Option<PathBuf>,
}

/// Seeded RNG for one purpose (`stream`) of a run.
fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

fn progress_bar(cfg: &TrainConfig, epochs: usize) -> ProgressBar {
    if !cfg.progress {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(epochs as u64);
    let style = ProgressStyle::with_template(
        "{prefix:>18} [{elapsed_precise}] {bar:25} epoch {pos}/{len} ETA {eta} {msg}",
    )
    .expect("valid template");
    pb.set_style(style);
    pb.set_prefix(cfg.label.clone());
    pb
}

/// A CSV log, one line per epoch.
struct CsvLog {
    file: Option<(std::fs::File, PathBuf)>,
}

impl CsvLog {
    fn create(path: Option<&Path>, header: &str) -> Result<Self> {
        Self::resume(path, header, 0)
    }

    /// The log of a run resumed after `epochs` epochs: the header and the
    /// first `epochs` lines of an existing log are kept (lines written after
    /// the resume point, by an interrupted epoch, are dropped).
    fn resume(path: Option<&Path>, header: &str, epochs: usize) -> Result<Self> {
        let Some(path) = path else {
            return Ok(Self { file: None });
        };
        let err = |e: std::io::Error| AgentError::File {
            path: path.display().to_string(),
            message: format!("cannot write CSV log: {e}"),
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(err)?;
        }
        let kept: Vec<String> = if epochs > 0 {
            std::fs::read_to_string(path)
                .unwrap_or_default()
                .lines()
                .skip(1)
                .take(epochs)
                .map(str::to_string)
                .collect()
        } else {
            Vec::new()
        };
        let mut f = std::fs::File::create(path).map_err(err)?;
        writeln!(f, "{header}").map_err(err)?;
        for line in kept {
            writeln!(f, "{line}").map_err(err)?;
        }
        Ok(Self {
            file: Some((f, path.to_path_buf())),
        })
    }

    fn line(&mut self, line: &str) -> Result<()> {
        if let Some((f, path)) = &mut self.file {
            writeln!(f, "{line}").map_err(|e| AgentError::File {
                path: path.display().to_string(),
                message: format!("cannot write CSV log: {e}"),
            })?;
        }
        Ok(())
    }
}

/// Mean squared error of the decoder on a dataset (no dropout).
pub fn decoder_mse(decoder: &Decoder, ds: &Dataset) -> Result<f64> {
    if ds.is_empty() {
        return Err(AgentError::Invalid("empty validation set".into()));
    }
    let idx: Vec<usize> = (0..ds.len()).collect();
    let mut sum = 0.0f64;
    for chunk in idx.chunks(EVAL_BATCH) {
        let pred = decoder.predict(&ds.pose_batch(chunk)?)?;
        let err = (pred - ds.image_batch(chunk)?)?.sqr()?.sum_all()?;
        sum += err.to_scalar::<f32>()? as f64;
    }
    Ok(sum / (ds.len() * crate::dataset::IMAGE_SHAPE.iter().product::<usize>()) as f64)
}

/// Trains a fresh decoder on `train`, validating on `val` after every epoch.
pub fn train_decoder(
    train: &Dataset,
    val: &Dataset,
    cfg: &TrainConfig,
) -> Result<(Decoder, TrainingSummary)> {
    if train.is_empty() {
        return Err(AgentError::Invalid("empty training set".into()));
    }
    let spec = cfg.spec;
    if spec.decoder_anneal_epochs > spec.decoder_epochs {
        return Err(AgentError::Invalid(format!(
            "{} anneal epochs are more than the run's {} epochs",
            spec.decoder_anneal_epochs, spec.decoder_epochs
        )));
    }
    let start = Instant::now();
    // The same init stream for every pose dimension (2-DoF runs as before).
    let decoder = Decoder::with_pose_dim(train.pose_dim, &mut rng(cfg.seed, 1))?;
    let (init_from, init_hash) = match &cfg.init {
        None => (None, None),
        Some(stem) => {
            let meta = aifnav_nn::checkpoint::load_decoder_weights(stem, &decoder)?;
            let path = aifnav_nn::checkpoint::paths(stem).0;
            let bytes = std::fs::read(&path).map_err(|e| AgentError::file(&path, e.to_string()))?;
            let t = &meta.training;
            let what = format!(
                "{} ({} profile, {} epochs, validation MSE {:.6})",
                stem.display(),
                t.profile,
                t.epochs,
                t.final_val_loss
            );
            (Some(what), Some(crate::dataset::fnv1a_bytes(&bytes)))
        }
    };
    let mut opt = Adam::new(decoder.params().vars(), spec.decoder_lr);
    let sched = AnnealedStepLr {
        step: StepLr {
            base: spec.decoder_lr,
            step_size: spec.lr_step,
            gamma: spec.lr_gamma,
        },
        epochs: spec.decoder_epochs,
        anneal_epochs: spec.decoder_anneal_epochs,
    };
    let (mut shuffle, mut dropout) = (rng(cfg.seed, 2), rng(cfg.seed, 3));
    let mut idx: Vec<usize> = (0..train.len()).collect();
    let (mut train_loss, mut val_loss) = (f64::NAN, f64::NAN);
    let id = resume::RunIdentity {
        seed: cfg.seed,
        train_samples: train.len(),
        val_samples: val.len(),
        spec,
        init: init_hash,
    };
    let (mut first_epoch, mut earlier_seconds) = (0, 0.0);
    if let (Some(stem), true) = (&cfg.resume_stem, cfg.resume) {
        let (fresh_shuffle, fresh_dropout) = (shuffle.clone(), dropout.clone());
        if let Some(p) = resume::load(stem, &id, &decoder, &mut opt, fresh_shuffle, fresh_dropout)?
        {
            if p.epochs_done > spec.decoder_epochs {
                return Err(AgentError::Invalid(format!(
                    "{} holds {} epochs, more than the {} asked for",
                    resume::resume_path(stem).display(),
                    p.epochs_done,
                    spec.decoder_epochs
                )));
            }
            (first_epoch, earlier_seconds) = (p.epochs_done, p.seconds);
            (idx, shuffle, dropout) = (p.order, p.shuffle, p.dropout);
            (train_loss, val_loss) = (p.train_loss, p.val_loss);
        }
    }
    let header = "epoch,lr,train_mse,val_mse,seconds";
    let mut log = CsvLog::resume(cfg.csv.as_deref(), header, first_epoch)?;
    let pb = progress_bar(cfg, spec.decoder_epochs);
    pb.set_position(first_epoch as u64);
    let batches = train.len().div_ceil(spec.batch.max(1));
    for epoch in first_epoch..spec.decoder_epochs {
        let lr = sched.lr(epoch, 0, batches);
        idx.shuffle(&mut shuffle);
        let mut sum = 0.0f64;
        for (b, batch) in idx.chunks(spec.batch).enumerate() {
            opt.set_lr(sched.lr(epoch, b, batches));
            let (mu, img) = (train.pose_batch(batch)?, train.image_batch(batch)?);
            let loss = decoder_step(&decoder, &mut opt, &mu, &img, &mut dropout)?;
            sum += loss as f64 * batch.len() as f64;
        }
        train_loss = sum / train.len() as f64;
        val_loss = if val.is_empty() {
            f64::NAN
        } else {
            decoder_mse(&decoder, val)?
        };
        let secs = earlier_seconds + start.elapsed().as_secs_f64();
        log.line(&format!(
            "{},{lr:e},{train_loss:.6},{val_loss:.6},{secs:.1}",
            epoch + 1
        ))?;
        // Before the resume file is overwritten: it keeps the last good epoch.
        diverged(
            "decoder",
            epoch + 1,
            train_loss,
            (!val.is_empty()).then_some(val_loss),
            spec.decoder_lr,
        )?;
        if let Some(stem) = &cfg.resume_stem {
            let point = resume::ResumePoint {
                epochs_done: epoch + 1,
                order: idx.clone(),
                shuffle: shuffle.clone(),
                dropout: dropout.clone(),
                seconds: secs,
                train_loss,
                val_loss,
            };
            resume::save(stem, &id, &decoder, &opt, &point)?;
        }
        pb.set_message(format!("loss {train_loss:.5} val {val_loss:.5}"));
        pb.inc(1);
    }
    pb.finish();
    let summary = TrainingSummary {
        profile: cfg.profile,
        seed: cfg.seed,
        epochs: spec.decoder_epochs,
        train_samples: train.len(),
        val_samples: val.len(),
        final_train_loss: train_loss,
        final_val_loss: val_loss,
        val_accuracy: None,
        seconds: earlier_seconds + start.elapsed().as_secs_f64(),
        anneal_epochs: spec.decoder_anneal_epochs,
        init_from,
        classifier_recipe: None,
    };
    Ok((decoder, summary))
}

/// A training that has diverged (a non-finite training loss, or validation
/// loss where there is a validation set) is an error naming the epoch and
/// the rate, instead of a model of non-finite weights.
fn diverged(what: &str, epoch: usize, train: f64, val: Option<f64>, lr: f64) -> Result<()> {
    if train.is_finite() && val.is_none_or(f64::is_finite) {
        return Ok(());
    }
    Err(AgentError::Invalid(format!(
        "{what} training diverged at epoch {epoch}: training loss {train}, validation loss {} \
         (learning rate {lr:e}); nothing after the last finished epoch was saved; train again \
         with a lower learning rate (`aifnav train --lr`)",
        val.unwrap_or(f64::NAN)
    )))
}

/// Samples of several datasets addressed as `(dataset, sample)` pairs.
fn gather(sets: &[Dataset], idx: &[(usize, usize)]) -> Result<(Tensor, Tensor)> {
    let mut images = Vec::with_capacity(idx.len());
    for &(d, i) in idx {
        images.push(sets[d].image_batch(&[i])?);
    }
    let labels: Vec<u32> = idx.iter().map(|&(d, _)| sets[d].class as u32).collect();
    Ok((
        Tensor::cat(&images, 0)?,
        Tensor::from_vec(labels, idx.len(), &Device::Cpu)?,
    ))
}

/// Cross-entropy and accuracy of the classifier over several datasets.
pub fn classifier_eval(classifier: &Classifier, sets: &[Dataset]) -> Result<(f64, f64)> {
    let idx: Vec<(usize, usize)> = sets
        .iter()
        .enumerate()
        .flat_map(|(d, s)| (0..s.len()).map(move |i| (d, i)))
        .collect();
    if idx.is_empty() {
        return Err(AgentError::Invalid("empty validation set".into()));
    }
    let (mut loss, mut correct) = (0.0f64, 0usize);
    for chunk in idx.chunks(EVAL_BATCH) {
        let (x, y) = gather(sets, chunk)?;
        let logits = classifier.logits(&x)?;
        let l = candle_nn::loss::cross_entropy(&logits, &y)?.to_scalar::<f32>()?;
        loss += l as f64 * chunk.len() as f64;
        let pred = logits.argmax(1)?.to_vec1::<u32>()?;
        let truth = y.to_vec1::<u32>()?;
        correct += pred.iter().zip(&truth).filter(|(a, b)| a == b).count();
    }
    Ok((loss / idx.len() as f64, correct as f64 / idx.len() as f64))
}

/// The classifier's logits (f64 rows) and the true classes over several
/// datasets, in order: what calibration measures (temperature, expected
/// calibration error, reliability) are computed from.
pub fn classifier_logits(
    classifier: &Classifier,
    sets: &[Dataset],
) -> Result<(Vec<Vec<f64>>, Vec<usize>)> {
    let idx: Vec<(usize, usize)> = sets
        .iter()
        .enumerate()
        .flat_map(|(d, s)| (0..s.len()).map(move |i| (d, i)))
        .collect();
    let (mut rows, mut labels) = (Vec::with_capacity(idx.len()), Vec::with_capacity(idx.len()));
    for chunk in idx.chunks(EVAL_BATCH) {
        let (x, y) = gather(sets, chunk)?;
        rows.extend(
            classifier
                .logits(&x)?
                .to_dtype(DType::F64)?
                .to_vec2::<f64>()?,
        );
        labels.extend(y.to_vec1::<u32>()?.into_iter().map(|c| c as usize));
    }
    Ok((rows, labels))
}

/// Trains a fresh classifier over the worlds of `train` (dataset `i` must
/// have class `i`) by `spec.classifier_recipe`: the thesis' SGD, stopping
/// at 100% validation accuracy (if `spec.classifier_early_stop`) or after
/// the profile's maximum number of epochs; or, calibrated, Adam for every
/// epoch, returning the weights of the lowest validation cross-entropy.
pub fn train_classifier(
    train: &[Dataset],
    val: &[Dataset],
    cfg: &TrainConfig,
) -> Result<(Classifier, TrainingSummary)> {
    for (i, d) in train.iter().chain(val).enumerate() {
        if d.class != i % train.len() {
            return Err(AgentError::Invalid(format!(
                "dataset of `{}` has class {}, expected {}",
                d.world,
                d.class,
                i % train.len()
            )));
        }
    }
    if val.len() != train.len() {
        return Err(AgentError::Invalid(
            "one validation set per world is needed".into(),
        ));
    }
    let spec = cfg.spec;
    let start = Instant::now();
    let classifier = Classifier::new(train.len(), &mut rng(cfg.seed, 11))?;
    let calibrated = spec.classifier_recipe == ClassifierRecipe::Calibrated;
    let vars = classifier.params().vars();
    let mut opt: Box<dyn Optimizer> = if calibrated {
        Box::new(Adam::new(vars.clone(), spec.classifier_lr))
    } else {
        Box::new(Sgd::new(
            vars.clone(),
            spec.classifier_lr,
            spec.classifier_momentum,
        ))
    };
    // Calibrated: the weights (and figures) of the best validation epoch.
    let mut best: Option<(f64, Vec<Tensor>, f64, f64)> = None;
    let mut shuffle = rng(cfg.seed, 12);
    let mut idx: Vec<(usize, usize)> = train
        .iter()
        .enumerate()
        .flat_map(|(d, s)| (0..s.len()).map(move |i| (d, i)))
        .collect();
    if idx.is_empty() {
        return Err(AgentError::Invalid("empty training set".into()));
    }
    let mut log = CsvLog::create(
        cfg.csv.as_deref(),
        "epoch,train_loss,val_loss,val_accuracy,seconds",
    )?;
    let pb = progress_bar(cfg, spec.classifier_max_epochs);
    let (mut train_loss, mut val_loss, mut acc, mut epochs) = (f64::NAN, f64::NAN, 0.0, 0);
    for epoch in 0..spec.classifier_max_epochs {
        idx.shuffle(&mut shuffle);
        let mut sum = 0.0f64;
        for batch in idx.chunks(spec.batch) {
            let (x, y) = gather(train, batch)?;
            sum += classifier_step(&classifier, opt.as_mut(), &x, &y)? as f64 * batch.len() as f64;
        }
        train_loss = sum / idx.len() as f64;
        (val_loss, acc) = classifier_eval(&classifier, val)?;
        epochs = epoch + 1;
        let secs = start.elapsed().as_secs_f64();
        log.line(&format!(
            "{epochs},{train_loss:.6},{val_loss:.6},{acc:.6},{secs:.1}"
        ))?;
        diverged(
            "classifier",
            epochs,
            train_loss,
            val.iter().any(|d| !d.is_empty()).then_some(val_loss),
            spec.classifier_lr,
        )?;
        pb.set_message(format!(
            "loss {train_loss:.4} val {val_loss:.4} acc {:.2}%",
            100.0 * acc
        ));
        pb.inc(1);
        if calibrated {
            if best.as_ref().is_none_or(|b| val_loss < b.0) {
                let weights = vars
                    .iter()
                    .map(|v| v.as_tensor().copy())
                    .collect::<candle_core::Result<Vec<_>>>()?;
                best = Some((val_loss, weights, train_loss, acc));
            }
        } else if spec.classifier_early_stop && acc >= 1.0 {
            break;
        }
    }
    pb.finish();
    if let Some((loss, weights, train, accuracy)) = best {
        for (v, w) in vars.iter().zip(&weights) {
            v.set(w)?;
        }
        (val_loss, train_loss, acc) = (loss, train, accuracy);
    }
    let summary = TrainingSummary {
        profile: cfg.profile,
        seed: cfg.seed,
        epochs,
        train_samples: idx.len(),
        val_samples: val.iter().map(Dataset::len).sum(),
        final_train_loss: train_loss,
        final_val_loss: val_loss,
        val_accuracy: Some(acc),
        seconds: start.elapsed().as_secs_f64(),
        anneal_epochs: 0,
        init_from: None,
        classifier_recipe: Some(spec.classifier_recipe),
    };
    Ok((classifier, summary))
}

/// One decoder training step: forward with dropout, MSE against `target`,
/// backward, optimizer update. Returns the batch loss.
pub fn decoder_step(
    decoder: &Decoder,
    opt: &mut dyn Optimizer,
    mu: &Tensor,
    target: &Tensor,
    rng: &mut ChaCha8Rng,
) -> Result<f32> {
    aifnav_nn::ops::heap_retention::retain_freed_memory();
    let (pred, pass) = decoder.forward_fused(mu, Some(rng))?;
    let loss = aifnav_nn::ops::mse::mse(&pred, target)?;
    let mut grads = loss.backward()?;
    pass.add_grads(&mut grads)?;
    opt.step(&grads)?;
    Ok(loss.to_scalar::<f32>()?)
}

/// One classifier training step: cross-entropy of the logits against
/// `labels` (u32), backward, optimizer update. Returns the batch loss.
pub fn classifier_step(
    classifier: &Classifier,
    opt: &mut dyn Optimizer,
    images: &Tensor,
    labels: &Tensor,
) -> Result<f32> {
    aifnav_nn::ops::heap_retention::retain_freed_memory();
    let logits = classifier.forward_t(images)?;
    let loss = candle_nn::loss::cross_entropy(&logits, labels)?;
    let grads = loss.backward()?;
    opt.step(&grads)?;
    Ok(loss.to_scalar::<f32>()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{FrameSource, SyntheticSource, sample};
    use crate::profile::ProfileSpecs;

    fn cfg() -> TrainConfig {
        TrainConfig {
            profile: Profile::Tiny,
            spec: Profile::Tiny.spec(),
            seed: 4,
            progress: false,
            csv: None,
            label: "test".into(),
            resume_stem: None,
            resume: false,
            init: None,
        }
    }

    fn weight_bits(d: &Decoder) -> Vec<Vec<u32>> {
        d.params()
            .detached()
            .iter()
            .map(|t| {
                let v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                v.iter().map(|x| x.to_bits()).collect()
            })
            .collect()
    }

    #[test]
    fn fine_tuning_starts_from_the_checkpoint_and_anneals_to_zero() {
        use aifnav_nn::checkpoint::{ModelKind, WorldInfo, load_decoder, new_meta, save_decoder};
        let ds = sample(&SyntheticSource { class: 0 }, 30, 5, None).unwrap();
        let (train, val) = (ds.slice(0, 20), ds.slice(20, 30));
        let dir = std::env::temp_dir().join(format!("aifnav-finetune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (base, summary) = train_decoder(&train, &val, &cfg()).unwrap();
        let stem = dir.join("base");
        let n = base.params().num_elements();
        let world = WorldInfo {
            name: "synthetic".into(),
            class: 0,
            area: SyntheticSource { class: 0 }.area(),
            fingerprint: "test".into(),
        };
        let meta = new_meta(ModelKind::Decoder, vec![world], n, summary);
        save_decoder(&stem, &base, &meta).unwrap();
        let run = |epochs: usize, anneal: usize, sub: &str, resume: bool| {
            let mut spec = Profile::Tiny.spec();
            (spec.decoder_epochs, spec.decoder_anneal_epochs) = (epochs, anneal);
            spec.decoder_lr = 3e-4;
            TrainConfig {
                spec,
                csv: Some(dir.join(sub).join("log.csv")),
                resume_stem: Some(dir.join(sub).join("decoder-x")),
                resume,
                init: Some(stem.clone()),
                ..cfg()
            }
        };
        // No epochs: the checkpoint's weights, bit for bit.
        let (same, s0) = train_decoder(&train, &val, &run(0, 0, "zero", false)).unwrap();
        assert!(weight_bits(&same) == weight_bits(&load_decoder(&stem).unwrap().0));
        assert!(s0.init_from.unwrap().contains("base"));
        // Three annealed epochs: the logged rate falls from 3e-4 toward 0.
        let (tuned, s) = train_decoder(&train, &val, &run(3, 3, "tuned", false)).unwrap();
        assert_eq!(s.anneal_epochs, 3);
        assert!(weight_bits(&tuned) != weight_bits(&base));
        let log = std::fs::read_to_string(dir.join("tuned").join("log.csv")).unwrap();
        let lr: Vec<f64> = log
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        assert_eq!(lr.len(), 3);
        assert_eq!(lr[0], 3e-4);
        assert!(lr[1] < lr[0] && lr[2] < lr[1] && lr[2] < 1e-4, "{lr:?}");
        // An annealed run cannot be extended (its rate reached 0) ...
        let err = train_decoder(&train, &val, &run(5, 3, "tuned", true))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`decoder_epochs` is 3"), "{err}");
        // ... nor resumed from another start.
        save_decoder(&stem, &tuned, &load_decoder(&stem).unwrap().1).unwrap();
        let err = train_decoder(&train, &val, &run(3, 3, "tuned", true))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`init`"), "{err}");
        // More anneal epochs than epochs, a missing checkpoint: errors.
        let err = train_decoder(&train, &val, &run(2, 3, "bad", false)).unwrap_err();
        assert!(err.to_string().contains("3 anneal epochs"), "{err}");
        let mut missing = run(1, 0, "bad", false);
        missing.init = Some(dir.join("nothing"));
        let err = train_decoder(&train, &val, &missing).unwrap_err();
        assert!(err.to_string().contains("nothing"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tiny_decoder_training_lowers_the_loss_and_is_reproducible() {
        let ds = sample(&SyntheticSource { class: 0 }, 60, 1, None).unwrap();
        let (train, val) = (ds.slice(0, 40), ds.slice(40, 60));
        let untrained = decoder_mse(&Decoder::new(&mut rng(4, 1)).unwrap(), &val).unwrap();
        let dir = std::env::temp_dir().join(format!("aifnav-train-{}", std::process::id()));
        let csv = dir.join("log.csv");
        let c = TrainConfig {
            csv: Some(csv.clone()),
            ..cfg()
        };

        let (d, s) = train_decoder(&train, &val, &c).unwrap();
        assert!(
            s.final_val_loss < 0.5 * untrained,
            "val MSE {} vs untrained {untrained}",
            s.final_val_loss
        );
        let lines = std::fs::read_to_string(&csv).unwrap();
        assert_eq!(lines.lines().count(), 1 + c.spec.decoder_epochs);
        let (d2, s2) = train_decoder(&train, &val, &cfg()).unwrap();
        assert_eq!(s.final_val_loss, s2.final_val_loss);
        let mu = val.pose_batch(&[0]).unwrap();
        let (a, b) = (d.predict(&mu).unwrap(), d2.predict(&mu).unwrap());
        assert_eq!(
            a.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            b.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_resumed_run_continues_bit_for_bit() {
        let ds = sample(&SyntheticSource { class: 0 }, 30, 3, None).unwrap();
        let (train, val) = (ds.slice(0, 20), ds.slice(20, 30));
        let dir = std::env::temp_dir().join(format!("aifnav-resume-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let epochs = |n: usize, sub: &str, resume: bool| {
            let mut spec = Profile::Tiny.spec();
            spec.decoder_epochs = n;
            // Batches of 8 over 20 samples: a short last batch, dropout on.
            spec.batch = 8;
            TrainConfig {
                spec,
                csv: Some(dir.join(sub).join("log.csv")),
                resume_stem: Some(dir.join(sub).join("decoder-x")),
                resume,
                ..cfg()
            }
        };
        let (straight, s1) = train_decoder(&train, &val, &epochs(4, "a", false)).unwrap();
        // Two epochs, "interrupted", then resumed to four.
        train_decoder(&train, &val, &epochs(2, "b", false)).unwrap();
        let (resumed, s2) = train_decoder(&train, &val, &epochs(4, "b", true)).unwrap();
        assert!(
            weight_bits(&straight) == weight_bits(&resumed),
            "weights differ"
        );
        assert_eq!(s1.final_val_loss.to_bits(), s2.final_val_loss.to_bits());
        assert_eq!(s1.final_train_loss.to_bits(), s2.final_train_loss.to_bits());
        // The log holds every epoch once, with the straight run's losses.
        let losses = |sub: &str| -> Vec<String> {
            std::fs::read_to_string(dir.join(sub).join("log.csv"))
                .unwrap()
                .lines()
                .map(|l| l.rsplit_once(',').unwrap().0.to_string())
                .collect()
        };
        assert_eq!(losses("a"), losses("b"));
        assert_eq!(losses("b").len(), 5);
        // Another seed is another run: refused, naming the field.
        let mut other = epochs(4, "b", true);
        other.seed = 5;
        let err = train_decoder(&train, &val, &other).unwrap_err().to_string();
        assert!(err.contains("belongs to another run: `seed` is 4"), "{err}");
        // Fewer epochs than already trained: refused.
        let err = train_decoder(&train, &val, &epochs(3, "b", true))
            .unwrap_err()
            .to_string();
        assert!(err.contains("holds 4 epochs, more than the 3"), "{err}");
        // A corrupt file is an error, not a fresh start.
        let path = resume::resume_path(&dir.join("b").join("decoder-x"));
        std::fs::write(&path, b"not a safetensors file").unwrap();
        let err = train_decoder(&train, &val, &epochs(4, "b", true))
            .unwrap_err()
            .to_string();
        assert!(err.contains("decoder-x.resume.safetensors"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_diverging_training_is_an_error_naming_its_epoch() {
        // An absurd rate: the first updates overflow the weights, and the
        // losses stop being finite.
        let ds = sample(&SyntheticSource { class: 0 }, 30, 5, None).unwrap();
        let (train, val) = (ds.slice(0, 20), ds.slice(20, 30));
        let mut c = cfg();
        c.spec.decoder_lr = 1e30;
        let e = train_decoder(&train, &val, &c).unwrap_err().to_string();
        assert!(e.contains("decoder training diverged at epoch "), "{e}");
        assert!(e.contains("learning rate 1e30"), "{e}");
        let sets: Vec<Dataset> = (0..2)
            .map(|k| sample(&SyntheticSource { class: k }, 30, 2, None).unwrap())
            .collect();
        let train: Vec<Dataset> = sets.iter().map(|d| d.slice(0, 20)).collect();
        let val: Vec<Dataset> = sets.iter().map(|d| d.slice(20, 30)).collect();
        for recipe in [ClassifierRecipe::Thesis, ClassifierRecipe::Calibrated] {
            let mut c = cfg();
            c.spec.classifier_recipe = recipe;
            c.spec.classifier_early_stop = false;
            c.spec.classifier_lr = 1e30;
            let e = train_classifier(&train, &val, &c).unwrap_err().to_string();
            assert!(
                e.contains("classifier training diverged at epoch "),
                "{recipe:?}: {e}"
            );
        }
    }

    #[test]
    fn tiny_classifier_training_separates_two_worlds() {
        let sets: Vec<Dataset> = (0..2)
            .map(|c| sample(&SyntheticSource { class: c }, 30, 2, None).unwrap())
            .collect();
        let train: Vec<Dataset> = sets.iter().map(|d| d.slice(0, 20)).collect();
        let val: Vec<Dataset> = sets.iter().map(|d| d.slice(20, 30)).collect();
        let untrained = Classifier::new(2, &mut rng(4, 11)).unwrap();
        let (loss0, _) = classifier_eval(&untrained, &val).unwrap();
        let mut c = cfg();
        // A larger step than the thesis' 1e-3 so that 20 samples per class
        // separate within a few hundred steps; this tests the loop.
        c.spec.classifier_max_epochs = 40;
        c.spec.classifier_lr = 0.02;
        let (_, s) = train_classifier(&train, &val, &c).unwrap();
        assert!(s.final_val_loss < loss0, "{} vs {loss0}", s.final_val_loss);
        assert_eq!(s.val_accuracy, Some(1.0));
    }

    #[test]
    fn the_calibrated_recipe_returns_its_best_validation_epoch() {
        let sets: Vec<Dataset> = (0..2)
            .map(|c| sample(&SyntheticSource { class: c }, 30, 2, None).unwrap())
            .collect();
        let train: Vec<Dataset> = sets.iter().map(|d| d.slice(0, 20)).collect();
        let val: Vec<Dataset> = sets.iter().map(|d| d.slice(20, 30)).collect();
        let dir = std::env::temp_dir().join(format!("aifnav-calibrated-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut c = cfg();
        c.spec.classifier_recipe = ClassifierRecipe::Calibrated;
        c.spec.classifier_max_epochs = 8;
        c.csv = Some(dir.join("log.csv"));
        let (classifier, s) = train_classifier(&train, &val, &c).unwrap();
        // Every epoch runs (no stop at the first perfect one) ...
        assert_eq!(s.epochs, 8);
        let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
        let val_losses: Vec<f64> = log
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        assert_eq!(val_losses.len(), 8);
        // ... and the weights returned are those of the lowest validation
        // cross-entropy: evaluating them again gives that epoch's figure.
        let lowest = val_losses.iter().copied().fold(f64::INFINITY, f64::min);
        let (again, acc) = classifier_eval(&classifier, &val).unwrap();
        assert!((again - lowest).abs() < 1e-5, "{again} vs {lowest}");
        assert!((s.final_val_loss - again).abs() < 1e-5);
        assert_eq!(s.val_accuracy, Some(acc));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
