//! The layers: forward (training / evaluation) and backward over a flat parameter buffer.
//!
//! Each layer owns the offsets of its parameters inside the network's flat parameter vector and the
//! buffers it needs between `forward` and `backward`, reused across calls (no allocation once the
//! batch shape has been seen). Shapes are documented on [`crate::LayerSpec`].

#![allow(clippy::needless_range_loop)] // index loops over several parallel buffers read best here

use crate::conv_s2d::{self, S2dGeo};
use crate::gemm::choose::{strided_product, strided_product_nt};
use crate::gemm::{Strided, choose, gemm, gemm_column_blocks, gemm_faer_strided};
use crate::{LayerSpec, Mode, NetError, Tensor};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Name, shape and position of one parameter tensor in the flat parameter vector.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ParamInfo {
    /// PyTorch `named_parameters()` name, e.g. `0.weight`.
    pub name: String,
    /// PyTorch shape, e.g. `[out, in]` for a linear weight.
    pub shape: Vec<usize>,
    /// First index in the flat vector.
    pub offset: usize,
    /// Number of values.
    pub len: usize,
}

/// Collects parameter declarations while layers are built.
#[derive(Default)]
pub(crate) struct ParamAlloc {
    pub infos: Vec<ParamInfo>,
    /// PyTorch-default uniform init bound of each parameter, `U(-b, b)`.
    pub bounds: Vec<f32>,
    pub total: usize,
}

impl ParamAlloc {
    fn add(&mut self, name: String, shape: Vec<usize>, bound: f32) -> usize {
        // Saturating: a huge width is refused by `Sequential::new`'s memory check, not by overflow.
        let len = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b)).unwrap_or(usize::MAX);
        let offset = self.total;
        self.infos.push(ParamInfo { name, shape, offset, len });
        self.bounds.push(bound);
        self.total = self.total.saturating_add(len);
        offset
    }
}

fn inv_sqrt(n: usize) -> f32 {
    1.0 / (n as f32).sqrt()
}

#[derive(Clone, Debug)]
pub(crate) enum Layer {
    Linear(Linear),
    Relu,
    Tanh,
    Flatten,
    /// `fold_time` (true) or `unfold_time { steps }` (false, with its steps): reshapes only.
    FoldTime,
    UnfoldTime(usize),
    Conv2d(Conv2d),
    MaxPool2d(MaxPool2d),
    Dropout(Dropout),
    Dueling(Dueling),
    Lstm(Lstm),
}

fn spec_err(layer: usize, kind: &'static str, msg: impl Into<String>) -> NetError {
    NetError::InvalidSpec { layer, kind, msg: msg.into() }
}

fn shape_err(layer: usize, kind: &'static str, got: &[usize], expected: impl Into<String>) -> NetError {
    NetError::InputShape { layer, kind, got: got.to_vec(), expected: expected.into() }
}

impl Layer {
    pub(crate) fn build(
        idx: usize,
        spec: &LayerSpec,
        alloc: &mut ParamAlloc,
        seed: u64,
    ) -> Result<Self, NetError> {
        let kind = spec.kind();
        let nonzero = |name: &str, v: usize| {
            if v == 0 { Err(spec_err(idx, kind, format!("{name} must be > 0"))) } else { Ok(()) }
        };
        Ok(match *spec {
            LayerSpec::Linear { inputs, outputs } => {
                nonzero("in", inputs)?;
                nonzero("out", outputs)?;
                let b = inv_sqrt(inputs);
                let w = alloc.add(format!("{idx}.weight"), vec![outputs, inputs], b);
                let bias = alloc.add(format!("{idx}.bias"), vec![outputs], b);
                Layer::Linear(Linear { inputs, outputs, w, b: bias })
            }
            LayerSpec::Relu => Layer::Relu,
            LayerSpec::Tanh => Layer::Tanh,
            LayerSpec::Flatten => Layer::Flatten,
            LayerSpec::FoldTime => Layer::FoldTime,
            LayerSpec::UnfoldTime { steps } => {
                nonzero("steps", steps)?;
                Layer::UnfoldTime(steps)
            }
            LayerSpec::Conv2d { in_channels, out_channels, kernel, stride, padding } => {
                nonzero("in_channels", in_channels)?;
                nonzero("out_channels", out_channels)?;
                nonzero("kernel[0]", kernel[0])?;
                nonzero("kernel[1]", kernel[1])?;
                nonzero("stride[0]", stride[0])?;
                nonzero("stride[1]", stride[1])?;
                let fan_in = in_channels * kernel[0] * kernel[1];
                let b = inv_sqrt(fan_in);
                let w = alloc.add(
                    format!("{idx}.weight"),
                    vec![out_channels, in_channels, kernel[0], kernel[1]],
                    b,
                );
                let bias = alloc.add(format!("{idx}.bias"), vec![out_channels], b);
                Layer::Conv2d(Conv2d {
                    cin: in_channels,
                    cout: out_channels,
                    k: kernel,
                    s: stride,
                    pad: padding,
                    w,
                    b: bias,
                    geo: ConvGeo::default(),
                    cols: Vec::new(),
                    ybuf: Vec::new(),
                    dcols: Vec::new(),
                    pbuf: Vec::new(),
                    wpq: Vec::new(),
                })
            }
            LayerSpec::MaxPool2d { kernel, stride } => {
                nonzero("kernel[0]", kernel[0])?;
                nonzero("kernel[1]", kernel[1])?;
                nonzero("stride[0]", stride[0])?;
                nonzero("stride[1]", stride[1])?;
                Layer::MaxPool2d(MaxPool2d { k: kernel, s: stride, argmax: Vec::new() })
            }
            LayerSpec::Dropout { p } => {
                if !(0.0..1.0).contains(&p) {
                    return Err(spec_err(idx, kind, format!("p = {p}, expected 0 <= p < 1")));
                }
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(idx as u64 + 1);
                Layer::Dropout(Dropout { p, rng, mask: Vec::new(), trained: false })
            }
            LayerSpec::Dueling { inputs, actions } => {
                nonzero("in", inputs)?;
                nonzero("actions", actions)?;
                let b = inv_sqrt(inputs);
                let vw = alloc.add(format!("{idx}.value.weight"), vec![1, inputs], b);
                let vb = alloc.add(format!("{idx}.value.bias"), vec![1], b);
                let aw = alloc.add(format!("{idx}.advantage.weight"), vec![actions, inputs], b);
                let ab = alloc.add(format!("{idx}.advantage.bias"), vec![actions], b);
                Layer::Dueling(Dueling {
                    inputs,
                    actions,
                    vw,
                    vb,
                    aw,
                    ab,
                    v: Vec::new(),
                    a: Vec::new(),
                    gv: Vec::new(),
                    ga: Vec::new(),
                })
            }
            LayerSpec::LstmLast { input_size, hidden_size } | LayerSpec::Lstm { input_size, hidden_size } => {
                nonzero("input_size", input_size)?;
                nonzero("hidden_size", hidden_size)?;
                let h = hidden_size;
                let b = inv_sqrt(h);
                let wih = alloc.add(format!("{idx}.lstm.weight_ih_l0"), vec![4 * h, input_size], b);
                let whh = alloc.add(format!("{idx}.lstm.weight_hh_l0"), vec![4 * h, h], b);
                let bih = alloc.add(format!("{idx}.lstm.bias_ih_l0"), vec![4 * h], b);
                let bhh = alloc.add(format!("{idx}.lstm.bias_hh_l0"), vec![4 * h], b);
                Layer::Lstm(Lstm {
                    input: input_size,
                    hidden: h,
                    all_steps: matches!(spec, LayerSpec::Lstm { .. }),
                    wih,
                    whh,
                    bih,
                    bhh,
                    bt: 0,
                    tt: 0,
                    skip_dead: true,
                    buf: LstmBuffers::default(),
                })
            }
        })
    }

    /// Output shape for an input shape; the error names the layer.
    pub(crate) fn out_shape(&self, idx: usize, x: &[usize]) -> Result<Vec<usize>, NetError> {
        match self {
            Layer::Linear(l) => {
                if x.is_empty() || x[x.len() - 1] != l.inputs {
                    return Err(shape_err(idx, "linear", x, format!("[.., {}]", l.inputs)));
                }
                let mut s = x.to_vec();
                let last = s.len() - 1;
                s[last] = l.outputs;
                Ok(s)
            }
            Layer::Relu | Layer::Tanh | Layer::Dropout(_) => Ok(x.to_vec()),
            Layer::Flatten => {
                if x.is_empty() {
                    return Err(shape_err(idx, "flatten", x, "[batch, ...]"));
                }
                Ok(vec![x[0], x[1..].iter().product()])
            }
            Layer::FoldTime => {
                if x.len() < 3 {
                    return Err(shape_err(idx, "fold_time", x, "[batch, time, ...] (3 or more dims)"));
                }
                Ok(std::iter::once(x[0] * x[1]).chain(x[2..].iter().copied()).collect())
            }
            Layer::UnfoldTime(t) => {
                if x.len() < 2 || !x[0].is_multiple_of(*t) {
                    return Err(shape_err(
                        idx,
                        "unfold_time",
                        x,
                        format!("[batch·{t}, ...] (a first dim that is a multiple of {t}, 2 or more dims)"),
                    ));
                }
                Ok([x[0] / t, *t].into_iter().chain(x[1..].iter().copied()).collect())
            }
            Layer::Conv2d(c) => {
                let want = || {
                    format!(
                        "[batch, {}, H, W] with H + 2*{} >= {}, W + 2*{} >= {}",
                        c.cin, c.pad[0], c.k[0], c.pad[1], c.k[1]
                    )
                };
                if x.len() != 4
                    || x[1] != c.cin
                    || x[2] + 2 * c.pad[0] < c.k[0]
                    || x[3] + 2 * c.pad[1] < c.k[1]
                {
                    return Err(shape_err(idx, "conv2d", x, want()));
                }
                let oh = (x[2] + 2 * c.pad[0] - c.k[0]) / c.s[0] + 1;
                let ow = (x[3] + 2 * c.pad[1] - c.k[1]) / c.s[1] + 1;
                Ok(vec![x[0], c.cout, oh, ow])
            }
            Layer::MaxPool2d(p) => {
                if x.len() != 4 || x[2] < p.k[0] || x[3] < p.k[1] {
                    return Err(shape_err(
                        idx,
                        "maxpool2d",
                        x,
                        format!("[batch, C, H >= {}, W >= {}]", p.k[0], p.k[1]),
                    ));
                }
                Ok(vec![x[0], x[1], (x[2] - p.k[0]) / p.s[0] + 1, (x[3] - p.k[1]) / p.s[1] + 1])
            }
            Layer::Dueling(d) => {
                if x.len() != 2 || x[1] != d.inputs {
                    return Err(shape_err(idx, "dueling", x, format!("[batch, {}]", d.inputs)));
                }
                Ok(vec![x[0], d.actions])
            }
            Layer::Lstm(l) => {
                let kind = if l.all_steps { "lstm" } else { "lstm_last" };
                if x.len() != 3 || x[2] != l.input || x[1] == 0 {
                    return Err(shape_err(idx, kind, x, format!("[batch, time >= 1, {}]", l.input)));
                }
                if l.all_steps { Ok(vec![x[0], x[1], l.hidden]) } else { Ok(vec![x[0], l.hidden]) }
            }
        }
    }

    /// `y = layer(x)`; `y` already has the output shape.
    pub(crate) fn forward(&mut self, p: &[f32], x: &Tensor, y: &mut Tensor, mode: Mode) {
        match self {
            Layer::Linear(l) => l.forward(p, x, y),
            Layer::Relu => crate::elementwise::relu_slice(&mut y.data, &x.data),
            Layer::Tanh => crate::elementwise::tanh_slice(&mut y.data, &x.data),
            Layer::Flatten | Layer::FoldTime | Layer::UnfoldTime(_) => y.data.copy_from_slice(&x.data),
            Layer::Conv2d(c) => c.forward(p, x, y, false),
            Layer::MaxPool2d(m) => m.forward(x, y),
            Layer::Dropout(d) => d.forward(x, y, mode),
            Layer::Dueling(d) => d.forward(p, x, y),
            Layer::Lstm(l) => l.forward(p, x, y),
        }
    }

    /// Whether this layer can take a following ReLU into its own passes ([`Layer::forward_relu`],
    /// the `relu_y` of [`Layer::backward`]): a Conv2d, whose output pass and output-gradient
    /// rearrangement touch every value anyway.
    pub(crate) fn fuses_relu(&self) -> bool {
        matches!(self, Layer::Conv2d(_))
    }

    /// `y = max(layer(x), 0)`: this layer followed by a ReLU, in one pass over the output where
    /// [`Layer::fuses_relu`] (the same bits as the two layers: each output is the value the layer
    /// writes, then `f32::max(v, 0.0)`).
    pub(crate) fn forward_relu(&mut self, p: &[f32], x: &Tensor, y: &mut Tensor, mode: Mode) {
        match self {
            Layer::Conv2d(c) => c.forward(p, x, y, true),
            _ => {
                self.forward(p, x, y, mode);
                y.data.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
    }

    /// A max-pool's argmax of its last forward pass (empty for the other layers).
    pub(crate) fn pool_argmax(&self) -> &[u32] {
        match self {
            Layer::MaxPool2d(m) => &m.argmax,
            _ => &[],
        }
    }

    /// Whether [`Layer::backward`] reads its input `x` (after this layer's last forward pass):
    /// else the network need not keep a copy of its input for the first layer.
    pub(crate) fn reads_input_in_backward(&self) -> bool {
        match self {
            Layer::Linear(_) | Layer::Dueling(_) => true,
            Layer::Conv2d(c) => c.s2d().is_none() && !c.keeps_cols(),
            // Relu and Tanh read their output, MaxPool2d its argmax, Dropout its mask, the LSTM
            // its own buffers
            Layer::Relu | Layer::Tanh | Layer::Flatten | Layer::FoldTime | Layer::UnfoldTime(_) => false,
            Layer::MaxPool2d(_) | Layer::Dropout(_) | Layer::Lstm(_) => false,
        }
    }

    /// Whether [`Layer::backward`] with `store` writes (rather than adds) every one of the layer's
    /// parameter gradients; for the other layers the caller zeroes the range first.
    pub(crate) fn stores_grads(&self) -> bool {
        matches!(self, Layer::Linear(_) | Layer::Lstm(_))
    }

    /// Accumulates parameter gradients into `g` (stores them instead when `store` and
    /// [`Layer::stores_grads`]) and, when `gx` is given, writes the input gradient. With `fused`
    /// other than [`Fused::None`] (after [`Layer::forward_relu`]) `gy` is the gradient of what
    /// follows the layer, and the layer's own output gradient is what those layers' backward
    /// passes would have written (see [`Fused`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward(
        &mut self,
        p: &[f32],
        g: &mut [f32],
        x: &Tensor,
        y: &Tensor,
        gy: &Tensor,
        gx: Option<&mut Tensor>,
        store: bool,
        fused: Fused<'_>,
    ) {
        let own;
        let gy = match (&*self, fused) {
            // a Conv2d takes its followers into its own passes
            (Layer::Conv2d(_), _) | (_, Fused::None) => gy,
            _ => {
                // no fused path: the followers' backward passes, then the layer's
                own = fused.own_grad(gy);
                &own
            }
        };
        match self {
            Layer::Linear(l) => l.backward(p, g, x, gy, gx, store),
            Layer::Relu => {
                if let Some(gx) = gx {
                    crate::elementwise::relu_back_slice(&mut gx.data, &gy.data, &y.data);
                }
            }
            Layer::Tanh => {
                if let Some(gx) = gx {
                    for ((o, &gyv), &yv) in gx.data.iter_mut().zip(&gy.data).zip(&y.data) {
                        *o = gyv * (1.0 - yv * yv);
                    }
                }
            }
            Layer::Flatten | Layer::FoldTime | Layer::UnfoldTime(_) => {
                if let Some(gx) = gx {
                    gx.data.copy_from_slice(&gy.data);
                }
            }
            Layer::Conv2d(c) => c.backward(p, x, g, gy, fused, gx),
            Layer::MaxPool2d(m) => {
                if let Some(gx) = gx {
                    m.backward(gy, gx)
                }
            }
            Layer::Dropout(d) => {
                if let Some(gx) = gx {
                    d.backward(gy, gx)
                }
            }
            Layer::Dueling(d) => d.backward(p, g, x, gy, gx),
            Layer::Lstm(l) => l.backward(p, g, gy, gx, store),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Linear

/// `y = x Wᵀ + b` over the last dimension.
#[derive(Clone, Debug)]
pub(crate) struct Linear {
    inputs: usize,
    outputs: usize,
    w: usize,
    b: usize,
}

impl Linear {
    /// `y[rows, outputs] = x[rows, inputs] · Wᵀ + b`, with `W[outputs, inputs]` and `b[outputs]` in
    /// `p` (PyTorch's layout) and `rows` = all leading dimensions of `x` together. The product goes
    /// to the kernel [`choose::linear_forward`] picks (the same bits whichever it is); nothing is
    /// saved for backward (it needs only `x`, which the network keeps).
    fn forward(&self, p: &[f32], x: &Tensor, y: &mut Tensor) {
        let (i, o) = (self.inputs, self.outputs);
        let rows = x.data.len() / i;
        let w = &p[self.w..self.w + o * i];
        let bias = &p[self.b..self.b + o];
        choose::linear_forward(rows, i, o, &x.data, w, bias, &mut y.data);
    }

    /// From `gy[rows, outputs]` and the forward input `x[rows, inputs]`: `dW[outputs, inputs] =
    /// gyᵀ · x`, `db[outputs] = Σ_rows gy` and, when `gx` is given, `dx[rows, inputs] = gy · W`.
    /// `store`: write the parameter gradients instead of adding to them (the same values as adding
    /// to zero: a sum started from +0 is never −0). The products go to the kernels
    /// [`choose::linear_backward`] picks (the same bits whichever they are).
    fn backward(
        &self,
        p: &[f32],
        g: &mut [f32],
        x: &Tensor,
        gy: &Tensor,
        gx: Option<&mut Tensor>,
        store: bool,
    ) {
        let (i, o) = (self.inputs, self.outputs);
        let rows = x.data.len() / i;
        let w = &p[self.w..self.w + o * i];
        let gw = &mut g[self.w..self.w + o * i];
        choose::linear_backward(rows, i, o, &x.data, w, &gy.data, gw, gx.map(|t| &mut t.data[..]), store);
        self.bias_grad(g, gy, rows, store);
    }

    fn bias_grad(&self, g: &mut [f32], gy: &Tensor, rows: usize, store: bool) {
        let o = self.outputs;
        let gb = &mut g[self.b..self.b + o];
        if store {
            gb.fill(0.0);
        }
        crate::elementwise::add_rows(gb, &gy.data[..rows * o]);
    }
}

// ---------------------------------------------------------------------------------------------
// Conv2d (im2col + GEMM, by chunks of the batch; space-to-depth for kernels of whole strides)

#[derive(Clone, Debug, Default)]
struct ConvGeo {
    batch: usize,
    h: usize,
    w: usize,
    oh: usize,
    ow: usize,
}

/// The most values of an im2col matrix (`cin·kh·kw` rows × the output pixels of a chunk of samples)
/// that [`Conv2d`] builds at once: 768 KiB, so the matrix stays in L2 while the products read it
/// (a whole batch's matrix, 13 MiB for the simnav CNN's first layer, went to memory and back
/// three times).
pub(crate) const CONV_CHUNK_VALUES: usize = 196_608;

/// The most values of the input-gradient matrix (`dcols`) that [`Conv2d`]'s backward pass
/// computes at once before adding them back (col2im): 256 KiB, so they stay in L2 (512 KiB on
/// Zen 3) between the product and col2im.
pub(crate) const DX_SUB_VALUES: usize = 65_536;

/// The most im2col values of a whole batch that [`Conv2d`] keeps from the forward pass for the
/// backward one (each chunk's matrix in its own part of `cols`) rather than building them again.
pub(crate) const CONV_KEEP_VALUES: usize = 1 << 20;

/// 2-D convolution by im2col and `faer` products, a chunk of samples at a time (at most
/// [`CONV_CHUNK_VALUES`] im2col values, at least one sample). `cols` holds the im2col matrix of
/// the chunk in hand, a row of `cin·kh·kw` values per output pixel (see [`Conv2d::im2col`]). When
/// one chunk holds the whole batch, or the batch's matrix has at most [`CONV_KEEP_VALUES`] values,
/// `cols` keeps every chunk's matrix and the backward pass reuses them; else it builds each chunk's
/// again.
#[derive(Clone, Debug)]
pub(crate) struct Conv2d {
    cin: usize,
    cout: usize,
    k: [usize; 2],
    s: [usize; 2],
    pad: [usize; 2],
    w: usize,
    b: usize,
    geo: ConvGeo,
    cols: Vec<f32>,
    /// `[cout, chunk·oh·ow]` GEMM output / output gradient of the chunk in hand.
    ybuf: Vec<f32>,
    dcols: Vec<f32>,
    /// One sample's input planes with a zero border (padded layers), or its gradient; on the
    /// space-to-depth path a padded input row, or a sample's masked output-gradient planes.
    pbuf: Vec<f32>,
    /// The weights split by shift (the space-to-depth path, [`crate::conv_s2d`]).
    wpq: Vec<f32>,
}

/// The sum of one output-gradient plane for a convolution's bias gradient: eight running sums
/// over the values `8·i + j` (the vector lanes, in the same order at every SIMD level, as this is
/// compiled once), added pairwise `((s0 + s4) + (s2 + s6)) + ((s1 + s5) + (s3 + s7))`, then the
/// tail. One running sum, its additions waiting on each other, was ≈ 4 % of the UAV CNN step.
#[inline]
pub(crate) fn plane_sum(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for j in 0..8 {
            acc[j] += c[j];
        }
    }
    let s = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
    tail.iter().fold(s, |s, &x| s + x)
}

/// The layers after a layer that its backward pass takes in ([`Layer::backward`]'s `fused`).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Fused<'a> {
    /// None: `gy` is the layer's own output gradient.
    None,
    /// A ReLU with output `y`: `gy` is the ReLU's output gradient; the layer's own is `gy` where
    /// `y > 0`, else 0.
    Relu(&'a Tensor),
    /// A ReLU with output `y`, then a max-pool with `argmax` (indices into `y`): `gy` is the
    /// pool's output gradient; the layer's own is the pool's gradient (each of `gy` added at its
    /// argmax into zeros) where `y > 0`, else 0.
    ReluPool(&'a Tensor, &'a [u32]),
}

impl Fused<'_> {
    /// The layer's own output gradient, plane `q` (`len` values, the layer's output in planes of
    /// `len`), from `gy` into `dst`: the same values as the followers' backward passes.
    fn plane_into(&self, gy: &[f32], q: usize, len: usize, dst: &mut [f32]) {
        let at = q * len..(q + 1) * len;
        match *self {
            Fused::None => dst.copy_from_slice(&gy[at]),
            Fused::Relu(y) => crate::elementwise::relu_back_slice(dst, &gy[at.clone()], &y.data[at]),
            Fused::ReluPool(y, argmax) => {
                // the pool's windows of plane q are its outputs of plane q, in order
                let pooled = gy.len() / (y.data.len() / len).max(1);
                let (ks, yv) = (q * pooled..(q + 1) * pooled, &y.data[at.clone()]);
                dst.fill(0.0);
                for (&a, &g) in argmax[ks.clone()].iter().zip(&gy[ks.clone()]) {
                    dst[a as usize - at.start] += g;
                }
                for &a in &argmax[ks] {
                    let a = a as usize - at.start;
                    if yv[a].is_nan() || yv[a] <= 0.0 {
                        dst[a] = 0.0; // the ReLU's mask: only the argmax can be non-zero
                    }
                }
            }
        }
    }

    /// The layer's own output gradient from `gy` as a tensor (for the paths without a fused
    /// pass).
    fn own_grad(&self, gy: &Tensor) -> Tensor {
        match *self {
            Fused::None => gy.clone(),
            Fused::Relu(y) | Fused::ReluPool(y, _) => {
                let mut t = Tensor::zeros(&y.shape);
                let len = y.shape.get(2..).map_or(1, |s| s.iter().product::<usize>()).max(1);
                for (q, dst) in t.data.chunks_exact_mut(len).enumerate() {
                    self.plane_into(&gy.data, q, len, dst);
                }
                t
            }
        }
    }
}

/// Copies `src` to `dst` (the same length): the common kernel widths as 16-byte moves (a copy of
/// one 32-byte array became a call to `memcpy`, 18 % of the simnav step).
#[inline(always)]
fn copy_run(dst: &mut [f32], src: &[f32]) {
    #[inline(always)]
    fn quad(dst: &mut [f32], src: &[f32]) {
        if let (Ok(d), Ok(s)) = (<&mut [f32; 4]>::try_from(dst), <&[f32; 4]>::try_from(src)) {
            *d = *s;
        }
    }
    match dst.len() {
        8 => {
            let (d0, d1) = dst.split_at_mut(4);
            quad(d0, &src[..4]);
            quad(d1, &src[4..8]);
        }
        4 => quad(dst, src),
        3 => {
            dst[0] = src[0];
            dst[1] = src[1];
            dst[2] = src[2];
        }
        _ => dst.copy_from_slice(src),
    }
}

/// Adds `src` to `dst` (the same length), the common kernel widths as fixed-size loops.
#[inline(always)]
fn add_run(dst: &mut [f32], src: &[f32]) {
    fn fixed<const K: usize>(dst: &mut [f32], src: &[f32]) {
        if let (Ok(d), Ok(s)) = (<&mut [f32; K]>::try_from(dst), <&[f32; K]>::try_from(src)) {
            for t in 0..K {
                d[t] += s[t];
            }
        }
    }
    match dst.len() {
        8 => fixed::<8>(dst, src),
        4 => fixed::<4>(dst, src),
        3 => fixed::<3>(dst, src),
        _ => dst.iter_mut().zip(src).for_each(|(d, &s)| *d += s),
    }
}

/// The window geometry of one sample for [`gather`] / [`scatter_add`]: `cin` planes of `hp × wp`
/// (the input, zero-padded when the layer pads), kernel `kh × kw`, strides, output `oh × ow`.
#[derive(Clone, Copy)]
struct Windows {
    cin: usize,
    hp: usize,
    wp: usize,
    kh: usize,
    sh: usize,
    sw: usize,
    oh: usize,
    ow: usize,
}

/// im2col of one sample whose planes (`src`, `cin · hp · wp` values) already hold the padding: a
/// row of `cin·kh·kw` values per output pixel, `px[(c·kh + i)·kw + j] = src[c, oy·sh + i, ox·sw +
/// j]`, each pixel's row written in order. `KW` is the kernel width (0: `kw` at run time).
#[inline(always)]
fn gather<const KW: usize>(g: Windows, kw: usize, src: &[f32], pixels: &mut [f32]) {
    let kw = if KW == 0 { kw } else { KW };
    let kk = g.cin * g.kh * kw;
    let plane = g.hp * g.wp;
    // a channel's `kh·kw` values from one bounds-checked span of its `kh` input rows
    let span = (g.kh - 1) * g.wp + kw;
    for oy in 0..g.oh {
        for ox in 0..g.ow {
            let px = &mut pixels[(oy * g.ow + ox) * kk..(oy * g.ow + ox + 1) * kk];
            for (c, d) in px.chunks_exact_mut(g.kh * kw).enumerate() {
                let top = c * plane + oy * g.sh * g.wp + ox * g.sw;
                let rows = &src[top..top + span];
                for (i, d) in d.chunks_exact_mut(kw).enumerate() {
                    copy_run(d, &rows[i * g.wp..i * g.wp + kw]);
                }
            }
        }
    }
}

/// The transpose of [`gather`]: adds each pixel's row of `pixels` into the planes `dst` (`cin ·
/// hp · wp`). Each value of `dst` receives its terms in the order of the output pixels (row by
/// row), as the kernel row and column are fixed by the pixel.
#[inline(always)]
fn scatter_add<const KW: usize>(g: Windows, kw: usize, pixels: &[f32], dst: &mut [f32]) {
    let kw = if KW == 0 { kw } else { KW };
    let kk = g.cin * g.kh * kw;
    let plane = g.hp * g.wp;
    // as in `gather`: a channel's values into one bounds-checked span of its rows, in the order
    // pixel, channel, kernel row
    let span = (g.kh - 1) * g.wp + kw;
    for oy in 0..g.oh {
        for ox in 0..g.ow {
            let px = &pixels[(oy * g.ow + ox) * kk..(oy * g.ow + ox + 1) * kk];
            for (c, r) in px.chunks_exact(g.kh * kw).enumerate() {
                let top = c * plane + oy * g.sh * g.wp + ox * g.sw;
                let rows = &mut dst[top..top + span];
                for (i, r) in r.chunks_exact(kw).enumerate() {
                    add_run(&mut rows[i * g.wp..i * g.wp + kw], r);
                }
            }
        }
    }
}

impl Conv2d {
    /// Samples per chunk for the current geometry.
    fn chunk(&self) -> usize {
        let per = self.cin * self.k[0] * self.k[1] * self.geo.oh * self.geo.ow;
        (CONV_CHUNK_VALUES / per.max(1)).clamp(1, self.geo.batch.max(1))
    }

    /// Whether `cols` keeps every chunk's matrix from the forward pass for the backward one: one
    /// chunk holds the batch, or the batch's matrix has at most [`CONV_KEEP_VALUES`] values.
    fn keeps_cols(&self) -> bool {
        let per = self.cin * self.k[0] * self.k[1] * self.geo.oh * self.geo.ow;
        self.chunk() >= self.geo.batch || per * self.geo.batch <= CONV_KEEP_VALUES
    }

    fn windows(&self) -> Windows {
        let ConvGeo { h, w, oh, ow, .. } = self.geo;
        Windows {
            cin: self.cin,
            hp: h + 2 * self.pad[0],
            wp: w + 2 * self.pad[1],
            kh: self.k[0],
            sh: self.s[0],
            sw: self.s[1],
            oh,
            ow,
        }
    }

    fn padded(&self) -> bool {
        self.pad != [0, 0]
    }

    /// The space-to-depth geometry when the current one takes that path (see
    /// [`crate::conv_s2d`]); then `cols` holds the batch's rearranged input, `ybuf` the output or
    /// its gradient on the grid, `dcols` the split weight or input gradients.
    fn s2d(&self) -> Option<S2dGeo> {
        let ConvGeo { batch, h, w, oh, ow } = self.geo;
        S2dGeo::new(self.cin, self.cout, self.k, self.s, self.pad, batch, [h, w], [oh, ow])
    }

    /// [`Conv2d::forward`] by space-to-depth (see [`conv_s2d::forward`]).
    fn forward_s2d(&mut self, g: S2dGeo, p: &[f32], x: &Tensor, y: &mut Tensor, relu: bool) {
        let kk = self.cin * self.k[0] * self.k[1];
        conv_s2d::split_weights(&g, &p[self.w..self.w + self.cout * kk], &mut self.wpq);
        let bias = &p[self.b..self.b + self.cout];
        conv_s2d::forward(
            &g,
            &x.data,
            &self.wpq,
            bias,
            &mut self.cols,
            &mut self.pbuf,
            &mut self.ybuf,
            &mut y.data,
            relu,
        );
    }

    /// [`Conv2d::backward`] by space-to-depth: the weight gradient from the kept `S` (see
    /// [`conv_s2d::weight_grad`]) and, when asked, the input gradient from the output gradient
    /// on the grid (zero outside the outputs) in the rearranged layout, put back in place.
    /// With a fused ReLU the output gradient is masked on its way into the stacked shifted
    /// gradients (see [`conv_s2d::weight_grad`]); with a fused max-pool too, or when the input
    /// gradient (a first layer's, asked for in tests) is asked for, the layer's own output
    /// gradient is built first.
    fn backward_s2d(
        &mut self,
        g: S2dGeo,
        p: &[f32],
        gr: &mut [f32],
        gy: &Tensor,
        fused: Fused<'_>,
        gx: Option<&mut Tensor>,
    ) {
        let own;
        let (gy, relu_y) = match (fused, gx.is_some()) {
            (Fused::None, _) => (gy, None),
            (Fused::Relu(y), false) => (gy, Some(&y.data[..])),
            _ => {
                own = fused.own_grad(gy);
                (&own, None)
            }
        };
        let kk = self.cin * self.k[0] * self.k[1];
        let (n, hw, ws, ow) = (g.grid(), g.hs() * g.ws(), g.ws(), g.ow);
        let gb = &mut gr[self.b..self.b + self.cout];
        let gt = &mut self.ybuf;
        conv_s2d::weight_grad(&g, &gy.data, relu_y, &self.cols, gt, &mut self.pbuf, &mut self.dcols, gb);
        conv_s2d::add_merged_weights(&g, &self.dcols, &mut gr[self.w..self.w + self.cout * kk]);
        if let Some(gx) = gx {
            self.ybuf.resize(self.cout * n, 0.0);
            for (bo, src) in gy.data.chunks_exact(g.oh * ow).enumerate() {
                let (b, o) = (bo / self.cout, bo % self.cout);
                // the sample's grid: the outputs, zero in the columns and rows past them
                let dst = &mut self.ybuf[o * n + b * hw..o * n + (b + 1) * hw];
                for (oy, d) in dst.chunks_exact_mut(ws).enumerate() {
                    if oy < g.oh {
                        d[..ow].copy_from_slice(&src[oy * ow..(oy + 1) * ow]);
                        d[ow..].fill(0.0);
                    } else {
                        d.fill(0.0);
                    }
                }
            }
            conv_s2d::split_weights(&g, &p[self.w..self.w + self.cout * kk], &mut self.wpq);
            conv_s2d::input_grad(&g, &self.wpq, &self.ybuf, &mut self.dcols);
            conv_s2d::depth_to_space(&g, &self.dcols, &mut gx.data);
        }
    }

    /// im2col of samples `b0..b1`, a row per output pixel: `cols[((b − b0)·oh + oy)·ow + ox,
    /// (c·kh + i)·kw + j] = x[b, c, oy·sh + i − ph, ox·sw + j − pw]` (zero outside the input), so
    /// each kernel row is one contiguous copy. A padded layer first copies each sample into a
    /// zero-bordered buffer (`self.pbuf`), so no window needs a bounds test.
    fn im2col(&mut self, x: &[f32], b0: usize, b1: usize, cols: &mut [f32]) {
        let ConvGeo { h, w, oh, ow, .. } = self.geo;
        let g = self.windows();
        let kk = self.cin * self.k[0] * self.k[1];
        let per = oh * ow * kk;
        let (ph, pw) = (self.pad[0], self.pad[1]);
        let mut pbuf = std::mem::take(&mut self.pbuf);
        if self.padded() {
            pbuf.clear();
            pbuf.resize(self.cin * g.hp * g.wp, 0.0);
        }
        for b in b0..b1 {
            let sample = &x[b * self.cin * h * w..(b + 1) * self.cin * h * w];
            let src = if self.padded() {
                // the border stays zero; only the interior is written
                for c in 0..self.cin {
                    for iy in 0..h {
                        let d = (c * g.hp + iy + ph) * g.wp + pw;
                        pbuf[d..d + w].copy_from_slice(&sample[(c * h + iy) * w..(c * h + iy + 1) * w]);
                    }
                }
                &pbuf[..]
            } else {
                sample
            };
            let px = &mut cols[(b - b0) * per..(b - b0 + 1) * per];
            match self.k[1] {
                8 => gather::<8>(g, 8, src, px),
                4 => gather::<4>(g, 4, src, px),
                3 => gather::<3>(g, 3, src, px),
                kw => gather::<0>(g, kw, src, px),
            }
        }
        self.pbuf = pbuf;
    }

    /// The transpose of [`Conv2d::im2col`] for samples `b0..b1`: writes `gx` there as the sums of
    /// `dcols` (a row per output pixel), each started from zero. Each sample is zeroed just before
    /// its sums (in cache, rather than a pass over the whole batch first); a padded layer adds
    /// into the zeroed buffer `self.pbuf` and copies its interior out.
    fn col2im(&mut self, dcols: &[f32], b0: usize, b1: usize, gx: &mut [f32]) {
        let ConvGeo { h, w, oh, ow, .. } = self.geo;
        let g = self.windows();
        let kk = self.cin * self.k[0] * self.k[1];
        let per = oh * ow * kk;
        let (ph, pw) = (self.pad[0], self.pad[1]);
        let padded = self.padded();
        let mut pbuf = std::mem::take(&mut self.pbuf);
        for b in b0..b1 {
            let sample = &mut gx[b * self.cin * h * w..(b + 1) * self.cin * h * w];
            let px = &dcols[(b - b0) * per..(b - b0 + 1) * per];
            let dst = if padded {
                pbuf.clear();
                pbuf.resize(self.cin * g.hp * g.wp, 0.0);
                &mut pbuf[..]
            } else {
                sample.fill(0.0);
                &mut sample[..]
            };
            match self.k[1] {
                8 => scatter_add::<8>(g, 8, px, dst),
                4 => scatter_add::<4>(g, 4, px, dst),
                3 => scatter_add::<3>(g, 3, px, dst),
                kw => scatter_add::<0>(g, kw, px, dst),
            }
            if padded {
                for c in 0..self.cin {
                    for iy in 0..h {
                        let s = (c * g.hp + iy + ph) * g.wp + pw;
                        sample[(c * h + iy) * w..(c * h + iy + 1) * w].copy_from_slice(&pbuf[s..s + w]);
                    }
                }
            }
        }
        self.pbuf = pbuf;
    }

    /// `y = conv(x) + b`, or `max(conv(x) + b, 0)` with `relu` (a following ReLU taken into the
    /// output pass: the same bits as the ReLU layer's pass over `y`).
    fn forward(&mut self, p: &[f32], x: &Tensor, y: &mut Tensor, relu: bool) {
        let (bsz, h, w) = (x.shape[0], x.shape[2], x.shape[3]);
        let (oh, ow) = (y.shape[2], y.shape[3]);
        self.geo = ConvGeo { batch: bsz, h, w, oh, ow };
        if let Some(g) = self.s2d() {
            return self.forward_s2d(g, p, x, y, relu);
        }
        let kk = self.cin * self.k[0] * self.k[1];
        let plane = oh * ow;
        let cb = self.chunk();
        let kept = self.keeps_cols();
        let wt = &p[self.w..self.w + self.cout * kk];
        let bias = &p[self.b..self.b + self.cout];
        let mut cols = std::mem::take(&mut self.cols);
        cols.resize(kk * if kept { bsz } else { cb } * plane, 0.0);
        self.ybuf.resize(self.cout * cb * plane, 0.0);
        for b0 in (0..bsz).step_by(cb) {
            let b1 = (b0 + cb).min(bsz);
            let n = (b1 - b0) * plane;
            let off = if kept { kk * b0 * plane } else { 0 };
            let c = &mut cols[off..off + kk * n];
            self.im2col(&x.data, b0, b1, c);
            // ybuf [cout, n] = W [cout, kk] · colsᵀ [kk, n]
            gemm(self.cout, n, kk, wt, false, c, true, &mut self.ybuf, false);
            for b in b0..b1 {
                for o in 0..self.cout {
                    let src = &self.ybuf[o * n + (b - b0) * plane..o * n + (b - b0 + 1) * plane];
                    let dst = &mut y.data[(b * self.cout + o) * plane..(b * self.cout + o + 1) * plane];
                    let bo = bias[o];
                    if relu {
                        for (d, &s) in dst.iter_mut().zip(src) {
                            *d = (s + bo).max(0.0);
                        }
                    } else {
                        for (d, &s) in dst.iter_mut().zip(src) {
                            *d = s + bo;
                        }
                    }
                }
            }
        }
        self.cols = cols;
    }

    /// The gradients from the output gradient `gy`; with `fused` (after `forward(.., relu =
    /// true)`) `gy` is that of the fused layers' output, turned into the layer's own output
    /// gradient plane by plane on its way into the products' layout (the same values as the
    /// fused layers' backward passes; see [`Fused`]).
    fn backward(
        &mut self,
        p: &[f32],
        x: &Tensor,
        g: &mut [f32],
        gy: &Tensor,
        fused: Fused<'_>,
        mut gx: Option<&mut Tensor>,
    ) {
        if let Some(s2d) = self.s2d() {
            return self.backward_s2d(s2d, p, g, gy, fused, gx);
        }
        let ConvGeo { batch: bsz, oh, ow, .. } = self.geo;
        let kk = self.cin * self.k[0] * self.k[1];
        let plane = oh * ow;
        let cb = self.chunk();
        let kept = self.keeps_cols();
        let mut cols = std::mem::take(&mut self.cols);
        if gx.is_some() {
            self.dcols.resize(kk * cb * plane, 0.0); // col2im writes every value of `gx`
        }
        for b0 in (0..bsz).step_by(cb) {
            let b1 = (b0 + cb).min(bsz);
            let n = (b1 - b0) * plane;
            // gy [b, o, P] → ybuf [o, (b − b0)·P]; bias grad on the way.
            let gb = &mut g[self.b..self.b + self.cout];
            for b in b0..b1 {
                for o in 0..self.cout {
                    let dst = &mut self.ybuf[o * n + (b - b0) * plane..o * n + (b - b0 + 1) * plane];
                    fused.plane_into(&gy.data, b * self.cout + o, plane, dst);
                    gb[o] += plane_sum(dst);
                }
            }
            let off = if kept { kk * b0 * plane } else { 0 };
            let c = &mut cols[off..off + kk * n];
            if !kept {
                self.im2col(&x.data, b0, b1, c);
            }
            // dW [o, kk] += gy' [o, n] · cols [n, kk]
            // in four blocks of weight columns where there are 128 or more (the same bits; ≈ 1 %
            // of the simnav CNN's step; the UAV CNN's first layer, 64 columns, was ≈ 1 % slower
            // of its backward pass in blocks)
            let gw = &mut g[self.w..self.w + self.cout * kk];
            let (ys, cs) = (Strided { data: &self.ybuf, ld: n }, Strided { data: c, ld: kk });
            let width = if kk >= 128 { kk.div_ceil(4) } else { kk };
            gemm_column_blocks(width, self.cout, kk, n, ys, false, cs, false, gw, kk, true);
            if let Some(gx) = gx.as_deref_mut() {
                // dcols [n', kk] = gy'ᵀ [n', o] · W [o, kk] for sub-ranges of the chunk's samples
                // (each value's sum over `o` alone, so the same bits), each added back at once
                // while `dcols` is in L2
                let wt = Strided { data: &p[self.w..self.w + self.cout * kk], ld: kk };
                let mut dcols = std::mem::take(&mut self.dcols);
                let sub = (DX_SUB_VALUES / (kk * plane).max(1)).max(1);
                for s0 in (b0..b1).step_by(sub) {
                    let s1 = (s0 + sub).min(b1);
                    let (j0, ns) = ((s0 - b0) * plane, (s1 - s0) * plane);
                    let gys = Strided { data: &self.ybuf[j0..], ld: n };
                    gemm_faer_strided(ns, kk, self.cout, gys, true, wt, false, &mut dcols, kk, false);
                    self.col2im(&dcols[..kk * ns], s0, s1, &mut gx.data);
                }
                self.dcols = dcols;
            }
        }
        self.cols = cols;
    }
}

// ---------------------------------------------------------------------------------------------
// MaxPool2d

/// Max pooling; `argmax[k]` is the flat input index that produced output `k` (first maximum wins).
#[derive(Clone, Debug)]
pub(crate) struct MaxPool2d {
    k: [usize; 2],
    s: [usize; 2],
    argmax: Vec<u32>,
}

impl MaxPool2d {
    fn forward(&mut self, x: &Tensor, y: &mut Tensor) {
        let (bsz, c, h, w) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
        let (oh, ow) = (y.shape[2], y.shape[3]);
        self.argmax.resize(y.data.len(), 0);
        if self.k == [2, 2] && self.s == [2, 2] && x.data.len() <= u32::MAX as usize {
            crate::elementwise::max_pool_2x2(&x.data, bsz * c, h, w, oh, ow, &mut y.data, &mut self.argmax);
        } else {
            self.forward_scan(x, y);
        }
    }

    /// The definition: each window scanned row by row, `v > best || v.is_nan()` taking `v`.
    fn forward_scan(&mut self, x: &Tensor, y: &mut Tensor) {
        let (bsz, c, h, w) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
        let (oh, ow) = (y.shape[2], y.shape[3]);
        self.argmax.resize(y.data.len(), 0);
        for bc in 0..bsz * c {
            let base = bc * h * w;
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut best = f32::NEG_INFINITY;
                    let mut arg = base + oy * self.s[0] * w + ox * self.s[1];
                    for i in 0..self.k[0] {
                        let row = base + (oy * self.s[0] + i) * w + ox * self.s[1];
                        for j in 0..self.k[1] {
                            let v = x.data[row + j];
                            if v > best || v.is_nan() {
                                best = v;
                                arg = row + j;
                            }
                        }
                    }
                    let o = (bc * oh + oy) * ow + ox;
                    y.data[o] = best;
                    self.argmax[o] = arg as u32;
                }
            }
        }
    }

    fn backward(&self, gy: &Tensor, gx: &mut Tensor) {
        gx.data.fill(0.0);
        for (&a, &g) in self.argmax.iter().zip(&gy.data) {
            gx.data[a as usize] += g;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Dropout

/// Inverted dropout with its own ChaCha8 stream (the network seed, stream = layer index + 1).
#[derive(Clone, Debug)]
pub(crate) struct Dropout {
    p: f32,
    rng: ChaCha8Rng,
    /// Per-element scale of the last training forward: 0 or 1/(1−p).
    mask: Vec<f32>,
    /// Whether the last forward was in training mode.
    trained: bool,
}

impl Dropout {
    fn forward(&mut self, x: &Tensor, y: &mut Tensor, mode: Mode) {
        if mode == Mode::Eval || self.p == 0.0 {
            self.trained = false;
            y.data.copy_from_slice(&x.data);
            return;
        }
        self.trained = true;
        let keep = 1.0 / (1.0 - self.p);
        // One draw from the layer's ChaCha8 stream keys a counter-based hash for this pass; an element
        // is dropped when its 32-bit hash is below p·2³².
        let key = self.rng.next_u64();
        let threshold = (self.p as f64 * 4_294_967_296.0).min(u32::MAX as f64) as u32;
        self.mask.resize(x.data.len(), 0.0);
        crate::elementwise::dropout_mask(&mut self.mask, key, threshold, keep);
        for ((o, &i), &m) in y.data.iter_mut().zip(&x.data).zip(&self.mask) {
            *o = i * m;
        }
    }

    fn backward(&self, gy: &Tensor, gx: &mut Tensor) {
        if self.trained {
            for ((o, &g), &m) in gx.data.iter_mut().zip(&gy.data).zip(&self.mask) {
                *o = g * m;
            }
        } else {
            gx.data.copy_from_slice(&gy.data);
        }
    }

    pub(crate) fn reseed(&mut self, seed: u64, idx: usize) {
        // same derivation as in `Layer::build`
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.rng.set_stream(idx as u64 + 1);
    }
}

// ---------------------------------------------------------------------------------------------
// Dueling

/// `Q = V + A − mean(A)` with two linear heads on a `[batch, in]` input.
#[derive(Clone, Debug)]
pub(crate) struct Dueling {
    inputs: usize,
    actions: usize,
    vw: usize,
    vb: usize,
    aw: usize,
    ab: usize,
    v: Vec<f32>,
    a: Vec<f32>,
    gv: Vec<f32>,
    ga: Vec<f32>,
}

impl Dueling {
    fn forward(&mut self, p: &[f32], x: &Tensor, y: &mut Tensor) {
        let (i, na) = (self.inputs, self.actions);
        let bsz = x.shape[0];
        self.v.clear();
        self.v.resize(bsz, p[self.vb]);
        self.a.resize(bsz * na, 0.0);
        for r in 0..bsz {
            self.a[r * na..(r + 1) * na].copy_from_slice(&p[self.ab..self.ab + na]);
        }
        gemm(bsz, 1, i, &x.data, false, &p[self.vw..self.vw + i], true, &mut self.v, true);
        gemm(bsz, na, i, &x.data, false, &p[self.aw..self.aw + na * i], true, &mut self.a, true);
        for r in 0..bsz {
            let arow = &self.a[r * na..(r + 1) * na];
            let mean = arow.iter().sum::<f32>() / na as f32;
            for (q, &av) in y.data[r * na..(r + 1) * na].iter_mut().zip(arow) {
                *q = self.v[r] + av - mean;
            }
        }
    }

    fn backward(&mut self, p: &[f32], g: &mut [f32], x: &Tensor, gy: &Tensor, gx: Option<&mut Tensor>) {
        let (i, na) = (self.inputs, self.actions);
        let bsz = x.shape[0];
        self.gv.resize(bsz, 0.0);
        self.ga.resize(bsz * na, 0.0);
        for r in 0..bsz {
            let grow = &gy.data[r * na..(r + 1) * na];
            let s: f32 = grow.iter().sum();
            self.gv[r] = s;
            let m = s / na as f32;
            for (o, &gq) in self.ga[r * na..(r + 1) * na].iter_mut().zip(grow) {
                *o = gq - m;
            }
        }
        gemm(1, i, bsz, &self.gv, true, &x.data, false, &mut g[self.vw..self.vw + i], true);
        g[self.vb] += self.gv.iter().sum::<f32>();
        gemm(na, i, bsz, &self.ga, true, &x.data, false, &mut g[self.aw..self.aw + na * i], true);
        for r in 0..bsz {
            for (o, &v) in g[self.ab..self.ab + na].iter_mut().zip(&self.ga[r * na..(r + 1) * na]) {
                *o += v;
            }
        }
        if let Some(gx) = gx {
            gemm(bsz, i, 1, &self.gv, false, &p[self.vw..self.vw + i], false, &mut gx.data, false);
            gemm(bsz, i, na, &self.ga, false, &p[self.aw..self.aw + na * i], false, &mut gx.data, true);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// LSTM

/// Feature-major working buffers of the LSTM (`T` steps, `B` batch, `H` hidden, `I` input). Every
/// matrix has one row per feature and `T·B` columns, column `t·B + b` for step `t`, sample `b`, so
/// each step's gate products are one unpacked GEMM and the gate arithmetic runs over contiguous
/// batch rows.
#[derive(Clone, Debug, Default)]
struct LstmBuffers {
    /// Input `[I, T·B]`.
    xs: Vec<f32>,
    /// Hidden states entering each step `[H, T·B]`: block `t` holds `h_{t−1}` (block 0 zero).
    hs: Vec<f32>,
    /// Last hidden state `h_{T−1}`, `[H, B]`.
    hlast: Vec<f32>,
    /// Gate activations `[4H, T·B]` (i, f, g, o after their nonlinearities).
    gates: Vec<f32>,
    /// Cell states `[H, T·B]`.
    c: Vec<f32>,
    /// tanh of the cell states `[H, T·B]`.
    tc: Vec<f32>,
    /// Gate pre-activation gradients `[4H, T·B]`.
    dz: Vec<f32>,
    /// Hidden / cell state gradients of the current step, `[H, B]` (`dh` is reused for the bias
    /// gradient, `[4H]`, at the end).
    dh: Vec<f32>,
    dc: Vec<f32>,
    /// Input gradient `[I, T·B]`.
    dxs: Vec<f32>,
    /// Each input's column in the compact input weight gradient `gl` (`[4H, live + 1]`, the last
    /// column +0 for the inputs that are zero at every step of every sample), the live inputs'
    /// rows of `xs` (`xl`, `[live, T·B]`), for [`Lstm::input_weight_grad`].
    live: Vec<u32>,
    xl: Vec<f32>,
    gl: Vec<f32>,
}

/// The most sum terms (`T·B`) for which every kernel [`strided_product_nt`] may take sums each
/// weight gradient in one chain over the terms in order, whatever the other columns of the product
/// (`faer` for up to 256 terms, see `gemm::pk::pk_forward_ok_at`; `gemm_nt` always): below it the
/// LSTM's input weight gradient may leave out its dead inputs' columns and keep the bits.
const ONE_CHAIN_TERMS: usize = 256;

/// Single-layer LSTM, PyTorch gate order (i, f, g, o), zero initial state, BPTT over the sequence.
#[derive(Clone, Debug)]
pub(crate) struct Lstm {
    input: usize,
    hidden: usize,
    all_steps: bool,
    wih: usize,
    whh: usize,
    bih: usize,
    bhh: usize,
    bt: usize,
    tt: usize,
    /// Leave the inputs that are zero throughout the batch out of the input weight gradient's
    /// product ([`Lstm::input_weight_grad`]; `false` only in tests, for the dense reference).
    skip_dead: bool,
    buf: LstmBuffers,
}

impl Lstm {
    fn forward(&mut self, p: &[f32], x: &Tensor, y: &mut Tensor) {
        let (bsz, t_len, ni, h) = (x.shape[0], x.shape[1], self.input, self.hidden);
        let g4 = 4 * h;
        let tb = t_len * bsz;
        self.bt = bsz;
        self.tt = t_len;
        let bf = &mut self.buf;
        bf.xs.resize(ni * tb, 0.0);
        for b in 0..bsz {
            for t in 0..t_len {
                for (i, &v) in x.data[(b * t_len + t) * ni..(b * t_len + t + 1) * ni].iter().enumerate() {
                    bf.xs[i * tb + t * bsz + b] = v;
                }
            }
        }
        bf.gates.resize(g4 * tb, 0.0);
        for (r, row) in bf.gates.chunks_exact_mut(tb).enumerate() {
            row.fill(p[self.bih + r] + p[self.bhh + r]);
        }
        let wih = Strided { data: &p[self.wih..self.wih + g4 * ni], ld: ni };
        let whh = Strided { data: &p[self.whh..self.whh + g4 * h], ld: h };
        // Z [4H, TB] += W_ih [4H, I] · X [I, TB], all steps at once
        let xs = Strided { data: &bf.xs, ld: tb };
        strided_product(g4 * ni, g4, tb, ni, wih, false, xs, &mut bf.gates, tb, true);
        bf.c.resize(h * tb, 0.0);
        bf.tc.resize(h * tb, 0.0);
        bf.hs.resize(h * tb, 0.0);
        bf.hlast.resize(h * bsz, 0.0);
        for row in bf.hs.chunks_exact_mut(tb) {
            row[..bsz].fill(0.0);
        }
        for t in 0..t_len {
            let col = t * bsz;
            if t > 0 {
                // Z_t [4H, B] += W_hh [4H, H] · h_{t−1} [H, B]
                let hprev = Strided { data: &bf.hs[col..], ld: tb };
                strided_product(g4 * h, g4, bsz, h, whh, false, hprev, &mut bf.gates[col..], tb, true);
            }
            let (h_out, ldh, hcol) =
                if t + 1 < t_len { (&mut bf.hs, tb, col + bsz) } else { (&mut bf.hlast, bsz, 0) };
            crate::elementwise::lstm_step(
                &mut bf.gates,
                tb,
                col,
                bsz,
                h,
                &mut bf.c,
                &mut bf.tc,
                t > 0,
                h_out,
                ldh,
                hcol,
            );
        }
        if self.all_steps {
            for t in 0..t_len {
                for k in 0..h {
                    let src = if t + 1 < t_len {
                        &bf.hs[k * tb + (t + 1) * bsz..k * tb + (t + 2) * bsz]
                    } else {
                        &bf.hlast[k * bsz..(k + 1) * bsz]
                    };
                    for (b, &v) in src.iter().enumerate() {
                        y.data[(b * t_len + t) * h + k] = v;
                    }
                }
            }
        } else {
            for k in 0..h {
                for (b, &v) in bf.hlast[k * bsz..(k + 1) * bsz].iter().enumerate() {
                    y.data[b * h + k] = v;
                }
            }
        }
    }

    /// The gradients after [`Lstm::forward`]: BPTT from `gy` (the last hidden state's gradient
    /// `[B, H]`, or every step's `[B, T, H]`), the parameter gradients added to `g` (written when
    /// `store`: the same bits as the network's zeroing the range before adding) and, when `gx` is
    /// given, the input gradient written there.
    fn backward(&mut self, p: &[f32], g: &mut [f32], gy: &Tensor, gx: Option<&mut Tensor>, store: bool) {
        let (bsz, t_len, ni, h) = (self.bt, self.tt, self.input, self.hidden);
        let g4 = 4 * h;
        let tb = t_len * bsz;
        if store {
            // every gradient but the input weights' (which `input_weight_grad` writes) from +0
            g[self.whh..self.whh + g4 * h].fill(0.0);
            g[self.bih..self.bih + g4].fill(0.0);
            g[self.bhh..self.bhh + g4].fill(0.0);
        }
        let bf = &mut self.buf;
        let wih = Strided { data: &p[self.wih..self.wih + g4 * ni], ld: ni };
        let whh = Strided { data: &p[self.whh..self.whh + g4 * h], ld: h };
        bf.dz.resize(g4 * tb, 0.0);
        bf.dh.clear();
        bf.dh.resize(h * bsz, 0.0);
        bf.dc.clear();
        bf.dc.resize(h * bsz, 0.0);
        for t in (0..t_len).rev() {
            let col = t * bsz;
            if self.all_steps || t + 1 == t_len {
                // dh [H, B] += gy (transposed)
                for b in 0..bsz {
                    let src = if self.all_steps {
                        &gy.data[(b * t_len + t) * h..(b * t_len + t + 1) * h]
                    } else {
                        &gy.data[b * h..(b + 1) * h]
                    };
                    for (k, &v) in src.iter().enumerate() {
                        bf.dh[k * bsz + b] += v;
                    }
                }
            }
            crate::elementwise::lstm_step_back(
                &bf.gates,
                &mut bf.dz,
                tb,
                col,
                bsz,
                h,
                &bf.c,
                &bf.tc,
                t > 0,
                &bf.dh,
                &mut bf.dc,
            );
            if t > 0 {
                // dh_{t−1} [H, B] = W_hhᵀ [H, 4H] · dZ_t [4H, B]
                let dzt = Strided { data: &bf.dz[col..], ld: tb };
                strided_product(g4 * h, h, bsz, g4, whh, true, dzt, &mut bf.dh, bsz, false);
            }
        }
        // dW_ih [4H, I] += dZ [4H, TB] · Xᵀ; dW_hh [4H, H] += dZ · Hsᵀ
        Self::input_weight_grad(bf, g4, ni, tb, self.skip_dead, store, &mut g[self.wih..self.wih + g4 * ni]);
        if t_len > 1 {
            // block 0 of Hs (the zero initial state) adds nothing: start at step 1
            let dz1 = Strided { data: &bf.dz[bsz..], ld: tb };
            let hs1 = Strided { data: &bf.hs[bsz..], ld: tb };
            strided_product_nt(
                g4 * h,
                g4,
                h,
                tb - bsz,
                dz1,
                hs1,
                &mut g[self.whh..self.whh + g4 * h],
                h,
                true,
            );
        }
        bf.dh.clear();
        bf.dh.resize(g4, 0.0);
        crate::elementwise::row_sums_add(&bf.dz, tb, tb, &mut bf.dh);
        for (r, &s) in bf.dh.iter().enumerate() {
            g[self.bih + r] += s;
            g[self.bhh + r] += s;
        }
        if let Some(gx) = gx {
            // dX [I, TB] = W_ihᵀ [I, 4H] · dZ [4H, TB]
            bf.dxs.resize(ni * tb, 0.0);
            let dz = Strided { data: &bf.dz, ld: tb };
            strided_product(g4 * ni, ni, tb, g4, wih, true, dz, &mut bf.dxs, tb, false);
            for b in 0..bsz {
                for t in 0..t_len {
                    for (i, o) in
                        gx.data[(b * t_len + t) * ni..(b * t_len + t + 1) * ni].iter_mut().enumerate()
                    {
                        *o = bf.dxs[i * tb + t * bsz + b];
                    }
                }
            }
        }
    }

    /// `gw [4H, I] (+)= dZ [4H, TB] · Xᵀ` (written when `store`). An input that is zero at every
    /// step of every sample (a ReLU unit of the trunk inactive for the whole batch: about a third
    /// of the UAV DRQN's 1600) adds `dz · 0 = ±0` terms only, a sum of +0, to its column. When
    /// storing, with one chain per sum (`T·B ≤` [`ONE_CHAIN_TERMS`]) and an eighth of the inputs
    /// or more dead, the product runs over the live inputs' rows of `X` alone, added to a +0
    /// compact block `[4H, live]` (each sum as the whole product's, added to the zeroed range),
    /// which is then spread over the row (the dead columns +0). The same bits as the whole
    /// product, except that a non-finite `dZ` facing a dead input does not turn its column NaN.
    #[allow(clippy::too_many_arguments)]
    fn input_weight_grad(
        bf: &mut LstmBuffers,
        g4: usize,
        ni: usize,
        tb: usize,
        skip_dead: bool,
        store: bool,
        gw: &mut [f32],
    ) {
        let dz = Strided { data: &bf.dz, ld: tb };
        bf.live.clear();
        let mut dead = 0;
        if skip_dead && store && tb <= ONE_CHAIN_TERMS {
            // `live[i]`: the input's column of the compact block, or `nl` (a +0 column) when dead
            for row in bf.xs.chunks_exact(tb) {
                let on = row.iter().any(|&v| v != 0.0);
                bf.live.push(if on { (bf.live.len() - dead) as u32 } else { u32::MAX });
                dead += usize::from(!on);
            }
        }
        if dead * 8 < ni || dead == ni {
            // dense: the whole product, added to +0 when storing (as the network's zeroing did)
            if store {
                gw.fill(0.0);
            }
            let xs = Strided { data: &bf.xs, ld: tb };
            strided_product_nt(g4 * ni, g4, ni, tb, dz, xs, gw, ni, true);
            return;
        }
        let nl = ni - dead;
        bf.xl.clear();
        for (row, &q) in bf.xs.chunks_exact(tb).zip(&bf.live) {
            if q != u32::MAX {
                bf.xl.extend_from_slice(row);
            }
        }
        for q in bf.live.iter_mut() {
            *q = (*q).min(nl as u32);
        }
        // compact rows of nl + 1 columns, the last +0
        let ld = nl + 1;
        bf.gl.clear();
        bf.gl.resize(g4 * ld, 0.0);
        let xl = Strided { data: &bf.xl, ld: tb };
        // the same kernel as the whole product (the choice goes by the weights' size)
        strided_product_nt(g4 * ni, g4, nl, tb, dz, xl, &mut bf.gl, ld, true);
        for (row, src) in gw.chunks_exact_mut(ni).zip(bf.gl.chunks_exact(ld)) {
            for (o, &q) in row.iter_mut().zip(&bf.live) {
                *o = src[q as usize];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `plane_sum` against a sum in f64 on lengths around its 8 lanes (the CNNs' planes of 400,
    /// 25 and 81 included), and the same bits on every call.
    #[test]
    fn plane_sum_is_close_to_the_f64_sum() {
        let mut seed = 9u64;
        for n in [0usize, 1, 3, 7, 8, 9, 15, 16, 17, 25, 81, 400, 441, 1001] {
            let v: Vec<f32> = (0..n).map(|_| crate::gemm::lcg(&mut seed) * 3.0).collect();
            let want: f64 = v.iter().map(|&x| f64::from(x)).sum();
            let abs: f64 = v.iter().map(|&x| f64::from(x).abs()).sum();
            let got = plane_sum(&v);
            // the longest chain of roundings: a lane's n/8 additions, 3 of the pairs and the tail's 7
            let bound = (n / 8 + 10) as f64 * f64::from(f32::EPSILON) * abs;
            assert!((f64::from(got) - want).abs() <= bound, "n {n}: {got} vs {want}");
            assert_eq!(got.to_bits(), plane_sum(&v).to_bits());
        }
    }

    /// The 2 × 2 / stride 2 max-pool kernel gives the window scan's values (bits) and argmax (so
    /// the same input gradient) at every SIMD level: ties (a small set of values, `0.0` against
    /// `-0.0`), NaNs (one or several per window), `-∞` windows, odd sizes whose last row or column
    /// no window reads, rows shorter and longer than a vector.
    #[test]
    fn max_pool_2x2_matches_the_window_scan() {
        let mut seed = 17u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (seed >> 33) as u32
        };
        let mut pool = MaxPool2d { k: [2, 2], s: [2, 2], argmax: Vec::new() };
        let mut checked_nan_windows = 0;
        for &(b, c, h, w) in &[(2, 3, 20, 20), (1, 2, 5, 7), (3, 1, 2, 2), (1, 1, 9, 38), (2, 2, 4, 35)] {
            let n = b * c * h * w;
            let data: Vec<f32> = (0..n)
                .map(|_| match next() % 16 {
                    0 => f32::NAN,
                    1 => -f32::NAN,
                    2 => 0.0,
                    3 => -0.0,
                    4 => f32::NEG_INFINITY,
                    5 => f32::INFINITY,
                    k => (k % 4) as f32 - 1.5,
                })
                .collect();
            let x = Tensor::new(vec![b, c, h, w], data).unwrap();
            let (oh, ow) = (h / 2, w / 2);
            let mut want = Tensor::new(vec![b, c, oh, ow], vec![0.0; b * c * oh * ow]).unwrap();
            pool.forward_scan(&x, &mut want);
            let want_arg = pool.argmax.clone();
            // count the windows with two or more NaNs (the last must win)
            for (o, &a) in want_arg.iter().enumerate() {
                let (bc, r) = (o / (oh * ow), o % (oh * ow));
                let top = (bc * h + 2 * (r / ow)) * w + 2 * (r % ow);
                let win = [top, top + 1, top + w, top + w + 1];
                if win.iter().filter(|&&i| x.data[i].is_nan()).count() >= 2 {
                    checked_nan_windows += 1;
                    assert_eq!(a as usize, *win.iter().rev().find(|&&i| x.data[i].is_nan()).unwrap());
                }
            }
            for lv in std::iter::once(simd::Level::Portable).chain(simd::levels()) {
                let mut y = vec![7.0f32; want.data.len()];
                let mut arg = vec![u32::MAX; want.data.len()];
                crate::elementwise::max_pool_2x2_at(lv, &x.data, b * c, h, w, oh, ow, &mut y, &mut arg);
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&y), bits(&want.data), "{lv:?} values, shape {:?}", x.shape);
                assert_eq!(arg, want_arg, "{lv:?} argmax, shape {:?}", x.shape);
            }
        }
        assert!(checked_nan_windows > 10, "{checked_nan_windows} windows with several NaNs");
    }

    /// The LSTM's input weight gradient over its live inputs alone (when storing) gives the bits of
    /// the whole product added to the zeroed range, every other gradient and the input gradient
    /// unchanged, and accumulating (the dense path) the old bits too: the UAV DRQN's
    /// shape (1600 → 512 over 4 steps × 32, a third of the inputs zero throughout the batch, as
    /// on the study's frames after its trunk) and small ones with T·B up to 256 and above it (the
    /// dense path), at the process's SIMD level (run with `VISION_AVOID_SIMD=avx2`, `portable`).
    #[test]
    fn lstm_input_weight_grad_over_live_inputs_matches_the_whole_product() {
        let mut seed = 41u64;
        for &(ni, h, t_len, bsz, dead_every) in &[
            (1600usize, 512usize, 4usize, 32usize, 3usize),
            (37, 16, 3, 5, 2),
            (20, 8, 5, 60, 4),
            (9, 4, 1, 7, 3),
        ] {
            let g4 = 4 * h;
            let wih = 0;
            let whh = g4 * ni;
            let bih = whh + g4 * h;
            let bhh = bih + g4;
            let n = bhh + g4;
            let p: Vec<f32> = (0..n).map(|_| crate::gemm::lcg(&mut seed) * 0.1).collect();
            // inputs ≥ 0 (a ReLU's), every `dead_every`-th feature and a few others zero throughout
            let xd: Vec<f32> = (0..bsz * t_len * ni)
                .map(|q| {
                    let i = q % ni;
                    let v = crate::gemm::lcg(&mut seed);
                    if i % dead_every == 0 || i % 7 == 1 || v < -0.5 { 0.0 } else { v.abs() }
                })
                .collect();
            let x = Tensor::new(vec![bsz, t_len, ni], xd).unwrap();
            let gyd: Vec<f32> = (0..bsz * h).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let gy = Tensor::new(vec![bsz, h], gyd).unwrap();
            let g0: Vec<f32> = (0..n).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let run = |skip_dead: bool, store: bool| {
                let mut l = Lstm {
                    input: ni,
                    hidden: h,
                    all_steps: false,
                    wih,
                    whh,
                    bih,
                    bhh,
                    bt: 0,
                    tt: 0,
                    skip_dead,
                    buf: LstmBuffers::default(),
                };
                let mut y = Tensor::zeros(&[bsz, h]);
                l.forward(&p, &x, &mut y);
                let mut g = g0.clone();
                if store {
                    // what the network did before the layer stored its gradients: zero, then add
                    if !skip_dead {
                        g.fill(0.0);
                    }
                }
                let mut gx = Tensor::zeros(&[bsz, t_len, ni]);
                // the reference accumulates into the zeroed range, the new path stores
                l.backward(&p, &mut g, &gy, Some(&mut gx), store && skip_dead);
                let live = l.buf.xl.len() / (t_len * bsz);
                (g, gx.data, live)
            };
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for store in [false, true] {
                let (want_g, want_gx, _) = run(false, store);
                let (got_g, got_gx, live) = run(true, store);
                let tb = t_len * bsz;
                if tb <= ONE_CHAIN_TERMS && store {
                    assert!(live > 0 && live < ni - ni / 8, "{ni}x{h}: {live} live inputs, the compact path");
                } else {
                    assert_eq!(live, 0, "T·B {tb}: the dense path");
                }
                assert!(bits(&got_g) == bits(&want_g), "{ni}x{h} T{t_len} B{bsz} store {store}: gradients");
                assert!(bits(&got_gx) == bits(&want_gx), "{ni}x{h} T{t_len} B{bsz}: input gradient");
            }
        }
    }

    /// The input-gradient product of a Conv2d chunk by sub-ranges of its samples (strided views
    /// of the chunk's output gradient) gives the bits of the one product over the chunk, on the
    /// benchmark CNNs' shapes (simnav conv 2: 9 samples of 81 pixels, 256 = 16·4·4; UAV conv 2
    /// and 3) and an odd one.
    #[test]
    fn input_gradient_by_sub_ranges_matches_the_whole_chunk() {
        let mut seed = 23u64;
        for (cout, kk, plane, samples) in
            [(32usize, 256usize, 81usize, 9usize), (64, 512, 25, 15), (64, 576, 25, 13), (5, 27, 7, 11)]
        {
            let n = plane * samples;
            let ybuf: Vec<f32> = (0..cout * n).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let w: Vec<f32> = (0..cout * kk).map(|_| crate::gemm::lcg(&mut seed)).collect();
            let mut want = vec![0.0f32; n * kk];
            gemm(n, kk, cout, &ybuf, true, &w, false, &mut want, false);
            for sub in [1usize, 3, (DX_SUB_VALUES / (kk * plane)).max(1)] {
                let mut got = vec![f32::NAN; n * kk];
                for s0 in (0..samples).step_by(sub) {
                    let s1 = (s0 + sub).min(samples);
                    let (j0, ns) = (s0 * plane, (s1 - s0) * plane);
                    let gys = Strided { data: &ybuf[j0..], ld: n };
                    let wt = Strided { data: &w, ld: kk };
                    gemm_faer_strided(ns, kk, cout, gys, true, wt, false, &mut got[j0 * kk..], kk, false);
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert!(bits(&got) == bits(&want), "{cout}x{kk}, {plane} pixels, {samples} samples by {sub}");
            }
        }
    }
}
