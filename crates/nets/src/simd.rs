//! Element-wise kernels compiled twice — baseline x86-64 and AVX2+FMA, picked at run time — and fast
//! vectorisable `exp`, `sigmoid` and `tanh` (relative error about 1e-7, far inside the f32 tolerance
//! of the PyTorch reference tests).

/// Defines `pub(crate) fn $name(..)` whose body is compiled for AVX2+FMA (used when the CPU has
/// them) and for the baseline target.
macro_rules! multiversion {
    ($(#[$m:meta])* fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        pub(crate) fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn fast($($arg: $ty),*) $body
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                    unsafe { fast($($arg),*) };
                    return;
                }
            }
            #[allow(clippy::too_many_arguments)]
            fn base($($arg: $ty),*) $body
            base($($arg),*)
        }
    };
}

/// `e^x` for f32 by range reduction `x = n·ln2 + r` and a degree-6 polynomial; inputs clamped to
/// ±87 (results stay finite and normal).
#[inline(always)]
pub(crate) fn exp_f32(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23: adding it rounds to an integer in the low bits
    let x = x.clamp(-87.0, 87.0);
    let t = x * std::f32::consts::LOG2_E + MAGIC;
    let n = t - MAGIC;
    let ni = (t.to_bits() as i32).wrapping_sub(0x4B40_0000);
    // Cody-Waite split of ln 2
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5 + r * (0.166_666_67 + r * (0.041_666_668 + r * (0.008_333_334 + r * 0.001_388_889)))));
    p * f32::from_bits(((ni + 127) as u32) << 23)
}

/// Logistic function `1 / (1 + e^−x)`.
#[inline(always)]
pub(crate) fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

/// `tanh x = 1 − 2 / (e^{2x} + 1)` (absolute error ~1e-7 near 0).
#[inline(always)]
pub(crate) fn tanh_f32(x: f32) -> f32 {
    1.0 - 2.0 / (exp_f32(2.0 * x) + 1.0)
}

multiversion! {
    /// `dst[i] = tanh(src[i])`.
    fn tanh_slice(dst: &mut [f32], src: &[f32]) {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = tanh_f32(s);
        }
    }
}

multiversion! {
    /// One LSTM step for a batch, in place on the gate pre-activations `z` (`[B, 4H]`, gates i, f, g, o):
    /// activates the gates, writes the cell state `c`, `tanh(c)` and the hidden state `h` (`[B, H]`).
    /// `c_prev` is `None` for the zero initial state.
    fn lstm_cell(z: &mut [f32], c_prev: Option<&[f32]>, c: &mut [f32], tc: &mut [f32], h_out: &mut [f32], hidden: usize) {
        let h = hidden;
        for (b, zr) in z.chunks_exact_mut(4 * h).enumerate() {
            for v in &mut zr[..2 * h] {
                *v = sigmoid_f32(*v);
            }
            for v in &mut zr[2 * h..3 * h] {
                *v = tanh_f32(*v);
            }
            for v in &mut zr[3 * h..] {
                *v = sigmoid_f32(*v);
            }
            let (ig, rest) = zr.split_at(h);
            let (fg, rest) = rest.split_at(h);
            let (gg, og) = rest.split_at(h);
            let cr = &mut c[b * h..(b + 1) * h];
            match c_prev {
                Some(cp) => {
                    for k in 0..h {
                        cr[k] = fg[k] * cp[b * h + k] + ig[k] * gg[k];
                    }
                }
                None => {
                    for k in 0..h {
                        cr[k] = ig[k] * gg[k];
                    }
                }
            }
            let tr = &mut tc[b * h..(b + 1) * h];
            let hr = &mut h_out[b * h..(b + 1) * h];
            for k in 0..h {
                let t = tanh_f32(cr[k]);
                tr[k] = t;
                hr[k] = og[k] * t;
            }
        }
    }
}

multiversion! {
    /// Backward of one LSTM step: from `dh` (`[B, H]`) and the running cell gradient `dc` (updated in
    /// place to the gradient for the previous step) writes the gate pre-activation gradients `dg`.
    fn lstm_cell_backward(
        gates: &[f32],
        tc: &[f32],
        c_prev: Option<&[f32]>,
        dh: &[f32],
        dc: &mut [f32],
        dg: &mut [f32],
        hidden: usize,
    ) {
        let h = hidden;
        for (b, (gr, dr)) in gates.chunks_exact(4 * h).zip(dg.chunks_exact_mut(4 * h)).enumerate() {
            for k in 0..h {
                let idx = b * h + k;
                let (ig, fg, gg, og) = (gr[k], gr[h + k], gr[2 * h + k], gr[3 * h + k]);
                let tcv = tc[idx];
                let cp = match c_prev {
                    Some(c) => c[idx],
                    None => 0.0,
                };
                let dhv = dh[idx];
                let dcv = dc[idx] + dhv * og * (1.0 - tcv * tcv);
                dr[k] = dcv * gg * ig * (1.0 - ig);
                dr[h + k] = dcv * cp * fg * (1.0 - fg);
                dr[2 * h + k] = dcv * ig * (1.0 - gg * gg);
                dr[3 * h + k] = dhv * tcv * og * (1.0 - og);
                dc[idx] = dcv * fg;
            }
        }
    }
}

/// 32-bit integer hash ("lowbias32", C. Wellons).
#[inline(always)]
fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

multiversion! {
    /// Dropout mask for one pass keyed by `key`: element `i` is 0 when
    /// `hash32(hash32(i ^ key_lo) + key_hi) < threshold`, else `keep`.
    fn dropout_mask(mask: &mut [f32], key: u64, threshold: u32, keep: f32) {
        let (lo, hi) = (key as u32, (key >> 32) as u32);
        for (i, m) in mask.iter_mut().enumerate() {
            let r = hash32(hash32(i as u32 ^ lo).wrapping_add(hi));
            *m = if r < threshold { 0.0 } else { keep };
        }
    }
}

multiversion! {
    /// Adam update (PyTorch order of operations), L2 weight decay added to the gradient.
    fn adam_update(
        params: &mut [f32],
        grads: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        b1: f32,
        b2: f32,
        step_size: f32,
        inv_bc2_sqrt: f32,
        eps: f32,
        wd: f32,
    ) {
        for (((p, &g), m), v) in params.iter_mut().zip(grads).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = g + wd * *p;
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let denom = v.sqrt() * inv_bc2_sqrt + eps;
            *p -= step_size * *m / denom;
            // Flush subnormal moments to zero (their contribution is below 1e-30 of a step) so
            // long-dead units do not slow every step down by an order of magnitude.
            if m.abs() < f32::MIN_POSITIVE {
                *m = 0.0;
            }
            if *v < f32::MIN_POSITIVE {
                *v = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_functions_match_libm() {
        let mut worst = [0.0f64; 3];
        for i in -4000..=4000 {
            let x = i as f32 * 0.005;
            let e = (exp_f32(x) as f64 - (x as f64).exp()).abs() / (x as f64).exp();
            let s = (sigmoid_f32(x) as f64 - 1.0 / (1.0 + (-(x as f64)).exp())).abs();
            let t = (tanh_f32(x) as f64 - (x as f64).tanh()).abs();
            worst = [worst[0].max(e), worst[1].max(s), worst[2].max(t)];
        }
        assert!(worst[0] < 3e-7, "exp rel err {}", worst[0]);
        assert!(worst[1] < 2e-7, "sigmoid abs err {}", worst[1]);
        assert!(worst[2] < 3e-7, "tanh abs err {}", worst[2]);
        assert!(exp_f32(200.0).is_finite() && exp_f32(-200.0) > 0.0);
        assert_eq!(tanh_f32(50.0), 1.0);
        assert_eq!(tanh_f32(-50.0), -1.0);
    }
}
