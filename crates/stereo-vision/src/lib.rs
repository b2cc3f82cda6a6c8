//! Camera models, rectification, stereo matching and colour segmentation.
//!
//! - [`image`]: owned u8/u16/i16/f32 images, PNG and PFM (Middlebury) I/O.
//! - [`camera`]: pinhole + Brown–Conrady cameras; project, unproject, undistort.
//! - [`rectify`]: Bouguet rectification (OpenCV `stereoRectify`), undistort-rectify maps, remap.
//! - [`bm`]: block matching with OpenCV StereoBM's semantics.
//! - [`postfilter`]: speckle filter and left–right consistency check.
//! - [`depth`]: disparity → depth / 3-D points, and the MiRo 3-cell state.
//! - [`sgbm`]: semi-global matching with OpenCV StereoSGBM's semantics (5-path, 8-path, 3-way).
//! - [`colour`]: HSV, channel subtraction, median, thresholds, connected components.
//! - [`fit`]: homogeneous pixel → world least-squares fit.
//! - [`calib`]: chessboard corners, Zhang's single-camera calibration, stereo calibration, and a
//!   synthetic board renderer with known cameras.
//! - [`rig`]: [`rig::StereoRig`], the whole undistort → rectify → match → depth pipeline.

pub mod bm;
pub mod calib;
pub mod camera;
pub mod colour;
pub mod depth;
pub mod error;
pub mod fit;
pub mod image;
#[cfg(target_arch = "x86_64")]
mod lanes;
pub mod postfilter;
pub mod rectify;
pub mod rig;
pub mod sgbm;
#[cfg(test)]
mod test_rng;

pub use bm::{Disparity, StereoBm, StereoBmParams};
pub use camera::{Camera, Distortion, Intrinsics};
pub use error::{Result, VisionError};
pub use image::{
    Image, ImageF32, ImageU8, ImageU16, read_pfm, read_png_u8, read_png_u16, write_pfm, write_png_u8,
    write_png_u16,
};
pub use rectify::{
    Rectification, RectifyOptions, RemapPlan, RemapTable, Spans, init_undistort_rectify_map, remap,
    stereo_rectify,
};
pub use rig::{RectifiedPair, RigFile, StereoRig};
