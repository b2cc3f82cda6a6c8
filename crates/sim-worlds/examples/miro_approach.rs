//! Drive the MiRo straight at the room's south wall and print, per step and per cell (left,
//! middle, right): the ground-truth mean depth, the stereo cell mean the observation reports, the
//! share of the cell's pixels that carry a disparity, the mean of those valid pixels and the
//! share of them within 10 % of the true depth. Shows
//! how the stereo observation tracks (or does not track) the wall distance.
//! Also prints, per step, the body's clearance (m) and whether a quarter turn in place from there
//! (four left steps) stays free of contact: the distance at which the robot must turn.
//! `cargo run --release -p sim-worlds --example miro_approach -- [WIDTH HEIGHT [X Y YAW_DEG [DISP12_MAX_DIFF]]] [KEY=VALUE ...]`
//! with KEY one of `near` (stereo_near_m), `uniqueness`, `texture`, `block`, `speckle_window`,
//! `speckle_range`, `ndisp` (the `MiroConfig` fields `bm_*`).

use anyhow::Context;
use rl_core::Env;
use robots::Pose2;
use sim_worlds::miro::{FORWARD, MiroConfig, MiroEnv, ObsMode};

fn main() -> anyhow::Result<()> {
    let (overrides, args): (Vec<String>, Vec<String>) =
        std::env::args().skip(1).partition(|a| a.contains('='));
    let (w, h) = match (args.first(), args.get(1)) {
        (Some(w), Some(h)) => (w.parse().context("WIDTH")?, h.parse().context("HEIGHT")?),
        _ => (160, 90),
    };
    let mut cfg = MiroConfig { width: w, height: h, ..MiroConfig::room(ObsMode::Stereo) };
    if let Some(d) = args.get(5) {
        cfg.bm_disp12_max_diff = d.parse().context("DISP12_MAX_DIFF")?;
    }
    for kv in &overrides {
        let (k, v) = kv.split_once('=').context("KEY=VALUE")?;
        let int = || v.parse::<i32>().with_context(|| format!("{k}={v}: an integer"));
        match k {
            "near" => cfg.stereo_near_m = v.parse().with_context(|| format!("near={v}: metres"))?,
            "uniqueness" => cfg.bm_uniqueness_ratio = int()?,
            "texture" => cfg.bm_texture_threshold = int()?,
            "block" => cfg.bm_block_size = int()?,
            "ndisp" => cfg.bm_num_disparities = int()?,
            "speckle_window" => cfg.bm_speckle_window_size = int()?,
            "speckle_range" => cfg.bm_speckle_range = int()?,
            other => anyhow::bail!(
                "unknown key `{other}` (near, uniqueness, texture, block, ndisp, speckle_window, speckle_range)"
            ),
        }
    }
    let mut env = MiroEnv::new(cfg, 1)?;
    env.reset(Some(1))?;
    // default: nothing stands between (3.5, 3.0) and the brick south wall (inner face y = 0);
    // `4.0 4.5 0` faces the plaster east wall (inner face x = 7) from 3 m
    let at = |i: usize, d: f64| args.get(i).map(|s| s.parse::<f64>()).transpose().map(|v| v.unwrap_or(d));
    let (x, y, yaw) = (at(2, 3.5).context("X")?, at(3, 3.0).context("Y")?, at(4, -90.0).context("YAW_DEG")?);
    env.set_pose(Pose2::new(x, y, yaw.to_radians()));
    println!("near limit {:.3} m; map columns {:?}", env.stereo_near_limit(), env.cell_columns());
    println!(
        "step  x, y (m) clearance (m) turn-free | per cell: truth mean / obs mean / valid share / valid mean (m) / share of valid pixels within 10 % of the truth"
    );
    for k in 0..80u64 {
        let cap = env.capture(k)?;
        let (dw, dh) = cap.depth.size();
        let p = env.pose();
        let clear = env.world().body_clearance(env.body(), p, 0.0, 1.0);
        let turn_free = (1..=4).all(|i| {
            let a = p.yaw + (i - 1) as f64 * 0.395;
            let from = Pose2::new(p.x, p.y, a);
            let to = Pose2::new(p.x, p.y, a + 0.395);
            env.world().sweep_body(env.body(), from, to, 0.0).is_none()
        });
        let mut line =
            format!("{k:>4} {:>5.2} {:>5.2} {clear:>5.3} {} |", p.x, p.y, if turn_free { "y" } else { "n" });
        for c in 0..3 {
            let (mut t, mut nt, mut v, mut nv, mut n) = (0f64, 0usize, 0f64, 0usize, 0usize);
            let mut rel: Vec<f32> = Vec::new();
            for y in 0..dh {
                let row = cap.depth.row(y);
                let trow = cap.true_depth.row(y);
                for x in c * dw / 3..(c + 1) * dw / 3 {
                    n += 1;
                    if row[x].is_finite() && row[x] > 0.0 {
                        v += row[x] as f64;
                        nv += 1;
                        if trow[x].is_finite() && trow[x] > 0.0 {
                            rel.push(((row[x] - trow[x]) / trow[x]).abs());
                        }
                    }
                    if trow[x].is_finite() && trow[x] > 0.0 {
                        t += trow[x] as f64;
                        nt += 1;
                    }
                }
            }
            rel.sort_by(f32::total_cmp);
            let within = rel.iter().filter(|&&r| r < 0.1).count() as f64 / rel.len().max(1) as f64;
            line += &format!(
                "  {:4.2} {:4.2} {:4.2} {:4.2} {:4.2}",
                t / nt.max(1) as f64,
                cap.obs[c],
                nv as f64 / n.max(1) as f64,
                v / nv.max(1) as f64,
                within
            );
        }
        println!("{line}");
        if env.step(FORWARD)?.done() {
            break;
        }
    }
    Ok(())
}
