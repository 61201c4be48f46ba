//! `world`: runs a flock (in-process, or as the world process of a
//! multi-process run), generates scenarios, exports logs, cleans up.

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use world::output;
use world::{exit, generate};

mod commands;
mod plot_cmd;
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
    Info(commands::InfoArgs),
    /// List the runs whose world is alive, or print facts of one (for scripts).
    Runs(commands::RunsArgs),
    /// Draw the figures of a run (SVG and PNG) into <dir>/figures/, the
    /// success rates of a sweep folder against a swept key, or several
    /// sweep folders compared (--compare).
    Plot(plot_cmd::PlotArgs),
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
    #[command(
        args_override_self = true,
        after_help = "On several machines: `--shard K/N` on each, then `world sweep merge <dirs…> --out <dir>` (see `world sweep merge --help`)."
    )]
    Sweep(world::sweep::SweepArgs),
}

fn main() {
    // `world sweep merge <dirs…>` has its own command line (`world sweep`'s
    // first argument is a scenario file)
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let run: Box<dyn FnOnce() -> Result<i32>> = if is_sweep_merge(&args) {
        let m = world::sweep::MergeArgs::parse_from(&args[2..]);
        Box::new(move || world::sweep::merge_cli(m))
    } else {
        let cli = Cli::parse();
        Box::new(move || real_main(cli))
    };

    // past RLIMIT_FSIZE a write fails (EFBIG), like on a full disk, instead
    // of killing the world with SIGXFSZ
    // SAFETY: ignoring a signal at start-up, before any thread exists.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    let code = match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            world::exit::code_of(&e)
        }
    };
    std::process::exit(code);
}

fn is_sweep_merge(args: &[std::ffi::OsString]) -> bool {
    args.get(1).is_some_and(|a| a == "sweep") && args.get(2).is_some_and(|a| a == "merge")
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
        Cmd::Generate { opts, out } => commands::generate(&opts, &out),
        Cmd::Export { dir, mcap: true } => commands::export_mcap(&dir),
        Cmd::View { dir, addr } => view(&dir, addr),
        Cmd::Export { dir, mcap: false } => commands::export_csv(&dir),
        Cmd::Info(a) => commands::info(&a),
        Cmd::Runs(a) => commands::runs(&a),
        Cmd::Plot(a) => Ok(plot_cmd::plot(a)),
        Cmd::Sweep(a) => world::sweep::cli(a),
        Cmd::Guard { dir } => Ok(output::guard::main(&dir)),
        Cmd::Clean { run: None, .. } => Ok(commands::clean_dead_runs()),
        Cmd::Clean { run: Some(run), .. } => Ok(commands::clean_run(&run)),
    }
}
