//! The Foxglove scene draws every collider: convex hulls (the bottle's and the mug's prism
//! bodies) used to be skipped, so neither object showed in a recorded episode.

use xdiffusion::data::episode::Shape;
use xdiffusion::record::{NamedBodies, convex_stand_in, primitives};
use xdiffusion::rollout::episode_rng;
use xdiffusion::sim::{Sim, SimConfig};
use xdiffusion::task::{self, scene};

/// The scene's primitives for every object of `task`, with each object's collider count.
fn scene_primitives(name: &str) -> (Vec<xdiffusion::data::Primitive>, Vec<(String, usize)>) {
    let t = task::by_name(name).unwrap();
    let start = t.scene().draw_start(&mut episode_rng(0, 0));
    let mut sim = Sim::new(SimConfig::default());
    let inst = scene::build(t.scene(), &start, &mut sim);
    let named: NamedBodies = inst.objects.iter().map(|(n, h)| (n.clone(), *h)).collect();
    let counts = named
        .iter()
        .map(|(n, h)| (n.clone(), sim.world.bodies[*h].colliders().len()))
        .collect();
    (primitives(&sim, &named, |_| [1.0; 4]), counts)
}

#[test]
fn bottle_and_mug_prisms_are_drawn_as_cylinders_of_their_size() {
    for (task, object, apothem, sides, half_height, z) in [
        ("bottle-upright", "bottle", 0.026f32, 8u32, 0.06f32, 0.06f32),
        ("mug-on-rack", "mug", 0.028, 8, 0.003, 0.003),
    ] {
        let (prims, counts) = scene_primitives(task);
        for (name, n) in &counts {
            let drawn = prims.iter().filter(|p| &p.frame == name).count();
            assert_eq!(drawn, *n, "{task}: {name} has {n} colliders, {drawn} drawn");
        }
        // Shape 0 of both objects is the prism (scene files).
        let p = prims
            .iter()
            .find(|p| p.name == format!("{object}/0"))
            .unwrap_or_else(|| panic!("{task}: no primitive for {object}/0"));
        let Shape::Cylinder {
            radius,
            half_height: h,
        } = p.shape
        else {
            panic!("{task}: {object}/0 drawn as {:?}", p.shape);
        };
        // Between the inscribed and the circumscribed circle of the polygon.
        let circum = apothem / (std::f32::consts::PI / sides as f32).cos();
        assert!(
            radius > apothem && radius < circum,
            "{task}: radius {radius} not in ({apothem}, {circum})"
        );
        assert!((h - half_height).abs() < 1e-5, "{task}: half height {h}");
        assert!(
            (p.translation[2] - z).abs() < 1e-5 && p.translation[0].abs() < 1e-5,
            "{task}: centre {:?}",
            p.translation
        );
    }
}

#[test]
fn a_hull_that_is_not_a_prism_is_drawn_as_its_bounding_box() {
    use rapier3d::prelude::Vector;
    let tetra = [
        Vector::new(0.0, 0.0, 0.0),
        Vector::new(0.2, 0.0, 0.0),
        Vector::new(0.0, 0.1, 0.0),
        Vector::new(0.0, 0.0, 0.4),
    ];
    let (shape, centre) = convex_stand_in(&tetra);
    assert_eq!(
        shape,
        Shape::Box {
            half_extents: [0.1, 0.05, 0.2]
        }
    );
    assert_eq!(centre.to_array(), [0.1, 0.05, 0.2]);
}
