//! Hostile input, one test per repro of issue 20: counts and sizes beyond their limits,
//! wrapping seeds, datasets whose labels contradict the flags, damaged checkpoints and caches,
//! interrupted retrains and stale temp files. Each must end in a typed error (exit 1, or 2 for
//! a usage error), never a panic (exit 101) or an abort (134), and leave no file behind.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Arc, OnceLock};

use xdiffusion::data::proto::{Dec, Enc};
use xdiffusion::data::{
    DataError, Dataset, Embodiment, decode_dataset, encode_dataset, write_dataset,
};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{GenerateConfig, generate};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// A fresh directory under the system temp dir, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("xdiff-bad-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        Tmp(d)
    }
}

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn xdiff<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(args)
        .output()
        .expect("xdiff runs")
}

/// Asserts a typed error: exit `code` (1 or 2), no panic, and every `needles` in stderr.
fn assert_error(out: &Output, code: i32, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "expected {n:?} in: {err}");
    }
    err
}

/// Names in `dir` that look like temp files of an atomic write.
fn temps_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(".tmp-"))
                .collect()
        })
        .unwrap_or_default()
}

/// One generated episode (as `xdiff generate` makes it), task `task`, body `embodiment`.
fn dataset(task: &str, embodiment: Embodiment, gap: f32) -> Dataset {
    let t = xdiffusion::task::by_name(task).expect("task");
    let cfg = GenerateConfig {
        embodiment,
        gap_level: gap,
        episodes: 1,
        seed: 0,
        replay: false,
    };
    generate(t.as_ref(), Arc::new(PandaModel::embedded()), &cfg, None).expect("generates")
}

/// Shared fixtures, made once per test binary.
struct Fixtures {
    _dir: Tmp,
    robot_push: PathBuf,
    robot_drawer: PathBuf,
    human_push_g05: PathBuf,
    human_push: Dataset,
    /// A robot-only policy trained for 2 steps (the checkpoint tests tamper with copies).
    trained: PathBuf,
}

fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        let dir = Tmp::new("fixtures");
        let robot_push = dir.join("robot-push.mcap");
        write_dataset(&robot_push, &dataset("push-plate", Embodiment::Robot, 0.0)).unwrap();
        let robot_drawer = dir.join("robot-drawer.mcap");
        write_dataset(
            &robot_drawer,
            &dataset("close-drawer", Embodiment::Robot, 0.0),
        )
        .unwrap();
        let human_push = dataset("push-plate", Embodiment::Human, 0.5);
        let human_push_g05 = dir.join("human-push-g0.5.mcap");
        write_dataset(&human_push_g05, &human_push).unwrap();
        let trained = dir.join("trained");
        let out = xdiff(
            [
                "train",
                "--task",
                "push-plate",
                "--method",
                "robot-only",
                "--quick",
                "--steps",
                "2",
                "--robot-data",
            ]
            .map(std::ffi::OsString::from)
            .into_iter()
            .chain([
                robot_push.clone().into(),
                "--out".into(),
                trained.clone().into(),
            ]),
        );
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        Fixtures {
            _dir: dir,
            robot_push,
            robot_drawer,
            human_push_g05,
            human_push,
            trained,
        }
    })
}

/// A copy of the trained fixture in `dir`, as a new checkpoint directory.
fn copy_trained(dir: &Path) -> PathBuf {
    let to = dir.join("ckpt");
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(&fixtures().trained).unwrap().flatten() {
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to
}

fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
}

fn eval(dir: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<std::ffi::OsString> = vec!["eval".into(), dir.into()];
    args.extend(extra.iter().map(Into::into));
    xdiff(args)
}

// ---------------------------------------------------------------------------------------------
// Counts and sizes
// ---------------------------------------------------------------------------------------------

#[test]
fn eval_rollout_counts_beyond_the_limit_are_errors() {
    // Checked before the directory is read: no checkpoint needed.
    for n in ["18446744073709551615", "1000000000000", "0"] {
        let out = xdiff(["eval", "/nonexistent", "--rollouts", n]);
        assert_error(&out, 1, &["--rollouts", "MAX_ROLLOUTS"]);
    }
}

#[test]
fn kstar_draw_counts_beyond_the_limit_are_errors() {
    let out = xdiff(["kstar", "--task", "push-plate", "--draws", "1000000000000"]);
    assert_error(&out, 1, &["--draws", "MAX_DRAWS"]);
}

#[test]
fn study_toml_counts_beyond_their_limits_are_errors() {
    let dir = Tmp::new("toml");
    let text = xdiffusion::study::StudyConfig::embedded_text("quick").unwrap();
    let cases = [
        (
            "rollouts = 30",
            "rollouts = 1000000000000",
            "eval.rollouts",
            "MAX_ROLLOUTS",
        ),
        (
            "batch_size = 64",
            "batch_size = 1000000000000",
            "train.batch_size",
            "MAX_BATCH",
        ),
        (
            "hidden = 256",
            "hidden = 1000000000",
            "train.hidden",
            "MAX_WIDTH",
        ),
        (
            "draws = 16",
            "draws = 1000000000000",
            "classifier.draws",
            "MAX_DRAWS",
        ),
        (
            "parallel_cells = 2",
            "parallel_cells = 100000",
            "run.parallel_cells",
            "MAX_PARALLEL_CELLS",
        ),
    ];
    for (i, (from, to, field, limit)) in cases.iter().enumerate() {
        assert!(text.contains(from), "profile lacks {from:?}");
        let f = dir.join(format!("s{i}.toml"));
        std::fs::write(&f, text.replacen(from, to, 1)).unwrap();
        let out = xdiff([
            "study".as_ref(),
            "--config".as_ref(),
            f.as_os_str(),
            "--print-config".as_ref(),
        ]);
        assert_error(&out, 1, &[field, limit, "s"]);
    }
}

#[test]
fn thread_counts_beyond_the_limit_are_errors() {
    for n in ["18446744073709551615", "100000", "0"] {
        let out = xdiff(["--threads", n, "robot", "limits"]);
        assert_error(&out, 1, &["--threads", "MAX_THREADS"]);
    }
    let ok = xdiff(["--threads", "1", "robot", "limits"]);
    assert_eq!(ok.status.code(), Some(0));
    // rayon's own variable gets the same bound.
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(["robot", "limits"])
        .env("RAYON_NUM_THREADS", "100000")
        .output()
        .unwrap();
    assert_error(&out, 1, &["RAYON_NUM_THREADS", "MAX_THREADS"]);
}

// ---------------------------------------------------------------------------------------------
// MCAP step counts
// ---------------------------------------------------------------------------------------------

/// Re-writes an MCAP dataset with each `/xdiff/episode` message's `steps` field replaced.
fn with_episode_steps(bytes: &[u8], steps: u64) -> Vec<u8> {
    use mcap::records::{MessageHeader, Record as R};
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let (mut schemas, mut channels) = (BTreeMap::new(), BTreeMap::new());
    let mut episode_channel = None;
    for r in mcap::read::ChunkFlattener::new(bytes).unwrap() {
        match r.unwrap() {
            R::Schema { header, data } => {
                let id = w.add_schema(&header.name, &header.encoding, &data).unwrap();
                schemas.insert(header.id, id);
            }
            R::Channel(c) => {
                let id = w
                    .add_channel(
                        schemas[&c.schema_id],
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .unwrap();
                if c.topic == xdiffusion::data::mcap::EPISODE_TOPIC {
                    episode_channel = Some(c.id);
                }
                channels.insert(c.id, id);
            }
            R::Message { header, data } => {
                let data: Cow<[u8]> = if Some(header.channel_id) == episode_channel {
                    let mut e = Enc::new();
                    let mut d = Dec::new(&data);
                    while let Some((f, v)) = d.next_field().unwrap() {
                        match f {
                            1 | 2 => e.uint64(f, v.as_u64(f, "n").unwrap()),
                            3 => e.uint64(3, steps),
                            4 => e.string(4, v.as_str(4, "json").unwrap()),
                            5 => e.bytes(5, v.as_bytes(5, "cbor").unwrap()),
                            _ => {}
                        }
                    }
                    Cow::Owned(e.into_bytes())
                } else {
                    data
                };
                let h = MessageHeader {
                    channel_id: channels[&header.channel_id],
                    ..header
                };
                w.write_to_known_channel(&h, &data).unwrap();
            }
            R::Metadata(m) => w.write_metadata(&m).unwrap(),
            _ => {}
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn an_episode_claiming_four_billion_steps_is_an_error_before_any_allocation() {
    let f = fixtures();
    let bytes = std::fs::read(&f.robot_push).unwrap();
    // The helper itself is faithful: with the true count the file reads back as before.
    let steps = decode_dataset(&bytes).unwrap().episodes[0].steps.len() as u64;
    assert_eq!(
        decode_dataset(&with_episode_steps(&bytes, steps)).unwrap(),
        decode_dataset(&bytes).unwrap()
    );
    let bad = with_episode_steps(&bytes, 4_000_000_000);
    let e = decode_dataset(&bad).expect_err("4e9 steps");
    assert!(matches!(e.kind(), DataError::Corrupt(_)), "{e}");
    assert!(e.to_string().contains("4000000000"), "{e}");
    let dir = Tmp::new("steps");
    let path = dir.join("huge.mcap");
    std::fs::write(&path, &bad).unwrap();
    for cmd in ["inspect", "replay"] {
        let out = xdiff([cmd.as_ref(), path.as_os_str()]);
        assert_error(&out, 1, &["huge.mcap", "claim 4000000000 steps"]);
    }
    let out = xdiff([
        "train".as_ref(),
        "--task".as_ref(),
        "push-plate".as_ref(),
        "--robot-data".as_ref(),
        path.as_os_str(),
        "--out".as_ref(),
        dir.join("never").as_os_str(),
    ]);
    assert_error(&out, 1, &["claim 4000000000 steps"]);
    assert!(!dir.join("never").exists());
    assert!(temps_in(&dir).is_empty(), "{:?}", temps_in(&dir));
}

// ---------------------------------------------------------------------------------------------
// Replayed start labels
// ---------------------------------------------------------------------------------------------

#[test]
fn a_replayed_start_of_another_scene_is_an_error_not_a_panic() {
    let f = fixtures();
    let drawer = xdiffusion::data::read_dataset(&f.robot_drawer).unwrap();
    let drawer_start = drawer.episodes[0].meta.extra["start"].clone();
    let dir = Tmp::new("start");
    // A start label of another task (close-drawer's objects) under the push-plate task label,
    // and the start of an older scene that lacks one of push-plate's objects.
    let mut other = f.human_push.clone();
    other.episodes[0]
        .meta
        .extra
        .insert("start".into(), drawer_start);
    let mut older = f.human_push.clone();
    let start = older.episodes[0].meta.extra.get_mut("start").unwrap();
    let objects = start["objects"].as_object_mut().unwrap();
    let dropped = objects.keys().next().unwrap().clone();
    objects.remove(&dropped);
    for (name, ds) in [("other.mcap", &other), ("older.mcap", &older)] {
        let path = dir.join(name);
        write_dataset(&path, ds).unwrap();
        let before = std::fs::read(&path).unwrap();
        let out = xdiff(["replay".as_ref(), path.as_os_str(), "--json".as_ref()]);
        assert_error(
            &out,
            1,
            &["`start` label has no pose for object", "push-plate"],
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            before,
            "the file is untouched"
        );
        assert!(temps_in(&dir).is_empty());
    }
    let e = xdiffusion::replay::replay_episode(
        xdiffusion::task::by_name("push-plate").unwrap().as_ref(),
        Arc::new(PandaModel::embedded()),
        0,
        &older.episodes[0],
    )
    .expect_err("an incomplete start");
    assert!(e.to_string().contains(&dropped), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Checkpoints
// ---------------------------------------------------------------------------------------------

#[test]
fn checkpoint_horizons_that_select_no_or_too_many_actions_are_errors() {
    let dir = Tmp::new("horizons");
    for t_a in [0, 99] {
        let ckpt = copy_trained(&dir);
        edit_json(&ckpt.join("checkpoint.json"), |v| {
            v["config"]["horizons"]["t_a"] = t_a.into();
        });
        let out = eval(&ckpt, &["--rollouts", "1"]);
        assert_error(
            &out,
            1,
            &["checkpoint.json", "horizons", &format!("T_a={t_a}")],
        );
        std::fs::remove_dir_all(&ckpt).unwrap();
    }
}

#[test]
fn a_checkpoint_normalizer_of_the_wrong_length_is_an_error() {
    let dir = Tmp::new("norm");
    for part in ["obs", "action"] {
        let ckpt = copy_trained(&dir);
        edit_json(&ckpt.join("checkpoint.json"), |v| {
            let scale = v["normalizer"][part]["scale"].as_array_mut().unwrap();
            scale.pop();
        });
        let out = eval(&ckpt, &["--rollouts", "1"]);
        assert_error(&out, 1, &[&format!("normalizer.{part}.scale has")]);
        std::fs::remove_dir_all(&ckpt).unwrap();
    }
}

/// Rewrites `ema.safetensors` with its first tensor's dtype set to `dtype` (bytes unchanged),
/// and records the new length and hash in `checkpoint.json`, as a converter would.
fn retype_first_tensor(ckpt: &Path, dtype: &str) {
    let path = ckpt.join("ema.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let first = header
        .keys()
        .find(|k| *k != "__metadata__")
        .unwrap()
        .clone();
    header[&first]["dtype"] = dtype.into();
    let h = serde_json::to_vec(&header).unwrap();
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&h);
    out.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(&path, &out).unwrap();
    edit_json(&ckpt.join("checkpoint.json"), |v| {
        for f in v["files"].as_array_mut().unwrap() {
            if f["name"] == "ema" {
                f["bytes"] = (out.len() as u64).into();
                f["fnv1a"] = format!("{:016x}", xdiffusion::hash::fnv1a64(&out)).into();
            }
        }
    });
}

#[test]
fn a_checkpoint_tensor_stored_as_f16_or_f64_is_an_error_not_a_backend_panic() {
    let dir = Tmp::new("dtype");
    for dtype in ["F16", "F64"] {
        let ckpt = copy_trained(&dir);
        retype_first_tensor(&ckpt, dtype);
        let out = eval(&ckpt, &["--rollouts", "1"]);
        assert_error(&out, 1, &["ema.safetensors", &format!("stored as {dtype}")]);
        std::fs::remove_dir_all(&ckpt).unwrap();
    }
}

#[test]
fn eval_text_output_warns_about_non_finite_actions() {
    let dir = Tmp::new("nonfinite");
    let ckpt = copy_trained(&dir);
    // A finite, non-zero but subnormal scale passes validation; unnormalizing divides by it,
    // so every predicted action overflows to infinity.
    edit_json(&ckpt.join("checkpoint.json"), |v| {
        v["normalizer"]["action"]["scale"][0] = 1e-45.into();
    });
    let out = eval(&ckpt, &["--rollouts", "2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("warning: 2 of 2 rollouts ended on a non-finite action"),
        "{err}"
    );
}

// ---------------------------------------------------------------------------------------------
// Seeds
// ---------------------------------------------------------------------------------------------

#[test]
fn seed_ranges_that_would_wrap_are_errors() {
    let dir = Tmp::new("seeds");
    let out_file = dir.join("wrapped.mcap");
    let out = xdiff([
        "--seed".as_ref(),
        "18446744073709551610".as_ref(),
        "generate".as_ref(),
        "--task".as_ref(),
        "push-plate".as_ref(),
        "--embodiment".as_ref(),
        "robot".as_ref(),
        "--episodes".as_ref(),
        "7".as_ref(),
        "--out".as_ref(),
        out_file.as_os_str(),
    ]);
    assert_error(&out, 1, &["7 seeds from 18446744073709551610"]);
    assert!(!out_file.exists());
    assert!(temps_in(&dir).is_empty());
    let out = xdiff([
        "eval",
        "/nonexistent",
        "--first-seed",
        "18446744073709551615",
        "--rollouts",
        "2",
    ]);
    assert_error(
        &out,
        1,
        &["--first-seed", "2 seeds from 18446744073709551615"],
    );
    // The library checks it too, whatever the caller.
    assert!(xdiffusion::limits::seed_range("s", u64::MAX, 2).is_err());
}

// ---------------------------------------------------------------------------------------------
// Dataset labels against `train` flags
// ---------------------------------------------------------------------------------------------

fn train_args(dir: &Path, extra: &[&std::ffi::OsStr]) -> Vec<std::ffi::OsString> {
    let mut v: Vec<std::ffi::OsString> =
        ["train", "--task", "push-plate", "--quick", "--steps", "2"]
            .iter()
            .map(Into::into)
            .collect();
    v.extend(extra.iter().map(|s| s.to_os_string()));
    v.push("--out".into());
    v.push(dir.join("out").into());
    v
}

#[test]
fn train_rejects_datasets_whose_labels_contradict_its_flags() {
    let f = fixtures();
    let dir = Tmp::new("labels");
    // Another task's robot demos.
    let out = xdiff(train_args(
        &dir,
        &["--robot-data".as_ref(), f.robot_drawer.as_os_str()],
    ));
    assert_error(
        &out,
        1,
        &["robot-drawer.mcap", "task = close-drawer", "push-plate"],
    );
    // Human demos recorded at g = 0.5 given as g = 1.
    let out = xdiff(train_args(
        &dir,
        &[
            "--method".as_ref(),
            "naive".as_ref(),
            "--robot-data".as_ref(),
            f.robot_push.as_os_str(),
            "--human-data".as_ref(),
            f.human_push_g05.as_os_str(),
            "--gap".as_ref(),
            "1".as_ref(),
        ],
    ));
    assert_error(&out, 1, &["human-push-g0.5.mcap", "gap_level = 0.5", "1"]);
    // Human demos given as robot demos.
    let out = xdiff(train_args(
        &dir,
        &["--robot-data".as_ref(), f.human_push_g05.as_os_str()],
    ));
    assert_error(&out, 1, &["embodiment = human"]);
    // A demo count beside the file that gives the demos: a usage error.
    let out = xdiff(train_args(
        &dir,
        &[
            "--robot-demos".as_ref(),
            "50".as_ref(),
            "--robot-data".as_ref(),
            f.robot_push.as_os_str(),
        ],
    ));
    assert_error(&out, 2, &["--robot-demos", "--robot-data"]);
    assert!(!dir.join("out").exists());
    assert!(temps_in(&dir).is_empty(), "{:?}", temps_in(&dir));
}

#[test]
fn train_takes_the_gap_of_the_human_data_when_no_gap_is_given() {
    let f = fixtures();
    let dir = Tmp::new("gap-from-file");
    let out = xdiff(train_args(
        &dir,
        &[
            "--method".as_ref(),
            "naive".as_ref(),
            "--robot-data".as_ref(),
            f.robot_push.as_os_str(),
            "--human-data".as_ref(),
            f.human_push_g05.as_os_str(),
            "--json".as_ref(),
        ],
    ));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/method.json")).unwrap()).unwrap();
    assert_eq!(meta["gap"], serde_json::json!(0.5));
}

// ---------------------------------------------------------------------------------------------
// Interrupted retrains
// ---------------------------------------------------------------------------------------------

fn dir_bytes(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut m = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.file_type().unwrap().is_file() {
            m.insert(
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            );
        }
    }
    m
}

#[test]
fn train_refuses_a_non_empty_out_without_overwrite() {
    let f = fixtures();
    let dir = Tmp::new("refuse");
    let out_dir = dir.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(out_dir.join("notes.txt"), "mine").unwrap();
    let robot = ["--robot-data".as_ref(), f.robot_push.as_os_str()];
    let out = xdiff(train_args(&dir, &robot));
    assert_error(&out, 1, &["is not empty", "--overwrite"]);
    // --overwrite replaces only what `xdiff train` wrote.
    let mut args = train_args(&dir, &robot);
    args.push("--overwrite".into());
    let out = xdiff(args);
    assert_error(&out, 1, &["holds no method.json"]);
    assert_eq!(
        std::fs::read_to_string(out_dir.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(temps_in(&dir).is_empty());
}

#[test]
fn a_kill_during_a_retrain_leaves_the_old_method_whole_and_the_next_run_cleans_up() {
    let f = fixtures();
    let dir = Tmp::new("kill");
    let out_dir = dir.join("out");
    let robot = ["--robot-data".as_ref(), f.robot_push.as_os_str()];
    let first = xdiff(train_args(&dir, &robot));
    assert_eq!(first.status.code(), Some(0));
    let before = dir_bytes(&out_dir);
    assert!(before.contains_key("method.json"));
    // Retrain long enough to write a mid-training checkpoint (every 1000 steps), then kill -9.
    let mut args = train_args(&dir, &robot);
    let steps = args.iter().position(|a| a == "2").unwrap();
    args[steps] = "100000".into();
    args.push("--overwrite".into());
    let mut child = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(&args)
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let checkpointed = || {
        temps_in(&dir)
            .iter()
            .any(|t| dir.join(t).join("checkpoint.json").exists())
    };
    while !checkpointed() {
        assert!(
            started.elapsed().as_secs() < 300,
            "no mid-training checkpoint"
        );
        assert!(child.try_wait().unwrap().is_none(), "training ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(dir_bytes(&out_dir), before, "the old method is untouched");
    assert_eq!(temps_in(&dir).len(), 1, "the killed run's temp dir");
    // `eval` still runs the old, complete method.
    let ev = eval(&out_dir, &["--rollouts", "1", "--json"]);
    assert_eq!(ev.status.code(), Some(0));
    // The next retrain removes the stale temp dir and replaces the method.
    let mut args = train_args(&dir, &robot);
    args.push("--overwrite".into());
    let again = xdiff(args);
    assert_eq!(
        again.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert!(temps_in(&dir).is_empty(), "{:?}", temps_in(&dir));
    assert!(out_dir.join("method.json").exists());
}

// ---------------------------------------------------------------------------------------------
// Caches
// ---------------------------------------------------------------------------------------------

#[test]
fn a_cache_entry_with_one_flipped_bit_is_an_error_naming_the_file() {
    use xdiffusion::study::Cache;
    let dir = Tmp::new("cache");
    let cache = Cache::new(dir.join("cache"));
    let payload = serde_json::to_vec(&serde_json::json!({"robot_slot_share": 1.0})).unwrap();
    for kind in ["policy-outcome", "kstar", "human-demos"] {
        let got = cache
            .get_or_make(&("key", kind), kind, || Ok(payload.clone()))
            .unwrap();
        assert_eq!(got, payload);
        let path = cache.entry_path(&("key", kind), kind).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 3;
        bytes[last] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        let e = cache
            .get_or_make(&("key", kind), kind, || panic!("must not recompute"))
            .expect_err("a flipped bit");
        let text = e.to_string();
        assert!(
            text.contains(&path.display().to_string()) && text.contains("damaged cache entry"),
            "{text}"
        );
    }
    // A decoding failure of an intact entry names the file too (the demo cache's case).
    let ds_bytes = encode_dataset(&fixtures().human_push).unwrap();
    let e = cache
        .get_or_make_decoded(
            &"demos",
            "human-demos",
            || Ok(ds_bytes[..ds_bytes.len() / 2].to_vec()),
            decode_dataset,
        )
        .expect_err("half a dataset");
    let path = cache.entry_path(&"demos", "human-demos").unwrap();
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
}

// ---------------------------------------------------------------------------------------------
// URDF, eval edge values, leftovers
// ---------------------------------------------------------------------------------------------

#[test]
fn a_nan_urdf_origin_is_an_error() {
    let dir = Tmp::new("urdf");
    let text = xdiffusion::embodiment::panda::model::EMBEDDED_URDF;
    let joint = text.find("<joint name=\"panda_joint3\"").unwrap();
    let at = joint + text[joint..].find("<origin xyz=\"").unwrap() + "<origin xyz=\"".len();
    let end = at + text[at..].find('"').unwrap();
    let edited = format!("{}NaN 0 0{}", &text[..at], &text[end..]);
    let path = dir.join("nan.urdf");
    std::fs::write(&path, edited).unwrap();
    let out = xdiff([
        "robot".as_ref(),
        "fk".as_ref(),
        "--q".as_ref(),
        "0,0,0,-1.5,0,1.5,0".as_ref(),
        "--json".as_ref(),
        "--urdf".as_ref(),
        path.as_os_str(),
    ]);
    assert_error(&out, 1, &["nan.urdf", "panda_joint3", "must be finite"]);
    assert!(out.stdout.is_empty(), "no `null` pose is printed");
}

#[test]
fn generate_into_an_existing_directory_is_an_error_and_leaves_no_temp_file() {
    let dir = Tmp::new("gen-dir");
    let target = dir.join("existing");
    std::fs::create_dir_all(&target).unwrap();
    let out = xdiff([
        "generate".as_ref(),
        "--task".as_ref(),
        "push-plate".as_ref(),
        "--embodiment".as_ref(),
        "robot".as_ref(),
        "--episodes".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        target.as_os_str(),
    ]);
    assert_error(&out, 1, &["existing", "is a directory"]);
    assert!(temps_in(&dir).is_empty(), "{:?}", temps_in(&dir));
    // The library refuses it as well, before writing a byte.
    let e = xdiffusion::fsutil::write_atomic(&target, b"x").expect_err("a directory");
    assert!(e.to_string().contains("is a directory"), "{e}");
    assert!(temps_in(&dir).is_empty(), "{:?}", temps_in(&dir));
}

#[test]
fn generate_counts_are_bounded() {
    for n in ["0", "18446744073709551615"] {
        let out = xdiff([
            "generate",
            "--task",
            "push-plate",
            "--embodiment",
            "robot",
            "--episodes",
            n,
            "--out",
            "/nonexistent/x.mcap",
        ]);
        assert_error(&out, 1, &["--episodes", "MAX_EPISODES"]);
    }
}

/// A pid no process has: above the kernel's maximum (4 194 304 on 64-bit Linux).
const DEAD_PID: u32 = 2_000_000_000;

#[test]
fn stale_temp_files_of_a_killed_writer_are_removed_by_the_next_write() {
    let dir = Tmp::new("stale");
    let path = dir.join("out.mcap");
    let stale = dir.join(format!("out.mcap.tmp-{DEAD_PID}-0"));
    let stale_dir = dir.join(format!("out.mcap.tmp-{DEAD_PID}-1"));
    let live = dir.join(format!("out.mcap.tmp-{}-99", std::process::id()));
    let unrelated = dir.join(format!("other.mcap.tmp-{DEAD_PID}-0"));
    // Another machine's writer on a shared disk: its pid means nothing here.
    let other_host = dir.join(format!("out.mcap.tmp-{DEAD_PID}-2-notthis0"));
    for p in [&stale, &live, &unrelated, &other_host] {
        std::fs::write(p, b"half").unwrap();
    }
    std::fs::create_dir_all(stale_dir.join("sub")).unwrap();
    xdiffusion::fsutil::write_atomic(&path, b"new").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"new");
    assert!(
        !stale.exists() && !stale_dir.exists(),
        "stale temps removed"
    );
    assert!(live.exists(), "a live writer's temp file stays");
    assert!(unrelated.exists(), "another path's temp file stays");
    assert!(other_host.exists(), "another host's temp file stays");
    // (Temp names as this build writes them, with the host tag, are removed by the kill test.)
    // Through the CLI too: a dataset write removes what a killed `generate` left.
    let out_file = dir.join("robot.mcap");
    let stale = dir.join(format!("robot.mcap.tmp-{DEAD_PID}-0"));
    std::fs::write(&stale, b"half").unwrap();
    let out = xdiff([
        "generate".as_ref(),
        "--task".as_ref(),
        "push-plate".as_ref(),
        "--embodiment".as_ref(),
        "robot".as_ref(),
        "--episodes".as_ref(),
        "1".as_ref(),
        "--json".as_ref(),
        "--out".as_ref(),
        out_file.as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    assert!(out_file.exists() && !stale.exists());
}

#[test]
fn the_gitignore_matches_temp_files() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/.gitignore")).unwrap();
    assert!(text.lines().any(|l| l.trim() == "*.tmp-*"), "{text}");
}

#[test]
fn the_parameter_estimate_bounds_the_built_network_from_above() {
    use xdiffusion::diffusion::{DenoiserConfig, MlpConfig, NetShape, UnetConfig};
    let shape = NetShape {
        horizon: 16,
        action_dim: 10,
        cond_dim: 2 * 37,
    };
    let nets = [
        DenoiserConfig::Mlp(MlpConfig::default()),
        DenoiserConfig::Mlp(MlpConfig {
            hidden: 8,
            blocks: 1,
            step_embed_dim: 4,
        }),
        DenoiserConfig::Unet(UnetConfig::default()),
        DenoiserConfig::Unet(UnetConfig {
            down_dims: vec![16, 32],
            kernel_size: 3,
            step_embed_dim: 8,
        }),
    ];
    for net in nets {
        let est = net.param_estimate(&shape);
        let real = net.build(shape, 0).unwrap().num_params() as u64;
        assert!(
            est >= real && est <= real + real / 2,
            "{}: estimate {est}, built {real}",
            net.name()
        );
    }
    // A checkpoint asking for a network beyond the limit is refused before allocating it.
    let huge = DenoiserConfig::Mlp(MlpConfig {
        hidden: 4096,
        blocks: 64,
        step_embed_dim: 16,
    });
    let e = huge.build(shape, 0).err().expect("too big");
    assert!(e.to_string().contains("MAX_PARAMS"), "{e}");
}

/// The fuzz targets' own code (`fuzz/src/lib.rs`), to replay their inputs here.
#[path = "../../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz_support;

/// Every input a fuzz target once crashed on (`fuzz/regressions/<target>/`) now gives a typed
/// error through the target's own code, and the seeds still decode or load.
#[test]
fn fuzz_regressions_are_typed_errors_and_the_seeds_still_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let files = |dir: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .map(|rd| rd.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        v.sort();
        v
    };
    let scratch = Tmp::new("fuzz-replay");
    let run = |target: &str, data: &[u8]| -> Result<String, String> {
        match target {
            "mcap_decode" => fuzz_support::mcap_one(data).map(|n| n.to_string()),
            _ => fuzz_support::checkpoint_one(&scratch, data).map(|s| format!("{s:?}")),
        }
    };
    let mut replayed = 0;
    for target in ["mcap_decode", "checkpoint_load"] {
        for f in files(&format!("regressions/{target}")) {
            let r = run(target, &std::fs::read(&f).unwrap());
            assert!(r.is_err(), "{}: {r:?}", f.display());
            replayed += 1;
        }
        let seeds = files(&format!("seeds/{target}"));
        assert!(!seeds.is_empty(), "{target} has seeds");
        for f in seeds {
            let r = run(target, &std::fs::read(&f).unwrap());
            assert!(r.is_ok(), "{}: {r:?}", f.display());
        }
    }
    assert!(replayed >= 2, "the regressions are there");
}

#[test]
fn a_length_prefix_past_the_end_of_its_record_is_an_error_not_an_allocation() {
    // The dataset record's name, "xdiffusion.dataset", is a u32-length-prefixed string in an
    // uncompressed metadata record: claim 4 GB for it.
    let bytes = encode_dataset(&fixtures().human_push).unwrap();
    let name = xdiffusion::data::mcap::DATASET_RECORD.as_bytes();
    let mut prefixed = (name.len() as u32).to_le_bytes().to_vec();
    prefixed.extend_from_slice(name);
    let at = bytes
        .windows(prefixed.len())
        .position(|w| w == prefixed.as_slice())
        .expect("the metadata record");
    let mut bad = bytes.clone();
    bad[at..at + 4].copy_from_slice(&0xF000_0000u32.to_le_bytes());
    let e = decode_dataset(&bad).expect_err("a length past the record");
    assert!(matches!(e.kind(), DataError::Corrupt(_)), "{e}");
    assert!(e.to_string().contains("length prefix"), "{e}");
}

#[test]
fn set_overrides_name_the_key_they_could_not_find() {
    // train: trainer keys may drop `train.`; a typo lists the keys that exist there.
    let out = xdiff([
        "train",
        "--task",
        "push-plate",
        "--quick",
        "--set",
        "horizon.t_a=3",
        "--out",
        "/nonexistent/never-written",
    ]);
    assert_error(&out, 1, &["horizon.t_a", "horizons"]);
    // study: a key of neither the study nor the method configuration names both.
    let out = xdiff([
        "study",
        "--quick",
        "--set",
        "eval.rolouts=5",
        "--print-config",
    ]);
    assert_error(
        &out,
        1,
        &["eval.rolouts", "rollouts", "neither a study setting"],
    );
    // A study key and a method key, resolved into the printed configuration.
    let out = xdiff([
        "study",
        "--quick",
        "--set",
        "eval.rollouts=5",
        "--set",
        "horizons.t_a=8",
        "--print-config",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("rollouts = 5"), "{text}");
    assert!(text.contains(r#"set = ["horizons.t_a=8"]"#), "{text}");
}
