//! Closed-loop rollout of a checkpoint on one seed, side by side with the robot expert's demo.
use std::sync::Arc;
use xdiffusion::diffusion::Policy;
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::ChunkActor;
use xdiffusion::replay::action_target;
use xdiffusion::rollout::{PandaScene, episode_rng, run_robot_expert};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).unwrap();
    let mut policy = Policy::load(std::path::Path::new(&args[2])).unwrap();
    if std::env::var("XD_DDPM").is_ok() {
        policy.set_sampler(xdiffusion::diffusion::SamplerConfig {
            kind: xdiffusion::diffusion::SamplerKind::Ddpm,
            clip_sample: true,
        });
    }
    let seed: u64 = args.get(3).map(|v| v.parse().unwrap()).unwrap_or(0);
    let model = Arc::new(PandaModel::embedded());
    let demo = run_robot_expert(task.as_ref(), model.clone(), seed);
    let start = task.scene().draw_start(&mut episode_rng(seed, 0));
    let mut scene = PandaScene::new(task.as_ref(), model, &start);
    let mut hist = vec![scene.observe(task.as_ref()).state()];
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    use rand::Rng;
    for step in (0..120).step_by(8) {
        let n = hist.len();
        let mut obs = hist[n.saturating_sub(2)].clone();
        obs.extend(&hist[n - 1]);
        // open-loop on the demo's own obs at this step
        let d = &demo.observations;
        let di = step.min(d.len() - 1);
        let mut dobs = d[di.saturating_sub(1)].state();
        dobs.extend(d[di].state());
        let noise: Vec<f32> = (0..160)
            .map(|_| rng.sample(rand_distr::StandardNormal))
            .collect();
        let both = [obs.clone(), dobs].concat();
        let chunk = policy
            .chunks(&both, [noise.clone(), noise].concat(), 2)
            .unwrap();
        let dpred = &chunk[160..];
        let chunk = &chunk[..160];
        let exec = &chunk[10..90];
        println!(
            "t={step:3} tcp {:.3?} demo {:.3?} | openloop a[t] {:.3?} true {:.3?} a[t+7] {:.3?} true {:.3?}",
            &obs[obs.len() / 2..obs.len() / 2 + 3],
            d[di].proprio.pos,
            &dpred[10..13],
            d[(di + 1).min(d.len() - 1)].proprio.pos,
            &dpred[80..83],
            d[(di + 8).min(d.len() - 1)].proprio.pos,
        );
        for k in 0..8 {
            let a = Proprio::from_slice(&exec[k * 10..k * 10 + 10]).unwrap();
            scene.act(action_target(&a));
            let o = scene.observe(task.as_ref());
            hist.push(o.state());
        }
        if task.success(&scene.sim, &scene.inst) {
            println!("success at {step}");
            break;
        }
    }
    let o = scene.observe(task.as_ref());
    println!(
        "final plate {:.3?} demo final {:.3?}",
        o.keypoints[0],
        demo.observations.last().unwrap().keypoints[0]
    );
}
