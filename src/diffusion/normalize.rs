//! Per-dimension min–max normalization to [−1, 1] (the reference `LinearNormalizer`, mode
//! `limits`, range_eps 1e-4; docs/design.md §8).
//!
//! `x_n = x · scale + offset` with `scale = 2 / (max − min)`, `offset = −1 − scale · min`.
//! Dimensions whose range is below `range_eps` are shifted but not scaled (`scale = 1`,
//! `offset = −min`), which maps a constant dimension to 0 as the reference does.

use serde::{Deserialize, Serialize};

use super::window::{EpisodeData, Window};
use super::{DiffusionError, Result};

/// The reference's threshold below which a dimension counts as constant.
pub const RANGE_EPS: f32 = 1e-4;

/// Fitted per-dimension affine map for vectors of length `dim`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Multiplier per dimension.
    pub scale: Vec<f32>,
    /// Offset per dimension.
    pub offset: Vec<f32>,
    /// Fitted minimum per dimension (kept for inspection, as the reference does).
    pub min: Vec<f32>,
    /// Fitted maximum per dimension.
    pub max: Vec<f32>,
}

impl Normalizer {
    /// Fits on rows of length `dim`. Errors on an empty set, a ragged row or a non-finite value,
    /// naming `field`.
    pub fn fit<'a>(
        rows: impl IntoIterator<Item = &'a [f32]>,
        dim: usize,
        field: &str,
    ) -> Result<Self> {
        let mut min = vec![f32::INFINITY; dim];
        let mut max = vec![f32::NEG_INFINITY; dim];
        let mut n = 0usize;
        for (i, r) in rows.into_iter().enumerate() {
            if r.len() != dim {
                return Err(DiffusionError::data(
                    field,
                    format!("row {i} has {} values, expected {dim}", r.len()),
                ));
            }
            for (d, &v) in r.iter().enumerate() {
                if !v.is_finite() {
                    return Err(DiffusionError::data(
                        field,
                        format!("row {i} dim {d} is not finite ({v})"),
                    ));
                }
                min[d] = min[d].min(v);
                max[d] = max[d].max(v);
            }
            n += 1;
        }
        if n == 0 {
            return Err(DiffusionError::data(
                field,
                "no rows to fit the normalizer on",
            ));
        }
        let mut scale = vec![1.0; dim];
        let mut offset = vec![0.0; dim];
        for d in 0..dim {
            let range = max[d] - min[d];
            if range < RANGE_EPS {
                // Constant dim: shift it to 0 without amplifying noise.
                scale[d] = 1.0;
                offset[d] = -min[d];
            } else {
                scale[d] = 2.0 / range;
                offset[d] = -1.0 - scale[d] * min[d];
            }
        }
        Ok(Self {
            scale,
            offset,
            min,
            max,
        })
    }

    /// Leaves `dims` as they are (scale 1, offset 0): for values already bounded in [−1, 1],
    /// such as the 6D rotation. Min–max on them would blow a few mrad of tracking jitter up to
    /// the full [−1, 1] range, and the network would spend its capacity fitting that noise
    /// (the reference's robomimic-abs convention; docs/design.md §8).
    pub fn with_identity(mut self, dims: &[usize]) -> Self {
        let n = self.dim();
        for &d in dims.iter().filter(|&&d| d < n) {
            self.scale[d] = 1.0;
            self.offset[d] = 0.0;
        }
        self
    }

    /// Vector length this normalizer was fitted for.
    pub fn dim(&self) -> usize {
        self.scale.len()
    }

    /// The map of the first `n` dims (all of them if there are fewer).
    pub fn leading(&self, n: usize) -> Self {
        let cut = |v: &[f32]| v[..n.min(v.len())].to_vec();
        Self {
            scale: cut(&self.scale),
            offset: cut(&self.offset),
            min: cut(&self.min),
            max: cut(&self.max),
        }
    }

    /// The normalized value of raw `v` in dim `i`.
    #[inline]
    pub fn normalize_at(&self, i: usize, v: f32) -> f32 {
        v * self.scale[i] + self.offset[i]
    }

    /// The raw value of normalized `v` in dim `i` (inverse of [`Self::normalize_at`]).
    #[inline]
    pub fn unnormalize_at(&self, i: usize, v: f32) -> f32 {
        (v - self.offset[i]) / self.scale[i]
    }

    /// Normalizes a flat buffer of whole rows in place.
    pub fn normalize(&self, x: &mut [f32]) {
        let d = self.dim();
        for (i, v) in x.iter_mut().enumerate() {
            *v = self.normalize_at(i % d, *v);
        }
    }

    /// Inverse of [`Self::normalize`], in place.
    pub fn unnormalize(&self, x: &mut [f32]) {
        let d = self.dim();
        for (i, v) in x.iter_mut().enumerate() {
            *v = self.unnormalize_at(i % d, *v);
        }
    }
}

/// The pair stored in every checkpoint: one map for states (obs), one for actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsActNormalizer {
    /// For state vectors `[S]`.
    pub obs: Normalizer,
    /// For action vectors `[A]`.
    pub action: Normalizer,
}

impl ObsActNormalizer {
    /// Fits on every frame of the training episodes (the reference fits on the whole buffer).
    pub fn fit(episodes: &[EpisodeData]) -> Result<Self> {
        let s = episodes
            .first()
            .and_then(|e| e.states.first())
            .map(|v| v.len())
            .ok_or_else(|| {
                DiffusionError::data("episodes", "no episodes or empty first episode")
            })?;
        let a = episodes
            .first()
            .and_then(|e| e.actions.first())
            .map(|v| v.len())
            .ok_or_else(|| DiffusionError::data("episodes", "first episode has no actions"))?;
        let obs = Normalizer::fit(
            episodes
                .iter()
                .flat_map(|e| e.states.iter().map(|v| v.as_slice())),
            s,
            "episodes.states",
        )?;
        let action = Normalizer::fit(
            episodes
                .iter()
                .flat_map(|e| e.actions.iter().map(|v| v.as_slice())),
            a,
            "episodes.actions",
        )?;
        Ok(Self { obs, action })
    }
    /// Fits on training windows as the network will see them (after an
    /// [`super::window::ActionFrame`] has been applied): every observation frame and every
    /// action frame. Edge-padded duplicates do not move a min–max fit.
    /// `identity` dims (indices into both the state and the action, which share the proprio
    /// prefix) are left unscaled, see [`Normalizer::with_identity`].
    pub fn fit_windows(windows: &[Window], s: usize, a: usize, identity: &[usize]) -> Result<Self> {
        if windows.is_empty() {
            return Err(DiffusionError::data("windows", "no windows to fit on"));
        }
        let obs = Normalizer::fit(
            windows.iter().flat_map(|w| w.obs.chunks(s)),
            s,
            "windows.obs",
        )?
        .with_identity(identity);
        let action = Normalizer::fit(
            windows.iter().flat_map(|w| w.actions.chunks(a)),
            a,
            "windows.actions",
        )?
        .with_identity(identity);
        Ok(Self { obs, action })
    }
}
