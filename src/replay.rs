//! Robot feasibility of a human demonstration, *measured*: its retargeted actions are executed
//! on the Panda, through the same Cartesian controller and limits, from the same initial object
//! state. The demo is robot-feasible if the task then succeeds (docs/design.md §5).

use crate::data::Episode;
use crate::embodiment::Proprio;
use crate::embodiment::panda::{CartesianTarget, PandaModel};
use crate::rollout::{PandaScene, Recording};
use crate::task::StartState;
use crate::task::Task;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Seconds the Panda may keep tracking the last action after the demo ends: a lagging arm
/// gets the chance to finish, as a teleoperator would wait.
pub const SETTLE_S: f64 = 1.0;

/// Why a replay failed, by the first cause in this order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReplayFailure {
    /// Some action lies outside the Panda's reachable, joint-limited workspace.
    Unreachable,
    /// A robot link other than the finger pads hit the table or an object.
    Collision,
    /// The velocity limits held the arm back and it fell behind the demo by > 2 cm.
    VelocityLag,
    /// The gripper closed on nothing where the human was holding something.
    GraspLost,
    /// None of the above, and the task still failed.
    TaskFailed,
}

impl std::fmt::Display for ReplayFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            Self::Unreachable => "unreachable",
            Self::Collision => "collision",
            Self::VelocityLag => "velocity-lag",
            Self::GraspLost => "grasp-lost",
            Self::TaskFailed => "task-failed",
        };
        f.write_str(s)
    }
}

/// What a replay measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayOutcome {
    pub feasible: bool,
    pub failure: Option<ReplayFailure>,
    pub unreachable_steps: usize,
    pub collision_steps: usize,
    pub velocity_limited_steps: usize,
    /// Largest distance between the TCP and its interpolated target (m).
    pub max_tracking_error_m: f64,
    /// Peak TCP speed the Panda reached (m/s, from 10 Hz samples).
    pub peak_tcp_speed: f64,
}

/// The widest finger separation (m) at which something is held: the Panda across the bottle's
/// corners reads 6.3–6.4 cm, a human pinch on the mug's 6 cm walls 7.2–7.3 cm.
pub const GRIP_HELD_MAX: f64 = 0.074;

/// The finger-separation error (m) at which the gripper motor reaches its force limit:
/// 2 · `GRIPPER_FORCE` / `FINGER_KP` (20 N at 2000 N/m per finger).
pub const GRIP_SQUEEZE: f64 = 0.02;

/// How far (m) an action's width must rise above its lowest value since the gripper last
/// closed to read as a release, and fall below its highest since then to read as a close.
/// At g = 0 a held width drifts by ≤ 3 mm over a carry (the human's pinch on the egg:
/// 4.12–4.40 cm) and tremor adds ≤ 3 mm; a human release opens 1.7–1.8 cm past the held
/// width. At larger gaps the compliant pinch wanders further while it holds (serve-egg at
/// g = 0.75, seed 1: 3.2–4.8 cm), and a replay tells that from a release by looking ahead
/// ([`PRY_LOOKAHEAD`]).
pub const GRIP_TURN: f64 = 0.01;

/// How many actions (1 s at 10 Hz) a replay looks ahead before it reads a rising width as a
/// release: a width that falls back to the held one within them was the jaw levered open by
/// the object, or a hold wandering, never a release. The mug robot expert's slide along the
/// peg pries its fingers from 5.7 cm to the full 8 cm and they close back to 6.2 cm 0.6 s
/// later (seed 0); read as a release, the Panda dropped the mug off the peg. Human holds that
/// wander past [`GRIP_TURN`] had been dropped the same way. What the look-ahead changed:
/// docs/experiments/hand.md.
pub const PRY_LOOKAHEAD: usize = 10;

/// The gripper command for a closing or holding action's width (m): [`GRIP_SQUEEZE`] less than
/// the width up to [`GRIP_HELD_MAX`] (the full grip force on anything held), then linear up to
/// the open end, which stays open.
///
/// An action's width is the *observed* finger separation of the next step, and a held object
/// keeps the fingers at its own width: commanding that width exactly leaves the force-limited
/// finger motor with no error to squeeze with. The robot expert itself commands a shut gripper
/// (the full 20 N). A replay of its own serve-egg demos at the held width dropped the egg in 10
/// of 10 seeds; a rescaling that shut the gripper below 3 cm squeezed the bottle and the mug
/// with only 13–14 N, and the bottle slipped out on the lift (the robot's own bottle demos
/// replayed 5/10, 19/20 with this map).
///
/// A squeeze is wrong for an *opening* width, and no map of the width alone can tell the two
/// apart: a human lets go of the 4.4 cm egg by opening to a 6.0 cm free gap, which this map
/// commands as 4.0 cm, so the Panda carried the egg off the plate (serve-egg g = 0 replays
/// 6/20 feasible), while the Panda holds the bottle at 6.3 cm and needs the squeeze there.
/// [`GripLatch`] tells them apart by the width's direction.
pub fn grip_command(width: f64) -> f64 {
    let open = crate::embodiment::proprio::MAX_WIDTH as f64;
    let w = width.clamp(0.0, open);
    if w <= GRIP_HELD_MAX {
        (w - GRIP_SQUEEZE).max(0.0)
    } else {
        let lo = GRIP_HELD_MAX - GRIP_SQUEEZE;
        lo + (open - lo) * (w - GRIP_HELD_MAX) / (open - GRIP_HELD_MAX)
    }
}

/// The gripper command over a sequence of action widths: [`grip_command`]'s squeeze while the
/// widths close or hold, the width itself once they open by more than [`GRIP_TURN`] from their
/// lowest, until they close by more than [`GRIP_TURN`] from their highest again. A parallel
/// jaw opened to a person's release width clears whatever that person let go of, so a demo
/// that lets go just enough is as feasible for the Panda as one that opens fully. A replay
/// also knows the widths that follow ([`GripLatch::command_ahead`]), so a jaw that an object
/// levered open and that closes back within [`PRY_LOOKAHEAD`] is not read as a release; a
/// policy rollout, which does not know its future widths, uses [`GripLatch::command`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripLatch {
    opening: bool,
    /// The lowest width since the last close began (holding), or the highest since the last
    /// release began (opening).
    extreme: f64,
}

impl Default for GripLatch {
    fn default() -> Self {
        Self::new()
    }
}

impl GripLatch {
    /// A latch that has seen nothing yet: its first command is [`grip_command`]'s.
    pub fn new() -> Self {
        Self {
            opening: false,
            extreme: f64::INFINITY,
        }
    }

    /// The gripper command for the next action's `width` (m).
    pub fn command(&mut self, width: f64) -> f64 {
        self.command_ahead(width, &[])
    }

    /// The gripper command for the next action's `width` (m), knowing the widths of the
    /// actions after it: a rise that falls back to the held width within `ahead` is not a
    /// release, and the held width keeps being squeezed ([`PRY_LOOKAHEAD`]). With no `ahead`
    /// this is [`GripLatch::command`].
    pub fn command_ahead(&mut self, width: f64, ahead: &[f64]) -> f64 {
        let open = crate::embodiment::proprio::MAX_WIDTH as f64;
        let w = width.clamp(0.0, open);
        if self.opening {
            self.extreme = self.extreme.max(w);
            if w < self.extreme - GRIP_TURN {
                (self.opening, self.extreme) = (false, w);
            }
        } else {
            self.extreme = self.extreme.min(w);
            if w > self.extreme + GRIP_TURN {
                let held = self.extreme;
                if ahead
                    .iter()
                    .any(|&a| a.clamp(0.0, open) <= held + GRIP_TURN)
                {
                    return grip_command(held);
                }
                (self.opening, self.extreme) = (true, w);
            }
        }
        if self.opening { w } else { grip_command(w) }
    }
}

/// The Cartesian target of a single action (a proprio vector), with no history: its gripper
/// command is [`grip_command`]'s, i.e. that of a fresh [`GripLatch`].
pub fn action_target(a: &crate::embodiment::Proprio) -> CartesianTarget {
    action_target_latched(a, &mut GripLatch::new())
}

/// The Cartesian target of the next action of a sequence, its gripper command from `latch`.
pub fn action_target_latched(
    a: &crate::embodiment::Proprio,
    latch: &mut GripLatch,
) -> CartesianTarget {
    action_target_ahead(a, latch, &[])
}

/// The [`PRY_LOOKAHEAD`] widths that follow action `t` of a replayed sequence (fewer at its
/// end, none past it).
pub fn widths_ahead(widths: &[f64], t: usize) -> &[f64] {
    let ahead = widths.get(t + 1..).unwrap_or_default();
    &ahead[..ahead.len().min(PRY_LOOKAHEAD)]
}

/// [`action_target_latched`] with the widths of the actions that follow `a`
/// ([`GripLatch::command_ahead`]).
fn action_target_ahead(
    a: &crate::embodiment::Proprio,
    latch: &mut GripLatch,
    ahead: &[f64],
) -> CartesianTarget {
    CartesianTarget {
        tcp: Isometry3::from_parts(
            a.position().cast::<f64>().into(),
            a.rotation().cast::<f64>(),
        ),
        width: latch.command_ahead(a.width as f64, ahead),
    }
}

/// A recording's actions: the action at step t is the proprio observed at t + 1.
pub fn recorded_actions(rec: &Recording) -> Vec<Proprio> {
    rec.observations.iter().skip(1).map(|o| o.proprio).collect()
}

/// Replay a recording's actions on the Panda from its recorded start state.
pub fn replay_on_panda(task: &dyn Task, model: Arc<PandaModel>, rec: &Recording) -> ReplayOutcome {
    let actions = recorded_actions(rec);
    replay_actions(task, model, &rec.start, &actions)
}

/// Why a stored episode cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("episode {index} (seed {seed}): {problem}")]
    Episode {
        index: usize,
        seed: u64,
        problem: String,
    },
}

/// Replay a stored episode (its `start` label and its actions).
pub fn replay_episode(
    task: &dyn Task,
    model: Arc<PandaModel>,
    index: usize,
    ep: &Episode,
) -> Result<ReplayOutcome, ReplayError> {
    let bad = |problem: String| ReplayError::Episode {
        index,
        seed: ep.meta.seed,
        problem,
    };
    if ep.meta.task != task.name() {
        return Err(bad(format!(
            "is a {} episode, not {}",
            ep.meta.task,
            task.name()
        )));
    }
    let start: StartState = ep
        .meta
        .extra
        .get("start")
        .cloned()
        .ok_or_else(|| bad("has no `start` label: it was not written by `xdiff generate`".into()))
        .and_then(|v| {
            serde_json::from_value(v).map_err(|e| bad(format!("bad `start` label: {e}")))
        })?;
    task.scene()
        .check_start(&start)
        .map_err(|p| bad(format!("`start` label {p}")))?;
    let actions = ep
        .steps
        .iter()
        .enumerate()
        .map(|(t, s)| {
            Proprio::from_slice(&s.action)
                .ok_or_else(|| bad(format!("step {t}: non-finite action")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(replay_actions(task, model, &start, &actions))
}

/// The Cartesian targets a replay commands: one per action, then `settle` more that hold the
/// last, the gripper's from one [`GripLatch`] that sees the next [`PRY_LOOKAHEAD`] widths.
pub fn replay_targets(
    actions: &[Proprio],
    settle: usize,
) -> impl Iterator<Item = CartesianTarget> + '_ {
    let widths: Vec<f64> = actions.iter().map(|a| a.width as f64).collect();
    let mut latch = GripLatch::new();
    let last = actions.last().copied();
    actions
        .iter()
        .copied()
        .chain(std::iter::repeat_n(last, settle).flatten())
        .enumerate()
        .map(move |(t, a)| action_target_ahead(&a, &mut latch, widths_ahead(&widths, t)))
}

/// The jaw command of every action of a recorded sequence, as its replay sends it
/// ([`replay_targets`]): the training targets of a [`crate::diffusion::GripAction::Command`]
/// policy.
pub fn grip_commands(actions: &[Proprio]) -> Vec<f64> {
    replay_targets(actions, 0).map(|t| t.width).collect()
}

/// The Cartesian target of an action whose width is a jaw command
/// ([`crate::diffusion::GripAction::Command`]), clamped to the jaw's stroke.
pub fn action_target_commanded(a: &Proprio) -> CartesianTarget {
    let open = crate::embodiment::proprio::MAX_WIDTH as f64;
    CartesianTarget {
        tcp: Isometry3::from_parts(
            a.position().cast::<f64>().into(),
            a.rotation().cast::<f64>(),
        ),
        width: (a.width as f64).clamp(0.0, open),
    }
}

/// Execute `actions` (one per 10 Hz step) on the Panda from `start`, then hold the last one
/// for [`SETTLE_S`], and judge the task.
pub fn replay_actions(
    task: &dyn Task,
    model: Arc<PandaModel>,
    start: &StartState,
    actions: &[Proprio],
) -> ReplayOutcome {
    let mut scene = PandaScene::new(task, model, start);
    let (mut unreachable, mut collision, mut limited, mut max_err) = (0, 0, 0, 0.0f64);
    let mut closed_on_nothing = false;
    let settle = (SETTLE_S * crate::rollout::CONTROL_HZ) as usize;
    let mut prev = scene.panda.tcp_pose(&scene.sim).translation.vector;
    let mut peak = 0.0f64;
    for target in replay_targets(actions, settle) {
        let flags = scene.act(target);
        unreachable += flags.unreachable as usize;
        limited += flags.velocity_limited as usize;
        max_err = max_err.max(flags.max_pos_error);
        collision += robot_collides(&scene) as usize;
        let p = scene.panda.tcp_pose(&scene.sim).translation.vector;
        peak = peak.max((p - prev).norm() * crate::rollout::CONTROL_HZ);
        prev = p;
        closed_on_nothing |= target.width < 0.02 && scene.panda.width(&scene.sim) < 0.003;
    }
    // A replay whose targets the arm could not reach did not execute the demo, whatever the
    // scene ends in: with a firm grip, the Panda's flailing attempt at a human side grasp of
    // the egg (81 unreachable steps) once still left the egg on the plate.
    let success = task.success(&scene.sim, &scene.inst);
    let feasible = success && unreachable == 0;
    let failure = if feasible {
        None
    } else if unreachable > 0 {
        Some(ReplayFailure::Unreachable)
    } else if collision > 0 {
        Some(ReplayFailure::Collision)
    } else if limited > 0 && max_err > 0.02 {
        Some(ReplayFailure::VelocityLag)
    } else if closed_on_nothing {
        Some(ReplayFailure::GraspLost)
    } else {
        Some(ReplayFailure::TaskFailed)
    };
    ReplayOutcome {
        feasible,
        failure,
        unreachable_steps: unreachable,
        collision_steps: collision,
        velocity_limited_steps: limited,
        max_tracking_error_m: max_err,
        peak_tcp_speed: peak,
    }
}

/// Contact points farther apart than this (m) are not a collision. rapier's narrow phase keeps
/// speculative contacts out to its prediction distance and flags them active: the robot
/// expert's own serve-egg grasp, whose palm clears the egg by 3.4 mm, showed "active" palm–egg
/// contacts 11 mm apart with zero impulse, so every serve-egg replay failed as a collision.
const COLLISION_DIST: f32 = 0.001;

/// Whether any Panda collider other than the fingers touches something outside the robot.
fn robot_collides(scene: &PandaScene) -> bool {
    let w = &scene.sim.world;
    let fingers = scene.panda.finger_bodies();
    let is_robot = |c| scene.panda.owns(&scene.sim, c);
    let is_finger = |c: rapier3d::prelude::ColliderHandle| {
        w.colliders[c]
            .parent()
            .is_some_and(|b| fingers.contains(&b))
    };
    w.narrow_phase.contact_pairs().any(|p| {
        let (a, b) = (p.collider1, p.collider2);
        let touching = p
            .manifolds()
            .iter()
            .any(|m| m.points.iter().any(|q| q.dist < COLLISION_DIST));
        p.has_any_active_contact()
            && touching
            && is_robot(a) != is_robot(b)
            && !(is_finger(a) || is_finger(b))
    })
}
