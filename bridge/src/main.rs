//! `bridge world|remote --run <name> …`: one host's bridge of a run.

use clap::{Parser, Subcommand};
use flock_bridge::session::ZenohOptions;
use flock_bridge::{remote_side::RemoteSide, world_side::WorldSide, BridgeError, Log};
use flock_transport::{exit, signal, RunName};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "bridge",
    version,
    about = "Carries a run's services between hosts over Zenoh: agents on another host run unchanged",
    after_help = "Example, two hosts:\n  on the world's host (10.0.0.1):  bridge world --run r1 --listen tcp/0.0.0.0:7447\n  on the other host:               bridge remote --run r1 --connect tcp/10.0.0.1:7447\n                                   agent --run r1 --id 6 --wait\n"
)]
struct Cli {
    #[command(subcommand)]
    side: Side,
}

#[derive(Subcommand)]
enum Side {
    /// On the world's host: take the place of the robots whose agents are on other hosts.
    World {
        #[command(flatten)]
        common: Common,
    },
    /// On another host: offer the run's services to the agents here.
    Remote {
        #[command(flatten)]
        common: Common,
    },
}

#[derive(clap::Args)]
struct Common {
    /// Run name of the flock (the world's --run).
    #[arg(long)]
    run: String,
    /// Seconds to wait for the world (world side) or for the world's bridge (remote side).
    #[arg(long, default_value_t = 60.0, value_parser = flock_transport::cli::seconds)]
    wait: f64,
    /// Say less (only errors).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    zenoh: ZenohOptions,
}

fn main() {
    let cli = Cli::parse();
    let (is_world, c) = match &cli.side {
        Side::World { common } => (true, common),
        Side::Remote { common } => (false, common),
    };
    let tag = if is_world {
        "bridge world"
    } else {
        "bridge remote"
    };
    let code = match run(is_world, c, tag) {
        Ok(()) => exit::OK,
        Err(e) if e.exit_code() == exit::OK => {
            eprintln!("{tag}: stopped by a signal");
            exit::OK
        }
        Err(e) => {
            eprintln!("{tag}: {e}");
            e.exit_code()
        }
    };
    std::process::exit(code);
}

fn run(is_world: bool, c: &Common, tag: &'static str) -> Result<(), BridgeError> {
    signal::install();
    let run = RunName::new(&c.run)?;
    let quiet = c.quiet;
    let log: Log = Box::new(move |m| {
        if !quiet {
            eprintln!("{tag}: {m}");
        }
    });
    let wait = Duration::from_secs_f64(c.wait);
    let session = c.zenoh.open(wait)?;
    log(&format!(
        "Zenoh session {} ({})",
        session.zid(),
        c.zenoh.describe()
    ));
    if is_world {
        WorldSide::start(&run, session, wait, log)?.serve()
    } else {
        let reach = c.zenoh.describe();
        RemoteSide::start(&run, session, wait, &reach, log)?.serve()
    }
}
