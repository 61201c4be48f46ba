//! The exchange of a step: every live agent gets its neighbourhood (within
//! the dispatch window, [`super::dispatch`]), the answers are taken in as
//! their ready events come ([`super::answers`]) until each answered, or the
//! realtime deadline, or (lockstep, start-up) the patience runs out; then
//! the missed ones are held ([`MultiProcess::end_exchange`]).
//!
//! Step 0 is the start-up exchange ([`super::startup`]): no realtime
//! deadline, the start-up timeout instead of the answer timeout.

use super::{MultiProcess, Timing, LATE_WINDOW, WAIT_SLICE};
use crate::engine::World;
use anyhow::Result;
use flock::model::Torque;
use flock_transport::msg::monotonic_ns;
use std::time::{Duration, Instant};

/// Where one step's exchange stands while the world waits for answers.
struct Exchange {
    /// The agents to send a neighbourhood, in sending order.
    order: Vec<usize>,
    /// How many of `order` got theirs.
    next: usize,
    /// When the first exchange holding a place in the window expires.
    expiry: Option<u64>,
    broadcast: Option<[f64; 2]>,
    /// Realtime: when answers stop being taken (monotonic ns).
    deadline: Option<u64>,
    /// Realtime: from half-way to the deadline on, every remaining agent
    /// gets its neighbourhood at once (each keeps time to answer), and the
    /// pids of those still pending are looked at once.
    half_way: Option<u64>,
    pids_checked: bool,
    /// Live agents whose answer is not in.
    pending: usize,
    last_progress: Instant,
    step_began: Instant,
    /// Lockstep and start-up: how long to wait without a deadline.
    patience: Duration,
}

impl Exchange {
    /// Until when the next wait may last from `now`: at most a slice
    /// (lockstep looks at its stall check), never past the deadline; it
    /// ends when a place in the window frees by time, and half-way.
    fn wake_at(&self, now: u64) -> u64 {
        let slice = WAIT_SLICE.as_nanos() as u64;
        let mut until = (now + slice).min(self.deadline.unwrap_or(u64::MAX));
        let window = self.expiry.filter(|_| self.next < self.order.len());
        let half = self.half_way.filter(|_| !self.pids_checked);
        for t in window.into_iter().chain(half) {
            until = until.min(t.max(now));
        }
        until
    }
}

impl MultiProcess {
    /// Sends every live agent its neighbourhood, takes the torques in
    /// until each answered or the deadline, then holds the missed ones.
    pub(super) fn torques_of_step(&mut self, w: &mut World, torques: &mut [Torque]) -> Result<()> {
        let t_pub = monotonic_ns();
        let mut x = self.open_exchange(w, t_pub)?;
        let mut signalled = std::mem::take(&mut self.roster.signalled);
        while x.pending > 0 && self.exchange_round(w, &mut x, &mut signalled, torques)? {}
        self.roster.signalled = signalled;
        self.end_exchange(w, torques, t_pub);
        Ok(())
    }

    /// The start of the exchange of step k (neighbourhoods from `t_pub`):
    /// every agent's answer reset, the first neighbourhoods sent, the
    /// leader's next state asked for, the deadline set.
    fn open_exchange(&mut self, w: &World, t_pub: u64) -> Result<Exchange> {
        let k = w.k;
        let broadcast = w.leader_broadcast();
        let mut order = Vec::with_capacity(self.roster.agents.len());
        for (a, ag) in self.roster.agents.iter_mut().enumerate() {
            ag.answered = false;
            ag.heard = false;
            ag.sent_ns = None;
            if ag.alive && w.active[ag.robot] {
                order.push(a);
            }
        }
        let mut next = 0;
        let expiry = self.dispatch(w, &order, &mut next, false, broadcast)?;
        // the leader's next state travels while the agents compute
        if k < w.scenario.steps {
            self.request_leader(w, k + 1)?;
        }
        let deadline = match self.opts.timing {
            Timing::Realtime { .. } if self.starting() => None,
            Timing::Realtime { period, margin } => {
                let scheduled = self.pacing.step_start_ns + (period - margin).as_nanos() as u64;
                Some(scheduled.max(monotonic_ns() + LATE_WINDOW.as_nanos() as u64))
            }
            Timing::Lockstep => None,
        };
        let pending = order.len();
        Ok(Exchange {
            order,
            next,
            expiry,
            broadcast,
            deadline,
            half_way: deadline.map(|d| t_pub + (d.saturating_sub(t_pub)) / 2),
            pids_checked: false,
            pending,
            last_progress: Instant::now(),
            step_began: Instant::now(),
            patience: self.patience(),
        })
    }

    /// One round of the wait: more neighbourhoods out if the window has
    /// room, one wait for ready events, the answers taken in. False when
    /// the exchange is over before every answer came.
    fn exchange_round(
        &mut self,
        w: &mut World,
        x: &mut Exchange,
        signalled: &mut Vec<usize>,
        torques: &mut [Torque],
    ) -> Result<bool> {
        let now = monotonic_ns();
        let past_half = x.half_way.is_some_and(|t| now >= t);
        if x.next < x.order.len() {
            x.expiry = self.dispatch(w, &x.order, &mut x.next, past_half, x.broadcast)?;
        }
        if past_half && !x.pids_checked {
            // a dead agent is not waited for to the deadline: its loss
            // is handled inside the step, and the others keep theirs
            x.pids_checked = true;
            self.check_liveness(w);
            x.pending = self.pending(w);
            if x.pending == 0 {
                return Ok(false);
            }
        }
        if x.deadline.is_none() && (x.step_began.elapsed() > x.patience || self.interrupted()) {
            // alive but silent (stopped, or answering nonsense): go on
            return Ok(false);
        }
        if x.deadline.is_some_and(|d| now >= d) {
            return Ok(false);
        }
        let until = x.wake_at(now);
        if x.deadline.is_none() && !self.opts.spin.is_zero() {
            self.spin_for_ready(now, until, signalled)?;
        }
        if signalled.is_empty() {
            // ppoll, not a jiffy-counted timeout
            self.ports
                .wait_ready_until(until, &mut |id| signalled.push(id))?;
        }
        self.take_signalled(w, x, signalled, torques)?;
        Ok(true)
    }

    /// Lockstep: looks for ready events for up to the spin (never past
    /// `until`), yielding the CPU between looks, before the wait sleeps:
    /// an answer that comes within it spares the world a wake-up.
    fn spin_for_ready(&self, now: u64, until: u64, signalled: &mut Vec<usize>) -> Result<()> {
        let end = (now + self.opts.spin.as_nanos() as u64).min(until);
        loop {
            // a deadline already past: one look, no wait
            self.ports
                .wait_ready_until(0, &mut |id| signalled.push(id))?;
            if !signalled.is_empty() || monotonic_ns() >= end {
                return Ok(());
            }
            std::thread::yield_now();
        }
    }

    /// Takes in the answers of the agents that signalled (of every pending
    /// one after a stall: an event may have been merged away), and after a
    /// stall looks at the pids of those still pending.
    fn take_signalled(
        &mut self,
        w: &mut World,
        x: &mut Exchange,
        signalled: &mut Vec<usize>,
        torques: &mut [Torque],
    ) -> Result<()> {
        let stalled = x.last_progress.elapsed() > self.opts.stall_check;
        if stalled {
            let all = self.roster.agents.iter().filter(|a| a.alive && !a.answered);
            signalled.extend(all.map(|a| a.id as usize));
        }
        for id in signalled.drain(..) {
            let Some(&a) = self.roster.by_event.get(&id) else {
                continue;
            };
            if !self.roster.agents[a].alive {
                continue; // its hello is taken at the next step
            }
            if self.take_answer(w, a, x.deadline, torques)? {
                x.pending -= 1;
                x.last_progress = Instant::now();
            }
        }
        if stalled && x.pending > 0 {
            // lockstep (and the start-up) must not hang on a dead agent
            x.last_progress = Instant::now();
            self.check_liveness(w);
            x.pending = self.pending(w);
        }
        Ok(())
    }
}
