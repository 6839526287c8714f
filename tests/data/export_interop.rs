//! Where users already work: LeRobot exports read by pyarrow, MCAP files (datasets and eval
//! recordings) by the official Python `mcap` reader, checkpoint weights that carry their
//! normalizer.
//!
//! The Python side runs `$XDIFF_PYTHON` (`.ci/run` sets it to a venv with pyarrow and mcap),
//! else `python3` if it imports both; without either, the Rust-side checks run and the Python
//! reads are skipped with a note (a fresh machine has only the Rust toolchain).
#![cfg(feature = "lerobot")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;
use xdiffusion::data::{Dataset, KstarSummary, read_dataset, write_dataset};

fn xdiff(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_xdiff"))
        .args(["--threads", "2"])
        .args(args)
        .output()
        .expect("xdiff runs");
    assert!(
        out.status.success(),
        "xdiff {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// The interpreter with pyarrow and mcap: `$XDIFF_PYTHON` (which must work: CI sets it), else
/// `python3` if it imports both, else none (the Python half of these tests is skipped, with a
/// note on how to run it).
fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("XDIFF_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let ok = Command::new("python3")
        .args(["-c", "import pyarrow, mcap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!(
            "skipping the Python reads: no XDIFF_PYTHON, and python3 lacks pyarrow or mcap. \
             Run .ci/run, or `python3 -m venv target/pyenv && target/pyenv/bin/pip install \
             pyarrow mcap` and set XDIFF_PYTHON=target/pyenv/bin/python"
        );
    }
    ok.then(|| PathBuf::from("python3"))
}

/// Runs `script` with `args`; its stdout is one JSON value. `None` when no Python is set up.
fn py(script: &str, args: &[&Path]) -> Option<Value> {
    let out = Command::new(python()?)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).expect("the script prints JSON"))
}

/// Small datasets and a tiny trained method, made once: robot demos, human demos at two gaps
/// (replayed, so they carry feasibility labels), and 2 recorded eval rollouts.
fn fixture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("xdiff-interop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("fixture dir");
        let p = |f: &str| d.join(f).display().to_string();
        let gen_args = |body: &str, gap: &str, out: &str| {
            let mut a = vec!["generate", "--task", "push-plate", "--embodiment", body];
            a.extend([
                "--gap",
                gap,
                "--episodes",
                "2",
                "--replay",
                "--json",
                "--out",
            ]);
            a.push(out);
            a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
        };
        for (body, gap, out) in [
            ("robot", "0", "r.mcap"),
            ("human", "0.5", "h.mcap"),
            ("human", "0.25", "h2.mcap"),
        ] {
            let a = gen_args(body, gap, &p(out));
            xdiff(&a.iter().map(String::as_str).collect::<Vec<_>>());
        }
        let (r, m) = (p("r.mcap"), p("M"));
        xdiff(&[
            "train",
            "--task",
            "push-plate",
            "--quick",
            "--steps",
            "20",
            "--robot-data",
            &r,
            "--human-demos",
            "0",
            "--json",
            "--out",
            &m,
        ]);
        let roll = p("roll.mcap");
        xdiff(&["eval", &m, "--rollouts", "2", "--record", &roll, "--json"]);
        d
    })
}

const READ_LEROBOT: &str = r#"
import json, sys, pyarrow.parquet as pq
root = sys.argv[1]
data = pq.read_table(f"{root}/data/chunk-000/file-000.parquet")
eps = pq.read_table(f"{root}/meta/episodes/chunk-000/file-000.parquet")
tasks = pq.read_table(f"{root}/meta/tasks.parquet")
first = {}
for row in data.select(["episode_index", "frame_index", "observation.state", "action"]).to_pylist():
    if row["frame_index"] == 0:
        first[row["episode_index"]] = [row["observation.state"], row["action"]]
print(json.dumps({
    "info": json.load(open(f"{root}/meta/info.json")),
    "stats": json.load(open(f"{root}/meta/stats.json")),
    "frames": data.num_rows,
    "data_columns": data.schema.names,
    "frame_episodes": data.column("episode_index").to_pylist(),
    "episodes": eps.to_pylist(),
    "first": [first[i] for i in sorted(first)],
    "tasks": tasks.to_pylist(),
    "tasks_index": tasks.schema.pandas_metadata["index_columns"],
}))
"#;

#[test]
fn a_lerobot_export_of_robot_and_human_files_reads_back_in_pyarrow() {
    let d = fixture();
    let files = ["r.mcap", "h.mcap", "h2.mcap"].map(|f| d.join(f));
    let out = d.join("D");
    let mut args = vec!["export".to_string(), "lerobot".into()];
    args.extend(files.iter().map(|f| f.display().to_string()));
    args.extend(["--out".into(), out.display().to_string(), "--json".into()]);
    xdiff(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let inputs: Vec<Dataset> = files
        .iter()
        .map(|f| read_dataset(f).expect("read"))
        .collect();
    let episodes: Vec<_> = inputs.iter().flat_map(|d| &d.episodes).collect();
    let frames: usize = episodes.iter().map(|e| e.steps.len()).sum();

    let Some(v) = py(READ_LEROBOT, &[out.as_path()]) else {
        return;
    };
    assert_eq!(v["info"]["codebase_version"], "v3.0");
    assert_eq!(v["info"]["fps"], 10);
    assert_eq!(v["info"]["total_episodes"], episodes.len());
    assert_eq!(v["info"]["total_frames"], frames);
    assert_eq!(v["frames"], frames);
    assert_eq!(v["stats"]["action"]["count"][0], frames);
    let state = &v["info"]["features"]["observation.state"];
    let dim = episodes[0].state_dim().expect("steps");
    assert_eq!(state["shape"][0], dim);
    assert_eq!(state["names"].as_array().map(Vec::len), Some(dim));
    for c in [
        "episode_index",
        "frame_index",
        "timestamp",
        "index",
        "task_index",
        "action",
    ] {
        assert!(
            v["data_columns"].as_array().unwrap().contains(&c.into()),
            "{c}"
        );
    }
    assert_eq!(v["tasks"][0]["task"], "push-plate");
    assert_eq!(v["tasks_index"][0], "task");

    let rows = v["episodes"].as_array().expect("episode rows");
    assert_eq!(rows.len(), episodes.len());
    let mut next = 0;
    for (i, (row, ep)) in rows.iter().zip(&episodes).enumerate() {
        let m = &ep.meta;
        assert_eq!(row["episode_index"], i);
        assert_eq!(row["embodiment"], m.embodiment.name());
        assert_eq!(row["gap"].as_f64(), Some(f64::from(m.gap_level)));
        assert_eq!(row["seed"], m.seed);
        assert_eq!(row["success"], m.success);
        assert_eq!(row["robot_feasible"], serde_json::json!(m.robot_feasible));
        assert_eq!(row["replay_failure"], serde_json::json!(m.replay_failure));
        assert_eq!(row["length"], ep.steps.len());
        assert_eq!(row["dataset_from_index"], next);
        next += ep.steps.len();
        assert_eq!(row["dataset_to_index"], next);
        assert_eq!(row["tasks"][0], "push-plate");
        // Values compared as f32 (JSON carries them as the f64 of each f32).
        let got = |k: usize| -> Vec<f32> {
            v["first"][i][k]
                .as_array()
                .expect("list")
                .iter()
                .map(|x| x.as_f64().expect("number") as f32)
                .collect()
        };
        assert_eq!(got(0), ep.steps[0].state_vec(), "episode {i} first state");
        assert_eq!(
            got(1),
            ep.steps[0].action.to_vec(),
            "episode {i} first action"
        );
    }
    let per_frame = v["frame_episodes"].as_array().expect("column");
    for (i, ep) in episodes.iter().enumerate() {
        let n = per_frame.iter().filter(|e| **e == i).count();
        assert_eq!(n, ep.steps.len());
    }
    // Both bodies and every gap made it in.
    let has = |k: &str, x: Value| rows.iter().any(|r| r[k] == x);
    assert!(has("embodiment", "robot".into()) && has("embodiment", "human".into()));
    assert!(has("gap", 0.5.into()) && has("gap", 0.25.into()));
}

#[test]
fn stored_kstar_becomes_episode_quantiles() {
    let d = fixture();
    let mut ds = read_dataset(d.join("h.mcap")).expect("read");
    for (i, ep) in ds.episodes.iter_mut().enumerate() {
        let k = (0..20u16).map(|j| (j % 5 != i as u16).then_some(j * 3 + i as u16));
        ep.meta.kstar = Some(k.collect());
    }
    let (hk, out) = (d.join("hk.mcap"), d.join("K"));
    write_dataset(&hk, &ds).expect("write");
    xdiffusion::lerobot::export(&[("hk".into(), ds.clone())], &out, false).expect("export");
    let Some(v) = py(
        r#"
import json, sys, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1] + "/meta/episodes/chunk-000/file-000.parquet")
print(json.dumps(t.select(["kstar/p10", "kstar/p50", "kstar/p90", "kstar/never_share"]).to_pylist()))
"#,
        &[out.as_path()],
    ) else {
        return;
    };
    for (row, ep) in v.as_array().expect("rows").iter().zip(&ds.episodes) {
        let k = ep.meta.kstar.clone().expect("stored");
        let s = KstarSummary::from_samples(k).expect("samples");
        assert_eq!(row["kstar/p10"].as_f64(), s.p10);
        assert_eq!(row["kstar/p50"].as_f64(), s.p50);
        assert_eq!(row["kstar/p90"].as_f64(), s.p90);
        assert_eq!(row["kstar/never_share"].as_f64(), Some(s.never_share));
    }
}

const READ_MCAP: &str = r#"
import json, sys
from collections import Counter
from mcap.reader import make_reader
out = {}
for path in sys.argv[1:]:
    with open(path, "rb") as f:
        r = make_reader(f)
        topics = Counter()
        schemas = {}
        for schema, channel, message in r.iter_messages():
            topics[channel.topic] += 1
            schemas[channel.topic] = schema.name
    out[path] = {"topics": topics, "schemas": schemas}
print(json.dumps(out))
"#;

#[test]
fn datasets_and_eval_recordings_open_in_the_official_mcap_reader() {
    let d = fixture();
    let (r, roll) = (d.join("r.mcap"), d.join("roll.mcap"));
    let Some(v) = py(READ_MCAP, &[r.as_path(), roll.as_path()]) else {
        return;
    };
    for f in [&r, &roll] {
        let ds = read_dataset(f).expect("read");
        let got = &v[f.display().to_string()];
        let steps: usize = ds.episodes.iter().map(|e| e.steps.len()).sum();
        assert_eq!(got["topics"]["/xdiff/episode"], ds.episodes.len(), "{f:?}");
        assert_eq!(got["topics"]["/xdiff/step"], steps, "{f:?}");
        assert_eq!(got["topics"]["/tf"], steps, "{f:?}");
        assert_eq!(got["schemas"]["/tf"], "foxglove.FrameTransforms");
    }
    // The recording is a dataset: 2 robot rollouts from the test seeds, which `inspect` reads.
    let s: Value =
        serde_json::from_str(&xdiff(&["inspect", &roll.display().to_string(), "--json"]))
            .expect("summary JSON");
    assert_eq!(s["episodes"], 2);
    assert_eq!(
        s["per_episode"][0]["seed"],
        xdiffusion::eval::FIRST_TEST_SEED
    );
}

#[test]
fn checkpoint_weights_carry_their_normalizer() {
    let m = fixture().join("M");
    let bytes = std::fs::read(m.join("ema.safetensors")).expect("weights");
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let header: Value = serde_json::from_slice(&bytes[8..8 + n]).expect("header JSON");
    let meta: Value = serde_json::from_str(
        header["__metadata__"]["xdiffusion"]
            .as_str()
            .expect("an `xdiffusion` metadata entry"),
    )
    .expect("metadata JSON");
    let ckpt = xdiffusion::diffusion::checkpoint::read_meta(&m).expect("checkpoint.json");
    let norm: xdiffusion::diffusion::ObsActNormalizer =
        serde_json::from_value(meta["normalizer"].clone()).expect("normalizer");
    assert_eq!(norm, ckpt.normalizer);
    assert_eq!(
        meta["shape"],
        serde_json::to_value(ckpt.shape).expect("shape")
    );
}

#[test]
fn export_refuses_mixed_tasks_and_foreign_directories() {
    let d = fixture();
    let r = read_dataset(d.join("r.mcap")).expect("read");
    let mut other = r.clone();
    other.episodes[1].meta.task = "close-drawer".into();
    let e = xdiffusion::lerobot::export(&[("x".into(), other)], &d.join("X"), false)
        .expect_err("two tasks");
    assert!(e.to_string().contains("one dataset holds one task"), "{e}");
    let foreign = d.join("foreign");
    std::fs::create_dir_all(&foreign).expect("dir");
    std::fs::write(foreign.join("notes.txt"), "mine").expect("file");
    for overwrite in [false, true] {
        let input = [("r".to_string(), r.clone())];
        let e = xdiffusion::lerobot::export(&input, &foreign, overwrite).expect_err("foreign");
        assert!(e.to_string().contains("--out"), "{e}");
    }
    assert!(foreign.join("notes.txt").is_file(), "left alone");
    let e = xdiffusion::lerobot::export(&[], &d.join("E"), false).expect_err("empty");
    assert!(matches!(e, xdiffusion::lerobot::LeRobotError::Empty));
}
