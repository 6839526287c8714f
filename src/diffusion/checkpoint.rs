//! Checkpoints: a directory holding safetensors weights and one JSON file.
//!
//! ```text
//! DIR/checkpoint.json      config, shape, normalizer, schedule, step, RNG state, file hashes
//! DIR/ema.safetensors      the EMA weights (what a policy loads)
//! DIR/model.safetensors    the online weights   ┐ training state, for bit-identical resume
//! DIR/adam_m.safetensors   AdamW first moment   │
//! DIR/adam_v.safetensors   AdamW second moment  ┘
//! ```
//! Every file is written atomically, the JSON last; it records each file's length and FNV-1a
//! hash, so a crash between renames or a damaged file is reported, never loaded silently.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::denoiser::NetShape;
use super::normalize::ObsActNormalizer;
use super::schedule::NoiseSchedule;
use super::train::TrainConfig;
use super::{DiffusionError, Result, fnv1a, write_atomic};

/// Name of the metadata file inside a checkpoint directory.
pub const META_FILE: &str = "checkpoint.json";
/// Bumped when the layout changes.
pub const FORMAT_VERSION: u32 = 1;

/// The RNG state: every draw is a ChaCha8 stream keyed by `(seed, domain, step)`, so the
/// seed and the next step are the whole state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    /// Generator family.
    pub algorithm: String,
    /// Run seed.
    pub seed: u64,
    /// The step whose draws come next.
    pub next_step: u64,
}

/// One weight file and its integrity data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FileEntry {
    /// Blob name (`ema`, `model`, `adam_m`, `adam_v`).
    pub name: String,
    /// File name inside the directory.
    pub file: String,
    /// Length in bytes.
    pub bytes: u64,
    /// FNV-1a 64 of the contents, hex.
    pub fnv1a: String,
}

/// Contents of `checkpoint.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Layout version.
    pub format_version: u32,
    /// `xdiffusion` version that wrote it.
    pub crate_version: String,
    /// The resolved training config.
    pub config: TrainConfig,
    /// Network shape.
    pub shape: NetShape,
    /// Normalizer statistics.
    pub normalizer: ObsActNormalizer,
    /// Schedule tables (β, α, ᾱ).
    pub schedule: NoiseSchedule,
    /// Trainer steps completed.
    pub step: u64,
    /// AdamW steps taken (differs from `step` when a batch had no counted sample).
    pub adam_step: u64,
    /// Trainable parameters.
    pub params: usize,
    /// RNG state.
    pub rng: RngState,
    /// Fingerprint of the normalized training data and gates.
    pub data_fingerprint: String,
    /// Counted samples so far (for the admitted-share log).
    pub counted_total: u64,
    /// Drawn samples so far.
    pub drawn_total: u64,
    /// Weight files.
    pub files: Vec<FileEntry>,
}

impl CheckpointMeta {
    /// Metadata for a trainer's state; `files` is filled in by [`write`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        cfg: &TrainConfig,
        shape: NetShape,
        norm: &ObsActNormalizer,
        schedule: &NoiseSchedule,
        step: u64,
        adam_step: u64,
        params: usize,
        data_fingerprint: String,
        counted_total: u64,
        drawn_total: u64,
    ) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            config: cfg.clone(),
            shape,
            normalizer: norm.clone(),
            schedule: schedule.clone(),
            step,
            adam_step,
            params,
            rng: RngState {
                algorithm: "chacha8/stream-per-step".into(),
                seed: cfg.seed,
                next_step: step,
            },
            data_fingerprint,
            counted_total,
            drawn_total,
            files: Vec::new(),
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DiffusionError + '_ {
    move |source| DiffusionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes the blobs, then the JSON (the commit point).
pub fn write(dir: &Path, mut meta: CheckpointMeta, blobs: &[(String, Vec<u8>)]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    meta.files.clear();
    for (name, bytes) in blobs {
        let file = format!("{name}.safetensors");
        write_atomic(dir.join(&file), bytes)?;
        meta.files.push(FileEntry {
            name: name.clone(),
            file,
            bytes: bytes.len() as u64,
            fnv1a: format!("{:016x}", fnv1a(bytes)),
        });
    }
    let path = dir.join(META_FILE);
    let json = serde_json::to_vec_pretty(&meta).map_err(|source| DiffusionError::Json {
        path: path.clone(),
        source,
    })?;
    Ok(write_atomic(&path, &json)?)
}

/// Reads and parses `checkpoint.json`.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    let path = dir.join(META_FILE);
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    let meta: CheckpointMeta =
        serde_json::from_slice(&bytes).map_err(|source| DiffusionError::Json {
            path: path.clone(),
            source,
        })?;
    if meta.format_version != FORMAT_VERSION {
        return Err(DiffusionError::Mismatch {
            path,
            field: "format_version".into(),
            found: meta.format_version.to_string(),
            expected: FORMAT_VERSION.to_string(),
        });
    }
    Ok(meta)
}

/// Reads the weight files the JSON lists (only `ema` unless `train_state`), checking length
/// and hash of each.
pub fn read_blobs(
    dir: &Path,
    meta: &CheckpointMeta,
    train_state: bool,
) -> Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    for f in &meta.files {
        if !train_state && f.name != "ema" {
            continue;
        }
        let path: PathBuf = dir.join(&f.file);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        if bytes.len() as u64 != f.bytes || format!("{:016x}", fnv1a(&bytes)) != f.fnv1a {
            return Err(DiffusionError::Corrupt {
                path,
                reason: format!(
                    "{} bytes with hash {:016x}, but {META_FILE} records {} bytes with hash {}",
                    bytes.len(),
                    fnv1a(&bytes),
                    f.bytes,
                    f.fnv1a
                ),
            });
        }
        out.push((f.name.clone(), bytes));
    }
    let want = if train_state { 4 } else { 1 };
    if out.len() != want {
        return Err(DiffusionError::Corrupt {
            path: dir.join(META_FILE),
            reason: format!("lists {} of the {want} weight files needed", out.len()),
        });
    }
    Ok(out)
}

/// Errors with the first top-level config field that differs.
pub fn check_config(dir: &Path, found: &TrainConfig, expected: &TrainConfig) -> Result<()> {
    if found == expected {
        return Ok(());
    }
    let path = dir.join(META_FILE);
    let (f, e) = (
        serde_json::to_value(found).unwrap_or_default(),
        serde_json::to_value(expected).unwrap_or_default(),
    );
    if let (Some(fo), Some(eo)) = (f.as_object(), e.as_object()) {
        for (k, ev) in eo {
            let fv = fo.get(k).cloned().unwrap_or_default();
            if &fv != ev {
                return Err(DiffusionError::Mismatch {
                    path,
                    field: format!("config.{k}"),
                    found: fv.to_string(),
                    expected: ev.to_string(),
                });
            }
        }
    }
    Err(DiffusionError::Mismatch {
        path,
        field: "config".into(),
        found: format!("{found:?}"),
        expected: format!("{expected:?}"),
    })
}
