//! Expert success rates on their own bodies (issue 4: ≥ 95 % on 100 seeds per task).

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::rollout::run_robot_expert;
use xdiffusion::task;

/// Successes of the robot expert of `name` over seeds 0..100.
fn successes(name: &str) -> usize {
    let model = Arc::new(PandaModel::embedded());
    let t = task::by_name(name).expect("task exists");
    let ok = (0..100u64)
        .into_par_iter()
        .filter(|s| run_robot_expert(t.as_ref(), model.clone(), *s).success)
        .count();
    println!("{name}: robot expert {ok}/100");
    ok
}

#[test]
fn robot_expert_succeeds_on_at_least_95_of_100_seeds_per_task() {
    for name in task::NAMES.iter().filter(|n| **n != "mug-on-rack") {
        let ok = successes(name);
        assert!(ok >= 95, "{name}: {ok}/100");
    }
}

/// Mug-on-rack on its own, so a failure names it: it fell to 81/100 after the Panda's speed
/// limit, which turned out to be rapier's contact recycling, not the grasp: the closing pads
/// stalled on contact points kept ~10 mm short of the mug's walls (the links are exempt
/// since: `Sim::exact_multibody_contacts`; 96–97/100). Takes about 100 s on 2 cores (106 s measured).
#[test]
fn mug_on_rack_robot_expert_succeeds_on_at_least_95_of_100_seeds() {
    let ok = successes("mug-on-rack");
    assert!(ok >= 95, "mug-on-rack: {ok}/100");
}
