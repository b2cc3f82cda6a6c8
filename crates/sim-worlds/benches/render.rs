//! Renderer and environment throughput: `render/miro-stereo-640x360`, `render/miro-stereo-160x90`
//! (stereo pairs/s, both eyes RGB), `render/depth-84x84` (frames/s), parry vs the fast renderer on
//! the same frame, and `env/miro-room-stereo`, `env/miro-room-depth` (steps/s, observation included).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use rl_core::Env;
use sim_worlds::camera::{CameraModel, Intrinsics, look_at};
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode};
use sim_worlds::render::{DepthImage, RenderSettings, Renderer, RgbImage};
use sim_worlds::scene::Scene;
use sim_worlds::world::{Pose2, World};
use std::hint::black_box;

fn render_benches(c: &mut Criterion) {
    let scene = Scene::builtin("miro_room").unwrap();
    let r = Renderer::new(&scene);
    let env = MiroEnv::new(MiroConfig::room(ObsMode::Stereo), 1).unwrap();
    let (l, rp) = env.eye_poses(Pose2::new(3.5, 6.5, -2.0));
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    for (w, h) in [(640u32, 360u32), (160, 90)] {
        let cam = CameraModel::new(
            Intrinsics::from_hfov(w, h, 116.0).with_distortion([-0.05, 0.01, 0.0, 0.0, 0.0]),
        );
        let s = RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel: true };
        let mut a = RgbImage::new(w, h);
        let mut b = RgbImage::new(w, h);
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("miro-stereo-{w}x{h}"), |bch| {
            bch.iter(|| {
                r.render(&cam, &l, &s, Some(&mut a), None);
                r.render(&cam, &rp, &s, Some(&mut b), None);
                black_box((&a, &b));
            })
        });
    }
    let cam = CameraModel::new(Intrinsics::from_hfov(84, 84, 90.0));
    let mut d = DepthImage::new(84, 84);
    let s = RenderSettings { parallel: false, ..Default::default() };
    g.throughput(Throughput::Elements(2));
    // two frames at once, one per core (the way vectorised envs use it)
    g.bench_function("depth-84x84", |bch| {
        let mut d2 = DepthImage::new(84, 84);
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
    let cam = CameraModel::new(Intrinsics::from_hfov(320, 180, 116.0));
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
        env.reset(Some(1));
        let mut k = 0usize;
        g.bench_function(name, |bch| {
            bch.iter(|| {
                k += 1;
                let s = env.step(if k.is_multiple_of(5) { LEFT } else { FORWARD }).unwrap();
                if s.done() {
                    env.reset(None);
                }
                black_box(s.reward)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, render_benches, env_benches);
criterion_main!(benches);
