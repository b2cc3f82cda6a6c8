//! The unit tests' random numbers: one xorshift64 stream per seed (no dependency, the same
//! sequence on every machine).

/// A xorshift64 generator started at `seed` (which must not be 0).
pub(crate) fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}
