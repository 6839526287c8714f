//! Expert success rates on their own bodies.

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::rollout::run_robot_expert;
use xdiffusion::task;

#[test]
fn robot_expert_succeeds_on_at_least_95_of_100_seeds_per_task() {
    let model = Arc::new(PandaModel::embedded());
    for t in task::all() {
        let ok: Vec<u64> = (0..100u64)
            .into_par_iter()
            .filter(|s| run_robot_expert(t.as_ref(), model.clone(), *s).success)
            .collect();
        println!("{}: robot expert {}/100", t.name(), ok.len());
        assert!(ok.len() >= 95, "{}: {}/100", t.name(), ok.len());
    }
}
