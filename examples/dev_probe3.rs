//! Developer tool: closed-loop rollouts of a checkpoint beside the robot expert's demo on the
//! same seeds, with each failure classified. The rollouts draw their noise exactly as
//! `eval::evaluate` does, so a seed fails here iff it fails in `xdiff eval`.
//!
//! Usage: `dev_probe3 <task> <ckpt dir> [first seed = 100000] [count = 20]`; `XD_TRACE=1`
//! also prints every re-plan (policy TCP, demo TCP at the same step, first keypoint).
//! Prints one line per seed: `ok`/`FAIL <mode>`, the policy's and the demo's step of success,
//! how far the first keypoint moved, and its final distance to where the demo left it; then a
//! count per failure mode, and the mean TCP height while keypoint 0 moves.
//! Modes: `untouched` (keypoint 0 moved < 1 cm), `timeout-moving` (still moving > 2 mm/step at
//! the time limit), `stopped-short` (at rest, closer to the demo's end than to its start),
//! `off-course` (at rest, elsewhere), `nonfinite`.
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::BTreeMap;
use std::sync::Arc;
use xdiffusion::diffusion::Policy;
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::ChunkActor;
use xdiffusion::replay::action_target;
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).expect("task name");
    let policy = Policy::load(std::path::Path::new(&args[2])).expect("checkpoint");
    let first: u64 = args.get(3).map(|v| v.parse().unwrap()).unwrap_or(100_000);
    let count: u64 = args.get(4).map(|v| v.parse().unwrap()).unwrap_or(20);
    let trace = std::env::var("XD_TRACE").is_ok();
    let model = Arc::new(PandaModel::embedded());
    let h = policy.horizons();
    let shape = policy.shape();
    let max_steps = (task.scene().max_seconds * CONTROL_HZ) as usize;
    let mut modes: BTreeMap<&str, usize> = BTreeMap::new();
    for seed in first..first + count {
        // The expert on the same start, with its step of first success.
        let start = task.scene().draw_start(&mut episode_rng(seed, 0));
        let mut demo_scene = PandaScene::new(task.as_ref(), model.clone(), &start);
        let plan = task.robot_plan(&demo_scene.inst, &mut episode_rng(seed, 1));
        let mut demo_tcp = vec![demo_scene.observe(task.as_ref()).proprio.pos];
        let mut demo_kp = vec![demo_scene.observe(task.as_ref()).keypoints[0]];
        let mut demo_success: Option<usize> = None;
        let mut n = 0;
        demo_scene.run_script(&plan, max_steps, |s| {
            n += 1;
            let o = s.observe(task.as_ref());
            demo_tcp.push(o.proprio.pos);
            demo_kp.push(o.keypoints[0]);
            if demo_success.is_none() && task.success(&s.sim, &s.inst) {
                demo_success = Some(n);
            }
        });
        // The policy, re-planning as eval::evaluate does.
        let mut scene = PandaScene::new(task.as_ref(), model.clone(), &start);
        let o0 = scene.observe(task.as_ref());
        let kp_start = o0.keypoints[0];
        let mut hist = vec![o0.state()];
        let mut kps = vec![kp_start];
        let mut plan: Vec<Proprio> = Vec::new();
        // Mean TCP height while keypoint 0 moves (> 1 mm per step): on push-plate the demos
        // push at 1.2 cm, below the plate's rim (1.6 cm); a push at 3 cm rides over it.
        let (mut push_z, mut push_n) = (0.0f32, 0usize);
        let (mut replans, mut success, mut nonfinite) = (0u64, None, false);
        for step in 0..max_steps {
            if plan.is_empty() {
                let mut cond = Vec::new();
                for k in 0..h.t_o {
                    let idx = (hist.len() as isize - h.t_o as isize + k as isize).max(0) as usize;
                    cond.extend_from_slice(&hist[idx]);
                }
                let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (replans << 40) ^ 0x5eed);
                let x: Vec<f32> = (0..policy.noise_len())
                    .map(|_| StandardNormal.sample(&mut r))
                    .collect();
                let chunk = policy.chunks(&cond, x, 1).expect("chunk");
                let a = shape.action_dim;
                let exec = &chunk[(h.t_o - 1) * a..(h.t_o - 1 + h.t_a) * a];
                match exec
                    .chunks(a)
                    .rev()
                    .map(Proprio::from_slice)
                    .collect::<Option<Vec<_>>>()
                {
                    Some(p) => plan = p,
                    None => {
                        nonfinite = true;
                        break;
                    }
                }
                replans += 1;
                if trace {
                    let o = scene.observe(task.as_ref());
                    let d = demo_tcp[step.min(demo_tcp.len() - 1)];
                    println!(
                        "  t={step:3} tcp {:.3?} demo {:.3?} width {:.3} kp0 {:.3?} -> chunk end {:.3?}",
                        o.proprio.pos,
                        d,
                        o.proprio.width,
                        o.keypoints[0],
                        &chunk[(h.t_o - 2 + h.t_a) * a..(h.t_o - 2 + h.t_a) * a + 3],
                    );
                }
            }
            let a = plan.pop().expect("planned");
            scene.act(action_target(&a));
            let o = scene.observe(task.as_ref());
            if dist(o.keypoints[0], *kps.last().expect("one keypoint")) > 0.001 {
                push_z += o.proprio.pos[2];
                push_n += 1;
            }
            kps.push(o.keypoints[0]);
            hist.push(o.state());
            if task.success(&scene.sim, &scene.inst) {
                success = Some(step + 1);
                break;
            }
        }
        let kp_end = *kps.last().expect("one keypoint");
        let demo_end = *demo_kp.last().expect("one keypoint");
        let moved = dist(kp_start, kp_end);
        let to_goal = dist(kp_end, demo_end);
        let speed = if kps.len() > 5 {
            dist(kps[kps.len() - 6], kp_end) / 5.0
        } else {
            0.0
        };
        let mode = if success.is_some() {
            "ok"
        } else if nonfinite {
            "nonfinite"
        } else if moved < 0.01 {
            "untouched"
        } else if speed > 0.002 {
            "timeout-moving"
        } else if to_goal < dist(kp_start, demo_end) / 2.0 {
            "stopped-short"
        } else {
            "off-course"
        };
        *modes.entry(mode).or_default() += 1;
        println!(
            "seed {seed}: {} policy step {:?} demo step {:?} (demo len {}) | kp0 moved {:.3} m, final {:.3} m from demo end, last speed {:.4} m/step, TCP z while it moves {:.3?}",
            if mode == "ok" {
                "ok".to_string()
            } else {
                format!("FAIL {mode}")
            },
            success,
            demo_success,
            demo_tcp.len() - 1,
            moved,
            to_goal,
            speed,
            (push_n > 0).then(|| push_z / push_n as f32)
        );
    }
    println!("modes: {modes:?}");
}
