//! `agent --run <name> --id <i>`: one robot's controller process.

use clap::Parser;
use flock_transport::exit;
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
    #[arg(long, default_value_t = 60.0, value_parser = flock_transport::cli::seconds)]
    wait_world: f64,
    /// When the world disappears, wait for a new world of the same run.
    #[arg(long)]
    wait: bool,
    /// Write every neighbour received to this CSV file (what the robot saw).
    #[arg(long)]
    trace: Option<std::path::PathBuf>,
    /// Test only (feature `test-hooks`): send non-finite torques (`nan`), torques stamped with a
    /// wrong step (`wrong-step`), right torques 25 ms late (`slow`), one right torque 300 ms late
    /// (`slow-once`, at the step of --misbehave-from only), or exit right after the hello
    /// (`exit-after-hello`) …
    #[cfg(feature = "test-hooks")]
    #[arg(long, hide = true, value_parser = parse_misbehave)]
    misbehave: Option<agent::Misbehave>,
    /// … from this step on.
    #[cfg(feature = "test-hooks")]
    #[arg(long, hide = true, default_value_t = 0)]
    misbehave_from: u64,
}

#[cfg(feature = "test-hooks")]
fn parse_misbehave(s: &str) -> Result<agent::Misbehave, String> {
    s.parse()
}

fn main() {
    let cli = Cli::parse();
    let run = match flock_transport::RunName::new(&cli.run) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("agent: {e}");
            std::process::exit(exit::BAD_INPUT);
        }
    };
    let opts = agent::Options {
        run,
        id: cli.id,
        wait_world: Duration::from_secs_f64(cli.wait_world),
        wait_again: cli.wait,
        trace: cli.trace.clone(),
        #[cfg(feature = "test-hooks")]
        misbehave: cli.misbehave.map(|kind| agent::Misbehaviour {
            kind,
            from_step: cli.misbehave_from,
        }),
    };
    let code = match agent::run(&opts) {
        Ok(agent::Exit::Stopped) => exit::OK,
        Ok(agent::Exit::Signal) => {
            eprintln!("agent {}: stopped by a signal", cli.id);
            exit::OK
        }
        Ok(agent::Exit::WorldGone) => {
            eprintln!(
                "agent {}: the world of run `{}` is gone; exiting",
                cli.id, cli.run
            );
            exit::WORLD_GONE
        }
        Err(e) => {
            eprintln!("agent {}: {e}", cli.id);
            exit::code_of(&e)
        }
    };
    std::process::exit(code);
}
