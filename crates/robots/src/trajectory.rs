//! Joint-space trajectory timing: point-to-point segments with a synchronised trapezoidal velocity
//! profile under per-joint speed and acceleration limits (every joint starts and stops together).
//!
//! Along a segment from `q0` to `q1` every joint follows `q(t) = q0 + s(t)·(q1 − q0)`, where `s` runs
//! from 0 to 1 with a trapezoidal (or triangular) speed profile whose peak speed `V` and acceleration
//! `A` are the largest that keep every joint within its limits: `V = minᵢ vᵢ/|Δqᵢ|`,
//! `A = minᵢ aᵢ/|Δqᵢ|`. That is the shortest duration of a straight joint-space move that respects
//! all limits. The robot stops at every waypoint.

use crate::error::{Result, RobotError};
use crate::model::Robot;

/// One timed segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Start time (s).
    pub t0: f64,
    /// Duration (s).
    pub duration: f64,
    /// Start configuration.
    pub q0: Vec<f64>,
    /// End configuration.
    pub q1: Vec<f64>,
    /// Peak path speed ds/dt (1/s).
    pub peak_rate: f64,
    /// Path acceleration d²s/dt² (1/s²).
    pub accel: f64,
    /// Duration of the acceleration phase (s); equals the deceleration phase.
    pub t_accel: f64,
}

impl Segment {
    /// `(s, ds/dt, d²s/dt²)` at time `tau` since the segment start.
    fn path(&self, tau: f64) -> (f64, f64, f64) {
        if self.duration <= 0.0 {
            return (1.0, 0.0, 0.0);
        }
        let tau = tau.clamp(0.0, self.duration);
        let (a, ta, v, t) = (self.accel, self.t_accel, self.peak_rate, self.duration);
        if tau < ta {
            (0.5 * a * tau * tau, a * tau, a)
        } else if tau <= t - ta {
            (0.5 * a * ta * ta + v * (tau - ta), v, 0.0)
        } else {
            let r = t - tau;
            (1.0 - 0.5 * a * r * r, a * r, -a)
        }
    }
}

/// A sample of a timed trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectorySample {
    /// Time (s).
    pub t: f64,
    /// Joint positions.
    pub q: Vec<f64>,
    /// Joint velocities.
    pub qd: Vec<f64>,
    /// Joint accelerations.
    pub qdd: Vec<f64>,
}

/// A timed point-to-point trajectory through joint-space waypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The segments in order.
    pub segments: Vec<Segment>,
}

impl Trajectory {
    /// Times the path through `waypoints` under speed limits `vmax` and acceleration limits `amax`.
    pub fn time_waypoints(waypoints: &[Vec<f64>], vmax: &[f64], amax: &[f64]) -> Result<Trajectory> {
        let n = vmax.len();
        if waypoints.len() < 2 {
            return Err(RobotError::Invalid("trajectory timing needs at least two waypoints".into()));
        }
        if amax.len() != n || waypoints.iter().any(|w| w.len() != n) {
            return Err(RobotError::Invalid(format!(
                "trajectory timing: {n} speed limits, {} acceleration limits, waypoint lengths {:?}",
                amax.len(),
                waypoints.iter().map(Vec::len).collect::<Vec<_>>()
            )));
        }
        if vmax.iter().chain(amax).any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(RobotError::Invalid(format!(
                "trajectory timing: limits must be finite and positive (speeds {vmax:?}, accelerations {amax:?})"
            )));
        }
        if waypoints.iter().flatten().any(|v| !v.is_finite()) {
            return Err(RobotError::Invalid("trajectory timing: waypoints must be finite".into()));
        }
        let mut segments = Vec::with_capacity(waypoints.len() - 1);
        let mut t0 = 0.0;
        for w in waypoints.windows(2) {
            let (q0, q1) = (&w[0], &w[1]);
            let mut v = f64::INFINITY;
            let mut a = f64::INFINITY;
            for i in 0..n {
                let d = (q1[i] - q0[i]).abs();
                if d > 0.0 {
                    v = v.min(vmax[i] / d);
                    a = a.min(amax[i] / d);
                }
            }
            let (duration, t_accel, peak) = if v.is_infinite() {
                (0.0, 0.0, 0.0)
            } else if v * v / a <= 1.0 {
                // Trapezoid: accelerate to V, cruise, decelerate.
                (1.0 / v + v / a, v / a, v)
            } else {
                // Triangle: never reaches V.
                let ta = (1.0 / a).sqrt();
                (2.0 * ta, ta, a * ta)
            };
            segments.push(Segment {
                t0,
                duration,
                q0: q0.clone(),
                q1: q1.clone(),
                peak_rate: peak,
                accel: if v.is_infinite() { 0.0 } else { a },
                t_accel,
            });
            t0 += duration;
        }
        Ok(Trajectory { segments })
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t0 + s.duration)
    }

    /// State at time `t` (clamped to the trajectory).
    /// An empty trajectory gives an empty sample.
    pub fn sample(&self, t: f64) -> TrajectorySample {
        let t = t.clamp(0.0, self.duration());
        let Some(seg) = self.segments.iter().find(|s| t <= s.t0 + s.duration).or(self.segments.last()) else {
            return TrajectorySample { t, q: Vec::new(), qd: Vec::new(), qdd: Vec::new() };
        };
        let (s, sd, sdd) = seg.path(t - seg.t0);
        let dq: Vec<f64> = seg.q1.iter().zip(&seg.q0).map(|(a, b)| a - b).collect();
        TrajectorySample {
            t,
            q: seg.q0.iter().zip(&dq).map(|(q, d)| q + s * d).collect(),
            qd: dq.iter().map(|d| sd * d).collect(),
            qdd: dq.iter().map(|d| sdd * d).collect(),
        }
    }

    /// Samples every `dt` seconds from 0 to the end (the end is always included).
    pub fn samples(&self, dt: f64) -> Result<Vec<TrajectorySample>> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(RobotError::Invalid(format!("sample period must be positive, got {dt}")));
        }
        let total = self.duration();
        let n = (total / dt).floor() as usize;
        let mut out: Vec<TrajectorySample> = (0..=n).map(|k| self.sample(k as f64 * dt)).collect();
        if out.last().is_none_or(|s| s.t < total) {
            out.push(self.sample(total));
        }
        Ok(out)
    }
}

/// Linear speed (m/s) of the origin of `link` for each sample: `|J_v(q) · q̇|` (the speed profile of
/// seed 002's Fig. 17a; the joint velocities of Fig. 17b are the samples' `qd`).
pub fn link_speeds(robot: &Robot, link: &str, samples: &[TrajectorySample]) -> Result<Vec<f64>> {
    let id = robot.link_index(link)?;
    samples
        .iter()
        .map(|s| {
            let j = robot.jacobian_by_index(&s.q, id, glam::DVec3::ZERO)?;
            let mut v = [0.0; 3];
            for (col, qd) in j.columns.iter().zip(&s.qd) {
                for k in 0..3 {
                    v[k] += col[k] * qd;
                }
            }
            Ok((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        })
        .collect()
}
