//! xdiffusion: a pure-Rust testbed for cross-embodiment robot learning.
//!
//! Data flows one way (DESIGN §1): `sim` → `embodiment` → `task` → `expert` → `data` →
//! `diffusion` / `xdiff` → `eval` → `study`.

pub mod diffusion;
pub mod embodiment;
pub mod geometry;
pub mod sim;
