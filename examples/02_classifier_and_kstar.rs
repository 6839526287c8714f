//! Lesson 2: the noise-level classifier and k*.
//!
//! Run: `cargo run --release --example 02_classifier_and_kstar`
//!
//! Expected output, for g = 0 and g = 1 (about 2 minutes of CPU):
//! - At g = 0 the human is the robot's twin, so the classifier is at chance at every k
//!   (held-out accuracy about 0.5), and most human windows are admitted from low noise steps
//!   on (about three quarters by k = 25).
//! - At g = 1 it tells the bodies apart (accuracy about 0.9 at k = 0 and 50, chance at k = 99).
//!   The median k* is in the 90s, and only about a tenth of the windows are admitted below
//!   k = 50.
//! - Each gap prints k* at three thresholds τ; the study uses τ = 0.45. With 30 humans and 4
//!   noise draws the g = 0 median is noisier (about 30) than the study's 0, which claim 5
//!   tests with 40 (quick) or 100 humans and 16 draws.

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
