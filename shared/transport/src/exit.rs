//! The exit codes of every command (`world …`, `agent`, `leader`), in one
//! place so that a code means the same thing whichever process gives it:
//!
//! | code | name | meaning |
//! |---|---|---|
//! | 0 | [`OK`] | done (a multi-process run, an agent or the leader stopped with SIGINT/SIGTERM too) |
//! | 1 | [`OTHER`] | another error (a bug, or the system failed us) |
//! | 2 | [`BAD_INPUT`] | bad input, refused before anything was done: a scenario, an option, a run name, an output folder in use, not empty or too small, a robot id that is not the run's or already served, a peer of another message layout |
//! | 3 | [`DIVERGED`] | the run diverged (the log up to the last finite step is kept) |
//! | 4 | [`INCOMPLETE`] | incomplete output: a write failed (every file ends at the last step they were all written at) or `world export` found a log cut short |
//! | 5 | [`WORLD_GONE`] | an agent or the leader lost its world (it disappeared without saying the run is over) |
//! | 6 | [`UNREACHABLE`] | a bridge could not reach the other host's bridge within its wait |
//! | 130 | [`INTERRUPTED`] | an in-process run interrupted |

/// Done.
pub const OK: i32 = 0;
/// Another error: a bug, or the system failed us.
pub const OTHER: i32 = 1;
/// Bad input, refused before anything was done.
pub const BAD_INPUT: i32 = 2;
/// The run diverged.
pub const DIVERGED: i32 = 3;
/// Incomplete output.
pub const INCOMPLETE: i32 = 4;
/// The world of an agent or of the leader disappeared.
pub const WORLD_GONE: i32 = 5;
/// A bridge could not reach the other host's bridge within its wait.
pub const UNREACHABLE: i32 = 6;
/// An in-process run interrupted by SIGINT/SIGTERM (128 + SIGINT).
pub const INTERRUPTED: i32 = 130;

/// The exit code of a transport error that ends an agent or the leader:
/// a refusal (bad run name, robot not in the run or already served, another
/// message layout) is bad input, the rest is [`OTHER`].
pub fn code_of(e: &crate::IpcError) -> i32 {
    use crate::IpcError as E;
    match e {
        E::BadRunName(_) | E::Refused(_) | E::IncompatibleLayout { .. } => BAD_INPUT,
        _ => OTHER,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_codes_are_distinct_and_refusals_are_bad_input() {
        let all = [
            OK,
            OTHER,
            BAD_INPUT,
            DIVERGED,
            INCOMPLETE,
            WORLD_GONE,
            UNREACHABLE,
            INTERRUPTED,
        ];
        let mut seen = std::collections::BTreeSet::new();
        assert!(all.iter().all(|c| seen.insert(*c)), "{all:?}");
        assert_eq!(code_of(&crate::IpcError::Refused("x".into())), BAD_INPUT);
        assert_eq!(code_of(&crate::IpcError::BadRunName("?".into())), BAD_INPUT);
        let layout = crate::IpcError::IncompatibleLayout {
            run: "r".into(),
            detail: "d".into(),
        };
        assert_eq!(code_of(&layout), BAD_INPUT);
        assert_eq!(code_of(&crate::IpcError::Interrupted), OTHER);
    }
}
