//! `keyspace::points`: the body of either embodiment as five 3D keypoints (m, world frame),
//! the point-policy representation (Haldar & Pinto 2025).
//!
//! Body set `[5, 3]`, in the roles of [`GripperKeypoints`]:
//! `0` left tip (+y of the grasp frame), `1` right tip, `2` grasp point, `3` hand point (behind
//! the grasp point, against the approach), `4` hand-side point.
//!
//! - **Robot:** [`GripperKeypoints::canonical`] at the TCP pose: exact, and inverted exactly by
//!   Kabsch ([`to_proprio`]).
//! - **Human:** the hand's *own* keypoints, not a retargeted pose, so that the body difference
//!   stays in the data as in Point Policy (see [`hand_points`] for which keypoints play which
//!   role). The same Kabsch inverse then maps a human set to a pose that differs from the
//!   retargeted proprio by exactly that body difference.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::embodiment::Proprio;
use crate::embodiment::keypoints::{GripperKeypoints, INDEX_TIP, NUM_HAND_KEYPOINTS, THUMB_TIP};
use crate::geometry::KabschError;

/// Points in a body set.
pub const BODY_POINTS: usize = 5;

/// Index MCP (MANO order): the radial end of the knuckle row.
pub const INDEX_MCP: usize = 5;
/// Pinky MCP (MANO order): the ulnar end of the knuckle row.
pub const PINKY_MCP: usize = 17;

/// The robot's body set for a unified proprio: the canonical gripper set of its width, placed
/// at its grasp pose.
pub fn robot_points(p: &Proprio) -> [Vector3<f32>; BODY_POINTS] {
    let pose = Isometry3::from_parts(Translation3::from(p.position()), p.rotation());
    GripperKeypoints::canonical(p.width)
        .0
        .map(|v| pose.transform_point(&Point3::from(v)).coords)
}

/// The human's body set from its 21 hand keypoints (MANO order); `None` unless there are 21.
///
/// - left tip = **index tip**, right tip = **thumb tip**: the retargeted grasp frame has its
///   opening axis +y along the hand's distal axis, and in an open pinch the index tip lies
///   distal of the thumb tip, so the index plays the +y jaw;
/// - grasp point = their midpoint. The retargeting's grasp point lies between the pads
///   instead (docs/design.md §3), each a fingertip radius back from its tip: the two differ
///   by at most that radius, part of the body difference this representation keeps;
/// - hand point = **pinky MCP**, hand-side point = **index MCP**: the two ends of the knuckle
///   row. Both sit ≈ 6 cm behind the grasp point against the approach axis (out of the palm),
///   and the second lies ≈ 5.5 cm from the first along the grasp frame's +x (the radial side),
///   as the Panda's hand-side point lies 5 cm along +x from its hand point. The knuckles are
///   rigid in the palm whatever the fingers do, so these two carry the hand's orientation.
///   The middle MCP, closer to "behind the grasp point", spans only ≈ 2 cm to the index MCP;
///   then the tips dominate the Kabsch fit, and when a closing hand's thumb tip passes the
///   index tip the fitted frame flips by up to 180° (measured on push-plate, g = 0.5: median
///   ≈ 120° off the retargeted frame, against ≈ 40° with the knuckle-row ends).
///
/// What stays different from the Panda — a palm 6 cm behind the grasp point instead of
/// 10.3 cm, fingertips that cross when the hand closes, detection noise — is the body
/// difference Point Policy keeps in its data.
pub fn hand_points(kp: &[[f32; 3]]) -> Option<[Vector3<f32>; BODY_POINTS]> {
    if kp.len() != NUM_HAND_KEYPOINTS {
        return None;
    }
    let v = |i: usize| Vector3::from(kp[i]);
    let (index, thumb) = (v(INDEX_TIP), v(THUMB_TIP));
    Some([
        index,
        thumb,
        (index + thumb) / 2.0,
        v(PINKY_MCP),
        v(INDEX_MCP),
    ])
}

/// A body set back to the unified proprio by Kabsch against the canonical gripper set of the
/// set's own tip distance ([`GripperKeypoints::to_proprio`]). A set whose points collapse onto
/// a line or a point has no unique rotation and gives [`KabschError`].
pub fn to_proprio(points: &[Vector3<f32>; BODY_POINTS]) -> Result<Proprio, KabschError> {
    GripperKeypoints(*points).to_proprio()
}

/// `[15]`: the set flattened point by point.
pub fn flatten(points: &[Vector3<f32>]) -> Vec<f32> {
    points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}
