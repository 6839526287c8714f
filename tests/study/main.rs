//! Integration tests of one area, one test binary: the gap study: gap configuration, the harness,
//! the robot-demo axis, x-diffusion against robot-only. Each file is a module; `cargo test
//! --release --test study` runs them all, `cargo test --release --test study <module>::` one
//! file's (docs/experiments/tools.md).

mod gap_config;
mod robot_demos;
mod study_gap;
mod study_harness;
