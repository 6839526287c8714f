//! Planar shift augmentation of the classifier's training samples.
//!
//! Why: the scenes spread their start poses wide on purpose (docs/design.md §4), so 5 robot
//! demos, 3 per cross-fitting fold, leave most of the table unseen. A classifier that can read
//! absolute positions can then lean on *where* the robot demos were rather than *how* the
//! robot moves. On some data seeds the g = 0 humans read "human" by where their drawer stood.
//! The held-out robot null cannot see that when all the robot demos lie on one side
//! (docs/experiments/instrument.md, "Session 18").
//!
//! The remedy moves each training sample's whole scene by one random planar offset
//! (dx, dy) ∈ [−r, r]². That covers the grasp point, every keypoint and the whole action chunk.
//! Every relative quantity (speeds, grasp frame, width, offsets to the objects) is unchanged,
//! and absolute position is blurred on the scale r. Heights are left alone: the table does not
//! move. Only training samples are shifted. Checkpoint selection and every reported curve use
//! the recorded windows.

use super::classifier::{Result, XdiffError};
use crate::diffusion::ObsActNormalizer;
use crate::policy_data::planar_position_dims;
use chacha20::ChaCha8Rng;
use rand::RngExt;

/// Per-dimension effect of a 1 m shift along world x and y, in normalized units.
#[derive(Clone, Debug)]
pub(crate) struct PlanarShift {
    radius: f32,
    /// `[S]`: per state dimension (the window's obs repeats it every frame).
    obs: Vec<[f32; 2]>,
    /// `[A]`: per action dimension.
    act: Vec<[f32; 2]>,
}

impl PlanarShift {
    /// `None` when `radius` is 0. Otherwise the state and action dims of `norm` must be the
    /// unified layout ([`planar_position_dims`]), since that says which dims are positions.
    pub(crate) fn new(radius: f32, norm: &ObsActNormalizer) -> Result<Option<Self>> {
        if radius == 0.0 {
            return Ok(None);
        }
        let field = "classifier.shift_m";
        let layout = |what: &str, dims: Option<Vec<[usize; 2]>>| {
            dims.ok_or_else(|| {
                XdiffError::config(
                    field,
                    format!(
                        "needs the unified {what} layout (proprio ⊕ keypoints) to know which \
                         dims are positions; set it to 0 for other data"
                    ),
                )
            })
        };
        let coefficients = |dims: &[[usize; 2]], scale: &[f32]| {
            let mut c = vec![[0.0; 2]; scale.len()];
            for [x, y] in dims {
                c[*x][0] = scale[*x];
                c[*y][1] = scale[*y];
            }
            c
        };
        let s = layout("state", planar_position_dims(norm.obs.dim(), true))?;
        let a = layout("action", planar_position_dims(norm.action.dim(), false))?;
        Ok(Some(Self {
            radius,
            obs: coefficients(&s, &norm.obs.scale),
            act: coefficients(&a, &norm.action.scale),
        }))
    }

    /// One sample's offset (m), drawn from `rng`.
    pub(crate) fn draw(&self, rng: &mut ChaCha8Rng) -> [f32; 2] {
        let r = self.radius;
        [rng.random_range(-r..=r), rng.random_range(-r..=r)]
    }

    /// Shifts a normalized action chunk, `[T_p · A]`, by `d` (m) in place. `gain` is the
    /// noising's √ᾱ_k when the chunk is already noised: noising is affine, so shifting after it
    /// by √ᾱ_k · d equals shifting the clean chunk by d.
    pub(crate) fn shift_actions(&self, chunk: &mut [f32], d: [f32; 2], gain: f32) {
        shift(chunk, &self.act, d, gain);
    }

    /// The same for a normalized observation stack, `[T_o · S]` (`gain` 1 if it is clean).
    pub(crate) fn shift_obs(&self, obs: &mut [f32], d: [f32; 2], gain: f32) {
        shift(obs, &self.obs, d, gain);
    }
}

fn shift(v: &mut [f32], per_dim: &[[f32; 2]], d: [f32; 2], gain: f32) {
    let d = [gain * d[0], gain * d[1]];
    for (x, c) in v.iter_mut().zip(per_dim.iter().cycle()) {
        *x += c[0] * d[0] + c[1] * d[1];
    }
}
