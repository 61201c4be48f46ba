//! Reading a run's output folder for the figures: `trajectory.csv`,
//! `leader.csv`, `metrics.csv`, `summary.json` and, when present,
//! `latency.csv`.
//!
//! Every damaged or missing file gives a [`PlotError`] that names it; long
//! runs are thinned while they are read (at most `max_points` points per
//! curve, at most `max_robots` robots drawn as curves), so that the memory
//! used does not grow with the length of the run.

mod trajectory;

pub use trajectory::read_trajectory;

use super::PlotError;
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

/// One body's state over time (a robot or the leader).
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub t: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub theta: Vec<f64>,
    pub v: Vec<f64>,
    pub omega: Vec<f64>,
}

impl Series {
    fn push(&mut self, t: f64, s: [f64; 5]) {
        self.t.push(t);
        self.x.push(s[0]);
        self.y.push(s[1]);
        self.theta.push(s[2]);
        self.v.push(s[3]);
        self.omega.push(s[4]);
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Keeps every other point (the first included).
    fn halve(&mut self) {
        for c in [
            &mut self.t,
            &mut self.x,
            &mut self.y,
            &mut self.theta,
            &mut self.v,
            &mut self.omega,
        ] {
            let mut i = 0;
            c.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
        }
    }
}

/// A robot's pose at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// Every robot at one logged time.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub t: f64,
    pub robots: Vec<Pose>,
}

/// What the figures need of `trajectory.csv`.
#[derive(Debug)]
pub struct Trajectory {
    /// Robots logged at the first step.
    pub n_robots: usize,
    /// The robots drawn as curves (every robot, or `max_robots` of them
    /// with evenly spaced ids), sorted by id, thinned in time.
    pub robots: Vec<(u32, Series)>,
    /// One per requested time, in the order asked (`None` for the end
    /// becomes the last step).
    pub snapshots: Vec<Snapshot>,
    pub t_first: f64,
    pub t_last: f64,
    /// Steps logged.
    pub steps: usize,
}

/// `metrics.csv`, thinned.
#[derive(Debug, Default)]
pub struct Metrics {
    pub t: Vec<f64>,
    pub connectivity: Vec<f64>,
    pub cohesive_radius: Vec<f64>,
    pub min_distance: Vec<Option<f64>>,
    pub min_clearance: Vec<Option<f64>>,
    /// Number of rows in the file.
    pub rows: usize,
}

/// `latency.csv`, read tolerantly.
#[derive(Debug, Default)]
pub struct Latency {
    /// Every `*_us` column: its name and its finite values.
    pub columns: Vec<(String, Vec<f64>)>,
    /// (step, round trip [µs]) when the file has a step column and a round
    /// trip column.
    pub round_trip: Option<(String, Vec<(f64, f64)>)>,
}

fn open(path: &Path) -> Result<csv::Reader<BufReader<File>>, PlotError> {
    let f = File::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            PlotError::Missing {
                path: path.to_owned(),
                hint: String::new(),
            }
        } else {
            PlotError::Io {
                path: path.to_owned(),
                source: e,
            }
        }
    })?;
    Ok(csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(BufReader::new(f)))
}

fn damaged(path: &Path, message: impl Into<String>) -> PlotError {
    PlotError::Damaged {
        path: path.to_owned(),
        message: message.into(),
    }
}

fn csv_error(path: &Path, e: csv::Error) -> PlotError {
    if let csv::ErrorKind::Io(io) = e.kind() {
        return damaged(path, format!("cannot read: {io}"));
    }
    damaged(path, e.to_string())
}

/// The indices of `names` in the header of `path`.
fn columns<const N: usize>(
    path: &Path,
    r: &mut csv::Reader<BufReader<File>>,
    names: [&str; N],
) -> Result<[usize; N], PlotError> {
    let h = r.headers().map_err(|e| csv_error(path, e))?.clone();
    if h.is_empty() || (h.len() == 1 && h[0].is_empty()) {
        return Err(damaged(path, "the file is empty (no header)"));
    }
    let mut out = [0; N];
    for (o, name) in out.iter_mut().zip(names) {
        *o = h.iter().position(|c| c.trim() == name).ok_or_else(|| {
            damaged(
                path,
                format!(
                    "no column `{name}` in the header `{}`",
                    h.iter().collect::<Vec<_>>().join(",")
                ),
            )
        })?;
    }
    Ok(out)
}

fn line(rec: &csv::StringRecord) -> u64 {
    rec.position().map_or(0, |p| p.line())
}

fn field<'r>(
    path: &Path,
    rec: &'r csv::StringRecord,
    col: usize,
    name: &str,
) -> Result<&'r str, PlotError> {
    rec.get(col).map(str::trim).ok_or_else(|| {
        damaged(
            path,
            format!("line {}: the row has no field `{name}`", line(rec)),
        )
    })
}

/// A number (`NaN` and `inf` are numbers: the figures leave them out).
fn num(path: &Path, rec: &csv::StringRecord, col: usize, name: &str) -> Result<f64, PlotError> {
    let s = field(path, rec, col, name)?;
    s.parse::<f64>().map_err(|_| {
        damaged(
            path,
            format!("line {}: field `{name}` is `{s}`, not a number", line(rec)),
        )
    })
}

/// A number or an empty field.
fn opt_num(
    path: &Path,
    rec: &csv::StringRecord,
    col: usize,
    name: &str,
) -> Result<Option<f64>, PlotError> {
    if field(path, rec, col, name)?.is_empty() {
        Ok(None)
    } else {
        num(path, rec, col, name).map(Some)
    }
}

/// Reads `leader.csv` (whole: the snapshots need the leader at their step;
/// the figures thin its curves).
pub fn read_leader(path: &Path) -> Result<Series, PlotError> {
    let mut r = open(path)?;
    let cols = columns(path, &mut r, ["t", "x", "y", "theta", "v", "omega"])?;
    let mut s = Series::default();
    let mut rec = csv::StringRecord::new();
    while r.read_record(&mut rec).map_err(|e| csv_error(path, e))? {
        let t = num(path, &rec, cols[0], "t")?;
        let mut v = [0.0; 5];
        for (k, name) in ["x", "y", "theta", "v", "omega"].into_iter().enumerate() {
            v[k] = num(path, &rec, cols[1 + k], name)?;
        }
        s.push(t, v);
    }
    if s.is_empty() {
        return Err(damaged(path, "no rows after the header"));
    }
    Ok(s)
}

/// Reads `metrics.csv`, keeping about `max_points` rows: the distances keep
/// the minimum of the rows they stand for, so no close approach is hidden.
pub fn read_metrics(path: &Path, max_points: usize) -> Result<Metrics, PlotError> {
    let mut r = open(path)?;
    let cols = columns(
        path,
        &mut r,
        [
            "t",
            "connectivity",
            "cohesive_radius",
            "min_distance",
            "min_clearance",
        ],
    )?;
    let mut all = Metrics::default();
    let mut rec = csv::StringRecord::new();
    while r.read_record(&mut rec).map_err(|e| csv_error(path, e))? {
        all.t.push(num(path, &rec, cols[0], "t")?);
        all.connectivity
            .push(num(path, &rec, cols[1], "connectivity")?);
        all.cohesive_radius
            .push(num(path, &rec, cols[2], "cohesive_radius")?);
        all.min_distance
            .push(opt_num(path, &rec, cols[3], "min_distance")?);
        all.min_clearance
            .push(opt_num(path, &rec, cols[4], "min_clearance")?);
    }
    all.rows = all.t.len();
    if all.rows == 0 {
        return Err(damaged(path, "no rows after the header"));
    }
    let max = max_points.max(4);
    if all.rows <= max {
        return Ok(all);
    }
    let stride = all.rows.div_ceil(max);
    let mut m = Metrics {
        rows: all.rows,
        ..Metrics::default()
    };
    let omin = |s: &[Option<f64>]| {
        s.iter()
            .flatten()
            .copied()
            .filter(|v| !v.is_nan())
            .reduce(f64::min)
    };
    for a in (0..all.rows).step_by(stride) {
        let b = (a + stride).min(all.rows);
        m.t.push(all.t[a]);
        m.connectivity.push(all.connectivity[a]);
        m.cohesive_radius.push(all.cohesive_radius[a]);
        m.min_distance.push(omin(&all.min_distance[a..b]));
        m.min_clearance.push(omin(&all.min_clearance[a..b]));
    }
    let last = all.rows - 1;
    if last % stride != 0 {
        m.t.push(all.t[last]);
        m.connectivity.push(all.connectivity[last]);
        m.cohesive_radius.push(all.cohesive_radius[last]);
        m.min_distance.push(all.min_distance[last]);
        m.min_clearance.push(all.min_clearance[last]);
    }
    Ok(m)
}

/// Reads `summary.json` (any JSON object).
pub fn read_summary(path: &Path) -> Result<serde_json::Map<String, serde_json::Value>, PlotError> {
    let text = std::fs::read_to_string(path).map_err(|e| PlotError::Io {
        path: path.to_owned(),
        source: e,
    })?;
    match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(serde_json::Value::Object(m)) => Ok(m),
        Ok(_) => Err(damaged(path, "not a JSON object")),
        Err(e) => Err(damaged(path, format!("not valid JSON: {e}"))),
    }
}

/// Reads a latency file (`latency.csv`, or the `steps.csv` of a
/// multi-process run): `Ok(None)` when there is none, or no step in it (a
/// run that stopped before its first step); an error naming the file when
/// it is there but is not a latency file (no `*_us` columns, nothing that
/// parses). Single fields that do not parse are left out.
pub fn read_latency(path: &Path) -> Result<Option<Latency>, PlotError> {
    if !path.exists() {
        return Ok(None);
    }
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_path(path)
        .map_err(|e| damaged(path, format!("cannot be read as CSV: {e}")))?;
    let h: Vec<String> = r
        .headers()
        .map_err(|e| damaged(path, format!("its header does not parse: {e}")))?
        .iter()
        .map(|s| s.trim().to_string())
        .collect();
    let us: Vec<usize> = (0..h.len()).filter(|&i| h[i].ends_with("_us")).collect();
    if us.is_empty() {
        return Err(damaged(
            path,
            "no `*_us` column: not a latency file (wait_us, round_trip_p50_us, …)",
        ));
    }
    let step = ["step", "k", "t"]
        .iter()
        .find_map(|n| h.iter().position(|c| c == n));
    let rt = us
        .iter()
        .copied()
        .find(|&i| h[i] == "round_trip_us")
        .or_else(|| us.iter().copied().find(|&i| h[i].contains("round_trip")))
        .or_else(|| us.iter().copied().find(|&i| h[i].contains("rtt")))
        // `steps.csv` of a multi-process run: neighbourhoods out to last torque in
        .or_else(|| us.iter().copied().find(|&i| h[i] == "wait_us"));
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); us.len()];
    let mut over: Vec<(f64, f64)> = Vec::new();
    let mut rows = 0usize;
    for rec in r.records() {
        rows += 1;
        let Ok(rec) = rec else { continue };
        let get = |i: usize| {
            rec.get(i)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
        };
        for (c, &i) in cols.iter_mut().zip(&us) {
            if let Some(v) = get(i) {
                c.push(v);
            }
        }
        if let (Some(s), Some(rt)) = (step, rt) {
            if let (Some(k), Some(v)) = (get(s), get(rt)) {
                over.push((k, v));
            }
        }
    }
    let columns: Vec<(String, Vec<f64>)> = us
        .iter()
        .zip(cols)
        .filter(|(_, c)| !c.is_empty())
        .map(|(&i, c)| (h[i].clone(), c))
        .collect();
    if columns.is_empty() {
        return if rows == 0 {
            Ok(None)
        } else {
            Err(damaged(
                path,
                format!("none of its {rows} rows has a latency that parses"),
            ))
        };
    }
    let round_trip = match (step, rt) {
        (Some(s), Some(rt)) if !over.is_empty() => Some((format!("{}|{}", h[s], h[rt]), over)),
        _ => None,
    };
    Ok(Some(Latency {
        columns,
        round_trip,
    }))
}
