//! The write guard as a process (`world guard`, started by the world): it
//! survives the signals a Ctrl-C or a hangup sends the process group, holds
//! the folder's lock until it exits, and mends a torn group write at the
//! end of its input — or, told `done`, touches nothing.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;
use world::output::folder::{self, LOCK_FILE};
use world::output::guard::Guard;

/// A fresh temporary folder, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-guard-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        Tmp(d)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Whether the lock `probe` is an open file of can be taken (and is let
/// go at once).
fn lock_free(probe: &File) -> bool {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor we own.
    let fd = probe.as_raw_fd();
    let free = unsafe { libc::flock(fd, libc::LOCK_EX | libc::LOCK_NB) } == 0;
    if free {
        // SAFETY: as above.
        unsafe { libc::flock(fd, libc::LOCK_UN) };
    }
    free
}

fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    f()
}

/// A claimed folder with two files of a group, a guard watching them and
/// told a group write began; the first file then gets a step more (the
/// world died before writing the second). Returns the guard, a probe of
/// the lock (another open file description) and the two files.
fn torn_group(d: &Path) -> (Guard, File, PathBuf, PathBuf) {
    let lock = folder::claim(d, false).unwrap();
    let (a, b) = (d.join("a.csv"), d.join("b.csv"));
    std::fs::write(&a, "a0\n").unwrap();
    std::fs::write(&b, "b0\n").unwrap();
    let mut g = Guard::spawn(
        Path::new(env!("CARGO_BIN_EXE_world")),
        d,
        lock.share().unwrap(),
    )
    .unwrap();
    for p in [&a, &b] {
        g.watch(p, &File::open(p).unwrap()).unwrap();
    }
    g.begin(&[3, 3]).unwrap();
    let mut f = File::options().append(true).open(&a).unwrap();
    f.write_all(b"a1\n").unwrap();
    let probe = File::open(d.join(LOCK_FILE)).unwrap();
    // the world's own descriptor is gone (its lock file removed, as a world
    // ending cleanly does): the guard alone holds the lock
    drop(lock);
    (g, probe, a, b)
}

#[test]
fn the_guard_survives_group_signals_holds_the_lock_and_mends_a_torn_write() {
    let d = Tmp::new("eof");
    let (g, probe, a, b) = torn_group(&d.0);
    let pid = g.pid();
    for s in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: a signal to the guard we started.
        unsafe { libc::kill(pid as libc::pid_t, s) };
    }
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        flock_transport::registry::pid_alive(pid),
        "the guard died of a signal"
    );
    assert!(!lock_free(&probe), "the guard does not hold the lock");
    // the world's end of the pipe closes, without `done`: the guard cuts
    // the torn group back, then exits, letting go of the lock
    drop(g);
    assert!(
        wait_until(Duration::from_secs(10), || lock_free(&probe)),
        "the guard did not exit"
    );
    assert_eq!(std::fs::read_to_string(&a).unwrap(), "a0\n");
    assert_eq!(std::fs::read_to_string(&b).unwrap(), "b0\n");
}

#[test]
fn a_guard_told_done_touches_nothing_and_exits() {
    let d = Tmp::new("done");
    let (mut g, probe, a, _) = torn_group(&d.0);
    g.end(b"{}\n").unwrap();
    g.done().unwrap();
    drop(g);
    assert!(
        wait_until(Duration::from_secs(10), || lock_free(&probe)),
        "the guard did not exit"
    );
    assert_eq!(std::fs::read_to_string(&a).unwrap(), "a0\na1\n");
    assert!(!d.0.join("summary.json").exists());
}
