//! Dump MiRo camera frames, rectified pair, disparity, depth and a short random route as PNGs:
//! `cargo run --release -p sim-worlds --example miro_frames -- [OUT_DIR] [room|arena] [WIDTH HEIGHT]`.

use anyhow::Context;
use rl_core::Env;
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode, RIGHT};
use sim_worlds::record::{PlottedRoute, plot_routes, write_depth_png, write_disparity_png, write_png};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(args.first().cloned().unwrap_or_else(|| "target/miro_frames".into()));
    let which = args.get(1).map(String::as_str).unwrap_or("room");
    let mut cfg =
        if which == "arena" { MiroConfig::arena(ObsMode::Stereo) } else { MiroConfig::room(ObsMode::Stereo) };
    if let (Some(w), Some(h)) = (args.get(2), args.get(3)) {
        cfg.width = w.parse().context("WIDTH")?;
        cfg.height = h.parse().context("HEIGHT")?;
    }
    let mut env = MiroEnv::new(cfg, 1)?;
    env.reset(Some(1))?;
    let cap = env.capture(7)?;
    write_png(&out.join("left.png"), &cap.left)?;
    write_png(&out.join("right.png"), &cap.right)?;
    if let Some((l, r)) = &cap.rectified {
        for (name, img) in [("rect_left.png", l), ("rect_right.png", r)] {
            write_png(&out.join(name), img)?;
        }
    }
    if let Some(d) = &cap.disparity {
        write_disparity_png(&out.join("disparity.png"), d)?;
    }
    write_depth_png(&out.join("true_depth.png"), &cap.true_depth, 5.0)?;
    println!("obs (m) {:?}, state {}, cells {:?}", cap.obs, env.state_index(&cap.obs), env.cell_columns());
    let mut k = 0u64;
    loop {
        k += 1;
        let a = match k % 7 {
            0 => LEFT,
            3 => RIGHT,
            _ => FORWARD,
        };
        let s = env.step(a)?;
        if s.done() || k > 300 {
            break;
        }
    }
    let t = env.route().clone();
    plot_routes(
        &out.join("route.png"),
        env.world(),
        &[PlottedRoute { route: &t, color: [30, 60, 200] }],
        60.0,
    )?;
    println!("{} steps, {} collisions, written to {}", t.records.len() - 1, t.collisions(), out.display());
    Ok(())
}
