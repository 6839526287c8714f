//! The content-hash cache a cell runner stores expensive intermediate bytes in (datasets,
//! classifiers, k* tables), so that the methods of one (task, gap, seed) share them and a
//! rerun reuses them.
//!
//! An entry is `OUT/cache/<kind>-<hash>.bin`, where the hash is FNV-1a/128 of the crate
//! version, the kind, and the key's canonical JSON (object keys sorted). Entries are written
//! atomically, and each starts with a header holding the FNV-1a/128 of its payload
//! ([`seal`]), checked on every read: a damaged entry (a flipped bit) is an error naming the
//! file, never a silently different result. Within a process each key has a lock, so parallel cells compute an entry once;
//! two processes (shards on a shared disk) may both compute it, and the last rename wins with
//! the same bytes, because a cell is a pure function of its inputs.

use super::StudyError;
use crate::fsutil::write_atomic;
use indicatif::ProgressBar;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

pub use crate::hash::{canonical_json, fnv1a128};

/// The 32-hex-digit content hash of `key` under `kind`, salted with the crate version (a new
/// release may compute different bytes from the same key).
pub fn content_hash(key: &impl Serialize, kind: &str) -> Result<String, StudyError> {
    let v = serde_json::to_value(key).map_err(|e| {
        StudyError::Runner(format!(
            "cache key of kind {kind:?} does not serialize to JSON: {e}"
        ))
    })?;
    // "sealed": entries carry a content-hash header (see `seal`); files from before it have
    // other names, so they are recomputed rather than rejected.
    let text = format!(
        "xdiffusion {} sealed\0{kind}\0{}",
        env!("CARGO_PKG_VERSION"),
        canonical_json(&v)
    );
    Ok(format!("{:032x}", fnv1a128(text.as_bytes())))
}

/// First bytes of every entry, then the payload's FNV-1a/128 (16 bytes, little-endian).
const ENTRY_MAGIC: &[u8; 8] = b"xdcache1";
const HEADER_LEN: usize = ENTRY_MAGIC.len() + 16;

/// An entry's bytes: magic, payload hash, payload.
pub fn seal(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(ENTRY_MAGIC);
    out.extend_from_slice(&fnv1a128(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The payload of an entry read from `path`, if its header and hash check out.
pub fn unseal(path: &Path, mut bytes: Vec<u8>) -> Result<Vec<u8>, StudyError> {
    let damaged = |problem: String| StudyError::CellFile {
        path: path.to_path_buf(),
        problem: format!("damaged cache entry ({problem}); delete it and rerun to recompute it"),
    };
    if bytes.len() < HEADER_LEN || &bytes[..ENTRY_MAGIC.len()] != ENTRY_MAGIC {
        return Err(damaged("no xdcache1 header".into()));
    }
    let mut stored = [0u8; 16];
    stored.copy_from_slice(&bytes[ENTRY_MAGIC.len()..HEADER_LEN]);
    let stored = u128::from_le_bytes(stored);
    let found = fnv1a128(&bytes[HEADER_LEN..]);
    if stored != found {
        return Err(damaged(format!(
            "content hash {found:032x}, the header records {stored:032x}"
        )));
    }
    bytes.drain(..HEADER_LEN);
    Ok(bytes)
}

/// How often the cache computed and reused entries (in this process).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    pub computed: usize,
    pub reused: usize,
}

/// The cache of one study output directory.
#[derive(Debug)]
pub struct Cache {
    dir: PathBuf,
    locks: Mutex<HashMap<String, Arc<Mutex<()>>>>,
    computed: AtomicUsize,
    reused: AtomicUsize,
}

impl Cache {
    /// A cache in `dir` (created on first store).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            locks: Mutex::new(HashMap::new()),
            computed: AtomicUsize::new(0),
            reused: AtomicUsize::new(0),
        }
    }

    /// The directory entries live in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Counters since this cache was opened.
    pub fn stats(&self) -> CacheStats {
        CacheStats {
            computed: self.computed.load(Ordering::Relaxed),
            reused: self.reused.load(Ordering::Relaxed),
        }
    }

    /// The bytes stored for `(kind, key)`, computing them with `make` if absent.
    pub fn get_or_make(
        &self,
        key: &impl Serialize,
        kind: &str,
        make: impl FnOnce() -> Result<Vec<u8>, StudyError>,
    ) -> Result<Vec<u8>, StudyError> {
        if kind.is_empty()
            || !kind
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
        {
            return Err(StudyError::Runner(format!(
                "cache kind {kind:?} must be non-empty and use only a-z, 0-9, '-' and '_'"
            )));
        }
        let path = self.entry_path(key, kind)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let lock = {
            let mut locks = self.locks.lock().unwrap_or_else(|p| p.into_inner());
            locks.entry(name).or_default().clone()
        };
        let _held = lock.lock().unwrap_or_else(|p| p.into_inner());
        match std::fs::read(&path) {
            Ok(bytes) => {
                let payload = unseal(&path, bytes)?;
                self.reused.fetch_add(1, Ordering::Relaxed);
                return Ok(payload);
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(StudyError::Io {
                    path,
                    op: "read",
                    message: e.to_string(),
                });
            }
        }
        let bytes = make()?;
        std::fs::create_dir_all(&self.dir).map_err(|e| StudyError::Io {
            path: self.dir.clone(),
            op: "create directory",
            message: e.to_string(),
        })?;
        write_atomic(&path, &seal(&bytes))?;
        self.computed.fetch_add(1, Ordering::Relaxed);
        Ok(bytes)
    }

    /// As [`Self::get_or_make`], then `decode`s the bytes; a decoding error names the entry's
    /// file (it was stored by an older build, or damaged in a way the hash cannot see).
    pub fn get_or_make_decoded<T, E: std::fmt::Display>(
        &self,
        key: &impl Serialize,
        kind: &str,
        make: impl FnOnce() -> Result<Vec<u8>, StudyError>,
        decode: impl FnOnce(&[u8]) -> Result<T, E>,
    ) -> Result<T, StudyError> {
        let bytes = self.get_or_make(key, kind, make)?;
        decode(&bytes).map_err(|e| StudyError::CellFile {
            path: self
                .entry_path(key, kind)
                .unwrap_or_else(|_| self.dir.clone()),
            problem: format!("cache entry does not decode: {e}"),
        })
    }

    /// The file of `(kind, key)`.
    pub fn entry_path(&self, key: &impl Serialize, kind: &str) -> Result<PathBuf, StudyError> {
        Ok(self
            .dir
            .join(format!("{kind}-{}.bin", content_hash(key, kind)?)))
    }
}

/// What a runner gets besides the cell and the config: the cache and its progress bar.
pub struct CellContext<'a> {
    cache: &'a Cache,
    progress: ProgressBar,
    id: String,
}

impl<'a> CellContext<'a> {
    /// A context over `cache`; `progress` is the cell's bar (hidden in tests).
    pub fn new(cache: &'a Cache, progress: ProgressBar, id: impl Into<String>) -> Self {
        Self {
            cache,
            progress,
            id: id.into(),
        }
    }

    /// Bytes for `key` of `kind` (e.g. `"robot-demos"`), computed once by `make` and stored
    /// under `OUT/cache/<kind>-<hash>.bin`. The key must hold everything the bytes depend on.
    pub fn cached(
        &self,
        key: &impl Serialize,
        kind: &str,
        make: impl FnOnce() -> Result<Vec<u8>, StudyError>,
    ) -> Result<Vec<u8>, StudyError> {
        self.cache.get_or_make(key, kind, make)
    }

    /// [`Self::cached`], decoded by `decode`; decoding errors name the entry's file.
    pub fn cached_decoded<T, E: std::fmt::Display>(
        &self,
        key: &impl Serialize,
        kind: &str,
        make: impl FnOnce() -> Result<Vec<u8>, StudyError>,
        decode: impl FnOnce(&[u8]) -> Result<T, E>,
    ) -> Result<T, StudyError> {
        self.cache.get_or_make_decoded(key, kind, make, decode)
    }

    /// The cell's progress bar: set a message per stage, or a length and position.
    pub fn progress(&self) -> &ProgressBar {
        &self.progress
    }

    /// Shows `stage` ("generating human demos", "training naive", ...) on the cell's bar.
    pub fn stage(&self, stage: impl Into<String>) {
        self.progress.set_message(stage.into());
    }

    /// The cell id (`push-plate_g0.5_naive_s0`).
    pub fn cell_id(&self) -> &str {
        &self.id
    }
}
