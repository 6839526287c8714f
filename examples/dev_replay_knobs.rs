use std::sync::Arc;
use xdiffusion::embodiment::gap::{Gap, Knob};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t =
        xdiffusion::task::by_name(&std::env::args().nth(1).unwrap_or("push-plate".into())).unwrap();
    let g: f32 = std::env::args()
        .nth(2)
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.25);
    let model = Arc::new(PandaModel::embedded());
    for k in [
        Knob::Speed,
        Knob::Grasp,
        Knob::Reach,
        Knob::Style,
        Knob::Observation,
    ] {
        let gap = Gap::knob_level(k, g).unwrap();
        let n = 12;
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
        println!("{k:?}@{g}: human {ok}/{n}, feasible {feas}/{n}, {reasons:?}");
    }
}
