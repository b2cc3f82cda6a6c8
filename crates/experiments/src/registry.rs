//! The registry of experiments: the list in `registry_table.rs` (shared with xtask) and the one
//! dispatch from a name to its study's `run`.

use crate::ExperimentOptions;
use anyhow::{Result, bail};

#[path = "registry_table.rs"]
mod table;

pub use table::{EXPERIMENTS, Entry, Status, find, names};

/// Run the experiment `name` with `opts`. An unknown or planned name is refused before any work.
pub fn run(name: &str, opts: &ExperimentOptions) -> Result<()> {
    let Some(entry) = find(name) else {
        bail!("unknown experiment `{name}`; expected one of {}", names());
    };
    match (entry.status, entry.name) {
        (Status::Runs, "q-vs-dqn") => crate::q_vs_dqn::run(opts),
        (Status::Runs, "brabo") => crate::brabo::run(opts),
        (Status::Runs, other) => bail!("experiment `{other}` is marked as running but has no dispatch"),
        (Status::Planned, _) => {
            bail!("experiment `{name}` is not implemented yet (planned, see {}); nothing was run", entry.doc)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_every_running_entry_dispatches() {
        let mut seen = std::collections::HashSet::new();
        for e in EXPERIMENTS {
            assert!(seen.insert(e.name), "{} listed twice", e.name);
        }
        let opts = ExperimentOptions {
            size: crate::Size::Quick,
            seeds: None,
            out: None,
            rest: vec!["--no-such-flag".into()],
            progress: false,
        };
        for e in EXPERIMENTS {
            let err = run(e.name, &opts).expect_err("a bad flag or a planned study is refused").to_string();
            match e.status {
                // Dispatched: the study's own parser refuses the flag (so no work ran).
                Status::Runs => {
                    assert!(!err.contains("no dispatch") && !err.contains("not implemented"), "{err}")
                }
                Status::Planned => assert!(err.contains("not implemented yet"), "{err}"),
            }
        }
        assert!(run("nope", &opts).unwrap_err().to_string().contains("unknown experiment `nope`"));
    }
}
