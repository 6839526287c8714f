//! Human motion style (the style knobs of docs/design.md §5) as wrist-level signals.
//!
//! Hesitation and overshoot are plans of segments ([`super::MinJerkSegment::hold_for`],
//! [`super::MinJerkSegment::overshoot`]); tremor is an additive offset, here.

use nalgebra::{Rotation3, Vector3};
use rand::RngExt;
use std::f64::consts::TAU;

/// Physiological tremor band (Hz): 8–12 Hz (Elble & Koller 1990).
pub const TREMOR_BAND_HZ: (f64, f64) = (8.0, 12.0);

/// Wrist tremor: three sinusoids at random frequencies in [`TREMOR_BAND_HZ`] along three
/// random orthogonal axes, with random phases. Deterministic given the RNG it was drawn from.
#[derive(Clone, Debug, PartialEq)]
pub struct Tremor {
    /// (frequency Hz, phase rad, axis × amplitude m).
    components: [(f64, f64, Vector3<f32>); 3],
}

impl Tremor {
    /// Tremor whose offset has an RMS norm of `rms_mm` millimetres over time. A non-positive
    /// or NaN amplitude gives a zero tremor (and still draws the same numbers, so that the
    /// RNG stream does not depend on the amplitude).
    pub fn new(rms_mm: f32, rng: &mut impl RngExt) -> Self {
        let axes = Rotation3::new(Vector3::new(
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
        ));
        let amp = if rms_mm.is_nan() || rms_mm <= 0.0 {
            0.0
        } else {
            // Three orthogonal sinusoids of amplitude a: mean square 3·a²/2.
            rms_mm * 1e-3 * (2.0f32 / 3.0).sqrt()
        };
        let mut comp = [(0.0, 0.0, Vector3::zeros()); 3];
        for (k, c) in comp.iter_mut().enumerate() {
            let f = rng.random_range(TREMOR_BAND_HZ.0..TREMOR_BAND_HZ.1);
            let phase = rng.random_range(0.0..TAU);
            *c = (f, phase, axes.matrix().column(k).into_owned() * amp);
        }
        Self { components: comp }
    }

    /// Offset (m) at sim time `t`.
    pub fn offset_at(&self, t: f64) -> Vector3<f32> {
        self.components
            .iter()
            .map(|(f, ph, a)| a * (TAU * f * t + ph).sin() as f32)
            .sum()
    }
}
