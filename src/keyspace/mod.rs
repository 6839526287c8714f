//! `keyspace`: the keypoint-space baselines' representation (docs/design.md §10 table:
//! `point-policy`, `motion-tracks`). Both train the one diffusion trainer on keypoints instead of
//! the unified proprio, and map predictions back to a pose for the Panda.
//!
//! Shapes, per frame (B body points = 5, P task keypoints):
//! - [`Representation::Points`]: state `[5·3 + P·3]` = body set ⊕ task keypoints (m, world);
//!   action `[5·3]` = the next body set.
//! - [`Representation::Tracks`]: every one of those 3D points as `[u_A, v_A, u_B, v_B]` (px) in
//!   the two cameras of [`tracks::rig`]: state `[5·4 + P·4]`, action `[5·4]`.
//!
//! One job per module: [`points`] (body sets of both embodiments and their Kabsch inverse),
//! [`tracks`] (cameras, projection, triangulation). This file turns episodes into trainer
//! input and wraps a keypoint-space policy as a [`ChunkActor`] that reads the unified
//! observations of a rollout and returns unified proprio chunks.

pub mod points;
pub mod tracks;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::data::{Embodiment, Episode};
use crate::diffusion::{
    self, ActionFrame, DiffusionError, EpisodeData, GripAction, Horizons, NetShape, ObsFrame,
    Policy, TrainConfig,
};
use crate::embodiment::Proprio;
use crate::embodiment::keypoints::NUM_HAND_KEYPOINTS;
use crate::embodiment::proprio::PROPRIO_DIM;
use crate::eval::ChunkActor;
use crate::geometry::KabschError;
use crate::policy_data::tag;
use crate::rollout::HUMAN_SMOOTHING_HALF_WINDOW;
use points::BODY_POINTS;
use tracks::Camera;

/// What can go wrong between episodes, keypoints and poses.
#[derive(Debug, thiserror::Error)]
pub enum KeyspaceError {
    #[error(
        "human episode (seed {seed}) step {step} has no hand_keypoints; point-policy and motion-tracks learn from the hand's own keypoints (regenerate the human demos with this version)"
    )]
    MissingHandKeypoints { seed: u64, step: usize },
    #[error(
        "human episode (seed {seed}) step {step}: hand_keypoints has {found} points, expected 21"
    )]
    HandKeypointCount {
        seed: u64,
        step: usize,
        found: usize,
    },
    #[error("episode (seed {seed}) has no steps")]
    EmptyEpisode { seed: u64 },
    #[error("keypoints → pose: {0}")]
    Degenerate(#[from] KabschError),
    #[error(
        "camera {camera}: point {point:?} is at depth {depth:.4} m, behind the camera (tracks need depth ≥ 1 mm)"
    )]
    BehindCamera {
        camera: usize,
        point: [f32; 3],
        depth: f64,
    },
    #[error("triangulating track {track:?}: {reason}")]
    Triangulation { track: [f32; 4], reason: String },
    #[error("{field} has a non-finite value")]
    NonFinite { field: &'static str },
    #[error("{field}: {found} values, expected {expected}")]
    Shape {
        field: &'static str,
        found: usize,
        expected: String,
    },
}

pub type Result<T, E = KeyspaceError> = std::result::Result<T, E>;

/// Which keypoint space a policy lives in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Representation {
    /// 3D keypoints (point-policy).
    Points,
    /// 2D pixel tracks in two calibrated cameras (motion-tracks).
    Tracks,
}

impl Representation {
    /// Floats per 3D point: 3 coordinates, or 2 pixels in each of 2 cameras.
    pub fn point_dim(self) -> usize {
        match self {
            Self::Points => 3,
            Self::Tracks => 4,
        }
    }

    /// Floats of the body part of a state, which is also the action dimension.
    pub fn body_dim(self) -> usize {
        BODY_POINTS * self.point_dim()
    }

    /// The trainer settings in this space, from the unified ones:
    /// - no identity dims (those are the unified proprio's 6D rotation; keypoints have none);
    /// - a relative action frame becomes *every body coordinate relative to its current
    ///   value*, the keypoint analogue of the relative TCP position (rotation and width are
    ///   implicit in the points' displacements); an absolute frame stays absolute.
    pub fn train_config(self, tc: &TrainConfig) -> TrainConfig {
        let mut t = tc.clone();
        t.identity_dims = Vec::new();
        // Keypoint-space actions carry no width of their own to rewrite; the decoded proprio
        // goes through the causal latch.
        t.grip = GripAction::Measured;
        t.obs_frame = ObsFrame::Absolute;
        t.action_frame = match tc.action_frame {
            ActionFrame::Absolute => ActionFrame::Absolute,
            ActionFrame::Relative { .. } | ActionFrame::RelativePosition => ActionFrame::Relative {
                dims: self.body_dim(),
            },
        };
        t
    }
}

/// A [`Representation`] with its cameras: encodes 3D points and decodes them back.
#[derive(Clone, Debug)]
pub struct Codec {
    pub repr: Representation,
    pub cams: [Camera; 2],
}

impl Codec {
    pub fn new(repr: Representation) -> Self {
        Self {
            repr,
            cams: tracks::rig(),
        }
    }

    /// Appends the encoding of `pts` (`[N · point_dim]`) to `out`.
    pub fn encode(&self, pts: &[Vector3<f32>], out: &mut Vec<f32>) -> Result<()> {
        for p in pts {
            match self.repr {
                Representation::Points => out.extend_from_slice(&[p.x, p.y, p.z]),
                Representation::Tracks => out.extend_from_slice(&tracks::project(&self.cams, p)?),
            }
        }
        Ok(())
    }

    /// `[N · point_dim]` → N 3D points (tracks are triangulated).
    pub fn decode(&self, flat: &[f32]) -> Result<Vec<Vector3<f32>>> {
        let d = self.repr.point_dim();
        if !flat.len().is_multiple_of(d) {
            return Err(KeyspaceError::Shape {
                field: "encoded points",
                found: flat.len(),
                expected: format!("a multiple of {d}"),
            });
        }
        flat.chunks(d)
            .map(|c| match self.repr {
                Representation::Points => Ok(Vector3::new(c[0], c[1], c[2])),
                Representation::Tracks => {
                    tracks::triangulate(&self.cams, &[c[0], c[1], c[2], c[3]])
                }
            })
            .collect()
    }

    /// One state `[body_dim + P · point_dim]`: a body set and the task keypoints.
    pub fn state(&self, body: &[Vector3<f32>; BODY_POINTS], task: &[[f32; 3]]) -> Result<Vec<f32>> {
        let mut s = Vec::with_capacity(self.repr.body_dim() + task.len() * self.repr.point_dim());
        self.encode(body, &mut s)?;
        let task: Vec<Vector3<f32>> = task.iter().map(|k| Vector3::from(*k)).collect();
        self.encode(&task, &mut s)?;
        Ok(s)
    }

    /// One encoded action (a body set, `[body_dim]`) → unified proprio, by triangulation (for
    /// tracks) and Kabsch.
    pub fn action_to_proprio(&self, a: &[f32]) -> Result<Proprio> {
        if a.len() != self.repr.body_dim() {
            return Err(KeyspaceError::Shape {
                field: "keypoint action",
                found: a.len(),
                expected: self.repr.body_dim().to_string(),
            });
        }
        let pts = self.decode(a)?;
        let set: [Vector3<f32>; BODY_POINTS] = std::array::from_fn(|i| pts[i]);
        Ok(points::to_proprio(&set)?)
    }

    /// An episode as trainer input in this space (the embodiment tag as [`crate::policy_data`]).
    ///
    /// - Robot: state t = the gripper set of proprio t; action t = the gripper set of the
    ///   commanded action t (the next proprio), so the robot inverse is exact.
    /// - Human: the hand's keypoints, smoothed by the same centred ±2-step moving average the
    ///   retargeted human proprio gets (`rollout::smooth_proprio`): the unified methods see
    ///   smoothed detections, and so must these. State t = the hand set at step t; action t =
    ///   the hand set at step t + 1, as the unified action is the next proprio. The last step
    ///   has no recorded successor and holds its own set.
    pub fn episode_data(&self, ep: &Episode) -> Result<EpisodeData> {
        let seed = ep.meta.seed;
        if ep.steps.is_empty() {
            return Err(KeyspaceError::EmptyEpisode { seed });
        }
        let bodies: Vec<[Vector3<f32>; BODY_POINTS]> = match ep.meta.embodiment {
            Embodiment::Robot => ep.steps.iter().map(|s| robot_set(&s.proprio)).collect(),
            Embodiment::Human => {
                let raw = ep
                    .steps
                    .iter()
                    .enumerate()
                    .map(|(step, s)| {
                        let kp = s
                            .hand_keypoints
                            .as_ref()
                            .ok_or(KeyspaceError::MissingHandKeypoints { seed, step })?;
                        if kp.len() != NUM_HAND_KEYPOINTS {
                            return Err(KeyspaceError::HandKeypointCount {
                                seed,
                                step,
                                found: kp.len(),
                            });
                        }
                        Ok(kp.clone())
                    })
                    .collect::<Result<Vec<_>>>()?;
                let mut sets: Vec<_> = smooth_points(&raw, HUMAN_SMOOTHING_HALF_WINDOW)
                    .iter()
                    .map(|kp| points::hand_points(kp).expect("21 keypoints checked above"))
                    .collect();
                sets.push(*sets.last().expect("non-empty"));
                sets
            }
        };
        let mut states = Vec::with_capacity(ep.steps.len());
        let mut actions = Vec::with_capacity(ep.steps.len());
        for (t, s) in ep.steps.iter().enumerate() {
            states.push(self.state(&bodies[t], &s.keypoints)?);
            let next = match ep.meta.embodiment {
                Embodiment::Robot => robot_set(&s.action),
                Embodiment::Human => bodies[t + 1],
            };
            let mut a = Vec::with_capacity(self.repr.body_dim());
            self.encode(&next, &mut a)?;
            actions.push(a);
        }
        Ok(EpisodeData {
            states,
            actions,
            tag: tag(ep.meta.embodiment),
        })
    }

    /// Unified observation stacks `[B, T_o · (10 + 3P)]` (what a rollout observes on the Panda)
    /// → stacks in this space `[B, T_o · (body_dim + P · point_dim)]`.
    pub fn obs_from_unified(
        &self,
        obs: &[f32],
        t_o: usize,
        task_points: usize,
    ) -> Result<Vec<f32>> {
        let s = PROPRIO_DIM + 3 * task_points;
        if obs.is_empty() || !obs.len().is_multiple_of(s * t_o) {
            return Err(KeyspaceError::Shape {
                field: "unified observation stacks",
                found: obs.len(),
                expected: format!("a multiple of T_o·S = {}", s * t_o),
            });
        }
        let mut out = Vec::with_capacity(obs.len() / s * self.state_dim(task_points));
        for frame in obs.chunks(s) {
            let p = Proprio::from_slice(&frame[..PROPRIO_DIM]).ok_or(KeyspaceError::NonFinite {
                field: "unified observation proprio",
            })?;
            let task: Vec<[f32; 3]> = frame[PROPRIO_DIM..]
                .chunks(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            out.extend(self.state(&points::robot_points(&p), &task)?);
        }
        Ok(out)
    }

    /// State dimension for P task keypoints.
    pub fn state_dim(&self, task_points: usize) -> usize {
        self.repr.body_dim() + task_points * self.repr.point_dim()
    }
}

/// The robot body set of a stored proprio or action.
fn robot_set(v: &[f32; PROPRIO_DIM]) -> [Vector3<f32>; BODY_POINTS] {
    let p = Proprio {
        pos: [v[0], v[1], v[2]],
        rot6: [v[3], v[4], v[5], v[6], v[7], v[8]],
        width: v[9],
    };
    points::robot_points(&p)
}

/// Centred moving average of keypoint sets over ±`half` steps, shrinking at the ends.
fn smooth_points(raw: &[Vec<[f32; 3]>], half: usize) -> Vec<Vec<[f32; 3]>> {
    (0..raw.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half).min(raw.len() - 1));
            let n = (hi - lo + 1) as f32;
            (0..raw[i].len())
                .map(|k| {
                    let mut m = [0.0f32; 3];
                    for r in &raw[lo..=hi] {
                        for c in 0..3 {
                            m[c] += r[k][c];
                        }
                    }
                    m.map(|v| v / n)
                })
                .collect()
        })
        .collect()
}

/// A policy trained in keypoint space, seen by rollouts as a unified-space actor: unified
/// observation stacks in, unified absolute proprio chunks out.
pub struct KeyspaceActor {
    policy: Policy,
    codec: Codec,
    task_points: usize,
}

impl KeyspaceActor {
    /// Wraps `policy`; errors if its state size is not a body set plus whole task points.
    pub fn new(policy: Policy, repr: Representation) -> Result<Self> {
        let shape = policy.shape();
        let h = policy.horizons();
        let s = shape.cond_dim / h.t_o;
        let (b, d) = (repr.body_dim(), repr.point_dim());
        if shape.action_dim != b || s < b || !(s - b).is_multiple_of(d) {
            return Err(KeyspaceError::Shape {
                field: "keypoint policy shape (state, action)",
                found: s,
                expected: format!("a state of {b} + {d}·P and an action of {b} for {repr:?}"),
            });
        }
        Ok(Self {
            policy,
            codec: Codec::new(repr),
            task_points: (s - b) / d,
        })
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// For switching the sampler of an evaluation.
    pub fn policy_mut(&mut self) -> &mut Policy {
        &mut self.policy
    }

    pub fn representation(&self) -> Representation {
        self.codec.repr
    }
}

impl ChunkActor for KeyspaceActor {
    fn horizons(&self) -> Horizons {
        self.policy.horizons()
    }

    /// The unified shape rollouts exchange: `[T_o · (10 + 3P)]` in, `[T_p, 10]` out.
    fn shape(&self) -> NetShape {
        let h = self.policy.horizons();
        NetShape {
            horizon: h.t_p,
            action_dim: PROPRIO_DIM,
            cond_dim: h.t_o * (PROPRIO_DIM + 3 * self.task_points),
        }
    }

    /// The keypoint-space chunk the network denoises, `[T_p · body_dim]`.
    fn noise_len(&self) -> usize {
        self.policy.shape().chunk_len()
    }

    /// A predicted set that has no pose (collapsed points, tracks that do not triangulate)
    /// becomes a NaN action: the rollout then ends as a failure counted in
    /// `non_finite_actions`, rather than aborting the whole evaluation.
    fn chunks(&self, obs: &[f32], noise: Vec<f32>, b: usize) -> diffusion::Result<Vec<f32>> {
        let h = self.policy.horizons();
        let kp = self
            .codec
            .obs_from_unified(obs, h.t_o, self.task_points)
            .map_err(|e| DiffusionError::data("keyspace.obs", e.to_string()))?;
        let out = ChunkActor::chunks(&self.policy, &kp, noise, b)?;
        let mut unified = Vec::with_capacity(b * h.t_p * PROPRIO_DIM);
        for a in out.chunks(self.codec.repr.body_dim()) {
            match self.codec.action_to_proprio(a) {
                Ok(p) => unified.extend_from_slice(&p.to_vec()),
                Err(_) => unified.extend_from_slice(&[f32::NAN; PROPRIO_DIM]),
            }
        }
        Ok(unified)
    }
}
