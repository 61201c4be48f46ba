//! Consensus: v_i(t), ω_i(t), θ_i(t) of every robot and of the leader, one
//! panel each, with the consensus times marked (thesis Fig. 5-2, 6-1, 7-3).

use crate::plot::chart::{
    finite_pieces, leader_path, plural, range, time_range, title_of, titled, xy_chart,
};
use crate::plot::data::Series;
use crate::plot::legend::{legend, robot_entries, Entry, Mark};
use crate::plot::style::{colour, curve_width, GREY, SIDE};
use crate::plot::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// The figure's size in pixels.
pub(super) const SIZE: (u32, u32) = (1300, 1350);

/// A quantity of a robot over time, drawn in one panel.
struct Quantity {
    caption: &'static str,
    y_desc: &'static str,
    get: fn(&Series) -> &[f64],
}

/// The three panels, top to bottom.
fn quantities() -> [Quantity; 3] {
    [
        Quantity {
            caption: "speed v_i(t)",
            y_desc: "v [m/s]",
            get: |s| &s.v,
        },
        Quantity {
            caption: "yaw rate ω_i(t)",
            y_desc: "ω [rad/s]",
            get: |s| &s.omega,
        },
        Quantity {
            caption: "heading θ_i(t)",
            y_desc: "θ [rad]",
            get: |s| &s.theta,
        },
    ]
}

/// The consensus times of the flock (grey) and with the leader (black),
/// when the run reached them.
fn consensus_times(run: &Run) -> [(Option<f64>, RGBColor); 2] {
    [
        (run.summary_f64("consensus_time"), GREY),
        (run.summary_f64("leader_consensus_time"), BLACK),
    ]
}

/// Draws the consensus figure.
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let n = run.traj.n_robots;
    let title = title_of(
        run,
        &format!(
            "Consensus: speed, yaw rate and heading of {n} robot{}{}",
            plural(n),
            if run.leader.is_some() {
                " and the leader"
            } else {
                ""
            }
        ),
    );
    let body = titled(root, &title)?;
    let (w, _) = body.dim_in_pixel();
    let (plots, side) = body.split_horizontally(w.saturating_sub(SIDE));
    let panels = plots.split_evenly((3, 1));
    let tr = time_range(run);
    let times = consensus_times(run);
    for (panel, q) in panels.iter().zip(quantities()) {
        quantity_panel(panel, run, &q, &tr, &times)?;
    }
    legend(&side, &entries(run, &times), false)
}

/// One quantity: every robot's curve, the leader's dashed, the consensus
/// times as vertical dashes.
fn quantity_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    run: &Run,
    q: &Quantity,
    tr: &Range<f64>,
    times: &[(Option<f64>, RGBColor)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let get = q.get;
    let mut vals: Vec<f64> = run
        .traj
        .robots
        .iter()
        .flat_map(|(_, s)| get(s).iter().copied())
        .collect();
    if let Some(l) = &run.leader {
        vals.extend(get(l).iter().copied());
    }
    let yr = range(vals, 0.05);
    let mut c = xy_chart(
        panel,
        Some(q.caption),
        tr.clone(),
        yr.clone(),
        "t [s]",
        q.y_desc,
    )?;
    let width = curve_width(run.traj.robots.len());
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        for p in finite_pieces(&s.t, get(s)) {
            c.draw_series(LineSeries::new(p, col.stroke_width(width)))?;
        }
    }
    if let Some(l) = &run.leader {
        let path = leader_path(run, l, |l, i| get(l)[i]);
        c.draw_series(DashedLineSeries::new(path, 10, 6, BLACK.stroke_width(2)))?;
    }
    for &(t, colr) in times {
        if let Some(t) = t.filter(|t| tr.contains(t)) {
            c.draw_series(DashedLineSeries::new(
                vec![(t, yr.start), (t, yr.end)],
                5,
                5,
                colr.stroke_width(1),
            ))?;
        }
    }
    Ok(())
}

/// The legend: robots, leader, consensus times.
fn entries(run: &Run, times: &[(Option<f64>, RGBColor); 2]) -> Vec<Entry> {
    let [(t_flock, _), (t_leader, _)] = *times;
    let mut entries = robot_entries(run, |c| Mark::Line(c, 2));
    if run.leader.is_some() {
        entries.push((Mark::Dashed(BLACK, 2), "virtual leader".into()));
    }
    if let Some(t) = t_flock {
        entries.push((Mark::Dashed(GREY, 1), format!("flock consensus {t:.2} s")));
    }
    if let Some(t) = t_leader {
        entries.push((Mark::Dashed(BLACK, 1), format!("leader consensus {t:.2} s")));
    }
    if t_flock.is_some() || t_leader.is_some() {
        entries.push((Mark::Text, "(every error < 0.01 after)".into()));
    }
    entries
}
