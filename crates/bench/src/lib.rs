//! Benchmarks and speed figures: the `perf` binary behind `cargo xtask perf` (headline figures,
//! peers, machine peaks), and the work items shared by the criterion and instruction-count benches.
//!
//! Nothing here runs a study: the experiments live in `crates/experiments`.

pub mod perf;
