//! From recordings to the diffusion trainer's inputs: states, actions and embodiment tags.

use crate::data::Embodiment;
use crate::diffusion::window::EpisodeData;
use crate::embodiment::Proprio;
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
const WIDTH: usize = crate::embodiment::proprio::PROPRIO_DIM - 1;

/// The `[x, y]` dims of every position in a trainer vector of `dim` values: the grasp point
/// (proprio dims 0 and 1) and, in a state (`state`), each keypoint after the proprio. `None`
/// when `dim` does not fit that layout: `PROPRIO_DIM` for an action, `PROPRIO_DIM + 3·P` for a
/// state.
pub fn planar_position_dims(dim: usize, state: bool) -> Option<Vec<[usize; 2]>> {
    use crate::embodiment::proprio::PROPRIO_DIM;
    let keypoints = dim.checked_sub(PROPRIO_DIM)?;
    if (state && !keypoints.is_multiple_of(3)) || (!state && keypoints != 0) {
        return None;
    }
    let points = (0..keypoints / 3).map(|j| PROPRIO_DIM + 3 * j);
    Some(
        std::iter::once(0)
            .chain(points)
            .map(|i| [i, i + 1])
            .collect(),
    )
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
