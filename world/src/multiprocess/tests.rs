//! The collection of the answers and the liveness of the agents, driven
//! through the fake transport ([`super::fake`]): no process, no shared
//! memory.

use super::fake::{Fake, Reply};
use super::{AgentSched, LostPolicy, MultiProcess, Options, Timing};
use crate::dispatch::Window;
use crate::engine::World;
use crate::pipeline::Controllers;
use crate::report::Event;
use flock::leader::advance;
use flock::model::{brake_torque, computed_torque, Torque};
use flock::scenario::Scenario;
use flock_transport::RunName;
use std::path::Path;
use std::time::Duration;

/// Silent steps that make an agent unresponsive.
const K: u64 = 3;
const BRAKE_TIME: f64 = 0.5;

fn options() -> Options {
    Options {
        run: RunName::new("fake-mp").expect("a valid run name"),
        timing: Timing::Lockstep,
        startup_timeout: Duration::from_secs(2),
        stall_check: Duration::from_millis(10),
        lost: LostPolicy::Brake,
        brake_time: BRAKE_TIME,
        scenario_path: String::new(),
        latency_dir: None,
        answer_timeout: Duration::from_millis(300),
        window: Window::new(None),
        unresponsive_after: K,
        batch_agents: false,
        spin: Duration::ZERO,
    }
}

struct Run {
    w: World,
    mp: MultiProcess,
    fake: Fake,
    torques: Vec<Torque>,
}

impl Run {
    /// ch5's robots, every agent a fake one.
    fn new() -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch5.toml");
        let sc = flock_transport::load_scenario(&path).expect("ch5 loads");
        assert!(sc.leader.is_none(), "these tests have no leader process");
        let fake = Fake::new(&sc.ids);
        Run::of(sc, fake)
    }

    fn of(sc: Scenario, fake: Fake) -> Self {
        let w = World::new(sc);
        let mp = MultiProcess::with_ports(&w, options(), Box::new(fake.clone()), Duration::ZERO)
            .expect("the fake run starts");
        let torques = vec![[0.0, 0.0]; w.n()];
        Run {
            w,
            mp,
            fake,
            torques,
        }
    }

    /// One step, as the pipeline does it; `expect(w, torques before)` is
    /// called before the torques are collected. Returns the step's events.
    fn step_with(&mut self, expect: &mut dyn FnMut(&World, &[Torque])) -> Vec<Event> {
        let leader = self.mp.begin_step(&mut self.w).expect("begin_step");
        assert_eq!(leader.is_some(), self.w.scenario.leader.is_some());
        if let Some(l) = leader {
            self.w.set_leader(l);
        }
        self.w.sense(|_, _, _| {});
        expect(&self.w, &self.torques);
        self.mp
            .torques(&mut self.w, &mut self.torques)
            .expect("torques");
        let events = self.mp.events();
        self.w.integrate(&self.torques).expect("no divergence");
        events
    }

    fn step(&mut self) -> Vec<Event> {
        self.step_with(&mut |_, _| {})
    }
}

fn kinds(events: &[Event], robot: u32) -> Vec<&str> {
    events
        .iter()
        .filter(|e| e.robot == Some(robot))
        .map(|e| e.kind.as_str())
        .collect()
}

#[test]
fn when_every_agent_answers_every_torque_is_applied_and_nobody_misses() {
    let mut r = Run::new();
    for k in 0..4 {
        let ev = r.step();
        assert!(ev.is_empty(), "step {k}: {ev:?}");
        for a in 0..r.w.n() {
            assert_eq!(r.torques[a], Fake::tau(a, k), "robot {a} at step {k}");
        }
    }
    let rep = r.mp.process_report();
    assert_eq!(rep.steps, 4);
    assert_eq!(rep.deadline_misses, 0);
    assert!(rep.never_controlled.is_empty());
}

#[test]
fn a_silent_agent_misses_keeps_a_held_torque_turns_unresponsive_and_rejoins() {
    let mut r = Run::new();
    let id = r.w.scenario.ids[1];
    // 2,000 m/s² from rest: held for a second step, past the top speed
    let p = &r.w.scenario.params;
    let big = computed_torque([2000.0, 0.0], 0.0, 0.0, p);
    r.fake.set(1, Reply::Torque(big));
    r.step();
    assert_eq!(r.torques[1], big);
    r.fake.set(1, Reply::Silent);
    for k in 1..=K {
        let mut held = None;
        let ev = r.step_with(&mut |w, t| held = Some(w.held_torque(1, t[1])));
        let mut want = vec!["deadline_miss"];
        if k == K {
            want.push("agent_unresponsive");
        } else {
            assert_eq!(Some(r.torques[1]), held, "step {k}: the held torque");
        }
        if k == 1 {
            assert_ne!(r.torques[1], big, "limited by the safeguard");
        }
        assert_eq!(kinds(&ev, id), want, "step {k}");
        assert_eq!(r.torques[0], Fake::tau(0, k), "the others go on");
    }
    assert_eq!(r.mp.process_report().misses_per_agent, [(id, K)].into());
    // unresponsive: braked, no longer waited for (and no more misses)
    let mut brake = None;
    let ev = r.step_with(&mut |w, _| {
        brake = Some(brake_torque(&w.robots[1], BRAKE_TIME, &w.scenario.params))
    });
    assert!(kinds(&ev, id).is_empty(), "{ev:?}");
    assert_eq!(Some(r.torques[1]), brake);
    r.fake.set(1, Reply::Answer);
    let ev = r.step();
    assert_eq!(kinds(&ev, id), ["agent_rejoined"]);
    assert_eq!(
        r.torques[1],
        Fake::tau(1, K + 2),
        "its torque applied again"
    );
    assert_eq!(r.mp.process_report().deadline_misses, K);
}

#[test]
fn a_bridge_saying_gone_loses_the_robot_at_once_and_a_hello_brings_it_back() {
    use flock_transport::msg::gone;
    let mut r = Run::new();
    let id = r.w.scenario.ids[1];
    r.step();
    r.fake.bridge_says_gone(1, gone::AGENT);
    let ev = r.step();
    let mine: Vec<&Event> = ev.iter().filter(|e| e.robot == Some(id)).collect();
    assert_eq!(
        kinds(&ev, id),
        ["agent_lost"],
        "lost at once, not waited for: {ev:?}"
    );
    assert!(
        mine[0].detail.contains(gone::describe(gone::AGENT)),
        "{mine:?}"
    );
    assert_eq!(r.mp.process_report().deadline_misses, 0);
    // lost, though the pid it reported is alive: braked from now on
    let mut brake = None;
    let ev = r.step_with(&mut |w, _| {
        brake = Some(brake_torque(&w.robots[1], BRAKE_TIME, &w.scenario.params))
    });
    assert!(kinds(&ev, id).is_empty(), "{ev:?}");
    assert_eq!(Some(r.torques[1]), brake);
    // the controller back behind its bridge: a hello, then its torques
    r.fake.set(1, Reply::Answer);
    let ev = r.step();
    assert_eq!(kinds(&ev, id), ["agent_rejoined"]);
    assert_eq!(r.torques[1], Fake::tau(1, 3));
}

#[test]
fn a_silent_remote_agent_the_bridge_then_says_is_gone_is_lost() {
    use flock_transport::msg::gone;
    let mut r = Run::new();
    let id = r.w.scenario.ids[2];
    r.step();
    // the link cut: silence first (unresponsive after K steps) …
    r.fake.set(2, Reply::Silent);
    for _ in 0..K {
        r.step();
    }
    // … then the bridge's lease runs out, and it says so
    r.fake.bridge_says_gone(2, gone::LINK);
    let ev = r.step();
    assert_eq!(kinds(&ev, id), ["agent_lost"], "{ev:?}");
    let e = ev.iter().find(|e| e.robot == Some(id)).unwrap();
    assert!(e.detail.contains("unreachable"), "{e:?}");
}

#[test]
fn a_late_answer_for_an_old_step_is_rejected_and_counted() {
    let mut r = Run::new();
    let id = r.w.scenario.ids[2];
    r.step();
    r.step();
    r.fake.set(2, Reply::LateThenAnswer);
    let ev = r.step();
    assert_eq!(kinds(&ev, id), ["torque_rejected"]);
    assert_eq!(ev[0].detail, "torque for step 1, not 2");
    assert_eq!(r.torques[2], Fake::tau(2, 2), "this step's torque applied");
    let rep = r.mp.process_report();
    assert_eq!(rep.rejected_torques, 1);
    assert_eq!(rep.deadline_misses, 0, "the right one came in time");
}

#[test]
fn a_non_finite_torque_is_rejected_and_the_held_one_kept() {
    let mut r = Run::new();
    let id = r.w.scenario.ids[0];
    r.step();
    r.fake.set(0, Reply::NonFinite);
    let mut held = None;
    let ev = r.step_with(&mut |w, t| held = Some(w.held_torque(0, t[0])));
    assert_eq!(kinds(&ev, id), ["torque_rejected"]);
    assert!(ev[0].detail.starts_with("non-finite torque"), "{ev:?}");
    assert!(r.torques[0].iter().all(|x| x.is_finite()));
    assert_eq!(Some(r.torques[0]), held);
    let rep = r.mp.process_report();
    assert_eq!(rep.rejected_torques, 1);
    assert_eq!(rep.deadline_misses, 0, "a bad answer is an answer");
}

#[test]
fn a_dead_pid_is_lost_inside_the_step_and_braked() {
    let mut r = Run::new();
    let id = r.w.scenario.ids[3];
    r.step();
    r.fake.kill(3);
    let mut brake = None;
    let ev = r.step_with(&mut |w, _| {
        brake = Some(brake_torque(&w.robots[3], BRAKE_TIME, &w.scenario.params))
    });
    let lost: Vec<&Event> = ev.iter().filter(|e| e.kind == "agent_lost").collect();
    assert_eq!(lost.len(), 1, "{ev:?}");
    assert_eq!((lost[0].robot, lost[0].step), (Some(id), 1), "in this step");
    assert_eq!(Some(r.torques[3]), brake);
    // no longer waited for: later steps have no event of it
    let ev = r.step();
    assert!(kinds(&ev, id).is_empty(), "{ev:?}");
}

/// ch6 with a piecewise leader that turns at t = 0.05 s.
fn turning_leader() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch6.toml");
    let text = std::fs::read_to_string(&path).expect("ch6 reads");
    let text = text.replace(
        "v = 3.0\nomega = -0.3",
        "segments = [{ until = 0.05, v = 3.0, omega = 0.0 }, { v = 1.0, omega = 2.0 }]",
    );
    Scenario::from_str(&text, &path).expect("the piecewise ch6 parses")
}

#[test]
fn a_silent_leader_is_the_scenarios_profile_as_in_process_not_its_last_state_advanced() {
    let sc = turning_leader();
    let d = sc.params.d;
    let profile = sc.leader.clone().expect("a leader");
    let fake = Fake::new(&sc.ids).with_leader(profile.clone(), d);
    let mut r = Run::of(sc, fake);
    r.step();
    r.step();
    let last = r.w.leader.expect("the leader of step 1");
    // (step 2's state was asked for and came during step 1)
    r.fake.silence_leader();
    for k in 2..9 {
        let ev = r.step();
        let t = r.w.scenario.time(k);
        let want = profile.state_at(t, d);
        assert_eq!(r.w.leader, Some(want), "step {k}: the in-process leader");
        let dt = t - r.w.scenario.time(1);
        if k > 5 {
            assert_ne!(
                Some(advance(last, dt, d)),
                r.w.leader,
                "step {k}: it turned"
            );
        }
        let unresponsive = ev.iter().any(|e| e.kind == "leader_unresponsive");
        assert_eq!(unresponsive, k == 2 + K, "step {k}: {ev:?}");
    }
    assert_eq!(r.mp.process_report().leader_misses, 6, "steps 3 to 8");
}

#[test]
fn agents_go_into_the_batch_class_once_per_process_only_when_the_run_says_so() {
    for batch in [false, true] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch5.toml");
        let sc = flock_transport::load_scenario(&path).expect("ch5 loads");
        let fake = Fake::new(&sc.ids);
        let w = World::new(sc);
        let opts = Options {
            batch_agents: batch,
            ..options()
        };
        let mp = MultiProcess::with_ports(&w, opts, Box::new(fake.clone()), Duration::ZERO)
            .expect("the fake run starts");
        let torques = vec![[0.0, 0.0]; w.n()];
        let mut r = Run {
            w,
            mp,
            fake,
            torques,
        };
        for _ in 0..3 {
            r.step();
        }
        let want: Vec<u32> = if batch {
            (0..r.w.n()).map(Fake::pid).collect()
        } else {
            Vec::new()
        };
        let mut got = r.fake.batch_scheduled();
        got.sort_unstable();
        assert_eq!(got, want, "batch_agents = {batch}: every pid once, or none");
    }
    assert!(AgentSched::Auto.batch(Timing::Lockstep));
    let realtime = Timing::Realtime {
        period: Duration::from_millis(10),
        margin: Duration::from_millis(1),
    };
    assert!(!AgentSched::Auto.batch(realtime));
    assert!(AgentSched::Batch.batch(realtime));
    assert!(!AgentSched::Normal.batch(Timing::Lockstep));
}

#[test]
fn the_default_spin_grows_with_the_flock_in_lockstep_and_is_off_in_realtime() {
    let us = |n| Options::default_spin(Timing::Lockstep, n).as_micros();
    assert_eq!(
        (us(1), us(10), us(50), us(200), us(10_000)),
        (300, 300, 750, 3000, 3000)
    );
    let rt = Timing::Realtime {
        period: Duration::from_millis(10),
        margin: Duration::from_millis(1),
    };
    assert_eq!(Options::default_spin(rt, 50), Duration::ZERO);
}
