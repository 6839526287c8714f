//! Dev: one human demo of mug-on-rack or bottle-upright, step by step: the grasp point, the
//! retargeted width and the task keypoints, to see where a demo fails in the hand's own body.
//! `cargo run --release --example dev_mug_human -- mug-on-rack 0.0 3 [every]`
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::rollout::run_human_expert;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    // SCENE=<file>: an edited copy of the task's scene file.
    let t = xdiffusion::task::by_name_or_file(&a[1], std::env::var("SCENE").ok().as_deref())
        .expect("task and scene");
    let g: f32 = a[2].parse().expect("gap");
    // "a..b": only the success count over those seeds.
    if let Some((lo, hi)) = a[3].split_once("..") {
        let (lo, hi): (u64, u64) = (lo.parse().expect("seed"), hi.parse().expect("seed"));
        let gap = Gap::level(g).expect("gap");
        let fails: Vec<u64> = (lo..hi)
            .filter(|s| {
                !run_human_expert(t.as_ref(), &gap, *s)
                    .expect("hand")
                    .success
            })
            .collect();
        println!(
            "{}/{} (failed {fails:?})",
            hi - lo - fails.len() as u64,
            hi - lo
        );
        return;
    }
    let seed: u64 = a[3].parse().expect("seed");
    let every: usize = a.get(4).map_or(5, |s| s.parse().expect("every"));
    let r = run_human_expert(t.as_ref(), &Gap::level(g).expect("gap"), seed).expect("hand");
    for (k, o) in r.observations.iter().enumerate().step_by(every) {
        let p = o.proprio.position();
        let kp: Vec<String> = o
            .keypoints
            .iter()
            .map(|q| format!("[{:.0},{:.0},{:.0}]", q[0] * 1e3, q[1] * 1e3, q[2] * 1e3))
            .collect();
        println!(
            "t{:.1} grasp[{:.0},{:.0},{:.0}] w{:.1} kp {}",
            k as f64 / 10.0,
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            o.proprio.width * 1e3,
            kp.join(" ")
        );
    }
    println!("success {}", r.success);
}
