//! Figures of the close-drawer and serve-egg robot experts beyond the 100-seed gate of
//! `task_experts.rs`: success over more seeds, and how hard the plans push the controller.
//! Ignored by default (about a minute per 100 seeds and task on 2 cores); run with
//! `cargo test --release --test tasks -- --ignored --nocapture task_expert_stats::`
//! (`XD_SEEDS` sets the number of seeds, 300 by default).

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{CartesianTarget, PandaModel};
use xdiffusion::expert::Script;
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};
use xdiffusion::task::{self, Task};

struct Episode {
    success: bool,
    steps: usize,
    velocity_limited: usize,
    max_pos_error: f64,
    seconds: f64,
}

/// The robot expert's episode for `seed`, as `rollout::run_robot_expert` runs it, with the
/// controller's flags kept.
fn episode(t: &dyn Task, model: Arc<PandaModel>, seed: u64) -> Episode {
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    let mut s = PandaScene::new(t, model, &start);
    let plan = t.robot_plan(&s.inst, &mut episode_rng(seed, 1));
    let script = Script::new(s.panda.tcp_pose(&s.sim), s.panda.width(&s.sim), &plan);
    let max_steps = (t.scene().max_seconds * CONTROL_HZ) as usize;
    let mut e = Episode {
        success: false,
        steps: 0,
        velocity_limited: 0,
        max_pos_error: 0.0,
        seconds: script.duration(),
    };
    for (tcp, width) in script.targets(CONTROL_HZ).into_iter().take(max_steps) {
        let f = s.act(CartesianTarget { tcp, width });
        e.steps += 1;
        e.velocity_limited += f.velocity_limited as usize;
        e.max_pos_error = e.max_pos_error.max(f.max_pos_error);
    }
    e.success = t.success(&s.sim, &s.inst);
    e
}

#[test]
#[ignore = "about a minute per 100 seeds and task; run for the report"]
fn robot_expert_figures_over_many_seeds() {
    let n: u64 = std::env::var("XD_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let model = Arc::new(PandaModel::embedded());
    for name in ["close-drawer", "serve-egg"] {
        let t = task::by_name(name).expect("registered");
        let eps: Vec<Episode> = (0..n)
            .into_par_iter()
            .map(|s| episode(t.as_ref(), model.clone(), s))
            .collect();
        let ok = eps.iter().filter(|e| e.success).count();
        let steps: usize = eps.iter().map(|e| e.steps).sum();
        let vl: usize = eps.iter().map(|e| e.velocity_limited).sum();
        let err = eps.iter().map(|e| e.max_pos_error).fold(0.0, f64::max);
        let secs = eps.iter().map(|e| e.seconds).sum::<f64>() / n as f64;
        println!(
            "{name}: {ok}/{n} successes; velocity-limited control steps {:.1}%; \
             max TCP tracking error {:.1} mm; mean script {secs:.1} s",
            100.0 * vl as f64 / steps as f64,
            err * 1e3
        );
        assert!(ok as f64 >= 0.95 * n as f64, "{name}: {ok}/{n}");
    }
}
