//! Minimum-jerk motion, the profile of human reaching (Flash & Hogan 1985) and of smooth
//! teleoperation. Both experts script their motions as segments of it.

use nalgebra::Isometry3;

/// Normalised minimum-jerk position s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ ∈ [0, 1].
pub fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Peak of ds/dτ for the minimum-jerk profile: the peak speed is 1.875 × the mean speed.
pub const MIN_JERK_PEAK_RATIO: f64 = 1.875;

/// Duration of a minimum-jerk move of `distance` whose peak speed is `peak_speed`.
pub fn duration_for_peak_speed(distance: f64, peak_speed: f64) -> f64 {
    MIN_JERK_PEAK_RATIO * distance / peak_speed.max(1e-9)
}

/// A pose-to-pose minimum-jerk segment: position interpolated linearly along s, orientation by
/// slerp along s.
#[derive(Clone, Copy, Debug)]
pub struct Segment {
    pub from: Isometry3<f64>,
    pub to: Isometry3<f64>,
    pub from_width: f64,
    pub to_width: f64,
    /// Seconds. Zero means a jump.
    pub duration: f64,
}

impl Segment {
    /// Pose and gripper opening `t` seconds into the segment.
    pub fn sample(&self, t: f64) -> (Isometry3<f64>, f64) {
        let s = if self.duration <= 0.0 {
            1.0
        } else {
            min_jerk(t / self.duration)
        };
        (
            self.from.lerp_slerp(&self.to, s),
            self.from_width + (self.to_width - self.from_width) * s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_starts_and_ends_at_rest_with_the_known_peak() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        let h = 1e-6;
        let v = |t: f64| (min_jerk(t + h) - min_jerk(t - h)) / (2.0 * h);
        assert!(v(h).abs() < 1e-5 && v(1.0 - h).abs() < 1e-5);
        assert!((v(0.5) - MIN_JERK_PEAK_RATIO).abs() < 1e-6);
    }
}
