//! The figures: which ones a run has data for, their size, and the
//! drawing of each (one module per figure, on any plotters backend: SVG
//! and bitmap).

mod connectivity;
mod consensus;
mod distances;
mod latency;
mod snapshots;
mod trajectories;

use super::{DrawResult, Fig, Run};
use plotters::coord::Shift;
use plotters::prelude::*;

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
        Fig::Consensus => consensus::SIZE,
        Fig::Snapshots => snapshots::size(run),
        Fig::Trajectories => trajectories::SIZE,
        Fig::Connectivity => connectivity::SIZE,
        Fig::Distances => distances::size(run),
        Fig::Latency => latency::size(run),
    }
}

/// Draws `fig` on `root` (already filled white).
pub(crate) fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
    fig: Fig,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    match fig {
        Fig::Consensus => consensus::draw(root, run),
        Fig::Snapshots => snapshots::draw(root, run),
        Fig::Trajectories => trajectories::draw(root, run),
        Fig::Connectivity => connectivity::draw(root, run),
        Fig::Distances => distances::draw(root, run),
        Fig::Latency => latency::draw(root, run),
    }
}
