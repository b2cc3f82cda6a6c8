//! Renderer and environment throughput: `render/miro-stereo-640x360`, `render/miro-stereo-160x90`
//! (stereo pairs/s, both eyes RGB), `render/depth-84x84` (frames/s), parry vs the fast renderer on
//! the same frame, and `env/miro-room-stereo`, `env/miro-room-depth` (steps/s, observation included).

use criterion::{Criterion, Throughput, criterion_group};
use glam::Vec3;
use rl_core::Env;
use sim_worlds::Pose2;
use sim_worlds::camera::{CameraModel, look_at, pinhole};
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode};
use sim_worlds::render::{RenderSettings, Renderer, depth_image, rgb_image};
use sim_worlds::scene::Scene;
use sim_worlds::world::World;
use std::hint::black_box;
use stereo_vision::Distortion;

fn render_benches(c: &mut Criterion) {
    let scene = Scene::builtin("miro_room").unwrap();
    let r = Renderer::new(&scene);
    let env = MiroEnv::new(MiroConfig::room(ObsMode::Stereo), 1).unwrap();
    let (l, rp) = env.eye_poses(Pose2::new(3.5, 6.5, -2.0));
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    for (w, h) in [(640usize, 360usize), (160, 90)] {
        let cam = CameraModel::new(
            pinhole(w, h, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
        );
        let s = RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel: true };
        let mut a = rgb_image(w, h);
        let mut b = rgb_image(w, h);
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("miro-stereo-{w}x{h}"), |bch| {
            bch.iter(|| {
                r.render(&cam, &l, &s, Some(&mut a), None);
                r.render(&cam, &rp, &s, Some(&mut b), None);
                black_box((&a, &b));
            })
        });
    }
    let cam = CameraModel::new(pinhole(84, 84, 90.0, Distortion::NONE).unwrap());
    let mut d = depth_image(84, 84);
    let s = RenderSettings { parallel: false, ..Default::default() };
    g.throughput(Throughput::Elements(2));
    // two frames at once, one per core (the way vectorised envs use it)
    g.bench_function("depth-84x84", |bch| {
        let mut d2 = depth_image(84, 84);
        bch.iter(|| {
            rayon::join(
                || r.render(&cam, &l, &s, None, Some(&mut d)),
                || r.render(&cam, &rp, &s, None, Some(&mut d2)),
            );
            black_box((&d, &d2));
        })
    });
    // the same 320x180 depth frame by parry and by the fast renderer
    let world = World::new(scene.clone());
    let cam = CameraModel::new(pinhole(320, 180, 116.0, Distortion::NONE).unwrap());
    let pose = look_at(Vec3::new(3.5, 6.5, 0.25), Vec3::new(2.0, 4.0, 0.3), Vec3::Z);
    g.throughput(Throughput::Elements(1));
    g.bench_function("parry-depth-320x180", |bch| bch.iter(|| black_box(world.reference_depth(&cam, &pose))));
    g.bench_function("fast-depth-320x180", |bch| bch.iter(|| black_box(r.render_depth(&cam, &pose, true))));
    g.finish();
}

fn env_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("env");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1));
    for (name, obs) in [("miro-room-stereo", ObsMode::Stereo), ("miro-room-depth", ObsMode::Depth)] {
        let mut env = MiroEnv::new(MiroConfig::room(obs), 1).unwrap();
        env.reset(Some(1)).unwrap();
        let mut k = 0usize;
        g.bench_function(name, |bch| {
            bch.iter(|| {
                k += 1;
                let s = env.step(if k.is_multiple_of(5) { LEFT } else { FORWARD }).unwrap();
                if s.done() {
                    env.reset(None).unwrap();
                }
                black_box(s.reward)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, render_benches, env_benches);

/// `RENDER_PROFILE=<pairs>` renders that many 640x360 stereo pairs (and as many 160x90 pairs
/// and 84x84 depth frames, times 10) on the calling thread and exits: a fixed amount of work for
/// instruction counts (callgrind, `perf stat`), independent of the machine's load.
fn profile(n: usize) {
    let scene = Scene::builtin("miro_room").unwrap();
    let r = Renderer::new(&scene);
    let env = MiroEnv::new(MiroConfig::room(ObsMode::Stereo), 1).unwrap();
    let (l, rp) = env.eye_poses(Pose2::new(3.5, 6.5, -2.0));
    let which = std::env::var("RENDER_PROFILE_ONLY").unwrap_or_default();
    let s = RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel: false };
    let mut sum = 0u64;
    for (w, h, k) in [(640usize, 360usize, n), (160, 90, 10 * n)] {
        if !which.is_empty() && which != format!("{w}x{h}") {
            continue;
        }
        let cam = CameraModel::new(
            pinhole(w, h, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
        );
        let mut a = rgb_image(w, h);
        let mut b = rgb_image(w, h);
        let t0 = std::time::Instant::now();
        for _ in 0..k {
            r.render(&cam, &l, &s, Some(&mut a), None);
            r.render(&cam, &rp, &s, Some(&mut b), None);
            sum += a.data().iter().chain(b.data()).map(|&v| v as u64).sum::<u64>();
        }
        let dt = t0.elapsed().as_secs_f64();
        let fnv = a
            .data()
            .iter()
            .chain(b.data())
            .fold(0xcbf2_9ce4_8422_2325u64, |h, &v| (h ^ v as u64).wrapping_mul(0x100_0000_01b3));
        if let Ok(dir) = std::env::var("RENDER_PROFILE_DUMP") {
            for (img, eye) in [(&a, "left"), (&b, "right")] {
                let mut f = format!("P6\n{w} {h}\n255\n").into_bytes();
                f.extend_from_slice(img.data());
                std::fs::write(format!("{dir}/{eye}_{w}x{h}.ppm"), f).unwrap();
            }
        }
        println!("stereo {w}x{h}: {k} pairs, {:.2} pairs/s (1 thread), image hash {fnv:016x}", k as f64 / dt);
    }
    if which == "trace" {
        // the ray casting alone: both eyes at 640x360, depth only
        let cam = CameraModel::new(
            pinhole(640, 360, 116.0, Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0])).unwrap(),
        );
        let mut d = depth_image(640, 360);
        for _ in 0..n {
            r.render(&cam, &l, &s, None, Some(&mut d));
            r.render(&cam, &rp, &s, None, Some(&mut d));
            sum += d.data()[42 * 84 + 42].to_bits() as u64;
        }
    }
    if which.is_empty() || which == "depth" {
        let cam = CameraModel::new(pinhole(84, 84, 90.0, Distortion::NONE).unwrap());
        let mut d = depth_image(84, 84);
        let s = RenderSettings { parallel: false, ..Default::default() };
        let t0 = std::time::Instant::now();
        for _ in 0..10 * n {
            r.render(&cam, &l, &s, None, Some(&mut d));
            sum += d.data()[42 * 84 + 42].to_bits() as u64;
        }
        let dt = t0.elapsed().as_secs_f64();
        println!("depth 84x84: {} frames, {:.0} frames/s (1 thread)", 10 * n, 10.0 * n as f64 / dt);
    }
    println!("checksum {sum}");
}

fn main() {
    if let Some(n) = std::env::var("RENDER_PROFILE").ok().and_then(|v| v.parse().ok()) {
        profile(n);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
