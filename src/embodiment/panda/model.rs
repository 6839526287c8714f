//! The Panda model: the URDF parsed with urdf-rs, validated, and turned into the kinematic chain
//! and the limit table. Errors name the file and the element, because a robot description is
//! something users edit.

use super::kinematics::{Chain, LinkMass, TCP_OFFSET, urdf_origin};
use super::limits::{ACCEL_LIMITS, JointLimits, N_JOINTS};
use nalgebra::{Isometry3, Translation3, Vector3};
use std::path::{Path, PathBuf};

/// The Panda description shipped with the crate, so the binary runs from any directory.
pub const EMBEDDED_URDF: &str = include_str!("../../../embodiments/panda.urdf");
/// What errors call the embedded description.
pub const EMBEDDED_NAME: &str = "embodiments/panda.urdf (embedded)";

/// URDF names of the arm joints, in order.
pub const ARM_JOINTS: [&str; N_JOINTS] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];
pub const HAND_JOINT: &str = "panda_hand_joint";
pub const FINGER_JOINTS: [&str; 2] = ["panda_finger_joint1", "panda_finger_joint2"];
pub const HAND_LINK: &str = "panda_hand";
pub const FINGER_LINKS: [&str; 2] = ["panda_leftfinger", "panda_rightfinger"];

/// What can be wrong with a robot description.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: malformed URDF: {message}")]
    Malformed { file: String, message: String },
    #[error("{file}: missing <joint name=\"{joint}\">")]
    MissingJoint { file: String, joint: String },
    #[error("{file}: missing <link name=\"{link}\">")]
    MissingLink { file: String, link: String },
    #[error("{file}: <joint name=\"{joint}\"> must be {expected}")]
    WrongJointType {
        file: String,
        joint: String,
        expected: &'static str,
    },
    #[error(
        "{file}: <joint name=\"{joint}\"> <limit lower=\"{lower}\" upper=\"{upper}\">: lower > upper"
    )]
    InvertedLimit {
        file: String,
        joint: String,
        lower: f64,
        upper: f64,
    },
    #[error("{file}: <joint name=\"{joint}\"> <limit {field}=\"{value}\">: must be finite and > 0")]
    BadLimit {
        file: String,
        joint: String,
        field: &'static str,
        value: f64,
    },
    #[error("{file}: <{element} name=\"{name}\"> {what} must be finite")]
    NotFinite {
        file: String,
        /// `joint` or `link`.
        element: &'static str,
        name: String,
        what: &'static str,
    },
    #[error("{file}: <joint name=\"{joint}\">: parent is {found}, expected {expected}")]
    BrokenChain {
        file: String,
        joint: String,
        found: String,
        expected: String,
    },
}

/// A validated Panda description.
#[derive(Clone, Debug)]
pub struct PandaModel {
    /// Where it came from, for error messages and provenance.
    pub source: String,
    pub urdf: urdf_rs::Robot,
    pub chain: Chain,
    pub limits: JointLimits,
    /// Finger stroke from the URDF (m), per finger.
    pub finger_stroke: f64,
}

impl PandaModel {
    /// The description shipped with the crate.
    pub fn embedded() -> Self {
        Self::from_str(EMBEDDED_URDF, EMBEDDED_NAME)
            .expect("the embedded Panda URDF is valid (tested)")
    }

    pub fn from_file(path: &Path) -> Result<Self, ModelError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_str(&text, &file)
    }

    /// Parse and validate; `file` names the source in errors.
    pub fn from_str(text: &str, file: &str) -> Result<Self, ModelError> {
        let urdf = urdf_rs::read_from_string(text).map_err(|e| ModelError::Malformed {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        let v = Validator { file, urdf: &urdf };

        let mut lower = [0.0; N_JOINTS];
        let mut upper = [0.0; N_JOINTS];
        let mut velocity = [0.0; N_JOINTS];
        let mut effort = [0.0; N_JOINTS];
        let mut joint_origins = [Isometry3::identity(); N_JOINTS];
        let mut axes = [Vector3::z(); N_JOINTS];
        let mut link_masses: [LinkMass; N_JOINTS] = std::array::from_fn(|_| LinkMass {
            mass: 0.0,
            com: Vector3::zeros(),
        });
        let mut parent = "panda_link0".to_string();
        for (i, name) in ARM_JOINTS.iter().enumerate() {
            let j = v.joint(name)?;
            if !matches!(j.joint_type, urdf_rs::JointType::Revolute) {
                return Err(v.wrong_type(name, "type=\"revolute\""));
            }
            v.chained(j, &parent)?;
            v.limits(j)?;
            v.origin(j)?;
            lower[i] = j.limit.lower;
            upper[i] = j.limit.upper;
            velocity[i] = j.limit.velocity;
            effort[i] = j.limit.effort;
            joint_origins[i] = urdf_origin(j.origin.xyz.0, j.origin.rpy.0);
            let a = Vector3::from(j.axis.xyz.0);
            if a.norm().is_nan() || a.norm() <= 0.5 {
                return Err(v.wrong_type(name, "given a non-zero <axis>"));
            }
            axes[i] = a.normalize();
            let link = v.link(&j.child.link)?;
            link_masses[i] = v.link_mass(link)?;
            parent = j.child.link.clone();
        }

        let hand = v.joint(HAND_JOINT)?;
        if !matches!(hand.joint_type, urdf_rs::JointType::Fixed) {
            return Err(v.wrong_type(HAND_JOINT, "type=\"fixed\""));
        }
        v.chained(hand, &parent)?;
        v.origin(hand)?;
        let hand_origin = urdf_origin(hand.origin.xyz.0, hand.origin.rpy.0);
        // Fold the hand and fingers into link7 for gravity compensation.
        let mut lumped = vec![(link_masses[6].clone(), Isometry3::identity())];
        lumped.push((v.link_mass(v.link(HAND_LINK)?)?, hand_origin));
        let mut finger_stroke = f64::INFINITY;
        for (fj, fl) in FINGER_JOINTS.iter().zip(FINGER_LINKS) {
            let j = v.joint(fj)?;
            if !matches!(j.joint_type, urdf_rs::JointType::Prismatic) {
                return Err(v.wrong_type(fj, "type=\"prismatic\""));
            }
            v.chained(j, HAND_LINK)?;
            v.limits(j)?;
            v.origin(j)?;
            finger_stroke = finger_stroke.min(j.limit.upper);
            let at = hand_origin * urdf_origin(j.origin.xyz.0, j.origin.rpy.0);
            lumped.push((v.link_mass(v.link(fl)?)?, at));
        }
        link_masses[6] = lump(&lumped);

        let limits = JointLimits {
            lower,
            upper,
            velocity,
            acceleration: ACCEL_LIMITS,
            effort,
        };
        let chain = Chain {
            joint_origins,
            axes,
            hand_origin,
            tcp_offset: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, TCP_OFFSET),
                nalgebra::UnitQuaternion::identity(),
            ),
            link_masses,
        };
        Ok(Self {
            source: file.to_string(),
            urdf,
            chain,
            limits,
            finger_stroke,
        })
    }

    /// A comfortable, non-singular start posture (the menagerie "home" keyframe).
    pub fn home() -> [f64; N_JOINTS] {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
        [0.0, 0.0, 0.0, -FRAC_PI_2, 0.0, FRAC_PI_2, -FRAC_PI_4]
    }

    /// Where the model came from, as a path if it was a file.
    pub fn source_path(&self) -> Option<PathBuf> {
        (self.source != EMBEDDED_NAME).then(|| PathBuf::from(&self.source))
    }
}

struct Validator<'a> {
    file: &'a str,
    urdf: &'a urdf_rs::Robot,
}

impl Validator<'_> {
    fn joint(&self, name: &str) -> Result<&urdf_rs::Joint, ModelError> {
        self.urdf
            .joints
            .iter()
            .find(|j| j.name == name)
            .ok_or_else(|| ModelError::MissingJoint {
                file: self.file.to_string(),
                joint: name.to_string(),
            })
    }

    fn link(&self, name: &str) -> Result<&urdf_rs::Link, ModelError> {
        self.urdf
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| ModelError::MissingLink {
                file: self.file.to_string(),
                link: name.to_string(),
            })
    }

    fn wrong_type(&self, joint: &str, expected: &'static str) -> ModelError {
        ModelError::WrongJointType {
            file: self.file.to_string(),
            joint: joint.to_string(),
            expected,
        }
    }

    fn chained(&self, j: &urdf_rs::Joint, parent: &str) -> Result<(), ModelError> {
        if j.parent.link != parent {
            return Err(ModelError::BrokenChain {
                file: self.file.to_string(),
                joint: j.name.clone(),
                found: j.parent.link.clone(),
                expected: parent.to_string(),
            });
        }
        Ok(())
    }

    /// A NaN or infinite `<origin>` would make every FK pose NaN (printed as `null`).
    fn origin(&self, j: &urdf_rs::Joint) -> Result<(), ModelError> {
        let o = &j.origin;
        if o.xyz.0.iter().chain(&o.rpy.0).any(|v| !v.is_finite()) {
            return Err(ModelError::NotFinite {
                file: self.file.to_string(),
                element: "joint",
                name: j.name.clone(),
                what: "<origin xyz rpy>",
            });
        }
        let a = &j.axis.xyz.0;
        if a.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NotFinite {
                file: self.file.to_string(),
                element: "joint",
                name: j.name.clone(),
                what: "<axis xyz>",
            });
        }
        Ok(())
    }

    /// The link's mass and centre of mass, which gravity compensation uses; both finite.
    fn link_mass(&self, l: &urdf_rs::Link) -> Result<LinkMass, ModelError> {
        let m = link_mass(l);
        if !m.mass.is_finite() || m.com.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NotFinite {
                file: self.file.to_string(),
                element: "link",
                name: l.name.clone(),
                what: "<inertial> mass and origin",
            });
        }
        Ok(m)
    }

    fn limits(&self, j: &urdf_rs::Joint) -> Result<(), ModelError> {
        let l = &j.limit;
        if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper {
            return Err(ModelError::InvertedLimit {
                file: self.file.to_string(),
                joint: j.name.clone(),
                lower: l.lower,
                upper: l.upper,
            });
        }
        for (field, value) in [("velocity", l.velocity), ("effort", l.effort)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ModelError::BadLimit {
                    file: self.file.to_string(),
                    joint: j.name.clone(),
                    field,
                    value,
                });
            }
        }
        Ok(())
    }
}

fn link_mass(l: &urdf_rs::Link) -> LinkMass {
    LinkMass {
        mass: l.inertial.mass.value,
        com: Vector3::from(l.inertial.origin.xyz.0),
    }
}

/// Combined mass and centre of mass of bodies given in frames relative to the first.
fn lump(parts: &[(LinkMass, Isometry3<f64>)]) -> LinkMass {
    let mass: f64 = parts.iter().map(|(m, _)| m.mass).sum();
    let com = parts
        .iter()
        .map(|(m, at)| (at * nalgebra::Point3::from(m.com)).coords * m.mass)
        .sum::<Vector3<f64>>()
        / mass.max(1e-12);
    LinkMass { mass, com }
}
