//! Figures: Fig. 3.5-style training curves (mean training-episode return over training, per policy
//! and per γ), Fig. 3.6-style top views of each policy's first test route in each world, and depth
//! frames as the robot sees them, and where along the Generic track the test episodes collided.

use super::config::{Plan, Policy};
use super::job::{self, JobResult};
use super::report::Summary;
use crate::plot::{PALETTE, Series, Style, line_chart};
use anyhow::{Context, Result};
use rl_core::Env;
use sim_worlds::record::{PlottedRoute, plot_routes, write_depth_png};
use sim_worlds::simnav::{MapKind, SimnavEnv};
use std::path::{Path, PathBuf};

/// Mean return of the training episodes ending in each bin of `every` steps, averaged over jobs.
fn curve(jobs: &[&JobResult], steps: u64, every: u64) -> Vec<(f64, f64)> {
    let bins = steps.div_ceil(every) as usize;
    let mut out = Vec::new();
    for b in 0..bins {
        let (lo, hi) = (b as u64 * every, (b as u64 + 1) * every);
        let mut per_job = Vec::new();
        for j in jobs {
            let r: Vec<f64> = j
                .episodes
                .iter()
                .filter(|e| e.end_step > lo && e.end_step <= hi)
                .map(|e| e.total_reward)
                .collect();
            if !r.is_empty() {
                per_job.push(r.iter().sum::<f64>() / r.len() as f64);
            }
        }
        if !per_job.is_empty() {
            out.push((hi as f64, per_job.iter().sum::<f64>() / per_job.len() as f64));
        }
    }
    out
}

fn series(label: String, points: Vec<(f64, f64)>, k: usize) -> Series {
    Series { label, points, color: PALETTE[k % PALETTE.len()], style: Style::Line }
}

/// A line chart of the series that have points, added to `figs`; none when no series has any (a
/// policy left out by `--policies`, a γ sweep or "ends" no job recorded).
fn chart(
    figs: &mut Vec<PathBuf>,
    path: PathBuf,
    title: &str,
    [x, y]: [&str; 2],
    mut ser: Vec<Series>,
) -> Result<()> {
    ser.retain(|s| !s.points.is_empty());
    if !ser.is_empty() {
        line_chart(&path, title, x, y, &ser, (900, 560))?;
        figs.push(path);
    }
    Ok(())
}

/// Every figure; returns their paths.
pub fn all(out: &Path, plan: &Plan, jobs: &[JobResult], s: &Summary) -> Result<Vec<PathBuf>> {
    let mut figs = Vec::new();
    // training curves of the three policies
    let mut ser = Vec::new();
    for (k, p) in Policy::ALL.into_iter().enumerate() {
        let js: Vec<&JobResult> = jobs.iter().filter(|j| j.spec.policy == p && j.spec.both_maps).collect();
        ser.push(series(
            format!("{} ({})", p.label(), p.train_map().key()),
            curve(&js, plan.train_steps, plan.curve_every),
            k,
        ));
    }
    let title = "Training-episode return (mean over seeds)";
    chart(&mut figs, out.join("training_curves.png"), title, ["training step", "episode return"], ser)?;
    // the γ sweep
    let mut ser = Vec::new();
    let sweep = plan.sweep_policy;
    let mut variants: Vec<(f32, bool)> = plan.gamma_sweep.iter().map(|&g| (g, true)).collect();
    if plan.plain_head
        && let Some(&g) = plan.gamma_sweep.first()
    {
        variants.insert(0, (g, false));
    }
    for (k, (g, d)) in variants.into_iter().enumerate() {
        let js: Vec<&JobResult> = jobs
            .iter()
            .filter(|j| j.spec.policy == sweep && j.spec.gamma == g && j.spec.dueling == d)
            .collect();
        let head = if d { "dueling" } else { "plain head" };
        ser.push(series(format!("γ = {g} ({head})"), curve(&js, plan.train_steps, plan.curve_every), k));
    }
    let title = format!("γ sweep: {} training-episode return", sweep.label());
    chart(&mut figs, out.join("gamma_sweep.png"), &title, ["training step", "episode return"], ser)?;
    // where along the Generic track the test episodes collided (when the jobs recorded it)
    let ser: Vec<Series> = Policy::ALL
        .into_iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let e = &s.cell(p, MapKind::Generic).ends;
            (e.episodes > 0).then(|| {
                let mut seen = 0;
                let points = (0..plan.generic.generic.blocks)
                    .map(|b| {
                        seen += e.collision_blocks.get(b).copied().unwrap_or(0);
                        (b as f64, seen as f64 / e.episodes as f64)
                    })
                    .collect();
                series(p.label().to_string(), points, k)
            })
        })
        .collect();
    chart(
        &mut figs,
        out.join("collisions_by_block.png"),
        "Generic maps: share of test episodes ended by a collision by each block",
        ["track block (0 = the begin block)", "share of test episodes"],
        ser,
    )?;
    // routes of the first seed's first test episode
    let first = plan.seeds.first().copied().unwrap_or(0);
    let seed0 = job::eval_seeds(plan).first().copied().unwrap_or(0);
    for map in [MapKind::Corridor, MapKind::Generic] {
        // the world of the first test episode (the Generic map depends on the episode's seed)
        let mut env = SimnavEnv::new(
            plan.env_config(map, Policy::PCor, false),
            super::config::stream(plan.eval_seed, 1),
        )?;
        env.reset(Some(seed0)).map_err(|e| anyhow::anyhow!("{e}"))?;
        let routes: Vec<(Policy, &JobResult)> = Policy::ALL
            .into_iter()
            .filter_map(|p| {
                jobs.iter()
                    .find(|j| j.spec.policy == p && j.spec.both_maps && j.spec.seed == first)
                    .map(|j| (p, j))
            })
            .collect();
        for (k, (p, j)) in routes.iter().enumerate() {
            if let Some(t) = j.test(map) {
                let path = out.join(format!("route_{}_{}.png", p.key(), map.key()));
                let r = [PlottedRoute { route: &t.route, color: [PALETTE[k].0, PALETTE[k].1, PALETTE[k].2] }];
                plot_routes(&path, env.world(), &r, 20.0).with_context(|| format!("{}", path.display()))?;
                figs.push(path);
            }
        }
        let path = out.join(format!("depth_{}.png", map.key()));
        write_depth_png(&path, &env.depth(), plan.corridor.max_depth_m)?;
        figs.push(path);
    }
    Ok(figs)
}
