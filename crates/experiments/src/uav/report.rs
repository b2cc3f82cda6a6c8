//! Form 5 beside ours, the convergence of the three learners, and the paper's claims checked: the
//! numbers of `summary.json`, the text table printed at the end and `report.md`.

use super::config::{Learner, LogReading, Plan, SceneKey};
use super::job::{End, JobResult};
use crate::stats::{ci95_half_width, mean};
use serde_json::{Value, json};
use std::path::PathBuf;

/// Form 5 of the paper: average reward per round (train, test 1, test 2) and the average Q-value,
/// for DQN and Dueling DQN (DRQN has no row).
pub const PAPER: [(Learner, [f64; 3], f64); 2] = [
    (Learner::Dqn, [0.1510, 0.1518, 0.1511], 15.9958),
    (Learner::Dueling, [0.1483, 0.1472, 0.1413], 16.0740),
];

/// The paper's numbers of `learner` (rewards per scene, mean Q), if it has a row.
pub fn paper_row(learner: Learner) -> Option<([f64; 3], f64)> {
    PAPER.iter().find(|(l, ..)| *l == learner).map(|&(_, r, q)| (r, q))
}

/// Mean over seeds, its 95 % half-width (Student t) and the per-seed values.
#[derive(Debug, Clone, PartialEq)]
pub struct Stat {
    pub per_seed: Vec<f64>,
    pub mean: f64,
    pub ci95: f64,
}

impl Stat {
    pub fn of(per_seed: Vec<f64>) -> Stat {
        let finite: Vec<f64> = per_seed.iter().copied().filter(|v| v.is_finite()).collect();
        let (m, ci) =
            if finite.is_empty() { (f64::NAN, f64::NAN) } else { (mean(&finite), ci95_half_width(&finite)) };
        Stat { per_seed, mean: m, ci95: ci }
    }
    fn json(&self) -> Value {
        json!({"mean": num(self.mean), "ci95": num(self.ci95), "per_seed": self.per_seed.iter().map(|&v| num(v)).collect::<Vec<_>>()})
    }
    fn pm(&self, d: usize) -> String {
        if !self.mean.is_finite() {
            "—".into()
        } else if self.ci95.is_finite() {
            format!("{:.d$} ± {:.d$}", self.mean, self.ci95)
        } else {
            format!("{:.d$}", self.mean)
        }
    }
}

/// A finite number, or JSON null.
fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// One learner in one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub learner: Learner,
    pub scene: SceneKey,
    /// Mean over the scene's test flights of the flight's reward per step, per seed.
    pub reward_per_step: Stat,
    /// Mean flight return.
    pub total_reward: Stat,
    /// Share of flights reaching the target, and crashing.
    pub success: Stat,
    pub crash: Stat,
    pub mean_q: Stat,
    pub paper: Option<f64>,
}

/// One learner's convergence on the training scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub learner: Learner,
    /// Training steps until the binned episode-return curve first reaches 90 % of its rise from the
    /// first bin to the mean of the last fifth (NaN where it does not rise).
    pub steps_to_90: Stat,
    /// Mean training-episode return over the last fifth of training.
    pub late_return: Stat,
    /// Share of training episodes in the last fifth that reached the target.
    pub late_success: Stat,
}

/// Everything the report says.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub cells: Vec<Cell>,
    /// Mean Q along every test flight of all three scenes.
    pub mean_q: Vec<(Learner, Stat)>,
    pub convergence: Vec<Convergence>,
}

/// The binned curve of training-episode returns: `(bin end, mean return of the episodes ending in
/// it)`, bins of `every` steps without an episode left out.
pub fn return_curve(j: &JobResult, steps: u64, every: u64) -> Vec<(f64, f64)> {
    let bins = steps.div_ceil(every) as usize;
    let mut out = Vec::new();
    for b in 0..bins {
        let (lo, hi) = (b as u64 * every, (b as u64 + 1) * every);
        let r: Vec<f64> = j
            .episodes
            .iter()
            .filter(|e| e.end_step > lo && e.end_step <= hi)
            .map(|e| e.total_reward)
            .collect();
        if !r.is_empty() {
            out.push((hi as f64, mean(&r)));
        }
    }
    out
}

/// Steps until `curve` first reaches `start + 0.9 (final − start)`, `final` the mean of its last
/// fifth of points; NaN when it does not rise (or has fewer than 5 points).
pub fn steps_to_90(curve: &[(f64, f64)]) -> f64 {
    if curve.len() < 5 {
        return f64::NAN;
    }
    let tail = (curve.len() / 5).max(1);
    let fin = mean(&curve[curve.len() - tail..].iter().map(|p| p.1).collect::<Vec<_>>());
    let start = curve[0].1;
    if fin <= start {
        return f64::NAN;
    }
    let level = start + 0.9 * (fin - start);
    curve.iter().find(|p| p.1 >= level).map_or(f64::NAN, |p| p.0)
}

impl Summary {
    pub fn of(plan: &Plan, jobs: &[JobResult]) -> Summary {
        let mut cells = Vec::new();
        let mut mean_q = Vec::new();
        let mut convergence = Vec::new();
        for &learner in &plan.learners {
            let js: Vec<&JobResult> = jobs.iter().filter(|j| j.spec.learner == learner).collect();
            for (k, scene) in SceneKey::ALL.into_iter().enumerate() {
                let ts: Vec<_> = js.iter().filter_map(|j| j.test(scene)).collect();
                let st =
                    |f: &dyn Fn(&super::job::SceneTest) -> f64| Stat::of(ts.iter().map(|t| f(t)).collect());
                cells.push(Cell {
                    learner,
                    scene,
                    reward_per_step: st(&|t| t.reward_per_step()),
                    total_reward: st(&|t| t.total_reward()),
                    success: st(&|t| t.share(End::Target)),
                    crash: st(&|t| t.share(End::Crash)),
                    mean_q: st(&|t| t.mean_q()),
                    paper: paper_row(learner).map(|(r, _)| r[k]),
                });
            }
            let q: Vec<f64> = js
                .iter()
                .map(|j| {
                    let all: Vec<f64> =
                        j.tests.iter().flat_map(|t| t.flights.iter().map(|f| f.mean_q)).collect();
                    mean(&all)
                })
                .collect();
            mean_q.push((learner, Stat::of(q)));
            let from = plan.train_steps - plan.train_steps / 5;
            let late = |j: &JobResult, f: &dyn Fn(&super::job::EpisodeRow) -> f64| {
                let v: Vec<f64> = j.episodes.iter().filter(|e| e.end_step > from).map(f).collect();
                if v.is_empty() { f64::NAN } else { mean(&v) }
            };
            convergence.push(Convergence {
                learner,
                steps_to_90: Stat::of(
                    js.iter()
                        .map(|j| steps_to_90(&return_curve(j, plan.train_steps, plan.curve_every)))
                        .collect(),
                ),
                late_return: Stat::of(js.iter().map(|j| late(j, &|e| e.total_reward)).collect()),
                late_success: Stat::of(
                    js.iter().map(|j| late(j, &|e| f64::from(u8::from(e.end == End::Target)))).collect(),
                ),
            });
        }
        Summary { cells, mean_q, convergence }
    }

    pub fn cell(&self, l: Learner, s: SceneKey) -> Option<&Cell> {
        self.cells.iter().find(|c| c.learner == l && c.scene == s)
    }
    fn conv(&self, l: Learner) -> Option<&Convergence> {
        self.convergence.iter().find(|c| c.learner == l)
    }
    fn q(&self, l: Learner) -> Option<&Stat> {
        self.mean_q.iter().find(|(x, _)| *x == l).map(|(_, s)| s)
    }

    /// The paper's claims against ours: `(key, what, paper, ours, reproduced)`; a claim whose
    /// learners were not run is left out.
    pub fn claims(&self) -> Vec<(&'static str, String, String, String, bool)> {
        use Learner::{Dqn, Drqn, Dueling};
        let mut v = Vec::new();
        let all_cells = &self.cells;
        if !all_cells.is_empty() {
            let ours: Vec<String> = all_cells
                .iter()
                .map(|c| format!("{} {} {:.0} %", c.learner.key(), c.scene.key(), 100.0 * c.success.mean))
                .collect();
            v.push((
                "all_reach_target",
                "every learner reaches the target in every scene (all greedy test flights)".to_string(),
                "all".to_string(),
                ours.join(", "),
                all_cells.iter().all(|c| c.success.per_seed.iter().all(|&s| s >= 1.0)),
            ));
        }
        let pair: Vec<(&Cell, &Cell)> = SceneKey::ALL
            .iter()
            .filter_map(|&s| Some((self.cell(Dqn, s)?, self.cell(Dueling, s)?)))
            .collect();
        if pair.len() == 3 {
            let ours: Vec<String> = pair
                .iter()
                .map(|(a, b)| format!("{} vs {}", a.reward_per_step.pm(4), b.reward_per_step.pm(4)))
                .collect();
            v.push((
                "dqn_beats_dueling",
                "DQN earns more reward per step than Dueling DQN in all three scenes, intervals apart"
                    .to_string(),
                "0.1510 vs 0.1483; 0.1518 vs 0.1472; 0.1511 vs 0.1413".to_string(),
                ours.join("; "),
                pair.iter().all(|(a, b)| {
                    a.reward_per_step.mean - a.reward_per_step.ci95.max(0.0)
                        > b.reward_per_step.mean + b.reward_per_step.ci95.max(0.0)
                }),
            ));
            let generalises = |l: Learner| {
                let tr = self.cell(l, SceneKey::Train).map_or(f64::NAN, |c| c.reward_per_step.mean);
                [SceneKey::Test1, SceneKey::Test2].iter().all(|&s| {
                    self.cell(l, s).is_some_and(|c| (c.reward_per_step.mean - tr).abs() <= 0.1 * tr.abs())
                })
            };
            let fmt = |l: Learner| {
                SceneKey::ALL
                    .iter()
                    .filter_map(|&s| self.cell(l, s))
                    .map(|c| format!("{:.4}", c.reward_per_step.mean))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            v.push((
                "generalises",
                "DQN's and Dueling DQN's reward per step in both test scenes within 10 % of the training scene's"
                    .to_string(),
                "0.1510 / 0.1518 / 0.1511; 0.1483 / 0.1472 / 0.1413".to_string(),
                format!("{}; {}", fmt(Dqn), fmt(Dueling)),
                generalises(Dqn) && generalises(Dueling),
            ));
        }
        if let (Some(a), Some(b)) = (self.q(Dqn), self.q(Dueling)) {
            v.push((
                "q_similar",
                "DQN's and Dueling DQN's mean Q along the test flights within 10 % of each other".to_string(),
                "15.9958 vs 16.0740".to_string(),
                format!("{} vs {}", a.pm(3), b.pm(3)),
                (a.mean - b.mean).abs() <= 0.1 * a.mean.abs().max(b.mean.abs()),
            ));
        }
        if let (Some(a), Some(b)) = (self.conv(Dqn), self.conv(Dueling)) {
            v.push((
                "dueling_converges_faster",
                "Dueling DQN's training curve reaches 90 % of its rise in fewer steps than DQN's".to_string(),
                "faster (Fig. 5)".to_string(),
                format!("{} vs {} steps", b.steps_to_90.pm(0), a.steps_to_90.pm(0)),
                b.steps_to_90.mean < a.steps_to_90.mean,
            ));
        }
        if let (Some(a), Some(b), Some(c)) = (self.conv(Dqn), self.conv(Dueling), self.conv(Drqn)) {
            v.push((
                "drqn_converges_slower",
                "DRQN's training curve reaches 90 % of its rise later than both DQN's and Dueling DQN's (or never)"
                    .to_string(),
                "much slower (Fig. 5)".to_string(),
                format!("{} vs {} and {} steps", c.steps_to_90.pm(0), a.steps_to_90.pm(0), b.steps_to_90.pm(0)),
                (c.steps_to_90.mean.is_nan() && a.steps_to_90.mean.is_finite() && b.steps_to_90.mean.is_finite())
                    || (c.steps_to_90.mean > a.steps_to_90.mean && c.steps_to_90.mean > b.steps_to_90.mean),
            ));
        }
        v
    }

    pub fn json(&self, plan: &Plan) -> Value {
        let mut form5 = serde_json::Map::new();
        for &l in &plan.learners {
            let mut row = serde_json::Map::new();
            for s in SceneKey::ALL {
                if let Some(c) = self.cell(l, s) {
                    row.insert(
                        s.key().to_string(),
                        json!({
                            "reward_per_step": c.reward_per_step.json(),
                            "return": c.total_reward.json(),
                            "success": c.success.json(),
                            "crash": c.crash.json(),
                            "mean_q": c.mean_q.json(),
                            "paper": c.paper,
                        }),
                    );
                }
            }
            if let Some(q) = self.q(l) {
                row.insert("mean_q".into(), json!({"ours": q.json(), "paper": paper_row(l).map(|(_, q)| q)}));
            }
            form5.insert(l.key().to_string(), Value::Object(row));
        }
        let mut conv = serde_json::Map::new();
        for c in &self.convergence {
            conv.insert(
                c.learner.key().to_string(),
                json!({"steps_to_90": c.steps_to_90.json(), "late_return": c.late_return.json(),
                       "late_success": c.late_success.json()}),
            );
        }
        let claims: serde_json::Map<String, Value> = self
            .claims()
            .into_iter()
            .map(|(k, what, paper, ours, ok)| {
                (k.to_string(), json!({"claim": what, "paper": paper, "ours": ours, "reproduced": ok}))
            })
            .collect();
        json!({
            "form5": form5,
            "convergence": conv,
            "claims": claims,
            "reward_reading": {
                "log_reading": match plan.log_reading { LogReading::Metres => "metres", LogReading::Course => "course" },
                "w_distance": plan.env.reward.w_distance,
                "w_height": plan.env.reward.w_height,
                "w_fuel": plan.env.reward.w_fuel,
                "metres_minus_course_per_step": per_step_offset(plan),
            },
            "seeds": plan.seeds,
            "learners": plan.learners.iter().map(|l| l.key()).collect::<Vec<_>>(),
            "train_steps": plan.train_steps,
            "explore_steps": plan.explore_steps,
            "eval_episodes": plan.eval_episodes,
        })
    }
}

/// `w0 · ln(D0 / 1 m)` of the training course: what the `metres` reading adds to every
/// non-terminal reward over the `course` reading.
pub fn per_step_offset(plan: &Plan) -> f64 {
    let d0 =
        sim_worlds::uav::Course::resolve(SceneKey::Train.course()).map_or(f64::NAN, |c| c.length() as f64);
    plan.env.reward.w_distance * d0.ln()
}

/// The text table printed at the end of a run.
pub fn text_table(plan: &Plan, s: &Summary) -> String {
    let mut t = format!(
        "uav, {} seeds × {} training steps, {} greedy test flights per scene (reward reading: {:?})\n",
        plan.seeds.len(),
        plan.train_steps,
        plan.eval_episodes,
        plan.log_reading
    );
    t += &format!(
        "{:<12} {:<6} {:>20} {:>8} {:>9} {:>9}\n",
        "learner", "scene", "reward/step ± CI95", "paper", "target", "crash"
    );
    for c in &s.cells {
        t += &format!(
            "{:<12} {:<6} {:>20} {:>8} {:>8.0}% {:>8.0}%\n",
            c.learner.label(),
            c.scene.key(),
            c.reward_per_step.pm(4),
            c.paper.map_or("—".into(), |p| format!("{p:.4}")),
            100.0 * c.success.mean,
            100.0 * c.crash.mean
        );
    }
    for (l, q) in &s.mean_q {
        t += &format!(
            "{}: mean Q {} (paper {}); ",
            l.label(),
            q.pm(3),
            paper_row(*l).map_or("—".into(), |(_, q)| format!("{q:.4}"))
        );
    }
    t += "\n";
    for c in &s.convergence {
        t += &format!(
            "{}: steps to 90 % of the rise {}, late training return {}\n",
            c.learner.label(),
            c.steps_to_90.pm(0),
            c.late_return.pm(3)
        );
    }
    t
}

/// `report.md`.
pub fn report_md(plan: &Plan, s: &Summary, figs: &[PathBuf], timing: &str, git: &str) -> String {
    let mut r = String::from("# uav — Form 5 on the embedded simulator\n\n");
    r += &format!(
        "Size `{}` (git {git}): {} seeds, {} training steps per learner (ε 0.3 → 0.01 over {}), {} greedy \
         test flights per scene and seed; reward reading `{:?}` (w0 {}, w1 {}, w2 {}); {timing}.\n\n",
        plan.size,
        plan.seeds.len(),
        plan.train_steps,
        plan.explore_steps,
        plan.eval_episodes,
        plan.log_reading,
        plan.env.reward.w_distance,
        plan.env.reward.w_height,
        plan.env.reward.w_fuel,
    );
    r += "| learner | scene | paper: reward per round | ours: reward per step ± 95 % CI over seeds | ours: flight return | reached target | crashed |\n|---|---|---|---|---|---|---|\n";
    for c in &s.cells {
        r += &format!(
            "| {} | {} | {} | {} | {} | {:.0} % | {:.0} % |\n",
            c.learner.label(),
            c.scene.key(),
            c.paper.map_or("—".into(), |p| format!("{p:.4}")),
            c.reward_per_step.pm(4),
            c.total_reward.pm(3),
            100.0 * c.success.mean,
            100.0 * c.crash.mean
        );
    }
    r += "\n| learner | paper: average Q | ours: mean greedy Q along the test flights |\n|---|---|---|\n";
    for (l, q) in &s.mean_q {
        r += &format!(
            "| {} | {} | {} |\n",
            l.label(),
            paper_row(*l).map_or("—".into(), |(_, q)| format!("{q:.4}")),
            q.pm(3)
        );
    }
    r += "\n## Convergence on the training scene\n\n| learner | steps to 90 % of the rise | late training-episode return | late share reaching the target |\n|---|---|---|---|\n";
    for c in &s.convergence {
        r += &format!(
            "| {} | {} | {} | {} |\n",
            c.learner.label(),
            c.steps_to_90.pm(0),
            c.late_return.pm(3),
            c.late_success.pm(2)
        );
    }
    r += "\n## The paper's claims\n\n| claim | paper | ours | reproduced |\n|---|---|---|---|\n";
    for (_, what, paper, ours, ok) in s.claims() {
        r += &format!("| {what} | {paper} | {ours} | {} |\n", if ok { "yes" } else { "no" });
    }
    r += "\nWhy a claim is or is not reproduced, and the reading of the reward, are discussed in \
          `docs/studies/uav.md`.\n\n## Figures\n\n";
    for f in figs {
        if let Some(n) = f.file_name() {
            r += &format!("- `{}`\n", n.to_string_lossy());
        }
    }
    r
}
