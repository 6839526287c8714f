//! `generate` is deterministic: the same seed gives a byte-identical MCAP file with 1 and with 2
//! threads, and the file reads back into the same episodes.

use std::sync::Arc;
use xdiffusion::data::{Embodiment, decode_dataset, encode_dataset};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{GenerateConfig, generate};
use xdiffusion::task;

fn bytes(threads: usize, embodiment: Embodiment) -> Vec<u8> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let t = task::by_name("push-plate").unwrap();
        let cfg = GenerateConfig {
            embodiment,
            gap_level: 0.5,
            episodes: 3,
            seed: 7,
            replay: true,
        };
        encode_dataset(&generate(t.as_ref(), Arc::new(PandaModel::embedded()), &cfg, None).unwrap())
            .unwrap()
    })
}

#[test]
fn same_seed_gives_byte_identical_mcap_with_1_and_2_threads() {
    for e in [Embodiment::Robot, Embodiment::Human] {
        let (a, b) = (bytes(1, e), bytes(2, e));
        assert_eq!(a, b, "{e:?} dataset differs between 1 and 2 threads");
        let ds = decode_dataset(&a).unwrap();
        assert_eq!(ds.episodes.len(), 3);
        assert_eq!(ds.episodes[0].meta.seed, 7);
        assert!(
            ds.episodes
                .iter()
                .all(|ep| !ep.steps.is_empty() && !ep.steps[0].frames.is_empty())
        );
        if e == Embodiment::Human {
            assert!(
                ds.episodes
                    .iter()
                    .all(|ep| ep.meta.robot_feasible.is_some())
            );
            assert!(
                ds.episodes[0].steps[0]
                    .hand_keypoints
                    .as_ref()
                    .is_some_and(|k| k.len() == 21)
            );
        }
    }
}

#[test]
fn seeds_in_the_test_range_are_refused() {
    let t = task::by_name("push-plate").unwrap();
    let cfg = GenerateConfig {
        embodiment: Embodiment::Robot,
        gap_level: 0.0,
        episodes: 2,
        seed: 99_999,
        replay: false,
    };
    let e = generate(t.as_ref(), Arc::new(PandaModel::embedded()), &cfg, None).unwrap_err();
    assert!(e.to_string().contains("100000"), "{e}");
}
