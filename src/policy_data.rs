//! From recordings to the diffusion trainer's inputs: states, actions and embodiment tags.

use crate::data::Embodiment;
use crate::diffusion::window::{ActionFrame, EpisodeData, ObsFrame, Window};
use crate::embodiment::Proprio;
use crate::embodiment::proprio::PROPRIO_DIM;
use crate::rollout::Recording;

/// Tag of robot windows in the trainer (human windows carry [`HUMAN_TAG`]).
pub const ROBOT_TAG: u32 = 0;
pub const HUMAN_TAG: u32 = 1;

/// A recording as trainer input: state t = proprio ⊕ keypoints at t, action t = proprio at t+1.
pub fn episode_data(rec: &Recording) -> EpisodeData {
    let n = rec.observations.len().saturating_sub(1);
    EpisodeData {
        states: rec.observations[..n].iter().map(|o| o.state()).collect(),
        actions: rec.observations[1..]
            .iter()
            .map(|o| o.proprio.to_vec().to_vec())
            .collect(),
        tag: tag(rec.embodiment),
    }
}

/// `ep` with each action's width replaced by the jaw command a replay of the actions sends
/// ([`crate::replay::grip_commands`]). Actions that are not proprio vectors are left alone.
pub fn with_grip_commands(mut ep: EpisodeData) -> EpisodeData {
    let Some(actions) = ep
        .actions
        .iter()
        .map(|a| Proprio::from_slice(a))
        .collect::<Option<Vec<_>>>()
    else {
        return ep;
    };
    for (a, w) in ep
        .actions
        .iter_mut()
        .zip(crate::replay::grip_commands(&actions))
    {
        a[WIDTH] = w as f32;
    }
    ep
}

/// Index of the gripper width in a proprio vector.
const WIDTH: usize = PROPRIO_DIM - 1;

/// Which `[x, y]` dim pairs of a trainer vector a turn of the scene about the vertical moves,
/// and how: a *point* (a position in the base frame) turns about a centre and shifts with the
/// scene; a *vector* (a rotation column, an offset between two points) only turns.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PlanarDims {
    pub points: Vec<[usize; 2]>,
    pub vectors: Vec<[usize; 2]>,
}

/// The planar pairs of the proprio: its position (a point) and its two rotation columns
/// (`geometry::rot6_from_quat`: dims 3–5 and 6–8).
fn proprio_dims(position_is_point: bool) -> PlanarDims {
    let rot = vec![[3, 4], [6, 7]];
    if position_is_point {
        PlanarDims {
            points: vec![[0, 1]],
            vectors: rot,
        }
    } else {
        PlanarDims {
            points: vec![],
            vectors: [vec![[0, 1]], rot].concat(),
        }
    }
}

/// [`PlanarDims`] of a network state of `dim` values (proprio ⊕ keypoints, in `frame`: a
/// keypoint seen from the grasp point is a vector). `None` when `dim` or `frame` does not fit
/// that layout.
pub fn state_planar_dims(dim: usize, frame: ObsFrame) -> Option<PlanarDims> {
    let rest = dim.checked_sub(PROPRIO_DIM)?;
    let xy = |j: usize| [PROPRIO_DIM + 3 * j, PROPRIO_DIM + 3 * j + 1];
    let mut d = proprio_dims(true);
    match frame {
        ObsFrame::Absolute if rest.is_multiple_of(3) => d.points.extend((0..rest / 3).map(xy)),
        ObsFrame::PointsFromGrasp { skip } if skip == PROPRIO_DIM && rest.is_multiple_of(3) => {
            d.vectors.extend((0..rest / 3).map(xy))
        }
        ObsFrame::AlsoFromGrasp { skip } if skip == PROPRIO_DIM && rest.is_multiple_of(6) => {
            let p = rest / 6;
            d.points.extend((0..p).map(xy));
            d.vectors.extend((p..2 * p).map(xy));
        }
        _ => return None,
    }
    Some(d)
}

/// [`PlanarDims`] of an action of `dim` values (a proprio, in `frame`: relative to the current
/// state, the position is a vector). `None` when `dim` is not the proprio's or the frame's
/// relative dims split an `[x, y]` pair.
pub fn action_planar_dims(dim: usize, frame: ActionFrame) -> Option<PlanarDims> {
    let n = frame.relative_dims();
    if dim != PROPRIO_DIM || [1, 4, 7].contains(&n) {
        return None;
    }
    Some(proprio_dims(n < 2))
}

/// `windows` with each of their `t_o` state frames cut to its leading proprio: what the k*
/// classifier reads when it does not condition on the scene (`classifier.keypoints`). Every
/// trainer frame keeps the proprio first (`ObsFrame`).
pub fn proprio_windows(windows: &[Window], t_o: usize) -> Vec<Window> {
    windows
        .iter()
        .map(|w| {
            let s = (w.obs.len() / t_o.max(1)).max(1);
            Window {
                obs: w
                    .obs
                    .chunks(s)
                    .flat_map(|f| f[..PROPRIO_DIM.min(f.len())].iter().copied())
                    .collect(),
                actions: w.actions.clone(),
                episode: w.episode,
                tag: w.tag,
                current: w.current,
            }
        })
        .collect()
}

/// The trainer tag of an embodiment.
pub fn tag(e: Embodiment) -> u32 {
    match e {
        Embodiment::Robot => ROBOT_TAG,
        Embodiment::Human => HUMAN_TAG,
    }
}

/// A dataset episode as trainer input: the state and the recorded action of every step.
pub fn from_episode(ep: &crate::data::Episode) -> EpisodeData {
    EpisodeData {
        states: ep.steps.iter().map(|s| s.state_vec()).collect(),
        actions: ep.steps.iter().map(|s| s.action.to_vec()).collect(),
        tag: tag(ep.meta.embodiment),
    }
}
