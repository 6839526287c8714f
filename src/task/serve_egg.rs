//! Serve Egg: pick an egg lying on the table top-down and set it on a plate.

use super::scene::{Geometry, Scene, SceneError};
use super::{HumanPlan, SceneInstance, Task, contact, object_pose, phase};
use crate::embodiment::hand::{HandSpec, Synergy};
use crate::expert::Waypoint;
use crate::expert::human::{
    HumanWaypoint, PINCH_TIP_MARGIN, half_turned, narrow_releases, takes_variant,
};
use crate::expert::moves::{nearest_grasp_yaw, top_down_at_yaw};
use crate::expert::tabletop::{PickPlace, PickPlaceSpeeds, pace};
use crate::sim::Sim;
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::RngExt;
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    tolerance: f64,
    max_speed: f64,
    grasp_above_centre: f64,
    release_gap: f64,
    jitter: f64,
    yaw_jitter_deg: f64,
    speed_jitter: f64,
    side_squeeze: f64,
    speeds: PickPlaceSpeeds,
}

pub struct ServeEgg {
    scene: Scene,
    p: Params,
    egg_radius: f64,
    /// Height of the plate's top face above its origin (m).
    plate_top: f64,
}

impl ServeEgg {
    pub fn new(scene: Scene, file: &str) -> Result<Self, SceneError> {
        let p: Params = scene.task_params(file)?;
        let bad = |field: &str, problem: &str| SceneError::Invalid {
            file: file.into(),
            field: field.into(),
            problem: problem.into(),
        };
        let egg = scene.object("egg", file, "serve-egg needs an egg")?;
        let egg_radius = match egg.shapes[0].geometry {
            Geometry::Capsule { radius, .. } => radius,
            _ => return Err(bad("objects.egg.shapes[0]", "must be a capsule")),
        };
        let plate = scene.object("plate", file, "serve-egg needs a plate")?;
        let plate_top = match plate.shapes[0].geometry {
            Geometry::Cylinder { half_height, .. } => plate.shapes[0].pose.pos[2] + half_height,
            _ => return Err(bad("objects.plate.shapes[0]", "must be a cylinder")),
        };
        for (field, v) in [
            ("task.tolerance", p.tolerance),
            ("task.max_speed", p.max_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, "must be > 0"));
            }
        }
        if !(0.0..=1.0).contains(&p.side_squeeze) {
            return Err(bad(
                "task.side_squeeze",
                &format!("{} is not a closure in [0, 1]", p.side_squeeze),
            ));
        }
        p.speeds
            .check()
            .map_err(|(f, problem)| bad(&format!("task.speeds.{f}"), problem))?;
        Ok(Self {
            scene,
            p,
            egg_radius,
            plate_top,
        })
    }

    /// The expert's pick-and-place from this start, with operator noise from `rng`: the plan a
    /// human variant can start from (it may swap the grasp for a side grasp).
    pub fn pick_place(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> PickPlace {
        let p = &self.p;
        let egg = &inst.start.objects["egg"];
        let plate = &inst.start.objects["plate"];
        let jitter = |rng: &mut dyn rand::Rng| {
            Vector3::new(
                rng.random_range(-p.jitter..=p.jitter),
                rng.random_range(-p.jitter..=p.jitter),
                0.0,
            )
        };
        let dyaw = rng
            .random_range(-p.yaw_jitter_deg..=p.yaw_jitter_deg)
            .to_radians();
        // The jaw closes across the egg's waist: fingers open perpendicular to its heading.
        let yaw = nearest_grasp_yaw(egg.rpy[2] + dyaw);
        let grasp_at = Vector3::from(egg.pos) + Vector3::z() * p.grasp_above_centre + jitter(rng);
        let place_at = Vector3::new(plate.pos[0], plate.pos[1], 0.0)
            + Vector3::z()
                * (plate.pos[2]
                    + self.plate_top
                    + self.egg_radius
                    + p.grasp_above_centre
                    + p.release_gap)
            + jitter(rng);
        let speeds = p.speeds.scaled(pace(rng, p.speed_jitter));
        PickPlace {
            grasp: top_down_at_yaw(grasp_at, yaw),
            place: top_down_at_yaw(place_at, yaw),
            speeds,
        }
    }
}

impl Task for ServeEgg {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The egg rests on the plate near its centre: it touches the plate and nothing else (neither the table nor a finger), has
    /// come to rest, and its centre is within `tolerance` of the plate's axis.
    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        let (egg, plate) = (inst.body("egg"), inst.body("plate"));
        let e = object_pose(sim, inst, "egg").translation.vector;
        let c = object_pose(sim, inst, "plate").translation.vector;
        let off = Vector3::new(e.x - c.x, e.y - c.y, 0.0).norm();
        let v = sim.world.bodies[egg].linvel();
        let speed = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt() as f64;
        off <= self.p.tolerance
            && speed <= self.p.max_speed
            && contact::resting_only_on(sim, egg, plate)
    }

    fn policy_view(&self) -> super::PolicyView {
        super::PolicyView::pick(super::KeypointView::FromGrasp)
    }

    fn phases(&self) -> &'static phase::Phases {
        &phase::PICK
    }

    /// At the goal: over the plate within `tolerance`, touching it.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress {
        let (touched, raised) = phase::touched_raised(sim, inst, "egg");
        let flat = |v: Vector3<f64>| Vector3::new(v.x, v.y, 0.0);
        let e = flat(object_pose(sim, inst, "egg").translation.vector);
        let c = flat(object_pose(sim, inst, "plate").translation.vector);
        let from = flat(Vector3::from(inst.start.objects["egg"].pos));
        phase::pick_progress(phase::PickSignals {
            touched,
            raised,
            carried: phase::halfway(from, e, c),
            at_goal: (e - c).norm() <= self.p.tolerance
                && contact::touching(sim, inst.body("egg"), inst.body("plate")),
            upset: phase::fallen(sim, inst, "egg"),
        })
    }

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint> {
        self.pick_place(inst, rng).waypoints()
    }

    /// With probability `gap.grasp.side_share` the human side-grasps the egg: a pinch turned
    /// on its side, palm vertical, the hand coming in horizontally along the egg's axis with
    /// thumb and index across its waist, and it carries and sets the egg down that way. The
    /// retargeted grasp frame then has a horizontal approach axis at the egg's height, which a
    /// Panda can only follow with its hand on its side at table height (collisions, joint
    /// limits). The side pinch squeezes only the scene's `side_squeeze` past where its fingers
    /// meet the egg (curling on rolls the near-round egg out), and, a fingertip hold being
    /// precarious, the hand lifts and carries that egg with care: as close work, at the
    /// square root of the gap's speed ratio. Otherwise the human pinches from above like the
    /// robot.
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        let (inst, gap, rng, plan) = h.parts();
        if !takes_variant(gap, rng) {
            // A pinch across the egg's waist works either way round, so the gap's wrist
            // rotation shows as a hand turned by a half turn (thumb on the far side) in a
            // share `wrist_offset_deg / 180°` of the serves, not as a roll that would pinch
            // the egg along its length. The Panda then needs joint 7 near or past its limits.
            let plan = half_turned(plan, gap, rng);
            return settle(plan, gap);
        }
        let pp = self.pick_place(inst, rng);
        let s = pp.speeds;
        let egg = &inst.start.objects["egg"];
        // Thumb side down (x_g = −z), so the palm stays above the table; the jaw line across
        // the waist, flipped so that the hand comes from the robot's side of the egg.
        let mut y = pp.grasp.rotation * Vector3::y();
        y.z = 0.0;
        let mut y = y.normalize();
        let radial = Vector3::new(egg.pos[0], egg.pos[1], 0.0).normalize();
        let x = -Vector3::z();
        if x.cross(&y).dot(&radial) < 0.0 {
            y = -y;
        }
        let z = x.cross(&y);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, y, z]),
        ));
        // The grasp point at the egg's centre height, plus a little air under the thumb.
        let lift = Vector3::z() * SIDE_GRASP_LIFT;
        let mut at = pp.grasp.translation.vector;
        at.z = egg.pos[2];
        let at = at + lift;
        let mut place = pp.place.translation.vector;
        place.z += egg.pos[2] - pp.grasp.translation.vector.z + SIDE_GRASP_LIFT;
        let (at, place) = (at + z * SIDE_GRASP_REACH, place + z * SIDE_GRASP_REACH);
        let pose = |p: Vector3<f64>| Isometry3::from_parts(p.into(), rot);
        let hover = |p: Vector3<f64>| Vector3::new(p.x, p.y, s.hover);
        let back = |p: Vector3<f64>| p - z * SIDE_GRASP_BACK;
        let wp = |p, closure, peak_speed, min_duration, dwell, contact| HumanWaypoint {
            grasp: pose(p),
            synergy: Synergy::Pinch,
            closure,
            width: None,
            peak_speed,
            min_duration,
            dwell,
            rollable: false,
            contact,
            squeeze: self.p.side_squeeze,
        };
        let side = vec![
            wp(hover(back(at)), 0.0, s.travel, 0.8, 0.0, false),
            wp(back(at), 0.0, s.vertical, 0.0, 0.0, true),
            wp(at, 0.0, s.vertical, 0.0, 0.2, true),
            wp(at, 1.0, s.vertical, 0.8, 0.3, true),
            // Lifted and carried with care (see above).
            wp(hover(at), 1.0, s.vertical, 0.0, 0.0, true),
            wp(hover(place), 1.0, s.carry, 0.6, 0.0, true),
            wp(place, 1.0, s.vertical, 0.0, 0.2, true),
            wp(place, 0.0, s.vertical, 0.8, 0.2, true),
            // Up off the egg first: backing out along the approach drags it with the fingers.
            wp(
                place + Vector3::z() * SIDE_LIFT_OFF,
                0.0,
                s.vertical,
                0.0,
                0.0,
                true,
            ),
            wp(hover(back(place)), 0.0, s.vertical, 0.0, 0.0, false),
        ];
        let width = 2.0 * self.egg_radius + PINCH_TIP_MARGIN;
        settle(narrow_releases(&HandSpec::default(), side, width), gap)
    }
}

/// With tremor, end the plan with the hand held still above the plate while the egg settles:
/// a shaky release can leave it rocking, and a person waits to see it rest. Without tremor the
/// plan ends where the robot's does, so that at g = 0 the demo's length gives nothing away.
fn settle(mut plan: Vec<HumanWaypoint>, gap: &crate::embodiment::gap::Gap) -> Vec<HumanWaypoint> {
    if gap.style.tremor_mm > 0.0
        && let Some(last) = plan.last_mut()
    {
        last.dwell = last.dwell.max(SETTLE_DWELL);
    }
    plan
}

/// Seconds the hand waits at the end of a serve (see [`settle`]).
const SETTLE_DWELL: f64 = 0.8;

/// Height of a side grasp's grasp point above the egg's centre (m): air under the thumb.
const SIDE_GRASP_LIFT: f64 = 0.004;
/// How far past the egg's centre a side grasp's grasp point (the pads' midpoint) reaches
/// along the approach (m), which runs along the egg's axis. The pinch pivots the egg about the
/// line between the pads (point contacts resist no torque about it), so off the balance point
/// the egg swings to hang on end, lands standing and topples off the plate's centre. The
/// measured balance lies a few mm past the centre (docs/experiments/instrument.md, "Session 20").
const SIDE_GRASP_REACH: f64 = 0.006;
/// How far a side grasp rises off the placed egg before it backs away (m).
const SIDE_LIFT_OFF: f64 = 0.05;
/// How far back along the approach a side grasp starts and ends (m).
const SIDE_GRASP_BACK: f64 = 0.08;
