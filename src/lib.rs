//! xdiffusion: a pure-Rust testbed for cross-embodiment robot learning.
//!
//! Data flows one way (docs/design.md §1): `sim` → `embodiment` → `task` → `expert` → `data` →
//! `diffusion` / `xdiff` → `eval` → `study`.

// Joint-indexed loops over several parallel arrays read better with an index.
#![allow(clippy::needless_range_loop)]

pub mod data;
pub mod diffusion;
pub mod embodiment;
pub mod env;
pub mod eval;
pub mod expert;
pub mod fsutil;
pub mod generate;
pub mod geometry;
pub mod hash;
pub mod keyspace;
#[cfg(feature = "lerobot")]
pub mod lerobot;
pub mod limits;
pub mod method;
pub mod overrides;
pub mod plot;
pub mod policy_data;
pub mod record;
pub mod replay;
pub mod rollout;
pub mod sim;
pub mod study;
pub mod task;
pub mod trajectory;
pub mod xdiff;
