//! Conv2d against a direct convolution in f64: output, weight and bias gradients and input
//! gradient, for shapes whose im2col matrix spans several chunks of the batch (kept from the
//! forward pass when the batch's matrix is small, else built again chunk by chunk in the backward
//! pass) and for shapes held in one chunk, with strides, padding and odd sizes; and for kernels of
//! whole strides, which go by space-to-depth without an im2col matrix.

use nets::{LayerSpec, Mode, Sequential, Tensor};

/// A value in `[-1, 1)` from a 64-bit LCG.
fn lcg(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
}

struct Case {
    batch: usize,
    cin: usize,
    cout: usize,
    h: usize,
    w: usize,
    k: [usize; 2],
    s: [usize; 2],
    p: [usize; 2],
}

/// `|got − want| <= 1e-4·(|want| + max|want|)` for every element.
fn close(what: &str, got: &[f32], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let tol = 1e-4 * (w.abs() + scale) + 1e-12;
        assert!((g as f64 - w).abs() <= tol, "{what}[{i}] = {g}, direct {w}");
    }
}

fn check(c: &Case, seed: u64) {
    let Case { batch, cin, cout, h, w, k, s, p } = *c;
    let spec = [LayerSpec::conv2d(cin, cout, k, s, p)];
    let mut net = Sequential::new(&spec, seed).expect("spec");
    let mut sd = seed;
    let x = Tensor::new(vec![batch, cin, h, w], (0..batch * cin * h * w).map(|_| lcg(&mut sd)).collect())
        .expect("x");
    let y = net.forward(&x, Mode::Train).expect("forward");
    let (oh, ow) = ((h + 2 * p[0] - k[0]) / s[0] + 1, (w + 2 * p[1] - k[1]) / s[1] + 1);
    assert_eq!(y.shape, vec![batch, cout, oh, ow]);
    let gy = Tensor::new(y.shape.clone(), (0..y.data.len()).map(|_| lcg(&mut sd)).collect()).expect("gy");
    net.zero_grad();
    let gx = net.backward(&gy).expect("backward");
    // again, into the buffers holding the first pass's gradients: every input gradient is
    // written anew (a padded layer's is not zeroed first), the same bits
    net.zero_grad();
    let again = net.backward(&gy).expect("backward");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&again.data), bits(&gx.data), "a second backward pass's input gradient");
    let params = net.params().to_vec();
    let kk = cin * k[0] * k[1];
    let (wt, bias) = (&params[..cout * kk], &params[cout * kk..cout * kk + cout]);
    let grads = net.grads().to_vec();
    // direct sums
    let mut yd = vec![0.0f64; batch * cout * oh * ow];
    let mut gwd = vec![0.0f64; cout * kk];
    let mut gbd = vec![0.0f64; cout];
    let mut gxd = vec![0.0f64; batch * cin * h * w];
    for b in 0..batch {
        for o in 0..cout {
            for oy in 0..oh {
                for ox in 0..ow {
                    let yi = ((b * cout + o) * oh + oy) * ow + ox;
                    let g = gy.data[yi] as f64;
                    let mut acc = bias[o] as f64;
                    gbd[o] += g;
                    for ci in 0..cin {
                        for i in 0..k[0] {
                            for j in 0..k[1] {
                                let (iy, ix) = (
                                    (oy * s[0] + i) as isize - p[0] as isize,
                                    (ox * s[1] + j) as isize - p[1] as isize,
                                );
                                if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                    continue;
                                }
                                let xi = ((b * cin + ci) * h + iy as usize) * w + ix as usize;
                                let wi = ((o * cin + ci) * k[0] + i) * k[1] + j;
                                acc += x.data[xi] as f64 * wt[wi] as f64;
                                gwd[wi] += g * x.data[xi] as f64;
                                gxd[xi] += g * wt[wi] as f64;
                            }
                        }
                    }
                    yd[yi] = acc;
                }
            }
        }
    }
    let name = format!("{batch}x{cin}x{h}x{w} k{k:?} s{s:?} p{p:?} → {cout}");
    close(&format!("{name}: output"), &y.data, &yd);
    close(&format!("{name}: weight gradient"), &grads[..cout * kk], &gwd);
    close(&format!("{name}: bias gradient"), &grads[cout * kk..cout * kk + cout], &gbd);
    close(&format!("{name}: input gradient"), &gx.data, &gxd);
}

#[test]
fn conv_matches_direct_sums_across_chunks() {
    let cases = [
        // im2col per sample 60 × 700 values: several samples per chunk, a short last chunk
        Case { batch: 7, cin: 3, cout: 5, h: 70, w: 61, k: [5, 4], s: [2, 3], p: [2, 1] },
        // per sample 256 × 400 values: one sample per chunk (the simnav CNN's first layer), the
        // batch's matrix kept (3 samples) or built again in the backward pass (11 samples, more
        // than the 2^20 values kept)
        Case { batch: 3, cin: 4, cout: 16, h: 84, w: 84, k: [8, 8], s: [4, 4], p: [0, 0] },
        Case { batch: 11, cin: 4, cout: 16, h: 84, w: 84, k: [8, 8], s: [4, 4], p: [0, 0] },
        // kernels of whole strides with at least 64 rows of space-to-depth (that path; the two
        // simnav cases above take it too): the UAV CNN's padded first layer with four planes,
        // and a non-square one with unequal strides and paddings
        Case { batch: 2, cin: 4, cout: 32, h: 81, w: 80, k: [8, 8], s: [4, 4], p: [2, 2] },
        Case { batch: 2, cin: 11, cout: 5, h: 60, w: 41, k: [6, 4], s: [3, 2], p: [1, 2] },
        // padded in height only (the rows without column padding read from the input itself)
        Case { batch: 2, cin: 16, cout: 8, h: 62, w: 64, k: [4, 4], s: [2, 2], p: [1, 0] },
        // not a whole number of strides, more than 2^20 im2col values: built again in the
        // backward pass from the input, which the network must then have kept
        Case { batch: 9, cin: 4, cout: 4, h: 84, w: 84, k: [7, 7], s: [3, 3], p: [0, 0] },
        // the UAV CNN's first layer itself (one plane: im2col)
        Case { batch: 3, cin: 1, cout: 32, h: 81, w: 80, k: [8, 8], s: [4, 4], p: [2, 2] },
        // small: the whole batch in one chunk; padding wider than the stride
        Case { batch: 5, cin: 2, cout: 3, h: 9, w: 7, k: [3, 3], s: [1, 2], p: [1, 2] },
        // a 1 × 1 kernel and odd sizes
        Case { batch: 2, cin: 5, cout: 7, h: 3, w: 11, k: [1, 1], s: [1, 1], p: [0, 0] },
    ];
    for (n, c) in cases.iter().enumerate() {
        check(c, 11 + n as u64);
    }
}
