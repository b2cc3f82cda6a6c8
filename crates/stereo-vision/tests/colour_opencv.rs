//! Colour functions against OpenCV 5.1 (`tools/gen_colour_refs.py`): HSV and median bit-exact,
//! connected components identical (labels and statistics), and the pixel→world fit.

use glam::DVec2;
use stereo_vision::VisionError;
use stereo_vision::colour::{
    Connectivity, channel_minus_gray, connected_components, median_blur, rgb_to_hsv, threshold_fraction,
};
use stereo_vision::fit::PixelToWorld;
use stereo_vision::image::read_png_u8;

fn data(name: &str) -> String {
    format!("{}/tests/data/colour/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn hsv_and_median_equal_opencv() {
    let rgb = read_png_u8(data("rgb.png")).expect("rgb");
    let hsv = rgb_to_hsv(&rgb).expect("hsv");
    assert_eq!(hsv, read_png_u8(data("hsv.png")).expect("ref hsv"));
    for k in [3, 5, 7] {
        let m = median_blur(&rgb, k).expect("median");
        assert_eq!(m, read_png_u8(data(&format!("median{k}.png"))).expect("ref median"), "k = {k}");
    }
    assert!(matches!(median_blur(&rgb, 4), Err(VisionError::InvalidParameter { .. })));
    // Channel subtraction isolates the saturated green block (rows 20..40, cols 10..30).
    let g = channel_minus_gray(&rgb, 1).expect("sub");
    let mask = threshold_fraction(&g, 0.05).expect("thr");
    assert_eq!(mask.get(15, 25, 0), 255);
    assert_eq!(mask.get(60, 45, 0), 0, "red block is not green");
}

#[test]
fn connected_components_equal_opencv() {
    let mask = read_png_u8(data("mask.png")).expect("mask");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("components.json")).expect("json"))
            .expect("parse");
    for (key, conn) in [("4", Connectivity::Four), ("8", Connectivity::Eight)] {
        let r = &v["components"][key];
        let cc = connected_components(&mask, conn).expect("cc");
        let n = r["n"].as_u64().expect("n") as usize;
        assert_eq!(cc.blobs.len() + 1, n, "{key}-connectivity count");
        let labels: Vec<u32> =
            r["labels"].as_array().expect("labels").iter().map(|x| x.as_u64().expect("u") as u32).collect();
        assert_eq!(cc.labels.data(), &labels[..], "{key}-connectivity labels");
        let stats = r["stats"].as_array().expect("stats");
        let cents = r["centroids"].as_array().expect("centroids");
        for b in &cc.blobs {
            let s: Vec<usize> = stats[b.label as usize]
                .as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_u64().expect("u") as usize)
                .collect();
            assert_eq!([b.left, b.top, b.width, b.height, b.area], [s[0], s[1], s[2], s[3], s[4]]);
            let c = &cents[b.label as usize];
            assert!((b.cx - c[0].as_f64().expect("x")).abs() < 1e-9);
            assert!((b.cy - c[1].as_f64().expect("y")).abs() < 1e-9);
        }
    }
}

#[test]
fn pixel_to_world_fit_recovers_an_affine_map_and_rejects_degenerate_input() {
    // World = A·pixel + b, exactly.
    let f = |p: DVec2| DVec2::new(0.5 * p.x - 0.1 * p.y + 3.0, 0.05 * p.x + 0.4 * p.y - 7.0);
    let px: Vec<DVec2> = [(10.0, 20.0), (300.0, 40.0), (50.0, 220.0), (280.0, 230.0), (160.0, 120.0)]
        .iter()
        .map(|&(x, y)| DVec2::new(x, y))
        .collect();
    let world: Vec<DVec2> = px.iter().map(|&p| f(p)).collect();
    let t = PixelToWorld::fit(&px, &world).expect("fit");
    for p in [DVec2::new(0.0, 0.0), DVec2::new(123.0, 77.0)] {
        assert!((t.apply(p) - f(p)).length() < 1e-9);
    }
    let line: Vec<DVec2> = (0..5).map(|i| DVec2::new(i as f64, 2.0 * i as f64)).collect();
    assert!(matches!(PixelToWorld::fit(&line, &world), Err(VisionError::Degenerate(_))));
    assert!(matches!(PixelToWorld::fit(&px[..2], &world[..2]), Err(VisionError::Degenerate(_))));
    assert!(PixelToWorld::fit(&px, &world[..4]).is_err());
}
