//! Criterion benches: BM (block 15) and SGBM 5-path (block 5, P1 = 8·3·25, P2 = 32·3·25) with 64
//! disparities on the 640×360 and 741×500 pairs in `benches/data/`, one thread — the same cases
//! `tools/peer_opencv_bench.py` times for OpenCV.

use criterion::{Criterion, criterion_group, criterion_main};
use stereo_vision::bm::{StereoBm, StereoBmParams};
use stereo_vision::image::read_png_u8;
use stereo_vision::sgbm::{SgbmMode, StereoSgbm, StereoSgbmParams};

/// The pair `benches/data/{size}_{left,right}.png`, or `$STEREO_BENCH_PAIRS/pair_{size}_{left,right}.png`
/// (the images `cargo xtask perf` writes) when that variable is set.
fn pair(size: &str) -> (stereo_vision::ImageU8, stereo_vision::ImageU8) {
    let (d, prefix) = match std::env::var("STEREO_BENCH_PAIRS") {
        Ok(d) => (d, "pair_"),
        Err(_) => (concat!(env!("CARGO_MANIFEST_DIR"), "/benches/data").to_string(), ""),
    };
    (
        read_png_u8(format!("{d}/{prefix}{size}_left.png")).expect("left"),
        read_png_u8(format!("{d}/{prefix}{size}_right.png")).expect("right"),
    )
}

fn bench(c: &mut Criterion) {
    for size in ["640x360", "741x500"] {
        let (l, r) = pair(size);
        let bm = StereoBm::new(StereoBmParams { num_disparities: 64, block_size: 15, ..Default::default() });
        c.bench_function(&format!("bm_b15_d64_{size}"), |b| b.iter(|| bm.compute(&l, &r).expect("bm")));
        let sg = StereoSgbm::new(StereoSgbmParams {
            num_disparities: 64,
            block_size: 5,
            p1: 8 * 3 * 25,
            p2: 32 * 3 * 25,
            mode: SgbmMode::Sgbm,
            ..Default::default()
        });
        c.bench_function(&format!("sgbm5_b5_d64_{size}"), |b| b.iter(|| sg.compute(&l, &r).expect("sgbm")));
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
