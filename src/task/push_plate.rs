//! Push Plate: slide a plate into a target zone with the closed gripper.

use super::{HumanPlan, SceneInstance, Task, object_pose, phase, scene::Scene, scene::SceneError};
use crate::expert::Waypoint;
use crate::expert::human::{HumanWaypoint, flat_hand_move, takes_variant, unrolled};
use crate::expert::moves::top_down_at_yaw;
use crate::sim::Sim;
use nalgebra::{Isometry3, Vector3};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    target: [f64; 2],
    tolerance: f64,
    push_speed: f64,
}

/// How far the plate must have slid to count as pushed (m).
const MOVED: f64 = 0.01;

pub struct PushPlate {
    scene: Scene,
    p: Params,
    radius: f64,
}

impl PushPlate {
    pub fn new(scene: Scene, file: &str) -> Result<Self, SceneError> {
        let p: Params = scene.task_params(file)?;
        let radius = scene
            .objects
            .iter()
            .find(|o| o.name == "plate")
            .and_then(|o| match o.shapes.first()?.geometry {
                super::scene::Geometry::Cylinder { radius, .. } => Some(radius),
                _ => None,
            })
            .ok_or_else(|| SceneError::Invalid {
                file: file.into(),
                field: "objects.plate".into(),
                problem: "push-plate needs an object \"plate\" whose first shape is a cylinder"
                    .into(),
            })?;
        Ok(Self { scene, p, radius })
    }

    fn target(&self) -> Vector3<f64> {
        Vector3::new(self.p.target[0], self.p.target[1], 0.0)
    }
}

/// A top-down TCP pose yawed so that TCP x points along `dir` (the fingers line up across it).
fn facing(p: Vector3<f64>, dir: Vector3<f64>) -> Isometry3<f64> {
    top_down_at_yaw(p, dir.y.atan2(dir.x))
}

impl Task for PushPlate {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn success(&self, sim: &Sim, inst: &SceneInstance) -> bool {
        let p = object_pose(sim, inst, "plate");
        let flat = (p.rotation * Vector3::z()).z > 0.95;
        let mut d = p.translation.vector - self.target();
        d.z = 0.0;
        flat && d.norm() <= self.p.tolerance
    }

    fn phases(&self) -> &'static phase::Phases {
        &phase::PUSH
    }

    /// Pushing once the plate has moved; upset once it is no longer flat on the table.
    fn progress(&self, sim: &Sim, inst: &SceneInstance) -> phase::Progress {
        let p = object_pose(sim, inst, "plate");
        let start = Vector3::from(inst.start.objects["plate"].pos);
        let mut moved = p.translation.vector - start;
        moved.z = 0.0;
        let phase = if self.success(sim, inst) {
            2
        } else {
            usize::from(moved.norm() > MOVED)
        };
        phase::Progress {
            phase,
            held: false,
            upset: (p.rotation * Vector3::z()).z <= 0.95 || phase::fallen(sim, inst, "plate"),
        }
    }

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::Rng) -> Vec<Waypoint> {
        use rand::RngExt;
        let start = &inst.start.objects["plate"];
        let plate = Vector3::new(start.pos[0], start.pos[1], 0.0);
        let mut dir = self.target() - plate;
        dir.z = 0.0;
        let dir = dir.normalize();
        // Contact offset: plate radius + half the closed fingers' thickness + a little air.
        let back = self.radius + 0.009 + 0.02;
        let z_push = 0.012;
        let jitter = |rng: &mut dyn rand::Rng| {
            Vector3::new(
                rng.random_range(-0.003..0.003),
                rng.random_range(-0.003..0.003),
                0.0,
            )
        };
        let speed = self.p.push_speed * rng.random_range(0.85..1.15);
        let behind = plate - dir * back + jitter(rng);
        let end = self.target() - dir * (self.radius + 0.009);
        let lift = |v: Vector3<f64>, z: f64| Vector3::new(v.x, v.y, z);
        // Free moves at 0.25 m/s: inside the controller's 0.27 m/s reference cap, so the robot
        // demo is never speed-limited (the human's speed gap is measured against that cap).
        vec![
            Waypoint::new(facing(lift(behind, 0.12), dir), 0.0, 0.25).min_duration(0.8),
            Waypoint::new(facing(lift(behind, z_push), dir), 0.0, 0.25).dwell(0.1),
            Waypoint::new(facing(lift(end, z_push), dir), 0.0, speed).dwell(0.2),
            Waypoint::new(facing(lift(end - dir * 0.04, z_push), dir), 0.0, 0.2),
            Waypoint::new(facing(lift(end - dir * 0.04, 0.12), dir), 0.0, 0.25),
        ]
    }

    /// Humans often push with a flat hand: the palm, not the fingertips, meets the plate. The
    /// retargeted grasp point (between thumb and index tips) then sits a hand's breadth above
    /// the contact, where a parallel gripper touches nothing.
    fn human_variant(&self, h: HumanPlan<'_>) -> Vec<HumanWaypoint> {
        let (inst, gap, rng, plan) = h.parts();
        if !takes_variant(gap, rng) {
            return unrolled(plan);
        }
        let spec = crate::embodiment::hand::HandSpec::default();
        let start = &inst.start.objects["plate"];
        let plate = Vector3::new(start.pos[0], start.pos[1], 0.0);
        let mut dir = self.target() - plate;
        dir.z = 0.0;
        let dir = dir.normalize();
        let c0 = plate - dir * (self.radius + 0.01);
        let c1 = self.target() - dir * self.radius;
        // The palm's lower edge 4 mm above the table, `up` higher for the free moves.
        let wp = |c: Vector3<f64>, up: f64, speed, dwell, contact| {
            flat_hand_move(&spec, c, dir, 0.004 + up, speed, dwell, contact)
        };
        vec![
            wp(c0, 0.12, 0.25, 0.0, false),
            wp(c0, 0.0, 0.25, 0.1, true),
            wp(c1, 0.0, self.p.push_speed, 0.2, true),
            wp(c1 - dir * 0.04, 0.0, 0.2, 0.0, true),
            wp(c1 - dir * 0.04, 0.12, 0.25, 0.0, false),
        ]
    }
}
