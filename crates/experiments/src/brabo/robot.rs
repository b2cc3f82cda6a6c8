//! Grid → robot coordinates (eq. 11), waypoints at a fixed height, inverse kinematics on the TAL
//! BRABO model and a timed joint trajectory with its speed profile (Fig. 15 and Fig. 17).
//!
//! Eq. 11 maps the 1-based grid cell (row x, column y) to robot millimetres:
//! `X = 15.316 x − 10.105 y + 523.594`, `Y = 9.837 x + 14.784 y + 2.932`. Its columns are the
//! robot-frame steps of one row (|(15.316, 9.837)| = 18.203 mm) and one column
//! (|(−10.105, 14.784)| = 17.907 mm), i.e. the paper's 18 mm cells, rotated by 32.7°; the start cell
//! (1, 1) lands on (528.805, 27.553) mm, the robot's start in Fig. 16a, and cell (7, 9) on
//! (539.861, 204.847) mm, the goal of Fig. 16c. Path lengths in mm are the Euclidean lengths of the
//! cell sequence mapped by eq. 11, which reproduces the paper's 216.07 mm (4 row + 8 column moves)
//! and 198.16 mm (4 + 7) exactly.

use super::paper::EQ11;
use anyhow::{Context, Result, bail};
use robots::trajectory::{Trajectory, link_speeds};
use robots::{IkOptions, IkTarget, Robot};
use serde::Serialize;

/// Eq. 11: 1-based (row, column) → robot (X, Y) in mm.
pub fn grid_to_robot_mm(cell: (usize, usize)) -> (f64, f64) {
    let (x, y) = (cell.0 as f64, cell.1 as f64);
    (EQ11[0][0] * x + EQ11[0][1] * y + EQ11[0][2], EQ11[1][0] * x + EQ11[1][1] * y + EQ11[1][2])
}

/// Euclidean length (mm) of a cell sequence mapped by eq. 11.
pub fn path_length_mm(cells: &[(usize, usize)]) -> f64 {
    cells
        .windows(2)
        .map(|w| {
            let (a, b) = (grid_to_robot_mm(w[0]), grid_to_robot_mm(w[1]));
            ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
        })
        .sum()
}

/// Distance (mm, eq. 11) between two cells.
pub fn cell_distance_mm(a: (usize, usize), b: (usize, usize)) -> f64 {
    path_length_mm(&[a, b])
}

/// Settings of the arm part.
#[derive(Debug, Clone, Serialize)]
pub struct RobotConfig {
    /// Height of every waypoint in the robot base frame (mm); the paper keeps z at 300 mm.
    pub z_mm: f64,
    /// The link whose origin follows the waypoints (the wrist centre: DH frames 3–5 coincide).
    pub tool_link: String,
    /// Fraction of each joint's URDF velocity limit the timing may use.
    pub speed_fraction: f64,
    /// Joint acceleration limit (rad/s²) for every joint.
    pub accel_rad_s2: f64,
    /// Sampling period of the timed trajectory (s).
    pub sample_dt_s: f64,
    /// IK position tolerance (m).
    pub ik_tolerance_m: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            z_mm: 300.0,
            tool_link: "link_5".into(),
            speed_fraction: 0.25,
            accel_rad_s2: 1.0,
            sample_dt_s: 0.02,
            ik_tolerance_m: 1e-6,
        }
    }
}

/// The arm following a grid path.
#[derive(Debug, Clone, Serialize)]
pub struct ArmRun {
    /// Waypoints in robot mm (X, Y, Z).
    pub waypoints_mm: Vec<[f64; 3]>,
    /// IK solution per waypoint (rad, joints 1–5).
    pub joints: Vec<Vec<f64>>,
    /// Largest FK-vs-waypoint position error over the waypoints (mm).
    pub max_ik_error_mm: f64,
    /// Every solution lies within the URDF joint limits.
    pub within_limits: bool,
    /// Duration of the timed trajectory (s).
    pub duration_s: f64,
    /// Samples: time (s), joint velocities (rad/s), tool linear speed (mm/s).
    pub t: Vec<f64>,
    pub qd: Vec<Vec<f64>>,
    pub speed_mm_s: Vec<f64>,
    /// Largest |q̇| over joints and samples (rad/s).
    pub max_joint_speed_rad_s: f64,
    pub max_speed_mm_s: f64,
}

/// Solve IK for every cell of `cells` at height `z_mm` and time the joint path.
pub fn follow_path(robot: &Robot, cells: &[(usize, usize)], cfg: &RobotConfig) -> Result<ArmRun> {
    if cells.len() < 2 {
        bail!("the arm needs a path of at least two cells, got {}", cells.len());
    }
    let limits = robot.dof_limits();
    let mut q = robot.zero_config();
    let opts = IkOptions { position_tolerance: cfg.ik_tolerance_m, ..IkOptions::default() };
    let mut waypoints_mm = Vec::new();
    let mut joints = Vec::new();
    let mut max_err: f64 = 0.0;
    let mut within = true;
    for (i, &c) in cells.iter().enumerate() {
        let (x, y) = grid_to_robot_mm(c);
        // bench has no direct glam dependency: take the DVec3 from a pure translation.
        let p = robots::pose_from_xyz_rpy([x / 1000.0, y / 1000.0, cfg.z_mm / 1000.0], [0.0; 3]).translation;
        robot
            .inverse_kinematics(
                &cfg.tool_link,
                &IkTarget::Position(p),
                &mut q,
                &IkOptions { seed: i as u64, ..opts },
            )
            .with_context(|| {
                format!("IK for waypoint {i} (cell {c:?}) at ({x:.3}, {y:.3}, {}) mm", cfg.z_mm)
            })?;
        let got = robot.link_pose(&q, &cfg.tool_link)?.translation;
        max_err = max_err.max((got - p).length() * 1000.0);
        within &= robot.within_limits(&q);
        waypoints_mm.push([x, y, cfg.z_mm]);
        joints.push(q.clone());
    }
    let vmax: Vec<f64> = limits.iter().map(|l| l.velocity * cfg.speed_fraction).collect();
    let amax = vec![cfg.accel_rad_s2; vmax.len()];
    let traj = Trajectory::time_waypoints(&joints, &vmax, &amax)?;
    let samples = traj.samples(cfg.sample_dt_s)?;
    let speeds = link_speeds(robot, &cfg.tool_link, &samples)?;
    let max_joint_speed_rad_s = samples.iter().flat_map(|s| s.qd.iter()).fold(0.0f64, |m, v| m.max(v.abs()));
    let speed_mm_s: Vec<f64> = speeds.iter().map(|v| v * 1000.0).collect();
    Ok(ArmRun {
        waypoints_mm,
        joints,
        max_ik_error_mm: max_err,
        within_limits: within,
        duration_s: traj.duration(),
        t: samples.iter().map(|s| s.t).collect(),
        qd: samples.iter().map(|s| s.qd.clone()).collect(),
        max_speed_mm_s: speed_mm_s.iter().copied().fold(0.0, f64::max),
        speed_mm_s,
        max_joint_speed_rad_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq11_start_goal_and_path_lengths_match_the_paper() {
        let (x, y) = grid_to_robot_mm((1, 1));
        assert!((x - 528.805).abs() < 1e-9 && (y - 27.553).abs() < 1e-9, "{x} {y}");
        let (x, y) = grid_to_robot_mm((7, 9));
        assert!((x - 539.86).abs() < 0.005 && (y - 204.84).abs() < 0.01, "{x} {y}");
        // 4 row moves and 8 column moves: the paper's 216.07 mm; one column short: 198.16 mm.
        let mut p: Vec<(usize, usize)> = (1..=5).map(|r| (r, 1)).collect();
        p.extend((2..=9).map(|c| (5, c)));
        assert!((path_length_mm(&p) - 216.07).abs() < 0.005, "{}", path_length_mm(&p));
        p.pop();
        assert!((path_length_mm(&p) - 198.16).abs() < 0.005, "{}", path_length_mm(&p));
        assert!((cell_distance_mm((1, 1), (1, 2)) - 17.907).abs() < 0.001);
    }
}
