//! Physics speed, single thread: steps/s of (a) the Panda alone, (b) the Panda with a table and
//! three objects, and (c) whole scripted pick episodes.
//!
//! Run: `cargo bench --bench physics`. divan reports time per iteration; steps/s = 240 / time of
//! `panda_*_240_steps` (one simulated second).

use rapier3d::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{CartesianController, ControllerConfig, Panda, PandaModel};
use xdiffusion::expert::pick::{PickConfig, run_pick};
use xdiffusion::sim::{Sim, SimConfig, friction, groups};

fn main() {
    divan::main();
}

fn scene(table_and_objects: bool) -> (Sim, Panda, CartesianController) {
    let mut sim = Sim::new(SimConfig {
        table: table_and_objects,
        ..Default::default()
    });
    let panda = Panda::insert(
        &mut sim,
        Arc::new(PandaModel::embedded()),
        &PandaModel::home(),
        0.08,
    );
    if table_and_objects {
        for k in 0..3 {
            sim.world.insert(
                RigidBodyBuilder::dynamic().translation(Vector::new(
                    0.45 + 0.1 * k as f32,
                    0.2,
                    0.025,
                )),
                ColliderBuilder::cuboid(0.025, 0.025, 0.025)
                    .mass(0.1)
                    .friction(friction::GRIP)
                    .collision_groups(groups::object()),
            );
        }
    }
    let ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
    (sim, panda, ctrl)
}

/// One simulated second (240 steps) with the Cartesian controller running every step.
fn second(bencher: divan::Bencher, table_and_objects: bool) {
    bencher
        .with_inputs(|| scene(table_and_objects))
        .bench_local_values(|(mut sim, panda, mut ctrl)| {
            for _ in 0..240 {
                ctrl.update(&panda, &mut sim);
                sim.step();
            }
            sim.steps()
        });
}

#[divan::bench(sample_count = 30)]
fn panda_alone_240_steps(bencher: divan::Bencher) {
    second(bencher, false);
}

#[divan::bench(sample_count = 30)]
fn panda_table_3_objects_240_steps(bencher: divan::Bencher) {
    second(bencher, true);
}

/// A whole scripted pick-and-place episode (9.6 s of sim time, 2304 steps).
#[divan::bench(sample_count = 10)]
fn scripted_pick_episode() -> bool {
    run_pick(&PickConfig::default()).success
}
