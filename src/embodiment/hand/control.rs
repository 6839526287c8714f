//! Hand control: the wrist follows minimum-jerk segments between 6-DoF poses, the fingers follow
//! grasp synergies blended by a scalar closure.
//!
//! Commands arrive at 10 Hz ([`HandController::command`]); [`HandController::apply`] runs once
//! per 240 Hz physics step, before [`Sim::step`], and writes the carrier and finger motor targets
//! for the end of that step, with velocity feed-forward on the carriers.

use super::model::{Hand, carrier_axis, carrier_coords, palm_rest_rotation};
use super::spec::HandSpec;
use super::style::Tremor;
use crate::sim::Sim;
use crate::trajectory::{MIN_JERK_PEAK_RATE, min_jerk};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Shortest segment (s): a command never asks for an infinite acceleration.
pub const MIN_SEGMENT_S: f64 = 0.05;

/// A wrist path from `from` to `to`: straight line in position, slerp in rotation, both on one
/// minimum-jerk time law (the human reaching profile, Flash & Hogan 1985).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinJerkSegment {
    pub from: Isometry3<f32>,
    pub to: Isometry3<f32>,
    /// Sim time at which the segment starts (s).
    pub start: f64,
    /// Duration (s), ≥ [`MIN_SEGMENT_S`].
    pub duration: f64,
}

impl MinJerkSegment {
    pub fn new(from: Isometry3<f32>, to: Isometry3<f32>, start: f64, duration: f64) -> Self {
        let duration = if duration.is_finite() {
            duration.max(MIN_SEGMENT_S)
        } else {
            MIN_SEGMENT_S
        };
        Self {
            from,
            to,
            start,
            duration,
        }
    }

    /// The segment whose linear speed peaks at `peak_speed` (m/s) and angular speed at no more
    /// than `peak_ang_speed` (rad/s), whichever needs longer.
    pub fn with_peak_speed(
        from: Isometry3<f32>,
        to: Isometry3<f32>,
        start: f64,
        peak_speed: f32,
        peak_ang_speed: f32,
    ) -> Self {
        let dist = (to.translation.vector - from.translation.vector).norm() as f64;
        let angle = from.rotation.angle_to(&to.rotation) as f64;
        let t_lin = MIN_JERK_PEAK_RATE * dist / (peak_speed.max(1e-6) as f64);
        let t_ang = MIN_JERK_PEAK_RATE * angle / (peak_ang_speed.max(1e-6) as f64);
        Self::new(from, to, start, t_lin.max(t_ang))
    }

    /// A segment that holds `pose` from `start` on.
    pub fn hold(pose: Isometry3<f32>, start: f64) -> Self {
        Self::new(pose, pose, start, MIN_SEGMENT_S)
    }

    /// A pause: holds `pose` from `start` for `duration` s (the style gap's hesitation).
    pub fn hold_for(pose: Isometry3<f32>, start: f64, duration: f64) -> Self {
        Self::new(pose, pose, start, duration)
    }

    /// Back-to-back segments from `from` through `waypoints` (pose, peak speed in m/s), each
    /// starting when the previous one ends.
    pub fn chain(
        from: Isometry3<f32>,
        start: f64,
        waypoints: &[(Isometry3<f32>, f32)],
        peak_ang_speed: f32,
    ) -> Vec<Self> {
        let mut out = Vec::with_capacity(waypoints.len());
        let (mut at, mut t) = (from, start);
        for (pose, v) in waypoints {
            let s = Self::with_peak_speed(at, *pose, t, *v, peak_ang_speed);
            t = s.end();
            at = *pose;
            out.push(s);
        }
        out
    }

    /// A reach that overshoots `to` by `overshoot` m along the reach direction, then corrects
    /// back at 30 % of the peak speed (late human corrections are slower): two segments.
    /// A zero-length reach or overshoot gives the plain reach.
    pub fn overshoot(
        from: Isometry3<f32>,
        to: Isometry3<f32>,
        start: f64,
        overshoot: f32,
        peak_speed: f32,
        peak_ang_speed: f32,
    ) -> Vec<Self> {
        let d = to.translation.vector - from.translation.vector;
        if !(overshoot.is_finite() && overshoot > 0.0) || d.norm() < 1e-6 {
            return vec![Self::with_peak_speed(
                from,
                to,
                start,
                peak_speed,
                peak_ang_speed,
            )];
        }
        let mut past = to;
        past.translation.vector += d.normalize() * overshoot;
        let first = Self::with_peak_speed(from, past, start, peak_speed, peak_ang_speed);
        let back = Self::with_peak_speed(past, to, first.end(), 0.3 * peak_speed, peak_ang_speed);
        vec![first, back]
    }

    pub fn end(&self) -> f64 {
        self.start + self.duration
    }

    fn tau(&self, t: f64) -> f64 {
        (t - self.start) / self.duration
    }

    /// Commanded wrist pose at sim time `t` (held at the ends outside the segment).
    pub fn pose_at(&self, t: f64) -> Isometry3<f32> {
        let s = min_jerk(self.tau(t)).0 as f32;
        let p = self
            .from
            .translation
            .vector
            .lerp(&self.to.translation.vector, s);
        let r = self.from.rotation.slerp(&self.to.rotation, s);
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Commanded linear velocity (m/s) at `t`.
    pub fn velocity_at(&self, t: f64) -> Vector3<f32> {
        let ds = (min_jerk(self.tau(t)).1 / self.duration) as f32;
        (self.to.translation.vector - self.from.translation.vector) * ds
    }

    /// Peak linear speed (m/s) of the segment.
    pub fn peak_speed(&self) -> f32 {
        ((self.to.translation.vector - self.from.translation.vector).norm() as f64
            * MIN_JERK_PEAK_RATE
            / self.duration) as f32
    }
}

/// Wrist pose for a top-down pinch of an object centred at `centre` (world, m): palm down,
/// fingers along the world direction at `yaw` (rad) from +x, the object at the spec's
/// `placements.pinch`. Raise it by `above` (m) for the pre-grasp.
pub fn pinch_wrist(spec: &HandSpec, centre: Vector3<f32>, yaw: f32, above: f32) -> Isometry3<f32> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * palm_rest_rotation();
    let p = centre - rot * Vector3::from(spec.placements.pinch) + Vector3::new(0.0, 0.0, above);
    Isometry3::from_parts(Translation3::from(p), rot)
}

/// Wrist pose for a side grasp of an object centred at `centre` (world, m): palm vertical and
/// facing the horizontal direction at `yaw` (rad) from +x, thumb up, the object at the spec's
/// `placements.side`. Back it off by `back` (m) against the approach for the pre-grasp.
pub fn side_wrist(spec: &HandSpec, centre: Vector3<f32>, yaw: f32, back: f32) -> Isometry3<f32> {
    let (s, c) = yaw.sin_cos();
    let z = Vector3::new(c, s, 0.0);
    let y = Vector3::new(0.0, 0.0, -1.0);
    let x = y.cross(&z);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    let p = centre - rot * Vector3::from(spec.placements.side) - z * back;
    Isometry3::from_parts(Translation3::from(p), rot)
}

/// A finger posture family; `closure` ∈ [0, 1] blends its pre-shape into its closed shape.
/// The shapes live in `embodiments/human_hand.toml` under `[synergies.<name>]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Synergy {
    /// Relaxed open hand.
    Open,
    /// Precision grasp: thumb tip against index and middle tips, from above.
    Pinch,
    /// Power grasp: all fingers wrap, thumb opposes.
    Power,
    /// Side (lateral) grasp: for objects approached from the side with the palm vertical;
    /// fingers hook around the far side, the thumb closes on the near side.
    Lateral,
    /// Flat hand for pushing: fingers straight, thumb alongside.
    Flat,
    /// Fingertip pinch with the other fingers curled away: the thumb and index as in
    /// [`Synergy::Pinch`], the middle, ring and little fingers tucked into the palm, so that
    /// closed-hand work near the table (a push) touches with the pads only.
    Tip,
}

impl Synergy {
    pub const ALL: [Synergy; 6] = [
        Synergy::Open,
        Synergy::Pinch,
        Synergy::Power,
        Synergy::Lateral,
        Synergy::Flat,
        Synergy::Tip,
    ];

    /// The spec key of this synergy.
    pub fn name(self) -> &'static str {
        match self {
            Synergy::Open => "open",
            Synergy::Pinch => "pinch",
            Synergy::Power => "power",
            Synergy::Lateral => "lateral",
            Synergy::Flat => "flat",
            Synergy::Tip => "tip",
        }
    }
}

/// What the wrist should do from now on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WristCommand {
    /// Keep following the current segment (or hold its end).
    Keep,
    /// A new minimum-jerk segment from the current commanded pose to `pose`, peaking at
    /// `peak_speed` m/s (angular speed capped by the controller's `peak_ang_speed`).
    MoveTo {
        pose: Isometry3<f32>,
        peak_speed: f32,
    },
    /// Follow this segment as given.
    Segment(MinJerkSegment),
    /// Be at `pose` at sim time `at` and at `next` one physics step `dt` later: a pose
    /// computed every physics step by the caller (a servo), with its velocity.
    Track {
        at: f64,
        pose: Isometry3<f32>,
        next: Isometry3<f32>,
        dt: f64,
    },
}

/// Controller limits and defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandControlConfig {
    /// Default peak wrist speed (m/s): ≈ 1 m/s is a brisk human reach.
    pub peak_speed: f32,
    /// Peak wrist angular speed (rad/s): ≈ 3 rad/s is a brisk human wrist turn.
    pub peak_ang_speed: f32,
}

impl Default for HandControlConfig {
    fn default() -> Self {
        Self {
            peak_speed: 1.0,
            peak_ang_speed: 3.0,
        }
    }
}

/// Drives one [`Hand`]: 10 Hz commands in, 240 Hz motor targets out.
#[derive(Clone, Debug)]
pub struct HandController {
    config: HandControlConfig,
    /// Segments by start time; never empty. The active one is the last that has started.
    plan: Vec<MinJerkSegment>,
    synergy: Synergy,
    closure: f32,
    /// Constant additive wrist offset (m).
    offset: Vector3<f32>,
    /// Time-varying additive wrist offset: the style gap's tremor.
    tremor: Option<Tremor>,
    /// A servo's pose pair (see [`WristCommand::Track`]); overrides `plan` while set.
    track: Option<(f64, Isometry3<f32>, Isometry3<f32>, f64)>,
    last_coords: Option<[f32; 6]>,
}

impl HandController {
    /// Holds the hand where it is now, with the `open` synergy.
    pub fn new(hand: &Hand, sim: &Sim, config: HandControlConfig) -> Self {
        Self {
            config,
            plan: vec![MinJerkSegment::hold(hand.wrist_pose(sim), sim.time())],
            synergy: Synergy::Open,
            closure: 0.0,
            offset: Vector3::zeros(),
            tremor: None,
            track: None,
            last_coords: Some(hand.carrier_state(sim)),
        }
    }

    pub fn config(&self) -> &HandControlConfig {
        &self.config
    }

    /// Set the wrist plan and the finger synergy at sim time `now`. `closure` is clamped to
    /// [0, 1]; NaN counts as 0 (open).
    pub fn command(&mut self, now: f64, wrist: WristCommand, synergy: Synergy, closure: f32) {
        match wrist {
            WristCommand::Keep => {}
            WristCommand::Track { at, pose, next, dt } => {
                self.track = Some((at, pose, next, dt.max(1e-9)));
            }
            WristCommand::MoveTo { pose, peak_speed } => {
                self.track = None;
                let from = self.active(now).pose_at(now);
                self.plan = vec![MinJerkSegment::with_peak_speed(
                    from,
                    pose,
                    now,
                    peak_speed,
                    self.config.peak_ang_speed,
                )];
            }
            WristCommand::Segment(s) => {
                self.track = None;
                self.plan = vec![s];
            }
        }
        self.synergy = synergy;
        self.closure = if closure.is_nan() {
            0.0
        } else {
            closure.clamp(0.0, 1.0)
        };
    }

    /// A wrist offset (m) added to the plan, e.g. tremor; non-finite values are ignored.
    pub fn set_offset(&mut self, offset: Vector3<f32>) {
        if offset.iter().all(|x| x.is_finite()) {
            self.offset = offset;
        }
    }

    /// Follow a whole plan (e.g. from [`MinJerkSegment::chain`] or
    /// [`MinJerkSegment::overshoot`]); segments are sorted by start. An empty plan is ignored.
    pub fn follow(&mut self, mut plan: Vec<MinJerkSegment>) {
        if plan.is_empty() {
            return;
        }
        self.track = None;
        plan.sort_by(|a, b| a.start.total_cmp(&b.start));
        self.plan = plan;
    }

    /// Add tremor to the wrist (or remove it with `None`).
    pub fn set_tremor(&mut self, tremor: Option<Tremor>) {
        self.tremor = tremor;
    }

    /// The last segment of the plan.
    pub fn segment(&self) -> &MinJerkSegment {
        self.plan.last().unwrap_or(&self.plan[0])
    }

    /// The whole plan.
    pub fn plan(&self) -> &[MinJerkSegment] {
        &self.plan
    }

    fn active(&self, t: f64) -> &MinJerkSegment {
        self.plan
            .iter()
            .rev()
            .find(|s| s.start <= t)
            .unwrap_or(&self.plan[0])
    }

    /// True once the whole plan has ended at sim time `now`.
    pub fn segment_done(&self, now: f64) -> bool {
        now >= self.segment().end()
    }

    /// The commanded wrist pose at `t`, offset and tremor included.
    pub fn target_at(&self, t: f64) -> Isometry3<f32> {
        let mut p = match self.track {
            // Linear in time through the two poses (extrapolated past them).
            Some((at, pose, next, dt)) => {
                let s = ((t - at) / dt) as f32;
                let v = pose.translation.vector.lerp(&next.translation.vector, s);
                let r = pose.rotation.slerp(&next.rotation, s.clamp(0.0, 1.0));
                Isometry3::from_parts(Translation3::from(v), r)
            }
            None => self.active(t).pose_at(t),
        };
        p.translation.vector += self.offset;
        if let Some(tr) = &self.tremor {
            p.translation.vector += tr.offset_at(t);
        }
        p
    }

    /// Write motor targets for the coming step. Call once per physics step, before `step()`.
    pub fn apply(&mut self, sim: &mut Sim, hand: &Hand) {
        let dt = sim.dt() as f64;
        let t = sim.time() + dt;
        let mut c0 = carrier_coords(&self.target_at(t), self.last_coords.as_ref());
        let c1 = carrier_coords(&self.target_at(t + dt), Some(&c0));
        self.last_coords = Some(c0);
        let vel: [f32; 6] = std::array::from_fn(|k| (c1[k] - c0[k]) / dt as f32);
        // Gravity compensation for the AccelerationBased z servo: its steady-state error under
        // gravity is g/ω², so aim that much higher.
        let omega = 2.0 * std::f32::consts::PI * hand.spec().carrier.frequency_hz;
        c0[2] += sim.config().gravity / (omega * omega);
        let w = &mut sim.world;
        for (k, h) in hand.carrier_handles().iter().enumerate() {
            let axis = carrier_axis(k).1;
            if let Some((mb, link)) = w.multibody_joints.get_mut(*h)
                && let Some(l) = mb.link_mut(link)
                && let Some(m) = l.joint.data.motor(axis).copied()
            {
                l.joint
                    .data
                    .set_motor(axis, c0[k], vel[k], m.stiffness, m.damping);
            }
        }
        let targets = hand
            .spec()
            .synergy_targets(self.synergy.name(), self.closure)
            .unwrap_or_default();
        for (h, q) in hand.finger_joint_handles().iter().zip(targets) {
            if let Some((mb, link)) = w.multibody_joints.get_mut(*h)
                && let Some(l) = mb.link_mut(link)
                && let Some(m) = l.joint.data.motor(JointAxis::AngX).copied()
            {
                l.joint
                    .data
                    .set_motor(JointAxis::AngX, q, 0.0, m.stiffness, m.damping);
            }
        }
    }
}
