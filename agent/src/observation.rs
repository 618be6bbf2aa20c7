//! What the agent is given each step: an [`ObservedImage`] (a camera frame or
//! a prepared tensor) and, for navigation, a [`Goal`] image.

use aifnav_env::Frame;
use candle_core::{DType, Device, Tensor};

use crate::error::{AgentError, Result};

/// An observation: a camera frame (8-bit HWC) or a prepared float CHW tensor
/// in `[0, 1]`, `(C, H, W)` or `(1, C, H, W)`.
#[derive(Debug, Clone, Copy)]
pub enum ObservedImage<'a> {
    /// A camera frame, converted by [`Frame::write_chw_f32`].
    Frame(&'a Frame),
    /// A CHW tensor.
    Tensor(&'a Tensor),
}

impl<'a> From<&'a Frame> for ObservedImage<'a> {
    fn from(f: &'a Frame) -> Self {
        ObservedImage::Frame(f)
    }
}

impl<'a> From<&'a Tensor> for ObservedImage<'a> {
    fn from(t: &'a Tensor) -> Self {
        ObservedImage::Tensor(t)
    }
}

impl ObservedImage<'_> {
    /// The observation as a finite `(1, C, H, W)` f32 tensor.
    pub fn to_tensor(&self) -> Result<Tensor> {
        match *self {
            ObservedImage::Frame(f) => {
                let mut buf = vec![0f32; 3 * f.width() * f.height()];
                f.write_chw_f32(&mut buf);
                Ok(Tensor::from_vec(
                    buf,
                    (1, 3, f.height(), f.width()),
                    &Device::Cpu,
                )?)
            }
            ObservedImage::Tensor(t) => {
                let t = match t.rank() {
                    3 => t.unsqueeze(0)?,
                    4 if t.dim(0)? == 1 => t.clone(),
                    _ => {
                        return Err(AgentError::Invalid(format!(
                            "an observation tensor must be (C, H, W) or (1, C, H, W), got {:?}",
                            t.dims()
                        )));
                    }
                };
                if !t.dtype().is_float() {
                    return Err(AgentError::Invalid(format!(
                        "an observation tensor must be float in [0, 1], got {:?}",
                        t.dtype()
                    )));
                }
                let t = t.to_dtype(DType::F32)?;
                let finite = t
                    .flatten_all()?
                    .to_vec1::<f32>()?
                    .iter()
                    .all(|v| v.is_finite());
                if !finite {
                    return Err(AgentError::Invalid(
                        "observation has non-finite values".into(),
                    ));
                }
                Ok(t)
            }
        }
    }
}

/// A goal image (the attractor `o_goal` of eq. 5), prepared once per run.
#[derive(Debug, Clone)]
pub struct Goal {
    image: Tensor,
}

impl Goal {
    /// A goal from a camera frame or CHW tensor (see [`ObservedImage`]).
    pub fn new<'a>(obs: impl Into<ObservedImage<'a>>) -> Result<Self> {
        Ok(Self {
            image: obs.into().to_tensor()?,
        })
    }

    /// The goal as a `(1, C, H, W)` f32 tensor.
    pub fn image(&self) -> &Tensor {
        &self.image
    }
}

/// A `(1, C, H, W)` (or `(C, H, W)`) prediction in `[0, 1]` as an 8-bit
/// camera frame, the form observations come in (values outside `[0, 1]`
/// are clamped by the conversion).
pub fn prediction_frame(t: &Tensor) -> Result<Frame> {
    let t = if t.rank() == 4 {
        t.squeeze(0)?
    } else {
        t.clone()
    };
    let (_, h, w) = t.dims3()?;
    let v = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    Frame::from_chw_f32(w, h, &v).ok_or_else(|| {
        AgentError::Invalid(format!(
            "a prediction of shape {:?} is not a 3-channel image",
            t.dims()
        ))
    })
}
