use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::run_human_expert;
fn main() {
    let t = xdiffusion::task::by_name("push-plate").unwrap();
    let model = Arc::new(PandaModel::embedded());
    for ratio in [1.0f32, 3.0] {
        let mut gap = Gap::NONE;
        gap.speed.ratio = ratio;
        for s in 0..3 {
            let r = run_human_expert(t.as_ref(), &gap, s).unwrap();
            let peak_h = r
                .observations
                .windows(2)
                .map(|w| (w[1].proprio.position() - w[0].proprio.position()).norm() * 10.0)
                .fold(0.0f32, f32::max);
            let o = replay_on_panda(t.as_ref(), model.clone(), &r);
            println!(
                "ratio {ratio} seed {s}: human peak {peak_h:.3} m/s, panda peak {:.3} m/s, ratio {:.2}, feasible {}",
                o.peak_tcp_speed,
                peak_h as f64 / o.peak_tcp_speed,
                o.feasible
            );
        }
    }
}
