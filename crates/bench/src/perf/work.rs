//! Deterministic workloads behind every headline figure, shared by `cargo xtask perf`, the
//! criterion benches of `crates/bench/benches/` and the instruction-count kernels of `.ci/regress`.
//!
//! Each workload is built once (its set-up is not measured) and then exposes one `run`-style method
//! that does exactly one item of work (one train step, one env step, one stereo pair …). Everything
//! is seeded: the same build gives the same work, bit for bit.

use anyhow::{Context, Result, anyhow};
use nets::{Adam, AdamConfig, LayerSpec, Mode, Optimizer, Sequential, Tensor};
use rl_core::dqn::{Dqn, DqnConfig};
use rl_core::envs::{CartPole, GridConfig, GridWorld};
use rl_core::replay::{Batch, ReplayBuffer};
use rl_core::tabular::{Identity, Tabular, TabularConfig};
use rl_core::train::{Budget, Explore, Plan, train};
use rl_core::wrappers::TimeLimit;
use rl_core::{Env, Schedule};
use robots::{IkOptions, IkTarget, Robot};
use sim_worlds::Pose2;
use sim_worlds::camera::{CameraModel, pinhole};
use sim_worlds::miro::{FORWARD, LEFT, MiroConfig, MiroEnv, ObsMode};
use sim_worlds::render::{DepthImage, RenderSettings, Renderer, RgbImage, depth_image, rgb_image};
use sim_worlds::scene::Scene;
use stereo_vision::calib::render::{Board, MiroEyes, calibration_set};
use stereo_vision::calib::{
    CalibrateOptions, DetectParams, PairCalibration, PatternSize, StereoOptions, calibrate_camera,
    calibrate_pair, find_chessboard_corners, stereo_calibrate,
};
use stereo_vision::sgbm::{SgbmMode, StereoSgbm, StereoSgbmParams};
use stereo_vision::{Disparity, Distortion, Image, StereoBm, StereoBmParams};

/// A tiny deterministic generator (SplitMix64) for inputs; the workloads need no `rand` stream.
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f32 {
        2.0 * self.next_f32() - 1.0
    }
}

// ---------------------------------------------------------------------------------------------
// nets

/// One benchmark network: its layers, its input shape per sample and its batch.
#[derive(Debug, Clone, serde::Serialize)]
pub struct NetShape {
    /// Figure suffix, e.g. `mlp_3_10_3`.
    pub name: &'static str,
    /// The layers (the same JSON is handed to the PyTorch peer).
    pub layers: Vec<LayerSpec>,
    /// Input shape of one sample (`[features]`, `[C, H, W]` or `[T, features]`).
    pub input: Vec<usize>,
    /// Batch size.
    pub batch: usize,
}

impl NetShape {
    /// Multiply–adds of one forward pass of one sample in the weight layers (linear, conv, LSTM).
    pub fn forward_macs(&self) -> Result<u64> {
        let mut shape: Vec<usize> = std::iter::once(1).chain(self.input.iter().copied()).collect();
        let mut macs = 0u64;
        for l in &self.layers {
            match l {
                LayerSpec::Linear { inputs, outputs } => {
                    let rows: usize = shape[..shape.len() - 1].iter().product();
                    macs += (rows * inputs * outputs) as u64;
                    let n = shape.len();
                    shape[n - 1] = *outputs;
                }
                LayerSpec::Conv2d { in_channels, out_channels, kernel, stride, padding } => {
                    let (h, w) = (shape[2], shape[3]);
                    let oh = (h + 2 * padding[0] - kernel[0]) / stride[0] + 1;
                    let ow = (w + 2 * padding[1] - kernel[1]) / stride[1] + 1;
                    macs += (oh * ow * out_channels * in_channels * kernel[0] * kernel[1]) as u64;
                    shape = vec![1, *out_channels, oh, ow];
                }
                LayerSpec::MaxPool2d { kernel, stride } => {
                    let oh = (shape[2] - kernel[0]) / stride[0] + 1;
                    let ow = (shape[3] - kernel[1]) / stride[1] + 1;
                    shape = vec![1, shape[1], oh, ow];
                }
                LayerSpec::Flatten => shape = vec![1, shape[1..].iter().product()],
                // no benchmark shape folds time into the batch; the count above assumes one sample
                LayerSpec::FoldTime | LayerSpec::UnfoldTime { .. } => {
                    return Err(anyhow!("{}: a time-folded network's operations are not counted", self.name));
                }
                LayerSpec::LstmLast { input_size, hidden_size }
                | LayerSpec::Lstm { input_size, hidden_size } => {
                    let t = shape[1];
                    macs += (t * 4 * hidden_size * (input_size + hidden_size)) as u64;
                    shape = if matches!(l, LayerSpec::LstmLast { .. }) {
                        vec![1, *hidden_size]
                    } else {
                        vec![1, t, *hidden_size]
                    };
                }
                LayerSpec::Dueling { inputs, actions } => {
                    macs += (inputs * (actions + 1)) as u64;
                    shape = vec![1, *actions];
                }
                LayerSpec::Relu | LayerSpec::Tanh | LayerSpec::Dropout { .. } => {}
            }
        }
        Ok(macs)
    }

    /// FLOPs of one train step (forward, backward to weights and inputs: 3 × 2 × MACs per sample).
    pub fn train_flops(&self) -> Result<f64> {
        Ok(6.0 * self.forward_macs()? as f64 * self.batch as f64)
    }
}

/// The five benchmark shapes: 3→10→3 (batch 32), 5→128→3 with dropout 0.2
/// (batch 64), 4→256→256→2 (batch 64), the UAV CNN on one 81×80 channel (batch 32) and an LSTM
/// 1→24→4 over 8 steps (batch 64).
///
/// The UAV CNN is the study's DQN network (`docs/studies/uav.md`, Form 1): conv 8×8×32 s4 pad 2 →
/// 20 × 20, max-pool 2×2 s2 → 10 × 10, conv 4×4×64 s2 pad 1 → 5 × 5, conv 3×3×64 s1 pad 1 → 5 × 5,
/// FC 1600 → 512 → 9 Q-values; the integration test `bench_uav_cnn_is_the_study_network` keeps
/// the two equal.
pub fn net_shapes() -> Vec<NetShape> {
    vec![
        NetShape { name: "mlp_3_10_3", layers: LayerSpec::mlp(&[3, 10, 3]), input: vec![3], batch: 32 },
        NetShape {
            name: "mlp_5_128_3_dropout",
            layers: vec![
                LayerSpec::linear(5, 128),
                LayerSpec::Relu,
                LayerSpec::Dropout { p: 0.2 },
                LayerSpec::linear(128, 3),
            ],
            input: vec![5],
            batch: 64,
        },
        NetShape {
            name: "mlp_4_256_256_2",
            layers: LayerSpec::mlp(&[4, 256, 256, 2]),
            input: vec![4],
            batch: 64,
        },
        NetShape {
            name: "cnn_uav_81x80",
            layers: [
                uav_trunk(),
                vec![LayerSpec::linear(64 * 5 * 5, 512), LayerSpec::Relu, LayerSpec::linear(512, 9)],
            ]
            .concat(),
            input: vec![1, 81, 80],
            batch: 32,
        },
        NetShape {
            // the simnav study's CNN (docs/studies/simnav.md): 4 stacked 84 × 84 depth frames,
            // conv 8×8×16 s4, conv 4×4×32 s2, FC 256, dropout 0.2, dueling head over 10 actions
            name: "cnn_simnav_4x84x84",
            layers: vec![
                LayerSpec::conv2d(4, 16, [8, 8], [4, 4], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::conv2d(16, 32, [4, 4], [2, 2], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::Flatten,
                LayerSpec::linear(32 * 9 * 9, 256),
                LayerSpec::Relu,
                LayerSpec::Dropout { p: 0.2 },
                LayerSpec::Dueling { inputs: 256, actions: 10 },
            ],
            input: vec![4, 84, 84],
            batch: 32,
        },
        NetShape {
            name: "lstm_1_24_4_t8",
            layers: vec![LayerSpec::LstmLast { input_size: 1, hidden_size: 24 }, LayerSpec::linear(24, 4)],
            input: vec![8, 1],
            batch: 64,
        },
    ]
}

/// The UAV study's convolutional trunk on one `1 × 81 × 80` state (as
/// `experiments::uav::config::trunk`, which `bench` does not depend on): conv 8×8×32 s4 pad 2,
/// max-pool 2×2 s2, conv 4×4×64 s2 pad 1, conv 3×3×64 s1 pad 1, ReLUs, flattened to 1600.
pub fn uav_trunk() -> Vec<LayerSpec> {
    vec![
        LayerSpec::conv2d(1, 32, [8, 8], [4, 4], [2, 2]),
        LayerSpec::Relu,
        LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
        LayerSpec::conv2d(32, 64, [4, 4], [2, 2], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::conv2d(64, 64, [3, 3], [1, 1], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::Flatten,
    ]
}

/// One forward + MSE + backward + Adam step of a [`NetShape`] on a fixed random batch.
pub struct NetStep {
    net: Sequential,
    opt: Adam,
    x: Tensor,
    target: Tensor,
    grad: Tensor,
}

impl NetStep {
    /// Builds the network (seed 0), Adam (lr 1e-3) and a fixed batch.
    pub fn new(shape: &NetShape) -> Result<Self> {
        let net = Sequential::new(&shape.layers, 0).map_err(|e| anyhow!("net {}: {e}", shape.name))?;
        let mut ishape = vec![shape.batch];
        ishape.extend_from_slice(&shape.input);
        let oshape = net.output_shape(&ishape).map_err(|e| anyhow!("net {}: {e}", shape.name))?;
        let mut rng = SplitMix(1);
        let n: usize = ishape.iter().product();
        let x = Tensor::new(ishape, (0..n).map(|_| rng.sym()).collect())?;
        let m: usize = oshape.iter().product();
        let target = Tensor::new(oshape.clone(), (0..m).map(|_| rng.sym()).collect())?;
        let grad = Tensor::zeros(&oshape);
        let opt = Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() });
        Ok(NetStep { net, opt, x, target, grad })
    }

    /// One train step; returns the loss.
    pub fn step(&mut self) -> Result<f32> {
        let pred = self.net.forward_ref(&self.x, Mode::Train)?;
        let loss = nets::mse_into(pred, &self.target, &mut self.grad)?;
        // the gradients stored rather than zeroed and added to (the same values, see
        // `Sequential::backward_params_replace`), as PyTorch's `zero_grad()` sets them to `None`
        // and its backward pass writes them; and as the DQN's train step does
        self.net.backward_params_replace(&self.grad)?;
        self.opt.step(&mut self.net)?;
        Ok(loss)
    }

    /// Number of parameters.
    pub fn param_count(&self) -> usize {
        self.net.param_count()
    }
}

// ---------------------------------------------------------------------------------------------
// rl-core

/// CartPole transitions from a seeded random policy, `n` of them.
fn cartpole_transitions(n: usize, seed: u64, mut f: impl FnMut(&[f32], usize, f64, &[f32], bool, bool)) {
    let mut env = CartPole::v1();
    let mut rng = SplitMix(seed);
    let Ok(mut obs) = env.reset(Some(seed)) else { return };
    for _ in 0..n {
        let a = (rng.next_u64() & 1) as usize;
        let Ok(s) = env.step(a) else { break };
        f(&obs, a, s.reward, &s.obs, s.terminated, s.done());
        obs = if s.done() {
            let Ok(o) = env.reset(None) else { break };
            o
        } else {
            s.obs
        };
    }
}

/// One DQN gradient step with the RL-Zoo CartPole settings (batch 64, 4→256→256→2, Huber, Adam,
/// clip 10) on a replay buffer holding 10 000 random-policy CartPole transitions.
pub struct DqnUpdate {
    agent: Dqn,
}

impl DqnUpdate {
    /// Builds the agent (seed 0) and fills its replay.
    pub fn new() -> Result<Self> {
        let mut agent = Dqn::new(4, 2, DqnConfig::default(), 0).map_err(|e| anyhow!("dqn: {e}"))?;
        let mut err = None;
        cartpole_transitions(10_000, 3, |o, a, r, n, t, e| {
            if let Err(x) = agent.remember(o, a, r, n, t, e) {
                err = Some(x);
            }
        });
        if let Some(e) = err {
            return Err(anyhow!("dqn replay: {e}"));
        }
        Ok(DqnUpdate { agent })
    }
    /// One gradient step; returns the TD loss.
    pub fn step(&mut self) -> Result<f32> {
        Ok(self.agent.train_step().map_err(|e| anyhow!("dqn train_step: {e}"))?.loss)
    }
}

/// Sampling a batch of 64 from a full 100 000-transition CartPole replay buffer.
pub struct ReplaySample {
    buf: ReplayBuffer,
    batch: Batch,
}

impl ReplaySample {
    /// Fills the buffer with random-policy transitions.
    pub fn new() -> Result<Self> {
        let mut buf = ReplayBuffer::new(100_000, 4, 5);
        let mut err = None;
        cartpole_transitions(100_000, 7, |o, a, r, n, t, e| {
            if let Err(x) = buf.push(o, a, r as f32, n, t, e) {
                err = Some(x);
            }
        });
        if let Some(e) = err {
            return Err(anyhow!("replay: {e}"));
        }
        Ok(ReplaySample { buf, batch: Batch::default() })
    }
    /// One batch of 64; returns the sum of its rewards (to keep it observable).
    pub fn sample(&mut self) -> f32 {
        self.buf.sample(64, &mut self.batch);
        self.batch.rewards.iter().sum()
    }
}

/// Tabular Q-learning on a 7 × 10 grid world with two obstacles (the BRABO study's size, as
/// rl-core's own bench).
pub struct GridQ {
    env: GridWorld,
    agent: Tabular<Identity>,
    cap: u64,
}

impl GridQ {
    /// The 7 × 10 grid, α 0.5, γ 0.99, ε 0.1, episodes of at most 300 steps.
    pub fn new() -> Result<Self> {
        let grid = GridConfig {
            rows: 7,
            cols: 10,
            start: (1, 1),
            goal: (5, 9),
            obstacles: vec![(2, 3), (4, 8)],
            ..GridConfig::default()
        };
        let env = GridWorld::new(grid).map_err(|e| anyhow!("grid: {e}"))?;
        let cfg = TabularConfig {
            alpha: 0.5,
            gamma: 0.99,
            epsilon: Schedule::constant(0.1),
            max_steps_per_episode: 300,
            ..TabularConfig::default()
        };
        let n_actions = env.action_space().n().unwrap_or(4);
        let cap = cfg.max_steps_per_episode;
        let agent = Tabular::new(Identity { n: env.n_states() }, n_actions, cfg);
        Ok(GridQ { env, agent, cap })
    }
    /// Trains `steps` env steps through the training loop (episodes cut at 300 steps, ε 0.1);
    /// returns the steps done.
    pub fn run(&mut self, steps: u64) -> Result<u64> {
        let plan = Plan {
            budget: Budget::Steps { total: steps, max_episode_steps: Some(self.cap) },
            explore: Explore::per_step(Schedule::constant(0.1)),
            reset_seed: None,
        };
        let r = train(&mut self.agent, &mut self.env, &plan, &mut [])
            .map_err(|e| anyhow!("grid q-learning: {e}"))?;
        Ok(r.steps)
    }
}

/// CartPole-v1 env steps (with its 500-step limit) under a fixed pseudo-random action sequence.
pub struct CartPoleSteps {
    env: TimeLimit<CartPole>,
    rng: SplitMix,
}

impl Default for CartPoleSteps {
    fn default() -> Self {
        let mut env = CartPole::v1();
        // CartPole's reset cannot fail
        let _ = env.reset(Some(0));
        CartPoleSteps { env, rng: SplitMix(11) }
    }
}

impl CartPoleSteps {
    /// One step (resetting at the end of an episode); returns the reward.
    pub fn step(&mut self) -> f64 {
        let a = (self.rng.next_u64() & 1) as usize;
        match self.env.step(a) {
            Ok(s) => {
                if s.done() {
                    let _ = self.env.reset(None);
                }
                s.reward
            }
            Err(_) => {
                let _ = self.env.reset(None);
                0.0
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// sim-worlds

/// MiRo room env steps (observation included), single-threaded, no recording; actions
/// FORWARD ×4, LEFT ×1 repeating (as sim-worlds' own bench).
pub struct MiroSteps {
    env: MiroEnv,
    k: usize,
}

impl MiroSteps {
    /// `obs`: stereo or depth; `width`×`height` eye images (0 keeps the study's 320×180).
    pub fn new(obs: ObsMode, width: u32, height: u32) -> Result<Self> {
        let mut cfg = MiroConfig::room(obs);
        cfg.parallel_render = false;
        cfg.record = false;
        if width > 0 {
            cfg.width = width;
            cfg.height = height;
        }
        let mut env = MiroEnv::new(cfg, 1).map_err(|e| anyhow!("miro env: {e}"))?;
        env.reset(Some(1)).map_err(|e| anyhow!("miro reset: {e}"))?;
        Ok(MiroSteps { env, k: 0 })
    }
    /// One env step; returns the reward.
    pub fn step(&mut self) -> Result<f64> {
        self.k += 1;
        let s = self
            .env
            .step(if self.k.is_multiple_of(5) { LEFT } else { FORWARD })
            .map_err(|e| anyhow!("miro step: {e}"))?;
        if s.done() {
            self.env.reset(None).map_err(|e| anyhow!("miro reset: {e}"))?;
        }
        Ok(s.reward)
    }
}

/// The UAV study's observation at the training course's start, on one thread: its forward camera
/// rendered at 256 × 256 RGB (60° field), then grey, the bilinear 80 × 80 resize and the 16-beam
/// laser row, i.e. `UavEnv::capture` (more than the camera alone, which is what the TinyRenderer
/// peer renders).
pub struct UavCamera {
    env: sim_worlds::uav::UavEnv,
}

impl UavCamera {
    pub fn new() -> Result<Self> {
        let cfg = sim_worlds::uav::UavConfig { parallel_render: false, ..Default::default() };
        let mut env = sim_worlds::uav::UavEnv::new(cfg, 1).map_err(|e| anyhow!("uav env: {e}"))?;
        env.reset(Some(1)).map_err(|e| anyhow!("uav reset: {e}"))?;
        Ok(UavCamera { env })
    }

    /// The camera's image side (pixels).
    pub fn side(&self) -> usize {
        self.env.config().image_px
    }

    /// One observation; returns one state value (to keep it observable).
    pub fn capture(&self) -> Result<f32> {
        let obs = self.env.capture().map_err(|e| anyhow!("uav capture: {e}"))?;
        Ok(obs.state[obs.state.len() / 2])
    }
}

/// SimNav env steps (one 84 × 84 depth frame each, single-threaded, no recording) in the Corridor
/// or in Generic maps (a new map per episode); actions: forward ×4, then forward with a 10° turn.
pub struct SimnavSteps {
    env: sim_worlds::simnav::SimnavEnv,
    k: usize,
}

impl SimnavSteps {
    pub fn new(map: sim_worlds::simnav::MapKind) -> Result<Self> {
        let cfg = sim_worlds::simnav::SimnavConfig { map, ..Default::default() };
        let mut env = sim_worlds::simnav::SimnavEnv::new(cfg, 1).map_err(|e| anyhow!("simnav env: {e}"))?;
        env.reset(Some(1)).map_err(|e| anyhow!("simnav reset: {e}"))?;
        Ok(SimnavSteps { env, k: 0 })
    }
    /// One env step; returns the reward.
    pub fn step(&mut self) -> Result<f64> {
        self.k += 1;
        let s = self
            .env
            .step(if self.k.is_multiple_of(5) { 2 } else { 0 })
            .map_err(|e| anyhow!("simnav step: {e}"))?;
        if s.done() {
            self.env.reset(None).map_err(|e| anyhow!("simnav reset: {e}"))?;
        }
        Ok(s.reward)
    }
}

/// Steps of the UAV course as the study trains in it: the 256 × 256 camera (one thread), grey,
/// resize, the laser row and one rapier-flown primitive a step, cycling through the nine actions.
pub struct UavSteps {
    env: sim_worlds::uav::UavEnv,
    k: usize,
}

impl UavSteps {
    pub fn new() -> Result<Self> {
        let cfg = sim_worlds::uav::UavConfig { parallel_render: false, ..Default::default() };
        let mut env = sim_worlds::uav::UavEnv::new(cfg, 1).map_err(|e| anyhow!("uav env: {e}"))?;
        env.reset(Some(1)).map_err(|e| anyhow!("uav reset: {e}"))?;
        Ok(UavSteps { env, k: 0 })
    }
    /// One env step; returns the reward.
    pub fn step(&mut self) -> Result<f64> {
        self.k += 1;
        let s = self.env.step(self.k % 9).map_err(|e| anyhow!("uav step: {e}"))?;
        if s.done() {
            self.env.reset(None).map_err(|e| anyhow!("uav reset: {e}"))?;
        }
        Ok(s.reward)
    }
}

/// Renders of the MiRo room from the eye poses at a fixed robot pose (as sim-worlds' bench).
pub struct RenderWork {
    renderer: Renderer,
    left: sim_worlds::Pose3,
    right: sim_worlds::Pose3,
}

impl RenderWork {
    /// The MiRo room from pose (3.5, 6.5, −2.0).
    pub fn new() -> Result<Self> {
        let scene = Scene::builtin("miro_room").map_err(|e| anyhow!("scene miro_room: {e}"))?;
        let renderer = Renderer::new(&scene);
        let env = MiroEnv::new(MiroConfig::room(ObsMode::Stereo), 1).map_err(|e| anyhow!("miro env: {e}"))?;
        let (left, right) = env.eye_poses(Pose2::new(3.5, 6.5, -2.0));
        Ok(RenderWork { renderer, left, right })
    }

    /// A stereo pair of RGB eye images `w`×`h` (the study's 120° × 62° eyes, noise σ 2).
    ///
    /// # Panics
    /// If `w` or `h` is below 32 × 16.
    pub fn stereo(&self, w: u32, h: u32, parallel: bool) -> StereoRender<'_> {
        let cfg = MiroConfig { width: w, height: h, ..MiroConfig::room(ObsMode::Stereo) };
        let cam = CameraModel::new(sim_worlds::miro::eye_camera(&cfg).expect("a MiRo eye of at least 32x16"));
        let (w, h) = (w as usize, h as usize);
        StereoRender {
            work: self,
            cam,
            settings: RenderSettings { noise_sigma: 2.0, noise_seed: 1, parallel },
            a: rgb_image(w, h),
            b: rgb_image(w, h),
        }
    }

    /// 84×84 depth frames (90° hfov), one per thread when `pair` (two frames via `rayon::join`).
    pub fn depth84(&self) -> Depth84<'_> {
        Depth84 {
            work: self,
            cam: CameraModel::new(pinhole(84, 84, 90.0, Distortion::NONE).expect("a valid 84x84 camera")),
            a: depth_image(84, 84),
            b: depth_image(84, 84),
        }
    }
}

/// See [`RenderWork::stereo`].
pub struct StereoRender<'a> {
    work: &'a RenderWork,
    cam: CameraModel,
    settings: RenderSettings,
    a: RgbImage,
    b: RgbImage,
}

impl StereoRender<'_> {
    /// Renders both eyes; returns one pixel value (to keep it observable).
    pub fn render(&mut self) -> u8 {
        let w = self.work;
        w.renderer.render(&self.cam, &w.left, &self.settings, Some(&mut self.a), None);
        w.renderer.render(&self.cam, &w.right, &self.settings, Some(&mut self.b), None);
        self.a.get(0, 0, 0) ^ self.b.get(0, 0, 0)
    }
}

/// See [`RenderWork::depth84`].
pub struct Depth84<'a> {
    work: &'a RenderWork,
    cam: CameraModel,
    a: DepthImage,
    b: DepthImage,
}

impl Depth84<'_> {
    /// One frame on the calling thread.
    pub fn one(&mut self) -> f32 {
        let w = self.work;
        let s = RenderSettings { parallel: false, ..Default::default() };
        w.renderer.render(&self.cam, &w.left, &s, None, Some(&mut self.a));
        self.a.get(42, 42, 0)
    }
    /// Two frames, one per rayon thread.
    pub fn two(&mut self) -> f32 {
        let w = self.work;
        let s = RenderSettings { parallel: false, ..Default::default() };
        let (cam, a, b) = (&self.cam, &mut self.a, &mut self.b);
        rayon::join(
            || w.renderer.render(cam, &w.left, &s, None, Some(a)),
            || w.renderer.render(cam, &w.right, &s, None, Some(b)),
        );
        self.a.get(42, 42, 0) + self.b.get(42, 42, 0)
    }
}

// ---------------------------------------------------------------------------------------------
// stereo-vision

/// A synthetic rectified stereo pair with exact disparities: a textured slanted background
/// (disparity 8 → 24 px left to right) and two fronto-parallel boxes (36 and 52 px). The texture is
/// value noise at 3 px and 9 px scales plus fine noise, so every block has structure.
pub fn synthetic_pair(width: usize, height: usize, seed: u64) -> (Image<u8>, Image<u8>) {
    // A texture wider than the image so that shifted samples stay inside it.
    let tw = width + 128;
    let lattice = |scale: usize, salt: u64| {
        let gw = tw / scale + 2;
        let gh = height / scale + 2;
        let mut rng = SplitMix(seed ^ salt);
        let g: Vec<f32> = (0..gw * gh).map(|_| rng.next_f32()).collect();
        move |x: f32, y: f32| {
            let (fx, fy) = (x / scale as f32, y / scale as f32);
            let (ix, iy) = (fx as usize, fy as usize);
            let (tx, ty) = (fx - ix as f32, fy - iy as f32);
            let at = |i: usize, j: usize| g[j.min(gh - 1) * gw + i.min(gw - 1)];
            let top = at(ix, iy) * (1.0 - tx) + at(ix + 1, iy) * tx;
            let bot = at(ix, iy + 1) * (1.0 - tx) + at(ix + 1, iy + 1) * tx;
            top * (1.0 - ty) + bot * ty
        }
    };
    let coarse = lattice(9, 0xC0A5);
    let fine = lattice(3, 0xF1E);
    let mut rng = SplitMix(seed ^ 0xA0A0);
    let grain: Vec<f32> = (0..tw * height).map(|_| rng.next_f32()).collect();
    let texture = |x: f32, y: usize| {
        let xi = (x.max(0.0) as usize).min(tw - 1);
        let v = 0.45 * coarse(x, y as f32) + 0.4 * fine(x, y as f32) + 0.15 * grain[y * tw + xi];
        (v * 235.0 + 10.0).clamp(0.0, 255.0) as u8
    };
    let disparity = |x: usize, y: usize| -> f32 {
        let (w, h) = (width as f32, height as f32);
        let (u, v) = (x as f32 / w, y as f32 / h);
        if (0.15..0.4).contains(&u) && (0.2..0.6).contains(&v) {
            52.0
        } else if (0.55..0.85).contains(&u) && (0.45..0.9).contains(&v) {
            36.0
        } else {
            8.0 + 16.0 * u
        }
    };
    // Texture coordinates are attached to the surface: left pixel x sees texture x + 64; the
    // right eye sees that point at x − d. Splat every left pixel into the right row, nearer
    // surfaces (larger d) winning; right pixels no left pixel reaches see the background.
    let left = Image::from_fn(width, height, |x, y| texture(x as f32 + 64.0, y));
    let mut right = Image::<u8>::new(width, height, 1);
    let mut zbuf = vec![f32::NEG_INFINITY; width];
    for y in 0..height {
        zbuf.fill(f32::NEG_INFINITY);
        for xl in 0..width {
            let d = disparity(xl, y);
            let xr = (xl as f32 - d).round();
            if xr >= 0.0 && (xr as usize) < width && d > zbuf[xr as usize] {
                zbuf[xr as usize] = d;
            }
        }
        for (x, &d) in zbuf.iter().enumerate() {
            let d = if d.is_finite() { d } else { 8.0 + 16.0 * x as f32 / width as f32 };
            right.set(x, y, 0, texture(x as f32 + d + 64.0, y));
        }
    }
    (left, right)
}

/// The stereo benchmark's matcher settings: BM block 15, SGBM 5-path block 5 with
/// P1 = 8·3·25, P2 = 32·3·25; 64 disparities; OpenCV's defaults otherwise; one thread.
pub fn bm_params() -> StereoBmParams {
    StereoBmParams { num_disparities: 64, block_size: 15, threads: 1, ..StereoBmParams::default() }
}

/// See [`bm_params`].
pub fn sgbm_params() -> StereoSgbmParams {
    StereoSgbmParams {
        num_disparities: 64,
        block_size: 5,
        p1: 8 * 3 * 25,
        p2: 32 * 3 * 25,
        mode: SgbmMode::Sgbm,
        ..StereoSgbmParams::default()
    }
}

/// A matcher on a fixed pair.
pub struct StereoWork {
    /// Left image.
    pub left: Image<u8>,
    /// Right image.
    pub right: Image<u8>,
    bm: StereoBm,
    sgbm: StereoSgbm,
}

impl StereoWork {
    /// The synthetic pair of `width`×`height` (seed 42).
    pub fn new(width: usize, height: usize) -> Self {
        let (left, right) = synthetic_pair(width, height, 42);
        StereoWork { left, right, bm: StereoBm::new(bm_params()), sgbm: StereoSgbm::new(sgbm_params()) }
    }
    /// BM on the pair.
    pub fn bm(&self) -> Result<Disparity> {
        self.bm.compute(&self.left, &self.right).context("BM")
    }
    /// SGBM on the pair.
    pub fn sgbm(&self) -> Result<Disparity> {
        self.sgbm.compute(&self.left, &self.right).context("SGBM")
    }
}

// ---------------------------------------------------------------------------------------------
// chessboard calibration

/// The calibration set of the `calib` figures: 16 pairs (32 images) of the 9 × 7-corner board
/// (37.14 mm squares) at varied poses through MiRo-like toed-out eyes at 640 × 360 (the
/// `render_chessboards` example's eyes and seed 7, noise σ = 2), rendered once, with one
/// calibration of it (whose corners the calibration figure starts from).
pub struct CalibWork {
    /// Left images.
    pub left: Vec<Image<u8>>,
    /// Right images.
    pub right: Vec<Image<u8>>,
    /// The board.
    pub pattern: PatternSize,
    /// Square side (m).
    pub square: f64,
    /// The whole calibration (corners, both cameras, the pair).
    pub calibration: PairCalibration,
}

impl CalibWork {
    /// Renders and calibrates the set (not measured).
    pub fn new() -> Result<Self> {
        let dist = Distortion { k1: -0.05, k2: 0.01, p1: 0.0005, p2: -0.0003, k3: 0.0 };
        let eyes = MiroEyes::new(640, 360, 116.0, dist)?;
        let pattern = PatternSize::new(9, 7)?;
        let board = Board::new(pattern, 0.03714);
        let pairs = calibration_set(&eyes, &board, 16, 7, 2.0);
        if pairs.len() < 16 {
            return Err(anyhow!("only {} of 16 board poses fit both eyes", pairs.len()));
        }
        let left: Vec<Image<u8>> = pairs.iter().map(|p| p.left.clone()).collect();
        let right: Vec<Image<u8>> = pairs.iter().map(|p| p.right.clone()).collect();
        let calibration = calibrate_pair(
            &left,
            &right,
            pattern,
            board.square,
            &DetectParams::default(),
            &CalibrateOptions::default(),
            &StereoOptions::default(),
        )
        .context("calibrating the calib set")?;
        Ok(CalibWork { left, right, pattern, square: board.square, calibration })
    }

    /// One item of the detection figure: the corners of all 32 images (sub-pixel refined,
    /// canonical order); returns how many corners were found.
    pub fn detect(&self) -> Result<usize> {
        let mut n = 0;
        for (i, img) in self.left.iter().chain(&self.right).enumerate() {
            n += find_chessboard_corners(img, self.pattern, &DetectParams::default())
                .with_context(|| format!("calibration image {i}"))?
                .len();
        }
        Ok(n)
    }

    /// One item of the calibration figure: both cameras (Zhang + Levenberg–Marquardt) and the
    /// pair (intrinsics fixed) from the detected corners; returns the stereo RMS (px).
    pub fn calibrate(&self) -> Result<f64> {
        let object = self.pattern.object_points(self.square);
        let (w, h) = self.left[0].size();
        let pl: Vec<_> = self.calibration.corners.iter().map(|c| c[0].clone()).collect();
        let pr: Vec<_> = self.calibration.corners.iter().map(|c| c[1].clone()).collect();
        let opts = CalibrateOptions::default();
        let cl = calibrate_camera(&object, &pl, w, h, &opts).context("left camera")?;
        let cr = calibrate_camera(&object, &pr, w, h, &opts).context("right camera")?;
        let st = stereo_calibrate(&object, &pl, &pr, &cl.camera, &cr.camera, &StereoOptions::default())
            .context("stereo")?;
        Ok(st.rms)
    }
}

// ---------------------------------------------------------------------------------------------
// robots

/// A joint configuration inside the limits: mid-range + 0.1 rad, 0.3 rad for unlimited joints.
pub fn mid_config(r: &Robot) -> Vec<f64> {
    r.dof_limits()
        .iter()
        .map(
            |l| {
                if l.lower.is_finite() && l.upper.is_finite() { 0.5 * (l.lower + l.upper) + 0.1 } else { 0.3 }
            },
        )
        .collect()
}

/// The four robot assets by figure name.
pub fn robots() -> Result<Vec<(&'static str, Robot)>> {
    Ok(vec![
        ("miro", robots::assets::miro().map_err(|e| anyhow!("miro: {e}"))?),
        ("tal_brabo", robots::assets::tal_brabo().map_err(|e| anyhow!("tal_brabo: {e}"))?),
        ("robobo", robots::assets::robobo().map_err(|e| anyhow!("robobo: {e}"))?),
        ("quadrotor", robots::assets::quadrotor().map_err(|e| anyhow!("quadrotor: {e}"))?),
    ])
}

/// A full-pose IK solve of TAL BRABO's `link_5` from the zero configuration to the pose at
/// q = (0.3, −0.4, 0.8, 0.2, −0.5) (as robots' own bench).
pub struct IkSolve {
    robot: Robot,
    goal: IkTarget,
    opts: IkOptions,
}

impl IkSolve {
    /// Builds the target.
    pub fn new() -> Result<Self> {
        let robot = robots::assets::tal_brabo().map_err(|e| anyhow!("tal_brabo: {e}"))?;
        let goal = robot.link_pose(&[0.3, -0.4, 0.8, 0.2, -0.5], "link_5").map_err(|e| anyhow!("fk: {e}"))?;
        Ok(IkSolve { robot, goal: IkTarget::Pose(goal), opts: IkOptions::default() })
    }
    /// One solve; returns the first joint of the solution.
    pub fn solve(&self) -> Result<f64> {
        let mut q = self.robot.zero_config();
        self.robot
            .inverse_kinematics("link_5", &self.goal, &mut q, &self.opts)
            .map_err(|e| anyhow!("ik: {e}"))?;
        Ok(q[0])
    }
}

// ---------------------------------------------------------------------------------------------
// a whole DQN training run

/// The outcome of [`dqn_cartpole_run`].
#[derive(Debug, Clone, Copy)]
pub struct DqnRun {
    /// Wall time of training only (as SB3's `model.learn`), seconds.
    pub train_s: f64,
    /// Gradient steps done.
    pub updates: u64,
    /// Greedy evaluation over 20 episodes after training (not timed).
    pub eval_mean: f64,
    pub eval_std: f64,
}

/// DQN with the RL-Zoo CartPole-v1 settings for `steps` env steps (no progress bar, no periodic
/// evaluation), metrics written under `out`; then a 20-episode greedy evaluation.
pub fn dqn_cartpole_run(steps: u64, seed: u64, out: &std::path::Path) -> Result<DqnRun> {
    use rl_core::callbacks::{MetricsWriter, Recorder};
    use rl_core::train::evaluate;
    let (mut env, mut eval) = (CartPole::v1(), CartPole::v1());
    let cfg = DqnConfig::default();
    let plan = Plan {
        budget: Budget::steps(steps),
        explore: Explore::per_step(cfg.epsilon_schedule(steps)),
        reset_seed: Some(seed),
    };
    let mut agent = Dqn::new(4, 2, cfg, seed).map_err(|e| anyhow!("dqn: {e}"))?;
    let metrics = MetricsWriter::open(out).map_err(|e| anyhow!("dqn metrics: {e}"))?;
    let mut rec = Recorder::<CartPole>::new(metrics, None, 0);
    let t = std::time::Instant::now();
    let r = train(&mut agent, &mut env, &plan, &mut [&mut rec]).map_err(|e| anyhow!("dqn training: {e}"))?;
    let train_s = t.elapsed().as_secs_f64();
    let (eval_mean, eval_std) = evaluate(&mut agent, &mut eval, 20, seed.wrapping_add(1))
        .map_err(|e| anyhow!("dqn eval: {e}"))?
        .mean_std();
    Ok(DqnRun { train_s, updates: r.updates, eval_mean, eval_std })
}

/// Steps of a robobo task with a fixed action pattern (forward, forward, forward, left): the
/// avoidance task ([`RoboboIrSteps`]: 5 IR cones, a swept motion) or foraging
/// ([`RoboboCameraSteps`]: an 80 × 60 colour frame, blur, HSV, blobs, per step).
pub struct RoboboSteps<E> {
    env: E,
    k: usize,
}

/// The avoidance task's steps.
pub type RoboboIrSteps = RoboboSteps<sim_worlds::robobo::AvoidEnv>;
/// The foraging task's steps.
pub type RoboboCameraSteps = RoboboSteps<sim_worlds::robobo::ForageEnv>;

impl RoboboIrSteps {
    pub fn new() -> Result<Self> {
        let env = sim_worlds::robobo::AvoidEnv::new(Default::default(), 1)
            .map_err(|e| anyhow!("robobo avoid env: {e}"))?;
        RoboboSteps::start(env)
    }
}

impl RoboboCameraSteps {
    pub fn new() -> Result<Self> {
        let env = sim_worlds::robobo::ForageEnv::new(Default::default(), 1)
            .map_err(|e| anyhow!("robobo forage env: {e}"))?;
        RoboboSteps::start(env)
    }
}

impl<E: rl_core::Env<Action = usize>> RoboboSteps<E> {
    fn start(mut env: E) -> Result<Self> {
        env.reset(Some(1)).map_err(|e| anyhow!("robobo reset: {e}"))?;
        Ok(RoboboSteps { env, k: 0 })
    }
    /// One env step; returns the reward.
    pub fn step(&mut self) -> Result<f64> {
        self.k += 1;
        let a = if self.k.is_multiple_of(4) { sim_worlds::robobo::LEFT } else { sim_worlds::robobo::FORWARD };
        let s = self.env.step(a).map_err(|e| anyhow!("robobo step: {e}"))?;
        if s.done() {
            self.env.reset(None).map_err(|e| anyhow!("robobo reset: {e}"))?;
        }
        Ok(s.reward)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robobo_step_workloads_run_their_action_pattern_reproducibly() {
        let ir = |n| -> Vec<f64> {
            let mut w = RoboboIrSteps::new().unwrap();
            (0..n).map(|_| w.step().unwrap()).collect()
        };
        let cam = |n| -> Vec<f64> {
            let mut w = RoboboCameraSteps::new().unwrap();
            (0..n).map(|_| w.step().unwrap()).collect()
        };
        let (a, b) = (ir(40), ir(40));
        assert_eq!(a, b, "the same workload twice gives the same rewards");
        // every fourth step turns: Table 1 pays a turn −1 + ΣIR (at most +4 with five saturated
        // sensors), a forward move +8 + ΣIR, a crash −15, so the pattern shows in the rewards
        for (i, &r) in a.iter().enumerate() {
            if i % 4 == 3 {
                assert!(r <= 4.0, "step {i} turns: {r}");
            } else {
                assert!(r >= 8.0 || r == -15.0, "step {i} drives forward: {r}");
            }
        }
        let (c, d) = (cam(12), cam(12));
        assert_eq!(c, d);
        assert!(c.iter().all(|r| r.is_finite()));
    }
}
