//! Mug On Rack: hang a mug by its handle on a horizontal rack peg (precise insertion).
//!
//! Robot plan, in named phases: grasp the mug top-down across its flat walls and lift
//! ([`GraspMoves::grasp_and_lift`]); `carry` it, turning the handle to face the peg, to a pose
//! with the handle hole on the peg axis just before the tip; `insert` by sliding the hole
//! along the peg; `hang` by lowering the top bar onto the peg; release and rise.

use super::scene::{Scene, SceneError, iso};
use super::{HumanPlan, SceneInstance, Task, object_pose, phase, support};
use crate::expert::Waypoint;
use crate::expert::human::{HumanWaypoint, half_turned, mimic, takes_variant, unrolled};
use crate::expert::moves::{GraspMoves, jitter, nearest_grasp_yaw, top_down_at_yaw};
use crate::sim::{Sim, groups};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Rotation3};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    peg_from: [f64; 3],
    peg_to: [f64; 3],
    peg_radius: f64,
    hole_center: [f64; 3],
    hole_half: [f64; 2],
    handle_top: f64,
    grasp_height: f64,
    insert_clearance: f64,
    pre_insert: f64,
    hang_from_post: f64,
    hang_gap: f64,
    carry_speed: f64,
    insert_speed: f64,
    carry_time: f64,
    side_grasp_height: f64,
    side_grasp_tilt: f64,
    pinch_squeeze: f64,
    grasp: GraspMoves,
}

/// A mug on the table whose axis is further than 60° from vertical has been knocked over.
const TIPPED_COS: f64 = 0.5;

pub struct MugOnRack {
    scene: Scene,
    p: Params,
}

impl MugOnRack {
    pub fn new(scene: Scene, file: &str) -> Result<Self, SceneError> {
        let p: Params = scene.task_params(file)?;
        for (name, fixed) in [("mug", false), ("rack", true)] {
            if !scene
                .objects
                .iter()
                .any(|o| o.name == name && o.fixed == fixed)
            {
                return Err(SceneError::Invalid {
                    file: file.into(),
                    field: "objects".into(),
                    problem: format!(
                        "mug-on-rack needs a {} object {name:?}",
                        if fixed { "fixed" } else { "dynamic" }
                    ),
                });
            }
        }
        if (Vector3::from(p.peg_to) - Vector3::from(p.peg_from)).norm() < 1e-3 {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "task.peg_to".into(),
                problem: "the peg needs a length: peg_to must differ from peg_from".into(),
            });
        }
        if !(0.0..=1.0).contains(&p.pinch_squeeze) {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "task.pinch_squeeze".into(),
                problem: format!("{} is not a closure in [0, 1]", p.pinch_squeeze),
            });
        }
        Ok(Self { scene, p })
    }

    /// Whether the peg passes through the handle hole: the point of the peg axis nearest the
    /// hole centre lies inside the hole's cross-section and on the peg (not beyond its tip).
    pub fn handle_on_peg(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        let rack = object_pose(sim, inst, "rack");
        let mug = object_pose(sim, inst, "mug");
        let a = rack * Point3::from(self.p.peg_from);
        let b = rack * Point3::from(self.p.peg_to);
        let c = mug * Point3::from(self.p.hole_center);
        let ab = b - a;
        let s = (c - a).dot(&ab) / ab.norm_squared();
        if !(0.0..=1.0).contains(&s) {
            return false;
        }
        let local = mug.inverse() * (a + ab * s);
        let d = local - Point3::from(self.p.hole_center);
        d.y.abs() <= self.p.hole_half[0] && d.z.abs() <= self.p.hole_half[1]
    }
}

impl Task for MugOnRack {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Hanging: the handle around the peg, touching the rack, off the table, let go of.
    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        self.handle_on_peg(sim, inst)
            && support::touches_object(sim, inst, "mug", "rack")
            && !support::touches_group(sim, inst, "mug", groups::TABLE)
            && !support::touches_embodiment(sim, inst, "mug")
    }

    /// Keypoints in the world (the peg is fixed there) and from the grasp point (the handle
    /// must meet the peg), and chunks of 12 steps: the carry onto the peg and the hang are the
    /// longest committed moves of the five tasks, and re-planning every 8 steps dropped or
    /// stalled more mugs (docs/experiments/policy.md, "Session 12" and "Session 13").
    fn policy_view(&self) -> super::PolicyView {
        super::PolicyView {
            keypoints: super::KeypointView::Both,
            execute: Some(12),
        }
    }

    fn phases(&self) -> &'static phase::Phases {
        &phase::PICK
    }

    /// Carried: the handle hole halfway to the peg's tip; at the goal: on the peg. Upset: off
    /// the table, or tipped over on it.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress {
        let (touched, raised) = phase::touched_raised(sim, inst, "mug");
        let mug = object_pose(sim, inst, "mug");
        let hole = |m: &Isometry3<f64>| (m * Point3::from(self.p.hole_center)).coords;
        let tip = (object_pose(sim, inst, "rack") * Point3::from(self.p.peg_to)).coords;
        let tipped = (mug.rotation * Vector3::z()).z < TIPPED_COS
            && support::touches_group(sim, inst, "mug", groups::TABLE);
        phase::pick_progress(phase::PickSignals {
            touched,
            raised,
            carried: phase::halfway(hole(&iso(&inst.start.objects["mug"])), hole(&mug), tip),
            at_goal: self.handle_on_peg(sim, inst),
            upset: tipped || phase::fallen(sim, inst, "mug"),
        })
    }

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint> {
        let p = &self.p;
        let mug0 = iso(&inst.start.objects["mug"]);
        // Grasp: fingers across the mug's x walls, i.e. TCP y along mug x.
        let mug_yaw = (mug0.rotation * Vector3::x())
            .y
            .atan2((mug0.rotation * Vector3::x()).x);
        let at = (mug0 * Point3::new(0.0, 0.0, p.grasp_height)).coords;
        let mut noise = jitter(rng, p.grasp.jitter);
        noise.z = 0.0;
        let grasp = top_down_at_yaw(
            at + noise,
            nearest_grasp_yaw(mug_yaw + std::f64::consts::FRAC_PI_2),
        );
        self.plan_from_grasp(inst, &grasp)
    }

    /// Humans also take the mug from the side: with probability `gap.grasp.side_share` a pinch
    /// in a handshake posture (palm vertical, thumb side up) closes across the mug's x walls
    /// at `side_grasp_height`, the hand reaching down over the side opposite the handle,
    /// `side_grasp_tilt` below horizontal, and it carries, inserts and hangs the mug that way.
    /// For the Panda that grasp is its own top-down one tipped about the jaw line (33° from
    /// vertical at the scene's 1 rad), low on the mug, where its hand leans into the mug's
    /// wall and the table.
    /// The robot-like top-down pinch may instead be half-turned (thumb on the far side, past
    /// joint 7 for many starts; [`half_turned`]); a side pinch is not, because thumb side down
    /// it lost 22 of 24 mugs at g = 1. Either way the pinch squeezes only `pinch_squeeze` past
    /// where its fingers meet the walls ([`HumanWaypoint::squeeze`]).
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        let (inst, gap, rng, plan) = h.parts();
        let side = takes_variant(gap, rng);
        let plan = if side {
            unrolled(mimic(&self.plan_from_grasp(inst, &self.side_grasp(inst))))
        } else {
            half_turned(plan, gap, rng)
        };
        let squeeze = self.p.pinch_squeeze;
        plan.into_iter()
            .map(|w| HumanWaypoint { squeeze, ..w })
            .collect()
    }
}

impl MugOnRack {
    /// The side grasp of [`Task::human_variant`]: grasp frame x (the hand's thumb side) up, y
    /// along mug +x (the jaw line across the x walls), z (the approach) along mug +y, towards
    /// the handle. That is a handshake posture: palm vertical, fingers across the far wall.
    fn side_grasp(&self, inst: &SceneInstance) -> Isometry3<f64> {
        let mug0 = iso(&inst.start.objects["mug"]);
        let x = Vector3::z();
        let y = mug0.rotation * Vector3::x();
        let z = x.cross(&y);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, y, z]),
        ));
        // Tilt the approach downwards about the jaw line (see the scene's `side_grasp_tilt`).
        let rot =
            rot * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -self.p.side_grasp_tilt);
        let at = mug0 * Point3::new(0.0, 0.0, self.p.side_grasp_height);
        Isometry3::from_parts(Translation3::from(at.coords), rot)
    }

    /// The plan from a grasp of the mug at its start: grasp and lift, carry to the peg tip,
    /// insert, hang, release. The mug keeps its pose in the hand from the grasp on.
    fn plan_from_grasp(&self, inst: &SceneInstance, grasp: &Isometry3<f64>) -> Vec<Waypoint> {
        let p = &self.p;
        let g = &p.grasp;
        let grasp = *grasp;
        let mug0 = iso(&inst.start.objects["mug"]);
        let rack = iso(&inst.start.objects["rack"]);
        // The operator sees where the mug sits in the hand: keep that relation for the rest.
        let in_hand = mug0.inverse() * grasp;
        // Close work, where people steady and slow the hand: the descent onto the mug, the
        // close, the lift off the table, the slide onto the peg, the hang, the release and the
        // back-off from the rack. The mug is grasped 7 cm and hung 20 cm above the table, so
        // `mimic`'s height rule (below 5 cm) finds none of them.
        let mut plan = g.grasp_and_lift(&grasp);
        plan[1..].iter_mut().for_each(|w| w.close_work = true);

        // Mug poses with the hole centre on the peg axis, the hole's axis (mug x) along the peg
        // and the top bar `lift` above the peg top; `s` is the distance from the post face.
        let (from, to) = (
            rack * Point3::from(p.peg_from),
            rack * Point3::from(p.peg_to),
        );
        let along = (to - from).normalize();
        // Mug x runs along the peg towards the post, so mug +y (the handle) faces the peg
        // from the side where the mug then hangs.
        let mug_x = -along;
        let mug_rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), mug_x.y.atan2(mug_x.x));
        let hole_to_bar = p.handle_top - p.hole_center[2];
        let mug_at = |s: f64, lift: f64| -> Isometry3<f64> {
            let on_axis = from + along * s;
            let z = on_axis.z + p.peg_radius + lift - hole_to_bar;
            let centre = Point3::new(on_axis.x, on_axis.y, z);
            let origin = centre - mug_rot * Vector3::from(p.hole_center);
            Isometry3::from_parts(Translation3::from(origin.coords), mug_rot)
        };
        let tcp_for = |mug: Isometry3<f64>| mug * in_hand;
        let length = (to - from).norm();
        let pre = tcp_for(mug_at(length + p.pre_insert, p.insert_clearance));
        let inserted = tcp_for(mug_at(p.hang_from_post, p.insert_clearance));
        let hung = tcp_for(mug_at(p.hang_from_post, p.hang_gap));

        // Carry: up and over to the tip, turning the handle towards the peg on the way.
        plan.push(
            Waypoint::new(pre, 0.0, p.carry_speed)
                .min_duration(p.carry_time)
                .dwell(0.3),
        );
        // Insert: slide the handle loop over the peg, slowly.
        plan.push(
            Waypoint::new(inserted, 0.0, p.insert_speed)
                .dwell(0.2)
                .close_work(),
        );
        // Hang: lower the top bar onto the peg.
        plan.push(Waypoint::new(hung, 0.0, 0.05).dwell(0.2).close_work());
        // Release, back off and rise; the mug swings under the peg and settles.
        let mut out = g.release_and_retreat(&hung, 0.08, 0.0);
        if let Some((rise, close)) = out.split_last_mut() {
            close.iter_mut().for_each(|w| w.close_work = true);
            *rise = rise.dwell(1.5);
        }
        plan.extend(out);
        plan
    }
}
