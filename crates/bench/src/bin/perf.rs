//! The release binary behind `cargo xtask perf`: the headline speed figures, optionally beside
//! their peers (PyTorch, OpenCV, Stable-Baselines3) measured in the same run.

use anyhow::Result;
use clap::Parser;

#[derive(Parser, Debug)]
#[command(name = "perf", about = "vision-avoid headline speed figures")]
struct PerfArgs {
    /// Fewer repetitions (a smoke run; figures are noisier).
    #[arg(long)]
    quick: bool,
    /// Also measure the peers (needs their Python environment; see crates/bench/peers/).
    #[arg(long)]
    peers: bool,
    /// Only these groups of figures (comma-separated: nets, rl, env, render, stereo, robots, dqn).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    // `cargo xtask perf …` passes the task name first; accept it.
    let args = std::env::args().enumerate().filter(|(i, a)| !(*i == 1 && a == "perf")).map(|(_, a)| a);
    let p = PerfArgs::parse_from(args);
    bench::perf::run(p.quick, p.peers, &p.only)
}
