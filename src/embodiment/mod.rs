//! `embodiment`: the bodies that act in the sim, and the one representation they share.
//!
//! Both the Panda and the human hand report a [`Proprio`]; the difference between them is in the
//! data they produce, not in the code that learns from it (docs/design.md §3).

pub mod gap;
pub mod hand;
pub mod keypoints;
pub mod panda;
pub mod proprio;
pub mod retarget;

pub use proprio::Proprio;
