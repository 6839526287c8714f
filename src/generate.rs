//! `generate`: demonstrations in parallel, one seed per episode, written as one dataset.
//!
//! Episode i uses seed `seed + i` and nothing else, and episodes are collected in seed order,
//! so the dataset is byte-identical for any number of threads.

use crate::data::{Dataset, Embodiment, Episode};
use crate::embodiment::gap::Gap;
use crate::embodiment::panda::PandaModel;
use crate::replay::replay_on_panda;
use crate::rollout::{run_human_expert, run_robot_expert};
use crate::task::Task;
use indicatif::ParallelProgressIterator;
use rayon::prelude::*;
use std::sync::Arc;

/// What to generate.
#[derive(Clone, Debug)]
pub struct GenerateConfig {
    pub embodiment: Embodiment,
    /// Gap level g ∈ [0, 1] (human episodes only; robot episodes record 0).
    pub gap_level: f32,
    pub episodes: usize,
    pub seed: u64,
    /// Replay each human episode on the Panda and store `robot_feasible` with it.
    pub replay: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Gap(#[from] crate::embodiment::gap::GapError),
    #[error(transparent)]
    Hand(#[from] crate::embodiment::hand::HandError),
    #[error("seeds must stay below {max} (test seeds start there); got {first}..{last}")]
    SeedRange { first: u64, last: u64, max: u64 },
}

/// Run the experts and return the dataset, in seed order.
pub fn generate(
    task: &dyn Task,
    model: Arc<PandaModel>,
    cfg: &GenerateConfig,
    progress: Option<indicatif::ProgressBar>,
) -> Result<Dataset, GenerateError> {
    let last = cfg.seed + cfg.episodes.max(1) as u64 - 1;
    if last >= crate::eval::FIRST_TEST_SEED {
        return Err(GenerateError::SeedRange {
            first: cfg.seed,
            last,
            max: crate::eval::FIRST_TEST_SEED,
        });
    }
    let gap = Gap::level(cfg.gap_level)?;
    let gap_json = serde_json::to_value(gap).expect("gap serializes");
    let one = |i: usize| -> Result<Episode, GenerateError> {
        let seed = cfg.seed + i as u64;
        let (rec, g) = match cfg.embodiment {
            Embodiment::Robot => (run_robot_expert(task, model.clone(), seed), 0.0),
            Embodiment::Human => (run_human_expert(task, &gap, seed)?, cfg.gap_level),
        };
        let mut ep = rec.to_episode(
            g,
            if g > 0.0 || cfg.embodiment == Embodiment::Human {
                gap_json.clone()
            } else {
                serde_json::Value::Null
            },
        );
        if cfg.replay && cfg.embodiment == Embodiment::Human {
            let out = replay_on_panda(task, model.clone(), &rec);
            ep.meta.robot_feasible = Some(out.feasible);
            ep.meta.replay_failure = out.failure.map(|f| f.to_string());
        }
        Ok(ep)
    };
    let iter = (0..cfg.episodes).into_par_iter();
    let episodes: Result<Vec<Episode>, GenerateError> = match progress {
        Some(p) => iter.progress_with(p).map(one).collect(),
        None => iter.map(one).collect(),
    };
    Ok(Dataset::new(episodes?))
}
