//! The drawing of each figure, on any plotters backend (SVG and bitmap).

use super::data::Series;
use super::font::FAMILY;
use super::geom::{self, Rect, P};
use super::{DrawResult, Fig, Run};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// Font sizes (pixels).
const TITLE: u32 = 26;
const CAPTION: u32 = 20;
const AXIS: u32 = 18;
const TICK: u32 = 15;
const LEGEND: u32 = 16;

/// Chart margins and label areas (pixels).
const MARGIN: u32 = 12;
const MARGIN_RIGHT: u32 = 28;
const X_LABELS: u32 = 48;
const Y_LABELS: u32 = 72;

/// Width of a legend column (pixels).
const SIDE: u32 = 280;

/// Beyond this many robots a snapshot has no sensing discs.
const MAX_DISCS: usize = 300;

/// Beyond this many robots the legend names no robot.
const LEGEND_ROBOTS: usize = 20;

const GREY: RGBColor = RGBColor(120, 120, 120);
const LINK: RGBColor = RGBColor(80, 80, 80);
const OBSTACLE: RGBColor = RGBColor(105, 105, 105);
const THRESHOLD: RGBColor = RGBColor(200, 30, 30);

/// Matplotlib's tab10, then plotters' 99-colour palette.
const TAB10: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of robot `id` (the same in every figure).
pub fn colour(id: u32) -> RGBColor {
    let i = id.saturating_sub(1) as usize;
    if i < TAB10.len() {
        TAB10[i]
    } else {
        let (r, g, b) = Palette99::pick(i).rgb();
        RGBColor(r, g, b)
    }
}

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size as f64).into_font()).color(&BLACK)
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The figures this run has data for.
pub(crate) fn list(run: &Run) -> Vec<Fig> {
    let mut v = vec![
        Fig::Consensus,
        Fig::Snapshots,
        Fig::Trajectories,
        Fig::Connectivity,
        Fig::Distances,
    ];
    if run.latency.is_some() {
        v.push(Fig::Latency);
    }
    v
}

/// The size of a figure in pixels.
pub(crate) fn size(run: &Run, fig: Fig) -> (u32, u32) {
    match fig {
        Fig::Consensus => (1300, 1350),
        Fig::Snapshots => {
            let (rows, cols) = grid(snapshots(run).len());
            (cols as u32 * 640, rows as u32 * 600 + 60 + 70)
        }
        Fig::Trajectories => (1300, 950),
        Fig::Connectivity => (1100, 850),
        Fig::Distances => {
            if has_clearance(run) {
                (1100, 850)
            } else {
                (1100, 480)
            }
        }
        Fig::Latency => {
            let n = latency_panels(run);
            let (rows, cols) = (n.div_ceil(2), n.min(2));
            (cols as u32 * 620, rows as u32 * 440 + 60)
        }
    }
}

pub(crate) fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
    fig: Fig,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    match fig {
        Fig::Consensus => consensus(root, run),
        Fig::Snapshots => snapshot_figure(root, run),
        Fig::Trajectories => trajectories(root, run),
        Fig::Connectivity => connectivity(root, run),
        Fig::Distances => distances(root, run),
        Fig::Latency => latency(root, run),
    }
}

// ---------------------------------------------------------------- helpers

/// A range holding every finite value, padded by `pad` of its length.
fn range(vals: impl IntoIterator<Item = f64>, pad: f64) -> Range<f64> {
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
fn time_range(run: &Run) -> Range<f64> {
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
fn pieces(t: &[f64], y: impl IntoIterator<Item = Option<f64>>) -> Vec<Vec<P>> {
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

fn finite_pieces(t: &[f64], y: &[f64]) -> Vec<Vec<P>> {
    pieces(t, y.iter().map(|&v| Some(v)))
}

/// Every `k`-th index so that about `max` remain, the last included.
fn thin_indices(n: usize, max: usize) -> Vec<usize> {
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
fn leader_path(run: &Run, l: &Series, f: impl Fn(&Series, usize) -> f64) -> Vec<P> {
    thin_indices(l.len(), run.max_points)
        .into_iter()
        .map(|i| (l.t[i], f(l, i)))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect()
}

/// The snapshots to draw: one per distinct step.
fn snapshots(run: &Run) -> Vec<&super::Snapshot> {
    let mut v: Vec<&super::Snapshot> = Vec::new();
    for s in &run.traj.snapshots {
        if !v.iter().any(|o| o.t == s.t) {
            v.push(s);
        }
    }
    v
}

/// Rows and columns of a grid of `n` panels.
fn grid(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let cols = match n {
        1 => 1,
        2 | 4 => 2,
        _ => 3,
    };
    (n.div_ceil(cols), cols)
}

fn has_clearance(run: &Run) -> bool {
    run.metrics
        .min_clearance
        .iter()
        .any(|c| c.is_some_and(f64::is_finite))
}

fn latency_panels(run: &Run) -> usize {
    run.latency.as_ref().map_or(1, |l| {
        (l.columns.len() + usize::from(l.round_trip.is_some())).max(1)
    })
}

/// The plotting area (pixels) of a chart built by [`xy_chart`] on `area`
/// without caption.
fn plot_pixels<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> (u32, u32) {
    let (w, h) = area.dim_in_pixel();
    (
        w.saturating_sub(MARGIN + MARGIN_RIGHT + Y_LABELS).max(1),
        h.saturating_sub(2 * MARGIN + X_LABELS).max(1),
    )
}

/// A tick label: the value with at most 6 decimals, trailing zeros cut
/// (`20`, `2.5`, `0.05`).
fn tick(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A chart with its mesh and axis labels.
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
    x: Range<f64>,
    y: Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, DB>, Box<dyn std::error::Error + Send + Sync>>
where
    DB::ErrorType: 'static,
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
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(242, 242, 242))
        .max_light_lines(2)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()?;
    Ok(c)
}

/// How an entry of a legend is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor, u32),
    Dotted(RGBColor),
    Disc(RGBColor),
    Ring(RGBColor),
    /// A robot body: disc with a heading line.
    Body(RGBColor),
    /// A filled triangle (the leader).
    Triangle(RGBColor),
    /// A faint disc with an outline (the sensing disc).
    Halo(RGBColor),
    /// Nothing: a line of text only.
    Text,
}

/// Draws a mark 34 pixels wide centred vertically at `y`, starting at `x`.
fn draw_mark<DB: DrawingBackend>(a: &DrawingArea<DB, Shift>, m: Mark, x: i32, y: i32) -> DrawResult
where
    DB::ErrorType: 'static,
{
    match m {
        Mark::Line(c, w) => a.draw(&PathElement::new(
            vec![(x, y), (x + 34, y)],
            c.stroke_width(w),
        ))?,
        Mark::Dashed(c, w) => {
            for k in 0..3 {
                a.draw(&PathElement::new(
                    vec![(x + k * 13, y), (x + k * 13 + 8, y)],
                    c.stroke_width(w),
                ))?;
            }
        }
        Mark::Dotted(c) => {
            for k in 0..5 {
                a.draw(&Circle::new((x + 2 + k * 7, y), 2, c.filled()))?;
            }
        }
        Mark::Disc(c) => a.draw(&Circle::new((x + 17, y), 7, c.filled()))?,
        Mark::Ring(c) => a.draw(&Circle::new((x + 17, y), 5, c.stroke_width(2)))?,
        Mark::Body(c) => {
            a.draw(&Circle::new((x + 14, y), 7, c.filled()))?;
            a.draw(&Circle::new((x + 14, y), 7, BLACK.stroke_width(1)))?;
            a.draw(&PathElement::new(
                vec![(x + 14, y), (x + 30, y)],
                BLACK.stroke_width(2),
            ))?;
        }
        Mark::Triangle(c) => a.draw(&Polygon::new(
            vec![(x + 30, y), (x + 8, y - 8), (x + 8, y + 8)],
            c.filled(),
        ))?,
        Mark::Halo(c) => {
            a.draw(&Circle::new((x + 17, y), 10, c.mix(0.08).filled()))?;
            a.draw(&Circle::new((x + 17, y), 10, c.mix(0.5).stroke_width(1)))?;
        }
        Mark::Text => {}
    }
    Ok(())
}

/// A legend: one entry per line (`horizontal`: side by side, wrapping).
fn legend<DB: DrawingBackend>(
    a: &DrawingArea<DB, Shift>,
    entries: &[(Mark, String)],
    horizontal: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = font(LEGEND).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    let (w, _) = a.dim_in_pixel();
    let (mut x, mut y) = (14i32, if horizontal { 22 } else { 70 });
    for (m, text) in entries {
        let tw = a.estimate_text_size(text, &style)?.0 as i32;
        let with_mark = !matches!(m, Mark::Text);
        let width = if with_mark { 44 + tw } else { tw };
        if horizontal && x > 14 && x + width > w as i32 - 10 {
            x = 14;
            y += 26;
        }
        draw_mark(a, *m, x, y)?;
        let tx = if with_mark { x + 44 } else { x };
        a.draw_text(text, &style, (tx, y))?;
        if horizontal {
            x += width + 30;
        } else {
            y += 26;
        }
    }
    Ok(())
}

/// Legend entries for the robots drawn.
fn robot_entries(run: &Run, mark: impl Fn(RGBColor) -> Mark) -> Vec<(Mark, String)> {
    let drawn = run.traj.robots.len();
    let mut e = Vec::new();
    if drawn <= LEGEND_ROBOTS {
        for (id, _) in &run.traj.robots {
            e.push((mark(colour(*id)), format!("robot {id}")));
        }
    } else {
        e.push((mark(colour(1)), "robots (a colour each)".to_string()));
    }
    if drawn < run.traj.n_robots {
        e.push((
            Mark::Text,
            format!("{drawn} of {} robots drawn", run.traj.n_robots),
        ));
    }
    e
}

/// Draws the figure's title; returns the area below it.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    // the glyphs reach above the text's layout box: keep them off the edge
    Ok(root.margin(8, 0, 0, 0).titled(title, font(TITLE))?)
}

fn title_of(run: &Run, what: &str) -> String {
    let diverged = run
        .summary
        .get("diverged")
        .and_then(|d| d.get("t"))
        .and_then(|t| t.as_f64())
        .map_or(String::new(), |t| format!(" (DIVERGED at t = {t:.2} s)"));
    format!("{what} — {}{diverged}", run.geo.name)
}

// ---------------------------------------------------------------- consensus

fn consensus<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let n = run.traj.n_robots;
    let title = title_of(
        run,
        &format!(
            "Consensus: speed, yaw rate and heading of {n} robot{}{}",
            if n == 1 { "" } else { "s" },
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
    type Get = fn(&Series) -> &[f64];
    let quantities: [(&str, &str, Get); 3] = [
        ("speed v_i(t)", "v [m/s]", |s| &s.v),
        ("yaw rate ω_i(t)", "ω [rad/s]", |s| &s.omega),
        ("heading θ_i(t)", "θ [rad]", |s| &s.theta),
    ];
    let tr = time_range(run);
    let width = if run.traj.robots.len() <= 12 { 2 } else { 1 };
    let t_flock = run.summary_f64("consensus_time");
    let t_leader = run.summary_f64("leader_consensus_time");
    for (panel, (caption, y_desc, get)) in panels.iter().zip(quantities) {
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
            Some(caption),
            tr.clone(),
            yr.clone(),
            "t [s]",
            y_desc,
        )?;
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
        for (t, colr) in [(t_flock, GREY), (t_leader, BLACK)] {
            if let Some(t) = t.filter(|t| tr.contains(t)) {
                c.draw_series(DashedLineSeries::new(
                    vec![(t, yr.start), (t, yr.end)],
                    5,
                    5,
                    colr.stroke_width(1),
                ))?;
            }
        }
    }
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
    legend(&side, &entries, false)
}

// ---------------------------------------------------------------- snapshots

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

fn snapshot_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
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
        obstacle_shown |= snapshot_panel(panel, run, s)?;
    }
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
    legend(&strip, &entries, true)
}

/// One snapshot; whether it shows (part of) an obstacle.
fn snapshot_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    run: &Run,
    s: &super::Snapshot,
) -> Result<bool, Box<dyn std::error::Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    let g = &run.geo;
    let r_b = g.r_b;
    let last = (s.t - run.traj.t_last).abs() < 1e-9;
    let label = format!("t = {:.2} s{}", s.t, if last { " (end)" } else { "" });
    let area = panel.titled(&label, font(CAPTION))?;
    // a damaged log may hold NaN or infinite states: those robots are left out
    let robots: Vec<&super::Pose> = s
        .robots
        .iter()
        .filter(|r| r.x.is_finite() && r.y.is_finite() && r.theta.is_finite())
        .collect();
    let pts: Vec<P> = robots.iter().map(|r| (r.x, r.y)).collect();
    let leader = leader_at(run, s.t);
    let mut bbox =
        Rect::around(pts.iter().copied().chain(leader.map(|l| (l.0, l.1)))).unwrap_or(Rect {
            x0: -1.0,
            x1: 1.0,
            y0: -1.0,
            y1: 1.0,
        });
    let extent = (bbox.x1 - bbox.x0).max(bbox.y1 - bbox.y0);
    bbox = bbox.grow((0.12 * extent).max(3.0 * r_b).max(0.5));
    // obstacles within sensing reach of the flock are shown whole
    let reach = g.r_s.unwrap_or(2.0);
    for &(c, r) in &g.obstacles {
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
    let (pw, ph) = plot_pixels(&area);
    let view = bbox.equal_aspect(pw, ph);
    let c = xy_chart(
        &area,
        None,
        view.x0..view.x1,
        view.y0..view.y1,
        "x [m]",
        "y [m]",
    )?;
    let px_per_m = f64::from(pw) / (view.x1 - view.x0);
    let n = pts.len();

    let mut obstacle_shown = false;
    for &(ctr, r) in &g.obstacles {
        let poly = geom::clip_polygon(&view, &geom::circle(ctr, r, 72));
        if poly.len() >= 3 {
            obstacle_shown = true;
            c.plotting_area()
                .draw(&Polygon::new(poly, OBSTACLE.mix(0.85).filled()))?;
        }
    }
    if let Some(r_s) = g.r_s {
        if n <= MAX_DISCS {
            for (r, &p) in robots.iter().zip(&pts) {
                let col = colour(r.id);
                let disc = geom::circle(p, r_s, 96);
                let fill = geom::clip_polygon(&view, &disc);
                if fill.len() >= 3 {
                    c.plotting_area()
                        .draw(&Polygon::new(fill, col.mix(0.025).filled()))?;
                }
                let mut ring = disc.clone();
                ring.push(disc[0]);
                for piece in geom::clip_polyline(&view, &ring) {
                    c.plotting_area()
                        .draw(&PathElement::new(piece, col.mix(0.35).stroke_width(1)))?;
                }
            }
        }
        let (pairs, _) = geom::close_pairs(&pts, r_s, 200_000);
        for (i, j) in pairs {
            if let Some((a, b)) = geom::clip_segment(&view, pts[i], pts[j]) {
                c.plotting_area().draw(&PathElement::new(
                    vec![a, b],
                    LINK.mix(0.55).stroke_width(1),
                ))?;
            }
        }
    }
    let body_px = r_b * px_per_m;
    for (r, &p) in robots.iter().zip(&pts) {
        let col = colour(r.id);
        if body_px >= 2.5 {
            let disc = geom::clip_polygon(&view, &geom::circle(p, r_b, 40));
            if disc.len() >= 3 {
                c.plotting_area()
                    .draw(&Polygon::new(disc.clone(), col.filled()))?;
                let mut ring = disc.clone();
                ring.push(disc[0]);
                c.plotting_area()
                    .draw(&PathElement::new(ring, BLACK.stroke_width(1)))?;
            }
            let (sn, cs) = r.theta.sin_cos();
            let tip = (p.0 + 2.0 * r_b * cs, p.1 + 2.0 * r_b * sn);
            if let Some((a, b)) = geom::clip_segment(&view, p, tip) {
                c.plotting_area()
                    .draw(&PathElement::new(vec![a, b], BLACK.stroke_width(2)))?;
            }
        } else if view.contains(p) {
            c.plotting_area().draw(&Circle::new(p, 2, col.filled()))?;
        }
    }
    if n <= 30 && body_px >= 2.5 {
        for (r, &p) in robots.iter().zip(&pts) {
            let q = (p.0 + 1.1 * r_b, p.1 + 1.1 * r_b);
            if view.contains(q) {
                c.plotting_area()
                    .draw(&Text::new(r.id.to_string(), q, font(13)))?;
            }
        }
    }
    if let Some((x, y, th)) = leader.filter(|l| l.2.is_finite()) {
        let size = (1.8 * r_b).max(9.0 / px_per_m);
        let tri = geom::clip_polygon(&view, &geom::arrowhead((x, y), th, size, 0.6 * size));
        if tri.len() >= 3 {
            c.plotting_area().draw(&Polygon::new(tri, BLACK.filled()))?;
        }
    }
    Ok(obstacle_shown)
}

// ---------------------------------------------------------------- trajectories

fn trajectories<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let g = &run.geo;
    let n = run.traj.n_robots;
    let title = title_of(
        run,
        &format!(
            "Trajectories of {n} robot{} from t = {:.2} s to {:.2} s",
            if n == 1 { "" } else { "s" },
            run.traj.t_first,
            run.traj.t_last
        ),
    );
    let body = titled(root, &title)?;
    let (w, _) = body.dim_in_pixel();
    let (plot, side) = body.split_horizontally(w.saturating_sub(SIDE));
    let leader_pts: Vec<P> = run
        .leader
        .as_ref()
        .map(|l| {
            thin_indices(l.len(), run.max_points)
                .into_iter()
                .map(|i| (l.x[i], l.y[i]))
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect()
        })
        .unwrap_or_default();
    let all = run
        .traj
        .robots
        .iter()
        .flat_map(|(_, s)| s.x.iter().copied().zip(s.y.iter().copied()))
        .chain(leader_pts.iter().copied())
        .chain(
            g.obstacles
                .iter()
                .flat_map(|&(c, r)| [(c.0 - r, c.1 - r), (c.0 + r, c.1 + r)]),
        );
    let bbox = Rect::around(all).unwrap_or(Rect {
        x0: -1.0,
        x1: 1.0,
        y0: -1.0,
        y1: 1.0,
    });
    let extent = (bbox.x1 - bbox.x0).max(bbox.y1 - bbox.y0);
    let bbox = bbox.grow((0.04 * extent).max(0.5));
    let (pw, ph) = plot_pixels(&plot);
    let view = bbox.equal_aspect(pw, ph);
    let mut c = xy_chart(
        &plot,
        None,
        view.x0..view.x1,
        view.y0..view.y1,
        "x [m]",
        "y [m]",
    )?;
    let px_per_m = f64::from(pw) / (view.x1 - view.x0);

    for &(ctr, r) in &g.obstacles {
        c.plotting_area().draw(&Polygon::new(
            geom::circle(ctr, r, 72),
            OBSTACLE.mix(0.85).filled(),
        ))?;
    }
    let width = if run.traj.robots.len() <= 12 { 2 } else { 1 };
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        let xy = pieces(&s.x, s.y.iter().map(|&y| Some(y)));
        for p in xy {
            c.draw_series(LineSeries::new(p, col.stroke_width(width)))?;
        }
    }
    if !leader_pts.is_empty() {
        c.draw_series(DottedLineSeries::new(leader_pts.clone(), 0, 7, |p| {
            Circle::new(p, 1.6, BLACK.filled())
        }))?;
    }
    // starts, then ends on top
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        if let Some(i) = (0..s.len()).find(|&i| s.x[i].is_finite() && s.y[i].is_finite()) {
            c.plotting_area()
                .draw(&Circle::new((s.x[i], s.y[i]), 5, col.stroke_width(2)))?;
        }
    }
    let tick = 16.0 / px_per_m;
    for (id, s) in &run.traj.robots {
        let col = colour(*id);
        let Some(i) = (0..s.len())
            .rev()
            .find(|&i| s.x[i].is_finite() && s.y[i].is_finite())
        else {
            continue;
        };
        let p = (s.x[i], s.y[i]);
        if s.theta[i].is_finite() {
            let (sn, cs) = s.theta[i].sin_cos();
            c.plotting_area().draw(&PathElement::new(
                vec![p, (p.0 + tick * cs, p.1 + tick * sn)],
                BLACK.stroke_width(2),
            ))?;
        }
        c.plotting_area().draw(&Circle::new(p, 5, col.filled()))?;
        c.plotting_area()
            .draw(&Circle::new(p, 5, BLACK.stroke_width(1)))?;
    }
    if let Some(l) = &run.leader {
        if let Some(i) = (0..l.len())
            .rev()
            .find(|&i| l.x[i].is_finite() && l.y[i].is_finite())
        {
            let size = 11.0 / px_per_m;
            c.plotting_area().draw(&Polygon::new(
                geom::arrowhead((l.x[i], l.y[i]), l.theta[i], size, 0.6 * size),
                BLACK.filled(),
            ))?;
        }
    }
    let mut entries = robot_entries(run, |c| Mark::Line(c, 2));
    entries.push((Mark::Ring(GREY), "start".into()));
    entries.push((Mark::Body(GREY), "end, with heading".into()));
    if run.leader.is_some() {
        entries.push((Mark::Dotted(BLACK), "virtual leader".into()));
        entries.push((Mark::Triangle(BLACK), "leader at the end".into()));
    }
    if !g.obstacles.is_empty() {
        entries.push((Mark::Disc(OBSTACLE), "obstacle".into()));
    }
    legend(&side, &entries, false)
}

// ---------------------------------------------------------------- connectivity

fn connectivity<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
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

// ---------------------------------------------------------------- distances

/// A distance over time against its collision threshold, with its minimum
/// marked.
#[allow(clippy::too_many_arguments)]
fn distance_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tr: Range<f64>,
    t: &[f64],
    d: &[Option<f64>],
    caption: &str,
    y_desc: &str,
    label: &str,
    threshold: f64,
    threshold_label: &str,
    colr: RGBColor,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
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
        .fold(threshold, f64::max);
    // the axis shows the approach to the threshold: far values are cut
    let near = (5.0 * threshold).max(3.0 * min.map_or(0.0, |m| m.1));
    let cut = max > near;
    let top = if cut { near } else { max };
    // headroom for the legend
    let hi = top * 1.35 + 1e-3;
    let mut cap = match min {
        Some((tm, v)) => format!("{caption}; min {v:.3} m at t = {tm:.2} s"),
        None => format!("{caption}; no value logged"),
    };
    if cut {
        cap.push_str(&format!(" (max {max:.1} m, off the axis)"));
    }
    let mut c = xy_chart(area, Some(&cap), tr.clone(), 0.0..hi, "t [s]", y_desc)?;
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
                s.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colr.stroke_width(2))
                });
                first = false;
            }
        }
    }
    c.draw_series(DashedLineSeries::new(
        vec![(tr.start, threshold), (tr.end, threshold)],
        10,
        6,
        THRESHOLD.stroke_width(2),
    ))?
    .label(threshold_label)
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

fn distances<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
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
    distance_panel(
        &panels[0],
        tr.clone(),
        &m.t,
        &m.min_distance,
        "minimum distance between two robots",
        "distance [m]",
        "min_ij ‖p_i − p_j‖",
        2.0 * r_b,
        &format!("collision: 2 r_b = {:.2} m", 2.0 * r_b),
        TAB10[0],
    )?;
    if clearance {
        distance_panel(
            &panels[1],
            tr,
            &m.t,
            &m.min_clearance,
            "minimum clearance to an obstacle surface",
            "clearance [m]",
            "min ‖p_i − o_k‖ − ρ_k",
            r_b,
            &format!("collision: r_b = {r_b:.2} m"),
            TAB10[1],
        )?;
    }
    Ok(())
}

// ---------------------------------------------------------------- latency

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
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
    const BINS: usize = 40;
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
    let mut counts = [0u64; BINS];
    for &v in sorted {
        let b = if v > lo {
            ((v / lo).ln() / ratio.ln()) as usize
        } else {
            0
        };
        counts[b.min(BINS - 1)] += 1;
    }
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
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(242, 242, 242))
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

fn latency<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let Some(l) = &run.latency else {
        return Ok(());
    };
    let body = titled(root, &title_of(run, "Latency"))?;
    let n = latency_panels(run);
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
            &panels[k],
            Some(&format!("{short} per {step_name}")),
            xr,
            yr,
            step_name,
            &format!("{short} [µs]"),
        )?;
        c.draw_series(LineSeries::new(shown, TAB10[3].stroke_width(1)))?;
    }
    Ok(())
}
