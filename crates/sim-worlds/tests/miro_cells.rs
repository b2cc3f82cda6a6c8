//! The MiRo state's geometry and cell statistics: the eyes span the paper's 120° × 62°, the three
//! cells tile the whole rectified disparity map (213 × 360 each at 640 × 360), a box placed left,
//! centre or right of the robot lowers exactly that cell's mean distance, a symmetric scene gives
//! equal left and right means, each invalid-pixel rule does what its doc says for a box nearer
//! than the block matcher can measure, and the training room's walls read near when the robot
//! stands nearer to them than the matcher reaches (the speckle filter's job).

use glam::DVec2;
use rl_core::Env;
use sim_worlds::Pose2;
use sim_worlds::miro::{InvalidPixels, MiroConfig, MiroEnv, ObsMode};
use std::path::{Path, PathBuf};

/// A 6 × 6 m square room with textured walls and the given boxes (centre x, y; size x, y), 1 m
/// high; the robot spawns near the centre.
fn scene(name: &str, boxes: &[([f64; 2], [f64; 2])]) -> PathBuf {
    let mut s = format!(
        r#"name = "{name}"
ambient = 0.35
[bounds]
min = [0.0, 0.0]
max = [6.0, 6.0]
[floor]
z = 0.0
material = "lino"
[[materials]]
name = "lino"
kind = "noise"
color = [0.62, 0.62, 0.58]
color2 = [0.30, 0.30, 0.34]
scale = 0.04
seed = 101
[[materials]]
name = "wall"
kind = "noise"
color = [0.85, 0.80, 0.70]
color2 = [0.25, 0.30, 0.40]
scale = 0.12
seed = 7
[[materials]]
name = "crate"
kind = "noise"
color = [0.90, 0.35, 0.20]
color2 = [0.10, 0.10, 0.30]
scale = 0.04
seed = 103
[[lights]]
kind = "directional"
direction = [-0.3, 0.4, -1.0]
intensity = 0.45
[[spawn]]
name = "robot"
min = [2.5, 2.5]
max = [3.5, 3.5]
"#
    );
    let walls = [
        ([6.2, 0.1], [3.0, -0.05]),
        ([6.2, 0.1], [3.0, 6.05]),
        ([0.1, 6.2], [-0.05, 3.0]),
        ([0.1, 6.2], [6.05, 3.0]),
    ];
    for (k, (c, p)) in walls.iter().enumerate() {
        s += &format!(
            "[[objects]]\nname = \"wall{k}\"\nshape = \"box\"\nsize = [{}, {}, 1.5]\nposition = [{}, {}, 0.75]\nmaterial = \"wall\"\n",
            c[0], c[1], p[0], p[1]
        );
    }
    for (k, (p, size)) in boxes.iter().enumerate() {
        s += &format!(
            "[[objects]]\nname = \"box{k}\"\nshape = \"box\"\nsize = [{}, {}, 1.0]\nposition = [{}, {}, 0.5]\nmaterial = \"crate\"\n",
            size[0], size[1], p[0], p[1]
        );
    }
    let dir = std::env::temp_dir().join(format!("miro-cells-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, s).unwrap();
    path
}

fn config(scene: &Path, obs: ObsMode, invalid: InvalidPixels) -> MiroConfig {
    MiroConfig {
        scene: scene.to_string_lossy().into_owned(),
        obs,
        width: 160,
        height: 90,
        invalid_pixels: invalid,
        parallel_render: true,
        record: false,
        ..MiroConfig::default()
    }
}

/// The left eye's lateral offset from the base (m): the map is the rectified left view, so a scene
/// symmetric about the left eye's line of sight is symmetric for the cells.
const EYE_Y: f64 = 0.0431;

/// The three cell means seen from the room centre facing +x, the left eye on the line y = 3.
fn cells(scene: &Path, obs: ObsMode, invalid: InvalidPixels) -> Vec<f32> {
    cells_at(scene, obs, invalid, 160)
}

/// [`cells`] with eyes (and map) `width` pixels wide.
fn cells_at(scene: &Path, obs: ObsMode, invalid: InvalidPixels, width: u32) -> Vec<f32> {
    let mut env = MiroEnv::new(MiroConfig { width, ..config(scene, obs, invalid) }, 1).unwrap();
    env.reset(Some(1)).unwrap();
    env.set_pose(Pose2::new(3.0, 3.0 - EYE_Y, 0.0));
    env.capture(3).unwrap().obs
}

#[test]
fn eyes_span_the_papers_field_and_the_cells_tile_the_whole_map() {
    for (w, h) in [(640u32, 360u32), (160, 90)] {
        let cfg = MiroConfig { width: w, height: h, parallel_render: true, ..MiroConfig::default() };
        let env = MiroEnv::new(cfg, 1).unwrap();
        let cam = env.rig().left;
        let (wf, hf) = (cam.width as f64 - 1.0, cam.height as f64 - 1.0);
        let ang = |a: DVec2, b: DVec2| cam.unproject(a).angle_between(cam.unproject(b)).to_degrees();
        let hfov = ang(DVec2::new(0.0, hf / 2.0), DVec2::new(wf, hf / 2.0));
        let vfov = ang(DVec2::new(wf / 2.0, 0.0), DVec2::new(wf / 2.0, hf));
        assert!((hfov - 120.0).abs() < 0.05 && (vfov - 62.0).abs() < 0.05, "{w}x{h}: {hfov} x {vfov}");
        // the map is the eye's size, and the cells tile all of it
        let (u0, u1) = env.cell_columns();
        assert_eq!(u1 - u0, w as usize, "the map is {w} columns wide");
        let cap = env.capture(1).unwrap();
        assert_eq!(cap.depth.size(), (w as usize, h as usize));
        assert_eq!(cap.true_depth.size(), (w as usize, h as usize));
        if w == 640 {
            let bounds: Vec<usize> = (0..=3).map(|c| c * 640 / 3).collect();
            assert_eq!(bounds, [0, 213, 426, 640], "cells of 213, 213 and 214 columns, all 360 rows");
        }
        // the matcher measures down to its configured near limit, not less far
        let near = env.stereo_near_limit();
        assert!(near > 0.3 && near <= 0.5, "near limit {near} m");
        // the map shows less than the 66° both eyes share at infinity (120° − 2 × 27°), and the
        // near limit's disparity costs no more than T / 0.5 m of it on each side
        let f = env.rig().focal();
        let field = 2.0 * ((w as f64 - 1.0) / 2.0 / f).atan().to_degrees();
        let vfield = 2.0 * ((h as f64 - 1.0) / 2.0 / f).atan().to_degrees();
        let lost = 2.0 * (33f64.to_radians().tan() - env.rig().baseline() / 0.5).atan().to_degrees();
        eprintln!(
            "{w}x{h}: map {field:.1}° x {vfield:.1}°, f {f:.1} px, {} disparities, near limit {near:.3} m",
            env.stereo().bm().params.num_disparities
        );
        assert!(field < 66.0 && field > 0.8 * lost, "{w}x{h}: the map spans {field}° (bound {lost}°)");
    }
}

#[test]
fn a_box_lowers_exactly_the_cell_it_stands_in_front_of() {
    let empty = scene("empty", &[]);
    // 1 m ahead of the base centre, 0.25 m to the left (y+) of the left eye, ahead of it, 0.25 m
    // to its right: about 17° left, 0° and 17° right, inside the cells of ±8.5° … ±25.4°
    let placed = [("left", 0usize, 0.25), ("centre", 1, 0.0), ("right", 2, -0.25)];
    for obs in [ObsMode::Depth, ObsMode::Stereo] {
        for rule in [InvalidPixels::Near, InvalidPixels::Drop] {
            let bg = cells(&empty, obs, rule);
            for &(name, k, y) in &placed {
                let s = scene(&format!("box_{name}"), &[([4.0, 3.0 + y], [0.12, 0.12])]);
                let c = cells(&s, obs, rule);
                eprintln!("{obs:?} {rule:?} box {name}: {bg:?} -> {c:?}");
                for j in 0..3 {
                    let drop = (bg[j] - c[j]) / bg[j];
                    if j == k {
                        assert!(drop > 0.25, "{obs:?} {rule:?} box {name}: cell {j} {} -> {} m", bg[j], c[j]);
                    } else {
                        // ground truth: untouched; stereo: matching noise, and under the near rule
                        // the background beside the box that the right eye cannot see (occlusion)
                        // is unmatched and counts as near
                        let tol = match (obs, rule) {
                            (ObsMode::Depth, _) => 1e-3,
                            (ObsMode::Stereo, InvalidPixels::Drop) => 0.05,
                            (ObsMode::Stereo, InvalidPixels::Near) => 0.08,
                        };
                        assert!(
                            drop.abs() < tol,
                            "{obs:?} {rule:?} box {name}: other cell {j} {} -> {} m",
                            bg[j],
                            c[j]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn a_symmetric_scene_gives_equal_left_and_right_means() {
    let s = scene("symmetric", &[([4.2, 3.35], [0.3, 0.3]), ([4.2, 2.65], [0.3, 0.3])]);
    // 159 columns: three cells of 53 (at 160 the right cell has one column more, nearer the centre)
    for (obs, tol) in [(ObsMode::Depth, 0.005), (ObsMode::Stereo, 0.05)] {
        let c = cells_at(&s, obs, InvalidPixels::Near, 159);
        eprintln!("{obs:?} symmetric scene: {c:?}");
        let rel = (c[0] - c[2]).abs() / (0.5 * (c[0] + c[2]));
        assert!(rel < tol, "{obs:?}: left {} m vs right {} m ({rel})", c[0], c[2]);
    }
}

#[test]
fn a_box_nearer_than_the_matcher_reaches_counts_as_near_only_under_the_near_rule() {
    let empty = scene("empty_near", &[]);
    // a crate whose face is 0.25 m ahead of the base centre: inside the matcher's near limit
    let s = scene("box_near", &[([3.35, 3.0], [0.2, 0.3])]);
    let bg = cells(&empty, ObsMode::Stereo, InvalidPixels::Near);
    let near = cells(&s, ObsMode::Stereo, InvalidPixels::Near);
    let drop = cells(&s, ObsMode::Stereo, InvalidPixels::Drop);
    let truth = cells(&s, ObsMode::Depth, InvalidPixels::Near);
    eprintln!("no box {bg:?}; near rule {near:?}; drop rule {drop:?}; truth {truth:?}");
    assert!(near[1] < 0.6 * bg[1], "near rule: centre cell {} m vs {} m without the box", near[1], bg[1]);
    assert!(
        near[1] < drop[1] - 0.2,
        "near rule {} m must read nearer than the drop rule {} m",
        near[1],
        drop[1]
    );
    assert!(truth[1] < near[1] + 0.05, "ground truth {} m is nearer still", truth[1]);
}

/// The stereo cells at `pose` in the training room `miro_room` (160 × 90, default config but for
/// `speckle_window`), beside the ground-truth cells.
fn room_cells(pose: Pose2, speckle_window: i32) -> (Vec<f32>, Vec<f32>) {
    let at = |obs| {
        let cfg = MiroConfig {
            width: 160,
            height: 90,
            obs,
            bm_speckle_window_size: speckle_window,
            record: false,
            ..MiroConfig::room(obs)
        };
        let mut env = MiroEnv::new(cfg, 1).unwrap();
        env.reset(Some(1)).unwrap();
        env.set_pose(pose);
        env.capture(5).unwrap().obs
    };
    (at(ObsMode::Stereo), at(ObsMode::Depth))
}

/// The body's front (the head) lies 0.132 m ahead of the base origin at the study's neck pose, so
/// a base this far from a wall leaves `clearance` between head and wall.
fn base_offset(clearance: f64) -> f64 {
    0.132 + clearance
}

#[test]
fn a_wall_nearer_than_the_matcher_reaches_reads_near_with_the_speckle_filter() {
    // the plaster east wall (inner face x = 7) and the brick south wall (inner face y = 0), 0.2 m
    // ahead of the head: inside the matcher's near limit of 0.47 m
    let walls = [
        ("plaster", Pose2::new(7.0 - base_offset(0.2), 4.5, 0.0)),
        ("brick", Pose2::new(3.5, base_offset(0.2), -std::f64::consts::FRAC_PI_2)),
    ];
    for (name, pose) in walls {
        let (stereo, truth) = room_cells(pose, -1);
        let (unfiltered, _) = room_cells(pose, 0);
        eprintln!(
            "{name} wall at 0.2 m: truth {truth:?}, stereo {stereo:?}, without the filter {unfiltered:?}"
        );
        for c in 0..3 {
            assert!(truth[c] < 0.3, "{name}: ground truth cell {c} {} m", truth[c]);
            // near: the matcher's limit (0.466 m), raised by the few false patches larger than the
            // filter's window, stays under 1.5 × the limit
            assert!(stereo[c] < 0.7, "{name}: cell {c} reads {} m with the wall 0.2 m ahead", stereo[c]);
        }
        // what the filter removes: without it BM's false matches read as open floor
        let far = unfiltered.iter().cloned().fold(0f32, f32::max);
        assert!(far > 0.9, "{name}: without the speckle filter the cells read {unfiltered:?}");
    }
}

#[test]
fn a_plaster_wall_within_the_matchers_range_is_still_measured_with_the_speckle_filter() {
    // 1 m ahead of the head: the middle cell tracks the wall within 5 %, as without the filter
    let (stereo, truth) = room_cells(Pose2::new(7.0 - base_offset(1.0), 4.5, 0.0), -1);
    eprintln!("plaster wall at 1 m: truth {truth:?}, stereo {stereo:?}");
    let rel = (stereo[1] - truth[1]).abs() / truth[1];
    assert!(rel < 0.05, "middle cell {} m vs truth {} m", stereo[1], truth[1]);
}
