//! A loop over one of the renderer's perf workloads, for profilers (`perf record`, callgrind):
//! `render_profile depth|uav|uav-rgb|uav-depth|stereo|env-stereo|env-stereo-320 [seconds]` prints the frames per second on one thread.
//! The workloads are those of `perf --only render` (`crates/bench/src/perf/work.rs`).

use sim_worlds::camera::{CameraModel, pinhole};
use sim_worlds::miro::{MiroConfig, MiroEnv, ObsMode};
use sim_worlds::render::{RenderSettings, Renderer, depth_image, rgb_image};
use sim_worlds::scene::Scene;
use sim_worlds::{Pose2, uav};
use std::hint::black_box;
use std::time::Instant;
use stereo_vision::Distortion;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(String::as_str).unwrap_or("depth");
    let secs: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let scene = Scene::builtin("miro_room").unwrap();
    let r = Renderer::new(&scene);
    let env = MiroEnv::new(MiroConfig::room(ObsMode::Stereo), 1).unwrap();
    let (left, right) = env.eye_poses(Pose2::new(3.5, 6.5, -2.0));
    let mut work: Box<dyn FnMut()> = match what {
        "depth" => {
            let cam = CameraModel::new(pinhole(84, 84, 90.0, Distortion::NONE).unwrap());
            let mut d = depth_image(84, 84);
            let s = RenderSettings { parallel: false, ..Default::default() };
            Box::new(move || {
                r.render(&cam, &left, &s, None, Some(&mut d));
                black_box(&d);
            })
        }
        "stereo" => {
            let cfg = MiroConfig { width: 640, height: 360, ..MiroConfig::room(ObsMode::Stereo) };
            let cam = CameraModel::new(sim_worlds::miro::eye_camera(&cfg).unwrap());
            let s = RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel: false };
            let (mut a, mut b) = (rgb_image(640, 360), rgb_image(640, 360));
            Box::new(move || {
                r.render(&cam, &left, &s, Some(&mut a), None);
                r.render(&cam, &right, &s, Some(&mut b), None);
                black_box((&a, &b));
            })
        }
        "uav" => {
            let cfg = uav::UavConfig { parallel_render: false, ..Default::default() };
            let mut env = uav::UavEnv::new(cfg, 1).unwrap();
            rl_core::Env::reset(&mut env, Some(1)).unwrap();
            Box::new(move || {
                black_box(env.capture().unwrap());
            })
        }
        "uav-rgb" | "uav-depth" => {
            // the UAV camera's render alone (RGB, or depth only: the tracing without the shading)
            let cfg = uav::UavConfig { parallel_render: false, ..Default::default() };
            let mut env = uav::UavEnv::new(cfg, 1).unwrap();
            rl_core::Env::reset(&mut env, Some(1)).unwrap();
            let r = Renderer::new(&env.course().scene);
            let cam = env.observer().camera.model.clone();
            let pose = env.observer().camera.pose(&env.flight().pose());
            let s = RenderSettings { parallel: false, ..Default::default() };
            let (mut a, mut d) =
                (rgb_image(cam.width(), cam.height()), depth_image(cam.width(), cam.height()));
            let rgb = what == "uav-rgb";
            Box::new(move || {
                if rgb {
                    r.render(&cam, &pose, &s, Some(&mut a), None);
                } else {
                    r.render(&cam, &pose, &s, None, Some(&mut d));
                }
                black_box((&a, &d));
            })
        }
        "env-stereo" | "env-stereo-320" => {
            // a whole MiRo stereo step on one thread (render both eyes' spans, remap, BM, cells),
            // as `env/miro-room-stereo-640x360` of `perf --only env`
            let (w, h) = if what == "env-stereo" { (640, 360) } else { (320, 180) };
            let cfg = MiroConfig {
                width: w,
                height: h,
                parallel_render: false,
                record: false,
                ..MiroConfig::room(ObsMode::Stereo)
            };
            let mut env = MiroEnv::new(cfg, 1).unwrap();
            rl_core::Env::reset(&mut env, Some(1)).unwrap();
            let mut k = 0u32;
            Box::new(move || {
                k += 1;
                let a = if k.is_multiple_of(5) { sim_worlds::miro::LEFT } else { sim_worlds::miro::FORWARD };
                let s = rl_core::Env::step(&mut env, a).unwrap();
                if s.done() {
                    rl_core::Env::reset(&mut env, None).unwrap();
                }
                black_box(s.reward);
            })
        }
        _ => panic!("depth, uav, uav-rgb, uav-depth, stereo, env-stereo or env-stereo-320"),
    };
    work();
    let t = Instant::now();
    let mut n = 0u64;
    while t.elapsed().as_secs_f64() < secs {
        work();
        n += 1;
    }
    println!("{what}: {:.1} frames/s", n as f64 / t.elapsed().as_secs_f64());
}
