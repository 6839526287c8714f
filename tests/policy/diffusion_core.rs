//! Pure-math tests of the diffusion core: schedules, samplers, windows, normalizer, LR and EMA
//! schedules. Reference numbers come from closed forms or diffusers v0.11.1's tables.

use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use xdiffusion::diffusion::sampler::{EpsModel, Sampler};
use xdiffusion::diffusion::window::make_windows;
use xdiffusion::diffusion::{
    BetaSchedule, DenoiserConfig, EpisodeData, Horizons, K, NoiseSchedule, Normalizer,
    SamplerConfig, SamplerKind, TrainConfig,
};

fn cos_ab(s: f64) -> f64 {
    let v = ((s + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos();
    v * v
}

#[test]
fn cosine_alpha_bar_matches_closed_form() {
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    // Uncapped steps telescope: ᾱ_k = f((k+1)/K) / f(0) for k < K−1.
    for k in 0..K - 1 {
        let want = cos_ab((k + 1) as f64 / K as f64) / cos_ab(0.0);
        let got = s.alpha_bar[k] as f64;
        assert!(
            (got - want).abs() <= 1e-5 * want + 1e-9,
            "k={k}: {got} vs {want}"
        );
    }
    // The last β is capped at 0.999, so ᾱ_K = f(0.99)/f(0) · 0.001.
    let want = cos_ab(0.99) / cos_ab(0.0) * (1.0 - 0.999);
    let got = s.alpha_bar[K - 1] as f64;
    assert!((got / want - 1.0).abs() < 1e-3, "ᾱ_K {got} vs {want}");
    // Reference values (notes §2.1).
    assert!((s.betas[0] - 6.31e-4).abs() < 1e-6);
    assert!((s.betas[98] - 0.750).abs() < 1e-3);
    assert_eq!(s.betas[99], 0.999);
    assert!((s.alpha_bar[49] - 0.4938).abs() < 1e-4);
    assert!((got - 2.43e-7).abs() < 0.01e-7);
}

#[test]
fn linear_alpha_bar_matches_closed_form() {
    let s = NoiseSchedule::new(BetaSchedule::linear_default(), K).unwrap();
    let want: f64 = (0..K)
        .map(|i| 1.0 - (1e-4 + (0.02 - 1e-4) * i as f64 / 99.0))
        .product();
    let got = s.alpha_bar[K - 1] as f64;
    assert!((got / want - 1.0).abs() < 1e-5, "{got} vs {want}");
    // docs/design.md §8: linear over 100 steps "ends at ᾱ_K ≈ 0.36, far from pure noise".
    assert!((got - 0.36).abs() < 0.01);
    assert!((s.betas[0] - 1e-4).abs() < 1e-9 && (s.betas[99] - 0.02).abs() < 1e-9);
}

#[test]
fn add_noise_is_the_forward_process() {
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let x = s.add_noise(&[1.0, -0.5], &[0.3, 2.0], 49);
    let ab = s.alpha_bar[49];
    assert_eq!(x[0], ab.sqrt() * 1.0 + (1.0 - ab).sqrt() * 0.3);
    assert_eq!(x[1], ab.sqrt() * -0.5 + (1.0 - ab).sqrt() * 2.0);
}

#[test]
fn bad_schedule_configs_are_rejected() {
    assert!(NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, 1).is_err());
    let bad = BetaSchedule::Linear {
        beta_start: 0.1,
        beta_end: 0.01,
    };
    assert!(NoiseSchedule::new(bad, K).is_err());
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let cfg = SamplerConfig {
        kind: SamplerKind::Ddim { steps: 0, eta: 0.0 },
        clip_sample: true,
    };
    assert!(Sampler::new(&s, cfg).is_err());
    let cfg = SamplerConfig {
        kind: SamplerKind::Ddim {
            steps: 16,
            eta: 1.5,
        },
        clip_sample: true,
    };
    assert!(Sampler::new(&s, cfg).is_err());
}

/// DDIM with eta = 1 over all K steps has exactly DDPM fixed_small's per-step mean and variance.
#[test]
fn ddim_eta1_full_steps_equals_ddpm_fixed_small() {
    for kind in [
        BetaSchedule::SquaredcosCapV2,
        BetaSchedule::linear_default(),
    ] {
        let s = NoiseSchedule::new(kind, K).unwrap();
        for clip in [false, true] {
            let ddpm = Sampler::new(
                &s,
                SamplerConfig {
                    kind: SamplerKind::Ddpm,
                    clip_sample: clip,
                },
            )
            .unwrap();
            let ddim = Sampler::new(
                &s,
                SamplerConfig {
                    kind: SamplerKind::Ddim { steps: K, eta: 1.0 },
                    clip_sample: clip,
                },
            )
            .unwrap();
            assert_eq!(ddpm.timesteps(), ddim.timesteps());
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            for t in 0..K as u16 {
                // With clipping on, use x̂_0 inside [−1, 1], where clipping is the identity for both.
                let ab = s.alpha_bar[t as usize];
                let eps: Vec<f32> = (0..64).map(|_| rng.random_range(-2.0..2.0)).collect();
                let x: Vec<f32> = eps
                    .iter()
                    .map(|&e| {
                        let x0 = if clip {
                            rng.random_range(-0.9f32..0.9)
                        } else {
                            rng.random_range(-3.0f32..3.0)
                        };
                        ab.sqrt() * x0 + (1.0 - ab).sqrt() * e
                    })
                    .collect();
                let (m1, s1) = ddpm.step_mean_std(&x, &eps, t);
                let (m2, s2) = ddim.step_mean_std(&x, &eps, t);
                for (a, b) in m1.iter().zip(&m2) {
                    assert!(
                        (a - b).abs() <= 2e-5 * (1.0 + a.abs()),
                        "{kind:?} t={t}: mean {a} vs {b}"
                    );
                }
                assert!(
                    (s1 * s1 - s2 * s2).abs() <= 1e-4 * s1 * s1 + 1e-9,
                    "t={t}: var {} vs {}",
                    s1 * s1,
                    s2 * s2
                );
                if t == 0 {
                    assert_eq!(s1, 0.0);
                }
            }
        }
    }
}

/// The ideal ε-predictor for data concentrated at one point `x0`.
struct PointMass {
    x0: Vec<f32>,
    ab: Vec<f32>,
}
impl EpsModel for PointMass {
    fn eps(
        &self,
        x: &[f32],
        k: &[u16],
        _cond: &[f32],
        b: usize,
    ) -> xdiffusion::diffusion::Result<Vec<f32>> {
        let n = x.len() / b;
        Ok(x.iter()
            .enumerate()
            .map(|(i, &xi)| {
                let ab = self.ab[k[i / n] as usize];
                (xi - ab.sqrt() * self.x0[i % n]) / (1.0 - ab).sqrt()
            })
            .collect())
    }
}

#[test]
fn samplers_recover_the_data_under_the_ideal_model() {
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let x0 = vec![0.5, -0.25, 0.9, 0.0];
    let m = PointMass {
        x0: x0.clone(),
        ab: s.alpha_bar.clone(),
    };
    for kind in [
        SamplerKind::Ddpm,
        SamplerKind::Ddim {
            steps: 16,
            eta: 0.0,
        },
        SamplerKind::Ddim {
            steps: 10,
            eta: 1.0,
        },
    ] {
        let sm = Sampler::new(
            &s,
            SamplerConfig {
                kind,
                clip_sample: true,
            },
        )
        .unwrap();
        let out = sm
            .sample(&m, &[], 3, 4, &mut ChaCha8Rng::seed_from_u64(1))
            .unwrap();
        for (i, v) in out.iter().enumerate() {
            assert!(
                (v - x0[i % 4]).abs() < 1e-4,
                "{kind:?}: {v} vs {}",
                x0[i % 4]
            );
        }
    }
}

/// Splitting the chain at any step (demo-diffusion's hand-over) equals running it whole.
#[test]
fn sample_range_chains_like_the_full_chain() {
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    // A non-ideal model so that every step matters.
    struct Damped;
    impl EpsModel for Damped {
        fn eps(
            &self,
            x: &[f32],
            k: &[u16],
            _c: &[f32],
            b: usize,
        ) -> xdiffusion::diffusion::Result<Vec<f32>> {
            let n = x.len() / b;
            Ok(x.iter()
                .enumerate()
                .map(|(i, &v)| 0.5 * v + 0.001 * k[i / n] as f32)
                .collect())
        }
    }
    for kind in [
        SamplerKind::Ddpm,
        SamplerKind::Ddim {
            steps: 16,
            eta: 0.0,
        },
    ] {
        let sm = Sampler::new(
            &s,
            SamplerConfig {
                kind,
                clip_sample: true,
            },
        )
        .unwrap();
        let full = sm
            .sample(&Damped, &[], 2, 5, &mut ChaCha8Rng::seed_from_u64(9))
            .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let x: Vec<f32> = (0..10)
            .map(|_| rng.sample(rand_distr::StandardNormal))
            .collect();
        let high = sm
            .sample_range(&Damped, &[], x, 2, 99, 40, &mut rng)
            .unwrap();
        let both = sm
            .sample_range(&Damped, &[], high.clone(), 2, 39, 0, &mut rng)
            .unwrap();
        assert_ne!(high, full);
        assert_eq!(both, full, "{kind:?}");
    }
}

#[test]
fn ddim_timesteps_follow_diffusers() {
    let s = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    let sm = Sampler::new(
        &s,
        SamplerConfig {
            kind: SamplerKind::Ddim {
                steps: 10,
                eta: 0.0,
            },
            clip_sample: true,
        },
    )
    .unwrap();
    assert_eq!(sm.timesteps(), &[90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
    let sm = Sampler::new(&s, SamplerConfig::default()).unwrap();
    assert_eq!(sm.timesteps().len(), 16);
    assert_eq!(sm.timesteps()[0], 90);
    assert_eq!(sm.prev(0), -6);
}

fn ramp_episode(l: usize, tag: u32) -> EpisodeData {
    EpisodeData {
        states: (0..l).map(|t| vec![t as f32, 1.0]).collect(),
        actions: (0..l).map(|t| vec![100.0 + t as f32]).collect(),
        tag,
    }
}

#[test]
fn windows_are_edge_padded_like_the_reference() {
    let h = Horizons::default();
    let w = make_windows(&[ramp_episode(20, 7), ramp_episode(9, 8)], h).unwrap();
    // L − 7 windows per episode at 2/16/8.
    assert_eq!(w.len(), 13 + 2);
    let first = &w[0];
    assert_eq!(first.obs, vec![0.0, 1.0, 0.0, 1.0]);
    let mut want = vec![100.0];
    want.extend((0..15).map(|t| 100.0 + t as f32));
    assert_eq!(first.actions, want);
    assert_eq!((first.episode, first.tag, first.current), (0, 7, 0));
    let last = &w[12];
    assert_eq!(last.obs, vec![11.0, 1.0, 12.0, 1.0]);
    assert_eq!(last.current, 12); // L − 8: the last 7 frames are never the current step
    let mut want: Vec<f32> = (11..20).map(|t| 100.0 + t as f32).collect();
    want.extend([119.0; 7]);
    assert_eq!(last.actions, want);
    assert_eq!((w[13].episode, w[13].tag), (1, 8));
    // Too short for any window: L ≤ 7.
    assert!(make_windows(&[ramp_episode(7, 0)], h).unwrap().is_empty());
}

#[test]
fn bad_episodes_name_the_episode() {
    let mut e = ramp_episode(10, 0);
    e.actions.pop();
    let err = make_windows(&[ramp_episode(10, 0), e], Horizons::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("episodes[1].actions"), "{err}");
    let mut e = ramp_episode(10, 0);
    e.states[3] = vec![1.0];
    let err = make_windows(&[e], Horizons::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("episodes[0] frame 3"), "{err}");
    let bad = Horizons {
        t_o: 2,
        t_p: 8,
        t_a: 8,
    };
    assert!(make_windows(&[ramp_episode(10, 0)], bad).is_err());
}

#[test]
fn normalizer_maps_to_unit_box_and_back() {
    let rows: Vec<Vec<f32>> = vec![
        vec![0.0, 5.0, 2.0],
        vec![10.0, 5.00001, -2.0],
        vec![5.0, 5.0, 0.0],
    ];
    let n = Normalizer::fit(rows.iter().map(|r| r.as_slice()), 3, "t").unwrap();
    let mut x: Vec<f32> = rows.concat();
    n.normalize(&mut x);
    assert_eq!(&x[0..3], &[-1.0, 0.0, 1.0]);
    assert_eq!(x[3], 1.0);
    assert_eq!(x[5], -1.0);
    assert!(
        x[4].abs() < 1e-4,
        "a near-constant dim is shifted to 0, not scaled: {}",
        x[4]
    );
    n.unnormalize(&mut x);
    for (a, b) in x.iter().zip(rows.concat()) {
        assert!((a - b).abs() < 1e-5);
    }
    let json = serde_json::to_string(&n).unwrap();
    assert_eq!(serde_json::from_str::<Normalizer>(&json).unwrap(), n);
    let bad = [vec![0.0, f32::NAN]];
    let err = Normalizer::fit(bad.iter().map(|r| r.as_slice()), 2, "episodes.states").unwrap_err();
    assert!(err.to_string().contains("episodes.states"));
}

#[test]
fn lr_and_ema_schedules_follow_the_reference() {
    let mut c = TrainConfig::quick();
    c.steps = 1000;
    c.warmup_steps = 100;
    c.lr = 1e-4;
    assert_eq!(c.lr_at(0), 0.0);
    assert!((c.lr_at(50) - 0.5e-4).abs() < 1e-12);
    assert!((c.lr_at(100) - 1e-4).abs() < 1e-12);
    assert!((c.lr_at(550) - 0.5e-4).abs() < 1e-9);
    assert!(c.lr_at(1000).abs() < 1e-12);
    // Chi's EMAModel, power 0.75 (notes §5): 0 for the first two updates, 0.405 at the
    // third, 0.822 at the 11th, 0.968 at the 101st, capped at 0.9999.
    assert_eq!(c.ema_decay_at(0), 0.0);
    assert_eq!(c.ema_decay_at(1), 0.0);
    assert!((c.ema_decay_at(2) - 0.4054).abs() < 1e-4);
    assert!((c.ema_decay_at(10) - 0.8222).abs() < 1e-4);
    assert!((c.ema_decay_at(100) - 0.9684).abs() < 1e-4);
    assert_eq!(c.ema_decay_at(10_000_000), 0.9999);
}

#[test]
fn configs_validate_and_round_trip() {
    for c in [TrainConfig::quick(), TrainConfig::paper()] {
        c.validate().unwrap();
        let j = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<TrainConfig>(&j).unwrap(), c);
    }
    assert_eq!(DenoiserConfig::by_name("unet").unwrap().name(), "unet");
    assert!(
        DenoiserConfig::by_name("transformer")
            .unwrap_err()
            .to_string()
            .contains("`mlp` or `unet`")
    );
    let mut c = TrainConfig::quick();
    c.batch_size = 0;
    assert!(c.validate().unwrap_err().to_string().contains("batch_size"));
}

#[test]
fn grasp_point_frames_subtract_the_grasp_point_from_every_point_and_nothing_else() {
    use xdiffusion::diffusion::ObsFrame;
    // Two frames of S = 10: grasp point, one more dim, then two points.
    let obs: Vec<f32> = vec![
        1.0, 2.0, 3.0, 9.0, 1.5, 2.5, 3.5, 0.0, 0.0, 0.0, //
        -1.0, 0.0, 1.0, 7.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0,
    ];
    let rel = [
        [0.5, 0.5, 0.5, -1.0, -2.0, -3.0],
        [1.0, 0.0, -1.0, 2.0, 1.0, 0.0],
    ];
    let replaced = ObsFrame::PointsFromGrasp { skip: 4 }
        .apply(&obs, 10)
        .unwrap();
    let mut want = Vec::new();
    for (f, r) in obs.chunks(10).zip(&rel) {
        want.extend_from_slice(&f[..4]);
        want.extend_from_slice(r);
    }
    assert_eq!(replaced, want);
    let also = ObsFrame::AlsoFromGrasp { skip: 4 };
    let appended = also.apply(&obs, 10).unwrap();
    let mut want = Vec::new();
    for (f, r) in obs.chunks(10).zip(&rel) {
        want.extend_from_slice(f);
        want.extend_from_slice(r);
    }
    assert_eq!(appended, want);
    assert_eq!((also.net_dim(10), also.state_dim(16)), (16, 10));
    assert_eq!(ObsFrame::Absolute.apply(&obs, 10).unwrap(), obs);
    // Frames without whole points after `skip` are an error naming the field.
    for (skip, s) in [(5, 10), (2, 8), (11, 10)] {
        let e = ObsFrame::PointsFromGrasp { skip }
            .apply(&vec![0.0; s], s)
            .unwrap_err();
        assert!(e.to_string().contains("obs_frame"), "{e}");
    }
}
