//! Lesson 1: scripted demonstrations of both bodies, and robot feasibility by replay.
//!
//! Run: `cargo run --release --example 01_demos_and_replay`
//!
//! Expected output (seed 0, push-plate): the robot expert succeeds; the human expert succeeds in
//! its own body at every gap; replaying the human's retargeted actions on the Panda succeeds
//! at g = 0 and fails more often as the gap widens, each failure with its physical cause
//! (unreachable, velocity lag, grasp lost, collision, or the task simply not done).

use std::sync::Arc;

use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{run_human_expert, run_robot_expert};

fn main() -> anyhow::Result<()> {
    // A task is a scene file plus the little code that differs per task (success, plans).
    let task = xdiffusion::task::by_name("push-plate")?;
    let model = Arc::new(PandaModel::embedded());

    // 1. The robot expert: a scripted plan through the Panda's Cartesian controller, which
    //    enforces the joint position, velocity and acceleration limits at every physics step.
    let robot = run_robot_expert(task.as_ref(), model.clone(), 0);
    println!(
        "robot expert: success {}, {} control steps (10 Hz)",
        robot.success,
        robot.observations.len()
    );

    // 2. The human expert at three gap levels. `Gap::level(g)` turns one dial into every knob
    //    (speed, wrist roll, reach, grasp style, tremor, keypoint noise; embodiments/gaps.toml).
    for g in [0.0, 0.5, 1.0] {
        let gap = Gap::level(g)?;
        let mut feasible = 0;
        let mut causes = Vec::new();
        let n = 10;
        let mut own = 0;
        for seed in 0..n {
            let human = run_human_expert(task.as_ref(), &gap, seed)?;
            own += human.success as usize;
            // 3. Replay: the human's retargeted actions (grasp point, 6D rotation, width) sent to
            //    the Panda from the same start. Success there is the `robot_feasible` label.
            let out = replay_on_panda(task.as_ref(), model.clone(), &human);
            if out.feasible {
                feasible += 1;
            } else if let Some(f) = out.failure {
                causes.push(f.to_string());
            }
        }
        println!(
            "g = {g}: human success {own}/{n} in its own body, robot-feasible {feasible}/{n}; failures: {causes:?}"
        );
    }
    Ok(())
}
