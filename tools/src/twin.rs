//! The g = 0 twin: at g = 0 the human demo of seed s is meant to be the robot expert's demo of
//! seed s performed by the hand (the same grasp-point path, timing and gripper widths, to
//! within the hand's tracking error). Per seed this prints how far it is, on the recorded
//! unified proprio, step by step: the mean and 95th-percentile grasp-point distance, the RMS
//! width and rotation differences, and both lengths. Past the shorter recording's end its last
//! observation stands in (a human that runs on is measured against the robot at rest). The
//! measure is [`xdiffusion::expert::twin::compare`].
//!
//! `cargo run --release -p xdiffusion-tools -- twin push-plate --seeds 0..4`
//! `cargo run --release -p xdiffusion-tools -- twin serve-egg --trace 0` (the two proprio
//! side by side, every 4th step)

use crate::seeds::GapArgs;
use anyhow::Result;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::twin::{TwinReport, compare};
use xdiffusion::rollout::{Recording, run_human_expert, run_robot_expert};

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    task: String,
    /// The human's gap (default g = 0, the twin).
    #[command(flatten)]
    gap: GapArgs,
    /// Seeds `A..B`, or `N` for `0..N`.
    #[arg(long, default_value = "0..4", value_parser = crate::seed_range)]
    seeds: Range<u64>,
    /// Instead: print the robot's and the human's proprio of this seed side by side.
    #[arg(long, value_name = "SEED")]
    trace: Option<u64>,
    /// With --trace: print every N-th step.
    #[arg(long, default_value_t = 4, requires = "trace")]
    every: usize,
}

fn side_by_side(r: &Recording, h: &Recording, every: usize) {
    println!(
        "robot {} steps, human {} steps",
        r.observations.len(),
        h.observations.len()
    );
    let n = r.observations.len().max(h.observations.len());
    for t in (0..n).step_by(every.max(1)) {
        let f = |rec: &Recording| {
            rec.observations.get(t).map(|o| {
                let v = o.proprio.to_vec();
                format!("{:.3?}", &v[..])
            })
        };
        println!("t={t:3} R {:?}\n      H {:?}", f(r), f(h));
    }
}

pub fn run(a: Args) -> Result<()> {
    let task = xdiffusion::task::by_name(&a.task)?;
    let gap = a.gap.build()?;
    let model = Arc::new(PandaModel::embedded());
    let pair = |seed: u64| -> Result<(Recording, Recording)> {
        Ok((
            run_robot_expert(task.as_ref(), model.clone(), seed),
            run_human_expert(task.as_ref(), &gap, seed)?,
        ))
    };
    if let Some(seed) = a.trace {
        let (r, h) = pair(seed)?;
        side_by_side(&r, &h, a.every);
        return Ok(());
    }
    let reports: Vec<(u64, TwinReport)> = a
        .seeds
        .clone()
        .into_par_iter()
        .map(|s| pair(s).map(|(r, h)| (s, compare(&r, &h))))
        .collect::<Result<_>>()?;
    println!(
        "| seed | mean grasp-point distance | p95 | width RMS | rotation RMS | steps robot / human |"
    );
    println!("|---|---|---|---|---|---|");
    for (s, t) in &reports {
        println!(
            "| {s} | {:.1} mm | {:.1} mm | {:.1} mm | {:.1}° | {} / {} |",
            t.mean_mm, t.p95_mm, t.width_rms_mm, t.rot_rms_deg, t.steps[0], t.steps[1]
        );
    }
    Ok(())
}
