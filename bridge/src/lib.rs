//! The bridge between hosts: a run's iceoryx2 services carried over Zenoh,
//! so that agents on another host run unchanged.
//!
//! One bridge per host. On the world's host, `bridge world` takes, on the
//! world's services, the place of every robot whose controller said hello
//! on another host ([`world_side`]). On each other host, `bridge remote`
//! offers the world's services itself, so that `agent` processes there
//! find a world as on one host ([`remote_side`]). Between them: the very
//! bytes of the messages ([`frame`]) under `flock/<run>/…` keys ([`keys`]),
//! a Zenoh session configured from the command line ([`session`]).
//!
//! ```text
//! world ⇄ iceoryx2 ⇄ bridge world ⇄ Zenoh (TCP) ⇄ bridge remote ⇄ iceoryx2 ⇄ agent
//! ```

pub mod frame;
pub mod inbox;
pub mod keys;
pub mod remote_side;
pub mod run_info;
pub mod session;
pub mod world_side;

use flock_transport::IpcError;
use thiserror::Error;

/// Where a bridge says what it does (stderr in the binary).
pub type Log = Box<dyn Fn(&str) + Send + Sync>;

#[derive(Debug, Error)]
pub enum BridgeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Session(#[from] session::SessionError),
    #[error("Zenoh: {what}: {detail}")]
    Zenoh { what: &'static str, detail: String },
    #[error("{0}")]
    Refused(String),
    #[error("{0}")]
    Unreachable(String),
    #[error("interrupted")]
    Interrupted,
    #[error("{what}: {source}")]
    Os {
        what: &'static str,
        source: std::io::Error,
    },
}

/// A Zenoh error of doing `what` (for `map_err`).
pub(crate) fn zerr(what: &'static str) -> impl Fn(zenoh::Error) -> BridgeError {
    move |e| BridgeError::Zenoh {
        what,
        detail: e.to_string(),
    }
}

impl BridgeError {
    fn os(what: &'static str) -> impl FnOnce(std::io::Error) -> Self {
        move |source| BridgeError::Os { what, source }
    }

    /// The process's exit code ([`flock_transport::exit`]).
    pub fn exit_code(&self) -> i32 {
        use flock_transport::exit;
        match self {
            BridgeError::Ipc(IpcError::Interrupted) => exit::OK,
            BridgeError::Ipc(e) => exit::code_of(e),
            BridgeError::Session(session::SessionError::Unreachable { .. }) => exit::UNREACHABLE,
            BridgeError::Session(_) | BridgeError::Refused(_) => exit::BAD_INPUT,
            BridgeError::Unreachable(_) => exit::UNREACHABLE,
            BridgeError::Interrupted => exit::OK,
            BridgeError::Zenoh { .. } | BridgeError::Os { .. } => exit::OTHER,
        }
    }
}
