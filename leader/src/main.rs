//! `leader --scenario <file> [--run <name>]`: the virtual leader's process.

use clap::Parser;
use flock_transport::exit;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
#[command(
    args_override_self = true,
    name = "leader",
    version,
    about = "The virtual leader: publishes its state for each world step"
)]
struct Cli {
    /// The scenario whose [leader] this process plays.
    #[arg(long)]
    scenario: PathBuf,
    /// Run name (default: the scenario's name).
    #[arg(long)]
    run: Option<String>,
    /// Seconds to wait for the world to appear.
    #[arg(long, default_value_t = 60.0, value_parser = flock_transport::cli::seconds)]
    wait_world: f64,
    /// When the world disappears, wait for a new world of the same run.
    #[arg(long)]
    wait: bool,
}

fn main() {
    let cli = Cli::parse();
    let code = match real_main(&cli) {
        Ok(c) => c,
        Err((c, msg)) => {
            eprintln!("leader: {msg}");
            c
        }
    };
    std::process::exit(code);
}

fn real_main(cli: &Cli) -> Result<i32, (i32, String)> {
    let opts = leader::Options::from_scenario(
        &cli.scenario,
        cli.run.as_deref(),
        Duration::from_secs_f64(cli.wait_world),
        cli.wait,
    )
    .map_err(|e| (exit::BAD_INPUT, e))?;
    let run = opts.run.clone();
    match leader::run(&opts) {
        Ok(leader::Exit::WorldGone) => Err((
            exit::WORLD_GONE,
            format!("the world of run `{run}` is gone; exiting"),
        )),
        Ok(leader::Exit::Signal) => {
            eprintln!("leader: stopped by a signal");
            Ok(exit::OK)
        }
        Ok(_) => Ok(exit::OK),
        Err(e) => Err((exit::code_of(&e), e.to_string())),
    }
}
