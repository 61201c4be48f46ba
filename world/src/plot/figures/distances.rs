//! Distances: the minimum pair distance and the obstacle clearance against
//! their collision thresholds 2 r_b and r_b.

use crate::plot::chart::{pieces, time_range, title_of, titled, xy_chart};
use crate::plot::geom::{self, Rect};
use crate::plot::style::{font, LEGEND, TAB10, THRESHOLD};
use crate::plot::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// The figure's size in pixels: one panel, or two when the run logged an
/// obstacle clearance.
pub(super) fn size(run: &Run) -> (u32, u32) {
    if has_clearance(run) {
        (1100, 850)
    } else {
        (1100, 480)
    }
}

/// Whether the run logged a finite obstacle clearance.
fn has_clearance(run: &Run) -> bool {
    run.metrics
        .min_clearance
        .iter()
        .any(|c| c.is_some_and(f64::is_finite))
}

/// Draws the distances figure.
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let m = &run.metrics;
    let r_b = run.geo.r_b;
    let collisions = run
        .summary
        .get("collisions")
        .and_then(|v| v.as_u64())
        .map_or(String::new(), |c| {
            format!(" ({c} collision{})", if c == 1 { "" } else { "s" })
        });
    let body = titled(
        root,
        &title_of(run, &format!("Closest approaches{collisions}")),
    )?;
    let tr = time_range(run);
    let clearance = has_clearance(run);
    let panels = body.split_evenly((if clearance { 2 } else { 1 }, 1));
    let pairs = Approach {
        caption: "minimum distance between two robots",
        y_desc: "distance [m]",
        label: "min_ij ‖p_i − p_j‖",
        threshold: 2.0 * r_b,
        threshold_label: format!("collision: 2 r_b = {:.2} m", 2.0 * r_b),
        colour: TAB10[0],
    };
    approach_panel(&panels[0], tr.clone(), &m.t, &m.min_distance, &pairs)?;
    if clearance {
        let obstacles = Approach {
            caption: "minimum clearance to an obstacle surface",
            y_desc: "clearance [m]",
            label: "min ‖p_i − o_k‖ − ρ_k",
            threshold: r_b,
            threshold_label: format!("collision: r_b = {r_b:.2} m"),
            colour: TAB10[1],
        };
        approach_panel(&panels[1], tr, &m.t, &m.min_clearance, &obstacles)?;
    }
    Ok(())
}

/// What a panel of closest approaches shows, and how.
struct Approach {
    caption: &'static str,
    y_desc: &'static str,
    /// The curve's legend label.
    label: &'static str,
    /// The collision threshold \[m\].
    threshold: f64,
    threshold_label: String,
    colour: RGBColor,
}

/// The vertical axis of a panel: its top, and the caption saying the
/// minimum (and the maximum when it is cut off).
fn axis(a: &Approach, t: &[f64], d: &[Option<f64>]) -> (f64, String, Option<(f64, f64)>) {
    let min = t
        .iter()
        .zip(d)
        .filter_map(|(&t, d)| d.filter(|v| v.is_finite()).map(|v| (t, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let max = d
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(a.threshold, f64::max);
    // the axis shows the approach to the threshold: far values are cut
    let near = (5.0 * a.threshold).max(3.0 * min.map_or(0.0, |m| m.1));
    let cut = max > near;
    let top = if cut { near } else { max };
    // headroom for the legend
    let hi = top * 1.35 + 1e-3;
    let mut cap = match min {
        Some((tm, v)) => format!("{}; min {v:.3} m at t = {tm:.2} s", a.caption),
        None => format!("{}; no value logged", a.caption),
    };
    if cut {
        cap.push_str(&format!(" (max {max:.1} m, off the axis)"));
    }
    (hi, cap, min)
}

/// A distance over time against its collision threshold, with its minimum
/// marked.
fn approach_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tr: Range<f64>,
    t: &[f64],
    d: &[Option<f64>],
    a: &Approach,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (hi, cap, min) = axis(a, t, d);
    let colr = a.colour;
    let mut c = xy_chart(area, Some(&cap), tr.clone(), 0.0..hi, "t [s]", a.y_desc)?;
    let view = Rect {
        x0: tr.start,
        x1: tr.end,
        y0: 0.0,
        y1: hi,
    };
    let mut first = true;
    for p in pieces(t, d.iter().copied()) {
        for p in geom::clip_polyline(&view, &p) {
            let s = c.draw_series(LineSeries::new(p, colr.stroke_width(2)))?;
            if first {
                s.label(a.label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colr.stroke_width(2))
                });
                first = false;
            }
        }
    }
    c.draw_series(DashedLineSeries::new(
        vec![(tr.start, a.threshold), (tr.end, a.threshold)],
        10,
        6,
        THRESHOLD.stroke_width(2),
    ))?
    .label(a.threshold_label.as_str())
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], THRESHOLD.stroke_width(2)));
    if let Some(p) = min {
        c.draw_series(std::iter::once(Circle::new(p, 5, colr.stroke_width(2))))?;
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(font(LEGEND))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(180, 180, 180))
        .margin(10)
        .draw()?;
    Ok(())
}
