//! Differential-drive kinematics integrated exactly over a control period (constant v, ω: a circular arc).

use crate::error::{Result, RobotError};
use crate::model::{Geometry, Robot};

/// Planar pose of a mobile base: position in metres, heading in radians (x forward, y left, yaw about +z).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose2 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad), counter-clockwise from +x; kept in (−π, π].
    pub yaw: f64,
}

impl Pose2 {
    /// A pose.
    pub fn new(x: f64, y: f64, yaw: f64) -> Pose2 {
        Pose2 { x, y, yaw }
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// sin(u)/u, accurate near 0.
fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        let u2 = u * u;
        1.0 - u2 / 6.0 + u2 * u2 / 120.0
    } else {
        u.sin() / u
    }
}

/// Exact pose after driving at linear speed `v` (m/s) and yaw rate `omega` (rad/s) for `dt` seconds.
///
/// The base follows a circular arc (a straight line when `omega` = 0, a turn in place when `v` = 0):
/// the chord has length `v·dt·sinc(ω·dt/2)` and points along `yaw + ω·dt/2`.
pub fn integrate(pose: Pose2, v: f64, omega: f64, dt: f64) -> Pose2 {
    let dtheta = omega * dt;
    let chord = v * dt * sinc(0.5 * dtheta);
    let dir = pose.yaw + 0.5 * dtheta;
    Pose2 { x: pose.x + chord * dir.cos(), y: pose.y + chord * dir.sin(), yaw: wrap_angle(pose.yaw + dtheta) }
}

/// Wheel geometry of a differential-drive base.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DiffDrive {
    /// Wheel radius (m).
    pub wheel_radius: f64,
    /// Distance between the wheel contact points (m).
    pub track: f64,
}

impl DiffDrive {
    /// MiRo: wheel radius 0.045 m, track 0.164 m (see `assets/robots/README.md`).
    pub const MIRO: DiffDrive = DiffDrive { wheel_radius: 0.045, track: 0.164 };

    /// Wheel geometry read from a URDF: the track is the distance between the two wheel joints'
    /// origins at zero configuration, the radius that of the left wheel's first collision cylinder
    /// (or sphere). Errors name the joint or link that does not fit.
    pub fn from_robot(robot: &Robot, left_joint: &str, right_joint: &str) -> Result<DiffDrive> {
        let q = robot.zero_config();
        let poses = robot.forward_kinematics(&q)?;
        let l = robot.joint(left_joint)?;
        let r = robot.joint(right_joint)?;
        let track = (poses[l.child].translation - poses[r.child].translation).length();
        let link = &robot.links[l.child];
        let radius = link
            .collisions
            .iter()
            .chain(&link.visuals)
            .find_map(|s| match s.geometry {
                Geometry::Cylinder { radius, .. } | Geometry::Sphere { radius } => Some(radius),
                _ => None,
            })
            .ok_or_else(|| {
                RobotError::Invalid(format!("wheel link {:?} has no cylinder or sphere geometry", link.name))
            })?;
        if track.is_nan() || track <= 0.0 {
            return Err(RobotError::Invalid(format!(
                "wheel joints {left_joint:?} and {right_joint:?} coincide"
            )));
        }
        Ok(DiffDrive { wheel_radius: radius, track })
    }

    /// Body speeds `(v, ω)` from wheel angular speeds (rad/s; positive drives forward).
    pub fn body_speeds(&self, left: f64, right: f64) -> (f64, f64) {
        let r = self.wheel_radius;
        (0.5 * r * (left + right), r * (right - left) / self.track)
    }

    /// Wheel angular speeds `(left, right)` (rad/s) that give body speeds `(v, ω)`.
    pub fn wheel_speeds(&self, v: f64, omega: f64) -> (f64, f64) {
        let half = 0.5 * omega * self.track;
        ((v - half) / self.wheel_radius, (v + half) / self.wheel_radius)
    }

    /// Exact pose after `dt` seconds at constant wheel angular speeds.
    pub fn integrate_wheels(&self, pose: Pose2, left: f64, right: f64, dt: f64) -> Pose2 {
        let (v, w) = self.body_speeds(left, right);
        integrate(pose, v, w, dt)
    }
}
