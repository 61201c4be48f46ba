//! `flockbench`: the benchmarks of BENCHMARKS.md, printing their figures.
//!
//! ```text
//! flockbench engine   [--n 10,100,1000,10000] [--steps 200] [--reps 3]
//! flockbench lockstep [--n 10,50,100,200] [--steps 1000] [--reps 3] [--window all]
//! flockbench realtime [--n 10,50,100,200] [--seconds 10] [--window all,4]
//! flockbench floor    [--seconds 10] [--json FILE]
//! flockbench report   <latency.json> <floor.json>
//! flockbench losses   [--kills 24] [--every 0.75] [--restart-after 0.3]
//! ```
//! Release builds only make sense (`cargo build --release`); the agent
//! binary must sit next to this one.

mod common;
mod engine;
mod floor;
mod lockstep;
mod losses;
mod multi;
mod pingpong;
mod realtime;
mod report;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use world::dispatch::Window;

#[derive(Parser)]
#[command(
    name = "flockbench",
    about = "Benchmarks of the flocking simulator (print their figures)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// In-process engine: steps/s and cost per robot-step for lattice flocks.
    Engine {
        #[arg(long, value_delimiter = ',', default_value = "10,100,1000,10000")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Repetitions of each measurement (the median is printed).
        #[arg(long, default_value_t = 3, value_parser = at_least_one)]
        reps: usize,
        /// Log the trajectory every k-th step (1 = every step).
        #[arg(long, default_value_t = 1)]
        log_every: u64,
    },
    /// Lockstep multi-process: steps/s, the world's share, ratio to in-process.
    Lockstep {
        #[arg(long, value_delimiter = ',', default_value = "10,50,100,200")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 1000)]
        steps: u64,
        /// Repetitions of each measurement (the median is printed).
        #[arg(long, default_value_t = 3, value_parser = at_least_one)]
        reps: usize,
        /// Dispatch window (`all`: every neighbourhood at once).
        #[arg(long, default_value = "all")]
        window: Window,
        /// The agents' scheduling classes to compare (auto, batch, normal),
        /// alternated repetition by repetition, in one invocation.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "normal,batch"
        )]
        agent_sched: Vec<world::multiprocess::AgentSched>,
        /// The spins to compare [µs] (`world run --spin-us`), each with
        /// every scheduling class.
        #[arg(long, value_delimiter = ',', default_value = "0,100")]
        spin_us: Vec<u32>,
    },
    /// Realtime multi-process: deadline-miss rate and round-trip p99.
    Realtime {
        #[arg(long, value_delimiter = ',', default_value = "10,50,100,200")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Also measure the floors (ping-pong, bare timer) for this long first.
        #[arg(long, default_value_t = 10.0)]
        floor_seconds: f64,
        /// Dispatch windows to compare at each N (`all`: every neighbourhood
        /// at once), in one invocation.
        #[arg(long, value_delimiter = ',', default_value = "all,4")]
        window: Vec<Window>,
    },
    /// The machine's floor: a bare iceoryx2 ping-pong at a 10 ms cadence
    /// (events, as the flock wakes up) and a bare 10 ms absolute-deadline sleep.
    Floor {
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Compare a run's latency.json with a floor.json (scripts/latency.sh).
    Report { latency: PathBuf, floor: PathBuf },
    /// The echo side of the ping-pong (started by `floor`).
    #[command(hide = true)]
    Echo { run: String },
    /// Realtime ch. 7 with agents killed one at a time: how many other
    /// agents missed the deadline of the step at and right after each loss.
    Losses(losses::LossArgs),
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Engine {
            n,
            steps,
            reps,
            log_every,
        } => engine::engine(&n, steps, reps, log_every),
        Cmd::Lockstep {
            n,
            steps,
            reps,
            window,
            agent_sched,
            spin_us,
        } => lockstep::lockstep(&n, steps, reps, window, &agent_sched, &spin_us),
        Cmd::Realtime {
            n,
            seconds,
            floor_seconds,
            window,
        } => realtime::realtime(&n, seconds, floor_seconds, &window),
        Cmd::Floor { seconds, json } => {
            let f = floor::floor(seconds)?;
            floor::print_floor(&f);
            if let Some(p) = json {
                std::fs::write(&p, serde_json::to_string_pretty(&f)?)?;
            }
            Ok(())
        }
        Cmd::Report { latency, floor } => report::report(&latency, &floor),
        Cmd::Echo { run } => pingpong::echo(&run),
        Cmd::Losses(a) => losses::losses(&a),
    }
}

/// A count of at least 1 (`--reps 0` would leave no median).
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}
