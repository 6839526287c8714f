//! From recordings to the diffusion trainer's inputs: states, actions and embodiment tags.

use crate::data::Embodiment;
use crate::diffusion::window::EpisodeData;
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
