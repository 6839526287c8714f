//! Developer tool: `dev_eval <task> <ckpt dir> <ddim steps> [rollouts]` (env XD_TA, XD_EVAL_SEED).
use std::sync::Arc;
use xdiffusion::diffusion::{Policy, SamplerConfig, SamplerKind};
use xdiffusion::embodiment::panda::PandaModel;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).unwrap();
    let mut policy = Policy::load(std::path::Path::new(&args[2])).unwrap();
    let steps: usize = args[3].parse().unwrap();
    let n: usize = args.get(4).map(|v| v.parse().unwrap()).unwrap_or(30);
    policy.set_sampler(SamplerConfig {
        kind: SamplerKind::Ddim { steps, eta: 0.0 },
        clip_sample: true,
    });
    if let Ok(v) = std::env::var("XD_TA") {
        policy.set_action_steps(v.parse().unwrap()).unwrap();
    }
    let t = std::time::Instant::now();
    let r = xdiffusion::eval::evaluate(
        task.as_ref(),
        Arc::new(PandaModel::embedded()),
        &policy,
        n,
        std::env::var("XD_EVAL_SEED")
            .map(|v| v.parse().unwrap())
            .unwrap_or(xdiffusion::eval::FIRST_TEST_SEED),
        None,
    )
    .unwrap();
    println!(
        "{}: DDIM-{steps}: success {:.2} ci {:?} over {n} ({:.1}s)",
        args[2],
        r.success_rate,
        r.ci95,
        t.elapsed().as_secs_f64()
    );
}
