//! The BRABO table-top workspace (paper 002): renders the eye-to-hand camera's image of a layout
//! (blue start, red goal, 2–4 green obstacles on a 7 × 10 grid of 18 mm cells) with lighting,
//! lens distortion, Gaussian pixel noise and salt-and-pepper noise, and exposes the camera and grid
//! geometry that the pixel → grid calibration fit needs.
//!
//! Cells are 1-based `(row, col)` as in the paper. Blocks are cubes standing on the cell centres,
//! rotated with the grid. The scene file (`assets/scenes/brabo_workspace.toml`) holds the table,
//! the grid, the camera and the paper's own layout as objects tagged `start`/`goal`/`obstacle`;
//! [`BraboWorkspace::scene_for`] replaces the tagged blocks by a new layout.

use crate::camera::{CameraModel, look_at, pinhole};
use crate::error::SimError;
use crate::render::{RenderSettings, Renderer, RgbImage};
use crate::scene::{Grid, Object, Scene, Shape};
use glam::{Quat, Vec3};
use parry3d::math::Pose;
use stereo_vision::Camera;

/// Start, goal and obstacle cells, 1-based (row, col).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BraboLayout {
    pub start: (u32, u32),
    pub goal: (u32, u32),
    pub obstacles: Vec<(u32, u32)>,
}

impl BraboLayout {
    /// The paper's layout: start (1,1), goal (5,9), obstacles (2,3) and (4,8).
    pub fn paper() -> Self {
        BraboLayout { start: (1, 1), goal: (5, 9), obstacles: vec![(2, 3), (4, 8)] }
    }

    /// Cells inside the grid, all different, 2 to 4 obstacles.
    pub fn validate(&self, grid: &Grid) -> Result<(), SimError> {
        let n = self.obstacles.len();
        if !(2..=4).contains(&n) {
            return Err(SimError::config("layout.obstacles", n, "2 to 4 obstacles"));
        }
        let mut all = vec![("start", self.start), ("goal", self.goal)];
        all.extend(self.obstacles.iter().map(|c| ("obstacle", *c)));
        for (i, (what, c)) in all.iter().enumerate() {
            if grid.cell_center(c.0, c.1).is_none() {
                return Err(SimError::config(
                    &format!("layout.{what}"),
                    format!("{c:?}"),
                    &format!("a 1-based (row, col) within {}x{}", grid.rows, grid.cols),
                ));
            }
            if all[..i].iter().any(|(_, o)| o == c) {
                return Err(SimError::config(
                    &format!("layout.{what}"),
                    format!("{c:?}"),
                    "a cell not used twice",
                ));
            }
        }
        Ok(())
    }
}

/// The workspace: base scene without layout blocks, grid, camera.
#[derive(Debug, Clone)]
pub struct BraboWorkspace {
    base: Scene,
    grid: Grid,
    camera: CameraModel,
    camera_pose: Pose,
    /// Edge of the cube blocks (m).
    pub block_size: f32,
    /// Gaussian noise σ in 8-bit levels (from the scene's camera).
    pub noise_sigma: f32,
    /// Fraction of pixels replaced by black or white (the paper median-filters such noise).
    pub salt_pepper: f32,
    materials: [usize; 3],
}

fn hash64(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

impl BraboWorkspace {
    /// The shipped `brabo_workspace` scene.
    pub fn new() -> Result<Self, SimError> {
        BraboWorkspace::from_scene(Scene::builtin("brabo_workspace")?)
    }

    /// A workspace from any scene with a `[grid]`, a camera named `overhead` and materials named
    /// `blue`, `red` and `green`.
    pub fn from_scene(scene: Scene) -> Result<Self, SimError> {
        let grid =
            scene.grid.ok_or_else(|| SimError::config("scene grid", &scene.source, "a [grid] section"))?;
        let spec = scene
            .camera("overhead")
            .ok_or_else(|| SimError::config("scene cameras", &scene.source, "a camera named `overhead`"))?
            .clone();
        let mat = |n: &str| {
            scene.material_index(n).ok_or_else(|| {
                SimError::config("scene materials", &scene.source, &format!("a material named `{n}`"))
            })
        };
        let materials = [mat("blue")?, mat("red")?, mat("green")?];
        let block_size = scene
            .objects
            .iter()
            .find_map(|o| match (o.tag.is_some(), o.shape) {
                (true, Shape::Cuboid { half_extents }) => Some(half_extents.x * 2.0),
                _ => None,
            })
            .unwrap_or(0.014);
        let camera =
            pinhole(spec.width as usize, spec.height as usize, spec.hfov_deg as f64, spec.distortion)?;
        let camera_pose = look_at(spec.position, spec.look_at, spec.up);
        let mut base = scene.clone();
        base.objects.retain(|o| o.tag.is_none());
        Ok(BraboWorkspace {
            base,
            grid,
            camera: CameraModel::new(camera),
            camera_pose,
            block_size,
            noise_sigma: spec.noise_sigma,
            salt_pepper: 0.002,
            materials,
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The overhead camera (intrinsics, distortion, image size).
    pub fn camera(&self) -> &Camera {
        self.camera.camera()
    }
    /// `world_from_camera` (optical frame) of the overhead camera.
    pub fn camera_pose(&self) -> &Pose {
        &self.camera_pose
    }
    /// Angle between the optical axis and the downward vertical (degrees): 26 for the shipped scene.
    pub fn camera_tilt_deg(&self) -> f32 {
        let z = self.camera_pose.rotation * Vec3::Z;
        z.angle_between(Vec3::NEG_Z).to_degrees()
    }

    /// Pixel coordinates (with distortion) of a world point; `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f64, f64)> {
        let pc = self.camera_pose.inverse_transform_point(p);
        self.camera().project(pc.as_dvec3()).map(|px| (px.x, px.y))
    }

    /// Pixel of the centre of a cell on the table plane.
    pub fn cell_pixel(&self, row: u32, col: u32) -> Option<(f64, f64)> {
        self.grid.cell_center(row, col).and_then(|c| self.project(c))
    }

    /// Pixel of the centre of the top face of a block standing on a cell.
    pub fn block_top_pixel(&self, row: u32, col: u32) -> Option<(f64, f64)> {
        self.grid.cell_center(row, col).and_then(|c| self.project(c + Vec3::Z * self.block_size))
    }

    /// Every cell with its table-plane centre pixel, row-major (for fitting pixel → grid maps).
    pub fn grid_pixel_table(&self) -> Vec<((u32, u32), (f64, f64))> {
        let mut v = Vec::new();
        for r in 1..=self.grid.rows {
            for c in 1..=self.grid.cols {
                if let Some(px) = self.cell_pixel(r, c) {
                    v.push(((r, c), px));
                }
            }
        }
        v
    }

    /// The scene with the layout's blocks.
    pub fn scene_for(&self, layout: &BraboLayout) -> Result<Scene, SimError> {
        layout.validate(&self.grid)?;
        let mut s = self.base.clone();
        let yaw = self.grid.row_dir.y.atan2(self.grid.row_dir.x);
        let mut add = |name: String, tag: &str, cell: (u32, u32), mat: usize| {
            if let Some(c) = self.grid.cell_center(cell.0, cell.1) {
                s.objects.push(Object {
                    name,
                    shape: Shape::Cuboid { half_extents: Vec3::splat(self.block_size * 0.5) },
                    position: c + Vec3::Z * (self.block_size * 0.5),
                    rotation: Quat::from_rotation_z(yaw),
                    material: mat,
                    tag: Some(tag.into()),
                });
            }
        };
        add("start_block".into(), "start", layout.start, self.materials[0]);
        add("goal_block".into(), "goal", layout.goal, self.materials[1]);
        for (i, o) in layout.obstacles.iter().enumerate() {
            add(format!("obstacle_{}", i + 1), "obstacle", *o, self.materials[2]);
        }
        Ok(s)
    }

    /// The camera image of a layout; `seed` keys the noise.
    pub fn render(&self, layout: &BraboLayout, seed: u64) -> Result<RgbImage, SimError> {
        let scene = self.scene_for(layout)?;
        let r = Renderer::new(&scene);
        let settings = RenderSettings { noise_sigma: self.noise_sigma, noise_seed: seed, parallel: true };
        let mut img = r.render_rgb(&self.camera, &self.camera_pose, &settings);
        if self.salt_pepper > 0.0 {
            let thr = (self.salt_pepper.clamp(0.0, 1.0) as f64 * u32::MAX as f64) as u64;
            let key = hash64(seed ^ 0x5a17_9e99_e400_0000);
            for (k, px) in img.data_mut().chunks_exact_mut(3).enumerate() {
                let h = hash64(key ^ k as u64);
                if (h & 0xffff_ffff) < thr {
                    let v = if (h >> 32) & 1 == 0 { 0 } else { 255 };
                    px.copy_from_slice(&[v, v, v]);
                }
            }
        }
        Ok(img)
    }
}
