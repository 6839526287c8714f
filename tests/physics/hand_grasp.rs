//! Grasping in rapier by contact, with no weld (issue 3 must-show): the hand pinches and lifts a
//! 5 cm 0.1 kg box and an egg-sized capsule (r 2.2 cm, 6 cm tall), and side-grasps a cylinder of
//! r 3 cm. Objects use µ = 1 (`sim::friction::GRIP`) like the hand.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use xdiffusion::embodiment::hand::*;
use xdiffusion::embodiment::keypoints::HandKeypoints;
use xdiffusion::embodiment::retarget::Retargeter;
use xdiffusion::sim::{Sim, SimConfig, friction};

#[derive(Clone, Copy, Debug)]
enum Obj {
    Box5,
    Egg,
    Cylinder,
}

struct Outcome {
    lifted_mm: f32,
    slip_mm: f32,
    contacts: [usize; 4],
    grasping: bool,
    tilt_deg: f32,
    /// Retargeted gripper width while holding (m).
    width: f32,
    /// Distance from the retargeted grasp point to the object centre while holding (m).
    grasp_to_object: f32,
}

/// Object on the table at `xy`; returns (body, collider, half height).
fn add_object(sim: &mut Sim, obj: Obj, xy: [f32; 2]) -> (RigidBodyHandle, ColliderHandle, f32) {
    let (col, hh) = match obj {
        Obj::Box5 => (ColliderBuilder::cuboid(0.025, 0.025, 0.025), 0.025),
        Obj::Egg => (ColliderBuilder::capsule_z(0.008, 0.022), 0.030),
        Obj::Cylinder => (
            ColliderBuilder::cylinder(0.06, 0.03).rotation(rapier3d::math::Vector::new(
                std::f32::consts::FRAC_PI_2,
                0.0,
                0.0,
            )),
            0.06,
        ),
    };
    let (b, c) = sim.world.insert(
        RigidBodyBuilder::dynamic()
            .translation(rapier3d::math::Vector::new(xy[0], xy[1], hh))
            .can_sleep(false),
        col.friction(friction::GRIP).mass(0.1),
    );
    (b, c, hh)
}

/// Approach (from `pre` to `grasp`), close `synergy` over 0.5 s, lift 10 cm, hold 1 s.
fn run(obj: Obj, synergy: Synergy, grasp: Isometry3<f32>, pre: Isometry3<f32>) -> Outcome {
    run_at(obj, synergy, grasp, pre, 0.5)
}

/// [`run`] with approach and lift peaking at `speed` m/s.
fn run_at(
    obj: Obj,
    synergy: Synergy,
    grasp: Isometry3<f32>,
    pre: Isometry3<f32>,
    speed: f32,
) -> Outcome {
    let mut sim = Sim::new(SimConfig::default());
    let (ob, oc, hh) = add_object(&mut sim, obj, [0.5, 0.0]);
    let spec = HandSpec::default();
    let q0 = spec.synergy_targets(synergy.name(), 0.0).unwrap();
    let hand =
        Hand::build(&mut sim, &spec, &pre, Some(&q0)).expect("hand builds clear of the object");
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    let lift = Isometry3::from_parts(
        Translation3::from(grasp.translation.vector + Vector3::new(0.0, 0.0, 0.10)),
        grasp.rotation,
    );
    let mut rel0 = None;
    let steps = (4.0 / sim.dt()) as usize;
    for i in 0..steps {
        if i.is_multiple_of(24) {
            let t = sim.time();
            let (cmd, closure) = if t < 0.05 {
                (
                    WristCommand::MoveTo {
                        pose: grasp,
                        peak_speed: speed,
                    },
                    0.0,
                )
            } else if t < 1.0 {
                (WristCommand::Keep, 0.0)
            } else if t < 1.6 {
                (WristCommand::Keep, ((t - 1.0) / 0.5) as f32)
            } else if t < 1.65 {
                (
                    WristCommand::MoveTo {
                        pose: lift,
                        peak_speed: speed,
                    },
                    1.0,
                )
            } else {
                (WristCommand::Keep, 1.0)
            };
            ctl.command(t, cmd, synergy, closure);
        }
        ctl.apply(&mut sim, &hand);
        sim.step();
        let rel = sim.world.bodies[ob].translation().z - hand.wrist_pose(&sim).translation.z;
        if sim.time() >= 2.3 && rel0.is_none() {
            rel0 = Some(rel);
        }
        if std::env::var("HAND_DBG").is_ok() && i.is_multiple_of(48) {
            println!(
                "t={:.2} obj={:.3?} wrist={:.3?} contacts={:?}",
                sim.time(),
                sim.world.bodies[ob].translation(),
                hand.wrist_pose(&sim).translation.vector.as_slice(),
                hand.contacts_with(&sim, oc)
            );
        }
    }
    let o = &sim.world.bodies[ob];
    let rel = o.translation().z - hand.wrist_pose(&sim).translation.z;
    let up = o.rotation() * rapier3d::math::Vector::Z;
    let p = Retargeter::new(&spec)
        .retarget(&HandKeypoints::from_sim(&hand, &sim))
        .unwrap();
    let centre = Vector3::new(o.translation().x, o.translation().y, o.translation().z);
    Outcome {
        width: p.width,
        grasp_to_object: (p.position() - centre).norm(),
        lifted_mm: (o.translation().z - hh) * 1000.0,
        slip_mm: (rel - rel0.unwrap_or(rel)) * 1000.0,
        contacts: hand.contacts_with(&sim, oc),
        grasping: hand.is_grasping(&sim, oc),
        tilt_deg: up.z.clamp(-1.0, 1.0).acos().to_degrees(),
    }
}

fn report(name: &str, o: &Outcome) {
    println!(
        "{name}: lifted {:.1} mm, slip {:+.2} mm, tilt {:.1}°, contacts thumb/index/middle/palm {:?}, \
         retargeted width {:.1} mm, grasp point {:.1} mm from the object centre",
        o.lifted_mm,
        o.slip_mm,
        o.tilt_deg,
        o.contacts,
        o.width * 1e3,
        o.grasp_to_object * 1e3
    );
}

fn assert_held(name: &str, o: &Outcome) {
    report(name, o);
    assert!(
        o.lifted_mm > 90.0,
        "{name}: object lifted only {:.1} mm of 100",
        o.lifted_mm
    );
    assert!(
        o.grasping,
        "{name}: no thumb-opposition contact: {:?}",
        o.contacts
    );
    // Over the 1.7 s hold the object must not slide down out of the hand. The curling fingers
    // draw it a few mm towards the palm as the grasp settles (measured +1 to +3.5 mm), which
    // is allowed but bounded.
    assert!(
        o.slip_mm > -3.0 && o.slip_mm < 5.0,
        "{name}: object moved {:+.2} mm relative to the wrist while held",
        o.slip_mm
    );
}

#[test]
fn hand_pinches_and_lifts_a_5cm_box() {
    let spec = HandSpec::default();
    let c = Vector3::new(0.5, 0.0, 0.025);
    let (grasp, pre) = (
        pinch_wrist(&spec, c, 0.0, 0.0),
        pinch_wrist(&spec, c, 0.0, 0.08),
    );
    let o = run(Obj::Box5, Synergy::Pinch, grasp, pre);
    assert_held("box pinch", &o);
    assert!(o.contacts[0] > 0, "the thumb touches the box");
    assert!(
        o.contacts[1] + o.contacts[2] > 0,
        "index or middle touches the box"
    );
    // Retargeted: thumb and index tips straddle the 5 cm box.
    assert!(o.width > 0.05 && o.width < 0.08, "width {}", o.width);
    assert!(
        o.grasp_to_object < 0.03,
        "grasp point {} m from the box",
        o.grasp_to_object
    );
}

#[test]
fn box_pinch_tolerates_placement_error() {
    // A scripted human never places the hand exactly: ±1 cm along the fingers and in height,
    // and any wrist yaw relative to the box (its faces repeat every 90°, so ±45° covers all).
    let c = Vector3::new(0.5, 0.0, 0.025);
    let mut held = 0;
    let mut n = 0;
    for (dx, dz, yaw) in [
        (-0.01, -0.01, 0.0),
        (-0.01, 0.01, 0.0),
        (0.01, -0.01, 0.0),
        (0.01, 0.01, 0.0),
        (0.0, 0.0, 0.4),
        (0.0, 0.0, -0.4),
        (0.0, 0.0, 0.78),
        (0.0, 0.0, -0.78),
        (0.0, 0.0, 2.0),
    ] {
        let mut spec = HandSpec::default();
        spec.placements.pinch[0] += dx;
        spec.placements.pinch[2] += dz;
        let o = run(
            Obj::Box5,
            Synergy::Pinch,
            pinch_wrist(&spec, c, yaw, 0.0),
            pinch_wrist(&spec, c, yaw, 0.08),
        );
        report(&format!("box pinch dx {dx:+} dz {dz:+} yaw {yaw:+}"), &o);
        n += 1;
        if o.lifted_mm > 90.0 && o.slip_mm > -3.0 && o.slip_mm < 5.0 {
            held += 1;
        }
    }
    assert_eq!(held, n, "held {held} of {n}");
}

#[test]
fn hand_pinches_and_lifts_an_egg() {
    let spec = HandSpec::default();
    let c = Vector3::new(0.5, 0.0, 0.03);
    let (grasp, pre) = (
        pinch_wrist(&spec, c, 0.0, 0.0),
        pinch_wrist(&spec, c, 0.0, 0.08),
    );
    let o = run(Obj::Egg, Synergy::Pinch, grasp, pre);
    assert_held("egg pinch", &o);
    assert!(o.contacts[0] > 0, "the thumb touches the egg");
}

#[test]
fn hand_side_grasps_a_3cm_cylinder() {
    // Palm vertical facing +x, fingers along -y, thumb up; fingers at 8 cm on the 12 cm bottle.
    let spec = HandSpec::default();
    let c = Vector3::new(0.5, 0.0, 0.08);
    let (grasp, pre) = (
        side_wrist(&spec, c, 0.0, 0.0),
        side_wrist(&spec, c, 0.0, 0.06),
    );
    let o = run(Obj::Cylinder, Synergy::Lateral, grasp, pre);
    assert_held("cylinder side grasp", &o);
    let fingers = o.contacts[..3].iter().filter(|&&n| n > 0).count();
    assert!(
        fingers >= 2,
        "at least two fingers touch the cylinder: {:?}",
        o.contacts
    );
}

#[test]
fn hand_power_grasps_a_3cm_cylinder_from_another_side() {
    // Same side grasp with the power synergy, approaching along -y instead of +x.
    let mut spec = HandSpec::default();
    spec.placements.side[2] -= 0.008;
    let c = Vector3::new(0.5, 0.0, 0.08);
    let yaw = -std::f32::consts::FRAC_PI_2;
    let (grasp, pre) = (
        side_wrist(&spec, c, yaw, 0.0),
        side_wrist(&spec, c, yaw, 0.06),
    );
    let o = run(Obj::Cylinder, Synergy::Power, grasp, pre);
    assert_held("cylinder power grasp", &o);
    let fingers = o.contacts[..3].iter().filter(|&&n| n > 0).count();
    assert!(
        fingers >= 3,
        "thumb, index and middle touch the cylinder: {:?}",
        o.contacts
    );
}

#[test]
fn flat_hand_pushes_a_box_along_the_table() {
    // Palm vertical facing +x, fingers along -y, thumb up: the push-plate posture.
    let r = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
        nalgebra::Matrix3::from_columns(&[
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ]),
    ));
    let mut sim = Sim::new(SimConfig::default());
    let (ob, _, _) = add_object(&mut sim, Obj::Box5, [0.5, 0.0]);
    let spec = HandSpec::default();
    let start = Isometry3::from_parts(Translation3::new(0.40, 0.045, 0.05), r);
    let end = Isometry3::from_parts(Translation3::new(0.55, 0.045, 0.05), r);
    let flat = spec.synergy_targets("flat", 0.0).unwrap();
    let hand = Hand::build(&mut sim, &spec, &start, Some(&flat)).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    ctl.command(
        0.0,
        WristCommand::MoveTo {
            pose: end,
            peak_speed: 0.3,
        },
        Synergy::Flat,
        0.0,
    );
    for _ in 0..(2.0 / sim.dt()) as usize {
        ctl.apply(&mut sim, &hand);
        sim.step();
    }
    let p = sim.world.bodies[ob].translation();
    let up = sim.world.bodies[ob].rotation() * rapier3d::math::Vector::Z;
    let tilt = up.z.clamp(-1.0, 1.0).acos().to_degrees();
    println!(
        "flat push: box moved {:.1} mm along x, {:+.1} mm along y, tilt {tilt:.1}°",
        (p.x - 0.5) * 1e3,
        p.y * 1e3
    );
    // Palm face ends at x = 0.55 + 0.013, so the box centre ends near 0.588.
    assert!(p.x - 0.5 > 0.07, "box pushed only {:.3} m", p.x - 0.5);
    assert!(p.y.abs() < 0.02, "box drifted {:.3} m sideways", p.y);
    assert!(tilt < 10.0, "box tipped {tilt}°");
}

#[test]
fn box_pinch_holds_through_a_1_m_per_s_lift() {
    // Human speed: approach and lift peak at 1 m/s. The 10 cm lift then takes 0.19 s and peaks
    // at 5.77·L/T² ≈ 16 m/s² (1.7 g) of acceleration, on a box held by friction alone.
    let spec = HandSpec::default();
    let c = Vector3::new(0.5, 0.0, 0.025);
    let (grasp, pre) = (
        pinch_wrist(&spec, c, 0.0, 0.0),
        pinch_wrist(&spec, c, 0.0, 0.08),
    );
    let o = run_at(Obj::Box5, Synergy::Pinch, grasp, pre, 1.0);
    assert_held("box pinch, 1 m/s lift", &o);
}

#[test]
fn side_grasp_and_egg_pinch_tolerate_placement_error() {
    // ±1 cm along the fingers and across them, and an arbitrary approach direction.
    let offsets = [
        (-0.01, 0.0, 0.0),
        (0.01, 0.0, 0.0),
        (0.0, -0.01, 0.0),
        (0.0, 0.01, 0.0),
        (0.0, 0.0, 2.5),
    ];
    let mut failures = Vec::new();
    for (dx, dy, yaw) in offsets {
        let mut spec = HandSpec::default();
        spec.placements.side[0] += dx;
        spec.placements.side[1] += dy;
        spec.placements.pinch[0] += dx;
        spec.placements.pinch[1] += dy;
        let bottle = Vector3::new(0.5, 0.0, 0.08);
        let egg = Vector3::new(0.5, 0.0, 0.03);
        for (name, o) in [
            (
                "cylinder side grasp",
                run(
                    Obj::Cylinder,
                    Synergy::Lateral,
                    side_wrist(&spec, bottle, yaw, 0.0),
                    side_wrist(&spec, bottle, yaw, 0.06),
                ),
            ),
            (
                "egg pinch",
                run(
                    Obj::Egg,
                    Synergy::Pinch,
                    pinch_wrist(&spec, egg, yaw, 0.0),
                    pinch_wrist(&spec, egg, yaw, 0.08),
                ),
            ),
        ] {
            let label = format!("{name} dx {dx:+} dy {dy:+} yaw {yaw}");
            report(&label, &o);
            if !(o.lifted_mm > 90.0 && o.slip_mm > -3.0 && o.slip_mm < 5.0 && o.grasping) {
                failures.push(label);
            }
        }
    }
    assert!(failures.is_empty(), "dropped: {failures:?}");
}
