//! The flocking simulator's transport: everything the processes need that
//! the mathematics (`flock`) must not touch. The plumbing between the world,
//! the agents and the leader over iceoryx2 (messages and their layout, one
//! configuration, the service names of a run, the ports of each kind of
//! process, the serve loop of agents and the leader, the run registry and
//! the clean-up of what dead processes leave), signals, the monotonic clock,
//! the exit codes of every command, and reading input files.
//!
//! Services of run `R` whose world process has pid `P` (all created by the
//! world, sized for the scenario's N; agents and the leader only open them,
//! after reading `P` from the run registry):
//!
//! | service | pattern | from → to |
//! |---|---|---|
//! | `flock/R/wP/nbhd/<id>` | publish-subscribe `[WireBody]` + [`NeighbourhoodHeader`] | world → agent id |
//! | `flock/R/wP/wake/<id>` | event | world → agent id |
//! | `flock/R/wP/torque/<id>` | publish-subscribe [`TorqueMsg`] | agent id → world |
//! | `flock/R/wP/ready` | event, event id = sender id (0 = leader) | agents, leader → world |
//! | `flock/R/wP/leader/request` | publish-subscribe [`LeaderRequest`] | world → leader |
//! | `flock/R/wP/leader/wake` | event | world → leader |
//! | `flock/R/wP/leader/state` | publish-subscribe [`LeaderMsg`] | leader → world |
//!
//! The pid in the names keeps a world that replaces a dead one apart from
//! its predecessor's remains (which the clean-up removes).
//!
//! [`NeighbourhoodHeader`]: crate::msg::NeighbourhoodHeader
//! [`TorqueMsg`]: crate::msg::TorqueMsg
//! [`LeaderRequest`]: crate::msg::LeaderRequest
//! [`LeaderMsg`]: crate::msg::LeaderMsg

pub mod cleanup;
pub mod cli;
pub mod clock;
pub mod config;
pub mod exit;
pub mod msg;
pub mod ports;
pub mod registry;
pub mod scenario_file;
pub mod serve;
pub mod signal;
pub mod textfile;
pub mod wait;

pub use config::{node, run_config, RunName, ICEORYX2_VERSION};
pub use scenario_file::load_scenario;

/// Why an agent or the leader stopped serving its world.
#[derive(Debug, PartialEq, Eq)]
pub enum Exit {
    /// The world said the run is over.
    Stopped,
    /// The world disappeared without saying so.
    WorldGone,
    /// SIGINT/SIGTERM.
    Signal,
}

/// Why an IPC operation failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("invalid run name `{0}`: use 1–40 letters, digits, `-` or `_`")]
    BadRunName(String),
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx { what: String, detail: String },
    #[error(
        "the services of run `{run}` were made by a binary with another message layout \
         ({detail}); rebuild world, agent and leader from the same sources"
    )]
    IncompatibleLayout { run: String, detail: String },
    #[error("{0}")]
    Refused(String),
    #[error("timed out after {secs:.1} s: {what}")]
    Timeout { secs: f64, what: String },
    #[error("interrupted")]
    Interrupted,
    #[error("run registry: {0}")]
    Registry(String),
    #[error("{what}: {source}")]
    Os {
        what: String,
        source: std::io::Error,
    },
}

/// Wraps an iceoryx2 error with what was being done.
pub fn iox<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}
