//! The coverage probe: does the k* classifier lean "human" on robot demos it has not seen?
//!
//! Fresh robot demos from other seeds are labelled human and go through `method::kstar_for`,
//! the exact pipeline of `xdiff kstar`, beside the task's robot demos. No body differs, so their
//! k* should match the robot null's. A higher median is coverage bias: the classifier has
//! learnt where the few robot demos started, not how the robot moves.
//!
//! `cargo run --release -p xdiffusion-tools -- clf-bias close-drawer --seed 49`
//! `cargo run --release -p xdiffusion-tools -- clf-bias close-drawer --set classifier.shift_m=0`

use anyhow::{Result, ensure};
use std::sync::Arc;
use xdiffusion::data::Embodiment;
use xdiffusion::diffusion::Profile;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, MethodConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    #[arg(default_value = "push-plate")]
    task: String,
    /// Data seed of the robot demos (choose settings on one no study uses, such as 49).
    #[arg(long, default_value_t = 49)]
    seed: u64,
    /// Data seed of the fresh robot demos; must differ from `--seed`.
    #[arg(long, default_value_t = 48)]
    fresh_seed: u64,
    /// Robot demos the classifier trains on, as `xdiff kstar --robot-demos`.
    #[arg(long, default_value_t = 5)]
    robot: usize,
    /// Fresh robot demos, labelled human, in place of `xdiff kstar --human-demos`.
    #[arg(long, default_value_t = 100)]
    fresh: usize,
    /// Override the method settings of the quick profile, as `xdiff kstar --set`. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

pub fn run(a: Args) -> Result<()> {
    ensure!(
        a.fresh_seed != a.seed,
        "--fresh-seed: must differ from --seed"
    );
    let task = xdiffusion::task::by_name(&a.task)?;
    // Checked before the demos are generated: a typo fails at once.
    let cfg = MethodConfig::resolve(Profile::Quick, task.policy_view(), a.seed, None, &a.sets)?;
    let model = Arc::new(PandaModel::embedded());
    let robot_demos = |seed, robot| DemoSpec {
        task: a.task.clone(),
        gap_level: 0.0,
        robot,
        human: 0,
        seed,
        replay: false,
    };
    let (robot, _) = demos(
        task.as_ref(),
        model.clone(),
        &robot_demos(a.seed, a.robot),
        false,
    )?;
    let (mut fresh, _) = demos(
        task.as_ref(),
        model,
        &robot_demos(a.fresh_seed, a.fresh),
        false,
    )?;
    for ep in &mut fresh.episodes {
        ep.meta.embodiment = Embodiment::Human;
    }
    let (k, _) = method::kstar_for(
        &robot.episodes.iter().collect::<Vec<_>>(),
        &fresh.episodes.iter().collect::<Vec<_>>(),
        &cfg,
    )?;
    let q = |s: &xdiffusion::xdiff::kstar::KstarSummary| {
        format!(
            "p25 {:?} p50 {:?} p75 {:?} never {:.0} %",
            s.kstar.p25,
            s.kstar.p50,
            s.kstar.p75,
            100.0 * s.never_share
        )
    };
    println!(
        "{} seed {} ({} robot + {} fresh robot demos of seed {}, classifier.shift_m {}):",
        a.task, a.seed, a.robot, a.fresh, a.fresh_seed, cfg.classifier.shift_m
    );
    println!("  fresh robot k*  {}", q(&k.summary));
    println!("  robot null k*   {}", q(&k.robot_null));
    println!(
        "  held-out balanced accuracy k=0 {:.2}, failed {}",
        k.accuracy_by_k[0], k.classifier.failed
    );
    Ok(())
}
