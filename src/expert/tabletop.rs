//! Shared pieces of tabletop plans: top-down TCP poses yawed about z, a top-down pick-and-place
//! and a closed-gripper push, each as named phases. Tasks choose the poses and speeds (from
//! their `[task]` tables); the phase order and the gripper timing live here, so every task that
//! picks or pushes does it the same way, and a human variant can swap single phases.

use super::Waypoint;
use super::moves::top_down_at_yaw;
use nalgebra::{Isometry3, Vector3};

/// The phases of a top-down pick-and-place, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickPhase {
    /// Move above the object, open.
    Approach,
    /// Go straight down to the grasp pose.
    Descend,
    /// Close on the object; the force-limited finger motor stalls on it.
    Close,
    /// Lift straight up.
    Lift,
    /// Carry at hover height to above the place pose.
    Carry,
    /// Lower onto the support.
    Lower,
    /// Open the gripper.
    Release,
    /// Back straight up, open.
    Retreat,
}

/// Speeds (m/s, peaks of the minimum-jerk profiles) and heights of a pick-and-place.
#[derive(Clone, Copy, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PickPlaceSpeeds {
    /// Free-space moves (the approach).
    pub travel: f64,
    /// Vertical moves close to the table (descend, lift, lower, retreat).
    pub vertical: f64,
    /// Carrying the object.
    pub carry: f64,
    /// TCP height of the approach, carry and retreat moves (m).
    pub hover: f64,
    /// Gripper opening when not holding (m, ≤ 0.08).
    pub open: f64,
}

impl PickPlaceSpeeds {
    /// Every speed times `k` (an operator's pace), the heights and the opening unchanged.
    pub fn scaled(self, k: f64) -> Self {
        Self {
            travel: self.travel * k,
            vertical: self.vertical * k,
            carry: self.carry * k,
            ..self
        }
    }
}

/// An operator's pace for one demo: a speed factor drawn from 1 ± `jitter`.
pub fn pace(rng: &mut dyn rand::Rng, jitter: f64) -> f64 {
    use rand::RngExt;
    1.0 + rng.random_range(-jitter..=jitter)
}

/// The first of `fields` that is not a positive finite number, as (field, problem).
fn first_non_positive(fields: &[(&'static str, f64)]) -> Result<(), (&'static str, &'static str)> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((f, _)) => Err((f, "must be > 0")),
        None => Ok(()),
    }
}

impl PickPlaceSpeeds {
    /// Reject speeds that would stall a script and openings the gripper cannot make; the error
    /// names the field.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        first_non_positive(&[
            ("travel", self.travel),
            ("vertical", self.vertical),
            ("carry", self.carry),
            ("hover", self.hover),
            ("open", self.open),
        ])?;
        if self.open > 2.0 * crate::embodiment::panda::limits::FINGER_STROKE {
            return Err(("open", "must be ≤ 0.08 m, the gripper's stroke"));
        }
        Ok(())
    }
}

/// A top-down pick at `grasp` and place at `place` (TCP poses).
#[derive(Clone, Copy, Debug)]
pub struct PickPlace {
    pub grasp: Isometry3<f64>,
    pub place: Isometry3<f64>,
    pub speeds: PickPlaceSpeeds,
}

impl PickPlace {
    /// The plan as (phase, waypoint) pairs.
    pub fn phases(&self) -> Vec<(PickPhase, Waypoint)> {
        let s = &self.speeds;
        let above = |t: &Isometry3<f64>| {
            let mut a = *t;
            a.translation.vector.z = s.hover;
            a
        };
        use PickPhase::*;
        vec![
            (
                Approach,
                Waypoint::new(above(&self.grasp), s.open, s.travel).min_duration(0.8),
            ),
            (
                Descend,
                Waypoint::new(self.grasp, s.open, s.vertical).dwell(0.2),
            ),
            // The width target is fully shut; the motor's force limit holds the object.
            (
                Close,
                Waypoint::new(self.grasp, 0.0, s.vertical)
                    .min_duration(0.8)
                    .dwell(0.3),
            ),
            (Lift, Waypoint::new(above(&self.grasp), 0.0, s.vertical)),
            (
                Carry,
                Waypoint::new(above(&self.place), 0.0, s.carry).min_duration(0.6),
            ),
            (Lower, Waypoint::new(self.place, 0.0, s.vertical).dwell(0.2)),
            (
                Release,
                Waypoint::new(self.place, s.open, s.vertical)
                    .min_duration(0.8)
                    .dwell(0.2),
            ),
            // Straight up at the slow vertical speed: a fast retreat lags behind its target under
            // the joint velocity limits and swings the open fingers sideways into the object.
            (
                Retreat,
                Waypoint::new(above(&self.place), s.open, s.vertical),
            ),
        ]
    }

    pub fn waypoints(&self) -> Vec<Waypoint> {
        self.phases().into_iter().map(|(_, w)| w).collect()
    }
}

/// The phases of a push with the closed fingertips, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PushPhase {
    /// Move, closed, above the point behind the contact.
    Approach,
    /// Go down to push height, short of the face by the standoff.
    Descend,
    /// Push along the direction to the end point, and hold it while the pushed object settles
    /// against its stop.
    Push,
    /// Back off along the push line, so the lift cannot drag the object.
    BackOff,
    /// Back up to hover height.
    Retreat,
}

/// Speeds (m/s, minimum-jerk peaks), heights and times of a push.
#[derive(Clone, Copy, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PushTiming {
    /// The push itself.
    pub speed: f64,
    /// Moves through free space (the approach).
    pub travel: f64,
    /// Vertical moves and the back-off: short moves that would otherwise be too fast for the
    /// joint velocity limits, whose lag bends the path.
    pub vertical: f64,
    /// TCP height of the approach and retreat (m).
    pub hover: f64,
    /// How far to back off along the push line after the hold (m).
    pub back_off: f64,
    /// How long to hold the end point (s).
    pub hold: f64,
}

impl PushTiming {
    /// Every speed times `k` (an operator's pace), the distances and the hold unchanged.
    pub fn scaled(self, k: f64) -> Self {
        Self {
            speed: self.speed * k,
            travel: self.travel * k,
            vertical: self.vertical * k,
            ..self
        }
    }
}

/// A straight push by the closed fingers, the jaw across the push direction. Poses are TCP
/// positions at push height; the fingers' contact face is [`FINGER_HALF_DEPTH`] ahead of the TCP.
#[derive(Clone, Copy, Debug)]
pub struct Push {
    /// TCP where the push starts (short of the contact).
    pub from: Vector3<f64>,
    /// TCP where the push ends.
    pub to: Vector3<f64>,
    pub timing: PushTiming,
}

impl PushTiming {
    /// Reject speeds that would stall a script; the error names the field.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        first_non_positive(&[
            ("speed", self.speed),
            ("travel", self.travel),
            ("vertical", self.vertical),
            ("hover", self.hover),
        ])?;
        if !(self.back_off.is_finite() && self.back_off >= 0.0 && self.hold >= 0.0) {
            return Err(("back_off", "back_off and hold must be ≥ 0"));
        }
        Ok(())
    }
}

/// Half the depth of a Panda finger along the push direction (m): the pad box is 17 mm deep.
pub const FINGER_HALF_DEPTH: f64 = 0.0085;

impl Push {
    /// Unit horizontal push direction.
    pub fn direction(&self) -> Vector3<f64> {
        let mut d = self.to - self.from;
        d.z = 0.0;
        d.try_normalize(1e-9).unwrap_or_else(Vector3::x)
    }

    pub fn phases(&self) -> Vec<(PushPhase, Waypoint)> {
        let dir = self.direction();
        // TCP x along the push: the closed fingers side by side across it, their 17 mm depth
        // along it, and the palm's long axis across it too.
        let yaw = dir.y.atan2(dir.x);
        let at = |p: Vector3<f64>| top_down_at_yaw(p, yaw);
        let t = &self.timing;
        let up = |p: Vector3<f64>| Vector3::new(p.x, p.y, t.hover);
        let back = self.to - dir * t.back_off;
        use PushPhase::*;
        vec![
            (
                Approach,
                Waypoint::new(at(up(self.from)), 0.0, t.travel).min_duration(0.8),
            ),
            (
                Descend,
                Waypoint::new(at(self.from), 0.0, t.vertical).dwell(0.1),
            ),
            (Push, Waypoint::new(at(self.to), 0.0, t.speed).dwell(t.hold)),
            (BackOff, Waypoint::new(at(back), 0.0, t.vertical)),
            (Retreat, Waypoint::new(at(up(back)), 0.0, t.vertical)),
        ]
    }

    pub fn waypoints(&self) -> Vec<Waypoint> {
        self.phases().into_iter().map(|(_, w)| w).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expert::moves::nearest_grasp_yaw;
    use std::f64::consts::PI;

    #[test]
    fn nearest_grasp_yaw_maps_into_the_half_open_range_and_keeps_the_jaw_axis() {
        for k in -20..=20 {
            let y = k as f64 * 0.37;
            let f = nearest_grasp_yaw(y);
            assert!((-PI / 2.0..PI / 2.0).contains(&f), "{y} -> {f}");
            // Same jaw line: the folded and original yaw differ by a whole number of half turns.
            let n = (y - f) / PI;
            assert!((n - n.round()).abs() < 1e-9, "{y} -> {f}");
        }
    }

    #[test]
    fn top_down_at_yaw_points_down_and_opens_across_the_yaw_direction() {
        let t = top_down_at_yaw(Vector3::new(0.5, 0.0, 0.1), 0.6);
        assert!(((t.rotation * Vector3::z()) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let jaw = t.rotation * Vector3::y();
        let dir = Vector3::new(0.6f64.cos(), 0.6f64.sin(), 0.0);
        assert!(jaw.dot(&dir).abs() < 1e-12);
    }
}
