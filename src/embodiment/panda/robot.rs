//! The Panda as a rapier multibody: insertion, joint state, motors and the gripper coupling.
//!
//! Everything here is physical: joints are driven by force-based, torque-limited PD motors with
//! velocity feed-forward, and the two fingers are a coupled prismatic pair grasping by contact.

use super::kinematics::Q;
use super::limits::{FINGER_STROKE, GRIPPER_FORCE, N_JOINTS};
use super::model::{ARM_JOINTS, FINGER_JOINTS, FINGER_LINKS, HAND_LINK, PandaModel};
use crate::embodiment::Proprio;
use crate::geometry::quat_from_glam;
use crate::sim::{Sim, friction, groups};
use nalgebra::{Isometry3, Translation3, Vector3};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use std::sync::Arc;

/// Motor stiffness per joint (N·m/rad), the menagerie `panda.xml` actuator gains.
pub const KP: [f64; N_JOINTS] = [4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0];
/// Motor damping per joint (N·m·s/rad): kp / 10, as in the menagerie.
pub const KD: [f64; N_JOINTS] = [450.0, 450.0, 350.0, 350.0, 200.0, 200.0, 200.0];
/// Reflected rotor inertia per DoF (kg·m²), as the menagerie's `armature="0.1"`. It also keeps
/// the 15 g fingers from being too stiff for the contact solver.
pub const ARMATURE: f32 = 0.1;
/// Finger position gain (N/m) and damping (N·s/m); the force limit caps the squeeze.
const FINGER_KP: f32 = 2000.0;
const FINGER_KD: f32 = 50.0;

/// Links that overlap the mount or cannot reach the table: they never collide with it.
const BASE_LINKS: [&str; 4] = ["panda_link0", "panda_link1", "panda_link2", "panda_link3"];

/// A Panda inserted in a [`Sim`].
#[derive(Clone)]
pub struct Panda {
    pub model: Arc<PandaModel>,
    multibody: MultibodyIndex,
    /// Multibody link id of each arm joint's child link.
    arm_links: [usize; N_JOINTS],
    finger_links: [usize; 2],
    hand_body: RigidBodyHandle,
    finger_bodies: [RigidBodyHandle; 2],
    /// Every link body with its URDF name, for keypoints, logging and visualisation.
    pub links: Vec<(String, RigidBodyHandle)>,
}

impl Panda {
    /// Insert the arm with its base at the world origin, at joint configuration `q` and gripper
    /// opening `width` (m).
    pub fn insert(sim: &mut Sim, model: Arc<PandaModel>, q: &Q, width: f64) -> Self {
        let opts = UrdfLoaderOptions {
            make_roots_fixed: true,
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .friction(friction::GRIP),
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let robot = UrdfRobot::from_robot(&model.urdf, opts, std::path::Path::new("."));
        let link_names: Vec<String> = robot
            .links
            .iter()
            .map(|l| model.urdf.links[l.urdf_link_index].name.clone())
            .collect();
        let joint_names: Vec<String> = robot
            .joints
            .iter()
            .map(|j| model.urdf.joints[j.urdf_joint_index].name.clone())
            .collect();
        let w = &mut sim.world;
        let handles = robot.insert_using_multibody_joints(
            &mut w.bodies,
            &mut w.colliders,
            &mut w.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let links: Vec<(String, RigidBodyHandle)> = link_names
            .iter()
            .cloned()
            .zip(handles.links.iter().map(|l| l.body))
            .collect();
        for (name, link) in link_names.iter().zip(&handles.links) {
            let g = if BASE_LINKS.contains(&name.as_str()) {
                groups::robot_base()
            } else {
                groups::robot()
            };
            for c in &link.colliders {
                w.colliders[c.handle].set_collision_groups(g);
            }
        }
        let body_of = |name: &str| links.iter().find(|(n, _)| n == name).map(|(_, b)| *b);
        let joint_link = |name: &str| -> usize {
            let i = joint_names
                .iter()
                .position(|n| n == name)
                .expect("validated model");
            let h = handles.joints[i].joint.expect("movable joint");
            w.multibody_joints.get(h).expect("inserted").1
        };
        let arm_links = ARM_JOINTS.map(joint_link);
        let finger_links = FINGER_JOINTS.map(joint_link);
        let hand_body = body_of(HAND_LINK).expect("validated model");
        let finger_bodies = FINGER_LINKS.map(|n| body_of(n).expect("validated model"));
        let multibody = w
            .multibody_joints
            .rigid_body_link(hand_body)
            .expect("hand is a multibody link")
            .multibody;
        let panda = Self {
            model,
            multibody,
            arm_links,
            finger_links,
            hand_body,
            finger_bodies,
            links,
        };
        {
            let mb = panda.multibody_mut(sim);
            for v in mb.armature_mut().iter_mut() {
                *v = ARMATURE;
            }
            // The Franka hand's fingers are mechanically coupled (URDF <mimic>, which the
            // loader ignores): finger 2 always mirrors finger 1.
            mb.add_dof_coupling(MultibodyDofCoupling {
                link1: finger_links[0],
                dof1: 0,
                axis1: 0,
                link2: finger_links[1],
                dof2: 0,
                axis2: 0,
                coeff: 1.0,
                offset: 0.0,
            });
        }
        panda.set_configuration(sim, q, width);
        panda
    }

    fn multibody<'a>(&self, sim: &'a Sim) -> &'a Multibody {
        sim.world
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("panda multibody")
    }

    fn multibody_mut<'a>(&self, sim: &'a mut Sim) -> &'a mut Multibody {
        sim.world
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("panda multibody")
    }

    /// Teleport to a configuration at rest: for resets, never during an episode.
    pub fn set_configuration(&self, sim: &mut Sim, q: &Q, width: f64) {
        let finger = (width * 0.5).clamp(0.0, FINGER_STROKE);
        let (q_now, f_now) = (self.q(sim), self.finger_positions(sim));
        let mut disp = {
            let mb = self.multibody(sim);
            vec![0.0; mb.ndofs()]
        };
        {
            let mb = self.multibody(sim);
            for i in 0..N_JOINTS {
                disp[self.dof(mb, self.arm_links[i])] = (q[i] - q_now[i]) as f32;
            }
            for k in 0..2 {
                disp[self.dof(mb, self.finger_links[k])] = (finger - f_now[k]) as f32;
            }
        }
        let w = &mut sim.world;
        let mb = w
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("panda multibody");
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&w.bodies, false);
        mb.update_rigid_bodies(&mut w.bodies, true);
        self.set_arm_motors(sim, q, &[0.0; N_JOINTS], &[0.0; N_JOINTS]);
        self.set_finger_motor(sim, finger, 0.0);
    }

    fn dof(&self, mb: &Multibody, link: usize) -> usize {
        mb.link(link).expect("panda link").assembly_id()
    }

    /// Measured joint angles (rad).
    pub fn q(&self, sim: &Sim) -> Q {
        let mb = self.multibody(sim);
        self.arm_links
            .map(|l| mb.link(l).expect("panda link").joint().coords()[3] as f64)
    }

    /// Measured joint velocities (rad/s).
    pub fn qd(&self, sim: &Sim) -> Q {
        let mb = self.multibody(sim);
        let v = mb.generalized_velocity();
        self.arm_links.map(|l| v[self.dof(mb, l)] as f64)
    }

    /// Opening of each finger from the centre line (m).
    pub fn finger_positions(&self, sim: &Sim) -> [f64; 2] {
        let mb = self.multibody(sim);
        self.finger_links
            .map(|l| mb.link(l).expect("panda link").joint().coords()[0] as f64)
    }

    /// Gripper opening: the distance between the finger pads' inner faces (m), in [0, 0.08].
    pub fn width(&self, sim: &Sim) -> f64 {
        let f = self.finger_positions(sim);
        f[0] + f[1]
    }

    /// Hand link pose, measured from the physics.
    pub fn hand_pose(&self, sim: &Sim) -> Isometry3<f64> {
        isometry(sim.world.bodies[self.hand_body].position())
    }

    /// TCP pose (between the pads), measured from the physics.
    pub fn tcp_pose(&self, sim: &Sim) -> Isometry3<f64> {
        self.hand_pose(sim) * self.model.chain.tcp_offset
    }

    /// Positions of the two fingertip pad centres, measured (the keypoint-baseline points).
    pub fn fingertips(&self, sim: &Sim) -> [Vector3<f64>; 2] {
        self.finger_bodies.map(|b| {
            let p = isometry(sim.world.bodies[b].position());
            (p * nalgebra::Point3::new(0.0, 0.0055, 0.0445)).coords
        })
    }

    /// The unified state of docs/design.md §3.
    pub fn proprio(&self, sim: &Sim) -> Proprio {
        let t = self.tcp_pose(sim);
        Proprio::new(
            t.translation.vector.cast(),
            &t.rotation.cast(),
            self.width(sim) as f32,
        )
    }

    /// Drive the arm: position target `q`, velocity feed-forward `qd` and torque feed-forward
    /// `tau` (N·m), each motor clamped at the joint's torque limit.
    ///
    /// rapier's motors have no torque input, so `tau` is folded into the position target
    /// (`q + tau/kp`), which adds exactly `tau` to the PD torque.
    pub fn set_arm_motors(&self, sim: &mut Sim, q: &Q, qd: &Q, tau: &Q) {
        let effort = self.model.limits.effort;
        let arm_links = self.arm_links;
        let mb = self.multibody_mut(sim);
        for i in 0..N_JOINTS {
            let j = &mut mb.link_mut(arm_links[i]).expect("panda link").joint.data;
            j.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
            j.set_motor(
                JointAxis::AngX,
                (q[i] + tau[i] / KP[i]) as f32,
                qd[i] as f32,
                KP[i] as f32,
                KD[i] as f32,
            );
            j.set_motor_max_force(JointAxis::AngX, effort[i] as f32);
        }
    }

    /// Drive both fingers to `pos` (m from the centre line) with velocity feed-forward `vel`.
    pub fn set_finger_motor(&self, sim: &mut Sim, pos: f64, vel: f64) {
        let finger_links = self.finger_links;
        let mb = self.multibody_mut(sim);
        for l in finger_links {
            let j = &mut mb.link_mut(l).expect("panda link").joint.data;
            j.set_motor_model(JointAxis::LinX, MotorModel::ForceBased);
            j.set_motor(
                JointAxis::LinX,
                pos as f32,
                vel as f32,
                FINGER_KP,
                FINGER_KD,
            );
            j.set_motor_max_force(JointAxis::LinX, GRIPPER_FORCE as f32);
        }
    }

    /// Whether a collider belongs to this robot.
    pub fn owns(&self, sim: &Sim, collider: ColliderHandle) -> bool {
        sim.world.colliders[collider]
            .parent()
            .is_some_and(|b| self.links.iter().any(|(_, h)| *h == b))
    }

    /// Handles of the two finger bodies.
    pub fn finger_bodies(&self) -> [RigidBodyHandle; 2] {
        self.finger_bodies
    }

    pub fn hand_body(&self) -> RigidBodyHandle {
        self.hand_body
    }
}

/// rapier pose (glam, f32) → nalgebra isometry (f64).
pub fn isometry(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        quat_from_glam(p.rotation).cast(),
    )
}
