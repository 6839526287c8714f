//! Atomic file writes: a reader of `path` sees either the old file or the complete new one,
//! never a half-written file.
//!
//! The data goes to `<name>.tmp-<pid>-<n>` in the *same directory* (a rename is only atomic
//! within one file system), is flushed and `fsync`ed, and is then renamed over `path`. `n` is a
//! per-process counter, so two threads writing the same target never share a temp file. If the
//! write fails, panics, or the [`AtomicFile`] is dropped without [`AtomicFile::commit`], the temp
//! file is removed and `path` is untouched.
//!
//! Datasets, checkpoints and study results all go through here.

use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A file-system failure, naming the path that failed.
#[derive(Debug, thiserror::Error)]
pub enum FsError {
    #[error("{path}: cannot {op}: {error}")]
    Io {
        path: PathBuf,
        /// What was being attempted: "create", "write", "sync", "rename", ...
        op: &'static str,
        error: io::Error,
    },
    #[error("{path}: not a file path (it has no file name)")]
    NoFileName { path: PathBuf },
}

impl FsError {
    fn io(path: &Path, op: &'static str, error: io::Error) -> Self {
        FsError::Io {
            path: path.to_path_buf(),
            op,
            error,
        }
    }
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temp path for `path`: same directory, `<name>.tmp-<pid>-<n>`.
fn temp_path_for(path: &Path) -> Result<PathBuf, FsError> {
    let name = path.file_name().ok_or_else(|| FsError::NoFileName {
        path: path.to_path_buf(),
    })?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = name.to_os_string();
    tmp_name.push(format!(".tmp-{}-{n}", std::process::id()));
    Ok(path.with_file_name(tmp_name))
}

/// A file being written atomically. It implements `Write + Seek` (buffered), so streaming
/// writers such as `mcap::Writer` can write into it directly.
///
/// Nothing appears under the final name until [`commit`](Self::commit) succeeds.
#[derive(Debug)]
pub struct AtomicFile {
    /// `None` once committed or after a failure has consumed it.
    file: Option<BufWriter<File>>,
    tmp: PathBuf,
    path: PathBuf,
}

impl AtomicFile {
    /// Starts writing `path`. Its parent directory must exist.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, FsError> {
        let path = path.as_ref().to_path_buf();
        let tmp = temp_path_for(&path)?;
        let file = File::create(&tmp).map_err(|e| FsError::io(&tmp, "create", e))?;
        Ok(Self {
            file: Some(BufWriter::new(file)),
            tmp,
            path,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temp path the bytes currently go to.
    pub fn temp_path(&self) -> &Path {
        &self.tmp
    }

    fn inner(&mut self) -> io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("atomic file already committed"))
    }

    /// Flushes, `fsync`s and renames the temp file over the final path, then syncs the
    /// directory so the rename itself survives a crash.
    pub fn commit(mut self) -> Result<(), FsError> {
        let Some(buf) = self.file.take() else {
            return Err(FsError::io(
                &self.path,
                "commit",
                io::Error::other("already committed"),
            ));
        };
        let file = buf
            .into_inner()
            .map_err(|e| FsError::io(&self.tmp, "write", e.into_error()))?;
        file.sync_all()
            .map_err(|e| FsError::io(&self.tmp, "sync", e))?;
        drop(file);
        fs::rename(&self.tmp, &self.path).map_err(|e| FsError::io(&self.path, "rename", e))?;
        sync_parent_dir(&self.path);
        Ok(())
    }
}

/// Best effort: directory fsync is not supported everywhere (e.g. on Windows), and the data
/// itself is already durable, so a failure here is not an error.
fn sync_parent_dir(path: &Path) {
    #[cfg(unix)]
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(buf) = self.file.take() {
            drop(buf);
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner()?.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.inner()?.write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner()?.seek(pos)
    }
}

/// Writes `path` atomically with `write`. If `write` returns an error (or panics), the temp
/// file is removed and `path` keeps its old content, if it had any.
pub fn write_atomic_with<T, E, F>(path: impl AsRef<Path>, write: F) -> Result<T, E>
where
    F: FnOnce(&mut AtomicFile) -> Result<T, E>,
    E: From<FsError>,
{
    let mut file = AtomicFile::create(path)?;
    let out = write(&mut file)?;
    file.commit()?;
    Ok(out)
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), FsError> {
    let path = path.as_ref();
    write_atomic_with(path, |f| {
        f.write_all(bytes)
            .map_err(|e| FsError::io(path, "write", e))
    })
}
