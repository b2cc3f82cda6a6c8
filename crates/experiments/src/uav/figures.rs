//! Figures: Fig. 5-style convergence curves of the three learners (training-episode return over
//! training, mean over seeds), the mean Q over training, and Fig. 6-style routes of the first
//! seed's first test flight in each scene — a top view over the course's floor plan, a side view
//! (height along the course, over the obstacles' profiles) and the greedy Q-value along the path.

use super::config::{Plan, SceneKey};
use super::job::{self, JobResult};
use super::report::return_curve;
use crate::plot::{PALETTE, Series, Style, line_chart};
use anyhow::{Context, Result};
use glam::Vec3;
use robots::Pose2;
use sim_worlds::World;
use sim_worlds::record::{PlottedRoute, Route, StepRecord, plot_routes};
use sim_worlds::scene::Shape as SceneShape;
use std::path::{Path, PathBuf};

fn series(label: String, points: Vec<(f64, f64)>, k: usize) -> Series {
    Series { label, points, color: PALETTE[k % PALETTE.len()], style: Style::Line }
}

/// Mean over jobs of per-job binned curves (bins present in at least one job).
fn mean_curve(curves: &[Vec<(f64, f64)>]) -> Vec<(f64, f64)> {
    let mut xs: Vec<f64> = curves.iter().flat_map(|c| c.iter().map(|p| p.0)).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs.into_iter()
        .map(|x| {
            let v: Vec<f64> =
                curves.iter().filter_map(|c| c.iter().find(|p| p.0 == x).map(|p| p.1)).collect();
            (x, v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect()
}

/// A 3-D route as a floor-plan [`Route`] (heading along the flown segment).
fn floor_route(scene: &str, pts: &[job::RoutePoint]) -> Route {
    let mut r = Route::new(scene);
    for (i, p) in pts.iter().enumerate() {
        let yaw = pts.get(i + 1).map_or(0.0, |n| ((n.y - p.y) as f64).atan2((n.x - p.x) as f64));
        r.records.push(StepRecord {
            step: i,
            pose: Pose2 { x: p.x as f64, y: p.y as f64, yaw },
            action: (i > 0).then_some(p.action as usize),
            reward: 0.0,
            collided: false,
        });
    }
    r
}

/// The outline of scene object `i` seen from the side (x, z), above the floor: a sphere's circle;
/// any other shape its bounding box, which is its silhouette for the upright cylinders and the
/// cuboids the courses are built of (a bound for a rotated cuboid).
fn side_outline(world: &World, i: usize) -> Vec<(f64, f64)> {
    let object = world.scene.objects.get(i);
    if let Some(SceneShape::Sphere { radius }) = object.map(|o| &o.shape) {
        let (c, r) = (object.map_or(Vec3::ZERO, |o| o.position), *radius as f64);
        return (0..=48)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 48.0;
                (c.x as f64 + r * a.cos(), (c.z as f64 + r * a.sin()).max(0.0))
            })
            .collect();
    }
    match world.bounds(i) {
        Some((lo, hi)) => {
            let (x0, x1, z0, z1) = (lo.x as f64, hi.x as f64, (lo.z as f64).max(0.0), hi.z as f64);
            vec![(x0, z0), (x0, z1), (x1, z1), (x1, z0), (x0, z0)]
        }
        None => Vec::new(),
    }
}

/// Every figure; returns their paths.
pub fn all(out: &Path, plan: &Plan, jobs: &[JobResult]) -> Result<Vec<PathBuf>> {
    let mut figs = Vec::new();
    let mut conv = Vec::new();
    let mut qs = Vec::new();
    for (k, &l) in plan.learners.iter().enumerate() {
        let js: Vec<&JobResult> = jobs.iter().filter(|j| j.spec.learner == l).collect();
        let curves: Vec<_> = js.iter().map(|j| return_curve(j, plan.train_steps, plan.curve_every)).collect();
        conv.push(series(l.label().to_string(), mean_curve(&curves), k));
        let q: Vec<_> =
            js.iter().map(|j| j.loss.iter().map(|r| (r.step as f64, r.q_mean)).collect()).collect();
        qs.push(series(l.label().to_string(), mean_curve(&q), k));
    }
    let path = out.join("convergence.png");
    line_chart(
        &path,
        "Training-episode return on the training course (mean over seeds)",
        "training step",
        "episode return",
        &conv,
        (900, 560),
    )?;
    figs.push(path);
    if qs.iter().any(|s| !s.points.is_empty()) {
        let path = out.join("q_training.png");
        line_chart(&path, "Mean Q(s, a) of the training batches", "training step", "Q", &qs, (900, 560))?;
        figs.push(path);
    }
    let first = plan.seeds.first().copied().unwrap_or(0);
    for scene in SceneKey::ALL {
        let env = job::make_env(plan, scene, 0)?;
        let mine: Vec<(usize, &JobResult)> = plan
            .learners
            .iter()
            .enumerate()
            .filter_map(|(k, &l)| {
                jobs.iter().find(|j| j.spec.learner == l && j.spec.seed == first).map(|j| (k, j))
            })
            .collect();
        let mut routes = Vec::new();
        let (mut side, mut qline) = (Vec::new(), Vec::new());
        for &(k, j) in &mine {
            if let Some(t) = j.test(scene) {
                routes.push((k, floor_route(scene.course(), &t.route)));
                let label = j.spec.learner.label().to_string();
                side.push(series(
                    label.clone(),
                    t.route.iter().map(|p| (p.x as f64, p.z as f64)).collect(),
                    k,
                ));
                qline.push(series(
                    label,
                    t.route.iter().filter_map(|p| p.q.map(|q| (p.x as f64, q as f64))).collect(),
                    k,
                ));
            }
        }
        let plotted: Vec<PlottedRoute> = routes
            .iter()
            .map(|(k, r)| PlottedRoute { route: r, color: [PALETTE[*k].0, PALETTE[*k].1, PALETTE[*k].2] })
            .collect();
        let path = out.join(format!("route_top_{}.png", scene.key()));
        plot_routes(&path, env.world(), &plotted, 20.0).with_context(|| format!("{}", path.display()))?;
        figs.push(path);
        // the obstacles' profiles: every object of an obstacle outlined in the x–z plane
        for o in &env.course().obstacles {
            for (n, i) in o.objects.clone().enumerate() {
                side.push(Series {
                    label: if n == 0 { o.kind.name().to_string() } else { String::new() },
                    points: side_outline(env.world(), i),
                    color: plotters::style::RGBColor(150, 150, 150),
                    style: Style::Thin,
                });
            }
        }
        let path = out.join(format!("route_side_{}.png", scene.key()));
        let title = format!("{}: height along the course, first test flight", scene.course());
        line_chart(&path, &title, "x (m)", "z (m)", &side, (900, 420))?;
        figs.push(path);
        if qline.iter().any(|s| !s.points.is_empty()) {
            let path = out.join(format!("q_path_{}.png", scene.key()));
            let title = format!("{}: greedy Q along the first test flight", scene.course());
            line_chart(&path, &title, "x (m)", "max Q", &qline, (900, 420))?;
            figs.push(path);
        }
    }
    Ok(figs)
}
