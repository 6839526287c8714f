//! Scene files (`scenes/*.toml`): objects built from compound primitive colliders, joints,
//! start-pose randomization ranges, and the task's own parameters.
//!
//! Parsing is strict (`deny_unknown_fields`), and every error names the file and the field, because
//! these files are meant to be copied and edited.

use crate::sim::{Sim, friction, groups};
use rand::RngExt;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A scene file, as written.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Task name; must match the file name.
    pub name: String,
    /// Episode time limit (s of sim time).
    pub max_seconds: f64,
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    #[serde(default)]
    pub joints: Vec<JointSpec>,
    /// Task keypoints: the fixed list of 3D points on objects that the state carries
    /// (docs/design.md §3).
    pub keypoints: Vec<KeypointSpec>,
    /// Task-specific parameters (targets, tolerances): read by the task's own code.
    #[serde(default)]
    pub task: toml::Table,
}

/// A point fixed on an object, given in the object's frame.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KeypointSpec {
    pub object: String,
    pub local: [f64; 3],
}

/// A rigid object made of primitive shapes.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    pub name: String,
    /// `dynamic` objects are moved by contact; `fixed` ones are furniture.
    #[serde(default)]
    pub fixed: bool,
    /// Total mass (kg) of a dynamic object, spread over its shapes by volume.
    #[serde(default)]
    pub mass: Option<f64>,
    /// Coulomb friction (default 1.0, the MuJoCo default, as for the fingers).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Linear and angular velocity damping (1/s): air drag and rolling resistance stand-ins.
    #[serde(default)]
    pub damping: Option<[f64; 2]>,
    pub shapes: Vec<ShapeSpec>,
    /// Nominal start pose.
    pub start: PoseSpec,
    /// Uniform offsets added to the start pose at reset.
    #[serde(default)]
    pub randomize: RandomizeSpec,
    /// RGBA for visualisation.
    #[serde(default = "default_color")]
    pub color: [f32; 4],
}

fn default_friction() -> f64 {
    friction::GRIP as f64
}

fn default_color() -> [f32; 4] {
    [0.7, 0.7, 0.7, 1.0]
}

/// A pose: position (m) and roll-pitch-yaw (rad, URDF convention).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    pub pos: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// Ranges `[lo, hi]` of the uniform start-pose offsets.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomizeSpec {
    #[serde(default)]
    pub x: [f64; 2],
    #[serde(default)]
    pub y: [f64; 2],
    /// Rotation about world z (rad).
    #[serde(default)]
    pub yaw: [f64; 2],
}

/// One primitive of a compound collider, in the object's frame.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeSpec {
    #[serde(flatten)]
    pub geometry: Geometry,
    #[serde(default)]
    pub pose: PoseSpec,
}

/// Primitive geometry; cylinders, capsules and prisms run along the local z axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Geometry {
    Box {
        half_extents: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    Capsule {
        radius: f64,
        half_height: f64,
    },
    /// A regular `sides`-gon prism (a convex hull) with one face normal along local +x.
    /// A faceted cylinder: flat pads grip its faces with a face contact, which transmits
    /// torque about the pad normal, where a true cylinder gives rapier a single contact point.
    Prism {
        sides: u32,
        /// Distance from the axis to each face (m).
        apothem: f64,
        half_height: f64,
    },
}

/// Largest accepted `prism.sides`: beyond it a prism is a cylinder in all but cost.
pub const MAX_PRISM_SIDES: u32 = 64;

/// A damped prismatic joint between two objects (e.g. a drawer in its cabinet).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    pub parent: String,
    pub child: String,
    /// Slide axis in the parent frame (unit after normalisation).
    pub axis: [f64; 3],
    /// Travel limits along the axis (m), relative to the child's start pose.
    pub limits: [f64; 2],
    /// Viscous damping (N·s/m).
    #[serde(default)]
    pub damping: f64,
    /// Uniform range of the initial opening (m) drawn at reset.
    #[serde(default)]
    pub randomize: [f64; 2],
}

/// Why a scene file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: {field}: {problem}")]
    Invalid {
        file: String,
        field: String,
        problem: String,
    },
}

impl Scene {
    /// Parse and validate; `file` names the source in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            file: file.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scene.validate(file)?;
        Ok(scene)
    }

    fn validate(&self, file: &str) -> Result<(), SceneError> {
        let bad = |field: String, problem: &str| SceneError::Invalid {
            file: file.to_string(),
            field,
            problem: problem.to_string(),
        };
        if !(self.max_seconds.is_finite() && self.max_seconds > 0.0) {
            return Err(bad(
                "max_seconds".into(),
                "must be a positive number of seconds",
            ));
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, o) in self.objects.iter().enumerate() {
            let at = |f: &str| format!("objects[{i}] ({}).{f}", o.name);
            if !names.insert(o.name.as_str()) {
                return Err(bad(at("name"), "duplicate object name"));
            }
            if o.shapes.is_empty() {
                return Err(bad(at("shapes"), "an object needs at least one shape"));
            }
            match (o.fixed, o.mass) {
                (false, None) => return Err(bad(at("mass"), "a dynamic object needs a mass")),
                (false, Some(m)) if !(m.is_finite() && m > 0.0) => {
                    return Err(bad(at("mass"), "must be > 0 kg"));
                }
                _ => {}
            }
            if !(o.friction.is_finite() && o.friction >= 0.0) {
                return Err(bad(at("friction"), "must be ≥ 0"));
            }
            let r = &o.randomize;
            for (f, [lo, hi]) in [
                ("randomize.x", r.x),
                ("randomize.y", r.y),
                ("randomize.yaw", r.yaw),
            ] {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(bad(at(f), "must be [lo, hi] with lo ≤ hi"));
                }
            }
            let finite = o
                .start
                .pos
                .iter()
                .chain(&o.start.rpy)
                .all(|v| v.is_finite());
            if !finite {
                return Err(bad(at("start"), "must be finite"));
            }
            for (k, s) in o.shapes.iter().enumerate() {
                let dims: Vec<f64> = match s.geometry {
                    Geometry::Box { half_extents } => half_extents.to_vec(),
                    Geometry::Sphere { radius } => vec![radius],
                    Geometry::Cylinder {
                        radius,
                        half_height,
                    }
                    | Geometry::Capsule {
                        radius,
                        half_height,
                    } => vec![radius, half_height],
                    Geometry::Prism {
                        sides,
                        apothem,
                        half_height,
                    } => {
                        if !(3..=MAX_PRISM_SIDES).contains(&sides) {
                            return Err(bad(
                                at(&format!("shapes[{k}].prism.sides")),
                                &format!("must be 3..={MAX_PRISM_SIDES}"),
                            ));
                        }
                        vec![apothem, half_height]
                    }
                };
                if dims.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
                    return Err(bad(at(&format!("shapes[{k}]")), "sizes must be > 0 m"));
                }
            }
        }
        for (i, k) in self.keypoints.iter().enumerate() {
            if !names.contains(k.object.as_str()) {
                return Err(bad(
                    format!("keypoints[{i}].object"),
                    &format!("no object named {:?}", k.object),
                ));
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            let at = |f: &str| format!("joints[{i}] ({}).{f}", j.name);
            for (f, n) in [("parent", &j.parent), ("child", &j.child)] {
                if !names.contains(n.as_str()) {
                    return Err(bad(at(f), &format!("no object named {n:?}")));
                }
            }
            if j.limits[0] > j.limits[1] || j.randomize[0] > j.randomize[1] {
                return Err(bad(at("limits"), "ranges must be [lo, hi] with lo ≤ hi"));
            }
            let n = j.axis.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n.is_nan() || n <= 1e-9 {
                return Err(bad(at("axis"), "must be a non-zero vector"));
            }
        }
        Ok(())
    }

    /// The object called `name`; the error names `file` and says which task needs it.
    pub fn object(&self, name: &str, file: &str, why: &str) -> Result<&ObjectSpec, SceneError> {
        self.objects
            .iter()
            .find(|o| o.name == name)
            .ok_or_else(|| SceneError::Invalid {
                file: file.into(),
                field: format!("objects.{name}"),
                problem: format!("missing: {why}"),
            })
    }

    /// A typed view of the `[task]` table.
    pub fn task_params<T: serde::de::DeserializeOwned>(&self, file: &str) -> Result<T, SceneError> {
        toml::Value::Table(self.task.clone())
            .try_into()
            .map_err(|e: toml::de::Error| SceneError::Parse {
                file: file.to_string(),
                message: format!("[task]: {}", e.to_string().trim_end()),
            })
    }

    /// Draw the start state for `seed`: one offset per object, one opening per joint.
    pub fn draw_start(&self, rng: &mut impl RngExt) -> StartState {
        let u = |rng: &mut dyn rand::Rng, [lo, hi]: [f64; 2]| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        let objects = self
            .objects
            .iter()
            .map(|o| {
                let (dx, dy, dyaw) = (
                    u(rng, o.randomize.x),
                    u(rng, o.randomize.y),
                    u(rng, o.randomize.yaw),
                );
                let mut p = o.start;
                p.pos[0] += dx;
                p.pos[1] += dy;
                p.rpy[2] += dyaw;
                (o.name.clone(), p)
            })
            .collect();
        let mut objects: BTreeMap<String, PoseSpec> = objects;
        // A jointed child keeps its nominal pose relative to its parent: the joint, not the
        // randomization, decides where it can be.
        for j in &self.joints {
            let nominal = |n: &str| self.objects.iter().find(|o| o.name == n).map(|o| o.start);
            if let (Some(pn), Some(cn)) = (nominal(&j.parent), nominal(&j.child)) {
                let rel = iso(&pn).inverse() * iso(&cn);
                objects.insert(j.child.clone(), from_iso(&(iso(&objects[&j.parent]) * rel)));
            }
        }
        let joints = self
            .joints
            .iter()
            .map(|j| (j.name.clone(), u(rng, j.randomize)))
            .collect();
        StartState { objects, joints }
    }
}

impl Scene {
    /// Whether `start` (read from a file, e.g. an episode's `start` label) can build this
    /// scene: a finite pose for every object and a finite opening for every joint. [`build`]
    /// looks them up by name, so a start of another task, or of an older scene without an
    /// object this one has, must be rejected here.
    pub fn check_start(&self, start: &StartState) -> Result<(), String> {
        for o in &self.objects {
            let p = start.objects.get(&o.name).ok_or_else(|| {
                format!(
                    "has no pose for object `{}` of the {} scene",
                    o.name, self.name
                )
            })?;
            if p.pos.iter().chain(&p.rpy).any(|v| !v.is_finite()) {
                return Err(format!("object `{}`: the pose is not finite", o.name));
            }
        }
        for j in &self.joints {
            let v = start.joints.get(&j.name).ok_or_else(|| {
                format!(
                    "has no opening for joint `{}` of the {} scene",
                    j.name, self.name
                )
            })?;
            if !v.is_finite() {
                return Err(format!("joint `{}`: the opening is not finite", j.name));
            }
        }
        Ok(())
    }
}

/// The randomized start of one episode: object poses and joint openings by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartState {
    pub objects: BTreeMap<String, PoseSpec>,
    pub joints: BTreeMap<String, f64>,
}

/// A scene built into a [`Sim`].
#[derive(Clone, Debug)]
pub struct SceneInstance {
    pub objects: BTreeMap<String, RigidBodyHandle>,
    pub joints: BTreeMap<String, ImpulseJointHandle>,
    pub start: StartState,
}

impl SceneInstance {
    pub fn body(&self, name: &str) -> RigidBodyHandle {
        self.objects[name]
    }
}

/// URDF-convention pose → nalgebra isometry.
pub fn iso(p: &PoseSpec) -> nalgebra::Isometry3<f64> {
    crate::embodiment::panda::kinematics::urdf_origin(p.pos, p.rpy)
}

fn from_iso(t: &nalgebra::Isometry3<f64>) -> PoseSpec {
    let (r, p, y) = t.rotation.euler_angles();
    PoseSpec {
        pos: t.translation.vector.into(),
        rpy: [r, p, y],
    }
}

/// URDF-convention pose → rapier pose.
pub fn to_pose(p: &PoseSpec) -> Pose {
    let q = nalgebra::UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]).cast::<f32>();
    Pose::from_parts(
        Vector::new(p.pos[0] as f32, p.pos[1] as f32, p.pos[2] as f32),
        crate::geometry::quat_to_glam(&q),
    )
}

fn collider(g: &Geometry) -> ColliderBuilder {
    match *g {
        Geometry::Box { half_extents: h } => {
            ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
        }
        Geometry::Sphere { radius } => ColliderBuilder::ball(radius as f32),
        Geometry::Capsule {
            radius,
            half_height,
        } => ColliderBuilder::capsule_z(half_height as f32, radius as f32),
        // rapier's cylinder runs along y; turn it onto z.
        Geometry::Cylinder {
            radius,
            half_height,
        } => ColliderBuilder::cylinder(half_height as f32, radius as f32),
        Geometry::Prism {
            sides,
            apothem,
            half_height,
        } => {
            let n = sides as usize;
            let circum = apothem / (std::f64::consts::PI / n as f64).cos();
            let points: Vec<Vector> = (0..n)
                .flat_map(|i| {
                    // Vertices sit between face normals, so face 0 faces +x.
                    let a = (2.0 * i as f64 + 1.0) * std::f64::consts::PI / n as f64;
                    let (x, y) = ((circum * a.cos()) as f32, (circum * a.sin()) as f32);
                    [-1.0, 1.0].map(|s| Vector::new(x, y, s * half_height as f32))
                })
                .collect();
            ColliderBuilder::convex_hull(&points)
                .expect("a validated prism (≥ 3 sides, positive sizes) has a hull")
        }
    }
}

fn volume(g: &Geometry) -> f64 {
    use std::f64::consts::PI;
    match *g {
        Geometry::Box { half_extents: h } => 8.0 * h[0] * h[1] * h[2],
        Geometry::Sphere { radius: r } => 4.0 / 3.0 * PI * r.powi(3),
        Geometry::Cylinder {
            radius: r,
            half_height: h,
        } => PI * r * r * 2.0 * h,
        Geometry::Capsule {
            radius: r,
            half_height: h,
        } => PI * r * r * 2.0 * h + 4.0 / 3.0 * PI * r.powi(3),
        Geometry::Prism {
            sides,
            apothem: a,
            half_height: h,
        } => sides as f64 * a * a * (PI / sides as f64).tan() * 2.0 * h,
    }
}

/// Local pose of a shape, with cylinders turned from rapier's y axis onto z.
fn shape_pose(s: &ShapeSpec) -> Pose {
    let p = to_pose(&s.pose);
    match s.geometry {
        Geometry::Cylinder { .. } => {
            p * Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2))
        }
        _ => p,
    }
}

/// Build the scene's objects and joints at `start`.
pub fn build(scene: &Scene, start: &StartState, sim: &mut Sim) -> SceneInstance {
    let mut objects = BTreeMap::new();
    for o in &scene.objects {
        let pose = to_pose(&start.objects[&o.name]);
        let mut rb = if o.fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        }
        .pose(pose);
        if let Some([lin, ang]) = o.damping {
            rb = rb.linear_damping(lin as f32).angular_damping(ang as f32);
        }
        let body = sim.world.insert_body(rb);
        let total: f64 = o.shapes.iter().map(|s| volume(&s.geometry)).sum();
        for s in &o.shapes {
            let mut c = collider(&s.geometry)
                .position(shape_pose(s))
                .friction(o.friction as f32)
                .collision_groups(groups::object());
            c = match o.mass {
                Some(m) if !o.fixed => c.mass((m * volume(&s.geometry) / total) as f32),
                _ => c.density(0.0),
            };
            sim.world.insert_collider(c, Some(body));
        }
        objects.insert(o.name.clone(), body);
    }
    let mut joints = BTreeMap::new();
    for j in &scene.joints {
        let (p, c) = (objects[&j.parent], objects[&j.child]);
        let opening = start.joints[&j.name];
        let axis = nalgebra::Vector3::from(j.axis).normalize();
        // Move the child out along the axis by its initial opening.
        let parent_pose = *sim.world.bodies[p].position();
        let world_axis =
            parent_pose.rotation * Vector::new(axis.x as f32, axis.y as f32, axis.z as f32);
        let child = &mut sim.world.bodies[c];
        let mut cp = *child.position();
        cp.translation += world_axis * opening as f32;
        child.set_position(cp, true);
        let rel = parent_pose.inverse() * cp;
        let joint =
            PrismaticJointBuilder::new(Vector::new(axis.x as f32, axis.y as f32, axis.z as f32))
                .local_anchor1(
                    rel.translation
                        - Vector::new(axis.x as f32, axis.y as f32, axis.z as f32) * opening as f32,
                )
                .local_anchor2(Vector::ZERO)
                .limits([j.limits[0] as f32, j.limits[1] as f32])
                .motor_velocity(0.0, j.damping as f32)
                .motor_model(MotorModel::ForceBased);
        let h = sim.world.impulse_joints.insert(p, c, joint, true);
        joints.insert(j.name.clone(), h);
    }
    SceneInstance {
        objects,
        joints,
        start: start.clone(),
    }
}
