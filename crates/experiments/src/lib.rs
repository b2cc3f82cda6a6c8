//! The five studies the workspace reproduces, one module each with the same layout, all driven
//! through [`ExperimentOptions`] and listed once in [`registry`].
//!
//! Each study's parameters, our decisions where its paper is silent, and what reproducing it means
//! are in `docs/studies/<name>.md`. Study presets (the paper's settings) live here and nowhere else:
//! the libraries keep neutral, documented defaults.
//!
//! - [`results`]: result folders, run ids, atomic writes, `config.json` provenance.
//! - [`stats`]: means, 95 % intervals over seeds, slopes through the origin.
//! - [`plot`]: PNG line charts with an embedded font (no system font needed).

use std::path::PathBuf;

pub mod brabo;
pub mod plot;
pub mod q_vs_dqn;
pub mod registry;
pub mod results;
pub mod stats;
pub mod train;

/// The three sizes every experiment offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    /// Minutes on 2 cores; used by tests and CI smoke runs.
    Quick,
    /// About ten minutes or less on 2 cores.
    Default,
    /// The paper's scale.
    Full,
}

impl Size {
    pub fn as_str(self) -> &'static str {
        match self {
            Size::Quick => "quick",
            Size::Default => "default",
            Size::Full => "full",
        }
    }
}

/// What `cargo xtask experiment <name> …` passes to an experiment.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    pub size: Size,
    /// `--seeds N`; `None` means the size's default.
    pub seeds: Option<usize>,
    /// `--out DIR`; `None` means `results/<name>/<run-id>/`.
    pub out: Option<PathBuf>,
    /// Experiment-specific flags (e.g. `--obs depth`), parsed by the experiment itself.
    pub rest: Vec<String>,
    /// Show progress bars (off in tests).
    pub progress: bool,
}

impl ExperimentOptions {
    /// The output folder: `--out`, or `results/<name>/<name>__<size>__<time>/` under the workspace.
    pub fn out_dir(&self, name: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            crate::results::workspace_root().join("results").join(name).join(format!(
                "{name}__{}__{}",
                self.size.as_str(),
                crate::results::now_stamp()
            ))
        })
    }
}
