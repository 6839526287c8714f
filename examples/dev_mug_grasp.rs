//! Dev: the mug robot expert's grasp, per seed: the TCP offset from the mug axis along the
//! jaw when the close starts, the stalled opening, the mug's tilt and its pose in the hand
//! after the lift, and whether the episode succeeds.
//! `cargo run --release --example dev_mug_grasp -- 0 100`
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::expert::Script;
use xdiffusion::rollout::{CONTROL_HZ, PandaScene, episode_rng};
use xdiffusion::task::{self, object_pose};

fn main() {
    let a: Vec<u64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("seed range"))
        .collect();
    // SCENE=<file>: an edited copy of scenes/mug-on-rack.toml.
    let t = task::by_name_or_file("mug-on-rack", std::env::var("SCENE").ok().as_deref())
        .expect("task and scene");
    let model = Arc::new(PandaModel::embedded());
    let mut ok = 0;
    for seed in a[0]..a[1] {
        let start = t.scene().draw_start(&mut episode_rng(seed, 0));
        let mut s = PandaScene::new(t.as_ref(), model.clone(), &start);
        let plan = t.robot_plan(&s.inst, &mut episode_rng(seed, 1));
        let script = Script::new(s.panda.tcp_pose(&s.sim), s.panda.width(&s.sim), &plan);
        let targets = script.targets(CONTROL_HZ);
        let max_steps = (t.scene().max_seconds * CONTROL_HZ) as usize;
        let mut line = String::new();
        let mut prev_seg = 0;
        let mut rel0 = None;
        let mut hits: Vec<(String, usize)> = Vec::new();
        for (k, (tcp, width)) in targets.into_iter().take(max_steps).enumerate() {
            if std::env::var("WAKE").is_ok() {
                let b = s.inst.body("mug");
                s.sim.world.bodies[b].wake_up(true);
                if std::env::var("WAKE").as_deref() == Ok("pos") {
                    let p = *s.sim.world.bodies[b].position();
                    s.sim.world.bodies[b].set_position(p, true);
                }
                if std::env::var("WAKE").as_deref() == Ok("finger") {
                    for fb in s.panda.finger_bodies() {
                        for &c in s.sim.world.bodies[fb].colliders().to_vec().iter() {
                            let l = *s.sim.world.colliders[c].position_wrt_parent().unwrap();
                            s.sim.world.colliders[c].set_position_wrt_parent(l);
                        }
                    }
                }
            }
            let asleep = s.sim.world.bodies[s.inst.body("mug")].is_sleeping();
            s.act(xdiffusion::embodiment::panda::CartesianTarget { tcp, width });
            let tt = (k + 1) as f64 / CONTROL_HZ;
            let seg = script.segment_at(tt);
            let mug = object_pose(&s.sim, &s.inst, "mug");
            let tcp_m = s.panda.tcp_pose(&s.sim);
            let rel = tcp_m.inverse() * mug;
            if std::env::var("TRACE").is_ok() && (2..=7).contains(&seg) {
                let fp = s.panda.finger_positions(&s.sim);
                let mt = mug.translation.vector;
                let tt2 = tcp_m.translation.vector;
                println!(
                    "t{tt:.1} asleep{asleep} seg{seg} cmd{:.1} w{:.1} f[{:.1},{:.1}] mug[{:.1},{:.1},{:.1}] tcp[{:.1},{:.1},{:.1}] touch{:?}",
                    width * 1e3,
                    s.panda.width(&s.sim) * 1e3,
                    fp[0] * 1e3,
                    fp[1] * 1e3,
                    mt.x * 1e3,
                    mt.y * 1e3,
                    mt.z * 1e3,
                    tt2.x * 1e3,
                    tt2.y * 1e3,
                    tt2.z * 1e3,
                    s.links_touching(s.inst.body("mug"))
                );
                if std::env::var("TRACE").as_deref() == Ok("2") {
                    closest(&s);
                }
                if std::env::var("TRACE").as_deref() == Ok("3") {
                    pairs(&s);
                }
            }
            for l in s.links_touching(s.inst.body("mug")) {
                if !l.contains("finger") && !hits.iter().any(|(n, _)| *n == l) {
                    hits.push((l, seg));
                }
            }
            if seg != prev_seg {
                // Segment boundaries: 3 = close starts, 5 = lift starts, 6 = carry.
                let tilt = (mug.rotation * nalgebra::Vector3::z())
                    .z
                    .acos()
                    .to_degrees();
                let jaw = tcp_m.rotation * nalgebra::Vector3::y();
                let off = (mug.translation.vector - tcp_m.translation.vector).dot(&jaw);
                let fp = s.panda.finger_positions(&s.sim);
                match seg {
                    3 => line += &format!(" close:off{:+.1}mm", off * 1e3),
                    5 => {
                        line += &format!(
                            " lift:w{:.1} f[{:.1},{:.1}] tilt{:.1} off{:+.1}",
                            s.panda.width(&s.sim) * 1e3,
                            fp[0] * 1e3,
                            fp[1] * 1e3,
                            tilt,
                            off * 1e3
                        );
                        rel0 = Some(rel);
                    }
                    6 | 8 | 10 => {
                        let r0: nalgebra::Isometry3<f64> = rel0.unwrap();
                        let d = (rel.translation.vector - r0.translation.vector) * 1e3;
                        let ang = (r0.rotation.inverse() * rel.rotation).angle().to_degrees();
                        line += &format!(
                            " s{seg}:d[{:+.1},{:+.1},{:+.1}]a{:.1} w{:.1}",
                            d.x,
                            d.y,
                            d.z,
                            ang,
                            s.panda.width(&s.sim) * 1e3
                        );
                    }
                    _ => {}
                }
                prev_seg = seg;
            }
        }
        let succ = t.success(&s.sim, &s.inst);
        ok += succ as usize;
        println!(
            "{seed:3} {} {line} hits{hits:?}",
            if succ { "ok  " } else { "FAIL" }
        );
    }
    println!("{ok}/{}", a[1] - a[0]);
}

/// rapier's own active contacts of the mug: the other body's name and the deepest point.
fn pairs(s: &PandaScene) {
    let w = &s.sim.world;
    let mug = s.inst.body("mug");
    let named = s.named_bodies();
    for &mc in w.bodies[mug].colliders() {
        for pair in w.narrow_phase.contact_pairs_with(mc) {
            let imp = pair.total_impulse().length();
            if imp < 1e-6 {
                continue;
            }
            let other = if pair.collider1 == mc {
                pair.collider2
            } else {
                pair.collider1
            };
            let ob = w.colliders[other].parent();
            let name = named
                .iter()
                .find(|(_, h)| Some(*h) == ob)
                .map_or("table?".to_string(), |(n, _)| n.clone());
            let depth = pair
                .manifolds()
                .iter()
                .flat_map(|m| m.points.iter().map(|p| p.dist))
                .fold(f32::INFINITY, f32::min);
            for m in pair.manifolds() {
                for sc in &m.data.solver_contacts {
                    println!(
                        "     solver contact dist {:.2}mm at [{:.1},{:.1},{:.1}] n [{:.2},{:.2},{:.2}] pts {} local n1 [{:.2},{:.2},{:.2}]",
                        sc.dist * 1e3,
                        sc.anchor1.x * 1e3,
                        sc.anchor1.y * 1e3,
                        sc.anchor1.z * 1e3,
                        m.data.normal.x,
                        m.data.normal.y,
                        m.data.normal.z,
                        m.points.len(),
                        m.local_n1.x,
                        m.local_n1.y,
                        m.local_n1.z
                    );
                }
            }
            println!(
                "   pair mugcol{mc:?} with {name} {other:?} body {ob:?} dist {:.2}mm impulse {imp:.5}",
                depth * 1e3
            );
        }
    }
}

/// The nearest pairs between each finger's colliders and the mug's, from the live shapes.
fn closest(s: &PandaScene) {
    use rapier3d::parry::query;
    let w = &s.sim.world;
    let mug = s.inst.body("mug");
    for (fi, fb) in s.panda.finger_bodies().iter().enumerate() {
        let fpos = *w.bodies[*fb].position();
        for (ci, &fc) in w.bodies[*fb].colliders().iter().enumerate() {
            let fc = &w.colliders[fc];
            let mut best = (f32::INFINITY, 0usize);
            for (mi, &mc) in w.bodies[mug].colliders().iter().enumerate() {
                let mc = &w.colliders[mc];
                let d = query::contact(fc.position(), fc.shape(), mc.position(), mc.shape(), 1.0)
                    .ok()
                    .flatten()
                    .map_or(f32::INFINITY, |c| c.dist);
                if d < best.0 {
                    best = (d, mi);
                }
            }
            let c = fc.position().translation;
            println!(
                "   finger{fi} col{ci} at[{:.1},{:.1},{:.1}] body[{:.1},{:.1},{:.1}] nearest mug col{} {:.2}mm groups {:?}",
                c.x * 1e3,
                c.y * 1e3,
                c.z * 1e3,
                fpos.translation.x * 1e3,
                fpos.translation.y * 1e3,
                fpos.translation.z * 1e3,
                best.1,
                best.0 * 1e3,
                fc.collision_groups()
            );
        }
    }
}
