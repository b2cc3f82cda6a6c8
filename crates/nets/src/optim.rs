//! Optimisers with PyTorch semantics over a network's flat parameter vector, and gradient clipping.
//!
//! Each optimiser is a plain serde-serialisable struct holding its config and state (moment
//! vectors, step count), so it can be checkpointed next to the network. State vectors are created
//! on the first step with the length of the parameter vector; a later step with a different length
//! is refused.

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use crate::{NetError, Sequential};
use serde::{Deserialize, Serialize};

/// A first-order optimiser.
pub trait Optimizer {
    /// One update of `net`'s parameters from its accumulated gradients (gradients are not cleared).
    fn step(&mut self, net: &mut Sequential) -> Result<(), NetError> {
        let (p, g) = net.params_and_grads_mut();
        self.step_slices(p, g)
    }

    /// One update of a flat parameter vector from its gradient.
    fn step_slices(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NetError>;

    /// Current learning rate.
    fn lr(&self) -> f32;

    /// Changes the learning rate (schedules).
    fn set_lr(&mut self, lr: f32);
}

fn check_len(what: &str, params: &[f32], grads: &[f32], state: &mut Vec<f32>) -> Result<(), NetError> {
    if params.len() != grads.len() {
        return Err(NetError::LayoutMismatch(format!(
            "{what}: {} parameters but {} gradients",
            params.len(),
            grads.len()
        )));
    }
    if state.is_empty() {
        state.resize(params.len(), 0.0);
    } else if state.len() != params.len() {
        return Err(NetError::LayoutMismatch(format!(
            "{what}: optimiser state holds {} values, network has {} parameters",
            state.len(),
            params.len()
        )));
    }
    Ok(())
}

/// `torch.optim.SGD` arguments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SgdConfig {
    /// Learning rate.
    pub lr: f32,
    /// Momentum factor (0 = plain SGD).
    pub momentum: f32,
    /// Dampening of the momentum.
    pub dampening: f32,
    /// L2 penalty: adds `weight_decay · w` to the gradient.
    pub weight_decay: f32,
    /// Nesterov momentum.
    pub nesterov: bool,
}

impl Default for SgdConfig {
    fn default() -> Self {
        Self { lr: 0.01, momentum: 0.0, dampening: 0.0, weight_decay: 0.0, nesterov: false }
    }
}

/// SGD with momentum and weight decay (PyTorch semantics: the momentum buffer starts as the first
/// gradient).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sgd {
    /// Hyper-parameters.
    pub config: SgdConfig,
    /// Momentum buffer (empty until the first step with momentum).
    pub momentum_buf: Vec<f32>,
    /// Steps taken.
    pub steps: u64,
}

impl Sgd {
    /// A fresh optimiser.
    pub fn new(config: SgdConfig) -> Self {
        Self { config, momentum_buf: Vec::new(), steps: 0 }
    }
}

impl Optimizer for Sgd {
    fn step_slices(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NetError> {
        let c = &self.config;
        if c.momentum != 0.0 {
            check_len("sgd", params, grads, &mut self.momentum_buf)?;
        } else if params.len() != grads.len() {
            return Err(NetError::LayoutMismatch(format!(
                "sgd: {} parameters but {} gradients",
                params.len(),
                grads.len()
            )));
        }
        let first = self.steps == 0;
        let (lr, mu, wd, damp) = (c.lr, c.momentum, c.weight_decay, c.dampening);
        if mu == 0.0 {
            for (p, &g) in params.iter_mut().zip(grads) {
                let d = g + wd * *p;
                *p -= lr * d;
            }
        } else {
            for ((p, &g), b) in params.iter_mut().zip(grads).zip(self.momentum_buf.iter_mut()) {
                let d = g + wd * *p;
                *b = if first { d } else { mu * *b + (1.0 - damp) * d };
                let upd = if c.nesterov { d + mu * *b } else { *b };
                *p -= lr * upd;
            }
        }
        self.steps += 1;
        Ok(())
    }

    fn lr(&self) -> f32 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f32) {
        self.config.lr = lr;
    }
}

/// `torch.optim.RMSprop` arguments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RmsPropConfig {
    /// Learning rate.
    pub lr: f32,
    /// Smoothing constant of the squared-gradient average.
    pub alpha: f32,
    /// Added to the root (outside the square root, as PyTorch).
    pub eps: f32,
    /// L2 penalty added to the gradient.
    pub weight_decay: f32,
    /// Momentum factor.
    pub momentum: f32,
    /// Centered RMSprop (normalise by the variance estimate).
    pub centered: bool,
}

impl Default for RmsPropConfig {
    fn default() -> Self {
        Self { lr: 0.01, alpha: 0.99, eps: 1e-8, weight_decay: 0.0, momentum: 0.0, centered: false }
    }
}

/// RMSprop with PyTorch semantics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RmsProp {
    /// Hyper-parameters.
    pub config: RmsPropConfig,
    /// Running average of squared gradients.
    pub square_avg: Vec<f32>,
    /// Running average of gradients (centered only).
    pub grad_avg: Vec<f32>,
    /// Momentum buffer (momentum > 0 only).
    pub momentum_buf: Vec<f32>,
    /// Steps taken.
    pub steps: u64,
}

impl RmsProp {
    /// A fresh optimiser.
    pub fn new(config: RmsPropConfig) -> Self {
        Self { config, square_avg: Vec::new(), grad_avg: Vec::new(), momentum_buf: Vec::new(), steps: 0 }
    }
}

impl Optimizer for RmsProp {
    fn step_slices(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NetError> {
        check_len("rmsprop", params, grads, &mut self.square_avg)?;
        let c = self.config.clone();
        if c.centered {
            check_len("rmsprop", params, grads, &mut self.grad_avg)?;
        }
        if c.momentum > 0.0 {
            check_len("rmsprop", params, grads, &mut self.momentum_buf)?;
        }
        let (lr, a, eps, wd) = (c.lr, c.alpha, c.eps, c.weight_decay);
        for i in 0..params.len() {
            let g = grads[i] + wd * params[i];
            let v = a * self.square_avg[i] + (1.0 - a) * g * g;
            self.square_avg[i] = v;
            let avg = if c.centered {
                let ga = a * self.grad_avg[i] + (1.0 - a) * g;
                self.grad_avg[i] = ga;
                (v - ga * ga).sqrt() + eps
            } else {
                v.sqrt() + eps
            };
            if c.momentum > 0.0 {
                let b = c.momentum * self.momentum_buf[i] + g / avg;
                self.momentum_buf[i] = b;
                params[i] -= lr * b;
            } else {
                params[i] -= lr * g / avg;
            }
        }
        self.steps += 1;
        Ok(())
    }

    fn lr(&self) -> f32 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f32) {
        self.config.lr = lr;
    }
}

/// `torch.optim.Adam` arguments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// (β1, β2).
    pub betas: [f32; 2],
    /// Added to the bias-corrected root.
    pub eps: f32,
    /// L2 penalty added to the gradient (Adam, not AdamW).
    pub weight_decay: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 1e-3, betas: [0.9, 0.999], eps: 1e-8, weight_decay: 0.0 }
    }
}

/// Adam with bias correction (PyTorch semantics, `amsgrad = False`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Hyper-parameters.
    pub config: AdamConfig,
    /// First moment.
    pub exp_avg: Vec<f32>,
    /// Second moment.
    pub exp_avg_sq: Vec<f32>,
    /// Steps taken.
    pub steps: u64,
}

impl Adam {
    /// A fresh optimiser.
    pub fn new(config: AdamConfig) -> Self {
        Self { config, exp_avg: Vec::new(), exp_avg_sq: Vec::new(), steps: 0 }
    }
}

impl Optimizer for Adam {
    fn step_slices(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NetError> {
        check_len("adam", params, grads, &mut self.exp_avg)?;
        check_len("adam", params, grads, &mut self.exp_avg_sq)?;
        self.steps += 1;
        let c = &self.config;
        let [b1, b2] = c.betas;
        let t = self.steps as f64;
        let bc1 = 1.0 - (b1 as f64).powf(t);
        let bc2 = 1.0 - (b2 as f64).powf(t);
        let step_size = (c.lr as f64 / bc1) as f32;
        let inv_bc2_sqrt = (1.0 / bc2.sqrt()) as f32;
        let (eps, wd) = (c.eps, c.weight_decay);
        crate::elementwise::adam_update(
            params,
            grads,
            &mut self.exp_avg,
            &mut self.exp_avg_sq,
            b1,
            b2,
            step_size,
            inv_bc2_sqrt,
            eps,
            wd,
        );
        Ok(())
    }

    fn lr(&self) -> f32 {
        self.config.lr
    }

    fn set_lr(&mut self, lr: f32) {
        self.config.lr = lr;
    }
}

/// An optimiser chosen by configuration, e.g. `{"type": "adam", "lr": 0.001}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum OptimizerConfig {
    /// SGD.
    Sgd(SgdConfig),
    /// RMSprop.
    #[serde(rename = "rmsprop")]
    RmsProp(RmsPropConfig),
    /// Adam.
    Adam(AdamConfig),
}

/// Any of the optimisers, serialisable with its state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum AnyOptimizer {
    /// SGD.
    Sgd(Sgd),
    /// RMSprop.
    #[serde(rename = "rmsprop")]
    RmsProp(RmsProp),
    /// Adam.
    Adam(Adam),
}

/// `Err` naming `key` and the range when `v` is not finite or lies outside `[lo, hi]` (`lo` open
/// when `open_lo`).
fn in_range(key: &str, v: f32, lo: f32, hi: f32, open_lo: bool) -> Result<(), NetError> {
    let ok = v.is_finite() && v <= hi && if open_lo { v > lo } else { v >= lo };
    if ok {
        return Ok(());
    }
    let l = if open_lo { "(" } else { "[" };
    Err(NetError::OutOfRange {
        key: key.into(),
        value: v.to_string(),
        expected: format!("a finite value in {l}{lo}, {hi}]"),
    })
}

impl OptimizerConfig {
    /// Bounds of every hyper-parameter, checked in one place: `lr` in (0, 10], momentum, dampening,
    /// RMSprop's alpha and Adam's betas in [0, 1] (betas [0, 1)), eps in (0, 1], weight decay in
    /// [0, 1]; every value finite. Errors name the key (`optimizer.lr`) and the range.
    pub fn validate(&self) -> Result<(), NetError> {
        match self {
            OptimizerConfig::Sgd(c) => {
                in_range("optimizer.lr", c.lr, 0.0, 10.0, true)?;
                in_range("optimizer.momentum", c.momentum, 0.0, 1.0, false)?;
                in_range("optimizer.dampening", c.dampening, 0.0, 1.0, false)?;
                in_range("optimizer.weight_decay", c.weight_decay, 0.0, 1.0, false)
            }
            OptimizerConfig::RmsProp(c) => {
                in_range("optimizer.lr", c.lr, 0.0, 10.0, true)?;
                in_range("optimizer.alpha", c.alpha, 0.0, 1.0, false)?;
                in_range("optimizer.eps", c.eps, 0.0, 1.0, true)?;
                in_range("optimizer.momentum", c.momentum, 0.0, 1.0, false)?;
                in_range("optimizer.weight_decay", c.weight_decay, 0.0, 1.0, false)
            }
            OptimizerConfig::Adam(c) => {
                in_range("optimizer.lr", c.lr, 0.0, 10.0, true)?;
                for (k, b) in ["optimizer.betas[0]", "optimizer.betas[1]"].iter().zip(c.betas) {
                    in_range(k, b, 0.0, 1.0, false)?;
                    if b >= 1.0 {
                        return Err(NetError::OutOfRange {
                            key: (*k).into(),
                            value: b.to_string(),
                            expected: "a finite value in [0, 1)".into(),
                        });
                    }
                }
                in_range("optimizer.eps", c.eps, 0.0, 1.0, true)?;
                in_range("optimizer.weight_decay", c.weight_decay, 0.0, 1.0, false)
            }
        }
    }
}

impl AnyOptimizer {
    /// A fresh optimiser from its config.
    pub fn new(config: &OptimizerConfig) -> Self {
        match config {
            OptimizerConfig::Sgd(c) => AnyOptimizer::Sgd(Sgd::new(c.clone())),
            OptimizerConfig::RmsProp(c) => AnyOptimizer::RmsProp(RmsProp::new(c.clone())),
            OptimizerConfig::Adam(c) => AnyOptimizer::Adam(Adam::new(c.clone())),
        }
    }
}

impl Optimizer for AnyOptimizer {
    fn step_slices(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NetError> {
        match self {
            AnyOptimizer::Sgd(o) => o.step_slices(params, grads),
            AnyOptimizer::RmsProp(o) => o.step_slices(params, grads),
            AnyOptimizer::Adam(o) => o.step_slices(params, grads),
        }
    }

    fn lr(&self) -> f32 {
        match self {
            AnyOptimizer::Sgd(o) => o.lr(),
            AnyOptimizer::RmsProp(o) => o.lr(),
            AnyOptimizer::Adam(o) => o.lr(),
        }
    }

    fn set_lr(&mut self, lr: f32) {
        match self {
            AnyOptimizer::Sgd(o) => o.set_lr(lr),
            AnyOptimizer::RmsProp(o) => o.set_lr(lr),
            AnyOptimizer::Adam(o) => o.set_lr(lr),
        }
    }
}

/// Global-norm gradient clipping (`torch.nn.utils.clip_grad_norm_`): if the L2 norm of all
/// gradients exceeds `max_norm`, scales them by `max_norm / (norm + 1e-6)`. Returns the norm before
/// clipping.
pub fn clip_grad_norm(net: &mut Sequential, max_norm: f32) -> f32 {
    clip_grad_norm_slice(net.grads_mut(), max_norm)
}

/// [`clip_grad_norm`] on a flat gradient vector. The squares are summed in f64 (as torch does for
/// f32 gradients it sums in f32; f64 keeps the sum of 10⁵ squares exact to ~1e-13) in 32 vectorised
/// lanes in a fixed order, so the result is the same on every CPU.
pub fn clip_grad_norm_slice(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = crate::elementwise::sum_sq_f64(grads).sqrt() as f32;
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        crate::elementwise::scale_slice(grads, coef);
    }
    norm
}
