//! The figures of a sweep (`world plot <sweep-folder>`, `world plot
//! --compare`): the success rates of `rates.csv` against a swept numeric
//! key, as SVG and PNG.
//!
//! - One folder: x is one numeric axis (`--x KEY`, default the first
//!   numeric axis with more than one value), y the success rate 0..1, one
//!   line per criterion (`--criteria`), and one figure per combination of
//!   the other axes that vary (`rates-vs-<x>_<axis>=<value>…`). With
//!   `--series KEY`, one line per value of that axis instead, and one
//!   figure per criterion (`<criterion>-vs-<x>-by-<series>…`).
//! - Several folders (`--compare`): one line per folder along the same
//!   axis, one figure per criterion (`compare-<criterion>-vs-<x>`); every
//!   other axis of a folder must have one value (fix it with `--where`).
//!
//! The numbers drawn are [`select::figures`] / [`select::compare`]'s
//! (the rates of `rates.csv`, as written by `world sweep`), so what a
//! figure shows can be checked without its pixels.

mod draw;
pub mod select;
pub mod table;

pub use select::{
    compare, criterion, figures, Criterion, Line, RateFigure, Selection, XScale, CRITERIA,
};
pub use table::{is_sweep_folder, read, AxisColumn, RateRow, RateTable};

use super::{font, render_files, PlotError};
use std::path::{Path, PathBuf};

/// Why the figures of a sweep could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SweepPlotError {
    #[error("{}: no such folder", .0.display())]
    NotAFolder(PathBuf),
    #[error("{}: no such file (a sweep folder holds the rates.csv that `world sweep` writes)", .0.display())]
    Missing(PathBuf),
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Damaged { path: PathBuf, message: String },
    #[error("{}: no combination in it, nothing to plot (did the sweep run?)", .0.display())]
    Empty(PathBuf),
    #[error(
        "{}: no numeric axis with more than one value to plot against (axes: {axes}); \
         sweep a number with `world sweep … --set KEY=V1,V2,…`",
        dir.display()
    )]
    NoNumericAxis { dir: PathBuf, axes: String },
    #[error("{option} {key}: not an axis of {} (its axes: {axes})", dir.display())]
    UnknownAxis {
        option: &'static str,
        key: String,
        dir: PathBuf,
        axes: String,
    },
    #[error(
        "--x {key}: its values ({values}) are not all numbers; choose a numeric axis, \
         or draw one line per value with `--series {key}`"
    )]
    NotNumeric { key: String, values: String },
    #[error("--where {key}={value}: {key} has no value `{value}` (its values: {values})")]
    UnknownValue {
        key: String,
        value: String,
        values: String,
    },
    #[error("unknown criterion `{0}`: give one or more of {1}")]
    UnknownCriterion(String, String),
    #[error(
        "criterion {criterion}: no values in {} (leader_consensus needs a scenario with a leader)",
        path.display()
    )]
    NoValues {
        criterion: &'static str,
        path: PathBuf,
    },
    #[error(
        "{}: axis {key} has several values ({values}); a comparison needs one: \
         add `--where {key}=VALUE`",
        dir.display()
    )]
    Varies {
        dir: PathBuf,
        key: String,
        values: String,
    },
    #[error("{0}")]
    Option(String),
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl SweepPlotError {
    /// Bad input (exit 2): everything but a failed read, drawing or write.
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            SweepPlotError::Io { .. }
                | SweepPlotError::Plot(
                    PlotError::Draw { .. } | PlotError::Write { .. } | PlotError::Font(_)
                )
        )
    }
}

/// What was drawn: the files (each figure as SVG and PNG) and the folder.
#[derive(Debug, Clone)]
pub struct SweepPlotted {
    pub out: PathBuf,
    pub figures: Vec<RateFigure>,
    pub files: Vec<PathBuf>,
}

impl SweepPlotted {
    /// `2 figures (4 files, SVG and PNG)`.
    pub fn count(&self) -> String {
        let n = self.figures.len();
        format!(
            "{n} figure{} ({} files, SVG and PNG)",
            if n == 1 { "" } else { "s" },
            self.files.len()
        )
    }
}

/// Draws the rates of the sweep folder `dir` into `out` (default
/// `<dir>/figures/`).
pub fn plot_sweep(
    dir: &Path,
    sel: &Selection,
    out: Option<&Path>,
) -> Result<SweepPlotted, SweepPlotError> {
    let t = read(dir)?;
    let figs = figures(&t, sel)?;
    let out = out.map_or_else(|| dir.join("figures"), Path::to_path_buf);
    write(out, figs)
}

/// Draws the rates of several sweep folders along one axis into `out`.
pub fn plot_compare(
    dirs: &[PathBuf],
    sel: &Selection,
    out: &Path,
) -> Result<SweepPlotted, SweepPlotError> {
    let tables = dirs
        .iter()
        .map(|d| read(d))
        .collect::<Result<Vec<_>, _>>()?;
    let figs = compare(&tables, sel)?;
    write(out.to_path_buf(), figs)
}

fn write(out: PathBuf, figures: Vec<RateFigure>) -> Result<SweepPlotted, SweepPlotError> {
    font::register().map_err(PlotError::Font)?;
    std::fs::create_dir_all(&out).map_err(|source| PlotError::Write {
        path: out.clone(),
        source,
    })?;
    let mut files = Vec::new();
    for f in &figures {
        files.extend(render_files(&out, &f.stem, f)?);
    }
    Ok(SweepPlotted {
        out,
        figures,
        files,
    })
}

/// Parses `--where key=value`.
pub fn parse_where(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
            Ok((k.trim().to_string(), v.trim().to_string()))
        }
        _ => Err(format!(
            "`{s}` is not KEY=VALUE (e.g. reading.sampling=zoh)"
        )),
    }
}
