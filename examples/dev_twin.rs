//! Temporary: the g = 0 twin figures per task and seed (not committed).
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::twin::compare;
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tasks: Vec<String> = if args.len() > 1 && args[1] != "all" {
        vec![args[1].clone()]
    } else {
        xdiffusion::task::NAMES
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    let n: u64 = args.get(2).map(|v| v.parse().unwrap()).unwrap_or(3);
    let g: f32 = args.get(3).map(|v| v.parse().unwrap()).unwrap_or(0.0);
    use rayon::prelude::*;
    if let Ok(seed) = std::env::var("TRACEH") {
        let seed: u64 = seed.parse().unwrap();
        let task = xdiffusion::task::by_name(&tasks[0]).unwrap();
        let h = run_human_expert(task.as_ref(), &Gap::level(g).unwrap(), seed).unwrap();
        println!("success {}", h.success);
        for (t, o) in h.observations.iter().enumerate() {
            let p = o.proprio;
            let k = o
                .keypoints
                .iter()
                .map(|k| format!("[{:4.0} {:4.0} {:4.0}]", k[0] * 1e3, k[1] * 1e3, k[2] * 1e3))
                .collect::<Vec<_>>()
                .join(" ");
            println!(
                "{t:3} g [{:4.0} {:4.0} {:4.0}] w {:5.1} kp {k}",
                p.pos[0] * 1e3,
                p.pos[1] * 1e3,
                p.pos[2] * 1e3,
                p.width * 1e3
            );
        }
        return;
    }
    if let Ok(seed) = std::env::var("TRACE") {
        let seed: u64 = seed.parse().unwrap();
        let task = xdiffusion::task::by_name(&tasks[0]).unwrap();
        let r = run_robot_expert(task.as_ref(), Arc::new(PandaModel::embedded()), seed);
        let h = run_human_expert(task.as_ref(), &Gap::level(g).unwrap(), seed).unwrap();
        for t in 0..r.observations.len().max(h.observations.len()) {
            let o = |rec: &xdiffusion::rollout::Recording| {
                rec.observations[t.min(rec.observations.len() - 1)].clone()
            };
            let (a, b) = (o(&r), o(&h));
            let d = (a.proprio.position() - b.proprio.position()).norm() * 1e3;
            let kd = (nalgebra::Vector3::from(a.keypoints[0])
                - nalgebra::Vector3::from(b.keypoints[0]))
            .norm()
                * 1e3;
            println!(
                "{t:3} z {:6.3} w R {:5.1} H {:5.1} dpos {d:5.1} dkp0 {kd:5.1}",
                a.proprio.pos[2],
                a.proprio.width * 1e3,
                b.proprio.width * 1e3
            );
        }
        return;
    }
    for name in tasks {
        let task = xdiffusion::task::by_name(&name).unwrap();
        let rows: Vec<_> = (0..n)
            .into_par_iter()
            .map(|seed| {
                let r = run_robot_expert(task.as_ref(), Arc::new(PandaModel::embedded()), seed);
                let gap = match std::env::var("KNOB").ok().as_deref() {
                    Some("speed") => {
                        Gap::knob_level(xdiffusion::embodiment::gap::Knob::Speed, g).unwrap()
                    }
                    Some("grasp") => {
                        Gap::knob_level(xdiffusion::embodiment::gap::Knob::Grasp, g).unwrap()
                    }
                    Some("reach") => {
                        Gap::knob_level(xdiffusion::embodiment::gap::Knob::Reach, g).unwrap()
                    }
                    Some("style") => {
                        Gap::knob_level(xdiffusion::embodiment::gap::Knob::Style, g).unwrap()
                    }
                    Some("obs") => {
                        Gap::knob_level(xdiffusion::embodiment::gap::Knob::Observation, g).unwrap()
                    }
                    _ => Gap::level(g).unwrap(),
                };
                let mut gap = gap;
                if std::env::var("NOTREMOR").is_ok() {
                    gap.style.tremor_mm = 0.0;
                }
                if std::env::var("NOHES").is_ok() {
                    gap.style.hesitation_s = 0.0;
                }
                if std::env::var("NOOVER").is_ok() {
                    gap.style.overshoot_m = 0.0;
                }
                if std::env::var("NONARROW").is_ok() {
                    gap.style.narrow_release = 0.0;
                }
                let h = run_human_expert(task.as_ref(), &gap, seed).unwrap();
                (seed, compare(&r, &h), r.success, h.success)
            })
            .collect();
        for (seed, c, rs, hs) in rows {
            println!(
                "{name:15} seed {seed:2}: mean {:5.1} mm p95 {:5.1} mm width {:4.1} mm rot {:5.1} deg steps {:?} ok {rs}/{hs}",
                c.mean_mm, c.p95_mm, c.width_rms_mm, c.rot_rms_deg, c.steps
            );
        }
    }
}
#[allow(dead_code)]
fn unused() {}
