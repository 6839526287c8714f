//! Does the k* classifier lean "human" on anything it has not seen? Trains it on 5 robot + 40
//! human demos at g = 0 and prints the mean P(robot) by k, and the k* distribution, for the
//! training robot and human windows and for fresh robot and human demos (other seeds).
//! `XD_STEPS` sets the classifier's steps (600, as the quick study).
//!
//! Measured on push-plate (after the free-gap width): fresh *robot* demos score P(robot) 0.26–0.30
//! at k = 0 and get median k* 72–75, as high as the humans'. Five robot demos cover a few start
//! states of a wide range, so "robot" is learned as "near those five", whatever the body.
//! `cargo run --release --example dev_clf_bias -- push-plate`
use std::sync::Arc;
use xdiffusion::diffusion::{self, TrainConfig, Window};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::MethodConfig;
use xdiffusion::policy_data::from_episode;
use xdiffusion::xdiff::classifier::Classifier;
use xdiffusion::xdiff::kstar;

fn main() -> anyhow::Result<()> {
    let name = std::env::args().nth(1).unwrap_or("push-plate".into());
    let task = xdiffusion::task::by_name(&name)?;
    let model = Arc::new(PandaModel::embedded());
    let spec = |seed, robot, human| DemoSpec {
        task: name.clone(),
        gap_level: 0.0,
        robot,
        human,
        seed,
        replay: false,
    };
    let (robot, human) = demos(task.as_ref(), model.clone(), &spec(0, 5, 40), false)?;
    let (robot2, human2) = demos(task.as_ref(), model, &spec(7, 10, 10), false)?;
    let mut cfg = MethodConfig::new(TrainConfig::quick());
    cfg.kstar.draws = 4;
    cfg.classifier.steps = std::env::var("XD_STEPS").map_or(600, |v| v.parse().unwrap());
    let tc = &cfg.train;
    let win = |eps: &[xdiffusion::data::Episode]| -> Vec<Window> {
        tc.windows(&eps.iter().map(from_episode).collect::<Vec<_>>())
            .unwrap()
    };
    let (rw, hw) = (win(&robot.episodes), win(&human.episodes));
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
        ("fresh robot", win(&robot2.episodes)),
        ("train human", hw.clone()),
        ("fresh human", win(&human2.episodes)),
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
