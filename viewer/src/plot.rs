//! Figures, as PNG and SVG, from what runs leave on disk: a run directory (states,
//! disagreement, the network), several run directories side by side (the paper's
//! multi-panel figures), and an eigenratio sweep (figure 5).
//!
//! Text is rasterised from the bundled DejaVu Sans by ab_glyph, so PNGs need no
//! system font; SVGs name the family and carry the text as text.

use crate::rundata::{Marker, MarkerKind, RunData};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rundir::files;
use rundir::rates::settled_value;
use std::path::{Path, PathBuf};
use thiserror::Error;
use topology::sweep::Sweep;

/// The bundled font (DejaVu Sans, Bitstream Vera licence: `assets/fonts/`).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// The family every text style here asks for.
const FAMILY: &str = "sans-serif";

/// A figure could not be made.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A run directory or data file is missing or malformed.
    #[error("{path}: {why}")]
    Input {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// The drawing backend failed (e.g. the output directory is not writable).
    #[error("drawing {path}: {why}")]
    Draw {
        /// The output file.
        path: String,
        /// The backend's message.
        why: String,
    },
    /// The bundled font did not load.
    #[error("the bundled font does not load")]
    Font,
}

impl From<rundir::files::RunDirError> for PlotError {
    fn from(e: rundir::files::RunDirError) -> PlotError {
        PlotError::input(&e.path, e.why)
    }
}

impl PlotError {
    /// A missing or malformed input file, and what is wrong with it.
    pub fn input(path: &Path, why: impl Into<String>) -> PlotError {
        PlotError::Input {
            path: path.display().to_string(),
            why: why.into(),
        }
    }
}

fn register_font() -> Result<(), PlotError> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// A figure that can be drawn on any backend.
trait Figure {
    /// Pixels (PNG) or user units (SVG).
    fn size(&self) -> (u32, u32);
    /// Draws on a white area; errors as strings (the backend's type differs).
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Writes `<stem>.png` and `<stem>.svg`.
fn save<F: Figure>(fig: &F, stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
    register_font()?;
    let png = PathBuf::from(format!("{}.png", stem.display()));
    let svg = PathBuf::from(format!("{}.svg", stem.display()));
    let err = |p: &Path| {
        let path = p.display().to_string();
        move |why: String| PlotError::Draw { path, why }
    };
    {
        let (w, h) = fig.size();
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(de).map_err(err(&png))?;
            fig.draw(&root).map_err(err(&png))?;
            root.present().map_err(de).map_err(err(&png))?;
        }
        write_png(&png, w, h, &rgb).map_err(de).map_err(err(&png))?;
    }
    {
        let root = SVGBackend::new(&svg, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(de).map_err(err(&svg))?;
        fig.draw(&root).map_err(err(&svg))?;
        root.present().map_err(de).map_err(err(&svg))?;
    }
    Ok(vec![png, svg])
}

/// An RGB buffer as a PNG, compressed harder than the bitmap backend does (the
/// figures are committed under docs/): a third of the size, same pixels.
fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), png::EncodingError> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()
}

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size).into_font())
}

const HONEST: RGBColor = RGBColor(70, 110, 160);
const ATTACKED: RGBColor = RGBColor(205, 30, 30);
const DEFENDED: RGBColor = RGBColor(20, 150, 60);
const ALARM: RGBColor = RGBColor(230, 140, 0);
const DISTURBED: RGBColor = RGBColor(120, 60, 170);
/// Runs overlaid in one figure: none of them red or green, which mark events.
const RUNS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(20, 20, 20),
    RGBColor(140, 86, 75),
    RGBColor(23, 170, 190),
];

fn marker_color(k: MarkerKind) -> RGBColor {
    match k {
        MarkerKind::Attack => ATTACKED,
        MarkerKind::Alarm => ALARM,
        MarkerKind::Countermeasure => DEFENDED,
        MarkerKind::Disturbance => DISTURBED,
    }
}

/// A data range with a margin; never empty.
fn padded(lo: f64, hi: f64, log: bool) -> (f64, f64) {
    // Axes stay within ±AXIS_LIMIT: a range that reaches f64's end (a run that
    // overflowed) has no finite padding, and an infinite axis has no ticks.
    const AXIS_LIMIT: f64 = f64::MAX / 8.0;
    let clamp = |v: f64, floor: f64| {
        if v.is_nan() {
            floor
        } else {
            v.clamp(floor, AXIS_LIMIT)
        }
    };
    if log {
        let (lo, hi) = (clamp(lo, 1e-300), clamp(hi, 1e-300));
        if hi <= lo {
            return (lo / 10.0, clamp(lo * 10.0, 1e-300));
        }
        let m = (hi / lo).powf(0.05);
        (clamp(lo / m, 1e-300), clamp(hi * m, 1e-300))
    } else {
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            // Nothing (lo = ∞, hi = −∞) or a single value: one unit around it.
            let c = if lo.is_finite() {
                clamp(lo, -AXIS_LIMIT)
            } else {
                0.0
            };
            // One unit, unless a unit is lost in c's rounding (|c| ≫ 1).
            let w = if c + 1.0 == c { 0.05 * c.abs() } else { 1.0 };
            return (c - w, c + w);
        }
        let (lo, hi) = (clamp(lo, -AXIS_LIMIT), clamp(hi, -AXIS_LIMIT));
        let m = 0.05 * (hi - lo);
        (clamp(lo - m, -AXIS_LIMIT), clamp(hi + m, -AXIS_LIMIT))
    }
}

/// Every agent's deviation e_i,c(k) − mean_j e_j,c(k) (e = x − h) over time, one
/// panel per state component; attacked agents red, defensively grounded green;
/// attack, alarm and countermeasure steps marked.
struct States<'a> {
    run: &'a RunData,
    /// Components to draw (0-based).
    components: Vec<usize>,
    title: String,
}

fn draw_states_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &RunData,
    c: usize,
    caption: &str,
    legend: bool,
) -> Result<(), String> {
    let dev = run.deviation(c);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in dev.iter().flatten() {
        if v.is_finite() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    let (lo, hi) = padded(lo, hi, false);
    let steps = run.steps().max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..steps, lo..hi)
        .map_err(de)?;
    draw_mesh(&mut chart, "step k", &format!("x{} − mean", c + 1), false)?;
    let n = run.n;
    let mut honest_labelled = false;
    // Honest agents first, so the attacked and defended ones are drawn on top.
    for i in (0..n).filter(|i| {
        !run.attacked.contains(i) && !run.defended.contains(i) && !run.disturbed.contains(i)
    }) {
        let series = chart
            .draw_series(LineSeries::new(
                dev.iter().enumerate().map(|(k, row)| (k as f64, row[i])),
                HONEST.mix(0.55).stroke_width(1),
            ))
            .map_err(de)?;
        if !honest_labelled {
            honest_labelled = true;
            series.label("honest agents").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], HONEST.stroke_width(2))
            });
        }
    }
    for (set, color, what) in [
        (&run.disturbed, DISTURBED, "disturbed"),
        (&run.defended, DEFENDED, "grounded by the defender"),
        (&run.attacked, ATTACKED, "attacked"),
    ] {
        for &i in set.iter() {
            if i >= n {
                continue;
            }
            chart
                .draw_series(LineSeries::new(
                    dev.iter().enumerate().map(|(k, row)| (k as f64, row[i])),
                    color.stroke_width(2),
                ))
                .map_err(de)?
                .label(format!("node {i} ({what})"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
        }
    }
    draw_markers(&mut chart, &run.markers, lo, hi, false)?;
    if legend {
        // Upper right: the markers' labels sit at the top left, near the events.
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The width in pixels of `text` at `size` points in DejaVu Sans, near enough for
/// a background box (the average advance is about 0.55 em).
fn label_width(text: &str, size: u32) -> i32 {
    (text.chars().count() as f64 * 0.55 * size as f64).ceil() as i32
}

/// Axes, grid and their labels, alike in every figure: numbers of the x axis as
/// integers, of a log y axis in powers of ten.
fn draw_mesh<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
    y_log: bool,
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(font(14))
        .axis_desc_style(font(16))
        .light_line_style(RGBColor(235, 235, 235));
    if y_log {
        mesh.y_label_formatter(&|v| format!("{v:.0e}"));
    }
    mesh.draw().map_err(de)
}

/// The legend box, alike in every figure.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(font(14))
        .draw()
        .map_err(de)
}

/// Vertical lines at the markers' steps, labelled at the top.
fn draw_markers<DB: DrawingBackend, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    markers: &[Marker],
    lo: f64,
    hi: f64,
    log: bool,
) -> Result<(), String>
where
    Y: Ranged<ValueType = f64>,
{
    let mut last_label_at: Option<f64> = None;
    let mut row = 0;
    for m in markers {
        let x = m.step as f64;
        let color = marker_color(m.kind);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x, lo), (x, hi)],
                color.stroke_width(2),
            )))
            .map_err(de)?;
        // Labels of nearby markers are stacked so they do not overprint.
        let span = chart.x_range().end - chart.x_range().start;
        row = match last_label_at {
            Some(p) if (x - p).abs() < 0.12 * span => row + 1,
            _ => 0,
        };
        last_label_at = Some(x);
        let frac = 0.97 - 0.07 * row as f64;
        let y = if log {
            (lo.ln() + frac * (hi.ln() - lo.ln())).exp()
        } else {
            lo + frac * (hi - lo)
        };
        // Offset in pixels, so the label clears its line at any zoom; on a
        // light box, so curves behind it do not strike it through.
        let text = format!("{} (k = {})", m.label, m.step);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((x, y))
                    + Rectangle::new(
                        [(3, -1), (9 + label_width(&text, 14), 16)],
                        WHITE.mix(0.8).filled(),
                    )
                    + Text::new(text, (6, 0), font(14).color(&color)),
            ))
            .map_err(de)?;
    }
    Ok(())
}

impl Figure for States<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 60 + 380 * self.components.len() as u32)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(24)).map_err(de)?;
        let panels = area.split_evenly((self.components.len(), 1));
        for (p, &c) in panels.iter().zip(&self.components) {
            draw_states_panel(p, self.run, c, &format!("state x{}", c + 1), true)?;
        }
        Ok(())
    }
}

/// D(k) on a log axis with the events marked.
struct Disagreement<'a> {
    runs: Vec<(&'a RunData, String)>,
    title: String,
}

impl Figure for Disagreement<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 560)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let (mut lo, mut hi) = (f64::INFINITY, 0f64);
        let mut steps = 1.0f64;
        for (r, _) in &self.runs {
            steps = steps.max(r.steps() as f64);
            for &d in &r.disagreement {
                if d > 0.0 && d.is_finite() {
                    lo = lo.min(d);
                    hi = hi.max(d);
                }
            }
        }
        if !lo.is_finite() {
            (lo, hi) = (1e-3, 1.0);
        }
        let (lo, hi) = padded(lo, hi, true);
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, font(22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(0f64..steps, (lo..hi).log_scale())
            .map_err(de)?;
        draw_mesh(&mut chart, "step k", "disagreement D(k) = ‖e − 1⊗ē‖", true)?;
        for (i, (r, label)) in self.runs.iter().enumerate() {
            let color = if self.runs.len() == 1 {
                RGBColor(20, 20, 20)
            } else {
                RUNS[i % RUNS.len()]
            };
            chart
                .draw_series(LineSeries::new(
                    r.disagreement
                        .iter()
                        .enumerate()
                        .filter(|(_, d)| **d > 0.0 && d.is_finite())
                        .map(|(k, &d)| (k as f64, d)),
                    color.stroke_width(2),
                ))
                .map_err(de)?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            // A run that settled on a non-zero D (followers held by a frozen
            // leader) converges in |D − D_end|: drawn dashed, as the rates are fitted.
            if let Some(end) = settled_value(&r.disagreement) {
                // From the last event on: before it the dynamics were others.
                let from = r.markers.iter().map(|m| m.step as usize).max().unwrap_or(0);
                let pts: Vec<(f64, f64)> = r
                    .disagreement
                    .iter()
                    .enumerate()
                    .skip(from)
                    .map(|(k, &d)| (k as f64, (d - end).abs()))
                    .filter(|(_, v)| *v >= lo && v.is_finite())
                    .collect();
                chart
                    .draw_series(DashedLineSeries::new(
                        pts,
                        6,
                        4,
                        color.mix(0.7).stroke_width(1),
                    ))
                    .map_err(de)?
                    .label(format!("|D(k) − D(end)|, {label}"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.mix(0.7).stroke_width(1))
                    });
            }
        }
        // Markers of every run, once per (kind, step).
        let mut markers: Vec<Marker> = self
            .runs
            .iter()
            .flat_map(|(r, _)| r.markers.iter().cloned())
            .collect();
        markers.sort_by_key(|m| m.step);
        markers.dedup_by(|a, b| a.step == b.step && a.kind == b.kind && a.label == b.label);
        draw_markers(&mut chart, &markers, lo, hi, true)?;
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    }
}

/// The graph on a circle (node 0 at the top, ascending clockwise), like the
/// paper's figure 1, with the attacked and defensively grounded nodes coloured.
struct Network<'a> {
    run: &'a RunData,
    title: String,
}

impl Figure for Network<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 960)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(24)).map_err(de)?;
        let (w, h) = area.dim_in_pixel();
        let (cx, cy) = (w as f64 / 2.0, (h as f64 - 60.0) / 2.0 + 10.0);
        let radius = 0.40 * (w.min(h) as f64 - 60.0);
        let n = self.run.graph.n();
        let labels = n <= 60;
        let node_r: i32 = if n <= 30 {
            16
        } else if n <= 60 {
            11
        } else {
            4
        };
        let pos = |i: usize| {
            let t = std::f64::consts::TAU * i as f64 / n as f64 - std::f64::consts::FRAC_PI_2;
            (
                (cx + radius * t.cos()) as i32,
                (cy + radius * t.sin()) as i32,
            )
        };
        let edge_alpha = if n <= 60 { 0.45 } else { 0.15 };
        for &(a, b) in self.run.graph.edges() {
            area.draw(&PathElement::new(
                vec![pos(a), pos(b)],
                RGBColor(120, 120, 120).mix(edge_alpha).stroke_width(1),
            ))
            .map_err(de)?;
        }
        for i in 0..n {
            let color = if self.run.attacked.contains(&i) {
                ATTACKED
            } else if self.run.defended.contains(&i) {
                DEFENDED
            } else {
                HONEST
            };
            let special = color != HONEST;
            let r = if special { node_r.max(9) } else { node_r };
            area.draw(&Circle::new(pos(i), r, color.filled()))
                .map_err(de)?;
            if labels || special {
                let (x, y) = pos(i);
                let style = if labels {
                    font(if node_r >= 16 { 15 } else { 11 })
                        .color(&WHITE)
                        .pos(Pos::new(HPos::Center, VPos::Center))
                } else {
                    font(14)
                        .color(&color)
                        .pos(Pos::new(HPos::Left, VPos::Center))
                };
                let at = if labels { (x, y) } else { (x + 12, y) };
                area.draw(&Text::new(i.to_string(), at, style))
                    .map_err(de)?;
            }
        }
        // Legend along the bottom.
        let y = h as i32 - 40;
        let mut x = 30;
        for (color, text) in [
            (HONEST, "honest agent".to_string()),
            (ATTACKED, format!("attacked {:?}", self.run.attacked)),
            (
                DEFENDED,
                format!("grounded by the defender {:?}", self.run.defended),
            ),
        ] {
            area.draw(&Circle::new((x, y), 8, color.filled()))
                .map_err(de)?;
            area.draw(&Text::new(
                text.clone(),
                (x + 14, y),
                font(16).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(de)?;
            x += 30 + 9 * text.chars().count() as i32;
        }
        Ok(())
    }
}

/// Figure 5 (labels avoid combining overbars: ab_glyph does not place them):
/// eigenratios (left) and λ2, λ̄1 with Lemma 1's bound (right) against N.
struct EigenratioFigure<'a> {
    sweep: &'a Sweep,
}

fn log_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0f64);
    for v in vals.filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    padded(lo, hi, true)
}

impl Figure for EigenratioFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 620)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let s = self.sweep;
        let area = area
            .titled(
                &format!(
                    "random {}-regular graphs: eigenratio against N (medians over {} seeds)",
                    s.d, s.seeds
                ),
                font(22),
            )
            .map_err(de)?;
        let panels = area.split_evenly((1, 2));
        let ns: Vec<f64> = s.rows.iter().map(|r| r.n as f64).collect();
        let (nlo, nhi) = log_range(ns.iter().copied());
        type Curve = (
            &'static str,
            RGBColor,
            fn(&topology::sweep::SweepRow) -> f64,
        );
        let left: Vec<Curve> = vec![
            ("r = λ2/λN (nongrounded)", RGBColor(30, 90, 200), |r| r.r),
            ("grounded r = λ1/λmax of L_S, median node", ALARM, |r| {
                r.r_bar
            }),
            ("grounded r, worst node", ATTACKED, |r| r.r_bar_worst),
            (
                "bound on grounded r: 1/(N−1)",
                RGBColor(90, 90, 90),
                |r| r.r_bar_bound,
            ),
        ];
        let right: Vec<Curve> = vec![
            ("λ2 (nongrounded)", RGBColor(30, 90, 200), |r| r.lambda2),
            ("grounded λ1 (of L_S), median node", ALARM, |r| {
                r.lambda_bar1
            }),
            ("grounded λ1, worst node", ATTACKED, |r| {
                r.lambda_bar1_worst
            }),
            (
                "Lemma 1: grounded λ1 ≤ d/(N−1)",
                RGBColor(90, 90, 90),
                |r| r.lambda_bar1_bound,
            ),
        ];
        for (p, curves, ydesc, limit) in [
            (&panels[0], &left, "eigenratio", Some(s.r_limit)),
            (&panels[1], &right, "eigenvalue", None),
        ] {
            let (ylo, yhi) = log_range(
                s.rows
                    .iter()
                    .flat_map(|r| curves.iter().map(move |c| (c.2)(r)))
                    .chain(limit),
            );
            let mut chart = ChartBuilder::on(p)
                .margin(14)
                .x_label_area_size(44)
                .y_label_area_size(80)
                .build_cartesian_2d((nlo..nhi).log_scale(), (ylo..yhi).log_scale())
                .map_err(de)?;
            draw_mesh(&mut chart, "N (nodes)", ydesc, true)?;
            for (i, (label, color, f)) in curves.iter().enumerate() {
                let color = *color;
                let bound = i == curves.len() - 1;
                let style = if bound {
                    color.stroke_width(1)
                } else {
                    color.stroke_width(2)
                };
                chart
                    .draw_series(LineSeries::new(
                        s.rows.iter().map(|r| (r.n as f64, f(r))),
                        style,
                    ))
                    .map_err(de)?
                    .label(*label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                if !bound {
                    chart
                        .draw_series(
                            s.rows
                                .iter()
                                .map(|r| Circle::new((r.n as f64, f(r)), 3, color.filled())),
                        )
                        .map_err(de)?;
                }
            }
            if let Some(lim) = limit {
                let style = RGBColor(30, 90, 200).mix(0.5).stroke_width(1);
                chart
                    .draw_series(LineSeries::new(vec![(nlo, lim), (nhi, lim)], style))
                    .map_err(de)?
                    .label(format!("limit of r: {lim:.4} (Friedman)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            draw_legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        Ok(())
    }
}

/// Several runs side by side: one panel of state component `c` per run.
struct Panels<'a> {
    runs: Vec<(&'a RunData, String)>,
    component: usize,
    title: String,
}

impl Figure for Panels<'_> {
    fn size(&self) -> (u32, u32) {
        let cols = self.runs.len().min(2) as u32;
        let rows = self.runs.len().div_ceil(2) as u32;
        (700 * cols.max(1), 60 + 420 * rows.max(1))
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(24)).map_err(de)?;
        let cols = self.runs.len().min(2);
        let rows = self.runs.len().div_ceil(2);
        let panels = area.split_evenly((rows.max(1), cols.max(1)));
        for (p, (run, label)) in panels.iter().zip(&self.runs) {
            draw_states_panel(p, run, self.component, label, true)?;
        }
        Ok(())
    }
}

/// The figures of one run directory, written into it: `states`, `disagreement` and
/// `network`, each as PNG and SVG. Returns the files written.
pub fn plot_run(run: &RunData) -> Result<Vec<PathBuf>, PlotError> {
    let dir = run.dir.as_path();
    let mut out = Vec::new();
    out.extend(save(
        &States {
            run,
            components: (0..run.dim).collect(),
            title: format!(
                "{}: N = {}, deviation from the agents' mean",
                run.name, run.n
            ),
        },
        &dir.join(files::FIGURES[0]),
    )?);
    out.extend(save(
        &Disagreement {
            runs: vec![(run, format!("{} (N = {})", run.name, run.n))],
            title: format!("{}: disagreement", run.name),
        },
        &dir.join(files::FIGURES[1]),
    )?);
    out.extend(save(
        &Network {
            run,
            title: format!(
                "{}: the network (N = {}, {} edges)",
                run.name,
                run.n,
                run.graph.edges().len()
            ),
        },
        &dir.join(files::FIGURES[2]),
    )?);
    Ok(out)
}

/// Several runs in one figure: `<stem>` has one panel of state component
/// `component` (0-based) per run, `<stem>-disagreement` their D(k) overlaid.
pub fn plot_compare(
    runs: &[(&RunData, String)],
    component: usize,
    title: &str,
    stem: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    if let Some((r, _)) = runs.iter().find(|(r, _)| component >= r.dim) {
        return Err(PlotError::input(
            &r.dir,
            format!(
                "state component {} asked for, the run has {}",
                component + 1,
                r.dim
            ),
        ));
    }
    let mut out = save(
        &Panels {
            runs: runs.to_vec(),
            component,
            title: title.to_string(),
        },
        stem,
    )?;
    out.extend(save(
        &Disagreement {
            runs: runs.to_vec(),
            title: format!("{title}: disagreement"),
        },
        &PathBuf::from(format!("{}-disagreement", stem.display())),
    )?);
    Ok(out)
}

/// Figure 5 from a sweep file written by `topology sweep -o`.
pub fn plot_eigenratio(sweep_json: &Path, stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let text = std::fs::read_to_string(sweep_json)
        .map_err(|e| PlotError::input(sweep_json, e.to_string()))?;
    let sweep: Sweep = serde_json::from_str(&text).map_err(|e| {
        PlotError::input(
            sweep_json,
            format!("not a sweep written by `topology sweep`: {e}"),
        )
    })?;
    if sweep.rows.is_empty() {
        return Err(PlotError::input(sweep_json, "the sweep has no rows"));
    }
    save(&EigenratioFigure { sweep: &sweep }, stem)
}

#[cfg(test)]
mod tests {
    use super::padded;

    #[test]
    fn axes_stay_finite_and_ordered_whatever_the_data() {
        for log in [false, true] {
            for (lo, hi) in [
                (1.0, 2.0),
                (-1e308, 1e308),
                (f64::MAX, f64::MAX),
                (f64::INFINITY, f64::NEG_INFINITY),
                (1e-320, 1e308),
                (3.0, 3.0),
            ] {
                let (a, b) = padded(lo, hi, log);
                assert!(
                    a.is_finite() && b.is_finite() && a < b,
                    "{lo}, {hi}, log {log}: {a}, {b}"
                );
            }
        }
        // Ordinary ranges are padded by 5 % as ever.
        assert_eq!(padded(0.0, 10.0, false), (-0.5, 10.5));
    }
}
