//! Trapezoidal joint-space timing of the TAL BRABO path of seed 002 (Fig. 17): limits respected,
//! the schedule is the shortest such straight-line schedule, and speeds come out of the Jacobian.

use glam::DVec3;
use robots::IkOptions;
use robots::dh::TAL_BRABO_MAX_ACCEL;
use robots::trajectory::{Trajectory, link_speeds};

#[test]
fn single_joint_profiles_are_textbook() {
    // Trapezoid: distance 2, v 1, a 2 -> T = 2/1 + 1/2 = 2.5, accel phase 0.5 s.
    let t = Trajectory::time_waypoints(&[vec![0.0], vec![2.0]], &[1.0], &[2.0]).unwrap();
    assert!((t.duration() - 2.5).abs() < 1e-12);
    assert!((t.segments[0].t_accel - 0.5).abs() < 1e-12);
    let mid = t.sample(1.25);
    assert!((mid.q[0] - 1.0).abs() < 1e-12 && (mid.qd[0] - 1.0).abs() < 1e-12);
    // Triangle: distance 0.25, v 1, a 1 -> never reaches v; T = 2·sqrt(0.25) = 1, peak 0.5.
    let t = Trajectory::time_waypoints(&[vec![0.0], vec![-0.25]], &[1.0], &[1.0]).unwrap();
    assert!((t.duration() - 1.0).abs() < 1e-12);
    assert!((t.sample(0.5).qd[0] + 0.5).abs() < 1e-12);
    assert_eq!(t.sample(1.0).q[0], -0.25);
    // Bad input is a typed error.
    assert!(Trajectory::time_waypoints(&[vec![0.0]], &[1.0], &[1.0]).is_err());
    assert!(Trajectory::time_waypoints(&[vec![0.0], vec![1.0]], &[0.0], &[1.0]).is_err());
    assert!(Trajectory::time_waypoints(&[vec![0.0], vec![1.0, 2.0]], &[1.0], &[1.0]).is_err());
}

#[test]
fn brabo_path_timing_respects_limits_and_is_tight() {
    let robot = robots::assets::tal_brabo().unwrap();
    // The paper's path from start (528.805, 27.553) mm to goal (539.86, 204.84) mm at z = 300 mm,
    // here as straight lines through a detour point, with IK for each waypoint.
    let pts_mm = [(528.805, 27.553), (546.821, 63.139), (546.821, 135.0), (539.86, 204.84)];
    let opts = IkOptions::default();
    let points: Vec<DVec3> = pts_mm.iter().map(|&(x, y)| DVec3::new(x / 1000.0, y / 1000.0, 0.300)).collect();
    let waypoints = robot.ik_waypoints("link_5", &points, &robot.zero_config(), &opts).unwrap();
    for (w, p) in waypoints.iter().zip(&points) {
        assert!(robot.within_limits(w));
        assert!((robot.link_pose(w, "link_5").unwrap().translation - *p).length() < 1e-6);
    }
    // An unreachable point is named.
    let far = [points[0], DVec3::new(2.0, 0.0, 0.3)];
    let e = robot.ik_waypoints("link_5", &far, &robot.zero_config(), &opts).unwrap_err();
    assert!(e.to_string().contains("path point 1"), "{e}");
    let vmax: Vec<f64> = robot.dof_limits().iter().map(|l| l.velocity).collect();
    let traj = Trajectory::time_waypoints(&waypoints, &vmax, &TAL_BRABO_MAX_ACCEL).unwrap();
    let dt = 0.002;
    let samples = traj.samples(dt).unwrap();
    assert!((samples.last().unwrap().t - traj.duration()).abs() < 1e-12);
    // Endpoints and waypoints at rest, positions hit exactly.
    assert_eq!(samples[0].q, waypoints[0]);
    let end = traj.sample(traj.duration());
    for (a, b) in end.q.iter().zip(&waypoints[3]) {
        assert!((a - b).abs() < 1e-12);
    }
    for seg in &traj.segments {
        let s = traj.sample(seg.t0 + seg.duration);
        assert!(s.qd.iter().all(|v| v.abs() < 1e-12));
    }
    // Limits hold at every sample, and in each segment some joint reaches its speed or
    // acceleration limit (the schedule cannot be shortened).
    for s in &samples {
        for i in 0..5 {
            assert!(s.qd[i].abs() <= vmax[i] * (1.0 + 1e-12), "joint {i} speed {}", s.qd[i]);
            assert!(s.qdd[i].abs() <= TAL_BRABO_MAX_ACCEL[i] * (1.0 + 1e-12));
        }
    }
    for seg in &traj.segments {
        let tight = (0..5).any(|i| {
            let d = (seg.q1[i] - seg.q0[i]).abs();
            (seg.peak_rate * d - vmax[i]).abs() < 1e-9
                || (seg.accel * d - TAL_BRABO_MAX_ACCEL[i]).abs() < 1e-9
        });
        assert!(tight);
    }
    // Velocities are the derivative of positions (central differences).
    for k in (1..samples.len() - 2).step_by(37) {
        let (a, b) = (&samples[k - 1], &samples[k + 1]);
        for (i, v) in vmax.iter().enumerate() {
            let fd = (b.q[i] - a.q[i]) / (b.t - a.t);
            assert!((fd - samples[k].qd[i]).abs() < 1e-3 * v, "joint {i} at t={}", samples[k].t);
        }
    }
    // Tool speed from the Jacobian matches finite differences of FK.
    let speeds = link_speeds(&robot, "link_5", &samples).unwrap();
    for k in (1..samples.len() - 2).step_by(41) {
        let pa = robot.link_pose(&samples[k - 1].q, "link_5").unwrap().translation;
        let pb = robot.link_pose(&samples[k + 1].q, "link_5").unwrap().translation;
        let fd = (pb - pa).length() / (2.0 * dt);
        assert!((fd - speeds[k]).abs() < 2e-3, "t={}: {fd} vs {}", samples[k].t, speeds[k]);
    }
    assert!(speeds[0] == 0.0 && speeds.iter().cloned().fold(0.0, f64::max) > 0.0);
}
