//! The renderer's public face: [`Renderer`] draws what the robot's
//! [`Camera`] sees at a pose in one of three [`RenderQuality`]s, with the
//! machinery of its sibling modules.

use serde::{Deserialize, Serialize};

use super::filter::PipelineFilter;
use super::model::SceneModel;
use super::raster_pool::with_raster;
use super::reference;
use crate::camera::Camera;
use crate::frame::Frame;
use crate::pose::Pose;
use crate::scene::Scene;
use crate::world::CameraSpec;

/// How frames are rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RenderQuality {
    /// One sample per output-pixel centre, no anti-aliasing.
    Fast,
    /// Exact area coverage per output pixel plus the small filter that
    /// makes it match the thesis' bilinear downsampling (the default).
    #[default]
    Default,
    /// Brute force: 16x16 rays per output pixel through rapier's query
    /// pipeline, then the same filter as `Default` (slow; for tests).
    Reference,
}

/// Renders what the camera of a robot sees.
///
/// `Fast` and `Default` draw from a static copy of the scene's colliders
/// taken in [`Renderer::new`]; use the renderer with the scene it was built
/// from (only the robot moves). `Reference` casts rays into the scene passed
/// to [`Renderer::render`].
#[derive(Debug)]
pub struct Renderer {
    quality: RenderQuality,
    size: [usize; 2],
    spec: CameraSpec,
    ground: [f32; 3],
    background: [f32; 3],
    model: SceneModel,
    filter: PipelineFilter,
}

impl Renderer {
    /// Builds the renderer's static scene (convex meshes clipped to the
    /// ground and trimmed where objects interpenetrate) from the scene's
    /// rapier colliders.
    pub fn new(scene: &Scene, quality: RenderQuality) -> Renderer {
        let spec = *scene.world().camera();
        let size = [spec.output_px[0] as usize, spec.output_px[1] as usize];
        let rgb = |c: [u8; 3]| [c[0] as f32, c[1] as f32, c[2] as f32];
        let model = SceneModel::new(scene);
        Renderer {
            quality,
            size,
            spec,
            ground: rgb(scene.world().spec().ground_rgb),
            background: rgb(scene.world().spec().background_rgb),
            model,
            filter: PipelineFilter::from_spec(&spec),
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

    /// The downsampling filter `Default` and `Reference` apply.
    pub fn filter(&self) -> PipelineFilter {
        self.filter
    }

    /// The visibility decisions taken when the static scene was built (one
    /// line each; see [`super::model`]).
    pub fn visibility_decisions(&self) -> &[String] {
        &self.model.decisions
    }

    /// The meshes `Fast`/`Default` draw at `pose`, in drawing order, as
    /// `(scene object index, piece)` (diagnostics).
    pub fn draw_order(&mut self, pose: &Pose) -> Vec<(usize, usize)> {
        let cam = self.camera(pose);
        let [w, h] = self.size;
        with_raster(w, h, self.model.max_verts, |r| {
            r.draw_order(&self.model, &cam)
        })
    }

    /// The camera of a robot at `pose`.
    pub fn camera(&self, pose: &Pose) -> Camera {
        Camera::new(&self.spec, pose)
    }

    /// Renders the view of a robot standing at `pose` into `out`. A frame of
    /// another size is resized first (the only allocation; none per frame
    /// with a frame from [`Renderer::new_frame`]). A non-finite pose gives a
    /// frame of the background colour.
    pub fn render(&mut self, scene: &Scene, pose: &Pose, out: &mut Frame) {
        if out.width() != self.size[0] || out.height() != self.size[1] {
            *out = self.new_frame();
        }
        let cam = self.camera(pose);
        if !pose.is_finite() {
            let bg = self.background.map(|v| v as u8);
            for px in out.as_bytes_mut().chunks_exact_mut(3) {
                px.copy_from_slice(&bg);
            }
            return;
        }
        let colours = (self.ground, self.background);
        let [w, h] = self.size;
        with_raster(w, h, self.model.max_verts, |raster| match self.quality {
            RenderQuality::Fast => raster.render(&self.model, &cam, colours, None, out),
            RenderQuality::Default => {
                raster.render(&self.model, &cam, colours, Some(&self.filter), out)
            }
            RenderQuality::Reference => {
                reference::render(scene, &cam, colours, &self.filter, raster.image_mut(), out)
            }
        })
    }
}
