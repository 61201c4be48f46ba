//! The flocking simulator's mathematics: the model, the potentials, the
//! control laws, links, metrics and the scenario format of `SPEC.md`.
//!
//! Data flows scenario → world → neighbourhoods → agents → torques → world →
//! log; every piece of mathematics lives here, free of I/O: no files, no
//! clock, no shared memory (those are `flock_transport`'s), so the
//! in-process engine, the sweeps and the plots link none of it.

pub mod angle;
pub mod beta;
pub mod body;
pub mod channel;
pub mod control;
pub mod disturbance;
pub mod grid;
pub mod hold;
pub mod leader;
pub mod links;
pub mod metrics;
pub mod model;
pub mod params;
pub mod plausible;
pub mod potential;
pub mod random;
pub mod safeguard;
pub mod scenario;
pub mod sigma;

pub use body::Body;
pub use control::{Algorithm, Gains, Law, View};
pub use model::{RobotState, Torque};
pub use params::RobotParams;
pub use scenario::Scenario;
