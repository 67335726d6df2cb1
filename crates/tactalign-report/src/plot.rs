//! PNG plots: stacked panels of histograms or time series, drawn with plotters and
//! the bundled DejaVu Sans font (so no system font library is needed).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf32;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {}: {reason}", path.display())]
pub struct PlotError {
    /// What plotters said.
    pub reason: String,
    /// The PNG file.
    pub path: PathBuf,
}

fn err(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError { reason: e.to_string(), path: path.to_path_buf() }
}

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn init_fonts() {
    static DONE: OnceLock<()> = OnceLock::new();
    DONE.get_or_init(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Colours of the two embodiments (human red, robot blue, as in the paper's figures).
pub const HUMAN: RGBColor = RGBColor(214, 39, 40);
/// Robot colour.
pub const ROBOT: RGBColor = RGBColor(31, 119, 180);
/// A third colour (aligned latents, ...).
pub const THIRD: RGBColor = RGBColor(148, 103, 189);

/// One distribution in a histogram panel.
pub struct Series<'a> {
    /// Legend label.
    pub label: String,
    /// The samples.
    pub values: &'a [f32],
    /// Colour.
    pub color: RGBColor,
}

/// One histogram panel: normalised densities of each series over shared bins.
pub struct HistPanel<'a> {
    /// Panel title.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// The distributions.
    pub series: Vec<Series<'a>>,
    /// Bin the log10 of the values (for counts spanning decades).
    pub log10: bool,
    /// Number of bins.
    pub bins: usize,
    /// Vertical marker lines: position (in data units, before any log) and label.
    pub markers: Vec<(f32, String)>,
}

fn transform(v: f32, log10: bool) -> Option<f32> {
    let x = if log10 { v.max(1e-3).log10() } else { v };
    x.is_finite().then_some(x)
}

/// Draws `panels` stacked vertically into one PNG.
pub fn histograms(path: &Path, panels: &[HistPanel<'_>]) -> Result<(), PlotError> {
    init_fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (900, 320 * panels.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(&areas) {
        let xs: Vec<f32> =
            panel.series.iter().flat_map(|s| s.values.iter().filter_map(|&v| transform(v, panel.log10))).collect();
        let (mut lo, mut hi) = xs.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        for (m, _) in &panel.markers {
            if let Some(x) = transform(*m, panel.log10) {
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if !(lo.is_finite() && hi > lo) {
            (lo, hi) = (0.0, 1.0);
        }
        let bins = panel.bins.max(1);
        let width = (hi - lo) / bins as f32;
        let densities: Vec<Vec<f32>> = panel
            .series
            .iter()
            .map(|s| {
                let mut counts = vec![0.0_f32; bins];
                let mut n = 0.0;
                for x in s.values.iter().filter_map(|&v| transform(v, panel.log10)) {
                    let b = (((x - lo) / width) as usize).min(bins - 1);
                    counts[b] += 1.0;
                    n += 1.0;
                }
                counts.iter().map(|c| c / (n * width).max(f32::EPSILON)).collect()
            })
            .collect();
        let top = densities.iter().flatten().fold(0.0_f32, |a, &b| a.max(b)) * 1.1 + f32::EPSILON;
        let x_label = if panel.log10 { format!("log10 {}", panel.x_label) } else { panel.x_label.clone() };
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(|x| e(&x))?;
        chart.configure_mesh().x_desc(x_label).y_desc("density").draw().map_err(|x| e(&x))?;
        for (s, d) in panel.series.iter().zip(&densities) {
            let points: Vec<(f32, f32)> = d
                .iter()
                .enumerate()
                .flat_map(|(b, &v)| [(lo + b as f32 * width, v), (lo + (b + 1) as f32 * width, v)])
                .collect();
            let color = s.color;
            chart
                .draw_series(AreaSeries::new(points.clone(), 0.0, color.mix(0.25)).border_style(color.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(format!("{} (n = {})", s.label, s.values.len()))
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled()));
        }
        for (m, label) in &panel.markers {
            if let Some(x) = transform(*m, panel.log10) {
                line(&mut chart, [(x, 0.0), (x, top)], BLACK, label, path)?;
            }
        }
        legend(&mut chart, path)?;
    }
    root.present().map_err(|x| e(&x))
}

/// One panel of lines over time (or training steps).
pub struct TimePanel {
    /// Panel title.
    pub title: String,
    /// X axis label (`time [s]`, `step`).
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Sample positions along x (times in seconds, steps).
    pub t: Vec<f32>,
    /// Lines: label, values (one per time), colour.
    pub lines: Vec<(String, Vec<f32>, RGBColor)>,
    /// Shaded time spans (start, end), seconds: contact.
    pub shaded: Vec<(f32, f32)>,
}

/// Draws `panels` stacked vertically into one PNG.
pub fn timeseries(path: &Path, panels: &[TimePanel]) -> Result<(), PlotError> {
    init_fonts();
    let e = err(path);
    let root = BitMapBackend::new(path, (900, 260 * panels.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(&areas) {
        let t_end = panel.t.last().copied().unwrap_or(1.0).max(1e-3);
        let ys = panel.lines.iter().flat_map(|(_, v, _)| v.iter().copied().filter(|v| v.is_finite()));
        let (lo, hi) = ys.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (lo.min(0.0), lo.max(0.0) + 1.0) };
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(panel.shaded.iter().map(|&(a, b)| {
                Rectangle::new([(a, lo - pad), (b, hi + pad)], RGBColor(255, 200, 80).mix(0.35).filled())
            }))
            .map_err(|x| e(&x))?;
        for (label, values, color) in &panel.lines {
            let points = panel.t.iter().copied().zip(values.iter().copied()).filter(|(_, v)| v.is_finite());
            line(&mut chart, points, *color, label, path)?;
        }
        legend(&mut chart, path)?;
    }
    root.present().map_err(|x| e(&x))
}

/// The 2-D charts every panel draws on.
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf32, RangedCoordf32>>;

/// Draws a labelled line on `chart`.
fn line(
    chart: &mut Chart<'_, '_>,
    points: impl IntoIterator<Item = (f32, f32)>,
    color: RGBColor,
    label: &str,
    path: &Path,
) -> Result<(), PlotError> {
    chart
        .draw_series(LineSeries::new(points, color.stroke_width(2)))
        .map_err(|x| err(path)(&x))?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], color.stroke_width(2)));
    Ok(())
}

/// Draws `chart`'s legend box (at the middle right).
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, path: &Path) -> Result<(), PlotError> {
    legend_at(chart, path, SeriesLabelPosition::MiddleRight)
}

/// Draws `chart`'s legend box at `position`.
fn legend_at<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    path: &Path,
    position: SeriesLabelPosition,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|x| err(path)(&x))
}

/// Time spans where `flags` is true, for sample times `t`.
pub fn spans(t: &[f32], flags: &[bool]) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &on) in flags.iter().enumerate() {
        match (on, start) {
            (true, None) => start = Some(t[i]),
            (false, Some(s)) => {
                out.push((s, t[i]));
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(s), Some(&end)) = (start, t.last()) {
        out.push((s, end));
    }
    out
}

/// How the points of a scatter layer are coloured.
pub enum Colors {
    /// One colour for every point, with a legend entry.
    One(RGBColor, String),
    /// A value in `[0, 1]` per point, through the viridis colour map.
    Viridis(Vec<f32>),
}

/// Points drawn together.
pub struct ScatterLayer {
    /// `(x, y)` per point.
    pub points: Vec<(f32, f32)>,
    /// Their colours.
    pub colors: Colors,
}

/// One scatter panel: layers drawn in order (later on top).
pub struct ScatterPanel {
    /// Panel title.
    pub title: String,
    /// The layers.
    pub layers: Vec<ScatterLayer>,
}

/// Draws `panels` in a grid of `columns` into one PNG, each panel over the
/// bounding box of its own points, or with `shared_axes` of all panels' points.
pub fn scatter(path: &Path, panels: &[ScatterPanel], columns: usize, shared_axes: bool) -> Result<(), PlotError> {
    init_fonts();
    let e = err(path);
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let root = BitMapBackend::new(path, (420 * columns as u32, 400 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let range = |a: f32, b: f32| {
        if a.is_finite() && b > a {
            let pad = 0.04 * (b - a);
            (a - pad)..(b + pad)
        } else {
            -0.05..1.05
        }
    };
    let bounds = |panels: &[ScatterPanel]| {
        let all = panels.iter().flat_map(|p| p.layers.iter().flat_map(|l| l.points.iter().copied()));
        let (mut lo, mut hi) = ((f32::INFINITY, f32::INFINITY), (f32::NEG_INFINITY, f32::NEG_INFINITY));
        for (x, y) in all.filter(|(x, y)| x.is_finite() && y.is_finite()) {
            (lo, hi) = ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y)));
        }
        (range(lo.0, hi.0), range(lo.1, hi.1))
    };
    let shared = bounds(panels);
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, columns))) {
        let (xr, yr) = if shared_axes { shared.clone() } else { bounds(std::slice::from_ref(panel)) };
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(25)
            .y_label_area_size(35)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(|x| e(&x))?;
        chart.configure_mesh().disable_mesh().draw().map_err(|x| e(&x))?;
        let mut labelled = false;
        for layer in &panel.layers {
            match &layer.colors {
                Colors::One(color, label) => {
                    let color = *color;
                    let dots = layer.points.iter().map(move |&p| Circle::new(p, 2, color.mix(0.5).filled()));
                    chart
                        .draw_series(dots)
                        .map_err(|x| e(&x))?
                        .label(label.as_str())
                        .legend(move |(x, y)| Circle::new((x + 7, y), 4, color.filled()));
                    labelled = true;
                }
                Colors::Viridis(values) => {
                    let dots = layer.points.iter().zip(values).map(|(&p, &v)| {
                        let c = ViridisRGB::get_color(v.clamp(0.0, 1.0));
                        Circle::new(p, 2, c.mix(0.7).filled())
                    });
                    chart.draw_series(dots).map_err(|x| e(&x))?;
                }
            }
        }
        if labelled {
            legend_at(&mut chart, path, emptiest_corner(panel, (&xr, &yr)))?;
        }
    }
    root.present().map_err(|x| e(&x))
}

/// The corner of a panel's axes `(x, y)` whose legend-sized box (a third of the
/// width, a quarter of the height) covers the fewest of its points.
fn emptiest_corner(
    panel: &ScatterPanel,
    (x, y): (&std::ops::Range<f32>, &std::ops::Range<f32>),
) -> SeriesLabelPosition {
    let (w, h) = ((x.end - x.start) / 3.0, (y.end - y.start) / 4.0);
    let points: Vec<(f32, f32)> = panel.layers.iter().flat_map(|l| l.points.iter().copied()).collect();
    let covered = |left: bool, upper: bool| {
        let inside = |&&(px, py): &&(f32, f32)| {
            (if left { px < x.start + w } else { px > x.end - w })
                && (if upper { py > y.end - h } else { py < y.start + h })
        };
        points.iter().filter(inside).count()
    };
    use SeriesLabelPosition::{LowerLeft, LowerRight, UpperLeft, UpperRight};
    [(UpperRight, false, true), (UpperLeft, true, true), (LowerRight, false, false), (LowerLeft, true, false)]
        .into_iter()
        .min_by_key(|&(_, left, upper)| covered(left, upper))
        .map_or(UpperRight, |(corner, ..)| corner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_goes_to_the_corner_with_fewest_points() {
        // Points fill the upper half and the lower-right corner: lower left is empty.
        let mut points: Vec<(f32, f32)> = (0..100).map(|i| (i as f32 / 100.0, 0.9)).collect();
        points.push((0.95, 0.05));
        let panel = ScatterPanel {
            title: String::new(),
            layers: vec![ScatterLayer { points, colors: Colors::Viridis(vec![0.0; 101]) }],
        };
        let corner = emptiest_corner(&panel, (&(0.0..1.0), &(0.0..1.0)));
        assert!(matches!(corner, SeriesLabelPosition::LowerLeft), "{corner:?}");
    }
}
