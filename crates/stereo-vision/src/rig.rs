//! [`StereoRig`]: the whole pipeline — undistort and rectify a (possibly toed-out) calibrated pair,
//! match, and turn disparity into depth, 3-D points and the cell state.

use glam::{DAffine3, DMat3, DVec3};

use crate::bm::{Disparity, StereoBm};
use crate::camera::{Camera, mat3_rows};
use crate::depth::{disparity_to_depth, disparity_to_depth_window, reproject_image_to_3d};
use crate::error::{Result, VisionError};
use crate::image::{Image, check_same_shape};
use crate::rectify::{
    Rectification, RectifyOptions, RemapPlan, RemapTable, Spans, init_undistort_rectify_map, stereo_rectify,
};

/// Rotation taking ROS body axes (x forward, y left, z up) to OpenCV optical axes (x right, y down,
/// z forward): `p_optical = OPTICAL_FROM_ROS · p_ros`.
pub fn optical_from_ros() -> DMat3 {
    mat3_rows([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
}

/// A calibrated stereo pair with precomputed rectification maps.
#[derive(Clone, Debug)]
pub struct StereoRig {
    /// Left (reference) camera.
    pub left: Camera,
    /// Right camera.
    pub right: Camera,
    /// Rectification (R1, R2, P1, P2, Q).
    pub rect: Rectification,
    map_left: RemapTable,
    map_right: RemapTable,
    /// The maps resolved for the cameras' image size (what [`StereoRig::rectify`] runs).
    plan_left: RemapPlan,
    plan_right: RemapPlan,
    /// The plans' [`RemapPlan::source_spans`] (left, right).
    spans: (Spans, Spans),
}

/// A rectified grey pair, ready for matching.
#[derive(Clone, Debug, Default)]
pub struct RectifiedPair {
    /// Rectified left image.
    pub left: Image<u8>,
    /// Rectified right image.
    pub right: Image<u8>,
}

/// Buffers that [`StereoRig::rectify_into`] reuses from frame to frame (the eyes' grey images,
/// converted only where the rectification reads them).
#[derive(Clone, Debug, Default)]
pub struct RectifyScratch {
    grey: [Image<u8>; 2],
}

impl RectifiedPair {
    /// Block-matching disparity of the pair.
    pub fn disparity_bm(&self, bm: &StereoBm) -> Result<Disparity> {
        bm.compute(&self.left, &self.right)
    }
}

impl StereoRig {
    fn with_maps(
        left: Camera,
        right: Camera,
        rect: Rectification,
        map_left: RemapTable,
        map_right: RemapTable,
    ) -> Self {
        let plan_left = RemapPlan::new(&map_left, left.width, left.height);
        let plan_right = RemapPlan::new(&map_right, right.width, right.height);
        let spans = (plan_left.source_spans(), plan_right.source_spans());
        Self { left, right, rect, map_left, map_right, plan_left, plan_right, spans }
    }

    /// The same rig whose rectification ([`StereoRig::rectify`], [`StereoRig::rectify_into`])
    /// computes only the columns `[c0, c1)` of the rectified left image (the others get the
    /// border value 0) and whose [`StereoRig::source_spans`] of the left eye cover only the
    /// pixels those columns read: for a matcher that reads no other left column (see
    /// [`StereoBm::left_columns_read`]). The maps ([`StereoRig::maps`]) stay whole.
    pub fn with_left_columns(&self, columns: (usize, usize)) -> StereoRig {
        let (c0, c1) = columns;
        let mut map = self.map_left.clone();
        let w = map.width;
        for (x, (mx, my)) in map.map_x.iter_mut().zip(map.map_y.iter_mut()).enumerate() {
            let x = x % w;
            if x < c0 || x >= c1 {
                (*mx, *my) = (f32::NAN, f32::NAN); // a border tap
            }
        }
        let plan_left = RemapPlan::new(&map, self.left.width, self.left.height);
        let spans = (plan_left.source_spans(), self.spans.1.clone());
        StereoRig { plan_left, spans, ..self.clone() }
    }

    /// A rig from the relative pose `x_right = r·x_left + t` (OpenCV's `R`, `T`).
    pub fn new(left: Camera, right: Camera, r: DMat3, t: DVec3, opts: &RectifyOptions) -> Result<Self> {
        let rect = stereo_rectify(&left, &right, r, t, opts)?;
        let map_left = init_undistort_rectify_map(&left, rect.r1, rect.p1_3x3(), rect.size)?;
        let map_right = init_undistort_rectify_map(&right, rect.r2, rect.p2_3x3(), rect.size)?;
        Ok(Self::with_maps(left, right, rect, map_left, map_right))
    }

    /// A rig from an existing rectification of the pair (e.g. [`Rectification::reframed`]).
    pub fn from_rectification(left: Camera, right: Camera, rect: Rectification) -> Result<Self> {
        let map_left = init_undistort_rectify_map(&left, rect.r1, rect.p1_3x3(), rect.size)?;
        let map_right = init_undistort_rectify_map(&right, rect.r2, rect.p2_3x3(), rect.size)?;
        Ok(Self::with_maps(left, right, rect, map_left, map_right))
    }

    /// A rig from camera-to-world poses with OpenCV optical axes (x right, y down, z forward).
    pub fn from_poses(
        left: Camera,
        right: Camera,
        world_from_left: DAffine3,
        world_from_right: DAffine3,
        opts: &RectifyOptions,
    ) -> Result<Self> {
        let rel = world_from_right.inverse() * world_from_left;
        Self::new(left, right, rel.matrix3, rel.translation, opts)
    }

    /// Rectified focal length (pixels).
    pub fn focal(&self) -> f64 {
        self.rect.focal()
    }

    /// Baseline length (units of `t`).
    pub fn baseline(&self) -> f64 {
        self.rect.tx().abs()
    }

    /// Undistort-rectify maps (left, right).
    pub fn maps(&self) -> (&RemapTable, &RemapTable) {
        (&self.map_left, &self.map_right)
    }

    /// Per row of each eye's image, the columns `[x0, x1)` that [`StereoRig::rectify`] reads (left,
    /// right; see [`RemapPlan::source_spans`]): pixels outside them do not change the rectified
    /// pair, so a renderer may skip them.
    pub fn source_spans(&self) -> (Spans, Spans) {
        self.spans.clone()
    }

    /// Columns `[x0, x1)` of the rectified images where, along the middle row, both undistort-rectify
    /// maps land inside their source images: the part of the view the two cameras share. For a
    /// toed-out pair this is much narrower than the image (MiRo-like eyes turned 27° outward with a
    /// 62° field of view share only about 8°), so per-column statistics such as the 3-cell state
    /// should be taken over these columns — shrunk by `min_disparity + num_disparities + block/2` on
    /// the left (where the match would fall outside the right view) and `block/2` on the right.
    pub fn common_columns(&self) -> (usize, usize) {
        let (w, h) = self.rect.size;
        let y = h / 2;
        let inside = |m: &RemapTable, cam: &Camera, x: usize| {
            let (mx, my) = (m.map_x[y * w + x], m.map_y[y * w + x]);
            mx >= 0.0 && my >= 0.0 && mx <= cam.width as f32 - 1.0 && my <= cam.height as f32 - 1.0
        };
        let ok: Vec<bool> = (0..w)
            .map(|x| inside(&self.map_left, &self.left, x) && inside(&self.map_right, &self.right, x))
            .collect();
        match (ok.iter().position(|&v| v), ok.iter().rposition(|&v| v)) {
            (Some(a), Some(b)) => (a, b + 1),
            _ => (0, 0),
        }
    }

    /// Rectifies a raw pair (grey or RGB; RGB goes to grey first with OpenCV's weights).
    pub fn rectify(&self, left: &Image<u8>, right: &Image<u8>) -> Result<RectifiedPair> {
        let mut out = RectifiedPair::default();
        self.rectify_into(left, right, &mut RectifyScratch::default(), &mut out)?;
        Ok(out)
    }

    /// As [`StereoRig::rectify`], into `out` (its images reshaped as needed), with the grey
    /// conversion in `scratch`: RGB pixels outside [`StereoRig::source_spans`] are neither
    /// converted nor read (the same bits as [`Image::to_gray`] of the whole image). Repeated
    /// calls with the same buffers allocate nothing.
    pub fn rectify_into(
        &self,
        left: &Image<u8>,
        right: &Image<u8>,
        scratch: &mut RectifyScratch,
        out: &mut RectifiedPair,
    ) -> Result<()> {
        check_same_shape("StereoRig left/right images", left, right)?;
        if left.width() != self.left.width || left.height() != self.left.height {
            return Err(VisionError::param(
                "image size",
                format!("{}x{}", left.width(), left.height()),
                &format!("the cameras' {}x{}", self.left.width, self.left.height),
            ));
        }
        let [gl, gr] = &mut scratch.grey;
        for (img, spans, plan, grey, dst) in [
            (left, &self.spans.0, &self.plan_left, gl, &mut out.left),
            (right, &self.spans.1, &self.plan_right, gr, &mut out.right),
        ] {
            match img.channels() {
                1 => plan.apply_into(img, 0, dst),
                3 => {
                    img.gray_spans_into(spans, grey);
                    plan.apply_into(grey, 0, dst);
                }
                _ => plan.apply_into(&img.to_gray(), 0, dst),
            }
        }
        Ok(())
    }

    /// Rectifies and matches with `bm`.
    pub fn disparity_bm(&self, left: &Image<u8>, right: &Image<u8>, bm: &StereoBm) -> Result<Disparity> {
        self.rectify(left, right)?.disparity_bm(bm)
    }

    /// Depth Z = f·T/d (units of `t`, NaN where invalid) in the rectified left frame.
    pub fn depth(&self, disp: &Disparity) -> Image<f32> {
        disparity_to_depth(disp, self.focal(), self.baseline())
    }

    /// [`StereoRig::depth`] of only the columns `[u0, u1)` and rows `[v0, v1)` (a
    /// `(u1 − u0) × (v1 − v0)` image, the same values as that window of the whole depth image).
    ///
    /// # Errors
    /// If the window is empty or does not lie inside the disparity map.
    pub fn depth_window(
        &self,
        disp: &Disparity,
        columns: (usize, usize),
        rows: (usize, usize),
    ) -> Result<Image<f32>> {
        disparity_to_depth_window(disp, self.focal(), self.baseline(), columns, rows)
    }

    /// 3-D points (3 channels, NaN where invalid) in the rectified left camera frame; multiply by
    /// `rect.r1ᵀ` for the original left camera frame.
    pub fn points(&self, disp: &Disparity) -> Image<f32> {
        reproject_image_to_3d(disp, &self.rect.q)
    }
}

/// A calibrated rig as stored on disk (JSON): both cameras and the relative pose
/// `x_right = r·x_left + t` (OpenCV's `R`, `T`; `t` in metres). [`StereoRig::from_file`] reads it;
/// the `calibrate` example writes it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigFile {
    /// Left (reference) camera.
    pub left: Camera,
    /// Right camera.
    pub right: Camera,
    /// Rotation, row-major.
    pub r: [[f64; 3]; 3],
    /// Translation (metres).
    pub t: [f64; 3],
}

impl RigFile {
    /// Checks the contents: valid cameras of one size, `r` a rotation (orthonormal to 1e-6,
    /// determinant +1), `t` finite and non-zero.
    pub fn validate(&self) -> Result<()> {
        for (name, c) in [("left", &self.left), ("right", &self.right)] {
            Camera::new(c.k, c.dist, c.width, c.height)
                .map_err(|e| VisionError::param(&format!("{name} camera"), e, "a valid camera"))?;
        }
        if (self.left.width, self.left.height) != (self.right.width, self.right.height) {
            return Err(VisionError::param(
                "right camera size",
                format!("{}x{}", self.right.width, self.right.height),
                &format!("the left camera's {}x{}", self.left.width, self.left.height),
            ));
        }
        let r = mat3_rows(self.r);
        let err =
            (r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().map(|v| v.abs()).fold(0.0, f64::max);
        if !(err < 1e-6 && r.determinant() > 0.0) {
            return Err(VisionError::param("r", format!("{:?}", self.r), "a rotation matrix (row-major)"));
        }
        let t = DVec3::from_array(self.t);
        if !(t.is_finite() && t.length() > 0.0) {
            return Err(VisionError::param("t", format!("{:?}", self.t), "a finite non-zero translation"));
        }
        Ok(())
    }

    /// Reads and validates a rig file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| VisionError::Io { path: path.to_path_buf(), source })?;
        let rig: RigFile = serde_json::from_str(&text)
            .map_err(|e| VisionError::param(&path.display().to_string(), e, "a rig JSON file"))?;
        rig.validate().map_err(|e| VisionError::param(&path.display().to_string(), e, "a valid rig"))?;
        Ok(rig)
    }

    /// Writes the rig as pretty JSON, atomically (a temporary file beside `path`, then a rename).
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        let path = path.as_ref();
        let io = |source| VisionError::Io { path: path.to_path_buf(), source };
        let text = serde_json::to_string_pretty(self).map_err(|e| io(std::io::Error::other(e)))?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
        let res = std::fs::write(&tmp, text + "\n").and_then(|_| std::fs::rename(&tmp, path));
        if res.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        res.map_err(io)
    }

    /// The same rig with both cameras resampled to `width` × `height` ([`Camera::scaled`]): a
    /// calibration at one resolution carried to another.
    pub fn scaled(&self, width: usize, height: usize) -> Result<Self> {
        Ok(Self { left: self.left.scaled(width, height)?, right: self.right.scaled(width, height)?, ..*self })
    }

    /// The rig's cameras and pose as a [`StereoRig`] (rectification maps built with `opts`).
    pub fn to_rig(&self, opts: &RectifyOptions) -> Result<StereoRig> {
        self.validate()?;
        StereoRig::new(self.left, self.right, mat3_rows(self.r), DVec3::from_array(self.t), opts)
    }
}

impl StereoRig {
    /// A rig from a [`RigFile`] on disk.
    pub fn from_file(path: impl AsRef<std::path::Path>, opts: &RectifyOptions) -> Result<Self> {
        RigFile::load(path)?.to_rig(opts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bm::StereoBmParams;
    use crate::camera::{Distortion, Intrinsics};

    /// A toed-out, distorted pair (MiRo-like) whose rectified images reach past the sources.
    fn rig() -> StereoRig {
        let cam = Camera::new(
            Intrinsics::from_hfov(96, 64, 100.0).unwrap(),
            Distortion { k1: -0.05, k2: 0.01, p1: 0.0005, p2: -0.0003, k3: 0.0 },
            96,
            64,
        )
        .unwrap();
        let r = DMat3::from_rotation_y(0.3);
        StereoRig::new(cam, cam, r, DVec3::new(-0.08, 0.002, 0.001), &RectifyOptions::default()).unwrap()
    }

    fn image(w: usize, h: usize, c: usize, mut seed: u64) -> Image<u8> {
        // smooth texture with noise, so the matcher finds something
        let data = (0..w * h * c)
            .map(|i| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                let (x, y) = ((i / c) % w, i / c / w);
                (((x * 7 + y * 3) % 64) as u64 * 3 + seed % 40) as u8
            })
            .collect();
        Image::from_vec(w, h, c, data).unwrap()
    }

    /// [`StereoRig::rectify_into`] with reused buffers gives the bits of the plans applied to the
    /// whole grey images, for RGB and grey pairs, also after a frame of other content.
    #[test]
    fn rectify_into_is_the_remap_of_the_whole_grey_images() {
        let rig = rig();
        let (mut scratch, mut out) = (RectifyScratch::default(), RectifiedPair::default());
        for (k, c) in [3usize, 3, 1, 3].into_iter().enumerate() {
            let (l, r) = (image(96, 64, c, 11 + k as u64), image(96, 64, c, 99 + k as u64));
            rig.rectify_into(&l, &r, &mut scratch, &mut out).unwrap();
            let want_l = rig.plan_left.apply(&l.to_gray(), 0);
            let want_r = rig.plan_right.apply(&r.to_gray(), 0);
            assert_eq!(out.left, want_l, "frame {k}");
            assert_eq!(out.right, want_r, "frame {k}");
            let fresh = rig.rectify(&l, &r).unwrap();
            assert_eq!((fresh.left, fresh.right), (want_l, want_r), "frame {k}");
        }
        let wrong = image(95, 64, 3, 1);
        assert!(rig.rectify_into(&wrong, &wrong, &mut scratch, &mut out).is_err());
    }

    /// A rig restricted to some left columns rectifies those columns as the whole rig does (0
    /// elsewhere), the right image as before, and reads a part of the left eye's pixels.
    #[test]
    fn left_columns_rectify_as_the_whole_rig() {
        let rig = rig();
        let (w, _) = rig.rect.size;
        for (k, cols) in [(10usize, w), (0, w - 7), (w / 3, 2 * w / 3), (0, w)].into_iter().enumerate() {
            let part = rig.with_left_columns(cols);
            let (l, r) = (image(96, 64, 3, 21 + k as u64), image(96, 64, 3, 31 + k as u64));
            let (whole, cut) = (rig.rectify(&l, &r).unwrap(), part.rectify(&l, &r).unwrap());
            assert_eq!(cut.right, whole.right, "{cols:?}");
            for y in 0..whole.left.height() {
                for x in 0..w {
                    let want = if (cols.0..cols.1).contains(&x) { whole.left.row(y)[x] } else { 0 };
                    assert_eq!(cut.left.row(y)[x], want, "{cols:?} at ({x}, {y})");
                }
            }
            let (sw, sp) = (rig.source_spans(), part.source_spans());
            assert_eq!(sp.1, sw.1);
            let count = |s: &Spans| s.iter().map(|&(a, b)| (b - a) as usize).sum::<usize>();
            for (a, b) in sp.0.iter().zip(&sw.0) {
                assert!(a.0 >= a.1 || (a.0 >= b.0 && a.1 <= b.1), "{cols:?}: span {a:?} outside {b:?}");
            }
            if cols == (0, w) {
                assert_eq!(sp.0, sw.0);
            } else {
                assert!(count(&sp.0) < count(&sw.0), "{cols:?}");
            }
            assert_eq!(part.maps().0, rig.maps().0);
        }
    }

    /// The depth window holds the whole depth image's values of its pixels (NaN where it is).
    #[test]
    fn depth_window_is_the_window_of_the_depth_image() {
        let rig = rig();
        let (l, r) = (image(96, 64, 1, 5), image(96, 64, 1, 6));
        let bm = StereoBm::new(StereoBmParams { num_disparities: 16, block_size: 7, ..Default::default() });
        let disp = rig.disparity_bm(&l, &r, &bm).unwrap();
        let full = rig.depth(&disp);
        let (w, h) = full.size();
        let mut finite = 0;
        for (cols, rows) in [((0, w), (0, h)), ((3, w - 5), (2, h - 1)), ((w - 1, w), (0, 1))] {
            let win = rig.depth_window(&disp, cols, rows).unwrap();
            assert_eq!(win.size(), (cols.1 - cols.0, rows.1 - rows.0));
            for y in 0..win.height() {
                for x in 0..win.width() {
                    let (a, b) = (win.get(x, y, 0), full.get(x + cols.0, y + rows.0, 0));
                    assert_eq!(a.to_bits(), b.to_bits(), "({x}, {y}) in {cols:?} x {rows:?}");
                    finite += a.is_finite() as usize;
                }
            }
        }
        assert!(finite > 0, "no valid depth: the test checks only NaN");
        for (cols, rows) in [((3, 3), (0, h)), ((0, w + 1), (0, h)), ((0, w), (5, h + 1))] {
            assert!(rig.depth_window(&disp, cols, rows).is_err(), "{cols:?} x {rows:?}");
        }
    }
}
