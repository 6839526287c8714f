//! The hand as rapier bodies: one multibody from a fixed root through six motorised carrier DoFs
//! (x, y, z in one 3-DoF prismatic joint, then yaw, pitch, roll revolute joints) to the palm,
//! and from the palm to the finger phalanges.
//!
//! Cost: the step is dominated by rapier's dense multibody mass matrix (≈ 50 % of a pick
//! episode's profile, plus ≈ 15 % LU solves), which grows with links × DoFs²; the hand has
//! 14 links and 16 DoFs.
//!
//! Why a fixed root and carriers: a kinematic multibody root is overwritten by the step
//! (docs/experiments/physics.md, pitfalls). Why one multibody: the carrier, palm and fingers then
//! solve as one exact tree, so a squeezing finger cannot drift the palm.
//!
//! Wrist orientation is `Rz(yaw)·Ry(pitch)·Rx(roll)·R₀` with `R₀ = Rx(π)` (palm down, fingers
//! along +x), so the common poses — top-down (all zero), side grasps (roll ±90°), any yaw — stay
//! far from the gimbal lock at pitch ±90° (fingers pointing straight down or up).

use super::HandError;
use super::spec::HandSpec;
use crate::geometry::{pose_from_glam, pose_to_glam};
use crate::sim::{Sim, friction};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use std::f32::consts::PI;

/// The palm's rest orientation in the carrier frame: palm down, fingers along +x.
pub fn palm_rest_rotation() -> UnitQuaternion<f32> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// Carrier coordinates `[x, y, z, yaw, pitch, roll]` (m, rad) of a wrist pose. `near` picks,
/// among the equivalent yaw/roll angles, those closest to a previous solution (continuity).
pub fn carrier_coords(wrist: &Isometry3<f32>, near: Option<&[f32; 6]>) -> [f32; 6] {
    let e = wrist.rotation * palm_rest_rotation().inverse();
    let (roll, pitch, yaw) = e.euler_angles();
    let t = wrist.translation.vector;
    let mut out = [t.x, t.y, t.z, yaw, pitch, roll];
    if let Some(prev) = near {
        for k in [3, 5] {
            let d = out[k] - prev[k];
            out[k] -= (d / (2.0 * PI)).round() * 2.0 * PI;
        }
    }
    out
}

/// Wrist pose of carrier coordinates (inverse of [`carrier_coords`]).
pub fn wrist_from_coords(c: &[f32; 6]) -> Isometry3<f32> {
    let rot = UnitQuaternion::from_euler_angles(c[5], c[4], c[3]) * palm_rest_rotation();
    Isometry3::from_parts(Translation3::new(c[0], c[1], c[2]), rot)
}

/// Handles of the hand's bodies and joints in one [`Sim`].
#[derive(Clone, Debug)]
pub struct Hand {
    spec: HandSpec,
    root: RigidBodyHandle,
    /// Joint of each carrier coordinate x, y, z (one 3-DoF joint), yaw, pitch, roll.
    carriers: [MultibodyJointHandle; 6],
    palm: RigidBodyHandle,
    /// One per simulated finger DoF, in DoF order.
    finger_joints: Vec<MultibodyJointHandle>,
    /// Bodies per finger (empty for unsimulated fingers), one per joint.
    finger_bodies: Vec<Vec<RigidBodyHandle>>,
    colliders: Vec<ColliderHandle>,
    /// Every body of the hand, root first, in insertion order.
    bodies: Vec<RigidBodyHandle>,
    mass: f32,
}

/// Carrier servo gains for rapier's AccelerationBased model: (stiffness, damping) = (ω², 2ζω).
fn carrier_gains(spec: &HandSpec) -> (f32, f32) {
    let w = 2.0 * PI * spec.carrier.frequency_hz;
    (w * w, 2.0 * spec.carrier.damping_ratio * w)
}

impl Hand {
    /// Add the hand to `sim` with its wrist at `wrist` and its fingers at `dofs` (rad; the
    /// `open` synergy if `None`). Fails if any hand collider starts inside another collider,
    /// the initial-overlap trap of docs/experiments/physics.md.
    pub fn build(
        sim: &mut Sim,
        spec: &HandSpec,
        wrist: &Isometry3<f32>,
        dofs: Option<&[f32]>,
    ) -> Result<Self, HandError> {
        let w = &mut sim.world;
        let root = w.insert_body(RigidBodyBuilder::fixed());
        let (kp, kd) = carrier_gains(spec);
        let c = &spec.carrier;
        let mprops = MassProperties::new(
            rapier3d::math::Vector::ZERO,
            c.link_mass,
            rapier3d::math::Vector::splat(c.link_inertia),
        );
        let carrier_body = |w: &mut PhysicsWorld| {
            w.insert_body(
                RigidBodyBuilder::dynamic()
                    .additional_mass_properties(mprops)
                    .can_sleep(false),
            )
        };
        // x, y, z in one 3-DoF joint: one link fewer per axis in the dense multibody mass
        // matrix, which dominates the step cost.
        let mut lin = GenericJointBuilder::new(JointAxesMask::ANG_AXES);
        for axis in [JointAxis::LinX, JointAxis::LinY, JointAxis::LinZ] {
            lin = lin
                .motor_model(axis, MotorModel::AccelerationBased)
                .motor_position(axis, 0.0, kp, kd)
                .motor_max_force(axis, c.max_force);
        }
        let lin = lin.build();
        let ang = |axis: rapier3d::math::Vector| -> GenericJoint {
            RevoluteJointBuilder::new(axis)
                .motor_model(MotorModel::AccelerationBased)
                .motor_position(0.0, kp, kd)
                .motor_max_force(c.max_torque)
                .build()
                .into()
        };
        let mut joints: Vec<GenericJoint> = vec![
            lin,
            ang(rapier3d::math::Vector::Z),
            ang(rapier3d::math::Vector::Y),
        ];
        // Roll: about the pitch link's x, with the palm's rest rotation folded into frame 2.
        let mut roll = ang(rapier3d::math::Vector::X);
        roll.set_local_frame2(pose_to_glam(&Isometry3::from_parts(
            Translation3::identity(),
            palm_rest_rotation().inverse(),
        )));
        joints.push(roll);

        let p = &spec.palm;
        let palm = w.insert_body(RigidBodyBuilder::dynamic().can_sleep(false));
        let mut colliders = vec![
            w.colliders.insert_with_parent(
                ColliderBuilder::cuboid(p.length / 2.0, p.breadth / 2.0, p.thickness / 2.0)
                    .translation(rapier3d::math::Vector::new(p.length / 2.0, 0.0, 0.0))
                    .mass(p.mass)
                    .friction(friction::GRIP),
                palm,
                &mut w.bodies,
            ),
        ];

        let mut parent = root;
        let mut carriers = Vec::with_capacity(6);
        let mut all_bodies = vec![root];
        for (k, j) in joints.into_iter().enumerate() {
            let child = if k == 3 { palm } else { carrier_body(w) };
            all_bodies.push(child);
            let h = w
                .multibody_joints
                .insert(parent, child, j, true)
                .ok_or(HandError::Build("carrier joint rejected by rapier"))?;
            // The translation joint carries three coordinates.
            let n = if k == 0 { 3 } else { 1 };
            carriers.extend(std::iter::repeat_n(h, n));
            parent = child;
        }

        let fc = &spec.fingers_common;
        let mut finger_joints = Vec::new();
        let mut finger_bodies = Vec::new();
        for f in &spec.fingers {
            let mut bodies = Vec::new();
            if f.simulated() {
                let mut parent = palm;
                let mut offset = f.base_pose();
                let n = f.joints.len();
                for (i, j) in f.joints.iter().enumerate() {
                    let axis = Vector3::from(j.axis).normalize();
                    let align = UnitQuaternion::rotation_between(&Vector3::x(), &axis)
                        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI));
                    let frame1 = offset * align;
                    let frame2 = Isometry3::from_parts(Translation3::identity(), align);
                    let [lo, hi] = j.range_deg.map(f32::to_radians);
                    let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                        .local_frame1(pose_to_glam(&frame1))
                        .local_frame2(pose_to_glam(&frame2))
                        .limits(JointAxis::AngX, [lo, hi])
                        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                        .motor_position(JointAxis::AngX, 0.0, fc.stiffness, fc.damping)
                        .motor_max_force(JointAxis::AngX, j.max_torque)
                        .build();
                    let mut rb = RigidBodyBuilder::dynamic().can_sleep(false);
                    if j.length <= 0.0 {
                        rb = rb.additional_mass_properties(MassProperties::new(
                            rapier3d::math::Vector::ZERO,
                            0.005,
                            rapier3d::math::Vector::splat(1e-6),
                        ));
                    }
                    let body = w.insert_body(rb);
                    all_bodies.push(body);
                    if j.length > 0.0 {
                        // The last phalanx's rounded end is the fingertip.
                        let seg = if i + 1 == n {
                            (j.length - j.radius).max(0.0)
                        } else {
                            j.length
                        };
                        colliders.push(
                            w.colliders.insert_with_parent(
                                ColliderBuilder::capsule_x(seg / 2.0, j.radius)
                                    .translation(rapier3d::math::Vector::new(seg / 2.0, 0.0, 0.0))
                                    .density(fc.density)
                                    .friction(friction::GRIP),
                                body,
                                &mut w.bodies,
                            ),
                        );
                    }
                    let h = w
                        .multibody_joints
                        .insert(parent, body, joint, true)
                        .ok_or(HandError::Build("finger joint rejected by rapier"))?;
                    finger_joints.push(h);
                    bodies.push(body);
                    parent = body;
                    offset = Isometry3::translation(j.length, 0.0, 0.0);
                }
            }
            finger_bodies.push(bodies);
        }

        let carriers: [MultibodyJointHandle; 6] = carriers
            .try_into()
            .map_err(|_| HandError::Build("expected 6 carrier joints"))?;
        let (mb, _) = w
            .multibody_joints
            .get_mut(carriers[0])
            .ok_or(HandError::Build("hand multibody missing"))?;
        mb.set_self_contacts_enabled(false);
        for h in &finger_joints {
            let (mb, link) = w
                .multibody_joints
                .get_mut(*h)
                .ok_or(HandError::Build("finger joint missing"))?;
            let dof = mb
                .link(link)
                .ok_or(HandError::Build("finger link missing"))?
                .assembly_id();
            mb.armature_mut()[dof] = fc.armature;
        }

        let mut mass = 0.0;
        for h in std::iter::once(&palm).chain(finger_bodies.iter().flatten()) {
            mass += w.bodies[*h].mass();
        }
        let hand = Self {
            spec: spec.clone(),
            root,
            carriers,
            palm,
            finger_joints,
            finger_bodies,
            colliders,
            bodies: all_bodies,
            mass,
        };
        let default_dofs;
        let dofs = match dofs {
            Some(d) => d,
            None => {
                default_dofs = spec
                    .synergy_targets("open", 0.0)
                    .ok_or(HandError::Build("spec has no open synergy"))?;
                &default_dofs
            }
        };
        if let Err(e) = hand.teleport(sim, wrist, dofs) {
            hand.remove(sim);
            return Err(e);
        }
        if let Some(other) = hand.overlapping_collider(sim) {
            hand.remove(sim);
            return Err(HandError::InitialOverlap(format!("{other:?}")));
        }
        Ok(hand)
    }

    /// Take the hand out of the sim (bodies, colliders and joints), e.g. to rebuild it elsewhere.
    pub fn remove(self, sim: &mut Sim) {
        for b in self.bodies.iter().rev() {
            sim.world.remove_body(*b);
        }
    }

    pub fn spec(&self) -> &HandSpec {
        &self.spec
    }

    /// Mass of the palm and simulated phalanges (kg), without the invisible carriers.
    pub fn mass(&self) -> f32 {
        self.mass
    }

    pub fn palm_body(&self) -> RigidBodyHandle {
        self.palm
    }

    pub fn root_body(&self) -> RigidBodyHandle {
        self.root
    }

    /// The colliders of the hand (palm first), e.g. to recognise its contacts.
    pub fn colliders(&self) -> &[ColliderHandle] {
        &self.colliders
    }

    /// Bodies of finger `i` in spec order (empty for an unsimulated finger or a bad index).
    pub fn finger_bodies(&self, i: usize) -> &[RigidBodyHandle] {
        self.finger_bodies.get(i).map(Vec::as_slice).unwrap_or(&[])
    }

    pub(crate) fn carrier_handles(&self) -> &[MultibodyJointHandle; 6] {
        &self.carriers
    }

    pub(crate) fn finger_joint_handles(&self) -> &[MultibodyJointHandle] {
        &self.finger_joints
    }

    /// Current wrist (palm) pose in the world.
    pub fn wrist_pose(&self, sim: &Sim) -> Isometry3<f32> {
        pose_from_glam(sim.world.bodies[self.palm].position())
    }

    /// Current carrier coordinates `[x, y, z, yaw, pitch, roll]`.
    pub fn carrier_state(&self, sim: &Sim) -> [f32; 6] {
        let mut out = [0.0; 6];
        for (o, (k, h)) in out.iter_mut().zip(self.carriers.iter().enumerate()) {
            *o = joint_coord(sim, *h, carrier_axis(k).0);
        }
        out
    }

    /// Current finger joint angles (rad), in DoF order.
    pub fn finger_angles(&self, sim: &Sim) -> Vec<f32> {
        self.finger_joints
            .iter()
            .map(|h| joint_coord(sim, *h, 3))
            .collect()
    }

    /// Place the hand at `wrist` with finger angles `dofs` (rad), at rest, and set every motor
    /// target there: a reset, not a motion. Angles are clamped to the joint ranges.
    pub fn teleport(
        &self,
        sim: &mut Sim,
        wrist: &Isometry3<f32>,
        dofs: &[f32],
    ) -> Result<(), HandError> {
        let n = self.finger_joints.len();
        if dofs.len() != n {
            return Err(HandError::DofCount {
                expected: n,
                got: dofs.len(),
            });
        }
        let coords = carrier_coords(wrist, None);
        let w = &mut sim.world;
        let (mb, _) = w
            .multibody_joints
            .get_mut(self.carriers[0])
            .ok_or(HandError::Build("hand multibody missing"))?;
        let mut disp = vec![0.0; mb.ndofs()];
        let targets = self
            .carriers
            .iter()
            .zip(coords)
            .enumerate()
            .map(|(k, (h, c))| (*h, carrier_axis(k).0, c))
            .chain(
                self.finger_joints
                    .iter()
                    .zip(self.spec.simulated_joints())
                    .zip(dofs)
                    .map(|((h, j), q)| {
                        let [lo, hi] = j.range_deg.map(f32::to_radians);
                        (*h, 3, q.clamp(lo, hi))
                    }),
            )
            .collect::<Vec<_>>();
        let mut link_ids = Vec::with_capacity(targets.len());
        for (h, _, _) in &targets {
            let (_, link) = w
                .multibody_joints
                .get(*h)
                .ok_or(HandError::Build("hand joint missing"))?;
            link_ids.push(link);
        }
        let (mb, _) = w
            .multibody_joints
            .get_mut(self.carriers[0])
            .ok_or(HandError::Build("hand multibody missing"))?;
        for ((_, axis, value), link) in targets.iter().zip(&link_ids) {
            let l = mb
                .link_mut(*link)
                .ok_or(HandError::Build("hand link missing"))?;
            // Free coordinates of a joint are numbered from its first DoF: the translation
            // joint's x, y, z are DoFs 0, 1, 2; a revolute joint's angle is its DoF 0.
            let dof = l.assembly_id() + if *axis < 3 { *axis } else { 0 };
            disp[dof] = value - l.joint.coords()[*axis];
            let jaxis = [
                JointAxis::LinX,
                JointAxis::LinY,
                JointAxis::LinZ,
                JointAxis::AngX,
            ][*axis];
            let m = l.joint.data.motor(jaxis).copied();
            if let Some(m) = m {
                l.joint
                    .data
                    .set_motor(jaxis, *value, 0.0, m.stiffness, m.damping);
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&w.bodies, false);
        mb.update_rigid_bodies(&mut w.bodies, true);
        let bodies: Vec<RigidBodyHandle> = mb.links().map(|l| l.rigid_body_handle()).collect();
        for b in bodies {
            if let Some(rb) = w.bodies.get_mut(b) {
                rb.set_linvel(rapier3d::math::Vector::ZERO, true);
                rb.set_angvel(rapier3d::math::Vector::ZERO, true);
            }
        }
        // Colliders follow their bodies at the next step; move them now so that overlap
        // queries made before any step see the new pose.
        for &ch in &self.colliders {
            let parent = w.colliders[ch].parent();
            if let Some(pb) = parent.and_then(|p| w.bodies.get(p)) {
                let pose = *pb.position();
                let col = &mut w.colliders[ch];
                if let Some(rel) = col.position_wrt_parent().copied() {
                    col.set_position(pose * rel);
                }
            }
        }
        Ok(())
    }

    /// A non-hand collider that intersects one of the hand's colliders, if any (exact shape
    /// test, independent of the broad phase).
    pub fn overlapping_collider(&self, sim: &Sim) -> Option<ColliderHandle> {
        let w = &sim.world;
        for &mine in &self.colliders {
            let a = &w.colliders[mine];
            for (h, b) in w.colliders.iter() {
                if self.colliders.contains(&h) {
                    continue;
                }
                let hit = parry3d::query::intersection_test(
                    a.position(),
                    a.shape(),
                    b.position(),
                    b.shape(),
                )
                .map(|r| r.intersecting)
                .unwrap_or(false);
                if hit {
                    return Some(h);
                }
            }
        }
        None
    }

    /// Number of contact points between the hand's colliders and `other`, per finger
    /// (thumb, index, middle) plus the palm as a fourth entry: the "several fingers" check.
    pub fn contacts_with(&self, sim: &Sim, other: ColliderHandle) -> [usize; 4] {
        let w = &sim.world;
        let mut out = [0; 4];
        for &mine in &self.colliders {
            let Some(pair) = w.narrow_phase.contact_pair(mine, other) else {
                continue;
            };
            let n: usize = pair
                .manifolds()
                .iter()
                .map(|m| m.points.iter().filter(|p| p.dist < 0.002).count())
                .sum();
            if n == 0 {
                continue;
            }
            let body = w.colliders[mine].parent();
            let slot = if body == Some(self.palm) {
                3
            } else {
                (0..3)
                    .find(|&i| body.is_some_and(|b| self.finger_bodies[i].contains(&b)))
                    .unwrap_or(3)
            };
            out[slot] += n;
        }
        out
    }
}

impl Hand {
    /// An opposition grasp on `other`: the thumb and at least one other finger or the palm
    /// touch it. Tasks can use it to tell a grasp from a push.
    pub fn is_grasping(&self, sim: &Sim, other: ColliderHandle) -> bool {
        let c = self.contacts_with(sim, other);
        c[0] > 0 && (c[1] + c[2] + c[3]) > 0
    }
}

/// Coordinate index and motor axis of carrier coordinate `k` (x, y, z, yaw, pitch, roll).
pub(crate) fn carrier_axis(k: usize) -> (usize, JointAxis) {
    match k {
        0 => (0, JointAxis::LinX),
        1 => (1, JointAxis::LinY),
        2 => (2, JointAxis::LinZ),
        _ => (3, JointAxis::AngX),
    }
}

/// Generalized coordinate `axis` (0 = LinX, 3 = AngX) of the joint behind `h`.
fn joint_coord(sim: &Sim, h: MultibodyJointHandle, axis: usize) -> f32 {
    sim.world
        .multibody_joints
        .get(h)
        .and_then(|(mb, link)| mb.link(link))
        .map(|l| l.joint.coords()[axis])
        .unwrap_or(f32::NAN)
}
