//! `eval`: policies judged by rollouts on the Panda, never by loss (docs/design.md §11).
//!
//! Rollouts run in lockstep, each on its own [`crate::env::Env`] (the step-level environment
//! users drive by hand): at every re-plan, one batched network call serves all live
//! rollouts; physics of the rollouts runs in parallel (rayon). Each rollout draws its initial
//! noise from its own seed, and DDIM with η = 0 (the default sampler) is deterministic after
//! that, so a rollout's result depends on its seed only, not on the batch or the thread count.
//! A stochastic sampler (DDPM, or η > 0) draws its per-step noise from one stream for the
//! batch: still reproducible for the same rollout count, but no longer per-rollout.

use crate::data::Episode;
use crate::diffusion::{GripAction, Horizons, NetShape, Policy};
use crate::embodiment::Proprio;
use crate::embodiment::panda::PandaModel;
use crate::env::{Env, EnvConfig};
use crate::task::Task;
use crate::task::phase::{Failure, FailureCount, breakdown};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Test seeds start here; training seeds stay below (docs/design.md §11).
pub const FIRST_TEST_SEED: u64 = 100_000;

/// Wilson score interval for `k` successes in `n` trials at 95%.
pub fn wilson95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959_963_984_540_054, n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / d;
    [(c - h).max(0.0), (c + h).min(1.0)]
}

/// What an evaluation measured. Keys as docs/design.md §13.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalReport {
    pub task: String,
    pub success_rate: f64,
    pub ci95: [f64; 2],
    pub rollouts: usize,
    pub seeds: [u64; 2],
    pub successes: Vec<bool>,
    /// Control steps until success (or the time limit) per rollout.
    pub steps: Vec<usize>,
    /// Rollouts ended because the policy produced a non-finite action.
    pub non_finite_actions: usize,
    /// Per rollout, where a failed one stopped making progress and why (`None`: success).
    #[serde(default)]
    pub failures: Vec<Option<Failure>>,
    /// `failures` counted by (phase in the task's order, cause).
    #[serde(default)]
    pub failure_breakdown: Vec<FailureCount>,
}

/// What a rollout needs of a policy: chunks for observation stacks. One diffusion policy is
/// one actor; demo-diffusion chains two policies into one.
pub trait ChunkActor {
    /// T_o / T_p / T_a.
    fn horizons(&self) -> Horizons;
    /// Network shape (cond and chunk sizes).
    fn shape(&self) -> NetShape;
    /// Raw observation stacks `[B, T_o·S]` and initial noise `[B, noise_len()]` → absolute
    /// raw action chunks `[B, T_p, A]`.
    fn chunks(&self, obs: &[f32], noise: Vec<f32>, b: usize) -> crate::diffusion::Result<Vec<f32>>;
    /// What the chunks' widths mean to the jaw.
    fn grip(&self) -> GripAction {
        GripAction::Measured
    }
    /// Initial noise values per observation stack. The network's own chunk, which differs
    /// from `shape().chunk_len()` when it denoises in another space (the keypoint baselines).
    fn noise_len(&self) -> usize {
        self.shape().chunk_len()
    }
}

impl ChunkActor for Policy {
    fn horizons(&self) -> Horizons {
        Policy::horizons(self)
    }
    fn shape(&self) -> NetShape {
        Policy::shape(self)
    }
    fn grip(&self) -> GripAction {
        Policy::grip(self)
    }
    fn chunks(&self, obs: &[f32], noise: Vec<f32>, b: usize) -> crate::diffusion::Result<Vec<f32>> {
        let cond = self.normalize_obs(obs)?;
        let k_from = (self.schedule().len() - 1) as u16;
        // Only stochastic samplers draw from this stream; the default DDIM (η = 0) does not.
        let mut rng = chacha20::ChaCha8Rng::seed_from_u64(0);
        let mut out = self.denoise_range(&cond, noise, b, k_from, 0, &mut rng)?;
        self.decode(&mut out, obs);
        Ok(out)
    }
}

struct Live<'t> {
    env: Env<'t>,
    history: Vec<Vec<f32>>,
    plan: Vec<Proprio>,
    done: bool,
    seed: u64,
    replans: u64,
    non_finite: bool,
}

/// Roll `policy` out on the Panda for `rollouts` test starts from `first_seed`.
pub fn evaluate(
    task: &dyn Task,
    model: Arc<PandaModel>,
    policy: &dyn ChunkActor,
    rollouts: usize,
    first_seed: u64,
    progress: Option<&indicatif::ProgressBar>,
) -> crate::diffusion::Result<EvalReport> {
    run(task, model, policy, rollouts, first_seed, progress, false).map(|(r, _)| r)
}

/// [`evaluate`], also returning every rollout as a dataset episode (in seed order; see
/// [`Env::episode`]). The report is the same as [`evaluate`]'s.
pub fn evaluate_recorded(
    task: &dyn Task,
    model: Arc<PandaModel>,
    policy: &dyn ChunkActor,
    rollouts: usize,
    first_seed: u64,
    progress: Option<&indicatif::ProgressBar>,
) -> crate::diffusion::Result<(EvalReport, Vec<Episode>)> {
    run(task, model, policy, rollouts, first_seed, progress, true)
}

/// The lockstep rollouts, each on its own [`Env`] driving the jaw as the policy's widths mean;
/// `record` keeps every rollout as an episode.
fn run(
    task: &dyn Task,
    model: Arc<PandaModel>,
    policy: &dyn ChunkActor,
    rollouts: usize,
    first_seed: u64,
    progress: Option<&indicatif::ProgressBar>,
    record: bool,
) -> crate::diffusion::Result<(EvalReport, Vec<Episode>)> {
    let cfg = EnvConfig {
        model,
        record,
        grip: policy.grip(),
    };
    let h = policy.horizons();
    let shape = policy.shape();
    crate::limits::MAX_ROLLOUTS.check_usize("rollouts", rollouts)?;
    let (_, last_seed) = crate::limits::seed_range("first_seed", first_seed, rollouts as u64)?;
    // Every re-plan executes T_a ≥ 1 actions taken from inside the predicted chunk; a policy
    // whose horizons break that (a damaged checkpoint) is an error here, not a panic below.
    h.validate()?;
    if h.t_p != shape.horizon {
        return Err(crate::diffusion::DiffusionError::config(
            "horizons.t_p",
            format!(
                "T_p = {} but the network predicts {} actions per chunk",
                h.t_p, shape.horizon
            ),
        ));
    }
    let mut live: Vec<Live> = (0..rollouts as u64)
        .map(|i| {
            let seed = first_seed + i; // ≤ last_seed: checked above
            let mut env = Env::new(task, cfg.clone());
            let s = env.reset(seed).state();
            Live {
                env,
                history: vec![s],
                plan: Vec::new(),
                done: false,
                seed,
                replans: 0,
                non_finite: false,
            }
        })
        .collect();
    let max_steps = live.first().map_or(0, |l| l.env.max_steps());
    for _ in 0..max_steps {
        // Re-plan every rollout whose chunk is used up, in one batched call.
        let need: Vec<usize> = (0..live.len())
            .filter(|&i| !live[i].done && live[i].plan.is_empty())
            .collect();
        if !need.is_empty() {
            let mut cond = Vec::with_capacity(need.len() * shape.cond_dim);
            let noise_len = policy.noise_len();
            let mut x = Vec::with_capacity(need.len() * noise_len);
            for &i in &need {
                let l = &live[i];
                for k in 0..h.t_o {
                    let idx =
                        (l.history.len() as isize - h.t_o as isize + k as isize).max(0) as usize;
                    cond.extend_from_slice(&l.history[idx]);
                }
                let mut r =
                    chacha20::ChaCha8Rng::seed_from_u64(l.seed ^ (l.replans << 40) ^ 0x5eed);
                x.extend((0..noise_len).map(|_| {
                    let v: f32 = StandardNormal.sample(&mut r);
                    v
                }));
            }
            let out = policy.chunks(&cond, x, need.len())?;
            for (j, &i) in need.iter().enumerate() {
                let chunk = &out[j * shape.chunk_len()..(j + 1) * shape.chunk_len()];
                let a = shape.action_dim;
                let exec = &chunk[(h.t_o - 1) * a..(h.t_o - 1 + h.t_a) * a];
                let l = &mut live[i];
                // A non-finite action ends the rollout as a failure: it is never sent to the arm.
                match exec
                    .chunks(shape.action_dim)
                    .rev()
                    .map(Proprio::from_slice)
                    .collect::<Option<Vec<_>>>()
                {
                    Some(plan) => l.plan = plan,
                    None => {
                        l.done = true;
                        l.non_finite = true;
                    }
                }
                l.replans += 1;
            }
        }
        live.par_iter_mut().filter(|l| !l.done).for_each(|l| {
            // A live rollout was just re-planned with T_a ≥ 1 actions (validated above).
            let a = l.plan.pop().expect("planned");
            // The plan holds finite actions only, and a live rollout's env has not ended.
            let step = l.env.step(&a).expect("a finite action on a live episode");
            l.history.push(step.observation.state());
            l.done = step.success;
        });
        if let Some(p) = progress {
            p.set_position(live.iter().filter(|l| l.done).count() as u64);
        }
        if live.iter().all(|l| l.done) {
            break;
        }
    }
    let successes: Vec<bool> = live.iter().map(|l| l.env.success()).collect();
    let k = successes.iter().filter(|s| **s).count();
    let failures: Vec<Option<Failure>> = live.iter().map(|l| l.env.failure(l.non_finite)).collect();
    let report = EvalReport {
        task: task.name().to_string(),
        success_rate: k as f64 / rollouts.max(1) as f64,
        ci95: wilson95(k, rollouts),
        rollouts,
        seeds: [first_seed, last_seed],
        steps: live.iter().map(|l| l.env.steps()).collect(),
        non_finite_actions: live.iter().filter(|l| l.non_finite).count(),
        failure_breakdown: breakdown(task.phases(), &failures),
        failures,
        successes,
    };
    let episodes = live.iter().filter_map(|l| l.env.episode()).collect();
    Ok((report, episodes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_the_closed_form_reference() {
        // Reference: statsmodels proportion_confint(8, 10, method="wilson").
        let [lo, hi] = wilson95(8, 10);
        assert!(
            (lo - 0.4901624).abs() < 1e-6 && (hi - 0.9433178).abs() < 1e-6,
            "{lo} {hi}"
        );
        assert_eq!(wilson95(0, 0), [0.0, 1.0]);
        let [lo, hi] = wilson95(30, 30);
        assert!(
            (hi - 1.0).abs() < 1e-12
                && (lo - 30.0 / (30.0 + 1.959_963_984_540_054f64.powi(2))).abs() < 1e-12
        );
    }
}
