//! The flocking simulator's library: the model, the potentials, the control
//! laws, links, metrics, scenario files and message types of `SPEC.md`.
//!
//! Data flows scenario → world → neighbourhoods → agents → torques → world →
//! log; every piece of mathematics lives here, free of I/O.

pub mod angle;
pub mod beta;
pub mod body;
pub mod cli;
pub mod control;
pub mod grid;
pub mod hold;
pub mod ipc;
pub mod leader;
pub mod links;
pub mod metrics;
pub mod model;
pub mod msg;
pub mod params;
pub mod plausible;
pub mod potential;
pub mod random;
pub mod safeguard;
pub mod scenario;
pub mod sigma;
pub mod textfile;

pub use body::Body;
pub use control::{Algorithm, Gains, Law, View};
pub use model::{RobotState, Torque};
pub use params::RobotParams;
pub use scenario::Scenario;
