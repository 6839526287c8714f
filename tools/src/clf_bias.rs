//! Does the k* classifier lean "human" on anything it has not seen? Trains it on the task's
//! robot and human demos at g = 0 and prints the mean P(robot) by k, and the k* distribution,
//! for the training robot and human windows and for fresh robot and human demos (other seeds).
//!
//! Measured on push-plate (after the free-gap width): fresh *robot* demos score P(robot)
//! 0.26–0.30 at k = 0 and get median k* 72–75, as high as the humans'. Five robot demos cover
//! a few start states of a wide range, so "robot" is learned as "near those five", whatever
//! the body.
//!
//! `cargo run --release -p xdiffusion-tools -- clf-bias push-plate`
//! `cargo run --release -p xdiffusion-tools -- clf-bias push-plate --set classifier.steps=2000`

use crate::g0_probe::probe_config;
use anyhow::Result;
use std::sync::Arc;
use xdiffusion::diffusion::{self, Window};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::policy_data::from_episode;
use xdiffusion::xdiff::classifier::Classifier;
use xdiffusion::xdiff::kstar;

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    #[arg(default_value = "push-plate")]
    task: String,
    /// Override the method settings (`MethodConfig` of the quick profile, with
    /// `kstar.draws=4` and `classifier.steps=600`): KEY is a dotted path into its JSON form
    /// (e.g. `classifier.steps`), VALUE is JSON or a bare string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

pub fn run(a: Args) -> Result<()> {
    let task = xdiffusion::task::by_name(&a.task)?;
    let model = Arc::new(PandaModel::embedded());
    let spec = |seed, robot, human| DemoSpec {
        task: a.task.clone(),
        gap_level: 0.0,
        robot,
        human,
        seed,
        replay: false,
    };
    // Checked before the demos are generated: a typo fails at once.
    let cfg = probe_config(&a.sets)?;
    let (robot, human) = demos(task.as_ref(), model.clone(), &spec(0, 5, 40), false)?;
    let (robot2, human2) = demos(task.as_ref(), model, &spec(7, 10, 10), false)?;
    let tc = &cfg.train;
    let win = |eps: &[xdiffusion::data::Episode]| -> Result<Vec<Window>> {
        Ok(tc.windows(&eps.iter().map(from_episode).collect::<Vec<_>>())?)
    };
    let (rw, hw) = (win(&robot.episodes)?, win(&human.episodes)?);
    let all: Vec<Window> = rw.iter().chain(&hw).cloned().collect();
    let norm = tc.fit_normalizer(&all)?;
    let schedule = diffusion::NoiseSchedule::new(tc.schedule, diffusion::K)?;
    let (clf, rep) = Classifier::train(&cfg.classifier, &all, &norm, &schedule)?;
    println!(
        "selected step {:?}, held-out BCE {:.3?}",
        rep.selected_step, rep.heldout_bce
    );
    for (label, w) in [
        ("train robot", rw.clone()),
        ("fresh robot", win(&robot2.episodes)?),
        ("train human", hw.clone()),
        ("fresh human", win(&human2.episodes)?),
    ] {
        let c = kstar::curves(&clf, &w, &norm, &schedule, &cfg.kstar)?;
        let mean = |k: usize| c.iter().map(|v| v[k]).sum::<f32>() / c.len() as f32;
        let ks = kstar::kstars(&c, cfg.kstar.tau());
        let s = kstar::summarize(&ks, cfg.kstar.tau(), diffusion::K);
        println!(
            "{label:12} mean P(robot) k=0 {:.2} 10 {:.2} 25 {:.2} 50 {:.2} 75 {:.2} 90 {:.2} 99 {:.2} | k* p50 {:?} never {:.0}%",
            mean(0),
            mean(10),
            mean(25),
            mean(50),
            mean(75),
            mean(90),
            mean(99),
            s.kstar.p50,
            100.0 * s.never_share
        );
    }
    Ok(())
}
