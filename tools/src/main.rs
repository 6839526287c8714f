//! `xdiff-tools`: measurement tools of the testbed, one subcommand each. They print the figures
//! that tests and `docs/experiments/` cite; the narrated lessons stay in `examples/`, the
//! pipeline itself in `xdiff`. `docs/experiments/tools.md` lists them with an example each,
//! and the tools that were removed with the commit that still has them.
//!
//! Run: `cargo run --release -p xdiffusion-tools -- <subcommand> --help`.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use std::ops::Range;

mod clf_bias;
mod expert_tables;
mod g0_probe;
mod kstar_starts;
mod mug_replay;
mod seeds;
mod speed;
mod twin;

#[derive(Parser)]
#[command(
    name = "xdiff-tools",
    version,
    about = "Measurement tools of xdiffusion (expert tables, per-seed demos, the g = 0 twin, classifier probes)"
)]
struct Cli {
    /// Worker threads (default: all cores). Changes speed, never results: every episode has
    /// its own seed.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The expert tables of issue 4: robot expert success and own-replay feasibility, and the
    /// human expert's success and robot-feasible share at g = 0, .25, .5, .75, 1, per task.
    ExpertTables(expert_tables::Args),
    /// Human demos of one task at one gap, per seed: success, replay feasibility and its
    /// failure causes; or one seed's replay traced step by step.
    Seeds(seeds::Args),
    /// The g = 0 twin: how far the human demo of each seed is from the robot expert's demo of
    /// the same seed (grasp-point distance, width and rotation RMS, lengths).
    Twin(twin::Args),
    /// Which part of the unified representation gives the body away at g = 0: the k*
    /// classifier with parts of the proprio blanked in both bodies.
    G0Probe(g0_probe::Args),
    /// The coverage probe: fresh robot demos, labelled human, through `xdiff kstar`'s
    /// pipeline beside the task's robot demos. Their k* should match the robot null's.
    ClfBias(clf_bias::Args),
    /// Per human episode of a `xdiff kstar --out` dataset: median k* beside its start, sorted
    /// by y (does k* follow where the episode started?).
    KstarStarts(kstar_starts::Args),
    /// Replay the mug robot expert's own actions on the Panda: outcome and first non-finger
    /// link to touch the mug or the rack, per seed.
    MugReplay(mug_replay::Args),
    /// The speed gap's numbers: robot plan peak speed and longest plan per task; human and
    /// Panda peak speeds on push-plate at speed ratio 1 and 3.
    Speed(speed::Args),
}

/// Seeds `A..B`, or `N` for `0..N`.
pub fn seed_range(s: &str) -> Result<Range<u64>> {
    let parse = |v: &str| -> Result<u64> {
        v.trim()
            .parse()
            .with_context(|| format!("{v:?}: not a seed"))
    };
    let r = match s.split_once("..") {
        Some((a, b)) => parse(a)?..parse(b)?,
        None => 0..parse(s)?,
    };
    if r.is_empty() {
        bail!("seeds {s:?}: an empty range");
    }
    Ok(r)
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("--threads")?;
    }
    match cli.command {
        Command::ExpertTables(a) => expert_tables::run(a),
        Command::Seeds(a) => seeds::run(a),
        Command::Twin(a) => twin::run(a),
        Command::G0Probe(a) => g0_probe::run(a),
        Command::ClfBias(a) => clf_bias::run(a),
        Command::KstarStarts(a) => kstar_starts::run(a),
        Command::MugReplay(a) => mug_replay::run(a),
        Command::Speed(a) => speed::run(a),
    }
}
