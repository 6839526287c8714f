use xdiffusion::embodiment::gap::Gap;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t = xdiffusion::task::by_name("push-plate").unwrap();
    let gap = Gap::level(1.0).unwrap();
    for s in 0..10u64 {
        let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
        let o = &r.observations;
        let minz = o.iter().map(|x| x.proprio.pos[2]).fold(1.0f32, f32::min);
        println!(
            "seed {s}: {} start {:.3?} end {:.3?} min grasp z {minz:.3} steps {}",
            r.success,
            o[0].keypoints[0],
            o.last().unwrap().keypoints[0],
            o.len()
        );
    }
}
