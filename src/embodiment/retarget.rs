//! Retargeting: 21 hand keypoints → the unified [`Proprio`] of docs/design.md §3.
//!
//! - position = midpoint of the thumb tip and the index tip;
//! - orientation = Kabsch fit of the hand frame (canonical palm keypoints → observed ones),
//!   turned into the grasp frame by one fixed rotation;
//! - width = the free gap between the thumb and the index finger, clamped to [0, 0.08].
//!
//! Why a gap and not the tip distance: the Panda's width is the gap between its two pads, and
//! one representation must mean the same for both bodies. Tip keypoints lie on the finger axes
//! at the very ends, so their distance read 4.2 cm for a pinch closed on nothing (the thumb
//! slides past the index; the Panda reads 0 there) and 5.1 cm on a 4.4 cm egg. That constant
//! offset alone let the k* classifier tell the bodies apart at g = 0 (held-out accuracy 1.00 at
//! k = 0, median k* 93 on push-plate; 0.96 and 72 with the width blanked in both bodies,
//! measured before the gap replaced the tip distance, with `g0-probe`'s settings of that time:
//! data seed 0, 40 humans, 4 draws, 600 classifier steps). The gap is measured between the
//! capsules the hand spec gives the thumb's distal phalanx and the index's middle and distal
//! phalanges, built on the keypoints alone (what a hand-pose estimator reports) with the spec's
//! radii.
//!
//! Grasp frame, in hand-frame axes (x distal, y ulnar, z palmar): `z_g = z` (the approach: out
//! of the palm), `y_g = x` (the opening: thumb-to-index runs distally in a pinch), `x_g = y_g × z_g
//! = −y`. A right hand pinching from the top with the palm down and the fingers along +x world
//! then has `z_g` = −z world and `y_g` = +x world: the Panda TCP convention of a top-down grasp
//! (z along the approach, y along the finger opening), with the jaw opening along world x.

use crate::embodiment::hand::{HandSpec, Synergy};
use crate::embodiment::keypoints::{HandKeypoints, PALM_KEYPOINTS};
use crate::embodiment::proprio::Proprio;
use crate::geometry::{KabschError, kabsch, vec_to_glam};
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

/// How much the Panda's width reading (the sum of its two finger joints) falls short of the
/// free gap between its pads: each pad box's inner face stands 1.5 mm off its finger's frame
/// (`embodiments/panda.urdf`, `panda_leftfinger`), so a jaw closed on a 44 mm egg reads ≈ 41 mm.
pub const JAW_PAD_INSET: f32 = 0.003;

/// Largest distance (m) between the middle and index fingertips at which the middle finger
/// still opposes the thumb in a pinch ([`Retargeter::pinch_gap`]): side by side they are a
/// finger's breadth or two apart.
pub const MIDDLE_BESIDE: f32 = 0.035;

/// Maps keypoints of one hand spec to [`Proprio`].
#[derive(Clone, Debug)]
pub struct Retargeter {
    /// Palm keypoints in the hand frame (independent of the finger angles).
    canonical: Vec<Vector3<f32>>,
    /// Capsule radii (m): the thumb's distal phalanx, then the middle and distal phalanges of
    /// the index and of the middle finger.
    radii: [f32; 5],
    /// Hand frame → grasp frame: [`hand_to_grasp`], pitched so that the opening axis runs
    /// along the thumb–index pad line of a reference pinch ([`PINCH_REFERENCE_GAP`]).
    grasp_rotation: UnitQuaternion<f32>,
}

/// The free gap (m) of the pinch whose pad line fixes the grasp frame's opening axis: about an
/// egg's width, the middle of the objects the tasks pinch.
pub const PINCH_REFERENCE_GAP: f32 = 0.045;

/// A capsule between keypoints `a` and `b` of radius `r`; `rounded_tip`: `b` is the
/// fingertip, which the phalanx reaches with its rounded end, so the segment stops `r` short.
fn phalanx(a: Vector3<f32>, b: Vector3<f32>, r: f32, rounded_tip: bool) -> parry3d::shape::Capsule {
    let d = b - a;
    let len = d.norm();
    let end = if rounded_tip && len > r {
        b - d * (r / len)
    } else {
        b
    };
    parry3d::shape::Capsule::new(vec_to_glam(&a), vec_to_glam(&end), r)
}

impl Retargeter {
    pub fn new(spec: &HandSpec) -> Self {
        let kp =
            HandKeypoints::from_model(spec, &Isometry3::identity(), &vec![0.0; spec.num_dofs()]);
        let mut r = Self {
            canonical: PALM_KEYPOINTS.iter().map(|&i| kp.0[i]).collect(),
            radii: [
                spec.phalanx_radius("thumb", 0),
                spec.phalanx_radius("index", 1),
                spec.phalanx_radius("index", 0),
                spec.phalanx_radius("middle", 1),
                spec.phalanx_radius("middle", 0),
            ],
            grasp_rotation: hand_to_grasp(),
        };
        r.grasp_rotation = hand_to_grasp() * r.pinch_pitch(spec);
        r
    }

    /// The rotation about the grasp frame's x axis that turns its opening axis onto the pad
    /// line of the spec's pinch at [`PINCH_REFERENCE_GAP`]. A pinching thumb closes from
    /// further along the approach than the index (about 25° on the default hand), so a hand
    /// holding the fixed frame level would pinch on a slant, its thumb low: a Panda's jaw
    /// closes level. Identity when the spec has no pinch.
    fn pinch_pitch(&self, spec: &HandSpec) -> UnitQuaternion<f32> {
        let model = |c: f32| {
            let q = spec.synergy_targets(Synergy::Pinch.name(), c)?;
            Some(HandKeypoints::from_model(spec, &Isometry3::identity(), &q))
        };
        let Some(open) = model(0.0) else {
            return UnitQuaternion::identity();
        };
        // The gap shrinks as the pinch closes: bisect for the reference gap.
        let (mut lo, mut hi, mut kp) = (0.0f32, 1.0f32, open);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let Some(k) = model(mid) else { break };
            if self.pinch_gap(&k) > PINCH_REFERENCE_GAP {
                lo = mid;
            } else {
                hi = mid;
            }
            kp = k;
        }
        // The keypoints are in the hand frame (the model at an identity wrist).
        let (thumb, index) = self.pads(&kp);
        let d = hand_to_grasp().inverse() * (index - thumb);
        if d.y.abs() + d.z.abs() < 1e-6 {
            return UnitQuaternion::identity();
        }
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), d.z.atan2(d.y))
    }

    /// Hand frame → grasp frame for this spec (see [`Retargeter::new`]).
    pub fn grasp_rotation(&self) -> UnitQuaternion<f32> {
        self.grasp_rotation
    }

    /// The pads of the thumb and the index: the centre of each fingertip's rounded end (the
    /// tip keypoint less the phalanx radius along the phalanx).
    fn pads(&self, kp: &HandKeypoints) -> (Vector3<f32>, Vector3<f32>) {
        let k = &kp.0;
        let [rt, _, ri0, _, _] = self.radii;
        let pad = |dip: Vector3<f32>, tip: Vector3<f32>, r: f32| {
            let d = tip - dip;
            let len = d.norm();
            if len > r { tip - d * (r / len) } else { tip }
        };
        (pad(k[3], k[4], rt), pad(k[7], k[8], ri0))
    }

    /// The free gap (m) between the thumb's distal phalanx and the nearest of the middle and
    /// distal phalanges of the index and middle fingers: 0 when they touch or overlap, the
    /// object's width when they hold one. A pinch opposes the thumb to both fingers, and
    /// either may be the one that touches. The middle finger counts only while its tip is
    /// beside the index's ([`MIDDLE_BESIDE`]): curled into the palm, out of a fingertip pinch,
    /// it is nearer the thumb than the index is, but it does not oppose it.
    pub fn pinch_gap(&self, kp: &HandKeypoints) -> f32 {
        let k = &kp.0;
        let [rt, ri1, ri0, rm1, rm0] = self.radii;
        let thumb = phalanx(k[3], k[4], rt, true);
        let beside = (k[12] - k[8]).norm() <= MIDDLE_BESIDE;
        let fingers = [
            Some(phalanx(k[6], k[7], ri1, false)),
            Some(phalanx(k[7], k[8], ri0, true)),
            beside.then(|| phalanx(k[10], k[11], rm1, false)),
            beside.then(|| phalanx(k[11], k[12], rm0, true)),
        ];
        let id = parry3d::math::Pose::IDENTITY;
        fingers
            .iter()
            .flatten()
            .map(|c| {
                parry3d::query::distance(&id, &thumb, &id, c).map_or(f32::INFINITY, |d| d.distance)
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// The width the Panda's jaw would read between the same surfaces: the free gap less
    /// [`JAW_PAD_INSET`], so that one object reads the same in both bodies.
    pub fn width(&self, kp: &HandKeypoints) -> f32 {
        (self.pinch_gap(kp) - JAW_PAD_INSET).max(0.0)
    }

    /// The hand frame (wrist pose) that best explains the observed palm keypoints.
    pub fn hand_frame(&self, kp: &HandKeypoints) -> Result<Isometry3<f32>, RetargetError> {
        let observed: Vec<Vector3<f32>> = PALM_KEYPOINTS.iter().map(|&i| kp.0[i]).collect();
        Ok(kabsch(&self.canonical, &observed)?)
    }

    /// The grasp point: midway between the pads of the thumb and the index, each the centre
    /// of its fingertip's rounded end (the tip keypoint less the phalanx radius along the
    /// phalanx). The Panda's TCP lies midway between its pads, and a pad is what touches:
    /// the tips themselves reach a radius further.
    pub fn pinch_point(&self, kp: &HandKeypoints) -> Vector3<f32> {
        let (thumb, index) = self.pads(kp);
        (thumb + index) / 2.0
    }

    /// The grasp frame: the [`Retargeter::pinch_point`], oriented as described in the module
    /// doc.
    pub fn grasp_frame(&self, kp: &HandKeypoints) -> Result<Isometry3<f32>, RetargetError> {
        let hand = self.hand_frame(kp)?;
        let mid = self.pinch_point(kp);
        Ok(Isometry3::from_parts(
            Translation3::from(mid),
            hand.rotation * self.grasp_rotation,
        ))
    }

    /// Keypoints → unified proprio.
    pub fn retarget(&self, kp: &HandKeypoints) -> Result<Proprio, RetargetError> {
        let g = self.grasp_frame(kp)?;
        Ok(Proprio::new(
            g.translation.vector,
            &g.rotation,
            self.width(kp),
        ))
    }
}
