//! The speed gap's numbers, per task:
//! - the robot expert's plan: its fastest waypoint peak (m/s, against the controller's
//!   reference cap, 90 % of the 0.3 m/s operating limit) and its longest duration over the
//!   seeds (s, against the scene's `max_seconds`; a longer plan is cut off and fails);
//! - the human expert at speed ratio 1 and 3 on the first 3 seeds of push-plate: the
//!   retargeted grasp point's peak speed and the Panda's when it replays the demo (both from
//!   10 Hz samples, so lower than the physics-rate peaks of `tests/physics/hand_speed_gap.rs`),
//!   and replay feasibility.
//!
//! `cargo run --release -p xdiffusion-tools -- speed --seeds 100`

use anyhow::Result;
use std::ops::Range;
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::limits::OPERATING_TCP_SPEED;
use xdiffusion::embodiment::panda::{ControllerConfig, Panda, PandaModel};
use xdiffusion::expert::Script;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{episode_rng, run_human_expert};
use xdiffusion::sim::{Sim, SimConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Seeds of the robot plans: `A..B`, or `N` for `0..N`.
    #[arg(long, default_value = "100", value_parser = crate::seed_range)]
    seeds: Range<u64>,
}

pub fn run(a: Args) -> Result<()> {
    let model = Arc::new(PandaModel::embedded());
    let cap = ControllerConfig::default().tcp_speed_margin * OPERATING_TCP_SPEED;
    println!("operating TCP limit {OPERATING_TCP_SPEED} m/s, reference cap {cap:.3} m/s");
    for t in xdiffusion::task::all() {
        let (mut peak, mut longest) = (0.0f64, 0.0f64);
        for seed in a.seeds.clone() {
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
    let t = xdiffusion::task::by_name("push-plate")?;
    for ratio in [1.0f32, 3.0] {
        let mut gap = Gap::NONE;
        gap.speed.ratio = ratio;
        for s in 0..3 {
            let r = run_human_expert(t.as_ref(), &gap, s)?;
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
    Ok(())
}
