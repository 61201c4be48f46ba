//! Harness for the end-to-end tests: builds the binaries, starts
//! processes with unique run names, bounds every wait, kills what it started
//! (by pid) and checks that no iceoryx2 resource of the run is left.

pub mod hosts;

use flock_transport::RunName;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub struct Bins {
    pub world: PathBuf,
    pub agent: PathBuf,
    pub leader: PathBuf,
    pub bridge: PathBuf,
}

/// The world, agent and leader binaries of this build profile, built once
/// per test binary (cargo does nothing when they are up to date).
pub fn bins() -> &'static Bins {
    static BINS: OnceLock<Bins> = OnceLock::new();
    BINS.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        // …/target/<profile>/deps/<test>
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target/<profile>");
        let target_dir = profile_dir.parent().expect("target dir");
        let release = profile_dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args([
            "build",
            "-q",
            "-p",
            "flock-world",
            "-p",
            "flock-agent",
            "-p",
            "flock-leader",
            "-p",
            "flock-bridge",
            "--bins",
            // `agent --misbehave`: the same features as this test build
            // (the tests crate depends on the agent with them), so the
            // binary is not rebuilt back and forth
            "--features",
            "flock-agent/test-hooks",
        ])
        .arg("--target-dir")
        .arg(target_dir)
        .current_dir(workspace());
        if release {
            cmd.arg("--release");
        }
        let st = cmd.status().expect("running cargo build");
        assert!(st.success(), "building the binaries failed");
        Bins {
            world: profile_dir.join("world"),
            agent: profile_dir.join("agent"),
            leader: profile_dir.join("leader"),
            bridge: profile_dir.join("bridge"),
        }
    })
}

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn scenario(name: &str) -> PathBuf {
    workspace().join("scenarios").join(name)
}

/// The shipped scenario `name` (a 20 s run) lasting `seconds` instead,
/// written into `dir` as `<stem>-<seconds>s.toml`.
pub fn with_duration(name: &str, seconds: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name))
        .unwrap()
        .replace("duration = 20.0", &format!("duration = {seconds:?}"));
    let stem = name.trim_end_matches(".toml");
    let p = dir.join(format!("{stem}-{seconds}s.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The build profile of the binaries under test, for the scripts'
/// `FLOCK_PROFILE` (so that they use these binaries and build nothing new).
pub fn profile() -> &'static str {
    if bins().world.to_string_lossy().contains("/release/") {
        "release"
    } else {
        "debug"
    }
}

/// A run name no other test (or test process) uses.
pub fn unique_run(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(16)
        .collect();
    format!(
        "t{}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst),
        tag
    )
}

/// A fresh temporary folder, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("flock-e2e-{}", unique_run(tag)));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        TempDir(p)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Processes a test started; every one is killed (SIGKILL, by pid) and
/// reaped on drop, whatever happened.
#[derive(Default)]
pub struct Procs {
    pub list: Vec<(String, Child)>,
}

impl Procs {
    pub fn spawn(&mut self, label: &str, cmd: &mut Command) -> u32 {
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {label}: {e}"));
        let pid = child.id();
        self.list.push((label.to_string(), child));
        pid
    }

    pub fn get(&mut self, label: &str) -> &mut Child {
        &mut self
            .list
            .iter_mut()
            .find(|(l, _)| l == label)
            .expect("a started process")
            .1
    }

    /// Waits for `label` to exit, at most `timeout`.
    pub fn wait(&mut self, label: &str, timeout: Duration) -> Option<ExitStatus> {
        wait_timeout(self.get(label), timeout)
    }

    /// Waits for every process to exit, at most `timeout` in all; returns
    /// the labels of those still running (which are then killed).
    pub fn wait_all(&mut self, timeout: Duration) -> Vec<String> {
        let end = Instant::now() + timeout;
        let mut stuck = Vec::new();
        for (label, c) in &mut self.list {
            let left = end.saturating_duration_since(Instant::now());
            if wait_timeout(c, left).is_none() {
                stuck.push(label.clone());
            }
        }
        self.kill_all();
        stuck
    }

    pub fn kill(&mut self, label: &str, signal: i32) {
        let pid = self.get(label).id();
        // SAFETY: a signal to a child we started and have not reaped.
        unsafe {
            libc::kill(pid as libc::pid_t, signal);
        }
    }

    /// What `label`, started with a piped stderr, wrote there (read to its
    /// end: call it once the process has exited).
    pub fn stderr_of(&mut self, label: &str) -> String {
        use std::io::Read;
        let mut err = String::new();
        self.get(label)
            .stderr
            .take()
            .expect("a piped stderr")
            .read_to_string(&mut err)
            .expect("stderr reads");
        err
    }

    pub fn kill_all(&mut self) {
        for (_, c) in &mut self.list {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        self.kill_all();
    }
}

pub fn wait_timeout(c: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let end = Instant::now() + timeout;
    loop {
        if let Ok(Some(st)) = c.try_wait() {
            return Some(st);
        }
        if Instant::now() >= end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until `f` holds, at most `timeout`.
pub fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    f()
}

/// Waits up to `timeout` until the file at `path` has more than `bytes`
/// (a run's trajectory: the run has got going).
pub fn wait_for_bytes(path: &Path, bytes: u64, timeout: Duration) -> bool {
    wait_until(timeout, || {
        std::fs::metadata(path).is_ok_and(|m| m.len() > bytes)
    })
}

/// Whether nothing holds the lock of output folder `out` (flock(2) of its
/// `.lock`, taken and let go at once): no world writes it, and no write
/// guard is still mending it. No lock file: nobody holds it.
pub fn unlocked(out: &Path) -> bool {
    let Ok(f) = std::fs::File::open(out.join(".lock")) else {
        return true;
    };
    // SAFETY: flock on a descriptor we own (closed, so let go, on return).
    let rc = unsafe {
        libc::flock(
            std::os::fd::AsRawFd::as_raw_fd(&f),
            libc::LOCK_EX | libc::LOCK_NB,
        )
    };
    rc == 0
}

/// Waits (at most `timeout`) until output folder `out` is [`unlocked`]:
/// after a kill of its world, the write guard has mended the files and
/// exited (so it is not left behind either). Whether it came free.
pub fn wait_unlocked(out: &Path, timeout: Duration) -> bool {
    wait_until(timeout, || unlocked(out))
}

/// Everything of run `run` still in iceoryx2 (after cleaning up what dead
/// processes left, as a user's `world clean` would).
pub fn leftovers(run: &str) -> Vec<String> {
    let r = RunName::new(run).expect("run name");
    flock_transport::cleanup::leftovers(&r)
}

/// Asserts that nothing of the run remains, cleaning what killed processes
/// left first (a killed process cannot clean after itself).
pub fn assert_clean(run: &str) {
    let r = RunName::new(run).expect("run name");
    let _ = flock_transport::cleanup::clean_run(&r);
    let left = flock_transport::cleanup::leftovers(&r);
    assert!(left.is_empty(), "run {run} left: {left:?}");
    let dir = flock_transport::registry::run_dir(&r);
    assert!(
        !dir.exists(),
        "run {run} left its registry entry {}",
        dir.display()
    );
}

/// Asserts that nothing of the run remains *without* cleaning first: the
/// processes must have removed everything themselves.
pub fn assert_left_nothing(run: &str) {
    let left = leftovers(run);
    assert!(left.is_empty(), "run {run} left: {left:?}");
}

/// A `world run` command of a multi-process run.
pub fn world_cmd(scenario: &Path, mode: &str, run: &str, out: &Path) -> Command {
    let mut c = Command::new(&bins().world);
    c.arg("run")
        .arg(scenario)
        .args([
            "--mode",
            mode,
            "--run",
            run,
            "--quiet",
            "--force",
            "--startup-timeout",
            "60",
        ])
        .arg("--out")
        .arg(out);
    c
}

pub fn agent_cmd(run: &str, id: u32) -> Command {
    let mut c = Command::new(&bins().agent);
    c.args(["--run", run, "--id", &id.to_string(), "--wait-world", "60"]);
    c
}

pub fn leader_cmd(run: &str, scenario: &Path) -> Command {
    let mut c = Command::new(&bins().leader);
    c.args(["--run", run, "--wait-world", "60", "--scenario"])
        .arg(scenario);
    c
}

/// Starts a whole flock: the world, then the leader and one agent per robot.
pub fn start_flock(procs: &mut Procs, scenario: &Path, mode: &str, run: &str, out: &Path) {
    start_flock_with(procs, scenario, mode, run, out, &[]);
}

/// [`start_flock`] with more arguments for the world.
pub fn start_flock_with(
    procs: &mut Procs,
    scenario: &Path,
    mode: &str,
    run: &str,
    out: &Path,
    world_args: &[&str],
) {
    start_flock_each(procs, scenario, mode, run, out, world_args, |_, _| {});
}

/// [`start_flock_with`], each agent's command first given to `agent` with
/// its robot id (extra options for some: a trace, a misbehaviour); returns
/// the world's pid.
pub fn start_flock_each(
    procs: &mut Procs,
    scenario: &Path,
    mode: &str,
    run: &str,
    out: &Path,
    world_args: &[&str],
    agent: impl Fn(u32, &mut Command),
) -> u32 {
    let sc = flock_transport::load_scenario(scenario).expect("scenario");
    let world = procs.spawn(
        "world",
        world_cmd(scenario, mode, run, out).args(world_args),
    );
    if sc.leader.is_some() {
        procs.spawn("leader", &mut leader_cmd(run, scenario));
    }
    for &id in &sc.ids {
        let mut a = agent_cmd(run, id);
        agent(id, &mut a);
        procs.spawn(&format!("agent-{id}"), &mut a);
    }
    world
}

/// What most process tests set up first: a unique run name, a scratch
/// folder (removed on drop) holding the shipped scenario `name` cut to
/// `seconds`, and the run's output folder in it.
pub struct Setup {
    pub run: String,
    pub dir: TempDir,
    pub out: PathBuf,
    pub scen: PathBuf,
}

impl Setup {
    pub fn new(tag: &str, name: &str, seconds: f64) -> Self {
        let run = unique_run(tag);
        let dir = TempDir::new(tag);
        let out = dir.path().join("out");
        let scen = with_duration(name, seconds, dir.path());
        Setup {
            run,
            dir,
            out,
            scen,
        }
    }
}

pub fn summary(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json parses")
}

/// Runs a scenario in-process (through the library) into `out`.
pub fn in_process(scenario: &Path, out: &Path) -> world::observe::Summary {
    let sc = flock_transport::load_scenario(scenario).expect("scenario");
    run_with(sc, &mut world::InProcess, out)
}

/// Runs `sc` through the library into `out`, the torques from `ctl` (the
/// in-process engine, or one that changes some of its torques).
pub fn run_with(
    sc: flock::Scenario,
    ctl: &mut dyn world::Controllers,
    out: &Path,
) -> world::observe::Summary {
    let w = world::World::new(sc);
    let mut o = world::output::RunOutput::create(out, &w, world::output::LogOptions::default())
        .expect("output");
    world::run(w, ctl, &mut o, "in-process", &mut (), &|| false)
        .expect("in-process run")
        .summary
}

/// The in-process engine replaying what a multi-process run reports: the
/// leader as its `leader.csv` logged it, and the torque of each robot held
/// at each step its `events.csv` logs a deadline miss for (within the
/// safeguard's limits, as the world holds it: `World::held_torque`).
pub struct Replay {
    pub leader: Vec<flock::Body>,
    pub held: std::collections::BTreeSet<(u64, usize)>,
}

impl world::Controllers for Replay {
    fn begin_step(&mut self, w: &mut world::World) -> anyhow::Result<Option<flock::Body>> {
        Ok(w.leader_profile().map(|_| self.leader[w.k as usize]))
    }
    fn torques(
        &mut self,
        w: &mut world::World,
        torques: &mut [flock::Torque],
    ) -> anyhow::Result<()> {
        let previous = torques.to_vec();
        world::InProcess.torques(w, torques)?;
        for (i, tau) in torques.iter_mut().enumerate() {
            if self.held.contains(&(w.k, i)) {
                *tau = w.held_torque(i, previous[i]);
            }
        }
        Ok(())
    }
}

/// Replays the multi-process run in `run_out` (see [`Replay`]) into `out`:
/// its `trajectory.csv` and `metrics.csv` must be those of the run, byte
/// for byte, however many misses a busy machine caused.
pub fn replay(scenario: &std::path::Path, run_out: &std::path::Path, out: &std::path::Path) {
    let sc = flock_transport::load_scenario(scenario).unwrap();
    let index = |id: &str| {
        let id: u32 = id.parse().unwrap();
        sc.ids.iter().position(|&i| i == id).unwrap()
    };
    let mut rd = csv::Reader::from_path(run_out.join("events.csv")).unwrap();
    let held = rd
        .records()
        .map(|r| r.unwrap())
        .filter(|r| &r[2] == "deadline_miss")
        .map(|r| (r[0].parse().unwrap(), index(&r[3])))
        .collect();
    let leader = match csv::Reader::from_path(run_out.join("leader.csv")) {
        Ok(mut rd) => rd
            .records()
            .map(|r| {
                let r = r.unwrap();
                let f = |k: usize| r[k].parse::<f64>().unwrap();
                flock::Body {
                    p: [f(1), f(2)],
                    theta: f(3),
                    v: f(4),
                    omega: f(5),
                }
            })
            .collect(),
        Err(_) => Vec::new(),
    };
    std::fs::create_dir_all(out).unwrap();
    let s = run_with(sc, &mut Replay { leader, held }, out);
    assert!(s.completed);
}

/// A run's `events.csv` as (step, kind, robot, detail) rows.
pub fn events(out: &Path) -> Vec<(u64, String, String, String)> {
    let mut rd = csv::Reader::from_path(out.join("events.csv")).expect("events.csv");
    rd.records()
        .map(|r| {
            let r = r.unwrap();
            let field = |k: usize| r[k].to_string();
            (r[0].parse().unwrap(), field(2), field(3), field(4))
        })
        .collect()
}

/// The lines of `dir`/`file` after its header.
pub fn data_rows(dir: &Path, file: &str) -> Vec<String> {
    std::fs::read_to_string(dir.join(file))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
        .lines()
        .skip(1)
        .map(String::from)
        .collect()
}

/// Rows of a CSV file, each whole.
pub fn whole_rows(path: &Path) -> Vec<csv::StringRecord> {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let n = rd.headers().unwrap().len();
    rd.records()
        .map(|r| {
            let r = r.unwrap_or_else(|e| panic!("{} does not parse: {e}", path.display()));
            assert_eq!(r.len(), n, "{}: a torn row {r:?}", path.display());
            r
        })
        .collect()
}

/// The last step of every per-step file of a run folder (h = 0.01), after
/// checking that each holds steps 0…K once each (the trajectory: whole
/// steps of `robots` rows). Returns (file, K).
pub fn last_steps(out: &Path, robots: usize) -> Vec<(String, i64)> {
    let step_of_t = |t: &str| (t.parse::<f64>().unwrap() / 0.01).round() as i64;
    let mut v = Vec::new();
    for f in ["trajectory.csv", "metrics.csv", "leader.csv", "latency.csv"] {
        let p = out.join(f);
        if !p.exists() {
            continue;
        }
        let r = whole_rows(&p);
        let per = if f == "trajectory.csv" { robots } else { 1 };
        assert_eq!(r.len() % per, 0, "{f}: a partial step");
        for (k, chunk) in r.chunks(per).enumerate() {
            for row in chunk {
                let s = if f == "latency.csv" {
                    row[0].parse::<i64>().unwrap()
                } else {
                    step_of_t(&row[0])
                };
                assert_eq!(s, k as i64, "{f}: step {k} missing or twice: {row:?}");
            }
        }
        v.push((f.to_string(), (r.len() / per) as i64 - 1));
    }
    v
}

/// Asserts that nothing of a multi-process run's files was lost: every
/// per-step file (trajectory, metrics, leader, latency) parses, holds each
/// step 0…K once (whole steps of `robots` rows in the trajectory), and ends
/// at the step K that `summary.json` names; returns K.
pub fn assert_whole_run(out: &Path, robots: usize) -> i64 {
    let ends = last_steps(out, robots);
    let s = summary(out);
    let k = s["last_step"].as_i64().expect("summary.json has last_step");
    for (f, e) in &ends {
        assert_eq!(
            *e, k,
            "{f} ends at step {e}, summary.json says {k}: {ends:?}"
        );
    }
    assert!(ends.iter().any(|(f, _)| f == "latency.csv"), "{ends:?}");
    k
}

/// An agent that dies after its hello but before step 0 (issue 13), in
/// `mode` (`lockstep` or `realtime`): the run starts (the agent was there), the agent is lost at step 0 with an
/// `agent_lost` event, the lost policy applies to its robot from step 0 on,
/// and the run does not pass for one with every robot controlled: the
/// summary lists the robot as never controlled and the printed summary
/// says so.
pub fn dead_after_hello(mode: &str) {
    let dead = 10u32;
    let run = unique_run("hello0");
    let dir = TempDir::new("hello0");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch5.toml", 2.0, dir.path());
    let mut procs = Procs::default();
    // the world as a user starts it (not --quiet): what it prints is read
    let mut w = Command::new(&bins().world);
    w.arg("run")
        .arg(&scen)
        .args(["--mode", mode, "--run", &run, "--force"])
        .args(["--startup-timeout", "60", "--lost", "coast", "--out"])
        .arg(&out)
        .stdout(Stdio::piped());
    procs.spawn("world", &mut w);
    for id in 1..=10u32 {
        let mut a = agent_cmd(&run, id);
        if id == dead {
            a.args(["--misbehave", "exit-after-hello"]);
        }
        procs.spawn(&format!("agent-{id}"), &mut a);
    }
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    let mut said = String::new();
    procs
        .get("world")
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut said)
        .unwrap();
    assert!(st.success(), "{st:?}\n{said}");
    let st = procs
        .wait(&format!("agent-{dead}"), Duration::from_secs(20))
        .expect("the agent exited after its hello");
    assert_eq!(st.code(), Some(1));
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    let ev = events(&out);
    let lost: Vec<_> = ev.iter().filter(|e| e.1 == "agent_lost").collect();
    assert_eq!(lost.len(), 1, "{ev:?}");
    assert_eq!((lost[0].0, lost[0].2.as_str()), (0, "10"), "{ev:?}");
    assert!(lost[0].3.contains("robot coast"), "{lost:?}");
    // the policy from step 0 on: no torque on robot 10 at any step
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let r10: Vec<csv::StringRecord> = rd
        .records()
        .map(|r| r.unwrap())
        .filter(|r| r[1] == *dead.to_string())
        .collect();
    assert_eq!(r10.len(), 201);
    assert!(
        r10.iter().all(|r| &r[7] == "0.0" && &r[8] == "0.0"),
        "robot {dead} had a torque: {:?}",
        r10.iter().find(|r| &r[7] != "0.0")
    );
    // it says so: in summary.json and in what the world printed
    assert_eq!(s["processes"]["never_controlled"], serde_json::json!([10]));
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert!(
        said.contains("NOT CONTROLLED: robots 10 never had a torque"),
        "{said}"
    );
    assert!(
        said.contains(": completed, but robots 10 never controlled,"),
        "{said}"
    );
    assert_eq!(assert_whole_run(&out, 10), 200);
    // what the dead agent left in shared memory the world removed at the
    // end of the run (nothing is cleaned here first)
    assert_left_nothing(&run);
}

/// Asserts that the lockstep multi-process run in `mp` of `scen` is the
/// in-process run (made in `dir`/ip) to the byte, up to its first deadline
/// miss (a starved agent passed over at the answer timeout, logged), and
/// the in-process law with exactly those misses held after it (a replay in
/// `dir`/replay). Returns the run's summary.
pub fn assert_matches_in_process(
    name: &str,
    scen: &Path,
    mp: &Path,
    dir: &Path,
) -> serde_json::Value {
    let ip = dir.join("ip");
    std::fs::create_dir_all(&ip).unwrap();
    in_process(scen, &ip);
    let s = summary(mp);
    assert_eq!(s["completed"], true);
    assert_eq!(s["processes"]["timing"], "lockstep");
    // lockstep waits for every answer, up to the 1 s answer timeout: an
    // agent starved past it (a busy machine) is passed over and its robot
    // keeps its torque. The run says so (a deadline miss, logged): up to
    // that step the run is still the in-process one, to the byte.
    let misses = s["processes"]["deadline_misses"].as_u64().unwrap();
    let first_miss = {
        let mut rd = csv::Reader::from_path(mp.join("events.csv")).unwrap();
        rd.records()
            .map(|r| r.unwrap())
            .filter(|r| &r[2] == "deadline_miss")
            .map(|r| r[0].parse::<usize>().unwrap())
            .min()
    };
    assert_eq!(
        misses == 0,
        first_miss.is_none(),
        "misses {misses}, logged from {first_miss:?}"
    );
    // (a leader passed over is the profile's: leader_misses, no event; its
    // row differs from that step on, or not at all)
    let leader_misses = s["processes"]["leader_misses"].as_u64().unwrap();
    let first_leader_diff = if mp.join("leader.csv").exists() {
        let (a, b) = (data_rows(mp, "leader.csv"), data_rows(&ip, "leader.csv"));
        assert_eq!(a.len(), b.len());
        a.iter().zip(&b).position(|(x, y)| x != y)
    } else {
        None
    };
    if leader_misses == 0 {
        assert_eq!(
            first_leader_diff, None,
            "{name}: no leader miss, yet its path differs"
        );
    }
    let first_miss = [first_miss, first_leader_diff].into_iter().flatten().min();
    let robots = s["robots"].as_u64().unwrap() as usize;
    let rows_upto = |d: &std::path::Path, f: &str, per_step: usize| -> Vec<String> {
        let text = std::fs::read_to_string(d.join(f)).unwrap();
        let rows: Vec<String> = text.lines().map(String::from).collect();
        // the header, and the steps before the first miss
        let n = first_miss.map_or(rows.len(), |k| (1 + k * per_step).min(rows.len()));
        rows[..n].to_vec()
    };
    let mut files = vec![("trajectory.csv", robots), ("metrics.csv", 1)];
    if scen.to_string_lossy().contains("ch5") {
        assert!(!mp.join("leader.csv").exists());
    } else {
        files.push(("leader.csv", 1));
    }
    for (f, per_step) in files {
        let (a, b) = (rows_upto(mp, f, per_step), rows_upto(&ip, f, per_step));
        assert_eq!(a.len(), b.len(), "{name}: {f}");
        assert!(
            a == b,
            "{name}: {f} differs between lockstep and in-process (before step {first_miss:?})"
        );
    }
    // and after it too, the run is the law with exactly those misses held
    let rp = dir.join("replay");
    replay(scen, mp, &rp);
    for f in ["trajectory.csv", "metrics.csv"] {
        assert!(
            std::fs::read(mp.join(f)).unwrap() == std::fs::read(rp.join(f)).unwrap(),
            "{name}: {f} is not the in-process law with the run's {misses} misses held"
        );
    }
    if first_miss.is_none() {
        // and nothing else: the whole files are equal
        for f in ["trajectory.csv", "metrics.csv"] {
            assert!(std::fs::read(mp.join(f)).unwrap() == std::fs::read(ip.join(f)).unwrap());
        }
    } else {
        eprintln!(
            "{name}: {misses} deadline misses, {leader_misses} leader misses, the first at step {first_miss:?}: compared up to it"
        );
    }
    s
}
