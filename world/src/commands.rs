//! The small commands of `world`: generate, export (CSV, MCAP), info, runs,
//! clean. Each returns the exit code.

use anyhow::{Context, Result};
use flock_transport::registry::WorldRecord;
use flock_transport::RunName;
use std::path::{Path, PathBuf};
use world::output;
use world::{exit, generate};

/// `world generate`: writes a lattice scenario and checks that it loads.
pub fn generate(opts: &generate::LatticeOptions, out: &Path) -> Result<i32> {
    std::fs::write(out, generate::lattice_toml(opts))
        .with_context(|| format!("cannot write {}", out.display()))?;
    // check that what we wrote loads
    flock_transport::load_scenario(out)?;
    println!("wrote {}", out.display());
    Ok(0)
}

/// `world export <dir>`: trajectory.csv from the run's binary log.
pub fn export_csv(dir: &Path) -> Result<i32> {
    match output::export_csv(dir) {
        Ok(x) => {
            println!("wrote {} ({} steps)", x.path.display(), x.steps);
            Ok(match x.shortfall() {
                Some(m) => {
                    let log = output::trajectory_log(dir);
                    eprintln!("error: {}: {m}", log.display());
                    exit::INCOMPLETE
                }
                None => exit::OK,
            })
        }
        Err(e) => Ok(refused(&e, e.is_bad_input())),
    }
}

/// `world export <dir> --mcap`.
pub fn export_mcap(dir: &Path) -> Result<i32> {
    match output::mcap_out::export_mcap(dir) {
        Ok(x) => {
            let [scene, _, metrics, events] = x.messages;
            println!(
                "wrote {} ({scene} scenes, {metrics} metrics, {events} events)",
                x.path.display()
            );
            Ok(exit::OK)
        }
        Err(e) => Ok(refused(&e, e.is_bad_input())),
    }
}

/// An export refused: the reason printed; bad input (exit 2) or another
/// failure.
fn refused(e: &dyn std::fmt::Display, bad_input: bool) -> i32 {
    eprintln!("error: {e}");
    if bad_input {
        exit::BAD_INPUT
    } else {
        exit::OTHER
    }
}

// `world info`'s command line.
#[derive(clap::Args)]
pub struct InfoArgs {
    pub scenario: PathBuf,
    /// Print only the robot ids, space-separated.
    #[arg(long)]
    pub ids: bool,
    /// Print only the default run name.
    #[arg(long)]
    pub run_name: bool,
    /// Print only whether there is a leader (yes/no).
    #[arg(long)]
    pub has_leader: bool,
}

/// `world info`: what a scenario holds.
pub fn info(a: &InfoArgs) -> Result<i32> {
    let sc = flock_transport::load_scenario(&a.scenario)?;
    let id_list = joined(&sc.ids);
    let run = RunName::from_scenario_name(&sc.name);
    let leader = if sc.leader.is_some() { "yes" } else { "no" };
    if a.ids {
        println!("{id_list}");
    } else if a.run_name {
        println!("{run}");
    } else if a.has_leader {
        println!("{leader}");
    } else {
        let moving = sc.obstacles.iter().filter(|o| o.path.is_some()).count();
        let obstacles = match moving {
            0 => sc.obstacles.len().to_string(),
            m => format!("{} ({m} moving)", sc.obstacles.len()),
        };
        println!("name: {}\nrun name: {run}\nalgorithm: {}\nrobots: {}\nids: {id_list}\nleader: {leader}\nobstacles: {obstacles}\nsteps: {} of {} s", sc.name, sc.algorithm.number(), sc.n(), sc.steps, sc.step);
        println!("{}", communication_line(&sc));
        println!("unlike robots: {}", unlike_line(&sc));
    }
    Ok(0)
}

/// `[communication]` as `world run` prints it, or "communication:
/// perfect" when absent or all zero.
fn communication_line(sc: &flock::Scenario) -> String {
    match &sc.communication {
        None => "communication: perfect".into(),
        Some(c) => world::report::CommunicationReport::of(c).describe(),
    }
}

/// The unlike-robot settings that are on ("no" when every robot is the
/// scenario's and its controller knows it exactly).
fn unlike_line(sc: &flock::Scenario) -> String {
    let Some(m) = &sc.robot_model else {
        return "no".into();
    };
    let mut on = Vec::new();
    if m.own_params > 0 {
        on.push(format!("{} with own parameters", m.own_params));
    }
    if m.own_nominal > 0 {
        on.push(format!("{} with own nominal parameters", m.own_nominal));
    }
    if m.variation.is_some() {
        on.push("seeded variation".into());
    }
    if let Some(x) = &m.mismatch {
        on.push(format!("mismatch {} %", 100.0 * x.relative));
    }
    if let Some(d) = &m.disturbance {
        let kind = match d.kind {
            flock::disturbance::DisturbanceKind::Constant => "constant",
            flock::disturbance::DisturbanceKind::RandomWalk => "random-walk",
            flock::disturbance::DisturbanceKind::Sinusoid => "sinusoidal",
        };
        on.push(format!(
            "{kind} disturbance (≤ {} N, ≤ {} N m)",
            d.force, d.torque
        ));
    }
    if on.is_empty() {
        "no".into()
    } else {
        on.join(", ")
    }
}

/// Robot ids, space-separated.
fn joined(ids: &[u32]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

// `world runs`'s command line.
#[derive(clap::Args)]
pub struct RunsArgs {
    /// One run only.
    #[arg(long)]
    pub run: Option<String>,
    /// Print its robot ids.
    #[arg(long, requires = "run")]
    pub ids: bool,
    /// Print its scenario file.
    #[arg(long, requires = "run")]
    pub scenario: bool,
    /// Print whether it has a leader (yes/no).
    #[arg(long, requires = "run")]
    pub has_leader: bool,
    /// Print the pid of this robot's agent process, as the world knows
    /// it from the agent's messages (exit 1 when it knows none).
    #[arg(long, requires = "run", value_name = "ID")]
    pub agent_pid: Option<u32>,
    /// Print the pid of the leader process, as the world knows it.
    #[arg(long, requires = "run")]
    pub leader_pid: bool,
    /// Only the runs this user started.
    #[arg(long)]
    pub mine: bool,
}

/// `world runs`: the live runs, or facts of one.
pub fn runs(a: &RunsArgs) -> Result<i32> {
    let runs = if a.mine {
        flock_transport::registry::my_live_runs()
    } else {
        flock_transport::registry::live_runs()
    };
    match &a.run {
        None => {
            for r in &runs {
                println!(
                    "{} pid {} uid {} {} {} robots{}",
                    r.run,
                    r.pid,
                    r.uid.map_or("?".into(), |u| u.to_string()),
                    r.mode,
                    r.robots.len(),
                    if r.leader { " + leader" } else { "" }
                );
            }
            Ok(if runs.is_empty() { 1 } else { 0 })
        }
        Some(name) => match runs.iter().find(|r| &r.run == name) {
            Some(r) => one_run(a, r),
            None => {
                eprintln!("no live world of run `{name}`");
                Ok(1)
            }
        },
    }
}

/// `world runs --run <name> [--ids|--scenario|--has-leader|--agent-pid|--leader-pid]`.
fn one_run(a: &RunsArgs, r: &WorldRecord) -> Result<i32> {
    if a.ids {
        println!("{}", joined(&r.robots));
    } else if a.scenario {
        println!("{}", r.scenario_path);
    } else if a.has_leader {
        println!("{}", if r.leader { "yes" } else { "no" });
    } else if a.agent_pid.is_some() || a.leader_pid {
        let known = RunName::new(&r.run)
            .map(|n| flock_transport::registry::read_pids(&n))
            .unwrap_or_default();
        let pid = match a.agent_pid {
            Some(id) => known.agent(id),
            None => known.leader,
        };
        match pid {
            Some(p) => println!("{p}"),
            None => return Ok(1),
        }
    } else {
        println!("{}", serde_json::to_string_pretty(r)?);
    }
    Ok(0)
}

/// `world clean --all`: what dead processes of every run left.
pub fn clean_dead_runs() -> i32 {
    let done = flock_transport::cleanup::clean_dead_runs();
    for d in &done {
        println!("{d}");
    }
    if done.is_empty() {
        println!("nothing left by dead processes");
    }
    0
}

/// `world clean --run <name>`: what the run's dead processes left.
pub fn clean_run(run: &str) -> i32 {
    let run = match RunName::new(run) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: --run: {e}");
            return exit::BAD_INPUT;
        }
    };
    let done = flock_transport::cleanup::clean_run(&run);
    for d in &done {
        println!("{d}");
    }
    let left = flock_transport::cleanup::leftovers(&run);
    if left.is_empty() {
        println!("run `{run}`: nothing left");
    } else {
        println!("run `{run}` still has (live processes?):");
        for l in left {
            println!("  {l}");
        }
    }
    0
}
