//! A run with its files: the step pipeline ([`crate::pipeline`]) with the
//! run's output and progress as its hooks, and the run's outcome.

use crate::engine::World;
use crate::observe::Observer;
use crate::output::RunOutput;
use crate::pipeline::{drive, StepHooks};
use crate::report::{Event, StepMetrics, Summary};
use anyhow::Result;
use flock::model::Torque;
use std::time::Instant;

pub use crate::engine::PARALLEL_FROM;
pub use crate::pipeline::{Controllers, InProcess};

/// What a caller sees of a run in progress.
pub trait Progress {
    fn step(&mut self, _w: &World) {}
    /// Step k as logged: its metrics and the events of the step (the live
    /// view). Called after sensing, before [`Progress::step`].
    fn observed(&mut self, _w: &World, _m: &StepMetrics, _events: &[Event]) {}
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

/// The run's watcher of the pipeline: its files, its progress, its stop
/// request.
struct RunHooks<'a> {
    out: &'a mut RunOutput,
    progress: &'a mut dyn Progress,
    stop: &'a dyn Fn() -> bool,
    start: Instant,
}

impl StepHooks for RunHooks<'_> {
    fn before_step(&mut self, summary: &mut Summary) -> Result<()> {
        // every file holds the steps before this one: written out
        // together when due, then the summary of them
        summary.wall_seconds = self.start.elapsed().as_secs_f64();
        Ok(self.out.commit(summary, false)?)
    }

    fn event(&mut self, e: &Event) -> Result<()> {
        self.out.event(e)
    }

    fn observed(
        &mut self,
        w: &World,
        torques: &[Torque],
        m: &StepMetrics,
        events: &[Event],
    ) -> Result<()> {
        self.out.step(w, torques, m)?;
        self.progress.observed(w, m, events);
        self.progress.step(w);
        Ok(())
    }

    fn stop(&self) -> bool {
        (self.stop)()
    }
}

/// Runs the world to its end (or its divergence, or `stop`) through the
/// step pipeline, writing its files.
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
    out.join(ctl.log_files());
    let mut hooks = RunHooks {
        out,
        progress,
        stop,
        start,
    };
    let result = drive(&mut world, ctl, &mut obs, &mut hooks);
    let out = hooks.out;
    // whatever happened, keep what was simulated
    obs.summary.wall_seconds = start.elapsed().as_secs_f64();
    if let Some(e) = out.failure() {
        return Ok(stopped_by_write(
            e.to_string(),
            obs.summary,
            &world,
            ctl,
            out,
        ));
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

/// The run stopped at the last step every file holds: not an error of the
/// run, an outcome (exit code 4); the summary first, into the room kept
/// for it, then the processes are told to stop.
fn stopped_by_write(
    write_error: String,
    mut summary: Summary,
    world: &World,
    ctl: &mut dyn Controllers,
    out: &mut RunOutput,
) -> Outcome {
    summary.processes = ctl.report();
    if let Err(e) = out.finish(&summary) {
        eprintln!("warning: {e:#}");
    }
    if let Err(e) = ctl.finish(world) {
        eprintln!("warning: {e:#}");
    }
    summary.completed = false;
    Outcome {
        summary,
        write_error: Some(write_error),
    }
}

/// A short human summary of a run.
pub fn describe(s: &Summary) -> String {
    let mut o = String::new();
    describe_outcome(&mut o, s);
    describe_contacts(&mut o, s);
    describe_consensus(&mut o, s);
    describe_demand(&mut o, s);
    describe_communication(&mut o, s);
    describe_processes(&mut o, s);
    if !s.events.is_empty() {
        use std::fmt::Write;
        let ev: Vec<String> = s.events.iter().map(|(k, n)| format!("{k} {n}")).collect();
        writeln!(o, "  events: {}", ev.join(", ")).ok();
    }
    describe_latency(&mut o, s);
    o
}

/// The run's outcome and its connectivity.
fn describe_outcome(o: &mut String, s: &Summary) {
    use std::fmt::Write;
    let status = if let Some(d) = &s.diverged {
        format!("DIVERGED: {d}")
    } else if s.completed {
        // not a run of every robot under its law when some never was
        match s.processes.as_ref().map(|p| &p.never_controlled) {
            Some(ids) if !ids.is_empty() => format!(
                "completed, but robots {} never controlled",
                ids.iter()
                    .map(|i| i.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            _ => "completed".into(),
        }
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
}

/// Collisions, the closest approaches, the cohesive radius.
fn describe_contacts(o: &mut String, s: &Summary) {
    use std::fmt::Write;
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
}

/// The final consensus errors and when they settled.
fn describe_consensus(o: &mut String, s: &Summary) {
    use std::fmt::Write;
    let t = |x: Option<f64>| {
        x.map_or("all below 0.01: not reached".to_string(), |v| {
            format!("all below 0.01 from {v:.2} s")
        })
    };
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
}

/// What the law demanded, and the safeguard.
fn describe_demand(o: &mut String, s: &Summary) {
    use std::fmt::Write;
    let count = |n: u64, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
    let d = &s.demand;
    let peak = |p: Option<crate::report::Peak>, unit: &str| {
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
}

/// `[communication]`, when on: what robots received (docs/model.md §11).
fn describe_communication(o: &mut String, s: &Summary) {
    use std::fmt::Write;
    if let Some(c) = &s.communication {
        writeln!(o, "  {}", c.describe()).ok();
    }
}

/// A multi-process run's timing, and robots never controlled.
fn describe_processes(o: &mut String, s: &Summary) {
    use std::fmt::Write;
    if let Some(p) = &s.processes {
        writeln!(
            o,
            "  processes ({}, run `{}`): {} agents, start-up {:.2} s, deadline misses {} ({:.3} % of agent-steps) at {} of {} steps, leader passed over {} times, max start jitter {:.2} ms",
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
}

/// A multi-process run's control-loop latency table.
fn describe_latency(o: &mut String, s: &Summary) {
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
}
