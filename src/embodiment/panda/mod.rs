//! The Franka Panda: its description, kinematics, physical multibody and Cartesian controller.
//!
//! - [`model`]: the URDF, validated, plus the limit table;
//! - [`kinematics`]: FK, Jacobian, gravity torques and IK from the URDF joint origins;
//! - [`robot`]: the rapier multibody with torque-limited motors and a coupled gripper;
//! - [`controller`]: 10 Hz TCP targets → limit-respecting joint commands at physics rate.

pub mod controller;
pub mod kinematics;
pub mod limits;
pub mod model;
pub mod robot;

pub use controller::{CartesianController, CartesianTarget, ControlStatus, ControllerConfig};
pub use kinematics::{Chain, IkError, Q, TCP_OFFSET};
pub use limits::{JointLimits, N_JOINTS};
pub use model::{ModelError, PandaModel};
pub use robot::Panda;
