//! `report.md` and the plots of a study: the paper-style table, the five claims of
//! docs/design.md §12 with their paired statistics ([`super::claims`]), the τ sensitivity of
//! k*, and the figures.

use super::StudyError;
use super::config::RobotDemos;
use super::results::{KstarSummary, Pooled, RobotDemosPoint, Summary};
use crate::fsutil::write_atomic;
use crate::method::Method;
use crate::plot::{Figure, Palette, Panel, Series};
use std::fmt::Write;
use std::path::Path;

pub use super::claims::{Claim, RULES, Verdict, claims};

/// "0.53 [0.40, 0.66]".
pub fn fmt_rate(p: &Pooled) -> String {
    let c = p.ci();
    format!("{:.2} [{:.2}, {:.2}]", p.rate(), c[0], c[1])
}

/// Adds a series with its band to `panel`, both ordered by x; nothing if it has no point.
fn push_banded(
    panel: &mut Panel,
    label: impl Into<String>,
    mut pts: Vec<(f64, f64)>,
    mut band: Vec<(f64, f64, f64)>,
) {
    if pts.is_empty() {
        return;
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    band.sort_by(|a, b| a.0.total_cmp(&b.0));
    panel.series.push(Series::new(label, pts).with_band(band));
}
fn fmt_k(k: f64) -> String {
    if k.is_finite() {
        format!("{k:.1}")
    } else {
        "never".into()
    }
}

fn fmt_kstar(k: &KstarSummary) -> String {
    format!("{} [{}, {}]", fmt_k(k.p50), fmt_k(k.p25), fmt_k(k.p75))
}

fn gap_label(g: f32) -> String {
    format!("g = {g}")
}

/// A k\* quantile as a plot value: a quantile that never crosses is a missing point (NaN).
fn plotted(v: f64) -> f64 {
    if v.is_finite() { v } else { f64::NAN }
}

/// A written plot: file name (under `plots/`) and caption.
pub type PlotFile = (String, String);

/// Writes `name` (and its PNG, where a rasterizer is installed).
fn write_svg(dir: &Path, name: &str, fig: &Figure) -> Result<(), StudyError> {
    let path = dir.join(name);
    write_atomic(&path, fig.to_svg().as_bytes())?;
    crate::plot::svg_to_png(&path, &path.with_extension("png"));
    Ok(())
}

/// Writes the figures that have data; returns what was written, with captions.
pub fn write_plots(dir: &Path, s: &Summary) -> Result<Vec<PlotFile>, StudyError> {
    let cfg = &s.config;
    let mut out = Vec::new();
    let k = s.k_steps() as f64;

    let mut fig = Figure::new(
        "Success rate vs embodiment gap",
        "gap level g",
        "success rate",
    );
    fig.x_range = Some((-0.05, 1.05));
    fig.y_range = Some((0.0, 1.0));
    for (t, task) in cfg.tasks.iter().enumerate() {
        let mut panel = Panel {
            title: task.clone(),
            ..Default::default()
        };
        for (m, method) in cfg.methods.iter().enumerate() {
            let mut pts = Vec::new();
            let mut band = Vec::new();
            for (g, &gap) in cfg.gaps.iter().enumerate() {
                if let Some(p) = &s.success[t][g][m] {
                    let c = p.ci();
                    pts.push((gap as f64, p.rate()));
                    band.push((gap as f64, c[0], c[1]));
                }
            }
            push_banded(&mut panel, method.name(), pts, band);
        }
        fig.panels.push(panel);
    }
    if s.cells > 0 {
        write_svg(dir, "success_vs_gap.svg", &fig)?;
        out.push((
            "success_vs_gap.svg".into(),
            "Success rate against gap, per method, one panel per task; bands: 95% Wilson intervals.".into(),
        ));
    }

    let mut fig = Figure::new(
        "k* vs embodiment gap (median, IQR band)",
        "gap level g",
        "k*",
    );
    fig.x_range = Some((-0.05, 1.05));
    fig.y_range = Some((0.0, k));
    fig.columns = 1;
    let mut panel = Panel {
        title: "median k* per task".into(),
        ..Default::default()
    };
    panel.hlines.push((k, "never".into()));
    for (t, task) in cfg.tasks.iter().enumerate() {
        let mut pts = Vec::new();
        let mut band = Vec::new();
        for (g, &gap) in cfg.gaps.iter().enumerate() {
            if let Some(ks) = &s.per_gap[t][g].kstar {
                pts.push((gap as f64, plotted(ks.p50)));
                band.push((gap as f64, plotted(ks.p25), ks.p75.min(k)));
            }
        }
        push_banded(&mut panel, task.clone(), pts, band);
    }
    if !panel.series.is_empty() {
        fig.panels.push(panel);
        write_svg(dir, "kstar_vs_gap.svg", &fig)?;
        out.push((
            "kstar_vs_gap.svg".into(),
            "Median k* against gap, per task; bands: interquartile range (capped at K where the upper quartile never crosses); a missing point: the median never crosses.".into(),
        ));
    }

    for (file, title, y_label, chance, caption, pick) in [
        (
            "admitted_vs_k.svg",
            "Admitted share of human samples vs noise step k",
            "admitted fraction",
            false,
            "Share of human samples admitted (k ≥ k*) at each noise step k, per task, one line per gap.",
            0usize,
        ),
        (
            "accuracy_vs_k.svg",
            "Classifier accuracy vs noise step k",
            "accuracy",
            true,
            "Embodiment-classifier accuracy at each noise step k, per task, one line per gap; dashed: chance. At g = 0 it should sit near chance.",
            1,
        ),
    ] {
        let mut fig = Figure::new(title, "noise step k", y_label);
        fig.palette = Palette::Sequential;
        fig.y_range = Some((0.0, 1.0));
        fig.x_range = Some((0.0, k - 1.0));
        for (t, task) in cfg.tasks.iter().enumerate() {
            let mut panel = Panel {
                title: task.clone(),
                ..Default::default()
            };
            if chance {
                panel.hlines.push((0.5, "chance".into()));
            }
            let mut order: Vec<usize> = (0..cfg.gaps.len()).collect();
            order.sort_by(|&a, &b| cfg.gaps[a].total_cmp(&cfg.gaps[b]));
            for g in order {
                let gs = &s.per_gap[t][g];
                let curve = if pick == 0 {
                    &gs.admitted_by_k
                } else {
                    &gs.accuracy_by_k
                };
                if let Some(c) = curve {
                    let pts = c.iter().enumerate().map(|(k, &y)| (k as f64, y)).collect();
                    panel
                        .series
                        .push(Series::new(gap_label(cfg.gaps[g]), pts).without_markers());
                }
            }
            if !panel.series.is_empty() {
                fig.panels.push(panel);
            }
        }
        if !fig.panels.is_empty() {
            write_svg(dir, file, &fig)?;
            out.push((file.into(), caption.into()));
        }
    }

    // The robot-demo axis.
    if !s.by_robot_demos.is_empty() {
        let mut fig = Figure::new("Success rate vs robot demos", "robot demos", "success rate");
        fig.y_range = Some((0.0, 1.0));
        let labels: Vec<String> = cfg.methods.iter().map(|m| m.name().to_string()).collect();
        let fig = robot_demo_figure(s, fig, &labels, |p, t, g, m| {
            let p = p.success[t][g][m].as_ref()?;
            let c = p.ci();
            Some((p.rate(), c[0], c[1]))
        });
        if !fig.panels.is_empty() {
            write_svg(dir, "vs_robot_demos.svg", &fig)?;
            out.push((
                "vs_robot_demos.svg".into(),
                "Success rate against the robot-demo count, per method, one panel per task and gap; bands: 95% Wilson intervals.".into(),
            ));
        }
        let mut fig = Figure::new("k* vs robot demos (median, IQR band)", "robot demos", "k*");
        fig.y_range = Some((0.0, k));
        let labels = ["humans".to_string(), "robot null".to_string()];
        let mut fig = robot_demo_figure(s, fig, &labels, |p, t, g, which| {
            let gs = &p.per_gap[t][g];
            let ks = if which == 0 {
                &gs.kstar
            } else {
                &gs.robot_null
            };
            let ks = ks.as_ref()?;
            Some((plotted(ks.p50), plotted(ks.p25), ks.p75.min(k)))
        });
        for panel in &mut fig.panels {
            panel.hlines.push((k, "never".into()));
        }
        if !fig.panels.is_empty() {
            write_svg(dir, "kstar_vs_robot_demos.svg", &fig)?;
            out.push((
                "kstar_vs_robot_demos.svg".into(),
                "Median k* of the human windows and of the robot null against the robot-demo count, one panel per task and gap; bands: interquartile range (capped at K); a missing point: the median never crosses.".into(),
            ));
        }
    }
    Ok(out)
}

/// A figure of the robot-demo axis: one panel per (task, gap), x the robot-demo count, one
/// series per label. `value(point, task, gap, label)` is a point's (y, band low, band high);
/// `None` leaves the point out, and a panel without points is left out.
fn robot_demo_figure(
    s: &Summary,
    mut fig: Figure,
    labels: &[String],
    value: impl Fn(&RobotDemosPoint, usize, usize, usize) -> Option<(f64, f64, f64)>,
) -> Figure {
    let cfg = &s.config;
    // One row per task when there are at most three gaps.
    fig.columns = cfg.gaps.len().clamp(1, 3);
    for (t, task) in cfg.tasks.iter().enumerate() {
        for (g, &gap) in cfg.gaps.iter().enumerate() {
            let mut panel = Panel {
                title: format!("{task}, {}", gap_label(gap)),
                ..Default::default()
            };
            for (l, label) in labels.iter().enumerate() {
                let mut pts = Vec::new();
                let mut band = Vec::new();
                for p in &s.by_robot_demos {
                    if let Some((y, lo, hi)) = value(p, t, g, l) {
                        let x = p.robot_demos as f64;
                        pts.push((x, y));
                        band.push((x, lo, hi));
                    }
                }
                push_banded(&mut panel, label.clone(), pts, band);
            }
            if !panel.series.is_empty() {
                fig.panels.push(panel);
            }
        }
    }
    fig
}

/// §6 of `report.md` on a robot-demo axis of two or more counts (empty otherwise): per task,
/// gap and count, each method's success and x-diffusion's k\* beside the robot null.
fn robot_demos_section(s: &Summary) -> String {
    let cfg = &s.config;
    if s.by_robot_demos.is_empty() {
        return String::new();
    }
    let mut r = String::new();
    let _ = writeln!(
        r,
        "## 6. Against the robot-demo count
"
    );
    let _ = writeln!(
        r,
        "Per robot-demo count of `data.robot_demos` (§1–§5 and the claims use the primary count, {}): success rate [95% Wilson interval] of Panda rollouts per method, pooled over training seeds (bold: the highest rate in the row), and median k* [IQR] of the human windows and of the robot null (from the x-diffusion cells). Plots: `vs_robot_demos.svg` and `kstar_vs_robot_demos.svg` (§5).\n",
        cfg.data.robot_demos.primary()
    );
    let _ = writeln!(
        r,
        "| task | g | robot demos | {} | humans k* | null k* |",
        join_names(&cfg.methods)
    );
    let _ = writeln!(
        r,
        "|---|---|---|{}---|---|",
        "---|".repeat(cfg.methods.len())
    );
    for (t, task) in cfg.tasks.iter().enumerate() {
        for (g, &gap) in cfg.gaps.iter().enumerate() {
            for p in &s.by_robot_demos {
                let row: Vec<Option<&Pooled>> = (0..cfg.methods.len())
                    .map(|m| p.success[t][g][m].as_ref())
                    .collect();
                let gs = &p.per_gap[t][g];
                let f = |k: &Option<KstarSummary>| k.as_ref().map_or("–".into(), fmt_kstar);
                let _ = writeln!(
                    r,
                    "| {task} | {gap} | {} | {} | {} | {} |",
                    p.robot_demos,
                    table_row(&row),
                    f(&gs.kstar),
                    f(&gs.robot_null)
                );
            }
        }
    }
    r.push('\n');
    r
}

/// `report.md`.
pub fn report_md(s: &Summary, cs: &[Claim], missing: &[super::Cell], plots: &[PlotFile]) -> String {
    let cfg = &s.config;
    let mut r = String::new();
    let _ = writeln!(r, "# Gap study `{}`\n", cfg.name);
    let _ = writeln!(
        r,
        "xdiffusion {}, git revision {}. {} of {} cells present{}. The resolved configuration is \
         in `config.toml` (and at the end of this report); per-cell numbers are in \
         `results.json` / `results.csv`.\n",
        env!("CARGO_PKG_VERSION"),
        super::results::git_revision().unwrap_or_else(|| "unknown".into()),
        s.cells,
        s.cells + missing.len(),
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                " — **incomplete**: {} cells missing (other shards? run `xdiff merge`, or rerun to resume); the tables below cover the present cells only",
                missing.len()
            )
        }
    );
    let _ = writeln!(
        r,
        "Robot demos {}, human demos {}, {} test rollouts per cell (seeds ≥ 100000), {} training seed(s), denoiser {}, {} training steps, τ = {}.\n",
        cfg.data.robot_demos,
        cfg.data.human_demos,
        cfg.eval.rollouts,
        cfg.seeds,
        cfg.train.denoiser,
        cfg.train.steps,
        cfg.kstar.tau()
    );
    if let RobotDemos::Axis(counts) = &cfg.data.robot_demos {
        let _ = writeln!(
            r,
            "The robot-demo count is an axis of this study (`data.robot_demos` = {}): the claims (§2) and the tables and plots of §1–§5 use the primary count, {} robot demos (the first listed){}.\n",
            cfg.data.robot_demos,
            cfg.data.robot_demos.primary(),
            if counts.len() > 1 {
                "; §6 sets success and k* against every count"
            } else {
                ""
            }
        );
    }

    // (a) Paper-style table.
    let tg = cfg.table_gap();
    let gi = cfg.gaps.iter().position(|&g| g == tg);
    let _ = writeln!(r, "## 1. Success rate at g = {tg}\n");
    if tg != cfg.report.table_gap {
        let _ = writeln!(
            r,
            "(`report.table_gap` = {} is not in the grid; the nearest gap is shown.)\n",
            cfg.report.table_gap
        );
    }
    let _ = writeln!(
        r,
        "Success rate [95% Wilson interval] of Panda rollouts, pooled over training seeds (the interval covers rollout noise, not the spread between seeds: see §4); bold: the highest rate in the row.\n"
    );
    let _ = writeln!(r, "| task | {} |", join_names(&cfg.methods));
    let _ = writeln!(r, "|---|{}", "---|".repeat(cfg.methods.len()));
    if let Some(g) = gi {
        let mut pooled: Vec<Pooled> = cfg.methods.iter().map(|_| Pooled::default()).collect();
        for (t, task) in cfg.tasks.iter().enumerate() {
            let row: Vec<Option<&Pooled>> = (0..cfg.methods.len())
                .map(|m| s.success[t][g][m].as_ref())
                .collect();
            for (m, p) in row.iter().enumerate() {
                if let Some(p) = p {
                    pooled[m].successes += p.successes;
                    pooled[m].rollouts += p.rollouts;
                }
            }
            let _ = writeln!(r, "| {task} | {} |", table_row(&row));
        }
        let row: Vec<Option<&Pooled>> = pooled
            .iter()
            .map(|p| (p.rollouts > 0).then_some(p))
            .collect();
        let _ = writeln!(r, "| **all tasks** | {} |", table_row(&row));
    }
    r.push('\n');

    // (b) Claims.
    let _ = writeln!(r, "## 2. The five claims (docs/design.md §12)\n");
    let _ = writeln!(r, "{RULES}\n");
    if !missing.is_empty() {
        let _ = writeln!(
            r,
            "**Provisional.** {} of {} cells are present, so these verdicts describe those cells \
             only, not the study.\n",
            s.cells,
            s.cells + missing.len()
        );
    }
    let _ = writeln!(
        r,
        "| # | claim | verdict | effect | 95 % interval | p | mde80 |\n|---|---|---|---|---|---|---|"
    );
    for c in cs {
        let (effect, ci, p, mde) = match &c.effect {
            Some(e) => (
                format!("{:+.3}", e.effect),
                format!("[{:+.3}, {:+.3}]", e.ci95[0], e.ci95[1]),
                format!("{:.3}", e.p_value),
                format!("{:.3}", e.mde80),
            ),
            None => ("–".into(), "–".into(), "–".into(), "–".into()),
        };
        let _ = writeln!(
            r,
            "| {} | {} | **{}** | {effect} | {ci} | {p} | {mde} |",
            c.id, c.statement, c.verdict
        );
    }
    r.push('\n');
    for c in cs {
        let _ = writeln!(
            r,
            "### Claim {}: {} — **{}**\n",
            c.id, c.statement, c.verdict
        );
        if !c.measure.is_empty() {
            let _ = writeln!(r, "Effect: {}. Power: {}.\n", c.measure, c.power_line());
        }
        for e in &c.evidence {
            let _ = writeln!(r, "- {e}");
        }
        r.push('\n');
    }

    // (b') The humans beside the robot null.
    let _ = writeln!(
        r,
        "### k* of the humans beside the robot null\n\nMedian k* [IQR] of the human windows and of the held-out robot windows scored the same way (the robot null), per task and gap; `failed`: cells whose classifier could not fit its own data (x-diffusion then trains robot-only).\n"
    );
    let mut head = String::from("| task |");
    let mut sep = String::from("|---|");
    for &g in &cfg.gaps {
        let _ = write!(head, " humans {} | null {} |", gap_label(g), gap_label(g));
        sep.push_str("---|---|");
    }
    let _ = writeln!(r, "{head}\n{sep}");
    for (t, task) in cfg.tasks.iter().enumerate() {
        let mut row = format!("| {task} |");
        for gs in &s.per_gap[t] {
            let f = |k: &Option<KstarSummary>| k.as_ref().map_or("–".into(), fmt_kstar);
            let failed = match gs.classifier_failed {
                Some((n, _)) if n > 0 => " (failed)",
                _ => "",
            };
            let _ = write!(row, " {}{failed} | {} |", f(&gs.kstar), f(&gs.robot_null));
        }
        let _ = writeln!(r, "{row}");
    }
    r.push('\n');

    // (c) τ sensitivity.
    use super::config::same_tau;
    // The τ the study trains at: none when it trains by the robot null.
    let trained_tau =
        (cfg.kstar.rule == crate::xdiff::kstar::KstarRule::Tau).then(|| cfg.kstar.tau());
    let is_trained = |tau: f64| trained_tau.is_some_and(|t| same_tau(tau, t));
    let _ = writeln!(r, "## 3. Sensitivity to the threshold τ\n");
    let how = if let Some(tau0) = trained_tau {
        format!("The study trains at τ = {tau0}")
    } else {
        "The study trains by the robot null (`kstar.rule = \"robot-null\"`, the table above); these are the τ rule's k* on the same curves, for comparison with the paper's fixed threshold".to_string()
    };
    let _ = writeln!(
        r,
        "Median k* [IQR] and the never-crossing share at each τ (from the x-diffusion cells), and x-diffusion's success when trained at that τ. {how}; success at other thresholds is shown only where the runner measured it (`extra.success_by_tau`).\n"
    );
    let mut header = String::from("| task | g |");
    let mut sep = String::from("|---|---|");
    for &tau in &cfg.kstar.taus {
        let mark = if is_trained(tau) { " (trained)" } else { "" };
        let _ = write!(header, " k* at τ = {tau}{mark} | success at τ = {tau} |");
        sep.push_str("---|---|");
    }
    let _ = writeln!(r, "{header}\n{sep}");
    let mut any_success_other = false;
    let mut any_kstar_other = false;
    for (t, task) in cfg.tasks.iter().enumerate() {
        for (g, &gap) in cfg.gaps.iter().enumerate() {
            let gs = &s.per_gap[t][g];
            let mut line = format!("| {task} | {gap} |");
            for &tau in &cfg.kstar.taus {
                let at = |v: &[(f64, KstarSummary)]| {
                    v.iter()
                        .find(|(x, _)| same_tau(*x, tau))
                        .map(|(_, k)| k.clone())
                };
                let trained = is_trained(tau);
                let k =
                    at(&gs.kstar_by_tau).or_else(|| if trained { gs.kstar.clone() } else { None });
                any_kstar_other |= !trained && k.is_some();
                let kcell = k
                    .map(|k| format!("{}, never {:.0}%", fmt_kstar(&k), 100.0 * k.never_share))
                    .unwrap_or_else(|| "—".into());
                let succ = gs
                    .success_by_tau
                    .iter()
                    .find(|(x, _)| same_tau(*x, tau))
                    .map(|(_, p)| p.clone())
                    .or_else(|| {
                        if trained {
                            s.get(t, g, Method::XDiffusion).cloned()
                        } else {
                            None
                        }
                    });
                if !trained && succ.is_some() {
                    any_success_other = true;
                }
                let scell = succ.map(|p| fmt_rate(&p)).unwrap_or_else(|| "—".into());
                let _ = write!(line, " {kcell} | {scell} |");
            }
            let _ = writeln!(r, "{line}");
        }
    }
    let other_than = trained_tau.map_or("at any τ".to_string(), |tau0| {
        format!("other than the trained τ = {tau0}")
    });
    if !any_kstar_other {
        let _ = writeln!(
            r,
            "\nThe runner reported no k* {other_than} (no `kstar_by_tau`): those k* columns are empty."
        );
    }
    if !any_success_other {
        let _ = writeln!(
            r,
            "\nThe runner did not measure success {other_than} (no `extra.success_by_tau`): those columns are empty, not zero."
        );
    }
    r.push('\n');

    // All cells.
    let _ = writeln!(r, "## 4. Success rate at every gap\n");
    let _ = writeln!(
        r,
        "| task | g | replay-feasible | {} |",
        join_names(&cfg.methods)
    );
    let _ = writeln!(r, "|---|---|---|{}", "---|".repeat(cfg.methods.len()));
    for (t, task) in cfg.tasks.iter().enumerate() {
        for (g, &gap) in cfg.gaps.iter().enumerate() {
            let row: Vec<Option<&Pooled>> = (0..cfg.methods.len())
                .map(|m| s.success[t][g][m].as_ref())
                .collect();
            let feas = s.per_gap[t][g]
                .replay_feasible_share
                .map(|f| format!("{:.0}%", 100.0 * f))
                .unwrap_or_else(|| "—".into());
            let _ = writeln!(r, "| {task} | {gap} | {feas} | {} |", table_row(&row));
        }
    }
    if cfg.seeds > 1 {
        let _ = writeln!(
            r,
            "\nSpread between training seeds (min–max of per-seed success):\n"
        );
        let _ = writeln!(r, "| task | g | {} |", join_names(&cfg.methods));
        let _ = writeln!(r, "|---|---|{}", "---|".repeat(cfg.methods.len()));
        for (t, task) in cfg.tasks.iter().enumerate() {
            for (g, &gap) in cfg.gaps.iter().enumerate() {
                let cells: Vec<String> = (0..cfg.methods.len())
                    .map(|m| match &s.success[t][g][m] {
                        Some(p) if !p.per_seed.is_empty() => {
                            let lo = p.per_seed.iter().copied().fold(f64::INFINITY, f64::min);
                            let hi = p.per_seed.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                            format!("{lo:.2}–{hi:.2}")
                        }
                        _ => "—".into(),
                    })
                    .collect();
                let _ = writeln!(r, "| {task} | {gap} | {} |", cells.join(" | "));
            }
        }
    }
    r.push_str(&failure_table(s));
    r.push('\n');

    // (d) Plots.
    let _ = writeln!(r, "## 5. Plots\n");
    if plots.is_empty() {
        let _ = writeln!(r, "No plots: no cell results yet.\n");
    }
    for (file, caption) in plots {
        let _ = writeln!(r, "![{file}](plots/{file})\n\n*{caption}*\n");
    }
    if !plots.is_empty() {
        let _ = writeln!(
            r,
            "PNG copies (`plots/*.png`) are written beside the SVGs when `rsvg-convert` or `resvg` is installed.\n"
        );
    }
    for (file, what) in [
        ("kstar_vs_gap.svg", "k*"),
        ("admitted_vs_k.svg", "the admitted share per k"),
        ("accuracy_vs_k.svg", "the classifier accuracy per k"),
    ] {
        if !plots.iter().any(|(f, _)| f == file) {
            let _ = writeln!(r, "(No `{file}`: no cell reported {what}.)\n");
        }
    }

    r.push_str(&robot_demos_section(s));

    let _ = writeln!(
        r,
        "## Compute\n\n{:.0} s of cell time in total (data + training + evaluation, summed over cells; wall time is lower when cells run in parallel).\n",
        s.compute_s
    );
    r.push_str(&compute_table(s));
    // Markdown would read the '*' of k* as emphasis.
    let mut r = r.replace("k*", "k\\*");
    let _ = writeln!(r, "## Configuration\n\n```toml\n{}```", cfg.to_toml());
    r
}

/// Per cell, where its failed rollouts stopped and why; empty when no cell reported it.
fn failure_table(s: &Summary) -> String {
    let cfg = &s.config;
    let mut rows = String::new();
    for (t, task) in cfg.tasks.iter().enumerate() {
        for (g, gap) in cfg.gaps.iter().enumerate() {
            for (m, method) in cfg.methods.iter().enumerate() {
                if let Some(p) = &s.success[t][g][m]
                    && !p.failures.is_empty()
                {
                    let failed: usize = p.failures.iter().map(|c| c.count).sum();
                    let _ = writeln!(
                        rows,
                        "| {task} | {gap} | {method} | {failed}/{} | {} |",
                        p.rollouts,
                        crate::task::phase::describe(&p.failures)
                    );
                }
            }
        }
    }
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "\n### Where failed rollouts stopped\n\nPer cell: failed rollouts, and the furthest phase each reached with the cause it failed for (`missed`: the object never came under control; `dropped`: held, then lost before its goal; `knocked-over`: upset before it was held; `timed-out`: still held at the time limit; `not-released`: at its goal but still held or moving; `off-target`: moved, or placed once, and left off its goal).\n\n| task | g | method | failed | furthest phase, cause, rollouts |\n|---|---|---|---|---|\n{rows}"
    )
}

/// Where the time went: per stage, the training speed, the study's wall time over its runs,
/// and the last run's wall time and memory.
fn compute_table(s: &Summary) -> String {
    let mut t = String::from("| stage | seconds (summed over cells) |\n|---|---|\n");
    for (stage, secs) in &s.stage_s {
        let _ = writeln!(t, "| {stage} | {secs:.0} |");
    }
    t.push('\n');
    if let Some(v) = s.train_steps_per_s {
        let _ = writeln!(
            t,
            "Policy training ran at {v:.0} optimizer steps/s per cell.\n"
        );
    }
    if let Some(timing) = &s.run
        && let Some(run) = timing.last()
    {
        if timing.runs.len() > 1 {
            let cut = match timing.runs.iter().filter(|r| !r.finished).count() {
                0 => String::new(),
                n => {
                    format!("; {n} of them were cut off, and count until their last finished cell")
                }
            };
            let _ = writeln!(
                t,
                "The study took {} runs into this directory: {:.0} s wall ({:.1} h) in total for {} cells run{cut}.\n",
                timing.runs.len(),
                timing.wall_s,
                timing.wall_s / 3600.0,
                timing.cells_run,
            );
        }
        let _ = writeln!(
            t,
            "Last run: {:.0} s wall ({:.1} min) for {} cells run and {} resumed, {} threads, {} cells at once, peak memory {}.\n",
            run.wall_s,
            run.wall_s / 60.0,
            run.cells_run,
            run.cells_resumed,
            run.threads,
            run.parallel_cells,
            run.peak_rss_mb
                .map_or("unknown".to_string(), |m| format!("{m:.0} MB"))
        );
    }
    t
}

fn table_row(row: &[Option<&Pooled>]) -> String {
    let best = row
        .iter()
        .flatten()
        .map(|p| p.rate())
        .fold(f64::NEG_INFINITY, f64::max);
    row.iter()
        .map(|p| match p {
            Some(p) if p.rate() == best && row.iter().flatten().count() > 1 => {
                format!("**{}**", fmt_rate(p))
            }
            Some(p) => fmt_rate(p),
            None => "—".into(),
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

/// Method names for a table header.
fn join_names(methods: &[Method]) -> String {
    methods
        .iter()
        .map(|m| m.name())
        .collect::<Vec<_>>()
        .join(" | ")
}
