//! Retargeting: 21 hand keypoints → the unified [`Proprio`] of DESIGN §3.
//!
//! - position = midpoint of the thumb tip and the index tip;
//! - orientation = Kabsch fit of the hand frame (canonical palm keypoints → observed ones),
//!   turned into the grasp frame by one fixed rotation;
//! - width = thumb–index tip distance, clamped to [0, 0.08].
//!
//! Grasp frame, in hand-frame axes (x distal, y ulnar, z palmar): `z_g = z` (the approach: out
//! of the palm), `y_g = x` (the opening: thumb-to-index runs distally in a pinch), `x_g = y_g × z_g
//! = −y`. A right hand pinching from the top with the palm down and the fingers along +x world
//! then has `z_g` = −z world and `y_g` = +x world: the Panda TCP convention of a top-down grasp
//! (z along the approach, y along the finger opening), with the jaw opening along world x.

use crate::embodiment::hand::HandSpec;
use crate::embodiment::keypoints::{HandKeypoints, PALM_KEYPOINTS};
use crate::embodiment::proprio::Proprio;
use crate::geometry::{KabschError, kabsch};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Why keypoints could not be retargeted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RetargetError {
    #[error("retargeting: palm keypoint fit failed: {0}")]
    Kabsch(#[from] KabschError),
}

/// The fixed rotation from the hand frame to the grasp frame (see the module doc).
pub fn hand_to_grasp() -> UnitQuaternion<f32> {
    let m = Matrix3::from_columns(&[
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
    ]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Maps keypoints of one hand spec to [`Proprio`].
#[derive(Clone, Debug)]
pub struct Retargeter {
    /// Palm keypoints in the hand frame (independent of the finger angles).
    canonical: Vec<Vector3<f32>>,
}

impl Retargeter {
    pub fn new(spec: &HandSpec) -> Self {
        let kp =
            HandKeypoints::from_model(spec, &Isometry3::identity(), &vec![0.0; spec.num_dofs()]);
        Self {
            canonical: PALM_KEYPOINTS.iter().map(|&i| kp.0[i]).collect(),
        }
    }

    /// The hand frame (wrist pose) that best explains the observed palm keypoints.
    pub fn hand_frame(&self, kp: &HandKeypoints) -> Result<Isometry3<f32>, RetargetError> {
        let observed: Vec<Vector3<f32>> = PALM_KEYPOINTS.iter().map(|&i| kp.0[i]).collect();
        Ok(kabsch(&self.canonical, &observed)?)
    }

    /// The grasp frame: the thumb–index midpoint, oriented as described in the module doc.
    pub fn grasp_frame(&self, kp: &HandKeypoints) -> Result<Isometry3<f32>, RetargetError> {
        let hand = self.hand_frame(kp)?;
        let mid = (kp.thumb_tip() + kp.index_tip()) / 2.0;
        Ok(Isometry3::from_parts(
            Translation3::from(mid),
            hand.rotation * hand_to_grasp(),
        ))
    }

    /// Keypoints → unified proprio.
    pub fn retarget(&self, kp: &HandKeypoints) -> Result<Proprio, RetargetError> {
        let g = self.grasp_frame(kp)?;
        let width = (kp.thumb_tip() - kp.index_tip()).norm();
        Ok(Proprio::new(g.translation.vector, &g.rotation, width))
    }
}
