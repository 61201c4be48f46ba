//! Agents on a second host, over the Zenoh bridges: the second host is a
//! network namespace with a private mount namespace on this machine
//! (`scripts/emulate-host.sh`; the tests skip, saying so, where the machine
//! cannot make one). One test at a time: each runs a whole flock on two
//! emulated hosts, some of it in realtime.

use flock_tests::hosts::EmulatedHost;
use flock_tests::*;
use std::path::Path;
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

/// The world's bridge listens here (on the link's address of this host).
const PORT: u16 = 7447;

/// Where the processes of a split flock run.
struct Split<'a> {
    /// The robots whose agents run on the second host.
    remote: &'a [u32],
    /// The leader process runs there too, with this scenario file.
    remote_leader: Option<&'a Path>,
    /// Zenoh's modes of the world's bridge and of the remote one.
    modes: [&'a str; 2],
}

const PEERS: [&str; 2] = ["peer", "peer"];

/// A flock split over two hosts: the world, its bridge, (the leader) and
/// the agents of the robots not remote here; a bridge, (the leader) and the
/// remote agents on `host` (with `--wait`, so that they outlive a bridge
/// that dies and serve the next one).
fn start_split(procs: &mut Procs, host: &EmulatedHost, s: &Setup, mode: &str, split: Split) {
    let remote = split.remote;
    let sc = flock_transport::load_scenario(&s.scen).expect("scenario");
    procs.spawn("world", &mut world_cmd(&s.scen, mode, &s.run, &s.out));
    start_world_bridge(procs, host, &s.run, "bridge-world", split.modes[0]);
    if sc.leader.is_some() && split.remote_leader.is_none() {
        procs.spawn("leader", &mut leader_cmd(&s.run, &s.scen));
    }
    for &id in sc.ids.iter().filter(|id| !remote.contains(id)) {
        procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&s.run, id));
    }
    start_remote_bridge(procs, host, &s.run, "bridge-remote", split.modes[1]);
    for &id in remote {
        start_remote_agent(procs, host, &s.run, id, &format!("remote-{id}"));
    }
    if let Some(scen) = split.remote_leader.filter(|_| sc.leader.is_some()) {
        procs.spawn(
            "remote-leader",
            host.command(&bins().leader)
                .args(["--run", &s.run, "--wait-world", "60", "--scenario"])
                .arg(scen),
        );
    }
}

fn start_world_bridge(procs: &mut Procs, host: &EmulatedHost, run: &str, label: &str, mode: &str) {
    procs.spawn(
        label,
        Command::new(&bins().bridge).args([
            "world",
            "--run",
            run,
            "--quiet",
            "--mode",
            mode,
            "--listen",
            &format!("tcp/{}:{PORT}", host.here),
        ]),
    );
}

fn start_remote_bridge(procs: &mut Procs, host: &EmulatedHost, run: &str, label: &str, mode: &str) {
    procs.spawn(
        label,
        host.command(&bins().bridge).args([
            "remote",
            "--run",
            run,
            "--quiet",
            "--mode",
            mode,
            "--connect",
            &format!("tcp/{}:{PORT}", host.here),
        ]),
    );
}

fn start_remote_agent(procs: &mut Procs, host: &EmulatedHost, run: &str, id: u32, label: &str) {
    procs.spawn(
        label,
        host.command(&bins().agent).args([
            "--run",
            run,
            "--id",
            &id.to_string(),
            "--wait-world",
            "60",
            "--wait",
        ]),
    );
}

/// The losses and returns so far, for messages.
fn comings_and_goings(out: &Path) -> Vec<(String, u32, String)> {
    events_so_far(out)
        .into_iter()
        .filter(|(k, _, _)| k.starts_with("agent_"))
        .collect()
}

/// The events a running world has written so far (whole lines only).
fn events_so_far(out: &Path) -> Vec<(String, u32, String)> {
    let Ok(text) = std::fs::read_to_string(out.join("events.csv")) else {
        return Vec::new();
    };
    let whole = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    let mut rd = csv::Reader::from_reader(whole.as_bytes());
    rd.records()
        .flatten()
        .filter_map(|r| {
            Some((
                r.get(2)?.to_string(),
                r.get(3)?.parse().ok()?,
                r.get(4)?.to_string(),
            ))
        })
        .collect()
}

/// Does `act`, then waits (at most 40 s) until each of `ids` has had an
/// event `kind` whose detail contains `detail` after it (`what`: the
/// expectation, for the message).
fn after(out: &Path, act: impl FnOnce(), (kind, detail): (&str, &str), ids: &[u32], what: &str) {
    let mark = events_so_far(out).len();
    act();
    assert!(
        wait_events(out, kind, detail, ids, mark, 40),
        "not {what} ({kind} \"{detail}\" of {ids:?}): {:?}",
        comings_and_goings(out)
    );
}

/// Waits (at most `secs`) until each of `ids` has had an event `kind`
/// whose detail contains `detail`, counting only events after the first
/// `skip` of the file; true when they all did.
fn wait_events(out: &Path, kind: &str, detail: &str, ids: &[u32], skip: usize, secs: u64) -> bool {
    wait_until(Duration::from_secs(secs), || {
        let ev = events_so_far(out);
        ids.iter().all(|id| {
            ev.iter()
                .skip(skip)
                .any(|(k, i, d)| k == kind && i == id && d.contains(detail))
        })
    })
}

#[test]
fn lockstep_ch7_with_half_the_agents_and_the_leader_on_a_second_host_equals_in_process() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(host) = EmulatedHost::up("lockstep over the bridge") else {
        return;
    };
    let s = Setup::new("bridge-lockstep", "thesis-ch7.toml", 20.0);
    let mut procs = Procs::default();
    // half the agents and the leader on the second host (the shipped
    // scenario is the 20 s one)
    let shipped = scenario("thesis-ch7.toml");
    let split = Split {
        remote: &[6, 7, 8, 9, 10],
        remote_leader: Some(&shipped),
        modes: PEERS,
    };
    start_split(&mut procs, &host, &s, "lockstep", split);
    let st = procs
        .wait("world", Duration::from_secs(600))
        .expect("the world finishes");
    assert!(st.success(), "world exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(30));
    assert!(
        stuck.is_empty(),
        "still running after the world ended: {stuck:?}"
    );
    let sum = assert_matches_in_process("bridge-lockstep", &s.scen, &s.out, s.dir.path());
    // the remote half went through the bridges: their hops are in latency.json
    let lat: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.out.join("latency.json")).unwrap())
            .unwrap();
    for id in 1..=10u32 {
        let hops = &lat["per_agent"][id.to_string()]["bridges_round_trip"]["count"];
        if id >= 6 {
            assert!(
                hops.as_u64().unwrap() > 0,
                "robot {id}: no hop figures: {}",
                lat["per_agent"]
            );
        } else {
            assert!(hops.is_null(), "robot {id} is local, yet has hops");
        }
    }
    assert_eq!(sum["processes"]["timing"], "lockstep");
    assert_clean(&s.run);
    let left: Vec<String> = host
        .files("/dev/shm")
        .into_iter()
        .filter(|f| f.contains(&s.run) || !f.ends_with("global_mgmt"))
        .collect();
    assert!(left.is_empty(), "the second host kept: {left:?}");
}

#[test]
fn realtime_ch6_over_a_zenoh_router_completes_with_its_hops_in_the_latency_report() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(host) = EmulatedHost::up("realtime over the bridge") else {
        return;
    };
    let s = Setup::new("bridge-realtime", "thesis-ch6.toml", 5.0);
    let mut procs = Procs::default();
    let remote = [5, 6, 7, 8];
    // Zenoh's router mode on the world's host, a client on the other
    let split = Split {
        remote: &remote,
        remote_leader: None,
        modes: ["router", "client"],
    };
    start_split(&mut procs, &host, &s, "realtime", split);
    let st = procs
        .wait("world", Duration::from_secs(180))
        .expect("the world finishes");
    assert!(st.success(), "world exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(30));
    assert!(
        stuck.is_empty(),
        "still running after the world ended: {stuck:?}"
    );
    let sum = summary(&s.out);
    assert_eq!(sum["completed"], true);
    assert_eq!(sum["processes"]["timing"], "realtime");
    let robots = sum["robots"].as_u64().unwrap() as usize;
    assert_whole_run(&s.out, robots);
    let lat: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.out.join("latency.json")).unwrap())
            .unwrap();
    // every hop of the remote agents' exchanges is a segment, with as many
    // figures as the exchanges that went through the bridges
    for id in remote {
        let a = &lat["per_agent"][id.to_string()];
        let n = a["round_trip"]["count"].as_u64().expect("remote exchanges");
        assert!(n > 0);
        for seg in [
            "world_to_bridge",
            "bridges_round_trip",
            "bridge_to_agent",
            "agent_to_bridge",
            "bridge_to_world",
        ] {
            assert_eq!(a[seg]["count"].as_u64(), Some(n), "robot {id}: {seg}: {a}");
        }
        // the bridges' round trip is part of the exchange's
        assert!(a["bridges_round_trip"]["p50_us"].as_f64() < a["round_trip"]["p50_us"].as_f64());
    }
    assert!(lat["run"]["bridges_round_trip"]["count"].as_u64().unwrap() > 0);
    // deadlines and misses as on one host: the report counts what the summary counts
    let missed_steps =
        lat["steps"].as_u64().unwrap() - lat["steps_meeting_deadline"].as_u64().unwrap();
    assert_eq!(
        missed_steps,
        sum["processes"]["steps_with_misses"]
            .as_u64()
            .unwrap_or(missed_steps)
    );
    assert_clean(&s.run);
}

#[test]
fn faults_across_hosts_lose_the_remote_robots_and_bring_them_back() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(host) = EmulatedHost::up("faults across hosts") else {
        return;
    };
    let s = Setup::new("bridge-faults", "thesis-ch6.toml", 120.0);
    let mut procs = Procs::default();
    let remote = [6, 7, 8];
    let split = Split {
        remote: &remote,
        remote_leader: None,
        modes: PEERS,
    };
    start_split(&mut procs, &host, &s, "realtime", split);
    assert!(
        wait_for_bytes(
            &s.out.join("trajectory.csv"),
            10_000,
            Duration::from_secs(90)
        ),
        "the run did not get going"
    );
    let lost = "agent_lost";
    let back = "agent_rejoined";
    let out = &s.out;
    // a remote agent killed: its host's bridge sees its pid gone …
    let kill = |procs: &mut Procs, label: &str| procs.kill(label, libc::SIGKILL);
    after(
        out,
        || kill(&mut procs, "remote-6"),
        (lost, "on its host"),
        &[6],
        "robot 6 lost",
    );
    // … and a restarted one takes its robot back
    let again = || start_remote_agent(&mut procs, &host, &s.run, 6, "remote-6-again");
    after(out, again, (back, ""), &[6], "robot 6 back");
    // the second host's bridge killed: all its robots are lost …
    let gone = (lost, "unreachable");
    after(
        out,
        || kill(&mut procs, "bridge-remote"),
        gone,
        &remote,
        "lost with their bridge",
    );
    // … and a restarted one brings them back (their agents waited for it)
    let again = || start_remote_bridge(&mut procs, &host, &s.run, "bridge-remote-again", "peer");
    after(out, again, (back, ""), &remote, "back with a new bridge");
    // the link between the hosts lost for a few leases, then mended
    after(
        out,
        || host.link(false),
        gone,
        &remote,
        "lost with the link",
    );
    after(
        out,
        || host.link(true),
        (back, ""),
        &remote,
        "back with the link",
    );
    // the world's own bridge killed: the world sees its pid gone, and a
    // restarted one takes the remote robots back (their agents never knew)
    let why = (lost, "controller gone");
    after(
        out,
        || kill(&mut procs, "bridge-world"),
        why,
        &remote,
        "lost with the world's bridge",
    );
    let again = || start_world_bridge(&mut procs, &host, &s.run, "bridge-world-again", "peer");
    after(
        out,
        again,
        (back, ""),
        &remote,
        "back through a new world bridge",
    );
    // the local robots were never lost
    let ev = comings_and_goings(&s.out);
    assert!(
        !ev.iter().any(|(k, i, _)| k == lost && !remote.contains(i)),
        "a local robot was lost: {ev:?}"
    );
    // stop the run: it ends cleanly, every file whole
    procs.kill("world", libc::SIGINT);
    let st = procs
        .wait("world", Duration::from_secs(60))
        .expect("the world stops");
    assert!(st.success(), "world exit {st:?}");
    let robots = summary(&s.out)["robots"].as_u64().unwrap() as usize;
    assert_whole_run(&s.out, robots);
    procs.wait_all(Duration::from_secs(20));
    assert_clean(&s.run);
}

#[test]
fn a_remote_bridge_that_cannot_reach_the_world_says_so() {
    // nothing listens on the discard port of this host: no namespace needed
    let run = unique_run("unreachable");
    let out = Command::new(&bins().bridge)
        .args([
            "remote",
            "--run",
            &run,
            "--connect",
            "tcp/127.0.0.1:9",
            "--wait",
            "1",
        ])
        .output()
        .expect("bridge runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(flock_transport::exit::UNREACHABLE),
        "{err}"
    );
    assert!(
        err.contains("cannot reach tcp/127.0.0.1:9 within 1 s"),
        "names where it looked: {err}"
    );
    assert!(
        err.contains("bridge world --run"),
        "says what to start: {err}"
    );
    // a malformed endpoint is bad input, named
    let out = Command::new(&bins().bridge)
        .args(["remote", "--run", &run, "--connect", "nonsense"])
        .output()
        .expect("bridge runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(flock_transport::exit::BAD_INPUT),
        "{err}"
    );
    assert!(err.contains("connect/endpoints"), "{err}");
    assert_clean(&run);
}

#[test]
fn a_second_world_side_bridge_of_a_run_is_refused() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("twobridges");
    let dir = TempDir::new("twobridges");
    let log = dir.path().join("first.log");
    let mut procs = Procs::default();
    // the first waits for its world (there is none): it holds the run
    procs.spawn(
        "first",
        Command::new(&bins().bridge)
            .args([
                "world",
                "--run",
                &run,
                "--wait",
                "120",
                "--listen",
                "tcp/127.0.0.1:0",
            ])
            .stderr(std::fs::File::create(&log).unwrap()),
    );
    // it says so once it holds it (a second started before that would win)
    let said = |what: &str| std::fs::read_to_string(&log).is_ok_and(|t| t.contains(what));
    assert!(
        wait_until(Duration::from_secs(60), || said(
            "waiting for the world of run"
        )),
        "the first bridge did not start: {:?}",
        std::fs::read_to_string(&log)
    );
    let second = || {
        Command::new(&bins().bridge)
            .args([
                "world",
                "--run",
                &run,
                "--wait",
                "1",
                "--listen",
                "tcp/127.0.0.1:0",
            ])
            .output()
            .expect("bridge runs")
    };
    let out = second();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(flock_transport::exit::BAD_INPUT),
        "{err}"
    );
    assert!(err.contains("already running on this host"), "{err}");
    procs.kill("first", libc::SIGTERM);
    assert!(
        procs.wait("first", Duration::from_secs(10)).is_some(),
        "SIGTERM ends a bridge"
    );
    // gone: the run is free for a bridge again (it waits for its world, 1 s)
    let out = second();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no world of run"), "{err}");
    assert_clean(&run);
}
