//! `cargo xtask perf [--quick] [--peers]`: the headline speed figures.
//!
//! Every figure is measured in-process on a deterministic workload of [`work`] (the same workloads
//! the criterion benches of `crates/bench/benches/` and the instruction-count kernels of
//! `.ci/regress` run), as the median over repeats after a warm-up ([`timing`]), on one thread unless
//! the figure's `threads` says otherwise. Each line of `target/perf/latest.jsonl` is one figure:
//!
//! - `name`, `unit`, `value` (INTERFACES.md), `threads`;
//! - with `--peers`: `peer`, `peer_value` (same unit) and `ratio` = how many times faster ours is
//!   (peer time ÷ our time, whatever the unit);
//! - `cycles_per_item` (at the measured clock, all threads counted), and where a work model exists,
//!   `model` (what one item costs), `limit` (the best value this machine's measured peaks allow, in
//!   `unit`) and `of_limit` (the fraction of that limit we reach);
//! - `goal` / `goal_met` for the figures the issues set a goal for.
//!
//! `--peers` runs the Python peers ([`peers`]) in the same invocation on the same work.

pub mod peak;
pub mod peers;
pub mod timing;
pub mod work;

use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::hint::black_box;
use std::io::Write;
use std::path::PathBuf;
use timing::{Plan, Sample, measure};

/// The workspace root (compile-time location of this crate, two folders up).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))
}

/// `target/perf/` of the workspace.
pub fn out_dir() -> PathBuf {
    workspace_root().join("target/perf")
}

/// What one item of a figure costs, for its physical limit.
#[derive(Debug, Clone, Copy)]
pub enum Model {
    /// Floating-point operations per item (FMA = 2), f32 or f64.
    Flops { flops: f64, f64: bool },
    /// 16-bit integer vector-lane operations per item (2 vector ALU ports assumed).
    LaneOps16 { ops: f64 },
    /// Bytes moved to or from memory per item (at the measured copy bandwidth).
    Bytes { bytes: f64 },
}

impl Model {
    /// Seconds per item at the peaks of `threads` cores.
    fn min_seconds(&self, p: &peak::Peaks, threads: usize) -> f64 {
        let t = threads as f64;
        match *self {
            Model::Flops { flops, f64: false } => flops / (p.f32_gflops * 1e9 * t),
            Model::Flops { flops, f64: true } => flops / (p.f64_gflops * 1e9 * t),
            Model::LaneOps16 { ops } => ops / ((2 * p.f32_lanes) as f64 * 2.0 * p.clock_ghz * 1e9 * t),
            Model::Bytes { bytes } => bytes / (p.copy_gbs * 1e9 * t),
        }
    }
    fn describe(&self) -> String {
        match *self {
            Model::Flops { flops, f64 } => {
                format!("{:.4} MFLOP ({}) per item", flops / 1e6, if f64 { "f64" } else { "f32" })
            }
            Model::LaneOps16 { ops } => format!("{:.4} M 16-bit lane ops per item", ops / 1e6),
            Model::Bytes { bytes } => format!("{:.1} kB memory traffic per item", bytes / 1e3),
        }
    }
}

/// One line of `latest.jsonl`.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    pub name: String,
    pub unit: String,
    pub value: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer_value: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    pub threads: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycles_per_item: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub of_limit: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_met: Option<bool>,
    #[serde(skip_serializing_if = "serde_json::Map::is_empty", flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Goal of a figure.
#[derive(Debug, Clone, Copy)]
pub enum Goal {
    /// `value >= x` (throughput figures).
    AtLeast(f64),
    /// `ratio >= x` (needs `--peers`).
    RatioAtLeast(f64),
}

/// A time unit's length in seconds, or `None` for a rate (`…/s`).
fn time_unit(unit: &str) -> Option<f64> {
    match unit {
        "s" => Some(1.0),
        "ms" => Some(1e-3),
        "µs" => Some(1e-6),
        "ns" => Some(1e-9),
        _ => None,
    }
}

impl Figure {
    /// A figure from the seconds one item takes; `unit` a time unit or a rate `…/s`.
    pub fn from_seconds(name: impl Into<String>, unit: &str, seconds_per_item: f64, threads: usize) -> Self {
        let value = match time_unit(unit) {
            Some(u) => seconds_per_item / u,
            None => 1.0 / seconds_per_item,
        };
        Figure {
            name: name.into(),
            unit: unit.into(),
            value: round_sig(value, 5),
            peer: None,
            peer_value: None,
            ratio: None,
            threads,
            cycles_per_item: None,
            model: None,
            limit: None,
            of_limit: None,
            goal: None,
            goal_met: None,
            extra: Default::default(),
        }
    }

    /// Seconds per item of this figure's value.
    pub fn seconds_per_item(&self) -> f64 {
        match time_unit(&self.unit) {
            Some(u) => self.value * u,
            None => 1.0 / self.value,
        }
    }

    fn in_unit(&self, seconds: f64) -> f64 {
        match time_unit(&self.unit) {
            Some(u) => seconds / u,
            None => 1.0 / seconds,
        }
    }

    /// Adds cycles per item and, with a model, the limit and the fraction of it reached.
    pub fn with_peaks(mut self, p: &peak::Peaks, model: Option<Model>) -> Self {
        let s = self.seconds_per_item();
        self.cycles_per_item = Some(round_sig(s * p.clock_ghz * 1e9 * self.threads as f64, 4));
        if let Some(m) = model {
            let min_s = m.min_seconds(p, self.threads);
            self.model = Some(m.describe());
            self.limit = Some(round_sig(self.in_unit(min_s), 4));
            self.of_limit = Some(round_sig(min_s / s, 3));
        }
        self
    }

    /// Sets a goal (evaluated by [`Figure::check_goal`]).
    pub fn with_goal(mut self, g: Goal) -> Self {
        self.goal = Some(match g {
            Goal::AtLeast(x) => format!("value >= {x}"),
            Goal::RatioAtLeast(x) => format!("ratio >= {x}"),
        });
        self.goal_met = match g {
            Goal::AtLeast(x) => Some(self.value >= x),
            Goal::RatioAtLeast(_) => None,
        };
        self
    }

    /// Attaches a peer's measurement of the same work (same unit) and the speed ratio.
    pub fn set_peer(&mut self, peer: &str, peer_value: f64) {
        let ratio = match time_unit(&self.unit) {
            Some(_) => peer_value / self.value,
            None => self.value / peer_value,
        };
        self.peer = Some(peer.into());
        self.peer_value = Some(round_sig(peer_value, 5));
        self.set_ratio(ratio);
    }

    /// Attaches a peer measured in rounds alternating with ours (see `peers::paired_rounds`):
    /// `peer_value` is the peer's median over the rounds and `paired_value` ours (both in the
    /// figure's unit), `ratio` the median of the rounds' own ratios (peer time over ours, each
    /// pair taken moments apart), listed in `paired_ratios`.
    pub fn set_paired_peer(&mut self, peer: &str, peer_value: f64, paired_value: f64, ratios: &[f64]) {
        self.set_peer(peer, peer_value);
        self.extra.insert("paired_value".into(), round_sig(paired_value, 5).into());
        self.set_ratio(timing::median(ratios));
        let listed: Vec<f64> = ratios.iter().map(|&r| round_sig(r, 3)).collect();
        self.extra.insert("paired_ratios".into(), listed.into());
    }

    fn set_ratio(&mut self, ratio: f64) {
        self.ratio = Some(round_sig(ratio, 4));
        if let Some(g) = &self.goal
            && let Some(x) = g.strip_prefix("ratio >= ").and_then(|x| x.parse::<f64>().ok())
        {
            self.goal_met = Some(ratio >= x);
        }
    }

    /// Adds an extra key.
    pub fn extra(mut self, key: &str, v: impl Into<serde_json::Value>) -> Self {
        self.extra.insert(key.into(), v.into());
        self
    }
}

/// Rounds to `digits` significant digits (keeps the JSON readable).
pub fn round_sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let m = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * m).round() / m
}

/// Runs `f` on a rayon pool of `threads` threads (1: everything on one worker thread).
fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> Result<T> {
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building a rayon pool")?;
    Ok(pool.install(f))
}

fn timed_figure(
    plan: &Plan,
    name: &str,
    unit: &str,
    threads: usize,
    items_per_call: f64,
    f: impl FnMut() -> Result<()> + Send,
) -> Result<(Figure, Sample)> {
    let s = with_threads(threads, || measure(plan, f))??;
    tracing::info!("{name}: {:.4e} s per call ({} calls x {} repeats)", s.median_s, s.calls, s.repeats);
    Ok((Figure::from_seconds(name, unit, s.median_s / items_per_call, threads), s))
}

/// The groups of figures `--only` can select (the first part of a figure's name; `dqn` is the
/// whole-run `rl/dqn_cartpole_*` figure, `rl` the rest of `rl/`).
pub const GROUPS: [&str; 8] = ["nets", "rl", "env", "render", "stereo", "calib", "robots", "dqn"];

/// Measures every figure (see the module docs) and writes `target/perf/latest.jsonl`.
/// `only` restricts the run to some of [`GROUPS`] (peaks are always measured); such a partial run
/// writes `target/perf/only-<groups>.jsonl` and leaves `latest.jsonl` alone.
pub fn run(quick: bool, peers: bool, only: &[String]) -> Result<()> {
    for g in only {
        if !GROUPS.contains(&g.as_str()) {
            bail!("--only: unknown group `{g}`; expected some of {}", GROUPS.join(", "));
        }
    }
    let want = |g: &str| only.is_empty() || only.iter().any(|o| o == g);
    let dir = out_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let plan = if quick { Plan::quick() } else { Plan::normal() };
    tracing::info!("measuring this machine's peaks");
    let p = peak::measure(quick);
    tracing::info!("peaks: {p:?}");
    let mut figs = vec![
        Figure::from_seconds("peak/clock", "GHz", 1.0, 1).extra("note", "dependent integer adds"),
        Figure::from_seconds("peak/fma-f32", "GFLOP/s", 1.0, 1).extra("lanes", p.f32_lanes),
        Figure::from_seconds("peak/fma-f64", "GFLOP/s", 1.0, 1),
        Figure::from_seconds("peak/copy", "GB/s", 1.0, 1)
            .extra("bytes", p.copy_bytes)
            .extra("note", "read + written"),
    ];
    for (f, v) in figs.iter_mut().zip([p.clock_ghz, p.f32_gflops, p.f64_gflops, p.copy_gbs]) {
        f.value = round_sig(v, 4);
    }

    // nets
    let shapes = if want("nets") { work::net_shapes() } else { Vec::new() };
    for sh in &shapes {
        let mut st = work::NetStep::new(sh)?;
        let (f, _) = timed_figure(&plan, &format!("nets/train_step/{}", sh.name), "µs", 1, 1.0, || {
            black_box(st.step()?);
            Ok(())
        })?;
        let flops = sh.train_flops()?;
        let goal = match sh.name {
            "mlp_4_256_256_2" => 1.0,
            "cnn_uav_81x80" | "cnn_simnav_4x84x84" => 2.0,
            _ => 10.0,
        };
        figs.push(
            f.with_peaks(&p, Some(Model::Flops { flops, f64: false }))
                .with_goal(Goal::RatioAtLeast(goal))
                .extra("batch", sh.batch)
                .extra("params", st.param_count()),
        );
    }

    // rl-core
    if want("rl") {
        let mut d = work::DqnUpdate::new()?;
        let (f, _) = timed_figure(&plan, "rl/dqn_update/cartpole_256x256_b64", "µs", 1, 1.0, || {
            black_box(d.step()?);
            Ok(())
        })?;
        // target forward + online forward + backward (2 × forward) over batch 64
        let macs = (4 * 256 + 256 * 256 + 256 * 2) as f64 * 64.0;
        figs.push(f.with_peaks(&p, Some(Model::Flops { flops: 8.0 * macs, f64: false })));
        let mut r = work::ReplaySample::new()?;
        let (f, _) = timed_figure(&plan, "rl/replay_sample/b64_of_100k", "µs", 1, 1.0, || {
            black_box(r.sample());
            Ok(())
        })?;
        // 64 random transitions, each touching 5 cache lines (obs, next_obs, action, reward, flags)
        figs.push(f.with_peaks(&p, Some(Model::Bytes { bytes: 64.0 * 5.0 * 64.0 })));
        let mut g = work::GridQ::new()?;
        let chunk = if quick { 100_000 } else { 1_000_000 };
        let mut steps_done = 0u64;
        let mut calls = 0u64;
        let (f, _) = timed_figure(&plan, "env/grid-q-learning", "steps/s", 1, chunk as f64, || {
            steps_done += g.run(chunk)?;
            calls += 1;
            Ok(())
        })?;
        figs.push(
            f.with_peaks(&p, None)
                .with_goal(Goal::AtLeast(20e6))
                .extra("steps_per_call", steps_done / calls.max(1)),
        );
    }
    if want("env") {
        let mut c = work::CartPoleSteps::default();
        let (f, _) = timed_figure(&plan, "env/cartpole", "steps/s", 1, 1000.0, || {
            for _ in 0..1000 {
                black_box(c.step());
            }
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None));
    }

    // sim-worlds: env steps (one thread) and rendering
    let env_steps: &[(&str, sim_worlds::ObsMode, u32, u32, f64)] = if want("env") {
        &[
            ("env/miro-room-depth", sim_worlds::ObsMode::Depth, 320, 180, 0.0),
            ("env/miro-room-stereo", sim_worlds::ObsMode::Stereo, 320, 180, 0.0),
            ("env/miro-room-stereo-640x360", sim_worlds::ObsMode::Stereo, 640, 360, 100.0),
        ]
    } else {
        &[]
    };
    for &(name, obs, w, h, goal) in env_steps {
        let mut m = work::MiroSteps::new(obs, w, h)?;
        let (f, _) = timed_figure(&plan, name, "steps/s", 1, 1.0, || {
            black_box(m.step()?);
            Ok(())
        })?;
        let mut f = f.with_peaks(&p, None).extra("eye", format!("{w}x{h}"));
        if goal > 0.0 {
            f = f.with_goal(Goal::AtLeast(goal));
        }
        figs.push(f);
    }
    if want("env") {
        let mut ir = work::RoboboIrSteps::new()?;
        let (f, _) = timed_figure(&plan, "env/robobo-ir", "steps/s", 1, 1.0, || {
            black_box(ir.step()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None).extra("ir", "5 cones x 5 rays"));
        let mut cam = work::RoboboCameraSteps::new()?;
        let (f, _) = timed_figure(&plan, "env/robobo-camera", "steps/s", 1, 1.0, || {
            black_box(cam.step()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None).extra("camera", "80x60"));
        let mut uav = work::UavSteps::new()?;
        let (f, _) = timed_figure(&plan, "env/uav-course-256x256", "steps/s", 1, 1.0, || {
            black_box(uav.step()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None).extra("state", "81x80 from a 256x256 camera and 16 laser beams"));
    }
    let simnav: &[(&str, sim_worlds::simnav::MapKind)] = if want("env") {
        &[
            ("env/simnav-corridor-depth-84x84", sim_worlds::simnav::MapKind::Corridor),
            ("env/simnav-generic-depth-84x84", sim_worlds::simnav::MapKind::Generic),
        ]
    } else {
        &[]
    };
    for &(name, map) in simnav {
        let mut m = work::SimnavSteps::new(map)?;
        let (f, _) = timed_figure(&plan, name, "steps/s", 1, 1.0, || {
            black_box(m.step()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None));
    }
    let renders: &[(u32, u32, usize, f64)] =
        if want("render") { &[(640, 360, 2, 60.0), (160, 90, 2, 600.0), (640, 360, 1, 0.0)] } else { &[] };
    let rw = work::RenderWork::new()?;
    for &(w, h, threads, goal) in renders {
        let mut sr = rw.stereo(w, h, threads > 1);
        let name = if threads == 1 {
            format!("render/miro-stereo-{w}x{h}@1t")
        } else {
            format!("render/miro-stereo-{w}x{h}")
        };
        let (f, _) = timed_figure(&plan, &name, "pairs/s", threads, 1.0, || {
            black_box(sr.render());
            Ok(())
        })?;
        // writing the two RGB images is the only memory traffic the task needs
        let mut f = f.with_peaks(&p, Some(Model::Bytes { bytes: (w * h * 3 * 2) as f64 }));
        if goal > 0.0 {
            f = f.with_goal(Goal::AtLeast(goal));
        } else if threads == 1 {
            // against pybullet's TinyRenderer on one thread (see peers::run_all)
            f = f.with_goal(Goal::RatioAtLeast(20.0));
        }
        figs.push(f);
    }
    if want("render") {
        let mut d = rw.depth84();
        let (f, _) = timed_figure(&plan, "render/depth-84x84", "frames/s", 2, 2.0, || {
            black_box(d.two());
            Ok(())
        })?;
        figs.push(
            f.with_peaks(&p, Some(Model::Bytes { bytes: 84.0 * 84.0 * 4.0 }))
                .with_goal(Goal::AtLeast(5000.0)),
        );
        // the same frame on one thread, the figure the TinyRenderer peer is compared with
        let (f, _) = timed_figure(&plan, "render/depth-84x84@1t", "frames/s", 1, 1.0, || {
            black_box(d.one());
            Ok(())
        })?;
        figs.push(
            f.with_peaks(&p, Some(Model::Bytes { bytes: 84.0 * 84.0 * 4.0 }))
                .with_goal(Goal::RatioAtLeast(20.0)),
        );
    }

    if want("render") {
        // the UAV study's camera observation on one thread, against TinyRenderer at 256 × 256
        let u = work::UavCamera::new()?;
        let side = u.side();
        let (f, _) =
            timed_figure(&plan, &format!("render/uav-camera-{side}x{side}@1t"), "frames/s", 1, 1.0, || {
                black_box(u.capture()?);
                Ok(())
            })?;
        figs.push(
            f.with_peaks(&p, Some(Model::Bytes { bytes: (side * side * 3) as f64 }))
                .with_goal(Goal::RatioAtLeast(20.0))
                .extra("note", "render + grey + 80 x 80 resize + 16 laser rays (the peer: the render only)"),
        );
    }

    // stereo-vision
    let mut pairs = Vec::new();
    let sizes: &[(usize, usize)] = if want("stereo") { &[(640, 360), (741, 500)] } else { &[] };
    for &(w, h) in sizes {
        let sw = work::StereoWork::new(w, h);
        let tag = format!("{w}x{h}");
        // 16-bit lane operations per pixel and disparity: BM's running box sums (column update:
        // |L−R|, add, subtract; window: add, subtract; best-cost compare and select) ≈ 7;
        // SGBM's 5 paths × (add, 4-way min, subtract) + cost ≈ 40.
        let pd = (w * h * 64) as f64;
        for (algo, ops, goal) in [("bm", 7.0, 2.0), ("sgbm", 40.0, 1.0)] {
            let name = format!("stereo/{algo}/{tag}");
            let (f, _) = timed_figure(&plan, &name, "ms", 1, 1.0, || {
                let d = if algo == "bm" { sw.bm()? } else { sw.sgbm()? };
                black_box(d);
                Ok(())
            })?;
            let valid = if algo == "bm" { sw.bm()?.valid_count() } else { sw.sgbm()?.valid_count() };
            figs.push(
                f.with_peaks(&p, Some(Model::LaneOps16 { ops: ops * pd }))
                    .with_goal(Goal::RatioAtLeast(goal))
                    .extra("valid_pixels", valid),
            );
        }
        pairs.push((tag, sw));
    }

    // chessboard calibration: corners of 32 images, then both cameras and the pair from them
    let calib = if want("calib") { Some(work::CalibWork::new()?) } else { None };
    if let Some(cw) = &calib {
        let (f, _) = timed_figure(&plan, "calib/detect/640x360x32", "ms", 1, 1.0, || {
            black_box(cw.detect()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None).extra("images", 32).extra("pattern", "9x7"));
        let (f, _) = timed_figure(&plan, "calib/calibrate/16pairs", "ms", 1, 1.0, || {
            black_box(cw.calibrate()?);
            Ok(())
        })?;
        figs.push(
            f.with_peaks(&p, None)
                .extra("rms_stereo_px", cw.calibration.stereo.rms)
                .extra("baseline_m", cw.calibration.stereo.baseline()),
        );
    }

    // robots
    let robots = if want("robots") { work::robots()? } else { Vec::new() };
    for (name, r) in robots {
        let q = work::mid_config(&r);
        let mut out = Vec::new();
        let joints = r.num_dofs();
        let (f, _) = timed_figure(&plan, &format!("robots/fk/{name}"), "ns", 1, 1.0, || {
            r.forward_kinematics_into(black_box(&q), &mut out)
                .map_err(|e| anyhow::anyhow!("fk {name}: {e}"))?;
            black_box(&out);
            Ok(())
        })?;
        let links = r.link_names().len();
        // per link: a 3×4 f64 affine product (36 mul + 27 add) and the joint transform (~40)
        figs.push(
            f.with_peaks(&p, Some(Model::Flops { flops: links as f64 * 100.0, f64: true }))
                .extra("links", links)
                .extra("dofs", joints),
        );
    }
    if want("robots") {
        let ik = work::IkSolve::new()?;
        let (f, _) = timed_figure(&plan, "robots/ik/tal_brabo_pose", "µs", 1, 1.0, || {
            black_box(ik.solve()?);
            Ok(())
        })?;
        figs.push(f.with_peaks(&p, None));
    }

    // DQN on CartPole, whole training run
    let dqn_steps: u64 = if quick { 10_000 } else { 50_000 };
    let dqn_name = format!("rl/dqn_cartpole_{}k", dqn_steps / 1000);
    if want("dqn") {
        let r = with_threads(1, || work::dqn_cartpole_run(dqn_steps, 0, &dir.join("dqn_cartpole")))??;
        let updates = r.updates as f64;
        let acting = (dqn_steps as f64) * 2.0 * (4 * 256 + 256 * 256 + 256 * 2) as f64;
        let flops = updates * 8.0 * (4 * 256 + 256 * 256 + 256 * 2) as f64 * 64.0 + acting;
        let f = Figure::from_seconds(&dqn_name, "s", r.train_s, 1)
            .with_peaks(&p, Some(Model::Flops { flops, f64: false }))
            .with_goal(Goal::RatioAtLeast(8.0))
            .extra("steps", dqn_steps)
            .extra("updates", r.updates)
            .extra("eval_mean_return", r.eval_mean)
            .extra("eval_std_return", r.eval_std);
        tracing::info!("{dqn_name}: {:.2} s, eval {:.1}", r.train_s, r.eval_mean);
        figs.push(f);
    }

    if peers {
        let dqn = want("dqn").then_some((dqn_steps, dqn_name.as_str()));
        let work = peers::PeerWork {
            shapes: &shapes,
            pairs: &pairs,
            calib: calib.as_ref(),
            render: want("render"),
            dqn,
        };
        peers::run_all(quick, &dir, &work, &mut figs)?;
    }

    let mut text = String::new();
    for f in &figs {
        text.push_str(&serde_json::to_string(f).context("serialising a figure")?);
        text.push('\n');
    }
    let path = if only.is_empty() {
        dir.join("latest.jsonl")
    } else {
        dir.join(format!("only-{}.jsonl", only.join("-")))
    };
    rl_core::checkpoint::write_atomic(&path, text.as_bytes())?;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).context("writing to stdout")?;
    eprintln!("perf: {} figures written to {}", figs.len(), path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A paired peer's ratio is the median of the rounds' ratios (not the peer's median over our
    /// main value), and the goal is judged on it.
    #[test]
    fn a_paired_ratio_is_the_median_of_the_rounds() {
        let fig = || Figure::from_seconds("nets/x", "µs", 10e-6, 1).with_goal(Goal::RatioAtLeast(2.0));
        let mut f = fig();
        f.set_paired_peer("torch", 30.0, 14.0, &[1.9, 2.4, 2.1]);
        assert_eq!((f.peer_value, f.ratio, f.goal_met), (Some(30.0), Some(2.1), Some(true)));
        assert_eq!(f.extra["paired_ratios"], serde_json::json!([1.9, 2.4, 2.1]));
        let mut f = fig();
        f.set_paired_peer("torch", 30.0, 16.0, &[1.5, 3.0, 1.9, 1.8]);
        assert_eq!((f.ratio, f.goal_met), (Some(1.85), Some(false)), "peer_value / value would say 3");
    }
}
