//! The run registry: a small JSON file per running world, outside shared
//! memory, so that a process of another build (another iceoryx2 version or
//! message layout, which cannot even see the world's services) is told so
//! clearly, and so that scripts can find a run's world.
//!
//! Location: `$FLOCK_RUNTIME_DIR/<run>/world.json`, by default
//! `/tmp/flocksim/<run>/world.json`.

use super::config::{RunName, ICEORYX2_VERSION};
use super::IpcError;
use crate::msg::MESSAGE_VERSION;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What a world says about itself.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorldRecord {
    pub run: String,
    pub pid: u32,
    pub iceoryx2: String,
    pub message_version: u32,
    pub robots: Vec<u32>,
    pub leader: bool,
    pub mode: String,
    pub scenario: String,
    /// The scenario file the world runs (absolute), for scripts that restart a leader.
    #[serde(default)]
    pub scenario_path: String,
    /// The user who started the world (scripts act on this user's runs
    /// only); `None` in records of older builds (then the file's owner).
    #[serde(default)]
    pub uid: Option<u32>,
}

impl WorldRecord {
    pub fn new(run: &RunName, robots: Vec<u32>, leader: bool, mode: &str, scenario: &str) -> Self {
        Self::with_path(run, robots, leader, mode, scenario, "")
    }

    pub fn with_path(
        run: &RunName,
        robots: Vec<u32>,
        leader: bool,
        mode: &str,
        scenario: &str,
        scenario_path: &str,
    ) -> Self {
        Self {
            run: run.to_string(),
            pid: std::process::id(),
            iceoryx2: ICEORYX2_VERSION.into(),
            message_version: MESSAGE_VERSION,
            robots,
            leader,
            mode: mode.into(),
            scenario: scenario.into(),
            scenario_path: scenario_path.into(),
            uid: Some(current_uid()),
        }
    }

    /// An error when this binary cannot talk to that world.
    pub fn compatibility(&self) -> Result<(), IpcError> {
        if self.iceoryx2 != ICEORYX2_VERSION || self.message_version != MESSAGE_VERSION {
            return Err(IpcError::Refused(format!(
                "the world of run `{}` (pid {}) was built with iceoryx2 {} and message version {}; \
                 this binary has iceoryx2 {} and message version {}: rebuild world, agent and \
                 leader from the same sources",
                self.run,
                self.pid,
                self.iceoryx2,
                self.message_version,
                ICEORYX2_VERSION,
                MESSAGE_VERSION
            )));
        }
        Ok(())
    }

    pub fn is_alive(&self) -> bool {
        pid_alive(self.pid)
    }
}

/// The real user id of this process.
pub fn current_uid() -> u32 {
    // SAFETY: getuid cannot fail.
    unsafe { libc::getuid() }
}

/// This process's pid, asked of the kernel once: messages carry it on every
/// step, and a `getpid` per message was one syscall per agent-step.
pub fn own_pid() -> u32 {
    static PID: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    *PID.get_or_init(std::process::id)
}

/// Puts process `pid` in the `SCHED_BATCH` scheduling class: the kernel then
/// treats it as CPU-bound and does not let its wake-ups preempt the process
/// that woke it (in lockstep the world wakes N agents per step and was
/// preempted by each; the issue-17 measurements are in BENCHMARKS.md).
/// Allowed on the caller's own processes without privileges.
pub fn set_batch_scheduling(pid: u32) -> std::io::Result<()> {
    let p = libc::sched_param { sched_priority: 0 };
    // SAFETY: a sched_param we own; the kernel checks pid and permissions.
    if unsafe { libc::sched_setscheduler(pid as libc::pid_t, libc::SCHED_BATCH, &p) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Whether process `pid` is in the `SCHED_BATCH` class.
pub fn is_batch_scheduled(pid: u32) -> std::io::Result<bool> {
    // SAFETY: only reads the policy of a process.
    let r = unsafe { libc::sched_getscheduler(pid as libc::pid_t) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(r == libc::SCHED_BATCH)
}

/// Whether a process exists (and is not a zombie we could reap).
pub fn pid_alive(pid: u32) -> bool {
    // SAFETY: kill with signal 0 only checks for existence.
    let exists = unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
        || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
    if !exists {
        return false;
    }
    // a zombie still "exists": look at its state
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => s
            .rsplit_once(')')
            .map(|(_, rest)| !rest.trim_start().starts_with('Z'))
            .unwrap_or(true),
        Err(_) => true,
    }
}

pub fn runtime_dir() -> PathBuf {
    std::env::var_os("FLOCK_RUNTIME_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/flocksim"))
}

pub fn run_dir(run: &RunName) -> PathBuf {
    runtime_dir().join(run.as_str())
}

fn world_file(run: &RunName) -> PathBuf {
    run_dir(run).join("world.json")
}

/// Reads the record of run `run`, if there is one.
pub fn read(run: &RunName) -> Result<Option<WorldRecord>, IpcError> {
    let path = world_file(run);
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| IpcError::Registry(format!("{}: {e}", path.display()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(IpcError::Registry(format!("{}: {e}", path.display()))),
    }
}

/// Writes the record (atomically). Refuses when a live world already owns
/// the run name.
pub fn claim(rec: &WorldRecord) -> Result<(), IpcError> {
    let run = RunName::new(&rec.run)?;
    // two worlds claiming at once: one after the other (the lock goes with
    // the descriptor, at the end of this function or of the process)
    let root = runtime_dir();
    std::fs::create_dir_all(&root)
        .map_err(|e| IpcError::Registry(format!("{}: {e}", root.display())))?;
    let _serial = std::fs::File::open(&root)
        .map_err(|e| IpcError::Registry(format!("{}: {e}", root.display())))?;
    // SAFETY: flock on a descriptor we own; a failure (no flock on this
    // file system) leaves the claim as racy as it was.
    unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&_serial), libc::LOCK_EX) };
    if let Some(old) = read(&run)? {
        if old.pid != rec.pid && old.is_alive() {
            return Err(IpcError::Refused(format!(
                "a world of run `{}` is already running (pid {}); give this run another name with --run",
                rec.run, old.pid
            )));
        }
    }
    let dir = run_dir(&run);
    std::fs::create_dir_all(&dir)
        .map_err(|e| IpcError::Registry(format!("{}: {e}", dir.display())))?;
    let tmp = dir.join(format!(".world.json.{}", rec.pid));
    let text = serde_json::to_string_pretty(rec).expect("a record serialises");
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, world_file(&run)))
        .map_err(|e| IpcError::Registry(format!("{}: {e}", dir.display())))
}

/// Waits until run `run` has a live world whose build matches this one,
/// polling the registry; `stop` interrupts.
pub fn wait_for_world(
    run: &RunName,
    wait: std::time::Duration,
    stop: &dyn Fn() -> bool,
) -> Result<WorldRecord, IpcError> {
    let t = std::time::Instant::now();
    loop {
        if let Some(rec) = read(run)? {
            if rec.is_alive() {
                rec.compatibility()?;
                return Ok(rec);
            }
        }
        if stop() {
            return Err(IpcError::Interrupted);
        }
        if t.elapsed() >= wait {
            return Err(IpcError::Timeout {
                secs: wait.as_secs_f64(),
                what: format!("no world of run `{run}` appeared; start it with `world run <scenario> --mode … --run {run}`"),
            });
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The pid of run `run`'s live world, if any.
pub fn live_world_pid(run: &RunName) -> Option<u32> {
    match read(run) {
        Ok(Some(rec)) if rec.is_alive() => Some(rec.pid),
        _ => None,
    }
}

/// How an agent or the leader notices that its world is gone: after half
/// a second without a message it looks at the registry (cheap), and the
/// world is gone when the run has no live world, or another one.
pub struct WorldWatch {
    run: RunName,
    pid: u32,
    last: std::time::Instant,
}

impl WorldWatch {
    const SILENCE: std::time::Duration = std::time::Duration::from_millis(500);

    pub fn new(run: &RunName, world_pid: u32) -> Self {
        Self {
            run: run.clone(),
            pid: world_pid,
            last: std::time::Instant::now(),
        }
    }

    /// A message came from the world.
    pub fn heard(&mut self) {
        self.last = std::time::Instant::now();
    }

    /// Nothing came: is the world gone?
    pub fn gone(&mut self) -> bool {
        if self.last.elapsed() < Self::SILENCE {
            return false;
        }
        self.last = std::time::Instant::now();
        live_world_pid(&self.run) != Some(self.pid)
    }
}

/// Every run with a live world, whoever started it.
pub fn live_runs() -> Vec<WorldRecord> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(runtime_dir()) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Ok(run) = RunName::new(&name) {
                if let Ok(Some(mut rec)) = read(&run) {
                    if rec.is_alive() {
                        if rec.uid.is_none() {
                            use std::os::unix::fs::MetadataExt;
                            rec.uid = std::fs::metadata(world_file(&run)).ok().map(|m| m.uid());
                        }
                        out.push(rec);
                    }
                }
            }
        }
    }
    out.sort_by(|a, b| a.run.cmp(&b.run));
    out
}

/// The runs with a live world that this user started.
pub fn my_live_runs() -> Vec<WorldRecord> {
    let me = current_uid();
    live_runs()
        .into_iter()
        .filter(|r| r.uid == Some(me))
        .collect()
}

fn pids_file(run: &RunName) -> PathBuf {
    run_dir(run).join("pids")
}

/// The pids of a run's processes as its world knows them (from their
/// messages), written by the world whenever one changes: one line per
/// process, `leader <pid>` or `<robot id> <pid>`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KnownPids {
    pub leader: Option<u32>,
    /// (robot id, pid), by robot id.
    pub agents: Vec<(u32, u32)>,
}

impl KnownPids {
    pub fn agent(&self, id: u32) -> Option<u32> {
        self.agents.iter().find(|(i, _)| *i == id).map(|&(_, p)| p)
    }

    fn to_text(&self) -> String {
        let mut s = String::new();
        if let Some(p) = self.leader {
            s.push_str(&format!("leader {p}\n"));
        }
        for (id, p) in &self.agents {
            s.push_str(&format!("{id} {p}\n"));
        }
        s
    }

    fn parse(text: &str) -> Self {
        let mut k = KnownPids::default();
        for line in text.lines() {
            let mut w = line.split_whitespace();
            let (Some(who), Some(pid)) = (w.next(), w.next().and_then(|p| p.parse().ok())) else {
                continue;
            };
            if who == "leader" {
                k.leader = Some(pid);
            } else if let Ok(id) = who.parse() {
                k.agents.push((id, pid));
            }
        }
        k
    }
}

/// Writes the pids the world knows (atomically), next to its record.
pub fn write_pids(run: &RunName, pids: &KnownPids) -> Result<(), IpcError> {
    let dir = run_dir(run);
    let tmp = dir.join(format!(".pids.{}", std::process::id()));
    std::fs::write(&tmp, pids.to_text())
        .and_then(|_| std::fs::rename(&tmp, pids_file(run)))
        .map_err(|e| IpcError::Registry(format!("{}: {e}", dir.display())))
}

/// The pids run `run`'s world knows (none when it wrote none yet).
pub fn read_pids(run: &RunName) -> KnownPids {
    std::fs::read_to_string(pids_file(run))
        .map(|t| KnownPids::parse(&t))
        .unwrap_or_default()
}

/// Removes the record if it is ours.
pub fn release(run: &RunName) {
    if let Ok(Some(rec)) = read(run) {
        if rec.pid == std::process::id() {
            remove_entry(run);
        }
    }
}

/// Removes run `run`'s registry entry whole: its record, the pids its world
/// published, and the folder (for a world that is gone).
pub fn remove_entry(run: &RunName) {
    let _ = std::fs::remove_file(pids_file(run));
    let _ = std::fs::remove_file(world_file(run));
    let _ = std::fs::remove_dir(run_dir(run));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn claim_read_release_and_refuse_a_live_owner() {
        let dir = std::env::temp_dir().join(format!("flock-registry-{}", std::process::id()));
        // SAFETY: tests in this module are the only users of this variable.
        unsafe { std::env::set_var("FLOCK_RUNTIME_DIR", &dir) };
        let run = RunName::new("reg-test").unwrap();
        let rec = WorldRecord::new(&run, vec![1, 2], true, "lockstep", "x.toml");
        claim(&rec).unwrap();
        assert_eq!(read(&run).unwrap().unwrap(), rec);
        assert!(rec.compatibility().is_ok());
        // another live process owns it: refused
        let mut other = rec.clone();
        other.pid = 1; // init is alive
        std::fs::write(
            dir.join("reg-test/world.json"),
            serde_json::to_string(&other).unwrap(),
        )
        .unwrap();
        let e = claim(&rec).unwrap_err().to_string();
        assert!(e.contains("already running"), "{e}");
        // a dead owner is taken over
        other.pid = 999_999_999;
        std::fs::write(
            dir.join("reg-test/world.json"),
            serde_json::to_string(&other).unwrap(),
        )
        .unwrap();
        claim(&rec).unwrap();
        release(&run);
        assert!(read(&run).unwrap().is_none());
        let mut old = rec.clone();
        old.message_version += 1;
        assert!(old
            .compatibility()
            .unwrap_err()
            .to_string()
            .contains("rebuild"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn known_pids_round_trip_and_records_carry_the_owner() {
        let k = KnownPids {
            leader: Some(42),
            agents: vec![(1, 100), (7, 107)],
        };
        let back = KnownPids::parse(&k.to_text());
        assert_eq!(back, k);
        assert_eq!(back.agent(7), Some(107));
        assert_eq!(back.agent(2), None);
        assert_eq!(KnownPids::parse("garbage\n3 x\n"), KnownPids::default());
        let run = RunName::new("uid-test").unwrap();
        let rec = WorldRecord::new(&run, vec![1], false, "lockstep", "x");
        assert_eq!(rec.uid, Some(current_uid()));
        // a record of an older build (no uid) still reads
        let old = r#"{"run":"a","pid":1,"iceoryx2":"x","message_version":1,"robots":[],"leader":false,"mode":"lockstep","scenario":"s"}"#;
        let r: WorldRecord = serde_json::from_str(old).unwrap();
        assert_eq!(r.uid, None);
    }

    #[test]
    fn pid_liveness() {
        assert!(pid_alive(std::process::id()));
        assert_eq!(own_pid(), std::process::id());
    }

    #[test]
    fn a_child_is_put_in_the_batch_class() {
        let mut child = std::process::Command::new("sleep")
            .arg("5")
            .spawn()
            .expect("sleep starts");
        assert!(!is_batch_scheduled(child.id()).unwrap());
        set_batch_scheduling(child.id()).unwrap();
        let batch = is_batch_scheduled(child.id()).unwrap();
        let _ = child.kill();
        let _ = child.wait();
        assert!(batch);
        assert!(
            set_batch_scheduling(child.id()).is_err(),
            "a reaped pid is refused"
        );
        assert!(!pid_alive(999_999_999));
    }
}
