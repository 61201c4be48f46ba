//! Nothing lost (issue 13), with real world, agent and leader processes:
//! - a second world, with `--force`, against a live run (same run name or
//!   another, same folder or another) is refused before it touches
//!   anything; the first run's files end complete, parse, and agree;
//! - after a SIGKILL of the world every file (latency.csv too) ends at the
//!   same step, `summary.json` says which, and the next world to start —
//!   of another run name — removes what the dead one left in shared
//!   memory; so does `world clean --all`;
//! - a full disk (a small tmpfs): a run that would not fit is refused with
//!   the estimate; one that fills it mid-run stops at the last whole step
//!   with exit 4, every file at that step, the summary saying so.
//!
//! The tests run one at a time (a lock): each starts a whole flock.

use flock_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Whatever happens to a test, what its processes left of its runs is
/// removed (declare it before the `Procs`, so that they are dead by then).
struct Cleanup(Vec<String>);

impl Drop for Cleanup {
    fn drop(&mut self) {
        for run in &self.0 {
            if let Ok(r) = flock_transport::RunName::new(run) {
                let _ = flock_transport::cleanup::clean_run(&r);
            }
        }
    }
}

fn world_status(cmd: &mut Command) -> (Option<i32>, String) {
    let o = cmd.stdin(Stdio::null()).output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_second_world_with_force_against_a_live_run_touches_nothing() {
    let _g = serial();
    let run = unique_run("second");
    let other = unique_run("other");
    let dir = TempDir::new("second");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch5.toml", 60.0, dir.path());
    let _cleanup = Cleanup(vec![run.clone(), other.clone()]);
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    assert!(
        wait_until(Duration::from_secs(120), || {
            std::fs::metadata(out.join("trajectory.csv")).is_ok_and(|m| m.len() > 50_000)
        }),
        "the run did not get going"
    );
    // held still while the second worlds try (a stopped world is alive and
    // holds its lock and its run name), whatever the speed of the machine
    procs.kill("world", libc::SIGSTOP);
    let elsewhere = dir.path().join("elsewhere");
    for (name, folder, says) in [
        // the same run name into the same folder, with --force
        (&run, &out, "already running"),
        // another run name into the live run's folder
        (&other, &out, "is in use by the world of pid"),
        // the same run name into another folder: that folder is not made
        (&run, &elsewhere, "already running"),
    ] {
        let (code, err) = world_status(&mut world_cmd(&scen, "lockstep", name, folder));
        assert_eq!(code, Some(2), "{name} into {}: {err}", folder.display());
        assert!(err.contains(says), "{err}");
        assert!(!elsewhere.exists(), "a refused world made its folder");
    }
    // the first run is not disturbed
    assert!(
        procs.get("world").try_wait().unwrap().is_none(),
        "the run ended too soon"
    );
    procs.kill("world", libc::SIGCONT);
    let stuck = procs.wait_all(Duration::from_secs(300));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let st = procs.wait("world", Duration::from_secs(1)).unwrap();
    assert_eq!(st.code(), Some(0));
    let k = assert_whole_run(&out, 10);
    assert_eq!(k, 6000);
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert!(!out.join(".lock").exists());
    drop(procs);
    assert_clean(&run);
}

/// Starts a ch7 flock, kills its world with SIGKILL once going, waits for
/// its agents and leader to exit; returns the folder's last step.
fn kill_a_running_world(procs: &mut Procs, run: &str, dir: &Path) -> (PathBuf, i64) {
    let out = dir.join("out");
    let scen = with_duration("thesis-ch7.toml", 600.0, dir);
    start_flock(procs, &scen, "lockstep", run, &out);
    assert!(
        wait_until(Duration::from_secs(120), || {
            std::fs::metadata(out.join("trajectory.csv")).is_ok_and(|m| m.len() > 200_000)
        }),
        "the run did not get going"
    );
    // not just after a write
    std::thread::sleep(Duration::from_millis(130));
    procs.kill("world", libc::SIGKILL);
    let stuck = procs.wait_all(Duration::from_secs(30));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    // the write guard mends what the kill tore, then exits
    assert!(
        wait_unlocked(&out, Duration::from_secs(10)),
        "the write guard did not exit"
    );
    let k = assert_whole_run(&out, 10);
    assert_eq!(summary(&out)["completed"], false);
    assert!(k > 50, "{k}");
    (out, k)
}

fn registry_entry(run: &str) -> bool {
    let r = flock_transport::RunName::new(run).unwrap();
    flock_transport::registry::run_dir(&r)
        .join("world.json")
        .exists()
}

#[test]
fn after_a_sigkill_every_file_ends_at_one_step_and_the_next_world_cleans_up() {
    let _g = serial();
    let run = unique_run("killed");
    let next = unique_run("next");
    let dir = TempDir::new("killed");
    let _cleanup = Cleanup(vec![run.clone(), next.clone()]);
    let mut procs = Procs::default();
    let (_, k) = kill_a_running_world(&mut procs, &run, dir.path());
    eprintln!("killed at step {k}");
    assert!(
        !leftovers(&run).is_empty(),
        "a killed world leaves shared memory"
    );
    assert!(registry_entry(&run));
    // the next world, of another run name, removes it as it starts (it
    // then gives up waiting for agents that never come)
    let scen = scenario("thesis-ch5.toml");
    let (code, err) = world_status(
        world_cmd(&scen, "lockstep", &next, &dir.path().join("next"))
            .args(["--startup-timeout", "1"]),
    );
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("still waiting"), "{err}");
    let left = leftovers(&run);
    assert!(left.is_empty(), "the next world left {left:?}");
    assert!(
        !registry_entry(&run),
        "the dead world's registry entry stayed"
    );
    assert_clean(&next);
}

#[test]
fn world_clean_all_removes_what_a_killed_world_left() {
    let _g = serial();
    let run = unique_run("cleanall");
    let dir = TempDir::new("cleanall");
    let _cleanup = Cleanup(vec![run.clone()]);
    let mut procs = Procs::default();
    kill_a_running_world(&mut procs, &run, dir.path());
    assert!(!leftovers(&run).is_empty());
    let o = Command::new(&bins().world)
        .args(["clean", "--all"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains(&run), "{said}");
    assert!(leftovers(&run).is_empty(), "{:?}", leftovers(&run));
    assert!(!registry_entry(&run));
    assert_clean(&run);
}

/// A tmpfs of `mb` MiB mounted at `at`, unmounted on drop; `None` when it
/// cannot be mounted (not root).
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(at: &Path, mb: u32) -> Option<Self> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(at.to_owned()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Fills the file system of `dir` with a file until the disk is full.
fn fill(dir: &Path) {
    use std::io::Write;
    let mut f = std::fs::File::create(dir.join("filler")).unwrap();
    let block = vec![0xAAu8; 64 * 1024];
    while f.write_all(&block).is_ok() {}
    // the last few bytes too
    while f.write_all(&block[..512]).is_ok() {}
}

#[test]
fn a_full_disk_is_refused_before_the_run_or_stops_it_at_a_whole_step() {
    let _g = serial();
    let dir = TempDir::new("fulldisk");
    let Some(disk) = Tmpfs::mount(&dir.path().join("disk"), 24) else {
        eprintln!("skipped: cannot mount a tmpfs (not root?)");
        return;
    };
    let out = disk.0.join("out");
    // too large for the disk: refused with the estimate, nothing made
    let long = with_duration("thesis-ch5.toml", 600.0, dir.path());
    let (code, err) = world_status(
        Command::new(&bins().world)
            .args(["run", "--in-process"])
            .arg(&long)
            .arg("--out")
            .arg(&out),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("would write about") && err.contains("free"),
        "{err}"
    );
    assert!(!out.exists());
    // it fits, and the disk fills up while it runs
    let run = unique_run("fulldisk");
    let _cleanup = Cleanup(vec![run.clone()]);
    let scen = with_duration("thesis-ch5.toml", 100.0, dir.path());
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    assert!(
        wait_until(Duration::from_secs(120), || {
            std::fs::metadata(out.join("trajectory.csv")).is_ok_and(|m| m.len() > 200_000)
        }),
        "the run did not get going"
    );
    fill(&disk.0);
    let st = procs
        .wait("world", Duration::from_secs(60))
        .expect("the world stops on a full disk");
    assert_eq!(st.code(), Some(4), "a write error is exit 4");
    // the run ended cleanly: the world told its agents so
    for id in 1..=10 {
        let st = procs
            .wait(&format!("agent-{id}"), Duration::from_secs(30))
            .expect("the agents exit");
        assert_eq!(st.code(), Some(0), "agent {id}");
    }
    let stuck = procs.wait_all(Duration::from_secs(30));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    std::fs::remove_file(disk.0.join("filler")).unwrap();
    let k = assert_whole_run(&out, 10);
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    let e = s["write_error"]
        .as_str()
        .expect("summary.json names the write error");
    assert!(
        e.contains("cannot write") && e.contains(out.to_str().unwrap()),
        "{e}"
    );
    assert!(e.contains("No space left on device"), "{e}");
    assert!(k > 10 && k < 10_000, "{k}");
    drop(procs);
    assert_clean(&run);
}

#[test]
fn the_leader_refuses_a_fifo_or_dev_zero_as_its_scenario_at_once() {
    let dir = TempDir::new("leaderfifo");
    let fifo = dir.path().join("scenario.toml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a plain mkfifo on a path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    for (path, says) in [
        (fifo.as_path(), "named pipe"),
        (Path::new("/dev/zero"), "character device"),
    ] {
        let mut procs = Procs::default();
        procs.spawn(
            "leader",
            leader_cmd(&unique_run("leaderfifo"), path).stderr(Stdio::piped()),
        );
        let st = procs
            .wait("leader", Duration::from_secs(20))
            .expect("the leader does not hang on it");
        assert_eq!(st.code(), Some(2));
        let mut err = String::new();
        std::io::Read::read_to_string(procs.get("leader").stderr.as_mut().unwrap(), &mut err)
            .unwrap();
        assert!(err.contains(says), "{err}");
    }
}
