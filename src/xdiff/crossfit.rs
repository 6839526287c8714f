//! Cross-fitted P(robot) curves: every window, robot or human, scored by a classifier that
//! never trained on its episode, and never selected its checkpoint on it.
//!
//! Episodes of each embodiment are dealt round-robin into F folds (sorted by episode index).
//! Fold f's classifier trains on the other F − 2 folds, keeps the checkpoint with the lowest
//! balanced BCE on fold f + 1 (mod F), and scores fold f. So the held-out robot windows form a
//! *robot null*: what "robot-like" looks like at each k to a classifier of this data size that
//! has not seen them ([`super::kstar::null_levels`]), and the reported recall curves are
//! measured on windows that neither trained nor selected the classifier that scored them.
//!
//! Shapes: curves are `[N][|ks|]`, the P(robot) of each window averaged over M noise draws at
//! each step of the grid `ks` (every `k_stride`-th step, and K − 1).

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::classifier::{
    Classifier, ClassifierConfig, FitReport, Result, XdiffError, normalize, solo_threads,
};
use super::kstar::KstarConfig;
use crate::diffusion::{NoiseSchedule, ObsActNormalizer, Window};
use crate::policy_data::{HUMAN_TAG, ROBOT_TAG};

/// How many standard errors above chance the classifiers' balanced accuracy on their own
/// training windows (at k = 0, pooled over folds) must lie. Below that they could not even
/// fit their data, and their "cannot tell" says nothing about the bodies: they have failed.
/// A classifier that fits its training windows but not held-out ones has found the bodies
/// indistinguishable, which is a result, not a failure.
pub const FIT_Z: f64 = 3.0;

const DOMAIN_NULL: u64 = 0x5844_4946_4b02;
const DOMAIN_HUMAN: u64 = 0x5844_4946_4b01;

/// What the cross-fitted classifiers measured, on held-out windows only.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClassifierSummary {
    /// Folds (one classifier each).
    pub folds: usize,
    /// The classifiers could not fit their own training windows (pooled fit accuracy less
    /// than [`FIT_Z`] standard errors above chance): the method falls back (see `fallback` in
    /// the k\* report).
    pub failed: bool,
    /// Per fold: balanced accuracy at k = 0 on its own training windows.
    pub fit_accuracy: Vec<f64>,
    /// Per fold: the optimizer step of the kept checkpoint.
    pub selected_step: Vec<u64>,
    /// The steps the curves below are measured at.
    pub ks: Vec<usize>,
    /// Share of held-out robot (noise-draw, window) pairs with P(robot) ≥ 0.5, per step of `ks`.
    pub recall_robot_by_k: Vec<f64>,
    /// Share of held-out human pairs with P(robot) < 0.5, per step of `ks`.
    pub recall_human_by_k: Vec<f64>,
    /// Mean P(robot) of held-out robot windows, per step of `ks`.
    pub mean_p_robot_by_k: Vec<f64>,
    /// Mean P(robot) of held-out human windows, per step of `ks`.
    pub mean_p_human_by_k: Vec<f64>,
    /// Balanced accuracy (mean of the two recalls), per step of `ks`.
    pub accuracy_by_k: Vec<f64>,
    /// Windows scored: robot, human.
    pub windows: [usize; 2],
    /// Wall time of the classifier fits and of the curves (s).
    pub fit_s: f64,
    pub curves_s: f64,
}

/// The curves of every window and what the classifiers measured.
#[derive(Clone, Debug)]
pub struct CrossFit {
    /// Robot windows' curves, in input order: the robot null.
    pub robot: Vec<Vec<f32>>,
    /// Human windows' curves, in input order.
    pub human: Vec<Vec<f32>>,
    pub summary: ClassifierSummary,
}

/// The grid of steps: `0, stride, 2·stride, …` and `K − 1`.
pub fn k_grid(k_steps: usize, stride: usize) -> Vec<usize> {
    let mut ks: Vec<usize> = (0..k_steps).step_by(stride.max(1)).collect();
    if k_steps > 0 && ks.last() != Some(&(k_steps - 1)) {
        ks.push(k_steps - 1);
    }
    ks
}

/// Fold of each episode of one embodiment: round-robin over the sorted episode indices.
fn folds_of(windows: &[Window], tag: u32, folds: usize) -> BTreeMap<usize, usize> {
    let mut eps: Vec<usize> = windows
        .iter()
        .filter(|w| w.tag == tag)
        .map(|w| w.episode)
        .collect();
    eps.sort_unstable();
    eps.dedup();
    eps.into_iter()
        .enumerate()
        .map(|(p, e)| (e, p % folds))
        .collect()
}

/// Cross-fits `cfg.folds` classifiers on `robot` and `human` windows (raw units, tagged) and
/// scores every window on the `kcfg.k_stride` grid with `kcfg.draws` noise draws.
///
/// Needs at least 3 episodes of each embodiment (train, select, score); the fold count is
/// capped at the smaller episode count. Deterministic for any thread count: folds train on
/// one thread each, and a window's noise depends only on `(kcfg.seed, fold, window, k, draw)`.
/// `cfg.frames` must name the windows' frames (the default is as recorded), and
/// `cfg.keypoints` is not read here: [`crate::method::compute_kstar`] applies both.
pub fn cross_fit(
    cfg: &ClassifierConfig,
    kcfg: &KstarConfig,
    robot: &[Window],
    human: &[Window],
    norm: &ObsActNormalizer,
    schedule: &NoiseSchedule,
) -> Result<CrossFit> {
    kcfg.validate()?;
    let all: Vec<Window> = robot.iter().chain(human).cloned().collect();
    let count = |tag| folds_of(&all, tag, 1).len();
    let (nr, nh) = (count(ROBOT_TAG), count(HUMAN_TAG));
    let f = kcfg.folds.min(nr).min(nh);
    if f < 3 {
        return Err(XdiffError::config(
            "kstar.folds",
            format!(
                "cross-fitting needs ≥ 3 folds (train, select, score) and ≥ 3 episodes of each body; got folds = {}, {nr} robot and {nh} human episodes",
                kcfg.folds
            ),
        ));
    }
    if robot.iter().any(|w| w.tag != ROBOT_TAG) || human.iter().any(|w| w.tag != HUMAN_TAG) {
        return Err(XdiffError::data(
            "windows.tag",
            "robot windows must carry the robot tag and human windows the human tag",
        ));
    }
    let fold_r = folds_of(&all, ROBOT_TAG, f);
    let fold_h = folds_of(&all, HUMAN_TAG, f);
    let fold_of = |w: &Window| {
        if w.tag == ROBOT_TAG {
            fold_r[&w.episode]
        } else {
            fold_h[&w.episode]
        }
    };
    let in_fold = |ws: &[Window], g: usize| -> Vec<usize> {
        (0..ws.len()).filter(|&i| fold_of(&ws[i]) == g).collect()
    };

    // Fit one classifier per fold, two folds at a time on two threads.
    let t0 = Instant::now();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let workers = rayon::current_num_threads().clamp(1, f);
    let fits = solo_threads(workers, |_| {
        let mut mine: Vec<(usize, Result<(Classifier, FitReport)>)> = Vec::new();
        loop {
            let g = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if g >= f {
                return mine;
            }
            let sel = (g + 1) % f;
            let train: Vec<&Window> = all
                .iter()
                .filter(|w| {
                    let h = fold_of(w);
                    h != g && h != sel
                })
                .collect();
            let pick = |tag: u32| -> Vec<&Window> {
                all.iter()
                    .filter(|w| w.tag == tag && fold_of(w) == sel)
                    .collect()
            };
            let (sr, sh) = (pick(ROBOT_TAG), pick(HUMAN_TAG));
            let fold_cfg = ClassifierConfig {
                seed: cfg.seed ^ (g as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                ..cfg.clone()
            };
            mine.push((
                g,
                Classifier::fit(&fold_cfg, &train, Some([&sr, &sh]), norm, schedule),
            ));
        }
    })?;
    let mut fits: Vec<(usize, Result<(Classifier, FitReport)>)> =
        fits.into_iter().flatten().collect();
    fits.sort_by_key(|(g, _)| *g);
    let mut classifiers = Vec::with_capacity(f);
    let mut reports = Vec::with_capacity(f);
    for (_, r) in fits {
        let (c, rep) = r?;
        classifiers.push(c);
        reports.push(rep);
    }
    let fit_s = t0.elapsed().as_secs_f64();

    // Score every window with its own fold's classifier.
    let t1 = Instant::now();
    let ks = k_grid(schedule.len(), kcfg.k_stride);
    let m = kcfg.draws;
    let nk = ks.len();
    let mut acc = Tally::new(nk);
    let mut score = |ws: &[Window], tag: usize, domain: u64| -> Result<Vec<Vec<f32>>> {
        let mut out = vec![Vec::new(); ws.len()];
        for (g, clf) in classifiers.iter().enumerate() {
            let idx = in_fold(ws, g);
            if idx.is_empty() {
                continue;
            }
            let refs: Vec<&Window> = idx.iter().map(|&i| &ws[i]).collect();
            let data = normalize(&refs, norm);
            let p = clf.p_grid(
                &data,
                &ks,
                m,
                kcfg.seed ^ (g as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
                domain,
                kcfg.batch,
            )?;
            for (j, &i) in idx.iter().enumerate() {
                let row = &p[j * nk * m..(j + 1) * nk * m];
                out[i] = row
                    .chunks(m)
                    .map(|d| (d.iter().map(|&v| v as f64).sum::<f64>() / m as f64) as f32)
                    .collect();
                acc.add(tag, row, m);
            }
        }
        Ok(out)
    };
    let robot_curves = score(robot, 0, DOMAIN_NULL)?;
    let human_curves = score(human, 1, DOMAIN_HUMAN)?;
    let curves_s = t1.elapsed().as_secs_f64();

    let fit_accuracy: Vec<f64> = reports.iter().map(|r| r.fit_accuracy).collect();
    let mean_fit = fit_accuracy.iter().sum::<f64>() / f as f64;
    // Balanced accuracy of a chance classifier: variance ≤ (1/4)(1/(4 n_r) + 1/(4 n_h)) per
    // fold; the pooled mean's is the mean of those over F.
    let var = reports
        .iter()
        .map(|r| {
            let [a, b] = r.fit_windows.map(|n| n.max(1) as f64);
            0.0625 * (1.0 / a + 1.0 / b)
        })
        .sum::<f64>()
        / (f * f) as f64;
    let fit_z = (mean_fit - 0.5) / var.sqrt().max(1e-12);
    let (recall_robot_by_k, recall_human_by_k) = (acc.recall(0), acc.recall(1));
    let summary = ClassifierSummary {
        folds: f,
        failed: fit_z.is_nan() || fit_z < FIT_Z,
        selected_step: reports.iter().map(|r| r.selected_step).collect(),
        fit_accuracy,
        accuracy_by_k: recall_robot_by_k
            .iter()
            .zip(&recall_human_by_k)
            .map(|(r, h)| 0.5 * (r + h))
            .collect(),
        recall_robot_by_k,
        recall_human_by_k,
        mean_p_robot_by_k: acc.mean(0),
        mean_p_human_by_k: acc.mean(1),
        ks,
        windows: [robot.len(), human.len()],
        fit_s,
        curves_s,
    };
    Ok(CrossFit {
        robot: robot_curves,
        human: human_curves,
        summary,
    })
}

/// Running sums per embodiment and step: P(robot) and "classified as its own body".
struct Tally {
    p: [Vec<f64>; 2],
    hit: [Vec<f64>; 2],
    n: [usize; 2],
}

impl Tally {
    fn new(nk: usize) -> Self {
        Self {
            p: [vec![0.0; nk], vec![0.0; nk]],
            hit: [vec![0.0; nk], vec![0.0; nk]],
            n: [0, 0],
        }
    }

    /// One window's `[|ks| · M]` draws; `tag` 0 = robot, 1 = human.
    fn add(&mut self, tag: usize, row: &[f32], m: usize) {
        for (k, d) in row.chunks(m).enumerate() {
            for &v in d {
                self.p[tag][k] += v as f64;
                if (v >= 0.5) == (tag == 0) {
                    self.hit[tag][k] += 1.0;
                }
            }
        }
        self.n[tag] += m;
    }

    fn recall(&self, tag: usize) -> Vec<f64> {
        let n = self.n[tag].max(1) as f64;
        self.hit[tag].iter().map(|v| v / n).collect()
    }

    fn mean(&self, tag: usize) -> Vec<f64> {
        let n = self.n[tag].max(1) as f64;
        self.p[tag].iter().map(|v| v / n).collect()
    }
}
