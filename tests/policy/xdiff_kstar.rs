//! The X-Diffusion classifier and k* on synthetic windows where the answer is known (no
//! physics): human chunks from the robot distribution, or shifted by a known offset.
//!
//! Data: T_o = 2, T_p = 16, A = 4, S = 6. Per window a base point b ~ N(0, 0.3²)^4; the state
//! frames are `[b + N(0, 0.02²), two task dims ~ U(−1, 1)]`; the chunk is a straight line from
//! `b (+ d for humans)` with a random velocity, plus N(0, 0.02²) jitter. The offset d is
//! *relative to the state*, like a grasp offset, so neither the state alone nor the chunk
//! alone tells the bodies apart; only their relation does. The normalizer is fitted on robot
//! frames only, so d means the same in every run.

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use xdiffusion::diffusion::{BetaSchedule, K, NoiseSchedule, Normalizer, ObsActNormalizer, Window};
use xdiffusion::policy_data::{HUMAN_TAG, ROBOT_TAG};
use xdiffusion::xdiff::classifier::{
    Classifier, ClassifierArch, ClassifierConfig, ClassifierReport, XdiffError,
};
use xdiffusion::xdiff::kstar::{
    self, KstarConfig, REPORT_TAUS, kstar_from_curve, kstars, summaries, summarize,
};

const TO: usize = 2;
const TP: usize = 16;
const A: usize = 4;
const S: usize = 6;

fn normal(r: &mut ChaCha8Rng, sd: f32) -> f32 {
    let z: f32 = r.sample(StandardNormal);
    z * sd
}

/// `episodes × per_episode` windows of one body; episode indices start at `first_episode`.
fn synth(
    tag: u32,
    episodes: usize,
    per_episode: usize,
    first_episode: usize,
    offset: f32,
    seed: u64,
) -> Vec<Window> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for e in 0..episodes {
        for t in 0..per_episode {
            let b: Vec<f32> = (0..A).map(|_| normal(&mut r, 0.3)).collect();
            let v: Vec<f32> = (0..A).map(|_| normal(&mut r, 0.2)).collect();
            let task: Vec<f32> = (0..S - A).map(|_| r.random_range(-1.0..1.0)).collect();
            let mut obs = Vec::with_capacity(TO * S);
            for _ in 0..TO {
                obs.extend(b.iter().map(|&x| x + normal(&mut r, 0.02)));
                obs.extend_from_slice(&task);
            }
            let mut actions = Vec::with_capacity(TP * A);
            for j in 0..TP {
                for d in 0..A {
                    let s = j as f32 / TP as f32;
                    actions.push(b[d] + offset + v[d] * s + normal(&mut r, 0.02));
                }
            }
            out.push(Window {
                obs,
                actions,
                episode: first_episode + e,
                tag,
                current: t,
            });
        }
    }
    out
}

/// The min–max normalizer of `windows` with `s`-dim states and `a`-dim actions (shared with
/// `xdiff_motion`).
pub(crate) fn fit_normalizer(windows: &[Window], s: usize, a: usize) -> ObsActNormalizer {
    let obs = Normalizer::fit(windows.iter().flat_map(|w| w.obs.chunks(s)), s, "obs").unwrap();
    let action =
        Normalizer::fit(windows.iter().flat_map(|w| w.actions.chunks(a)), a, "act").unwrap();
    ObsActNormalizer { obs, action }
}

fn robot_norm(robot: &[Window]) -> ObsActNormalizer {
    fit_normalizer(robot, S, A)
}

fn cosine() -> NoiseSchedule {
    NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap()
}

/// The quick classifier without the planar shift: these windows are not in the unified
/// layout, so nothing in them is a position to shift.
fn quick() -> ClassifierConfig {
    ClassifierConfig {
        shift_m: 0.0,
        ..ClassifierConfig::quick()
    }
}

/// A small, fast classifier for the tests (≈ 2–4 s each in release on one core; shared with
/// `xdiff_motion`).
pub(crate) fn test_cfg(seed: u64) -> ClassifierConfig {
    ClassifierConfig {
        arch: ClassifierArch::Mlp {
            hidden: 64,
            blocks: 2,
        },
        steps: 800,
        batch_size: 128,
        seed,
        eval_draws: 2,
        eval_windows: 200,
        ..quick()
    }
}

struct Run {
    clf: Classifier,
    report: ClassifierReport,
    human: Vec<Window>,
    norm: ObsActNormalizer,
}

/// 10 robot and 20 human episodes of 40 windows; human chunks shifted by `offset`.
fn run(offset: f32, cfg: &ClassifierConfig) -> Run {
    let robot = synth(ROBOT_TAG, 10, 40, 0, 0.0, 11);
    let human = synth(HUMAN_TAG, 20, 40, 10, offset, 12);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    let (clf, report) = Classifier::train(cfg, &all, &norm, &cosine()).unwrap();
    Run {
        clf,
        report,
        human,
        norm,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn same_distribution_is_chance_and_admitted_at_k0() {
    // Without held-out selection, the trained classifier itself must stay near chance on
    // held-out episodes: ~330 held-out windows × 2 draws give a standard error of ≈ 0.03 per
    // k, so a chance classifier stays below 0.62 at every k with high probability, and its
    // mean over k within 0.05 of 0.5. A classifier that read the body from the state or
    // learned a spurious rule would fail here.
    let raw = run(
        0.0,
        &ClassifierConfig {
            select_every: 0,
            ..test_cfg(3)
        },
    );
    let acc = &raw.report.accuracy_by_k;
    assert_eq!(acc.len(), K);
    let mean = acc.iter().sum::<f64>() / K as f64;
    let max = acc.iter().cloned().fold(0.0, f64::max);
    eprintln!("same distribution, last weights: mean acc {mean:.3}, max {max:.3}");
    assert!(
        (mean - 0.5).abs() < 0.05,
        "mean held-out accuracy {mean:.3}"
    );
    assert!(max < 0.62, "max held-out accuracy {max:.3} in {acc:?}");

    // With selection (the default), k* on the human windows the classifier trained on, as
    // the pipeline computes it. "Most samples": ≥ 90 % admitted at k = 0 at τ = 0.45 and a
    // median of 0. Fails if the kept weights lean human on unseen-robot-like data by ≳ 0.05
    // (what the last weights do: see `kstar_without_selection` in the report).
    let r = run(0.0, &test_cfg(3));
    let cfg = KstarConfig::default();
    let c = kstar::curves(&r.clf, &r.human, &r.norm, r.clf.schedule(), &cfg).unwrap();
    let s = summarize(&kstars(&c, cfg.tau()), cfg.tau(), K);
    let c_raw = kstar::curves(&raw.clf, &raw.human, &raw.norm, raw.clf.schedule(), &cfg).unwrap();
    let s_raw = summarize(&kstars(&c_raw, cfg.tau()), cfg.tau(), K);
    eprintln!(
        "same distribution: k* at τ=0.45 {:?}, never {:.3}, admitted at k=0 {:.3} (selected step {} of {}); kstar_without_selection: p50 {:?}, admitted at k=0 {:.3}",
        s.kstar,
        s.never_share,
        s.admitted_by_k[0],
        r.report.selected_step,
        r.report.steps,
        s_raw.kstar.p50,
        s_raw.admitted_by_k[0]
    );
    assert!(
        s.admitted_by_k[0] >= 0.9,
        "admitted at k=0: {}",
        s.admitted_by_k[0]
    );
    assert_eq!(s.kstar.p50, Some(0.0));
}

#[test]
fn median_kstar_rises_with_offset() {
    let offsets = [0.05f32, 0.1, 0.2, 0.4];
    let cfg = KstarConfig::default();
    let mut medians = Vec::new();
    for (i, &d) in offsets.iter().enumerate() {
        let r = run(d, &test_cfg(5 + i as u64));
        let c = kstar::curves(&r.clf, &r.human, &r.norm, r.clf.schedule(), &cfg).unwrap();
        let ks = kstars(&c, cfg.tau());
        let never = ks.iter().filter(|k| k.is_none()).count() as f64 / ks.len() as f64;
        // A never-crossing sample counts as K: the median is then still defined.
        let m = median(
            ks.iter()
                .map(|k| k.map_or(K as f64, |v| v as f64))
                .collect(),
        );
        let acc = &r.report.accuracy_by_k;
        eprintln!(
            "offset {d}: median k* {m}, never {never:.3}, held-out acc k=0 {:.3} k=50 {:.3} k=90 {:.3}, selected step {}, train {:.1} s",
            acc[0], acc[50], acc[90], r.report.selected_step, r.report.train_s
        );
        medians.push(m);
    }
    for w in medians.windows(2) {
        assert!(
            w[1] > w[0],
            "median k* not rising with the offset: {medians:?}"
        );
    }
    // Shifted humans must actually be told apart at k = 0 (else the rise is an accident).
    assert!(medians[0] > 0.0, "{medians:?}");
}

#[test]
fn kstar_from_curve_edge_cases() {
    let tau = 0.45;
    // Never crosses.
    assert_eq!(kstar_from_curve(&[0.1; 10], tau), None);
    // Crosses, then dips back below at the last step: never admitted.
    assert_eq!(kstar_from_curve(&[0.1, 0.5, 0.6, 0.6, 0.44], tau), None);
    // Crosses, dips back below, crosses again: k* is after the last dip.
    assert_eq!(
        kstar_from_curve(&[0.1, 0.5, 0.6, 0.3, 0.6, 0.7], tau),
        Some(4)
    );
    // Above everywhere: admitted at k = 0.
    assert_eq!(kstar_from_curve(&[0.5; 10], tau), Some(0));
    // Exactly τ counts as passing; NaN as failing.
    assert_eq!(kstar_from_curve(&[0.2, tau, tau], tau), Some(1));
    assert_eq!(kstar_from_curve(&[0.5, f32::NAN, 0.5], tau), Some(2));
    // Crosses only at the last step.
    assert_eq!(kstar_from_curve(&[0.1, 0.1, 0.5], tau), Some(2));
    assert_eq!(kstar_from_curve(&[], tau), None);
}

#[test]
fn summary_quantiles_and_admitted_share() {
    // k* = 0, 10, 20, 30, 40 and one never, ranked last: numpy.quantile([0, 10, 20, 30, 40,
    // inf], [0.1, 0.25, 0.5]) = [5, 12.5, 25]; p90 falls between 40 and the never: null.
    let ks = [Some(0), Some(10), Some(20), Some(30), Some(40), None];
    let s = summarize(&ks, 0.45, 50);
    assert_eq!(s.samples, 6);
    assert_eq!(s.kstar.p50, Some(25.0));
    assert_eq!(s.kstar.p25, Some(12.5));
    assert_eq!(s.kstar.p10, Some(5.0));
    assert_eq!(s.kstar.p90, None);
    assert!((s.never_share - 1.0 / 6.0).abs() < 1e-12);
    assert_eq!(s.admitted_by_k.len(), 50);
    assert!((s.admitted_by_k[0] - 1.0 / 6.0).abs() < 1e-12);
    assert!((s.admitted_by_k[9] - 1.0 / 6.0).abs() < 1e-12);
    assert!((s.admitted_by_k[10] - 2.0 / 6.0).abs() < 1e-12);
    assert!((s.admitted_by_k[49] - 5.0 / 6.0).abs() < 1e-12);
    // Nobody crosses: null quantiles, never_share 1.
    let none = summarize(&[None, None], 0.5, 10);
    assert_eq!(none.kstar.p50, None);
    assert_eq!(none.never_share, 1.0);
    let json = serde_json::to_value(&none).unwrap();
    assert!(json["kstar"]["p50"].is_null());
    assert_eq!(json["admitted_by_k"].as_array().unwrap().len(), 10);
    // Several τ from the same curves: a lower τ never admits later.
    let curves = vec![vec![0.1, 0.42, 0.47, 0.52], vec![0.3, 0.41, 0.46, 0.44]];
    let ss = summaries(&curves, &REPORT_TAUS);
    assert_eq!(ss.len(), 3);
    assert_eq!(kstars(&curves, 0.5), vec![Some(3), None]);
    assert_eq!(kstars(&curves, 0.45), vec![Some(2), None]);
    assert_eq!(kstars(&curves, 0.4), vec![Some(1), Some(1)]);
    assert_eq!(ss[2].never_share, 0.0);
}

fn in_pool<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn same_seed_same_outputs_for_1_and_2_threads() {
    let robot = synth(ROBOT_TAG, 4, 30, 0, 0.0, 21);
    let human = synth(HUMAN_TAG, 6, 30, 4, 0.3, 22);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    let cfg = ClassifierConfig {
        steps: 150,
        ..test_cfg(9)
    };
    let kcfg = KstarConfig {
        batch: 1000,
        ..KstarConfig::default()
    };
    let go = || {
        let (clf, rep) = Classifier::train(&cfg, &all, &norm, &cosine()).unwrap();
        let c = kstar::curves(&clf, &human, &norm, clf.schedule(), &kcfg).unwrap();
        (rep, c)
    };
    let (r1, c1) = in_pool(1, go);
    let (r2, c2) = in_pool(2, go);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&r1.losses), bits(&r2.losses));
    assert_eq!(
        r1.accuracy_by_k
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        r2.accuracy_by_k
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    );
    for (a, b) in c1.iter().zip(&c2) {
        assert_eq!(bits(a), bits(b));
    }
    assert_eq!(kstars(&c1, 0.45), kstars(&c2, 0.45));
    // A different batch split draws the same noise (keyed by window, k, draw), so the curves
    // agree up to float rounding: gemm's kernels depend on the row count, which moves the last
    // bits (seen: 1-ulp differences), hence a tolerance here and not bit equality.
    let (clf, _) = Classifier::train(&cfg, &all, &norm, &cosine()).unwrap();
    let small = KstarConfig {
        batch: 24,
        ..kcfg.clone()
    };
    let c3 = kstar::curves(&clf, &human, &norm, clf.schedule(), &small).unwrap();
    let worst = c1
        .iter()
        .flatten()
        .zip(c3.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "batch 1000 vs 24: max |ΔP| = {worst}");
}

#[test]
fn missing_embodiment_is_a_typed_error() {
    let robot = synth(ROBOT_TAG, 3, 5, 0, 0.0, 1);
    let human = synth(HUMAN_TAG, 3, 5, 3, 0.0, 2);
    let norm = robot_norm(&robot);
    let cfg = test_cfg(0);
    match Classifier::train(&cfg, &robot, &norm, &cosine()) {
        Err(XdiffError::MissingEmbodiment { which, tag, .. }) => {
            assert_eq!((which, tag), ("human", HUMAN_TAG));
        }
        other => panic!("expected MissingEmbodiment(human), got {:?}", other.err()),
    }
    match Classifier::train(&cfg, &human, &norm, &cosine()) {
        Err(e @ XdiffError::MissingEmbodiment { .. }) => {
            assert!(e.to_string().contains("no robot windows"), "{e}");
        }
        other => panic!("expected MissingEmbodiment(robot), got {:?}", other.err()),
    }
    // Configs round-trip through JSON; missing fields take the quick defaults.
    let back: ClassifierConfig =
        serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    let partial: ClassifierConfig = serde_json::from_str(
        r#"{"arch": {"type": "unet_down", "down_dims": [32, 64], "kernel": 5}}"#,
    )
    .unwrap();
    assert_eq!(partial.steps, ClassifierConfig::quick().steps);
    assert!(matches!(partial.arch, ClassifierArch::UnetDown { .. }));
    // A bad knob names its field.
    let mut all = robot.clone();
    all.extend(human);
    let bad = ClassifierConfig {
        batch_size: 7,
        ..cfg
    };
    let e = Classifier::train(&bad, &all, &norm, &cosine())
        .err()
        .unwrap();
    assert!(e.to_string().contains("classifier.batch_size"), "{e}");
}

/// Measurement, not a check (`cargo test --release --test policy -- --ignored
/// --nocapture xdiff_kstar::measure_`, ≈ 15 min on 2 cores): MLP vs unet_down classifiers on the shifted
/// sets (accuracy by k, train time, median k*), and the k-grid refinement against the full
/// curves.
#[test]
#[ignore]
fn measure_arch_and_grid() {
    use std::time::Instant;
    let archs = [
        ("mlp 128x2 (quick default)", quick()),
        (
            "unet_down [32,64,128] k5",
            ClassifierConfig {
                arch: ClassifierArch::UnetDown {
                    down_dims: vec![32, 64, 128],
                    kernel: 5,
                },
                ..quick()
            },
        ),
    ];
    let kc = KstarConfig::default();
    for d in [0.1f32, 0.2] {
        for (name, cfg) in &archs {
            // unet_down takes ~15 min per offset on 2 cores; one offset is enough to compare.
            if name.starts_with("unet") && d != 0.1 {
                continue;
            }
            let r = run(d, cfg);
            let t = Instant::now();
            let c = kstar::curves(&r.clf, &r.human, &r.norm, r.clf.schedule(), &kc).unwrap();
            let curve_s = t.elapsed().as_secs_f64();
            let ss = summaries(&c, &REPORT_TAUS);
            let acc = &r.report.accuracy_by_k;
            eprintln!(
                "offset {d} {name}: {} params, train {:.1} s ({:.0} steps/s, selected step {}), held-out acc k=0/20/40/60/80/99: {:.3}/{:.3}/{:.3}/{:.3}/{:.3}/{:.3}, mean {:.3}; curves {curve_s:.1} s for {} rows",
                r.report.params,
                r.report.train_s,
                r.report.steps_per_s,
                r.report.selected_step,
                acc[0],
                acc[20],
                acc[40],
                acc[60],
                acc[80],
                acc[99],
                acc.iter().sum::<f64>() / acc.len() as f64,
                r.human.len() * K * kc.draws,
            );
            for s in &ss {
                eprintln!(
                    "    τ={}: k* p25/p50/p75 {:?}/{:?}/{:?}, never {:.3}",
                    s.tau, s.kstar.p25, s.kstar.p50, s.kstar.p75, s.never_share
                );
            }
            if name.starts_with("mlp") {
                for stride in [5usize, 10, 20] {
                    let t = Instant::now();
                    let refined = kstar::kstars_refined(
                        &r.clf,
                        &r.human,
                        &r.norm,
                        r.clf.schedule(),
                        &kc,
                        &REPORT_TAUS,
                        stride,
                    )
                    .unwrap();
                    let grid_s = t.elapsed().as_secs_f64();
                    for (ti, &tau) in REPORT_TAUS.iter().enumerate() {
                        let full = kstars(&c, tau);
                        let same = full
                            .iter()
                            .zip(&refined[ti])
                            .filter(|(a, b)| a == b)
                            .count();
                        let worst = full
                            .iter()
                            .zip(&refined[ti])
                            .map(|(a, b)| match (a, b) {
                                (Some(a), Some(b)) => (*a as i32 - *b as i32).abs(),
                                (None, None) => 0,
                                _ => K as i32,
                            })
                            .max()
                            .unwrap_or(0);
                        eprintln!(
                            "    grid stride {stride}, τ={tau}: {grid_s:.1} s (full {curve_s:.1} s), same k* {same}/{}, max |Δk*| {worst}",
                            full.len()
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn diverging_training_is_a_typed_error_and_bad_values_name_the_window() {
    let robot = synth(ROBOT_TAG, 3, 10, 0, 0.0, 1);
    let human = synth(HUMAN_TAG, 3, 10, 3, 0.5, 2);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human);
    // An absurd learning rate blows the weights up within a few steps.
    let cfg = ClassifierConfig {
        lr: 1e30,
        steps: 50,
        ..test_cfg(0)
    };
    match Classifier::train(&cfg, &all, &norm, &cosine()) {
        Err(XdiffError::NonFinite { step, .. }) => assert!((1..=50).contains(&step)),
        other => panic!("expected NonFinite, got {:?}", other.err()),
    }
    all[4].actions[3] = f32::NAN;
    let e = Classifier::train(&test_cfg(0), &all, &norm, &cosine())
        .err()
        .unwrap();
    assert!(e.to_string().contains("windows[4]"), "{e}");
}

// ------------------------------------------------------------- cross-fitting and the null

use xdiffusion::xdiff::crossfit::{self, k_grid};
use xdiffusion::xdiff::kstar::{isotonic_increasing, kstar_vs_null, null_levels};

#[test]
fn isotonic_fit_pools_adjacent_violators() {
    // Worked by hand: [1, 3, 2, 4] pools 3 and 2 into 2.5; [3, 2, 1] pools to its mean 2.
    assert_eq!(
        isotonic_increasing(&[1.0, 3.0, 2.0, 4.0]),
        vec![1.0, 2.5, 2.5, 4.0]
    );
    assert_eq!(isotonic_increasing(&[3.0, 2.0, 1.0]), vec![2.0, 2.0, 2.0]);
    assert_eq!(isotonic_increasing(&[]), Vec::<f64>::new());
    let v = [0.2, -0.1, 0.4, 0.3, 0.9];
    let f = isotonic_increasing(&v);
    assert!(f.windows(2).all(|w| w[0] <= w[1]), "{f:?}");
    let (a, b): (f64, f64) = (v.iter().sum(), f.iter().sum());
    assert!((a - b).abs() < 1e-12, "PAV keeps the sum: {a} vs {b}");
}

#[test]
fn kstar_against_the_null_ignores_one_late_dip_and_interpolates() {
    let ks = k_grid(K, 10); // 0, 10, …, 90, 99
    let level = vec![0.5f32; ks.len()];
    // Below the level up to k = 30, above from 40 on, with one dip at 70: the raw curve's
    // last crossing would be after 70; the monotone fit keeps the crossing near 40.
    let mut curve: Vec<f32> = ks
        .iter()
        .map(|&k| if k <= 30 { 0.3 } else { 0.6 })
        .collect();
    curve[7] = 0.45;
    let k = kstar_vs_null(&curve, &level, &ks).unwrap();
    assert!((31..=40).contains(&k), "k* = {k}");
    assert_eq!(
        kstar_from_curve(&curve, 0.5).map(|j| ks[j as usize]),
        Some(80)
    );
    // Never above: None. Always above: the first grid step.
    assert_eq!(kstar_vs_null(&vec![0.1; ks.len()], &level, &ks), None);
    assert_eq!(kstar_vs_null(&vec![0.9; ks.len()], &level, &ks), Some(0));
    // NaN never passes; shapes that disagree give None.
    assert_eq!(kstar_vs_null(&vec![f32::NAN; ks.len()], &level, &ks), None);
    assert_eq!(kstar_vs_null(&curve[1..], &level, &ks), None);
}

#[test]
fn null_levels_are_the_quantile_at_each_step() {
    // numpy.quantile([0.1, 0.2, 0.3, 0.4, 0.5], 0.1) = 0.14.
    let robot: Vec<Vec<f32>> = (1..=5).map(|i| vec![i as f32 / 10.0, 0.5]).collect();
    let l = null_levels(&robot, 0.1);
    assert!((l[0] - 0.14).abs() < 1e-6, "{l:?}");
    assert!((l[1] - 0.5).abs() < 1e-6, "{l:?}");
}

#[test]
fn the_capped_null_admits_a_curve_the_classifier_cannot_tell_from_a_robot() {
    // At high k every curve is flat near 0.5. A null that sits at 0.52 there would keep out a
    // human curve at 0.5 for good; capped at τ = 0.45 it admits it where it reaches 0.45.
    let ks = k_grid(K, 10); // 0, 10, …, 90, 99
    let robot: Vec<Vec<f32>> = (0..4).map(|_| vec![0.52f32; ks.len()]).collect();
    let human: Vec<f32> = ks.iter().map(|&k| if k < 50 { 0.2 } else { 0.5 }).collect();
    let uncapped = KstarConfig {
        null_cap: false,
        ..KstarConfig::default()
    };
    let capped = KstarConfig {
        null_cap: true,
        ..uncapped.clone()
    };
    assert_eq!(uncapped.null_level(&robot), null_levels(&robot, 0.25));
    assert_eq!(
        kstar_vs_null(&human, &uncapped.null_level(&robot), &ks),
        None
    );
    let level = capped.null_level(&robot);
    assert!(level.iter().all(|&l| (l - 0.45).abs() < 1e-6), "{level:?}");
    let k = kstar_vs_null(&human, &level, &ks).unwrap();
    assert!((41..=50).contains(&k), "k* = {k}");
    // Below τ the null still rules: a null at 0.3 admits a curve at 0.35 from k = 0.
    let low: Vec<Vec<f32>> = (0..4).map(|_| vec![0.3f32; ks.len()]).collect();
    assert_eq!(
        kstar_vs_null(&vec![0.35; ks.len()], &capped.null_level(&low), &ks),
        Some(0)
    );
}

/// 10 robot and 20 human episodes, human chunks shifted by `offset`, cross-fitted.
fn cross(offset: f32, cls: &ClassifierConfig, k: &KstarConfig) -> crossfit::CrossFit {
    let robot = synth(ROBOT_TAG, 10, 40, 0, 0.0, 11);
    let human = synth(HUMAN_TAG, 20, 40, 10, offset, 12);
    let norm = robot_norm(&robot);
    crossfit::cross_fit(cls, k, &robot, &human, &norm, &cosine()).unwrap()
}

fn null_medians(c: &crossfit::CrossFit, k: &KstarConfig) -> (f64, f64) {
    let level = k.null_level(&c.robot);
    let med = |curves: &[Vec<f32>]| {
        median(
            curves
                .iter()
                .map(|cv| kstar_vs_null(cv, &level, &c.summary.ks).map_or(K as f64, |v| v as f64))
                .collect(),
        )
    };
    (med(&c.human), med(&c.robot))
}

#[test]
fn cross_fitted_humans_from_the_robot_distribution_match_the_null() {
    // Same distribution: held-out humans and held-out robots are scored alike, so their k*
    // distributions agree (both medians 0), the held-out accuracy stays near chance, and the
    // classifiers have not failed (they fit their own training windows).
    let k = KstarConfig {
        draws: 8,
        ..KstarConfig::default()
    };
    let c = cross(0.0, &test_cfg(3), &k);
    let (h, r) = null_medians(&c, &k);
    let acc0 = c.summary.accuracy_by_k[0];
    eprintln!(
        "same distribution: human median k* {h}, null {r}, held-out acc k=0 {acc0:.3}, fit {:?}",
        c.summary.fit_accuracy
    );
    assert!(!c.summary.failed, "{:?}", c.summary.fit_accuracy);
    assert_eq!((h, r), (0.0, 0.0));
    assert!(acc0 < 0.6, "held-out accuracy at k = 0: {acc0}");
    assert_eq!(c.summary.recall_robot_by_k.len(), c.summary.ks.len());
    assert_eq!(c.robot.len() + c.human.len(), 30 * 40);
}

#[test]
fn cross_fitted_shifted_humans_sit_above_the_null() {
    let k = KstarConfig {
        draws: 8,
        ..KstarConfig::default()
    };
    let c = cross(0.4, &test_cfg(5), &k);
    let (h, r) = null_medians(&c, &k);
    eprintln!(
        "offset 0.4: human median k* {h}, null {r}, recall k=0 robot {:.2} human {:.2}",
        c.summary.recall_robot_by_k[0], c.summary.recall_human_by_k[0]
    );
    assert!(h >= r + 30.0, "human {h} vs null {r}");
    assert!(c.summary.recall_human_by_k[0] > 0.8);
}

#[test]
fn a_classifier_that_cannot_fit_is_reported_failed() {
    // One optimizer step at a tiny learning rate: the zero-initialised head barely moves, so
    // the classifier cannot tell its own training windows apart.
    let cls = ClassifierConfig {
        steps: 1,
        lr: 1e-9,
        ..test_cfg(7)
    };
    let k = KstarConfig {
        draws: 2,
        k_stride: 25,
        ..KstarConfig::default()
    };
    let c = cross(0.4, &cls, &k);
    assert!(
        c.summary.failed,
        "fit accuracy {:?}",
        c.summary.fit_accuracy
    );
}

#[test]
fn cross_fitting_needs_three_episodes_of_each_body() {
    let robot = synth(ROBOT_TAG, 2, 10, 0, 0.0, 1);
    let human = synth(HUMAN_TAG, 5, 10, 2, 0.0, 2);
    let norm = robot_norm(&robot);
    let e = crossfit::cross_fit(
        &test_cfg(1),
        &KstarConfig::default(),
        &robot,
        &human,
        &norm,
        &cosine(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("kstar.folds"), "{e}");
}
