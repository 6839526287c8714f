//! Bottle Upright: stand a lying bottle on its base (reorientation).
//!
//! Robot plan, in named phases: grasp across the lying bottle at its centre of mass and lift
//! ([`GraspMoves::grasp_and_lift`]); `yaw` it in the air so its neck points sideways; `turn`
//! the TCP 90° about the finger axis so the bottle hangs vertical; `lower` it onto its base;
//! release and back off along the now horizontal approach axis.

use super::scene::{Scene, SceneError, iso};
use super::{HumanPlan, SceneInstance, Task, object_pose, phase, support};
use crate::embodiment::panda::PandaModel;
use crate::expert::Waypoint;
use crate::expert::human::{HumanWaypoint, half_turned, mimic, takes_variant};
use crate::expert::moves::{GraspMoves, backed_off, jitter, path_margin, shifted, top_down_at_yaw};
use crate::sim::Sim;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::RngExt;
use serde::Deserialize;
use std::f64::consts::{FRAC_PI_2, PI};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    tilt_tolerance_deg: f64,
    base_height_tolerance: f64,
    grasp_at: f64,
    grasp_above_axis: f64,
    turn_height: f64,
    turn_time: f64,
    side_yaw_deg: f64,
    release_gap: f64,
    carry_speed: f64,
    human_pinch_yaw_deg: f64,
    grasp: GraspMoves,
}

pub struct BottleUpright {
    scene: Scene,
    p: Params,
    /// Across the flats of the bottle's body (m): where a pinch stalls on it.
    /// The arm whose joint limits decide between the two equivalent grasps.
    model: PandaModel,
}

impl BottleUpright {
    pub fn new(scene: Scene, file: &str) -> Result<Self, SceneError> {
        let p: Params = scene.task_params(file)?;
        let bottle = scene.object("bottle", file, "bottle-upright needs a dynamic bottle")?;
        if bottle.fixed {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "objects.bottle.fixed".into(),
                problem: "the bottle must be dynamic".into(),
            });
        }
        if !(p.tilt_tolerance_deg > 0.0 && p.tilt_tolerance_deg < 90.0) {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "task.tilt_tolerance_deg".into(),
                problem: "must lie in (0, 90) degrees".into(),
            });
        }
        if !(-45.0..=45.0).contains(&p.human_pinch_yaw_deg) {
            return Err(SceneError::Invalid {
                file: file.into(),
                field: "task.human_pinch_yaw_deg".into(),
                problem: "must lie in [-45, 45] degrees".into(),
            });
        }
        Ok(Self {
            scene,
            p,
            model: PandaModel::embedded(),
        })
    }

    /// Cosine of the bottle axis with world z.
    pub fn uprightness(&self, sim: &Sim, inst: &SceneInstance) -> f64 {
        (object_pose(sim, inst, "bottle").rotation * Vector3::z()).z
    }
}

/// Angle wrapped into (−π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// `pose` rotated by `r` (a world-frame rotation) about its own TCP point.
fn turned(pose: &Isometry3<f64>, r: UnitQuaternion<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(pose.translation, r * pose.rotation)
}

impl Task for BottleUpright {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Standing on its base within the tilt tolerance, on the table, and let go of.
    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        let base = object_pose(sim, inst, "bottle").translation.vector;
        self.uprightness(sim, inst) >= self.p.tilt_tolerance_deg.to_radians().cos()
            && base.z <= self.p.base_height_tolerance
            && !support::touches_embodiment(sim, inst, "bottle")
    }

    fn policy_view(&self) -> super::PolicyView {
        super::PolicyView::pick(super::KeypointView::FromGrasp)
    }

    fn phases(&self) -> &'static phase::Phases {
        &phase::PICK
    }

    /// Carried: turned more than halfway to upright; at the goal: upright and down on its base.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress {
        let (touched, raised) = phase::touched_raised(sim, inst, "bottle");
        let up = self.uprightness(sim, inst);
        let base = object_pose(sim, inst, "bottle").translation.z;
        phase::pick_progress(phase::PickSignals {
            touched,
            raised,
            carried: up >= std::f64::consts::FRAC_PI_4.cos(),
            at_goal: up >= self.p.tilt_tolerance_deg.to_radians().cos()
                && base <= self.p.base_height_tolerance,
            upset: phase::fallen(sim, inst, "bottle"),
        })
    }

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint> {
        let start = iso(&inst.start.objects["bottle"]);
        let mut noise = jitter(rng, self.p.grasp.jitter);
        noise.z = 0.0;
        // The two grasps across the bottle differ by a half turn of the wrist; after the 90°
        // turn one of them may need joint 7 or 6 past its limit. Keep the one with more margin.
        [false, true]
            .map(|flip| self.plan_with(&start, noise, flip, true))
            .into_iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(plan, _)| plan)
            .unwrap_or_default()
    }

    /// Humans flip the bottle upright in one turn of the wrist wherever its neck points: with
    /// probability `gap.grasp.side_share` the hand skips the robot's in-air yaw (which only
    /// serves the Panda's joint 6) and turns the bottle about the finger axis straight away,
    /// so the hand ends pointing outwards, backwards or across the body, where the Panda's
    /// wrist cannot follow; the speed knob makes the flip fast. Either way the wrist may be
    /// half-turned ([`half_turned`]). The hand's own pinch, placement and release are those of
    /// [`BottleUpright::human_hold`].
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        let (inst, gap, rng, plan) = h.parts();
        let plan = if takes_variant(gap, rng) {
            let start = iso(&inst.start.objects["bottle"]);
            let mut noise = jitter(rng, self.p.grasp.jitter);
            noise.z = 0.0;
            let flip = rng.random_bool(0.5);
            mimic(&self.plan_with(&start, noise, flip, false).0)
        } else {
            plan
        };
        // The thumb set opposite the index–middle pair, not the index alone (see the scene's
        // `human_pinch_yaw_deg`): a square pinch yaws the bottle in the hand on the lift.
        let yaw = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            self.p.human_pinch_yaw_deg.to_radians() * (gap.grasp.wrist_offset_deg as f64 / 90.0),
        );
        let plan = plan
            .into_iter()
            .map(|mut w| {
                w.grasp.rotation *= yaw;
                w
            })
            .collect();
        half_turned(plan, gap, rng)
    }
}

impl BottleUpright {
    /// The plan from `start` with grasp `noise`, the wrist half-turned if `flip`, and its
    /// smallest joint-limit margin along the way (−∞ if out of reach).
    fn plan_with(
        &self,
        start: &Isometry3<f64>,
        noise: Vector3<f64>,
        flip: bool,
        yaw_in_air: bool,
    ) -> (Vec<Waypoint>, f64) {
        let p = &self.p;
        let g = &p.grasp;
        let axis = start.rotation * Vector3::z();
        let neck_yaw = axis.y.atan2(axis.x);

        // Grasp: across the axis at the centre of mass, the pads just over the equator.
        let mut at = (start * Point3::new(0.0, 0.0, p.grasp_at)).coords;
        at.z += p.grasp_above_axis;
        let yaw = if flip { wrap(neck_yaw + PI) } else { neck_yaw };
        let grasp = top_down_at_yaw(at + noise, yaw);
        let mut plan = g.grasp_and_lift(&grasp);

        // Yaw: turn the neck to `side_yaw` left or right of the radial direction, whichever is
        // nearer. Low over the table the Panda cannot point its hand straight outwards (joint 6
        // would pass its lower limit) but it can point it sideways.
        let radial = at.y.atan2(at.x);
        let off = wrap(neck_yaw - radial);
        let side = p.side_yaw_deg.to_radians();
        let dyaw = match (yaw_in_air, off >= 0.0) {
            (false, _) => 0.0,
            (true, true) => side - off,
            (true, false) => -side - off,
        };
        let lifted = g.lifted(&grasp);
        let high = Isometry3::from_parts(
            Translation3::new(lifted.translation.x, lifted.translation.y, p.turn_height),
            lifted.rotation,
        );
        let yawed = turned(
            &high,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dyaw),
        );
        plan.push(Waypoint::new(yawed, 0.0, p.carry_speed).min_duration(1.0));

        // Turn: about the horizontal finger axis, carrying the neck up to vertical.
        let neck = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dyaw) * axis;
        let pivot = Unit::new_normalize(neck.cross(&Vector3::z()));
        let turn = turned(&yawed, UnitQuaternion::from_axis_angle(&pivot, FRAC_PI_2));
        plan.push(
            Waypoint::new(turn, 0.0, p.carry_speed)
                .min_duration(p.turn_time)
                .dwell(0.2),
        );

        // Lower: the base, `grasp_at` below the TCP, to just above the table.
        let drop = turn.translation.z - (p.grasp_at + p.release_gap);
        let down = shifted(&turn, -Vector3::z() * drop);
        // Setting the bottle down is close work however high the TCP: a hand that overshot here
        // would drive the bottle into the table.
        plan.push(
            Waypoint::new(down, 0.0, p.carry_speed * 0.5)
                .dwell(0.2)
                .close_work(),
        );
        let back = 0.08;
        plan.extend(g.release_and_retreat(&down, back, 0.1));
        let path = [
            grasp,
            lifted,
            high,
            yawed,
            turn,
            down,
            backed_off(&down, back),
        ];
        let margin = path_margin(&self.model, &path, 8).unwrap_or(f64::NEG_INFINITY);
        (plan, margin)
    }
}
