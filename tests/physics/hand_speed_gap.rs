//! The speed gap made physical (issue 3, docs/design.md §5): a human reach at speed ratio 3 has a
//! peak wrist speed at least 3× what the Panda follows when the same retargeted path is replayed
//! through its controller and limits. Both speeds are measured from the sim at physics rate.
//!
//! `cargo test --release --test physics -- --nocapture hand_speed_gap::` prints both per reach.

use crate::common::LimitMonitor;
use nalgebra::{Isometry3, Vector3};
use std::sync::Arc;
use xdiffusion::embodiment::Proprio;
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::hand::{Hand, HandController, HandSpec, Synergy};
use xdiffusion::embodiment::keypoints::HandKeypoints;
use xdiffusion::embodiment::panda::limits::OPERATING_TCP_SPEED;
use xdiffusion::embodiment::panda::{CartesianController, ControllerConfig, Panda, PandaModel};
use xdiffusion::expert::Waypoint;
use xdiffusion::expert::human::{
    HumanDriver, apply_gap, closure_for_gap, hand_control_config, mimic, wrist_for_grasp,
};
use xdiffusion::replay::action_target;
use xdiffusion::rollout::episode_rng;
use xdiffusion::sim::{Sim, SimConfig};

/// What one reach measured.
struct Reach {
    /// Peak wrist (palm body) speed of the hand (m/s).
    human_peak: f64,
    /// Peak TCP speed of the Panda replaying the retargeted path (m/s).
    panda_peak: f64,
    /// Distance from the Panda's TCP to the last retargeted target after the replay (m).
    panda_final_err: f64,
    /// Whether the controller reported its TCP speed limit binding.
    tcp_limited: bool,
}

/// A free-space reach from the Panda's home TCP by `delta` (m), planned for the robot at its
/// operating speed limit, performed by the hand at speed ratio `ratio`, then replayed.
fn reach(delta: Vector3<f64>, ratio: f32, seed: u64) -> Reach {
    let model = Arc::new(PandaModel::embedded());
    let home = model.chain.fk(&PandaModel::home());
    let mut goal = home;
    goal.translation.vector += delta;
    let robot_plan = vec![Waypoint::new(goal, 0.08, OPERATING_TCP_SPEED)];
    let mut gap = Gap::NONE;
    gap.speed.ratio = ratio;
    gap.validate().expect("a valid speed ratio");
    let plan = apply_gap(&mimic(&robot_plan), &gap, &mut episode_rng(seed, 3));

    // The human, as `rollout::run_human_expert` sets it up: the hand starts where the Panda's
    // TCP starts, an open pinch.
    let mut sim = Sim::new(SimConfig::default());
    let spec = HandSpec::default();
    let c0 = closure_for_gap(&spec, Synergy::Pinch, 0.08);
    let q0 = spec
        .synergy_targets(Synergy::Pinch.name(), c0 as f32)
        .unwrap_or_default();
    let wrist0 = wrist_for_grasp(&spec, &home, Synergy::Pinch, c0);
    let hand = Hand::build(&mut sim, &spec, &wrist0, Some(&q0)).expect("the default hand builds");
    let ctrl = HandController::new(&hand, &sim, hand_control_config());
    let mut driver = HumanDriver::new(
        hand,
        ctrl,
        spec,
        (home, 0.08),
        &plan,
        &gap,
        &mut episode_rng(seed, 4),
    );
    let per_tick = (0.1 / sim.dt() as f64).round() as usize;
    let dt = sim.dt() as f64;
    let observe = |d: &HumanDriver, sim: &Sim| -> Proprio {
        d.retarget
            .retarget(&HandKeypoints::from_sim(&d.hand, sim))
            .expect("a simulated hand's keypoints retarget")
    };
    let mut path = vec![observe(&driver, &sim)];
    let mut prev = driver
        .hand
        .wrist_pose(&sim)
        .translation
        .vector
        .cast::<f64>();
    let mut human_peak = 0.0f64;
    // The plan, then 0.5 s of holding its end, so the retargeted path ends at rest.
    let mut ticks_after = 5;
    loop {
        if !driver.command(&sim) {
            if ticks_after == 0 {
                break;
            }
            ticks_after -= 1;
        }
        for _ in 0..per_tick {
            driver.physics_step(&mut sim);
            let p = driver
                .hand
                .wrist_pose(&sim)
                .translation
                .vector
                .cast::<f64>();
            human_peak = human_peak.max((p - prev).norm() / dt);
            prev = p;
        }
        path.push(observe(&driver, &sim));
    }

    // The retargeted path replayed on the Panda through its controller, then held for 2 s so
    // the slower arm finishes it.
    let mut sim = Sim::new(SimConfig::default());
    let panda = Panda::insert(&mut sim, model, &PandaModel::home(), 0.08);
    let mut ctrl = CartesianController::new(&panda, &sim, ControllerConfig::default());
    let mut mon = LimitMonitor::default();
    let mut prev = panda.tcp_pose(&sim).translation.vector;
    let (mut panda_peak, mut tcp_limited) = (0.0f64, false);
    let last = *path.last().expect("a non-empty path");
    for a in path.iter().skip(1).chain(std::iter::repeat_n(&last, 20)) {
        ctrl.run_control_step(&panda, &mut sim, action_target(a), |s, c| {
            mon.check(&panda, s);
            let p = panda.tcp_pose(s).translation.vector;
            let v = (p - prev).norm() / dt;
            panda_peak = panda_peak.max(v);
            prev = p;
            tcp_limited |= c.status().tcp_speed_limited;
        });
    }
    let target: Isometry3<f64> = action_target(&last).tcp;
    let panda_final_err =
        (panda.tcp_pose(&sim).translation.vector - target.translation.vector).norm();
    Reach {
        human_peak,
        panda_peak,
        panda_final_err,
        tcp_limited,
    }
}

/// Reaches across the table from the home pose (direction, length in m): outwards and down,
/// sideways, and outwards and across.
///
/// The lengths make the human's minimum-jerk reach at 3 × 0.3 m/s last a whole number of
/// 10 Hz ticks (1.0, 0.9 and 0.8 s: T = 1.875 d / v), so that the 10 Hz sampling of the plan
/// (the robot's own, `expert::Script`) falls on its end and the peak is not cut short.
const REACHES: [([f64; 3], f64); 3] = [
    ([0.05, 0.3, -0.3], 0.48),
    ([0.0, -0.4, -0.1], 0.432),
    ([0.15, 0.3, -0.25], 0.384),
];

fn delta(k: usize) -> Vector3<f64> {
    let (d, len) = REACHES[k];
    Vector3::from(d).normalize() * len
}

#[test]
fn a_human_reach_at_speed_ratio_3_is_at_least_3x_what_the_panda_follows() {
    let limit = OPERATING_TCP_SPEED;
    for k in 0..REACHES.len() {
        let r = reach(delta(k), 3.0, k as u64);
        let ratio = r.human_peak / r.panda_peak;
        println!(
            "reach {k} ({:.2} m): human peak wrist {:.3} m/s, Panda peak TCP {:.3} m/s \
             (limit {limit}), ratio {ratio:.2}, Panda final error {:.1} mm",
            delta(k).norm(),
            r.human_peak,
            r.panda_peak,
            r.panda_final_err * 1e3,
        );
        assert!(
            ratio >= 3.0,
            "reach {k}: human {:.3} m/s is only {ratio:.2}× the Panda's {:.3} m/s",
            r.human_peak,
            r.panda_peak
        );
        assert!(
            r.panda_peak <= 1.02 * limit,
            "reach {k}: the Panda's TCP reached {:.3} m/s, above its {limit} m/s limit",
            r.panda_peak
        );
        assert!(r.tcp_limited, "reach {k}: the TCP speed limit never bound");
        // Slower, not elsewhere: the arm follows the same path to its end.
        assert!(
            r.panda_final_err < 0.005,
            "reach {k}: the Panda ended {:.1} mm from the path's end",
            r.panda_final_err * 1e3
        );
    }
}

#[test]
fn at_speed_ratio_1_the_panda_keeps_up_with_the_human() {
    // The robot's own plan speed, performed by the human: within the cap, so the Panda follows
    // at the human's speed, and g = 0 means "the human does what the robot does".
    let r = reach(delta(0), 1.0, 0);
    let ratio = r.human_peak / r.panda_peak;
    println!(
        "ratio 1: human peak wrist {:.3} m/s, Panda peak TCP {:.3} m/s, ratio {ratio:.2}",
        r.human_peak, r.panda_peak
    );
    assert!(
        ratio < 1.15,
        "at ratio 1 the Panda fell {ratio:.2}× behind the human"
    );
    assert!(r.panda_peak <= 1.02 * OPERATING_TCP_SPEED);
}
