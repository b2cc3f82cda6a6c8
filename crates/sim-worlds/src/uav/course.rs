//! UAV obstacle courses: a start, a target and obstacles of four kinds between them (soil pile,
//! trees, a window, stone piers), read from course files and turned into a [`Scene`].
//!
//! A course file (`assets/scenes/uav_*.toml`) names a base scene for the look (floor, materials,
//! lights; `uav_base`), the course (start, target, flight area) and the obstacles at a high level;
//! the primitives are generated here, so reordering a course is moving a few numbers:
//!
//! | kind | geometry (metres; x along the course, y left, z up) |
//! |---|---|
//! | `soil_pile` | a spherical cap of footprint `radius` and top `height`, centred at (x, y) |
//! | `trees` | a row across the whole course, trunks every `spacing` from `offset` (those with |y| ≤ half_width): a cylinder of `trunk_radius` up to `trunk_height` with a sphere crown of `crown_radius` centred at its top |
//! | `window` | a wall of `thickness` across the whole course from the floor to the ceiling with one `width` × `height` opening centred at (y, z) |
//! | `piers` | square stone piers of side `size` and `height` at the listed y |
//!
//! Materials: `soil`, `bark`, `leaves`, `wall`, `stone` (the base scene must define them). The
//! flight area is `x ∈ [start.x − margin, target.x + margin]`, `|y| ≤ half_width`,
//! `0 < z ≤ ceiling`; leaving it ends a flight like a crash. Errors name the file and the field.

use crate::scene::{Object, Rect, Scene, SceneError, Shape};
use glam::{Quat, Vec2, Vec3};
use serde::Deserialize;
use std::path::Path;

/// Length (m) of flight area kept behind the start and beyond the target.
pub const AREA_MARGIN: f32 = 2.0;

/// The four obstacle kinds, in the order the paper names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    SoilPile,
    Trees,
    Window,
    Piers,
}

impl ObstacleKind {
    pub const ALL: [ObstacleKind; 4] =
        [ObstacleKind::SoilPile, ObstacleKind::Trees, ObstacleKind::Window, ObstacleKind::Piers];
    /// The name used in course files and object tags.
    pub fn name(self) -> &'static str {
        match self {
            ObstacleKind::SoilPile => "soil_pile",
            ObstacleKind::Trees => "trees",
            ObstacleKind::Window => "window",
            ObstacleKind::Piers => "piers",
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCourseFile {
    name: Option<String>,
    /// Base scene (builtin name or path) for floor, materials and lights.
    base: String,
    course: RawCourse,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCourse {
    start: [f32; 3],
    target: [f32; 3],
    target_radius: f32,
    half_width: f32,
    ceiling: f32,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum RawObstacle {
    SoilPile { x: f32, y: f32, radius: f32, height: f32 },
    Trees { x: f32, spacing: f32, offset: f32, trunk_radius: f32, trunk_height: f32, crown_radius: f32 },
    Window { x: f32, y: f32, z: f32, width: f32, height: f32, thickness: f32 },
    Piers { x: f32, y: Vec<f32>, size: f32, height: f32 },
}

/// One obstacle of a course: its kind, where it stands along the course and the scene objects
/// (indices into [`Course::scene`]`.objects`) it is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    pub kind: ObstacleKind,
    /// Position along the course (m).
    pub x: f32,
    /// Extent along x (m): the obstacle lies within `[x − depth/2, x + depth/2]`.
    pub depth: f32,
    /// Indices of its objects in the scene.
    pub objects: std::ops::Range<usize>,
}

/// A validated course: the scene (base look + generated obstacles), start, target and flight area.
#[derive(Debug, Clone, PartialEq)]
pub struct Course {
    pub name: String,
    pub scene: Scene,
    pub start: Vec3,
    pub target: Vec3,
    /// A flight ends at the target when its centre comes within this distance (m).
    pub target_radius: f32,
    /// Half width of the flight area (m), |y| ≤ half_width.
    pub half_width: f32,
    /// Top of the flight area (m).
    pub ceiling: f32,
    /// Obstacles in course order (increasing x).
    pub obstacles: Vec<Obstacle>,
}

impl Course {
    /// One of the courses of `assets/scenes/` (`uav_train`, `uav_test1`, `uav_test2`), from the copy
    /// compiled into the library; its `base` must then be a built-in scene too.
    pub fn builtin(name: &str) -> Result<Course, SceneError> {
        let (text, file) = crate::scene::builtin_scene_text(name)?;
        Course::from_toml_str(text, &file, Path::new("assets/scenes"))
    }

    /// A builtin name (no `/` and no `.toml`) or a path to a course file.
    pub fn resolve(name_or_path: &str) -> Result<Course, SceneError> {
        if name_or_path.ends_with(".toml") || name_or_path.contains('/') {
            Course::load(name_or_path)
        } else {
            Course::builtin(name_or_path)
        }
    }

    /// Load and validate a course file.
    pub fn load(path: impl AsRef<Path>) -> Result<Course, SceneError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { file: file.clone(), source })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Course::from_toml_str(&text, &file, dir)
    }

    /// Parse and validate course text; `file` names it in errors, a relative `base` path is taken
    /// from `dir` (a bare name is a builtin scene).
    pub fn from_toml_str(text: &str, file: &str, dir: &Path) -> Result<Course, SceneError> {
        let raw: RawCourseFile = toml::from_str(text)
            .map_err(|e| SceneError::Parse { file: file.to_string(), message: e.to_string() })?;
        let base = if raw.base.ends_with(".toml") || raw.base.contains('/') {
            Scene::load(dir.join(&raw.base))?
        } else {
            Scene::builtin(&raw.base).map_err(|e| SceneError::Invalid {
                file: file.to_string(),
                field: "base".into(),
                message: format!("cannot load the base scene `{}`: {e}", raw.base),
            })?
        };
        build(raw, base, file)
    }

    /// The obstacle kinds in course order.
    pub fn order(&self) -> Vec<ObstacleKind> {
        self.obstacles.iter().map(|o| o.kind).collect()
    }

    /// Straight-line distance from start to target (m).
    pub fn length(&self) -> f32 {
        self.start.distance(self.target)
    }

    /// Whether a point lies inside the flight area (below the ceiling, above the floor, within
    /// the width and the course's length plus margins).
    pub fn in_area(&self, p: Vec3) -> bool {
        let b = self.scene.bounds;
        p.is_finite()
            && p.x >= b.min.x
            && p.x <= b.max.x
            && p.y.abs() <= self.half_width
            && p.z > 0.0
            && p.z <= self.ceiling
    }

    /// The obstacle kind of scene object `i`, if it belongs to an obstacle.
    pub fn kind_of_object(&self, i: usize) -> Option<ObstacleKind> {
        self.obstacles.iter().find(|o| o.objects.contains(&i)).map(|o| o.kind)
    }
}

struct Cx<'a> {
    file: &'a str,
}

impl Cx<'_> {
    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid { file: self.file.to_string(), field: field.into(), message: message.into() }
    }
    fn positive(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("{v} must be a positive finite number")))
        }
    }
    fn finite(&self, field: &str, v: &[f32]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(field, format!("{v:?} has a non-finite number")))
        }
    }
}

fn build(raw: RawCourseFile, base: Scene, file: &str) -> Result<Course, SceneError> {
    let cx = Cx { file };
    let c = &raw.course;
    cx.finite("course.start", &c.start)?;
    cx.finite("course.target", &c.target)?;
    let half_width = cx.positive("course.half_width", c.half_width)?;
    let ceiling = cx.positive("course.ceiling", c.ceiling)?;
    let target_radius = cx.positive("course.target_radius", c.target_radius)?;
    let (start, target) = (Vec3::from_array(c.start), Vec3::from_array(c.target));
    for (field, p) in [("course.start", start), ("course.target", target)] {
        if p.y.abs() > half_width || p.z <= 0.0 || p.z >= ceiling {
            return Err(cx.err(
                field,
                format!(
                    "{p:?} must lie within |y| ≤ half_width = {half_width} and 0 < z < ceiling = {ceiling}"
                ),
            ));
        }
    }
    if target.x - start.x < 4.0 * target_radius {
        return Err(cx.err(
            "course.target",
            format!(
                "the course runs along +x: target.x − start.x = {} must be at least 4·target_radius = {}",
                target.x - start.x,
                4.0 * target_radius
            ),
        ));
    }
    for m in ["soil", "bark", "leaves", "wall", "stone"] {
        if base.material_index(m).is_none() {
            return Err(cx.err("base", format!("the base scene `{}` defines no material `{m}`", base.name)));
        }
    }
    let mat = |m: &str| base.material_index(m).unwrap_or(0);

    let mut scene = base.clone();
    scene.name = raw.name.clone().unwrap_or_else(|| "uav_course".into());
    scene.source = file.to_string();
    scene.bounds = Rect {
        min: Vec2::new(start.x - AREA_MARGIN, -half_width),
        max: Vec2::new(target.x + AREA_MARGIN, half_width),
    };
    scene.spawns.clear();
    let mut obstacles: Vec<Obstacle> = Vec::new();
    let obj = |name: String, shape: Shape, position: Vec3, material: usize, kind: ObstacleKind| Object {
        name,
        shape,
        position,
        rotation: Quat::IDENTITY,
        material,
        tag: Some(kind.name().to_string()),
    };
    for (i, o) in raw.obstacles.iter().enumerate() {
        let f = |s: &str| format!("obstacles[{i}].{s}");
        let first = scene.objects.len();
        let (kind, x, depth) = match o {
            RawObstacle::SoilPile { x, y, radius, height } => {
                let k = ObstacleKind::SoilPile;
                cx.finite(&f("x/y"), &[*x, *y])?;
                let a = cx.positive(&f("radius"), *radius)?;
                let h = cx.positive(&f("height"), *height)?;
                if h >= ceiling {
                    return Err(cx.err(f("height"), format!("{h} must be below the ceiling {ceiling}")));
                }
                // spherical cap of base radius a and height h: R = (a² + h²) / 2h, centre at h − R
                let r = (a * a + h * h) / (2.0 * h);
                scene.objects.push(obj(
                    format!("soil_pile_{i}"),
                    Shape::Sphere { radius: r },
                    Vec3::new(*x, *y, h - r),
                    mat("soil"),
                    k,
                ));
                (k, *x, 2.0 * a)
            }
            RawObstacle::Trees { x, spacing, offset, trunk_radius, trunk_height, crown_radius } => {
                let k = ObstacleKind::Trees;
                cx.finite(&f("x/offset"), &[*x, *offset])?;
                let s = cx.positive(&f("spacing"), *spacing)?;
                let tr = cx.positive(&f("trunk_radius"), *trunk_radius)?;
                let th = cx.positive(&f("trunk_height"), *trunk_height)?;
                let cr = cx.positive(&f("crown_radius"), *crown_radius)?;
                if s <= 2.0 * tr {
                    return Err(
                        cx.err(f("spacing"), format!("{s} must exceed the trunk diameter {}", 2.0 * tr))
                    );
                }
                if cr < tr || th - cr <= 0.0 {
                    return Err(cx.err(
                        f("crown_radius"),
                        format!("{cr} must be at least trunk_radius {tr} and below trunk_height {th}"),
                    ));
                }
                // every trunk position offset + k·spacing within |y| ≤ half_width
                let kmin = ((-half_width - offset) / s).ceil() as i32;
                let kmax = ((half_width - offset) / s).floor() as i32;
                if kmax - kmin > 1000 {
                    return Err(cx.err(f("spacing"), format!("{s} m gives more than 1000 trees")));
                }
                for kk in kmin..=kmax {
                    let y = offset + kk as f32 * s;
                    scene.objects.push(obj(
                        format!("trunk_{i}_{kk}"),
                        Shape::Cylinder { radius: tr, half_height: 0.5 * th },
                        Vec3::new(*x, y, 0.5 * th),
                        mat("bark"),
                        k,
                    ));
                    scene.objects.push(obj(
                        format!("crown_{i}_{kk}"),
                        Shape::Sphere { radius: cr },
                        Vec3::new(*x, y, th),
                        mat("leaves"),
                        k,
                    ));
                }
                (k, *x, 2.0 * cr)
            }
            RawObstacle::Window { x, y, z, width, height, thickness } => {
                let k = ObstacleKind::Window;
                cx.finite(&f("x/y/z"), &[*x, *y, *z])?;
                let w = cx.positive(&f("width"), *width)?;
                let h = cx.positive(&f("height"), *height)?;
                let t = cx.positive(&f("thickness"), *thickness)?;
                let (y0, y1, z0, z1) = (y - 0.5 * w, y + 0.5 * w, z - 0.5 * h, z + 0.5 * h);
                if y0 <= -half_width || y1 >= half_width || z0 <= 0.0 || z1 >= ceiling {
                    return Err(cx.err(
                        f("y/z/width/height"),
                        format!(
                            "the opening y ∈ [{y0}, {y1}], z ∈ [{z0}, {z1}] must lie inside the wall |y| < {half_width}, 0 < z < {ceiling}"
                        ),
                    ));
                }
                let wall = mat("wall");
                let hw = half_width;
                let boxed = |name: &str, ya: f32, yb: f32, za: f32, zb: f32| {
                    obj(
                        format!("window_{i}_{name}"),
                        Shape::Cuboid { half_extents: Vec3::new(0.5 * t, 0.5 * (yb - ya), 0.5 * (zb - za)) },
                        Vec3::new(*x, 0.5 * (ya + yb), 0.5 * (za + zb)),
                        wall,
                        k,
                    )
                };
                scene.objects.push(boxed("right", -hw, y0, 0.0, ceiling));
                scene.objects.push(boxed("left", y1, hw, 0.0, ceiling));
                scene.objects.push(boxed("sill", y0, y1, 0.0, z0));
                scene.objects.push(boxed("lintel", y0, y1, z1, ceiling));
                (k, *x, t)
            }
            RawObstacle::Piers { x, y, size, height } => {
                let k = ObstacleKind::Piers;
                cx.finite(&f("x"), &[*x])?;
                cx.finite(&f("y"), y)?;
                let s = cx.positive(&f("size"), *size)?;
                let h = cx.positive(&f("height"), *height)?;
                if y.is_empty() {
                    return Err(cx.err(f("y"), "list at least one pier position"));
                }
                for (j, py) in y.iter().enumerate() {
                    if py.abs() > half_width {
                        return Err(cx.err(
                            format!("obstacles[{i}].y[{j}]"),
                            format!("{py} lies outside |y| ≤ half_width = {half_width}"),
                        ));
                    }
                    scene.objects.push(obj(
                        format!("pier_{i}_{j}"),
                        Shape::Cuboid { half_extents: Vec3::new(0.5 * s, 0.5 * s, 0.5 * h) },
                        Vec3::new(*x, *py, 0.5 * h),
                        mat("stone"),
                        k,
                    ));
                }
                (k, *x, s)
            }
        };
        let (lo, hi) = (x - 0.5 * depth, x + 0.5 * depth);
        let clear = target_radius + 0.5;
        if lo < start.x + clear || hi > target.x - clear {
            return Err(cx.err(
                f("x"),
                format!(
                    "the {} spans x ∈ [{lo}, {hi}]; it must lie between the start and the target with {clear} m to spare: ({}, {})",
                    kind.name(),
                    start.x + clear,
                    target.x - clear
                ),
            ));
        }
        if let Some(prev) = obstacles.iter().find(|p| (p.x - x).abs() < 0.5 * (p.depth + depth)) {
            return Err(cx.err(
                f("x"),
                format!("the {} at x = {x} overlaps the {} at x = {}", kind.name(), prev.kind.name(), prev.x),
            ));
        }
        obstacles.push(Obstacle { kind, x, depth, objects: first..scene.objects.len() });
    }
    for k in ObstacleKind::ALL {
        if !obstacles.iter().any(|o| o.kind == k) {
            return Err(cx.err(
                "obstacles",
                format!(
                    "a course needs all four kinds (soil_pile, trees, window, piers); `{}` is missing",
                    k.name()
                ),
            ));
        }
    }
    obstacles.sort_by(|a, b| a.x.total_cmp(&b.x));
    scene.validate()?;
    Ok(Course {
        name: scene.name.clone(),
        scene,
        start,
        target,
        target_radius,
        half_width,
        ceiling,
        obstacles,
    })
}
