//! The figures of a run (`world plot`): from a run's output folder, SVG and
//! PNG files in `<dir>/figures/`:
//!
//! | file | what |
//! |---|---|
//! | `consensus` | v_i(t), ω_i(t), θ_i(t) of every robot and of the leader (thesis Fig. 5-2, 6-1, 7-3) |
//! | `snapshots` | the flock at chosen times: bodies with their heading, sensing discs, links, leader, obstacles |
//! | `trajectories` | every robot's path, start and end marked; the leader's path dotted; obstacles |
//! | `connectivity` | relative connectivity C(t) and cohesive radius R(t) |
//! | `distances` | minimum pair distance and obstacle clearance against the collision thresholds 2 r_b and r_b |
//! | `latency` | latency histograms and the round trip per step (only when the run wrote `latency.csv`, or the `steps.csv` of a multi-process run) |
//!
//! Sensing radius, body radius and obstacles are not in the output folder:
//! they come from the scenario, [`PlotOptions::scenario`] or else the
//! folder's `scenario.toml` when it has one. Without a scenario the
//! snapshots have no sensing discs, links nor obstacles and r_b = 0.2 m.
//! The links drawn are the pairs closer than R_s at that time (the run's
//! links have a hysteresis Δ, so a few pairs between R_s − Δ and R_s may be
//! drawn that were not linked).
//!
//! Text is drawn with a font embedded in the library ([`font`]), so PNGs
//! need no system font.

mod chart;
mod data;
mod figures;
pub mod font;
pub mod geom;
mod legend;
mod style;
pub mod sweep;

pub use data::{Latency, Metrics, Pose, Series, Snapshot, Trajectory};

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A snapshot time: seconds from the start, or the last logged step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SnapshotTime {
    At(f64),
    End,
}

impl std::str::FromStr for SnapshotTime {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        match s {
            "end" | "last" => Ok(SnapshotTime::End),
            "start" => Ok(SnapshotTime::At(0.0)),
            _ => {
                let v: f64 = s.trim_end_matches('s').trim().parse().map_err(|_| {
                    format!("`{s}` is not a time: give seconds (e.g. 1.5) or `end`")
                })?;
                if v.is_finite() && v >= 0.0 {
                    Ok(SnapshotTime::At(v))
                } else {
                    Err(format!("`{s}`: a time must be finite and not negative"))
                }
            }
        }
    }
}

impl std::fmt::Display for SnapshotTime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SnapshotTime::At(t) => write!(f, "{t}"),
            SnapshotTime::End => write!(f, "end"),
        }
    }
}

/// Parses a comma-separated list of times such as `0,1,5,end`.
pub fn parse_times(s: &str) -> Result<Vec<SnapshotTime>, String> {
    let v: Vec<SnapshotTime> = s
        .split(',')
        .filter(|p| !p.trim().is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    if v.is_empty() {
        return Err("no snapshot time given".into());
    }
    Ok(v)
}

/// The default snapshot times: the start, 1 s, 5 s and the end.
pub fn default_times() -> Vec<SnapshotTime> {
    vec![
        SnapshotTime::At(0.0),
        SnapshotTime::At(1.0),
        SnapshotTime::At(5.0),
        SnapshotTime::End,
    ]
}

/// What to draw.
#[derive(Debug, Clone)]
pub struct PlotOptions {
    /// The run's scenario file (sensing radius, body radius, obstacles);
    /// `None`: `<dir>/scenario.toml` if it exists, else none.
    pub scenario: Option<PathBuf>,
    /// The times of the snapshots (the nearest logged step is drawn).
    pub times: Vec<SnapshotTime>,
    /// At most this many robots are drawn as curves (consensus,
    /// trajectories); beyond it, that many with evenly spaced ids.
    pub max_robots: usize,
    /// At most about this many points per curve (long runs are thinned).
    pub max_points: usize,
    /// When `trajectory.csv` is missing but `trajectory.bin` exists, export
    /// it first (as `world export` does); otherwise that is an error.
    pub export_bin: bool,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            scenario: None,
            times: default_times(),
            max_robots: 100,
            max_points: 4000,
            export_bin: true,
        }
    }
}

/// Why the figures could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{}: no such file{hint}", path.display())]
    Missing { path: PathBuf, hint: String },
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Damaged { path: PathBuf, message: String },
    #[error("{} is not a run's output folder", path.display())]
    NotAFolder { path: PathBuf },
    #[error(transparent)]
    Scenario(#[from] flock::scenario::ScenarioError),
    #[error("cannot export {} to trajectory.csv: {message}", path.display())]
    Export { path: PathBuf, message: String },
    #[error("cannot draw {}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Font(String),
}

/// What the figures know of the scenario.
#[derive(Debug, Clone)]
pub(crate) struct Geometry {
    /// Scenario name (from the scenario, else the summary, else the folder).
    pub name: String,
    /// Sensing radius R_s \[m\], when the scenario is known.
    pub r_s: Option<f64>,
    /// Body radius r_b \[m\].
    pub r_b: f64,
    /// The scenario's obstacles with their paths (moving ones move).
    pub obstacles: Vec<flock::beta::Obstacle>,
}

impl Geometry {
    /// The obstacles (centre, radius) where they are at time t.
    pub fn obstacles_at(&self, t: f64) -> Vec<((f64, f64), f64)> {
        self.obstacles
            .iter()
            .map(|o| {
                let d = o.at(t);
                ((d.centre[0], d.centre[1]), d.radius)
            })
            .collect()
    }
}

/// Everything a figure may draw.
pub(crate) struct Run {
    pub traj: Trajectory,
    pub leader: Option<Series>,
    pub metrics: Metrics,
    pub summary: serde_json::Map<String, serde_json::Value>,
    pub latency: Option<Latency>,
    pub geo: Geometry,
    /// At most about this many points per curve.
    pub max_points: usize,
}

impl Run {
    pub fn summary_f64(&self, key: &str) -> Option<f64> {
        self.summary.get(key).and_then(|v| v.as_f64())
    }
}

/// Body radius when no scenario is known: L = 0.2 m of the thesis's robot.
pub const DEFAULT_BODY_RADIUS: f64 = 0.2;

/// Reads the run in `dir` and writes its figures into `<dir>/figures/`
/// (each as `.svg` and `.png`); returns the files written.
pub fn plot_run(dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    plot_run_report(dir, opts).map(|p| p.files)
}

/// What [`plot_run_report`] drew.
#[derive(Debug, Clone)]
pub struct Plotted {
    /// Every file written (each figure as SVG and PNG).
    pub files: Vec<PathBuf>,
    /// The figures drawn (file stems).
    pub figures: Vec<&'static str>,
    /// What the user should know: a snapshot time outside the log, drawn
    /// at its nearest logged step.
    pub notes: Vec<String>,
}

impl Plotted {
    /// `6 figures (12 files, SVG and PNG)`.
    pub fn count(&self) -> String {
        format!(
            "{} figure{} ({} files, SVG and PNG)",
            self.figures.len(),
            if self.figures.len() == 1 { "" } else { "s" },
            self.files.len()
        )
    }
}

/// [`plot_run`], saying which figures it drew and what it had to adjust.
pub fn plot_run_report(dir: &Path, opts: &PlotOptions) -> Result<Plotted, PlotError> {
    if !dir.is_dir() {
        return Err(PlotError::NotAFolder {
            path: dir.to_owned(),
        });
    }
    font::register().map_err(PlotError::Font)?;
    let run = load(dir, opts)?;
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).map_err(|source| PlotError::Write {
        path: out.clone(),
        source,
    })?;
    let mut written = Vec::new();
    let mut drawn = Vec::new();
    for fig in figures::list(&run) {
        written.extend(render(&out, &run, fig)?);
        drawn.push(fig.stem());
    }
    let mut notes = Vec::new();
    for (asked, snap) in opts.times.iter().zip(&run.traj.snapshots) {
        if let SnapshotTime::At(t) = asked {
            // further than half a logged interval from what was drawn
            let tol = if run.traj.steps > 1 {
                0.5 * (run.traj.t_last - run.traj.t_first) / (run.traj.steps - 1) as f64
            } else {
                0.0
            } + 1e-9;
            if (snap.t - t).abs() > tol {
                notes.push(format!(
                    "snapshot time {t} s is outside the log ({} to {} s): drew t = {} s instead",
                    run.traj.t_first, run.traj.t_last, snap.t
                ));
            }
        }
    }
    Ok(Plotted {
        files: written,
        figures: drawn,
        notes,
    })
}

/// Reads everything the figures may draw from the run in `dir`.
fn load(dir: &Path, opts: &PlotOptions) -> Result<Run, PlotError> {
    // the scenario first: a bad scenario file should not wait for a long read
    let scenario_path = match &opts.scenario {
        Some(p) => Some(p.clone()),
        None => Some(dir.join("scenario.toml")).filter(|p| p.is_file()),
    };
    let scenario = match &scenario_path {
        Some(p) => Some(flock_transport::load_scenario(p)?),
        None => None,
    };

    let summary_path = dir.join("summary.json");
    let summary = if summary_path.exists() {
        data::read_summary(&summary_path)?
    } else {
        serde_json::Map::new()
    };

    let traj_path = trajectory_csv(dir, opts)?;
    let metrics = data::read_metrics(&dir.join("metrics.csv"), opts.max_points)?;
    let times: Vec<Option<f64>> = opts
        .times
        .iter()
        .map(|t| match t {
            SnapshotTime::At(v) => Some(*v),
            SnapshotTime::End => None,
        })
        .collect();
    let traj = data::read_trajectory(&traj_path, &times, opts.max_robots, opts.max_points)?;
    let leader_path = dir.join("leader.csv");
    let leader = if leader_path.exists() {
        Some(data::read_leader(&leader_path)?)
    } else {
        None
    };
    let latency = match data::read_latency(&dir.join("latency.csv"))? {
        Some(l) => Some(l),
        None => data::read_latency(&dir.join("steps.csv"))?,
    };
    let geo = geometry(dir, scenario.as_ref(), &summary);
    Ok(Run {
        traj,
        leader,
        metrics,
        summary,
        latency,
        geo,
        max_points: opts.max_points.max(4),
    })
}

/// The path of the run's `trajectory.csv`; when only a compact, bincode or
/// MCAP log exists, exports it first (if `opts.export_bin`, else an error).
fn trajectory_csv(dir: &Path, opts: &PlotOptions) -> Result<PathBuf, PlotError> {
    let traj_path = dir.join("trajectory.csv");
    if traj_path.exists() {
        return Ok(traj_path);
    }
    let bin = crate::output::trajectory_log(dir);
    if !bin.exists() {
        return Err(PlotError::Missing {
            path: traj_path,
            hint: " (is this a run's output folder?)".into(),
        });
    }
    if !opts.export_bin {
        return Err(PlotError::Missing {
            path: traj_path,
            hint: format!(
                " (the run logged {}: run `world export {}` first)",
                bin.file_name().unwrap_or_default().to_string_lossy(),
                dir.display()
            ),
        });
    }
    crate::output::export_csv(dir).map_err(|e| PlotError::Export {
        path: bin.clone(),
        message: format!("{e:#}"),
    })?;
    Ok(traj_path)
}

/// What the figures know of the scenario; its name from the scenario,
/// else the summary, else the folder.
fn geometry(
    dir: &Path,
    scenario: Option<&flock::Scenario>,
    summary: &serde_json::Map<String, serde_json::Value>,
) -> Geometry {
    let folder_name = dir
        .canonicalize()
        .ok()
        .and_then(|d| d.file_name().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "run".into());
    let name = scenario
        .map(|s| s.name.clone())
        .or_else(|| {
            summary
                .get("scenario")
                .and_then(|v| v.as_str())
                .map(str::to_string)
        })
        .unwrap_or(folder_name);
    match scenario {
        Some(sc) => Geometry {
            name,
            r_s: Some(sc.r_s),
            r_b: sc.params.body_radius(),
            obstacles: sc.obstacles.clone(),
        },
        None => Geometry {
            name,
            r_s: None,
            r_b: DEFAULT_BODY_RADIUS,
            obstacles: Vec::new(),
        },
    }
}

/// A figure: its file stem and size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Fig {
    Consensus,
    Snapshots,
    Trajectories,
    Connectivity,
    Distances,
    Latency,
}

impl Fig {
    pub fn stem(self) -> &'static str {
        match self {
            Fig::Consensus => "consensus",
            Fig::Snapshots => "snapshots",
            Fig::Trajectories => "trajectories",
            Fig::Connectivity => "connectivity",
            Fig::Distances => "distances",
            Fig::Latency => "latency",
        }
    }
}

/// Why a drawing failed (a plotters backend's error).
type DrawError = Box<dyn std::error::Error + Send + Sync>;

/// The result of drawing on a plotters backend.
type DrawResult = Result<(), DrawError>;

/// A figure that draws itself on any plotters backend (SVG and bitmap).
pub(crate) trait Drawable {
    /// Draws on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
    /// The size in pixels.
    fn size(&self) -> (u32, u32);
}

/// A figure of a run.
struct RunFigure<'a>(&'a Run, Fig);

impl Drawable for RunFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        figures::draw(root, self.0, self.1)
    }
    fn size(&self) -> (u32, u32) {
        figures::size(self.0, self.1)
    }
}

/// Draws one figure of a run as SVG and as PNG.
fn render(out: &Path, run: &Run, fig: Fig) -> Result<Vec<PathBuf>, PlotError> {
    render_files(out, fig.stem(), &RunFigure(run, fig))
}

/// Draws `d` as `<out>/<stem>.svg` and `<out>/<stem>.png`.
pub(crate) fn render_files(
    out: &Path,
    stem: &str,
    d: &impl Drawable,
) -> Result<Vec<PathBuf>, PlotError> {
    let size = d.size();
    let svg_path = out.join(format!("{stem}.svg"));
    let png_path = out.join(format!("{stem}.png"));
    let draw_err = |path: &Path, e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw_on(&root, d).map_err(|e| draw_err(&svg_path, &e))?;
        root.present().map_err(|e| draw_err(&svg_path, &e))?;
    }
    std::fs::write(&svg_path, svg).map_err(|source| PlotError::Write {
        path: svg_path.clone(),
        source,
    })?;

    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw_on(&root, d).map_err(|e| draw_err(&png_path, &e))?;
        root.present().map_err(|e| draw_err(&png_path, &e))?;
    }
    write_png(&png_path, size, &buf)?;
    Ok(vec![svg_path, png_path])
}

fn draw_on<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &impl Drawable) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    d.draw(root)
}

/// Writes an RGB buffer as a PNG file.
fn write_png(path: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<(), PlotError> {
    let wr = |e: std::io::Error| PlotError::Write {
        path: path.to_owned(),
        source: e,
    };
    let enc = |e: png::EncodingError| PlotError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(e),
    };
    let f = std::fs::File::create(path).map_err(wr)?;
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    e.set_compression(png::Compression::Balanced);
    let mut w = e.write_header().map_err(enc)?;
    w.write_image_data(rgb).map_err(enc)?;
    w.finish().map_err(enc)?;
    Ok(())
}
