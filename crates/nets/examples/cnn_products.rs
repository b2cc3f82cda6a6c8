//! Times the `gemm` products of one benchmark CNN train step (batch 32, the shapes and counts the
//! layers issue: `cnn` = perf's `cnn_uav_81x80`, `simnav` = `cnn_simnav_4x84x84`) through each
//! backend, in GFLOP/s, to set against the machine's FMA peak:
//! `cargo run --release -p nets --example cnn_products -- [cnn|simnav] [backend…]`.

use nets::gemm::{Backend, gemm_checked};
use std::time::Instant;

fn main() -> Result<(), nets::NetError> {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("cnn");
    // (name, count per step, m, n, k, ta, tb, accumulate)
    type Shape = (&'static str, usize, usize, usize, usize, bool, bool, bool);
    let uav: &[Shape] = &[
        ("c1 fwd", 4, 32, 2800, 64, false, true, false),
        ("c1 fwd last", 1, 32, 1600, 64, false, true, false),
        ("c1 dW", 4, 32, 64, 2800, false, false, true),
        ("c1 dW last", 1, 32, 64, 1600, false, false, true),
        ("c2 fwd", 2, 64, 375, 512, false, true, false),
        ("c2 dW", 2, 64, 512, 375, false, false, true),
        ("c2 dx", 2, 375, 512, 64, true, false, false),
        ("c3 fwd", 2, 64, 325, 576, false, true, false),
        ("c3 dW", 2, 64, 576, 325, false, false, true),
        ("c3 dx", 2, 325, 576, 64, true, false, false),
        ("fc fwd", 1, 32, 512, 1600, false, true, true),
        ("fc dW", 1, 512, 1600, 32, true, false, true),
        ("fc dx", 1, 32, 1600, 512, false, false, false),
    ];
    let simnav: &[Shape] = &[
        ("c1 s2d fwd", 16, 64, 882, 64, false, false, false),
        ("c1 s2d dW", 16, 64, 64, 882, false, true, true),
        ("c2 fwd", 3, 32, 729, 256, false, true, false),
        ("c2 dW", 3, 32, 256, 729, false, false, true),
        ("c2 dx", 3, 729, 256, 32, true, false, false),
        ("fc fwd", 1, 32, 256, 2592, false, true, true),
        ("fc dW", 1, 256, 2592, 32, true, false, true),
        ("fc dx", 1, 32, 2592, 256, false, false, false),
    ];
    let shapes = if which == "simnav" { simnav } else { uav };
    let backends: Vec<Backend> = if args.len() > 2 {
        args[2..]
            .iter()
            .map(|s| match s.as_str() {
                "faer" => Backend::Faer,
                "packed" => Backend::Packed,
                "auto" => Backend::Auto,
                _ => Backend::Loops,
            })
            .collect()
    } else {
        vec![Backend::Faer]
    };
    let mut total = vec![0.0f64; backends.len()];
    let mut flops = 0.0;
    for &(name, count, m, n, k, ta, tb, acc) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 200) as f32 / 100.0 - 1.0).collect();
        let mut c = vec![0.0f32; m * n];
        let mut best = vec![f64::INFINITY; backends.len()];
        for _ in 0..7 {
            for (q, &be) in backends.iter().enumerate() {
                let t = Instant::now();
                for _ in 0..10 {
                    gemm_checked(be, m, n, k, &a, ta, &b, tb, &mut c, acc)?;
                }
                best[q] = best[q].min(t.elapsed().as_secs_f64() / 10.0);
            }
        }
        let f = 2.0 * (m * n * k) as f64;
        flops += f * count as f64;
        let line: Vec<String> = backends
            .iter()
            .zip(&best)
            .map(|(be, s)| format!("{be:?} {:.1} µs {:.1} GFLOP/s", s * 1e6, f / s / 1e9))
            .collect();
        println!("{name:12} x{count:2} {m}x{n}x{k} ta {ta:5} tb {tb:5}: {}", line.join(", "));
        for (q, s) in best.iter().enumerate() {
            total[q] += s * count as f64;
        }
    }
    for (be, t) in backends.iter().zip(&total) {
        println!("{which} {be:?}: {:.0} µs per step in products, {:.1} GFLOP/s", t * 1e6, flops / t / 1e9);
    }
    Ok(())
}
