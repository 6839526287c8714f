//! `expert`: scripted demonstrators. A script is a list of waypoints; each body's expert turns
//! it into 10 Hz targets for its own controller.

pub mod human;
pub mod moves;
pub mod pick;
pub mod script;
pub mod tabletop;
pub mod twin;

pub use script::{Script, Waypoint};
