//! Which part of the unified representation gives the body away at g = 0? Trains the k*
//! classifier on the task's demos at g = 0 with one part of the proprio (and the action)
//! blanked in both bodies, and prints the held-out accuracy by k and the k* distribution.
//!
//! `cargo run --release -p xdiffusion-tools -- g0-probe push-plate`
//! `cargo run --release -p xdiffusion-tools -- g0-probe serve-egg --set classifier.steps=1200`

use anyhow::Result;
use std::sync::Arc;
use xdiffusion::data::Episode;
use xdiffusion::diffusion::TrainConfig;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, MethodConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    #[arg(default_value = "push-plate")]
    task: String,
    /// Robot demos (seeds from 0).
    #[arg(long, default_value_t = 5)]
    robot: usize,
    /// Human demos at g = 0.
    #[arg(long, default_value_t = 40)]
    human: usize,
    /// Override the method settings (`MethodConfig` of the quick profile, with
    /// `kstar.draws=4` and `classifier.steps=600`): KEY is a dotted path into its JSON form
    /// (e.g. `classifier.steps`, `kstar.draws`, `train.horizons.t_o`), VALUE is JSON or a bare
    /// string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

/// The probes' method settings: the quick profile, 4 draws, 600 classifier steps, then `sets`.
pub fn probe_config(sets: &[String]) -> Result<MethodConfig> {
    let mut cfg = MethodConfig::new(TrainConfig::quick());
    cfg.kstar.draws = 4;
    cfg.classifier.steps = 600;
    Ok(xdiffusion::overrides::apply(&cfg, sets)?)
}

fn blank(eps: &mut [Episode], dims: &[usize], keypoints: bool) {
    for e in eps {
        for s in &mut e.steps {
            if keypoints {
                s.keypoints.iter_mut().for_each(|k| *k = [0.0; 3]);
            }
            for &d in dims {
                s.proprio[d] = 0.0;
                s.action[d] = 0.0;
            }
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let task = xdiffusion::task::by_name(&a.task)?;
    let model = Arc::new(PandaModel::embedded());
    let spec = DemoSpec {
        task: a.task.clone(),
        gap_level: 0.0,
        robot: a.robot,
        human: a.human,
        seed: 0,
        replay: false,
    };
    // Checked before the demos are generated: a typo fails at once.
    let cfg = probe_config(&a.sets)?;
    let (robot, human) = demos(task.as_ref(), model, &spec, false)?;
    for (label, dims, kp) in [
        ("as is", vec![], false),
        ("width blanked", vec![9], false),
        ("keypoints blanked", vec![], true),
        ("width+keypoints", vec![9], true),
        ("width+rot6+keypoints", vec![3, 4, 5, 6, 7, 8, 9], true),
    ] {
        let (mut r, mut h) = (robot.episodes.clone(), human.episodes.clone());
        blank(&mut r, &dims, kp);
        blank(&mut h, &dims, kp);
        let (k, _) = method::kstar_for(
            &r.iter().collect::<Vec<_>>(),
            &h.iter().collect::<Vec<_>>(),
            &cfg,
        )?;
        let acc = |i: usize| k.accuracy_by_k[i];
        println!(
            "{label:20} acc k=0 {:.2} k=10 {:.2} k=25 {:.2} k=50 {:.2} k=75 {:.2} | k* p25 {:?} p50 {:?} p75 {:?} never {:.0}%",
            acc(0),
            acc(10),
            acc(25),
            acc(50),
            acc(75),
            k.summary.kstar.p25,
            k.summary.kstar.p50,
            k.summary.kstar.p75,
            100.0 * k.summary.never_share
        );
    }
    Ok(())
}
