//! `--peers`: the Python tools a user would otherwise pick, run on the same work in the same
//! invocation, one thread each.
//!
//! The interpreter is `$PERF_PYTHON` when set (e.g. an existing venv), else
//! `target/perf/venv/bin/python`, created on first use from `crates/bench/peers/requirements.txt`
//! (`python3 -m venv` + `pip install -r`; a PyPI torch wheel brings its CUDA libraries, several GB).
//! The venv is rebuilt when the requirements file changes.
//!
//! Peers: `crates/bench/peers/torch_train_step.py` (the nets shapes, handed over as JSON in the
//! `nets` LayerSpec format), `crates/bench/peers/opencv_stereo.py` (the stereo pairs, written as
//! PNG), `crates/bench/peers/opencv_calibrate.py` (the 32 chessboard images of the `calib`
//! figures, written as PNG with our corners and parameters, so one run also says how far apart
//! the two are), SB3 DQN on CartPole (`crates/bench/peers/sb3_cartpole_dqn.py`, the RL-Zoo
//! settings), and pybullet's CPU TinyRenderer (`crates/bench/peers/pybullet_render.py`) on a room
//! of the MiRo study's size for the one-thread render figures (`render/miro-stereo-640x360@1t`: a
//! stereo pair of 640 × 360 images; `render/depth-84x84@1t`: one 84 × 84 frame;
//! `render/uav-camera-256x256@1t`: one 256 × 256 colour frame against the UAV's). TinyRenderer
//! renders untextured, undistorted boxes and cylinders, ours the textured room through the study's
//! lenses with pixel noise: the same image sizes and a scene of the same size, not the same pixels.
//!
//! PyTorch and TinyRenderer are timed in rounds paired with ours ([`paired_rounds`]: the peer
//! scripts serve their works on request with `--serve`); OpenCV and SB3 side after side.

use super::Figure;
use super::work::{CalibWork, NetShape, NetStep, RenderWork, StereoWork, UavCamera};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

fn peers_dir() -> PathBuf {
    super::workspace_root().join("crates/bench/peers")
}

/// The Python interpreter to use, creating the venv when needed.
pub fn python(dir: &Path) -> Result<PathBuf> {
    if let Ok(p) = std::env::var("PERF_PYTHON") {
        let p = PathBuf::from(p);
        if !p.exists() {
            bail!("PERF_PYTHON={} does not exist", p.display());
        }
        return Ok(p);
    }
    let req_path = peers_dir().join("requirements.txt");
    let req =
        std::fs::read_to_string(&req_path).with_context(|| format!("reading {}", req_path.display()))?;
    let venv = dir.join("venv");
    let py = venv.join("bin/python");
    let stamp = venv.join(".requirements.txt");
    if py.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(req.as_str()) {
        return Ok(py);
    }
    tracing::info!("creating {} from {} (torch from PyPI is several GB)", venv.display(), req_path.display());
    let st = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv)
        .status()
        .context("running python3 -m venv")?;
    if !st.success() {
        bail!("python3 -m venv {} failed ({st})", venv.display());
    }
    let st = Command::new(&py)
        .args(["-m", "pip", "install", "--quiet", "-r"])
        .arg(&req_path)
        .status()
        .context("running pip install")?;
    if !st.success() {
        bail!("pip install -r {} failed ({st})", req_path.display());
    }
    rl_core::checkpoint::write_atomic(&stamp, req.as_bytes())?;
    Ok(py)
}

/// Runs `script args…` with `py` and parses every stdout line that is a JSON object.
pub fn json_lines(py: &Path, script: &Path, args: &[String]) -> Result<Vec<serde_json::Value>> {
    tracing::info!("peer: {} {}", script.display(), args.join(" "));
    let out = Command::new(py)
        .arg(script)
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .env("MKL_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("running {} {}", py.display(), script.display()))?;
    if !out.status.success() {
        bail!("{} failed ({}): {}", script.display(), out.status, String::from_utf8_lossy(&out.stderr));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Vec<serde_json::Value> = text
        .lines()
        .filter(|l| l.trim_start().starts_with('{'))
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    if v.is_empty() {
        bail!("{} printed no JSON line; stdout: {text}", script.display());
    }
    Ok(v)
}

/// Rounds of a paired measurement and the seconds each side runs per round.
fn paired_plan(quick: bool) -> (usize, f64) {
    if quick { (3, 0.05) } else { (9, 0.3) }
}

/// Calls of `work` for at least `secs` seconds on the calling thread: seconds per call.
fn time_ours(work: &mut (dyn FnMut() -> Result<()> + Send), secs: f64) -> Result<f64> {
    let t = Instant::now();
    let mut calls = 0u32;
    loop {
        work()?;
        calls += 1;
        let el = t.elapsed().as_secs_f64();
        if el >= secs {
            return Ok(el / f64::from(calls));
        }
    }
}

/// One figure of a paired measurement: the peer's name for the work, the figure, and our side
/// of it (one item per call).
struct Paired<'a> {
    key: String,
    figure: String,
    ours: Box<dyn FnMut() -> Result<()> + Send + 'a>,
}

impl<'a> Paired<'a> {
    /// The peer's item `key` for figure `figure`, our side a call of `work` (its result kept from
    /// the optimiser).
    fn new<T>(key: &str, figure: impl Into<String>, mut work: impl FnMut() -> Result<T> + Send + 'a) -> Self {
        let ours = Box::new(move || {
            std::hint::black_box(work()?);
            Ok(())
        });
        Paired { key: key.to_string(), figure: figure.into(), ours }
    }
}

/// A peer measured in rounds paired with ours, so that a slow spell of a shared machine falls on
/// both sides of a ratio rather than on one figure: the peer script serves its works on request
/// (`script args… --serve`, see `crates/bench/peers/serve.py`, one thread); per item, after a
/// warm-up of ours, each of [`paired_plan`]'s rounds times ours and the peer's for about the same
/// seconds each, back to back (the order swapped every other round), ours on a one-thread pool.
/// The figure keeps its own value (the main measurement); `peer_value` is the peer's median over
/// the rounds, `paired_value` ours, and `ratio` the median of the rounds' ratios (peer time over
/// ours), listed in `paired_ratios`.
fn paired_rounds(
    py: &Path,
    script: &Path,
    args: &[String],
    quick: bool,
    label: &str,
    items: Vec<Paired<'_>>,
    figs: &mut [Figure],
) -> Result<()> {
    use std::io::{BufRead, BufReader, Write};
    tracing::info!("peer: {} {} --serve", script.display(), args.join(" "));
    let mut cmd = Command::new(py);
    cmd.arg(script).args(args).arg("--serve");
    if quick {
        cmd.arg("--quick");
    }
    let mut child = cmd
        .env("OMP_NUM_THREADS", "1")
        .env("MKL_NUM_THREADS", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("running {} {}", py.display(), script.display()))?;
    let (Some(mut to_peer), Some(from)) = (child.stdin.take(), child.stdout.take()) else {
        bail!("{}: no pipes to the peer", script.display());
    };
    let mut from = BufReader::new(from);
    let mut read = |what: &str| -> Result<serde_json::Value> {
        let mut line = String::new();
        loop {
            line.clear();
            if from.read_line(&mut line)? == 0 {
                bail!("{} ended while perf waited for {what} (its error is above)", script.display());
            }
            if line.trim_start().starts_with('{') {
                let v: serde_json::Value = serde_json::from_str(&line)
                    .with_context(|| format!("{}: a line that is not JSON: {line}", script.display()))?;
                if let Some(e) = v.get("error") {
                    bail!("{}: {e}", script.display());
                }
                return Ok(v);
            }
        }
    };
    read("its works to be ready")?;
    let (rounds, secs) = paired_plan(quick);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().context("building a rayon pool")?;
    for mut item in items {
        let work = &mut *item.ours;
        pool.install(|| time_ours(work, secs))?;
        let (mut ours, mut peer) = (Vec::with_capacity(rounds), Vec::with_capacity(rounds));
        for r in 0..rounds {
            let mut theirs = || -> Result<f64> {
                writeln!(to_peer, "{} {secs}", item.key)?;
                to_peer.flush()?;
                num(&read(&format!("a round of {}", item.key))?, "s_per_call", "peer")
            };
            if r % 2 == 0 {
                ours.push(pool.install(|| time_ours(work, secs))?);
                peer.push(theirs()?);
            } else {
                peer.push(theirs()?);
                ours.push(pool.install(|| time_ours(work, secs))?);
            }
        }
        let ratios: Vec<f64> = peer.iter().zip(&ours).map(|(p, o)| p / o).collect();
        tracing::info!("{}: peer / ours per round {ratios:.3?}", item.figure);
        let f = find(figs, &item.figure)?;
        let (peer_value, ours_value) =
            (f.in_unit(super::timing::median(&peer)), f.in_unit(super::timing::median(&ours)));
        f.set_paired_peer(label, peer_value, ours_value, &ratios);
    }
    writeln!(to_peer, "quit").ok();
    drop(to_peer);
    let status = child.wait().with_context(|| format!("waiting for {}", script.display()))?;
    if !status.success() {
        bail!("{} failed ({status})", script.display());
    }
    Ok(())
}

fn num(v: &serde_json::Value, key: &str, what: &str) -> Result<f64> {
    v.get(key).and_then(|x| x.as_f64()).with_context(|| format!("{what}: no number `{key}` in {v}"))
}

fn find<'a>(figs: &'a mut [Figure], name: &str) -> Result<&'a mut Figure> {
    figs.iter_mut().find(|f| f.name == name).with_context(|| format!("no figure {name}"))
}

/// Versions of the peer packages, e.g. `torch 2.15.0` (null for a package the environment lacks:
/// the peers that need it then fail with Python's message, the others run).
fn versions(py: &Path) -> Result<serde_json::Value> {
    let out = Command::new(py)
        .args([
            "-c",
            "import json,importlib\n\
             v={}\n\
             for k,mod in [('torch','torch'),('opencv','cv2'),('sb3','stable_baselines3'),\
             ('gymnasium','gymnasium'),('numpy','numpy')]:\n\
             \ttry: v[k]=importlib.import_module(mod).__version__\n\
             \texcept Exception: v[k]=None\n\
             print(json.dumps(v))",
        ])
        .output()
        .context("asking the peers' versions")?;
    if !out.status.success() {
        bail!("asking the peer environment's versions failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    serde_json::from_slice(&out.stdout).context("parsing the peers' versions")
}

/// The OpenCV calibration peer on the `calib` images: detection and calibration times beside
/// ours, and how far its corners and parameters are from ours.
fn calib_peer(
    py: &Path,
    dir: &Path,
    quick: bool,
    cw: &CalibWork,
    cv: &str,
    figs: &mut [Figure],
) -> Result<()> {
    let d = dir.join("calib");
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    let name = |side: &str, i: usize| d.join(format!("{side}{i:02}.png"));
    for (i, (l, r)) in cw.left.iter().zip(&cw.right).enumerate() {
        stereo_vision::write_png_u8(l, name("L", i))
            .with_context(|| format!("writing {}", name("L", i).display()))?;
        stereo_vision::write_png_u8(r, name("R", i))
            .with_context(|| format!("writing {}", name("R", i).display()))?;
    }
    let cal = &cw.calibration;
    let views: Vec<serde_json::Value> = cal
        .pairs_used
        .iter()
        .zip(&cal.corners)
        .map(|(&i, c)| {
            let l: Vec<[f64; 2]> = c[0].iter().map(|p| [p.x, p.y]).collect();
            let r: Vec<[f64; 2]> = c[1].iter().map(|p| [p.x, p.y]).collect();
            serde_json::json!({"left": name("L", i).display().to_string(), "right": name("R", i).display().to_string(),
                               "left_corners": l, "right_corners": r})
        })
        .collect();
    let corners = d.join("corners.json");
    rl_core::checkpoint::write_atomic(&corners, serde_json::to_string(&views)?.as_bytes())?;
    let cam = |c: &stereo_vision::Camera, std: &[f64; 9]| serde_json::json!({"fx": c.k.fx, "fy": c.k.fy, "cx": c.k.cx, "cy": c.k.cy, "dist": c.dist.to_array(), "std": std});
    let ours = serde_json::json!({
        "left": cam(&cal.stereo.left, &cal.left.std_intrinsics),
        "right": cam(&cal.stereo.right, &cal.right.std_intrinsics),
        "baseline_m": cal.stereo.baseline(),
    });
    let run = d.join("ours.json");
    rl_core::checkpoint::write_atomic(&run, serde_json::to_string(&ours)?.as_bytes())?;
    let args: Vec<String> = vec![
        "--pattern".into(),
        format!("{}x{}", cw.pattern.cols, cw.pattern.rows),
        "--square-mm".into(),
        format!("{}", cw.square * 1000.0),
        "--left".into(),
        d.join("L*.png").display().to_string(),
        "--right".into(),
        d.join("R*.png").display().to_string(),
        "--ours".into(),
        corners.display().to_string(),
        "--ours-run".into(),
        run.display().to_string(),
        "--repeat".into(),
        if quick { "3".into() } else { "10".into() },
    ];
    let line = json_lines(py, &peers_dir().join("opencv_calibrate.py"), &args)?.remove(0);
    let detect = find(figs, "calib/detect/640x360x32")?;
    detect.set_peer(cv, num(&line, "detect_ms", "opencv calibration peer")?);
    detect.extra.insert("corners_vs_peer".into(), line.get("corners_vs_ours").cloned().unwrap_or_default());
    detect.extra.insert("peer_views".into(), line.get("views").cloned().unwrap_or_default());
    let zmax = line.get("params_vs_ours").and_then(|o| o.as_object()).map(|o| {
        o.values().filter_map(|v| v.get("z").and_then(|z| z.as_f64())).fold(0.0f64, |m, z| m.max(z.abs()))
    });
    let baseline_diff = line.pointer("/params_vs_ours/baseline_m/diff").cloned().unwrap_or_default();
    let calib = find(figs, "calib/calibrate/16pairs")?;
    calib.set_peer(cv, num(&line, "calibrate_ms", "opencv calibration peer")?);
    calib.extra.insert("params_max_abs_z_vs_peer".into(), zmax.into());
    calib.extra.insert("baseline_diff_vs_peer_m".into(), baseline_diff);
    calib.extra.insert("peer_rms_stereo_px".into(), line.get("rms_stereo").cloned().unwrap_or_default());
    Ok(())
}

/// pybullet's version, or why it cannot be imported.
fn pybullet_version(py: &Path) -> Result<String> {
    let out = Command::new(py)
        .args(["-c", "import importlib.metadata as m, pybullet; print(m.version('pybullet'))"])
        .output()
        .context("asking pybullet's version")?;
    if !out.status.success() {
        bail!(
            "{} cannot import pybullet (pip install pybullet==3.2.7): {}",
            py.display(),
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The work the peers repeat: what our side of the run measured.
#[derive(Clone, Copy)]
pub struct PeerWork<'a> {
    /// The nets shapes (PyTorch's train step).
    pub shapes: &'a [NetShape],
    /// The stereo pairs (OpenCV's BM and SGBM), by tag.
    pub pairs: &'a [(String, StereoWork)],
    /// The chessboard images and our calibration of them (OpenCV's calibration).
    pub calib: Option<&'a CalibWork>,
    /// Whether the one-thread render figures ran (pybullet's TinyRenderer).
    pub render: bool,
    /// SB3's DQN run: its steps and the name of our figure.
    pub dqn: Option<(u64, &'a str)>,
}

/// Runs every peer and attaches its figures.
pub fn run_all(quick: bool, dir: &Path, work: &PeerWork<'_>, figs: &mut Vec<Figure>) -> Result<()> {
    let PeerWork { shapes, pairs, calib, render, dqn } = *work;
    let py = python(dir)?;
    let ver = versions(&py)?;
    let v = |k: &str| ver.get(k).and_then(|x| x.as_str()).unwrap_or("?").to_string();
    let q: Vec<String> = if quick { vec!["--quick".into()] } else { vec![] };

    // PyTorch train steps on the same shapes, in rounds alternating with ours
    if !shapes.is_empty() {
        let shapes_path = dir.join("nets_shapes.json");
        rl_core::checkpoint::write_atomic(&shapes_path, serde_json::to_string_pretty(&shapes)?.as_bytes())?;
        let torch = format!("pytorch-{}", v("torch"));
        let mut items = Vec::new();
        for sh in shapes {
            let mut st = NetStep::new(sh)?;
            items.push(Paired::new(sh.name, format!("nets/train_step/{}", sh.name), move || st.step()));
        }
        let args = [shapes_path.display().to_string()];
        paired_rounds(&py, &peers_dir().join("torch_train_step.py"), &args, quick, &torch, items, figs)?;
    }

    // OpenCV on the same pairs
    if !pairs.is_empty() {
        let mut args = Vec::new();
        for (tag, sw) in pairs {
            let l = dir.join(format!("pair_{tag}_left.png"));
            let r = dir.join(format!("pair_{tag}_right.png"));
            stereo_vision::write_png_u8(&sw.left, &l).with_context(|| format!("writing {}", l.display()))?;
            stereo_vision::write_png_u8(&sw.right, &r).with_context(|| format!("writing {}", r.display()))?;
            args.push(format!("{tag}={},{}", l.display(), r.display()));
        }
        args.extend(q.iter().cloned());
        let cv = format!("opencv-{}", v("opencv"));
        for line in json_lines(&py, &peers_dir().join("opencv_stereo.py"), &args)? {
            let algo = line.get("algo").and_then(|x| x.as_str()).context("opencv peer: line without algo")?;
            let name = line.get("name").and_then(|x| x.as_str()).context("opencv peer: line without name")?;
            let ms = num(&line, "median_ms", "opencv peer")?;
            let valid = line.get("valid").cloned().unwrap_or_default();
            let f = find(figs, &format!("stereo/{algo}/{name}"))?;
            f.set_peer(&cv, ms);
            f.extra.insert("peer_valid_pixels".into(), valid);
        }
    }

    // OpenCV's chessboard calibration on the same 32 images
    if let Some(cw) = calib {
        calib_peer(&py, dir, quick, cw, &format!("opencv-{}", v("opencv")), figs)?;
    }

    // pybullet's TinyRenderer on the one-thread render figures' image sizes
    if render {
        match pybullet_version(&py) {
            Ok(pv) => {
                // our side of the three one-thread figures, the same work as theirs
                let rw = RenderWork::new()?;
                let uav = UavCamera::new()?;
                let side = uav.side().to_string();
                let mut stereo = rw.stereo(640, 360, false);
                let mut depth = rw.depth84();
                let items = vec![
                    Paired::new("stereo", "render/miro-stereo-640x360@1t", move || Ok(stereo.render())),
                    Paired::new("depth", "render/depth-84x84@1t", move || Ok(depth.one())),
                    Paired::new("rgb", format!("render/uav-camera-{side}x{side}@1t"), || uav.capture()),
                ];
                let args: Vec<String> = ["stereo", "640", "360", "depth", "84", "84", "rgb", &side, &side]
                    .iter()
                    .map(|s| s.to_string())
                    .collect();
                let name = format!("pybullet-tinyrenderer-{pv}");
                paired_rounds(
                    &py,
                    &peers_dir().join("pybullet_render.py"),
                    &args,
                    quick,
                    &name,
                    items,
                    figs,
                )?;
            }
            Err(e) => tracing::warn!("no TinyRenderer comparison: {e:#}"),
        }
    }

    // SB3 DQN on CartPole, same settings, same number of steps
    if let Some((dqn_steps, dqn_name)) = dqn {
        let script = peers_dir().join("sb3_cartpole_dqn.py");
        let line = json_lines(&py, &script, &["0".into(), dqn_steps.to_string()])?.remove(0);
        let f = find(figs, dqn_name)?;
        f.set_peer(&format!("sb3-{}", v("sb3")), num(&line, "train_s", "sb3 peer")?);
        f.extra.insert("peer_eval_mean_return".into(), line.get("eval_mean").cloned().unwrap_or_default());
    }
    figs.push(Figure::from_seconds("peer/versions", "-", 1.0, 1).extra("versions", ver));
    Ok(())
}
