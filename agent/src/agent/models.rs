//! The models an agent runs on: a decoder per context and the classifier.

use std::sync::Arc;

use aifnav_env::Area;
use aifnav_nn::models::{ContextModel, GenerativeModel};

/// The models an agent runs on.
#[derive(Clone)]
pub struct AgentModels {
    /// One generative model per context class (index = class).
    pub decoders: Vec<Arc<dyn GenerativeModel>>,
    /// The context classifier (eq. 9); `None` keeps
    /// [`crate::AgentConfig::initial_context`] fixed.
    pub classifier: Option<Arc<dyn ContextModel>>,
    /// The area the normalised coordinates span.
    pub area: Area,
}

impl AgentModels {
    /// A single decoder without a classifier.
    pub fn single(decoder: Arc<dyn GenerativeModel>, area: Area) -> Self {
        Self {
            decoders: vec![decoder],
            classifier: None,
            area,
        }
    }
}

impl std::fmt::Debug for AgentModels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AgentModels")
            .field("decoders", &self.decoders.len())
            .field(
                "classifier",
                &self.classifier.as_ref().map(|c| c.num_classes()),
            )
            .field("area", &self.area)
            .finish()
    }
}
