//! Bodies acting in task scenes at 10 Hz: the shared loop behind experts, replays and policy
//! rollouts. It observes the unified state, sends one target per control step, and records.

use crate::embodiment::Proprio;
use crate::embodiment::panda::{
    CartesianController, CartesianTarget, ControllerConfig, Panda, PandaModel,
};
use crate::expert::Script;
use crate::sim::{Sim, SimConfig};
use crate::task::{self, SceneInstance, StartState, Task};
use rand::SeedableRng;
use std::sync::Arc;

/// Control rate of demonstrations and policies (Hz).
pub const CONTROL_HZ: f64 = 10.0;

/// The unified observation of DESIGN §3 at one control step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observation {
    pub proprio: Proprio,
    pub keypoints: Vec<[f32; 3]>,
}

impl Observation {
    /// `proprio ⊕ keypoints`, flattened: the state vector s.
    pub fn state(&self) -> Vec<f32> {
        let mut v = self.proprio.to_vec().to_vec();
        v.extend(self.keypoints.iter().flatten());
        v
    }
}

/// The Panda in a task scene.
pub struct PandaScene {
    pub sim: Sim,
    pub panda: Panda,
    pub ctrl: CartesianController,
    pub inst: SceneInstance,
}

impl PandaScene {
    /// Build the scene at `start` with the Panda at home, gripper open.
    pub fn new(task: &dyn Task, model: Arc<PandaModel>, start: &StartState) -> Self {
        let mut sim = Sim::new(SimConfig::default());
        let panda = Panda::insert(&mut sim, model, &PandaModel::home(), 0.08);
        let inst = task::scene::build(task.scene(), start, &mut sim);
        let ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
        Self {
            sim,
            panda,
            ctrl,
            inst,
        }
    }

    pub fn observe(&self, task: &dyn Task) -> Observation {
        Observation {
            proprio: self.panda.proprio(&self.sim),
            keypoints: task::keypoints(task, &self.sim, &self.inst),
        }
    }

    /// One 10 Hz control step towards `target`.
    pub fn act(&mut self, target: CartesianTarget) -> StepFlags {
        let mut flags = StepFlags::default();
        let panda = &self.panda;
        self.ctrl
            .run_control_step(panda, &mut self.sim, target, |_, c| {
                let s = c.status();
                flags.unreachable |= !s.reachable;
                flags.velocity_limited |= s.velocity_limited;
                flags.max_pos_error = flags.max_pos_error.max(s.pos_error);
            });
        flags
    }
}

/// What the controller met during one control step.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepFlags {
    pub unreachable: bool,
    pub velocity_limited: bool,
    pub max_pos_error: f64,
}

/// A recorded episode: T+1 observations (the action at t is the proprio at t+1).
#[derive(Clone, Debug)]
pub struct Recording {
    pub task: String,
    pub seed: u64,
    pub start: StartState,
    pub observations: Vec<Observation>,
    pub success: bool,
}

/// RNG streams of an episode seed: independent for the start state and the expert's noise.
pub fn episode_rng(seed: u64, stream: u64) -> rand_chacha::ChaCha8Rng {
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Run the robot expert of `task` from the start drawn for `seed`.
pub fn run_robot_expert(task: &dyn Task, model: Arc<PandaModel>, seed: u64) -> Recording {
    let start = task.scene().draw_start(&mut episode_rng(seed, 0));
    let mut scene = PandaScene::new(task, model, &start);
    let plan = task.robot_plan(&scene.inst, &mut episode_rng(seed, 1));
    let script = Script::new(
        scene.panda.tcp_pose(&scene.sim),
        scene.panda.width(&scene.sim),
        &plan,
    );
    let mut observations = vec![scene.observe(task)];
    let max_steps = (task.scene().max_seconds * CONTROL_HZ) as usize;
    for (tcp, width) in script.targets(CONTROL_HZ).into_iter().take(max_steps) {
        scene.act(CartesianTarget { tcp, width });
        observations.push(scene.observe(task));
    }
    let success = task.success(&scene.sim, &scene.inst);
    Recording {
        task: task.name().to_string(),
        seed,
        start,
        observations,
        success,
    }
}
