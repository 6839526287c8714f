//! Noise schedules with diffusers v0.11.1 semantics (docs/design.md §8).
//!
//! Tables are indexed by the noise step `k ∈ 0..K`: `beta[k]`, `alpha[k] = 1 − beta[k]`,
//! `alpha_bar[k] = Π_{i≤k} alpha[i]`. The forward process is
//! `x_k = √ᾱ_k · x_0 + √(1 − ᾱ_k) · ε` on `x: [B, T_p, A]`.

use serde::{Deserialize, Serialize};

use super::{DiffusionError, Result};

/// Which β schedule to build.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BetaSchedule {
    /// Linear β from `beta_start` to `beta_end` (the seeds' 1e-4 → 0.02). With K = 100 it
    /// ends at ᾱ ≈ 0.36, far from pure noise (docs/design.md §8).
    Linear { beta_start: f64, beta_end: f64 },
    /// iDDPM cosine, β capped at 0.999 (the reference Diffusion Policy's choice). It reaches
    /// ᾱ ≈ 2.4e-7 at the last step, so the gated loss can reach every k* (docs/design.md §8).
    #[default]
    SquaredcosCapV2,
}

impl BetaSchedule {
    /// The seeds' linear schedule, 1e-4 → 0.02.
    pub fn linear_default() -> Self {
        Self::Linear {
            beta_start: 1e-4,
            beta_end: 0.02,
        }
    }
}

/// Precomputed tables for one schedule over `k_steps` steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseSchedule {
    /// The schedule these tables were built from.
    pub kind: BetaSchedule,
    /// β_k, stored in f32 as diffusers does.
    pub betas: Vec<f32>,
    /// α_k = 1 − β_k.
    pub alphas: Vec<f32>,
    /// ᾱ_k, the cumulative product in f32 (torch.cumprod semantics).
    pub alpha_bar: Vec<f32>,
}

/// ᾱ(s) of the cosine schedule, s ∈ [0, 1] (Nichol & Dhariwal 2021, offset 0.008).
fn cos_alpha_bar(s: f64) -> f64 {
    let v = ((s + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos();
    v * v
}

impl NoiseSchedule {
    /// Builds the tables. β is computed in f64 and cast to f32, then accumulated in f32,
    /// matching diffusers (`betas_for_alpha_bar` in Python floats, `torch.cumprod` in f32).
    pub fn new(kind: BetaSchedule, k_steps: usize) -> Result<Self> {
        if k_steps < 2 {
            return Err(DiffusionError::config(
                "schedule.k_steps",
                format!("need at least 2 steps, got {k_steps}"),
            ));
        }
        let betas64: Vec<f64> = match kind {
            BetaSchedule::Linear {
                beta_start,
                beta_end,
            } => {
                if !(beta_start > 0.0 && beta_end < 1.0 && beta_start <= beta_end) {
                    return Err(DiffusionError::config(
                        "schedule.linear",
                        format!(
                            "need 0 < beta_start ≤ beta_end < 1, got {beta_start} → {beta_end}"
                        ),
                    ));
                }
                (0..k_steps)
                    .map(|i| beta_start + (beta_end - beta_start) * i as f64 / (k_steps - 1) as f64)
                    .collect()
            }
            BetaSchedule::SquaredcosCapV2 => (0..k_steps)
                .map(|i| {
                    let t1 = i as f64 / k_steps as f64;
                    let t2 = (i + 1) as f64 / k_steps as f64;
                    (1.0 - cos_alpha_bar(t2) / cos_alpha_bar(t1)).min(0.999)
                })
                .collect(),
        };
        let betas: Vec<f32> = betas64.iter().map(|&b| b as f32).collect();
        let alphas: Vec<f32> = betas.iter().map(|&b| 1.0 - b).collect();
        let mut alpha_bar = Vec::with_capacity(k_steps);
        let mut acc = 1.0f32;
        for &a in &alphas {
            acc *= a;
            alpha_bar.push(acc);
        }
        Ok(Self {
            kind,
            betas,
            alphas,
            alpha_bar,
        })
    }

    /// Number of steps K.
    pub fn len(&self) -> usize {
        self.betas.len()
    }

    /// Always false: a schedule has at least 2 steps.
    pub fn is_empty(&self) -> bool {
        self.betas.is_empty()
    }

    /// ᾱ at step `k`, with ᾱ_{−1} := 1 (`set_alpha_to_one`), so callers can pass `k − 1`.
    pub fn alpha_bar_at(&self, k: i64) -> f32 {
        if k < 0 {
            1.0
        } else {
            self.alpha_bar[k as usize]
        }
    }

    /// Forward process on one sample: `x_k = √ᾱ_k x_0 + √(1−ᾱ_k) ε`. `a0`, `eps`: `[T_p·A]`.
    pub fn add_noise(&self, a0: &[f32], eps: &[f32], k: usize) -> Vec<f32> {
        let ab = self.alpha_bar[k];
        let (s0, s1) = (ab.sqrt(), (1.0 - ab).sqrt());
        a0.iter().zip(eps).map(|(&x, &e)| s0 * x + s1 * e).collect()
    }
}
