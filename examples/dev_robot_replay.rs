//! Dev: replay the robot expert's own recordings on the Panda (a baseline for feasibility).
//! `cargo run --release --example dev_robot_replay serve-egg 10`
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_robot_expert;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let t = xdiffusion::task::by_name(&a[1]).unwrap();
    let n: u64 = a[2].parse().unwrap();
    let model = Arc::new(PandaModel::embedded());
    let (mut ok, mut feas) = (0, 0);
    let mut reasons = std::collections::BTreeMap::new();
    for s in 0..n {
        let r = run_robot_expert(t.as_ref(), model.clone(), s);
        ok += r.success as usize;
        let o = replay_on_panda(t.as_ref(), model.clone(), &r);
        feas += o.feasible as usize;
        if let Some(f) = o.failure {
            *reasons.entry(f.to_string()).or_insert(0) += 1;
        }
    }
    println!("robot expert {ok}/{n}, its own replay feasible {feas}/{n} {reasons:?}");
}
