//! The interfaces the inference code uses to talk to the learned models:
//! a generative model g(mu) (pose belief -> predicted image) and a context
//! model c(o) (image -> world-class logits, thesis eq. 9).

use candle_core::Tensor;

use crate::error::Result;
use crate::jacobian_pass::JacobianPrecision;

/// A differentiable map from normalised pose beliefs to images.
///
/// A pose has `D = ` [`Self::pose_dim`] coordinates: 2 `(x, y)`, or 3
/// `(x, y, heading)`. Beliefs come in *encoded*, as `(K, W)` f32 tensors,
/// one row per hypothesis ([`crate::pose_input`]): `W = 2`, the normalised
/// position (`[0, 1]^2` over the world's area, the thesis' `(p + 8) / 16`),
/// for `D = 2`; `W = 4`, `(u, v, cos h, sin h)`, for `D = 3`. Derivatives
/// ([`Self::vjp`], [`Self::jacobian`]) are with respect to the `D` pose
/// coordinates (the heading's through `(cos h, sin h)`). Images are
/// `(K, C, H, W)` f32 tensors in `[0, 1]`-ish intensity (the decoder's ReLU
/// output is not clipped).
pub trait GenerativeModel: Send + Sync {
    /// `[C, H, W]` of the predicted images.
    fn image_shape(&self) -> [usize; 3];

    /// `D`, the number of pose coordinates (2 unless the model says 3).
    fn pose_dim(&self) -> usize {
        crate::pose_input::POSITION_ONLY
    }

    /// g(mu): `(K, W)` -> `(K, C, H, W)`.
    fn predict(&self, mu: &Tensor) -> Result<Tensor>;

    /// The exact vector-Jacobian product `J(mu)^T e` for every hypothesis:
    /// `mu (K, W)`, `e (K, C, H, W)` -> `(K, D)`, summed over all pixels.
    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor>;

    /// g(mu) and the full pose Jacobian: `(K, C, H, W)` and `(K, C*H*W, D)`.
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
