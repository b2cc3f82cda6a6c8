//! The figures: Fig. 12-style training curves with their slope lines, the DQN cost curve, Fig.
//! 13-style routes over the floor plans, and a Fig. 4-style disparity image from the robot's eyes.

use super::config::{Learner, Plan, SceneKind, obs_key};
use super::job::JobResult;
use super::report::{ObsSummary, PAPER_DQN, PAPER_Q, curve_steps};
use crate::plot::{PALETTE, Series, Style, line_chart};
use anyhow::{Context, Result};
use rl_core::Env;
use sim_worlds::RgbImage;
use sim_worlds::World;
use sim_worlds::miro::{MiroEnv, ObsMode};
use sim_worlds::record::{PlottedRoute, colorize, plot_routes, write_disparity_png, write_png};
use sim_worlds::scene::{Object, Shape};
use std::path::{Path, PathBuf};

fn color(l: Learner) -> plotters::style::RGBColor {
    match l {
        Learner::QLearning => PALETTE[3],
        Learner::Dqn => PALETTE[0],
    }
}

fn jobs_of(jobs: &[JobResult], obs: ObsMode, l: Learner) -> Vec<&JobResult> {
    let mut v: Vec<&JobResult> = jobs.iter().filter(|j| j.obs == obs && j.learner == l).collect();
    v.sort_by_key(|j| j.seed);
    v
}

/// Mean over seeds of the cumulative reward curve (all seeds share the sampling grid).
fn mean_curve(jobs: &[&JobResult]) -> Vec<(f64, f64)> {
    let Some(first) = jobs.first() else { return Vec::new() };
    let n = jobs.iter().map(|j| j.train.cum_reward.len()).min().unwrap_or(0);
    let xs = curve_steps(&first.train);
    (0..n)
        .map(|k| (xs[k], jobs.iter().map(|j| j.train.cum_reward[k]).sum::<f64>() / jobs.len() as f64))
        .collect()
}

/// Fig. 12 (top): cumulative total reward vs cumulative steps, mean over seeds, with the fitted
/// lines through the origin and the paper's.
pub fn training_curves(dir: &Path, jobs: &[JobResult], s: &ObsSummary, plan: &Plan) -> Result<PathBuf> {
    let path = dir.join(format!("fig12_training_{}.png", obs_key(s.obs)));
    let x_end = plan.train_steps as f64;
    let mut series = Vec::new();
    for (l, ls) in [(Learner::Dqn, &s.dqn), (Learner::QLearning, &s.q)] {
        let js = jobs_of(jobs, s.obs, l);
        series.push(Series {
            label: format!("{} (mean of {} seeds)", l.label(), js.len()),
            points: mean_curve(&js),
            color: color(l),
            style: Style::Line,
        });
        let b = ls.reward_per_step.mean;
        series.push(Series {
            label: format!("{} slope {:.3}/step", l.label(), b),
            points: vec![(0.0, 0.0), (x_end, b * x_end)],
            color: color(l),
            style: Style::Thin,
        });
    }
    for (name, b, c) in [("paper DQN", PAPER_DQN, PALETTE[4]), ("paper Q-learning", PAPER_Q, PALETTE[5])] {
        series.push(Series {
            label: format!("{name} {b:.3}/step"),
            points: vec![(0.0, 0.0), (x_end, b * x_end)],
            color: c,
            style: Style::Thin,
        });
    }
    line_chart(
        &path,
        &format!("Training in miro-room ({} obs): total reward vs cumulative steps", obs_key(s.obs)),
        "cumulative training steps",
        "cumulative total reward",
        &series,
        (900, 600),
    )?;
    Ok(path)
}

/// Fig. 12 (top, per episode): each episode's total reward at its cumulative end step.
pub fn episode_rewards(dir: &Path, jobs: &[JobResult], obs: ObsMode) -> Result<PathBuf> {
    let path = dir.join(format!("fig12_episodes_{}.png", obs_key(obs)));
    let series: Vec<Series> = [Learner::Dqn, Learner::QLearning]
        .iter()
        .map(|&l| Series {
            label: format!("{} (all seeds)", l.label()),
            points: jobs_of(jobs, obs, l)
                .iter()
                .flat_map(|j| j.train.episodes.iter().map(|e| (e.end_step as f64, e.total_reward)))
                .collect(),
            color: color(l),
            style: Style::Points,
        })
        .collect();
    line_chart(
        &path,
        &format!("Total reward per training episode ({} obs)", obs_key(obs)),
        "cumulative training steps at the episode's end",
        "episode total reward",
        &series,
        (900, 600),
    )?;
    Ok(path)
}

/// Fig. 12 (bottom): DQN's TD loss, mean over seeds per bin, and each seed thin.
pub fn dqn_loss(dir: &Path, jobs: &[JobResult], obs: ObsMode) -> Result<PathBuf> {
    let path = dir.join(format!("fig12_dqn_loss_{}.png", obs_key(obs)));
    let js = jobs_of(jobs, obs, Learner::Dqn);
    let n = js.iter().map(|j| j.train.loss.len()).min().unwrap_or(0);
    let mean: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let x = js[0].train.loss[k].step as f64;
            (x, js.iter().map(|j| j.train.loss[k].td_loss).sum::<f64>() / js.len() as f64)
        })
        .collect();
    let mut series = vec![Series {
        label: format!("DQN TD loss (MSE), mean of {} seeds", js.len()),
        points: mean,
        color: color(Learner::Dqn),
        style: Style::Line,
    }];
    if let Some(j) = js.first() {
        series.push(Series {
            label: format!("seed {}", j.seed),
            points: j.train.loss.iter().map(|r| (r.step as f64, r.td_loss)).collect(),
            color: PALETTE[2],
            style: Style::Thin,
        });
    }
    line_chart(
        &path,
        &format!("DQN cost curve ({} obs)", obs_key(obs)),
        "cumulative training steps",
        "TD loss per bin",
        &series,
        (900, 450),
    )?;
    Ok(path)
}

/// The lowest point of an object (rotation about z only, as in the MiRo scenes).
fn bottom(o: &Object) -> f32 {
    let hz = match o.shape {
        Shape::Cuboid { half_extents } => half_extents.z,
        Shape::Cylinder { half_height, .. } => half_height,
        Shape::Capsule { radius, half_height } => half_height + radius,
        Shape::Sphere { radius } => radius,
    };
    o.position.z - hz
}

/// The scene without what hangs above the robot (the ceiling), for a floor plan.
fn floor_plan(world: &World) -> World {
    let mut scene = world.scene.clone();
    scene.objects.retain(|o| bottom(o) < 1.0);
    World::new(scene)
}

/// Fig. 13: the greedy test routes of the first seed's policy over each scene's floor plan.
pub fn routes(dir: &Path, plan: &Plan, jobs: &[JobResult], obs: ObsMode) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for sc in SceneKind::ALL {
        let env =
            MiroEnv::new(plan.env_config(sc, obs, true), 0).context("building a scene for the route plot")?;
        let plan_world = floor_plan(env.world());
        for l in Learner::ALL {
            let Some(j) =
                jobs_of(jobs, obs, l).into_iter().find(|j| j.test.iter().any(|t| !t.routes.is_empty()))
            else {
                continue;
            };
            let Some(t) = j.test.iter().find(|t| t.scene == sc) else { continue };
            let colors = [[31, 119, 180], [214, 39, 40], [148, 103, 189], [44, 160, 44], [255, 127, 14]];
            let rs: Vec<PlottedRoute> = t
                .routes
                .iter()
                .enumerate()
                .map(|(k, r)| PlottedRoute { route: r, color: colors[k % colors.len()] })
                .collect();
            let path = dir.join(format!("fig13_routes_{}_{}_{}.png", obs_key(obs), l.key(), sc.key()));
            let px = if sc == SceneKind::Arena { 160.0 } else { 80.0 };
            plot_routes(&path, &plan_world, &rs, px)?;
            out.push(path);
        }
    }
    Ok(out)
}

/// Paste an RGB image into an RGB canvas at (x0, y0).
fn paste(canvas: &mut RgbImage, x0: usize, y0: usize, img: &RgbImage) {
    let w = img.width();
    for y in 0..img.height() {
        canvas.row_mut(y0 + y)[x0 * 3..(x0 + w) * 3].copy_from_slice(img.row(y));
    }
}

/// Fig. 4: from the robot's eyes in the room (at the paper's 640 × 360 by default), the left and right eye
/// images, the block-matching disparity of the rectified pair, and the stereo depth beside the
/// ground-truth depth of the cells' crop. Returns (montage, disparity alone).
pub fn disparity(dir: &Path, plan: &Plan) -> Result<(PathBuf, PathBuf)> {
    let mut cfg = plan.env_config(SceneKind::Room, ObsMode::Stereo, true);
    (cfg.width, cfg.height) = plan.figure_size;
    cfg.parallel_render = true;
    let mut env = MiroEnv::new(cfg, plan.eval_seed).context("building the room for the disparity figure")?;
    env.reset(Some(super::config::stream(plan.eval_seed, 100))).context("resetting the room")?;
    let cap = env.capture(7).context("capturing the stereo pair")?;
    let disp = cap.disparity.context("stereo capture without a disparity image")?;
    let (dw, dh) = (disp.width(), disp.height());
    let alone = dir.join("fig4_disparity.png");
    write_disparity_png(&alone, &disp)?;
    let (ew, eh) = cap.left.size();
    let (cw_, ch_) = cap.depth.size();
    let max_m = 5.0;
    let stereo_depth = colorize(&cap.depth, 0.0, max_m);
    let true_depth = colorize(&cap.true_depth, 0.0, max_m);
    let gap = 8;
    let w = (2 * ew + gap).max(dw).max(2 * cw_ + gap);
    let h = eh + gap + dh + gap + ch_;
    let mut canvas = RgbImage::filled(w, h, 3, 255);
    paste(&mut canvas, 0, 0, &cap.left);
    paste(&mut canvas, ew + gap, 0, &cap.right);
    let hi = disp.data().iter().copied().filter(|v| v.is_finite()).fold(0.0f32, f32::max).max(1.0);
    paste(&mut canvas, 0, eh + gap, &colorize(&disp, 0.0, hi));
    let y2 = eh + gap + dh + gap;
    paste(&mut canvas, 0, y2, &stereo_depth);
    if cap.true_depth.size() == (cw_, ch_) {
        paste(&mut canvas, cw_ + gap, y2, &true_depth);
    }
    let montage = dir.join("fig4_eyes_disparity_depth.png");
    write_png(&montage, &canvas)?;
    Ok((montage, alone))
}
