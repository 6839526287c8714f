//! Dev: a human demo's retargeted proprio beside the robot expert's, step by step.
//! `cargo run --release --example dev_compare serve-egg 0 0.0`
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let t = xdiffusion::task::by_name(&a[1]).unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let g: f32 = a[3].parse().unwrap();
    let model = Arc::new(PandaModel::embedded());
    let r = run_robot_expert(t.as_ref(), model.clone(), seed);
    let mut gap = Gap::level(g).unwrap();
    if let Ok(v) = std::env::var("TREMOR") {
        gap = Gap::NONE;
        gap.style.tremor_mm = v.parse().unwrap();
    }
    if std::env::var("SIDE").is_ok() {
        gap = Gap::NONE;
        gap.grasp.side_share = 1.0;
    }
    let h = run_human_expert(t.as_ref(), &gap, seed).unwrap();
    if std::env::var("SIDE").is_ok() {
        for (i, o) in h.observations.iter().enumerate() {
            let p = o.proprio.position();
            let k = nalgebra::Vector3::from(o.keypoints[0]);
            let d = o.proprio.rotation().inverse() * (k - p);
            println!(
                "{i} grasp {:.3} {:.3} {:.3} egg-in-grasp {:.3} {:.3} {:.3} w {:.3}",
                p.x, p.y, p.z, d.x, d.y, d.z, o.proprio.width
            );
        }
        return;
    }
    println!("robot success {} human success {}", r.success, h.success);
    let n = r.observations.len().max(h.observations.len());
    for i in 0..n {
        let f = |o: Option<&xdiffusion::rollout::Observation>| match o {
            Some(o) => {
                let p = o.proprio.position();
                let z = o.proprio.rotation() * nalgebra::Vector3::y();
                format!(
                    "{:6.3} {:6.3} {:6.3} w{:5.3} az({:5.2},{:5.2},{:5.2}) kp0 {:6.3} {:6.3} {:6.3}",
                    p.x,
                    p.y,
                    p.z,
                    o.proprio.width,
                    z.x,
                    z.y,
                    z.z,
                    o.keypoints[0][0],
                    o.keypoints[0][1],
                    o.keypoints[0][2]
                )
            }
            None => String::new(),
        };
        println!(
            "{i:3} R {} | H {}",
            f(r.observations.get(i)),
            f(h.observations.get(i))
        );
    }
    // Which robot body touches what, step by step.
    let mut scene = xdiffusion::rollout::PandaScene::new(t.as_ref(), model.clone(), &h.start);
    let names: Vec<(String, _)> = scene
        .inst
        .objects
        .iter()
        .map(|(k, v)| (k.clone(), *v))
        .collect();
    let which = if std::env::var("ROBOT").is_ok() {
        &r
    } else {
        &h
    };
    for (i, o) in which.observations.iter().skip(1).enumerate() {
        let target = xdiffusion::replay::action_target(&o.proprio);
        scene.act(target);
        let w = &scene.sim.world;
        let fingers = scene.panda.finger_bodies();
        let hand = scene.panda.hand_body();
        for p in w.narrow_phase.contact_pairs() {
            if !p.has_any_active_contact() {
                continue;
            }
            let (a, b) = (p.collider1, p.collider2);
            let (ra, rb) = (
                scene.panda.owns(&scene.sim, a),
                scene.panda.owns(&scene.sim, b),
            );
            if ra == rb {
                continue;
            }
            let (r, other) = if ra { (a, b) } else { (b, a) };
            let rbody = w.colliders[r].parent().unwrap();
            let kind = if fingers.contains(&rbody) {
                "finger"
            } else if rbody == hand {
                "hand"
            } else {
                "link"
            };
            let ob = w.colliders[other].parent();
            let oname = names
                .iter()
                .find(|(_, h)| Some(*h) == ob)
                .map(|(n, _)| n.as_str())
                .unwrap_or("table/other");
            let tcp = scene.panda.tcp_pose(&scene.sim).translation.vector;
            let d = p
                .manifolds()
                .iter()
                .flat_map(|m| m.points.iter().map(|q| q.dist))
                .fold(f32::INFINITY, f32::min);
            let imp: f32 = p
                .manifolds()
                .iter()
                .flat_map(|m| m.points.iter().map(|q| q.data.impulse))
                .sum();
            println!(
                "step {i}: {kind} touches {oname} dist {:.4} impulse {:.5}; tcp {:.3} {:.3} {:.3} width {:.3}",
                d,
                imp,
                tcp.x,
                tcp.y,
                tcp.z,
                scene.panda.width(&scene.sim)
            );
        }
    }
    let o = replay_on_panda(t.as_ref(), model, &h);
    println!("{o:?}");
}
