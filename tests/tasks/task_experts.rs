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

/// Every task's robot expert walks through its phases in order (it may skip one: the egg is
/// let go of just above the plate, so it is never at the goal while held) and ends in the
/// last with no failure: the readings that `eval` reports failures with are true of a success.
#[test]
fn every_robot_expert_passes_its_phases_in_order() {
    use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};
    use xdiffusion::task::phase::Tracker;
    let model = Arc::new(PandaModel::embedded());
    for t in task::all() {
        for seed in 0..3u64 {
            let start = t.scene().draw_start(&mut episode_rng(seed, 0));
            let mut scene = PandaScene::new(t.as_ref(), model.clone(), &start);
            let plan = t.robot_plan(&scene.inst, &mut episode_rng(seed, 1));
            let max_steps = (t.scene().max_seconds * CONTROL_HZ) as usize;
            let (mut tracker, mut first_seen, mut step) = (Tracker::default(), Vec::new(), 0);
            scene.run_script(&plan, max_steps, |s| {
                step += 1;
                let p = t.progress(&s.sim, &s.inst);
                assert!(!p.upset, "{} seed {seed} step {step}: upset", t.name());
                if !first_seen.contains(&p.phase) {
                    first_seen.push(p.phase);
                }
                tracker.update(step, p);
            });
            let phases = t.phases();
            assert!(
                first_seen.windows(2).all(|w| w[0] < w[1])
                    && first_seen.contains(&phases.engaged)
                    && first_seen.last() == Some(&(phases.names.len() - 1)),
                "{} seed {seed}: phases first reached in the order {first_seen:?}",
                t.name()
            );
            let success = t.success(&scene.sim, &scene.inst);
            assert!(success, "{} seed {seed}: the expert failed", t.name());
            assert_eq!(tracker.failure(phases, success, false), None);
            // The same run, read as a failure, ends in the last phase.
            let f = tracker.failure(phases, false, false).unwrap();
            assert_eq!(f.phase, *phases.names.last().unwrap(), "{}", t.name());
        }
    }
}
