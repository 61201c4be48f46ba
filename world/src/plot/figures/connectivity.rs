//! Connectivity: the relative connectivity C(t) and the cohesive radius
//! R(t) of the flock.

use crate::plot::chart::{finite_pieces, time_range, title_of, titled, xy_chart};
use crate::plot::style::TAB10;
use crate::plot::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The figure's size in pixels.
pub(super) const SIZE: (u32, u32) = (1100, 850);

/// Draws the connectivity figure: C(t) above, R(t) below, each with its
/// extreme in the caption.
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let m = &run.metrics;
    let body = titled(
        root,
        &title_of(run, "Connectivity and cohesion of the flock"),
    )?;
    let panels = body.split_evenly((2, 1));
    let tr = time_range(run);
    let min_c = m
        .connectivity
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .reduce(f64::min);
    let cap = match min_c {
        Some(v) => format!("relative connectivity C(t) = rank L(t) / (N − 1); min {v:.3}"),
        None => "relative connectivity C(t) = rank L(t) / (N − 1)".to_string(),
    };
    let c_hi = m
        .connectivity
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(1.0, f64::max)
        + 0.05;
    let mut c = xy_chart(
        &panels[0],
        Some(&cap),
        tr.clone(),
        0.0..c_hi,
        "t [s]",
        "C(t)",
    )?;
    for p in finite_pieces(&m.t, &m.connectivity) {
        c.draw_series(LineSeries::new(p, TAB10[0].stroke_width(2)))?;
    }
    let max_r = m
        .cohesive_radius
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .reduce(f64::max);
    let cap = match max_r {
        Some(v) => format!("cohesive radius R(t) = max_i ‖p_i − p_c‖; max {v:.3} m"),
        None => "cohesive radius R(t) = max_i ‖p_i − p_c‖".to_string(),
    };
    let r_hi = max_r.unwrap_or(1.0).max(1e-3) * 1.08;
    let mut c = xy_chart(&panels[1], Some(&cap), tr, 0.0..r_hi, "t [s]", "R(t) [m]")?;
    for p in finite_pieces(&m.t, &m.cohesive_radius) {
        c.draw_series(LineSeries::new(p, TAB10[2].stroke_width(2)))?;
    }
    Ok(())
}
