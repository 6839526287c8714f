//! The step-level environment: deterministic resets, episode ends, and the same rollouts as
//! `eval` for the same policy.

use std::sync::Arc;

use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::env::reactive::{DrawerPusher, ObsPolicy, Reactive};
use xdiffusion::env::{Env, EnvConfig, EnvError, Observation};

fn cfg(record: bool) -> EnvConfig {
    EnvConfig {
        model: Arc::new(PandaModel::embedded()),
        record,
        ..EnvConfig::default()
    }
}

/// Runs `policy` from `seed` until the episode ends: (success, steps, observations).
fn run(env: &mut Env, policy: &dyn ObsPolicy, seed: u64) -> (bool, usize, Vec<Observation>) {
    let mut o = env.reset(seed);
    let mut seen = vec![o.clone()];
    loop {
        let s = env
            .step(&policy.act(&o))
            .expect("a live episode takes a finite action");
        o = s.observation;
        seen.push(o.clone());
        assert_eq!(
            s.done,
            s.success || s.info.truncated,
            "done is success or the limit"
        );
        if s.done {
            return (s.success, s.info.steps, seen);
        }
    }
}

#[test]
fn reset_is_deterministic_per_seed() {
    let task = xdiffusion::task::by_name("close-drawer").expect("task");
    let (mut a, mut b) = (
        Env::new(task.as_ref(), cfg(false)),
        Env::new(task.as_ref(), cfg(false)),
    );
    let o = a.reset(7);
    assert_eq!(o, b.reset(7), "same seed, same start");
    assert_ne!(
        o.keypoints,
        b.reset(8).keypoints,
        "another seed, another start"
    );
    // An episode replays bit for bit, also after other episodes on the same env.
    let p = DrawerPusher::default();
    let first = run(&mut a, &p, 7);
    run(&mut a, &p, 9);
    assert_eq!(first, run(&mut a, &p, 7));
    assert_eq!(first, run(&mut b, &p, 7));
}

#[test]
fn episodes_end_on_success_or_at_the_time_limit() {
    let task = xdiffusion::task::by_name("close-drawer").expect("task");
    let mut env = Env::new(task.as_ref(), cfg(false));
    let (success, steps, _) = run(&mut env, &DrawerPusher::default(), 3);
    assert!(
        success && steps < env.max_steps(),
        "{success} after {steps}"
    );
    assert!(env.success());
    let hold = env.reset(3).proprio;
    let err = env.step(&hold);
    assert!(err.is_ok(), "a reset episode is live again");
    // Holding still never closes the drawer: the episode runs to the limit, then stops.
    struct Hold;
    impl ObsPolicy for Hold {
        fn act(&self, o: &Observation) -> xdiffusion::env::Action {
            o.proprio
        }
    }
    let (success, steps, _) = run(&mut env, &Hold, 3);
    assert!(!success);
    assert_eq!(steps, env.max_steps());
    assert_eq!(
        env.step(&hold).unwrap_err(),
        EnvError::Done { steps },
        "no step after the end"
    );
}

#[test]
fn eval_rolls_out_the_same_episodes_as_a_hand_loop() {
    let task = xdiffusion::task::by_name("close-drawer").expect("task");
    // Slow enough that some seeds run out of time: both outcomes are compared.
    let policy = DrawerPusher::new(0.0055);
    let first = xdiffusion::eval::FIRST_TEST_SEED;
    let n = 6;
    let mut env = Env::new(task.as_ref(), cfg(false));
    let by_hand: Vec<(bool, usize)> = (first..first + n as u64)
        .map(|seed| {
            let (s, k, _) = run(&mut env, &policy, seed);
            (s, k)
        })
        .collect();
    let actor = Reactive::new(policy, task.scene().keypoints.len());
    let model = Arc::new(PandaModel::embedded());
    let r = xdiffusion::eval::evaluate(task.as_ref(), model.clone(), &actor, n, first, None)
        .expect("eval");
    let evaluated: Vec<(bool, usize)> = r.successes.iter().copied().zip(r.steps.clone()).collect();
    assert_eq!(evaluated, by_hand);
    assert!(
        by_hand.iter().any(|x| x.0) && by_hand.iter().any(|x| !x.0),
        "the comparison covers successes and failures: {by_hand:?}"
    );
    // Recording changes nothing, and each recorded episode is its rollout.
    let (rr, episodes) =
        xdiffusion::eval::evaluate_recorded(task.as_ref(), model, &actor, n, first, None)
            .expect("eval");
    assert_eq!((rr.successes, rr.steps.clone()), (r.successes, r.steps));
    assert_eq!(episodes.len(), n);
    for (i, ep) in episodes.iter().enumerate() {
        assert_eq!(ep.meta.seed, first + i as u64);
        assert_eq!(ep.steps.len(), rr.steps[i]);
        assert_eq!(ep.meta.success, by_hand[i].0);
        assert!(ep.meta.extra.contains_key("start"), "replayable");
        assert!(!ep.scene.is_empty() && !ep.steps[0].frames.is_empty());
    }
}
