//! Memoryless policies: the next action from the latest observation alone.
//!
//! [`Reactive`] turns one into a [`ChunkActor`] (T_o = T_p = T_a = 1), so `eval::evaluate`
//! rolls it out exactly as a hand loop over [`super::Env`] would. [`DrawerPusher`] is such a
//! policy written by hand: a proportional controller on close-drawer's keypoints, a baseline
//! that needs no training.

use nalgebra::{UnitQuaternion, Vector3};

use super::{Action, Observation};
use crate::diffusion::{Horizons, NetShape};
use crate::embodiment::Proprio;
use crate::embodiment::panda::PandaModel;
use crate::embodiment::proprio::PROPRIO_DIM;
use crate::eval::ChunkActor;

/// A policy without memory.
pub trait ObsPolicy {
    fn act(&self, o: &Observation) -> Action;
}

/// An [`ObsPolicy`] as a [`ChunkActor`]: one action per re-plan, from the latest frame.
pub struct Reactive<P> {
    pub policy: P,
    keypoints: usize,
}

impl<P: ObsPolicy> Reactive<P> {
    /// `policy` on a task with `keypoints` task keypoints (the state is `10 + 3·keypoints`).
    pub fn new(policy: P, keypoints: usize) -> Self {
        Self { policy, keypoints }
    }
}

impl<P: ObsPolicy> ChunkActor for Reactive<P> {
    fn horizons(&self) -> Horizons {
        Horizons {
            t_o: 1,
            t_p: 1,
            t_a: 1,
        }
    }

    fn shape(&self) -> NetShape {
        NetShape {
            horizon: 1,
            action_dim: PROPRIO_DIM,
            cond_dim: PROPRIO_DIM + 3 * self.keypoints,
        }
    }

    fn chunks(
        &self,
        obs: &[f32],
        _noise: Vec<f32>,
        b: usize,
    ) -> crate::diffusion::Result<Vec<f32>> {
        let s = self.shape().cond_dim;
        if obs.len() != b * s {
            return Err(crate::diffusion::DiffusionError::data(
                "obs",
                format!("{} values for {b} states of {s}", obs.len()),
            ));
        }
        Ok(obs
            .chunks(s)
            .flat_map(|row| match Proprio::from_slice(&row[..PROPRIO_DIM]) {
                Some(proprio) => {
                    let o = Observation {
                        proprio,
                        keypoints: row[PROPRIO_DIM..]
                            .chunks(3)
                            .map(|k| [k[0], k[1], k[2]])
                            .collect(),
                    };
                    self.policy.act(&o).to_vec()
                }
                // A non-finite state gets a non-finite action, which ends the rollout.
                None => [f32::NAN; PROPRIO_DIM],
            })
            .collect())
    }
}

/// Closes the drawer by pushing its front along the cabinet's axis, with the gripper shut and
/// pointing down as at home. Phases follow from the observation alone: away from the push
/// line, travel to a point in front of the drawer at a safe height; in front of it, descend
/// to push height; at push height, push. Each step moves the grasp point at most `max_step`.
#[derive(Clone, Copy, Debug)]
pub struct DrawerPusher {
    /// Largest grasp-point move per control step (m): 1.5 cm is 0.15 m/s.
    pub max_step: f32,
    rotation: UnitQuaternion<f32>,
}

impl DrawerPusher {
    /// A pusher that moves at most `max_step` (m) per control step.
    pub fn new(max_step: f32) -> Self {
        let home = PandaModel::embedded().chain.fk(&PandaModel::home());
        Self {
            max_step,
            rotation: home.rotation.cast::<f32>(),
        }
    }
}

impl Default for DrawerPusher {
    fn default() -> Self {
        Self::new(0.015)
    }
}

/// Height of the push above the drawer-front keypoint (m): the top of the drawer front.
const PUSH_HEIGHT: f32 = 0.06;
/// Distance in front of the drawer face at which the descent ends (m).
const STANDOFF: f32 = 0.05;
/// Height above the push point at which the gripper travels (m): clears the cabinet.
const CLEARANCE: f32 = 0.12;
/// How close (m) to the push line or height counts as on it.
const ON_LINE: f32 = 0.015;

impl ObsPolicy for DrawerPusher {
    fn act(&self, o: &Observation) -> Action {
        let v = |k: usize| Vector3::from(o.keypoints.get(k).copied().unwrap_or_default());
        // Keypoints: 0 the drawer front, 2 and 3 the cabinet's front corners (scene file).
        let across = v(2) - v(3);
        let push = Vector3::new(across.y, -across.x, 0.0)
            .try_normalize(1e-6)
            .unwrap_or_else(Vector3::x);
        let side = Vector3::new(-push.y, push.x, 0.0);
        let contact = v(0) + Vector3::z() * PUSH_HEIGHT;
        let p = o.proprio.position();
        let d = p - contact;
        let (s, lateral, height) = (d.dot(&push), d.dot(&side), d.z);
        let target = if lateral.abs() < ON_LINE && height.abs() < ON_LINE && s < 0.01 {
            p + push * self.max_step - side * lateral - Vector3::z() * height
        } else if lateral.abs() < ON_LINE && s < -0.03 {
            contact - push * STANDOFF
        } else {
            let pre = contact - push * STANDOFF;
            Vector3::new(pre.x, pre.y, p.z.max(contact.z + CLEARANCE))
        };
        let step = target - p;
        let step = step * (self.max_step / step.norm().max(self.max_step));
        Proprio::new(p + step, &self.rotation, 0.0)
    }
}
