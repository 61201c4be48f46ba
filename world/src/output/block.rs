//! Files written in whole steps, in blocks (see the notes of
//! [`crate::output`]), and the group that writes every file of a run at the
//! same step boundary, telling the run's write guard.

use super::guard::Guard;
use anyhow::Result;
use serde::Serialize;
use std::fs::File;
use std::io::{self, Seek, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Bytes gathered before a block is written out.
pub(crate) const BLOCK: usize = 64 * 1024;

/// Wall time after which gathered bytes are written out at the next step
/// boundary even if the block is not full.
pub const COMMIT_EVERY: Duration = Duration::from_millis(100);

/// The page size the kernel cuts an interrupted `write()` at (4 KiB, or a
/// multiple of it: staying within 4 KiB is safe for larger pages too).
const PAGE: u64 = 4096;

struct Inner {
    file: File,
    path: PathBuf,
    /// Bytes gathered, not yet written.
    buf: Vec<u8>,
    /// Step boundaries within `buf` (ascending).
    marks: Vec<usize>,
    /// Whether the records are newline-terminated rows (CSV), so that a step
    /// longer than a page can be cut at its rows.
    rows: bool,
    /// Bytes written to the file so far (its length).
    pos: u64,
    /// The length at the last step every file of the group was written to.
    settled: u64,
    /// Written out by its group ([`WriteGroup`]) only.
    grouped: bool,
    last_write: Instant,
}

/// A file written in whole steps, in blocks (see the module's notes).
/// Cloning gives another handle on the same buffer (one for the csv writer,
/// one to commit).
#[derive(Clone)]
pub struct BlockFile {
    inner: std::rc::Rc<std::cell::RefCell<Inner>>,
}

/// A write that failed, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

impl BlockFile {
    pub fn create(path: &Path) -> Result<Self> {
        Self::create_with(path, false)
    }

    pub(crate) fn create_with(path: &Path, rows: bool) -> Result<Self> {
        let file = File::create(path).map_err(|source| WriteError {
            path: path.to_owned(),
            source,
        })?;
        Ok(Self {
            inner: std::rc::Rc::new(std::cell::RefCell::new(Inner {
                file,
                path: path.to_owned(),
                buf: Vec::with_capacity(2 * BLOCK),
                marks: Vec::new(),
                rows,
                pos: 0,
                settled: 0,
                grouped: false,
                last_write: Instant::now(),
            })),
        })
    }

    /// The file's path.
    pub fn path(&self) -> PathBuf {
        self.inner.borrow().path.clone()
    }

    /// Appends to the gathered bytes with `put` (one borrow for a whole
    /// record, instead of one `write` per field).
    pub(crate) fn append(&self, put: impl FnOnce(&mut Vec<u8>)) {
        put(&mut self.inner.borrow_mut().buf);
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
    pub fn write_out(&self) -> Result<(), WriteError> {
        self.mark();
        let mut g = self.inner.borrow_mut();
        let Inner {
            file,
            path,
            buf,
            marks,
            rows,
            pos,
            settled,
            grouped,
            last_write,
        } = &mut *g;
        for seg in segments(*pos, buf, marks, *rows) {
            file.write_all(&buf[seg.clone()])
                .map_err(|source| WriteError {
                    path: path.clone(),
                    source,
                })?;
            *pos += seg.len() as u64;
        }
        buf.clear();
        marks.clear();
        *last_write = Instant::now();
        if !*grouped {
            *settled = *pos;
        }
        Ok(())
    }

    /// At a step boundary: writes the gathered bytes out if they are due
    /// ([`BlockFile::due`]), or if `force`. A file of a [`WriteGroup`] only
    /// marks the step: its group writes it.
    pub fn commit(&self, force: bool) -> Result<(), WriteError> {
        self.mark();
        if self.inner.borrow().grouped {
            return Ok(());
        }
        if (force && !self.inner.borrow().buf.is_empty()) || self.due() {
            self.write_out()?;
        }
        Ok(())
    }

    /// The file is as long as at the last step its group wrote whole.
    fn settle(&self) {
        let mut g = self.inner.borrow_mut();
        g.settled = g.pos;
    }

    /// Cuts the file back to the last step its group wrote whole and drops
    /// what is gathered (after a failed write: the disk is full, …).
    fn roll_back(&self) -> io::Result<()> {
        let mut g = self.inner.borrow_mut();
        let Inner {
            file,
            buf,
            marks,
            pos,
            settled,
            ..
        } = &mut *g;
        buf.clear();
        marks.clear();
        // (a write cut short may have left more than `pos` says)
        if file.metadata()?.len() != *settled {
            file.set_len(*settled)?;
        }
        file.seek(io::SeekFrom::Start(*settled))?;
        *pos = *settled;
        Ok(())
    }
}

/// The files of one run, written out together at step boundaries, so that
/// after a kill, or a failed write, every file ends at the same step (a
/// kill between two files' writes is mended by the run's [`Guard`]).
#[derive(Default)]
pub struct WriteGroup {
    files: Vec<BlockFile>,
    /// The run's write guard, told of every group write.
    guard: Option<Guard>,
    /// Group writes so far.
    writes: u64,
    /// Test hook: the group write to die in the middle of.
    kill_at: Option<u64>,
}

impl WriteGroup {
    /// Adds a file: from now on only the group writes it.
    pub fn join(&mut self, f: BlockFile) {
        {
            let mut g = f.inner.borrow_mut();
            g.grouped = true;
            g.settled = g.pos;
        }
        watch(&mut self.guard, &f);
        self.files.push(f);
    }

    /// Hands the group's files to `guard`, which is told of every group
    /// write from now on.
    pub fn guard(&mut self, guard: Guard) {
        self.guard = Some(guard);
        for f in &self.files {
            watch(&mut self.guard, f);
        }
    }

    /// Test hook: SIGKILL between the first two files of the `n`-th write.
    pub fn kill_mid_write(&mut self, n: u64) {
        self.kill_at = Some(n);
    }

    /// At a step boundary (every file holds whole steps up to the same one):
    /// writes every file out when any is due, or `force`. Returns whether
    /// it wrote. On a failed write every file is cut back to the last step
    /// they were all written at, and the error names the file.
    pub fn commit(&mut self, force: bool) -> Result<bool, WriteError> {
        for f in &self.files {
            f.mark();
        }
        if !(force || self.files.iter().any(BlockFile::due)) {
            return Ok(false);
        }
        let lens: Vec<u64> = self
            .files
            .iter()
            .map(|f| f.inner.borrow().settled)
            .collect();
        tell(&mut self.guard, |g| g.begin(&lens));
        self.writes += 1;
        for (i, f) in self.files.iter().enumerate() {
            if let Err(e) = f.write_out() {
                self.roll_back();
                return Err(e);
            }
            if i == 0 && self.kill_at == Some(self.writes) {
                // SAFETY: raise(3) on this process (the test hook).
                unsafe { libc::raise(libc::SIGKILL) };
            }
        }
        for f in &self.files {
            f.settle();
        }
        Ok(true)
    }

    /// After a group write (or with nothing to write): `summary` is the
    /// `summary.json` about to be published, which the files agree with.
    pub fn end(&mut self, summary: &[u8]) {
        tell(&mut self.guard, |g| g.end(summary));
    }

    /// The run's files are final: the guard exits doing nothing.
    pub fn done(&mut self) {
        tell(&mut self.guard, Guard::done);
        self.guard = None;
    }

    /// Whether any file is due ([`BlockFile::due`]).
    pub fn due(&self) -> bool {
        self.files.iter().any(BlockFile::due)
    }

    /// Whether any file has gathered bytes not written yet.
    pub fn pending(&self) -> bool {
        self.files.iter().any(|f| !f.inner.borrow().buf.is_empty())
    }

    /// Cuts every file back to the last step they were all written at.
    pub fn roll_back(&self) {
        for f in &self.files {
            if let Err(e) = f.roll_back() {
                eprintln!("warning: cannot cut {} back: {e}", f.path().display());
            }
        }
    }
}

/// Tells the guard what `what` sends; a guard that is gone (EPIPE) is
/// warned about once and the run goes on without it.
fn tell(guard: &mut Option<Guard>, what: impl FnOnce(&mut Guard) -> io::Result<()>) {
    if let Some(g) = guard {
        if let Err(e) = what(g) {
            eprintln!(
                "warning: the write guard (pid {}) is gone ({e}): a kill of the world may now leave its files one write apart",
                g.pid()
            );
            *guard = None;
        }
    }
}

/// Tells the guard of a file of the group.
fn watch(guard: &mut Option<Guard>, f: &BlockFile) {
    let g = f.inner.borrow();
    tell(guard, |guard| guard.watch(&g.path, &g.file));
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
    pub(crate) file: BlockFile,
}

impl CsvOut {
    pub fn serialize<S: Serialize>(&mut self, row: S) -> csv::Result<()> {
        self.w.serialize(row)
    }

    /// At a step boundary: writes the gathered rows out if they are due
    /// (a full block, or [`COMMIT_EVERY`] since the last write), or `force`;
    /// a file of a [`WriteGroup`] only marks the step.
    pub fn commit(&mut self, force: bool) -> Result<()> {
        self.w.flush()?;
        self.file.commit(force)?;
        Ok(())
    }

    /// Marks a step boundary (the rows so far are a whole step).
    pub(crate) fn end_step(&mut self) -> io::Result<()> {
        self.w.flush()?;
        self.file.mark();
        Ok(())
    }

    /// The file under the writer (to join a [`WriteGroup`]).
    pub fn block_file(&mut self) -> io::Result<BlockFile> {
        self.w.flush()?;
        Ok(self.file.clone())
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
pub(crate) fn headed<I: AsRef<[u8]>>(
    file: BlockFile,
    header: impl IntoIterator<Item = I>,
) -> Result<CsvOut> {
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
    fn a_failed_write_cuts_every_file_of_the_group_back_to_the_same_step() {
        let d = tmp("group");
        let (a, b) = (d.join("a.csv"), d.join("b.csv"));
        let mut ca = csv_out(&a).unwrap();
        let mut cb = csv_out(&b).unwrap();
        let mut g = WriteGroup::default();
        g.join(ca.block_file().unwrap());
        g.join(cb.block_file().unwrap());
        ca.serialize(("a", 0)).unwrap();
        cb.serialize(("b", 0)).unwrap();
        // grouped files do not write themselves
        ca.commit(true).unwrap();
        cb.end_step().unwrap();
        assert!(g.pending());
        assert_eq!(std::fs::metadata(&a).unwrap().len(), 0);
        assert!(g.commit(true).unwrap());
        ca.serialize(("a", 1)).unwrap();
        ca.end_step().unwrap();
        cb.serialize(("b", 1)).unwrap();
        cb.end_step().unwrap();
        // b's descriptor can no longer write: a was written, b fails
        let ro = File::open(&b).unwrap();
        let _ = std::mem::replace(&mut cb.file.inner.borrow_mut().file, ro);
        let e = g.commit(true).unwrap_err();
        assert_eq!(e.path, b);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "a,0\n");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "b,0\n");
        std::fs::remove_dir_all(d).ok();
    }
}
