//! Replay the mug robot expert's own recorded actions on the Panda and print, per seed, the
//! replay outcome and the first non-finger Panda link to touch the mug or the rack.
//!
//! `cargo run --release -p xdiffusion-tools -- mug-replay --seeds 0..20`
//! `cargo run --release -p xdiffusion-tools -- mug-replay --seeds 0..20 --scene /tmp/mug.toml`

use anyhow::Result;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::{recorded_actions, replay_on_panda, replay_targets};
use xdiffusion::rollout::{PandaScene, run_robot_expert};
use xdiffusion::task;

#[derive(clap::Args)]
pub struct Args {
    /// Seeds `A..B`, or `N` for `0..N`.
    #[arg(long, default_value = "0..20", value_parser = crate::seed_range)]
    seeds: Range<u64>,
    /// An edited copy of scenes/mug-on-rack.toml.
    #[arg(long)]
    scene: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let t = task::by_name_or_file("mug-on-rack", a.scene.as_ref().and_then(|p| p.to_str()))?;
    let model = Arc::new(PandaModel::embedded());
    let mut ok = 0;
    for seed in a.seeds.clone() {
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
    println!("{ok}/{}", a.seeds.end - a.seeds.start);
    Ok(())
}
