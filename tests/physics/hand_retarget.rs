//! Retargeting hand keypoints into the unified `Proprio` (issue 3 must-show "Retargeting").

use chacha20::ChaCha8Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use xdiffusion::embodiment::hand::*;
use xdiffusion::embodiment::keypoints::{
    GripperKeypoints, HandKeypoints, NUM_HAND_KEYPOINTS, PALM_KEYPOINTS,
};
use xdiffusion::embodiment::proprio::MAX_WIDTH;
use xdiffusion::embodiment::retarget::Retargeter;
use xdiffusion::sim::{Sim, SimConfig};

fn top_down(p: [f32; 3]) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), palm_rest_rotation())
}

/// Smallest distance between the colliders of the thumb's last body and of the index's last
/// two bodies.
fn free_gap(sim: &Sim, hand: &Hand) -> f32 {
    let w = &sim.world;
    let cols = |finger: usize, last: usize| -> Vec<rapier3d::prelude::ColliderHandle> {
        let b = hand.finger_bodies(finger);
        b[b.len() - last..]
            .iter()
            .flat_map(|&h| w.bodies[h].colliders().to_vec())
            .collect()
    };
    let mut best = f32::INFINITY;
    for t in cols(0, 1) {
        for i in cols(1, 2) {
            let (a, b) = (&w.colliders[t], &w.colliders[i]);
            let d = parry3d::query::distance(a.position(), a.shape(), b.position(), b.shape())
                .unwrap()
                .distance;
            best = best.min(d);
        }
    }
    best
}

#[test]
fn a_known_pinch_retargets_to_its_grasp_point_width_and_top_down_frame() {
    let spec = HandSpec::default();
    // The wrist of a top-down grasp: the Panda's top-down TCP frame (approach −z, opening +x
    // world) less the hand-to-grasp rotation, which pitches the grasp frame along the pads of
    // a reference pinch. Kabsch must recover the wrist from the simulated palm to give it back.
    let top_down_tcp =
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
            nalgebra::Matrix3::from_columns(&[Vector3::y(), Vector3::x(), -Vector3::z()]),
        ));
    let wrist = Isometry3::from_parts(
        Translation3::new(0.42, -0.05, 0.15),
        top_down_tcp * Retargeter::new(&spec).grasp_rotation().inverse(),
    );
    let q = spec.synergy_targets("pinch", 0.6).unwrap();
    // Ground truth from the spec's FK, independent of rapier: the grasp point is midway
    // between the pads, each the centre of a fingertip's rounded end, one distal-phalanx
    // radius back from the tip keypoint along the phalanx (keypoints 3–4 thumb, 7–8 index).
    let truth = HandKeypoints::from_model(&spec, &wrist, &q);
    let pad = |dip: usize, tip: usize, r: f32| {
        let (a, b) = (truth.0[dip], truth.0[tip]);
        b - (b - a).normalize() * r
    };
    let thumb = pad(3, 4, spec.phalanx_radius("thumb", 0));
    let index = pad(7, 8, spec.phalanx_radius("index", 0));
    let want_pos = (thumb + index) / 2.0;

    let mut sim = Sim::new(SimConfig::default());
    let hand = Hand::build(&mut sim, &spec, &wrist, Some(&q)).unwrap();
    // The width is the free gap between the finger surfaces, as the Panda's is between its
    // pads, less the pads' inset. Ground truth: rapier's own colliders of the thumb's distal phalanx and the index's
    // middle and distal phalanges, measured by parry (the retargeter sees keypoints only).
    // The retargeter reads it as the Panda's jaw would, less the jaw's pad inset.
    let gap = free_gap(&sim, &hand);
    assert!(gap > 0.02 && gap < MAX_WIDTH, "pinch width {gap}");
    let want_width = gap - xdiffusion::embodiment::retarget::JAW_PAD_INSET;
    let kp = HandKeypoints::from_sim(&hand, &sim);
    let p = Retargeter::new(&spec).retarget(&kp).unwrap();
    let pos_err = (p.position() - want_pos).norm();
    let width_err = (p.width - want_width).abs();
    println!(
        "known pinch: grasp point error {:.4} mm, width {:.2} mm (error {:.4} mm)",
        pos_err * 1e3,
        p.width * 1e3,
        width_err * 1e3
    );
    assert!(pos_err <= 1e-3, "grasp point off by {pos_err} m");
    assert!(width_err <= 1e-3, "width off by {width_err} m");

    // Palm down, fingers along +x world: the Panda's top-down TCP convention.
    let r = p.rotation();
    let z = r * Vector3::z();
    let y = r * Vector3::y();
    assert!(
        (z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-4,
        "approach axis {z:?}"
    );
    assert!(
        (y - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-4,
        "opening axis {y:?}"
    );
    // And the opening really runs (mostly) along y: thumb → index in the grasp frame.
    let d = r.inverse() * (index - thumb);
    assert!(
        d.y > 0.0 && d.y.abs() > d.x.abs(),
        "thumb→index in grasp frame {d:?}"
    );
}

#[test]
fn the_grasp_frame_turns_with_the_wrist() {
    let spec = HandSpec::default();
    let rt = Retargeter::new(&spec);
    let q = spec.synergy_targets("lateral", 0.3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..50 {
        let turn = UnitQuaternion::from_euler_angles(
            rng.random_range(-1.6..1.6),
            rng.random_range(-1.0..1.0),
            rng.random_range(-3.1..3.1),
        );
        let wrist = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.2),
            turn * palm_rest_rotation(),
        );
        let kp = HandKeypoints::from_model(&spec, &wrist, &q);
        let frame = rt.hand_frame(&kp).unwrap();
        assert!(frame.rotation.angle_to(&wrist.rotation) < 1e-4);
        let top = rt
            .retarget(&HandKeypoints::from_model(
                &spec,
                &top_down([0.5, 0.0, 0.2]),
                &q,
            ))
            .unwrap();
        let p = rt.retarget(&kp).unwrap();
        // Same hand shape, rotated wrist: the grasp orientation rotates by the same turn.
        assert!((turn * top.rotation()).angle_to(&p.rotation()) < 1e-3);
    }
}

#[test]
fn an_open_hand_retargets_to_a_fully_open_gripper() {
    let spec = HandSpec::default();
    let kp = HandKeypoints::from_model(
        &spec,
        &top_down([0.4, 0.0, 0.2]),
        &spec.synergy_targets("open", 0.0).unwrap(),
    );
    let p = Retargeter::new(&spec).retarget(&kp).unwrap();
    assert_eq!(p.width, MAX_WIDTH);
}

#[test]
fn degenerate_keypoints_give_a_typed_error() {
    let spec = HandSpec::default();
    let kp = HandKeypoints([Vector3::new(0.1, 0.2, 0.3); NUM_HAND_KEYPOINTS]);
    assert!(Retargeter::new(&spec).retarget(&kp).is_err());
    let mut kp = HandKeypoints::from_model(&spec, &top_down([0.4, 0.0, 0.2]), &[0.0; 10]);
    kp.0[0].x = f32::NAN;
    assert!(Retargeter::new(&spec).retarget(&kp).is_err());
}

fn percentile(v: &mut [f32], p: f32) -> f32 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f32 * p).round() as usize]
}

#[test]
fn retargeting_error_with_5mm_keypoint_noise() {
    const N: usize = 4000;
    let spec = HandSpec::default();
    let rt = Retargeter::new(&spec);
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let (mut pos, mut rot, mut width) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..N {
        let turn = UnitQuaternion::from_euler_angles(
            rng.random_range(-1.6..1.6),
            rng.random_range(-0.8..0.8),
            rng.random_range(-3.1..3.1),
        );
        let wrist = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(0.3..0.7),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.1..0.3),
            ),
            turn * palm_rest_rotation(),
        );
        let syn = [Synergy::Pinch, Synergy::Lateral, Synergy::Power][rng.random_range(0..3)];
        let q = spec
            .synergy_targets(syn.name(), rng.random_range(0.3..0.7))
            .unwrap();
        let clean = HandKeypoints::from_model(&spec, &wrist, &q);
        let noisy = clean.with_noise(5.0, &mut rng);
        let a = rt.retarget(&clean).unwrap();
        let b = rt.retarget(&noisy).unwrap();
        pos.push((a.position() - b.position()).norm() * 1e3);
        rot.push(a.rotation().angle_to(&b.rotation()).to_degrees());
        width.push((a.width - b.width).abs() * 1e3);
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    let (mp, mr, mw) = (mean(&pos), mean(&rot), mean(&width));
    let (pp, pr, pw) = (
        percentile(&mut pos, 0.95),
        percentile(&mut rot, 0.95),
        percentile(&mut width, 0.95),
    );
    println!("retargeting error at 5 mm keypoint noise over {N} poses (seed 2026):");
    println!("  grasp point  mean {mp:.2} mm, p95 {pp:.2} mm");
    println!("  orientation  mean {mr:.2} deg, p95 {pr:.2} deg");
    println!("  width        mean {mw:.2} mm, p95 {pw:.2} mm");
    // The grasp point is the midpoint of the pads, each a fingertip radius r back from its tip
    // along the distal phalanx (length l, a = r / l). To first order in the noise a pad moves
    // with its tip along the phalanx, and by (1 − a)·tip + a·(distal joint) across it, so its
    // error has variance σ² along and σ²((1 − a)² + a²) on each axis across; the midpoint of two
    // independent pads then has RMS error σ·√((1 + s_thumb + s_index) / 2), s = (1 − a)² + a²
    // (σ·√(3/2) = 6.12 mm for tip midpoints, a = 0).
    let sigma_mm = 5.0f32;
    let canon = HandKeypoints::from_model(&spec, &Isometry3::identity(), &[0.0; 10]);
    let s_pad = |name: &str, dip: usize, tip: usize| {
        let r = spec.phalanx_radius(name, 0);
        let a = r / (canon.0[tip] - canon.0[dip]).norm();
        (1.0 - a).powi(2) + a * a
    };
    let rms_pos_pred =
        sigma_mm * ((1.0 + s_pad("thumb", 3, 4) + s_pad("index", 7, 8)) / 2.0).sqrt();
    let rms_pos = (pos.iter().map(|x| x * x).sum::<f32>() / N as f32).sqrt();
    println!("  grasp point  rms {rms_pos:.2} mm, first-order prediction {rms_pos_pred:.2} mm");
    assert!(
        (rms_pos / rms_pos_pred - 1.0).abs() < 0.05,
        "rms grasp point error {rms_pos} mm against {rms_pos_pred} mm"
    );
    // Width = a distance between two noisy points: |error| ≈ |N(0, 5√2 mm)|, mean 5.64 mm
    // (clamping to [0, 80] mm can only shrink it).
    assert!(mw < 6.2, "mean width error {mw} mm");
    // Orientation: small-angle Kabsch theory gives a rotation-error covariance σ²·J⁻¹, with J
    // the inertia tensor Σ(|r|²I − rrᵀ) of the centred canonical palm keypoints. The palm
    // points lie nearly in one plane, so the roll about the finger axis is the weak direction.
    let pts: Vec<Vector3<f64>> = PALM_KEYPOINTS
        .iter()
        .map(|&i| canon.0[i].cast::<f64>())
        .collect();
    let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let mut j = nalgebra::Matrix3::<f64>::zeros();
    for p in &pts {
        let r = p - c;
        j += nalgebra::Matrix3::identity() * r.norm_squared() - r * r.transpose();
    }
    let sigma = 5e-3;
    let rms_pred = (sigma * sigma * j.try_inverse().unwrap().trace())
        .sqrt()
        .to_degrees() as f32;
    let rms = (rot.iter().map(|x| x * x).sum::<f32>() / N as f32).sqrt();
    println!("  orientation  rms {rms:.2} deg, small-angle prediction {rms_pred:.2} deg");
    assert!(
        (rms / rms_pred - 1.0).abs() < 0.1,
        "orientation rms {rms}° vs predicted {rms_pred}°"
    );
}

#[test]
fn keypoint_noise_is_seeded() {
    let spec = HandSpec::default();
    let kp = HandKeypoints::from_model(&spec, &top_down([0.4, 0.0, 0.2]), &[0.0; 10]);
    let a = kp.with_noise(5.0, &mut ChaCha8Rng::seed_from_u64(9));
    let b = kp.with_noise(5.0, &mut ChaCha8Rng::seed_from_u64(9));
    let c = kp.with_noise(5.0, &mut ChaCha8Rng::seed_from_u64(10));
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(kp.with_noise(0.0, &mut ChaCha8Rng::seed_from_u64(9)), kp);
}

#[test]
fn gripper_keypoints_round_trip_to_the_tcp_pose() {
    let tcp = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.2),
        UnitQuaternion::from_euler_angles(3.0, 0.2, -0.7),
    );
    // Open, half open and fully closed (all three tip points coincide).
    for w in [0.08, 0.05, 0.0] {
        let left = (tcp * nalgebra::Point3::new(0.0, w / 2.0, 0.0)).coords;
        let right = (tcp * nalgebra::Point3::new(0.0, -w / 2.0, 0.0)).coords;
        let kp = GripperKeypoints::new(&tcp, left, right);
        let p = kp.to_proprio().unwrap();
        assert!((p.position() - tcp.translation.vector).norm() < 1e-6);
        assert!(p.rotation().angle_to(&tcp.rotation) < 1e-4, "width {w}");
        assert!((p.width - w).abs() < 1e-6);
    }
}
