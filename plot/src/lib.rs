//! Small PNG plotting helpers shared by every tool: stacked time-series panels laid out like the
//! thesis figures (Fig. 4.15–4.20, 4.36–4.37), x–y plots (workspace, bucket path, Bode), and a
//! heat map (gap residual map). The font (DejaVu Sans, see `fonts/LICENSE-DejaVu`) is embedded so
//! plots render on a machine with no fonts or fontconfig installed.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Errors of the plotting helpers.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plotting to {path}: {message}")]
    Backend { path: String, message: String },
    #[error("series `{label}` has {x} x values but {y} y values")]
    Length { label: String, x: usize, y: usize },
    #[error("nothing to plot in `{0}`")]
    Empty(String),
}

fn ensure_font() {
    REGISTER.call_once(|| {
        // The embedded font is a valid TTF; if registration failed plotters would fall back to
        // drawing no text, which is still a usable plot.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Line colours, cycled by series index.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    Line,
    /// Dashed line (references, commands).
    Dashed,
    Points,
}

/// One named curve.
#[derive(Clone, Debug)]
pub struct Series<'a> {
    pub label: &'a str,
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub style: Style,
}

impl<'a> Series<'a> {
    pub fn line(label: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self { label, x, y, style: Style::Line }
    }
    pub fn dashed(label: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self { label, x, y, style: Style::Dashed }
    }
    pub fn points(label: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self { label, x, y, style: Style::Points }
    }
}

/// Axis scaling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Scale {
    #[default]
    Linear,
    /// Base-10 logarithmic (values ≤ 0 are skipped).
    Log,
}

/// One panel of a figure: a y-axis with several series over a shared x-axis.
#[derive(Clone, Debug)]
pub struct Panel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<Series<'a>>,
    pub x_scale: Scale,
    /// Fixed x range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// The y range to show at least (e.g. a thesis figure's axis); widened to every finite data
    /// point outside it, so a large error is never clipped. `None` fits the data.
    pub y_range: Option<(f64, f64)>,
}

impl<'a> Panel<'a> {
    pub fn new(title: &'a str, y_label: &'a str, series: Vec<Series<'a>>) -> Self {
        Self { title, y_label, series, x_scale: Scale::Linear, x_range: None, y_range: None }
    }
    pub fn log_x(mut self) -> Self {
        self.x_scale = Scale::Log;
        self
    }
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
}

/// A line series with more points than this is drawn one pixel wide (see `draw_panel`).
const DENSE_POINTS: usize = 1500;

fn backend_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Backend { path: path.display().to_string(), message: e.to_string() }
}

/// The y range a panel shows: the requested range widened to the data (never clipping it), or the
/// data's own range.
fn shown_range(requested: Option<(f64, f64)>, data: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (requested, data) {
        (Some((lo, hi)), Some((d_lo, d_hi))) if d_lo < lo || d_hi > hi => {
            let pad = 0.05 * (d_hi.max(hi) - d_lo.min(lo));
            Some((if d_lo < lo { d_lo - pad } else { lo }, if d_hi > hi { d_hi + pad } else { hi }))
        }
        (Some(r), _) => Some(r),
        (None, d) => d,
    }
}

fn finite_range<'a>(values: impl Iterator<Item = &'a f64>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for &v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        return None;
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        let pad = 0.5 * (1.0 + hi.abs()) * 1e-3 + 1e-9;
        return Some((lo - pad, hi + pad));
    }
    let pad = 0.05 * (hi - lo);
    Some((lo - pad, hi + pad))
}

fn check(series: &[Series<'_>]) -> Result<(), PlotError> {
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(PlotError::Length { label: s.label.to_string(), x: s.x.len(), y: s.y.len() });
        }
    }
    Ok(())
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel<'_>,
    x_label: &str,
    path: &Path,
) -> Result<(), PlotError> {
    check(&panel.series)?;
    let xs = panel.series.iter().flat_map(|s| s.x.iter());
    let fitted_x = match panel.x_scale {
        Scale::Linear => finite_range(xs),
        Scale::Log => {
            // Fit on log10(x) so the padding is multiplicative and the lower bound stays > 0.
            let logs: Vec<f64> = xs.copied().filter(|v| *v > 0.0).map(f64::log10).collect();
            finite_range(logs.iter()).map(|(lo, hi)| (10f64.powf(lo), 10f64.powf(hi)))
        }
    };
    let (x_lo, x_hi) = panel.x_range.or(fitted_x).ok_or_else(|| PlotError::Empty(panel.title.to_string()))?;
    let fitted_y = finite_range(panel.series.iter().flat_map(|s| s.y.iter()));
    let (y_lo, y_hi) = shown_range(panel.y_range, fitted_y).ok_or_else(|| PlotError::Empty(panel.title.to_string()))?;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(panel.title, ("sans-serif", 16))
        .margin(6)
        .x_label_area_size(30)
        .y_label_area_size(60);
    macro_rules! finish {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(panel.y_label)
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(|e| backend_err(path, e))?;
            for (i, s) in panel.series.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                let pts = s
                    .x
                    .iter()
                    .zip(s.y.iter())
                    .filter(|(x, y)| x.is_finite() && y.is_finite() && (panel.x_scale == Scale::Linear || **x > 0.0))
                    .map(|(x, y)| (*x, *y));
                // plotters joins wide polylines with mitres, and a dense series that turns back on
                // itself within a pixel grows mitre spikes far outside the panel: one pixel wide then
                let width = if s.x.len() > DENSE_POINTS { 1 } else { 2 };
                let anno = match s.style {
                    Style::Line => chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(width)))
                        .map_err(|e| backend_err(path, e))?,
                    Style::Dashed => chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))
                        .map_err(|e| backend_err(path, e))?,
                    Style::Points => chart
                        .draw_series(pts.map(|p| Circle::new(p, 2, color.filled())))
                        .map_err(|e| backend_err(path, e))?,
                };
                if !s.label.is_empty() {
                    anno.label(s.label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                    });
                }
            }
            if panel.series.iter().any(|s| !s.label.is_empty()) {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 12))
                    .draw()
                    .map_err(|e| backend_err(path, e))?;
            }
        }};
    }
    match panel.x_scale {
        Scale::Linear => finish!(builder.build_cartesian_2d(x_lo..x_hi, y_lo..y_hi).map_err(|e| backend_err(path, e))?),
        Scale::Log => finish!(builder
            .build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi)
            .map_err(|e| backend_err(path, e))?),
    }
    Ok(())
}

/// Stacked panels sharing the x-axis label, one above the other, written as a PNG.
/// `width` is in pixels; each panel gets `panel_height` pixels.
pub fn panels_png(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
    width: u32,
    panel_height: u32,
) -> Result<(), PlotError> {
    ensure_font();
    if panels.is_empty() {
        return Err(PlotError::Empty(title.to_string()));
    }
    let height = 40 + panel_height * panels.len() as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| backend_err(path, e))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(|e| backend_err(path, e))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel, x_label, path)?;
    }
    root.present().map_err(|e| backend_err(path, e))?;
    Ok(())
}

/// One x–y plot. With `equal_aspect` the axes get the same scale (geometry pictures).
pub fn xy_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    size: (u32, u32),
    equal_aspect: bool,
) -> Result<(), PlotError> {
    ensure_font();
    check(series)?;
    let (mut x_lo, mut x_hi) =
        finite_range(series.iter().flat_map(|s| s.x.iter())).ok_or_else(|| PlotError::Empty(title.to_string()))?;
    let (mut y_lo, mut y_hi) =
        finite_range(series.iter().flat_map(|s| s.y.iter())).ok_or_else(|| PlotError::Empty(title.to_string()))?;
    if equal_aspect {
        let plot_w = f64::from(size.0.saturating_sub(90).max(1));
        let plot_h = f64::from(size.1.saturating_sub(80).max(1));
        let per_px = ((x_hi - x_lo) / plot_w).max((y_hi - y_lo) / plot_h);
        let (cx, cy) = (0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi));
        x_lo = cx - 0.5 * per_px * plot_w;
        x_hi = cx + 0.5 * per_px * plot_w;
        y_lo = cy - 0.5 * per_px * plot_h;
        y_hi = cy + 0.5 * per_px * plot_h;
    }
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| backend_err(path, e))?;
    let panel = Panel {
        title,
        y_label,
        series: series.to_vec(),
        x_scale: Scale::Linear,
        x_range: Some((x_lo, x_hi)),
        y_range: Some((y_lo, y_hi)),
    };
    draw_panel(&root, &panel, x_label, path)?;
    root.present().map_err(|e| backend_err(path, e))?;
    Ok(())
}

/// A heat map: `values[row][col]`, rows labelled on the y-axis (channels), columns spanning
/// `x_range` (time). Colour from white (0) to dark red (max |value|).
pub fn heatmap_png(
    path: &Path,
    title: &str,
    x_label: &str,
    x_range: (f64, f64),
    row_labels: &[&str],
    values: &[Vec<f64>],
    size: (u32, u32),
) -> Result<(), PlotError> {
    ensure_font();
    if values.is_empty() || values.iter().all(|r| r.is_empty()) {
        return Err(PlotError::Empty(title.to_string()));
    }
    let max = values.iter().flatten().filter(|v| v.is_finite()).fold(0.0_f64, |m, v| m.max(v.abs()));
    let max = if max > 0.0 { max } else { 1.0 };
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| backend_err(path, e))?;
    let rows = values.len();
    let labels: Vec<String> = row_labels.iter().map(|s| s.to_string()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(140)
        .build_cartesian_2d(x_range.0..x_range.1, 0.0..rows as f64)
        .map_err(|e| backend_err(path, e))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_labels(rows * 2 + 1)
        .y_label_formatter(&|y| {
            let i = (*y - 0.5).round();
            if (y - (i + 0.5)).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[rows - 1 - i as usize].clone()
            } else {
                String::new()
            }
        })
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| backend_err(path, e))?;
    for (r, row) in values.iter().enumerate() {
        let n = row.len().max(1);
        let w = (x_range.1 - x_range.0) / n as f64;
        let y0 = (rows - 1 - r) as f64;
        chart
            .draw_series(row.iter().enumerate().map(|(c, v)| {
                let t = if v.is_finite() { (v.abs() / max).clamp(0.0, 1.0) } else { 0.0 };
                let color = RGBColor(255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t) * (1.0 - 0.5 * t)) as u8);
                let x0 = x_range.0 + c as f64 * w;
                Rectangle::new([(x0, y0), (x0 + w, y0 + 1.0)], color.filled())
            }))
            .map_err(|e| backend_err(path, e))?;
    }
    root.present().map_err(|e| backend_err(path, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("henre-plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn writes_panels_and_xy_and_heatmap() {
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let y: Vec<f64> = t.iter().map(|t| t.sin()).collect();
        let p = tmp("panels.png");
        panels_png(
            &p,
            "test",
            "t (s)",
            &[Panel::new("a", "y", vec![Series::line("sin", &t, &y)]), Panel::new("b", "y", vec![Series::dashed("ref", &t, &t)])],
            600,
            200,
        )
        .unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 1000);
        let q = tmp("xy.png");
        xy_png(&q, "xy", "r (m)", "z (m)", &[Series::line("path", &y, &t)], (400, 400), true).unwrap();
        assert!(std::fs::metadata(&q).unwrap().len() > 1000);
        let h = tmp("heat.png");
        heatmap_png(&h, "map", "t (s)", (0.0, 2.0), &["a", "b"], &[vec![0.0, 1.0, 2.0], vec![1.0, 0.5, 0.0]], (500, 200))
            .unwrap();
        assert!(std::fs::metadata(&h).unwrap().len() > 1000);
    }

    #[test]
    fn a_requested_range_is_widened_to_the_data_never_clipped() {
        // inside: the requested (thesis) range as asked
        assert_eq!(shown_range(Some((-3.0, 3.0)), Some((-1.0, 2.0))), Some((-3.0, 3.0)));
        // a 7.7 cm error on a ±3 cm axis: the top grows past the data, the bottom stays
        let (lo, hi) = shown_range(Some((-3.0, 3.0)), Some((-1.0, 7.7))).unwrap();
        assert_eq!(lo, -3.0);
        assert!(hi > 7.7 && hi < 8.5, "{hi}");
        let (lo, _) = shown_range(Some((0.0, 1.05)), Some((-0.2, 0.5))).unwrap();
        assert!(lo < -0.2);
        assert_eq!(shown_range(None, Some((1.0, 2.0))), Some((1.0, 2.0)));
        assert_eq!(shown_range(Some((0.0, 1.0)), None), Some((0.0, 1.0)));
        assert_eq!(shown_range(None, None), None);
    }

    #[test]
    fn length_mismatch_is_an_error() {
        let p = tmp("bad.png");
        let err = panels_png(&p, "t", "x", &[Panel::new("a", "y", vec![Series::line("s", &[0.0, 1.0], &[0.0])])], 300, 200)
            .unwrap_err();
        assert!(matches!(err, PlotError::Length { .. }));
    }
}
