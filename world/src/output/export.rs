//! `world export`: `trajectory.bin` → `trajectory.csv`, saying whether the
//! log holds every step the run was to log.

use super::{
    block::{csv_out, WriteError},
    BinHeader, BinPlan, BinStep, TrajectoryRow, BIN_MAGIC, BIN_VERSION,
};
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Bad input: no log, or not one.
    #[error("cannot open {}: {err}; give the output folder of a run made with --log-format bincode, compact or mcap", path.display())]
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

/// Turns the run's log into `trajectory.csv`: `trajectory.zst` (f32
/// values) when there is one, else `trajectory.bin` or `run.mcap` (the
/// same bytes a CSV run writes); whole steps only.
pub fn export_csv(dir: &Path) -> Result<Exported, ExportError> {
    let log = trajectory_log(dir);
    if log.ends_with(super::compact::COMPACT_FILE) {
        return super::compact::export(dir);
    }
    if log.ends_with(super::mcap_out::MCAP_FILE) {
        return super::mcap_out::read::export_csv(dir);
    }
    let bin = dir.join("trajectory.bin");
    let f = File::open(&bin).map_err(|err| ExportError::NoLog {
        path: bin.clone(),
        err,
    })?;
    if !f.metadata().is_ok_and(|m| m.is_file()) {
        return Err(ExportError::NoLog {
            path: bin,
            err: io::Error::new(io::ErrorKind::InvalidInput, "not a regular file"),
        });
    }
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
    let every = plan.map_or(1, |p| p.every.max(1));
    let out = dir.join("trajectory.csv");
    let other = |e: anyhow::Error| ExportError::Other(format!("{e:#}"));
    let mut c = csv_out(&out).map_err(other)?;
    let mut t = String::new();
    let mut steps = 0u64;
    let mut damaged = None;
    loop {
        let start = r.1;
        if start >= len {
            break;
        }
        let rec: BinStep = match bincode::serde::decode_from_std_read(&mut r, cfg) {
            Ok(r) => r,
            Err(
                bincode::error::DecodeError::UnexpectedEnd { .. }
                | bincode::error::DecodeError::Io { .. },
            ) => {
                damaged = Some(format!("its last record is torn ({} bytes)", len - start));
                break;
            }
            Err(e) => {
                damaged = Some(format!("record {steps} is damaged ({e})"));
                break;
            }
        };
        let want = steps.saturating_mul(every);
        if plan.is_some() && rec.k != want {
            damaged = Some(format!("record {steps} is of step {}, not {want}", rec.k));
            break;
        }
        use std::fmt::Write as _;
        t.clear();
        write!(t, "{:.*}", h.t_decimals as usize, rec.k as f64 * h.step).ok();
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
            })
            .map_err(|e| other(e.into()))?;
        }
        steps += 1;
        c.commit(false).map_err(other)?;
    }
    c.commit(true).map_err(other)?;
    Ok(Exported {
        path: out,
        steps,
        expected: plan.map(|p| p.steps / every + 1),
        damaged,
    })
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
