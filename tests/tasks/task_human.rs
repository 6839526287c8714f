//! Human experts in their own body, and the measured robot feasibility of their demos.
//!
//! The default suite checks 20 seeds per cell; `cargo test --release --test tasks --
//! --ignored task_human::` runs the 100-seed table of the issue and prints it.

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_human_expert;
use xdiffusion::task::{self, Task};

/// (human successes, robot-feasible replays) over `seeds`.
fn cell(t: &dyn Task, g: f32, seeds: u64) -> (usize, usize) {
    let gap = Gap::level(g).unwrap();
    let model = Arc::new(PandaModel::embedded());
    let r: Vec<(bool, bool)> = (0..seeds)
        .into_par_iter()
        .map(|s| {
            let rec = run_human_expert(t, &gap, s).unwrap();
            (
                rec.success,
                replay_on_panda(t, model.clone(), &rec).feasible,
            )
        })
        .collect();
    (
        r.iter().filter(|x| x.0).count(),
        r.iter().filter(|x| x.1).count(),
    )
}

fn table(seeds: u64, gaps: &[f32]) -> Vec<(String, f32, usize, usize)> {
    let mut out = Vec::new();
    for t in task::all() {
        for &g in gaps {
            let (h, f) = cell(t.as_ref(), g, seeds);
            println!(
                "{:15} g={g:.2}: human {h}/{seeds}, robot-feasible {f}/{seeds}",
                t.name()
            );
            out.push((t.name().to_string(), g, h, f));
        }
    }
    out
}

#[test]
fn push_plate_human_succeeds_and_its_gap_is_real() {
    let t = task::by_name("push-plate").unwrap();
    let (h0, f0) = cell(t.as_ref(), 0.0, 20);
    let (h1, f1) = cell(t.as_ref(), 1.0, 20);
    println!("push-plate: g=0 human {h0}/20 feasible {f0}/20; g=1 human {h1}/20 feasible {f1}/20");
    assert!(h0 >= 18 && h1 >= 18, "human expert below 90%");
    assert!(f0 >= 16, "feasible share at g = 0 below 80%: {f0}/20");
    assert!(f1 <= 10, "feasible share at g = 1 above 50%: {f1}/20");
}

#[test]
#[ignore = "about 10 minutes: the 100-seed table of issue 4"]
fn human_expert_and_feasibility_table_100_seeds() {
    let rows = table(100, &[0.0, 0.25, 0.5, 0.75, 1.0]);
    for (name, g, h, _) in &rows {
        if [0.0, 0.5, 1.0].contains(g) {
            assert!(*h >= 90, "{name} g={g}: human {h}/100");
        }
    }
}
