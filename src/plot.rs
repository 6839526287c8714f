//! `plot`: small hand-written SVG figures in the style of a paper: a grid of panels with
//! shared axes, ticks at "nice" steps, lines with markers, shaded bands (confidence
//! intervals, IQRs), dashed reference lines and one legend for the figure.
//!
//! No plotting crate: a study needs four kinds of line plot, and SVG text is easy to test and
//! to diff. `NaN` y values break a line (a missing point), they are never drawn as 0.

use std::fmt::Write;

/// One line of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend entry (series with the same label share a color across panels).
    pub label: String,
    /// (x, y) points, in x order.
    pub points: Vec<(f64, f64)>,
    /// Optional band (x, lo, hi), drawn under the line.
    pub band: Vec<(f64, f64, f64)>,
    /// Draw circles at the points.
    pub markers: bool,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            band: Vec::new(),
            markers: true,
        }
    }

    pub fn with_band(mut self, band: Vec<(f64, f64, f64)>) -> Self {
        self.band = band;
        self
    }

    pub fn without_markers(mut self) -> Self {
        self.markers = false;
        self
    }
}

/// One panel (subplot).
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub series: Vec<Series>,
    /// Horizontal dashed reference lines (y, label), e.g. chance at 0.5.
    pub hlines: Vec<(f64, String)>,
}

/// How series colors are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Palette {
    /// Distinct hues for unordered categories (methods, tasks).
    Categorical,
    /// A dark-to-light ramp for ordered values (gap levels).
    Sequential,
}

/// A figure: panels in a grid, with shared axis labels and ranges.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub panels: Vec<Panel>,
    /// Fixed ranges; `None` fits the data (with a margin).
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Panels per row.
    pub columns: usize,
    pub palette: Palette,
}

const CATEGORICAL: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// A viridis-like ramp, t ∈ [0, 1].
fn sequential(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (220.0, 200.0, 30.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// Tick positions at 1, 2 or 5 × 10^k covering [lo, hi] with about `target` ticks.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn fit(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    if hi - lo < 1e-12 {
        return Some((lo - 0.5, hi + 0.5));
    }
    let pad = 0.05 * (hi - lo);
    Some((lo - pad, hi + pad))
}

const PANEL_W: f64 = 300.0;
const PANEL_H: f64 = 220.0;
const MARGIN_L: f64 = 62.0;
const MARGIN_R: f64 = 16.0;
const MARGIN_T: f64 = 30.0;
const MARGIN_B: f64 = 46.0;

impl Figure {
    /// A figure with default layout (up to 3 panels per row, categorical colors).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            panels: Vec::new(),
            x_range: None,
            y_range: None,
            columns: 3,
            palette: Palette::Categorical,
        }
    }

    /// Legend labels in first-seen order; their index picks the color.
    fn labels(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for s in self.panels.iter().flat_map(|p| &p.series) {
            if !out.contains(&s.label) {
                out.push(s.label.clone());
            }
        }
        out
    }

    fn color(&self, i: usize, n: usize) -> String {
        match self.palette {
            Palette::Categorical => CATEGORICAL[i % CATEGORICAL.len()].to_string(),
            Palette::Sequential => sequential(if n <= 1 {
                0.0
            } else {
                i as f64 / (n - 1) as f64
            }),
        }
    }

    /// The figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let labels = self.labels();
        let cols = self.columns.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        let cell_w = MARGIN_L + PANEL_W + MARGIN_R;
        let cell_h = MARGIN_T + PANEL_H + MARGIN_B;
        let title_h = 34.0;
        let width = cell_w * cols as f64 + 10.0;
        // Legend columns as wide as the longest label (about 7 px per character at 12 px).
        let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let col_w = (longest as f64 * 7.0 + 50.0).max(90.0);
        let legend_cols = (((width - 20.0) / col_w).floor() as usize).clamp(1, 8);
        let legend_h = 22.0 * labels.len().div_ceil(legend_cols) as f64 + 12.0;
        let height = title_h + cell_h * rows as f64 + legend_h;

        let all = || self.panels.iter().flat_map(|p| &p.series);
        let (x0, x1) = self
            .x_range
            .or_else(|| fit(all().flat_map(|s| s.points.iter().map(|p| p.0))))
            .unwrap_or((0.0, 1.0));
        let (y0, y1) = self
            .y_range
            .or_else(|| {
                fit(all()
                    .flat_map(|s| {
                        s.points
                            .iter()
                            .map(|p| p.1)
                            .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
                    })
                    .chain(
                        self.panels
                            .iter()
                            .flat_map(|p| p.hlines.iter().map(|h| h.0)),
                    ))
            })
            .unwrap_or((0.0, 1.0));
        let xt = nice_ticks(x0, x1, 5);
        let yt = nice_ticks(y0, y1, 5);

        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="Helvetica, Arial, sans-serif" font-size="12">
<rect width="100%" height="100%" fill="white"/>
<text x="{:.1}" y="22" text-anchor="middle" font-size="15" font-weight="bold">{}</text>
"#,
            width / 2.0,
            esc(&self.title)
        );
        for (pi, panel) in self.panels.iter().enumerate() {
            let ox = 5.0 + cell_w * (pi % cols) as f64 + MARGIN_L;
            let oy = title_h + cell_h * (pi / cols) as f64 + MARGIN_T;
            let px = |x: f64| ox + (x - x0) / (x1 - x0) * PANEL_W;
            let py = |y: f64| oy + PANEL_H - (y - y0) / (y1 - y0) * PANEL_H;
            let _ = writeln!(
                s,
                r#"<g><text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13">{}</text>"#,
                ox + PANEL_W / 2.0,
                oy - 10.0,
                esc(&panel.title)
            );
            let _ = writeln!(
                s,
                r##"<defs><clipPath id="clip{pi}"><rect x="{ox:.1}" y="{oy:.1}" width="{PANEL_W}" height="{PANEL_H}"/></clipPath></defs>"##
            );
            // Grid and ticks.
            for &t in &yt {
                let y = py(t);
                let _ = writeln!(
                    s,
                    r##"<line x1="{ox:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e6e6e6"/><line x1="{:.1}" y1="{y:.1}" x2="{ox:.1}" y2="{y:.1}" stroke="black"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                    ox + PANEL_W,
                    ox - 4.0,
                    ox - 7.0,
                    y + 4.0,
                    fmt_tick(t)
                );
            }
            for &t in &xt {
                let x = px(t);
                let yb = oy + PANEL_H;
                let _ = writeln!(
                    s,
                    r##"<line x1="{x:.1}" y1="{oy:.1}" x2="{x:.1}" y2="{yb:.1}" stroke="#e6e6e6"/><line x1="{x:.1}" y1="{yb:.1}" x2="{x:.1}" y2="{:.1}" stroke="black"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                    yb + 4.0,
                    yb + 17.0,
                    fmt_tick(t)
                );
            }
            let _ = writeln!(
                s,
                r#"<rect x="{ox:.1}" y="{oy:.1}" width="{PANEL_W}" height="{PANEL_H}" fill="none" stroke="black"/>"#
            );
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                ox + PANEL_W / 2.0,
                oy + PANEL_H + 36.0,
                esc(&self.x_label)
            );
            let (lx, ly) = (ox - 46.0, oy + PANEL_H / 2.0);
            let _ = writeln!(
                s,
                r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
                esc(&self.y_label)
            );
            let _ = writeln!(s, r#"<g clip-path="url(#clip{pi})">"#);
            for (y, _) in &panel.hlines {
                let yy = py(*y);
                let _ = writeln!(
                    s,
                    r##"<line x1="{ox:.1}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="#555" stroke-dasharray="5,4"/>"##,
                    ox + PANEL_W,
                );
            }
            for series in &panel.series {
                let ci = labels.iter().position(|l| l == &series.label).unwrap_or(0);
                let color = self.color(ci, labels.len());
                // Bands: one polygon per run of finite values.
                for run in finite_runs(&series.band, |b| {
                    b.0.is_finite() && b.1.is_finite() && b.2.is_finite()
                }) {
                    let mut pts: Vec<String> = run
                        .iter()
                        .map(|b| format!("{:.1},{:.1}", px(b.0), py(b.2)))
                        .collect();
                    pts.extend(
                        run.iter()
                            .rev()
                            .map(|b| format!("{:.1},{:.1}", px(b.0), py(b.1))),
                    );
                    let _ = writeln!(
                        s,
                        r#"<polygon points="{}" fill="{color}" fill-opacity="0.15" stroke="none"/>"#,
                        pts.join(" ")
                    );
                }
                for run in finite_runs(&series.points, |p| p.0.is_finite() && p.1.is_finite()) {
                    let pts: Vec<String> = run
                        .iter()
                        .map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1)))
                        .collect();
                    let _ = writeln!(
                        s,
                        r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="1.8"/>"#,
                        pts.join(" ")
                    );
                    if series.markers {
                        for p in run {
                            let _ = writeln!(
                                s,
                                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{color}"/>"#,
                                px(p.0),
                                py(p.1)
                            );
                        }
                    }
                }
            }
            // Reference labels last and haloed: every accuracy curve converges on chance at
            // the right end, where it covered the label.
            for (y, label) in &panel.hlines {
                let _ = writeln!(
                    s,
                    r##"<text x="{:.1}" y="{:.1}" text-anchor="end" fill="#555" font-size="10" stroke="white" stroke-width="3" paint-order="stroke">{}</text>"##,
                    ox + PANEL_W - 4.0,
                    py(*y) - 4.0,
                    esc(label)
                );
            }
            let _ = writeln!(s, "</g></g>");
        }
        // Legend.
        let ly0 = title_h + cell_h * rows as f64 + 8.0;
        for (i, label) in labels.iter().enumerate() {
            let x = 15.0 + col_w * (i % legend_cols) as f64;
            let y = ly0 + 22.0 * (i / legend_cols) as f64;
            let color = self.color(i, labels.len());
            let _ = writeln!(
                s,
                r#"<line x1="{x:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{color}" stroke-width="2.5"/><circle cx="{:.1}" cy="{y:.1}" r="3" fill="{color}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                x + 26.0,
                x + 13.0,
                x + 32.0,
                y + 4.0,
                esc(label)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

/// An SVG rasterizer found on `PATH` (`rsvg-convert` or `resvg`), looked up once.
fn rasterizer() -> Option<&'static str> {
    static FOUND: std::sync::OnceLock<Option<&'static str>> = std::sync::OnceLock::new();
    *FOUND.get_or_init(|| {
        ["rsvg-convert", "resvg"].into_iter().find(|tool| {
            std::process::Command::new(tool)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
    })
}

/// Renders `svg` to `png` at 2× with an external rasterizer, if one is installed; `false`
/// when none is (PNG is a convenience for slides, the SVG is the figure). The PNG appears
/// atomically: the tool writes a temp file that is renamed.
pub fn svg_to_png(svg: &std::path::Path, png: &std::path::Path) -> bool {
    let Some(tool) = rasterizer() else {
        return false;
    };
    let tmp = png.with_extension(format!("png.tmp-{}", std::process::id()));
    let mut cmd = std::process::Command::new(tool);
    match tool {
        "rsvg-convert" => cmd
            .args(["-z", "2", "-b", "white", "-o"])
            .arg(&tmp)
            .arg(svg),
        _ => cmd.args(["--zoom", "2"]).arg(svg).arg(&tmp),
    };
    let ok = cmd.output().is_ok_and(|o| o.status.success()) && std::fs::rename(&tmp, png).is_ok();
    if !ok {
        let _ = std::fs::remove_file(&tmp);
    }
    ok
}

/// Maximal runs of consecutive items that pass `ok`.
fn finite_runs<T: Copy>(items: &[T], ok: impl Fn(&T) -> bool) -> Vec<Vec<T>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for it in items {
        if ok(it) {
            cur.push(*it);
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ticks_cover_unit_interval_in_fifths() {
        let t: Vec<String> = nice_ticks(0.0, 1.0, 5).into_iter().map(fmt_tick).collect();
        assert_eq!(t, ["0", "0.2", "0.4", "0.6", "0.8", "1"]);
        let t: Vec<String> = nice_ticks(0.0, 99.0, 5).into_iter().map(fmt_tick).collect();
        assert_eq!(t, ["0", "20", "40", "60", "80"]);
    }

    #[test]
    fn nan_breaks_a_line_into_two() {
        let mut f = Figure::new("t", "x", "y");
        f.panels.push(Panel {
            title: "p".into(),
            series: vec![Series::new(
                "a",
                vec![(0.0, 0.1), (1.0, f64::NAN), (2.0, 0.3), (3.0, 0.4)],
            )],
            hlines: vec![],
        });
        let svg = f.to_svg();
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<circle").count(), 3 + 1); // 3 points + legend marker
    }
}
