//! The release binary that `cargo xtask experiment|train|perf` launches for the heavy work.

use anyhow::{Result, bail};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("experiment") => {
            let name = args.get(1).map(String::as_str).unwrap_or("");
            bail!("experiment `{name}` is not implemented yet (see the issues); nothing was run")
        }
        Some("train") => bail!("`train` is not implemented yet (issue #4); nothing was run"),
        Some("perf") => bail!("`perf` is not implemented yet (issue #10); nothing was run"),
        Some(other) => bail!("unknown runner task `{other}`; expected experiment, train or perf"),
        None => bail!("usage: runner <experiment|train|perf> ..."),
    }
}
