//! One multi-process run of a bench: the world in this process, an agent
//! process per robot, all cleaned up after.

use crate::common::{bin, tmp, Agents};
use anyhow::{Context, Result};
use flock_transport::{self as fipc, RunName};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use world::dispatch::Window;
use world::engine::World;
use world::multiprocess::{self, AgentSched, LostPolicy, MultiProcess, Timing};
use world::output::{LogOptions, RunOutput, TrajectoryFormat};
use world::run;

/// What a multi-process run measured.
pub struct MpResult {
    pub steps_per_s: f64,
    pub summary: world::observe::Summary,
}

/// Runs `sc` with one agent process per robot under `timing`.
pub fn multi_process(
    sc: flock::Scenario,
    timing: Timing,
    window: Window,
    agent_sched: AgentSched,
    spin: Duration,
    tag: &str,
) -> Result<MpResult> {
    let run = RunName::new(&format!("bench-{}-{tag}", std::process::id()))?;
    // spawn first: processes started after the services exist would inherit their fds
    let agents = spawn_agents(&sc, &run)?;
    let dir = tmp(tag)?;
    let w = World::new(sc);
    let mut ctl = MultiProcess::start(
        &w,
        options(&run, timing, window, agent_sched, spin),
        &|| false,
    )?;
    let mut out = RunOutput::create(
        &dir,
        &w,
        LogOptions {
            format: TrajectoryFormat::Bincode,
            every: 1,
        },
    )?;
    let o = run::run(w, &mut ctl, &mut out, timing.name(), &mut (), &|| false)?;
    drop(ctl);
    wait_agents(agents)?;
    fipc::cleanup::clean_run(&run);
    std::fs::remove_dir_all(&dir).ok();
    Ok(MpResult {
        steps_per_s: o.summary.steps_logged as f64 / o.summary.wall_seconds,
        summary: o.summary,
    })
}

/// An agent process per robot of `sc`, waiting for the world of `run`.
fn spawn_agents(sc: &flock::Scenario, run: &RunName) -> Result<Agents> {
    let agent = bin("agent")?;
    let mut agents = Agents(Vec::new());
    for id in &sc.ids {
        agents.0.push(
            Command::new(&agent)
                .args([
                    "--run",
                    run.as_str(),
                    "--id",
                    &id.to_string(),
                    "--wait-world",
                    "60",
                ])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .spawn()
                .context("starting an agent")?,
        );
    }
    Ok(agents)
}

/// The world's options of a bench run: generous start-up, brake a lost
/// robot, no latency file.
fn options(
    run: &RunName,
    timing: Timing,
    window: Window,
    agent_sched: AgentSched,
    spin: Duration,
) -> multiprocess::Options {
    multiprocess::Options {
        run: run.clone(),
        timing,
        startup_timeout: Duration::from_secs(120),
        stall_check: Duration::from_millis(50),
        lost: LostPolicy::Brake,
        brake_time: 0.5,
        scenario_path: String::new(),
        latency_dir: None,
        answer_timeout: Duration::from_secs(1),
        unresponsive_after: 20,
        batch_agents: agent_sched.batch(timing),
        spin,
        window,
    }
}

/// Gives each agent up to 10 s to end by itself (the world told them),
/// then kills what is left.
fn wait_agents(mut agents: Agents) -> Result<()> {
    for c in &mut agents.0 {
        let end = Instant::now() + Duration::from_secs(10);
        while c.try_wait()?.is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    drop(agents);
    Ok(())
}
