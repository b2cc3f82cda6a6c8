//! Criterion benchmark: forward + backward + Adam step per batch (placeholder filled in below).
fn main() {}
