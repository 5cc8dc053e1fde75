//! Charts as SVG (plotters) and PNG (the same SVG rasterised by resvg with the system fonts).

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::prelude::*;

/// One line of a line chart.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub dashed: bool,
}

/// One panel of a line chart.
pub struct Panel {
    pub title: String,
    pub x_label: String,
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

/// Panels side by side, y from 0 to 1 (rates).
pub fn line_panels(title: &str, panels: &[Panel], width: u32, height: u32) -> Result<String> {
    line_grid(title, panels, panels.len().max(1), width, height)
}

/// Panels in rows of `cols`, y from 0 to 1 (rates).
pub fn line_grid(
    title: &str,
    panels: &[Panel],
    cols: usize,
    width: u32,
    height: u32,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(err)?;
        let cols = cols.max(1);
        let rows = panels.len().div_ceil(cols).max(1);
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

fn draw_panel<'a>(panel: &'a Panel, area: &DrawingArea<SVGBackend<'a>, Shift>) -> Result<()> {
    let xs = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44);
    if panel.log_x {
        let chart = builder
            .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)
            .map_err(err)?;
        draw_lines(chart, panel)
    } else {
        let chart = builder.build_cartesian_2d(lo..hi, 0.0..1.0).map_err(err)?;
        draw_lines(chart, panel)
    }
}

/// The mesh, the lines, their points and the legend of one panel, on either x axis.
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
    // A log axis labels every step of a decade: whole numbers keep them apart.
    let log_label = |x: &f64| {
        if *x >= 10.0 {
            format!("{x:.0}")
        } else {
            format!("{x}")
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&panel.x_label)
        .y_desc("rate")
        .max_light_lines(1);
    if panel.log_x {
        mesh.x_label_formatter(&log_label);
    }
    mesh.draw().map_err(err)?;
    for s in &panel.series {
        chart
            .draw_series(
                segments(s)
                    .into_iter()
                    .map(|seg| PathElement::new(seg, style(s))),
            )
            .map_err(err)?
            .label(&s.label)
            .legend(legend(s));
        chart
            .draw_series(
                s.points
                    .iter()
                    .map(|&p| Circle::new(p, 3, style(s).filled())),
            )
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 11))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// The segments of a solid line, or short dashes for a dashed one.
fn segments(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for w in s.points.windows(2) {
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

fn legend(s: &Series) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    let colour = s.colour;
    let dashed = s.dashed;
    move |(x, y)| {
        let end = if dashed { x + 8 } else { x + 18 };
        PathElement::new(
            vec![(x, y), (end, y)],
            ShapeStyle::from(&colour).stroke_width(2),
        )
    }
}

/// Grouped bars: one group per category, one bar per series, values in [0, 1].
pub fn grouped_bars(
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>, RGBColor)],
    references: &[(String, f64)],
    width: u32,
    height: u32,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let n = categories.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(0.0..n, 0.0..1.25)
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
        for (j, (name, values, colour)) in series.iter().enumerate() {
            let rects = values
                .iter()
                .enumerate()
                .filter(|(_, v)| **v > 0.0)
                .map(|(i, &v)| {
                    let x0 = i as f64 + 0.1 + j as f64 * bar;
                    Rectangle::new(
                        [(x0, 0.0), (x0 + bar * 0.9, v.clamp(0.0, 1.0))],
                        colour.filled(),
                    )
                });
            let c = *colour;
            chart
                .draw_series(rects)
                .map_err(err)?
                .label(name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
        }
        for (k, (name, v)) in references.iter().enumerate() {
            let style = ShapeStyle::from(&BLACK.mix(0.7)).stroke_width(1);
            let dashes = (0..(n * 8.0) as usize).step_by(2).map(move |d| {
                PathElement::new(
                    vec![(d as f64 / 8.0, *v), ((d + 1) as f64 / 8.0, *v)],
                    style,
                )
            });
            chart.draw_series(dashes).map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    name.clone(),
                    (0.05 + 0.0 * k as f64, *v + 0.015),
                    ("sans-serif", 11),
                )))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// Writes `svg` to `path` and, beside it, the same picture as PNG.
pub fn write_svg_and_png(svg: &str, path: &Path) -> Result<()> {
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))?;
    let png = path.with_extension("png");
    let mut options = resvg::usvg::Options::default();
    let db = options.fontdb_mut();
    db.load_system_fonts();
    // The charts ask for "sans-serif"; map it to a sans face this machine has.
    let family = db
        .faces()
        .flat_map(|f| f.families.iter().map(|(name, _)| name.clone()))
        .find(|name| name == "DejaVu Sans")
        .or_else(|| {
            db.faces()
                .flat_map(|f| f.families.iter().map(|(name, _)| name.clone()))
                .find(|name| name.contains("Sans"))
        });
    match family {
        Some(name) => db.set_sans_serif_family(name),
        None => tracing::warn!(
            "no sans-serif font found: the PNG will have no text (install fonts-dejavu-core)"
        ),
    }
    let tree = resvg::usvg::Tree::from_str(svg, &options)
        .with_context(|| format!("cannot rasterise {}", path.display()))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| anyhow!("cannot make a {}x{} image", size.width(), size.height()))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    pixmap
        .save_png(&png)
        .with_context(|| format!("cannot write {}", png.display()))?;
    Ok(())
}

/// What a Fig. 4-style snapshot shows of one moment.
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
