//! StereoSGBM against OpenCV 5.1 on the synthetic scenes (`tools/gen_stereo_scenes.py` stored
//! OpenCV's outputs and bad-2 figures).

mod common;

use common::*;
use stereo_vision::sgbm::{SgbmMode, StereoSgbm, StereoSgbmParams};

fn params(p: &serde_json::Value) -> StereoSgbmParams {
    let mode = match geti(p, "mode", 0) {
        0 => SgbmMode::Sgbm,
        1 => SgbmMode::Hh,
        2 => SgbmMode::ThreeWay,
        m => panic!("mode {m} not covered"),
    };
    StereoSgbmParams {
        min_disparity: geti(p, "minDisparity", 0),
        num_disparities: geti(p, "numDisparities", 16),
        block_size: geti(p, "blockSize", 3),
        p1: geti(p, "P1", 0),
        p2: geti(p, "P2", 0),
        disp12_max_diff: geti(p, "disp12MaxDiff", 0),
        pre_filter_cap: geti(p, "preFilterCap", 0),
        uniqueness_ratio: geti(p, "uniquenessRatio", 0),
        speckle_window_size: geti(p, "speckleWindowSize", 0),
        speckle_range: geti(p, "speckleRange", 0),
        mode,
    }
}

#[test]
fn sgbm_agrees_with_opencv_and_is_as_accurate() {
    let res = results();
    let cases = res["sgbm_cases"].as_object().expect("sgbm cases");
    for scene_name in ["step", "slanted", "stairs"] {
        let (l, r, gt) = scene(scene_name);
        for (case, p) in cases {
            let prm = params(p);
            let ours = StereoSgbm::new(prm).compute(&l, &r).expect("sgbm");
            let theirs = opencv_disp(&format!("{scene_name}_sgbm_{case}.png"), prm.min_disparity);
            let a = agreement(&ours, &theirs);
            let frac = a.within_1px as f64 / a.both_valid as f64;
            let exact = a.exact as f64 / a.both_valid as f64;
            let x0 = (prm.min_disparity + prm.num_disparities - 1).max(0) as usize;
            let region = |x: usize, _y: usize| x >= x0;
            let (ours_bad2, density) = bad2(&ours, &gt, region);
            let (cv_bad2, _) = bad2(&theirs, &gt, region);
            let stored = res["scenes"][scene_name]["sgbm"][case]["bad2"].as_f64().expect("stored");
            eprintln!(
                "{scene_name}/{case}: both valid {} within 1px {frac:.4} exact {exact:.4} only-ours {} only-cv {} \
                 bad2 ours {ours_bad2:.4} opencv {cv_bad2:.4} density {density:.3}",
                a.both_valid, a.only_ours, a.only_theirs
            );
            assert!((cv_bad2 - stored).abs() < 1e-9, "metric definition differs from the script's");
            // 5-path, 8-path and the post-filters are bit-exact; 3-way differs from OpenCV's striped
            // 3-way only near its stripe borders.
            let min_exact = if prm.mode == SgbmMode::ThreeWay { 0.98 } else { 0.999 };
            assert!(exact >= min_exact, "{scene_name}/{case}: only {exact} exact");
            assert!(frac >= 0.99, "{scene_name}/{case}: only {frac} within 1 px");
            assert!(ours_bad2 <= cv_bad2 + 2e-3, "{scene_name}/{case}: bad-2 {ours_bad2} > OpenCV {cv_bad2}");
        }
    }
}
