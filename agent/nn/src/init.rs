//! Named parameter sets and PyTorch-default weight initialisation from the
//! project's own seeded RNG (candle's CPU RNG cannot be seeded).

use std::collections::HashMap;

use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};

/// An ordered list of named trainable tensors (`"fc1.weight"`, ...).
#[derive(Debug, Clone)]
pub struct ParamSet {
    entries: Vec<(String, Var)>,
}

impl ParamSet {
    /// Parameters from `(name, shape, fan_in)` triples, every one uniform in
    /// `[-1/sqrt(fan_in), 1/sqrt(fan_in))`: PyTorch's default for Linear,
    /// Conv2d and ConvTranspose2d (kaiming-uniform with `a = sqrt(5)` for
    /// weights, the same bound for biases), drawn in order from `rng`.
    pub fn pytorch_default(
        specs: &[(String, Vec<usize>, usize)],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut entries = Vec::with_capacity(specs.len());
        for (name, dims, fan_in) in specs {
            let bound = 1.0 / (*fan_in as f32).sqrt();
            let n: usize = dims.iter().product();
            let v: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
            let t = Tensor::from_vec(v, dims.as_slice(), &Device::Cpu)?;
            entries.push((name.clone(), Var::from_tensor(&t)?));
        }
        Ok(Self { entries })
    }

    /// The variables, in order.
    pub fn vars(&self) -> Vec<Var> {
        self.entries.iter().map(|(_, v)| v.clone()).collect()
    }

    /// The names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// The tracked tensors (for a training forward pass).
    pub fn tensors(&self) -> Vec<Tensor> {
        self.entries
            .iter()
            .map(|(_, v)| v.as_tensor().clone())
            .collect()
    }

    /// Detached views of the tensors (no autograd graph; shares storage).
    pub fn detached(&self) -> Vec<Tensor> {
        self.entries
            .iter()
            .map(|(_, v)| v.as_detached_tensor())
            .collect()
    }

    /// Total number of scalar parameters.
    pub fn num_elements(&self) -> usize {
        self.entries.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// The tensors keyed by name (for safetensors).
    pub fn to_map(&self) -> HashMap<String, Tensor> {
        self.entries
            .iter()
            .map(|(n, v)| (n.clone(), v.as_detached_tensor()))
            .collect()
    }

    /// Overwrites every parameter from `map`, which must hold exactly these
    /// names with these shapes as f32; `path` names the file in errors.
    pub fn load_map(&self, map: &HashMap<String, Tensor>, path: &str) -> Result<()> {
        let file_err = |message: String| AgentError::File {
            path: path.to_string(),
            message,
        };
        for (name, var) in &self.entries {
            let t = map
                .get(name)
                .ok_or_else(|| file_err(format!("missing tensor `{name}`")))?;
            if t.dims() != var.dims() {
                return Err(file_err(format!(
                    "tensor `{name}` has shape {:?}, expected {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
            if t.dtype() != candle_core::DType::F32 {
                return Err(file_err(format!(
                    "tensor `{name}` is {:?}, expected f32",
                    t.dtype()
                )));
            }
            var.set(t)?;
            crate::param_epoch::bump();
        }
        if let Some(extra) = map
            .keys()
            .find(|k| !self.entries.iter().any(|(n, _)| n == *k))
        {
            return Err(file_err(format!("unexpected tensor `{extra}`")));
        }
        Ok(())
    }
}
