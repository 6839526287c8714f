//! The closed pinch in free air: thumb–index tip distance, and the free gap between the two
//! distal phalanges (segment distance minus capsule radii), per closure.
//! `cargo run --release --example dev_pinch`
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use xdiffusion::embodiment::hand::*;
use xdiffusion::embodiment::keypoints::HandKeypoints;
use xdiffusion::embodiment::retarget::Retargeter;
use xdiffusion::sim::{Sim, SimConfig};

fn seg_dist(a0: Vector3<f32>, a1: Vector3<f32>, b0: Vector3<f32>, b1: Vector3<f32>) -> f32 {
    // Brute force is plenty for a probe.
    let mut best = f32::MAX;
    for i in 0..=50 {
        let p = a0 + (a1 - a0) * (i as f32 / 50.0);
        for j in 0..=50 {
            let q = b0 + (b1 - b0) * (j as f32 / 50.0);
            best = best.min((p - q).norm());
        }
    }
    best
}

fn main() {
    let syn = match std::env::args().nth(1).as_deref() {
        Some("lateral") => Synergy::Lateral,
        Some("power") => Synergy::Power,
        _ => Synergy::Pinch,
    };
    let mut sim = Sim::new(SimConfig::default());
    let spec = HandSpec::default();
    let pose = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.5),
        UnitQuaternion::from_euler_angles(std::f32::consts::PI, 0.0, 0.0),
    );
    let q0 = spec.synergy_targets(syn.name(), 0.0).unwrap();
    let hand = Hand::build(&mut sim, &spec, &pose, Some(&q0)).unwrap();
    let mut ctl = HandController::new(&hand, &sim, HandControlConfig::default());
    for c in [0.0f32, 0.25, 0.5, 0.75, 1.0] {
        for _ in 0..240 {
            ctl.command(sim.time(), WristCommand::Keep, syn, c);
            ctl.apply(&mut sim, &hand);
            sim.step();
        }
        let kp = HandKeypoints::from_sim(&hand, &sim);
        let k = &kp.0;
        let tip = (k[4] - k[8]).norm();
        let seg = seg_dist(k[3], k[4], k[7], k[8]);
        let seg_mid = seg_dist(k[3], k[4], k[6], k[8]);
        let gap = Retargeter::new(&spec).pinch_gap(&kp);
        println!(
            "{:?} closure {c:.2}: tip dist {:.1} mm, distal-distal {:.1} mm, thumb-distal to index (pip..tip) {:.1} mm, free gap {:.1} mm",
            syn,
            tip * 1e3,
            seg * 1e3,
            seg_mid * 1e3,
            gap * 1e3
        );
    }
}
