//! Contact queries shared by success tests and scene checks: which bodies touch, and how deep
//! two colliders overlap.
//!
//! They ask parry about the colliders' current shapes and poses instead of reading rapier's
//! narrow phase, because the narrow phase keeps no contact points between two sleeping bodies:
//! an egg asleep on an asleep plate would look as if it floated.

use crate::sim::{Sim, groups};
use rapier3d::parry::query;
use rapier3d::prelude::*;

/// Shapes closer than this count as touching (m): resting contact settles a fraction of a
/// millimetre apart or inside.
const TOUCH: f32 = 0.002;

/// World pose of a collider from its body's pose: a body moved by `set_position` carries its
/// colliders only at the next step, and a test that moves one must not read stale shapes.
fn pose(sim: &Sim, c: &Collider) -> Pose {
    match (c.parent(), c.position_wrt_parent()) {
        (Some(b), Some(local)) => *sim.world.bodies[b].position() * *local,
        _ => *c.position(),
    }
}

/// Signed distance (m; < 0 when overlapping) between two colliders, if below `reach`.
fn gap(sim: &Sim, a: &Collider, b: &Collider, reach: f32) -> Option<f32> {
    query::contact(&pose(sim, a), a.shape(), &pose(sim, b), b.shape(), reach)
        .ok()
        .flatten()
        .map(|c| c.dist)
}

/// Whether any collider of body `a` is within touching distance of a collider accepted by
/// `other` (colliders of `a` itself are never asked).
fn touches_where(sim: &Sim, a: RigidBodyHandle, mut other: impl FnMut(&Collider) -> bool) -> bool {
    let w = &sim.world;
    w.bodies[a].colliders().iter().any(|&ca| {
        let ca = &w.colliders[ca];
        w.colliders.iter().any(|(_, cb)| {
            cb.parent() != Some(a)
                && ca.collision_groups().test(cb.collision_groups())
                && other(cb)
                && gap(sim, ca, cb, TOUCH).is_some()
        })
    })
}

/// Whether bodies `a` and `b` touch.
pub fn touching(sim: &Sim, a: RigidBodyHandle, b: RigidBodyHandle) -> bool {
    touches_where(sim, a, |c| c.parent() == Some(b))
}

/// Whether body `a` rests on `b` alone: it touches `b` and nothing else (no table, no finger).
pub fn resting_only_on(sim: &Sim, a: RigidBodyHandle, b: RigidBodyHandle) -> bool {
    touching(sim, a, b) && !touches_where(sim, a, |c| c.parent() != Some(b))
}

/// Whether body `a` touches the table (or the floor).
pub fn touching_table(sim: &Sim, a: RigidBodyHandle) -> bool {
    touches_where(sim, a, |c| {
        c.collision_groups().memberships == groups::TABLE
    })
}

/// The deepest overlap (m, ≥ 0) of a collider of `bodies` with any collider of another body
/// that it can collide with, and that pair. The check that a start state puts no object inside
/// another, inside the table, or inside the robot.
pub fn deepest_penetration(
    sim: &Sim,
    bodies: &[RigidBodyHandle],
) -> (f32, Option<(ColliderHandle, ColliderHandle)>) {
    let w = &sim.world;
    let mut worst = (0.0f32, None);
    for &b in bodies {
        for &ha in w.bodies[b].colliders() {
            let ca = &w.colliders[ha];
            for (hb, cb) in w.colliders.iter() {
                if cb.parent() == Some(b) || !ca.collision_groups().test(cb.collision_groups()) {
                    continue;
                }
                if let Some(d) = gap(sim, ca, cb, 0.0).filter(|d| -d > worst.0) {
                    worst = (-d, Some((ha, hb)));
                }
            }
        }
    }
    worst
}
