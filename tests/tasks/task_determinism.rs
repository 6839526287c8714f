//! The robot experts of close-drawer and serve-egg are bit-identical for a seed, whatever the
//! number of rayon threads (docs/design.md §14): an episode never shares its RNG or its world.

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::rollout::run_robot_expert;
use xdiffusion::task;

/// The bits of every state of every episode, for seeds 0..4 run on `threads` threads.
fn fingerprint(name: &str, threads: usize) -> Vec<Vec<u32>> {
    let t = task::by_name(name).expect("registered");
    let model = Arc::new(PandaModel::embedded());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        (0..4u64)
            .into_par_iter()
            .map(|s| {
                let r = run_robot_expert(t.as_ref(), model.clone(), s);
                r.observations
                    .iter()
                    .flat_map(|o| o.state())
                    .map(f32::to_bits)
                    .chain([r.success as u32])
                    .collect()
            })
            .collect()
    })
}

#[test]
fn experts_are_bit_identical_with_one_and_two_threads() {
    for name in ["close-drawer", "serve-egg"] {
        let (one, two) = (fingerprint(name, 1), fingerprint(name, 2));
        assert_eq!(one.len(), 4);
        assert!(one == two, "{name}: 1 and 2 threads differ");
        assert!(
            one[0] != one[1],
            "{name}: seeds 0 and 1 gave the same episode"
        );
    }
}
