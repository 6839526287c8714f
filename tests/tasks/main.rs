//! Integration tests of one area, one test binary: the five tasks: scenes, robot and human experts,
//! success checks, determinism. Each file is a module; `cargo test --release --test tasks` runs
//! them all, `cargo test --release --test tasks <module>::` one file's (docs/experiments/tools.md).

mod scene_edits;
mod task_bottle_upright;
mod task_close_drawer;
mod task_close_drawer_human;
mod task_determinism;
mod task_expert_stats;
mod task_experts;
mod task_human;
mod task_mug_on_rack;
mod task_serve_egg;
mod task_serve_egg_human;
mod task_twin;
