//! How far the g = 0 human is from being the robot's twin.
//!
//! At g = 0 the human demo of seed s is meant to be the robot expert's demo of seed s performed
//! by the hand: the same grasp-point path, timing and gripper widths, to within the hand's
//! tracking error. [`compare`] measures that on the recorded unified proprio, step by step, so
//! that a test can hold the twin to a budget and a user can see what is left.

use crate::rollout::Recording;
use serde::Serialize;

/// Step-by-step differences between a robot and a human recording of the same seed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TwinReport {
    /// Mean grasp-point distance over the common steps (mm).
    pub mean_mm: f64,
    /// 95th percentile of the grasp-point distance (mm).
    pub p95_mm: f64,
    /// RMS difference of the gripper width (mm).
    pub width_rms_mm: f64,
    /// RMS angle between the two grasp frames (deg).
    pub rot_rms_deg: f64,
    /// Observations in each recording: robot, human.
    pub steps: [usize; 2],
}

impl TwinReport {
    /// |robot steps − human steps|.
    pub fn length_gap(&self) -> usize {
        self.steps[0].abs_diff(self.steps[1])
    }
}

/// Compares the proprio of `robot` and `human` at equal step indices. Past the shorter
/// recording's end, its last observation stands in: a human that runs on is measured against
/// the robot at rest, not dropped.
pub fn compare(robot: &Recording, human: &Recording) -> TwinReport {
    let (r, h) = (&robot.observations, &human.observations);
    let n = r.len().max(h.len());
    let at =
        |v: &[crate::rollout::Observation], t: usize| v[t.min(v.len().saturating_sub(1))].proprio;
    let (mut dist, mut dw2, mut da2) = (Vec::with_capacity(n), 0.0, 0.0);
    for t in 0..n {
        if r.is_empty() || h.is_empty() {
            break;
        }
        let (a, b) = (at(r, t), at(h, t));
        dist.push(1e3 * (a.position() - b.position()).norm() as f64);
        dw2 += (1e3 * (a.width - b.width) as f64).powi(2);
        da2 += (a.rotation().angle_to(&b.rotation()) as f64)
            .to_degrees()
            .powi(2);
    }
    let m = dist.len().max(1) as f64;
    let mean_mm = dist.iter().sum::<f64>() / m;
    dist.sort_by(f64::total_cmp);
    let p95_mm = dist
        .get(((dist.len() as f64 * 0.95).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    TwinReport {
        mean_mm,
        p95_mm,
        width_rms_mm: (dw2 / m).sqrt(),
        rot_rms_deg: (da2 / m).sqrt(),
        steps: [r.len(), h.len()],
    }
}
