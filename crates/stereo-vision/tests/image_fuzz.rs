//! Property tests: arbitrary and mutated PNG and PFM bytes read as a clear error or a valid image
//! (dimensions matching the data, PFM headers whose size overflows refused), never a panic.
//!
//! The tests run `PROPTEST_CASES` cases (64 by default); a longer run:
//! `PROPTEST_CASES=10000 cargo test -p stereo-vision --test image_fuzz --release`.

use proptest::prelude::*;
use stereo_vision::image::{Image, read_pfm, read_png_u8, read_png_u16, write_pfm, write_png_u8};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sv-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn cases() -> ProptestConfig {
    ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64),
    )
}

fn mutate(mut bytes: Vec<u8>, flips: &[(usize, u8)], cut: usize) -> Vec<u8> {
    for &(i, v) in flips {
        let k = i % bytes.len();
        bytes[k] = v;
    }
    if cut.is_multiple_of(3) {
        bytes.truncate(cut % (bytes.len() + 1));
    }
    bytes
}

#[test]
fn a_pfm_header_whose_size_overflows_is_an_error() {
    let p = tmp("overflow.pfm");
    std::fs::write(&p, format!("Pf\n{} 1\n-1\n\0\0\0\0", usize::MAX / 2)).unwrap();
    let e = read_pfm(&p).unwrap_err().to_string();
    assert!(e.contains("overflow"), "{e}");
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn png_bytes(flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8), cut in any::<usize>(), junk in proptest::collection::vec(any::<u8>(), 0..64)) {
        let good = tmp("good.png");
        let img = Image::from_vec(5, 3, 1, (0..15u8).collect()).unwrap();
        write_png_u8(&img, &good).unwrap();
        let p = tmp("m.png");
        for bytes in [mutate(std::fs::read(&good).unwrap(), &flips, cut), junk.clone()] {
            std::fs::write(&p, &bytes).unwrap();
            if let Ok(i) = read_png_u8(&p) {
                prop_assert_eq!(i.data().len(), i.width() * i.height() * i.channels());
            }
            let _ = read_png_u16(&p);
        }
    }

    #[test]
    fn pfm_bytes(flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8), cut in any::<usize>(), w in prop::sample::select(vec!["3", "0", "-1", "99999999999", "18446744073709551615", "x"])) {
        let good = tmp("good.pfm");
        let img = Image::from_vec(3, 2, 1, vec![0.5f32; 6]).unwrap();
        write_pfm(&img, &good).unwrap();
        let p = tmp("m.pfm");
        let text = std::fs::read(&good).unwrap();
        let mut header = format!("Pf\n{w} 2\n-1\n").into_bytes();
        header.extend_from_slice(&[0u8; 24]);
        for bytes in [mutate(text, &flips, cut), header] {
            std::fs::write(&p, &bytes).unwrap();
            if let Ok(i) = read_pfm(&p) {
                prop_assert_eq!(i.data().len(), i.width() * i.height() * i.channels());
            }
        }
    }
}
