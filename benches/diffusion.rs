//! Denoiser speed: one train step at batch 128 (U-Net default size and residual MLP), the
//! MLP's at batch 64 (the quick study's shape), and DDIM chunk inference (16 steps) at batch 1
//! and 50.
//!
//! Shapes: A = 10 (proprio action), T_p = 16, cond = T_o·S = 2·30 = 60, matching
//! docs/experiments/diffusion.md ("The ML crate") and `benches/reference/torch_ref.py`.
//!
//! ```text
//! cargo bench --bench diffusion                         # divan table
//! RAYON_NUM_THREADS=1 cargo bench --bench diffusion     # single thread
//! XDIFF_BENCH_JSON=benches/reference/rust.json cargo bench --bench diffusion
//!     # median-of-N figures as JSON for torch_ref.py (skips divan)
//! ```

use chacha20::ChaCha8Rng;
use divan::Bencher;
use rand::SeedableRng;
use xdiffusion::diffusion::denoiser::{Denoiser, EmaEps, StepHyper, TrainBatch};
use xdiffusion::diffusion::sampler::Sampler;
use xdiffusion::diffusion::{
    BetaSchedule, DenoiserConfig, K, MlpConfig, NetShape, NoiseSchedule, SamplerConfig, UnetConfig,
};

const SHAPE: NetShape = NetShape {
    horizon: 16,
    action_dim: 10,
    cond_dim: 60,
};

fn net(name: &str) -> DenoiserConfig {
    match name {
        "unet" => DenoiserConfig::Unet(UnetConfig::default()),
        _ => DenoiserConfig::Mlp(MlpConfig::default()),
    }
}

struct Batch {
    x: Vec<f32>,
    e: Vec<f32>,
    c: Vec<f32>,
    k: Vec<u16>,
    w: Vec<f32>,
}

fn batch(b: usize) -> Batch {
    let n = SHAPE.chunk_len();
    let f = |s: f32, m: usize| (0..b * m).map(|i| ((i as f32) * 0.37 + s).sin()).collect();
    Batch {
        x: f(0.0, n),
        e: f(1.0, n),
        c: f(2.0, SHAPE.cond_dim),
        k: (0..b).map(|i| (i % K) as u16).collect(),
        w: vec![1.0; b],
    }
}

const HP: StepHyper = StepHyper {
    lr: 1e-4,
    betas: (0.95, 0.999),
    eps: 1e-8,
    weight_decay: 1e-6,
    clip_norm: Some(5.0),
    ema_decay: 0.99,
};

fn step(d: &mut dyn Denoiser, bt: &Batch) {
    let tb = TrainBatch {
        b: bt.k.len(),
        x_noisy: &bt.x,
        eps: &bt.e,
        k: &bt.k,
        cond: &bt.c,
        weights: &bt.w,
    };
    d.train_step(&tb, &HP).expect("train step");
}

fn infer(d: &dyn Denoiser, sched: &NoiseSchedule, cond: &[f32], b: usize) -> Vec<f32> {
    let s = Sampler::new(sched, SamplerConfig::default()).expect("sampler");
    s.sample(
        &EmaEps(d),
        cond,
        b,
        SHAPE.chunk_len(),
        &mut ChaCha8Rng::seed_from_u64(0),
    )
    .expect("sample")
}

#[divan::bench(args = ["unet", "mlp"], sample_count = 10, sample_size = 1)]
fn train_step_b128(bencher: Bencher, name: &str) {
    let mut d = net(name).build(SHAPE, 0).expect("build");
    let bt = batch(128);
    step(d.as_mut(), &bt); // warm-up
    bencher.bench_local(|| step(d.as_mut(), &bt));
}

/// The quick study's shape: MLP (hidden 256), batch 64.
#[divan::bench(sample_count = 20, sample_size = 1)]
fn train_step_mlp_b64(bencher: Bencher) {
    let mut d = net("mlp").build(SHAPE, 0).expect("build");
    let bt = batch(64);
    step(d.as_mut(), &bt);
    bencher.bench_local(|| step(d.as_mut(), &bt));
}

#[divan::bench(args = ["unet/1", "unet/50", "mlp/1", "mlp/50"], sample_count = 10, sample_size = 1)]
fn ddim16_chunk(bencher: Bencher, arg: &str) {
    let (name, b) = arg.split_once('/').expect("name/batch");
    let b: usize = b.parse().expect("batch");
    let d = net(name).build(SHAPE, 0).expect("build");
    let sched = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).expect("schedule");
    let cond = batch(b).c;
    infer(d.as_ref(), &sched, &cond, b);
    bencher.bench_local(|| infer(d.as_ref(), &sched, &cond, b));
}

/// Process CPU time in ms ([`cpu::cpu_s`]).
fn cpu_ms() -> f64 {
    cpu::cpu_s() * 1e3
}

/// Medians of (wall, CPU) ms per call of `f` after `warm` untimed calls.
fn median_ms(mut f: impl FnMut(), warm: usize, iters: usize) -> (f64, f64) {
    for _ in 0..warm {
        f();
    }
    let (mut wall, mut cpu): (Vec<f64>, Vec<f64>) = (0..iters)
        .map(|_| {
            let (s, c) = (std::time::Instant::now(), cpu_ms());
            f();
            (s.elapsed().as_secs_f64() * 1e3, cpu_ms() - c)
        })
        .unzip();
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (wall[wall.len() / 2], cpu[cpu.len() / 2])
}

/// Inserts `{key}_ms` (wall) and `{key}_cpu_ms` (CPU) medians.
fn put(out: &mut serde_json::Map<String, serde_json::Value>, key: &str, (wall, cpu): (f64, f64)) {
    out.insert(format!("{key}_ms"), wall.into());
    out.insert(format!("{key}_cpu_ms"), cpu.into());
}

/// Median-of-N figures in the format `torch_ref.py --rust-json` reads.
fn write_json(path: &str) {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into());
    let mut out = serde_json::Map::new();
    out.insert("threads".into(), threads.into());
    for name in ["unet", "mlp"] {
        let mut d = net(name).build(SHAPE, 0).expect("build");
        out.insert(format!("{name}_params"), d.num_params().into());
        let bt = batch(128);
        let iters = if name == "unet" { 10 } else { 50 };
        put(
            &mut out,
            &format!("{name}_train_b128"),
            median_ms(|| step(d.as_mut(), &bt), 2, iters),
        );
        if name == "mlp" {
            // The quick study's training shape (batch 64); torch_ref.py ignores this key.
            let bt = batch(64);
            let ms = median_ms(|| step(d.as_mut(), &bt), 2, 100);
            put(&mut out, "mlp_train_b64", ms);
            out.insert("mlp_train_b64_steps_per_s".into(), (1e3 / ms.0).into());
        }
        let sched = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).expect("schedule");
        for b in [1usize, 50] {
            let cond = batch(b).c;
            let ms = median_ms(|| drop(infer(d.as_ref(), &sched, &cond, b)), 2, 10);
            put(&mut out, &format!("{name}_ddim16_b{b}"), ms);
        }
    }
    let json = serde_json::to_string_pretty(&out).expect("json");
    std::fs::write(path, &json).expect("write json");
    println!("{json}");
}

#[path = "common/cpu.rs"]
mod cpu;

fn main() {
    if let Ok(path) = std::env::var("XDIFF_BENCH_JSON") {
        write_json(&path);
        return;
    }
    divan::main();
}
