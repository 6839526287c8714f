//! Joint limits of the Panda: the one table the controller reads.
//!
//! Position, velocity and torque limits come from the URDF's `<limit>` tags (rapier's loader
//! imports only the positions). URDF has no acceleration tag, so those come from
//! [`ACCEL_LIMITS`], the Franka datasheet values (frankaemika docs,
//! `control-parameters-joint-panda.csv`).

use serde::Serialize;

/// Number of arm joints.
pub const N_JOINTS: usize = 7;

/// Joint acceleration limits (rad/s²), joints 1–7. The datasheet values.
pub const ACCEL_LIMITS: [f64; N_JOINTS] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];

/// Cartesian TCP speed limits of the Panda hardware: translation (m/s) and rotation (rad/s).
/// Franka's datasheet values; at lab operating speeds they never bind (see
/// [`OPERATING_TCP_SPEED`]).
pub const CARTESIAN_SPEED: f64 = 1.7;
pub const CARTESIAN_ANGULAR_SPEED: f64 = 2.5;

/// Operating TCP speed limit (m/s): what the Cartesian controller lets the TCP do by default.
///
/// A teleoperated or policy-driven Panda in a lab runs capped well below the 1.7 m/s hardware
/// limit ([`CARTESIAN_SPEED`]), and its joint limits alone would allow over 1 m/s (1.13 m/s
/// measured on a retargeted human reach). This cap is the robot's side of the speed gap
/// (docs/design.md §5): a human reaching at 0.9–1 m/s outpaces it 3–4×, while the robot experts
/// plan at ≤ 0.25 m/s and so are never limit-bound.
pub const OPERATING_TCP_SPEED: f64 = 0.3;

/// Gripper limits: each finger's stroke, and the opening speed of the whole gripper.
pub const FINGER_STROKE: f64 = 0.04;
/// franka_gripper's default speed: the opening changes at ≤ 0.1 m/s.
pub const GRIPPER_SPEED: f64 = 0.1;
/// Grasp force per finger (N). Holds a 0.3 kg object at µ = 0.5 with margin; the real
/// hand's continuous force is 70 N.
pub const GRIPPER_FORCE: f64 = 20.0;

/// Per-joint limits of the arm, in joint order 1–7.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointLimits {
    /// Lower position limit (rad).
    pub lower: [f64; N_JOINTS],
    /// Upper position limit (rad).
    pub upper: [f64; N_JOINTS],
    /// Velocity limit (rad/s).
    pub velocity: [f64; N_JOINTS],
    /// Acceleration limit (rad/s²).
    pub acceleration: [f64; N_JOINTS],
    /// Torque limit (N·m).
    pub effort: [f64; N_JOINTS],
}

impl JointLimits {
    /// Whether `q` lies within the position limits (inclusive).
    pub fn contains(&self, q: &[f64; N_JOINTS]) -> bool {
        (0..N_JOINTS).all(|i| q[i] >= self.lower[i] && q[i] <= self.upper[i])
    }

    /// The middle of each joint's range: the natural posture target.
    pub fn middle(&self) -> [f64; N_JOINTS] {
        std::array::from_fn(|i| 0.5 * (self.lower[i] + self.upper[i]))
    }
}
