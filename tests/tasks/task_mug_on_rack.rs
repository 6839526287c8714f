//! Mug On Rack: the success test can fail, and the start is physically clean.

use crate::scene_edits::assert_edit_rejected;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{CartesianTarget, PandaModel};
use xdiffusion::expert::Script;
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};
use xdiffusion::sim::groups;
use xdiffusion::task::mug_on_rack::MugOnRack;
use xdiffusion::task::scene::{Scene, iso, to_pose};
use xdiffusion::task::{self, HumanPlan, Task, support};

fn task() -> MugOnRack {
    let text = task::embedded_scene("mug-on-rack").expect("embedded");
    MugOnRack::new(
        Scene::from_toml(text, "mug-on-rack.toml").expect("valid"),
        "t",
    )
    .expect("ok")
}

fn scene(t: &MugOnRack, seed: u64) -> PandaScene {
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    PandaScene::new(t, Arc::new(PandaModel::embedded()), &start)
}

fn settle(s: &mut PandaScene, seconds: f64) {
    let hold = CartesianTarget {
        tcp: s.panda.tcp_pose(&s.sim),
        width: s.panda.width(&s.sim),
    };
    for _ in 0..(seconds * CONTROL_HZ) as usize {
        s.act(hold);
    }
}

#[test]
fn the_start_is_not_a_success_and_the_mug_touches_only_the_table() {
    let t = task();
    for seed in 0..5 {
        let mut s = scene(&t, seed);
        settle(&mut s, 0.5);
        assert!(
            !support::touches_embodiment(&s.sim, &s.inst, "mug"),
            "seed {seed}"
        );
        assert!(
            !support::touches_object(&s.sim, &s.inst, "mug", "rack"),
            "seed {seed}"
        );
        assert!(support::touches_group(
            &s.sim,
            &s.inst,
            "mug",
            groups::TABLE
        ));
        assert!(!t.handle_on_peg(&s.sim, &s.inst), "seed {seed}");
        assert!(!t.success(&s.sim, &s.inst), "seed {seed}: the start passed");
    }
}

#[test]
fn the_handle_test_needs_the_peg_inside_the_hole() {
    let t = task();
    let mut s = scene(&t, 0);
    let rack = iso(&s.inst.start.objects["rack"]);
    // The mug posed with its hole centre on the peg axis, 5 cm from the post face, and
    // then shifted sideways by 2 cm (beside the peg) and 3 cm beyond the tip.
    let hole = nalgebra::Vector3::new(0.0, 0.043, 0.048);
    let on_peg = |dx: f64, dy: f64| {
        let c = rack * nalgebra::Point3::new(-0.062 + dx, dy, 0.2);
        let origin = c.coords - hole;
        xdiffusion::task::scene::PoseSpec {
            pos: origin.into(),
            rpy: [0.0, 0.0, 0.0],
        }
    };
    let b = s.inst.body("mug");
    for (what, dx, dy, want) in [
        ("centred", 0.0, 0.0, true),
        ("beside the peg", 0.0, -0.02, false),
        ("beyond the tip", -0.09, 0.0, false),
    ] {
        s.sim.world.bodies[b].set_position(to_pose(&on_peg(dx, dy)), true);
        assert_eq!(t.handle_on_peg(&s.sim, &s.inst), want, "{what}");
    }
}

#[test]
fn a_mug_hung_but_still_held_is_not_a_success() {
    let t = task();
    let mut s = scene(&t, 0);
    let plan = t.robot_plan(&s.inst, &mut episode_rng(0, 1));
    // The release-and-retreat phase is the last three waypoints.
    let held = &plan[..plan.len() - 3];
    let script = Script::new(s.panda.tcp_pose(&s.sim), s.panda.width(&s.sim), held);
    for (tcp, width) in script.targets(CONTROL_HZ) {
        s.act(CartesianTarget { tcp, width });
    }
    assert!(
        t.handle_on_peg(&s.sim, &s.inst),
        "the handle should be on the peg"
    );
    assert!(support::touches_embodiment(&s.sim, &s.inst, "mug"));
    assert!(!t.success(&s.sim, &s.inst), "a held mug passed");
}

#[test]
fn a_mug_set_down_beside_the_rack_is_not_a_success() {
    let t = task();
    let mut s = scene(&t, 0);
    let rack = iso(&s.inst.start.objects["rack"]);
    let below = rack * nalgebra::Point3::new(-0.062, -0.12, 0.0);
    let b = s.inst.body("mug");
    let pose = xdiffusion::task::scene::PoseSpec {
        pos: [below.x, below.y, 0.0],
        rpy: [0.0, 0.0, 0.0],
    };
    s.sim.world.bodies[b].set_position(to_pose(&pose), true);
    settle(&mut s, 0.5);
    assert!(support::touches_group(
        &s.sim,
        &s.inst,
        "mug",
        groups::TABLE
    ));
    assert!(!t.success(&s.sim, &s.inst), "a mug on the table passed");
}

#[test]
fn no_start_of_100_seeds_overlaps_the_robot_or_the_rack() {
    let t = task();
    for seed in 0..100 {
        let mut s = scene(&t, seed);
        s.sim.step();
        assert!(
            !support::touches_embodiment(&s.sim, &s.inst, "mug"),
            "seed {seed}"
        );
        assert!(
            !support::touches_embodiment(&s.sim, &s.inst, "rack"),
            "seed {seed}"
        );
        assert!(
            !support::touches_object(&s.sim, &s.inst, "mug", "rack"),
            "seed {seed}"
        );
    }
}

/// At g = 0 the human does what the robot does, so its demos replay on the Panda: the pinned
/// floor of issue 4's "≥ 80 % robot-feasible at g = 0", on a few seeds (the 20-seed figure is
/// from `cargo run --release -p xdiffusion-tools -- expert-tables --tasks mug-on-rack`).
#[test]
fn human_demos_at_gap_zero_are_robot_feasible() {
    use xdiffusion::embodiment::gap::Gap;
    use xdiffusion::replay::replay_on_panda;
    use xdiffusion::rollout::run_human_expert;
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    let mut feasible = 0;
    for seed in 0..4 {
        let r = run_human_expert(&t, &Gap::NONE, seed).expect("hand");
        let o = replay_on_panda(&t, model.clone(), &r);
        println!(
            "seed {seed}: human {} feasible {} {:?}",
            r.success, o.feasible, o.failure
        );
        feasible += o.feasible as usize;
    }
    assert!(feasible >= 3, "{feasible}/4 feasible at g = 0");
}

/// The robot's own demos replay on the Panda: the ceiling of every mug feasibility label. The
/// slide along the peg levers the fingers open while the expert squeezes on, and a replay that
/// read that as a release dropped the mug off the peg (3 of 10 replayed, seeds 0–9; 9 of 10
/// once the replay looks ahead, `replay::PRY_LOOKAHEAD`).
#[test]
fn the_robot_experts_own_demos_replay_on_the_panda() {
    use rayon::prelude::*;
    use xdiffusion::replay::replay_on_panda;
    use xdiffusion::rollout::run_robot_expert;
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    let replayed = (0..10u64)
        .into_par_iter()
        .filter(|&seed| {
            let r = run_robot_expert(&t, model.clone(), seed);
            r.success && replay_on_panda(&t, model.clone(), &r).feasible
        })
        .count();
    assert!(replayed >= 8, "{replayed}/10 own demos replayed");
}

/// Own-body successes of the human expert under `gap` on `seeds` (in parallel; each demo is
/// seeded, so the count does not depend on the thread count).
fn human_successes(t: &MugOnRack, gap: &xdiffusion::embodiment::gap::Gap, seeds: u64) -> usize {
    use rayon::prelude::*;
    use xdiffusion::rollout::run_human_expert;
    (0..seeds)
        .into_par_iter()
        .filter(|&s| run_human_expert(t, gap, s).expect("hand").success)
        .count()
}

/// Grasping, lifting, threading the handle onto the peg and letting go are close work, where
/// people steady the hand: with the gap's 3 mm tremor alone, shaking the pinch at ≈ 1 g while
/// it closed knocked the mug out of it on 17 of 20 seeds before those moves were marked as in
/// contact (the mug is grasped 7 cm and hung 20 cm above the table, above `mimic`'s 5 cm rule).
#[test]
fn the_human_steadies_its_tremor_while_grasping_and_hanging() {
    use xdiffusion::embodiment::gap::Gap;
    let t = task();
    let mut gap = Gap::NONE;
    gap.style.tremor_mm = Gap::FULL.style.tremor_mm;
    let ok = human_successes(&t, &gap, 10);
    assert!(ok >= 9, "{ok}/10 with the full tremor alone");
}

/// Issue 4's ≥ 90 % own-body success at g = 0.5, on 10 seeds (29/30 on seeds 0–29 with
/// `cargo run --release -p xdiffusion-tools -- seeds mug-on-rack --gap 0.5 --seeds 0..30`;
/// 15/20 before the close-work steadying).
#[test]
fn the_human_at_gap_half_hangs_the_mug_in_its_own_body() {
    let t = task();
    let gap = xdiffusion::embodiment::gap::Gap::level(0.5).expect("gap");
    let ok = human_successes(&t, &gap, 10);
    assert!(ok >= 9, "{ok}/10 at g = 0.5");
}

/// Issue 4's ≥ 90 % own-body success at g = 1, on 20 seeds (94/100 on seeds 0–99 with
/// `cargo run --release -p xdiffusion-tools -- seeds mug-on-rack --gap 1 --seeds 0..100`;
/// 22/50 before the side pinch took the handshake posture, 2/20 before the close-work
/// steadying). Four in five g = 1 demos grasp from the side.
#[test]
fn the_human_at_gap_one_hangs_the_mug_in_its_own_body() {
    let t = task();
    let gap = xdiffusion::embodiment::gap::Gap::level(1.0).expect("gap");
    let ok = human_successes(&t, &gap, 20);
    assert!(ok >= 18, "{ok}/20 at g = 1");
}

/// Every demo a side grasp, nothing else of the gap: the pinch comes in thumb side up (the
/// grasp frame's x, the hand's radial side, points up) with its approach tilted down and hangs
/// the mug. Thumb side down, the same tilted pinch hung 17 of seeds 0–19 here, and under the
/// whole g = 1 gap it lost 22 of its 24 side grasps on seeds 0–29 (thumb up: none).
#[test]
fn the_side_pinch_takes_the_mug_thumb_up_and_hangs_it() {
    use nalgebra::Vector3;
    use xdiffusion::embodiment::gap::Gap;
    use xdiffusion::expert::human::mimic;
    let t = task();
    let mut gap = Gap::NONE;
    gap.grasp.side_share = 1.0;
    for seed in 0..3 {
        let s = scene(&t, seed);
        let plan = mimic(&t.robot_plan(&s.inst, &mut episode_rng(seed, 1)));
        let side = t.human_variant(HumanPlan {
            inst: &s.inst,
            gap: &gap,
            rng: &mut episode_rng(seed, 2),
            plan,
        });
        // The first squeeze: the first waypoint that closes the fingers past half.
        let grasp = side
            .iter()
            .find(|w| w.closure > 0.5)
            .expect("a grasp")
            .grasp;
        let thumb_side = grasp.rotation * Vector3::x();
        let approach = grasp.rotation * Vector3::z();
        assert!(thumb_side.z > 0.3, "seed {seed}: thumb side {thumb_side:?}");
        assert!(
            approach.z < -0.5 && approach.xy().norm() > 0.3,
            "seed {seed}: approach {approach:?}"
        );
    }
    let ok = human_successes(&t, &gap, 10);
    assert!(ok >= 9, "{ok}/10 side grasps hung");
}

#[test]
fn a_pinch_squeeze_outside_zero_to_one_is_a_typed_error_naming_the_field() {
    for bad in ["1.5", "-0.1"] {
        assert_edit_rejected(
            "mug-on-rack",
            "\npinch_squeeze = 0.15\n",
            &format!("\npinch_squeeze = {bad}\n"),
            "task.pinch_squeeze",
        );
    }
}
