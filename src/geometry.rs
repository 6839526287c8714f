//! Shared geometry: the 6D rotation representation, quaternion conversions and (later) Kabsch.
//!
//! Every module that touches orientation goes through here, so that the robot, the hand, the
//! retargeting and the network all agree on one convention:
//! - rotations are `nalgebra::UnitQuaternion<f32>`; quaternions print as `[w, x, y, z]`;
//! - the 6D representation (Zhou et al. 2019) is the first two *columns* of the rotation matrix,
//!   `[r00, r10, r20, r01, r11, r21]`, mapped back by Gram–Schmidt.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The 6D rotation representation: the first two columns of the rotation matrix.
pub type Rot6 = [f32; 6];

/// Rotation → 6D (first two matrix columns).
pub fn rot6_from_quat(q: &UnitQuaternion<f32>) -> Rot6 {
    let m = q.to_rotation_matrix();
    let m = m.matrix();
    [
        m[(0, 0)],
        m[(1, 0)],
        m[(2, 0)],
        m[(0, 1)],
        m[(1, 1)],
        m[(2, 1)],
    ]
}

/// 6D → rotation by Gram–Schmidt. Any 6-vector whose two halves are not parallel maps to a
/// valid rotation, which is why networks predict this rather than quaternions.
pub fn quat_from_rot6(r: &Rot6) -> UnitQuaternion<f32> {
    let a = Vector3::new(r[0], r[1], r[2]);
    let b = Vector3::new(r[3], r[4], r[5]);
    let x = a.normalize();
    let y = (b - x * x.dot(&b)).normalize();
    let z = x.cross(&y);
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// glam quaternion (rapier's API type) → nalgebra.
pub fn quat_from_glam(q: rapier3d::math::Rotation) -> UnitQuaternion<f32> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z))
}

/// nalgebra quaternion → glam (rapier's API type).
pub fn quat_to_glam(q: &UnitQuaternion<f32>) -> rapier3d::math::Rotation {
    rapier3d::math::Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

/// `[w, x, y, z]`, the order the CLI prints.
pub fn quat_wxyz(q: &UnitQuaternion<f32>) -> [f32; 4] {
    [q.w, q.i, q.j, q.k]
}
