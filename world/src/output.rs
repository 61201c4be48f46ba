//! The files of a run: `trajectory.csv` (or `trajectory.bin`), `leader.csv`,
//! `metrics.csv` and `summary.json`.
//!
//! Output that survives a crash or a kill of the world:
//! - rows are gathered in memory and written to the file only at step
//!   boundaries, in blocks: when 64 KiB are gathered or 100 ms of wall time
//!   have passed since the last write, so a kill loses at most about the
//!   last 100 ms (and every file of a run is written at the same step);
//! - a block goes out in `write()` calls that each end at a step boundary
//!   and stay within one 4 KiB page of the file when they can. This matters
//!   because a SIGKILL can cut a single large `write()` short, and the
//!   kernel cuts it exactly at a page boundary (it checks for a fatal signal
//!   before copying each page): a call that does not cross a page boundary
//!   is written whole or not at all. Only a step that straddles a page
//!   boundary is written by a call that crosses one (a step longer than a
//!   page is cut at its rows), so a half-written last row needs a kill to
//!   land within the fraction of a microsecond between two page copies of
//!   that one call;
//! - every file of a run is written out together ([`WriteGroup`]), and
//!   `summary.json` after them (atomically: renamed into place), saying
//!   the step they all end at (`last_step`);
//! - a kill can still land between two files' writes of one group, or
//!   between them and the summary (on a loaded machine the world is
//!   preempted between the calls and the signal is delivered when it runs
//!   again): nothing in the dying process can prevent that, so the run's
//!   write guard ([`guard`], a child process holding the folder's lock) is
//!   told `begin` (every file's length) before each group write and `end`
//!   (the summary to publish) after it, and when the world dies it cuts a
//!   torn group back to the `begin` lengths, or writes the `end` summary:
//!   whenever the world is killed, every file ends at the step
//!   `summary.json` names (once the guard has exited: the folder's lock
//!   says so);
//! - a failed write (a full disk) names the file and cuts every file back
//!   to the last step they were all written at: the run stops there.

use crate::engine::World;
use crate::report::{t_decimals, StepMetrics, Summary};
use anyhow::Result;
use flock::model::Torque;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod bin_step;
mod block;
pub mod compact;
mod export;
pub mod folder;
pub mod guard;
pub mod mcap_out;
pub mod recorded;
pub mod space;
mod summary;

pub use block::{csv_out, csv_out_headed, BlockFile, CsvOut, WriteError, WriteGroup, COMMIT_EVERY};
pub use export::{export_csv, trajectory_log, ExportError, Exported};

/// Format of the trajectory log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum TrajectoryFormat {
    /// `trajectory.csv`, one row per step per robot.
    #[default]
    Csv,
    /// `trajectory.bin`, bincode records of f64 (`world export` makes the CSV).
    Bincode,
    /// `trajectory.zst`, f32 columns in zstd frames (`world export` makes
    /// the CSV): the smallest, at 7 significant digits.
    Compact,
    /// `run.mcap` (Foxglove): the scene, the robots' states, the metrics
    /// and the events; `metrics.csv` and `events.csv` as always.
    Mcap,
}

/// One row of `trajectory.csv`: the state at t_k and the torque computed from it.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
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

#[derive(Serialize, Default)]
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

/// What a run of `trajectory.bin` version 2 was to log (right after the
/// header): `world export` tells a cut-short log from a whole one.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct BinPlan {
    /// The scenario's number of steps K (t_0 … t_K).
    pub steps: u64,
    /// `--log-every`.
    pub every: u64,
}

pub const BIN_MAGIC: [u8; 8] = *b"FLOCKTRJ";
pub const BIN_VERSION: u32 = 2;

/// One step of `trajectory.bin` (written by `bin_step::encode`, read
/// with bincode).
#[derive(Debug, Serialize, Deserialize)]
pub struct BinStep {
    pub k: u64,
    /// (id, [x, y, θ, v, ω, τ_R, τ_L]) of every robot logged.
    pub rows: Vec<(u32, [f64; 7])>,
}

enum Trajectory {
    Csv(Box<CsvOut>),
    Bin(BlockFile),
    Compact(Box<compact::CompactOut>),
    Mcap(Option<Box<mcap_out::McapRun>>),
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

/// What a run writes into its folder: `--force` removes these (and only
/// these) first, so that nothing of an earlier run is left to be mistaken
/// for this one's (an old `leader.csv` would be plotted into a flock
/// without a leader).
pub const RUN_FILES: &[&str] = &[
    "trajectory.csv",
    "trajectory.bin",
    compact::COMPACT_FILE,
    mcap_out::MCAP_FILE,
    "leader.csv",
    "metrics.csv",
    "events.csv",
    "summary.json",
    "latency.json",
    "latency.csv",
    "scenario.toml",
    folder::RESERVE_FILE,
];

/// The figures' folder of a run (`world plot`).
pub const FIGURES_DIR: &str = "figures";

/// Whether two paths name the same existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// The writers of one run.
pub struct RunOutput {
    pub dir: PathBuf,
    traj: Trajectory,
    leader: Option<CsvOut>,
    metrics: CsvOut,
    events: Option<CsvOut>,
    /// Every file of the run (the above and those joined), written together.
    group: WriteGroup,
    opts: LogOptions,
    decimals: usize,
    tbuf: String,
    /// The summary as of the last step every file was written at.
    written: Option<Summary>,
    /// The write that failed: nothing more is written but the summary.
    failed: Option<String>,
    reserve: folder::Reserve,
}

/// Robot i's logged state: its id, then x, y, θ, v, ω, τ_R, τ_L.
fn robot_row(w: &World, torques: &[Torque], i: usize) -> (u32, [f64; 7]) {
    let s = &w.robots[i];
    let t = torques[i];
    (
        w.scenario.ids[i],
        [s.x, s.y, s.theta, s.v, s.omega, t[0], t[1]],
    )
}

/// Every active robot's state at t_k (`t` as written) into the trajectory
/// file of the CSV, bincode or compact log (MCAP logs its own way).
fn log_robots(traj: &mut Trajectory, t: &str, w: &World, torques: &[Torque]) -> Result<()> {
    let active = || (0..w.n()).filter(|&i| w.active[i]);
    match traj {
        Trajectory::Csv(c) => {
            for i in active() {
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
            // the bytes bincode would write of a BinStep (bin_step's test)
            let robots: Vec<usize> = active().collect();
            f.append(|buf| bin_step::encode(buf, w.k, &robots, |i| robot_row(w, torques, i)));
        }
        Trajectory::Mcap(_) => {}
        Trajectory::Compact(c) => c.step(w.k, active().map(|i| robot_row(w, torques, i))),
    }
    Ok(())
}

impl RunOutput {
    pub fn create(dir: &Path, world: &World, opts: LogOptions) -> Result<Self> {
        let sc = &world.scenario;
        let decimals = t_decimals(sc.step);
        let every = opts.every.max(1);
        // the reserve first: what the run writes must leave room for it
        let reserve = folder::Reserve::take(dir);
        let mut group = WriteGroup::default();
        let traj = match opts.format {
            TrajectoryFormat::Csv => {
                let mut c = csv_out_headed::<TrajectoryRow<&str>>(&dir.join("trajectory.csv"))?;
                group.join(c.block_file()?);
                Trajectory::Csv(Box::new(c))
            }
            TrajectoryFormat::Bincode => {
                let mut f = BlockFile::create(&dir.join("trajectory.bin"))?;
                let h = BinHeader {
                    magic: BIN_MAGIC,
                    version: BIN_VERSION,
                    step: sc.step,
                    t_decimals: decimals as u32,
                    ids: sc.ids.clone(),
                };
                let cfg = bincode::config::standard();
                bincode::serde::encode_into_std_write(&h, &mut f, cfg)?;
                let plan = BinPlan {
                    steps: sc.steps,
                    every,
                };
                bincode::serde::encode_into_std_write(plan, &mut f, cfg)?;
                f.write_out()?;
                group.join(f.clone());
                Trajectory::Bin(f)
            }
            TrajectoryFormat::Compact => {
                let h = compact::CompactHeader {
                    magic: compact::COMPACT_MAGIC,
                    version: compact::COMPACT_VERSION,
                    step: sc.step,
                    t_decimals: decimals as u32,
                    ids: sc.ids.clone(),
                    steps: sc.steps,
                    every,
                };
                let c = compact::CompactOut::create(&dir.join(compact::COMPACT_FILE), &h)?;
                group.join(c.block_file());
                Trajectory::Compact(Box::new(c))
            }
            TrajectoryFormat::Mcap => {
                Trajectory::Mcap(Some(Box::new(mcap_out::McapRun::create(dir, sc, every)?)))
            }
        };
        let leader = match sc.leader {
            Some(_) => {
                let mut c = csv_out_headed::<LeaderRow>(&dir.join("leader.csv"))?;
                group.join(c.block_file()?);
                Some(c)
            }
            None => None,
        };
        let mut metrics = csv_out_headed::<StepMetrics>(&dir.join("metrics.csv"))?;
        group.join(metrics.block_file()?);
        Ok(Self {
            dir: dir.to_owned(),
            traj,
            leader,
            metrics,
            events: None,
            group,
            opts: LogOptions { every, ..opts },
            decimals,
            tbuf: String::new(),
            written: None,
            failed: None,
            reserve,
        })
    }

    /// Starts the run's write guard ([`guard`]): `exe` is the world
    /// binary, `lock` the folder's lock, which the guard holds too until
    /// it exits. A guard that cannot start is warned about; the run goes
    /// on without it.
    pub fn start_guard(&mut self, exe: &Path, lock: &folder::FolderLock) {
        match lock
            .share()
            .and_then(|l| guard::Guard::spawn(exe, &self.dir, l))
        {
            Ok(g) => self.group.guard(g),
            Err(e) => eprintln!(
                "warning: cannot start the write guard of {} ({e}): a kill of the world may leave its files one write apart",
                self.dir.display()
            ),
        }
    }

    /// Test hook (`world run --test-kill-mid-write`): the world kills
    /// itself with SIGKILL between the first two files of its n-th group
    /// write, as a kill on a loaded machine can.
    pub fn kill_mid_write(&mut self, n: u64) {
        self.group.kill_mid_write(n);
    }

    /// Adds a file another part writes in whole steps (`latency.csv`): from
    /// now on it is written with the others.
    pub fn join(&mut self, files: impl IntoIterator<Item = BlockFile>) {
        for f in files {
            self.group.join(f);
        }
    }

    /// Logs step k: every robot's state at t_k with its torque, the leader,
    /// the metrics (gathered: [`RunOutput::commit`] writes them out).
    pub fn step(&mut self, w: &World, torques: &[Torque], m: &StepMetrics) -> Result<()> {
        use std::fmt::Write as _;
        self.tbuf.clear();
        write!(self.tbuf, "{:.*}", self.decimals, w.t()).ok();
        let t = self.tbuf.as_str();
        if let Trajectory::Mcap(Some(x)) = &mut self.traj {
            x.step(w, torques, m, w.k.is_multiple_of(self.opts.every))?;
        } else if w.k.is_multiple_of(self.opts.every) {
            log_robots(&mut self.traj, t, w, torques)?;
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
        self.end_step()?;
        Ok(())
    }

    /// Starts `events.csv` (multi-process runs have one even if nothing
    /// happens).
    pub fn open_events(&mut self) -> Result<()> {
        if self.events.is_none() {
            let file = BlockFile::create(&self.dir.join("events.csv"))?;
            let mut c = block::headed(file, ["step", "t", "kind", "robot", "detail"])?;
            self.group.join(c.block_file()?);
            self.events = Some(c);
        }
        Ok(())
    }

    /// Logs an event.
    pub fn event(&mut self, e: &crate::report::Event) -> Result<()> {
        self.open_events()?;
        if let Some(c) = &mut self.events {
            c.serialize(e)?;
        }
        if let Trajectory::Mcap(Some(x)) = &mut self.traj {
            x.event(e)?;
        }
        Ok(())
    }

    /// The end of a step in every file (what is gathered is whole steps).
    fn end_step(&mut self) -> std::io::Result<()> {
        if let Some(e) = &mut self.events {
            e.end_step()?;
        }
        match &mut self.traj {
            Trajectory::Csv(c) => c.end_step()?,
            Trajectory::Bin(f) => f.mark(),
            // marked when its frame is written; the MCAP is no block file
            Trajectory::Compact(_) | Trajectory::Mcap(_) => {}
        }
        if let Some(l) = &mut self.leader {
            l.end_step()?;
        }
        self.metrics.end_step()
    }

    /// At a step boundary, with `summary` as of that step: when any file is
    /// due (a full block, or [`COMMIT_EVERY`] since the last write), or
    /// `force`, writes every file out, then `summary.json`; so after a kill
    /// every file ends at the same step and the summary says which one.
    ///
    /// A failed write cuts every file back to the last step they were all
    /// written at and names the file; nothing more is written then but the
    /// summary ([`RunOutput::finish`]).
    pub fn commit(&mut self, summary: &Summary, force: bool) -> Result<(), WriteError> {
        if self.failed.is_some() {
            return Ok(());
        }
        self.end_step().map_err(|source| WriteError {
            path: self.dir.clone(),
            source,
        })?;
        let compact = match &mut self.traj {
            Trajectory::Compact(c) => Some(c),
            _ => None,
        };
        let due = force || self.group.due() || compact.as_ref().is_some_and(|c| c.full());
        // the first summary as soon as it can say what the files hold
        let first = self.written.is_none()
            && !self.group.pending()
            && !compact.as_ref().is_some_and(|c| c.pending());
        if !(due || first) {
            return Ok(());
        }
        // the steps gathered since the last write become one zstd frame
        if let Some(c) = compact {
            c.flush().inspect_err(|e| {
                self.failed = Some(e.to_string());
            })?;
        }
        // the summary is staged before the files are written and renamed
        // into place right after them: a kill between the two (one rename
        // call) leaves it one write behind, which the guard mends
        let text = summary::text(&self.dir, summary, None).inspect_err(|e| {
            self.failed = Some(e.to_string());
        })?;
        let staged = summary::stage(&self.dir, &text).inspect_err(|e| {
            self.failed = Some(e.to_string());
        });
        let wrote = self.group.commit(due).inspect_err(|e| {
            self.failed = Some(e.to_string());
        });
        if let Err(e) = wrote {
            if let Ok(tmp) = &staged {
                let _ = std::fs::remove_file(tmp);
            }
            return Err(e);
        }
        // (the files hold this step whether or not its summary can be
        // written: the failure's summary will say it)
        self.written = Some(summary.clone());
        self.group.end(text.as_bytes());
        summary::publish(&self.dir, &staged?).inspect_err(|e| {
            self.failed = Some(e.to_string());
        })
    }

    /// The write that failed, if one did.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// Writes what is left and the summary. After a failed write, the
    /// summary is the one of the last step every file holds, marked not
    /// completed, with the error (room for it was kept).
    pub fn finish(&mut self, summary: &Summary) -> Result<()> {
        let mut r = self.commit(summary, true).map_err(anyhow::Error::from);
        if let Trajectory::Mcap(m) = &mut self.traj {
            if let Some(Err(e)) = m.take().map(|m| m.finish()) {
                r = r.and(Err(e.into()));
            }
        }
        self.reserve.release();
        let done = match self.failed.clone() {
            None => r,
            Some(err) => self.failure_summary(summary, &err),
        };
        // the run's files are final: the guard has nothing to mend
        self.group.done();
        done
    }

    /// Writes the summary of a run whose writing failed with `err`.
    fn failure_summary(&mut self, summary: &Summary, err: &str) -> Result<()> {
        let mut s = self.written.clone().unwrap_or_else(|| summary.clone());
        s.completed = false;
        s.wall_seconds = summary.wall_seconds;
        s.processes.clone_from(&summary.processes);
        let text = summary::text(&self.dir, &s, Some(err))?;
        self.group.end(text.as_bytes());
        summary::write(&self.dir, &text)?;
        Ok(())
    }
}

/// Writes `summary.json` (atomically: a temporary file renamed into place).
pub fn write_summary(dir: &Path, summary: &Summary) -> Result<()> {
    Ok(summary::write(dir, &summary::text(dir, summary, None)?)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flock-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn every_file_of_a_run_is_written_at_the_same_step() {
        let d = tmp("sync");
        let sc = flock_transport::load_scenario(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch7.toml"),
        )
        .unwrap();
        let w = World::new(sc);
        let mut o = RunOutput::create(&d, &w, LogOptions::default()).unwrap();
        let mut w = w;
        let mut obs = crate::observe::Observer::new(&w, "test");
        let torques = vec![[0.0, 0.0]; w.n()];
        let mut last = (0, 0, 0);
        for _ in 0..300 {
            w.sense(|_, _, _| {});
            let m = obs.observe(&w);
            o.step(&w, &torques, &m).unwrap();
            o.commit(&obs.summary, false).unwrap();
            w.integrate(&torques).unwrap();
            let count = |f: &str| std::fs::read_to_string(d.join(f)).unwrap().lines().count();
            let now = (
                count("trajectory.csv"),
                count("metrics.csv"),
                count("leader.csv"),
            );
            if now != last {
                // whole steps, the same number in every file
                let steps = now.1.saturating_sub(1);
                assert_eq!(now.0.saturating_sub(1), 10 * steps);
                assert_eq!(now.2.saturating_sub(1), steps);
                // and the summary says which step that is
                if steps > 0 {
                    let text = std::fs::read_to_string(d.join("summary.json")).unwrap();
                    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
                    assert_eq!(s["last_step"], steps as u64 - 1, "{text}");
                }
                last = now;
            }
        }
        assert!(last.1 > 1, "nothing was written in 300 steps");
        std::fs::remove_dir_all(d).ok();
    }
}
