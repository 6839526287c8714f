//! Which part of the unified representation gives the body away at g = 0? Trains the k*
//! classifier on the task's demos at g = 0 with one part of the proprio (and the action)
//! blanked in both bodies, and prints the held-out accuracy by k and the k* distribution.
//!
//! `cargo run --release -p xdiffusion-tools -- g0-probe push-plate`
//! `cargo run --release -p xdiffusion-tools -- g0-probe close-drawer --seed 44 --only rot6`

use anyhow::Result;
use std::sync::Arc;
use xdiffusion::data::Episode;
use xdiffusion::diffusion::Profile;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, MethodConfig};
use xdiffusion::task::Task;

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    #[arg(default_value = "push-plate")]
    task: String,
    /// Data seed of the demos, as `xdiff kstar --seed` (choose settings on one no study uses,
    /// such as 44 or 49).
    #[arg(long, default_value_t = 49)]
    seed: u64,
    /// Only the probes whose label contains this text (e.g. `rot6`).
    #[arg(long)]
    only: Option<String>,
    /// Robot demos.
    #[arg(long, default_value_t = 5)]
    robot: usize,
    /// Human demos at g = 0.
    #[arg(long, default_value_t = 100)]
    human: usize,
    /// Override the method settings (`xdiff kstar`'s `MethodConfig`): KEY is a dotted path
    /// into its JSON form (e.g. `classifier.steps`, `kstar.draws`, `train.horizons.t_o`),
    /// VALUE is JSON or a bare string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

/// The probes' method settings: exactly `xdiff kstar`'s (the quick profile with the task's
/// policy view), then `sets`.
fn probe_config(task: &dyn Task, seed: u64, sets: &[String]) -> Result<MethodConfig> {
    Ok(MethodConfig::resolve(
        Profile::Quick,
        task.policy_view(),
        seed,
        None,
        sets,
    )?)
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
        seed: a.seed,
        replay: false,
    };
    // Checked before the demos are generated: a typo fails at once.
    let cfg = probe_config(task.as_ref(), a.seed, &a.sets)?;
    let (robot, human) = demos(task.as_ref(), model, &spec, false)?;
    for (label, dims, kp) in [
        ("as is", vec![], false),
        ("width blanked", vec![9], false),
        ("rot6 blanked", vec![3, 4, 5, 6, 7, 8], false),
        ("keypoints blanked", vec![], true),
        ("width+keypoints", vec![9], true),
        ("width+rot6+keypoints", vec![3, 4, 5, 6, 7, 8, 9], true),
    ] {
        if a.only.as_ref().is_some_and(|o| !label.contains(o.as_str())) {
            continue;
        }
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
