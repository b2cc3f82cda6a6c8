//! Table 3.1 beside ours, the γ sweep, and the paper's claims checked: the numbers of
//! `summary.json`, the text table printed at the end and `report.md`.

use super::config::{Plan, Policy};
use super::job::{EpisodeRow, JobResult, MapTest};
use crate::stats::{ci95_half_width, mean};
use serde_json::{Value, json};
use sim_worlds::simnav::{MapKind, Struck};
use std::path::PathBuf;

/// Table 3.1 of the paper: (policy, world) → (mean, SD over 100 episodes).
pub const PAPER: [(Policy, MapKind, f64, f64); 6] = [
    (Policy::PCor, MapKind::Corridor, 9.84, 0.035),
    (Policy::PGen4, MapKind::Corridor, 9.78, 0.083),
    (Policy::PGen1, MapKind::Corridor, 6.73, 3.40),
    (Policy::PCor, MapKind::Generic, 9.25, 1.47),
    (Policy::PGen4, MapKind::Generic, 9.72, 0.81),
    (Policy::PGen1, MapKind::Generic, 6.90, 2.65),
];

/// The paper's best discount (Fig. 3.5).
pub const PAPER_BEST_GAMMA: f32 = 0.95;

/// One cell of the cross-evaluation over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub policy: Policy,
    pub map: MapKind,
    /// Each seed's mean test reward.
    pub per_seed: Vec<f64>,
    /// Mean over seeds and its 95 % half-width (Student t over seeds).
    pub mean: f64,
    pub ci95: f64,
    /// Mean over seeds of the SD over episodes (the paper's SD column).
    pub sd_episodes: f64,
    /// Share of test episodes ended by a collision.
    pub collision_share: f64,
    pub forward_share: f64,
    pub ends: Ends,
    pub paper_mean: f64,
    pub paper_sd: f64,
}

/// How a cell's test episodes ended, over the jobs that recorded it (results written before the
/// ends were recorded have none): what the collisions struck, and in a Generic map where along the
/// track the episodes ended.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Ends {
    /// Test episodes with a recorded end.
    pub episodes: usize,
    pub collisions: usize,
    /// Collisions that struck an obstacle (the rest struck a wall).
    pub struck_obstacle: usize,
    /// Generic maps: collisions by the track block they happened in (index 0 = the begin block).
    pub collision_blocks: Vec<usize>,
    /// Generic maps: the mean track block the episodes ended in (NaN elsewhere).
    pub end_block_mean: f64,
}

impl Ends {
    fn of(tests: &[&MapTest]) -> Ends {
        let mut e = Ends { end_block_mean: f64::NAN, ..Ends::default() };
        let mut blocks = Vec::new();
        for end in tests.iter().flat_map(|t| &t.ends) {
            e.episodes += 1;
            if let Some(b) = end.block {
                blocks.push(b as f64);
            }
            if let Some(struck) = end.struck {
                e.collisions += 1;
                e.struck_obstacle += usize::from(struck == Struck::Obstacle);
                if let Some(b) = end.block {
                    let b = b as usize;
                    if e.collision_blocks.len() <= b {
                        e.collision_blocks.resize(b + 1, 0);
                    }
                    e.collision_blocks[b] += 1;
                }
            }
        }
        if !blocks.is_empty() {
            e.end_block_mean = mean(&blocks);
        }
        e
    }

    /// Share of the collisions that struck an obstacle (NaN without collisions).
    pub fn obstacle_share(&self) -> f64 {
        if self.collisions == 0 { f64::NAN } else { self.struck_obstacle as f64 / self.collisions as f64 }
    }

    /// The median track block of the collisions (the lower middle one; NaN without any).
    pub fn collision_block_median(&self) -> f64 {
        let n: usize = self.collision_blocks.iter().sum();
        if n == 0 {
            return f64::NAN;
        }
        let mut seen = 0;
        for (b, &c) in self.collision_blocks.iter().enumerate() {
            seen += c;
            if 2 * seen >= n {
                return b as f64;
            }
        }
        f64::NAN
    }
}

/// One γ of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct GammaRow {
    pub gamma: f32,
    pub dueling: bool,
    /// Test reward in the sweep policy's world: mean over seeds and 95 % half-width.
    pub test_mean: f64,
    pub test_ci95: f64,
    /// Mean training-episode return over the last fifth of training, mean over seeds.
    pub late_train_return: f64,
    pub late_train_ci95: f64,
}

/// How a Table 3.1 policy trained, over the last fifth of its training: what the greedy test
/// scores alone do not show (a policy that turns in place scores near 0 whether it could drive or
/// not). Means over the seeds' jobs; the TD loss and Q are in the run's reward units, beside the
/// best reward a step can earn, so the loss's scale reads against the signal it must resolve.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingRow {
    pub policy: Policy,
    /// Seeds' jobs behind the row.
    pub jobs: usize,
    /// Share of the training episodes ending in the last fifth that ended in a collision.
    pub late_collided_share: f64,
    /// Mean length (steps) of those episodes.
    pub late_episode_steps: f64,
    /// The last TD-loss bin's mean loss and mean Q-value of the taken actions.
    pub last_td_loss: f64,
    pub last_q_mean: f64,
}

/// Everything the report says.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub cells: Vec<Cell>,
    pub gammas: Vec<GammaRow>,
    pub training: Vec<TrainingRow>,
    /// The best reward one collision-free step earns (straight ahead, forward).
    pub best_step_reward: f64,
    pub ideal_episode: f64,
}

fn interval(xs: &[f64]) -> (f64, f64) {
    (mean(xs), ci95_half_width(xs))
}

/// The training episodes of `j` ending in the last fifth of training.
fn late_episodes(j: &JobResult, train_steps: u64) -> impl Iterator<Item = &EpisodeRow> {
    let from = train_steps - train_steps / 5;
    j.episodes.iter().filter(move |e| e.end_step > from)
}

/// The mean return of training episodes ending in the last fifth of training.
pub fn late_return(j: &JobResult, train_steps: u64) -> f64 {
    let r: Vec<f64> = late_episodes(j, train_steps).map(|e| e.total_reward).collect();
    if r.is_empty() { f64::NAN } else { mean(&r) }
}

/// The Table 3.1 jobs of `policy`: the plan's γ, the dueling head, tested in both worlds.
fn table_jobs<'a>(plan: &Plan, jobs: &'a [JobResult], policy: Policy) -> impl Iterator<Item = &'a JobResult> {
    let gamma = plan.gamma;
    jobs.iter().filter(move |j| {
        j.spec.policy == policy && j.spec.gamma == gamma && j.spec.dueling && j.spec.both_maps
    })
}

/// The training diagnostics of one policy over its seeds' jobs (NaN where no job has finished).
fn training_row(policy: Policy, js: &[&JobResult], train_steps: u64) -> TrainingRow {
    let (mut shares, mut lengths, mut losses, mut qs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for j in js {
        let late: Vec<_> = late_episodes(j, train_steps).collect();
        if !late.is_empty() {
            let n = late.len() as f64;
            shares.push(late.iter().filter(|e| e.collided).count() as f64 / n);
            lengths.push(late.iter().map(|e| e.steps as f64).sum::<f64>() / n);
        }
        if let Some(l) = j.loss.last() {
            losses.push(l.td_loss);
            qs.push(l.q_mean);
        }
    }
    let m = |xs: &[f64]| if xs.is_empty() { f64::NAN } else { mean(xs) };
    TrainingRow {
        policy,
        jobs: js.len(),
        late_collided_share: m(&shares),
        late_episode_steps: m(&lengths),
        last_td_loss: m(&losses),
        last_q_mean: m(&qs),
    }
}

impl Summary {
    /// The numbers of a run. Test scores are episode totals scaled so that the best possible
    /// episode scores 10 (a factor 1 with the default `k`; with `--reward-k` the score is the
    /// total over `10 / ideal`, i.e. the mean reward per step of the 500-step episode when a best
    /// step earns 10).
    pub fn of(plan: &Plan, jobs: &[JobResult]) -> Summary {
        let c = &plan.corridor;
        let ideal_episode: f64 = (0..c.max_steps).map(|_| c.step_reward(0)).sum();
        let scale = 10.0 / ideal_episode;
        let mut cells = Vec::new();
        for &(policy, map, paper_mean, paper_sd) in &PAPER {
            let tests: Vec<_> = table_jobs(plan, jobs, policy).filter_map(|j| j.test(map)).collect();
            let per_seed: Vec<f64> = tests.iter().map(|t| t.mean * scale).collect();
            let (m, ci) = interval(&per_seed);
            let eps: u64 = tests.iter().map(|t| t.returns.len() as u64).sum();
            let col: u64 = tests.iter().map(|t| t.collisions).sum();
            cells.push(Cell {
                policy,
                map,
                mean: m,
                ci95: ci,
                sd_episodes: mean(&tests.iter().map(|t| t.sd * scale).collect::<Vec<_>>()),
                collision_share: col as f64 / eps.max(1) as f64,
                forward_share: mean(&tests.iter().map(|t| t.forward_share).collect::<Vec<_>>()),
                ends: Ends::of(&tests),
                per_seed,
                paper_mean,
                paper_sd,
            });
        }
        let mut gammas = Vec::new();
        let sweep = plan.sweep_policy;
        let mut variants: Vec<(f32, bool)> = plan.gamma_sweep.iter().map(|&g| (g, true)).collect();
        if plan.plain_head
            && let Some(&g) = plan.gamma_sweep.first()
        {
            variants.insert(0, (g, false));
        }
        for (g, dueling) in variants {
            let js: Vec<&JobResult> = jobs
                .iter()
                .filter(|j| j.spec.policy == sweep && j.spec.gamma == g && j.spec.dueling == dueling)
                .collect();
            let test: Vec<f64> =
                js.iter().filter_map(|j| j.test(sweep.train_map())).map(|t| t.mean * scale).collect();
            let late: Vec<f64> = js.iter().map(|j| late_return(j, plan.train_steps) * scale).collect();
            let (test_mean, test_ci95) = interval(&test);
            let (late_train_return, late_train_ci95) = interval(&late);
            gammas.push(GammaRow {
                gamma: g,
                dueling,
                test_mean,
                test_ci95,
                late_train_return,
                late_train_ci95,
            });
        }
        let training = Policy::ALL
            .iter()
            .map(|&policy| {
                let js: Vec<&JobResult> = table_jobs(plan, jobs, policy).collect();
                training_row(policy, &js, plan.train_steps)
            })
            .collect();
        Summary { cells, gammas, training, best_step_reward: c.step_reward(0), ideal_episode }
    }

    pub fn cell(&self, p: Policy, m: MapKind) -> &Cell {
        // every (policy, map) pair is in PAPER, so in `cells`
        self.cells.iter().find(|c| c.policy == p && c.map == m).unwrap_or(&self.cells[0])
    }

    /// The best γ of the sweep (dueling head) by test reward.
    pub fn best_gamma(&self) -> Option<f32> {
        self.gammas
            .iter()
            .filter(|g| g.dueling && g.test_mean.is_finite())
            .max_by(|a, b| a.test_mean.total_cmp(&b.test_mean))
            .map(|g| g.gamma)
    }

    /// The paper's claims against ours: `(key, what, paper, ours, reproduced)`.
    pub fn claims(&self) -> Vec<(&'static str, String, String, String, bool)> {
        use MapKind::{Corridor, Generic};
        use Policy::{PCor, PGen1, PGen4};
        let c = |p, m| self.cell(p, m);
        let sep = |a: &Cell, b: &Cell| a.mean - a.ci95.max(0.0) > b.mean + b.ci95.max(0.0);
        let mut v = Vec::new();
        let g4c = c(PGen4, Corridor);
        let g4g = c(PGen4, Generic);
        v.push((
            "p_gen4_generalises",
            "P_Gen4 scores at least 9 (of 10) in both worlds, the unseen Corridor and the Generic maps"
                .to_string(),
            "9.78; 9.72".to_string(),
            format!("{:.2} ± {:.2}; {:.2} ± {:.2}", g4c.mean, g4c.ci95, g4g.mean, g4g.ci95),
            g4c.mean >= 9.0 && g4g.mean >= 9.0,
        ));
        v.push((
            "single_frame_worse",
            "P_Gen1 (one frame) scores below P_Gen4 (four frames) in both worlds, intervals apart"
                .to_string(),
            "6.73 vs 9.78; 6.90 vs 9.72".to_string(),
            format!(
                "{:.2} vs {:.2}; {:.2} vs {:.2}",
                c(PGen1, Corridor).mean,
                g4c.mean,
                c(PGen1, Generic).mean,
                g4g.mean
            ),
            sep(g4c, c(PGen1, Corridor)) && sep(g4g, c(PGen1, Generic)),
        ));
        v.push((
            "single_frame_erratic",
            "P_Gen1's SD over episodes exceeds P_Gen4's in both worlds".to_string(),
            "3.40 vs 0.083; 2.65 vs 0.81".to_string(),
            format!(
                "{:.2} vs {:.2}; {:.2} vs {:.2}",
                c(PGen1, Corridor).sd_episodes,
                g4c.sd_episodes,
                c(PGen1, Generic).sd_episodes,
                g4g.sd_episodes
            ),
            c(PGen1, Corridor).sd_episodes > g4c.sd_episodes
                && c(PGen1, Generic).sd_episodes > g4g.sd_episodes,
        ));
        v.push((
            "p_cor_saturates_corridor",
            "P_Cor in the Corridor within 0.5 of the best possible 10".to_string(),
            "9.84".to_string(),
            format!("{:.2} ± {:.2}", c(PCor, Corridor).mean, c(PCor, Corridor).ci95),
            c(PCor, Corridor).mean >= 9.5,
        ));
        v.push((
            "p_cor_transfers",
            "P_Cor scores at least 9 (of 10) in the unseen Generic maps".to_string(),
            "9.25".to_string(),
            format!("{:.2} ± {:.2}", c(PCor, Generic).mean, c(PCor, Generic).ci95),
            c(PCor, Generic).mean >= 9.0,
        ));
        let best = self.best_gamma();
        // A sweep of one γ compares nothing: the claim is then not tested (and not reproduced).
        let swept = self.gammas.iter().filter(|g| g.dueling && g.test_mean.is_finite()).count();
        // best by mean, and its interval clear of every other γ's interval
        let clear = swept >= 2
            && best.is_some_and(|b| {
                let top = self.gammas.iter().find(|g| g.dueling && g.gamma == b);
                top.is_some_and(|t| {
                    self.gammas
                        .iter()
                        .filter(|g| g.dueling && g.gamma != b)
                        .all(|g| t.test_mean - t.test_ci95.max(0.0) > g.test_mean + g.test_ci95.max(0.0))
                })
            });
        v.push((
            "gamma_095_best",
            "γ = 0.95 gives the best test reward of the sweep, its interval clear of the others'".to_string(),
            "0.95".to_string(),
            match best {
                None => "none".into(),
                Some(g) if swept < 2 => format!("{g} only (a sweep of one γ: not tested)"),
                Some(g) => format!("{g} (intervals {})", if clear { "apart" } else { "overlapping" }),
            },
            best == Some(PAPER_BEST_GAMMA) && clear,
        ));
        v
    }

    /// [`Summary::claims`] as reported: one seed has no interval (shown without one), and a claim
    /// comparing a value no finished job gave (a report so far) is undecided (`None`, "—"), not "no".
    pub fn verdicts(&self) -> Vec<(&'static str, String, String, String, Option<bool>)> {
        self.claims()
            .into_iter()
            .map(|(k, what, paper, ours, ok)| {
                let ours = ours.replace(" ± NaN", "");
                let ok = if ours.contains("NaN") { None } else { Some(ok) };
                (k, what, paper, ours.replace("NaN", "—"), ok)
            })
            .collect()
    }

    pub fn json(&self, plan: &Plan) -> Value {
        let mut table = serde_json::Map::new();
        for p in Policy::ALL {
            let mut row = serde_json::Map::new();
            for m in [MapKind::Corridor, MapKind::Generic] {
                let c = self.cell(p, m);
                row.insert(
                    m.key().to_string(),
                    json!({
                        "mean": c.mean, "ci95": c.ci95, "sd_episodes": c.sd_episodes, "per_seed": c.per_seed,
                        "collision_share": c.collision_share, "forward_share": c.forward_share,
                        "ends": {"episodes": c.ends.episodes, "collisions": c.ends.collisions,
                            "struck_obstacle_share": c.ends.obstacle_share(),
                            "collision_blocks": c.ends.collision_blocks,
                            "collision_block_median": c.ends.collision_block_median(),
                            "end_block_mean": c.ends.end_block_mean},
                        "paper": {"mean": c.paper_mean, "sd": c.paper_sd},
                    }),
                );
            }
            table.insert(p.key().to_string(), Value::Object(row));
        }
        let gammas: Vec<Value> = self
            .gammas
            .iter()
            .map(|g| {
                json!({"gamma": decimal(g.gamma), "dueling": g.dueling,
                    "test": {"mean": g.test_mean, "ci95": g.test_ci95},
                    "late_train_return": {"mean": g.late_train_return, "ci95": g.late_train_ci95}})
            })
            .collect();
        let claims: serde_json::Map<String, Value> = self
            .verdicts()
            .into_iter()
            .map(|(k, what, paper, ours, ok)| {
                (k.to_string(), json!({"claim": what, "paper": paper, "ours": ours, "reproduced": ok}))
            })
            .collect();
        let training: serde_json::Map<String, Value> = self
            .training
            .iter()
            .map(|t| {
                (
                    t.policy.key().to_string(),
                    json!({"jobs": t.jobs, "late_collided_share": t.late_collided_share,
                        "late_episode_steps": t.late_episode_steps, "last_td_loss": t.last_td_loss,
                        "last_q_mean": t.last_q_mean}),
                )
            })
            .collect();
        json!({
            "table": table,
            "training": training,
            "best_step_reward": self.best_step_reward,
            "gamma_sweep": {"policy": plan.sweep_policy.key(), "world": plan.sweep_policy.train_map().key(), "rows": gammas,
                "best_gamma": self.best_gamma().map(decimal), "paper_best_gamma": decimal(PAPER_BEST_GAMMA)},
            "claims": claims,
            "ideal_episode_reward": self.ideal_episode,
            "reward_k_per_m": plan.corridor.k(),
            "seeds": plan.seeds,
            "train_steps": plan.train_steps,
            "eval_episodes": plan.eval_episodes,
            "eval_steps": plan.eval_steps,
            "image": plan.corridor.image,
        })
    }
}

/// An f32 setting as the decimal it was written as (0.95, not 0.949999988079071).
fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(x as f64)
}

/// "—" where no finished job has a value (a report so far).
fn pm(m: f64, ci: f64) -> String {
    if !m.is_finite() {
        "—".into()
    } else if ci.is_finite() {
        format!("{m:.2} ± {ci:.2}")
    } else {
        format!("{m:.2}")
    }
}

/// A value to two decimals, "—" where there is none.
fn num(x: f64) -> String {
    if x.is_finite() { format!("{x:.2}") } else { "—".into() }
}

/// A loss or Q-value to four decimals, "—" where there is none.
fn num4(x: f64) -> String {
    if x.is_finite() { format!("{x:.4}") } else { "—".into() }
}

/// The text table printed at the end of a run.
pub fn text_table(plan: &Plan, s: &Summary) -> String {
    let mut t = format!(
        "simnav, {} seeds × {} training steps, {} test episodes × {} steps (the best possible episode, {:.2} in reward, scores 10)\n",
        plan.seeds.len(),
        plan.train_steps,
        plan.eval_episodes,
        plan.eval_steps,
        s.ideal_episode
    );
    t += &format!(
        "{:<8} {:<9} {:>16} {:>8} {:>8} {:>8}\n",
        "policy", "tested in", "ours (± CI95)", "SD", "paper", "paper SD"
    );
    for c in &s.cells {
        t += &format!(
            "{:<8} {:<9} {:>16} {:>8} {:>8.2} {:>8.3}\n",
            c.policy.label(),
            c.map.key(),
            pm(c.mean, c.ci95),
            num(c.sd_episodes),
            c.paper_mean,
            c.paper_sd
        );
    }
    for g in &s.gammas {
        t += &format!(
            "gamma {} ({}): test {}, late training return {}\n",
            g.gamma,
            if g.dueling { "dueling" } else { "plain head" },
            pm(g.test_mean, g.test_ci95),
            pm(g.late_train_return, g.late_train_ci95)
        );
    }
    t
}

/// `report.md`.
pub fn report_md(plan: &Plan, s: &Summary, figs: &[PathBuf], timing: &str, git: &str) -> String {
    let mut r = String::from("# simnav — Table 3.1 reproduced on the embedded simulator\n\n");
    let n = plan.corridor.image;
    r += &format!(
        "Size `{}` (git {git}): {} seeds, {} training steps per policy, {} test episodes of {} steps per \
         policy and world, depth images {n}×{n}; {timing}. The best possible episode totals {:.2} in reward and scores 10; the \
         table's scores are episode totals on that scale.\n\n",
        plan.size,
        plan.seeds.len(),
        plan.train_steps,
        plan.eval_episodes,
        plan.eval_steps,
        s.ideal_episode,
    );
    r += "| policy | tested in | paper mean | paper SD | ours: mean ± 95 % CI over seeds | ours: SD over episodes | collided episodes | forward steps | per seed |\n|---|---|---|---|---|---|---|---|---|\n";
    for c in &s.cells {
        let per: Vec<String> = c.per_seed.iter().map(|v| format!("{v:.2}")).collect();
        r += &format!(
            "| {} | {} | {:.2} | {:.3} | {} | {} | {} | {} | {} |\n",
            c.policy.label(),
            c.map.key(),
            c.paper_mean,
            c.paper_sd,
            pm(c.mean, c.ci95),
            num(c.sd_episodes),
            if per.is_empty() { "—".to_string() } else { format!("{:.0} %", 100.0 * c.collision_share) },
            if per.is_empty() { "—".to_string() } else { format!("{:.0} %", 100.0 * c.forward_share) },
            if !plan.policies.contains(&c.policy) {
                "not trained in this run (`--policies`)".to_string()
            } else if per.is_empty() {
                "no finished job".to_string()
            } else {
                per.join(", ")
            }
        );
    }
    r += &format!(
        "\n## γ sweep (Fig. 3.5), {} trained in the {}\n\n| γ | head | test reward | late training-episode return |\n|---|---|---|---|\n",
        plan.sweep_policy.label(),
        plan.sweep_policy.train_map().key()
    );
    for g in &s.gammas {
        r += &format!(
            "| {} | {} | {} | {} |\n",
            g.gamma,
            if g.dueling { "dueling" } else { "plain" },
            pm(g.test_mean, g.test_ci95),
            pm(g.late_train_return, g.late_train_ci95)
        );
    }
    r += &format!(
        "\n## How the Table 3.1 policies trained (training episodes ending in the last fifth of training; \
         means over seeds)\n\nThe last TD-loss bin and mean Q are in the run's reward units; the best \
         collision-free step earns {:.4}, a collision {:.1}.\n\n\
         | policy | jobs | training episodes ended by a collision | mean episode length (steps) | last TD loss | last mean Q |\n|---|---|---|---|---|---|\n",
        s.best_step_reward, plan.corridor.reward_collision,
    );
    for t in &s.training {
        r += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            t.policy.label(),
            t.jobs,
            if t.late_collided_share.is_finite() {
                format!("{:.0} %", 100.0 * t.late_collided_share)
            } else {
                "—".into()
            },
            if t.late_episode_steps.is_finite() {
                format!("{:.0}", t.late_episode_steps)
            } else {
                "—".into()
            },
            num4(t.last_td_loss),
            num4(t.last_q_mean),
        );
    }
    if s.cells.iter().any(|c| c.ends.episodes > 0) {
        r += "\n## How the test episodes ended\n\nOver the test episodes of the jobs that recorded their ends; \
              blocks are counted along the Generic map's track from the begin block (0).\n\n\
              | policy | tested in | episodes | collisions | of them on an obstacle | of them in the begin block | median collision block | mean block reached |\n|---|---|---|---|---|---|---|---|\n";
        for c in s.cells.iter().filter(|c| c.ends.episodes > 0) {
            let e = &c.ends;
            let share = |x: f64| if x.is_finite() { format!("{:.0} %", 100.0 * x) } else { "—".into() };
            let first = e.collision_blocks.first().map(|&n| n as f64 / e.collisions.max(1) as f64);
            let generic = c.map == MapKind::Generic;
            r += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.policy.label(),
                c.map.key(),
                e.episodes,
                e.collisions,
                share(e.obstacle_share()),
                if generic { share(first.unwrap_or(f64::NAN)) } else { "—".into() },
                num(e.collision_block_median()),
                num(e.end_block_mean),
            );
        }
    }
    r += "\n## The paper's claims\n\n| claim | paper | ours | reproduced |\n|---|---|---|---|\n";
    for (_, what, paper, ours, ok) in s.verdicts() {
        let verdict = match ok {
            None if plan.policies.len() < Policy::ALL.len() => {
                "undecided: a policy it needs is not in this run's `--policies` (or its job has not finished)"
            }
            None => "not yet: a job it needs has not finished",
            Some(true) => "yes",
            Some(false) => "no",
        };
        r += &format!("| {what} | {paper} | {ours} | {verdict} |\n");
    }
    r += "\nWhere a claim is not reproduced, the likely reasons are discussed in `docs/studies/simnav.md` \
          (the reward's scale, \
          the training length, our choices of the corridor, block and CNN sizes).\n\n## Figures\n\n";
    for f in figs {
        if let Some(n) = f.file_name() {
            r += &format!("- `{}`\n", n.to_string_lossy());
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::super::job::JobSpec;
    use super::*;

    fn summary(gammas: &[(f32, f64, f64)]) -> Summary {
        let cells = PAPER
            .iter()
            .map(|&(policy, map, paper_mean, paper_sd)| Cell {
                policy,
                map,
                per_seed: vec![0.0, 0.0],
                mean: 0.0,
                ci95: 0.0,
                sd_episodes: 0.0,
                collision_share: 0.0,
                forward_share: 0.0,
                ends: Ends::default(),
                paper_mean,
                paper_sd,
            })
            .collect();
        let gammas = gammas
            .iter()
            .map(|&(gamma, test_mean, test_ci95)| GammaRow {
                gamma,
                dueling: true,
                test_mean,
                test_ci95,
                late_train_return: 0.0,
                late_train_ci95: 0.0,
            })
            .collect();
        let training = Policy::ALL
            .iter()
            .map(|&policy| TrainingRow {
                policy,
                jobs: 0,
                late_collided_share: f64::NAN,
                late_episode_steps: f64::NAN,
                last_td_loss: f64::NAN,
                last_q_mean: f64::NAN,
            })
            .collect();
        Summary { cells, gammas, training, best_step_reward: 0.02, ideal_episode: 10.0 }
    }

    #[test]
    fn a_claim_missing_a_value_is_undecided_and_one_seed_is_not_missing() {
        let plan = Plan::for_size("quick").expect("the quick plan");
        let mut s = summary(&[(0.95, 5.0, 0.1)]);
        // one seed: no interval, yet every value is there
        for c in &mut s.cells {
            (c.per_seed, c.mean, c.ci95) = (vec![1.0], 1.0, f64::NAN);
        }
        let md = report_md(&plan, &s, &[], "t", "g");
        assert!(!md.contains("not yet") && !md.contains("NaN"), "{md}");
        // P_Gen4 with no finished job (a report so far)
        for c in s.cells.iter_mut().filter(|c| c.policy == Policy::PGen4) {
            (c.per_seed, c.mean, c.sd_episodes) = (Vec::new(), f64::NAN, f64::NAN);
        }
        let md = report_md(&plan, &s, &[], "t", "g");
        let undecided: Vec<&str> = md.lines().filter(|l| l.contains("not yet: a job it needs")).collect();
        assert_eq!(undecided.len(), 3, "the three claims that compare P_Gen4: {md}");
        assert!(undecided.iter().all(|l| l.contains("P_Gen4")), "{undecided:?}");
        assert!(md.contains("no finished job") && !md.contains("NaN"), "{md}");
        let claims = &s.json(&plan)["claims"];
        let undecided = claims.as_object().unwrap().values().filter(|c| c["reproduced"].is_null()).count();
        assert_eq!(undecided, 3, "the summary says the same: {claims}");
    }

    fn job(
        policy: Policy,
        gamma: f32,
        seed: u64,
        episodes: &[(u64, u64, bool)],
        loss: (f64, f64),
    ) -> JobResult {
        JobResult {
            spec: JobSpec { policy, gamma, dueling: true, seed, both_maps: true },
            episodes: episodes
                .iter()
                .map(|&(end_step, steps, collided)| EpisodeRow {
                    end_step,
                    steps,
                    total_reward: 0.0,
                    collided,
                })
                .collect(),
            loss: vec![
                rl_core::callbacks::LossRow { step: 10, td_loss: 99.0, q_mean: 99.0 },
                rl_core::callbacks::LossRow { step: 100, td_loss: loss.0, q_mean: loss.1 },
            ],
            tests: Vec::new(),
            train_s: 0.0,
            wall_s: 0.0,
            resumed_at: Vec::new(),
        }
    }

    #[test]
    fn training_rows_read_the_last_fifth_and_the_last_loss_bin_of_the_table_jobs() {
        let mut plan = Plan::for_size("quick").expect("the quick plan");
        plan.train_steps = 100; // the last fifth: episodes ending after step 80
        let jobs = vec![
            // seed 0: of its late episodes (ending at 90 and 100) one collided; lengths 10 and 30
            job(
                Policy::PCor,
                plan.gamma,
                0,
                &[(50, 50, true), (80, 30, true), (90, 10, true), (100, 30, false)],
                (0.5, 1.0),
            ),
            // seed 1: one late episode, collided, 20 steps
            job(Policy::PCor, plan.gamma, 1, &[(60, 60, false), (100, 20, true)], (1.5, 3.0)),
            // another γ (a sweep job): not a Table 3.1 job, so not in the row
            job(Policy::PCor, 0.5, 0, &[(100, 100, false)], (7.0, 7.0)),
        ];
        let s = Summary::of(&plan, &jobs);
        let t = s.training.iter().find(|t| t.policy == Policy::PCor).expect("a P_Cor row");
        assert_eq!(t.jobs, 2);
        assert!((t.late_collided_share - 0.75).abs() < 1e-12, "(1/2 + 1) / 2: {t:?}");
        assert!((t.late_episode_steps - 20.0).abs() < 1e-12, "(20 + 20) / 2: {t:?}");
        assert!((t.last_td_loss - 1.0).abs() < 1e-12 && (t.last_q_mean - 2.0).abs() < 1e-12, "{t:?}");
        let g = s.training.iter().find(|t| t.policy == Policy::PGen1).expect("a P_Gen1 row");
        assert!(g.jobs == 0 && g.late_collided_share.is_nan(), "no job: no value, {g:?}");
        let md = report_md(&plan, &s, &[], "t", "g");
        assert!(md.contains("| P_Cor | 2 | 75 % | 20 | 1.0000 | 2.0000 |"), "{md}");
        assert!(md.contains("| P_Gen1 | 0 | — | — | — | — |"), "{md}");
        let j = s.json(&plan);
        assert_eq!(j["training"]["p_cor"]["late_collided_share"], 0.75);
        assert!(j["training"]["p_gen1"]["last_td_loss"].is_null(), "{}", j["training"]);
        assert!((j["best_step_reward"].as_f64().unwrap() - plan.corridor.step_reward(0)).abs() < 1e-15);
    }

    #[test]
    fn ends_count_what_the_collisions_struck_and_where() {
        use super::super::job::TestEnd;
        let end = |struck, block| TestEnd { struck, block };
        let mut t = MapTest {
            map: MapKind::Generic,
            returns: Vec::new(),
            lengths: Vec::new(),
            collisions: 0,
            mean: 0.0,
            sd: 0.0,
            forward_share: 0.0,
            route: Default::default(),
            ends: Vec::new(),
        };
        t.ends = vec![
            end(Some(Struck::Obstacle), Some(0)),
            end(Some(Struck::Wall), Some(3)),
            end(None, Some(15)),
            end(Some(Struck::Obstacle), Some(3)),
            end(Some(Struck::Obstacle), Some(0)),
            end(Some(Struck::Obstacle), None),
        ];
        let e = Ends::of(&[&t]);
        assert_eq!((e.episodes, e.collisions, e.struck_obstacle), (6, 5, 4));
        assert_eq!(e.collision_blocks, vec![2, 0, 0, 2]);
        assert_eq!(e.obstacle_share(), 0.8);
        // collisions by block 0, 0, 3, 3: the lower middle is block 0; one more at 3 moves it
        assert_eq!(e.collision_block_median(), 0.0);
        t.ends.push(end(Some(Struck::Wall), Some(3)));
        assert_eq!(Ends::of(&[&t]).collision_block_median(), 3.0);
        assert_eq!(e.end_block_mean, 21.0 / 5.0);
        let none = Ends::of(&[]);
        assert!(
            none.obstacle_share().is_nan()
                && none.collision_block_median().is_nan()
                && none.end_block_mean.is_nan()
        );
    }

    fn gamma_claim(s: &Summary) -> (String, bool) {
        let c = s.claims().into_iter().find(|c| c.0 == "gamma_095_best").expect("the γ claim");
        (c.3, c.4)
    }

    #[test]
    fn the_gamma_claim_needs_a_sweep_of_several_gammas_with_intervals_apart() {
        // one γ: nothing is compared, so the claim is not reproduced whatever its value
        let (ours, ok) = gamma_claim(&summary(&[(0.95, 5.0, 0.1)]));
        assert!(!ok, "a sweep of one γ must not reproduce the claim");
        assert!(ours.contains("not tested"), "{ours}");
        // 0.95 best with its interval clear of the others: reproduced
        let (ours, ok) = gamma_claim(&summary(&[(0.9, 1.0, 0.5), (0.95, 5.0, 0.5), (0.99, 2.0, 0.5)]));
        assert!(ok, "{ours}");
        // 0.95 best by mean but overlapping: not reproduced
        let (ours, ok) = gamma_claim(&summary(&[(0.9, 4.8, 0.5), (0.95, 5.0, 0.5), (0.99, 2.0, 0.5)]));
        assert!(!ok && ours.contains("overlapping"), "{ours}");
        // another γ best: not reproduced
        let (_, ok) = gamma_claim(&summary(&[(0.9, 1.0, 0.1), (0.95, 5.0, 0.1), (0.99, 9.0, 0.1)]));
        assert!(!ok);
    }
}
