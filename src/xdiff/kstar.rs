//! k*: the smallest noise step from which a human chunk passes for a robot one (docs/design.md §9).
//!
//! Shapes: [`curves`] returns `[N][K]`, per human window the P(robot) averaged over M noise
//! draws at every k. [`kstar_from_curve`] turns one curve into `Option<u16>` (None = never
//! admitted); [`summarize`] turns `[N]` k* values into the docs/design.md §13 `kstar` JSON keys.
//!
//! τ = 0.5 − ε (ε = 0.05 by default): a calibrated classifier's averaged P(robot) for a truly
//! human sample approaches 0.5 from below and never crosses it (docs/design.md §9), so
//! the paper's literal 0.5 admits only by chance. Curves are kept so that the summaries at
//! every τ of [`REPORT_TAUS`] cost one pass over them, not another classifier run.
//!
//! All K steps are evaluated: a coarse grid with refinement ([`kstars_refined`]) was measured
//! and does not give the same k* (its doc has the numbers). Cost: N × K × M classifier rows,
//! ≈ 110 k rows/s for the default MLP on the shared 2-core machine (`cargo bench --bench
//! kstar`: 80 k rows at A = 10, C = 60 in 734 ms), so 10 k human windows take ≈ 75 s.

use serde::{Deserialize, Serialize};

use super::classifier::{Classifier, Result, XdiffError, normalize, window_shape};
use crate::diffusion::{NoiseSchedule, ObsActNormalizer, Window};

/// The thresholds studies report k* at (docs/design.md §9).
pub const REPORT_TAUS: [f32; 3] = [0.5, 0.45, 0.4];

/// How a window's curve becomes its k\*.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum KstarRule {
    /// Against the robot null ([`KstarConfig::null_level`]): k\* is the first k from which
    /// the window's curve, fitted monotone in k, stays at or above the `null_quantile` of the
    /// held-out robot windows' P(robot) at the same k, capped at τ when `null_cap`
    /// ([`kstar_vs_null`]).
    #[default]
    RobotNull,
    /// The paper's fixed threshold, made usable: the first k from which the raw averaged curve
    /// stays ≥ τ = 0.5 − ε ([`kstar_from_curve`]).
    Tau,
}

/// Knobs of the k* computation. Missing fields deserialize to the defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KstarConfig {
    /// Which rule turns curves into k\*.
    pub rule: KstarRule,
    /// q of the robot null: "robot-like at k" means a P(robot) at or above the q-quantile of
    /// the held-out robot windows' at k. In (0, 0.5]. 0.25: three robot windows in four pass
    /// (chosen on a validation seed, `docs/experiments/instrument.md`).
    pub null_quantile: f32,
    /// Cap the null's level at τ (`tau_eps`): a window whose P(robot) is at or above τ at k
    /// is robot-like there even when the null sits higher. Why: at high k every curve is
    /// flat near 0.5, and an uncapped null asks a human to beat robot windows by a hundredth
    /// there, which decides k* by the classifier's bias, not by the body
    /// (`docs/experiments/instrument.md`, "Session 19").
    pub null_cap: bool,
    /// ε of τ = 0.5 − ε for the τ rule and the sensitivity report, in [0, 0.5). 0.05 as in
    /// Ambient Diffusion Omni.
    pub tau_eps: f32,
    /// Noise draws M averaged per (window, k). 16: the averaged curve's standard error is a
    /// quarter of one draw's spread.
    pub draws: usize,
    /// Cross-fitting folds (episodes dealt round-robin); ≥ 3, capped by the episode count of
    /// either body. 5: with 5 robot demos, one robot episode scored per fold.
    pub folds: usize,
    /// Curves are measured every `k_stride` steps (and at K − 1); k\* between grid points is
    /// interpolated on the monotone fit. 4 keeps M = 16 at the cost of M = 4 on every step.
    pub k_stride: usize,
    /// Seed of the noise draws.
    pub seed: u64,
    /// Classifier rows per forward call (each a (window, k, draw) triple). 4096 keeps the
    /// matmuls large enough to be efficient and the buffers a few MB.
    pub batch: usize,
}

impl Default for KstarConfig {
    fn default() -> Self {
        Self {
            rule: KstarRule::RobotNull,
            null_quantile: 0.25,
            null_cap: NULL_CAP,
            tau_eps: 0.05,
            draws: 16,
            folds: 5,
            k_stride: 4,
            seed: 0,
            batch: 4096,
        }
    }
}

/// The default [`KstarConfig::null_cap`]. Chosen on validation data seeds
/// (docs/experiments/instrument.md, "Session 19").
pub const NULL_CAP: bool = true;

impl KstarConfig {
    /// τ = 0.5 − ε.
    pub fn tau(&self) -> f32 {
        0.5 - self.tau_eps
    }

    /// `[|ks|]`: "robot-like at k" under [`KstarRule::RobotNull`]: the null's
    /// `null_quantile` at each step ([`null_levels`]), capped at τ when `null_cap`.
    pub fn null_level(&self, robot: &[Vec<f32>]) -> Vec<f32> {
        let mut level = null_levels(robot, self.null_quantile);
        if self.null_cap {
            let tau = self.tau();
            level.iter_mut().for_each(|l| *l = l.min(tau));
        }
        level
    }

    /// Range checks, naming the field.
    pub fn validate(&self) -> Result<()> {
        if !(0.0..0.5).contains(&self.tau_eps) {
            return Err(XdiffError::config(
                "kstar.tau_eps",
                format!("must be in [0, 0.5), got {}", self.tau_eps),
            ));
        }
        if !(self.null_quantile > 0.0 && self.null_quantile <= 0.5) {
            return Err(XdiffError::config(
                "kstar.null_quantile",
                format!("must be in (0, 0.5], got {}", self.null_quantile),
            ));
        }
        if self.folds < 3 || self.k_stride == 0 {
            return Err(XdiffError::config(
                "kstar.folds/k_stride",
                format!(
                    "folds must be ≥ 3 and k_stride ≥ 1, got {} / {}",
                    self.folds, self.k_stride
                ),
            ));
        }
        if self.draws == 0 || self.batch == 0 {
            return Err(XdiffError::config(
                "kstar.draws/batch",
                format!("must be ≥ 1, got {} / {}", self.draws, self.batch),
            ));
        }
        Ok(())
    }
}

const DOMAIN_CURVE: u64 = 0x5844_4946_4b01;

/// `[N][K]`: for each of `human_windows` (raw units) the P(robot) averaged over `cfg.draws`
/// noise draws at every k. The noise of (window i, k, draw m) depends only on
/// `(cfg.seed, i, k, m)`, so the result is the same for any batch size or thread count.
pub fn curves(
    classifier: &Classifier,
    human_windows: &[Window],
    norm: &ObsActNormalizer,
    schedule: &NoiseSchedule,
    cfg: &KstarConfig,
) -> Result<Vec<Vec<f32>>> {
    let ks: Vec<usize> = (0..schedule.len()).collect();
    curves_at(classifier, human_windows, norm, schedule, cfg, &ks)
}

/// Like [`curves`], but only at the steps `ks` (each `< K`): `[N][|ks|]`.
pub fn curves_at(
    classifier: &Classifier,
    human_windows: &[Window],
    norm: &ObsActNormalizer,
    schedule: &NoiseSchedule,
    cfg: &KstarConfig,
    ks: &[usize],
) -> Result<Vec<Vec<f32>>> {
    cfg.validate()?;
    if schedule != classifier.schedule() {
        return Err(XdiffError::config(
            "kstar.schedule",
            "differs from the schedule the classifier was trained with",
        ));
    }
    if let Some(&k) = ks.iter().find(|&&k| k >= schedule.len()) {
        return Err(XdiffError::config(
            "kstar.ks",
            format!("step {k} is outside 0..{}", schedule.len()),
        ));
    }
    if human_windows.is_empty() {
        return Ok(Vec::new());
    }
    let refs: Vec<&Window> = human_windows.iter().collect();
    let shape = window_shape(&refs, norm, "human_windows")?;
    if shape != classifier.shape() {
        return Err(XdiffError::data(
            "human_windows",
            format!(
                "shape {shape:?} differs from the classifier's {:?}",
                classifier.shape()
            ),
        ));
    }
    let data = normalize(&refs, norm);
    let m = cfg.draws;
    let p = classifier.p_grid(&data, ks, m, cfg.seed, DOMAIN_CURVE, cfg.batch)?;
    Ok(p.chunks(ks.len() * m)
        .map(|row| {
            row.chunks(m)
                .map(|d| (d.iter().map(|&v| v as f64).sum::<f64>() / m as f64) as f32)
                .collect()
        })
        .collect())
}

/// k* at each of `taus` from a coarse k-grid with refinement: the curve is evaluated at
/// `k = 0, stride, 2·stride, …` and `K − 1`; where the coarse curve crosses τ for good between
/// grid points `g_{j−1} < g_j`, every k in between is evaluated too. Returns `[|taus|][N]`.
///
/// **Approximate; k* for gating comes from [`curves`].** It is exact (same noise as
/// [`curves`]) only when the curve does not dip below τ strictly between two grid points
/// above the crossing, and learned curves near τ do dip: measured on the kstar tests'
/// shifted sets (offsets 0.1 and 0.2, default MLP), stride 10 gave the full-curve k* for only
/// 45–49 % of samples at τ = 0.45 (max |Δk*| 62–77) for a 3.6–4× speed-up, so the grid
/// was not adopted. Kept to reproduce that measurement (`measure_arch_and_grid`). Cost per
/// window ≈ `K / stride + |taus| · (stride − 1)` rows × M instead of K × M.
pub fn kstars_refined(
    classifier: &Classifier,
    human_windows: &[Window],
    norm: &ObsActNormalizer,
    schedule: &NoiseSchedule,
    cfg: &KstarConfig,
    taus: &[f32],
    stride: usize,
) -> Result<Vec<Vec<Option<u16>>>> {
    let kn = schedule.len();
    if stride == 0 || stride >= kn {
        return Err(XdiffError::config(
            "kstar.stride",
            format!("must be in 1..{kn}, got {stride}"),
        ));
    }
    let mut grid: Vec<usize> = (0..kn).step_by(stride).collect();
    if grid.last() != Some(&(kn - 1)) {
        grid.push(kn - 1);
    }
    let coarse = curves_at(classifier, human_windows, norm, schedule, cfg, &grid)?;
    // Per τ and window: None (never), Some(Ok(k)) (settled on the grid) or Some(Err(j)) (the
    // crossing lies in (grid[j−1], grid[j]]).
    let coarse_k: Vec<Vec<Option<Result<u16, usize>>>> = taus
        .iter()
        .map(|&t| {
            coarse
                .iter()
                .map(|c| {
                    kstar_from_curve(c, t).map(|j| match j as usize {
                        0 => Ok(0),
                        j if grid[j] == grid[j - 1] + 1 => Ok(grid[j] as u16),
                        j => Err(j),
                    })
                })
                .collect()
        })
        .collect();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for i in 0..human_windows.len() {
        let mut ks: Vec<usize> = coarse_k
            .iter()
            .filter_map(|per| match per[i] {
                Some(Err(j)) => Some(grid[j - 1] + 1..grid[j]),
                _ => None,
            })
            .flatten()
            .collect();
        ks.sort_unstable();
        ks.dedup();
        pairs.extend(ks.into_iter().map(|k| (i, k)));
    }
    let refs: Vec<&Window> = human_windows.iter().collect();
    let data = normalize(&refs, norm);
    let m = cfg.draws;
    let fine = classifier.p_pairs(&data, &pairs, m, cfg.seed, DOMAIN_CURVE, cfg.batch)?;
    let mut value: std::collections::HashMap<(usize, usize), f32> =
        std::collections::HashMap::with_capacity(pairs.len());
    for (p, d) in pairs.iter().zip(fine.chunks(m)) {
        value.insert(
            *p,
            (d.iter().map(|&v| v as f64).sum::<f64>() / m as f64) as f32,
        );
    }
    Ok(taus
        .iter()
        .zip(&coarse_k)
        .map(|(&t, per)| {
            per.iter()
                .enumerate()
                .map(|(i, c)| match *c {
                    None => None,
                    Some(Ok(k)) => Some(k),
                    Some(Err(j)) => {
                        // Walk down from grid[j] (≥ τ) while the fine values stay ≥ τ.
                        let mut k = grid[j];
                        while k > grid[j - 1] + 1 && value.get(&(i, k - 1)).is_some_and(|&p| p >= t)
                        {
                            k -= 1;
                        }
                        Some(k as u16)
                    }
                })
                .collect()
        })
        .collect())
}

/// The smallest k from which `curve` stays ≥ `tau` for every larger k; `None` if its last
/// value is below `tau` (never admitted) or the curve is empty. NaN counts as below.
pub fn kstar_from_curve(curve: &[f32], tau: f32) -> Option<u16> {
    // `p < tau || p.is_nan()`: NaN is "not passing".
    match curve.iter().rposition(|&p| p < tau || p.is_nan()) {
        None if curve.is_empty() => None,
        None => Some(0),
        Some(last_below) if last_below + 1 < curve.len() => Some((last_below + 1) as u16),
        Some(_) => None,
    }
}

/// k* for every curve at `tau`.
pub fn kstars(curves: &[Vec<f32>], tau: f32) -> Vec<Option<u16>> {
    curves.iter().map(|c| kstar_from_curve(c, tau)).collect()
}

/// Quantiles of k* over all samples, a never-crossing one ranking above every k; a quantile
/// that reaches one is null (`data::KstarSummary`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub p10: Option<f64>,
    pub p25: Option<f64>,
    pub p50: Option<f64>,
    pub p75: Option<f64>,
    pub p90: Option<f64>,
}

/// The k* distribution at one τ (docs/design.md §13 keys `kstar`, `never_share`, `admitted_by_k`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KstarSummary {
    /// The threshold; NaN when the rule has no single τ (robot-null), which JSON stores as
    /// null, so null reads back as NaN (a study's k* cache entry is this JSON).
    #[serde(deserialize_with = "nan_from_null")]
    pub tau: f32,
    /// Human samples summarized.
    pub samples: usize,
    /// Quantiles (linear interpolation, numpy's default) over all samples, never-crossing ones
    /// ranked last (null where a quantile reaches them).
    pub kstar: Quantiles,
    /// Share of samples that never cross (never used in training).
    pub never_share: f64,
    /// `[K]`: share of all samples admitted at step k, i.e. with k* ≤ k.
    pub admitted_by_k: Vec<f64>,
}

/// Reads a float that serde_json wrote as null because it was NaN.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// Summarizes `kstars` at `tau` over `k_steps` (= K) steps.
pub fn summarize(kstars: &[Option<u16>], tau: f32, k_steps: usize) -> KstarSummary {
    let n = kstars.len();
    let mut hist = vec![0usize; k_steps];
    for &k in kstars.iter().flatten() {
        if (k as usize) < k_steps {
            hist[k as usize] += 1;
        }
    }
    let mut acc = 0usize;
    let admitted_by_k = hist
        .iter()
        .map(|&h| {
            acc += h;
            if n == 0 { 0.0 } else { acc as f64 / n as f64 }
        })
        .collect();
    // The quantiles and never-share are the dataset summary's (`xdiff inspect`), so a stored
    // k* reads the same in both places.
    let d = crate::data::KstarSummary::from_samples(kstars.iter().copied());
    KstarSummary {
        tau,
        samples: n,
        kstar: d.as_ref().map_or_else(Quantiles::default, |d| Quantiles {
            p10: d.p10,
            p25: d.p25,
            p50: d.p50,
            p75: d.p75,
            p90: d.p90,
        }),
        never_share: d.map_or(0.0, |d| d.never_share),
        admitted_by_k,
    }
}

/// One summary per τ from the same curves (`[N][K]`), e.g. at [`REPORT_TAUS`].
pub fn summaries(curves: &[Vec<f32>], taus: &[f32]) -> Vec<KstarSummary> {
    let k_steps = curves.first().map_or(0, Vec::len);
    taus.iter()
        .map(|&t| summarize(&kstars(curves, t), t, k_steps))
        .collect()
}

/// `[|ks|]`: the `q`-quantile (linear interpolation) of the robot null curves at each step.
pub fn null_levels(robot: &[Vec<f32>], q: f32) -> Vec<f32> {
    let nk = robot.first().map_or(0, Vec::len);
    (0..nk)
        .map(|k| {
            let mut v: Vec<f64> = robot.iter().map(|c| c[k] as f64).collect();
            v.sort_by(f64::total_cmp);
            crate::data::quantile_sorted(&v, q as f64).unwrap_or(0.5) as f32
        })
        .collect()
}

/// The non-decreasing least-squares fit of `v` (pool adjacent violators).
pub fn isotonic_increasing(v: &[f64]) -> Vec<f64> {
    // Blocks of (mean, weight), merged while the last two are out of order.
    let mut blocks: Vec<(f64, usize)> = Vec::with_capacity(v.len());
    for &x in v {
        blocks.push((x, 1));
        while blocks.len() > 1 {
            let (b, nb) = blocks[blocks.len() - 1];
            let (a, na) = blocks[blocks.len() - 2];
            if a <= b {
                break;
            }
            blocks.pop();
            let n = na + nb;
            *blocks.last_mut().expect("two blocks") =
                ((a * na as f64 + b * nb as f64) / n as f64, n);
        }
    }
    blocks
        .into_iter()
        .flat_map(|(m, n)| std::iter::repeat_n(m, n))
        .collect()
}

/// k\* of one curve against the robot null: the margin `curve − level` on the grid `ks`,
/// fitted non-decreasing in k so that one late dip does not decide, first reaches 0; between
/// two grid points the fitted margin is interpolated linearly. `None` if the fitted margin is
/// still below 0 at the last step (never robot-like). NaN counts as not passing.
pub fn kstar_vs_null(curve: &[f32], level: &[f32], ks: &[usize]) -> Option<u16> {
    if curve.is_empty() || curve.len() != level.len() || curve.len() != ks.len() {
        return None;
    }
    let margin: Vec<f64> = curve
        .iter()
        .zip(level)
        .map(|(&c, &l)| if c.is_nan() { -1.0 } else { (c - l) as f64 })
        .collect();
    let fit = isotonic_increasing(&margin);
    let j = fit.iter().position(|&m| m >= 0.0)?;
    if j == 0 {
        return Some(ks[0] as u16);
    }
    let (a, b) = (fit[j - 1], fit[j]);
    let t = -a / (b - a).max(1e-12);
    let k = ks[j - 1] as f64 + t * (ks[j] - ks[j - 1]) as f64;
    Some((k.ceil() as usize).clamp(ks[j - 1] + 1, ks[j]) as u16)
}

/// k\* of one grid curve at the τ rule, in steps (not grid indices).
pub fn kstar_tau_on_grid(curve: &[f32], tau: f32, ks: &[usize]) -> Option<u16> {
    kstar_from_curve(curve, tau).map(|j| ks[j as usize] as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_null_summary_round_trips_through_json() {
        // The robot-null rule has no single τ: NaN, written as null, must read back.
        let s = summarize(&[Some(0), None, Some(3)], f32::NAN, 8);
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"tau\":null"), "{text}");
        let back: KstarSummary = serde_json::from_str(&text).unwrap();
        assert!(back.tau.is_nan());
        assert_eq!(back.admitted_by_k, s.admitted_by_k);
        let t: KstarSummary =
            serde_json::from_str(&serde_json::to_string(&summarize(&[Some(1)], 0.45, 4)).unwrap())
                .unwrap();
        assert_eq!(t.tau, 0.45);
    }
}
