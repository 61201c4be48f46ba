//! One iceoryx2 configuration for every process of the project.

use super::{iox, IpcError};
use iceoryx2::prelude::*;

/// The iceoryx2 version every process is built with (the workspace pins
/// `iceoryx2 = "=0.10.0"`; a test checks that the lock file agrees).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Prefix of every file this project's iceoryx2 nodes create under
/// `/dev/shm` and `/tmp/iceoryx2` (other iceoryx2 users keep `iox2_`).
pub const FILE_PREFIX: &str = "iox2flock_";

/// A validated run name: it separates flocks (and parallel tests) that run at
/// the same time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunName(String);

impl RunName {
    pub fn new(s: &str) -> Result<Self, IpcError> {
        let ok = !s.is_empty()
            && s.len() <= 40
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if ok {
            Ok(RunName(s.to_string()))
        } else {
            Err(IpcError::BadRunName(s.to_string()))
        }
    }

    /// The default run name of a scenario: its name, made safe.
    pub fn from_scenario_name(name: &str) -> Self {
        let mut s: String = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '-'
                }
            })
            .take(40)
            .collect();
        if s.is_empty() {
            s = "flock".into();
        }
        RunName(s)
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `flock/<run>/<rest>`.
    pub fn service(&self, rest: &str) -> String {
        format!("flock/{}/{rest}", self.0)
    }

    /// `flock/<run>/w<pid>/<rest>`: the services of the world process `pid`
    /// of this run (a world that replaces a dead one never meets the
    /// remains of its predecessor).
    pub fn world_service(&self, world_pid: u32, rest: &str) -> String {
        format!("flock/{}/w{world_pid}/{rest}", self.0)
    }

    /// Node names carry the run too, so that a run's nodes can be found.
    pub fn node_name(&self, who: &str) -> String {
        format!("{}/{who}", self.0)
    }
}

impl std::fmt::Display for RunName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The configuration: the project's file prefix and no automatic dead-node
/// scans (they cost O(N²) at start-up with 200 agents; the world cleans up
/// dead nodes itself).
pub fn run_config() -> Config {
    let mut cfg = Config::default();
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    cfg.global.prefix =
        FileName::new(FILE_PREFIX.as_bytes()).expect("the prefix is a valid file name");
    cfg
}

/// Creates a node named `<run>/<who>`. iceoryx2's own log goes to stderr
/// at `warn` unless `IOX2_LOG_LEVEL` says otherwise; its signal handling is
/// off (the processes handle SIGINT/SIGTERM themselves).
pub fn node(run: &RunName, who: &str) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level_from_env_or(LogLevel::Warn);
    let name = NodeName::new(&run.node_name(who)).map_err(iox("node name"))?;
    NodeBuilder::new()
        .name(&name)
        .config(&run_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(iox(format!("creating node {}", run.node_name(who))))
}

/// Raises the soft limit of open files to the hard limit (the world holds
/// about 12 descriptors per agent). Returns (before, after).
pub fn raise_nofile_limit() -> std::io::Result<(u64, u64)> {
    // SAFETY: plain getrlimit/setrlimit on a struct we own.
    unsafe {
        let mut rl = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut rl) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        // rlim_t is u64 on Linux, not everywhere
        #[allow(clippy::unnecessary_cast)]
        let before = rl.rlim_cur as u64;
        if rl.rlim_cur < rl.rlim_max {
            rl.rlim_cur = rl.rlim_max;
            if libc::setrlimit(libc::RLIMIT_NOFILE, &rl) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        #[allow(clippy::unnecessary_cast)]
        Ok((before, rl.rlim_cur as u64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_names() {
        assert!(RunName::new("thesis-ch7_2").is_ok());
        assert!(RunName::new("").is_err());
        assert!(RunName::new("a/b").is_err());
        assert!(RunName::new(&"x".repeat(41)).is_err());
        assert_eq!(
            RunName::from_scenario_name("thesis ch7!").as_str(),
            "thesis-ch7-"
        );
        let r = RunName::new("r1").unwrap();
        assert_eq!(r.service("nbhd/3"), "flock/r1/nbhd/3");
    }

    #[test]
    fn pinned_iceoryx2_version_matches_the_lock_file() {
        let lock =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
                .unwrap();
        let pos = lock
            .find("name = \"iceoryx2\"\n")
            .expect("iceoryx2 in Cargo.lock");
        let version_line = lock[pos..].lines().nth(1).unwrap();
        assert_eq!(version_line, format!("version = \"{ICEORYX2_VERSION}\""));
    }
}
