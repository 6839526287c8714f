//! The Cartesian controller: tracking, limits and reachability, checked on every physics step.

mod common;

use common::LimitMonitor;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;
use xdiffusion::embodiment::panda::{
    CartesianController, CartesianTarget, ControllerConfig, Panda, PandaModel,
};
use xdiffusion::sim::{Sim, SimConfig};

fn setup() -> (Sim, Panda, CartesianController) {
    let mut sim = Sim::new(SimConfig::default());
    let panda = Panda::insert(
        &mut sim,
        Arc::new(PandaModel::embedded()),
        &PandaModel::home(),
        0.08,
    );
    let ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
    (sim, panda, ctrl)
}

/// A TCP pose pointing straight down (TCP z along world −z).
fn top_down(p: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

#[test]
fn tracks_a_cartesian_circle_of_10_cm_at_0_2_m_per_s_within_5_mm_rms() {
    let (mut sim, panda, mut ctrl) = setup();
    let mut mon = LimitMonitor::default();
    let (r, v) = (0.1, 0.2);
    let centre = Vector3::new(0.45, 0.0, 0.35);
    let start = centre + Vector3::new(r, 0.0, 0.0);
    // Move to the start of the circle and settle.
    for _ in 0..20 {
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget {
                tcp: top_down(start),
                width: 0.08,
            },
            |s, _| mon.check(&panda, s),
        );
    }
    // Ramp the angular speed up over 1 s, then run two full laps and measure those.
    let omega = v / r;
    let (mut phase, mut sq, mut n, mut max) = (0.0f64, 0.0, 0usize, 0.0f64);
    let lap = 2.0 * std::f64::consts::PI / omega;
    let steps = ((1.0 + 2.0 * lap) / 0.1).round() as usize;
    for k in 0..steps {
        let t = (k + 1) as f64 * 0.1;
        phase += omega * (t / 1.0).min(1.0) * 0.1;
        let p = centre + Vector3::new(r * phase.cos(), r * phase.sin(), 0.0);
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget {
                tcp: top_down(p),
                width: 0.08,
            },
            |s, c| {
                mon.check(&panda, s);
                if t > 1.0 {
                    let e = c.status().pos_error;
                    sq += e * e;
                    n += 1;
                    max = max.max(e);
                }
            },
        );
        assert!(ctrl.status().reachable);
    }
    let rms = (sq / n as f64).sqrt();
    println!(
        "circle tracking: RMS {:.2} mm, max {:.2} mm over {n} steps",
        rms * 1e3,
        max * 1e3
    );
    assert!(rms <= 0.005, "RMS TCP error {:.2} mm", rms * 1e3);
}

#[test]
fn a_target_needing_twice_the_velocity_limit_is_followed_at_the_limit() {
    let (mut sim, panda, mut ctrl) = setup();
    let mut mon = LimitMonitor::default();
    // Swing the TCP about the base axis at twice what joint 1's 2.175 rad/s allows: each 0.1 s
    // target is 0.435 rad further round.
    let model = panda.model.clone();
    let q0 = PandaModel::home();
    let limit = model.limits.velocity[0];
    let mut q_target = q0;
    for _ in 0..12 {
        q_target[0] += 2.0 * limit * 0.1;
        let tcp = model.chain.fk(&q_target);
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget { tcp, width: 0.08 },
            |s, _| mon.check(&panda, s),
        );
    }
    let r = mon.max_velocity_ratio[0];
    println!("joint 1 peak speed: {:.1}% of its limit", 100.0 * r);
    assert!(
        r >= 0.95,
        "joint 1 should run at its limit, reached {:.1}%",
        100.0 * r
    );
    assert!(r <= 1.01, "joint 1 exceeded its limit: {:.1}%", 100.0 * r);
}

#[test]
fn a_target_1_2_m_from_the_base_is_reported_unreachable_and_limits_hold() {
    let (mut sim, panda, mut ctrl) = setup();
    let mut mon = LimitMonitor::default();
    let far = top_down(Vector3::new(1.2, 0.0, 0.1));
    for _ in 0..30 {
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget {
                tcp: far,
                width: 0.08,
            },
            |s, _| mon.check(&panda, s),
        );
        assert!(
            !ctrl.status().reachable,
            "1.2 m must be reported unreachable"
        );
    }
    // The arm stretched towards it within its limits, and is honestly far from it.
    let err = (panda.tcp_pose(&sim).translation.vector - far.translation.vector).norm();
    assert!(err > 0.2, "TCP ended {err:.3} m from an unreachable target");
    let ik = panda.model.chain.ik(
        &far,
        &panda.model.limits,
        &[PandaModel::home()],
        &Default::default(),
    );
    assert!(ik.is_err());
    assert!(ik.unwrap_err().to_string().contains("unreachable"));
}

#[test]
fn a_wrist_rotation_past_joint_7_range_stops_at_the_limit() {
    let (mut sim, panda, mut ctrl) = setup();
    let mut mon = LimitMonitor::default();
    // A human can keep turning the wrist; the Panda's joint 7 stops at ±2.8973 rad.
    let start = panda.model.chain.fk(&PandaModel::home());
    let mut hit_limit = false;
    for k in 1..=25 {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.25 * k as f64);
        let tcp = Isometry3::from_parts(start.translation, start.rotation * turn);
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget { tcp, width: 0.08 },
            |s, c| {
                mon.check(&panda, s);
                hit_limit |= c.status().position_limited;
            },
        );
    }
    assert!(hit_limit, "the wrist should have reached a position limit");
}
