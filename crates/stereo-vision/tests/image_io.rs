//! PNG and PFM round trips, Middlebury PFM layout, and bad-input errors.

use std::io::Write;

use stereo_vision::image::{
    Image, read_pfm, read_png_u8, read_png_u16, write_pfm, write_png_u8, write_png_u16,
};
use stereo_vision::{StereoBm, StereoBmParams, VisionError};

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("stereo-vision-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

#[test]
fn png_round_trips_u8_and_u16() {
    let g = Image::from_fn(7, 5, |x, y| (x * 31 + y * 7) as u8);
    write_png_u8(&g, tmp("g.png")).expect("write");
    assert_eq!(read_png_u8(tmp("g.png")).expect("read"), g);
    let rgb = Image::from_vec(3, 2, 3, (0..18).map(|v| (v * 13) as u8).collect()).expect("rgb");
    write_png_u8(&rgb, tmp("rgb.png")).expect("write");
    let back = read_png_u8(tmp("rgb.png")).expect("read");
    assert_eq!(back, rgb);
    // OpenCV grey weights, bit-exact: (r*4899 + g*9617 + b*1868 + 8192) >> 14.
    let grey = back.to_gray();
    assert_eq!(grey.get(0, 0, 0), ((13 * 9617 + 26 * 1868 + 8192) >> 14) as u8);
    let w16 = Image::from_fn(4, 3, |x, y| (x * 20000 + y * 3) as u16);
    write_png_u16(&w16, tmp("w16.png")).expect("write");
    assert_eq!(read_png_u16(tmp("w16.png")).expect("read"), w16);
    // A 16-bit PNG where 8-bit is required is an error naming the file.
    match read_png_u8(tmp("w16.png")) {
        Err(VisionError::PngFormat { path, found, .. }) => {
            assert!(path.ends_with("w16.png"));
            assert!(found.contains("16"));
        }
        other => panic!("expected PngFormat, got {other:?}"),
    }
    assert!(matches!(read_png_u16(tmp("g.png")), Err(VisionError::PngFormat { .. })));
    assert!(matches!(read_png_u8(tmp("missing.png")), Err(VisionError::Io { .. })));
}

#[test]
fn pfm_layout_is_middlebury() {
    let img = Image::from_vec(3, 2, 1, vec![1.0, 2.0, 3.0, 4.0, f32::INFINITY, -6.5]).expect("img");
    write_pfm(&img, tmp("a.pfm")).expect("write");
    let bytes = std::fs::read(tmp("a.pfm")).expect("bytes");
    assert!(bytes.starts_with(b"Pf\n3 2\n-1\n"));
    let body = &bytes[b"Pf\n3 2\n-1\n".len()..];
    // First stored row is the bottom row, little-endian.
    assert_eq!(&body[0..4], &4.0f32.to_le_bytes());
    assert_eq!(&body[12..16], &1.0f32.to_le_bytes());
    let back = read_pfm(tmp("a.pfm")).expect("read");
    assert_eq!(back, img);
    // Big-endian file (positive scale) reads too.
    let mut f = std::fs::File::create(tmp("be.pfm")).expect("create");
    f.write_all(b"Pf\n1 2\n1.0\n").expect("w");
    f.write_all(&5.0f32.to_be_bytes()).expect("w");
    f.write_all(&7.0f32.to_be_bytes()).expect("w");
    drop(f);
    let be = read_pfm(tmp("be.pfm")).expect("read be");
    assert_eq!(be.data(), &[7.0, 5.0]);
}

#[test]
fn bad_pfm_headers_are_errors() {
    for (name, content) in [
        ("magic.pfm", b"P6\n1 1\n-1\n\0\0\0\0".to_vec()),
        ("width.pfm", b"Pf\nx 1\n-1\n\0\0\0\0".to_vec()),
        ("scale.pfm", b"Pf\n1 1\n0\n\0\0\0\0".to_vec()),
        ("short.pfm", b"Pf\n2 2\n-1\n\0\0\0\0".to_vec()),
        ("trunc.pfm", b"Pf\n2".to_vec()),
    ] {
        std::fs::write(tmp(name), content).expect("write");
        match read_pfm(tmp(name)) {
            Err(VisionError::Pfm { path, .. }) => assert!(path.ends_with(name)),
            other => panic!("{name}: expected a PFM error, got {other:?}"),
        }
    }
}

#[test]
fn bad_matcher_inputs_are_errors() {
    let a = Image::<u8>::new(64, 48, 1);
    let b = Image::<u8>::new(63, 48, 1);
    let bm = StereoBm::new(StereoBmParams { num_disparities: 16, block_size: 9, ..Default::default() });
    assert!(matches!(bm.compute(&a, &b), Err(VisionError::SizeMismatch { .. })));
    for (nd, bs) in [(16, 8), (16, 3), (15, 9), (0, 9), (-16, 9), (16, 49)] {
        let bm = StereoBm::new(StereoBmParams { num_disparities: nd, block_size: bs, ..Default::default() });
        match bm.compute(&a, &a) {
            Err(VisionError::InvalidParameter { name, .. }) => {
                assert!(name == "num_disparities" || name == "block_size", "{name}")
            }
            other => panic!("nd {nd} block {bs}: expected InvalidParameter, got {other:?}"),
        }
    }
}
