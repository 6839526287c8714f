//! The study harness's own overhead on a paper-sized grid (5 tasks × 5 gaps × 7 methods ×
//! 3 seeds = 525 cells, 50 rollouts each, K = 100 curves on the x-diffusion cells): rebuilding
//! results.json / results.csv / report.md / plots from the cell files, and a rerun that finds
//! every cell finished. Both run after (or instead of) hours of cell work, so they only need
//! to stay well below a second.
//!
//! Run: `cargo bench --bench study`. Prints the output sizes first.

use divan::Bencher;
use xdiffusion::study::results::rebuild_outputs;
use xdiffusion::study::{
    Cell, CellContext, CellOutcome, CellRunner, RunOptions, StudyConfig, StudyError, run_study,
};

/// Instant stand-in cells: the harness, not the method, is measured.
struct Instant;

impl CellRunner for Instant {
    fn run(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        _: &CellContext,
    ) -> Result<CellOutcome, StudyError> {
        let n = cfg.eval.rollouts;
        let k = (cell.seed as usize * 7 + cell.method.name().len() * 3) % (n + 1);
        let xd = cell.method.needs_kstar();
        let curve = |f: fn(usize) -> f64| xd.then(|| (0..100).map(f).collect());
        Ok(CellOutcome {
            success_rate: k as f64 / n as f64,
            ci95: xdiffusion::eval::wilson95(k, n),
            rollouts: n,
            seeds: [100_000, 100_000 + n as u64 - 1],
            successes: (0..n).map(|i| i < k).collect(),
            kstar: xd.then(|| serde_json::json!({"p10": 1, "p25": 5, "p50": 20, "p75": 40, "p90": 60, "never_share": 0.1})),
            kstar_by_tau: None,
            robot_null: xd.then(|| serde_json::json!({"p10": 0, "p25": 0, "p50": 0, "p75": 5, "p90": 20, "never_share": 0.0})),
            classifier: None,
            admitted_by_k: curve(|k| k as f64 / 100.0),
            accuracy_by_k: curve(|k| 1.0 - k as f64 / 200.0),
            replay_feasible_share: Some(0.5),
            failures: Vec::new(),
            train_s: 1.0,
            eval_s: 1.0,
            extra: serde_json::Value::Null,
        })
    }
}

fn study_dir() -> (StudyConfig, std::path::PathBuf) {
    let cfg = StudyConfig::paper();
    let out = std::env::temp_dir().join(format!("xdiff-bench-study-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = RunOptions {
        progress: false,
        ..RunOptions::new(&out)
    };
    run_study(&cfg, &Instant, &opts).expect("bench study runs");
    (cfg, out)
}

fn main() {
    let (_, out) = study_dir();
    for f in [
        "results.json",
        "results.csv",
        "report.md",
        "plots/success_vs_gap.svg",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        println!("{f}: {:.1} kB", len as f64 / 1e3);
    }
    let _ = std::fs::remove_dir_all(&out);
    divan::main();
}

/// results.json, results.csv, report.md and 4 SVGs from 525 cell files.
#[divan::bench(sample_count = 10)]
fn rebuild_525_cells(bencher: Bencher) {
    let (cfg, out) = study_dir();
    bencher.bench(|| rebuild_outputs(&out, &cfg).expect("rebuild"));
    let _ = std::fs::remove_dir_all(&out);
}

/// `xdiff study` rerun on a finished study: scan 525 cells, skip all, rebuild.
#[divan::bench(sample_count = 10)]
fn resume_finished_525_cells(bencher: Bencher) {
    let (cfg, out) = study_dir();
    let opts = RunOptions {
        progress: false,
        ..RunOptions::new(&out)
    };
    bencher.bench(|| run_study(&cfg, &Instant, &opts).expect("resume"));
    let _ = std::fs::remove_dir_all(&out);
}
