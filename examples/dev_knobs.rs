use xdiffusion::embodiment::gap::{Gap, Knob};
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t =
        xdiffusion::task::by_name(&std::env::args().nth(1).unwrap_or("push-plate".into())).unwrap();
    let ks = [
        Knob::Speed,
        Knob::Grasp,
        Knob::Reach,
        Knob::Style,
        Knob::Observation,
    ];
    for i in 0..5 {
        for j in (i + 1)..5 {
            let a = Gap::knob_level(ks[i], 1.0).unwrap();
            let b = Gap::knob_level(ks[j], 1.0).unwrap();
            let mut gap = a;
            match ks[j] {
                Knob::Speed => gap.speed = b.speed,
                Knob::Grasp => gap.grasp = b.grasp,
                Knob::Reach => gap.reach = b.reach,
                Knob::Style => gap.style = b.style,
                Knob::Observation => gap.observation = b.observation,
            }
            let fails: Vec<u64> = (0..12)
                .filter(|s| !run_human_expert(t.as_ref(), &gap, *s).unwrap().success)
                .collect();
            println!("{:?}+{:?}: fails {fails:?}", ks[i], ks[j]);
        }
    }
}
