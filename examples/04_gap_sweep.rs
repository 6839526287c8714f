//! Lesson 4: a one-task gap sweep with a plot, through the study harness.
//!
//! Run: `cargo run --release --example 04_gap_sweep` (about 10 minutes on 2 cores)
//!
//! Expected output: `runs/04_gap_sweep/report.md` and `plots/success_vs_gap.svg` with
//! robot-only and x-diffusion on push-plate at g = 0, 0.5 and 1 — the same numbers as those
//! cells of the quick study. Rerunning resumes (finished cells are skipped).

use xdiffusion::method::Method;
use xdiffusion::study::config::{GridOverrides, StudyConfig};
use xdiffusion::study::runner::XdiffRunner;
use xdiffusion::study::{RunOptions, run_study};

fn main() -> anyhow::Result<()> {
    // 1. Start from the quick profile and narrow the grid: one task, two methods.
    let cfg = StudyConfig::quick().with_overrides(&GridOverrides {
        tasks: Some(vec!["push-plate".into()]),
        methods: Some(vec![Method::RobotOnly, Method::XDiffusion]),
        ..Default::default()
    })?;
    // 2. Every cell generates (or reuses from the cache) its data, trains and evaluates.
    let out = std::path::PathBuf::from("runs/04_gap_sweep");
    let results = run_study(&cfg, &XdiffRunner::default(), &RunOptions::new(&out))?;
    // 3. The results, the report and the plots are in `out`.
    println!(
        "{} cells; open {}",
        results.cells.len(),
        out.join("report.md").display()
    );
    println!("plot: {}", out.join("plots/success_vs_gap.svg").display());
    Ok(())
}
