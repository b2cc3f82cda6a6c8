//! Runs BM (block 15) or SGBM 5-path (block 5) with 64 disparities N times on a PNG pair, for
//! profilers (`perf`, `valgrind --tool=callgrind`) and quick timings:
//! `stereo_profile bm|sgbm LEFT RIGHT [N [NUM_DISPARITIES BLOCK_SIZE]]` (e.g. `bm … 20 128 17`: the
//! MiRo environment's BM).

use std::time::Instant;

/// On-CPU time of this thread (ns) from `/proc/thread-self/schedstat` (Linux), if readable: under
/// load it excludes the time spent waiting for a core.
fn cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

use stereo_vision::bm::{StereoBm, StereoBmParams};
use stereo_vision::image::read_png_u8;
use stereo_vision::sgbm::{SgbmMode, StereoSgbm, StereoSgbmParams};

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        a.len() >= 4,
        "usage: stereo_profile bm|sgbm LEFT RIGHT [N [NUM_DISPARITIES BLOCK_SIZE]]"
    );
    let (l, r) = (read_png_u8(&a[2])?, read_png_u8(&a[3])?);
    let n: usize = a.get(4).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let num_disparities: i32 = a.get(5).map(|s| s.parse()).transpose()?.unwrap_or(64);
    let bm_block: i32 = a.get(6).map(|s| s.parse()).transpose()?.unwrap_or(15);
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    let mut valid = 0;
    for _ in 0..n {
        let t = Instant::now();
        let c0 = cpu_ns();
        let d = match a[1].as_str() {
            "bm" => {
                StereoBm::new(StereoBmParams { num_disparities, block_size: bm_block, ..Default::default() })
                    .compute(&l, &r)?
            }
            _ => StereoSgbm::new(StereoSgbmParams {
                num_disparities,
                block_size: 5,
                p1: 8 * 3 * 25,
                p2: 32 * 3 * 25,
                mode: SgbmMode::Sgbm,
                ..Default::default()
            })
            .compute(&l, &r)?,
        };
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if let (Some(a), Some(b)) = (c0, cpu_ns()) {
            cpu.push((b - a) as f64 * 1e-6);
        }
        valid = d.valid_count();
    }
    times.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let cpu_med = cpu.get(cpu.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{} wall median {:.2} ms min {:.2} ms | cpu median {cpu_med:.2} ms | valid {valid}",
        a[1],
        times[n / 2],
        times[0]
    );
    Ok(())
}
