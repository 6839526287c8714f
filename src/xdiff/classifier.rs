//! The noise-level classifier c_φ(k, A^k, s) → P(robot) (docs/design.md §9).
//!
//! Shapes (host buffers, row-major `f32`, everything in normalized units):
//! - `k: [B]`, integer noise step in `0..K`;
//! - `x_k: [B, T_p·A]`, the normalized chunk noised to step k;
//! - `obs: [B, T_o·S]`, the normalized observation stack (also noised to step k when
//!   [`ClassifierConfig::noise_state`] is set, see [`Classifier::p_grid`]);
//! - output `[B]`: P(robot) = σ(logit).
//!
//! Robot is label 1, human label 0. Training uses BCE on the logit with every batch half
//! robot, half human and k uniform, so the classifier is calibrated for equal priors: for a
//! sample it cannot place, P(robot) → 0.5 (which is why k* uses τ = 0.5 − ε).

use std::collections::BTreeSet;
use std::time::Instant;

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig1d};
use burn::prelude::*;
use burn::tensor::activation::{mish, relu, sigmoid};
use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::motion::{PlanarMotion, WindowFrames};
use crate::diffusion::burn_net::{
    ResBlock, adamw_apply, grad_norm, infer_device, init_now, sinusoidal, tensor, train_device,
    with_seeded_init, zeros_like_module,
};
use crate::diffusion::denoiser::StepHyper;
use crate::diffusion::train::stream;
use crate::diffusion::{DiffusionError, NoiseSchedule, ObsActNormalizer, Window};
use crate::policy_data::{HUMAN_TAG, ROBOT_TAG};

/// Everything that can go wrong in the X-Diffusion classifier and k*. Messages name the knob or
/// field.
#[derive(Debug, thiserror::Error)]
pub enum XdiffError {
    /// A configuration value is out of range.
    #[error("invalid config `{field}`: {reason}")]
    Config { field: String, reason: String },
    /// Input windows have the wrong shape or contents.
    #[error("invalid data `{field}`: {reason}")]
    Data { field: String, reason: String },
    /// One embodiment is missing, so there is nothing to tell apart.
    #[error(
        "no {which} windows (tag {tag}) in `{field}`: the classifier needs both robot and human data"
    )]
    MissingEmbodiment {
        which: &'static str,
        tag: u32,
        field: String,
    },
    /// The loss or gradient stopped being finite.
    #[error("classifier training diverged at step {step}: {what} = {value} is not finite")]
    NonFinite { step: u64, what: String, value: f32 },
    /// An error from the diffusion core (schedules, tensors).
    #[error(transparent)]
    Diffusion(#[from] DiffusionError),
}

impl XdiffError {
    pub(crate) fn config(field: &str, reason: impl Into<String>) -> Self {
        Self::Config {
            field: field.into(),
            reason: reason.into(),
        }
    }
    pub(crate) fn data(field: &str, reason: impl Into<String>) -> Self {
        Self::Data {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Result alias for this module.
pub type Result<T, E = XdiffError> = std::result::Result<T, E>;

/// The classifier network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClassifierArch {
    /// Residual MLP over `[x_k, step emb, obs]` with FiLM from `[step emb, obs]` in every block.
    Mlp {
        /// Hidden width of every block.
        hidden: usize,
        /// Residual blocks.
        blocks: usize,
    },
    /// The down half of a ConditionalUnet1D (two FiLM residual blocks per level, stride-2 conv
    /// between levels), global-average-pooled over time, then a linear logit — the layout of
    /// third-party X-Diffusion code, sized for CPU.
    UnetDown {
        /// Channels per level, each a multiple of 8 (GroupNorm(8)); T_p must be divisible by
        /// 2^(levels − 1).
        down_dims: Vec<usize>,
        /// Conv kernel size (odd).
        kernel: usize,
    },
}

/// The default [`ClassifierConfig::shift_m`] (m): the widest span of the tasks' start
/// randomization (bottle-upright's 30 cm in y, `scenes/*.toml`), so that a shifted robot start
/// can reach any start. Chosen on validation data seeds against 0, 0.1 and 0.2
/// (docs/experiments/instrument.md, "Session 18").
pub const SHIFT_M: f32 = 0.3;

/// The default [`ClassifierConfig::turn_deg`] (°). Chosen on validation data seeds
/// (docs/experiments/instrument.md, "Session 19").
pub const TURN_DEG: f32 = 0.0;

/// The default [`ClassifierConfig::keypoints`]. Chosen on validation data seeds
/// (docs/experiments/instrument.md, "Session 19").
pub const KEYPOINTS: bool = true;

/// Every knob of a classifier run. Missing fields deserialize to [`Self::quick`]'s values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClassifierConfig {
    /// Network and size. Default: MLP 128 wide, 2 blocks. Measured against `unet_down`
    /// [32, 64, 128] on the kstar tests' shifted set (offset 0.1, 1500 steps at batch 256):
    /// the same held-out accuracy curve (mean over k 0.618 vs 0.614) and median k* (66 vs 65
    /// at τ = 0.45), but 13 s vs 586 s to train and 5.6 s vs 252 s for 640 k k*-curve rows.
    pub arch: ClassifierArch,
    /// Sinusoidal step-embedding width (even, ≥ 4).
    pub step_embed_dim: usize,
    /// Optimizer steps. 1500 at batch 256 trains the default MLP in 10–13 s (115–160 steps/s,
    /// one thread, on a loaded 2-core machine).
    pub steps: u64,
    /// Batch size B, even: every batch holds B/2 robot and B/2 human windows (drawn with
    /// replacement, since robot data is typically 20× smaller).
    pub batch_size: usize,
    /// Peak learning rate of Adam (linear warm-up over the first 5 % of steps, then cosine to 0).
    pub lr: f64,
    /// Seed of the weights, the batches, k and the noise.
    pub seed: u64,
    /// Noise the normalized observation stack with the same k as the chunk. Remedy for the
    /// docs/design.md §9 pitfall (a state that gives the embodiment away makes k* "never" for
    /// everyone); third-party code of the method does it. On by default.
    pub noise_state: bool,
    /// Share of episodes (per embodiment, chosen evenly by episode index) held out of training
    /// to measure `accuracy_by_k`. 0 disables the curve and trains on everything. In [0, 0.5].
    pub heldout_share: f64,
    /// Noise draws M per (window, k) for the held-out accuracy curve.
    pub eval_draws: usize,
    /// At most this many held-out windows per embodiment enter the accuracy curve (evenly
    /// spaced), which bounds its cost at `2 · eval_windows · K · eval_draws` forward rows.
    pub eval_windows: usize,
    /// Every this many steps (and before the first), measure the balanced BCE on held-out
    /// episodes (4 fixed (k, noise) draws per held-out window) and keep the weights where it is
    /// lowest: early stopping. 0 = keep the last weights. Ignored when nothing is held out.
    ///
    /// Why: with few robot demos the classifier memorizes the robot windows, so *any* unseen
    /// chunk, even one from the robot distribution, leans human and k* is pushed up
    /// (measured on the kstar tests' same-distribution set: 36 % of humans admitted at k = 0
    /// after 1500 steps without it).
    pub select_every: u64,
    /// Half-width r (m) of the planar shift augmentation: every training sample's scene moves
    /// by one uniform (dx, dy) ∈ [−r, r]², so that a few robot demos do not teach the
    /// classifier where they were (see `motion.rs`). 0 disables it; > 0 needs windows in the
    /// unified state layout.
    pub shift_m: f32,
    /// Half-width φ (°) of the turn augmentation: every training sample's scene turns by one
    /// uniform θ ∈ [−φ, φ] about the vertical through its grasp point, so that a few robot
    /// demos do not teach the classifier which way their scenes faced (see `motion.rs`). 0
    /// disables it; > 0 needs the unified layout, as `shift_m` does. At most 180.
    pub turn_deg: f32,
    /// Condition on the task keypoints (the state after the proprio). When false, the method
    /// cuts every state frame to its proprio before the classifier sees it, so the classifier
    /// reads c(k, A^k, proprio): the body's own motion, not the scene it happened in.
    pub keypoints: bool,
    /// The frames the windows are in (which dims are points, which vectors). Not a knob: the
    /// method sets it from its trainer.
    #[serde(skip)]
    pub frames: WindowFrames,
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        Self::quick()
    }
}

impl ClassifierConfig {
    /// The quick default: MLP 128 × 2, 1500 steps at batch 256, lr 1e-3.
    pub fn quick() -> Self {
        Self {
            arch: ClassifierArch::Mlp {
                hidden: 128,
                blocks: 2,
            },
            step_embed_dim: 64,
            steps: 1500,
            batch_size: 256,
            lr: 1e-3,
            seed: 0,
            noise_state: true,
            heldout_share: 0.2,
            eval_draws: 4,
            eval_windows: 512,
            select_every: 100,
            shift_m: SHIFT_M,
            turn_deg: TURN_DEG,
            keypoints: KEYPOINTS,
            frames: WindowFrames::default(),
        }
    }

    /// Range checks, naming the field. `horizon` is T_p (the U-Net halves it per level).
    pub fn validate(&self, horizon: usize) -> Result<()> {
        let bad = |f: &str, r: String| Err(XdiffError::config(f, r));
        match &self.arch {
            ClassifierArch::Mlp { hidden, blocks } => {
                if *hidden == 0 || *blocks == 0 {
                    return bad(
                        "classifier.arch.mlp",
                        format!("hidden and blocks must be ≥ 1, got {hidden} / {blocks}"),
                    );
                }
            }
            ClassifierArch::UnetDown { down_dims, kernel } => {
                if down_dims.is_empty() || down_dims.iter().any(|&d| d == 0 || d % 8 != 0) {
                    return bad(
                        "classifier.arch.unet_down.down_dims",
                        format!("need ≥ 1 level, each a positive multiple of 8, got {down_dims:?}"),
                    );
                }
                let div = 1usize << (down_dims.len() - 1);
                if !horizon.is_multiple_of(div) {
                    return bad(
                        "classifier.arch.unet_down.down_dims",
                        format!(
                            "{} levels need T_p divisible by {div}, got T_p = {horizon}",
                            down_dims.len()
                        ),
                    );
                }
                if kernel % 2 == 0 {
                    return bad(
                        "classifier.arch.unet_down.kernel",
                        format!("must be odd, got {kernel}"),
                    );
                }
            }
        }
        if self.step_embed_dim < 4 || !self.step_embed_dim.is_multiple_of(2) {
            return bad(
                "classifier.step_embed_dim",
                format!("must be even and ≥ 4, got {}", self.step_embed_dim),
            );
        }
        if self.steps == 0 {
            return bad("classifier.steps", "must be ≥ 1".into());
        }
        if self.batch_size < 2 || !self.batch_size.is_multiple_of(2) {
            return bad(
                "classifier.batch_size",
                format!(
                    "must be even and ≥ 2 (half robot, half human), got {}",
                    self.batch_size
                ),
            );
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad(
                "classifier.lr",
                format!("must be positive, got {}", self.lr),
            );
        }
        if !(0.0..=0.5).contains(&self.heldout_share) {
            return bad(
                "classifier.heldout_share",
                format!("must be in [0, 0.5], got {}", self.heldout_share),
            );
        }
        if !(self.shift_m.is_finite() && self.shift_m >= 0.0) {
            return bad(
                "classifier.shift_m",
                format!("must be ≥ 0 m, got {}", self.shift_m),
            );
        }
        if !(0.0..=180.0).contains(&self.turn_deg) {
            return bad(
                "classifier.turn_deg",
                format!("must be in [0, 180]°, got {}", self.turn_deg),
            );
        }
        if self.eval_draws == 0 || self.eval_windows == 0 {
            return bad("classifier.eval_draws/eval_windows", "must be ≥ 1".into());
        }
        Ok(())
    }

    /// LR at `step` (0-based).
    fn lr_at(&self, step: u64) -> f64 {
        let warm = (self.steps / 20).max(1);
        if step < warm {
            return self.lr * (step + 1) as f64 / warm as f64;
        }
        let p = (step - warm) as f64 / (self.steps - warm).max(1) as f64;
        self.lr * 0.5 * (1.0 + (std::f64::consts::PI * p).cos())
    }
}

/// Adam as in the third-party code (β = 0.9/0.999, no weight decay), gradient clip 5.
const ADAM: StepHyper = StepHyper {
    lr: 0.0,
    betas: (0.9, 0.999),
    eps: 1e-8,
    weight_decay: 0.0,
    clip_norm: Some(5.0),
    ema_decay: 0.0,
};

/// Summary of one classifier run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ClassifierReport {
    /// Mean BCE over the last 10 % of steps (one batch is too noisy to report alone).
    pub final_loss: f64,
    /// BCE per step.
    pub losses: Vec<f32>,
    /// Optimizer steps taken.
    pub steps: u64,
    /// Training wall time (excludes the accuracy curve).
    pub train_s: f64,
    /// `steps / train_s`.
    pub steps_per_s: f64,
    /// Wall time of the held-out accuracy curve.
    pub eval_s: f64,
    /// `[K]`: balanced accuracy (mean of robot and human recall at P = 0.5) on held-out
    /// episodes at each k, averaged over `eval_draws` noise draws. Empty if nothing is held out.
    pub accuracy_by_k: Vec<f64>,
    /// Trainable parameters.
    pub params: usize,
    /// `(step, balanced held-out BCE)` at every selection point (empty without selection).
    pub heldout_bce: Vec<(u64, f64)>,
    /// Optimizer steps behind the kept weights (= `steps` without selection).
    pub selected_step: u64,
    /// Windows trained on, robot / human.
    pub train_windows: [usize; 2],
    /// Held-out windows in the accuracy curve, robot / human.
    pub heldout_windows: [usize; 2],
}

/// What one [`Classifier::fit`] did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FitReport {
    /// Mean BCE over the last 10 % of steps.
    pub final_loss: f64,
    /// BCE per step.
    pub losses: Vec<f32>,
    /// Training wall time (s).
    pub train_s: f64,
    /// `(step, balanced BCE on the selection windows)` at every selection point.
    pub heldout_bce: Vec<(u64, f64)>,
    /// Optimizer steps behind the kept weights.
    pub selected_step: u64,
    /// Windows trained on, robot / human.
    pub train_windows: [usize; 2],
    /// Balanced accuracy at k = 0 of the *last* weights on (up to 512 per embodiment of) their
    /// own training windows: whether the network could fit its data at all. A classifier that
    /// cannot has failed; one that fits its training windows but not held-out ones has found
    /// the embodiments indistinguishable.
    pub fit_accuracy: f64,
    /// Windows behind `fit_accuracy`, robot / human.
    pub fit_windows: [usize; 2],
}

/// Both embodiments are present.
fn check_both<'a>(windows: impl Iterator<Item = &'a Window> + Clone) -> Result<()> {
    for (tag, which) in [(ROBOT_TAG, "robot"), (HUMAN_TAG, "human")] {
        if !windows.clone().any(|w| w.tag == tag) {
            return Err(XdiffError::MissingEmbodiment {
                which,
                tag,
                field: "windows".into(),
            });
        }
    }
    Ok(())
}

/// Every tag is robot or human.
fn check_tags<'a>(windows: impl Iterator<Item = &'a Window>, field: &str) -> Result<()> {
    match windows
        .enumerate()
        .find(|(_, w)| w.tag != ROBOT_TAG && w.tag != HUMAN_TAG)
    {
        Some((i, w)) => Err(XdiffError::data(
            &format!("{field}[{i}].tag"),
            format!(
                "tag {} is neither robot ({ROBOT_TAG}) nor human ({HUMAN_TAG})",
                w.tag
            ),
        )),
        None => Ok(()),
    }
}

// ---------------------------------------------------------------- networks

/// Step embedding `[B, dsed]` by lookup: the sinusoid and its MLP run on the K distinct steps
/// only, then rows are gathered by `k` (`[B]`, integral floats). Per-row, the Mish alone cost
/// more than the rest of the MLP classifier (burn-flex: ≈ 29 ns per element, measured).
fn step_lookup(
    step1: &Linear,
    step2: &Linear,
    k: Tensor<1>,
    dim: usize,
    k_steps: usize,
) -> Tensor<2> {
    let all = Tensor::<1, Int>::arange(0..k_steps as i64, &k.device()).float();
    let table = step2.forward(mish(step1.forward(sinusoidal(all, dim))));
    table.select(0, k.int())
}

/// A classifier network: `x: [B, T_p, A]`, `k: [B]`, `cond: [B, C]` → logits `[B]`.
trait ClsNet: Module + Clone + std::fmt::Debug + Send + Sync + 'static {
    fn logits(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<1>;
}

/// The logit layer, zero-initialized: the untrained classifier says exactly P = 0.5
/// everywhere, so held-out selection (`select_every`) falls back to "cannot tell" rather than to
/// a random initial function when no trained weights beat chance on held-out episodes.
fn zero_head(i: usize, d: &Device) -> Linear {
    LinearConfig::new(i, 1)
        .with_initializer(Initializer::Zeros)
        .init(d)
}

/// `h + W2(FiLM(ReLU(LN(W1 h))))`, FiLM as `(1 + scale)·y + bias`. ReLU, not the denoiser's
/// Mish: the same classifier runs samples × K × M times for k*, and Mish costs ≈ 100× a ReLU
/// on burn-flex (7.7–11 ms vs 0.06 ms on `[4096, 64]`, measured).
#[derive(Module, Debug)]
struct MlpBlock {
    l1: Linear,
    n1: LayerNorm,
    film: Linear,
    l2: Linear,
    hidden: usize,
}

/// Residual MLP classifier over `[x_k (T_p·A), step emb, obs]`.
#[derive(Module, Debug)]
struct MlpCls {
    step1: Linear,
    step2: Linear,
    inp: Linear,
    blocks: Vec<MlpBlock>,
    out: Linear,
    step_dim: usize,
    k_steps: usize,
}

impl MlpCls {
    fn new(
        hidden: usize,
        blocks: usize,
        dsed: usize,
        s: &Shape3,
        k_steps: usize,
        d: &Device,
    ) -> Self {
        let cd = dsed + s.cond_dim;
        let h = hidden;
        Self {
            step1: LinearConfig::new(dsed, dsed * 2).init(d),
            step2: LinearConfig::new(dsed * 2, dsed).init(d),
            inp: LinearConfig::new(s.chunk_len() + cd, h).init(d),
            blocks: (0..blocks)
                .map(|_| MlpBlock {
                    l1: LinearConfig::new(h, h).init(d),
                    n1: LayerNormConfig::new(h).init(d),
                    film: LinearConfig::new(cd, 2 * h).init(d),
                    l2: LinearConfig::new(h, h).init(d),
                    hidden: h,
                })
                .collect(),
            out: zero_head(h, d),
            step_dim: dsed,
            k_steps,
        }
    }
}

impl ClsNet for MlpCls {
    fn logits(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<1> {
        let [b, t, a] = x.dims();
        let se = step_lookup(&self.step1, &self.step2, k, self.step_dim, self.k_steps);
        let c = Tensor::cat(vec![se, cond], 1);
        let mut h = self
            .inp
            .forward(Tensor::cat(vec![x.reshape([b, t * a]), c.clone()], 1));
        for blk in &self.blocks {
            let y = relu(blk.n1.forward(blk.l1.forward(h.clone())));
            let e = blk.film.forward(relu(c.clone()));
            let scale = e.clone().narrow(1, 0, blk.hidden);
            let bias = e.narrow(1, blk.hidden, blk.hidden);
            h = h + blk.l2.forward(y.clone() * scale + y + bias);
        }
        self.out.forward(relu(h)).reshape([b])
    }
}

#[derive(Module, Debug)]
struct DownLevel {
    r1: ResBlock,
    r2: ResBlock,
    down: Option<Conv1d>,
}

/// The down half of the ConditionalUnet1D with a pooled linear logit.
#[derive(Module, Debug)]
struct UnetDownCls {
    step1: Linear,
    step2: Linear,
    levels: Vec<DownLevel>,
    head: Linear,
    step_dim: usize,
    k_steps: usize,
}

impl UnetDownCls {
    fn new(
        down_dims: &[usize],
        kernel: usize,
        dsed: usize,
        s: &Shape3,
        k_steps: usize,
        d: &Device,
    ) -> Self {
        let cd = dsed + s.cond_dim;
        let mut chans = vec![s.action_dim];
        chans.extend_from_slice(down_dims);
        let n = down_dims.len();
        let levels = chans
            .windows(2)
            .enumerate()
            .map(|(i, w)| DownLevel {
                r1: ResBlock::new(w[0], w[1], cd, kernel, d),
                r2: ResBlock::new(w[1], w[1], cd, kernel, d),
                down: (i + 1 < n).then(|| {
                    Conv1dConfig::new(w[1], w[1], 3)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(1, 1))
                        .init(d)
                }),
            })
            .collect();
        Self {
            step1: LinearConfig::new(dsed, dsed * 4).init(d),
            step2: LinearConfig::new(dsed * 4, dsed).init(d),
            levels,
            head: zero_head(down_dims[n - 1], d),
            step_dim: dsed,
            k_steps,
        }
    }
}

impl ClsNet for UnetDownCls {
    fn logits(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<1> {
        let b = x.dims()[0];
        let se = step_lookup(&self.step1, &self.step2, k, self.step_dim, self.k_steps);
        let g = Tensor::cat(vec![se, cond], 1);
        let mut h = x.swap_dims(1, 2); // [B, A, T]
        for l in &self.levels {
            h = l.r1.forward(h, g.clone());
            h = l.r2.forward(h, g.clone());
            if let Some(ds) = &l.down {
                h = ds.forward(h);
            }
        }
        let c = h.dims()[1];
        let pooled: Tensor<2> = h.mean_dim(2).reshape([b, c]); // [B, C]
        self.head.forward(pooled).reshape([b])
    }
}

/// The trained network, on the inference device.
#[derive(Clone, Debug)]
enum Net {
    Mlp(MlpCls),
    UnetDown(UnetDownCls),
}

impl Net {
    fn logits(&self, x: Tensor<3>, k: Tensor<1>, cond: Tensor<2>) -> Tensor<1> {
        match self {
            Self::Mlp(n) => n.logits(x, k, cond),
            Self::UnetDown(n) => n.logits(x, k, cond),
        }
    }
    fn num_params(&self) -> usize {
        match self {
            Self::Mlp(n) => n.num_params(),
            Self::UnetDown(n) => n.num_params(),
        }
    }
}

// ---------------------------------------------------------------- data

/// The shape contract: T_p, A and C = T_o·S.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shape3 {
    /// T_p.
    pub horizon: usize,
    /// A.
    pub action_dim: usize,
    /// T_o · S.
    pub cond_dim: usize,
}

impl Shape3 {
    /// `T_p · A`.
    pub fn chunk_len(&self) -> usize {
        self.horizon * self.action_dim
    }
}

/// Windows normalized once: `obs: [N, C]`, `act: [N, T_p·A]`.
pub(crate) struct Normalized {
    pub(crate) obs: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) n: usize,
}

impl Normalized {
    /// Window `i`'s chunk.
    pub(crate) fn act(&self, i: usize) -> &[f32] {
        let nc = self.act.len() / self.n;
        &self.act[i * nc..(i + 1) * nc]
    }

    /// Window `i`'s observation stack.
    pub(crate) fn obs(&self, i: usize) -> &[f32] {
        let no = self.obs.len() / self.n;
        &self.obs[i * no..(i + 1) * no]
    }
}

/// Checks every window against the normalizer and returns the shape. `field` names the input.
pub(crate) fn window_shape(
    windows: &[&Window],
    norm: &ObsActNormalizer,
    field: &str,
) -> Result<Shape3> {
    let (s, a) = (norm.obs.dim(), norm.action.dim());
    let first = windows
        .first()
        .ok_or_else(|| XdiffError::data(field, "no windows"))?;
    let (c, n) = (first.obs.len(), first.actions.len());
    if s == 0 || a == 0 || c == 0 || n == 0 || c % s != 0 || n % a != 0 {
        return Err(XdiffError::data(
            &format!("{field}[0]"),
            format!(
                "obs {c} / actions {n} values are not whole frames of S = {s} / A = {a} (the normalizer's dims)"
            ),
        ));
    }
    for (i, w) in windows.iter().enumerate() {
        if w.obs.len() != c || w.actions.len() != n {
            return Err(XdiffError::data(
                &format!("{field}[{i}]"),
                format!(
                    "obs {} / actions {} values, expected {c} / {n} like window 0",
                    w.obs.len(),
                    w.actions.len()
                ),
            ));
        }
        if let Some(v) = w.obs.iter().chain(&w.actions).find(|v| !v.is_finite()) {
            return Err(XdiffError::data(
                &format!("{field}[{i}]"),
                format!("value {v} is not finite"),
            ));
        }
    }
    Ok(Shape3 {
        horizon: n / a,
        action_dim: a,
        cond_dim: c,
    })
}

pub(crate) fn normalize(windows: &[&Window], norm: &ObsActNormalizer) -> Normalized {
    let mut obs = Vec::new();
    let mut act = Vec::new();
    for w in windows {
        let (o0, a0) = (obs.len(), act.len());
        obs.extend_from_slice(&w.obs);
        act.extend_from_slice(&w.actions);
        norm.obs.normalize(&mut obs[o0..]);
        norm.action.normalize(&mut act[a0..]);
    }
    Normalized {
        obs,
        act,
        n: windows.len(),
    }
}

/// Episodes held out per tag: `n_hold = round(n · share)`, clamped to `[1, n − 1]` when
/// `share > 0`, spread evenly over the sorted episode indices.
fn heldout_episodes(windows: &[Window], share: f64) -> Result<BTreeSet<(u32, usize)>> {
    let mut out = BTreeSet::new();
    if share == 0.0 {
        return Ok(out);
    }
    for (tag, name) in [(ROBOT_TAG, "robot"), (HUMAN_TAG, "human")] {
        let eps: Vec<usize> = windows
            .iter()
            .filter(|w| w.tag == tag)
            .map(|w| w.episode)
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let n = eps.len();
        if n < 2 {
            return Err(XdiffError::config(
                "classifier.heldout_share",
                format!(
                    "{name} data has {n} episode(s); holding one out for the accuracy curve needs ≥ 2 (or set heldout_share = 0)"
                ),
            ));
        }
        let hold = ((n as f64 * share).round() as usize).clamp(1, n - 1);
        for (p, &e) in eps.iter().enumerate() {
            if (p + 1) * hold / n > p * hold / n {
                out.insert((tag, e));
            }
        }
    }
    Ok(out)
}

/// At most `max` items, evenly spaced, in order.
fn spread<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max {
        return v.to_vec();
    }
    (0..max).map(|i| v[i * v.len() / max]).collect()
}

/// Runs `f(w)` for `w` in `0..n` on `n` fresh OS threads, each inside its own one-thread rayon
/// pool, and returns the results in `w` order.
///
/// Why: burn-flex hands large matmuls to `gemm` with `Parallelism::Rayon(0)`, and gemm picks
/// its packing and work split from the thread count. No bit change from that was observed here,
/// but nothing promises there is none; where rayon sees one thread, every product is computed
/// the same way whatever `RAYON_NUM_THREADS` says, by construction. Parallelism comes from
/// independent batches on separate threads instead (gemm's own threading gained only ≈ 1.1×
/// in docs/experiments/diffusion.md; the gain of this split is unmeasured: on the shared machine,
/// at load ≈ 4.5 on 2 cores, `cargo bench --bench kstar -- curves` took 722 ms with 1 thread
/// and 734 ms with 2). Plain threads (not rayon workers) wait by blocking, so a caller inside
/// a rayon pool cannot re-enter.
///
/// What *does* change bits is the batch composition: a row's P(robot) can differ in the last
/// ulp with the batch size (gemm's kernels depend on the row count), so the k* `batch` knob is
/// part of the configuration.
pub(crate) fn solo_threads<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Result<Vec<T>> {
    let f = &f;
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..n)
            .map(|w| {
                sc.spawn(move || {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .map(|pool| pool.install(|| f(w)))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| match h.join() {
                Ok(Ok(v)) => Ok(v),
                Ok(Err(e)) => Err(XdiffError::data(
                    "rayon",
                    format!("could not start a one-thread pool: {e}"),
                )),
                Err(panic) => std::panic::resume_unwind(panic),
            })
            .collect()
    })
}

/// [`solo_threads`] with one thread.
pub(crate) fn solo<T: Send>(f: impl FnOnce() -> T + Send) -> Result<T> {
    let cell = std::sync::Mutex::new(Some(f));
    let mut v = solo_threads(1, |_| {
        let f = cell.lock().ok().and_then(|mut g| g.take());
        f.map(|f| f())
    })?;
    v.pop()
        .flatten()
        .ok_or_else(|| XdiffError::data("rayon", "worker produced no result"))
}

const DOMAIN_STEP: u64 = 0x5844_4946_4301;
const DOMAIN_EVAL: u64 = 0x5844_4946_4302;
const DOMAIN_SELECT: u64 = 0x5844_4946_4304;

/// Appends one clean normalized window (`act`, `obs`), noised to step `k`, to `x` (chunk) and
/// `o` (obs, noised too if `noise_state`), drawing ε from `rng` (chunk first, then obs).
#[allow(clippy::too_many_arguments)]
fn push_noised(
    act: &[f32],
    obs: &[f32],
    k: usize,
    schedule: &NoiseSchedule,
    noise_state: bool,
    rng: &mut ChaCha8Rng,
    x: &mut Vec<f32>,
    o: &mut Vec<f32>,
) {
    let ab = schedule.alpha_bar[k];
    let (s0, s1) = (ab.sqrt(), (1.0 - ab).sqrt());
    for &v in act {
        let e: f32 = rng.sample(StandardNormal);
        x.push(s0 * v + s1 * e);
    }
    for &v in obs {
        if noise_state {
            let e: f32 = rng.sample(StandardNormal);
            o.push(s0 * v + s1 * e);
        } else {
            o.push(v);
        }
    }
}

/// Fixed held-out rows for early stopping: robot rows first (`n_robot` of them), then human.
struct SelectSet {
    k: Vec<f32>,
    x: Vec<f32>,
    o: Vec<f32>,
    n_robot: usize,
}

const SELECT_DRAWS: usize = 4;

impl SelectSet {
    fn new(eval: &[Normalized; 2], schedule: &NoiseSchedule, cfg: &ClassifierConfig) -> Self {
        let (mut k, mut x, mut o) = (Vec::new(), Vec::new(), Vec::new());
        for (c, d) in eval.iter().enumerate() {
            for i in 0..d.n {
                let mut rng = pair_stream(cfg.seed, DOMAIN_SELECT + c as u64, i, 0);
                for _ in 0..SELECT_DRAWS {
                    let kk = rng.random_range(0..schedule.len());
                    k.push(kk as f32);
                    push_noised(
                        d.act(i),
                        d.obs(i),
                        kk,
                        schedule,
                        cfg.noise_state,
                        &mut rng,
                        &mut x,
                        &mut o,
                    );
                }
            }
        }
        Self {
            k,
            x,
            o,
            n_robot: eval[0].n * SELECT_DRAWS,
        }
    }

    /// Balanced BCE (mean over robot rows and over human rows, averaged) of `net`'s logits.
    fn bce<N: ClsNet>(&self, net: &N, s: Shape3) -> Result<f64> {
        let b = self.k.len();
        let d = infer_device();
        let z = net
            .logits(
                tensor(&self.x, [b, s.horizon, s.action_dim], &d),
                tensor(&self.k, [b], &d),
                tensor(&self.o, [b, s.cond_dim], &d),
            )
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| XdiffError::data("classifier.output", format!("{e:?}")))?;
        let bce = |z: f32, y: f64| {
            let z = z as f64;
            z.max(0.0) - z * y + (-z.abs()).exp().ln_1p()
        };
        let (r, h) = z.split_at(self.n_robot);
        let mr = r.iter().map(|&v| bce(v, 1.0)).sum::<f64>() / r.len().max(1) as f64;
        let mh = h.iter().map(|&v| bce(v, 0.0)).sum::<f64>() / h.len().max(1) as f64;
        Ok(0.5 * (mr + mh))
    }
}

/// What the training loop hands back.
struct Trained<N> {
    net: N,
    rest: TrainedRest,
}

struct TrainedRest {
    losses: Vec<f32>,
    heldout_bce: Vec<(u64, f64)>,
    selected_step: u64,
    fit_accuracy: (f64, [usize; 2]),
}

/// Windows per embodiment in [`TrainedRest::fit_accuracy`].
const FIT_WINDOWS: usize = 512;

/// Balanced accuracy at k = 0 (threshold 0.5) of `net` on up to [`FIT_WINDOWS`] evenly spaced
/// windows of each of `data = [robot, human]`, noise-free.
fn fit_accuracy<N: ClsNet>(
    net: &N,
    data: &[Normalized; 2],
    s: Shape3,
) -> Result<(f64, [usize; 2])> {
    let d = infer_device();
    let (nc, no) = (s.chunk_len(), s.cond_dim);
    let mut recall = [0.0f64; 2];
    let mut counts = [0usize; 2];
    for (c, dd) in data.iter().enumerate() {
        let idx: Vec<usize> = (0..dd.n).collect();
        let idx = spread(&idx, FIT_WINDOWS);
        let b = idx.len();
        counts[c] = b;
        if b == 0 {
            continue;
        }
        let mut x = Vec::with_capacity(b * nc);
        let mut o = Vec::with_capacity(b * no);
        for &i in &idx {
            x.extend_from_slice(&dd.act[i * nc..(i + 1) * nc]);
            o.extend_from_slice(&dd.obs[i * no..(i + 1) * no]);
        }
        let z = net
            .logits(
                tensor(&x, [b, s.horizon, s.action_dim], &d),
                tensor(&vec![0.0; b], [b], &d),
                tensor(&o, [b, no], &d),
            )
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| XdiffError::data("classifier.output", format!("{e:?}")))?;
        let hits = z.iter().filter(|&&v| (v >= 0.0) == (c == 0)).count();
        recall[c] = hits as f64 / b as f64;
    }
    Ok((0.5 * (recall[0] + recall[1]), counts))
}

/// A ChaCha8 stream for one (window, k) pair of a P grid: its M draws come from it in order,
/// so the noise depends only on `(seed, domain, i, k, m)`, never on batching or threads.
pub(crate) fn pair_stream(seed: u64, domain: u64, i: usize, k: usize) -> ChaCha8Rng {
    let key = seed
        ^ domain.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (i as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    let mut r = ChaCha8Rng::seed_from_u64(key);
    r.set_stream(k as u64);
    r
}

// ---------------------------------------------------------------- the classifier

/// A trained, frozen classifier.
#[derive(Clone, Debug)]
pub struct Classifier {
    cfg: ClassifierConfig,
    shape: Shape3,
    schedule: NoiseSchedule,
    net: Net,
}

impl Classifier {
    /// Trains on `windows` (raw units; tag [`ROBOT_TAG`] or [`HUMAN_TAG`]) normalized by `norm`
    /// and noised by `schedule`, holding out `cfg.heldout_share` of the episodes of each
    /// embodiment for checkpoint selection and the reported `accuracy_by_k`. (The k\* pipeline
    /// cross-fits instead, so that the curve it reports was not used to select: see
    /// [`super::crossfit`].)
    pub fn train(
        cfg: &ClassifierConfig,
        windows: &[Window],
        norm: &ObsActNormalizer,
        schedule: &NoiseSchedule,
    ) -> Result<(Self, ClassifierReport)> {
        check_tags(windows.iter(), "windows")?;
        check_both(windows.iter())?;
        let held = heldout_episodes(windows, cfg.heldout_share)?;
        let pick = |tag: u32, heldout: bool| -> Vec<&Window> {
            windows
                .iter()
                .filter(|w| w.tag == tag && held.contains(&(w.tag, w.episode)) == heldout)
                .collect()
        };
        let train: Vec<&Window> = [pick(ROBOT_TAG, false), pick(HUMAN_TAG, false)].concat();
        let eval = [
            spread(&pick(ROBOT_TAG, true), cfg.eval_windows),
            spread(&pick(HUMAN_TAG, true), cfg.eval_windows),
        ];
        let select = (!eval[0].is_empty() && !eval[1].is_empty())
            .then(|| [eval[0].as_slice(), eval[1].as_slice()]);
        let (clf, fit) = Self::fit(cfg, &train, select, norm, schedule)?;
        let t1 = Instant::now();
        let accuracy_by_k = match select {
            Some(_) => clf.balanced_accuracy(&eval, norm)?,
            None => Vec::new(),
        };
        let report = ClassifierReport {
            final_loss: fit.final_loss,
            steps: cfg.steps,
            train_s: fit.train_s,
            steps_per_s: cfg.steps as f64 / fit.train_s.max(1e-9),
            eval_s: t1.elapsed().as_secs_f64(),
            accuracy_by_k,
            params: clf.net.num_params(),
            heldout_bce: fit.heldout_bce,
            selected_step: fit.selected_step,
            train_windows: fit.train_windows,
            heldout_windows: [eval[0].len(), eval[1].len()],
            losses: fit.losses,
        };
        Ok((clf, report))
    }

    /// Trains on `train` (both embodiments) and, when `select = [robot, human]` is given, keeps
    /// the weights with the lowest balanced BCE on those windows (`cfg.select_every`).
    pub fn fit(
        cfg: &ClassifierConfig,
        train: &[&Window],
        select: Option<[&[&Window]; 2]>,
        norm: &ObsActNormalizer,
        schedule: &NoiseSchedule,
    ) -> Result<(Self, FitReport)> {
        check_tags(train.iter().copied(), "windows")?;
        check_both(train.iter().copied())?;
        let shape = window_shape(train, norm, "windows")?;
        cfg.validate(shape.horizon)?;
        let by_tag =
            |tag: u32| -> Vec<&Window> { train.iter().filter(|w| w.tag == tag).copied().collect() };
        let train = [
            normalize(&by_tag(ROBOT_TAG), norm),
            normalize(&by_tag(HUMAN_TAG), norm),
        ];
        let select = select.map(|[r, h]| {
            let d = [normalize(r, norm), normalize(h, norm)];
            SelectSet::new(&d, schedule, cfg)
        });
        let select = select.as_ref();
        let motion = PlanarMotion::new(cfg.shift_m, cfg.turn_deg, norm, cfg.frames)?;
        let motion = motion.as_ref();
        let dsed = cfg.step_embed_dim;
        let t0 = Instant::now();
        let (net, t) = match &cfg.arch {
            ClassifierArch::Mlp { hidden, blocks } => {
                let net = with_seeded_init(cfg.seed, |d| {
                    init_now(MlpCls::new(
                        *hidden,
                        *blocks,
                        dsed,
                        &shape,
                        schedule.len(),
                        d,
                    ))
                });
                let t = solo(|| train_net(net, cfg, &train, select, motion, shape, schedule))??;
                (Net::Mlp(t.net), t.rest)
            }
            ClassifierArch::UnetDown { down_dims, kernel } => {
                let net = with_seeded_init(cfg.seed, |d| {
                    init_now(UnetDownCls::new(
                        down_dims,
                        *kernel,
                        dsed,
                        &shape,
                        schedule.len(),
                        d,
                    ))
                });
                let t = solo(|| train_net(net, cfg, &train, select, motion, shape, schedule))??;
                (Net::UnetDown(t.net), t.rest)
            }
        };
        let train_s = t0.elapsed().as_secs_f64();
        let losses = t.losses;
        let tail = (losses.len() / 10).max(1);
        let final_loss = losses[losses.len() - tail..]
            .iter()
            .map(|&l| l as f64)
            .sum::<f64>()
            / tail as f64;
        let clf = Self {
            cfg: cfg.clone(),
            shape,
            schedule: schedule.clone(),
            net,
        };
        let report = FitReport {
            final_loss,
            train_s,
            heldout_bce: t.heldout_bce,
            selected_step: t.selected_step,
            train_windows: [train[0].n, train[1].n],
            fit_accuracy: t.fit_accuracy.0,
            fit_windows: t.fit_accuracy.1,
            losses,
        };
        Ok((clf, report))
    }

    /// The configuration it was trained with.
    pub fn config(&self) -> &ClassifierConfig {
        &self.cfg
    }

    /// T_p, A and C it expects.
    pub fn shape(&self) -> Shape3 {
        self.shape
    }

    /// The schedule it was trained with.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }

    /// Trainable parameters.
    pub fn num_params(&self) -> usize {
        self.net.num_params()
    }

    /// Batched P(robot): `k: [B]`, `x_k: [B, T_p·A]`, `obs: [B, T_o·S]` (normalized; noised to
    /// k by the caller if [`ClassifierConfig::noise_state`]) → `[B]`.
    pub fn p_robot(&self, k: &[u16], x_k: &[f32], obs: &[f32]) -> Result<Vec<f32>> {
        let b = k.len();
        let s = self.shape;
        if x_k.len() != b * s.chunk_len() || obs.len() != b * s.cond_dim {
            return Err(XdiffError::data(
                "classifier.p_robot",
                format!(
                    "k {b} / x_k {} / obs {} values do not fit B = {b}, T_p·A = {}, C = {}",
                    x_k.len(),
                    obs.len(),
                    s.chunk_len(),
                    s.cond_dim
                ),
            ));
        }
        if let Some(&bad) = k.iter().find(|&&v| v as usize >= self.schedule.len()) {
            return Err(XdiffError::data(
                "classifier.p_robot.k",
                format!("step {bad} is outside 0..{}", self.schedule.len()),
            ));
        }
        if b == 0 {
            return Ok(Vec::new());
        }
        solo(|| self.forward_probs(k, x_k, obs))?
    }

    /// P(robot) without checks or thread isolation: callers are already inside [`solo_threads`].
    fn forward_probs(&self, k: &[u16], x_k: &[f32], obs: &[f32]) -> Result<Vec<f32>> {
        let b = k.len();
        let s = self.shape;
        let kf: Vec<f32> = k.iter().map(|&v| v as f32).collect();
        let d = infer_device();
        let logits = self.net.logits(
            tensor(x_k, [b, s.horizon, s.action_dim], &d),
            tensor(&kf, [b], &d),
            tensor(obs, [b, s.cond_dim], &d),
        );
        sigmoid(logits)
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| XdiffError::data("classifier.output", format!("{e:?}")))
    }

    /// P(robot) on a grid: every window of `data` at every `k` of `ks`, `[N, |ks|, M]`,
    /// i-major (see [`Self::p_pairs`]).
    pub(crate) fn p_grid(
        &self,
        data: &Normalized,
        ks: &[usize],
        draws: usize,
        seed: u64,
        domain: u64,
        batch: usize,
    ) -> Result<Vec<f32>> {
        let pairs: Vec<(usize, usize)> = (0..data.n)
            .flat_map(|i| ks.iter().map(move |&k| (i, k)))
            .collect();
        self.p_pairs(data, &pairs, draws, seed, domain, batch)
    }

    /// P(robot) for each (window `i` of `data`, step `k`) pair and each draw `m < draws`: the
    /// chunk (and the obs, if `noise_state`) noised to k with noise from
    /// [`pair_stream`]`(seed, domain, i, k)`. Returns `[|pairs|, M]`.
    ///
    /// Work is split into fixed groups of `⌊batch / M⌋` pairs, taken in turn by
    /// `rayon::current_num_threads()` workers (see [`solo_threads`]); a group's rows do not
    /// depend on the thread count, so neither does the result.
    pub(crate) fn p_pairs(
        &self,
        data: &Normalized,
        pairs: &[(usize, usize)],
        draws: usize,
        seed: u64,
        domain: u64,
        batch: usize,
    ) -> Result<Vec<f32>> {
        let s = self.shape;
        let (nc, no) = (s.chunk_len(), s.cond_dim);
        let per = (batch / draws).max(1);
        let groups: Vec<&[(usize, usize)]> = pairs.chunks(per).collect();
        let next = std::sync::atomic::AtomicUsize::new(0);
        let run_group = |grp: &[(usize, usize)]| -> Result<Vec<f32>> {
            let rows = grp.len() * draws;
            let mut kk = Vec::with_capacity(rows);
            let mut x = Vec::with_capacity(rows * nc);
            let mut o = Vec::with_capacity(rows * no);
            for &(i, k) in grp {
                let mut rng = pair_stream(seed, domain, i, k);
                for _ in 0..draws {
                    kk.push(k as u16);
                    let ns = self.cfg.noise_state;
                    push_noised(
                        data.act(i),
                        data.obs(i),
                        k,
                        &self.schedule,
                        ns,
                        &mut rng,
                        &mut x,
                        &mut o,
                    );
                }
            }
            self.forward_probs(&kk, &x, &o)
        };
        let workers = rayon::current_num_threads().clamp(1, groups.len().max(1));
        let done = solo_threads(workers, |_| {
            let mut mine = Vec::new();
            loop {
                let g = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(grp) = groups.get(g) else {
                    return mine;
                };
                mine.push((g, run_group(grp)));
            }
        })?;
        let mut parts: Vec<(usize, Result<Vec<f32>>)> = done.into_iter().flatten().collect();
        parts.sort_by_key(|(g, _)| *g);
        let mut out = Vec::with_capacity(pairs.len() * draws);
        for (_, p) in parts {
            out.extend(p?);
        }
        Ok(out)
    }

    /// `[K]` balanced accuracy at threshold 0.5 on `eval = [robot, human]` windows.
    fn balanced_accuracy(
        &self,
        eval: &[Vec<&Window>; 2],
        norm: &ObsActNormalizer,
    ) -> Result<Vec<f64>> {
        let kn = self.schedule.len();
        let ks: Vec<usize> = (0..kn).collect();
        let m = self.cfg.eval_draws;
        let mut recall = [vec![0.0f64; kn], vec![0.0f64; kn]];
        for (c, ws) in eval.iter().enumerate() {
            let data = normalize(ws, norm);
            // Distinct streams per class, so robot window i and human window i get
            // independent noise.
            let p = self.p_grid(&data, &ks, m, self.cfg.seed, DOMAIN_EVAL + c as u64, 8192)?;
            for i in 0..data.n {
                for k in 0..kn {
                    let hits = p[(i * kn + k) * m..(i * kn + k + 1) * m]
                        .iter()
                        .filter(|&&v| (v >= 0.5) == (c == 0))
                        .count();
                    recall[c][k] += hits as f64 / (m * data.n) as f64;
                }
            }
        }
        Ok((0..kn)
            .map(|k| 0.5 * (recall[0][k] + recall[1][k]))
            .collect())
    }
}

/// The training loop for one network type. `train = [robot, human]`, normalized.
fn train_net<N: ClsNet>(
    mut net: N,
    cfg: &ClassifierConfig,
    train: &[Normalized; 2],
    select: Option<&SelectSet>,
    motion: Option<&PlanarMotion>,
    s: Shape3,
    schedule: &NoiseSchedule,
) -> Result<Trained<N>> {
    let b = cfg.batch_size;
    let half = b / 2;
    let (nc, no) = (s.chunk_len(), s.cond_dim);
    let kn = schedule.len();
    let dev = train_device();
    let mut adam_m = zeros_like_module(&net);
    let mut adam_v = zeros_like_module(&net);
    let mut losses = Vec::with_capacity(cfg.steps as usize);
    let labels: Vec<f32> = (0..b).map(|j| if j < half { 1.0 } else { 0.0 }).collect();
    let select = select.filter(|_| cfg.select_every > 0);
    let mut heldout_bce = Vec::new();
    let mut best: Option<(f64, u64, N)> = None;
    // One moved sample's chunk and observation stack, reused.
    let mut moved: (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
    for step in 0..=cfg.steps {
        if let Some(sel) = select
            && (step % cfg.select_every == 0 || step == cfg.steps)
        {
            let v = net.valid();
            let l = sel.bce(&v, s)?;
            heldout_bce.push((step, l));
            // Strictly lower only: ties keep the earlier (less trained) weights.
            if best.as_ref().is_none_or(|(bl, _, _)| l < *bl) {
                best = Some((l, step, v));
            }
        }
        if step == cfg.steps {
            break;
        }
        let mut rng = stream(cfg.seed, DOMAIN_STEP, step);
        let mut kk = Vec::with_capacity(b);
        let mut x = Vec::with_capacity(b * nc);
        let mut o = Vec::with_capacity(b * no);
        for j in 0..b {
            let d = &train[usize::from(j >= half)];
            let i = rng.random_range(0..d.n);
            let k = rng.random_range(0..kn);
            kk.push(k as f32);
            let (act, obs) = match motion {
                None => (d.act(i), d.obs(i)),
                Some(m) => {
                    moved.0.clear();
                    moved.0.extend_from_slice(d.act(i));
                    moved.1.clear();
                    moved.1.extend_from_slice(d.obs(i));
                    let draw = m.draw(&mut rng);
                    m.apply(&mut moved.1, &mut moved.0, draw);
                    (&moved.0[..], &moved.1[..])
                }
            };
            let ns = cfg.noise_state;
            push_noised(act, obs, k, schedule, ns, &mut rng, &mut x, &mut o);
        }
        let z = net.logits(
            tensor(&x, [b, s.horizon, s.action_dim], &dev),
            tensor(&kk, [b], &dev),
            tensor(&o, [b, no], &dev),
        );
        let y = tensor(&labels, [b], &dev);
        // Stable BCE with logits: max(z, 0) − z·y + log(1 + e^(−|z|)).
        let loss = (z.clone().clamp_min(0.0) - z.clone() * y + z.abs().neg().exp().log1p()).mean();
        let loss_val = loss.clone().inner().into_scalar::<f32>();
        if !loss_val.is_finite() {
            return Err(XdiffError::NonFinite {
                step: step + 1,
                what: "BCE loss".into(),
                value: loss_val,
            });
        }
        let mut grads = loss.backward();
        let gn = grad_norm(&net, &grads);
        if !gn.is_finite() {
            return Err(XdiffError::NonFinite {
                step: step + 1,
                what: "gradient norm".into(),
                value: gn,
            });
        }
        let hp = StepHyper {
            lr: cfg.lr_at(step),
            ..ADAM
        };
        net = adamw_apply(net, &mut grads, &mut adam_m, &mut adam_v, step + 1, gn, &hp);
        losses.push(loss_val);
    }
    let last = net.valid();
    let fit_accuracy = fit_accuracy(&last, train, s)?;
    let (net, selected_step) = match best {
        Some((_, step, v)) => (v, step),
        None => (last, cfg.steps),
    };
    Ok(Trained {
        net,
        rest: TrainedRest {
            losses,
            heldout_bce,
            selected_step,
            fit_accuracy,
        },
    })
}
