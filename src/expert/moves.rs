//! Move phases shared by the task experts: a top-down pose yawed about z, operator noise, a
//! grasp-and-lift and a release-and-retreat. A task's plan chains these with its own transport
//! phase, so each task file keeps only what differs.
//!
//! Every phase is parameterised by [`GraspMoves`], read from the scene file's `[task.grasp]`
//! table, so a human variant can reuse a plan with its own speeds.

use super::Waypoint;
use super::pick::top_down;
use crate::embodiment::panda::kinematics::IkOptions;
use crate::embodiment::panda::{N_JOINTS, PandaModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

/// Speeds, heights and timings of a grasp-and-lift and a release-and-retreat.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspMoves {
    /// Gripper opening while approaching and after release (m, ≤ 0.08).
    pub open_width: f64,
    /// Height of the pre-grasp pose above the grasp, along the approach axis (m).
    pub hover: f64,
    /// Peak speed of the free move to the pre-grasp pose (m/s).
    pub approach_speed: f64,
    /// Peak speed of the final descent onto the object (m/s): slow, as an operator does near
    /// contact.
    pub descend_speed: f64,
    /// Time to close or open the gripper (s); the fingers move at ≤ 0.1 m/s.
    pub close_time: f64,
    /// Height gained after closing (m).
    pub lift: f64,
    /// Peak speed of the lift (m/s).
    pub lift_speed: f64,
    /// Operator noise: uniform position jitter of each waypoint, ± this (m).
    pub jitter: f64,
}

/// A top-down TCP pose whose x axis points at `yaw` (rad) about world z; the fingers close
/// along the TCP y axis, i.e. across `yaw`.
pub fn top_down_at_yaw(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    let t = top_down(p);
    Isometry3::from_parts(
        t.translation,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * t.rotation,
    )
}

/// The yaw of a parallel-jaw grasp is defined modulo π; pick the one nearest the home wrist
/// (yaw 0) so joint 7 keeps its range for the rest of the plan.
pub fn nearest_grasp_yaw(yaw: f64) -> f64 {
    use std::f64::consts::PI;
    (yaw + PI / 2.0).rem_euclid(PI) - PI / 2.0
}

/// Uniform operator noise of ± `amplitude` (m) on each axis.
pub fn jitter(rng: &mut dyn rand::Rng, amplitude: f64) -> Vector3<f64> {
    use rand::RngExt;
    if amplitude <= 0.0 {
        return Vector3::zeros();
    }
    Vector3::from_fn(|_, _| rng.random_range(-amplitude..amplitude))
}

/// `pose` moved by `d` metres in the world frame.
pub fn shifted(pose: &Isometry3<f64>, d: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + d),
        pose.rotation,
    )
}

/// `pose` backed off by `d` metres against its approach (TCP z) axis.
pub fn backed_off(pose: &Isometry3<f64>, d: f64) -> Isometry3<f64> {
    shifted(pose, -(pose.rotation * Vector3::z()) * d)
}

impl GraspMoves {
    /// Approach above `grasp`, descend, close, and lift straight up by `lift`. Ends holding the
    /// object at `grasp` raised by `lift`, which [`GraspMoves::lifted`] returns.
    pub fn grasp_and_lift(&self, grasp: &Isometry3<f64>) -> Vec<Waypoint> {
        let w = self.open_width;
        vec![
            Waypoint::new(backed_off(grasp, self.hover), w, self.approach_speed).min_duration(0.8),
            Waypoint::new(*grasp, w, self.descend_speed).dwell(0.2),
            // The target is fully shut: the force-limited motor stalls on the object.
            Waypoint::new(*grasp, 0.0, 0.1)
                .min_duration(self.close_time)
                .dwell(0.3),
            Waypoint::new(self.lifted(grasp), 0.0, self.lift_speed),
        ]
    }

    /// Where [`GraspMoves::grasp_and_lift`] ends.
    pub fn lifted(&self, grasp: &Isometry3<f64>) -> Isometry3<f64> {
        shifted(grasp, Vector3::z() * self.lift)
    }

    /// Open at `place`, then back off along the approach axis by `back` and rise by `rise`.
    pub fn release_and_retreat(
        &self,
        place: &Isometry3<f64>,
        back: f64,
        rise: f64,
    ) -> Vec<Waypoint> {
        let w = self.open_width;
        let away = backed_off(place, back);
        vec![
            Waypoint::new(*place, w, 0.1)
                .min_duration(self.close_time)
                .dwell(0.2)
                .close_work(),
            Waypoint::new(away, w, self.descend_speed),
            Waypoint::new(shifted(&away, Vector3::z() * rise), w, self.lift_speed).dwell(0.5),
        ]
    }
}

/// Whether the Panda can follow the TCP path through `poses` (slerped between them in
/// `steps_per_move` steps), warm-starting IK from the previous solution as the controller
/// does, from the IK solution of the first pose from home. Returns the smallest distance to
/// a joint limit along the way (rad), or `None` if some pose is out of reach.
///
/// Experts use it to choose between grasps that are equivalent for the object (a parallel jaw
/// is symmetric under a half turn) but not for the arm.
pub fn path_margin(
    model: &PandaModel,
    poses: &[Isometry3<f64>],
    steps_per_move: usize,
) -> Option<f64> {
    let opts = IkOptions::default();
    let lim = &model.limits;
    let first = poses.first()?;
    let mut q = model
        .chain
        .ik(first, lim, &[PandaModel::home()], &opts)
        .ok()?;
    let margin = |q: &[f64; N_JOINTS]| {
        (0..N_JOINTS)
            .map(|i| (q[i] - lim.lower[i]).min(lim.upper[i] - q[i]))
            .fold(f64::INFINITY, f64::min)
    };
    let mut worst = margin(&q);
    for pair in poses.windows(2) {
        for k in 1..=steps_per_move {
            let s = k as f64 / steps_per_move as f64;
            let target = pair[0].lerp_slerp(&pair[1], s);
            q = model.chain.ik(&target, lim, &[q], &opts).ok()?;
            worst = worst.min(margin(&q));
        }
    }
    Some(worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grasp_yaw_is_folded_into_plus_minus_half_pi() {
        use std::f64::consts::PI;
        for (y, want) in [
            (0.0, 0.0),
            (PI, 0.0),
            (0.75 * PI, -0.25 * PI),
            (-0.6 * PI, 0.4 * PI),
        ] {
            let got = nearest_grasp_yaw(y);
            assert!((got - want).abs() < 1e-12, "{y}: {got} != {want}");
        }
    }

    #[test]
    fn top_down_at_yaw_points_down_with_x_along_yaw() {
        let t = top_down_at_yaw(Vector3::new(0.5, 0.0, 0.1), 0.3);
        let z = t.rotation * Vector3::z();
        let x = t.rotation * Vector3::x();
        assert!((z + Vector3::z()).norm() < 1e-12);
        assert!((x - Vector3::new(0.3f64.cos(), 0.3f64.sin(), 0.0)).norm() < 1e-12);
    }
}
