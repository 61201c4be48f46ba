//! The world's link with the leader process: the request of a step's
//! state (sent while the agents compute the step before), the wait for it
//! at the start of the step, and what the step uses when it did not come
//! ([`super::leader::leader_at`]): the misses, an unresponsive leader, its
//! loss and its return.

use super::{leader, MultiProcess, Timing};
use crate::engine::World;
use anyhow::Result;
use flock::body::Body;
use flock_transport::msg::{command, monotonic_ns, LeaderRequest, GONE_STEP, LEADER_ID, WORLD_ID};
use std::time::{Duration, Instant};

/// What the world knows of the leader process.
pub(super) struct LeaderLink {
    /// The step whose state was last asked for.
    pub requested: Option<u64>,
    /// The last state received, with its step.
    pub state: Option<(u64, Body)>,
    pub alive: bool,
    /// Steps in a row for which the live leader's state did not come.
    pub silence: leader::Silence,
    /// The leader process's pid, from its messages.
    pub pid: Option<u32>,
    /// Steps whose state did not come in time (late, lost or never heard
    /// of): the scenario's profile instead.
    pub misses: u64,
}

impl Default for LeaderLink {
    fn default() -> Self {
        LeaderLink {
            requested: None,
            state: None,
            alive: true,
            silence: leader::Silence::default(),
            pid: None,
            misses: 0,
        }
    }
}

impl MultiProcess {
    pub(super) fn request_leader(&mut self, w: &World, k: u64) -> Result<()> {
        if !self.ports.has_leader() || self.leader.requested == Some(k) || k > w.scenario.steps {
            return Ok(());
        }
        self.ports.send_leader_request(LeaderRequest {
            step: k,
            sender: WORLD_ID,
            command: command::STEP,
            t: w.scenario.time(k),
            t_publish_ns: monotonic_ns(),
        })?;
        self.leader.requested = Some(k);
        Ok(())
    }

    /// Takes the leader's messages; true when the state of step k is in hand.
    pub(super) fn take_leader(&mut self, w: &World, k: u64) -> Result<bool> {
        let mut got = None;
        let mut pid = None;
        let mut gone = false;
        self.ports.drain_leader(&mut |m| {
            // a leader on another host said gone by its bridge: no sign of
            // life (the pid is the bridge's); a hello after it is one
            gone = m.step == GONE_STEP;
            pid = (!gone).then_some(m.pid);
            if m.step == k {
                got = Some(m.state);
            }
        })?;
        if gone && self.leader.alive {
            self.lose_leader(w);
        }
        if let Some(p) = pid {
            self.leader.pid = Some(p);
            if !self.leader.alive && self.ports.pid_alive(p) {
                self.leader.alive = true;
                // a restarted leader answers whatever step it is asked
                self.leader.requested = None;
                self.event(w, "leader_rejoined", None, format!("pid {p}"));
                self.request_leader(w, k)?;
            }
        }
        if let Some(s) = got {
            self.leader.state = Some((k, s.into()));
            return Ok(true);
        }
        Ok(matches!(self.leader.state, Some((s, _)) if s == k))
    }

    /// The start of step k: asks for the leader's state (if not yet) and
    /// waits for it, within a bound (the start-up timeout at step 0, a
    /// quarter period in realtime, the answer timeout in lockstep).
    pub(super) fn wait_leader(&mut self, w: &World, k: u64) -> Result<Option<Body>> {
        self.request_leader(w, k)?;
        let deadline = match self.opts.timing {
            // the start-up exchange waits for the leader's first state
            _ if self.starting() => Instant::now() + self.opts.startup_timeout,
            // the leader answers within a fraction of the period, or is planned
            Timing::Realtime { period, .. } => Instant::now() + period / 4,
            // a live leader that is stopped must not hold the run for ever
            Timing::Lockstep => Instant::now() + self.opts.answer_timeout,
        };
        let mut last_check = Instant::now();
        while !self.take_leader(w, k)? && self.leader.alive {
            let now = Instant::now();
            if now >= deadline || self.interrupted() {
                break;
            }
            self.ports
                .wait_ready((deadline - now).min(Duration::from_millis(10)), &mut |id| {
                    self.roster.signalled.push(id)
                })?;
            self.roster.signalled.retain(|&id| id != LEADER_ID as usize);
            if last_check.elapsed() > self.opts.stall_check {
                last_check = Instant::now();
                self.check_liveness(w);
            }
        }
        if !matches!(self.leader.state, Some((s, _)) if s == k) && self.leader.alive {
            // late, or gone? a dead pid is cheap to see
            self.check_liveness(w);
        }
        Ok(self.leader_of_step(w, k))
    }

    /// The leader's state at step k once its wait is over (see
    /// [`leader::leader_at`]), counting a miss and an unresponsive leader.
    fn leader_of_step(&mut self, w: &World, k: u64) -> Option<Body> {
        let in_hand = matches!(self.leader.state, Some((s, _)) if s == k);
        if (in_hand || self.leader.alive)
            && self
                .leader
                .silence
                .step(in_hand, self.opts.unresponsive_after)
        {
            // alive (its pid is) but silent: stopped or hung
            self.leader.alive = false;
            let n = self.opts.unresponsive_after;
            self.event(
                w,
                "leader_unresponsive",
                None,
                format!("no state for {n} steps; the leader follows the scenario's profile"),
            );
        }
        let sc = &w.scenario;
        let last = self.leader.state.map(|(s, b)| (s, sc.time(s), b));
        // (late, lost or never heard of: what it would have answered)
        let planned = w.leader_profile().map(|p| p.state_at(w.t(), sc.params.d));
        match leader::leader_at(last, k, sc.time(k), sc.params.d, planned) {
            leader::LeaderAt::InTime(b) => Some(b),
            leader::LeaderAt::Planned(b) | leader::LeaderAt::Extrapolated(b) => {
                self.leader.misses += 1;
                Some(b)
            }
            leader::LeaderAt::Unknown => {
                self.leader.misses += 1;
                None
            }
        }
    }
}
