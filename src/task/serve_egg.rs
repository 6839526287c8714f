//! Serve Egg: pick an egg lying on the table top-down and set it on a plate.

use super::scene::{Geometry, Scene, SceneError};
use super::{SceneInstance, Task, contact, object_pose};
use crate::expert::Waypoint;
use crate::expert::tabletop::{PickPlace, PickPlaceSpeeds, fold_half_turn, top_down_yawed};
use crate::sim::Sim;
use nalgebra::Vector3;
use rand::Rng;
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
    pub fn pick_place(&self, inst: &SceneInstance, rng: &mut dyn rand::RngCore) -> PickPlace {
        let p = &self.p;
        let egg = &inst.start.objects["egg"];
        let plate = &inst.start.objects["plate"];
        let jitter = |rng: &mut dyn rand::RngCore| {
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
        let yaw = fold_half_turn(egg.rpy[2] + dyaw);
        let grasp_at = Vector3::from(egg.pos) + Vector3::z() * p.grasp_above_centre + jitter(rng);
        let place_at = Vector3::new(plate.pos[0], plate.pos[1], 0.0)
            + Vector3::z()
                * (plate.pos[2]
                    + self.plate_top
                    + self.egg_radius
                    + p.grasp_above_centre
                    + p.release_gap)
            + jitter(rng);
        let mut speeds = p.speeds;
        let k = 1.0 + rng.random_range(-p.speed_jitter..=p.speed_jitter);
        speeds.travel *= k;
        speeds.vertical *= k;
        speeds.carry *= k;
        PickPlace {
            grasp: top_down_yawed(grasp_at, yaw),
            place: top_down_yawed(place_at, yaw),
            speeds,
        }
    }
}

impl Task for ServeEgg {
    fn name(&self) -> &'static str {
        "serve-egg"
    }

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

    fn robot_plan(&self, inst: &SceneInstance, rng: &mut dyn rand::RngCore) -> Vec<Waypoint> {
        self.pick_place(inst, rng).waypoints()
    }
}
