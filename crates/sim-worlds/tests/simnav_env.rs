//! The SimNav worlds and task: the Generic map generator (connected tracks, a free spawn, one
//! obstacle per block, same seed → same map), the Env contract in both worlds, the reward's
//! maximum, collisions, and clear errors for bad scene files and settings.

mod common;

use common::drive;
use rl_core::{CheckConfig, Env, FrameStack, check_env};
use robots::Pose2;
use sim_worlds::simnav::{
    BlockKind, Contact, GenericMap, GenericMapConfig, MapKind, SimnavConfig, SimnavEnv, Struck, generate_map,
};
use sim_worlds::world::{Body, World};
use std::collections::{HashSet, VecDeque};

/// Cells of a `step`-metre grid over the map's blocks that the robot's disc can stand on and reach
/// from the spawn moving between 4-neighbours, and the blocks those cells lie in.
fn reachable_blocks(map: &GenericMap, radius: f32, step: f32) -> (usize, HashSet<usize>) {
    let world = World::new(map.scene.clone());
    let body = Body::cylinder(radius, 0.0, 0.5);
    let to_cell = |x: f32, y: f32| ((x / step).floor() as i64, (y / step).floor() as i64);
    let centre = |c: (i64, i64)| ((c.0 as f32 + 0.5) * step, (c.1 as f32 + 0.5) * step);
    let block_of =
        |x: f32, y: f32| (0..map.blocks.len()).find(|&i| map.block_rect(i).contains(glam::Vec2::new(x, y)));
    let start = to_cell(map.spawn.x as f32, map.spawn.y as f32);
    let mut seen = HashSet::from([start]);
    let mut queue = VecDeque::from([start]);
    let mut blocks = HashSet::new();
    while let Some(c) = queue.pop_front() {
        let (x, y) = centre(c);
        if let Some(b) = block_of(x, y) {
            blocks.insert(b);
        }
        for d in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let n = (c.0 + d.0, c.1 + d.1);
            let (nx, ny) = centre(n);
            if seen.contains(&n) || block_of(nx, ny).is_none() {
                continue;
            }
            if !world.body_collides(&body, Pose2::new(nx as f64, ny as f64, 0.0), 0.0) {
                seen.insert(n);
                queue.push_back(n);
            }
        }
    }
    (seen.len(), blocks)
}

#[test]
fn generated_maps_are_connected_with_a_free_spawn_and_one_obstacle_per_block() {
    let cfg = GenericMapConfig { blocks: 10, ..GenericMapConfig::default() };
    let radius = SimnavConfig::default().robot_radius_m;
    for seed in 0..12u64 {
        let m = generate_map(&cfg, seed).expect("a map");
        assert_eq!(m.blocks.len(), 10);
        assert_eq!(m.blocks[0].kind, BlockKind::Begin);
        assert_eq!(m.blocks[9].kind, BlockKind::End);
        for (i, b) in m.blocks.iter().enumerate().skip(1) {
            // consecutive blocks touch through the previous block's exit
            let p = m.blocks[i - 1];
            let d = [[1, 0], [0, 1], [-1, 0], [0, -1]][p.heading_out as usize];
            assert_eq!(b.cell, [p.cell[0] + d[0], p.cell[1] + d[1]], "seed {seed} block {i}");
            assert_eq!(b.heading_in, p.heading_out);
            let turn = (b.heading_out + 4 - b.heading_in) % 4;
            match b.kind {
                BlockKind::Straight | BlockKind::End => assert_eq!(turn, 0),
                BlockKind::Left => assert_eq!(turn, 1),
                BlockKind::Right => assert_eq!(turn, 3),
                BlockKind::Begin => panic!("a second begin block"),
            }
        }
        let cells: HashSet<[i32; 2]> = m.blocks.iter().map(|b| b.cell).collect();
        assert_eq!(cells.len(), 10, "seed {seed}: the track crosses itself");
        let obstacles = m.scene.objects.iter().filter(|o| o.tag.as_deref() == Some("obstacle")).count();
        assert_eq!(obstacles, 10, "one obstacle per block");
        for (i, b) in m.blocks.iter().enumerate() {
            let r = m.block_rect(i);
            let ([x, y], rad) = b.obstacle.expect("the default map has obstacles");
            assert!(rad >= cfg.obstacle_radius_m[0] && rad <= cfg.obstacle_radius_m[1]);
            assert!(r.contains(glam::Vec2::new(x, y)), "seed {seed}: obstacle {i} outside its block");
        }
        // the spawn is free, with room around it
        let world = World::new(m.scene.clone());
        let body = Body::cylinder(radius, 0.0, 0.5);
        assert!(world.body_clearance(&body, m.spawn, 0.0, 1.0) >= 0.3, "seed {seed}: spawn clearance");
        // every block, the end block included, is reachable from the spawn
        let (n, blocks) = reachable_blocks(&m, radius, 0.2);
        assert!(n > 100, "seed {seed}: only {n} reachable cells");
        assert_eq!(blocks.len(), 10, "seed {seed}: reachable blocks {blocks:?}");
    }
}

#[test]
fn the_reachability_check_can_fail() {
    // a robot wider than the track reaches nothing beyond its start cell
    let m = generate_map(&GenericMapConfig { blocks: 4, ..GenericMapConfig::default() }, 3).unwrap();
    let (n, blocks) = reachable_blocks(&m, 2.5, 0.2);
    assert_eq!(n, 1);
    assert_eq!(blocks.len(), 1);
}

#[test]
fn same_seed_same_map_bit_for_bit() {
    let cfg = GenericMapConfig::default();
    let a = generate_map(&cfg, 42).unwrap();
    let b = generate_map(&cfg, 42).unwrap();
    assert_eq!(a, b);
    let c = generate_map(&cfg, 43).unwrap();
    assert_ne!(a.blocks, c.blocks, "another seed, another map");
    // the episodes too: a Generic env reset with the same seed renders the same frames
    let conf = SimnavConfig { map: MapKind::Generic, image: 16, ..SimnavConfig::default() };
    let mut e1 = SimnavEnv::new(conf.clone(), 1).unwrap();
    let mut e2 = SimnavEnv::new(conf, 2).unwrap();
    let o1 = e1.reset(Some(9)).unwrap();
    let o2 = e2.reset(Some(9)).unwrap();
    assert_eq!(o1, o2);
    assert_eq!(e1.map().unwrap().blocks, e2.map().unwrap().blocks);
    for a in [0, 2, 4, 0, 1, 0] {
        let s1 = e1.step(a).unwrap();
        let s2 = e2.step(a).unwrap();
        assert_eq!(s1.obs, s2.obs);
        assert_eq!(s1.reward.to_bits(), s2.reward.to_bits());
    }
}

#[test]
fn env_contract_in_both_worlds_and_stacked() {
    for map in [MapKind::Corridor, MapKind::Generic] {
        let conf = SimnavConfig { map, image: 12, max_steps: 40, ..SimnavConfig::default() };
        let cfg = CheckConfig { seed: 5, max_steps: 60, episodes: 2 };
        let r =
            check_env(|| SimnavEnv::new(conf.clone(), 11).unwrap(), &cfg).expect("the Env contract holds");
        assert!(r.episodes_finished >= 3, "{map:?}: {r:?}");
        let r = check_env(|| FrameStack::new(SimnavEnv::new(conf.clone(), 11).unwrap(), 4), &cfg)
            .expect("the Env contract holds with 4 stacked frames");
        assert!(r.steps > 0);
    }
}

#[test]
fn the_ideal_episode_scores_exactly_ten_and_nothing_scores_more() {
    // an open floor: nothing to hit in 100 m
    let dir = std::env::temp_dir().join(format!("simnav-open-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("open.toml");
    std::fs::write(
        &file,
        r#"name = "open"
[bounds]
min = [0.0, 0.0]
max = [240.0, 240.0]
[floor]
material = "f"
[[materials]]
name = "f"
kind = "flat"
color = [0.5, 0.5, 0.5]
[[spawn]]
name = "robot"
min = [119.9, 119.9]
max = [120.1, 120.1]
yaw_deg = [0.0, 0.0]
"#,
    )
    .unwrap();
    let conf = SimnavConfig {
        corridor_scene: file.display().to_string(),
        image: 8,
        start_clearance_m: 0.0,
        ..SimnavConfig::default()
    };
    let mut env = SimnavEnv::new(conf.clone(), 0).unwrap();
    env.reset(Some(0)).unwrap();
    let x0 = env.pose().x;
    let mut total = 0.0;
    for t in 0..500 {
        let s = env.step(0).unwrap();
        total += s.reward;
        assert!(!s.terminated);
        assert_eq!(s.truncated, t == 499, "truncated at step {}", t + 1);
    }
    assert!((total - 10.0).abs() < 1e-9, "ideal episode {total}");
    // poses are kept at f32: at x ≈ 200 m half an ulp is 7.6 µm, so 500 steps drift at most 3.8 mm
    assert!((env.pose().x - x0 - 100.0).abs() < 4e-3, "drove 100 m: x = {} from {x0}", env.pose().x);
    // every other action earns less: cos(4θ) < 1 for a turn, v = 0 for a stay
    let best = conf.step_reward(0);
    assert!((best - 0.02).abs() < 1e-15);
    for a in 1..conf.n_actions() {
        assert!(conf.step_reward(a) < best, "action {a}");
    }
    assert!((conf.step_reward(2) - 0.02 * (40f64).to_radians().cos()).abs() < 1e-15);
    assert!((conf.step_reward(6) - 0.02 * (80f64).to_radians().cos()).abs() < 1e-15);
    assert_eq!(conf.step_reward(1), 0.0);
}

#[test]
fn a_collision_costs_ten_and_ends_the_episode() {
    let conf = SimnavConfig { image: 8, ..SimnavConfig::default() };
    let mut env = SimnavEnv::new(conf.clone(), 0).unwrap();
    env.reset(Some(1)).unwrap();
    // face the outer wall from the south strip and drive into it
    env.set_pose(Pose2::new(10.0, 1.05, -std::f64::consts::FRAC_PI_2));
    let mut hit = None;
    for t in 0..20 {
        let s = env.step(0).unwrap();
        if s.terminated {
            hit = Some((t, s.reward));
            break;
        }
        assert!((s.reward - 0.02).abs() < 1e-12);
    }
    let (t, r) = hit.expect("the wall is hit");
    assert_eq!(r, -10.0);
    // 1.05 m to the wall minus the 0.2 m radius: four free steps, the fifth touches it
    assert_eq!(t, 4, "hit at step {}", t + 1);
    assert!(env.pose().y > 0.19 && env.pose().y < 0.21, "stopped at the contact, y = {}", env.pose().y);
    let c = env.last_contact().expect("the contact is recorded").clone();
    assert_eq!((c.struck, c.object.as_str(), env.block()), (Struck::Wall, "wall_south", None), "{c:?}");
    assert!(env.step(0).is_err(), "a step after the end needs a reset");
    env.reset(Some(1)).unwrap();
    assert!(env.last_contact().is_none(), "a reset clears the contact");
}

/// Drive straight ahead from `from` until the episode ends; the contact it ended with.
fn drive_into(env: &mut SimnavEnv, from: Pose2) -> Option<Contact> {
    env.reset(Some(3)).unwrap();
    env.set_pose(from);
    for _ in 0..200 {
        let s = env.step(0).unwrap();
        if s.terminated || s.truncated {
            break;
        }
        assert!(env.last_contact().is_none(), "no contact before the collision");
    }
    env.last_contact().cloned()
}

#[test]
fn a_contact_names_what_was_struck_and_the_block_along_the_track() {
    let conf =
        SimnavConfig { map: MapKind::Generic, image: 8, map_per_episode: false, ..SimnavConfig::default() };
    let mut env = SimnavEnv::new(conf, 7).unwrap();
    env.reset(Some(3)).unwrap();
    let map = env.map().unwrap().clone();
    let mut hit = Vec::new();
    for k in [0, 1, 5, 9] {
        // from the block's centre line, 1 m short of the obstacle, facing it
        let ([ox, oy], r) = map.blocks[k].obstacle.expect("the default map has obstacles");
        let rect = map.block_rect(k);
        let (cx, cy) = ((rect.min.x + rect.max.x) / 2.0, (rect.min.y + rect.max.y) / 2.0);
        let (dx, dy) = (ox - cx, oy - cy);
        let yaw = if dx.abs() + dy.abs() < 1e-3 { 0.0 } else { dy.atan2(dx) as f64 };
        let back = (r + 1.0) as f64;
        let from = Pose2::new(ox as f64 - back * yaw.cos(), oy as f64 - back * yaw.sin(), yaw);
        if map.block_at(from.x as f32, from.y as f32) != Some(k)
            || env.world().body_collides(env.body(), from, 0.0)
        {
            continue;
        }
        let c = drive_into(&mut env, from).expect("the obstacle ahead is hit");
        assert_eq!(
            (c.struck, c.object.clone(), env.block()),
            (Struck::Obstacle, format!("obstacle_{k}"), Some(k)),
            "{c:?}"
        );
        hit.push(k);
    }
    assert!(hit.len() >= 3, "obstacles approached: {hit:?}");
    // the begin block is closed behind the spawn: turned round, the robot drives into its wall
    let s = map.spawn;
    let c = drive_into(&mut env, Pose2::new(s.x, s.y, s.yaw + std::f64::consts::PI))
        .expect("the back wall is hit");
    assert_eq!((c.struck, env.block()), (Struck::Wall, Some(0)), "{c:?}");
    assert!(c.object.starts_with("wall"), "{c:?}");
    assert_eq!(map.block_at(-1e4, -1e4), None);
}

#[test]
fn bad_scenes_and_settings_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("simnav-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("broken.toml");
    std::fs::write(&bad, "name = \"x\"\n[[objects]]\nname = 3\n").unwrap();
    let conf = SimnavConfig { corridor_scene: bad.display().to_string(), ..SimnavConfig::default() };
    let e = SimnavEnv::new(conf, 0).unwrap_err().to_string();
    assert!(e.contains("broken.toml"), "{e}");
    let nospawn = dir.join("nospawn.toml");
    std::fs::write(
        &nospawn,
        "name = \"n\"\n[bounds]\nmin = [0.0, 0.0]\nmax = [5.0, 5.0]\n[floor]\nmaterial = \"f\"\n[[materials]]\nname = \"f\"\nkind = \"flat\"\ncolor = [0.5, 0.5, 0.5]\n",
    )
    .unwrap();
    let conf = SimnavConfig { corridor_scene: nospawn.display().to_string(), ..SimnavConfig::default() };
    let e = SimnavEnv::new(conf, 0).unwrap_err().to_string();
    assert!(e.contains("robot"), "{e}");
    let e = SimnavEnv::new(SimnavConfig { image: 2, ..SimnavConfig::default() }, 0).unwrap_err().to_string();
    assert!(e.contains("image"), "{e}");
    let e = generate_map(&GenericMapConfig { blocks: 1, ..GenericMapConfig::default() }, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("generic.blocks"), "{e}");
    // a spawn gap that leaves the largest obstacle no place in the begin block is refused before
    // any map is drawn, not at the first unlucky radius
    // (1.5 m: 2.3 % of the places clear it for a 0.5 m obstacle; with obstacles up to 0.4 m, 12 %)
    let far = GenericMapConfig { spawn_gap_m: 1.5, ..GenericMapConfig::default() };
    let e = generate_map(&far, 0).unwrap_err().to_string();
    assert!(e.contains("generic.spawn_gap_m") && e.contains("radius 0.50"), "{e}");
    let small =
        GenericMapConfig { spawn_gap_m: 1.5, obstacle_radius_m: [0.15, 0.4], ..GenericMapConfig::default() };
    for seed in 0..200 {
        generate_map(&small, seed).expect("obstacles up to 0.4 m have room past a 1.5 m gap");
    }
    let tight = GenericMapConfig { block_m: 1.0, ..GenericMapConfig::default() };
    let e = generate_map(&tight, 0).unwrap_err().to_string();
    assert!(e.contains("generic.block_m"), "{e}");
}

#[test]
fn a_snapshot_restores_the_episode_bit_for_bit_with_a_map_per_episode() {
    // short episodes with collisions: the cut falls inside the second or third map
    let conf = SimnavConfig {
        map: MapKind::Generic,
        image: 12,
        max_steps: 9,
        map_per_episode: true,
        generic: GenericMapConfig { blocks: 5, ..GenericMapConfig::default() },
        ..SimnavConfig::default()
    };
    let n = conf.n_actions();
    let actions: Vec<usize> = (0..60).map(|i| (i * 5 + 1) % n).collect();
    for cut in [0, 13, 31] {
        let mut a = FrameStack::new(SimnavEnv::new(conf.clone(), 21).unwrap(), 4);
        a.reset(Some(21)).expect("reset");
        let mut live_a = true;
        drive(&mut a, &actions[..cut], &mut live_a);
        let snap = a.snapshot().expect("a snapshot");
        let mut b = FrameStack::new(SimnavEnv::new(conf.clone(), 21).unwrap(), 4);
        b.restore(&snap).expect("restore");
        let mut live_b = live_a;
        let rest = &actions[cut..];
        assert_eq!(drive(&mut b, rest, &mut live_b), drive(&mut a, rest, &mut live_a), "cut {cut}");
    }
}

#[test]
fn a_map_without_obstacles_has_the_track_of_the_same_seed_and_no_cylinders() {
    let with = GenericMapConfig { blocks: 12, ..GenericMapConfig::default() };
    let without = GenericMapConfig { obstacles: false, ..with.clone() };
    for seed in [0, 1, 17, 4242] {
        let (a, b) = (generate_map(&with, seed).unwrap(), generate_map(&without, seed).unwrap());
        assert_eq!(a.spawn, b.spawn);
        for (x, y) in a.blocks.iter().zip(&b.blocks) {
            assert_eq!(
                (x.cell, x.kind, x.heading_in, x.heading_out),
                (y.cell, y.kind, y.heading_in, y.heading_out)
            );
            assert!(x.obstacle.is_some() && y.obstacle.is_none(), "seed {seed}");
        }
        let tagged = |m: &GenericMap, tag: &str| {
            m.scene.objects.iter().filter(|o| o.tag.as_deref() == Some(tag)).count()
        };
        assert_eq!(tagged(&a, "obstacle"), 12);
        assert_eq!(tagged(&b, "obstacle"), 0, "seed {seed}");
        assert_eq!(tagged(&a, "wall"), tagged(&b, "wall"), "seed {seed}: the same walls");
        // every block reachable, and more floor than with the cylinders
        let (na, _) = reachable_blocks(&a, 0.2, 0.2);
        let (nb, blocks) = reachable_blocks(&b, 0.2, 0.2);
        assert_eq!(blocks.len(), 12, "seed {seed}");
        assert!(nb > na, "seed {seed}: {nb} reachable cells without obstacles, {na} with");
    }
    // a config with obstacles serialises as before the field existed; one without says so
    let json = serde_json::to_value(&with).unwrap();
    assert!(json.get("obstacles").is_none(), "{json}");
    assert_eq!(serde_json::to_value(&without).unwrap()["obstacles"], false);
    let back: GenericMapConfig = serde_json::from_value(json).unwrap();
    assert!(back.obstacles);
}
