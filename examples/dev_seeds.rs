//! Dev: human success and replay feasibility per seed at one gap level.
//! `cargo run --release --example dev_seeds serve-egg 0.0 20 [replay]`
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let t = xdiffusion::task::by_name(&a[1]).unwrap();
    // "side" = only the task variant (side_share = 1), "knob:<name>" = one knob at g = 1.
    let (g, gap) = match a[2].as_str() {
        "turn" => (1.0, {
            let mut g = Gap::NONE;
            g.grasp.wrist_offset_deg = 180.0;
            g
        }),
        "side" => (1.0, {
            let mut g = Gap::NONE;
            g.grasp.side_share = 1.0;
            g
        }),
        k if k.starts_with("style:") => (1.0, {
            let mut g = Gap::NONE;
            match &k[6..] {
                "h" => g.style.hesitation_s = Gap::FULL.style.hesitation_s,
                "o" => g.style.overshoot_m = Gap::FULL.style.overshoot_m,
                _ => g.style.tremor_mm = Gap::FULL.style.tremor_mm,
            }
            g
        }),
        k if k.starts_with("knob:") => {
            let knob = match &k[5..] {
                "speed" => xdiffusion::embodiment::gap::Knob::Speed,
                "grasp" => xdiffusion::embodiment::gap::Knob::Grasp,
                "reach" => xdiffusion::embodiment::gap::Knob::Reach,
                "style" => xdiffusion::embodiment::gap::Knob::Style,
                _ => xdiffusion::embodiment::gap::Knob::Observation,
            };
            (1.0, Gap::knob_level(knob, 1.0).unwrap())
        }
        v => {
            let g: f32 = v.parse().unwrap();
            (g, Gap::level(g).unwrap())
        }
    };
    let n: u64 = a[3].parse().unwrap();
    let replay = a.get(4).is_some();
    let mut gap = gap;
    if std::env::var("SIDE").is_ok() {
        gap.grasp.side_share = 1.0;
    }
    let model = Arc::new(PandaModel::embedded());
    // TRACE=<seed>: print, per 10 Hz replay step, the action's width, the gripper command, the
    // Panda's width, the TCP height and the first object's position.
    if let Ok(seed) = std::env::var("TRACE") {
        let seed: u64 = seed.parse().unwrap();
        let r = if std::env::var("ROBOT").is_ok() {
            xdiffusion::rollout::run_robot_expert(t.as_ref(), model.clone(), seed)
        } else {
            run_human_expert(t.as_ref(), &gap, seed).unwrap()
        };
        let obj = t.scene().objects[0].name.clone();
        let mut scene = xdiffusion::rollout::PandaScene::new(t.as_ref(), model.clone(), &r.start);
        let actions = xdiffusion::replay::recorded_actions(&r);
        for (i, (action, target)) in actions
            .iter()
            .zip(xdiffusion::replay::replay_targets(&actions, 0))
            .enumerate()
        {
            let f = scene.act(target);
            let tcp = scene.panda.tcp_pose(&scene.sim).translation.vector;
            let e = xdiffusion::task::object_pose(&scene.sim, &scene.inst, &obj)
                .translation
                .vector;
            let a = action.position();
            println!(
                "{i:3} a.w {:.4} cmd {:.4} panda.w {:.4} a.z {:.3} tcp {:.3} {:.3} {:.3} {obj} {:.3} {:.3} {:.3} unr {} lim {}",
                action.width,
                target.width,
                scene.panda.width(&scene.sim),
                a.z,
                tcp.x,
                tcp.y,
                tcp.z,
                e.x,
                e.y,
                e.z,
                f.unreachable as u8,
                f.velocity_limited as u8
            );
        }
        println!("success {}", t.success(&scene.sim, &scene.inst));
        return;
    }
    let (mut ok, mut feas) = (0, 0);
    let mut fails = vec![];
    let mut reasons = std::collections::BTreeMap::new();
    for s in 0..n {
        let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
        ok += r.success as usize;
        if !r.success {
            fails.push(s);
            if std::env::var("WHY").is_ok() {
                let o = r.observations.last().unwrap();
                let p = &r.observations[r.observations.len() - 2];
                let k = &o.keypoints;
                println!(
                    "seed {s}: kp0 {:?} kp2 {:?} d {:.3} moved-last-step {:.4}",
                    k[0],
                    k[2],
                    ((k[0][0] - k[2][0]).powi(2) + (k[0][1] - k[2][1]).powi(2)).sqrt(),
                    ((k[0][0] - p.keypoints[0][0]).powi(2) + (k[0][2] - p.keypoints[0][2]).powi(2))
                        .sqrt()
                );
            }
        }
        if replay {
            let o = replay_on_panda(t.as_ref(), model.clone(), &r);
            feas += o.feasible as usize;
            if let Some(f) = o.failure {
                *reasons.entry(f.to_string()).or_insert(0) += 1;
                println!("seed {s}: {f} {o:?}");
            }
        }
    }
    println!("g={g}: human {ok}/{n} (failed seeds {fails:?}), feasible {feas}/{n} {reasons:?}");
}
