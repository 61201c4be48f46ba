//! `run.mcap` read back: a run logged with `--log-format mcap` only has no
//! `trajectory.csv`, so `world export`, `world plot` and `world view` write
//! it from the MCAP's `/robots` messages: the very bytes a CSV run of the
//! same scenario writes (the messages hold every f64 in its shortest
//! round-trip form, as the CSV does; the times are printed with the
//! decimals of the step, from the run's [`RunPlan`]).
//!
//! The file is read as a stream ([`mcap::sans_io`]), so a run of any length
//! is read in little memory; a file cut short (a killed run: no summary
//! section, maybe a torn chunk) gives its whole steps and says so.

use super::MCAP_FILE;
use crate::output::{csv_out_headed, CsvOut, ExportError, Exported, TrajectoryRow};
use crate::report::t_decimals;
use flock::Scenario;
use mcap::records::{Metadata, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The name of the metadata record that holds the [`RunPlan`].
pub const PLAN_RECORD: &str = "flocksim.run";

/// What a reader of the MCAP needs to know of the run besides its
/// messages: the step (and the decimals its times are printed with), the
/// robots, and what the run was to log (to tell a cut-short log).
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// Δt \[s\].
    pub step: f64,
    pub t_decimals: usize,
    pub ids: Vec<u32>,
    /// The scenario's number of steps K (t_0 … t_K).
    pub steps: u64,
    /// `--log-every`.
    pub every: u64,
}

impl RunPlan {
    pub fn of(sc: &Scenario, every: u64) -> Self {
        RunPlan {
            step: sc.step,
            t_decimals: t_decimals(sc.step),
            ids: sc.ids.clone(),
            steps: sc.steps,
            every: every.max(1),
        }
    }

    /// As an MCAP metadata record (string values).
    pub fn metadata(&self) -> Metadata {
        let ids: Vec<String> = self.ids.iter().map(u32::to_string).collect();
        let m = [
            ("format_version", "1".to_string()),
            ("step", self.step.to_string()),
            ("t_decimals", self.t_decimals.to_string()),
            ("ids", ids.join(",")),
            ("steps", self.steps.to_string()),
            ("log_every", self.every.to_string()),
        ];
        Metadata {
            name: PLAN_RECORD.into(),
            metadata: m.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        }
    }

    /// The plan of a metadata record ([`RunPlan::metadata`]).
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Option<Self> {
        let get = |k: &str| m.get(k).map(String::as_str);
        let ids = match get("ids")? {
            "" => Vec::new(),
            s => s
                .split(',')
                .map(str::parse)
                .collect::<Result<_, _>>()
                .ok()?,
        };
        Some(RunPlan {
            step: get("step")?.parse().ok()?,
            t_decimals: get("t_decimals")?.parse().ok()?,
            ids,
            steps: get("steps")?.parse().ok()?,
            every: get("log_every")?.parse::<u64>().ok()?.max(1),
        })
    }
}

/// A record of the MCAP that a reader is shown.
pub enum Seen<'a> {
    Metadata(&'a Metadata),
    /// A message on `topic`, with its JSON.
    Message {
        topic: &'a str,
        data: &'a [u8],
    },
}

/// Why a stream of the MCAP stopped before its end.
#[derive(Debug)]
pub enum Stop {
    /// The file is damaged or cut short: what the reader found.
    Damaged(String),
    /// The callback asked to stop, with its error.
    Failed(ExportError),
}

/// Reads `path` from start to end, showing `on` its metadata and
/// messages in file order. `Ok(None)` at the end of a whole file,
/// `Ok(Some(why))` where a damaged or cut-short file stops.
pub fn stream(
    path: &Path,
    mut on: impl FnMut(Seen<'_>) -> Result<(), Stop>,
) -> Result<Option<String>, ExportError> {
    let mut f = std::fs::File::open(path).map_err(|err| ExportError::NoLog {
        path: path.to_owned(),
        err,
    })?;
    if !f.metadata().is_ok_and(|m| m.is_file()) {
        return Err(ExportError::NoLog {
            path: path.to_owned(),
            err: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file"),
        });
    }
    let mut reader = LinearReader::new();
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut first = true;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(_) if first => return Err(ExportError::BadHeader(path.to_owned())),
            Err(mcap::McapError::UnexpectedEof) => {
                return Ok(Some(
                    "the file ends inside a record (the run was cut short: no summary section)"
                        .into(),
                ))
            }
            Err(e) => return Ok(Some(format!("the file is damaged ({e})"))),
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = f
                    .read(reader.insert(need))
                    .map_err(|e| ExportError::Other(format!("{}: {e}", path.display())))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => {
                first = false;
                let seen = match mcap::parse_record(opcode, data) {
                    Ok(Record::Channel(c)) => {
                        topics.insert(c.id, c.topic);
                        continue;
                    }
                    Ok(Record::Metadata(m)) => on(Seen::Metadata(&m)),
                    Ok(Record::Message { header, data }) => match topics.get(&header.channel_id) {
                        Some(topic) => on(Seen::Message { topic, data: &data }),
                        None => Err(Stop::Damaged(format!(
                            "a message on channel {}, which no record defines",
                            header.channel_id
                        ))),
                    },
                    Ok(_) => continue,
                    Err(e) => Err(Stop::Damaged(format!("a record is damaged ({e})"))),
                };
                match seen {
                    Ok(()) => {}
                    Err(Stop::Damaged(why)) => return Ok(Some(why)),
                    Err(Stop::Failed(e)) => return Err(e),
                }
            }
        }
    }
    Ok(None)
}

/// A number of a message: JSON writes a non-finite one as `null`.
fn num<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nums<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = Option::<[Option<f64>; 2]>::deserialize(d)?;
    Ok(v.map_or([f64::NAN; 2], |[a, b]| {
        [a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)]
    }))
}

/// A robot of a `/robots` message (`flock.Robots`).
#[derive(Deserialize)]
struct RobotMsg {
    id: u32,
    #[serde(deserialize_with = "num")]
    x: f64,
    #[serde(deserialize_with = "num")]
    y: f64,
    #[serde(deserialize_with = "num")]
    theta: f64,
    #[serde(deserialize_with = "num")]
    v: f64,
    #[serde(deserialize_with = "num")]
    omega: f64,
    #[serde(default = "no_tau", deserialize_with = "nums")]
    tau: [f64; 2],
}

fn no_tau() -> [f64; 2] {
    [f64::NAN; 2]
}

/// A `/robots` message: one logged step.
#[derive(Deserialize)]
struct RobotsMsg {
    #[serde(deserialize_with = "num")]
    t: f64,
    k: u64,
    robots: Vec<RobotMsg>,
}

/// The plan of a run's MCAP written before the plan was recorded: from the
/// run's `scenario.toml` (the log's thinning unknown).
fn plan_of_folder(dir: &Path) -> Option<RunPlan> {
    let sc = flock_transport::load_scenario(&dir.join("scenario.toml")).ok()?;
    Some(RunPlan::of(&sc, 1))
}

/// `trajectory.csv` with its header, as a CSV run starts it.
fn headed(path: &Path) -> anyhow::Result<CsvOut> {
    csv_out_headed::<TrajectoryRow<&str>>(path)
}

fn other(e: anyhow::Error) -> ExportError {
    ExportError::Other(format!("{e:#}"))
}

/// `trajectory.csv` being written from the `/robots` messages.
struct CsvOfMcap<'a> {
    dir: &'a Path,
    out: PathBuf,
    csv: Option<CsvOut>,
    plan: Option<RunPlan>,
    /// Whether the plan is the MCAP's own (its thinning known).
    recorded_plan: bool,
    steps: u64,
    t: String,
}

impl CsvOfMcap<'_> {
    fn seen(&mut self, seen: Seen<'_>) -> Result<(), Stop> {
        match seen {
            Seen::Metadata(m) if m.name == PLAN_RECORD => {
                self.plan = RunPlan::from_metadata(&m.metadata);
                self.recorded_plan = self.plan.is_some();
                Ok(())
            }
            Seen::Message {
                topic: "/robots",
                data,
            } => self.robots(data),
            _ => Ok(()),
        }
    }

    /// One logged step: its rows.
    fn robots(&mut self, data: &[u8]) -> Result<(), Stop> {
        if self.plan.is_none() {
            self.plan = plan_of_folder(self.dir);
        }
        let Some(p) = &self.plan else {
            return Err(Stop::Failed(ExportError::Other(format!(
                "{}: no record of the run's step, and no scenario.toml beside it",
                self.dir.join(MCAP_FILE).display()
            ))));
        };
        let steps = self.steps;
        let msg: RobotsMsg = serde_json::from_slice(data).map_err(|e| {
            Stop::Damaged(format!("/robots message {steps} is not flock.Robots ({e})"))
        })?;
        let want = steps.saturating_mul(p.every);
        if self.recorded_plan && msg.k != want {
            return Err(Stop::Damaged(format!(
                "/robots message {steps} is of step {}, not {want}",
                msg.k
            )));
        }
        use std::fmt::Write as _;
        self.t.clear();
        write!(self.t, "{:.*}", p.t_decimals, msg.t).ok();
        if self.csv.is_none() {
            self.csv = Some(headed(&self.out).map_err(|e| Stop::Failed(other(e)))?);
        }
        let Some(c) = self.csv.as_mut() else {
            return Ok(());
        };
        for r in msg.robots {
            c.serialize(TrajectoryRow {
                t: self.t.as_str(),
                id: r.id,
                x: r.x,
                y: r.y,
                theta: r.theta,
                v: r.v,
                omega: r.omega,
                tau_r: r.tau[0],
                tau_l: r.tau[1],
            })
            .map_err(|e| Stop::Failed(other(e.into())))?;
        }
        self.steps += 1;
        c.commit(false).map_err(|e| Stop::Failed(other(e)))
    }
}

/// `dir/run.mcap` → `dir/trajectory.csv`, whole steps only (as
/// [`crate::output::export_csv`] does with the binary logs).
pub fn export_csv(dir: &Path) -> Result<Exported, ExportError> {
    let mut w = CsvOfMcap {
        dir,
        out: dir.join("trajectory.csv"),
        csv: None,
        plan: None,
        recorded_plan: false,
        steps: 0,
        t: String::new(),
    };
    let damaged = stream(&dir.join(MCAP_FILE), |seen| w.seen(seen))?;
    let mut c = match w.csv {
        Some(c) => c,
        None => headed(&w.out).map_err(other)?,
    };
    c.commit(true).map_err(other)?;
    Ok(Exported {
        path: w.out,
        steps: w.steps,
        expected: w
            .plan
            .filter(|_| w.recorded_plan)
            .map(|p| p.steps / p.every + 1),
        damaged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_survives_its_metadata_record() {
        let sc = flock_transport::load_scenario(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch7.toml"),
        )
        .unwrap();
        let p = RunPlan::of(&sc, 3);
        assert_eq!(RunPlan::from_metadata(&p.metadata().metadata), Some(p));
        let mut m = RunPlan::of(&sc, 1).metadata().metadata;
        m.remove("step");
        assert_eq!(RunPlan::from_metadata(&m), None);
    }
}
