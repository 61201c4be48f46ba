//! `world export`: `trajectory.bin` → `trajectory.csv`, saying whether the
//! log holds every step the run was to log.

use super::{
    block::{csv_out, CsvOut, WriteError},
    BinHeader, BinPlan, BinStep, TrajectoryRow, BIN_MAGIC, BIN_VERSION,
};
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Bad input: no log, or not one.
    #[error("cannot open {}: {err}; give the output folder of a run made with --log-format bincode or compact", path.display())]
    NoLog { path: PathBuf, err: io::Error },
    #[error("{} has no valid header: it is not a trajectory log", .0.display())]
    BadHeader(PathBuf),
    #[error("{} is a trajectory log of version {version}; this build reads versions 1 and {BIN_VERSION}", path.display())]
    OtherVersion { path: PathBuf, version: u32 },
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("{0}")]
    Other(String),
}

impl ExportError {
    /// Whether the input is at fault (exit 2), not the writing.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, ExportError::Write(_) | ExportError::Other(_))
    }
}

/// What an export wrote.
#[derive(Debug)]
pub struct Exported {
    pub path: PathBuf,
    /// Steps exported.
    pub steps: u64,
    /// Steps the run was to log (logs of version 2 and up).
    pub expected: Option<u64>,
    /// What ended the log before its last step: a torn or damaged record.
    pub damaged: Option<String>,
}

impl Exported {
    /// Whether the log held every step of the run, undamaged.
    pub fn complete(&self) -> bool {
        self.damaged.is_none() && self.expected.is_none_or(|e| self.steps >= e)
    }

    /// What is missing, for a warning.
    pub fn shortfall(&self) -> Option<String> {
        if self.complete() {
            return None;
        }
        let of = self
            .expected
            .map_or(String::new(), |e| format!(" of the {e} the run was to log"));
        let why = self
            .damaged
            .as_ref()
            .map_or(String::new(), |d| format!("; {d}"));
        Some(format!(
            "the log holds {} steps{of} (the run was cut short, or the file is damaged){why}",
            self.steps
        ))
    }
}

/// The log a run wrote in place of `trajectory.csv`: `trajectory.zst`,
/// `trajectory.bin` or `run.mcap`, the first there is (`trajectory.bin`
/// when none is).
pub fn trajectory_log(dir: &Path) -> PathBuf {
    [
        super::compact::COMPACT_FILE,
        "trajectory.bin",
        super::mcap_out::MCAP_FILE,
    ]
    .iter()
    .map(|f| dir.join(f))
    .find(|p| p.exists())
    .unwrap_or_else(|| dir.join("trajectory.bin"))
}

/// Opens a run's log file, which must be a regular file.
pub(super) fn open_log_file(path: &Path) -> Result<File, ExportError> {
    let f = File::open(path).map_err(|err| ExportError::NoLog {
        path: path.to_path_buf(),
        err,
    })?;
    if !f.metadata().is_ok_and(|m| m.is_file()) {
        return Err(ExportError::NoLog {
            path: path.to_path_buf(),
            err: io::Error::new(io::ErrorKind::InvalidInput, "not a regular file"),
        });
    }
    Ok(f)
}

/// `trajectory.bin` opened past its header (checked) and its plan (none
/// in version 1), with the file's length.
struct BinLog {
    r: Counting<io::BufReader<File>>,
    len: u64,
    h: BinHeader,
    plan: Option<BinPlan>,
}

fn open_bin(bin: PathBuf) -> Result<BinLog, ExportError> {
    let f = open_log_file(&bin)?;
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let mut r = Counting(io::BufReader::new(f), 0);
    let cfg = bincode::config::standard();
    let h: BinHeader = bincode::serde::decode_from_std_read(&mut r, cfg)
        .map_err(|_| ExportError::BadHeader(bin.clone()))?;
    if h.magic != BIN_MAGIC {
        return Err(ExportError::BadHeader(bin));
    }
    let plan: Option<BinPlan> = match h.version {
        1 => None,
        BIN_VERSION => Some(
            bincode::serde::decode_from_std_read(&mut r, cfg)
                .map_err(|_| ExportError::BadHeader(bin.clone()))?,
        ),
        v => {
            return Err(ExportError::OtherVersion {
                path: bin,
                version: v,
            })
        }
    };
    Ok(BinLog { r, len, h, plan })
}

/// A run's binary log read step record by step record
/// (`trajectory.bin`, `trajectory.zst`).
pub(super) trait StepLog {
    /// What one record holds until its rows are written.
    type Record;
    /// Step record number `steps` (of step `want`): `None` at the clean
    /// end of the file, or why the file is damaged there.
    fn record(&mut self, steps: u64, want: u64) -> Result<Option<Self::Record>, String>;
    /// The rows of one record into `trajectory.csv`; `t` is scratch.
    fn write_step(&self, c: &mut CsvOut, t: &mut String, rec: Self::Record) -> anyhow::Result<()>;
}

/// Writes `dir/trajectory.csv` from `log` (which logged every `every`-th
/// step, `expected` records if it says), whole steps only.
pub(super) fn export_steps<L: StepLog>(
    dir: &Path,
    mut log: L,
    every: u64,
    expected: Option<u64>,
) -> Result<Exported, ExportError> {
    let out = dir.join("trajectory.csv");
    let other = |e: anyhow::Error| ExportError::Other(format!("{e:#}"));
    let mut c = csv_out(&out).map_err(other)?;
    let mut t = String::new();
    let mut steps = 0u64;
    let mut damaged = None;
    loop {
        let rec = match log.record(steps, steps.saturating_mul(every)) {
            Ok(Some(rec)) => rec,
            Ok(None) => break,
            Err(why) => {
                damaged = Some(why);
                break;
            }
        };
        log.write_step(&mut c, &mut t, rec).map_err(other)?;
        steps += 1;
        c.commit(false).map_err(other)?;
    }
    c.commit(true).map_err(other)?;
    Ok(Exported {
        path: out,
        steps,
        expected,
        damaged,
    })
}

impl StepLog for BinLog {
    /// The record as it was written (the log's doubles).
    type Record = BinStep;

    /// (Of step `want` only when the log has a plan: version 1 has none.)
    fn record(&mut self, steps: u64, want: u64) -> Result<Option<BinStep>, String> {
        let start = self.r.1;
        if start >= self.len {
            return Ok(None);
        }
        let rec: BinStep =
            match bincode::serde::decode_from_std_read(&mut self.r, bincode::config::standard()) {
                Ok(r) => r,
                Err(
                    bincode::error::DecodeError::UnexpectedEnd { .. }
                    | bincode::error::DecodeError::Io { .. },
                ) => {
                    return Err(format!(
                        "its last record is torn ({} bytes)",
                        self.len - start
                    ))
                }
                Err(e) => return Err(format!("record {steps} is damaged ({e})")),
            };
        if self.plan.is_some() && rec.k != want {
            return Err(format!("record {steps} is of step {}, not {want}", rec.k));
        }
        Ok(Some(rec))
    }

    fn write_step(&self, c: &mut CsvOut, t: &mut String, rec: BinStep) -> anyhow::Result<()> {
        use std::fmt::Write as _;
        t.clear();
        write!(
            t,
            "{:.*}",
            self.h.t_decimals as usize,
            rec.k as f64 * self.h.step
        )
        .ok();
        for (id, s) in rec.rows {
            c.serialize(TrajectoryRow {
                t: t.as_str(),
                id,
                x: s[0],
                y: s[1],
                theta: s[2],
                v: s[3],
                omega: s[4],
                tau_r: s[5],
                tau_l: s[6],
            })?;
        }
        Ok(())
    }
}

/// Turns the run's binary log into `trajectory.csv`: `trajectory.zst`
/// (f32 values) when there is one, else `trajectory.bin` (the same bytes a
/// CSV run writes); whole steps only.
pub fn export_csv(dir: &Path) -> Result<Exported, ExportError> {
    let log = trajectory_log(dir);
    if log.ends_with(super::compact::COMPACT_FILE) {
        return super::compact::export(dir);
    }
    if log.ends_with(super::mcap_out::MCAP_FILE) {
        return super::mcap_out::read::export_csv(dir);
    }
    let log = open_bin(dir.join("trajectory.bin"))?;
    let every = log.plan.map_or(1, |p| p.every.max(1));
    let expected = log.plan.map(|p| p.steps / every + 1);
    export_steps(dir, log, every, expected)
}

/// A reader that counts the bytes it gave.
struct Counting<R>(R, u64);

impl<R: io::Read> io::Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.0.read(buf)?;
        self.1 += n as u64;
        Ok(n)
    }
}
