//! Datasets as MCAP files: one file per dataset, readable by this crate exactly and viewable in
//! Foxglove.
//!
//! Topics (all protobuf, schemas embedded as `FileDescriptorSet`s):
//!
//! | topic            | schema                     | one message per | read back? |
//! |------------------|----------------------------|-----------------|------------|
//! | `/xdiff/episode` | `xdiffusion.Episode`       | episode         | yes: labels and scene (CBOR, exact), plus the same as JSON for people |
//! | `/xdiff/step`    | `xdiffusion.Step`          | 10 Hz step      | yes: `state: [10 + 3P]`, `action: [10]`, hand keypoints `[21 * 3]` |
//! | `/tf`            | `foxglove.FrameTransforms` | 10 Hz step      | yes: the step's frames |
//! | `/scene`         | `foxglove.SceneUpdate`     | episode         | no: a view of the scene, for Foxglove 3D |
//!
//! **Time.** Log time is sim time. Episodes are laid end to end on one timeline: episode `i`
//! starts at `offset_i` (stored in its `/xdiff/episode` message), its steps are logged at
//! `offset_i + t_ns`, and `offset_{i+1}` is the end of episode `i` rounded up to a whole second,
//! plus one second. One timeline (rather than one topic per episode) keeps Foxglove's topic list
//! short and lets a user scrub through the whole dataset.
//!
//! **Why CBOR for the labels.** serde_json's default float parser is not correctly rounded (its
//! `float_roundtrip` feature would rebuild all of burn); read back through JSON, the gap value
//! `speed_ratio` of the synthetic human episodes, 1.2000000094994903, came back one ULP off
//! (…905), and the round-trip tests failed.
//! CBOR stores floats as their bits.
//!
//! **In Foxglove.** Open the file, add a 3D panel (frames come from `/tf`, primitives from
//! `/scene`, which are locked to their frames), and plot e.g. `/xdiff/step.state[2]` (grasp z)
//! against time.
//!
//! **Determinism.** Identical input gives identical bytes: no wall-clock time anywhere,
//! single-threaded zstd at a fixed level, a fixed chunk size, and sorted maps only. (The MCAP
//! header names the writing crate version, so two crate versions differ in those bytes.)
//!
//! **Integrity.** A dataset-level metadata record `xdiffusion.dataset` (episode and step
//! counts) is written last, and chunk CRCs are checked, so a file cut short or corrupted is an
//! error on reading, never a silently shorter dataset.

use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};
use std::path::{Path, PathBuf};

use ::mcap::records::{MessageHeader, Metadata, Record};
use ::mcap::{McapError, WriteOptions};
use serde::{Deserialize, Serialize};

use super::episode::{
    Dataset, Episode, EpisodeMeta, HAND_KEYPOINTS, PROPRIO_DIM, Primitive, Shape, Step,
};
use super::foxglove;
use super::proto::{Dec, Enc, FileDesc, Kind::*, MessageDesc, ProtoError, file_descriptor_set};
use crate::fsutil::{AtomicFile, FsError};

pub const EPISODE_TOPIC: &str = "/xdiff/episode";
pub const STEP_TOPIC: &str = "/xdiff/step";
pub const TF_TOPIC: &str = "/tf";
pub const SCENE_TOPIC: &str = "/scene";

pub const EPISODE_SCHEMA: &str = "xdiffusion.Episode";
pub const STEP_SCHEMA: &str = "xdiffusion.Step";

/// Name of the dataset-level metadata record.
pub const DATASET_RECORD: &str = "xdiffusion.dataset";
/// Bumped on any incompatible change of the layout above.
pub const FORMAT_VERSION: &str = "1";

const CHUNK_SIZE: u64 = 1 << 20;
const ZSTD_LEVEL: u32 = 3;
const NS_PER_S: u64 = 1_000_000_000;

/// Everything that can go wrong writing or reading a dataset file.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error(transparent)]
    Fs(#[from] FsError),
    // Causes are part of the message (not `#[source]`) so that `anyhow`'s `{:#}` does not
    // print them twice.
    #[error("{path}: {error}")]
    File {
        path: PathBuf,
        error: Box<DataError>,
    },
    #[error("not an MCAP file (bad magic bytes)")]
    NotMcap,
    #[error("MCAP file is truncated: {0}")]
    Truncated(String),
    #[error("MCAP: {0}")]
    Mcap(McapError),
    #[error("missing channel `{topic}`: not an xdiffusion dataset, or written by another tool")]
    MissingChannel { topic: &'static str },
    #[error(
        "channel `{topic}` has schema `{found}` ({found_encoding}), expected `{expected}` (protobuf)"
    )]
    WrongSchema {
        topic: String,
        expected: &'static str,
        found: String,
        found_encoding: String,
    },
    #[error("cannot decode a `{topic}` message at log time {log_time} ns: {error}")]
    Decode {
        topic: &'static str,
        log_time: u64,
        error: ProtoError,
    },
    #[error("episode {episode}: cannot decode its labels: {detail}")]
    Labels { episode: u32, detail: String },
    #[error("inconsistent dataset file: {0}")]
    Corrupt(String),
    #[error("episode {episode} is labelled {label} = {found}, but {expected} was asked for")]
    Label {
        episode: usize,
        label: &'static str,
        found: String,
        expected: String,
    },
    #[error("episode {episode}, {field}: {reason}")]
    Invalid {
        episode: usize,
        field: String,
        reason: String,
    },
}

impl DataError {
    /// The error without its file context, for matching on the kind.
    pub fn kind(&self) -> &DataError {
        match self {
            DataError::File { error, .. } => error.kind(),
            e => e,
        }
    }

    /// The error with the file it is about, for messages.
    pub fn in_file(self, path: &Path) -> Self {
        DataError::File {
            path: path.to_path_buf(),
            error: Box::new(self),
        }
    }
}

impl From<McapError> for DataError {
    fn from(e: McapError) -> Self {
        match e {
            McapError::BadMagic => DataError::NotMcap,
            McapError::UnexpectedEof | McapError::BadFooter => DataError::Truncated(e.to_string()),
            e => DataError::Mcap(e),
        }
    }
}

const STEP_DESC: FileDesc = FileDesc {
    name: "xdiffusion/Step.proto",
    package: "xdiffusion",
    deps: &[],
    message: MessageDesc {
        name: "Step",
        fields: &[
            ("episode", 1, Uint32, false),
            ("index", 2, Uint32, false),
            ("t_ns", 3, Uint64, false),
            ("state", 4, Float, true),
            ("action", 5, Float, true),
            ("hand_keypoints", 6, Float, true),
            ("has_hand_keypoints", 7, Bool, false),
        ],
        enums: &[],
    },
};

const EPISODE_DESC: FileDesc = FileDesc {
    name: "xdiffusion/Episode.proto",
    package: "xdiffusion",
    deps: &[],
    message: MessageDesc {
        name: "Episode",
        fields: &[
            ("index", 1, Uint32, false),
            ("log_time_offset_ns", 2, Uint64, false),
            ("steps", 3, Uint32, false),
            ("meta_json", 4, Str, false),
            ("record_cbor", 5, Bytes, false),
        ],
        enums: &[],
    },
};

/// What `/xdiff/episode` carries besides the step count: the labels and the scene. Stored as
/// CBOR, which (unlike JSON through serde_json's default float parser) gives back every `f64`
/// inside `gap`/`extra` bit for bit.
#[derive(Serialize)]
struct RecordRef<'a> {
    meta: &'a EpisodeMeta,
    scene: &'a [Primitive],
}

#[derive(Deserialize)]
struct EpisodeRecord {
    meta: EpisodeMeta,
    scene: Vec<Primitive>,
}

struct Channels {
    episode: u16,
    step: u16,
    tf: u16,
    scene: u16,
}

/// Streams episodes into one MCAP file.
///
/// For files, use [`DatasetWriter::create`] + [`DatasetWriter::commit`]: nothing appears under
/// the final name until `commit`, and dropping the writer (or an error) leaves no file.
pub struct DatasetWriter<W: Write + Seek> {
    mcap: ::mcap::Writer<W>,
    ch: Channels,
    seq: [u32; 4],
    episodes: u32,
    steps: u64,
    next_offset: u64,
}

impl<W: Write + Seek> DatasetWriter<W> {
    pub fn new(w: W) -> Result<Self, DataError> {
        let opts = WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            // Multithreaded zstd output depends on the thread count: keep it at one.
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE))
            .profile("")
            .library(format!("xdiffusion {}", env!("CARGO_PKG_VERSION")));
        let mut mcap = opts.create(w)?;
        let none = BTreeMap::new();
        let s_ep = mcap.add_schema(
            EPISODE_SCHEMA,
            "protobuf",
            &file_descriptor_set(&[&EPISODE_DESC]),
        )?;
        let s_step =
            mcap.add_schema(STEP_SCHEMA, "protobuf", &file_descriptor_set(&[&STEP_DESC]))?;
        let s_tf = mcap.add_schema(
            foxglove::FRAME_TRANSFORMS_SCHEMA,
            "protobuf",
            &foxglove::frame_transforms_descriptor(),
        )?;
        let s_scene = mcap.add_schema(
            foxglove::SCENE_UPDATE_SCHEMA,
            "protobuf",
            &foxglove::scene_update_descriptor(),
        )?;
        let ch = Channels {
            episode: mcap.add_channel(s_ep, EPISODE_TOPIC, "protobuf", &none)?,
            step: mcap.add_channel(s_step, STEP_TOPIC, "protobuf", &none)?,
            tf: mcap.add_channel(s_tf, TF_TOPIC, "protobuf", &none)?,
            scene: mcap.add_channel(s_scene, SCENE_TOPIC, "protobuf", &none)?,
        };
        Ok(Self {
            mcap,
            ch,
            seq: [0; 4],
            episodes: 0,
            steps: 0,
            next_offset: 0,
        })
    }

    fn put(
        &mut self,
        which: usize,
        channel_id: u16,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), DataError> {
        let header = MessageHeader {
            channel_id,
            sequence: self.seq[which],
            log_time,
            publish_time: log_time,
        };
        self.seq[which] = self.seq[which].wrapping_add(1);
        self.mcap.write_to_known_channel(&header, data)?;
        Ok(())
    }

    /// Validates and appends one episode. Episodes get consecutive indices from 0.
    pub fn write_episode(&mut self, ep: &Episode) -> Result<(), DataError> {
        let index = self.episodes as usize;
        validate(index, ep)?;
        let steps = u32::try_from(ep.steps.len()).map_err(|_| DataError::Invalid {
            episode: index,
            field: "steps".into(),
            reason: "more than 2^32 steps".into(),
        })?;
        let offset = self.next_offset;
        let last_t = ep.steps.last().map_or(0, |s| s.t_ns);
        let overflow = || DataError::Invalid {
            episode: index,
            field: "steps[].t_ns".into(),
            reason: "the dataset timeline overflows u64 nanoseconds".into(),
        };
        let end = offset.checked_add(last_t).ok_or_else(overflow)?;
        self.next_offset = end
            .div_ceil(NS_PER_S)
            .checked_add(1)
            .and_then(|s| s.checked_mul(NS_PER_S))
            .ok_or_else(overflow)?;

        let record = RecordRef {
            meta: &ep.meta,
            scene: &ep.scene,
        };
        let mut cbor = Vec::new();
        ciborium::into_writer(&record, &mut cbor).map_err(|e| DataError::Invalid {
            episode: index,
            field: "meta".into(),
            reason: format!("cannot encode as CBOR: {e}"),
        })?;
        let json = serde_json::to_string(&record).map_err(|e| DataError::Invalid {
            episode: index,
            field: "meta".into(),
            reason: format!("cannot encode as JSON: {e}"),
        })?;
        let mut e = Enc::new();
        e.uint64(1, u64::from(self.episodes));
        e.uint64(2, offset);
        e.uint64(3, u64::from(steps));
        e.string(4, &json);
        e.bytes(5, &cbor);
        self.put(0, self.ch.episode, offset, &e.into_bytes())?;
        self.put(
            3,
            self.ch.scene,
            offset,
            &foxglove::encode_scene_update(&ep.scene, offset),
        )?;

        let mut buf = Enc::new();
        for (i, s) in ep.steps.iter().enumerate() {
            let t = offset + s.t_ns;
            buf.buf.clear();
            buf.uint64(1, u64::from(self.episodes));
            buf.uint64(2, i as u64);
            buf.uint64(3, s.t_ns);
            buf.packed_floats(4, &[&s.proprio, s.keypoints.as_flattened()]);
            buf.packed_floats(5, &[&s.action]);
            let hand = s.hand_keypoints.as_deref().unwrap_or(&[]);
            buf.packed_floats(6, &[hand.as_flattened()]);
            buf.bool(7, s.hand_keypoints.is_some());
            let step_bytes = std::mem::take(&mut buf.buf);
            self.put(1, self.ch.step, t, &step_bytes)?;
            buf.buf = step_bytes;
            self.put(
                2,
                self.ch.tf,
                t,
                &foxglove::encode_frame_transforms(&s.frames, t),
            )?;
        }
        self.episodes += 1;
        self.steps += u64::from(steps);
        Ok(())
    }

    /// Writes the dataset record, summary and footer, and returns the inner writer.
    pub fn finish(mut self) -> Result<W, DataError> {
        let mut m = BTreeMap::new();
        m.insert("format".to_string(), DATASET_RECORD.to_string());
        m.insert("format_version".to_string(), FORMAT_VERSION.to_string());
        m.insert("episodes".to_string(), self.episodes.to_string());
        m.insert("steps".to_string(), self.steps.to_string());
        self.mcap.write_metadata(&Metadata {
            name: DATASET_RECORD.to_string(),
            metadata: m,
        })?;
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }

    /// Episodes written so far.
    pub fn episodes(&self) -> usize {
        self.episodes as usize
    }
}

impl DatasetWriter<AtomicFile> {
    /// Starts a dataset file at `path`, written atomically (see [`crate::fsutil`]).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DataError> {
        let path = path.as_ref();
        let file = AtomicFile::create(path)?;
        Self::new(file).map_err(|e| e.in_file(path))
    }

    /// Finishes the file and moves it under its final name.
    pub fn commit(self) -> Result<(), DataError> {
        let file = self.finish()?;
        file.commit()?;
        Ok(())
    }
}

/// Writes `dataset` to `path` atomically.
pub fn write_dataset(path: impl AsRef<Path>, dataset: &Dataset) -> Result<(), DataError> {
    let path = path.as_ref();
    let mut w = DatasetWriter::create(path)?;
    for ep in &dataset.episodes {
        w.write_episode(ep).map_err(|e| e.in_file(path))?;
    }
    w.commit().map_err(|e| e.in_file(path))
}

/// Rewrites the labels of every episode in the file at `path` (e.g. `robot_feasible` after a
/// replay, or k* after classification), atomically: on any error the old file stays as it was.
pub fn update_meta(
    path: impl AsRef<Path>,
    mut f: impl FnMut(usize, &mut EpisodeMeta),
) -> Result<(), DataError> {
    let path = path.as_ref();
    let mut ds = read_dataset(path)?;
    for (i, ep) in ds.episodes.iter_mut().enumerate() {
        f(i, &mut ep.meta);
    }
    write_dataset(path, &ds)
}

/// The MCAP bytes of `dataset`.
pub fn encode_dataset(dataset: &Dataset) -> Result<Vec<u8>, DataError> {
    let mut w = DatasetWriter::new(Cursor::new(Vec::new()))?;
    for ep in &dataset.episodes {
        w.write_episode(ep)?;
    }
    Ok(w.finish()?.into_inner())
}

fn invalid(episode: usize, field: impl Into<String>, reason: impl Into<String>) -> DataError {
    DataError::Invalid {
        episode,
        field: field.into(),
        reason: reason.into(),
    }
}

fn check_finite(
    episode: usize,
    field: impl FnOnce() -> String,
    v: &[f32],
) -> Result<(), DataError> {
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(invalid(episode, field(), format!("non-finite value {x}")));
    }
    Ok(())
}

/// Rejects what would make a dataset unusable for learning or ambiguous on disk.
fn validate(e: usize, ep: &Episode) -> Result<(), DataError> {
    check_finite(e, || "meta.gap_level".into(), &[ep.meta.gap_level])?;
    let mut names = std::collections::BTreeSet::new();
    for (i, p) in ep.scene.iter().enumerate() {
        if !names.insert(p.name.as_str()) {
            return Err(invalid(
                e,
                format!("scene[{i}].name"),
                format!("duplicate name `{}`", p.name),
            ));
        }
        let sizes: Vec<f32> = match p.shape {
            Shape::Box { half_extents } => half_extents.to_vec(),
            Shape::Sphere { radius } => vec![radius],
            Shape::Cylinder {
                radius,
                half_height,
            }
            | Shape::Capsule {
                radius,
                half_height,
            } => {
                vec![radius, half_height]
            }
        };
        check_finite(e, || format!("scene[{i}] (`{}`)", p.name), &sizes)?;
        if sizes.iter().any(|&s| s < 0.0) {
            return Err(invalid(e, format!("scene[{i}].shape"), "negative size"));
        }
        for v in [&p.translation[..], &p.rotation[..], &p.color[..]] {
            check_finite(e, || format!("scene[{i}] (`{}`) pose/color", p.name), v)?;
        }
    }
    let n_kp = ep.steps.first().map_or(0, |s| s.keypoints.len());
    let mut prev_t: Option<u64> = None;
    for (j, s) in ep.steps.iter().enumerate() {
        if prev_t.is_some_and(|p| s.t_ns <= p) {
            return Err(invalid(
                e,
                format!("steps[{j}].t_ns"),
                "sim time must increase strictly",
            ));
        }
        prev_t = Some(s.t_ns);
        if s.keypoints.len() != n_kp {
            return Err(invalid(
                e,
                format!("steps[{j}].keypoints"),
                format!("{} keypoints, but step 0 has {n_kp}", s.keypoints.len()),
            ));
        }
        check_finite(e, || format!("steps[{j}].proprio"), &s.proprio)?;
        check_finite(e, || format!("steps[{j}].action"), &s.action)?;
        for k in &s.keypoints {
            check_finite(e, || format!("steps[{j}].keypoints"), k)?;
        }
        if let Some(h) = &s.hand_keypoints {
            if h.len() != HAND_KEYPOINTS {
                return Err(invalid(
                    e,
                    format!("steps[{j}].hand_keypoints"),
                    format!("{} points, expected {HAND_KEYPOINTS}", h.len()),
                ));
            }
            for k in h {
                check_finite(e, || format!("steps[{j}].hand_keypoints"), k)?;
            }
        }
        for f in &s.frames {
            check_finite(
                e,
                || format!("steps[{j}].frames[`{}`]", f.name),
                &f.translation,
            )?;
            check_finite(
                e,
                || format!("steps[{j}].frames[`{}`]", f.name),
                &f.rotation,
            )?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------------

/// Reads the dataset at `path`.
pub fn read_dataset(path: impl AsRef<Path>) -> Result<Dataset, DataError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| {
        DataError::Fs(FsError::Io {
            path: path.to_path_buf(),
            op: "read",
            error: e,
        })
    })?;
    decode_dataset(&bytes).map_err(|e| e.in_file(path))
}

struct EpisodeHead {
    offset: u64,
    steps: u32,
    record: EpisodeRecord,
}

struct StepBody {
    episode: u32,
    index: u32,
    log_time: u64,
    step: Step,
}

#[derive(Clone, Copy, PartialEq)]
enum Topic {
    Episode,
    Step,
    Tf,
    Scene,
    Other,
}

const REQUIRED: [(Topic, &str, &str); 4] = [
    (Topic::Episode, EPISODE_TOPIC, EPISODE_SCHEMA),
    (Topic::Step, STEP_TOPIC, STEP_SCHEMA),
    (Topic::Tf, TF_TOPIC, foxglove::FRAME_TRANSFORMS_SCHEMA),
    (Topic::Scene, SCENE_TOPIC, foxglove::SCENE_UPDATE_SCHEMA),
];

/// Cap on one record or decompressed chunk. Ours are about 1 MiB; without a cap, a corrupted
/// chunk header makes the mcap reader try to allocate whatever size it claims and abort.
const RECORD_LIMIT: usize = 64 << 20;

const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_METADATA: u8 = 0x0C;
const PARSED_OPCODES: [u8; 5] = [OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_METADATA];

/// Checks that every length prefix inside a record body fits in the body. The mcap crate
/// reserves whatever a string or map prefix claims before reading it, so one corrupted 4-byte
/// length made it allocate 2.2 GB (found by `fuzz/fuzz_targets/mcap_decode.rs`).
fn check_length_prefixes(opcode: u8, body: &[u8]) -> Result<(), DataError> {
    fn prefixed<'a>(r: &mut &'a [u8]) -> Option<&'a [u8]> {
        let n = u32::from_le_bytes(r.get(..4)?.try_into().ok()?) as usize;
        let v = r.get(4..4usize.checked_add(n)?)?;
        *r = &r[4 + n..];
        Some(v)
    }
    fn map(r: &mut &[u8]) -> Option<()> {
        let mut entries = prefixed(r)?;
        while !entries.is_empty() {
            prefixed(&mut entries)?;
            prefixed(&mut entries)?;
        }
        Some(())
    }
    let mut r = body;
    let ok = match opcode {
        OP_SCHEMA => r.get(2..).and_then(|rest| {
            r = rest;
            prefixed(&mut r)?;
            prefixed(&mut r)?;
            prefixed(&mut r).map(|_| ())
        }),
        OP_CHANNEL => r.get(4..).and_then(|rest| {
            r = rest;
            prefixed(&mut r)?;
            prefixed(&mut r)?;
            map(&mut r)
        }),
        OP_METADATA => prefixed(&mut r).and_then(|_| map(&mut r)),
        _ => Some(()),
    };
    ok.ok_or_else(|| {
        DataError::Corrupt(format!(
            "record 0x{opcode:02x}: a length prefix runs past the end of the record"
        ))
    })
}

const OP_CHUNK: u8 = 0x06;

/// Checks that every record inside an uncompressed chunk ends inside the chunk. The mcap
/// crate's linear reader subtracts each record's length from what the chunk header says is
/// left without checking, which overflows (a panic with debug assertions, a reader lost in
/// the file without; found by fuzzing). Lengths are checked as declared, also in a file cut
/// short; the walk stops where the bytes end or stop parsing, which the reader reports.
fn check_uncompressed_chunks(bytes: &[u8]) -> Result<(), DataError> {
    fn take<'a>(r: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
        let v = r.get(..n)?;
        *r = &r[n..];
        Some(v)
    }
    fn u64_le(r: &mut &[u8]) -> Option<u64> {
        Some(u64::from_le_bytes(take(r, 8)?.try_into().ok()?))
    }
    /// `Some(false)`: a record runs past the chunk's declared records length.
    fn chunk_ok(mut body: &[u8]) -> Option<bool> {
        take(&mut body, 8 + 8 + 8 + 4)?; // start/end time, uncompressed size, CRC
        let n = u32::from_le_bytes(take(&mut body, 4)?.try_into().ok()?) as usize;
        if !take(&mut body, n)?.is_empty() {
            return Some(true); // compressed: bounded by its uncompressed size
        }
        let mut left = u64_le(&mut body)?;
        while left > 0 {
            if left < 9 {
                return Some(false);
            }
            take(&mut body, 1)?;
            let n = u64_le(&mut body)?;
            match n.checked_add(9) {
                Some(total) if total <= left => left -= total,
                _ => return Some(false),
            }
            take(&mut body, usize::try_from(n).ok()?)?;
        }
        Some(true)
    }
    let mut r = bytes.get(8..).unwrap_or_default();
    while r.len() >= 9 {
        let at = bytes.len() - r.len();
        let opcode = r[0];
        r = &r[1..];
        let Some(n) = u64_le(&mut r) else { break };
        let avail = usize::try_from(n).map_or(r.len(), |n| n.min(r.len()));
        let body = take(&mut r, avail).unwrap_or_default();
        if opcode == OP_CHUNK && chunk_ok(body) == Some(false) {
            return Err(DataError::Corrupt(format!(
                "a record inside the chunk at byte {at} runs past the end of the chunk"
            )));
        }
    }
    Ok(())
}

/// Calls `f` on every record of the file, chunks unpacked, with chunk CRCs checked.
fn for_each_record(
    bytes: &[u8],
    mut f: impl FnMut(Record<'_>) -> Result<(), DataError>,
) -> Result<(), DataError> {
    let mut reader = ::mcap::sans_io::LinearReader::new_with_options(
        ::mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(RECORD_LIMIT)
            .with_validate_chunk_crcs(true),
    );
    if bytes.starts_with(::mcap::MAGIC) {
        check_uncompressed_chunks(bytes)?;
    }
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event? {
            ::mcap::sans_io::LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            ::mcap::sans_io::LinearReadEvent::Record { data, opcode } => {
                // Only the records the decoder uses are parsed; the rest (indexes, statistics,
                // the header) are skipped unread.
                if PARSED_OPCODES.contains(&opcode) {
                    check_length_prefixes(opcode, data)?;
                    f(::mcap::parse_record(opcode, data)?)?
                }
            }
        }
    }
    Ok(())
}

/// Decodes MCAP bytes written by [`DatasetWriter`] back into a [`Dataset`], exactly.
pub fn decode_dataset(bytes: &[u8]) -> Result<Dataset, DataError> {
    let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut channels: BTreeMap<u16, Topic> = BTreeMap::new();
    let mut seen = [false; 4];
    let mut heads: BTreeMap<u32, EpisodeHead> = BTreeMap::new();
    let mut steps: Vec<StepBody> = Vec::new();
    let mut tf: BTreeMap<u64, Vec<super::episode::FramePose>> = BTreeMap::new();
    let mut dataset_record: Option<BTreeMap<String, String>> = None;
    let mut footer = false;

    for_each_record(bytes, |record| {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let topic = match REQUIRED.iter().position(|r| r.1 == c.topic) {
                    None => Topic::Other,
                    Some(i) => {
                        let (topic, name, schema) = REQUIRED[i];
                        let (found, enc) = schemas
                            .get(&c.schema_id)
                            .cloned()
                            .unwrap_or_else(|| ("<none>".into(), String::new()));
                        if found != schema || enc != "protobuf" || c.message_encoding != "protobuf"
                        {
                            return Err(DataError::WrongSchema {
                                topic: name.to_string(),
                                expected: schema,
                                found,
                                found_encoding: enc,
                            });
                        }
                        seen[i] = true;
                        topic
                    }
                };
                channels.insert(c.id, topic);
            }
            Record::Message { header, data } => {
                let topic = *channels.get(&header.channel_id).ok_or_else(|| {
                    DataError::Corrupt(format!(
                        "message at {} ns on unknown channel {}",
                        header.log_time, header.channel_id
                    ))
                })?;
                let t = header.log_time;
                match topic {
                    Topic::Episode => {
                        let (index, head) = decode_episode(&data, t)?;
                        if heads.insert(index, head).is_some() {
                            return Err(DataError::Corrupt(format!(
                                "episode {index} appears twice"
                            )));
                        }
                    }
                    Topic::Step => steps.push(decode_step(&data, t)?),
                    Topic::Tf => {
                        let frames = foxglove::decode_frame_transforms(&data).map_err(|error| {
                            DataError::Decode {
                                topic: TF_TOPIC,
                                log_time: t,
                                error,
                            }
                        })?;
                        if tf.insert(t, frames).is_some() {
                            return Err(DataError::Corrupt(format!(
                                "two `/tf` messages at {t} ns"
                            )));
                        }
                    }
                    Topic::Scene | Topic::Other => {}
                }
            }
            Record::Metadata(m) if m.name == DATASET_RECORD => dataset_record = Some(m.metadata),
            Record::Footer(_) => footer = true,
            _ => {}
        }
        Ok(())
    })?;
    if !footer {
        return Err(DataError::Truncated("no footer record".into()));
    }
    for (i, &(_, topic, _)) in REQUIRED.iter().enumerate() {
        if !seen[i] {
            return Err(DataError::MissingChannel { topic });
        }
    }
    let info = dataset_record
        .ok_or_else(|| DataError::Corrupt(format!("no `{DATASET_RECORD}` metadata record")))?;
    let count = |key: &str| -> Result<u64, DataError> {
        info.get(key).and_then(|v| v.parse().ok()).ok_or_else(|| {
            DataError::Corrupt(format!("`{DATASET_RECORD}` lacks a numeric `{key}`"))
        })
    };
    if info.get("format_version").map(String::as_str) != Some(FORMAT_VERSION) {
        return Err(DataError::Corrupt(format!(
            "format_version {:?}, this reader understands {FORMAT_VERSION}",
            info.get("format_version")
        )));
    }
    let n_episodes = count("episodes")?;
    let n_steps = count("steps")?;
    if heads.len() as u64 != n_episodes || steps.len() as u64 != n_steps {
        return Err(DataError::Corrupt(format!(
            "{} episodes and {} steps found, the dataset record says {n_episodes} and {n_steps}",
            heads.len(),
            steps.len()
        )));
    }

    // Step counts come from the file: check them against the messages actually present before
    // reserving memory for them (a record claiming 4·10⁹ steps would otherwise abort).
    let claimed: u64 = heads.values().map(|h| u64::from(h.steps)).sum();
    if claimed != steps.len() as u64 {
        return Err(DataError::Corrupt(format!(
            "the episode records claim {claimed} steps in all, the file holds {} step messages",
            steps.len()
        )));
    }
    let mut episodes: Vec<Episode> = Vec::with_capacity(heads.len());
    for (k, (&index, head)) in heads.iter().enumerate() {
        if index as usize != k {
            return Err(DataError::Corrupt(format!("episode {k} is missing")));
        }
        episodes.push(Episode {
            meta: head.record.meta.clone(),
            steps: Vec::with_capacity(head.steps as usize),
            scene: head.record.scene.clone(),
        });
    }
    steps.sort_by_key(|s| (s.episode, s.index));
    for mut s in steps {
        let ep = episodes
            .get_mut(s.episode as usize)
            .ok_or_else(|| DataError::Corrupt(format!("step of unknown episode {}", s.episode)))?;
        let head = &heads[&s.episode];
        if s.index as usize != ep.steps.len() || s.index >= head.steps {
            return Err(DataError::Corrupt(format!(
                "episode {}: step {} out of sequence",
                s.episode, s.index
            )));
        }
        if head.offset.checked_add(s.step.t_ns) != Some(s.log_time) {
            return Err(DataError::Corrupt(format!(
                "episode {} step {}: log time {} ≠ offset {} + t_ns {}",
                s.episode, s.index, s.log_time, head.offset, s.step.t_ns
            )));
        }
        s.step.frames = tf.remove(&s.log_time).ok_or_else(|| {
            DataError::Corrupt(format!(
                "episode {} step {}: no `/tf` message at {} ns",
                s.episode, s.index, s.log_time
            ))
        })?;
        ep.steps.push(s.step);
    }
    if let Some(t) = tf.keys().next() {
        return Err(DataError::Corrupt(format!(
            "`/tf` message at {t} ns belongs to no step"
        )));
    }
    for (k, ep) in episodes.iter().enumerate() {
        if ep.steps.len() != heads[&(k as u32)].steps as usize {
            return Err(DataError::Corrupt(format!(
                "episode {k}: {} steps found, {} expected",
                ep.steps.len(),
                heads[&(k as u32)].steps
            )));
        }
    }
    Ok(Dataset { episodes })
}

fn decode_episode(data: &[u8], log_time: u64) -> Result<(u32, EpisodeHead), DataError> {
    let err = |error| DataError::Decode {
        topic: EPISODE_TOPIC,
        log_time,
        error,
    };
    let mut d = Dec::new(data);
    let (mut index, mut offset, mut steps, mut cbor) = (0, 0, 0, None);
    while let Some((f, v)) = d.next_field().map_err(err)? {
        match f {
            1 => index = v.as_u32(1, "index").map_err(err)?,
            2 => offset = v.as_u64(2, "log_time_offset_ns").map_err(err)?,
            3 => steps = v.as_u32(3, "steps").map_err(err)?,
            5 => cbor = Some(v.as_bytes(5, "record_cbor").map_err(err)?),
            _ => {}
        }
    }
    let cbor = cbor.ok_or_else(|| DataError::Labels {
        episode: index,
        detail: "no `record_cbor` field".into(),
    })?;
    let record: EpisodeRecord = ciborium::from_reader(cbor).map_err(|e| DataError::Labels {
        episode: index,
        detail: e.to_string(),
    })?;
    Ok((
        index,
        EpisodeHead {
            offset,
            steps,
            record,
        },
    ))
}

fn triples(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn decode_step(data: &[u8], log_time: u64) -> Result<StepBody, DataError> {
    let err = |error| DataError::Decode {
        topic: STEP_TOPIC,
        log_time,
        error,
    };
    let bad = |field, name, detail: String| DataError::Decode {
        topic: STEP_TOPIC,
        log_time,
        error: ProtoError::Field {
            field,
            name,
            detail,
        },
    };
    let mut d = Dec::new(data);
    let (mut episode, mut index, mut t_ns, mut has_hand) = (0, 0, 0, false);
    let (mut state, mut action, mut hand) = (Vec::new(), Vec::new(), Vec::new());
    while let Some((f, v)) = d.next_field().map_err(err)? {
        match f {
            1 => episode = v.as_u32(1, "episode").map_err(err)?,
            2 => index = v.as_u32(2, "index").map_err(err)?,
            3 => t_ns = v.as_u64(3, "t_ns").map_err(err)?,
            4 => v.push_floats(4, "state", &mut state).map_err(err)?,
            5 => v.push_floats(5, "action", &mut action).map_err(err)?,
            6 => v.push_floats(6, "hand_keypoints", &mut hand).map_err(err)?,
            7 => has_hand = v.as_bool(7, "has_hand_keypoints").map_err(err)?,
            _ => {}
        }
    }
    if state.len() < PROPRIO_DIM || !(state.len() - PROPRIO_DIM).is_multiple_of(3) {
        return Err(bad(
            4,
            "state",
            format!("{} floats is not 10 + 3P", state.len()),
        ));
    }
    let action: [f32; PROPRIO_DIM] = action.as_slice().try_into().map_err(|_| {
        bad(
            5,
            "action",
            format!("{} floats, expected {PROPRIO_DIM}", action.len()),
        )
    })?;
    if !hand.len().is_multiple_of(3) || (!has_hand && !hand.is_empty()) {
        return Err(bad(6, "hand_keypoints", format!("{} floats", hand.len())));
    }
    let mut proprio = [0.0; PROPRIO_DIM];
    proprio.copy_from_slice(&state[..PROPRIO_DIM]);
    Ok(StepBody {
        episode,
        index,
        log_time,
        step: Step {
            t_ns,
            proprio,
            keypoints: triples(&state[PROPRIO_DIM..]),
            action,
            frames: Vec::new(),
            hand_keypoints: has_hand.then(|| triples(&hand)),
        },
    })
}
