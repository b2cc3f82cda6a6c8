//! Criterion benches of the workspace's hot paths, on the same deterministic workloads as
//! `cargo xtask perf` (`bench::perf::work`) and under the same names:
//! `nets/train_step/<shape>`, `rl/dqn_update/…`, `rl/replay_sample/…`, `env/<env>`,
//! `render/<frame>`, `stereo/<bm|sgbm>/<WxH>`, `robots/fk/<robot>`, `robots/ik/…`.
//! The crates' own benches stay where they are; this file gathers them under one naming scheme.
//!
//! `cargo bench -p bench --bench hot_paths [-- FILTER]`

use bench::perf::work;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn nets(c: &mut Criterion) {
    let mut g = c.benchmark_group("nets/train_step");
    for sh in work::net_shapes() {
        let mut st = work::NetStep::new(&sh).expect("net shape builds");
        g.throughput(Throughput::Elements(sh.batch as u64));
        g.bench_function(sh.name, |b| b.iter(|| black_box(st.step().expect("train step"))));
    }
    g.finish();
}

fn rl(c: &mut Criterion) {
    let mut d = work::DqnUpdate::new().expect("dqn");
    c.benchmark_group("rl/dqn_update")
        .bench_function("cartpole_256x256_b64", |b| b.iter(|| black_box(d.step().expect("update"))));
    let mut r = work::ReplaySample::new().expect("replay");
    c.benchmark_group("rl/replay_sample").bench_function("b64_of_100k", |b| b.iter(|| black_box(r.sample())));
    let mut g = c.benchmark_group("env");
    let mut q = work::GridQ::new().expect("grid");
    g.throughput(Throughput::Elements(100_000));
    g.bench_function("grid-q-learning", |b| b.iter(|| black_box(q.run(100_000).expect("grid run"))));
    let mut cp = work::CartPoleSteps::default();
    g.throughput(Throughput::Elements(1000));
    g.bench_function("cartpole", |b| {
        b.iter(|| {
            for _ in 0..1000 {
                black_box(cp.step());
            }
        })
    });
    g.finish();
}

fn sim(c: &mut Criterion) {
    let mut g = c.benchmark_group("env");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1));
    for (name, obs) in
        [("miro-room-depth", sim_worlds::ObsMode::Depth), ("miro-room-stereo", sim_worlds::ObsMode::Stereo)]
    {
        let mut m = work::MiroSteps::new(obs, 0, 0).expect("miro env");
        g.bench_function(name, |b| b.iter(|| black_box(m.step().expect("step"))));
    }
    g.finish();
    let rw = work::RenderWork::new().expect("renderer");
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    g.throughput(Throughput::Elements(1));
    for (w, h) in [(640u32, 360u32), (160, 90)] {
        let mut sr = rw.stereo(w, h, true);
        g.bench_function(format!("miro-stereo-{w}x{h}"), |b| b.iter(|| black_box(sr.render())));
    }
    let mut d = rw.depth84();
    g.throughput(Throughput::Elements(2));
    g.bench_function("depth-84x84", |b| b.iter(|| black_box(d.two())));
    g.finish();
}

fn stereo(c: &mut Criterion) {
    for (w, h) in [(640usize, 360usize), (741, 500)] {
        let sw = work::StereoWork::new(w, h);
        let mut g = c.benchmark_group("stereo");
        g.sample_size(20);
        g.throughput(Throughput::Elements((w * h) as u64));
        g.bench_function(format!("bm/{w}x{h}"), |b| b.iter(|| black_box(sw.bm().expect("bm"))));
        g.bench_function(format!("sgbm/{w}x{h}"), |b| b.iter(|| black_box(sw.sgbm().expect("sgbm"))));
        g.finish();
    }
}

fn robots(c: &mut Criterion) {
    let mut g = c.benchmark_group("robots/fk");
    for (name, r) in work::robots().expect("robot assets") {
        let q = work::mid_config(&r);
        let mut out = Vec::new();
        g.bench_function(name, |b| {
            b.iter(|| {
                r.forward_kinematics_into(black_box(&q), &mut out).expect("fk");
                black_box(&out);
            })
        });
    }
    g.finish();
    let ik = work::IkSolve::new().expect("ik");
    c.benchmark_group("robots/ik")
        .bench_function("tal_brabo_pose", |b| b.iter(|| black_box(ik.solve().expect("ik"))));
}

criterion_group!(benches, nets, rl, sim, stereo, robots);
criterion_main!(benches);
