//! Does a trained simnav policy react to the obstacle in front of it? Loads the Table 3.1 policies
//! a run kept (`RUN_DIR/jobs/<hash>/policy.safetensors`), places the robot in the run's Generic
//! maps driving straight at a block's cylinder, and asks each policy for its greedy action at a
//! range of gaps (robot surface to obstacle surface) — then asks again at the same poses in the same
//! maps without their obstacles (`GenericMapConfig::obstacles = false` draws the same tracks). The
//! frame stack holds the frames of the last steps of that straight approach, one forward step
//! (`step_m`) apart (a stack of one for P_Gen1). Prints per policy and gap the share of poses at which the policy drives
//! straight on (action 0: no turn, forward), with and without the obstacle: a policy that sees
//! the cylinder stops driving straight at it as the gap closes, and does not where there is none.
//! Then greedy rollouts from the approach: how often the policy strikes the cylinder it faced, and
//! how (the cylinder still in the camera's field or already beside it, the turns before the strike).
//! A run trained with `--no-obstacles` is probed in the same maps with their obstacles (a control:
//! such a policy has never seen one).
//!
//! `cargo run --release -p experiments --example simnav_probe -- RUN_DIR [MAPS]` (default 40 maps).

use anyhow::{Context, Result, bail};
use experiments::simnav::{JobSpec, Plan, Policy};
use nets::{Mode, Sequential, Tensor};
use rl_core::Env;
use rl_core::dqn::argmax;
use robots::Pose2;
use robots::drive::wrap_angle;
use sim_worlds::simnav::{Block, GenericMap, MapKind, SimnavEnv};
use std::path::{Path, PathBuf};

const GAPS: [f64; 7] = [2.0, 1.5, 1.0, 0.8, 0.6, 0.4, 0.2];

fn plan_of(dir: &Path) -> Result<Plan> {
    let p = dir.join("config.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    let mut plan = v.get("plan").cloned().with_context(|| format!("{}: no `plan`", p.display()))?;
    if let Some(o) = plan.as_object_mut() {
        o.insert("threads".into(), 0.into());
    }
    serde_json::from_value(plan).with_context(|| format!("{}: `plan` is not a simnav plan", p.display()))
}

/// The Table 3.1 jobs of the run that kept their policy: spec and network.
fn policies(dir: &Path) -> Result<Vec<(JobSpec, Sequential)>> {
    let mut out = Vec::new();
    let jobs = dir.join("jobs");
    for e in std::fs::read_dir(&jobs).with_context(|| format!("reading {}", jobs.display()))? {
        let job = e?.path();
        let file = job.join("policy.safetensors");
        if !file.is_file() {
            continue;
        }
        let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(job.join("job.json"))?)
            .with_context(|| format!("{}/job.json", job.display()))?;
        let spec: JobSpec = serde_json::from_value(j["key"]["spec"].clone())
            .with_context(|| format!("{}/job.json: key.spec", job.display()))?;
        if spec.both_maps {
            out.push((spec, Sequential::from_safetensors(&file)?));
        }
    }
    out.sort_by_key(|(s, _)| (Policy::ALL.iter().position(|&p| p == s.policy), s.seed));
    Ok(out)
}

/// The policy's greedy action for a `frames × n × n` observation (ties to the lowest index, as the
/// agent's).
fn greedy(net: &mut Sequential, obs: Vec<f32>, frames: usize, n: usize) -> Result<usize> {
    let q = net.forward(&Tensor::new(vec![1, frames, n, n], obs)?, Mode::Eval)?;
    Ok(argmax(q.data()))
}

/// The pose of the robot's front `gap` short of block `blk`'s obstacle surface, driving along the
/// block's entry heading straight at the obstacle's centre — if every pose of the `frames`-step
/// approach to it is free and on the track (`None` too when the block has no obstacle).
fn approach(env: &SimnavEnv, map: &GenericMap, blk: &Block, gap: f64, frames: usize) -> Option<Pose2> {
    let ([ox, oy], r) = blk.obstacle?;
    let yaw = f64::from(blk.heading_in) * std::f64::consts::FRAC_PI_2;
    let back = f64::from(r) + f64::from(env.config.robot_radius_m) + gap;
    let at = ahead(Pose2::new(f64::from(ox), f64::from(oy), yaw), -back);
    let free = approach_poses(at, frames, env.config.step_m).all(|p| {
        map.block_at(p.x as f32, p.y as f32).is_some() && !env.world().body_collides(env.body(), p, 0.0)
    });
    free.then_some(at)
}

/// The poses of a `frames`-step straight approach ending at `at`, one forward step (`step_m`)
/// apart, oldest first.
fn approach_poses(at: Pose2, frames: usize, step_m: f64) -> impl Iterator<Item = Pose2> {
    (0..frames).rev().map(move |k| ahead(at, -(k as f64) * step_m))
}

/// `p` moved `d` along its heading.
fn ahead(p: Pose2, d: f64) -> Pose2 {
    Pose2::new(p.x + d * p.yaw.cos(), p.y + d * p.yaw.sin(), p.yaw)
}

/// The observation of `frames` stacked frames of a straight approach ending at `at`.
fn stacked(env: &mut SimnavEnv, at: Pose2, frames: usize) -> Vec<f32> {
    let mut obs = Vec::new();
    for p in approach_poses(at, frames, env.config.step_m) {
        env.set_pose(p);
        obs.extend(env.normalise(&env.depth()));
    }
    env.set_pose(at);
    obs
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        bail!("usage: simnav_probe RUN_DIR [MAPS]");
    };
    let maps: u64 = args.get(1).map(|s| s.parse()).transpose().context("MAPS: a count")?.unwrap_or(40);
    let plan = plan_of(&dir)?;
    let mut nets = policies(&dir)?;
    if nets.is_empty() {
        bail!("{}: no Table 3.1 job kept its policy.safetensors", dir.display());
    }
    let n = plan.generic.image as usize;
    println!(
        "{}: {} policies, {maps} maps, obstacle radius {:?} m; share of poses driving straight at the obstacle (with / without it)",
        dir.display(),
        nets.len(),
        plan.generic.generic.obstacle_radius_m
    );
    print!("{:<14}", "policy");
    for g in GAPS {
        print!(" {:>13}", format!("gap {g} m"));
    }
    println!(" {:>6}", "poses");
    let mut rollouts = Vec::new();
    for (spec, net) in &mut nets {
        let pol = spec.policy;
        let frames = pol.frames(&plan);
        let mut with_cfg = plan.env_config(MapKind::Generic, pol, false);
        with_cfg.map_per_episode = true;
        // the run's Generic maps, with their obstacles even when the run trained without them
        with_cfg.generic.obstacles = true;
        let mut without_cfg = with_cfg.clone();
        without_cfg.generic.obstacles = false;
        let mut env = SimnavEnv::new(with_cfg, 7)?;
        let mut bare = SimnavEnv::new(without_cfg, 7)?;
        let (mut straight, mut straight_bare, mut poses) =
            ([0usize; GAPS.len()], [0usize; GAPS.len()], [0usize; GAPS.len()]);
        for m in 0..maps {
            env.reset(Some(1000 + m)).map_err(|e| anyhow::anyhow!("{e}"))?;
            bare.reset(Some(1000 + m)).map_err(|e| anyhow::anyhow!("{e}"))?;
            let (map, bare_map) =
                (env.map().context("a Generic map")?.clone(), bare.map().context("a Generic map")?.clone());
            if map.blocks.iter().zip(&bare_map.blocks).any(|(a, b)| a.cell != b.cell) {
                bail!("map {m}: the tracks with and without obstacles differ");
            }
            for blk in &map.blocks {
                for (gi, &gap) in GAPS.iter().enumerate() {
                    let Some(at) = approach(&env, &map, blk, gap, frames) else { continue };
                    for (e, count) in [(&mut env, &mut straight), (&mut bare, &mut straight_bare)] {
                        let a = greedy(net, stacked(e, at, frames), frames, n)?;
                        count[gi] += usize::from(a == 0);
                    }
                    poses[gi] += 1;
                }
            }
        }
        print!("{:<14}", format!("{} s{}", pol.label(), spec.seed));
        for gi in 0..GAPS.len() {
            let p = poses[gi].max(1) as f64;
            print!(
                " {:>13}",
                format!("{:.2} / {:.2}", straight[gi] as f64 / p, straight_bare[gi] as f64 / p)
            );
        }
        println!(" {:>6}", poses.iter().min().copied().unwrap_or(0));
        rollouts.push((format!("{} s{}", pol.label(), spec.seed), rollout(net, &mut env, &plan, pol, maps)?));
    }
    println!(
        "\nGreedy rollouts of {ROLLOUT_STEPS} steps from the approach at each gap (the stack as above): share that \
         strike the obstacle ahead / strike anything else / drive {ROLLOUT_STEPS} steps free"
    );
    print!("{:<14}", "policy");
    for g in ROLLOUT_GAPS {
        print!(" {:>20}", format!("gap {g} m"));
    }
    println!();
    for (name, (r, _)) in &rollouts {
        print!("{name:<14}");
        for &[a, b, c] in r {
            let t = (a + b + c).max(1) as f64;
            print!(" {:>20}", format!("{:.2} / {:.2} / {:.2}", a as f64 / t, b as f64 / t, c as f64 / t));
        }
        println!();
    }
    println!(
        "\nHow those rollouts struck the obstacle ahead: strikes / mean steps to the strike / share with the cylinder inside the \
         camera's field at the start of the striking step / in some frame of the stack the policy \
         saw / mean turning actions up to it / mean stays (turning or not) before it / mean |heading \
         change| since the approach (degrees)"
    );
    print!("{:<14}", "policy");
    for g in ROLLOUT_GAPS {
        print!(" {:>40}", format!("gap {g} m"));
    }
    println!();
    for (name, (_, st)) in &rollouts {
        print!("{name:<14}");
        for s in st {
            let k = s.n.max(1) as f64;
            print!(
                " {:>40}",
                format!(
                    "{} / {:.1} / {:.2} / {:.2} / {:.1} / {:.1} / {:.0}",
                    s.n,
                    s.steps as f64 / k,
                    s.in_view as f64 / k,
                    s.in_stack as f64 / k,
                    s.turned as f64 / k,
                    s.stayed as f64 / k,
                    s.heading_deg / k
                )
            );
        }
        println!();
    }
    Ok(())
}

const ROLLOUT_GAPS: [f64; 4] = [2.0, 1.5, 1.0, 0.6];
const ROLLOUT_STEPS: usize = 20;

/// From the straight approach at each of [`ROLLOUT_GAPS`], the greedy policy drives
/// [`ROLLOUT_STEPS`] steps: counts of (struck the obstacle approached, struck anything else, free),
/// and how the strikes of the obstacle approached happened.
fn rollout(
    net: &mut Sequential,
    env: &mut SimnavEnv,
    plan: &Plan,
    pol: Policy,
    maps: u64,
) -> Result<(Vec<[usize; 3]>, Vec<Strikes>)> {
    let frames = pol.frames(plan);
    let n = plan.generic.image as usize;
    // the camera sits on the robot's front, its radius ahead of the centre
    let (hfov, front) = (env.config.hfov_deg.to_radians(), f64::from(env.config.robot_radius_m));
    let mut out = vec![[0usize; 3]; ROLLOUT_GAPS.len()];
    let mut strikes = vec![Strikes::default(); ROLLOUT_GAPS.len()];
    for m in 0..maps {
        env.reset(Some(1000 + m)).map_err(|e| anyhow::anyhow!("{e}"))?;
        let map = env.map().context("a Generic map")?.clone();
        for (k, blk) in map.blocks.iter().enumerate() {
            for (gi, &gap) in ROLLOUT_GAPS.iter().enumerate() {
                let Some(at) = approach(env, &map, blk, gap, frames) else { continue };
                // a fresh episode on the same map (same seed), then the approach
                env.reset(Some(1000 + m)).map_err(|e| anyhow::anyhow!("{e}"))?;
                let mut obs = stacked(env, at, frames);
                let frame = n * n;
                let mut outcome = 2;
                let (mut turned, mut stayed) = (0usize, 0usize);
                // the poses the stacked frames were taken at, oldest first
                let mut seen: std::collections::VecDeque<Pose2> =
                    approach_poses(at, frames, env.config.step_m).collect();
                for t in 0..ROLLOUT_STEPS {
                    let before = env.pose();
                    let a = greedy(net, obs.clone(), frames, n)?;
                    turned += usize::from(a / 2 != 0);
                    stayed += a % 2;
                    let st = env.step(a).map_err(|e| anyhow::anyhow!("{e}"))?;
                    if st.terminated {
                        let hit = env.last_contact().map(|c| c.object.clone()).unwrap_or_default();
                        outcome = usize::from(hit != format!("obstacle_{k}"));
                        if outcome == 0 {
                            let ([ox, oy], r) = blk.obstacle.context("struck a block's obstacle")?;
                            let s = &mut strikes[gi];
                            s.n += 1;
                            let visible = |p: &Pose2| in_view(ahead(*p, front), [ox, oy], r, hfov);
                            s.in_view += usize::from(visible(&before));
                            s.in_stack += usize::from(seen.iter().any(visible));
                            s.turned += turned;
                            s.stayed += stayed;
                            s.steps += t + 1;
                            s.heading_deg += wrap_angle(env.pose().yaw - at.yaw).abs().to_degrees();
                        }
                        break;
                    }
                    obs.drain(..frame);
                    obs.extend(st.obs);
                    seen.pop_front();
                    seen.push_back(env.pose());
                }
                out[gi][outcome] += 1;
            }
        }
    }
    Ok((out, strikes))
}

/// How the rollouts from one gap struck the obstacle they approached.
#[derive(Debug, Clone, Default)]
struct Strikes {
    n: usize,
    /// Strikes where some of the cylinder lay inside the camera's horizontal field at the pose the
    /// striking step started from (the last frame the policy saw).
    in_view: usize,
    /// Strikes where the cylinder lay inside the field in some frame of the stack the policy saw.
    in_stack: usize,
    /// Turning actions up to and including the striking one, summed over the strikes.
    turned: usize,
    /// Steps up to and including the striking one, summed over the strikes.
    steps: usize,
    /// "Stay" actions (no forward step) before the strike, summed over the strikes (the striking
    /// action drives: a cylinder turning in place sweeps nothing new).
    stayed: usize,
    /// |heading change| from the approach to the strike (degrees), summed.
    heading_deg: f64,
}

/// Whether some of the vertical cylinder at `c` (radius `r`) lies within the horizontal field
/// `hfov` (radians) of a camera at `p` looking along its heading.
fn in_view(p: Pose2, c: [f32; 2], r: f32, hfov: f64) -> bool {
    let (dx, dy) = (f64::from(c[0]) - p.x, f64::from(c[1]) - p.y);
    let d = dx.hypot(dy);
    let half_width = (f64::from(r) / d).min(1.0).asin();
    wrap_angle(dy.atan2(dx) - p.yaw).abs() - half_width < hfov / 2.0
}
