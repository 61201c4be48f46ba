//! `agent --run <name> --id <i>`: one robot's controller process.

use clap::Parser;
use std::time::Duration;

#[derive(Parser)]
#[command(
    args_override_self = true,
    name = "agent",
    version,
    about = "One robot's controller: neighbourhood in, wheel torques out"
)]
struct Cli {
    /// Run name of the flock: the world's --run, or the scenario's name when the world was started without one.
    #[arg(long)]
    run: String,
    /// Robot id (from 1).
    #[arg(long)]
    id: u32,
    /// Seconds to wait for the world to appear.
    #[arg(long, default_value_t = 60.0, value_parser = flock::cli::seconds)]
    wait_world: f64,
    /// When the world disappears, wait for a new world of the same run.
    #[arg(long)]
    wait: bool,
    /// Write every neighbour received to this CSV file (what the robot saw).
    #[arg(long)]
    trace: Option<std::path::PathBuf>,
    /// Test only: send non-finite torques (`nan`), torques stamped with a
    /// wrong step (`wrong-step`), or right torques 25 ms late (`slow`) …
    #[arg(long, hide = true, value_parser = parse_misbehave)]
    misbehave: Option<agent::Misbehave>,
    /// … from this step on.
    #[arg(long, hide = true, default_value_t = 0)]
    misbehave_from: u64,
}

fn parse_misbehave(s: &str) -> Result<agent::Misbehave, String> {
    s.parse()
}

fn main() {
    let cli = Cli::parse();
    let run = match flock::ipc::RunName::new(&cli.run) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agent: {e}");
            std::process::exit(2);
        }
    };
    let opts = agent::Options {
        run,
        id: cli.id,
        wait_world: Duration::from_secs_f64(cli.wait_world),
        wait_again: cli.wait,
        trace: cli.trace.clone(),
        misbehave: cli.misbehave.map(|kind| agent::Misbehaviour {
            kind,
            from_step: cli.misbehave_from,
        }),
    };
    match agent::run(&opts) {
        Ok(agent::Exit::Stopped) => {}
        Ok(agent::Exit::Signal) => {
            eprintln!("agent {}: stopped by a signal", cli.id);
        }
        Ok(agent::Exit::WorldGone) => {
            eprintln!(
                "agent {}: the world of run `{}` is gone; exiting",
                cli.id, cli.run
            );
            std::process::exit(3);
        }
        Err(e) => {
            eprintln!("agent {}: {e}", cli.id);
            std::process::exit(match e {
                flock::ipc::IpcError::Refused(_)
                | flock::ipc::IpcError::IncompatibleLayout { .. } => 2,
                _ => 1,
            });
        }
    }
}
