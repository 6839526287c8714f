//! `study`: the gap study harness (docs/design.md §12). It sweeps tasks × gaps × methods × seeds
//! (× robot-demo counts, when `data.robot_demos` lists several), runs each cell through a
//! [`CellRunner`], and turns the cell files into `results.json`, `results.csv`, `config.toml`,
//! `report.md` and SVG plots.
//!
//! ```text
//! OUT/config.toml          resolved config (+ crate version, git revision as comments)
//! OUT/cells/<cell-id>.json one finished cell: what resume skips and merge combines
//! OUT/cache/<kind>-<h>.bin content-hashed intermediates the runner shares across methods
//! OUT/results.json|csv     every cell of the grid present in OUT/cells, in grid order
//! OUT/report.md, plots/    tables, the five claims with verdicts, figures
//! ```
//!
//! Everything after the cells is rebuilt from the cell files alone, in the grid's order, so
//! results do not depend on which cells ran in which process, in what order or on how many
//! threads: a resumed, a sharded-and-merged and a one-shot study give the same
//! `results.json` apart from the timing fields ([`results::TIMING_KEYS`]).

pub mod cache;
pub mod claims;
pub mod config;
pub mod report;
pub mod results;
pub mod runner;
pub mod stats;

pub use cache::{Cache, CacheStats, CellContext};
pub use config::{GridOverrides, StudyConfig};
pub use results::{StudyResults, strip_timing};

use crate::fsutil::{FsError, write_atomic};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// Errors of the study harness. Messages name the file, field or cell.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}` {problem}")]
    Invalid {
        file: String,
        field: String,
        problem: String,
    },
    #[error("{path}: cannot {op}: {message}")]
    Io {
        path: PathBuf,
        op: &'static str,
        message: String,
    },
    #[error(transparent)]
    Fs(#[from] FsError),
    #[error("{path}: {problem}")]
    CellFile { path: PathBuf, problem: String },
    #[error(
        "{a} and {b} hold studies with different configurations (first difference: `{field}`); \
         use a fresh --out, or merge only shards of one study"
    )]
    ConfigMismatch {
        a: PathBuf,
        b: PathBuf,
        field: String,
    },
    #[error("--shard {spec:?}: {problem} (expected i/n with 0 ≤ i < n, e.g. 0/4)")]
    Shard { spec: String, problem: String },
    #[error("merge: {0}")]
    Merge(String),
    /// The runner's own failure, as text (wrap foreign errors with `StudyError::runner`).
    #[error("{0}")]
    Runner(String),
    #[error("cell {cell}: {source}")]
    Cell {
        cell: String,
        #[source]
        source: Box<StudyError>,
    },
}

impl StudyError {
    /// Wraps any error of the runner's own layers.
    pub fn runner(e: impl std::fmt::Display) -> Self {
        StudyError::Runner(e.to_string())
    }
}

/// One cell of the grid: task × gap × method × seed, and × robot-demo count when
/// `data.robot_demos` is a list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub task: String,
    pub gap: f32,
    pub method: crate::method::Method,
    /// Training seed (data, weights, batches); test rollouts use their own seeds ≥ 100000.
    pub seed: u64,
    /// The robot-demo count, when `data.robot_demos` is a list (an axis); `None` with one
    /// count, which the config holds ([`StudyConfig::robot_demos_of`]), so such a cell
    /// serializes and is named as before the axis existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_demos: Option<usize>,
}

impl Cell {
    /// A file-name-safe id, unique within a grid: `push-plate_g0.5_naive_s0`, with `_r10` at
    /// the end on a robot-demo axis.
    pub fn id(&self) -> String {
        let id = format!("{}_g{}_{}_s{}", self.task, self.gap, self.method, self.seed);
        match self.robot_demos {
            Some(n) => format!("{id}_r{n}"),
            None => id,
        }
    }
}

/// What a runner measured for one cell. Keys as docs/design.md §13.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellOutcome {
    /// Successes / rollouts on the Panda.
    pub success_rate: f64,
    /// Wilson 95% interval of `success_rate`.
    pub ci95: [f64; 2],
    pub rollouts: usize,
    /// First and last test seed.
    pub seeds: [u64; 2],
    /// Per rollout, in seed order (may be empty; then `success_rate × rollouts` counts).
    pub successes: Vec<bool>,
    /// `{"p10","p25","p50","p75","p90","never_share"}` of k* at the config τ (k* in steps;
    /// a quantile is `null` when that share of samples never crosses).
    pub kstar: Option<serde_json::Value>,
    /// τ (as `format!("{τ}")`, e.g. `"0.45"`) → the same object, for τ ∈ `kstar.taus`.
    pub kstar_by_tau: Option<serde_json::Value>,
    /// The robot null's k\* by the same rule, in the shape of `kstar`: held-out robot
    /// windows scored as the humans are.
    #[serde(default)]
    pub robot_null: Option<serde_json::Value>,
    /// The cross-fitted classifiers: `failed`, `fallback`, `ks`, `recall_robot_by_k`,
    /// `recall_human_by_k`, `mean_p_robot_by_k`, `mean_p_human_by_k`, `fit_accuracy`,
    /// `selected_step` (`xdiffusion::xdiff::crossfit::ClassifierSummary`).
    #[serde(default)]
    pub classifier: Option<serde_json::Value>,
    /// Share of human samples admitted at each k (k ≥ k*), length K.
    pub admitted_by_k: Option<Vec<f64>>,
    /// Classifier accuracy at each k, length K.
    pub accuracy_by_k: Option<Vec<f64>>,
    /// Share of the human demos whose replay on the Panda succeeds.
    pub replay_feasible_share: Option<f64>,
    /// Where the failed rollouts stopped, and why (`eval::EvalReport::failure_breakdown`).
    #[serde(default)]
    pub failures: Vec<crate::task::phase::FailureCount>,
    /// Wall seconds of data + training, and of evaluation (timing: ignored by comparisons).
    pub train_s: f64,
    pub eval_s: f64,
    /// Anything else. Keys ending in `_s` are wall-clock seconds (ignored by comparisons).
    /// The report reads `extra.success_by_tau`: τ → `{"success_rate", "rollouts"}`
    /// (x-diffusion trained at other thresholds), if the runner measured it.
    pub extra: serde_json::Value,
}

impl CellOutcome {
    /// (successes, rollouts), from the per-rollout list when there is one.
    pub fn counts(&self) -> (usize, usize) {
        if self.successes.is_empty() {
            let n = self.rollouts;
            ((self.success_rate * n as f64).round() as usize, n)
        } else {
            (
                self.successes.iter().filter(|&&s| s).count(),
                self.successes.len(),
            )
        }
    }

    /// Rejects what JSON cannot round-trip (NaN becomes null) or what contradicts itself.
    fn check(&self) -> Result<(), String> {
        let finite = |name: &str, x: f64| {
            if x.is_finite() {
                Ok(())
            } else {
                Err(format!("runner returned non-finite {name} = {x}"))
            }
        };
        finite("success_rate", self.success_rate)?;
        finite("ci95[0]", self.ci95[0])?;
        finite("ci95[1]", self.ci95[1])?;
        finite("train_s", self.train_s)?;
        finite("eval_s", self.eval_s)?;
        if let Some(s) = self.replay_feasible_share {
            finite("replay_feasible_share", s)?;
        }
        for (name, v) in [
            ("admitted_by_k", &self.admitted_by_k),
            ("accuracy_by_k", &self.accuracy_by_k),
        ] {
            if let Some(v) = v {
                for (k, x) in v.iter().enumerate() {
                    finite(&format!("{name}[{k}]"), *x)?;
                }
            }
        }
        if !(0.0..=1.0).contains(&self.success_rate) {
            return Err(format!(
                "runner returned success_rate {} outside [0, 1]",
                self.success_rate
            ));
        }
        if !self.successes.is_empty() && self.successes.len() != self.rollouts {
            return Err(format!(
                "runner returned {} per-rollout successes for {} rollouts",
                self.successes.len(),
                self.rollouts
            ));
        }
        Ok(())
    }
}

/// Runs one cell: generates (or fetches from the cache) the data, trains and evaluates. The
/// tests use a small deterministic runner (`tests/study/study_harness.rs`).
///
/// A runner typically caches what several methods share, keyed by everything it depends on:
///
/// ```text
/// let data = cfg.data_of(cell); // the cell's own robot-demo count
/// let demos = ctx.cached(&(&cell.task, cell.gap, cell.seed, &data), "demos", || ...)?;
/// let kstar = ctx.cached(&(&cell.task, cell.gap, cell.seed, &data, &cfg.classifier,
///                          &cfg.kstar), "kstar", || ...)?;
/// ctx.stage("training x-diffusion");
/// ```
///
/// Call `ctx.cached` from the cell's own thread, not from inside a rayon parallel loop: the
/// per-key lock is not re-entrant.
pub trait CellRunner: Sync {
    /// Runs one cell: data, training, evaluation. Must be a pure function of (cell, config):
    /// the harness relies on that for resume, sharding and thread-count independence.
    fn run(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        ctx: &CellContext,
    ) -> Result<CellOutcome, StudyError>;

    /// Refuses, before any cell runs, a configuration this runner cannot carry out (a method
    /// it does not implement, say), so a long study never dies half-way on it.
    fn check(&self, _cfg: &StudyConfig) -> Result<(), StudyError> {
        Ok(())
    }
}

/// A deterministic subset of the grid, for job arrays. The grid's (task, gap, seed) groups
/// (the cells that share one human dataset, and per robot-demo count one classifier, in the
/// cache) are dealt round-robin:
/// group `j` goes to shard `j mod n`, so no two shards generate the same data and every shard
/// gets a mix of tasks and gaps. With more shards than groups, single cells are dealt instead
/// (cell `j` to shard `j mod n`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = StudyError;
    fn from_str(spec: &str) -> Result<Self, StudyError> {
        let err = |p: &str| StudyError::Shard {
            spec: spec.to_string(),
            problem: p.to_string(),
        };
        let (i, n) = spec.split_once('/').ok_or_else(|| err("no '/'"))?;
        let index: usize = i.trim().parse().map_err(|_| err("i is not a number"))?;
        let count: usize = n.trim().parse().map_err(|_| err("n is not a number"))?;
        if count == 0 {
            return Err(err("n must be ≥ 1"));
        }
        if index >= count {
            return Err(err("i must be < n (shards count from 0)"));
        }
        Ok(Shard { index, count })
    }
}

/// How to run a study. None of this changes results.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (created).
    pub out: PathBuf,
    /// Run only this subset of the cells.
    pub shard: Option<Shard>,
    /// Size of a dedicated rayon pool for the cells' work (`None`: the global pool).
    pub threads: Option<usize>,
    /// Draw progress bars on stderr (and, when stderr is not a terminal, one line per cell).
    pub progress: bool,
}

impl RunOptions {
    /// Defaults: no shard, global pool, progress on.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            shard: None,
            threads: None,
            progress: true,
        }
    }
}

/// The grid in its fixed order: task, then gap, then seed, then robot-demo count, then method
/// (so the cells that share one dataset run next to each other and find it cached).
pub fn grid(cfg: &StudyConfig) -> Vec<Cell> {
    let mut cells = Vec::new();
    let counts = cfg.data.robot_demos.cell_values();
    for task in &cfg.tasks {
        for &gap in &cfg.gaps {
            for seed in cfg.base_seed..cfg.base_seed + cfg.seeds {
                for &robot_demos in &counts {
                    for method in &cfg.methods {
                        cells.push(Cell {
                            task: task.clone(),
                            gap,
                            method: *method,
                            seed,
                            robot_demos,
                        });
                    }
                }
            }
        }
    }
    cells
}

/// The cells of one shard, in grid order (see [`Shard`]).
pub fn shard_cells(cfg: &StudyConfig, shard: Option<Shard>) -> Vec<Cell> {
    let cells = grid(cfg);
    let Some(s) = shard else { return cells };
    let per_group = cfg.methods.len() * cfg.data.robot_demos.counts().len();
    let groups = cells.len() / per_group.max(1);
    cells
        .into_iter()
        .enumerate()
        .filter(|(j, _)| {
            // grid() lists the counts and methods of one group next to each other.
            let unit = if s.count <= groups { j / per_group } else { *j };
            unit % s.count == s.index
        })
        .map(|(_, c)| c)
        .collect()
}

/// One finished cell as stored in `OUT/cells/<id>.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CellFile {
    /// File format version.
    pub format: u32,
    pub crate_version: String,
    /// Hash of [`StudyConfig::cell_config`]: a cell computed under other knobs is not reused.
    pub config_hash: String,
    pub cell: Cell,
    pub outcome: CellOutcome,
}

const CELL_FORMAT: u32 = 1;

/// How often a running study refreshes results and report (after a cell finishes).
const INTERIM_REBUILD: std::time::Duration = std::time::Duration::from_secs(60);

/// The hash cell files carry.
pub fn config_hash(cfg: &StudyConfig) -> String {
    let text = cache::canonical_json(&cfg.cell_config());
    format!("{:032x}", cache::fnv1a128(text.as_bytes()))
}

/// `OUT/cells/<id>.json`.
pub fn cell_path(out: &Path, cell: &Cell) -> PathBuf {
    out.join("cells").join(format!("{}.json", cell.id()))
}

/// Reads a cell file if present, checking it belongs to this cell and configuration.
pub fn read_cell(path: &Path, cell: &Cell, hash: &str) -> Result<Option<CellFile>, StudyError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(StudyError::Io {
                path: path.to_path_buf(),
                op: "read",
                message: e.to_string(),
            });
        }
    };
    let bad = |problem: String| StudyError::CellFile {
        path: path.to_path_buf(),
        problem,
    };
    let f: CellFile =
        serde_json::from_str(&text).map_err(|e| bad(format!("not a cell file: {e}")))?;
    if f.format != CELL_FORMAT {
        return Err(bad(format!(
            "cell file format {} (this build reads {CELL_FORMAT})",
            f.format
        )));
    }
    if &f.cell != cell {
        return Err(bad(format!("holds cell {:?}, expected {:?}", f.cell, cell)));
    }
    if f.config_hash != hash {
        return Err(bad(format!(
            "was computed with a different configuration (config hash {} here, {hash} now); \
             use a fresh --out, or delete the file to recompute it",
            f.config_hash
        )));
    }
    if f.crate_version != env!("CARGO_PKG_VERSION") {
        return Err(bad(format!(
            "was computed by xdiffusion {} (this is {}); use a fresh --out",
            f.crate_version,
            env!("CARGO_PKG_VERSION")
        )));
    }
    Ok(Some(f))
}

fn mkdir(path: &Path) -> Result<(), StudyError> {
    std::fs::create_dir_all(path).map_err(|e| StudyError::Io {
        path: path.to_path_buf(),
        op: "create directory",
        message: e.to_string(),
    })
}

/// Writes `OUT/config.toml`, refusing an OUT that holds cells of another configuration.
fn write_config(out: &Path, cfg: &StudyConfig) -> Result<(), StudyError> {
    let path = out.join("config.toml");
    if path.exists() {
        let old = StudyConfig::load(&path)?;
        if let Some(field) = results::first_difference(&old.cell_config(), &cfg.cell_config(), "") {
            return Err(StudyError::ConfigMismatch {
                a: path,
                b: PathBuf::from("the requested configuration"),
                field,
            });
        }
    }
    write_atomic(&path, results::config_toml(cfg).as_bytes())?;
    Ok(())
}

/// Runs the study (or one shard of it), skipping cells already in `OUT/cells`, then rebuilds
/// every output from the cell files. On a cell failure no new cells start; the finished ones
/// are kept (a rerun resumes) and the error names the cell.
pub fn run_study(
    cfg: &StudyConfig,
    runner: &(impl CellRunner + ?Sized),
    opts: &RunOptions,
) -> Result<StudyResults, StudyError> {
    let started = Instant::now();
    cfg.validate("study configuration")?;
    runner.check(cfg)?;
    let out = &opts.out;
    mkdir(&out.join("cells"))?;
    write_config(out, cfg)?;
    let hash = config_hash(cfg);
    let mut todo = Vec::new();
    let mut resumed = 0;
    for cell in shard_cells(cfg, opts.shard) {
        if read_cell(&cell_path(out, &cell), &cell, &hash)?.is_some() {
            resumed += 1;
        } else {
            todo.push(cell);
        }
    }

    let pool = match opts.threads {
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| StudyError::Runner(format!("cannot build a {n}-thread pool: {e}")))?,
        ),
        None => None,
    };
    let mp = if opts.progress {
        MultiProgress::new()
    } else {
        MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
    };
    let log_lines = opts.progress && !std::io::stderr().is_terminal();
    let overall = mp.add(ProgressBar::new(todo.len() as u64));
    overall.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} cells  {elapsed_precise} elapsed, ETA {eta_precise}  {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    overall.set_prefix(format!("study {}", cfg.name));
    overall.set_message(format!("({resumed} resumed)"));
    let cell_style = ProgressStyle::with_template("  {spinner} {prefix:40} {elapsed:>5} {msg}")
        .expect("static template");

    let cache = Cache::new(out.join("cache"));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let errors: Mutex<Vec<(usize, StudyError)>> = Mutex::new(Vec::new());
    // Outputs are also rebuilt now and then during a long run, so report.md can be read
    // before the study ends. One rebuild at a time; a busy or failed one is skipped (the
    // final rebuild reports errors).
    let last_rebuild = Mutex::new(Instant::now());
    let workers = cfg.run.parallel_cells.min(todo.len()).max(1);
    // timing.json keeps the earlier runs into `out` and is rewritten as each cell finishes,
    // so a run cut off still leaves its entry (until its last finished cell).
    let earlier_runs = results::StudyTiming::load(out).map_or_else(Vec::new, |t| t.runs);
    let threads = pool
        .as_ref()
        .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
    let timing_lock = Mutex::new(());
    let record_timing = |finished: bool| -> Result<(), StudyError> {
        let _one_writer = timing_lock.lock().unwrap_or_else(|p| p.into_inner());
        let mut runs = earlier_runs.clone();
        runs.push(results::RunTiming {
            wall_s: started.elapsed().as_secs_f64(),
            cells_run: done.load(Ordering::SeqCst),
            cells_resumed: resumed,
            threads,
            parallel_cells: workers,
            peak_rss_mb: results::RunTiming::peak_rss_mb(),
            finished,
        });
        let timing = results::StudyTiming::new(runs);
        let json = serde_json::to_string_pretty(&timing).expect("timing always serializes") + "\n";
        write_atomic(out.join(results::StudyTiming::FILE), json.as_bytes())?;
        Ok(())
    };
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    if stop.load(Ordering::SeqCst) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(cell) = todo.get(i) else { break };
                    let id = cell.id();
                    let bar = mp.add(ProgressBar::new_spinner());
                    bar.set_style(cell_style.clone());
                    bar.set_prefix(id.clone());
                    if opts.progress {
                        bar.enable_steady_tick(std::time::Duration::from_millis(250));
                    }
                    let ctx = CellContext::new(&cache, bar.clone(), id.clone());
                    let t0 = Instant::now();
                    let run = || runner.run(cell, cfg, &ctx);
                    let res = catch_unwind(AssertUnwindSafe(|| match &pool {
                        Some(p) => p.install(run),
                        None => run(),
                    }));
                    bar.finish_and_clear();
                    mp.remove(&bar);
                    let res = match res {
                        Ok(r) => r,
                        Err(panic) => Err(StudyError::Runner(format!(
                            "runner panicked: {}",
                            panic_message(&*panic)
                        ))),
                    };
                    let res = res.and_then(|outcome| {
                        outcome.check().map_err(StudyError::Runner)?;
                        let file = CellFile {
                            format: CELL_FORMAT,
                            crate_version: env!("CARGO_PKG_VERSION").to_string(),
                            config_hash: hash.clone(),
                            cell: cell.clone(),
                            outcome,
                        };
                        let json = serde_json::to_string_pretty(&file)
                            .expect("a cell file always serializes");
                        write_atomic(cell_path(out, cell), json.as_bytes())?;
                        Ok(file.outcome.success_rate)
                    });
                    match res {
                        Ok(rate) => {
                            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                            overall.inc(1);
                            // A failed write here is retried at the next cell; the last one
                            // reports it.
                            let _ = record_timing(false);
                            if let Ok(mut t) = last_rebuild.try_lock()
                                && t.elapsed() >= INTERIM_REBUILD
                            {
                                let _ = results::rebuild_outputs(out, cfg);
                                *t = Instant::now();
                            }
                            if log_lines {
                                // A log has no progress bar: each line carries its own ETA.
                                let elapsed = started.elapsed().as_secs_f64();
                                let left = elapsed / n as f64 * todo.len().saturating_sub(n) as f64;
                                eprintln!(
                                    "[{n}/{}] {id}: success {rate:.3} ({:.1} s; {} elapsed, about {} left)",
                                    todo.len(),
                                    t0.elapsed().as_secs_f64(),
                                    clock(elapsed),
                                    clock(left)
                                );
                            }
                        }
                        Err(e) => {
                            stop.store(true, Ordering::SeqCst);
                            errors.lock().unwrap_or_else(|p| p.into_inner()).push((
                                i,
                                StudyError::Cell {
                                    cell: id,
                                    source: Box::new(e),
                                },
                            ));
                        }
                    }
                }
            });
        }
    });
    overall.finish_and_clear();

    record_timing(true)?;
    let mut results = results::rebuild_outputs(out, cfg)?;
    results.ran = done.load(Ordering::SeqCst);
    results.resumed = resumed;
    results.cache = cache.stats();
    let mut errors = errors.into_inner().unwrap_or_else(|p| p.into_inner());
    errors.sort_by_key(|(i, _)| *i);
    match errors.into_iter().next() {
        Some((_, e)) => Err(e),
        None => Ok(results),
    }
}

/// `h:mm:ss` of `seconds`, for log lines.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "(non-string panic payload)".to_string()
    }
}

/// Combines study directories (shards) into `out`, which then holds what one unsharded run
/// would: the same cell files, `results.json` equal apart from timing, the same report.
/// The directories must hold the same study (their `config.toml` may differ only in `[run]`);
/// a cell found in several must agree apart from timing. `out` may be one of `dirs`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<StudyResults, StudyError> {
    let first = dirs
        .first()
        .ok_or_else(|| StudyError::Merge("no directories given".into()))?;
    let load = |d: &PathBuf| StudyConfig::load(&d.join("config.toml"));
    let cfg = load(first)?;
    let comparable = |c: &StudyConfig| {
        let mut v = serde_json::to_value(c).expect("a study config always serializes");
        if let Some(m) = v.as_object_mut() {
            m.remove("run");
        }
        v
    };
    let base = comparable(&cfg);
    for d in &dirs[1..] {
        let other = load(d)?;
        if let Some(field) = results::first_difference(&base, &comparable(&other), "") {
            return Err(StudyError::ConfigMismatch {
                a: first.join("config.toml"),
                b: d.join("config.toml"),
                field,
            });
        }
    }
    mkdir(&out.join("cells"))?;
    let hash = config_hash(&cfg);
    for cell in grid(&cfg) {
        let mut found: Option<(PathBuf, CellFile)> = None;
        for d in dirs {
            let path = cell_path(d, &cell);
            let Some(f) = read_cell(&path, &cell, &hash)? else {
                continue;
            };
            match &found {
                None => found = Some((path, f)),
                Some((p0, f0)) => {
                    let strip = |f: &CellFile| {
                        let mut v = serde_json::to_value(&f.outcome).expect("serializes");
                        strip_timing(&mut v);
                        v
                    };
                    if strip(f0) != strip(&f) {
                        return Err(StudyError::Merge(format!(
                            "{} and {} disagree on cell {} (a cell must be a pure function \
                             of the cell and the config)",
                            p0.display(),
                            path.display(),
                            cell.id()
                        )));
                    }
                }
            }
        }
        if let Some((path, _)) = found {
            let dest = cell_path(out, &cell);
            let bytes = std::fs::read(&path).map_err(|e| StudyError::Io {
                path: path.clone(),
                op: "read",
                message: e.to_string(),
            })?;
            let same = std::fs::read(&dest).is_ok_and(|d| d == bytes);
            if !same {
                write_atomic(&dest, &bytes)?;
            }
        }
    }
    write_config(out, &cfg)?;
    results::rebuild_outputs(out, &cfg)
}

#[cfg(test)]
mod tests {
    #[test]
    fn clock_reads_hours_minutes_seconds() {
        assert_eq!(super::clock(3725.4), "1:02:05");
        assert_eq!(super::clock(59.6), "0:01:00");
        assert_eq!(super::clock(-3.0), "0:00:00");
        assert_eq!(super::clock(36_000.0), "10:00:00");
    }
}
