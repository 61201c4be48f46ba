//! Realtime runs: they measure time, so they run one at a time (a lock) and
//! in a test binary of their own (cargo runs test binaries one after
//! another), and assert on what the run reports.

use flock_tests::*;
use std::sync::Mutex;
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

#[test]
fn realtime_ch7_runs_in_real_time_and_reports_its_misses() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("rt7");
    let dir = TempDir::new("rt7");
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    start_flock(
        &mut procs,
        &scenario("thesis-ch7.toml"),
        "realtime",
        &run,
        &out,
    );
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    assert!(procs.wait_all(Duration::from_secs(20)).is_empty());
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["steps_logged"], 2001);
    let p = &s["processes"];
    assert_eq!(p["timing"], "realtime");
    let jitter_s = p["max_start_jitter_ms"].as_f64().unwrap() / 1000.0;
    // 2000 periods of 10 ms against absolute deadlines: no drift, so the
    // run lasts 20 s plus the last step's own lateness and work (at most
    // the run's largest start lateness, and well under a second of work),
    // not 20 s + Σ lateness; and never less than 20 s
    let wall = s["wall_seconds"].as_f64().unwrap();
    assert!(
        wall >= 19.99 && wall < 20.0 + jitter_s + 1.0,
        "wall time {wall} s, the largest start lateness {jitter_s} s"
    );
    let misses = p["deadline_misses"].as_u64().unwrap();
    assert_eq!(
        s["events"]["deadline_miss"].as_u64().unwrap_or(0),
        misses,
        "every miss is logged"
    );
    // the run is the in-process law with exactly the misses it reports: an
    // in-process replay that holds the torque of every robot at every step
    // its events.csv logs a deadline miss for, with the leader as its
    // leader.csv logged it, gives its trajectory to the byte
    // — up to the first event the replay does not play (a loss, an
    // unresponsive agent, a rejected torque: a busy enough machine makes
    // them too), if any
    let rp = dir.path().join("replay");
    replay(&scenario("thesis-ch7.toml"), &out, &rp);
    let other = events(&out)
        .into_iter()
        .filter(|e| e.1 != "deadline_miss")
        .min_by_key(|e| e.0);
    let rows_until = |d: &std::path::Path, f: &str, per_step: usize| -> Vec<String> {
        let text = std::fs::read_to_string(d.join(f)).unwrap();
        let rows: Vec<String> = text.lines().map(String::from).collect();
        // (the header, then the steps before the event)
        let n = other.as_ref().map_or(rows.len(), |e| {
            (1 + e.0 as usize * per_step).min(rows.len())
        });
        rows[..n].to_vec()
    };
    for (f, per_step) in [("trajectory.csv", 10), ("metrics.csv", 1)] {
        let (a, b) = (rows_until(&out, f, per_step), rows_until(&rp, f, per_step));
        assert!(
            a.len() > 1 && a == b,
            "{f} is not the in-process law with the run's {misses} misses held (compared up to {other:?})"
        );
    }
    let rejected = p["rejected_torques"].as_u64().unwrap();
    let leader_misses = p["leader_misses"].as_u64().unwrap();
    // a held torque or an extrapolated leader changes the trajectory from
    // that step on, and only then: up to the first such step the realtime
    // run is the in-process run, to the byte
    let ip = dir.path().join("in-process");
    std::fs::create_dir_all(&ip).unwrap();
    in_process(&scenario("thesis-ch7.toml"), &ip);
    let first_event = events(&out).iter().map(|e| e.0).min();
    let (lr, li) = (data_rows(&out, "leader.csv"), data_rows(&ip, "leader.csv"));
    assert_eq!(lr.len(), 2001);
    let first_leader_diff = lr
        .iter()
        .zip(&li)
        .position(|(a, b)| a != b)
        .map(|k| k as u64);
    if leader_misses == 0 {
        assert_eq!(
            first_leader_diff, None,
            "no leader miss, yet its path differs"
        );
    }
    let differ_from = [first_event, first_leader_diff].into_iter().flatten().min();
    let steps = |d: &std::path::Path, f: &str, per_step: usize| -> Vec<String> {
        let text = std::fs::read_to_string(d.join(f)).unwrap();
        let rows: Vec<String> = text.lines().skip(1).map(String::from).collect();
        let n = differ_from.map_or(rows.len(), |k| (k as usize * per_step).min(rows.len()));
        rows[..n].to_vec()
    };
    for (f, per_step) in [("trajectory.csv", 10), ("metrics.csv", 1)] {
        let (a, b) = (steps(&out, f, per_step), steps(&ip, f, per_step));
        assert_eq!(a.len(), b.len(), "{f}");
        if let Some(k) = a.iter().zip(&b).position(|(x, y)| x != y) {
            panic!(
                "{f} differs from the in-process run at row {k} ({} vs {}), before any miss (first at step {differ_from:?})",
                a[k], b[k]
            );
        }
    }
    eprintln!(
        "{misses} misses, {rejected} rejected torques, {leader_misses} leader misses; \
         in-process trajectory up to step {differ_from:?}"
    );
    if misses == 0 && rejected == 0 && leader_misses == 0 {
        // every torque in time: the thesis's claims hold as in-process
        assert_eq!(differ_from, None);
        assert_eq!(s["min_connectivity"], 1.0);
        assert_eq!(s["collisions"], 0);
        assert!(s["consensus_time"].is_number(), "{}", s["final_consensus"]);
        assert!(s["leader_consensus_time"].is_number());
    }
    assert_left_nothing(&run);
}

/// Waits until the run's trajectory has reached simulated time `t`.
fn wait_sim_time(out: &std::path::Path, t: f64) {
    let bytes_per_step = 10.0 * 120.0;
    assert!(wait_until(Duration::from_secs(60), || {
        std::fs::metadata(out.join("trajectory.csv"))
            .map(|m| m.len() as f64 > t / 0.01 * bytes_per_step)
            .unwrap_or(false)
    }));
}

#[test]
fn killed_agent_and_leader_are_detected_braked_and_take_back_their_robot() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("kill6");
    let dir = TempDir::new("kill6");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch6.toml", 30.0, dir.path());
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "realtime", &run, &out);
    // kill robot 4's agent at ~4 s, restart it 0.3 s later
    wait_sim_time(&out, 4.0);
    procs.kill("agent-4", libc::SIGKILL);
    let killed = std::time::Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    // the restarted agent opens its trace file just before it says hello:
    // when it appears is when the world could first know of it
    let trace = dir.path().join("trace-4-again.csv");
    let mut again = agent_cmd(&run, 4);
    again.arg("--trace").arg(&trace);
    procs.spawn("agent-4-again", &mut again);
    assert!(
        wait_until(Duration::from_secs(60), || trace.exists()),
        "the restarted agent never came up"
    );
    let hello_after = killed.elapsed();
    // kill the leader at ~7 s, restart it 0.3 s later
    wait_sim_time(&out, 7.0);
    procs.kill("leader", libc::SIGKILL);
    std::thread::sleep(Duration::from_millis(300));
    procs.spawn("leader-again", &mut leader_cmd(&run, &scen));
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(
        stuck.is_empty(),
        "still running after the world ended: {stuck:?}"
    );
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    let ev = events(&out);
    let lost = ev
        .iter()
        .find(|e| e.1 == "agent_lost")
        .expect("the loss is logged");
    assert_eq!(lost.2, "4");
    // the rejoin after the loss (on a busy machine a live agent may also go
    // silent for 0.2 s before, be declared unresponsive and rejoin)
    let rejoined = ev
        .iter()
        .find(|e| e.1 == "agent_rejoined" && e.2 == "4" && e.0 > lost.0)
        .expect("the agent rejoined");
    assert_eq!(rejoined.2, "4");
    // taken back within 0.5 s of its hello: the steps from the loss to the
    // rejoin are at most the periods from the kill to the hello (however
    // long this machine took to start the new process) plus 50
    // A step that starts late (the run counts them) lets the world's step
    // count fall behind the wall clock and then catch up back to back:
    // each is one step of slack the machine took, not the world.
    let late = s["processes"]["late_step_starts"].as_u64().unwrap_or(0);
    let bound = (hello_after.as_secs_f64() / 0.01).ceil() as u64 + 50 + late;
    eprintln!(
        "hello {:.3} s after the kill; lost at step {}, rejoined at {} (bound {bound} steps)",
        hello_after.as_secs_f64(),
        lost.0,
        rejoined.0
    );
    assert!(
        rejoined.0 > lost.0 && rejoined.0 - lost.0 <= bound,
        "{lost:?} {rejoined:?}: hello {hello_after:?} after the kill"
    );
    // and from then on the new process controls it: it received the
    // neighbourhoods from the step of the rejoin on
    let first_traced: u64 = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .nth(1)
        .expect("the restarted agent received nothing")
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(first_traced >= rejoined.0, "{first_traced} {rejoined:?}");
    // no other agent was lost
    assert_eq!(ev.iter().filter(|e| e.1 == "agent_lost").count(), 1);
    // detected within 3 periods of the kill: the robot's last fresh torque is
    // at most 3 steps before the loss. The kill shows as the unbroken run of
    // misses that ends at the loss; a miss earlier than that, after which
    // the agent answered again, is the busy machine's, not the kill's.
    let misses: std::collections::BTreeSet<u64> = ev
        .iter()
        .filter(|e| e.1 == "deadline_miss" && e.2 == "4" && e.0 <= lost.0)
        .map(|e| e.0)
        .collect();
    let mut first_missed = lost.0;
    while first_missed > 0 && misses.contains(&(first_missed - 1)) {
        first_missed -= 1;
    }
    assert!(
        lost.0 - first_missed <= 3,
        "robot 4 missed steps {first_missed}..={} before its loss was noticed ({misses:?})",
        lost.0
    );
    // handling the loss did not cost the world its period: the steps around
    // it (waiting for torques, noticing the loss, its own work) each took
    // less than 3 periods — or, on a machine that stalls the world now and
    // then anyway, no longer than the slowest step elsewhere in the run
    // (that stall is the machine's, not the loss's). How late a step
    // *starts* carries the virtual machine's timer overshoot, tens of ms at
    // times: that is in the run's figures, not asserted here.
    let mut rd = csv::Reader::from_path(out.join("latency.csv")).unwrap();
    let hdr = rd.headers().unwrap().clone();
    let col = |name: &str| hdr.iter().position(|h| h == name).unwrap();
    let (c_wait, c_world) = (col("wait_us"), col("world_compute_us"));
    let mut around = Vec::new();
    let mut slowest_elsewhere = 0.0f64;
    for r in rd.records() {
        let r = r.unwrap();
        let k: u64 = r[0].parse().unwrap();
        let busy: f64 = r[c_wait].parse::<f64>().unwrap() + r[c_world].parse::<f64>().unwrap();
        if k + 1 >= lost.0 && k <= lost.0 + 3 {
            around.push((k, busy));
        } else {
            slowest_elsewhere = slowest_elsewhere.max(busy);
        }
    }
    assert_eq!(around.len(), 5);
    for (k, busy) in around {
        assert!(
            busy < 30_000.0_f64.max(slowest_elsewhere),
            "step {k} took {busy} µs around the loss (slowest elsewhere: {slowest_elsewhere} µs)"
        );
    }
    // while lost the robot was braked: its speed fell
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let speeds: Vec<(u64, f64)> = rd
        .records()
        .map(|r| r.unwrap())
        .filter(|r| &r[1] == "4")
        .map(|r| {
            (
                (r[0].parse::<f64>().unwrap() / 0.01).round() as u64,
                r[5].parse::<f64>().unwrap(),
            )
        })
        .collect();
    let v_at = |k: u64| speeds.iter().find(|s| s.0 == k).unwrap().1;
    assert!(
        v_at(rejoined.0).abs() < v_at(lost.0).abs(),
        "braking did not slow robot 4"
    );
    // the leader: lost, extrapolated, back
    let ll = ev
        .iter()
        .find(|e| e.1 == "leader_lost")
        .expect("leader loss logged");
    let lr = ev
        .iter()
        .find(|e| e.1 == "leader_rejoined" && e.0 > ll.0)
        .expect("leader back");
    assert!(lr.0 > ll.0);
    assert!(s["processes"]["leader_misses"].as_u64().unwrap() + 3 >= lr.0 - ll.0);
    // the leader's path has no jump: meanwhile the profile stands in for it
    let mut rd = csv::Reader::from_path(out.join("leader.csv")).unwrap();
    let pts: Vec<(f64, f64)> = rd
        .records()
        .map(|r| r.unwrap())
        .map(|r| (r[1].parse().unwrap(), r[2].parse().unwrap()))
        .collect();
    assert_eq!(pts.len(), 3001);
    for w in pts.windows(2) {
        let d = ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt();
        assert!((d - 0.03).abs() < 1e-3, "leader step of {d} m");
    }
    // what the killed agent and leader left in shared memory was removed
    // by the processes that took their places (nothing is cleaned here first)
    assert_left_nothing(&run);
    // and the flock re-formed — a claim about the law, which holds when
    // the robots were controlled at (almost) every step: on a machine so
    // busy that more than 1 % of the torques missed their deadline (the
    // run's own count), the held torques are a different experiment
    let miss_rate = s["processes"]["deadline_miss_rate"].as_f64().unwrap();
    if miss_rate > 0.01 {
        eprintln!(
            "{:.1} % of the torques missed: consensus not asserted",
            100.0 * miss_rate
        );
        assert_clean(&run);
        return;
    }
    assert!(s["consensus_time"].is_number(), "{}", s["final_consensus"]);
    assert!(
        s["leader_consensus_time"].is_number(),
        "{}",
        s["final_leader_consensus"]
    );
    assert!(s["consensus_time"].as_f64().unwrap() < 30.0);
    assert_clean(&run);
}

#[test]
fn chaos_twenty_kills_and_restarts_in_thirty_seconds() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("chaos");
    let dir = TempDir::new("chaos");
    let scen = dir.path().join("lattice20.toml");
    let st = std::process::Command::new(&bins().world)
        .args([
            "generate",
            "--n",
            "20",
            "--seed",
            "11",
            "--duration",
            "30",
            "--out",
        ])
        .arg(&scen)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "realtime", &run, &out);
    wait_sim_time(&out, 0.5);
    let chaos = std::process::Command::new(workspace().join("scripts/chaos.sh"))
        .args([
            "--run",
            &run,
            "--rate",
            "0.75",
            "--duration",
            "27.5",
            "--restart-after",
            "0.3",
            "--seed",
            "7",
        ])
        .env("FLOCK_PROFILE", profile())
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&chaos.stdout);
    assert!(
        chaos.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&chaos.stderr)
    );
    let kills = said
        .lines()
        .filter(|l| l.contains(" killed agent "))
        .count();
    let restarts = said
        .lines()
        .filter(|l| l.contains(" restarted agent "))
        .count();
    // chaos.sh keeps an absolute schedule (21 kills in 27.5 s) but skips a
    // kill when the agent it picked is not running yet (still restarting):
    // how many it made depends on the machine; what it made is what the
    // world must account for
    eprintln!("chaos.sh made {kills} kills");
    assert!((1..=21).contains(&kills), "{said}");
    assert_eq!(kills, restarts, "{said}");
    let killed_ids: Vec<String> = said
        .lines()
        .filter_map(|l| l.split(" killed agent ").nth(1))
        .map(|rest| rest.split(' ').next().unwrap().to_string())
        .collect();
    assert_eq!(killed_ids.len(), kills);
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    // every kill was noticed: as a loss of that robot's agent, or (when the
    // busy machine had already made that agent silent and unresponsive)
    // before it; and no agent was lost that was not killed
    let ev = events(&out);
    let mut lost_ids: Vec<String> = ev
        .iter()
        .filter(|e| e.1 == "agent_lost")
        .map(|e| e.2.clone())
        .collect();
    let mut unresponsive = ev.iter().filter(|e| e.1 == "agent_unresponsive").count();
    let mut unmatched = killed_ids.clone();
    lost_ids.sort();
    for id in &lost_ids {
        let i = unmatched.iter().position(|k| k == id).unwrap_or_else(|| {
            panic!(
                "agent {id} lost more often than killed: {said}\n{}",
                s["events"]
            )
        });
        unmatched.swap_remove(i);
    }
    for id in unmatched {
        assert!(
            unresponsive > 0,
            "the kill of agent {id} was never noticed: {}\n{said}",
            s["events"]
        );
        unresponsive -= 1;
    }
    // every restarted agent took its robot back (a restart the world
    // refused, or one that died, would leave a loss without a rejoin); on a
    // busy machine a live agent may also go silent for 0.2 s and be
    // declared unresponsive, then rejoin
    let count = |k: &str| s["events"][k].as_u64().unwrap_or(0);
    assert_eq!(
        count("agent_rejoined"),
        count("agent_lost") + count("agent_unresponsive"),
        "{}",
        s["events"]
    );
    loss_costs_the_next_step_nothing(&out, &ev);
    // every simulated step is in the trajectory exactly once, for every robot
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let mut count = std::collections::BTreeMap::<(u64, u32), u32>::new();
    for r in rd.records() {
        let r = r.unwrap();
        let k = (r[0].parse::<f64>().unwrap() / 0.01).round() as u64;
        *count.entry((k, r[1].parse().unwrap())).or_default() += 1;
    }
    assert_eq!(count.len(), 3001 * 20);
    assert!(count.values().all(|&c| c == 1));
    // afterwards: no process of the run, no shared memory
    procs.wait_all(Duration::from_secs(20));
    // (pgrep exits 1 when nothing matches, 0 when something does; `--`
    // keeps the pattern from being read as an option)
    let alive = || {
        let o = std::process::Command::new("pgrep")
            .args(["-f", "--", &format!("--run {run} ")])
            .output()
            .expect("pgrep runs");
        match o.status.code() {
            Some(1) => false,
            Some(0) => true,
            c => panic!(
                "pgrep failed ({c:?}): {}",
                String::from_utf8_lossy(&o.stderr)
            ),
        }
    };
    assert!(
        wait_until(Duration::from_secs(20), || !alive()),
        "processes of the run are still alive"
    );
    assert_clean(&run);
}

/// Handling a loss costs the other agents nothing (issue 13, item 6): the
/// step after each `agent_lost` starts on time about as often as any other
/// step of the run. (When the world's wait for the dead agent overshot the
/// deadline, every step after a loss started 3–9 ms late, and after some
/// of them every other agent missed; a busy machine makes some steps late
/// anywhere, hence the comparison with the run's other steps.)
fn loss_costs_the_next_step_nothing(out: &std::path::Path, ev: &[(u64, String, String, String)]) {
    let after: std::collections::BTreeSet<u64> = ev
        .iter()
        .filter(|e| e.1 == "agent_lost")
        .map(|e| e.0 + 1)
        .collect();
    let mut rd = csv::Reader::from_path(out.join("latency.csv")).unwrap();
    let hdr = rd.headers().unwrap().clone();
    let col = hdr.iter().position(|h| h == "start_late_us").unwrap();
    let (mut late_after, mut late_elsewhere, mut elsewhere) = (0, 0, 0);
    for r in rd.records() {
        let r = r.unwrap();
        let k: u64 = r[0].parse().unwrap();
        let late = r[col].parse::<f64>().unwrap() > 1000.0;
        if after.contains(&k) {
            late_after += late as usize;
        } else {
            elsewhere += 1;
            late_elsewhere += late as usize;
        }
    }
    let share_elsewhere = late_elsewhere as f64 / elsewhere.max(1) as f64;
    eprintln!(
        "steps starting > 1 ms late: {late_after} of {} after a loss, {late_elsewhere} of {elsewhere} elsewhere",
        after.len()
    );
    // at most half of them, or twice the share elsewhere plus a quarter on
    // a loaded machine (a loss does cost the world a little work: on a
    // quiet one about a third of these steps start late today); a run where
    // a quarter of all steps start late asserts nothing. The old wait made
    // every such step late (21 of 21)
    let allowed = (2.0 * share_elsewhere + 0.25).max(0.5) * after.len() as f64;
    if after.len() >= 5 && share_elsewhere < 0.25 {
        assert!(
            late_after as f64 <= allowed,
            "{late_after} of the {} steps after a loss started over 1 ms late \
             ({:.1} % of the other steps did)",
            after.len(),
            100.0 * share_elsewhere
        );
    }
    // a dead agent is not waited for to the deadline: its pid is looked at
    // half-way, and its loss is handled inside the step, before any miss of
    // it is counted. An agent killed while idle (most of a period: it
    // answers in well under a millisecond) is lost so at the next step;
    // one killed after that look is lost at the deadline, with a miss.
    // (When losses were seen only at the deadline, every one had its miss.)
    let losses: Vec<&(u64, String, String, String)> =
        ev.iter().filter(|e| e.1 == "agent_lost").collect();
    let missed = losses
        .iter()
        .filter(|l| {
            ev.iter()
                .any(|e| e.1 == "deadline_miss" && e.0 == l.0 && e.2 == l.2)
        })
        .count();
    eprintln!(
        "{missed} of {} losses had a deadline miss of the lost agent at their step",
        losses.len()
    );
    if losses.len() >= 5 {
        assert!(
            2 * missed <= losses.len(),
            "{missed} of {} losses waited for the deadline",
            losses.len()
        );
    }
}

/// A torque that misses its step's deadline is not applied late: the robot
/// keeps its previous torque (zero-order hold), the miss is counted for that
/// agent, and the agent is not taken for dead.
#[test]
fn a_late_torque_is_not_applied_the_robot_keeps_its_previous_one() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (bad, from) = (3u32, 50u64);
    let run = unique_run("slow");
    let dir = TempDir::new("slow");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch5.toml", 2.0, dir.path());
    let mut procs = Procs::default();
    start_flock_each(&mut procs, &scen, "realtime", &run, &out, &[], |id, a| {
        if id == bad {
            a.args(["--misbehave", "slow", "--misbehave-from", &from.to_string()]);
        }
    });
    let st = procs
        .wait("world", Duration::from_secs(60))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    // every step from `from` on is a miss of that agent, and it stays alive
    let ev = events(&out);
    let missed: std::collections::BTreeSet<u64> = ev
        .iter()
        .filter(|e| e.1 == "deadline_miss" && e.2 == bad.to_string())
        .map(|e| e.0)
        .collect();
    for k in from..=200 {
        assert!(missed.contains(&k), "no miss of robot {bad} at step {k}");
    }
    assert!(
        !ev.iter().any(|e| e.1 == "agent_lost"),
        "a slow agent is not a dead one: {ev:?}"
    );
    assert!(
        s["processes"]["misses_per_agent"][bad.to_string()]
            .as_u64()
            .unwrap()
            >= 151
    );
    // its robot kept the torque of step from − 1 all along (never a late one)
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let torques: Vec<(String, String)> = rd
        .records()
        .map(|r| r.unwrap())
        .filter(|r| &r[1] == bad.to_string().as_str())
        .map(|r| (r[7].to_string(), r[8].to_string()))
        .collect();
    assert_eq!(torques.len(), 201);
    let held = &torques[from as usize - 1];
    for (k, t) in torques.iter().enumerate().skip(from as usize) {
        assert_eq!(
            t, held,
            "robot {bad}'s torque at step {k} is not the held one"
        );
    }
    // and it was a real torque that changed before the hold
    assert!(torques[..from as usize].windows(2).any(|w| w[0] != w[1]));
    assert_left_nothing(&run);
}

/// Ctrl-C in the terminal of `scripts/spawn.sh` (SIGINT to its process
/// group) stops the run cleanly: the world finishes its step and tells the
/// agents and the leader to exit, so none of them is logged lost, every
/// file is whole, and nothing is left.
#[test]
fn ctrl_c_to_spawn_sh_stops_the_flock_cleanly() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("spawnint");
    let dir = TempDir::new("spawnint");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch6.toml", 600.0, dir.path());
    // its own process group, as a shell gives a foreground job
    let mut procs = Procs::default();
    let mut c = std::process::Command::new("setsid");
    c.arg(workspace().join("scripts/spawn.sh"))
        .arg(&scen)
        .args(["--mode", "realtime", "--run", &run, "--out"])
        .arg(&out)
        .args(["--", "--quiet", "--force"])
        .env("FLOCK_PROFILE", profile())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let pgid = procs.spawn("spawn.sh", &mut c) as i32;
    struct Group(i32);
    impl Drop for Group {
        fn drop(&mut self) {
            // SAFETY: signals our own process group
            unsafe { libc::kill(-self.0, libc::SIGKILL) };
        }
    }
    let group = Group(pgid);
    assert!(
        wait_until(Duration::from_secs(120), || {
            std::fs::metadata(out.join("trajectory.csv")).is_ok_and(|m| m.len() > 300_000)
        }),
        "the flock did not get going"
    );
    // SAFETY: SIGINT to the group we started, as Ctrl-C would send it
    unsafe { libc::kill(-pgid, libc::SIGINT) };
    let st = procs
        .wait("spawn.sh", Duration::from_secs(60))
        .expect("spawn.sh ends after Ctrl-C");
    assert!(st.success(), "{st:?}");
    std::mem::forget(group);
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert!(s["steps_logged"].as_u64().unwrap() > 100);
    // the agents and the leader were told to stop by the world, not by the
    // signal (each says so in its log, which spawn.sh keeps when not empty)
    let logs = out.join("logs");
    let said: Vec<String> = std::fs::read_dir(&logs)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        said.iter().all(|t| !t.contains("stopped by a signal")),
        "processes stopped by Ctrl-C themselves: {said:?}"
    );
    let events = std::fs::read_to_string(out.join("events.csv")).unwrap();
    assert!(
        !events.contains("agent_lost") && !events.contains("leader_lost"),
        "{events}"
    );
    assert_left_nothing(&run);
}

#[test]
fn three_agents_killed_at_once_in_ch7_become_obstacles_and_take_back_their_robots() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("kill3");
    let dir = TempDir::new("kill3");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch7.toml", 12.0, dir.path());
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "realtime", &run, &out);
    // three at once while the flock passes the obstacle (~5 s), back 0.5 s later
    wait_sim_time(&out, 5.0);
    for id in [2, 5, 8] {
        procs.kill(&format!("agent-{id}"), libc::SIGKILL);
    }
    std::thread::sleep(Duration::from_millis(500));
    for id in [2, 5, 8] {
        procs.spawn(&format!("agent-{id}-again"), &mut agent_cmd(&run, id));
    }
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert!(s["diverged"].is_null());
    assert_eq!(s["processes"]["lost_policy"], "obstacle");
    let ev = events(&out);
    for id in ["2", "5", "8"] {
        let lost = ev
            .iter()
            .find(|e| e.1 == "agent_lost" && e.2 == id)
            .expect("loss logged");
        // the rejoin after the loss: on a busy machine a live agent may also
        // go silent for 0.2 s before, be declared unresponsive and rejoin
        let back = ev
            .iter()
            .find(|e| e.1 == "agent_rejoined" && e.2 == id && e.0 > lost.0)
            .expect("rejoin logged");
        assert!(back.0 > lost.0, "{lost:?} {back:?}");
    }
    // no other agent was lost, and the robots' bodies were avoided while
    // they were obstacles (when the machine let the run keep its deadlines:
    // held torques are the machine's doing, not the policy's)
    assert_eq!(ev.iter().filter(|e| e.1 == "agent_lost").count(), 3);
    if s["processes"]["deadline_miss_rate"].as_f64().unwrap() < 0.01 {
        assert_eq!(
            s["collisions"], 0,
            "{}",
            s["processes"]["deadline_miss_rate"]
        );
    }
    // what the killed agents left in shared memory was removed by those
    // that took their robots back, and by the world at the end of the run
    // (nothing is cleaned here first)
    assert_left_nothing(&run);
}

#[test]
fn an_agent_stopped_for_3_s_is_unresponsive_then_rejoins_and_ch7_completes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("stop7");
    let dir = TempDir::new("stop7");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch7.toml", 12.0, dir.path());
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "realtime", &run, &out);
    wait_sim_time(&out, 3.0);
    procs.kill("agent-4", libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(3));
    procs.kill("agent-4", libc::SIGCONT);
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert!(s["diverged"].is_null());
    let ev = events(&out);
    // the stop is the longest of agent 4's silences (a busy machine may
    // also make it silent for 0.2 s elsewhere: unresponsive, then back)
    let (gone, back) = ev
        .iter()
        .filter(|e| e.1 == "agent_unresponsive" && e.2 == "4")
        .map(|g| {
            let back = ev
                .iter()
                .find(|e| e.1 == "agent_rejoined" && e.2 == "4" && e.0 > g.0)
                .expect("each silence ends in a rejoin once continued");
            (g, back)
        })
        .max_by_key(|(g, b)| b.0 - g.0)
        .expect("the stopped agent is declared unresponsive");
    // declared after the default 0.2 s of missed periods, not 300 steps
    // of its stale torque; back after the 3 s stop
    let misses_before: u64 = ev
        .iter()
        .filter(|e| e.1 == "deadline_miss" && e.2 == "4" && e.0 <= gone.0)
        .count() as u64;
    assert!(misses_before >= 20, "{misses_before} misses before");
    assert!(back.0 > gone.0 + 100, "{gone:?} {back:?}");
    // its pid never died: it is not counted as lost
    assert!(!ev.iter().any(|e| e.1 == "agent_lost" && e.2 == "4"));
    assert!(s["processes"]["never_controlled"]
        .as_array()
        .unwrap()
        .is_empty());
    // and nothing was lost: every file whole, each step once, all ending
    // at the last step, which summary.json names
    assert_eq!(assert_whole_run(&out, 10), 1200);
    assert_clean(&run);
}

/// The run does not start before every agent has answered once (issue 13):
/// step 0 is a start-up exchange without a realtime deadline. An agent slow
/// at its first answer (`slow-once`: 300 ms) misses nothing at step 0, its
/// torque is applied, and the periods count from the end of step 0: the
/// steps after it are not late for it (when step 1 was due one period after
/// a step 0 that took 300 ms, steps 1…20 all began over 100 ms late, one
/// after the other).
#[test]
fn an_agent_slow_at_its_first_answer_is_awaited_and_the_steps_after_are_not_late() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let slow = 7u32;
    let run = unique_run("slow0");
    let dir = TempDir::new("slow0");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch5.toml", 2.0, dir.path());
    let mut procs = Procs::default();
    start_flock_each(&mut procs, &scen, "realtime", &run, &out, &[], |id, a| {
        if id == slow {
            a.args(["--misbehave", "slow-once", "--misbehave-from", "0"]);
        }
    });
    let st = procs
        .wait("world", Duration::from_secs(60))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    // step 0 waited for the slow answer (the run's own figure) …
    let mut rd = csv::Reader::from_path(out.join("latency.csv")).unwrap();
    let hdr = rd.headers().unwrap().clone();
    let col = |name: &str| hdr.iter().position(|h| h == name).unwrap();
    let (c_late, c_wait, c_missed) = (col("start_late_us"), col("wait_us"), col("missed"));
    let rows: Vec<(u64, f64, f64, u64)> = rd
        .records()
        .map(|r| r.unwrap())
        .map(|r| {
            (
                r[0].parse().unwrap(),
                r[c_late].parse().unwrap_or(0.0),
                r[c_wait].parse().unwrap(),
                r[c_missed].parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(rows.len(), 201);
    let slow_us = agent::SLOW_ONCE.as_micros() as f64;
    assert_eq!(rows[0].0, 0);
    assert!(
        rows[0].2 >= slow_us,
        "step 0 waited {} µs, not for the slow answer",
        rows[0].2
    );
    // … and missed nothing: no miss at step 0, the torque applied
    assert_eq!(rows[0].3, 0, "misses at step 0");
    let ev = events(&out);
    let at0: Vec<_> = ev.iter().filter(|e| e.0 == 0).collect();
    assert!(
        !at0.iter().any(|e| e.1 == "deadline_miss"),
        "step 0 did not wait for every first answer: {at0:?}"
    );
    // (had step 0 not waited, its 300 ms would have made it unresponsive
    // after 0.2 s, at step 20; a busy machine may starve any agent later)
    assert!(
        !ev.iter().any(|e| e.2 == slow.to_string()
            && e.0 <= 50
            && (e.1 == "agent_lost" || e.1 == "agent_unresponsive")),
        "the slow agent was taken for lost: {ev:?}"
    );
    assert_eq!(s["processes"]["never_controlled"], serde_json::json!([]));
    // the steps after step 0 began on time (a loaded machine makes a step
    // late now and then, never half of them by over 100 ms)
    let late: Vec<(u64, f64)> = rows[1..=20]
        .iter()
        .filter(|r| r.1 > 100_000.0)
        .map(|r| (r.0, r.1))
        .collect();
    eprintln!(
        "step 0 waited {} µs; steps 1..=20 late by over 100 ms: {late:?}; late starts in the run {}",
        rows[0].2, s["processes"]["late_step_starts"]
    );
    assert!(
        late.len() < 10,
        "the steps after the slow step 0 began late: {late:?}"
    );
    assert_left_nothing(&run);
}

/// An agent that dies after its hello but before step 0, in realtime: the
/// start-up exchange sees its pid gone and loses it at step 0, the lost
/// policy applies, and the run says its robot was never controlled (see
/// `flock_tests::dead_after_hello`).
#[test]
fn an_agent_dead_after_its_hello_before_step_0_is_lost_in_realtime_too() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    dead_after_hello("realtime");
}

/// `[communication]` in a realtime run (issue 18): the world puts the
/// neighbourhoods it sends through the same channel as the in-process
/// engine. With every message lost and `drop`, each agent sees no
/// neighbour and no leader, so in ch. 6 every robot stays at rest where it
/// started. If the setting were ignored, the robots would follow the leader.
#[test]
fn every_message_lost_in_a_realtime_run_leaves_each_robot_alone() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("lost6");
    let dir = TempDir::new("lost6");
    let out = dir.path().join("out");
    let scen = with_duration("thesis-ch6.toml", 2.0, dir.path());
    let mut text = std::fs::read_to_string(&scen).unwrap();
    text += "\n[communication]\nmissing = \"drop\"\n[communication.dropout]\np = 1.0\n";
    std::fs::write(&scen, text).unwrap();
    let mut procs = Procs::default();
    start_flock(&mut procs, &scen, "realtime", &run, &out);
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    let stuck = procs.wait_all(Duration::from_secs(20));
    assert!(stuck.is_empty(), "still running: {stuck:?}");
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{}", s["diverged"]);
    assert_eq!(s["communication"]["mean_loss"], 1.0);
    assert_eq!(s["communication"]["missing"], "drop");
    let rows = whole_rows(&out.join("trajectory.csv"));
    let start: Vec<_> = rows.iter().filter(|r| &r[0] == "0.00").collect();
    assert_eq!(start.len(), 10);
    let last_t = rows.last().expect("rows")[0].to_string();
    assert_eq!(last_t, "2.00");
    for r in rows.iter().filter(|r| r[0] == *last_t) {
        let r0 = start.iter().find(|s| s[1] == r[1]).expect("same robot");
        assert_eq!(
            (&r[2], &r[3]),
            (&r0[2], &r0[3]),
            "robot {} moved, though it heard nothing",
            &r[1]
        );
    }
    assert_eq!(assert_whole_run(&out, 10), 200);
    assert_clean(&run);
}
