use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t =
        xdiffusion::task::by_name(&std::env::args().nth(1).unwrap_or("push-plate".into())).unwrap();
    let model = Arc::new(PandaModel::embedded());
    for g in [0.0f32, 0.25, 0.5, 0.75, 1.0] {
        let gap = Gap::level(g).unwrap();
        let n = 20;
        let (mut ok, mut feas) = (0, 0);
        let mut reasons = std::collections::BTreeMap::new();
        for s in 0..n {
            let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
            ok += r.success as usize;
            let o = replay_on_panda(t.as_ref(), model.clone(), &r);
            feas += o.feasible as usize;
            if let Some(f) = o.failure {
                *reasons.entry(f.to_string()).or_insert(0) += 1;
            }
        }
        println!("g={g}: human {ok}/{n}, robot-feasible {feas}/{n}, failures {reasons:?}");
    }
}
