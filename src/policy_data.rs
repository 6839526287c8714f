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
