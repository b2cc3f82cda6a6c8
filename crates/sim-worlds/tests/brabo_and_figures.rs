//! The BRABO workspace camera (tilt, blocks where the grid says, layout validation) and the
//! figure helpers (route plot, image dumps, coverage).

use rl_core::Env;
use sim_worlds::brabo::{BraboLayout, BraboWorkspace};
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode};
use sim_worlds::record::{
    CoverageGrid, PlottedRoute, plot_routes, write_depth_png, write_disparity_png, write_png,
};

fn pixel(img: &sim_worlds::RgbImage, x: f64, y: f64) -> [u8; 3] {
    let (x, y) = (x.round() as usize, y.round() as usize);
    [img.get(x, y, 0), img.get(x, y, 1), img.get(x, y, 2)]
}

fn decode(path: &std::path::Path) -> (u32, u32) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let reader = dec.read_info().unwrap();
    let info = reader.info();
    (info.width, info.height)
}

#[test]
fn brabo_camera_sees_each_block_in_its_colour() {
    let mut ws = BraboWorkspace::new().unwrap();
    assert!((ws.camera_tilt_deg() - 26.0).abs() < 0.01, "tilt {}", ws.camera_tilt_deg());
    ws.salt_pepper = 0.0;
    let layout = BraboLayout { start: (1, 1), goal: (5, 9), obstacles: vec![(2, 3), (4, 8), (7, 10)] };
    let img = ws.render(&layout, 1).unwrap();
    assert_eq!(img.size(), (640, 480));
    let colour_at = |cell: (u32, u32)| {
        let (u, v) = ws.block_top_pixel(cell.0, cell.1).unwrap();
        assert!(
            u >= 0.0 && v >= 0.0 && u < 640.0 && v < 480.0,
            "cell {cell:?} at ({u}, {v}) is outside the image"
        );
        pixel(&img, u, v)
    };
    let dominant = |p: [u8; 3]| (0..3).max_by_key(|&c| p[c]).unwrap();
    assert_eq!(dominant(colour_at(layout.start)), 2, "start is blue");
    assert_eq!(dominant(colour_at(layout.goal)), 0, "goal is red");
    for o in &layout.obstacles {
        assert_eq!(dominant(colour_at(*o)), 1, "obstacle {o:?} is green");
    }
    // an empty cell shows the grey table
    let (u, v) = ws.cell_pixel(3, 5).unwrap();
    let p = pixel(&img, u, v);
    let spread = p.iter().max().unwrap() - p.iter().min().unwrap();
    assert!(spread < 30, "table pixel {p:?} should be grey");
    // image u grows with the column and v with the row, and the whole grid is in view
    let (u11, v11) = ws.cell_pixel(1, 1).unwrap();
    let (u1a, _) = ws.cell_pixel(1, 10).unwrap();
    let (_, v71) = ws.cell_pixel(7, 1).unwrap();
    assert!(u1a > u11 + 200.0 && v71 > v11 + 150.0, "({u11},{v11}) ({u1a}) ({v71})");
    assert_eq!(ws.grid_pixel_table().len(), 70);
}

#[test]
fn brabo_layouts_are_validated() {
    let ws = BraboWorkspace::new().unwrap();
    let bad = [
        BraboLayout { start: (1, 1), goal: (5, 9), obstacles: vec![(2, 3)] },
        BraboLayout { start: (0, 1), goal: (5, 9), obstacles: vec![(2, 3), (4, 8)] },
        BraboLayout { start: (1, 1), goal: (8, 9), obstacles: vec![(2, 3), (4, 8)] },
        BraboLayout { start: (1, 1), goal: (5, 9), obstacles: vec![(2, 3), (5, 9)] },
    ];
    for l in &bad {
        let e = ws.render(l, 0).unwrap_err().to_string();
        assert!(e.contains("layout."), "{e}");
    }
    assert!(ws.scene_for(&BraboLayout::paper()).is_ok());
}

#[test]
fn routes_frames_and_coverage() {
    let dir = std::env::temp_dir().join(format!("sim_worlds_fig_{}", std::process::id()));
    let mut cfg = MiroConfig::arena(ObsMode::Stereo);
    cfg.width = 96;
    cfg.height = 54;
    let mut env = MiroEnv::new(cfg, 2).unwrap();
    env.reset(Some(3)).unwrap();
    for k in 0..10 {
        if env.step(if k % 3 == 2 { LEFT } else { FORWARD }).unwrap().done() {
            break;
        }
    }
    let t = env.route().clone();
    assert_eq!(t.records.len(), 11);
    let route = dir.join("route.png");
    plot_routes(&route, env.world(), &[PlottedRoute { route: &t, color: [30, 60, 200] }], 100.0).unwrap();
    assert_eq!(decode(&route), (340, 340));
    let cap = env.capture(1).unwrap();
    write_png(&dir.join("left.png"), &cap.left).unwrap();
    write_depth_png(&dir.join("depth.png"), &cap.true_depth, 4.0).unwrap();
    let d = cap.disparity.unwrap();
    write_disparity_png(&dir.join("disp.png"), &d).unwrap();
    assert_eq!(decode(&dir.join("left.png")), (96, 54));
    assert_eq!(decode(&dir.join("disp.png")).1, d.height() as u32);
    let mut cov = CoverageGrid::new(env.world(), env.body(), 0.25).unwrap();
    assert_eq!((cov.nx, cov.ny), (12, 12));
    let free = cov.free_cells();
    assert!(free > 60 && free < 144, "free cells {free}");
    cov.visit_route(&t);
    let c = cov.coverage();
    assert!(c > 0.0 && c <= 3.0 / free as f64 + 1e-9, "10 short steps visit at most 3 cells: {c}");
    std::fs::remove_dir_all(&dir).ok();
}
