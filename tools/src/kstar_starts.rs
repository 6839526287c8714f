//! Where the humans that read "human" started: per human episode of a `xdiff kstar --out`
//! dataset, its median k* beside its scene's randomized start (the x, y and yaw of the first
//! object by name, and every joint's opening, from the episode's recorded start). A classifier that has
//! learnt where the few robot demos were, or which way their scenes faced, not how the robot
//! moves, shows up as a k* that follows one of them. Per start parameter it prints the
//! correlation with the median k* and, by thirds of that parameter, how many episodes read
//! above 50.
//!
//! `xdiff --seed 0 kstar --task close-drawer --gap 0 --out cd0.mcap`, then
//! `cargo run --release -p xdiffusion-tools -- kstar-starts cd0.mcap` (`--table` lists every
//! episode). On a dataset without k* (`xdiff generate`, such as the robot demos) it lists the
//! starts alone.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use xdiffusion::data::Episode;
use xdiffusion::data::mcap::read_dataset;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP file written by `xdiff kstar --out` (or any dataset, for its starts alone).
    file: PathBuf,
    /// Also list every episode, sorted by the first start parameter.
    #[arg(long)]
    table: bool,
}

/// An episode's randomized start, as (name, value) pairs: the x, y and yaw of the first object
/// by name (the recorded start is sorted by name), then each joint's opening. Empty when the episode carries no recorded start.
fn start_of(ep: &Episode) -> Vec<(String, f64)> {
    let Some(start) = ep.meta.extra.get("start") else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let num = |v: &serde_json::Value, i: usize| v.get(i).and_then(|x| x.as_f64());
    if let Some((name, o)) = start
        .get("objects")
        .and_then(|o| o.as_object())
        .and_then(|o| o.iter().next())
    {
        let pos = o.get("pos");
        let rpy = o.get("rpy");
        for (label, v) in [
            ("x", pos.and_then(|p| num(p, 0))),
            ("y", pos.and_then(|p| num(p, 1))),
            ("yaw", rpy.and_then(|r| num(r, 2))),
        ] {
            if let Some(v) = v {
                out.push((format!("{name} {label}"), v));
            }
        }
    }
    if let Some(joints) = start.get("joints").and_then(|j| j.as_object()) {
        for (name, v) in joints {
            if let Some(v) = v.as_f64() {
                out.push((format!("{name} opening"), v));
            }
        }
    }
    out
}

/// Pearson correlation of two equally long series (0 when either is constant).
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    if saa == 0.0 || sbb == 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// One episode: its start parameters, its median k* if it carries one, and its seed.
type Row = (Vec<(String, f64)>, Option<f64>, u64);

pub fn run(a: Args) -> Result<()> {
    let ds = read_dataset(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    // (start parameters, median k* if the episode carries one, seed); never-admitted windows
    // rank last, as in the k* quantiles, and count as K here.
    let mut rows: Vec<Row> = Vec::new();
    for ep in &ds.episodes {
        let start = start_of(ep);
        if start.is_empty() {
            continue;
        }
        let median = ep
            .meta
            .kstar
            .as_ref()
            .filter(|ks| !ks.is_empty())
            .map(|ks| {
                let mut v: Vec<f64> = ks
                    .iter()
                    .map(|k| k.map_or(xdiffusion::diffusion::K as f64, f64::from))
                    .collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            });
        rows.push((start, median, ep.meta.seed));
    }
    if rows.is_empty() {
        bail!("{}: no episode records its start", a.file.display());
    }
    let names: Vec<String> = rows[0].0.iter().map(|(n, _)| n.clone()).collect();
    let same = |r: &[(String, f64)]| {
        r.len() == names.len() && r.iter().zip(&names).all(|(a, b)| &a.0 == b)
    };
    if rows.iter().any(|r| !same(&r.0)) {
        bail!(
            "{}: episodes record different start parameters",
            a.file.display()
        );
    }
    let scored: Vec<&Row> = rows.iter().filter(|r| r.1.is_some()).collect();
    if scored.is_empty() {
        // A dataset without k* (`xdiff generate`, e.g. the robot demos): only the starts.
        println!("{} episodes, none with k*", rows.len());
    } else {
        summarize(&scored, &names);
    }
    if a.table || scored.is_empty() {
        rows.sort_by(|a, b| a.0[0].1.total_cmp(&b.0[0].1));
        println!("\n| {} | median k* | seed |", names.join(" | "));
        println!("|{}---|---|", "---|".repeat(names.len()));
        for (start, med, seed) in &rows {
            let vals: Vec<String> = start.iter().map(|(_, v)| format!("{v:+.3}")).collect();
            let med = med.map_or("–".to_string(), |m| format!("{m:.0}"));
            println!("| {} | {med} | {seed} |", vals.join(" | "));
        }
    }
    Ok(())
}

/// Per start parameter: its correlation with the median k*, and the episodes above 50 by
/// thirds of it.
fn summarize(rows: &[&Row], names: &[String]) {
    let k: Vec<f64> = rows.iter().map(|r| r.1.unwrap_or(f64::NAN)).collect();
    println!(
        "{} episodes with k*; {} with median k* > 50",
        rows.len(),
        k.iter().filter(|&&v| v > 50.0).count()
    );
    println!(
        "| start parameter | correlation with median k* | episodes with median k* > 50, by thirds (range) |"
    );
    println!("|---|---|---|");
    for (j, name) in names.iter().enumerate() {
        let p: Vec<f64> = rows.iter().map(|r| r.0[j].1).collect();
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
        let n = order.len();
        let thirds: Vec<String> = (0..3)
            .map(|i| {
                let part = &order[i * n / 3..(i + 1) * n / 3];
                let high = part.iter().filter(|&&e| k[e] > 50.0).count();
                let (lo, hi) = (
                    part.first().map_or(0.0, |&e| p[e]),
                    part.last().map_or(0.0, |&e| p[e]),
                );
                format!("{high}/{} ({lo:+.3} … {hi:+.3})", part.len())
            })
            .collect();
        println!(
            "| {name} | {:+.2} | {} |",
            correlation(&p, &k),
            thirds.join(", ")
        );
    }
}
