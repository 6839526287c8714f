//! Reverse-process samplers with diffusers v0.11.1 semantics (as the reference Diffusion Policy
//! uses them; docs/design.md §8).
//!
//! `x: [B, T_p, A]` flat; every sample of a batch shares the timestep, so one network call
//! per reverse step serves all B rollouts. Noise is drawn on the host from a caller-owned
//! seeded RNG, so sampling is reproducible and independent of the network backend.

use rand::RngExt;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::schedule::NoiseSchedule;
use super::{DiffusionError, Result};

/// Anything that predicts ε from a noised batch: `x: [B, T_p, A]`, `k: [B]`, `cond: [B, C]`
/// → `ε̂: [B, T_p, A]`. A [`super::Denoiser`] is one; tests use analytic models.
pub trait EpsModel {
    /// Predicts ε for a batch of `b` samples.
    fn eps(&self, x: &[f32], k: &[u16], cond: &[f32], b: usize) -> Result<Vec<f32>>;
}

/// Which reverse process to run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Ancestral DDPM over all K steps with `fixed_small` variance.
    Ddpm,
    /// DDIM over `steps` evenly spaced timesteps; `eta` = 0 is deterministic, 1 recovers DDPM's
    /// variance when `steps == K`.
    Ddim { steps: usize, eta: f32 },
}

/// Sampler settings; the default is DDIM with 16 steps and eta 0 (Chi et al.'s real-robot setting).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplerConfig {
    /// DDPM or DDIM.
    pub kind: SamplerKind,
    /// Clamp x̂_0 to [−1, 1] each step; actions are min–max normalized into that box.
    pub clip_sample: bool,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            kind: SamplerKind::Ddim {
                steps: 16,
                eta: 0.0,
            },
            clip_sample: true,
        }
    }
}

/// A configured sampler over one schedule.
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    schedule: &'a NoiseSchedule,
    cfg: SamplerConfig,
    timesteps: Vec<u16>,
    stride: usize,
}

impl<'a> Sampler<'a> {
    /// Validates the config against the schedule and builds the timestep list.
    pub fn new(schedule: &'a NoiseSchedule, cfg: SamplerConfig) -> Result<Self> {
        let k = schedule.len();
        let (timesteps, stride) = match cfg.kind {
            SamplerKind::Ddpm => ((0..k as u16).rev().collect(), 1),
            SamplerKind::Ddim { steps, eta } => {
                if steps == 0 || steps > k {
                    return Err(DiffusionError::config(
                        "sampler.ddim.steps",
                        format!("must be in 1..={k}, got {steps}"),
                    ));
                }
                if !(0.0..=1.0).contains(&eta) {
                    return Err(DiffusionError::config(
                        "sampler.ddim.eta",
                        format!("must be in [0, 1], got {eta}"),
                    ));
                }
                // diffusers: step_ratio = K // steps; t = i·ratio, reversed; steps_offset 0.
                let r = k / steps;
                ((0..steps).rev().map(|i| (i * r) as u16).collect(), r)
            }
        };
        Ok(Self {
            schedule,
            cfg,
            timesteps,
            stride,
        })
    }

    /// The reverse timesteps, from the noisiest down to 0.
    pub fn timesteps(&self) -> &[u16] {
        &self.timesteps
    }

    /// The step that follows `t` in this sampler (−1 past the end).
    pub fn prev(&self, t: u16) -> i64 {
        t as i64 - self.stride as i64
    }

    /// One reverse step without its noise: the mean of x_{prev} given x_t and ε̂, and the
    /// standard deviation of the Gaussian noise the step adds (0 for DDIM eta = 0 and at t = 0).
    pub fn step_mean_std(&self, x_t: &[f32], eps: &[f32], t: u16) -> (Vec<f32>, f32) {
        // Coefficients in f64 from the f32 ᾱ table: the differences 1 − ᾱ near ᾱ ≈ 1 cancel
        // badly in f32 (relative error ~1e-3 at k = 0 of the linear schedule).
        let s = self.schedule;
        let ab_t = s.alpha_bar[t as usize] as f64;
        let ab_prev = s.alpha_bar_at(self.prev(t)) as f64;
        let (sq_ab, sq_1m) = (ab_t.sqrt() as f32, (1.0 - ab_t).sqrt() as f32);
        let clip = self.cfg.clip_sample;
        let x0 = |x: f32, e: f32| {
            let v = (x - sq_1m * e) / sq_ab;
            if clip { v.clamp(-1.0, 1.0) } else { v }
        };
        match self.cfg.kind {
            SamplerKind::Ddpm => {
                // α_t and β_t re-derived from ᾱ (as newer diffusers does): the table values up
                // to rounding, but consistent with ᾱ, so at t = 0 the x̂_0 coefficient is 1.
                let alpha = ab_t / ab_prev;
                let beta = 1.0 - alpha;
                let c0 = (ab_prev.sqrt() * beta / (1.0 - ab_t)) as f32;
                let ct = (alpha.sqrt() * (1.0 - ab_prev) / (1.0 - ab_t)) as f32;
                let mean = x_t
                    .iter()
                    .zip(eps)
                    .map(|(&x, &e)| c0 * x0(x, e) + ct * x)
                    .collect();
                let std = if t > 0 {
                    ((1.0 - ab_prev) / (1.0 - ab_t) * beta).max(1e-20).sqrt() as f32
                } else {
                    0.0
                };
                (mean, std)
            }
            SamplerKind::Ddim { eta, .. } => {
                let var = (1.0 - ab_prev) / (1.0 - ab_t) * (1.0 - ab_t / ab_prev);
                let std = eta as f64 * var.max(0.0).sqrt();
                let c_dir = (1.0 - ab_prev - std * std).max(0.0).sqrt() as f32;
                let sq_prev = ab_prev.sqrt() as f32;
                // The direction term uses the unclipped ε̂ (use_clipped_model_output = False).
                let mean = x_t
                    .iter()
                    .zip(eps)
                    .map(|(&x, &e)| sq_prev * x0(x, e) + c_dir * e)
                    .collect();
                (mean, std as f32)
            }
        }
    }

    /// Runs every reverse step whose timestep `t` satisfies `k_to ≤ t ≤ k_from`, starting from
    /// `x` (a batch of `b` samples at noise level `k_from`). The result is at the level of the
    /// step after the last one run (clean when `k_to == 0`). Splitting one chain as
    /// `(K−1, s)` then `(s−1, 0)` equals running it whole, which is how demo-diffusion hands
    /// the high-noise steps of one model to another.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_range<R: RngExt>(
        &self,
        model: &dyn EpsModel,
        cond: &[f32],
        mut x: Vec<f32>,
        b: usize,
        k_from: u16,
        k_to: u16,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        if b == 0 || !x.len().is_multiple_of(b) {
            return Err(DiffusionError::data(
                "sample.x",
                format!("length {} is not a multiple of batch {b}", x.len()),
            ));
        }
        for &t in self.timesteps.iter().filter(|&&t| t <= k_from && t >= k_to) {
            let eps = model.eps(&x, &vec![t; b], cond, b)?;
            if eps.len() != x.len() {
                return Err(DiffusionError::data(
                    "sample.eps",
                    format!("model returned {} values for {}", eps.len(), x.len()),
                ));
            }
            let (mean, std) = self.step_mean_std(&x, &eps, t);
            x = if std > 0.0 {
                mean.into_iter()
                    .map(|m| m + std * rng.sample::<f32, _>(StandardNormal))
                    .collect()
            } else {
                mean
            };
        }
        Ok(x)
    }

    /// Full reverse chain from pure noise `x_K ~ N(0, I)` to a clean batch `[b, n]`.
    pub fn sample<R: RngExt>(
        &self,
        model: &dyn EpsModel,
        cond: &[f32],
        b: usize,
        n: usize,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        let x: Vec<f32> = (0..b * n).map(|_| rng.sample(StandardNormal)).collect();
        let k_from = (self.schedule.len() - 1) as u16;
        self.sample_range(model, cond, x, b, k_from, 0, rng)
    }
}
