//! The agent's models from a bank of trained ones
//! ([`AgentModels::from_bank`], [`AgentModels::from_bank_for_poses`],
//! [`Agent::from_bank`]), checked against the pose dimension the agent
//! infers.

use aifnav_nn::model_bank::ModelBank;

use crate::agent::{Agent, AgentModels};
use crate::config::AgentConfig;
use crate::error::{AgentError, Result};

impl AgentModels {
    /// Everything the free-energy agent needs from `bank`: its decoders
    /// (index = class), its classifier if it has one, and their area, for
    /// an agent of the bank's pose dimension ([`ModelBank::pose_dim`]).
    pub fn from_bank(bank: &ModelBank) -> Result<Self> {
        Ok(AgentModels {
            decoders: bank.generative_models()?,
            classifier: bank.context_model(),
            area: bank.area()?,
        })
    }

    /// [`Self::from_bank`] for an agent over `D`-coordinate poses: a bank
    /// whose decoders take another number of coordinates (or disagree) is an
    /// [`AgentError::Invalid`] naming both dimensions.
    pub fn from_bank_for_poses<const D: usize>(bank: &ModelBank) -> Result<Self> {
        let found = bank.pose_dim()?;
        if found != D {
            return Err(AgentError::Invalid(format!(
                "pose dimension mismatch: the model bank's decoders take \
                 {found}-coordinate poses, the agent infers {D}"
            )));
        }
        Self::from_bank(bank)
    }
}

impl<const D: usize> Agent<D> {
    /// The agent over `D`-coordinate poses on `bank` with `config`:
    /// [`AgentModels::from_bank_for_poses`], then [`Agent::for_poses`].
    pub fn from_bank(bank: &ModelBank, config: AgentConfig) -> Result<Self> {
        Self::for_poses(AgentModels::from_bank_for_poses::<D>(bank)?, config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_env::Area;
    use aifnav_nn::checkpoint::{self, ModelKind, TrainingSummary, WorldInfo, new_meta};
    use aifnav_nn::classifier::Classifier;
    use aifnav_nn::decoder::Decoder;
    use aifnav_nn::model_bank::{ClassifierEntry, DecoderEntry};
    use candle_core::{Device, Tensor};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::Arc;

    fn world(name: &str, class: usize) -> WorldInfo {
        WorldInfo {
            name: name.into(),
            class,
            area: Area {
                x: [-8.0, 8.0],
                y: [-8.0, 8.0],
            },
            fingerprint: "test".into(),
        }
    }

    fn summary() -> TrainingSummary {
        TrainingSummary::untrained(0)
    }

    fn decoder(name: &str, class: usize) -> DecoderEntry {
        decoder_of(name, class, 2)
    }

    fn decoder_of(name: &str, class: usize, pose_dim: usize) -> DecoderEntry {
        let mut rng = ChaCha8Rng::seed_from_u64(class as u64);
        let d = Decoder::with_pose_dim(pose_dim, &mut rng).unwrap();
        let n = d.params().num_elements();
        DecoderEntry {
            model: Arc::new(d),
            meta: new_meta(ModelKind::Decoder, vec![world(name, class)], n, summary())
                .with_pose_dim(pose_dim),
        }
    }

    /// The message of an [`AgentError::Invalid`], else a panic.
    fn invalid<T>(r: Result<T>) -> String {
        match r {
            Err(AgentError::Invalid(m)) => m,
            Err(e) => panic!("expected an invalid-argument error, got {e}"),
            Ok(_) => panic!("expected an error"),
        }
    }

    #[test]
    fn a_three_dof_bank_runs_agent_3_and_dimensions_are_checked() {
        let dir = std::env::temp_dir().join(format!("aifnav-bank3-{}", std::process::id()));
        let mut bank = ModelBank::new();
        bank.insert_decoder(decoder_of("room", 0, 3));
        assert_eq!(bank.pose_dim().unwrap(), 3);
        bank.save(&dir).unwrap();
        let loaded = ModelBank::load(&dir).unwrap();
        assert_eq!(loaded.pose_dim().unwrap(), 3);
        let models = AgentModels::from_bank_for_poses::<3>(&loaded).unwrap();
        assert_eq!(models.decoders[0].pose_dim(), 3);
        let mut agent = Agent::<3>::from_bank(&loaded, AgentConfig::global()).unwrap();
        agent.reset([0.0, 0.0, 1.0]).unwrap();
        // Asked for the other dimension: an error naming both, not a panic.
        let m = invalid(AgentModels::from_bank_for_poses::<2>(&loaded));
        assert!(
            m.contains("pose dimension") && m.contains("3-coordinate") && m.contains("infers 2"),
            "{m}"
        );
        let m = invalid(Agent::<2>::for_poses(models, AgentConfig::default()));
        assert!(m.contains("3-coordinate") && m.contains("infers 2"), "{m}");
        // A 2-DoF bank where D = 3 is asked.
        let mut two = ModelBank::new();
        two.insert_decoder(decoder("squares", 0));
        assert_eq!(two.pose_dim().unwrap(), 2);
        let m = invalid(Agent::<3>::from_bank(&two, AgentConfig::global()));
        assert!(m.contains("2-coordinate") && m.contains("infers 3"), "{m}");
        let m = invalid(Agent::<3>::for_poses(
            AgentModels::from_bank(&two).unwrap(),
            AgentConfig::global(),
        ));
        assert!(m.contains("2-coordinate") && m.contains("infers 3"), "{m}");
        // Decoders that disagree: in memory and in a saved bank.
        two.insert_decoder(decoder_of("room", 1, 3));
        let m = invalid(two.pose_dim());
        assert!(
            m.contains("`squares` takes 2-coordinate") && m.contains("`room` 3"),
            "{m}"
        );
        assert!(AgentModels::from_bank_for_poses::<3>(&two).is_err());
        two.save(&dir).unwrap();
        match ModelBank::load(&dir) {
            Err(AgentError::File { path, message }) => {
                assert!(path.ends_with("bank.json"), "{path}");
                assert!(message.contains("pose dimension mismatch"), "{message}");
                assert!(message.contains('2') && message.contains('3'), "{message}");
            }
            other => panic!("expected a file error, got {other:?}"),
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bank_round_trip_and_agent_models() {
        let dir = std::env::temp_dir().join(format!("aifnav-bank-{}", std::process::id()));
        let mut bank = ModelBank::new();
        // Inserted out of order: slots follow the class index.
        bank.insert_decoder(decoder("circles", 1));
        assert!(bank.save(&dir).is_err(), "class 0 is missing");
        bank.insert_decoder(decoder("squares", 0));
        let c = Classifier::new(2, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let n = c.params().num_elements();
        bank.set_classifier(ClassifierEntry {
            model: Arc::new(c),
            meta: new_meta(
                ModelKind::Classifier,
                vec![world("squares", 0), world("circles", 1)],
                n,
                summary(),
            ),
        });
        bank.save(&dir).unwrap();
        let loaded = ModelBank::load(&dir).unwrap();
        let models = AgentModels::from_bank(&loaded).unwrap();
        assert_eq!(models.decoders.len(), 2);
        assert_eq!(models.area, bank.area().unwrap());
        let mu = Tensor::new(&[[0.5f32, 0.5]], &Device::Cpu).unwrap();
        for (a, b) in models
            .decoders
            .iter()
            .zip(bank.generative_models().unwrap())
        {
            let (x, y) = (a.predict(&mu).unwrap(), b.predict(&mu).unwrap());
            assert_eq!(
                x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                y.flatten_all().unwrap().to_vec1::<f32>().unwrap()
            );
        }
        assert_eq!(models.classifier.unwrap().num_classes(), 2);
        // A classifier whose classes differ from the decoders' worlds.
        let (cls, mut meta) = checkpoint::load_classifier(&dir.join("classifier")).unwrap();
        meta.worlds.swap(0, 1);
        checkpoint::save_classifier(&dir.join("classifier"), &cls, &meta).unwrap();
        match ModelBank::load(&dir) {
            Err(AgentError::File { path, .. }) => assert!(path.ends_with("classifier.json")),
            other => panic!("expected a file error, got {other:?}"),
        }
        std::fs::write(ModelBank::index_path(&dir), "[]").unwrap();
        assert!(matches!(
            ModelBank::load(&dir),
            Err(AgentError::File { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
