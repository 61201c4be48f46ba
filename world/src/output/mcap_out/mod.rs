//! `run.mcap`: a run as Foxglove opens it. Written live by `world run
//! --log-format mcap`, or from a finished run's files by `world export
//! <dir> --mcap`. JSON messages, zstd chunks, four channels:
//!
//! | topic      | schema                 | one message per        |
//! |------------|------------------------|------------------------|
//! | `/scene`   | `foxglove.SceneUpdate` | logged step            |
//! | `/robots`  | `flock.Robots`         | logged step            |
//! | `/metrics` | `flock.Metrics`        | step (as `metrics.csv`)|
//! | `/events`  | `foxglove.Log`         | event (as `events.csv`)|
//!
//! Message times are the simulated times (t = 0 at 1970-01-01), so a run
//! scrubs in Foxglove by its own clock.

use crate::output::recorded::{EventRow, Recorded, RecordedError};
use crate::report::{Event, StepMetrics};
use crate::scene::{Frame, StatusBook};
use flock::Scenario;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub mod read;
pub mod scene;

pub use read::RunPlan;

/// The file a run's MCAP goes to.
pub const MCAP_FILE: &str = "run.mcap";

/// The topics, in the order the channels are added.
pub const TOPICS: [&str; 4] = ["/scene", "/robots", "/metrics", "/events"];

const SCHEMAS: [(&str, &str); 4] = [
    ("foxglove.SceneUpdate", include_str!("scene.schema.json")),
    ("flock.Robots", include_str!("robots.schema.json")),
    ("flock.Metrics", include_str!("metrics.schema.json")),
    ("foxglove.Log", include_str!("log.schema.json")),
];

/// Why an MCAP could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("cannot create {}: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Read(#[from] RecordedError),
}

impl McapError {
    /// Whether the input is at fault (exit 2), not the writing.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, McapError::Read(_))
    }
}

/// A run's MCAP being written.
pub struct McapLog {
    w: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channels: [u16; 4],
    seq: [u32; 4],
    scenario: Scenario,
}

impl McapLog {
    /// Creates `path` with the four channels and the run's [`RunPlan`] as
    /// a metadata record (what `world export` needs to write
    /// `trajectory.csv` from the MCAP alone).
    pub fn create(path: &Path, scenario: &Scenario, plan: &RunPlan) -> Result<Self, McapError> {
        let file = File::create(path).map_err(|source| McapError::Create {
            path: path.to_owned(),
            source,
        })?;
        let err = |source| McapError::Write {
            path: path.to_owned(),
            source,
        };
        let mut w = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("flocksim ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(256 * 1024))
            // compressed in this thread: no helper threads beside the loop
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(err)?;
        let mut channels = [0; 4];
        for (c, (topic, (name, schema))) in channels.iter_mut().zip(TOPICS.iter().zip(SCHEMAS)) {
            let s = w
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(err)?;
            *c = w
                .add_channel(s, topic, "json", &BTreeMap::new())
                .map_err(err)?;
        }
        w.write_metadata(&plan.metadata()).map_err(err)?;
        Ok(McapLog {
            w,
            path: path.to_owned(),
            channels,
            seq: [0; 4],
            scenario: scenario.clone(),
        })
    }

    fn write(&mut self, c: usize, t: f64, msg: &Value) -> Result<(), McapError> {
        let data = serde_json::to_vec(msg).unwrap_or_default();
        let ns = (t.max(0.0) * 1e9).round() as u64;
        self.seq[c] += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[c],
            sequence: self.seq[c],
            log_time: ns,
            publish_time: ns,
        };
        self.w
            .write_to_known_channel(&header, &data)
            .map_err(|source| McapError::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// A logged step: its scene and its robots' states.
    pub fn frame(&mut self, f: &Frame) -> Result<(), McapError> {
        let s = scene::scene_update(&self.scenario, f);
        self.write(0, f.t, &s)?;
        let robots = json!({
            "t": f.t, "k": f.k, "robots": f.robots, "leader": f.leader, "links": f.links
        });
        self.write(1, f.t, &robots)
    }

    /// A step's metrics (the columns of `metrics.csv`).
    pub fn metrics(&mut self, t: f64, m: &Map<String, Value>) -> Result<(), McapError> {
        self.write(2, t, &Value::Object(m.clone()))
    }

    /// An event, as a log message.
    pub fn event(&mut self, e: &EventRow) -> Result<(), McapError> {
        let level = match e.kind.as_str() {
            "deadline_miss" => 3,
            k if k.ends_with("_lost") || k.ends_with("_unresponsive") || k == "robot_removed" => 4,
            _ => 2,
        };
        let robot = e.robot.map_or(String::new(), |r| format!(" robot {r}"));
        let detail = if e.detail.is_empty() {
            String::new()
        } else {
            format!(": {}", e.detail)
        };
        let msg = json!({
            "timestamp": scene::time(e.t), "level": level,
            "message": format!("{}{robot}{detail}", e.kind),
            "name": "world", "file": format!("step {}", e.step), "line": 0
        });
        self.write(3, e.t, &msg)
    }

    /// Writes the summary section and closes the file; returns the
    /// messages written per channel.
    pub fn finish(mut self) -> Result<[u32; 4], McapError> {
        self.w.finish().map_err(|source| McapError::Write {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.seq)
    }
}

/// A step's metrics as plottable JSON: the columns of `metrics.csv`, the
/// time as a number.
pub fn metrics_json(m: &StepMetrics) -> Map<String, Value> {
    let mut v = match serde_json::to_value(m) {
        Ok(Value::Object(o)) => o,
        _ => Map::new(),
    };
    v.insert("t".into(), json!(m.t.0));
    v
}

/// `--log-format mcap`: the MCAP a run writes as it goes.
pub struct McapRun {
    log: McapLog,
    book: StatusBook,
}

impl McapRun {
    /// `every`: `--log-every`.
    pub fn create(dir: &Path, scenario: &Scenario, every: u64) -> Result<Self, McapError> {
        let plan = RunPlan::of(scenario, every);
        Ok(McapRun {
            log: McapLog::create(&dir.join(MCAP_FILE), scenario, &plan)?,
            book: StatusBook::default(),
        })
    }

    /// Step k of the world: its frame when `logged`, its metrics always.
    pub fn step(
        &mut self,
        w: &crate::World,
        torques: &[flock::Torque],
        m: &StepMetrics,
        logged: bool,
    ) -> Result<(), McapError> {
        if logged {
            let f = Frame::of_world(w, Some(torques), &self.book, Some(m));
            self.log.frame(&f)?;
        }
        self.log.metrics(m.t.0, &metrics_json(m))
    }

    pub fn event(&mut self, e: &Event) -> Result<(), McapError> {
        self.book.event(&e.kind, e.robot);
        self.log.event(&EventRow {
            step: e.step,
            t: e.t.0,
            kind: e.kind.clone(),
            robot: e.robot,
            detail: e.detail.clone(),
        })
    }

    pub fn finish(self) -> Result<[u32; 4], McapError> {
        self.log.finish()
    }
}

/// What `world export --mcap` wrote.
#[derive(Debug)]
pub struct McapExported {
    pub path: PathBuf,
    /// Messages per topic ([`TOPICS`]).
    pub messages: [u32; 4],
}

/// `world export <dir> --mcap`: the finished run in `dir` as `dir/run.mcap`.
pub fn export_mcap(dir: &Path) -> Result<McapExported, McapError> {
    let r = Recorded::load(dir, 1)?;
    let path = dir.join(MCAP_FILE);
    // the run's --log-every, as its log shows it
    let every = match r.frames.as_slice() {
        [a, b, ..] => b.k.saturating_sub(a.k).max(1),
        _ => 1,
    };
    let mut log = McapLog::create(&path, &r.scenario, &RunPlan::of(&r.scenario, every))?;
    // in time order: a step's events, its metrics, then its frame
    let mut events = r.events.iter().peekable();
    let mut frames = r.frames.iter().peekable();
    for (k, m) in r.metrics.iter().enumerate() {
        let t = m.get("t").and_then(Value::as_f64).unwrap_or(0.0);
        while let Some(e) = events.next_if(|e| e.step <= k as u64) {
            log.event(e)?;
        }
        log.metrics(t, m)?;
        while let Some(f) = frames.next_if(|f| f.k <= k as u64) {
            log.frame(f)?;
        }
    }
    for e in events {
        log.event(e)?;
    }
    for f in frames {
        log.frame(f)?;
    }
    let messages = log.finish()?;
    Ok(McapExported { path, messages })
}
