//! Training windows from episodes, with the reference `SequenceSampler` semantics
//! (docs/design.md §8): `pad_before = T_o − 1`, `pad_after = T_a − 1`,
//! edge-replicated, so an episode of length L yields `L − T_p + T_o + T_a − 1` windows
//! (L − 7 at 2/16/8; none when that is ≤ 0).
//!
//! A window holds `obs: [T_o, S]` (the first T_o frames, time-major) and
//! `actions: [T_p, A]`. Window frame `T_o − 1` is the current step; actions
//! `[T_o − 1, T_o − 1 + T_a)` are the ones executed.

use serde::{Deserialize, Serialize};

use super::{DiffusionError, Result};

/// Observation, prediction and action horizons.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Horizons {
    /// T_o: observation frames stacked as the condition.
    pub t_o: usize,
    /// T_p: actions predicted per chunk. The U-Net needs a multiple of 4.
    pub t_p: usize,
    /// T_a: actions executed before re-planning.
    pub t_a: usize,
}

impl Default for Horizons {
    /// Chi et al.'s low-dim setting, 2 / 16 / 8.
    fn default() -> Self {
        Self {
            t_o: 2,
            t_p: 16,
            t_a: 8,
        }
    }
}

impl Horizons {
    /// Checks `1 ≤ T_o`, `1 ≤ T_a` and `T_o − 1 + T_a ≤ T_p` (executed actions lie in the chunk).
    pub fn validate(&self) -> Result<()> {
        if self.t_o == 0 || self.t_a == 0 || self.t_o - 1 + self.t_a > self.t_p {
            return Err(DiffusionError::config(
                "horizons",
                format!(
                    "need T_o ≥ 1, T_a ≥ 1 and T_o − 1 + T_a ≤ T_p, got T_o={} T_p={} T_a={}",
                    self.t_o, self.t_p, self.t_a
                ),
            ));
        }
        Ok(())
    }
}

/// One episode as the window builder sees it: states `[L][S]`, actions `[L][A]` (action t is
/// taken at state t), and an integer tag (the embodiment) every window inherits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeData {
    /// State per frame.
    pub states: Vec<Vec<f32>>,
    /// Action per frame (absolute next proprio, docs/design.md §3).
    pub actions: Vec<Vec<f32>>,
    /// Embodiment or any other integer label carried by each window.
    pub tag: u32,
}

/// One training sample, in raw (unnormalized) units.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// `[T_o · S]`, time-major.
    pub obs: Vec<f32>,
    /// `[T_p · A]`.
    pub actions: Vec<f32>,
    /// Index of the source episode in the input slice.
    pub episode: usize,
    /// The episode's tag.
    pub tag: u32,
    /// Episode frame of the current step (window frame T_o − 1).
    pub current: usize,
}

/// Builds every window of every episode, in episode order. Errors name the episode and field.
pub fn make_windows(episodes: &[EpisodeData], h: Horizons) -> Result<Vec<Window>> {
    h.validate()?;
    let (pad_before, pad_after) = ((h.t_o - 1) as i64, (h.t_a - 1) as i64);
    let mut dims: Option<(usize, usize)> = None;
    let mut out = Vec::new();
    for (ei, ep) in episodes.iter().enumerate() {
        let l = ep.states.len();
        if ep.actions.len() != l {
            return Err(DiffusionError::data(
                &format!("episodes[{ei}].actions"),
                format!("{} actions for {l} states", ep.actions.len()),
            ));
        }
        if l == 0 {
            return Err(DiffusionError::data(
                &format!("episodes[{ei}]"),
                "empty episode",
            ));
        }
        let d = (ep.states[0].len(), ep.actions[0].len());
        let want = *dims.get_or_insert(d);
        for (t, (s, a)) in ep.states.iter().zip(&ep.actions).enumerate() {
            if s.len() != want.0 || a.len() != want.1 {
                return Err(DiffusionError::data(
                    &format!("episodes[{ei}] frame {t}"),
                    format!(
                        "state/action dims {}/{}, expected {}/{}",
                        s.len(),
                        a.len(),
                        want.0,
                        want.1
                    ),
                ));
            }
        }
        let last = l as i64 - h.t_p as i64 + pad_after;
        for idx in -pad_before..=last {
            // Window frame j maps to episode frame clamp(idx + j, 0, L − 1): edge replication.
            let frame = |j: usize| (idx + j as i64).clamp(0, l as i64 - 1) as usize;
            let mut obs = Vec::with_capacity(h.t_o * want.0);
            for j in 0..h.t_o {
                obs.extend_from_slice(&ep.states[frame(j)]);
            }
            let mut actions = Vec::with_capacity(h.t_p * want.1);
            for j in 0..h.t_p {
                actions.extend_from_slice(&ep.actions[frame(j)]);
            }
            out.push(Window {
                obs,
                actions,
                episode: ei,
                tag: ep.tag,
                current: frame(h.t_o - 1),
            });
        }
    }
    Ok(out)
}

/// How a state's points are expressed to the network.
///
/// The unified state gives every keypoint in the robot base frame. A grasp or a place ends
/// where the gripper and a keypoint meet, so the network must otherwise learn to subtract one
/// absolute position from another to centimetre accuracy. The grasp-point frames hand it that
/// difference: the keypoints as seen from the grasp point (the state's first three dims),
/// zero where the gripper must close. `PointsFromGrasp` replaces the absolute points with
/// them; `AlsoFromGrasp` appends them, so that goals fixed in the base frame (a push's target
/// zone) stay one constant input. `Default` (a checkpoint JSON without the field) is
/// `Absolute`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ObsFrame {
    /// States as recorded.
    #[default]
    Absolute,
    /// Every 3D point after the state's first `skip` dims minus the state's dims 0–2.
    PointsFromGrasp { skip: usize },
    /// The recorded state, then every point after `skip` dims minus dims 0–2.
    AlsoFromGrasp { skip: usize },
}

impl ObsFrame {
    /// The network's frame size for recorded frames of `s` dims.
    pub fn net_dim(self, s: usize) -> usize {
        match self {
            Self::AlsoFromGrasp { skip } => s + s.saturating_sub(skip),
            _ => s,
        }
    }

    /// The recorded frame size behind network frames of `n` dims (the inverse of
    /// [`Self::net_dim`]).
    pub fn state_dim(self, n: usize) -> usize {
        match self {
            Self::AlsoFromGrasp { skip } => (n + skip) / 2,
            _ => n,
        }
    }

    /// Observation stacks of `s`-dim recorded frames in this frame (frames of
    /// [`Self::net_dim`] dims). Errors if the frames have no whole points after `skip` dims.
    pub fn apply(self, stacks: &[f32], s: usize) -> Result<Vec<f32>> {
        let skip = match self {
            Self::Absolute => return Ok(stacks.to_vec()),
            Self::PointsFromGrasp { skip } | Self::AlsoFromGrasp { skip } => skip,
        };
        if s < 3 || skip < 3 || skip > s || !(s - skip).is_multiple_of(3) {
            return Err(DiffusionError::config(
                "obs_frame.skip",
                format!("{skip} dims before the points, but frames of {s} dims"),
            ));
        }
        let mut out = Vec::with_capacity(stacks.len() / s * self.net_dim(s));
        for frame in stacks.chunks(s) {
            let keep = match self {
                Self::AlsoFromGrasp { .. } => s,
                _ => skip,
            };
            out.extend_from_slice(&frame[..keep]);
            for p in frame[skip..].chunks(3) {
                out.extend(p.iter().zip(&frame[..3]).map(|(v, g)| v - g));
            }
        }
        Ok(out)
    }
}

/// What an action's gripper width means to the arm.
///
/// A recorded action's width is the *measured* finger separation of the next step. A rollout
/// must turn it into a jaw command, and the measured width alone cannot say whether a rising
/// width is a release or an object levering the jaw open (the mug's slide along its peg pries
/// the fingers from 5.7 to 8 cm while the expert keeps squeezing). A replay tells the two
/// apart by looking ahead; a policy cannot. So the profiles train on the *command* the
/// look-ahead replay would send (`crate::replay::grip_commands`) and send the predicted width
/// to the jaw as it is: the look-ahead is paid at training time, where the future is known.
/// `Default` (a checkpoint JSON without the field) stays `Measured`, so existing checkpoints
/// load and roll out as before.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GripAction {
    /// Widths as measured; rollouts drive the jaw through the causal grip latch.
    #[default]
    Measured,
    /// Widths are jaw commands (the look-ahead latch's, at training time); sent as they are.
    Command,
}

/// How a chunk's actions are expressed to the network.
///
/// Recorded actions are absolute (the next proprio, docs/design.md §3). A relative frame makes
/// every chunk start near zero, so the network learns *how to move from here*; that helped the
/// ε-predicting network. With x̂₀ prediction the absolute frame wins instead (the profiles'
/// choice, docs/experiments/diffusion.md): the tasks' goals are fixed in the base
/// frame, so the goal phase of every demo is one constant absolute action, while relative
/// the network must subtract the current TCP and its errors of 1–3 cm in z lifted the push
/// over the plate. `Default` (what a checkpoint JSON without a frame loads as) stays
/// `RelativePosition`, so existing checkpoints load as before.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ActionFrame {
    /// Actions as recorded.
    Absolute,
    /// Action dims `[0, dims)` minus state dims `[0, dims)` of the current frame (window
    /// frame T_o − 1); the other dims absolute. With the unified state this is the TCP
    /// position relative to the current TCP position; rotation and width stay absolute.
    Relative { dims: usize },
    /// `Relative { dims: 3 }`, the TCP position.
    #[default]
    RelativePosition,
}

impl ActionFrame {
    /// Leading dimensions expressed relative to the state.
    pub fn relative_dims(self) -> usize {
        match self {
            Self::Absolute => 0,
            Self::Relative { dims } => dims,
            Self::RelativePosition => 3,
        }
    }

    /// Rewrites absolute windows into this frame, in place. Errors if a state or action has
    /// fewer dims than the frame needs.
    pub fn apply(self, windows: &mut [Window], h: Horizons) -> Result<()> {
        let n = self.relative_dims();
        if n == 0 {
            return Ok(());
        }
        for (i, w) in windows.iter_mut().enumerate() {
            let (s, a) = (w.obs.len() / h.t_o, w.actions.len() / h.t_p);
            if n > s.min(a) {
                return Err(DiffusionError::config(
                    "action_frame.dims",
                    format!("{n} relative dims, but window {i} has S = {s}, A = {a}"),
                ));
            }
            let cur = w.obs[(h.t_o - 1) * s..(h.t_o - 1) * s + n].to_vec();
            for frame in w.actions.chunks_mut(a) {
                for (v, c) in frame[..n].iter_mut().zip(&cur) {
                    *v -= c;
                }
            }
        }
        Ok(())
    }

    /// Turns chunks `[B, T_p, A]` in this frame back into absolute actions, given the current
    /// states `[B, S]` (the last frame of each observation stack).
    pub fn to_absolute(self, chunks: &mut [f32], action_dim: usize, current: &[&[f32]]) {
        let n = self.relative_dims();
        if n == 0 || current.is_empty() {
            return;
        }
        let per = chunks.len() / current.len();
        for (chunk, cur) in chunks.chunks_mut(per).zip(current) {
            for frame in chunk.chunks_mut(action_dim) {
                for (v, c) in frame[..n].iter_mut().zip(cur.iter()) {
                    *v += c;
                }
            }
        }
    }
}
