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
    validate_meta(&meta).map_err(|reason| DiffusionError::Corrupt { path, reason })?;
    Ok(meta)
}

/// The checks a loaded `checkpoint.json` must pass before anything is built from it: the
/// network fits its limits, the horizons select actions inside the predicted chunk, and the
/// normalizer has one entry per state and action dimension. A hand-edited or damaged file
/// would otherwise allocate without bound, panic on a slice, or (a normalizer cut short)
/// silently wrap its statistics around the wrong dimensions.
pub fn validate_meta(meta: &CheckpointMeta) -> std::result::Result<(), String> {
    let cfg = &meta.config;
    cfg.validate().map_err(|e| e.to_string())?;
    let shape = meta.shape;
    cfg.net.validate(&shape).map_err(|e| e.to_string())?;
    let h = cfg.horizons;
    if shape.horizon != h.t_p {
        return Err(format!(
            "shape.horizon is {} but config.horizons.t_p is {}",
            shape.horizon, h.t_p
        ));
    }
    if !shape.cond_dim.is_multiple_of(h.t_o) {
        return Err(format!(
            "shape.cond_dim {} is not T_o = {} whole observation frames",
            shape.cond_dim, h.t_o
        ));
    }
    let state_dim = shape.cond_dim / h.t_o;
    let relative = cfg.action_frame.relative_dims();
    if relative > shape.action_dim || relative > state_dim {
        // Decoding adds the current state to that many leading action dims.
        return Err(format!(
            "config.action_frame is relative in {relative} dims, but actions have {} and states {state_dim}",
            shape.action_dim
        ));
    }
    check_normalizer("normalizer.obs", &meta.normalizer.obs, state_dim)?;
    check_normalizer(
        "normalizer.action",
        &meta.normalizer.action,
        shape.action_dim,
    )?;
    let k = meta.schedule.len();
    if !(2..=usize::from(u16::MAX)).contains(&k) {
        return Err(format!("schedule has {k} steps; need 2..={}", u16::MAX));
    }
    Ok(())
}

/// `dim` entries in each table, finite, and no zero scale (unnormalizing divides by it).
fn check_normalizer(
    field: &str,
    n: &super::Normalizer,
    dim: usize,
) -> std::result::Result<(), String> {
    for (name, v) in [
        ("scale", &n.scale),
        ("offset", &n.offset),
        ("min", &n.min),
        ("max", &n.max),
    ] {
        if v.len() != dim {
            return Err(format!(
                "{field}.{name} has {} entries, the network's shape needs {dim}",
                v.len()
            ));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(format!("{field}.{name}[{i}] is not finite"));
        }
    }
    if let Some(i) = n.scale.iter().position(|&x| x == 0.0) {
        return Err(format!("{field}.scale[{i}] is 0"));
    }
    Ok(())
}

/// Checks a safetensors blob's header before burn reads it: every tensor must be `F32` (burn's
/// flex backend panics on an f16 or f64 tensor inside a module of f32 parameters) and its
/// byte range must match its shape and lie inside the file.
pub fn check_safetensors(bytes: &[u8]) -> std::result::Result<(), String> {
    check_safetensors_header(bytes).map_err(|e| match e {
        HeaderProblem::Unreadable(why) => format!("not a readable safetensors file: {why}"),
        HeaderProblem::Dtype(why) => why,
    })
}

enum HeaderProblem {
    /// The header does not describe the file.
    Unreadable(String),
    /// A well-formed tensor of a type this network cannot load.
    Dtype(String),
}

fn check_safetensors_header(bytes: &[u8]) -> std::result::Result<(), HeaderProblem> {
    use HeaderProblem::Unreadable;
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .ok_or_else(|| Unreadable("shorter than the 8-byte header length".into()))?;
    let data_start = usize::try_from(n)
        .ok()
        .and_then(|n| n.checked_add(8))
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| Unreadable(format!("header length {n} runs past the end of the file")))?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..data_start])
            .map_err(|e| Unreadable(format!("the header is not a JSON object: {e}")))?;
    let data_len = (bytes.len() - data_start) as u64;
    for (name, t) in &header {
        if name == "__metadata__" {
            continue;
        }
        let dtype = t
            .get("dtype")
            .and_then(|d| d.as_str())
            .ok_or_else(|| Unreadable(format!("tensor `{name}` has no dtype")))?;
        if dtype != "F32" {
            return Err(HeaderProblem::Dtype(format!(
                "tensor `{name}` is stored as {dtype}; this network loads F32 only"
            )));
        }
        let numel = t
            .get("shape")
            .and_then(|s| s.as_array())
            .and_then(|dims| {
                dims.iter()
                    .try_fold(1u64, |acc, d| d.as_u64().and_then(|d| acc.checked_mul(d)))
            })
            .ok_or_else(|| Unreadable(format!("tensor `{name}` has no valid shape")))?;
        let offsets = t
            .get("data_offsets")
            .and_then(|o| o.as_array())
            .and_then(|o| Some((o.first()?.as_u64()?, o.get(1)?.as_u64()?)))
            .filter(|(a, b)| a <= b && *b <= data_len)
            .ok_or_else(|| {
                Unreadable(format!("tensor `{name}` has data offsets outside the file"))
            })?;
        if numel.checked_mul(4) != Some(offsets.1 - offsets.0) {
            return Err(Unreadable(format!(
                "tensor `{name}`: {} bytes for {numel} f32 values",
                offsets.1 - offsets.0
            )));
        }
    }
    Ok(())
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
        check_safetensors(&bytes).map_err(|reason| DiffusionError::Corrupt {
            path: path.clone(),
            reason,
        })?;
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
