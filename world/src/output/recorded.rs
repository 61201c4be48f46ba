//! A finished run read back from its folder as [`Frame`]s, for `world view
//! <dir>` and `world export <dir> --mcap`.
//!
//! The files hold no links: they are rebuilt by the same hysteresis rule
//! the world applies ([`flock::links::Links`]) over the logged positions,
//! with the robots the events say were lost as obstacles left out. With
//! `--log-every 1` and a CSV or bincode log this gives the run's links
//! exactly; with a thinner or an f32 (compact) log, nearly.

use crate::engine::World;
use crate::scene::{Frame, MetricsView, RobotView, Status, StatusBook};
use flock::links::Links;
use flock::model::RobotState;
use flock::Scenario;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};

/// Why a run folder cannot be read back.
#[derive(Debug, thiserror::Error)]
pub enum RecordedError {
    #[error("{} is not a run's output folder (no {missing})", dir.display())]
    NotARun { dir: PathBuf, missing: &'static str },
    #[error("{}: {source}", path.display())]
    Scenario {
        path: PathBuf,
        source: flock::scenario::ScenarioError,
    },
    #[error("{}: {source}", path.display())]
    Csv { path: PathBuf, source: csv::Error },
    #[error("{}: row {row}: {what}", path.display())]
    BadRow {
        path: PathBuf,
        row: usize,
        what: String,
    },
    #[error("{}: no trajectory log to read: {source}", dir.display())]
    Export {
        dir: PathBuf,
        source: super::ExportError,
    },
}

/// One row of `events.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRow {
    pub step: u64,
    pub t: f64,
    pub kind: String,
    pub robot: Option<u32>,
    pub detail: String,
}

/// What a finished run's folder holds, step by step.
pub struct Recorded {
    pub scenario: Scenario,
    /// Every `stride`-th logged step.
    pub frames: Vec<Frame>,
    /// `metrics.csv`, one object per step (numbers where the cell is one).
    pub metrics: Vec<Map<String, Value>>,
    pub events: Vec<EventRow>,
    /// Steps in the trajectory log.
    pub steps_logged: usize,
}

impl Recorded {
    /// Reads the run in `dir`, keeping every `stride`-th logged step as a
    /// frame (1: all). A run logged as `trajectory.bin`, `.zst` or
    /// `run.mcap` only is first exported to `trajectory.csv` (as `world
    /// export` does).
    pub fn load(dir: &Path, stride: usize) -> Result<Self, RecordedError> {
        let sc_path = dir.join("scenario.toml");
        if !dir.join("summary.json").exists() {
            return Err(RecordedError::NotARun {
                dir: dir.to_owned(),
                missing: "summary.json",
            });
        }
        if !sc_path.exists() {
            return Err(RecordedError::NotARun {
                dir: dir.to_owned(),
                missing: "scenario.toml",
            });
        }
        let scenario =
            flock_transport::load_scenario(&sc_path).map_err(|source| RecordedError::Scenario {
                path: sc_path.clone(),
                source,
            })?;
        if !dir.join("trajectory.csv").exists() {
            super::export_csv(dir).map_err(|source| RecordedError::Export {
                dir: dir.to_owned(),
                source,
            })?;
        }
        let events = read_events(&dir.join("events.csv"))?;
        let metrics = read_metrics(&dir.join("metrics.csv"))?;
        let leader = read_leader(&dir.join("leader.csv"))?;
        let mut r = Recorded {
            scenario,
            frames: Vec::new(),
            metrics,
            events,
            steps_logged: 0,
        };
        r.read_trajectory(&dir.join("trajectory.csv"), &leader, stride.max(1))?;
        Ok(r)
    }

    /// The trajectory as frames, with links rebuilt step by step.
    fn read_trajectory(
        &mut self,
        path: &Path,
        leader: &[[f64; 3]],
        stride: usize,
    ) -> Result<(), RecordedError> {
        let sc = &self.scenario;
        let index: std::collections::HashMap<u32, usize> =
            sc.ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let mut world = World::new(sc.clone());
        let mut book = StatusBook::default();
        let mut next_event = 0;
        let mut rows: Vec<(usize, [f64; 7])> = Vec::new();
        let mut current: Option<String> = None;
        let mut rd = csv_reader(path)?;
        let mut record = csv::StringRecord::new();
        let mut row = 0;
        let mut links: Option<Links> = None;
        loop {
            let more = rd
                .read_record(&mut record)
                .map_err(|source| RecordedError::Csv {
                    path: path.to_owned(),
                    source,
                })?;
            row += 1;
            let t = more.then(|| record.get(0).unwrap_or("").to_string());
            if current.is_some() && t != current {
                let k = step_of(current.as_deref().unwrap_or("0"), sc.step);
                while next_event < self.events.len() && self.events[next_event].step <= k {
                    let e = &self.events[next_event];
                    book.event(&e.kind, e.robot);
                    next_event += 1;
                }
                set_world(&mut world, k, &rows, &book, &self.events[..next_event]);
                update_links(&mut world, &mut links);
                if self.steps_logged.is_multiple_of(stride) {
                    let l = leader.get(k as usize).copied();
                    self.frames.push(self.frame(&world, &rows, &book, l));
                }
                self.steps_logged += 1;
                rows.clear();
            }
            let Some(t) = t else { break };
            let bad = |what: String| RecordedError::BadRow {
                path: path.to_owned(),
                row,
                what,
            };
            let mut v = [0.0; 7];
            for (c, x) in v.iter_mut().enumerate() {
                let cell = record.get(c + 2).unwrap_or("");
                *x = cell
                    .parse()
                    .map_err(|_| bad(format!("`{cell}` is not a number")))?;
            }
            let id: u32 = record
                .get(1)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| bad("no robot id".into()))?;
            let i = *index
                .get(&id)
                .ok_or_else(|| bad(format!("robot {id} is not in the scenario")))?;
            rows.push((i, v));
            current = Some(t);
        }
        Ok(())
    }

    fn frame(
        &self,
        w: &World,
        rows: &[(usize, [f64; 7])],
        book: &StatusBook,
        leader: Option<[f64; 3]>,
    ) -> Frame {
        let ids = &self.scenario.ids;
        let mut f = Frame::of_world(w, None, book, None);
        f.robots = rows
            .iter()
            .map(|&(i, v)| RobotView {
                id: ids[i],
                x: v[0],
                y: v[1],
                theta: v[2],
                v: v[3],
                omega: v[4],
                tau: Some([v[5], v[6]]),
                status: book.of(ids[i]),
            })
            .collect();
        f.leader = leader;
        f.betas = betas(w);
        f.metrics = self.metrics.get(w.k as usize).map(metrics_view);
        f
    }
}

/// Puts the logged state of step k into `w`: positions, who is still in
/// the world and who is seen as an obstacle.
fn set_world(
    w: &mut World,
    k: u64,
    rows: &[(usize, [f64; 7])],
    book: &StatusBook,
    events: &[EventRow],
) {
    w.k = k;
    w.active.iter_mut().for_each(|a| *a = false);
    for &(i, v) in rows {
        w.active[i] = true;
        w.robots[i] = RobotState {
            x: v[0],
            y: v[1],
            theta: v[2],
            v: v[3],
            omega: v[4],
            ..w.robots[i]
        };
    }
    // the lost agents' robots under policy `obstacle` keep no link; the
    // world turns them into obstacles from the step after the loss
    for (i, id) in w.scenario.ids.clone().into_iter().enumerate() {
        let lost = book.of(id) == Status::Lost;
        let as_obstacle = events
            .iter()
            .rev()
            .find(|e| e.robot == Some(id) && e.step < k)
            .is_some_and(|e| e.detail.ends_with("robot obstacle"));
        w.as_obstacle[i] = lost && as_obstacle;
    }
}

/// The hysteresis rule one step on (the first step: every pair within R_s).
fn update_links(w: &mut World, links: &mut Option<Links>) {
    let points: Vec<[f64; 2]> = w.robots.iter().map(|r| r.p()).collect();
    let (active, obstacle) = (&w.active, &w.as_obstacle);
    let act = |i: usize| active[i] && !obstacle[i];
    match links {
        Some(l) => l.update(&points, act, |_, _, _| {}),
        None => {
            *links = Some(Links::initial(
                &points,
                w.scenario.r_s,
                w.scenario.hysteresis,
                act,
            ))
        }
    }
    if let Some(l) = links {
        w.links = l.clone();
    }
}

/// The β-agents within R_s of the members.
fn betas(w: &World) -> Vec<[f64; 2]> {
    let sc = &w.scenario;
    let mut out = Vec::new();
    let discs = w.obstacles_now();
    for i in (0..w.n()).filter(|&i| w.member(i)) {
        let me = &w.robots[i];
        for o in &discs {
            let b = o.beta_agent(me, sc.params.d, sc.reading.beta_velocity);
            if flock::grid::dist(me.p(), b.p) < sc.r_s {
                out.push(b.p);
            }
        }
    }
    out
}

/// The step of a logged time.
fn step_of(t: &str, step: f64) -> u64 {
    t.parse::<f64>().map_or(0, |t| (t / step).round() as u64)
}

fn csv_reader(path: &Path) -> Result<csv::Reader<std::fs::File>, RecordedError> {
    csv::Reader::from_path(path).map_err(|source| RecordedError::Csv {
        path: path.to_owned(),
        source,
    })
}

/// A cell as JSON: a number when it is one, a boolean, null when empty.
pub fn cell(s: &str) -> Value {
    if s.is_empty() {
        return Value::Null;
    }
    if let Ok(b) = s.parse::<bool>() {
        return Value::Bool(b);
    }
    match s.parse::<f64>().ok().and_then(serde_json::Number::from_f64) {
        Some(n) => Value::Number(n),
        None => Value::String(s.to_string()),
    }
}

fn read_metrics(path: &Path) -> Result<Vec<Map<String, Value>>, RecordedError> {
    let mut rd = csv_reader(path)?;
    let err = |source| RecordedError::Csv {
        path: path.to_owned(),
        source,
    };
    let header = rd.headers().map_err(err)?.clone();
    rd.records()
        .map(|r| {
            let r = r.map_err(err)?;
            Ok(header
                .iter()
                .zip(r.iter())
                .map(|(h, c)| (h.to_string(), cell(c)))
                .collect())
        })
        .collect()
}

/// The plotted figures of a `metrics.csv` row.
fn metrics_view(m: &Map<String, Value>) -> MetricsView {
    let f = |k: &str| m.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    MetricsView {
        connectivity: f("connectivity"),
        err_v: f("err_v"),
        err_omega: f("err_omega"),
        err_theta: f("err_theta"),
    }
}

fn read_events(path: &Path) -> Result<Vec<EventRow>, RecordedError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut rd = csv_reader(path)?;
    let mut out = Vec::new();
    for (row, r) in rd.records().enumerate() {
        let r = r.map_err(|source| RecordedError::Csv {
            path: path.to_owned(),
            source,
        })?;
        let get = |c: usize| r.get(c).unwrap_or("");
        out.push(EventRow {
            step: get(0).parse().map_err(|_| RecordedError::BadRow {
                path: path.to_owned(),
                row: row + 1,
                what: format!("`{}` is not a step", get(0)),
            })?,
            t: get(1).parse().unwrap_or(f64::NAN),
            kind: get(2).to_string(),
            robot: get(3).parse().ok(),
            detail: get(4).to_string(),
        });
    }
    Ok(out)
}

/// `leader.csv` as (x, y, θ) per step (none without a leader).
fn read_leader(path: &Path) -> Result<Vec<[f64; 3]>, RecordedError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut rd = csv_reader(path)?;
    let mut out = Vec::new();
    for r in rd.records() {
        let r = r.map_err(|source| RecordedError::Csv {
            path: path.to_owned(),
            source,
        })?;
        let f = |c: usize| r.get(c).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN);
        out.push([f(1), f(2), f(3)]);
    }
    Ok(out)
}
