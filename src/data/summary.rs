//! What `xdiff inspect` reports about a dataset. JSON keys per docs/design.md §13: `episodes`,
//! `success_rate`, `robot_feasible_share` (null if never replayed), `per_episode[]`; more keys
//! are added, never renamed.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::episode::{Dataset, Embodiment, Episode};

/// The k* distribution over every stored sample. Keys match `xdiff kstar --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KstarSummary {
    /// Samples with a stored k* entry (crossed or not).
    pub samples: usize,
    /// Share of samples that never crossed τ (never admitted).
    pub never_share: f64,
    /// Quantiles of k* over all samples (linear interpolation, as numpy's default), a sample
    /// that never crossed ranking above every k: it is used at no k, as if its k* were past
    /// K. A quantile that reaches such a sample is `None` ("never"), so the median is `None`
    /// when half the samples never cross. The claims' k* medians rank them the same way.
    pub p10: Option<f64>,
    pub p25: Option<f64>,
    pub p50: Option<f64>,
    pub p75: Option<f64>,
    pub p90: Option<f64>,
}

/// Figures of one episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub index: usize,
    pub task: String,
    pub embodiment: Embodiment,
    pub gap_level: f32,
    pub seed: u64,
    pub steps: usize,
    pub duration_s: f64,
    pub success: bool,
    /// `None`: never replayed on the Panda.
    pub feasible: Option<bool>,
    pub failure: Option<String>,
    /// Grasp-point path length (m).
    pub path_length_m: f64,
    /// Peak grasp-point speed between 10 Hz steps (m/s).
    pub peak_speed_mps: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    pub episodes: usize,
    pub steps: usize,
    /// Episode count per task, sorted by name.
    pub tasks: BTreeMap<String, usize>,
    /// Episode count per embodiment.
    pub embodiments: BTreeMap<Embodiment, usize>,
    /// Share of episodes that succeeded in their own body; `None` for an empty dataset.
    pub success_rate: Option<f64>,
    /// Share of replayed episodes that the Panda could execute; `None` if none was replayed.
    pub robot_feasible_share: Option<f64>,
    /// Episodes with a replay label.
    pub replayed: usize,
    /// Replay failures by reason, sorted by reason.
    pub failures: BTreeMap<String, usize>,
    /// `None` if no episode stores k*.
    pub kstar: Option<KstarSummary>,
    pub per_episode: Vec<EpisodeSummary>,
}

/// Quantile `q` ∈ [0, 1] of sorted `v` by linear interpolation between order statistics.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    quantile_ranked(sorted, sorted.len(), q)
}

/// Quantile `q` of `n` values: `sorted` are the smallest, and the other `n − sorted.len()` rank
/// above them all with no value. `None` where the quantile reaches one of those, or if n = 0.
fn quantile_ranked(sorted: &[f64], n: usize, q: f64) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let pos = q * (n - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let (a, b) = (sorted.get(lo)?, sorted.get(hi)?);
    Some(a + (b - a) * (pos - lo as f64))
}

fn share(num: usize, den: usize) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

impl KstarSummary {
    /// `None` if no sample stores k*.
    pub fn from_samples(samples: impl IntoIterator<Item = Option<u16>>) -> Option<Self> {
        let mut n = 0;
        let mut crossed: Vec<f64> = Vec::new();
        for k in samples {
            n += 1;
            if let Some(k) = k {
                crossed.push(f64::from(k));
            }
        }
        if n == 0 {
            return None;
        }
        crossed.sort_by(f64::total_cmp);
        let q = |q| quantile_ranked(&crossed, n, q);
        Some(Self {
            samples: n,
            never_share: (n - crossed.len()) as f64 / n as f64,
            p10: q(0.10),
            p25: q(0.25),
            p50: q(0.50),
            p75: q(0.75),
            p90: q(0.90),
        })
    }
}

impl EpisodeSummary {
    pub fn new(index: usize, ep: &Episode) -> Self {
        Self {
            index,
            task: ep.meta.task.clone(),
            embodiment: ep.meta.embodiment,
            gap_level: ep.meta.gap_level,
            seed: ep.meta.seed,
            steps: ep.steps.len(),
            duration_s: ep.duration_s(),
            success: ep.meta.success,
            feasible: ep.meta.robot_feasible,
            failure: ep.meta.replay_failure.clone(),
            path_length_m: ep.path_length(),
            peak_speed_mps: ep.peak_speed(),
        }
    }
}

impl DatasetSummary {
    pub fn new(ds: &Dataset) -> Self {
        let per_episode: Vec<EpisodeSummary> = ds
            .episodes
            .iter()
            .enumerate()
            .map(|(i, e)| EpisodeSummary::new(i, e))
            .collect();
        let mut tasks = BTreeMap::new();
        let mut embodiments = BTreeMap::new();
        let mut failures = BTreeMap::new();
        for e in &ds.episodes {
            *tasks.entry(e.meta.task.clone()).or_insert(0) += 1;
            *embodiments.entry(e.meta.embodiment).or_insert(0) += 1;
            if let Some(f) = &e.meta.replay_failure {
                *failures.entry(f.clone()).or_insert(0) += 1;
            }
        }
        let successes = per_episode.iter().filter(|e| e.success).count();
        let replayed = per_episode.iter().filter(|e| e.feasible.is_some()).count();
        let feasible = per_episode
            .iter()
            .filter(|e| e.feasible == Some(true))
            .count();
        let kstar = KstarSummary::from_samples(
            ds.episodes
                .iter()
                .filter_map(|e| e.meta.kstar.as_ref())
                .flatten()
                .copied(),
        );
        Self {
            episodes: ds.len(),
            steps: ds.total_steps(),
            tasks,
            embodiments,
            success_rate: share(successes, ds.len()),
            robot_feasible_share: share(feasible, replayed),
            replayed,
            failures,
            kstar,
            per_episode,
        }
    }

    /// A plain-text report for people (the `--json` form is `serde_json` of `self`).
    pub fn to_text(&self) -> String {
        let pct = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{:.1}%", 100.0 * v));
        let mut s = String::new();
        let _ = writeln!(s, "episodes: {} ({} steps)", self.episodes, self.steps);
        let tasks: Vec<String> = self.tasks.iter().map(|(t, n)| format!("{t} {n}")).collect();
        let _ = writeln!(s, "tasks: {}", tasks.join(", "));
        let bodies: Vec<String> = self
            .embodiments
            .iter()
            .map(|(b, n)| format!("{b} {n}"))
            .collect();
        let _ = writeln!(s, "embodiments: {}", bodies.join(", "));
        let _ = writeln!(s, "success rate: {}", pct(self.success_rate));
        let _ = writeln!(
            s,
            "robot-feasible share: {} ({} replayed)",
            pct(self.robot_feasible_share),
            self.replayed
        );
        for (reason, n) in &self.failures {
            let _ = writeln!(s, "  replay failure `{reason}`: {n}");
        }
        if let Some(k) = &self.kstar {
            let q = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
            let _ = writeln!(
                s,
                "k*: {} samples, never {:.1}%, p10 {} p25 {} p50 {} p75 {} p90 {}",
                k.samples,
                100.0 * k.never_share,
                q(k.p10),
                q(k.p25),
                q(k.p50),
                q(k.p75),
                q(k.p90)
            );
        }
        let _ = writeln!(
            s,
            "{:>5} {:<14} {:<6} {:>5} {:>10} {:>5} {:>7} {:>8} {:>7} {:>7}  failure",
            "ep",
            "task",
            "body",
            "gap",
            "seed",
            "steps",
            "success",
            "feasible",
            "path_m",
            "peak_mps"
        );
        for e in &self.per_episode {
            let feasible = e.feasible.map_or("-", |f| if f { "yes" } else { "no" });
            let _ = writeln!(
                s,
                "{:>5} {:<14} {:<6} {:>5.2} {:>10} {:>5} {:>7} {:>8} {:>7.3} {:>7.3}  {}",
                e.index,
                e.task,
                e.embodiment,
                e.gap_level,
                e.seed,
                e.steps,
                if e.success { "yes" } else { "no" },
                feasible,
                e.path_length_m,
                e.peak_speed_mps,
                e.failure.as_deref().unwrap_or("")
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_linear() {
        // numpy.quantile([1, 2, 3, 4], [0.1, 0.25, 0.5, 0.75, 0.9]) = [1.3, 1.75, 2.5, 3.25, 3.7]
        let k = KstarSummary::from_samples([Some(4), Some(1), Some(3), Some(2)]).unwrap();
        assert_eq!((k.samples, k.never_share), (4, 0.0));
        let got = [k.p10, k.p25, k.p50, k.p75, k.p90].map(Option::unwrap);
        let want = [1.3, 1.75, 2.5, 3.25, 3.7];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
    }

    #[test]
    fn a_sample_that_never_crossed_ranks_above_every_k() {
        // numpy.quantile([1, 2, 3, 4, inf], [0.1, 0.25, 0.5]) = [1.4, 2, 3]; p75 lies at rank
        // 3 exactly (4), and p90 between 4 and inf: never.
        let k = KstarSummary::from_samples([Some(4), None, Some(1), Some(3), Some(2)]).unwrap();
        assert_eq!((k.samples, k.never_share), (5, 0.2));
        assert_eq!(
            [k.p25, k.p50, k.p75, k.p90],
            [Some(2.0), Some(3.0), Some(4.0), None]
        );
        assert!((k.p10.unwrap() - 1.4).abs() < 1e-12);
        // Half never cross: the median is never, though every crossing sample is at 0.
        let half = KstarSummary::from_samples([Some(0), Some(0), None, None]).unwrap();
        assert_eq!((half.p25, half.p50), (Some(0.0), None));
    }

    #[test]
    fn no_samples_and_never_crossed() {
        assert!(KstarSummary::from_samples([]).is_none());
        let k = KstarSummary::from_samples([None, None]).unwrap();
        assert_eq!(k.never_share, 1.0);
        assert_eq!(k.p50, None);
    }
}
