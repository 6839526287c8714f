//! What an object touches: the "supported by what, and released?" part of success tests.
//!
//! Contacts are read from rapier's narrow phase after the last step, so they are exactly the
//! contacts the solver used, not a separate geometric guess. Manifolds also carry speculative
//! points up to a centimetre or two apart; only points closer than [`TOUCH_DISTANCE`] count.

use super::SceneInstance;
use crate::sim::Sim;
use rapier3d::prelude::*;

/// Largest gap (m) at which two colliders count as touching: the contact softness lets
/// resting contacts sit a fraction of a millimetre apart, never this far.
pub const TOUCH_DISTANCE: f32 = 0.002;

/// Whether object `name` has an active contact with a collider accepted by `other`.
pub fn touches(
    sim: &Sim,
    inst: &SceneInstance,
    name: &str,
    other: impl FnMut(&Collider) -> bool,
) -> bool {
    body_touches(sim, inst.body(name), other)
}

/// Whether rigid body `body` has an active contact with a collider accepted by `other`.
pub fn body_touches(
    sim: &Sim,
    body: RigidBodyHandle,
    mut other: impl FnMut(&Collider) -> bool,
) -> bool {
    let w = &sim.world;
    w.bodies[body].colliders().iter().any(|&c| {
        w.narrow_phase.contact_pairs_with(c).any(|pair| {
            let o = if pair.collider1 == c {
                pair.collider2
            } else {
                pair.collider1
            };
            let close = pair
                .manifolds()
                .iter()
                .any(|m| m.points.iter().any(|p| p.dist < TOUCH_DISTANCE));
            close && w.colliders.get(o).is_some_and(&mut other)
        })
    })
}

/// Whether object `name` touches any collider whose membership includes `group`
/// (e.g. [`crate::sim::groups::ROBOT`] or [`crate::sim::groups::TABLE`]).
pub fn touches_group(sim: &Sim, inst: &SceneInstance, name: &str, group: Group) -> bool {
    touches(sim, inst, name, |c| {
        c.collision_groups().memberships.intersects(group)
    })
}

/// Whether object `name` touches object `other`.
pub fn touches_object(sim: &Sim, inst: &SceneInstance, name: &str, other: &str) -> bool {
    let body = inst.body(other);
    touches(sim, inst, name, |c| c.parent() == Some(body))
}

/// Whether object `name` is held or touched by either body's hand or arm.
pub fn touches_embodiment(sim: &Sim, inst: &SceneInstance, name: &str) -> bool {
    use crate::sim::groups::{HAND, ROBOT, ROBOT_BASE};
    touches_group(sim, inst, name, ROBOT | ROBOT_BASE | HAND)
}
