//! `expert`: scripted demonstrators. A script is a list of waypoints; each body's expert turns
//! it into 10 Hz targets for its own controller.

pub mod moves;
pub mod pick;
pub mod script;

pub use script::{Script, Waypoint};
