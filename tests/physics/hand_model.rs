//! The hand model: spec, dimensions, masses, multibody conventions, overlap check, determinism.

use chacha20::ChaCha8Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rapier3d::prelude::*;
use xdiffusion::embodiment::hand::*;
use xdiffusion::embodiment::keypoints::HandKeypoints;
use xdiffusion::sim::{Sim, SimConfig};

fn above_table() -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(0.4, 0.0, 0.25), palm_rest_rotation())
}

fn random_config(spec: &HandSpec, rng: &mut ChaCha8Rng) -> (Isometry3<f32>, Vec<f32>) {
    let wrist = Isometry3::from_parts(
        Translation3::new(
            rng.random_range(0.2..0.6),
            rng.random_range(-0.3..0.3),
            rng.random_range(0.2..0.4),
        ),
        UnitQuaternion::from_euler_angles(
            rng.random_range(-1.5..1.5),
            rng.random_range(-1.0..1.0),
            rng.random_range(-3.0..3.0),
        ) * palm_rest_rotation(),
    );
    let q = spec
        .simulated_joints()
        .map(|j| {
            rng.random_range(j.range_deg[0]..j.range_deg[1])
                .to_radians()
        })
        .collect();
    (wrist, q)
}

#[test]
fn default_spec_has_adult_dimensions_and_human_ranges() {
    let spec = HandSpec::default();
    assert_eq!(spec.num_dofs(), 10, "thumb 4 + index 3 + middle 3");
    assert!((spec.palm.length - 0.09).abs() < 1e-6 && (spec.palm.breadth - 0.085).abs() < 1e-6);
    let len = |name: &str| -> f32 {
        spec.fingers
            .iter()
            .find(|f| f.name == name)
            .unwrap()
            .joints
            .iter()
            .map(|j| j.length)
            .sum()
    };
    assert!(
        (len("index") - 0.095).abs() < 1e-6,
        "index {:.4}",
        len("index")
    );
    assert!(len("middle") > len("index") && len("pinky") < len("ring"));
    let mcp = spec
        .simulated_joints()
        .find(|j| j.name == "index_mcp")
        .unwrap();
    assert_eq!(mcp.range_deg, [-20.0, 90.0]);
    let abd = spec
        .simulated_joints()
        .find(|j| j.name == "thumb_cmc_abduction")
        .unwrap();
    assert!(
        abd.range_deg[1] >= 70.0,
        "thumb opposition needs palmar abduction"
    );
}

#[test]
fn hand_mass_is_that_of_an_adult_hand() {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &above_table(), None).unwrap();
    println!("hand mass {:.3} kg", hand.mass());
    assert!(
        (0.4..=0.5).contains(&hand.mass()),
        "hand mass {} kg",
        hand.mass()
    );
}

#[test]
fn sim_keypoints_match_the_spec_forward_kinematics() {
    // The multibody's joint frames and the spec's FK are two independent codings of one hand.
    let spec = HandSpec::default();
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &spec, &above_table(), None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut worst: f32 = 0.0;
    for _ in 0..20 {
        let (wrist, q) = random_config(&spec, &mut rng);
        hand.teleport(&mut sim, &wrist, &q).unwrap();
        let from_sim = HandKeypoints::from_sim(&hand, &sim);
        let from_model = HandKeypoints::from_model(&spec, &wrist, &q);
        for (a, b) in from_sim.0.iter().zip(&from_model.0) {
            worst = worst.max((a - b).norm());
        }
        let back = hand.finger_angles(&sim);
        for (a, b) in back.iter().zip(&q) {
            assert!((a - b).abs() < 1e-5, "joint readback {a} vs {b}");
        }
        let w = hand.wrist_pose(&sim);
        assert!((w.translation.vector - wrist.translation.vector).norm() < 1e-5);
        assert!(w.rotation.angle_to(&wrist.rotation) < 1e-4);
    }
    println!("sim vs spec FK: worst keypoint distance {worst:.2e} m");
    assert!(worst < 1e-4, "worst keypoint mismatch {worst} m");
}

#[test]
fn carrier_coordinates_round_trip() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..100 {
        let (w, _) = random_config(&HandSpec::default(), &mut rng);
        let back = wrist_from_coords(&carrier_coords(&w, None));
        assert!(back.rotation.angle_to(&w.rotation) < 1e-4);
        assert!((back.translation.vector - w.translation.vector).norm() < 1e-6);
    }
    // Top-down is all-zero angles: far from the pitch gimbal lock.
    let c = carrier_coords(&above_table(), None);
    assert!(
        c[3].abs() < 1e-6 && c[4].abs() < 1e-6 && c[5].abs() < 1e-6,
        "{c:?}"
    );
}

#[test]
fn hand_holds_its_pose_against_gravity() {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &above_table(), None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    for _ in 0..480 {
        ctl.apply(&mut sim, &hand);
        sim.step();
    }
    let sag = (hand.wrist_pose(&sim).translation.vector - above_table().translation.vector).norm();
    println!("wrist sag after 2 s {:.3} mm", sag * 1e3);
    assert!(sag < 1e-3, "wrist sagged {sag} m");
}

#[test]
fn building_inside_an_object_is_refused() {
    let mut sim = Sim::new(SimConfig::default());
    sim.world.insert(
        RigidBodyBuilder::dynamic().translation(rapier3d::math::Vector::new(0.45, 0.0, 0.25)),
        ColliderBuilder::cuboid(0.03, 0.03, 0.03),
    );
    let n_bodies = sim.world.bodies.len();
    let e = Hand::build(&mut sim, &HandSpec::default(), &above_table(), None).unwrap_err();
    assert!(matches!(e, HandError::InitialOverlap(_)), "{e}");
    // The refused hand leaves nothing behind, and a clear pose then builds in the same sim.
    assert_eq!(sim.world.bodies.len(), n_bodies);
    let clear = Isometry3::from_parts(Translation3::new(0.2, 0.3, 0.3), palm_rest_rotation());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &clear, None).unwrap();
    hand.remove(&mut sim);
    assert_eq!(sim.world.bodies.len(), n_bodies);
    assert_eq!(sim.world.multibody_joints.multibodies().count(), 0);
}

#[test]
fn bad_specs_are_typed_errors_that_name_the_field() {
    let text = include_str!("../../embodiments/human_hand.toml");
    let bad = text.replacen("pre = [75.0, -20.0", "pre = [75.0", 1);
    let e = HandSpec::from_toml_str(&bad, "hand.toml").unwrap_err();
    let m = e.to_string();
    assert!(
        matches!(e, HandError::Invalid { .. }) && m.contains("synergies.pinch.pre"),
        "{m}"
    );
    let bad = text.replacen("mass = 0.34", "mass = -1.0", 1);
    let m = HandSpec::from_toml_str(&bad, "hand.toml")
        .unwrap_err()
        .to_string();
    assert!(m.contains("palm.mass") && m.contains("hand.toml"), "{m}");
    let e = HandSpec::load("/nonexistent/hand.toml").unwrap_err();
    assert!(matches!(e, HandError::Io { .. }));
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &above_table(), None).unwrap();
    let e = hand
        .teleport(&mut sim, &above_table(), &[0.0; 3])
        .unwrap_err();
    assert!(matches!(
        e,
        HandError::DofCount {
            expected: 10,
            got: 3
        }
    ));
}

fn pinch_run() -> Vec<u32> {
    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &HandSpec::default(), &above_table(), None).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    let to = Isometry3::from_parts(Translation3::new(0.5, 0.1, 0.2), palm_rest_rotation());
    for i in 0..240u32 {
        if i.is_multiple_of(24) {
            let cmd = if i == 0 {
                WristCommand::MoveTo {
                    pose: to,
                    peak_speed: 1.0,
                }
            } else {
                WristCommand::Keep
            };
            ctl.command(sim.time(), cmd, Synergy::Pinch, i as f32 / 240.0);
        }
        ctl.apply(&mut sim, &hand);
        sim.step();
    }
    sim.pose_bits()
}

#[test]
fn hand_motion_is_bit_identical_across_runs() {
    assert_eq!(pinch_run(), pinch_run());
}

#[test]
fn every_synergy_has_a_shape_inside_the_joint_ranges() {
    let spec = HandSpec::default();
    for s in Synergy::ALL {
        for c in [0.0, 0.5, 1.0] {
            let q = spec.synergy_targets(s.name(), c).unwrap();
            for (a, j) in q.iter().zip(spec.simulated_joints()) {
                let [lo, hi] = j.range_deg.map(f32::to_radians);
                assert!(
                    *a >= lo - 1e-6 && *a <= hi + 1e-6,
                    "{} {}: {a}",
                    s.name(),
                    j.name
                );
            }
        }
    }
}
