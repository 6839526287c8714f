//! Recordings → datasets: what a 10 Hz episode stores besides its state and action — the raw
//! sim state (every body's pose, for replay and visualisation) and the primitives to draw.

use crate::data::{Episode, EpisodeMeta, FramePose, Primitive, Shape, Step};
use crate::rollout::Recording;
use crate::sim::Sim;
use rapier3d::prelude::*;

/// Bodies worth recording, by name.
pub type NamedBodies = Vec<(String, RigidBodyHandle)>;

/// Every named body's world pose.
pub fn frames(sim: &Sim, bodies: &NamedBodies) -> Vec<FramePose> {
    bodies
        .iter()
        .map(|(name, h)| {
            let p = sim.world.bodies[*h].position();
            FramePose {
                name: name.clone(),
                parent: "world".into(),
                translation: p.translation.to_array(),
                rotation: p.rotation.to_array(),
            }
        })
        .collect()
}

/// Draw primitives for every collider of the named bodies, in each body's frame. Convex hulls
/// are drawn as [`convex_stand_in`]s.
pub fn primitives(
    sim: &Sim,
    bodies: &NamedBodies,
    color: impl Fn(&str) -> [f32; 4],
) -> Vec<Primitive> {
    let mut out = Vec::new();
    for (name, h) in bodies {
        for (k, c) in sim.world.bodies[*h].colliders().iter().enumerate() {
            let col = &sim.world.colliders[*c];
            let Some(local) = col.position_wrt_parent() else {
                continue;
            };
            let (shape, fix) = match col.shape().as_typed_shape() {
                TypedShape::Cuboid(b) => (
                    Shape::Box {
                        half_extents: b.half_extents.to_array(),
                    },
                    None,
                ),
                TypedShape::Ball(b) => (Shape::Sphere { radius: b.radius }, None),
                TypedShape::Capsule(c) => {
                    // Foxglove capsules run along z: rotate the segment direction onto z.
                    let d = c.segment.b - c.segment.a;
                    let mid = (c.segment.a + c.segment.b) * 0.5;
                    let rot = Rotation::from_rotation_arc(Vector::Z, d.normalize_or(Vector::Z));
                    (
                        Shape::Capsule {
                            radius: c.radius,
                            half_height: d.length() * 0.5,
                        },
                        Some(Pose::from_parts(mid, rot)),
                    )
                }
                TypedShape::Cylinder(c) => (
                    Shape::Cylinder {
                        radius: c.radius,
                        half_height: c.half_height,
                    },
                    // rapier's cylinder runs along y.
                    Some(Pose::from_rotation(Rotation::from_rotation_x(
                        std::f32::consts::FRAC_PI_2,
                    ))),
                ),
                TypedShape::ConvexPolyhedron(hull) => {
                    let (shape, centre) = convex_stand_in(hull.points());
                    (shape, Some(Pose::from_translation(centre)))
                }
                _ => continue,
            };
            let p = match fix {
                Some(f) => *local * f,
                None => *local,
            };
            out.push(Primitive {
                name: format!("{name}/{k}"),
                frame: name.clone(),
                translation: p.translation.to_array(),
                rotation: p.rotation.to_array(),
                shape,
                color: color(name),
            });
        }
    }
    out
}

/// A drawable stand-in for a convex hull (Foxglove's well-known primitives have no hull), and
/// its centre in the collider's frame.
///
/// A right prism about local z (the scene files' `prism` shapes: the bottle's and the mug's
/// bodies, the mug's base) becomes a cylinder of the same height and cross-section area, so
/// that it looks as big as it weighs; any other hull becomes its bounding box.
pub fn convex_stand_in(points: &[Vector]) -> (Shape, Vector) {
    let (mut lo, mut hi) = (
        Vector::splat(f32::INFINITY),
        Vector::splat(f32::NEG_INFINITY),
    );
    for p in points {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let centre = (lo + hi) * 0.5;
    let half = (hi - lo) * 0.5;
    let radial = |p: &Vector| (p.x - centre.x).hypot(p.y - centre.y);
    let r = points.first().map(radial).unwrap_or(0.0);
    let on_two_levels = points
        .iter()
        .all(|p| (p.z - lo.z).abs() < 1e-6 || (p.z - hi.z).abs() < 1e-6);
    let round = points
        .iter()
        .all(|p| (radial(p) - r).abs() <= 1e-4 * r.max(1e-3));
    let sides = points.len() / 2;
    if on_two_levels && round && sides >= 3 && points.len().is_multiple_of(2) {
        // Area of a regular n-gon of circumradius r, as a circle's.
        let n = sides as f32;
        let area = 0.5 * n * r * r * (2.0 * std::f32::consts::PI / n).sin();
        let shape = Shape::Cylinder {
            radius: (area / std::f32::consts::PI).sqrt(),
            half_height: half.z,
        };
        (shape, centre)
    } else {
        let shape = Shape::Box {
            half_extents: half.to_array(),
        };
        (shape, centre)
    }
}

impl Recording {
    /// The dataset episode: step t holds the state at t and the action = the proprio at t+1.
    pub fn to_episode(&self, gap_level: f32, gap: serde_json::Value) -> Episode {
        let mut meta = EpisodeMeta::new(self.task.clone(), self.embodiment, gap_level, self.seed);
        meta.gap = gap;
        meta.success = self.success;
        meta.extra.insert(
            "start".into(),
            serde_json::to_value(&self.start).expect("start state serializes"),
        );
        let dt_ns = (1e9 / crate::rollout::CONTROL_HZ) as u64;
        let human = self.embodiment == crate::data::Embodiment::Human;
        let steps = self
            .observations
            .windows(2)
            .enumerate()
            .map(|(t, w)| Step {
                t_ns: t as u64 * dt_ns,
                proprio: w[0].proprio.to_vec(),
                keypoints: w[0].keypoints.clone(),
                action: w[1].proprio.to_vec(),
                frames: self.frames.get(t).cloned().unwrap_or_default(),
                hand_keypoints: human.then(|| self.body_keypoints[t].clone()),
            })
            .collect();
        Episode {
            meta,
            steps,
            scene: self.scene.clone(),
        }
    }
}
