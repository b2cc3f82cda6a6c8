//! Homogeneous pixel → world fits: `T = P0·P⁺` (least squares over point correspondences, as the
//! BRABO study's eq. A7; affine), a plane-to-plane homography for tilted cameras, and their
//! application.

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::error::{Result, VisionError};

/// Which map [`PixelToWorld::fit_model`] estimates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitModel {
    /// Eq. A7's `T = P0·P⁺` ([`PixelToWorld::fit`]): its last row comes out `[0 0 1]`, so the map
    /// is affine — right for a camera looking straight down at the plane.
    Affine,
    /// A plane-to-plane homography (8 degrees of freedom, `t22 = 1`,
    /// [`PixelToWorld::fit_homography`]) — what a tilted pinhole camera needs.
    Projective,
}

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
        let n = check_pairs(pixels, world, 3, "a fit")?;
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

    /// Fits `model` to the correspondences (see [`FitModel`]).
    pub fn fit_model(pixels: &[DVec2], world: &[DVec2], model: FitModel) -> Result<Self> {
        match model {
            FitModel::Affine => Self::fit(pixels, world),
            FitModel::Projective => Self::fit_homography(pixels, world),
        }
    }

    /// Least-squares homography (direct linear transform with `t22 = 1`): both point sets are
    /// Hartley-normalised (centroid at 0, mean distance √2), then
    /// `x·(t20 u + t21 v + 1) = t00 u + t01 v + t02` and the same for `y` are solved for the 8
    /// unknowns by column-pivoted QR, and the normalisation is undone. The result is scaled to
    /// `t22 = 1`. Needs at least 4 correspondences, not all collinear.
    pub fn fit_homography(pixels: &[DVec2], world: &[DVec2]) -> Result<Self> {
        let n = check_pairs(pixels, world, 4, "a homography")?;
        let np = Normalisation::of(pixels, "pixels")?;
        let nw = Normalisation::of(world, "world points")?;
        let mut a = Mat::<f64>::zeros(2 * n, 8);
        let mut b = Mat::<f64>::zeros(2 * n, 1);
        for (k, (p, w)) in pixels.iter().zip(world).enumerate() {
            let (u, v) = np.apply(*p);
            let (x, y) = nw.apply(*w);
            for (r, row, rhs) in [
                (2 * k, [u, v, 1.0, 0.0, 0.0, 0.0, -x * u, -x * v], x),
                (2 * k + 1, [0.0, 0.0, 0.0, u, v, 1.0, -y * u, -y * v], y),
            ] {
                for (j, c) in row.into_iter().enumerate() {
                    a[(r, j)] = c;
                }
                b[(r, 0)] = rhs;
            }
        }
        let sv = a.singular_values().map_err(|e| VisionError::Degenerate(format!("SVD failed: {e:?}")))?;
        let max = sv.iter().cloned().fold(0.0, f64::max);
        let min = sv.iter().cloned().fold(f64::INFINITY, f64::min);
        if max.is_nan() || max <= 0.0 || min <= 1e-9 * max {
            return Err(VisionError::Degenerate(
                "the correspondences do not determine a homography (collinear points?)".into(),
            ));
        }
        let h = a.col_piv_qr().solve_lstsq(&b);
        let hn = [
            [h[(0, 0)], h[(1, 0)], h[(2, 0)]],
            [h[(3, 0)], h[(4, 0)], h[(5, 0)]],
            [h[(6, 0)], h[(7, 0)], 1.0],
        ];
        // T = Nw⁻¹ · Hn · Np
        let t = mul3(&mul3(&nw.inverse(), &hn), &np.matrix());
        let s = t[2][2];
        if !(s.abs() > 1e-300 && s.is_finite()) {
            return Err(VisionError::Degenerate(
                "the fitted homography maps the pixel origin to infinity".into(),
            ));
        }
        Ok(Self { t: t.map(|row| row.map(|v| v / s)) })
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

/// Checks that `pixels` and `world` pair up, number at least `min` and are finite; returns their count.
fn check_pairs(pixels: &[DVec2], world: &[DVec2], min: usize, what: &str) -> Result<usize> {
    if pixels.len() != world.len() {
        return Err(VisionError::param(
            "world.len()",
            world.len(),
            &format!("equal to pixels.len() = {}", pixels.len()),
        ));
    }
    let n = pixels.len();
    if n < min {
        return Err(VisionError::Degenerate(format!("{n} correspondences; {what} needs at least {min}")));
    }
    if pixels.iter().chain(world).any(|p| !p.is_finite()) {
        return Err(VisionError::param("points", "non-finite", "finite coordinates"));
    }
    Ok(n)
}

/// Hartley normalisation `q = k·(p − c)`: centroid at the origin, mean distance √2.
struct Normalisation {
    c: DVec2,
    k: f64,
}

impl Normalisation {
    fn of(points: &[DVec2], name: &str) -> Result<Self> {
        let c = points.iter().copied().sum::<DVec2>() / points.len() as f64;
        let md = points.iter().map(|p| p.distance(c)).sum::<f64>() / points.len() as f64;
        if !(md > 0.0 && md.is_finite()) {
            return Err(VisionError::Degenerate(format!("the {name} all coincide")));
        }
        Ok(Self { c, k: std::f64::consts::SQRT_2 / md })
    }
    fn apply(&self, p: DVec2) -> (f64, f64) {
        let q = (p - self.c) * self.k;
        (q.x, q.y)
    }
    fn matrix(&self) -> [[f64; 3]; 3] {
        [[self.k, 0.0, -self.k * self.c.x], [0.0, self.k, -self.k * self.c.y], [0.0, 0.0, 1.0]]
    }
    fn inverse(&self) -> [[f64; 3]; 3] {
        [[1.0 / self.k, 0.0, self.c.x], [0.0, 1.0 / self.k, self.c.y], [0.0, 0.0, 1.0]]
    }
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|l| a[i][l] * b[l][j]).sum();
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply_t(t: &[[f64; 3]; 3], p: DVec2) -> DVec2 {
        PixelToWorld { t: *t }.apply(p)
    }

    fn pixels() -> Vec<DVec2> {
        [(10.0, 20.0), (300.0, 40.0), (100.0, 400.0), (500.0, 300.0), (250.0, 200.0), (620.0, 30.0)]
            .map(|(u, v)| DVec2::new(u, v))
            .to_vec()
    }

    #[test]
    fn homography_is_recovered_exactly_from_noiseless_points() {
        let truth = [[0.01, 0.002, -0.5], [-0.003, 0.02, 1.5], [2e-4, -1e-4, 1.0]];
        let px = pixels();
        let world: Vec<DVec2> = px.iter().map(|p| apply_t(&truth, *p)).collect();
        for n in [4, px.len()] {
            let fit = PixelToWorld::fit_homography(&px[..n], &world[..n]).unwrap();
            for (fr, tr) in fit.t.iter().zip(&truth) {
                for (f, t) in fr.iter().zip(tr) {
                    assert!((f - t).abs() < 1e-12 * t.abs().max(1.0), "{n} points: {:?}", fit.t);
                }
            }
        }
    }

    #[test]
    fn affine_data_gives_the_same_map_with_both_models() {
        let truth = [[0.01, 0.002, -0.5], [-0.003, 0.02, 1.5], [0.0, 0.0, 1.0]];
        let px = pixels();
        let world: Vec<DVec2> = px.iter().map(|p| apply_t(&truth, *p)).collect();
        for model in [FitModel::Affine, FitModel::Projective] {
            let fit = PixelToWorld::fit_model(&px, &world, model).unwrap();
            for (fr, tr) in fit.t.iter().zip(&truth) {
                for (f, t) in fr.iter().zip(tr) {
                    assert!((f - t).abs() < 1e-12, "{model:?}: {:?}", fit.t);
                }
            }
        }
        // ...while the affine model cannot represent a projective map.
        let proj = [[0.01, 0.002, -0.5], [-0.003, 0.02, 1.5], [2e-4, -1e-4, 1.0]];
        let world: Vec<DVec2> = px.iter().map(|p| apply_t(&proj, *p)).collect();
        let a = PixelToWorld::fit(&px, &world).unwrap();
        assert!(px.iter().zip(&world).any(|(p, w)| a.apply(*p).distance(*w) > 1e-3));
    }

    #[test]
    fn homography_refuses_too_few_collinear_or_mismatched_points() {
        let px = pixels();
        let world = px.clone();
        assert!(matches!(
            PixelToWorld::fit_homography(&px[..3], &world[..3]),
            Err(VisionError::Degenerate(_))
        ));
        let line: Vec<DVec2> = (0..6).map(|i| DVec2::new(i as f64, 2.0 * i as f64)).collect();
        assert!(matches!(PixelToWorld::fit_homography(&line, &world), Err(VisionError::Degenerate(_))));
        let same = vec![DVec2::ONE; 6];
        assert!(matches!(PixelToWorld::fit_homography(&same, &world), Err(VisionError::Degenerate(_))));
        assert!(PixelToWorld::fit_homography(&px, &world[..5]).is_err());
        let mut bad = px.clone();
        bad[2].x = f64::NAN;
        assert!(PixelToWorld::fit_homography(&bad, &world).is_err());
    }
}
