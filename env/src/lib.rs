//! # aifnav-env
//!
//! The simulated world of aifnav: an arena of flat-coloured boxes and
//! cylinders held in a [rapier3d] world, a robot whose pose is teleported (as
//! in the thesis), an 80x80 RGB camera, and Gymnasium-style `reset`/`step`.
//!
//! Data flow: world file ([`world`]) -> rapier scene ([`scene`]) -> camera
//! ([`camera`]) -> observation ([`frame`]).

pub mod camera;
pub mod error;
pub mod frame;
pub mod pose;
pub mod scene;
pub mod world;

pub use camera::{RenderQuality, Renderer};
pub use error::{EnvError, PoseError, WorldError};
pub use frame::Frame;
pub use pose::{Area, Pose};
pub use scene::{Move, Scene, SceneObject};
pub use world::{CameraSpec, ObjectSpec, Shape, World, WorldFormat, WorldSpec};
