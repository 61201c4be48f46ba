//! `world`: runs a flock (in-process, or as the world process of a
//! multi-process run), generates scenarios, exports logs.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use world::output::{self, LogOptions, TrajectoryFormat};
use world::{engine::World, generate, run, signal};

#[derive(Parser)]
#[command(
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
}

#[derive(clap::Args)]
struct RunArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Run every controller inside this process (no agent processes).
    #[arg(long)]
    in_process: bool,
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
    #[arg(long, default_value_t = 1)]
    log_every: u64,
    /// No summary on standard output.
    #[arg(long, short)]
    quiet: bool,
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
    }
}

fn run_cmd(a: RunArgs) -> Result<i32> {
    let scenario = flock::Scenario::load(&a.scenario)?;
    if !a.in_process {
        anyhow::bail!("only --in-process runs exist in this build");
    }
    output::prepare_dir(&a.out, a.force)?;
    signal::install();
    let world = World::new(scenario);
    let opts = LogOptions {
        format: a.log_format,
        every: a.log_every,
    };
    let mut out = output::RunOutput::create(&a.out, &world, opts)?;
    let outcome = run::run(
        world,
        &mut run::InProcess,
        &mut out,
        "in-process",
        &mut (),
        &signal::requested,
    )?;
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
    Ok(outcome.exit_code())
}
