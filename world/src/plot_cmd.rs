//! `world plot`: the figures of a run's output folder, of a sweep folder,
//! or a comparison of sweep folders. Returns the exit code.

use std::path::{Path, PathBuf};
use world::exit;
use world::plot::sweep::{self, Selection, XScale};
use world::plot::SnapshotTime;

const AFTER_HELP: &str = "\
A sweep folder (one with rates.csv or sweep.json, written by `world sweep`):
  the success rates (0..1) against a swept numeric key, one line per criterion,
  one figure per combination of the other swept keys that vary, as SVG and PNG
  into <DIR>/figures/ (or --out): rates-vs-<x>[_<key>=<value>…]. With --series
  KEY: one line per value of KEY, one figure per criterion:
  <criterion>-vs-<x>-by-<KEY>[…].
  Criteria: completed, connectivity_kept, g0_kept, no_collision, consensus,
  leader_consensus, success (= all: every criterion at once), diverged.

Examples:
  world plot out/sweep-gamma
  world plot docs/study/ch6-step --x step --series reading.sampling --criteria all
  world plot --compare out/ch5-drop out/ch6-drop out/ch7-drop --x dropout --criterion all --out out/figs";

/// `world plot`'s command line.
#[derive(clap::Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct PlotArgs {
    /// A run's output folder (figures of the run), or a sweep folder (the
    /// success rates against a swept key).
    #[arg(required_unless_present = "compare", conflicts_with = "compare")]
    dir: Option<PathBuf>,
    /// Run folders: the run's scenario file (default: <dir>/scenario.toml if
    /// it exists).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Run folders: snapshot times [s], comma-separated; `end` is the last
    /// logged step (default 0,1,5,end).
    #[arg(long, value_delimiter = ',')]
    times: Option<Vec<SnapshotTime>>,
    /// Compare sweep folders: one line per folder along the same axis
    /// (--x), one figure per criterion (default: all), written into --out.
    #[arg(long, num_args = 1.., value_name = "DIR", requires = "out")]
    compare: Vec<PathBuf>,
    /// Sweeps: the swept key along x (default: the first numeric one with
    /// more than one value).
    #[arg(long, value_name = "KEY")]
    x: Option<String>,
    /// A sweep folder: one line per value of this swept key (and one figure
    /// per criterion) instead of one line per criterion.
    #[arg(long, value_name = "KEY", conflicts_with = "compare")]
    series: Option<String>,
    /// Sweeps: the criteria to draw, comma-separated (default: every one the
    /// folder has values for but `diverged`; with --compare: all).
    #[arg(
        long,
        visible_alias = "criterion",
        value_delimiter = ',',
        value_name = "NAMES"
    )]
    criteria: Vec<String>,
    /// Sweeps: only the combinations where a swept key has this value
    /// (repeat for more keys), e.g. --where reading.sampling=zoh.
    #[arg(long = "where", value_name = "KEY=VALUE", value_parser = sweep::parse_where)]
    filters: Vec<(String, String)>,
    /// Sweeps: the x axis's scale (auto: logarithmic when every x is
    /// positive and the largest is at least 10 times the smallest).
    #[arg(long, value_enum, default_value_t = XScale::Auto)]
    x_scale: XScale,
    /// Sweeps: the folder to write the figures into (default for one sweep
    /// folder: <dir>/figures/; needed with --compare).
    #[arg(long)]
    out: Option<PathBuf>,
}

impl PlotArgs {
    fn selection(&self) -> Selection {
        Selection {
            x: self.x.clone(),
            series: self.series.clone(),
            criteria: self.criteria.clone(),
            filters: self.filters.clone(),
            x_scale: self.x_scale,
        }
    }

    /// The sweep options given (refused on a run's folder).
    fn sweep_options(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        for (given, name) in [
            (self.x.is_some(), "--x"),
            (self.series.is_some(), "--series"),
            (!self.criteria.is_empty(), "--criteria"),
            (!self.filters.is_empty(), "--where"),
            (self.x_scale != XScale::Auto, "--x-scale"),
            (self.out.is_some(), "--out"),
        ] {
            if given {
                v.push(name);
            }
        }
        v
    }

    /// The run options given (refused on a sweep folder).
    fn run_options(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.scenario.is_some() {
            v.push("--scenario");
        }
        if self.times.is_some() {
            v.push("--times");
        }
        v
    }
}

/// `world plot`.
pub fn plot(a: PlotArgs) -> i32 {
    if !a.compare.is_empty() {
        if let Some(code) = refuse_options(&a.run_options(), "--compare") {
            return code;
        }
        let out = a.out.clone().unwrap_or_default();
        return report(sweep::plot_compare(&a.compare, &a.selection(), &out));
    }
    let Some(dir) = a.dir.clone() else {
        eprintln!("error: give a folder to plot, or --compare DIR…");
        return exit::BAD_INPUT;
    };
    if sweep::is_sweep_folder(&dir) {
        let what = format!("{} (a sweep folder)", dir.display());
        if let Some(code) = refuse_options(&a.run_options(), &what) {
            return code;
        }
        return report(sweep::plot_sweep(&dir, &a.selection(), a.out.as_deref()));
    }
    let what = format!("{} (not a sweep folder: no rates.csv)", dir.display());
    if let Some(code) = refuse_options(&a.sweep_options(), &what) {
        return code;
    }
    plot_run(
        &dir,
        a.scenario,
        a.times.unwrap_or_else(world::plot::default_times),
    )
}

/// Exit 2 when options are given that do not apply to `what`.
fn refuse_options(given: &[&str], what: &str) -> Option<i32> {
    if given.is_empty() {
        return None;
    }
    eprintln!(
        "error: {} do{} not apply to {what}",
        given.join(", "),
        if given.len() == 1 { "es" } else { "" }
    );
    Some(exit::BAD_INPUT)
}

fn report(r: Result<sweep::SweepPlotted, sweep::SweepPlotError>) -> i32 {
    match r {
        Ok(p) => {
            for f in &p.figures {
                println!("{}: {}", f.stem, f.title);
            }
            println!("wrote {} into {}", p.count(), p.out.display());
            exit::OK
        }
        Err(e) => {
            eprintln!("error: {e}");
            if e.is_bad_input() {
                exit::BAD_INPUT
            } else {
                exit::OTHER
            }
        }
    }
}

/// `world plot <run-dir>`: the figures of a run.
fn plot_run(dir: &Path, scenario: Option<PathBuf>, times: Vec<SnapshotTime>) -> i32 {
    let opts = world::plot::PlotOptions {
        scenario,
        times,
        ..Default::default()
    };
    match world::plot::plot_run_report(dir, &opts) {
        Ok(p) => {
            for n in &p.notes {
                eprintln!("warning: {n}");
            }
            println!("wrote {} into {}", p.count(), dir.join("figures").display());
            exit::OK
        }
        Err(e) => {
            eprintln!("error: {e}");
            exit::BAD_INPUT
        }
    }
}
