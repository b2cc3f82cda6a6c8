//! Scenes, sensors, the renderer and the task environments built on them (issue #7).
//!
//! - [`scene`]: TOML scene files (primitives, materials, lights, spawn regions, cameras, grids).
//! - [`texture`]: procedural materials (checker, noise, wood, brick).
//! - [`camera`]: pinhole + Brown–Conrady cameras and their ray tables.
//! - [`render`]: the fast tile-binned analytic ray caster (RGB + depth).
//! - [`world`]: parry shapes, collision queries and sweeps, the parry reference renderer.
//! - [`robot_body`]: URDF collision geometry and link poses as parry shapes and poses.
//! - [`miro`]: the MiRo environment (`miro-room`, `miro-arena`), stereo or depth observations.
//! - [`brabo`]: the BRABO table-top workspace camera images and grid geometry.
//! - [`sensors`]: laser range rows and IR proximity rays.
//! - [`record`]: trajectories, coverage, route plots and image dumps.

pub mod brabo;
pub mod camera;
pub mod error;
pub mod miro;
pub mod record;
pub mod render;
pub mod robot_body;
pub mod scene;
pub mod sensors;
pub mod texture;
pub mod world;

pub use camera::{CameraModel, Intrinsics, look_at};
pub use error::SimError;
pub use miro::{MiroConfig, MiroEnv, ObsMode};
/// A rigid 3-D pose (parry's isometry): the pose type of cameras, links and bodies.
pub use parry3d::math::Pose as Pose3;
pub use render::{DepthImage, RenderSettings, Renderer, RgbImage};
pub use scene::{Scene, SceneError};
pub use world::{Body, Pose2, World};
