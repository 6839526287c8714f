//! Robot and human demo of one seed at g = 0, side by side: what could give the body away?
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = xdiffusion::task::by_name(&args[1]).unwrap();
    let seed: u64 = args.get(2).map(|v| v.parse().unwrap()).unwrap_or(0);
    let r = run_robot_expert(task.as_ref(), Arc::new(PandaModel::embedded()), seed);
    let h = run_human_expert(task.as_ref(), &Gap::level(0.0).unwrap(), seed).unwrap();
    println!(
        "robot {} steps, human {} steps",
        r.observations.len(),
        h.observations.len()
    );
    let n = r.observations.len().max(h.observations.len());
    for t in (0..n).step_by(4) {
        let f = |rec: &xdiffusion::rollout::Recording| {
            rec.observations.get(t).map(|o| {
                let v = o.proprio.to_vec();
                format!("{:.3?}", &v[..])
            })
        };
        println!("t={t:3} R {:?}\n      H {:?}", f(&r), f(&h));
    }
}
