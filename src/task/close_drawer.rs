//! Close Drawer: push an open drawer shut with the closed fingertips.

use super::scene::{Scene, SceneError, iso};
use super::{HumanPlan, SceneInstance, Task, object_pose, phase};
use crate::embodiment::hand::HandSpec;
use crate::expert::Waypoint;
use crate::expert::human::{HumanWaypoint, flat_hand_move, takes_variant, unrolled};
use crate::expert::tabletop::{FINGER_HALF_DEPTH, Push, PushTiming, pace};
use crate::sim::Sim;
use nalgebra::{Point3, Vector3};
use rand::RngExt;
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    joint: String,
    tolerance: f64,
    push_point: [f64; 3],
    standoff: f64,
    overshoot: f64,
    jitter: f64,
    speed_jitter: f64,
    push: PushTiming,
}

/// How far the drawer must have closed to count as pushed (m).
const PUSHED: f64 = 0.01;

pub struct CloseDrawer {
    scene: Scene,
    p: Params,
    /// Names of the joint's parent (the cabinet) and child (the drawer).
    parent: String,
    child: String,
    /// Opening direction in the parent frame (unit).
    axis: Vector3<f64>,
    /// The child's closed position in the parent frame.
    closed: Vector3<f64>,
}

impl CloseDrawer {
    pub fn new(scene: Scene, file: &str) -> Result<Self, SceneError> {
        let p: Params = scene.task_params(file)?;
        let j = scene
            .joints
            .iter()
            .find(|j| j.name == p.joint)
            .ok_or_else(|| SceneError::Invalid {
                file: file.into(),
                field: "task.joint".into(),
                problem: format!("no [[joints]] entry named {:?}", p.joint),
            })?;
        if !(p.tolerance.is_finite() && p.tolerance > 0.0) {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "task.tolerance".into(),
                problem: "must be > 0 m".into(),
            });
        }
        p.push.check().map_err(|(f, problem)| SceneError::Invalid {
            file: file.into(),
            field: format!("task.push.{f}"),
            problem: problem.into(),
        })?;
        let why = "close-drawer's joint names it";
        let parent = scene.object(&j.parent, file, why)?;
        let child = scene.object(&j.child, file, why)?;
        let closed = (iso(&parent.start).inverse() * iso(&child.start))
            .translation
            .vector;
        Ok(Self {
            axis: Vector3::from(j.axis).normalize(),
            parent: j.parent.clone(),
            child: j.child.clone(),
            closed,
            scene,
            p,
        })
    }

    /// How far the drawer is open (m) along its slide.
    pub fn opening(&self, sim: &Sim, inst: &SceneInstance) -> f64 {
        let parent = object_pose(sim, inst, &self.parent);
        let child = object_pose(sim, inst, &self.child).translation.vector;
        (parent.inverse() * Point3::from(child) - Point3::from(self.closed)).dot(&self.axis)
    }

    /// The expert's push from this start, with operator noise from `rng`: the plan a human
    /// variant can start from.
    pub fn push(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Push {
        let p = &self.p;
        let parent = iso(&inst.start.objects[&self.parent]);
        // The start pose of a jointed child is its closed pose; the joint opens it at build.
        let closed_child = iso(&inst.start.objects[&self.child]);
        let opening = inst.start.joints[&p.joint];
        let open_dir = parent.rotation * self.axis;
        let dir = Vector3::new(-open_dir.x, -open_dir.y, 0.0).normalize();
        let across = Vector3::new(-dir.y, dir.x, 0.0);
        let j = p.jitter;
        let noise = across * rng.random_range(-j..=j) + Vector3::z() * rng.random_range(-j..=j);
        let face_closed = (closed_child * Point3::from(Vector3::from(p.push_point))).coords + noise;
        let face_open = face_closed + open_dir * opening;
        let timing = p.push.scaled(pace(rng, p.speed_jitter));
        Push {
            from: face_open - dir * (FINGER_HALF_DEPTH + p.standoff),
            to: face_closed - dir * (FINGER_HALF_DEPTH - p.overshoot),
            timing,
        }
    }
}

impl Task for CloseDrawer {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The drawer is shut to within `tolerance` of its closed stop.
    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        self.opening(sim, inst) <= self.p.tolerance
    }

    fn phases(&self) -> &'static phase::Phases {
        &phase::PUSH
    }

    /// Pushing once the drawer has closed by `PUSHED` from its start opening.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress {
        let opening = self.opening(sim, inst);
        let phase = if opening <= self.p.tolerance {
            2
        } else {
            usize::from(opening < inst.start.joints[&self.p.joint] - PUSHED)
        };
        phase::Progress {
            phase,
            ..Default::default()
        }
    }

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint> {
        self.push(inst, rng).waypoints()
    }

    /// Closing a drawer is the paper's easy gap. With probability `gap.grasp.side_share` the
    /// human shuts it with a flat hand: palm vertical on the drawer front, fingers across it.
    /// The retargeted grasp frame then points its approach axis horizontally into the drawer
    /// and sits at the thumb–index midpoint, above and behind the palm's contact; a Panda that
    /// replays it pushes with its fingers pointing into the front, which often still works.
    /// Otherwise the human pushes with pinched fingertips like the robot; that push keeps
    /// `contact = false`, so the gap's speed ratio applies in full (a quick shove). The gap's
    /// wrist roll does not apply: a person keeps the closed tips square to the front, and a
    /// rolled pinch caught it on the back-off and dragged the drawer open again.
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        let (inst, gap, rng, plan) = h.parts();
        if !takes_variant(gap, rng) {
            return unrolled(plan);
        }
        let spec = HandSpec::default();
        let push = self.push(inst, rng);
        let dir = push.direction();
        let t = push.timing;
        // Where the robot's finger faces would be: short of the open front, past the closed one.
        let face = |tcp: Vector3<f64>| {
            let c = tcp + dir * FINGER_HALF_DEPTH;
            Vector3::new(c.x, c.y, 0.0)
        };
        let (c0, c1) = (face(push.from), face(push.to));
        let back = c1 - dir * t.back_off;
        // High enough that the palm's lower edge clears the cabinet top by 5 cm.
        let up = FLAT_CLEAR_TOP - FLAT_PALM_EDGE;
        let wp = |c: Vector3<f64>, up: f64, speed, dwell, contact| {
            flat_hand_move(&spec, c, dir, FLAT_PALM_EDGE + up, speed, dwell, contact)
        };
        // The first and last waypoints repeat their neighbours: the gap's reach knob moves only
        // those two out and up, and a flat hand must then come down to the drawer front from
        // straight above it, not slant through the cabinet.
        vec![
            wp(c0, up, t.travel, 0.0, false),
            wp(c0, up, t.travel, 0.0, false),
            wp(c0, 0.0, t.vertical, 0.1, false),
            wp(c1, 0.0, t.speed, t.hold, true),
            wp(back, 0.0, t.vertical, 0.0, true),
            wp(back, up, t.vertical, 0.0, false),
            wp(back, up, t.vertical, 0.0, false),
        ]
    }
}

/// Height of the flat hand's ulnar edge above the table (m) in a flat-hand close: the palm
/// (8.5 cm broad) then covers 3–11.5 cm of the 13.8 cm drawer front, below the cabinet top.
const FLAT_PALM_EDGE: f64 = 0.03;
/// Height of the flat hand's lower edge in its approach and retreat (m): 5 cm over the
/// cabinet's 14 cm top.
const FLAT_CLEAR_TOP: f64 = 0.19;
