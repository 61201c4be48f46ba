//! A second host on this machine for the bridge's tests
//! (`scripts/emulate-host.sh`): a network namespace behind a veth pair and
//! a private mount namespace (its own /dev/shm, /tmp/iceoryx2 and
//! /tmp/flocksim; the rest of the files shared). Removed on drop,
//! with everything running in it.

use crate::workspace;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

pub struct EmulatedHost {
    pub name: String,
    /// This host's address on the link.
    pub here: String,
    /// The emulated host's address.
    pub there: String,
}

fn script() -> PathBuf {
    workspace().join("scripts/emulate-host.sh")
}

impl EmulatedHost {
    /// A new host, or `None` (with the reason on stderr) on a machine that
    /// cannot make one: not root, no namespaces.
    pub fn up(test: &str) -> Option<Self> {
        let check = Command::new(script())
            .arg("check")
            .stderr(Stdio::piped())
            .output()
            .expect("running emulate-host.sh");
        if !check.status.success() {
            eprintln!(
                "skipped {test}: this machine cannot emulate a second host ({})",
                String::from_utf8_lossy(&check.stderr).trim()
            );
            return None;
        }
        static N: AtomicU32 = AtomicU32::new(0);
        let name = format!(
            "t{}{}",
            std::process::id() % 100_000,
            N.fetch_add(1, Ordering::SeqCst) % 100
        );
        let out = Command::new(script())
            .args(["up", &name])
            .output()
            .expect("running emulate-host.sh");
        assert!(
            out.status.success(),
            "emulate-host.sh up {name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let mut w = text.split_whitespace();
        let (here, there) = (
            w.next().expect("address").into(),
            w.next().expect("address").into(),
        );
        Some(Self { name, here, there })
    }

    /// `program` to run on the emulated host (its pid is the program's).
    pub fn command(&self, program: &Path) -> Command {
        let mut c = Command::new(script());
        c.args(["exec", &self.name]).arg(program);
        c
    }

    /// Cuts (`false`) or mends the link between the hosts.
    pub fn link(&self, up: bool) {
        let st = Command::new(script())
            .args(["link", &self.name, if up { "up" } else { "down" }])
            .status()
            .expect("emulate-host.sh link");
        assert!(st.success());
    }

    /// The files under `dir` on the emulated host (its own /dev/shm).
    pub fn files(&self, dir: &str) -> Vec<String> {
        let out = Command::new(script())
            .args(["exec", &self.name, "find", dir, "-type", "f"])
            .output()
            .expect("emulate-host.sh exec find");
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(String::from)
            .collect()
    }
}

impl Drop for EmulatedHost {
    fn drop(&mut self) {
        let _ = Command::new(script()).args(["down", &self.name]).status();
    }
}
