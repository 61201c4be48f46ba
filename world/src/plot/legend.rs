//! Legends drawn beside or below a figure's charts: a mark and a line of
//! text per entry.

use super::style::{colour, font, LEGEND};
use super::{DrawResult, Run};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Beyond this many robots the legend names no robot.
const LEGEND_ROBOTS: usize = 20;

/// How an entry of a legend is drawn.
#[derive(Clone, Copy)]
pub(super) enum Mark {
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

/// A legend entry: its mark and its text.
pub(super) type Entry = (Mark, String);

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
pub(super) fn legend<DB: DrawingBackend>(
    a: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    horizontal: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = font(LEGEND).pos(Pos::new(HPos::Left, VPos::Center));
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
pub(super) fn robot_entries(run: &Run, mark: impl Fn(RGBColor) -> Mark) -> Vec<Entry> {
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
