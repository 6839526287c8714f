//! `hand`: the synthetic adult right hand of docs/design.md §4 — a floating wrist on six motorised
//! carrier DoFs, a palm, a thumb with a 2-DoF CMC (palmar abduction, flexion/opposition), MCP
//! and IP, and index and middle fingers with MCP, PIP and DIP (10 finger DoFs, force-limited).
//!
//! Ring and pinky are left out of the physics (no bodies, no contacts) and reported in the
//! keypoints only, posed like the middle finger (see `embodiments/human_hand.toml`).
//!
//! - [`HandSpec`]: geometry, joints, gains and synergies as data, with plain-nalgebra FK;
//! - [`Hand`]: the rapier bodies and joints in one [`crate::sim::Sim`];
//! - [`HandController`]: minimum-jerk wrist plans and synergy fingers, with [`pinch_wrist`] and
//!   [`side_wrist`] to aim the wrist at an object;
//! - [`Tremor`] and the [`MinJerkSegment`] plan builders (`hold_for`, `chain`, `overshoot`):
//!   the style knobs of the embodiment gap as wrist motion.
//!
//! Hand frame: x distal, z palmar, y = z × x (ulnar for a right hand).

mod control;
mod model;
mod spec;
mod style;

pub use control::{
    HandControlConfig, HandController, MIN_SEGMENT_S, MinJerkSegment, Synergy, WristCommand,
    pinch_wrist, side_wrist,
};
pub use model::{Hand, carrier_coords, palm_rest_rotation, wrist_from_coords};
pub use spec::{
    CarrierSpec, FINGER_NAMES, FingerCommon, FingerSpec, HandSpec, JointSpec, PalmSpec, Placements,
    SYNERGY_NAMES, SynergySpec,
};
pub use style::{TREMOR_BAND_HZ, Tremor};

/// What can go wrong building or loading the hand.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    #[error("cannot read hand spec {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot parse hand spec {path}: {message}")]
    Parse { path: String, message: String },
    #[error("invalid hand spec {path}: {message}")]
    Invalid { path: String, message: String },
    #[error("hand build failed: {0}")]
    Build(&'static str),
    #[error("hand DoF vector has {got} values, the hand has {expected} finger DoFs")]
    DofCount { expected: usize, got: usize },
    /// The initial pose puts a hand collider inside another collider (e.g. the object it is
    /// meant to grasp): contacts would explode on the first step.
    #[error("the hand's initial pose overlaps collider {0}; move the wrist or open the fingers")]
    InitialOverlap(String),
}
