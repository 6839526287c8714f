//! The trainer: one loop for every method, which differ only in the data and the per-sample
//! gate (docs/design.md §9, the gated loss).
//!
//! Each step draws a batch `[B]` of windows, a step `k: [B]` and noise `ε: [B, T_p, A]`, forms
//! `x_k`, and minimizes `Σ w_i ‖ε̂_i − ε_i‖² / Σ w_i` (per-sample mean over `T_p·A`). All draws
//! come from ChaCha8 streams keyed by `(seed, step)`, so a run is a pure function of its seed,
//! resuming needs only the step counter, and the thread count cannot change the draws.
//!
//! **Gating.** A sample carries `k_min: Option<u16>`: robot samples `Some(0)`, a human sample
//! `Some(k*)`, a sample never admitted `None`. See [`GateSampling`] for how k is drawn.

use std::path::Path;
use std::time::Instant;

use chacha20::ChaCha8Rng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, CheckpointMeta};
use super::denoiser::{
    Denoiser, DenoiserConfig, MlpConfig, NetShape, Prediction, StepHyper, StepStats, TrainBatch,
};
use super::normalize::ObsActNormalizer;
use super::sampler::SamplerConfig;
use super::schedule::{BetaSchedule, NoiseSchedule};
use super::window::{
    ActionFrame, EpisodeData, GripAction, Horizons, ObsFrame, Window, make_windows,
};
use super::{DiffusionError, K, Result};

/// How a gated sample's k is drawn and weighted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GateSampling {
    /// Draw a window with probability ∝ its admitted share `(K − k_min)/K` (within its body's
    /// share of the batch, see [`TrainConfig::robot_share`]), then k ∈ [k_min, K), weight 1.
    /// The expected loss is [`Self::Masked`]'s, but no batch slot goes to a masked (sample, k)
    /// pair: a human window with k\* = 95 takes 1/20 of a robot window's slots instead of a
    /// full slot at 1/20 weight, so at a wide gap the robot data keeps (nearly) the whole
    /// batch, as in robot-only, and at g = 0 (k\* ≈ 0) the draw is naive co-training's.
    /// `None` samples are never drawn.
    #[default]
    Admissible,
    /// The paper's literal form: draw k ∈ [0, K) for everyone and set `w = 1[k ≥ k_min]`;
    /// the loss normalizes by the counted samples. Wastes the masked slots.
    Masked,
    /// Ignore `k_min`: every sample at every k with weight 1 (naive co-training).
    Off,
}

/// Named presets (`--quick` vs the full study). Both default to the residual MLP, chosen from
/// success against training time (docs/experiments/diffusion.md, "MLP vs U-Net"): within the
/// minutes a study can give one policy, the U-Net learned next to nothing. The U-Net stays
/// available (`--denoiser unet`, `DenoiserConfig::Unet`); the reference's 20 000 U-Net steps would
/// take 6–10 h per policy here.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Minutes on 2 cores: residual MLP 256 × 3, 10 000 steps at batch 64, T_a 6, absolute
    /// actions, observation noise 0.02 (a task's `PolicyView` then sets its keypoint frame and T_a).
    Quick,
    /// The full profile: the same MLP, 20 000 steps at batch 128 (not yet measured end to end).
    Paper,
}

/// Every knob of a training run; saved in each checkpoint so a result can be rerun.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Network and its size.
    pub net: DenoiserConfig,
    /// β schedule (K = 100 steps).
    pub schedule: BetaSchedule,
    /// T_o / T_p / T_a.
    pub horizons: Horizons,
    /// How chunks are expressed to the network (relative TCP position by default).
    #[serde(default)]
    pub action_frame: ActionFrame,
    /// What an action's width means to the jaw ([`GripAction`]).
    #[serde(default)]
    pub grip: GripAction,
    /// How the states' keypoints are expressed to the network ([`ObsFrame`]).
    #[serde(default)]
    pub obs_frame: ObsFrame,
    /// State and action dims left unnormalized (the proprio's 6D rotation, dims 3–8, already
    /// in [−1, 1]); see [`super::Normalizer::with_identity`].
    #[serde(default = "rot6_dims")]
    pub identity_dims: Vec<usize>,
    /// The regression target: ε or the clean chunk.
    #[serde(default)]
    pub prediction: Prediction,
    /// Optimizer steps in total (the cosine LR decays to 0 at this step).
    pub steps: u64,
    /// Batch size B (`paper` 128, `quick` 64).
    pub batch_size: usize,
    /// Peak learning rate (Chi et al.'s 1e-4 in `paper`, 1e-3 in `quick`).
    pub lr: f64,
    /// AdamW (β1, β2) = (0.95, 0.999).
    pub betas: (f64, f64),
    /// AdamW ε = 1e-8.
    pub adam_eps: f64,
    /// Decoupled weight decay 1e-6.
    pub weight_decay: f64,
    /// Linear LR warm-up steps before the cosine decay (diffusers `cosine` schedule).
    pub warmup_steps: u64,
    /// Global gradient-norm clip (5; the reference has none, LeRobot uses 10).
    pub clip_norm: Option<f32>,
    /// EMA power (0.75) of Chi's EMAModel warm-up.
    pub ema_power: f64,
    /// EMA decay cap (0.9999).
    pub ema_max: f64,
    /// How gated samples are drawn.
    pub gate: GateSampling,
    /// Share of each batch drawn from the robot windows when a set mixes both bodies (`None`:
    /// in proportion to the window counts). Five robot demos are ~10 % of the windows beside
    /// 40–100 human ones, so a proportional batch gives the robot data a tenth of the updates
    /// robot-only gives it; balanced sampling (0.5) is the co-training convention (the
    /// X-Diffusion classifier's third-party code samples 50/50). A set of one body ignores it.
    /// Under the [`GateSampling::Admissible`] gate it is the share of the *unmasked* objective:
    /// the human part is scaled by its mean admitted share (so at k\* ≈ K the robot data keeps
    /// nearly every slot).
    #[serde(default)]
    pub robot_share: Option<f64>,
    /// Seed of the weights, batch order, k and noise.
    pub seed: u64,
    /// Write a checkpoint every this many steps (0 = only at the end) when a directory is given.
    pub checkpoint_every: u64,
    /// The sampler a policy built from this run uses.
    pub sampler: SamplerConfig,
    /// Std of Gaussian noise added to the normalized observation stack of each training
    /// sample (0 = none). Closed-loop states drift off the demos; noising the condition
    /// teaches the network to act from nearby states too. Drawn from its own stream, so 0
    /// leaves every other draw unchanged.
    #[serde(default)]
    pub obs_noise: f32,
}

/// Dims 3–8 of the unified proprio `[x, y, z, r0..r5, width]`.
fn rot6_dims() -> Vec<usize> {
    (3..9).collect()
}

impl TrainConfig {
    /// A preset profile.
    pub fn profile(p: Profile) -> Self {
        let base = Self {
            net: DenoiserConfig::Mlp(MlpConfig::default()),
            // Cosine, measured better than linear(1e-4, 0.02) (docs/experiments/diffusion.md,
            // "Schedule"); it also reaches ᾱ_K ≈ 0 so every k* can be gated, which linear
            // (ᾱ_K ≈ 0.36) cannot.
            schedule: BetaSchedule::SquaredcosCapV2,
            // T_a 6 instead of Chi's 8: the best of T_a 5–8 on validation seeds (200000–200099,
            // disjoint from the test seeds; docs/experiments/diffusion.md).
            horizons: Horizons {
                t_a: 6,
                ..Horizons::default()
            },
            // Absolute, measured better than relative to the TCP after the operating speed
            // limit (docs/experiments/diffusion.md, "The quick profile's ≥ 80% after the speed
            // limit"). The scenes' goals (target zone, rack, drawer stop, table height) are
            // fixed in the base frame, so the end of a push or a place is one constant absolute
            // action; relative, the network must subtract the current TCP from it, and its
            // centimetre errors lifted the push over the plate.
            action_frame: ActionFrame::Absolute,
            grip: GripAction::Command,
            obs_frame: ObsFrame::Absolute,
            identity_dims: rot6_dims(),
            // x̂₀ fits the quick MLP where ε-prediction did not (docs/experiments/diffusion.md,
            // "What makes the policy learn").
            prediction: Prediction::Sample,
            // With the observation noise below, 10 000 steps beat 5000 on the pick tasks and
            // tie on the push tasks (docs/experiments/policy.md); without the noise, longer
            // runs had not helped.
            steps: 10_000,
            // 64 learns as much per step as 128 here (78 % both) at half the cost.
            batch_size: 64,
            // 1e-4 (Chi et al., for a U-Net trained 100× longer) leaves the quick MLP far
            // from fitting one episode in 3000 steps; 1e-3 fits it.
            lr: 1e-3,
            betas: (0.95, 0.999),
            adam_eps: 1e-8,
            weight_decay: 1e-6,
            warmup_steps: 200,
            clip_norm: Some(5.0),
            ema_power: 0.75,
            ema_max: 0.9999,
            gate: GateSampling::Admissible,
            // The paper's loss: one expectation over the robot data plus one over the human.
            robot_share: Some(0.5),
            seed: 0,
            checkpoint_every: 1000,
            sampler: SamplerConfig::default(),
            // Noise on the normalized observations (σ in [−1, 1] units): a policy that has seen
            // states a little off its demos recovers from its own small errors. 0.02 beat 0 and
            // 0.05 on validation seeds (docs/experiments/policy.md).
            obs_noise: 0.02,
        };
        match p {
            Profile::Quick => base,
            // Chi's 1e-4 was for the U-Net; the MLP's measured rate is the quick one (1e-3).
            Profile::Paper => Self {
                steps: 20_000,
                batch_size: 128,
                warmup_steps: 500,
                checkpoint_every: 2000,
                ..base
            },
        }
    }

    /// The training windows of `episodes` in this config's horizons and action frame.
    pub fn windows(&self, episodes: &[EpisodeData]) -> Result<Vec<Window>> {
        let mut w = make_windows(episodes, self.horizons)?;
        self.action_frame.apply(&mut w, self.horizons)?;
        for win in &mut w {
            let s = win.obs.len() / self.horizons.t_o;
            win.obs = self.obs_frame.apply(&win.obs, s)?;
        }
        Ok(w)
    }

    /// The normalizer of `windows` (made by [`Self::windows`]) under this config.
    pub fn fit_normalizer(&self, windows: &[Window]) -> Result<ObsActNormalizer> {
        let w = windows
            .first()
            .ok_or_else(|| DiffusionError::data("windows", "no windows to fit on"))?;
        let (s, a) = (
            w.obs.len() / self.horizons.t_o,
            w.actions.len() / self.horizons.t_p,
        );
        ObsActNormalizer::fit_windows(windows, s, a, &self.identity_dims)
    }

    /// `quick` profile.
    pub fn quick() -> Self {
        Self::profile(Profile::Quick)
    }

    /// `paper` profile.
    pub fn paper() -> Self {
        Self::profile(Profile::Paper)
    }

    /// Range checks, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, r: String| Err(DiffusionError::config(f, r));
        self.horizons.validate()?;
        crate::limits::MAX_STEPS.check("train.steps", self.steps)?;
        crate::limits::MAX_BATCH.check_usize("train.batch_size", self.batch_size)?;
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("train.lr", format!("must be positive, got {}", self.lr));
        }
        if let Some(p) = self.robot_share
            && !(p > 0.0 && p < 1.0)
        {
            return bad("train.robot_share", format!("must be in (0, 1), got {p}"));
        }
        let b_ok = |b: f64| (0.0..1.0).contains(&b);
        if !(b_ok(self.betas.0) && b_ok(self.betas.1)) {
            return bad(
                "train.betas",
                format!("each must be in [0, 1), got {:?}", self.betas),
            );
        }
        if self.adam_eps.is_nan()
            || self.adam_eps <= 0.0
            || self.weight_decay.is_nan()
            || self.weight_decay < 0.0
        {
            return bad(
                "train.adam_eps/weight_decay",
                "eps > 0 and weight_decay ≥ 0".into(),
            );
        }
        if let Some(c) = self.clip_norm
            && (c.is_nan() || c <= 0.0)
        {
            return bad("train.clip_norm", format!("must be positive, got {c}"));
        }
        if !(self.obs_noise.is_finite() && self.obs_noise >= 0.0) {
            return bad(
                "train.obs_noise",
                format!("must be finite and ≥ 0, got {}", self.obs_noise),
            );
        }
        if self.ema_power.is_nan() || self.ema_power <= 0.0 || !(0.0..=1.0).contains(&self.ema_max)
        {
            return bad(
                "train.ema_power/ema_max",
                "power > 0 and max in [0, 1]".into(),
            );
        }
        Ok(())
    }

    /// LR multiplier at `step` (0-based): linear 0 → 1 over the warm-up, then half a cosine to
    /// 0 at `steps` (diffusers `get_cosine_schedule_with_warmup`, stepped per batch).
    pub fn lr_at(&self, step: u64) -> f64 {
        if step < self.warmup_steps {
            return self.lr * step as f64 / self.warmup_steps.max(1) as f64;
        }
        let progress = (step - self.warmup_steps) as f64
            / (self.steps.saturating_sub(self.warmup_steps)).max(1) as f64;
        self.lr * (0.5 * (1.0 + (std::f64::consts::PI * progress).cos())).max(0.0)
    }

    /// EMA decay for the update after `updates` earlier ones (Chi's EMAModel, inv_gamma 1,
    /// update_after_step 0): 0 for the first two, then `1 − (1 + s)^−power` capped.
    pub fn ema_decay_at(&self, updates: u64) -> f32 {
        let s = updates.saturating_sub(1);
        if s == 0 {
            return 0.0;
        }
        (1.0 - (1.0 + s as f64).powf(-self.ema_power)).clamp(0.0, self.ema_max) as f32
    }
}

/// Training windows plus each one's gate.
#[derive(Clone, Debug)]
pub struct TrainSet {
    /// Windows in raw units.
    pub windows: Vec<Window>,
    /// Per window: `Some(k_min)` (robot = 0) or `None` (never admitted).
    pub k_min: Vec<Option<u16>>,
    /// Per window: whether it is a robot window (what [`TrainConfig::robot_share`] balances).
    pub robot: Vec<bool>,
}

impl TrainSet {
    /// Every window supervised at every k (robot data).
    pub fn ungated(windows: Vec<Window>) -> Self {
        let k_min = vec![Some(0); windows.len()];
        let robot = vec![true; windows.len()];
        Self {
            windows,
            k_min,
            robot,
        }
    }

    /// Robot windows at every k, then human windows gated by `human_gate` (one per window).
    pub fn cotrain(robot: Vec<Window>, human: Vec<Window>, human_gate: Vec<Option<u16>>) -> Self {
        let n_r = robot.len();
        let k_min = std::iter::repeat_n(Some(0), n_r)
            .chain(human_gate)
            .collect();
        let is_robot = (0..n_r + human.len()).map(|i| i < n_r).collect();
        let mut windows = robot;
        windows.extend(human);
        Self {
            windows,
            k_min,
            robot: is_robot,
        }
    }
}

/// Summary of a run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainReport {
    /// Steps completed (including any done before a resume).
    pub steps: u64,
    /// Loss per step of this process's run.
    pub losses: Vec<f32>,
    /// Mean loss over the last 10 % of steps run here.
    pub final_loss: f32,
    /// Trainable parameters.
    pub params: usize,
    /// Wall time of this process's training.
    pub train_s: f64,
    /// Steps per second.
    pub steps_per_s: f64,
    /// Share of windows that can ever be counted (`k_min` is `Some` and `< K`).
    pub admitted_share: f64,
    /// Mean share of batch samples with non-zero weight.
    pub counted_share: f64,
    /// Mean share of batch slots that held robot windows in this process's run.
    #[serde(default)]
    pub robot_slot_share: f64,
}

/// Draws for one step.
struct Draw {
    idx: Vec<usize>,
    k: Vec<u16>,
    w: Vec<f32>,
}

/// Owns the denoiser, the normalized data and the step counter.
pub struct Trainer {
    cfg: TrainConfig,
    den: Box<dyn Denoiser>,
    norm: ObsActNormalizer,
    schedule: NoiseSchedule,
    shape: NetShape,
    obs: Vec<f32>,
    act: Vec<f32>,
    k_min: Vec<Option<u16>>,
    /// Where each batch's windows come from.
    sampler: BatchSampler,
    step: u64,
    fingerprint: u64,
    counted_total: u64,
    drawn_total: u64,
    /// Per window: a robot window (see [`TrainSet::robot`]).
    robot: Vec<bool>,
    /// Robot windows drawn by this process (for [`TrainReport::robot_slot_share`]).
    robot_drawn: u64,
}

/// Where a batch's windows come from.
enum BatchSampler {
    /// One permutation stream over the pool: every window alike (robot-only, or proportional
    /// batches with nothing gated).
    Stream(BatchStream),
    /// Independent draws (with replacement) with probability ∝ a per-window mass, cumulated
    /// in `cum`.
    Weighted { pool: Vec<usize>, cum: Vec<f64> },
}

impl BatchSampler {
    /// A window's mass is its body's scale (with `robot_share` p: p / N_robot or
    /// (1 − p) / N_human; else 1) times, under the admissible gate, its admitted share
    /// `(K − k_min)/K`. Equal masses keep the permutation stream, so robot-only runs draw
    /// exactly what they drew before batches were mixed, and x-diffusion with every k* = 0
    /// draws what naive draws.
    fn new(pool: Vec<usize>, robot: &[bool], k_min: &[Option<u16>], cfg: &TrainConfig) -> Self {
        let n_r = pool.iter().filter(|&&i| robot[i]).count();
        let n_h_all = k_min.len() - robot.iter().filter(|&&b| b).count();
        let n_h_pool = pool.len() - n_r;
        let scale = |is_robot: bool| match cfg.robot_share {
            Some(p) if n_r > 0 && n_h_pool > 0 => {
                if is_robot {
                    p / n_r as f64
                } else {
                    // Over every human window: never-admitted ones count as mass 0.
                    (1.0 - p) / n_h_all as f64
                }
            }
            _ => 1.0,
        };
        let admitted = |i: usize| match cfg.gate {
            GateSampling::Admissible => {
                k_min[i].map_or(0.0, |m| (K - m as usize) as f64 / K as f64)
            }
            GateSampling::Masked | GateSampling::Off => 1.0,
        };
        let mass: Vec<f64> = pool
            .iter()
            .map(|&i| scale(robot[i]) * admitted(i))
            .collect();
        if mass.iter().all(|&m| m == mass[0]) {
            return Self::Stream(BatchStream::new(pool, DOMAIN_PERM));
        }
        let cum = mass
            .iter()
            .scan(0.0, |acc, m| {
                *acc += m;
                Some(*acc)
            })
            .collect();
        Self::Weighted { pool, cum }
    }

    /// The window indices of `step`'s batch.
    fn draw(&mut self, seed: u64, step: u64, batch: usize) -> Vec<usize> {
        match self {
            Self::Stream(s) => {
                let b = batch as u64;
                (step * b..(step + 1) * b)
                    .map(|pos| s.at(seed, pos))
                    .collect()
            }
            Self::Weighted { pool, cum } => {
                let total = cum.last().copied().unwrap_or(0.0);
                let mut rng = stream(seed, DOMAIN_WEIGHTED, step);
                (0..batch)
                    .map(|_| {
                        let u = rng.random::<f64>() * total;
                        pool[cum.partition_point(|&c| c <= u).min(pool.len() - 1)]
                    })
                    .collect()
            }
        }
    }
}

/// A ChaCha8 stream for `(seed, domain, index)`.
pub(crate) fn stream(seed: u64, domain: u64, index: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ domain.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.set_stream(index);
    r
}

const DOMAIN_PERM: u64 = 1;
const DOMAIN_STEP: u64 = 2;
const DOMAIN_OBS_NOISE: u64 = 3;
const DOMAIN_WEIGHTED: u64 = 4;

/// An endless sequence of seeded permutations of a pool of window indices: position `p` is
/// item `p mod n` of permutation `p / n`, so any step's draw follows from the step alone
/// (resume needs no sampler state).
struct BatchStream {
    pool: Vec<usize>,
    domain: u64,
    cache: Option<(u64, Vec<usize>)>,
}

impl BatchStream {
    fn new(pool: Vec<usize>, domain: u64) -> Self {
        Self {
            pool,
            domain,
            cache: None,
        }
    }

    fn at(&mut self, seed: u64, pos: u64) -> usize {
        let n = self.pool.len() as u64;
        let (epoch, j) = (pos / n, (pos % n) as usize);
        if self.cache.as_ref().map(|(e, _)| *e) != Some(epoch) {
            let mut p = self.pool.clone();
            p.shuffle(&mut stream(seed, self.domain, epoch));
            self.cache = Some((epoch, p));
        }
        self.cache.as_ref().map_or(0, |(_, p)| p[j])
    }
}

impl Trainer {
    /// Validates everything, normalizes the data and initializes the network from `cfg.seed`.
    pub fn new(cfg: TrainConfig, set: &TrainSet, norm: ObsActNormalizer) -> Result<Self> {
        cfg.validate()?;
        let h = cfg.horizons;
        let (s, a) = (norm.obs.dim(), norm.action.dim());
        let shape = NetShape {
            horizon: h.t_p,
            action_dim: a,
            cond_dim: h.t_o * s,
        };
        if set.windows.is_empty() {
            return Err(DiffusionError::data("train_set.windows", "no windows"));
        }
        if set.k_min.len() != set.windows.len() {
            return Err(DiffusionError::data(
                "train_set.k_min",
                format!(
                    "{} gates for {} windows",
                    set.k_min.len(),
                    set.windows.len()
                ),
            ));
        }
        let mut obs = Vec::with_capacity(set.windows.len() * shape.cond_dim);
        let mut act = Vec::with_capacity(set.windows.len() * shape.chunk_len());
        for (i, w) in set.windows.iter().enumerate() {
            if w.obs.len() != shape.cond_dim || w.actions.len() != shape.chunk_len() {
                return Err(DiffusionError::data(
                    &format!("train_set.windows[{i}]"),
                    format!(
                        "obs/actions have {}/{} values, expected T_o·S = {} and T_p·A = {}",
                        w.obs.len(),
                        w.actions.len(),
                        shape.cond_dim,
                        shape.chunk_len()
                    ),
                ));
            }
            let (o0, a0) = (obs.len(), act.len());
            obs.extend_from_slice(&w.obs);
            act.extend_from_slice(&w.actions);
            norm.obs.normalize(&mut obs[o0..]);
            norm.action.normalize(&mut act[a0..]);
        }
        if let Some(i) = obs.iter().chain(&act).position(|v| !v.is_finite()) {
            return Err(DiffusionError::data(
                "train_set.windows",
                format!("non-finite value at flat index {i}"),
            ));
        }
        let schedule = NoiseSchedule::new(cfg.schedule, K)?;
        let pool: Vec<usize> = match cfg.gate {
            GateSampling::Admissible => (0..set.k_min.len())
                .filter(|&i| matches!(set.k_min[i], Some(m) if (m as usize) < K))
                .collect(),
            GateSampling::Masked | GateSampling::Off => (0..set.k_min.len()).collect(),
        };
        if pool.is_empty() {
            return Err(DiffusionError::data(
                "train_set.k_min",
                "no window is ever admitted",
            ));
        }
        // Hashed as it is read, not through a byte copy of the whole training set.
        let mut fp = crate::hash::Fnv64::new();
        for v in obs.iter().chain(&act) {
            fp.write(&v.to_le_bytes());
        }
        for g in &set.k_min {
            fp.write(&g.map(|m| m as i32).unwrap_or(-1).to_le_bytes());
        }
        if set.robot.len() != set.windows.len() {
            return Err(DiffusionError::data(
                "train_set.robot",
                format!(
                    "{} body labels for {} windows",
                    set.robot.len(),
                    set.windows.len()
                ),
            ));
        }
        let sampler = BatchSampler::new(pool, &set.robot, &set.k_min, &cfg);
        let den = cfg.net.build(shape, cfg.seed)?;
        Ok(Self {
            fingerprint: fp.finish(),
            cfg,
            den,
            norm,
            schedule,
            shape,
            obs,
            act,
            k_min: set.k_min.clone(),
            sampler,
            step: 0,
            counted_total: 0,
            drawn_total: 0,
            robot: set.robot.clone(),
            robot_drawn: 0,
        })
    }

    /// Resumes from a checkpoint directory written by [`Self::save_checkpoint`]. The config
    /// and data must be the ones the checkpoint was trained with.
    pub fn resume(
        dir: &Path,
        cfg: TrainConfig,
        set: &TrainSet,
        norm: ObsActNormalizer,
    ) -> Result<Self> {
        let meta = checkpoint::read_meta(dir)?;
        checkpoint::check_config(dir, &meta.config, &cfg)?;
        let mut t = Self::new(cfg, set, norm)?;
        let path = dir.join(checkpoint::META_FILE);
        if meta.normalizer != t.norm {
            return Err(DiffusionError::Mismatch {
                path,
                field: "normalizer".into(),
                found: "other statistics".into(),
                expected: "the statistics fitted on this data".into(),
            });
        }
        if meta.data_fingerprint != format!("{:016x}", t.fingerprint) {
            return Err(DiffusionError::Mismatch {
                path,
                field: "data_fingerprint".into(),
                found: meta.data_fingerprint.clone(),
                expected: format!("{:016x}", t.fingerprint),
            });
        }
        let blobs = checkpoint::read_blobs(dir, &meta, true)?;
        t.den.load(&blobs, meta.adam_step)?;
        t.step = meta.step;
        t.counted_total = meta.counted_total;
        t.drawn_total = meta.drawn_total;
        Ok(t)
    }

    /// Steps completed.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The resolved config.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// The network.
    pub fn denoiser(&self) -> &dyn Denoiser {
        self.den.as_ref()
    }

    /// The fitted normalizer.
    pub fn normalizer(&self) -> &ObsActNormalizer {
        &self.norm
    }

    /// Share of windows that can ever be counted.
    pub fn admitted_share(&self) -> f64 {
        let n = self
            .k_min
            .iter()
            .filter(|g| matches!(g, Some(m) if (*m as usize) < K))
            .count();
        n as f64 / self.k_min.len() as f64
    }

    /// The batch indices, steps and weights of `step`.
    fn draw(&mut self, step: u64, rng: &mut ChaCha8Rng) -> Draw {
        let idx = self.sampler.draw(self.cfg.seed, step, self.cfg.batch_size);
        let mut k = Vec::with_capacity(idx.len());
        let mut w = Vec::with_capacity(idx.len());
        for &i in &idx {
            let (kk, ww) = match (self.cfg.gate, self.k_min[i]) {
                (GateSampling::Off, _) => (rng.random_range(0..K as u16), 1.0),
                (GateSampling::Masked, g) => {
                    let kk = rng.random_range(0..K as u16);
                    (
                        kk,
                        if matches!(g, Some(m) if kk >= m) {
                            1.0
                        } else {
                            0.0
                        },
                    )
                }
                (GateSampling::Admissible, g) => {
                    // Only admissible windows are in the pool; the draw already weighted
                    // them by their admitted share.
                    let m = g.unwrap_or(0);
                    (rng.random_range(m..K as u16), 1.0)
                }
            };
            k.push(kk);
            w.push(ww);
        }
        Draw { idx, k, w }
    }

    /// One optimizer step. On a non-finite loss the weights are left as they were and the
    /// error is returned.
    pub fn step(&mut self) -> Result<StepStats> {
        let step = self.step;
        let mut rng = stream(self.cfg.seed, DOMAIN_STEP, step);
        let d = self.draw(step, &mut rng);
        let (c, n) = (self.shape.cond_dim, self.shape.chunk_len());
        let b = d.idx.len();
        let mut cond = Vec::with_capacity(b * c);
        let mut eps = Vec::with_capacity(b * n);
        let mut x = Vec::with_capacity(b * n);
        for (j, &i) in d.idx.iter().enumerate() {
            cond.extend_from_slice(&self.obs[i * c..(i + 1) * c]);
            let e: Vec<f32> = (0..n).map(|_| rng.sample(StandardNormal)).collect();
            let a0 = &self.act[i * n..(i + 1) * n];
            x.extend(self.schedule.add_noise(a0, &e, d.k[j] as usize));
            match self.cfg.prediction {
                Prediction::Epsilon => eps.extend(e),
                Prediction::Sample => eps.extend_from_slice(a0),
            }
        }
        if self.cfg.obs_noise > 0.0 {
            let mut r = stream(self.cfg.seed, DOMAIN_OBS_NOISE, step);
            for v in &mut cond {
                let z: f32 = r.sample(StandardNormal);
                *v += self.cfg.obs_noise * z;
            }
        }
        let hp = StepHyper {
            lr: self.cfg.lr_at(step),
            betas: self.cfg.betas,
            eps: self.cfg.adam_eps,
            weight_decay: self.cfg.weight_decay,
            clip_norm: self.cfg.clip_norm,
            ema_decay: self.cfg.ema_decay_at(self.den.adam_step()),
        };
        let batch = TrainBatch {
            b,
            x_noisy: &x,
            eps: &eps,
            k: &d.k,
            cond: &cond,
            weights: &d.w,
        };
        let stats = self.den.train_step(&batch, &hp)?;
        self.step += 1;
        self.counted_total += stats.counted as u64;
        self.drawn_total += b as u64;
        self.robot_drawn += d.idx.iter().filter(|&&i| self.robot[i]).count() as u64;
        Ok(stats)
    }

    /// Trains up to `until` steps (capped at `cfg.steps`), checkpointing into `ckpt_dir` every
    /// `checkpoint_every` steps and at the end. The bar (loss, steps/s) is drawn on stderr only
    /// when `progress` is set and stderr is a terminal.
    pub fn train_until(
        &mut self,
        until: u64,
        ckpt_dir: Option<&Path>,
        progress: bool,
    ) -> Result<TrainReport> {
        let until = until.min(self.cfg.steps);
        let start = self.step;
        let bar = if progress {
            indicatif::ProgressBar::new(until.saturating_sub(start))
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} {per_sec} loss {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_prefix(format!(
            "train {} ({} params)",
            self.cfg.net.name(),
            self.den.num_params()
        ));
        let t0 = Instant::now();
        let robot_drawn0 = self.robot_drawn;
        let mut losses = Vec::new();
        let mut counted = 0u64;
        let mut ema_loss: Option<f32> = None;
        while self.step < until {
            let st = self.step()?;
            losses.push(st.loss);
            counted += st.counted as u64;
            let e = ema_loss
                .map(|e| 0.98 * e + 0.02 * st.loss)
                .unwrap_or(st.loss);
            ema_loss = Some(e);
            bar.inc(1);
            if self.step.is_multiple_of(10) {
                let share = counted as f64 / (losses.len() * self.cfg.batch_size) as f64;
                bar.set_message(format!("{e:.4} counted {:.0}%", share * 100.0));
            }
            if let Some(dir) = ckpt_dir
                && ((self.cfg.checkpoint_every > 0
                    && self.step.is_multiple_of(self.cfg.checkpoint_every))
                    || self.step == until)
            {
                self.save_checkpoint(dir)?;
            }
        }
        bar.finish_and_clear();
        let train_s = t0.elapsed().as_secs_f64();
        let ran = losses.len();
        let tail = &losses[ran - (ran / 10).max(1).min(ran)..];
        Ok(TrainReport {
            steps: self.step,
            final_loss: if tail.is_empty() {
                f32::NAN
            } else {
                tail.iter().sum::<f32>() / tail.len() as f32
            },
            losses,
            params: self.den.num_params(),
            train_s,
            steps_per_s: ran as f64 / train_s.max(1e-9),
            admitted_share: self.admitted_share(),
            counted_share: counted as f64 / (ran.max(1) * self.cfg.batch_size) as f64,
            robot_slot_share: (self.robot_drawn - robot_drawn0) as f64
                / (ran.max(1) * self.cfg.batch_size) as f64,
        })
    }

    /// Trains all `cfg.steps`.
    pub fn train(&mut self, ckpt_dir: Option<&Path>, progress: bool) -> Result<TrainReport> {
        self.train_until(self.cfg.steps, ckpt_dir, progress)
    }

    /// Writes weights (EMA, online, AdamW moments) and the JSON metadata atomically.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<()> {
        let blobs = self
            .den
            .save_with_metadata(true, Some(&self.weights_metadata()))?;
        let meta = CheckpointMeta::new(
            &self.cfg,
            self.shape,
            &self.norm,
            &self.schedule,
            self.step,
            self.den.adam_step(),
            self.den.num_params(),
            format!("{:016x}", self.fingerprint),
            self.counted_total,
            self.drawn_total,
        );
        checkpoint::write(dir, meta, &blobs)
    }

    /// What the EMA weights need beside them to be applied (the `xdiffusion` key of their
    /// safetensors header): the normalizer, the network shape, the horizons and the action
    /// frame, as in `checkpoint.json`.
    fn weights_metadata(&self) -> String {
        serde_json::json!({
            "producer": format!("xdiffusion {}", env!("CARGO_PKG_VERSION")),
            "normalizer": self.norm,
            "shape": self.shape,
            "horizons": self.cfg.horizons,
            "action_frame": self.cfg.action_frame,
        })
        .to_string()
    }

    /// A policy over the current EMA weights, moving the network out of the trainer.
    pub fn into_policy(self) -> super::policy::Policy {
        super::policy::Policy::from_parts(self.den, self.norm, self.schedule, &self.cfg)
    }
}
