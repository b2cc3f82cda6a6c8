//! End-to-end run of the simnav experiment at its hidden `--tiny` size: both worlds, the three
//! policies, the γ sweep; checks the summary's keys and bounds, the figures, and that a rerun into
//! the same folder reuses every job.

use experiments::{RunArgs, simnav};
use serde_json::Value;

#[test]
fn tiny_simnav_end_to_end() {
    let dir = std::env::temp_dir().join(format!("experiments-simnav-tiny-{}", std::process::id()));
    let args = simnav::Args {
        run: RunArgs { tiny: true, out: Some(dir.clone()), no_progress: true, ..RunArgs::default() },
        ..simnav::Args::default()
    };
    simnav::run(&args).expect("the tiny simnav run succeeds");
    let s: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["experiment"], "simnav");
    // the best possible episode of the tiny size's 60 steps scores 10 too
    assert!((s["ideal_episode_reward"].as_f64().unwrap() - 10.0).abs() < 1e-9);
    let seeds = s["seeds"].as_array().unwrap().len();
    for p in ["p_cor", "p_gen4", "p_gen1"] {
        for m in ["corridor", "generic"] {
            let c = &s["table"][p][m];
            let mean = c["mean"].as_f64().unwrap_or_else(|| panic!("table.{p}.{m}.mean = {}", c["mean"]));
            assert!((-10.0..=10.0 + 1e-9).contains(&mean), "table.{p}.{m}.mean {mean}");
            assert!(c["ci95"].as_f64().is_some_and(f64::is_finite), "table.{p}.{m}.ci95");
            assert!(c["sd_episodes"].as_f64().is_some_and(|v| v >= 0.0));
            assert_eq!(c["per_seed"].as_array().unwrap().len(), seeds);
            assert!(c["paper"]["mean"].as_f64().is_some());
        }
    }
    assert_eq!(s["table"]["p_cor"]["corridor"]["paper"]["mean"], 9.84);
    // how the test episodes ended: the contacts the env recorded agree with the terminations the
    // evaluation counted, and only Generic maps have blocks
    let eval_episodes = s["eval_episodes"].as_u64().unwrap();
    let eval_steps = s["eval_steps"].as_u64().unwrap();
    let mut contacts = std::collections::HashMap::<(String, String), u64>::new();
    let csv = std::fs::read_to_string(dir.join("test_episodes.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("job,policy,gamma,dueling,seed,map,episode,steps,total_reward,struck,block")
    );
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 11, "{line}");
        let steps: u64 = f[7].parse().unwrap();
        assert!(["", "wall", "obstacle"].contains(&f[9]), "{line}");
        assert!(f[9].is_empty() || steps <= eval_steps, "{line}");
        assert!(
            !f[9].is_empty() || steps == eval_steps,
            "an episode short of its steps struck something: {line}"
        );
        assert_eq!(f[10].is_empty(), f[5] == "corridor", "{line}");
        if f[9] == "obstacle" {
            assert_eq!(f[5], "generic", "the Corridor has no obstacles: {line}");
        }
        if f[0].contains("_g0.95_dueling_") {
            *contacts.entry((f[1].to_string(), f[5].to_string())).or_default() += u64::from(!f[9].is_empty());
        }
    }
    for p in ["p_cor", "p_gen4", "p_gen1"] {
        for m in ["corridor", "generic"] {
            let e = &s["table"][p][m]["ends"];
            let n = e["episodes"].as_u64().unwrap();
            assert_eq!(n, eval_episodes * seeds as u64, "table.{p}.{m}.ends: {e}");
            let share = s["table"][p][m]["collision_share"].as_f64().unwrap();
            let col = e["collisions"].as_u64().unwrap();
            assert_eq!(col, (share * n as f64).round() as u64, "table.{p}.{m}: {e}");
            assert_eq!(contacts.get(&(p.to_string(), m.to_string())).copied().unwrap_or(0), col, "{p} {m}");
            let blocks: u64 =
                e["collision_blocks"].as_array().unwrap().iter().map(|b| b.as_u64().unwrap()).sum();
            assert_eq!(blocks, if m == "generic" { col } else { 0 }, "table.{p}.{m}: {e}");
            assert_eq!(e["end_block_mean"].as_f64().is_some(), m == "generic", "table.{p}.{m}: {e}");
        }
    }
    for p in ["p_cor", "p_gen4", "p_gen1"] {
        let t = &s["training"][p];
        assert_eq!(t["jobs"].as_u64(), Some(seeds as u64), "training.{p}: {t}");
        for k in ["late_collided_share", "late_episode_steps", "last_td_loss", "last_q_mean"] {
            assert!(t[k].as_f64().is_some_and(f64::is_finite), "training.{p}.{k}: {t}");
        }
    }
    let rows = s["gamma_sweep"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        assert!(r["test"]["mean"].as_f64().is_some(), "{r}");
    }
    for k in ["p_gen4_generalises", "single_frame_worse", "gamma_095_best"] {
        assert!(s["claims"][k]["reproduced"].is_boolean(), "claims.{k}");
    }
    for f in [
        "training_curves.png",
        "gamma_sweep.png",
        "route_p_cor_generic.png",
        "depth_corridor.png",
        "collisions_by_block.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    for f in ["config.json", "complete.json", "report.md", "train_episodes.csv", "test_episodes.csv"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("| P_Gen1 | generic | 6.90 |"), "{report}");
    // every job keeps its trained policy, loadable into the network its layer spec describes
    let mut policies = 0;
    for job in std::fs::read_dir(dir.join("jobs")).unwrap() {
        let p = job.unwrap().path().join("policy.safetensors");
        let net = nets::Sequential::from_safetensors(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let fresh = nets::Sequential::new(net.specs(), 0).unwrap();
        assert_ne!(
            net.params(),
            fresh.params(),
            "{}: the trained weights differ from a fresh net's",
            p.display()
        );
        policies += 1;
    }
    assert_eq!(policies, 5 * seeds, "3 Table 3.1 jobs and 2 more γ values per seed");
    // the same plan again: every job reused, the same table bit for bit
    simnav::run(&args).expect("the rerun succeeds");
    let done: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("complete.json")).unwrap()).unwrap();
    assert_eq!(done["jobs_reused"], done["jobs"], "{done}");
    // the reused jobs' training time carries over: the run's total, not this sitting's
    let train_s = s["jobs_train_s"].as_f64().expect("summary.jobs_train_s");
    assert!(train_s > 0.0, "{train_s}");
    assert_eq!(done["jobs_train_s"].as_f64(), Some(train_s), "{done}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains(&format!("reused {} of the {} jobs", done["jobs"], done["jobs"])), "{report}");
    let s2: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["table"], s2["table"]);
    // `--policies p-gen4` without the γ sweep trains only P_Gen4's jobs, and they are the same jobs:
    // its cells equal the whole run's bit for bit; the others' are empty, their claims undecided
    let dir_g4 = dir.with_extension("p_gen4");
    let only = simnav::Args {
        run: RunArgs { out: Some(dir_g4.clone()), ..args.run.clone() },
        policies: Some(vec![simnav::Policy::PGen4]),
        gamma_sweep: Some(vec![0.95]),
        ..args.clone()
    };
    simnav::run(&only).expect("the P_Gen4-only run succeeds");
    let s3: Value =
        serde_json::from_str(&std::fs::read_to_string(dir_g4.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s3["table"]["p_gen4"], s["table"]["p_gen4"]);
    for p in ["p_cor", "p_gen1"] {
        for m in ["corridor", "generic"] {
            assert!(s3["table"][p][m]["mean"].is_null(), "table.{p}.{m}: {}", s3["table"][p][m]);
            assert_eq!(s3["table"][p][m]["per_seed"].as_array().map(Vec::len), Some(0));
        }
    }
    assert!(s3["claims"]["single_frame_worse"]["reproduced"].is_null(), "{}", s3["claims"]);
    assert!(s3["claims"]["p_gen4_generalises"]["reproduced"].is_boolean(), "{}", s3["claims"]);
    assert_eq!(std::fs::read_dir(dir_g4.join("jobs")).unwrap().count(), seeds);
    let report = std::fs::read_to_string(dir_g4.join("report.md")).unwrap();
    assert!(report.contains("| P_Cor | generic |") && report.contains("not trained in this run"), "{report}");
    let config: Value =
        serde_json::from_str(&std::fs::read_to_string(dir_g4.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["plan"]["policies"], serde_json::json!(["p_gen4"]), "{config}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir_g4);
}

#[test]
fn bad_flags_are_refused_before_work() {
    let mk = |f: fn(&mut simnav::Args)| {
        let mut a =
            simnav::Args { run: RunArgs { tiny: true, ..RunArgs::default() }, ..simnav::Args::default() };
        f(&mut a);
        simnav::Plan::from_args(&a).map(|_| ()).unwrap_err().to_string()
    };
    assert!(mk(|a| a.gamma = Some(1.5)).contains("--gamma"));
    assert!(mk(|a| a.dropout = Some(1.0)).contains("--dropout"));
    assert!(mk(|a| a.image = Some(16)).contains("cnn.conv[1]"));
    assert!(mk(|a| a.explore_fraction = Some(2.0)).contains("--explore-fraction"));
    assert!(mk(|a| a.spawn_gap = Some(-1.0)).contains("spawn_gap_m"));
    assert!(mk(|a| a.spawn_gap = Some(1.5)).contains("spawn_gap_m"), "no room for a 0.5 m obstacle");
    let ok = simnav::Args {
        run: RunArgs { tiny: true, ..RunArgs::default() },
        spawn_gap: Some(1.2),
        ..simnav::Args::default()
    };
    assert_eq!(simnav::Plan::from_args(&ok).unwrap().generic.generic.spawn_gap_m, 1.2);
    assert!(mk(|a| a.policies = Some(Vec::new())).contains("--policies"));
    assert!(mk(|a| a.obstacle_radius = Some(vec![0.2])).contains("--obstacle-radius"));
    assert!(mk(|a| a.obstacle_radius = Some(vec![0.1, 0.2, 0.3])).contains("--obstacle-radius"));
    assert!(mk(|a| a.obstacle_radius = Some(vec![0.3, 0.2])).contains("obstacle_radius_m"));
    assert!(mk(|a| a.obstacle_radius = Some(vec![0.0, 0.2])).contains("obstacle_radius_m"));
    assert!(
        mk(|a| a.obstacle_radius = Some(vec![0.2, 2.0])).contains("generic.block_m"),
        "no room in a block"
    );
    assert!(mk(|a| a.hfov = Some(10.0)).contains("hfov_deg"));
    assert!(mk(|a| a.hfov = Some(170.0)).contains("hfov_deg"));
    assert!(mk(|a| a.hfov = Some(f64::NAN)).contains("hfov_deg"));
    assert!(mk(|a| a.max_depth = Some(0.0)).contains("max_depth_m"));
    assert!(mk(|a| a.max_depth = Some(f32::INFINITY)).contains("max_depth_m"));
    // the flags as a user types them: the policies in Table 3.1's order, each once
    let argv: Vec<String> = [
        "--tiny",
        "--policies",
        "p-gen1,p-gen4,p-gen1",
        "--obstacle-radius",
        "0.15,0.3",
        "--no-obstacles",
        "--hfov",
        "120",
        "--max-depth",
        "4",
    ]
    .map(String::from)
    .to_vec();
    let parsed: simnav::Args = experiments::parse_args("simnav", &argv).expect("the flags parse");
    let plan = simnav::Plan::from_args(&parsed).unwrap();
    assert_eq!(plan.policies, [simnav::Policy::PGen4, simnav::Policy::PGen1]);
    assert_eq!(plan.generic.generic.obstacle_radius_m, [0.15, 0.3]);
    assert!(!plan.generic.generic.obstacles);
    for world in [&plan.corridor, &plan.generic] {
        assert_eq!((world.hfov_deg, world.max_depth_m), (120.0, 4.0));
    }
    let default = simnav::Plan::from_args(&ok).unwrap();
    assert!(default.generic.generic.obstacles, "obstacles by default");
    assert_eq!((default.generic.hfov_deg, default.generic.max_depth_m), (90.0, 10.0));
}
