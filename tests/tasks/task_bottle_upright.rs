//! Bottle Upright: the success test can fail, and the start is physically clean.

use crate::scene_edits::assert_edit_rejected;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{CartesianTarget, PandaModel};
use xdiffusion::expert::Script;
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};
use xdiffusion::task::scene::{PoseSpec, to_pose};
use xdiffusion::task::{self, support};

fn scene(seed: u64) -> (Box<dyn task::Task>, PandaScene) {
    let t = task::by_name("bottle-upright").expect("embedded scene");
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    let s = PandaScene::new(t.as_ref(), Arc::new(PandaModel::embedded()), &start);
    (t, s)
}

/// Hold the arm still for `seconds`, letting objects settle.
fn settle(s: &mut PandaScene, seconds: f64) {
    let hold = CartesianTarget {
        tcp: s.panda.tcp_pose(&s.sim),
        width: s.panda.width(&s.sim),
    };
    for _ in 0..(seconds * CONTROL_HZ) as usize {
        s.act(hold);
    }
}

fn place(s: &mut PandaScene, pose: PoseSpec) {
    let b = s.inst.body("bottle");
    s.sim.world.bodies[b].set_position(to_pose(&pose), true);
}

#[test]
fn the_lying_start_is_not_a_success_and_touches_nothing_but_the_table() {
    for seed in 0..5 {
        let (t, mut s) = scene(seed);
        settle(&mut s, 0.5);
        assert!(
            !support::touches_embodiment(&s.sim, &s.inst, "bottle"),
            "seed {seed}"
        );
        assert!(
            !t.success(&s.sim, &s.inst),
            "seed {seed}: lying bottle passed"
        );
    }
}

#[test]
fn standing_passes_but_tilted_lifted_or_upside_down_fail() {
    let (t, mut s) = scene(0);
    let at = |z: f64, pitch: f64| PoseSpec {
        pos: [0.5, 0.2, z],
        rpy: [0.0, pitch, 0.0],
    };
    place(&mut s, at(0.0, 0.0));
    settle(&mut s, 0.5);
    assert!(
        t.success(&s.sim, &s.inst),
        "an upright bottle on the table must pass"
    );
    // Measured straight after placing: a tilted or floating bottle has not yet moved.
    for (what, pose) in [
        ("tilted 30°", at(0.02, 30f64.to_radians())),
        ("floating 5 cm", at(0.05, 0.0)),
        ("upside down", at(0.19, std::f64::consts::PI)),
    ] {
        place(&mut s, pose);
        assert!(!t.success(&s.sim, &s.inst), "{what} passed");
    }
}

#[test]
fn a_bottle_set_upright_but_still_held_is_not_a_success() {
    let (t, mut s) = scene(0);
    let plan = t.robot_plan(&s.inst, &mut episode_rng(0, 1));
    // The release-and-retreat phase is the last three waypoints.
    let held = &plan[..plan.len() - 3];
    let script = Script::new(s.panda.tcp_pose(&s.sim), s.panda.width(&s.sim), held);
    for (tcp, width) in script.targets(CONTROL_HZ) {
        s.act(CartesianTarget { tcp, width });
    }
    let up = (task::object_pose(&s.sim, &s.inst, "bottle").rotation * nalgebra::Vector3::z()).z;
    assert!(
        up > 0.98,
        "the bottle should stand in the hand, uprightness {up}"
    );
    assert!(support::touches_embodiment(&s.sim, &s.inst, "bottle"));
    assert!(!t.success(&s.sim, &s.inst), "a held bottle passed");
}

#[test]
fn bad_task_parameters_name_the_field() {
    assert_edit_rejected(
        "bottle-upright",
        "tilt_tolerance_deg = 10.0",
        "tilt_tolerance_deg = 120.0",
        "tilt_tolerance_deg",
    );
}

#[test]
fn no_start_of_100_seeds_overlaps_the_robot() {
    for seed in 0..100 {
        let (_, mut s) = scene(seed);
        s.sim.step();
        assert!(
            !support::touches_embodiment(&s.sim, &s.inst, "bottle"),
            "seed {seed}"
        );
    }
}

#[test]
fn a_prism_with_too_few_sides_is_rejected_by_field() {
    assert_edit_rejected(
        "bottle-upright",
        "prism = { sides = 8,",
        "prism = { sides = 2,",
        "prism.sides",
    );
}

/// At g = 0 the human does what the robot does, so its demos replay on the Panda: the pinned
/// floor of issue 4's "≥ 80 % robot-feasible at g = 0", on a few seeds (the 20-seed figure is
/// from `cargo run --release -p xdiffusion-tools -- expert-tables --tasks bottle-upright`).
#[test]
fn human_demos_at_gap_zero_are_robot_feasible() {
    use xdiffusion::embodiment::gap::Gap;
    use xdiffusion::replay::replay_on_panda;
    use xdiffusion::rollout::run_human_expert;
    let t = task::by_name("bottle-upright").expect("task");
    let model = Arc::new(PandaModel::embedded());
    let mut feasible = 0;
    for seed in 0..4 {
        let r = run_human_expert(t.as_ref(), &Gap::NONE, seed).expect("hand");
        let o = replay_on_panda(t.as_ref(), model.clone(), &r);
        println!(
            "seed {seed}: human {} feasible {} {:?}",
            r.success, o.feasible, o.failure
        );
        feasible += o.feasible as usize;
    }
    assert!(feasible >= 3, "{feasible}/4 feasible at g = 0");
}

/// Issue 4's "human ≥ 90 % in its own body" at g = 0.5 and 1, pinned on a few seeds (20/20 at
/// each on seeds 0-19 with the turned pinch and the hold of `BottleUpright::human_hold`;
/// 2/20 and 11/20 before, when the square pinch yawed the bottle in the hand and the release
/// tipped it over;
/// `cargo run --release -p xdiffusion-tools -- seeds bottle-upright --gap <g> --seeds 0..20`).
#[test]
fn human_expert_stands_the_bottle_up_in_its_own_body_at_gap_half_and_full() {
    use rayon::prelude::*;
    use xdiffusion::embodiment::gap::Gap;
    use xdiffusion::rollout::run_human_expert;
    let t = task::by_name("bottle-upright").expect("task");
    let cells: Vec<(f32, u64)> = [0.5f32, 1.0]
        .iter()
        .flat_map(|&g| (0..4).map(move |s| (g, s)))
        .collect();
    let failed: Vec<(f32, u64)> = cells
        .into_par_iter()
        .filter(|&(g, seed)| {
            let gap = Gap::level(g).expect("gap");
            !run_human_expert(t.as_ref(), &gap, seed)
                .expect("hand")
                .success
        })
        .collect();
    assert!(failed.is_empty(), "failed (g, seed): {failed:?}");
}

/// The release opens in place: a full pinch opening with the wrist re-aimed for the open
/// hand slid the hand across the just-placed bottle and tipped it (the g = 0.5 dip). With
/// that release (and this pinch and placement) seeds 4 and 7 at g = 0.5 stood upright when
/// placed and ended lying (90°).
#[test]
fn the_human_release_does_not_knock_over_the_placed_bottle() {
    use xdiffusion::embodiment::gap::Gap;
    use xdiffusion::rollout::run_human_expert;
    let t = task::by_name("bottle-upright").expect("task");
    let gap = Gap::level(0.5).expect("gap");
    for seed in [4u64, 7] {
        let r = run_human_expert(t.as_ref(), &gap, seed).expect("hand");
        // Keypoints: base centre and neck tip; the axis is their difference.
        let tilt = |k: usize| {
            let kp = &r.observations[k].keypoints;
            let (b, n) = (kp[0], kp[2]);
            let a = nalgebra::Vector3::new(n[0] - b[0], n[1] - b[1], n[2] - b[2]);
            (a.z / a.norm()).acos().to_degrees()
        };
        // The most upright the bottle got while low over the table (being placed).
        let placed = (0..r.observations.len())
            .filter(|&k| r.observations[k].keypoints[0][2] < 0.03)
            .map(tilt)
            .fold(f32::INFINITY, f32::min);
        let end = tilt(r.observations.len() - 1);
        println!("seed {seed}: placed at {placed:.1}°, ends at {end:.1}°");
        assert!(
            placed < 10.0,
            "seed {seed}: never placed upright ({placed:.1}°)"
        );
        assert!(
            end < 10.0,
            "seed {seed}: knocked over after placing ({end:.1}°)"
        );
    }
}

#[test]
fn a_pinch_yaw_past_45_degrees_is_rejected_by_field() {
    assert_edit_rejected(
        "bottle-upright",
        "human_pinch_yaw_deg = -15.0",
        "human_pinch_yaw_deg = 60.0",
        "human_pinch_yaw_deg",
    );
}
