//! Serve Egg, human expert: at g = 0 the hand pinches from above where the robot would, and
//! with `side_share = 1` it side-grasps the egg (horizontal approach at the egg's height) and
//! still serves it, while the Panda's replay of that demo fails.

use std::sync::Arc;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::hand::{HandSpec, Synergy};
use xdiffusion::embodiment::keypoints::HandKeypoints;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::human::contact_closure;
use xdiffusion::replay::replay_on_panda;
use xdiffusion::rollout::{Recording, run_human_expert};
use xdiffusion::task::{Task, by_name};

fn task() -> Box<dyn Task> {
    by_name("serve-egg").expect("registered")
}

fn side_only() -> Gap {
    let mut g = Gap::NONE;
    g.grasp.side_share = 1.0;
    g
}

/// (approach-axis z component, grasp point to egg centre distance in m) at each step where
/// the egg is in the air (its centre 4 cm above the table or more).
fn carried(rec: &Recording) -> Vec<(f32, f32)> {
    rec.observations
        .iter()
        .filter(|o| o.keypoints[0][2] > 0.04 + 0.022)
        .map(|o| {
            let z = o.proprio.rotation() * nalgebra::Vector3::z();
            let egg = nalgebra::Vector3::from(o.keypoints[0]);
            (z.z, (egg - o.proprio.position()).norm())
        })
        .collect()
}

#[test]
fn contact_closure_puts_the_tips_at_the_asked_width() {
    let spec = HandSpec::default();
    let tips = |c: f64| {
        let q = spec.synergy_targets("pinch", c as f32).expect("pinch");
        let kp = HandKeypoints::from_model(&spec, &nalgebra::Isometry3::identity(), &q);
        (kp.thumb_tip() - kp.index_tip()).norm() as f64
    };
    // Narrower than the closed pinch (4.3 cm between the tip keypoints): fully closed.
    assert_eq!(
        contact_closure(&spec, Synergy::Pinch, tips(1.0) - 0.005),
        1.0
    );
    for width in [0.047, 0.052, 0.07] {
        let c = contact_closure(&spec, Synergy::Pinch, width);
        assert!((0.0..=1.0).contains(&c), "closure {c}");
        let d = tips(c);
        assert!(
            (d - width).abs() < 5e-4,
            "width {width}: tips {d} at closure {c}"
        );
    }
}

#[test]
fn at_g0_the_human_pinches_from_above_on_the_robots_path_and_serves() {
    let t = task();
    for seed in 0..3 {
        let rec = run_human_expert(t.as_ref(), &Gap::NONE, seed).expect("hand builds");
        assert!(
            rec.success,
            "seed {seed}: the g = 0 human drops or misplaces the egg"
        );
        let c = carried(&rec);
        assert!(
            c.len() > 10,
            "seed {seed}: the egg is carried {} steps",
            c.len()
        );
        for (i, (up, off)) in c.iter().enumerate() {
            assert!(
                *up < -0.95,
                "seed {seed} step {i}: approach z {up}, not top-down"
            );
            // The robot holds the egg 4 mm below its TCP; the pinch must stay as close.
            assert!(
                *off < 0.015,
                "seed {seed} step {i}: egg {off} m from the grasp point"
            );
        }
    }
}

/// Regression: the human lets go of the egg by opening 1.7–1.8 cm past its held width, which
/// the constant-squeeze width map alone commanded as a gap narrower than the egg, so the Panda
/// carried the egg away or dragged it into its links (g = 0 replays 6/20 feasible; seeds 0, 1
/// and 3 failed). The replay's grip latch opens the jaw to the human's width.
#[test]
fn at_g0_the_panda_replays_a_human_release_that_opens_just_past_the_egg() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..4 {
        let rec = run_human_expert(t.as_ref(), &Gap::NONE, seed).expect("hand builds");
        assert!(rec.success, "seed {seed}: the g = 0 human fails");
        let o = replay_on_panda(t.as_ref(), model.clone(), &rec);
        assert!(
            o.feasible,
            "seed {seed}: the Panda cannot replay a g = 0 human serve: {o:?}"
        );
    }
}

#[test]
fn side_grasp_is_horizontal_serves_the_egg_and_the_panda_cannot_replay_it() {
    let t = task();
    let model = Arc::new(PandaModel::embedded());
    for seed in 0..3 {
        let rec = run_human_expert(t.as_ref(), &side_only(), seed).expect("hand builds");
        assert!(
            rec.success,
            "seed {seed}: the side grasp fails in the human's own body"
        );
        let c = carried(&rec);
        assert!(
            c.len() > 10,
            "seed {seed}: the egg is carried {} steps",
            c.len()
        );
        for (i, (up, off)) in c.iter().enumerate() {
            assert!(
                up.abs() < 0.2,
                "seed {seed} step {i}: approach z {up}, not horizontal"
            );
            assert!(
                *off < 0.02,
                "seed {seed} step {i}: egg {off} m from the grasp point"
            );
        }
        let o = replay_on_panda(t.as_ref(), model.clone(), &rec);
        assert!(
            !o.feasible,
            "seed {seed}: the Panda replayed a side grasp: {o:?}"
        );
    }
}
