//! Integration tests of one area, one test binary: the diffusion policy, the methods (gating,
//! keypoints), k*, the replay grip, the stepping env. Each file is a module; `cargo test --release
//! --test policy` runs them all, `cargo test --release --test policy <module>::` one file's
//! (docs/experiments/tools.md).

mod diffusion_core;
mod diffusion_train;
mod env_step;
mod method_gating;
mod method_keypoints;
mod replay_grip;
mod xdiff_kstar;
mod xdiff_motion;
