//! The g = 0 human is the robot's twin: the same seed, performed by the hand, gives the same
//! grasp-point path, timing and gripper widths to within the hand's tracking error.
//!
//! Budgets (per task, seeds 0–3): mean grasp-point distance ≤ 5 mm and its p95 ≤ 15 mm,
//! gripper-width RMS difference ≤ 3 mm, episode lengths within 1 step. Mug-on-rack misses the
//! width budget for a reason on the robot's side: sliding onto the peg levers the Panda's jaw
//! open by up to 2 cm for about a second, where the hand's pinch holds; its width is held to
//! the figure measured when this test was written instead (see `docs/experiments/instrument.md`, "Twin figures").

use rayon::prelude::*;
use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::twin::{TwinReport, compare};
use xdiffusion::rollout::{run_human_expert, run_robot_expert};

fn pairs(task: &str, seeds: std::ops::Range<u64>) -> Vec<(u64, TwinReport, bool, bool)> {
    let t = xdiffusion::task::by_name(task).unwrap();
    let model = Arc::new(PandaModel::embedded());
    seeds
        .into_par_iter()
        .map(|s| {
            let r = run_robot_expert(t.as_ref(), model.clone(), s);
            let h = run_human_expert(t.as_ref(), &Gap::NONE, s).unwrap();
            (s, compare(&r, &h), r.success, h.success)
        })
        .collect()
}

fn check(task: &str, width_budget_mm: f64) {
    for (s, c, rs, hs) in pairs(task, 0..4) {
        eprintln!("{task} seed {s}: {c:?}, success robot {rs} human {hs}");
        assert!(
            c.mean_mm <= 5.0,
            "{task} seed {s}: mean {:.1} mm",
            c.mean_mm
        );
        assert!(c.p95_mm <= 15.0, "{task} seed {s}: p95 {:.1} mm", c.p95_mm);
        assert!(
            c.width_rms_mm <= width_budget_mm,
            "{task} seed {s}: width RMS {:.1} mm",
            c.width_rms_mm
        );
        assert!(c.length_gap() <= 1, "{task} seed {s}: steps {:?}", c.steps);
    }
}

#[test]
fn close_drawer_at_gap_zero_is_the_robots_twin() {
    check("close-drawer", 3.0);
}

#[test]
fn serve_egg_at_gap_zero_is_the_robots_twin() {
    check("serve-egg", 3.0);
}

#[test]
fn push_plate_at_gap_zero_is_the_robots_twin() {
    check("push-plate", 3.0);
}

#[test]
fn bottle_upright_at_gap_zero_is_the_robots_twin() {
    check("bottle-upright", 3.0);
}

#[test]
fn mug_on_rack_at_gap_zero_is_the_robots_twin_but_for_the_levered_jaw() {
    // Measured 3.8–6.8 mm on seeds 0–3 (path and length within budget).
    check("mug-on-rack", 7.5);
}

#[test]
fn the_twin_report_measures_what_it_says() {
    // A recording against itself is exact; a copy moved 1 cm and 2 mm wider reads so.
    let t = xdiffusion::task::by_name("push-plate").unwrap();
    let r = run_robot_expert(t.as_ref(), Arc::new(PandaModel::embedded()), 0);
    let same = compare(&r, &r);
    assert_eq!(
        (same.mean_mm, same.p95_mm, same.width_rms_mm),
        (0.0, 0.0, 0.0)
    );
    let mut moved = r.clone();
    for o in &mut moved.observations {
        o.proprio.pos[0] += 0.01;
        o.proprio.width += 0.002;
    }
    moved
        .observations
        .push(moved.observations.last().unwrap().clone());
    let c = compare(&r, &moved);
    assert!(
        (c.mean_mm - 10.0).abs() < 1e-3 && (c.p95_mm - 10.0).abs() < 1e-3,
        "{c:?}"
    );
    assert!((c.width_rms_mm - 2.0).abs() < 0.1, "{c:?}");
    assert_eq!(c.length_gap(), 1);
}

/// 40 robot and 40 human demos at g = 0 (the same coverage of the start range): the
/// cross-fitted classifier cannot tell the held-out windows apart at k = 0.
fn equal_coverage(task: &str) -> f64 {
    use xdiffusion::diffusion::TrainConfig;
    use xdiffusion::generate::{DemoSpec, demos};
    use xdiffusion::method::{MethodConfig, kstar_for};
    let t = xdiffusion::task::by_name(task).unwrap();
    let spec = DemoSpec {
        task: task.into(),
        gap_level: 0.0,
        robot: 40,
        human: 40,
        seed: 0,
        replay: false,
    };
    let (robot, human) = demos(t.as_ref(), Arc::new(PandaModel::embedded()), &spec, false).unwrap();
    let cfg = MethodConfig::new(TrainConfig::quick());
    let (r, _) = kstar_for(
        &robot.episodes.iter().collect::<Vec<_>>(),
        &human.episodes.iter().collect::<Vec<_>>(),
        &cfg,
    )
    .unwrap();
    let acc0 = r.accuracy_by_k[0];
    eprintln!(
        "{task}: held-out accuracy at k = 0 {acc0:.3}, human k* {:?}, null {:?}, failed {}",
        r.summary.kstar, r.robot_null.kstar, r.classifier.failed
    );
    assert!(
        !r.classifier.failed,
        "{task}: {:?}",
        r.classifier.fit_accuracy
    );
    acc0
}

#[test]
fn with_equal_coverage_at_gap_zero_the_classifier_is_at_chance() {
    let acc0 = equal_coverage("push-plate");
    assert!(
        acc0 <= 0.6,
        "push-plate: held-out accuracy at k = 0 is {acc0:.3}"
    );
}

/// The same on every task (`cargo test --release --test tasks -- --ignored task_twin::`, ≈ 10 min).
#[test]
#[ignore]
fn with_equal_coverage_at_gap_zero_the_classifier_is_at_chance_on_every_task() {
    for task in xdiffusion::task::NAMES {
        let acc0 = equal_coverage(task);
        assert!(
            acc0 <= 0.6,
            "{task}: held-out accuracy at k = 0 is {acc0:.3}"
        );
    }
}
