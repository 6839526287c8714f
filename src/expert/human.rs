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
use crate::embodiment::retarget::Retargeter;
use crate::expert::{Script, Waypoint};
use crate::rollout::CONTROL_HZ;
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
    /// The gripper width (m) the fingers open to at the end of the move, as the robot plan
    /// gives it; `None` drives the fingers by `closure` instead (a task's own hand shapes).
    pub width: Option<f64>,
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
    /// How far past the closure where the fingers met an object a grasp squeezes (a width of
    /// 0, or a closing `closure`; [`HumanDriver`]); 1 squeezes on to the closed shape, as the
    /// jaw squeezes. A task lowers it for an object that the curling fingers roll in the hand.
    pub squeeze: f64,
}

/// Map a robot gripper opening (m) to a pinch closure: open at 8 cm, shut at 0.
pub fn closure_for_width(width: f64) -> f64 {
    (1.0 - width / crate::embodiment::proprio::MAX_WIDTH as f64).clamp(0.0, 1.0)
}

/// The robot plan as a human pinch, with no gap applied. A move is in contact where the plan
/// marks it as close work or it ends within 5 cm of the table.
pub fn mimic(plan: &[Waypoint]) -> Vec<HumanWaypoint> {
    // A plan that never opens the jaw (a push) is closed-hand work: the hand pinches its
    // fingertips with the other fingers tucked, as a person pushing with them does.
    let synergy = if plan.iter().all(|w| w.width <= 0.0) {
        Synergy::Tip
    } else {
        Synergy::Pinch
    };
    plan.iter()
        .map(|w| HumanWaypoint {
            grasp: w.tcp,
            synergy,
            closure: closure_for_width(w.width),
            width: Some(w.width),
            peak_speed: w.peak_speed,
            min_duration: w.min_duration,
            dwell: w.dwell,
            rollable: true,
            contact: w.close_work || w.tcp.translation.z < 0.05,
            squeeze: 1.0,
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

/// A hand in a task scene, driven by a human plan at 10 Hz, the way the Panda is driven by
/// the robot's plan.
///
/// Timing and interpolation are the robot's: the plan becomes a [`Script`] (the same
/// minimum-jerk segments, durations and 10 Hz sampling as the robot expert's), and each 10 Hz
/// target is approached linearly over its control period, as the Panda's Cartesian controller
/// does. Two things make the hand act as a gripper would:
/// - **a grasp-point servo**: every physics step the wrist is placed so that the grasp point
///   (midway between the thumb's and the index's pads, where retargeting reads the pose) sits
///   on the target, given the fingers' *measured* angles. Fingers that close, stall on an object or open therefore never
///   drag the grasp point, as a parallel jaw's closing never moves its TCP;
/// - **width tracking**: a waypoint that gives a gripper width (every move taken from the robot
///   plan) drives the fingers to the closure whose free thumb–index gap is that width, rate
///   limited as the Panda's jaw is ([`GRIPPER_SPEED`], times the gap's speed ratio); a width of 0
///   squeezes past contact, as the jaw squeezes, up to the waypoint's
///   [`HumanWaypoint::squeeze`]. Waypoints of a task's own human variants may give a closure
///   instead.
pub struct HumanDriver {
    pub hand: Hand,
    pub ctrl: HandController,
    pub retarget: Retargeter,
    spec: HandSpec,
    plan: Vec<HumanWaypoint>,
    script: Script,
    /// Where the hand begins (the script's start).
    at0: Isometry3<f64>,
    tick: usize,
    /// Sim time of the first tick (the script's t = 0) and of the current one. Between two
    /// 10 Hz targets the grasp point follows the script itself, where the Panda's controller
    /// interpolates linearly: the same poses at every tick, without the corners.
    start: Option<f64>,
    tick_start: f64,
    /// Width mode: the commanded width of this tick and the rate-limited reference (m).
    width_target: f64,
    width_ref: f64,
    /// Closure mode: the closure at the start and at the end of this tick.
    closure_from: f64,
    closure_to: f64,
    synergy: Synergy,
    width_mode: bool,
    contact: bool,
    /// Fastest width change (m/s).
    width_rate: f64,
    /// Closure added to the kinematic model's so that the measured gap tracks the width.
    width_trim: f64,
    /// The jaw's full opening opens the hand all the way ([`GapTable::closure_for`]): only once
    /// the hand moves on from where it let go, since opening wide in place pushes what it
    /// just released.
    open_wide: bool,
    /// The width the fingers last held an object at (while squeezing), and the cap a release
    /// from it opens to ([`crate::embodiment::gap::StyleGap::narrow_release`]).
    held_width: Option<f64>,
    /// The closure at which the closing fingers met an object, and how far past it the
    /// current waypoint squeezes ([`Self::squeeze_cap`]).
    stall_closure: Option<f64>,
    squeeze: f64,
    /// The closure commanded at the last physics step.
    last_closure: f64,
    release_cap: Option<f64>,
    narrow_release: f64,
    gaps: GapTable,
    tremor_mm: f64,
    tremor_phase: [f64; 3],
}

/// Share of the gap's tremor amplitude left while the hand works in contact with the scene
/// (placing, pushing, grasping near the table). At the full 3 mm a 9 Hz tremor shakes the hand
/// at ≈ 1 g; kept at that in contact it knocked the just-released egg off the plate's centre.
/// No person placing an egg shakes like that: people steady a hand that works close to things,
/// as the speed knob already assumes (√ratio in contact). 0.6 mm of a 3 mm tremor is left, a
/// braced hand's physiological tremor (the choice is in docs/experiments/instrument.md,
/// "Session 20").
pub const TREMOR_IN_CONTACT: f64 = 0.2;

/// The Panda's jaw opening speed (m/s), which the hand's width tracking matches at g = 0.
pub const GRIPPER_SPEED: f64 = crate::embodiment::panda::limits::GRIPPER_SPEED;

/// Peak wrist angular speed of a person (rad/s): a brisk wrist turn. Moves that rotate faster
/// than this take longer. The robot's own plans stay below it (the Panda's Cartesian angular
/// limit is 2.5 rad/s), so at g = 0 it never changes the robot's timing.
pub const HUMAN_PEAK_ANG_SPEED: f64 = 3.0;

/// Width tracking's integral gain (closure per metre of gap error per second): closes a
/// 1 mm error in ≈ 50 ms at the pinch's ≈ 0.13 m of gap per unit of closure.
const WIDTH_TRIM_GAIN: f64 = 150.0;
/// Largest closure trim: the model and the simulated fingers differ by millimetres, not more.
const WIDTH_TRIM: f64 = 0.1;

/// Free thumb–index gap (m) against closure for each synergy, sampled once: the inverse gives
/// the closure that opens the pinch to a width.
#[derive(Clone, Debug)]
struct GapTable {
    by_synergy: Vec<(Synergy, Vec<f64>)>,
}

const GAP_SAMPLES: usize = 64;

/// Width range below the jaw's full opening over which the hand blends into its open shape (m).
const OPEN_BLEND: f64 = 0.005;

impl GapTable {
    fn new(spec: &HandSpec, retarget: &Retargeter) -> Self {
        let by_synergy = Synergy::ALL
            .iter()
            .map(|&syn| {
                let g = (0..=GAP_SAMPLES)
                    .map(|i| pinch_gap_at(spec, retarget, syn, i as f64 / GAP_SAMPLES as f64))
                    .collect();
                (syn, g)
            })
            .collect();
        Self { by_synergy }
    }

    /// The smallest closure at which the width reads `width`; 1 (the closed shape, which
    /// squeezes past contact) for a width of 0, and 0 (the synergy's open shape) for the jaw's
    /// full opening: an open hand is opened all the way, and reads the jaw's maximum as the
    /// jaw does (widths are clamped there), blended in over the last [`OPEN_BLEND`].
    fn closure_for(&self, synergy: Synergy, width: f64) -> f64 {
        if width <= 0.0 {
            return 1.0;
        }
        let full = crate::embodiment::proprio::MAX_WIDTH as f64;
        if width >= full {
            return 0.0;
        }
        let c = self.closure_at_width(synergy, width);
        c * ((full - width) / OPEN_BLEND).min(1.0)
    }

    fn closure_at_width(&self, synergy: Synergy, width: f64) -> f64 {
        let Some((_, g)) = self.by_synergy.iter().find(|(s, _)| *s == synergy) else {
            return 0.0;
        };
        if width >= g[0] {
            return 0.0;
        }
        for i in 1..g.len() {
            if g[i] <= width {
                let t = (g[i - 1] - width) / (g[i - 1] - g[i]).max(1e-12);
                return (i as f64 - 1.0 + t) / GAP_SAMPLES as f64;
            }
        }
        1.0
    }
}

/// The width (m) retargeting reads for `synergy` at `closure`, free of any object.
fn pinch_gap_at(spec: &HandSpec, retarget: &Retargeter, synergy: Synergy, closure: f64) -> f64 {
    let q = spec
        .synergy_targets(synergy.name(), closure as f32)
        .unwrap_or_else(|| vec![0.0; spec.num_dofs()]);
    let kp = HandKeypoints::from_model(spec, &Isometry3::identity(), &q);
    retarget.width(&kp) as f64
}

/// The closure of `synergy` whose free thumb–index gap is `width` (m): how the hand opens to a
/// gripper width. 0 when the open shape is narrower, 1 for a width of 0 (squeeze).
pub fn closure_for_gap(spec: &HandSpec, synergy: Synergy, width: f64) -> f64 {
    GapTable::new(spec, &Retargeter::new(spec)).closure_for(synergy, width)
}

/// The grasp point in the wrist frame for finger angles `q` (the retargeting's grasp frame).
fn grasp_in_wrist(spec: &HandSpec, q: &[f32]) -> Isometry3<f32> {
    let kp = HandKeypoints::from_model(spec, &Isometry3::identity(), q);
    let retarget = Retargeter::new(spec);
    Isometry3::from_parts(
        Translation3::from(retarget.pinch_point(&kp)),
        retarget.grasp_rotation(),
    )
}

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
    grasp.cast::<f32>() * grasp_in_wrist(spec, &q).inverse()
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
    /// Plan the moves from `start`: the grasp pose where the hand begins and its width.
    pub fn new(
        hand: Hand,
        ctrl: HandController,
        spec: HandSpec,
        start: (Isometry3<f64>, f64),
        plan: &[HumanWaypoint],
        gap: &Gap,
        rng: &mut dyn rand::Rng,
    ) -> Self {
        let (at0, width0) = start;
        // The robot's timing rule, with a person's wrist-speed floor on rotations.
        let mut at = at0;
        let waypoints: Vec<Waypoint> = plan
            .iter()
            .map(|w| {
                let ang = (at.rotation.inverse() * w.grasp.rotation).angle();
                at = w.grasp;
                Waypoint {
                    tcp: w.grasp,
                    width: w.width.unwrap_or(0.0),
                    peak_speed: w.peak_speed,
                    min_duration: w
                        .min_duration
                        .max(duration_for_peak_speed(ang, HUMAN_PEAK_ANG_SPEED)),
                    dwell: w.dwell,
                    close_work: w.contact,
                }
            })
            .collect();
        let script = Script::new(at0, width0, &waypoints);
        let retarget = Retargeter::new(&spec);
        let gaps = GapTable::new(&spec, &retarget);
        let tremor_phase = [
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..6.3),
        ];
        let closure0 = gaps.closure_for(Synergy::Pinch, width0);
        Self {
            hand,
            ctrl,
            retarget,
            spec,
            plan: plan.to_vec(),
            script,
            at0,
            tick: 0,
            start: None,
            tick_start: 0.0,
            width_target: width0,
            width_ref: width0,
            closure_from: closure0,
            closure_to: closure0,
            synergy: Synergy::Pinch,
            width_mode: true,
            contact: false,
            width_rate: GRIPPER_SPEED * gap.speed.ratio as f64,
            width_trim: 0.0,
            open_wide: true,
            held_width: None,
            stall_closure: None,
            squeeze: 1.0,
            last_closure: closure0,
            release_cap: None,
            narrow_release: gap.style.narrow_release as f64,
            gaps,
            tremor_mm: gap.style.tremor_mm as f64,
            tremor_phase,
        }
    }

    /// Number of 10 Hz control steps in the plan.
    pub fn total_ticks(&self) -> usize {
        self.script.steps(CONTROL_HZ)
    }

    pub fn spec(&self) -> &HandSpec {
        &self.spec
    }

    /// Advance the hand by one physics step: the grasp-point servo, the fingers, tremor, then
    /// the controller's motor targets.
    pub fn physics_step(&mut self, sim: &mut crate::sim::Sim) {
        let dt = sim.dt() as f64;
        let now = sim.time();
        // What retargeting will read now: the grasp point in the wrist frame and the free gap,
        // from the simulated bodies (the fingers' links sag and flex a little away from the
        // kinematic model of their joint angles).
        let kp = HandKeypoints::from_sim(&self.hand, sim);
        let wrist = self.hand.wrist_pose(sim);
        let mid = self.retarget.pinch_point(&kp);
        let mid_in_wrist = wrist.inverse_transform_point(&mid.into()).coords;
        let inv = Isometry3::from_parts(
            Translation3::from(mid_in_wrist),
            self.retarget.grasp_rotation(),
        )
        .inverse();
        // The fingers: width mode rate-limits the width as the Panda's jaw does, and trims the
        // closure until the measured gap is the commanded one; 0 squeezes.
        let measured = self.retarget.width(&kp) as f64;
        let raw = if self.width_mode {
            let max = self.width_rate * dt;
            self.width_ref += (self.width_target - self.width_ref).clamp(-max, max);
            if self.width_target <= 0.0 && self.width_ref <= 0.0 {
                self.held_width = Some(measured);
                1.0
            } else {
                let e = measured - self.width_ref;
                let tracking =
                    self.width_ref < crate::embodiment::proprio::MAX_WIDTH as f64 - OPEN_BLEND;
                if tracking && e.abs() < 0.02 {
                    self.width_trim =
                        (self.width_trim + WIDTH_TRIM_GAIN * e * dt).clamp(-WIDTH_TRIM, WIDTH_TRIM);
                }
                let c = if self.open_wide {
                    self.gaps.closure_for(self.synergy, self.width_ref)
                } else {
                    self.gaps.closure_at_width(self.synergy, self.width_ref)
                };
                if c > 0.0 {
                    (c + self.width_trim).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }
        } else {
            let s = ((now + dt - self.tick_start) * CONTROL_HZ).clamp(0.0, 1.0);
            self.closure_from + (self.closure_to - self.closure_from) * s
        };
        let closure = self.squeeze_cap(sim, raw, measured);
        // The servo: the wrist that puts the grasp point on the target, now and one step ahead
        // (the controller's velocity feed-forward).
        let t0 = self.start.unwrap_or(now);
        let at = |t: f64| {
            let g = self.script.sample(t - t0).map_or(self.at0, |(g, _)| g);
            g.cast::<f32>() * inv
        };
        let (w0, w1) = (at(now + dt), at(now + 2.0 * dt));
        self.ctrl.command(
            now,
            WristCommand::Track {
                at: now + dt,
                pose: w0,
                next: w1,
                dt,
            },
            self.synergy,
            closure as f32,
        );
        if self.tremor_mm > 0.0 {
            // Physiological tremor: a few mm at 8–12 Hz, on each axis with its own phase.
            let a = self.tremor_mm * 1e-3 * if self.contact { TREMOR_IN_CONTACT } else { 1.0 };
            let t = now * 2.0 * std::f64::consts::PI * 9.0;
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

    /// The closure `raw` with the squeeze capped at the waypoint's [`HumanWaypoint::squeeze`]
    /// past where the closing fingers met an object, as a force-limited jaw stops pressing:
    /// fingers that curl on to the closed shape roll what they hold in the hand. Width-driven
    /// and closure-driven moves alike; a squeeze of 1 never caps. The fingers meet an object
    /// when the thumb and the index both touch one while the command still closes; they are
    /// then at the closure whose free gap is the measured one (plus the width tracking's trim,
    /// which makes up the model's error). Opening below that closure ends the hold.
    fn squeeze_cap(&mut self, sim: &crate::sim::Sim, raw: f64, measured: f64) -> f64 {
        match self.stall_closure {
            Some(c) if raw < c => self.stall_closure = None,
            None if raw > self.last_closure + 1e-6 && self.pinch_touches(sim) => {
                let c = (self.gaps.closure_at_width(self.synergy, measured) + self.width_trim)
                    .clamp(0.0, 1.0);
                self.stall_closure = Some(c);
            }
            _ => {}
        }
        let closure = self
            .stall_closure
            .map_or(raw, |c| raw.min((c + self.squeeze).min(1.0)));
        self.last_closure = closure;
        closure
    }

    /// Whether the thumb and the index finger both touch an object.
    fn pinch_touches(&self, sim: &crate::sim::Sim) -> bool {
        use crate::sim::groups::OBJECT;
        (0..2).all(|i| {
            self.hand.finger_bodies(i).iter().any(|&b| {
                crate::task::support::body_touches(sim, b, |c| {
                    c.collision_groups().memberships.intersects(OBJECT)
                })
            })
        })
    }

    /// Issue the command of the current 10 Hz tick. Returns false when the plan is over.
    pub fn command(&mut self, sim: &crate::sim::Sim) -> bool {
        if self.tick >= self.total_ticks() {
            return false;
        }
        let now = sim.time();
        self.start.get_or_insert(now);
        self.tick_start = now;
        let t = (self.tick + 1) as f64 / CONTROL_HZ;
        let Some(((_, width), (i, s))) = self.script.sample(t).zip(self.script.progress(t)) else {
            return false;
        };
        let w = self.plan[i];
        let prev = i.checked_sub(1).map(|p| self.plan[p]);
        self.contact = w.contact || prev.is_some_and(|p| p.contact);
        let (old_closure, old_synergy) = (self.closure_to, self.synergy);
        let full = crate::embodiment::proprio::MAX_WIDTH as f64;
        self.synergy = w.synergy;
        self.squeeze = w.squeeze;
        self.width_mode = w.width.is_some();
        if self.width_mode {
            // The jaw's full opening opens the hand all the way only once the hand moves on
            // from where it let go: opening wide in place pushes what it just released.
            self.open_wide = prev.is_some_and(|p| p.width.is_some_and(|v| v >= full));
            if width < self.width_target || width <= 0.0 {
                // Closing again: a new grasp ends the last release.
                self.release_cap = None;
            } else if self.width_target <= 0.0 && width > 0.0 {
                // A release from a hold: the style's narrowing of the opening.
                self.release_cap = self.held_width.take().map(|h| {
                    let narrow = (h + RELEASE_CLEARANCE).min(full);
                    full - self.narrow_release * (full - narrow)
                });
            }
            self.width_target = self.release_cap.map_or(width, |c| width.min(c));
            if self.release_cap.is_some_and(|c| c < full) {
                self.open_wide = false;
            }
        } else {
            // A synergy change happens from an open hand.
            let from = match prev {
                Some(p) if p.synergy == w.synergy => p.closure,
                _ => 0.0,
            };
            self.closure_from = if old_synergy == w.synergy {
                old_closure
            } else {
                from
            };
            self.closure_to = from + (w.closure - from) * s;
            // Keep the width reference where the fingers are, for a later width-mode move.
            self.width_ref = pinch_gap_at(&self.spec, &self.retarget, w.synergy, self.closure_to)
                .min(crate::embodiment::proprio::MAX_WIDTH as f64);
            self.width_target = self.width_ref;
        }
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

/// How much wider than the held object (m) a narrow release opens the thumb and index tips.
pub const RELEASE_CLEARANCE: f64 = 0.02;

/// A closure-driven plan whose releases open only until the fingers clear an object `width`
/// (m) wide ([`RELEASE_CLEARANCE`] past it), and stay there until the next grasp: a pinch
/// opening fully sweeps its thumb through a small object and rolls it off its support. For a
/// task's own hand shapes (side pinches); width-driven moves open as the plan says.
pub fn narrow_releases(
    spec: &HandSpec,
    plan: Vec<HumanWaypoint>,
    width: f64,
) -> Vec<HumanWaypoint> {
    let mut held = false;
    let mut open_at: Option<f64> = None;
    plan.into_iter()
        .map(|mut w| {
            let c = contact_closure(spec, w.synergy, width);
            let closes = w.closure > c;
            if w.width.is_none() && !closes {
                if held {
                    open_at = Some(contact_closure(spec, w.synergy, width + RELEASE_CLEARANCE));
                }
                if let Some(o) = open_at {
                    w.closure = w.closure.max(o);
                }
            }
            if closes {
                open_at = None;
            }
            held = closes;
            w
        })
        .collect()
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
        width: None,
        rollable: false,
        contact: in_contact,
        squeeze: 1.0,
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
