//! Waypoint scripts: the shared mechanism of every expert. A task's expert only chooses the
//! waypoints; timing, interpolation and the 10 Hz sampling live here.

use crate::trajectory::{Segment, duration_for_peak_speed};
use nalgebra::Isometry3;

/// Reach a pose with a gripper opening, then optionally dwell there.
#[derive(Clone, Copy, Debug)]
pub struct Waypoint {
    pub tcp: Isometry3<f64>,
    /// Gripper opening at the end of the move (m).
    pub width: f64,
    /// Peak Cartesian speed of the move (m/s).
    pub peak_speed: f64,
    /// Minimum move duration (s): rotations and gripper motions need time even without travel.
    pub min_duration: f64,
    /// Time to stay at the waypoint afterwards (s).
    pub dwell: f64,
    /// The move is close work on an object (grasping, inserting, releasing) even where it is
    /// high above the table: a human mimicking the plan steadies and slows the hand there
    /// ([`crate::expert::human::mimic`]). The robot's script ignores it.
    pub close_work: bool,
}

impl Waypoint {
    pub fn new(tcp: Isometry3<f64>, width: f64, peak_speed: f64) -> Self {
        Self {
            tcp,
            width,
            peak_speed,
            min_duration: 0.3,
            dwell: 0.0,
            close_work: false,
        }
    }

    /// This move as close work ([`Waypoint::close_work`]).
    pub fn close_work(mut self) -> Self {
        self.close_work = true;
        self
    }

    pub fn dwell(mut self, seconds: f64) -> Self {
        self.dwell = seconds;
        self
    }

    pub fn min_duration(mut self, seconds: f64) -> Self {
        self.min_duration = seconds;
        self
    }
}

/// A timed sequence of minimum-jerk segments.
#[derive(Clone, Debug)]
pub struct Script {
    segments: Vec<Segment>,
    /// Start time of each segment (s).
    starts: Vec<f64>,
    /// The waypoint each segment belongs to (its move or its dwell).
    waypoint: Vec<usize>,
    total: f64,
}

impl Script {
    /// Build from a start pose and width.
    pub fn new(start: Isometry3<f64>, start_width: f64, waypoints: &[Waypoint]) -> Self {
        let (mut segments, mut starts, mut waypoint) = (Vec::new(), Vec::new(), Vec::new());
        let (mut at, mut width, mut t) = (start, start_width, 0.0);
        for (i, w) in waypoints.iter().enumerate() {
            let d = (w.tcp.translation.vector - at.translation.vector).norm();
            let duration = duration_for_peak_speed(d, w.peak_speed).max(w.min_duration);
            for (to, to_width, duration) in [(w.tcp, w.width, duration), (w.tcp, w.width, w.dwell)]
            {
                if duration > 0.0 {
                    starts.push(t);
                    waypoint.push(i);
                    segments.push(Segment {
                        from: at,
                        to,
                        from_width: width,
                        to_width,
                        duration,
                    });
                    t += duration;
                    at = to;
                    width = to_width;
                }
            }
        }
        Self {
            segments,
            starts,
            waypoint,
            total: t,
        }
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.total
    }

    /// Pose and opening at time `t` (clamped to the script's span).
    pub fn sample(&self, t: f64) -> Option<(Isometry3<f64>, f64)> {
        let last = self.segments.last()?;
        if t >= self.total {
            return Some((last.to, last.to_width));
        }
        let i = self.starts.partition_point(|s| *s <= t).saturating_sub(1);
        Some(self.segments[i].sample(t - self.starts[i]))
    }

    /// Index of the segment active at time `t`.
    pub fn segment_at(&self, t: f64) -> usize {
        self.starts.partition_point(|s| *s <= t).saturating_sub(1)
    }

    /// Where the script is at time `t`: the waypoint being moved to (or dwelt at) and the
    /// minimum-jerk progress s ∈ [0, 1] along its move (1 during its dwell). `None` for an
    /// empty script; past the end, the last waypoint at s = 1.
    pub fn progress(&self, t: f64) -> Option<(usize, f64)> {
        let last = *self.waypoint.last()?;
        if t >= self.total {
            return Some((last, 1.0));
        }
        let i = self.segment_at(t);
        let w = self.waypoint[i];
        let dwell = i > 0 && self.waypoint[i - 1] == w;
        let seg = &self.segments[i];
        let s = if dwell || seg.duration <= 0.0 {
            1.0
        } else {
            crate::trajectory::min_jerk((t - self.starts[i]) / seg.duration).0
        };
        Some((w, s))
    }

    /// Number of control steps at `rate` Hz that [`Self::targets`] returns.
    pub fn steps(&self, rate: f64) -> usize {
        (self.total * rate).ceil() as usize
    }

    /// Targets at `rate` Hz: the first at t = 1/rate, the last at or after the end.
    pub fn targets(&self, rate: f64) -> Vec<(Isometry3<f64>, f64)> {
        (1..=self.steps(rate))
            .filter_map(|k| self.sample(k as f64 / rate))
            .collect()
    }
}
