//! Small real gap studies on push-plate, through the same code as `xdiff study`: they can fail.
//!
//! - median k\* rises from g = 0 to g = 1;
//! - the replay-feasible share of the human demos falls from g = 0 to g = 1;
//! - (ignored: minutes) x-diffusion is not worse than robot-only beyond its interval:
//!   `cargo test --release --test study -- --ignored --nocapture study_gap::`.

use std::sync::Arc;

use xdiffusion::diffusion::TrainConfig;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::eval::{FIRST_TEST_SEED, evaluate};
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, Method, MethodConfig};

const TASK: &str = "push-plate";

fn spec(gap: f32, robot: usize, human: usize, replay: bool) -> DemoSpec {
    DemoSpec {
        task: TASK.into(),
        gap_level: gap,
        robot,
        human,
        seed: 0,
        replay,
    }
}

fn data(s: &DemoSpec) -> (xdiffusion::data::Dataset, xdiffusion::data::Dataset) {
    let t = xdiffusion::task::by_name(TASK).unwrap();
    demos(t.as_ref(), Arc::new(PandaModel::embedded()), s, false).unwrap()
}

#[test]
fn median_kstar_rises_from_g0_to_g1() {
    let mut cfg = MethodConfig::new(TrainConfig::quick());
    cfg.classifier.steps = 800;
    cfg.kstar.draws = 4;
    let median = |g: f32| {
        let (r, h) = data(&spec(g, 5, 30, false));
        let (k, _) = method::kstar_for(
            &r.episodes.iter().collect::<Vec<_>>(),
            &h.episodes.iter().collect::<Vec<_>>(),
            &cfg,
        )
        .unwrap();
        let s = &k.summary;
        eprintln!(
            "g = {g}: k* p25 {:?} median {:?} p75 {:?}, never {:.2}",
            s.kstar.p25, s.kstar.p50, s.kstar.p75, s.never_share
        );
        // A sample that never crosses counts as K (it is never admitted).
        let mut v: Vec<f64> = k.kstar.iter().map(|x| x.map_or(100.0, f64::from)).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (m0, m1) = (median(0.0), median(1.0));
    assert!(m1 > m0, "median k* g=0 {m0}, g=1 {m1}");
}

#[test]
fn replay_feasible_share_falls_from_g0_to_g1() {
    let share = |g: f32| {
        let (_, h) = data(&spec(g, 0, 20, true));
        let f: Vec<bool> = h
            .episodes
            .iter()
            .map(|e| e.meta.robot_feasible.unwrap())
            .collect();
        let s = f.iter().filter(|x| **x).count() as f64 / f.len() as f64;
        eprintln!("g = {g}: robot-feasible share {s:.2}");
        s
    };
    let (s0, s1) = (share(0.0), share(1.0));
    assert!(s0 >= 0.8, "g = 0 feasible share {s0}");
    assert!(s1 < s0, "feasible share g=0 {s0}, g=1 {s1}");
}

#[test]
#[ignore = "minutes: cargo test --release --test study -- --ignored --nocapture study_gap::"]
fn x_diffusion_is_not_worse_than_robot_only_beyond_its_interval() {
    let (r, h) = data(&spec(0.5, 5, 100, false));
    let (r, h): (Vec<_>, Vec<_>) = (r.episodes.iter().collect(), h.episodes.iter().collect());
    let cfg = MethodConfig::new(TrainConfig::quick());
    let t = xdiffusion::task::by_name(TASK).unwrap();
    let model = Arc::new(PandaModel::embedded());
    let rate = |m: Method| {
        let (actor, _) = method::train(m, &r, &h, &cfg, None, TASK, 0.5, None, false).unwrap();
        let e = evaluate(t.as_ref(), model.clone(), &actor, 50, FIRST_TEST_SEED, None).unwrap();
        eprintln!("{m}: {:.2} {:?}", e.success_rate, e.ci95);
        e
    };
    let (ro, xd) = (rate(Method::RobotOnly), rate(Method::XDiffusion));
    // "Not worse beyond its interval": x-diffusion's upper bound reaches robot-only's rate.
    assert!(
        xd.ci95[1] >= ro.success_rate,
        "x-diffusion {:.2} {:?} vs robot-only {:.2}",
        xd.success_rate,
        xd.ci95,
        ro.success_rate
    );
}
