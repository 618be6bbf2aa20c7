//! The robot camera and its renderer (placeholder interface: the real
//! renderer replaces this file).

use serde::{Deserialize, Serialize};

use crate::frame::Frame;
use crate::pose::Pose;
use crate::scene::Scene;

/// How frames are rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RenderQuality {
    /// One sample per pixel, no anti-aliasing.
    Fast,
    /// Anti-aliased like the thesis' bilinear downsampling (the default).
    #[default]
    Default,
    /// Brute-force supersampled ray casting through rapier (slow; for tests).
    Reference,
}

/// Renders what the camera of a robot sees.
#[derive(Debug)]
pub struct Renderer {
    quality: RenderQuality,
    size: [usize; 2],
}

impl Renderer {
    /// Builds the renderer's acceleration structures from the scene's colliders.
    pub fn new(scene: &Scene, quality: RenderQuality) -> Renderer {
        let px = scene.world().camera().output_px;
        Renderer {
            quality,
            size: [px[0] as usize, px[1] as usize],
        }
    }

    /// The quality this renderer was built with.
    pub fn quality(&self) -> RenderQuality {
        self.quality
    }

    /// `(width, height)` of the frames it renders.
    pub fn size(&self) -> [usize; 2] {
        self.size
    }

    /// A new frame of the right size.
    pub fn new_frame(&self) -> Frame {
        Frame::new(self.size[0], self.size[1])
    }

    /// Renders the view of a robot standing at `pose` into `out`.
    pub fn render(&mut self, scene: &Scene, pose: &Pose, out: &mut Frame) {
        let _ = pose;
        let bg = scene.world().spec().background_rgb;
        for px in out.as_bytes_mut().chunks_exact_mut(3) {
            px.copy_from_slice(&bg);
        }
    }
}
