//! The unified proprioception of docs/design.md §3, shared by the Panda and the retargeted hand.

use crate::geometry::{Rot6, quat_from_rot6, rot6_from_quat};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Number of floats in a [`Proprio`] vector: position 3, 6D rotation 6, gripper width 1.
pub const PROPRIO_DIM: usize = 10;

/// Maximum gripper opening (m): the Panda's two 0.04 m finger strokes.
pub const MAX_WIDTH: f32 = 0.08;

/// Grasp point pose plus gripper opening, in the robot base frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proprio {
    /// Grasp point (m): the Panda TCP between the pads, or the hand's thumb–index midpoint.
    pub pos: [f32; 3],
    /// Orientation of the grasp frame, as the 6D representation.
    pub rot6: Rot6,
    /// Gripper opening (m), in [0, 0.08].
    pub width: f32,
}

impl Proprio {
    pub fn new(pos: Vector3<f32>, rot: &UnitQuaternion<f32>, width: f32) -> Self {
        Self {
            pos: pos.into(),
            rot6: rot6_from_quat(rot),
            width: width.clamp(0.0, MAX_WIDTH),
        }
    }

    pub fn position(&self) -> Vector3<f32> {
        Vector3::from(self.pos)
    }

    pub fn rotation(&self) -> UnitQuaternion<f32> {
        quat_from_rot6(&self.rot6)
    }

    /// The flat vector the network sees: `[x, y, z, r0..r5, width]`.
    pub fn to_vec(&self) -> [f32; PROPRIO_DIM] {
        let mut v = [0.0; PROPRIO_DIM];
        v[..3].copy_from_slice(&self.pos);
        v[3..9].copy_from_slice(&self.rot6);
        v[9] = self.width;
        v
    }

    pub fn from_slice(v: &[f32]) -> Option<Self> {
        if v.len() != PROPRIO_DIM || v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let mut rot6 = [0.0; 6];
        rot6.copy_from_slice(&v[3..9]);
        Some(Self {
            pos: [v[0], v[1], v[2]],
            rot6,
            width: v[9],
        })
    }
}
