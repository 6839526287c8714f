//! A batched policy for rollouts: B observation stacks in, B action chunks out, with one
//! network call per denoising step for the whole batch.
//!
//! `obs: [B, T_o·S]` raw (time-major) → `actions: [B, T_p, A]` raw. The executed part of each
//! chunk is `[T_o − 1, T_o − 1 + T_a)` (reference `oa_step_convention`).

use std::path::Path;

use chacha20::ChaCha8Rng;
use rand::RngExt;
use rand::SeedableRng;
use rand_distr::StandardNormal;

use super::checkpoint;
use super::denoiser::{Denoiser, EmaModel, NetShape, Prediction};
use super::normalize::ObsActNormalizer;
use super::sampler::{Sampler, SamplerConfig};
use super::schedule::NoiseSchedule;
use super::window::{ActionFrame, GripAction, Horizons, ObsFrame};
use super::{DiffusionError, Result};

/// EMA weights + normalizer + schedule + sampler settings.
pub struct Policy {
    den: Box<dyn Denoiser>,
    norm: ObsActNormalizer,
    schedule: NoiseSchedule,
    horizons: Horizons,
    frame: ActionFrame,
    grip: GripAction,
    obs_frame: ObsFrame,
    prediction: Prediction,
    sampler: SamplerConfig,
}

impl Policy {
    /// A policy over trained parts, with the settings of the config it was trained under.
    pub(crate) fn from_parts(
        den: Box<dyn Denoiser>,
        norm: ObsActNormalizer,
        schedule: NoiseSchedule,
        cfg: &super::TrainConfig,
    ) -> Self {
        Self {
            den,
            norm,
            schedule,
            horizons: cfg.horizons,
            frame: cfg.action_frame,
            grip: cfg.grip,
            obs_frame: cfg.obs_frame,
            prediction: cfg.prediction,
            sampler: cfg.sampler,
        }
    }

    /// Loads the EMA weights and metadata of a checkpoint directory.
    pub fn load(dir: &Path) -> Result<Self> {
        let meta = checkpoint::read_meta(dir)?;
        let mut den = meta.config.net.build(meta.shape, meta.config.seed)?;
        let blobs = checkpoint::read_blobs(dir, &meta, false)?;
        den.load(&blobs, meta.adam_step)?;
        let schedule = NoiseSchedule::new(meta.config.schedule, meta.schedule.len())?;
        if schedule != meta.schedule {
            return Err(DiffusionError::Mismatch {
                path: dir.join(checkpoint::META_FILE),
                field: "schedule".into(),
                found: "stored tables".into(),
                expected: "the tables rebuilt from config.schedule".into(),
            });
        }
        Ok(Self::from_parts(
            den,
            meta.normalizer,
            schedule,
            &meta.config,
        ))
    }

    /// Network shape.
    pub fn shape(&self) -> NetShape {
        self.den.shape()
    }

    /// T_o / T_p / T_a.
    pub fn horizons(&self) -> Horizons {
        self.horizons
    }

    /// The schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }

    /// The normalizer.
    pub fn normalizer(&self) -> &ObsActNormalizer {
        &self.norm
    }

    /// The network.
    pub fn denoiser(&self) -> &dyn Denoiser {
        self.den.as_ref()
    }

    /// Current sampler settings.
    pub fn sampler_config(&self) -> SamplerConfig {
        self.sampler
    }

    /// Executes `t_a` actions per chunk instead of the trained T_a (re-plans more or less often;
    /// the network is unchanged). Errors if the executed actions would leave the chunk.
    pub fn set_action_steps(&mut self, t_a: usize) -> Result<()> {
        let h = Horizons {
            t_a,
            ..self.horizons
        };
        h.validate()?;
        self.horizons = h;
        Ok(())
    }

    /// Switches sampler (e.g. DDPM for comparison); validated on the next call.
    pub fn set_sampler(&mut self, cfg: SamplerConfig) {
        self.sampler = cfg;
    }

    /// Values per recorded observation stack, T_o·S (the network's `cond_dim` is T_o times
    /// the frame size of the policy's [`ObsFrame`]).
    pub fn obs_len(&self) -> usize {
        let t_o = self.horizons.t_o;
        t_o * self.obs_frame.state_dim(self.shape().cond_dim / t_o)
    }

    /// Normalizes raw observation stacks `[B, T_o·S]`, in the policy's observation frame.
    pub fn normalize_obs(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let c = self.obs_len();
        if obs.is_empty() || !obs.len().is_multiple_of(c) {
            return Err(DiffusionError::data(
                "policy.obs",
                format!(
                    "{} values is not a whole number of T_o·S = {c} stacks",
                    obs.len()
                ),
            ));
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(DiffusionError::data(
                "policy.obs",
                format!("value {i} is not finite"),
            ));
        }
        let mut o = self.obs_frame.apply(obs, c / self.horizons.t_o)?;
        self.norm.obs.normalize(&mut o);
        Ok(o)
    }

    /// Runs the reverse steps with `k_to ≤ t ≤ k_from` from the normalized chunks `x`, with
    /// normalized conditions `cond` (see [`Sampler::sample_range`]). Demo-diffusion chains two
    /// policies through this.
    pub fn denoise_range<R: RngExt>(
        &self,
        cond: &[f32],
        x: Vec<f32>,
        b: usize,
        k_from: u16,
        k_to: u16,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        let s = Sampler::new(&self.schedule, self.sampler)?;
        let model = EmaModel {
            den: self.den.as_ref(),
            prediction: self.prediction,
            schedule: &self.schedule,
        };
        s.sample_range(&model, cond, x, b, k_from, k_to, rng)
    }

    /// Normalized network output `[B, T_p, A]` → absolute raw actions, given the raw
    /// observation stacks `[B, T_o·S]` it was conditioned on (their last frames anchor a
    /// relative action frame).
    pub fn decode(&self, x: &mut [f32], obs: &[f32]) {
        self.norm.action.unnormalize(x);
        let (c, t_o) = (self.obs_len(), self.horizons.t_o);
        let s = c / t_o;
        let current: Vec<&[f32]> = obs.chunks(c).map(|stack| &stack[(t_o - 1) * s..]).collect();
        self.frame.to_absolute(x, self.shape().action_dim, &current);
    }

    /// What the predicted widths mean to the jaw.
    pub fn grip(&self) -> GripAction {
        self.grip
    }

    /// The action frame chunks are predicted in.
    pub fn action_frame(&self) -> ActionFrame {
        self.frame
    }

    /// B action chunks `[B, T_p, A]` in raw units for B raw observation stacks, noise from `rng`.
    pub fn predict_with<R: RngExt>(&self, obs: &[f32], rng: &mut R) -> Result<Vec<f32>> {
        let cond = self.normalize_obs(obs)?;
        let shape = self.shape();
        let b = cond.len() / shape.cond_dim;
        let x: Vec<f32> = (0..b * shape.chunk_len())
            .map(|_| rng.sample(StandardNormal))
            .collect();
        let k_from = (self.schedule.len() - 1) as u16;
        let mut out = self.denoise_range(&cond, x, b, k_from, 0, rng)?;
        self.decode(&mut out, obs);
        Ok(out)
    }

    /// As [`Self::predict_with`], noise from a ChaCha8 stream seeded by `seed`.
    pub fn predict(&self, obs: &[f32], seed: u64) -> Result<Vec<f32>> {
        self.predict_with(obs, &mut ChaCha8Rng::seed_from_u64(seed))
    }

    /// The executed actions `[T_a, A]` of one chunk `[T_p, A]`.
    pub fn executable<'a>(&self, chunk: &'a [f32]) -> &'a [f32] {
        let a = self.shape().action_dim;
        let h = self.horizons;
        &chunk[(h.t_o - 1) * a..(h.t_o - 1 + h.t_a) * a]
    }
}
