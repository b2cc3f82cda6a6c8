//! This machine's measured peaks on one core: clock (dependent integer adds), f32/f64 FMA
//! throughput (independent vector FMAs, AVX-512 / AVX2 / scalar as the CPU offers) and copy
//! bandwidth (a large `copy_from_slice`, counting bytes read + written).

use std::hint::black_box;
use std::time::Instant;

/// Measured peaks of one core.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Peaks {
    /// Core clock from a chain of dependent adds, one per cycle (GHz).
    pub clock_ghz: f64,
    /// f32 FMA throughput, counting 2 FLOPs per lane (GFLOP/s).
    pub f32_gflops: f64,
    /// f64 FMA throughput (GFLOP/s).
    pub f64_gflops: f64,
    /// Vector width used by the FMA loop (f32 lanes).
    pub f32_lanes: usize,
    /// Copy bandwidth of a buffer much larger than the caches, read + written (GB/s).
    pub copy_gbs: f64,
    /// Bytes copied per repeat.
    pub copy_bytes: usize,
}

fn best_of(reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    (0..reps).map(|_| f()).fold(0.0, f64::max)
}

/// Clock estimate: a chain of dependent integer adds runs at one add per cycle, so adds per
/// second = cycles per second (x86-64: 16 `add` instructions per loop in inline assembly, so the
/// compiler cannot fold them; elsewhere a plain loop, less exact).
fn clock_ghz(iters: u64) -> f64 {
    best_of(5, || {
        let t = Instant::now();
        let mut x = black_box(1u64);
        let k = black_box(3u64);
        for _ in 0..iters / 16 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: register-only arithmetic, no memory access.
            unsafe {
                std::arch::asm!(
                    "add {x}, {k}", "add {x}, {k}", "add {x}, {k}", "add {x}, {k}",
                    "add {x}, {k}", "add {x}, {k}", "add {x}, {k}", "add {x}, {k}",
                    "add {x}, {k}", "add {x}, {k}", "add {x}, {k}", "add {x}, {k}",
                    "add {x}, {k}", "add {x}, {k}", "add {x}, {k}", "add {x}, {k}",
                    x = inout(reg) x, k = in(reg) k, options(nomem, nostack)
                );
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                for _ in 0..16 {
                    x = black_box(x.wrapping_add(k));
                }
            }
        }
        black_box(x);
        (iters / 16 * 16) as f64 / t.elapsed().as_secs_f64() / 1e9
    })
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f")]
    pub unsafe fn fma512_ps(iters: u64) -> f32 {
        let m = _mm512_set1_ps(0.999_999);
        let c = _mm512_set1_ps(1e-7);
        let mut a = [_mm512_set1_ps(1.0); 12];
        for _ in 0..iters {
            for v in a.iter_mut() {
                *v = _mm512_fmadd_ps(*v, m, c);
            }
        }
        let mut s = _mm512_setzero_ps();
        for v in a {
            s = _mm512_add_ps(s, v);
        }
        _mm512_reduce_add_ps(s)
    }

    #[target_feature(enable = "avx512f")]
    pub unsafe fn fma512_pd(iters: u64) -> f64 {
        let m = _mm512_set1_pd(0.999_999);
        let c = _mm512_set1_pd(1e-7);
        let mut a = [_mm512_set1_pd(1.0); 12];
        for _ in 0..iters {
            for v in a.iter_mut() {
                *v = _mm512_fmadd_pd(*v, m, c);
            }
        }
        let mut s = _mm512_setzero_pd();
        for v in a {
            s = _mm512_add_pd(s, v);
        }
        _mm512_reduce_add_pd(s)
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn fma256_ps(iters: u64) -> f32 {
        let m = _mm256_set1_ps(0.999_999);
        let c = _mm256_set1_ps(1e-7);
        let mut a = [_mm256_set1_ps(1.0); 12];
        for _ in 0..iters {
            for v in a.iter_mut() {
                *v = _mm256_fmadd_ps(*v, m, c);
            }
        }
        let mut out = [0f32; 8];
        let mut s = _mm256_setzero_ps();
        for v in a {
            s = _mm256_add_ps(s, v);
        }
        // SAFETY: `out` holds 8 f32, exactly one unaligned 256-bit store.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), s) };
        out.iter().sum()
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn fma256_pd(iters: u64) -> f64 {
        let m = _mm256_set1_pd(0.999_999);
        let c = _mm256_set1_pd(1e-7);
        let mut a = [_mm256_set1_pd(1.0); 12];
        for _ in 0..iters {
            for v in a.iter_mut() {
                *v = _mm256_fmadd_pd(*v, m, c);
            }
        }
        let mut out = [0f64; 4];
        let mut s = _mm256_setzero_pd();
        for v in a {
            s = _mm256_add_pd(s, v);
        }
        // SAFETY: `out` holds 4 f64, exactly one unaligned 256-bit store.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), s) };
        out.iter().sum()
    }
}

fn scalar_fma(iters: u64) -> f32 {
    let mut a = [1.0f32; 12];
    for _ in 0..iters {
        for v in a.iter_mut() {
            *v = v.mul_add(0.999_999, 1e-7);
        }
    }
    a.iter().sum()
}

/// (f32 GFLOP/s, f64 GFLOP/s, f32 lanes): 12 independent accumulators, 2 FLOPs per lane and FMA.
fn fma_gflops(iters: u64) -> (f64, f64, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        let time = |f: &dyn Fn() -> f64, flops: f64| {
            best_of(5, || {
                let t = Instant::now();
                black_box(f());
                flops / t.elapsed().as_secs_f64() / 1e9
            })
        };
        // The hardware's peak, so the detected level, not `simd::level()` (the override caps
        // kernels, not what the core can do). The 512-bit loop needs only AVX-512F; requiring the
        // workspace's AVX-512 level (F/VL/DQ/BW) only sends AVX-512F-only CPUs (Xeon Phi) to the
        // AVX2 loop.
        let detected = ::simd::detected();
        if detected >= ::simd::Level::Avx512 {
            let s = time(
                // SAFETY: `detected()` found AVX-512F (with VL/DQ/BW, AVX2 and FMA).
                &|| unsafe { simd::fma512_ps(black_box(iters)) } as f64,
                (iters * 12 * 16 * 2) as f64,
            );
            // SAFETY: as above.
            let d = time(&|| unsafe { simd::fma512_pd(black_box(iters)) }, (iters * 12 * 8 * 2) as f64);
            return (s, d, 16);
        }
        if detected >= ::simd::Level::Avx2 {
            let s = time(
                // SAFETY: `detected()` found AVX2 and FMA.
                &|| unsafe { simd::fma256_ps(black_box(iters)) } as f64,
                (iters * 12 * 8 * 2) as f64,
            );
            // SAFETY: as above.
            let d = time(&|| unsafe { simd::fma256_pd(black_box(iters)) }, (iters * 12 * 4 * 2) as f64);
            return (s, d, 8);
        }
    }
    let s = best_of(5, || {
        let t = Instant::now();
        black_box(scalar_fma(black_box(iters)));
        (iters * 12 * 2) as f64 / t.elapsed().as_secs_f64() / 1e9
    });
    (s, s, 1)
}

fn copy_gbs(bytes: usize) -> f64 {
    let n = bytes / 8;
    let src: Vec<u64> = (0..n as u64).collect();
    let mut dst = vec![0u64; n];
    dst.copy_from_slice(&src); // touch the pages
    best_of(5, || {
        let t = Instant::now();
        dst.copy_from_slice(black_box(&src));
        black_box(&dst);
        (2 * n * 8) as f64 / t.elapsed().as_secs_f64() / 1e9
    })
}

/// Measures the peaks (about 1 s; `quick`: about 0.3 s with a 64 MiB instead of 256 MiB buffer).
pub fn measure(quick: bool) -> Peaks {
    let clock_ghz = clock_ghz(if quick { 100_000_000 } else { 400_000_000 });
    let (f32_gflops, f64_gflops, f32_lanes) = fma_gflops(if quick { 2_000_000 } else { 10_000_000 });
    let copy_bytes = if quick { 64 << 20 } else { 256 << 20 };
    Peaks { clock_ghz, f32_gflops, f64_gflops, f32_lanes, copy_gbs: copy_gbs(copy_bytes), copy_bytes }
}

#[cfg(test)]
mod tests {
    #[test]
    fn fma_kernels_compute_the_same_recurrence() {
        // x ← 0.999999·x + 1e-7 from 1, 100 times, summed over 12 accumulators
        let mut x = 1.0f32;
        for _ in 0..100 {
            x = x.mul_add(0.999_999, 1e-7);
        }
        assert!((super::scalar_fma(100) - 12.0 * x).abs() < 1e-4);
        #[cfg(target_arch = "x86_64")]
        if ::simd::Level::Avx2.supported() {
            // SAFETY: `supported()` checked AVX2 and FMA.
            let v = unsafe { super::simd::fma256_ps(100) };
            assert!((v - 8.0 * 12.0 * x).abs() < 1e-3, "{v}");
        }
    }
}
