//! Dev: replay the mug robot expert's own recorded actions on the Panda and print, per seed,
//! the replay outcome and the first non-finger Panda link to touch the mug or the rack.
//! `cargo run --release --example dev_mug_replay -- 0 20`
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::{recorded_actions, replay_on_panda, replay_targets};
use xdiffusion::rollout::{PandaScene, run_robot_expert};
use xdiffusion::task;

fn main() {
    let a: Vec<u64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("seed range"))
        .collect();
    let t = task::by_name_or_file("mug-on-rack", std::env::var("SCENE").ok().as_deref())
        .expect("task and scene");
    let model = Arc::new(PandaModel::embedded());
    let mut ok = 0;
    for seed in a[0]..a[1] {
        let rec = run_robot_expert(t.as_ref(), model.clone(), seed);
        let out = replay_on_panda(t.as_ref(), model.clone(), &rec);
        ok += out.feasible as usize;
        let mut s = PandaScene::new(t.as_ref(), model.clone(), &rec.start);
        let mut first = None;
        for (k, target) in replay_targets(&recorded_actions(&rec), 0).enumerate() {
            s.act(target);
            if first.is_none() {
                for obj in ["mug", "rack"] {
                    for l in s.links_touching(s.inst.body(obj)) {
                        if !l.contains("finger") && first.is_none() {
                            first = Some((l, obj, k));
                        }
                    }
                }
            }
        }
        println!(
            "{seed:3} expert {} replay {} {:?} first touch {:?}",
            rec.success, out.feasible, out.failure, first
        );
    }
    println!("{ok}/{}", a[1] - a[0]);
}
