//! Nothing simulated is lost and misbehaving processes are survived
//! (issue 7), with real world, agent and leader processes:
//! - a world killed with SIGKILL mid-run leaves complete, parseable files
//!   that hold every step up to the last one logged, every one ending at
//!   the step `summary.json` names — even when the kill lands between two
//!   files' writes (the write guard mends that) — and loses little;
//! - agents that send NaN torques or torques for a wrong step are logged
//!   and survived, the robot keeps its previous torque and the others are
//!   computed as if nothing happened;
//! - a divergence in a multi-process run stops it cleanly, output kept.
//!
//! The tests run one at a time (a lock): each starts a whole flock, and
//! one of them measures wall time.

use flock::body::Body;
use flock::model::Torque;
use flock_tests::*;
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn csv_rows(path: &Path) -> (csv::StringRecord, Vec<csv::StringRecord>) {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h = rd.headers().unwrap().clone();
    let rows: Vec<csv::StringRecord> = rd
        .records()
        .map(|r| r.unwrap_or_else(|e| panic!("{} does not parse: {e}", path.display())))
        .collect();
    for r in &rows {
        assert_eq!(r.len(), h.len(), "{}: a short row {r:?}", path.display());
    }
    (h, rows)
}

/// Every CSV file of a run folder parses, with whole rows.
fn every_csv_parses(dir: &Path) -> Vec<String> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "csv") {
            csv_rows(&p);
            names.push(p.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    names
}

/// Step index of a logged time (h = 0.01).
fn step_of(t: &str) -> u64 {
    let t: f64 = t.parse().unwrap();
    let k = (t / 0.01).round();
    assert!((k * 0.01 - t).abs() < 1e-9, "t = {t} is not a step");
    k as u64
}

/// Checks that trajectory.csv holds steps 0…K, each exactly once with every
/// robot in id order, all finite; returns K.
fn whole_steps(out: &Path, ids: &[u32]) -> u64 {
    let (h, rows) = csv_rows(&out.join("trajectory.csv"));
    assert_eq!(
        h.iter().collect::<Vec<_>>(),
        ["t", "id", "x", "y", "theta", "v", "omega", "tau_r", "tau_l"]
    );
    assert!(!rows.is_empty(), "nothing logged");
    assert_eq!(rows.len() % ids.len(), 0, "a partial step at the end");
    for (k, step) in rows.chunks(ids.len()).enumerate() {
        for (r, id) in step.iter().zip(ids) {
            assert_eq!(step_of(&r[0]), k as u64, "step {k}: {r:?}");
            assert_eq!(&r[1], id.to_string().as_str(), "step {k}: {r:?}");
            for f in 2..9 {
                let x: f64 = r[f].parse().unwrap();
                assert!(x.is_finite(), "step {k}: {r:?}");
            }
        }
    }
    (rows.len() / ids.len()) as u64 - 1
}

/// Checks that a per-step CSV (metrics, leader) holds steps 0…K once each;
/// returns K.
fn consecutive_steps(path: &Path) -> u64 {
    let (_, rows) = csv_rows(path);
    assert!(!rows.is_empty(), "{}: empty", path.display());
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(step_of(&r[0]), k as u64, "{}: {r:?}", path.display());
    }
    rows.len() as u64 - 1
}

/// After a kill of the world: waits (bounded) for its write guard to mend
/// the folder and exit (the folder's lock comes free, so no guard is left
/// behind), then checks that every file parses, that every per-step file
/// (trajectory, metrics, leader, latency) ends at the same step, and that
/// `summary.json` names it; returns it.
fn mended(out: &Path, ids: &[u32]) -> u64 {
    assert!(
        wait_unlocked(out, Duration::from_secs(10)),
        "{} stays locked: the write guard did not exit",
        out.display()
    );
    every_csv_parses(out);
    let k = whole_steps(out, ids);
    let mut ends = vec![("trajectory.csv", k)];
    for f in ["metrics.csv", "leader.csv"] {
        if out.join(f).exists() {
            ends.push((f, consecutive_steps(&out.join(f))));
        }
    }
    if out.join("latency.csv").exists() {
        let (_, rows) = csv_rows(&out.join("latency.csv"));
        for (i, r) in rows.iter().enumerate() {
            assert_eq!(r[0].parse::<usize>().unwrap(), i, "latency.csv: {r:?}");
        }
        ends.push(("latency.csv", rows.len() as u64 - 1));
    }
    let last = summary(out)["last_step"].as_u64();
    for (f, e) in &ends {
        assert_eq!(
            Some(*e),
            last,
            "{f} ends at step {e}, summary.json says {last:?}: {ends:?}"
        );
    }
    k
}

/// The last step an agent's trace holds (what the world sent it).
fn last_traced_step(trace: &Path) -> u64 {
    let text = std::fs::read_to_string(trace).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| l.split(',').next()?.parse().ok())
        .max()
        .expect("a traced step")
}

/// Kills the world of a running flock with SIGKILL `after` its trajectory
/// has `bytes` (so not just after a write), then checks that the agents
/// (and the leader) exit by themselves with code 3; returns the last step
/// the world had sent to agent 1.
fn kill_the_world(procs: &mut Procs, out: &Path, bytes: u64, after: Duration, trace: &Path) -> u64 {
    assert!(
        wait_for_bytes(&out.join("trajectory.csv"), bytes, Duration::from_secs(120)),
        "the run did not get going"
    );
    std::thread::sleep(after);
    procs.kill("world", libc::SIGKILL);
    let st = procs
        .wait("world", Duration::from_secs(10))
        .expect("killed");
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&st),
        Some(libc::SIGKILL)
    );
    let t = Instant::now();
    let labels: Vec<String> = procs
        .list
        .iter()
        .map(|(l, _)| l.clone())
        .filter(|l| l != "world")
        .collect();
    for l in &labels {
        let st = procs
            .wait(l, Duration::from_secs(10))
            .unwrap_or_else(|| panic!("{l} did not notice the dead world"));
        assert_eq!(st.code(), Some(flock_transport::exit::WORLD_GONE), "{l}");
    }
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "the processes took {:?} to notice",
        t.elapsed()
    );
    last_traced_step(trace)
}

/// Removes the registry entry a killed world left behind, as `world clean`
/// should: `flock_transport::cleanup::clean_run` removes the dead nodes and
/// stale services but not (yet) the dead world's `world.json`, so
/// `assert_clean` would find it. A no-op once `clean_run` does it.
fn remove_dead_world_record(run: &str, killed_pid: Option<u32>) {
    let r = flock_transport::RunName::new(run).unwrap();
    if let Ok(Some(rec)) = flock_transport::registry::read(&r) {
        if killed_pid.is_none_or(|p| p == rec.pid) && !rec.is_alive() {
            flock_transport::registry::remove_entry(&r);
        }
    }
}

/// Whatever happens to a test, what its dead processes left of the run is
/// removed (declare it before the `Procs`, so that they are dead by then).
struct Cleanup(String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        if let Ok(r) = flock_transport::RunName::new(&self.0) {
            let _ = flock_transport::cleanup::clean_run(&r);
        }
        remove_dead_world_record(&self.0, None);
    }
}

#[test]
fn a_world_killed_mid_run_leaves_whole_parseable_files() {
    let _g = serial();
    // chapter 7: a leader and an obstacle, so leader.csv too
    let Setup {
        run,
        dir,
        out,
        scen,
    } = Setup::new("sigkill", "thesis-ch7.toml", 600.0);
    let trace = dir.path().join("trace-1.csv");
    let _cleanup = Cleanup(run.clone());
    let mut procs = Procs::default();
    let world_pid = start_flock_each(&mut procs, &scen, "lockstep", &run, &out, &[], |id, a| {
        if id == 1 {
            a.arg("--trace").arg(&trace);
        }
    });
    // well past the first 64 KiB block
    let sent = kill_the_world(
        &mut procs,
        &out,
        300_000,
        Duration::from_millis(150),
        &trace,
    );
    // every file parses, whole rows, and ends at the step the summary
    // names (the last one written while the run went: it says the run did
    // not complete), once the write guard has mended what the kill tore
    let ids: Vec<u32> = (1..=10).collect();
    let k = mended(&out, &ids);
    let files = every_csv_parses(&out);
    for f in [
        "events.csv",
        "latency.csv",
        "leader.csv",
        "metrics.csv",
        "trajectory.csv",
    ] {
        assert!(files.iter().any(|n| n == f), "{f} missing: {files:?}");
    }
    assert_eq!(summary(&out)["completed"], false);
    eprintln!("lockstep: logged steps 0…{k}, the world had sent step {sent}");
    // little is lost: a block (64 KiB ≈ 70 steps here) or 100 ms of steps
    assert!(
        k <= sent && sent - k <= 300,
        "logged up to step {k}, the world had sent step {sent}"
    );
    // only events of this run, whole
    let (_, ev) = csv_rows(&out.join("events.csv"));
    assert!(ev.is_empty(), "{ev:?}");
    drop(procs);
    remove_dead_world_record(&run, Some(world_pid));
    assert_clean(&run);
}

#[test]
fn a_killed_realtime_world_loses_about_100_ms_at_most() {
    let _g = serial();
    let Setup {
        run,
        dir,
        out,
        scen,
    } = Setup::new("sigkillrt", "thesis-ch5.toml", 600.0);
    let trace = dir.path().join("trace-1.csv");
    let _cleanup = Cleanup(run.clone());
    let mut procs = Procs::default();
    let world_pid = start_flock_each(&mut procs, &scen, "realtime", &run, &out, &[], |id, a| {
        if id == 1 {
            a.arg("--trace").arg(&trace);
        }
    });
    // 10 ms per step: a 64 KiB block holds ~0.7 s of steps, the 100 ms rule
    // writes ~10 steps at a time. Kill it 350 ms after a write: on blocks
    // alone, nothing would have been written since.
    let sent = kill_the_world(
        &mut procs,
        &out,
        120_000,
        Duration::from_millis(350),
        &trace,
    );
    let ids: Vec<u32> = (1..=10).collect();
    let k = mended(&out, &ids);
    eprintln!("realtime: logged steps 0…{k}, the world had sent step {sent}");
    assert!(
        k <= sent && sent - k <= 25,
        "logged up to step {k}, the world had sent step {sent}: more than ~100 ms lost"
    );
    drop(procs);
    remove_dead_world_record(&run, Some(world_pid));
    assert_clean(&run);
}

/// Runs a world in-process into `out` with the test hook that makes it
/// SIGKILL itself between the first two files of its third group write
/// (`extra`: more options); waits for it and for the folder's lock to come
/// free; returns what the world (and its guard) said on stderr.
fn killed_mid_write(scen: &Path, out: &Path, extra: &[&str]) -> String {
    let mut c = std::process::Command::new(&bins().world);
    c.arg("run")
        .arg(scen)
        .args(["--quiet", "--test-kill-mid-write", "3"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .stderr(std::process::Stdio::piped());
    let mut procs = Procs::default();
    procs.spawn("world", &mut c);
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world kills itself");
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&st),
        Some(libc::SIGKILL),
        "{st:?}"
    );
    assert!(
        wait_unlocked(out, Duration::from_secs(10)),
        "the write guard did not exit"
    );
    // (the guard, which shares the world's stderr, has exited: this ends)
    procs.stderr_of("world")
}

#[test]
fn a_kill_between_two_files_of_one_write_is_mended_by_the_write_guard() {
    let _g = serial();
    let dir = TempDir::new("midwrite");
    let scen = with_duration("thesis-ch7.toml", 600.0, dir.path());
    let ids: Vec<u32> = (1..=10).collect();
    // without the guard, the kill tears the write: trajectory.csv (written
    // first) is a write ahead of metrics.csv and leader.csv, and of the
    // summary — what failed in CI once
    let bare = dir.path().join("bare");
    killed_mid_write(&scen, &bare, &["--test-no-guard"]);
    let kt = whole_steps(&bare, &ids);
    let km = consecutive_steps(&bare.join("metrics.csv"));
    assert!(kt > km, "trajectory.csv ends at {kt}, metrics.csv at {km}");
    assert_eq!(summary(&bare)["last_step"], km);
    // with it (the default), the guard cuts trajectory.csv back: every file
    // ends at the step summary.json names
    let out = dir.path().join("out");
    let err = killed_mid_write(&scen, &out, &[]);
    assert!(err.contains("cut back"), "{err}");
    let k = mended(&out, &ids);
    assert_eq!(summary(&out)["completed"], false);
    eprintln!("without the guard: steps 0…{kt} and 0…{km}; with it: 0…{k} everywhere");
    // the folder is free for the next world at once
    let next = std::process::Command::new(&bins().world)
        .arg("run")
        .arg(scenario("thesis-ch5.toml"))
        .args(["--quiet", "--force", "--out"])
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(
        next.status.success(),
        "{}",
        String::from_utf8_lossy(&next.stderr)
    );
    assert_eq!(summary(&out)["completed"], true);
    assert!(unlocked(&out) && !out.join(".lock").exists());
}

/// The in-process engine with robot `index`'s torque held from step `from`
/// on: what a world must compute when that robot's agent answers nonsense.
struct Holding {
    index: usize,
    from: u64,
}

impl world::Controllers for Holding {
    fn begin_step(&mut self, w: &mut world::World) -> anyhow::Result<Option<Body>> {
        world::InProcess.begin_step(w)
    }
    fn torques(&mut self, w: &mut world::World, torques: &mut [Torque]) -> anyhow::Result<()> {
        let held = torques[self.index];
        world::InProcess.torques(w, torques)?;
        if w.k >= self.from {
            torques[self.index] = held;
        }
        Ok(())
    }
}

fn holding_run(scen: &Path, out: &Path, index: usize, from: u64) {
    std::fs::create_dir_all(out).unwrap();
    let sc = flock_transport::load_scenario(scen).unwrap();
    assert!(run_with(sc, &mut Holding { index, from }, out).completed);
}

/// A lockstep flock where agent `bad` misbehaves from step `from` on.
fn misbehaving(kind: &str, bad: u32, from: u64, duration: f64) {
    let _g = serial();
    let Setup {
        run,
        dir,
        out,
        scen,
    } = Setup::new(kind, "thesis-ch5.toml", duration);
    let steps = (duration / 0.01).round() as u64;
    let _cleanup = Cleanup(run.clone());
    let mut procs = Procs::default();
    start_flock_each(&mut procs, &scen, "lockstep", &run, &out, &[], |id, a| {
        if id == bad {
            a.args(["--misbehave", kind, "--misbehave-from", &from.to_string()]);
        }
    });
    // bounded: a world that hangs on the bad agent fails here
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world does not hang on a misbehaving agent");
    assert!(st.success(), "world exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");

    // the run completed, with every file whole and no NaN anywhere
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert_eq!(s["non_finite"], false);
    every_csv_parses(&out);
    let ids: Vec<u32> = (1..=10).collect();
    assert_eq!(whole_steps(&out, &ids), steps);
    // the bad answers are rejected, counted and logged, for that robot only
    let (_, ev) = csv_rows(&out.join("events.csv"));
    let rejected: Vec<&csv::StringRecord> =
        ev.iter().filter(|e| &e[2] == "torque_rejected").collect();
    let n_bad = steps - from + 1;
    // lockstep waits for every answer up to its 1 s answer timeout: an
    // agent a busy machine starves past it is passed over, and the run
    // logs that as a deadline miss. Nothing else may happen to the others.
    let first_miss = ev
        .iter()
        .filter(|e| &e[2] == "deadline_miss")
        .map(|e| e[0].parse::<u64>().unwrap())
        .min();
    for e in &ev {
        if &e[3] != bad.to_string().as_str() {
            assert_eq!(&e[2], "deadline_miss", "an event of another robot: {e:?}");
            continue;
        }
        assert!(e[0].parse::<u64>().unwrap() >= from, "{e:?}");
        assert!(
            &e[2] == "torque_rejected" || &e[2] == "deadline_miss",
            "{e:?}"
        );
    }
    match first_miss {
        None => assert_eq!(rejected.len() as u64, n_bad, "{ev:?}"),
        // a step the bad agent was starved at has no (bad) answer to reject
        Some(_) => assert!(
            (1..=n_bad).contains(&(rejected.len() as u64)),
            "{} rejected: {ev:?}",
            rejected.len()
        ),
    }
    let why = match kind {
        "nan" => "non-finite torque",
        _ => "torque for step",
    };
    assert!(rejected.iter().all(|e| e[4].contains(why)), "{rejected:?}");
    assert_eq!(s["processes"]["rejected_torques"], rejected.len() as u64);
    assert!(s["events"]["agent_lost"].is_null(), "{}", s["events"]);

    // the bad robot keeps its previous torque; everyone else is computed by
    // the same law from what they see: the trajectory is, to the last bit,
    // the in-process one with that robot's torque held from `from` on
    let (_, rows) = csv_rows(&out.join("trajectory.csv"));
    let bad_rows: Vec<&csv::StringRecord> = rows
        .iter()
        .filter(|r| &r[1] == bad.to_string().as_str())
        .collect();
    let held = (
        &bad_rows[from as usize - 1][7],
        &bad_rows[from as usize - 1][8],
    );
    for r in &bad_rows[from as usize..] {
        assert_eq!((&r[7], &r[8]), held, "{r:?}");
    }
    let ip = dir.path().join("ip");
    holding_run(&scen, &ip, (bad - 1) as usize, from);
    // (up to the first miss, when the run reports one: from there on a
    // passed-over robot kept its torque, which the reference does not do)
    let upto = |d: &Path, f: &str, per_step: usize| -> Vec<String> {
        let text = std::fs::read_to_string(d.join(f)).unwrap();
        let rows: Vec<String> = text.lines().map(String::from).collect();
        let n = first_miss.map_or(rows.len(), |k| (1 + k as usize * per_step).min(rows.len()));
        rows[..n].to_vec()
    };
    if let Some(k) = first_miss {
        eprintln!("{kind}: a deadline miss at step {k}: the files compared up to it");
    }
    for (f, per_step) in [("trajectory.csv", 10), ("metrics.csv", 1)] {
        assert!(
            upto(&out, f, per_step) == upto(&ip, f, per_step),
            "{f} differs from the in-process run with robot {bad}'s torque held"
        );
    }
    assert_left_nothing(&run);
}

#[test]
fn an_agent_sending_nan_torques_is_rejected_and_survived() {
    misbehaving("nan", 4, 50, 2.0);
}

#[test]
fn an_agent_sending_torques_for_a_wrong_step_is_rejected_and_survived() {
    misbehaving("wrong-step", 7, 195, 2.0);
}

#[test]
fn a_multi_process_run_that_diverges_stops_cleanly_and_keeps_its_output() {
    let _g = serial();
    let run = unique_run("diverge");
    let dir = TempDir::new("diverge");
    let out = dir.path().join("out");
    let scen = dir.path().join("ch5-bound.toml");
    std::fs::write(
        &scen,
        std::fs::read_to_string(scenario("thesis-ch5.toml"))
            .unwrap()
            .replace("max_speed = 100.0", "max_speed = 6.9"),
    )
    .unwrap();
    let _cleanup = Cleanup(run.clone());
    let mut procs = Procs::default();
    let mut w = world_cmd(&scen, "lockstep", &run, &out);
    w.stderr(std::process::Stdio::piped());
    procs.spawn("world", &mut w);
    for id in 1..=10u32 {
        procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, id));
    }
    let st = procs
        .wait("world", Duration::from_secs(60))
        .expect("the world stops");
    assert_eq!(st.code(), Some(3));
    let err = procs.stderr_of("world");
    // the in-process engine on the same scenario is the reference: the
    // lockstep run diverges at its step, for its robot
    let ip = dir.path().join("in-process");
    std::fs::create_dir_all(&ip).unwrap();
    let reference = in_process(&scen, &ip);
    let want = reference
        .diverged
        .clone()
        .expect("the in-process run diverges too");
    assert_eq!(want.bound, Some(6.9));
    assert!(want.value > 6.9, "{want:?}");
    assert!(want.step >= 1 && want.t < 20.0, "{want:?}");
    assert!(
        err.contains(&format!(
            "diverged at t = {} s (robot {}): ",
            want.t, want.robot
        )) && err.contains("speed |v| [m/s] = ")
            && err.contains("exceeds the bound 6.9"),
        "{err}\nin-process: {want:?}"
    );
    // the agents are told to stop
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "{stuck:?}");
    for (l, c) in &mut procs.list {
        if l != "world" {
            assert!(c.try_wait().unwrap().unwrap().success(), "{l}");
        }
    }
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert_eq!(s["diverged"]["step"], want.step);
    assert_eq!(s["diverged"]["robot"], want.robot);
    every_csv_parses(&out);
    let ids: Vec<u32> = (1..=10).collect();
    // every step before the divergent one is logged whole, within the bound
    assert_eq!(whole_steps(&out, &ids), want.step - 1);
    assert_eq!(consecutive_steps(&out.join("metrics.csv")), want.step - 1);
    let (h, rows) = csv_rows(&out.join("trajectory.csv"));
    let vcol = h.iter().position(|c| c == "v").unwrap();
    for r in &rows {
        let v: f64 = r[vcol].parse().unwrap();
        assert!(v.abs() <= 6.9, "logged beyond the bound: {r:?}");
    }
    assert_left_nothing(&run);
}
