//! The write guard: a tiny child process (`world guard <dir>`, hidden) that
//! outlives the world by microseconds and mends a group write a kill cut
//! in two (see the notes of [`crate::output`]).
//!
//! Nothing in a dying process can stop a SIGKILL from landing between the
//! writes of two files of one group: some files would end a write ahead of
//! the others. So the world tells its guard, over a pipe (the guard's
//! stdin), what it is about to do, and the guard, once the pipe is closed
//! without a `done`, puts the folder back the way the last whole group
//! left it:
//!
//! - `watch`: a file of the group (its path, dev and inode). The guard opens
//!   it at once and keeps it only if it is that very inode, so it can never
//!   cut another run's file;
//! - `begin`: before a group write, every file's length at the last step
//!   they were all written at;
//! - `end`: after every file of the group is written, the `summary.json`
//!   the world is about to publish (whole bytes);
//! - `done`: the run ended cleanly; nothing to do.
//!
//! At the end of the stream without `done`: a group begun and not ended is
//! cut back to its `begin` lengths (the summary on disk is the one before,
//! which says that step); after a whole `end`, `summary.json` is made that
//! frame's content (written and renamed into place). Either way the files
//! and the summary agree. Frames are a tag byte, a little-endian u32 length
//! and the payload: a frame the world did not finish writing is recognised
//! (the stream ends inside it) and counts as not sent.
//!
//! The guard ignores SIGINT, SIGTERM, SIGHUP and SIGPIPE (a Ctrl-C to the
//! process group must not end it before the world), and holds a descriptor
//! of the folder's lock (its stdout at start): the folder stays locked until
//! the guard too has exited, so no new world takes it before the repair.

use std::fs::File;
use std::io::{self, Read, Write};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

/// The hidden subcommand of the world binary that runs the guard.
pub const SUBCOMMAND: &str = "guard";

const WATCH: u8 = b'W';
const BEGIN: u8 = b'B';
const END: u8 = b'E';
const DONE: u8 = b'D';
/// Tag byte and payload length.
const HEADER: usize = 5;
/// The largest payload a guard accepts (a summary is a few KiB).
const MAX_PAYLOAD: usize = 16 << 20;

/// What the guard must not die of before the world.
const IGNORED: [libc::c_int; 4] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGPIPE];

/// How long the world waits for its guard to exit once told `done`.
const EXIT_WAIT: Duration = Duration::from_secs(2);

/// The running binary, to start the guard from: `/proc/self/exe` names it
/// even when its file was replaced since (a rebuild during a run).
pub fn own_exe() -> io::Result<PathBuf> {
    let proc_exe = Path::new("/proc/self/exe");
    if proc_exe.exists() {
        return Ok(proc_exe.to_owned());
    }
    std::env::current_exe()
}

/// The world's end of its guard: frames sent over the guard's stdin.
pub struct Guard {
    child: Child,
    pipe: Option<ChildStdin>,
    frame: Vec<u8>,
}

impl Guard {
    /// Starts `exe guard <dir>` with `lock` (a descriptor of the folder's
    /// lock) as its stdout and a pipe from this process as its stdin.
    pub fn spawn(exe: &Path, dir: &Path, lock: File) -> io::Result<Self> {
        use std::os::unix::process::CommandExt;
        let mut cmd = Command::new(exe);
        cmd.arg(SUBCOMMAND)
            .arg(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::from(lock))
            .stderr(Stdio::inherit());
        // SAFETY: only signal(2), async-signal-safe, between fork and exec;
        // ignored signals stay ignored across exec, so there is no moment
        // at which a Ctrl-C to the group ends the guard.
        unsafe {
            cmd.pre_exec(|| {
                ignore_signals();
                Ok(())
            });
        }
        let mut child = cmd.spawn()?;
        let pipe = child.stdin.take();
        Ok(Self {
            child,
            pipe,
            frame: Vec::with_capacity(4096),
        })
    }

    /// The guard's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends one frame (tag, payload) in one `write_all`.
    fn send(&mut self, tag: u8, payload: impl FnOnce(&mut Vec<u8>)) -> io::Result<()> {
        let pipe = self
            .pipe
            .as_mut()
            .ok_or_else(|| io::Error::from(io::ErrorKind::BrokenPipe))?;
        encode(&mut self.frame, tag, payload)?;
        pipe.write_all(&self.frame)
    }

    /// `watch`: `file`, open at `path`, is one of the group's.
    pub fn watch(&mut self, path: &Path, file: &File) -> io::Result<()> {
        let m = file.metadata()?;
        self.send(WATCH, |b| {
            b.extend_from_slice(&m.dev().to_le_bytes());
            b.extend_from_slice(&m.ino().to_le_bytes());
            b.extend_from_slice(path.as_os_str().as_bytes());
        })
    }

    /// `begin`: a group write starts; `lens` are the files' lengths (in the
    /// order they were watched) at the last step they were all written at.
    pub fn begin(&mut self, lens: &[u64]) -> io::Result<()> {
        self.send(BEGIN, |b| {
            for l in lens {
                b.extend_from_slice(&l.to_le_bytes());
            }
        })
    }

    /// `end`: every file is written; `summary` is about to be published.
    pub fn end(&mut self, summary: &[u8]) -> io::Result<()> {
        self.send(END, |b| b.extend_from_slice(summary))
    }

    /// `done`: the run ended cleanly; the guard exits doing nothing.
    pub fn done(&mut self) -> io::Result<()> {
        self.send(DONE, |_| {})
    }
}

impl Drop for Guard {
    /// Closes the pipe (the guard's end of stream) and reaps the guard,
    /// waiting a little for it (it exits at once after `done`).
    fn drop(&mut self) {
        drop(self.pipe.take());
        let end = Instant::now() + EXIT_WAIT;
        while Instant::now() < end {
            match self.child.try_wait() {
                Ok(None) => std::thread::sleep(Duration::from_millis(1)),
                _ => return,
            }
        }
    }
}

/// Ignores [`IGNORED`] (async-signal-safe).
fn ignore_signals() {
    for s in IGNORED {
        // SAFETY: setting a signal to SIG_IGN.
        unsafe { libc::signal(s, libc::SIG_IGN) };
    }
}

/// Puts one frame into `buf`: the tag, the payload's length, the payload.
fn encode(buf: &mut Vec<u8>, tag: u8, payload: impl FnOnce(&mut Vec<u8>)) -> io::Result<()> {
    buf.clear();
    buf.push(tag);
    buf.extend_from_slice(&[0; 4]);
    payload(buf);
    let len = u32::try_from(buf.len() - HEADER)
        .map_err(|_| io::Error::other("a guard frame over 4 GiB"))?;
    buf[1..HEADER].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

/// Why a guard gave up without touching anything.
#[derive(Debug, thiserror::Error)]
pub enum GuardError {
    #[error("cannot read from the world: {0}")]
    Read(#[from] io::Error),
    #[error("the world sent a frame it does not know ({0}): not its guard's protocol")]
    Protocol(String),
}

/// What the guard did at the end of the stream.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Repair {
    /// The world said `done`: nothing was touched.
    pub done: bool,
    /// Files cut back to the last step every file was written at.
    pub cut: Vec<PathBuf>,
    /// Files of a torn group left alone (not the run's file any more).
    pub skipped: Vec<PathBuf>,
    /// Whether `summary.json` was written from the last `end` frame.
    pub summary: bool,
    /// What could not be mended.
    pub errors: Vec<String>,
}

/// A watched file: open, if it was the world's inode when watched.
struct Watched {
    path: PathBuf,
    file: Option<File>,
}

/// What the guard knows of the run so far.
struct Watch {
    dir: PathBuf,
    files: Vec<Watched>,
    /// The lengths of a group begun and not (yet) ended.
    begun: Option<Vec<u64>>,
    /// The summary of the last `end`.
    summary: Option<Vec<u8>>,
}

/// Runs the guard of `dir` on the frames of `input`: until `done`, or the
/// end of the stream, then mends the folder (see the module's notes).
pub fn serve(dir: &Path, mut input: impl Read) -> Result<Repair, GuardError> {
    let mut w = Watch {
        dir: dir.to_owned(),
        files: Vec::new(),
        begun: None,
        summary: None,
    };
    while let Some((tag, payload)) = read_frame(&mut input)? {
        match tag {
            DONE => {
                return Ok(Repair {
                    done: true,
                    ..Repair::default()
                })
            }
            WATCH => w.watch(&payload)?,
            BEGIN => w.begin(&payload)?,
            END => {
                w.begun = None;
                w.summary = Some(payload);
            }
            t => return Err(GuardError::Protocol(format!("tag {t}"))),
        }
    }
    Ok(w.repair())
}

/// The next whole frame, or `None` at the end of the stream (also when it
/// ends inside a frame: that frame was never sent whole).
fn read_frame(r: &mut impl Read) -> Result<Option<(u8, Vec<u8>)>, GuardError> {
    let mut head = [0u8; HEADER];
    if !read_whole(r, &mut head)? {
        return Ok(None);
    }
    let len = u32::from_le_bytes([head[1], head[2], head[3], head[4]]) as usize;
    if len > MAX_PAYLOAD {
        return Err(GuardError::Protocol(format!("a frame of {len} bytes")));
    }
    let mut payload = vec![0u8; len];
    Ok(read_whole(r, &mut payload)?.then_some((head[0], payload)))
}

/// Fills `buf`; false if the stream ends first.
fn read_whole(r: &mut impl Read, buf: &mut [u8]) -> io::Result<bool> {
    let mut at = 0;
    while at < buf.len() {
        match r.read(&mut buf[at..]) {
            Ok(0) => return Ok(false),
            Ok(n) => at += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[8 * i..8 * i + 8]);
    u64::from_le_bytes(a)
}

impl Watch {
    /// `watch`: opens the file, kept only if it is the inode the world has.
    fn watch(&mut self, p: &[u8]) -> Result<(), GuardError> {
        if p.len() < 16 {
            return Err(GuardError::Protocol("a short watch frame".into()));
        }
        let (dev, ino) = (u64_at(p, 0), u64_at(p, 1));
        let path = PathBuf::from(std::ffi::OsStr::from_bytes(&p[16..]));
        // (no O_TRUNC, no O_CREAT; O_NONBLOCK: never hang on a FIFO)
        let file = File::options()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&path)
            .ok()
            .filter(|f| {
                f.metadata()
                    .is_ok_and(|m| m.is_file() && m.dev() == dev && m.ino() == ino)
            });
        self.files.push(Watched { path, file });
        Ok(())
    }

    /// `begin`: one length per watched file.
    fn begin(&mut self, p: &[u8]) -> Result<(), GuardError> {
        if p.len() != 8 * self.files.len() {
            return Err(GuardError::Protocol(format!(
                "{} bytes of lengths for {} files",
                p.len(),
                self.files.len()
            )));
        }
        self.begun = Some((0..self.files.len()).map(|i| u64_at(p, i)).collect());
        Ok(())
    }

    /// The end of the stream without `done`: mends the folder.
    fn repair(&self) -> Repair {
        let mut r = Repair::default();
        // the space kept for a summary on a full disk: the summary below
        // may need it, the dead world does not
        let _ = std::fs::remove_file(self.dir.join(super::folder::RESERVE_FILE));
        match &self.begun {
            Some(lens) => {
                for (w, &len) in self.files.iter().zip(lens) {
                    self.cut_back(w, len, &mut r);
                }
            }
            None => {
                if let Some(text) = &self.summary {
                    match publish(&self.dir, text) {
                        Ok(wrote) => r.summary = wrote,
                        Err(e) => r.errors.push(format!("summary.json: {e}")),
                    }
                }
            }
        }
        // what the dead world had staged is of no use now
        let _ = std::fs::remove_file(self.dir.join(super::summary::STAGED));
        r
    }

    /// Cuts `w` back to `len` if it is longer.
    fn cut_back(&self, w: &Watched, len: u64, r: &mut Repair) {
        let Some(f) = &w.file else {
            r.skipped.push(w.path.clone());
            return;
        };
        match f.metadata() {
            Ok(m) if m.len() > len => match f.set_len(len) {
                Ok(()) => r.cut.push(w.path.clone()),
                Err(e) => r.errors.push(format!("{}: {e}", w.path.display())),
            },
            Ok(_) => {}
            Err(e) => r.errors.push(format!("{}: {e}", w.path.display())),
        }
    }
}

/// Makes `dir/summary.json` hold `text` (unless it does): written beside it
/// and renamed into place. Returns whether it wrote.
fn publish(dir: &Path, text: &[u8]) -> io::Result<bool> {
    let path = dir.join("summary.json");
    if std::fs::read(&path).is_ok_and(|t| t == text) {
        return Ok(false);
    }
    let tmp = dir.join(".summary.json.guard");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, &path)?;
    Ok(true)
}

/// `world guard <dir>`: the guard process. Returns its exit code.
pub fn main(dir: &Path) -> i32 {
    ignore_signals();
    // the lock came as stdout: keep it on another descriptor, and stdout
    // on /dev/null, so that nothing printed can ever land in `.lock`
    // SAFETY: duplicating our own stdout.
    let lock = unsafe { libc::fcntl(1, libc::F_DUPFD_CLOEXEC, 3) };
    if let Ok(null) = File::options().write(true).open("/dev/null") {
        // SAFETY: replacing our own stdout with /dev/null.
        unsafe { libc::dup2(std::os::fd::AsRawFd::as_raw_fd(&null), 1) };
    }
    let code = match serve(dir, io::stdin().lock()) {
        Ok(r) => {
            report(dir, &r);
            i32::from(!r.errors.is_empty())
        }
        Err(e) => {
            eprintln!("world guard: {e}; {} left as it is", dir.display());
            1
        }
    };
    // (the lock is released as the guard exits, not before)
    let _ = lock;
    code
}

/// Says what a repair did (nothing when nothing was needed).
fn report(dir: &Path, r: &Repair) {
    let d = dir.display();
    if !r.cut.is_empty() {
        eprintln!(
            "world guard: the world died while writing {d}: {} file(s) cut back to the step summary.json names",
            r.cut.len()
        );
    }
    if r.summary {
        eprintln!("world guard: the world died before publishing {d}/summary.json: written");
    }
    for p in &r.skipped {
        eprintln!(
            "world guard: {} is not the file the world wrote any more: left alone",
            p.display()
        );
    }
    for e in &r.errors {
        eprintln!("world guard: cannot mend {d}: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flock-guard-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// The frames a world sends, as bytes (what [`Guard::send`] writes).
    #[derive(Default)]
    struct Stream(Vec<u8>);

    impl Stream {
        fn frame(&mut self, tag: u8, payload: &[u8]) -> &mut Self {
            let mut f = Vec::new();
            encode(&mut f, tag, |b| b.extend_from_slice(payload)).unwrap();
            self.0.extend_from_slice(&f);
            self
        }
        fn watch(&mut self, path: &Path) -> &mut Self {
            let m = std::fs::metadata(path).unwrap();
            let mut p = m.dev().to_le_bytes().to_vec();
            p.extend_from_slice(&m.ino().to_le_bytes());
            p.extend_from_slice(path.as_os_str().as_bytes());
            self.frame(WATCH, &p)
        }
        fn begin(&mut self, lens: &[u64]) -> &mut Self {
            let p: Vec<u8> = lens.iter().flat_map(|l| l.to_le_bytes()).collect();
            self.frame(BEGIN, &p)
        }
    }

    /// Two files of a group, `a` and `b`, with `a0` and `b0` written.
    fn group(d: &Path, a0: &str, b0: &str) -> (PathBuf, PathBuf) {
        let (a, b) = (d.join("a.csv"), d.join("b.csv"));
        std::fs::write(&a, a0).unwrap();
        std::fs::write(&b, b0).unwrap();
        (a, b)
    }

    fn append(p: &Path, s: &str) {
        let mut f = File::options().append(true).open(p).unwrap();
        f.write_all(s.as_bytes()).unwrap();
    }

    fn read(p: &Path) -> String {
        std::fs::read_to_string(p).unwrap()
    }

    #[test]
    fn a_group_begun_and_not_ended_is_cut_back() {
        let d = tmp("torn");
        let (a, b) = group(&d, "a0\n", "b0\n");
        std::fs::write(d.join("summary.json"), "{0}").unwrap();
        let mut s = Stream::default();
        s.watch(&a).watch(&b).begin(&[3, 3]);
        s.frame(END, b"{0}").begin(&[3, 3]);
        // the world wrote `a`, and died before `b` (and before `end`)
        append(&a, "a1\n");
        let r = serve(&d, &s.0[..]).unwrap();
        assert_eq!(r.cut, vec![a.clone()]);
        assert!(!r.summary && r.skipped.is_empty() && r.errors.is_empty());
        assert_eq!((read(&a), read(&b)), ("a0\n".into(), "b0\n".into()));
        assert_eq!(read(&d.join("summary.json")), "{0}");
        // an `end` frame the world did not finish writing counts as unsent
        append(&a, "a1\n");
        append(&b, "b1\n");
        s.frame(END, b"{1}");
        let cut_short = &s.0[..s.0.len() - 2];
        let r = serve(&d, cut_short).unwrap();
        assert_eq!(r.cut, vec![a.clone(), b.clone()]);
        assert_eq!((read(&a), read(&b)), ("a0\n".into(), "b0\n".into()));
        assert_eq!(read(&d.join("summary.json")), "{0}");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_whole_end_frame_writes_its_summary() {
        let d = tmp("ended");
        let (a, b) = group(&d, "a0\n", "b0\n");
        std::fs::write(d.join("summary.json"), "{0}").unwrap();
        std::fs::write(d.join(super::super::summary::STAGED), "{1}").unwrap();
        let mut s = Stream::default();
        s.watch(&a).watch(&b).begin(&[3, 3]);
        append(&a, "a1\n");
        append(&b, "b1\n");
        // ended whole; the world died before renaming the summary, and
        // while writing the next `begin`
        s.frame(END, b"{1}");
        s.begin(&[6, 6]);
        let r = serve(&d, &s.0[..s.0.len() - 3]).unwrap();
        assert!(r.summary && r.cut.is_empty(), "{r:?}");
        assert_eq!(read(&d.join("summary.json")), "{1}");
        assert_eq!((read(&a), read(&b)), ("a0\na1\n".into(), "b0\nb1\n".into()));
        assert!(!d.join(".summary.json.guard").exists());
        assert!(!d.join(super::super::summary::STAGED).exists());
        // already published: nothing to write
        let r = serve(&d, &s.0[..s.0.len() - 3]).unwrap();
        assert_eq!(r, Repair::default());
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_file_replaced_by_another_inode_is_left_alone() {
        let d = tmp("replaced");
        let (a, b) = group(&d, "a0\n", "b0\n");
        let mut s = Stream::default();
        s.watch(&a);
        // b is replaced (another run's file) between the world's watch…
        let m = std::fs::metadata(&b).unwrap();
        // (made before the old one is gone: another inode)
        let other = d.join("other.csv");
        std::fs::write(&other, "another run's b, long\n").unwrap();
        std::fs::rename(&other, &b).unwrap();
        let mut p = m.dev().to_le_bytes().to_vec();
        p.extend_from_slice(&m.ino().to_le_bytes());
        p.extend_from_slice(b.as_os_str().as_bytes());
        // …and the guard's opening it
        s.frame(WATCH, &p).begin(&[3, 3]);
        append(&a, "a1\n");
        let r = serve(&d, &s.0[..]).unwrap();
        assert_eq!((r.cut, r.skipped), (vec![a.clone()], vec![b.clone()]));
        assert_eq!(read(&a), "a0\n");
        assert_eq!(read(&b), "another run's b, long\n");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn done_touches_nothing_and_nonsense_is_refused() {
        let d = tmp("done");
        let (a, b) = group(&d, "a0\na1\n", "b0\n");
        let mut s = Stream::default();
        s.watch(&a).watch(&b).begin(&[3, 3]).frame(DONE, &[]);
        assert!(serve(&d, &s.0[..]).unwrap().done);
        assert_eq!(read(&a), "a0\na1\n");
        // a begin for another number of files, an unknown tag, a huge frame
        for bad in [
            Stream::default().watch(&a).begin(&[3, 3]).0.clone(),
            Stream::default().frame(b'?', b"").0.clone(),
            [vec![END], u32::MAX.to_le_bytes().to_vec()].concat(),
        ] {
            assert!(
                matches!(serve(&d, &bad[..]), Err(GuardError::Protocol(_))),
                "{bad:?}"
            );
        }
        assert_eq!(read(&a), "a0\na1\n");
        std::fs::remove_dir_all(d).ok();
    }
}
