//! The interfaces the inference code uses to talk to the learned models:
//! a generative model g(mu) (pose belief -> predicted image) and a context
//! model c(o) (image -> world-class logits, thesis eq. 9).

use candle_core::Tensor;

use crate::error::Result;
use crate::jacobian_pass::JacobianPrecision;

/// A differentiable map from normalised pose beliefs to images.
///
/// Beliefs are `(K, 2)` f32 tensors in normalised coordinates (`[0, 1]^2`
/// over the world's area, the thesis' `(p + 8) / 16`), one row per
/// hypothesis; images are `(K, C, H, W)` f32 tensors in `[0, 1]`-ish
/// intensity (the decoder's ReLU output is not clipped).
pub trait GenerativeModel: Send + Sync {
    /// `[C, H, W]` of the predicted images.
    fn image_shape(&self) -> [usize; 3];

    /// g(mu): `(K, 2)` -> `(K, C, H, W)`.
    fn predict(&self, mu: &Tensor) -> Result<Tensor>;

    /// The exact vector-Jacobian product `J(mu)^T e` for every hypothesis:
    /// `mu (K, 2)`, `e (K, C, H, W)` -> `(K, 2)`, summed over all pixels.
    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor>;

    /// g(mu) and the full Jacobian: `(K, C, H, W)` and `(K, C*H*W, 2)`.
    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)>;

    /// This model computing [`Self::jacobian`] at `precision`, if it has
    /// such a choice (the decoder does; `None`: it has one way only).
    fn with_jacobian_precision(
        &self,
        precision: JacobianPrecision,
    ) -> Option<std::sync::Arc<dyn GenerativeModel>> {
        let _ = precision;
        None
    }
}

/// A classifier of observations into world classes (thesis eq. 9).
pub trait ContextModel: Send + Sync {
    /// Number of classes.
    fn num_classes(&self) -> usize;

    /// Raw logits: images `(K, C, H, W)` in `[0, 1]` -> `(K, num_classes)`.
    fn logits(&self, images: &Tensor) -> Result<Tensor>;
}
