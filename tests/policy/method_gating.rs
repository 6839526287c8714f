//! The methods over the one trainer: x-diffusion's gate against naive, the data each method
//! admits, the errors for missing data, and saved methods that load back to the same actor.
//! Synthetic episodes (no physics), tiny networks.

use std::path::PathBuf;

use xdiffusion::data::synthetic::{SyntheticConfig, episode};
use xdiffusion::data::{Embodiment, Episode};
use xdiffusion::diffusion::{DenoiserConfig, MlpConfig, TrainConfig};
use xdiffusion::eval::ChunkActor;
use xdiffusion::method::{self, Method, MethodConfig, MethodError, TrainedActor};

fn episodes(n: usize, embodiment: Embodiment, seed0: u64) -> Vec<Episode> {
    let cfg = SyntheticConfig {
        steps: 30,
        keypoints: 2,
        frames: 2,
    };
    (0..n as u64)
        .map(|i| {
            let mut e = episode(seed0 + i, embodiment, &cfg);
            // Every other human demo "failed its replay", for the filtered baseline.
            e.meta.robot_feasible = (embodiment == Embodiment::Human).then_some(i % 2 == 0);
            e
        })
        .collect()
}

fn cfg() -> MethodConfig {
    let mut c = MethodConfig::new(TrainConfig {
        net: DenoiserConfig::Mlp(MlpConfig {
            hidden: 32,
            blocks: 1,
            step_embed_dim: 16,
        }),
        steps: 25,
        batch_size: 16,
        warmup_steps: 2,
        lr: 1e-3,
        checkpoint_every: 0,
        seed: 5,
        ..TrainConfig::quick()
    });
    c.classifier.steps = 30;
    c.classifier.batch_size = 32;
    c.kstar.draws = 2;
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xdiff_method_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn refs(v: &[Episode]) -> Vec<&Episode> {
    v.iter().collect()
}

/// `method::train` on synthetic data with the test config, in memory.
fn train(
    m: Method,
    r: &[Episode],
    h: &[Episode],
    kstar: Option<Vec<Option<u16>>>,
) -> Result<(TrainedActor, method::MethodReport), MethodError> {
    method::train(
        m,
        &refs(r),
        &refs(h),
        &cfg(),
        kstar,
        "synthetic",
        0.5,
        None,
        false,
    )
}

#[test]
fn x_diffusion_with_every_kstar_zero_is_naive() {
    let (r, h) = (
        episodes(2, Embodiment::Robot, 0),
        episodes(3, Embodiment::Human, 100),
    );
    let (dn, dx) = (tmp("naive"), tmp("xdiff0"));
    let c = cfg();
    let (_, naive) = method::train(
        Method::Naive,
        &refs(&r),
        &refs(&h),
        &c,
        None,
        "synthetic",
        0.5,
        Some(&dn),
        false,
    )
    .unwrap();
    let human_windows = naive.human_windows;
    let (_, xd) = method::train(
        Method::XDiffusion,
        &refs(&r),
        &refs(&h),
        &c,
        Some(vec![Some(0); human_windows]),
        "synthetic",
        0.5,
        Some(&dx),
        false,
    )
    .unwrap();
    assert_eq!(naive.final_loss.to_bits(), xd.final_loss.to_bits());
    for f in ["model.safetensors", "ema.safetensors"] {
        assert_eq!(
            std::fs::read(dn.join(f)).unwrap(),
            std::fs::read(dx.join(f)).unwrap(),
            "{f} differs"
        );
    }
    assert_eq!(xd.human_admitted_share, 1.0);
}

#[test]
fn never_admitted_humans_leave_only_the_robot_windows_counted() {
    let (r, h) = (
        episodes(2, Embodiment::Robot, 0),
        episodes(3, Embodiment::Human, 100),
    );
    let n_h = {
        let (_, rep) = train(Method::Naive, &r, &h, None).unwrap();
        rep.human_windows
    };
    let (_, rep) = train(Method::XDiffusion, &r, &h, Some(vec![None; n_h])).unwrap();
    assert_eq!(rep.human_admitted_share, 0.0);
}

#[test]
fn x_diffusion_computes_kstar_when_not_given() {
    // Three episodes of each body: cross-fitting trains, selects and scores on separate ones.
    let (r, h) = (
        episodes(3, Embodiment::Robot, 0),
        episodes(3, Embodiment::Human, 100),
    );
    let (_, rep) = train(Method::XDiffusion, &r, &h, None).unwrap();
    let k = rep.kstar.expect("x-diffusion reports k*");
    assert_eq!(k.kstar.len(), rep.human_windows);
    assert_eq!(k.summary.admitted_by_k.len(), 100);
    assert_eq!(k.by_tau.len(), 3);
    // The admitted share the trainer used is the one k* implies.
    let implied = k
        .kstar
        .iter()
        .map(|g| g.map_or(0.0, |m| (100 - m) as f64 / 100.0))
        .sum::<f64>()
        / k.kstar.len() as f64;
    assert!((implied - rep.human_admitted_share).abs() < 1e-12);
}

#[test]
fn filtered_keeps_only_replay_feasible_human_demos() {
    let (r, mut h) = (
        episodes(2, Embodiment::Robot, 0),
        episodes(4, Embodiment::Human, 100),
    );
    let (_, rep) = train(Method::Filtered, &r, &h, None).unwrap();
    assert_eq!((rep.human_episodes, rep.human_episodes_used), (4, 2));
    h[1].meta.robot_feasible = None;
    let err = train(Method::Filtered, &r, &h, None).err().unwrap();
    assert!(
        matches!(err, MethodError::NotReplayed { seed: 101, .. }),
        "{err}"
    );
}

#[test]
fn methods_that_need_a_body_say_so_when_it_is_missing() {
    let (r, h) = (
        episodes(1, Embodiment::Robot, 0),
        episodes(1, Embodiment::Human, 100),
    );
    let none: Vec<&Episode> = Vec::new();
    for m in [
        Method::Naive,
        Method::Filtered,
        Method::DemoDiffusion,
        Method::XDiffusion,
    ] {
        let err = method::train(m, &refs(&r), &none, &cfg(), None, "t", 0.0, None, false)
            .err()
            .unwrap();
        assert!(
            matches!(
                err,
                MethodError::NoEpisodes {
                    embodiment: "human",
                    ..
                }
            ),
            "{m}: {err}"
        );
        assert!(err.to_string().contains("human"), "{err}");
    }
    for m in Method::ALL {
        let err = method::train(m, &none, &refs(&h), &cfg(), None, "t", 0.0, None, false)
            .err()
            .unwrap();
        assert!(
            matches!(
                err,
                MethodError::NoEpisodes {
                    embodiment: "robot",
                    ..
                }
            ),
            "{m}: {err}"
        );
    }
    assert!(matches!(
        method::kstar_for(&refs(&r), &none, &cfg()),
        Err(MethodError::NoEpisodes { .. })
    ));
}

#[test]
fn saved_demo_diffusion_loads_back_to_the_same_chunks() {
    let (r, h) = (
        episodes(2, Embodiment::Robot, 0),
        episodes(2, Embodiment::Human, 100),
    );
    let dir = tmp("demo");
    let (actor, _) = method::train(
        Method::DemoDiffusion,
        &refs(&r),
        &refs(&h),
        &cfg(),
        None,
        "synthetic",
        1.0,
        Some(&dir),
        false,
    )
    .unwrap();
    let (loaded, meta) = TrainedActor::load(&dir).unwrap();
    assert_eq!(meta.method, Method::DemoDiffusion);
    assert_eq!(meta.switch_k, Some(40));
    let s = actor.shape();
    let obs: Vec<f32> = (0..2 * s.cond_dim).map(|i| 0.3 + 1e-3 * i as f32).collect();
    let noise: Vec<f32> = (0..2 * s.chunk_len())
        .map(|i| ((i * 7919) % 13) as f32 / 6.5 - 1.0)
        .collect();
    let a = actor.chunks(&obs, noise.clone(), 2).unwrap();
    let b = loaded.chunks(&obs, noise, 2).unwrap();
    assert_eq!(a, b);
    assert!(a.iter().all(|v| v.is_finite()));
}

/// The study trains one policy per trainer-input fingerprint, so the fingerprint must be the
/// same exactly when the trainer sees the same inputs, and the policies must then be equal.
#[test]
fn methods_with_the_same_trainer_inputs_share_a_fingerprint_and_train_the_same_policy() {
    let r = episodes(2, Embodiment::Robot, 0);
    let mut h = episodes(4, Embodiment::Human, 100);
    let key = |m: Method, h: &[Episode], kstar: Option<Vec<Option<u16>>>| {
        method::prepare(m, &refs(&r), &refs(h), &cfg(), kstar)
            .unwrap()
            .fingerprint()
    };
    let windows = method::prepare(Method::Naive, &refs(&r), &refs(&h), &cfg(), None)
        .unwrap()
        .report()
        .human_windows;
    let naive = key(Method::Naive, &h, None);
    // Every k* = 0 is naive's gate; one window gated at k = 1 is not.
    assert_eq!(
        key(Method::XDiffusion, &h, Some(vec![Some(0); windows])),
        naive
    );
    let mut one = vec![Some(0); windows];
    one[windows / 2] = Some(1);
    assert_ne!(key(Method::XDiffusion, &h, Some(one)), naive);
    // Filtered drops the infeasible half: other inputs; with every demo feasible, naive's.
    assert_ne!(key(Method::Filtered, &h, None), naive);
    for e in &mut h {
        e.meta.robot_feasible = Some(true);
    }
    assert_eq!(key(Method::Filtered, &h, None), naive);
    // Robot-only ignores the human demos; demo-diffusion trains two policies.
    assert_eq!(
        key(Method::RobotOnly, &h, None),
        key(Method::RobotOnly, &[], None)
    );
    assert_ne!(key(Method::RobotOnly, &h, None), naive);
    assert_ne!(key(Method::DemoDiffusion, &h, None), naive);
    // One action value changed by one ulp changes the fingerprint.
    let mut nudged = h.clone();
    let a = &mut nudged[0].steps[3].action[0];
    *a = f32::from_bits(a.to_bits() + 1);
    assert_ne!(key(Method::Naive, &nudged, None), naive);
    // And equal fingerprints train equal policies.
    let (fa, _) = train(Method::Filtered, &r, &h, None).unwrap();
    let (na, _) = train(Method::Naive, &r, &h, None).unwrap();
    let s = na.shape();
    let obs: Vec<f32> = (0..2 * s.cond_dim).map(|i| 0.3 + 1e-3 * i as f32).collect();
    let noise: Vec<f32> = (0..2 * s.chunk_len())
        .map(|i| ((i * 7919) % 13) as f32 / 6.5 - 1.0)
        .collect();
    assert_eq!(
        fa.chunks(&obs, noise.clone(), 2).unwrap(),
        na.chunks(&obs, noise, 2).unwrap()
    );
}
