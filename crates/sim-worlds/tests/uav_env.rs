//! The UAV state and environment: the laser row against direct parry ray casts, the 81 × 80
//! layout, the bilinear resize on a linear ramp, rl-core's env checker, the terminal rewards and
//! the determinism of a whole episode.

mod common;

use common::drive;
use parry3d::query::Ray;
use rl_core::Env;
use rl_core::check::{CheckConfig, check_env};
use sim_worlds::uav::env::Outcome;
use sim_worlds::uav::flight::Hit;
use sim_worlds::uav::{ObstacleKind, UavConfig, UavEnv, resize_bilinear};
use stereo_vision::Image;

fn small_config() -> UavConfig {
    UavConfig { image_px: 64, state_size: 16, parallel_render: false, ..UavConfig::default() }
}

#[test]
fn state_layout_is_image_rows_then_the_laser_row() {
    let mut env = UavEnv::new(UavConfig { parallel_render: false, ..UavConfig::default() }, 3).expect("env");
    let obs = env.reset(Some(3)).expect("reset");
    assert_eq!(obs.len(), 81 * 80);
    assert!(obs.iter().all(|v| (0.0..=1.0).contains(v)));
    let cap = env.capture().expect("capture");
    assert_eq!(cap.state, obs);
    assert_eq!((cap.rgb.width(), cap.rgb.height()), (256, 256));
    assert_eq!((cap.small.width(), cap.small.height()), (80, 80));
    for y in 0..80 {
        for x in 0..80 {
            assert_eq!(obs[y * 80 + x], cap.small.get(x, y, 0) / 255.0);
        }
    }
    let laser = &obs[80 * 80..];
    assert_eq!(laser.len(), 80);
    let m = env.config().laser_max_range_m;
    for (col, v) in laser.iter().enumerate() {
        // columns left to right = beams left (+fov/2, the last RangeSensor beam) to right
        let beam = 15 - col / 5;
        assert_eq!(*v, (cap.ranges[beam] / m).clamp(0.0, 1.0), "column {col}");
    }
    // the image is not blank and the laser sees the soil pile ahead (nearer than max range)
    let (lo, hi) = obs[..6400].iter().fold((1f32, 0f32), |(a, b), v| (a.min(*v), b.max(*v)));
    assert!(hi - lo > 0.2, "image contrast {lo}..{hi}");
    assert!(laser.iter().any(|v| *v < 1.0), "the laser sees something within its range");
}

#[test]
fn laser_row_matches_direct_parry_ray_casts() {
    let mut env = UavEnv::new(small_config(), 5).expect("env");
    env.reset(Some(5)).expect("reset");
    for _ in 0..3 {
        let cap = env.capture().expect("capture");
        let base = env.flight().pose();
        let laser = &env.observer().laser;
        let s = base * laser.mount;
        let world = env.world();
        for (b, dir) in laser.beams.iter().enumerate() {
            let d = s.rotation * *dir;
            let ray = Ray::new(s.translation, d);
            let mut best = laser.max_range;
            for (pose, shape) in world.shapes() {
                if let Some(t) = shape.cast_ray(pose, &ray, laser.max_range, true) {
                    best = best.min(t);
                }
            }
            if d.z < 0.0 {
                best = best.min(-s.translation.z / d.z); // the floor at z = 0
            }
            assert!((cap.ranges[b] - best).abs() <= 1e-4, "beam {b}: {} vs {best}", cap.ranges[b]);
        }
        env.step(1).expect("step");
    }
}

#[test]
fn bilinear_resize_is_exact_on_a_linear_ramp() {
    // img(x, y) = x + 0 · y: OpenCV's INTER_LINEAR gives (dst + 0.5)·scale − 0.5 away from the edges
    let img = Image::from_fn(256, 256, |x, _| x as u8);
    let r = resize_bilinear(&img, 80, 80);
    let s = 256.0 / 80.0;
    for x in 1..79 {
        let want = (x as f32 + 0.5) * s - 0.5;
        assert!((r.get(x, 40, 0) - want).abs() < 1e-4, "x {x}: {} vs {want}", r.get(x, 40, 0));
    }
    assert_eq!(r.get(0, 0, 0), 1.1); // (0.5·3.2 − 0.5) = 1.1
    let flat = Image::filled(256, 256, 1, 77u8);
    assert!(resize_bilinear(&flat, 80, 80).data().iter().all(|v| *v == 77.0));
}

#[test]
fn the_env_passes_rl_cores_checker() {
    let report = check_env(
        || UavEnv::new(small_config(), 11).expect("env"),
        &CheckConfig { seed: 11, max_steps: 25, episodes: 1 },
    )
    .expect("env contract");
    assert!(report.steps > 0);
}

#[test]
fn flying_straight_crashes_into_the_soil_pile_with_the_terminal_penalty() {
    let cfg = UavConfig { start_jitter_m: 0.0, start_yaw_jitter_deg: 0.0, ..small_config() };
    let mut env = UavEnv::new(cfg, 0).expect("env");
    env.reset(Some(0)).expect("reset");
    let mut last = None;
    let mut shaping = Vec::new();
    for _ in 0..30 {
        let s = env.step(1).expect("step");
        if s.terminated {
            last = Some(s.reward);
            break;
        }
        shaping.push(s.reward);
    }
    assert_eq!(last, Some(-1.5));
    assert!(matches!(
        env.outcome(),
        Some(Outcome::Crash(Hit::Object { kind: Some(ObstacleKind::SoilPile), .. }))
    ));
    // progress towards the target raises the shaping reward step by step
    assert!(shaping.len() >= 2);
    assert!(shaping.windows(2).all(|w| w[1] > w[0]), "{shaping:?}");
    assert!(shaping.iter().all(|r| *r < 0.0));
    assert_eq!(env.step(1), Err(rl_core::EnvError::NeedsReset));
}

#[test]
fn a_whole_episode_is_deterministic() {
    let run = || {
        let mut env = UavEnv::new(small_config(), 9).expect("env");
        let mut out: Vec<u32> = env.reset(Some(9)).expect("reset").iter().map(|v| v.to_bits()).collect();
        for a in [4, 3, 5, 1, 7, 0, 2, 4, 6, 8, 4, 4] {
            let s = env.step(a).expect("step");
            out.extend(s.obs.iter().map(|v| v.to_bits()));
            out.push(s.reward.to_bits() as u32);
            if s.terminated || s.truncated {
                break;
            }
        }
        out
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_config_is_a_clear_error() {
    let e = UavEnv::new(UavConfig { state_size: 81, ..small_config() }, 0).expect_err("81 % 16");
    assert!(e.to_string().contains("state size"), "{e}");
    let e =
        UavEnv::new(UavConfig { course: "no_such_course".into(), ..small_config() }, 0).expect_err("course");
    assert!(e.to_string().contains("no_such_course"), "{e}");
}

#[test]
fn a_snapshot_restores_the_flight_mid_episode_bit_for_bit() {
    let actions: Vec<usize> = (0..40).map(|i| (i * 7 + 3) % 9).collect();
    for cut in [0, 5, 17] {
        let mut a = UavEnv::new(small_config(), 4).expect("env");
        a.reset(Some(4)).expect("reset");
        let mut live_a = true;
        drive(&mut a, &actions[..cut], &mut live_a);
        let snap = a.snapshot().expect("a snapshot");
        let mut b = UavEnv::new(small_config(), 4).expect("env");
        b.restore(&snap).expect("restore");
        assert_eq!(b.steps(), a.steps(), "cut {cut}");
        assert_eq!(b.route(), a.route(), "cut {cut}: the replayed route");
        assert_eq!(b.flight().pose(), a.flight().pose(), "cut {cut}");
        let mut live_b = live_a;
        let rest = &actions[cut..];
        assert_eq!(drive(&mut b, rest, &mut live_b), drive(&mut a, rest, &mut live_a), "cut {cut}");
    }
    let mut fresh = UavEnv::new(small_config(), 4).expect("env");
    let e = fresh.restore(&[1, 2, 3]).expect_err("garbage");
    assert!(e.to_string().contains("uav snapshot is malformed"), "{e}");
}
