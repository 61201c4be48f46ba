//! The world: the engine that owns and steps the physical state, the
//! metrics, the output files, and the command-line front of the `world`
//! binary.

pub mod dispatch;
pub mod engine;
pub mod exit;
pub mod generate;
pub mod latency;
pub mod multiprocess;
pub mod observe;
pub mod output;
pub mod pipeline;
pub mod plot;
pub mod progress;
pub mod report;
pub mod run;
pub mod scene;
pub mod sweep;
pub mod view;

pub use engine::World;
pub use run::{run, Controllers, InProcess};
