//! `world`: runs a flock (in-process, or as the world process of a
//! multi-process run), generates scenarios, exports logs, cleans up.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use flock_transport::RunName;
use std::path::PathBuf;
use world::output;
use world::{exit, generate};

mod run_cmd;
use run_cmd::{run_cmd, RunArgs};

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
    /// Turn a run's trajectory.zst (--log-format compact) or trajectory.bin
    /// (bincode) into trajectory.csv.
    Export {
        /// The run's output folder.
        dir: PathBuf,
        /// Write <dir>/run.mcap (Foxglove) from the run's files instead.
        #[arg(long)]
        mcap: bool,
    },
    /// Replay a finished run in the browser (play/pause, speed, seek).
    View {
        /// The run's output folder.
        dir: PathBuf,
        /// Where to serve the page (default 127.0.0.1 and a free port).
        #[arg(long, default_value = world::view::DEFAULT_ADDR, value_parser = world::view::parse_addr)]
        addr: std::net::SocketAddr,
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
        /// Print the pid of this robot's agent process, as the world knows
        /// it from the agent's messages (exit 1 when it knows none).
        #[arg(long, requires = "run", value_name = "ID")]
        agent_pid: Option<u32>,
        /// Print the pid of the leader process, as the world knows it.
        #[arg(long, requires = "run")]
        leader_pid: bool,
        /// Only the runs this user started.
        #[arg(long)]
        mine: bool,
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
    /// Remove what dead processes of a run (or of every run) left in shared
    /// memory and in the run registry.
    Clean {
        /// The run name.
        #[arg(long, required_unless_present = "all", conflicts_with = "all")]
        run: Option<String>,
        /// Every run whose world is dead (a live run loses only what its
        /// dead processes left).
        #[arg(long)]
        all: bool,
    },
    /// The write guard of a run (started by `world run`, not by hand): see
    /// `world::output::guard`.
    #[command(hide = true)]
    Guard {
        /// The run's output folder.
        dir: PathBuf,
    },
    /// Run a scenario over many seeds and parameter values (in-process, in
    /// parallel) and write runs.csv and the success rates (rates.csv).
    #[command(args_override_self = true)]
    Sweep(world::sweep::SweepArgs),
}

fn main() {
    let cli = Cli::parse();

    // past RLIMIT_FSIZE a write fails (EFBIG), like on a full disk, instead
    // of killing the world with SIGXFSZ
    // SAFETY: ignoring a signal at start-up, before any thread exists.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    let code = match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            world::exit::code_of(&e)
        }
    };
    std::process::exit(code);
}

/// `world export <dir> --mcap`.
fn export_mcap(dir: &std::path::Path) -> Result<i32> {
    match output::mcap_out::export_mcap(dir) {
        Ok(x) => {
            let [scene, _, metrics, events] = x.messages;
            println!(
                "wrote {} ({scene} scenes, {metrics} metrics, {events} events)",
                x.path.display()
            );
            Ok(exit::OK)
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(if e.is_bad_input() {
                exit::BAD_INPUT
            } else {
                exit::OTHER
            })
        }
    }
}

/// `world view <dir>`: serves the replay until Ctrl-C.
fn view(dir: &std::path::Path, addr: std::net::SocketAddr) -> Result<i32> {
    flock_transport::signal::install();
    let announce = |a| {
        eprintln!(
            "world: replay of {} at http://{a}/ (Ctrl-C to stop)",
            dir.display()
        )
    };
    match world::view::replay(dir, addr, announce, &flock_transport::signal::requested) {
        Ok(()) => Ok(exit::OK),
        Err(e @ world::view::ViewError::Read(_)) => {
            eprintln!("error: {e}");
            Ok(exit::BAD_INPUT)
        }
        Err(e) => Err(e.into()),
    }
}

fn real_main(cli: Cli) -> Result<i32> {
    match cli.cmd {
        Cmd::Run(a) => run_cmd(a),
        Cmd::Generate { opts, out } => {
            std::fs::write(&out, generate::lattice_toml(&opts))
                .with_context(|| format!("cannot write {}", out.display()))?;
            // check that what we wrote loads
            flock_transport::load_scenario(&out)?;
            println!("wrote {}", out.display());
            Ok(0)
        }
        Cmd::Export { dir, mcap: true } => export_mcap(&dir),
        Cmd::View { dir, addr } => view(&dir, addr),
        Cmd::Export { dir, mcap: false } => match output::export_csv(&dir) {
            Ok(x) => {
                println!("wrote {} ({} steps)", x.path.display(), x.steps);
                Ok(match x.shortfall() {
                    Some(m) => {
                        let log = output::trajectory_log(&dir);
                        eprintln!("error: {}: {m}", log.display());
                        exit::INCOMPLETE
                    }
                    None => exit::OK,
                })
            }
            Err(e) => {
                eprintln!("error: {e}");
                Ok(if e.is_bad_input() {
                    exit::BAD_INPUT
                } else {
                    exit::OTHER
                })
            }
        },
        Cmd::Info {
            scenario,
            ids,
            run_name,
            has_leader,
        } => {
            let sc = flock_transport::load_scenario(&scenario)?;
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
            agent_pid,
            leader_pid,
            mine,
        } => {
            let runs = if mine {
                flock_transport::registry::my_live_runs()
            } else {
                flock_transport::registry::live_runs()
            };
            match run {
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
                    } else if agent_pid.is_some() || leader_pid {
                        let known = RunName::new(&r.run)
                            .map(|n| flock_transport::registry::read_pids(&n))
                            .unwrap_or_default();
                        let pid = match agent_pid {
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
            match world::plot::plot_run_report(&dir, &opts) {
                Ok(p) => {
                    for n in &p.notes {
                        eprintln!("warning: {n}");
                    }
                    println!("wrote {} into {}", p.count(), dir.join("figures").display());
                    Ok(0)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    Ok(2)
                }
            }
        }
        Cmd::Sweep(a) => world::sweep::cli(a),
        Cmd::Guard { dir } => Ok(output::guard::main(&dir)),
        Cmd::Clean { run: None, .. } => {
            let done = flock_transport::cleanup::clean_dead_runs();
            for d in &done {
                println!("{d}");
            }
            if done.is_empty() {
                println!("nothing left by dead processes");
            }
            Ok(0)
        }
        Cmd::Clean { run: Some(run), .. } => {
            let run = match RunName::new(&run) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: --run: {e}");
                    return Ok(exit::BAD_INPUT);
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
            Ok(0)
        }
    }
}
