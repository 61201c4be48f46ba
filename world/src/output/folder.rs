//! An output folder belongs to one run at a time: the world takes a lock in
//! it (`.lock`, flock(2), holding the world's pid) before anything is
//! touched, and every refusal (locked by a live world, not empty without
//! `--force`) comes before any file is created or removed.
//!
//! The lock is released when the world exits, however it exits (the kernel
//! drops a dead process's flock) — and its write guard
//! ([`super::guard`]), which holds the same lock, has exited too: a
//! `.lock` file left by a killed world is stale and taken over, once the
//! guard has mended the files (a world waits up to 2 s for that).

use super::{FIGURES_DIR, RUN_FILES};
use std::fs::File;
use std::io::{self, Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The lock file of an output folder.
pub const LOCK_FILE: &str = ".lock";

/// How long a world waits for the lock of a folder whose world is dead (its
/// write guard holds the lock while it mends the files: microseconds).
const GUARD_WAIT: Duration = Duration::from_secs(2);

/// Space kept in the output folder while a run goes (`.reserve`), given
/// back when a write fails so that `summary.json` can still be written on
/// a full disk.
pub const RESERVE_FILE: &str = ".reserve";
const RESERVE_BYTES: usize = 256 * 1024;

/// Why an output folder was refused.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("output {} exists and is not a folder", .0.display())]
    NotAFolder(PathBuf),
    #[error(
        "output folder {} is in use by the world of pid {pid}{}; wait for it to end, or choose another folder",
        dir.display(),
        run.as_ref().map_or(String::new(), |r| format!(" (run `{r}`)"))
    )]
    Locked {
        dir: PathBuf,
        pid: u32,
        run: Option<String>,
    },
    #[error(
        "output folder {} is still locked, though its world (pid {pid}) is dead: its write guard is mending the files, or another process holds {}/.lock; try again",
        dir.display(),
        dir.display()
    )]
    HeldAfterDeath { dir: PathBuf, pid: u32 },
    #[error("output folder {} is not empty; choose another or pass --force to overwrite", .0.display())]
    NotEmpty(PathBuf),
    #[error("{what}: {err}")]
    Io { what: String, err: io::Error },
}

/// An I/O error about `dir`: `what` says what failed, `{}` standing for
/// the folder.
fn io_err(dir: &Path, what: &'static str) -> impl FnOnce(io::Error) -> FolderError {
    let what = what.replace("{}", &dir.display().to_string());
    move |err| FolderError::Io { what, err }
}

/// Opens the lock file at `path`, creating it if there is none: the file
/// and whether this process created it.
fn open_lock_file(dir: &Path, path: &Path) -> Result<(File, bool), FolderError> {
    match File::options()
        .read(true)
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(f) => Ok((f, true)),
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok((
            File::options()
                .read(true)
                .write(true)
                .open(path)
                .map_err(io_err(dir, "cannot open the lock file of output folder {}"))?,
            false,
        )),
        Err(e) => Err(io_err(
            dir,
            "cannot create the lock file of output folder {}",
        )(e)),
    }
}

/// The lock of an output folder, held until dropped.
#[derive(Debug)]
pub struct FolderLock {
    file: File,
    path: PathBuf,
    /// Whether this process created the lock file (and so removes it on a
    /// refusal, leaving the folder as it was).
    created: bool,
}

impl FolderLock {
    /// Takes the lock of `dir` (which must exist), or says which live
    /// world holds it.
    pub fn acquire(dir: &Path) -> Result<Self, FolderError> {
        let path = dir.join(LOCK_FILE);
        // a lock file removed by its owner between our open and our flock
        // is not the lock any more: try again with the new one
        for _ in 0..16 {
            let (file, created) = open_lock_file(dir, &path)?;
            let mut lock = FolderLock {
                file,
                path: path.clone(),
                created,
            };
            lock.take(dir)?;
            if lock.is_at(&path) {
                return Ok(lock);
            }
            lock.created = false;
        }
        Err(io_err(
            dir,
            "the lock file of output folder {} keeps changing",
        )(io::Error::other("giving up")))
    }

    /// Locks the open lock file, or says who holds it: a live world, or a
    /// dead one whose write guard does not let go.
    fn take(&mut self, dir: &Path) -> Result<(), FolderError> {
        let Err(err) = self.try_lock() else {
            return Ok(());
        };
        let (pid, run) = self.holder();
        if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
            self.created = false;
            // its world is dead: the lock is its write guard's,
            // which lets go once the folder is mended
            let dead = pid.filter(|&p| !flock_transport::registry::pid_alive(p));
            match dead {
                Some(_) if self.wait_for_lock(GUARD_WAIT) => {}
                Some(pid) => {
                    return Err(FolderError::HeldAfterDeath {
                        dir: dir.to_owned(),
                        pid,
                    })
                }
                None => {
                    return Err(FolderError::Locked {
                        dir: dir.to_owned(),
                        pid: pid.unwrap_or(0),
                        run,
                    })
                }
            }
        } else if let Some(p) =
            // no flock here (some network file systems): the pid decides
            pid.filter(|&p| {
                p != std::process::id() && flock_transport::registry::pid_alive(p)
            })
        {
            self.created = false;
            return Err(FolderError::Locked {
                dir: dir.to_owned(),
                pid: p,
                run,
            });
        }
        Ok(())
    }

    /// The locked file is still the one at `path` (not removed meanwhile).
    fn is_at(&self, path: &Path) -> bool {
        match (self.file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
            _ => false,
        }
    }

    /// flock(2) without waiting.
    fn try_lock(&self) -> io::Result<()> {
        // SAFETY: flock on a descriptor we own.
        let rc = unsafe {
            libc::flock(
                std::os::fd::AsRawFd::as_raw_fd(&self.file),
                libc::LOCK_EX | libc::LOCK_NB,
            )
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(io::Error::last_os_error())
        }
    }

    /// Tries for the lock for up to `wait`; whether it was taken.
    fn wait_for_lock(&self, wait: Duration) -> bool {
        let end = Instant::now() + wait;
        loop {
            match self.try_lock() {
                Ok(()) => return true,
                Err(_) if Instant::now() >= end => return false,
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    /// Another descriptor of the same lock (flock(2) locks belong to the
    /// open file description): the folder stays locked while it is open,
    /// in this process or in one it is handed to (the write guard).
    pub fn share(&self) -> io::Result<File> {
        self.file.try_clone()
    }

    /// The pid and run name written in the lock file.
    fn holder(&mut self) -> (Option<u32>, Option<String>) {
        let mut s = String::new();
        let _ = self.file.rewind();
        let _ = (&self.file).take(4096).read_to_string(&mut s);
        let mut lines = s.lines();
        let pid = lines.next().and_then(|l| l.trim().parse().ok());
        let run = lines
            .next()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty());
        (pid, run)
    }

    /// Writes this process's pid (and run name) into the lock file.
    pub fn stamp(&mut self, run: Option<&str>) -> io::Result<()> {
        self.file.set_len(0)?;
        self.file.rewind()?;
        writeln!(self.file, "{}\n{}", std::process::id(), run.unwrap_or(""))?;
        // a lock file of ours is removed on drop, whoever created it
        self.created = true;
        Ok(())
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // remove it while it is still ours (then the kernel unlocks it)
        if self.created {
            let ours = match (self.file.metadata(), std::fs::metadata(&self.path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if ours {
                let _ = std::fs::remove_file(&self.path);
            }
        }
    }
}

/// Whether `dir` holds anything but its lock file.
fn has_files(dir: &Path) -> Result<bool, FolderError> {
    for e in std::fs::read_dir(dir).map_err(io_err(dir, "cannot read output folder {}"))? {
        let e = e.map_err(io_err(dir, "cannot read output folder {}"))?;
        if e.file_name() != LOCK_FILE {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Takes `dir` for a run: created if missing, locked, refused if another
/// live world holds it or if it is not empty (unless `force`), and probed
/// for writing. Nothing is removed here (see [`remove_old_run`]); on a
/// refusal the folder is left as it was.
pub fn claim(dir: &Path, force: bool) -> Result<FolderLock, FolderError> {
    let created_dir = if dir.exists() {
        if !dir.is_dir() {
            return Err(FolderError::NotAFolder(dir.to_owned()));
        }
        false
    } else {
        std::fs::create_dir_all(dir).map_err(io_err(dir, "cannot create output folder {}"))?;
        true
    };
    let refuse = |e: FolderError| {
        if created_dir {
            let _ = std::fs::remove_dir_all(dir);
        }
        e
    };
    let lock = FolderLock::acquire(dir).map_err(refuse)?;
    match has_files(dir) {
        Ok(true) if !force => {
            drop(lock);
            return Err(FolderError::NotEmpty(dir.to_owned()));
        }
        Err(e) => {
            drop(lock);
            return Err(e);
        }
        _ => {}
    }
    let probe = dir.join(".write-test");
    if let Err(e) = File::create(&probe).and_then(|_| std::fs::remove_file(&probe)) {
        drop(lock);
        return Err(refuse(io_err(dir, "output folder {} is not writable")(e)));
    }
    Ok(lock)
}

/// The bytes the files of an earlier run in `dir` take ([`RUN_FILES`]):
/// what `--force` gives back.
pub fn old_run_bytes(dir: &Path) -> u64 {
    RUN_FILES
        .iter()
        .filter_map(|f| std::fs::symlink_metadata(dir.join(f)).ok())
        .filter(|m| m.is_file())
        .map(|m| m.len())
        .sum()
}

/// `--force`: removes the files of an earlier run ([`RUN_FILES`] and
/// [`FIGURES_DIR`]), except `keep` (a scenario run from its own folder).
pub fn remove_old_run(dir: &Path, keep: Option<&Path>) -> anyhow::Result<()> {
    use anyhow::Context;
    for f in RUN_FILES {
        let p = dir.join(f);
        if !p.exists() || keep.is_some_and(|k| super::same_file(k, &p)) {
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

/// Space held in the output folder while a run goes ([`RESERVE_FILE`]).
#[derive(Debug)]
pub struct Reserve(Option<PathBuf>);

impl Reserve {
    /// Writes the reserve (none if the disk has no room even for that).
    pub fn take(dir: &Path) -> Self {
        let p = dir.join(RESERVE_FILE);
        match std::fs::write(&p, vec![0u8; RESERVE_BYTES]) {
            Ok(()) => Reserve(Some(p)),
            Err(_) => {
                let _ = std::fs::remove_file(&p);
                Reserve(None)
            }
        }
    }

    /// Gives the space back.
    pub fn release(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl Drop for Reserve {
    fn drop(&mut self) {
        self.release();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flock-folder-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_folder_is_locked_once_and_a_refusal_leaves_it_as_it_was() {
        let d = tmp("lock");
        let mut l = claim(&d, false).unwrap();
        l.stamp(Some("r1")).unwrap();
        assert!(d.join(LOCK_FILE).exists());
        // a second claim (another open file description) is refused, with
        // or without --force, naming the holder
        for force in [false, true] {
            match claim(&d, force).unwrap_err() {
                FolderError::Locked { pid, run, .. } => {
                    assert_eq!(pid, std::process::id());
                    assert_eq!(run.as_deref(), Some("r1"));
                }
                e => panic!("{e}"),
            }
        }
        assert!(d.join(LOCK_FILE).exists(), "the refusal removed the lock");
        drop(l);
        assert!(!d.join(LOCK_FILE).exists());
        // not empty: refused, and no lock file left behind
        std::fs::write(d.join("metrics.csv"), "x\n").unwrap();
        assert!(matches!(claim(&d, false), Err(FolderError::NotEmpty(_))));
        assert!(!d.join(LOCK_FILE).exists());
        assert_eq!(
            std::fs::read_to_string(d.join("metrics.csv")).unwrap(),
            "x\n"
        );
        // a stale lock file (its world is dead) is taken over
        std::fs::write(d.join(LOCK_FILE), "999999999\nold\n").unwrap();
        let l = claim(&d, true).unwrap();
        drop(l);
        std::fs::remove_dir_all(&d).ok();
        // a refused new folder is not left behind
        let f = tmp("file");
        std::fs::write(&f, "").unwrap();
        assert!(matches!(claim(&f, true), Err(FolderError::NotAFolder(_))));
        std::fs::remove_file(f).ok();
    }

    /// Holds the lock of `dir` on another open file description, stamped
    /// with a dead pid: what a killed world's write guard does.
    fn held_by_a_guard(dir: &Path) -> File {
        std::fs::create_dir_all(dir).unwrap();
        let f = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(dir.join(LOCK_FILE))
            .unwrap();
        (&f).write_all(b"999999999\nkilled\n").unwrap();
        // SAFETY: flock on a descriptor we own.
        let rc = unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&f), libc::LOCK_EX) };
        assert_eq!(rc, 0);
        f
    }

    #[test]
    fn a_folder_held_after_its_world_died_is_waited_for() {
        let d = tmp("guarded");
        // the guard lets go soon: the claim waits for it
        let g = held_by_a_guard(&d);
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            drop(g);
        });
        let l = claim(&d, true).unwrap();
        t.join().unwrap();
        drop(l);
        // it does not: refused after the wait, saying why
        let g = held_by_a_guard(&d);
        let t = Instant::now();
        match claim(&d, true).unwrap_err() {
            FolderError::HeldAfterDeath { pid, .. } => assert_eq!(pid, 999_999_999),
            e => panic!("{e}"),
        }
        assert!(t.elapsed() >= GUARD_WAIT);
        assert!(d.join(LOCK_FILE).exists(), "the refusal removed the lock");
        drop(g);
        std::fs::remove_dir_all(&d).ok();
    }
}
