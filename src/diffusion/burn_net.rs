//! The burn 0.22 (flex backend) implementation of [`Denoiser`]: the ConditionalUnet1D, the
//! residual MLP, and the optimizer machinery burn lacks (global grad-norm clip, EMA) plus a
//! hand-written AdamW whose moments are modules, so they round-trip through safetensors with
//! the weights and a resumed run is bit-identical.
//!
//! Network I/O: `x: [B, T_p, A]`, `k: [B]` (float-cast step), `cond: [B, C]` → `ε̂: [B, T_p, A]`.
//! The U-Net works in `[B, C, T]` inside (notes/diffusion_policy.md §1).

use std::collections::HashMap;
use std::sync::Mutex;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{
    GroupNorm, GroupNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig1d,
};
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::activation::mish;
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
        mish(self.gn.forward(self.conv.forward(x)))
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
        let h = self.b1.forward(x.clone());
        let b = c.dims()[0];
        let e: Tensor<3> = self.cond.forward(mish(c)).reshape([b, 2 * self.out, 1]);
        let scale = e.clone().narrow(1, 0, self.out);
        let bias = e.narrow(1, self.out, self.out);
        let h = self.b2.forward(h * scale + bias);
        match &self.res {
            Some(r) => h + r.forward(x),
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
        let g = Tensor::cat(vec![se, cond], 1);
        let mut x = x.swap_dims(1, 2); // [B, A, T]
        let mut skips = Vec::with_capacity(self.down.len());
        for l in &self.down {
            x = l.r1.forward(x, g.clone());
            x = l.r2.forward(x, g.clone());
            skips.push(x.clone());
            if let Some(ds) = &l.down {
                x = ds.forward(x);
            }
        }
        for m in &self.mid {
            x = m.forward(x, g.clone());
        }
        for l in &self.up {
            // The pops skip the top-level skip, which the reference never consumes.
            if let Some(s) = skips.pop() {
                x = Tensor::cat(vec![x, s], 1);
            }
            x = l.r1.forward(x, g.clone());
            x = l.r2.forward(x, g.clone());
            if let Some(us) = &l.up {
                x = us.forward(x);
            }
        }
        self.final_conv
            .forward(self.final_block.forward(x))
            .swap_dims(1, 2)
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
    fn forward(&self, h: Tensor<2>, c: Tensor<2>) -> Tensor<2> {
        let y = mish(self.n1.forward(self.l1.forward(h.clone())));
        let e = self.film.forward(mish(c));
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
        for blk in &self.blocks {
            h = blk.forward(h, c.clone());
        }
        self.out
            .forward(mish(h))
            .reshape([b, self.horizon, self.action_dim])
    }
}

// ---------------------------------------------------------------- optimizer plumbing

/// Flattened parameter values by id.
struct Collect(HashMap<ParamId, Tensor<1>>);
impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        let t = p.val().inner();
        let n = t.shape().num_elements();
        self.0.insert(p.id, t.reshape([n]));
    }
}

fn collect<M: Module>(m: &M) -> HashMap<ParamId, Tensor<1>> {
    let mut c = Collect(HashMap::new());
    m.visit(&mut c);
    c.0
}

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

/// Σ‖g‖² over all parameters, summed on the host in f64 in visit order. burn-flex's full
/// `sum()` splits tensors above 64K elements into rayon chunks whose combination order depends
/// on work stealing, which would make the clip factor, and so the weights, vary run to run.
struct SqNorm<'a> {
    grads: &'a Gradients,
    acc: f64,
    failed: bool,
}
impl ModuleVisitor for SqNorm<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        if let Some(g) = p.val().grad(self.grads) {
            match g.into_data().try_to_vec::<f32>() {
                Ok(v) => self.acc += v.iter().map(|&x| x as f64 * x as f64).sum::<f64>(),
                Err(_) => self.failed = true,
            }
        }
    }
}

/// Decoupled AdamW (PyTorch semantics) with the gradient pre-scaled by the global clip factor.
struct AdamW<'a> {
    grads: &'a mut Gradients,
    m: HashMap<ParamId, Tensor<1>>,
    v: HashMap<ParamId, Tensor<1>>,
    clip: f32,
    lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
    wd: f64,
    bc1: f64,
    bc2_sqrt: f64,
}

impl ModuleMapper for AdamW<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let Some(g) = tensor.grad_remove(self.grads) else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let p = tensor.inner();
        let shape = p.shape();
        let n = shape.num_elements();
        let mut g = g.reshape([n]);
        if self.clip < 1.0 {
            g = g.mul_scalar(self.clip);
        }
        let (Some(m), Some(v)) = (self.m.remove(&id), self.v.remove(&id)) else {
            // Moments are clones of the model, so every parameter has them.
            unreachable!("AdamW moments missing for a parameter");
        };
        let m = m.mul_scalar(self.b1) + g.clone().mul_scalar(1.0 - self.b1);
        let v = v.mul_scalar(self.b2) + g.square().mul_scalar(1.0 - self.b2);
        let denom = v
            .clone()
            .sqrt()
            .div_scalar(self.bc2_sqrt)
            .add_scalar(self.eps);
        let p = p.reshape([n]).mul_scalar(1.0 - self.lr * self.wd)
            - (m.clone() / denom).mul_scalar(self.lr / self.bc1);
        self.m.insert(id, m);
        self.v.insert(id, v);
        let p = Tensor::from_inner(p.reshape(shape)).require_grad();
        Param::from_mapped_value(id, p, mapper)
    }
}

/// Global L2 norm of the gradients of `model`'s parameters (NaN if one cannot be read), summed
/// on the host in a fixed order (see [`SqNorm`]).
pub(crate) fn grad_norm<M: Module>(model: &M, grads: &Gradients) -> f32 {
    let mut sq = SqNorm {
        grads,
        acc: 0.0,
        failed: false,
    };
    model.visit(&mut sq);
    if sq.failed {
        f32::NAN
    } else {
        sq.acc.sqrt() as f32
    }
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
    // torch.nn.utils.clip_grad_norm_: scale by max/(norm + 1e-6) when that is < 1.
    let clip = hp
        .clip_norm
        .map(|c| (c / (grad_norm + 1e-6)).min(1.0))
        .unwrap_or(1.0);
    let t = step as i32;
    let mut opt = AdamW {
        grads,
        m: collect(adam_m),
        v: collect(adam_v),
        clip,
        lr: hp.lr,
        b1: hp.betas.0,
        b2: hp.betas.1,
        eps: hp.eps,
        wd: hp.weight_decay,
        bc1: 1.0 - hp.betas.0.powi(t),
        bc2_sqrt: (1.0 - hp.betas.1.powi(t)).sqrt(),
    };
    let model = model.map(&mut opt);
    let (mut new_m, mut new_v) = (opt.m, opt.v);
    *adam_m = std::mem::replace(adam_m, model.valid())
        .map(&mut Replace(|id, old| new_m.remove(&id).unwrap_or(old)));
    *adam_v = std::mem::replace(adam_v, model.valid())
        .map(&mut Replace(|id, old| new_v.remove(&id).unwrap_or(old)));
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

fn module_bytes<M: Module>(m: &M, name: &str) -> Result<Vec<u8>> {
    // burn's default metadata is a HashMap, whose order is random per instance: with it,
    // identical weights serialize to different bytes. One key keeps files reproducible.
    let mut st = SafetensorsStore::from_bytes(None)
        .clear_metadata()
        .metadata("producer", "xdiffusion");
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
        let grad_norm = grad_norm(&model, &grads);
        if !grad_norm.is_finite() {
            self.model = Some(model);
            return Err(DiffusionError::NonFinite {
                step,
                what: "gradient norm".into(),
                value: grad_norm,
            });
        }
        let model = adamw_apply(
            model,
            &mut grads,
            &mut self.adam_m,
            &mut self.adam_v,
            step,
            grad_norm,
            hp,
        );
        let params = collect(&model);
        let d = hp.ema_decay;
        self.ema =
            std::mem::replace(&mut self.ema, model.valid()).map(&mut Replace(|id, e| match params
                .get(&id)
            {
                Some(p) => e.mul_scalar(d) + p.clone().mul_scalar(1.0 - d),
                None => e,
            }));
        self.model = Some(model);
        self.adam_t = step;
        Ok(StepStats {
            loss: loss_val,
            grad_norm,
            counted,
        })
    }

    fn save(&self, with_train_state: bool) -> Result<Vec<(String, Vec<u8>)>> {
        let mut out = vec![("ema".to_string(), module_bytes(&self.ema, "ema")?)];
        if with_train_state {
            out.push((
                "model".into(),
                module_bytes(&self.model().valid(), "model")?,
            ));
            out.push(("adam_m".into(), module_bytes(&self.adam_m, "adam_m")?));
            out.push(("adam_v".into(), module_bytes(&self.adam_v, "adam_v")?));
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
