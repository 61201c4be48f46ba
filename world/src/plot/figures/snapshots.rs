//! Snapshots: the flock at chosen times, one panel each: bodies with their
//! heading, sensing discs, links, the leader and obstacles.

use crate::plot::chart::{grid, plot_pixels, title_of, titled, xy_chart, Plane};
use crate::plot::geom::{self, Rect, P};
use crate::plot::legend::{legend, Entry, Mark};
use crate::plot::style::{colour, font, CAPTION, LINK, OBSTACLE};
use crate::plot::{DrawError, DrawResult, Pose, Run, Snapshot};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Beyond this many robots a snapshot has no sensing discs.
const MAX_DISCS: usize = 300;

/// Up to this many robots a snapshot writes their ids.
const MAX_IDS: usize = 30;

/// Below this radius on screen (pixels) a body is a dot.
const MIN_BODY_PX: f64 = 2.5;

/// The figure's size in pixels: a grid of 640 × 600 panels, the title and
/// the legend strip.
pub(super) fn size(run: &Run) -> (u32, u32) {
    let (rows, cols) = grid(snapshots(run).len());
    (cols as u32 * 640, rows as u32 * 600 + 60 + 70)
}

/// The snapshots to draw: one per distinct step.
fn snapshots(run: &Run) -> Vec<&Snapshot> {
    let mut v: Vec<&Snapshot> = Vec::new();
    for s in &run.traj.snapshots {
        if !v.iter().any(|o| o.t == s.t) {
            v.push(s);
        }
    }
    v
}

/// The leader's pose at the logged time nearest `t`.
fn leader_at(run: &Run, t: f64) -> Option<(f64, f64, f64)> {
    let l = run.leader.as_ref()?;
    if l.is_empty() {
        return None;
    }
    let i = l.t.partition_point(|&x| x < t);
    let i = if i == l.len() || (i > 0 && (t - l.t[i - 1]) < (l.t[i] - t)) {
        i - 1
    } else {
        i
    };
    let p = (l.x[i], l.y[i], l.theta[i]);
    (p.0.is_finite() && p.1.is_finite()).then_some(p)
}

/// Draws the snapshots figure: the panels, then the legend strip below.
pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let snaps = snapshots(run);
    let title = title_of(run, "Snapshots of the flock");
    let body = titled(root, &title)?;
    let (_, h) = body.dim_in_pixel();
    let (grid_area, strip) = body.split_vertically(h.saturating_sub(70));
    let (rows, cols) = grid(snaps.len());
    let panels = grid_area.split_evenly((rows, cols));
    // the legend names an obstacle only when a panel shows one
    let mut obstacle_shown = false;
    for (panel, s) in panels.iter().zip(&snaps) {
        obstacle_shown |= panel_at(panel, run, s)?;
    }
    legend(&strip, &entries(run, &snaps, obstacle_shown), true)
}

/// The legend: bodies, sensing discs and links, leader, obstacles.
fn entries(run: &Run, snaps: &[&Snapshot], obstacle_shown: bool) -> Vec<Entry> {
    let g = &run.geo;
    let mut entries = vec![(
        Mark::Body(colour(1)),
        format!("robot: body r_b = {:.2} m, heading", g.r_b),
    )];
    match g.r_s {
        Some(r_s) => {
            if snaps.iter().any(|s| s.robots.len() > MAX_DISCS) {
                entries.push((
                    Mark::Text,
                    format!("(sensing discs R_s = {r_s} m left out above {MAX_DISCS} robots)"),
                ));
            } else {
                entries.push((Mark::Halo(colour(1)), format!("sensing disc R_s = {r_s} m")));
            }
            entries.push((Mark::Line(LINK, 1), "link (distance < R_s)".into()));
        }
        None => entries.push((
            Mark::Text,
            "no scenario: no sensing discs, links nor obstacles".into(),
        )),
    }
    if run.leader.is_some() {
        entries.push((Mark::Triangle(BLACK), "virtual leader".into()));
    }
    if obstacle_shown {
        entries.push((Mark::Disc(OBSTACLE), "obstacle".into()));
    }
    entries
}

/// What one panel draws, in metres.
struct Scene<'a> {
    /// The robots with a finite state (a damaged log may hold NaN or
    /// infinite ones: those are left out).
    robots: Vec<&'a Pose>,
    /// Their positions.
    pts: Vec<P>,
    /// The part of the plane shown.
    view: Rect,
    px_per_m: f64,
    r_b: f64,
}

/// One snapshot; whether it shows (part of) an obstacle.
fn panel_at<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    run: &Run,
    s: &Snapshot,
) -> Result<bool, DrawError>
where
    DB::ErrorType: 'static,
{
    let last = (s.t - run.traj.t_last).abs() < 1e-9;
    let label = format!("t = {:.2} s{}", s.t, if last { " (end)" } else { "" });
    let area = panel.titled(&label, font(CAPTION))?;
    let robots: Vec<&Pose> = s
        .robots
        .iter()
        .filter(|r| r.x.is_finite() && r.y.is_finite() && r.theta.is_finite())
        .collect();
    let pts: Vec<P> = robots.iter().map(|r| (r.x, r.y)).collect();
    let leader = leader_at(run, s.t);
    let (pw, ph) = plot_pixels(&area);
    let view = frame(run, &pts, leader, s.t).equal_aspect(pw, ph);
    let c = xy_chart(
        &area,
        None,
        view.x0..view.x1,
        view.y0..view.y1,
        "x [m]",
        "y [m]",
    )?;
    let scene = Scene {
        robots,
        pts,
        view,
        px_per_m: f64::from(pw) / (view.x1 - view.x0),
        r_b: run.geo.r_b,
    };
    let plane = c.plotting_area();
    let obstacle_shown = obstacles(plane, run, &scene.view, s.t)?;
    if let Some(r_s) = run.geo.r_s {
        sensing(plane, &scene, r_s)?;
    }
    bodies(plane, &scene)?;
    leader_mark(plane, &scene, leader)?;
    Ok(obstacle_shown)
}

/// The region to show: the flock and the leader with a margin, and whole
/// every obstacle within sensing reach of them (where it is at t).
fn frame(run: &Run, pts: &[P], leader: Option<(f64, f64, f64)>, t: f64) -> Rect {
    let g = &run.geo;
    let r_b = g.r_b;
    let mut bbox =
        Rect::around(pts.iter().copied().chain(leader.map(|l| (l.0, l.1)))).unwrap_or(Rect {
            x0: -1.0,
            x1: 1.0,
            y0: -1.0,
            y1: 1.0,
        });
    let extent = (bbox.x1 - bbox.x0).max(bbox.y1 - bbox.y0);
    bbox = bbox.grow((0.12 * extent).max(3.0 * r_b).max(0.5));
    let reach = g.r_s.unwrap_or(2.0);
    for (c, r) in g.obstacles_at(t) {
        if bbox.distance(c) < r + reach {
            bbox = bbox.union(
                Rect {
                    x0: c.0 - r,
                    x1: c.0 + r,
                    y0: c.1 - r,
                    y1: c.1 + r,
                }
                .grow(2.0 * r_b),
            );
        }
    }
    bbox
}

/// The obstacles where they are at t, clipped to the view; whether any
/// shows.
fn obstacles<DB: DrawingBackend>(
    plane: &Plane<DB>,
    run: &Run,
    view: &Rect,
    t: f64,
) -> Result<bool, DrawError>
where
    DB::ErrorType: 'static,
{
    let mut shown = false;
    for (ctr, r) in run.geo.obstacles_at(t) {
        let poly = geom::clip_polygon(view, &geom::circle(ctr, r, 72));
        if poly.len() >= 3 {
            shown = true;
            plane.draw(&Polygon::new(poly, OBSTACLE.mix(0.85).filled()))?;
        }
    }
    Ok(shown)
}

/// The sensing discs (up to [`MAX_DISCS`] robots), then the links: the
/// pairs closer than R_s.
fn sensing<DB: DrawingBackend>(plane: &Plane<DB>, s: &Scene, r_s: f64) -> DrawResult
where
    DB::ErrorType: 'static,
{
    if s.pts.len() <= MAX_DISCS {
        for (r, &p) in s.robots.iter().zip(&s.pts) {
            let col = colour(r.id);
            let disc = geom::circle(p, r_s, 96);
            let fill = geom::clip_polygon(&s.view, &disc);
            if fill.len() >= 3 {
                plane.draw(&Polygon::new(fill, col.mix(0.025).filled()))?;
            }
            let mut ring = disc.clone();
            ring.push(disc[0]);
            for piece in geom::clip_polyline(&s.view, &ring) {
                plane.draw(&PathElement::new(piece, col.mix(0.35).stroke_width(1)))?;
            }
        }
    }
    let (pairs, _) = geom::close_pairs(&s.pts, r_s, 200_000);
    for (i, j) in pairs {
        if let Some((a, b)) = geom::clip_segment(&s.view, s.pts[i], s.pts[j]) {
            plane.draw(&PathElement::new(
                vec![a, b],
                LINK.mix(0.55).stroke_width(1),
            ))?;
        }
    }
    Ok(())
}

/// The robots: outlined bodies with a heading line (dots when too small
/// on screen), then their ids when few.
fn bodies<DB: DrawingBackend>(plane: &Plane<DB>, s: &Scene) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let r_b = s.r_b;
    let body_px = r_b * s.px_per_m;
    for (r, &p) in s.robots.iter().zip(&s.pts) {
        let col = colour(r.id);
        if body_px >= MIN_BODY_PX {
            let disc = geom::clip_polygon(&s.view, &geom::circle(p, r_b, 40));
            if disc.len() >= 3 {
                plane.draw(&Polygon::new(disc.clone(), col.filled()))?;
                let mut ring = disc.clone();
                ring.push(disc[0]);
                plane.draw(&PathElement::new(ring, BLACK.stroke_width(1)))?;
            }
            let (sn, cs) = r.theta.sin_cos();
            let tip = (p.0 + 2.0 * r_b * cs, p.1 + 2.0 * r_b * sn);
            if let Some((a, b)) = geom::clip_segment(&s.view, p, tip) {
                plane.draw(&PathElement::new(vec![a, b], BLACK.stroke_width(2)))?;
            }
        } else if s.view.contains(p) {
            plane.draw(&Circle::new(p, 2, col.filled()))?;
        }
    }
    if s.pts.len() <= MAX_IDS && body_px >= MIN_BODY_PX {
        for (r, &p) in s.robots.iter().zip(&s.pts) {
            let q = (p.0 + 1.1 * r_b, p.1 + 1.1 * r_b);
            if s.view.contains(q) {
                plane.draw(&Text::new(r.id.to_string(), q, font(13)))?;
            }
        }
    }
    Ok(())
}

/// The leader as a black arrowhead, when its heading is known.
fn leader_mark<DB: DrawingBackend>(
    plane: &Plane<DB>,
    s: &Scene,
    leader: Option<(f64, f64, f64)>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    if let Some((x, y, th)) = leader.filter(|l| l.2.is_finite()) {
        let size = (1.8 * s.r_b).max(9.0 / s.px_per_m);
        let tri = geom::clip_polygon(&s.view, &geom::arrowhead((x, y), th, size, 0.6 * size));
        if tri.len() >= 3 {
            plane.draw(&Polygon::new(tri, BLACK.filled()))?;
        }
    }
    Ok(())
}
