use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::diffusion::{TrainConfig, TrainSet, Trainer};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::{FIRST_TEST_SEED, evaluate};
use xdiffusion::policy_data::episode_data;
use xdiffusion::rollout::run_robot_expert;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task =
        xdiffusion::task::by_name(args.get(1).map(|s| s.as_str()).unwrap_or("push-plate")).unwrap();
    let n: u64 = args.get(2).map(|v| v.parse().unwrap()).unwrap_or(50);
    let steps: u64 = args.get(3).map(|v| v.parse().unwrap()).unwrap_or(3000);
    let model = Arc::new(PandaModel::embedded());
    let t0 = std::time::Instant::now();
    let recs: Vec<_> = (0..n)
        .into_par_iter()
        .map(|s| run_robot_expert(task.as_ref(), model.clone(), s))
        .collect();
    let eps: Vec<_> = recs.iter().map(episode_data).collect();
    println!(
        "demos: {} ok {} in {:.1}s",
        recs.len(),
        recs.iter().filter(|r| r.success).count(),
        t0.elapsed().as_secs_f64()
    );
    let mut cfg = TrainConfig::quick();
    cfg.steps = steps;
    if let Ok(lr) = std::env::var("XD_LR") {
        cfg.lr = lr.parse().unwrap();
    }
    if let Ok(h) = std::env::var("XD_HIDDEN") {
        cfg.net = xdiffusion::diffusion::DenoiserConfig::Mlp(xdiffusion::diffusion::MlpConfig {
            hidden: h.parse().unwrap(),
            ..Default::default()
        });
    }
    if std::env::var("XD_SAMPLE").is_ok() {
        cfg.prediction = xdiffusion::diffusion::Prediction::Sample;
    }
    if let Ok(v) = std::env::var("XD_BATCH") {
        cfg.batch_size = v.parse().unwrap();
    }
    if std::env::var("XD_ABS").is_ok() {
        cfg.action_frame = xdiffusion::diffusion::ActionFrame::Absolute;
    }
    let windows = cfg.windows(&eps).unwrap();
    let norm = cfg.fit_normalizer(&windows).unwrap();
    let set = TrainSet::ungated(windows);
    let mut tr = Trainer::new(cfg, &set, norm).unwrap();
    let t1 = std::time::Instant::now();
    let rep = tr.train(None, false).unwrap();
    println!(
        "train {:.1}s: final loss {} steps/s {:.1}",
        t1.elapsed().as_secs_f64(),
        rep.final_loss,
        rep.steps_per_s
    );
    tr.save_checkpoint(std::path::Path::new(&format!(
        "/tmp/ckpt_{}_{n}_{steps}",
        task.name()
    )))
    .unwrap();
    let policy = tr.into_policy();
    let t2 = std::time::Instant::now();
    let first: u64 = std::env::var("XD_EVAL_SEED")
        .map(|v| v.parse().unwrap())
        .unwrap_or(FIRST_TEST_SEED);
    let nr: usize = std::env::var("XD_ROLLOUTS")
        .map(|v| v.parse().unwrap())
        .unwrap_or(100);
    let r = evaluate(task.as_ref(), model, &policy, nr, first, None).unwrap();
    println!("steps {:?}", r.steps);
    println!(
        "eval {:.1}s: success {:.2} ci {:?} nonfinite {}",
        t2.elapsed().as_secs_f64(),
        r.success_rate,
        r.ci95,
        r.non_finite_actions
    );
}
