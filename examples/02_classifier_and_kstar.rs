//! Lesson 2: the noise-level classifier and k*.
//!
//! Run: `cargo run --release --example 02_classifier_and_kstar`
//!
//! Expected output: at every gap the classifier tells robot from human chunks at k = 0 and
//! falls towards chance (0.5) as k grows; the median k* (the smallest noise step from which a
//! human chunk passes for a robot one, τ = 0.45) is higher at g = 1 than at g = 0. With only 5
//! robot demos the classifier also learns those 5 trajectories, so k* at g = 0 is not ≈ 0 here
//! (the study's claim 5 measures exactly this).

use std::sync::Arc;

use xdiffusion::diffusion::TrainConfig;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, MethodConfig};

fn main() -> anyhow::Result<()> {
    let task = xdiffusion::task::by_name("push-plate")?;
    let model = Arc::new(PandaModel::embedded());
    // The same settings `xdiff kstar` and the study use; fewer draws to keep the lesson short.
    let mut cfg = MethodConfig::new(TrainConfig::quick());
    cfg.kstar.draws = 4;
    for g in [0.0, 1.0] {
        // 1. Data: 5 robot demos (the paper's count) and 30 human demos at gap g.
        let spec = DemoSpec {
            task: "push-plate".into(),
            gap_level: g,
            robot: 5,
            human: 30,
            seed: 0,
            replay: false,
        };
        let (robot, human) = demos(task.as_ref(), model.clone(), &spec, true)?;
        // 2. Train c(k, A^k, s) → P(robot) on noised chunks (balanced batches, k uniform), then
        //    average it over noise draws at every k for each human window and read off k*.
        let (k, _) = method::kstar_for(
            &robot.episodes.iter().collect::<Vec<_>>(),
            &human.episodes.iter().collect::<Vec<_>>(),
            &cfg,
        )?;
        let acc = |i: usize| k.accuracy_by_k.get(i).copied().unwrap_or(f64::NAN);
        println!(
            "g = {g}: held-out accuracy k=0 {:.2}  k=50 {:.2}  k=99 {:.2}",
            acc(0),
            acc(50),
            acc(99)
        );
        for s in &k.by_tau {
            println!(
                "        τ = {:.2}: k* p25 {:?} median {:?} p75 {:?}, never crosses {:.0}%",
                s.tau,
                s.kstar.p25,
                s.kstar.p50,
                s.kstar.p75,
                100.0 * s.never_share
            );
        }
        // 3. In training, a human window then counts only at noise steps k ≥ k*.
        println!(
            "        admitted at k = 25 / 50 / 90: {:.0}% / {:.0}% / {:.0}% of human windows",
            100.0 * k.summary.admitted_by_k[25],
            100.0 * k.summary.admitted_by_k[50],
            100.0 * k.summary.admitted_by_k[90]
        );
    }
    Ok(())
}
