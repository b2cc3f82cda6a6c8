//! Experiment runners shared by the `runner` binary and the criterion benchmarks.
