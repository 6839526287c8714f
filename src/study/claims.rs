//! The five claims of docs/design.md §12, decided by paired statistics ([`super::stats`]).
//!
//! Methods of one (task, gap, training seed) cell share their test seeds, so every comparison
//! is paired: an exact McNemar test per cell, and a pooled effect (difference in success) with
//! a hierarchical bootstrap over training seeds and rollouts. The comparisons that make up one
//! claim are corrected together (Holm). Each claim reports its effect, interval, p-value and
//! the smallest effect it had 80 % power to see, so "inconclusive" is a statement about power.

use serde::Serialize;

use super::results::{KstarWindows, Summary};
use super::stats::{
    self, Effect, PairedRollouts, SeedStrata, WindowSets, Z_95, median_difference_bootstrap,
    paired_bootstrap,
};
use crate::method::Method;

/// The level of every test (two-sided), and of each half of the equivalence test.
pub const ALPHA: f64 = 0.05;

/// A verdict of one claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    Holds,
    DoesNotHold,
    Inconclusive,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Holds => "holds",
            Verdict::DoesNotHold => "does not hold",
            Verdict::Inconclusive => "inconclusive",
        })
    }
}

/// One cell's exact paired test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellTest {
    pub task: String,
    pub seed: u64,
    /// Rollouts where only the first method succeeded, and where only the second did.
    pub discordant: (usize, usize),
    pub mcnemar_p: f64,
}

/// One comparison of a claim: a pooled effect and its Holm-adjusted p-value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub label: String,
    #[serde(flatten)]
    pub effect: Effect,
    pub p_holm: f64,
    /// The per-cell exact tests behind a success comparison (empty for k\* comparisons).
    pub cells: Vec<CellTest>,
}

impl Comparison {
    /// Significantly above 0 after Holm.
    pub fn above(&self) -> bool {
        self.p_holm < ALPHA && self.effect.effect > 0.0
    }
    /// Significantly below 0 after Holm.
    pub fn below(&self) -> bool {
        self.p_holm < ALPHA && self.effect.effect < 0.0
    }
}

/// One claim: verdict, the headline effect it rests on, and the comparisons behind it.
#[derive(Clone, Debug, Serialize)]
pub struct Claim {
    pub id: usize,
    pub statement: &'static str,
    pub verdict: Verdict,
    /// What `effect` measures.
    pub measure: String,
    /// The headline effect (`None`: not measured). For claim 5 its `p_value` is the
    /// equivalence test's.
    pub effect: Option<Effect>,
    pub comparisons: Vec<Comparison>,
    pub evidence: Vec<String>,
    /// What the power line states.
    pub test: ClaimTest,
}

/// The kind of test a claim's headline is, which decides what its power line states.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClaimTest {
    /// A difference in median k\* (steps): the smallest difference it could see.
    Steps,
    /// A difference in success rate: the smallest difference it could see, and its power at
    /// [`DESIGN_DIFFERENCE`].
    Success,
    /// Equivalence within ±`margin`: what it can show equivalent, not the smallest difference
    /// it can see.
    Equivalence { margin: f64 },
}

/// The success difference between two methods at one gap that the claims profile is sized to
/// detect with 80 % power (`studies/claims.toml`); every success claim states its power there.
pub const DESIGN_DIFFERENCE: f64 = 0.10;

impl Claim {
    fn unmeasured(id: usize, statement: &'static str, test: ClaimTest, why: String) -> Self {
        Claim {
            id,
            statement,
            verdict: Verdict::Inconclusive,
            measure: String::new(),
            effect: None,
            comparisons: Vec::new(),
            evidence: vec![why],
            test,
        }
    }

    /// A success claim's power at [`DESIGN_DIFFERENCE`]: that of its least powered comparison,
    /// each one gap's, since those decide the verdict (`None` for other kinds, or unmeasured).
    pub fn power_at_design(&self) -> Option<f64> {
        if self.test != ClaimTest::Success || self.effect.is_none() {
            return None;
        }
        self.comparisons
            .iter()
            .map(|c| stats::power(DESIGN_DIFFERENCE, c.effect.se))
            .min_by(f64::total_cmp)
    }

    /// The largest standard error among the comparisons (the headline's if there are none):
    /// where every comparison must pass, the weakest one bounds what the claim can show.
    fn weakest_se(&self, headline: &Effect) -> f64 {
        self.comparisons
            .iter()
            .map(|c| c.effect.se)
            .max_by(f64::total_cmp)
            .unwrap_or(headline.se)
    }

    /// The power line: what the study could have seen.
    pub fn power_line(&self) -> String {
        let Some(e) = &self.effect else {
            return "not measured".into();
        };
        if let ClaimTest::Equivalence { margin: m } = self.test {
            // Every task must be shown equivalent on its own, so its largest SE decides.
            let se = self.weakest_se(e);
            return match stats::equivalence_reach80(se, m) {
                Some(reach) => format!(
                    "80 % power to show equivalence within ±{m} in every task when the true \
                     |difference| is at most {reach:.3}"
                ),
                None => format!(
                    "underpowered for equivalence: the margin ±{m} is under {:.2} standard \
                     errors ({:.3})",
                    stats::Z_95 + stats::Z_90,
                    se
                ),
            };
        }
        let reach = if e.effect.abs() < e.mde80 {
            format!(
                "underpowered for this effect: 80 % power only for |effect| ≥ {:.3}, the \
                 estimate is {:+.3}",
                e.mde80, e.effect
            )
        } else {
            format!("80 % power for |effect| ≥ {:.3}", e.mde80)
        };
        match self.power_at_design() {
            Some(p) => format!(
                "{reach}; power {p:.2} for a difference of {DESIGN_DIFFERENCE:.2} at one gap"
            ),
            None => reach,
        }
    }
}

/// The decision rules, printed in the report verbatim.
pub const RULES: &str = "\
Decision rules. Every method of a (task, gap, training seed) cell is rolled out on the same \
test seeds, so methods are compared pair by pair: an exact McNemar test per cell, and a pooled \
effect (difference in success rate, the mean over tasks of the mean over training seeds) with a \
95 % interval from a hierarchical bootstrap (training seeds, then rollouts, resampled). A \
comparison is *significant* when its p-value, Holm-corrected over the comparisons of its claim, \
is below 0.05. k* comparisons compare median k* (a window that is never robot-like counts as \
K), with a bootstrap that resamples the training seeds (each has its own classifier) and then \
each seed's windows. `mde80` is the smallest true effect the claim's headline estimate detects \
with 80 % power (2.80 standard errors); a success claim's power at a difference of 0.10 is that \
of its least powered comparison at one gap.

1. k* rises with the gap and depends on the task: per task, median k* at the largest gap minus \
at the smallest. **Holds** when it rises significantly in every task and, at some gap, the \
tasks with the highest and lowest median differ significantly (their p-value multiplied by the \
number of task pairs, since that pair was chosen for being the farthest apart); **does not \
hold** when it falls significantly in some task; otherwise **inconclusive**.
2. Naive can fall below robot-only as the gap grows: naive − robot-only at each gap above the \
smallest, pooled over tasks. **Holds** when it is significantly below 0 at some gap; **does not \
hold** when it is significantly above 0 at the largest gap; otherwise **inconclusive**.
3. X-Diffusion ≥ robot-only at every gap, and ≥ naive; 4. X-Diffusion ≥ filtered: x-diffusion − \
baseline at each gap, pooled over tasks. **Does not hold** when any comparison is significantly \
below 0; **holds** when none is, and for each baseline at least one gap is significantly above \
0; otherwise **inconclusive**.
5. At g = 0 the humans pass for robots: per task, human median k* − robot-null median k* at \
g = 0, tested for equivalence within the margin (`report.kstar_margin` steps) by two one-sided \
tests. **Holds** when equivalence is shown in every task (p < 0.05 each) and no classifier \
failed; **does not hold** when a classifier failed or some task's 95 % interval lies wholly \
outside the margin; otherwise **inconclusive**.";

/// Holm-adjusts `effects` as one family.
fn family(effects: Vec<(String, Effect, Vec<CellTest>)>) -> Vec<Comparison> {
    let p: Vec<f64> = effects.iter().map(|(_, e, _)| e.p_value).collect();
    let adjusted = stats::holm(&p);
    effects
        .into_iter()
        .zip(adjusted)
        .map(|((label, effect, cells), p_holm)| Comparison {
            label,
            effect,
            p_holm,
            cells,
        })
        .collect()
}

/// A stable seed per comparison, so every bootstrap has its own stream.
fn stream(claim: usize, index: usize) -> u64 {
    0x5eed_0000 + 1000 * claim as u64 + index as u64
}

fn missing(s: &Summary, methods: &[Method]) -> Option<String> {
    let absent: Vec<&str> = methods
        .iter()
        .filter(|m| !s.config.methods.contains(m))
        .map(|m| m.name())
        .collect();
    (!absent.is_empty()).then(|| {
        format!(
            "not measured: method(s) {} not in the study",
            absent.join(", ")
        )
    })
}

/// `a − b` in success over the (task, gap) `units`, paired on shared training seeds. The
/// bootstrap clusters each task's gaps by training seed ([`paired_bootstrap`]): one seed's
/// cells at several gaps share their robot demos and test starts, and robot-only's policy.
fn success_effect(
    s: &Summary,
    (a, b): (Method, Method),
    units: &[(usize, usize)],
    seed: u64,
) -> Option<(Effect, Vec<CellTest>)> {
    let mut cells = Vec::new();
    let mut clusters = Vec::new();
    for t in 0..s.config.tasks.len() {
        let gaps: Vec<usize> = units.iter().filter(|u| u.0 == t).map(|u| u.1).collect();
        let mut seeds: Vec<(u64, SeedStrata)> = Vec::new();
        for (k, &g) in gaps.iter().enumerate() {
            let (Some(pa), Some(pb)) = (s.get(t, g, a), s.get(t, g, b)) else {
                continue;
            };
            for (seed_a, ra) in &pa.by_seed {
                let Some((_, rb)) = pb.by_seed.iter().find(|(sb, _)| sb == seed_a) else {
                    continue;
                };
                let p = PairedRollouts::new(ra, rb);
                cells.push(CellTest {
                    task: s.config.tasks[t].clone(),
                    seed: *seed_a,
                    discordant: p.discordant(),
                    mcnemar_p: p.mcnemar(),
                });
                let i = match seeds.iter().position(|(x, _)| x == seed_a) {
                    Some(i) => i,
                    None => {
                        seeds.push((*seed_a, vec![None; gaps.len()]));
                        seeds.len() - 1
                    }
                };
                seeds[i].1[k] = Some(p);
            }
        }
        if !seeds.is_empty() {
            clusters.push(
                seeds
                    .into_iter()
                    .map(|(_, strata)| strata)
                    .collect::<Vec<_>>(),
            );
        }
    }
    let e = paired_bootstrap(&clusters, s.config.report.bootstrap_draws, seed)?;
    Some((e, cells))
}

fn units_at(s: &Summary, g: usize) -> Vec<(usize, usize)> {
    (0..s.config.tasks.len()).map(|t| (t, g)).collect()
}

fn all_units(s: &Summary) -> Vec<(usize, usize)> {
    (0..s.config.gaps.len())
        .flat_map(|g| units_at(s, g))
        .collect()
}

fn fmt_effect(e: &Effect) -> String {
    format!(
        "{:+.3} [{:+.3}, {:+.3}], p = {:.3}",
        e.effect, e.ci95[0], e.ci95[1], e.p_value
    )
}

fn describe(c: &Comparison) -> String {
    let worst = c.cells.iter().map(|x| x.mcnemar_p).fold(f64::NAN, f64::min);
    let cells = if c.cells.is_empty() {
        String::new()
    } else {
        format!(
            "; {} paired cells, smallest McNemar p {:.3}",
            c.cells.len(),
            worst
        )
    };
    format!(
        "{}: {} (Holm {:.3}){cells}",
        c.label,
        fmt_effect(&c.effect),
        c.p_holm
    )
}

/// Human windows of one (task, gap), pooled over training seeds.
fn human_windows(s: &Summary, t: usize, g: usize) -> Vec<Option<u16>> {
    let by_seed = &s.per_gap[t][g].kstar_windows;
    by_seed
        .iter()
        .flat_map(|(_, w)| w.human.iter().copied())
        .collect()
}

/// Window sets of two (task, gap) cells' training seeds, paired by seed: `a`'s side of the
/// first and `b`'s of the second.
fn paired_windows(
    first: &[(u64, KstarWindows)],
    second: &[(u64, KstarWindows)],
    a: fn(&KstarWindows) -> &Vec<Option<u16>>,
    b: fn(&KstarWindows) -> &Vec<Option<u16>>,
) -> Vec<WindowSets> {
    first
        .iter()
        .filter_map(|(seed, x)| {
            let (_, y) = second.iter().find(|(other, _)| other == seed)?;
            Some((a(x).clone(), b(y).clone()))
        })
        .collect()
}

fn human(w: &KstarWindows) -> &Vec<Option<u16>> {
    &w.human
}

fn robot_null(w: &KstarWindows) -> &Vec<Option<u16>> {
    &w.robot_null
}

fn claim1(s: &Summary) -> Claim {
    let statement = "k* rises with the embodiment gap and depends on the task.";
    let gaps = &s.config.gaps;
    let order = |f: fn(f32, f32) -> bool| {
        (0..gaps.len())
            .reduce(|a, b| if f(gaps[b], gaps[a]) { b } else { a })
            .unwrap_or(0)
    };
    let (gmin, gmax) = (order(|x, y| x < y), order(|x, y| x > y));
    if gmin == gmax {
        return Claim::unmeasured(
            1,
            statement,
            ClaimTest::Steps,
            "not measured: a single gap level".into(),
        );
    }
    let k_never = s.k_steps() as f64;
    let draws = s.config.report.bootstrap_draws;
    let mut rises = Vec::new();
    let mut per_task = Vec::new();
    for (t, task) in s.config.tasks.iter().enumerate() {
        let at = |g: usize| s.per_gap[t][g].kstar_windows.as_slice();
        let unit = paired_windows(at(gmax), at(gmin), human, human);
        per_task.push(unit.clone());
        if let Some(e) = median_difference_bootstrap(&[unit], k_never, draws, stream(1, t)) {
            rises.push((
                format!(
                    "{task}: median k* at g = {} − at g = {}",
                    gaps[gmax], gaps[gmin]
                ),
                e,
                Vec::new(),
            ));
        }
    }
    if rises.is_empty() {
        return Claim::unmeasured(
            1,
            statement,
            ClaimTest::Steps,
            "not measured: no cell stored its k* per window (`extra.kstar_windows`)".into(),
        );
    }
    let measured = rises.len();
    // Task dependence: at each gap, the tasks with the highest and the lowest median. Their
    // p-value is multiplied by the number of task pairs (Bonferroni), because that pair was
    // chosen for being the farthest apart.
    let mut depends = Vec::new();
    for (g, &gap) in gaps.iter().enumerate() {
        let med: Vec<(usize, f64)> = (0..s.config.tasks.len())
            .filter_map(|t| {
                let h = human_windows(s, t, g);
                (!h.is_empty()).then(|| (t, stats::median_kstar(&h, k_never)))
            })
            .collect();
        let pairs = (med.len() * med.len().saturating_sub(1) / 2) as f64;
        let top = med.iter().max_by(|a, b| a.1.total_cmp(&b.1));
        let bottom = med.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        let at = |t: usize| s.per_gap[t][g].kstar_windows.as_slice();
        if let (Some(&(a, _)), Some(&(b, _))) = (top, bottom)
            && a != b
            && let Some(mut e) = median_difference_bootstrap(
                &[paired_windows(at(a), at(b), human, human)],
                k_never,
                draws,
                stream(1, 100 + g),
            )
        {
            e.p_value = (e.p_value * pairs).min(1.0);
            depends.push((
                format!(
                    "g = {gap}: median k* of {} − of {} (the extreme pair; p × {pairs} pairs)",
                    s.config.tasks[a], s.config.tasks[b]
                ),
                e,
                Vec::new(),
            ));
        }
    }
    let headline = median_difference_bootstrap(&per_task, k_never, draws, stream(1, 999));
    // One family: the rises and the task comparisons are all this claim's.
    let n_rises = rises.len();
    let mut rises = family(rises.into_iter().chain(depends).collect());
    let depends = rises.split_off(n_rises);
    let verdict = if rises.iter().any(Comparison::below) {
        Verdict::DoesNotHold
    } else if measured == s.config.tasks.len()
        && rises.iter().all(Comparison::above)
        && depends.iter().any(Comparison::above)
    {
        Verdict::Holds
    } else {
        Verdict::Inconclusive
    };
    let comparisons: Vec<Comparison> = rises.into_iter().chain(depends).collect();
    Claim {
        id: 1,
        statement,
        verdict,
        measure: format!(
            "median k* at g = {} − at g = {}, mean over tasks (steps)",
            gaps[gmax], gaps[gmin]
        ),
        effect: headline,
        evidence: comparisons.iter().map(describe).collect(),
        test: ClaimTest::Steps,
        comparisons,
    }
}

fn claim2(s: &Summary) -> Claim {
    let statement = "Naive co-training can fall below robot-only as the gap grows.";
    let pair = (Method::Naive, Method::RobotOnly);
    if let Some(m) = missing(s, &[pair.0, pair.1]) {
        return Claim::unmeasured(2, statement, ClaimTest::Success, m);
    }
    let gaps = &s.config.gaps;
    let gmin = gaps.iter().copied().fold(f32::INFINITY, f32::min);
    let gmax = gaps.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut effects = Vec::new();
    let mut at_max = None;
    for (g, &gap) in gaps.iter().enumerate().filter(|(_, g)| **g > gmin) {
        if let Some((e, cells)) = success_effect(s, pair, &units_at(s, g), stream(2, g)) {
            if gap == gmax {
                at_max = Some(effects.len());
            }
            effects.push((format!("g = {gap}: naive − robot-only"), e, cells));
        }
    }
    if effects.is_empty() {
        return Claim::unmeasured(
            2,
            statement,
            ClaimTest::Success,
            "not measured: no paired rollouts above the smallest gap".into(),
        );
    }
    let cs = family(effects);
    let verdict = if cs.iter().any(Comparison::below) {
        Verdict::Holds
    } else if at_max.is_some_and(|i| cs[i].above()) {
        Verdict::DoesNotHold
    } else {
        Verdict::Inconclusive
    };
    let headline = at_max.map(|i| cs[i].effect.clone());
    Claim {
        id: 2,
        statement,
        verdict,
        measure: format!("naive − robot-only success at g = {gmax}, mean over tasks"),
        effect: headline,
        evidence: cs.iter().map(describe).collect(),
        test: ClaimTest::Success,
        comparisons: cs,
    }
}

/// X-diffusion against each of `baselines` at every gap, as one family.
fn at_least(s: &Summary, id: usize, statement: &'static str, baselines: &[Method]) -> Claim {
    let mut need = vec![Method::XDiffusion];
    need.extend(baselines);
    if let Some(m) = missing(s, &need) {
        return Claim::unmeasured(id, statement, ClaimTest::Success, m);
    }
    let mut effects = Vec::new();
    let mut owner = Vec::new();
    for (b, &base) in baselines.iter().enumerate() {
        for (g, &gap) in s.config.gaps.iter().enumerate() {
            let pair = (Method::XDiffusion, base);
            let seed = stream(id, 100 * b + g);
            if let Some((e, cells)) = success_effect(s, pair, &units_at(s, g), seed) {
                effects.push((format!("g = {gap}: x-diffusion − {base}"), e, cells));
                owner.push(b);
            }
        }
    }
    if effects.is_empty() {
        return Claim::unmeasured(
            id,
            statement,
            ClaimTest::Success,
            "not measured: no paired rollouts".into(),
        );
    }
    let cs = family(effects);
    let every_baseline_gains =
        (0..baselines.len()).all(|b| cs.iter().zip(&owner).any(|(c, &o)| o == b && c.above()));
    let verdict = if cs.iter().any(Comparison::below) {
        Verdict::DoesNotHold
    } else if every_baseline_gains {
        Verdict::Holds
    } else {
        Verdict::Inconclusive
    };
    // The headline: the baseline x-diffusion gains least on, over every (task, gap).
    let pooled: Vec<(Method, Effect)> = baselines
        .iter()
        .enumerate()
        .filter_map(|(b, &base)| {
            let seed = stream(id, 900 + b);
            let (e, _) = success_effect(s, (Method::XDiffusion, base), &all_units(s), seed)?;
            Some((base, e))
        })
        .collect();
    let binding = pooled
        .into_iter()
        .min_by(|a, b| a.1.effect.total_cmp(&b.1.effect));
    Claim {
        id,
        statement,
        verdict,
        measure: binding.as_ref().map_or(String::new(), |(m, _)| {
            format!("x-diffusion − {m} success over every (task, gap)")
        }),
        effect: binding.map(|(_, e)| e),
        evidence: cs.iter().map(describe).collect(),
        test: ClaimTest::Success,
        comparisons: cs,
    }
}

fn claim5(s: &Summary) -> Claim {
    let statement = "At g = 0 the humans pass for robots: human k* ≈ robot-null k*.";
    let margin = s.config.report.kstar_margin;
    let test = ClaimTest::Equivalence { margin };
    let Some(g0) = s.config.gaps.iter().position(|&g| g == 0.0) else {
        return Claim::unmeasured(
            5,
            statement,
            test,
            "not measured: g = 0 is not in the grid".into(),
        );
    };
    let k_never = s.k_steps() as f64;
    let draws = s.config.report.bootstrap_draws;
    let mut per_task = Vec::new();
    let mut tasks = Vec::new();
    let mut evidence = Vec::new();
    let mut failed = false;
    for (t, task) in s.config.tasks.iter().enumerate() {
        let cell = s.per_gap[t][g0].kstar_windows.as_slice();
        let unit = [paired_windows(cell, cell, human, robot_null)];
        if let Some(mut e) = median_difference_bootstrap(&unit, k_never, draws, stream(5, t)) {
            // Each task must pass on its own (an intersection–union test: no correction).
            // No finer than the bootstrap behind the SE resolves, as every other p-value.
            e.p_value = stats::tost(e.effect, e.se, margin).max(1.0 / draws.max(1) as f64);
            tasks.push(Comparison {
                label: format!("{task}: human − robot-null median k* at g = 0 (TOST p)"),
                p_holm: e.p_value,
                effect: e,
                cells: Vec::new(),
            });
            per_task.extend(unit);
        }
        if let Some((f, n)) = s.per_gap[t][g0].classifier_failed
            && f > 0
        {
            failed = true;
            evidence.push(format!("{task}: the classifier failed in {f} of {n} cells"));
        }
    }
    let Some(mut headline) = median_difference_bootstrap(&per_task, k_never, draws, stream(5, 999))
    else {
        let mut c = Claim::unmeasured(
            5,
            statement,
            test,
            "not measured: no cell at g = 0 stored its k* per window".into(),
        );
        c.evidence.extend(evidence);
        return c;
    };
    headline.p_value = tasks.iter().map(|c| c.effect.p_value).fold(0.0, f64::max);
    let outside = |e: &Effect| e.ci95[0] > margin || e.ci95[1] < -margin;
    let verdict = if failed || tasks.iter().any(|c| outside(&c.effect)) {
        Verdict::DoesNotHold
    } else if tasks.len() == s.config.tasks.len() && headline.p_value < ALPHA {
        Verdict::Holds
    } else {
        Verdict::Inconclusive
    };
    evidence.insert(
        0,
        format!(
            "equivalence within ±{margin} steps in every task: largest TOST p = {:.3} (each \
             one-sided test at z = {Z_95:.3})",
            headline.p_value
        ),
    );
    evidence.extend(tasks.iter().map(describe));
    Claim {
        id: 5,
        statement,
        verdict,
        measure: "human − robot-null median k* at g = 0, mean over tasks (steps); p: the \
                  largest per-task equivalence test"
            .into(),
        effect: Some(headline),
        comparisons: tasks,
        evidence,
        test,
    }
}

/// The five claims, decided by [`RULES`].
pub fn claims(s: &Summary) -> Vec<Claim> {
    vec![
        claim1(s),
        claim2(s),
        at_least(
            s,
            3,
            "X-Diffusion ≥ robot-only at every gap, and ≥ naive.",
            &[Method::RobotOnly, Method::Naive],
        ),
        at_least(
            s,
            4,
            "X-Diffusion ≥ filtered, because it still uses the infeasible demos at high noise.",
            &[Method::Filtered],
        ),
        claim5(s),
    ]
}

/// The claims as `results.json` carries them: `id`, `verdict`, `effect`, `ci95`, `p_value`,
/// `mde80` and the comparisons pooled.
pub fn claims_json(claims: &[Claim]) -> serde_json::Value {
    serde_json::Value::Array(
        claims
            .iter()
            .map(|c| {
                let e = c.effect.as_ref();
                serde_json::json!({
                    "id": c.id,
                    "statement": c.statement,
                    "verdict": c.verdict,
                    "measure": c.measure,
                    "effect": e.map(|e| e.effect),
                    "ci95": e.map(|e| e.ci95),
                    "p_value": e.map(|e| e.p_value),
                    "mde80": e.map(|e| e.mde80),
                    "power": c.power_line(),
                    "power_at_design_difference": c.power_at_design(),
                    "comparisons": c.comparisons,
                })
            })
            .collect(),
    )
}
