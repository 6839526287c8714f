//! The expert tables of issue 4, per task: the robot expert's success and the replay of its
//! own recorded actions on the Panda (the ceiling of every feasibility label), then the human
//! expert's success in its own body and the robot-feasible share of its demos at each gap
//! level.
//!
//! Run (all five tasks; `--tasks` takes a comma-separated subset):
//! `nice cargo run --release -p xdiffusion-tools -- expert-tables --robot 100 --human 50`
//! `cargo run --release -p xdiffusion-tools -- expert-tables --tasks mug-on-rack --robot 20 --human 0`
//!
//! It prints two markdown tables: `robot expert | own replay` on seeds 0..robot, and for
//! g = 0, 0.25, 0.5, 0.75, 1 on seeds 0..human `human success / robot-feasible`, each cell
//! with the count and the share, plus the replay failure causes. Episodes run in parallel
//! with rayon; every episode has its own seed, so the figures do not depend on the thread
//! count.

use anyhow::Result;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::{ReplayOutcome, replay_on_panda};
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
use xdiffusion::task::{self, Task};

const LEVELS: [f32; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

#[derive(clap::Args)]
pub struct Args {
    /// Tasks, comma-separated [default: all five].
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// Robot expert seeds 0..N (0: no robot table).
    #[arg(long, default_value_t = 20)]
    robot: u64,
    /// Human expert seeds 0..N per gap level (0: no human table).
    #[arg(long, default_value_t = 20)]
    human: u64,
}

/// Successes, and failure causes by name.
#[derive(Default)]
struct Tally {
    n: usize,
    ok: usize,
    causes: BTreeMap<String, usize>,
}

impl Tally {
    fn add(&mut self, ok: bool) {
        self.n += 1;
        self.ok += ok as usize;
    }
    fn add_replay(&mut self, o: &ReplayOutcome) {
        self.add(o.feasible);
        if let Some(f) = o.failure {
            *self.causes.entry(f.to_string()).or_default() += 1;
        }
    }
    fn cell(&self) -> String {
        let share = 100.0 * self.ok as f64 / self.n.max(1) as f64;
        format!("{}/{} ({share:.0}%)", self.ok, self.n)
    }
    fn why(&self) -> String {
        self.causes
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn robot_row(t: &dyn Task, model: &Arc<PandaModel>, n: u64) -> (Tally, Tally) {
    let runs: Vec<(bool, ReplayOutcome)> = (0..n)
        .into_par_iter()
        .map(|s| {
            let r = run_robot_expert(t, model.clone(), s);
            (r.success, replay_on_panda(t, model.clone(), &r))
        })
        .collect();
    let (mut expert, mut replay) = (Tally::default(), Tally::default());
    for (ok, o) in &runs {
        expert.add(*ok);
        replay.add_replay(o);
    }
    (expert, replay)
}

fn human_cell(t: &dyn Task, model: &Arc<PandaModel>, g: f32, n: u64) -> (Tally, Tally) {
    let gap = Gap::level(g).expect("the levels lie in [0, 1]");
    let runs: Vec<(bool, ReplayOutcome)> = (0..n)
        .into_par_iter()
        .map(|s| {
            let r = run_human_expert(t, &gap, s).expect("the default hand builds");
            (r.success, replay_on_panda(t, model.clone(), &r))
        })
        .collect();
    let (mut human, mut feasible) = (Tally::default(), Tally::default());
    for (ok, o) in &runs {
        human.add(*ok);
        feasible.add_replay(o);
    }
    (human, feasible)
}

pub fn run(a: Args) -> Result<()> {
    let names: Vec<String> = if a.tasks.is_empty() {
        task::NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        a.tasks
    };
    let model = Arc::new(PandaModel::embedded());
    let tasks: Vec<Box<dyn Task>> = names
        .iter()
        .map(|n| task::by_name(n))
        .collect::<Result<_, _>>()?;
    if a.robot > 0 {
        println!("\n## Robot expert, seeds 0..{}\n", a.robot);
        println!("| task | expert success | own replay feasible | replay failures |");
        println!("|---|---|---|---|");
        for t in &tasks {
            let (e, r) = robot_row(t.as_ref(), &model, a.robot);
            println!(
                "| {} | {} | {} | {} |",
                t.name(),
                e.cell(),
                r.cell(),
                r.why()
            );
        }
    }
    if a.human > 0 {
        println!(
            "\n## Human expert, seeds 0..{}: success in its own body / robot-feasible\n",
            a.human
        );
        let head: Vec<String> = LEVELS.iter().map(|g| format!("g = {g}")).collect();
        println!("| task | {} |", head.join(" | "));
        println!("|---|{}", "---|".repeat(LEVELS.len()));
        let mut causes = Vec::new();
        for t in &tasks {
            let cells: Vec<String> = LEVELS
                .iter()
                .map(|&g| {
                    let (h, f) = human_cell(t.as_ref(), &model, g, a.human);
                    causes.push(format!("{} g = {g}: {}", t.name(), f.why()));
                    format!("{} / {}", h.cell(), f.cell())
                })
                .collect();
            println!("| {} | {} |", t.name(), cells.join(" | "));
        }
        println!("\nReplay failure causes:");
        for c in causes {
            println!("- {c}");
        }
    }
    Ok(())
}
