//! Multi-process runs with real world, agent and leader processes
//! (lockstep mode; the realtime ones are in `realtime.rs`).

use flock_tests::*;
use std::time::Duration;

fn lockstep_matches_in_process(name: &str) {
    lockstep_with_matches_in_process(name, &[]);
}

fn lockstep_with_matches_in_process(name: &str, world_args: &[&str]) {
    lockstep_of_matches_in_process(name, &scenario(name), world_args);
}

/// The lockstep run of the scenario file `scen` (named `name` in messages)
/// equals its in-process run.
fn lockstep_of_matches_in_process(name: &str, scen: &std::path::Path, world_args: &[&str]) {
    let run = unique_run(name);
    let dir = TempDir::new(name);
    let mp = dir.path().join("mp");
    let scen = scen.to_path_buf();
    let mut procs = Procs::default();
    start_flock_with(&mut procs, &scen, "lockstep", &run, &mp, world_args);
    let st = procs
        .wait("world", Duration::from_secs(300))
        .expect("the world finishes");
    assert!(st.success(), "world exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(
        stuck.is_empty(),
        "still running after the world ended: {stuck:?}"
    );
    let s = assert_matches_in_process(name, &scen, &mp, dir.path());
    let window = match world_args {
        ["--window", w] => w,
        _ => "all",
    };
    assert_eq!(s["processes"]["dispatch_window"], window);
    if window == "1" {
        one_exchange_at_a_time(&mp.join("latency.csv"));
    }
    assert_left_nothing(&run);
}

/// With a window of one, the exchanges of a step do not overlap: their
/// round trips fit one after another into the step's wait, so the wait is
/// at least the sum of the upper half of them (≥ n/2 × their median). Sent
/// all at once they overlap and the wait is about the longest one.
fn one_exchange_at_a_time(latency_csv: &std::path::Path) {
    let mut rd = csv::Reader::from_path(latency_csv).expect("latency.csv");
    let hdr = rd.headers().unwrap().clone();
    let col = |name: &str| hdr.iter().position(|h| h == name).unwrap();
    let (c_wait, c_p50, c_answered) = (col("wait_us"), col("round_trip_p50_us"), col("answered"));
    let mut rows = 0;
    for r in rd.records() {
        let r = r.unwrap();
        let n: usize = r[c_answered].parse().unwrap();
        if n < 2 {
            continue;
        }
        let wait: f64 = r[c_wait].parse().unwrap();
        let p50: f64 = r[c_p50].parse().unwrap();
        let upper_half = (n - n / 2) as f64;
        assert!(
            wait + 1.0 >= upper_half * p50,
            "step {}: wait {wait} µs < {upper_half} × round-trip median {p50} µs: exchanges overlapped",
            &r[0]
        );
        rows += 1;
    }
    assert!(rows > 1000, "{rows} steps with answers");
}

#[test]
fn lockstep_equals_in_process_ch5() {
    lockstep_matches_in_process("thesis-ch5.toml");
}

#[test]
fn lockstep_equals_in_process_ch6() {
    lockstep_matches_in_process("thesis-ch6.toml");
}

/// A leader process playing a piecewise profile (issue 18), a segment
/// boundary every second of a 3 s run: lockstep equals in-process.
#[test]
fn lockstep_equals_in_process_with_a_piecewise_leader() {
    let dir = TempDir::new("piecewise-leader");
    let text = std::fs::read_to_string(scenario("thesis-ch6.toml")).unwrap();
    let (a, b) = (
        text.find("v = 3.0\nomega = -0.3").unwrap(),
        text.find("# Initial states").unwrap(),
    );
    let text = format!(
        "{}segments = [\n  {{ until = 1.0, v = 3.0, omega = 0.0 }},\n  {{ until = 2.0, v = 1.0, omega = 0.8 }},\n  {{ v = 2.0, omega = -0.5 }},\n]\n\n{}",
        &text[..a],
        &text[b..]
    )
    .replace("duration = 20.0", "duration = 3.0");
    let scen = dir.path().join("ch6-piecewise.toml");
    std::fs::write(&scen, &text).unwrap();
    // the profile is in play: the leader's v changes at the boundaries
    let sc = flock_transport::load_scenario(&scen).unwrap();
    let l = sc.leader.as_ref().unwrap();
    assert_eq!(l.state_at(1.5, sc.params.d).omega, 0.8);
    lockstep_of_matches_in_process("ch6-piecewise", &scen, &[]);
}

/// Unlike robots (docs/model.md §10) across processes: the world integrates
/// the true parameters (a seeded spread, one robot's own) and a random-walk
/// disturbance, each agent controls with the nominal parameters it is sent
/// (a 20 % mismatch, one robot's own): the lockstep run is the in-process
/// one to the byte.
#[test]
fn lockstep_equals_in_process_with_mismatch_and_disturbance() {
    let dir = TempDir::new("unlike-robots");
    let text = std::fs::read_to_string(scenario("thesis-ch7.toml"))
        .unwrap()
        .replace("duration = 20.0", "duration = 3.0")
        .replacen(
            "id = 3\n",
            "id = 3\nparams = { m = 8.0 }\nnominal = { I = 0.08 }\n",
            1,
        );
    let text = format!(
        "{text}\n[variation]\nm = 0.1\nL = 0.05\n\n[mismatch]\nrelative = 0.2\n\n\
         [disturbance]\nkind = \"random_walk\"\nforce = 1.5\ntorque = 0.2\ntime_constant = 0.5\n\
         seed = 7\n"
    );
    let scen = dir.path().join("ch7-unlike.toml");
    std::fs::write(&scen, &text).unwrap();
    // all of it is in play: per-robot true and nominal parameters, a walk
    let sc = flock_transport::load_scenario(&scen).unwrap();
    assert_eq!((sc.true_params.len(), sc.laws.len()), (sc.n(), sc.n()));
    assert!((0..sc.n()).all(|i| sc.law_of(i).params != *sc.params_of(i)));
    assert!(sc.disturbance.is_some());
    lockstep_of_matches_in_process("ch7-unlike", &scen, &[]);
}

#[test]
fn lockstep_equals_in_process_ch7() {
    lockstep_matches_in_process("thesis-ch7.toml");
}

/// Three obstacles, one static, one crossing the leader's path on a line,
/// one circling (issue 18): the world sends the agents the β-agents of the
/// discs where they are at t_k, and lockstep equals in-process.
#[test]
fn lockstep_equals_in_process_with_moving_obstacles() {
    // the discs do move in this scenario, and the flock meets them
    let sc = flock_transport::load_scenario(&scenario("moving-obstacles.toml")).unwrap();
    assert_eq!(sc.obstacles.iter().filter(|o| o.moves()).count(), 2);
    assert!(sc.obstacles[1].at(8.0).centre != sc.obstacles[1].centre);
    lockstep_matches_in_process("moving-obstacles.toml");
}

/// One neighbourhood out at a time: every agent is still served at every
/// step, and the trajectory is the same.
#[test]
fn a_dispatch_window_of_one_changes_nothing_in_the_trajectory() {
    lockstep_with_matches_in_process("thesis-ch7.toml", &["--window", "1"]);
}

/// Step → robot id → position C, from a run's `trajectory.csv`.
fn positions_by_step(
    traj: &std::path::Path,
    h: f64,
) -> std::collections::BTreeMap<u64, std::collections::BTreeMap<u32, [f64; 2]>> {
    let mut by_step =
        std::collections::BTreeMap::<u64, std::collections::BTreeMap<u32, [f64; 2]>>::new();
    let mut rd = csv::Reader::from_path(traj).unwrap();
    for r in rd.records() {
        let r = r.unwrap();
        let t: f64 = r[0].parse().unwrap();
        let k = (t / h).round() as u64;
        by_step.entry(k).or_default().insert(
            r[1].parse().unwrap(),
            [r[2].parse().unwrap(), r[3].parse().unwrap()],
        );
    }
    by_step
}

/// Step → the positions of the bodies an agent received (`--trace`).
fn trace_by_step(trace: &std::path::Path) -> std::collections::BTreeMap<u64, Vec<[f64; 2]>> {
    let text = std::fs::read_to_string(trace).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("step,x,y,theta,v,omega"),
        "{}",
        trace.display()
    );
    let mut by_step = std::collections::BTreeMap::<u64, Vec<[f64; 2]>>::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 6, "{line}");
        let k: u64 = f[0].parse().unwrap();
        let bodies = by_step.entry(k).or_default();
        if !f[1].is_empty() {
            bodies.push([f[1].parse().unwrap(), f[2].parse().unwrap()]);
        }
    }
    by_step
}

/// What each agent received (its `--trace`) against the world's own log of
/// the same step: every body received is a robot, the leader or a β-agent
/// within R_s of the receiver at that step, and every robot within R_s − Δ
/// (links form below it), the leader within R_s and the obstacle's β-agent
/// within R_s are there. The chapter-7 flock, cut to 8 s, passes its
/// obstacle and follows its leader; robot 11 stands far from everything.
#[test]
fn an_agent_receives_only_neighbours_within_sensing_range() {
    const R_S: f64 = 3.0;
    const DELTA: f64 = 0.3;
    const H: f64 = 0.01;
    const OBSTACLE: ([f64; 2], f64) = ([13.0, 10.0], 0.4);
    const N: u32 = 11;
    let run = unique_run("far");
    let dir = TempDir::new("far");
    let scen = dir.path().join("far.toml");
    let text = std::fs::read_to_string(scenario("thesis-ch7.toml")).unwrap();
    for (k, v) in [
        ("R_s = 3.0 ", "R_s"),
        ("hysteresis = 0.3 ", "hysteresis"),
        ("step = 0.01 ", "step"),
        ("centre = [13.0, 10.0]", "centre"),
        ("radius = 0.4", "radius"),
    ] {
        assert!(text.contains(k), "thesis-ch7.toml: {v} changed");
    }
    let text = text.replace("duration = 20.0", "duration = 8.0")
        + "\n[[robots]]\nid = 11\np = [60.0, 60.0]\ntheta = 2.0\n";
    std::fs::write(&scen, text).unwrap();
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    let mut w = world_cmd(&scen, "lockstep", &run, &out);
    w.arg("--allow-disconnected");
    procs.spawn("world", &mut w);
    procs.spawn("leader", &mut leader_cmd(&run, &scen));
    for id in 1..=N {
        let mut a = agent_cmd(&run, id);
        a.arg("--trace")
            .arg(dir.path().join(format!("trace-{id}.csv")));
        procs.spawn(&format!("agent-{id}"), &mut a);
    }
    let st = procs
        .wait("world", Duration::from_secs(300))
        .expect("world ends");
    assert!(st.success(), "world exit {st:?}");
    assert!(procs.wait_all(Duration::from_secs(20)).is_empty());
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{s}");
    // every agent served at every step unless the run itself says otherwise
    let served_all = s["processes"]["deadline_misses"] == 0
        && s["processes"]["rejected_torques"] == 0
        && s["processes"]["leader_misses"] == 0;

    let pos = positions_by_step(&out.join("trajectory.csv"), H);
    assert_eq!(pos.len(), 801);
    let leader: Vec<[f64; 2]> = {
        let mut rd = csv::Reader::from_path(out.join("leader.csv")).unwrap();
        rd.records()
            .map(|r| {
                let r = r.unwrap();
                [r[1].parse().unwrap(), r[2].parse().unwrap()]
            })
            .collect()
    };
    assert_eq!(leader.len(), 801);
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let same = |a: [f64; 2], b: [f64; 2]| dist(a, b) < 1e-9;
    // β-agent of the obstacle for a robot at p: the disc's closest point
    let beta = |p: [f64; 2]| {
        let (c, r) = OBSTACLE;
        let d = dist(p, c);
        [c[0] + r * (p[0] - c[0]) / d, c[1] + r * (p[1] - c[1]) / d]
    };
    // how many bodies of each kind were received, and the closest call to
    // R_s among them (the test must see every kind, near the boundary)
    let (mut robots, mut leaders, mut betas) = (0usize, 0usize, 0usize);
    let mut farthest: f64 = 0.0;
    for id in 1..=N {
        let trace = trace_by_step(&dir.path().join(format!("trace-{id}.csv")));
        assert!(!trace.is_empty(), "agent {id} traced nothing");
        if served_all {
            assert_eq!(
                trace.keys().copied().collect::<Vec<_>>(),
                (0..=800).collect::<Vec<u64>>(),
                "agent {id}: a step missing from its trace though the run reports no miss"
            );
        }
        for (&k, bodies) in &trace {
            let here = pos.get(&k).unwrap_or_else(|| panic!("step {k} not logged"));
            let me = here[&id];
            for b in bodies {
                let (what, at) = if let Some((&j, &p)) =
                    here.iter().find(|(&j, &p)| j != id && same(p, *b))
                {
                    robots += 1;
                    (format!("robot {j}"), p)
                } else if same(leader[k as usize], *b) {
                    leaders += 1;
                    ("the leader".to_string(), leader[k as usize])
                } else if same(beta(me), *b) {
                    betas += 1;
                    ("the obstacle's β-agent".to_string(), beta(me))
                } else {
                    panic!("agent {id}, step {k}: received {b:?}, which is no body of that step");
                };
                let d = dist(me, at);
                assert!(
                    d < R_S + 1e-9,
                    "agent {id}, step {k}: received {what} at {d} m > R_s"
                );
                farthest = farthest.max(d);
            }
            let has = |p: [f64; 2]| bodies.iter().any(|b| same(*b, p));
            for (&j, &p) in here {
                if j != id && dist(me, p) < R_S - DELTA - 1e-9 {
                    assert!(
                        has(p),
                        "agent {id}, step {k}: robot {j} at {} m < R_s − Δ is missing",
                        dist(me, p)
                    );
                }
            }
            if dist(me, leader[k as usize]) < R_S - 1e-9 {
                assert!(
                    has(leader[k as usize]),
                    "agent {id}, step {k}: the leader is missing"
                );
            }
            if dist(me, beta(me)) < R_S - 1e-9 {
                assert!(
                    has(beta(me)),
                    "agent {id}, step {k}: the β-agent is missing"
                );
            }
        }
        if id == N {
            assert!(
                trace.values().all(|b| b.is_empty()),
                "robot {N}, 60 m from everyone, received someone"
            );
        }
    }
    eprintln!(
        "received {robots} robots, {leaders} leaders, {betas} β-agents; the farthest at {farthest} m"
    );
    assert!(
        robots > 0 && leaders > 0 && betas > 0,
        "{robots} {leaders} {betas}"
    );
    // some body was received beyond R_s − Δ: the boundary was exercised
    assert!(
        farthest > R_S - DELTA,
        "farthest body received at {farthest} m"
    );
    assert_left_nothing(&run);
}

#[test]
fn two_hundred_agents_in_lockstep() {
    let run = unique_run("n200");
    let dir = TempDir::new("n200");
    let scen = dir.path().join("n200.toml");
    let st = std::process::Command::new(&bins().world)
        .args([
            "generate",
            "--n",
            "200",
            "--seed",
            "5",
            "--duration",
            "2",
            "--out",
        ])
        .arg(&scen)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    // agents first: start-up order must not matter
    for id in 1..=200u32 {
        procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, id));
    }
    // 200 processes open their ports at once: on a loaded machine (another
    // flock of 200 beside it) that took over the usual 60 s of start-up
    procs.spawn(
        "world",
        world_cmd(&scen, "lockstep", &run, &out).args(["--startup-timeout", "300"]),
    );
    let st = procs
        .wait("world", Duration::from_secs(900))
        .expect("the world finishes");
    assert!(st.success(), "world exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(60));
    assert!(stuck.is_empty(), "still running: {} processes", stuck.len());
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["steps_logged"], 201);
    assert_eq!(s["robots"], 200);
    assert_eq!(s["processes"]["agents"], 200);
    let rows = std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 1 + 200 * 201);
    assert_left_nothing(&run);
}

/// The ids the world's start-up message names ("… the agents of robots
/// 3, 9, 10 …").
fn named_missing(err: &str) -> Vec<u32> {
    let Some(i) = err.find("the agents of robots ") else {
        return Vec::new();
    };
    err[i + "the agents of robots ".len()..]
        .split(" of run")
        .next()
        .unwrap()
        .split(" and ")
        .next()
        .unwrap()
        .split(", ")
        .map(|x| {
            x.trim()
                .parse()
                .unwrap_or_else(|_| panic!("`{x}` in {err}"))
        })
        .collect()
}

#[test]
fn the_missing_ids_are_read_from_the_worlds_message() {
    let msg = |what: &str| {
        format!("error: after 2 s still waiting for {what} of run `r`: start them with `agent --run r --id <i>`")
    };
    assert_eq!(named_missing(&msg("the agents of robots 9, 10")), [9, 10]);
    assert_eq!(
        named_missing(&msg("the agents of robots 3, 9, 10")),
        [3, 9, 10]
    );
    assert_eq!(
        named_missing(&msg("the agents of robots 10 and the leader")),
        [10]
    );
    assert!(named_missing(&msg("the leader")).is_empty());
}

/// Agents 1…8 of the ten are started, 9 and 10 never: the world gives up
/// after its start-up timeout naming 9 and 10. On a busy machine one of
/// the eight may not have announced itself within that timeout either: the
/// world then names it too (rightly), and the test tries again with a
/// longer timeout; it never accepts a list without 9 and 10, or with an id
/// that is no robot of the run.
#[test]
fn the_world_names_the_agents_that_never_came() {
    let scen = scenario("thesis-ch5.toml");
    for timeout in [2u64, 8, 30] {
        let run = unique_run("missing");
        let dir = TempDir::new("missing");
        let out = dir.path().join("out");
        let mut procs = Procs::default();
        let mut w = world_cmd(&scen, "lockstep", &run, &out);
        w.args(["--startup-timeout", &timeout.to_string()])
            .stderr(std::process::Stdio::piped());
        procs.spawn("world", &mut w);
        for id in 1..=8u32 {
            procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, id));
        }
        let st = procs
            .wait("world", Duration::from_secs(timeout + 30))
            .expect("the world gives up");
        assert!(!st.success());
        let err = procs.stderr_of("world");
        assert!(
            err.contains(&format!(
                "after {timeout} s still waiting for the agents of robots "
            )),
            "{err}"
        );
        assert!(!err.contains("the leader"), "ch5 has no leader: {err}");
        let named = named_missing(&err);
        assert!(
            named.contains(&9) && named.contains(&10),
            "9 and 10 never came: {err}"
        );
        assert!(named.iter().all(|id| (1..=10).contains(id)), "{err}");
        assert!(named.windows(2).all(|w| w[0] < w[1]), "{err}");
        // nothing was simulated, and the files say so: headers, no rows
        for (f, first) in [
            ("trajectory.csv", "t,id,x,y,theta,v,omega,tau_r,tau_l"),
            ("metrics.csv", "t,connectivity,"),
            ("events.csv", "step,t,kind,robot,detail"),
        ] {
            let text = std::fs::read_to_string(out.join(f)).unwrap();
            assert!(text.starts_with(first), "{f}: {text:?}");
            assert_eq!(text.lines().count(), 1, "{f}: {text:?}");
        }
        if named != [9, 10] {
            // one of the eight was slower than the timeout: the world was
            // right to name it; try again with more time
            eprintln!("after {timeout} s the world named {named:?}; trying a longer timeout");
            procs.kill_all();
            drop(procs);
            assert_clean(&run);
            continue;
        }
        // the agents noticed that the world is gone and exit by themselves
        let stuck = procs.wait_all(Duration::from_secs(20));
        assert!(stuck.is_empty(), "{stuck:?}");
        assert_left_nothing(&run);
        return;
    }
    panic!("after 30 s some of agents 1…8 still had not announced themselves");
}

fn long_ch5(dir: &std::path::Path) -> std::path::PathBuf {
    with_duration("thesis-ch5.toml", 600.0, dir)
}

#[test]
fn sigint_to_the_world_ends_the_run_cleanly_and_keeps_every_step() {
    let Setup {
        run,
        dir: _dir,
        out,
        scen,
    } = Setup::new("sigint", "thesis-ch5.toml", 600.0);
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    // let it run a while
    assert!(wait_for_bytes(
        &out.join("trajectory.csv"),
        200_000,
        Duration::from_secs(60),
    ));
    procs.kill("world", libc::SIGINT);
    let st = procs
        .wait("world", Duration::from_secs(20))
        .expect("the world stops");
    assert!(st.success(), "exit {st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "agents still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    let steps = s["steps_logged"].as_u64().unwrap();
    assert!(steps > 10 && steps < 60001);
    // every logged step is whole: 10 rows each, the last one t = (steps-1)·h
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len() as u64, 10 * steps);
    let last_t: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert!((last_t - (steps - 1) as f64 * 0.01).abs() < 1e-9);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count() as u64, 1 + steps);
    assert_left_nothing(&run);
}

#[test]
fn sigint_while_the_world_waits_for_its_agents_is_a_clean_stop() {
    let run = unique_run("sigwait");
    let dir = TempDir::new("sigwait");
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    procs.spawn(
        "world",
        &mut world_cmd(&scenario("thesis-ch5.toml"), "lockstep", &run, &out),
    );
    // the world is waiting once it has claimed the output folder
    assert!(wait_until(Duration::from_secs(30), || out
        .join("trajectory.csv")
        .exists()));
    std::thread::sleep(Duration::from_millis(300));
    procs.kill("world", libc::SIGINT);
    let st = procs
        .wait("world", Duration::from_secs(20))
        .expect("the world stops");
    assert!(st.success(), "exit {st:?}");
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(traj.lines().count(), 1, "{traj}");
    assert_left_nothing(&run);
}

#[test]
fn a_second_agent_with_a_live_id_is_refused() {
    let Setup {
        run,
        dir: _dir,
        out,
        scen,
    } = Setup::new("dup", "thesis-ch5.toml", 600.0);
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    assert!(wait_for_bytes(
        &out.join("trajectory.csv"),
        10_000,
        Duration::from_secs(60),
    ));
    let mut dup = agent_cmd(&run, 3);
    dup.stderr(std::process::Stdio::piped());
    procs.spawn("dup", &mut dup);
    let st = procs
        .wait("dup", Duration::from_secs(20))
        .expect("the duplicate gives up");
    assert_eq!(st.code(), Some(2));
    let err = procs.stderr_of("dup");
    assert!(err.contains("already has a live agent"), "{err}");
    // an id the run does not have is refused too
    let mut stranger = agent_cmd(&run, 77);
    stranger.stderr(std::process::Stdio::piped());
    procs.spawn("stranger", &mut stranger);
    let st = procs
        .wait("stranger", Duration::from_secs(20))
        .expect("refused");
    assert_eq!(st.code(), Some(2));
    let err = procs.stderr_of("stranger");
    assert!(err.contains("not part of run"), "{err}");
    procs.kill("world", libc::SIGINT);
    assert!(procs
        .wait("world", Duration::from_secs(20))
        .is_some_and(|s| s.success()));
    assert!(procs.wait_all(Duration::from_secs(20)).is_empty());
    // the refused agents did not disturb the run, and the world counted and
    // logged both refusals
    let s = summary(&out);
    assert_eq!(s["processes"]["deadline_misses"], 0);
    let ev = s["events"].as_object().unwrap();
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(s["events"]["claim_refused"], 2);
    assert_eq!(s["processes"]["refused_claims"], 2);
    let log = std::fs::read_to_string(out.join("events.csv")).unwrap();
    assert!(
        log.lines()
            .any(|l| l.contains(",claim_refused,3,a live agent")),
        "{log}"
    );
    assert!(
        log.lines()
            .any(|l| l.contains(",claim_refused,77,no robot")),
        "{log}"
    );
    assert_left_nothing(&run);
}

#[test]
fn an_agent_of_another_build_is_refused() {
    // a world record of another message version
    let run = unique_run("version");
    let r = flock_transport::RunName::new(&run).unwrap();
    let dir = flock_transport::registry::run_dir(&r);
    std::fs::create_dir_all(&dir).unwrap();
    let mut rec = flock_transport::registry::WorldRecord::new(&r, vec![1], false, "lockstep", "x");
    rec.message_version += 100;
    std::fs::write(dir.join("world.json"), serde_json::to_string(&rec).unwrap()).unwrap();
    let o = agent_cmd(&run, 1).output().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("message version") && err.contains("rebuild"),
        "{err}"
    );
}

mod layout {
    use iceoryx2::prelude::*;

    /// The same type name as the real header, another size: what a binary
    /// built from another layout would have made.
    #[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
    #[type_name("flock::NeighbourhoodHeader::v1")]
    #[repr(C)]
    pub struct OtherHeader {
        pub step: u64,
        pub extra: [f64; 3],
    }
}

#[test]
fn a_service_of_another_layout_is_refused_not_misread() {
    use iceoryx2::prelude::*;
    let run = unique_run("layout");
    let r = flock_transport::RunName::new(&run).unwrap();
    // this test process plays a world of the current build …
    let rec = flock_transport::registry::WorldRecord::new(&r, vec![1], false, "lockstep", "x");
    flock_transport::registry::claim(&rec).unwrap();
    // … whose neighbourhood service has another layout
    let node = flock_transport::node(&r, "impostor").unwrap();
    let name = ServiceName::new(&r.world_service(std::process::id(), "nbhd/1")).unwrap();
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<[flock_transport::msg::WireBody]>()
        .user_header::<layout::OtherHeader>()
        .create()
        .unwrap();
    let o = agent_cmd(&run, 1)
        .args(["--wait-world", "5"])
        .output()
        .unwrap();
    drop(svc);
    drop(node);
    flock_transport::registry::release(&r);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("another message layout"), "{err}");
    assert_clean(&run);
}

#[test]
fn lockstep_with_a_killed_agent_finishes_and_applies_the_policy() {
    for policy in ["coast", "remove"] {
        let Setup {
            run,
            dir: _dir,
            out,
            scen,
        } = Setup::new(policy, "thesis-ch5.toml", 300.0);
        let mut procs = Procs::default();
        let mut w = world_cmd(&scen, "lockstep", &run, &out);
        w.args(["--lost", policy]);
        procs.spawn("world", &mut w);
        for id in 1..=10u32 {
            procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, id));
        }
        assert!(wait_for_bytes(
            &out.join("trajectory.csv"),
            100_000,
            Duration::from_secs(60),
        ));
        procs.kill("agent-7", libc::SIGKILL);
        if policy == "remove" {
            // a restarted agent of a removed robot is refused with an event
            let removed = || {
                std::fs::read_to_string(out.join("events.csv"))
                    .is_ok_and(|t| t.contains("robot_removed"))
            };
            assert!(wait_until(Duration::from_secs(60), removed));
            procs.spawn("agent-7-again", &mut agent_cmd(&run, 7));
            let refused = || {
                std::fs::read_to_string(out.join("events.csv"))
                    .is_ok_and(|t| t.contains("was removed from the world"))
            };
            assert!(
                wait_until(Duration::from_secs(60), refused),
                "no event for the restarted agent of a removed robot"
            );
        }
        let st = procs
            .wait("world", Duration::from_secs(300))
            .expect("the world does not hang");
        assert!(st.success(), "{policy}: {st:?}");
        let s = summary(&out);
        assert_eq!(s["completed"], true, "{policy}: {}", s["diverged"]);
        assert_eq!(s["events"]["agent_lost"], 1, "{policy}");
        // noticed by the liveness checks (its pid is gone), not by the 1 s
        // answer timeout that declares a silent live agent unresponsive: the
        // loss is logged as such, and the step of the loss waited less than
        // that timeout (how much less depends on the machine's load)
        let (_, ev) = {
            let mut rd = csv::Reader::from_path(out.join("events.csv")).unwrap();
            let h = rd.headers().unwrap().clone();
            (h, rd.records().map(|r| r.unwrap()).collect::<Vec<_>>())
        };
        let lost_at: u64 = ev.iter().find(|e| &e[2] == "agent_lost").unwrap()[0]
            .parse()
            .unwrap();
        let mut rd = csv::Reader::from_path(out.join("latency.csv")).unwrap();
        let c_wait = rd
            .headers()
            .unwrap()
            .iter()
            .position(|h| h == "wait_us")
            .unwrap();
        let waits: Vec<(u64, f64)> = rd
            .records()
            .map(|r| r.unwrap())
            .map(|r| (r[0].parse::<u64>().unwrap(), r[c_wait].parse().unwrap()))
            .collect();
        let wait_us = waits
            .iter()
            .find(|(k, _)| *k == lost_at)
            .map(|&(_, w)| w)
            .expect("the loss step's latency row");
        // the machine's own pace in this run: the longest wait of any other step
        let others_us = waits
            .iter()
            .filter(|(k, _)| *k != lost_at)
            .map(|&(_, w)| w)
            .fold(0.0, f64::max);
        eprintln!(
            "{policy}: the step of the loss waited {wait_us} µs, the slowest other step {others_us} µs"
        );
        // (a world starved for the whole answer timeout at that step may
        // wait longer, but then its other steps show the load too)
        if others_us < 500_000.0 {
            assert!(
                wait_us < 1_000_000.0,
                "{policy}: the step of the loss waited {wait_us} µs, the answer timeout, \
                 though no other step waited even {others_us} µs"
            );
        }
        assert!(
            !ev.iter()
                .any(|e| &e[2] == "agent_unresponsive" && &e[3] == "7"),
            "{policy}: a dead agent is lost by its pid, not passed over"
        );
        let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
        let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
        let r7: Vec<&csv::StringRecord> = rows.iter().filter(|r| &r[1] == "7").collect();
        let last = rows.last().unwrap();
        match policy {
            // zero torque from the loss on
            "coast" => {
                assert_eq!(r7.len(), 30001);
                let tail = &r7[r7.len() - 100..];
                assert!(
                    tail.iter().all(|r| &r[7] == "0.0" && &r[8] == "0.0"),
                    "{:?}",
                    tail[0]
                );
            }
            // robot 7 leaves the world and the log
            _ => {
                assert!(r7.len() < 30001);
                assert_ne!(&last[1], "7");
                assert_eq!(rows.iter().filter(|r| r[0] == last[0]).count(), 9);
            }
        }
        let stuck = procs.wait_all(Duration::from_secs(20));
        assert!(stuck.is_empty(), "still running: {stuck:?}");
        assert_clean(&run);
    }
}

#[test]
fn lockstep_with_a_killed_agent_under_the_default_policy_makes_its_robot_an_obstacle() {
    let Setup {
        run,
        dir: _dir,
        out,
        scen,
    } = Setup::new("obst", "thesis-ch6.toml", 60.0);
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    assert!(wait_for_bytes(
        &out.join("trajectory.csv"),
        300_000,
        Duration::from_secs(60),
    ));
    procs.kill("agent-3", libc::SIGKILL);
    let st = procs
        .wait("world", Duration::from_secs(300))
        .expect("the world does not hang");
    assert!(st.success(), "{st:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert_eq!(s["processes"]["lost_policy"], "obstacle");
    assert_eq!(s["events"]["agent_lost"], 1);
    assert_eq!(s["collisions"], 0, "the others avoid its body");
    let ev = events(&out);
    let lost = ev.iter().find(|e| e.1 == "agent_lost").unwrap();
    assert!(lost.3.contains("robot obstacle"), "{lost:?}");
    let lost_at = lost.0;
    // braked to rest and left behind: at the end robot 3 stands still and
    // the flock, which follows the leader at 3 m/s, is far beyond R_s
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    let last_t = rows.last().unwrap()[0].to_string();
    let end: Vec<&csv::StringRecord> = rows.iter().filter(|r| r[0] == last_t).collect();
    let f = |r: &csv::StringRecord, k: usize| r[k].parse::<f64>().unwrap();
    let r3 = end.iter().find(|r| &r[1] == "3").unwrap();
    assert!(f(r3, 5).abs() < 1e-3, "robot 3 at rest: v = {}", f(r3, 5));
    for r in end.iter().filter(|r| &r[1] != "3") {
        let d = (f(r, 2) - f(r3, 2)).hypot(f(r, 3) - f(r3, 3));
        assert!(d > 3.0, "robot {} still near the lost one: {d} m", &r[1]);
    }
    // the nine others still form one connected flock at the end (the lost
    // robot is no member of it)
    let mut rd = csv::Reader::from_path(out.join("metrics.csv")).unwrap();
    let last = rd.records().map(|r| r.unwrap()).last().unwrap();
    assert_eq!(&last[1], "1.0", "C(t) of the nine: {last:?}");
    assert!(lost_at > 0);
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    assert_clean(&run);
}

#[test]
fn a_stopped_agent_or_leader_is_unresponsive_in_lockstep_and_rejoins_when_continued() {
    let Setup {
        run,
        dir: _dir,
        out,
        scen,
    } = Setup::new("stopl", "thesis-ch6.toml", 120.0);
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "lockstep", &run, &out);
    let len = |p: &std::path::Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let traj = out.join("trajectory.csv");
    assert!(wait_until(Duration::from_secs(60), || len(&traj) > 200_000));
    procs.kill("agent-4", libc::SIGSTOP);
    procs.kill("leader", libc::SIGSTOP);
    // the run goes on without them: once declared unresponsive (one 1 s
    // answer timeout), the steps no longer wait for them
    let before = len(&traj);
    assert!(
        wait_until(Duration::from_secs(30), || len(&traj) > before + 500_000),
        "the run does not wait for ever on a stopped agent"
    );
    procs.kill("agent-4", libc::SIGCONT);
    procs.kill("leader", libc::SIGCONT);
    let st = procs
        .wait("world", Duration::from_secs(300))
        .expect("the world does not hang");
    assert!(st.success(), "{st:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    let ev = events(&out);
    let has = |k: &str, r: &str| ev.iter().any(|e| e.1 == k && e.2 == r);
    assert!(has("agent_unresponsive", "4"), "{ev:?}");
    assert!(has("agent_rejoined", "4"), "{ev:?}");
    assert!(has("leader_unresponsive", ""), "{ev:?}");
    assert!(has("leader_rejoined", ""), "{ev:?}");
    assert!(!has("agent_lost", "4"), "alive, so not lost: {ev:?}");
    // and nothing was lost: every file whole, each step once, all ending
    // at the last step, which summary.json names
    assert_eq!(assert_whole_run(&out, 10), 12000);
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    assert_clean(&run);
}

#[test]
fn agents_exit_when_the_world_dies_or_wait_for_a_new_one() {
    let run = unique_run("wdie");
    let dir = TempDir::new("wdie");
    let scen = long_ch5(dir.path());
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    procs.spawn("world", &mut world_cmd(&scen, "lockstep", &run, &out));
    for id in 1..=9u32 {
        procs.spawn(
            &format!("agent-{id}"),
            agent_cmd(&run, id).stderr(std::process::Stdio::piped()),
        );
    }
    let mut waiting = agent_cmd(&run, 10);
    waiting.arg("--wait");
    procs.spawn("agent-10", &mut waiting);
    assert!(wait_for_bytes(
        &out.join("trajectory.csv"),
        50_000,
        Duration::from_secs(60),
    ));
    procs.kill("world", libc::SIGKILL);
    // its write guard exits once it has mended the folder
    assert!(wait_unlocked(&out, Duration::from_secs(30)));
    for id in 1..=9u32 {
        let st = procs
            .wait(&format!("agent-{id}"), Duration::from_secs(10))
            .expect("the agent notices");
        assert_eq!(
            st.code(),
            Some(flock_transport::exit::WORLD_GONE),
            "agent {id}"
        );
    }
    let err = procs.stderr_of("agent-1");
    assert!(err.contains("is gone"), "{err}");
    // agent 10 waits for a new world of the same run
    assert!(procs.get("agent-10").try_wait().unwrap().is_none());
    let out2 = dir.path().join("out2");
    let short = with_duration("thesis-ch5.toml", 1.0, dir.path());
    procs.spawn("world2", &mut world_cmd(&short, "lockstep", &run, &out2));
    for id in 1..=9u32 {
        procs.spawn(&format!("agent2-{id}"), &mut agent_cmd(&run, id));
    }
    let st = procs
        .wait("world2", Duration::from_secs(120))
        .expect("the new world runs");
    assert!(st.success());
    assert_eq!(summary(&out2)["completed"], true);
    let st = procs
        .wait("agent-10", Duration::from_secs(20))
        .expect("agent 10 stopped with the new world");
    assert!(st.success());
    assert!(procs.wait_all(Duration::from_secs(20)).is_empty());
    assert_clean(&run);
}

/// An agent that dies after its hello but before step 0 (issue 13), in
/// lockstep: see [`dead_after_hello`].
#[test]
fn an_agent_dead_after_its_hello_before_step_0_is_lost_and_reported_never_controlled() {
    dead_after_hello("lockstep");
}

/// SIGINT while the start-up exchange waits (step 0 has no deadline: it
/// waits up to the start-up timeout for every first answer) stops the run
/// at once after step 0, cleanly. The world is held (SIGSTOP) while agent
/// 10 comes up, and agent 10 is stopped before the world goes on: the run
/// begins with it present and silent.
#[test]
fn sigint_while_step_0_waits_for_a_first_answer_stops_the_run_after_step_0() {
    let run = unique_run("int0");
    let dir = TempDir::new("int0");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch5.toml", 2.0, dir.path());
    let mut procs = Procs::default();
    procs.spawn("world", &mut world_cmd(&scen, "lockstep", &run, &out));
    let trace = |id: u32| dir.path().join(format!("trace-{id}.csv"));
    let with_trace = |id: u32| {
        let mut c = agent_cmd(&run, id);
        c.arg("--trace").arg(trace(id));
        c
    };
    for id in 1..=9u32 {
        procs.spawn(&format!("agent-{id}"), &mut with_trace(id));
    }
    // the agents open their trace file once their ports are made; the
    // world waits for agent 10 once it has made every service (the
    // refusals' one last): hold it there
    assert!(
        wait_until(Duration::from_secs(60), || (1..=9)
            .all(|id| trace(id).exists())),
        "the agents did not come up"
    );
    assert!(
        wait_until(Duration::from_secs(60), || leftovers(&run)
            .iter()
            .any(|l| l.starts_with("service ") && l.ends_with("/refused"))),
        "the world did not make its services"
    );
    procs.kill("world", libc::SIGSTOP);
    procs.spawn("agent-10", &mut with_trace(10));
    assert!(
        wait_until(Duration::from_secs(60), || trace(10).exists()),
        "agent 10 did not come up"
    );
    // (its hello may or may not be out: either way it is there and silent)
    std::thread::sleep(Duration::from_millis(300));
    procs.kill("agent-10", libc::SIGSTOP);
    procs.kill("world", libc::SIGCONT);
    // step 0 waits for agent 10 (up to the 60 s start-up timeout)
    std::thread::sleep(Duration::from_secs(1));
    assert!(procs.get("world").try_wait().unwrap().is_none());
    procs.kill("world", libc::SIGINT);
    let st = procs.wait("world", Duration::from_secs(20));
    procs.kill("agent-10", libc::SIGCONT);
    let st = st.expect("the world stops at once, not after the start-up timeout");
    assert!(st.success(), "{st:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert_eq!(assert_whole_run(&out, 10), 0, "it stops after step 0");
    assert_eq!(s["processes"]["never_controlled"], serde_json::json!([10]));
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    assert_clean(&run);
}

/// Issue 18: dropout (Gilbert–Elliott bursts, extrapolated), delay with
/// jitter and sensing noise, applied by the world to the neighbourhoods it
/// sends: the lockstep run with a seed is the in-process run with that seed.
#[test]
fn lockstep_equals_in_process_with_dropout_delay_and_noise() {
    let dir = TempDir::new("communication");
    let text = std::fs::read_to_string(scenario("thesis-ch7.toml"))
        .unwrap()
        .replace("duration = 20.0", "duration = 3.0")
        + "\n[communication]\nseed = 5\nmissing = \"extrapolate\"\n\
           [communication.dropout]\np_good_to_bad = 0.1\np_bad_to_good = 0.3\nloss_good = 0.05\n\
           [communication.delay]\nsteps = 2\njitter = 2\n\
           [communication.noise]\nposition = 0.01\nheading = 0.01\nv = 0.01\nomega = 0.01\n";
    let scen = dir.path().join("ch7-communication.toml");
    std::fs::write(&scen, &text).unwrap();
    let sc = flock_transport::load_scenario(&scen).unwrap();
    assert!(sc.communication.is_some());
    lockstep_of_matches_in_process("ch7-communication", &scen, &[]);
}
