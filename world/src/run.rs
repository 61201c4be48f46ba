//! The loop of a run: sense → controllers → observe → log → integrate.
//!
//! Who computes the torques is the only thing that differs between the
//! in-process engine and the world process: [`Controllers`].

use crate::engine::Demand;
use crate::engine::World;
use crate::observe::{Event, Observer, ProcessReport, Summary};
use crate::output::RunOutput;
use anyhow::Result;
use flock::body::Body;
use flock::control::command;
use flock::model::Torque;
use std::time::Instant;

/// The source of every robot's torque (and of the leader's state) at a step.
pub trait Controllers {
    /// Start of step k (a realtime world waits for its time here); returns
    /// the leader's state at t_k. Called before sensing.
    /// May change which robots are controlled (a lost agent that is back).
    fn begin_step(&mut self, w: &mut World) -> Result<Option<Body>>;
    /// Fills `torques[i]` for every active robot from the world's
    /// neighbourhoods at t_k. Entries of robots without a fresh torque keep
    /// their previous value (zero-order hold). May remove robots.
    fn torques(&mut self, w: &mut World, torques: &mut [Torque]) -> Result<()>;
    /// The world's own work of the step just done (sensing, metrics,
    /// logging, integration) \[ns\].
    fn world_time(&mut self, _ns: u64) -> Result<()> {
        Ok(())
    }
    /// What happened to the processes during the step.
    fn events(&mut self) -> Vec<Event> {
        Vec::new()
    }
    /// Called once after the last step (tell the processes to stop, …).
    fn finish(&mut self, _w: &World) -> Result<()> {
        Ok(())
    }
    /// Figures of the processes, for the summary.
    fn report(&self) -> Option<ProcessReport> {
        None
    }
    /// Files the controllers write a row of at each step (`latency.csv`):
    /// the run writes them out with its own, so that every file ends at
    /// the same step.
    fn log_files(&mut self) -> Vec<crate::output::BlockFile> {
        Vec::new()
    }
}

/// Flocks at least this large have their control laws evaluated on all cores.
pub const PARALLEL_FROM: usize = 512;

/// Every controller called in this process, from the same pure function the
/// agent processes use.
#[derive(Debug, Default)]
pub struct InProcess;

impl Controllers for InProcess {
    fn begin_step(&mut self, w: &mut World) -> Result<Option<Body>> {
        Ok(w.leader_profile()
            .map(|p| p.state_at(w.t(), w.scenario.params.d)))
    }

    fn torques(&mut self, w: &mut World, torques: &mut [Torque]) -> Result<()> {
        let mut demand = std::mem::take(&mut w.demand);
        let law = &w.scenario.law;
        let view = &*w;
        let one = |(i, (tau, d)): (usize, (&mut Torque, &mut Demand))| {
            if view.member(i) {
                let c = command(law, &view.view(i));
                *tau = c.tau;
                *d = Demand::of(&c);
            }
        };
        // each robot's law is independent: big flocks use every core (same bits)
        if torques.len() >= PARALLEL_FROM {
            use rayon::prelude::*;
            torques
                .par_iter_mut()
                .zip(demand.par_iter_mut())
                .enumerate()
                .for_each(one);
        } else {
            torques
                .iter_mut()
                .zip(demand.iter_mut())
                .enumerate()
                .for_each(one);
        }
        w.demand = demand;
        Ok(())
    }
}

/// What a caller sees of a run in progress.
pub trait Progress {
    fn step(&mut self, _w: &World) {}
    /// Step k as logged: its metrics and the events of the step (the live
    /// view). Called after sensing, before [`Progress::step`].
    fn observed(&mut self, _w: &World, _m: &crate::observe::StepMetrics, _events: &[Event]) {}
}

impl Progress for () {}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    pub summary: Summary,
    /// A write that failed and stopped the run (every file ends at the
    /// last step they were all written at; `summary.json` says which).
    pub write_error: Option<String>,
}

impl Outcome {
    /// Exit code of the command ([`crate::exit`]): 0 completed, 3 diverged,
    /// 4 a write failed, 130 interrupted.
    pub fn exit_code(&self) -> i32 {
        if self.write_error.is_some() {
            crate::exit::INCOMPLETE
        } else if self.summary.diverged.is_some() {
            crate::exit::DIVERGED
        } else if !self.summary.completed {
            crate::exit::INTERRUPTED
        } else {
            crate::exit::OK
        }
    }
}

/// Runs the world to its end (or its divergence, or `stop`).
pub fn run(
    mut world: World,
    ctl: &mut dyn Controllers,
    out: &mut RunOutput,
    mode: &str,
    progress: &mut dyn Progress,
    stop: &dyn Fn() -> bool,
) -> Result<Outcome> {
    let start = Instant::now();
    let mut obs = Observer::new(&world, mode);
    let mut torques: Vec<Torque> = vec![[0.0, 0.0]; world.n()];
    let collision_distance = 2.0 * world.scenario.params.body_radius();
    out.join(ctl.log_files());
    let result = (|| -> Result<()> {
        loop {
            // every file holds the steps before this one: written out
            // together when due, then the summary of them
            obs.summary.wall_seconds = start.elapsed().as_secs_f64();
            out.commit(&obs.summary, false)?;
            if let Some(l) = ctl.begin_step(&mut world)? {
                world.set_leader(l);
            }
            let t_a = Instant::now();
            world.sense(|i, j, d| obs.pair(i, j, d, collision_distance));
            let sensing = t_a.elapsed();
            ctl.torques(&mut world, &mut torques)?;
            let t_c = Instant::now();
            let events = ctl.events();
            for e in &events {
                *obs.summary.events.entry(e.kind.clone()).or_default() += 1;
                out.event(e)?;
            }
            if let Some(d) = world.check_torques(&torques) {
                obs.diverged(d);
                return Ok(());
            }
            let m = obs.observe(&world);
            obs.commands(&world, &torques);
            out.step(&world, &torques, &m)?;
            progress.observed(&world, &m, &events);
            progress.step(&world);
            if world.finished() {
                ctl.world_time((sensing + t_c.elapsed()).as_nanos() as u64)?;
                obs.summary.completed = true;
                return Ok(());
            }
            if stop() {
                ctl.world_time((sensing + t_c.elapsed()).as_nanos() as u64)?;
                return Ok(());
            }
            let integrated = world.integrate(&torques);
            ctl.world_time((sensing + t_c.elapsed()).as_nanos() as u64)?;
            if let Err(d) = integrated {
                obs.diverged(d);
                return Ok(());
            }
        }
    })();
    // whatever happened, keep what was simulated
    obs.summary.wall_seconds = start.elapsed().as_secs_f64();
    if let Some(e) = out.failure() {
        // the run stopped at the last step every file holds: not an error
        // of the run, an outcome (exit code 4); the summary first, into
        // the room kept for it, then the processes are told to stop
        let write_error = Some(e.to_string());
        obs.summary.processes = ctl.report();
        if let Err(e) = out.finish(&obs.summary) {
            eprintln!("warning: {e:#}");
        }
        if let Err(e) = ctl.finish(&world) {
            eprintln!("warning: {e:#}");
        }
        obs.summary.completed = false;
        return Ok(Outcome {
            summary: obs.summary,
            write_error,
        });
    }
    let fin = ctl.finish(&world);
    obs.summary.processes = ctl.report();
    out.finish(&obs.summary)?;
    if let Some(e) = out.failure() {
        // the last write failed
        obs.summary.completed = false;
        return Ok(Outcome {
            write_error: Some(e.to_string()),
            summary: obs.summary,
        });
    }
    result?;
    fin?;
    Ok(Outcome {
        summary: obs.summary,
        write_error: None,
    })
}

/// A short human summary of a run.
pub fn describe(s: &Summary) -> String {
    let t = |x: Option<f64>| {
        x.map_or("all below 0.01: not reached".to_string(), |v| {
            format!("all below 0.01 from {v:.2} s")
        })
    };
    let mut o = String::new();
    use std::fmt::Write;
    let status = if let Some(d) = &s.diverged {
        format!("DIVERGED: {d}")
    } else if s.completed {
        "completed".into()
    } else {
        "stopped early".into()
    };
    writeln!(
        o,
        "{} (algorithm {}, {} robots, {}): {status}, t_end = {:.2} s, {} steps logged in {:.2} s wall",
        s.scenario, s.algorithm, s.robots, s.mode, s.t_end, s.steps_logged, s.wall_seconds
    )
    .ok();
    writeln!(
        o,
        "  connectivity: min C(t) = {:.3}; G(0) edges kept: {} ({} edges)",
        s.min_connectivity,
        if s.g0_kept { "yes" } else { "NO" },
        s.g0_edges
    )
    .ok();
    // a clearance only when there is an obstacle; a distance only when
    // there are two robots
    let mut near = Vec::new();
    if let Some(d) = s.min_pair_distance {
        near.push(format!("min pair distance {d:.4} m"));
    }
    if let Some(c) = s.min_obstacle_clearance {
        near.push(format!("min obstacle clearance {c:.4} m"));
    }
    writeln!(
        o,
        "  collisions: {}{}; max cohesive radius {:.3} m",
        s.collisions,
        if near.is_empty() {
            String::new()
        } else {
            format!(" ({})", near.join(", "))
        },
        s.max_cohesive_radius
    )
    .ok();
    if let Some(c) = s.final_consensus {
        writeln!(
            o,
            "  consensus: final errors v {:.2e}, ω {:.2e}, θ {:.2e}; {}",
            c.v,
            c.omega,
            c.theta,
            t(s.consensus_time)
        )
        .ok();
    }
    if let Some(c) = s.final_leader_consensus {
        writeln!(
            o,
            "  against the leader: v {:.2e}, ω {:.2e}, θ {:.2e}; {}",
            c.v,
            c.omega,
            c.theta,
            t(s.leader_consensus_time)
        )
        .ok();
    }
    let count = |n: u64, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
    let d = &s.demand;
    let peak = |p: Option<crate::observe::Peak>, unit: &str| {
        p.map_or("—".to_string(), |p| {
            format!(
                "{:.4} {unit} (robot {}, t = {:.2} s)",
                p.value, p.robot, p.t
            )
        })
    };
    writeln!(
        o,
        "  the law demanded: peak |u| {}; peak wheel torque {}; the safeguard acted at {} ({})",
        peak(d.peak_acceleration, "m/s²"),
        peak(d.peak_torque, "N·m"),
        count(d.safeguard_steps, "step"),
        count(d.safeguard_robot_steps, "robot-step")
    )
    .ok();
    if let Some(p) = &s.processes {
        writeln!(
            o,
            "  processes ({}, run `{}`): {} agents, start-up {:.2} s, deadline misses {} ({:.3} % of agent-steps) at {} of {} steps, leader extrapolated {} times, max start jitter {:.2} ms",
            p.timing,
            p.run,
            p.agents,
            p.startup_seconds,
            p.deadline_misses,
            100.0 * p.deadline_miss_rate,
            p.steps - p.steps_meeting_deadline.min(p.steps),
            p.steps,
            p.leader_misses,
            p.max_start_jitter_ms
        )
        .ok();
    }
    if let Some(p) = s
        .processes
        .as_ref()
        .filter(|p| !p.never_controlled.is_empty())
    {
        let ids: Vec<String> = p.never_controlled.iter().map(|i| i.to_string()).collect();
        writeln!(
            o,
            "  NOT CONTROLLED: robots {} never had a torque of their agent applied",
            ids.join(", ")
        )
        .ok();
    }
    if !s.events.is_empty() {
        let ev: Vec<String> = s.events.iter().map(|(k, n)| format!("{k} {n}")).collect();
        writeln!(o, "  events: {}", ev.join(", ")).ok();
    }
    if let Some(p) = &s.processes {
        if !p.latency.is_empty() {
            let rep = crate::latency::LatencyReport {
                timing: p.timing.clone(),
                dispatch_window: p.dispatch_window.clone(),
                steps: p.steps,
                steps_meeting_deadline: p.steps_meeting_deadline,
                run: p.latency.clone(),
                per_agent: Default::default(),
            };
            o.push_str(&crate::latency::table(&rep));
        }
    }
    o
}
