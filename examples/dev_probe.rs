use std::sync::Arc;
use xdiffusion::diffusion::Policy;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::policy_data::episode_data;
use xdiffusion::rollout::run_robot_expert;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).unwrap();
    let policy = Policy::load(std::path::Path::new(&args[2])).unwrap();
    let model = Arc::new(PandaModel::embedded());
    // Open loop on a training demo.
    let rec = run_robot_expert(task.as_ref(), model.clone(), 0);
    let ep = episode_data(&rec);
    for t in [0usize, 10, 20, 30, 40] {
        let prev = if t == 0 { 0 } else { t - 1 };
        let mut obs = ep.states[prev].clone();
        obs.extend(&ep.states[t]);
        let chunk = policy.predict(&obs, 1).unwrap();
        let exec = policy.executable(&chunk);
        println!(
            "t={t}: demo action {:.3?}\n      pred  action {:.3?}",
            &ep.actions[t][..3],
            &exec[..3]
        );
        println!(
            "      demo +7 {:.3?} pred +7 {:.3?}",
            &ep.actions[(t + 7).min(ep.actions.len() - 1)][..3],
            &exec[7 * 10..7 * 10 + 3]
        );
    }
    let r = xdiffusion::eval::evaluate(task.as_ref(), model, &policy, 4, 0, None).unwrap();
    println!(
        "closed loop on train seeds 0..4: {:?} steps {:?}",
        r.successes, r.steps
    );
}
