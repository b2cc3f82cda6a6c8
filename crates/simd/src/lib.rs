//! One SIMD dispatch for the whole workspace.
//!
//! Every hand-written kernel (nets, stereo-vision, the renderer) asks this crate which instruction
//! set to use: [`level()`] is detected once per process and cached; the environment variable
//! [`OVERRIDE_VAR`] (`VISION_AVOID_SIMD=portable|avx2|avx512`, read at the first call) caps it, e.g.
//! to compare paths or to profile the portable code. Tests run a kernel at each of [`levels()`]
//! through its `_at(level, ..)` entry point and compare the bits.
//!
//! [`multiversion!`] compiles one body three times (AVX-512, AVX2 + FMA, the baseline target) and
//! runs the copy of the requested level. The portable copy is an ordinary function without target
//! features, so it really is portable code, whatever CPU the tests run on.
//!
//! The crate has no dependencies.

use std::sync::atomic::{AtomicU8, Ordering};

/// The environment variable that caps [`level()`]: `portable`, `avx2` or `avx512`.
pub const OVERRIDE_VAR: &str = "VISION_AVOID_SIMD";

/// An instruction-set level a kernel can run at, best last (so `a <= b` means `a` is no wider).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Portable code for the baseline target (x86-64 SSE2, or any other architecture).
    Portable,
    /// x86-64 AVX2 + FMA.
    Avx2,
    /// x86-64 AVX-512 F, VL, DQ, BW (with AVX2 + FMA).
    Avx512,
}

impl Level {
    /// The name used by [`OVERRIDE_VAR`] and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Portable => "portable",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Parse a name of [`Level::as_str`].
    pub fn parse(s: &str) -> Option<Level> {
        match s.trim().to_ascii_lowercase().as_str() {
            "portable" | "base" | "none" => Some(Level::Portable),
            "avx2" => Some(Level::Avx2),
            "avx512" | "avx-512" => Some(Level::Avx512),
            _ => None,
        }
    }

    /// Whether this CPU can run code of this level.
    pub fn supported(self) -> bool {
        match self {
            Level::Portable => true,
            Level::Avx2 => has_avx2_fma(),
            Level::Avx512 => has_avx512(),
        }
    }

    /// Whether vector kernels (anything but the portable code) run at this level.
    pub fn is_vector(self) -> bool {
        self != Level::Portable
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn has_avx2_fma() -> bool {
    false
}

#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && has_avx2_fma()
}

#[cfg(not(target_arch = "x86_64"))]
fn has_avx512() -> bool {
    false
}

/// The best level this CPU supports, without the override.
pub fn detected() -> Level {
    if has_avx512() {
        Level::Avx512
    } else if has_avx2_fma() {
        Level::Avx2
    } else {
        Level::Portable
    }
}

/// The level kernels run at: [`detected()`] capped by [`OVERRIDE_VAR`]. Detected once per process;
/// an override naming no level is ignored with a message on stderr (never a panic).
#[inline]
pub fn level() -> Level {
    // 0 = not yet detected, else 1 + the level's index; a race only detects twice, same answer.
    static LEVEL: AtomicU8 = AtomicU8::new(0);
    const ALL: [Level; 3] = [Level::Portable, Level::Avx2, Level::Avx512];
    match LEVEL.load(Ordering::Relaxed) {
        0 => {
            let lv = detect_with_override();
            LEVEL.store(1 + lv as u8, Ordering::Relaxed);
            lv
        }
        i => ALL[usize::from(i - 1).min(2)],
    }
}

fn detect_with_override() -> Level {
    let best = detected();
    match std::env::var(OVERRIDE_VAR) {
        Ok(v) => match Level::parse(&v) {
            Some(cap) => best.min(cap),
            None => {
                eprintln!(
                    "{OVERRIDE_VAR}={v:?} names no level (expected portable, avx2 or avx512); using {best}"
                );
                best
            }
        },
        Err(_) => best,
    }
}

/// Every level this CPU can run, best first (for tests that compare kernels across levels).
pub fn levels() -> Vec<Level> {
    [Level::Avx512, Level::Avx2, Level::Portable].into_iter().filter(|l| l.supported()).collect()
}

/// Defines `$vis fn $name(..)` whose body is compiled three times — AVX-512, AVX2 + FMA and the
/// baseline target — and run at [`level()`], and `$vis fn $at(level, ..)` running the copy of the
/// given level (for tests comparing them). A level the CPU does not support falls back to the
/// portable copy. The bodies use no fused multiply-add unless written out, so all copies give
/// bit-identical results.
///
/// ```
/// simd::multiversion! {
///     /// Adds `b` to `a`.
///     pub fn add / add_at(a: &mut [f32], b: &[f32]) {
///         for (x, y) in a.iter_mut().zip(b) {
///             *x += *y;
///         }
///     }
/// }
/// let mut a = [1.0, 2.0];
/// add(&mut a, &[0.5, 0.5]);
/// add_at(simd::Level::Portable, &mut a, &[0.5, 0.5]);
/// assert_eq!(a, [2.0, 3.0]);
/// ```
#[macro_export]
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $at:ident ($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        #[inline]
        $vis fn $name($($arg: $ty),*) {
            $at($crate::level(), $($arg),*)
        }

        /// As the function without `_at`, at the given level (the portable copy if the CPU lacks it).
        #[allow(clippy::too_many_arguments, dead_code)]
        $vis fn $at(level: $crate::Level, $($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn fast512($($arg: $ty),*) $body
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn fast($($arg: $ty),*) $body
                match level {
                    // SAFETY: `supported()` checked that the CPU has AVX-512F/VL/DQ/BW, AVX2 and FMA.
                    $crate::Level::Avx512 if level.supported() => return unsafe { fast512($($arg),*) },
                    // SAFETY: `supported()` checked that the CPU has AVX2 and FMA.
                    $crate::Level::Avx2 if level.supported() => return unsafe { fast($($arg),*) },
                    _ => {}
                }
            }
            let _ = level;
            #[allow(clippy::too_many_arguments)]
            fn portable($($arg: $ty),*) $body
            portable($($arg),*)
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_supported_and_best_first() {
        let l = levels();
        assert_eq!(l.last(), Some(&Level::Portable));
        assert!(l.windows(2).all(|w| w[0] > w[1]));
        assert!(l.iter().all(|x| x.supported()));
        assert_eq!(l[0], detected());
        assert!(level() <= detected());
    }

    #[test]
    fn names_round_trip() {
        for l in [Level::Portable, Level::Avx2, Level::Avx512] {
            assert_eq!(Level::parse(l.as_str()), Some(l));
        }
        assert_eq!(Level::parse("sse9"), None);
    }

    multiversion! {
        fn fma_free_dot / fma_free_dot_at(a: &[f32], b: &[f32], out: &mut f32) {
            let mut s = 0.0f32;
            for (x, y) in a.iter().zip(b) {
                s += x * y;
            }
            *out = s;
        }
    }

    #[test]
    fn every_level_gives_the_same_bits() {
        let a: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut reference = 0.0;
        fma_free_dot_at(Level::Portable, &a, &b, &mut reference);
        for lv in levels() {
            let mut got = 0.0;
            fma_free_dot_at(lv, &a, &b, &mut got);
            assert_eq!(got.to_bits(), reference.to_bits(), "level {lv}");
        }
        let mut got = 0.0;
        fma_free_dot(&a, &b, &mut got);
        assert_eq!(got.to_bits(), reference.to_bits());
    }
}
