//! The pieces every figure builds on: axis ranges, curves cut at missing
//! values, thinning, the titled figure area and a chart with its mesh.

use super::data::Series;
use super::geom::P;
use super::style::{
    font, AXIS, CAPTION, MARGIN, MARGIN_RIGHT, MESH_BOLD, MESH_LIGHT, TICK, TITLE, X_LABELS,
    Y_LABELS,
};
use super::{DrawError, Run};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// A chart in data coordinates (x and y in f64).
pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The plotting area of a [`Chart`], where elements are drawn in data
/// coordinates.
pub(super) type Plane<DB> = DrawingArea<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A range holding every finite value, padded by `pad` of its length.
pub(super) fn range(vals: impl IntoIterator<Item = f64>, pad: f64) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    if hi - lo < 1e-12 {
        let d = (lo.abs() * 0.1).max(0.5);
        return lo - d..hi + d;
    }
    let d = (hi - lo) * pad;
    lo - d..hi + d
}

/// The time axis: first to last logged time.
pub(super) fn time_range(run: &Run) -> Range<f64> {
    let (a, b) = (
        run.traj.t_first,
        run.traj
            .t_last
            .max(run.metrics.t.last().copied().unwrap_or(0.0)),
    );
    if b > a {
        a..b
    } else {
        a..a + 1.0
    }
}

/// The pieces of a curve between its non-finite (or missing) points.
pub(super) fn pieces(t: &[f64], y: impl IntoIterator<Item = Option<f64>>) -> Vec<Vec<P>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for (&t, y) in t.iter().zip(y) {
        match y {
            Some(y) if y.is_finite() && t.is_finite() => cur.push((t, y)),
            _ => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// [`pieces`] of a curve with every value present (non-finite ones cut).
pub(super) fn finite_pieces(t: &[f64], y: &[f64]) -> Vec<Vec<P>> {
    pieces(t, y.iter().map(|&v| Some(v)))
}

/// Every `k`-th index so that about `max` remain, the last included.
pub(super) fn thin_indices(n: usize, max: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let stride = if n <= max {
        1
    } else {
        n.div_ceil(max.max(2) - 1)
    };
    let mut v: Vec<usize> = (0..n).step_by(stride).collect();
    if *v.last().unwrap() != n - 1 {
        v.push(n - 1);
    }
    v
}

/// The leader's path (thinned), finite points only.
pub(super) fn leader_path(run: &Run, l: &Series, f: impl Fn(&Series, usize) -> f64) -> Vec<P> {
    thin_indices(l.len(), run.max_points)
        .into_iter()
        .map(|i| (l.t[i], f(l, i)))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect()
}

/// Rows and columns of a grid of `n` panels.
pub(super) fn grid(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let cols = match n {
        1 => 1,
        2 | 4 => 2,
        _ => 3,
    };
    (n.div_ceil(cols), cols)
}

/// The plotting area (pixels) of a chart built by [`xy_chart`] on `area`
/// without caption.
pub(super) fn plot_pixels<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> (u32, u32) {
    let (w, h) = area.dim_in_pixel();
    (
        w.saturating_sub(MARGIN + MARGIN_RIGHT + Y_LABELS).max(1),
        h.saturating_sub(2 * MARGIN + X_LABELS).max(1),
    )
}

/// A tick label: the value with at most 6 decimals, trailing zeros cut
/// (`20`, `2.5`, `0.05`).
pub(super) fn tick(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A chart with its mesh and axis labels.
pub(super) fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
    x: Range<f64>,
    y: Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, DB>, DrawError>
where
    DB::ErrorType: 'static,
{
    xy_chart_with(area, caption, (x, y), (x_desc, y_desc), &|v| tick(*v))
}

/// [`xy_chart`] on any x coordinate of f64 values (e.g. a range with
/// chosen key points), its tick labels written by `x_label`.
pub(super) fn xy_chart_with<'a, DB: DrawingBackend, X>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
    (x, y): (X, Range<f64>),
    (x_desc, y_desc): (&str, &str),
    x_label: &dyn Fn(&f64) -> String,
) -> Result<ChartContext<'a, DB, Cartesian2d<X::CoordDescType, RangedCoordf64>>, DrawError>
where
    DB::ErrorType: 'static,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let mut b = ChartBuilder::on(area);
    b.margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS);
    if let Some(c) = caption {
        b.caption(c, font(CAPTION));
    }
    let mut c = b.build_cartesian_2d(x, y)?;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(font(AXIS))
        .label_style(font(TICK))
        .bold_line_style(MESH_BOLD)
        .light_line_style(MESH_LIGHT)
        .max_light_lines(2)
        .x_label_formatter(x_label)
        .y_label_formatter(&|v| tick(*v))
        .draw()?;
    Ok(c)
}

/// Draws the figure's title; returns the area below it.
pub(super) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawError>
where
    DB::ErrorType: 'static,
{
    // the glyphs reach above the text's layout box: keep them off the edge
    Ok(root.margin(8, 0, 0, 0).titled(title, font(TITLE))?)
}

/// A figure's title: what it shows, the scenario, and the time the run
/// diverged if it did.
pub(super) fn title_of(run: &Run, what: &str) -> String {
    let diverged = run
        .summary
        .get("diverged")
        .and_then(|d| d.get("t"))
        .and_then(|t| t.as_f64())
        .map_or(String::new(), |t| format!(" (DIVERGED at t = {t:.2} s)"));
    format!("{what} — {}{diverged}", run.geo.name)
}

/// "s" unless `n` is 1.
pub(super) fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}
