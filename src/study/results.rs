//! Study outputs rebuilt from the cell files: `results.json`, `results.csv`, `config.toml`,
//! and the per-(task, gap, method) aggregates the report and the plots read (of the primary
//! robot-demo count, and on a robot-demo axis of every count).
//!
//! Seeds are pooled: a (task, gap, method) point counts all its rollouts over all seeds, and
//! its Wilson interval is that of the pooled count. It covers rollout noise, not the spread
//! between training seeds; the report shows that spread beside it when there are several seeds.

use super::cache::CacheStats;
use super::{Cell, CellOutcome, StudyConfig, StudyError, cell_path, config_hash, grid, read_cell};
use crate::eval::wilson95;
use crate::fsutil::write_atomic;
use crate::method::Method;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Keys holding wall-clock times: the only fields allowed to differ between two runs of the
/// same study. By convention any other key ending in `_s` (in a runner's `extra`, say
/// `classifier_s`) is wall-clock seconds too.
pub const TIMING_KEYS: [&str; 3] = ["train_s", "eval_s", "wall_s"];

/// Is `key` a timing field ([`TIMING_KEYS`], or any key ending in `_s`)?
pub fn is_timing_key(key: &str) -> bool {
    TIMING_KEYS.contains(&key) || key.ends_with("_s")
}

/// Removes every timing field ([`is_timing_key`]), at any depth, so two results can be
/// compared.
pub fn strip_timing(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !is_timing_key(k));
            for x in m.values_mut() {
                strip_timing(x);
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_timing),
        _ => {}
    }
}

/// The first dotted path where two JSON values differ (`train.lr`, `gaps[2]`), if any.
pub fn first_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
) -> Option<String> {
    use serde_json::Value;
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(p), Some(q)) => first_difference(p, q, &join(k)),
                _ => Some(join(k)),
            })
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Some(format!("{path} (length {} vs {})", x.len(), y.len()));
            }
            x.iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (p, q))| first_difference(p, q, &format!("{path}[{i}]")))
        }
        _ if a == b => None,
        _ => Some(format!("{path} ({a} vs {b})")),
    }
}

/// The git revision of the source tree this binary was built from, if git can tell.
pub fn git_revision() -> Option<String> {
    static REV: OnceLock<Option<String>> = OnceLock::new();
    REV.get_or_init(|| {
        if let Some(r) = option_env!("XDIFF_GIT_REVISION") {
            return Some(r.to_string());
        }
        let dir = env!("CARGO_MANIFEST_DIR");
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .arg("-C")
                .arg(dir)
                .args(args)
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let rev = git(&["rev-parse", "--short=12", "HEAD"]).filter(|r| !r.is_empty())?;
        let dirty =
            git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Some(if dirty { format!("{rev}-dirty") } else { rev })
    })
    .clone()
}

/// `config.toml`: the resolved configuration, loadable with `--config`, with provenance in
/// comments (so the file stays a valid config).
pub fn config_toml(cfg: &StudyConfig) -> String {
    format!(
        "# Resolved study configuration. Rerun: xdiff study --config config.toml --out DIR\n\
         # crate_version = \"{}\"\n# git_revision = \"{}\"\n\n{}",
        env!("CARGO_PKG_VERSION"),
        git_revision().unwrap_or_else(|| "unknown".into()),
        cfg.to_toml()
    )
}

/// One row of `results.json`: the cell, its id and what was measured.
#[derive(Serialize)]
struct ResultCell<'a> {
    id: String,
    #[serde(flatten)]
    cell: &'a Cell,
    #[serde(flatten)]
    outcome: &'a CellOutcome,
}

#[derive(Serialize)]
struct Provenance {
    crate_version: &'static str,
    git_revision: Option<String>,
}

#[derive(Serialize)]
struct ResultsJson<'a> {
    format: u32,
    provenance: Provenance,
    /// All grid cells have a file.
    complete: bool,
    cells_expected: usize,
    /// Ids of grid cells without a file (other shards', or not yet run).
    missing: Vec<String>,
    /// The resolved configuration without `[run]` (which never changes results, and may
    /// differ between the shards of one study); `config.toml` has all of it.
    config: serde_json::Value,
    /// The five claims with their statistics (`claims::claims_json`).
    claims: serde_json::Value,
    cells: Vec<ResultCell<'a>>,
}

/// What a study directory holds after a run or a merge.
#[derive(Clone, Debug)]
pub struct StudyResults {
    pub out: PathBuf,
    pub config: StudyConfig,
    /// Finished cells, in grid order.
    pub cells: Vec<(Cell, CellOutcome)>,
    /// Grid cells without a file.
    pub missing: Vec<Cell>,
    /// Cells run by this call, and cells found finished.
    pub ran: usize,
    pub resumed: usize,
    pub cache: CacheStats,
    /// The five claims decided on `cells` ([`super::claims::claims`]).
    pub claims: Vec<super::claims::Claim>,
}

/// Reads every grid cell present in `OUT/cells` and writes `results.json`, `results.csv`,
/// `report.md` and `plots/*.svg`.
pub fn rebuild_outputs(out: &Path, cfg: &StudyConfig) -> Result<StudyResults, StudyError> {
    let hash = config_hash(cfg);
    let mut cells = Vec::new();
    let mut missing = Vec::new();
    for cell in grid(cfg) {
        match read_cell(&cell_path(out, &cell), &cell, &hash)? {
            Some(f) => cells.push((cell, f.outcome)),
            None => missing.push(cell),
        }
    }
    // One summary and one set of claims (their bootstraps are the costly part) for
    // results.json, report.md and the caller.
    let mut summary = Summary::new(cfg, &cells);
    summary.run = StudyTiming::load(out);
    let claims = super::claims::claims(&summary);
    let res = StudyResults {
        out: out.to_path_buf(),
        config: cfg.clone(),
        cells,
        missing,
        ran: 0,
        resumed: 0,
        cache: CacheStats::default(),
        claims,
    };
    let json = ResultsJson {
        format: 1,
        provenance: Provenance {
            crate_version: env!("CARGO_PKG_VERSION"),
            git_revision: git_revision(),
        },
        complete: res.missing.is_empty(),
        cells_expected: res.cells.len() + res.missing.len(),
        missing: res.missing.iter().map(Cell::id).collect(),
        config: {
            // Through text, so f32 gaps read as written (0.1, not 0.10000000149011612).
            let text = serde_json::to_string(cfg).expect("a study config always serializes");
            let mut v: serde_json::Value =
                serde_json::from_str(&text).expect("serde_json reads its own output");
            if let Some(m) = v.as_object_mut() {
                m.remove("run");
            }
            v
        },
        claims: super::claims::claims_json(&res.claims),
        cells: res
            .cells
            .iter()
            .map(|(c, o)| ResultCell {
                id: c.id(),
                cell: c,
                outcome: o,
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&json).expect("results always serialize") + "\n";
    write_atomic(out.join("results.json"), text.as_bytes())?;
    write_atomic(
        out.join("results.csv"),
        results_csv(cfg, &res.cells).as_bytes(),
    )?;
    let plots_dir = out.join("plots");
    std::fs::create_dir_all(&plots_dir).map_err(|e| StudyError::Io {
        path: plots_dir.clone(),
        op: "create directory",
        message: e.to_string(),
    })?;
    let plots = super::report::write_plots(&plots_dir, &summary)?;
    let report = super::report::report_md(&summary, &res.claims, &res.missing, &plots);
    write_atomic(out.join("report.md"), report.as_bytes())?;
    Ok(res)
}

fn kstar_field(v: &Option<serde_json::Value>, key: &str) -> Option<f64> {
    v.as_ref()?.get(key)?.as_f64()
}

fn csv_num(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

fn csv_list(v: &Option<Vec<f64>>) -> String {
    v.as_ref()
        .map(|v| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(";")
        })
        .unwrap_or_default()
}

/// `results.csv`: one row per cell (with its robot-demo count, also when the config has one);
/// lists (per k) are `;`-joined in one field.
fn results_csv(cfg: &StudyConfig, cells: &[(Cell, CellOutcome)]) -> String {
    let mut s = String::from(
        "task,method,gap,seed,robot_demos,success_rate,ci95_lo,ci95_hi,rollouts,seed_first,\
         seed_last,kstar_p10,kstar_p25,kstar_p50,kstar_p75,kstar_p90,kstar_never_share,\
         replay_feasible_share,admitted_by_k,accuracy_by_k,train_s,eval_s\n",
    );
    for (c, o) in cells {
        let k = |f| csv_num(kstar_field(&o.kstar, f));
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            c.task,
            c.method,
            c.gap,
            c.seed,
            cfg.robot_demos_of(c),
            o.success_rate,
            o.ci95[0],
            o.ci95[1],
            o.rollouts,
            o.seeds[0],
            o.seeds[1],
            k("p10"),
            k("p25"),
            k("p50"),
            k("p75"),
            k("p90"),
            k("never_share"),
            csv_num(o.replay_feasible_share),
            csv_list(&o.admitted_by_k),
            csv_list(&o.accuracy_by_k),
            o.train_s,
            o.eval_s,
        ));
    }
    s
}

/// Pooled success of one (task, gap, method) over its seeds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pooled {
    pub successes: usize,
    pub rollouts: usize,
    /// Per-seed success rates (the spread between training seeds).
    pub per_seed: Vec<f64>,
    /// Where the failed rollouts stopped, added up over the seeds.
    pub failures: Vec<crate::task::phase::FailureCount>,
    /// Per training seed, the success of every rollout in test-seed order (cells that stored
    /// them): what paired comparisons between methods read.
    pub by_seed: Vec<(u64, Vec<bool>)>,
}

impl Pooled {
    pub fn rate(&self) -> f64 {
        if self.rollouts == 0 {
            f64::NAN
        } else {
            self.successes as f64 / self.rollouts as f64
        }
    }

    /// Wilson 95% interval of the pooled count.
    pub fn ci(&self) -> [f64; 2] {
        wilson95(self.successes, self.rollouts)
    }
}

/// k* quantiles of one (task, gap), averaged over seeds. `None`: no cell reported it; a
/// quantile that is `null` in some seed (never crosses) is `f64::INFINITY`.
#[derive(Clone, Debug, PartialEq)]
pub struct KstarSummary {
    pub p10: f64,
    pub p25: f64,
    pub p50: f64,
    pub p75: f64,
    pub p90: f64,
    pub never_share: f64,
    /// Cells averaged.
    pub n: usize,
}

/// Per-k curves and labels of one (task, gap), averaged over the cells reporting them.
#[derive(Clone, Debug, Default)]
pub struct GapSummary {
    pub kstar: Option<KstarSummary>,
    /// The robot null's k\* (held-out robot windows, same rule), averaged like `kstar`.
    pub robot_null: Option<KstarSummary>,
    /// Cells whose classifier failed (and fell back), of those reporting one.
    pub classifier_failed: Option<(usize, usize)>,
    /// τ → k* at τ (from `kstar_by_tau`).
    pub kstar_by_tau: Vec<(f64, KstarSummary)>,
    pub admitted_by_k: Option<Vec<f64>>,
    pub accuracy_by_k: Option<Vec<f64>>,
    pub replay_feasible_share: Option<f64>,
    /// τ → pooled x-diffusion success at τ (from `extra.success_by_tau`).
    pub success_by_tau: Vec<(f64, Pooled)>,
    /// Per training seed, k\* of every human window and of every held-out robot window (the
    /// null), from the k\* method's cells (`extra.kstar_windows`); `None` is "never".
    pub kstar_windows: Vec<(u64, KstarWindows)>,
}

/// k\* per window of one cell: the humans' and the robot null's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KstarWindows {
    pub human: Vec<Option<u16>>,
    pub robot_null: Vec<Option<u16>>,
}

/// How a cell stores [`KstarWindows`] (`extra.kstar_windows`): histograms over k = 0..K, the
/// last entry counting the windows that are never robot-like. Windows are exchangeable within
/// a cell, so a bootstrap over the histogram is the bootstrap over the windows.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KstarHistograms {
    pub human: Vec<u32>,
    pub robot_null: Vec<u32>,
}

impl KstarHistograms {
    /// Histograms of `w` over `k_steps` steps (a k\* beyond them counts as never).
    pub fn of(w: &KstarWindows, k_steps: usize) -> Self {
        let hist = |v: &[Option<u16>]| {
            let mut h = vec![0u32; k_steps + 1];
            for k in v {
                let i = k.map_or(k_steps, |k| usize::from(k).min(k_steps));
                h[i] += 1;
            }
            h
        };
        Self {
            human: hist(&w.human),
            robot_null: hist(&w.robot_null),
        }
    }

    /// The windows back, in k order.
    pub fn windows(&self) -> KstarWindows {
        let expand = |h: &[u32]| {
            let never = h.len().saturating_sub(1);
            h.iter()
                .enumerate()
                .flat_map(|(k, &n)| {
                    let v = (k < never).then_some(k as u16);
                    std::iter::repeat_n(v, n as usize)
                })
                .collect()
        };
        KstarWindows {
            human: expand(&self.human),
            robot_null: expand(&self.robot_null),
        }
    }
}

/// Pooled success indexed `[task][gap][method]`, and per-(task, gap) curves `[task][gap]`.
type GridSummaries = (Vec<Vec<Vec<Option<Pooled>>>>, Vec<Vec<GapSummary>>);

/// Everything the report and the plots need, indexed `[task][gap][method]` in config order.
/// `success` and `per_gap` (and so the claims) are of the primary robot-demo count's cells.
#[derive(Clone, Debug)]
pub struct Summary {
    pub config: StudyConfig,
    pub success: Vec<Vec<Vec<Option<Pooled>>>>,
    pub per_gap: Vec<Vec<GapSummary>>,
    /// On a robot-demo axis of two or more counts, each count's `success` and `per_gap`, in
    /// config order; empty otherwise.
    pub by_robot_demos: Vec<RobotDemosPoint>,
    /// Sum of per-cell train and eval seconds (a shared outcome counted once).
    pub compute_s: f64,
    /// Seconds per stage summed over cells, in pipeline order (`data`, `classifier + k*`,
    /// `policy training`, `evaluation`), from the cells' timing fields.
    pub stage_s: Vec<(&'static str, f64)>,
    /// Policy optimizer steps per second of training, over all cells that report both.
    pub train_steps_per_s: Option<f64>,
    /// The runs' own timing (`timing.json`), if the directory has one.
    pub run: Option<StudyTiming>,
    pub cells: usize,
}

/// One count of the robot-demo axis: `success` and `per_gap` as in [`Summary`], from the
/// cells of that count.
#[derive(Clone, Debug)]
pub struct RobotDemosPoint {
    pub robot_demos: usize,
    pub success: Vec<Vec<Vec<Option<Pooled>>>>,
    pub per_gap: Vec<Vec<GapSummary>>,
}

/// What one `run_study` call took: an entry of `timing.json` beside the results, never of
/// `results.json` (which must not depend on the machine).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunTiming {
    /// Wall time of the run (s), resumed cells costing nothing. A run cut off before its end
    /// counts until its last finished cell.
    pub wall_s: f64,
    pub cells_run: usize,
    pub cells_resumed: usize,
    /// rayon threads and cells at once.
    pub threads: usize,
    pub parallel_cells: usize,
    /// Peak resident memory of the process (MB; Linux `VmHWM`), if known.
    pub peak_rss_mb: Option<f64>,
    /// Did the run reach its end? `false` while it runs, and for ever if it was cut off.
    #[serde(default = "reached_end")]
    pub finished: bool,
}

/// Files written before `finished` existed were written at the run's end.
fn reached_end() -> bool {
    true
}

impl RunTiming {
    /// Peak resident set size of this process in MB, from `/proc/self/status` (Linux).
    pub fn peak_rss_mb() -> Option<f64> {
        let status = std::fs::read_to_string("/proc/self/status").ok()?;
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb / 1024.0)
    }
}

/// `timing.json`: every run of a study into its directory, oldest first. A study cut off and
/// resumed keeps each run's entry, so `wall_s` is the whole study's wall time (the runs
/// summed), however many sessions it took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StudyTiming {
    /// Sum of the runs' wall times (s).
    pub wall_s: f64,
    /// Sum of the runs' cells run.
    pub cells_run: usize,
    pub runs: Vec<RunTiming>,
}

impl StudyTiming {
    pub const FILE: &'static str = "timing.json";

    /// `runs` with their totals.
    pub fn new(runs: Vec<RunTiming>) -> Self {
        Self {
            wall_s: runs.iter().map(|r| r.wall_s).sum(),
            cells_run: runs.iter().map(|r| r.cells_run).sum(),
            runs,
        }
    }

    /// The directory's timing, if it has a readable one. A file of the older one-run format
    /// reads as that one run.
    pub fn load(out: &Path) -> Option<Self> {
        let text = std::fs::read_to_string(out.join(Self::FILE)).ok()?;
        serde_json::from_str(&text).ok().or_else(|| {
            serde_json::from_str::<RunTiming>(&text)
                .ok()
                .map(|r| Self::new(vec![r]))
        })
    }

    /// The run that wrote the file last.
    pub fn last(&self) -> Option<&RunTiming> {
        self.runs.last()
    }
}

fn mean_curves(curves: &[&Vec<f64>]) -> Option<Vec<f64>> {
    let len = curves.iter().map(|c| c.len()).min()?;
    if len == 0 {
        return None;
    }
    Some(
        (0..len)
            .map(|k| curves.iter().map(|c| c[k]).sum::<f64>() / curves.len() as f64)
            .collect(),
    )
}

fn kstar_summary(objs: &[&serde_json::Value]) -> Option<KstarSummary> {
    if objs.is_empty() {
        return None;
    }
    let mean = |key: &str| {
        objs.iter()
            .map(|o| o.get(key).and_then(|x| x.as_f64()).unwrap_or(f64::INFINITY))
            .sum::<f64>()
            / objs.len() as f64
    };
    let never = objs
        .iter()
        .map(|o| o.get("never_share").and_then(|x| x.as_f64()).unwrap_or(0.0))
        .sum::<f64>()
        / objs.len() as f64;
    Some(KstarSummary {
        p10: mean("p10"),
        p25: mean("p25"),
        p50: mean("p50"),
        p75: mean("p75"),
        p90: mean("p90"),
        never_share: never,
        n: objs.len(),
    })
}

/// Parses τ keys like `"0.45"` and collects the values per τ of `taus`.
fn by_tau<'a>(
    taus: &[f64],
    maps: impl Iterator<Item = &'a serde_json::Value>,
) -> Vec<(f64, Vec<&'a serde_json::Value>)> {
    let maps: Vec<&serde_json::Map<String, serde_json::Value>> =
        maps.filter_map(|m| m.as_object()).collect();
    taus.iter()
        .map(|&tau| {
            let vals = maps
                .iter()
                .filter_map(|m| {
                    m.iter()
                        .find(|(k, _)| {
                            k.parse::<f64>()
                                .is_ok_and(|t| super::config::same_tau(t, tau))
                        })
                        .map(|(_, v)| v)
                })
                .collect();
            (tau, vals)
        })
        .collect()
}

/// Per-(task, gap, method) success and per-(task, gap) curves of `cells`, in config order.
fn grid_summaries(cfg: &StudyConfig, cells: &[&(Cell, CellOutcome)]) -> GridSummaries {
    let mut success = Vec::new();
    let mut per_gap = Vec::new();
    for task in &cfg.tasks {
        let mut s_t = Vec::new();
        let mut g_t = Vec::new();
        for &gap in &cfg.gaps {
            let here: Vec<&(Cell, CellOutcome)> = cells
                .iter()
                .copied()
                .filter(|(c, _)| &c.task == task && c.gap == gap)
                .collect();
            let s_g = cfg
                .methods
                .iter()
                .map(|m| {
                    let mine: Vec<&CellOutcome> = here
                        .iter()
                        .filter(|(c, _)| &c.method == m)
                        .map(|(_, o)| o)
                        .collect();
                    if mine.is_empty() {
                        return None;
                    }
                    let mut p = Pooled::default();
                    for (c, o) in here.iter().filter(|(c, _)| &c.method == m) {
                        let (k, n) = o.counts();
                        p.successes += k;
                        p.rollouts += n;
                        p.per_seed.push(o.success_rate);
                        if !o.successes.is_empty() {
                            p.by_seed.push((c.seed, o.successes.clone()));
                        }
                    }
                    if let Ok(t) = crate::task::by_name(task) {
                        p.failures = crate::task::phase::pooled(
                            t.phases(),
                            mine.iter().map(|o| o.failures.as_slice()),
                        );
                    }
                    Some(p)
                })
                .collect();
            s_t.push(s_g);
            // Prefer x-diffusion's cells for k* and the classifier curves; fall back to any.
            let preferred: Vec<&CellOutcome> = here
                .iter()
                .filter(|(c, o)| c.method.needs_kstar() && o.kstar.is_some())
                .map(|(_, o)| o)
                .collect();
            let src: Vec<&CellOutcome> = if preferred.is_empty() {
                here.iter().map(|(_, o)| o).collect()
            } else {
                preferred
            };
            let kobjs: Vec<&serde_json::Value> =
                src.iter().filter_map(|o| o.kstar.as_ref()).collect();
            let adm: Vec<&Vec<f64>> = src
                .iter()
                .filter_map(|o| o.admitted_by_k.as_ref())
                .collect();
            let acc: Vec<&Vec<f64>> = src
                .iter()
                .filter_map(|o| o.accuracy_by_k.as_ref())
                .collect();
            let rep: Vec<f64> = here
                .iter()
                .filter_map(|(_, o)| o.replay_feasible_share)
                .collect();
            let kstar_by_tau = by_tau(
                &cfg.kstar.taus,
                src.iter().filter_map(|o| o.kstar_by_tau.as_ref()),
            )
            .into_iter()
            .filter_map(|(t, v)| Some((t, kstar_summary(&v)?)))
            .collect();
            let xd: Vec<&CellOutcome> = here
                .iter()
                .filter(|(c, _)| c.method.needs_kstar())
                .map(|(_, o)| o)
                .collect();
            let success_by_tau = by_tau(
                &cfg.kstar.taus,
                xd.iter().filter_map(|o| o.extra.get("success_by_tau")),
            )
            .into_iter()
            .filter(|(_, v)| !v.is_empty())
            .map(|(t, v)| {
                let mut p = Pooled::default();
                for e in v {
                    let rate = e.get("success_rate").and_then(|x| x.as_f64());
                    let n = e.get("rollouts").and_then(|x| x.as_u64());
                    if let (Some(r), Some(n)) = (rate, n) {
                        p.successes += (r * n as f64).round() as usize;
                        p.rollouts += n as usize;
                        p.per_seed.push(r);
                    }
                }
                (t, p)
            })
            .filter(|(_, p)| p.rollouts > 0)
            .collect();
            let nulls: Vec<&serde_json::Value> =
                src.iter().filter_map(|o| o.robot_null.as_ref()).collect();
            let failed: Vec<bool> = src
                .iter()
                .filter_map(|o| o.classifier.as_ref()?.get("failed")?.as_bool())
                .collect();
            let kstar_windows = here
                .iter()
                .filter(|(c, _)| c.method.needs_kstar())
                .filter_map(|(c, o)| {
                    let w = o.extra.get("kstar_windows")?;
                    let h: KstarHistograms = serde_json::from_value(w.clone()).ok()?;
                    Some((c.seed, h.windows()))
                })
                .collect();
            g_t.push(GapSummary {
                kstar_windows,
                kstar: kstar_summary(&kobjs),
                robot_null: kstar_summary(&nulls),
                classifier_failed: (!failed.is_empty())
                    .then(|| (failed.iter().filter(|&&f| f).count(), failed.len())),
                kstar_by_tau,
                admitted_by_k: mean_curves(&adm),
                accuracy_by_k: mean_curves(&acc),
                replay_feasible_share: (!rep.is_empty())
                    .then(|| rep.iter().sum::<f64>() / rep.len() as f64),
                success_by_tau,
            });
        }
        success.push(s_t);
        per_gap.push(g_t);
    }
    (success, per_gap)
}

impl Summary {
    pub fn new(cfg: &StudyConfig, cells: &[(Cell, CellOutcome)]) -> Self {
        let primary = cfg.data.robot_demos.primary();
        let at = |n: usize| -> Vec<&(Cell, CellOutcome)> {
            cells
                .iter()
                .filter(|(c, _)| cfg.robot_demos_of(c) == n)
                .collect()
        };
        let (success, per_gap) = grid_summaries(cfg, &at(primary));
        let counts = cfg.data.robot_demos.counts();
        let by_robot_demos = if counts.len() > 1 {
            counts
                .iter()
                .map(|&n| {
                    let (success, per_gap) = grid_summaries(cfg, &at(n));
                    RobotDemosPoint {
                        robot_demos: n,
                        success,
                        per_gap,
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        // Every time is the cell's own: a cell that found its policy trained by another cell
        // (same trainer inputs) has no training or rollout time (fit_s = eval_s = 0).
        let field = |o: &CellOutcome, key: &str| o.extra.get(key).and_then(|v| v.as_f64());
        let extra_sum =
            |key: &str| -> f64 { cells.iter().filter_map(|(_, o)| field(o, key)).sum() };
        let fit_s = extra_sum("fit_s");
        let steps: f64 = cells
            .iter()
            .filter(|(_, o)| field(o, "fit_s").is_some_and(|s| s > 0.0))
            .filter_map(|(_, o)| field(o, "train_steps"))
            .sum();
        let eval_s: f64 = cells.iter().map(|(_, o)| o.eval_s).sum();
        Self {
            config: cfg.clone(),
            success,
            per_gap,
            by_robot_demos,
            compute_s: cells.iter().map(|(_, o)| o.train_s + o.eval_s).sum(),
            stage_s: vec![
                ("data (demos + replays)", extra_sum("data_s")),
                (
                    "classifier + k*",
                    extra_sum("classifier_s") + extra_sum("kstar_s"),
                ),
                ("policy training", fit_s),
                ("evaluation (rollouts)", eval_s),
            ],
            train_steps_per_s: (fit_s > 0.0).then(|| steps / fit_s),
            run: None,
            cells: cells.len(),
        }
    }

    /// Pooled success of (task, gap, method) by name/value.
    pub fn get(&self, task: usize, gap: usize, method: Method) -> Option<&Pooled> {
        let m = self.config.methods.iter().position(|&x| x == method)?;
        self.success[task][gap][m].as_ref()
    }

    /// K, the number of noise steps, from the per-k curves (100 if no cell reported one).
    pub fn k_steps(&self) -> usize {
        self.per_gap
            .iter()
            .flatten()
            .find_map(|g| {
                g.admitted_by_k
                    .as_ref()
                    .or(g.accuracy_by_k.as_ref())
                    .map(|v| v.len())
            })
            .unwrap_or(100)
    }
}

#[cfg(test)]
mod histogram_tests {
    use super::*;

    #[test]
    fn kstar_histograms_give_the_windows_back_in_k_order() {
        let w = KstarWindows {
            human: vec![Some(3), None, Some(0), Some(3), Some(200)],
            robot_null: vec![Some(1)],
        };
        let h = KstarHistograms::of(&w, 100);
        assert_eq!((h.human.len(), h.human[3], h.human[100]), (101, 2, 2));
        let back = h.windows();
        assert_eq!(back.human, vec![Some(0), Some(3), Some(3), None, None]);
        assert_eq!(back.robot_null, vec![Some(1)]);
    }
}
