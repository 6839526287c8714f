//! The Cartesian controller: tracking, limits and reachability, checked on every physics step.

use crate::common::LimitMonitor;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;
use xdiffusion::embodiment::panda::limits::OPERATING_TCP_SPEED;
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
    let (mut sim, panda, _) = setup();
    // The joint limit alone: the operating TCP speed cap would bind first (the swing moves
    // the TCP at ≈ 1 m/s), so it is lifted to leave the hardware limits.
    let config = ControllerConfig {
        tcp_speed_limit: f64::INFINITY,
        ..Default::default()
    };
    let mut ctrl = CartesianController::new(&panda, &sim, config);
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

#[test]
fn a_far_target_is_followed_at_the_operating_tcp_speed_limit_and_not_overshot() {
    // A target 0.4 m away, sent at once (a policy's or a fast human's jump): the TCP runs at
    // the operating limit, measured at physics rate, and brakes onto the target. Before the
    // braking gain the capped reference arrived at full speed, overshot by 2.5 cm under the
    // joint acceleration limits and swung back at 0.33 m/s, above the limit.
    let (mut sim, panda, mut ctrl) = setup();
    let mut mon = LimitMonitor::default();
    let start = panda.tcp_pose(&sim);
    let mut goal = start;
    goal.translation.vector += Vector3::new(0.1, 0.3, -0.25).normalize() * 0.4;
    let dt = sim.dt() as f64;
    let (mut prev, mut peak, mut limited, mut overshoot) =
        (start.translation.vector, 0.0f64, false, 0.0f64);
    let dir = (goal.translation.vector - start.translation.vector).normalize();
    for _ in 0..30 {
        ctrl.run_control_step(
            &panda,
            &mut sim,
            CartesianTarget {
                tcp: goal,
                width: 0.08,
            },
            |s, c| {
                mon.check(&panda, s);
                let p = panda.tcp_pose(s).translation.vector;
                peak = peak.max((p - prev).norm() / dt);
                prev = p;
                limited |= c.status().tcp_speed_limited;
                overshoot = overshoot.max((p - goal.translation.vector).dot(&dir));
            },
        );
    }
    let err = (panda.tcp_pose(&sim).translation.vector - goal.translation.vector).norm();
    println!(
        "0.4 m jump: peak TCP speed {peak:.3} m/s (limit {OPERATING_TCP_SPEED}), overshoot \
         {:.1} mm, final error {:.2} mm",
        overshoot * 1e3,
        err * 1e3
    );
    assert!(limited, "the TCP speed limit should have bound");
    assert!(peak <= 1.02 * OPERATING_TCP_SPEED, "TCP peak {peak:.3} m/s");
    assert!(
        peak >= 0.8 * OPERATING_TCP_SPEED,
        "TCP peak only {peak:.3} m/s"
    );
    assert!(
        overshoot < 0.005,
        "overshot the target by {:.1} mm",
        overshoot * 1e3
    );
    assert!(err < 0.002, "ended {:.1} mm from the target", err * 1e3);
}
