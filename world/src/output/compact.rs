//! `trajectory.zst` (`--log-format compact`): the trajectory as f32 columns
//! in zstd frames, read back by `world export`.
//!
//! The file is a valid multi-frame zstd file (`zstd -d` opens it). Its
//! first frame holds the header (bincode: [`CompactHeader`]); each further
//! frame holds the whole steps gathered since the last write of the run's
//! files (about 100 ms of them), so a kill leaves whole frames and at most
//! one torn last frame, which the reader reports. One step, uncompressed:
//!
//! ```text
//! k: u64 LE, n: u32 LE, then n ids (u32) and the seven columns
//! x, y, θ, v, ω, τ_R, τ_L (f32), each column stored as its 4 byte planes
//! (every value's byte 0, then every byte 1, …)
//! ```
//!
//! The planes put the bytes that change slowly (sign, exponent, high
//! mantissa) next to each other, which is what lets zstd shrink float
//! columns (XOR with the step before gained 1 % more: not done). f32 keeps
//! about 7 significant digits: 10 µm at 100 m, 1e-7 rad of θ.

use super::block::{BlockFile, CsvOut, WriteError};
use super::export::{export_steps, open_log_file, ExportError, Exported, StepLog};
use std::io::{self, Read, Write};
use std::path::Path;

pub const COMPACT_FILE: &str = "trajectory.zst";
pub const COMPACT_MAGIC: [u8; 8] = *b"FLOCKZST";
pub const COMPACT_VERSION: u32 = 1;
/// zstd level: 3 (zstd's default) writes ~300 MB/s on one core.
const LEVEL: i32 = 3;
/// Steps gathered beyond this many bytes go out as a frame at once.
const MAX_CHUNK: usize = 8 << 20;
const COLUMNS: usize = 7;

/// First frame of `trajectory.zst`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct CompactHeader {
    pub magic: [u8; 8],
    pub version: u32,
    /// The control period h [s].
    pub step: f64,
    pub t_decimals: u32,
    pub ids: Vec<u32>,
    /// The scenario's K (t_0 … t_K) and `--log-every`.
    pub steps: u64,
    pub every: u64,
}

/// Gathers steps and writes them as zstd frames into a [`BlockFile`].
pub struct CompactOut {
    file: BlockFile,
    chunk: Vec<u8>,
    cols: Vec<[f32; COLUMNS]>,
    ids: Vec<u32>,
}

impl CompactOut {
    pub fn create(path: &Path, header: &CompactHeader) -> anyhow::Result<Self> {
        let mut file = BlockFile::create(path)?;
        let raw = bincode::serde::encode_to_vec(header, bincode::config::standard())?;
        file.write_all(&zstd::bulk::compress(&raw, LEVEL)?)?;
        file.mark();
        file.write_out()?;
        Ok(Self {
            file,
            chunk: Vec::new(),
            cols: Vec::new(),
            ids: Vec::new(),
        })
    }

    pub fn block_file(&self) -> BlockFile {
        self.file.clone()
    }

    /// Adds step `k`: (id, [x, y, θ, v, ω, τ_R, τ_L]) of every robot logged.
    pub fn step(&mut self, k: u64, rows: impl Iterator<Item = (u32, [f64; COLUMNS])>) {
        self.ids.clear();
        self.cols.clear();
        for (id, r) in rows {
            self.ids.push(id);
            self.cols.push(r.map(|v| v as f32));
        }
        let n = self.ids.len();
        self.chunk.extend_from_slice(&k.to_le_bytes());
        self.chunk.extend_from_slice(&(n as u32).to_le_bytes());
        for b in 0..4 {
            self.chunk
                .extend(self.ids.iter().map(|v| v.to_le_bytes()[b]));
        }
        for c in 0..COLUMNS {
            for b in 0..4 {
                self.chunk
                    .extend(self.cols.iter().map(|r| r[c].to_le_bytes()[b]));
            }
        }
    }

    /// Whether the gathered steps should go out now, whatever the others.
    pub fn full(&self) -> bool {
        self.chunk.len() >= MAX_CHUNK
    }

    pub fn pending(&self) -> bool {
        !self.chunk.is_empty()
    }

    /// Compresses the gathered steps into one frame of the file (written
    /// out with the run's other files).
    pub fn flush(&mut self) -> Result<(), WriteError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let path = self.file.path();
        let err = |source| WriteError { path, source };
        let frame = zstd::bulk::compress(&self.chunk, LEVEL);
        self.chunk.clear();
        frame.and_then(|f| self.file.write_all(&f)).map_err(err)?;
        self.file.mark();
        Ok(())
    }
}

/// Opens `trajectory.zst` and reads its header (checked: magic, version).
fn open_log(dir: &Path) -> Result<(impl Read, CompactHeader), ExportError> {
    let path = dir.join(COMPACT_FILE);
    let f = open_log_file(&path)?;
    let mut r = zstd::stream::read::Decoder::new(f)
        .map_err(|e| ExportError::Other(format!("{}: {e}", path.display())))?;
    let h: CompactHeader =
        bincode::serde::decode_from_std_read(&mut r, bincode::config::standard())
            .map_err(|_| ExportError::BadHeader(path.clone()))?;
    if h.magic != COMPACT_MAGIC {
        return Err(ExportError::BadHeader(path));
    }
    if h.version != COMPACT_VERSION {
        return Err(ExportError::OtherVersion {
            path,
            version: h.version,
        });
    }
    Ok((r, h))
}

/// Reads step record number `steps` (of step `want`, of at most `robots`
/// robots) into `buf`: `(k, n)`, `None` at the clean end of the file, or
/// why the file is damaged there.
fn read_record(
    r: &mut impl Read,
    robots: usize,
    steps: u64,
    want: u64,
    buf: &mut Vec<u8>,
) -> Result<Option<(u64, usize)>, String> {
    let torn = || format!("its last frame is torn (step record {steps})");
    let mut head = [0u8; 12];
    match read_full(r, &mut head) {
        Ok(0) => return Ok(None),
        Ok(12) => {}
        Ok(_) | Err(_) => return Err(torn()),
    }
    let k = u64::from_le_bytes(head[..8].try_into().expect("8 bytes"));
    let n = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) as usize;
    if n > robots {
        return Err(format!(
            "step record {steps} has {n} robots, the run {robots}"
        ));
    }
    buf.resize(n * 4 * (1 + COLUMNS), 0);
    if !matches!(read_full(r, buf), Ok(m) if m == buf.len()) {
        return Err(torn());
    }
    if k != want {
        return Err(format!("record {steps} is of step {k}, not {want}"));
    }
    Ok(Some((k, n)))
}

/// The rows of step `k` (`n` robots, their planes in `buf`); `t` is scratch.
fn write_step(
    c: &mut CsvOut,
    t: &mut String,
    h: &CompactHeader,
    k: u64,
    n: usize,
    buf: &[u8],
) -> anyhow::Result<()> {
    let word = |plane: usize, i: usize| {
        let at = |b: usize| buf[(plane * 4 + b) * n + i];
        [at(0), at(1), at(2), at(3)]
    };
    use std::fmt::Write as _;
    t.clear();
    write!(t, "{:.*}", h.t_decimals as usize, k as f64 * h.step).ok();
    for i in 0..n {
        let col = |j: usize| f32::from_le_bytes(word(1 + j, i));
        c.serialize(CompactRow {
            t: t.as_str(),
            id: u32::from_le_bytes(word(0, i)),
            x: col(0),
            y: col(1),
            theta: col(2),
            v: col(3),
            omega: col(4),
            tau_r: col(5),
            tau_l: col(6),
        })?;
    }
    Ok(())
}

/// `trajectory.zst` past its header, with the bytes of the last record read.
struct CompactLog<R> {
    r: R,
    h: CompactHeader,
    buf: Vec<u8>,
}

impl<R: Read> StepLog for CompactLog<R> {
    /// The record's step and number of robots (its planes in `buf`).
    type Record = (u64, usize);

    fn record(&mut self, steps: u64, want: u64) -> Result<Option<(u64, usize)>, String> {
        read_record(&mut self.r, self.h.ids.len(), steps, want, &mut self.buf)
    }

    fn write_step(
        &self,
        c: &mut CsvOut,
        t: &mut String,
        (k, n): (u64, usize),
    ) -> anyhow::Result<()> {
        write_step(c, t, &self.h, k, n, &self.buf)
    }
}

/// Turns `trajectory.zst` into `trajectory.csv` (the f32 values, printed
/// shortest), whole steps only.
pub fn export(dir: &Path) -> Result<Exported, ExportError> {
    let (r, h) = open_log(dir)?;
    let every = h.every.max(1);
    let expected = Some(h.steps / every + 1);
    let log = CompactLog {
        r,
        h,
        buf: Vec::new(),
    };
    export_steps(dir, log, every, expected)
}

/// `trajectory.csv`'s row with the log's f32 values (printed shortest).
#[derive(serde::Serialize)]
struct CompactRow<'a> {
    t: &'a str,
    id: u32,
    x: f32,
    y: f32,
    theta: f32,
    v: f32,
    omega: f32,
    tau_r: f32,
    tau_l: f32,
}

/// Reads until `buf` is full or the stream ends; the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(m) => got += m,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}
