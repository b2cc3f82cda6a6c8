//! Criterion benches: forward kinematics of every asset, the Jacobian and IK of TAL BRABO.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use robots::{IkOptions, IkTarget, Robot, assets};

fn mid_config(r: &Robot) -> Vec<f64> {
    r.dof_limits()
        .iter()
        .map(
            |l| {
                if l.lower.is_finite() && l.upper.is_finite() { 0.5 * (l.lower + l.upper) + 0.1 } else { 0.3 }
            },
        )
        .collect()
}

fn fk(c: &mut Criterion) {
    let robots = [
        ("miro", assets::miro().unwrap()),
        ("tal_brabo", assets::tal_brabo().unwrap()),
        ("robobo", assets::robobo().unwrap()),
        ("quadrotor", assets::quadrotor().unwrap()),
    ];
    for (name, r) in &robots {
        let q = mid_config(r);
        let mut out = Vec::new();
        c.bench_function(&format!("fk_all_links/{name}"), |b| {
            b.iter(|| {
                r.forward_kinematics_into(black_box(&q), &mut out).unwrap();
                black_box(out[out.len() - 1]);
            })
        });
    }
    let miro = assets::miro().unwrap();
    let q = mid_config(&miro);
    let cam = miro.link_index("camera_left").unwrap();
    c.bench_function("fk_one_link/miro_camera_left", |b| {
        b.iter(|| black_box(miro.link_pose_by_index(black_box(&q), cam).unwrap()))
    });
}

fn ik(c: &mut Criterion) {
    let r = assets::tal_brabo().unwrap();
    let goal_q = [0.3, -0.4, 0.8, 0.2, -0.5];
    let goal = r.link_pose(&goal_q, "link_5").unwrap();
    let opts = IkOptions::default();
    let id = r.link_index("link_5").unwrap();
    c.bench_function("jacobian/tal_brabo", |b| {
        b.iter(|| black_box(r.jacobian_by_index(black_box(&goal_q), id, DVec3::ZERO).unwrap()))
    });
    c.bench_function("ik_position/tal_brabo", |b| {
        b.iter(|| {
            let mut q = r.zero_config();
            r.inverse_kinematics("link_5", &IkTarget::Position(goal.translation), &mut q, &opts).unwrap();
            black_box(q)
        })
    });
    c.bench_function("ik_pose/tal_brabo", |b| {
        b.iter(|| {
            let mut q = r.zero_config();
            r.inverse_kinematics("link_5", &IkTarget::Pose(goal), &mut q, &opts).unwrap();
            black_box(q)
        })
    });
}

criterion_group!(benches, fk, ik);
criterion_main!(benches);
