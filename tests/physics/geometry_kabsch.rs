//! Kabsch and the 6D rotation representation (issue 3 must-show "Kabsch").

use chacha20::ChaCha8Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use xdiffusion::geometry::{KabschError, kabsch, kabsch_f64, quat_from_rot6, rot6_from_quat};

fn random_rigid(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let angle = rng.random_range(-3.1..3.1);
    let t = Vector3::new(
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
    );
    Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(axis.normalize() * angle),
    )
}

#[test]
fn kabsch_recovers_random_rigid_transforms() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let n = rng.random_range(3..30);
        let pts: Vec<Vector3<f64>> = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        let t = random_rigid(&mut rng);
        let moved: Vec<_> = pts
            .iter()
            .map(|p| t.transform_vector(p) + t.translation.vector)
            .collect();
        let fit = kabsch_f64(&pts, &moved).unwrap();
        let rot_err = fit.rotation.angle_to(&t.rotation);
        let tr_err = (fit.translation.vector - t.translation.vector).norm();
        worst = worst.max(rot_err).max(tr_err);
    }
    println!("kabsch f64: worst rotation/translation error over 200 random cases {worst:.2e}");
    assert!(worst <= 1e-6, "worst error {worst:e}");
}

#[test]
fn kabsch_f32_recovers_within_1e_6() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: f32 = 0.0;
    for _ in 0..200 {
        let pts: Vec<Vector3<f32>> = (0..8)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                )
            })
            .collect();
        let t = random_rigid(&mut rng).cast::<f32>();
        let moved: Vec<Vector3<f32>> = pts
            .iter()
            .map(|p| (t * nalgebra::Point3::from(*p)).coords)
            .collect();
        let fit = kabsch(&pts, &moved).unwrap();
        for (p, q) in pts.iter().zip(&moved) {
            worst = worst.max(((fit * nalgebra::Point3::from(*p)).coords - q).norm());
        }
    }
    println!("kabsch f32: worst point residual {worst:.2e} m");
    assert!(worst <= 1e-6, "worst residual {worst:e}");
}

#[test]
fn kabsch_never_returns_a_reflection() {
    let pts = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
    ];
    let mirrored: Vec<_> = pts.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
    let fit = kabsch_f64(&pts, &mirrored).unwrap();
    assert!((fit.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
}

#[test]
fn kabsch_too_few_points_is_a_typed_error() {
    let a = [Vector3::new(0.0f64, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
    assert_eq!(kabsch_f64(&a, &a), Err(KabschError::TooFewPoints(2)));
    assert_eq!(kabsch_f64(&[], &[]), Err(KabschError::TooFewPoints(0)));
    assert_eq!(
        kabsch_f64(&a, &a[..1]),
        Err(KabschError::LengthMismatch { from: 2, to: 1 })
    );
}

#[test]
fn kabsch_collinear_or_coincident_points_are_a_typed_error() {
    let line: Vec<Vector3<f64>> = (0..5)
        .map(|i| Vector3::new(i as f64, 2.0 * i as f64, -(i as f64)))
        .collect();
    assert!(matches!(
        kabsch_f64(&line, &line),
        Err(KabschError::Degenerate { .. })
    ));
    let same = vec![Vector3::new(1.0, 1.0, 1.0); 4];
    assert!(matches!(
        kabsch_f64(&same, &same),
        Err(KabschError::Degenerate { .. })
    ));
    // Collinear target with a fine source is degenerate as well.
    let tri = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
    ];
    let col = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(2.0, 0.0, 0.0),
    ];
    assert!(matches!(
        kabsch_f64(&tri, &col),
        Err(KabschError::Degenerate { .. })
    ));
}

#[test]
fn kabsch_non_finite_input_is_a_typed_error() {
    let mut a = vec![
        Vector3::new(0.0f32, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
    ];
    let b = a.clone();
    a[1].y = f32::NAN;
    assert_eq!(kabsch(&a, &b), Err(KabschError::NonFinite { index: 1 }));
}

proptest! {
    #[test]
    fn rot6_round_trip(ax in -1.0f32..1.0, ay in -1.0f32..1.0, az in -1.0f32..1.0, angle in -3.1f32..3.1) {
        let axis = Vector3::new(ax, ay, az);
        prop_assume!(axis.norm() > 1e-3);
        let q = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
        let back = quat_from_rot6(&rot6_from_quat(&q));
        prop_assert!(back.angle_to(&q) < 1e-5, "angle error {}", back.angle_to(&q));
    }

    #[test]
    fn rot6_of_any_non_parallel_pair_is_a_rotation(v in proptest::array::uniform6(-1.0f32..1.0)) {
        let a = Vector3::new(v[0], v[1], v[2]);
        let b = Vector3::new(v[3], v[4], v[5]);
        prop_assume!(a.norm() > 1e-2 && a.normalize().cross(&b).norm() > 1e-2);
        let q = quat_from_rot6(&v);
        let m = q.to_rotation_matrix();
        prop_assert!((m.matrix().determinant() - 1.0).abs() < 1e-4);
        // Gram–Schmidt keeps the first column's direction.
        let c0 = m.matrix().column(0).into_owned();
        prop_assert!((c0 - a.normalize()).norm() < 1e-4);
        // And the representation of that rotation is a fixed point.
        let again = quat_from_rot6(&rot6_from_quat(&q));
        prop_assert!(again.angle_to(&q) < 1e-5);
    }
}
