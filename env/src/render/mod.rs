//! The camera renderer: what the robot's [`crate::camera::Camera`] sees.
//!
//! - [`renderer`]: the public face, [`Renderer`] and its [`RenderQuality`]s.
//! - [`polyhedron`]: convex polyhedra, plane clipping (build time, f64).
//! - [`model`]: the scene's colliders as convex meshes, ground-clipped and
//!   trimmed where they interpenetrate (the static visibility rule).
//! - [`coverage`]: exact area coverage by signed-area accumulation.
//! - [`raster`]: the per-frame analytic rasteriser (`Fast`, `Default`) and
//!   its per-pixel depth test; [`span`]: its vectorised compositing kernel.
//! - [`filter`]: the filter that matches the thesis' bilinear pipeline.
//! - [`reference`](mod@reference): supersampled rapier ray casting (`Reference`).
//! - [`cpu`]: run-time choice of AVX2 / AVX-512 copies of the hot loops.

pub mod coverage;
pub mod cpu;
pub mod filter;
pub mod model;
pub mod polyhedron;
pub mod raster;
pub mod raster_pool;
pub mod reference;
pub mod renderer;
pub mod span;

pub use renderer::{RenderQuality, Renderer};

#[cfg(test)]
mod tests;
