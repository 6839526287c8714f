//! The diffusion policy core (docs/design.md §8): schedules, samplers, denoisers, data windows,
//! normalization, training, checkpoints and a batched policy.
//!
//! Shapes used throughout (host buffers are row-major `f32`):
//! - actions / noised chunks `x: [B, T_p, A]`,
//! - observation condition `cond: [B, T_o * S]`, time-major (all of frame 0, then frame 1),
//! - noise step `k: [B]`, integer in `0..K`.
//!
//! One job per module:
//! - [`schedule`]: β/α/ᾱ tables and the forward process;
//! - [`sampler`]: DDPM and DDIM reverse steps, over any [`sampler::EpsModel`];
//! - [`denoiser`]: the backend-neutral [`Denoiser`] trait and the network configs;
//! - [`burn_net`]: the burn implementation (U-Net, residual MLP, AdamW, clip, EMA);
//! - [`window`]: training windows from episodes, edge-padded like the reference;
//! - [`normalize`]: per-dimension min–max to [−1, 1];
//! - [`train`]: the trainer with per-sample gating, profiles and progress;
//! - [`checkpoint`]: atomic safetensors + JSON checkpoints;
//! - [`policy`]: batched action-chunk prediction for rollouts.

pub mod burn_net;
pub mod checkpoint;
pub mod denoiser;
pub mod normalize;
pub mod policy;
pub mod sampler;
pub mod schedule;
pub mod train;
pub mod window;

pub use denoiser::{
    Denoiser, DenoiserConfig, MlpConfig, NetShape, Prediction, UnetConfig, Weights,
};
pub use normalize::{Normalizer, ObsActNormalizer};
pub use policy::Policy;
pub use sampler::{SamplerConfig, SamplerKind};
pub use schedule::{BetaSchedule, NoiseSchedule};
pub use train::{GateSampling, Profile, TrainConfig, TrainReport, TrainSet, Trainer};
pub use window::{ActionFrame, EpisodeData, GripAction, Horizons, ObsFrame, Window};

use std::path::PathBuf;

/// Number of diffusion steps K (docs/design.md §8).
pub const K: usize = 100;

/// Everything that can go wrong in the diffusion core. Messages name the knob, field or file.
#[derive(Debug, thiserror::Error)]
pub enum DiffusionError {
    /// A configuration value is out of its valid range.
    #[error("invalid config `{field}`: {reason}")]
    Config { field: String, reason: String },
    /// Input data has the wrong shape or contents.
    #[error("invalid data `{field}`: {reason}")]
    Data { field: String, reason: String },
    /// The training loss (or gradient norm) stopped being finite.
    #[error(
        "training diverged at step {step}: {what} = {value} is not finite; the last good checkpoint (if any) was kept"
    )]
    NonFinite { step: u64, what: String, value: f32 },
    /// File system error, with the path involved.
    #[error("i/o error on {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An atomic write failed; the previous file, if any, is intact.
    #[error(transparent)]
    Write(#[from] crate::fsutil::FsError),
    /// A checkpoint file is damaged or not what the JSON says it is.
    #[error("corrupt checkpoint file {path}: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// A checkpoint does not match the configuration it is loaded into.
    #[error(
        "checkpoint {path} does not match: `{field}` is {found} in the checkpoint, expected {expected}"
    )]
    Mismatch {
        path: PathBuf,
        field: String,
        found: String,
        expected: String,
    },
    /// A count or size beyond its named limit ([`crate::limits`]).
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
    /// JSON (de)serialization failed.
    #[error("json error in {path}: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
}

impl DiffusionError {
    pub(crate) fn config(field: &str, reason: impl Into<String>) -> Self {
        Self::Config {
            field: field.to_string(),
            reason: reason.into(),
        }
    }
    pub(crate) fn data(field: &str, reason: impl Into<String>) -> Self {
        Self::Data {
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// Result alias for the diffusion core.
pub type Result<T, E = DiffusionError> = std::result::Result<T, E>;

/// Atomic file writes (temp file, fsync, rename), shared with the rest of the crate.
pub(crate) use crate::fsutil::write_atomic;

/// FNV-1a 64-bit hash: a dependency-free fingerprint for checkpoint files and datasets.
pub(crate) use crate::hash::fnv1a64 as fnv1a;
