//! Inverse kinematics of a serial chain: damped least squares (Levenberg–Marquardt damping) with
//! joint limits enforced by projection, and seeded random restarts.

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, RobotError};
use crate::model::{Pose, Robot, rotation_error};

/// What the end-effector should reach (in the root frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// Position of the tool point only.
    Position(DVec3),
    /// Position of the tool point and orientation of the link frame.
    Pose(Pose),
}

/// Settings of [`Robot::inverse_kinematics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Tool point in the end-effector link's frame.
    pub point: DVec3,
    /// Position tolerance (m).
    pub position_tolerance: f64,
    /// Orientation tolerance (rad), for pose targets.
    pub orientation_tolerance: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Random restarts after the first attempt (which starts from the given configuration).
    pub restarts: usize,
    /// Initial damping λ (the step solves `(J Jᵀ + λ² I) y = e`, `Δq = Jᵀ y`).
    pub damping: f64,
    /// Seed of the restart configurations.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            point: DVec3::ZERO,
            position_tolerance: 1e-6,
            orientation_tolerance: 1e-6,
            max_iterations: 200,
            restarts: 100,
            damping: 1e-2,
            seed: 0,
        }
    }
}

/// Outcome of a successful solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Final position error (m).
    pub position_error: f64,
    /// Final orientation error (rad; 0 for position targets).
    pub orientation_error: f64,
    /// Iterations spent over all attempts.
    pub iterations: usize,
    /// Number of attempts used (1 = converged from the given configuration).
    pub attempts: usize,
}

/// Solves `A x = b` for a small symmetric positive-definite `A` (row-major n × n) by Cholesky.
fn solve_spd(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

struct Problem<'a> {
    robot: &'a Robot,
    link: usize,
    target: IkTarget,
    point: DVec3,
    /// Degrees of freedom on the chain.
    dofs: Vec<usize>,
}

impl Problem<'_> {
    /// Error vector (3 or 6 entries) and (position, orientation) error norms.
    fn error(&self, q: &[f64], e: &mut [f64; 6]) -> Result<(f64, f64)> {
        let pose = self.robot.link_pose_by_index(q, self.link)?;
        let p = pose.transform_point3(self.point);
        match self.target {
            IkTarget::Position(t) => {
                let d = t - p;
                e[..3].copy_from_slice(&d.to_array());
                Ok((d.length(), 0.0))
            }
            IkTarget::Pose(t) => {
                let d = t.transform_point3(self.point) - p;
                let r = rotation_error(t.matrix3, pose.matrix3);
                e[..3].copy_from_slice(&d.to_array());
                e[3..].copy_from_slice(&r.to_array());
                Ok((d.length(), r.length()))
            }
        }
    }

    fn rows(&self) -> usize {
        match self.target {
            IkTarget::Position(_) => 3,
            IkTarget::Pose(_) => 6,
        }
    }
}

impl Robot {
    /// Inverse kinematics of link `link` (by name) towards `target`.
    ///
    /// Only the degrees of freedom between the root and `link` move; every value stays within its
    /// limits. On success `q` holds the solution; on failure [`RobotError::IkNoConvergence`] is returned
    /// and `q` is left exactly as it was.
    pub fn inverse_kinematics(
        &self,
        link: &str,
        target: &IkTarget,
        q: &mut [f64],
        opts: &IkOptions,
    ) -> Result<IkSolution> {
        let link_idx = self.link_index(link)?;
        if q.len() != self.num_dofs() {
            return Err(RobotError::ConfigLength {
                robot: self.name.clone(),
                expected: self.num_dofs(),
                got: q.len(),
            });
        }
        let mut dofs: Vec<usize> = self
            .chain(link_idx)
            .iter()
            .filter_map(|&j| {
                let joint = &self.joints[j];
                joint.dof.or_else(|| joint.mimic.and_then(|m| self.joints[m.joint].dof))
            })
            .collect();
        dofs.sort_unstable();
        dofs.dedup();
        if dofs.is_empty() {
            return Err(RobotError::NoDof { link: link.to_string() });
        }
        let prob = Problem { robot: self, link: link_idx, target: *target, point: opts.point, dofs };
        let limits = self.dof_limits();
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        let mut best = (f64::INFINITY, f64::INFINITY);
        let mut iterations = 0;
        let mut work = q.to_vec();
        self.clamp_config(&mut work);
        for attempt in 0..=opts.restarts {
            if attempt > 0 {
                work.copy_from_slice(q);
                for &d in &prob.dofs {
                    let l = limits[d];
                    let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                        (l.lower, l.upper)
                    } else {
                        (-std::f64::consts::PI, std::f64::consts::PI)
                    };
                    work[d] = if hi > lo { rng.random_range(lo..=hi) } else { lo };
                }
                self.clamp_config(&mut work);
            }
            let (ok, errs, its) = self.ik_attempt(&prob, &mut work, opts)?;
            iterations += its;
            if ok {
                q.copy_from_slice(&work);
                return Ok(IkSolution {
                    position_error: errs.0,
                    orientation_error: errs.1,
                    iterations,
                    attempts: attempt + 1,
                });
            }
            if errs.0 + errs.1 < best.0 + best.1 {
                best = errs;
            }
        }
        Err(RobotError::IkNoConvergence {
            link: link.to_string(),
            position_error: best.0,
            orientation_error: best.1,
            iterations,
        })
    }

    /// Joint waypoints for a Cartesian path of tool positions: each point is solved by IK starting
    /// from the previous solution (so consecutive waypoints stay on one branch where possible),
    /// the first from `q0`. The error names the first point that could not be reached.
    pub fn ik_waypoints(
        &self,
        link: &str,
        points: &[DVec3],
        q0: &[f64],
        opts: &IkOptions,
    ) -> Result<Vec<Vec<f64>>> {
        let mut q = q0.to_vec();
        let mut out = Vec::with_capacity(points.len());
        for (k, p) in points.iter().enumerate() {
            self.inverse_kinematics(link, &IkTarget::Position(*p), &mut q, opts).map_err(|e| match e {
                RobotError::IkNoConvergence { .. } => RobotError::Invalid(format!(
                    "path point {k} at {p:?} m is not reachable by {link:?}: {e}"
                )),
                other => other,
            })?;
            out.push(q.clone());
        }
        Ok(out)
    }

    fn ik_attempt(
        &self,
        prob: &Problem<'_>,
        q: &mut [f64],
        opts: &IkOptions,
    ) -> Result<(bool, (f64, f64), usize)> {
        let rows = prob.rows();
        let m = prob.dofs.len();
        let limits = self.dof_limits();
        let mut e = [0.0; 6];
        let mut errs = prob.error(q, &mut e)?;
        let norm = |e: &[f64; 6]| e[..rows].iter().map(|x| x * x).sum::<f64>();
        let mut cost = norm(&e);
        let mut lambda = opts.damping;
        let mut trial = q.to_vec();
        let mut e_new = [0.0; 6];
        let mut cols = vec![[0.0; 6]; m];
        let mut active = vec![true; m];
        for it in 0..opts.max_iterations {
            let done =
                errs.0 <= opts.position_tolerance && (rows == 3 || errs.1 <= opts.orientation_tolerance);
            if done {
                return Ok((true, errs, it));
            }
            let jac = self.jacobian_by_index(q, prob.link, prob.point)?;
            for (c, &d) in cols.iter_mut().zip(&prob.dofs) {
                *c = jac.columns[d];
            }
            active.iter_mut().for_each(|a| *a = true);
            let mut improved = false;
            // Up to two passes: the second drops joints that sit on a limit and are pushed beyond it.
            for _pass in 0..2 {
                let mut a = [0.0; 36];
                for r in 0..rows {
                    for c in 0..rows {
                        let mut s = 0.0;
                        for (k, col) in cols.iter().enumerate() {
                            if active[k] {
                                s += col[r] * col[c];
                            }
                        }
                        a[r * rows + c] = s + if r == c { lambda * lambda } else { 0.0 };
                    }
                }
                let mut y = e;
                if !solve_spd(&mut a[..rows * rows], &mut y[..rows], rows) {
                    break;
                }
                let mut blocked = false;
                trial.copy_from_slice(q);
                for (k, &d) in prob.dofs.iter().enumerate() {
                    if !active[k] {
                        continue;
                    }
                    let step: f64 = (0..rows).map(|r| cols[k][r] * y[r]).sum();
                    let l = limits[d];
                    if (q[d] <= l.lower && step < 0.0) || (q[d] >= l.upper && step > 0.0) {
                        active[k] = false;
                        blocked = true;
                    }
                    trial[d] = l.clamp(q[d] + step);
                }
                if blocked && active.iter().any(|a| *a) {
                    continue;
                }
                break;
            }
            let errs_new = prob.error(&trial, &mut e_new)?;
            let cost_new = norm(&e_new);
            if cost_new < cost {
                q.copy_from_slice(&trial);
                e = e_new;
                errs = errs_new;
                cost = cost_new;
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
            }
            if !improved {
                lambda *= 4.0;
                if lambda > 1e3 {
                    return Ok((false, errs, it + 1));
                }
            }
        }
        let done = errs.0 <= opts.position_tolerance && (rows == 3 || errs.1 <= opts.orientation_tolerance);
        Ok((done, errs, opts.max_iterations))
    }
}
