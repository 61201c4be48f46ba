//! `world`: runs a flock (in-process, or as the world process of a
//! multi-process run), generates scenarios, exports logs, cleans up.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use flock::ipc::{signal, RunName};
use std::path::PathBuf;
use std::time::Duration;
use world::dispatch::{self, Window};
use world::multiprocess::{self, LostPolicy, MultiProcess, Timing};
use world::output::{self, LogOptions, TrajectoryFormat};
use world::{engine::World, generate, run};

#[derive(Parser)]
#[command(
    args_override_self = true,
    name = "world",
    version,
    about = "Flocking of non-holonomic robots: the world process"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario and write its output folder.
    #[command(args_override_self = true)]
    Run(RunArgs),
    /// Write a lattice scenario (N robots, seeded headings) for scale runs.
    Generate {
        #[command(flatten)]
        opts: generate::LatticeOptions,
        /// Where to write the scenario file.
        #[arg(long, short)]
        out: PathBuf,
    },
    /// Turn a run's trajectory.bin into trajectory.csv.
    Export {
        /// The run's output folder.
        dir: PathBuf,
    },
    /// Print what a scenario holds: its run name, robot ids, leader (for scripts).
    Info {
        scenario: PathBuf,
        /// Print only the robot ids, space-separated.
        #[arg(long)]
        ids: bool,
        /// Print only the default run name.
        #[arg(long)]
        run_name: bool,
        /// Print only whether there is a leader (yes/no).
        #[arg(long)]
        has_leader: bool,
    },
    /// List the runs whose world is alive, or print facts of one (for scripts).
    Runs {
        /// One run only.
        #[arg(long)]
        run: Option<String>,
        /// Print its robot ids.
        #[arg(long, requires = "run")]
        ids: bool,
        /// Print its scenario file.
        #[arg(long, requires = "run")]
        scenario: bool,
        /// Print whether it has a leader (yes/no).
        #[arg(long, requires = "run")]
        has_leader: bool,
    },
    /// Draw the figures of a run (SVG and PNG) into <dir>/figures/.
    Plot {
        /// The run's output folder.
        dir: PathBuf,
        /// The run's scenario file (default: <dir>/scenario.toml if it exists).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Snapshot times [s], comma-separated; `end` is the last logged step.
        #[arg(long, value_delimiter = ',', default_value = "0,1,5,end")]
        times: Vec<world::plot::SnapshotTime>,
    },
    /// Remove what dead processes of a run left in shared memory.
    Clean {
        /// The run name.
        #[arg(long)]
        run: String,
    },
    /// Run a scenario over many seeds and parameter values (in-process, in
    /// parallel) and write runs.csv and the success rates (rates.csv).
    #[command(args_override_self = true)]
    Sweep(world::sweep::SweepArgs),
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    /// Wait each step for every live agent; as fast as the machine allows.
    Lockstep,
    /// A fixed period against absolute deadlines.
    Realtime,
}

#[derive(clap::Args)]
struct RunArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Run every controller inside this process (no agent processes); the
    /// default when no --mode is given.
    #[arg(long, conflicts_with = "mode")]
    in_process: bool,
    /// Multi-process run: each robot's controller is an `agent` process.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Run name of a multi-process run (default: the scenario's name).
    #[arg(long)]
    run: Option<String>,
    /// Output folder (created; must be empty unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Overwrite a non-empty output folder.
    #[arg(long)]
    force: bool,
    /// Trajectory log format.
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Csv)]
    log_format: TrajectoryFormat,
    /// Log the trajectory every k-th step only (metrics: every step).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    log_every: u64,
    /// No summary on standard output.
    #[arg(long, short)]
    quiet: bool,
    /// Run even if the initial proximity graph is not connected (or the
    /// leader is out of everyone's reach), which breaks the thesis's assumption.
    #[arg(long)]
    allow_disconnected: bool,
    /// Seconds to wait for every agent and the leader to appear.
    #[arg(long, default_value_t = 60.0, value_parser = flock::cli::seconds)]
    startup_timeout: f64,
    /// Draw the figures into <out>/figures/ at the end.
    #[arg(long)]
    plot: bool,
    /// What happens to a robot whose agent is gone: obstacle (brakes to rest
    /// and the others see it by range only, as an obstacle; its links are
    /// dropped), brake (rest, still linked), coast (zero torque) or remove;
    /// default: the scenario's `processes.lost` (itself `obstacle` by default).
    #[arg(long, value_parser = parse_lost)]
    lost: Option<LostPolicy>,
    /// Realtime: milliseconds kept free at the end of each period for the
    /// world's own work (torques must arrive before period − margin).
    #[arg(long, default_value_t = 1.0, value_parser = flock::cli::millis)]
    margin_ms: f64,
    /// How many neighbourhoods are out at once: `all`, or a count. Default:
    /// 4 in realtime runs of up to 100 agents (each agent's round trip stays
    /// near a bare ping-pong), `all` otherwise (lockstep: the fastest; big
    /// realtime flocks: fewest missed deadlines). The trajectory does not
    /// depend on it.
    #[arg(long)]
    window: Option<Window>,
    /// An agent (or the leader) that is alive but misses this many steps in
    /// a row (a stopped or hung process) is declared unresponsive: the lost
    /// policy applies until it answers again. Default: 0.2 s of periods in
    /// realtime (20 steps at 10 ms), 1 in lockstep (one 1 s answer timeout).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    unresponsive_after: Option<u64>,
}

/// The progress bar, fed with the live agents and misses of a multi-process run.
struct LiveBar {
    bar: world::progress::Bar,
    live: Option<multiprocess::Live>,
}

impl run::Progress for LiveBar {
    fn step(&mut self, w: &World) {
        if let Some(l) = &self.live {
            use std::sync::atomic::Ordering::Relaxed;
            self.bar.set_agents(l.agents.load(Relaxed), l.total);
            self.bar.set_misses(l.misses.load(Relaxed));
        }
        self.bar.step(w);
    }
}

fn parse_lost(s: &str) -> Result<LostPolicy, String> {
    match s {
        "obstacle" => Ok(LostPolicy::Obstacle),
        "brake" => Ok(LostPolicy::Brake),
        "coast" => Ok(LostPolicy::Coast),
        "remove" => Ok(LostPolicy::Remove),
        _ => Err(format!(
            "`{s}` is not a policy: obstacle, brake, coast or remove"
        )),
    }
}

fn main() {
    let cli = Cli::parse();
    let code = match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<flock::scenario::ScenarioError>().is_some() {
                2
            } else {
                1
            }
        }
    };
    std::process::exit(code);
}

fn real_main(cli: Cli) -> Result<i32> {
    match cli.cmd {
        Cmd::Run(a) => run_cmd(a),
        Cmd::Generate { opts, out } => {
            std::fs::write(&out, generate::lattice_toml(&opts))
                .with_context(|| format!("cannot write {}", out.display()))?;
            // check that what we wrote loads
            flock::Scenario::load(&out)?;
            println!("wrote {}", out.display());
            Ok(0)
        }
        Cmd::Export { dir } => {
            let p = output::export_csv(&dir)?;
            println!("wrote {}", p.display());
            Ok(0)
        }
        Cmd::Info {
            scenario,
            ids,
            run_name,
            has_leader,
        } => {
            let sc = flock::Scenario::load(&scenario)?;
            let id_list = sc
                .ids
                .iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(" ");
            let run = RunName::from_scenario_name(&sc.name);
            let leader = if sc.leader.is_some() { "yes" } else { "no" };
            if ids {
                println!("{id_list}");
            } else if run_name {
                println!("{run}");
            } else if has_leader {
                println!("{leader}");
            } else {
                println!("name: {}\nrun name: {run}\nalgorithm: {}\nrobots: {}\nids: {id_list}\nleader: {leader}\nobstacles: {}\nsteps: {} of {} s", sc.name, sc.algorithm.number(), sc.n(), sc.obstacles.len(), sc.steps, sc.step);
            }
            Ok(0)
        }
        Cmd::Runs {
            run,
            ids,
            scenario,
            has_leader,
        } => {
            let runs = flock::ipc::registry::live_runs();
            match run {
                None => {
                    for r in &runs {
                        println!(
                            "{} pid {} {} {} robots{}",
                            r.run,
                            r.pid,
                            r.mode,
                            r.robots.len(),
                            if r.leader { " + leader" } else { "" }
                        );
                    }
                    Ok(if runs.is_empty() { 1 } else { 0 })
                }
                Some(name) => {
                    let Some(r) = runs.iter().find(|r| r.run == name) else {
                        eprintln!("no live world of run `{name}`");
                        return Ok(1);
                    };
                    if ids {
                        println!(
                            "{}",
                            r.robots
                                .iter()
                                .map(|i| i.to_string())
                                .collect::<Vec<_>>()
                                .join(" ")
                        );
                    } else if scenario {
                        println!("{}", r.scenario_path);
                    } else if has_leader {
                        println!("{}", if r.leader { "yes" } else { "no" });
                    } else {
                        println!("{}", serde_json::to_string_pretty(r)?);
                    }
                    Ok(0)
                }
            }
        }
        Cmd::Plot {
            dir,
            scenario,
            times,
        } => {
            let opts = world::plot::PlotOptions {
                scenario,
                times,
                ..Default::default()
            };
            match world::plot::plot_run(&dir, &opts) {
                Ok(files) => {
                    println!(
                        "wrote {} figures into {}",
                        files.len(),
                        dir.join("figures").display()
                    );
                    Ok(0)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    Ok(2)
                }
            }
        }
        Cmd::Sweep(a) => world::sweep::cli(a),
        Cmd::Clean { run } => {
            let run = RunName::new(&run)?;
            let done = flock::ipc::cleanup::clean_run(&run);
            for d in &done {
                println!("{d}");
            }
            let left = flock::ipc::cleanup::leftovers(&run);
            if left.is_empty() {
                println!("run `{run}`: nothing left");
            } else {
                println!("run `{run}` still has (live processes?):");
                for l in left {
                    println!("  {l}");
                }
            }
            Ok(0)
        }
    }
}

fn run_cmd(a: RunArgs) -> Result<i32> {
    let scenario = flock::Scenario::load(&a.scenario)?;
    if let Some(problem) = scenario.initial_graph_problem() {
        if a.allow_disconnected {
            eprintln!("warning: {}: {problem}", a.scenario.display());
        } else {
            eprintln!(
                "error: {}: {problem}; pass --allow-disconnected to run it anyway",
                a.scenario.display()
            );
            return Ok(2);
        }
    }
    if a.mode.is_some() && scenario.reading.sampling == flock::scenario::Sampling::Continuous {
        eprintln!(
            "error: {}: reading.sampling = \"continuous\" works in the in-process engine only (--in-process); multi-process runs hold each torque over the step (zoh)",
            a.scenario.display()
        );
        return Ok(2);
    }
    let run_name = match &a.run {
        Some(r) => match RunName::new(r) {
            Ok(n) => n,
            Err(e) => {
                eprintln!("error: --run: {e}");
                return Ok(2);
            }
        },
        None => RunName::from_scenario_name(&scenario.name),
    };
    if let Err(e) = output::prepare_run_dir(&a.out, a.force, Some(&a.scenario)) {
        // bad input too: nothing has run
        eprintln!("error: {e:#}");
        return Ok(2);
    }
    // keep the scenario beside its results (the plots read it) — unless it
    // is that very file (a run repeated in its own folder)
    let copy = a.out.join("scenario.toml");
    if !output::same_file(&a.scenario, &copy) {
        std::fs::copy(&a.scenario, &copy)
            .with_context(|| format!("cannot copy the scenario into {}", a.out.display()))?;
    }
    signal::install();
    let step = scenario.step;
    let world = World::new(scenario);
    let opts = LogOptions {
        format: a.log_format,
        every: a.log_every,
    };
    let mut out = output::RunOutput::create(&a.out, &world, opts)?;
    let mut live = None;
    let (mut ctl, mode): (Box<dyn run::Controllers>, &str) = match a.mode {
        None => (Box::new(run::InProcess), "in-process"),
        Some(m) => {
            let timing = match m {
                Mode::Lockstep => Timing::Lockstep,
                Mode::Realtime => Timing::Realtime {
                    period: Duration::from_secs_f64(step),
                    margin: Duration::from_secs_f64((a.margin_ms / 1000.0).clamp(0.0, step * 0.9)),
                },
            };
            let mp = multiprocess::Options {
                run: run_name.clone(),
                timing,
                startup_timeout: Duration::from_secs_f64(a.startup_timeout),
                stall_check: Duration::from_millis(50),
                lost: a.lost.unwrap_or(world.scenario.file.processes.lost),
                brake_time: world.scenario.file.processes.brake_time,
                latency_dir: Some(a.out.clone()),
                answer_timeout: Duration::from_secs(1),
                unresponsive_after: a
                    .unresponsive_after
                    .unwrap_or_else(|| multiprocess::Options::default_unresponsive_after(timing)),
                window: a
                    .window
                    .unwrap_or_else(|| dispatch::default_window(m == Mode::Realtime, world.n())),
                scenario_path: std::fs::canonicalize(&a.scenario)
                    .unwrap_or_else(|_| a.scenario.clone())
                    .to_string_lossy()
                    .into_owned(),
            };
            out.open_events()?;
            if !a.quiet {
                eprintln!(
                    "world: run `{run_name}` ({}), waiting for {} agents{}",
                    timing.name(),
                    world.n(),
                    if world.scenario.leader.is_some() {
                        " and the leader"
                    } else {
                        ""
                    }
                );
            }
            let ctl = match MultiProcess::start(&world, mp, &signal::requested) {
                Ok(c) => c,
                Err(_) if signal::requested() => {
                    // Ctrl-C before the first step: a clean stop, as later on
                    eprintln!(
                        "world: stopped while waiting for the agents; nothing was simulated ({} holds the empty files)",
                        a.out.display()
                    );
                    return Ok(0);
                }
                Err(e) => return Err(e),
            };
            live = Some(ctl.live());
            (Box::new(ctl), timing.name())
        }
    };
    let mut bar = LiveBar {
        bar: world::progress::Bar::new(a.quiet),
        live,
    };
    let outcome = run::run(
        world,
        ctl.as_mut(),
        &mut out,
        mode,
        &mut bar,
        &signal::requested,
    )?;
    bar.bar.clear();
    drop(ctl);
    if a.plot {
        match world::plot::plot_run(&a.out, &world::plot::PlotOptions::default()) {
            Ok(files) if !a.quiet => println!(
                "  figures: {} files in {}",
                files.len(),
                a.out.join("figures").display()
            ),
            Ok(_) => {}
            Err(e) => eprintln!("warning: the figures could not be drawn: {e}"),
        }
    }
    if !a.quiet {
        print!("{}", run::describe(&outcome.summary));
        println!("  output: {}", a.out.display());
    }
    if let Some(d) = &outcome.summary.diverged {
        eprintln!(
            "error: {d}; the log up to t = {} s is kept in {}",
            outcome.summary.t_end,
            a.out.display()
        );
    }
    Ok(match outcome.exit_code() {
        // an interrupted multi-process run still ends cleanly (SIGINT/SIGTERM)
        130 if a.mode.is_some() => 0,
        c => c,
    })
}
