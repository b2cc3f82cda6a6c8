//! `MiroEnv`: the MiRo obstacle-avoidance task of the q-vs-dqn experiment
//! (`docs/studies/q-vs-dqn.md`) in `miro_room` (7 × 9 m) or `miro_arena` (3 × 3 m).
//!
//! - Actions (`Discrete(3)`): 0 = left (turn in place at +ω), 1 = right (−ω), 2 = forward (v), held
//!   for the control period; ω = 0.79 rad/s, v = 0.1 m/s, period 0.5 s (config). Motion by
//!   `robots::drive::integrate`, swept against the scene with the URDF collision geometry.
//! - Rewards: forward +2, left/right +0.3; a contact during the motion gives −10 and terminates
//!   the episode (the robot stops at the contact pose). Truncation after `max_steps` (1000).
//! - Start: a uniformly random pose in the scene's `robot` spawn region whose clearance is at
//!   least `start_clearance`, drawn from the environment's ChaCha8 stream (`reset(Some(seed))`
//!   reseeds it; same seed, same episode, bit for bit).
//! - Observation: `Vec<f32>` of the 3 mean distances (metres, optical-axis depth Z) of the left,
//!   middle and right thirds of the whole rectified disparity map (`width` × `height`, the paper's
//!   213 × 360 cells at 640 × 360), each clamped to [0, 20]. A pixel without a disparity counts by
//!   the config's [`InvalidPixels`] rule (default: as the matcher's near limit).
//!   [`MiroEnv::state_index`] quantises them as the paper: 140…440 in steps of 5 in the config's
//!   [`BinUnit`] (default cm), 60 bins a cell, values outside clamp into the end bins (eq. 6),
//!   216 000 states. For a network input, [`network_input`] maps 140…440 to 0…1 (clamped as eq. 6
//!   unless configured otherwise).
//! - Rectified map: the rectifying rotations of the toed-out pair (Bouguet), re-framed to a pinhole
//!   of the eye's pixel size that shows only the field both eyes see for every depth down to the
//!   matcher's near limit `stereo_near_m`, symmetric about the rectified axis: the left edge of the
//!   left view must lie in the right eye's field both at infinity and shifted by the disparity of
//!   the near limit. The matched images carry the block matcher's margins around that map
//!   (`num_disparities − 1 + block/2` columns on the left, `block/2` elsewhere), so every reported
//!   pixel has the full search range; the disparity map the cells tile is exactly the map.
//! - Sensor: a [`ColumnCells`] over a depth source chosen once from the config's [`ObsMode`]:
//!   `stereo` is a [`StereoCamera`] (both eyes rendered with lens distortion and pixel noise →
//!   stereo-vision undistort + rectify + StereoBM with its speckle filter → Z = f·T/d); `depth` is a
//!   [`DepthCamera`] at the same rectified left view (ground truth, no distortion, no noise).
//! - Poses: [`robots::Pose2`], kept at f32 precision after every step and by [`MiroEnv::set_pose`]
//!   (the sweep and the contact pose are computed in parry's f32), so an episode is the same bit for
//!   bit whatever precision a caller's pose had.
//! - Cameras: the eye optical frames come from `miro.urdf` forward kinematics at the configured
//!   neck pose. Each eye spans the paper's 120° × 62° with square pixels at 16:9, which a pinhole
//!   cannot (it would span 88.5° vertically): [`crate::camera::wide_angle`] gives it a radial
//!   (barrel) Brown–Conrady lens solved for that field, plus small tangential terms; the stereo
//!   pipeline undistorts it. The two eyes turned 27° outward then overlap by 120 − 54 = 66° at
//!   infinity, "a little over 60°" as the paper says.

use crate::camera::{pinhole, wide_angle};
use crate::error::SimError;
use crate::record::{Route, StepRecord};
use crate::render::{DepthImage, Renderer, RgbImage};
use crate::robot_body::{collision_body, pose_from_affine};
use crate::scene::Scene;
use crate::sensors::{ColumnCells, DepthCamera, RgbCamera, Sensor, StereoCamera, Surroundings};
use crate::world::{self, Body, World};
use glam::DAffine3;
use parry3d::math::Pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_core::{Env, EnvError, Space, Step};
use robots::Pose2;
use robots::assets::miro_names;
use std::sync::Arc;

pub use crate::sensors::InvalidPixels;
use stereo_vision::depth::CellQuantiser;
use stereo_vision::{Camera, Distortion, Image, RigFile, StereoBm, StereoBmParams, StereoRig};

/// Action indices.
pub const LEFT: usize = 0;
pub const RIGHT: usize = 1;
pub const FORWARD: usize = 2;

/// Largest distance reported in an observation (m).
pub const MAX_DISTANCE_M: f32 = 20.0;

/// Which depth source the environment's sensor is built on (config and summary key `obs`:
/// `"stereo"` or `"depth"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsMode {
    /// Render both eyes, rectify, block-match, reproject.
    Stereo,
    /// Ground-truth depth rendered from the rectified left camera.
    Depth,
}

impl std::str::FromStr for ObsMode {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s {
            "stereo" => Ok(ObsMode::Stereo),
            "depth" => Ok(ObsMode::Depth),
            other => Err(SimError::config("obs", other, "`stereo` or `depth`")),
        }
    }
}

/// The unit of the paper's bins 140 … 440 step 5 (the paper gives none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BinUnit {
    /// Centimetres: 1.40 … 4.40 m.
    #[default]
    Cm,
    /// Millimetres: 0.140 … 0.440 m.
    Mm,
}

impl BinUnit {
    /// Bin units per metre.
    pub fn per_metre(self) -> f64 {
        match self {
            BinUnit::Cm => 100.0,
            BinUnit::Mm => 1000.0,
        }
    }
}

impl std::str::FromStr for BinUnit {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s {
            "cm" => Ok(BinUnit::Cm),
            "mm" => Ok(BinUnit::Mm),
            other => Err(SimError::config("bin unit", other, "`cm` or `mm`")),
        }
    }
}

impl std::str::FromStr for InvalidPixels {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s {
            "near" => Ok(InvalidPixels::Near),
            "drop" => Ok(InvalidPixels::Drop),
            other => Err(SimError::config("invalid pixels", other, "`near` or `drop`")),
        }
    }
}

/// Every parameter of the MiRo environment (defaults: the q-vs-dqn study, `docs/studies/q-vs-dqn.md`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MiroConfig {
    /// Scene name in `assets/scenes/` (`miro_room`, `miro_arena`) or a path to a `.toml` file.
    pub scene: String,
    pub obs: ObsMode,
    /// Eye image size (pixels); the rectified disparity map the cells tile has the same size.
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view of each eye (degrees).
    pub hfov_deg: f64,
    /// Vertical field of view of each eye (degrees); 0: a pinhole of `hfov_deg` with `distortion`
    /// as given. Otherwise the radial terms are solved for the field ([`wide_angle`]) and only the
    /// tangential p1, p2 of `distortion` are taken (its k1, k2, k3 must then be 0).
    pub vfov_deg: f64,
    /// Brown–Conrady (k1, k2, p1, p2, k3) of both eyes (the stereo pipeline undistorts it).
    pub distortion: [f64; 5],
    /// The block matcher's near limit (m): the search range reaches down to it, and the rectified
    /// map keeps only the field both eyes see at every depth beyond it.
    pub stereo_near_m: f64,
    /// What a pixel without a disparity counts as in a cell's mean.
    pub invalid_pixels: InvalidPixels,
    /// The unit of the bins 140 … 440.
    pub bin_unit: BinUnit,
    /// Pixel noise of the eye images (8-bit levels).
    pub noise_sigma: f32,
    /// Neck joints (rad): LIFT, YAW, PITCH.
    pub neck: [f64; 3],
    pub linear_speed: f64,
    pub angular_speed: f64,
    pub control_period: f64,
    pub reward_forward: f64,
    pub reward_turn: f64,
    pub reward_collision: f64,
    pub max_steps: usize,
    /// Minimum clearance (m) of a start pose.
    pub start_clearance: f32,
    /// StereoBM block size (odd); 0 chooses from the width (≈ width / 40).
    pub bm_block_size: i32,
    /// StereoBM disparities (multiple of 16); 0 chooses enough for depths down to `stereo_near_m`.
    pub bm_num_disparities: i32,
    /// StereoBM texture threshold and uniqueness ratio (OpenCV defaults 10 and 15).
    pub bm_texture_threshold: i32,
    pub bm_uniqueness_ratio: i32,
    /// StereoBM left–right check tolerance in pixels (OpenCV's `disp12MaxDiff`; negative, the
    /// OpenCV default, disables it).
    #[serde(default = "no_left_right_check")]
    pub bm_disp12_max_diff: i32,
    /// StereoBM speckle filter window (OpenCV's `speckleWindowSize`): a connected region of at most
    /// this many pixels whose neighbours' disparities differ by at most `bm_speckle_range` is made
    /// invalid. 0 (OpenCV's default) disables it; negative chooses [`speckle_window_for`] of the
    /// map (0.7 % of its pixels: 100 at 160 × 90), the study's default — nearer than the near
    /// limit BM returns false matches in small patches, which the filter turns into invalid
    /// pixels, and those count as near (`docs/studies/q-vs-dqn.md`).
    #[serde(default = "auto_speckle_window")]
    pub bm_speckle_window_size: i32,
    /// StereoBM speckle range in 1/16 px, as OpenCV's StereoBM applies it (16: 1 px).
    #[serde(default = "speckle_range_one_px")]
    pub bm_speckle_range: i32,
    /// Split rendering rows over rayon threads (off when several envs run in parallel).
    pub parallel_render: bool,
    /// Record per-step poses, actions and rewards of the current episode.
    pub record: bool,
}

impl Default for MiroConfig {
    fn default() -> Self {
        MiroConfig {
            scene: "miro_room".into(),
            obs: ObsMode::Stereo,
            width: 320,
            height: 180,
            hfov_deg: 120.0,
            vfov_deg: 62.0,
            distortion: [0.0, 0.0, 5e-4, -3e-4, 0.0],
            stereo_near_m: 0.5,
            invalid_pixels: InvalidPixels::Near,
            bin_unit: BinUnit::Cm,
            noise_sigma: 2.0,
            neck: [34f64.to_radians(), 0.0, 0.0],
            linear_speed: 0.1,
            angular_speed: 0.79,
            control_period: 0.5,
            reward_forward: 2.0,
            reward_turn: 0.3,
            reward_collision: -10.0,
            max_steps: 1000,
            start_clearance: 0.15,
            bm_block_size: 0,
            bm_num_disparities: 0,
            bm_texture_threshold: 10,
            bm_uniqueness_ratio: 15,
            bm_disp12_max_diff: -1,
            bm_speckle_window_size: -1,
            bm_speckle_range: 16,
            parallel_render: true,
            record: true,
        }
    }
}

impl MiroConfig {
    /// The training room with observation mode `obs`.
    pub fn room(obs: ObsMode) -> Self {
        MiroConfig { obs, ..Default::default() }
    }
    /// The unseen 3 × 3 m arena with observation mode `obs`.
    pub fn arena(obs: ObsMode) -> Self {
        MiroConfig { scene: "miro_arena".into(), obs, ..Default::default() }
    }

    fn validate(&self) -> Result<(), SimError> {
        let pos = |field: &str, v: f64| -> Result<(), SimError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::config(field, v, "a positive number"))
            }
        };
        if self.width < 32 || self.height < 16 || self.width > 4096 || self.height > 4096 {
            return Err(SimError::config(
                "width/height",
                format!("{}x{}", self.width, self.height),
                "at least 32x16, at most 4096x4096",
            ));
        }
        if !(self.hfov_deg > 60.0 && self.hfov_deg < 170.0) {
            return Err(SimError::config(
                "hfov_deg",
                self.hfov_deg,
                "in (60, 170) so that the toed-out eyes overlap",
            ));
        }
        if !(self.vfov_deg == 0.0 || (self.vfov_deg > 10.0 && self.vfov_deg < 170.0)) {
            return Err(SimError::config("vfov_deg", self.vfov_deg, "0 (pinhole) or in (10, 170)"));
        }
        if self.vfov_deg > 0.0 && [0, 1, 4].iter().any(|&k| self.distortion[k] != 0.0) {
            return Err(SimError::config(
                "distortion",
                format!("{:?}", self.distortion),
                "k1 = k2 = k3 = 0 when vfov_deg is set (the radial terms are solved from the field)",
            ));
        }
        if !(self.stereo_near_m.is_finite() && self.stereo_near_m >= 0.05) {
            return Err(SimError::config("stereo_near_m", self.stereo_near_m, "at least 0.05 m"));
        }
        pos("linear_speed", self.linear_speed)?;
        pos("angular_speed", self.angular_speed)?;
        pos("control_period", self.control_period)?;
        if self.max_steps == 0 {
            return Err(SimError::config("max_steps", 0, "at least 1"));
        }
        if !(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0) {
            return Err(SimError::config("noise_sigma", self.noise_sigma, ">= 0"));
        }
        if self.bm_speckle_range < 0 {
            return Err(SimError::config("bm_speckle_range", self.bm_speckle_range, ">= 0 (1/16 px)"));
        }
        if !(self.start_clearance.is_finite() && self.start_clearance >= 0.0) {
            return Err(SimError::config("start_clearance", self.start_clearance, ">= 0"));
        }
        Ok(())
    }
}

fn no_left_right_check() -> i32 {
    -1
}

fn auto_speckle_window() -> i32 {
    -1
}

fn speckle_range_one_px() -> i32 {
    16
}

/// The speckle window the study chooses for a `width` × `height` map: 1/144 of its pixels (100
/// at 160 × 90, 1600 at 640 × 360). The smallest obstacle of the study's scenes, a 0.12 m box
/// 1 m high, covers about 2.6 % of a 160 × 90 map at 3 m; the false matches nearer than the
/// matcher's limit form patches below 0.7 % (measured with `examples/miro_approach.rs`).
pub fn speckle_window_for(width: u32, height: u32) -> i32 {
    ((width as u64 * height as u64 + 72) / 144) as i32
}

/// Maps distances in metres to the network input scale: 140 → 0 and 440 → 1 in `unit`, clamped
/// to [0, 1] when `clamp` (eq. 6 maps [0, ∞] onto 140 … 440).
pub fn network_input(obs: &[f32], unit: BinUnit, clamp: bool) -> Vec<f32> {
    let k = unit.per_metre() as f32;
    obs.iter()
        .map(|d| {
            let x = (d * k - 140.0) / 300.0;
            if clamp { x.clamp(0.0, 1.0) } else { x }
        })
        .collect()
}

/// The eye camera of a config: [`wide_angle`] for a set `vfov_deg`, else a pinhole.
pub fn eye_camera(config: &MiroConfig) -> Result<Camera, SimError> {
    let (w, h) = (config.width as usize, config.height as usize);
    if config.vfov_deg > 0.0 {
        wide_angle(w, h, config.hfov_deg, config.vfov_deg, (config.distortion[2], config.distortion[3]))
    } else {
        pinhole(w, h, config.hfov_deg, Distortion::from_array(config.distortion))
    }
}

/// The rectified map's layout: the rig (re-framed rectification with the matcher's margins), the
/// matcher, and the window `[u0, u1) × [v0, v1)` of the matched images that is the map.
struct StereoLayout {
    rig: StereoRig,
    bm: StereoBm,
    columns: (usize, usize),
    rows: (usize, usize),
    /// The nearest depth the matcher measures: f·T / (num_disparities − 1).
    near_m: f64,
}

/// Whether `cam`, rotated by `r` (`p_rect = r · p_cam`), sees the rectified normalised direction
/// (x, y, 1) inside its image.
fn sees(cam: &Camera, r: glam::DMat3, x: f64, y: f64) -> bool {
    cam.project(r.transpose() * glam::DVec3::new(x, y, 1.0)).is_some_and(|px| {
        px.x >= 0.0 && px.y >= 0.0 && px.x <= (cam.width - 1) as f64 && px.y <= (cam.height - 1) as f64
    })
}

/// The layout from the rig the pipeline believes in: both cameras and the relative pose
/// `x_right = r·x_left + t` (the true eyes, or a calibration of them).
fn stereo_layout(
    config: &MiroConfig,
    left: Camera,
    right: Camera,
    r: glam::DMat3,
    t: glam::DVec3,
) -> Result<StereoLayout, SimError> {
    let base = StereoRig::new(left, right, r, t, &Default::default())?;
    let (r1, r2) = (base.rect.r1, base.rect.r2);
    let t = base.baseline();
    if !base.rect.horizontal || base.rect.tx() >= 0.0 {
        return Err(SimError::config(
            "eye poses",
            "the MiRo eyes",
            "a horizontal pair, right eye on the right",
        ));
    }
    let (w, h) = (config.width as usize, config.height as usize);
    let aspect = (h as f64 - 1.0) / (w as f64 - 1.0);
    let shift = t / config.stereo_near_m; // disparity of the near limit, normalised
    // every border point of the map: the left eye sees it, the right eye at infinity and at the near limit
    let fits = |hx: f64| {
        let hy = hx * aspect;
        let n = 64;
        (0..=n).all(|k| {
            let s = -1.0 + 2.0 * k as f64 / n as f64;
            [(s * hx, -hy), (s * hx, hy), (-hx, s * hy), (hx, s * hy)].iter().all(|&(x, y)| {
                sees(&left, r1, x, y) && sees(&right, r2, x, y) && sees(&right, r2, x - shift, y)
            })
        })
    };
    if !fits(1e-3) {
        return Err(SimError::config(
            "stereo_near_m",
            config.stereo_near_m,
            "a near limit at which the eyes still share a field",
        ));
    }
    let (mut lo, mut hi) = (1e-3f64, 4.0f64);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) { lo = mid } else { hi = mid }
    }
    let f = (w as f64 - 1.0) / 2.0 / lo;
    let block = if config.bm_block_size > 0 {
        config.bm_block_size
    } else {
        let b = (config.width as i32 / 40).max(5);
        if b % 2 == 0 { b + 1 } else { b }
    };
    let ndisp = if config.bm_num_disparities > 0 {
        config.bm_num_disparities
    } else {
        let need = (f * t / config.stereo_near_m).ceil() as i32 + 1;
        ((need + 15) / 16 * 16).max(16)
    };
    let bm = StereoBm::new(StereoBmParams {
        block_size: block,
        num_disparities: ndisp,
        texture_threshold: config.bm_texture_threshold,
        uniqueness_ratio: config.bm_uniqueness_ratio,
        disp12_max_diff: config.bm_disp12_max_diff,
        speckle_window_size: if config.bm_speckle_window_size < 0 {
            speckle_window_for(config.width, config.height)
        } else {
            config.bm_speckle_window_size
        },
        speckle_range: config.bm_speckle_range,
        ..Default::default()
    });
    bm.params.validate()?;
    let half = (block / 2) as usize;
    let margin = ndisp as usize - 1 + half;
    let size = (w + margin + half, h + 2 * half);
    let cx = (w as f64 - 1.0) / 2.0 + margin as f64;
    let cy = (h as f64 - 1.0) / 2.0 + half as f64;
    let rect = base.rect.reframed(f, cx, cy, size)?;
    let rig = StereoRig::from_rectification(left, right, rect)?;
    let near_m = f * t / (ndisp as f64 - 1.0);
    Ok(StereoLayout { rig, bm, columns: (margin, margin + w), rows: (half, half + h), near_m })
}

/// The Q-table index of 3 mean distances (metres): each quantised into 140 … 440 step 5 of
/// `unit` (outside values clamp into the end bins, eq. 6), cell 0 most significant.
pub fn state_index(q: &CellQuantiser, unit: BinUnit, obs: &[f32]) -> usize {
    let k = unit.per_metre();
    obs.iter().take(q.cells).fold(0usize, |acc, &d| acc * q.bins + q.bin(d as f64 * k))
}

/// One observation's intermediate images (for figures and debugging).
#[derive(Debug, Clone)]
pub struct Capture {
    pub left: RgbImage,
    pub right: RgbImage,
    /// Rectified grey pair (stereo mode).
    pub rectified: Option<(Image<u8>, Image<u8>)>,
    /// Disparity in pixels (NaN invalid), rectified left frame (stereo mode).
    pub disparity: Option<Image<f32>>,
    /// Depth used for the state (stereo: from disparity; depth: ground truth), cropped to the cells.
    pub depth: Image<f32>,
    /// Ground-truth depth of the same crop.
    pub true_depth: DepthImage,
    /// The 3 cell means (m), as the observation.
    pub obs: Vec<f32>,
}

/// A depth source of the cells (stereo rig or depth camera), shared with the env's figure helpers.
type DepthSource = Arc<dyn Sensor<Output = Image<f32>> + Send + Sync>;

/// The MiRo environment.
pub struct MiroEnv {
    pub config: MiroConfig,
    world: World,
    renderer: Renderer,
    body: Body,
    /// The eyes, their rig and matcher (for the stereo sensor, the eye poses and figures).
    stereo: Arc<StereoCamera>,
    /// Ground-truth depth of the cells' crop of the rectified left view.
    truth: Arc<DepthCamera>,
    /// The observation: 3 column-cell means of the configured depth source.
    sensor: ColumnCells<DepthSource>,
    rng: ChaCha8Rng,
    pose: Pose2,
    steps: usize,
    live: bool,
    last_obs: Vec<f32>,
    route: Route,
    episode: u64,
}

impl std::fmt::Debug for MiroEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MiroEnv").field("config", &self.config).field("pose", &self.pose).finish()
    }
}

/// `p` rounded to f32 precision (the precision of the sweep's geometry).
fn at_f32(p: Pose2) -> Pose2 {
    Pose2::new(p.x as f32 as f64, p.y as f32 as f64, p.yaw as f32 as f64)
}

impl MiroEnv {
    /// Build the environment (loads the scene and `miro.urdf`, builds the stereo rig); `seed`
    /// seeds the random stream until the first `reset(Some(..))`.
    pub fn new(config: MiroConfig, seed: u64) -> Result<Self, SimError> {
        Self::build(config, seed, None)
    }

    /// As [`MiroEnv::new`], but the stereo pipeline undistorts, rectifies and reprojects with
    /// `calibrated` (e.g. a chessboard calibration of the eyes) instead of the true eyes, as a
    /// robot with real cameras must; the eyes are still rendered through the true cameras. A rig
    /// of another image size is resampled to the config's ([`RigFile::scaled`]).
    pub fn with_calibration(config: MiroConfig, seed: u64, calibrated: &RigFile) -> Result<Self, SimError> {
        Self::build(config, seed, Some(calibrated))
    }

    fn build(config: MiroConfig, seed: u64, calibrated: Option<&RigFile>) -> Result<Self, SimError> {
        config.validate()?;
        let scene = if config.scene.ends_with(".toml") {
            Scene::load(&config.scene)?
        } else {
            Scene::builtin(&config.scene)?
        };
        if scene.spawn("robot").is_none() {
            return Err(SimError::config(
                "scene spawn regions",
                &scene.source,
                "a [[spawn]] region named `robot`",
            ));
        }
        let robot = robots::assets::miro()?;
        let q = robot.config_from_named(&[
            (miro_names::LIFT, config.neck[0]),
            (miro_names::YAW, config.neck[1]),
            (miro_names::PITCH, config.neck[2]),
        ])?;
        if !robot.within_limits(&q) {
            return Err(SimError::config(
                "neck",
                format!("{:?}", config.neck),
                "LIFT/YAW/PITCH within miro.urdf's limits",
            ));
        }
        let body = collision_body(&robot, &q)?;
        let a_left: DAffine3 = robot.link_pose(&q, miro_names::CAMERA_LEFT_OPTICAL)?;
        let a_right: DAffine3 = robot.link_pose(&q, miro_names::CAMERA_RIGHT_OPTICAL)?;

        let eye = eye_camera(&config)?;
        let layout = match calibrated {
            None => {
                let rel = a_right.inverse() * a_left;
                stereo_layout(&config, eye, eye, rel.matrix3, rel.translation)?
            }
            Some(rig) => {
                let (w, h) = (config.width as usize, config.height as usize);
                let rig =
                    if (rig.left.width, rig.left.height) == (w, h) { rig.clone() } else { rig.scaled(w, h)? };
                rig.validate()?;
                let r = stereo_vision::camera::mat3_rows(rig.r);
                stereo_layout(&config, rig.left, rig.right, r, glam::DVec3::from_array(rig.t))?
            }
        };
        let StereoLayout { rig, bm, columns, rows, near_m } = layout;
        let parallel = config.parallel_render;
        let eye_at = |a: &DAffine3| RgbCamera::new(eye, pose_from_affine(a), config.noise_sigma, parallel);
        let stereo = Arc::new(StereoCamera::new(eye_at(&a_left), eye_at(&a_right), rig, bm, columns, rows)?);
        let (rect_cam, base_from_rect) = stereo.rectified_view()?;
        let truth = Arc::new(DepthCamera::new(rect_cam, base_from_rect, parallel));
        let source: DepthSource = match config.obs {
            ObsMode::Stereo => stereo.clone(),
            ObsMode::Depth => truth.clone(),
        };
        let sensor = ColumnCells {
            source,
            quantiser: CellQuantiser::default(),
            max_m: MAX_DISTANCE_M,
            invalid: config.invalid_pixels,
            near_m: near_m as f32,
        };
        let world = World::new(scene.clone());
        let renderer = Renderer::new(&scene);
        let env = MiroEnv {
            route: Route::new(&scene.name),
            config,
            world,
            renderer,
            body,
            stereo,
            truth,
            sensor,
            rng: ChaCha8Rng::seed_from_u64(seed),
            pose: Pose2::default(),
            steps: 0,
            live: false,
            last_obs: vec![0.0; 3],
            episode: 0,
        };
        // a start pose must exist
        let mut probe = ChaCha8Rng::seed_from_u64(seed ^ 0xabcd);
        env.sample_start(&mut probe)?;
        Ok(env)
    }

    fn sample_start(&self, rng: &mut ChaCha8Rng) -> Result<Pose2, SimError> {
        let Some(region) = self.world.scene.spawn("robot") else {
            return Err(SimError::config(
                "scene spawn regions",
                &self.world.scene.source,
                "a region named `robot`",
            ));
        };
        for _ in 0..20_000 {
            let x = rng.random_range(region.rect.min.x..=region.rect.max.x);
            let y = rng.random_range(region.rect.min.y..=region.rect.max.y);
            let yaw = if region.yaw[0] < region.yaw[1] {
                rng.random_range(region.yaw[0]..region.yaw[1])
            } else {
                region.yaw[0]
            };
            let p = Pose2::new(x as f64, y as f64, yaw as f64);
            if self.world.body_clearance(&self.body, p, 0.0, 1.0) >= self.config.start_clearance {
                return Ok(p);
            }
        }
        Err(SimError::config(
            "start_clearance",
            self.config.start_clearance,
            "a clearance that some pose in the `robot` spawn region has",
        ))
    }

    /// The world (scene and parry shapes).
    pub fn world(&self) -> &World {
        &self.world
    }
    /// The robot's collision body (URDF collision elements at the neck pose, base frame).
    pub fn body(&self) -> &Body {
        &self.body
    }
    /// The stereo rig (eye cameras, rectification).
    pub fn rig(&self) -> &StereoRig {
        self.stereo.rig()
    }
    /// The stereo sensor (eyes, rig, matcher, reported columns).
    pub fn stereo(&self) -> &StereoCamera {
        &self.stereo
    }
    /// The ground-truth depth camera of the cells' crop.
    pub fn depth_camera(&self) -> &DepthCamera {
        &self.truth
    }
    /// Current planar pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// The recorded route of the current (or last) episode.
    pub fn route(&self) -> &Route {
        &self.route
    }
    /// The column range `[u0, u1)` of the matched rectified left image that is the map the cells
    /// tile (`width` columns).
    pub fn cell_columns(&self) -> (usize, usize) {
        self.stereo.columns()
    }
    /// The nearest depth the block matcher measures (m); invalid pixels count as this under
    /// [`InvalidPixels::Near`].
    pub fn stereo_near_limit(&self) -> f32 {
        self.sensor.near_m
    }
    /// The quantiser (140…440 in the bin unit, step 5, 3 cells).
    pub fn quantiser(&self) -> &CellQuantiser {
        &self.sensor.quantiser
    }
    /// Number of Q-table states (216 000).
    pub fn num_states(&self) -> usize {
        self.quantiser().num_states()
    }

    /// The Q-table index of an observation (3 mean distances in metres) in the config's bin unit.
    pub fn state_index(&self, obs: &[f32]) -> usize {
        state_index(self.quantiser(), self.config.bin_unit, obs)
    }

    /// Eye optical poses in the world at planar pose `p` (left, right).
    pub fn eye_poses(&self, p: Pose2) -> (Pose, Pose) {
        let base = world::base_pose(&p, 0.0);
        (self.stereo.left.pose(&base), self.stereo.right.pose(&base))
    }

    /// Place the robot (for figures and tests; a live episode continues from there). The pose is
    /// kept at f32 precision, as every pose of an episode.
    pub fn set_pose(&mut self, p: Pose2) {
        self.pose = at_f32(p);
    }

    fn base(&self) -> Pose {
        world::base_pose(&self.pose, 0.0)
    }

    fn surroundings(&self, noise_seed: u64) -> Surroundings<'_> {
        Surroundings { world: &self.world, renderer: &self.renderer, noise_seed }
    }

    /// Render both eyes at the current pose.
    pub fn render_eyes(&self, noise_seed: u64) -> (RgbImage, RgbImage) {
        self.stereo.render_eyes(&self.renderer, &self.base(), noise_seed)
    }

    /// Ground-truth depth of the cell crop of the rectified left camera at the current pose.
    pub fn true_depth(&self) -> DepthImage {
        let t = &self.truth;
        self.renderer.render_depth(&t.model, &t.pose(&self.base()), t.parallel)
    }

    /// Observe at the current pose, returning every intermediate image.
    pub fn capture(&self, noise_seed: u64) -> Result<Capture, SimError> {
        let at = self.surroundings(noise_seed);
        let base = self.base();
        let true_depth = self.true_depth();
        match self.config.obs {
            ObsMode::Stereo => {
                let c = self.stereo.capture(&at, &base)?;
                let obs = self.sensor.means(&c.depth);
                Ok(Capture {
                    left: c.left,
                    right: c.right,
                    rectified: Some((c.rectified.left, c.rectified.right)),
                    disparity: Some(c.disparity),
                    depth: c.depth,
                    true_depth,
                    obs,
                })
            }
            ObsMode::Depth => {
                let (left, right) = self.render_eyes(noise_seed);
                let obs = self.sensor.means(&true_depth);
                let depth = true_depth.clone();
                Ok(Capture { left, right, rectified: None, disparity: None, depth, true_depth, obs })
            }
        }
    }

    fn observe(&mut self) -> Result<Vec<f32>, SimError> {
        let noise_seed = self.rng.random::<u64>();
        self.sensor.sense(&self.surroundings(noise_seed), &self.base())
    }

    fn record(&mut self, action: Option<usize>, reward: f64, collided: bool) {
        if self.config.record {
            self.route.records.push(StepRecord {
                step: self.steps,
                pose: self.pose,
                action,
                reward,
                collided,
            });
        }
    }
}

impl Env for MiroEnv {
    type Obs = Vec<f32>;
    type Action = usize;

    fn observation_space(&self) -> Space {
        Space::uniform_box(&[3], 0.0, MAX_DISTANCE_M)
    }

    fn action_space(&self) -> Space {
        Space::Discrete(3)
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let mut rng = self.rng.clone();
        // new() proved a start pose exists; fall back to the region centre only if sampling fails.
        self.pose = self.sample_start(&mut rng).unwrap_or_else(|_| {
            let r = self.world.scene.spawn("robot").map(|s| s.rect);
            r.map(|r| Pose2::new((0.5 * (r.min.x + r.max.x)) as f64, (0.5 * (r.min.y + r.max.y)) as f64, 0.0))
                .unwrap_or_default()
        });
        self.rng = rng;
        self.steps = 0;
        self.live = true;
        self.episode += 1;
        self.route = Route::new(&self.world.scene.name);
        self.record(None, 0.0, false);
        let obs = self.observe().map_err(|e| EnvError::Other(format!("MiRo reset: {e}")))?;
        self.last_obs = obs.clone();
        Ok(obs)
    }

    fn step(&mut self, action: usize) -> Result<Step<Vec<f32>>, EnvError> {
        if !self.live {
            return Err(EnvError::NeedsReset);
        }
        let c = &self.config;
        let (v, w, reward) = match action {
            LEFT => (0.0, c.angular_speed, c.reward_turn),
            RIGHT => (0.0, -c.angular_speed, c.reward_turn),
            FORWARD => (c.linear_speed, 0.0, c.reward_forward),
            _ => {
                return Err(EnvError::BadAction { action: format!("{action}"), space: "Discrete(3)".into() });
            }
        };
        let from = self.pose;
        let to = robots::drive::integrate(from, v, w, c.control_period);
        // unwrapped target yaw so that the sweep turns the short way the robot actually turns
        let to2 = at_f32(Pose2::new(to.x, to.y, from.yaw + w * c.control_period));
        let hit = self.world.sweep_body(&self.body, from, to2, 0.0);
        let (pose, reward, terminated) = match hit {
            Some((s, _)) => (world::interpolate(&from, &to2, s), c.reward_collision, true),
            None => (at_f32(to), reward, false),
        };
        self.pose = pose;
        // keep yaw wrapped
        self.pose.yaw = robots::drive::wrap_angle(self.pose.yaw) as f32 as f64;
        self.steps += 1;
        let truncated = !terminated && self.steps >= self.config.max_steps;
        self.record(Some(action), reward, terminated);
        if terminated || truncated {
            self.live = false;
        }
        let obs = self.observe().map_err(|e| EnvError::Other(e.to_string()))?;
        self.last_obs = obs.clone();
        Ok(Step { obs, reward, terminated, truncated })
    }
}
