//! Integration tests of one area, one test binary: the Panda model and controller, the human hand
//! (model, control, grasp, retargeting, speed gap), geometry and recorded primitives. Each file is
//! a module; `cargo test --release --test physics` runs them all, `cargo test --release --test
//! physics <module>::` one file's (docs/experiments/tools.md).

#[path = "../common/mod.rs"]
mod common;

mod geometry_kabsch;
mod hand_control;
mod hand_grasp;
mod hand_model;
mod hand_retarget;
mod hand_speed_gap;
mod panda_control;
mod panda_fk;
mod panda_grasp;
mod panda_model;
mod record_primitives;
