use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::diffusion::{
    ObsActNormalizer, TrainConfig, TrainSet, Trainer, window::make_windows,
};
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
    let windows = make_windows(&eps, cfg.horizons).unwrap();
    let norm = ObsActNormalizer::fit(&eps).unwrap();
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
    let r = evaluate(task.as_ref(), model, &policy, 100, FIRST_TEST_SEED, None).unwrap();
    println!(
        "eval {:.1}s: success {:.2} ci {:?} nonfinite {}",
        t2.elapsed().as_secs_f64(),
        r.success_rate,
        r.ci95,
        r.non_finite_actions
    );
}
