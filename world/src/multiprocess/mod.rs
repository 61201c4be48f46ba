//! The world process's side of a multi-process run: each robot's torque
//! comes from its own agent process, the leader's state from the leader
//! process, over iceoryx2 (see `flock_transport`).
//!
//! Two timings:
//! - lockstep: each step waits for the torque of every live agent, as fast
//!   as the machine allows; same trajectory, bit for bit, as in-process;
//! - realtime: a fixed period against absolute deadlines (no drift); a
//!   torque that misses its step's deadline is not applied late, the robot
//!   keeps its previous torque (zero-order hold), limited by the safeguard
//!   at its present state (`flock::hold`), and the miss is counted.
//!
//! In both, step 0 is the start-up exchange, without a deadline: the run
//! does not start before every agent that is there has answered once
//! ([`startup`]).

mod answers;
mod collect;
mod finish;
mod leader;
mod liveness;
mod pacing;
mod startup;

use crate::dispatch::Window;
use crate::engine::World;
use crate::latency::LatencyRecorder;
use crate::pipeline::Controllers;
use crate::report::{Event, ProcessReport};
use anyhow::{bail, Context, Result};
use flock::body::Body;
use flock::model::Torque;
use flock_transport::msg::{
    command, monotonic_ns, LeaderRequest, NeighbourhoodHeader, WireLaw, LEADER_ID, WORLD_ID,
};
use flock_transport::ports::WorldPorts;
use flock_transport::registry::{self, pid_alive, WorldRecord};
use flock_transport::RunName;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How the world paces the steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    Lockstep,
    Realtime {
        /// The control period (the scenario's step).
        period: Duration,
        /// Time kept free at the end of each period for the world's own work:
        /// torques must arrive before `start + period − margin`.
        margin: Duration,
    },
}

impl Timing {
    pub fn name(&self) -> &'static str {
        match self {
            Timing::Lockstep => "lockstep",
            Timing::Realtime { .. } => "realtime",
        }
    }
}

pub use flock::scenario::LostPolicy;

/// Options of a multi-process run.
#[derive(Debug, Clone)]
pub struct Options {
    pub run: RunName,
    pub timing: Timing,
    /// How long to wait for every agent (and the leader) to appear, and
    /// then for their first answers (step 0, [`startup`]).
    pub startup_timeout: Duration,
    /// Lockstep: after this long without progress the world checks whether
    /// the agents it waits for are alive.
    pub stall_check: Duration,
    pub lost: LostPolicy,
    /// Time constant of the brake \[s\].
    pub brake_time: f64,
    /// The scenario file (recorded in the run registry for scripts).
    pub scenario_path: String,
    /// Where to write `latency.csv` and `latency.json`, if anywhere.
    pub latency_dir: Option<std::path::PathBuf>,
    /// Lockstep: an agent that is alive but gives no valid answer for this
    /// long is passed over for the step (its robot keeps its torque).
    pub answer_timeout: Duration,
    /// How many neighbourhoods are out at once (see [`crate::dispatch`]).
    pub window: Window,
    /// An agent that is alive but sends nothing at all (not even a late
    /// answer) for this many steps in a row, or a leader that misses as
    /// many, is `unresponsive` (a stopped or hung process): the lost policy
    /// applies until it answers again ([`Options::default_unresponsive_after`]).
    pub unresponsive_after: u64,
}

impl Options {
    /// About 0.2 s of periods in realtime; one answer timeout in lockstep.
    pub fn default_unresponsive_after(timing: Timing) -> u64 {
        match timing {
            Timing::Realtime { period, .. } => {
                (0.2 / period.as_secs_f64().max(1e-6)).ceil().max(1.0) as u64
            }
            Timing::Lockstep => 1,
        }
    }
}

struct Agent {
    id: u32,
    /// Index of the robot in the world.
    robot: usize,
    alive: bool,
    /// The agent process's pid, from its messages.
    pid: Option<u32>,
    /// Whether this step's torque is in hand.
    answered: bool,
    /// When this step's neighbourhood went out (monotonic ns).
    sent_ns: Option<u64>,
    misses: u64,
    consecutive_misses: u64,
    /// Whether any message of the agent came during this step (a late or
    /// rejected answer too).
    heard: bool,
    /// Steps in a row during which nothing at all came from it.
    silent_steps: u64,
    /// Whether a torque of this agent was ever applied.
    controlled: bool,
}

/// Every controller is an agent process.
pub struct MultiProcess {
    ports: WorldPorts,
    opts: Options,
    law: WireLaw,
    agents: Vec<Agent>,
    /// Event id (robot id) → index in `agents`.
    by_event: BTreeMap<usize, usize>,
    signalled: Vec<usize>,
    events: Vec<Event>,
    pacing: pacing::Pacing,
    // the leader
    leader_requested: Option<u64>,
    leader_state: Option<(u64, Body)>,
    leader_alive: bool,
    /// Steps in a row for which the live leader's state did not come.
    leader_silence: leader::Silence,
    leader_pid: Option<u32>,
    /// The pids last written to the registry (for the scripts).
    known_pids: registry::KnownPids,
    leader_misses: u64,
    /// Torques refused: for another step (late ones included) or not finite.
    rejected_torques: u64,
    /// Processes refused (unknown id, id taken) that reported it.
    refused_claims: u64,
    /// Last time the node listing of the start-up ran ([`startup`]).
    last_listing: Option<Instant>,
    startup: Duration,
    steps: u64,
    latency: LatencyRecorder,
    live: Live,
    _registry: RegistryGuard,
}

/// Counters a progress display can read while the run goes.
#[derive(Debug, Clone, Default)]
pub struct Live {
    pub agents: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    pub misses: std::sync::Arc<std::sync::atomic::AtomicU64>,
    pub total: usize,
}

struct RegistryGuard(RunName);

impl Drop for RegistryGuard {
    fn drop(&mut self) {
        registry::release(&self.0);
    }
}

/// When a step starts late (the world's own delay), the agents still get
/// this long to answer, so that the world catches up instead of missing
/// every torque until it does.
const LATE_WINDOW: Duration = Duration::from_millis(2);

/// The longest single wait for torques.
const WAIT_SLICE: Duration = Duration::from_millis(10);

impl MultiProcess {
    /// Claims the run name, creates every service sized for the scenario,
    /// and waits until every agent and the leader are there.
    pub fn start(w: &World, mut opts: Options, stop: &dyn Fn() -> bool) -> Result<Self> {
        let sc = &w.scenario;
        if opts.timing == Timing::Lockstep {
            // no deadline to keep: an exchange holds its place until answered
            // (a dead agent's place frees when its loss is noticed)
            opts.window.budget_ns = u64::MAX;
        }
        crate::pipeline::multi_process_allowed(sc)?;
        match flock_transport::config::raise_nofile_limit() {
            Ok((_, after)) if (after as usize) < 16 * sc.n() + 64 => eprintln!(
                "warning: only {after} open files allowed; {} agents need about {} (raise `ulimit -n`)",
                sc.n(),
                16 * sc.n() + 64
            ),
            Ok(_) => {}
            Err(e) => eprintln!("warning: cannot raise the open-file limit: {e}"),
        }
        let rec = WorldRecord::with_path(
            &opts.run,
            sc.ids.clone(),
            sc.leader.is_some(),
            opts.timing.name(),
            &sc.name,
            &opts.scenario_path,
        );
        registry::claim(&rec)?;
        let guard = RegistryGuard(opts.run.clone());
        // the most neighbours a robot can have: every other robot, the
        // leader and every β-agent
        let max_nb = (sc.n() - 1) + 1 + sc.obstacles.len();
        let ports = WorldPorts::create(&opts.run, &sc.ids, sc.leader.is_some(), max_nb.min(256))
            .context("creating the run's services")?;
        let agents: Vec<Agent> = sc
            .ids
            .iter()
            .enumerate()
            .map(|(i, &id)| Agent {
                id,
                robot: i,
                alive: true,
                pid: None,
                answered: false,
                sent_ns: None,
                misses: 0,
                consecutive_misses: 0,
                heard: false,
                silent_steps: 0,
                controlled: false,
            })
            .collect();
        let by_event = sc
            .ids
            .iter()
            .enumerate()
            .map(|(a, &id)| (id as usize, a))
            .collect();
        let t = Instant::now();
        loop {
            let missing = ports.missing_agents();
            let leader_ok = ports.leader_present();
            if missing.is_empty() && leader_ok {
                break;
            }
            if stop() {
                bail!("interrupted while waiting for the agents");
            }
            if t.elapsed() > opts.startup_timeout {
                let mut what = Vec::new();
                if !missing.is_empty() {
                    what.push(format!("the agents of robots {}", list(&missing)));
                }
                if !leader_ok {
                    what.push("the leader".to_string());
                }
                bail!(
                    "after {:.0} s still waiting for {} of run `{}`: start them with `agent --run {} --id <i>` (and `leader --run {} --scenario …`), or use scripts/spawn.sh",
                    opts.startup_timeout.as_secs_f64(),
                    what.join(" and "),
                    opts.run,
                    opts.run,
                    opts.run
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(MultiProcess {
            law: WireLaw::from(&sc.law),
            ports,
            agents,
            by_event,
            signalled: Vec::new(),
            events: Vec::new(),
            pacing: pacing::Pacing::default(),
            leader_requested: None,
            leader_state: None,
            leader_alive: true,
            leader_silence: leader::Silence::default(),
            leader_pid: None,
            known_pids: registry::KnownPids::default(),
            leader_misses: 0,
            rejected_torques: 0,
            refused_claims: 0,
            last_listing: None,
            startup: t.elapsed(),
            steps: 0,
            live: Live {
                total: sc.n(),
                ..Default::default()
            },
            latency: LatencyRecorder::new(
                opts.timing.name(),
                &opts.window.to_string(),
                &sc.ids,
                match &opts.latency_dir {
                    Some(d) => Some(crate::latency::csv_file(&d.join("latency.csv"))?),
                    None => None,
                },
            ),
            opts,
            _registry: guard,
        })
    }

    /// Counters for a progress display.
    pub fn live(&self) -> Live {
        self.live.clone()
    }

    fn event(&mut self, w: &World, kind: &str, robot: Option<u32>, detail: String) {
        self.events.push(Event {
            step: w.k,
            t: crate::report::Stamp::new(w.t(), w.scenario.step),
            kind: kind.to_string(),
            robot,
            detail,
        });
    }

    fn request_leader(&mut self, w: &World, k: u64) -> Result<()> {
        if !self.ports.has_leader() || self.leader_requested == Some(k) || k > w.scenario.steps {
            return Ok(());
        }
        self.ports.send_leader_request(LeaderRequest {
            step: k,
            sender: WORLD_ID,
            command: command::STEP,
            t: w.scenario.time(k),
            t_publish_ns: monotonic_ns(),
        })?;
        self.leader_requested = Some(k);
        Ok(())
    }

    /// Takes the leader's messages; true when the state of step k is in hand.
    fn take_leader(&mut self, w: &World, k: u64) -> Result<bool> {
        let mut got = None;
        let mut pid = None;
        self.ports.drain_leader(|m| {
            pid = Some(m.pid);
            if m.step == k {
                got = Some(m.state);
            }
        })?;
        if let Some(p) = pid {
            self.leader_pid = Some(p);
            if !self.leader_alive && pid_alive(p) {
                self.leader_alive = true;
                // a restarted leader answers whatever step it is asked
                self.leader_requested = None;
                self.event(w, "leader_rejoined", None, format!("pid {p}"));
                self.request_leader(w, k)?;
            }
        }
        if let Some(s) = got {
            self.leader_state = Some((k, s.into()));
            return Ok(true);
        }
        Ok(matches!(self.leader_state, Some((s, _)) if s == k))
    }

    /// Sends agent `a` the neighbourhood of its robot at t_k.
    fn send_neighbourhood(
        &mut self,
        w: &World,
        a: usize,
        broadcast: Option<[f64; 2]>,
    ) -> Result<()> {
        let ag = &mut self.agents[a];
        let i = ag.robot;
        let bodies = w.neighbourhoods().bodies(i);
        let t_pub = monotonic_ns();
        ag.sent_ns = Some(t_pub);
        let header = NeighbourhoodHeader {
            step: w.k,
            sender: WORLD_ID,
            robot: ag.id,
            command: command::STEP,
            count: bodies.len() as u32,
            t_publish_ns: t_pub,
            t: w.t(),
            own: Body::of_robot(&w.robots[i]).into(),
            leader_broadcast: broadcast.unwrap_or([0.0, 0.0]),
            has_leader_broadcast: broadcast.is_some() as u32,
            repulsive: w.repulsive(i) as u32,
            links: w.neighbourhoods().links(i) as u32,
            _pad: 0,
            law: self.law,
        };
        self.ports.send_neighbourhood(a, header, bodies)?;
        Ok(())
    }

    /// Sends neighbourhoods from `order[*next..]` while the dispatch window
    /// has room (every one of them once `all` is set). Returns when the
    /// first exchange still holding a place expires, if any.
    fn dispatch(
        &mut self,
        w: &World,
        order: &[usize],
        next: &mut usize,
        all: bool,
        broadcast: Option<[f64; 2]>,
    ) -> Result<Option<u64>> {
        while *next < order.len() {
            let free = if all {
                usize::MAX
            } else {
                let sent = order[..*next].iter().filter_map(|&a| {
                    let ag = &self.agents[a];
                    ag.sent_ns.filter(|_| ag.alive && !ag.answered)
                });
                let room = self.opts.window.room(monotonic_ns(), sent);
                if room.free == 0 {
                    return Ok(room.frees_at);
                }
                room.free
            };
            let end = order.len().min(next.saturating_add(free));
            for &a in &order[*next..end] {
                if self.agents[a].alive && w.active[self.agents[a].robot] {
                    self.send_neighbourhood(w, a, broadcast)?;
                }
            }
            *next = end;
        }
        Ok(None)
    }

    /// Tells the scripts (through the registry) which process is which
    /// robot's, when that changed: they kill by these pids, not by name.
    fn publish_pids(&mut self) {
        let now = registry::KnownPids {
            leader: self.leader_pid,
            agents: self
                .agents
                .iter()
                .filter_map(|a| a.pid.map(|p| (a.id, p)))
                .collect(),
        };
        if now != self.known_pids {
            if let Err(e) = registry::write_pids(&self.opts.run, &now) {
                eprintln!("warning: {e}");
            }
            self.known_pids = now;
        }
    }
}

fn list(ids: &[u32]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Controllers for MultiProcess {
    fn begin_step(&mut self, w: &mut World) -> Result<Option<Body>> {
        let k = w.k;
        self.publish_pids();
        match self.opts.timing {
            Timing::Realtime { period, .. } => self.pacing.begin_at(k, period.as_nanos() as u64),
            Timing::Lockstep => self.pacing.begin_now(),
        }
        self.take_back(w)?;
        let mut refused = Vec::new();
        self.ports.drain_refusals(|r| refused.push(r))?;
        for r in refused {
            let why = match r.reason {
                flock_transport::msg::refusal::UNKNOWN_ID => "no robot of the run has this id",
                flock_transport::msg::refusal::ID_TAKEN => {
                    "a live agent already controls this robot"
                }
                _ => "refused",
            };
            self.refused_claims += 1;
            self.event(
                w,
                "claim_refused",
                Some(r.id),
                format!("{why} (pid {})", r.pid),
            );
        }
        if !self.ports.has_leader() {
            return Ok(None);
        }
        self.request_leader(w, k)?;
        let deadline = match self.opts.timing {
            // the start-up exchange waits for the leader's first state
            _ if self.starting() => Instant::now() + self.opts.startup_timeout,
            // the leader answers within a fraction of the period, or is extrapolated
            Timing::Realtime { period, .. } => Instant::now() + period / 4,
            // a live leader that is stopped must not hold the run for ever
            Timing::Lockstep => Instant::now() + self.opts.answer_timeout,
        };
        let mut last_check = Instant::now();
        while !self.take_leader(w, k)? && self.leader_alive {
            let now = Instant::now();
            if now >= deadline || self.interrupted() {
                break;
            }
            self.ports
                .wait_ready((deadline - now).min(Duration::from_millis(10)), |id| {
                    self.signalled.push(id)
                })?;
            self.signalled.retain(|&id| id != LEADER_ID as usize);
            if last_check.elapsed() > self.opts.stall_check {
                last_check = Instant::now();
                self.check_liveness(w);
            }
        }
        if !matches!(self.leader_state, Some((s, _)) if s == k) && self.leader_alive {
            // late, or gone? a dead pid is cheap to see
            self.check_liveness(w);
        }
        Ok(self.leader_of_step(w, k))
    }

    fn torques(&mut self, w: &mut World, torques: &mut [Torque]) -> Result<()> {
        self.torques_of_step(w, torques)
    }

    fn world_time(&mut self, ns: u64) -> Result<()> {
        self.latency.world_time(ns)
    }

    fn log_files(&mut self) -> Vec<crate::output::BlockFile> {
        self.latency.files()
    }

    fn events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    fn finish(&mut self, w: &World) -> Result<()> {
        self.finish_run(w)
    }

    fn report(&self) -> Option<ProcessReport> {
        Some(self.process_report())
    }
}

impl MultiProcess {
    /// The leader's state at step k once its wait is over (see
    /// [`leader::leader_at`]), counting a miss and an unresponsive leader.
    fn leader_of_step(&mut self, w: &World, k: u64) -> Option<Body> {
        let in_hand = matches!(self.leader_state, Some((s, _)) if s == k);
        if (in_hand || self.leader_alive)
            && self
                .leader_silence
                .step(in_hand, self.opts.unresponsive_after)
        {
            // alive (its pid is) but silent: stopped or hung
            self.leader_alive = false;
            let n = self.opts.unresponsive_after;
            self.event(
                w,
                "leader_unresponsive",
                None,
                format!("no state for {n} steps; extrapolating the leader from its last state"),
            );
        }
        let sc = &w.scenario;
        let last = self.leader_state.map(|(s, b)| (s, sc.time(s), b));
        match leader::leader_at(last, k, sc.time(k), sc.params.d) {
            leader::LeaderAt::InTime(b) => Some(b),
            // dead or late: extrapolated by its own kinematics
            leader::LeaderAt::Extrapolated(b) => {
                self.leader_misses += 1;
                Some(b)
            }
            // never heard of: the scenario's profile at t_k
            leader::LeaderAt::Unknown => {
                self.leader_misses += 1;
                w.leader_profile().map(|p| p.state_at(w.t(), sc.params.d))
            }
        }
    }

    /// Sends every live agent its neighbourhood, takes the torques in
    /// until each answered or the deadline, then holds the missed ones.
    /// Step 0 is the start-up exchange ([`startup`]): no realtime deadline,
    /// the start-up timeout instead of the answer timeout.
    fn torques_of_step(&mut self, w: &mut World, torques: &mut [Torque]) -> Result<()> {
        let k = w.k;
        let broadcast = w.leader_broadcast();
        let t_pub = monotonic_ns();
        let mut order = Vec::with_capacity(self.agents.len());
        for (a, ag) in self.agents.iter_mut().enumerate() {
            ag.answered = false;
            ag.heard = false;
            ag.sent_ns = None;
            if ag.alive && w.active[ag.robot] {
                order.push(a);
            }
        }
        let mut next = 0;
        let mut expiry = self.dispatch(w, &order, &mut next, false, broadcast)?;
        // the leader's next state travels while the agents compute
        if k < w.scenario.steps {
            self.request_leader(w, k + 1)?;
        }
        let deadline = match self.opts.timing {
            Timing::Realtime { .. } if self.starting() => None,
            Timing::Realtime { period, margin } => {
                let scheduled = self.pacing.step_start_ns + (period - margin).as_nanos() as u64;
                Some(scheduled.max(monotonic_ns() + LATE_WINDOW.as_nanos() as u64))
            }
            Timing::Lockstep => None,
        };
        // realtime: from half-way to the deadline on, every remaining agent
        // gets its neighbourhood at once (each keeps time to answer), and
        // the pids of those still pending are looked at once
        let half_way = deadline.map(|d| t_pub + (d.saturating_sub(t_pub)) / 2);
        let mut pids_checked = false;
        let mut pending = order.len();
        let mut last_progress = Instant::now();
        let (step_began, patience) = (Instant::now(), self.patience());
        let mut signalled = std::mem::take(&mut self.signalled);
        while pending > 0 {
            let now = monotonic_ns();
            let past_half = half_way.is_some_and(|t| now >= t);
            if next < order.len() {
                expiry = self.dispatch(w, &order, &mut next, past_half, broadcast)?;
            }
            if past_half && !pids_checked {
                // a dead agent is not waited for to the deadline: its loss
                // is handled inside the step, and the others keep theirs
                pids_checked = true;
                self.check_liveness(w);
                pending = self.pending(w);
                if pending == 0 {
                    break;
                }
            }
            if deadline.is_none() && (step_began.elapsed() > patience || self.interrupted()) {
                // alive but silent (stopped, or answering nonsense): go on
                break;
            }
            if deadline.is_some_and(|d| now >= d) {
                break;
            }
            // at most a slice at a time (lockstep looks at its stall check),
            // never past the deadline: ppoll, not a jiffy-counted timeout;
            // wake up when a place in the window frees by time, and half-way
            let mut until = (now + WAIT_SLICE.as_nanos() as u64).min(deadline.unwrap_or(u64::MAX));
            let window = expiry.filter(|_| next < order.len());
            for t in window.into_iter().chain(half_way.filter(|_| !pids_checked)) {
                until = until.min(t.max(now));
            }
            self.ports
                .wait_ready_until(until, |id| signalled.push(id))?;
            let stalled = last_progress.elapsed() > self.opts.stall_check;
            if stalled {
                // an event may have been merged away: look at everyone pending
                let all = self.agents.iter().filter(|a| a.alive && !a.answered);
                signalled.extend(all.map(|a| a.id as usize));
            }
            for id in signalled.drain(..) {
                let Some(&a) = self.by_event.get(&id) else {
                    continue;
                };
                if !self.agents[a].alive {
                    continue; // its hello is taken at the next step
                }
                if self.take_answer(w, a, deadline, torques)? {
                    pending -= 1;
                    last_progress = Instant::now();
                }
            }
            if stalled && pending > 0 {
                // lockstep (and the start-up) must not hang on a dead agent
                last_progress = Instant::now();
                self.check_liveness(w);
                pending = self.pending(w);
            }
        }
        self.signalled = signalled;
        self.end_exchange(w, torques, t_pub);
        Ok(())
    }
}
