//! The statistics the claims rest on: exact paired tests on shared test seeds, a hierarchical
//! bootstrap over training seeds and rollouts, Holm's correction, equivalence by two one-sided
//! tests, and the smallest effect a study had the power to see.
//!
//! Every method of a (task, gap, seed) cell is rolled out on the same test seeds, so two methods
//! are compared rollout by rollout (paired), never by overlapping intervals. The bootstrap is
//! seeded: the same results give the same intervals on every machine and thread count.

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// z of the two-sided 5 % level, Φ⁻¹(0.975).
pub const Z_975: f64 = 1.959_963_984_540_054;
/// z of 80 % power, Φ⁻¹(0.8).
pub const Z_80: f64 = 0.841_621_233_572_914_3;
/// z of a one-sided 5 % level, Φ⁻¹(0.95) (each half of an equivalence test).
pub const Z_95: f64 = 1.644_853_626_951_472_2;

/// The standard normal CDF Φ.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Two-sided exact McNemar test: `b` pairs where only A succeeded, `c` where only B did. Under
/// "no difference" each discordant pair is a fair coin, so the p-value is the two-sided
/// binomial tail of min(b, c) in b + c draws (1 when there is no discordant pair).
pub fn mcnemar_exact(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // ln C(n, i) − n ln 2, summed in linear space from the largest term down.
    let ln_half_n = n as f64 * std::f64::consts::LN_2;
    let ln_choose = |i: usize| {
        libm::lgamma(n as f64 + 1.0)
            - libm::lgamma(i as f64 + 1.0)
            - libm::lgamma((n - i) as f64 + 1.0)
    };
    let tail: f64 = (0..=k).map(|i| (ln_choose(i) - ln_half_n).exp()).sum();
    (2.0 * tail).min(1.0)
}

/// Holm's step-down adjustment of `p` (family-wise error at the nominal level): the adjusted
/// p-values, in the input order.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// Two one-sided tests of |effect| < `margin` from an estimate and its standard error: the
/// larger of the two one-sided p-values (equivalence is shown when it is below the level).
pub fn tost(estimate: f64, se: f64, margin: f64) -> f64 {
    if se <= 0.0 {
        return if estimate.abs() < margin { 0.0 } else { 1.0 };
    }
    let lower = 1.0 - normal_cdf((estimate + margin) / se);
    let upper = normal_cdf((estimate - margin) / se);
    lower.max(upper)
}

/// The smallest true effect a two-sided 5 % test detects with 80 % power, given the standard
/// error of its estimate.
pub fn mde80(se: f64) -> f64 {
    (Z_975 + Z_80) * se
}

/// The power of a two-sided 5 % z-test to detect a true effect `effect`, given the standard
/// error of its estimate (both tails counted).
pub fn power(effect: f64, se: f64) -> f64 {
    if se <= 0.0 {
        return if effect != 0.0 { 1.0 } else { 0.0 };
    }
    let z = effect.abs() / se;
    normal_cdf(z - Z_975) + normal_cdf(-z - Z_975)
}

/// z of a one-sided 10 % level, Φ⁻¹(0.9): equivalence at a true difference of 0 has 80 %
/// power when the margin is at least `Z_95 + Z_90` standard errors.
pub const Z_90: f64 = 1.281_551_565_544_600_4;

/// The power of two one-sided 5 % z-tests within ±`margin` to show equivalence when the true
/// difference is `delta`: P(−margin + z·se < estimate < margin − z·se), both bounds counted.
pub fn tost_power(delta: f64, se: f64, margin: f64) -> f64 {
    if se <= 0.0 {
        return if delta.abs() < margin { 1.0 } else { 0.0 };
    }
    let d = delta.abs();
    (normal_cdf((margin - d) / se - Z_95) + normal_cdf((margin + d) / se - Z_95) - 1.0).max(0.0)
}

/// The largest true |difference| that two one-sided 5 % tests within ±`margin` show
/// equivalent with 80 % power ([`tost_power`]), given the standard error of the estimate;
/// `None` when even a true difference of 0 has less (the margin is under `Z_95 + Z_90`
/// standard errors).
pub fn equivalence_reach80(se: f64, margin: f64) -> Option<f64> {
    if tost_power(0.0, se, margin) < 0.8 {
        return None;
    }
    // The power falls as |delta| grows from 0 to the margin: bisect for where it is 0.8.
    let (mut lo, mut hi) = (0.0, margin);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if tost_power(mid, se, margin) >= 0.8 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}

/// Two methods' rollouts of one (task, gap, training seed) cell, on the same test seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct PairedRollouts {
    pub a: Vec<bool>,
    pub b: Vec<bool>,
}

impl PairedRollouts {
    /// Pairs of the two success vectors; the shorter length when they differ.
    pub fn new(a: &[bool], b: &[bool]) -> Self {
        let n = a.len().min(b.len());
        Self {
            a: a[..n].to_vec(),
            b: b[..n].to_vec(),
        }
    }

    /// Success of A minus success of B.
    pub fn difference(&self) -> f64 {
        let n = self.a.len().max(1) as f64;
        let (a, b) = (count(&self.a), count(&self.b));
        (a as f64 - b as f64) / n
    }

    /// (only A succeeded, only B succeeded).
    pub fn discordant(&self) -> (usize, usize) {
        self.a.iter().zip(&self.b).fold((0, 0), |(x, y), (&a, &b)| {
            (x + (a && !b) as usize, y + (b && !a) as usize)
        })
    }

    /// The exact McNemar p-value of this cell.
    pub fn mcnemar(&self) -> f64 {
        let (b, c) = self.discordant();
        mcnemar_exact(b, c)
    }
}

fn count(v: &[bool]) -> usize {
    v.iter().filter(|&&s| s).count()
}

/// A pooled effect with its uncertainty.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Effect {
    /// The point estimate.
    pub effect: f64,
    /// 95 % percentile interval of the bootstrap.
    pub ci95: [f64; 2],
    /// The bootstrap's standard deviation of the estimate.
    pub se: f64,
    /// Two-sided p-value of "no effect": twice the bootstrap share on the far side of 0 (at
    /// least 1 / draws).
    pub p_value: f64,
    /// [`mde80`] of `se`.
    pub mde80: f64,
}

/// One training seed's paired rollouts in each stratum (for example each gap) of a cluster;
/// `None` where the seed has no cell in that stratum. The strata of one seed share their test
/// seeds, so rollout i is the same start in every stratum.
pub type SeedStrata = Vec<Option<PairedRollouts>>;

/// The effect of A against B pooled over `clusters` (for example tasks), each a list of
/// training seeds with their paired rollouts per stratum (for example per gap): the mean over
/// every (cluster, stratum) of the mean over seeds of the success difference. The bootstrap
/// resamples, within each cluster, the training seeds and then the rollouts, each drawn once
/// for all strata of a seed (pairs kept together). So the spread between training seeds, the
/// binomial noise of the rollouts, and what one seed or one start shares across the strata
/// (a robot-only policy reused at every gap, say) all enter the interval. `None` when no
/// stratum has a rollout.
pub fn paired_bootstrap(clusters: &[Vec<SeedStrata>], draws: usize, seed: u64) -> Option<Effect> {
    let clusters: Vec<&Vec<SeedStrata>> = clusters
        .iter()
        .filter(|c| c.iter().flatten().flatten().any(|p| !p.a.is_empty()))
        .collect();
    if clusters.is_empty() {
        return None;
    }
    let strata = |c: &[SeedStrata]| c.iter().map(Vec::len).max().unwrap_or(0);
    // The mean over (cluster, stratum) units of `per_seed`, averaged over the seeds `picks`
    // (indices into the cluster's seeds, with repeats) that have the stratum.
    let estimate = |picks: &[Vec<usize>], per_seed: &dyn Fn(usize, usize, usize) -> f64| {
        let (mut sum, mut units) = (0.0, 0usize);
        for (ci, c) in clusters.iter().enumerate() {
            for g in 0..strata(c) {
                let (mut s, mut n) = (0.0, 0usize);
                for (draw, &j) in picks[ci].iter().enumerate() {
                    if matches!(c[j].get(g), Some(Some(p)) if !p.a.is_empty()) {
                        s += per_seed(ci, draw, g);
                        n += 1;
                    }
                }
                if n > 0 {
                    sum += s / n as f64;
                    units += 1;
                }
            }
        }
        (units > 0).then(|| sum / units as f64)
    };
    let every_seed: Vec<Vec<usize>> = clusters.iter().map(|c| (0..c.len()).collect()).collect();
    let point = estimate(&every_seed, &|ci, j, g| {
        clusters[ci][j][g]
            .as_ref()
            .map_or(0.0, PairedRollouts::difference)
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut samples = Vec::with_capacity(draws.max(1));
    for _ in 0..draws.max(1) {
        // Per cluster: the drawn seeds, and per drawn seed the difference in each stratum
        // over one shared draw of rollout indices.
        let mut picks = Vec::with_capacity(clusters.len());
        let mut diffs: Vec<Vec<Vec<f64>>> = Vec::with_capacity(clusters.len());
        for c in &clusters {
            let mut seeds = Vec::with_capacity(c.len());
            let mut per_draw = Vec::with_capacity(c.len());
            for _ in 0..c.len() {
                let j = rng.random_range(0..c.len());
                let n = c[j].iter().flatten().map(|p| p.a.len()).max().unwrap_or(0);
                let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
                let d = c[j]
                    .iter()
                    .map(|p| match p {
                        Some(p) if p.a.len() == n && n > 0 => {
                            let sum: i64 = idx.iter().map(|&i| p.a[i] as i64 - p.b[i] as i64).sum();
                            sum as f64 / n as f64
                        }
                        // A stratum with other rollout counts cannot share the draw.
                        Some(p) if !p.a.is_empty() => {
                            let m = p.a.len();
                            let sum: i64 = (0..m)
                                .map(|_| {
                                    let i = rng.random_range(0..m);
                                    p.a[i] as i64 - p.b[i] as i64
                                })
                                .sum();
                            sum as f64 / m as f64
                        }
                        _ => 0.0,
                    })
                    .collect();
                seeds.push(j);
                per_draw.push(d);
            }
            picks.push(seeds);
            diffs.push(per_draw);
        }
        if let Some(x) = estimate(&picks, &|ci, draw, g| diffs[ci][draw][g]) {
            samples.push(x);
        }
    }
    // Empty only if every draw picked seeds without rollouts.
    (!samples.is_empty()).then(|| summarize(point, &mut samples))
}

/// The effect at `point` with the interval, standard error and p-value of its bootstrap
/// `samples` (sorted in place).
pub fn summarize(point: f64, samples: &mut [f64]) -> Effect {
    samples.sort_by(f64::total_cmp);
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let se = (samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let at = |q: f64| samples[((q * (n - 1.0)).round() as usize).min(samples.len() - 1)];
    let below = samples.iter().filter(|&&x| x <= 0.0).count() as f64 / n;
    let above = samples.iter().filter(|&&x| x >= 0.0).count() as f64 / n;
    Effect {
        effect: point,
        ci95: [at(0.025), at(0.975)],
        se,
        p_value: (2.0 * below.min(above)).clamp(1.0 / n, 1.0),
        mde80: mde80(se),
    }
}

/// The median of `values` (`None` counts as `never`, above every step: `k_never`); NaN if
/// empty. The quantile rule is the k\* summaries' ([`crate::data::quantile_sorted`]).
pub fn median_kstar(values: &[Option<u16>], k_never: f64) -> f64 {
    let mut v: Vec<f64> = values
        .iter()
        .map(|k| k.map_or(k_never, f64::from))
        .collect();
    v.sort_by(f64::total_cmp);
    crate::data::quantile_sorted(&v, 0.5).unwrap_or(f64::NAN)
}

/// k\* of the windows of two sets to compare, from one training seed (`None`: never
/// robot-like).
pub type WindowSets = (Vec<Option<u16>>, Vec<Option<u16>>);

/// The difference of median k\* between two window sets (`a − b`), pooled as the mean over
/// `units` (for example tasks). A unit lists its training seeds' window sets, paired by seed,
/// and its medians pool the seeds' windows. The bootstrap resamples, within each unit, the
/// training seeds and then each seed's windows: every seed has its own classifier, so the
/// spread between classifiers enters the interval as well as the windows' own. Seeds with an
/// empty set are left out; `None` when no unit keeps one.
pub fn median_difference_bootstrap(
    units: &[Vec<WindowSets>],
    k_never: f64,
    draws: usize,
    seed: u64,
) -> Option<Effect> {
    let units: Vec<Vec<&WindowSets>> = units
        .iter()
        .map(|u| {
            u.iter()
                .filter(|(a, b)| !a.is_empty() && !b.is_empty())
                .collect::<Vec<_>>()
        })
        .filter(|u| !u.is_empty())
        .collect();
    if units.is_empty() {
        return None;
    }
    let n_units = units.len() as f64;
    let pooled = |u: &[&WindowSets], side: fn(&WindowSets) -> &Vec<Option<u16>>| {
        let all: Vec<Option<u16>> = u.iter().flat_map(|w| side(w).iter().copied()).collect();
        median_kstar(&all, k_never)
    };
    let point = units
        .iter()
        .map(|u| pooled(u, |w| &w.0) - pooled(u, |w| &w.1))
        .sum::<f64>()
        / n_units;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut samples: Vec<f64> = (0..draws.max(1))
        .map(|_| {
            units
                .iter()
                .map(|u| {
                    a.clear();
                    b.clear();
                    for _ in 0..u.len() {
                        let (wa, wb) = u[rng.random_range(0..u.len())];
                        a.extend((0..wa.len()).map(|_| wa[rng.random_range(0..wa.len())]));
                        b.extend((0..wb.len()).map(|_| wb[rng.random_range(0..wb.len())]));
                    }
                    median_kstar(&a, k_never) - median_kstar(&b, k_never)
                })
                .sum::<f64>()
                / n_units
        })
        .collect();
    Some(summarize(point, &mut samples))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_matches_the_binomial_tail() {
        // b = 1, c = 9: 2 · (C(10,0) + C(10,1)) / 2^10 = 22 / 1024.
        assert!((mcnemar_exact(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
        assert!((mcnemar_exact(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        // b = c: the tail passes one half, p = 1.
        assert_eq!(mcnemar_exact(5, 5), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // b = 0, c = 20: 2 / 2^20.
        assert!((mcnemar_exact(0, 20) - 2.0 / 1_048_576.0).abs() < 1e-15);
        // Large counts stay finite: 400 vs 600 is far beyond chance (p ≈ 2.7e-10).
        let p = mcnemar_exact(400, 600);
        assert!(p > 0.0 && p < 1e-9, "{p}");
    }

    #[test]
    fn holm_adjusts_step_down_in_input_order() {
        // Sorted 0.01, 0.02, 0.04 → 3·0.01, max(0.03, 2·0.02), max(0.04, 1·0.04).
        let a = holm(&[0.04, 0.01, 0.02]);
        let want = [0.04, 0.03, 0.04];
        for (x, y) in a.iter().zip(want) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
        assert_eq!(holm(&[0.6, 0.9]), vec![1.0, 1.0]);
    }

    #[test]
    fn tost_and_power_match_the_normal_quantiles() {
        assert!((normal_cdf(Z_975) - 0.975).abs() < 1e-12);
        assert!((normal_cdf(-Z_95) - 0.05).abs() < 1e-12);
        // Estimate 0, SE 1, margin z_0.95: each one-sided test sits exactly at 5 %.
        assert!((tost(0.0, 1.0, Z_95) - 0.05).abs() < 1e-12);
        // An estimate at the margin is never shown equivalent (p = 1/2).
        assert!((tost(2.0, 0.5, 2.0) - 0.5).abs() < 1e-12);
        assert!((mde80(0.025) - 0.070_039).abs() < 1e-5);
        // SE 1, margin 3: Φ(3 − δ − z_0.95) + Φ(3 + δ − z_0.95) − 1 = 0.8 at δ = 0.339708.
        // (The nearer bound alone, 3 − z_0.95 − z_0.8 = 0.513525, has power 0.769 only.)
        let reach = equivalence_reach80(1.0, 3.0).unwrap();
        assert!((reach - 0.339_708).abs() < 1e-6, "{reach}");
        assert!((tost_power(reach, 1.0, 3.0) - 0.8).abs() < 1e-9);
        assert!((tost_power(0.513_525, 1.0, 3.0) - 0.769_166).abs() < 1e-6);
        assert_eq!(equivalence_reach80(2.0, 3.0), None);
        // The margin at z_0.95 + z_0.9 standard errors: 80 % power at δ = 0 only.
        let edge = equivalence_reach80(1.0, Z_95 + Z_90 + 1e-9).unwrap();
        assert!(edge < 1e-3, "{edge}");
        // SE 0.05, true difference 0.10: Φ(2 − z_0.975) + Φ(−2 − z_0.975) = 0.516005.
        assert!((power(0.10, 0.05) - 0.516_005).abs() < 1e-6);
        // At the mde80 the power is 80 % (the far tail adds ~1e-8).
        assert!((power(mde80(0.025), 0.025) - 0.8).abs() < 1e-6);
        assert_eq!(power(0.1, 0.0), 1.0);
    }

    #[test]
    fn the_bootstrap_of_a_constant_difference_is_that_difference() {
        // Every pair is (success, failure) in half the rollouts and (success, success) in the
        // rest: every resample has difference 0.5 exactly.
        let a = vec![true; 10];
        let b: Vec<bool> = (0..10).map(|i| i % 2 == 0).collect();
        let cell = PairedRollouts::new(&a, &b);
        assert_eq!(cell.discordant(), (5, 0));
        let e =
            paired_bootstrap(&[vec![vec![Some(cell.clone())], vec![Some(cell)]]], 500, 1).unwrap();
        // Resampled rollouts vary the count, so only the point and the sign are exact.
        assert_eq!(e.effect, 0.5);
        assert!(e.ci95[0] > 0.0 && e.ci95[1] <= 1.0, "{e:?}");
        assert!(e.p_value <= 2.0 / 500.0, "{e:?}");
        // Identical methods: effect 0, interval [0, 0], no evidence against equality.
        let same = PairedRollouts::new(&a, &a);
        let e = paired_bootstrap(&[vec![vec![Some(same)]]], 200, 1).unwrap();
        assert_eq!(
            (e.effect, e.ci95, e.p_value, e.se),
            (0.0, [0.0, 0.0], 1.0, 0.0)
        );
        assert_eq!(paired_bootstrap(&[], 10, 1), None);
    }

    #[test]
    fn the_bootstrap_interval_covers_the_binomial_spread_of_one_cell() {
        // 100 paired rollouts, A 60 %, B 40 %, independent: the difference has SD
        // sqrt((0.6·0.4 + 0.4·0.6)/100) ≈ 0.069 under the bootstrap; its interval is about
        // ±1.96 · 0.069 around 0.2.
        let a: Vec<bool> = (0..100).map(|i| i % 5 < 3).collect();
        let b: Vec<bool> = (0..100).map(|i| (i / 5) % 5 < 2).collect();
        let one = || vec![vec![vec![Some(PairedRollouts::new(&a, &b))]]];
        let e = paired_bootstrap(&one(), 4000, 7).unwrap();
        assert!((e.effect - 0.2).abs() < 1e-12);
        assert!((e.se - 0.069).abs() < 0.008, "{e:?}");
        assert!(
            (e.ci95[0] - 0.065).abs() < 0.03 && (e.ci95[1] - 0.335).abs() < 0.03,
            "{e:?}"
        );
        // Bit-identical for one seed.
        let again = paired_bootstrap(&one(), 4000, 7).unwrap();
        assert_eq!(e, again);
    }

    #[test]
    fn strata_of_one_seed_share_their_rollout_draws() {
        // The same cell at two gaps (a policy reused at both, on the same test starts): the
        // pooled difference is as uncertain as one gap's, SE 0.069 as above. Two independent
        // cells pooled have SE 0.069 / √2 = 0.049.
        let a: Vec<bool> = (0..100).map(|i| i % 5 < 3).collect();
        let b: Vec<bool> = (0..100).map(|i| (i / 5) % 5 < 2).collect();
        let p = || Some(PairedRollouts::new(&a, &b));
        let shared = paired_bootstrap(&[vec![vec![p(), p()]]], 4000, 7).unwrap();
        let apart = paired_bootstrap(&[vec![vec![p()]], vec![vec![p()]]], 4000, 7).unwrap();
        assert!((shared.effect - 0.2).abs() < 1e-12 && (apart.effect - 0.2).abs() < 1e-12);
        assert!((shared.se - 0.069).abs() < 0.008, "{shared:?}");
        assert!((apart.se - 0.049).abs() < 0.006, "{apart:?}");
        // A seed missing at one gap leaves that stratum to the other seeds.
        let one_gap = vec![vec![p(), None], vec![p(), p()]];
        let e = paired_bootstrap(&[one_gap], 500, 3).unwrap();
        assert!((e.effect - 0.2).abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn median_kstar_counts_never_as_the_top() {
        assert_eq!(median_kstar(&[Some(2), None, Some(4)], 100.0), 4.0);
        assert_eq!(median_kstar(&[None, None], 100.0), 100.0);
        assert_eq!(median_kstar(&[Some(1), Some(3)], 100.0), 2.0);
        let same = vec![Some(5u16); 50];
        let e = median_difference_bootstrap(&[vec![(same.clone(), same)]], 100.0, 100, 3).unwrap();
        assert_eq!((e.effect, e.ci95), (0.0, [0.0, 0.0]));
        let empty = vec![(Vec::new(), vec![Some(1)])];
        assert_eq!(median_difference_bootstrap(&[empty], 100.0, 10, 3), None);
    }

    #[test]
    fn the_kstar_bootstrap_resamples_training_seeds_before_windows() {
        // Two seeds, each with its own classifier: every window of seed 0 reads 10, of seed 1
        // 30, and the null 0 in both. Resampling windows alone would keep both seeds' halves
        // and give a narrow interval around 20. Resampling the seeds first gives medians 10,
        // 20 and 30 with probabilities 1/4, 1/2 and 1/4: the interval [10, 30] and a standard
        // error of sqrt(50) = 7.07.
        let seed = |k: u16| (vec![Some(k); 40], vec![Some(0u16); 40]);
        let e = median_difference_bootstrap(&[vec![seed(10), seed(30)]], 100.0, 4000, 11).unwrap();
        assert_eq!(e.effect, 20.0);
        assert_eq!(e.ci95, [10.0, 30.0], "{e:?}");
        assert!((e.se - 50f64.sqrt()).abs() < 0.2, "{e:?}");
        // A unit per task: the effect is the mean over units.
        let e = median_difference_bootstrap(&[vec![seed(10)], vec![seed(30)]], 100.0, 200, 1);
        assert_eq!(e.map(|e| (e.effect, e.ci95)), Some((20.0, [20.0, 20.0])));
    }
}
