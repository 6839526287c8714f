//! Network and training tests on synthetic data: shapes and parameter count, gating, the
//! k_min = 0 ≡ ungated identity, determinism across runs and thread counts, bit-identical
//! resume, NaN handling, bad checkpoints, batched policy, and overfitting one trajectory.

use std::path::PathBuf;

use xdiffusion::diffusion::denoiser::{StepHyper, TrainBatch};
use xdiffusion::diffusion::window::make_windows;
use xdiffusion::diffusion::{
    ActionFrame, DenoiserConfig, DiffusionError, EpisodeData, GateSampling, Horizons, MlpConfig,
    NetShape, ObsActNormalizer, Policy, SamplerConfig, SamplerKind, TrainConfig, TrainSet, Trainer,
    UnetConfig, Weights,
};

/// A smooth 3-D loop in metres: state = [x, y, z, phase], action = next position.
fn loop_episode(l: usize, offset: f32, tag: u32) -> EpisodeData {
    let pos = |t: usize| {
        let a = std::f32::consts::TAU * t as f32 / l as f32;
        vec![
            0.4 + 0.15 * a.cos() + offset,
            0.15 * a.sin(),
            0.1 + 0.05 * t as f32 / l as f32,
        ]
    };
    EpisodeData {
        states: (0..l)
            .map(|t| {
                let mut s = pos(t);
                s.push(t as f32 / l as f32);
                s
            })
            .collect(),
        actions: (0..l).map(|t| pos((t + 1).min(l - 1))).collect(),
        tag,
    }
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xdiff-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn small_mlp() -> DenoiserConfig {
    DenoiserConfig::Mlp(MlpConfig {
        hidden: 64,
        blocks: 2,
        step_embed_dim: 16,
    })
}

fn small_unet() -> DenoiserConfig {
    DenoiserConfig::Unet(UnetConfig {
        down_dims: vec![16, 32],
        kernel_size: 5,
        step_embed_dim: 16,
    })
}

fn cfg(net: DenoiserConfig, steps: u64) -> TrainConfig {
    TrainConfig {
        net,
        steps,
        batch_size: 16,
        warmup_steps: 2,
        lr: 1e-3,
        checkpoint_every: 0,
        seed: 11,
        // The synthetic episodes are made with `make_windows`, in absolute units.
        action_frame: ActionFrame::Absolute,
        ..TrainConfig::quick()
    }
}

fn data(n_eps: usize) -> (Vec<EpisodeData>, ObsActNormalizer) {
    let eps: Vec<EpisodeData> = (0..n_eps)
        .map(|i| loop_episode(30, 0.02 * i as f32, i as u32))
        .collect();
    let norm = ObsActNormalizer::fit(&eps).unwrap();
    (eps, norm)
}

fn fnv(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf29ce484222325u64, |h, &x| {
        (h ^ x as u64).wrapping_mul(0x100000001b3)
    })
}

/// FNV hashes of (ema, model, adam_m, adam_v), so failures print short.
fn weights_bytes(t: &Trainer) -> Vec<String> {
    t.denoiser()
        .save(true)
        .unwrap()
        .into_iter()
        .map(|(n, b)| format!("{n}:{:016x}", fnv(&b)))
        .collect()
}

fn hashes(blobs: Vec<(String, Vec<u8>)>) -> Vec<String> {
    blobs
        .into_iter()
        .map(|(n, b)| format!("{n}:{:016x}", fnv(&b)))
        .collect()
}

#[test]
fn unet_matches_reference_param_count_and_shapes() {
    // docs/experiments/diffusion.md ("The ML crate"): A = 10, T = 16, [64,128,256], k5,
    // 128-d step emb, cond 60 has 4,634,826 parameters in burn, candle and PyTorch alike.
    let shape = NetShape {
        horizon: 16,
        action_dim: 10,
        cond_dim: 60,
    };
    let den = DenoiserConfig::Unet(UnetConfig::default())
        .build(shape, 0)
        .unwrap();
    assert_eq!(den.num_params(), 4_634_826);
    let b = 3;
    let out = den
        .predict_eps(
            Weights::Ema,
            &vec![0.1; b * 160],
            &[0, 50, 99],
            &vec![0.2; b * 60],
        )
        .unwrap();
    assert_eq!(out.len(), b * 160);
    assert!(out.iter().all(|v| v.is_finite()));
    let mlp = DenoiserConfig::Mlp(MlpConfig::default())
        .build(shape, 0)
        .unwrap();
    let out = mlp
        .predict_eps(
            Weights::Online,
            &vec![0.1; b * 160],
            &[0, 50, 99],
            &vec![0.2; b * 60],
        )
        .unwrap();
    assert_eq!(out.len(), b * 160);
    // Bad shapes are errors, not panics.
    assert!(
        mlp.predict_eps(Weights::Ema, &[0.0; 10], &[0], &[0.0; 60])
            .is_err()
    );
    let bad = DenoiserConfig::Unet(UnetConfig {
        down_dims: vec![64, 128, 256, 512],
        ..UnetConfig::default()
    });
    let err = bad
        .build(
            NetShape {
                horizon: 12,
                ..shape
            },
            0,
        )
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("unet.down_dims"), "{err}");
}

#[test]
fn same_seed_same_weights_and_different_seed_differs() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    for net in [small_mlp(), small_unet()] {
        let run = |seed| {
            let mut t = Trainer::new(
                TrainConfig {
                    seed,
                    ..cfg(net.clone(), 4)
                },
                &set,
                norm.clone(),
            )
            .unwrap();
            let r = t.train(None, false).unwrap();
            (weights_bytes(&t), r.losses)
        };
        let (a, la) = run(5);
        let (b, lb) = run(5);
        assert_eq!(
            la.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            lb.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(a, b);
        assert_ne!(run(6).0, a);
    }
}

fn weight_hash_after_training() -> String {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let mut out = String::new();
    // XDIFF_DET_FULL=1: the default sizes (tensors above burn-flex's 64K-element parallel
    // chunk) at batch 128; used by the ignored `identical_weights_default_sizes`.
    let full = std::env::var("XDIFF_DET_FULL").is_ok();
    let nets = if full {
        vec![
            DenoiserConfig::Mlp(MlpConfig::default()),
            DenoiserConfig::Unet(UnetConfig::default()),
        ]
    } else {
        vec![small_mlp(), small_unet()]
    };
    for net in nets {
        let mut c = cfg(net, if full { 2 } else { 3 });
        c.batch_size = if full { 128 } else { 64 };
        let mut t = Trainer::new(c, &set, norm.clone()).unwrap();
        t.train(None, false).unwrap();
        for h in weights_bytes(&t) {
            out.push_str(&h);
            out.push(' ');
        }
    }
    out
}

/// Child of the thread-count tests; prints the weight hashes.
#[test]
#[ignore = "run by identical_weights_with_one_and_two_threads in a child process"]
fn thread_determinism_child() {
    println!("HASH {}", weight_hash_after_training());
}

/// Runs [`thread_determinism_child`] in a fresh process with `RAYON_NUM_THREADS=threads`.
fn child_hash(threads: &str, full: bool) -> String {
    let exe = std::env::current_exe().unwrap();
    // Its test name in this binary: the module path without the crate's name
    // (`diffusion_train::thread_determinism_child` in the `policy` test binary).
    let name = match module_path!().split_once("::") {
        Some((_, module)) => format!("{module}::thread_determinism_child"),
        None => "thread_determinism_child".to_string(),
    };
    let mut cmd = std::process::Command::new(&exe);
    cmd.args([
        "--ignored",
        "--exact",
        &name,
        "--nocapture",
        "--test-threads",
        "1",
    ])
    .env("RAYON_NUM_THREADS", threads);
    if full {
        cmd.env("XDIFF_DET_FULL", "1");
    }
    let out = cmd.output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "child failed: {s} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    s.lines()
        .find_map(|l| l.split_once("HASH ").map(|(_, h)| h.to_string()))
        .expect("child printed a hash")
}

#[test]
fn identical_weights_with_one_and_two_threads() {
    let (h1, h2) = (child_hash("1", false), child_hash("2", false));
    assert_eq!(h1, h2, "weights differ between 1 and 2 threads");
    assert_eq!(h1, weight_hash_after_training(), "in-process run differs");
}

/// The same at the default network sizes and batch 128 (slow: two U-Net steps per child).
#[test]
#[ignore = "slow (default-size U-Net); run with --ignored"]
fn identical_weights_default_sizes() {
    assert_eq!(
        child_hash("1", true),
        child_hash("2", true),
        "weights differ between 1 and 2 threads"
    );
}

/// A sample with weight 0 (k < k_min) contributes exactly zero gradient: replacing its inputs
/// by garbage leaves the updated weights bit-identical; with weight 1 they change.
#[test]
fn gated_sample_contributes_exactly_zero_gradient() {
    let shape = NetShape {
        horizon: 16,
        action_dim: 3,
        cond_dim: 8,
    };
    for net in [small_mlp(), small_unet()] {
        let b = 6;
        let n = shape.chunk_len();
        let mk =
            |s: f32| -> Vec<f32> { (0..b * n).map(|i| ((i as f32) * 0.37 + s).sin()).collect() };
        let (x, e) = (mk(0.0), mk(1.0));
        let cond: Vec<f32> = (0..b * 8).map(|i| (i as f32 * 0.11).cos()).collect();
        let k = [3u16, 50, 99, 10, 70, 0];
        let hp = StepHyper {
            lr: 1e-3,
            betas: (0.95, 0.999),
            eps: 1e-8,
            weight_decay: 1e-6,
            clip_norm: Some(5.0),
            ema_decay: 0.5,
        };
        // Sample 3 replaced by garbage.
        let (mut x2, mut e2, mut c2) = (x.clone(), e.clone(), cond.clone());
        for v in &mut x2[3 * n..4 * n] {
            *v = 7.5;
        }
        for v in &mut e2[3 * n..4 * n] {
            *v = -3.0;
        }
        for v in &mut c2[3 * 8..4 * 8] {
            *v = 9.0;
        }
        let mut k2 = k;
        k2[3] = 42;
        let run = |w: &[f32], x: &[f32], e: &[f32], c: &[f32], k: &[u16]| {
            let mut d = net.build(shape, 1).unwrap();
            let st = d
                .train_step(
                    &TrainBatch {
                        b,
                        x_noisy: x,
                        eps: e,
                        k,
                        cond: c,
                        weights: w,
                    },
                    &hp,
                )
                .unwrap();
            (hashes(d.save(true).unwrap()), st)
        };
        let w0 = [1.0, 1.0, 1.0, 0.0, 1.0, 1.0];
        let (a, sa) = run(&w0, &x, &e, &cond, &k);
        let (b_, sb) = run(&w0, &x2, &e2, &c2, &k2);
        assert_eq!(sa.loss.to_bits(), sb.loss.to_bits());
        assert_eq!(sa.counted, 5);
        assert_eq!(a, b_, "{}: a gated sample changed the update", net.name());
        let w1 = [1.0; 6];
        let (c_, _) = run(&w1, &x, &e, &cond, &k);
        let (d_, _) = run(&w1, &x2, &e2, &c2, &k2);
        assert_ne!(c_, d_, "control: a counted sample must change the update");
        // No counted sample: the weights do not move at all.
        let (z, sz) = run(&[0.0; 6], &x, &e, &cond, &k);
        let fresh = hashes(net.build(shape, 1).unwrap().save(true).unwrap());
        assert_eq!((sz.counted, sz.loss), (0, 0.0));
        assert_eq!(z, fresh);
    }
}

#[test]
fn all_kmin_zero_equals_ungated() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let run = |gate| {
        let mut t = Trainer::new(
            TrainConfig {
                gate,
                ..cfg(small_mlp(), 5)
            },
            &set,
            norm.clone(),
        )
        .unwrap();
        let r = t.train(None, false).unwrap();
        (
            weights_bytes(&t),
            r.losses.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            r.counted_share,
        )
    };
    let off = run(GateSampling::Off);
    assert_eq!(off.2, 1.0);
    assert_eq!(run(GateSampling::Admissible), off);
    assert_eq!(run(GateSampling::Masked), off);
}

#[test]
fn never_admitted_samples_give_no_gradient() {
    let (eps, norm) = data(3);
    let h = Horizons::default();
    let robot = make_windows(&eps[..1], h).unwrap();
    let human = make_windows(&eps[1..], h).unwrap();
    let robot_only = TrainSet::ungated(robot.clone());
    let mut mixed = TrainSet::ungated(robot.clone());
    mixed.windows.extend(human.iter().cloned());
    mixed.k_min.extend(human.iter().map(|_| None));
    mixed.robot.extend(human.iter().map(|_| false));
    let run = |set: &TrainSet, gate| {
        let mut t = Trainer::new(
            TrainConfig {
                gate,
                ..cfg(small_mlp(), 5)
            },
            set,
            norm.clone(),
        )
        .unwrap();
        let r = t.train(None, false).unwrap();
        (weights_bytes(&t), r)
    };
    let (a, ra) = run(&robot_only, GateSampling::Admissible);
    let (b, rb) = run(&mixed, GateSampling::Admissible);
    assert_eq!(a, b, "None samples changed the weights");
    assert!((rb.admitted_share - 1.0 / 3.0).abs() < 1e-9);
    assert_eq!(ra.admitted_share, 1.0);
    // Masked: None samples are drawn but never counted; ~1/3 of slots count.
    let (_, rm) = run(&mixed, GateSampling::Masked);
    assert!(
        rm.counted_share > 0.15 && rm.counted_share < 0.5,
        "{}",
        rm.counted_share
    );
    // Everything None is an error, not a silent no-op run.
    let none = TrainSet {
        windows: human.clone(),
        k_min: vec![None; human.len()],
        robot: vec![false; human.len()],
    };
    assert!(Trainer::new(cfg(small_mlp(), 5), &none, norm.clone()).is_err());
}

#[test]
fn masked_gate_counts_only_k_at_or_above_kmin() {
    let (eps, norm) = data(2);
    let w = make_windows(&eps, Horizons::default()).unwrap();
    let set = TrainSet {
        k_min: vec![Some(75); w.len()],
        robot: vec![true; w.len()],
        windows: w,
    };
    let mut c = cfg(small_mlp(), 20);
    c.gate = GateSampling::Masked;
    c.batch_size = 64;
    let r = Trainer::new(c, &set, norm)
        .unwrap()
        .train(None, false)
        .unwrap();
    // P(k ≥ 75) = 0.25 for k ~ U[0, 100); 1280 draws.
    assert!((r.counted_share - 0.25).abs() < 0.05, "{}", r.counted_share);
}

#[test]
fn resume_is_bit_identical_to_an_uninterrupted_run() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    for net in [small_mlp(), small_unet()] {
        let c = TrainConfig {
            checkpoint_every: 3,
            ..cfg(net.clone(), 7)
        };
        let mut full = Trainer::new(c.clone(), &set, norm.clone()).unwrap();
        let rf = full.train(None, false).unwrap();
        let dir = tmpdir(&format!("resume-{}", net.name()));
        let mut part = Trainer::new(c.clone(), &set, norm.clone()).unwrap();
        part.train_until(3, Some(&dir), false).unwrap();
        drop(part);
        let mut resumed = Trainer::resume(&dir, c.clone(), &set, norm.clone()).unwrap();
        assert_eq!(resumed.step_count(), 3);
        let rr = resumed.train(Some(&dir), false).unwrap();
        assert_eq!(rr.steps, 7);
        assert_eq!(
            rf.losses[3..]
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>(),
            rr.losses.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(
            weights_bytes(&full),
            weights_bytes(&resumed),
            "{}",
            net.name()
        );
        // The policy loaded from disk predicts exactly what the in-memory one does.
        let p_disk = Policy::load(&dir).unwrap();
        let p_mem = full.into_policy();
        let obs = &set.windows[4].obs;
        assert_eq!(
            p_disk.predict(obs, 3).unwrap(),
            p_mem.predict(obs, 3).unwrap()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn mismatched_or_corrupt_checkpoints_are_clear_errors() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let c = cfg(small_mlp(), 2);
    let dir = tmpdir("corrupt");
    Trainer::new(c.clone(), &set, norm.clone())
        .unwrap()
        .train(Some(&dir), false)
        .unwrap();

    // Another network config.
    let other = TrainConfig {
        net: DenoiserConfig::Mlp(MlpConfig {
            hidden: 32,
            blocks: 2,
            step_embed_dim: 16,
        }),
        ..c.clone()
    };
    match Trainer::resume(&dir, other, &set, norm.clone()) {
        Err(DiffusionError::Mismatch { field, .. }) => assert_eq!(field, "config.net"),
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("resumed into a mismatched config"),
    }
    // Other data.
    let (eps3, norm3) = data(3);
    let set3 = TrainSet::ungated(make_windows(&eps3, Horizons::default()).unwrap());
    assert!(matches!(
        Trainer::resume(&dir, c.clone(), &set3, norm3),
        Err(DiffusionError::Mismatch { .. })
    ));
    // Weights of another network size into this one.
    let shape = NetShape {
        horizon: 16,
        action_dim: 3,
        cond_dim: 8,
    };
    let big = DenoiserConfig::Mlp(MlpConfig {
        hidden: 32,
        blocks: 2,
        step_embed_dim: 16,
    })
    .build(shape, 0)
    .unwrap();
    let mut small = small_mlp().build(shape, 0).unwrap();
    let err = small.load(&big.save(false).unwrap(), 0).unwrap_err();
    assert!(matches!(err, DiffusionError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("do not fit"), "{err}");

    // Flipped bytes in the EMA weights: caught by the recorded hash.
    let ema = dir.join("ema.safetensors");
    let mut bytes = std::fs::read(&ema).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&ema, &bytes).unwrap();
    let err = Policy::load(&dir).err().unwrap();
    assert!(matches!(err, DiffusionError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("ema.safetensors"), "{err}");

    // Garbage whose hash the JSON agrees with: the safetensors parser rejects it.
    let junk = b"this is not a safetensors file".to_vec();
    std::fs::write(&ema, &junk).unwrap();
    let meta_path = dir.join("checkpoint.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
    for f in meta["files"].as_array_mut().unwrap() {
        if f["name"] == "ema" {
            f["bytes"] = junk.len().into();
            let h = junk.iter().fold(0xcbf29ce484222325u64, |h, &x| {
                (h ^ x as u64).wrapping_mul(0x100000001b3)
            });
            f["fnv1a"] = format!("{h:016x}").into();
        }
    }
    std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
    let err = Policy::load(&dir).err().unwrap();
    assert!(
        err.to_string().contains("not a readable safetensors"),
        "{err}"
    );
    // A missing directory names the file.
    let err = Policy::load(&dir.join("nope")).err().unwrap();
    assert!(err.to_string().contains("checkpoint.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn non_finite_loss_stops_training_and_keeps_the_last_checkpoint() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    // An absurd LR with no warm-up blows the weights up within a few steps.
    let c = TrainConfig {
        lr: 1e30,
        warmup_steps: 0,
        clip_norm: None,
        checkpoint_every: 1,
        ..cfg(small_mlp(), 50)
    };
    let dir = tmpdir("nan");
    let mut t = Trainer::new(c, &set, norm).unwrap();
    let err = t.train(Some(&dir), false).unwrap_err();
    let DiffusionError::NonFinite { step, .. } = err else {
        panic!("expected NonFinite, got {err}")
    };
    assert!(step >= 2, "step {step}");
    assert!(err.to_string().contains("last good checkpoint"));
    assert_eq!(t.step_count(), step - 1, "the failed step is not counted");
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!(meta["step"].as_u64().unwrap(), step - 1);
    Policy::load(&dir).expect("the last good checkpoint still loads");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn batched_policy_matches_per_sample_calls() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let mut t = Trainer::new(cfg(small_unet(), 3), &set, norm).unwrap();
    t.train(None, false).unwrap();
    let p = t.into_policy();
    let obs: Vec<f32> = [0, 5, 9]
        .iter()
        .flat_map(|&i| set.windows[i].obs.clone())
        .collect();
    let n = 16 * 3;
    let batch = p.predict(&obs, 77).unwrap();
    assert_eq!(batch.len(), 3 * n);
    // DDIM eta = 0 draws only the initial noise; sample 0 of the batch uses the first n draws,
    // exactly as a batch of one with the same seed.
    let single = p.predict(&set.windows[0].obs, 77).unwrap();
    for (a, b) in batch[..n].iter().zip(&single) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    // T_a actions of A = 3 each (the profile's T_a, not a pinned 8).
    assert_eq!(p.executable(&batch[..n]).len(), p.horizons().t_a * 3);
    assert!(p.predict(&obs[..5], 0).is_err());
}

/// Overfit one trajectory: the loss goes to ~0 and the policy reproduces the demo to a few
/// mm. Measured (seed 1): DDPM max 6 mm / DDIM-16 max 11 mm over all executed actions.
#[test]
fn overfits_one_trajectory() {
    let eps = vec![loop_episode(20, 0.0, 0)];
    let norm = ObsActNormalizer::fit(&eps).unwrap();
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let c = TrainConfig {
        net: DenoiserConfig::Mlp(MlpConfig {
            hidden: 256,
            blocks: 3,
            step_embed_dim: 32,
        }),
        steps: 2000,
        batch_size: 64,
        lr: 3e-3,
        warmup_steps: 100,
        seed: 1,
        checkpoint_every: 0,
        action_frame: ActionFrame::Absolute,
        ..TrainConfig::quick()
    };
    let mut t = Trainer::new(c, &set, norm).unwrap();
    let r = t.train(None, false).unwrap();
    let first: f32 = r.losses[..50].iter().sum::<f32>() / 50.0;
    assert!(
        r.final_loss < 0.01 && r.final_loss < first / 50.0,
        "loss {first} → {}",
        r.final_loss
    );
    let mut p = t.into_policy();
    let obs: Vec<f32> = set.windows.iter().flat_map(|w| w.obs.clone()).collect();
    let n = 16 * 3;
    let errors = |p: &Policy| {
        let pred = p.predict(&obs, 5).unwrap();
        let mut e = Vec::new();
        for (i, w) in set.windows.iter().enumerate() {
            let exec_pred = p.executable(&pred[i * n..(i + 1) * n]);
            for (a, b) in exec_pred.iter().zip(p.executable(&w.actions)) {
                e.push((a - b).abs());
            }
        }
        let max = e.iter().cloned().fold(0.0f32, f32::max);
        (max, e.iter().sum::<f32>() / e.len() as f32)
    };
    let (ddim_max, ddim_mean) = errors(&p);
    p.set_sampler(SamplerConfig {
        kind: SamplerKind::Ddpm,
        clip_sample: true,
    });
    let (ddpm_max, ddpm_mean) = errors(&p);
    eprintln!(
        "overfit: loss {first:.4} → {:.5}; DDIM-16 max {:.1} mean {:.1} mm; DDPM max {:.1} mean {:.1} mm",
        r.final_loss,
        ddim_max * 1e3,
        ddim_mean * 1e3,
        ddpm_max * 1e3,
        ddpm_mean * 1e3
    );
    assert!(
        ddpm_max < 8e-3 && ddpm_mean < 3e-3,
        "DDPM error max {ddpm_max} mean {ddpm_mean} m"
    );
    assert!(
        ddim_max < 15e-3 && ddim_mean < 4e-3,
        "DDIM error max {ddim_max} mean {ddim_mean} m"
    );
}

/// Wall time of one policy at the `quick` profile on 50 synthetic episodes (prints it).
#[test]
#[ignore = "timing run (minutes); cargo test --release --test policy -- --ignored quick_profile --nocapture"]
fn quick_profile_train_time() {
    let eps: Vec<EpisodeData> = (0..50)
        .map(|i| loop_episode(60, 0.002 * i as f32, 0))
        .collect();
    let norm = ObsActNormalizer::fit(&eps).unwrap();
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let mut t = Trainer::new(TrainConfig::quick(), &set, norm).unwrap();
    let r = t.train(None, false).unwrap();
    eprintln!(
        "quick profile: {} windows, {} steps, {} params, {:.1} s ({:.1} steps/s), final loss {:.4}",
        set.windows.len(),
        r.steps,
        r.params,
        r.train_s,
        r.steps_per_s,
        r.final_loss
    );
    assert!(r.final_loss < r.losses[0]);
}

#[test]
fn robot_share_sets_the_robot_share_of_batch_slots() {
    // One robot episode beside two human ones: a proportional batch is ~1/3 robot. Human
    // windows are never admitted and the gate is Masked, so exactly the robot slots count.
    // Under robot_share p the human mass is (1 − p) whether or not it is admitted.
    let (eps, norm) = data(3);
    let h = Horizons::default();
    let robot = make_windows(&eps[..1], h).unwrap();
    let human = make_windows(&eps[1..], h).unwrap();
    let mixed = TrainSet::cotrain(robot.clone(), human.clone(), vec![None; human.len()]);
    let run = |set: &TrainSet, share| {
        let c = TrainConfig {
            gate: GateSampling::Masked,
            robot_share: share,
            ..cfg(small_mlp(), 40)
        };
        let mut t = Trainer::new(c, set, norm.clone()).unwrap();
        let r = t.train(None, false).unwrap();
        (weights_bytes(&t), r.counted_share)
    };
    // 640 draws each: ±0.1 is 5 standard errors.
    let (_, quarter) = run(&mixed, Some(0.25));
    assert!((quarter - 0.25).abs() < 0.1, "share 0.25 gave {quarter}");
    let (_, half) = run(&mixed, Some(0.5));
    assert!((half - 0.5).abs() < 0.1, "share 0.5 gave {half}");
    let (_, prop) = run(&mixed, None);
    assert!(prop > 0.2 && prop < 0.45, "proportional share {prop}");
    // A one-body set ignores the share: the same draws, the same weights.
    let robot_only = TrainSet::ungated(robot);
    assert_eq!(run(&robot_only, Some(0.5)).0, run(&robot_only, None).0);
    // Out-of-range shares are config errors naming the field.
    for bad in [0.0, 1.0, f64::NAN] {
        let c = TrainConfig {
            robot_share: Some(bad),
            ..cfg(small_mlp(), 1)
        };
        let e = Trainer::new(c, &mixed, norm.clone())
            .err()
            .expect("rejected");
        assert!(e.to_string().contains("robot_share"), "{e}");
    }
}

#[test]
fn admissible_gate_draws_windows_in_proportion_to_their_admitted_share() {
    // Human windows with k* = 75 are admitted at a quarter of the k: each takes a quarter of
    // a robot window's slots (and every slot counts).
    let (eps, norm) = data(3);
    let h = Horizons::default();
    let robot = make_windows(&eps[..1], h).unwrap();
    let human = make_windows(&eps[1..], h).unwrap();
    let (n_r, n_h) = (robot.len() as f64, human.len() as f64);
    let set = TrainSet::cotrain(robot, human.clone(), vec![Some(75); human.len()]);
    let run = |share| {
        let c = TrainConfig {
            robot_share: share,
            batch_size: 64,
            ..cfg(small_mlp(), 40)
        };
        let mut t = Trainer::new(c, &set, norm.clone()).unwrap();
        t.train(None, false).unwrap()
    };
    let prop = run(None);
    assert_eq!(prop.counted_share, 1.0, "no slot is masked");
    let expect = n_r / (n_r + 0.25 * n_h);
    assert!(
        (prop.robot_slot_share - expect).abs() < 0.04,
        "robot slots {} vs {expect}",
        prop.robot_slot_share
    );
    // Balanced: robot 0.5 against human 0.5 · 0.25 of the objective.
    let bal = run(Some(0.5));
    assert!(
        (bal.robot_slot_share - 0.8).abs() < 0.04,
        "robot slots {}",
        bal.robot_slot_share
    );
    // Same seed, same draws.
    assert_eq!(run(Some(0.5)).losses, bal.losses);
}

#[test]
fn obs_noise_is_seeded_changes_the_run_and_is_validated() {
    let (eps, norm) = data(2);
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).unwrap());
    let run = |obs_noise| {
        let mut t = Trainer::new(
            TrainConfig {
                obs_noise,
                ..cfg(small_mlp(), 4)
            },
            &set,
            norm.clone(),
        )
        .unwrap();
        t.train(None, false).unwrap();
        weights_bytes(&t)
    };
    let noisy = run(0.1);
    assert_eq!(run(0.1), noisy, "same seed and noise, same weights");
    assert_ne!(run(0.0), noisy, "the noise reaches the condition");
    for bad in [-0.1, f32::NAN] {
        let c = TrainConfig {
            obs_noise: bad,
            ..TrainConfig::quick()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("obs_noise"), "{e}");
    }
}
