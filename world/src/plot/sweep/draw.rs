//! The drawing of a [`RateFigure`]: rates 0..1 against the swept key, a
//! line with a marker per point for each line, the legend beside it.

use super::select::RateFigure;
use crate::plot::chart::{range, tick, titled, xy_chart_with};
use crate::plot::legend::{legend, Mark};
use crate::plot::style::{SIDE, TAB10};
use crate::plot::{DrawResult, Drawable};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The figure's size in pixels.
pub(super) const SIZE: (u32, u32) = (1200, 720);

/// The colour of line `i`.
fn colour(i: usize) -> RGBColor {
    TAB10[i % TAB10.len()]
}

impl RateFigure {
    /// x as drawn: log10 x on a logarithmic axis.
    fn to_plot(&self, x: f64) -> f64 {
        if self.log_x {
            x.log10()
        } else {
            x
        }
    }
}

/// An f64 axis with its ticks at chosen values (and no light lines).
struct Keyed {
    inner: RangedCoordf64,
    points: Vec<f64>,
}

impl Ranged for Keyed {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(v, limit)
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.points.clone()
        }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

impl ValueFormatter<f64> for Keyed {
    fn format(v: &f64) -> String {
        tick(*v)
    }
}

/// A tick label of a logarithmic axis at log10 value `v`: 10^v with 3
/// significant digits.
fn log_tick(v: f64) -> String {
    let x = 10f64.powf(v);
    if x == 0.0 || !x.is_finite() {
        return tick(x);
    }
    let mag = 10f64.powi(x.abs().log10().floor() as i32 - 2);
    tick((x / mag).round() * mag)
}

impl Drawable for RateFigure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let body = titled(root, &self.title)?;
        let (w, _) = body.dim_in_pixel();
        let (plot, side) = body.split_horizontally(w.saturating_sub(SIDE));
        let mut xs: Vec<f64> = self
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| self.to_plot(p.0)))
            .collect();
        let y = -0.03..1.03;
        if self.log_x {
            // a tick at every swept value: log10 ticks fall between them
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            let desc = format!("{} (log scale)", self.x_key);
            let x = Keyed {
                inner: range(xs.iter().copied(), 0.05).into(),
                points: xs,
            };
            let c = xy_chart_with(
                &plot,
                Some(&self.caption),
                (x, y),
                (&desc, "success rate"),
                &|v| log_tick(*v),
            )?;
            self.draw_lines(c, &side)
        } else {
            let x = range(xs, 0.05);
            let c = xy_chart_with(
                &plot,
                Some(&self.caption),
                (x, y),
                (&self.x_key, "success rate"),
                &|v| tick(*v),
            )?;
            self.draw_lines(c, &side)
        }
    }

    fn size(&self) -> (u32, u32) {
        SIZE
    }
}

impl RateFigure {
    /// The lines (a marker at each point) on `c`, the legend on `side`.
    fn draw_lines<DB: DrawingBackend, X: Ranged<ValueType = f64>>(
        &self,
        mut c: ChartContext<'_, DB, Cartesian2d<X, RangedCoordf64>>,
        side: &DrawingArea<DB, Shift>,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let mut entries = Vec::new();
        for (i, l) in self.lines.iter().enumerate() {
            let col = colour(i);
            let pts: Vec<(f64, f64)> = l
                .points
                .iter()
                .map(|&(x, y)| (self.to_plot(x), y))
                .collect();
            c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?;
            c.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, col.filled())))?;
            entries.push((Mark::Line(col, 2), l.label.clone()));
        }
        legend(side, &entries, false)
    }
}

#[cfg(test)]
mod tests {
    use super::log_tick;

    #[test]
    fn log_ticks_read_as_the_values_they_stand_for() {
        assert_eq!(log_tick(3.0), "1000");
        assert_eq!(log_tick(3.5), "3160");
        assert_eq!(log_tick(-2.0), "0.01");
        assert_eq!(log_tick(2.5_f64.log10()), "2.5");
        assert_eq!(log_tick(0.0025_f64.log10()), "0.0025");
    }
}
