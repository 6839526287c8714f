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
    #[error("demo spec: {0}")]
    DemoSpec(String),
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

/// Run the experts and return the dataset, in seed order.
pub fn generate(
    task: &dyn Task,
    model: Arc<PandaModel>,
    cfg: &GenerateConfig,
    progress: Option<indicatif::ProgressBar>,
) -> Result<Dataset, GenerateError> {
    if cfg.episodes == 0 {
        // What a caller asking for no demos of one body gets (e.g. `train --robot-data`).
        return Ok(Dataset::new(Vec::new()));
    }
    crate::limits::MAX_EPISODES.check_usize("episodes", cfg.episodes)?;
    // Checked: a wrapped range would end below the test seeds and pass the check below.
    let (_, last) = crate::limits::seed_range("seed", cfg.seed, cfg.episodes as u64)?;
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

/// The demonstrations one training run uses: `robot` Panda demos and `human` demos at gap
/// `gap_level`, the human ones replayed on the Panda when `replay` is set (the filtered
/// baseline needs the label).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemoSpec {
    pub task: String,
    pub gap_level: f32,
    pub robot: usize,
    pub human: usize,
    /// Data seed: robot demos use seeds `1000·seed + i`, human demos `50000 + 1000·seed + i`,
    /// so human starts are never the robot's and every seed stays below the test range.
    pub seed: u64,
    pub replay: bool,
}

impl DemoSpec {
    /// First seed of the robot and the human demos.
    pub fn first_seeds(&self) -> Result<(u64, u64), GenerateError> {
        let max = crate::limits::MAX_DEMOS.max;
        if self.seed >= 50 || self.robot as u64 > max || self.human as u64 > max {
            return Err(GenerateError::DemoSpec(format!(
                "need seed < 50 and at most {max} demos per body (limit {}), got seed {} with {} robot and {} human",
                crate::limits::MAX_DEMOS.name,
                self.seed,
                self.robot,
                self.human
            )));
        }
        Ok((1000 * self.seed, 50_000 + 1000 * self.seed))
    }
}

/// Generates the robot and the human dataset of `spec`.
pub fn demos(
    task: &dyn Task,
    model: Arc<PandaModel>,
    spec: &DemoSpec,
    progress: bool,
) -> Result<(Dataset, Dataset), GenerateError> {
    let (r0, h0) = spec.first_seeds()?;
    let bar = |n: usize, what: String| {
        progress.then(|| {
            let p = indicatif::ProgressBar::new(n as u64);
            p.set_style(
                indicatif::ProgressStyle::with_template(
                    "{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            p.set_message(what);
            p
        })
    };
    let run = |embodiment, episodes, seed, what: String| {
        let cfg = GenerateConfig {
            embodiment,
            gap_level: spec.gap_level,
            episodes,
            seed,
            replay: spec.replay,
        };
        let b = bar(episodes, what);
        let ds = generate(task, model.clone(), &cfg, b.clone());
        if let Some(b) = b {
            b.finish_and_clear();
        }
        ds
    };
    let robot = run(
        Embodiment::Robot,
        spec.robot,
        r0,
        format!("{} robot demos", task.name()),
    )?;
    let human = if spec.human == 0 {
        Dataset::new(Vec::new())
    } else {
        run(
            Embodiment::Human,
            spec.human,
            h0,
            format!("{} human demos g={}", task.name(), spec.gap_level),
        )?
    };
    Ok((robot, human))
}
