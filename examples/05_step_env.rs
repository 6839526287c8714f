//! Lesson 5: the step-level environment, driven by a policy written by hand.
//!
//! Run: `cargo run --release --example 05_step_env`
//!
//! Expected output (close-drawer, test seeds 100000–100009): the hand-written pusher closes the
//! drawer from every start, after 35–53 control steps (the time limit is 120), 10/10; the same
//! policy through `eval::evaluate` (the lockstep, batched rollouts) gives the same successes
//! and step counts, "100% [72%, 100%]; identical to the hand loop: true": one rollout path.

use std::sync::Arc;

use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::env::reactive::{DrawerPusher, ObsPolicy, Reactive};
use xdiffusion::env::{Env, EnvConfig};

fn main() -> anyhow::Result<()> {
    let task = xdiffusion::task::by_name("close-drawer")?;
    let model = Arc::new(PandaModel::embedded());
    let cfg = EnvConfig {
        model: model.clone(),
        ..EnvConfig::default()
    };
    // 1. A proportional controller on the task keypoints: travel in front of the drawer,
    //    descend, push along the cabinet's axis. It sees only the current observation.
    let policy = DrawerPusher::default();
    let mut env = Env::new(task.as_ref(), cfg);
    let first = xdiffusion::eval::FIRST_TEST_SEED;
    let seeds = first..first + 10;
    let mut by_hand = Vec::new();
    for seed in seeds.clone() {
        // 2. reset → observation; step(action) → observation, done, success, info.
        let mut o = env.reset(seed);
        let last = loop {
            let step = env.step(&policy.act(&o))?;
            o = step.observation.clone();
            if step.done {
                break step;
            }
        };
        println!(
            "seed {seed}: success {:5}  after {:3} steps{}",
            last.success,
            last.info.steps,
            if last.info.truncated {
                " (time limit)"
            } else {
                ""
            }
        );
        by_hand.push((last.success, last.info.steps));
    }
    let k = by_hand.iter().filter(|(s, _)| *s).count();
    println!("by hand: {k}/{} closed", by_hand.len());

    // 3. The same policy through `eval`, which runs every rollout on its own `Env`.
    let actor = Reactive::new(policy, task.scene().keypoints.len());
    let r = xdiffusion::eval::evaluate(task.as_ref(), model, &actor, 10, seeds.start, None)?;
    let same = r
        .successes
        .iter()
        .zip(&r.steps)
        .zip(&by_hand)
        .all(|((s, n), (hs, hn))| s == hs && n == hn);
    println!(
        "eval:    {:.0}% [{:.0}%, {:.0}%]; identical to the hand loop: {same}",
        100.0 * r.success_rate,
        100.0 * r.ci95[0],
        100.0 * r.ci95[1]
    );
    Ok(())
}
