//! What the world-side bridge tells a remote bridge about the run, so that
//! the remote one can offer the very services the world offers: the robot
//! ids, and what both builds must share (message layout, iceoryx2 version,
//! frame format, byte order).

use crate::frame::MAGIC;
use flock_transport::msg::MESSAGE_VERSION;
use flock_transport::registry::WorldRecord;
use flock_transport::ICEORYX2_VERSION;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// [`MAGIC`] in the world host's byte order.
    pub magic: u32,
    pub message_version: u32,
    pub iceoryx2: String,
    pub run: String,
    pub robots: Vec<u32>,
    /// The run has a leader process.
    pub leader: bool,
    pub mode: String,
    pub scenario: String,
}

impl RunInfo {
    pub fn of(world: &WorldRecord) -> Self {
        Self {
            magic: MAGIC,
            message_version: MESSAGE_VERSION,
            iceoryx2: ICEORYX2_VERSION.into(),
            run: world.run.clone(),
            robots: world.robots.clone(),
            leader: world.leader,
            mode: world.mode.clone(),
            scenario: world.scenario.clone(),
        }
    }

    /// An error in words when this build cannot serve that run.
    pub fn compatibility(&self) -> Result<(), String> {
        if self.magic != MAGIC {
            return Err(format!(
                "the world's bridge speaks another frame format or byte order (magic {:#x}, this build {MAGIC:#x}): \
                 build both bridges from the same sources, on hosts of the same byte order",
                self.magic
            ));
        }
        if self.message_version != MESSAGE_VERSION {
            return Err(format!(
                "the world's bridge has message version {}, this build {MESSAGE_VERSION}: \
                 build world, bridges and agents from the same sources",
                self.message_version
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flock_transport::RunName;

    #[test]
    fn another_layout_or_byte_order_is_refused() {
        let run = RunName::new("info").unwrap();
        let info = RunInfo::of(&WorldRecord::new(&run, vec![1, 2], false, "lockstep", "x"));
        assert!(info.compatibility().is_ok());
        let back: RunInfo = serde_json::from_str(&serde_json::to_string(&info).unwrap()).unwrap();
        assert_eq!(back, info);
        let mut swapped = info.clone();
        swapped.magic = MAGIC.swap_bytes();
        assert!(swapped.compatibility().unwrap_err().contains("byte order"));
        let mut old = info;
        old.message_version -= 1;
        assert!(old.compatibility().unwrap_err().contains("message version"));
    }
}
