//! The human expert: the robot's plan, re-performed by the synthetic hand under a [`Gap`].
//!
//! At g = 0 the hand does what the robot expert does, at robot speed, with a top-down pinch.
//! As g rises the generic knobs act on every task: human speed, a wrist roll away from the
//! robot's grasp, approach points beyond the Panda's comfortable workspace, hesitations,
//! overshoot, tremor, and keypoint detection noise. A task adds its own mismatches (side grasps,
//! flat-hand pushes, in-hand rolls) through [`crate::task::Task::human_variant`].

use crate::embodiment::gap::Gap;
use crate::embodiment::hand::{
    Hand, HandControlConfig, HandController, HandSpec, Synergy, WristCommand,
};
use crate::embodiment::keypoints::HandKeypoints;
use crate::embodiment::retarget::{Retargeter, hand_to_grasp};
use crate::expert::Waypoint;
use crate::trajectory::duration_for_peak_speed;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;

/// One move of the human plan, in the grasp frame of docs/design.md §3 (the thumb–index midpoint).
#[derive(Clone, Copy, Debug)]
pub struct HumanWaypoint {
    pub grasp: Isometry3<f64>,
    pub synergy: Synergy,
    /// Finger closure at the end of the move, 0 = the synergy's open shape, 1 = closed.
    pub closure: f64,
    pub peak_speed: f64,
    pub min_duration: f64,
    pub dwell: f64,
    /// Whether the gap's wrist roll about the approach axis applies. Grasps: yes (the roll is
    /// the mismatch). Fingertip pushes: no (a human keeps the tips across the push, or the push
    /// veers off the plate's centre).
    pub rollable: bool,
    /// The move works in contact with the scene (pushing, carrying near the table): humans
    /// slow down there, so the gap's speed ratio applies only as its square root.
    pub contact: bool,
}

/// Map a robot gripper opening (m) to a pinch closure: open at 8 cm, shut at 0.
pub fn closure_for_width(width: f64) -> f64 {
    (1.0 - width / crate::embodiment::proprio::MAX_WIDTH as f64).clamp(0.0, 1.0)
}

/// The robot plan as a human pinch, with no gap applied. A move is in contact where the plan
/// marks it as close work or it ends within 5 cm of the table.
pub fn mimic(plan: &[Waypoint]) -> Vec<HumanWaypoint> {
    plan.iter()
        .map(|w| HumanWaypoint {
            grasp: w.tcp,
            synergy: Synergy::Pinch,
            closure: closure_for_width(w.width),
            peak_speed: w.peak_speed,
            min_duration: w.min_duration,
            dwell: w.dwell,
            rollable: true,
            contact: w.close_work || w.tcp.translation.z < 0.05,
        })
        .collect()
}

/// Apply the task-independent knobs of `gap` to a human plan.
pub fn apply_gap(plan: &[HumanWaypoint], gap: &Gap, rng: &mut dyn rand::Rng) -> Vec<HumanWaypoint> {
    let ratio = gap.speed.ratio as f64;
    // One wrist roll about the approach axis for the whole demo.
    let max_roll = (gap.grasp.wrist_offset_deg as f64).to_radians();
    let roll = if max_roll > 0.0 {
        rng.random_range(-max_roll..=max_roll)
    } else {
        0.0
    };
    let roll_q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    let beyond = gap.reach.beyond_m as f64;
    let n = plan.len();
    let mut out = Vec::with_capacity(n + 4);
    let mut prev_closure = 0.0;
    let mut prev_contact = false;
    for (i, w) in plan.iter().enumerate() {
        let mut w = *w;
        // Humans are fast in free space and more careful in contact with the scene.
        let r = if w.contact && prev_contact {
            ratio.sqrt()
        } else {
            ratio
        };
        prev_contact = w.contact;
        w.peak_speed *= r;
        w.min_duration /= r;
        w.dwell /= ratio;
        // The roll is about the grasp's approach axis; a task's own variants set their wrist.
        if w.rollable {
            w.grasp.rotation *= roll_q;
        }
        // Approach and retreat points: humans come in from further out and higher up.
        if (i == 0 || i + 1 == n) && beyond > 0.0 {
            let p = w.grasp.translation.vector;
            let radial = Vector3::new(p.x, p.y, 0.0).normalize();
            let d = rng.random_range(0.0..=beyond);
            w.grasp.translation.vector += radial * d + Vector3::z() * (0.5 * d);
        }
        // Hesitation before a grasp or a release.
        if (w.closure - prev_closure).abs() > 0.25 && gap.style.hesitation_s > 0.0 {
            w.dwell += rng.random_range(0.0..=2.0 * gap.style.hesitation_s as f64);
        }
        // Overshoot past a long move's end, then correct.
        if let Some(last) = out.last() {
            let last: &HumanWaypoint = last;
            let travel = w.grasp.translation.vector - last.grasp.translation.vector;
            // Only in free space: in contact (pushing, placing) humans track closely.
            let free = !w.contact && !last.contact;
            if gap.style.overshoot_m > 0.0
                && free
                && travel.norm() > 0.08
                && (w.closure - prev_closure).abs() < 0.25
            {
                let mut over = w;
                over.grasp.translation.vector +=
                    travel.normalize() * rng.random_range(0.0..=gap.style.overshoot_m as f64);
                over.dwell = 0.0;
                out.push(over);
                w.min_duration = 0.2;
            }
        }
        prev_closure = w.closure;
        out.push(w);
    }
    out
}

/// A hand in a task scene, driven by a human plan at 10 Hz.
pub struct HumanDriver {
    pub hand: Hand,
    pub ctrl: HandController,
    pub retarget: Retargeter,
    spec: HandSpec,
    /// Per-move wrist poses, durations (rounded to 10 Hz ticks), synergies and closures.
    moves: Vec<Move>,
    tick: usize,
    tremor_mm: f64,
    tremor_phase: [f64; 3],
}

#[derive(Clone, Copy, Debug)]
struct Move {
    wrist: Isometry3<f32>,
    ticks: usize,
    synergy: Synergy,
    closure_from: f64,
    closure_to: f64,
    /// The waypoint works in contact with the scene: the hand is steadied (see
    /// [`TREMOR_IN_CONTACT`]).
    contact: bool,
}

/// Share of the gap's tremor amplitude left while the hand works in contact with the scene
/// (placing, pushing, grasping near the table). At the full 3 mm a 9 Hz tremor shakes the hand
/// at ≈ 1 g; kept at that in contact it knocked the just-released egg off the plate's centre in
/// 11 of 20 serve-egg demos (tremor alone; 1 of 20 with this steadying, which also covers the
/// move that leaves a contact). No person placing an egg shakes like that: people steady a hand
/// that works close to things, as the speed knob already assumes (√ratio in contact).
pub const TREMOR_IN_CONTACT: f64 = 0.3;

/// The wrist pose that puts the grasp frame at `grasp` with the fingers at `closure` of
/// `synergy`: the grasp point moves in the hand as the fingers close.
pub fn wrist_for_grasp(
    spec: &HandSpec,
    grasp: &Isometry3<f64>,
    synergy: Synergy,
    closure: f64,
) -> Isometry3<f32> {
    let q = spec
        .synergy_targets(synergy.name(), closure as f32)
        .unwrap_or_else(|| vec![0.0; spec.num_dofs()]);
    let kp = HandKeypoints::from_model(spec, &Isometry3::identity(), &q);
    let mid = (kp.thumb_tip() + kp.index_tip()) / 2.0;
    let grasp_in_wrist = Isometry3::from_parts(Translation3::from(mid), hand_to_grasp());
    grasp.cast::<f32>() * grasp_in_wrist.inverse()
}

/// The grasp frame the retargeting will report for a wrist pose with fingers at `closure` of
/// `synergy` (the inverse of [`wrist_for_grasp`]).
pub fn grasp_for_wrist(
    spec: &HandSpec,
    wrist: &Isometry3<f64>,
    synergy: Synergy,
    closure: f64,
) -> Isometry3<f64> {
    let at_identity = wrist_for_grasp(spec, &Isometry3::identity(), synergy, closure).cast::<f64>();
    wrist * at_identity.inverse()
}

impl HumanDriver {
    /// Plan the moves from `start` (the grasp pose where the hand begins).
    pub fn new(
        hand: Hand,
        ctrl: HandController,
        spec: HandSpec,
        start: (Isometry3<f64>, Synergy, f64),
        plan: &[HumanWaypoint],
        gap: &Gap,
        rng: &mut dyn rand::Rng,
    ) -> Self {
        let mut moves = Vec::new();
        let (mut at, mut syn, mut closure) = start;
        let mut prev_contact = false;
        for w in plan {
            let d = (w.grasp.translation.vector - at.translation.vector).norm();
            let ang = (at.rotation.inverse() * w.grasp.rotation).angle();
            let duration = duration_for_peak_speed(d, w.peak_speed)
                .max(w.min_duration)
                .max(duration_for_peak_speed(ang, 3.0));
            let ticks = ((duration * 10.0).ceil() as usize).max(1);
            // A synergy change happens at the start of the move, from an open hand.
            let closure_from = if w.synergy != syn { 0.0 } else { closure };
            moves.push(Move {
                wrist: wrist_for_grasp(&spec, &w.grasp, w.synergy, w.closure),
                ticks,
                synergy: w.synergy,
                closure_from,
                closure_to: w.closure,
                // Leaving a contact (the lift-off after a release) is as close work as entering.
                contact: w.contact || prev_contact,
            });
            let dwell = (w.dwell * 10.0).round() as usize;
            if dwell > 0 {
                moves.push(Move {
                    wrist: wrist_for_grasp(&spec, &w.grasp, w.synergy, w.closure),
                    ticks: dwell,
                    synergy: w.synergy,
                    closure_from: w.closure,
                    closure_to: w.closure,
                    contact: w.contact,
                });
            }
            at = w.grasp;
            prev_contact = w.contact;
            syn = w.synergy;
            closure = w.closure;
        }
        let retarget = Retargeter::new(&spec);
        let tremor_phase = [
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..6.3),
        ];
        Self {
            hand,
            ctrl,
            retarget,
            spec,
            moves,
            tick: 0,
            tremor_mm: gap.style.tremor_mm as f64,
            tremor_phase,
        }
    }

    /// Number of 10 Hz control steps in the plan.
    pub fn total_ticks(&self) -> usize {
        self.moves.iter().map(|m| m.ticks).sum()
    }

    pub fn spec(&self) -> &HandSpec {
        &self.spec
    }

    /// Advance the hand by one physics step: tremor, then the controller's motor targets.
    pub fn physics_step(&mut self, sim: &mut crate::sim::Sim) {
        if self.tremor_mm > 0.0 {
            // Physiological tremor: a few mm at 8–12 Hz, on each axis with its own phase.
            let steady = self.current().is_some_and(|m| m.contact);
            let a = self.tremor_mm * 1e-3 * if steady { TREMOR_IN_CONTACT } else { 1.0 };
            let t = sim.time() * 2.0 * std::f64::consts::PI * 9.0;
            let ph = self.tremor_phase;
            let o = Vector3::new(
                (t + ph[0]).sin(),
                (1.1 * t + ph[1]).sin(),
                (0.9 * t + ph[2]).sin(),
            ) * a;
            self.ctrl.set_offset(o.cast());
        }
        self.ctrl.apply(sim, &self.hand);
        sim.step();
    }

    /// The move of the last issued tick.
    fn current(&self) -> Option<&Move> {
        let mut k = self.tick.checked_sub(1)?;
        self.moves.iter().find(|m| {
            if k < m.ticks {
                true
            } else {
                k -= m.ticks;
                false
            }
        })
    }

    /// Issue the command of the current 10 Hz tick. Returns false when the plan is over.
    pub fn command(&mut self, sim: &crate::sim::Sim) -> bool {
        let (mut k, mut i) = (self.tick, 0);
        while i < self.moves.len() && k >= self.moves[i].ticks {
            k -= self.moves[i].ticks;
            i += 1;
        }
        let Some(m) = self.moves.get(i).copied() else {
            return false;
        };
        let now = sim.time();
        let wrist = if k == 0 {
            let from = self.ctrl.target_at(now);
            WristCommand::Segment(crate::embodiment::hand::MinJerkSegment::new(
                from,
                m.wrist,
                now,
                m.ticks as f64 / 10.0,
            ))
        } else {
            WristCommand::Keep
        };
        let s = (k + 1) as f64 / m.ticks as f64;
        let closure =
            m.closure_from + (m.closure_to - m.closure_from) * crate::trajectory::min_jerk(s).0;
        self.ctrl.command(now, wrist, m.synergy, closure as f32);
        self.tick += 1;
        true
    }
}

/// Default controller settings for the human hand: human peak speeds up to 1.5 m/s.
pub fn hand_control_config() -> HandControlConfig {
    HandControlConfig {
        peak_speed: 1.0,
        peak_ang_speed: 4.0,
    }
}

/// The closure of `synergy` at which the thumb and index tips are `width` apart (m): where the
/// fingers stall on an object that wide. 1 if they never get that close.
pub fn contact_closure(spec: &HandSpec, synergy: Synergy, width: f64) -> f64 {
    let tips = |c: f64| {
        let q = spec
            .synergy_targets(synergy.name(), c as f32)
            .unwrap_or_else(|| vec![0.0; spec.num_dofs()]);
        let kp = HandKeypoints::from_model(spec, &Isometry3::identity(), &q);
        (kp.thumb_tip() - kp.index_tip()).norm() as f64
    };
    if tips(1.0) >= width {
        return 1.0;
    }
    if tips(0.0) <= width {
        return 0.0;
    }
    // The tips close monotonically along a synergy: bisect.
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if tips(mid) > width {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Re-aim a plan's grasp of an object whose thumb–index tip distance is `width` (m) when the
/// fingers stall on it.
///
/// [`wrist_for_grasp`] places the wrist for the free-space closure a waypoint asks for; a grasp
/// asks for 1 (closed past contact, so the force-limited fingers squeeze), but the fingers stop
/// on the object much earlier, and the grasp point between them sits where the contact closure
/// puts it. Without this the wrist keeps moving after contact and drags the object (4 cm for
/// the egg), and every held move carries it centimetres off the robot's path. So:
/// - each closing move becomes a move to contact, then a squeeze with the wrist still;
/// - every move that holds keeps the wrist where the contact grasp puts the grasp point on its
///   target;
/// - a release opens the fingers only until they clear the object (`RELEASE_CLEARANCE`),
///   without moving the wrist, and the hand withdraws that way: a pinch opening fully sweeps
///   its thumb through a small object and rolls it off its support.
pub fn grip(spec: &HandSpec, plan: &[HumanWaypoint], width: f64) -> Vec<HumanWaypoint> {
    grip_squeezed(spec, plan, width, f64::INFINITY)
}

/// [`grip`] with the squeeze stopping `squeeze` past the contact closure (capped at 1) instead
/// of at the fully closed shape. Fingers that keep curling on a light, tall object roll it in
/// the hand: a full squeeze on the mug's walls dragged the pinch point 2 cm along the wall and
/// tipped the mug 15° in the hand at g = 0 (the step trace of `examples/dev_mug_human.rs --
/// mug-on-rack 0 0 1` at commit cd2963b, docs/experiments/tools.md).
pub fn grip_squeezed(
    spec: &HandSpec,
    plan: &[HumanWaypoint],
    width: f64,
    squeeze: f64,
) -> Vec<HumanWaypoint> {
    let mut out = Vec::with_capacity(plan.len() + 2);
    let mut held = false;
    let mut released: Option<f64> = None;
    let mut last_hold = Isometry3::identity();
    for w in plan {
        let c = contact_closure(spec, w.synergy, width);
        let full = (c + squeeze).min(1.0);
        let hold = |g: &Isometry3<f64>| {
            let wrist = wrist_for_grasp(spec, g, w.synergy, c).cast::<f64>();
            grasp_for_wrist(spec, &wrist, w.synergy, full)
        };
        let closes = w.closure > c;
        match (held, closes) {
            (false, true) => {
                // Close to contact with the grasp point on target, then squeeze.
                out.push(HumanWaypoint {
                    closure: c,
                    dwell: 0.0,
                    min_duration: 0.6 * w.min_duration,
                    ..*w
                });
                last_hold = hold(&w.grasp);
                out.push(HumanWaypoint {
                    grasp: last_hold,
                    closure: full,
                    min_duration: 0.4 * w.min_duration,
                    ..*w
                });
                released = None;
            }
            (true, true) => {
                last_hold = hold(&w.grasp);
                out.push(HumanWaypoint {
                    grasp: last_hold,
                    closure: full,
                    ..*w
                });
            }
            (true, false) => {
                let (grasp, open) =
                    release_in_place(spec, &last_hold, w.synergy, full, width, w.closure);
                out.push(HumanWaypoint {
                    grasp,
                    closure: open,
                    ..*w
                });
                released = Some(open);
            }
            (false, false) => out.push(HumanWaypoint {
                closure: released.map_or(w.closure, |o| o.max(w.closure)),
                ..*w
            }),
        }
        held = closes;
    }
    out
}

/// A release that opens the fingers in place, just enough to let go of an object `width` (m)
/// wide (`RELEASE_CLEARANCE` past it, and at least `min_closure` closed), from a hold whose
/// grasp point is `hold` at `hold_closure`: the wrist stays where the hold put it. Returns the
/// grasp point the open fingers then report, and their closure. A pinch opening fully sweeps
/// its thumb through the object and knocks it off its support.
pub fn release_in_place(
    spec: &HandSpec,
    hold: &Isometry3<f64>,
    synergy: Synergy,
    hold_closure: f64,
    width: f64,
    min_closure: f64,
) -> (Isometry3<f64>, f64) {
    let open = contact_closure(spec, synergy, width + RELEASE_CLEARANCE).max(min_closure);
    let wrist = wrist_for_grasp(spec, hold, synergy, hold_closure).cast::<f64>();
    (grasp_for_wrist(spec, &wrist, synergy, open), open)
}

/// Does this demo use the task's own human variant (side grasp, flat hand, …) instead of the
/// robot-like mimic? Drawn once per demo with probability `gap.grasp.side_share`.
pub fn takes_variant(gap: &Gap, rng: &mut dyn rand::Rng) -> bool {
    rng.random_bool(gap.grasp.side_share.clamp(0.0, 1.0) as f64)
}

/// Thumb–index tip distance (m) beyond an object's width when a pinch stalls on it: the tip
/// keypoints lie on the capsule axes of the finger pads, which touch with their sides (measured
/// 51–52 mm on the 44 mm egg).
pub const PINCH_TIP_MARGIN: f64 = 0.008;

/// The hand turned by a half turn about the grasp's approach axis (thumb on the far side): the
/// same pinch line for a person, a 180° swing of the Panda's joint 7. With probability
/// `wrist_offset_deg / 180°` of `gap`, drawn from `rng`; every waypoint is marked not
/// rollable either way, because a roll of a pinch across flat walls or a long axis grasps the
/// object across its corners or its length.
pub fn half_turned(
    plan: Vec<HumanWaypoint>,
    gap: &Gap,
    rng: &mut dyn rand::Rng,
) -> Vec<HumanWaypoint> {
    let turn = rng.random_bool((gap.grasp.wrist_offset_deg as f64 / 180.0).clamp(0.0, 1.0));
    let half = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    plan.into_iter()
        .map(|mut w| {
            if turn {
                w.grasp.rotation *= half;
            }
            w.rollable = false;
            w
        })
        .collect()
}

/// The plan with the gap's wrist roll switched off on every waypoint: for fingertip pushes,
/// where a person keeps the closed tips square to the push whatever the wrist does.
pub fn unrolled(plan: Vec<HumanWaypoint>) -> Vec<HumanWaypoint> {
    plan.into_iter()
        .map(|w| HumanWaypoint {
            rollable: false,
            ..w
        })
        .collect()
}

/// How much wider than the held object (m) a release opens the thumb and index tips.
pub const RELEASE_CLEARANCE: f64 = 0.02;

/// The wrist pose of a flat-hand push: palm vertical and facing the horizontal `dir`, fingers
/// straight across it, ulnar edge down and `lift` (m) above `contact.z`; the palm's surface at
/// mid-length on `contact` horizontally. Humans push plates and drawers like this; the
/// retargeted grasp point (between thumb and index tips) then sits a hand's breadth above the
/// contact, and its approach axis is horizontal.
/// One move of a flat-hand plan: the palm's surface at `contact`, facing `dir`, its lower edge
/// `lift` above the contact's height; fingers straight, no wrist roll.
pub fn flat_hand_move(
    spec: &HandSpec,
    contact: Vector3<f64>,
    dir: Vector3<f64>,
    lift: f64,
    peak_speed: f64,
    dwell: f64,
    in_contact: bool,
) -> HumanWaypoint {
    let wrist = flat_hand_wrist(spec, contact, dir, lift);
    HumanWaypoint {
        grasp: grasp_for_wrist(spec, &wrist, Synergy::Flat, 1.0),
        synergy: Synergy::Flat,
        closure: 1.0,
        peak_speed,
        min_duration: 0.5,
        dwell,
        rollable: false,
        contact: in_contact,
    }
}

pub fn flat_hand_wrist(
    spec: &HandSpec,
    contact: Vector3<f64>,
    dir: Vector3<f64>,
    lift: f64,
) -> Isometry3<f64> {
    use nalgebra::{Matrix3, Rotation3};
    let x = dir.cross(&Vector3::z());
    let y = -Vector3::z();
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, dir]),
    ));
    let palm = &spec.palm;
    // Hand-frame point of the palm surface: mid-length, on the ulnar edge.
    let local = Vector3::new(
        palm.length as f64 / 2.0,
        palm.breadth as f64 / 2.0,
        palm.thickness as f64 / 2.0,
    );
    let mut p = contact - r * local;
    p.z = contact.z + palm.breadth as f64 / 2.0 + lift;
    Isometry3::from_parts(p.into(), r)
}
