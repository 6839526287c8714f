//! FK of the loaded URDF against an independent Craig-convention DH implementation.
//!
//! The DH table is frankaemika's `control_parameters.rst`; the hand is the
//! flange rotated by −π/4 about z, the TCP 0.1034 m beyond the hand.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;
use xdiffusion::embodiment::panda::{N_JOINTS, Panda, PandaModel, Q, robot::isometry};
use xdiffusion::sim::{Sim, SimConfig};

const DH: [(f64, f64, f64); 8] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -FRAC_PI_2),
    (0.0, 0.316, FRAC_PI_2),
    (0.0825, 0.0, FRAC_PI_2),
    (-0.0825, 0.384, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.088, 0.0, FRAC_PI_2),
    (0.0, 0.107, 0.0),
];

/// T_i = Rx(α) Tx(a) Rz(θ) Tz(d), then the hand and the TCP.
fn dh_tcp(q: &Q) -> Isometry3<f64> {
    let mut t = Isometry3::identity();
    for (i, (a, d, alpha)) in DH.iter().enumerate() {
        let th = if i < 7 { q[i] } else { 0.0 };
        t = t
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), *alpha)
            * Translation3::new(*a, 0.0, 0.0)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th)
            * Translation3::new(0.0, 0.0, *d);
    }
    t * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4)
        * Translation3::new(0.0, 0.0, 0.1034)
}

fn random_q(rng: &mut impl RngExt, model: &PandaModel) -> Q {
    std::array::from_fn(|i| rng.random_range(model.limits.lower[i]..model.limits.upper[i]))
}

fn assert_close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol_m: f64, tol_rad: f64, what: &str) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = (a.rotation.inverse() * b.rotation).angle();
    assert!(dp <= tol_m, "{what}: position differs by {dp:.3e} m");
    assert!(dr <= tol_rad, "{what}: orientation differs by {dr:.3e} rad");
}

#[test]
fn urdf_chain_fk_matches_craig_dh_at_200_random_configurations() {
    let model = PandaModel::embedded();
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(7);
    for k in 0..200 {
        let q = random_q(&mut rng, &model);
        assert_close(
            &model.chain.fk(&q),
            &dh_tcp(&q),
            1e-5,
            1e-5,
            &format!("config {k}"),
        );
    }
}

#[test]
fn rapier_multibody_fk_matches_craig_dh_at_100_random_configurations() {
    let model = Arc::new(PandaModel::embedded());
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(11);
    let mut sim = Sim::new(SimConfig {
        table: false,
        ..Default::default()
    });
    let panda = Panda::insert(&mut sim, model.clone(), &PandaModel::home(), 0.08);
    for k in 0..100 {
        let q = random_q(&mut rng, &model);
        panda.set_configuration(&mut sim, &q, 0.08);
        let measured = panda.q(&sim);
        for i in 0..N_JOINTS {
            assert!(
                (measured[i] - q[i]).abs() < 1e-6,
                "joint {i} reads {}",
                measured[i]
            );
        }
        // rapier stores poses in f32: 1e-5 is a few ulps at 1 m.
        assert_close(
            &panda.tcp_pose(&sim),
            &dh_tcp(&q),
            1e-5,
            1e-5,
            &format!("config {k}"),
        );
    }
    let _ = isometry;
}

#[test]
fn jacobian_matches_finite_differences_of_fk() {
    let model = PandaModel::embedded();
    let q = [0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.5];
    let (x0, j) = model.chain.jacobian(&q);
    let h = 1e-6;
    for i in 0..N_JOINTS {
        let mut qp = q;
        qp[i] += h;
        let x1 = model.chain.fk(&qp);
        let d = xdiffusion::embodiment::panda::kinematics::pose_error(&x1, &x0) / h;
        for r in 0..6 {
            assert!(
                (d[r] - j[(r, i)]).abs() < 1e-5,
                "J[{r},{i}] = {} vs {}",
                j[(r, i)],
                d[r]
            );
        }
    }
}
