//! The registry of experiments: the list in `registry_table.rs` (shared with xtask) and the one
//! dispatch from a name to its study's `run`, from its command line ([`run`]) or from a resolved
//! configuration with one seed ([`run_config`], a sweep job).

use anyhow::{Context, Result, anyhow, bail};
use serde_json::{Value, json};
use std::path::Path;

#[path = "registry_table.rs"]
mod table;

pub use table::{EXPERIMENTS, Entry, Status, find, names};

/// Run the experiment `name` with its command-line arguments `argv` (after the name). An unknown
/// or planned name, or arguments its parser refuses, fail before any work.
pub fn run(name: &str, argv: &[String]) -> Result<()> {
    let Some(entry) = find(name) else {
        bail!("unknown experiment `{name}`; expected one of {}", names());
    };
    match (entry.status, entry.name) {
        (Status::Runs, "q-vs-dqn") => crate::q_vs_dqn::run(&crate::parse_args(name, argv)?),
        (Status::Runs, "brabo") => crate::brabo::run(&crate::parse_args(name, argv)?),
        (Status::Runs, "robobo") => crate::robobo::run(&crate::parse_args(name, argv)?),
        (Status::Runs, "simnav") => crate::simnav::run(&crate::parse_args(name, argv)?),
        (Status::Runs, "uav") => crate::uav::run(&crate::parse_args(name, argv)?),
        (Status::Runs, other) => bail!("experiment `{other}` is marked as running but has no dispatch"),
        (Status::Planned, _) => {
            bail!("experiment `{name}` is not implemented yet (planned, see {}); nothing was run", entry.doc)
        }
    }
}

/// Whether the jobs of experiment `name` write checkpoints mid-job (`--checkpoint-minutes`,
/// `--stop-after-minutes`, `--report-so-far`; the others' jobs take minutes and refuse these
/// flags): the runner then turns on [`crate::job_checkpoint::stop_on_signals`].
pub fn checkpoints_mid_job(name: &str) -> bool {
    matches!(name, "simnav" | "uav")
}

/// The [`crate::RunArgs`] fields a sweep sets for each job itself (a sweep file may not).
pub const SWEEP_OWNED: &[&str] = &["out", "fresh", "force", "no_progress", "seeds", "first_seed"];

/// The configuration of `name` with no flags: its `Args` as clap defaults them, serialised, with
/// the flattened [`crate::RunArgs`] fields at the top level (`quick`, `tiny`, …), as a sweep file
/// names them.
pub fn default_config(name: &str) -> Result<Value> {
    match runs(name)? {
        "q-vs-dqn" => default_of::<crate::q_vs_dqn::Args>(name),
        "brabo" => default_of::<crate::brabo::Args>(name),
        "simnav" => default_of::<crate::simnav::Args>(name),
        "robobo" => default_of::<crate::robobo::Args>(name),
        "uav" => default_of::<crate::uav::Args>(name),
        other => bail!("experiment `{other}` is marked as running but has no dispatch"),
    }
}

/// Check a whole configuration of `name` (the flat form of [`default_config`], the
/// sweep-owned keys left at their defaults) and return it resolved: deserialised into the study's
/// `Args` (a value of the wrong type is refused), passed through its command-line parser (ranges
/// and conflicts are refused, with clap's message naming the flag), and serialised again (so `1`
/// and `1.0` for a float give the same resolved config).
pub fn resolve_config(name: &str, config: &Value) -> Result<Value> {
    match runs(name)? {
        "q-vs-dqn" => resolve_of::<crate::q_vs_dqn::Args>(name, config),
        "brabo" => resolve_of::<crate::brabo::Args>(name, config),
        "simnav" => resolve_of::<crate::simnav::Args>(name, config),
        "robobo" => resolve_of::<crate::robobo::Args>(name, config),
        "uav" => resolve_of::<crate::uav::Args>(name, config),
        other => bail!("experiment `{other}` is marked as running but has no dispatch"),
    }
}

/// Run `name` with a resolved `config` ([`resolve_config`]) and one `seed` into the run folder
/// `out` (`--seeds 1 --first-seed <seed> --out <out> --no-progress`): one sweep job.
pub fn run_config(name: &str, config: &Value, seed: u64, out: &Path) -> Result<()> {
    let mut c = config.clone();
    let o = c.as_object_mut().ok_or_else(|| anyhow!("{name}: a configuration must be a table"))?;
    o.insert("out".into(), json!(out));
    o.insert("seeds".into(), json!(1));
    o.insert("first_seed".into(), json!(seed));
    o.insert("no_progress".into(), json!(true));
    o.insert("fresh".into(), json!(false));
    o.insert("force".into(), json!(false));
    match runs(name)? {
        "q-vs-dqn" => crate::q_vs_dqn::run(&args_of(name, &c)?),
        "brabo" => crate::brabo::run(&args_of(name, &c)?),
        "simnav" => crate::simnav::run(&args_of(name, &c)?),
        "robobo" => crate::robobo::run(&args_of(name, &c)?),
        "uav" => crate::uav::run(&args_of(name, &c)?),
        other => bail!("experiment `{other}` is marked as running but has no dispatch"),
    }
}

/// The entry's name if it runs, else the refusal [`run`] gives.
fn runs(name: &str) -> Result<&'static str> {
    let Some(entry) = find(name) else {
        bail!("unknown experiment `{name}`; expected one of {}", names());
    };
    if entry.status == Status::Planned {
        bail!("experiment `{name}` is not implemented yet (planned, see {}); nothing was run", entry.doc);
    }
    Ok(entry.name)
}

/// The names of [`crate::RunArgs`]' fields (flattened into every study's `Args` as `run`).
fn run_arg_names() -> Vec<String> {
    match serde_json::to_value(crate::RunArgs::default()) {
        Ok(Value::Object(o)) => o.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// `{"run": {quick, ...}, "obs": ...}` → `{quick, ..., obs}`.
fn flatten_run(v: Value) -> Result<Value> {
    let Value::Object(mut o) = v else { bail!("a study's Args must serialise to a table") };
    if let Some(Value::Object(run)) = o.remove("run") {
        for (k, x) in run {
            if o.insert(k.clone(), x).is_some() {
                bail!("`{k}` is both a field of RunArgs and of the study's Args");
            }
        }
    }
    Ok(Value::Object(o))
}

/// The inverse of [`flatten_run`].
fn nest_run(v: &Value) -> Result<Value> {
    let Value::Object(o) = v else { bail!("a configuration must be a table, not {v}") };
    let names = run_arg_names();
    let (mut top, mut run) = (serde_json::Map::new(), serde_json::Map::new());
    for (k, x) in o {
        if names.contains(k) {
            run.insert(k.clone(), x.clone());
        } else {
            top.insert(k.clone(), x.clone());
        }
    }
    top.insert("run".into(), Value::Object(run));
    Ok(Value::Object(top))
}

fn default_of<A>(name: &str) -> Result<Value>
where
    A: clap::Args + serde::Serialize,
{
    let a: A = crate::parse_args(name, &[])?;
    flatten_run(serde_json::to_value(&a).context("serialising the default Args")?)
}

fn args_of<A: serde::de::DeserializeOwned>(name: &str, config: &Value) -> Result<A> {
    serde_json::from_value(nest_run(config)?).map_err(|e| anyhow!("{name}: {e}"))
}

/// The command line that gives `config` (flat form): `--key value` per set key, a flag for
/// `true`, nothing for `false` or null, `--key v1 v2` for a list.
fn to_argv(config: &Value) -> Result<Vec<String>> {
    let Value::Object(o) = config else { bail!("a configuration must be a table") };
    let mut argv = Vec::new();
    for (k, v) in o {
        let flag = format!("--{}", k.replace('_', "-"));
        let text = |x: &Value| match x {
            Value::String(s) => Ok(s.clone()),
            Value::Number(n) => Ok(n.to_string()),
            Value::Bool(b) => Ok(b.to_string()),
            other => Err(anyhow!("`{k}`: {other} cannot be given on the command line")),
        };
        match v {
            Value::Null | Value::Bool(false) => {}
            Value::Bool(true) => argv.push(flag),
            Value::Array(xs) => {
                argv.push(flag);
                for x in xs {
                    argv.push(text(x)?);
                }
            }
            x => {
                argv.push(flag);
                argv.push(text(x)?);
            }
        }
    }
    Ok(argv)
}

fn resolve_of<A>(name: &str, config: &Value) -> Result<Value>
where
    A: clap::Args + serde::Serialize + serde::de::DeserializeOwned + PartialEq,
{
    let a: A = args_of(name, config)?;
    let resolved = flatten_run(serde_json::to_value(&a).context("serialising the Args")?)?;
    let argv = to_argv(&resolved)?;
    let parsed: A = crate::parse_args(name, &argv).map_err(|e| {
        let msg = e.downcast_ref::<clap::Error>().map_or_else(|| e.to_string(), |c| c.to_string());
        let first = msg.lines().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string();
        anyhow!(
            "{name}: the configuration is refused by the experiment's flags ({}): {first}",
            argv.join(" ")
        )
    })?;
    if parsed != a {
        let p = flatten_run(serde_json::to_value(&parsed)?)?;
        let d = crate::results::first_differences(&resolved, &p, 3);
        bail!("{name}: the configuration does not survive its own command line ({argv:?}): {d:?}");
    }
    Ok(resolved)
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
        let argv = vec!["--no-such-flag".to_string()];
        for e in EXPERIMENTS {
            let err = run(e.name, &argv).expect_err("a bad flag or a planned study is refused").to_string();
            match e.status {
                // Dispatched: the study's own parser refuses the flag (so no work ran).
                Status::Runs => {
                    assert!(err.contains("unexpected argument '--no-such-flag'"), "{}: {err}", e.name)
                }
                Status::Planned => assert!(err.contains("not implemented yet"), "{err}"),
            }
        }
        assert!(run("nope", &argv).unwrap_err().to_string().contains("unknown experiment `nope`"));
    }
}
