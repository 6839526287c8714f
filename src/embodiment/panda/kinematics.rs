//! Panda kinematics from the URDF joint origins: FK, the TCP Jacobian, gravity torques and IK.
//!
//! This is the controller's model of the arm, in f64. It is read from the same URDF that rapier
//! loads, so the controller and the physics agree by construction; `tests/physics/panda_fk.rs`
//! checks both against an independent Craig-DH implementation.

use super::limits::{JointLimits, N_JOINTS};
use nalgebra::{Isometry3, Matrix6, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};

pub type Q = [f64; N_JOINTS];
pub type Jacobian = SMatrix<f64, 6, N_JOINTS>;

/// Distance of the TCP beyond the hand frame, along the hand's z (franka_hand.xacro).
pub const TCP_OFFSET: f64 = 0.1034;

/// A rigid body of the chain: mass (kg) and centre of mass in its link frame.
#[derive(Clone, Debug)]
pub struct LinkMass {
    pub mass: f64,
    pub com: Vector3<f64>,
}

/// The serial chain base → joint 1..7 → hand → TCP.
#[derive(Clone, Debug)]
pub struct Chain {
    /// Parent-link → joint-frame transform of each revolute joint (URDF `<origin>`).
    pub joint_origins: [Isometry3<f64>; N_JOINTS],
    /// Rotation axis of each joint in its joint frame (URDF `<axis>`, unit).
    pub axes: [Vector3<f64>; N_JOINTS],
    /// link7 → hand (the fixed `panda_hand_joint`).
    pub hand_origin: Isometry3<f64>,
    /// hand → TCP.
    pub tcp_offset: Isometry3<f64>,
    /// Masses of link1..link7, each in its own frame; link7's includes the hand and fingers.
    pub link_masses: [LinkMass; N_JOINTS],
}

/// Poses of every joint frame plus the TCP for one configuration.
pub struct ChainPoses {
    pub joints: [Isometry3<f64>; N_JOINTS],
    pub hand: Isometry3<f64>,
    pub tcp: Isometry3<f64>,
}

/// Options of the numerical IK.
#[derive(Clone, Debug)]
pub struct IkOptions {
    /// Accepted position error (m).
    pub pos_tol: f64,
    /// Accepted orientation error (rad).
    pub rot_tol: f64,
    /// Iterations per start.
    pub iterations: usize,
    /// Damping of the least-squares step.
    pub damping: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            pos_tol: 1e-4,
            rot_tol: 1e-3,
            iterations: 200,
            damping: 0.05,
        }
    }
}

/// Why IK found no solution.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error(
        "unreachable: no joint configuration within limits puts the TCP at the target \
         (best residual {pos_err_m:.4} m, {rot_err_rad:.4} rad; the Panda reaches about 0.855 m \
         from joint 2)"
    )]
    Unreachable { pos_err_m: f64, rot_err_rad: f64 },
}

impl Chain {
    /// Poses of the joint frames (after each joint's rotation), the hand and the TCP.
    pub fn poses(&self, q: &Q) -> ChainPoses {
        let mut t = Isometry3::identity();
        let mut joints = [Isometry3::identity(); N_JOINTS];
        for i in 0..N_JOINTS {
            let axis = nalgebra::Unit::new_unchecked(self.axes[i]);
            t = t * self.joint_origins[i] * UnitQuaternion::from_axis_angle(&axis, q[i]);
            joints[i] = t;
        }
        let hand = t * self.hand_origin;
        let tcp = hand * self.tcp_offset;
        ChainPoses { joints, hand, tcp }
    }

    /// TCP pose in the base frame.
    pub fn fk(&self, q: &Q) -> Isometry3<f64> {
        self.poses(q).tcp
    }

    /// Geometric Jacobian of the TCP: rows (v, ω) in the base frame.
    pub fn jacobian(&self, q: &Q) -> (Isometry3<f64>, Jacobian) {
        let p = self.poses(q);
        let tip = p.tcp.translation.vector;
        let mut j = Jacobian::zeros();
        for i in 0..N_JOINTS {
            let z = p.joints[i].rotation * self.axes[i];
            let r = tip - p.joints[i].translation.vector;
            let v = z.cross(&r);
            for k in 0..3 {
                j[(k, i)] = v[k];
                j[(k + 3, i)] = z[k];
            }
        }
        (p.tcp, j)
    }

    /// Joint torques that hold the arm still against gravity `g` (m/s², along -z).
    pub fn gravity_torques(&self, q: &Q, g: f64) -> Q {
        let p = self.poses(q);
        let coms: [Vector3<f64>; N_JOINTS] =
            std::array::from_fn(|j| p.joints[j] * nalgebra::Point3::from(self.link_masses[j].com))
                .map(|pt| pt.coords);
        let weight = Vector3::new(0.0, 0.0, -g);
        std::array::from_fn(|i| {
            let z = p.joints[i].rotation * self.axes[i];
            let o = p.joints[i].translation.vector;
            // τ_i = -z_i · Σ_{j ≥ i} (c_j − o_i) × m_j g : the torque the motor must supply.
            let m: Vector3<f64> = (i..N_JOINTS)
                .map(|j| (coms[j] - o).cross(&(weight * self.link_masses[j].mass)))
                .sum();
            -z.dot(&m)
        })
    }

    /// Damped-least-squares IK with joint-limit clamping, tried from `starts` in order.
    /// Returns the first solution within tolerance, or the best residual as an error.
    pub fn ik(
        &self,
        target: &Isometry3<f64>,
        limits: &JointLimits,
        starts: &[Q],
        opts: &IkOptions,
    ) -> Result<Q, IkError> {
        let mut best = (f64::INFINITY, f64::INFINITY);
        for start in starts {
            let mut q = *start;
            for _ in 0..opts.iterations {
                let (x, j) = self.jacobian(&q);
                let e = pose_error(target, &x);
                let (pe, re) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
                if pe < opts.pos_tol && re < opts.rot_tol {
                    return Ok(q);
                }
                let dq = dls_step(&j, &e, opts.damping);
                for i in 0..N_JOINTS {
                    q[i] = (q[i] + dq[i]).clamp(limits.lower[i], limits.upper[i]);
                }
            }
            let e = pose_error(target, &self.fk(&q));
            let (pe, re) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            if pe < opts.pos_tol && re < opts.rot_tol {
                return Ok(q);
            }
            if pe + 0.1 * re < best.0 + 0.1 * best.1 {
                best = (pe, re);
            }
        }
        Err(IkError::Unreachable {
            pos_err_m: best.0,
            rot_err_rad: best.1,
        })
    }
}

/// Twist that takes `from` to `to`: position difference and rotation vector, base frame.
pub fn pose_error(to: &Isometry3<f64>, from: &Isometry3<f64>) -> SVector<f64, 6> {
    let dp = to.translation.vector - from.translation.vector;
    let dr = (to.rotation * from.rotation.inverse()).scaled_axis();
    SVector::<f64, 6>::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e: the damped pseudo-inverse step, well-behaved at singularities.
pub fn dls_step(j: &Jacobian, e: &SVector<f64, 6>, damping: f64) -> SVector<f64, N_JOINTS> {
    let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * (damping * damping);
    match jjt.cholesky() {
        Some(c) => j.transpose() * c.solve(e),
        None => SVector::zeros(),
    }
}

/// An isometry from a URDF origin (xyz, rpy with URDF's fixed-axis X-Y-Z convention).
pub fn urdf_origin(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}
