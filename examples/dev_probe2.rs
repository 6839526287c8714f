use std::sync::Arc;
use xdiffusion::diffusion::Policy;
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::action_target;
use xdiffusion::rollout::{PandaScene, episode_rng};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).unwrap();
    let policy = Policy::load(std::path::Path::new(&args[2])).unwrap();
    let model = Arc::new(PandaModel::embedded());
    let seed = 0;
    let start = task.scene().draw_start(&mut episode_rng(seed, 0));
    let mut scene = PandaScene::new(task.as_ref(), model, &start);
    let mut hist = vec![scene.observe(task.as_ref()).state()];
    for step in 0..120 {
        if step % 8 == 0 {
            let n = hist.len();
            let mut obs = hist[n.saturating_sub(2).min(n - 1)].clone();
            if n < 2 {
                obs = hist[0].clone();
            }
            obs.extend(&hist[n - 1]);
            let chunk = policy.predict(&obs, step as u64).unwrap();
            let exec = policy.executable(&chunk).to_vec();
            for k in 0..8 {
                let a = Proprio::from_slice(&exec[k * 10..k * 10 + 10]).unwrap();
                scene.act(action_target(&a));
                let o = scene.observe(task.as_ref());
                hist.push(o.state());
                if k == 0 || k == 7 {
                    println!(
                        "step {}: act {:.3?} w {:.3} -> tcp {:.3?} plate {:.3?}",
                        step + k,
                        a.pos,
                        a.width,
                        o.proprio.pos,
                        o.keypoints[0]
                    );
                }
            }
        }
    }
}
