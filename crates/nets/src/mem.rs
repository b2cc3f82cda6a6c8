//! Memory estimates: what a configuration would allocate, compared with what the machine has, so a
//! huge width or buffer is refused with the estimate instead of aborting on allocation.
//!
//! [`machine_bytes`] reads `MemTotal` from `/proc/meminfo` (16 GiB where that file is absent);
//! [`check_fits`] refuses an estimate above it with [`TooLarge`], whose message reads e.g.
//! "buffer_size 1000000000000 needs ~4.0 TB; this machine has 24.0 GB".

/// The fallback when the machine's memory cannot be read.
const FALLBACK_BYTES: u64 = 16 << 30;

/// An estimate that exceeds the machine's memory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} needs ~{}; this machine has {}", human_bytes(*.need), human_bytes(*.have))]
pub struct TooLarge {
    /// The key and value the estimate is for (`"buffer_size 1000000"`).
    pub what: String,
    /// Bytes needed (saturated at `u128::MAX`).
    pub need: u128,
    /// Bytes the machine has.
    pub have: u128,
}

/// Total memory of this machine in bytes.
pub fn machine_bytes() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("MemTotal:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|kb| kb.parse::<u64>().ok())
                    .map(|kb| kb.saturating_mul(1024))
            })
        })
        .unwrap_or(FALLBACK_BYTES)
}

/// Bytes in decimal units, one decimal (`"4.0 TB"`).
pub fn human_bytes(b: u128) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 { format!("{b} B") } else { format!("{v:.1} {}", units[u]) }
}

/// `Err` when `need` bytes exceed the machine's memory.
pub fn check_fits(what: impl Into<String>, need: u128) -> Result<(), TooLarge> {
    let have = machine_bytes() as u128;
    if need > have { Err(TooLarge { what: what.into(), need, have }) } else { Ok(()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_terabyte_is_refused_with_the_estimate() {
        let e = check_fits("buffer_size 1000000000000", 4_000_000_000_000_000).unwrap_err();
        let m = e.to_string();
        assert!(m.starts_with("buffer_size 1000000000000 needs ~4.0 PB; this machine has"), "{m}");
        assert!(check_fits("small", 1024).is_ok());
        assert_eq!(human_bytes(12), "12 B");
    }
}
