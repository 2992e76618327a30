//! Figures (PNG, plotters) matching the paper's: roll tracking, tracking error and its average
//! accumulated square, actor and critic weights over time, the remaining lateral states, the
//! closed-loop poles in the s-plane, and NACI per mode.
//!
//! The font (DejaVu Sans, `assets/`) is compiled in, so figures need no system fonts.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::metrics::accumulated_squared_error;
use crate::trace::Trace;

static FONT: Once = Once::new();

fn init_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // A failure here only means text is missing from the figures; the error is reported on
        // the first chart that needs the font.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// Colours for up to 12 series, cycled.
const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(255, 187, 120),
];

/// The colour of series `i`.
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Dashed instead of solid.
    pub dashed: bool,
}

impl Series {
    /// A solid line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self { label: label.into(), points, color, dashed: false }
    }
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Title.
    pub title: String,
    /// X axis label with unit.
    pub x_label: String,
    /// Y axis label with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

/// At most `max` points, evenly picked (keeps the figures light).
pub fn thin(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points;
    }
    let step = points.len().div_ceil(max);
    let last = points.last().copied();
    let mut out: Vec<(f64, f64)> = points.into_iter().step_by(step).collect();
    if let Some(l) = last
        && out.last() != Some(&l)
    {
        out.push(l);
    }
    out
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-9 * (1.0 + hi.abs()));
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn draw_panel(area: &DrawingArea<BitMapBackend<'_>, Shift>, panel: &Panel) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing '{}': {e}", panel.title);
    let (x0, x1) = range(panel.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = range(panel.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(95)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    let mut labelled = false;
    for s in &panel.series {
        let c = s.color;
        let style = ShapeStyle { color: c.to_rgba(), filled: false, stroke_width: 2 };
        let anno = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(s.points.iter().copied(), 8, 5, style))
                .map_err(|e| err(&e))?
        } else {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), style)).map_err(|e| err(&e))?
        };
        if !s.label.is_empty() {
            labelled = true;
            anno.label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

/// Draws panels on a grid of `rows` x `cols` into a PNG (640 x 400 pixels a panel).
pub fn figure(path: &Path, rows: usize, cols: usize, panels: &[Panel]) -> Result<()> {
    figure_sized(path, (640 * cols as u32, 400 * rows as u32), rows, cols, panels)
}

/// Draws panels on a grid of `rows` x `cols` into a PNG of `size` pixels.
pub fn figure_sized(path: &Path, size: (u32, u32), rows: usize, cols: usize, panels: &[Panel]) -> Result<()> {
    init_font();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let areas = root.split_evenly((rows, cols));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

fn time_series(trace: &Trace, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    thin((0..trace.t.len()).map(|k| (trace.t[k], f(k))).collect(), 2000)
}

/// Roll tracking, reference against actual.
pub fn roll(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    let panel = Panel {
        title: format!("Roll tracking ({label})"),
        x_label: "time (s)".into(),
        y_label: "roll angle (deg)".into(),
        series: vec![
            Series::line("reference", time_series(trace, |k| trace.reference_deg[k]), BLACK),
            Series::line("actual", time_series(trace, |k| trace.x[k][3] * flexwing::DEG_PER_RAD), color(0)),
        ],
    };
    figure(path, 1, 1, &[panel])
}

/// Tracking error and its average accumulated square.
pub fn error(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    let acc = accumulated_squared_error(&trace.error_deg);
    let panels = [
        Panel {
            title: format!("Tracking error ({label})"),
            x_label: "time (s)".into(),
            y_label: "error (deg)".into(),
            series: vec![Series::line("", time_series(trace, |k| trace.error_deg[k]), color(0))],
        },
        Panel {
            title: "Average accumulated squared error".into(),
            x_label: "time (s)".into(),
            y_label: "mean of e^2 (deg^2)".into(),
            series: vec![Series::line("", time_series(trace, |k| acc[k]), color(1))],
        },
    ];
    figure(path, 2, 1, &panels)
}

fn gain_series(trace: &Trace, values: impl Fn(usize) -> Vec<f64>, prefix: &str) -> Vec<Series> {
    let n = values(0).len();
    (0..n)
        .map(|i| Series::line(format!("{prefix}{i}"), time_series(trace, |k| values(k)[i]), color(i)))
        .collect()
}

/// Actor weights over time (tracker and optimizer).
pub fn actors(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    let panels = [
        Panel {
            title: format!("Tracker gain Omega_a ({label})"),
            x_label: "time (s)".into(),
            y_label: "gain (per deg)".into(),
            series: gain_series(trace, |k| trace.tracker_gain[k].clone(), "k"),
        },
        Panel {
            title: "Optimizer gain Upsilon_a".into(),
            x_label: "time (s)".into(),
            y_label: "gain (per SI unit)".into(),
            series: gain_series(trace, |k| trace.optimizer_gain[k].to_vec(), "k"),
        },
    ];
    figure(path, 2, 1, &panels)
}

/// Critic weights over time (tracker and state critic).
pub fn critics(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    if trace.tracker_critic.is_empty() {
        return Ok(());
    }
    let no_labels = |mut s: Vec<Series>| {
        for x in &mut s {
            x.label.clear();
        }
        s
    };
    let panels = [
        Panel {
            title: format!("Tracker critic Omega_c weights ({label})"),
            x_label: "time (s)".into(),
            y_label: "weight".into(),
            series: no_labels(gain_series(trace, |k| trace.tracker_critic[k].clone(), "w")),
        },
        Panel {
            title: "State critic Upsilon_c weights".into(),
            x_label: "time (s)".into(),
            y_label: "weight".into(),
            series: no_labels(gain_series(trace, |k| trace.state_critic[k].clone(), "w")),
        },
    ];
    figure(path, 2, 1, &panels)
}

/// The remaining lateral states.
pub fn states(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    let deg = flexwing::DEG_PER_RAD;
    let panel = |title: &str, unit: &str, f: &dyn Fn(usize) -> f64| Panel {
        title: format!("{title} ({label})"),
        x_label: "time (s)".into(),
        y_label: unit.into(),
        series: vec![Series::line("", time_series(trace, f), color(0))],
    };
    let panels = [
        panel("Lateral velocity v_l", "m/s", &|k| trace.x[k][0]),
        panel("Roll rate p", "deg/s", &|k| trace.x[k][1] * deg),
        panel("Yaw rate r", "deg/s", &|k| trace.x[k][2] * deg),
        panel("Yaw angle psi", "deg", &|k| trace.x[k][4] * deg),
    ];
    figure(path, 2, 2, &panels)
}

/// Closed-loop poles during learning in the s-plane, open-loop poles marked.
pub fn poles(trace: &Trace, path: &Path, label: &str) -> Result<()> {
    init_font();
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing poles: {e}");
    let during: Vec<(f64, f64)> =
        trace.poles.iter().flat_map(|s| s.closed.iter().map(|p| (p.re, p.im))).collect();
    let open: Vec<(f64, f64)> = trace.nominal_open_loop.iter().map(|p| (p.re, p.im)).collect();
    let perturbed: Vec<(f64, f64)> =
        trace.poles.iter().flat_map(|s| s.open.iter().map(|p| (p.re, p.im))).collect();
    let last: Vec<(f64, f64)> =
        trace.poles.last().map(|s| s.closed.iter().map(|p| (p.re, p.im)).collect()).unwrap_or_default();
    let all = || during.iter().chain(&open).chain(&perturbed);
    let (x0, x1) = range(all().map(|p| p.0).chain([0.5]));
    let (y0, y1) = range(all().map(|p| p.1).chain([-1.5, 1.5]));
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Closed-loop poles of A + B K during learning ({label})"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart.configure_mesh().x_desc("Re s (1/s)").y_desc("Im s (rad/s)").draw().map_err(|e| err(&e))?;
    let perturbed_differs = trace
        .poles
        .iter()
        .any(|s| s.open.iter().zip(&trace.nominal_open_loop).any(|(a, b)| (a - b).norm() > 1e-6));
    if perturbed_differs {
        chart
            .draw_series(perturbed.iter().map(|p| Cross::new(*p, 4, color(2).mix(0.5))))
            .map_err(|e| err(&e))?
            .label("open loop, perturbed plant")
            .legend(|(x, y)| Cross::new((x + 10, y), 4, color(2)));
    }
    chart
        .draw_series(during.iter().map(|p| Circle::new(*p, 3, color(0).filled())))
        .map_err(|e| err(&e))?
        .label("closed loop during learning")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, color(0).filled()));
    chart
        .draw_series(last.iter().map(|p| TriangleMarker::new(*p, 7, color(1).filled())))
        .map_err(|e| err(&e))?
        .label("closed loop, final gain")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 7, color(1).filled()));
    chart
        .draw_series(open.iter().map(|p| Circle::new(*p, 7, RGBColor(102, 66, 33).stroke_width(2))))
        .map_err(|e| err(&e))?
        .label("open loop, nominal")
        .legend(|(x, y)| Circle::new((x + 10, y), 6, RGBColor(102, 66, 33).stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// A bar chart of one value per label.
pub fn bars(path: &Path, title: &str, y_label: &str, values: &[(String, f64)]) -> Result<()> {
    init_font();
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing '{title}': {e}");
    let max = values.iter().map(|v| v.1).filter(|v| v.is_finite()).fold(0.0f64, f64::max).max(1e-12) * 1.15;
    let n = values.len().max(1);
    let root = BitMapBackend::new(path, (160 * n as u32 + 200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let labels: Vec<String> = values.iter().map(|v| v.0.clone()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..n as f64, 0.0..max)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - i as f64 - 0.5).abs() < 0.26 {
                labels.get(i).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .draw()
        .map_err(|e| err(&e))?;
    chart
        .draw_series(values.iter().enumerate().map(|(i, (_, v))| {
            Rectangle::new([(i as f64 + 0.15, 0.0), (i as f64 + 0.85, v.max(0.0))], color(i).filled())
        }))
        .map_err(|e| err(&e))?;
    chart
        .draw_series(values.iter().enumerate().map(|(i, (_, v))| {
            Text::new(format!("{v:.4}"), (i as f64 + 0.3, v.max(0.0) + max * 0.02), ("sans-serif", 14))
        }))
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// All figures of one run into `dir`.
pub fn run_figures(trace: &Trace, dir: &Path, label: &str) -> Result<()> {
    roll(trace, &dir.join("roll.png"), label)?;
    error(trace, &dir.join("error.png"), label)?;
    actors(trace, &dir.join("actors.png"), label)?;
    critics(trace, &dir.join("critics.png"), label)?;
    states(trace, &dir.join("states.png"), label)?;
    poles(trace, &dir.join("poles.png"), label)?;
    Ok(())
}

/// Overlays of several runs: roll tracking, and tracking error with its average accumulated square.
pub fn comparison_figures(runs: &[(String, &Trace)], dir: &Path) -> Result<()> {
    let Some((_, first)) = runs.first() else { return Ok(()) };
    let mut roll_series =
        vec![Series::line("reference", time_series(first, |k| first.reference_deg[k]), BLACK)];
    let mut error_series = Vec::new();
    let mut acc_series = Vec::new();
    for (i, (label, trace)) in runs.iter().enumerate() {
        let acc = accumulated_squared_error(&trace.error_deg);
        roll_series.push(Series::line(
            label.clone(),
            time_series(trace, |k| trace.x[k][3] * flexwing::DEG_PER_RAD),
            color(i),
        ));
        error_series.push(Series::line(label.clone(), time_series(trace, |k| trace.error_deg[k]), color(i)));
        acc_series.push(Series::line(label.clone(), time_series(trace, |k| acc[k]), color(i)));
    }
    figure(
        &dir.join("roll.png"),
        1,
        1,
        &[Panel {
            title: "Roll tracking".into(),
            x_label: "time (s)".into(),
            y_label: "roll angle (deg)".into(),
            series: roll_series,
        }],
    )?;
    figure(
        &dir.join("error.png"),
        2,
        1,
        &[
            Panel {
                title: "Tracking error".into(),
                x_label: "time (s)".into(),
                y_label: "error (deg)".into(),
                series: error_series,
            },
            Panel {
                title: "Average accumulated squared error".into(),
                x_label: "time (s)".into(),
                y_label: "mean of e^2 (deg^2)".into(),
                series: acc_series,
            },
        ],
    )
}
