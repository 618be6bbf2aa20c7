//! The agent's models from a bank of trained ones
//! ([`AgentModels::from_bank`]).

use aifnav_nn::model_bank::ModelBank;

use crate::agent::AgentModels;
use crate::error::Result;

impl AgentModels {
    /// Everything the free-energy agent needs from `bank`: its decoders
    /// (index = class), its classifier if it has one, and their area.
    pub fn from_bank(bank: &ModelBank) -> Result<Self> {
        Ok(AgentModels {
            decoders: bank.generative_models()?,
            classifier: bank.context_model(),
            area: bank.area()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::AgentError;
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
        let d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(class as u64)).unwrap();
        let n = d.params().num_elements();
        DecoderEntry {
            model: Arc::new(d),
            meta: new_meta(ModelKind::Decoder, vec![world(name, class)], n, summary()),
        }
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
