//! Figures, as PNG and SVG, from what runs leave on disk: a run directory (states,
//! disagreement, the network), several run directories side by side (the paper's
//! multi-panel figures), and an eigenratio sweep (figure 5).
//!
//! Text is rasterised from the bundled DejaVu Sans by ab_glyph, so PNGs need no
//! system font; SVGs name the family and carry the text as text.

use crate::axis::{draw_line, linear_label, log_axis, log_label, padded};
use crate::error::PlotError;
use crate::rundata::{Marker, MarkerKind, RunData};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rundir::files;
use rundir::rates::settled_value;
use std::path::{Path, PathBuf};
use topology::sweep::Sweep;

/// The bundled font (DejaVu Sans, Bitstream Vera licence: `assets/fonts/`).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// The family every text style here asks for.
const FAMILY: &str = "sans-serif";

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

/// Shades for several nodes of one role, so that each has its own colour: reds
/// for attacked nodes, greens for defensively grounded ones, purples for
/// disturbed ones; the first of each is the role's colour.
const REDS: [RGBColor; 4] = [
    ATTACKED,
    RGBColor(150, 20, 80),
    RGBColor(235, 105, 50),
    RGBColor(110, 10, 10),
];
const GREENS: [RGBColor; 4] = [
    DEFENDED,
    RGBColor(120, 185, 30),
    RGBColor(0, 120, 120),
    RGBColor(60, 90, 20),
];
const PURPLES: [RGBColor; 3] = [DISTURBED, RGBColor(190, 90, 200), RGBColor(70, 30, 120)];

/// `c` at opacity `a` over white, as an opaque colour.
fn lighter(c: RGBColor, a: f64) -> RGBColor {
    let m = |v: u8| (a * v as f64 + (1.0 - a) * 255.0).round() as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// The colour of the `k`-th node of a role.
fn shade(shades: &[RGBColor], k: usize) -> RGBColor {
    shades[k % shades.len()]
}

fn marker_color(k: MarkerKind) -> RGBColor {
    match k {
        MarkerKind::Attack => ATTACKED,
        MarkerKind::Alarm => ALARM,
        MarkerKind::Countermeasure => DEFENDED,
        MarkerKind::Disturbance => DISTURBED,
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
) -> Result<(), String> {
    let (dev, y_desc) = run.deviation_for_plot(c);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in dev.iter().flatten() {
        if v.is_finite() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    let (lo, hi) = padded(lo, hi, false);
    let steps = run.steps().max(1) as f64;
    let n = run.n;
    // Each node of a role its own shade, so that two of them can be told apart.
    let special: Vec<(usize, RGBColor, &str)> = [
        (&run.disturbed, &PURPLES[..], "disturbed"),
        (&run.defended, &GREENS[..], "grounded by the defender"),
        (&run.attacked, &REDS[..], "attacked"),
    ]
    .into_iter()
    .flat_map(|(set, shades, what)| {
        set.iter()
            .filter(|&&i| i < n)
            .enumerate()
            .map(move |(k, &i)| (i, shade(shades, k), what))
    })
    .collect();
    let mut keys = vec![Key::new("honest agents", HONEST, 2)];
    keys.extend(
        special
            .iter()
            .map(|&(i, color, what)| Key::new(format!("node {i} ({what})"), color, 3)),
    );
    const Y_AREA: i32 = 70;
    let markers: Vec<Tagged> = run.markers.iter().map(|m| (m.clone(), vec![])).collect();
    let frame = Frame::new(area.dim_in_pixel().0, Y_AREA, steps, &markers, keys);
    let body = Frame::captioned(area, caption, 20)?;
    let mut chart = frame
        .builder(&body, Y_AREA)
        .build_cartesian_2d(0f64..steps, lo..hi)
        .map_err(de)?;
    draw_mesh(&mut chart, &run.step_label(), &y_desc, (false, false))?;
    // Honest agents first, so the attacked and defended ones are drawn on top.
    for i in (0..n).filter(|i| special.iter().all(|s| s.0 != *i)) {
        draw_line(
            &mut chart,
            dev.iter().enumerate().map(|(k, row)| (k as f64, row[i])),
            HONEST.mix(0.55).stroke_width(1),
        )?;
    }
    for &(i, color, _) in &special {
        draw_line(
            &mut chart,
            dev.iter().enumerate().map(|(k, row)| (k as f64, row[i])),
            color.stroke_width(2),
        )?;
    }
    frame.draw(&body, &mut chart, lo, hi)
}

/// The width in pixels of `text` at `size` points in DejaVu Sans, near enough for
/// a background box (the average advance is about 0.55 em).
fn label_width(text: &str, size: u32) -> i32 {
    (text.chars().count() as f64 * 0.55 * size as f64).ceil() as i32
}

/// Axes, grid and their labels, alike in every figure: numbers of the x axis as
/// integers, of a linear y axis with the decimals its span needs, of a log y
/// axis in powers of ten.
fn draw_mesh<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    x_desc: &str,
    y_desc: &str,
    (x_log, y_log): (bool, bool),
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let y = chart.y_range();
    let span = (y.end - y.start).abs();
    let linear = move |v: &f64| linear_label(*v, span);
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(14))
        .axis_desc_style(font(16))
        .light_line_style(RGBColor(235, 235, 235));
    if x_log {
        // Counts (N) as integers; what lies below 1 (rates, variances) as powers of 10.
        mesh.x_label_formatter(&|v| {
            if *v >= 1.0 {
                format!("{v:.0}")
            } else {
                log_label(*v)
            }
        });
    } else {
        mesh.x_label_formatter(&|v| linear_label(*v, 100.0));
    }
    if y_log {
        mesh.y_label_formatter(&|v| log_label(*v));
    } else {
        mesh.y_label_formatter(&linear);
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

/// One entry of a legend drawn below a plot, outside the data.
struct Key {
    label: String,
    color: RGBColor,
    width: u32,
    dashed: bool,
}

impl Key {
    fn new(label: impl Into<String>, color: RGBColor, width: u32) -> Key {
        Key {
            label: label.into(),
            color,
            width,
            dashed: false,
        }
    }
    fn pixels(&self) -> i32 {
        28 + label_width(&self.label, 14)
    }
}

/// A row of 14-point text.
const ROW: i32 = 18;
/// Space around a chart.
const MARGIN: i32 = 12;
/// Space right of a time chart: half the last step's label sticks out past the
/// plot's edge ("2500" is about 40 pixels wide).
const MARGIN_RIGHT: i32 = MARGIN + 20;

/// Places labels of widths `widths`, each starting at `starts[i]` (kept within
/// `left..right`), in the first row where it clears the labels before it by
/// `gap`: each label's row and x. Labels of events close in time go in rows
/// above one another instead of over one another.
fn place(starts: &[i32], widths: &[i32], left: i32, right: i32, gap: i32) -> Vec<(usize, i32)> {
    let mut free: Vec<i32> = Vec::new();
    starts
        .iter()
        .zip(widths)
        .map(|(&x0, &w)| {
            let x = x0.min(right - w).max(left);
            let row = free.iter().position(|&f| f <= x).unwrap_or_else(|| {
                free.push(i32::MIN);
                free.len() - 1
            });
            free[row] = x + w + gap;
            (row, x)
        })
        .collect()
}

/// Lays items of widths `widths` out left to right from `left`, wrapping at
/// `right`: each item's row and x.
fn flow(widths: &[i32], left: i32, right: i32, gap: i32) -> Vec<(usize, i32)> {
    let (mut row, mut x) = (0, left);
    widths
        .iter()
        .map(|&w| {
            if x > left && x + w > right {
                row += 1;
                x = left;
            }
            let at = (row, x);
            x += w + gap;
            at
        })
        .collect()
}

fn rows(placed: &[(usize, i32)]) -> i32 {
    placed.iter().map(|p| p.0 as i32 + 1).max().unwrap_or(0)
}

/// An event marker and the colours of the runs it belongs to (none: every run's,
/// or the figure has one run).
type Tagged = (Marker, Vec<RGBColor>);
/// The width of one run's swatch before an event's label.
const TAG: i32 = 16;

/// `items` once per marker, each with the tags of all its copies, in the order
/// they first appear.
fn merge<T: PartialEq + Clone>(items: &[(Marker, Vec<T>)]) -> Vec<(Marker, Vec<T>)> {
    let mut merged: Vec<(Marker, Vec<T>)> = Vec::new();
    for (m, tags) in items {
        match merged.iter_mut().find(|(n, _)| n == m) {
            Some((_, have)) => {
                for t in tags {
                    if !have.contains(t) {
                        have.push(t.clone());
                    }
                }
            }
            None => merged.push((m.clone(), tags.clone())),
        }
    }
    merged
}

/// Where a time-axis chart's events and legend go: the events' labels in a band
/// between the caption and the plot, the legend in rows below the x axis — never
/// over the data.
struct Frame {
    markers: Vec<(Tagged, String)>,
    labels: Vec<(usize, i32)>,
    keys: Vec<Key>,
    key_at: Vec<(usize, i32)>,
    band: i32,
    legend: i32,
}

impl Frame {
    /// The frame of a chart `width` pixels wide whose y labels take `y_area`,
    /// over `steps` steps.
    fn new(width: u32, y_area: i32, steps: f64, markers: &[Tagged], keys: Vec<Key>) -> Frame {
        let (left, right) = (MARGIN + y_area, width as i32 - MARGIN_RIGHT);
        let mut merged = merge(markers);
        merged.sort_by_key(|(m, _)| m.step);
        let markers: Vec<(Tagged, String)> = merged
            .into_iter()
            .map(|t| {
                let text = format!("{} (k = {})", t.0.label, t.0.step);
                (t, text)
            })
            .collect();
        let px = |k: u64| left + ((k as f64 / steps.max(1.0)) * (right - left) as f64) as i32;
        let starts: Vec<i32> = markers.iter().map(|((m, _), _)| px(m.step) + 3).collect();
        let widths: Vec<i32> = markers
            .iter()
            .map(|((_, tags), t)| TAG * tags.len() as i32 + label_width(t, 14))
            .collect();
        let labels = place(&starts, &widths, left, right, 10);
        let key_widths: Vec<i32> = keys.iter().map(Key::pixels).collect();
        let key_at = flow(&key_widths, left, right, 18);
        let band = rows(&labels) * ROW + if labels.is_empty() { 0 } else { 4 };
        let legend = rows(&key_at) * ROW + if keys.is_empty() { 0 } else { 6 };
        Frame {
            markers,
            labels,
            keys,
            key_at,
            band,
            legend,
        }
    }

    /// Draws `caption` at the top of `area` and returns the area below it, for
    /// [`Frame::builder`]: the band of event labels goes between the two.
    fn captioned<DB: DrawingBackend>(
        area: &DrawingArea<DB, Shift>,
        caption: &str,
        size: u32,
    ) -> Result<DrawingArea<DB, Shift>, String> {
        area.titled(caption, font(size)).map_err(de)
    }

    /// A chart builder on `body` (below the caption) that leaves the frame's room.
    fn builder<'a, 'b, DB: DrawingBackend>(
        &self,
        body: &'a DrawingArea<DB, Shift>,
        y_area: i32,
    ) -> ChartBuilder<'a, 'b, DB> {
        let mut b = ChartBuilder::on(body);
        b.margin(MARGIN)
            .margin_right(MARGIN_RIGHT)
            .margin_top(4 + self.band)
            .margin_bottom(MARGIN + self.legend)
            .x_label_area_size(40)
            .y_label_area_size(y_area);
        b
    }

    /// Draws the markers' lines in the plot, their labels in the band above it,
    /// and the legend below the x axis.
    fn draw<DB: DrawingBackend, Y>(
        &self,
        area: &DrawingArea<DB, Shift>,
        chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
        lo: f64,
        hi: f64,
    ) -> Result<(), String>
    where
        Y: Ranged<ValueType = f64>,
    {
        for ((m, _), _) in &self.markers {
            let x = m.step as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    marker_color(m.kind).stroke_width(2),
                )))
                .map_err(de)?;
        }
        let origin = area.get_base_pixel();
        let plot = chart.plotting_area();
        let top = plot.get_base_pixel().1 - origin.1;
        let (_, height) = plot.dim_in_pixel();
        let rows_above = rows(&self.labels);
        for (((m, tags), text), &(row, x)) in self.markers.iter().zip(&self.labels) {
            // The x the layout chose (near the line, kept inside the figure).
            let y = top - 2 - (rows_above - row as i32) * ROW;
            // The runs it belongs to, as swatches of their lines' colours.
            for (t, color) in tags.iter().enumerate() {
                let x0 = x + TAG * t as i32;
                area.draw(&PathElement::new(
                    vec![(x0, y + 8), (x0 + TAG - 4, y + 8)],
                    color.stroke_width(4),
                ))
                .map_err(de)?;
            }
            area.draw(&Text::new(
                text.clone(),
                (x + TAG * tags.len() as i32, y),
                font(14).color(&marker_color(m.kind)),
            ))
            .map_err(de)?;
        }
        let below = top + height as i32 + 40;
        for (k, &(row, x)) in self.keys.iter().zip(&self.key_at) {
            let y = below + row as i32 * ROW + ROW / 2;
            let style = k.color.stroke_width(k.width);
            if k.dashed {
                for s in [0, 9, 18] {
                    area.draw(&PathElement::new(vec![(x + s, y), (x + s + 5, y)], style))
                        .map_err(de)?;
                }
            } else {
                area.draw(&PathElement::new(vec![(x, y), (x + 22, y)], style))
                    .map_err(de)?;
            }
            area.draw(&Text::new(
                k.label.clone(),
                (x + 28, y),
                font(14).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(de)?;
        }
        Ok(())
    }
}

impl Figure for States<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 60 + 420 * self.components.len() as u32)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(24)).map_err(de)?;
        let panels = area.split_evenly((self.components.len(), 1));
        for (p, &c) in panels.iter().zip(&self.components) {
            draw_states_panel(p, self.run, c, &format!("state {}", self.run.state_name(c)))?;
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
        (1200, 600)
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
        let color_of = |i: usize| {
            if self.runs.len() == 1 {
                RGBColor(20, 20, 20)
            } else {
                RUNS[i % RUNS.len()]
            }
        };
        // A run that settled on a non-zero D (followers held by a frozen
        // leader) converges in |D − D_end|: drawn dashed, as the rates are fitted.
        let settled: Vec<Option<f64>> = self
            .runs
            .iter()
            .map(|(r, _)| settled_value(&r.disagreement))
            .collect();
        // A run that begins as an earlier one did (the same run up to its
        // countermeasure) is drawn from where they part, not over it, and says so.
        let shared: Vec<Option<(usize, usize)>> = (0..self.runs.len())
            .map(|i| {
                let d = &self.runs[i].0.disagreement;
                (0..i)
                    .map(|j| (j, common_prefix(d, &self.runs[j].0.disagreement)))
                    .max_by_key(|&(j, len)| (len, std::cmp::Reverse(j)))
                    .filter(|&(_, len)| len >= 2)
            })
            .collect();
        let mut keys = Vec::new();
        for (i, (_, label)) in self.runs.iter().enumerate() {
            let key = match shared[i] {
                Some((j, len)) if len >= self.runs[i].0.disagreement.len() => {
                    format!("{label}: the same as {} throughout", self.runs[j].1)
                }
                Some((j, len)) => {
                    format!("{label} (before k = {len}, the same as {})", self.runs[j].1)
                }
                None => label.clone(),
            };
            keys.push(Key::new(key, color_of(i), 3));
            if settled[i].is_some() {
                keys.push(Key {
                    dashed: true,
                    ..Key::new(
                        format!("|D(k) − D(end)|, {label}"),
                        lighter(color_of(i), 0.7),
                        1,
                    )
                });
            }
        }
        // Markers of every run, once each; one that not every run has is tagged
        // with the colours of the runs that have it.
        let everyone = |tags: Vec<usize>| {
            if tags.len() == self.runs.len() {
                vec![]
            } else {
                tags
            }
        };
        let mut markers: Vec<(Marker, Vec<usize>)> = Vec::new();
        for (i, (r, _)) in self.runs.iter().enumerate() {
            markers.extend(r.markers.iter().map(|m| (m.clone(), vec![i])));
        }
        let markers: Vec<Tagged> = merge(&markers)
            .into_iter()
            .map(|(m, runs)| (m, everyone(runs).into_iter().map(color_of).collect()))
            .collect();
        const Y_AREA: i32 = 80;
        let frame = Frame::new(area.dim_in_pixel().0, Y_AREA, steps, &markers, keys);
        let body = Frame::captioned(area, &self.title, 22)?;
        let mut chart = frame
            .builder(&body, Y_AREA)
            .build_cartesian_2d(0f64..steps, log_axis(lo, hi))
            .map_err(de)?;
        let step_label = self
            .runs
            .first()
            .map_or_else(|| "step k".to_string(), |(r, _)| r.step_label());
        draw_mesh(
            &mut chart,
            &step_label,
            "disagreement D(k) = ‖e − 1⊗ē‖",
            (false, true),
        )?;
        for (i, (r, _)) in self.runs.iter().enumerate() {
            let color = color_of(i);
            // A D of exactly 0 has no place on a log axis: a gap.
            let from = shared[i].map_or(0, |(_, len)| len - 1);
            draw_line(
                &mut chart,
                r.disagreement
                    .iter()
                    .enumerate()
                    .skip(from)
                    .map(|(k, &d)| (k as f64, if d > 0.0 { d } else { f64::NAN })),
                color.stroke_width(2),
            )?;
            if let Some(end) = settled[i] {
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
                    .map_err(de)?;
            }
        }
        frame.draw(&body, &mut chart, lo, hi)
    }
}

/// How many leading values `a` and `b` share, bit for bit.
fn common_prefix(a: &[f64], b: &[f64]) -> usize {
    a.iter()
        .zip(b)
        .take_while(|(x, y)| x.to_bits() == y.to_bits())
        .count()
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
        // Each attacked or defended node in its own shade, as in the states figure.
        let role = |i: usize| {
            if let Some(k) = self.run.attacked.iter().position(|&v| v == i) {
                shade(&REDS, k)
            } else if let Some(k) = self.run.defended.iter().position(|&v| v == i) {
                shade(&GREENS, k)
            } else {
                HONEST
            }
        };
        for i in 0..n {
            let color = role(i);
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
        // Legend along the bottom: one entry per coloured node (a role's shade
        // when it has more than four).
        let y = h as i32 - 40;
        let mut x = 30;
        let mut entries = vec![(HONEST, "honest agent".to_string())];
        for (set, shades, what) in [
            (&self.run.attacked, &REDS[..], "attacked"),
            (&self.run.defended, &GREENS[..], "grounded by the defender"),
        ] {
            if set.len() > 4 {
                entries.push((shades[0], format!("{what} {set:?}")));
            } else {
                entries.extend(
                    set.iter()
                        .enumerate()
                        .map(|(k, i)| (shade(shades, k), format!("{what}: {i}"))),
                );
            }
        }
        for (color, text) in entries {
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
                .build_cartesian_2d(log_axis(nlo, nhi), log_axis(ylo, yhi))
                .map_err(de)?;
            draw_mesh(&mut chart, "N (nodes)", ydesc, (true, true))?;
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
        (700 * cols.max(1), 60 + 470 * rows.max(1))
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(24)).map_err(de)?;
        let cols = self.runs.len().min(2);
        let rows = self.runs.len().div_ceil(2);
        let panels = area.split_evenly((rows.max(1), cols.max(1)));
        for (p, (run, label)) in panels.iter().zip(&self.runs) {
            draw_states_panel(p, run, self.component, label)?;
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
            title: match run.leader() {
                Some(l) => format!(
                    "{}: N = {}, deviation from node {l}, the leader its attack made",
                    run.name, run.n
                ),
                None => format!(
                    "{}: N = {}, deviation from the agents' mean",
                    run.name, run.n
                ),
            },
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

/// One curve of a log-log panel.
struct Curve {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

/// The four panels of the noisy detector's study.
struct NoiseFigure {
    title: String,
    /// (a) the measured false-alarm rate against α, per detector.
    false_alarms: Vec<Curve>,
    /// (b) the mean detection delay against the attack's size, per detector
    /// and mode.
    delay: Vec<Curve>,
    /// (c) the detection probability within `within` steps against the
    /// measured false-alarm rate, per detector.
    roc: Vec<Curve>,
    within: u64,
    /// (d) the measured mean of D² against the predicted floor.
    floor: Vec<Curve>,
}

fn detector_color(kind: &str, k: usize) -> RGBColor {
    let base = if kind == "cusum" { ALARM } else { HONEST };
    lighter(base, (1.0 - 0.3 * k as f64).max(0.25))
}

/// One panel on a log x axis: points joined per curve; y on a log axis, or
/// for a fraction (`fraction`) on [0, 1]; the diagonal y = x when `diagonal`.
fn draw_loglog<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (title, x_desc, y_desc): (&str, &str, &str),
    curves: &[Curve],
    (diagonal, fraction): (bool, bool),
    legend: SeriesLabelPosition,
) -> Result<(), String> {
    if fraction {
        let area = area.titled(title, font(18)).map_err(de)?;
        let (xlo, xhi) = log_range(curves.iter().flat_map(|c| c.points.iter().map(|p| p.0)));
        let mut chart = ChartBuilder::on(&area)
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(80)
            .build_cartesian_2d(log_axis(xlo, xhi), 0.0..1.05)
            .map_err(de)?;
        draw_mesh(&mut chart, x_desc, y_desc, (true, false))?;
        return draw_curves(&mut chart, curves, |_| true, legend);
    }
    let area = area.titled(title, font(18)).map_err(de)?;
    let all = || curves.iter().flat_map(|c| c.points.iter().copied());
    let (mut xlo, mut xhi) = log_range(all().map(|p| p.0));
    let (mut ylo, mut yhi) = log_range(all().map(|p| p.1));
    if diagonal {
        (xlo, ylo) = (xlo.min(ylo), xlo.min(ylo));
        (xhi, yhi) = (xhi.max(yhi), xhi.max(yhi));
    }
    let mut chart = ChartBuilder::on(&area)
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(log_axis(xlo, xhi), log_axis(ylo, yhi))
        .map_err(de)?;
    draw_mesh(&mut chart, x_desc, y_desc, (true, true))?;
    if diagonal {
        let style = RGBColor(90, 90, 90).stroke_width(1);
        chart
            .draw_series(LineSeries::new(vec![(xlo, xlo), (xhi, xhi)], style))
            .map_err(de)?
            .label("y = x")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    draw_curves(
        &mut chart,
        curves,
        |p| p.0 > 0.0 && p.1 > 0.0 && p.0.is_finite() && p.1.is_finite(),
        legend,
    )
}

/// Each curve's points (those `keep` keeps) joined and marked, and the legend.
fn draw_curves<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    curves: &[Curve],
    keep: impl Fn(&(f64, f64)) -> bool,
    legend: SeriesLabelPosition,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for c in curves {
        let color = c.color;
        let pts: Vec<(f64, f64)> = c.points.iter().copied().filter(|p| keep(p)).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(de)?
            .label(c.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(de)?;
    }
    if !curves.is_empty() {
        draw_legend(chart, legend)?;
    }
    Ok(())
}

impl Figure for NoiseFigure {
    fn size(&self) -> (u32, u32) {
        (1400, 1100)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(22)).map_err(de)?;
        let p = area.split_evenly((2, 2));
        draw_loglog(
            &p[0],
            (
                "(a) false alarms on the clean network",
                "α set (per agent and step)",
                "false alarms per agent-step",
            ),
            &self.false_alarms,
            (true, false),
            SeriesLabelPosition::UpperLeft,
        )?;
        draw_loglog(
            &p[1],
            (
                "(b) detection delay against the attack's size",
                "residual shift at the first attacked step (σ)",
                "mean delay of the attacks found (steps)",
            ),
            &self.delay,
            (false, false),
            SeriesLabelPosition::UpperRight,
        )?;
        draw_loglog(
            &p[2],
            (
                &format!("(c) ROC: found within {} steps", self.within),
                "false alarms per agent-step (measured)",
                "fraction of attacks found",
            ),
            &self.roc,
            (false, true),
            SeriesLabelPosition::LowerRight,
        )?;
        draw_loglog(
            &p[3],
            (
                "(d) stationary disagreement",
                "E[D²] predicted (Lyapunov)",
                "mean D² measured",
            ),
            &self.floor,
            (true, false),
            SeriesLabelPosition::UpperLeft,
        )?;
        Ok(())
    }
}

/// The studies (`coordinator detect --json`) in `dir/sub`, sorted by α.
fn studies(dir: &Path, sub: &str) -> Result<Vec<rundir::study::Study>, PlotError> {
    let at = dir.join(sub);
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(&at) else {
        return Ok(out);
    };
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    for p in paths {
        let text = std::fs::read_to_string(&p).map_err(|e| PlotError::input(&p, e.to_string()))?;
        let s: rundir::study::Study = serde_json::from_str(&text).map_err(|e| {
            PlotError::input(
                &p,
                format!("not a study written by `coordinator detect --json`: {e}"),
            )
        })?;
        out.push(s);
    }
    out.sort_by(|a, b| a.false_alarm_rate.total_cmp(&b.false_alarm_rate));
    Ok(out)
}

/// The noisy detector's figure from a directory of studies written by
/// `coordinator detect --json`: `false-alarms/` (no attack, several α; their
/// floors too), `delay/` (attacks of several sizes), `roc/` (an attack at
/// several α), `floor/` (no attack, several σ); `within` is the ROC's horizon
/// in steps.
pub fn plot_noise(dir: &Path, stem: &Path, within: u64) -> Result<Vec<PathBuf>, PlotError> {
    let clean = studies(dir, "false-alarms")?;
    let delay = studies(dir, "delay")?;
    let roc = studies(dir, "roc")?;
    let floors = studies(dir, "floor")?;
    if clean.is_empty() && delay.is_empty() && roc.is_empty() {
        return Err(PlotError::input(
            dir,
            "no study under false-alarms/, delay/ or roc/ (coordinator detect --json)",
        ));
    }
    let kinds = |v: &[rundir::study::Study]| {
        let mut k: Vec<String> = v.iter().map(|s| s.detector.clone()).collect();
        k.sort();
        k.dedup();
        k
    };
    // One curve per detector kind, a point per study of that kind.
    let per_kind = |v: &[rundir::study::Study],
                    point: &dyn Fn(&rundir::study::Study) -> (f64, f64)| {
        kinds(v)
            .iter()
            .map(|k| Curve {
                label: k.clone(),
                color: detector_color(k, 0),
                points: v.iter().filter(|s| &s.detector == k).map(point).collect(),
            })
            .collect::<Vec<_>>()
    };
    let false_alarms = per_kind(&clean, &|s| (s.false_alarm_rate, s.measured_rate));
    // (b): one curve per detector and mode, a point per study (its size).
    let mut groups: Vec<(String, String)> = delay
        .iter()
        .flat_map(|s| {
            s.detections
                .iter()
                .map(|d| (s.detector.clone(), d.mode.clone()))
        })
        .collect();
    groups.sort();
    groups.dedup();
    let modes: Vec<String> = {
        let mut m: Vec<String> = groups.iter().map(|g| g.1.clone()).collect();
        m.dedup();
        m.sort();
        m.dedup();
        m
    };
    let delay_curves = groups
        .iter()
        .map(|(k, mode)| {
            let mut points: Vec<(f64, f64)> = delay
                .iter()
                .filter(|s| &s.detector == k)
                .filter_map(|s| {
                    let ds: Vec<&rundir::study::Detection> =
                        s.detections.iter().filter(|d| &d.mode == mode).collect();
                    let found: Vec<f64> = ds
                        .iter()
                        .filter_map(|d| d.delay)
                        .map(|v| v as f64)
                        .collect();
                    let size =
                        ds.iter().map(|d| d.size_sigmas).sum::<f64>() / ds.len().max(1) as f64;
                    (!found.is_empty())
                        .then(|| (size, found.iter().sum::<f64>() / found.len() as f64))
                })
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let shade = modes.iter().position(|m| m == mode).unwrap_or(0);
            Curve {
                label: format!("{k}, {mode}"),
                color: detector_color(k, shade),
                points,
            }
        })
        .collect();
    let roc_curves = per_kind(&roc, &|s| {
        let found = s
            .detections
            .iter()
            .filter(|d| d.delay.is_some_and(|v| v <= within))
            .count();
        (
            s.measured_rate,
            found as f64 / s.detections.len().max(1) as f64,
        )
    });
    let floor = vec![Curve {
        label: "no attack, σ swept".into(),
        color: DEFENDED,
        points: {
            let mut p: Vec<(f64, f64)> = clean
                .iter()
                .chain(&floors)
                .filter_map(|s| s.floor.map(|f| (f.predicted, f.measured)))
                .collect();
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            p
        },
    }];
    let name = clean
        .first()
        .or(delay.first())
        .or(roc.first())
        .map_or_else(String::new, |s| s.name.clone());
    save(
        &NoiseFigure {
            title: format!("{name}: the residual detectors under noise (coordinator detect)"),
            false_alarms,
            delay: delay_curves,
            roc: roc_curves,
            within,
            floor,
        },
        stem,
    )
}

/// The selection study's figure: the nodes each strategy adds against the
/// target's place between δ̄({0}) and δ, and λ̄1 at exact's count.
struct SelectionFigure {
    title: String,
    /// (a) mean nodes added, per size and strategy.
    needed: Vec<Curve>,
    /// (b) mean λ̄1 at exact's count relative to exact's set.
    speed: Vec<Curve>,
}

fn strategy_color(strategy: &str, size_rank: usize) -> RGBColor {
    let base = match strategy {
        "exact" => RGBColor(20, 20, 20),
        "greedy" => HONEST,
        "degree" => ALARM,
        _ => DISTURBED,
    };
    lighter(base, (1.0 - 0.4 * size_rank as f64).max(0.3))
}

/// One panel on linear axes: points joined per curve.
fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (title, x_desc, y_desc): (&str, &str, &str),
    curves: &[Curve],
    y: (f64, f64),
    legend: SeriesLabelPosition,
) -> Result<(), String> {
    let area = area.titled(title, font(18)).map_err(de)?;
    let mut chart = ChartBuilder::on(&area)
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(14))
        .axis_desc_style(font(16))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| linear_label(*v, y.1 - y.0))
        .draw()
        .map_err(de)?;
    draw_curves(&mut chart, curves, |_| true, legend)
}

impl Figure for SelectionFigure {
    fn size(&self) -> (u32, u32) {
        (1400, 620)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let area = area.titled(&self.title, font(22)).map_err(de)?;
        let p = area.split_evenly((1, 2));
        let top = self
            .needed
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .fold(1.0f64, f64::max);
        draw_lines(
            &p[0],
            (
                "(a) nodes added until δ̄ > M(A)",
                "M(A)'s place between δ̄({0}) (0) and the leaderless δ (1)",
                "mean nodes added",
            ),
            &self.needed,
            (0.0, (top * 1.1).ceil()),
            SeriesLabelPosition::UpperLeft,
        )?;
        let (lo, hi) = self
            .speed
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .fold((1.0f64, 1.0f64), |(a, b), v| (a.min(v), b.max(v)));
        draw_lines(
            &p[1],
            (
                "(b) how fast, with exact's number of nodes",
                "M(A)'s place between δ̄({0}) (0) and the leaderless δ (1)",
                "mean λ̄1 relative to exact's set",
            ),
            &self.speed,
            ((lo - 0.05).max(0.0), hi + 0.05),
            SeriesLabelPosition::LowerLeft,
        )?;
        Ok(())
    }
}

/// The selection figure from a study written by `topology selection -o`.
/// Panel (a) averages every case (exact's count where proven, its lower
/// bound where its search ran out of budget, said in the legend); panel (b)
/// the cases where exact's best set is known.
pub fn plot_selection(study: &Path, stem: &Path) -> Result<Vec<PathBuf>, PlotError> {
    use topology::selection::{SelectionStudy, summarise};
    let text =
        std::fs::read_to_string(study).map_err(|e| PlotError::input(study, e.to_string()))?;
    let s: SelectionStudy = serde_json::from_str(&text).map_err(|e| {
        PlotError::input(
            study,
            format!("not a study written by `topology selection -o`: {e}"),
        )
    })?;
    if s.cases.is_empty() {
        return Err(PlotError::input(study, "the study has no cases"));
    }
    let mut sizes: Vec<usize> = s.cases.iter().map(|c| c.n).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut fractions: Vec<f64> = s.cases.iter().map(|c| c.fraction).collect();
    fractions.sort_by(f64::total_cmp);
    fractions.dedup();
    let names = ["exact", "greedy", "degree", "random"];
    let mut needed = vec![];
    for (rank, &n) in sizes.iter().enumerate() {
        for name in names {
            let mut bounded = false;
            let points = fractions
                .iter()
                .filter_map(|&f| {
                    let counts: Vec<f64> = s
                        .cases
                        .iter()
                        .filter(|c| c.n == n && c.fraction == f)
                        .filter_map(|c| {
                            let p = c.picks.iter().find(|p| p.strategy == name)?;
                            match (p.needed, c.exact_at_least) {
                                (Some(k), _) => Some(k as f64),
                                (None, Some(k)) if name == "exact" => {
                                    bounded = true;
                                    Some(k as f64)
                                }
                                _ => None,
                            }
                        })
                        .collect();
                    (!counts.is_empty())
                        .then(|| (f, counts.iter().sum::<f64>() / counts.len() as f64))
                })
                .collect();
            needed.push(Curve {
                label: format!(
                    "N = {n}, {name}{}",
                    if bounded {
                        " (a lower bound where unproven)"
                    } else {
                        ""
                    }
                ),
                color: strategy_color(name, rank),
                points,
            });
        }
    }
    let rows = summarise(&s);
    let mut speed = vec![];
    for (rank, &n) in sizes.iter().enumerate() {
        for name in ["greedy", "degree", "random"] {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.n == n && r.strategy == name)
                .filter_map(|r| r.lambda_bar1_ratio.map(|v| (r.fraction, v)))
                .collect();
            if !points.is_empty() {
                speed.push(Curve {
                    label: format!("N = {n}, {name}"),
                    color: strategy_color(name, rank),
                    points,
                });
            }
        }
    }
    let title = format!(
        "Which nodes to ground: random {}-regular graphs grounded at node 0, {} per size (the paper's worst case: N − 3 added)",
        s.d, s.seeds
    );
    save(
        &SelectionFigure {
            title,
            needed,
            speed,
        },
        stem,
    )
}

#[cfg(test)]
mod tests {
    use super::{flow, place};

    #[test]
    fn labels_of_close_events_go_in_rows_and_never_overlap() {
        // Three events within a few pixels, one far off.
        let starts = [100, 104, 104, 700];
        let widths = [120, 90, 160, 100];
        let placed = place(&starts, &widths, 80, 1180, 10);
        assert_eq!(
            placed.iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![0, 1, 2, 0]
        );
        for (a, pa) in placed.iter().enumerate() {
            for (b, pb) in placed.iter().enumerate().skip(a + 1) {
                let apart = pa.1 + widths[a] <= pb.1 || pb.1 + widths[b] <= pa.1;
                assert!(pa.0 != pb.0 || apart, "{a} and {b} overlap: {placed:?}");
            }
        }
        // A label near the right edge is moved left to fit.
        assert_eq!(place(&[1150], &[100], 80, 1180, 10), vec![(0, 1080)]);
        // A legend wraps.
        let f = flow(&[400, 400, 400], 80, 1000, 18);
        assert_eq!(f, vec![(0, 80), (0, 498), (1, 80)]);
    }
}
