//! Trajectories: every robot's path with its start and end (heading)
//! marked, the leader's path dotted, obstacles.

use crate::plot::chart::{
    pieces, plot_pixels, plural, thin_indices, title_of, titled, xy_chart, Chart, Plane,
};
use crate::plot::geom::{self, Rect, P};
use crate::plot::legend::{legend, robot_entries, Entry, Mark};
use crate::plot::style::{colour, curve_width, GREY, OBSTACLE, SIDE};
use crate::plot::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The figure's size in pixels.
pub(super) const SIZE: (u32, u32) = (1300, 950);

/// Draws the trajectories figure.
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let n = run.traj.n_robots;
    let title = title_of(
        run,
        &format!(
            "Trajectories of {n} robot{} from t = {:.2} s to {:.2} s",
            plural(n),
            run.traj.t_first,
            run.traj.t_last
        ),
    );
    let body = titled(root, &title)?;
    let (w, _) = body.dim_in_pixel();
    let (plot, side) = body.split_horizontally(w.saturating_sub(SIDE));
    let leader_pts = leader_points(run);
    let (pw, ph) = plot_pixels(&plot);
    let view = frame(run, &leader_pts).equal_aspect(pw, ph);
    let mut c = xy_chart(
        &plot,
        None,
        view.x0..view.x1,
        view.y0..view.y1,
        "x [m]",
        "y [m]",
    )?;
    let px_per_m = f64::from(pw) / (view.x1 - view.x0);
    paths(&mut c, run, &leader_pts)?;
    ends(c.plotting_area(), run, px_per_m)?;
    legend(&side, &entries(run), false)
}

/// The leader's path (thinned), finite points only.
fn leader_points(run: &Run) -> Vec<P> {
    run.leader
        .as_ref()
        .map(|l| {
            thin_indices(l.len(), run.max_points)
                .into_iter()
                .map(|i| (l.x[i], l.y[i]))
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect()
        })
        .unwrap_or_default()
}

/// The region to show: every path and obstacle, with a margin.
fn frame(run: &Run, leader_pts: &[P]) -> Rect {
    let all = run
        .traj
        .robots
        .iter()
        .flat_map(|(_, s)| s.x.iter().copied().zip(s.y.iter().copied()))
        .chain(leader_pts.iter().copied())
        .chain(
            obstacle_track(run)
                .into_iter()
                .flatten()
                .flat_map(|(c, r)| [(c.0 - r, c.1 - r), (c.0 + r, c.1 + r)]),
        );
    let bbox = Rect::around(all).unwrap_or(Rect {
        x0: -1.0,
        x1: 1.0,
        y0: -1.0,
        y1: 1.0,
    });
    let extent = (bbox.x1 - bbox.x0).max(bbox.y1 - bbox.y0);
    bbox.grow((0.04 * extent).max(0.5))
}

/// Where each obstacle is over the run, (centre, radius) at
/// [`TRACK_POINTS`] times from t_first to t_last (one for a static one).
fn obstacle_track(run: &Run) -> Vec<Vec<(P, f64)>> {
    let (t0, t1) = (run.traj.t_first, run.traj.t_last);
    run.geo
        .obstacles
        .iter()
        .map(|o| {
            let n = if o.moves() && t1 > t0 {
                TRACK_POINTS
            } else {
                1
            };
            (0..n)
                .map(|k| {
                    let t = if n == 1 {
                        t0
                    } else {
                        t0 + (t1 - t0) * k as f64 / (n - 1) as f64
                    };
                    let d = o.at(t);
                    ((d.centre[0], d.centre[1]), d.radius)
                })
                .collect()
        })
        .collect()
}

/// Points along a moving obstacle's track.
const TRACK_POINTS: usize = 200;

/// The obstacles (a moving one where it starts, its centre's track
/// dashed and where it ends lighter), every robot's path, then the
/// leader's dotted.
fn paths<DB: DrawingBackend>(c: &mut Chart<'_, DB>, run: &Run, leader_pts: &[P]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    for track in obstacle_track(run) {
        let Some(&(ctr, r)) = track.first() else {
            continue;
        };
        c.plotting_area().draw(&Polygon::new(
            geom::circle(ctr, r, 72),
            OBSTACLE.mix(0.85).filled(),
        ))?;
        if let (true, Some(&(end, r))) = (track.len() > 1, track.last()) {
            c.plotting_area().draw(&Polygon::new(
                geom::circle(end, r, 72),
                OBSTACLE.mix(0.35).filled(),
            ))?;
            let centres: Vec<P> = track.iter().map(|&(p, _)| p).collect();
            c.draw_series(DashedLineSeries::new(
                centres,
                6,
                4,
                OBSTACLE.stroke_width(1),
            ))?;
        }
    }
    let width = curve_width(run.traj.robots.len());
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        let xy = pieces(&s.x, s.y.iter().map(|&y| Some(y)));
        for p in xy {
            c.draw_series(LineSeries::new(p, col.stroke_width(width)))?;
        }
    }
    if !leader_pts.is_empty() {
        c.draw_series(DottedLineSeries::new(leader_pts.to_vec(), 0, 7, |p| {
            Circle::new(p, 1.6, BLACK.filled())
        }))?;
    }
    Ok(())
}

/// The first finite position of each robot as a ring, then (on top) the
/// last as a body with its heading, then the leader's last as an
/// arrowhead.
fn ends<DB: DrawingBackend>(plane: &Plane<DB>, run: &Run, px_per_m: f64) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let finite = |s: &crate::plot::Series, i: usize| s.x[i].is_finite() && s.y[i].is_finite();
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        if let Some(i) = (0..s.len()).find(|&i| finite(s, i)) {
            plane.draw(&Circle::new((s.x[i], s.y[i]), 5, col.stroke_width(2)))?;
        }
    }
    let tick = 16.0 / px_per_m;
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        let Some(i) = (0..s.len()).rev().find(|&i| finite(s, i)) else {
            continue;
        };
        let p = (s.x[i], s.y[i]);
        if s.theta[i].is_finite() {
            let (sn, cs) = s.theta[i].sin_cos();
            plane.draw(&PathElement::new(
                vec![p, (p.0 + tick * cs, p.1 + tick * sn)],
                BLACK.stroke_width(2),
            ))?;
        }
        plane.draw(&Circle::new(p, 5, col.filled()))?;
        plane.draw(&Circle::new(p, 5, BLACK.stroke_width(1)))?;
    }
    if let Some(l) = &run.leader {
        if let Some(i) = (0..l.len()).rev().find(|&i| finite(l, i)) {
            let size = 11.0 / px_per_m;
            plane.draw(&Polygon::new(
                geom::arrowhead((l.x[i], l.y[i]), l.theta[i], size, 0.6 * size),
                BLACK.filled(),
            ))?;
        }
    }
    Ok(())
}

/// The legend: robots, start and end marks, leader, obstacles.
fn entries(run: &Run) -> Vec<Entry> {
    let mut entries = robot_entries(run, |c| Mark::Line(c, 2));
    entries.push((Mark::Ring(GREY), "start".into()));
    entries.push((Mark::Body(GREY), "end, with heading".into()));
    if run.leader.is_some() {
        entries.push((Mark::Dotted(BLACK), "virtual leader".into()));
        entries.push((Mark::Triangle(BLACK), "leader at the end".into()));
    }
    if !run.geo.obstacles.is_empty() {
        entries.push((Mark::Disc(OBSTACLE), "obstacle".into()));
    }
    entries
}
