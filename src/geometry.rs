//! Shared geometry: the 6D rotation representation, quaternion and pose conversions between
//! nalgebra and rapier's glam types, the Kabsch fit and the minimum-jerk profile.
//!
//! Every module that touches orientation goes through here, so that the robot, the hand, the
//! retargeting and the network all agree on one convention:
//! - rotations are `nalgebra::UnitQuaternion<f32>`; quaternions print as `[w, x, y, z]`;
//! - the 6D representation (Zhou et al. 2019) is the first two *columns* of the rotation matrix,
//!   `[r00, r10, r20, r01, r11, r21]`, mapped back by Gram–Schmidt.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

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

/// nalgebra vector → glam (rapier's API type).
pub fn vec_to_glam(v: &Vector3<f32>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(v.x, v.y, v.z)
}

/// glam vector (rapier's API type) → nalgebra.
pub fn vec_from_glam(v: rapier3d::math::Vector) -> Vector3<f32> {
    Vector3::new(v.x, v.y, v.z)
}

/// nalgebra isometry → rapier `Pose`.
pub fn pose_to_glam(p: &Isometry3<f32>) -> rapier3d::math::Pose {
    rapier3d::math::Pose::from_parts(
        vec_to_glam(&p.translation.vector),
        quat_to_glam(&p.rotation),
    )
}

/// rapier `Pose` → nalgebra isometry.
pub fn pose_from_glam(p: &rapier3d::math::Pose) -> Isometry3<f32> {
    Isometry3::from_parts(
        Translation3::from(vec_from_glam(p.translation)),
        quat_from_glam(p.rotation),
    )
}

/// Why a Kabsch fit has no unique answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KabschError {
    #[error("Kabsch fit needs at least 3 point pairs, got {0}")]
    TooFewPoints(usize),
    #[error("Kabsch fit got {from} source points but {to} target points")]
    LengthMismatch { from: usize, to: usize },
    #[error("Kabsch fit got a non-finite coordinate in point {index}")]
    NonFinite { index: usize },
    /// All source (or target) points lie on one line (or coincide): the rotation about that line
    /// is undetermined. `spread` is the second singular value relative to the first.
    #[error("Kabsch fit points are collinear or coincident (relative spread {spread:.2e})")]
    Degenerate { spread: f64 },
}

/// Relative size of the second principal spread below which a point set counts as a line.
/// 1e-6 is far above f64 round-off and far below any real hand or gripper keypoint set.
const KABSCH_MIN_SPREAD: f64 = 1e-6;

/// The rigid transform `T` minimising `Σ |T·from_i − to_i|²` (Kabsch 1976), in f64.
///
/// Proper rotations only (det = +1): a reflection is never returned, the fit then picks the
/// best rotation instead. Fewer than 3 points, or collinear points in either set, give
/// [`KabschError`] instead of an arbitrary or NaN rotation.
pub fn kabsch_f64(
    from: &[Vector3<f64>],
    to: &[Vector3<f64>],
) -> Result<Isometry3<f64>, KabschError> {
    if from.len() != to.len() {
        return Err(KabschError::LengthMismatch {
            from: from.len(),
            to: to.len(),
        });
    }
    let n = from.len();
    if n < 3 {
        return Err(KabschError::TooFewPoints(n));
    }
    for (i, (a, b)) in from.iter().zip(to).enumerate() {
        if !a.iter().chain(b.iter()).all(|x| x.is_finite()) {
            return Err(KabschError::NonFinite { index: i });
        }
    }
    let inv_n = 1.0 / n as f64;
    let ca = from.iter().sum::<Vector3<f64>>() * inv_n;
    let cb = to.iter().sum::<Vector3<f64>>() * inv_n;
    let mut h = Matrix3::<f64>::zeros();
    let mut saa = Matrix3::<f64>::zeros();
    let mut sbb = Matrix3::<f64>::zeros();
    for (a, b) in from.iter().zip(to) {
        let da = a - ca;
        let db = b - cb;
        h += da * db.transpose();
        saa += da * da.transpose();
        sbb += db * db.transpose();
    }
    for s in [saa, sbb] {
        let mut ev = s.symmetric_eigenvalues();
        ev.as_mut_slice()
            .sort_by(|x, y| y.partial_cmp(x).unwrap_or(std::cmp::Ordering::Equal));
        let spread = if ev[0] > 0.0 {
            (ev[1].max(0.0) / ev[0]).sqrt()
        } else {
            0.0
        };
        if spread < KABSCH_MIN_SPREAD {
            return Err(KabschError::Degenerate { spread });
        }
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(KabschError::Degenerate { spread: 0.0 });
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let fix = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
    let r = v * fix * u.transpose();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cb - rot * ca;
    Ok(Isometry3::from_parts(Translation3::from(t), rot))
}

/// [`kabsch_f64`] for f32 points (the sim's precision); the fit itself runs in f64.
pub fn kabsch(from: &[Vector3<f32>], to: &[Vector3<f32>]) -> Result<Isometry3<f32>, KabschError> {
    let up = |v: &[Vector3<f32>]| v.iter().map(|p| p.cast::<f64>()).collect::<Vec<_>>();
    Ok(kabsch_f64(&up(from), &up(to))?.cast::<f32>())
}
