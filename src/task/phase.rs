//! Where a rollout stopped making progress, and why it failed.
//!
//! Each task names its phases ([`Phases`]) and reads, from the sim state after every control
//! step, which phase it is in now and whether its object is held or upset ([`Progress`]). A
//! [`Tracker`] folds those readings over a rollout; for a failed rollout it gives the furthest
//! phase reached, the step at which it was first reached, and one [`Cause`] from a taxonomy
//! shared by all tasks, so that breakdowns add up across tasks and methods.

use super::{SceneInstance, object_pose, support};
use crate::sim::Sim;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// How far above its start an object must be to count as raised (m): clear of resting
/// contact and of a push's nudges.
const RAISE: f64 = 0.01;
/// How far below its start an object must be to count as off the table (m).
const FALLEN: f64 = 0.03;

/// A task's phases in order, and the two that the causes are read against.
#[derive(Clone, Copy, Debug)]
pub struct Phases {
    pub names: &'static [&'static str],
    /// The first phase in which the object is under control (lifted, or moving under a push):
    /// a rollout that never got here missed it.
    pub engaged: usize,
    /// The first phase in which the object is where it must end up.
    pub goal: usize,
}

/// Pick-and-place tasks: the object is touched, raised, carried to its goal, set down there
/// and let go of.
pub const PICK: Phases = Phases {
    names: &["approach", "grasp", "lift", "carry", "place", "release"],
    engaged: 2,
    goal: 4,
};

/// Push tasks: the fingers reach the object, move it, and it ends on target.
pub const PUSH: Phases = Phases {
    names: &["reach", "push", "on-target"],
    engaged: 1,
    goal: 2,
};

/// One reading of the sim state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Progress {
    /// Index into the task's [`Phases::names`].
    pub phase: usize,
    /// The object is held off its support by the gripper.
    pub held: bool,
    /// The object is knocked over or off the table: no later phase can fix that.
    pub upset: bool,
}

/// What a pick task's object is doing now; [`pick_progress`] turns it into a [`Progress`].
#[derive(Clone, Copy, Debug, Default)]
pub struct PickSignals {
    /// The gripper touches the object.
    pub touched: bool,
    /// The object is raised above where it started.
    pub raised: bool,
    /// The object has been carried (or turned) most of the way to its goal.
    pub carried: bool,
    /// The object is where it must end up (it may still be held).
    pub at_goal: bool,
    pub upset: bool,
}

/// The [`PICK`] phase of a pick task's signals: the furthest phase whose condition holds now.
pub fn pick_progress(s: PickSignals) -> Progress {
    let phase = match () {
        _ if s.at_goal && !s.touched => 5,
        _ if s.at_goal => 4,
        _ if s.touched && s.raised && s.carried => 3,
        _ if s.raised && s.touched => 2,
        _ if s.touched => 1,
        _ => 0,
    };
    Progress {
        phase,
        held: s.touched && s.raised,
        upset: s.upset,
    }
}

/// Whether the gripper touches object `name`, and whether it is raised above its start.
pub fn touched_raised(sim: &Sim, inst: &SceneInstance, name: &str) -> (bool, bool) {
    let z = object_pose(sim, inst, name).translation.z;
    (
        support::touches_embodiment(sim, inst, name),
        z > inst.start.objects[name].pos[2] + RAISE,
    )
}

/// Whether object `name` has fallen off the table.
pub fn fallen(sim: &Sim, inst: &SceneInstance, name: &str) -> bool {
    object_pose(sim, inst, name).translation.z < inst.start.objects[name].pos[2] - FALLEN
}

/// Whether `now` has covered at least half of the way from `from` to `goal`.
pub fn halfway(from: Vector3<f64>, now: Vector3<f64>, goal: Vector3<f64>) -> bool {
    (now - goal).norm() <= 0.5 * (from - goal).norm()
}

/// Why a rollout failed. Read in this order: the first that applies names the failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cause {
    /// The policy produced a non-finite action, which was never sent to the arm.
    NonFiniteAction,
    /// The object was knocked over or off the table before it was ever held.
    KnockedOver,
    /// The object was held, then lost (let fall, or fallen over) before it ever reached its
    /// goal.
    Dropped,
    /// The object was never brought under control (never lifted, never moved).
    Missed,
    /// The object ends at its goal but the task is not done (still held, or not at rest).
    NotReleased,
    /// The object is still held at the time limit, short of its goal.
    TimedOut,
    /// The object was moved (or reached its goal once) but ends off its goal, not held.
    OffTarget,
}

impl Cause {
    pub fn name(self) -> &'static str {
        match self {
            Cause::NonFiniteAction => "non-finite-action",
            Cause::KnockedOver => "knocked-over",
            Cause::Dropped => "dropped",
            Cause::Missed => "missed",
            Cause::NotReleased => "not-released",
            Cause::TimedOut => "timed-out",
            Cause::OffTarget => "off-target",
        }
    }
}

/// A failed rollout: where it stopped making progress, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Failure {
    /// The furthest phase reached.
    pub phase: String,
    pub cause: Cause,
    /// The control step at which that phase was first reached (0 = never left the first).
    pub stalled_at: usize,
}

/// How many failed rollouts stopped in one phase for one cause.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailureCount {
    pub phase: String,
    pub cause: Cause,
    pub count: usize,
}

/// Failures counted by (phase in task order, cause); `None`s (successes) are skipped.
pub fn breakdown(phases: &Phases, failures: &[Option<Failure>]) -> Vec<FailureCount> {
    counted(
        phases,
        failures
            .iter()
            .flatten()
            .map(|f| (f.phase.as_str(), f.cause, 1)),
    )
}

/// Breakdowns of several runs of one task (training seeds) added up.
pub fn pooled<'a>(
    phases: &Phases,
    parts: impl IntoIterator<Item = &'a [FailureCount]>,
) -> Vec<FailureCount> {
    counted(
        phases,
        parts
            .into_iter()
            .flatten()
            .map(|c| (c.phase.as_str(), c.cause, c.count)),
    )
}

fn counted<'a>(
    phases: &Phases,
    counts: impl Iterator<Item = (&'a str, Cause, usize)>,
) -> Vec<FailureCount> {
    let rank = |p: &str| phases.names.iter().position(|n| *n == p);
    let mut keyed = std::collections::BTreeMap::new();
    for (phase, cause, n) in counts {
        *keyed.entry((rank(phase), cause)).or_insert(0) += n;
    }
    keyed
        .into_iter()
        .map(|((rank, cause), count)| FailureCount {
            phase: rank.map_or("?", |r| phases.names[r]).to_string(),
            cause,
            count,
        })
        .collect()
}

/// A breakdown in one line, e.g. `grasp missed 3 · carry dropped 2`; `none` when empty.
pub fn describe(counts: &[FailureCount]) -> String {
    if counts.is_empty() {
        return "none".into();
    }
    counts
        .iter()
        .map(|c| format!("{} {} {}", c.phase, c.cause.name(), c.count))
        .collect::<Vec<_>>()
        .join(" · ")
}

/// A rollout's readings folded step by step.
#[derive(Clone, Debug, Default)]
pub struct Tracker {
    furthest: usize,
    furthest_step: usize,
    ever_held: bool,
    /// Upset before it was ever held: knocked over, not dropped.
    knocked: bool,
    last: Progress,
}

impl Tracker {
    /// Fold in the reading after control step `step` (1-based).
    pub fn update(&mut self, step: usize, p: Progress) {
        if p.phase > self.furthest {
            (self.furthest, self.furthest_step) = (p.phase, step);
        }
        self.knocked |= p.upset && !self.ever_held;
        self.ever_held |= p.held;
        self.last = p;
    }

    /// `None` for a success; else the furthest phase and the first cause that applies.
    pub fn failure(&self, phases: &Phases, success: bool, non_finite: bool) -> Option<Failure> {
        if success {
            return None;
        }
        let last = self.last;
        let cause = match () {
            _ if non_finite => Cause::NonFiniteAction,
            _ if self.knocked => Cause::KnockedOver,
            _ if self.ever_held && !last.held && self.furthest < phases.goal => Cause::Dropped,
            _ if self.furthest < phases.engaged => Cause::Missed,
            _ if last.phase >= phases.goal => Cause::NotReleased,
            _ if last.held => Cause::TimedOut,
            _ => Cause::OffTarget,
        };
        let phase = phases.names.get(self.furthest).copied().unwrap_or("?");
        Some(Failure {
            phase: phase.to_string(),
            cause,
            stalled_at: self.furthest_step,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(phase: usize, held: bool) -> Progress {
        Progress {
            phase,
            held,
            upset: false,
        }
    }

    #[test]
    fn causes_follow_the_readings() {
        let run = |readings: &[Progress]| {
            let mut t = Tracker::default();
            for (i, p) in readings.iter().enumerate() {
                t.update(i + 1, *p);
            }
            t.failure(&PICK, false, false).map(|f| (f.phase, f.cause))
        };
        let f = |p: &str, c| Some((p.to_string(), c));
        assert_eq!(run(&[reading(0, false)]), f("approach", Cause::Missed));
        assert_eq!(
            run(&[reading(1, false), reading(0, false)]),
            f("grasp", Cause::Missed)
        );
        assert_eq!(
            run(&[reading(2, true), reading(3, true), reading(0, false)]),
            f("carry", Cause::Dropped)
        );
        assert_eq!(
            run(&[reading(2, true), reading(3, true)]),
            f("carry", Cause::TimedOut)
        );
        assert_eq!(
            run(&[reading(3, true), reading(4, true)]),
            f("place", Cause::NotReleased)
        );
        assert_eq!(
            run(&[reading(4, true), reading(5, false), reading(1, false)]),
            f("release", Cause::OffTarget)
        );
        let mut upset = reading(1, false);
        upset.upset = true;
        assert_eq!(
            run(&[upset, reading(1, false)]),
            f("grasp", Cause::KnockedOver)
        );
        let mut t = Tracker::default();
        t.update(1, reading(5, false));
        assert_eq!(t.failure(&PICK, true, false), None);
        assert_eq!(
            t.failure(&PICK, false, true).map(|f| f.cause),
            Some(Cause::NonFiniteAction)
        );
    }

    #[test]
    fn the_stall_step_is_when_the_furthest_phase_began() {
        let mut t = Tracker::default();
        for (step, phase) in [(1, 0), (2, 1), (3, 2), (4, 1), (5, 2)] {
            t.update(step, reading(phase, phase == 2));
        }
        assert_eq!(t.failure(&PICK, false, false).unwrap().stalled_at, 3);
    }

    #[test]
    fn pick_phases_read_in_order() {
        let s = |touched, raised, carried, at_goal| PickSignals {
            touched,
            raised,
            carried,
            at_goal,
            upset: false,
        };
        let phases: Vec<usize> = [
            s(false, false, false, false),
            s(true, false, false, false),
            s(true, true, false, false),
            s(true, true, true, false),
            s(true, true, true, true),
            s(false, false, true, true),
        ]
        .map(|x| pick_progress(x).phase)
        .to_vec();
        assert_eq!(phases, vec![0, 1, 2, 3, 4, 5]);
        // Raised but no longer touched (falling): not held, and not past lift.
        let p = pick_progress(s(false, true, false, false));
        assert!(!p.held && p.phase == 0);
    }

    #[test]
    fn breakdown_counts_in_phase_order() {
        let fail = |phase: &str, cause| {
            Some(Failure {
                phase: phase.into(),
                cause,
                stalled_at: 0,
            })
        };
        let b = breakdown(
            &PICK,
            &[
                fail("carry", Cause::Dropped),
                None,
                fail("grasp", Cause::Missed),
                fail("carry", Cause::Dropped),
            ],
        );
        let got: Vec<(&str, Cause, usize)> = b
            .iter()
            .map(|c| (c.phase.as_str(), c.cause, c.count))
            .collect();
        assert_eq!(
            got,
            vec![("grasp", Cause::Missed, 1), ("carry", Cause::Dropped, 2)]
        );
        let twice = pooled(&PICK, [b.as_slice(), b.as_slice()]);
        assert_eq!(twice.iter().map(|c| c.count).collect::<Vec<_>>(), [2, 4]);
    }
}
