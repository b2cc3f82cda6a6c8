//! `Sequential`: a chain of layers over one flat parameter vector, built from a serde spec.

use crate::layers::{Fused, Layer, ParamAlloc, ParamInfo};
use crate::{LayerSpec, NetError, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Training (dropout active) or evaluation (dropout is the identity).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Training mode.
    Train,
    /// Evaluation mode.
    Eval,
}

/// A named tensor, as used by [`NetState`] and [`Sequential::named_params`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NamedTensor {
    /// PyTorch parameter name.
    pub name: String,
    /// The tensor.
    pub tensor: Tensor,
}

/// A serialisable snapshot of a network: its spec and every parameter (for checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetState {
    /// The layers.
    pub layers: Vec<LayerSpec>,
    /// Every parameter, in `named_parameters()` order.
    pub params: Vec<NamedTensor>,
}

/// A feed-forward chain of layers (PyTorch `nn.Sequential`).
///
/// All parameters live in one flat `f32` vector (in `named_parameters()` order, each tensor row-major
/// with its PyTorch shape), and their gradients in another of the same layout; see
/// [`Sequential::param_infos`]. Activations and layer scratch buffers are kept between `forward` and
/// `backward` and reused, so a training step does not allocate once the batch shape is known.
#[derive(Clone, Debug)]
pub struct Sequential {
    specs: Vec<LayerSpec>,
    layers: Vec<Layer>,
    infos: Vec<ParamInfo>,
    params: Vec<f32>,
    grads: Vec<f32>,
    /// `acts[0]` = input, `acts[i + 1]` = output of layer `i` (empty where [`Plan`] skips it).
    acts: Vec<Tensor>,
    /// Gradients with respect to `acts`.
    gacts: Vec<Tensor>,
    shapes: Vec<Vec<usize>>,
    /// Each layer's range of the flat parameter vector.
    ranges: Vec<std::ops::Range<usize>>,
    /// Which activations each layer reads and writes (fused ReLUs, skipped flattens).
    plan: Plan,
    ready: bool,
}

/// Which activation tensors each layer reads and writes. Layer `i` reads `acts[inp[i]]` and
/// writes `acts[out[i]]` (its gradients likewise), normally `i` and `i + 1`; `run[i]` is false
/// for a layer whose pass another takes:
///
/// - a ReLU after a layer that [`Layer::fuses_relu`] (`fused[i]`): layer `i` writes the ReLU's
///   output `acts[i + 2]` in its own output pass and masks the ReLU's output gradient on its way
///   into its products; `acts[i + 1]` and `gacts[i + 1]` stay empty;
/// - a Flatten (not the first layer) before a Linear, which reads only its input's values (the
///   same in the flat layout): the Linear reads the Flatten's input and writes its input
///   gradient there, so neither pass copies the values.
///
/// `back[i]` is false for the layers whose backward pass another takes: those above, and a
/// MaxPool2d after a fused ReLU (`pooled[i]` for the layer `i` before the ReLU): layer `i`'s
/// backward pass reads the pool's output gradient and argmax and builds its own output gradient
/// plane by plane (`gacts[i + 2]` is not written).
#[derive(Clone, Debug)]
struct Plan {
    inp: Vec<usize>,
    out: Vec<usize>,
    run: Vec<bool>,
    back: Vec<bool>,
    fused: Vec<bool>,
    pooled: Vec<bool>,
}

impl Plan {
    /// Every layer reads `acts[i]` and writes `acts[i + 1]`.
    fn apart(n: usize) -> Self {
        Self {
            inp: (0..n).collect(),
            out: (1..=n).collect(),
            run: vec![true; n],
            back: vec![true; n],
            fused: vec![false; n],
            pooled: vec![false; n],
        }
    }

    fn new(layers: &[Layer]) -> Self {
        let n = layers.len();
        let mut p = Self::apart(n);
        let mut cur = 0; // the activation holding the current values
        for i in 0..n {
            if !p.run[i] {
                continue;
            }
            let next = layers.get(i + 1);
            p.inp[i] = cur;
            if layers[i].fuses_relu() && matches!(next, Some(Layer::Relu)) {
                p.fused[i] = true;
                p.run[i + 1] = false;
                p.out[i] = i + 2;
            } else if i > 0 && matches!(layers[i], Layer::Flatten) && matches!(next, Some(Layer::Linear(_))) {
                p.run[i] = false;
                continue;
            }
            cur = p.out[i];
        }
        for i in 0..n {
            p.back[i] = p.run[i];
            if p.fused[i] && matches!(layers.get(i + 2), Some(Layer::MaxPool2d(_))) {
                p.pooled[i] = true;
            }
        }
        for i in 0..n {
            if p.pooled[i] {
                p.back[i + 2] = false;
            }
        }
        p
    }
}

impl Sequential {
    /// Builds the network and initialises it like PyTorch's defaults: every weight and bias of a
    /// layer with fan-in `n` is drawn from `U(−1/√n, 1/√n)` (Linear, Conv2d, dueling heads;
    /// LSTM: `n` = hidden size), from a ChaCha8 stream seeded by `seed`. Dropout layers draw their
    /// masks from further streams of the same seed.
    pub fn new(specs: &[LayerSpec], seed: u64) -> Result<Self, NetError> {
        let mut alloc = ParamAlloc::default();
        let mut layers = Vec::with_capacity(specs.len());
        let mut ranges = Vec::with_capacity(specs.len());
        for (i, s) in specs.iter().enumerate() {
            let start = alloc.total;
            layers.push(Layer::build(i, s, &mut alloc, seed)?);
            ranges.push(start..alloc.total);
        }
        // Parameters and gradients, f32 each, before anything is allocated.
        crate::mem::check_fits(format!("a network of {} parameters", alloc.total), alloc.total as u128 * 8)?;
        let mut params = vec![0.0f32; alloc.total];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for (info, &b) in alloc.infos.iter().zip(&alloc.bounds) {
            for v in &mut params[info.offset..info.offset + info.len] {
                *v = rng.random_range(-b..=b);
            }
        }
        let n = layers.len();
        let plan = Plan::new(&layers);
        Ok(Self {
            specs: specs.to_vec(),
            layers,
            infos: alloc.infos,
            grads: vec![0.0; params.len()],
            params,
            acts: vec![Tensor::default(); n + 1],
            gacts: vec![Tensor::default(); n + 1],
            shapes: vec![Vec::new(); n + 1],
            ranges,
            plan,
            ready: false,
        })
    }

    /// Rebuilds a network from a snapshot (`seed` only seeds dropout masks).
    pub fn from_state(state: &NetState, seed: u64) -> Result<Self, NetError> {
        let mut net = Self::new(&state.layers, seed)?;
        net.set_named_params(&state.params)?;
        Ok(net)
    }

    /// A snapshot of spec and parameters.
    pub fn state(&self) -> NetState {
        NetState { layers: self.specs.clone(), params: self.named_params() }
    }

    /// The layer specs.
    pub fn specs(&self) -> &[LayerSpec] {
        &self.specs
    }

    /// Number of layers.
    pub fn len(&self) -> usize {
        self.layers.len()
    }

    /// Whether the network has no layers (the identity).
    pub fn is_empty(&self) -> bool {
        self.layers.is_empty()
    }

    /// Total number of scalar parameters.
    pub fn param_count(&self) -> usize {
        self.params.len()
    }

    /// Name, shape and offset of every parameter tensor, in `named_parameters()` order.
    pub fn param_infos(&self) -> &[ParamInfo] {
        &self.infos
    }

    /// All parameters, flat (layout: [`Sequential::param_infos`]).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, flat and mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// All accumulated gradients, flat (same layout as the parameters).
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// All accumulated gradients, flat and mutable.
    pub fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    /// Parameters and gradients at once (for optimisers).
    pub fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        (&mut self.params, &mut self.grads)
    }

    /// Sets every gradient to zero.
    pub fn zero_grad(&mut self) {
        self.grads.fill(0.0);
    }

    /// One parameter tensor by name (a copy).
    pub fn param(&self, name: &str) -> Option<Tensor> {
        let i = self.infos.iter().find(|i| i.name == name)?;
        Some(Tensor { shape: i.shape.clone(), data: self.params[i.offset..i.offset + i.len].to_vec() })
    }

    /// One gradient tensor by name (a copy).
    pub fn grad(&self, name: &str) -> Option<Tensor> {
        let i = self.infos.iter().find(|i| i.name == name)?;
        Some(Tensor { shape: i.shape.clone(), data: self.grads[i.offset..i.offset + i.len].to_vec() })
    }

    /// Every parameter as a named tensor, in `named_parameters()` order.
    pub fn named_params(&self) -> Vec<NamedTensor> {
        self.named_from(&self.params)
    }

    /// Every gradient as a named tensor, in `named_parameters()` order.
    pub fn named_grads(&self) -> Vec<NamedTensor> {
        self.named_from(&self.grads)
    }

    fn named_from(&self, flat: &[f32]) -> Vec<NamedTensor> {
        self.infos
            .iter()
            .map(|i| NamedTensor {
                name: i.name.clone(),
                tensor: Tensor { shape: i.shape.clone(), data: flat[i.offset..i.offset + i.len].to_vec() },
            })
            .collect()
    }

    /// Sets one parameter; the shape must match exactly.
    pub fn set_param(&mut self, name: &str, value: &Tensor) -> Result<(), NetError> {
        value.validate()?;
        let Some(i) = self.infos.iter().find(|i| i.name == name) else {
            return Err(NetError::UnexpectedParam { name: name.to_string(), found: value.shape.clone() });
        };
        if i.shape != value.shape {
            return Err(NetError::ParamShape {
                name: name.to_string(),
                expected: i.shape.clone(),
                found: value.shape.clone(),
            });
        }
        self.params[i.offset..i.offset + i.len].copy_from_slice(&value.data);
        Ok(())
    }

    /// Sets every parameter from named tensors: the names must be exactly the network's (no missing,
    /// no extra) and every shape must match. Nothing is changed on error.
    pub fn set_named_params(&mut self, tensors: &[NamedTensor]) -> Result<(), NetError> {
        self.check_named(tensors.iter().map(|t| (t.name.as_str(), t.tensor.shape.as_slice())))?;
        for t in tensors {
            t.tensor.validate()?;
        }
        for t in tensors {
            self.set_param(&t.name, &t.tensor)?;
        }
        Ok(())
    }

    /// Checks that `(name, shape)` pairs are exactly this network's parameters; the first problem in
    /// `named_parameters()` order is reported (shape mismatch or missing), then unexpected names.
    pub(crate) fn check_named<'a>(
        &self,
        items: impl Iterator<Item = (&'a str, &'a [usize])>,
    ) -> Result<(), NetError> {
        let items: Vec<(&str, &[usize])> = items.collect();
        for info in &self.infos {
            match items.iter().find(|(n, _)| *n == info.name) {
                None => {
                    return Err(NetError::MissingParam {
                        name: info.name.clone(),
                        expected: info.shape.clone(),
                    });
                }
                Some((_, shape)) if *shape != info.shape.as_slice() => {
                    return Err(NetError::ParamShape {
                        name: info.name.clone(),
                        expected: info.shape.clone(),
                        found: shape.to_vec(),
                    });
                }
                Some(_) => {}
            }
        }
        let mut extra: Vec<&(&str, &[usize])> =
            items.iter().filter(|(n, _)| !self.infos.iter().any(|i| i.name == *n)).collect();
        extra.sort();
        if let Some((name, shape)) = extra.first() {
            return Err(NetError::UnexpectedParam { name: name.to_string(), found: shape.to_vec() });
        }
        Ok(())
    }

    fn same_layout(&self, other: &Sequential) -> Result<(), NetError> {
        if self.infos.len() != other.infos.len()
            || self.infos.iter().zip(&other.infos).any(|(a, b)| a.name != b.name || a.shape != b.shape)
        {
            return Err(NetError::LayoutMismatch(format!(
                "networks differ: {} vs {} parameter tensors ({} vs {} values)",
                self.infos.len(),
                other.infos.len(),
                self.params.len(),
                other.params.len()
            )));
        }
        Ok(())
    }

    /// Hard target update: copies every parameter of `other` (same architecture) into `self`.
    pub fn copy_from(&mut self, other: &Sequential) -> Result<(), NetError> {
        self.same_layout(other)?;
        self.params.copy_from_slice(&other.params);
        Ok(())
    }

    /// Polyak (soft) target update: `θ ← τ·θ_other + (1 − τ)·θ`, `τ` in `[0, 1]`.
    pub fn soft_update(&mut self, other: &Sequential, tau: f32) -> Result<(), NetError> {
        self.same_layout(other)?;
        if !(0.0..=1.0).contains(&tau) {
            return Err(NetError::InvalidArgument(format!(
                "soft_update: tau = {tau}, expected 0 <= tau <= 1"
            )));
        }
        for (t, &s) in self.params.iter_mut().zip(&other.params) {
            *t = tau * s + (1.0 - tau) * *t;
        }
        Ok(())
    }

    /// Restarts the dropout mask streams from `seed`.
    pub fn reseed_dropout(&mut self, seed: u64) {
        for (i, l) in self.layers.iter_mut().enumerate() {
            if let Layer::Dropout(d) = l {
                d.reseed(seed, i);
            }
        }
    }

    /// Output shape for an input shape (errors name the first layer that rejects it).
    pub fn output_shape(&self, input: &[usize]) -> Result<Vec<usize>, NetError> {
        let mut s = input.to_vec();
        for (i, l) in self.layers.iter().enumerate() {
            s = l.out_shape(i, &s)?;
        }
        Ok(s)
    }

    /// Forward pass; returns a copy of the output. See [`Sequential::forward_ref`].
    pub fn forward(&mut self, x: &Tensor, mode: crate::Mode) -> Result<Tensor, NetError> {
        self.forward_ref(x, mode).cloned()
    }

    /// Forward pass, returning a reference to the network's output buffer (no allocation once the
    /// batch shape has been seen). Activations are kept for a following [`Sequential::backward`].
    pub fn forward_ref(&mut self, x: &Tensor, mode: Mode) -> Result<&Tensor, NetError> {
        x.validate()?;
        self.ready = false;
        if self.shapes[0] != x.shape {
            self.shapes[0] = x.shape.clone();
            for i in 0..self.layers.len() {
                let s = self.layers[i].out_shape(i, &self.shapes[i])?;
                self.shapes[i + 1] = s;
            }
        }
        // The input is copied into `acts[0]` only when the backward pass reads it: the first
        // layer's backward pass needs it, or there is no layer (the input is the output).
        if self.layers.is_empty() {
            self.acts[0].assign(x);
            self.ready = true;
            return Ok(&self.acts[0]);
        }
        for i in 0..self.layers.len() {
            if !self.plan.run[i] {
                if !(i > 0 && self.plan.fused[i - 1]) {
                    self.acts[i + 1].set_shape(&[0]); // a skipped Flatten: its values are its input
                }
                continue;
            }
            let (inp, out) = (self.plan.inp[i], self.plan.out[i]);
            let (lo, hi) = self.acts.split_at_mut(out);
            let y = &mut hi[0];
            y.set_shape(&self.shapes[out]);
            let xi = if inp == 0 { x } else { &lo[inp] };
            if self.plan.fused[i] {
                self.layers[i].forward_relu(&self.params, xi, y, mode);
                self.acts[i + 1].set_shape(&[0]); // the layer's own output is not kept
            } else {
                self.layers[i].forward(&self.params, xi, y, mode);
            }
        }
        if self.layers[0].reads_input_in_backward() {
            self.acts[0].assign(x);
        } else {
            self.acts[0].set_shape(&[0]); // not read: its layer keeps what its backward pass needs
        }
        self.ready = true;
        Ok(&self.acts[self.layers.len()])
    }

    /// Backward pass after a forward: accumulates every parameter gradient (call
    /// [`Sequential::zero_grad`] first to start afresh) and returns the gradient with respect to the
    /// input. `grad_out` must have the output's shape.
    pub fn backward(&mut self, grad_out: &Tensor) -> Result<Tensor, NetError> {
        self.backward_impl(grad_out, true, false)?;
        Ok(self.gacts[0].clone())
    }

    /// As [`Sequential::backward`] but skips the input gradient (saves the first layer's input-gradient
    /// work; what a training step needs).
    pub fn backward_params(&mut self, grad_out: &Tensor) -> Result<(), NetError> {
        self.backward_impl(grad_out, false, false)
    }

    /// [`Sequential::zero_grad`] followed by [`Sequential::backward_params`], without the separate
    /// pass over the gradients: the first contribution to each gradient is stored rather than added
    /// to zero (the same values).
    pub fn backward_params_replace(&mut self, grad_out: &Tensor) -> Result<(), NetError> {
        self.backward_impl(grad_out, false, true)
    }

    /// As [`Sequential::backward`], returning a reference to the internal input-gradient buffer.
    pub fn backward_ref(&mut self, grad_out: &Tensor) -> Result<&Tensor, NetError> {
        self.backward_impl(grad_out, true, false)?;
        Ok(&self.gacts[0])
    }

    fn backward_impl(&mut self, grad_out: &Tensor, input_grad: bool, replace: bool) -> Result<(), NetError> {
        if !self.ready {
            return Err(NetError::NoForward);
        }
        grad_out.validate()?;
        let n = self.layers.len();
        if grad_out.shape != self.acts[n].shape {
            return Err(NetError::ShapeMismatch {
                what: "backward: grad_out".into(),
                got: grad_out.shape.clone(),
                expected: self.acts[n].shape.clone(),
            });
        }
        self.gacts[n].assign(grad_out);
        for i in (0..n).rev() {
            if !self.plan.back[i] {
                continue; // taken into another layer's backward pass
            }
            let (inp, out) = (self.plan.inp[i], self.plan.out[i]);
            // a layer with a fused ReLU (and max-pool) reads the last fused layer's output
            // gradient, the ReLU's output (and the pool's argmax)
            let (ls, rest) = self.layers.split_at_mut(i + 1);
            let (fused, gy_at) = if self.plan.pooled[i] {
                (Fused::ReluPool(&self.acts[out], rest[1].pool_argmax()), self.plan.out[i + 2])
            } else if self.plan.fused[i] {
                (Fused::Relu(&self.acts[out]), out)
            } else {
                (Fused::None, out)
            };
            let (lo, hi) = self.gacts.split_at_mut(inp + 1);
            let gy = &hi[gy_at - inp - 1];
            let gx = if i > 0 || input_grad {
                lo[inp].set_shape(&self.shapes[inp]);
                Some(&mut lo[inp])
            } else {
                None
            };
            let layer = &mut ls[i];
            let replace = replace && !self.ranges[i].is_empty();
            if replace && !layer.stores_grads() {
                self.grads[self.ranges[i].clone()].fill(0.0);
            }
            let store = replace && layer.stores_grads();
            let (x, y) = (&self.acts[inp], &self.acts[out]);
            layer.backward(&self.params, &mut self.grads, x, y, gy, gx, store, fused);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mode;

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The CNNs of the benchmarks (batch and FC widths cut down) and a space-to-depth layer with
    /// its input gradient asked for: the plan (every Conv2d + ReLU pair fused, each Flatten
    /// before a Linear skipped) gives the bits of every layer run apart — outputs in training and
    /// evaluation mode, every parameter gradient over two steps into used buffers, and the input
    /// gradient. Inputs with exact zeros and negative values, so the ReLUs cut and the masks
    /// matter; a max-pool after a fused ReLU taken into the backward pass, with windows apart and
    /// overlapping (an input the argmax of two outputs).
    #[test]
    fn planned_passes_match_the_layers_apart() {
        let simnav = vec![
            LayerSpec::conv2d(4, 16, [8, 8], [4, 4], [0, 0]),
            LayerSpec::Relu,
            LayerSpec::conv2d(16, 32, [4, 4], [2, 2], [0, 0]),
            LayerSpec::Relu,
            LayerSpec::Flatten,
            LayerSpec::linear(32 * 9 * 9, 64),
            LayerSpec::Relu,
            LayerSpec::Dropout { p: 0.2 },
            LayerSpec::Dueling { inputs: 64, actions: 5 },
        ];
        let uav = vec![
            LayerSpec::conv2d(1, 32, [8, 8], [4, 4], [2, 2]),
            LayerSpec::Relu,
            LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
            LayerSpec::conv2d(32, 64, [4, 4], [2, 2], [1, 1]),
            LayerSpec::Relu,
            LayerSpec::conv2d(64, 64, [3, 3], [1, 1], [1, 1]),
            LayerSpec::Relu,
            LayerSpec::Flatten,
            LayerSpec::linear(64 * 5 * 5, 16),
            LayerSpec::Relu,
        ];
        let last = vec![LayerSpec::conv2d(4, 8, [8, 8], [4, 4], [2, 2]), LayerSpec::Relu];
        // overlapping pool windows (an input can be the argmax of two outputs), odd sizes
        let overlap = vec![
            LayerSpec::conv2d(2, 6, [3, 3], [1, 1], [1, 1]),
            LayerSpec::Relu,
            LayerSpec::MaxPool2d { kernel: [3, 3], stride: [2, 2] },
            LayerSpec::conv2d(6, 4, [3, 3], [1, 1], [0, 0]),
            LayerSpec::Relu,
        ];
        for (specs, shape) in [
            (simnav, vec![3, 4, 84, 84]),
            (uav, vec![5, 1, 81, 80]),
            (last, vec![2, 4, 36, 40]),
            (overlap, vec![3, 2, 15, 13]),
        ] {
            let fused = Sequential::new(&specs, 9).expect("spec");
            assert!(fused.plan.fused.iter().any(|&f| f));
            let pools = specs.iter().filter(|s| matches!(s, LayerSpec::MaxPool2d { .. })).count();
            assert_eq!(fused.plan.pooled.iter().filter(|&&p| p).count(), pools);
            assert_eq!(
                fused.plan.run.iter().filter(|&&r| !r).count(),
                specs.iter().filter(|s| matches!(s, LayerSpec::Flatten)).count()
                    + fused.plan.fused.iter().filter(|&&f| f).count()
            );
            let mut apart = fused.clone();
            apart.plan = Plan::apart(specs.len());
            let mut fused = fused;
            let n: usize = shape.iter().product();
            let mut seed = 17u64;
            let x = Tensor::new(
                shape.clone(),
                (0..n).map(|i| if i % 13 == 0 { 0.0 } else { crate::gemm::lcg(&mut seed) }).collect(),
            )
            .expect("input");
            for step in 0..2 {
                let mut outs = Vec::new();
                for net in [&mut fused, &mut apart] {
                    let e = net.forward(&x, Mode::Eval).expect("eval");
                    let y = net.forward(&x, Mode::Train).expect("train");
                    let mut s = 5u64 + step;
                    let gy = Tensor::new(
                        y.shape.clone(),
                        (0..y.data.len()).map(|_| crate::gemm::lcg(&mut s)).collect(),
                    )
                    .expect("grad");
                    let gx = if step == 0 {
                        net.backward_params_replace(&gy).expect("backward");
                        Tensor::default()
                    } else {
                        net.backward(&gy).expect("backward")
                    };
                    outs.push([bits(&e.data), bits(&y.data), bits(net.grads()), bits(&gx.data)]);
                }
                if matches!(specs.last(), Some(LayerSpec::Relu)) {
                    assert!(outs[0][1].contains(&0), "some outputs cut by the last ReLU");
                }
                assert_eq!(outs[0], outs[1], "{shape:?} step {step}");
            }
        }
    }
}
