//! `data`: episodes in memory and datasets on disk.
//!
//! - [`episode`]: `Episode { meta, steps, scene }`, per step `state_vec(): [10 + 3P]` and
//!   `action: [10]` (docs/design.md §3);
//! - [`mcap`]: one MCAP file per dataset, read back exactly, viewable in Foxglove 3D;
//! - [`summary`]: what `xdiff inspect` prints;
//! - [`synthetic`]: episodes of the right shape for tests and benches.
//!
//! Windows and normalization live with the policy, in `diffusion`.

pub mod episode;
mod foxglove;
pub mod mcap;
pub mod proto;
pub mod summary;
pub mod synthetic;

pub use episode::{
    Dataset, Embodiment, Episode, EpisodeMeta, FramePose, HAND_KEYPOINTS, Primitive, Shape, Step,
};
pub use mcap::{
    DataError, DatasetWriter, decode_dataset, encode_dataset, read_dataset, update_meta,
    write_dataset,
};
pub use summary::{DatasetSummary, EpisodeSummary, KstarSummary, quantile_sorted};
