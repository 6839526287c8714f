//! The backend-neutral denoiser interface and the network configurations.
//!
//! Everything crosses this boundary as host `f32` buffers: `x: [B, T_p, A]`, `k: [B]`,
//! `cond: [B, T_o·S]`. The method (trainer, sampler, gating) never sees a tensor type, so a
//! faster backend can replace burn by implementing [`Denoiser`] alone.

use serde::{Deserialize, Serialize};

use super::sampler::EpsModel;
use super::{DiffusionError, Result};

/// The shape contract of one network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetShape {
    /// T_p, actions per chunk.
    pub horizon: usize,
    /// A, action dimension.
    pub action_dim: usize,
    /// C = T_o · S, the flattened observation condition.
    pub cond_dim: usize,
}

impl NetShape {
    /// Values per chunk, `T_p · A`.
    pub fn chunk_len(&self) -> usize {
        self.horizon * self.action_dim
    }
}

/// Which copy of the weights to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weights {
    /// The EMA weights: what evaluation and checkpoints' policies use (Chi et al.).
    Ema,
    /// The weights the optimizer updates.
    Online,
}

/// One training batch, already noised by the trainer.
#[derive(Clone, Debug)]
pub struct TrainBatch<'a> {
    /// Batch size B.
    pub b: usize,
    /// Noised chunks `x_k: [B, T_p, A]`.
    pub x_noisy: &'a [f32],
    /// The ε that was added, the regression target: `[B, T_p, A]`.
    pub eps: &'a [f32],
    /// Noise steps `[B]`.
    pub k: &'a [u16],
    /// Condition `[B, C]`.
    pub cond: &'a [f32],
    /// Per-sample loss weights `[B]`, ≥ 0. The loss is `Σ w_i mse_i / Σ w_i`; a sample with
    /// `w_i = 0` contributes exactly zero gradient.
    pub weights: &'a [f32],
}

/// Optimizer hyper-parameters for one step (the LR and EMA decay change every step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepHyper {
    /// Learning rate for this step.
    pub lr: f64,
    /// AdamW β1, β2.
    pub betas: (f64, f64),
    /// AdamW ε.
    pub eps: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
    /// Global gradient-norm clip (None = off).
    pub clip_norm: Option<f32>,
    /// EMA decay for this update.
    pub ema_decay: f32,
}

/// What a train step reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    /// The weighted loss `Σ w_i mse_i / Σ w_i` (0 if nothing was counted).
    pub loss: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Samples with `w_i > 0`.
    pub counted: usize,
}

/// A trainable ε-prediction network with EMA weights.
pub trait Denoiser: Send {
    /// The shape contract.
    fn shape(&self) -> NetShape;
    /// Trainable parameter count.
    fn num_params(&self) -> usize;
    /// ε̂ for a batch: `x: [B, T_p, A]`, `k: [B]`, `cond: [B, C]` → `[B, T_p, A]`.
    fn predict_eps(&self, weights: Weights, x: &[f32], k: &[u16], cond: &[f32])
    -> Result<Vec<f32>>;
    /// One optimizer step on the weighted loss. Returns [`DiffusionError::NonFinite`] without
    /// touching the weights if the loss or gradient is not finite. If `Σ w = 0` the weights
    /// are left unchanged.
    fn train_step(&mut self, batch: &TrainBatch<'_>, hp: &StepHyper) -> Result<StepStats>;
    /// Serializes the state as named safetensors blobs: `ema` always, plus the training state
    /// (`model`, `adam_m`, `adam_v`) when `with_train_state`.
    fn save(&self, with_train_state: bool) -> Result<Vec<(String, Vec<u8>)>> {
        self.save_with_metadata(with_train_state, None)
    }
    /// [`Self::save`], with `ema_metadata` (a JSON object) in the `ema` blob's safetensors
    /// header under the key `xdiffusion`, so that the weights carry what applying them needs.
    fn save_with_metadata(
        &self,
        with_train_state: bool,
        ema_metadata: Option<&str>,
    ) -> Result<Vec<(String, Vec<u8>)>>;
    /// Loads blobs written by [`Self::save`]; the optimizer step count comes separately.
    fn load(&mut self, blobs: &[(String, Vec<u8>)], adam_step: u64) -> Result<()>;
    /// AdamW steps taken so far (bias correction needs it).
    fn adam_step(&self) -> u64;
}

/// Adapter so the sampler can call a denoiser's EMA weights.
pub struct EmaEps<'a>(pub &'a dyn Denoiser);

impl EpsModel for EmaEps<'_> {
    fn eps(&self, x: &[f32], k: &[u16], cond: &[f32], _b: usize) -> Result<Vec<f32>> {
        self.0.predict_eps(Weights::Ema, x, k, cond)
    }
}

/// What the network regresses (the reference's `prediction_type`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The added noise ε (Chi et al.'s default).
    #[default]
    Epsilon,
    /// The clean chunk x̂₀ (`sample`). The samplers still see ε, through
    /// `ε̂ = (x_k − √ᾱ_k x̂₀) / √(1 − ᾱ_k)`.
    Sample,
}

/// A denoiser's EMA weights as an ε-model, whatever it was trained to predict.
pub struct EmaModel<'a> {
    pub den: &'a dyn Denoiser,
    pub prediction: Prediction,
    pub schedule: &'a super::schedule::NoiseSchedule,
}

impl EpsModel for EmaModel<'_> {
    fn eps(&self, x: &[f32], k: &[u16], cond: &[f32], b: usize) -> Result<Vec<f32>> {
        let out = self.den.predict_eps(Weights::Ema, x, k, cond)?;
        Ok(match self.prediction {
            Prediction::Epsilon => out,
            Prediction::Sample => {
                let n = x.len() / b.max(1);
                out.iter()
                    .zip(x)
                    .enumerate()
                    .map(|(i, (x0, xk))| {
                        let ab = self.schedule.alpha_bar_at(k[i / n] as i64);
                        (xk - ab.sqrt() * x0) / (1.0 - ab).sqrt()
                    })
                    .collect()
            }
        })
    }
}

/// Chi et al.'s ConditionalUnet1D, sized for CPU.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnetConfig {
    /// Channels per level. [64, 128, 256] is ≈4.6 M parameters at A = 10 and trains at
    /// ≈0.8 s/step at batch 128 on 2 cores (docs/experiments/diffusion.md); the reference's
    /// [256, 512, 1024] (65 M) is far too slow here. Each must be a multiple of 8 (GroupNorm).
    pub down_dims: Vec<usize>,
    /// Conv kernel size (odd; the reference uses 5).
    pub kernel_size: usize,
    /// Sinusoidal step-embedding width (even). 128 as in the image configs and LeRobot.
    pub step_embed_dim: usize,
}

impl Default for UnetConfig {
    fn default() -> Self {
        Self {
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            step_embed_dim: 128,
        }
    }
}

/// A residual MLP over the flattened chunk with FiLM from [step embedding, obs].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Hidden width of every residual block.
    pub hidden: usize,
    /// Number of residual blocks.
    pub blocks: usize,
    /// Sinusoidal step-embedding width (even).
    pub step_embed_dim: usize,
}

impl Default for MlpConfig {
    /// 256 wide, 3 blocks: a few ms per step at batch 128 on this CPU.
    fn default() -> Self {
        Self {
            hidden: 256,
            blocks: 3,
            step_embed_dim: 64,
        }
    }
}

/// Which network to build (`--denoiser mlp|unet`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum DenoiserConfig {
    /// ConditionalUnet1D.
    Unet(UnetConfig),
    /// Residual MLP.
    Mlp(MlpConfig),
}

impl DenoiserConfig {
    /// The default-sized network for a `--denoiser mlp|unet` value.
    pub fn by_name(name: &str) -> Result<Self> {
        match name {
            "mlp" => Ok(Self::Mlp(MlpConfig::default())),
            "unet" => Ok(Self::Unet(UnetConfig::default())),
            other => Err(DiffusionError::config(
                "denoiser",
                format!("unknown denoiser `{other}`, expected `mlp` or `unet`"),
            )),
        }
    }

    /// Short name for logs and CLIs.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Unet(_) => "unet",
            Self::Mlp(_) => "mlp",
        }
    }

    /// Checks the config against a shape before any tensor is allocated.
    /// Sizes are bounded by [`crate::limits`], so a config read from a file cannot ask for a
    /// network that does not fit in memory.
    pub fn validate(&self, shape: &NetShape) -> Result<()> {
        use crate::limits::{MAX_DEPTH, MAX_NET_DIM, MAX_WIDTH};
        if shape.horizon == 0 || shape.action_dim == 0 || shape.cond_dim == 0 {
            return Err(DiffusionError::config(
                "denoiser.shape",
                format!("all dims must be positive, got {shape:?}"),
            ));
        }
        MAX_NET_DIM.check_usize("shape.horizon", shape.horizon)?;
        MAX_NET_DIM.check_usize("shape.action_dim", shape.action_dim)?;
        MAX_NET_DIM.check_usize("shape.cond_dim", shape.cond_dim)?;
        match self {
            Self::Unet(c) => {
                if c.down_dims.is_empty() || c.down_dims.iter().any(|&d| d == 0 || d % 8 != 0) {
                    return Err(DiffusionError::config(
                        "unet.down_dims",
                        format!(
                            "need ≥ 1 level, each a positive multiple of 8, got {:?}",
                            c.down_dims
                        ),
                    ));
                }
                MAX_DEPTH.check_usize("unet.down_dims (levels)", c.down_dims.len())?;
                for &d in &c.down_dims {
                    MAX_WIDTH.check_usize("unet.down_dims", d)?;
                }
                MAX_DEPTH.check_usize("unet.kernel_size", c.kernel_size)?;
                MAX_WIDTH.check_usize("unet.step_embed_dim", c.step_embed_dim)?;
                let div = 1usize << (c.down_dims.len() - 1);
                if !shape.horizon.is_multiple_of(div) {
                    return Err(DiffusionError::config(
                        "unet.down_dims",
                        format!(
                            "{} levels need T_p divisible by {div}, got T_p = {}",
                            c.down_dims.len(),
                            shape.horizon
                        ),
                    ));
                }
                if c.kernel_size % 2 == 0 {
                    return Err(DiffusionError::config("unet.kernel_size", "must be odd"));
                }
                if c.step_embed_dim < 4 || c.step_embed_dim % 2 != 0 {
                    return Err(DiffusionError::config(
                        "unet.step_embed_dim",
                        "must be even and ≥ 4",
                    ));
                }
            }
            Self::Mlp(c) => {
                if c.hidden == 0 || c.blocks == 0 {
                    return Err(DiffusionError::config(
                        "mlp.hidden/blocks",
                        "must be positive",
                    ));
                }
                MAX_WIDTH.check_usize("mlp.hidden", c.hidden)?;
                MAX_DEPTH.check_usize("mlp.blocks", c.blocks)?;
                MAX_WIDTH.check_usize("mlp.step_embed_dim", c.step_embed_dim)?;
                if c.step_embed_dim < 4 || c.step_embed_dim % 2 != 0 {
                    return Err(DiffusionError::config(
                        "mlp.step_embed_dim",
                        "must be even and ≥ 4",
                    ));
                }
            }
        }
        crate::limits::MAX_PARAMS.check("denoiser parameters", self.param_estimate(shape))?;
        Ok(())
    }

    /// An upper estimate of the trainable parameters (weights and biases) this config builds
    /// for `shape`, computed without allocating; saturates instead of overflowing.
    pub fn param_estimate(&self, shape: &NetShape) -> u64 {
        let m = |a: usize, b: usize| (a as u64).saturating_mul(b as u64);
        // A linear or conv layer: weights plus biases.
        let layer = |fan_in: u64, out: usize| fan_in.saturating_add(1).saturating_mul(out as u64);
        let sum = |v: &[u64]| v.iter().fold(0u64, |a, &b| a.saturating_add(b));
        let (dsed, cd) = match self {
            Self::Unet(c) => (
                c.step_embed_dim,
                c.step_embed_dim.saturating_add(shape.cond_dim),
            ),
            Self::Mlp(c) => (
                c.step_embed_dim,
                c.step_embed_dim.saturating_add(shape.cond_dim),
            ),
        };
        let step = sum(&[
            layer(m(dsed, 1), dsed.saturating_mul(4)),
            layer(m(dsed, 4), dsed),
        ]);
        match self {
            Self::Mlp(c) => {
                let (h, n) = (c.hidden, shape.chunk_len());
                let block = sum(&[
                    layer(m(h, 1), h),
                    layer(m(cd, 1), h.saturating_mul(2)),
                    layer(m(h, 1), h),
                    m(h, 2),
                ]);
                sum(&[
                    step,
                    layer(m(n.saturating_add(cd), 1), h),
                    block.saturating_mul(c.blocks as u64),
                    layer(m(h, 1), n),
                ])
            }
            Self::Unet(c) => {
                let k = c.kernel_size;
                let res = |i: usize, o: usize| {
                    sum(&[
                        layer(m(i, k), o),
                        layer(m(o, k), o),
                        layer(m(cd, 1), o.saturating_mul(2)),
                        layer(m(i, 1), o),
                        m(o, 4),
                    ])
                };
                let mut parts = vec![step];
                let mut prev = shape.action_dim;
                for &d in &c.down_dims {
                    parts.extend([res(prev, d), res(d, d), layer(m(d, 3), d)]);
                    parts.extend([res(d.saturating_mul(2), prev), res(prev, prev)]);
                    parts.push(layer(m(prev, 4), prev));
                    prev = d;
                }
                parts.extend([res(prev, prev), res(prev, prev)]);
                let d0 = c.down_dims.first().copied().unwrap_or(0);
                parts.extend([layer(m(d0, k), d0), layer(m(d0, 1), shape.action_dim)]);
                sum(&parts)
            }
        }
    }

    /// Builds the burn implementation, its initial weights drawn from `seed`.
    pub fn build(&self, shape: NetShape, seed: u64) -> Result<Box<dyn Denoiser>> {
        self.validate(&shape)?;
        Ok(match self {
            Self::Unet(c) => Box::new(super::burn_net::BurnDenoiser::new_unet(c, shape, seed)),
            Self::Mlp(c) => Box::new(super::burn_net::BurnDenoiser::new_mlp(c, shape, seed)),
        })
    }
}
