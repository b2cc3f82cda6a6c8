//! From the jobs' results to the headline: the paper's reward per step (slope through the origin
//! of cumulative total reward vs cumulative training steps) per seed, then mean ± 95 % CI over
//! seeds; the test metrics; the claims checked against the paper; `summary.json`'s layout and the
//! paper-vs-ours table.

use super::config::{Learner, Plan, SceneKind, obs_key};
use super::job::{JobResult, TrainRecord};
use crate::stats::{ci95_half_width, mean, slope_through_origin};
use serde_json::{Value, json};
use sim_worlds::miro::ObsMode;
use std::path::PathBuf;

/// The paper's reward per step (Fig. 12): DQN 3100/9486, Q-learning 2940/11750.
pub const PAPER_DQN: f64 = 3100.0 / 9486.0;
pub const PAPER_Q: f64 = 2940.0 / 11750.0;

/// Mean, 95 % half-width and the per-seed values.
#[derive(Debug, Clone, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub ci95: f64,
    pub per_seed: Vec<f64>,
}

impl Stat {
    pub fn of(xs: Vec<f64>) -> Stat {
        Stat { mean: mean(&xs), ci95: ci95_half_width(&xs), per_seed: xs }
    }
    pub fn json(&self) -> Value {
        json!({"mean": num(self.mean), "ci95": num(self.ci95), "per_seed": self.per_seed.iter().map(|v| num(*v)).collect::<Vec<_>>()})
    }
    /// `m ± ci` (or just `m` with one seed).
    pub fn show(&self, digits: usize) -> String {
        if self.ci95.is_finite() {
            format!("{:.digits$} ± {:.digits$}", self.mean, self.ci95)
        } else {
            format!("{:.digits$} (1 seed)", self.mean)
        }
    }
    pub fn contains(&self, v: f64) -> bool {
        self.ci95.is_finite() && (self.mean - v).abs() <= self.ci95
    }
}

/// JSON number, or null when not finite.
pub fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The steps at which the cumulative curve was sampled.
pub fn curve_steps(t: &TrainRecord) -> Vec<f64> {
    (1..=t.cum_reward.len()).map(|k| (k as u64 * t.curve_every) as f64).collect()
}

/// The paper's reward per step: least-squares slope through the origin of cumulative total reward
/// vs cumulative training steps, over the sampled curve.
pub fn reward_per_step(t: &TrainRecord) -> f64 {
    slope_through_origin(&curve_steps(t), &t.cum_reward)
}

/// Total reward / total steps (the slope of the chord to the last point).
pub fn overall_ratio(t: &TrainRecord) -> f64 {
    t.episodes.iter().map(|e| e.total_reward).sum::<f64>() / t.steps.max(1) as f64
}

/// Reward per step over the first and the last tenth of training, from the sampled curve.
pub fn tenths(t: &TrainRecord) -> (f64, f64) {
    let xs = curve_steps(t);
    let total: f64 = t.episodes.iter().map(|e| e.total_reward).sum();
    let n = t.steps as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    // first tenth: the last sample at or before n/10 (at least the first sample)
    let k1 = xs.iter().rposition(|&x| x <= n / 10.0).unwrap_or(0);
    let first = t.cum_reward[k1] / xs[k1];
    // last tenth: from the first sample at or after 0.9 n to the end
    let k9 = xs.iter().position(|&x| x >= 0.9 * n).unwrap_or(xs.len() - 1);
    let last = if n > xs[k9] { (total - t.cum_reward[k9]) / (n - xs[k9]) } else { f64::NAN };
    (first, last)
}

/// Mean of `f` over the first and last tenth of DQN's loss bins.
fn loss_rows_tenths(t: &TrainRecord, f: &dyn Fn(&rl_core::callbacks::LossRow) -> f64) -> (f64, f64) {
    let n = t.loss.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let k = (n / 10).max(1);
    let m = |rows: &[rl_core::callbacks::LossRow]| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
    (m(&t.loss[..k]), m(&t.loss[n - k..]))
}

/// Mean TD loss over the first and last tenth of DQN's loss bins.
pub fn loss_tenths(t: &TrainRecord) -> (f64, f64) {
    loss_rows_tenths(t, &|r| r.td_loss)
}

/// Mean Q-value (of the evaluation network on the sampled batches) over the first and last tenth.
pub fn q_mean_tenths(t: &TrainRecord) -> (f64, f64) {
    loss_rows_tenths(t, &|r| r.q_mean)
}

/// TD loss relative to the Q scale, mean loss / (mean Q)², over the first and last tenth: a loss
/// that grows only because the Q-values grow (towards r / (1 − γ)) keeps this flat.
pub fn loss_over_q2_tenths(t: &TrainRecord) -> (f64, f64) {
    let ((l0, l1), (q0, q1)) = (loss_tenths(t), q_mean_tenths(t));
    (l0 / (q0 * q0).max(1e-12), l1 / (q1 * q1).max(1e-12))
}

/// One scene's greedy-test figures of a learner, over seeds.
#[derive(Debug, Clone)]
pub struct SceneStats {
    pub scene: SceneKind,
    pub collisions_per_1000: Stat,
    pub coverage: Stat,
    pub forward_share: Stat,
    pub collision_free_share: Stat,
    pub collisions_total: u64,
    pub steps_total: u64,
    pub episodes_total: usize,
    pub collision_free_total: usize,
}

/// The aggregated figures of one learner on one observation pipeline.
#[derive(Debug, Clone)]
pub struct LearnerSummary {
    pub learner: Learner,
    pub seeds: Vec<u64>,
    pub reward_per_step: Stat,
    pub overall_ratio: Stat,
    pub first_tenth: Stat,
    pub last_tenth: Stat,
    pub train_collisions_per_1000: Stat,
    pub train_forward_share: Stat,
    pub states_visited: Stat,
    pub near_share: Stat,
    /// Per scene, in `SceneKind::ALL` order.
    pub test: Vec<SceneStats>,
    pub loss_first: Stat,
    pub loss_last: Stat,
    pub q_first: Stat,
    pub q_last: Stat,
    pub loss_q2_first: Stat,
    pub loss_q2_last: Stat,
}

impl LearnerSummary {
    pub fn of(learner: Learner, jobs: &[&JobResult]) -> LearnerSummary {
        let col = |f: &dyn Fn(&JobResult) -> f64| Stat::of(jobs.iter().map(|j| f(j)).collect());
        let test = SceneKind::ALL
            .iter()
            .map(|&sc| {
                let pick = |j: &JobResult| j.test.iter().find(|t| t.scene == sc).cloned();
                let tests: Vec<_> = jobs.iter().filter_map(|j| pick(j)).collect();
                SceneStats {
                    scene: sc,
                    collisions_per_1000: Stat::of(
                        tests.iter().map(|t| t.collisions_per_1000_steps).collect(),
                    ),
                    coverage: Stat::of(tests.iter().map(|t| t.coverage).collect()),
                    forward_share: Stat::of(tests.iter().map(|t| t.forward_share).collect()),
                    collision_free_share: Stat::of(tests.iter().map(|t| t.collision_free_share).collect()),
                    collisions_total: tests.iter().map(|t| t.collisions).sum(),
                    steps_total: tests.iter().map(|t| t.steps).sum(),
                    episodes_total: tests.iter().map(|t| t.episodes).sum(),
                    collision_free_total: tests.iter().map(|t| t.collision_free).sum(),
                }
            })
            .collect();
        LearnerSummary {
            learner,
            seeds: jobs.iter().map(|j| j.seed).collect(),
            reward_per_step: col(&|j| reward_per_step(&j.train)),
            overall_ratio: col(&|j| overall_ratio(&j.train)),
            first_tenth: col(&|j| tenths(&j.train).0),
            last_tenth: col(&|j| tenths(&j.train).1),
            train_collisions_per_1000: col(&|j| {
                j.train.collisions as f64 * 1000.0 / j.train.steps.max(1) as f64
            }),
            train_forward_share: col(&|j| j.train.forward_share),
            states_visited: col(&|j| j.train.states_visited as f64),
            near_share: col(&|j| j.train.near_share),
            test,
            loss_first: col(&|j| loss_tenths(&j.train).0),
            loss_last: col(&|j| loss_tenths(&j.train).1),
            q_first: col(&|j| q_mean_tenths(&j.train).0),
            q_last: col(&|j| q_mean_tenths(&j.train).1),
            loss_q2_first: col(&|j| loss_over_q2_tenths(&j.train).0),
            loss_q2_last: col(&|j| loss_over_q2_tenths(&j.train).1),
        }
    }

    pub fn scene(&self, sc: SceneKind) -> &SceneStats {
        // `test` always holds both scenes in SceneKind::ALL order
        &self.test[if sc == SceneKind::Room { 0 } else { 1 }]
    }

    pub fn json(&self) -> Value {
        let mut test = serde_json::Map::new();
        for t in &self.test {
            let (col, cov, fwd, free) =
                (&t.collisions_per_1000, &t.coverage, &t.forward_share, &t.collision_free_share);
            test.insert(
                t.scene.key().into(),
                json!({
                    "collision_free_share": num(free.mean),
                    "collision_free_share_ci95": num(free.ci95),
                    "collision_free_episodes": t.collision_free_total,
                    "episodes_total": t.episodes_total,
                    "collisions_per_1000_steps": num(col.mean),
                    "collisions_per_1000_steps_ci95": num(col.ci95),
                    "coverage": num(cov.mean),
                    "coverage_ci95": num(cov.ci95),
                    "forward_share": num(fwd.mean),
                    "forward_share_ci95": num(fwd.ci95),
                    "collisions_total": t.collisions_total,
                    "steps_total": t.steps_total,
                    "per_seed": {
                        "collision_free_share": free.json()["per_seed"],
                        "collisions_per_1000_steps": col.json()["per_seed"],
                        "coverage": cov.json()["per_seed"],
                        "forward_share": fwd.json()["per_seed"],
                    },
                }),
            );
        }
        let mut v = json!({
            "seeds": self.seeds,
            "reward_per_step": self.reward_per_step.json(),
            "reward_per_step_first_tenth": self.first_tenth.json(),
            "reward_per_step_last_tenth": self.last_tenth.json(),
            "total_reward_over_total_steps": self.overall_ratio.json(),
            "train_collisions_per_1000_steps": self.train_collisions_per_1000.json(),
            "train_forward_share": self.train_forward_share.json(),
            "train_q_states_visited": self.states_visited.json(),
            "train_share_all_cells_nearest_bin": self.near_share.json(),
            "test": Value::Object(test),
        });
        if self.learner == Learner::Dqn {
            v["td_loss_first_tenth"] = self.loss_first.json();
            v["td_loss_last_tenth"] = self.loss_last.json();
            v["q_mean_first_tenth"] = self.q_first.json();
            v["q_mean_last_tenth"] = self.q_last.json();
            v["td_loss_over_q2_first_tenth"] = self.loss_q2_first.json();
            v["td_loss_over_q2_last_tenth"] = self.loss_q2_last.json();
        }
        v
    }
}

/// One row of the paper-vs-ours table.
#[derive(Debug, Clone)]
pub struct Row {
    pub metric: String,
    pub paper: String,
    pub ours: String,
    /// `yes`, `no` or `—` (the paper gives nothing to compare).
    pub reproduced: String,
    /// Why, in a few words.
    pub note: String,
}

/// Everything about one observation pipeline.
#[derive(Debug, Clone)]
pub struct ObsSummary {
    pub obs: ObsMode,
    pub q: LearnerSummary,
    pub dqn: LearnerSummary,
    /// DQN − Q-learning reward per step, paired by seed.
    pub diff: Stat,
    pub rows: Vec<Row>,
    pub claims: Value,
}

fn yes(b: bool) -> String {
    if b { "yes".into() } else { "no".into() }
}

impl ObsSummary {
    pub fn of(obs: ObsMode, jobs: &[JobResult]) -> ObsSummary {
        let pick = |l: Learner| {
            let mut v: Vec<&JobResult> = jobs.iter().filter(|j| j.obs == obs && j.learner == l).collect();
            v.sort_by_key(|j| j.seed);
            v
        };
        let (qj, dj) = (pick(Learner::QLearning), pick(Learner::Dqn));
        let q = LearnerSummary::of(Learner::QLearning, &qj);
        let dqn = LearnerSummary::of(Learner::Dqn, &dj);
        let diff = Stat::of(
            dj.iter()
                .filter_map(|d| {
                    qj.iter()
                        .find(|q| q.seed == d.seed)
                        .map(|q| reward_per_step(&d.train) - reward_per_step(&q.train))
                })
                .collect(),
        );
        let mut rows = Vec::new();
        let level = |name: &str, paper: f64, s: &Stat| Row {
            metric: format!("reward per step, {name}"),
            paper: format!("{paper:.3}"),
            ours: s.show(3),
            reproduced: yes(s.contains(paper)),
            note: if s.contains(paper) {
                "the paper's value lies in our 95 % interval".into()
            } else {
                format!("the paper's value lies outside our 95 % interval ({:+.3})", s.mean - paper)
            },
        };
        rows.push(level("DQN", PAPER_DQN, &dqn.reward_per_step));
        rows.push(level("Q-learning", PAPER_Q, &q.reward_per_step));
        let significant = diff.ci95.is_finite() && diff.mean - diff.ci95 > 0.0;
        let beats = if diff.ci95.is_finite() { significant } else { diff.mean > 0.0 };
        rows.push(Row {
            metric: "DQN − Q-learning reward per step (DQN > Q)".into(),
            paper: format!("{:+.3}", PAPER_DQN - PAPER_Q),
            ours: diff.show(3),
            reproduced: yes(beats),
            note: if beats {
                "DQN earns more per step; the paired interval excludes 0".into()
            } else if diff.mean > 0.0 {
                "DQN earns more on average but the paired interval includes 0".into()
            } else {
                "DQN does not earn more per step than Q-learning".into()
            },
        });
        let falls = dqn.loss_last.mean < dqn.loss_first.mean;
        rows.push(Row {
            metric: "DQN TD loss, first → last tenth of training".into(),
            paper: "falls".into(),
            ours: format!("{} → {}", dqn.loss_first.show(3), dqn.loss_last.show(3)),
            reproduced: yes(falls),
            note: if falls { "the cost falls".into() } else { "the cost does not fall".into() },
        });
        let q2_falls = dqn.loss_q2_last.mean < dqn.loss_q2_first.mean;
        rows.push(Row {
            metric: "DQN TD loss / Q², first → last tenth".into(),
            paper: "—".into(),
            ours: format!("{} → {}", dqn.loss_q2_first.show(4), dqn.loss_q2_last.show(4)),
            reproduced: "—".into(),
            note: format!(
                "mean Q {} → {}; {}",
                dqn.q_first.show(2),
                dqn.q_last.show(2),
                if q2_falls {
                    "relative to the Q scale the cost falls"
                } else {
                    "the relative cost does not fall"
                }
            ),
        });
        for sc in SceneKind::ALL {
            for ls in [&dqn, &q] {
                let t = ls.scene(sc);
                let (n_col, n_steps) = (t.collisions_total, t.steps_total);
                let is_dqn = ls.learner == Learner::Dqn;
                rows.push(Row {
                    metric: format!("test collisions / 1000 steps, {}, {}", sc.key(), ls.learner.label()),
                    paper: if is_dqn { "0 (no collisions)".into() } else { "not reported".into() },
                    ours: t.collisions_per_1000.show(2),
                    reproduced: if is_dqn { yes(n_col == 0) } else { "—".into() },
                    note: format!("{n_col} collisions in {n_steps} greedy test steps"),
                });
                rows.push(Row {
                    metric: format!("collision-free test episodes, {}, {}", sc.key(), ls.learner.label()),
                    paper: if is_dqn { "all".into() } else { "not reported".into() },
                    ours: t.collision_free_share.show(2),
                    reproduced: if is_dqn {
                        yes(t.collision_free_total == t.episodes_total)
                    } else {
                        "—".into()
                    },
                    note: format!(
                        "{} of {} greedy episodes ran to the step limit without a collision",
                        t.collision_free_total, t.episodes_total
                    ),
                });
            }
        }
        for sc in SceneKind::ALL {
            for ls in [&dqn, &q] {
                let (cov, fwd) = (&ls.scene(sc).coverage, &ls.scene(sc).forward_share);
                let is_dqn = ls.learner == Learner::Dqn;
                rows.push(Row {
                    metric: format!("test coverage of free floor, {}, {}", sc.key(), ls.learner.label()),
                    paper: if is_dqn { "explores the room".into() } else { "not reported".into() },
                    ours: cov.show(3),
                    reproduced: "—".into(),
                    note: "share of free 0.25 m cells visited per episode".into(),
                });
                rows.push(Row {
                    metric: format!("test forward-action share, {}, {}", sc.key(), ls.learner.label()),
                    paper: if is_dqn { "primarily forward".into() } else { "not reported".into() },
                    ours: fwd.show(3),
                    reproduced: if is_dqn { yes(fwd.mean > 0.5) } else { "—".into() },
                    note: "share of greedy test actions that are `forward`".into(),
                });
            }
        }
        let room_c = dqn.scene(SceneKind::Room).collisions_total;
        let arena_c = dqn.scene(SceneKind::Arena).collisions_total;
        let claims = json!({
            "dqn_beats_q_learning": {
                "paper": {"dqn": PAPER_DQN, "q_learning": PAPER_Q},
                "difference": diff.json(),
                "reproduced": beats,
            },
            "no_test_collisions_dqn": {
                "room_collisions": room_c,
                "arena_collisions": arena_c,
                "reproduced": room_c == 0 && arena_c == 0,
            },
            "dqn_cost_falls": {
                "first_tenth": num(dqn.loss_first.mean),
                "last_tenth": num(dqn.loss_last.mean),
                "reproduced": falls,
            },
        });
        ObsSummary { obs, q, dqn, diff, rows, claims }
    }

    /// The `results`-level object of `summary.json` for this pipeline.
    pub fn json(&self, plan: &Plan) -> Value {
        json!({
            "obs": obs_key(self.obs),
            "train_steps": plan.train_steps,
            "seeds": plan.seeds,
            "results": {
                "q_learning": self.q.json(),
                "dqn": self.dqn.json(),
                "dqn_minus_q_learning_reward_per_step": self.diff.json(),
            },
            "claims": self.claims,
        })
    }
}

/// The table as aligned text (for the terminal).
pub fn text_table(title: &str, rows: &[Row]) -> String {
    let head = ["metric", "paper", "ours (mean ± 95 % CI)", "reproduced"];
    let cells: Vec<[String; 4]> = rows
        .iter()
        .map(|r| [r.metric.clone(), r.paper.clone(), r.ours.clone(), r.reproduced.clone()])
        .collect();
    let mut w = head.map(|h| h.chars().count());
    for c in &cells {
        for (k, s) in c.iter().enumerate() {
            w[k] = w[k].max(s.chars().count());
        }
    }
    let line = |c: &[String; 4]| {
        let mut s = String::new();
        for (k, v) in c.iter().enumerate() {
            let pad = w[k] - v.chars().count();
            s += v;
            s += &" ".repeat(pad + 2);
        }
        s.trim_end().to_string() + "\n"
    };
    let mut s = format!("{title}\n");
    s += &line(&head.map(String::from));
    s += &line(&w.map(|n| "-".repeat(n)));
    for c in &cells {
        s += &line(c);
    }
    s
}

/// The table as Markdown, with the notes.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| metric | paper | ours (mean ± 95 % CI) | reproduced | why |\n|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!("| {} | {} | {} | {} | {} |\n", r.metric, r.paper, r.ours, r.reproduced, r.note);
    }
    s
}

pub fn report_md(plan: &Plan, sums: &[ObsSummary], figs: &[PathBuf], wall_s: f64, git: &str) -> String {
    let mut s = format!(
        "# q-vs-dqn: Q-learning vs DQN for stereo-vision obstacle avoidance (docs/studies/q-vs-dqn.md)\n\n\
         Size `{}`, {} seeds ({:?}), {} training steps per learner and seed in `miro-room`, images {}×{}; \
         greedy tests: {} episode(s) of up to {} steps per scene; wall time {:.1} s; `git describe` {}.\n\n\
         Reward per step is computed the paper's way: the least-squares slope through the origin of cumulative \
         total reward vs cumulative training steps (sampled every {} steps), per seed, then mean ± 95 % \
         Student-t interval over seeds. The paper reports one run per learner (DQN 3100/9486 = 0.327, \
         Q-learning 2940/11750 = 0.25) and no interval.\n\n",
        plan.size,
        plan.seeds.len(),
        plan.seeds,
        plan.train_steps,
        plan.room.width,
        plan.room.height,
        plan.eval_episodes,
        plan.eval_steps,
        wall_s,
        git,
        plan.curve_every,
    );
    let r = &plan.room;
    s += &format!(
        "Choices the paper leaves open (flags of the study): bins in `{:?}` (`--bin-unit`), invalid pixels \
         `{:?}` (`--invalid-pixels`), matcher near limit {} m (`--stereo-near`), control period {} s \
         (`--control-period`), γ {} (`--gamma`), DQN hidden layers {:?} (`--hidden`), DQN input `{:?}` \
         (`--dqn-input`), BM uniqueness {} % (`--bm-uniqueness`), speckle filter window {} px / range {} \
         (1/16 px) (`--bm-speckle`; window −1: 0.7 % of the map); eyes {}° × {}°.\n\n",
        r.bin_unit,
        r.invalid_pixels,
        r.stereo_near_m,
        r.control_period,
        plan.dqn.gamma,
        plan.dqn.hidden,
        plan.dqn_input,
        r.bm_uniqueness_ratio,
        r.bm_speckle_window_size,
        r.bm_speckle_range,
        r.hfov_deg,
        r.vfov_deg,
    );
    if sums.len() > 1 {
        s += "With `--obs both`, `summary.json`'s top level is the stereo run (the paper's setting); \
              `by_obs.stereo` and `by_obs.depth` hold both pipelines in the same layout.\n\n";
    }
    for o in sums {
        s += &format!("## {} observations\n\n", obs_key(o.obs));
        s += &markdown_table(&o.rows);
        s += &format!(
            "\nTraining: reward per step over the first tenth {} and the last tenth {} (Q-learning), \
             {} → {} (DQN); total reward / total steps {} (Q-learning), {} (DQN); training collisions per \
             1000 steps {} (Q-learning), {} (DQN); forward share in training {} (Q-learning), {} (DQN). \
             Distinct Q-table states observed in training: {} (Q-learning run), {} (DQN run) of 216 000; \
             share of observations with all three cells in the first bin: {} / {}.\n\n",
            o.q.first_tenth.show(3),
            o.q.last_tenth.show(3),
            o.dqn.first_tenth.show(3),
            o.dqn.last_tenth.show(3),
            o.q.overall_ratio.show(3),
            o.dqn.overall_ratio.show(3),
            o.q.train_collisions_per_1000.show(2),
            o.dqn.train_collisions_per_1000.show(2),
            o.q.train_forward_share.show(3),
            o.dqn.train_forward_share.show(3),
            o.q.states_visited.show(0),
            o.dqn.states_visited.show(0),
            o.q.near_share.show(3),
            o.dqn.near_share.show(3),
        );
    }
    s += "## Why our numbers differ from the paper's\n\n\
          - The absolute level of reward per step depends on how often the robot collides and how much it \
          turns, which depends on the room (our 7 × 9 m room is walls plus boxes and cylinders, not the \
          paper's Gazebo furniture), the start poses and the length of training. An always-forward robot \
          in an open room earns close to 2 per step; turning in place earns 0.3 per step. The paper's \
          0.25–0.33 lies between, i.e. its robots turned a great deal or collided often during ~10 000 \
          steps of ε = 0.1 training.\n\
          - The Q table has 216 000 states; a few thousand to a few tens of thousands of steps visit only \
          a small share of them, and an unvisited state's greedy action is the first (turn left), so the \
          tabular policy spins wherever it has not learnt. DQN generalises over the 3 inputs, and sees \
          distances below 1.4 m (negative inputs) that the table folds into its first bin.\n\
          - The paper ran one training per learner; we report several seeds with an interval, so a \
          difference the paper saw in one run may or may not be significant here.\n\n";
    s += "## Figures\n\n";
    for f in figs {
        if let Some(n) = f.file_name() {
            s += &format!("- `{}`\n", n.to_string_lossy());
        }
    }
    s += "\nRoutes (`fig13_*`): the first seed's greedy test episodes over the floor plan (grey: \
          obstacles; green dot: start; red cross: collision; one colour per episode). `fig4_*`: left and \
          right eye (top), block-matching disparity of the rectified pair (middle), the stereo depth of the \
          cells' crop beside the ground-truth depth (bottom; 0–5 m).\n";
    s
}
