//! Dev: one human demo of mug-on-rack or bottle-upright, step by step: the grasp point, the
//! retargeted width and the task keypoints, to see where a demo fails in the hand's own body.
//! `cargo run --release --example dev_mug_human -- mug-on-rack 0.0 3 [every]`
//! `cargo run --release --example dev_mug_human -- mug-on-rack 1.0 0..20` (counts, in parallel)
//!
//! `SCENE=<file>`: an edited copy of the task's scene file. `KNOB=speed|grasp|reach|style|
//! observation`: only that knob group at level g (`Gap::knob_level`), to isolate which mismatch
//! fails a seed; `GAP=<file>`: a gap TOML (`Gap::load`), g then only labels the run. Counts list the failed seeds with the demo's draws: `s` side grasp, `t` wrist
//! half-turned (mug-on-rack's variant streams).
use rayon::prelude::*;
use xdiffusion::embodiment::gap::{Gap, Knob};
use xdiffusion::expert::human::takes_variant;
use xdiffusion::rollout::{episode_rng, run_human_expert};

fn gap_for(g: f32) -> Gap {
    if let Ok(file) = std::env::var("GAP") {
        return Gap::load(file).expect("gap file");
    }
    let knob = match std::env::var("KNOB").ok().as_deref() {
        None | Some("") | Some("all") => return Gap::level(g).expect("gap"),
        Some("speed") => Knob::Speed,
        Some("grasp") => Knob::Grasp,
        Some("reach") => Knob::Reach,
        Some("style") => Knob::Style,
        Some("observation") => Knob::Observation,
        Some(k) => panic!("KNOB={k}: not a knob group"),
    };
    Gap::knob_level(knob, g).expect("gap")
}

/// The variant draws of a seed, replayed from the same stream as `human_variant`.
fn draws(gap: &Gap, seed: u64) -> String {
    use rand::Rng;
    let mut rng = episode_rng(seed, 2);
    let side = takes_variant(gap, &mut rng);
    // Mug-on-rack half-turns only its top-down pinch.
    let turn =
        !side && rng.random_bool((gap.grasp.wrist_offset_deg as f64 / 180.0).clamp(0.0, 1.0));
    format!(
        "{seed}{}{}",
        if side { "s" } else { "" },
        if turn { "t" } else { "" }
    )
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let t = xdiffusion::task::by_name_or_file(&a[1], std::env::var("SCENE").ok().as_deref())
        .expect("task and scene");
    let g: f32 = a[2].parse().expect("gap");
    let gap = gap_for(g);
    // "a..b": only the success count over those seeds.
    if let Some((lo, hi)) = a[3].split_once("..") {
        let (lo, hi): (u64, u64) = (lo.parse().expect("seed"), hi.parse().expect("seed"));
        let fails: Vec<String> = (lo..hi)
            .into_par_iter()
            .filter(|s| {
                !run_human_expert(t.as_ref(), &gap, *s)
                    .expect("hand")
                    .success
            })
            .map(|s| draws(&gap, s))
            .collect();
        let all: String = (lo..hi)
            .map(|s| draws(&gap, s))
            .filter(|d| d.ends_with('s') || d.ends_with('t'))
            .collect::<Vec<_>>()
            .join(" ");
        println!(
            "{}/{} (failed {fails:?}; variants drawn: {all})",
            hi - lo - fails.len() as u64,
            hi - lo
        );
        return;
    }
    let seed: u64 = a[3].parse().expect("seed");
    let every: usize = a.get(4).map_or(5, |s| s.parse().expect("every"));
    println!("draws {}", draws(&gap, seed));
    let r = run_human_expert(t.as_ref(), &gap, seed).expect("hand");
    for (k, o) in r.observations.iter().enumerate().step_by(every) {
        let p = o.proprio.position();
        let kp: Vec<String> = o
            .keypoints
            .iter()
            .map(|q| format!("[{:.0},{:.0},{:.0}]", q[0] * 1e3, q[1] * 1e3, q[2] * 1e3))
            .collect();
        println!(
            "t{:.1} grasp[{:.0},{:.0},{:.0}] w{:.1} kp {}",
            k as f64 / 10.0,
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            o.proprio.width * 1e3,
            kp.join(" ")
        );
    }
    println!("success {}", r.success);
}
