//! In-memory episodes: what one demonstration or rollout records at each 10 Hz control step.
//!
//! Shapes, per step: `proprio: [10]` (grasp-point position 3, 6D rotation 6, gripper width 1),
//! `keypoints: [P, 3]` (the task's keypoints, P fixed per task), `action: [10]` (the next
//! proprio, absolute), `state_vec(): [10 + 3P]` (proprio ⊕ keypoints, docs/design.md §3).

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use crate::embodiment::proprio::PROPRIO_DIM;

/// Number of hand keypoints: the wrist plus 4 per finger, in MANO order (docs/design.md §4).
pub const HAND_KEYPOINTS: usize = 21;

/// Which body produced an episode. `clap::ValueEnum` so the CLI takes `--embodiment robot|human`.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
#[value(rename_all = "lowercase")]
pub enum Embodiment {
    Robot,
    Human,
}

impl Embodiment {
    pub const ALL: [Embodiment; 2] = [Embodiment::Robot, Embodiment::Human];

    pub fn name(self) -> &'static str {
        match self {
            Embodiment::Robot => "robot",
            Embodiment::Human => "human",
        }
    }
}

impl fmt::Display for Embodiment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An embodiment name that is neither `robot` nor `human`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown embodiment `{0}` (expected `robot` or `human`)")]
pub struct ParseEmbodimentError(pub String);

impl FromStr for Embodiment {
    type Err = ParseEmbodimentError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "robot" => Ok(Embodiment::Robot),
            "human" => Ok(Embodiment::Human),
            other => Err(ParseEmbodimentError(other.to_string())),
        }
    }
}

/// Labels of one episode.
///
/// The gap settings are kept as a JSON value so this module does not depend on the `Gap`
/// type: whatever `Gap` serializes to is stored and handed back unchanged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Task name as in the CLI, e.g. `push-plate`.
    pub task: String,
    pub embodiment: Embodiment,
    /// The gap dial g ∈ [0, 1] the episode was generated at.
    pub gap_level: f32,
    /// The full resolved gap settings (every knob), as serialized by `Gap`.
    pub gap: serde_json::Value,
    /// The episode's own seed: rerunning the expert with it reproduces the episode.
    pub seed: u64,
    /// Task success in the body that produced the episode.
    pub success: bool,
    /// Did the retargeted actions succeed when replayed on the Panda? `None`: never replayed.
    pub robot_feasible: Option<bool>,
    /// Why the replay failed (unreachable, velocity lag, grasp lost, collision), if it did.
    pub replay_failure: Option<String>,
    /// k* per window/sample of this episode; `Some(None)` entries never crossed τ.
    pub kstar: Option<Vec<Option<u16>>>,
    /// Free-form labels for anything else (expert version, notes, ...). Sorted by key so the
    /// file is byte-identical for identical input.
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl EpisodeMeta {
    /// Meta with the required labels and everything optional empty.
    pub fn new(task: impl Into<String>, embodiment: Embodiment, gap_level: f32, seed: u64) -> Self {
        Self {
            task: task.into(),
            embodiment,
            gap_level,
            gap: serde_json::Value::Null,
            seed,
            success: false,
            robot_feasible: None,
            replay_failure: None,
            kstar: None,
            extra: BTreeMap::new(),
        }
    }
}

/// Pose of one named frame relative to its parent, as the sim had it: the raw state needed to
/// visualise (Foxglove `FrameTransform`) or replay an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramePose {
    /// Child frame name, e.g. `panda_link3` or `plate`.
    pub name: String,
    /// Parent frame name; `world` for free bodies.
    pub parent: String,
    /// Translation (m) in the parent frame.
    pub translation: [f32; 3],
    /// Rotation as a quaternion `[x, y, z, w]` (Foxglove's order).
    pub rotation: [f32; 4],
}

/// One 10 Hz control step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Sim time of the step, ns since the episode's reset.
    pub t_ns: u64,
    /// `[x, y, z, r0..r5, width]`: see [`crate::embodiment::proprio::Proprio::to_vec`].
    pub proprio: [f32; PROPRIO_DIM],
    /// Task keypoints (m, world frame); the same count at every step of an episode.
    pub keypoints: Vec<[f32; 3]>,
    /// The commanded next proprio (absolute), same layout as `proprio`.
    pub action: [f32; PROPRIO_DIM],
    /// Every link and object frame at this step.
    pub frames: Vec<FramePose>,
    /// The 21 hand keypoints (MANO order, m, world frame) for human episodes.
    pub hand_keypoints: Option<Vec<[f32; 3]>>,
}

impl Step {
    /// Length of [`state_vec`](Self::state_vec).
    pub fn state_dim(&self) -> usize {
        PROPRIO_DIM + 3 * self.keypoints.len()
    }

    /// The unified state s = proprio ⊕ flattened keypoints, `[10 + 3P]`.
    pub fn state_vec(&self) -> Vec<f32> {
        let mut s = Vec::with_capacity(self.state_dim());
        s.extend_from_slice(&self.proprio);
        for k in &self.keypoints {
            s.extend_from_slice(k);
        }
        s
    }

    /// Grasp-point position `[x, y, z]` (m).
    pub fn position(&self) -> [f32; 3] {
        [self.proprio[0], self.proprio[1], self.proprio[2]]
    }
}

/// Geometry of a scene primitive. Sizes are half-sizes, as in rapier; the axis of cylinders and
/// capsules is the primitive's local **z** (as in URDF and Foxglove, not rapier's y).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    Box {
        half_extents: [f32; 3],
    },
    Sphere {
        radius: f32,
    },
    Cylinder {
        radius: f32,
        half_height: f32,
    },
    /// A cylinder of length `2 * half_height` capped by two hemispheres.
    Capsule {
        radius: f32,
        half_height: f32,
    },
}

/// One visual primitive of the scene, attached to a frame of [`Step::frames`] (or `world`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Primitive {
    /// Unique within the episode; becomes the Foxglove entity id.
    pub name: String,
    /// Frame it moves with.
    pub frame: String,
    /// Pose in that frame: translation (m) and quaternion `[x, y, z, w]`.
    pub translation: [f32; 3],
    pub rotation: [f32; 4],
    pub shape: Shape,
    /// RGBA in [0, 1].
    pub color: [f32; 4],
}

/// One demonstration or rollout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub meta: EpisodeMeta,
    pub steps: Vec<Step>,
    pub scene: Vec<Primitive>,
}

impl Episode {
    /// State dimension `10 + 3P`, or `None` for an empty episode.
    pub fn state_dim(&self) -> Option<usize> {
        self.steps.first().map(Step::state_dim)
    }

    /// All states, row-major `[T, 10 + 3P]`.
    pub fn states_flat(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(self.steps.len() * self.state_dim().unwrap_or(0));
        for s in &self.steps {
            v.extend_from_slice(&s.proprio);
            v.extend_from_slice(s.keypoints.as_flattened());
        }
        v
    }

    /// All actions, row-major `[T, 10]`.
    pub fn actions_flat(&self) -> Vec<f32> {
        self.steps.iter().flat_map(|s| s.action).collect()
    }

    /// Episode duration (s) from the first to the last step.
    pub fn duration_s(&self) -> f64 {
        match (self.steps.first(), self.steps.last()) {
            (Some(a), Some(b)) => b.t_ns.saturating_sub(a.t_ns) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Length (m) of the grasp-point path.
    pub fn path_length(&self) -> f64 {
        self.steps
            .windows(2)
            .map(|w| dist(w[0].position(), w[1].position()))
            .sum()
    }

    /// Peak grasp-point speed (m/s) between consecutive steps.
    pub fn peak_speed(&self) -> f64 {
        self.steps
            .windows(2)
            .filter_map(|w| {
                let dt = w[1].t_ns.checked_sub(w[0].t_ns)? as f64 * 1e-9;
                (dt > 0.0).then(|| dist(w[0].position(), w[1].position()) / dt)
            })
            .fold(0.0, f64::max)
    }
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    a.iter()
        .zip(&b)
        .map(|(x, y)| (f64::from(*y) - f64::from(*x)).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// A set of episodes: what one MCAP file holds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    pub episodes: Vec<Episode>,
}

impl Dataset {
    pub fn new(episodes: Vec<Episode>) -> Self {
        Self { episodes }
    }

    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Total number of steps over all episodes.
    pub fn total_steps(&self) -> usize {
        self.episodes.iter().map(|e| e.steps.len()).sum()
    }

    /// Checks that every episode is an `embodiment` episode of `task`, at gap level `gap` when
    /// one is given. A dataset handed to a command must be the one its flags describe:
    /// otherwise a policy trains on another task's demos, or records a gap it never saw.
    pub fn check_labels(
        &self,
        task: &str,
        embodiment: Embodiment,
        gap: Option<f32>,
    ) -> Result<(), super::DataError> {
        let mismatch = |episode, label, found: String, expected: String| {
            Err(super::DataError::Label {
                episode,
                label,
                found,
                expected,
            })
        };
        for (i, e) in self.episodes.iter().enumerate() {
            if e.meta.task != task {
                return mismatch(i, "task", e.meta.task.clone(), task.into());
            }
            if e.meta.embodiment != embodiment {
                return mismatch(
                    i,
                    "embodiment",
                    e.meta.embodiment.to_string(),
                    embodiment.to_string(),
                );
            }
            if let Some(g) = gap
                && e.meta.gap_level != g
            {
                return mismatch(i, "gap_level", e.meta.gap_level.to_string(), g.to_string());
            }
        }
        Ok(())
    }
}
