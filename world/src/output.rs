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
//! - `summary.json` is written at the end, atomically (renamed into place).

use crate::engine::World;
use crate::observe::{StepMetrics, Summary};
use anyhow::{bail, Context, Result};
use flock::model::Torque;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{self, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Bytes gathered before a block is written out.
const BLOCK: usize = 64 * 1024;

/// Wall time after which gathered bytes are written out at the next step
/// boundary even if the block is not full.
pub const COMMIT_EVERY: Duration = Duration::from_millis(100);

/// The page size the kernel cuts an interrupted `write()` at (4 KiB, or a
/// multiple of it: staying within 4 KiB is safe for larger pages too).
const PAGE: u64 = 4096;

struct Inner {
    file: File,
    /// Bytes gathered, not yet written.
    buf: Vec<u8>,
    /// Step boundaries within `buf` (ascending).
    marks: Vec<usize>,
    /// Whether the records are newline-terminated rows (CSV), so that a step
    /// longer than a page can be cut at its rows.
    rows: bool,
    /// Bytes written to the file so far (its length).
    pos: u64,
    last_write: Instant,
}

/// A file written in whole steps, in blocks (see the module's notes).
/// Cloning gives another handle on the same buffer (one for the csv writer,
/// one to commit).
#[derive(Clone)]
pub struct BlockFile {
    inner: std::rc::Rc<std::cell::RefCell<Inner>>,
}

impl BlockFile {
    pub fn create(path: &Path) -> Result<Self> {
        Self::create_with(path, false)
    }

    fn create_with(path: &Path, rows: bool) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            inner: std::rc::Rc::new(std::cell::RefCell::new(Inner {
                file,
                buf: Vec::with_capacity(2 * BLOCK),
                marks: Vec::new(),
                rows,
                pos: 0,
                last_write: Instant::now(),
            })),
        })
    }

    /// Marks the end of a step in the gathered bytes: a write ends there.
    pub fn mark(&self) {
        let mut g = self.inner.borrow_mut();
        let n = g.buf.len();
        if n > 0 && g.marks.last() != Some(&n) {
            g.marks.push(n);
        }
    }

    /// Whether the gathered bytes should go out now: a full block, or the
    /// last write is [`COMMIT_EVERY`] old.
    pub fn due(&self) -> bool {
        let g = self.inner.borrow();
        g.buf.len() >= BLOCK || (!g.buf.is_empty() && g.last_write.elapsed() >= COMMIT_EVERY)
    }

    /// Writes every gathered byte out (the end of the buffer must be a step
    /// boundary).
    pub fn write_out(&self) -> io::Result<()> {
        self.mark();
        let mut g = self.inner.borrow_mut();
        let Inner {
            file,
            buf,
            marks,
            rows,
            pos,
            last_write,
        } = &mut *g;
        for seg in segments(*pos, buf, marks, *rows) {
            file.write_all(&buf[seg.clone()])?;
            *pos += seg.len() as u64;
        }
        buf.clear();
        marks.clear();
        *last_write = Instant::now();
        Ok(())
    }

    /// At a step boundary: writes the gathered bytes out if they are due
    /// ([`BlockFile::due`]), or if `force`.
    pub fn commit(&self, force: bool) -> io::Result<()> {
        self.mark();
        if (force && !self.inner.borrow().buf.is_empty()) || self.due() {
            self.write_out()?;
        }
        Ok(())
    }
}

/// How the bytes `buf`, about to be appended at file offset `pos`, are cut
/// into `write()` calls (see the module's notes): each call ends at a step
/// mark and stays within one page when it can; a step that straddles a page
/// boundary is one call, unless it is longer than a page, which is then cut
/// at its rows (`rows`), a straddling row being one call.
fn segments(pos: u64, buf: &[u8], marks: &[usize], rows: bool) -> Vec<Range<usize>> {
    let len = buf.len();
    let mut out = Vec::new();
    let mut start = 0usize;
    while start < len {
        let page_end = start + (PAGE - (pos + start as u64) % PAGE) as usize;
        if len <= page_end {
            out.push(start..len);
            break;
        }
        // marks after `start`: the first one past the page boundary ends
        // the step that straddles it
        let after = marks.partition_point(|&m| m <= start);
        let within = marks.partition_point(|&m| m <= page_end);
        let end = if within > after {
            // the last step that ends within this page
            marks[within - 1]
        } else {
            let step_end = marks.get(within).copied().unwrap_or(len);
            if step_end - start <= PAGE as usize || !rows {
                step_end
            } else if let Some(r) = buf[start..page_end].iter().rposition(|&b| b == b'\n') {
                start + r + 1
            } else {
                buf[page_end..step_end]
                    .iter()
                    .position(|&b| b == b'\n')
                    .map_or(step_end, |r| page_end + r + 1)
            }
        };
        out.push(start..end);
        start = end;
    }
    out
}

impl Write for BlockFile {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.inner.borrow_mut().buf.extend_from_slice(b);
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

    /// At a step boundary: writes the gathered rows out if they are due
    /// (a full block, or [`COMMIT_EVERY`] since the last write), or `force`.
    pub fn commit(&mut self, force: bool) -> io::Result<()> {
        commit(self, force)
    }

    /// Marks a step boundary (the rows so far are a whole step).
    fn end_step(&mut self) -> io::Result<()> {
        self.w.flush()?;
        self.file.mark();
        Ok(())
    }
}

/// A CSV file written in whole steps, in blocks.
pub fn csv_out(path: &Path) -> Result<CsvOut> {
    let file = BlockFile::create_with(path, true)?;
    Ok(CsvOut {
        w: csv::WriterBuilder::new().from_writer(file.clone()),
        file,
    })
}

/// [`csv_out`] for rows of type `T`, with the header written out at once:
/// a run that stops before its first step still leaves files that parse.
pub fn csv_out_headed<T: Serialize + Default>(path: &Path) -> Result<CsvOut> {
    headed(BlockFile::create_with(path, true)?, &header_of::<T>()?)
}

/// A CSV writer on `file` whose `header` is on disk before any row.
fn headed<I: AsRef<[u8]>>(file: BlockFile, header: impl IntoIterator<Item = I>) -> Result<CsvOut> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(file.clone());
    w.write_record(header)?;
    w.flush()?;
    file.write_out()?;
    Ok(CsvOut { w, file })
}

/// The CSV header serde gives rows of type `T` (their field names).
fn header_of<T: Serialize + Default>() -> Result<csv::StringRecord> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(T::default())?;
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rd = csv::Reader::from_reader(&bytes[..]);
    Ok(rd.headers()?.clone())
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
    Csv(Box<CsvOut>),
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

/// What a run writes into its folder: `--force` removes these (and only
/// these) first, so that nothing of an earlier run is left to be mistaken
/// for this one's (an old `leader.csv` would be plotted into a flock
/// without a leader).
pub const RUN_FILES: &[&str] = &[
    "trajectory.csv",
    "trajectory.bin",
    "leader.csv",
    "metrics.csv",
    "events.csv",
    "summary.json",
    "latency.json",
    "latency.csv",
    "scenario.toml",
];

/// The figures' folder of a run (`world plot`).
pub const FIGURES_DIR: &str = "figures";

/// Makes `dir` ready for a run's files: created if missing, refused if not
/// empty (unless `force`: then the files of an earlier run, [`RUN_FILES`]
/// and [`FIGURES_DIR`], are removed, except `keep`), and probed for writing.
pub fn prepare_run_dir(dir: &Path, force: bool, keep: Option<&Path>) -> Result<()> {
    prepare_dir(dir, force)?;
    if !force {
        return Ok(());
    }
    for f in RUN_FILES {
        let p = dir.join(f);
        if !p.exists() || keep.is_some_and(|k| same_file(k, &p)) {
            continue;
        }
        std::fs::remove_file(&p)
            .with_context(|| format!("--force: cannot remove the old {}", p.display()))?;
    }
    let figs = dir.join(FIGURES_DIR);
    if figs.is_dir() {
        std::fs::remove_dir_all(&figs)
            .with_context(|| format!("--force: cannot remove the old {}", figs.display()))?;
    }
    Ok(())
}

/// Whether two paths name the same existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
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
            TrajectoryFormat::Csv => {
                Trajectory::Csv(Box::new(csv_out_headed::<TrajectoryRow<&str>>(
                    &dir.join("trajectory.csv"),
                )?))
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
                bincode::serde::encode_into_std_write(&h, &mut f, bincode::config::standard())?;
                Trajectory::Bin(f)
            }
        };
        let leader = match sc.leader {
            Some(_) => Some(csv_out_headed::<LeaderRow>(&dir.join("leader.csv"))?),
            None => None,
        };
        Ok(Self {
            dir: dir.to_owned(),
            traj,
            leader,
            metrics: csv_out_headed::<crate::observe::StepMetrics>(&dir.join("metrics.csv"))?,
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
        if w.k.is_multiple_of(self.opts.every) {
            match &mut self.traj {
                Trajectory::Csv(c) => {
                    // i indexes the robots, their activity, ids and torques
                    #[allow(clippy::needless_range_loop)]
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
            self.events = Some(headed(file, ["step", "t", "kind", "robot", "detail"])?);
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

    /// At the end of a step: every file marks it; when any file is due (or
    /// `force`) they are all written out, so that after a kill every file
    /// ends at the same step (but for a kill during these few writes).
    fn commit(&mut self, force: bool) -> io::Result<()> {
        let mut files: Vec<BlockFile> = Vec::with_capacity(4);
        if let Some(e) = &mut self.events {
            e.end_step()?;
            files.push(e.file.clone());
        }
        match &mut self.traj {
            Trajectory::Csv(c) => {
                c.end_step()?;
                files.push(c.file.clone());
            }
            Trajectory::Bin(f) => {
                f.mark();
                files.push(f.clone());
            }
        }
        if let Some(l) = &mut self.leader {
            l.end_step()?;
            files.push(l.file.clone());
        }
        self.metrics.end_step()?;
        files.push(self.metrics.file.clone());
        if force || files.iter().any(BlockFile::due) {
            for f in &files {
                f.write_out()?;
            }
        }
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Steps of rows, as bytes, with the step marks.
    fn steps_of(rows: &[Vec<usize>]) -> (Vec<u8>, Vec<usize>) {
        let mut buf = Vec::new();
        let mut marks = Vec::new();
        for step in rows {
            for &len in step {
                buf.extend(std::iter::repeat_n(b'x', len.max(1) - 1));
                buf.push(b'\n');
            }
            marks.push(buf.len());
        }
        (buf, marks)
    }

    fn page(pos: u64, at: usize) -> u64 {
        (pos + at as u64) / PAGE
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

        /// Every write ends at a step (or, in a step longer than a page, at
        /// a row) and crosses no page boundary unless it is one straddling
        /// step no longer than a page, or one row.
        #[test]
        fn writes_end_at_steps_and_stay_within_pages(
            pos in 0u64..20_000,
            rows in proptest::collection::vec(proptest::collection::vec(1usize..300, 1..40), 1..60),
        ) {
            let (buf, marks) = steps_of(&rows);
            let segs = segments(pos, &buf, &marks, true);
            let mut at = 0;
            for s in &segs {
                prop_assert_eq!(s.start, at);
                prop_assert!(s.end > s.start);
                at = s.end;
                let step_end = marks.binary_search(&s.end).is_ok();
                let row_end = buf[s.end - 1] == b'\n';
                prop_assert!(step_end || row_end);
                // the step this write belongs to
                let k = marks.partition_point(|&m| m <= s.start);
                let step_start = if k == 0 { 0 } else { marks[k - 1] };
                let long_step = marks[k] - step_start > PAGE as usize;
                if !long_step {
                    prop_assert!(step_end, "a short step is written whole: {s:?}");
                }
                if page(pos, s.start) != page(pos, s.end - 1) {
                    let one_step = !marks.iter().any(|&m| m > s.start && m < s.end)
                        && s.len() <= PAGE as usize;
                    let one_row = !buf[s.start..s.end - 1].contains(&b'\n');
                    prop_assert!(one_step || one_row, "{s:?} crosses a page");
                }
            }
            prop_assert_eq!(at, buf.len());
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flock-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_block_goes_out_when_full_or_after_100_ms() {
        let d = tmp("timer");
        let p = d.join("f.csv");
        let t = Instant::now();
        let mut c = csv_out(&p).unwrap();
        c.serialize(("a", 1)).unwrap();
        c.commit(false).unwrap();
        if t.elapsed() < COMMIT_EVERY {
            assert_eq!(std::fs::metadata(&p).unwrap().len(), 0, "written too early");
        }
        std::thread::sleep(COMMIT_EVERY + Duration::from_millis(20));
        c.serialize(("b", 2)).unwrap();
        c.commit(false).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,1\nb,2\n");
        // a full block goes out at once
        for k in 0..10_000 {
            c.serialize(("c", k)).unwrap();
        }
        c.commit(false).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.ends_with("c,9999\n"), "{}", text.len());
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn every_file_of_a_run_is_written_at_the_same_step() {
        let d = tmp("sync");
        let sc = flock::Scenario::load(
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
                last = now;
            }
        }
        assert!(last.1 > 1, "nothing was written in 300 steps");
        std::fs::remove_dir_all(d).ok();
    }
}
