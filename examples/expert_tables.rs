//! The expert tables of issue 4, per task: the robot expert's success and the replay of its
//! own recorded actions on the Panda (the ceiling of every feasibility label), then the human
//! expert's success in its own body and the robot-feasible share of its demos at each gap
//! level.
//!
//! Run (all five tasks; `--tasks` takes a comma-separated subset):
//! `nice cargo run --release --example expert_tables -- --robot 100 --human 50`
//! `cargo run --release --example expert_tables -- --tasks mug-on-rack --robot 20 --human 0`
//!
//! It prints two markdown tables: `robot expert | own replay` on seeds 0..robot, and for
//! g = 0, 0.25, 0.5, 0.75, 1 on seeds 0..human `human success / robot-feasible`, each cell
//! with the count and the share, plus the replay failure causes. Episodes run in parallel
//! with rayon; every episode has its own seed, so the figures do not depend on the thread
//! count.

use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::{ReplayOutcome, replay_on_panda};
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
use xdiffusion::task::{self, Task};

const LEVELS: [f32; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

struct Args {
    tasks: Vec<String>,
    robot: u64,
    human: u64,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        tasks: task::NAMES.iter().map(|s| s.to_string()).collect(),
        robot: 20,
        human: 20,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        let count = || {
            value
                .parse::<u64>()
                .map_err(|e| format!("{flag} {value}: {e}"))
        };
        match flag.as_str() {
            "--tasks" => a.tasks = value.split(',').map(str::to_string).collect(),
            "--robot" => a.robot = count()?,
            "--human" => a.human = count()?,
            _ => {
                return Err(format!(
                    "unknown flag {flag}; flags: --tasks, --robot, --human"
                ));
            }
        }
    }
    Ok(a)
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

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("expert_tables: {e}");
            std::process::exit(2);
        }
    };
    let model = Arc::new(PandaModel::embedded());
    let tasks: Vec<Box<dyn Task>> = match a.tasks.iter().map(|n| task::by_name(n)).collect() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("expert_tables: {e}");
            std::process::exit(2);
        }
    };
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
}
