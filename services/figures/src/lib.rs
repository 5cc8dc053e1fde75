//! Charts as SVG (plotters) and PNG (the same SVG rasterised by resvg with the system fonts):
//! the line and bar charts of `aware eval`, `sweep`, `ab`, `plot` and `bench`, and the Fig.
//! 4-style drawing of the belief on the task graph ([`belief_snapshot`]) that `aware plot`
//! writes and the live Foxglove view serves as an image per event.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;

/// One line of a line chart.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// An interval (low, high) at each point, drawn as an error bar; empty for none.
    pub bands: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub dashed: bool,
}

impl Series {
    /// A solid line without intervals.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor) -> Series {
        Series {
            label: label.into(),
            points,
            bands: Vec::new(),
            colour,
            dashed: false,
        }
    }

    pub fn dashed(self, dashed: bool) -> Series {
        Series { dashed, ..self }
    }

    pub fn with_bands(self, bands: Vec<(f64, f64)>) -> Series {
        Series { bands, ..self }
    }
}

/// What the y axis of a panel shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YAxis {
    /// A rate or a share: 0 to 1.
    Rate,
    /// A quantity: 0 to a little above the largest value (or interval) drawn.
    Fit,
}

/// One panel of a line chart.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y: YAxis,
    pub log_x: bool,
    pub series: Vec<Series>,
}

/// The palette of the charts (colour-blind safe, Okabe-Ito).
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(120, 120, 120),
];

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e:?}")
}

/// The font size of legends and reference labels (plotters draws a size-`n` font at about
/// 0.8 n pixels).
const SMALL: u32 = 13;
/// A generous estimate of a character's width at `SMALL`, in pixels: the layout leaves this
/// much room, so that labels never run into each other.
const SMALL_CHAR_PX: f64 = 6.6;

/// One entry of a legend: a sample of the line (or a box for a bar) and its label.
#[derive(Clone, PartialEq)]
struct Entry {
    label: String,
    colour: RGBColor,
    dashed: bool,
    bar: bool,
}

/// How many rows a legend strip of `entries` takes at `width` pixels.
fn legend_rows(entries: &[Entry], width: u32) -> usize {
    legend_layout(entries, width).last().map_or(0, |l| l.0 + 1)
}

/// Row and x offset of each entry, rows filled left to right.
fn legend_layout(entries: &[Entry], width: u32) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    let (mut row, mut x) = (0usize, 0.0);
    for e in entries {
        let w = entry_width(e);
        if x > 0.0 && x + w > f64::from(width) - 40.0 {
            row += 1;
            x = 0.0;
        }
        out.push((row, x));
        x += w;
    }
    out
}

fn entry_width(e: &Entry) -> f64 {
    36.0 + SMALL_CHAR_PX * e.label.chars().count() as f64 + 24.0
}

const LEGEND_ROW_PX: i32 = 22;

/// Draws `entries` as a strip of rows, each row centred, on `area` (which it fills).
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[Entry]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (width, _) = area.dim_in_pixel();
    let layout = legend_layout(entries, width);
    let rows = legend_rows(entries, width);
    for row in 0..rows {
        let members: Vec<usize> = (0..entries.len()).filter(|&i| layout[i].0 == row).collect();
        let total: f64 = members.iter().map(|&i| entry_width(&entries[i])).sum();
        let left = (f64::from(width) - total) / 2.0;
        for &i in &members {
            let e = &entries[i];
            let x = (left + layout[i].1) as i32;
            let y = 8 + LEGEND_ROW_PX * row as i32;
            let style = ShapeStyle::from(&e.colour).stroke_width(2);
            if e.bar {
                area.draw(&Rectangle::new(
                    [(x, y - 6), (x + 24, y + 6)],
                    e.colour.filled(),
                ))
                .map_err(err)?;
            } else if e.dashed {
                for k in 0..3 {
                    area.draw(&PathElement::new(
                        vec![(x + 10 * k, y), (x + 10 * k + 5, y)],
                        style,
                    ))
                    .map_err(err)?;
                }
            } else {
                area.draw(&PathElement::new(vec![(x, y), (x + 26, y)], style))
                    .map_err(err)?;
            }
            area.draw(&Text::new(
                e.label.clone(),
                (x + 36, y - 6),
                ("sans-serif", SMALL),
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

/// The distinct entries of `panels`' series, in order.
fn line_entries(panels: &[Panel]) -> Vec<Entry> {
    let mut out: Vec<Entry> = Vec::new();
    for s in panels.iter().flat_map(|p| &p.series) {
        let e = Entry {
            label: s.label.clone(),
            colour: s.colour,
            dashed: s.dashed,
            bar: false,
        };
        if !out.contains(&e) {
            out.push(e);
        }
    }
    out
}

/// Panels side by side.
pub fn line_panels(title: &str, panels: &[Panel], width: u32, height: u32) -> Result<String> {
    line_grid(title, panels, panels.len().max(1), width, height)
}

/// Panels in rows of `cols`, one legend for all of them below (covering no data).
pub fn line_grid(
    title: &str,
    panels: &[Panel],
    cols: usize,
    width: u32,
    height: u32,
) -> Result<String> {
    let entries = line_entries(panels);
    let legend_h = LEGEND_ROW_PX as u32 * legend_rows(&entries, width) as u32 + 8;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (width, height + legend_h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (charts, legend) = root.split_vertically(height);
        let charts = charts.titled(title, ("sans-serif", 20)).map_err(err)?;
        let cols = cols.max(1);
        let rows = panels.len().div_ceil(cols).max(1);
        let areas = charts.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area)?;
        }
        draw_legend(&legend, &entries)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// The y range of `panel`.
fn y_range(panel: &Panel) -> (f64, f64) {
    match panel.y {
        YAxis::Rate => (0.0, 1.0),
        YAxis::Fit => {
            let top = panel
                .series
                .iter()
                .flat_map(|s| {
                    s.points
                        .iter()
                        .map(|p| p.1)
                        .chain(s.bands.iter().map(|b| b.1))
                })
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            (0.0, if top > 0.0 { top * 1.12 } else { 1.0 })
        }
    }
}

fn draw_panel<'a>(panel: &'a Panel, area: &DrawingArea<SVGBackend<'a>, Shift>) -> Result<()> {
    let xs = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (y_lo, y_hi) = y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(52);
    if panel.log_x {
        let (lo, hi) = if lo > 0.0 && hi > lo {
            // A little room on either side, so that the end points are whole.
            (lo / 1.15, hi * 1.15)
        } else {
            (0.1, 10.0)
        };
        // Ticks at 1, 2 and 5 of each decade only, so that labels never crowd.
        let ticks: Vec<f64> = (-6..=9)
            .flat_map(|k| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(k)))
            .filter(|t| (lo..=hi).contains(t))
            .collect();
        let chart = builder
            .build_cartesian_2d((lo..hi).log_scale().with_key_points(ticks), y_lo..y_hi)
            .map_err(err)?;
        draw_lines(chart, panel)
    } else {
        let (lo, hi) = if lo.is_finite() && hi > lo {
            let pad = 0.03 * (hi - lo);
            (lo - pad, hi + pad)
        } else {
            (0.0, 1.0)
        };
        let chart = builder
            .build_cartesian_2d(lo..hi, y_lo..y_hi)
            .map_err(err)?;
        draw_lines(chart, panel)
    }
}

/// The mesh, the lines, their points and intervals of one panel, on either x axis.
fn draw_lines<'a, X>(
    mut chart: ChartContext<
        'a,
        SVGBackend<'a>,
        Cartesian2d<X, plotters::coord::types::RangedCoordf64>,
    >,
    panel: &'a Panel,
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let style = |s: &Series| ShapeStyle::from(&s.colour).stroke_width(2);
    // Whole numbers without a decimal point ("5", not "5.0"); others as short as they are.
    let x_label = |x: &f64| {
        if (x - x.round()).abs() < 1e-6 {
            format!("{x:.0}")
        } else {
            let s = format!("{x:.3}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .max_light_lines(1);
    mesh.x_label_formatter(&x_label);
    mesh.draw().map_err(err)?;
    for s in &panel.series {
        chart
            .draw_series(
                segments(s)
                    .into_iter()
                    .map(|seg| PathElement::new(seg, style(s))),
            )
            .map_err(err)?;
        chart
            .draw_series(
                s.points
                    .iter()
                    .map(|&p| Circle::new(p, 3, style(s).filled())),
            )
            .map_err(err)?;
        chart
            .draw_series(
                s.points
                    .iter()
                    .zip(&s.bands)
                    .filter(|(_, b)| b.1 > b.0)
                    .map(|(&(x, y), &(lo, hi))| {
                        ErrorBar::new_vertical(x, lo, y, hi, style(s).stroke_width(1), 6)
                    }),
            )
            .map_err(err)?;
    }
    Ok(())
}

/// The segments of a solid line, or short dashes for a dashed one; nothing of zero length
/// (which the rasteriser cannot stroke).
fn segments(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for w in s.points.windows(2) {
        if w[0] == w[1] {
            continue;
        }
        if s.dashed {
            for k in 0..3 {
                let f0 = k as f64 / 3.0;
                let f1 = f0 + 1.0 / 6.0;
                let at = |f: f64| {
                    (
                        w[0].0 + f * (w[1].0 - w[0].0),
                        w[0].1 + f * (w[1].1 - w[0].1),
                    )
                };
                out.push(vec![at(f0), at(f1)]);
            }
        } else {
            out.push(vec![w[0], w[1]]);
        }
    }
    out
}

/// One series of a bar chart: its label, per category a value with its interval, its colour.
pub type BarSeries = (String, Vec<(f64, (f64, f64))>, RGBColor);

/// Grouped bars of rates (0 to 1): one group per category, one bar per series with its
/// interval as an error bar; reference lines labelled in a margin on the right, the legend in
/// a strip below: no label is drawn over a bar.
pub fn grouped_bars(
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[BarSeries],
    references: &[(String, f64)],
    width: u32,
    height: u32,
) -> Result<String> {
    let entries: Vec<Entry> = series
        .iter()
        .map(|(label, _, colour)| Entry {
            label: label.clone(),
            colour: *colour,
            dashed: false,
            bar: true,
        })
        .collect();
    let legend_h = LEGEND_ROW_PX as u32 * legend_rows(&entries, width) as u32 + 8;
    let margin_w = references
        .iter()
        .map(|(name, _)| 24.0 + SMALL_CHAR_PX * name.chars().count() as f64)
        .fold(0.0, f64::max)
        .ceil() as u32;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (width, height + legend_h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, legend) = root.split_vertically(height);
        let top = top.titled(title, ("sans-serif", 18)).map_err(err)?;
        let (plot, _margin) = top.split_horizontally(width.saturating_sub(margin_w));
        let n = categories.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..n, 0.0..1.0)
            .map_err(err)?;
        let labels = categories.to_vec();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(categories.len() * 2 + 1)
            .x_label_formatter(&move |x| {
                let i = x.floor() as usize;
                if (x - x.floor() - 0.5).abs() < 0.01 && i < labels.len() {
                    labels[i].clone()
                } else {
                    String::new()
                }
            })
            .y_desc(y_label)
            .draw()
            .map_err(err)?;
        let k = series.len().max(1) as f64;
        let bar = 0.8 / k;
        for (j, (_, values, colour)) in series.iter().enumerate() {
            let x_of = |i: usize| i as f64 + 0.1 + j as f64 * bar;
            chart
                .draw_series(values.iter().enumerate().filter(|(_, v)| v.0 > 0.0).map(
                    |(i, &(v, _))| {
                        Rectangle::new(
                            [(x_of(i), 0.0), (x_of(i) + bar * 0.9, v.clamp(0.0, 1.0))],
                            colour.filled(),
                        )
                    },
                ))
                .map_err(err)?;
            chart
                .draw_series(
                    values
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.1.1 > v.1.0)
                        .map(|(i, &(v, (lo, hi)))| {
                            let x = x_of(i) + bar * 0.45;
                            ErrorBar::new_vertical(
                                x,
                                lo.clamp(0.0, 1.0),
                                v,
                                hi.clamp(0.0, 1.0),
                                BLACK.mix(0.75).stroke_width(1),
                                4,
                            )
                        }),
                )
                .map_err(err)?;
        }
        // Reference lines across the plot, their labels in the margin at their height, pushed
        // apart where two would touch.
        let mut label_ys: Vec<(i32, &String)> = Vec::new();
        for (name, v) in references {
            let style = ShapeStyle::from(&BLACK.mix(0.7)).stroke_width(1);
            let dashes = (0..(n * 8.0) as usize).step_by(2).map(move |d| {
                PathElement::new(
                    vec![(d as f64 / 8.0, *v), ((d + 1) as f64 / 8.0, *v)],
                    style,
                )
            });
            chart.draw_series(dashes).map_err(err)?;
            label_ys.push((chart.backend_coord(&(n, *v)).1, name));
        }
        label_ys.sort_by_key(|l| l.0);
        let mut last = i32::MIN / 2;
        let x = width.saturating_sub(margin_w) as i32 + 8;
        for (y, name) in label_ys {
            let y = y.max(last + 16);
            last = y;
            root.draw(&Text::new(name.clone(), (x, y - 7), ("sans-serif", SMALL)))
                .map_err(err)?;
        }
        draw_legend(&legend, &entries)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// Writes `svg` to `path` and, beside it, the same picture as PNG.
pub fn write_svg_and_png(svg: &str, path: &Path) -> Result<()> {
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))?;
    let png = path.with_extension("png");
    let bytes = Rasteriser::new()
        .png(svg)
        .with_context(|| format!("cannot rasterise {}", path.display()))?;
    std::fs::write(&png, bytes).with_context(|| format!("cannot write {}", png.display()))?;
    Ok(())
}

/// Turns the charts' SVG into PNG, with this machine's fonts (read once: a view that draws
/// every event keeps one).
pub struct Rasteriser {
    options: resvg::usvg::Options<'static>,
}

impl std::fmt::Debug for Rasteriser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rasteriser")
            .field("fonts", &self.options.fontdb.len())
            .finish()
    }
}

impl Default for Rasteriser {
    fn default() -> Self {
        Rasteriser::new()
    }
}

impl Rasteriser {
    pub fn new() -> Rasteriser {
        let mut system = resvg::usvg::fontdb::Database::new();
        system.load_system_fonts();
        // The charts ask for "sans-serif"; map it to a sans face this machine has.
        let families = |db: &resvg::usvg::fontdb::Database| -> Vec<String> {
            db.faces()
                .flat_map(|f| f.families.iter().map(|(name, _)| name.clone()))
                .collect()
        };
        let names = families(&system);
        let family = names
            .iter()
            .find(|name| *name == "DejaVu Sans")
            .or_else(|| names.iter().find(|name| name.contains("Sans")))
            .cloned();
        let mut options = resvg::usvg::Options::default();
        let Some(family) = family else {
            tracing::warn!(
                "no sans-serif font found: the PNG will have no text (install fonts-dejavu-core)"
            );
            return Rasteriser { options };
        };
        // Only that family's faces, held in memory: a face found on disk is read again for
        // every text otherwise (tens of milliseconds a drawing).
        let db = options.fontdb_mut();
        let mut paths: Vec<std::path::PathBuf> = system
            .faces()
            .filter(|f| f.families.iter().any(|(name, _)| *name == family))
            .filter_map(|f| match &f.source {
                resvg::usvg::fontdb::Source::File(path) => Some(path.clone()),
                _ => None,
            })
            .collect();
        paths.dedup();
        for path in paths {
            match std::fs::read(&path) {
                Ok(bytes) => db.load_font_data(bytes),
                Err(e) => tracing::warn!("cannot read the font {}: {e}", path.display()),
            }
        }
        if db.is_empty() {
            *db = system;
        }
        db.set_sans_serif_family(family);
        Rasteriser { options }
    }

    /// `svg` as a PNG on white.
    pub fn png(&self, svg: &str) -> Result<Vec<u8>> {
        let tree = resvg::usvg::Tree::from_str(svg, &self.options).map_err(err)?;
        let size = tree.size().to_int_size();
        let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
            .ok_or_else(|| anyhow!("cannot make a {}x{} image", size.width(), size.height()))?;
        pixmap.fill(resvg::tiny_skia::Color::WHITE);
        resvg::render(
            &tree,
            resvg::tiny_skia::Transform::default(),
            &mut pixmap.as_mut(),
        );
        pixmap.encode_png().map_err(err)
    }
}

/// The lines under a belief drawing: what its marks mean, with the filter's certainty of the
/// state and of the robot's choice, and the three likeliest next actions it predicts.
pub fn belief_lines(
    alpha_s_mean: f64,
    p_robot_known: f64,
    p_action: &[f64; aware_core::rules::HumanAction::COUNT],
) -> Vec<String> {
    use aware_core::rules::HumanAction;
    let mut order: Vec<usize> = (0..HumanAction::COUNT).collect();
    order.sort_by(|&a, &b| p_action[b].total_cmp(&p_action[a]));
    let prediction: Vec<String> = order[..3]
        .iter()
        .filter_map(|&i| {
            HumanAction::from_index(i).map(|a| format!("{} {:.0}%", a.name(), 100.0 * p_action[i]))
        })
        .collect();
    vec![
        format!(
            "node size: p(mu_s); thick ring: true state; hollow circle: a button the human probably does not know; E[alpha_s] = {alpha_s_mean:.2}; p(robot choice known) = {p_robot_known:.2}"
        ),
        format!("predicted next action: {}", prediction.join(", ")),
    ]
}

/// What a Fig. 4-style snapshot shows of one moment.
#[derive(Debug, Clone)]
pub struct Snapshot<'a> {
    pub task: &'a aware_core::task::TaskGraph,
    pub p_state: &'a [f64],
    pub p_edge_known: &'a [f64],
    pub true_state: aware_core::task::StateId,
    pub title: String,
    pub lines: Vec<String>,
}

fn colour_rgb(c: aware_core::task::Colour) -> RGBColor {
    use aware_core::task::Colour::*;
    match c {
        Red => RGBColor(220, 30, 30),
        Orange => RGBColor(245, 140, 0),
        Yellow => RGBColor(230, 200, 0),
        Green => RGBColor(30, 150, 60),
        LightBlue => RGBColor(110, 190, 240),
        DarkBlue => RGBColor(20, 40, 150),
        Purple => RGBColor(130, 40, 160),
        Rose => RGBColor(240, 120, 170),
        Brown => RGBColor(140, 80, 30),
    }
}

/// The task graph drawn left to right (by longest distance from the start) with the state
/// belief as node size, and each button filled if the human probably knows it (p ≥ 0.5),
/// hollow if not; squares are robot buttons, circles human ones (as the paper's Fig. 4).
pub fn belief_snapshot(snap: &Snapshot, width: u32, height: u32) -> Result<String> {
    use aware_core::task::{Actor, StateId};
    let task = snap.task;
    let n = task.n_states();
    let mut depth = vec![0usize; n];
    for &s in task.topological_order() {
        for &e in task.outgoing(s) {
            let to = task.edge(e).to.index();
            depth[to] = depth[to].max(depth[s.index()] + 1);
        }
    }
    let max_depth = depth.iter().copied().max().unwrap_or(0).max(1);
    let mut row = vec![0usize; n];
    let mut per_depth = vec![0usize; max_depth + 1];
    for &s in task.topological_order() {
        row[s.index()] = per_depth[depth[s.index()]];
        per_depth[depth[s.index()]] += 1;
    }
    let top = 70.0;
    let bottom = height as f64 - 40.0 - 18.0 * snap.lines.len() as f64;
    let pos = |s: StateId| -> (i32, i32) {
        let d = depth[s.index()];
        let x = 60.0 + (width as f64 - 120.0) * d as f64 / max_depth as f64;
        let k = per_depth[d].max(1) as f64;
        let y = top + (bottom - top) * (row[s.index()] as f64 + 0.5) / k;
        (x as i32, y as i32)
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        root.draw(&Text::new(snap.title.clone(), (20, 20), ("sans-serif", 18)))
            .map_err(err)?;
        for (i, e) in task.edges().iter().enumerate() {
            let (a, b) = (pos(e.from), pos(e.to));
            let colour = colour_rgb(e.colour);
            root.draw(&PathElement::new(
                vec![a, b],
                ShapeStyle::from(&colour).stroke_width(3),
            ))
            .map_err(err)?;
            let mid = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
            let known = snap.p_edge_known.get(i).copied().unwrap_or(0.0) >= 0.5;
            let style = if known || e.actor == Actor::Robot {
                colour.filled()
            } else {
                ShapeStyle::from(&colour).stroke_width(3)
            };
            let fill_hole = |r: i32| Circle::new(mid, r, WHITE.filled());
            match e.actor {
                Actor::Robot => {
                    root.draw(&Rectangle::new(
                        [(mid.0 - 8, mid.1 - 8), (mid.0 + 8, mid.1 + 8)],
                        style,
                    ))
                    .map_err(err)?;
                }
                Actor::Human => {
                    if !known {
                        root.draw(&fill_hole(8)).map_err(err)?;
                    }
                    root.draw(&Circle::new(mid, 8, style)).map_err(err)?;
                }
            }
        }
        for s in 0..n {
            let state = StateId(s as u16);
            let c = pos(state);
            let p = snap.p_state.get(s).copied().unwrap_or(0.0);
            root.draw(&Circle::new(c, 14, WHITE.filled()))
                .map_err(err)?;
            if p > 0.0 {
                let r = (6.0 + 22.0 * p.sqrt()) as i32;
                root.draw(&Circle::new(c, r, PALETTE[0].mix(0.45).filled()))
                    .map_err(err)?;
            }
            let ring = if state == snap.true_state {
                ShapeStyle::from(&BLACK).stroke_width(3)
            } else {
                ShapeStyle::from(&BLACK).stroke_width(1)
            };
            root.draw(&Circle::new(c, 14, ring)).map_err(err)?;
            root.draw(&Text::new(
                s.to_string(),
                (c.0 - 4, c.1 - 6),
                ("sans-serif", 13),
            ))
            .map_err(err)?;
        }
        let y0 = height as i32 - 30 - 18 * snap.lines.len() as i32;
        for (k, line) in snap.lines.iter().enumerate() {
            root.draw(&Text::new(
                line.clone(),
                (20, y0 + 18 * k as i32),
                ("sans-serif", 13),
            ))
            .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A text of an SVG the charts write, with its box estimated from its position, anchor,
    /// baseline shift and font size (a character taken as 0.55 em wide: DejaVu Sans averages
    /// a little more, so a real overlap is never missed by much).
    #[derive(Debug)]
    struct TextBox {
        text: String,
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
    }

    fn attr(tag: &str, name: &str) -> Option<String> {
        let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        let end = tag[at..].find('"')? + at;
        Some(tag[at..end].to_string())
    }

    /// Every non-empty, unrotated text of `svg` with its box.
    fn text_boxes(svg: &str) -> Vec<TextBox> {
        let mut out = Vec::new();
        let mut rest = svg;
        while let Some(start) = rest.find("<text ") {
            let tag_end = start + rest[start..].find('>').unwrap();
            let tag = &rest[start..tag_end];
            let body_end = tag_end + rest[tag_end..].find("</text>").unwrap();
            let text = rest[tag_end + 1..body_end]
                .trim()
                .replace("&apos;", "'")
                .replace("&quot;", "\"")
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&amp;", "&");
            rest = &rest[body_end..];
            if text.is_empty() || tag.contains("transform=") {
                continue;
            }
            let num = |n: &str| attr(tag, n).and_then(|v| v.parse::<f64>().ok());
            let (x, y, size) = (
                num("x").unwrap(),
                num("y").unwrap(),
                num("font-size").unwrap(),
            );
            let top = match attr(tag, "dy").as_deref() {
                Some("0.76em") => y,
                Some("0.5ex") => y - 0.5 * size,
                Some("-0.5ex") => y - 1.0 * size,
                _ => y - 0.75 * size,
            };
            let w = 0.55 * size * text.chars().count() as f64;
            let left = match attr(tag, "text-anchor").as_deref() {
                Some("middle") => x - w / 2.0,
                Some("end") => x - w,
                _ => x,
            };
            out.push(TextBox {
                text,
                x0: left,
                y0: top,
                x1: left + w,
                y1: top + size,
            });
        }
        out
    }

    /// Pairs of texts whose boxes overlap (by more than a pixel either way), and texts out of
    /// the picture.
    fn layout_problems(svg: &str) -> Vec<String> {
        let width = attr(svg, "width")
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap();
        let height = attr(svg, "height")
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap();
        let boxes = text_boxes(svg);
        let mut out = Vec::new();
        for (i, a) in boxes.iter().enumerate() {
            if a.x0 < -1.0 || a.y0 < -1.0 || a.x1 > width + 1.0 || a.y1 > height + 1.0 {
                out.push(format!("{a:?} leaves the {width}x{height} picture"));
            }
            for b in &boxes[i + 1..] {
                let dx = a.x1.min(b.x1) - a.x0.max(b.x0);
                let dy = a.y1.min(b.y1) - a.y0.max(b.y0);
                if dx > 1.0 && dy > 1.0 {
                    out.push(format!("{:?} overlaps {:?}", a.text, b.text));
                }
            }
        }
        out
    }

    fn assert_clean(svg: &str, labels: &[&str]) {
        let problems = layout_problems(svg);
        assert!(problems.is_empty(), "{problems:#?}");
        let texts: Vec<String> = text_boxes(svg).into_iter().map(|t| t.text).collect();
        for l in labels {
            assert!(texts.iter().any(|t| t == l), "{l:?} not drawn: {texts:?}");
        }
    }

    #[test]
    fn the_layout_check_finds_texts_on_top_of_each_other() {
        let svg = r#"<svg width="200" height="100"><text x="10" y="10" dy="0.76em" font-size="12">
first label
</text><text x="20" y="12" dy="0.76em" font-size="12">
second label
</text><text x="190" y="50" dy="0.76em" font-size="12">
off the edge
</text></svg>"#;
        let problems = layout_problems(svg);
        assert_eq!(problems.len(), 2, "{problems:#?}");
        assert!(
            problems.iter().any(|p| p.contains("overlaps")),
            "{problems:#?}"
        );
        assert!(
            problems.iter().any(|p| p.contains("leaves")),
            "{problems:#?}"
        );
    }

    /// The sweep's shape: four panels, two of them log, four series in each, values spread.
    #[test]
    fn a_grid_of_line_panels_has_one_legend_below_and_no_crowded_labels() {
        let series = |k: usize, xs: &[f64]| -> Vec<Series> {
            (0..4)
                .map(|j| {
                    let pts = xs
                        .iter()
                        .enumerate()
                        .map(|(i, &x)| (x, 0.1 + 0.05 * (i + j + k) as f64))
                        .collect();
                    Series::line(
                        format!("model {}: metric {}", j / 2, j % 2),
                        pts,
                        PALETTE[j / 2],
                    )
                    .dashed(j % 2 == 1)
                })
                .collect()
        };
        let taus = [0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0];
        let ws = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0];
        let panels = vec![
            Panel {
                title: "n_mem: buttons the human can remember".into(),
                x_label: "n_mem".into(),
                y_label: "hit rate, likelihood".into(),
                y: YAxis::Rate,
                log_x: false,
                series: series(0, &[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]),
            },
            Panel {
                title: "τ: rationality (log)".into(),
                x_label: "tau".into(),
                y_label: "hit rate, likelihood".into(),
                y: YAxis::Rate,
                log_x: true,
                series: series(1, &taus),
            },
            Panel {
                title: "w (log)".into(),
                x_label: "w".into(),
                y_label: "hit rate, likelihood".into(),
                y: YAxis::Rate,
                log_x: true,
                series: series(2, &ws),
            },
        ];
        let svg = line_panels("a sweep", &panels, 1400, 420).unwrap();
        assert_clean(
            &svg,
            &[
                "a sweep",
                "model 0: metric 0",
                "model 1: metric 1",
                "τ: rationality (log)",
                "20",
                "100",
            ],
        );
        // One legend: each label once, though every panel has the series.
        let n = text_boxes(&svg)
            .iter()
            .filter(|t| t.text == "model 0: metric 0")
            .count();
        assert_eq!(n, 1);
    }

    /// A quantity's axis fits it, with its intervals: mistakes per episode near 0.2 do not sit
    /// at the bottom of a 0-1 axis, and the top of the highest interval is inside the chart.
    #[test]
    fn a_fitted_axis_holds_the_values_and_their_intervals() {
        let panel = Panel {
            title: "mistakes per episode".into(),
            x_label: "interventions per episode".into(),
            y_label: "mistakes per episode".into(),
            y: YAxis::Fit,
            log_x: false,
            series: vec![
                Series::line(
                    "with interventions",
                    vec![(0.0, 0.2), (0.5, 0.14), (0.95, 0.1)],
                    PALETTE[0],
                )
                .with_bands(vec![(0.15, 0.26), (0.1, 0.19), (0.07, 0.13)]),
            ],
        };
        assert_eq!(y_range(&panel).0, 0.0);
        let top = y_range(&panel).1;
        assert!(top > 0.26 && top < 0.35, "{top}");
        let svg = line_panels("ab", &[panel], 1000, 420).unwrap();
        assert_clean(&svg, &["mistakes per episode", "with interventions"]);
    }

    #[test]
    fn grouped_bars_keep_their_labels_off_the_bars_and_out_of_each_others_way() {
        let categories: Vec<String> = (1..=9)
            .map(|i| format!("P{i}"))
            .chain(["all".into()])
            .collect();
        let names = [
            "adaptive filter (default)",
            "the paper's filter",
            "rule predictor",
            "relative frequencies",
            "ideal observer (knows the true model)",
            "the participant's own policy (unreachable)",
        ];
        let series: Vec<BarSeries> = names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let v = (0..10)
                    .map(|i| {
                        let v = 0.2 + 0.07 * k as f64 + 0.01 * i as f64;
                        (v, (v - 0.05, (v + 0.05).min(1.0)))
                    })
                    .collect();
                (n.to_string(), v, PALETTE[k])
            })
            .collect();
        // Two references close together: their labels must be pushed apart.
        let refs = vec![
            ("paper, real people: filter 56%".to_string(), 0.56),
            ("paper, real people: human expert 59%".to_string(), 0.59),
            (
                "paper, real people: most-frequent baseline 26%".to_string(),
                0.26,
            ),
        ];
        let svg = grouped_bars(
            "hit rate per participant",
            "hit rate",
            &categories,
            &series,
            &refs,
            1100,
            480,
        )
        .unwrap();
        let mut labels: Vec<&str> = names.to_vec();
        labels.extend([
            "P1",
            "all",
            "paper, real people: filter 56%",
            "paper, real people: human expert 59%",
        ]);
        assert_clean(&svg, &labels);
        // The reference labels are right of every bar.
        let bars_end = svg
            .match_indices("<rect ")
            .filter_map(|(i, _)| {
                let tag = &svg[i..i + svg[i..].find('>').unwrap()];
                let x = attr(tag, "x")?.parse::<f64>().ok()?;
                let y = attr(tag, "y")?.parse::<f64>().ok()?;
                let w = attr(tag, "width")?.parse::<f64>().ok()?;
                // The bars, not the legend's boxes below the chart.
                (w < 60.0 && y < 480.0).then_some(x + w)
            })
            .fold(0.0, f64::max);
        for t in text_boxes(&svg)
            .iter()
            .filter(|t| t.text.starts_with("paper, real people"))
        {
            assert!(
                t.x0 > bars_end,
                "{t:?} starts before the last bar ends at {bars_end}"
            );
        }
    }
}
