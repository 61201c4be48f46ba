//! The one step pipeline of every run: sense → controllers → integrate →
//! observe.
//!
//! `world run` (in-process or multi-process), every row of `world sweep`
//! and the benchmarks step the world through [`drive`]; what differs is
//! who computes the torques ([`Controllers`]: this process, or the agent
//! processes of [`crate::multiprocess`]) and who watches the steps
//! ([`StepHooks`]: the run's files and progress, or nothing in a sweep),
//! the way a physics pipeline takes its event handlers. A sweep row and a
//! run are therefore the same code, not a copy of it.

use crate::engine::{Demand, World, PARALLEL_FROM};
use crate::observe::Observer;
use crate::report::{Event, ProcessReport, StepMetrics, Summary};
use anyhow::Result;
use flock::body::Body;
use flock::control::command_at;
use flock::model::Torque;
use flock::scenario::{Sampling, Scenario};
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
        let view = &*w;
        let one = |(i, (tau, d)): (usize, (&mut Torque, &mut Demand))| {
            if view.member(i) {
                let law = view.scenario.law_of(i);
                let c = command_at(law, &view.view(i), view.heading(i));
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

/// What watches the steps of a run: the run's files, its progress bar, its
/// stop request. Every hook does nothing by default, which is a sweep row.
pub trait StepHooks {
    /// Before step k begins: every step before it is done (`world run`
    /// commits its files and the summary of them here, with its wall time).
    fn before_step(&mut self, _summary: &mut Summary) -> Result<()> {
        Ok(())
    }
    /// One event of the processes during step k.
    fn event(&mut self, _e: &Event) -> Result<()> {
        Ok(())
    }
    /// Step k as observed: the world at t_k, the torques applied over the
    /// step, its metrics and its events.
    fn observed(
        &mut self,
        _w: &World,
        _torques: &[Torque],
        _m: &StepMetrics,
        _events: &[Event],
    ) -> Result<()> {
        Ok(())
    }
    /// Whether to stop after the step just observed (an interrupt).
    fn stop(&self) -> bool {
        false
    }
}

/// Nobody watching: a sweep row, a benchmark.
impl StepHooks for () {}

/// Why a scenario cannot run with agent processes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MultiProcessRefusal {
    #[error(
        "reading.sampling = \"continuous\" re-evaluates the control law in every RK4 stage, \
         which only the in-process engine can do (--in-process); multi-process runs hold \
         each torque over the step (sampling = \"zoh\")"
    )]
    ContinuousSampling,
}

/// The one check of what a multi-process run cannot do: continuous-time
/// control needs the law inside the integrator, so only in this process.
pub fn multi_process_allowed(sc: &Scenario) -> Result<(), MultiProcessRefusal> {
    match sc.reading.sampling {
        Sampling::Zoh => Ok(()),
        Sampling::Continuous => Err(MultiProcessRefusal::ContinuousSampling),
    }
}

/// How a step ended the loop, if it did.
enum Next {
    Step,
    Done,
}

/// Steps `world` to its end (or its divergence, or the hooks' stop),
/// folding every step into `obs`. The summary's `completed` and
/// `diverged` say how it ended; an `Err` is a failure of the controllers
/// or of a hook.
pub fn drive(
    world: &mut World,
    ctl: &mut dyn Controllers,
    obs: &mut Observer,
    hooks: &mut dyn StepHooks,
) -> Result<()> {
    let mut torques: Vec<Torque> = vec![[0.0, 0.0]; world.n()];
    loop {
        hooks.before_step(&mut obs.summary)?;
        if let Next::Done = step(world, ctl, obs, hooks, &mut torques)? {
            return Ok(());
        }
    }
}

/// One step k: begin (the leader's state) → sense → controllers → check →
/// observe → end? → integrate to t_k+1.
fn step(
    world: &mut World,
    ctl: &mut dyn Controllers,
    obs: &mut Observer,
    hooks: &mut dyn StepHooks,
    torques: &mut [Torque],
) -> Result<Next> {
    let collision_distance = 2.0 * world.scenario.params.body_radius();
    if let Some(l) = ctl.begin_step(world)? {
        world.set_leader(l);
    }
    let t_a = Instant::now();
    world.sense(|i, j, d| obs.pair(i, j, d, collision_distance));
    let sensing = t_a.elapsed();
    ctl.torques(world, torques)?;
    let t_c = Instant::now();
    let own_time = |t_c: Instant| (sensing + t_c.elapsed()).as_nanos() as u64;
    let events = ctl.events();
    for e in &events {
        *obs.summary.events.entry(e.kind.clone()).or_default() += 1;
        hooks.event(e)?;
    }
    if let Some(d) = world.check_torques(torques) {
        obs.diverged(d);
        return Ok(Next::Done);
    }
    let m = obs.observe(world);
    obs.commands(world, torques);
    hooks.observed(world, torques, &m, &events)?;
    if world.finished() || hooks.stop() {
        ctl.world_time(own_time(t_c))?;
        obs.summary.completed = world.finished();
        return Ok(Next::Done);
    }
    let integrated = world.integrate(torques);
    ctl.world_time(own_time(t_c))?;
    if let Err(d) = integrated {
        obs.diverged(d);
        return Ok(Next::Done);
    }
    Ok(Next::Step)
}

/// Runs the world to its end with the in-process controllers and returns
/// its summary, writing no file: the pipeline with nobody watching (a
/// sweep row). `world/tests/sweep.rs` checks that it equals the summary of
/// the same `world run --in-process`.
pub fn run_summary(mut world: World) -> Result<Summary> {
    let start = Instant::now();
    let mut obs = Observer::new(&world, "in-process");
    drive(&mut world, &mut InProcess, &mut obs, &mut ())?;
    obs.summary.wall_seconds = start.elapsed().as_secs_f64();
    Ok(obs.summary)
}
