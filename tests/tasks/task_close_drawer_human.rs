//! Close Drawer, human expert: at g = 0 the human's variant is the robot plan re-expressed
//! (fingertip push from above) and the Panda replays it; with `side_share = 1` the human closes
//! the drawer with a flat hand (horizontal approach axis) and still succeeds.

use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::human::mimic;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{PandaScene, Recording, episode_rng, run_human_expert};
use xdiffusion::task::{HumanPlan, Task, by_name};

fn task() -> Box<dyn Task> {
    by_name("close-drawer").expect("registered")
}

/// Approach-axis z component of the retargeted grasp frame at every step where the drawer
/// front (keypoint 0) moves by more than 1 mm: while the hand pushes it.
fn pushing_axes(rec: &Recording) -> Vec<f32> {
    rec.observations
        .windows(2)
        .filter(|w| {
            let (a, b) = (w[0].keypoints[0], w[1].keypoints[0]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() > 0.001
        })
        .map(|w| (w[1].proprio.rotation() * nalgebra::Vector3::z()).z)
        .collect()
}

#[test]
fn at_g0_the_variant_is_the_mimic_of_the_robot_plan() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..3 {
        let start = t.scene().draw_start(&mut episode_rng(seed, 0));
        let scene = PandaScene::new(t.as_ref(), model.clone(), &start);
        let plan = mimic(&t.robot_plan(&scene.inst, &mut episode_rng(seed, 1)));
        let out = t.human_variant(HumanPlan {
            inst: &scene.inst,
            gap: &Gap::NONE,
            rng: &mut episode_rng(seed, 2),
            plan: plan.clone(),
        });
        assert_eq!(out.len(), plan.len());
        for (a, b) in out.iter().zip(&plan) {
            assert_eq!(a.grasp, b.grasp);
            assert_eq!(a.synergy, b.synergy);
        }
    }
}

#[test]
fn at_g0_the_human_pushes_from_above_and_the_panda_replays_it() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..3 {
        let rec = run_human_expert(t.as_ref(), &Gap::NONE, seed).expect("hand builds");
        assert!(
            rec.success,
            "seed {seed}: the g = 0 human leaves the drawer open"
        );
        let axes = pushing_axes(&rec);
        assert!(
            axes.len() > 3,
            "seed {seed}: drawer moved in {} steps",
            axes.len()
        );
        assert!(axes.iter().all(|z| *z < -0.9), "seed {seed}: axes {axes:?}");
        let o = replay_on_panda(t.as_ref(), model.clone(), &rec);
        assert!(
            o.feasible,
            "seed {seed}: the Panda fails the g = 0 demo: {o:?}"
        );
    }
}

#[test]
fn flat_hand_close_is_horizontal_and_succeeds() {
    let t = task();
    let mut gap = Gap::NONE;
    gap.grasp.side_share = 1.0;
    for seed in 0..3 {
        let rec = run_human_expert(t.as_ref(), &gap, seed).expect("hand builds");
        assert!(
            rec.success,
            "seed {seed}: the flat hand leaves the drawer open"
        );
        let axes = pushing_axes(&rec);
        assert!(
            axes.len() > 3,
            "seed {seed}: drawer moved in {} steps",
            axes.len()
        );
        assert!(
            axes.iter().all(|z| z.abs() < 0.3),
            "seed {seed}: axes {axes:?}"
        );
    }
}

/// The fingertip push ignores the gap's wrist roll: a person keeps the closed tips square to
/// the drawer front whatever the wrist does. Rolled, the closed pinch caught the front on the
/// back-off and dragged the drawer 3 cm open again: with the full 90° roll alone it closed 33
/// of seeds 0–49 (seed 5 among the failures), 50 now; at g = 0.5 44/50 before, 50/50 now
/// (`cargo run --release -p xdiffusion-tools -- expert-tables --tasks close-drawer --robot 0
/// --human 50`).
#[test]
fn the_fingertip_push_is_not_rolled_and_closes_the_drawer() {
    let t = task();
    let mut gap = Gap::NONE;
    gap.grasp.wrist_offset_deg = Gap::FULL.grasp.wrist_offset_deg;
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..3 {
        let start = t.scene().draw_start(&mut episode_rng(seed, 0));
        let scene = PandaScene::new(t.as_ref(), model.clone(), &start);
        let plan = mimic(&t.robot_plan(&scene.inst, &mut episode_rng(seed, 1)));
        let out = t.human_variant(HumanPlan {
            inst: &scene.inst,
            gap: &gap,
            rng: &mut episode_rng(seed, 2),
            plan,
        });
        assert!(
            out.iter().all(|w| !w.rollable),
            "seed {seed}: a rolled push"
        );
    }
    for seed in 0..6 {
        let rec = run_human_expert(t.as_ref(), &gap, seed).expect("hand builds");
        assert!(rec.success, "seed {seed}: the drawer is left open");
    }
}
