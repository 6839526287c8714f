//! Close Drawer: the success test can fail, the start states are physical, and the expert
//! closes the drawer by pushing it.

use crate::scene_edits::assert_edit_rejected;
use std::collections::BTreeSet;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::tabletop::Push;
use xdiffusion::rollout::{PandaScene, episode_rng, run_robot_expert};
use xdiffusion::task::close_drawer::CloseDrawer;
use xdiffusion::task::{Scene, Task, contact, embedded_scene};

fn task() -> CloseDrawer {
    let file = "scenes/close-drawer.toml";
    let text = embedded_scene("close-drawer").expect("registered");
    CloseDrawer::new(Scene::from_toml(text, file).expect("valid"), file).expect("valid")
}

fn scene(t: &CloseDrawer, seed: u64) -> PandaScene {
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    PandaScene::new(t, Arc::new(PandaModel::embedded()), &start)
}

/// Slide the drawer to `opening` (m) along its joint, at rest.
fn set_opening(s: &mut PandaScene, t: &CloseDrawer, opening: f64) {
    let now = t.opening(&s.sim, &s.inst);
    let h = s.inst.body("drawer");
    let cab = *s.sim.world.bodies[s.inst.body("cabinet")].position();
    // The slide is the cabinet's -x (scenes/close-drawer.toml).
    let out = cab.rotation * rapier3d::math::Vector::new(-1.0, 0.0, 0.0);
    let b = &mut s.sim.world.bodies[h];
    let mut p = *b.position();
    p.translation += out * (opening - now) as f32;
    b.set_position(p, true);
    b.set_linvel(rapier3d::math::Vector::ZERO, true);
    b.set_angvel(rapier3d::math::Vector::ZERO, true);
}

#[test]
fn the_start_opening_is_the_drawn_one_and_is_not_a_success() {
    let t = task();
    for seed in 0..20 {
        let mut s = scene(&t, seed);
        let drawn = s.inst.start.joints["slide"];
        assert!((0.05..=0.17).contains(&drawn), "seed {seed}: drawn {drawn}");
        // Left alone for 2 s, the drawer stays where it is.
        for _ in 0..480 {
            s.sim.step();
        }
        let o = t.opening(&s.sim, &s.inst);
        assert!(
            (o - drawn).abs() < 1e-3,
            "seed {seed}: {o} vs drawn {drawn}"
        );
        assert!(!t.success(&s.sim, &s.inst), "seed {seed}: open {o} m");
    }
}

#[test]
fn half_closed_is_not_a_success_and_shut_is() {
    let t = task();
    let mut s = scene(&t, 3);
    for (opening, ok) in [
        (0.08, false),
        (0.03, false),
        (0.012, false),
        (0.008, true),
        (0.0, true),
    ] {
        set_opening(&mut s, &t, opening);
        s.sim.step();
        let o = t.opening(&s.sim, &s.inst);
        assert!((o - opening).abs() < 1e-3, "set {opening}, measured {o}");
        assert_eq!(t.success(&s.sim, &s.inst), ok, "opening {opening}");
    }
}

#[test]
fn the_slide_stops_at_closed() {
    let t = task();
    let mut s = scene(&t, 5);
    set_opening(&mut s, &t, 0.1);
    // Shove it hard inwards: the end stop, not the cabinet's back wall, ends the travel.
    let h = s.inst.body("drawer");
    let cab = *s.sim.world.bodies[s.inst.body("cabinet")].position();
    let inwards = cab.rotation * rapier3d::math::Vector::new(1.0, 0.0, 0.0);
    s.sim.world.bodies[h].set_linvel(inwards * 1.5, true);
    for _ in 0..480 {
        s.sim.step();
    }
    let o = t.opening(&s.sim, &s.inst);
    assert!(o.abs() < 2e-3, "opening {o}");
}

#[test]
fn no_start_state_overlaps_the_robot_or_another_object() {
    let t = task();
    for seed in 0..50 {
        let s = scene(&t, seed);
        let bodies: Vec<_> = s.inst.objects.values().copied().collect();
        let (depth, pair) = contact::deepest_penetration(&s.sim, &bodies);
        assert!(depth < 1e-3, "seed {seed}: {depth} m overlap of {pair:?}");
        // The drawer hangs on its slide, clear of the shell and the table.
        let drawer = s.inst.body("drawer");
        assert!(
            !contact::touching(&s.sim, drawer, s.inst.body("cabinet")),
            "seed {seed}"
        );
        assert!(!contact::touching_table(&s.sim, drawer), "seed {seed}");
    }
    // The check can fail: a drawer shoved 2 cm past its stop sits inside the shell.
    let mut s = scene(&t, 0);
    set_opening(&mut s, &t, -0.02);
    let (depth, _) = contact::deepest_penetration(&s.sim, &[s.inst.body("drawer")]);
    assert!(depth > 0.01, "overlap {depth}");
}

/// Run the expert's push for `seed`, edited by `edit`; also return the Panda links that touched
/// the drawer at any control step.
fn run_push(
    t: &CloseDrawer,
    seed: u64,
    edit: impl Fn(&mut Push),
) -> (PandaScene, BTreeSet<String>) {
    let mut s = scene(t, seed);
    let mut push = t.push(&s.inst, &mut episode_rng(seed, 1));
    edit(&mut push);
    let drawer = s.inst.body("drawer");
    let mut touched = BTreeSet::new();
    s.run_script(&push.waypoints(), usize::MAX, |s| {
        touched.extend(s.links_touching(drawer))
    });
    (s, touched)
}

#[test]
fn the_expert_pushes_with_its_fingertips_only() {
    let t = task();
    for seed in [1u64, 4, 9] {
        let (s, touched) = run_push(&t, seed, |_| {});
        assert!(t.success(&s.sim, &s.inst), "seed {seed}");
        assert!(
            !touched.is_empty(),
            "seed {seed}: the drawer was pushed by contact"
        );
        assert!(
            touched.iter().all(|l| l.contains("finger")),
            "seed {seed}: touched by {touched:?}"
        );
    }
}

#[test]
fn a_push_that_stops_short_leaves_the_drawer_open() {
    // The expert's push with its end moved 5 cm back along the push line: a plausible wrong
    // outcome (the operator let go too early) must not count.
    let t = task();
    for seed in [0u64, 7] {
        let (s, _) = run_push(&t, seed, |p| p.to -= p.direction() * 0.05);
        let o = t.opening(&s.sim, &s.inst);
        assert!((0.03..0.07).contains(&o), "seed {seed}: opening {o}");
        assert!(!t.success(&s.sim, &s.inst), "seed {seed}");
    }
}

#[test]
fn the_expert_closes_the_drawer_from_wide_and_narrow_openings() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    let mut openings = Vec::new();
    for seed in 0..8 {
        let r = run_robot_expert(&t, model.clone(), seed);
        openings.push(r.start.joints["slide"]);
        assert!(r.success, "seed {seed}: opened {}", r.start.joints["slide"]);
        // The drawer front keypoint moved by the drawn opening: it was pushed, not teleported.
        let (a, b) = (
            r.observations[0].keypoints[0],
            r.observations.last().unwrap().keypoints[0],
        );
        let moved = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() as f64;
        assert!(
            (moved - r.start.joints["slide"]).abs() < 0.012,
            "seed {seed}: moved {moved}"
        );
    }
    let (lo, hi) = openings
        .iter()
        .fold((1.0f64, 0.0f64), |(l, h), o| (l.min(*o), h.max(*o)));
    assert!(hi - lo > 0.06, "the seeds cover openings {lo}..{hi}");
}

#[test]
fn a_task_table_naming_a_missing_joint_is_a_typed_error_naming_the_field() {
    assert_edit_rejected(
        "close-drawer",
        "joint = \"slide\"",
        "joint = \"hinge\"",
        "task.joint",
    );
}
