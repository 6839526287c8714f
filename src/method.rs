//! `method`: every method of the study as a choice of training data and of a per-sample gate
//! over the one trainer and sampler (docs/design.md §10 table). No method has a training loop of
//! its own: they differ in which windows go into the [`TrainSet`] and in each window's `k_min`.
//!
//! [`RECIPES`] lists them, one line each: which human demos, which gate on their noise steps,
//! which procedure and which space.

use std::path::Path;
use std::str::FromStr;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::data::{Embodiment, Episode};
use crate::diffusion::{
    self, DiffusionError, GripAction, Horizons, NetShape, ObsActNormalizer, ObsFrame, Policy,
    TrainConfig, TrainSet, Trainer, Window,
};
use crate::embodiment::proprio::PROPRIO_DIM;
use crate::eval::ChunkActor;
use crate::keyspace::{Codec, KeyspaceActor, KeyspaceError, Representation};
use crate::policy_data::{from_episode, proprio_windows, with_grip_commands};
use crate::task::{KeypointView, PolicyView};
use crate::xdiff::WindowFrames;
use crate::xdiff::classifier::{ClassifierConfig, XdiffError};
use crate::xdiff::crossfit::{self, ClassifierSummary};
use crate::xdiff::kstar::{self, KstarConfig, KstarRule, KstarSummary};

/// The methods of the study, in the order tables list them. Everything that sets a method
/// apart is its line in [`RECIPES`]; nothing else matches on the variants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    RobotOnly,
    Naive,
    Filtered,
    DemoDiffusion,
    PointPolicy,
    MotionTracks,
    XDiffusion,
}

/// Which human demonstrations a method trains on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HumanData {
    /// None: the robot demos alone.
    Unused,
    /// Every human demo.
    All,
    /// Only the demos whose replay on the Panda succeeded (needs replay labels).
    ReplayFeasible,
}

/// At which noise steps a method trains on a human window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HumanGate {
    /// At every step, as robot windows.
    Every,
    /// At k ≥ k\* of the window, from the noise-level classifier; never when k\* is undefined.
    Kstar,
}

/// How the gated windows become an actor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Procedure {
    /// One policy trained on robot and human windows together.
    Single,
    /// Two policies: one on the human windows runs the high-noise reverse steps, one on the
    /// robot windows the rest (the share is [`MethodConfig::demo_switch`]).
    Chained,
}

/// One method: its data, its gate, its procedure and its space.
#[derive(Clone, Copy, Debug)]
pub struct Recipe {
    pub method: Method,
    /// The CLI, config and report name, e.g. `x-diffusion`.
    pub name: &'static str,
    pub humans: HumanData,
    pub gate: HumanGate,
    pub procedure: Procedure,
    /// The keypoint space the method trains in; `None` for the unified representation.
    pub space: Option<Representation>,
    /// One line for `--help`.
    pub about: &'static str,
}

use HumanData as H;
use HumanGate as G;
use Procedure as P;

/// The method registry, in [`Method`] order: adding a method is a variant and a line here.
#[rustfmt::skip]
pub const RECIPES: &[Recipe] = &[
    Recipe { method: Method::RobotOnly, name: "robot-only", humans: H::Unused, gate: G::Every, procedure: P::Single, space: None, about: "the robot demos alone" },
    Recipe { method: Method::Naive, name: "naive", humans: H::All, gate: G::Every, procedure: P::Single, space: None, about: "robot and human demos alike, at every noise step" },
    Recipe { method: Method::Filtered, name: "filtered", humans: H::ReplayFeasible, gate: G::Every, procedure: P::Single, space: None, about: "as naive, with only the human demos whose replay on the Panda succeeds" },
    Recipe { method: Method::DemoDiffusion, name: "demo-diffusion", humans: H::All, gate: G::Every, procedure: P::Chained, space: None, about: "a human-data policy runs the high-noise steps, a robot one the rest" },
    Recipe { method: Method::PointPolicy, name: "point-policy", humans: H::All, gate: G::Every, procedure: P::Single, space: Some(Representation::Points), about: "as naive, in 3D keypoint space" },
    Recipe { method: Method::MotionTracks, name: "motion-tracks", humans: H::All, gate: G::Every, procedure: P::Single, space: Some(Representation::Tracks), about: "as naive, in two-camera pixel-track space" },
    Recipe { method: Method::XDiffusion, name: "x-diffusion", humans: H::All, gate: G::Kstar, procedure: P::Single, space: None, about: "human windows only at noise steps k ≥ k* (the classifier's)" },
];

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; RECIPES.len()] = {
        let mut all = [Method::RobotOnly; RECIPES.len()];
        let mut i = 0;
        while i < RECIPES.len() {
            all[i] = RECIPES[i].method;
            i += 1;
        }
        all
    };

    /// The method's line of [`RECIPES`].
    pub fn recipe(self) -> &'static Recipe {
        &RECIPES[self as usize]
    }

    /// CLI name, e.g. `x-diffusion`.
    pub fn name(self) -> &'static str {
        self.recipe().name
    }

    /// Does the method learn from human demonstrations?
    pub fn uses_human(self) -> bool {
        self.recipe().humans != HumanData::Unused
    }

    /// Does it need the human demos replayed on the Panda (their `robot_feasible` labels)?
    pub fn needs_replay(self) -> bool {
        self.recipe().humans == HumanData::ReplayFeasible
    }

    /// Does it need k\* (the noise-level classifier)?
    pub fn needs_kstar(self) -> bool {
        self.recipe().gate == HumanGate::Kstar
    }

    /// The human demos the method trains on (and its k\*, if it gates, is computed over).
    pub fn humans_used<'a>(self, human: &[&'a Episode]) -> Result<Vec<&'a Episode>> {
        match self.recipe().humans {
            HumanData::Unused => Ok(Vec::new()),
            HumanData::All => Ok(human.to_vec()),
            HumanData::ReplayFeasible => {
                let mut v = Vec::new();
                for e in human {
                    match e.meta.robot_feasible {
                        None => {
                            return Err(MethodError::NotReplayed {
                                method: self,
                                seed: e.meta.seed,
                            });
                        }
                        Some(true) => v.push(*e),
                        Some(false) => {}
                    }
                }
                Ok(v)
            }
        }
    }

    /// The keypoint space the method trains in, if not the unified one.
    pub fn representation(self) -> Option<Representation> {
        self.recipe().space
    }

    /// The names, in table order.
    pub fn names_list() -> Vec<&'static str> {
        RECIPES.iter().map(|r| r.name).collect()
    }

    /// The names, comma-separated, for messages.
    pub fn names() -> String {
        Self::names_list().join(", ")
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = MethodError;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        RECIPES
            .iter()
            .find(|r| r.name == s)
            .map(|r| r.method)
            .ok_or_else(|| MethodError::UnknownMethod(s.to_string()))
    }
}

impl Serialize for Method {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl clap::ValueEnum for Method {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.recipe().about))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    #[error("unknown method {0:?}; expected one of {names}", names = Method::names())]
    UnknownMethod(String),
    #[error("{method} needs {embodiment} demonstrations, but the dataset has none")]
    NoEpisodes {
        method: Method,
        embodiment: &'static str,
    },
    #[error(
        "{method} needs the robot_feasible label of every human episode; episode {seed} was never replayed (generate with replay)"
    )]
    NotReplayed { method: Method, seed: u64 },
    #[error(
        "demo-diffusion switch {0} must be in (0, 1): the share of reverse steps the human policy runs"
    )]
    BadSwitch(f64),
    #[error("{path}: {problem}")]
    Saved { path: String, problem: String },
    #[error(transparent)]
    Diffusion(#[from] DiffusionError),
    #[error(transparent)]
    Xdiff(#[from] XdiffError),
    #[error(transparent)]
    Keyspace(#[from] KeyspaceError),
    #[error(transparent)]
    Config(#[from] crate::overrides::OverrideError),
}

pub type Result<T> = std::result::Result<T, MethodError>;

/// Settings shared by every method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodConfig {
    /// The policy trainer (network, schedule, steps, seed).
    pub train: TrainConfig,
    /// Demo-diffusion: share of the reverse steps run by the human-data policy (0.6: the
    /// high-noise 60 %).
    pub demo_switch: f64,
    /// X-diffusion: the noise-level classifier.
    pub classifier: ClassifierConfig,
    /// X-diffusion: k\* (τ = 0.5 − ε, noise draws per step).
    pub kstar: KstarConfig,
    /// X-diffusion: further thresholds at which k\* is summarized (not trained on).
    pub report_taus: Vec<f32>,
    /// Which windows the min–max normalizer is fitted on.
    pub norm_source: NormSource,
}

/// The windows the action/state normalizer is fitted on. The normalizer maps the data to the
/// sampler's clip range [−1, 1]; human chunks at a wide gap (3× faster, longer reaches) widen
/// the range when they are included, and the robot's own chunks then use a fraction of it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NormSource {
    /// Every window the method trains on (robot and human); the default.
    #[default]
    All,
    /// The robot windows only: the deployed body's range; human values beyond it fall outside
    /// [−1, 1] in training, and the sampler's clip keeps outputs in the robot's range. Not the
    /// default: with absolute actions it can make the classifier collapse, because a dim that
    /// barely varies over five robot demos blows the human values up (measured in
    /// docs/experiments/study.md).
    Robot,
}

/// `train` with a task's [`PolicyView`]: seen from the grasp point, every keypoint after the
/// proprio is taken relative to the grasp point (`Both`: appended to the recorded ones); the
/// view's execution horizon replaces the profile's.
pub fn for_view(train: TrainConfig, view: PolicyView) -> TrainConfig {
    let obs_frame = match view.keypoints {
        KeypointView::World => ObsFrame::Absolute,
        KeypointView::FromGrasp => ObsFrame::PointsFromGrasp { skip: PROPRIO_DIM },
        KeypointView::Both => ObsFrame::AlsoFromGrasp { skip: PROPRIO_DIM },
    };
    TrainConfig {
        obs_frame,
        horizons: Horizons {
            t_a: view.execute.unwrap_or(train.horizons.t_a),
            ..train.horizons
        },
        ..train
    }
}

impl NormSource {
    /// The normalizer of `robot` and `human` windows under this choice.
    fn fit(self, tc: &TrainConfig, robot: &[Window], human: &[Window]) -> Result<ObsActNormalizer> {
        match self {
            NormSource::Robot if !robot.is_empty() => Ok(tc.fit_normalizer(robot)?),
            _ => {
                let all: Vec<Window> = robot.iter().chain(human).cloned().collect();
                Ok(tc.fit_normalizer(&all)?)
            }
        }
    }
}

impl MethodConfig {
    /// What `train` and `kstar` run with: `profile`'s defaults for a task seen in `view`
    /// ([`for_view`]), seeded with `seed`, then the keys of a config `file` (TOML or JSON, any
    /// subset of the form `method.json` saves), then the `--set KEY=VALUE` overrides in order.
    /// Keys of the policy trainer may leave out the `train.` prefix (`horizons.t_a=8` is
    /// `train.horizons.t_a=8`).
    pub fn resolve(
        profile: diffusion::Profile,
        view: PolicyView,
        seed: u64,
        file: Option<&Path>,
        sets: &[String],
    ) -> Result<Self> {
        let mut cfg = Self::new(TrainConfig {
            seed,
            ..for_view(TrainConfig::profile(profile), view)
        });
        if let Some(f) = file {
            cfg = crate::overrides::apply_file(&cfg, f)?;
        }
        cfg.with_sets(sets)
    }

    /// `self` with `--set KEY=VALUE` overrides applied in order, validated; keys of the policy
    /// trainer may leave out the `train.` prefix.
    pub fn with_sets(self, sets: &[String]) -> Result<Self> {
        let top = serde_json::to_value(&self)
            .ok()
            .and_then(|v| v.as_object().map(|m| m.keys().cloned().collect::<Vec<_>>()))
            .unwrap_or_default();
        let sets: Vec<String> = sets
            .iter()
            .map(|s| {
                let first = s.split(['.', '=']).next().unwrap_or_default().trim();
                if top.iter().any(|k| k == first) {
                    s.clone()
                } else {
                    format!("train.{}", s.trim_start())
                }
            })
            .collect();
        let cfg: Self = crate::overrides::apply(&self, &sets)?;
        cfg.train.validate()?;
        Ok(cfg)
    }

    pub fn new(train: TrainConfig) -> Self {
        let seed = train.seed;
        Self {
            train,
            demo_switch: 0.6,
            classifier: ClassifierConfig {
                seed,
                ..ClassifierConfig::quick()
            },
            kstar: KstarConfig {
                seed,
                ..KstarConfig::default()
            },
            report_taus: vec![0.5, 0.45, 0.4],
            norm_source: NormSource::All,
        }
    }
}

/// What x-diffusion measured before training its policy.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KstarReport {
    /// The rule that gave `kstar`.
    pub rule: KstarRule,
    /// The human k\* distribution that gates training.
    pub summary: KstarSummary,
    /// The robot null's own k\* distribution, by the same rule: held-out robot windows scored
    /// as the humans are. Human k\* ≈ null k\* means the humans pass for robots.
    pub robot_null: KstarSummary,
    /// The human k\* at each of [`MethodConfig::report_taus`] (τ rule, same curves).
    pub by_tau: Vec<KstarSummary>,
    /// `[K]`: the cross-fitted classifiers' balanced held-out accuracy at each k (linear
    /// between the steps of `classifier.ks`).
    pub accuracy_by_k: Vec<f64>,
    /// What the cross-fitted classifiers measured (recalls, mean P(robot), failure).
    pub classifier: ClassifierSummary,
    /// Set when the classifier failed: what x-diffusion trained on instead.
    pub fallback: Option<String>,
    /// k\* per human window, in window order (`None`: never robot-like, never trained on).
    pub kstar: Vec<Option<u16>>,
    /// k\* per held-out robot window, by the same rule: the null's own distribution, whole
    /// (empty in reports cached before it was kept).
    #[serde(default)]
    pub robot_null_kstar: Vec<Option<u16>>,
    pub classifier_s: f64,
    pub kstar_s: f64,
}

/// `values` measured at the steps `ks`, linearly interpolated onto `0..k_steps`.
fn on_every_step(ks: &[usize], values: &[f64], k_steps: usize) -> Vec<f64> {
    (0..k_steps)
        .map(|k| {
            let j = ks.partition_point(|&g| g < k);
            match (j.checked_sub(1), ks.get(j)) {
                (_, Some(&g)) if g == k => values[j],
                (Some(i), Some(&g)) => {
                    let t = (k - ks[i]) as f64 / (g - ks[i]) as f64;
                    values[i] + t * (values[j] - values[i])
                }
                _ => values
                    .get(j.min(values.len().saturating_sub(1)))
                    .copied()
                    .unwrap_or(0.0),
            }
        })
        .collect()
}

/// X-diffusion's k\* for a dataset, exactly as [`train`] computes it (same windows and
/// normalizer), without training the policy. Also returns the human windows' episode index
/// and frame, so that k\* can be stored with the episodes.
pub fn kstar_for(
    robot: &[&Episode],
    human: &[&Episode],
    cfg: &MethodConfig,
) -> Result<(KstarReport, Vec<(usize, usize)>)> {
    for (eps, embodiment) in [(robot, "robot"), (human, "human")] {
        if eps.is_empty() {
            return Err(MethodError::NoEpisodes {
                method: Method::XDiffusion,
                embodiment,
            });
        }
    }
    let rw = windows_of(&cfg.train, robot)?;
    let hw = windows_of(&cfg.train, human)?;
    let norm = cfg.norm_source.fit(&cfg.train, &rw, &hw)?;
    let r = compute_kstar(cfg, &rw, &hw, &norm)?;
    Ok((r, hw.iter().map(|w| (w.episode, w.current)).collect()))
}

/// Cross-fits the classifier on robot + human windows ([`crossfit::cross_fit`]) and returns
/// k\* per human window, with the robot null's own k\* beside it. The classifier is told the
/// trainer's frames (which dims its motion augmentation turns as points, which as vectors),
/// and with `classifier.keypoints` off it reads every state frame cut to its proprio.
pub fn compute_kstar(
    cfg: &MethodConfig,
    robot: &[Window],
    human: &[Window],
    norm: &ObsActNormalizer,
) -> Result<KstarReport> {
    let schedule = diffusion::NoiseSchedule::new(cfg.train.schedule, diffusion::K)?;
    let kc = &cfg.kstar;
    let mut classifier = ClassifierConfig {
        frames: WindowFrames {
            obs: cfg.train.obs_frame,
            action: cfg.train.action_frame,
        },
        ..cfg.classifier.clone()
    };
    let fit = if classifier.keypoints {
        crossfit::cross_fit(&classifier, kc, robot, human, norm, &schedule)?
    } else {
        // The proprio leads every state frame, whatever the frame of the keypoints after it.
        classifier.frames.obs = ObsFrame::Absolute;
        let t_o = cfg.train.horizons.t_o;
        let (robot, human) = (proprio_windows(robot, t_o), proprio_windows(human, t_o));
        let norm = ObsActNormalizer {
            obs: norm.obs.leading(PROPRIO_DIM),
            action: norm.action.clone(),
        };
        crossfit::cross_fit(&classifier, kc, &robot, &human, &norm, &schedule)?
    };
    let t1 = Instant::now();
    let ks = &fit.summary.ks;
    let rule_of = |curves: &[Vec<f32>]| -> Vec<Option<u16>> {
        match kc.rule {
            KstarRule::RobotNull => {
                let level = kc.null_level(&fit.robot);
                curves
                    .iter()
                    .map(|c| kstar::kstar_vs_null(c, &level, ks))
                    .collect()
            }
            KstarRule::Tau => curves
                .iter()
                .map(|c| kstar::kstar_tau_on_grid(c, kc.tau(), ks))
                .collect(),
        }
    };
    let null = rule_of(&fit.robot);
    let (human_k, fallback) = if fit.summary.failed {
        // Human data the classifier could not vet is never trained on.
        (vec![None; human.len()], Some("robot-only".to_string()))
    } else {
        (rule_of(&fit.human), None)
    };
    let k_steps = diffusion::K;
    let tau_summary = |t: f32| {
        let v: Vec<Option<u16>> = fit
            .human
            .iter()
            .map(|c| kstar::kstar_tau_on_grid(c, t, ks))
            .collect();
        kstar::summarize(&v, t, k_steps)
    };
    let level_tau = match kc.rule {
        KstarRule::RobotNull => f32::NAN,
        KstarRule::Tau => kc.tau(),
    };
    Ok(KstarReport {
        rule: kc.rule,
        summary: kstar::summarize(&human_k, level_tau, k_steps),
        robot_null: kstar::summarize(&null, level_tau, k_steps),
        by_tau: cfg.report_taus.iter().map(|&t| tau_summary(t)).collect(),
        accuracy_by_k: on_every_step(ks, &fit.summary.accuracy_by_k, k_steps),
        classifier_s: fit.summary.fit_s,
        kstar_s: fit.summary.curves_s + t1.elapsed().as_secs_f64(),
        classifier: fit.summary,
        fallback,
        kstar: human_k,
        robot_null_kstar: null,
    })
}

/// What a method's training did, for logs and study results.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct MethodReport {
    pub method: String,
    pub robot_episodes: usize,
    pub human_episodes: usize,
    /// Human episodes whose windows entered training (all, the feasible ones, or none).
    pub human_episodes_used: usize,
    pub robot_windows: usize,
    pub human_windows: usize,
    /// Expected share of a human window's (window, k) pairs that count: `(K − k*)/K`
    /// averaged over human windows (1 for naive, 0 for never-admitted windows).
    pub human_admitted_share: f64,
    pub final_loss: f32,
    pub train_steps: u64,
    pub train_s: f64,
    /// Share of the policy's batch slots that held robot windows (the last policy fitted).
    #[serde(default)]
    pub robot_slot_share: f64,
    /// X-diffusion only.
    pub kstar: Option<KstarReport>,
}

/// A trained method, ready for rollouts.
// One actor lives per evaluation, so the size difference of the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum TrainedActor {
    One(Policy),
    /// Demo-diffusion: `high` runs the reverse steps `t ≥ switch_k`, `low` the rest.
    Chained {
        high: Box<Policy>,
        low: Box<Policy>,
        switch_k: u16,
    },
    /// Point-policy and motion-tracks: a policy in keypoint space behind the unified interface.
    Keyspace(Box<KeyspaceActor>),
}

impl TrainedActor {
    /// The policy that produces the final, clean chunk.
    fn last(&self) -> &Policy {
        match self {
            Self::One(p) => p,
            Self::Chained { low, .. } => low,
            Self::Keyspace(k) => k.policy(),
        }
    }
}

impl ChunkActor for TrainedActor {
    fn horizons(&self) -> Horizons {
        self.last().horizons()
    }
    fn shape(&self) -> NetShape {
        match self {
            Self::Keyspace(k) => k.shape(),
            _ => self.last().shape(),
        }
    }
    fn noise_len(&self) -> usize {
        match self {
            Self::Keyspace(k) => k.noise_len(),
            _ => self.shape().chunk_len(),
        }
    }
    fn grip(&self) -> GripAction {
        match self {
            Self::Keyspace(_) => GripAction::Measured,
            _ => self.last().grip(),
        }
    }
    fn chunks(&self, obs: &[f32], noise: Vec<f32>, b: usize) -> diffusion::Result<Vec<f32>> {
        match self {
            Self::One(p) => p.chunks(obs, noise, b),
            Self::Keyspace(k) => k.chunks(obs, noise, b),
            Self::Chained {
                high,
                low,
                switch_k,
            } => {
                // Both policies share one normalizer (fit on robot + human windows), so the
                // partly denoised chunk means the same to both.
                let cond = low.normalize_obs(obs)?;
                let k_top = (low.schedule().len() - 1) as u16;
                let mut rng = <chacha20::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
                let x = high.denoise_range(&cond, noise, b, k_top, *switch_k, &mut rng)?;
                let mut out = low.denoise_range(&cond, x, b, switch_k - 1, 0, &mut rng)?;
                low.decode(&mut out, obs);
                Ok(out)
            }
        }
    }
}

/// The file that says which method a checkpoint directory holds.
pub const METHOD_FILE: &str = "method.json";

/// Written next to the weights: enough to rebuild the actor and to evaluate it on its task.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MethodMeta {
    pub method: Method,
    pub task: String,
    pub gap: f32,
    /// Demo-diffusion only: weights in `high/` and `low/`.
    pub switch_k: Option<u16>,
    /// Point-policy and motion-tracks: the keypoint space the weights are in (absent in files
    /// of the unified methods).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub representation: Option<Representation>,
    pub report: MethodReport,
}

/// The file beside [`METHOD_FILE`] that holds the resolved [`MethodConfig`] a method was
/// trained with: `xdiff train --config DIR/config.json` trains it again.
pub const CONFIG_FILE: &str = "config.json";

impl TrainedActor {
    /// Loads what [`train`] saved into `dir`.
    pub fn load(dir: &Path) -> Result<(Self, MethodMeta)> {
        let path = dir.join(METHOD_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| MethodError::Saved {
            path: path.display().to_string(),
            problem: e.to_string(),
        })?;
        let meta: MethodMeta = serde_json::from_str(&text).map_err(|e| MethodError::Saved {
            path: path.display().to_string(),
            problem: e.to_string(),
        })?;
        let actor = match (meta.switch_k, meta.representation) {
            (Some(switch_k), _) => {
                let (high, low) = (
                    Policy::load(&dir.join("high"))?,
                    Policy::load(&dir.join("low"))?,
                );
                // The high policy runs steps ≥ switch_k and the low one the rest: both parts
                // must be non-empty, and the two must denoise the same chunks.
                let k = low.schedule().len();
                if !(1..k).contains(&usize::from(switch_k)) || high.schedule().len() != k {
                    return Err(MethodError::Saved {
                        path: path.display().to_string(),
                        problem: format!(
                            "switch_k {switch_k} must be in 1..{k}, with both policies on {k} steps"
                        ),
                    });
                }
                if high.shape() != low.shape() || high.horizons() != low.horizons() {
                    return Err(MethodError::Saved {
                        path: path.display().to_string(),
                        problem: "high/ and low/ hold policies of different shapes".into(),
                    });
                }
                Self::Chained {
                    high: Box::new(high),
                    low: Box::new(low),
                    switch_k,
                }
            }
            (None, Some(repr)) => {
                Self::Keyspace(Box::new(KeyspaceActor::new(Policy::load(dir)?, repr)?))
            }
            (None, None) => Self::One(Policy::load(dir)?),
        };
        Ok((actor, meta))
    }
}

/// Windows of a set of episodes (all one embodiment).
fn windows_of(cfg: &TrainConfig, eps: &[&Episode]) -> Result<Vec<Window>> {
    let data: Vec<_> = eps
        .iter()
        .map(|e| match cfg.grip {
            GripAction::Measured => from_episode(e),
            GripAction::Command => with_grip_commands(from_episode(e)),
        })
        .collect();
    Ok(cfg.windows(&data)?)
}

/// Windows of a set of episodes in a keypoint space (`cfg` already in that space).
fn keyspace_windows_of(cfg: &TrainConfig, codec: &Codec, eps: &[&Episode]) -> Result<Vec<Window>> {
    let data = eps
        .iter()
        .map(|e| codec.episode_data(e))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok(cfg.windows(&data)?)
}

/// Robot and human episodes of a dataset, in dataset order.
pub fn split(episodes: &[Episode]) -> (Vec<&Episode>, Vec<&Episode>) {
    episodes
        .iter()
        .partition(|e| e.meta.embodiment == Embodiment::Robot)
}

/// What a method trains on, fixed before any optimizer step: the windows (raw units), each
/// window's gate, the normalizer and the trainer settings. Two cells whose `Prepared` values
/// have the same [`Prepared::fingerprint`] train bit-identical policies (the trainer is a pure
/// function of these), which is how the study trains filtered at g = 0 (every demo feasible)
/// or x-diffusion with every k\* = 0 once, as naive.
pub struct Prepared {
    method: Method,
    repr: Option<Representation>,
    train: TrainConfig,
    robot_windows: Vec<Window>,
    human_windows: Vec<Window>,
    human_gate: Vec<Option<u16>>,
    norm: ObsActNormalizer,
    /// Demo-diffusion: the step its human policy hands over to the robot one.
    switch_k: Option<u16>,
    report: MethodReport,
    /// The configuration it was prepared from, saved beside the weights.
    config: MethodConfig,
}

/// Chooses `method`'s windows and gates from `robot` and `human` episodes. X-diffusion trains
/// its classifier and computes k\* here, unless `kstar` (k\* per human window) is given.
pub fn prepare(
    method: Method,
    robot: &[&Episode],
    human: &[&Episode],
    cfg: &MethodConfig,
    kstar: Option<Vec<Option<u16>>>,
) -> Result<Prepared> {
    if robot.is_empty() {
        return Err(MethodError::NoEpisodes {
            method,
            embodiment: "robot",
        });
    }
    if method.uses_human() && human.is_empty() {
        return Err(MethodError::NoEpisodes {
            method,
            embodiment: "human",
        });
    }
    // The keypoint baselines train the same trainer on keypoint windows, with the settings
    // translated to that space (`Representation::train_config`).
    let repr = method.representation();
    let tc = repr.map_or_else(|| cfg.train.clone(), |r| r.train_config(&cfg.train));
    let recipe = method.recipe();
    let used = method.humans_used(human)?;
    let (rw, hw) = match repr {
        Some(r) => {
            let codec = Codec::new(r);
            (
                keyspace_windows_of(&tc, &codec, robot)?,
                keyspace_windows_of(&tc, &codec, &used)?,
            )
        }
        None => (windows_of(&tc, robot)?, windows_of(&tc, &used)?),
    };
    // One normalizer over every window the method sees, so that chained policies (and the
    // classifier) read chunks the same way.
    let norm = cfg.norm_source.fit(&tc, &rw, &hw)?;
    let k = diffusion::K as u16;
    let mut kreport = None;
    let human_gate: Vec<Option<u16>> = match recipe.gate {
        HumanGate::Kstar => match kstar {
            Some(g) if g.len() == hw.len() => g,
            Some(g) => {
                return Err(MethodError::Diffusion(DiffusionError::data(
                    "kstar",
                    format!("{} values for {} human windows", g.len(), hw.len()),
                )));
            }
            None => {
                let r = compute_kstar(cfg, &rw, &hw, &norm)?;
                let g = r.kstar.clone();
                kreport = Some(r);
                g
            }
        },
        HumanGate::Every => vec![Some(0); hw.len()],
    };
    let switch_k = match recipe.procedure {
        Procedure::Chained => {
            if !(cfg.demo_switch > 0.0 && cfg.demo_switch < 1.0) {
                return Err(MethodError::BadSwitch(cfg.demo_switch));
            }
            Some(
                ((k as f64) * (1.0 - cfg.demo_switch))
                    .round()
                    .clamp(1.0, k as f64 - 1.0) as u16,
            )
        }
        Procedure::Single => None,
    };
    let report = MethodReport {
        method: method.name().into(),
        robot_episodes: robot.len(),
        human_episodes: human.len(),
        human_episodes_used: used.len(),
        robot_windows: rw.len(),
        human_windows: hw.len(),
        human_admitted_share: if hw.is_empty() {
            0.0
        } else {
            human_gate
                .iter()
                .map(|g| g.map_or(0.0, |m| (k.saturating_sub(m)) as f64 / k as f64))
                .sum::<f64>()
                / hw.len() as f64
        },
        kstar: kreport,
        ..Default::default()
    };
    Ok(Prepared {
        method,
        repr,
        train: tc,
        robot_windows: rw,
        human_windows: hw,
        human_gate,
        norm,
        switch_k,
        report,
        config: cfg.clone(),
    })
}

impl Prepared {
    /// 32 hex digits (FNV-1a/128) over everything the trained networks depend on: the training
    /// procedure (one gated policy, or demo-diffusion's two, in which space), the trainer
    /// settings, the normalizer, and every window's values, source and gate. The method's name
    /// is left out on purpose: methods that end up with the same inputs share the fingerprint.
    pub fn fingerprint(&self) -> String {
        let mut h = crate::hash::Fnv128::new();
        let head = serde_json::json!({
            "procedure": if self.switch_k.is_some() { "chained" } else { "single" },
            "representation": self.repr,
            "switch_k": self.switch_k,
            "train": self.train,
            "norm": self.norm,
        });
        h.write(crate::hash::canonical_json(&head).as_bytes());
        for (windows, robot) in [(&self.robot_windows, true), (&self.human_windows, false)] {
            h.write(&(windows.len() as u64).to_le_bytes());
            for (i, w) in windows.iter().enumerate() {
                let gate = if robot { Some(0) } else { self.human_gate[i] };
                h.write(&[robot as u8]);
                h.write(&gate.map_or(u32::MAX, u32::from).to_le_bytes());
                for v in [w.episode as u64, w.tag as u64, w.current as u64] {
                    h.write(&v.to_le_bytes());
                }
                for x in w.obs.iter().chain(&w.actions) {
                    h.write(&x.to_bits().to_le_bytes());
                }
            }
        }
        format!("{:032x}", h.finish())
    }

    /// What is known before training (window counts, admitted share, the k\* report).
    pub fn report(&self) -> &MethodReport {
        &self.report
    }

    /// Fits the policy (or demo-diffusion's two). When `out` is given, the weights, their
    /// configs and [`METHOD_FILE`] are written there atomically.
    pub fn train(
        self,
        task: &str,
        gap: f32,
        out: Option<&Path>,
        progress: bool,
    ) -> Result<(TrainedActor, MethodReport)> {
        let t0 = Instant::now();
        let (tc, norm, mut report) = (&self.train, &self.norm, self.report);
        let fit =
            |set: TrainSet, dir: Option<&Path>, report: &mut MethodReport| -> Result<Policy> {
                let mut tr = Trainer::new(tc.clone(), &set, norm.clone())?;
                let r = tr.train(dir, progress)?;
                report.final_loss = r.final_loss;
                report.robot_slot_share = r.robot_slot_share;
                report.train_steps += r.steps;
                Ok(tr.into_policy())
            };
        let sub = |name: &str| out.map(|d| d.join(name));
        let (rw, hw) = (self.robot_windows, self.human_windows);
        let actor = match self.switch_k {
            Some(switch_k) => {
                let high = fit(TrainSet::ungated(hw), sub("high").as_deref(), &mut report)?;
                let low = fit(TrainSet::ungated(rw), sub("low").as_deref(), &mut report)?;
                TrainedActor::Chained {
                    high: Box::new(high),
                    low: Box::new(low),
                    switch_k,
                }
            }
            None => {
                let set = TrainSet::cotrain(rw, hw, self.human_gate);
                let policy = fit(set, out, &mut report)?;
                match self.repr {
                    Some(r) => TrainedActor::Keyspace(Box::new(KeyspaceActor::new(policy, r)?)),
                    None => TrainedActor::One(policy),
                }
            }
        };
        report.train_s = t0.elapsed().as_secs_f64();
        if let Some(dir) = out {
            let meta = MethodMeta {
                method: self.method,
                task: task.to_string(),
                gap,
                switch_k: self.switch_k,
                representation: self.repr,
                report: report.clone(),
            };
            let config = serde_json::to_vec_pretty(&self.config).expect("configs serialize");
            crate::fsutil::write_atomic(dir.join(CONFIG_FILE), &config)
                .map_err(DiffusionError::from)?;
            let json = serde_json::to_vec_pretty(&meta).expect("method meta serializes");
            crate::fsutil::write_atomic(dir.join(METHOD_FILE), &json)
                .map_err(DiffusionError::from)?;
        }
        Ok((actor, report))
    }
}

/// Trains `method` on `robot` and `human` episodes: [`prepare`], then [`Prepared::train`].
/// X-diffusion first trains its classifier and computes k\* (or takes `kstar`, k\* per human
/// window, precomputed). When `out` is given, the weights, their configs and [`METHOD_FILE`]
/// are written there atomically.
#[allow(clippy::too_many_arguments)]
pub fn train(
    method: Method,
    robot: &[&Episode],
    human: &[&Episode],
    cfg: &MethodConfig,
    kstar: Option<Vec<Option<u16>>>,
    task: &str,
    gap: f32,
    out: Option<&Path>,
    progress: bool,
) -> Result<(TrainedActor, MethodReport)> {
    let t0 = Instant::now();
    let (actor, mut report) =
        prepare(method, robot, human, cfg, kstar)?.train(task, gap, out, progress)?;
    // Include the classifier and k* time, as before the split.
    report.train_s = t0.elapsed().as_secs_f64();
    Ok((actor, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_norm_source_maps_robot_windows_into_the_clip_range_and_humans_beyond() {
        let tc = TrainConfig {
            identity_dims: Vec::new(),
            ..TrainConfig::quick()
        };
        let h = tc.horizons;
        // One state dim, one action dim; robot actions in [0, 1], human ones in [0, 3].
        let window = |scale: f32| Window {
            obs: vec![0.5 * scale; h.t_o],
            actions: (0..h.t_p)
                .map(|t| scale * t as f32 / (h.t_p - 1) as f32)
                .collect(),
            episode: 0,
            tag: 0,
            current: 0,
        };
        let (robot, human) = (vec![window(1.0)], vec![window(3.0)]);
        let top = |n: &ObsActNormalizer, w: &Window| {
            let mut a = w.actions.clone();
            n.action.normalize(&mut a);
            a.into_iter().fold(f32::MIN, f32::max)
        };
        let by_robot = NormSource::Robot.fit(&tc, &robot, &human).unwrap();
        assert!((top(&by_robot, &robot[0]) - 1.0).abs() < 1e-5);
        assert!(
            (top(&by_robot, &human[0]) - 5.0).abs() < 1e-4,
            "3× the range"
        );
        let by_all = NormSource::All.fit(&tc, &robot, &human).unwrap();
        assert!((top(&by_all, &human[0]) - 1.0).abs() < 1e-5);
        assert!(
            top(&by_all, &robot[0]) < -0.3,
            "robot squeezed into a third"
        );
        // No robot windows (a human-only fit): the robot choice falls back to all.
        assert_eq!(
            NormSource::Robot.fit(&tc, &[], &human).unwrap(),
            tc.fit_normalizer(&human).unwrap()
        );
    }

    #[test]
    fn method_names_round_trip() {
        for (i, m) in Method::ALL.into_iter().enumerate() {
            assert_eq!(m as usize, i, "RECIPES is in Method order");
            assert_eq!(m.recipe().method, m);
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
            assert_eq!(
                serde_json::to_string(&m).unwrap(),
                format!("\"{}\"", m.name())
            );
        }
        assert!(matches!(
            "xdiffusion".parse::<Method>(),
            Err(MethodError::UnknownMethod(_))
        ));
    }
}
