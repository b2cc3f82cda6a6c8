//! URDF kinematic trees, forward and inverse kinematics and motion models.
//!
//! - [`Robot`] is a kinematic tree loaded from URDF ([`Robot::from_urdf_file`], [`Robot::from_urdf_str`]);
//!   [`Robot::forward_kinematics`] gives every URDF link frame in the root link's frame as a
//!   [`glam::DAffine3`]; [`Robot::jacobian`] the geometric Jacobian of a link.
//! - [`assets`] embeds the robot models of `assets/robots/` (MiRo, TAL BRABO, quadrotor, Robobo).
//! - [`drive`] integrates differential-drive motion exactly over a control period.
//! - [`dh`] builds URDFs from standard DH tables (TAL BRABO); [`ik`] solves inverse kinematics.
//! - [`quadrotor`] holds quadrotor parameters and motion primitives; [`trajectory`] times joint paths.

pub mod assets;
pub mod dh;
pub mod drive;
pub mod error;
pub mod ik;
pub mod model;
pub mod quadrotor;
pub mod trajectory;
pub mod urdf;

pub use drive::Pose2;
pub use error::{Result, RobotError};
pub use ik::{IkOptions, IkSolution, IkTarget};
pub use model::{
    Geometry, Inertial, Jacobian, Joint, JointKind, JointLimits, Link, Mimic, Pose, Robot, Shape,
    mat3_to_rpy, pose_from_xyz_rpy, rotation_error, rpy_to_mat3,
};
