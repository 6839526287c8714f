//! Shared by the fuzz targets: what each does with one input, the input framings that get
//! past the integrity checks (chunk CRCs, weight-file hashes) so that mutations reach the
//! decoders behind them, and the seeds. `tests/cli/bad_input.rs` includes this file to replay
//! `fuzz/regressions/` through the same code.
//!
//! Seeds are written by either target when `XDIFF_FUZZ_SEEDS` names the `fuzz/seeds` dir
//! (`XDIFF_FUZZ_SEEDS=fuzz/seeds cargo +nightly fuzz run mcap_decode -- -runs=0`).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use xdiffusion::data::mcap::{DATASET_RECORD, EPISODE_TOPIC, FORMAT_VERSION, STEP_TOPIC, TF_TOPIC};
use xdiffusion::data::synthetic::{self, SyntheticConfig};

/// First byte of a framed dataset input; any other first byte means "raw MCAP bytes".
pub const FRAMED: u8 = 1;

const TOPICS: [(&str, &str); 4] = [
    (EPISODE_TOPIC, xdiffusion::data::mcap::EPISODE_SCHEMA),
    (STEP_TOPIC, xdiffusion::data::mcap::STEP_SCHEMA),
    (TF_TOPIC, "foxglove.FrameTransforms"),
    ("/scene", "foxglove.SceneUpdate"),
];

fn take<'a>(data: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
    if data.len() < n {
        return None;
    }
    let (a, b) = data.split_at(n);
    *data = b;
    Some(a)
}

/// What `mcap_decode` does with one input: decode it (rebuilt first if framed) and, if it
/// decodes, summarise it as `inspect` does. Returns the episode count or the error's text.
pub fn mcap_one(data: &[u8]) -> Result<usize, String> {
    let bytes = match data.first() {
        Some(&FRAMED) => framed_to_mcap(data).ok_or("not a framed input")?,
        _ => data.to_vec(),
    };
    let ds = xdiffusion::data::decode_dataset(&bytes).map_err(|e| e.to_string())?;
    let _ = xdiffusion::data::DatasetSummary::new(&ds).to_text();
    Ok(ds.len())
}

/// What `checkpoint_load` does with one input: write it into `dir`, load the policy and, if
/// it loads, predict one chunk and select its executed actions (what `eval` does next).
pub fn checkpoint_one(dir: &Path, data: &[u8]) -> Result<xdiffusion::diffusion::NetShape, String> {
    let (json, weights) = split_checkpoint(data).ok_or("not a checkpoint input")?;
    write_checkpoint(dir, json, weights);
    let policy = xdiffusion::diffusion::Policy::load(dir).map_err(|e| e.to_string())?;
    let shape = policy.shape();
    let obs = vec![0.25f32; shape.cond_dim];
    if let Ok(chunk) = policy.predict(&obs, 1) {
        let _ = policy.executable(&chunk);
    }
    Ok(shape)
}

/// A framed input as a well-formed MCAP file (uncompressed chunks, correct CRCs):
/// `[1][episodes u32][steps u64]` then records `[topic u8][log_time u64][len u16][bytes]`.
pub fn framed_to_mcap(mut data: &[u8]) -> Option<Vec<u8>> {
    take(&mut data, 1)?;
    let episodes = u32::from_le_bytes(take(&mut data, 4)?.try_into().ok()?);
    let steps = u64::from_le_bytes(take(&mut data, 8)?.try_into().ok()?);
    let opts = mcap::WriteOptions::new().compression(None);
    let mut w = opts.create(Cursor::new(Vec::new())).ok()?;
    let none = BTreeMap::new();
    let mut ch = [0u16; 4];
    for (i, (topic, schema)) in TOPICS.iter().enumerate() {
        let s = w.add_schema(schema, "protobuf", b"").ok()?;
        ch[i] = w.add_channel(s, topic, "protobuf", &none).ok()?;
    }
    let mut seq = 0;
    while !data.is_empty() {
        let topic = take(&mut data, 1)?[0] as usize % 4;
        let log_time = u64::from_le_bytes(take(&mut data, 8)?.try_into().ok()?);
        let len = u16::from_le_bytes(take(&mut data, 2)?.try_into().ok()?) as usize;
        let len = len.min(data.len());
        let body = take(&mut data, len)?;
        let header = mcap::records::MessageHeader {
            channel_id: ch[topic],
            sequence: seq,
            log_time,
            publish_time: log_time,
        };
        seq += 1;
        w.write_to_known_channel(&header, body).ok()?;
    }
    let mut m = BTreeMap::new();
    m.insert("format".to_string(), DATASET_RECORD.to_string());
    m.insert("format_version".to_string(), FORMAT_VERSION.to_string());
    m.insert("episodes".to_string(), episodes.to_string());
    m.insert("steps".to_string(), steps.to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: DATASET_RECORD.to_string(),
        metadata: m,
    })
    .ok()?;
    w.finish().ok()?;
    Some(w.into_inner().into_inner())
}

/// The framed input holding the messages of an MCAP dataset file.
pub fn mcap_to_framed(bytes: &[u8], episodes: u32, steps: u64) -> Vec<u8> {
    use mcap::records::Record;
    let mut out = vec![FRAMED];
    out.extend_from_slice(&episodes.to_le_bytes());
    out.extend_from_slice(&steps.to_le_bytes());
    let mut topic_of = BTreeMap::new();
    for r in mcap::read::ChunkFlattener::new(bytes).expect("an MCAP file") {
        match r.expect("a readable record") {
            Record::Channel(c) => {
                let t = TOPICS
                    .iter()
                    .position(|(t, _)| *t == c.topic)
                    .expect("known topic");
                topic_of.insert(c.id, t as u8);
            }
            Record::Message { header, data } => {
                out.push(topic_of[&header.channel_id]);
                out.extend_from_slice(&header.log_time.to_le_bytes());
                out.extend_from_slice(&(data.len() as u16).to_le_bytes());
                out.extend_from_slice(&data);
            }
            _ => {}
        }
    }
    out
}

/// A checkpoint input: `[json length u32][checkpoint.json][ema.safetensors]`.
pub fn split_checkpoint(data: &[u8]) -> Option<(&[u8], &[u8])> {
    let n = u32::from_le_bytes(data.get(..4)?.try_into().ok()?) as usize;
    let json = data.get(4..4usize.checked_add(n)?)?;
    Some((json, &data[4 + n..]))
}

/// Writes a checkpoint input into `dir`, with the weight file's length and hash recorded in
/// the JSON when it has a `files` list (so the fuzzer gets past the integrity check).
pub fn write_checkpoint(dir: &Path, json: &[u8], weights: &[u8]) {
    let mut json = json.to_vec();
    if let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(&json)
        && let Some(obj) = v.as_object_mut()
    {
        obj.insert(
            "files".into(),
            serde_json::json!([{
                "name": "ema",
                "file": "ema.safetensors",
                "bytes": weights.len(),
                "fnv1a": format!("{:016x}", xdiffusion::hash::fnv1a64(weights)),
            }]),
        );
        json = serde_json::to_vec(&v).expect("a JSON value serializes");
    }
    std::fs::write(dir.join("checkpoint.json"), json).expect("scratch dir is writable");
    std::fs::write(dir.join("ema.safetensors"), weights).expect("scratch dir is writable");
}

/// A per-process scratch directory (in memory where /dev/shm exists).
pub fn scratch_dir(tag: &str) -> std::path::PathBuf {
    let base = Path::new("/dev/shm");
    let base = if base.is_dir() {
        base.to_path_buf()
    } else {
        std::env::temp_dir()
    };
    let d = base.join(format!("xdiff-fuzz-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Writes the seed inputs into `$XDIFF_FUZZ_SEEDS/<target>/`, if that variable is set.
pub fn write_seeds_if_asked() {
    let Some(root) = std::env::var_os("XDIFF_FUZZ_SEEDS") else {
        return;
    };
    let root = Path::new(&root);
    let cfg = SyntheticConfig {
        steps: 6,
        keypoints: 2,
        frames: 2,
    };
    let ds = synthetic::dataset(2, 7, &cfg);
    let raw = xdiffusion::data::encode_dataset(&ds).expect("encodes");
    let dir = root.join("mcap_decode");
    std::fs::create_dir_all(&dir).expect("seed dir");
    std::fs::write(dir.join("raw-2-episodes.mcap"), &raw).expect("seed");
    let steps = ds.total_steps() as u64;
    std::fs::write(
        dir.join("framed-2-episodes.bin"),
        mcap_to_framed(&raw, 2, steps),
    )
    .expect("seed");

    let dir = root.join("checkpoint_load");
    std::fs::create_dir_all(&dir).expect("seed dir");
    let ckpt = scratch_dir("seed-ckpt");
    tiny_checkpoint(&ckpt);
    let json = std::fs::read(ckpt.join("checkpoint.json")).expect("json");
    let weights = std::fs::read(ckpt.join("ema.safetensors")).expect("weights");
    let mut seed = (json.len() as u32).to_le_bytes().to_vec();
    seed.extend_from_slice(&json);
    seed.extend_from_slice(&weights);
    std::fs::write(dir.join("tiny-mlp.bin"), seed).expect("seed");
    let _ = std::fs::remove_dir_all(&ckpt);
}

/// A one-step checkpoint of a tiny MLP on two synthetic loops (a few KB).
fn tiny_checkpoint(dir: &Path) {
    use xdiffusion::diffusion::window::make_windows;
    use xdiffusion::diffusion::{
        ActionFrame, DenoiserConfig, EpisodeData, Horizons, MlpConfig, ObsActNormalizer,
        TrainConfig, TrainSet, Trainer,
    };
    let eps: Vec<EpisodeData> = (0..2)
        .map(|i| EpisodeData {
            states: (0..20)
                .map(|t| vec![t as f32 * 0.01 + i as f32, 0.5])
                .collect(),
            actions: (0..20)
                .map(|t| vec![t as f32 * 0.02, 0.1 * i as f32])
                .collect(),
            tag: i,
        })
        .collect();
    let norm = ObsActNormalizer::fit(&eps).expect("fits");
    let set = TrainSet::ungated(make_windows(&eps, Horizons::default()).expect("windows"));
    let cfg = TrainConfig {
        net: DenoiserConfig::Mlp(MlpConfig {
            hidden: 8,
            blocks: 1,
            step_embed_dim: 4,
        }),
        steps: 1,
        batch_size: 4,
        warmup_steps: 0,
        checkpoint_every: 0,
        action_frame: ActionFrame::Absolute,
        identity_dims: Vec::new(),
        ..TrainConfig::quick()
    };
    let mut t = Trainer::new(cfg, &set, norm).expect("trainer");
    t.train(Some(dir), false).expect("trains");
}
