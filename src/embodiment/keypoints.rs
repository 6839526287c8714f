//! Keypoints: the 21 hand keypoints a hand-pose estimator reports, and a small Panda gripper set.
//!
//! Hand keypoints `[21]` of 3D points (m, world frame), MANO/HaMeR/OpenPose order:
//! `0` wrist, then per finger (thumb, index, middle, ring, pinky) four points:
//! MCP, PIP, DIP, TIP — for the thumb CMC, MCP, IP, TIP. So the thumb tip is 4, the index tip 8.
//!
//! Ring and pinky are not simulated; their keypoints are placed by the hand spec's forward
//! kinematics from the simulated palm pose, with the middle finger's measured joint angles.

use crate::embodiment::hand::{Hand, HandSpec};
use crate::embodiment::proprio::Proprio;
use crate::geometry::{KabschError, kabsch, pose_from_glam};
use crate::sim::Sim;
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::RngExt;
use rand_distr::StandardNormal;

/// Number of hand keypoints.
pub const NUM_HAND_KEYPOINTS: usize = 21;

/// Keypoint names, in order.
pub const HAND_KEYPOINT_NAMES: [&str; NUM_HAND_KEYPOINTS] = [
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    "index_mcp",
    "index_pip",
    "index_dip",
    "index_tip",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "middle_tip",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "ring_tip",
    "pinky_mcp",
    "pinky_pip",
    "pinky_dip",
    "pinky_tip",
];

pub const WRIST: usize = 0;
pub const THUMB_TIP: usize = 4;
pub const INDEX_TIP: usize = 8;

/// Keypoints rigidly attached to the palm whatever the fingers do: the wrist, the thumb CMC and
/// the four MCPs. The retargeting fits the hand frame to these.
pub const PALM_KEYPOINTS: [usize; 6] = [0, 1, 5, 9, 13, 17];

/// 21 hand keypoints (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandKeypoints(pub [Vector3<f32>; NUM_HAND_KEYPOINTS]);

impl HandKeypoints {
    /// Keypoints of the hand spec at wrist pose `wrist` and finger DoFs `dofs` (rad), by the
    /// spec's own forward kinematics (no sim).
    pub fn from_model(spec: &HandSpec, wrist: &Isometry3<f32>, dofs: &[f32]) -> Self {
        let angles = spec.angles_per_finger(dofs);
        let mut out = [Vector3::zeros(); NUM_HAND_KEYPOINTS];
        out[WRIST] = wrist.translation.vector;
        for (i, q) in angles.iter().enumerate() {
            for (k, p) in spec.finger_keypoints(i, q).iter().enumerate() {
                out[1 + 4 * i + k] = wrist.transform_point(&(*p).into()).coords;
            }
        }
        Self(out)
    }

    /// Keypoints read from the simulated bodies.
    pub fn from_sim(hand: &Hand, sim: &Sim) -> Self {
        let spec = hand.spec();
        let wrist = hand.wrist_pose(sim);
        let angles = spec.angles_per_finger(&hand.finger_angles(sim));
        let mut out = [Vector3::zeros(); NUM_HAND_KEYPOINTS];
        out[WRIST] = wrist.translation.vector;
        for (i, f) in spec.fingers.iter().enumerate() {
            let bodies = hand.finger_bodies(i);
            if bodies.is_empty() {
                for (k, p) in spec.finger_keypoints(i, &angles[i]).iter().enumerate() {
                    out[1 + 4 * i + k] = wrist.transform_point(&(*p).into()).coords;
                }
                continue;
            }
            let mut k = 0;
            let mut tip = Vector3::zeros();
            for (j, b) in f.joints.iter().zip(bodies) {
                if j.length > 0.0 {
                    let pose = pose_from_glam(sim.world.bodies[*b].position());
                    out[1 + 4 * i + k] = pose.translation.vector;
                    tip = (pose * Translation3::new(j.length, 0.0, 0.0))
                        .translation
                        .vector;
                    k += 1;
                }
            }
            out[1 + 4 * i + 3] = tip;
        }
        Self(out)
    }

    /// A copy with isotropic Gaussian detection noise of `sigma_mm` millimetres per axis.
    /// Zero (or negative, or NaN) sigma returns an exact copy and draws nothing.
    pub fn with_noise(&self, sigma_mm: f32, rng: &mut impl RngExt) -> Self {
        if sigma_mm.is_nan() || sigma_mm <= 0.0 {
            return *self;
        }
        let s = sigma_mm * 1e-3;
        let mut out = self.0;
        for p in out.iter_mut() {
            for c in p.iter_mut() {
                *c += s * rng.sample::<f32, _>(StandardNormal);
            }
        }
        Self(out)
    }

    pub fn thumb_tip(&self) -> Vector3<f32> {
        self.0[THUMB_TIP]
    }

    pub fn index_tip(&self) -> Vector3<f32> {
        self.0[INDEX_TIP]
    }

    /// `[x0, y0, z0, x1, …]`, 63 floats.
    pub fn to_flat(&self) -> Vec<f32> {
        self.0.iter().flat_map(|p| p.iter().copied()).collect()
    }
}

/// Distance from the Panda's TCP back to its hand (flange side) along the approach axis (m),
/// from `franka_hand.xacro` (frankaemika franka_description).
pub const PANDA_TCP_OFFSET: f32 = 0.1034;

/// Offset (m) along the TCP x axis of the fifth gripper keypoint, on the side of the hand body.
pub const PANDA_HAND_SIDE_OFFSET: f32 = 0.05;

/// The Panda gripper's keypoint set `[5]`: left fingertip (+y of the TCP frame), right
/// fingertip, the TCP, the hand point `PANDA_TCP_OFFSET` behind the TCP, and a point on the
/// side of the hand body `PANDA_HAND_SIDE_OFFSET` along the TCP x axis from the hand point.
/// The last two are there because the first three are collinear (and coincide when the
/// gripper is closed), and a Kabsch fit needs points off that line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperKeypoints(pub [Vector3<f32>; 5]);

impl GripperKeypoints {
    /// From the two fingertip positions and the TCP pose (the Panda module supplies them).
    pub fn new(tcp: &Isometry3<f32>, left_tip: Vector3<f32>, right_tip: Vector3<f32>) -> Self {
        let at = |x: f32, z: f32| {
            tcp.transform_point(&nalgebra::Point3::new(x, 0.0, z))
                .coords
        };
        Self([
            left_tip,
            right_tip,
            tcp.translation.vector,
            at(0.0, -PANDA_TCP_OFFSET),
            at(PANDA_HAND_SIDE_OFFSET, -PANDA_TCP_OFFSET),
        ])
    }

    /// The set in the TCP frame for an opening `width` (m).
    pub fn canonical(width: f32) -> Self {
        Self([
            Vector3::new(0.0, width / 2.0, 0.0),
            Vector3::new(0.0, -width / 2.0, 0.0),
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, -PANDA_TCP_OFFSET),
            Vector3::new(PANDA_HAND_SIDE_OFFSET, 0.0, -PANDA_TCP_OFFSET),
        ])
    }

    /// Back to the unified representation by Kabsch (the point-policy baseline's inverse map):
    /// position = fingertip midpoint, width = fingertip distance.
    pub fn to_proprio(&self) -> Result<Proprio, KabschError> {
        let [l, r, ..] = self.0;
        let width = (l - r).norm();
        let fit = kabsch(&Self::canonical(width).0, &self.0)?;
        Ok(Proprio::new((l + r) / 2.0, &fit.rotation, width))
    }
}
