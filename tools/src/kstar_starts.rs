//! Where the humans that read "human" started: per human episode of a `xdiff kstar --out`
//! dataset, its median k* beside the start of its first task keypoint, sorted by y. A
//! classifier that has learnt where the few robot demos were, not how the robot moves, shows
//! up as a k* that follows the start.
//!
//! `xdiff --seed 0 kstar --task close-drawer --gap 0 --out cd0.mcap`, then
//! `cargo run --release -p xdiffusion-tools -- kstar-starts cd0.mcap`

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use xdiffusion::data::mcap::read_dataset;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP file written by `xdiff kstar --out`.
    file: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let ds = read_dataset(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let mut rows = Vec::new();
    for ep in &ds.episodes {
        let Some(ks) = &ep.meta.kstar else { continue };
        let Some(start) = ep.steps.first().and_then(|s| s.keypoints.first()) else {
            continue;
        };
        // Never-admitted windows rank last, as in the k* quantiles.
        let mut v: Vec<f64> = ks
            .iter()
            .map(|k| k.map_or(f64::INFINITY, f64::from))
            .collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        rows.push((start[1], start[0], v[v.len() / 2], ep.meta.seed));
    }
    if rows.is_empty() {
        bail!(
            "{}: no episode carries k* (write it with `xdiff kstar --out`)",
            a.file.display()
        );
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("| start y (m) | start x (m) | median k* | seed |");
    println!("|---|---|---|---|");
    for (y, x, k, seed) in &rows {
        let k = if k.is_finite() {
            format!("{k:.0}")
        } else {
            "never".into()
        };
        println!("| {y:+.3} | {x:.3} | {k} | {seed} |");
    }
    // The same by thirds of the start range in y: a flat profile is what the instrument wants.
    let n = rows.len();
    for (i, part) in ["low", "middle", "high"].iter().enumerate() {
        let third = &rows[i * n / 3..(i + 1) * n / 3];
        let high = third.iter().filter(|r| r.2 > 50.0).count();
        println!(
            "{part} third of y ({:+.3} … {:+.3} m): {high} of {} episodes have median k* > 50",
            third.first().map_or(0.0, |r| r.0),
            third.last().map_or(0.0, |r| r.0),
            third.len()
        );
    }
    Ok(())
}
