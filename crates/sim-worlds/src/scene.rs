//! Scene files: TOML (serde) description of static primitives, materials, lights, spawn regions,
//! cameras and grids, loaded and validated with errors that name the file and the field.
//!
//! Conventions: metres, world Z up, angles in the file in degrees. Rotations are URDF-style
//! roll/pitch/yaw (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`). Cylinders and capsules stand along their local Z
//! axis; `height` is the full height (for a capsule: tip to tip, so `height >= 2·radius`). Box `size`
//! is the full extent along local x, y, z; `position` is always the centre of the primitive.
//!
//! ```toml
//! name = "example"
//! ambient = 0.35
//! [bounds]
//! min = [0.0, 0.0]
//! max = [3.0, 3.0]
//! [floor]
//! z = 0.0
//! material = "floor"
//! [[materials]]
//! name = "floor"
//! kind = "checker"          # flat | checker | noise | wood | brick | chessboard
//! color = [0.8, 0.8, 0.8]
//! color2 = [0.3, 0.3, 0.3]
//! scale = 0.25
//! [[objects]]
//! name = "crate"
//! shape = "box"             # box | cylinder | sphere | capsule
//! size = [0.5, 0.5, 0.5]
//! position = [1.0, 1.0, 0.25]
//! rotation_deg = [0.0, 0.0, 30.0]
//! material = "floor"
//! [[lights]]
//! kind = "directional"      # directional | point
//! direction = [0.3, 0.2, -1.0]
//! intensity = 0.7
//! [[spawn]]
//! name = "robot"
//! min = [0.3, 0.3]
//! max = [2.7, 2.7]
//! ```

use glam::{EulerRot, Quat, Vec2, Vec3};
use serde::Deserialize;
use std::path::Path;
use stereo_vision::Distortion;

/// A scene file could not be read or is not valid. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: cannot read the scene file: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not a valid scene (TOML/serde): {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Invalid { file: String, field: String, message: String },
    #[error(
        "`{name}` is not a built-in scene (built-in: {known}); a scene file is named by a path ending in `.toml`"
    )]
    UnknownBuiltin { name: String, known: String },
}

/// The scene files of `assets/scenes/`, compiled into the library as `(name, TOML text)`, so that a
/// built binary or an installed Python package needs no source checkout (a test checks that this
/// table and the folder hold the same files, byte for byte).
pub const BUILTIN_SCENES: &[(&str, &str)] = &[
    ("brabo_workspace", include_str!("../../../assets/scenes/brabo_workspace.toml")),
    ("miro_arena", include_str!("../../../assets/scenes/miro_arena.toml")),
    ("miro_room", include_str!("../../../assets/scenes/miro_room.toml")),
    ("robobo_avoid", include_str!("../../../assets/scenes/robobo_avoid.toml")),
    ("robobo_chase", include_str!("../../../assets/scenes/robobo_chase.toml")),
    ("robobo_forage", include_str!("../../../assets/scenes/robobo_forage.toml")),
    ("simnav_corridor", include_str!("../../../assets/scenes/simnav_corridor.toml")),
    ("uav_base", include_str!("../../../assets/scenes/uav_base.toml")),
    ("uav_test1", include_str!("../../../assets/scenes/uav_test1.toml")),
    ("uav_test2", include_str!("../../../assets/scenes/uav_test2.toml")),
    ("uav_train", include_str!("../../../assets/scenes/uav_train.toml")),
];

/// The text of built-in scene `name` and the file name it is known by in messages
/// (`assets/scenes/<name>.toml`).
pub fn builtin_scene_text(name: &str) -> Result<(&'static str, String), SceneError> {
    BUILTIN_SCENES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| (*text, format!("assets/scenes/{name}.toml")))
        .ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_string(),
            known: BUILTIN_SCENES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        })
}

// ---------------------------------------------------------------------------------------------
// Raw (file) form

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    name: Option<String>,
    ambient: Option<f32>,
    bounds: Option<RawRect>,
    floor: Option<RawFloor>,
    #[serde(default)]
    materials: Vec<RawMaterial>,
    #[serde(default)]
    objects: Vec<RawObject>,
    #[serde(default)]
    lights: Vec<RawLight>,
    #[serde(default)]
    spawn: Vec<RawSpawn>,
    #[serde(default)]
    cameras: Vec<RawCamera>,
    grid: Option<RawGrid>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRect {
    min: [f32; 2],
    max: [f32; 2],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFloor {
    z: Option<f32>,
    material: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMaterial {
    name: String,
    kind: String,
    color: [f32; 3],
    color2: Option<[f32; 3]>,
    scale: Option<f32>,
    seed: Option<u64>,
    brick_size: Option<[f32; 2]>,
    mortar: Option<f32>,
    corners: Option<[u32; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    name: String,
    shape: String,
    size: Option<[f32; 3]>,
    radius: Option<f32>,
    height: Option<f32>,
    position: [f32; 3],
    rotation_deg: Option<[f32; 3]>,
    material: String,
    tag: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLight {
    kind: String,
    direction: Option<[f32; 3]>,
    position: Option<[f32; 3]>,
    intensity: f32,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpawn {
    name: String,
    min: [f32; 2],
    max: [f32; 2],
    yaw_deg: Option<[f32; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    position: [f32; 3],
    look_at: [f32; 3],
    up: Option<[f32; 3]>,
    width: u32,
    height: u32,
    hfov_deg: f32,
    distortion: Option<[f64; 5]>,
    noise_sigma: Option<f32>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGrid {
    origin: [f32; 3],
    rows: u32,
    cols: u32,
    cell: f32,
    row_dir: Option<[f32; 2]>,
    col_dir: Option<[f32; 2]>,
}

// ---------------------------------------------------------------------------------------------
// Validated form

/// Pattern of a material.
#[derive(Debug, Clone, PartialEq)]
pub enum Pattern {
    /// One colour.
    Flat,
    /// Squares of `scale` metres alternating `color` / `color2`.
    Checker { scale: f32 },
    /// Smooth value noise (3 octaves, feature size `scale` m) blending `color` and `color2`.
    Noise { scale: f32, seed: u64 },
    /// Rings of spacing `scale` m with grain noise, light `color`, dark `color2`.
    Wood { scale: f32, seed: u64 },
    /// Running-bond bricks (`brick_size` = length, height in m) of `color` in `color2` mortar of
    /// width `mortar` m, each brick's shade varied by a seeded hash.
    Brick { brick_size: [f32; 2], mortar: f32, seed: u64 },
    /// A printed calibration chessboard of `corners` = [per row, per column] inner corners and
    /// `square`-metre squares (file: `scale`), dark `color2` squares on light `color` with a light
    /// margin, mapped onto the local x–y plane of the one object wearing it and centred on it
    /// (see [`crate::chessboard`]).
    Chessboard { square: f32, corners: [u32; 2] },
}

/// A named material: colours in linear [0, 1] RGB and a pattern.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    pub color: Vec3,
    pub color2: Vec3,
    pub pattern: Pattern,
}

/// A primitive's geometry in its local frame (cylinders and capsules along local Z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Cuboid {
        half_extents: Vec3,
    },
    Cylinder {
        radius: f32,
        half_height: f32,
    },
    Sphere {
        radius: f32,
    },
    /// Segment from (0,0,-half_height) to (0,0,half_height), swept by `radius`.
    Capsule {
        radius: f32,
        half_height: f32,
    },
}

impl Shape {
    /// Half extents of the local axis-aligned bounding box.
    pub fn local_half_extents(&self) -> Vec3 {
        match *self {
            Shape::Cuboid { half_extents } => half_extents,
            Shape::Cylinder { radius, half_height } => Vec3::new(radius, radius, half_height),
            Shape::Sphere { radius } => Vec3::splat(radius),
            Shape::Capsule { radius, half_height } => Vec3::new(radius, radius, half_height + radius),
        }
    }
}

/// A static primitive placed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: String,
    pub shape: Shape,
    pub position: Vec3,
    pub rotation: Quat,
    /// Index into `Scene::materials`.
    pub material: usize,
    /// Free-form role (e.g. `start`, `goal`, `obstacle` in the BRABO workspace).
    pub tag: Option<String>,
}

/// A light: Lambertian shading adds `intensity · max(0, n·l)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// Light travelling along `direction` (unit).
    Directional { direction: Vec3, intensity: f32 },
    /// Light from `position`, no fall-off.
    Point { position: Vec3, intensity: f32 },
}

/// An axis-aligned rectangle on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub min: Vec2,
    pub max: Vec2,
}

impl Rect {
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.y >= self.min.y && p.x <= self.max.x && p.y <= self.max.y
    }
    pub fn size(&self) -> Vec2 {
        self.max - self.min
    }
}

/// Where a robot may be placed: a floor rectangle and a yaw interval (radians).
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnRegion {
    pub name: String,
    pub rect: Rect,
    pub yaw: [f32; 2],
}

/// A fixed camera described in the scene (e.g. BRABO's overhead camera).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSpec {
    pub name: String,
    pub position: Vec3,
    pub look_at: Vec3,
    pub up: Vec3,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f32,
    /// Brown–Conrady lens distortion (file: `distortion = [k1, k2, p1, p2, k3]`, OpenCV order;
    /// none when absent).
    pub distortion: Distortion,
    pub noise_sigma: f32,
}

/// A planar grid of square cells on a table top (1-based rows and columns as in the BRABO paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Centre of cell (1, 1), on the surface.
    pub origin: Vec3,
    pub rows: u32,
    pub cols: u32,
    /// Cell side in metres.
    pub cell: f32,
    /// Unit direction of increasing row, in the floor plane.
    pub row_dir: Vec2,
    /// Unit direction of increasing column, in the floor plane.
    pub col_dir: Vec2,
}

impl Grid {
    /// Centre of cell (row, col), 1-based; `None` outside the grid.
    pub fn cell_center(&self, row: u32, col: u32) -> Option<Vec3> {
        if row == 0 || col == 0 || row > self.rows || col > self.cols {
            return None;
        }
        let d = self.row_dir * ((row - 1) as f32 * self.cell) + self.col_dir * ((col - 1) as f32 * self.cell);
        Some(self.origin + Vec3::new(d.x, d.y, 0.0))
    }
}

/// A validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    /// Where it was loaded from (for messages); `<string>` when parsed from text.
    pub source: String,
    pub ambient: f32,
    /// Floor-plan extent (from the file, else the objects' footprint).
    pub bounds: Rect,
    /// Height of the plane floor and its material, if any.
    pub floor: Option<(f32, usize)>,
    pub materials: Vec<Material>,
    pub objects: Vec<Object>,
    pub lights: Vec<Light>,
    pub spawns: Vec<SpawnRegion>,
    pub cameras: Vec<CameraSpec>,
    pub grid: Option<Grid>,
}

impl Scene {
    /// Load and validate a scene file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { file: file.clone(), source })?;
        Scene::from_toml_str(&text, &file)
    }

    /// Parse and validate scene text; `file` is used in messages.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scene, SceneError> {
        let raw: RawScene = toml::from_str(text)
            .map_err(|e| SceneError::Parse { file: file.to_string(), message: e.to_string() })?;
        validate(raw, file)
    }

    /// One of the scenes of `assets/scenes/` ([`BUILTIN_SCENES`]: `miro_room`, `miro_arena`,
    /// `brabo_workspace`, …), from the copy compiled into the library.
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let (text, file) = builtin_scene_text(name)?;
        Scene::from_toml_str(text, &file)
    }

    pub fn material_index(&self, name: &str) -> Option<usize> {
        self.materials.iter().position(|m| m.name == name)
    }

    pub fn spawn(&self, name: &str) -> Option<&SpawnRegion> {
        self.spawns.iter().find(|s| s.name == name)
    }

    pub fn camera(&self, name: &str) -> Option<&CameraSpec> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid { file: self.file.to_string(), field: field.into(), message: message.into() }
    }
    fn finite(&self, field: &str, v: &[f32]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(field, format!("{v:?} has a non-finite number")))
        }
    }
    fn positive(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("{v} must be a positive finite number")))
        }
    }
    fn color(&self, field: &str, c: [f32; 3]) -> Result<Vec3, SceneError> {
        if c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
            Ok(Vec3::from_array(c))
        } else {
            Err(self.err(field, format!("{c:?}: colour components must lie in [0, 1]")))
        }
    }
    fn rect(&self, field: &str, min: [f32; 2], max: [f32; 2]) -> Result<Rect, SceneError> {
        self.finite(field, &[min[0], min[1], max[0], max[1]])?;
        if min[0] < max[0] && min[1] < max[1] {
            Ok(Rect { min: Vec2::from_array(min), max: Vec2::from_array(max) })
        } else {
            Err(self.err(field, format!("min {min:?} must be below max {max:?} on both axes")))
        }
    }
    fn unit(&self, field: &str, v: [f32; 3]) -> Result<Vec3, SceneError> {
        self.finite(field, &v)?;
        let v = Vec3::from_array(v);
        if v.length() < 1e-6 {
            return Err(self.err(field, "direction must not be the zero vector"));
        }
        Ok(v.normalize())
    }
}

fn rpy_deg(r: [f32; 3]) -> Quat {
    let [roll, pitch, yaw] = r.map(f32::to_radians);
    Quat::from_euler(EulerRot::ZYX, yaw, pitch, roll)
}

fn validate(raw: RawScene, file: &str) -> Result<Scene, SceneError> {
    let cx = Ctx { file };
    let ambient = raw.ambient.unwrap_or(0.3);
    if !(ambient.is_finite() && (0.0..=1.0).contains(&ambient)) {
        return Err(cx.err("ambient", format!("{ambient} must lie in [0, 1]")));
    }

    let mut materials: Vec<Material> = Vec::with_capacity(raw.materials.len());
    for (i, m) in raw.materials.iter().enumerate() {
        let f = |s: &str| format!("materials[{i}].{s}");
        if m.name.is_empty() {
            return Err(cx.err(f("name"), "must not be empty"));
        }
        if materials.iter().any(|o| o.name == m.name) {
            return Err(cx.err(f("name"), format!("material `{}` is defined twice", m.name)));
        }
        let color = cx.color(&f("color"), m.color)?;
        let color2 = match m.color2 {
            Some(c) => cx.color(&f("color2"), c)?,
            None => color * 0.5,
        };
        let seed = m.seed.unwrap_or(0);
        let scale = |default: f32| -> Result<f32, SceneError> {
            cx.positive(&f("scale"), m.scale.unwrap_or(default))
        };
        let pattern = match m.kind.as_str() {
            "flat" => Pattern::Flat,
            "checker" => Pattern::Checker { scale: scale(0.25)? },
            "noise" => Pattern::Noise { scale: scale(0.1)?, seed },
            "wood" => Pattern::Wood { scale: scale(0.05)?, seed },
            "brick" => {
                let bs = m.brick_size.unwrap_or([0.25, 0.08]);
                cx.positive(&f("brick_size"), bs[0])?;
                cx.positive(&f("brick_size"), bs[1])?;
                let mortar = m.mortar.unwrap_or(0.012);
                if !(mortar.is_finite() && mortar >= 0.0 && mortar < bs[1].min(bs[0])) {
                    return Err(cx.err(f("mortar"), format!("{mortar} must be in [0, brick height)")));
                }
                Pattern::Brick { brick_size: bs, mortar, seed }
            }
            "chessboard" => {
                let corners = m.corners.ok_or_else(|| {
                    cx.err(f("corners"), "a chessboard needs corners = [per row, per column] (inner corners)")
                })?;
                if corners.iter().any(|&c| !(2..=1000).contains(&c)) {
                    return Err(cx.err(f("corners"), format!("{corners:?}: each count must lie in 2..=1000")));
                }
                Pattern::Chessboard { square: scale(0.03714)?, corners }
            }
            other => {
                return Err(cx.err(
                    f("kind"),
                    format!(
                        "unknown material kind `{other}`; expected flat, checker, noise, wood, brick or chessboard"
                    ),
                ));
            }
        };
        materials.push(Material { name: m.name.clone(), color, color2, pattern });
    }
    let find_mat = |field: String, name: &str| -> Result<usize, SceneError> {
        materials.iter().position(|m| m.name == name).ok_or_else(|| {
            let known: Vec<&str> = materials.iter().map(|m| m.name.as_str()).collect();
            cx.err(field, format!("unknown material `{name}`; defined: {known:?}"))
        })
    };

    let floor = match &raw.floor {
        Some(fl) => {
            let z = fl.z.unwrap_or(0.0);
            cx.finite("floor.z", &[z])?;
            Some((z, find_mat("floor.material".into(), &fl.material)?))
        }
        None => None,
    };

    let mut objects = Vec::with_capacity(raw.objects.len());
    for (i, o) in raw.objects.iter().enumerate() {
        let f = |s: &str| format!("objects[{i}].{s}");
        cx.finite(&f("position"), &o.position)?;
        let rot = o.rotation_deg.unwrap_or([0.0; 3]);
        cx.finite(&f("rotation_deg"), &rot)?;
        let need = |v: Option<f32>, field: &str| -> Result<f32, SceneError> {
            match v {
                Some(x) => cx.positive(&f(field), x),
                None => Err(cx.err(f(field), format!("shape `{}` ({}) needs `{field}`", o.shape, o.name))),
            }
        };
        let forbid = |present: bool, field: &str| -> Result<(), SceneError> {
            if present {
                Err(cx.err(f(field), format!("shape `{}` ({}) takes no `{field}`", o.shape, o.name)))
            } else {
                Ok(())
            }
        };
        let shape = match o.shape.as_str() {
            "box" => {
                forbid(o.radius.is_some(), "radius")?;
                forbid(o.height.is_some(), "height")?;
                let s = o
                    .size
                    .ok_or_else(|| cx.err(f("size"), format!("box ({}) needs size = [x, y, z]", o.name)))?;
                for v in s {
                    cx.positive(&f("size"), v)?;
                }
                Shape::Cuboid { half_extents: Vec3::from_array(s) * 0.5 }
            }
            "cylinder" => {
                forbid(o.size.is_some(), "size")?;
                Shape::Cylinder {
                    radius: need(o.radius, "radius")?,
                    half_height: need(o.height, "height")? * 0.5,
                }
            }
            "sphere" => {
                forbid(o.size.is_some(), "size")?;
                forbid(o.height.is_some(), "height")?;
                Shape::Sphere { radius: need(o.radius, "radius")? }
            }
            "capsule" => {
                forbid(o.size.is_some(), "size")?;
                let r = need(o.radius, "radius")?;
                let h = need(o.height, "height")?;
                if h < 2.0 * r {
                    return Err(cx.err(
                        f("height"),
                        format!("capsule height {h} must be at least 2·radius = {}", 2.0 * r),
                    ));
                }
                Shape::Capsule { radius: r, half_height: h * 0.5 - r }
            }
            other => {
                return Err(cx.err(
                    f("shape"),
                    format!("unknown shape `{other}`; expected box, cylinder, sphere or capsule"),
                ));
            }
        };
        objects.push(Object {
            name: o.name.clone(),
            shape,
            position: Vec3::from_array(o.position),
            rotation: rpy_deg(rot),
            material: find_mat(f("material"), &o.material)?,
            tag: o.tag.clone(),
        });
    }

    let mut lights = Vec::new();
    for (i, l) in raw.lights.iter().enumerate() {
        let f = |s: &str| format!("lights[{i}].{s}");
        let intensity = l.intensity;
        if !(intensity.is_finite() && intensity >= 0.0) {
            return Err(cx.err(f("intensity"), format!("{intensity} must be >= 0")));
        }
        lights.push(match l.kind.as_str() {
            "directional" => Light::Directional {
                direction: cx.unit(
                    &f("direction"),
                    l.direction
                        .ok_or_else(|| cx.err(f("direction"), "a directional light needs `direction`"))?,
                )?,
                intensity,
            },
            "point" => {
                let p = l.position.ok_or_else(|| cx.err(f("position"), "a point light needs `position`"))?;
                cx.finite(&f("position"), &p)?;
                Light::Point { position: Vec3::from_array(p), intensity }
            }
            other => {
                return Err(
                    cx.err(f("kind"), format!("unknown light kind `{other}`; expected directional or point"))
                );
            }
        });
    }

    let bounds = match &raw.bounds {
        Some(b) => cx.rect("bounds", b.min, b.max)?,
        None => {
            let mut min = Vec2::splat(f32::INFINITY);
            let mut max = Vec2::splat(f32::NEG_INFINITY);
            for o in &objects {
                let he = o.shape.local_half_extents();
                let m = glam::Mat3::from_quat(o.rotation);
                let ext = m.abs() * he;
                min = min.min((o.position - ext).truncate());
                max = max.max((o.position + ext).truncate());
            }
            if min.x < max.x && min.y < max.y {
                Rect { min, max }
            } else {
                Rect { min: Vec2::splat(-1.0), max: Vec2::splat(1.0) }
            }
        }
    };

    let mut spawns: Vec<SpawnRegion> = Vec::new();
    for (i, s) in raw.spawn.iter().enumerate() {
        let f = |x: &str| format!("spawn[{i}].{x}");
        let rect = cx.rect(&f("min/max"), s.min, s.max)?;
        if !(bounds.contains(rect.min) && bounds.contains(rect.max)) {
            return Err(
                cx.err(f("min/max"), format!("spawn region {rect:?} leaves the scene bounds {bounds:?}"))
            );
        }
        let yaw = s.yaw_deg.unwrap_or([-180.0, 180.0]);
        cx.finite(&f("yaw_deg"), &yaw)?;
        if yaw[0] > yaw[1] {
            return Err(cx.err(f("yaw_deg"), format!("{yaw:?}: low must not exceed high")));
        }
        if spawns.iter().any(|o| o.name == s.name) {
            return Err(cx.err(f("name"), format!("spawn region `{}` is defined twice", s.name)));
        }
        spawns.push(SpawnRegion { name: s.name.clone(), rect, yaw: yaw.map(f32::to_radians) });
    }

    let mut cameras = Vec::new();
    for (i, c) in raw.cameras.iter().enumerate() {
        let f = |x: &str| format!("cameras[{i}].{x}");
        cx.finite(&f("position"), &c.position)?;
        cx.finite(&f("look_at"), &c.look_at)?;
        let up = cx.unit(&f("up"), c.up.unwrap_or([0.0, 0.0, 1.0]))?;
        let fwd = Vec3::from_array(c.look_at) - Vec3::from_array(c.position);
        if fwd.length() < 1e-6 || fwd.normalize().cross(up).length() < 1e-4 {
            return Err(cx.err(f("look_at"), "must differ from `position` and not lie along `up`"));
        }
        if c.width == 0 || c.height == 0 || c.width > 8192 || c.height > 8192 {
            return Err(
                cx.err(f("width/height"), format!("{}x{} must be within 1..=8192", c.width, c.height))
            );
        }
        if !(c.hfov_deg > 1.0 && c.hfov_deg < 179.0) {
            return Err(cx.err(f("hfov_deg"), format!("{} must lie in (1, 179)", c.hfov_deg)));
        }
        if let Some(d) = c.distortion
            && d.iter().any(|x| !x.is_finite())
        {
            return Err(cx.err(f("distortion"), format!("{d:?} has a non-finite number")));
        }
        let noise_sigma = c.noise_sigma.unwrap_or(0.0);
        if !(noise_sigma.is_finite() && noise_sigma >= 0.0) {
            return Err(cx.err(f("noise_sigma"), format!("{noise_sigma} must be >= 0")));
        }
        cameras.push(CameraSpec {
            name: c.name.clone(),
            position: Vec3::from_array(c.position),
            look_at: Vec3::from_array(c.look_at),
            up,
            width: c.width,
            height: c.height,
            hfov_deg: c.hfov_deg,
            distortion: c.distortion.map(Distortion::from_array).unwrap_or(Distortion::NONE),
            noise_sigma,
        });
    }

    let grid = match &raw.grid {
        Some(g) => {
            cx.finite("grid.origin", &g.origin)?;
            let cell = cx.positive("grid.cell", g.cell)?;
            if g.rows == 0 || g.cols == 0 {
                return Err(cx.err("grid.rows/cols", "must be at least 1"));
            }
            let d2 = |field: &str, v: [f32; 2]| -> Result<Vec2, SceneError> {
                cx.finite(field, &v)?;
                let v = Vec2::from_array(v);
                if v.length() < 1e-6 {
                    return Err(cx.err(field, "must not be the zero vector"));
                }
                Ok(v.normalize())
            };
            let row_dir = d2("grid.row_dir", g.row_dir.unwrap_or([1.0, 0.0]))?;
            let col_dir = d2("grid.col_dir", g.col_dir.unwrap_or([0.0, 1.0]))?;
            if row_dir.dot(col_dir).abs() > 1e-3 {
                return Err(cx.err("grid.col_dir", "must be perpendicular to row_dir"));
            }
            Some(Grid {
                origin: Vec3::from_array(g.origin),
                rows: g.rows,
                cols: g.cols,
                cell,
                row_dir,
                col_dir,
            })
        }
        None => None,
    };

    if raw.bounds.is_none() && objects.is_empty() {
        return Err(cx.err("bounds", "an empty scene: give `bounds` or at least one object"));
    }
    let scene = Scene {
        name: raw.name.unwrap_or_else(|| "unnamed".into()),
        source: file.to_string(),
        ambient,
        bounds,
        floor,
        materials,
        objects,
        lights,
        spawns,
        cameras,
        grid,
    };
    scene.validate()?;
    Ok(scene)
}

/// The largest coordinate (m) of the scene bounds and of any position.
pub const MAX_COORD: f32 = 1.0e4;
/// The smallest extent (m) of a primitive (half-size, radius).
pub const MIN_EXTENT: f32 = 1.0e-4;
/// Height (m) above the floor within which a primitive blocks a robot's start.
const ROBOT_HEIGHT: f32 = 0.3;

impl Scene {
    /// The largest full extent (m) of one primitive: twice the room's longer side, at least 10 m.
    pub fn max_extent(&self) -> f32 {
        2.0 * self.bounds.size().max_element().max(5.0)
    }

    /// Physical bounds, checked in one place so that parry never sees a value it cannot handle:
    /// the room (`bounds`) within ±[`MAX_COORD`]; every primitive's half-extents in
    /// [[`MIN_EXTENT`], [`Scene::max_extent`] / 2], its position within ±`MAX_COORD`, its
    /// footprint overlapping the room; unique, non-empty object names; every spawn region not
    /// wholly covered by one primitive standing on the floor (a start pose stays free). Errors name
    /// the file (`source`), the object and the field.
    pub fn validate(&self) -> Result<(), SceneError> {
        let cx = Ctx { file: &self.source };
        let b = self.bounds;
        for v in [b.min.x, b.min.y, b.max.x, b.max.y] {
            if !(v.is_finite() && v.abs() <= MAX_COORD) {
                return Err(
                    cx.err("bounds", format!("{b:?}: coordinates must be finite and within ±{MAX_COORD} m"))
                );
            }
        }
        let limit = self.max_extent();
        let floor_z = self.floor.map_or(0.0, |f| f.0);
        let mut footprints = Vec::with_capacity(self.objects.len());
        for (i, o) in self.objects.iter().enumerate() {
            let f = |x: &str| format!("objects[{i}].{x} ({})", o.name);
            if o.name.is_empty() {
                return Err(cx.err(format!("objects[{i}].name"), "must not be empty"));
            }
            if self.objects[..i].iter().any(|p| p.name == o.name) {
                return Err(cx.err(f("name"), format!("object `{}` is defined twice", o.name)));
            }
            let he = o.shape.local_half_extents();
            let (lo, hi) = (he.min_element(), 2.0 * he.max_element());
            if !(lo.is_finite() && hi.is_finite() && lo >= MIN_EXTENT && hi <= limit) {
                return Err(cx.err(
                    f("size"),
                    format!(
                        "extent {:?} m: every half-extent must be at least {MIN_EXTENT} m and every full extent at most {limit} m (twice the room's longer side, at least 10 m)",
                        he * 2.0
                    ),
                ));
            }
            let p = o.position;
            if !(p.is_finite() && p.abs().max_element() <= MAX_COORD) {
                return Err(cx.err(f("position"), format!("{p:?} must be within ±{MAX_COORD} m")));
            }
            let ext = glam::Mat3::from_quat(o.rotation).abs() * he;
            let (min, max) = (p - ext, p + ext);
            if max.x < b.min.x || max.y < b.min.y || min.x > b.max.x || min.y > b.max.y {
                return Err(cx.err(
                    f("position"),
                    format!("{p:?}: the object lies wholly outside the room {:?}..{:?}", b.min, b.max),
                ));
            }
            footprints.push((min, max));
            let object_mapped = matches!(
                self.materials.get(o.material).map(|m| &m.pattern),
                Some(Pattern::Chessboard { .. })
            );
            if object_mapped && let Some(p) = self.objects[..i].iter().find(|p| p.material == o.material) {
                return Err(cx.err(
                    f("material"),
                    format!(
                        "chessboard material `{}` is already on object `{}`: a chessboard is mapped \
                         onto one object, give each board its own material",
                        self.materials[o.material].name, p.name
                    ),
                ));
            }
        }
        for (i, sp) in self.spawns.iter().enumerate() {
            for (o, (min, max)) in self.objects.iter().zip(&footprints) {
                let on_floor = min.z <= floor_z + ROBOT_HEIGHT && max.z >= floor_z;
                let r = sp.rect;
                if on_floor && min.x <= r.min.x && min.y <= r.min.y && max.x >= r.max.x && max.y >= r.max.y {
                    return Err(cx.err(
                        format!("spawn[{i}] ({})", sp.name),
                        format!("the whole region lies inside object `{}`: no free start pose", o.name),
                    ));
                }
            }
        }
        Ok(())
    }
}
