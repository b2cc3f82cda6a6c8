//! Experiment runners shared by the `runner` binary and the criterion benchmarks.
//!
//! - [`results`]: result folders, run ids, atomic writes, `config.json` provenance.
//! - [`stats`]: means, 95 % intervals over seeds, slopes through the origin.
//! - [`plot`]: PNG line charts with an embedded font (no system font needed).

pub mod experiments;
pub mod perf;
pub mod plot;
pub mod results;
pub mod stats;
