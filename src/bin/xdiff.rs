//! `xdiff`: the command-line face of xdiffusion. It only parses arguments and calls the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use xdiffusion::data::{DatasetSummary, Embodiment, read_dataset, write_dataset};
use xdiffusion::embodiment::panda::{IkError, N_JOINTS, PandaModel};
use xdiffusion::expert::pick::{PickConfig, run_pick};
use xdiffusion::fsutil::TempDir;
use xdiffusion::generate::{GenerateConfig, generate};
use xdiffusion::limits::{MAX_DRAWS, MAX_EPISODES, MAX_ROLLOUTS};
use xdiffusion::replay::{ReplayOutcome, replay_episode};
use xdiffusion::task;

#[derive(Parser)]
#[command(
    name = "xdiff",
    version,
    about = "Cross-embodiment robot learning testbed (X-Diffusion on a simulated Franka Panda)"
)]
struct Cli {
    /// Master seed. Results depend on it and on nothing else (not on threads or wall time).
    #[arg(long, global = true, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores). Changes speed, never results.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check the Panda model: forward and inverse kinematics, limits.
    #[command(subcommand)]
    Robot(RobotCommand),
    /// Generate expert demonstrations of a task as one MCAP dataset.
    Generate {
        #[arg(long, value_parser = task_names())]
        task: String,
        #[arg(long, value_enum)]
        embodiment: Embodiment,
        /// Embodiment-gap level g in [0, 1] (human demos).
        #[arg(long, default_value_t = 0.0)]
        gap: f32,
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Replay human demos on the Panda and store the robot-feasible label.
        #[arg(long)]
        replay: bool,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Summarise a dataset: episodes, success, robot-feasible share, k* if stored.
    Inspect {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Replay the human demos of a dataset on the Panda; store feasibility in the file.
    Replay {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Train one method on freshly generated demos (or given datasets) and save it to --out.
    Train(TrainArgs),
    /// Train the X-Diffusion classifier and print the k* distribution of the human demos.
    Kstar(KstarArgs),
    /// Roll a trained method out on the Panda: success rate with a Wilson 95% interval.
    Eval {
        /// A directory written by `xdiff train`.
        dir: PathBuf,
        #[arg(long, default_value_t = 100)]
        rollouts: usize,
        /// First test seed (test seeds start at 100000; training seeds stay below).
        #[arg(long, default_value_t = xdiffusion::eval::FIRST_TEST_SEED)]
        first_seed: u64,
        /// Also write every rollout to this MCAP file, as a dataset (same channels: Foxglove,
        /// `inspect` and `export` read it).
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Write datasets in another tool's format.
    #[cfg(feature = "lerobot")]
    #[command(subcommand)]
    Export(ExportCommand),
    /// Run the scripted Panda pick-and-place of a 5 cm box and print its figures.
    Pick {
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run the gap study: tasks × gaps × methods × seeds; results, report and plots in --out.
    Study(StudyArgs),
    /// Combine study shard directories into one study (as if run unsharded).
    Merge(MergeArgs),
}

/// The configuration of `train` and `kstar`: the profile's defaults, then a file, then the
/// command's flags, then `--set`.
#[derive(Args)]
struct ConfigArgs {
    /// Start from this configuration, on top of the profile: TOML or JSON, any subset of the
    /// `config.json` that `train` saves beside its weights.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override any setting, last: KEY is a dotted path into that `config.json` (e.g. `--set
    /// train.net.hidden=512 --set kstar.draws=32`; keys of the policy trainer may drop
    /// `train.`, as in `--set horizons.t_a=8`); VALUE is JSON, or a bare string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

impl ConfigArgs {
    /// The resolved configuration: `flags` (KEY=VALUE, from the command's own flags) apply
    /// after the file and before `--set`.
    fn resolve(
        &self,
        profile: xdiffusion::diffusion::Profile,
        task: &dyn task::Task,
        seed: u64,
        flags: Vec<String>,
    ) -> Result<xdiffusion::method::MethodConfig> {
        let sets: Vec<String> = flags.into_iter().chain(self.sets.iter().cloned()).collect();
        Ok(xdiffusion::method::MethodConfig::resolve(
            profile,
            task.policy_view(),
            seed,
            self.config.as_deref(),
            &sets,
        )?)
    }
}

/// `KEY=VALUE` for a flag that was given.
fn flag<T: serde::Serialize>(key: &str, value: Option<T>) -> Option<String> {
    value.map(|v| format!("{key}={}", serde_json::to_string(&v).unwrap_or_default()))
}

/// The `--task` values, from the task registry.
fn task_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(task::NAMES)
}

#[derive(Args)]
struct KstarArgs {
    #[arg(long, value_parser = task_names())]
    task: String,
    #[arg(long, default_value_t = 0.5)]
    gap: f32,
    #[arg(long, default_value_t = 5)]
    robot_demos: usize,
    #[arg(long, default_value_t = 100)]
    human_demos: usize,
    /// How curves become k*: robot-null (first k from which the monotone-fitted curve stays
    /// at or above the null quantile of held-out robot windows) or tau (stays ≥ 0.5 − ε)
    /// [default: robot-null].
    #[arg(long, value_enum)]
    rule: Option<xdiffusion::xdiff::kstar::KstarRule>,
    /// q of the robot null, in (0, 0.5] [default: 0.25].
    #[arg(long)]
    null_quantile: Option<f32>,
    /// ε of the threshold τ = 0.5 − ε (the tau rule and the sensitivity lines) [default: 0.05].
    #[arg(long)]
    tau_eps: Option<f32>,
    /// Noise draws averaged per step [default: 16].
    #[arg(long)]
    draws: Option<usize>,
    /// Cross-fitting folds (≥ 3) [default: 5].
    #[arg(long)]
    folds: Option<usize>,
    #[command(flatten)]
    config: ConfigArgs,
    /// Also write the human demos, with k* per window in their labels, to this MCAP file, and
    /// the resolved configuration beside it (`FILE.config.json`).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct TrainArgs {
    #[arg(long, value_parser = task_names())]
    task: String,
    #[arg(long, value_enum, default_value_t = xdiffusion::method::Method::RobotOnly)]
    method: xdiffusion::method::Method,
    /// Embodiment-gap level g in [0, 1] of the human demos [default: the --human-data file's,
    /// else 0.5]. Must match the --human-data file's.
    #[arg(long)]
    gap: Option<f32>,
    /// Robot demos to generate (not with --robot-data, which gives them).
    #[arg(long, default_value_t = 5, conflicts_with = "robot_data")]
    robot_demos: usize,
    /// Human demos to generate (not with --human-data, which gives them).
    #[arg(long, default_value_t = 100, conflicts_with = "human_data")]
    human_demos: usize,
    /// Use these robot demos (MCAP from `xdiff generate`) instead of generating them. Every
    /// episode must be a robot episode of --task.
    #[arg(long)]
    robot_data: Option<PathBuf>,
    /// Use these human demos instead of generating them (filtered needs them replayed). Every
    /// episode must be a human episode of --task at --gap.
    #[arg(long)]
    human_data: Option<PathBuf>,
    /// The quick training profile (tests, quick study) instead of the paper one.
    #[arg(long)]
    quick: bool,
    /// Override the profile's optimizer steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Override the profile's network: mlp or unet.
    #[arg(long)]
    denoiser: Option<String>,
    /// Override the profile's peak learning rate.
    #[arg(long)]
    lr: Option<f64>,
    #[command(flatten)]
    config: ConfigArgs,
    /// Output directory. It is written whole at the end (a kill leaves the old one intact);
    /// a non-empty one is only replaced with --overwrite.
    #[arg(long)]
    out: PathBuf,
    /// Replace a non-empty --out that holds an earlier `xdiff train` result.
    #[arg(long)]
    overwrite: bool,
    #[arg(long)]
    json: bool,
}

#[cfg(feature = "lerobot")]
#[derive(Subcommand)]
enum ExportCommand {
    /// MCAP datasets (all of one task; robot and human, any gaps) as one LeRobot v3.0 dataset.
    Lerobot {
        #[arg(required = true, num_args = 1..)]
        files: Vec<PathBuf>,
        /// Output directory, written whole at the end.
        #[arg(long)]
        out: PathBuf,
        /// Replace a non-empty --out that holds an earlier export.
        #[arg(long)]
        overwrite: bool,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct UrdfArg {
    /// Robot description to use instead of the embedded embodiments/panda.urdf.
    #[arg(long)]
    urdf: Option<PathBuf>,
}

#[derive(Subcommand)]
enum RobotCommand {
    /// TCP pose for a joint configuration: {"pos":[x,y,z],"quat":[w,x,y,z]} (m, base frame).
    Fk {
        /// Seven joint angles in rad, comma-separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q: Vec<f64>,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        urdf: UrdfArg,
    },
    /// A joint configuration within limits that puts the TCP at a pose; exits 2 if unreachable.
    Ik {
        /// TCP position x,y,z in m (base frame).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        pos: Vec<f64>,
        /// TCP orientation as a quaternion w,x,y,z.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = [0.0, 1.0, 0.0, 0.0])]
        quat: Vec<f64>,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        urdf: UrdfArg,
    },
    /// Print the joint limit table the controller enforces.
    Limits {
        #[command(flatten)]
        urdf: UrdfArg,
    },
}

fn load_model(arg: &UrdfArg) -> Result<PandaModel> {
    Ok(match &arg.urdf {
        Some(p) => PandaModel::from_file(p)?,
        None => PandaModel::embedded(),
    })
}

fn main() {
    // Rust ignores SIGPIPE, so `xdiff inspect f.mcap | head` would panic in println!; a
    // command-line tool should just stop, as every Unix filter does.
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    // rayon reads RAYON_NUM_THREADS itself, unbounded; checked here like --threads (0 is
    // rayon's "default", left alone).
    let env_threads = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n > 0);
    let started = match (cli.threads, env_threads) {
        (Some(n), _) => init_threads("--threads", n),
        (None, Some(n)) => init_threads("RAYON_NUM_THREADS", n),
        (None, None) => Ok(()),
    };
    match started.and_then(|()| run(cli)) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(1);
        }
    }
}

/// Sizes the global pool (only speed changes: results are independent of it by design). The
/// count is bounded, and a pool that cannot start is an error here: ignored, rayon would
/// panic later with `GlobalPoolAlreadyInitialized` on first use.
fn init_threads(flag: &str, n: usize) -> Result<()> {
    xdiffusion::limits::max_threads().check_usize(flag, n)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .with_context(|| format!("{flag} {n}: cannot start the worker threads"))
}

fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Robot(cmd) => robot(cmd),
        Command::Generate {
            task,
            embodiment,
            gap,
            episodes,
            replay,
            out,
            json,
        } => {
            let cfg = GenerateConfig {
                embodiment,
                gap_level: gap,
                episodes,
                seed: cli.seed,
                replay,
            };
            generate_cmd(&task, cfg, &out, json)
        }
        Command::Inspect { file, json } => {
            print_summary(&read_dataset(&file)?, json);
            Ok(0)
        }
        Command::Replay { file, json } => replay_cmd(&file, json),
        Command::Train(args) => train_cmd(args, cli.seed),
        Command::Kstar(args) => kstar_cmd(args, cli.seed),
        Command::Eval {
            dir,
            rollouts,
            first_seed,
            record,
            json,
        } => eval_cmd(&dir, rollouts, first_seed, record.as_deref(), json),
        #[cfg(feature = "lerobot")]
        Command::Export(ExportCommand::Lerobot {
            files,
            out,
            overwrite,
            json,
        }) => export_lerobot_cmd(&files, &out, overwrite, json),
        Command::Study(args) => study_cmd(args, cli.seed),
        Command::Merge(args) => merge_cmd(args),
        Command::Pick { json } => {
            let started = std::time::Instant::now();
            let r = run_pick(&PickConfig::default());
            let wall = started.elapsed().as_secs_f64();
            let steps_per_s = r.physics_steps as f64 / wall;
            if json {
                let mut v = serde_json::to_value(&r)?;
                v["wall_s"] = wall.into();
                v["steps_per_s"] = steps_per_s.into();
                println!("{v}");
            } else {
                println!(
                    "scripted Panda pick: 0.1 kg, 5 cm box; lift 0.2 m; carry 0.3 m at 0.13 m/s"
                );
                println!("  success            {}", r.success);
                println!("  slip in grasp      {:.2} mm", r.slip_mm);
                println!("  place error        {:.2} mm", r.place_error_mm);
                println!(
                    "  TCP tracking       {:.2} mm RMS, {:.2} mm max",
                    r.tracking_rms_mm, r.tracking_max_mm
                );
                println!(
                    "  peak joint speed   {:.0}% of limit",
                    100.0 * r.peak_velocity_ratio
                );
                println!(
                    "  sim time           {:.2} s ({} physics steps at 240 Hz)",
                    r.sim_seconds, r.physics_steps
                );
                println!(
                    "  wall time          {:.2} s ({:.0} steps/s, {:.0}x real time)",
                    wall,
                    steps_per_s,
                    r.sim_seconds / wall
                );
            }
            Ok(if r.success { 0 } else { 3 })
        }
    }
}

fn progress(n: usize, what: &str) -> indicatif::ProgressBar {
    let p = indicatif::ProgressBar::new(n as u64);
    p.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    p.set_message(what.to_string());
    p
}

fn generate_cmd(task: &str, cfg: GenerateConfig, out: &std::path::Path, json: bool) -> Result<i32> {
    let t = task::by_name(task)?;
    MAX_EPISODES.check_usize("--episodes", cfg.episodes)?;
    if out.is_dir() {
        // Found before the episodes are generated, not when the file is written.
        bail!("--out {}: is a directory; give a file path", out.display());
    }
    let model = Arc::new(PandaModel::embedded());
    let bar = (!json).then(|| {
        progress(
            cfg.episodes,
            &format!("{task} {} g={}", cfg.embodiment, cfg.gap_level),
        )
    });
    let ds = generate(t.as_ref(), model, &cfg, bar.clone())?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    write_dataset(out, &ds).with_context(|| format!("writing {}", out.display()))?;
    print_summary(&ds, json);
    Ok(0)
}

fn print_summary(ds: &xdiffusion::data::Dataset, json: bool) {
    let s = DatasetSummary::new(ds);
    if json {
        println!("{}", serde_json::to_string(&s).expect("summary serializes"));
    } else {
        print!("{}", s.to_text());
    }
}

fn replay_cmd(file: &std::path::Path, json: bool) -> Result<i32> {
    let mut ds = read_dataset(file)?;
    let model = Arc::new(PandaModel::embedded());
    let bar = (!json).then(|| progress(ds.episodes.len(), "replay on the Panda"));
    let outcomes: Vec<Option<ReplayOutcome>> = ds
        .episodes
        .par_iter()
        .enumerate()
        .map(|(i, ep)| -> Result<Option<ReplayOutcome>> {
            if let Some(b) = &bar {
                b.inc(1);
            }
            if ep.meta.embodiment != Embodiment::Human {
                return Ok(None);
            }
            let t = task::by_name(&ep.meta.task)?;
            Ok(Some(replay_episode(t.as_ref(), model.clone(), i, ep)?))
        })
        .collect::<Result<_>>()?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    for (ep, o) in ds.episodes.iter_mut().zip(&outcomes) {
        if let Some(o) = o {
            ep.meta.robot_feasible = Some(o.feasible);
            ep.meta.replay_failure = o.failure.map(|f| f.to_string());
        }
    }
    write_dataset(file, &ds).with_context(|| format!("writing labels to {}", file.display()))?;
    let replayed: Vec<_> = outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, o)| o.as_ref().map(|o| (i, o)))
        .collect();
    let feasible = replayed.iter().filter(|(_, o)| o.feasible).count();
    let share = if replayed.is_empty() {
        None
    } else {
        Some(feasible as f64 / replayed.len() as f64)
    };
    if json {
        let per: Vec<_> = replayed
            .iter()
            .map(|(i, o)| serde_json::json!({"index": i, "seed": ds.episodes[*i].meta.seed, "feasible": o.feasible, "failure": o.failure, "max_tracking_error_m": o.max_tracking_error_m}))
            .collect();
        println!(
            "{}",
            serde_json::json!({"episodes": replayed.len(), "robot_feasible_share": share, "per_episode": per})
        );
    } else {
        println!(
            "replayed {} human episodes on the Panda: {} feasible ({:.0}%)",
            replayed.len(),
            feasible,
            100.0 * share.unwrap_or(0.0)
        );
        for (i, o) in &replayed {
            println!(
                "  episode {i:3} seed {:6}: {}",
                ds.episodes[*i].meta.seed,
                o.failure
                    .map(|f| f.to_string())
                    .unwrap_or_else(|| "feasible".into())
            );
        }
    }
    Ok(0)
}

fn train_cmd(a: TrainArgs, seed: u64) -> Result<i32> {
    use xdiffusion::diffusion::{DenoiserConfig, Profile};
    use xdiffusion::method;
    let m = a.method;
    let t = task::by_name(&a.task)?;
    let profile = if a.quick {
        Profile::Quick
    } else {
        Profile::Paper
    };
    let net = a
        .denoiser
        .as_deref()
        .map(DenoiserConfig::by_name)
        .transpose()?;
    let flags = [
        flag("train.steps", a.steps),
        flag("train.lr", a.lr),
        flag("train.net", net),
    ];
    // Resolved (and checked) before any demo is generated or read.
    let cfg = a.config.resolve(
        profile,
        t.as_ref(),
        seed,
        flags.into_iter().flatten().collect(),
    )?;
    // Read (and checked against the flags) before anything is trained.
    let given = |f: &Option<PathBuf>| -> Result<Option<xdiffusion::data::Dataset>> {
        f.as_ref()
            .map(|f| read_dataset(f).with_context(|| format!("reading {}", f.display())))
            .transpose()
    };
    let (robot_data, human_data) = (given(&a.robot_data)?, given(&a.human_data)?);
    let file_gap = human_data
        .as_ref()
        .and_then(|d| d.episodes.first())
        .map(|e| e.meta.gap_level);
    let gap = a.gap.or(file_gap).unwrap_or(0.5);
    if let (Some(d), Some(f)) = (&robot_data, &a.robot_data) {
        d.check_labels(&a.task, Embodiment::Robot, None)
            .with_context(|| {
                format!(
                    "--robot-data {}: not robot demos of --task {}",
                    f.display(),
                    a.task
                )
            })?;
    }
    if let (Some(d), Some(f)) = (&human_data, &a.human_data) {
        d.check_labels(&a.task, Embodiment::Human, Some(gap))
            .with_context(|| {
                format!(
                    "--human-data {}: not human demos of --task {} at --gap {gap}",
                    f.display(),
                    a.task
                )
            })?;
    }
    let out = train_out(&a.out, a.overwrite)?;
    let model = Arc::new(PandaModel::embedded());
    let spec = xdiffusion::generate::DemoSpec {
        task: a.task.clone(),
        gap_level: gap,
        robot: if a.robot_data.is_some() {
            0
        } else {
            a.robot_demos
        },
        human: if a.human_data.is_some() || !m.uses_human() {
            0
        } else {
            a.human_demos
        },
        seed,
        replay: m.needs_replay(),
    };
    let (robot, human) = xdiffusion::generate::demos(t.as_ref(), model, &spec, !a.json)?;
    let robot = robot_data.unwrap_or(robot);
    let human = human_data.unwrap_or(human);
    let (r, _) = method::split(&robot.episodes);
    let (_, h) = method::split(&human.episodes);
    let (_, report) = method::train(
        m,
        &r,
        &h,
        &cfg,
        None,
        &a.task,
        gap,
        Some(out.temp_path()),
        !a.json,
    )?;
    out.commit()
        .with_context(|| format!("moving the trained method into {}", a.out.display()))?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} on {} (g = {}): {} robot + {} of {} human demos, {} steps in {:.1} s, final loss {:.4}; saved to {}",
            report.method,
            a.task,
            gap,
            report.robot_episodes,
            report.human_episodes_used,
            report.human_episodes,
            report.train_steps,
            report.train_s,
            report.final_loss,
            a.out.display()
        );
    }
    Ok(0)
}

/// The temp directory `train` writes into, swapped into `out` at the end ([`TempDir`]): a
/// kill never leaves new weights beside an old `method.json`. A non-empty `out` is replaced
/// only with `--overwrite`, and only if an earlier `xdiff train` wrote it.
fn train_out(out: &std::path::Path, overwrite: bool) -> Result<TempDir> {
    use xdiffusion::method::METHOD_FILE;
    if out.exists() {
        if !out.is_dir() {
            bail!("--out {}: is a file, not a directory", out.display());
        }
        let empty = std::fs::read_dir(out)
            .with_context(|| format!("--out {}", out.display()))?
            .next()
            .is_none();
        if !empty && !overwrite {
            bail!(
                "--out {} is not empty; pass --overwrite to replace it (the old contents stay \
                 until the new training has finished)",
                out.display()
            );
        }
        if !empty && !out.join(METHOD_FILE).is_file() {
            bail!(
                "--out {} holds no {METHOD_FILE}: --overwrite only replaces a directory \
                 `xdiff train` wrote",
                out.display()
            );
        }
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    Ok(TempDir::create(out)?)
}

fn kstar_cmd(a: KstarArgs, seed: u64) -> Result<i32> {
    use xdiffusion::diffusion::Profile;
    use xdiffusion::method;
    let (task, gap, json, out) = (a.task.as_str(), a.gap, a.json, a.out.as_deref());
    let t = task::by_name(task)?;
    let flags = [
        flag("kstar.rule", a.rule),
        flag("kstar.null_quantile", a.null_quantile),
        flag("kstar.tau_eps", a.tau_eps),
        flag("kstar.draws", a.draws),
        flag("kstar.folds", a.folds),
    ];
    // The classifier reads the quick policy's windows, as x-diffusion trains them in the
    // quick study.
    let cfg = a.config.resolve(
        Profile::Quick,
        t.as_ref(),
        seed,
        flags.into_iter().flatten().collect(),
    )?;
    MAX_DRAWS.check_usize("--draws (kstar.draws)", cfg.kstar.draws)?;
    if out.is_some_and(|o| o.is_dir()) {
        bail!("--out: is a directory; give a file path");
    }
    let spec = xdiffusion::generate::DemoSpec {
        task: task.into(),
        gap_level: gap,
        robot: a.robot_demos,
        human: a.human_demos,
        seed,
        replay: false,
    };
    let (robot, mut human) =
        xdiffusion::generate::demos(t.as_ref(), Arc::new(PandaModel::embedded()), &spec, !json)?;
    let (r, at) = method::kstar_for(
        &robot.episodes.iter().collect::<Vec<_>>(),
        &human.episodes.iter().collect::<Vec<_>>(),
        &cfg,
    )?;
    if let Some(path) = out {
        for ep in &mut human.episodes {
            ep.meta.kstar = Some(Vec::new());
        }
        for (&(e, _), k) in at.iter().zip(&r.kstar) {
            if let Some(v) = human.episodes[e].meta.kstar.as_mut() {
                v.push(*k);
            }
        }
        write_dataset(path, &human).with_context(|| format!("writing {}", path.display()))?;
        let beside = path.with_extension("config.json");
        xdiffusion::fsutil::write_atomic(&beside, &serde_json::to_vec_pretty(&cfg)?)
            .with_context(|| format!("writing {}", beside.display()))?;
    }
    let s = &r.summary;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "task": task, "gap": gap, "rule": r.rule, "samples": s.samples,
                "kstar": s.kstar, "never_share": s.never_share,
                "admitted_by_k": s.admitted_by_k,
                "robot_null": {
                    "samples": r.robot_null.samples, "kstar": r.robot_null.kstar,
                    "never_share": r.robot_null.never_share,
                    "admitted_by_k": r.robot_null.admitted_by_k,
                },
                "classifier": r.classifier, "fallback": r.fallback,
                "accuracy_by_k": r.accuracy_by_k,
                "by_tau": r.by_tau, "classifier_s": r.classifier_s, "kstar_s": r.kstar_s,
                "config": cfg,
            })
        );
    } else {
        let q = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
        let line = |who: &str, k: &xdiffusion::xdiff::kstar::KstarSummary| {
            println!(
                "  {who:10} {:5} windows: k* p10 {} p25 {} median {} p75 {} p90 {}; never {:.0}%",
                k.samples,
                q(k.kstar.p10),
                q(k.kstar.p25),
                q(k.kstar.p50),
                q(k.kstar.p75),
                q(k.kstar.p90),
                100.0 * k.never_share
            );
        };
        println!("{task} g = {gap}, rule {:?}:", r.rule);
        line("human", s);
        line("robot null", &r.robot_null);
        for b in &r.by_tau {
            println!(
                "  τ = {:.2}: human median {} never {:.0}%",
                b.tau,
                q(b.kstar.p50),
                100.0 * b.never_share
            );
        }
        let c = &r.classifier;
        let at = |v: &[f64], k: usize| {
            let j =
                c.ks.partition_point(|&g| g < k)
                    .min(v.len().saturating_sub(1));
            v.get(j).copied().unwrap_or(f64::NAN)
        };
        for k in [0, 24, 48, 96] {
            println!(
                "  k = {k:2}: held-out recall robot {:.2} human {:.2}, mean P(robot) robot {:.2} human {:.2}",
                at(&c.recall_robot_by_k, k),
                at(&c.recall_human_by_k, k),
                at(&c.mean_p_robot_by_k, k),
                at(&c.mean_p_human_by_k, k),
            );
        }
        println!(
            "  classifier: {} folds, fit accuracy {:?}{} ({:.1} s; curves {:.1} s)",
            c.folds,
            c.fit_accuracy
                .iter()
                .map(|a| (a * 100.0).round() / 100.0)
                .collect::<Vec<_>>(),
            match &r.fallback {
                Some(f) => format!(", FAILED: falls back to {f}"),
                None => String::new(),
            },
            r.classifier_s,
            r.kstar_s
        );
    }
    Ok(0)
}

#[cfg(feature = "lerobot")]
fn export_lerobot_cmd(
    files: &[PathBuf],
    out: &std::path::Path,
    overwrite: bool,
    json: bool,
) -> Result<i32> {
    let inputs = files
        .iter()
        .map(|f| Ok((f.display().to_string(), read_dataset(f)?)))
        .collect::<Result<Vec<_>>>()?;
    let s = xdiffusion::lerobot::export(&inputs, out, overwrite)?;
    if json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "{}: LeRobot {} dataset of {}: {} episodes, {} frames at {} fps",
            s.out.display(),
            xdiffusion::lerobot::CODEBASE_VERSION,
            s.task,
            s.episodes,
            s.frames,
            xdiffusion::lerobot::FPS
        );
    }
    Ok(0)
}

fn eval_cmd(
    dir: &std::path::Path,
    rollouts: usize,
    first_seed: u64,
    record: Option<&std::path::Path>,
    json: bool,
) -> Result<i32> {
    use xdiffusion::method::TrainedActor;
    if first_seed < xdiffusion::eval::FIRST_TEST_SEED {
        bail!(
            "--first-seed {first_seed} is in the training range; test seeds start at {}",
            xdiffusion::eval::FIRST_TEST_SEED
        );
    }
    MAX_ROLLOUTS.check_usize("--rollouts", rollouts)?;
    // Checked, so the test seeds cannot wrap around to the training seeds from 0.
    xdiffusion::limits::seed_range("--first-seed/--rollouts", first_seed, rollouts as u64)?;
    if record.is_some_and(|r| r.is_dir()) {
        // Found before the rollouts run, not when the file is written.
        bail!("--record: is a directory; give a file path");
    }
    let (actor, meta) = TrainedActor::load(dir)?;
    let t = task::by_name(&meta.task)?;
    let bar = (!json).then(|| progress(rollouts, &format!("{} rollouts", meta.task)));
    let started = std::time::Instant::now();
    let model = Arc::new(PandaModel::embedded());
    let r = match record {
        None => xdiffusion::eval::evaluate(
            t.as_ref(),
            model,
            &actor,
            rollouts,
            first_seed,
            bar.as_ref(),
        )?,
        Some(path) => {
            let (r, mut episodes) = xdiffusion::eval::evaluate_recorded(
                t.as_ref(),
                model,
                &actor,
                rollouts,
                first_seed,
                bar.as_ref(),
            )?;
            for ep in &mut episodes {
                // A rollout of a policy trained at this gap, labelled as such.
                ep.meta.gap_level = meta.gap;
                ep.meta
                    .extra
                    .insert("method".into(), meta.method.name().into());
                ep.meta.extra.insert("source".into(), "xdiff eval".into());
            }
            let ds = xdiffusion::data::Dataset::new(episodes);
            write_dataset(path, &ds).with_context(|| format!("writing {}", path.display()))?;
            r
        }
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let eval_s = started.elapsed().as_secs_f64();
    if json {
        let mut v = serde_json::to_value(&r)?;
        v["method"] = meta.method.name().into();
        v["gap"] = meta.gap.into();
        v["eval_s"] = eval_s.into();
        println!("{v}");
    } else {
        println!(
            "{} on {} (g = {}): success {:.0}% [{:.0}%, {:.0}%] over {} rollouts (seeds {}..={}), {:.1} s",
            meta.method,
            meta.task,
            meta.gap,
            100.0 * r.success_rate,
            100.0 * r.ci95[0],
            100.0 * r.ci95[1],
            r.rollouts,
            r.seeds[0],
            r.seeds[1],
            eval_s
        );
        println!(
            "  failures (furthest phase, cause, rollouts): {}",
            xdiffusion::task::phase::describe(&r.failure_breakdown)
        );
        if r.non_finite_actions > 0 {
            eprintln!(
                "warning: {} of {} rollouts ended on a non-finite action (NaN or infinite); \
                 the policy is broken, not just unsuccessful",
                r.non_finite_actions, r.rollouts
            );
        }
    }
    Ok(0)
}

fn robot(cmd: RobotCommand) -> Result<i32> {
    match cmd {
        RobotCommand::Fk { q, json, urdf } => {
            let model = load_model(&urdf)?;
            let q: [f64; N_JOINTS] = q
                .try_into()
                .map_err(|_| anyhow::anyhow!("--q needs 7 values"))?;
            if q.iter().any(|v| !v.is_finite()) {
                bail!("--q: every joint angle must be finite");
            }
            if !model.limits.contains(&q) {
                eprintln!("warning: --q lies outside the joint limits; FK computed anyway");
            }
            let t = model.chain.fk(&q);
            let p = t.translation.vector;
            let r = t.rotation;
            let quat = [r.w, r.i, r.j, r.k].map(|v| if v.abs() < 1e-15 { 0.0 } else { v });
            if json {
                println!(
                    "{}",
                    serde_json::json!({"pos": [p.x, p.y, p.z], "quat": quat})
                );
            } else {
                println!("pos  [{:.6}, {:.6}, {:.6}] m", p.x, p.y, p.z);
                println!(
                    "quat [{:.6}, {:.6}, {:.6}, {:.6}] (w, x, y, z)",
                    quat[0], quat[1], quat[2], quat[3]
                );
            }
            Ok(0)
        }
        RobotCommand::Ik {
            pos,
            quat,
            json,
            urdf,
        } => {
            let model = load_model(&urdf)?;
            if pos.len() != 3 || quat.len() != 4 {
                bail!("--pos needs 3 values (x,y,z) and --quat 4 (w,x,y,z)");
            }
            if pos.iter().chain(&quat).any(|v| !v.is_finite()) {
                bail!("--pos/--quat: every value must be finite");
            }
            let q = Quaternion::new(quat[0], quat[1], quat[2], quat[3]);
            if q.norm() < 1e-9 {
                bail!("--quat: a zero quaternion is not a rotation");
            }
            let target = Isometry3::from_parts(
                Translation3::new(pos[0], pos[1], pos[2]),
                UnitQuaternion::new_normalize(q),
            );
            let starts = ik_starts(&model);
            match model
                .chain
                .ik(&target, &model.limits, &starts, &Default::default())
            {
                Ok(q) => {
                    if json {
                        println!("{}", serde_json::json!({"q": q, "reachable": true}));
                    } else {
                        println!("q = [{}] rad", q.map(|v| format!("{v:.6}")).join(", "));
                    }
                    Ok(0)
                }
                Err(e @ IkError::Unreachable { .. }) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::json!({"reachable": false, "error": e.to_string()})
                        );
                    }
                    eprintln!("error: {e}");
                    Ok(2)
                }
            }
        }
        RobotCommand::Limits { urdf } => {
            let model = load_model(&urdf)?;
            println!(
                "{}",
                serde_json::to_string_pretty(&model.limits).context("limits")?
            );
            Ok(0)
        }
    }
}

/// Deterministic IK starts: home, then the middle of the range, then mirrored elbows.
fn ik_starts(model: &PandaModel) -> Vec<[f64; N_JOINTS]> {
    let home = PandaModel::home();
    let mut v = vec![home, model.limits.middle()];
    for j1 in [-1.5, 1.5, 2.8, -2.8] {
        let mut q = home;
        q[0] = j1;
        v.push(q);
    }
    v
}

// ---------------------------------------------------------------------------------------------
// `study` and `merge` (the study harness, src/study). Kept in one block so that the method
// commands can be merged beside it without conflicts.
// ---------------------------------------------------------------------------------------------

use xdiffusion::study::{self, CellRunner, GridOverrides, RunOptions, Shard, StudyConfig};

#[derive(Args)]
struct StudyArgs {
    /// The quick profile (studies/quick.toml): minutes on 2 cores. Default: the paper profile.
    #[arg(long, conflicts_with = "config")]
    quick: bool,
    /// A study TOML of your own (start from `xdiff study --quick --print-config`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory; rerunning into it resumes (finished cells are skipped)
    /// [default: runs/<the config's name>, e.g. runs/quick].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the tasks, comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = task_names())]
    tasks: Option<Vec<String>>,
    /// Override the gap levels, comma-separated.
    #[arg(long, value_delimiter = ',')]
    gaps: Option<Vec<f32>>,
    /// Override the methods, comma-separated.
    #[arg(long, value_delimiter = ',', value_enum)]
    methods: Option<Vec<xdiffusion::method::Method>>,
    /// Override the number of training seeds per cell.
    #[arg(long)]
    seeds: Option<u64>,
    /// Run only shard i of n (0 ≤ i < n): the (task, gap, seed) groups are dealt round-robin.
    #[arg(long)]
    shard: Option<Shard>,
    /// Override `run.parallel_cells` (cells in flight at once).
    #[arg(long)]
    parallel_cells: Option<usize>,
    /// Override any setting, after the flags above: KEY is a dotted path into the study TOML
    /// (`--set eval.rollouts=100 --set data.human_demos=40`), or else into the method
    /// configuration of `xdiff train --set` (`--set horizons.t_a=8`, kept in `train.set`);
    /// VALUE is JSON, or a bare string. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Print the resolved configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// List the cells this run (or shard) covers, with whether --out already has them, and exit.
    #[arg(long)]
    list_cells: bool,
    /// Print one JSON object (cells, missing, claims) instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct MergeArgs {
    /// Study directories (shards) to combine.
    #[arg(required = true, num_args = 1..)]
    dirs: Vec<PathBuf>,
    /// Where the merged study goes (default: the first directory).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// The cell runner `xdiff study` uses: data, training and evaluation of one cell.
fn study_runner() -> Result<Box<dyn CellRunner>> {
    Ok(Box::new(xdiffusion::study::runner::XdiffRunner::default()))
}

fn study_cmd(a: StudyArgs, seed: u64) -> Result<i32> {
    let untouched = a.config.is_none()
        && a.tasks.is_none()
        && a.gaps.is_none()
        && a.methods.is_none()
        && a.seeds.is_none()
        && a.parallel_cells.is_none()
        && a.sets.is_empty()
        && seed == 0;
    if a.print_config && untouched {
        // The embedded profile with its comments: the file to copy and edit.
        let name = if a.quick { "quick" } else { "paper" };
        print!("{}", StudyConfig::embedded_text(name).unwrap_or_default());
        return Ok(0);
    }
    let base = match (&a.config, a.quick) {
        (Some(path), _) => StudyConfig::load(path)?,
        (None, true) => StudyConfig::quick(),
        (None, false) => StudyConfig::paper(),
    };
    let mut cfg = base.with_overrides(&GridOverrides {
        tasks: a.tasks,
        gaps: a.gaps,
        methods: a.methods,
        seeds: a.seeds,
        // `--seed` defaults to 0, which is also the profiles' base seed: only a non-zero
        // `--seed` overrides a config file's `base_seed`.
        base_seed: (seed != 0).then_some(seed),
    })?;
    if let Some(n) = a.parallel_cells {
        cfg.run.parallel_cells = n;
        cfg.validate("--parallel-cells")?;
    }
    for set in &a.sets {
        // A key the study config lacks is a setting of the cells' method configuration, as
        // `xdiff train --set` takes it (kept in the config's `train.set`).
        cfg = match xdiffusion::overrides::apply(&cfg, std::slice::from_ref(set)) {
            Ok(c) => c,
            Err(study_err @ xdiffusion::overrides::OverrideError::UnknownKey { .. }) => {
                let mut c = cfg.clone();
                c.train.set.push(set.clone());
                if let Err(method_err) = c.method_config(Default::default(), c.base_seed) {
                    bail!(
                        "--set {set}: neither a study setting ({study_err}) nor a method \
                         setting ({method_err})"
                    );
                }
                c
            }
            Err(e) => return Err(e.into()),
        };
        cfg.validate("--set")?;
    }
    if a.print_config {
        print!("{}", cfg.to_toml());
        return Ok(0);
    }
    if a.list_cells {
        let hash = study::config_hash(&cfg);
        let mut rows = Vec::new();
        for cell in study::shard_cells(&cfg, a.shard) {
            let done = match &a.out {
                Some(out) => {
                    study::read_cell(&study::cell_path(out, &cell), &cell, &hash)?.is_some()
                }
                None => false,
            };
            rows.push((cell.id(), done));
        }
        if a.json {
            let cells: Vec<_> = rows
                .iter()
                .map(|(id, done)| serde_json::json!({"id": id, "done": done}))
                .collect();
            println!("{}", serde_json::json!({ "cells": cells }));
        } else {
            for (id, done) in &rows {
                println!("{id}\t{}", if *done { "done" } else { "todo" });
            }
        }
        return Ok(0);
    }
    let out = match a.out {
        Some(out) => out,
        None if cfg
            .name
            .chars()
            .all(|c| c.is_alphanumeric() || "-_.".contains(c))
            && !cfg.name.starts_with('.') =>
        {
            PathBuf::from("runs").join(&cfg.name)
        }
        None => bail!(
            "the config's name {:?} is not a plain directory name; give --out",
            cfg.name
        ),
    };
    let runner = study_runner()?;
    let opts = RunOptions {
        shard: a.shard,
        // The global pool is already sized by --threads / RAYON_NUM_THREADS.
        threads: None,
        progress: !a.json,
        ..RunOptions::new(&out)
    };
    let started = std::time::Instant::now();
    let res = study::run_study(&cfg, runner.as_ref(), &opts)?;
    print_study(&res, started.elapsed().as_secs_f64(), a.json)?;
    Ok(0)
}

fn merge_cmd(a: MergeArgs) -> Result<i32> {
    let out = a.out.clone().unwrap_or_else(|| a.dirs[0].clone());
    let started = std::time::Instant::now();
    let res = study::merge(&a.dirs, &out)?;
    print_study(&res, started.elapsed().as_secs_f64(), a.json)?;
    if !res.missing.is_empty() {
        eprintln!(
            "warning: {} cells of the grid are in none of the directories (first: {}); \
             the merged study is incomplete",
            res.missing.len(),
            res.missing[0].id()
        );
        return Ok(2);
    }
    Ok(0)
}

fn print_study(res: &study::StudyResults, wall_s: f64, json: bool) -> Result<()> {
    let claims = &res.claims;
    if json {
        let v = serde_json::json!({
            "out": res.out,
            "cells": res.cells.len(),
            "missing": res.missing.iter().map(|c| c.id()).collect::<Vec<_>>(),
            "ran": res.ran,
            "resumed": res.resumed,
            "wall_s": wall_s,
            "claims": study::claims::claims_json(claims),
        });
        println!("{v}");
    } else {
        println!(
            "study {}: {} cells present ({} run now, {} resumed), {} missing, {wall_s:.1} s",
            res.config.name,
            res.cells.len(),
            res.ran,
            res.resumed,
            res.missing.len()
        );
        for c in claims {
            let effect = c.effect.as_ref().map_or(String::new(), |e| {
                format!(
                    " ({:+.3} [{:+.3}, {:+.3}], p = {:.3}, mde80 {:.3})",
                    e.effect, e.ci95[0], e.ci95[1], e.p_value, e.mde80
                )
            });
            println!(
                "  claim {}: {:<14} {}{effect}",
                c.id,
                c.verdict.to_string(),
                c.statement
            );
        }
        println!("  report: {}", res.out.join("report.md").display());
    }
    Ok(())
}
