//! The study harness's mechanics, with a small deterministic runner defined here (success
//! drawn from a hash of the cell and the rollout). The real cell runner (data, training,
//! evaluation) is tested by the method's own tests; this file checks resume, sharding and
//! merge, thread-count independence, config errors, the cache and the report's verdicts.

use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use xdiffusion::method::Method;
use xdiffusion::study::cache::{Cache, fnv1a128};
use xdiffusion::study::claims::DESIGN_DIFFERENCE;
use xdiffusion::study::config::RobotDemos;
use xdiffusion::study::report::{Verdict, claims};
use xdiffusion::study::results::Summary;
use xdiffusion::study::{
    Cell, CellContext, CellOutcome, CellRunner, GridOverrides, RunOptions, Shard, StudyConfig,
    StudyError, grid, merge, run_study, strip_timing,
};
use xdiffusion::task::phase::{Cause, FailureCount};

const K: usize = 100;

/// Deterministic stand-in for the real runner. The success probability per method and gap is
/// chosen so the claims have something to decide; each rollout's outcome is a hash of the
/// cell, the cached "dataset" and the rollout index.
pub(crate) struct HashRunner {
    /// How often the "dataset" was generated (through the cache).
    pub(crate) data_made: AtomicUsize,
    /// Fail (return an error) on the cell with this index of the calls, counting from 0.
    fail_at_call: Option<usize>,
    pub(crate) calls: AtomicUsize,
    /// At the failing call, the study's `timing.json` as a process killed then would leave it.
    timing_at_failure: Mutex<Option<(PathBuf, Option<String>)>>,
}

impl HashRunner {
    pub(crate) fn new() -> Self {
        Self {
            data_made: AtomicUsize::new(0),
            fail_at_call: None,
            calls: AtomicUsize::new(0),
            timing_at_failure: Mutex::new(None),
        }
    }

    fn failing_at(call: usize) -> Self {
        Self {
            fail_at_call: Some(call),
            ..Self::new()
        }
    }
}

/// A uniform draw in [0, 1) from text: FNV-1a folded to 64 bits, then the splitmix64
/// finalizer (FNV alone leaves the high bits nearly unchanged by the last byte).
fn h(text: &str) -> f64 {
    let x = fnv1a128(text.as_bytes());
    let mut z = (x as u64) ^ ((x >> 64) as u64);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl CellRunner for HashRunner {
    fn run(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        ctx: &CellContext,
    ) -> Result<CellOutcome, StudyError> {
        let call = self.calls.fetch_add(1, Ordering::SeqCst);
        if self.fail_at_call == Some(call) {
            if let Some((path, seen)) = &mut *self.timing_at_failure.lock().unwrap() {
                *seen = std::fs::read_to_string(path).ok();
            }
            return Err(StudyError::Runner("simulated crash".into()));
        }
        let t0 = std::time::Instant::now();
        ctx.stage("generating demos");
        let key = (&cell.task, cell.gap, cell.seed, cfg.data.human_demos);
        let data = ctx.cached(&key, "demos", || {
            self.data_made.fetch_add(1, Ordering::SeqCst);
            Ok(format!("{key:?}").into_bytes())
        })?;
        ctx.stage("evaluating");
        let g = cell.gap as f64;
        let p = match cell.method.name() {
            "robot-only" => 0.5,
            "naive" => 0.82 - 0.67 * g,
            "filtered" => 0.6,
            _ => 0.8,
        };
        let n = cfg.eval.rollouts;
        // Parallel over rollouts, so the thread count has a chance to matter.
        let successes: Vec<bool> = (0..n)
            .into_par_iter()
            .map(|i| h(&format!("{}|{}|{i}", cell.id(), data.len())) < p)
            .collect();
        let k = successes.iter().filter(|&&s| s).count();
        let xd = cell.method.needs_kstar();
        let task_off = cfg.tasks.iter().position(|t| t == &cell.task).unwrap_or(0) as f64 * 15.0;
        // On a robot-demo axis k* moves with the count, so the report's split by count shows.
        let med = 2.0 + 60.0 * g + task_off + cell.robot_demos.map_or(0.0, |r| r as f64);
        let kstar = |m: f64| {
            serde_json::json!({
                "p10": m - 6.0, "p25": m - 3.0, "p50": m, "p75": m + 3.0, "p90": m + 6.0,
                "never_share": 0.1 * g,
            })
        };
        let mut by_tau = serde_json::Map::new();
        for &tau in &cfg.kstar.taus {
            by_tau.insert(format!("{tau}"), kstar(med + (0.45 - tau) * 40.0));
        }
        Ok(CellOutcome {
            success_rate: k as f64 / n as f64,
            ci95: xdiffusion::eval::wilson95(k, n),
            rollouts: n,
            seeds: [100_000, 100_000 + n as u64 - 1],
            successes,
            kstar: xd.then(|| kstar(med)),
            // The robot null sits at k* 2 at every gap: humans pass for robots where theirs
            // is within K/10 of it.
            robot_null: xd.then(|| kstar(2.0)),
            classifier: None,
            kstar_by_tau: xd.then_some(serde_json::Value::Object(by_tau)),
            admitted_by_k: xd.then(|| {
                (0..K)
                    .map(|k| if (k as f64) >= med { 0.9 } else { 0.0 })
                    .collect()
            }),
            accuracy_by_k: xd.then(|| {
                (0..K)
                    .map(|k| 0.5 + 0.4 * g * (1.0 - k as f64 / K as f64))
                    .collect()
            }),
            replay_feasible_share: Some(1.0 - 0.8 * g),
            // Every failure stopped at the grasp, missed: the report must add them up.
            failures: vec![FailureCount {
                phase: "grasp".into(),
                cause: Cause::Missed,
                count: n - k,
            }],
            // Real wall time: the comparisons below must ignore it.
            train_s: t0.elapsed().as_secs_f64() + call as f64 * 1e-3,
            eval_s: t0.elapsed().as_secs_f64(),
            extra: serde_json::json!({
                "note": "test runner",
                "classifier_s": t0.elapsed().as_secs_f64(),
                "kstar_windows": xd.then(|| windows(med, 2.0)),
            }),
        })
    }
}

/// k* of 40 human windows spread ±3 around `human`, and of 40 robot-null windows ±2 around
/// `null` (`extra.kstar_windows`).
fn windows(human: f64, null: f64) -> serde_json::Value {
    let spread = |m: f64, w: i64| -> Vec<u16> {
        (0..40)
            .map(|i| (m as i64 + i % (2 * w + 1) - w).max(0) as u16)
            .collect()
    };
    let hist = |v: Vec<u16>| {
        let mut h = vec![0u32; K + 1];
        for k in v {
            h[usize::from(k)] += 1;
        }
        h
    };
    serde_json::json!({"human": hist(spread(human, 3)), "robot_null": hist(spread(null, 2))})
}

/// A fresh directory under the temp dir, removed when the guard drops (kept on failure, or
/// with `XDIFF_TEST_KEEP=1`, to look at).
pub(crate) struct Tmp(PathBuf);

impl std::ops::Deref for Tmp {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        if !std::thread::panicking() && std::env::var_os("XDIFF_TEST_KEEP").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

pub(crate) fn tmp(name: &str) -> Tmp {
    let d = std::env::temp_dir().join(format!("xdiff-study-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    Tmp(d)
}

/// Two tasks × three gaps × four methods × two seeds = 48 cells.
pub(crate) fn small_config() -> StudyConfig {
    StudyConfig::quick()
        .with_overrides(&GridOverrides {
            tasks: Some(vec!["push-plate".into(), "serve-egg".into()]),
            seeds: Some(2),
            ..Default::default()
        })
        .expect("valid overrides")
}

pub(crate) fn opts(out: &Path) -> RunOptions {
    RunOptions {
        progress: false,
        ..RunOptions::new(out)
    }
}

/// results.json with the timing fields removed.
pub(crate) fn results_without_timing(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("results.json")).expect("results.json exists");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    strip_timing(&mut v);
    v
}

#[test]
fn full_run_writes_every_output() {
    let cfg = small_config();
    let out = tmp("full");
    let r = run_study(&cfg, &HashRunner::new(), &opts(&out)).expect("study runs");
    assert_eq!(r.cells.len(), 48);
    assert!(r.missing.is_empty());
    assert_eq!(r.ran, 48);
    for f in [
        "results.json",
        "results.csv",
        "config.toml",
        "report.md",
        "timing.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The run's own timing report: wall time, cells, threads, memory; beside the results.
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("timing.json")).unwrap()).unwrap();
    assert_eq!(timing["cells_run"], serde_json::json!(48));
    assert!(timing["wall_s"].as_f64().is_some_and(|w| w > 0.0));
    assert_eq!(timing["runs"].as_array().map(Vec::len), Some(1), "{timing}");
    assert_eq!(timing["runs"][0]["finished"], true, "{timing}");
    for f in [
        "success_vs_gap.svg",
        "kstar_vs_gap.svg",
        "admitted_vs_k.svg",
        "accuracy_vs_k.svg",
    ] {
        let svg = std::fs::read_to_string(out.join("plots").join(f)).expect("plot written");
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}"
        );
    }
    // The resolved config can be loaded again and is the same study.
    let back = StudyConfig::load(&out.join("config.toml")).expect("config.toml loads");
    assert_eq!(back, cfg);
    let v = results_without_timing(&out);
    assert_eq!(v["cells"].as_array().map(Vec::len), Some(48));
    assert_eq!(v["complete"], serde_json::json!(true));
    let c0 = &v["cells"][0];
    for key in [
        "task",
        "method",
        "gap",
        "seed",
        "success_rate",
        "ci95",
        "rollouts",
        "seeds",
    ] {
        assert!(c0.get(key).is_some(), "results.json cell lacks {key}");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 49);
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    for needle in [
        "## 1. Success rate at g = 0.5",
        "Claim 5",
        "k\\* at τ = 0.45 |",
        "of the humans beside the robot null",
        "| evaluation (rollouts) |",
        "Last run: ",
        "### Where failed rollouts stopped",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}");
    }
    // No number the report prints is undefined (a robot-null study has no trained τ).
    assert!(!report.contains("NaN"), "report prints NaN");
    assert!(
        report.contains("did not measure success at any τ"),
        "§3's note"
    );
    // One row per cell with failures, counted from the cells' breakdowns.
    let rows: Vec<&str> = report
        .lines()
        .filter(|l| l.contains(" | grasp missed "))
        .collect();
    assert!(!rows.is_empty(), "no failure rows");
    for row in rows {
        let cols: Vec<&str> = row.split('|').map(str::trim).collect();
        let (failed, of) = cols[4].split_once('/').expect("failed/rollouts");
        assert_eq!(cols[5], format!("grasp missed {failed}"), "{row}");
        assert!(failed.parse::<usize>().unwrap() <= of.parse::<usize>().unwrap());
    }
}

/// A study that trains by the τ rule names its τ in §3 and marks that column trained.
#[test]
fn a_tau_rule_report_marks_the_trained_threshold() {
    let mut cfg = small_config();
    cfg.kstar.rule = xdiffusion::xdiff::kstar::KstarRule::Tau;
    let out = tmp("tau-rule");
    run_study(&cfg, &HashRunner::new(), &opts(&out)).expect("study runs");
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    let tau = cfg.kstar.tau();
    for needle in [
        format!("The study trains at τ = {tau}"),
        format!("k\\* at τ = {tau} (trained) |"),
        format!("success other than the trained τ = {tau}"),
    ] {
        assert!(report.contains(&needle), "report lacks {needle:?}");
    }
    assert!(!report.contains("NaN"), "report prints NaN");
}

#[test]
fn resume_after_a_crash_gives_the_same_results() {
    let mut cfg = small_config();
    cfg.run.parallel_cells = 1;
    let reference = tmp("resume-ref");
    run_study(&cfg, &HashRunner::new(), &opts(&reference)).expect("reference run");

    let out = tmp("resume");
    let crashing = HashRunner::failing_at(17);
    *crashing.timing_at_failure.lock().unwrap() = Some((out.join("timing.json"), None));
    let err = run_study(&cfg, &crashing, &opts(&out)).expect_err("the simulated crash is reported");
    assert!(err.to_string().contains("simulated crash"), "{err}");
    let present = std::fs::read_dir(out.join("cells"))
        .expect("cells dir")
        .count();
    assert_eq!(
        present, 17,
        "one worker: the 17 cells before the crash are kept"
    );
    // A half-written temp file from a killed process must not confuse the resume.
    std::fs::write(out.join("cells").join("x.json.tmp-1-1"), b"{").expect("write");

    let runner = HashRunner::new();
    let r = run_study(&cfg, &runner, &opts(&out)).expect("resume");
    assert_eq!((r.resumed, r.ran), (17, 31));
    assert_eq!(
        runner.calls.load(Ordering::SeqCst),
        31,
        "finished cells are not rerun"
    );
    assert_eq!(
        results_without_timing(&out),
        results_without_timing(&reference)
    );

    // timing.json keeps both runs. A process killed at the crash would have left the first
    // run's entry as of its 17th cell, marked unfinished.
    let json = |text: &str| serde_json::from_str::<serde_json::Value>(text).unwrap();
    let killed = crashing.timing_at_failure.lock().unwrap().take().unwrap().1;
    let killed = json(&killed.expect("timing.json is written as cells finish"));
    assert_eq!(killed["runs"].as_array().map(Vec::len), Some(1), "{killed}");
    assert_eq!(killed["runs"][0]["cells_run"], 17, "{killed}");
    assert_eq!(killed["runs"][0]["finished"], false, "{killed}");
    let timing = json(&std::fs::read_to_string(out.join("timing.json")).unwrap());
    let runs = timing["runs"].as_array().expect("runs");
    let field = |i: usize, k: &str| runs[i][k].as_u64().unwrap();
    assert_eq!(runs.len(), 2, "{timing}");
    assert_eq!((field(0, "cells_run"), field(0, "cells_resumed")), (17, 0));
    assert_eq!((field(1, "cells_run"), field(1, "cells_resumed")), (31, 17));
    assert!(runs.iter().all(|r| r["finished"] == true), "{timing}");
    assert_eq!(timing["cells_run"], 48);
    let walls: f64 = runs.iter().map(|r| r["wall_s"].as_f64().unwrap()).sum();
    // (serde_json's parser may round the last bit of a float, so not bit-exact.)
    let total = timing["wall_s"].as_f64().unwrap();
    assert!((total - walls).abs() <= 1e-12 * walls.max(1.0), "{timing}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("The study took 2 runs into this directory"),
        "{report}"
    );
}

#[test]
fn two_shards_merged_equal_one_unsharded_run() {
    let cfg = small_config();
    let whole = tmp("shard-whole");
    run_study(&cfg, &HashRunner::new(), &opts(&whole)).expect("unsharded");
    let guards: Vec<Tmp> = (0..2).map(|i| tmp(&format!("shard-{i}"))).collect();
    let dirs: Vec<PathBuf> = guards.iter().map(|d| d.to_path_buf()).collect();
    for (i, d) in dirs.iter().enumerate() {
        let o = RunOptions {
            shard: Some(Shard { index: i, count: 2 }),
            ..opts(d)
        };
        // The [run] knobs may differ between shards: they never change results.
        let mut c = cfg.clone();
        c.run.parallel_cells = 1 + i;
        let runner = HashRunner::new();
        let r = run_study(&c, &runner, &o).expect("shard runs");
        assert_eq!(r.cells.len(), 24);
        // Whole (task, gap, seed) groups per shard: each of its 6 datasets is made once.
        assert_eq!(runner.data_made.load(Ordering::SeqCst), 6);
        assert_eq!(r.missing.len(), 24);
        // Half the grid: the claims are marked as covering the present cells only.
        let report = std::fs::read_to_string(d.join("report.md")).expect("shard report");
        assert!(
            report.contains("**Provisional.** 24 of 48 cells are present"),
            "a shard's report does not mark its claims provisional"
        );
    }
    let merged = tmp("shard-merged");
    let r = merge(&dirs, &merged).expect("merge");
    assert!(r.missing.is_empty());
    let report = std::fs::read_to_string(merged.join("report.md")).expect("merged report");
    assert!(
        !report.contains("Provisional"),
        "a complete study is not provisional"
    );
    assert_eq!(
        results_without_timing(&merged),
        results_without_timing(&whole)
    );
    // Byte-identical files per cell, and merging into one of the shard dirs works too.
    for cell in grid(&cfg) {
        let name = format!("{}.json", cell.id());
        let a = std::fs::read(merged.join("cells").join(&name)).expect("merged cell");
        let b = std::fs::read(dirs[0].join("cells").join(&name))
            .or_else(|_| std::fs::read(dirs[1].join("cells").join(&name)))
            .expect("shard cell");
        assert_eq!(a, b, "{name}");
    }
    merge(&dirs, &dirs[0]).expect("merge into a shard dir");
    assert_eq!(
        results_without_timing(&dirs[0]),
        results_without_timing(&whole)
    );
}

#[test]
fn one_and_two_threads_give_identical_results() {
    let cfg = small_config();
    let outs: Vec<Tmp> = [1usize, 2]
        .iter()
        .map(|&n| {
            let d = tmp(&format!("threads-{n}"));
            let o = RunOptions {
                threads: Some(n),
                ..opts(&d)
            };
            run_study(&cfg, &HashRunner::new(), &o).expect("study runs");
            d
        })
        .collect();
    assert_eq!(
        results_without_timing(&outs[0]),
        results_without_timing(&outs[1])
    );
}

#[test]
fn cache_computes_each_dataset_once_and_reuses_it_across_reruns() {
    let cfg = small_config();
    let out = tmp("cache");
    let runner = HashRunner::new();
    run_study(&cfg, &runner, &opts(&out)).expect("study runs");
    // One dataset per (task, gap, seed), shared by the 4 methods, with 2 cells in flight.
    assert_eq!(runner.data_made.load(Ordering::SeqCst), 2 * 3 * 2);
    std::fs::remove_dir_all(out.join("cells")).expect("drop cells");
    let again = HashRunner::new();
    let r = run_study(&cfg, &again, &opts(&out)).expect("rerun");
    assert_eq!(
        again.data_made.load(Ordering::SeqCst),
        0,
        "reused from disk"
    );
    assert_eq!((r.cache.computed, r.cache.reused), (0, 48));
}

#[test]
fn cache_under_contention_computes_once_per_key() {
    let dir = tmp("cache-contention");
    let cache = Cache::new(dir.to_path_buf());
    let made = AtomicUsize::new(0);
    let results: Vec<Vec<u8>> = (0..16)
        .into_par_iter()
        .map(|i| {
            cache
                .get_or_make(&("key", i % 2), "blob", || {
                    made.fetch_add(1, Ordering::SeqCst);
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    Ok(vec![(i % 2) as u8; 4])
                })
                .expect("cache works")
        })
        .collect();
    assert_eq!(made.load(Ordering::SeqCst), 2);
    for (i, r) in results.iter().enumerate() {
        assert_eq!(r, &vec![(i % 2) as u8; 4]);
    }
    let files = std::fs::read_dir(&*dir).expect("cache dir").count();
    assert_eq!(files, 2, "one file per key, no temp files left");
    let bad = cache.get_or_make(&1, "Bad Kind", || Ok(vec![]));
    assert!(bad.is_err());
}

#[test]
fn config_errors_name_the_file_and_the_field() {
    let text = StudyConfig::embedded_text("quick").expect("embedded");
    let cases = [
        ("lr = 1e-3", "lr = -1.0", "train.lr"),
        ("rollouts = 30", "rollouts = 0", "eval.rollouts"),
        ("gaps = [0.0, 0.5, 1.0]", "gaps = [0.0, 1.5]", "gaps[1]"),
        ("\"serve-egg\",", "\"serve-eggs\",", "tasks[1]"),
        ("\"naive\",", "\"naive\", \"naive\",", "methods[2]"),
        (
            "parallel_cells = 2",
            "parallel_cells = 0",
            "run.parallel_cells",
        ),
        (
            "denoiser = \"mlp\"",
            "denoiser = \"transformer\"",
            "denoiser",
        ),
        ("[eval]", "[eval]\nrolouts = 3", "rolouts"),
        ("tau_eps = 0.05", "tau_eps = 0.7", "kstar.tau_eps"),
    ];
    for (from, to, field) in cases {
        assert!(text.contains(from), "profile lacks {from:?}");
        let edited = text.replacen(from, to, 1);
        let err = StudyConfig::from_toml(&edited, "my-study.toml")
            .expect_err(&format!("{to:?} must be rejected"))
            .to_string();
        assert!(err.contains("my-study.toml"), "{err}");
        assert!(err.contains(field), "{to:?}: {err}");
    }
    // A method name the registry does not know is refused when the file is read.
    let edited = text.replacen("\"x-diffusion\"", "\"x-diffusion\", \"magic\"", 1);
    let err = StudyConfig::from_toml(&edited, "my-study.toml")
        .expect_err("unknown method")
        .to_string();
    assert!(
        err.contains("my-study.toml") && err.contains("magic") && err.contains("robot-only"),
        "{err}"
    );
    for bad in ["2/2", "1", "a/3", "0/0"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
    assert_eq!(
        "1/4".parse::<Shard>().ok(),
        Some(Shard { index: 1, count: 4 })
    );
}

#[test]
fn profiles_match_the_issue() {
    let q = StudyConfig::quick();
    assert_eq!(q.tasks.len(), 5);
    assert_eq!(q.gaps, vec![0.0, 0.5, 1.0]);
    assert_eq!(
        q.methods,
        [
            Method::RobotOnly,
            Method::Naive,
            Method::Filtered,
            Method::XDiffusion
        ]
    );
    assert_eq!((q.seeds, q.eval.rollouts), (1, 30));
    let p = StudyConfig::paper();
    assert_eq!(p.tasks.len(), 5);
    assert_eq!(p.gaps, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
    assert_eq!(p.methods.len(), 7);
    assert_eq!((p.seeds, p.eval.rollouts), (3, 50));
    assert_eq!(
        (&p.data.robot_demos, p.data.human_demos),
        (&RobotDemos::One(5), 100)
    );
    assert_eq!(p.kstar.taus, vec![0.5, 0.45, 0.4]);
    // The claims profile of issue 17: 5 tasks × {0, 0.5, 1} × 5 methods, ≥ 5 seeds, ≥ 100
    // rollouts, 5 robot + 100 human demos.
    let c = StudyConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/claims.toml"))
        .expect("studies/claims.toml is valid");
    assert_eq!(c.tasks.len(), 5);
    assert_eq!(c.gaps, vec![0.0, 0.5, 1.0]);
    assert_eq!(
        c.methods,
        [
            Method::RobotOnly,
            Method::Naive,
            Method::Filtered,
            Method::DemoDiffusion,
            Method::XDiffusion
        ]
    );
    assert!(c.seeds >= 5 && c.eval.rollouts >= 100, "{c:?}");
    assert_eq!(
        (&c.data.robot_demos, c.data.human_demos),
        (&RobotDemos::One(5), 100)
    );
}

#[test]
fn a_changed_config_does_not_reuse_cells_and_mismatched_shards_do_not_merge() {
    let cfg = small_config();
    let out = tmp("stale");
    run_study(&cfg, &HashRunner::new(), &opts(&out)).expect("first run");
    let mut other = cfg.clone();
    other.eval.rollouts = 31;
    let err = run_study(&other, &HashRunner::new(), &opts(&out))
        .expect_err("different knobs in the same OUT")
        .to_string();
    assert!(err.contains("eval.rollouts"), "{err}");
    // Growing the grid is fine: only the new cells run.
    let mut more = cfg.clone();
    more.gaps.push(0.25);
    let r = run_study(&more, &HashRunner::new(), &opts(&out)).expect("grid grows");
    assert_eq!((r.resumed, r.ran), (48, 16));

    let b = tmp("stale-b");
    run_study(&other, &HashRunner::new(), &opts(&b)).expect("other study");
    let err = merge(&[out.to_path_buf(), b.to_path_buf()], &tmp("stale-merged"))
        .expect_err("configs differ")
        .to_string();
    assert!(
        err.contains("eval.rollouts") || err.contains("gaps"),
        "{err}"
    );
}

#[test]
fn runner_panics_become_errors_naming_the_cell() {
    struct Panics;
    impl CellRunner for Panics {
        fn run(
            &self,
            _: &Cell,
            _: &StudyConfig,
            _: &CellContext,
        ) -> Result<CellOutcome, StudyError> {
            panic!("boom");
        }
    }
    let cfg = small_config();
    let err = run_study(&cfg, &Panics, &opts(&tmp("panic"))).expect_err("panic reported");
    let msg = err.to_string();
    assert!(
        msg.contains("boom") && msg.contains("push-plate_g0_robot-only_s0"),
        "{msg}"
    );
}

fn verdicts(cfg: &StudyConfig, runner: &HashRunner, name: &str) -> Vec<Verdict> {
    let r = run_study(cfg, runner, &opts(&tmp(name))).expect("study runs");
    claims(&Summary::new(cfg, &r.cells))
        .iter()
        .map(|c| c.verdict)
        .collect()
}

#[test]
fn claim_verdicts_follow_the_rules() {
    // 120 rollouts make the test runner's gaps in success (0.5 vs 0.8, naive falling to 0.15)
    // far wider than the intervals.
    let mut cfg = small_config();
    cfg.eval.rollouts = 120;
    let v = verdicts(&cfg, &HashRunner::new(), "claims");
    // 1: k* median rises 2 → 62 (IQR ±3) and the tasks differ by 15.
    assert_eq!(v[0], Verdict::Holds);
    // 2: naive 0.15 at g = 1 vs robot-only 0.5.
    assert_eq!(v[1], Verdict::Holds);
    // 3: x-diffusion 0.8 vs robot-only 0.5, and vs naive (0.82 at g = 0: overlaps, never below).
    assert_eq!(v[2], Verdict::Holds);
    // 4: 0.8 vs filtered 0.6.
    assert_eq!(v[3], Verdict::Holds);
    // 5: at g = 0 the human median k* 2 is the null's (2); task 1's 17 is above 2 + K/10.
    assert_eq!(v[4], Verdict::DoesNotHold);

    // With one task the task dependence cannot be shown, and claim 5 holds.
    let mut one = cfg.clone();
    one.tasks.truncate(1);
    let v = verdicts(&one, &HashRunner::new(), "claims-one");
    assert_eq!(v[0], Verdict::Inconclusive);
    assert_eq!(v[4], Verdict::Holds);

    // Without filtered in the study claim 4 is not measured.
    let mut nof = cfg.clone();
    nof.methods.retain(|&m| m != Method::Filtered);
    let v = verdicts(&nof, &HashRunner::new(), "claims-nofilter");
    assert_eq!(v[3], Verdict::Inconclusive);
}

#[test]
fn claims_state_power_where_their_verdict_is_decided() {
    // Three tasks, two training seeds, 120 rollouts.
    let mut cfg = small_config();
    cfg.tasks.push("close-drawer".into());
    cfg.eval.rollouts = 120;
    let r = run_study(&cfg, &HashRunner::new(), &opts(&tmp("claims-power"))).expect("runs");
    let cs = claims(&Summary::new(&cfg, &r.cells));
    let power = |se: f64| xdiffusion::study::stats::power(DESIGN_DIFFERENCE, se);
    // Claim 3 is decided at each gap, so its power at 0.10 is its weakest gap's, not that
    // of the headline pooled over every gap (whose SE is smaller).
    let c3 = &cs[2];
    let weakest = c3
        .comparisons
        .iter()
        .map(|c| power(c.effect.se))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(c3.power_at_design(), Some(weakest));
    assert!(weakest < power(c3.effect.as_ref().unwrap().se), "{c3:?}");
    assert!(
        c3.power_line().ends_with("at one gap"),
        "{}",
        c3.power_line()
    );
    // Claim 1's extreme pair of three tasks pays for its choice: p × 3.
    let draws = cfg.report.bootstrap_draws as f64;
    let depends: Vec<_> = cs[0]
        .comparisons
        .iter()
        .filter(|c| c.label.contains("the extreme pair"))
        .collect();
    assert_eq!(depends.len(), cfg.gaps.len(), "{:?}", cs[0].comparisons);
    for c in depends {
        assert!(c.label.contains("p × 3 pairs"), "{}", c.label);
        assert!(c.effect.p_value >= 3.0 / draws - 1e-12, "{c:?}");
    }
    // Claim 5 needs every task's equivalence, so its reach is the widest task's.
    let c5 = &cs[4];
    let se = c5
        .comparisons
        .iter()
        .map(|c| c.effect.se)
        .fold(0.0, f64::max);
    let margin = cfg.report.kstar_margin;
    let reach = xdiffusion::study::stats::equivalence_reach80(se, margin).expect("powered");
    assert!(
        c5.power_line().contains(&format!("{reach:.3}")),
        "{} (reach {reach})",
        c5.power_line()
    );
}

/// A cell with `k` successes out of `n`, and optionally a k* median (IQR ±3).
fn made(
    task: &str,
    gap: f32,
    method: &str,
    k: usize,
    n: usize,
    kstar: Option<f64>,
) -> (Cell, CellOutcome) {
    let cell = Cell {
        task: task.into(),
        gap,
        method: method.parse().expect("a registered method"),
        seed: 0,
        robot_demos: None,
    };
    let outcome = CellOutcome {
        success_rate: k as f64 / n as f64,
        ci95: xdiffusion::eval::wilson95(k, n),
        rollouts: n,
        seeds: [100_000, 100_000 + n as u64 - 1],
        successes: (0..n).map(|i| i < k).collect(),
        kstar: kstar.map(|m| serde_json::json!({"p25": m - 3.0, "p50": m, "p75": m + 3.0})),
        robot_null: kstar.map(|_| serde_json::json!({"p25": 0.0, "p50": 0.0, "p75": 3.0})),
        classifier: None,
        kstar_by_tau: None,
        admitted_by_k: None,
        accuracy_by_k: None,
        replay_feasible_share: None,
        failures: Vec::new(),
        train_s: 0.0,
        eval_s: 0.0,
        extra: serde_json::json!({"kstar_windows": kstar.map(|m| windows(m, 2.0))}),
    };
    (cell, outcome)
}

fn hand_made_verdicts(cells: &[(Cell, CellOutcome)]) -> Vec<Verdict> {
    let cfg = StudyConfig::quick()
        .with_overrides(&GridOverrides {
            tasks: Some(vec!["push-plate".into()]),
            gaps: Some(vec![0.0, 1.0]),
            ..Default::default()
        })
        .expect("valid");
    claims(&Summary::new(&cfg, cells))
        .iter()
        .map(|c| c.verdict)
        .collect()
}

#[test]
fn claims_decide_from_paired_statistics_on_hand_made_cells() {
    // 50 rollouts on shared test seeds, the first k succeeding: 30 vs 45 successes differ in
    // 15 pairs all one way (McNemar p ≈ 6e-5), 10 vs 30 in 20; equal counts never differ.
    let t = "push-plate";
    let mut cells = vec![
        made(t, 0.0, "robot-only", 25, 50, None),
        made(t, 0.0, "naive", 25, 50, None),
        made(t, 0.0, "filtered", 25, 50, None),
        made(t, 0.0, "x-diffusion", 25, 50, Some(40.0)),
        made(t, 1.0, "robot-only", 30, 50, None),
        made(t, 1.0, "naive", 45, 50, None),
        made(t, 1.0, "filtered", 10, 50, None),
        made(t, 1.0, "x-diffusion", 10, 50, Some(10.0)),
    ];
    let v = hand_made_verdicts(&cells);
    assert_eq!(v[0], Verdict::DoesNotHold, "k* falls 40 → 10");
    assert_eq!(
        v[1],
        Verdict::DoesNotHold,
        "naive above robot-only at the largest gap"
    );
    assert_eq!(
        v[2],
        Verdict::DoesNotHold,
        "x-diffusion below robot-only at g = 1"
    );
    assert_eq!(
        v[3],
        Verdict::Inconclusive,
        "x-diffusion and filtered overlap everywhere"
    );
    assert_eq!(
        v[4],
        Verdict::DoesNotHold,
        "median k* 40 at g = 0 is above the null's 0 + K/10"
    );

    // Everything equal, k* rising but one task only: nothing shown, claim 5 holds.
    for (c, o) in cells.iter_mut() {
        *o = made(&c.task, c.gap, c.method.name(), 30, 50, None).1;
        if c.method == Method::XDiffusion {
            let m = made(
                t,
                0.0,
                "x-diffusion",
                0,
                1,
                Some(if c.gap == 0.0 { 2.0 } else { 60.0 }),
            )
            .1;
            (o.kstar, o.robot_null, o.extra) = (m.kstar, m.robot_null, m.extra);
        }
    }
    let v = hand_made_verdicts(&cells);
    assert_eq!(
        v,
        [
            Verdict::Inconclusive, // rises, but task dependence needs two tasks
            Verdict::Inconclusive,
            Verdict::Inconclusive,
            Verdict::Inconclusive,
            Verdict::Holds,
        ]
    );
}

#[test]
fn xdiff_merge_cli_combines_shards() {
    let cfg = small_config();
    let whole = tmp("cli-whole");
    run_study(&cfg, &HashRunner::new(), &opts(&whole)).expect("unsharded");
    let guards: Vec<Tmp> = (0..2).map(|i| tmp(&format!("cli-shard-{i}"))).collect();
    for (i, d) in guards.iter().enumerate() {
        let o = RunOptions {
            shard: Some(Shard { index: i, count: 2 }),
            ..opts(d)
        };
        run_study(&cfg, &HashRunner::new(), &o).expect("shard");
    }
    let merged = tmp("cli-merged");
    let run = |dirs: &[&Path]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_xdiff"))
            .arg("merge")
            .args(dirs)
            .arg("--out")
            .arg(&*merged)
            .arg("--json")
            .output()
            .expect("xdiff runs")
    };
    let only_one = run(&[&guards[0]]);
    assert_eq!(
        only_one.status.code(),
        Some(2),
        "a missing shard is reported"
    );
    let both = run(&[&guards[0], &guards[1]]);
    assert_eq!(
        both.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&both.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&both.stdout).expect("one JSON object");
    assert_eq!(v["cells"], serde_json::json!(48));
    assert_eq!(v["claims"].as_array().map(Vec::len), Some(5));
    assert_eq!(
        results_without_timing(&merged),
        results_without_timing(&whole)
    );
}

#[test]
fn shards_partition_the_paper_grid() {
    let cfg = StudyConfig::paper();
    let all = grid(&cfg);
    assert_eq!(all.len(), 5 * 5 * 7 * 3);
    let ids: std::collections::BTreeSet<String> = all.iter().map(Cell::id).collect();
    assert_eq!(ids.len(), all.len(), "cell ids are unique");
    let groups = 5 * 5 * 3;
    for n in [1usize, 2, 7, 8, 75, 76, 600] {
        let mut seen = Vec::new();
        let mut sizes = Vec::new();
        for i in 0..n {
            let part = xdiffusion::study::shard_cells(&cfg, Some(Shard { index: i, count: n }));
            sizes.push(part.len());
            if n <= groups {
                // Every (task, gap, seed) group lies whole in one shard (its data is made once).
                for c in &part {
                    let same_group = part
                        .iter()
                        .filter(|d| d.task == c.task && d.gap == c.gap && d.seed == c.seed)
                        .count();
                    assert_eq!(same_group, 7, "{n} shards: group of {} split", c.id());
                }
            }
            seen.extend(part.iter().map(Cell::id));
        }
        seen.sort();
        let mut want: Vec<String> = ids.iter().cloned().collect();
        want.sort();
        assert_eq!(seen, want, "{n} shards cover every cell exactly once");
        let (lo, hi) = (sizes.iter().min(), sizes.iter().max());
        let slack = if n <= groups { 7 } else { 1 };
        assert!(
            hi.zip(lo).is_some_and(|(h, l)| h - l <= slack),
            "{n} shards are balanced: {sizes:?}"
        );
    }
}

#[test]
fn a_non_finite_outcome_is_refused_not_written_as_null() {
    struct NanTimes;
    impl CellRunner for NanTimes {
        fn run(
            &self,
            cell: &Cell,
            cfg: &StudyConfig,
            _: &CellContext,
        ) -> Result<CellOutcome, StudyError> {
            let mut o = made(
                &cell.task,
                cell.gap,
                cell.method.name(),
                1,
                cfg.eval.rollouts,
                None,
            )
            .1;
            o.train_s = f64::NAN;
            Ok(o)
        }
    }
    let out = tmp("nan");
    let err = run_study(&small_config(), &NanTimes, &opts(&out)).expect_err("NaN refused");
    assert!(err.to_string().contains("non-finite train_s"), "{err}");
    let cells = std::fs::read_dir(out.join("cells"))
        .expect("cells dir")
        .count();
    assert_eq!(cells, 0, "no cell file for a refused outcome");
}
