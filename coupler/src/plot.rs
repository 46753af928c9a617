//! Time-series pictures (PNG) of a run's series, one panel per quantity, against t.
//!
//! Text needs a font: plotters draws it with ab_glyph from a TrueType file registered once,
//! DejaVu Sans from Debian's `fonts-dejavu-core` (the README's set-up installs it). Without
//! the file the panels are drawn without captions, labels or legend, and [`time_series`]
//! says so on stderr once.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;

use crate::CouplerError;

/// Where the font is looked for.
const FONTS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Line colours, in order.
const COLOURS: [RGBColor; 3] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
];

/// One panel: a title (with units) and named lines, each a value per step.
pub struct Panel<'a> {
    /// Caption, e.g. "flow Q, mL/s".
    pub title: &'a str,
    /// (legend, values at steps 0, 1, …).
    pub lines: Vec<(&'a str, Vec<f64>)>,
}

/// Registers the font once; whether there is one.
fn font() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        for f in FONTS {
            if let Ok(bytes) = std::fs::read(f) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
                {
                    return true;
                }
            }
        }
        eprintln!(
            "valsalva: no DejaVu Sans ({}): pictures are drawn without text (apt-get install fonts-dejavu-core)",
            FONTS[0]
        );
        false
    })
}

/// Draws `panels` stacked, step n at t = (n + 1) `dt`, into the PNG `path` (written to a
/// temporary file and renamed: a reader never sees half a picture).
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn time_series(path: &Path, dt: f64, panels: &[Panel<'_>]) -> Result<(), CouplerError> {
    let err = |d: String| CouplerError::Output {
        path: path.display().to_string(),
        detail: d,
    };
    let text = font();
    let tmp = path.with_extension("png.tmp.png");
    {
        let height = 250 * panels.len().max(1) as u32;
        let root = BitMapBackend::new(&tmp, (1200, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        let n_max = panels
            .iter()
            .flat_map(|p| p.lines.iter().map(|l| l.1.len()))
            .max()
            .unwrap_or(0);
        let t_end = (n_max.max(1) as f64) * dt;
        for (panel, area) in panels.iter().zip(&areas) {
            let finite = || {
                panel
                    .lines
                    .iter()
                    .flat_map(|l| l.1.iter().copied())
                    .filter(|v| v.is_finite())
            };
            let lo = finite().fold(f64::INFINITY, f64::min);
            let hi = finite().fold(f64::NEG_INFINITY, f64::max);
            let (lo, hi) = if lo.is_finite() && hi > lo {
                let pad = 0.05 * (hi - lo);
                (lo - pad, hi + pad)
            } else if lo.is_finite() {
                (lo - 1.0, lo + 1.0)
            } else {
                (0.0, 1.0)
            };
            let mut b = ChartBuilder::on(area);
            b.margin(10);
            if text {
                b.caption(panel.title, ("sans-serif", 20))
                    .x_label_area_size(30)
                    .y_label_area_size(60);
            }
            let mut chart = b
                .build_cartesian_2d(0.0..t_end, lo..hi)
                .map_err(|e| err(e.to_string()))?;
            if text {
                chart
                    .configure_mesh()
                    .x_desc("t, s")
                    .label_style(("sans-serif", 14))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
            for (k, (name, values)) in panel.lines.iter().enumerate() {
                let c = COLOURS[k % COLOURS.len()];
                // A line per run of finite values: a gap (NaN) is left open.
                let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                for (n, v) in values.iter().enumerate() {
                    if v.is_finite() {
                        runs.last_mut()
                            .expect("one run")
                            .push(((n + 1) as f64 * dt, *v));
                    } else if !runs.last().expect("one run").is_empty() {
                        runs.push(Vec::new());
                    }
                }
                let mut runs = runs.into_iter();
                let s = chart
                    .draw_series(LineSeries::new(
                        runs.next().unwrap_or_default(),
                        c.stroke_width(2),
                    ))
                    .map_err(|e| err(e.to_string()))?;
                if text {
                    s.label(*name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
                for run in runs {
                    chart
                        .draw_series(LineSeries::new(run, c.stroke_width(2)))
                        .map_err(|e| err(e.to_string()))?;
                }
            }
            if text {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 14))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}

/// The diverging colour of `v` in [−1, 1]: blue through white to red.
fn diverging(v: f64) -> RGBColor {
    let v = v.clamp(-1.0, 1.0);
    let mix =
        |a: u8, b: u8, s: f64| (f64::from(a) + s * (f64::from(b) - f64::from(a))).round() as u8;
    let (end, s) = if v < 0.0 {
        (RGBColor(33, 102, 172), -v)
    } else {
        (RGBColor(178, 24, 43), v)
    };
    RGBColor(mix(255, end.0, s), mix(255, end.1, s), mix(255, end.2, s))
}

/// Draws an m × m grid of values (row by row, the first row at the bottom) as cells coloured
/// from −`range` (blue) through 0 (white) to `range` (red), with a colour bar and `title`,
/// into the PNG `path` (through a temporary file, as [`time_series`]).
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn heat_map(
    path: &Path,
    m: usize,
    values: &[f64],
    range: f64,
    title: &str,
    unit: &str,
) -> Result<(), CouplerError> {
    let err = |d: String| CouplerError::Output {
        path: path.display().to_string(),
        detail: d,
    };
    let text = font();
    let range = if range.is_finite() && range > 0.0 {
        range
    } else {
        1.0
    };
    let tmp = path.with_extension("png.tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (640, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (map, bar) = root.split_horizontally(540);
        let mut b = ChartBuilder::on(&map);
        b.margin(10);
        if text {
            b.caption(title, ("sans-serif", 18))
                .x_label_area_size(25)
                .y_label_area_size(35);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..m as f64, 0.0..m as f64)
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series((0..m * m).filter(|&k| k < values.len()).map(|k| {
                let (i, j) = ((k % m) as f64, (k / m) as f64);
                Rectangle::new(
                    [(i, j), (i + 1.0, j + 1.0)],
                    diverging(values[k] / range).filled(),
                )
            }))
            .map_err(|e| err(e.to_string()))?;
        let mut b = ChartBuilder::on(&bar);
        b.margin_top(40).margin_bottom(35).margin_right(50);
        if text {
            b.caption(unit, ("sans-serif", 14)).y_label_area_size(0);
        }
        let mut scale = b
            .build_cartesian_2d(0.0..1.0, -range..range)
            .map_err(|e| err(e.to_string()))?;
        let n = 64;
        scale
            .draw_series((0..n).map(|k| {
                let lo = -range + 2.0 * range * k as f64 / n as f64;
                let hi = lo + 2.0 * range / n as f64;
                Rectangle::new(
                    [(0.0, lo), (1.0, hi)],
                    diverging(0.5 * (lo + hi) / range).filled(),
                )
            }))
            .map_err(|e| err(e.to_string()))?;
        if text {
            // Three significant digits at the ends.
            let digits = (2.0 - range.log10().floor()).max(0.0) as usize;
            for v in [-range, 0.0, range] {
                scale
                    .draw_series(std::iter::once(Text::new(
                        format!("{v:.digits$}"),
                        (1.05, v),
                        ("sans-serif", 13),
                    )))
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}

/// The corner of the box `x` × `y` whose rectangle two fifths wide and one fifth high holds
/// the fewest of `points` (the first such of upper left, upper right, lower left, lower
/// right): where a scatter panel's legend hides the least.
fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
) -> SeriesLabelPosition {
    let corners = [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
    ];
    let mut count = [0usize; 4];
    for (a, b) in points {
        let u = (a - x.0) / (x.1 - x.0);
        let v = (b - y.0) / (y.1 - y.0);
        let (left, right) = (u <= 0.4, u >= 0.6);
        let (low, high) = (v <= 0.2, v >= 0.8);
        for (k, hit) in [high && left, high && right, low && left, low && right]
            .into_iter()
            .enumerate()
        {
            count[k] += usize::from(hit);
        }
    }
    let best = (0..4).min_by_key(|&k| count[k]).expect("four corners");
    corners[best].clone()
}

/// A named set of points of a [`ScatterPanel`]: (legend, points, joined in order).
pub type PointSet<'a> = (&'a str, Vec<(f64, f64)>, bool);

/// One scatter panel: a title, axis labels and named sets of points, each drawn as dots, or
/// as dots joined in order, and notes: text set beside points (e.g. which design a dot is).
pub struct ScatterPanel<'a> {
    /// Caption.
    pub title: &'a str,
    /// The x axis, e.g. "CA, cm²".
    pub x_label: &'a str,
    /// The y axis.
    pub y_label: &'a str,
    /// (legend, points, joined).
    pub sets: Vec<PointSet<'a>>,
    /// (point, text): the text set just above and right of the point.
    pub notes: Vec<((f64, f64), String)>,
}

/// Draws `panels` on a grid of `cols` columns into the PNG `path` (through a temporary
/// file, as [`time_series`]); points that are not finite are left out.
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn scatter(path: &Path, cols: usize, panels: &[ScatterPanel<'_>]) -> Result<(), CouplerError> {
    let err = |d: String| CouplerError::Output {
        path: path.display().to_string(),
        detail: d,
    };
    let text = font();
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let tmp = path.with_extension("png.tmp.png");
    {
        let root =
            BitMapBackend::new(&tmp, (480 * cols as u32, 400 * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(&areas) {
            let pts = || {
                panel
                    .sets
                    .iter()
                    .flat_map(|s| s.1.iter().copied())
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
            };
            let range = |f: &dyn Fn((f64, f64)) -> f64| {
                let lo = pts().map(f).fold(f64::INFINITY, f64::min);
                let hi = pts().map(f).fold(f64::NEG_INFINITY, f64::max);
                if lo.is_finite() && hi > lo {
                    let pad = 0.08 * (hi - lo);
                    (lo - pad, hi + pad)
                } else if lo.is_finite() {
                    (lo - 0.5 * lo.abs().max(1e-3), lo + 0.5 * lo.abs().max(1e-3))
                } else {
                    (0.0, 1.0)
                }
            };
            let (x0, x1) = range(&|p| p.0);
            let (y0, y1) = range(&|p| p.1);
            let mut b = ChartBuilder::on(area);
            b.margin(12);
            if text {
                b.caption(panel.title, ("sans-serif", 18))
                    .x_label_area_size(40)
                    .y_label_area_size(55);
            }
            let mut chart = b
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(e.to_string()))?;
            if text {
                chart
                    .configure_mesh()
                    .x_desc(panel.x_label)
                    .y_desc(panel.y_label)
                    .label_style(("sans-serif", 13))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
            for (k, (name, points, joined)) in panel.sets.iter().enumerate() {
                let c = COLOURS[k % COLOURS.len()];
                let finite: Vec<(f64, f64)> = points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                if *joined {
                    chart
                        .draw_series(LineSeries::new(finite.clone(), c.stroke_width(2)))
                        .map_err(|e| err(e.to_string()))?;
                }
                let s = chart
                    .draw_series(
                        finite
                            .iter()
                            .map(|&p| Circle::new(p, if *joined { 6 } else { 4 }, c.filled())),
                    )
                    .map_err(|e| err(e.to_string()))?;
                if text {
                    s.label(*name)
                        .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                }
            }
            if text {
                let notes = panel
                    .notes
                    .iter()
                    .filter(|((x, y), _)| x.is_finite() && y.is_finite());
                chart
                    .draw_series(notes.map(|(p, t)| {
                        EmptyElement::at(*p) + Text::new(t.clone(), (5, -14), ("sans-serif", 11))
                    }))
                    .map_err(|e| err(e.to_string()))?;
            }
            if text && panel.sets.len() > 1 {
                chart
                    .configure_series_labels()
                    .position(emptiest_corner(pts(), (x0, x1), (y0, y1)))
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 13))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The legend goes to the corner no point is in: here the lower right.
    #[test]
    fn the_legend_goes_where_no_point_is() {
        let pts = [(0.1, 0.9), (0.9, 0.9), (0.1, 0.1), (0.5, 0.5)];
        let c = emptiest_corner(pts.into_iter(), (0.0, 1.0), (0.0, 1.0));
        assert_eq!(c, SeriesLabelPosition::LowerRight);
        // With every corner taken, the first of the fewest.
        let pts = [(0.1, 0.9), (0.9, 0.9), (0.95, 0.95), (0.1, 0.1), (0.9, 0.1)];
        let c = emptiest_corner(pts.into_iter(), (0.0, 1.0), (0.0, 1.0));
        assert_eq!(c, SeriesLabelPosition::UpperLeft);
    }
}
