//! `cargo xtask perf`: the headline speed figures (placeholder until issue #10 lands).

/// Run the perf suite.
pub fn run(_quick: bool, _peers: bool) -> anyhow::Result<()> {
    anyhow::bail!("`perf` is not implemented yet (issue #10); nothing was run")
}
