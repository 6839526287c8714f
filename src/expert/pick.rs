//! A scripted Panda pick-and-place of a box: the smoke test of the whole physical stack (URDF,
//! motors, controller, limits, contact grasp), and the figures `xdiff pick` prints.

use super::{Script, Waypoint};
use crate::embodiment::panda::{
    CartesianController, CartesianTarget, ControllerConfig, N_JOINTS, Panda, PandaModel,
};
use crate::sim::{Sim, SimConfig, friction, groups};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use serde::Serialize;
use std::sync::Arc;

/// The pick scenario. Defaults: a 0.1 kg, 5 cm box; lift 0.2 m; carry 0.3 m at 0.13 m/s
/// (a 0.24 m/s peak, inside the controller's 0.27 m/s reference cap, like every plan speed).
#[derive(Clone, Debug)]
pub struct PickConfig {
    pub box_size: f64,
    pub box_mass: f64,
    /// Where the box starts on the table (x, y) in the base frame.
    pub start_xy: [f64; 2],
    pub lift: f64,
    /// Carry distance along +y.
    pub carry: f64,
    /// Mean carry speed (m/s).
    pub carry_speed: f64,
    pub sim: SimConfig,
}

impl Default for PickConfig {
    fn default() -> Self {
        Self {
            box_size: 0.05,
            box_mass: 0.1,
            start_xy: [0.5, -0.15],
            lift: 0.2,
            carry: 0.3,
            carry_speed: 0.13,
            sim: SimConfig::default(),
        }
    }
}

/// What a pick measured.
#[derive(Clone, Debug, Serialize)]
pub struct PickReport {
    pub success: bool,
    /// Largest change of the box position in the TCP frame while it was held (mm).
    pub slip_mm: f64,
    /// Box displacement from its intended place position (mm).
    pub place_error_mm: f64,
    /// RMS / max measured TCP tracking error over the whole script (mm).
    pub tracking_rms_mm: f64,
    pub tracking_max_mm: f64,
    /// Peak joint speed as a fraction of its limit, over all joints.
    pub peak_velocity_ratio: f64,
    pub sim_seconds: f64,
    pub physics_steps: u64,
    /// Final box pose bits: the determinism fingerprint.
    #[serde(skip)]
    pub fingerprint: Vec<u32>,
}

/// TCP pointing straight down, fingers opening along world y.
pub fn top_down(p: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Run the pick once. Deterministic: the same config gives bit-identical physics.
pub fn run_pick(cfg: &PickConfig) -> PickReport {
    let mut sim = Sim::new(cfg.sim.clone());
    let panda = Panda::insert(
        &mut sim,
        Arc::new(PandaModel::embedded()),
        &PandaModel::home(),
        0.08,
    );
    let h = cfg.box_size / 2.0;
    let (body, _) = sim.world.insert(
        RigidBodyBuilder::dynamic().translation(Vector::new(
            cfg.start_xy[0] as f32,
            cfg.start_xy[1] as f32,
            h as f32,
        )),
        ColliderBuilder::cuboid(h as f32, h as f32, h as f32)
            .mass(cfg.box_mass as f32)
            .friction(friction::GRIP)
            .collision_groups(groups::object()),
    );
    let mut ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());

    let at = |x: f64, y: f64, z: f64| top_down(Vector3::new(x, y, z));
    let [x, y] = cfg.start_xy;
    let hover = 0.15;
    // Grasp 8 mm below the box centre: grasped at its centre, a 5 cm box's top would touch
    // the palm (the hand capsule reaches 8 cm below the flange; the TCP is at 10.34 cm).
    let grasp_z = h - 0.008;
    let place_y = y + cfg.carry;
    let carry_peak = crate::trajectory::MIN_JERK_PEAK_RATE * cfg.carry_speed;
    let waypoints = [
        Waypoint::new(at(x, y, hover), 0.08, 0.25),
        Waypoint::new(at(x, y, grasp_z), 0.08, 0.2).dwell(0.2),
        // Close: the target is fully shut; the force-limited motor stalls on the box.
        Waypoint::new(at(x, y, grasp_z), 0.0, 0.2)
            .min_duration(0.8)
            .dwell(0.3),
        Waypoint::new(at(x, y, grasp_z + cfg.lift), 0.0, 0.25),
        Waypoint::new(at(x, place_y, grasp_z + cfg.lift), 0.0, carry_peak),
        Waypoint::new(at(x, place_y, grasp_z + 0.002), 0.0, 0.25).dwell(0.2),
        Waypoint::new(at(x, place_y, grasp_z + 0.002), 0.08, 0.2)
            .min_duration(0.8)
            .dwell(0.2),
        Waypoint::new(at(x, place_y, hover), 0.08, 0.25),
    ];
    let start = panda.tcp_pose(&sim);
    let script = Script::new(start, 0.08, &waypoints);
    // Held from the end of the close dwell to the start of the opening move.
    let (held_from, held_until) = (4, 8);

    let (mut sq, mut n, mut max_err, mut peak_v) = (0.0, 0usize, 0.0f64, 0.0f64);
    let mut rel0: Option<Vector3<f64>> = None;
    let mut slip = 0.0f64;
    let limits = panda.model.limits.clone();
    for (k, (tcp, width)) in script.targets(10.0).into_iter().enumerate() {
        let t = (k + 1) as f64 * 0.1;
        let seg = script.segment_at(t);
        ctrl.run_control_step(&panda, &mut sim, CartesianTarget { tcp, width }, |s, c| {
            let e = c.status().pos_error;
            sq += e * e;
            n += 1;
            max_err = max_err.max(e);
            let qd = panda.qd(s);
            for i in 0..N_JOINTS {
                peak_v = peak_v.max(qd[i].abs() / limits.velocity[i]);
            }
            if (held_from..held_until).contains(&seg) {
                let b = s.world.bodies[body].translation();
                let rel = panda.tcp_pose(s).inverse()
                    * nalgebra::Point3::new(b.x as f64, b.y as f64, b.z as f64);
                let r0 = *rel0.get_or_insert(rel.coords);
                slip = slip.max((rel.coords - r0).norm());
            }
        });
    }
    // Let the box settle after release.
    for _ in 0..120 {
        ctrl.update(&panda, &mut sim);
        sim.step();
    }
    let b = sim.world.bodies[body].translation();
    let place_error =
        (Vector3::new(b.x as f64, b.y as f64, b.z as f64) - Vector3::new(x, place_y, h)).norm();
    let upright = sim.world.bodies[body].rotation().w.abs() > 0.99;
    let fingerprint = sim.pose_bits();
    PickReport {
        success: place_error < 0.02 && upright && slip < 0.005,
        slip_mm: slip * 1e3,
        place_error_mm: place_error * 1e3,
        tracking_rms_mm: (sq / n.max(1) as f64).sqrt() * 1e3,
        tracking_max_mm: max_err * 1e3,
        peak_velocity_ratio: peak_v,
        sim_seconds: sim.time(),
        physics_steps: sim.steps(),
        fingerprint,
    }
}
