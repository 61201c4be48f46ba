//! The files of a run: `trajectory.csv` (or `trajectory.bin`), `leader.csv`,
//! `metrics.csv` and `summary.json`.
//!
//! Rows are buffered per block and written to the file only at step
//! boundaries, so a killed world leaves files that end with a whole step.

use crate::engine::World;
use crate::observe::{StepMetrics, Summary};
use anyhow::{bail, Context, Result};
use flock::model::Torque;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Bytes gathered before a block is written out.
const BLOCK: usize = 64 * 1024;

/// A file written in whole blocks at step boundaries. Cloning gives another
/// handle on the same buffer (one for the csv writer, one to commit).
#[derive(Clone)]
pub struct BlockFile {
    inner: std::rc::Rc<std::cell::RefCell<(File, Vec<u8>)>>,
}

impl BlockFile {
    pub fn create(path: &Path) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            inner: std::rc::Rc::new(std::cell::RefCell::new((
                file,
                Vec::with_capacity(2 * BLOCK),
            ))),
        })
    }
    /// Writes the gathered bytes out if there are enough (or `force`).
    pub fn commit(&self, force: bool) -> io::Result<()> {
        let mut g = self.inner.borrow_mut();
        let (file, buf) = &mut *g;
        if !buf.is_empty() && (force || buf.len() >= BLOCK) {
            file.write_all(buf)?;
            buf.clear();
        }
        Ok(())
    }
}

impl Write for BlockFile {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.inner.borrow_mut().1.extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// A csv writer over a [`BlockFile`], with the handle that commits it.
pub struct CsvOut {
    w: csv::Writer<BlockFile>,
    file: BlockFile,
}

impl CsvOut {
    pub fn serialize<S: Serialize>(&mut self, row: S) -> csv::Result<()> {
        self.w.serialize(row)
    }

    /// Writes the gathered rows out at a step boundary (when there are
    /// enough, or `force`).
    pub fn commit(&mut self, force: bool) -> io::Result<()> {
        commit(self, force)
    }
}

/// A CSV file written in whole blocks at step boundaries.
pub fn csv_out(path: &Path) -> Result<CsvOut> {
    let file = BlockFile::create(path)?;
    Ok(CsvOut {
        w: csv::WriterBuilder::new().from_writer(file.clone()),
        file,
    })
}

fn commit(w: &mut CsvOut, force: bool) -> io::Result<()> {
    w.w.flush()?;
    w.file.commit(force)
}

/// Format of the trajectory log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum TrajectoryFormat {
    /// `trajectory.csv`, one row per step per robot.
    #[default]
    Csv,
    /// `trajectory.bin`, compact bincode records (`world export` makes the CSV).
    Bincode,
}

/// One row of `trajectory.csv`: the state at t_k and the torque computed from it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrajectoryRow<T> {
    pub t: T,
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
    pub tau_r: f64,
    pub tau_l: f64,
}

#[derive(Serialize)]
struct LeaderRow<'a> {
    t: &'a str,
    x: f64,
    y: f64,
    theta: f64,
    v: f64,
    omega: f64,
}

/// Header of `trajectory.bin`.
#[derive(Debug, Serialize, Deserialize)]
pub struct BinHeader {
    pub magic: [u8; 8],
    pub version: u32,
    pub step: f64,
    pub t_decimals: u32,
    pub ids: Vec<u32>,
}

pub const BIN_MAGIC: [u8; 8] = *b"FLOCKTRJ";
pub const BIN_VERSION: u32 = 1;

/// One step of `trajectory.bin`.
#[derive(Debug, Serialize, Deserialize)]
pub struct BinStep {
    pub k: u64,
    /// (id, [x, y, θ, v, ω, τ_R, τ_L]) of every robot logged.
    pub rows: Vec<(u32, [f64; 7])>,
}

enum Trajectory {
    Csv(CsvOut),
    Bin(BlockFile),
}

/// Decimals that print every multiple of `step` exactly (0.01 → 2).
pub fn t_decimals(step: f64) -> usize {
    (0..=9)
        .find(|&p| {
            let s = step * 10f64.powi(p as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(9)
}

/// Options for what a run logs.
#[derive(Debug, Clone, Copy)]
pub struct LogOptions {
    pub format: TrajectoryFormat,
    /// Log the trajectory every k-th step (metrics are logged every step).
    pub every: u64,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            format: TrajectoryFormat::Csv,
            every: 1,
        }
    }
}

/// Checks that `dir` can take a run's output: it is created if missing; an
/// existing non-empty folder is refused unless `force`.
pub fn prepare_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            bail!("output {} exists and is not a folder", dir.display());
        }
        let non_empty = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read output folder {}", dir.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            bail!(
                "output folder {} is not empty; choose another or pass --force to overwrite",
                dir.display()
            );
        }
    } else {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    }
    let probe = dir.join(".write-test");
    File::create(&probe)
        .and_then(|_| std::fs::remove_file(&probe))
        .with_context(|| format!("output folder {} is not writable", dir.display()))?;
    Ok(())
}

/// The writers of one run.
pub struct RunOutput {
    pub dir: PathBuf,
    traj: Trajectory,
    leader: Option<CsvOut>,
    metrics: CsvOut,
    events: Option<CsvOut>,
    opts: LogOptions,
    decimals: usize,
    tbuf: String,
}

impl RunOutput {
    pub fn create(dir: &Path, world: &World, opts: LogOptions) -> Result<Self> {
        let sc = &world.scenario;
        let decimals = t_decimals(sc.step);
        let traj = match opts.format {
            TrajectoryFormat::Csv => Trajectory::Csv(csv_out(&dir.join("trajectory.csv"))?),
            TrajectoryFormat::Bincode => {
                let mut f = BlockFile::create(&dir.join("trajectory.bin"))?;
                let h = BinHeader {
                    magic: BIN_MAGIC,
                    version: BIN_VERSION,
                    step: sc.step,
                    t_decimals: decimals as u32,
                    ids: sc.ids.clone(),
                };
                bincode::serde::encode_into_std_write(&h, &mut f, bincode::config::standard())?;
                Trajectory::Bin(f)
            }
        };
        let leader = match sc.leader {
            Some(_) => Some(csv_out(&dir.join("leader.csv"))?),
            None => None,
        };
        Ok(Self {
            dir: dir.to_owned(),
            traj,
            leader,
            metrics: csv_out(&dir.join("metrics.csv"))?,
            events: None,
            opts: LogOptions {
                every: opts.every.max(1),
                ..opts
            },
            decimals,
            tbuf: String::new(),
        })
    }

    /// Logs step k: every robot's state at t_k with its torque, the leader,
    /// the metrics.
    pub fn step(&mut self, w: &World, torques: &[Torque], m: &StepMetrics) -> Result<()> {
        use std::fmt::Write as _;
        self.tbuf.clear();
        write!(self.tbuf, "{:.*}", self.decimals, w.t()).ok();
        let t = self.tbuf.as_str();
        if w.k % self.opts.every == 0 {
            match &mut self.traj {
                Trajectory::Csv(c) => {
                    for i in 0..w.n() {
                        if !w.active[i] {
                            continue;
                        }
                        let s = &w.robots[i];
                        c.serialize(TrajectoryRow {
                            t,
                            id: w.scenario.ids[i],
                            x: s.x,
                            y: s.y,
                            theta: s.theta,
                            v: s.v,
                            omega: s.omega,
                            tau_r: torques[i][0],
                            tau_l: torques[i][1],
                        })?;
                    }
                }
                Trajectory::Bin(f) => {
                    let rows = (0..w.n())
                        .filter(|&i| w.active[i])
                        .map(|i| {
                            let s = &w.robots[i];
                            (
                                w.scenario.ids[i],
                                [
                                    s.x,
                                    s.y,
                                    s.theta,
                                    s.v,
                                    s.omega,
                                    torques[i][0],
                                    torques[i][1],
                                ],
                            )
                        })
                        .collect();
                    let rec = BinStep { k: w.k, rows };
                    bincode::serde::encode_into_std_write(&rec, f, bincode::config::standard())?;
                }
            }
        }
        if let (Some(c), Some(l)) = (&mut self.leader, w.leader) {
            c.serialize(LeaderRow {
                t,
                x: l.p[0],
                y: l.p[1],
                theta: l.theta,
                v: l.v,
                omega: l.omega,
            })?;
        }
        self.metrics.serialize(m)?;
        self.commit(false)?;
        Ok(())
    }

    /// Starts `events.csv` (multi-process runs have one even if nothing
    /// happens).
    pub fn open_events(&mut self) -> Result<()> {
        if self.events.is_none() {
            let file = BlockFile::create(&self.dir.join("events.csv"))?;
            let mut w = csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(file.clone());
            w.write_record(["step", "t", "kind", "robot", "detail"])?;
            self.events = Some(CsvOut { w, file });
        }
        Ok(())
    }

    /// Logs an event.
    pub fn event(&mut self, e: &crate::observe::Event) -> Result<()> {
        self.open_events()?;
        if let Some(c) = &mut self.events {
            c.serialize(e)?;
        }
        Ok(())
    }

    fn commit(&mut self, force: bool) -> io::Result<()> {
        if let Some(e) = &mut self.events {
            commit(e, force)?;
        }
        match &mut self.traj {
            Trajectory::Csv(c) => commit(c, force)?,
            Trajectory::Bin(f) => f.commit(force)?,
        }
        if let Some(l) = &mut self.leader {
            commit(l, force)?;
        }
        commit(&mut self.metrics, force)
    }

    /// Writes what is left and the summary.
    pub fn finish(&mut self, summary: &Summary) -> Result<()> {
        self.commit(true)?;
        write_summary(&self.dir, summary)
    }
}

/// Writes `summary.json` (atomically: a temporary file renamed into place).
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<()> {
    let tmp = dir.join(".summary.json.tmp");
    let text = serde_json::to_string_pretty(summary)? + "\n";
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join("summary.json"))?;
    Ok(())
}

/// Turns `trajectory.bin` into `trajectory.csv` (the same bytes a CSV run writes).
pub fn export_csv(dir: &Path) -> Result<PathBuf> {
    let bin = dir.join("trajectory.bin");
    let f = File::open(&bin).with_context(|| format!("cannot open {}", bin.display()))?;
    let mut r = io::BufReader::new(f);
    let cfg = bincode::config::standard();
    let h: BinHeader = bincode::serde::decode_from_std_read(&mut r, cfg)
        .with_context(|| format!("{} has no valid header", bin.display()))?;
    if h.magic != BIN_MAGIC || h.version != BIN_VERSION {
        bail!("{} is not a trajectory log of this version", bin.display());
    }
    let out = dir.join("trajectory.csv");
    let mut c = csv_out(&out)?;
    let mut t = String::new();
    loop {
        let rec: BinStep = match bincode::serde::decode_from_std_read(&mut r, cfg) {
            Ok(r) => r,
            Err(bincode::error::DecodeError::UnexpectedEnd { .. }) => break,
            Err(bincode::error::DecodeError::Io { inner, .. })
                if inner.kind() == io::ErrorKind::UnexpectedEof =>
            {
                break
            }
            Err(e) => bail!("{}: damaged record: {e}", bin.display()),
        };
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
            })?;
        }
        commit(&mut c, false)?;
    }
    commit(&mut c, true)?;
    Ok(out)
}
