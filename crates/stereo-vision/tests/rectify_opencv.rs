//! Rectification, maps, undistortion and projection against OpenCV 5.1
//! (values from `tools/gen_rectify_refs.py`, stored in `tests/data/rectify_opencv.json`).

use glam::{DMat3, DVec2, DVec3};
use serde_json::Value;
use stereo_vision::camera::{Camera, Distortion, Intrinsics, mat3_rows, mat3_to_rows};
use stereo_vision::rectify::{RectifyOptions, init_undistort_rectify_map, stereo_rectify};

fn load() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/rectify_opencv.json");
    serde_json::from_str(&std::fs::read_to_string(path).expect("read fixture")).expect("parse fixture")
}

fn m3(v: &Value) -> DMat3 {
    let r: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("3x3");
    mat3_rows([[r[0][0], r[0][1], r[0][2]], [r[1][0], r[1][1], r[1][2]], [r[2][0], r[2][1], r[2][2]]])
}

fn vecf(v: &Value) -> Vec<f64> {
    let r: Vec<Value> = serde_json::from_value(v.clone()).expect("array");
    r.iter().flat_map(|x| if x.is_array() { vecf(x) } else { vec![x.as_f64().expect("number")] }).collect()
}

fn camera(k: &Value, d: &Value, size: (usize, usize)) -> Camera {
    let k = m3(k);
    let kr = mat3_to_rows(&k);
    let d = vecf(d);
    Camera::new(
        Intrinsics { fx: kr[0][0], fy: kr[1][1], cx: kr[0][2], cy: kr[1][2] },
        Distortion::from_array([d[0], d[1], d[2], d[3], d[4]]),
        size.0,
        size.1,
    )
    .expect("camera")
}

#[test]
fn stereo_rectify_and_maps_match_opencv() {
    let data = load();
    let cases = data["cases"].as_array().expect("cases");
    assert!(cases.len() >= 20);
    let mut worst_map = 0f64;
    for case in cases {
        let name = case["name"].as_str().expect("name");
        let size =
            (case["size"][0].as_u64().expect("w") as usize, case["size"][1].as_u64().expect("h") as usize);
        let c1 = camera(&case["k1"], &case["d1"], size);
        let c2 = camera(&case["k2"], &case["d2"], size);
        let r = m3(&case["r"]);
        let t = vecf(&case["t"]);
        let opts = RectifyOptions {
            zero_disparity: case["zero_disparity"].as_bool().expect("flag"),
            alpha: case["alpha"].as_f64().expect("alpha"),
            new_size: None,
        };
        let rect = stereo_rectify(&c1, &c2, r, DVec3::new(t[0], t[1], t[2]), &opts).expect(name);
        // Rotations: OpenCV works in double precision throughout.
        for (ours, key) in [(rect.r1, "R1"), (rect.r2, "R2")] {
            let want = m3(&case[key]);
            let err = (ours - want).to_cols_array().iter().fold(0f64, |a, v| a.max(v.abs()));
            assert!(err < 1e-9, "{name} {key}: max error {err}");
        }
        // Projection matrices: principal points and scale come from float32 corner undistortion in
        // OpenCV, so allow 1e-3 px there.
        for (ours, key) in [(rect.p1, "P1"), (rect.p2, "P2")] {
            let want = vecf(&case[key]);
            for i in 0..3 {
                for j in 0..4 {
                    let (a, b) = (ours[i][j], want[i * 4 + j]);
                    assert!((a - b).abs() <= 1e-3 * (1.0 + b.abs()), "{name} {key}[{i}][{j}]: {a} vs {b}");
                }
            }
        }
        let q = vecf(&case["Q"]);
        for i in 0..4 {
            for j in 0..4 {
                let (a, b) = (rect.q[i][j], q[i * 4 + j]);
                assert!((a - b).abs() <= 1e-3 * (1.0 + b.abs()), "{name} Q[{i}][{j}]: {a} vs {b}");
            }
        }
        let roi = |v: &Value| vecf(v).iter().map(|&x| x as i64).collect::<Vec<_>>();
        for (ours, key) in [(rect.roi1, "roi1"), (rect.roi2, "roi2")] {
            let want = roi(&case[key]);
            let got = [ours.x, ours.y, ours.width, ours.height];
            for k in 0..4 {
                assert!((got[k] - want[k]).abs() <= 1, "{name} {key}: {got:?} vs {want:?}");
            }
        }
        let m1 = init_undistort_rectify_map(&c1, rect.r1, rect.p1_3x3(), size).expect("map1");
        let m2 = init_undistort_rectify_map(&c2, rect.r2, rect.p2_3x3(), size).expect("map2");
        for s in case["map_samples"].as_array().expect("samples") {
            let v = vecf(s);
            let (x, y) = (v[0] as usize, v[1] as usize);
            let i = y * size.0 + x;
            for (got, want) in [
                (m1.map_x[i] as f64, v[2]),
                (m1.map_y[i] as f64, v[3]),
                (m2.map_x[i] as f64, v[4]),
                (m2.map_y[i] as f64, v[5]),
            ] {
                let e = (got - want).abs();
                // 0.01 px wherever the map lands near the source image; far outside it (toed-out
                // pairs with alpha = 1 reach 4e4 px) both are float32 values, compared relatively.
                let inside = want > -2.0 && want < size.0.max(size.1) as f64 + 2.0;
                if inside {
                    worst_map = worst_map.max(e);
                }
                let tol = if inside { 0.01 } else { 1e-5 * want.abs() };
                assert!(e < tol, "{name} map at ({x},{y}): {got} vs {want}");
            }
        }
    }
    eprintln!("worst map error {worst_map:.2e} px");
}

#[test]
fn undistort_and_project_points_match_opencv() {
    let data = load();
    let u = &data["undistort_points"];
    let cam = camera(&u["k"], &u["d"], (640, 360));
    let pts = vecf(&u["pts"]);
    let want = vecf(&u["out"]);
    let input: Vec<DVec2> = pts.chunks(2).map(|p| DVec2::new(p[0], p[1])).collect();
    // OpenCV's default: 5 fixed-point iterations.
    let got = cam.undistort_points(&input, None, None, 5);
    for (g, w) in got.iter().zip(want.chunks(2)) {
        assert!((g.x - w[0]).abs() < 1e-6 && (g.y - w[1]).abs() < 1e-6, "{g:?} vs {w:?}");
    }
    // Converged undistortion inverts projection exactly.
    for p in &input {
        let n = cam.normalize(*p);
        let back = cam.project(DVec3::new(n.x, n.y, 1.0)).expect("in front");
        assert!((back - *p).length() < 1e-6, "{p:?} -> {back:?}");
    }
    let p = &data["project_points"];
    let cam = camera(&p["k"], &p["d"], (640, 360));
    let obj = vecf(&p["obj"]);
    let want = vecf(&p["out"]);
    for (o, w) in obj.chunks(3).zip(want.chunks(2)) {
        let g = cam.project(DVec3::new(o[0], o[1], o[2])).expect("in front");
        assert!((g.x - w[0]).abs() < 1e-6 && (g.y - w[1]).abs() < 1e-6, "{g:?} vs {w:?}");
    }
}
