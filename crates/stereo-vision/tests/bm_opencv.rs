//! StereoBM against OpenCV 5.1 on synthetic scenes with exact ground truth
//! (`tools/gen_stereo_scenes.py` rendered the pairs and stored OpenCV's outputs and bad-2 figures).

mod common;

use common::*;
use stereo_vision::bm::{StereoBm, StereoBmParams};

fn params(p: &serde_json::Value, threads: usize) -> StereoBmParams {
    StereoBmParams {
        min_disparity: geti(p, "minDisparity", 0),
        num_disparities: geti(p, "numDisparities", 64),
        block_size: geti(p, "blockSize", 21),
        pre_filter_cap: geti(p, "preFilterCap", 31),
        texture_threshold: geti(p, "textureThreshold", 10),
        uniqueness_ratio: geti(p, "uniquenessRatio", 15),
        speckle_window_size: geti(p, "speckleWindowSize", 0),
        speckle_range: geti(p, "speckleRange", 0),
        disp12_max_diff: geti(p, "disp12MaxDiff", -1),
        threads,
    }
}

#[test]
fn bm_agrees_with_opencv_and_is_as_accurate() {
    let res = results();
    let cases = res["bm_cases"].as_object().expect("bm cases");
    for scene_name in ["step", "slanted", "stairs"] {
        let (l, r, gt) = scene(scene_name);
        for (case, p) in cases {
            let prm = params(p, 1 + (case.len() % 2));
            let ours = StereoBm::new(prm).compute(&l, &r).expect("bm");
            let theirs = opencv_disp(&format!("{scene_name}_bm_{case}.png"), prm.min_disparity);
            let a = agreement(&ours, &theirs);
            let frac = a.within_1px as f64 / a.both_valid as f64;
            let exact = a.exact as f64 / a.both_valid as f64;
            let (w, h) = (l.width(), l.height());
            let sw2 = (prm.block_size / 2) as usize;
            let x0 = (prm.min_disparity + prm.num_disparities - 1).max(0) as usize + sw2;
            let x1 = (w as i32).min(w as i32 + prm.min_disparity) as usize - sw2;
            let region = |x: usize, y: usize| x >= x0 && x < x1 && y >= sw2 && y < h - sw2;
            let (ours_bad2, ours_density) = bad2(&ours, &gt, region);
            let (cv_bad2, _) = bad2(&theirs, &gt, region);
            let stored = res["scenes"][scene_name]["bm"][case]["bad2"].as_f64().expect("stored bad2");
            eprintln!(
                "{scene_name}/{case}: both valid {} within 1px {:.4} exact {:.4} only-ours {} only-cv {} \
                 bad2 ours {ours_bad2:.4} opencv {cv_bad2:.4} density {ours_density:.3}",
                a.both_valid, frac, exact, a.only_ours, a.only_theirs
            );
            assert!((cv_bad2 - stored).abs() < 1e-9, "metric definition differs from the script's");
            assert!(frac >= 0.99, "{scene_name}/{case}: only {frac} within 1 px");
            assert!(exact >= 0.999, "{scene_name}/{case}: only {exact} bit-exact");
            let n = (w * h) as f64;
            assert!((a.only_ours + a.only_theirs) as f64 / n < 0.01, "{scene_name}/{case}: validity differs");
            assert!(ours_bad2 <= cv_bad2 + 1e-3, "{scene_name}/{case}: bad-2 {ours_bad2} > OpenCV {cv_bad2}");
        }
    }
}
