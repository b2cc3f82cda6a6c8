//! Times the products of the benchmark CNNs' convolutions over the whole batch (forward, weight
//! gradient — also as its transpose `dWt` — and input gradient, with the im2col matrix by kernel
//! row, `cols`, or by output pixel, `patches`, as `Conv2d` now builds it) through the packed kernel
//! and through `faer`, alternating the two: `cargo run --release -p nets --example conv_gemms`.

use nets::gemm::{Backend, gemm_checked};
use std::time::Instant;

fn main() -> Result<(), nets::NetError> {
    // (name, m, n, k, ta, tb)
    // (name, m, n, k, ta, tb)
    let shapes: [(&str, usize, usize, usize, bool, bool); 35] = [
        ("uav c1 fwd cols", 32, 11552, 64, false, false),
        ("uav c1 fwd patches", 32, 11552, 64, false, true),
        ("uav c1 dW cols", 32, 64, 11552, false, true),
        ("uav c1 dW patches", 32, 64, 11552, false, false),
        ("uav c1 dWt cols", 64, 32, 11552, false, true),
        ("uav c1 dx cols", 64, 11552, 32, true, false),
        ("uav c1 dx patches", 11552, 64, 32, true, false),
        ("uav c2 fwd cols", 64, 288, 512, false, false),
        ("uav c2 fwd patches", 64, 288, 512, false, true),
        ("uav c2 dW cols", 64, 512, 288, false, true),
        ("uav c2 dW patches", 64, 512, 288, false, false),
        ("uav c2 dWt cols", 512, 64, 288, false, true),
        ("uav c2 dx cols", 512, 288, 64, true, false),
        ("uav c2 dx patches", 288, 512, 64, true, false),
        ("uav c3 fwd cols", 64, 288, 576, false, false),
        ("uav c3 fwd patches", 64, 288, 576, false, true),
        ("uav c3 dW cols", 64, 576, 288, false, true),
        ("uav c3 dW patches", 64, 576, 288, false, false),
        ("uav c3 dWt cols", 576, 64, 288, false, true),
        ("uav c3 dx cols", 576, 288, 64, true, false),
        ("uav c3 dx patches", 288, 576, 64, true, false),
        ("simnav c1 fwd cols", 16, 12800, 256, false, false),
        ("simnav c1 fwd patches", 16, 12800, 256, false, true),
        ("simnav c1 dW cols", 16, 256, 12800, false, true),
        ("simnav c1 dW patches", 16, 256, 12800, false, false),
        ("simnav c1 dWt cols", 256, 16, 12800, false, true),
        ("simnav c1 dx cols", 256, 12800, 16, true, false),
        ("simnav c1 dx patches", 12800, 256, 16, true, false),
        ("simnav c2 fwd cols", 32, 2592, 256, false, false),
        ("simnav c2 fwd patches", 32, 2592, 256, false, true),
        ("simnav c2 dW cols", 32, 256, 2592, false, true),
        ("simnav c2 dW patches", 32, 256, 2592, false, false),
        ("simnav c2 dWt cols", 256, 32, 2592, false, true),
        ("simnav c2 dx cols", 256, 2592, 32, true, false),
        ("simnav c2 dx patches", 2592, 256, 32, true, false),
    ];
    for (name, m, n, k, ta, tb) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 200) as f32 / 100.0 - 1.0).collect();
        let mut c = vec![0.0f32; m * n];
        let mut best = [f64::INFINITY; 2];
        for _ in 0..6 {
            for (q, be) in [Backend::Packed, Backend::Faer].into_iter().enumerate() {
                let t = Instant::now();
                for _ in 0..5 {
                    gemm_checked(be, m, n, k, &a, ta, &b, tb, &mut c, false)?;
                }
                best[q] = best[q].min(t.elapsed().as_secs_f64() / 5.0);
            }
        }
        let gf = |s: f64| 2.0 * (m * n * k) as f64 / s / 1e9;
        println!(
            "{name:14} {m}x{n}x{k}: packed {:.1} µs ({:.1} GFLOP/s), faer {:.1} µs ({:.1} GFLOP/s)",
            best[0] * 1e6,
            gf(best[0]),
            best[1] * 1e6,
            gf(best[1])
        );
    }
    Ok(())
}
