//! The keypoint baselines' conversions: what point-policy and motion-tracks add to training
//! (episodes → keypoint trainer input) and to every rollout re-plan (unified observations →
//! keypoint observations, keypoint chunks → proprio by triangulation and Kabsch).
//!
//! Run: `cargo bench --bench keyspace`. A synthetic 120-step human episode (4 task keypoints),
//! and a re-plan batch of 30 observation stacks (T_o = 2) or 30 chunks of T_p = 16 actions,
//! the size of a 30-rollout evaluation.

use divan::Bencher;
use divan::counter::ItemsCount;
use nalgebra::Vector3;
use xdiffusion::data::Embodiment;
use xdiffusion::data::synthetic::{SyntheticConfig, episode};
use xdiffusion::keyspace::{Codec, Representation, points};

const BATCH: usize = 30;
const T_P: usize = 16;

fn main() {
    divan::main();
}

fn codec(tracks: bool) -> Codec {
    Codec::new(if tracks {
        Representation::Tracks
    } else {
        Representation::Points
    })
}

/// A whole human episode to trainer input (hand sets smoothed, tracks projected).
#[divan::bench(args = [false, true], sample_count = 20)]
fn episode_data(bencher: Bencher, tracks: bool) {
    let ep = episode(1, Embodiment::Human, &SyntheticConfig::default());
    let c = codec(tracks);
    bencher
        .counter(ItemsCount::new(ep.steps.len()))
        .bench(|| c.episode_data(divan::black_box(&ep)).expect("converts"));
}

/// One re-plan's observations: 30 unified stacks to keypoint stacks.
#[divan::bench(args = [false, true])]
fn observations(bencher: Bencher, tracks: bool) {
    let ep = episode(1, Embodiment::Robot, &SyntheticConfig::default());
    let obs: Vec<f32> = ep.steps[..2 * BATCH]
        .iter()
        .flat_map(|s| s.state_vec())
        .collect();
    let c = codec(tracks);
    bencher.counter(ItemsCount::new(BATCH)).bench(|| {
        c.obs_from_unified(divan::black_box(&obs), 2, 4)
            .expect("converts")
    });
}

/// One re-plan's actions: 30 chunks of 16 keypoint actions back to proprio.
#[divan::bench(args = [false, true])]
fn actions(bencher: Bencher, tracks: bool) {
    let ep = episode(1, Embodiment::Robot, &SyntheticConfig::default());
    let c = codec(tracks);
    let mut acts = Vec::new();
    for s in ep.steps.iter().cycle().take(BATCH * T_P) {
        let p = xdiffusion::embodiment::Proprio::from_slice(&s.action).expect("finite");
        let set: Vec<Vector3<f32>> = points::robot_points(&p).to_vec();
        c.encode(&set, &mut acts).expect("projects");
    }
    let b = c.repr.body_dim();
    bencher.counter(ItemsCount::new(BATCH * T_P)).bench(|| {
        divan::black_box(&acts)
            .chunks(b)
            .map(|a| c.action_to_proprio(a).expect("inverts"))
            .collect::<Vec<_>>()
    });
}
