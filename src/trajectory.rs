//! Minimum-jerk motion, the profile of human reaching (Flash & Hogan 1985) and of smooth
//! teleoperation. Both experts script their motions as segments of it.

use nalgebra::Isometry3;

/// Minimum-jerk progress `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` and its derivatives for τ ∈ [0, 1] (clamped):
/// `(s, ds/dτ, d²s/dτ²)`. Human reaching follows it (Flash & Hogan 1985); the peak of ds/dτ is
/// 1.875 at τ = ½, so a segment of length L and duration T peaks at 1.875·L/T.
pub fn min_jerk(tau: f64) -> (f64, f64, f64) {
    if tau <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if tau >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let t2 = tau * tau;
    let t3 = t2 * tau;
    let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
    let ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau);
    let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
    (s, ds, dds)
}

/// Peak of `ds/dτ` of [`min_jerk`]: the peak speed is 1.875 × the mean speed.
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;

/// Duration of a minimum-jerk move of `distance` whose peak speed is `peak_speed`.
pub fn duration_for_peak_speed(distance: f64, peak_speed: f64) -> f64 {
    MIN_JERK_PEAK_RATE * distance / peak_speed.max(1e-9)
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
            min_jerk(t / self.duration).0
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
        assert_eq!(min_jerk(0.0).0, 0.0);
        assert_eq!(min_jerk(1.0).0, 1.0);
        let h = 1e-6;
        let v = |t: f64| (min_jerk(t + h).0 - min_jerk(t - h).0) / (2.0 * h);
        assert!((v(0.3) - min_jerk(0.3).1).abs() < 1e-6, "ds/dτ");
        assert!(v(h).abs() < 1e-5 && v(1.0 - h).abs() < 1e-5);
        assert!((v(0.5) - MIN_JERK_PEAK_RATE).abs() < 1e-6);
    }
}
