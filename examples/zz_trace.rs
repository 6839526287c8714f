use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;
use xdiffusion::diffusion::GripAction;
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::ChunkActor;
use xdiffusion::method::TrainedActor;
use xdiffusion::replay::{GripLatch, action_target_commanded, action_target_latched};
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (actor, meta) = TrainedActor::load(std::path::Path::new(&a[1])).unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let obj = &a[3];
    let t = xdiffusion::task::by_name(&meta.task).unwrap();
    let model = Arc::new(PandaModel::embedded());
    let h = actor.horizons();
    let shape = actor.shape();
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    let mut scene = PandaScene::new(t.as_ref(), model.clone(), &start);
    // the expert demo on the same start
    let demo = xdiffusion::rollout::run_robot_expert(t.as_ref(), model.clone(), seed);
    let mut hist = vec![scene.observe(t.as_ref()).state()];
    let mut plan: Vec<Proprio> = vec![];
    let mut latch = GripLatch::new();
    let max = (t.scene().max_seconds * CONTROL_HZ) as usize;
    let mut replans = 0u64;
    for step in 0..max {
        if plan.is_empty() {
            let mut cond = vec![];
            for k in 0..h.t_o {
                let idx = (hist.len() as isize - h.t_o as isize + k as isize).max(0) as usize;
                cond.extend_from_slice(&hist[idx]);
            }
            let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (replans << 40) ^ 0x5eed);
            let x: Vec<f32> = (0..actor.noise_len())
                .map(|_| StandardNormal.sample(&mut r))
                .collect();
            let out = actor.chunks(&cond, x, 1).unwrap();
            let ad = shape.action_dim;
            let exec = &out[(h.t_o - 1) * ad..(h.t_o - 1 + h.t_a) * ad];
            plan = exec
                .chunks(ad)
                .rev()
                .map(|c| Proprio::from_slice(c).unwrap())
                .collect();
            replans += 1;
        }
        let act = plan.pop().unwrap();
        let tgt = match actor.grip() {
            GripAction::Measured => action_target_latched(&act, &mut latch),
            GripAction::Command => action_target_commanded(&act),
        };
        scene.act(tgt);
        let o = scene.observe(t.as_ref());
        hist.push(o.state());
        let p = t.progress(&scene.sim, &scene.inst);
        let op = xdiffusion::task::object_pose(&scene.sim, &scene.inst, obj)
            .translation
            .vector;
        let d = demo
            .observations
            .get(step + 1)
            .map(|o| o.proprio.pos)
            .unwrap_or([f32::NAN; 3]);
        let dw = demo
            .observations
            .get(step + 1)
            .map(|o| o.proprio.width)
            .unwrap_or(f32::NAN);
        println!(
            "{step:3} ph {} held {} tcp {:6.3} {:6.3} {:6.3} w {:.3} cmd {:.3} | obj {:6.3} {:6.3} {:6.3} | demo {:6.3} {:6.3} {:6.3} w {:.3}",
            p.phase,
            p.held as u8,
            o.proprio.pos[0],
            o.proprio.pos[1],
            o.proprio.pos[2],
            o.proprio.width,
            tgt.width,
            op.x,
            op.y,
            op.z,
            d[0],
            d[1],
            d[2],
            dw
        );
        if t.success(&scene.sim, &scene.inst) {
            println!("SUCCESS at {step}");
            break;
        }
    }
}
