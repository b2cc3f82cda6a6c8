//! Shared helpers for the integration tests: fixture paths, OpenCV outputs, bad-2 metrics.

#![allow(dead_code)]

use serde_json::Value;
use stereo_vision::bm::Disparity;
use stereo_vision::image::{Image, read_pfm, read_png_u8, read_png_u16};

pub fn scene_dir() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/scenes").to_string()
}

pub fn results() -> Value {
    let p = format!("{}/opencv_results.json", scene_dir());
    serde_json::from_str(&std::fs::read_to_string(p).expect("read results")).expect("parse results")
}

pub fn scene(name: &str) -> (Image<u8>, Image<u8>, Image<f32>) {
    let d = scene_dir();
    (
        read_png_u8(format!("{d}/{name}_left.png")).expect("left"),
        read_png_u8(format!("{d}/{name}_right.png")).expect("right"),
        read_pfm(format!("{d}/{name}_gt.pfm")).expect("gt"),
    )
}

/// OpenCV's CV_16S disparity stored as a 16-bit PNG of value + 32768.
pub fn opencv_disp(file: &str, min_disparity: i32) -> Disparity {
    let img = read_png_u16(format!("{}/{file}", scene_dir())).expect("opencv disparity");
    Disparity {
        width: img.width(),
        height: img.height(),
        data: img.data().iter().map(|&v| (v as i32 - 32768) as i16).collect(),
        min_disparity,
    }
}

pub struct Agreement {
    pub both_valid: usize,
    pub within_1px: usize,
    pub exact: usize,
    pub only_ours: usize,
    pub only_theirs: usize,
}

pub fn agreement(ours: &Disparity, theirs: &Disparity) -> Agreement {
    let (io, it) = (ours.invalid_value(), theirs.invalid_value());
    let mut a = Agreement { both_valid: 0, within_1px: 0, exact: 0, only_ours: 0, only_theirs: 0 };
    for (&o, &t) in ours.data.iter().zip(&theirs.data) {
        match (o != io, t != it) {
            (true, true) => {
                a.both_valid += 1;
                let d = (o as i32 - t as i32).abs();
                a.within_1px += (d <= 16) as usize;
                a.exact += (d == 0) as usize;
            }
            (true, false) => a.only_ours += 1,
            (false, true) => a.only_theirs += 1,
            _ => {}
        }
    }
    a
}

/// Bad-2 rate over `region` (non-occluded ground truth inside the matcher's valid area): a pixel is
/// bad when invalid or more than 2 px from the truth. Same definition as the generator script.
pub fn bad2(disp: &Disparity, gt: &Image<f32>, region: impl Fn(usize, usize) -> bool) -> (f64, f64) {
    let (mut n, mut bad, mut valid) = (0usize, 0usize, 0usize);
    for y in 0..disp.height {
        for x in 0..disp.width {
            let g = gt.get(x, y, 0);
            if !g.is_finite() || !region(x, y) {
                continue;
            }
            n += 1;
            match disp.get(x, y) {
                Some(d) => {
                    valid += 1;
                    bad += ((d - g).abs() > 2.0) as usize;
                }
                None => bad += 1,
            }
        }
    }
    (bad as f64 / n as f64, valid as f64 / n as f64)
}

pub fn geti(v: &Value, key: &str, default: i64) -> i32 {
    v.get(key).and_then(|x| x.as_i64()).unwrap_or(default) as i32
}
