//! The Panda's Cartesian controller: 10 Hz TCP targets → physics-rate joint motor commands.
//!
//! Each 10 Hz target starts a segment that is interpolated at physics rate (linear in position,
//! slerp in rotation), as a teleoperation interface does. Every physics step runs one
//! damped-least-squares differential-IK step with a null-space posture term on the *reference*
//! configuration, then enforces the operating TCP speed limit and the joint velocity,
//! acceleration and position limits on it before it reaches the motors. A target the arm
//! cannot reach is reported, never faked: the arm moves as far as its limits allow and
//! `status().reachable` says so.

use super::kinematics::{IkOptions, Q, pose_error};
use super::limits::{
    CARTESIAN_ANGULAR_SPEED, CARTESIAN_SPEED, FINGER_STROKE, GRIPPER_SPEED, N_JOINTS,
    OPERATING_TCP_SPEED,
};
use super::model::PandaModel;
use super::robot::Panda;
use crate::sim::Sim;
use nalgebra::{Isometry3, SMatrix, SVector};
use serde::Serialize;

/// Gains and margins of the controller.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// Period of incoming targets (s). Policies and demos run at 10 Hz.
    pub control_period: f64,
    /// Feedback gain on the reference pose error (1/s): closes 1/e of an error in 33 ms.
    pub kp_pos: f64,
    pub kp_rot: f64,
    /// Damping λ of the least-squares step; trades accuracy near singularities for smoothness.
    pub damping: f64,
    /// Null-space pull towards the posture (1/s). Keeps the elbow away from limits.
    pub null_gain: f64,
    /// Fraction of each joint's velocity limit the reference may use: the motors track the
    /// reference with a small overshoot, and the real limit must never be passed by > 1%.
    pub velocity_margin: f64,
    /// Distance kept from each position limit (rad).
    pub position_margin: f64,
    /// Operating TCP speed limit (m/s, > 0; `f64::INFINITY` leaves only the hardware limits).
    /// Default [`OPERATING_TCP_SPEED`]: a lab Panda runs capped far below its 1.7 m/s hardware
    /// limit, and this cap is what a fast human demonstrator outpaces (docs/design.md §5). The same
    /// controller serves robot experts, replays of human demos and policy rollouts, so all
    /// three meet the same cap.
    pub tcp_speed_limit: f64,
    /// Fraction of `tcp_speed_limit` the reference may use, for the same reason as
    /// `velocity_margin`: the *measured* TCP speed must stay within the limit. The motors
    /// overshoot a reference that ramps up to the cap by up to 7 % (0.279 → 0.299 m/s measured
    /// at 0.93 on human reach replays), hence 0.9.
    pub tcp_speed_margin: f64,
    /// Deceleration (m/s²) with which the reference closes a large position error. Beyond
    /// 2a/kp² (4.4 mm) the position feedback gain falls to √(2a/|e|), the speed from which the
    /// reference can still stop at the target. Without it, a reference that lags a fast
    /// target (speed-capped) arrives at the cap, cannot brake at the gain's 30/s within the
    /// joint acceleration limits, overshoots by 2.5 cm and swings back (measured on a human
    /// reach replay). 2 m/s² stays below what joint 2's 7.5 rad/s² gives at half a metre.
    pub approach_decel: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            control_period: 0.1,
            kp_pos: 30.0,
            kp_rot: 30.0,
            damping: 0.02,
            null_gain: 1.0,
            velocity_margin: 0.98,
            position_margin: 0.01,
            tcp_speed_limit: OPERATING_TCP_SPEED,
            tcp_speed_margin: 0.9,
            approach_decel: 2.0,
        }
    }
}

/// What the controller reports after each physics step.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ControlStatus {
    /// Whether IK found a configuration within limits for the current target.
    pub reachable: bool,
    /// Measured TCP position minus the interpolated target (m).
    pub pos_error: f64,
    /// Measured TCP orientation error to the interpolated target (rad).
    pub rot_error: f64,
    /// A speed limit scaled the reference this step: a joint velocity limit or the operating
    /// TCP speed limit (`tcp_speed_limited` tells which). Both make the arm lag its target.
    pub velocity_limited: bool,
    /// The operating TCP speed limit ([`ControllerConfig::tcp_speed_limit`]) scaled the
    /// reference this step.
    pub tcp_speed_limited: bool,
    /// An acceleration limit clipped the reference this step.
    pub acceleration_limited: bool,
    /// A position limit (or its braking distance) clipped the reference this step.
    pub position_limited: bool,
}

/// The target of one 10 Hz control step: TCP pose and gripper opening.
#[derive(Clone, Copy, Debug)]
pub struct CartesianTarget {
    pub tcp: Isometry3<f64>,
    /// Gripper opening (m), 0–0.08.
    pub width: f64,
}

/// Cartesian controller state.
#[derive(Clone)]
pub struct CartesianController {
    pub config: ControllerConfig,
    q_ref: Q,
    qd_ref: Q,
    posture: Q,
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    t_segment: f64,
    width_target: f64,
    finger_ref: f64,
    status: ControlStatus,
}

impl CartesianController {
    /// Start from the arm's current measured state, holding its current pose.
    pub fn new(panda: &Panda, sim: &Sim, config: ControllerConfig) -> Self {
        let q = panda.q(sim);
        let tcp = panda.model.chain.fk(&q);
        let width = panda.width(sim);
        Self {
            config,
            q_ref: q,
            qd_ref: [0.0; N_JOINTS],
            posture: q,
            from: tcp,
            to: tcp,
            t_segment: f64::INFINITY,
            width_target: width,
            finger_ref: 0.5 * width,
            status: ControlStatus {
                reachable: true,
                ..Default::default()
            },
        }
    }

    /// Set the posture the null-space term pulls towards (default: the start configuration).
    pub fn set_posture(&mut self, q: Q) {
        self.posture = q;
    }

    /// The joint reference the motors are tracking.
    pub fn reference(&self) -> (Q, Q) {
        (self.q_ref, self.qd_ref)
    }

    pub fn status(&self) -> &ControlStatus {
        &self.status
    }

    /// The current segment's goal.
    pub fn target(&self) -> CartesianTarget {
        CartesianTarget {
            tcp: self.to,
            width: self.width_target,
        }
    }

    /// Accept a new 10 Hz target. The segment starts at the pose the interpolation had reached,
    /// so a target that arrives early never makes the reference jump.
    pub fn set_target(&mut self, model: &PandaModel, target: CartesianTarget) {
        self.from = self.desired_pose();
        self.to = target.tcp;
        self.t_segment = 0.0;
        self.width_target = target.width.clamp(0.0, 2.0 * FINGER_STROKE);
        let starts = [self.q_ref, PandaModel::home()];
        self.status.reachable = model
            .chain
            .ik(&target.tcp, &model.limits, &starts, &IkOptions::default())
            .is_ok();
    }

    fn segment_fraction(&self) -> f64 {
        (self.t_segment / self.config.control_period).clamp(0.0, 1.0)
    }

    fn desired_pose(&self) -> Isometry3<f64> {
        let s = self.segment_fraction();
        if s >= 1.0 {
            return self.to;
        }
        self.from.lerp_slerp(&self.to, s)
    }

    /// One physics-rate update: compute and send the motor commands. Call before `sim.step()`.
    pub fn update(&mut self, panda: &Panda, sim: &mut Sim) {
        let dt = sim.dt() as f64;
        let model = panda.model.clone();
        let lim = &model.limits;
        let cfg = &self.config;

        self.t_segment += dt;
        let x_d = self.desired_pose();
        let v_ff = if self.t_segment <= cfg.control_period {
            pose_error(&self.to, &self.from) / cfg.control_period
        } else {
            SVector::<f64, 6>::zeros()
        };
        let (x_ref, j) = model.chain.jacobian(&self.q_ref);
        let e = pose_error(&x_d, &x_ref);
        let mut v = v_ff;
        let e_pos = e.fixed_rows::<3>(0).norm();
        let kp_pos = if e_pos > 0.0 && cfg.approach_decel > 0.0 {
            cfg.kp_pos.min((2.0 * cfg.approach_decel / e_pos).sqrt())
        } else {
            cfg.kp_pos
        };
        for k in 0..3 {
            v[k] += kp_pos * e[k];
            v[k + 3] += cfg.kp_rot * e[k + 3];
        }
        cap_norm(&mut v, 0, CARTESIAN_SPEED);
        cap_norm(&mut v, 3, CARTESIAN_ANGULAR_SPEED);

        // One damped pseudo-inverse J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹ serves the task step J⁺v and the
        // null-space posture term (I − J⁺J) k (q_posture − q).
        let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * cfg.damping.powi(2);
        let mut dq = SVector::<f64, N_JOINTS>::zeros();
        if let Some(c) = jjt.cholesky() {
            let jpinv = j.transpose() * c.inverse();
            let n = SMatrix::<f64, N_JOINTS, N_JOINTS>::identity() - jpinv * j;
            let pull = SVector::<f64, N_JOINTS>::from_fn(|i, _| {
                cfg.null_gain * (self.posture[i] - self.q_ref[i])
            });
            dq = jpinv * v + n * pull;
        }

        // Speed: scale the whole step so the direction of motion is kept, by the tightest of
        // the joint velocity limits and the TCP speed limit (J_v dq is the TCP's linear
        // velocity at the reference).
        let jv = j.fixed_rows::<3>(0).into_owned();
        let tcp_cap = cfg.tcp_speed_margin * cfg.tcp_speed_limit;
        let tcp_scale = |dq: &SVector<f64, N_JOINTS>| {
            if tcp_cap.is_finite() && tcp_cap > 0.0 {
                (jv * dq).norm() / tcp_cap
            } else {
                0.0
            }
        };
        let joint_scale = (0..N_JOINTS)
            .map(|i| dq[i].abs() / (cfg.velocity_margin * lim.velocity[i]))
            .fold(0.0, f64::max);
        let s_tcp = tcp_scale(&dq);
        let mut status_tcp = s_tcp > 1.0;
        let mut status_v = joint_scale > 1.0 || status_tcp;
        let scale = joint_scale.max(s_tcp);
        if scale > 1.0 {
            dq /= scale;
        }
        let (mut status_a, mut status_p) = (false, false);
        for i in 0..N_JOINTS {
            let a = lim.acceleration[i];
            // Position: never faster than the speed from which the joint can still brake
            // before its limit.
            let lo = lim.lower[i] + cfg.position_margin;
            let hi = lim.upper[i] - cfg.position_margin;
            let v_hi = (2.0 * a * (hi - self.q_ref[i]).max(0.0)).sqrt();
            let v_lo = -(2.0 * a * (self.q_ref[i] - lo).max(0.0)).sqrt();
            if dq[i] > v_hi || dq[i] < v_lo {
                dq[i] = dq[i].clamp(v_lo, v_hi);
                status_p = true;
            }
            // Acceleration.
            let (a_lo, a_hi) = (self.qd_ref[i] - a * dt, self.qd_ref[i] + a * dt);
            if dq[i] > a_hi || dq[i] < a_lo {
                dq[i] = dq[i].clamp(a_lo, a_hi);
                status_a = true;
            }
        }
        // The per-joint clamps keep each joint between its new and its previous velocity, which
        // can still add up to a TCP speed above the cap (a box is not a ball). The cap wins: it
        // is the safety limit. Slowing every joint by the same factor cannot break the position
        // limits; it may ask a joint to brake harder than its acceleration limit for a step.
        let s_tcp = tcp_scale(&dq);
        if s_tcp > 1.0 {
            dq /= s_tcp;
            status_tcp = true;
            status_v = true;
        }
        for i in 0..N_JOINTS {
            let (lo, hi) = (
                lim.lower[i] + cfg.position_margin,
                lim.upper[i] - cfg.position_margin,
            );
            self.qd_ref[i] = dq[i];
            self.q_ref[i] = (self.q_ref[i] + dq[i] * dt).clamp(lo, hi);
        }

        let q_meas = panda.q(sim);
        let tau_g = model
            .chain
            .gravity_torques(&q_meas, sim.config().gravity as f64);
        panda.set_arm_motors(sim, &self.q_ref, &self.qd_ref, &tau_g);

        // Gripper: the opening changes at ≤ 0.1 m/s, i.e. 0.05 m/s per finger.
        let goal = 0.5 * self.width_target;
        let max_step = 0.5 * GRIPPER_SPEED * dt;
        let step = (goal - self.finger_ref).clamp(-max_step, max_step);
        self.finger_ref += step;
        panda.set_finger_motor(sim, self.finger_ref, step / dt);

        let tcp = panda.tcp_pose(sim);
        let err = pose_error(&x_d, &tcp);
        self.status.pos_error = err.fixed_rows::<3>(0).norm();
        self.status.rot_error = err.fixed_rows::<3>(3).norm();
        self.status.velocity_limited = status_v;
        self.status.tcp_speed_limited = status_tcp;
        self.status.acceleration_limited = status_a;
        self.status.position_limited = status_p;
    }
}

impl CartesianController {
    /// One full 10 Hz control step: accept `target`, then run the physics until the next one
    /// is due, calling `after_step` after every physics step (for monitors and loggers).
    pub fn run_control_step(
        &mut self,
        panda: &Panda,
        sim: &mut Sim,
        target: CartesianTarget,
        mut after_step: impl FnMut(&Sim, &Self),
    ) {
        self.set_target(&panda.model, target);
        let n = (self.config.control_period / sim.dt() as f64).round() as usize;
        for _ in 0..n {
            self.update(panda, sim);
            sim.step();
            after_step(sim, self);
        }
    }
}

fn cap_norm(v: &mut SVector<f64, 6>, at: usize, max: f64) {
    let n = v.fixed_rows::<3>(at).norm();
    if n > max {
        let s = max / n;
        for k in at..at + 3 {
            v[k] *= s;
        }
    }
}
