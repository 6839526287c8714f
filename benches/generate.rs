//! Episodes per second of `xdiff generate` (single thread unless RAYON_NUM_THREADS says more).
//!
//! Run: `RAYON_NUM_THREADS=1 cargo bench --bench generate`; episodes/s = 4 / time per iteration.

use std::sync::Arc;
use xdiffusion::data::Embodiment;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{GenerateConfig, generate};

fn main() {
    divan::main();
}

fn four(embodiment: Embodiment, replay: bool) -> usize {
    let t = xdiffusion::task::by_name("push-plate").expect("embedded task");
    let cfg = GenerateConfig {
        embodiment,
        gap_level: 0.5,
        episodes: 4,
        seed: 0,
        replay,
    };
    generate(t.as_ref(), Arc::new(PandaModel::embedded()), &cfg, None)
        .expect("generate")
        .episodes
        .len()
}

/// Four robot-expert push-plate episodes.
#[divan::bench(sample_count = 5)]
fn robot_push_plate_4_episodes() -> usize {
    four(Embodiment::Robot, false)
}

/// Four human push-plate episodes at g = 0.5, each replayed on the Panda.
#[divan::bench(sample_count = 5)]
fn human_push_plate_4_episodes_with_replay() -> usize {
    four(Embodiment::Human, true)
}
