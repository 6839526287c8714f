//! Which part of the unified representation gives the body away at g = 0? Trains the k*
//! classifier on push-plate (or the task given) at g = 0 with one part of the proprio
//! blanked in both bodies, and prints the held-out accuracy and median k*.
//! `cargo run --release --example dev_g0_probe -- push-plate`
use std::sync::Arc;
use xdiffusion::data::Episode;
use xdiffusion::diffusion::TrainConfig;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, MethodConfig};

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

fn main() -> anyhow::Result<()> {
    let name = std::env::args().nth(1).unwrap_or("push-plate".into());
    let task = xdiffusion::task::by_name(&name)?;
    let model = Arc::new(PandaModel::embedded());
    let spec = DemoSpec {
        task: name.clone(),
        gap_level: 0.0,
        robot: 5,
        human: 40,
        seed: 0,
        replay: false,
    };
    let (robot, human) = demos(task.as_ref(), model, &spec, false)?;
    let mut cfg = MethodConfig::new(TrainConfig::quick());
    cfg.kstar.draws = 4;
    cfg.classifier.steps = 600;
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
        let a = |i: usize| k.accuracy_by_k[i];
        println!(
            "{label:20} acc k=0 {:.2} k=10 {:.2} k=25 {:.2} k=50 {:.2} k=75 {:.2} | k* p25 {:?} p50 {:?} p75 {:?} never {:.0}%",
            a(0),
            a(10),
            a(25),
            a(50),
            a(75),
            k.summary.kstar.p25,
            k.summary.kstar.p50,
            k.summary.kstar.p75,
            100.0 * k.summary.never_share
        );
    }
    Ok(())
}
