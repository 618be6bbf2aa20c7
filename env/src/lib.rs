//! # aifnav-env
//!
//! The simulated world of aifnav: an arena of flat-coloured boxes and
//! cylinders held in a [rapier3d] world, a robot whose pose is teleported (as
//! in the thesis), an 80x80 RGB camera, and Gymnasium-style `reset`/`step`.
//!
//! Data flow: world file ([`world`]) -> rapier scene ([`scene`]) -> camera
//! ([`camera`]) -> renderer ([`render`]) -> observation ([`frame`]).

pub mod action;
pub mod camera;
pub mod config;
pub mod env;
pub mod error;
pub mod frame;
pub mod pose;
pub mod render;
pub mod scene;
pub mod vector;
pub mod world;

pub use action::{Action, ActionMode};
pub use camera::Camera;
pub use env::{
    DEFAULT_HEADING_TOLERANCE, Env, EnvBuilder, EnvConfig, Info, Observation, ResetOptions, Step,
    Task, Transition, heading_error,
};
pub use error::{EnvError, PoseError, WorldError};
pub use frame::Frame;
pub use pose::{Area, Pose};
pub use render::{RenderQuality, Renderer};
pub use scene::{Move, Scene, SceneObject};
pub use vector::VectorEnv;
pub use world::{CameraSpec, HeadingSampling, ObjectSpec, Shape, World, WorldFormat, WorldSpec};
