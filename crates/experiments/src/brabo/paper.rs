//! The paper's published numbers (`docs/studies/brabo.md`), by table, for the paper-vs-ours
//! tables of the report. Nothing here is computed; every value is copied from the text.

/// One row of Table A4: (algorithm, parameter, value, path length mm, average reward, average steps,
/// time s).
pub struct A4Row {
    pub algo: &'static str,
    pub parameter: &'static str,
    pub value: f64,
    pub path_length_mm: f64,
    pub average_reward: f64,
    pub average_steps: f64,
    pub time_s: f64,
}

const fn r(
    algo: &'static str,
    parameter: &'static str,
    value: f64,
    p: f64,
    rw: f64,
    st: f64,
    t: f64,
) -> A4Row {
    A4Row { algo, parameter, value, path_length_mm: p, average_reward: rw, average_steps: st, time_s: t }
}

/// Table A4 "Performance Evaluation of Different reinforcement Learning Algorithms", verbatim
/// (including the paper's own inconsistencies, e.g. Q-learning lr 1 average steps 20 vs 206.7 in
/// the identical centre configuration, SARSA lr 1 average steps 556.66 = its average reward).
pub const TABLE_A4: &[A4Row] = &[
    r("q_learning", "episodes", 1000.0, 198.16, 1286.3, 270.8, 553.19),
    r("q_learning", "episodes", 3000.0, 198.16, 1160.9, 244.13, 1419.1),
    r("q_learning", "episodes", 5000.0, 198.16, 1104.8, 206.7, 2387.2),
    r("sarsa", "episodes", 1000.0, 198.16, 617.2, 134.4, 285.76),
    r("sarsa", "episodes", 3000.0, 198.16, 568.4, 124.9, 852.78),
    r("sarsa", "episodes", 5000.0, 198.16, 556.66, 122.4, 1455.2),
    r("dqn", "episodes", 1000.0, 216.07, 7.0, 10.0, 301.79),
    r("dqn", "episodes", 3000.0, 234.57, -110.4, 300.0, 2211.4),
    r("dqn", "episodes", 5000.0, 216.07, 228.8, 54.6, 3957.4),
    r("double_dqn", "episodes", 1000.0, 216.07, 7.0, 10.0, 321.4),
    r("double_dqn", "episodes", 3000.0, 216.07, 6.8, 10.2, 1022.9),
    r("double_dqn", "episodes", 5000.0, 216.07, 6.6, 10.4, 3735.1),
    r("q_learning", "steps_per_episode", 50.0, 234.57, 174.76, 49.73, 970.71),
    r("q_learning", "steps_per_episode", 100.0, 198.16, 376.8, 88.96, 1305.2),
    r("q_learning", "steps_per_episode", 300.0, 198.16, 1104.8, 206.7, 2387.2),
    r("sarsa", "steps_per_episode", 50.0, 198.16, 182.36, 47.5, 902.93),
    r("sarsa", "steps_per_episode", 100.0, 198.16, 556.66, 122.4, 1455.2),
    r("sarsa", "steps_per_episode", 300.0, 198.16, 1143.26, 240.33, 2073.9),
    r("dqn", "steps_per_episode", 50.0, 90.131, -50.0, 50.0, 2102.6),
    r("dqn", "steps_per_episode", 100.0, 233.98, 715.6, 191.4, 3844.3),
    r("dqn", "steps_per_episode", 300.0, 216.07, 228.8, 54.6, 3957.4),
    r("double_dqn", "steps_per_episode", 50.0, 348.08, 126.0, 46.6, 2305.8),
    r("double_dqn", "steps_per_episode", 100.0, 216.07, -34.4, 48.0, 3955.0),
    r("double_dqn", "steps_per_episode", 300.0, 216.07, 6.6, 10.4, 3735.1),
    r("q_learning", "learning_rate", 0.0001, 198.16, 902.93, 208.3, 2335.7),
    r("q_learning", "learning_rate", 0.2, 198.16, 898.23, 224.5, 2351.4),
    r("q_learning", "learning_rate", 1.0, 198.16, 1104.8, 20.0, 2387.2),
    r("sarsa", "learning_rate", 0.0001, 216.07, -0.7, 18.1, 869.14),
    r("sarsa", "learning_rate", 0.2, 216.07, -0.7, 18.1, 709.74),
    r("sarsa", "learning_rate", 1.0, 198.16, 556.66, 556.66, 1455.2),
    r("dqn", "learning_rate", 0.0001, 216.07, 228.8, 54.6, 3957.4),
    r("dqn", "learning_rate", 0.2, 0.0, 7.0, 10.0, 3894.3),
    r("dqn", "learning_rate", 1.0, 216.07, -300.0, 300.0, 11740.0),
    r("double_dqn", "learning_rate", 0.0001, 216.07, 6.6, 10.4, 3735.1),
    r("double_dqn", "learning_rate", 0.2, 216.07, 6.6, 10.4, 3607.6),
    r("double_dqn", "learning_rate", 1.0, 216.07, 7.0, 10.0, 11782.0),
    r("q_learning", "gamma", 0.01, 17.9, -214.33, 288.63, 2818.0),
    r("q_learning", "gamma", 0.5, 0.0, -131.76, 298.3, 2748.6),
    r("q_learning", "gamma", 0.99, 198.16, 1104.8, 206.7, 2387.2),
    r("sarsa", "gamma", 0.01, 162.35, -205.0, 213.76, 2172.5),
    r("sarsa", "gamma", 0.5, 216.07, -0.7, 18.1, 840.06),
    r("sarsa", "gamma", 0.99, 198.16, 556.66, 206.7, 1455.2),
    r("dqn", "gamma", 0.01, 109.22, -19.2, 80.6, 6026.5),
    r("dqn", "gamma", 0.5, 17.9, -4.8, 21.8, 13652.0),
    r("dqn", "gamma", 0.99, 216.07, 228.8, 228.8, 3957.4),
    r("double_dqn", "gamma", 0.01, 0.0, -300.0, 300.0, 2356.3),
    r("double_dqn", "gamma", 0.5, 216.07, 7.0, 10.0, 6657.1),
    r("double_dqn", "gamma", 0.99, 216.07, 6.6, 10.4, 3735.1),
];

/// Table 2 "Average Path of Different Reinforcement Learning Algorithms" (mm): per algorithm, the
/// mean path length over the three values of (episodes, steps/episode, learning rate, discount).
pub const TABLE_2: &[(&str, [f64; 4])] = &[
    ("q_learning", [198.16, 210.29, 198.16, 192.19]),
    ("sarsa", [198.16, 198.16, 210.1, 72.02]),
    ("dqn", [198.16, 180.06, 216.07, 114.39]),
    ("double_dqn", [198.16, 216.07, 216.07, 216.07]),
];

/// Table 3 "Average Steps and Elapsed Time": (algorithm, elapsed time s, average steps) at
/// (5000 episodes, 300 steps, learning rate 1, discount 0.99).
pub const TABLE_3: &[(&str, f64, f64)] = &[
    ("q_learning", 2387.2, 206.7),
    ("sarsa", 2073.9, 122.4),
    ("dqn", 3957.4, 54.6),
    ("double_dqn", 3735.1, 10.4),
];

/// Table 4 "Total Agent Steps" for 5000 episodes of at most 300 steps.
pub const TABLE_4: &[(&str, u64)] =
    &[("q_learning", 1_227_734), ("sarsa", 641_319), ("dqn", 399_929), ("double_dqn", 380_299)];

/// Table 5 bounds: (name, lower, upper).
pub const TABLE_5: &[(&str, f64, f64)] = &[
    ("episodes", 200.0, 5000.0),
    ("steps_per_episode", 50.0, 500.0),
    ("learning_rate", 0.0, 1.0),
    ("gamma", 0.0, 1.0),
];

/// Table 6 "Results Obtained from the Optimization Algorithm": (episodes, steps, learning rate,
/// discount) for GA and PSO.
pub const TABLE_6_GA: [f64; 4] = [5000.0, 298.0, 0.987, 1.0];
pub const TABLE_6_PSO: [f64; 4] = [4598.0, 300.0, 0.99, 0.99];

/// Eq. 11, grid (row x, column y) → robot (X, Y) mm: `[[15.316, −10.105, 523.594], [9.837, 14.784,
/// 2.932]]` (the third row of the paper's 4 × 4 matrix is zero, the fourth `[0 0 0 1]`).
pub const EQ11: [[f64; 3]; 2] = [[15.316, -10.105, 523.594], [9.837, 14.784, 2.932]];

/// The start position the robot drove to (Fig. 16a): eq. 11 at cell (1, 1).
pub const START_MM: (f64, f64) = (528.805, 27.553);
/// The goal the robot reached in the Fig. 15b/16 layout (Fig. 16c); eq. 11 gives it for cell (7, 9).
pub const FIG16_GOAL_MM: (f64, f64) = (539.86, 204.84);

/// Table 1 "Transformed Coordinates of Colored Objects": (object, pixel, grid cell, robot mm). The
/// robot column does not follow from eq. 11 (e.g. cell (2,3) → (523.91, 66.96) by eq. 11); the
/// report shows both.
/// (object, pixel (u, v), grid (row, col), robot (X, Y) mm).
pub type Table1Row = (&'static str, (f64, f64), (u32, u32), (f64, f64));

pub const TABLE_1: &[Table1Row] = &[
    ("start (blue)", (131.0, 79.0), (1, 1), (530.9, 26.12)),
    ("goal (red)", (582.0, 290.0), (5, 9), (488.71, 344.0)),
    ("obstacle 1 (green)", (235.0, 102.0), (2, 3), (519.17, 105.11)),
    ("obstacle 2 (green)", (582.0, 290.0), (4, 8), (478.72, 293.93)),
];

/// The headline ordering of Section 6.
pub const ORDERING: [&str; 4] = ["double_dqn", "dqn", "sarsa", "q_learning"];

/// Fig. 15 path lengths with Double DQN for the other layouts (mm): (a) two obstacles, (b) two
/// obstacles with another goal, (c) three obstacles (misses the goal by ~40 mm in x, 4 mm in y),
/// (d) four obstacles.
pub const FIG15_PATHS_MM: [(&str, f64); 4] = [
    ("two_obstacles", 198.16),
    ("two_obstacles_goal_b", 252.47),
    ("three_obstacles", 233.97),
    ("four_obstacles", 252.47),
];
