use xdiffusion::embodiment::gap::Gap;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t = xdiffusion::task::by_name("push-plate").unwrap();
    let mut gap = Gap::NONE;
    gap.grasp.side_share = 1.0;
    let mut ok = 0;
    for s in 0..10 {
        let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
        ok += r.success as usize;
        let o = &r.observations;
        println!(
            "seed {s}: success {} steps {} start plate {:?} end plate {:?}",
            r.success,
            o.len(),
            o[0].keypoints[0],
            o.last().unwrap().keypoints[0]
        );
        if s == 0 {
            for (k, ob) in o.iter().enumerate().step_by(5) {
                println!(
                    "   t{k} grasp {:?} w {:.3} wrist {:?}",
                    ob.proprio.pos, ob.proprio.width, r.body_keypoints[k][0]
                );
            }
        }
    }
    println!("{ok}/10");
}
