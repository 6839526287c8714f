//! The study configuration: the grid (tasks × gaps × methods × seeds, × robot-demo counts when
//! `data.robot_demos` is a list) and every knob a cell uses. Profiles are TOML files embedded
//! in the binary (`studies/quick.toml`, `studies/paper.toml`); a user copies one, edits it and
//! passes it with `--config FILE`.
//!
//! Validation names the file and the dotted field (`train.lr`), so a typo in a 40-line file
//! is found at once.

use super::StudyError;
use crate::diffusion::{
    DenoiserConfig, MlpConfig, SamplerConfig, SamplerKind, TrainConfig, UnetConfig,
};
use crate::limits::{
    Limit, MAX_BATCH, MAX_DEMOS, MAX_DRAWS, MAX_PARALLEL_CELLS, MAX_ROLLOUTS, MAX_STEPS, MAX_WIDTH,
};
use crate::method::{self, Method, MethodConfig};
use crate::task::PolicyView;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Training seeds stay below this (test seeds start here, docs/design.md §11).
pub const SEED_LIMIT: u64 = crate::eval::FIRST_TEST_SEED;

const QUICK: &str = include_str!("../../studies/quick.toml");
const PAPER: &str = include_str!("../../studies/paper.toml");

/// A whole study. Field docs give units and ranges; the embedded profiles say why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// Profile name, recorded in the outputs.
    pub name: String,
    /// Task names (`task::NAMES`), in table order.
    pub tasks: Vec<String>,
    /// Gap levels g ∈ [0, 1].
    pub gaps: Vec<f32>,
    /// Methods ([`crate::method::RECIPES`] names), in table order.
    pub methods: Vec<Method>,
    /// Training seeds per (task, gap, method): `base_seed .. base_seed + seeds`.
    pub seeds: u64,
    /// First training seed.
    #[serde(default)]
    pub base_seed: u64,
    pub data: DataConfig,
    pub train: TrainKnobs,
    pub classifier: ClassifierConfig,
    pub kstar: KstarConfig,
    pub eval: EvalConfig,
    pub run: RunConfig,
    #[serde(default)]
    pub report: ReportConfig,
}

/// Demonstrations per cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Robot demos (each ≥ 1; the paper uses 5): one count, or a list of counts that makes
    /// the count a study axis.
    pub robot_demos: RobotDemos,
    /// Human demos (≥ 0; the paper uses 100).
    pub human_demos: usize,
}

impl DataConfig {
    /// The data of one cell given its robot-demo count: a single count, so a study with one
    /// count gets back its own `data` table.
    pub fn with_robot_demos(&self, n: usize) -> DataConfig {
        DataConfig {
            robot_demos: RobotDemos::One(n),
            human_demos: self.human_demos,
        }
    }
}

/// `data.robot_demos`: `5` (one count) or `[5, 10, 20, 40]` (a study axis). Serializes as it
/// was written, so `config.toml` reads back equal.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub enum RobotDemos {
    /// One count. Cells carry no count of their own: cells, ids and outputs are those of a
    /// study without the axis.
    One(usize),
    /// The counts of the axis, in table order; the first is the primary count. Every cell
    /// carries its count ([`super::Cell::robot_demos`]).
    Axis(Vec<usize>),
}

impl RobotDemos {
    /// The counts, in config order.
    pub fn counts(&self) -> &[usize] {
        match self {
            RobotDemos::One(n) => std::slice::from_ref(n),
            RobotDemos::Axis(v) => v,
        }
    }

    /// The count the claims, the gap tables and the gap plots use: the first listed (0 only
    /// for an empty list, which validation refuses).
    pub fn primary(&self) -> usize {
        self.counts().first().copied().unwrap_or(0)
    }

    /// What a cell's `robot_demos` is, per grid point: `[None]` for one count, `Some(n)` for
    /// each count of an axis.
    pub fn cell_values(&self) -> Vec<Option<usize>> {
        match self {
            RobotDemos::One(_) => vec![None],
            RobotDemos::Axis(v) => v.iter().map(|&n| Some(n)).collect(),
        }
    }
}

impl std::fmt::Display for RobotDemos {
    /// As in the TOML: `5`, or `[5, 10, 20]`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RobotDemos::One(n) => write!(f, "{n}"),
            RobotDemos::Axis(v) => write!(f, "{v:?}"),
        }
    }
}

impl<'de> Deserialize<'de> for RobotDemos {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Counts;
        impl<'de> serde::de::Visitor<'de> for Counts {
            type Value = RobotDemos;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a robot-demo count or a list of counts (`5` or `[5, 10, 20, 40]`)")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<RobotDemos, E> {
                // Beyond usize is beyond every limit: validation names it.
                Ok(RobotDemos::One(usize::try_from(n).unwrap_or(usize::MAX)))
            }
            fn visit_i64<E: serde::de::Error>(self, n: i64) -> Result<RobotDemos, E> {
                u64::try_from(n)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(n), &self))
                    .and_then(|n| self.visit_u64(n))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<RobotDemos, A::Error> {
                let mut v = Vec::new();
                while let Some(n) = seq.next_element::<usize>()? {
                    v.push(n);
                }
                Ok(RobotDemos::Axis(v))
            }
        }
        d.deserialize_any(Counts)
    }
}

/// The denoiser network of the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DenoiserKind {
    /// Residual MLP with FiLM: a few ms per step.
    Mlp,
    /// ConditionalUnet1D: hundreds of ms per step on CPU.
    Unet,
}

impl std::fmt::Display for DenoiserKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DenoiserKind::Mlp => "mlp",
            DenoiserKind::Unet => "unet",
        })
    }
}

/// Policy training knobs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainKnobs {
    /// Trainer profile (`quick` | `paper`) the other knobs refine.
    pub profile: crate::diffusion::Profile,
    /// Optimizer steps (≥ 1).
    pub steps: u64,
    /// Network kind.
    pub denoiser: DenoiserKind,
    /// MLP width, or the U-Net's first-level channels (≥ 1).
    pub hidden: usize,
    /// Peak learning rate (> 0).
    pub lr: f64,
    /// Batch size (≥ 1).
    pub batch_size: usize,
    /// How co-training batches split between the bodies (`TrainConfig::robot_share`).
    #[serde(default)]
    pub batch_mix: BatchMix,
    /// Windows the normalizer is fitted on: `all` (robot and human) or `robot`
    /// (`method::NormSource`).
    #[serde(default)]
    pub normalize_on: crate::method::NormSource,
    /// Any other setting of the method configuration, applied after the knobs above: the
    /// `KEY=VALUE` strings of `xdiff train --set` (`["horizons.t_a=8", "kstar.draws=32"]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
}

/// How a co-training batch splits between robot and human windows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchMix {
    /// Half the (unmasked) objective from each body: the paper's loss, a sum of one
    /// expectation over the robot data and one over the human data.
    #[default]
    Balanced,
    /// Every window alike, so each body's share follows its window count.
    Proportional,
}

impl BatchMix {
    /// The trainer's `robot_share`.
    pub fn robot_share(self) -> Option<f64> {
        match self {
            BatchMix::Balanced => Some(0.5),
            BatchMix::Proportional => None,
        }
    }
}

/// The embodiment classifier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Optimizer steps (≥ 1).
    pub steps: u64,
    /// Noise draws averaged per k (≥ 1).
    pub draws: usize,
}

/// The k* threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KstarConfig {
    /// The rule that gates training: `robot-null` (the default) or `tau`.
    #[serde(default)]
    pub rule: crate::xdiff::kstar::KstarRule,
    /// q of the robot null, in (0, 0.5].
    #[serde(default = "default_null_quantile")]
    pub null_quantile: f32,
    /// Cross-fitting folds (≥ 3).
    #[serde(default = "default_folds")]
    pub folds: usize,
    /// Curves every `k_stride` steps (≥ 1).
    #[serde(default = "default_k_stride")]
    pub k_stride: usize,
    /// ε in τ = 0.5 − ε, in [0, 0.5), for the τ rule.
    pub tau_eps: f64,
    /// Thresholds of the sensitivity table, each in (0, 1).
    pub taus: Vec<f64>,
}

fn default_null_quantile() -> f32 {
    crate::xdiff::kstar::KstarConfig::default().null_quantile
}
fn default_folds() -> usize {
    crate::xdiff::kstar::KstarConfig::default().folds
}
fn default_k_stride() -> usize {
    crate::xdiff::kstar::KstarConfig::default().k_stride
}

/// Whether two thresholds are the same τ: they are parsed from text and computed as 0.5 − ε,
/// so equality allows for rounding.
pub(crate) fn same_tau(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

impl KstarConfig {
    /// The threshold the method trains with.
    pub fn tau(&self) -> f64 {
        0.5 - self.tau_eps
    }
}

/// Evaluation on the Panda.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Test rollouts per cell (≥ 1).
    pub rollouts: usize,
    /// DDIM steps (1..=100).
    pub ddim_steps: usize,
}

/// How the harness runs; never changes results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Cells in flight at once (≥ 1).
    pub parallel_cells: usize,
}

/// What the report shows; never changes cell results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportConfig {
    /// Gap of the paper-style table (the nearest grid gap is used).
    pub table_gap: f32,
    /// Claim 5's equivalence margin: human and robot-null median k\* within this many steps.
    #[serde(default = "default_kstar_margin")]
    pub kstar_margin: f64,
    /// Resamples of every bootstrap of the claims (≥ 100).
    #[serde(default = "default_bootstrap_draws")]
    pub bootstrap_draws: usize,
}

fn default_kstar_margin() -> f64 {
    10.0
}
fn default_bootstrap_draws() -> usize {
    2000
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self {
            table_gap: 0.5,
            kstar_margin: default_kstar_margin(),
            bootstrap_draws: default_bootstrap_draws(),
        }
    }
}

/// Command-line overrides of the grid (`--tasks`, `--gaps`, `--methods`, `--seeds`, `--seed`).
#[derive(Clone, Debug, Default)]
pub struct GridOverrides {
    pub tasks: Option<Vec<String>>,
    pub gaps: Option<Vec<f32>>,
    pub methods: Option<Vec<Method>>,
    pub seeds: Option<u64>,
    pub base_seed: Option<u64>,
}

fn invalid(file: &str, field: &str, problem: impl Into<String>) -> StudyError {
    StudyError::Invalid {
        file: file.to_string(),
        field: field.to_string(),
        problem: problem.into(),
    }
}

impl StudyConfig {
    /// The quick profile (`studies/quick.toml`).
    pub fn quick() -> Self {
        Self::from_toml(QUICK, "studies/quick.toml (embedded)").expect("embedded profile is valid")
    }

    /// The paper profile (`studies/paper.toml`).
    pub fn paper() -> Self {
        Self::from_toml(PAPER, "studies/paper.toml (embedded)").expect("embedded profile is valid")
    }

    /// The TOML text of an embedded profile, for users to copy.
    pub fn embedded_text(profile: &str) -> Option<&'static str> {
        match profile {
            "quick" => Some(QUICK),
            "paper" => Some(PAPER),
            _ => None,
        }
    }

    /// Parses and validates TOML; `file` names the source in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, StudyError> {
        let cfg: Self = toml::from_str(text).map_err(|e| StudyError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// Loads a user's config file.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::Io {
            path: path.to_path_buf(),
            op: "read",
            message: e.to_string(),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The resolved configuration as TOML (what `config.toml` holds, loadable again).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a study config always serializes")
    }

    /// Applies command-line overrides and validates the result; errors name the flag.
    pub fn with_overrides(mut self, o: &GridOverrides) -> Result<Self, StudyError> {
        if let Some(t) = &o.tasks {
            self.tasks = t.clone();
        }
        if let Some(g) = &o.gaps {
            self.gaps = g.clone();
        }
        if let Some(m) = &o.methods {
            self.methods = m.clone();
        }
        if let Some(s) = o.seeds {
            self.seeds = s;
        }
        if let Some(s) = o.base_seed {
            self.base_seed = s;
        }
        self.validate("command line (--tasks/--gaps/--methods/--seeds/--seed)")?;
        Ok(self)
    }

    /// Range and name checks; `file` names the source in errors.
    pub fn validate(&self, file: &str) -> Result<(), StudyError> {
        let bad = |field: &str, problem: String| Err(invalid(file, field, problem));
        if self.name.trim().is_empty() {
            return bad("name", "must not be empty".into());
        }
        check_names(file, "tasks", &self.tasks, &crate::task::NAMES)?;
        let methods: Vec<&str> = self.methods.iter().map(|m| m.name()).collect();
        check_names(
            file,
            "methods",
            &methods,
            &crate::method::Method::names_list(),
        )?;
        check_axis(file, "gaps", "gap level", &self.gaps, |field, g| {
            if (0.0..=1.0).contains(g) {
                Ok(())
            } else {
                Err(invalid(file, field, format!("must be in [0, 1], got {g}")))
            }
        })?;
        if self.seeds == 0 {
            return bad("seeds", "must be ≥ 1".into());
        }
        if self
            .base_seed
            .checked_add(self.seeds)
            .is_none_or(|e| e > SEED_LIMIT)
        {
            return bad(
                "base_seed",
                format!(
                    "training seeds {}..{} must stay below {SEED_LIMIT} (the test seeds)",
                    self.base_seed,
                    self.base_seed.saturating_add(self.seeds)
                ),
            );
        }
        let robot_count = |field: &str, &n: &usize| {
            if n == 0 {
                return Err(invalid(file, field, "must be ≥ 1"));
            }
            within(file, field, MAX_DEMOS, n)
        };
        match &self.data.robot_demos {
            RobotDemos::One(n) => robot_count("data.robot_demos", n)?,
            RobotDemos::Axis(v) => check_axis(file, "data.robot_demos", "count", v, robot_count)?,
        }
        within(file, "data.human_demos", MAX_DEMOS, self.data.human_demos)?;
        within(file, "train.steps", MAX_STEPS, self.train.steps)?;
        within(file, "train.hidden", MAX_WIDTH, self.train.hidden)?;
        if self.train.denoiser == DenoiserKind::Unet {
            // The U-Net's levels are hidden, 2·hidden and 4·hidden wide (`Self::method_config`).
            within(
                file,
                "train.hidden",
                MAX_WIDTH,
                self.train.hidden.saturating_mul(4),
            )?;
        }
        if !(self.train.lr > 0.0 && self.train.lr.is_finite()) {
            return bad(
                "train.lr",
                format!("must be a positive number, got {}", self.train.lr),
            );
        }
        within(file, "train.batch_size", MAX_BATCH, self.train.batch_size)?;
        within(file, "classifier.steps", MAX_STEPS, self.classifier.steps)?;
        within(file, "classifier.draws", MAX_DRAWS, self.classifier.draws)?;
        if !(0.0..0.5).contains(&self.kstar.tau_eps) {
            return bad(
                "kstar.tau_eps",
                format!("must be in [0, 0.5), got {}", self.kstar.tau_eps),
            );
        }
        if !(self.kstar.null_quantile > 0.0 && self.kstar.null_quantile <= 0.5) {
            return bad(
                "kstar.null_quantile",
                format!("must be in (0, 0.5], got {}", self.kstar.null_quantile),
            );
        }
        if self.kstar.folds < 3 {
            return bad(
                "kstar.folds",
                format!(
                    "must be ≥ 3 (train, select, score), got {}",
                    self.kstar.folds
                ),
            );
        }
        if self.kstar.k_stride == 0 || self.kstar.k_stride >= crate::diffusion::K {
            return bad(
                "kstar.k_stride",
                format!(
                    "must be in 1..{}, got {}",
                    crate::diffusion::K,
                    self.kstar.k_stride
                ),
            );
        }
        if self.kstar.taus.is_empty() {
            return bad("kstar.taus", "must list at least one threshold".into());
        }
        for (i, t) in self.kstar.taus.iter().enumerate() {
            if !(*t > 0.0 && *t < 1.0) {
                return bad(
                    &format!("kstar.taus[{i}]"),
                    format!("must be in (0, 1), got {t}"),
                );
            }
        }
        within(file, "eval.rollouts", MAX_ROLLOUTS, self.eval.rollouts)?;
        if !(1..=100).contains(&self.eval.ddim_steps) {
            return bad(
                "eval.ddim_steps",
                format!("must be in 1..=100 (K), got {}", self.eval.ddim_steps),
            );
        }
        within(
            file,
            "run.parallel_cells",
            MAX_PARALLEL_CELLS,
            self.run.parallel_cells,
        )?;
        if let Err(e) = self.method_config(Default::default(), self.base_seed) {
            return bad("train.set", e.to_string());
        }
        if !(self.report.kstar_margin > 0.0
            && self.report.kstar_margin < crate::diffusion::K as f64)
        {
            return bad(
                "report.kstar_margin",
                format!(
                    "must be in (0, {}) steps, got {}",
                    crate::diffusion::K,
                    self.report.kstar_margin
                ),
            );
        }
        if !(100..=100_000).contains(&self.report.bootstrap_draws) {
            return bad(
                "report.bootstrap_draws",
                format!(
                    "must be in 100..=100000, got {}",
                    self.report.bootstrap_draws
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.report.table_gap) {
            return bad(
                "report.table_gap",
                format!("must be in [0, 1], got {}", self.report.table_gap),
            );
        }
        Ok(())
    }

    /// The robot-demo count of `cell`: its own on an axis, else the config's one count.
    pub fn robot_demos_of(&self, cell: &super::Cell) -> usize {
        cell.robot_demos
            .unwrap_or_else(|| self.data.robot_demos.primary())
    }

    /// The data table `cell` was generated with ([`DataConfig::with_robot_demos`]).
    pub fn data_of(&self, cell: &super::Cell) -> DataConfig {
        self.data.with_robot_demos(self.robot_demos_of(cell))
    }

    /// The gap the paper-style table uses: `report.table_gap`, or the nearest grid gap.
    pub fn table_gap(&self) -> f32 {
        let want = self.report.table_gap;
        self.gaps
            .iter()
            .copied()
            .min_by(|a, b| (a - want).abs().total_cmp(&(b - want).abs()))
            .unwrap_or(want)
    }

    /// The part of the configuration a cell's result depends on: everything except the grid
    /// lists (a list of robot-demo counts among them: each cell holds its own), the run knobs
    /// and the report. Two runs whose cell configs agree share cell files.
    pub fn cell_config(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).expect("a study config always serializes");
        if let RobotDemos::Axis(_) = self.data.robot_demos
            && let Some(d) = v.get_mut("data").and_then(|d| d.as_object_mut())
        {
            d.remove("robot_demos");
        }
        if let Some(m) = v.as_object_mut() {
            for k in [
                "name",
                "tasks",
                "gaps",
                "methods",
                "seeds",
                "base_seed",
                "run",
                "report",
            ] {
                m.remove(k);
            }
        }
        v
    }
}

/// The values of a grid axis (`gaps`, a list of `data.robot_demos`): at least one, each
/// passing `check` (given the field `name[i]`), none listed twice.
fn check_axis<T: PartialEq + std::fmt::Display>(
    file: &str,
    name: &str,
    what: &str,
    values: &[T],
    check: impl Fn(&str, &T) -> Result<(), StudyError>,
) -> Result<(), StudyError> {
    if values.is_empty() {
        return Err(invalid(
            file,
            name,
            format!("must list at least one {what}"),
        ));
    }
    for (i, v) in values.iter().enumerate() {
        let field = format!("{name}[{i}]");
        check(&field, v)?;
        if values[..i].contains(v) {
            return Err(invalid(file, &field, format!("{v} is listed twice")));
        }
    }
    Ok(())
}

/// A count field against its [`crate::limits`] bound, as a field error of `file`.
fn within(
    file: &str,
    field: &str,
    limit: Limit,
    value: impl TryInto<u64>,
) -> Result<(), StudyError> {
    // A value that does not even fit a u64 is beyond every limit.
    let value = value.try_into().unwrap_or(u64::MAX);
    limit
        .check(field, value)
        .map(|_| ())
        .map_err(|e| invalid(file, field, e.problem()))
}

fn check_names<S: AsRef<str> + PartialEq + std::fmt::Debug>(
    file: &str,
    field: &str,
    names: &[S],
    known: &[&str],
) -> Result<(), StudyError> {
    if names.is_empty() {
        return Err(invalid(file, field, "must list at least one name"));
    }
    for (i, n) in names.iter().enumerate() {
        if !known.contains(&n.as_ref()) {
            return Err(invalid(
                file,
                &format!("{field}[{i}]"),
                format!("unknown name {n:?}; known: {}", known.join(", ")),
            ));
        }
        if names[..i].contains(n) {
            return Err(invalid(
                file,
                &format!("{field}[{i}]"),
                format!("{n:?} is listed twice"),
            ));
        }
    }
    Ok(())
}

impl StudyConfig {
    /// The method settings a study config resolves to, for a task seen in `view`.
    pub fn method_config(&self, view: PolicyView, seed: u64) -> Result<MethodConfig, StudyError> {
        let t = &self.train;
        let mut tc = method::for_view(TrainConfig::profile(t.profile), view);
        tc.steps = t.steps;
        tc.lr = t.lr;
        tc.batch_size = t.batch_size;
        tc.robot_share = t.batch_mix.robot_share();
        tc.seed = seed;
        tc.checkpoint_every = 0;
        tc.net = match t.denoiser {
            DenoiserKind::Mlp => DenoiserConfig::Mlp(MlpConfig {
                hidden: t.hidden,
                ..MlpConfig::default()
            }),
            DenoiserKind::Unet => {
                let d = UnetConfig::default();
                DenoiserConfig::Unet(UnetConfig {
                    down_dims: vec![t.hidden, 2 * t.hidden, 4 * t.hidden],
                    ..d
                })
            }
        };
        tc.sampler = SamplerConfig {
            kind: SamplerKind::Ddim {
                steps: self.eval.ddim_steps,
                eta: 0.0,
            },
            ..tc.sampler
        };
        let mut mc = MethodConfig::new(tc);
        mc.norm_source = t.normalize_on;
        mc.classifier.steps = self.classifier.steps;
        mc.kstar.draws = self.classifier.draws;
        mc.kstar.tau_eps = self.kstar.tau_eps as f32;
        mc.kstar.rule = self.kstar.rule;
        mc.kstar.null_quantile = self.kstar.null_quantile;
        mc.kstar.folds = self.kstar.folds;
        mc.kstar.k_stride = self.kstar.k_stride;
        mc.report_taus = self.kstar.taus.iter().map(|&t| t as f32).collect();
        mc.with_sets(&t.set).map_err(StudyError::runner)
    }
}
