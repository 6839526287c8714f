//! The hand's geometry, joints and synergies as data (`embodiments/human_hand.toml`), and its
//! forward kinematics in plain nalgebra, independent of rapier.
//!
//! The FK here is what the sim's multibody must agree with (a test checks it), and what places
//! the unsimulated ring and pinky keypoints.

use super::HandError;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The default hand, embedded so that the crate works without its data directory.
const DEFAULT_TOML: &str = include_str!("../../../embodiments/human_hand.toml");

/// Finger names in MANO/HaMeR keypoint order. A spec must list exactly these, in this order.
pub const FINGER_NAMES: [&str; 5] = ["thumb", "index", "middle", "ring", "pinky"];

/// Synergy names a spec must define (see [`super::Synergy`]).
pub const SYNERGY_NAMES: [&str; 6] = ["open", "pinch", "power", "lateral", "flat", "tip"];

/// The palm: a box from the wrist (x = 0) to the MCP line (x = `length`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PalmSpec {
    /// Wrist to MCP line (m).
    pub length: f32,
    /// Radial-ulnar breadth (m).
    pub breadth: f32,
    /// Dorsal-palmar thickness (m).
    pub thickness: f32,
    /// Palm mass (kg), including the unsimulated fingers.
    pub mass: f32,
}

/// Settings shared by every simulated finger joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerCommon {
    /// Phalanx density (kg/m³).
    pub density: f32,
    /// Position servo stiffness (N·m/rad).
    pub stiffness: f32,
    /// Position servo damping (N·m·s/rad).
    pub damping: f32,
    /// Reflected inertia per DoF (kg·m²).
    pub armature: f32,
}

/// The six motorised DoFs that carry the wrist.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarrierSpec {
    /// Servo natural frequency (Hz), AccelerationBased.
    pub frequency_hz: f32,
    /// Servo damping ratio.
    pub damping_ratio: f32,
    /// Force limit of the prismatic DoFs (N).
    pub max_force: f32,
    /// Torque limit of the revolute DoFs (N·m).
    pub max_torque: f32,
    /// Mass of each invisible carrier link (kg).
    pub link_mass: f32,
    /// Principal inertia of each carrier link (kg·m²).
    pub link_inertia: f32,
}

/// One revolute joint and the link after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    /// Rotation axis in the frame of the previous link (normalised when used).
    pub axis: [f32; 3],
    /// Joint range (deg).
    pub range_deg: [f32; 2],
    /// Motor torque limit (N·m).
    pub max_torque: f32,
    /// Length of the link after the joint (m); 0 = a virtual link at the same point.
    pub length: f32,
    /// Capsule radius of that link (m); ignored for a virtual link.
    pub radius: f32,
}

/// One finger: a base frame on the palm and a chain of joints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    pub name: String,
    /// Not simulated: its joint angles copy this finger's (which must be simulated).
    #[serde(default)]
    pub mirror: Option<String>,
    /// Base (first joint) position in the palm frame (m).
    pub base: [f32; 3],
    /// Base frame rotation as roll, pitch, yaw (deg), R = Rz·Ry·Rx.
    pub base_rpy_deg: [f32; 3],
    pub joints: Vec<JointSpec>,
}

impl FingerSpec {
    pub fn simulated(&self) -> bool {
        self.mirror.is_none()
    }

    /// Base pose in the palm frame.
    pub fn base_pose(&self) -> Isometry3<f32> {
        let [r, p, y] = self.base_rpy_deg.map(f32::to_radians);
        Isometry3::from_parts(
            Translation3::new(self.base[0], self.base[1], self.base[2]),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }
}

/// A synergy's two shapes: joint targets (deg) at closure 0 and closure 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynergySpec {
    pub pre: Vec<f32>,
    pub closed: Vec<f32>,
}

/// Object placements in the hand frame, per grasp family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placements {
    /// Object centre for a top-down pinch (m, hand frame).
    pub pinch: [f32; 3],
    /// Object centre for a side grasp (m, hand frame).
    pub side: [f32; 3],
}

/// The whole hand. Load with [`HandSpec::load`] or take [`HandSpec::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    pub palm: PalmSpec,
    pub fingers_common: FingerCommon,
    pub carrier: CarrierSpec,
    pub placements: Placements,
    pub fingers: Vec<FingerSpec>,
    pub synergies: BTreeMap<String, SynergySpec>,
}

impl Default for HandSpec {
    /// The embedded `embodiments/human_hand.toml` (a test checks that it parses and validates),
    /// parsed once per process.
    fn default() -> Self {
        static SPEC: std::sync::OnceLock<HandSpec> = std::sync::OnceLock::new();
        SPEC.get_or_init(|| {
            Self::from_toml_str(DEFAULT_TOML, "embodiments/human_hand.toml (embedded)")
                .unwrap_or_else(|e| panic!("the embedded hand spec is invalid: {e}"))
        })
        .clone()
    }
}

impl HandSpec {
    /// Radius (m) of finger `name`'s phalanx `back` bodies before its tip (0: the distal
    /// one), counting only links that have a body; 0 for a finger or link the spec lacks.
    pub fn phalanx_radius(&self, name: &str, back: usize) -> f32 {
        self.fingers
            .iter()
            .find(|f| f.name == name)
            .and_then(|f| f.joints.iter().rev().filter(|j| j.length > 0.0).nth(back))
            .map_or(0.0, |j| j.radius)
    }

    /// Read and validate a spec file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, HandError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| HandError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, HandError> {
        let spec: HandSpec = toml::from_str(text).map_err(|e| HandError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        spec.validate().map_err(|message| HandError::Invalid {
            path: origin.to_string(),
            message,
        })?;
        Ok(spec)
    }

    fn validate(&self) -> Result<(), String> {
        let names: Vec<&str> = self.fingers.iter().map(|f| f.name.as_str()).collect();
        if names != FINGER_NAMES {
            return Err(format!(
                "fingers must be {FINGER_NAMES:?} in that order, got {names:?}"
            ));
        }
        let pos = |x: f32| x.is_finite() && x > 0.0;
        let pl = &self.placements;
        if !pl.pinch.iter().chain(&pl.side).all(|x| x.is_finite()) {
            return Err("placements must be finite".to_string());
        }
        let p = &self.palm;
        for (field, v) in [
            ("palm.length", p.length),
            ("palm.breadth", p.breadth),
            ("palm.thickness", p.thickness),
            ("palm.mass", p.mass),
            ("fingers_common.density", self.fingers_common.density),
            ("fingers_common.stiffness", self.fingers_common.stiffness),
            ("carrier.frequency_hz", self.carrier.frequency_hz),
            ("carrier.damping_ratio", self.carrier.damping_ratio),
            ("carrier.max_force", self.carrier.max_force),
            ("carrier.max_torque", self.carrier.max_torque),
            ("carrier.link_mass", self.carrier.link_mass),
            ("carrier.link_inertia", self.carrier.link_inertia),
        ] {
            if !pos(v) {
                return Err(format!("{field} must be a positive number, got {v}"));
            }
        }
        for (field, v) in [
            ("fingers_common.damping", self.fingers_common.damping),
            ("fingers_common.armature", self.fingers_common.armature),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{field} must be ≥ 0, got {v}"));
            }
        }
        for f in &self.fingers {
            if let Some(m) = &f.mirror {
                let ok = self
                    .fingers
                    .iter()
                    .any(|g| &g.name == m && g.simulated() && g.joints.len() == f.joints.len());
                if !ok {
                    return Err(format!(
                        "fingers.{}.mirror = {m:?} must name a simulated finger with as many joints",
                        f.name
                    ));
                }
            }
            if !f.base.iter().chain(&f.base_rpy_deg).all(|x| x.is_finite()) {
                return Err(format!("fingers.{}.base must be finite", f.name));
            }
            let links = f.joints.iter().filter(|j| j.length > 0.0).count();
            if links != 3 {
                return Err(format!(
                    "fingers.{} needs exactly 3 phalanges (joints with length > 0) for its 4 \
                     keypoints, got {links}",
                    f.name
                ));
            }
            for j in &f.joints {
                let [lo, hi] = j.range_deg;
                let axis = Vector3::from(j.axis);
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(format!(
                        "{}.range_deg must be [lo, hi] with lo < hi",
                        j.name
                    ));
                }
                if !axis.norm().is_finite() || axis.norm() <= 1e-6 {
                    return Err(format!("{}.axis must be a non-zero vector", j.name));
                }
                if !(j.length.is_finite() && j.length >= 0.0) {
                    return Err(format!("{}.length must be ≥ 0", j.name));
                }
                if j.length > 0.0 && !pos(j.radius) {
                    return Err(format!("{}.radius must be > 0", j.name));
                }
                if f.simulated() && !pos(j.max_torque) {
                    return Err(format!("{}.max_torque must be > 0", j.name));
                }
            }
        }
        let n = self.num_dofs();
        for name in SYNERGY_NAMES {
            let Some(s) = self.synergies.get(name) else {
                return Err(format!("synergies.{name} is missing"));
            };
            for (field, v) in [("pre", &s.pre), ("closed", &s.closed)] {
                if v.len() != n {
                    return Err(format!(
                        "synergies.{name}.{field} has {} values, the hand has {n} simulated DoFs",
                        v.len()
                    ));
                }
                for (k, (a, j)) in v.iter().zip(self.simulated_joints()).enumerate() {
                    let [lo, hi] = j.range_deg;
                    if !(a.is_finite() && (lo..=hi).contains(a)) {
                        return Err(format!(
                            "synergies.{name}.{field}[{k}] = {a}° is outside {} range [{lo}, {hi}]°",
                            j.name
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The simulated finger joints, in DoF order (thumb, index, middle).
    pub fn simulated_joints(&self) -> impl Iterator<Item = &JointSpec> {
        self.fingers
            .iter()
            .filter(|f| f.simulated())
            .flat_map(|f| f.joints.iter())
    }

    /// Number of simulated finger DoFs (10 for the default hand).
    pub fn num_dofs(&self) -> usize {
        self.simulated_joints().count()
    }

    /// Joint angles (rad) per finger, from the simulated DoF vector; mirrored fingers copy.
    pub fn angles_per_finger(&self, dofs: &[f32]) -> Vec<Vec<f32>> {
        let mut out: Vec<Vec<f32>> = Vec::with_capacity(self.fingers.len());
        let mut k = 0;
        for f in &self.fingers {
            if f.simulated() {
                let n = f.joints.len();
                out.push(
                    dofs.get(k..k + n)
                        .map(<[f32]>::to_vec)
                        .unwrap_or(vec![0.0; n]),
                );
                k += n;
            } else {
                out.push(Vec::new());
            }
        }
        for (i, f) in self.fingers.iter().enumerate() {
            if let Some(m) = &f.mirror
                && let Some(src) = self.fingers.iter().position(|g| &g.name == m)
            {
                out[i] = out[src].clone();
            }
        }
        out
    }

    /// Link frames of finger `finger` (palm frame), one per joint, at joint angles `q` (rad).
    /// Frame j sits at joint j's origin, rotated by joints 0..=j.
    pub fn finger_link_frames(&self, finger: usize, q: &[f32]) -> Vec<Isometry3<f32>> {
        let f = &self.fingers[finger];
        let mut frame = f.base_pose();
        let mut out = Vec::with_capacity(f.joints.len());
        for (j, angle) in f.joints.iter().zip(q.iter().chain(std::iter::repeat(&0.0))) {
            let axis = Unit::new_normalize(Vector3::from(j.axis));
            frame *= UnitQuaternion::from_axis_angle(&axis, *angle);
            out.push(frame);
            frame *= Translation3::new(j.length, 0.0, 0.0);
        }
        out
    }

    /// The 4 keypoints of a finger in the palm frame: the origin of each phalanx and the tip
    /// (MCP, PIP, DIP, TIP; for the thumb CMC, MCP, IP, TIP).
    pub fn finger_keypoints(&self, finger: usize, q: &[f32]) -> [Vector3<f32>; 4] {
        let f = &self.fingers[finger];
        let frames = self.finger_link_frames(finger, q);
        let mut pts = Vec::with_capacity(4);
        let mut last = None;
        for (j, fr) in f.joints.iter().zip(&frames) {
            if j.length > 0.0 {
                pts.push(fr.translation.vector);
                last = Some(fr * Translation3::new(j.length, 0.0, 0.0));
            }
        }
        if let Some(t) = last {
            pts.push(t.translation.vector);
        }
        let mut out = [Vector3::zeros(); 4];
        for (o, p) in out.iter_mut().zip(pts) {
            *o = p;
        }
        out
    }

    /// Synergy joint targets (rad) at `closure` ∈ [0, 1] (clamped; NaN counts as 0).
    pub fn synergy_targets(&self, name: &str, closure: f32) -> Option<Vec<f32>> {
        let s = self.synergies.get(name)?;
        let c = if closure.is_nan() {
            0.0
        } else {
            closure.clamp(0.0, 1.0)
        };
        Some(
            s.pre
                .iter()
                .zip(&s.closed)
                .map(|(a, b)| (a + c * (b - a)).to_radians())
                .collect(),
        )
    }
}
