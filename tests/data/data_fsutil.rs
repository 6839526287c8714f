//! Atomic writes: an interrupted write leaves no half-written file under the final name.

use std::io::{self, Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use xdiffusion::data::episode::Embodiment;
use xdiffusion::data::synthetic::{self, SyntheticConfig};
use xdiffusion::data::{DataError, Dataset, DatasetWriter};
use xdiffusion::fsutil::{AtomicFile, FsError, write_atomic, write_atomic_with};

fn tempdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xdiff-fsutil-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[derive(Debug)]
struct Failed;

impl From<FsError> for Failed {
    fn from(_: FsError) -> Self {
        Failed
    }
}

#[test]
fn a_failed_write_leaves_no_file() {
    let dir = tempdir("new");
    let path = dir.join("out.bin");
    let r: Result<(), Failed> = write_atomic_with(&path, |f| {
        f.write_all(&[7u8; 100_000]).unwrap();
        Err(Failed)
    });
    assert!(r.is_err());
    assert!(!path.exists());
    assert!(names(&dir).is_empty(), "left behind: {:?}", names(&dir));
}

#[test]
fn a_failed_write_keeps_the_old_file() {
    let dir = tempdir("old");
    let path = dir.join("out.bin");
    write_atomic(&path, b"old content").unwrap();
    let r: Result<(), Failed> = write_atomic_with(&path, |f| {
        f.write_all(b"new, but only half").unwrap();
        Err(Failed)
    });
    assert!(r.is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old content");
    assert_eq!(names(&dir), ["out.bin"]);
}

#[test]
fn a_panic_mid_write_keeps_the_old_file() {
    let dir = tempdir("panic");
    let path = dir.join("out.bin");
    write_atomic(&path, b"old").unwrap();
    let p = path.clone();
    let r = std::panic::catch_unwind(move || {
        let _: Result<(), Failed> = write_atomic_with(&p, |f| {
            f.write_all(b"partial").unwrap();
            panic!("simulated crash");
        });
    });
    assert!(r.is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(names(&dir), ["out.bin"]);
}

#[test]
fn a_successful_write_replaces_the_file_and_cleans_up() {
    let dir = tempdir("ok");
    let path = dir.join("out.bin");
    write_atomic(&path, b"one").unwrap();
    write_atomic(&path, b"two").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"two");
    assert_eq!(names(&dir), ["out.bin"]);
}

#[test]
fn nothing_is_visible_under_the_final_name_before_commit() {
    let dir = tempdir("visible");
    let path = dir.join("out.bin");
    let mut f = AtomicFile::create(&path).unwrap();
    f.write_all(b"abc").unwrap();
    f.seek(SeekFrom::Start(1)).unwrap();
    f.write_all(b"X").unwrap();
    assert!(!path.exists());
    let tmp = f.temp_path().to_path_buf();
    assert_eq!(
        tmp.parent(),
        path.parent(),
        "temp file must be in the same directory"
    );
    let tmp_name = tmp.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        tmp_name.starts_with(&format!("out.bin.tmp-{}", std::process::id())),
        "{tmp_name}"
    );
    f.commit().unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"aXc");
    assert!(!tmp.exists());
}

#[test]
fn a_missing_directory_is_an_error_naming_the_path() {
    let dir = tempdir("missing");
    let path = dir.join("no/such/dir/out.bin");
    let e = write_atomic(&path, b"x").unwrap_err();
    assert!(e.to_string().contains("no/such/dir"), "{e}");
}

#[test]
fn a_dataset_write_that_fails_midway_leaves_no_file() {
    let dir = tempdir("dataset");
    let path = dir.join("ds.mcap");
    let cfg = SyntheticConfig::default();
    let good = synthetic::episode(1, Embodiment::Robot, &cfg);
    let mut bad = synthetic::episode(2, Embodiment::Human, &cfg);
    bad.steps[50].proprio[0] = f32::NAN;
    {
        let mut w = DatasetWriter::create(&path).unwrap();
        for _ in 0..5 {
            w.write_episode(&good).unwrap();
        }
        assert!(matches!(
            w.write_episode(&bad),
            Err(DataError::Invalid { .. })
        ));
        // The writer is dropped here without commit, as after an error.
    }
    assert!(!path.exists());
    assert!(names(&dir).is_empty(), "left behind: {:?}", names(&dir));

    // With an old dataset in place, a failed rewrite leaves it readable and unchanged.
    let old = Dataset::new(vec![good.clone()]);
    xdiffusion::data::write_dataset(&path, &old).unwrap();
    let before = std::fs::read(&path).unwrap();
    let r = xdiffusion::data::write_dataset(&path, &Dataset::new(vec![good, bad]));
    assert!(r.is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(xdiffusion::data::read_dataset(&path).unwrap(), old);
    assert_eq!(names(&dir), ["ds.mcap"]);
}

/// A sink that fails after `limit` bytes, like a full disk.
struct FailingSink {
    inner: Cursor<Vec<u8>>,
    limit: u64,
}

impl Write for FailingSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.inner.position() + buf.len() as u64 > self.limit {
            return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
        }
        self.inner.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for FailingSink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn a_failing_sink_is_a_typed_error_not_a_panic() {
    let ds = synthetic::dataset(4, 3, &SyntheticConfig::default());
    let n = xdiffusion::data::encode_dataset(&ds).unwrap().len() as u64;
    for limit in [0, 10, n / 4, n / 2, n - 1] {
        let sink = FailingSink {
            inner: Cursor::new(Vec::new()),
            limit,
        };
        let r = DatasetWriter::new(sink).and_then(|mut w| {
            for e in &ds.episodes {
                w.write_episode(e)?;
            }
            w.finish()
        });
        assert!(r.is_err(), "limit {limit}: the write succeeded");
    }
}
