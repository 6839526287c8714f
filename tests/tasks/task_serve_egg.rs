//! Serve Egg: the success test can fail, the start states are physical, and the expert's grasp
//! is a contact grasp that carries the egg through the air.

use crate::scene_edits::assert_edit_rejected;
use rapier3d::math::Vector;
use std::collections::BTreeSet;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::tabletop::PickPlace;
use xdiffusion::rollout::{PandaScene, episode_rng, run_robot_expert};
use xdiffusion::task::serve_egg::ServeEgg;
use xdiffusion::task::{Scene, Task, contact, embedded_scene};

fn task() -> ServeEgg {
    let file = "scenes/serve-egg.toml";
    let text = embedded_scene("serve-egg").expect("registered");
    ServeEgg::new(Scene::from_toml(text, file).expect("valid"), file).expect("valid")
}

fn scene(t: &ServeEgg, seed: u64) -> PandaScene {
    let start = t.scene().draw_start(&mut episode_rng(seed, 0));
    PandaScene::new(t, Arc::new(PandaModel::embedded()), &start)
}

/// Put the egg (lying, as it starts) with its centre at `dx, dy` from the plate's centre and
/// `z` above the table, at rest; then let it settle for `settle` steps (gravity on).
fn put_egg(s: &mut PandaScene, dx: f32, dy: f32, z: f32, settle: usize) {
    let c = s.sim.world.bodies[s.inst.body("plate")].translation();
    let b = &mut s.sim.world.bodies[s.inst.body("egg")];
    let mut p = *b.position();
    p.translation = Vector::new(c.x + dx, c.y + dy, z);
    b.set_position(p, true);
    b.set_linvel(Vector::ZERO, true);
    b.set_angvel(Vector::ZERO, true);
    for _ in 0..settle {
        s.sim.step();
    }
}

#[test]
fn the_untouched_start_is_not_a_success() {
    let t = task();
    for seed in 0..20 {
        let mut s = scene(&t, seed);
        for _ in 0..240 {
            s.sim.step();
        }
        assert!(!t.success(&s.sim, &s.inst), "seed {seed}");
    }
}

#[test]
fn only_an_egg_resting_near_the_plate_centre_is_a_success() {
    let t = task();
    // Resting on the plate, 1 cm off centre: a success.
    let mut s = scene(&t, 1);
    put_egg(&mut s, 0.01, 0.0, 0.036, 480);
    assert!(t.success(&s.sim, &s.inst), "egg at the centre");
    // On the plate but 6 cm off centre (the tolerance is 3 cm): not a success.
    let mut s = scene(&t, 1);
    put_egg(&mut s, 0.0, -0.06, 0.036, 480);
    let egg = s.inst.body("egg");
    assert!(
        contact::touching(&s.sim, egg, s.inst.body("plate")),
        "it is on the plate"
    );
    assert!(!t.success(&s.sim, &s.inst), "egg near the rim");
    // Dropped beside the plate, on the table: not a success.
    let mut s = scene(&t, 1);
    put_egg(&mut s, 0.0, -0.14, 0.03, 480);
    assert!(contact::touching_table(&s.sim, egg), "it is on the table");
    assert!(!t.success(&s.sim, &s.inst), "egg on the table");
    // Over the centre but 3 cm up, not resting on the plate (held, or still falling).
    let mut s = scene(&t, 1);
    put_egg(&mut s, 0.0, 0.0, 0.066, 0);
    assert!(!t.success(&s.sim, &s.inst), "egg in the air");
    // Falling fast onto the plate centre: not at rest yet.
    let mut s = scene(&t, 1);
    put_egg(&mut s, 0.0, 0.0, 0.0345, 0);
    s.sim.world.bodies[egg].set_linvel(Vector::new(0.0, 0.0, -0.3), true);
    assert!(!t.success(&s.sim, &s.inst), "egg still moving");
}

#[test]
fn no_start_state_overlaps_the_robot_or_another_object() {
    let t = task();
    for seed in 0..50 {
        let s = scene(&t, seed);
        let bodies: Vec<_> = s.inst.objects.values().copied().collect();
        let (depth, pair) = contact::deepest_penetration(&s.sim, &bodies);
        assert!(depth < 1e-3, "seed {seed}: {depth} m overlap of {pair:?}");
        let (egg, plate) = (s.inst.body("egg"), s.inst.body("plate"));
        assert!(!contact::touching(&s.sim, egg, plate), "seed {seed}");
    }
    // The check can fail: an egg sunk 1 cm into the plate.
    let mut s = scene(&t, 0);
    put_egg(&mut s, 0.0, 0.0, 0.024, 0);
    let (depth, _) = contact::deepest_penetration(&s.sim, &[s.inst.body("egg")]);
    assert!(depth > 0.005, "overlap {depth}");
}

#[test]
fn the_expert_carries_the_egg_through_the_air_in_a_contact_grasp() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..6 {
        let r = run_robot_expert(&t, model.clone(), seed);
        assert!(r.success, "seed {seed}");
        // Keypoint 0 is the egg's centre: it went up by most of the hover height, so the egg
        // was lifted in the fingers, not pushed along the table.
        let top = r
            .observations
            .iter()
            .map(|o| o.keypoints[0][2])
            .fold(0.0f32, f32::max);
        assert!(top > 0.09, "seed {seed}: egg peak height {top}");
        // While it was up there, the gripper was closed on it: the width is the egg's
        // diameter (4.4 cm), less what the force-limited pads sink into the soft contact. That
        // was 3.6 mm when the carry ran at 0.35 m/s and is 4.35 mm (seed 0) since the robot
        // plans stay under the Panda's 0.3 m/s operating limit (a longer squeeze before the
        // lift); 5 mm bounds it. A gripper closed past the egg would read near 0.
        let up = r
            .observations
            .iter()
            .find(|o| o.keypoints[0][2] > 0.09)
            .expect("lifted");
        let w = up.proprio.width;
        assert!(
            (0.039..0.046).contains(&w),
            "seed {seed}: width {w} while carrying"
        );
    }
}

/// Run the expert's pick-and-place for `seed`, edited by `edit`; also return the Panda links
/// that touched the egg at any control step.
fn run_pick(
    t: &ServeEgg,
    seed: u64,
    edit: impl Fn(&mut PickPlace),
) -> (PandaScene, BTreeSet<String>) {
    let mut s = scene(t, seed);
    let mut plan = t.pick_place(&s.inst, &mut episode_rng(seed, 1));
    edit(&mut plan);
    let egg = s.inst.body("egg");
    let mut touched = BTreeSet::new();
    s.run_script(&plan.waypoints(), usize::MAX, |s| {
        touched.extend(s.links_touching(egg))
    });
    (s, touched)
}

#[test]
fn the_egg_is_held_by_both_fingers_and_no_arm_link_touches_it() {
    // The palm may come within the 2 mm touch distance: the squeezed egg creeps about 4 mm up
    // the pads during the carry (measured: 0.1–1.4 mm from the palm at the closest, seeds 0–5),
    // which is why the grasp is 4 mm above the egg's centre. The arm itself never reaches it.
    let t = task();
    for seed in [0u64, 3, 8] {
        let (s, touched) = run_pick(&t, seed, |_| {});
        assert!(t.success(&s.sim, &s.inst), "seed {seed}");
        for finger in ["panda_leftfinger", "panda_rightfinger"] {
            assert!(
                touched.contains(finger),
                "seed {seed}: {finger} missing, {touched:?}"
            );
        }
        assert!(
            touched
                .iter()
                .all(|l| l.contains("finger") || l == "panda_hand"),
            "seed {seed}: touched by {touched:?}"
        );
    }
}

#[test]
fn a_grasp_above_the_egg_leaves_it_on_the_table() {
    // The expert's plan with the grasp 4 cm too high: the jaw closes on air above the egg. A
    // plausible wrong outcome (a misjudged depth) must not count.
    let t = task();
    let (s, touched) = run_pick(&t, 2, |p| p.grasp.translation.vector.z += 0.04);
    assert!(touched.is_empty(), "{touched:?}");
    assert!(
        contact::touching_table(&s.sim, s.inst.body("egg")),
        "the egg stayed down"
    );
    assert!(!t.success(&s.sim, &s.inst));
}

#[test]
fn an_egg_that_is_not_a_capsule_is_a_typed_error_naming_the_field() {
    assert_edit_rejected(
        "serve-egg",
        "capsule = { radius = 0.022, half_height = 0.008 }",
        "sphere = { radius = 0.022 }",
        "objects.egg.shapes[0]",
    );
}

#[test]
fn a_zero_carry_speed_is_a_typed_error_naming_the_field() {
    assert_edit_rejected(
        "serve-egg",
        "\ncarry = 0.22\n",
        "\ncarry = 0.0\n",
        "task.speeds.carry",
    );
}

#[test]
fn a_side_squeeze_outside_zero_to_one_is_a_typed_error_naming_the_field() {
    for bad in ["1.5", "-0.1"] {
        assert_edit_rejected(
            "serve-egg",
            "\nside_squeeze = 0.3\n",
            &format!("\nside_squeeze = {bad}\n"),
            "task.side_squeeze",
        );
    }
}
