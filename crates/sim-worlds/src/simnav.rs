//! `SimnavEnv`: the collision-avoidance task of the simnav experiment (`docs/studies/simnav.md`): a
//! cylinder robot that sees depth images drives without a goal in the **Corridor** (a fixed scene,
//! `assets/scenes/simnav_corridor.toml`) or in a **Generic map** assembled from square blocks by
//! [`generate_map`].
//!
//! - Actions (`Discrete(2 · turns)`): action `a` turns the heading by `turn_deg[a / 2]` and then,
//!   when `a` is even, drives `step_m` straight ahead ("forward 20 units"); odd actions turn only
//!   ("stay"). The turn set belongs to the policy, not to the map (the Corridor policy keeps its
//!   five turns in the Generic map).
//! - Reward: `R = k · v · cos(4θ)` with `v` the distance driven in the step (`step_m` or 0) and `θ`
//!   the heading change of the step (radians); `k = 10 / (max_steps · step_m)` unless set, so the
//!   ideal episode — `max_steps` straight forward steps — scores exactly 10. A contact during the
//!   motion gives `reward_collision` (−10) and terminates the episode (the robot stops at the
//!   contact pose); `max_steps` (500) truncates it.
//! - Start: Corridor — a uniformly random pose in the scene's `robot`/`robot_*` spawn regions (by area)
//!   with at least `start_clearance`; Generic map — the fixed spawn of the map's begin block. With
//!   `map_per_episode` every episode gets a new map drawn from the environment's stream.
//! - Observation: `Vec<f32>` of `image × image` values, one [`DepthCamera`] frame (optical-axis depth
//!   Z, a pinhole of `hfov_deg` at `camera_height` on the robot's front) divided by `max_depth_m` and
//!   clamped to [0, 1] (nothing hit reads 1), rows top first. Stack frames with
//!   [`rl_core::wrappers::FrameStack`].
//! - After a collision, [`SimnavEnv::last_contact`] says what was struck (a wall or an obstacle);
//!   the pose and, in a Generic map, [`SimnavEnv::block`] (the block along the track) say where.
//! - Same seed (`reset(Some(seed))`), same episode and same map, bit for bit.

use crate::camera::{link_from_optical, pinhole};
use crate::error::SimError;
use crate::record::{Route, StepRecord};
use crate::render::{DepthImage, Renderer};
use crate::scene::{Light, Material, Object, Pattern, Rect, Scene, Shape, SpawnRegion};
use crate::sensors::{DepthCamera, Sensor, Surroundings};
use crate::world::{self, Body, World};
use glam::{Quat, Vec2, Vec3};
use parry3d::math::Pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_core::checkpoint::EpisodeLog;
use rl_core::{Env, EnvError, Space, Step};
use robots::Pose2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use stereo_vision::Distortion;

/// Which world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapKind {
    /// The fixed corridor loop (a scene file).
    Corridor,
    /// A track of blocks from [`generate_map`].
    Generic,
}

impl MapKind {
    pub fn key(self) -> &'static str {
        match self {
            MapKind::Corridor => "corridor",
            MapKind::Generic => "generic",
        }
    }
}

/// The Generic map generator's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenericMapConfig {
    /// Blocks in the track, the begin and end blocks included (>= 2).
    pub blocks: usize,
    /// Side of a square block (m); the track is this wide between walls.
    pub block_m: f32,
    pub wall_height_m: f32,
    pub wall_thickness_m: f32,
    /// Whether each block holds its cylinder obstacle (an ablation when false: the maps are drawn
    /// from the same stream, so a seed gives the same track either way, without the cylinders).
    /// Left out of serialised configs when true.
    #[serde(default = "yes", skip_serializing_if = "is_yes")]
    pub obstacles: bool,
    /// Radius range of the one cylinder obstacle per block (m).
    pub obstacle_radius_m: [f32; 2],
    /// Least gap between an obstacle and a wall (m); above the robot's diameter, every block stays
    /// passable around its obstacle.
    pub obstacle_wall_gap_m: f32,
    /// Least gap between the begin block's obstacle and the spawn point (m).
    pub spawn_gap_m: f32,
}

impl Default for GenericMapConfig {
    fn default() -> Self {
        GenericMapConfig {
            blocks: 16,
            block_m: 4.0,
            wall_height_m: 1.0,
            wall_thickness_m: 0.1,
            obstacles: true,
            obstacle_radius_m: [0.15, 0.5],
            obstacle_wall_gap_m: 0.5,
            spawn_gap_m: 1.0,
        }
    }
}

fn yes() -> bool {
    true
}

fn is_yes(b: &bool) -> bool {
    *b
}

impl GenericMapConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(2..=400).contains(&self.blocks) {
            return Err(SimError::config("generic.blocks", self.blocks, "2..=400"));
        }
        let pos = |field: &str, v: f32| -> Result<(), SimError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::config(field, v, "a positive number"))
            }
        };
        pos("generic.block_m", self.block_m)?;
        pos("generic.wall_height_m", self.wall_height_m)?;
        pos("generic.wall_thickness_m", self.wall_thickness_m)?;
        pos("generic.obstacle_radius_m[0]", self.obstacle_radius_m[0])?;
        if !(self.obstacle_radius_m[1].is_finite() && self.obstacle_radius_m[1] >= self.obstacle_radius_m[0])
        {
            return Err(SimError::config(
                "generic.obstacle_radius_m",
                format!("{:?}", self.obstacle_radius_m),
                "[low, high] with 0 < low <= high",
            ));
        }
        if !(self.obstacle_wall_gap_m.is_finite() && self.obstacle_wall_gap_m >= 0.0) {
            return Err(SimError::config("generic.obstacle_wall_gap_m", self.obstacle_wall_gap_m, ">= 0"));
        }
        if !(self.spawn_gap_m.is_finite() && self.spawn_gap_m >= 0.0) {
            return Err(SimError::config("generic.spawn_gap_m", self.spawn_gap_m, ">= 0"));
        }
        let room = self.block_m
            - self.wall_thickness_m
            - 2.0 * (self.obstacle_wall_gap_m + self.obstacle_radius_m[1]);
        if room < 0.0 {
            return Err(SimError::config(
                "generic.block_m",
                self.block_m,
                "room for the largest obstacle and its wall gaps inside a block",
            ));
        }
        // the begin block's obstacle is drawn by rejection (up to 1 000 centres): for every radius
        // at least a twentieth of the centres must clear the spawn gap, so that no map fails to
        // draw (at most 0.95^1000 ≈ 5e-23 a map)
        for i in 0..=8 {
            let [r0, r1] = self.obstacle_radius_m;
            let r = r0 + (r1 - r0) * i as f32 / 8.0;
            let (lo, hi) = self.centre_range(r);
            let n = 64;
            let at = |g: usize| lo + (hi - lo) * (g as f32 + 0.5) / n as f32;
            let clear = (0..n * n).filter(|&g| self.clears_spawn(Vec2::new(at(g / n), at(g % n)), r)).count();
            if clear * 20 < n * n {
                return Err(SimError::config(
                    "generic.spawn_gap_m",
                    self.spawn_gap_m,
                    &format!(
                        "a gap that leaves the begin block's obstacle of radius {r:.2} m room past the spawn \
                         (a twentieth of its places or more; {:.1} % here)",
                        100.0 * clear as f64 / (n * n) as f64
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The spawn point of every map: on the begin block's centre line, a quarter block from its
    /// back wall (the begin block is the grid cell at the origin, entered along +x).
    fn spawn_point(&self) -> Vec2 {
        Vec2::new(0.25 * self.block_m, 0.5 * self.block_m)
    }

    /// The range of each coordinate of an obstacle's centre of radius `r`, from its block's corner:
    /// its surface at least `obstacle_wall_gap_m` from the walls.
    fn centre_range(&self, r: f32) -> (f32, f32) {
        let lo = 0.5 * self.wall_thickness_m + self.obstacle_wall_gap_m + r;
        (lo, self.block_m - lo)
    }

    /// Whether a begin-block obstacle of radius `r` centred at `p` keeps `spawn_gap_m` from the spawn.
    fn clears_spawn(&self, p: Vec2, r: f32) -> bool {
        p.distance(self.spawn_point()) >= r + self.spawn_gap_m
    }
}

/// The four block kinds (the begin/end kind is split into its two uses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockKind {
    /// First block: closed but for its exit.
    Begin,
    Straight,
    Left,
    Right,
    /// Last block: closed but for its entry (a dead end).
    End,
}

/// One block of a generated map: its grid cell, kind, the headings it is entered and left by
/// (0 = +x, 1 = +y, 2 = −x, 3 = −y) and its obstacle (centre, radius; m; `None` when the map
/// has no obstacles).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Block {
    pub cell: [i32; 2],
    pub kind: BlockKind,
    pub heading_in: u8,
    pub heading_out: u8,
    pub obstacle: Option<([f32; 2], f32)>,
}

/// A generated map: the blocks in track order, the scene built from them and the fixed spawn.
#[derive(Debug, Clone, PartialEq)]
pub struct GenericMap {
    pub seed: u64,
    pub blocks: Vec<Block>,
    pub scene: Scene,
    pub spawn: Pose2,
    pub block_m: f32,
}

impl GenericMap {
    /// The track index of the block whose floor holds `(x, y)` (blocks share edges; the first in
    /// track order wins), `None` outside the track.
    pub fn block_at(&self, x: f32, y: f32) -> Option<usize> {
        (0..self.blocks.len()).find(|&i| self.block_rect(i).contains(Vec2::new(x, y)))
    }

    /// The floor rectangle of block `i`.
    pub fn block_rect(&self, i: usize) -> Rect {
        let c = self.blocks[i].cell;
        let b = self.block_m;
        Rect {
            min: Vec2::new(c[0] as f32 * b, c[1] as f32 * b),
            max: Vec2::new((c[0] + 1) as f32 * b, (c[1] + 1) as f32 * b),
        }
    }
}

fn dir(h: u8) -> [i32; 2] {
    match h % 4 {
        0 => [1, 0],
        1 => [0, 1],
        2 => [-1, 0],
        _ => [0, -1],
    }
}

fn add(c: [i32; 2], h: u8) -> [i32; 2] {
    let d = dir(h);
    [c[0] + d[0], c[1] + d[1]]
}

/// The block walk: cells and headings of a self-avoiding track of `n` blocks from the rng, or
/// `None` when the walk ran into itself (the caller retries with the same stream).
/// One block of a walk: its kind, cell, and the headings it is entered and left by.
type TrackBlock = (BlockKind, [i32; 2], u8, u8);

fn walk(n: usize, rng: &mut ChaCha8Rng) -> Option<Vec<TrackBlock>> {
    let mut out = vec![(BlockKind::Begin, [0, 0], 0u8, 0u8)];
    let mut used: BTreeSet<[i32; 2]> = BTreeSet::from([[0, 0]]);
    let mut h = 0u8;
    for k in 1..n {
        let cell = add(out[k - 1].1, h);
        if k == n - 1 {
            out.push((BlockKind::End, cell, h, h));
            break;
        }
        // straight, left, right in a random order; the first whose next cell is free
        let mut opts =
            [(BlockKind::Straight, h), (BlockKind::Left, (h + 1) % 4), (BlockKind::Right, (h + 3) % 4)];
        for i in (1..3).rev() {
            let j = rng.random_range(0..=i);
            opts.swap(i, j);
        }
        let mut chosen = None;
        used.insert(cell);
        for (kind, out_h) in opts {
            let next = add(cell, out_h);
            if !used.contains(&next) {
                chosen = Some((kind, out_h));
                break;
            }
        }
        let (kind, out_h) = chosen?;
        out.push((kind, cell, h, out_h));
        h = out_h;
    }
    Some(out)
}

fn material(name: &str, pattern: Pattern, color: [f32; 3], color2: [f32; 3]) -> Material {
    Material { name: name.into(), color: Vec3::from(color), color2: Vec3::from(color2), pattern }
}

/// Assemble a Generic map from `seed`: a self-avoiding track of `cfg.blocks` blocks on a square grid
/// (begin block, then straight / left / right blocks in random order, an end block), walls on every
/// closed side, and one cylinder obstacle of random radius at a random place in each block, at least
/// `obstacle_wall_gap_m` from the walls and `spawn_gap_m` from the spawn (none if `!cfg.obstacles`). The spawn is fixed: a
/// quarter block from the begin block's back wall, facing its exit. Same seed, same map.
pub fn generate_map(cfg: &GenericMapConfig, seed: u64) -> Result<GenericMap, SimError> {
    cfg.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut track = None;
    for _ in 0..10_000 {
        if let Some(t) = walk(cfg.blocks, &mut rng) {
            track = Some(t);
            break;
        }
    }
    let track = track.ok_or_else(|| {
        SimError::config("generic.blocks", cfg.blocks, "a length a self-avoiding track reaches")
    })?;
    let b = cfg.block_m;
    let t = cfg.wall_thickness_m;
    let sp = cfg.spawn_point();
    let spawn = Pose2::new(sp.x as f64, sp.y as f64, 0.0);
    let mut blocks = Vec::with_capacity(track.len());
    for (kind, cell, h_in, h_out) in track {
        let r = rng.random_range(cfg.obstacle_radius_m[0]..=cfg.obstacle_radius_m[1]);
        let (lo, hi) = cfg.centre_range(r);
        let origin = Vec2::new(cell[0] as f32 * b, cell[1] as f32 * b);
        let mut c = None;
        for _ in 0..1000 {
            let p = origin + Vec2::new(rng.random_range(lo..=hi), rng.random_range(lo..=hi));
            let far = kind != BlockKind::Begin || cfg.clears_spawn(p, r);
            if far {
                c = Some(p);
                break;
            }
        }
        let c = c.ok_or_else(|| {
            SimError::config(
                "generic.spawn_gap_m",
                cfg.spawn_gap_m,
                "a gap that leaves room for the begin block's obstacle",
            )
        })?;
        // drawn either way, so that a map without obstacles has the track of the same seed with them
        let obstacle = cfg.obstacles.then_some(([c.x, c.y], r));
        blocks.push(Block { cell, kind, heading_in: h_in, heading_out: h_out, obstacle });
    }
    // closed sides → wall edges, deduplicated (two neighbouring blocks share one wall)
    let mut edges: BTreeSet<(i32, i32)> = BTreeSet::new();
    for blk in &blocks {
        let open: Vec<u8> = match blk.kind {
            BlockKind::Begin => vec![blk.heading_out],
            BlockKind::End => vec![(blk.heading_in + 2) % 4],
            _ => vec![(blk.heading_in + 2) % 4, blk.heading_out],
        };
        for side in 0..4u8 {
            if open.contains(&side) {
                continue;
            }
            let (i, j) = (blk.cell[0], blk.cell[1]);
            edges.insert(match side {
                0 => (2 * i + 2, 2 * j + 1),
                1 => (2 * i + 1, 2 * j + 2),
                2 => (2 * i, 2 * j + 1),
                _ => (2 * i + 1, 2 * j),
            });
        }
    }
    let (wall, floor, obstacle) = (0usize, 1usize, 2usize);
    let materials = vec![
        material(
            "wall",
            Pattern::Brick { brick_size: [0.25, 0.1], mortar: 0.01, seed: 402 },
            [0.7, 0.62, 0.55],
            [0.9, 0.88, 0.84],
        ),
        material("floor", Pattern::Noise { scale: 0.05, seed: 401 }, [0.55, 0.55, 0.52], [0.35, 0.35, 0.38]),
        material("obstacle", Pattern::Checker { scale: 0.1 }, [0.95, 0.85, 0.2], [0.15, 0.15, 0.15]),
    ];
    let h = cfg.wall_height_m;
    let mut objects = Vec::new();
    for (k, &(ex, ey)) in edges.iter().enumerate() {
        let (x, y) = (ex as f32 * 0.5 * b, ey as f32 * 0.5 * b);
        let vertical = ex % 2 == 0; // an edge at constant x
        let half = if vertical {
            Vec3::new(0.5 * t, 0.5 * (b + t), 0.5 * h)
        } else {
            Vec3::new(0.5 * (b + t), 0.5 * t, 0.5 * h)
        };
        objects.push(Object {
            name: format!("wall_{k}"),
            shape: Shape::Cuboid { half_extents: half },
            position: Vec3::new(x, y, 0.5 * h),
            rotation: Quat::IDENTITY,
            material: wall,
            tag: Some("wall".into()),
        });
    }
    for (k, blk) in blocks.iter().enumerate() {
        let Some(([x, y], r)) = blk.obstacle else { continue };
        objects.push(Object {
            name: format!("obstacle_{k}"),
            shape: Shape::Cylinder { radius: r, half_height: 0.5 * h },
            position: Vec3::new(x, y, 0.5 * h),
            rotation: Quat::IDENTITY,
            material: obstacle,
            tag: Some("obstacle".into()),
        });
    }
    let (mut min, mut max) = (Vec2::splat(f32::MAX), Vec2::splat(f32::MIN));
    for blk in &blocks {
        let o = Vec2::new(blk.cell[0] as f32 * b, blk.cell[1] as f32 * b);
        min = min.min(o);
        max = max.max(o + Vec2::splat(b));
    }
    let spawn_rect = Rect {
        min: Vec2::new(spawn.x as f32, spawn.y as f32),
        max: Vec2::new(spawn.x as f32, spawn.y as f32),
    };
    let scene = Scene {
        name: "simnav_generic".into(),
        source: format!("<generic map, seed {seed}>"),
        ambient: 0.35,
        bounds: Rect { min: min - Vec2::splat(t), max: max + Vec2::splat(t) },
        floor: Some((0.0, floor)),
        materials,
        objects,
        lights: vec![Light::Directional { direction: Vec3::new(0.3, 0.2, -1.0).normalize(), intensity: 0.6 }],
        spawns: vec![SpawnRegion { name: "robot".into(), rect: spawn_rect, yaw: [0.0, 0.0] }],
        cameras: Vec::new(),
        grid: None,
    };
    scene.validate()?;
    Ok(GenericMap { seed, blocks, scene, spawn, block_m: b })
}

/// Every parameter of the environment (neutral defaults: the Corridor with the five-turn set).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimnavConfig {
    pub map: MapKind,
    /// Corridor scene: a name in `assets/scenes/` or a path to a `.toml` file.
    pub corridor_scene: String,
    pub generic: GenericMapConfig,
    /// Generic map: a new map (from the environment's stream) at every reset; else one map from
    /// the construction seed.
    pub map_per_episode: bool,
    /// Heading changes of the actions (degrees, counter-clockwise positive).
    pub turn_deg: Vec<f64>,
    /// Distance of a forward step (m).
    pub step_m: f64,
    pub robot_radius_m: f32,
    pub robot_height_m: f32,
    pub camera_height_m: f32,
    /// Depth image side (square, pixels).
    pub image: u32,
    pub hfov_deg: f64,
    /// Depth that maps to 1 in the observation (m).
    pub max_depth_m: f32,
    pub reward_collision: f64,
    /// Episode length (truncation).
    pub max_steps: usize,
    /// `k` of the reward; `None`: `10 / (max_steps · step_m)`.
    pub reward_k: Option<f64>,
    /// Corridor start poses keep at least this clearance (m).
    pub start_clearance_m: f32,
    /// Split rendering rows over rayon threads (off when environments run in parallel).
    pub parallel_render: bool,
    /// Record the episode's route.
    pub record: bool,
}

impl Default for SimnavConfig {
    fn default() -> Self {
        SimnavConfig {
            map: MapKind::Corridor,
            corridor_scene: "simnav_corridor".into(),
            generic: GenericMapConfig::default(),
            map_per_episode: true,
            turn_deg: vec![0.0, 10.0, -10.0, 20.0, -20.0],
            step_m: 0.2,
            robot_radius_m: 0.2,
            robot_height_m: 0.5,
            camera_height_m: 0.4,
            image: 84,
            hfov_deg: 90.0,
            max_depth_m: 10.0,
            reward_collision: -10.0,
            max_steps: 500,
            reward_k: None,
            start_clearance_m: 0.2,
            parallel_render: false,
            record: false,
        }
    }
}

impl SimnavConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        self.generic.validate()?;
        if self.turn_deg.is_empty() || self.turn_deg.len() > 64 {
            return Err(SimError::config("turn_deg", format!("{:?}", self.turn_deg), "1 to 64 angles"));
        }
        if let Some(a) = self.turn_deg.iter().find(|a| !(a.is_finite() && a.abs() <= 180.0)) {
            return Err(SimError::config("turn_deg", a, "angles in [-180, 180] degrees"));
        }
        let pos = |field: &str, v: f64| -> Result<(), SimError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::config(field, v, "a positive number"))
            }
        };
        pos("step_m", self.step_m)?;
        pos("robot_radius_m", self.robot_radius_m as f64)?;
        pos("robot_height_m", self.robot_height_m as f64)?;
        pos("max_depth_m", self.max_depth_m as f64)?;
        if !(self.camera_height_m > 0.0 && self.camera_height_m <= self.robot_height_m) {
            return Err(SimError::config("camera_height_m", self.camera_height_m, "in (0, robot_height_m]"));
        }
        if !(8..=1024).contains(&self.image) {
            return Err(SimError::config("image", self.image, "8..=1024 pixels"));
        }
        if !(self.hfov_deg > 10.0 && self.hfov_deg < 170.0) {
            return Err(SimError::config("hfov_deg", self.hfov_deg, "in (10, 170)"));
        }
        if !self.reward_collision.is_finite() {
            return Err(SimError::config("reward_collision", self.reward_collision, "a finite number"));
        }
        if self.max_steps == 0 || self.max_steps > 100_000_000 {
            return Err(SimError::config("max_steps", self.max_steps, "1..=1e8"));
        }
        if let Some(k) = self.reward_k {
            pos("reward_k", k)?;
        }
        if !(self.start_clearance_m.is_finite() && self.start_clearance_m >= 0.0) {
            return Err(SimError::config("start_clearance_m", self.start_clearance_m, ">= 0"));
        }
        Ok(())
    }

    /// The reward constant `k`.
    pub fn k(&self) -> f64 {
        self.reward_k.unwrap_or(10.0 / (self.max_steps as f64 * self.step_m))
    }

    /// Actions: two per turn (forward, stay).
    pub fn n_actions(&self) -> usize {
        2 * self.turn_deg.len()
    }

    /// Reward of a collision-free step of action `a`: `k · v · cos(4θ)`.
    pub fn step_reward(&self, a: usize) -> f64 {
        let theta = self.turn_deg[a / 2].to_radians();
        let v = if a.is_multiple_of(2) { self.step_m } else { 0.0 };
        self.k() * v * (4.0 * theta).cos()
    }
}

/// What a collision struck: a scene object tagged `obstacle` (the Generic maps' cylinders), or
/// anything else (the walls; the Corridor has nothing else).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Struck {
    Wall,
    Obstacle,
}

impl Struck {
    pub fn key(self) -> &'static str {
        match self {
            Struck::Wall => "wall",
            Struck::Obstacle => "obstacle",
        }
    }
}

/// The collision that ended an episode (where: the robot's [`SimnavEnv::pose`] and
/// [`SimnavEnv::block`], which stay at the contact until the next reset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    pub struck: Struck,
    /// The scene object's name (`wall_3`, `obstacle_0`, …).
    pub object: String,
}

/// The environment.
pub struct SimnavEnv {
    pub config: SimnavConfig,
    world: World,
    renderer: Renderer,
    body: Body,
    camera: DepthCamera,
    corridor: Option<Scene>,
    map: Option<GenericMap>,
    rng: ChaCha8Rng,
    pose: Pose2,
    steps: usize,
    live: bool,
    route: Route,
    /// The current episode's collision, once it has happened.
    contact: Option<Contact>,
    /// The episode's stream and actions, for snapshots.
    log: EpisodeLog,
}

impl std::fmt::Debug for SimnavEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimnavEnv").field("map", &self.config.map).field("pose", &self.pose).finish()
    }
}

/// A start region of the robot: named `robot` or `robot_*`.
fn is_robot_spawn(s: &SpawnRegion) -> bool {
    s.name == "robot" || s.name.starts_with("robot_")
}

/// `p` at f32 precision (the geometry's).
fn at_f32(p: Pose2) -> Pose2 {
    Pose2::new(p.x as f32 as f64, p.y as f32 as f64, p.yaw as f32 as f64)
}

impl SimnavEnv {
    /// Build the environment; `seed` seeds its stream until the first `reset(Some(..))` (and the
    /// one map when `map_per_episode` is off).
    pub fn new(config: SimnavConfig, seed: u64) -> Result<Self, SimError> {
        config.validate()?;
        let body = Body::cylinder(config.robot_radius_m, 0.0, config.robot_height_m);
        let cam = pinhole(
            config.image as usize,
            config.image as usize,
            config.hfov_deg,
            Distortion::from_array([0.0; 5]),
        )?;
        let mount = Pose::from_parts(
            Vec3::new(config.robot_radius_m, 0.0, config.camera_height_m),
            link_from_optical(),
        );
        let camera = DepthCamera::new(cam, mount, config.parallel_render);
        let (scene, corridor, map) = match config.map {
            MapKind::Corridor => {
                let s = if config.corridor_scene.ends_with(".toml") {
                    Scene::load(&config.corridor_scene)?
                } else {
                    Scene::builtin(&config.corridor_scene)?
                };
                if !s.spawns.iter().any(is_robot_spawn) {
                    return Err(SimError::config(
                        "scene spawn regions",
                        &s.source,
                        "[[spawn]] regions named `robot` or `robot_*`",
                    ));
                }
                (s.clone(), Some(s), None)
            }
            MapKind::Generic => {
                let m = generate_map(&config.generic, seed)?;
                (m.scene.clone(), None, Some(m))
            }
        };
        let mut env = SimnavEnv {
            world: World::new(scene.clone()),
            renderer: Renderer::new(&scene),
            route: Route::new(&scene.name),
            config,
            body,
            camera,
            corridor,
            map,
            rng: ChaCha8Rng::seed_from_u64(seed),
            pose: Pose2::default(),
            steps: 0,
            live: false,
            contact: None,
            log: EpisodeLog::default(),
        };
        // a start pose must exist
        let mut probe = ChaCha8Rng::seed_from_u64(seed ^ 0xabcd);
        env.sample_start(&mut probe)?;
        if let Some(m) = &env.map
            && env.world.body_collides(&env.body, m.spawn, 0.0)
        {
            return Err(SimError::config("generic", m.seed, "a map whose spawn is free"));
        }
        env.live = false;
        Ok(env)
    }

    fn sample_start(&self, rng: &mut ChaCha8Rng) -> Result<Pose2, SimError> {
        if let Some(m) = &self.map {
            return Ok(m.spawn);
        }
        let regions: Vec<&SpawnRegion> =
            self.world.scene.spawns.iter().filter(|s| is_robot_spawn(s)).collect();
        let areas: Vec<f32> = regions.iter().map(|r| (r.rect.size().x * r.rect.size().y).max(1e-6)).collect();
        let total: f32 = areas.iter().sum();
        for _ in 0..20_000 {
            let mut u = rng.random_range(0.0..total);
            let mut k = 0;
            while k + 1 < areas.len() && u >= areas[k] {
                u -= areas[k];
                k += 1;
            }
            let region = regions[k];
            let x = rng.random_range(region.rect.min.x..=region.rect.max.x);
            let y = rng.random_range(region.rect.min.y..=region.rect.max.y);
            let yaw = if region.yaw[0] < region.yaw[1] {
                rng.random_range(region.yaw[0]..region.yaw[1])
            } else {
                region.yaw[0]
            };
            let p = at_f32(Pose2::new(x as f64, y as f64, robots::drive::wrap_angle(yaw as f64)));
            if self.world.body_clearance(&self.body, p, 0.0, 1.0) >= self.config.start_clearance_m {
                return Ok(p);
            }
        }
        Err(SimError::config(
            "start_clearance_m",
            self.config.start_clearance_m,
            "a clearance that some pose in the `robot` spawn regions has",
        ))
    }

    fn set_map(&mut self, m: GenericMap) {
        self.world = World::new(m.scene.clone());
        self.renderer = Renderer::new(&m.scene);
        self.map = Some(m);
    }

    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn body(&self) -> &Body {
        &self.body
    }
    pub fn depth_camera(&self) -> &DepthCamera {
        &self.camera
    }
    /// The current Generic map (`None` in the Corridor).
    pub fn map(&self) -> Option<&GenericMap> {
        self.map.as_ref()
    }
    /// The Corridor scene (`None` in the Generic map).
    pub fn corridor(&self) -> Option<&Scene> {
        self.corridor.as_ref()
    }
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
    /// Place the robot (figures and tests), at f32 precision.
    pub fn set_pose(&mut self, p: Pose2) {
        self.pose = at_f32(p);
    }
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// The collision that ended the current (or last) episode; `None` while it runs and when it
    /// was truncated.
    pub fn last_contact(&self) -> Option<&Contact> {
        self.contact.as_ref()
    }

    /// In a Generic map, the track index of the block the robot stands in.
    pub fn block(&self) -> Option<usize> {
        self.map.as_ref().and_then(|m| m.block_at(self.pose.x as f32, self.pose.y as f32))
    }

    /// The current (or last) episode's route (when `record`).
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// The depth frame (m, +∞ where nothing is hit) at the current pose.
    pub fn depth(&self) -> DepthImage {
        let at = Surroundings { world: &self.world, renderer: &self.renderer, noise_seed: 0 };
        let base = world::base_pose(&self.pose, 0.0);
        // DepthCamera::sense cannot fail
        self.camera.sense(&at, &base).unwrap_or_else(|_| crate::render::depth_image(1, 1))
    }

    /// The observation of a depth frame: Z / max_depth_m clamped to [0, 1], nothing hit → 1.
    pub fn normalise(&self, d: &DepthImage) -> Vec<f32> {
        let inv = 1.0 / self.config.max_depth_m;
        d.data().iter().map(|&z| if z.is_finite() { (z * inv).clamp(0.0, 1.0) } else { 1.0 }).collect()
    }

    fn observe(&self) -> Vec<f32> {
        self.normalise(&self.depth())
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

impl Env for SimnavEnv {
    type Obs = Vec<f32>;
    type Action = usize;

    fn observation_space(&self) -> Space {
        let n = self.config.image as usize;
        Space::uniform_box(&[1, n, n], 0.0, 1.0)
    }

    fn action_space(&self) -> Space {
        Space::Discrete(self.config.n_actions())
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.log.begin(&self.rng);
        if self.config.map == MapKind::Generic && self.config.map_per_episode {
            let map_seed = self.rng.random::<u64>();
            let m = generate_map(&self.config.generic, map_seed)
                .map_err(|e| EnvError::Other(format!("generic map: {e}")))?;
            self.set_map(m);
        }
        let mut rng = self.rng.clone();
        self.pose = self.sample_start(&mut rng).map_err(|e| EnvError::Other(format!("simnav reset: {e}")))?;
        self.rng = rng;
        self.steps = 0;
        self.live = true;
        self.contact = None;
        self.route = Route::new(&self.world.scene.name);
        self.record(None, 0.0, false);
        Ok(self.observe())
    }

    fn step(&mut self, action: usize) -> Result<Step<Vec<f32>>, EnvError> {
        if !self.live {
            return Err(EnvError::NeedsReset);
        }
        let n = self.config.n_actions();
        if action >= n {
            return Err(EnvError::BadAction { action: format!("{action}"), space: format!("Discrete({n})") });
        }
        let turn = self.config.turn_deg[action / 2].to_radians();
        let forward = action.is_multiple_of(2);
        let from = self.pose;
        let yaw = from.yaw + turn;
        let d = if forward { self.config.step_m } else { 0.0 };
        let to = at_f32(Pose2::new(from.x + d * yaw.cos(), from.y + d * yaw.sin(), yaw));
        // the cylinder is symmetric about its axis: the turn cannot collide, the drive is swept
        let turned = at_f32(Pose2::new(from.x, from.y, yaw));
        let hit = self.world.sweep_body(&self.body, turned, to, 0.0);
        let (pose, reward, terminated) = match hit {
            Some((s, _)) => (world::interpolate(&turned, &to, s), self.config.reward_collision, true),
            None => (to, self.config.step_reward(action), false),
        };
        self.pose = at_f32(Pose2::new(pose.x, pose.y, robots::drive::wrap_angle(pose.yaw)));
        if let Some((_, which)) = hit {
            let object = self.world.scene.objects.get(which);
            let struck = match object.and_then(|o| o.tag.as_deref()) {
                Some("obstacle") => Struck::Obstacle,
                _ => Struck::Wall,
            };
            let object = object.map(|o| o.name.clone()).unwrap_or_default();
            self.contact = Some(Contact { struck, object });
        }
        self.steps += 1;
        let truncated = !terminated && self.steps >= self.config.max_steps;
        self.record(Some(action), reward, terminated);
        if terminated || truncated {
            self.live = false;
        }
        self.log.push(action);
        Ok(Step { obs: self.observe(), reward, terminated, truncated })
    }

    /// The stream at the episode's reset and its actions: a reset draws the map (Generic, one per
    /// episode) and the start from the stream, and a step is a function of the pose and the
    /// action, so replaying them restores the episode bit for bit.
    fn snapshot(&self) -> Option<Vec<u8>> {
        Some(self.log.to_bytes(&self.rng))
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let r = EpisodeLog::decode(bytes)
            .ok_or_else(|| EnvError::Other("simnav snapshot is malformed (not an episode log)".into()))?;
        r.replay_into(
            self,
            "simnav",
            |e| &mut e.rng,
            |e| {
                e.log = EpisodeLog::default();
                e.live = false;
                e.steps = 0;
                e.contact = None;
            },
        )
    }
}
