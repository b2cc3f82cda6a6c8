//! The robot models of `assets/robots/`, embedded in the library so that users need no file paths.

use crate::error::Result;
use crate::model::Robot;

/// `assets/robots/miro.urdf`.
pub const MIRO_URDF: &str = include_str!("../../../assets/robots/miro.urdf");

/// `assets/robots/tal_brabo.urdf` (generated from [`crate::dh::tal_brabo`]).
pub const TAL_BRABO_URDF: &str = include_str!("../../../assets/robots/tal_brabo.urdf");

/// `assets/robots/robobo.urdf`.
pub const ROBOBO_URDF: &str = include_str!("../../../assets/robots/robobo.urdf");

/// `assets/robots/quadrotor.urdf` (its parameters: [`crate::quadrotor::quadrotor_params`]).
pub const QUADROTOR_URDF: &str = include_str!("../../../assets/robots/quadrotor.urdf");

/// The MiRo model (see `assets/robots/README.md` for every number).
pub fn miro() -> Result<Robot> {
    Robot::from_urdf_str(MIRO_URDF, "assets/robots/miro.urdf")
}

/// The TAL BRABO 5-DOF arm (DH table A1 of seed 002); DH frame `i` is link `link_i`, joints
/// `joint_1` … `joint_5`; the end-effector frame is `link_5`.
pub fn tal_brabo() -> Result<Robot> {
    Robot::from_urdf_str(TAL_BRABO_URDF, "assets/robots/tal_brabo.urdf")
}

/// The Robobo model: differential drive, five front IR frames, pan-tilt smartphone camera.
pub fn robobo() -> Result<Robot> {
    Robot::from_urdf_str(ROBOBO_URDF, "assets/robots/robobo.urdf")
}

/// The quadrotor model (frames and geometry; physical parameters in the JSON sidecar).
pub fn quadrotor() -> Result<Robot> {
    Robot::from_urdf_str(QUADROTOR_URDF, "assets/robots/quadrotor.urdf")
}

/// Robobo link and joint names, and its wheel geometry.
pub mod robobo_names {
    /// Root link on the floor midway between the wheel contact points.
    pub const BASE: &str = "base_link";
    /// The five front IR sensor links, left to right (x along the beam).
    pub const IR_FRONT: [&str; 5] = ["ir_front_ll", "ir_front_l", "ir_front_c", "ir_front_r", "ir_front_rr"];
    /// Camera link (x along the optical axis).
    pub const CAMERA: &str = "camera";
    /// Camera optical frame (z forward, x right, y down).
    pub const CAMERA_OPTICAL: &str = "camera_optical";
    /// Pan joint (about +z, ±180°).
    pub const PAN: &str = "pan";
    /// Tilt joint (5°…105°; 90° = camera axis horizontal).
    pub const TILT: &str = "tilt";
    /// Wheel geometry.
    pub const DRIVE: crate::drive::DiffDrive = crate::drive::DiffDrive { wheel_radius: 0.032, track: 0.115 };
}

/// MiRo link and joint names that other crates use.
pub mod miro_names {
    /// Root link: on the floor midway between the wheel contact points, x forward, y left, z up.
    pub const BASE: &str = "base_link";
    /// Body link (fixed to the base with the −5° pitch).
    pub const BODY: &str = "body";
    /// Head link (child of the PITCH joint).
    pub const HEAD: &str = "head";
    /// Left eye camera link (x along the optical axis, y left, z up).
    pub const CAMERA_LEFT: &str = "camera_left";
    /// Right eye camera link (x along the optical axis, y left, z up).
    pub const CAMERA_RIGHT: &str = "camera_right";
    /// Left camera optical frame (z along the optical axis, x right, y down; OpenCV convention).
    pub const CAMERA_LEFT_OPTICAL: &str = "camera_left_optical";
    /// Right camera optical frame (z along the optical axis, x right, y down; OpenCV convention).
    pub const CAMERA_RIGHT_OPTICAL: &str = "camera_right_optical";
    /// Sonar link (x along the beam).
    pub const SONAR: &str = "sonar";
    /// Neck lift joint (8°…60°).
    pub const LIFT: &str = "lift";
    /// Neck yaw joint (−55°…55°).
    pub const YAW: &str = "yaw";
    /// Head pitch joint (−22°…8°).
    pub const PITCH: &str = "pitch";
    /// Left wheel joint (continuous, axis +y).
    pub const WHEEL_LEFT: &str = "wheel_left_joint";
    /// Right wheel joint (continuous, axis +y).
    pub const WHEEL_RIGHT: &str = "wheel_right_joint";
}
