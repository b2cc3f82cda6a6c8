//! Element-wise kernels (activations, the LSTM steps, reductions, dropout masks, the Adam update),
//! each compiled for every [`simd::Level`] by [`simd::multiversion!`] and run at [`simd::level()`],
//! and fast vectorisable `exp`, `sigmoid` and `tanh` (relative error about 1e-7, far inside the f32
//! tolerance of the PyTorch reference tests). Every level gives the same bits (tested against the
//! portable level).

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
    let r = (-n).mul_add(1.428_606_8e-6, (-n).mul_add(0.693_145_75, x));
    // Horner with fused multiply-adds (hardware FMA at the AVX levels; exact software FMA otherwise,
    // so every level rounds alike).
    let mut p = r.mul_add(0.001_388_889, 0.008_333_334);
    p = r.mul_add(p, 0.041_666_668);
    p = r.mul_add(p, 0.166_666_67);
    p = r.mul_add(p, 0.5);
    p = r.mul_add(p, 1.0);
    p = r.mul_add(p, 1.0);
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

simd::multiversion! {
    /// `dst[i] = tanh(src[i])`.
    pub(crate) fn tanh_slice / tanh_slice_at(dst: &mut [f32], src: &[f32]) {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = tanh_f32(s);
        }
    }
}

simd::multiversion! {
    /// One LSTM forward step in the feature-major layout: `gates` holds the four gate blocks (i, f, g,
    /// o) of `hidden` rows each, row stride `ld`; this step's columns are `col..col + bsz`, already
    /// holding the pre-activations. Activates them in place, writes the cell state and its tanh into
    /// `c_all` / `tc_all` (`[hidden, ld]`, same columns; the previous step's cell state is read from
    /// the `bsz` columns before when `has_prev`, else it is zero) and the hidden state into `h_out`
    /// (row `k` at `k·ldh + hcol`).
    pub(crate) fn lstm_step / lstm_step_at(
        gates: &mut [f32],
        ld: usize,
        col: usize,
        bsz: usize,
        hidden: usize,
        c_all: &mut [f32],
        tc_all: &mut [f32],
        has_prev: bool,
        h_out: &mut [f32],
        ldh: usize,
        hcol: usize,
    ) {
        let hl = hidden * ld;
        let (gi, rest) = gates.split_at_mut(hl);
        let (gf, rest) = rest.split_at_mut(hl);
        let (gg, go) = rest.split_at_mut(hl);
        for k in 0..hidden {
            let r = k * ld + col;
            let zi = &mut gi[r..r + bsz];
            let zf = &mut gf[r..r + bsz];
            let zg = &mut gg[r..r + bsz];
            let zo = &mut go[r..r + bsz];
            let tc = &mut tc_all[r..r + bsz];
            let hr = &mut h_out[k * ldh + hcol..k * ldh + hcol + bsz];
            for v in zi.iter_mut() {
                *v = sigmoid_f32(*v);
            }
            for v in zf.iter_mut() {
                *v = sigmoid_f32(*v);
            }
            for v in zo.iter_mut() {
                *v = sigmoid_f32(*v);
            }
            for v in zg.iter_mut() {
                *v = tanh_f32(*v);
            }
            let (before, from) = c_all.split_at_mut(r);
            let c = &mut from[..bsz];
            if has_prev {
                let cp = &before[r - bsz..r];
                for b in 0..bsz {
                    c[b] = zf[b] * cp[b] + zi[b] * zg[b];
                }
            } else {
                for b in 0..bsz {
                    c[b] = zi[b] * zg[b];
                }
            }
            for b in 0..bsz {
                let t = tanh_f32(c[b]);
                tc[b] = t;
                hr[b] = zo[b] * t;
            }
        }
    }
}

simd::multiversion! {
    /// Backward of [`lstm_step`] (same layout): from the hidden-state gradient `dh` and the running
    /// cell gradient `dc` (both `[hidden, bsz]`; `dc` is updated in place to the gradient for the
    /// previous step) writes the gate pre-activation gradients into `dz` (layout of `gates`).
    pub(crate) fn lstm_step_back / lstm_step_back_at(
        gates: &[f32],
        dz: &mut [f32],
        ld: usize,
        col: usize,
        bsz: usize,
        hidden: usize,
        c_all: &[f32],
        tc_all: &[f32],
        has_prev: bool,
        dh: &[f32],
        dc: &mut [f32],
    ) {
        let hl = hidden * ld;
        let (di, rest) = dz.split_at_mut(hl);
        let (df, rest) = rest.split_at_mut(hl);
        let (dg, dout) = rest.split_at_mut(hl);
        for k in 0..hidden {
            let r = k * ld + col;
            let gi = &gates[r..r + bsz];
            let gf = &gates[hl + r..hl + r + bsz];
            let gg = &gates[2 * hl + r..2 * hl + r + bsz];
            let go = &gates[3 * hl + r..3 * hl + r + bsz];
            let tc = &tc_all[r..r + bsz];
            let cp = if has_prev { &c_all[r - bsz..r] } else { &tc_all[r..r + bsz] };
            let dhk = &dh[k * bsz..(k + 1) * bsz];
            let dck = &mut dc[k * bsz..(k + 1) * bsz];
            let (dir, dfr) = (&mut di[r..r + bsz], &mut df[r..r + bsz]);
            let (dgr, dor) = (&mut dg[r..r + bsz], &mut dout[r..r + bsz]);
            let prev = if has_prev { 1.0 } else { 0.0 };
            for b in 0..bsz {
                let (i, f, g, o) = (gi[b], gf[b], gg[b], go[b]);
                let t = tc[b];
                let dhv = dhk[b];
                let dcv = dck[b] + dhv * o * (1.0 - t * t);
                dir[b] = dcv * g * i * (1.0 - i);
                // `prev` is exactly 0 or 1: with no previous step the forget-gate gradient is zero.
                dfr[b] = dcv * (prev * cp[b]) * f * (1.0 - f);
                dgr[b] = dcv * i * (1.0 - g * g);
                dor[b] = dhv * t * o * (1.0 - o);
                dck[b] = dcv * f;
            }
        }
    }
}

simd::multiversion! {
    /// `out[r] += Σ_j m[r·ld + j]` for `j < n` (sixteen partial sums per row, then added pairwise).
    pub(crate) fn row_sums_add / row_sums_add_at(m: &[f32], ld: usize, n: usize, out: &mut [f32]) {
        for (r, o) in out.iter_mut().enumerate() {
            let row = &m[r * ld..r * ld + n];
            let mut lanes = [0.0f32; 16];
            let mut chunks = row.chunks_exact(16);
            for ch in &mut chunks {
                for l in 0..16 {
                    lanes[l] += ch[l];
                }
            }
            for (l, &v) in chunks.remainder().iter().enumerate() {
                lanes[l] += v;
            }
            let mut w = 8;
            while w > 0 {
                for l in 0..w {
                    lanes[l] += lanes[l + w];
                }
                w /= 2;
            }
            *o += lanes[0];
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

simd::multiversion! {
    /// Dropout mask for one pass keyed by `key`: element `i` is 0 when
    /// `hash32(hash32(i ^ key_lo) + key_hi) < threshold`, else `keep`.
    pub(crate) fn dropout_mask / dropout_mask_at(mask: &mut [f32], key: u64, threshold: u32, keep: f32) {
        let (lo, hi) = (key as u32, (key >> 32) as u32);
        for (i, m) in mask.iter_mut().enumerate() {
            let r = hash32(hash32(i as u32 ^ lo).wrapping_add(hi));
            *m = if r < threshold { 0.0 } else { keep };
        }
    }
}

simd::multiversion! {
    /// Adam update (PyTorch order of operations), L2 weight decay added to the gradient.
    pub(crate) fn adam_update / adam_update_at(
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
        // One element, PyTorch's order of operations.
        #[inline(always)]
        #[allow(clippy::too_many_arguments)]
        fn one(p: &mut f32, g: f32, m: &mut f32, v: &mut f32, b1: f32, b2: f32, step_size: f32, inv_bc2_sqrt: f32, eps: f32) {
            let mn = b1 * *m + (1.0 - b1) * g;
            let vn = b2 * *v + (1.0 - b2) * g * g;
            let denom = vn.sqrt() * inv_bc2_sqrt + eps;
            *p -= step_size * mn / denom;
            // Flush subnormal moments to zero (their contribution is below 1e-30 of a step) so
            // long-dead units do not slow every step down by an order of magnitude. Selected
            // and stored once: a conditional store after the plain one compiled to masked
            // stores (`vmaskmovps`), microcoded on AMD Zen, ≈ half of the update's time.
            *m = if mn.abs() < f32::MIN_POSITIVE { 0.0 } else { mn };
            *v = if vn < f32::MIN_POSITIVE { 0.0 } else { vn };
        }
        // Where the gradient (with decay) and the first moment are both zero — units inactive
        // for long — the step is exactly `m = +0`, `p` unchanged, `v = b2·v` (flushed): the same
        // bits without the square root and the division. Taken for whole runs of 16 elements.
        const L: usize = 16;
        let n = params.len().min(grads.len()).min(m.len()).min(v.len());
        let full = n / L * L;
        let mut i = 0;
        while i < full {
            let p: &mut [f32; L] = (&mut params[i..i + L]).try_into().expect("L values");
            let g: &[f32; L] = grads[i..i + L].try_into().expect("L values");
            let mm: &mut [f32; L] = (&mut m[i..i + L]).try_into().expect("L values");
            let vv: &mut [f32; L] = (&mut v[i..i + L]).try_into().expect("L values");
            let mut gd = [0.0f32; L];
            let mut loud = 0u32;
            for l in 0..L {
                gd[l] = g[l] + wd * p[l];
                loud |= ((gd[l] != 0.0) | (mm[l] != 0.0)) as u32;
            }
            if loud == 0 {
                for x in vv.iter_mut() {
                    let y = b2 * *x;
                    *x = if y < f32::MIN_POSITIVE { 0.0 } else { y };
                }
                *mm = [0.0; L];
            } else {
                for l in 0..L {
                    one(&mut p[l], gd[l], &mut mm[l], &mut vv[l], b1, b2, step_size, inv_bc2_sqrt, eps);
                }
            }
            i += L;
        }
        for j in full..n {
            let g = grads[j] + wd * params[j];
            one(&mut params[j], g, &mut m[j], &mut v[j], b1, b2, step_size, inv_bc2_sqrt, eps);
        }
    }
}

simd::multiversion! {
    /// 2 × 2 max pooling with stride 2 over `planes` planes of `h × w` (`x`) into planes of
    /// `oh × ow` (`y`, `oh ≤ h / 2`, `ow ≤ w / 2`), `arg` the flat index into `x` of each output's
    /// value. The same values and indices as the window scan of `MaxPool2d` (first maximum wins,
    /// a NaN wins over any number, the last NaN over earlier ones): the window `a b / c d` is the
    /// scan's order, and that scan equals `pick(pick(a, b), pick(c, d))` with `pick(p, q) = q` when
    /// `q > p` or `q` is NaN, else `p`.
    pub(crate) fn max_pool_2x2 / max_pool_2x2_at(
        x: &[f32],
        planes: usize,
        h: usize,
        w: usize,
        oh: usize,
        ow: usize,
        y: &mut [f32],
        arg: &mut [u32],
    ) {
        for bc in 0..planes {
            for oy in 0..oh {
                let i0 = (bc * h + 2 * oy) * w;
                let r0 = &x[i0..i0 + 2 * ow];
                let r1 = &x[i0 + w..i0 + w + 2 * ow];
                let o0 = (bc * oh + oy) * ow;
                let yr = &mut y[o0..o0 + ow];
                let ar = &mut arg[o0..o0 + ow];
                let base = i0 as u32;
                let wu = w as u32;
                for (ox, (((yo, ao), p0), p1)) in
                    yr.iter_mut().zip(ar.iter_mut()).zip(r0.chunks_exact(2)).zip(r1.chunks_exact(2)).enumerate()
                {
                    let (a, b, c, d) = (p0[0], p0[1], p1[0], p1[1]);
                    let tb = b > a || b.is_nan();
                    let m1 = if tb { b } else { a };
                    let i1 = tb as u32;
                    let td = d > c || d.is_nan();
                    let m2 = if td { d } else { c };
                    let i2 = wu + td as u32;
                    let t = m2 > m1 || m2.is_nan();
                    *yo = if t { m2 } else { m1 };
                    *ao = base + 2 * ox as u32 + if t { i2 } else { i1 };
                }
            }
        }
    }
}

/// `Σ gᵢ²` in f64 (each square is exact in f64): 32 lanes, lane `l` summing the values at indices
/// `≡ l (mod 32)` in order, then the lanes added pairwise (`l + 16`, `l + 8`, …, `l + 1`). The
/// order is fixed, so every [`simd::Level`] gives the same bits.
pub(crate) fn sum_sq_f64(x: &[f32]) -> f64 {
    let mut out = 0.0;
    sum_sq_f64_into(x, &mut out);
    out
}

simd::multiversion! {
    /// [`sum_sq_f64`] writing its result to `out`.
    pub(crate) fn sum_sq_f64_into / sum_sq_f64_at(x: &[f32], out: &mut f64) {
        const L: usize = 32;
        let mut lanes = [0.0f64; L];
        let mut chunks = x.chunks_exact(L);
        for c in &mut chunks {
            for l in 0..L {
                let g = c[l] as f64;
                lanes[l] += g * g;
            }
        }
        for (l, &v) in lanes.iter_mut().zip(chunks.remainder()) {
            let g = v as f64;
            *l += g * g;
        }
        let mut w = L / 2;
        while w > 0 {
            for l in 0..w {
                lanes[l] += lanes[l + w];
            }
            w /= 2;
        }
        *out = lanes[0];
    }
}

simd::multiversion! {
    /// `x[i] *= s`.
    pub(crate) fn scale_slice / scale_slice_at(x: &mut [f32], s: f32) {
        for v in x.iter_mut() {
            *v *= s;
        }
    }
}

simd::multiversion! {
    /// `dst[i] = max(src[i], 0)` (Rust's `f32::max`: a NaN input gives 0).
    pub(crate) fn relu_slice / relu_slice_at(dst: &mut [f32], src: &[f32]) {
        for (o, &i) in dst.iter_mut().zip(src) {
            *o = i.max(0.0);
        }
    }
}

simd::multiversion! {
    /// ReLU backward: `gx[i] = gy[i]` where `y[i] > 0`, else 0.
    pub(crate) fn relu_back_slice / relu_back_slice_at(gx: &mut [f32], gy: &[f32], y: &[f32]) {
        for ((o, &g), &v) in gx.iter_mut().zip(gy).zip(y) {
            *o = if v > 0.0 { g } else { 0.0 };
        }
    }
}

simd::multiversion! {
    /// `acc[j] += x[r·n + j]` for every row `r` of `x` (`n = acc.len()`), rows in order.
    pub(crate) fn add_rows / add_rows_at(acc: &mut [f32], x: &[f32]) {
        let n = acc.len();
        if n == 0 {
            return;
        }
        for row in x.chunks_exact(n) {
            for (a, &v) in acc.iter_mut().zip(row) {
                *a += v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use simd::Level;

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 8.0 - 4.0
    }

    fn vec(seed: &mut u64, n: usize) -> Vec<f32> {
        (0..n).map(|_| lcg(seed)).collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Every multiversioned kernel gives bit-identical results at every level the CPU supports.
    #[test]
    fn kernels_agree_bitwise_across_levels() {
        let mut seed = 11u64;
        let (h, bsz, t_len) = (5, 19, 3);
        let ld = bsz * t_len;
        let gates0 = vec(&mut seed, 4 * h * ld);
        let dh = vec(&mut seed, h * bsz);
        let dc0 = vec(&mut seed, h * bsz);
        let mut outs: Vec<Vec<Vec<u32>>> = Vec::new();
        // the portable level first: the reference every level of this CPU must match
        let levels: Vec<Level> = std::iter::once(Level::Portable).chain(simd::levels()).collect();
        for &lv in &levels {
            let mut o = Vec::new();
            let mut gates = gates0.clone();
            let (mut c, mut tc, mut hs) = (vec![0.0; h * ld], vec![0.0; h * ld], vec![0.0; h * ld]);
            for t in 0..t_len {
                lstm_step_at(
                    lv,
                    &mut gates,
                    ld,
                    t * bsz,
                    bsz,
                    h,
                    &mut c,
                    &mut tc,
                    t > 0,
                    &mut hs,
                    ld,
                    t * bsz,
                );
            }
            let mut dz = vec![0.0; 4 * h * ld];
            let mut dc = dc0.clone();
            for t in (0..t_len).rev() {
                lstm_step_back_at(lv, &gates, &mut dz, ld, t * bsz, bsz, h, &c, &tc, t > 0, &dh, &mut dc);
            }
            let mut sums = vec![1.0; 4 * h];
            row_sums_add_at(lv, &dz, ld, ld - 2, &mut sums);
            let mut th = vec![0.0; 37];
            tanh_slice_at(lv, &mut th, &gates0[..37]);
            let mut mask = vec![0.0; 37];
            dropout_mask_at(lv, &mut mask, 0x1234_5678_9abc, 1 << 30, 1.25);
            let mut p = gates0[..41].to_vec();
            let (mut m, mut v) = (dh[..41].to_vec(), dc0[..41].iter().map(|x| x.abs()).collect::<Vec<_>>());
            adam_update_at(lv, &mut p, &gates0[41..82], &mut m, &mut v, 0.9, 0.999, 1e-3, 1.2, 1e-8, 0.01);
            let mut ss = [0.0f64; 3];
            for (i, len) in [0usize, 37, 4 * h * ld].into_iter().enumerate() {
                sum_sq_f64_at(lv, &gates0[..len], &mut ss[i]);
            }
            o.push(ss.iter().flat_map(|x| [x.to_bits() as u32, (x.to_bits() >> 32) as u32]).collect());
            let mut sc = gates0[..37].to_vec();
            scale_slice_at(lv, &mut sc, 0.37);
            let mut rl = vec![0.0; 37];
            relu_slice_at(lv, &mut rl, &gates0[..37]);
            let mut rb = vec![0.0; 37];
            relu_back_slice_at(lv, &mut rb, &dh[..37], &gates0[37..74]);
            let mut ar = gates0[..5].to_vec();
            add_rows_at(lv, &mut ar, &gates0[5..40]);
            o.push(bits(&rl));
            o.push(bits(&rb));
            o.push(bits(&ar));
            for x in [&gates, &c, &tc, &hs, &dz, &dc, &sums, &th, &mask, &p, &m, &v, &sc] {
                o.push(bits(x));
            }
            outs.push(o);
        }
        for (o, lv) in outs[1..].iter().zip(&levels[1..]) {
            assert_eq!(o, &outs[0], "{lv} differs from the portable level");
        }
    }

    /// Adam's shortcut for runs of zero gradient and zero first moment gives the bits of the plain
    /// per-element update (written out here, with the flush of subnormal moments as a
    /// conditional store after the plain one), at every level, with and without weight decay.
    #[test]
    fn adam_quiet_runs_match_the_plain_update() {
        let mut seed = 3u64;
        let n = 16 * 9 + 5;
        for wd in [0.0f32, 0.01] {
            let p0 = vec(&mut seed, n);
            let mut g0 = vec(&mut seed, n);
            let mut m0 = vec(&mut seed, n);
            let mut v0: Vec<f32> = vec(&mut seed, n).iter().map(|x| x.abs() * 1e-3).collect();
            for i in 0..n {
                // quiet runs: chunks 1, 3, 4 (all zero), chunk 6 zero but one m; the tail zero
                let c = i / 16;
                if [1, 3, 4, 6].contains(&c) || c >= 9 {
                    g0[i] = if i % 2 == 0 { 0.0 } else { -0.0 };
                    m0[i] = 0.0;
                }
            }
            m0[6 * 16 + 3] = 1e-3;
            // moments that turn subnormal in loud runs (flushed to zero), one of them negative
            for j in [2usize, 5, 2 * 16 + 7, 5 * 16] {
                g0[j] = 0.0;
                m0[j] = if j % 2 == 0 { 1.2e-38 } else { -1.2e-38 };
                v0[j] = 1.1e-38;
            }
            let (b1, b2, step, c, eps) = (0.9f32, 0.999f32, 1e-3f32, 1.3f32, 1e-8f32);
            let (mut pw, mut mw, mut vw) = (p0.clone(), m0.clone(), v0.clone());
            for i in 0..n {
                let g = g0[i] + wd * pw[i];
                mw[i] = b1 * mw[i] + (1.0 - b1) * g;
                vw[i] = b2 * vw[i] + (1.0 - b2) * g * g;
                let denom = vw[i].sqrt() * c + eps;
                pw[i] -= step * mw[i] / denom;
                if mw[i].abs() < f32::MIN_POSITIVE {
                    mw[i] = 0.0;
                }
                if vw[i] < f32::MIN_POSITIVE {
                    vw[i] = 0.0;
                }
            }
            if wd == 0.0 {
                assert!(mw[2] == 0.0 && mw[5] == 0.0 && vw[2] == 0.0, "the flush is exercised");
            }
            for lv in simd::levels() {
                let (mut p, mut m, mut v) = (p0.clone(), m0.clone(), v0.clone());
                adam_update_at(lv, &mut p, &g0, &mut m, &mut v, b1, b2, step, c, eps, wd);
                assert_eq!(bits(&p), bits(&pw), "{lv:?} wd {wd}: params");
                assert_eq!(bits(&m), bits(&mw), "{lv:?} wd {wd}: m");
                assert_eq!(bits(&v), bits(&vw), "{lv:?} wd {wd}: v");
            }
        }
    }

    /// The lane order of `sum_sq_f64`, written out, and a bound against a sequential f64 sum.
    #[test]
    fn sum_sq_f64_follows_its_lane_order() {
        let mut seed = 5u64;
        for n in [0usize, 1, 31, 32, 33, 100, 66_818] {
            let x = vec(&mut seed, n);
            let mut lanes = [0.0f64; 32];
            for (i, &g) in x.iter().enumerate() {
                lanes[i % 32] += g as f64 * g as f64;
            }
            let mut w = 16;
            while w > 0 {
                for l in 0..w {
                    lanes[l] += lanes[l + w];
                }
                w /= 2;
            }
            assert_eq!(sum_sq_f64(&x).to_bits(), lanes[0].to_bits(), "n {n}");
            let seq: f64 = x.iter().map(|&g| g as f64 * g as f64).sum();
            let rel = (sum_sq_f64(&x) - seq).abs() / seq.max(1e-300);
            // both orders are within n·2⁻⁵³ of the exact sum
            assert!(rel <= n as f64 * f64::EPSILON, "n {n}: relative difference {rel:e}");
        }
    }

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
