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
mod dispatch;
mod exchange;
#[cfg(test)]
mod fake;
mod finish;
mod leader;
mod leader_link;
mod liveness;
mod pacing;
mod ports;
mod roster;
mod startup;
#[cfg(test)]
mod tests;

use ports::Ports;

use crate::dispatch::Window;
use crate::engine::World;
use crate::latency::LatencyRecorder;
use crate::pipeline::Controllers;
use crate::report::{Event, ProcessReport};
use anyhow::{Context, Result};
use flock::body::Body;
use flock::model::Torque;
use flock_transport::msg::WireLaw;
use flock_transport::ports::WorldPorts;
use flock_transport::registry::{self, WorldRecord};
use flock_transport::RunName;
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
    /// Put every agent process in the `SCHED_BATCH` scheduling class when
    /// its pid is first seen ([`AgentSched`] decides; lockstep by default).
    pub batch_agents: bool,
    /// Lockstep: how long the world keeps looking for the answers before
    /// it sleeps until woken, and the agents for their next neighbourhood
    /// (the CPU yielded between looks); zero: each sleeps at once
    /// ([`Options::default_spin`]).
    pub spin: Duration,
}

/// The default spin of a lockstep run ([`Options::default_spin`]): per
/// agent, and its bounds.
const SPIN_PER_AGENT: Duration = Duration::from_micros(15);
const SPIN_MIN: Duration = Duration::from_micros(300);
const SPIN_MAX: Duration = Duration::from_micros(3000);

/// The scheduling class of the agent processes (`world run --agent-sched`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AgentSched {
    /// Batch in lockstep (the world wakes N agents per step and, with
    /// normal scheduling, is preempted by each it wakes), normal in
    /// realtime (an agent's wake-up latency is its deadline).
    Auto,
    /// `SCHED_BATCH` for every agent.
    Batch,
    /// The class the agent was started with.
    Normal,
}

impl AgentSched {
    /// Whether agents go into the batch class under this timing.
    pub fn batch(self, timing: Timing) -> bool {
        match self {
            AgentSched::Auto => timing == Timing::Lockstep,
            AgentSched::Batch => true,
            AgentSched::Normal => false,
        }
    }
}

impl Options {
    /// The default spin ([`Options::spin`]) for `n` agents: none in
    /// realtime (a spinning agent takes the CPU from the others within
    /// their deadline); in lockstep about the time between an agent's
    /// answer and its next neighbourhood, which grows with the flock:
    /// 15 µs per agent, within 300 µs … 3 ms (the best of 0, 100, 300,
    /// 1,000 and 3,000 µs measured at N = 10, 50 and 200, BENCHMARKS.md).
    pub fn default_spin(timing: Timing, n: usize) -> Duration {
        match timing {
            Timing::Realtime { .. } => Duration::ZERO,
            Timing::Lockstep => (SPIN_PER_AGENT * n as u32).clamp(SPIN_MIN, SPIN_MAX),
        }
    }

    /// The spin in the agents' neighbourhood header \[µs\].
    pub(super) fn spin_us(&self) -> u32 {
        u32::try_from(self.spin.as_micros()).unwrap_or(u32::MAX)
    }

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

/// Every controller is an agent process.
pub struct MultiProcess {
    ports: Box<dyn Ports>,
    opts: Options,
    law: WireLaw,
    /// Each robot's own law, by index (docs/model.md §10); empty when
    /// every robot's is `law`.
    laws: Vec<WireLaw>,
    roster: roster::Roster,
    leader: leader_link::LeaderLink,
    counters: Counters,
    events: Vec<Event>,
    pacing: pacing::Pacing,
    /// Last time the node listing of the start-up ran ([`startup`]).
    last_listing: Option<Instant>,
    latency: LatencyRecorder,
    live: Live,
    registry: roster::Registry,
}

/// The run's figures that only go up, for the summary.
#[derive(Debug, Default)]
struct Counters {
    /// Torques refused: for another step (late ones included) or not finite.
    rejected_torques: u64,
    /// Processes refused (unknown id, id taken) that reported it.
    refused_claims: u64,
    /// Steps exchanged (step 0, the start-up exchange, included).
    steps: u64,
    /// How long the processes took to be there.
    startup: Duration,
}

/// Counters a progress display can read while the run goes.
#[derive(Debug, Clone, Default)]
pub struct Live {
    pub agents: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    pub misses: std::sync::Arc<std::sync::atomic::AtomicU64>,
    pub total: usize,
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
        startup::warn_open_files(sc.n());
        let rec = WorldRecord::with_path(
            &opts.run,
            sc.ids.clone(),
            sc.leader.is_some(),
            opts.timing.name(),
            &sc.name,
            &opts.scenario_path,
        );
        registry::claim(&rec)?;
        let guard = roster::RegistryGuard(opts.run.clone());
        // the most neighbours a robot can have: every other robot, the
        // leader and every β-agent
        let max_nb = (sc.n() - 1) + 1 + sc.obstacles.len();
        let ports = WorldPorts::create(&opts.run, &sc.ids, sc.leader.is_some(), max_nb.min(256))
            .context("creating the run's services")?;
        let t = Instant::now();
        startup::wait_for_processes(&ports, &opts, stop)?;
        let mut mp = Self::with_ports(w, opts, Box::new(ports), t.elapsed())?;
        mp.registry.guard = Some(guard);
        Ok(mp)
    }

    /// The world's side of a run over `ports` whose processes are there
    /// (after `startup`), with no registry entry.
    fn with_ports(
        w: &World,
        opts: Options,
        ports: Box<dyn Ports>,
        startup: Duration,
    ) -> Result<Self> {
        let sc = &w.scenario;
        let csv = match &opts.latency_dir {
            Some(d) => Some(crate::latency::csv_file(&d.join("latency.csv"))?),
            None => None,
        };
        let window = opts.window.to_string();
        Ok(MultiProcess {
            law: WireLaw::from(&sc.law),
            laws: sc.laws.iter().map(WireLaw::from).collect(),
            ports,
            roster: roster::Roster::new(&sc.ids),
            leader: leader_link::LeaderLink::default(),
            counters: Counters {
                startup,
                ..Default::default()
            },
            events: Vec::new(),
            pacing: pacing::Pacing::default(),
            last_listing: None,
            live: Live {
                total: sc.n(),
                ..Default::default()
            },
            latency: LatencyRecorder::new(opts.timing.name(), &window, &sc.ids, csv),
            opts,
            registry: roster::Registry {
                guard: None,
                known_pids: registry::KnownPids::default(),
            },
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
        self.ports.drain_refusals(&mut |r| refused.push(r))?;
        for r in refused {
            let why = match r.reason {
                flock_transport::msg::refusal::UNKNOWN_ID => "no robot of the run has this id",
                flock_transport::msg::refusal::ID_TAKEN => {
                    "a live agent already controls this robot"
                }
                _ => "refused",
            };
            self.counters.refused_claims += 1;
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
        self.wait_leader(w, k)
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
