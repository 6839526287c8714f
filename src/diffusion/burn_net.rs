//! The burn 0.22 (flex backend) implementation of [`Denoiser`]: the ConditionalUnet1D, the
//! residual MLP, and the optimizer machinery burn lacks (global grad-norm clip, EMA) plus a
//! hand-written AdamW whose moments are modules, so they round-trip through safetensors with
//! the weights and a resumed run is bit-identical.
//!
//! Network I/O: `x: [B, T_p, A]`, `k: [B]` (float-cast step), `cond: [B, C]` → `ε̂: [B, T_p, A]`.
//! The U-Net works in `[B, C, T]` inside (as the reference does).

use std::collections::HashMap;
use std::sync::Mutex;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{
    GroupNorm, GroupNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig1d,
};
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Gradients, TensorData};

use super::denoiser::{
    Denoiser, MlpConfig, NetShape, StepHyper, StepStats, TrainBatch, UnetConfig, Weights,
};
use super::{DiffusionError, Result};

/// burn-flex keeps one process-wide RNG. Holding this lock while seeding and initializing makes
/// a network's initial weights a function of its seed alone, even when tests or study cells
/// build networks on several threads at once. Other modules that initialize burn networks
/// (e.g. the classifier) should go through [`with_seeded_init`] too.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Runs `f` with burn's RNG seeded to `seed`, serialized against every other seeded init.
/// burn initializes parameters lazily, so `f` must force them (see [`init_now`]), or the draws
/// happen later, outside the lock, in whatever order other threads leave the RNG.
pub fn with_seeded_init<T>(seed: u64, f: impl FnOnce(&Device) -> T) -> T {
    let _guard = INIT_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let dev = train_device();
    dev.seed(seed);
    f(&dev)
}

/// Forces every lazily initialized parameter of `m` to draw its values now.
pub fn init_now<M: Module>(m: M) -> M {
    struct Touch;
    impl ModuleVisitor for Touch {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            let _ = p.val();
        }
    }
    m.visit(&mut Touch);
    m
}

/// The autodiff device training runs on.
pub fn train_device() -> Device {
    Device::flex().autodiff()
}

/// The plain device inference runs on.
pub fn infer_device() -> Device {
    Device::flex()
}

/// A network the burn denoiser can train: `x: [B, T_p, A]`, `k: [B]`, `cond: [B, C]`.
pub trait Net: Module + Clone + std::fmt::Debug + Send + 'static {
    /// ε̂: `[B, T_p, A]`.
    fn forward(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<3>;
}

/// Mish, `x·tanh(softplus(x))`, as `x·(2/(1 + u²) − 1)` with `u = σ(−x) = 1/(1 + eˣ)`, since
/// `tanh(ln(1 + eˣ)) = (1 − u²)/(1 + u²)`. burn's `mish` is nine autodiff ops with three
/// transcendentals (exp, log1p, tanh) and two masks; this is eight cheap ops around one fused
/// sigmoid (one exp), never overflows (u ∈ [0, 1]), and agrees with it to ~2e-6·max(1, |x|)
/// in value and 1e-5 in gradient (tested).
/// Mish was ~30 % of the MLP train step's time.
pub(crate) fn mish<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let u = sigmoid(x.clone().neg());
    let t = u
        .square()
        .add_scalar(1.0)
        .recip()
        .mul_scalar(2.0)
        .sub_scalar(1.0);
    x * t
}

/// SinusoidalPosEmb: `[B]` → `[B, dim]`, sin first then cos, frequencies
/// `exp(−i·ln(10000)/(half−1))`, on the raw integer step.
pub(crate) fn sinusoidal(k: Tensor<1>, dim: usize) -> Tensor<2> {
    let half = dim / 2;
    let f = -(10000f64.ln()) / (half as f64 - 1.0);
    let fr = Tensor::<1, Int>::arange(0..half as i64, &k.device())
        .float()
        .mul_scalar(f)
        .exp();
    let e = k.unsqueeze_dim::<2>(1) * fr.unsqueeze_dim::<2>(0);
    Tensor::cat(vec![e.clone().sin(), e.cos()], 1)
}

// ---------------------------------------------------------------- U-Net

/// Smallest batch [`conv1d_mm`] handles itself.
const CONV_MM_MIN_BATCH: usize = 8;

/// `conv.forward(x)` as one batched im2col matmul: `x: [B, Cin, T]` → `[B, Cout, T_out]`.
///
/// burn-flex runs a conv as one small GEMM per sample (`[Cout, Cin·k] × [Cin·k, T]`, with
/// T = 16…4 here), and its weight gradient as another conv of the same shape, which keeps the
/// GEMM kernel far from its peak; that was ~60 % of a U-Net train step. Here the whole batch
/// is one `[B·T_out, k·Cin] × [k·Cin, Cout]` product (and its two transposes in backward),
/// on the module's own weight, so checkpoints are unchanged. Falls back to `conv.forward`
/// for what the U-Net never uses (dilation, groups, non-explicit padding), and below
/// [`CONV_MM_MIN_BATCH`] samples, where burn's GEMM is as wide and the weight relayout here
/// (a strided copy per call) would dominate: it made a batch-1 DDIM chunk 3× slower.
pub(crate) fn conv1d_mm(conv: &Conv1d, x: Tensor<3>) -> Tensor<3> {
    if x.dims()[0] < CONV_MM_MIN_BATCH {
        return conv.forward(x);
    }
    let (pl, pr) = match conv.padding {
        PaddingConfig1d::Explicit(l, r) => (l, r),
        PaddingConfig1d::Valid => (0, 0),
        _ => return conv.forward(x),
    };
    if conv.dilation != 1 || conv.groups != 1 {
        return conv.forward(x);
    }
    let [b, cin, t] = x.dims();
    let (k, stride) = (conv.kernel_size, conv.stride);
    let w = conv.weight.val(); // [Cout, Cin, k]
    let cout = w.dims()[0];
    if t + pl + pr < k {
        return conv.forward(x);
    }
    let t_out = (t + pl + pr - k) / stride + 1;
    let dev = x.device();
    let mut xt = x.swap_dims(1, 2); // [B, T, Cin]
    if pl + pr > 0 {
        let mut parts = Vec::with_capacity(3);
        if pl > 0 {
            parts.push(Tensor::zeros([b, pl, cin], &dev));
        }
        parts.push(xt);
        if pr > 0 {
            parts.push(Tensor::zeros([b, pr, cin], &dev));
        }
        xt = Tensor::cat(parts, 1);
    }
    // Column j·Cin + c of row (b, i) is x_pad[b, i·stride + j, c].
    let span = stride * (t_out - 1) + 1;
    let col = if k == 1 && stride == 1 {
        xt
    } else {
        let taps: Vec<Tensor<3>> = (0..k)
            .map(|j| {
                if stride == 1 {
                    xt.clone().slice(s![.., j..j + span, ..])
                } else {
                    xt.clone().slice(s![.., j..j + span; stride as isize, ..])
                }
            })
            .collect();
        if k == 1 {
            taps.into_iter().next().expect("one tap")
        } else {
            Tensor::cat(taps, 2)
        }
    };
    let col: Tensor<2> = col.reshape([b * t_out, k * cin]);
    let wm: Tensor<2> = w.permute([2, 1, 0]).reshape([k * cin, cout]);
    let mut y = col.matmul(wm);
    if let Some(bias) = &conv.bias {
        y = y + bias.val().unsqueeze_dim::<2>(0);
    }
    y.reshape([b, t_out, cout]).swap_dims(1, 2)
}

/// Conv1d → GroupNorm(8) → Mish, "same" padding.
#[derive(Module, Debug)]
struct ConvBlock {
    conv: Conv1d,
    gn: GroupNorm,
}

impl ConvBlock {
    fn new(i: usize, o: usize, k: usize, d: &Device) -> Self {
        Self {
            conv: Conv1dConfig::new(i, o, k)
                .with_padding(PaddingConfig1d::Explicit(k / 2, k / 2))
                .init(d),
            gn: GroupNormConfig::new(8, o).init(d),
        }
    }
    /// `[B, i, T]` → `[B, o, T]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(self.gn.forward(conv1d_mm(&self.conv, x)))
    }
}

/// ConditionalResidualBlock1D: FiLM (raw scale, then bias) after the first conv block, from
/// `Linear(Mish(cond))`; 1×1 conv residual when channels change.
#[derive(Module, Debug)]
pub(crate) struct ResBlock {
    b1: ConvBlock,
    b2: ConvBlock,
    cond: Linear,
    res: Option<Conv1d>,
    out: usize,
}

impl ResBlock {
    pub(crate) fn new(i: usize, o: usize, cd: usize, k: usize, d: &Device) -> Self {
        Self {
            b1: ConvBlock::new(i, o, k, d),
            b2: ConvBlock::new(o, o, k, d),
            cond: LinearConfig::new(cd, 2 * o).init(d),
            res: (i != o).then(|| Conv1dConfig::new(i, o, 1).init(d)),
            out: o,
        }
    }
    /// `x: [B, i, T]`, `c: [B, cd]` → `[B, o, T]`.
    pub(crate) fn forward(&self, x: Tensor<3>, c: Tensor<2>) -> Tensor<3> {
        self.forward_mished(x, mish(c))
    }
    /// [`Self::forward`] with `Mish(c)` already computed, so a network whose blocks all read
    /// the same condition applies Mish to it once rather than once per block.
    pub(crate) fn forward_mished(&self, x: Tensor<3>, mc: Tensor<2>) -> Tensor<3> {
        let h = self.b1.forward(x.clone());
        let b = mc.dims()[0];
        let e: Tensor<3> = self.cond.forward(mc).reshape([b, 2 * self.out, 1]);
        let scale = e.clone().narrow(1, 0, self.out);
        let bias = e.narrow(1, self.out, self.out);
        let h = self.b2.forward(h * scale + bias);
        match &self.res {
            Some(r) => h + conv1d_mm(r, x),
            None => h + x,
        }
    }
}

#[derive(Module, Debug)]
struct DownLevel {
    r1: ResBlock,
    r2: ResBlock,
    down: Option<Conv1d>,
}

#[derive(Module, Debug)]
struct UpLevel {
    r1: ResBlock,
    r2: ResBlock,
    up: Option<ConvTranspose1d>,
}

/// Chi et al.'s ConditionalUnet1D with global FiLM conditioning. The unused top-level skip
/// and an upsample at every up level are kept, as in the reference (§1.2 quirks).
#[derive(Module, Debug)]
pub struct Unet1d {
    step1: Linear,
    step2: Linear,
    down: Vec<DownLevel>,
    mid: Vec<ResBlock>,
    up: Vec<UpLevel>,
    final_block: ConvBlock,
    final_conv: Conv1d,
    step_dim: usize,
}

impl Unet1d {
    /// Builds the network on `d` (burn's default init = PyTorch's U(±1/√fan_in)).
    pub fn new(cfg: &UnetConfig, shape: &NetShape, d: &Device) -> Self {
        let k = cfg.kernel_size;
        let dsed = cfg.step_embed_dim;
        let cd = dsed + shape.cond_dim;
        let mut all = vec![shape.action_dim];
        all.extend_from_slice(&cfg.down_dims);
        let in_out: Vec<(usize, usize)> = all.windows(2).map(|w| (w[0], w[1])).collect();
        let n = in_out.len();
        let down = in_out
            .iter()
            .enumerate()
            .map(|(i, &(di, dout))| DownLevel {
                r1: ResBlock::new(di, dout, cd, k, d),
                r2: ResBlock::new(dout, dout, cd, k, d),
                down: (i + 1 < n).then(|| {
                    Conv1dConfig::new(dout, dout, 3)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(1, 1))
                        .init(d)
                }),
            })
            .collect();
        let m = all[all.len() - 1];
        let mid = vec![ResBlock::new(m, m, cd, k, d), ResBlock::new(m, m, cd, k, d)];
        let up = in_out[1..]
            .iter()
            .rev()
            .map(|&(di, dout)| UpLevel {
                r1: ResBlock::new(dout * 2, di, cd, k, d),
                r2: ResBlock::new(di, di, cd, k, d),
                up: Some(
                    ConvTranspose1dConfig::new([di, di], 4)
                        .with_stride(2)
                        .with_padding(1)
                        .init(d),
                ),
            })
            .collect();
        let d0 = cfg.down_dims[0];
        Self {
            step1: LinearConfig::new(dsed, dsed * 4).init(d),
            step2: LinearConfig::new(dsed * 4, dsed).init(d),
            down,
            mid,
            up,
            final_block: ConvBlock::new(d0, d0, k, d),
            final_conv: Conv1dConfig::new(d0, shape.action_dim, 1).init(d),
            step_dim: dsed,
        }
    }
}

impl Net for Unet1d {
    fn forward(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<3> {
        let se = self
            .step2
            .forward(mish(self.step1.forward(sinusoidal(k, self.step_dim))));
        // Every block reads Mish(g): compute it once.
        let g = mish(Tensor::cat(vec![se, cond], 1));
        let mut x = x.swap_dims(1, 2); // [B, A, T]
        let mut skips = Vec::with_capacity(self.down.len());
        for l in &self.down {
            x = l.r1.forward_mished(x, g.clone());
            x = l.r2.forward_mished(x, g.clone());
            skips.push(x.clone());
            if let Some(ds) = &l.down {
                x = conv1d_mm(ds, x);
            }
        }
        for m in &self.mid {
            x = m.forward_mished(x, g.clone());
        }
        for l in &self.up {
            // The pops skip the top-level skip, which the reference never consumes.
            if let Some(s) = skips.pop() {
                x = Tensor::cat(vec![x, s], 1);
            }
            x = l.r1.forward_mished(x, g.clone());
            x = l.r2.forward_mished(x, g.clone());
            if let Some(us) = &l.up {
                x = us.forward(x);
            }
        }
        conv1d_mm(&self.final_conv, self.final_block.forward(x)).swap_dims(1, 2)
    }
}

// ---------------------------------------------------------------- residual MLP

/// `h + W2(FiLM(Mish(LN(W1 h))))`, FiLM as `(1 + scale)·y + bias` so blocks start near the
/// plain residual MLP regardless of the conditioning's initial scale.
#[derive(Module, Debug)]
struct MlpBlock {
    l1: Linear,
    n1: LayerNorm,
    film: Linear,
    l2: Linear,
    hidden: usize,
}

impl MlpBlock {
    /// `h: [B, H]`, `mc = Mish(c): [B, dsed + C]` (shared by all blocks) → `[B, H]`.
    fn forward(&self, h: Tensor<2>, mc: Tensor<2>) -> Tensor<2> {
        let y = mish(self.n1.forward(self.l1.forward(h.clone())));
        let e = self.film.forward(mc);
        let scale = e.clone().narrow(1, 0, self.hidden);
        let bias = e.narrow(1, self.hidden, self.hidden);
        let y = y.clone() * scale + y + bias;
        h + self.l2.forward(y)
    }
}

/// Residual MLP denoiser over the flattened chunk `[B, T_p·A]` concatenated with the
/// condition `[B, dsed + C]`.
#[derive(Module, Debug)]
pub struct MlpDenoiserNet {
    step1: Linear,
    step2: Linear,
    inp: Linear,
    blocks: Vec<MlpBlock>,
    out: Linear,
    step_dim: usize,
    horizon: usize,
    action_dim: usize,
}

impl MlpDenoiserNet {
    /// Builds the network on `d`.
    pub fn new(cfg: &MlpConfig, shape: &NetShape, d: &Device) -> Self {
        let (h, dsed) = (cfg.hidden, cfg.step_embed_dim);
        let cd = dsed + shape.cond_dim;
        let n = shape.chunk_len();
        Self {
            step1: LinearConfig::new(dsed, dsed * 2).init(d),
            step2: LinearConfig::new(dsed * 2, dsed).init(d),
            inp: LinearConfig::new(n + cd, h).init(d),
            blocks: (0..cfg.blocks)
                .map(|_| MlpBlock {
                    l1: LinearConfig::new(h, h).init(d),
                    n1: LayerNormConfig::new(h).init(d),
                    film: LinearConfig::new(cd, 2 * h).init(d),
                    l2: LinearConfig::new(h, h).init(d),
                    hidden: h,
                })
                .collect(),
            out: LinearConfig::new(h, n).init(d),
            step_dim: dsed,
            horizon: shape.horizon,
            action_dim: shape.action_dim,
        }
    }
}

impl Net for MlpDenoiserNet {
    fn forward(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<3> {
        let b = x.dims()[0];
        let se = self
            .step2
            .forward(mish(self.step1.forward(sinusoidal(k, self.step_dim))));
        let c = Tensor::cat(vec![se, cond], 1);
        // The condition enters both the input (so the first layer can align x_k with the
        // observation) and every block's FiLM.
        let x = x.reshape([b, self.horizon * self.action_dim]);
        let mut h = self.inp.forward(Tensor::cat(vec![x, c.clone()], 1));
        let mc = mish(c);
        for blk in &self.blocks {
            h = blk.forward(h, mc.clone());
        }
        self.out
            .forward(mish(h))
            .reshape([b, self.horizon, self.action_dim])
    }
}

// ---------------------------------------------------------------- optimizer plumbing

/// Replaces every parameter by `f(old, id)`, keeping its id and shape.
struct Replace<F: FnMut(ParamId, Tensor<1>) -> Tensor<1>>(F);
impl<F: FnMut(ParamId, Tensor<1>) -> Tensor<1>> ModuleMapper for Replace<F> {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let id = p.id;
        let f = &mut self.0;
        p.map(|t| {
            let shape = t.shape();
            let n = shape.num_elements();
            f(id, t.reshape([n])).reshape(shape)
        })
    }
}

/// A tensor's values as f32 host data, keeping its shape (no copy when `t` is the only
/// reference to its buffer).
fn f32_data<const D: usize>(t: Tensor<D>) -> TensorData {
    let d = t.into_data();
    if d.dtype() == burn::tensor::DType::F32 {
        d
    } else {
        d.convert::<f32>()
    }
}

/// Every parameter's gradient moved to the host, and Σ‖g‖² summed there in f64 in visit
/// order. burn-flex's full `sum()` splits tensors above 64K elements into rayon chunks whose
/// combination order depends on work stealing, which would make the clip factor, and so the
/// weights, vary run to run.
struct TakeGrads<'a> {
    grads: &'a mut Gradients,
    out: HashMap<ParamId, TensorData>,
    sq: f64,
}
impl ModuleVisitor for TakeGrads<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        if let Some(g) = p.val().grad_remove(self.grads) {
            let d = f32_data(g);
            self.sq += sq_sum(&d);
            self.out.insert(p.id, d);
        }
    }
}

/// Σx² in f64 (NaN for data that is not f32, which cannot happen after [`f32_data`]).
fn sq_sum(d: &TensorData) -> f64 {
    match d.as_slice::<f32>() {
        Ok(v) => {
            // Eight fixed partial sums: vectorizes (a single f64 accumulator is one serial
            // add chain, ~1 ms per step at 0.7 M parameters) and stays order-deterministic.
            let mut acc = [0f64; 8];
            let chunks = v.chunks_exact(8);
            let rest = chunks.remainder();
            for c in chunks {
                for (a, &x) in acc.iter_mut().zip(c) {
                    *a += x as f64 * x as f64;
                }
            }
            let tail: f64 = rest.iter().map(|&x| x as f64 * x as f64).sum();
            acc.iter().sum::<f64>() + tail
        }
        Err(_) => f64::NAN,
    }
}

/// Gradients of `model`'s parameters on the host and their global L2 norm (see [`TakeGrads`]).
fn take_grads<M: Module>(model: &M, grads: &mut Gradients) -> (HashMap<ParamId, TensorData>, f32) {
    let mut t = TakeGrads {
        grads,
        out: HashMap::new(),
        sq: 0.0,
    };
    model.visit(&mut t);
    (t.out, t.sq.sqrt() as f32)
}

/// Σ‖g‖² without taking the gradients (the classifier's API).
struct SqNorm<'a> {
    grads: &'a Gradients,
    acc: f64,
}
impl ModuleVisitor for SqNorm<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        if let Some(g) = p.val().grad(self.grads) {
            self.acc += sq_sum(&f32_data(g));
        }
    }
}

/// Moves every parameter of a module to host data by id, leaving empty placeholders that
/// [`PutData`] fills again: when the module holds the only reference, nothing is copied.
struct TakeData(HashMap<ParamId, TensorData>);
impl ModuleMapper for TakeData {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let id = p.id;
        let data = &mut self.0;
        p.map(|t| {
            let dev = t.device();
            data.insert(id, f32_data(t));
            Tensor::zeros([0; D], &dev)
        })
    }
}

/// [`TakeData`] on `m` in place; `placeholder` (dropped before returning) only lets `m` be
/// moved out, so it should not share the buffers being taken.
fn take_data<M: Module>(m: &mut M, placeholder: M) -> HashMap<ParamId, TensorData> {
    let old = std::mem::replace(m, placeholder);
    let mut t = TakeData(HashMap::new());
    *m = old.map(&mut t);
    t.0
}

/// Replaces every parameter found in the map by that host data (same shape).
struct PutData(HashMap<ParamId, TensorData>);
impl ModuleMapper for PutData {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let id = p.id;
        let data = &mut self.0;
        p.map(|t| match data.remove(&id) {
            Some(d) => Tensor::from_data(d, &t.device()),
            None => t,
        })
    }
}

/// AdamW (PyTorch's decoupled form, gradient pre-scaled by the global clip factor) and the
/// EMA, fused into one host pass per parameter. The tensor formulation was ~18 full-size
/// passes (each allocating) over every parameter per step; this reads p, g, m, v, ema once.
/// Element-wise and sequential, so the result does not depend on the thread count.
struct FusedAdamW {
    g: HashMap<ParamId, TensorData>,
    m: HashMap<ParamId, TensorData>,
    v: HashMap<ParamId, TensorData>,
    /// EMA weights and decay, if the caller keeps an EMA.
    ema: Option<(HashMap<ParamId, TensorData>, f32)>,
    clip: f32,
    b1: f32,
    b1c: f32,
    b2: f32,
    b2c: f32,
    eps: f32,
    decay: f32,
    lr_bc1: f32,
    bc2_sqrt: f32,
}

impl FusedAdamW {
    fn ema_update(&mut self, id: &ParamId, p: &[f32]) {
        if let Some((ema, d)) = &mut self.ema
            && let Some(e) = ema.get_mut(id)
            && let Ok(e) = e.as_mut_slice::<f32>()
        {
            let (d, dc) = (*d, 1.0 - *d);
            for (e, &p) in e.iter_mut().zip(p) {
                *e = *e * d + p * dc;
            }
        }
    }
}

impl ModuleMapper for FusedAdamW {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let Some(mut gd) = self.g.remove(&id) else {
            // No gradient: the weights stay, the EMA still moves towards them.
            if self.ema.is_some() {
                let pd = f32_data(tensor.clone().inner());
                if let Ok(p) = pd.as_slice::<f32>() {
                    self.ema_update(&id, p);
                }
            }
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let inner = tensor.inner();
        let dev = inner.device();
        let mut pd = f32_data(inner);
        let (Some(mut md), Some(mut vd)) = (self.m.remove(&id), self.v.remove(&id)) else {
            // Moments are clones of the model, so every parameter has them.
            unreachable!("AdamW moments missing for a parameter");
        };
        let (Ok(p), Ok(g), Ok(m), Ok(v)) = (
            pd.as_mut_slice::<f32>(),
            gd.as_mut_slice::<f32>(),
            md.as_mut_slice::<f32>(),
            vd.as_mut_slice::<f32>(),
        ) else {
            unreachable!("f32_data always yields f32");
        };
        assert!(
            p.len() == g.len() && p.len() == m.len() && p.len() == v.len(),
            "parameter, gradient and moments differ in size"
        );
        // Multiplying by 1.0 is exact, so an unclipped step is unchanged.
        let clip = if self.clip < 1.0 { self.clip } else { 1.0 };
        let (b1, b1c, b2, b2c) = (self.b1, self.b1c, self.b2, self.b2c);
        let (eps, decay, lr_bc1, bc2_sqrt) = (self.eps, self.decay, self.lr_bc1, self.bc2_sqrt);
        let upd = |p: &mut f32, g: f32, m: &mut f32, v: &mut f32| {
            let g = g * clip;
            *m = *m * b1 + g * b1c;
            *v = *v * b2 + g * g * b2c;
            let denom = v.sqrt() / bc2_sqrt + eps;
            *p = *p * decay - (*m / denom) * lr_bc1;
        };
        let ema = self.ema.as_mut().and_then(|(e, d)| {
            let d = *d;
            e.get_mut(&id)
                .and_then(|e| e.as_mut_slice::<f32>().ok())
                .filter(|e| e.len() == p.len())
                .map(|e| (e, d))
        });
        match ema {
            Some((e, d)) => {
                let dc = 1.0 - d;
                for ((((p, &g), m), v), e) in p.iter_mut().zip(&*g).zip(m).zip(v).zip(e) {
                    upd(p, g, m, v);
                    *e = *e * d + *p * dc;
                }
            }
            None => {
                for (((p, &g), m), v) in p.iter_mut().zip(&*g).zip(m).zip(v) {
                    upd(p, g, m, v);
                }
            }
        }
        self.m.insert(id, md);
        self.v.insert(id, vd);
        let p = Tensor::from_inner(Tensor::from_data(pd, &dev)).require_grad();
        Param::from_mapped_value(id, p, mapper)
    }
}

/// Global L2 norm of the gradients of `model`'s parameters, summed on the host in a fixed
/// order (see [`TakeGrads`]); NaN if one is not finite.
pub(crate) fn grad_norm<M: Module>(model: &M, grads: &Gradients) -> f32 {
    let mut sq = SqNorm { grads, acc: 0.0 };
    model.visit(&mut sq);
    sq.acc.sqrt() as f32
}

/// One AdamW update (optimizer step `step`, 1-based) of `model` from `grads`, clipped to
/// `hp.clip_norm` by the global `grad_norm`. The moments are modules shaped like the model
/// (zeros at the start, see [`zeros_like_module`]), so they serialize with it.
pub(crate) fn adamw_apply<M: Module>(
    model: M,
    grads: &mut Gradients,
    adam_m: &mut M,
    adam_v: &mut M,
    step: u64,
    grad_norm: f32,
    hp: &StepHyper,
) -> M {
    let (g, _) = take_grads(&model, grads);
    fused_step(model, g, adam_m, adam_v, None, step, grad_norm, hp)
}

/// [`adamw_apply`] on gradients already on the host, plus the EMA update when `ema` is given.
#[allow(clippy::too_many_arguments)]
fn fused_step<M: Module>(
    model: M,
    g: HashMap<ParamId, TensorData>,
    adam_m: &mut M,
    adam_v: &mut M,
    ema: Option<(&mut M, f32)>,
    step: u64,
    grad_norm: f32,
    hp: &StepHyper,
) -> M {
    // torch.nn.utils.clip_grad_norm_: scale by max/(norm + 1e-6) when that is < 1.
    let clip = hp
        .clip_norm
        .map(|c| (c / (grad_norm + 1e-6)).min(1.0))
        .unwrap_or(1.0);
    let t = step as i32;
    // The placeholder shares the model's buffers only until `take_data` returns, so the
    // moments and the model's own parameters are then each held once and move without copies.
    let m = take_data(adam_m, model.valid());
    let v = take_data(adam_v, model.valid());
    let (ema, ema_data) = match ema {
        Some((e, d)) => {
            let data = take_data(e, model.valid());
            (Some(e), Some((data, d)))
        }
        None => (None, None),
    };
    let mut opt = FusedAdamW {
        g,
        m,
        v,
        ema: ema_data,
        clip,
        b1: hp.betas.0 as f32,
        b1c: (1.0 - hp.betas.0) as f32,
        b2: hp.betas.1 as f32,
        b2c: (1.0 - hp.betas.1) as f32,
        eps: hp.eps as f32,
        decay: (1.0 - hp.lr * hp.weight_decay) as f32,
        lr_bc1: (hp.lr / (1.0 - hp.betas.0.powi(t))) as f32,
        bc2_sqrt: (1.0 - hp.betas.1.powi(t)).sqrt() as f32,
    };
    let model = model.map(&mut opt);
    *adam_m = std::mem::replace(adam_m, model.valid()).map(&mut PutData(opt.m));
    *adam_v = std::mem::replace(adam_v, model.valid()).map(&mut PutData(opt.v));
    if let (Some(e), Some((data, _))) = (ema, opt.ema) {
        *e = std::mem::replace(e, model.valid()).map(&mut PutData(data));
    }
    model
}

/// A copy of `m` with every parameter zeroed and no autodiff: fresh AdamW moments.
pub(crate) fn zeros_like_module<M: Module>(m: &M) -> M {
    m.valid()
        .map(&mut Replace(|_, t: Tensor<1>| t.zeros_like()))
}

// ---------------------------------------------------------------- the denoiser

/// A burn network with its EMA copy and AdamW moments (all four share parameter ids).
pub struct BurnDenoiser<N: Net> {
    shape: NetShape,
    model: Option<N>,
    ema: N,
    adam_m: N,
    adam_v: N,
    adam_t: u64,
}

impl BurnDenoiser<Unet1d> {
    /// A U-Net denoiser with weights drawn from `seed`.
    pub fn new_unet(cfg: &UnetConfig, shape: NetShape, seed: u64) -> Self {
        Self::from_model(
            with_seeded_init(seed, |d| init_now(Unet1d::new(cfg, &shape, d))),
            shape,
        )
    }
}

impl BurnDenoiser<MlpDenoiserNet> {
    /// A residual-MLP denoiser with weights drawn from `seed`.
    pub fn new_mlp(cfg: &MlpConfig, shape: NetShape, seed: u64) -> Self {
        Self::from_model(
            with_seeded_init(seed, |d| init_now(MlpDenoiserNet::new(cfg, &shape, d))),
            shape,
        )
    }
}

pub(crate) fn tensor<const D: usize>(data: &[f32], shape: [usize; D], dev: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(data.to_vec(), shape), dev)
}

/// Safetensors bytes of `m`. The header's metadata holds one key: `xdiffusion` with
/// `metadata` (a JSON object) when given, else `producer`.
fn module_bytes<M: Module>(m: &M, name: &str, metadata: Option<&str>) -> Result<Vec<u8>> {
    // burn's default metadata is a HashMap, whose order is random per instance: with it,
    // identical weights serialize to different bytes. One key keeps files reproducible.
    let st = SafetensorsStore::from_bytes(None).clear_metadata();
    let mut st = match metadata {
        Some(json) => st.metadata("xdiffusion", json),
        None => st.metadata("producer", "xdiffusion"),
    };
    m.save_into(&mut st)
        .and_then(|_| st.get_bytes())
        .map_err(|e| DiffusionError::Corrupt {
            path: name.into(),
            reason: format!("could not serialize: {e}"),
        })
}

fn load_module<M: Module>(m: &mut M, bytes: &[u8], name: &str) -> Result<()> {
    let mut st = SafetensorsStore::from_bytes(Some(bytes.to_vec()));
    let r = m.load_from(&mut st).map_err(|e| {
        use burn::store::SafetensorsStoreError as E;
        let reason = match &e {
            E::ValidationFailed(msg) | E::TensorNotFound(msg) => {
                let mut short: String = msg.chars().take(300).collect();
                if short.len() < msg.len() {
                    short.push('…');
                }
                format!("weights do not fit this network: {short}")
            }
            other => format!("not a readable safetensors file: {other}"),
        };
        DiffusionError::Corrupt {
            path: name.into(),
            reason,
        }
    })?;
    if !r.errors.is_empty() || !r.missing.is_empty() || !r.unused.is_empty() {
        let mut reason = String::new();
        if let Some(e) = r.errors.first() {
            reason.push_str(&format!(
                "{} tensor error(s), first: {e:?}; ",
                r.errors.len()
            ));
        }
        if let Some((p, _)) = r.missing.first() {
            reason.push_str(&format!("{} missing, first `{p}`; ", r.missing.len()));
        }
        if let Some(p) = r.unused.first() {
            reason.push_str(&format!("{} unexpected, first `{p}`", r.unused.len()));
        }
        return Err(DiffusionError::Corrupt {
            path: name.into(),
            reason: format!("weights do not fit this network ({reason})"),
        });
    }
    Ok(())
}

impl<N: Net> BurnDenoiser<N> {
    fn from_model(model: N, shape: NetShape) -> Self {
        let ema = model.valid();
        let adam_m = zeros_like_module(&model);
        let adam_v = zeros_like_module(&model);
        Self {
            shape,
            model: Some(model),
            ema,
            adam_m,
            adam_v,
            adam_t: 0,
        }
    }

    fn model(&self) -> &N {
        // `model` is only taken inside `train_step`, which always puts it back.
        self.model
            .as_ref()
            .expect("model present outside train_step")
    }

    fn check_batch(&self, b: usize, x: &[f32], k: &[u16], cond: &[f32]) -> Result<()> {
        let s = self.shape;
        if b == 0 || x.len() != b * s.chunk_len() || k.len() != b || cond.len() != b * s.cond_dim {
            return Err(DiffusionError::data(
                "denoiser.batch",
                format!(
                    "x {} / k {} / cond {} values do not fit B={b}, T_p·A={}, C={}",
                    x.len(),
                    k.len(),
                    cond.len(),
                    s.chunk_len(),
                    s.cond_dim
                ),
            ));
        }
        Ok(())
    }

    fn inputs(
        &self,
        b: usize,
        x: &[f32],
        k: &[u16],
        cond: &[f32],
        d: &Device,
    ) -> (Tensor<3>, Tensor<1>, Tensor<2>) {
        let s = self.shape;
        let kf: Vec<f32> = k.iter().map(|&v| v as f32).collect();
        (
            tensor(x, [b, s.horizon, s.action_dim], d),
            tensor(&kf, [b], d),
            tensor(cond, [b, s.cond_dim], d),
        )
    }
}

impl<N: Net> Denoiser for BurnDenoiser<N> {
    fn shape(&self) -> NetShape {
        self.shape
    }

    fn num_params(&self) -> usize {
        self.ema.num_params()
    }

    fn predict_eps(
        &self,
        weights: Weights,
        x: &[f32],
        k: &[u16],
        cond: &[f32],
    ) -> Result<Vec<f32>> {
        let b = k.len();
        self.check_batch(b, x, k, cond)?;
        let (xt, kt, ct) = self.inputs(b, x, k, cond, &infer_device());
        let out = match weights {
            Weights::Ema => self.ema.forward(xt, kt, ct),
            Weights::Online => self.model().valid().forward(xt, kt, ct),
        };
        out.into_data()
            .try_to_vec::<f32>()
            .map_err(|e| DiffusionError::data("denoiser.output", format!("{e:?}")))
    }

    fn train_step(&mut self, batch: &TrainBatch<'_>, hp: &StepHyper) -> Result<StepStats> {
        let b = batch.b;
        self.check_batch(b, batch.x_noisy, batch.k, batch.cond)?;
        if batch.eps.len() != batch.x_noisy.len() || batch.weights.len() != b {
            return Err(DiffusionError::data(
                "train_batch",
                "eps/weights length mismatch",
            ));
        }
        if let Some(w) = batch
            .weights
            .iter()
            .find(|w| !(w.is_finite() && **w >= 0.0))
        {
            return Err(DiffusionError::data(
                "train_batch.weights",
                format!("weight {w} is not finite and ≥ 0"),
            ));
        }
        let wsum: f64 = batch.weights.iter().map(|&w| w as f64).sum();
        let counted = batch.weights.iter().filter(|&&w| w > 0.0).count();
        if wsum == 0.0 {
            return Ok(StepStats {
                loss: 0.0,
                grad_norm: 0.0,
                counted: 0,
            });
        }
        let dev = train_device();
        let s = self.shape;
        let (x, k, cond) = self.inputs(b, batch.x_noisy, batch.k, batch.cond, &dev);
        let target = tensor(batch.eps, [b, s.horizon, s.action_dim], &dev);
        let wn: Vec<f32> = batch
            .weights
            .iter()
            .map(|&w| (w as f64 / wsum) as f32)
            .collect();
        let wn = tensor(&wn, [b], &dev);

        let model = self.model.take().expect("model present");
        let diff = model.forward(x, k, cond) - target;
        let mse: Tensor<1> = diff
            .square()
            .reshape([b, s.chunk_len()])
            .mean_dim(1)
            .reshape([b]);
        let loss = (mse * wn).sum();
        let loss_val = loss.clone().inner().into_scalar::<f32>();
        let step = self.adam_t + 1;
        if !loss_val.is_finite() {
            self.model = Some(model);
            return Err(DiffusionError::NonFinite {
                step,
                what: "loss".into(),
                value: loss_val,
            });
        }
        let mut grads = loss.backward();
        let (g, grad_norm) = take_grads(&model, &mut grads);
        if !grad_norm.is_finite() {
            self.model = Some(model);
            return Err(DiffusionError::NonFinite {
                step,
                what: "gradient norm".into(),
                value: grad_norm,
            });
        }
        let model = fused_step(
            model,
            g,
            &mut self.adam_m,
            &mut self.adam_v,
            Some((&mut self.ema, hp.ema_decay)),
            step,
            grad_norm,
            hp,
        );
        self.model = Some(model);
        self.adam_t = step;
        Ok(StepStats {
            loss: loss_val,
            grad_norm,
            counted,
        })
    }

    fn save_with_metadata(
        &self,
        with_train_state: bool,
        ema_metadata: Option<&str>,
    ) -> Result<Vec<(String, Vec<u8>)>> {
        let ema = module_bytes(&self.ema, "ema", ema_metadata)?;
        let mut out = vec![("ema".to_string(), ema)];
        if with_train_state {
            out.push((
                "model".into(),
                module_bytes(&self.model().valid(), "model", None)?,
            ));
            out.push(("adam_m".into(), module_bytes(&self.adam_m, "adam_m", None)?));
            out.push(("adam_v".into(), module_bytes(&self.adam_v, "adam_v", None)?));
        }
        Ok(out)
    }

    fn load(&mut self, blobs: &[(String, Vec<u8>)], adam_step: u64) -> Result<()> {
        for (name, bytes) in blobs {
            match name.as_str() {
                "ema" => load_module(&mut self.ema, bytes, name)?,
                "adam_m" => load_module(&mut self.adam_m, bytes, name)?,
                "adam_v" => load_module(&mut self.adam_v, bytes, name)?,
                "model" => {
                    let mut m = self.model.take().expect("model present");
                    let r = load_module(&mut m, bytes, name);
                    self.model = Some(m);
                    r?
                }
                other => {
                    return Err(DiffusionError::Corrupt {
                        path: other.into(),
                        reason: "unknown weight blob".into(),
                    });
                }
            }
        }
        self.adam_t = adam_step;
        Ok(())
    }

    fn adam_step(&self) -> u64 {
        self.adam_t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`conv1d_mm`] against burn's conv for every conv shape the U-Net has: output, input
    /// gradient and weight/bias gradients.
    #[test]
    fn matmul_conv_matches_burns_conv() {
        let d = train_device();
        let cases = [
            (6usize, 16usize, 5usize, 1usize, 2usize), // ConvBlock k5 "same"
            (16, 16, 3, 2, 1),                         // stride-2 downsample
            (6, 16, 1, 1, 0),                          // 1×1 residual / final conv
        ];
        for (ci, co, k, st, pad) in cases {
            let conv = with_seeded_init(7, |dv| {
                init_now(
                    Conv1dConfig::new(ci, co, k)
                        .with_stride(st)
                        .with_padding(PaddingConfig1d::Explicit(pad, pad))
                        .init(dv),
                )
            });
            let (b, t) = (CONV_MM_MIN_BATCH + 1, 8usize);
            let xs: Vec<f32> = (0..b * ci * t).map(|i| ((i as f32) * 0.37).sin()).collect();
            let run = |mm: bool| {
                let x = tensor(&xs, [b, ci, t], &d).require_grad();
                let y = if mm {
                    conv1d_mm(&conv, x.clone())
                } else {
                    conv.forward(x.clone())
                };
                let dims = y.dims();
                // A non-uniform upstream gradient, so every output position is weighted.
                let n = dims.iter().product::<usize>();
                let wts: Vec<f32> = (0..n).map(|i| ((i as f32) * 0.91).cos()).collect();
                let loss = (y.clone() * tensor(&wts, dims, &d)).sum();
                let g = loss.backward();
                let v = |t: Tensor<3>| t.inner().into_data().try_to_vec::<f32>().expect("f32");
                let gx = x.grad(&g).expect("dx").into_data().try_to_vec::<f32>();
                let gw = conv.weight.val().grad(&g).expect("dw").into_data();
                let gb = conv
                    .bias
                    .as_ref()
                    .expect("bias")
                    .val()
                    .grad(&g)
                    .expect("db");
                (
                    dims,
                    v(y),
                    gx.expect("f32"),
                    gw.try_to_vec::<f32>().expect("f32"),
                    gb.into_data().try_to_vec::<f32>().expect("f32"),
                )
            };
            let (a, bref) = (run(true), run(false));
            assert_eq!(
                a.0, bref.0,
                "output shape, case {ci}->{co} k{k} s{st} p{pad}"
            );
            let close = |x: &[f32], y: &[f32], what: &str| {
                assert_eq!(x.len(), y.len(), "{what} length");
                for (i, (p, q)) in x.iter().zip(y).enumerate() {
                    assert!(
                        (p - q).abs() <= 1e-4 * (1.0 + q.abs()),
                        "{what}[{i}] {p} vs {q}, case {ci}->{co} k{k} s{st} p{pad}"
                    );
                }
            };
            close(&a.1, &bref.1, "y");
            close(&a.2, &bref.2, "dx");
            close(&a.3, &bref.3, "dw");
            close(&a.4, &bref.4, "db");
        }
    }

    /// Values and gradients of [`mish`] against burn's `x·tanh(softplus(x))`, over the range a
    /// pre-activation reaches and the saturated tails.
    #[test]
    fn fast_mish_matches_burns_mish() {
        let d = train_device();
        let xs: Vec<f32> = (-400..=400)
            .map(|i| i as f32 * 0.025)
            .chain([-90.0, -30.0, -17.0, 17.0, 30.0, 90.0, 1e4])
            .collect();
        let n = xs.len();
        let run = |f: &dyn Fn(Tensor<1>) -> Tensor<1>| {
            let x = tensor(&xs, [n], &d).require_grad();
            let y = f(x.clone());
            let yv = y
                .clone()
                .inner()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32");
            let g = y.sum().backward();
            let gv = x.grad(&g).expect("grad").into_data().try_to_vec::<f32>();
            (yv, gv.expect("f32"))
        };
        let (y_fast, g_fast) = run(&|x| mish(x));
        let (y_ref, g_ref) = run(&|x| burn::tensor::activation::mish(x));
        for i in 0..n {
            let x = xs[i];
            // |y| ≤ |x| and both forms round near x ≈ 0 differently: an absolute bound
            // scaled by |x|, plus a floor for the cancellation in `2/(1 + u²) − 1`.
            let tol = 2e-6 * x.abs().max(1.0);
            assert!(
                (y_fast[i] - y_ref[i]).abs() <= tol,
                "mish({x}) = {} vs {}",
                y_fast[i],
                y_ref[i]
            );
            assert!(
                (g_fast[i] - g_ref[i]).abs() <= 1e-5,
                "mish'({x}) = {} vs {}",
                g_fast[i],
                g_ref[i]
            );
            assert!(y_fast[i].is_finite() && g_fast[i].is_finite());
        }
    }
}
