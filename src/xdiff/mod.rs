//! X-Diffusion (docs/design.md §9): the noise-level classifier c_φ(k, A^k, s) → P(robot) and the
//! per-sample k* it yields.
//!
//! Shapes: a human sample is one window, `obs: [T_o·S]`, `actions: [T_p·A]` (raw units,
//! normalized inside by the policy's `ObsActNormalizer`); a k* curve is `[K]`.
//! - [`classifier`]: training (balanced BCE, k uniform), the held-out accuracy-by-k curve and
//!   batched inference;
//! - [`kstar`]: M-averaged curves over all K steps, k* at τ = 0.5 − ε, and summaries;
//! - `motion`: the planar rigid motion (turn and shift) of the classifier's training samples.

pub mod classifier;
pub mod crossfit;
pub mod kstar;
mod motion;

pub use motion::WindowFrames;
