//! Hand benches: physics steps/s of the hand alone (fingers moving), and one pick episode
//! (approach, pinch, lift and hold a 5 cm box: 3 s of sim, 720 steps).
//!
//! Run: `cargo bench --bench hand`. Prints divan's timing table; steps/s = 720 / episode time
//! for the pick, and 1 / step time for `hand_step`.

use nalgebra::{Isometry3, Translation3, Vector3};
use rapier3d::prelude::*;
use xdiffusion::embodiment::hand::*;
use xdiffusion::sim::{Sim, SimConfig, friction};

fn main() {
    divan::main();
}

fn top_down(p: Vector3<f32>) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::from(p), palm_rest_rotation())
}

/// One physics step of the hand in free air, fingers cycling through a pinch.
#[divan::bench]
fn hand_step(bencher: divan::Bencher) {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(
        &mut sim,
        &HandSpec::default(),
        &top_down(Vector3::new(0.4, 0.0, 0.3)),
        None,
    )
    .unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    let mut i = 0u64;
    bencher.bench_local(|| {
        if i.is_multiple_of(24) {
            let c = ((i / 24) % 10) as f32 / 10.0;
            ctl.command(sim.time(), WristCommand::Keep, Synergy::Pinch, c);
        }
        ctl.apply(&mut sim, &hand);
        sim.step();
        i += 1;
    });
}

/// A whole pick: build the scene, approach, pinch, lift 10 cm, hold (720 steps).
#[divan::bench(sample_count = 10)]
fn pick_episode() -> f32 {
    let mut sim = Sim::new(SimConfig::default());
    let (ob, _) = sim.world.insert(
        RigidBodyBuilder::dynamic()
            .translation(rapier3d::math::Vector::new(0.5, 0.0, 0.025))
            .can_sleep(false),
        ColliderBuilder::cuboid(0.025, 0.025, 0.025)
            .friction(friction::GRIP)
            .mass(0.1),
    );
    let spec = HandSpec::default();
    let centre = Vector3::new(0.5, 0.0, 0.025);
    let grasp = pinch_wrist(&spec, centre, 0.0, 0.0);
    let pre = pinch_wrist(&spec, centre, 0.0, 0.08);
    let lift = pinch_wrist(&spec, centre, 0.0, 0.10);
    let q0 = spec.synergy_targets("pinch", 0.0).unwrap();
    let hand = Hand::build(&mut sim, &spec, &pre, Some(&q0)).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    for i in 0..720u32 {
        if i.is_multiple_of(24) {
            let t = sim.time();
            let (cmd, c) = match i / 24 {
                0 => (
                    WristCommand::MoveTo {
                        pose: grasp,
                        peak_speed: 1.0,
                    },
                    0.0,
                ),
                1..=4 => (WristCommand::Keep, 0.0),
                5..=10 => (WristCommand::Keep, (i / 24 - 4) as f32 / 6.0),
                11 => (
                    WristCommand::MoveTo {
                        pose: lift,
                        peak_speed: 1.0,
                    },
                    1.0,
                ),
                _ => (WristCommand::Keep, 1.0),
            };
            ctl.command(t, cmd, Synergy::Pinch, c);
        }
        ctl.apply(&mut sim, &hand);
        sim.step();
    }
    sim.world.bodies[ob].translation().z
}
