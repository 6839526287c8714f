//! The X-Diffusion classifier and k* on synthetic windows where the answer is known (no
//! physics): human chunks from the robot distribution, or shifted by a known offset.
//!
//! Data: T_o = 2, T_p = 16, A = 4, S = 6. Per window a base point b ~ N(0, 0.3²)^4; the state
//! frames are `[b + N(0, 0.02²), two task dims ~ U(−1, 1)]`; the chunk is a straight line from
//! `b (+ d for humans)` with a random velocity, plus N(0, 0.02²) jitter. The offset d is
//! *relative to the state*, like a grasp offset, so neither the state alone nor the chunk
//! alone tells the bodies apart; only their relation does. The normalizer is fitted on robot
//! frames only, so d means the same in every run.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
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

fn robot_norm(robot: &[Window]) -> ObsActNormalizer {
    let obs = Normalizer::fit(robot.iter().flat_map(|w| w.obs.chunks(S)), S, "obs").unwrap();
    let action = Normalizer::fit(robot.iter().flat_map(|w| w.actions.chunks(A)), A, "act").unwrap();
    ObsActNormalizer { obs, action }
}

fn cosine() -> NoiseSchedule {
    NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap()
}

/// A small, fast classifier for the tests (≈ 2–4 s each in release on one core).
fn test_cfg(seed: u64) -> ClassifierConfig {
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
        ..ClassifierConfig::quick()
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
    // k* = 0, 10, 20, 30, 40 and one never: quantiles over the five that cross (numpy linear).
    let ks = [Some(0), Some(10), Some(20), Some(30), Some(40), None];
    let s = summarize(&ks, 0.45, 50);
    assert_eq!(s.samples, 6);
    assert_eq!(s.kstar.p50, Some(20.0));
    assert_eq!(s.kstar.p25, Some(10.0));
    assert_eq!(s.kstar.p10, Some(4.0));
    assert_eq!(s.kstar.p90, Some(36.0));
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

/// Diagnostics for the same-distribution case (not a check): in-sample vs fresh humans.
#[test]
#[ignore]
fn probe_same_distribution() {
    let fresh = synth(HUMAN_TAG, 10, 40, 100, 0.0, 99);
    for (steps, hidden) in [(800u64, 64usize), (300, 64), (800, 32), (1500, 128)] {
        let cfg = ClassifierConfig {
            steps,
            arch: ClassifierArch::Mlp { hidden, blocks: 2 },
            ..test_cfg(3)
        };
        let r = run(0.0, &cfg);
        let kc = KstarConfig::default();
        let t = std::time::Instant::now();
        let c_in = kstar::curves(&r.clf, &r.human, &r.norm, r.clf.schedule(), &kc).unwrap();
        let curve_s = t.elapsed().as_secs_f64();
        let c_out = kstar::curves(&r.clf, &fresh, &r.norm, r.clf.schedule(), &kc).unwrap();
        let s_in = summarize(&kstars(&c_in, 0.45), 0.45, K);
        let s_out = summarize(&kstars(&c_out, 0.45), 0.45, K);
        let s_in4 = summarize(&kstars(&c_in, 0.4), 0.4, K);
        let mean_at =
            |c: &[Vec<f32>], k: usize| c.iter().map(|v| v[k] as f64).sum::<f64>() / c.len() as f64;
        let sd_at = |c: &[Vec<f32>], k: usize| {
            let m = mean_at(c, k);
            (c.iter().map(|v| (v[k] as f64 - m).powi(2)).sum::<f64>() / c.len() as f64).sqrt()
        };
        eprintln!(
            "steps {steps} hidden {hidden} (selected {}): train {:.1}s ({:.0} steps/s) eval {:.1}s curves {curve_s:.1}s ({} rows) loss {:.4}",
            r.report.selected_step,
            r.report.train_s,
            r.report.steps_per_s,
            r.report.eval_s,
            r.human.len() * K * 8,
            r.report.final_loss
        );
        eprintln!(
            "  in-sample: p50 {:?} adm0 {:.3} | fresh: p50 {:?} adm0 {:.3} | in τ=0.4: p50 {:?} adm0 {:.3}",
            s_in.kstar.p50,
            s_in.admitted_by_k[0],
            s_out.kstar.p50,
            s_out.admitted_by_k[0],
            s_in4.kstar.p50,
            s_in4.admitted_by_k[0]
        );
        for k in [0, 10, 30, 50, 70, 90, 99] {
            eprintln!(
                "  k={k}: in mean {:.3} sd {:.3} | fresh mean {:.3} sd {:.3}",
                mean_at(&c_in, k),
                sd_at(&c_in, k),
                mean_at(&c_out, k),
                sd_at(&c_out, k)
            );
        }
    }
}

#[test]
#[ignore]
fn probe_determinism() {
    let robot = synth(ROBOT_TAG, 4, 30, 0, 0.0, 21);
    let human = synth(HUMAN_TAG, 6, 30, 4, 0.3, 22);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    let cfg = ClassifierConfig {
        steps: 3,
        ..test_cfg(9)
    };
    for n in [1, 1, 2, 2, 1] {
        let (clf, rep) = in_pool(n, || {
            Classifier::train(&cfg, &all, &norm, &cosine()).unwrap()
        });
        let p = clf
            .p_robot(&[0, 50], &vec![0.1; 2 * TP * A], &vec![0.2; 2 * TO * S])
            .unwrap();
        eprintln!(
            "threads {n}: losses {:?} p {:?}",
            rep.losses.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            p.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }
}

#[test]
#[ignore]
fn probe_determinism_curves() {
    let robot = synth(ROBOT_TAG, 4, 30, 0, 0.0, 21);
    let human = synth(HUMAN_TAG, 6, 30, 4, 0.3, 22);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    let cfg = ClassifierConfig {
        steps: 30,
        ..test_cfg(9)
    };
    let (clf, _) = Classifier::train(&cfg, &all, &norm, &cosine()).unwrap();
    let kcfg = KstarConfig {
        batch: 1000,
        ..KstarConfig::default()
    };
    let mut prev: Option<Vec<Vec<f32>>> = None;
    for n in [1, 1, 2, 2, 1] {
        let c = in_pool(n, || {
            kstar::curves(&clf, &human, &norm, clf.schedule(), &kcfg).unwrap()
        });
        if let Some(p) = &prev {
            let diff = p
                .iter()
                .flatten()
                .zip(c.iter().flatten())
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            let first = p
                .iter()
                .flatten()
                .zip(c.iter().flatten())
                .position(|(a, b)| a.to_bits() != b.to_bits());
            eprintln!(
                "threads {n}: {diff} of {} values differ from the previous run, first at {first:?}",
                c.len() * K
            );
        }
        prev = Some(c);
    }
}

#[test]
#[ignore]
fn probe_speed() {
    let robot = synth(ROBOT_TAG, 4, 30, 0, 0.0, 21);
    let human = synth(HUMAN_TAG, 6, 30, 4, 0.3, 22);
    let norm = robot_norm(&robot);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    for hidden in [64, 128] {
        let cfg = ClassifierConfig {
            steps: 10,
            arch: ClassifierArch::Mlp { hidden, blocks: 2 },
            ..test_cfg(9)
        };
        let (clf, _) = Classifier::train(&cfg, &all, &norm, &cosine()).unwrap();
        for b in [512usize, 4096] {
            let k: Vec<u16> = (0..b).map(|i| (i % 100) as u16).collect();
            let x = vec![0.1f32; b * TP * A];
            let o = vec![0.2f32; b * TO * S];
            let t = std::time::Instant::now();
            let reps = 20;
            for _ in 0..reps {
                clf.p_robot(&k, &x, &o).unwrap();
            }
            let dt = t.elapsed().as_secs_f64();
            eprintln!(
                "hidden {hidden} batch {b}: {:.0} rows/s",
                (reps * b) as f64 / dt
            );
        }
        let t = std::time::Instant::now();
        let c =
            kstar::curves(&clf, &human, &norm, clf.schedule(), &KstarConfig::default()).unwrap();
        let dt = t.elapsed().as_secs_f64();
        eprintln!(
            "hidden {hidden}: curves {:.0} rows/s ({} rows)",
            (c.len() * K * 8) as f64 / dt,
            c.len() * K * 8
        );
    }
}

#[test]
#[ignore]
fn probe_ops() {
    use burn::prelude::*;
    use burn::tensor::activation::mish;
    let d = Device::flex();
    let b = 4096;
    let x = Tensor::<2>::random([b, 140], burn::tensor::Distribution::Normal(0.0, 1.0), &d);
    let w = Tensor::<2>::random([140, 64], burn::tensor::Distribution::Normal(0.0, 1.0), &d);
    let h = Tensor::<2>::random([b, 64], burn::tensor::Distribution::Normal(0.0, 1.0), &d);
    let ln = burn::nn::LayerNormConfig::new(64).init(&d);
    let lin = burn::nn::LinearConfig::new(64, 64).init(&d);
    let time = |name: &str, f: &dyn Fn()| {
        let t = std::time::Instant::now();
        for _ in 0..20 {
            f();
        }
        eprintln!(
            "{name}: {:.3} ms",
            t.elapsed().as_secs_f64() * 1000.0 / 20.0
        );
    };
    time("matmul 4096x140x64", &|| {
        let _ = x.clone().matmul(w.clone()).into_data();
    });
    time("linear 64->64", &|| {
        let _ = lin.forward(h.clone()).into_data();
    });
    time("mish 4096x64", &|| {
        let _ = mish(h.clone()).into_data();
    });
    time("layernorm 4096x64", &|| {
        let _ = ln.forward(h.clone()).into_data();
    });
    time("relu 4096x64", &|| {
        let _ = burn::tensor::activation::relu(h.clone()).into_data();
    });
    time("mul+add 4096x64", &|| {
        let _ = (h.clone() * h.clone() + h.clone()).into_data();
    });
    time("narrow+cat", &|| {
        let _ = Tensor::cat(vec![h.clone().narrow(1, 0, 32), h.clone()], 1).into_data();
    });
    let k = Tensor::<1>::random([b], burn::tensor::Distribution::Uniform(0.0, 99.0), &d);
    time("sin/cos 4096x32", &|| {
        let e = k.clone().unsqueeze_dim::<2>(1) * Tensor::<2>::ones([1, 32], &d);
        let _ = Tensor::cat(vec![e.clone().sin(), e.cos()], 1).into_data();
    });
}
