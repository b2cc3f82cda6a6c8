//! `UavEnv`: the quadrotor obstacle course as an rl-core [`Env`] (Gymnasium semantics).
//!
//! - Actions: `Discrete(9)`, index `3·vertical + turn` with verticals (level, climb, descend) and
//!   turns (left, straight, right) — the primitives of [`crate::uav::flight`].
//! - Observation: `Vec<f32>` of `81 × 80` values in [0, 1] ([`crate::uav::observe`]).
//! - Reward (per step): `+terminal` when the body's centre comes within the course's
//!   `target_radius` of the target during the step (terminated); `−terminal` on a contact with an
//!   obstacle or the floor, or on leaving the flight area (terminated); otherwise
//!   `w0·ln(max(r_dis, d_floor)/u) + w1·|z − h| + w2·(w_hor·dis_hor + w_ver·dis_ver)` with
//!   `r_dis = D0 − |target − p|` the progress (m), `D0` the start–target distance, `u` = D0 or
//!   1 m ([`ProgressLog`]), `d_floor` the
//!   flight length of one step (progress below one step counts as one step), `z` the altitude at
//!   the end of the step, `dis_hor`, `dis_ver` the path flown in the step (m). Truncated after
//!   `max_steps`.
//! - Start: the course start, moved across the course by a uniform `±start_jitter_m` and turned by
//!   `±start_yaw_jitter_deg`, from the env's ChaCha8 stream (`reset(Some(seed))` reseeds it; the
//!   physics has no randomness, so the same seed gives the same episode bit for bit).

use crate::error::SimError;
use crate::render::Renderer;
use crate::sensors::Surroundings;
use crate::uav::course::Course;
use crate::uav::flight::{Flight, FlightConfig, FlownStep, Hit};
use crate::uav::observe::{Observation, UavObserver};
use crate::world::World;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_core::checkpoint::EpisodeLog;
use rl_core::{Env, EnvError, Space, Step};
use robots::quadrotor::UavState;

/// What the logarithm of the progress `r_dis` (m) is taken of: the reading of `log(r_dis)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProgressLog {
    /// `ln(r_dis / D0)`, D0 the start–target distance: ≤ 0, 0 at the target.
    #[default]
    Course,
    /// `ln(r_dis / 1 m)`: the progress in metres as written; `w_distance · ln(D0 / 1 m)` more per
    /// step than `Course` (positive once the progress exceeds 1 m).
    Metres,
}

/// The reward's weights (defaults and their reasons: `docs/studies/uav.md`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardConfig {
    /// Weight of the progress term ln(r_dis / unit) (see `progress_log`).
    pub w_distance: f64,
    /// Weight of the height term |z − h| (m).
    pub w_height: f64,
    /// Weight of the fuel term w_hor·dis_hor + w_ver·dis_ver.
    pub w_fuel: f64,
    /// Fuel per metre flown horizontally and vertically (relative units).
    pub fuel_hor: f64,
    pub fuel_ver: f64,
    /// Preferred flight height h (m).
    pub height_m: f64,
    /// Reward at the target (+) and on a crash (−).
    pub terminal: f64,
    /// The unit of the progress under the logarithm.
    #[serde(default)]
    pub progress_log: ProgressLog,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            w_distance: 0.05,
            w_height: -0.05,
            w_fuel: -0.01,
            fuel_hor: 1.0,
            fuel_ver: 0.45,
            height_m: 2.0,
            terminal: 1.5,
            progress_log: ProgressLog::Course,
        }
    }
}

/// Every parameter of the UAV environment.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UavConfig {
    /// Course name in `assets/scenes/` (`uav_train`, `uav_test1`, `uav_test2`) or a path.
    pub course: String,
    pub flight: FlightConfig,
    pub reward: RewardConfig,
    /// Camera image side (pixels) and horizontal field of view (degrees).
    pub image_px: usize,
    pub hfov_deg: f64,
    /// Laser beams, their fan (degrees) and range (m).
    pub laser_beams: usize,
    pub laser_fov_deg: f32,
    pub laser_max_range_m: f32,
    /// Side of the state image (80).
    pub state_size: usize,
    pub max_steps: usize,
    /// Start offset across the course (± m, uniform) and heading (± degrees, uniform).
    pub start_jitter_m: f64,
    pub start_yaw_jitter_deg: f64,
    /// Split rendering rows over rayon threads.
    pub parallel_render: bool,
}

impl Default for UavConfig {
    fn default() -> Self {
        UavConfig {
            course: "uav_train".into(),
            flight: FlightConfig::default(),
            reward: RewardConfig::default(),
            image_px: 256,
            hfov_deg: 60.0,
            laser_beams: 16,
            laser_fov_deg: 60.0,
            laser_max_range_m: 10.0,
            state_size: 80,
            max_steps: 150,
            start_jitter_m: 0.5,
            start_yaw_jitter_deg: 10.0,
            parallel_render: true,
        }
    }
}

impl UavConfig {
    fn validate(&self) -> Result<(), SimError> {
        let r = &self.reward;
        for (name, v) in [
            ("reward.w_distance", r.w_distance),
            ("reward.w_height", r.w_height),
            ("reward.w_fuel", r.w_fuel),
            ("reward.fuel_hor", r.fuel_hor),
            ("reward.fuel_ver", r.fuel_ver),
            ("reward.height_m", r.height_m),
            ("reward.terminal", r.terminal),
        ] {
            if !v.is_finite() {
                return Err(SimError::config(name, v, "a finite number"));
            }
        }
        if self.max_steps == 0 {
            return Err(SimError::config("max_steps", 0, "at least 1"));
        }
        if !(self.start_jitter_m.is_finite() && self.start_jitter_m >= 0.0) {
            return Err(SimError::config("start_jitter_m", self.start_jitter_m, "a number >= 0"));
        }
        if !(self.start_yaw_jitter_deg.is_finite() && (0.0..=90.0).contains(&self.start_yaw_jitter_deg)) {
            return Err(SimError::config(
                "start_yaw_jitter_deg",
                self.start_yaw_jitter_deg,
                "a number in [0, 90]",
            ));
        }
        if !(self.hfov_deg > 1.0 && self.hfov_deg < 179.0) {
            return Err(SimError::config("hfov_deg", self.hfov_deg, "an angle in (1, 179)"));
        }
        Ok(())
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    Target,
    Crash(Hit),
    TimeLimit,
}

/// The UAV obstacle-course environment.
pub struct UavEnv {
    config: UavConfig,
    world: World,
    renderer: Renderer,
    flight: Flight,
    observer: UavObserver,
    rng: ChaCha8Rng,
    steps: usize,
    live: bool,
    outcome: Option<Outcome>,
    /// Poses of the body at each step end of the current episode (start first).
    route: Vec<glam::Vec3>,
    /// The episode's stream and actions, for snapshots.
    log: EpisodeLog,
}

impl std::fmt::Debug for UavEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UavEnv").field("course", &self.config.course).field("steps", &self.steps).finish()
    }
}

impl UavEnv {
    pub fn new(config: UavConfig, seed: u64) -> Result<Self, SimError> {
        config.validate()?;
        let course = Course::resolve(&config.course)?;
        let world = World::try_new(course.scene.clone())?;
        let renderer = Renderer::new(&course.scene);
        let observer = UavObserver::new(
            config.image_px,
            config.hfov_deg,
            config.laser_beams,
            config.laser_fov_deg,
            config.laser_max_range_m,
            config.state_size,
            config.parallel_render,
        )?;
        let flight = Flight::new(course, config.flight.clone())?;
        Ok(UavEnv {
            config,
            world,
            renderer,
            flight,
            observer,
            rng: ChaCha8Rng::seed_from_u64(seed),
            steps: 0,
            live: false,
            outcome: None,
            route: Vec::new(),
            log: EpisodeLog::default(),
        })
    }

    pub fn config(&self) -> &UavConfig {
        &self.config
    }
    pub fn course(&self) -> &Course {
        self.flight.course()
    }
    pub fn flight(&self) -> &Flight {
        &self.flight
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn observer(&self) -> &UavObserver {
        &self.observer
    }
    /// Steps of the current episode.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// How the last episode ended (None while it runs).
    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }
    /// Body positions at the start and after each step of the current episode.
    pub fn route(&self) -> &[glam::Vec3] {
        &self.route
    }

    /// The current observation with its intermediate images.
    pub fn capture(&self) -> Result<Observation, SimError> {
        let at = Surroundings { world: &self.world, renderer: &self.renderer, noise_seed: 0 };
        self.observer.observe(&at, &self.flight.pose())
    }

    /// The non-terminal reward of a flown step.
    pub fn shaping(&self, s: &FlownStep) -> f64 {
        let r = &self.config.reward;
        let c = self.course();
        let d0 = c.length() as f64;
        let p = s.pose.translation.as_dvec3();
        let progress = d0 - p.distance(c.target.as_dvec3());
        let floor = self.flight.primitives().speed * self.flight.primitives().duration;
        let unit = match r.progress_log {
            ProgressLog::Course => d0,
            ProgressLog::Metres => 1.0,
        };
        r.w_distance * (progress.max(floor) / unit).ln()
            + r.w_height * (p.z - r.height_m).abs()
            + r.w_fuel * (r.fuel_hor * s.dis_hor + r.fuel_ver * s.dis_ver)
    }

    fn obs(&self) -> Result<Vec<f32>, EnvError> {
        self.capture().map(|o| o.state).map_err(|e| EnvError::Other(format!("uav observation: {e}")))
    }
}

impl Env for UavEnv {
    type Obs = Vec<f32>;
    type Action = usize;

    fn observation_space(&self) -> Space {
        Space::uniform_box(&[self.config.state_size + 1, self.config.state_size], 0.0, 1.0)
    }

    fn action_space(&self) -> Space {
        Space::Discrete(9)
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.log.begin(&self.rng);
        let j = self.config.start_jitter_m;
        let jy = self.config.start_yaw_jitter_deg.to_radians();
        let dy = if j > 0.0 { self.rng.random_range(-j..=j) } else { 0.0 };
        let dyaw = if jy > 0.0 { self.rng.random_range(-jy..=jy) } else { 0.0 };
        let start = self.course().start.as_dvec3() + glam::DVec3::new(0.0, dy, 0.0);
        self.flight
            .reset(UavState { position: start, yaw: dyaw })
            .map_err(|e| EnvError::Other(format!("uav reset: {e}")))?;
        self.steps = 0;
        self.live = true;
        self.outcome = None;
        self.route = vec![self.flight.pose().translation];
        self.obs()
    }

    fn step(&mut self, action: usize) -> Result<Step<Vec<f32>>, EnvError> {
        if !self.live {
            return Err(EnvError::NeedsReset);
        }
        if action >= 9 {
            return Err(EnvError::BadAction { action: action.to_string(), space: "Discrete(9)".into() });
        }
        let s = self.flight.fly(action).map_err(|e| EnvError::Other(format!("uav flight: {e}")))?;
        self.steps += 1;
        self.route.push(s.pose.translation);
        let reached = s.min_target_distance <= self.course().target_radius as f64;
        let (reward, terminated) = if let Some(hit) = s.hit.filter(|_| !reached) {
            self.outcome = Some(Outcome::Crash(hit));
            (-self.config.reward.terminal, true)
        } else if reached {
            self.outcome = Some(Outcome::Target);
            (self.config.reward.terminal, true)
        } else {
            (self.shaping(&s), false)
        };
        let truncated = !terminated && self.steps >= self.config.max_steps;
        if truncated {
            self.outcome = Some(Outcome::TimeLimit);
        }
        self.live = !(terminated || truncated);
        self.log.push(action);
        Ok(Step { obs: self.obs()?, reward, terminated, truncated })
    }

    /// The stream at the episode's reset and its actions: a flight is rebuilt at each reset
    /// ([`Flight::reset`]) and then a pure function of its actions, so replaying them restores the
    /// rapier world bit for bit.
    fn snapshot(&self) -> Option<Vec<u8>> {
        Some(self.log.to_bytes(&self.rng))
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let r = EpisodeLog::decode(bytes)
            .ok_or_else(|| EnvError::Other("uav snapshot is malformed (not an episode log)".into()))?;
        r.replay_into(
            self,
            "uav",
            |e| &mut e.rng,
            |e| {
                e.log = EpisodeLog::default();
                e.live = false;
                e.steps = 0;
                e.outcome = None;
                e.route.clear();
            },
        )
    }
}
