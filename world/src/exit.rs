//! One exit-code scheme for every `world` command (the agents and the
//! leader use the same numbers where they apply):
//!
//! | code | meaning |
//! |---|---|
//! | 0 | done (a multi-process run stopped with SIGINT/SIGTERM too) |
//! | 1 | another error (a bug, or the system failed us) |
//! | 2 | bad input, refused before anything was done: a scenario, an option, an output folder in use, not empty or too small |
//! | 3 | the run diverged (the log up to the last finite step is kept) |
//! | 4 | incomplete output: a write failed (every file ends at the last step they were all written at) or `world export` found a log cut short |
//! | 130 | an in-process run interrupted |

pub const OK: i32 = 0;
pub const OTHER: i32 = 1;
pub const BAD_INPUT: i32 = 2;
pub const DIVERGED: i32 = 3;
pub const INCOMPLETE: i32 = 4;
pub const INTERRUPTED: i32 = 130;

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
            || c.is::<flock::ipc::IpcError>() && is_refusal(c)
    }) || e.downcast_ref::<BadInput>().is_some();
    if bad {
        BAD_INPUT
    } else {
        OTHER
    }
}

fn is_refusal(c: &(dyn std::error::Error + 'static)) -> bool {
    matches!(
        c.downcast_ref::<flock::ipc::IpcError>(),
        Some(flock::ipc::IpcError::BadRunName(_) | flock::ipc::IpcError::Refused(_))
    )
}
