//! A loop over one of the renderer's perf workloads, for profilers (`perf record`, callgrind):
//! `render_profile depth|uav|uav-rgb|uav-depth|stereo|stereo-depth|env-stereo|env-stereo-320 [seconds|xN]` prints the frames
//! (or, for `env-stereo`, the MiRo stereo environment's steps at 640 × 360; `-320`: 320 × 180) per
//! second on one thread.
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
    // `[seconds]`, or `xN` for exactly N frames (for instruction counts)
    let (secs, count): (f64, Option<u64>) = match args.get(2).and_then(|s| s.strip_prefix('x')) {
        Some(n) => (f64::INFINITY, n.parse().ok()),
        None => (args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3.0), None),
    };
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
        "stereo" | "stereo-depth" => {
            // the MiRo eyes at 640 x 360 (RGB with noise; `-depth`: depth only, the tracing alone)
            let rgb = what == "stereo";
            let cfg = MiroConfig { width: 640, height: 360, ..MiroConfig::room(ObsMode::Stereo) };
            let cam = CameraModel::new(sim_worlds::miro::eye_camera(&cfg).unwrap());
            let s = RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel: false };
            let (mut a, mut b) = (rgb_image(640, 360), rgb_image(640, 360));
            let (mut da, mut db) = (depth_image(640, 360), depth_image(640, 360));
            Box::new(move || {
                if rgb {
                    r.render(&cam, &left, &s, Some(&mut a), None);
                    r.render(&cam, &right, &s, Some(&mut b), None);
                } else {
                    r.render(&cam, &left, &s, None, Some(&mut da));
                    r.render(&cam, &right, &s, None, Some(&mut db));
                }
                black_box((&a, &b, &da, &db));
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
            // whole env steps: both eyes' spans, rectification, StereoBM, depth and the cells
            let (width, height) = if what == "env-stereo" { (640, 360) } else { (320, 180) };
            let cfg =
                MiroConfig { width, height, parallel_render: false, ..MiroConfig::room(ObsMode::Stereo) };
            let mut env = MiroEnv::new(cfg, 1).unwrap();
            rl_core::Env::reset(&mut env, Some(1)).unwrap();
            let mut k = 0usize;
            // RENDER_PROFILE_OBS=1 prints every step's observation bits (to compare two builds)
            let print = std::env::var_os("RENDER_PROFILE_OBS").is_some();
            Box::new(move || {
                // turn on the spot, with a step forward now and then
                k += 1;
                let action =
                    if k.is_multiple_of(4) { sim_worlds::miro::FORWARD } else { sim_worlds::miro::LEFT };
                let s = rl_core::Env::step(&mut env, action).unwrap();
                if s.terminated || s.truncated {
                    rl_core::Env::reset(&mut env, None).unwrap();
                }
                if print {
                    let bits: Vec<String> = s.obs.iter().map(|v| format!("{:08x}", v.to_bits())).collect();
                    println!("step {k}: {}", bits.join(" "));
                }
                black_box(s.obs);
            })
        }
        _ => panic!("depth, uav, uav-rgb, uav-depth, stereo, stereo-depth, env-stereo or env-stereo-320"),
    };
    work();
    let t = Instant::now();
    let cpu0 = thread_cpu_seconds();
    let mut n = 0u64;
    while t.elapsed().as_secs_f64() < secs && count.is_none_or(|c| n < c) {
        work();
        n += 1;
    }
    let unit = if what.starts_with("env") { "steps" } else { "frames" };
    let wall = t.elapsed().as_secs_f64();
    // on a shared machine the rate per second of this thread's CPU time is the steadier figure
    let cpu = match (cpu0, thread_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => format!(", {:.1} per CPU second", n as f64 / (b - a)),
        _ => String::new(),
    };
    println!("{what}: {:.1} {unit}/s{cpu}", n as f64 / wall);
}

/// This thread's user + system CPU time (Linux `/proc`, 10 ms ticks); `None` elsewhere.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // the fields after the command name (which is in parentheses and may hold spaces)
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
