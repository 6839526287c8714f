//! Dev: the speed gap's numbers, per task.
//!
//! `cargo run --release --example dev_speed [seeds]` (default 100 seeds) prints, per task:
//! - the robot expert's plan: its fastest waypoint peak (m/s, against the controller's 0.27 m/s
//!   reference cap, 90 % of the 0.3 m/s operating limit) and its longest duration over the
//!   seeds (s, against the scene's `max_seconds`; a longer plan is cut off and fails);
//! - the human expert at speed ratio 1 and 3 on the first 3 seeds: the retargeted grasp
//!   point's peak speed and the Panda's when it replays the demo (both from 10 Hz samples, so
//!   lower than the physics-rate peaks of `tests/hand_speed_gap.rs`), and replay feasibility.
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::limits::OPERATING_TCP_SPEED;
use xdiffusion::embodiment::panda::{ControllerConfig, Panda, PandaModel};
use xdiffusion::expert::Script;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{episode_rng, run_human_expert};
use xdiffusion::sim::{Sim, SimConfig};

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let model = Arc::new(PandaModel::embedded());
    let cap = ControllerConfig::default().tcp_speed_margin * OPERATING_TCP_SPEED;
    println!("operating TCP limit {OPERATING_TCP_SPEED} m/s, reference cap {cap:.3} m/s");
    for t in xdiffusion::task::all() {
        let (mut peak, mut longest) = (0.0f64, 0.0f64);
        for seed in 0..seeds {
            let start = t.scene().draw_start(&mut episode_rng(seed, 0));
            let mut sim = Sim::new(SimConfig::default());
            let panda = Panda::insert(&mut sim, model.clone(), &PandaModel::home(), 0.08);
            let inst = xdiffusion::task::scene::build(t.scene(), &start, &mut sim);
            let plan = t.robot_plan(&inst, &mut episode_rng(seed, 1));
            peak = plan.iter().map(|w| w.peak_speed).fold(peak, f64::max);
            let script = Script::new(panda.tcp_pose(&sim), panda.width(&sim), &plan);
            longest = longest.max(script.duration());
        }
        println!(
            "{}: robot plan peak {peak:.3} m/s (cap {cap:.3}), longest plan {longest:.1} s \
             (max_seconds {})",
            t.name(),
            t.scene().max_seconds
        );
    }
    let t = xdiffusion::task::by_name("push-plate").expect("push-plate is a task");
    for ratio in [1.0f32, 3.0] {
        let mut gap = Gap::NONE;
        gap.speed.ratio = ratio;
        for s in 0..3 {
            let r = run_human_expert(t.as_ref(), &gap, s).expect("the default hand builds");
            let peak_h = r
                .observations
                .windows(2)
                .map(|w| (w[1].proprio.position() - w[0].proprio.position()).norm() * 10.0)
                .fold(0.0f32, f32::max);
            let o = replay_on_panda(t.as_ref(), model.clone(), &r);
            println!(
                "push-plate ratio {ratio} seed {s}: human peak {peak_h:.3} m/s, Panda peak {:.3} \
                 m/s (10 Hz samples), ratio {:.2}, feasible {}",
                o.peak_tcp_speed,
                peak_h as f64 / o.peak_tcp_speed,
                o.feasible
            );
        }
    }
}
