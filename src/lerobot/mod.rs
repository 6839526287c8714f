//! `export lerobot`: datasets as one LeRobot dataset (format v3.0, LeRobot 0.4 and later), so
//! that LeRobot's loaders, pyarrow and pandas read the demos where their users already work.
//!
//! ```text
//! DIR/meta/info.json                          fps 10, features with per-dim names, totals
//! DIR/meta/stats.json                         min/max/mean/std/count/quantiles per feature
//! DIR/meta/tasks.parquet                      task_index, task (the pandas index)
//! DIR/meta/episodes/chunk-000/file-000.parquet one row per episode: LeRobot's columns, then
//!                                             embodiment, gap, seed, success, robot_feasible,
//!                                             replay_failure, source, k* quantiles if stored
//! DIR/data/chunk-000/file-000.parquet         one row per frame: indices, timestamp,
//!                                             observation.state [10 + 3P], action [10]
//! ```
//! `observation.state` is the unified state (grasp point, 6D rotation, width, then the task
//! keypoints), `action` the next absolute proprio, exactly as the MCAP datasets store them. All
//! episodes must be of one task (one state layout); robot and human episodes, at any gaps,
//! share the dataset and are told apart by the episode columns. The directory is written
//! whole and swapped into place ([`crate::fsutil::TempDir`]).

pub mod stats;
pub mod table;

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::data::{Dataset, Episode, KstarSummary};
use crate::embodiment::proprio::PROPRIO_DIM;
use crate::rollout::CONTROL_HZ;
use table::{Table, Values};

/// The LeRobot dataset format version written.
pub const CODEBASE_VERSION: &str = "v3.0";
/// Frames per second: the control rate.
pub const FPS: u32 = CONTROL_HZ as u32;
/// Files per chunk directory and the file-size caps LeRobot's writer uses (recorded in
/// `info.json`; an export is one data file).
const CHUNKS_SIZE: u32 = 1000;
const DATA_FILES_MB: u32 = 100;
const VIDEO_FILES_MB: u32 = 200;
/// How far (ns) a step's time may lie from `frame_index / fps`.
const TIME_TOLERANCE_NS: u64 = 100_000;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum LeRobotError {
    #[error("no episodes to export")]
    Empty,
    #[error("{source_name}, episode {index} (seed {seed}): {problem}")]
    Episode {
        source_name: String,
        index: usize,
        seed: u64,
        problem: String,
    },
    #[error("--out {path}: {problem}")]
    Out { path: PathBuf, problem: String },
    #[error(transparent)]
    Task(#[from] crate::task::TaskError),
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
    #[error("parquet table: {0}")]
    Table(String),
    #[error(transparent)]
    Fs(#[from] crate::fsutil::FsError),
}

/// What an export wrote.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ExportSummary {
    pub out: PathBuf,
    pub task: String,
    pub episodes: usize,
    pub frames: usize,
}

/// Per-dimension names of the state: proprio, then `<object>_<n>.{x,y,z}` for the n-th
/// keypoint on each object, in the scene file's order.
pub fn state_names(scene: &crate::task::Scene) -> Vec<String> {
    let mut names = action_names();
    for (i, k) in scene.keypoints.iter().enumerate() {
        let n = scene.keypoints[..i]
            .iter()
            .filter(|p| p.object == k.object)
            .count();
        names.extend(["x", "y", "z"].map(|a| format!("{}_{n}.{a}", k.object)));
    }
    names
}

/// Per-dimension names of an action (a proprio).
pub fn action_names() -> Vec<String> {
    let mut v: Vec<String> = ["x", "y", "z"].map(String::from).to_vec();
    v.extend((0..6).map(|i| format!("rot6d_{i}")));
    v.push("width".into());
    debug_assert_eq!(v.len(), PROPRIO_DIM);
    v
}

/// Frames and per-episode rows, gathered in input order.
struct Gathered {
    state_dim: usize,
    frames: Frames,
    episodes: Vec<EpisodeRow>,
}

#[derive(Default)]
struct Frames {
    episode_index: Vec<i64>,
    frame_index: Vec<i64>,
    timestamp: Vec<f32>,
    state: Vec<f32>,
    action: Vec<f32>,
}

struct EpisodeRow {
    source: String,
    from: usize,
    to: usize,
    ep: crate::data::EpisodeMeta,
}

fn gather(inputs: &[(String, Dataset)], state_dim: usize) -> Result<Gathered, LeRobotError> {
    let mut frames = Frames::default();
    let mut episodes = Vec::new();
    for (name, ds) in inputs {
        for (index, ep) in ds.episodes.iter().enumerate() {
            let bad = |problem: String| LeRobotError::Episode {
                source_name: name.clone(),
                index,
                seed: ep.meta.seed,
                problem,
            };
            check_episode(ep, state_dim).map_err(bad)?;
            let e = episodes.len() as i64;
            let from = frames.frame_index.len();
            for (t, s) in ep.steps.iter().enumerate() {
                frames.episode_index.push(e);
                frames.frame_index.push(t as i64);
                frames.timestamp.push(t as f32 / FPS as f32);
                frames.state.extend(s.state_vec());
                frames.action.extend_from_slice(&s.action);
            }
            episodes.push(EpisodeRow {
                source: name.clone(),
                from,
                to: frames.frame_index.len(),
                ep: ep.meta.clone(),
            });
        }
    }
    Ok(Gathered {
        state_dim,
        frames,
        episodes,
    })
}

/// An episode fits the dataset: steps at the dataset's rate, every state of `state_dim`.
fn check_episode(ep: &Episode, state_dim: usize) -> Result<(), String> {
    if ep.steps.is_empty() {
        return Err("has no steps".into());
    }
    let t0 = ep.steps[0].t_ns;
    let dt = 1_000_000_000 / u64::from(FPS);
    for (t, s) in ep.steps.iter().enumerate() {
        if s.state_dim() != state_dim {
            return Err(format!(
                "step {t} has a state of {} values, the task's is {state_dim}",
                s.state_dim()
            ));
        }
        let want = t as u64 * dt;
        if s.t_ns.wrapping_sub(t0).abs_diff(want) > TIME_TOLERANCE_NS {
            return Err(format!("step {t} is not at {FPS} Hz (t = {} ns)", s.t_ns));
        }
    }
    Ok(())
}

/// The task all inputs share, or an error naming the first episode of another.
fn common_task(inputs: &[(String, Dataset)]) -> Result<String, LeRobotError> {
    let mut task: Option<&str> = None;
    for (name, ds) in inputs {
        for (index, ep) in ds.episodes.iter().enumerate() {
            match task {
                None => task = Some(&ep.meta.task),
                Some(t) if t != ep.meta.task => {
                    return Err(LeRobotError::Episode {
                        source_name: name.clone(),
                        index,
                        seed: ep.meta.seed,
                        problem: format!(
                            "is a {} episode, but the first one is {t}: one dataset holds one task",
                            ep.meta.task
                        ),
                    });
                }
                Some(_) => {}
            }
        }
    }
    task.map(str::to_string).ok_or(LeRobotError::Empty)
}

/// Writes every episode of `inputs` (named for the `source` column) as one LeRobot dataset
/// at `out`. An existing non-empty `out` is only replaced with `overwrite`, and only if it
/// holds a `meta/info.json` (an earlier export).
pub fn export(
    inputs: &[(String, Dataset)],
    out: &Path,
    overwrite: bool,
) -> Result<ExportSummary, LeRobotError> {
    let task_name = common_task(inputs)?;
    let task = crate::task::by_name(&task_name)?;
    let names = state_names(task.scene());
    let g = gather(inputs, names.len())?;
    check_out(out, overwrite)?;
    let dir = crate::fsutil::TempDir::create(out)?;
    let root = dir.temp_path();
    let mkdir = |p: &Path| {
        std::fs::create_dir_all(p).map_err(|error| crate::fsutil::FsError::Io {
            path: p.to_path_buf(),
            op: "create directory",
            error,
        })
    };
    for d in ["meta/episodes/chunk-000", "data/chunk-000"] {
        mkdir(&root.join(d))?;
    }
    let total_frames = g.frames.frame_index.len();
    data_table(&g).write(&root.join("data/chunk-000/file-000.parquet"))?;
    episodes_table(&g, &task_name).write(&root.join("meta/episodes/chunk-000/file-000.parquet"))?;
    tasks_table(&task_name).write(&root.join("meta/tasks.parquet"))?;
    let info = info_json(&names, g.episodes.len(), total_frames);
    write_json(&root.join("meta/info.json"), &info)?;
    write_json(&root.join("meta/stats.json"), &stats_json(&g))?;
    dir.commit()?;
    Ok(ExportSummary {
        out: out.to_path_buf(),
        task: task_name,
        episodes: g.episodes.len(),
        frames: total_frames,
    })
}

fn check_out(out: &Path, overwrite: bool) -> Result<(), LeRobotError> {
    let bad = |problem: &str| LeRobotError::Out {
        path: out.to_path_buf(),
        problem: problem.to_string(),
    };
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(bad("is a file; give a directory"));
    }
    let empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_none());
    if empty {
        return Ok(());
    }
    if !overwrite {
        return Err(bad(
            "is not empty; pass --overwrite to replace an earlier export",
        ));
    }
    if !out.join("meta/info.json").is_file() {
        return Err(bad(
            "holds no meta/info.json: --overwrite only replaces an earlier export",
        ));
    }
    Ok(())
}

fn write_json(path: &Path, v: &Value) -> Result<(), LeRobotError> {
    let text = serde_json::to_string_pretty(v).expect("JSON values serialize");
    Ok(crate::fsutil::write_atomic(path, text.as_bytes())?)
}

fn data_table(g: &Gathered) -> Table {
    let f = &g.frames;
    let n = f.frame_index.len() as i64;
    Table::new()
        .column(
            "observation.state",
            Values::F32List {
                width: g.state_dim,
                values: f.state.clone(),
            },
        )
        .column(
            "action",
            Values::F32List {
                width: PROPRIO_DIM,
                values: f.action.clone(),
            },
        )
        .column("timestamp", Values::F32(f.timestamp.clone()))
        .column("frame_index", Values::I64(f.frame_index.clone()))
        .column("episode_index", Values::I64(f.episode_index.clone()))
        .column("index", Values::I64((0..n).collect()))
        .column("task_index", Values::I64(vec![0; n as usize]))
}

fn episodes_table(g: &Gathered, task: &str) -> Table {
    let eps = &g.episodes;
    let n = eps.len();
    let ints = |f: &dyn Fn(&EpisodeRow) -> i64| Values::I64(eps.iter().map(f).collect());
    let mut t = Table::new()
        .column("episode_index", Values::I64((0..n as i64).collect()))
        .column("tasks", Values::StrList(vec![vec![task.to_string()]; n]))
        .column("length", ints(&|e| (e.to - e.from) as i64))
        .column("data/chunk_index", Values::I64(vec![0; n]))
        .column("data/file_index", Values::I64(vec![0; n]))
        .column("dataset_from_index", ints(&|e| e.from as i64))
        .column("dataset_to_index", ints(&|e| e.to as i64))
        .column("meta/episodes/chunk_index", Values::I64(vec![0; n]))
        .column("meta/episodes/file_index", Values::I64(vec![0; n]))
        .column(
            "embodiment",
            Values::Str(eps.iter().map(|e| e.ep.embodiment.to_string()).collect()),
        )
        .column(
            "gap",
            Values::F32(eps.iter().map(|e| e.ep.gap_level).collect()),
        )
        .column("seed", Values::U64(eps.iter().map(|e| e.ep.seed).collect()))
        .column(
            "success",
            Values::Bool(eps.iter().map(|e| e.ep.success).collect()),
        )
        .column(
            "robot_feasible",
            Values::OptBool(eps.iter().map(|e| e.ep.robot_feasible).collect()),
        )
        .column(
            "replay_failure",
            Values::OptStr(eps.iter().map(|e| e.ep.replay_failure.clone()).collect()),
        )
        .column(
            "source",
            Values::Str(eps.iter().map(|e| e.source.clone()).collect()),
        );
    let kstar: Vec<Option<KstarSummary>> = eps
        .iter()
        .map(|e| {
            e.ep.kstar
                .as_ref()
                .and_then(|k| KstarSummary::from_samples(k.iter().copied()))
        })
        .collect();
    if kstar.iter().any(Option::is_some) {
        type Pick = fn(&KstarSummary) -> Option<f64>;
        let cols: [(&str, Pick); 6] = [
            ("kstar/never_share", |k| Some(k.never_share)),
            ("kstar/p10", |k| k.p10),
            ("kstar/p25", |k| k.p25),
            ("kstar/p50", |k| k.p50),
            ("kstar/p75", |k| k.p75),
            ("kstar/p90", |k| k.p90),
        ];
        for (name, pick) in cols {
            let v = kstar.iter().map(|k| k.as_ref().and_then(pick)).collect();
            t = t.column(name, Values::OptF64(v));
        }
    }
    t
}

/// `meta/tasks.parquet`: pandas (and so LeRobot's `load_tasks`) reads `task` as the index.
fn tasks_table(task: &str) -> Table {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null},
        ],
        "creator": {"library": "xdiffusion", "version": env!("CARGO_PKG_VERSION")},
    });
    Table::new()
        .column("task_index", Values::I64(vec![0]))
        .column("task", Values::Str(vec![task.to_string()]))
        .metadata("pandas", pandas.to_string())
}

fn info_json(state_names: &[String], episodes: usize, frames: usize) -> Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "franka_panda",
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_MB,
        "video_files_size_in_mb": VIDEO_FILES_MB,
        "fps": FPS,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": {
            "observation.state": {
                "dtype": "float32", "shape": [state_names.len()], "names": state_names,
            },
            "action": {"dtype": "float32", "shape": [PROPRIO_DIM], "names": action_names()},
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        },
    })
}

fn stats_json(g: &Gathered) -> Value {
    let f = &g.frames;
    let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    let ints = |v: &[i64]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    let n = f.frame_index.len();
    let features: [(&str, Vec<f64>, usize); 7] = [
        ("observation.state", wide(&f.state), g.state_dim),
        ("action", wide(&f.action), PROPRIO_DIM),
        ("timestamp", wide(&f.timestamp), 1),
        ("frame_index", ints(&f.frame_index), 1),
        ("episode_index", ints(&f.episode_index), 1),
        ("index", (0..n).map(|i| i as f64).collect(), 1),
        ("task_index", vec![0.0; n], 1),
    ];
    let mut out = serde_json::Map::new();
    for (name, values, width) in features {
        if let Some(s) = stats::feature_stats(&values, width) {
            out.insert(name.to_string(), s);
        }
    }
    Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_state_layout() {
        let task = crate::task::by_name("push-plate").expect("task");
        let names = state_names(task.scene());
        assert_eq!(names.len(), PROPRIO_DIM + 3 * task.scene().keypoints.len());
        assert_eq!(names[9], "width");
        assert_eq!(names[10], "plate_0.x");
        assert_eq!(names[13], "plate_1.x");
    }
}
