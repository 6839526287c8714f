//! A step-level environment: the Panda in a task scene, one 10 Hz action at a time.
//!
//! This is the loop `eval` rolls policies out on, so a hand-written controller, a Python
//! bridge or a diffusion policy all see the same physics, controller, joint limits, grip map
//! and time limit. An action is an absolute next proprio (grasp pose and width), as in the
//! datasets; its gripper command goes through one [`GripLatch`] per episode, as a rollout's
//! does. The start state depends on the reset seed only. [`reactive`] adapts memoryless
//! policies (such as the hand-written [`reactive::DrawerPusher`]) to `eval`.

pub mod reactive;

use std::sync::Arc;

use crate::data::{Embodiment, Episode};
use crate::diffusion::GripAction;
use crate::embodiment::Proprio;
use crate::embodiment::panda::PandaModel;
use crate::record::{self, NamedBodies};
use crate::replay::{GripLatch, action_target_commanded, action_target_latched};
use crate::rollout::{CONTROL_HZ, PandaScene, Recording, StepFlags, episode_rng};
use crate::task::phase::{Failure, Progress, Tracker};
use crate::task::{StartState, Task};

pub use crate::rollout::Observation;

/// An action: the commanded next grasp pose and gripper width (absolute, robot base frame).
pub type Action = Proprio;

/// How an [`Env`] runs.
#[derive(Clone, Debug)]
pub struct EnvConfig {
    /// The robot description (shared: building it parses the URDF).
    pub model: Arc<PandaModel>,
    /// Keep every body's pose and the commanded actions, for [`Env::episode`].
    pub record: bool,
    /// What an action's width means to the jaw: a measured width through the grip latch
    /// (the datasets' actions), or a jaw command sent as it is.
    pub grip: GripAction,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            model: Arc::new(PandaModel::embedded()),
            record: false,
            grip: GripAction::Measured,
        }
    }
}

/// Why a step was refused. The environment is unchanged by a refused step.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("step before reset: call `reset(seed)` first")]
    NotReset,
    #[error("step after the episode ended (step {steps}); call `reset(seed)` for a new one")]
    Done { steps: usize },
    #[error("action has a non-finite value; it is never sent to the arm")]
    NonFiniteAction,
}

/// What one step measured besides the observation.
#[derive(Clone, Copy, Debug)]
pub struct StepInfo {
    /// Control steps taken in this episode, this one included.
    pub steps: usize,
    /// The episode reached the task's time limit without success.
    pub truncated: bool,
    /// What the Cartesian controller met (unreachable target, velocity limits, tracking error).
    pub controller: StepFlags,
    /// The task phase the state is in, and whether its object is held or upset.
    pub progress: Progress,
}

/// The outcome of [`Env::step`].
#[derive(Clone, Debug)]
pub struct Step {
    pub observation: Observation,
    /// The episode is over: success or the time limit. Further steps are refused.
    pub done: bool,
    pub success: bool,
    pub info: StepInfo,
}

/// One episode in progress.
struct Live {
    scene: PandaScene,
    seed: u64,
    start: StartState,
    latch: GripLatch,
    steps: usize,
    success: bool,
    phases: Tracker,
    trace: Option<Trace>,
}

/// What a recording env keeps per step.
struct Trace {
    named: NamedBodies,
    observations: Vec<Observation>,
    gripper: Vec<Vec<[f32; 3]>>,
    frames: Vec<Vec<crate::data::FramePose>>,
    actions: Vec<Action>,
}

impl Trace {
    fn push(&mut self, scene: &PandaScene, o: &Observation) {
        self.observations.push(o.clone());
        self.gripper.push(scene.gripper_keypoints());
        self.frames.push(record::frames(&scene.sim, &self.named));
    }
}

/// The Panda in `task`'s scene, stepped at 10 Hz.
pub struct Env<'t> {
    task: &'t dyn Task,
    cfg: EnvConfig,
    max_steps: usize,
    live: Option<Live>,
}

impl<'t> Env<'t> {
    pub fn new(task: &'t dyn Task, cfg: EnvConfig) -> Self {
        let max_steps = (task.scene().max_seconds * CONTROL_HZ) as usize;
        Self {
            task,
            cfg,
            max_steps,
            live: None,
        }
    }

    /// Control steps an episode may take before it is truncated.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Start a new episode from the start state drawn for `seed` (the same draw as the
    /// experts' and `eval`'s), the Panda at home with its gripper open.
    pub fn reset(&mut self, seed: u64) -> Observation {
        let start = self.task.scene().draw_start(&mut episode_rng(seed, 0));
        let scene = PandaScene::new(self.task, self.cfg.model.clone(), &start);
        let o = scene.observe(self.task);
        let trace = self.cfg.record.then(|| {
            let mut t = Trace {
                named: scene.named_bodies(),
                observations: Vec::new(),
                gripper: Vec::new(),
                frames: Vec::new(),
                actions: Vec::new(),
            };
            t.push(&scene, &o);
            t
        });
        self.live = Some(Live {
            scene,
            seed,
            start,
            latch: GripLatch::new(),
            steps: 0,
            success: false,
            phases: Tracker::default(),
            trace,
        });
        o
    }

    /// One control step towards `action`. The episode ends on success or at
    /// [`Self::max_steps`]; a step after that, before any reset, or with a non-finite
    /// action is refused.
    pub fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let task = self.task;
        let l = self.live.as_mut().ok_or(EnvError::NotReset)?;
        if l.success || l.steps >= self.max_steps {
            return Err(EnvError::Done { steps: l.steps });
        }
        if action.to_vec().iter().any(|v| !v.is_finite()) {
            return Err(EnvError::NonFiniteAction);
        }
        let controller = l.scene.act(match self.cfg.grip {
            GripAction::Measured => action_target_latched(action, &mut l.latch),
            GripAction::Command => action_target_commanded(action),
        });
        l.steps += 1;
        let observation = l.scene.observe(task);
        l.success = task.success(&l.scene.sim, &l.scene.inst);
        let progress = task.progress(&l.scene.sim, &l.scene.inst);
        l.phases.update(l.steps, progress);
        if let Some(t) = &mut l.trace {
            t.actions.push(*action);
            t.push(&l.scene, &observation);
        }
        let truncated = !l.success && l.steps >= self.max_steps;
        Ok(Step {
            observation,
            done: l.success || truncated,
            success: l.success,
            info: StepInfo {
                steps: l.steps,
                truncated,
                controller,
                progress,
            },
        })
    }

    /// Control steps taken in the current episode (0 before any reset).
    pub fn steps(&self) -> usize {
        self.live.as_ref().map_or(0, |l| l.steps)
    }

    /// Where the current episode stopped making progress and why, if it has not succeeded
    /// (`non_finite`: it was ended on a non-finite action); `None` on success or before reset.
    pub fn failure(&self, non_finite: bool) -> Option<Failure> {
        let l = self.live.as_ref()?;
        l.phases.failure(self.task.phases(), l.success, non_finite)
    }

    /// Whether the current episode has succeeded.
    pub fn success(&self) -> bool {
        self.live.as_ref().is_some_and(|l| l.success)
    }

    /// The current episode as a dataset episode (robot body, seed, `start` label, success),
    /// each step's action the one commanded; `None` unless the env records and was reset.
    pub fn episode(&self) -> Option<Episode> {
        let l = self.live.as_ref()?;
        let t = l.trace.as_ref()?;
        let rec = Recording {
            task: self.task.name().to_string(),
            embodiment: Embodiment::Robot,
            seed: l.seed,
            start: l.start.clone(),
            observations: t.observations.clone(),
            body_keypoints: t.gripper.clone(),
            frames: t.frames.clone(),
            scene: record::primitives(&l.scene.sim, &t.named, |n| {
                crate::rollout::color_of(self.task, n)
            }),
            success: l.success,
        };
        let mut ep = rec.to_episode(0.0, serde_json::Value::Null);
        for (s, a) in ep.steps.iter_mut().zip(&t.actions) {
            s.action = a.to_vec();
        }
        Some(ep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold(o: &Observation) -> Action {
        o.proprio
    }

    #[test]
    fn refuses_steps_before_reset_and_non_finite_actions() {
        let task = crate::task::by_name("push-plate").expect("task");
        let mut env = Env::new(task.as_ref(), EnvConfig::default());
        let o = Observation {
            proprio: Proprio::from_slice(&[0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.04])
                .expect("finite"),
            keypoints: Vec::new(),
        };
        assert_eq!(env.step(&hold(&o)).unwrap_err(), EnvError::NotReset);
        let o = env.reset(3);
        let mut bad = hold(&o);
        bad.pos[1] = f32::NAN;
        assert_eq!(env.step(&bad).unwrap_err(), EnvError::NonFiniteAction);
        assert_eq!(env.steps(), 0, "a refused step changes nothing");
        assert_eq!(env.step(&hold(&o)).expect("step").info.steps, 1);
    }
}
