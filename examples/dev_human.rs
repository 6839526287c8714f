use xdiffusion::embodiment::gap::Gap;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t =
        xdiffusion::task::by_name(&std::env::args().nth(1).unwrap_or("push-plate".into())).unwrap();
    for g in [0.0f32, 0.5, 1.0] {
        let gap = Gap::level(g).unwrap();
        let start = std::time::Instant::now();
        let mut ok = 0;
        let n = 20;
        for s in 0..n {
            let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
            ok += r.success as usize;
            if s < 2 {
                let last = r.observations.last().unwrap();
                println!(
                    "  seed {s}: steps {} success {} kp {:?}",
                    r.observations.len(),
                    r.success,
                    last.keypoints[0]
                );
            }
        }
        println!("g={g}: {ok}/{n} in {:.1}s", start.elapsed().as_secs_f64());
    }
}
