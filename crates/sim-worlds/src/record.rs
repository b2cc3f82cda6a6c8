//! Recording and figures: the route a robot drove (per-step poses, actions, rewards), coverage of
//! the free floor, floor-plan route plots, and image dumps (camera frames, depth, disparity) as
//! PNG through stereo-vision's image I/O, written atomically.

use crate::error::SimError;
use crate::render::{DepthImage, RgbImage};
use crate::scene::Shape;
use crate::world::{Body, World};
use glam::{Mat3, Vec2, Vec3};
use robots::Pose2;
use std::path::Path;
use stereo_vision::Image;

/// One step of an episode (`action` is `None` for the start pose written by `reset`); `pose` is
/// the base's planar pose after the step (m, rad).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRecord {
    pub step: usize,
    pub pose: Pose2,
    pub action: Option<usize>,
    pub reward: f64,
    pub collided: bool,
}

/// The position of a planar pose on the floor plan (m, f32 like the geometry).
fn position(p: &Pose2) -> Vec2 {
    Vec2::new(p.x as f32, p.y as f32)
}

/// The route a ground robot drove in one episode in one scene: its step records, start first.
/// (A timed joint-space trajectory is `robots::trajectory::Trajectory`.)
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Route {
    pub scene: String,
    pub records: Vec<StepRecord>,
}

impl Route {
    pub fn new(scene: &str) -> Self {
        Route { scene: scene.to_string(), records: Vec::new() }
    }
    /// Base positions on the floor (m), start first.
    pub fn positions(&self) -> Vec<Vec2> {
        self.records.iter().map(|r| position(&r.pose)).collect()
    }
    pub fn collisions(&self) -> usize {
        self.records.iter().filter(|r| r.collided).count()
    }
    pub fn total_reward(&self) -> f64 {
        self.records.iter().map(|r| r.reward).sum()
    }
    /// CSV with a header: `step,x,y,yaw,action,reward,collided` (action −1 for the start row).
    /// Poses are written at f32 precision, the precision of the simulation's geometry (MiRo
    /// keeps its poses at f32, so nothing is lost).
    pub fn to_csv(&self) -> String {
        let mut s = String::from("step,x,y,yaw,action,reward,collided\n");
        for r in &self.records {
            s += &format!(
                "{},{},{},{},{},{},{}\n",
                r.step,
                r.pose.x as f32,
                r.pose.y as f32,
                r.pose.yaw as f32,
                r.action.map(|a| a as i64).unwrap_or(-1),
                r.reward,
                r.collided as u8
            );
        }
        s
    }
}

/// Share of free floor cells visited. A cell is free when the robot body fits at its centre at
/// one of 8 headings; a cell is visited when a recorded base position lies in it.
#[derive(Debug, Clone)]
pub struct CoverageGrid {
    pub origin: Vec2,
    pub cell: f32,
    pub nx: usize,
    pub ny: usize,
    pub free: Vec<bool>,
    pub visited: Vec<bool>,
}

impl CoverageGrid {
    /// Cells of `cell` metres over the scene bounds.
    pub fn new(world: &World, body: &Body, cell: f32) -> Result<Self, SimError> {
        if !(cell.is_finite() && cell > 0.01) {
            return Err(SimError::config("coverage cell", cell, "a cell size above 0.01 m"));
        }
        let b = world.scene.bounds;
        let nx = (b.size().x / cell).ceil().max(1.0) as usize;
        let ny = (b.size().y / cell).ceil().max(1.0) as usize;
        let mut free = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let c = b.min + Vec2::new((i as f32 + 0.5) * cell, (j as f32 + 0.5) * cell);
                free[j * nx + i] = (0..8).any(|k| {
                    let yaw = k as f32 * std::f32::consts::FRAC_PI_4;
                    !world.body_collides(body, Pose2::new(c.x as f64, c.y as f64, yaw as f64), 0.0)
                });
            }
        }
        Ok(CoverageGrid { origin: b.min, cell, nx, ny, free, visited: vec![false; nx * ny] })
    }

    fn index(&self, p: Vec2) -> Option<usize> {
        let q = (p - self.origin) / self.cell;
        if q.x < 0.0 || q.y < 0.0 {
            return None;
        }
        let (i, j) = (q.x as usize, q.y as usize);
        (i < self.nx && j < self.ny).then_some(j * self.nx + i)
    }

    pub fn visit(&mut self, p: Vec2) {
        if let Some(k) = self.index(p) {
            self.visited[k] = true;
        }
    }

    /// Marks the cells of every recorded base position of a route.
    pub fn visit_route(&mut self, route: &Route) {
        for r in &route.records {
            self.visit(position(&r.pose));
        }
    }

    pub fn free_cells(&self) -> usize {
        self.free.iter().filter(|f| **f).count()
    }

    /// Visited free cells / free cells (0 when no cell is free).
    pub fn coverage(&self) -> f64 {
        let free = self.free_cells();
        if free == 0 {
            return 0.0;
        }
        let v = self.free.iter().zip(&self.visited).filter(|(f, v)| **f && **v).count();
        v as f64 / free as f64
    }

    pub fn clear(&mut self) {
        self.visited.iter_mut().for_each(|v| *v = false);
    }
}

/// Write an 8-bit grey or RGB image as PNG (stereo-vision's writer, atomic), creating the folder.
pub fn write_png(path: &Path, img: &Image<u8>) -> Result<(), SimError> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir)
            .map_err(|e| SimError::Io { path: dir.display().to_string(), message: e.to_string() })?;
    }
    Ok(stereo_vision::write_png_u8(img, path)?)
}

/// Colour map (a perceptual-ish "turbo"-like ramp) for t in [0, 1].
pub fn colormap(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        Vec3::new(0.19, 0.07, 0.23),
        Vec3::new(0.16, 0.47, 0.93),
        Vec3::new(0.10, 0.85, 0.65),
        Vec3::new(0.64, 0.98, 0.23),
        Vec3::new(0.98, 0.73, 0.21),
        Vec3::new(0.85, 0.22, 0.03),
        Vec3::new(0.48, 0.02, 0.01),
    ];
    let x = t * (stops.len() - 1) as f32;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let c = stops[i].lerp(stops[i + 1], x - i as f32) * 255.0;
    [c.x as u8, c.y as u8, c.z as u8]
}

/// Colour-map the first channel of a float image with values in [lo, hi] (NaN / inf → black)
/// to an RGB image of the same size.
pub fn colorize(img: &Image<f32>, lo: f32, hi: f32) -> RgbImage {
    let (w, h) = img.size();
    let mut out = Image::new(w, h, 3);
    let c = img.channels();
    for (px, v) in out.data_mut().chunks_exact_mut(3).zip(img.data().iter().step_by(c)) {
        if v.is_finite() && hi > lo {
            px.copy_from_slice(&colormap((v - lo) / (hi - lo)));
        }
    }
    out
}

/// Write a depth image (m) as a colour-mapped PNG, near = dark blue, `max_m` and beyond = dark red.
pub fn write_depth_png(path: &Path, depth: &DepthImage, max_m: f32) -> Result<(), SimError> {
    write_png(path, &colorize(depth, 0.0, max_m))
}

/// Write a disparity image (pixels, NaN invalid) as a colour-mapped PNG scaled to its own maximum.
pub fn write_disparity_png(path: &Path, disp: &Image<f32>) -> Result<(), SimError> {
    let hi = disp.data().iter().copied().filter(|v| v.is_finite()).fold(0.0f32, f32::max).max(1.0);
    write_png(path, &colorize(disp, 0.0, hi))
}

/// A simple RGB canvas for floor plans.
struct Canvas {
    img: RgbImage,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        let (w, h) = self.img.size();
        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
            let k = (y as usize * w + x as usize) * 3;
            self.img.data_mut()[k..k + 3].copy_from_slice(&c);
        }
    }
    fn disc(&mut self, x: f32, y: f32, r: f32, c: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f32 <= r * r {
                    self.set(x as i64 + dx, y as i64 + dy, c);
                }
            }
        }
    }
    fn line(&mut self, a: Vec2, b: Vec2, width: f32, c: [u8; 3]) {
        let n = ((b - a).length().ceil() as usize).max(1);
        for k in 0..=n {
            let p = a.lerp(b, k as f32 / n as f32);
            self.disc(p.x, p.y, width * 0.5, c);
        }
    }
}

/// A route to draw and its colour.
pub struct PlottedRoute<'a> {
    pub route: &'a Route,
    pub color: [u8; 3],
}

/// Floor-plan route plot (Fig. 13 style): footprints of obstacles reaching below 1 m in grey, each route as a polyline
/// with a green start dot and a red cross at each collision; `px_per_m` pixels a metre.
pub fn plot_routes(
    path: &Path,
    world: &World,
    routes: &[PlottedRoute],
    px_per_m: f32,
) -> Result<(), SimError> {
    let b = world.scene.bounds;
    let margin = 0.2;
    let w = ((b.size().x + 2.0 * margin) * px_per_m).ceil() as u32;
    let h = ((b.size().y + 2.0 * margin) * px_per_m).ceil() as u32;
    if w == 0 || h == 0 || w > 10_000 || h > 10_000 {
        return Err(SimError::config(
            "px_per_m",
            px_per_m,
            "a scale giving a plot of 1..10000 pixels a side",
        ));
    }
    let mut cv = Canvas { img: Image::filled(w as usize, h as usize, 3, 255) };
    // world → pixel (y up in the plot)
    let to_px = |p: Vec2| Vec2::new((p.x - b.min.x + margin) * px_per_m, (b.max.y + margin - p.y) * px_per_m);
    let from_px =
        |x: f32, y: f32| Vec2::new(x / px_per_m + b.min.x - margin, b.max.y + margin - y / px_per_m);
    // footprints: test each pixel centre against each object's floor-plan shape
    for y in 0..h {
        for x in 0..w {
            let p = from_px(x as f32 + 0.5, y as f32 + 0.5);
            let inside_bounds = b.contains(p);
            let mut c = if inside_bounds { [250, 250, 245] } else { [225, 225, 225] };
            for o in &world.scene.objects {
                // ceilings and shelves above 1 m are not obstacles on the floor plan
                let zext = (Mat3::from_quat(o.rotation).abs() * o.shape.local_half_extents()).z;
                if o.position.z - zext > 1.0 {
                    continue;
                }
                let m = Mat3::from_quat(o.rotation).transpose();
                let l = m * (Vec3::new(p.x, p.y, o.position.z) - o.position);
                let inside = match o.shape {
                    Shape::Cuboid { half_extents: he } => l.x.abs() <= he.x && l.y.abs() <= he.y,
                    Shape::Cylinder { radius, .. }
                    | Shape::Capsule { radius, .. }
                    | Shape::Sphere { radius } => Vec2::new(l.x, l.y).length() <= radius,
                };
                if inside {
                    c = [120, 120, 128];
                }
            }
            cv.set(x as i64, y as i64, c);
        }
    }
    for r in routes {
        let pts: Vec<Vec2> = r.route.positions().into_iter().map(to_px).collect();
        for s in pts.windows(2) {
            cv.line(s[0], s[1], 2.0, r.color);
        }
        if let Some(p) = pts.first() {
            cv.disc(p.x, p.y, 5.0, [20, 160, 40]);
        }
        for rec in r.route.records.iter().filter(|r| r.collided) {
            let p = to_px(position(&rec.pose));
            cv.line(p - Vec2::splat(6.0), p + Vec2::splat(6.0), 2.5, [220, 20, 20]);
            cv.line(p + Vec2::new(-6.0, 6.0), p + Vec2::new(6.0, -6.0), 2.5, [220, 20, 20]);
        }
    }
    write_png(path, &cv.img)
}
