//! The MiRo environments: the rl-core env checker, the task's rules (motion, rewards, collision
//! termination, truncation), determinism, and stereo observations against ground-truth depth.

use rl_core::{CheckConfig, Env, EnvError, check_env};
use sim_worlds::Pose2;
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode, RIGHT};

fn small(mut c: MiroConfig) -> MiroConfig {
    c.width = 96;
    c.height = 54;
    c
}

fn checker(cfg: MiroConfig) {
    let report = check_env(
        || MiroEnv::new(cfg.clone(), 3).unwrap(),
        &CheckConfig { seed: 5, max_steps: 12, episodes: 1 },
    )
    .unwrap_or_else(|e| panic!("{cfg:?}: {e}"));
    assert!(report.steps > 0);
}

#[test]
fn env_checker_room_and_arena_both_modes() {
    checker(small(MiroConfig::room(ObsMode::Stereo)));
    checker(small(MiroConfig::room(ObsMode::Depth)));
    checker(small(MiroConfig::arena(ObsMode::Stereo)));
    checker(small(MiroConfig::arena(ObsMode::Depth)));
}

#[test]
fn actions_move_as_specified_and_pay_the_paper_rewards() {
    let mut env = MiroEnv::new(small(MiroConfig::room(ObsMode::Depth)), 1).unwrap();
    env.reset(Some(9)).unwrap();
    env.set_pose(Pose2::new(3.5, 6.8, 0.0)); // open floor between the table and the sofa
    let s = env.step(FORWARD).unwrap();
    assert_eq!(s.reward, 2.0);
    let p = env.pose();
    assert!((p.x - 3.55).abs() < 1e-6 && (p.y - 6.8).abs() < 1e-6 && p.yaw == 0.0, "{p:?}");
    let s = env.step(LEFT).unwrap();
    assert_eq!(s.reward, 0.3);
    assert!((env.pose().yaw - 0.395).abs() < 1e-6 && (env.pose().x - 3.55).abs() < 1e-6);
    let s = env.step(RIGHT).unwrap();
    assert_eq!(s.reward, 0.3);
    assert!(env.pose().yaw.abs() < 1e-6);
    assert!(!s.terminated && !s.truncated);
    assert!(matches!(env.step(3), Err(EnvError::BadAction { .. })));
    assert_eq!(env.num_states(), 216_000);
}

#[test]
fn driving_into_a_wall_terminates_with_minus_ten_at_the_contact() {
    let mut env = MiroEnv::new(small(MiroConfig::room(ObsMode::Depth)), 1).unwrap();
    env.reset(Some(1)).unwrap();
    // facing the west wall (x = 0) from x = 0.5
    env.set_pose(Pose2::new(0.5, 4.5, std::f64::consts::PI));
    let mut last = None;
    for _ in 0..20 {
        let s = env.step(FORWARD).unwrap();
        if s.done() {
            last = Some(s);
            break;
        }
        assert_eq!(s.reward, 2.0);
    }
    let s = last.expect("the wall must be hit within 20 steps");
    assert!(s.terminated && !s.truncated);
    assert_eq!(s.reward, -10.0);
    let c = env.world().body_clearance(env.body(), env.pose(), 0.0, 1.0);
    assert!(c <= 1e-4, "stopped at the contact pose, clearance {c}");
    assert!(matches!(env.step(FORWARD), Err(EnvError::NeedsReset)));
    let t = env.route();
    assert_eq!(t.collisions(), 1);
    assert!(t.records.last().unwrap().collided);
}

#[test]
fn truncation_after_max_steps_is_not_termination() {
    let mut cfg = small(MiroConfig::arena(ObsMode::Depth));
    cfg.max_steps = 4;
    let mut env = MiroEnv::new(cfg, 1).unwrap();
    env.reset(Some(2)).unwrap();
    for k in 0..4 {
        let s = env.step(LEFT).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, k == 3);
    }
}

#[test]
fn same_seed_same_episode_bit_for_bit() {
    let run = |seed| {
        let mut env = MiroEnv::new(small(MiroConfig::room(ObsMode::Stereo)), 0).unwrap();
        let mut out = vec![env.reset(Some(seed)).unwrap()];
        let mut poses = vec![env.pose()];
        for k in 0..8 {
            let s = env.step([FORWARD, LEFT, FORWARD, RIGHT][k % 4]).unwrap();
            let done = s.done();
            out.push(s.obs);
            poses.push(env.pose());
            if done {
                break;
            }
        }
        (out, poses)
    };
    let (a, pa) = run(77);
    let (b, pb) = run(77);
    let bits = |v: &Vec<Vec<f32>>| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(pa, pb);
    let (_, pc) = run(78);
    assert_ne!(pa[0], pc[0], "another seed, another start");
}

#[test]
fn start_poses_are_free_and_inside_the_room() {
    let mut env = MiroEnv::new(small(MiroConfig::room(ObsMode::Depth)), 4).unwrap();
    for s in 0..10 {
        env.reset(Some(s)).unwrap();
        let p = env.pose();
        assert!((0.0..7.0).contains(&p.x) && (0.0..9.0).contains(&p.y));
        assert!(env.world().body_clearance(env.body(), p, 0.0, 1.0) >= 0.15);
    }
}

#[test]
fn stereo_distances_follow_the_true_depth() {
    // facing the textured east wall from 2.5 m: the stereo means must track the rendered truth
    let mut cfg = MiroConfig::room(ObsMode::Stereo);
    cfg.width = 320;
    cfg.height = 180;
    cfg.parallel_render = true;
    let env = {
        let mut e = MiroEnv::new(cfg, 1).unwrap();
        e.reset(Some(1)).unwrap();
        e.set_pose(Pose2::new(4.4, 4.0, 0.0));
        e
    };
    let cap = env.capture(5).unwrap();
    let (w, h) = (cap.depth.width(), cap.depth.height());
    assert_eq!((w, h), cap.true_depth.size());
    // pixel by pixel where block matching found a disparity
    let mut n = 0;
    let mut good = 0;
    let mut cells = [(0f64, 0f64, 0usize); 3];
    for y in 0..h {
        for x in 0..w {
            let s = cap.depth.get(x, y, 0);
            let t = cap.true_depth.get(x, y, 0);
            if s.is_finite() && s > 0.0 && t.is_finite() {
                n += 1;
                if (s - t).abs() / t < 0.1 {
                    good += 1;
                }
                let c = &mut cells[(x * 3 / w).min(2)];
                c.0 += s as f64;
                c.1 += t as f64;
                c.2 += 1;
            }
        }
    }
    assert!(n > w * h / 4, "only {n} of {} pixels have a disparity", w * h);
    assert!(good * 10 >= n * 7, "only {good} of {n} stereo depths within 10 % of the truth");
    for (k, c) in cells.iter().enumerate() {
        let (s, t) = (c.0 / c.2 as f64, c.1 / c.2 as f64);
        assert!((s - t).abs() / t < 0.15, "cell {k}: stereo mean {s} m vs true {t} m on the same pixels");
        assert!(cap.obs[k] > 0.0);
    }
    let valid = cap.disparity.as_ref().unwrap().data().iter().filter(|v| v.is_finite()).count();
    assert!(valid > 1000, "only {valid} valid disparities");
    let idx = env.state_index(&cap.obs);
    assert!(idx < 216_000);
}

#[test]
fn stereo_observation_renders_only_the_pixels_rectification_reads_and_gives_the_same_depth() {
    use sim_worlds::render::Renderer;
    use sim_worlds::scene::Scene;
    use sim_worlds::sensors::{Sensor, Surroundings};
    let renderer = Renderer::new(&Scene::builtin("miro_room").unwrap());
    for (w, h, parallel) in [(96, 54, false), (320, 180, true), (640, 360, false)] {
        let mut cfg = MiroConfig::room(ObsMode::Stereo);
        cfg.width = w;
        cfg.height = h;
        cfg.parallel_render = parallel;
        let env = MiroEnv::new(cfg, 1).unwrap();
        let (l, r) = env.rig().source_spans();
        let read: u32 = l.iter().chain(&r).map(|s| s.1 - s.0).sum();
        assert!(
            (read as usize) < 2 * (w * h) as usize * 9 / 10,
            "{w}x{h}: the rectification reads {read} of {} eye pixels",
            2 * w * h
        );
        for (k, p) in [Pose2::new(4.4, 4.0, 0.0), Pose2::new(2.0, 6.5, -2.0), Pose2::new(5.0, 1.5, 2.5)]
            .into_iter()
            .enumerate()
        {
            let base = sim_worlds::world::base_pose(&p, 0.0);
            let at = Surroundings { world: env.world(), renderer: &renderer, noise_seed: 9 + k as u64 };
            let sensed = env.stereo().sense(&at, &base).unwrap();
            let full = env.stereo().capture(&at, &base).unwrap().depth;
            assert_eq!(sensed.size(), full.size());
            let bits =
                |i: &stereo_vision::Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert!(
                bits(&sensed) == bits(&full),
                "{w}x{h} pose {k}: the observation differs from full images"
            );
            // the whole pipeline on whole images, fresh buffers: whole-image grey, the whole
            // depth image, then its window
            let (le, re) = env.stereo().render_eyes(&renderer, &base, 9 + k as u64);
            let disp = env.rig().disparity_bm(&le, &re, env.stereo().bm()).unwrap();
            let depth = env.rig().depth(&disp);
            let ((u0, u1), (v0, v1)) = (env.stereo().columns(), env.stereo().rows());
            let window = stereo_vision::Image::from_fn(u1 - u0, v1 - v0, |x, y| depth.get(x + u0, y + v0, 0));
            assert!(
                bits(&sensed) == bits(&window),
                "{w}x{h} pose {k}: differs from the whole-image pipeline"
            );
            // a clone starts with empty buffers; the same sensor again, after other poses
            let again = env.stereo().clone().sense(&at, &base).unwrap();
            assert!(bits(&again) == bits(&window), "{w}x{h} pose {k}: a clone's observation differs");
            assert!(full.data().iter().any(|v| v.is_finite()), "{w}x{h} pose {k}: no depth at all");
        }
    }
}

/// The observation rectifies only the left columns the matcher reads, so it renders fewer left
/// eye pixels than the rig's whole rectification reads (the right eye's the same), and gives
/// the bits of the whole-image pipeline (`capture`) at 100 poses along a turning, advancing
/// path with a fresh noise key each.
#[test]
fn stereo_observation_renders_only_the_left_columns_the_matcher_reads() {
    use sim_worlds::render::Renderer;
    use sim_worlds::scene::Scene;
    use sim_worlds::sensors::{Sensor, Surroundings};
    let renderer = Renderer::new(&Scene::builtin("miro_room").unwrap());
    let count = |s: &stereo_vision::Spans| s.iter().map(|s| (s.1 - s.0) as usize).sum::<usize>();
    for (w, h, poses) in [(320, 180, 100), (640, 360, 4)] {
        let cfg =
            MiroConfig { width: w, height: h, parallel_render: false, ..MiroConfig::room(ObsMode::Stereo) };
        let env = MiroEnv::new(cfg, 1).unwrap();
        let (rig_l, rig_r) = env.rig().source_spans();
        let (obs_l, obs_r) = env.stereo().source_spans();
        assert_eq!(obs_r, &rig_r, "{w}x{h}");
        assert!(count(obs_l) < count(&rig_l) * 95 / 100, "{w}x{h}: {} of {}", count(obs_l), count(&rig_l));
        let bits = |i: &stereo_vision::Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let mut finite = 0;
        for k in 0..poses {
            let t = k as f64 / poses as f64;
            let p = Pose2::new(1.5 + 4.0 * t, 1.5 + 5.5 * t, -3.0 + 6.0 * t * 7.0 % 6.3);
            let base = sim_worlds::world::base_pose(&p, 0.0);
            let at = Surroundings { world: env.world(), renderer: &renderer, noise_seed: 100 + k as u64 };
            let sensed = env.stereo().sense(&at, &base).unwrap();
            let full = env.stereo().capture(&at, &base).unwrap().depth;
            assert!(bits(&sensed) == bits(&full), "{w}x{h} pose {k} {p:?}: differs from whole images");
            finite += sensed.data().iter().filter(|v| v.is_finite()).count();
        }
        assert!(finite > poses * (w * h) as usize / 10, "{w}x{h}: too few depths ({finite})");
    }
}
