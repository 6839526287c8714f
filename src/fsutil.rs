//! Atomic file writes: a reader of `path` sees either the old file or the complete new one,
//! never a half-written file.
//!
//! The data goes to `<name>.tmp-<pid>-<n>-<host>` in the *same directory* (a rename is only
//! atomic within one file system), is flushed and `fsync`ed, and is then renamed over `path`.
//! `n` is a per-process counter, so two threads writing the same target never share a temp
//! file; `host` is a hash of the host name, so that on a disk shared by several machines (study
//! shards) a writer never takes another machine's live temp file for a stale one. If the
//! write fails, panics, or the [`AtomicFile`] is dropped without [`AtomicFile::commit`], the temp
//! file is removed and `path` is untouched.
//!
//! A writer killed with `kill -9` cannot remove its temp file; the next write to the same path
//! removes every temp file of this host whose process is gone (see [`remove_stale_temps`]).
//!
//! Whole directories (a trained method) are written the same way with [`TempDir`]: filled
//! under a temp name beside the final one, then swapped into place in one step.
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

/// The temp path for `path`: same directory, `<name>.tmp-<pid>-<n>-<host>`.
fn temp_path_for(path: &Path) -> Result<PathBuf, FsError> {
    let name = path.file_name().ok_or_else(|| FsError::NoFileName {
        path: path.to_path_buf(),
    })?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = name.to_os_string();
    tmp_name.push(format!(".tmp-{}-{n}-{}", std::process::id(), host_tag()));
    Ok(path.with_file_name(tmp_name))
}

/// 8 hex digits of the host name's hash (`0` where it cannot be read).
fn host_tag() -> &'static str {
    static TAG: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TAG.get_or_init(|| {
        let name = fs::read("/proc/sys/kernel/hostname")
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok().map(String::into_bytes))
            .or_else(|| std::env::var("COMPUTERNAME").ok().map(String::into_bytes));
        match name {
            Some(n) => format!("{:08x}", crate::hash::fnv1a64(n.trim_ascii()) as u32),
            None => "0".into(),
        }
    })
}

/// The writer's pid if `entry` is a temp name of `name` written on this host
/// (`<name>.tmp-<pid>-<n>-<host>`, or `<name>.tmp-<pid>-<n>` as older builds wrote them).
fn temp_owner(entry: &std::ffi::OsStr, name: &std::ffi::OsStr) -> Option<u32> {
    let rest = entry
        .as_encoded_bytes()
        .strip_prefix(name.as_encoded_bytes())?
        .strip_prefix(b".tmp-")?;
    let rest = std::str::from_utf8(rest).ok()?;
    let mut parts = rest.split('-');
    let pid = parts.next()?.parse().ok()?;
    parts.next()?.parse::<u64>().ok()?;
    match (parts.next(), parts.next()) {
        (None, _) => Some(pid),
        (Some(host), None) if host == host_tag() => Some(pid),
        _ => None,
    }
}

/// Whether process `pid` may still be running (and so may still be writing its temp file).
/// Unknown counts as alive: a temp file is only ever removed when its writer is surely gone.
fn pid_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    #[cfg(unix)]
    {
        let Ok(p) = libc::pid_t::try_from(pid) else {
            return true;
        };
        // SAFETY: signal 0 only checks that the process exists; nothing is sent.
        let r = unsafe { libc::kill(p, 0) };
        r == 0 || io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
    }
    #[cfg(not(unix))]
    true
}

/// Removes the temp files and directories a killed writer left for `path` (temp names of
/// this host whose process no longer exists). Best effort: a leftover that
/// cannot be removed does not stop the new write. Returns what was removed.
pub fn remove_stale_temps(path: &Path) -> Vec<PathBuf> {
    let (Some(name), Some(dir)) = (path.file_name(), path.parent()) else {
        return Vec::new();
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let entry = e.file_name();
        if temp_owner(&entry, name).is_some_and(|pid| !pid_alive(pid)) {
            let p = dir.join(&entry);
            let gone = match e.file_type() {
                Ok(t) if t.is_dir() => fs::remove_dir_all(&p).is_ok(),
                _ => fs::remove_file(&p).is_ok(),
            };
            if gone {
                removed.push(p);
            }
        }
    }
    removed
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
        if path.is_dir() {
            // Checked first: the rename would fail only after all the data was written.
            return Err(FsError::io(
                &path,
                "replace",
                io::Error::other("it is a directory, not a file"),
            ));
        }
        remove_stale_temps(&path);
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
        let done = buf
            .into_inner()
            .map_err(|e| FsError::io(&self.tmp, "write", e.into_error()))
            .and_then(|file| {
                file.sync_all()
                    .map_err(|e| FsError::io(&self.tmp, "sync", e))
            })
            .and_then(|()| {
                fs::rename(&self.tmp, &self.path).map_err(|e| FsError::io(&self.path, "rename", e))
            });
        if done.is_err() {
            // The file was taken out of `self`, so `Drop` would not remove the temp file.
            let _ = fs::remove_file(&self.tmp);
        }
        done?;
        sync_parent_dir(&self.path);
        Ok(())
    }
}

/// A directory being written as a whole: filled under `<dir>.tmp-<pid>-<n>-<host>` and swapped into
/// place by [`TempDir::commit`], so a reader (or a crash) sees the old directory or the
/// complete new one, never a mix. Dropped without `commit`, the temp directory is removed.
#[derive(Debug)]
pub struct TempDir {
    tmp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl TempDir {
    /// Creates the temp directory for `path` (its parent must exist), first removing temps a
    /// killed writer left.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, FsError> {
        let path = path.as_ref().to_path_buf();
        remove_stale_temps(&path);
        let tmp = temp_path_for(&path)?;
        fs::create_dir(&tmp).map_err(|e| FsError::io(&tmp, "create directory", e))?;
        Ok(Self {
            tmp,
            path,
            committed: false,
        })
    }

    /// Where the contents go until `commit`.
    pub fn temp_path(&self) -> &Path {
        &self.tmp
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Moves the directory into place, replacing an existing directory at the final path.
    /// On Linux the two are exchanged atomically; elsewhere the old one is first renamed
    /// aside (a crash between the renames leaves no directory at the path, never a mixed one).
    pub fn commit(mut self) -> Result<(), FsError> {
        sync_dir(&self.tmp);
        if !self.path.exists() {
            fs::rename(&self.tmp, &self.path).map_err(|e| FsError::io(&self.path, "rename", e))?;
        } else {
            if !self.path.is_dir() {
                return Err(FsError::io(
                    &self.path,
                    "replace",
                    io::Error::other("it is a file, not a directory"),
                ));
            }
            // After the swap, `self.tmp` holds the old contents; `Drop` removes them.
            exchange_dirs(&self.tmp, &self.path)?;
        }
        self.committed = !self.tmp.exists();
        sync_parent_dir(&self.path);
        Ok(())
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Swaps the directories `a` and `b` (both exist).
#[cfg(target_os = "linux")]
fn exchange_dirs(a: &Path, b: &Path) -> Result<(), FsError> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|_| FsError::io(p, "rename", io::Error::other("path contains a NUL byte")))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: two valid NUL-terminated paths; renameat2 only reads them.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        return Ok(());
    }
    let e = io::Error::last_os_error();
    match e.raw_os_error() {
        // A file system without RENAME_EXCHANGE: fall back to two renames.
        Some(libc::EINVAL) | Some(libc::ENOSYS) => exchange_by_renames(a, b),
        _ => Err(FsError::io(b, "replace", e)),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange_dirs(a: &Path, b: &Path) -> Result<(), FsError> {
    exchange_by_renames(a, b)
}

/// `b` → a fresh temp name, `a` → `b`, the old `b` → `a`. Not atomic: a crash in between
/// leaves the old directory under its temp name (removed by the next write) and none at `b`.
fn exchange_by_renames(a: &Path, b: &Path) -> Result<(), FsError> {
    let aside = temp_path_for(b)?;
    fs::rename(b, &aside).map_err(|e| FsError::io(b, "rename", e))?;
    if let Err(e) = fs::rename(a, b) {
        let _ = fs::rename(&aside, b);
        return Err(FsError::io(b, "rename", e));
    }
    fs::rename(&aside, a).map_err(|e| FsError::io(a, "rename", e))
}

/// Best effort, as [`sync_parent_dir`].
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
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
