//! The scripts as a user runs them: `spawn.sh` into a folder the world
//! refuses, `kill-agent.sh` and `chaos.sh` choosing among the flocks on the
//! machine, `spawn.sh --emulate` placing agents on an emulated second host.
//! Each test has a run registry of its own (`FLOCK_RUNTIME_DIR`),
//! so that flocks of other tests running meanwhile are not seen.

use flock_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

/// A script of `scripts/`, with the test's profile and registry.
fn script(name: &str, runtime: &Path) -> Command {
    let mut c = Command::new(workspace().join("scripts").join(name));
    c.env("FLOCK_PROFILE", profile())
        .env("FLOCK_RUNTIME_DIR", runtime);
    c
}

/// Runs a command to its end, at most `secs`, its output captured in files.
fn run_bounded(c: &mut Command, dir: &Path, label: &str, secs: u64) -> Output {
    let out = dir.join(format!("{label}.stdout"));
    let err = dir.join(format!("{label}.stderr"));
    c.stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap());
    let mut procs = Procs::default();
    procs.spawn(label, c);
    let status = procs
        .wait(label, Duration::from_secs(secs))
        .unwrap_or_else(|| panic!("{label} did not end within {secs} s"));
    Output {
        status,
        stdout: std::fs::read(out).unwrap(),
        stderr: std::fs::read(err).unwrap(),
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Pids of processes whose command line holds `pattern` (pgrep -f).
fn pgrep(pattern: &str) -> Vec<u32> {
    let o = Command::new("pgrep")
        .args(["-f", "--", pattern])
        .output()
        .expect("pgrep");
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// A registry record as a world writes it, for a world that is not ours.
fn fake_record(runtime: &Path, run: &str, pid: u32, uid: u32) {
    let d = runtime.join(run);
    std::fs::create_dir_all(&d).unwrap();
    let rec = serde_json::json!({
        "run": run, "pid": pid, "iceoryx2": "x", "message_version": 0,
        "robots": [1, 2], "leader": false, "mode": "lockstep",
        "scenario": "fake", "scenario_path": "", "uid": uid,
    });
    std::fs::write(d.join("world.json"), rec.to_string()).unwrap();
}

fn my_uid() -> u32 {
    // SAFETY: getuid cannot fail.
    unsafe { libc::getuid() }
}

#[test]
fn spawn_sh_into_a_refused_folder_starts_nothing_and_writes_nothing() {
    let dir = TempDir::new("spawnrefused");
    let runtime = dir.path().join("registry");
    let run = unique_run("spawnrefused");
    let scen = with_duration("thesis-ch5.toml", 2.0, dir.path());
    // the folder of an earlier run
    let out = dir.path().join("earlier");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::copy(&scen, out.join("scenario.toml")).unwrap();
    std::fs::write(out.join("summary.json"), "{}").unwrap();
    let before = files_in(&out);
    bins();
    let t = std::time::Instant::now();
    let o = run_bounded(
        script("spawn.sh", &runtime)
            .arg(&scen)
            .args(["--mode", "lockstep", "--run", &run, "--out"])
            .arg(&out),
        dir.path(),
        "spawn",
        120,
    );
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    assert_eq!(
        o.status.code(),
        Some(2),
        "a refused folder is bad input: {said}"
    );
    // the world's reason and spawn.sh's own message
    assert!(said.contains("is not empty"), "{said}");
    assert!(said.contains("spawn.sh: the world did not start"), "{said}");
    // no agent was started (none is left, none wrote a log)
    assert!(pgrep(&format!("--run {run} ")).is_empty(), "{said}");
    assert!(!out.join("logs").exists(), "{said}");
    assert_eq!(files_in(&out), before, "{said}");
    assert!(
        t.elapsed() < Duration::from_secs(60),
        "refusing took {:?}",
        t.elapsed()
    );
}

#[test]
fn kill_agent_and_chaos_act_only_on_this_users_flock_by_the_pid_its_world_knows() {
    let dir = TempDir::new("scoped");
    let runtime = dir.path().join("registry");
    std::fs::create_dir_all(&runtime).unwrap();
    bins();
    // nothing running
    let o = run_bounded(
        script("kill-agent.sh", &runtime).arg("1"),
        dir.path(),
        "k0",
        60,
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("no flock of yours is running"),
        "{}",
        text(&o)
    );

    // another user's flock (pid 1 is alive): listed, never touched
    let other = unique_run("otheruser");
    fake_record(&runtime, &other, 1, my_uid().wrapping_add(1));
    let o = run_bounded(
        script("kill-agent.sh", &runtime).arg("1"),
        dir.path(),
        "k1",
        60,
    );
    let said = text(&o);
    assert_eq!(o.status.code(), Some(1), "{said}");
    assert!(said.contains("no flock of yours is running"), "{said}");
    assert!(
        said.contains("other users' flocks") && said.contains(&other),
        "{said}"
    );
    let o = run_bounded(
        script("kill-agent.sh", &runtime).args(["--run", &other, "1"]),
        dir.path(),
        "k2",
        60,
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("another user"), "{}", text(&o));
    let o = run_bounded(
        script("chaos.sh", &runtime).args(["--duration", "1"]),
        dir.path(),
        "c1",
        60,
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("no flock of yours is running"),
        "{}",
        text(&o)
    );

    // a decoy whose command line looks like agent 1's (what matching by
    // binary path and arguments would kill), started before the flock
    let run = unique_run("scoped");
    let mut procs = Procs::default();
    let decoy = procs.spawn(
        "decoy",
        Command::new("bash")
            .args([
                "-c",
                // exec: the decoy is this very pid (which kill_all kills),
                // its command line that of agent 1 of this run
                "exec -a \"/x/target/debug/agent --run $0 --id 1\" sleep 300",
                &run,
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let scen = with_duration("thesis-ch5.toml", 300.0, dir.path());
    let out = dir.path().join("out");
    let sc = flock_transport::load_scenario(&scen).unwrap();
    procs.spawn(
        "world",
        world_cmd(&scen, "realtime", &run, &out).env("FLOCK_RUNTIME_DIR", &runtime),
    );
    for id in &sc.ids {
        procs.spawn(
            &format!("agent-{id}"),
            agent_cmd(&run, *id).env("FLOCK_RUNTIME_DIR", &runtime),
        );
    }
    let agent1 = procs.get("agent-1").id();
    // the world knows agent 1's pid once the run is under way
    let known = || {
        Command::new(&bins().world)
            .args(["runs", "--run", &run, "--agent-pid", "1"])
            .env("FLOCK_RUNTIME_DIR", &runtime)
            .output()
            .ok()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    assert!(
        wait_until(Duration::from_secs(90), || known()
            == Some(agent1.to_string())),
        "the world never reported agent 1's pid {agent1}: {:?}",
        known()
    );

    // two flocks of this user: refused, both listed
    let second = unique_run("second");
    fake_record(&runtime, &second, decoy, my_uid());
    for (label, name) in [("k3", "kill-agent.sh"), ("c2", "chaos.sh")] {
        let mut c = script(name, &runtime);
        if name == "kill-agent.sh" {
            c.arg("1");
        }
        let o = run_bounded(&mut c, dir.path(), label, 60);
        let said = text(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {said}");
        assert!(said.contains("several of your flocks"), "{name}: {said}");
        assert!(
            said.contains(&run) && said.contains(&second),
            "{name}: {said}"
        );
        assert!(
            !said.contains(&other),
            "{name} listed another user's run: {said}"
        );
    }
    std::fs::remove_dir_all(runtime.join(&second)).unwrap();

    // one flock of this user: kill-agent.sh kills agent 1 by the pid its
    // world knows, not the decoy
    let o = run_bounded(
        script("kill-agent.sh", &runtime).arg("1"),
        dir.path(),
        "k4",
        60,
    );
    let said = text(&o);
    assert!(o.status.success(), "{said}");
    assert!(
        said.contains(&format!("killed agent 1 of run '{run}' (pid {agent1})")),
        "{said}"
    );
    assert!(
        procs.wait("agent-1", Duration::from_secs(10)).is_some(),
        "agent 1 still runs: {said}"
    );
    assert!(
        procs.get("decoy").try_wait().unwrap().is_none(),
        "the decoy was killed: {said}"
    );
    // a robot whose agent the world knows is dead: nothing to kill
    let o = run_bounded(
        script("kill-agent.sh", &runtime).arg("1"),
        dir.path(),
        "k5",
        60,
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("has no live agent"), "{}", text(&o));

    // stop the flock cleanly
    procs.kill("world", libc::SIGINT);
    assert!(
        procs.wait("world", Duration::from_secs(30)).is_some(),
        "the world did not stop"
    );
    procs.kill_all();
    assert_clean_in(&run, &runtime);
}

/// [`assert_clean`] for a run of a registry of its own.
fn assert_clean_in(run: &str, runtime: &Path) {
    let r = flock_transport::RunName::new(run).unwrap();
    let _ = flock_transport::cleanup::clean_run(&r);
    let left = flock_transport::cleanup::leftovers(&r);
    assert!(left.is_empty(), "run {run} left: {left:?}");
    assert!(
        !runtime.join(run).join("world.json").exists(),
        "run {run} left its registry entry"
    );
}

/// The names of the network namespaces (`ip netns list`) and of the links
/// (`ip -o link`) of this machine that start with `prefix`.
fn netns_and_links(prefix: &str) -> Vec<String> {
    let mut names = Vec::new();
    if let Ok(o) = Command::new("ip").args(["netns", "list"]).output() {
        names.extend(
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split_whitespace().next())
                .filter(|n| n.starts_with(&format!("flk-{prefix}")))
                .map(|n| format!("netns {n}")),
        );
    }
    if let Ok(o) = Command::new("ip").args(["-o", "link"]).output() {
        names.extend(
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter_map(|l| l.split(':').nth(1))
                .map(|n| n.trim().split('@').next().unwrap_or("").to_string())
                .filter(|n| n.starts_with(&format!("flk{prefix}")))
                .map(|n| format!("link {n}")),
        );
    }
    names.sort();
    names
}

#[test]
fn spawn_sh_emulate_runs_robots_6_to_10_on_a_second_host_and_leaves_nothing() {
    // only to know whether this machine can emulate a host (it is removed at once)
    let Some(probe) = flock_tests::hosts::EmulatedHost::up("spawn.sh --emulate") else {
        return;
    };
    drop(probe);
    let dir = TempDir::new("spawnemulate");
    let runtime = dir.path().join("registry");
    let run = unique_run("spawnemulate");
    let scen = with_duration("thesis-ch7.toml", 3.0, dir.path());
    let out = dir.path().join("out");
    // spawn.sh names its hosts s<pid>: those there before are not this run's
    let before = netns_and_links("s");
    let _guard = HostsGuard::new();
    bins();
    let o = run_bounded(
        script("spawn.sh", &runtime)
            .arg(&scen)
            .args(["--mode", "lockstep", "--run", &run, "--out"])
            .arg(&out)
            .args(["--emulate", "6-10", "--", "--quiet"]),
        dir.path(),
        "spawn",
        900,
    );
    let said = text(&o);
    assert_eq!(o.status.code(), Some(0), "{said}");
    let host = host_named(&said);
    let sum = summary(&out);
    assert_eq!(sum["completed"], true, "{said}");
    assert_eq!(sum["processes"]["timing"], "lockstep");
    // robots 6–10 went through the bridges (their hops are in
    // latency.json), 1–5 did not
    let lat: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    for id in 1..=10u32 {
        let hops = &lat["per_agent"][id.to_string()]["bridges_round_trip"]["count"];
        if id >= 6 {
            assert!(
                hops.as_u64().is_some_and(|n| n > 0),
                "robot {id} is remote, yet has no hop figures: {}",
                lat["per_agent"]
            );
        } else {
            assert!(hops.is_null(), "robot {id} is local, yet has hops: {hops}");
        }
    }
    // the other host's processes wrote their log through spawn.sh
    let remote_log = std::fs::read_to_string(out.join("logs/remote.log")).unwrap_or_default();
    assert!(
        remote_log.contains("remote.sh: the run is over"),
        "{remote_log}"
    );
    // nothing is left: no process of the run (here or on the other host),
    // no namespace, link or state of the emulated host, no shared memory
    assert!(pgrep(&format!("--run {run} ")).is_empty(), "{said}");
    let after: Vec<String> = netns_and_links("s")
        .into_iter()
        .filter(|n| !before.contains(n))
        .collect();
    assert!(after.is_empty(), "left behind: {after:?}");
    assert_host_gone(&host);
    assert_clean_in(&run, &runtime);
}

/// On a failed test (a panic, after which the harness SIGKILLs spawn.sh
/// and its trap cannot run): removes the emulated hosts spawn.sh made
/// (named s<pid>) that were not there when the guard was made.
struct HostsGuard(Vec<String>);

impl HostsGuard {
    fn hosts() -> Vec<String> {
        std::fs::read_dir("/run/flocksim-hosts")
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with('s'))
                    .collect()
            })
            .unwrap_or_default()
    }
    fn new() -> Self {
        HostsGuard(Self::hosts())
    }
}

impl Drop for HostsGuard {
    fn drop(&mut self) {
        if std::thread::panicking() {
            for h in Self::hosts().into_iter().filter(|h| !self.0.contains(h)) {
                let _ = Command::new(workspace().join("scripts/emulate-host.sh"))
                    .args(["down", &h])
                    .status();
            }
        }
    }
}

/// The emulated host `spawn.sh` named on stderr ("emulated host 'NAME'").
fn host_named(said: &str) -> String {
    said.split("emulated host '")
        .nth(1)
        .and_then(|s| s.split('\'').next())
        .unwrap_or_else(|| panic!("spawn.sh did not name its host: {said}"))
        .to_string()
}

/// Nothing of emulated host `host` is left: no namespace, link or state.
fn assert_host_gone(host: &str) {
    assert!(
        netns_and_links(host).is_empty(),
        "host {host}: {:?}",
        netns_and_links(host)
    );
    assert!(
        !Path::new("/run/flocksim-hosts").join(host).exists(),
        "host {host} left its state"
    );
}

#[test]
fn spawn_sh_emulate_stopped_with_ctrl_c_stops_both_hosts_and_removes_the_second() {
    let Some(probe) = flock_tests::hosts::EmulatedHost::up("spawn.sh --emulate, Ctrl-C") else {
        return;
    };
    drop(probe);
    let dir = TempDir::new("spawnemuint");
    let runtime = dir.path().join("registry");
    let run = unique_run("spawnemuint");
    let scen = with_duration("thesis-ch7.toml", 300.0, dir.path());
    let out = dir.path().join("out");
    let _guard = HostsGuard::new();
    bins();
    let err = dir.path().join("spawn.stderr");
    let mut procs = Procs::default();
    procs.spawn(
        "spawn",
        script("spawn.sh", &runtime)
            .arg(&scen)
            .args(["--mode", "lockstep", "--run", &run, "--out"])
            .arg(&out)
            .args(["--emulate", "7,9", "--", "--quiet"])
            .stderr(std::fs::File::create(&err).unwrap()),
    );
    // under way, robots 7 and 9 on the other host (or spawn.sh ended: then
    // say why at once instead of waiting out the bound)
    let traj = out.join("trajectory.csv");
    let mut ended = None;
    wait_until(Duration::from_secs(600), || {
        ended = procs.get("spawn").try_wait().ok().flatten();
        ended.is_some() || std::fs::metadata(&traj).is_ok_and(|m| m.len() >= 20_000)
    });
    assert!(
        ended.is_none() && std::fs::metadata(&traj).is_ok_and(|m| m.len() >= 20_000),
        "the run did not get going (spawn.sh: {ended:?}): {}",
        std::fs::read_to_string(&err).unwrap_or_default()
    );
    procs.kill("spawn", libc::SIGINT);
    let st = procs
        .wait("spawn", Duration::from_secs(60))
        .expect("spawn.sh stops");
    let said = std::fs::read_to_string(&err).unwrap();
    assert_eq!(st.code(), Some(0), "{said}");
    assert!(said.contains("spawn.sh: stopped"), "{said}");
    assert_eq!(summary(&out)["completed"], false, "{said}");
    assert!(pgrep(&format!("--run {run} ")).is_empty(), "{said}");
    assert_host_gone(&host_named(&said));
    assert_clean_in(&run, &runtime);
}

#[test]
fn spawn_sh_refuses_remote_ids_it_cannot_place() {
    let dir = TempDir::new("spawnremotebad");
    let runtime = dir.path().join("registry");
    let run = unique_run("spawnremotebad");
    let scen = with_duration("thesis-ch7.toml", 2.0, dir.path());
    let out = dir.path().join("out");
    bins();
    let cases: [(&[&str], &str); 4] = [
        (
            &["--bridge", "tcp/127.0.0.1:7447", "--remote", "6-11"],
            "robot 11 is not in",
        ),
        (&["--remote", "6-10"], "--remote needs --bridge"),
        (
            &["--bridge", "tcp/127.0.0.1:7447", "--remote", "6-x"],
            "'6-x' is neither an id nor a range",
        ),
        (
            &["--bridge", "tcp/127.0.0.1:7447"],
            "--bridge needs --remote",
        ),
    ];
    for (i, (args, says)) in cases.iter().enumerate() {
        let o = run_bounded(
            script("spawn.sh", &runtime)
                .arg(&scen)
                .args(["--mode", "lockstep", "--run", &run, "--out"])
                .arg(&out)
                .args(*args),
            dir.path(),
            &format!("bad{i}"),
            300,
        );
        let said = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {said}");
        assert!(
            said.contains(says),
            "{args:?}: expected '{says}' in: {said}"
        );
        // nothing was started, nothing written
        assert!(!out.exists(), "{args:?}: {said}");
        assert!(pgrep(&format!("--run {run} ")).is_empty(), "{args:?}");
    }
    // remote.sh likewise
    let o = run_bounded(
        script("remote.sh", &runtime).args(["--run", &run, "--ids", "6-10"]),
        dir.path(),
        "remote-bad",
        60,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--connect <endpoint> is required"),
        "{}",
        text(&o)
    );
}
