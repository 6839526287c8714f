//! Lesson 3: train x-diffusion against naive co-training, and judge both by Panda rollouts.
//!
//! Run: `cargo run --release --example 03_xdiffusion_vs_naive` (about 5 minutes on 2 cores)
//!
//! Expected output: the push-plate g = 0.5 cells of the quick study, exactly (same data, seeds
//! and settings): see `results.json` of `cargo run --release -- study --quick`. Naive trains on
//! every human window at every noise step and inherits the human's infeasible pushes;
//! x-diffusion admits a human window only at k ≥ k*, where its mismatch is drowned in noise.

use std::sync::Arc;

use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::{FIRST_TEST_SEED, evaluate};
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, Method};
use xdiffusion::study::config::StudyConfig;

fn main() -> anyhow::Result<()> {
    let study = StudyConfig::quick();
    let task = xdiffusion::task::by_name("push-plate")?;
    let model = Arc::new(PandaModel::embedded());
    // 1. The quick study's data for this cell: 5 robot demos and the human demos at g = 0.5.
    let spec = |robot, human, gap_level| DemoSpec {
        task: "push-plate".into(),
        gap_level,
        robot,
        human,
        seed: 0,
        replay: true,
    };
    let (robot, _) = demos(
        task.as_ref(),
        model.clone(),
        &spec(study.data.robot_demos.primary(), 0, 0.0),
        true,
    )?;
    let (_, human) = demos(
        task.as_ref(),
        model.clone(),
        &spec(0, study.data.human_demos, 0.5),
        true,
    )?;
    let (r, h): (Vec<_>, Vec<_>) = (
        robot.episodes.iter().collect(),
        human.episodes.iter().collect(),
    );
    // 2. One trainer for every method; they differ only in data and per-sample gate.
    let view = xdiffusion::task::by_name("push-plate")?.policy_view();
    let cfg = study.method_config(view, 0)?;
    for m in [Method::Naive, Method::XDiffusion] {
        let (actor, report) = method::train(m, &r, &h, &cfg, None, "push-plate", 0.5, None, true)?;
        if let Some(k) = &report.kstar {
            println!(
                "x-diffusion: median k* {:?}, {:.0}% of human (window, k) pairs admitted",
                k.summary.kstar.p50,
                100.0 * report.human_admitted_share
            );
        }
        // 3. Rollouts on the Panda from test seeds ≥ 100000, batched through the denoiser.
        let e = evaluate(
            task.as_ref(),
            model.clone(),
            &actor,
            study.eval.rollouts,
            FIRST_TEST_SEED,
            None,
        )?;
        println!(
            "{m}: success {:.2} [{:.2}, {:.2}] over {} rollouts",
            e.success_rate, e.ci95[0], e.ci95[1], e.rollouts
        );
    }
    Ok(())
}
