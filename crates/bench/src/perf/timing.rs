//! Wall-clock measurement: calibrate, warm up, then the median over repeats.

use anyhow::Result;
use std::time::Instant;

/// How long and how often to measure.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    /// Warm-up time before the first repeat (s).
    pub warmup_s: f64,
    /// Number of timed repeats (the median is reported).
    pub repeats: usize,
    /// Each repeat runs the work enough times to last at least this long (s).
    pub min_repeat_s: f64,
}

impl Plan {
    /// Default size: 15 repeats of ≥ 0.1 s after 0.3 s of warm-up.
    pub fn normal() -> Self {
        Plan { warmup_s: 0.3, repeats: 15, min_repeat_s: 0.1 }
    }
    /// `--quick`: 5 repeats of ≥ 0.02 s after 0.05 s of warm-up.
    pub fn quick() -> Self {
        Plan { warmup_s: 0.05, repeats: 5, min_repeat_s: 0.02 }
    }
}

/// The outcome of [`measure`]: seconds per call.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Median over repeats of the mean time per call (s).
    pub median_s: f64,
    /// Fastest and slowest repeat (s per call).
    pub min_s: f64,
    pub max_s: f64,
    /// Calls per repeat and repeats.
    pub calls: u64,
    pub repeats: usize,
}

/// Median of a slice (sorted copy); NaN for an empty slice.
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Times `f` (one item of work per call) after calibration and warm-up.
pub fn measure(plan: &Plan, mut f: impl FnMut() -> Result<()>) -> Result<Sample> {
    let t = Instant::now();
    f()?;
    let first = t.elapsed().as_secs_f64().max(1e-9);
    let calls = ((plan.min_repeat_s / first).ceil() as u64).clamp(1, 1 << 30);
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < plan.warmup_s {
        f()?;
    }
    let mut per_call = Vec::with_capacity(plan.repeats);
    for _ in 0..plan.repeats.max(1) {
        let t = Instant::now();
        for _ in 0..calls {
            f()?;
        }
        per_call.push(t.elapsed().as_secs_f64() / calls as f64);
    }
    let min_s = per_call.iter().copied().fold(f64::INFINITY, f64::min);
    let max_s = per_call.iter().copied().fold(0.0, f64::max);
    Ok(Sample { median_s: median(&per_call), min_s, max_s, calls, repeats: per_call.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn measure_counts_calls_and_propagates_errors() {
        let mut n = 0u64;
        let plan = Plan { warmup_s: 0.0, repeats: 3, min_repeat_s: 0.0 };
        let s = measure(&plan, || {
            n += 1;
            Ok(())
        })
        .unwrap();
        // one calibration call, no warm-up, 3 repeats of `calls` calls
        assert_eq!(n, 1 + 3 * s.calls);
        assert_eq!(s.repeats, 3);
        assert!(s.min_s <= s.median_s && s.median_s <= s.max_s);
        let e = measure(&plan, || anyhow::bail!("boom"));
        assert_eq!(e.unwrap_err().to_string(), "boom");
    }
}
