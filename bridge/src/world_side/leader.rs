//! The leader process on another host: the world side takes the leader's
//! place on the world's services when its token appears, relays the
//! world's requests to it and its states back, and tells the world when it
//! is gone (a leader message of step `GONE_STEP`).

use super::{Inbound, WorldSide};
use crate::frame::{self, Upstream};
use crate::keys;
use crate::{zerr, BridgeError};
use flock_transport::msg::{gone, monotonic_ns, LeaderMsg, GONE_STEP, LEADER_ID};
use flock_transport::ports::LeaderPorts;
use flock_transport::registry::own_pid;
use flock_transport::signal;
use std::time::Duration;
use zenoh::sample::SampleKind;
use zenoh::Wait;

/// The leader's place on the world's services, held for the remote leader.
pub(super) struct LeaderClaim {
    pub ports: LeaderPorts,
    /// The bridge behind which the leader is (`None`: gone).
    owner: Option<String>,
}

impl WorldSide {
    /// The subscriptions to the remote leader's token and its states.
    pub(super) fn leader_keys(&self) -> Result<Vec<zenoh::pubsub::Subscriber<()>>, BridgeError> {
        let inbox = self.inbox.clone();
        let token = self
            .session
            .liveliness()
            .declare_subscriber(keys::leaders(&self.run))
            .history(true)
            .callback(move |s| {
                if let Some(owner) = keys::zid_of(s.key_expr().as_str()) {
                    inbox.push(Inbound::Leader {
                        owner: owner.to_string(),
                        there: s.kind() == SampleKind::Put,
                    });
                }
            })
            .wait()
            .map_err(zerr("subscribing to the remote leader"))?;
        let inbox = self.inbox.clone();
        let states = self
            .session
            .declare_subscriber(keys::leader_states(&self.run))
            .callback(move |s| {
                if let Some(owner) = keys::zid_of(s.key_expr().as_str()) {
                    inbox.push(Inbound::LeaderUp {
                        owner: owner.to_string(),
                        bytes: s.payload().to_bytes().into_owned(),
                    });
                }
            })
            .wait()
            .map_err(zerr("subscribing to the leader's states"))?;
        Ok(vec![token, states])
    }

    /// The remote leader's token appeared (`there`) or went.
    pub(super) fn leader_token(&mut self, owner: String, there: bool) -> Result<(), BridgeError> {
        if !there {
            self.leader_gone(&owner, gone::LINK);
            return Ok(());
        }
        if let Some(l) = &mut self.leader {
            if l.owner.as_ref().is_some_and(|o| *o != owner) {
                (self.log)(&format!("a second leader behind bridge {owner} is ignored"));
                return Ok(());
            }
            l.owner = Some(owner);
            l.ports.send_hello()?;
            return Ok(());
        }
        let stop = || signal::requested();
        match LeaderPorts::open(&self.run, self.world.pid, self.patience, &stop) {
            Ok(ports) => {
                ports.send_hello()?;
                ports.wait_wake(Duration::ZERO)?;
                (self.log)(&format!("the leader: on another host (bridge {owner})"));
                self.leader = Some(LeaderClaim {
                    ports,
                    owner: Some(owner),
                });
            }
            Err(e) => (self.log)(&format!("the leader behind bridge {owner} refused: {e}")),
        }
        Ok(())
    }

    /// A frame of the remote leader: its state to the world (with this
    /// bridge's pid), or its end.
    pub(super) fn leader_up(&mut self, owner: &str, bytes: &[u8]) -> Result<(), BridgeError> {
        match frame::decode_upstream(bytes) {
            Ok(Upstream::Leader(mut m)) => {
                let Some(l) = &self.leader else {
                    return Ok(());
                };
                if l.owner.as_deref() == Some(owner) {
                    m.pid = own_pid();
                    l.ports.send_state(m)?;
                }
            }
            Ok(Upstream::Gone { reason }) => self.leader_gone(owner, reason),
            Ok(_) => {}
            Err(e) => (self.log)(&format!("a leader frame from {owner} refused: {e}")),
        }
        Ok(())
    }

    fn leader_gone(&mut self, owner: &str, reason: u32) {
        let Some(l) = &mut self.leader else {
            return;
        };
        if l.owner.as_deref() != Some(owner) {
            return;
        }
        l.owner = None;
        let msg = LeaderMsg {
            step: GONE_STEP,
            sender: LEADER_ID,
            pid: own_pid(),
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        };
        if let Err(e) = l.ports.send_state(msg) {
            (self.log)(&format!("telling the world the leader is gone failed: {e}"));
        }
        (self.log)(&format!("the leader: {}", gone::describe(reason)));
    }

    /// The world's newest request to the leader, to its host.
    pub(super) fn forward_leader_request(&mut self, buf: &mut Vec<u8>) -> Result<(), BridgeError> {
        let (Some(l), Some(publisher)) = (&self.leader, &self.leader_request_pub) else {
            return Ok(());
        };
        l.ports.wait_wake(Duration::ZERO)?;
        let Some(r) = l.ports.newest_request()? else {
            return Ok(());
        };
        if l.owner.is_none() {
            return Ok(());
        }
        frame::encode_leader_request(buf, &r);
        publisher
            .put(buf.as_slice())
            .wait()
            .map_err(zerr("sending a leader request"))
    }
}
