//! Developer tool: robot-only training on `n` expert demos of one task, then `XD_ROLLOUTS` test
//! rollouts. Usage: `dev_train <task> <demos> <steps>`; every other knob is an env override of
//! `TrainConfig::quick()`, so a measurement names exactly what it changed:
//! XD_SCHEDULE (linear|cos), XD_SAMPLE / XD_EPS (prediction), XD_LR, XD_BATCH, XD_HIDDEN,
//! XD_BLOCKS, XD_UNET (down dims, e.g. `64,128,256`), XD_ABS, XD_TA, XD_DDIM (sampler steps),
//! XD_EMA_POWER, XD_EMA_MAX, XD_WARMUP, XD_SEED (training seed; demos stay seeds 0..n),
//! XD_OUT (checkpoint dir), XD_SAVE_AT (comma-separated steps: also save `<XD_OUT>_<step>` and
//! print the training seconds at each), XD_NO_EVAL, XD_EVAL_SEED, XD_ROLLOUTS,
//! XD_TP (prediction horizon), XD_REL_DIMS (relative action dims), XD_OBS_NOISE (std on the normalized condition), XD_WD (weight
//! decay), XD_DEMO_SEED (demos seeds `1000·s..` and training seed s, as `xdiff --seed s train`).
//! Demos are cached in `/tmp/pol_demos/` per (task, n, first seed); delete it after changing
//! the experts or the sim.
use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::diffusion::{
    BetaSchedule, DenoiserConfig, EpisodeData, MlpConfig, Prediction, SamplerConfig, SamplerKind,
    TrainConfig, TrainSet, Trainer, UnetConfig,
};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::{FIRST_TEST_SEED, evaluate};
use xdiffusion::policy_data::episode_data;
use xdiffusion::rollout::run_robot_expert;

fn env<T: std::str::FromStr>(k: &str) -> Option<T>
where
    T::Err: std::fmt::Debug,
{
    std::env::var(k)
        .ok()
        .map(|v| v.parse().unwrap_or_else(|e| panic!("{k}={v}: {e:?}")))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task =
        xdiffusion::task::by_name(args.get(1).map(|s| s.as_str()).unwrap_or("push-plate")).unwrap();
    let n: u64 = args.get(2).map(|v| v.parse().unwrap()).unwrap_or(50);
    let model = Arc::new(PandaModel::embedded());
    let t0 = std::time::Instant::now();
    // Demos are a pure function of (task, seed); cache them so a sweep does not regenerate.
    let demo_seed: Option<u64> = env("XD_DEMO_SEED");
    let d0 = 1000 * demo_seed.unwrap_or(0);
    std::fs::create_dir_all("/tmp/pol_demos").unwrap();
    let cache = format!("/tmp/pol_demos/{}_{n}_{d0}.json", task.name());
    let eps: Vec<EpisodeData> = match std::fs::read(&cache) {
        Ok(b) => serde_json::from_slice(&b).unwrap(),
        Err(_) => {
            let recs: Vec<_> = (d0..d0 + n)
                .into_par_iter()
                .map(|s| run_robot_expert(task.as_ref(), model.clone(), s))
                .collect();
            println!(
                "demos: {} ok {}",
                recs.len(),
                recs.iter().filter(|r| r.success).count()
            );
            let eps: Vec<_> = recs.iter().map(episode_data).collect();
            let tmp = format!("{cache}.{}.tmp", std::process::id());
            std::fs::write(&tmp, serde_json::to_vec(&eps).unwrap()).unwrap();
            std::fs::rename(&tmp, &cache).unwrap();
            eps
        }
    };
    println!(
        "demos: {} in {:.1}s (cache {cache})",
        eps.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut cfg = TrainConfig::quick();
    if let Some(s) = args.get(3) {
        cfg.steps = s.parse().unwrap();
    }
    match std::env::var("XD_SCHEDULE").as_deref() {
        Ok("linear") => cfg.schedule = BetaSchedule::linear_default(),
        Ok("cos") => cfg.schedule = BetaSchedule::SquaredcosCapV2,
        Ok(o) => panic!("XD_SCHEDULE={o}: linear|cos"),
        Err(_) => {}
    }
    if let Some(lr) = env("XD_LR") {
        cfg.lr = lr;
    }
    if let Some(h) = env::<usize>("XD_HIDDEN")
        && let DenoiserConfig::Mlp(m) = &mut cfg.net
    {
        m.hidden = h;
    }
    if let Some(b) = env::<usize>("XD_BLOCKS")
        && let DenoiserConfig::Mlp(m) = &mut cfg.net
    {
        m.blocks = b;
    }
    if let Ok(d) = std::env::var("XD_UNET") {
        cfg.net = DenoiserConfig::Unet(UnetConfig {
            down_dims: d.split(',').map(|v| v.parse().unwrap()).collect(),
            ..Default::default()
        });
    }
    if std::env::var("XD_MLP").is_ok() {
        cfg.net = DenoiserConfig::Mlp(MlpConfig::default());
    }
    if std::env::var("XD_SAMPLE").is_ok() {
        cfg.prediction = Prediction::Sample;
    }
    if std::env::var("XD_EPS").is_ok() {
        cfg.prediction = Prediction::Epsilon;
    }
    if let Some(v) = env("XD_BATCH") {
        cfg.batch_size = v;
    }
    if std::env::var("XD_ABS").is_ok() {
        cfg.action_frame = xdiffusion::diffusion::ActionFrame::Absolute;
    }
    if let Some(v) = env("XD_REL_DIMS") {
        cfg.action_frame = xdiffusion::diffusion::ActionFrame::Relative { dims: v };
    }
    if let Some(v) = env("XD_TA") {
        cfg.horizons.t_a = v;
    }
    if let Some(v) = env("XD_DDIM") {
        cfg.sampler = SamplerConfig {
            kind: SamplerKind::Ddim { steps: v, eta: 0.0 },
            clip_sample: true,
        };
    }
    if let Some(v) = env("XD_EMA_POWER") {
        cfg.ema_power = v;
    }
    if let Some(v) = env("XD_EMA_MAX") {
        cfg.ema_max = v;
    }
    if let Some(v) = env("XD_WARMUP") {
        cfg.warmup_steps = v;
    }
    if let Some(v) = demo_seed {
        cfg.seed = v;
    }
    if let Some(v) = env("XD_SEED") {
        cfg.seed = v;
    }
    if let Some(v) = env("XD_TP") {
        cfg.horizons.t_p = v;
    }
    if let Some(v) = env("XD_OBS_NOISE") {
        cfg.obs_noise = v;
    }
    if let Some(v) = env("XD_WD") {
        cfg.weight_decay = v;
    }
    println!("config: {}", serde_json::to_string(&cfg).unwrap());
    let out = std::env::var("XD_OUT")
        .unwrap_or_else(|_| format!("/tmp/ckpt_{}_{n}_{}", task.name(), cfg.steps));
    let save_at: Vec<u64> = std::env::var("XD_SAVE_AT")
        .map(|v| v.split(',').map(|s| s.parse().unwrap()).collect())
        .unwrap_or_default();
    let windows = cfg.windows(&eps).unwrap();
    let norm = cfg.fit_normalizer(&windows).unwrap();
    let set = TrainSet::ungated(windows);
    let mut tr = Trainer::new(cfg.clone(), &set, norm).unwrap();
    println!("params {}", tr.denoiser().num_params());
    let t1 = std::time::Instant::now();
    let mut losses = Vec::new();
    for &s in save_at.iter().filter(|&&s| s < cfg.steps) {
        let rep = tr.train_until(s, None, false).unwrap();
        losses.extend(rep.losses);
        let dir = format!("{out}_{s}");
        tr.save_checkpoint(std::path::Path::new(&dir)).unwrap();
        println!(
            "saved step {s} at train {:.1}s -> {dir}",
            t1.elapsed().as_secs_f64()
        );
    }
    let rep = tr.train(None, false).unwrap();
    losses.extend(rep.losses);
    let tail = &losses[losses.len() - (losses.len() / 10).max(1)..];
    let train_s = t1.elapsed().as_secs_f64();
    println!(
        "train {train_s:.1}s: final loss {} steps/s {:.2}",
        tail.iter().sum::<f32>() / tail.len() as f32,
        cfg.steps as f64 / train_s
    );
    tr.save_checkpoint(std::path::Path::new(&out)).unwrap();
    println!("saved step {} at train {train_s:.1}s -> {out}", cfg.steps);
    if std::env::var("XD_NO_EVAL").is_ok() {
        return;
    }
    let policy = tr.into_policy();
    let t2 = std::time::Instant::now();
    let first: u64 = env("XD_EVAL_SEED").unwrap_or(FIRST_TEST_SEED);
    let nr: usize = env("XD_ROLLOUTS").unwrap_or(100);
    let r = evaluate(task.as_ref(), model, &policy, nr, first, None).unwrap();
    println!("steps {:?}", r.steps);
    let failed: Vec<u64> = (0..nr as u64)
        .filter(|&i| !r.successes[i as usize])
        .map(|i| first + i)
        .collect();
    println!("failed seeds {failed:?}");
    println!(
        "eval {:.1}s: success {:.2} ci {:?} over {nr} from seed {first}, nonfinite {}",
        t2.elapsed().as_secs_f64(),
        r.success_rate,
        r.ci95,
        r.non_finite_actions
    );
}
