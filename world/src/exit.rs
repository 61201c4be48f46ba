//! The exit code of an error that reaches `world`'s `main`. The codes
//! themselves are [`flock_transport::exit`]'s, the same for every command
//! (the agents and the leader give them too); they are re-exported here.

pub use flock_transport::exit::{
    BAD_INPUT, DIVERGED, INCOMPLETE, INTERRUPTED, OK, OTHER, WORLD_GONE,
};

/// Bad input: refused before anything was done (exit 2). Attach it to an
/// `anyhow` error with `.context(BadInput(…))` or make one with `.into()`.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// The exit code of an error that reached `main`.
pub fn code_of(e: &anyhow::Error) -> i32 {
    let bad = e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<flock::scenario::ScenarioError>()
            || c.is::<crate::output::folder::FolderError>()
            || c.is::<crate::output::space::SpaceError>()
            || c.is::<flock_transport::IpcError>() && is_refusal(c)
    }) || e.downcast_ref::<BadInput>().is_some();
    if bad {
        BAD_INPUT
    } else {
        OTHER
    }
}

fn is_refusal(c: &(dyn std::error::Error + 'static)) -> bool {
    matches!(
        c.downcast_ref::<flock_transport::IpcError>(),
        Some(flock_transport::IpcError::BadRunName(_) | flock_transport::IpcError::Refused(_))
    )
}
