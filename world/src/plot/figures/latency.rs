//! Latency: a histogram per latency column and the round trip per step
//! (only when the run wrote `latency.csv`, or the `steps.csv` of a
//! multi-process run).

use crate::plot::chart::{range, tick, title_of, titled, xy_chart};
use crate::plot::geom::P;
use crate::plot::style::{
    font, AXIS, CAPTION, MARGIN, MARGIN_RIGHT, MESH_BOLD, MESH_LIGHT, TAB10, TICK, X_LABELS,
    Y_LABELS,
};
use crate::plot::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Bins of a histogram.
const BINS: usize = 40;

/// The figure's size in pixels: panels of 620 × 440, two a row.
pub(super) fn size(run: &Run) -> (u32, u32) {
    let n = panels(run);
    let (rows, cols) = (n.div_ceil(2), n.min(2));
    (cols as u32 * 620, rows as u32 * 440 + 60)
}

/// The number of panels: one per column, and the round trip per step.
fn panels(run: &Run) -> usize {
    run.latency.as_ref().map_or(1, |l| {
        (l.columns.len() + usize::from(l.round_trip.is_some())).max(1)
    })
}

/// Draws the latency figure (nothing when the run has no latency).
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let Some(l) = &run.latency else {
        return Ok(());
    };
    let body = titled(root, &title_of(run, "Latency"))?;
    let n = panels(run);
    let panels = body.split_evenly((n.div_ceil(2), n.min(2)));
    let mut k = 0;
    for (name, vals) in &l.columns {
        let mut s = vals.clone();
        s.sort_by(f64::total_cmp);
        let short = name.trim_end_matches("_us").replace('_', " ");
        let stats = format!(
            "n = {}, median {:.1}, p99 {:.1}, max {:.1} µs",
            s.len(),
            quantile(&s, 0.5),
            quantile(&s, 0.99),
            s[s.len() - 1]
        );
        log_histogram(&panels[k], &short, &stats, &s)?;
        k += 1;
    }
    if let Some((names, pts)) = &l.round_trip {
        round_trip(&panels[k], run, names, pts)?;
    }
    Ok(())
}

/// The value at quantile `q` of sorted values (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The round trip per step: `names` is `step|round trip` (the columns'
/// names), `pts` their values.
fn round_trip<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    run: &Run,
    names: &str,
    pts: &[P],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (step_name, rt_name) = names.split_once('|').unwrap_or(("step", "round_trip_us"));
    // the largest value of each bucket, so that no spike is hidden
    let stride = pts.len().div_ceil(run.max_points.max(2));
    let shown: Vec<P> = pts
        .chunks(stride.max(1))
        .map(|ch| {
            let m = ch
                .iter()
                .copied()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            (ch[0].0, m.1)
        })
        .collect();
    let xr = range(shown.iter().map(|p| p.0), 0.0);
    let yr = 0.0..range(shown.iter().map(|p| p.1), 0.0).end * 1.08;
    let short = rt_name.trim_end_matches("_us").replace('_', " ");
    let mut c = xy_chart(
        panel,
        Some(&format!("{short} per {step_name}")),
        xr,
        yr,
        step_name,
        &format!("{short} [µs]"),
    )?;
    c.draw_series(LineSeries::new(shown, TAB10[3].stroke_width(1)))?;
    Ok(())
}

/// Counts of sorted values in [`BINS`] bins spaced evenly in log between
/// `lo` and `hi`; values ≤ `lo` fall into the first bin.
fn log_counts(sorted: &[f64], lo: f64, ratio: f64) -> [u64; BINS] {
    let mut counts = [0u64; BINS];
    for &v in sorted {
        let b = if v > lo {
            ((v / lo).ln() / ratio.ln()) as usize
        } else {
            0
        };
        counts[b.min(BINS - 1)] += 1;
    }
    counts
}

/// A histogram on log axes: latencies span decades (a few µs of a quiet
/// step, milliseconds of a preempted one), so the bins are spaced evenly in
/// log(µs) and the counts are drawn on a log scale too, where a single
/// late sample still shows. Values ≤ 0 fall into the first bin.
fn log_histogram<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    title: &str,
    stats: &str,
    sorted: &[f64],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let area = panel.titled(title, font(CAPTION))?;
    let lo = sorted
        .iter()
        .copied()
        .find(|v| *v > 0.0)
        .unwrap_or(1.0)
        .max(0.01);
    let hi = sorted[sorted.len() - 1].max(lo * 10.0);
    let ratio = (hi / lo).powf(1.0 / BINS as f64);
    let edge = |b: usize| lo * ratio.powi(b as i32);
    let counts = log_counts(sorted, lo, ratio);
    let top = (*counts.iter().max().unwrap_or(&1) as f64 * 2.0).max(2.0);
    let mut c = ChartBuilder::on(&area)
        .margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .caption(stats, font(TICK + 1))
        .build_cartesian_2d((edge(0)..edge(BINS)).log_scale(), (0.8..top).log_scale())?;
    c.configure_mesh()
        .x_desc(format!("{title} [µs], log scale"))
        .y_desc("count (log)")
        .axis_desc_style(font(AXIS))
        .label_style(font(TICK))
        .bold_line_style(MESH_BOLD)
        .light_line_style(MESH_LIGHT)
        .x_label_formatter(&|v| significant(*v))
        .y_label_formatter(&|v| significant(*v))
        .draw()?;
    c.draw_series(
        counts
            .iter()
            .enumerate()
            .filter(|(_, &n)| n > 0)
            .map(|(b, &n)| {
                Rectangle::new(
                    [(edge(b), 0.8), (edge(b + 1), n as f64)],
                    TAB10[0].mix(0.75).filled(),
                )
            }),
    )?;
    Ok(())
}

/// A tick label of a log axis: two significant digits (`3`, `25`, `1200`,
/// `0.05`).
fn significant(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return tick(v);
    }
    let mag = v.log10().floor() as i32;
    let step = 10f64.powi(mag - 1);
    tick((v / step).round() * step)
}
