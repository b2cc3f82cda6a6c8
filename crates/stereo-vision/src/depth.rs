//! Disparity → depth (Z = f·T/d) and 3-D points, and the MiRo study's 3-cell depth state
//! (`docs/studies/q-vs-dqn.md`: mean distance per column cell, quantised 140…440 cm in steps of 5).

use serde::{Deserialize, Serialize};

use crate::bm::Disparity;
use crate::error::{Result, VisionError};
use crate::image::Image;

/// Depth Z = `focal`·`baseline`/d for every valid pixel with d > 0 (units of `baseline`);
/// invalid pixels and d ≤ 0 are NaN.
pub fn disparity_to_depth(disp: &Disparity, focal: f64, baseline: f64) -> Image<f32> {
    let fb = (focal * baseline.abs()) as f32;
    let inv = disp.invalid_value();
    let data = disp.data.iter().map(|&v| depth_of(v, inv, fb)).collect();
    Image::from_vec(disp.width, disp.height, 1, data).expect("consistent size")
}

/// Z of one fixed-point disparity `v` (NaN when `inv` or ≤ 0), `fb` = focal·baseline.
#[inline(always)]
fn depth_of(v: i16, inv: i16, fb: f32) -> f32 {
    if v == inv || v <= 0 { f32::NAN } else { fb * 16.0 / v as f32 }
}

/// [`disparity_to_depth`] of only the columns `[u0, u1)` and rows `[v0, v1)`: a
/// `(u1 − u0) × (v1 − v0)` image with that window's values of the whole depth image.
///
/// # Errors
/// If the window is empty or does not lie inside `disp`.
pub fn disparity_to_depth_window(
    disp: &Disparity,
    focal: f64,
    baseline: f64,
    (u0, u1): (usize, usize),
    (v0, v1): (usize, usize),
) -> Result<Image<f32>> {
    if u0 >= u1 || v0 >= v1 || u1 > disp.width || v1 > disp.height {
        return Err(VisionError::param(
            "depth window",
            format!("[{u0}, {u1}) x [{v0}, {v1})"),
            &format!("a non-empty window inside {}x{}", disp.width, disp.height),
        ));
    }
    let fb = (focal * baseline.abs()) as f32;
    let inv = disp.invalid_value();
    let mut data = Vec::with_capacity((u1 - u0) * (v1 - v0));
    for y in v0..v1 {
        let row = &disp.data[y * disp.width + u0..y * disp.width + u1];
        data.extend(row.iter().map(|&v| depth_of(v, inv, fb)));
    }
    Image::from_vec(u1 - u0, v1 - v0, 1, data)
}

/// OpenCV's `reprojectImageTo3D`: `[X Y Z W]ᵀ = Q·[x y d 1]ᵀ`, point = (X, Y, Z)/W, as a 3-channel
/// image in the rectified left camera's frame. Invalid pixels (and W ≈ 0) are NaN.
pub fn reproject_image_to_3d(disp: &Disparity, q: &[[f64; 4]; 4]) -> Image<f32> {
    let (w, h) = (disp.width, disp.height);
    let mut out = Image::<f32>::filled(w, h, 3, f32::NAN);
    let inv = disp.invalid_value();
    for y in 0..h {
        for x in 0..w {
            let v = disp.data[y * w + x];
            if v == inv {
                continue;
            }
            let d = v as f64 / 16.0;
            let p = [x as f64, y as f64, d, 1.0];
            let r: Vec<f64> = (0..4).map(|i| (0..4).map(|j| q[i][j] * p[j]).sum()).collect();
            if r[3].abs() < 1e-12 {
                continue;
            }
            for c in 0..3 {
                out.set(x, y, c, (r[c] / r[3]) as f32);
            }
        }
    }
    out
}

/// What a cell with no valid pixel counts as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EmptyCell {
    /// The nearest bin (conservative: no valid disparity usually means too close or textureless).
    Nearest,
    /// The farthest bin.
    Farthest,
}

/// The column-cell depth state of the MiRo study: the image is split into `cells` equal column
/// strips (integer boundaries `i·W/cells`), the mean depth over valid (finite, > 0) pixels of each
/// strip is taken in centimetres and quantised into `bins` bins of `step_cm` starting at `min_cm`;
/// values outside clamp into the end bins. Defaults: 3 cells, 140 cm, 5 cm, 60 bins → 216 000 states.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellQuantiser {
    /// Number of column cells.
    pub cells: usize,
    /// Lower edge of the first bin (cm).
    pub min_cm: f64,
    /// Bin width (cm).
    pub step_cm: f64,
    /// Bins per cell.
    pub bins: usize,
    /// Policy for cells without valid pixels.
    pub empty: EmptyCell,
}

impl Default for CellQuantiser {
    fn default() -> Self {
        Self { cells: 3, min_cm: 140.0, step_cm: 5.0, bins: 60, empty: EmptyCell::Nearest }
    }
}

/// Result of [`CellQuantiser::state`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellState {
    /// Mean depth per cell in metres (`None`: no valid pixel).
    pub mean_m: Vec<Option<f64>>,
    /// Bin per cell.
    pub bins: Vec<usize>,
    /// Mixed-radix state index, cell 0 (leftmost) most significant: Σ binᵢ·bins^(cells−1−i).
    pub index: usize,
}

impl CellQuantiser {
    /// Number of states (`bins^cells`).
    pub fn num_states(&self) -> usize {
        self.bins.pow(self.cells as u32)
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<()> {
        if self.cells == 0 {
            return Err(VisionError::param("cells", self.cells, "at least 1"));
        }
        if self.bins == 0 {
            return Err(VisionError::param("bins", self.bins, "at least 1"));
        }
        if !(self.step_cm > 0.0 && self.step_cm.is_finite()) {
            return Err(VisionError::param("step_cm", self.step_cm, "positive"));
        }
        Ok(())
    }

    /// The bin of a distance in centimetres (clamped into 0..bins).
    pub fn bin(&self, cm: f64) -> usize {
        let b = ((cm - self.min_cm) / self.step_cm).floor();
        if b.is_nan() || b < 0.0 { 0 } else { (b as usize).min(self.bins - 1) }
    }

    /// Mean depth (metres) of the valid pixels of each column cell of `depth_m`.
    pub fn cell_means(&self, depth_m: &Image<f32>) -> Result<Vec<Option<f64>>> {
        self.validate()?;
        let (w, h) = depth_m.size();
        if depth_m.channels() != 1 {
            return Err(VisionError::param("depth channels", depth_m.channels(), "1"));
        }
        if w < self.cells {
            return Err(VisionError::param("depth width", w, &format!("at least {} (cells)", self.cells)));
        }
        let mut sums = vec![(0f64, 0usize); self.cells];
        for y in 0..h {
            let row = depth_m.row(y);
            for (c, s) in sums.iter_mut().enumerate() {
                let (a, b) = (c * w / self.cells, (c + 1) * w / self.cells);
                for &v in &row[a..b] {
                    if v.is_finite() && v > 0.0 {
                        s.0 += v as f64;
                        s.1 += 1;
                    }
                }
            }
        }
        Ok(sums.into_iter().map(|(s, n)| (n > 0).then(|| s / n as f64)).collect())
    }

    /// The quantised state of per-cell mean depths (metres).
    pub fn state_from_means(&self, mean_m: Vec<Option<f64>>) -> Result<CellState> {
        self.validate()?;
        if mean_m.len() != self.cells {
            return Err(VisionError::param("mean_m.len()", mean_m.len(), &format!("{} (cells)", self.cells)));
        }
        let bins: Vec<usize> = mean_m
            .iter()
            .map(|m| match m {
                Some(v) => self.bin(v * 100.0),
                None => match self.empty {
                    EmptyCell::Nearest => 0,
                    EmptyCell::Farthest => self.bins - 1,
                },
            })
            .collect();
        let index = bins.iter().fold(0usize, |acc, &b| acc * self.bins + b);
        Ok(CellState { mean_m, bins, index })
    }

    /// The quantised state of a depth map in metres (NaN/inf/≤ 0 pixels are ignored).
    pub fn state(&self, depth_m: &Image<f32>) -> Result<CellState> {
        let means = self.cell_means(depth_m)?;
        self.state_from_means(means)
    }

    /// The state over columns `[x0, x1)` only (e.g. [`crate::rig::StereoRig::common_columns`]).
    pub fn state_in_columns(&self, depth_m: &Image<f32>, x0: usize, x1: usize) -> Result<CellState> {
        if x0 >= x1 || x1 > depth_m.width() {
            return Err(VisionError::param(
                "columns",
                format!("{x0}..{x1}"),
                &format!("a non-empty range within 0..{}", depth_m.width()),
            ));
        }
        let (w, h) = (x1 - x0, depth_m.height());
        let mut sub = Image::<f32>::new(w, h, 1);
        for y in 0..h {
            sub.row_mut(y).copy_from_slice(&depth_m.row(y)[x0..x1]);
        }
        self.state(&sub)
    }
}
