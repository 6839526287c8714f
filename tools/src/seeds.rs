//! Human demos of one task at one gap, per seed: success in the hand's own body and, with
//! `--replay`, robot feasibility and its failure causes; `--trace SEED` follows one seed's
//! replay step by step, or with `--own` the demo itself as recorded.
//!
//! `cargo run --release -p xdiffusion-tools -- seeds serve-egg --gap 1 --seeds 0..30 --replay`
//! `cargo run --release -p xdiffusion-tools -- seeds mug-on-rack --gap 0.5 --knob grasp --seeds 0..30`
//! `cargo run --release -p xdiffusion-tools -- seeds serve-egg --gap 0 --trace 0`
//! `cargo run --release -p xdiffusion-tools -- seeds bottle-upright --gap 1 --trace 3 --own`
//!
//! The gap is `--gap-file`, else the knob group `--knob` at level `--gap`, else every knob at
//! `--gap`; `--set KEY=VALUE` then changes single fields of it (dotted paths into the gap's
//! TOML form, e.g. `--set grasp.side_share=1`, `--set grasp.wrist_offset_deg=180`).

use anyhow::{Context, Result};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;
use xdiffusion::embodiment::gap::{Gap, Knob};
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::replay::{ReplayOutcome, recorded_actions, replay_on_panda, replay_targets};
use xdiffusion::rollout::{PandaScene, Recording, run_human_expert, run_robot_expert};
use xdiffusion::task::{self, Task};

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum KnobArg {
    Speed,
    Grasp,
    Reach,
    Style,
    Observation,
}

impl From<KnobArg> for Knob {
    fn from(k: KnobArg) -> Knob {
        match k {
            KnobArg::Speed => Knob::Speed,
            KnobArg::Grasp => Knob::Grasp,
            KnobArg::Reach => Knob::Reach,
            KnobArg::Style => Knob::Style,
            KnobArg::Observation => Knob::Observation,
        }
    }
}

/// The gap of a run: `--gap-file`, `--knob` at `--gap`, or `--gap`; then the `--set`s.
#[derive(clap::Args)]
pub struct GapArgs {
    /// Embodiment-gap level g in [0, 1].
    #[arg(long, default_value_t = 0.0)]
    pub gap: f32,
    /// Only this knob group at level --gap, every other at 0 (`Gap::knob_level`).
    #[arg(long, value_enum, conflicts_with = "gap_file")]
    pub knob: Option<KnobArg>,
    /// A gap TOML (`Gap::load`) instead of a level; --gap then only labels the run.
    #[arg(long)]
    pub gap_file: Option<PathBuf>,
    /// Override one field of the gap: KEY is a dotted path into its TOML form (e.g.
    /// `grasp.side_share`), VALUE is JSON or a bare string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

impl GapArgs {
    pub fn build(&self) -> Result<Gap> {
        let base = match (&self.gap_file, self.knob) {
            (Some(f), _) => Gap::load(f).with_context(|| format!("--gap-file {}", f.display()))?,
            (None, Some(k)) => Gap::knob_level(k.into(), self.gap)?,
            (None, None) => Gap::level(self.gap)?,
        };
        Ok(xdiffusion::overrides::apply(&base, &self.sets)?)
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Task name.
    task: String,
    #[command(flatten)]
    gap: GapArgs,
    /// Seeds `A..B`, or `N` for `0..N`.
    #[arg(long, default_value = "0..20", value_parser = crate::seed_range)]
    seeds: Range<u64>,
    /// Replay every human demo on the Panda: feasibility, and each failure with its outcome.
    #[arg(long)]
    replay: bool,
    /// For each failed seed, the first and third keypoints at the end and how far the first
    /// moved in the last step.
    #[arg(long)]
    why: bool,
    /// Instead: replay this seed's demo on the Panda and print every 10 Hz step (the action's
    /// width, the gripper command, the Panda's width, the TCP and the first object).
    #[arg(long, value_name = "SEED")]
    trace: Option<u64>,
    /// With --trace: the robot expert's demo instead of the human's.
    #[arg(long, requires = "trace")]
    robot: bool,
    /// With --trace: print the demo as recorded in its own body instead of replaying it.
    #[arg(long, requires = "trace")]
    own: bool,
    /// An edited copy of the task's scene file.
    #[arg(long)]
    scene: Option<PathBuf>,
}

struct SeedRun {
    seed: u64,
    success: bool,
    why: Option<String>,
    replay: Option<ReplayOutcome>,
}

/// The first object keypoint at the end, the third (the goal's first, on the pick tasks) when
/// the scene has one, their horizontal distance, and how far the first moved in the last step
/// in x and z (as the tool has always printed it: a roll along y does not count).
fn why(r: &Recording) -> String {
    let n = r.observations.len();
    let (Some(o), Some(p)) = (
        r.observations.last(),
        r.observations.get(n.saturating_sub(2)),
    ) else {
        return "no observation".into();
    };
    let (Some(k0), Some(p0)) = (o.keypoints.first(), p.keypoints.first()) else {
        return "no keypoint".into();
    };
    let moved = ((k0[0] - p0[0]).powi(2) + (k0[2] - p0[2]).powi(2)).sqrt();
    match o.keypoints.get(2) {
        Some(k2) => format!(
            "kp0 {k0:?} kp2 {k2:?} d {:.3} moved-last-step {moved:.4}",
            ((k0[0] - k2[0]).powi(2) + (k0[1] - k2[1]).powi(2)).sqrt()
        ),
        None => format!("kp0 {k0:?} moved-last-step {moved:.4}"),
    }
}

fn trace(t: &dyn Task, model: Arc<PandaModel>, r: &Recording) {
    let obj = t.scene().objects[0].name.clone();
    let mut scene = PandaScene::new(t, model, &r.start);
    let actions = recorded_actions(r);
    for (i, (action, target)) in actions.iter().zip(replay_targets(&actions, 0)).enumerate() {
        let f = scene.act(target);
        let tcp = scene.panda.tcp_pose(&scene.sim).translation.vector;
        let e = task::object_pose(&scene.sim, &scene.inst, &obj)
            .translation
            .vector;
        let a = action.position();
        println!(
            "{i:3} a.w {:.4} cmd {:.4} panda.w {:.4} a.z {:.3} tcp {:.3} {:.3} {:.3} {obj} {:.3} {:.3} {:.3} unr {} lim {}",
            action.width,
            target.width,
            scene.panda.width(&scene.sim),
            a.z,
            tcp.x,
            tcp.y,
            tcp.z,
            e.x,
            e.y,
            e.z,
            f.unreachable as u8,
            f.velocity_limited as u8
        );
    }
    println!("success {}", t.success(&scene.sim, &scene.inst));
}

fn trace_own(r: &Recording) {
    for (i, o) in r.observations.iter().enumerate() {
        let p = &o.proprio;
        let k: Vec<String> = o
            .keypoints
            .iter()
            .map(|k| format!("{:.3} {:.3} {:.3}", k[0], k[1], k[2]))
            .collect();
        // The approach axis (grasp z) in the world: how far the hand has turned.
        let z = p.rotation() * nalgebra::Vector3::z();
        println!(
            "{i:3} pos {:.3} {:.3} {:.3} w {:.4} kp {} | approach {:.3} {:.3} {:.3}",
            p.pos[0],
            p.pos[1],
            p.pos[2],
            p.width,
            k.join(" | "),
            z.x,
            z.y,
            z.z
        );
    }
    println!("success {}", r.success);
}

pub fn run(a: Args) -> Result<()> {
    let t = task::by_name_or_file(&a.task, a.scene.as_ref().and_then(|p| p.to_str()))?;
    let gap = a.gap.build()?;
    let model = Arc::new(PandaModel::embedded());
    if let Some(seed) = a.trace {
        let r = if a.robot {
            run_robot_expert(t.as_ref(), model.clone(), seed)
        } else {
            run_human_expert(t.as_ref(), &gap, seed)?
        };
        if a.own {
            trace_own(&r);
        } else {
            trace(t.as_ref(), model, &r);
        }
        return Ok(());
    }
    let runs: Vec<SeedRun> = a
        .seeds
        .clone()
        .into_par_iter()
        .map(|seed| -> Result<SeedRun> {
            let r = run_human_expert(t.as_ref(), &gap, seed)?;
            Ok(SeedRun {
                seed,
                success: r.success,
                why: (a.why && !r.success).then(|| why(&r)),
                replay: a
                    .replay
                    .then(|| replay_on_panda(t.as_ref(), model.clone(), &r)),
            })
        })
        .collect::<Result<_>>()?;
    let n = runs.len();
    let (mut ok, mut feas) = (0, 0);
    let mut fails = vec![];
    let mut reasons = BTreeMap::new();
    for r in &runs {
        let s = r.seed;
        ok += r.success as usize;
        if !r.success {
            fails.push(s);
        }
        if let Some(w) = &r.why {
            println!("seed {s}: {w}");
        }
        if let Some(o) = &r.replay {
            feas += o.feasible as usize;
            if let Some(f) = o.failure {
                *reasons.entry(f.to_string()).or_insert(0) += 1;
                println!("seed {s}: {f} {o:?}");
            }
        }
    }
    let label = match (&a.gap.gap_file, a.gap.knob) {
        (Some(f), _) => format!("{} (g={})", f.display(), a.gap.gap),
        (None, Some(k)) => format!("{:?}@{}", Knob::from(k), a.gap.gap),
        (None, None) => format!("g={}", a.gap.gap),
    };
    let sets = if a.gap.sets.is_empty() {
        String::new()
    } else {
        format!(" [{}]", a.gap.sets.join(", "))
    };
    let feasible = if a.replay {
        format!(", feasible {feas}/{n} {reasons:?}")
    } else {
        String::new()
    };
    println!(
        "{label}{sets} seeds {:?}: human {ok}/{n} (failed seeds {fails:?}){feasible}",
        a.seeds
    );
    Ok(())
}
