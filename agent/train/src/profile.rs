//! What the training profiles stand for: the thesis' sizes, a quick one for
//! the ~15-minute reproduction, an accurate one for a new world's bank, and
//! a tiny one for tests. The names
//! ([`Profile`]) are `aifnav-nn`'s, which records them in checkpoints, and
//! are re-exported here; their numbers ([`ProfileSpec`]) live with the
//! training, reached by [`ProfileSpecs::spec`].

pub use aifnav_nn::profile::{ClassifierRecipe, Profile};
use serde::{Deserialize, Serialize};

/// The numbers a profile stands for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfileSpec {
    /// Samples rendered per world.
    pub samples_per_world: usize,
    /// Of which used for training (the rest validates).
    pub train_per_world: usize,
    /// Decoder epochs.
    pub decoder_epochs: usize,
    /// Maximum classifier epochs (stops early at 100% validation accuracy).
    pub classifier_max_epochs: usize,
    /// Mini-batch size (the original code used 100).
    pub batch: usize,
    /// Decoder Adam learning rate.
    pub decoder_lr: f64,
    /// StepLR period in epochs.
    pub lr_step: usize,
    /// StepLR factor.
    pub lr_gamma: f64,
    /// Final decoder epochs whose rate decays along a half cosine from its
    /// StepLR value to 0, per mini-batch ([`crate::optim::AnnealedStepLr`]);
    /// 0 (every profile): the thesis' StepLR throughout.
    #[serde(default)]
    pub decoder_anneal_epochs: usize,
    /// Classifier SGD learning rate.
    pub classifier_lr: f64,
    /// Classifier SGD momentum.
    pub classifier_momentum: f64,
    /// Stop classifier training at the first epoch with 100% validation
    /// accuracy (the thesis' rule, under [`ClassifierRecipe::Thesis`]);
    /// `false` runs all its epochs.
    pub classifier_early_stop: bool,
    /// How the classifier is trained.
    #[serde(default)]
    pub classifier_recipe: ClassifierRecipe,
}

impl ProfileSpec {
    /// The spec with `epochs` decoder epochs; an anneal longer than that is
    /// shortened to the whole run.
    pub fn with_decoder_epochs(self, epochs: usize) -> Self {
        Self {
            decoder_epochs: epochs,
            decoder_anneal_epochs: self.decoder_anneal_epochs.min(epochs),
            ..self
        }
    }
}

/// The numbers of each [`Profile`]: `Profile::Quick.spec()`.
pub trait ProfileSpecs {
    /// The numbers of this profile.
    fn spec(self) -> ProfileSpec;
}

impl ProfileSpecs for Profile {
    fn spec(self) -> ProfileSpec {
        let thesis = ProfileSpec {
            samples_per_world: 10_000,
            train_per_world: 7_000,
            decoder_epochs: 200,
            classifier_max_epochs: 50,
            batch: 100,
            decoder_lr: 1e-3,
            lr_step: 20,
            lr_gamma: 0.95,
            decoder_anneal_epochs: 0,
            classifier_lr: 1e-3,
            classifier_momentum: 0.9,
            classifier_early_stop: true,
            classifier_recipe: ClassifierRecipe::Thesis,
        };
        match self {
            Profile::Thesis => thesis,
            // 735 decoder steps (a separate PyTorch implementation passed the
            // thesis' 0.0069 after ~700; docs/thesis.md, 'Method'): ~3-5 min
            // per decoder on 2 cores.
            // The anneal: held-out bias floor median 0.067 -> 0.038 m, 74% ->
            // 88% within 0.10 m (`examples/bias_floor.rs`, docs/results/annealed).
            Profile::Quick => ProfileSpec {
                samples_per_world: 3_000,
                train_per_world: 2_100,
                decoder_epochs: 35,
                classifier_max_epochs: 15,
                decoder_anneal_epochs: 15,
                // squares/circles/stripes, 500 new frames each: 100% test
                // accuracy, ECE 0.000, where the thesis' recipe reaches 55%
                // with ECE 0.153 (`examples/classifier_recipe.rs`,
                // docs/results/classifier-recipe).
                classifier_recipe: ClassifierRecipe::Calibrated,
                ..thesis
            },
            // A new world's bank to centimetres: squares at the thesis'
            // data size, 40 epochs (15 annealed): 200 global runs (K = 32,
            // 20 steps) all within 0.10 m, median 0.013 m, at its bias
            // floor; 826 s of training on 2 AVX2 cores; a busy world of our
            // own 99.5%, 0.015 m; a low-contrast one only 26%, 0.34 m
            // (docs/results/training-recipe). 2,800 Adam steps against the
            // quick profile's 735 and the thesis' 14,000.
            Profile::Accurate => ProfileSpec {
                decoder_epochs: 40,
                decoder_anneal_epochs: 15,
                classifier_max_epochs: 15,
                classifier_recipe: ClassifierRecipe::Calibrated,
                ..thesis
            },
            Profile::Tiny => ProfileSpec {
                samples_per_world: 60,
                train_per_world: 40,
                decoder_epochs: 12,
                classifier_max_epochs: 10,
                batch: 10,
                ..thesis
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thesis_keeps_its_schedule_and_anneals_fit_their_runs() {
        // The thesis profile is the thesis' StepLR, untouched.
        let t = Profile::Thesis.spec();
        assert_eq!(t.decoder_anneal_epochs, 0);
        assert_eq!((t.decoder_lr, t.lr_step, t.lr_gamma), (1e-3, 20, 0.95));
        for p in Profile::ALL {
            let s = p.spec();
            assert!(s.decoder_anneal_epochs <= s.decoder_epochs, "{p}");
            assert_eq!(Profile::parse(p.name()).unwrap(), p);
        }
        assert_eq!(Profile::Quick.spec().decoder_anneal_epochs, 15);
        // The thesis keeps its classifier recipe; the quick profile trains
        // the calibrated one.
        assert_eq!(t.classifier_recipe, ClassifierRecipe::Thesis);
        assert_eq!(
            Profile::Quick.spec().classifier_recipe,
            ClassifierRecipe::Calibrated
        );
        // Fewer epochs than the anneal: the whole run anneals.
        let short = Profile::Quick.spec().with_decoder_epochs(5);
        assert_eq!((short.decoder_epochs, short.decoder_anneal_epochs), (5, 5));
        let long = Profile::Quick.spec().with_decoder_epochs(50);
        assert_eq!((long.decoder_epochs, long.decoder_anneal_epochs), (50, 15));
        assert!(Profile::parse("nope").is_err());
    }

    #[test]
    fn the_accurate_profile_is_the_thesis_data_with_forty_annealed_epochs() {
        let (a, t) = (Profile::Accurate.spec(), Profile::Thesis.spec());
        assert_eq!((a.samples_per_world, a.train_per_world), (10_000, 7_000));
        assert_eq!((a.decoder_epochs, a.decoder_anneal_epochs), (40, 15));
        assert_eq!(
            (a.batch, a.decoder_lr, a.lr_step),
            (t.batch, t.decoder_lr, t.lr_step)
        );
        assert_eq!(a.classifier_recipe, ClassifierRecipe::Calibrated);
    }
}
