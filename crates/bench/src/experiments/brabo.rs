//! Placeholder until the experiment lands: it runs nothing and says so.

use super::ExperimentOptions;

/// Run the experiment.
pub fn run(_opts: &ExperimentOptions) -> anyhow::Result<()> {
    anyhow::bail!("experiment `brabo` is not implemented yet; nothing was run")
}
