//! Homogeneous pixel → world fit `T = P0·P⁺` (least squares over point correspondences, as the
//! BRABO study's eq. A7) and its application.

use faer::Mat;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::error::{Result, VisionError};

/// A 3×3 homogeneous map from pixels to world (or grid) coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PixelToWorld {
    /// Row-major 3×3 matrix.
    pub t: [[f64; 3]; 3],
}

impl PixelToWorld {
    /// Least-squares fit `T = P0·P⁺` with P = [u v 1]ᵀ columns (pixels) and P0 = [x y 1]ᵀ columns
    /// (world). Needs at least 3 correspondences that are not collinear in either set.
    pub fn fit(pixels: &[DVec2], world: &[DVec2]) -> Result<Self> {
        if pixels.len() != world.len() {
            return Err(VisionError::param(
                "world.len()",
                world.len(),
                &format!("equal to pixels.len() = {}", pixels.len()),
            ));
        }
        let n = pixels.len();
        if n < 3 {
            return Err(VisionError::Degenerate(format!("{n} correspondences; at least 3 are needed")));
        }
        if pixels.iter().chain(world).any(|p| !p.is_finite()) {
            return Err(VisionError::param("points", "non-finite", "finite coordinates"));
        }
        let p = Mat::<f64>::from_fn(3, n, |i, j| match i {
            0 => pixels[j].x,
            1 => pixels[j].y,
            _ => 1.0,
        });
        let p0 = Mat::<f64>::from_fn(3, n, |i, j| match i {
            0 => world[j].x,
            1 => world[j].y,
            _ => 1.0,
        });
        for (name, m) in [("pixels", &p), ("world points", &p0)] {
            // Rank 3 ⇔ not all collinear. Scale-aware tolerance on the singular values.
            let sv =
                m.singular_values().map_err(|e| VisionError::Degenerate(format!("SVD failed: {e:?}")))?;
            let max = sv.iter().cloned().fold(0.0, f64::max);
            let min = sv.iter().cloned().fold(f64::INFINITY, f64::min);
            if max.is_nan() || max <= 0.0 || min <= 1e-9 * max {
                return Err(VisionError::Degenerate(format!("the {name} are collinear (rank < 3)")));
            }
        }
        let pinv =
            p.thin_svd().map_err(|e| VisionError::Degenerate(format!("SVD failed: {e:?}")))?.pseudoinverse();
        let t = &p0 * &pinv;
        let mut out = [[0.0; 3]; 3];
        for (i, row) in out.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = t[(i, j)];
            }
        }
        Ok(Self { t: out })
    }

    /// Maps a pixel: `[x y w]ᵀ = T·[u v 1]ᵀ`, returns (x/w, y/w).
    pub fn apply(&self, px: DVec2) -> DVec2 {
        let t = &self.t;
        let x = t[0][0] * px.x + t[0][1] * px.y + t[0][2];
        let y = t[1][0] * px.x + t[1][1] * px.y + t[1][2];
        let w = t[2][0] * px.x + t[2][1] * px.y + t[2][2];
        DVec2::new(x / w, y / w)
    }
}
