//! Dev: one bottle-upright human demo in the hand's own body, seen from the hand: per step the
//! bottle's centre of mass and axis in the palm frame (in-hand slip and roll), its tilt from
//! vertical, and the fingertips in the bottle frame (where the pinch holds it).
//! `cargo run --release --example dev_bottle_human -- <g> <seed> [every]`; prints one line per
//! `every` steps and `success true|false`. `<g> a..b` prints the success count over seeds a..b.
//! `KNOB=speed` (grasp, reach, style, observation) sets only that knob group to level g.
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use xdiffusion::data::FramePose;
use xdiffusion::embodiment::gap::{Gap, Knob};
use xdiffusion::rollout::run_human_expert;

fn pose(f: &FramePose) -> Isometry3<f64> {
    let [x, y, z, w] = f.rotation.map(f64::from);
    let t = f.translation.map(f64::from);
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let t =
        xdiffusion::task::by_name_or_file("bottle-upright", std::env::var("SCENE").ok().as_deref())
            .expect("task and scene");
    let g: f32 = a[1].parse().expect("gap");
    // KNOB=speed|grasp|reach|style|observation: only that knob group at level g.
    let gap = match std::env::var("KNOB") {
        Ok(k) => {
            let knob: Knob = serde_json::from_str(&format!("{k:?}")).expect("knob name");
            Gap::knob_level(knob, g)
        }
        Err(_) => Gap::level(g),
    }
    .expect("gap");
    // "a..b": only the success count over those seeds.
    if let Some((lo, hi)) = a[2].split_once("..") {
        let (lo, hi): (u64, u64) = (lo.parse().expect("seed"), hi.parse().expect("seed"));
        let fails: Vec<u64> = (lo..hi)
            .into_par_iter()
            .filter(|s| {
                !run_human_expert(t.as_ref(), &gap, *s)
                    .expect("hand")
                    .success
            })
            .collect();
        println!(
            "{}/{} (failed {fails:?})",
            hi - lo - fails.len() as u64,
            hi - lo
        );
        return;
    }
    let seed: u64 = a[2].parse().expect("seed");
    let every: usize = a.get(3).map_or(5, |s| s.parse().expect("every"));
    let r = run_human_expert(t.as_ref(), &gap, seed).expect("hand");
    for (k, fr) in r.frames.iter().enumerate().step_by(every) {
        let get = |n: &str| pose(fr.iter().find(|f| f.name == n).expect("body"));
        let palm = get("hand/palm");
        let b = get("bottle");
        let com = b * nalgebra::Point3::new(0.0, 0.0, 0.073);
        let in_palm = palm.inverse() * com;
        let axis_palm = palm.rotation.inverse() * (b.rotation * Vector3::z());
        let tilt = (b.rotation * Vector3::z())
            .z
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        // MANO order: wrist, then 4 per finger (thumb, index, middle, …), tips last.
        let tips: Vec<String> = [("t", 4), ("i", 8), ("m", 12)]
            .iter()
            .map(|(f, i)| {
                let q = r.body_keypoints[k][*i].map(f64::from);
                let p = b.inverse() * nalgebra::Point3::new(q[0], q[1], q[2]);
                format!("{f}[{:.0},{:.0},{:.0}]", p.x * 1e3, p.y * 1e3, p.z * 1e3)
            })
            .collect();
        println!(
            "t{:.1} w{:.0} com_palm[{:.0},{:.0},{:.0}] axis_palm[{:.2},{:.2},{:.2}] tilt{:.0} base_z{:.0} {}",
            k as f64 / 10.0,
            r.observations[k].proprio.width * 1e3,
            in_palm.x * 1e3,
            in_palm.y * 1e3,
            in_palm.z * 1e3,
            axis_palm.x,
            axis_palm.y,
            axis_palm.z,
            tilt,
            b.translation.z * 1e3,
            tips.join(" ")
        );
    }
    println!("success {}", r.success);
}
