//! The answers of one step: what an agent sent taken in (applied, or
//! refused with an event), and at the end of the exchange the misses
//! counted, the silent agents made unresponsive, the lost policy applied to
//! every robot without a live agent, and the step's figures recorded.

use super::{collect, LostPolicy, MultiProcess};
use crate::engine::World;
use crate::latency::Timestamps;
use anyhow::Result;
use flock::model::Torque;
use flock_transport::msg::monotonic_ns;

impl MultiProcess {
    /// Live agents of active robots whose answer of the step is not in.
    pub(super) fn pending(&self, w: &World) -> usize {
        self.roster
            .agents
            .iter()
            .filter(|ag| ag.alive && w.active[ag.robot] && !ag.answered)
            .count()
    }

    /// Takes in what agent `a` sent since the last look: this step's torque
    /// is applied unless it came after the realtime `deadline`; torques for
    /// another step or not finite are refused (an event each, see
    /// [`collect::judge`]). True when this made the agent's answer of the
    /// step.
    pub(super) fn take_answer(
        &mut self,
        w: &mut World,
        a: usize,
        deadline: Option<u64>,
        torques: &mut [Torque],
    ) -> Result<bool> {
        let k = w.k;
        let lockstep = self.opts.timing == super::Timing::Lockstep;
        let t_recv = monotonic_ns();
        let mut got = collect::Drained::default();
        self.ports
            .drain_torques(a, &mut |m| got.take(&m, k, lockstep))?;
        let collect::Drained {
            answer: fresh,
            rejected,
            pid,
            stamps,
            hops,
            gone,
        } = got;
        if !rejected.is_empty() {
            self.counters.rejected_torques += rejected.len() as u64;
            let id = self.roster.agents[a].id;
            for why in rejected {
                self.event(w, "torque_rejected", Some(id), why);
            }
        }
        if let Some(p) = pid {
            self.note_pid(a, p);
            self.roster.agents[a].heard = true;
        }
        let applied = matches!(fresh, Some(Some(_)));
        let took = self.apply_answer(w, a, fresh, late_after(deadline, t_recv), torques);
        if took && applied {
            if let Some([world_publish, agent_receive, agent_publish]) = stamps {
                let ts = Timestamps {
                    world_publish,
                    agent_receive,
                    agent_publish,
                    world_receive: t_recv,
                };
                self.latency.exchange(a, ts, hops);
            }
        }
        if let Some(why) = gone {
            if self.roster.agents[a].alive {
                self.lose_agent(w, a, why);
            }
        }
        Ok(took)
    }

    /// Applies agent `a`'s answer of the step (`None` inside: a bad one,
    /// the torque held) unless it has answered already, came `late` or its
    /// robot is out. True when this made the agent's answer of the step.
    fn apply_answer(
        &mut self,
        w: &mut World,
        a: usize,
        fresh: Option<Option<collect::Answer>>,
        late: bool,
        torques: &mut [Torque],
    ) -> bool {
        let ag = &mut self.roster.agents[a];
        let Some(answer) = fresh.filter(|_| !ag.answered && !late && w.active[ag.robot]) else {
            return false;
        };
        // a rejected answer leaves the previous torque in place, within
        // the safeguard's limits
        if let Some((tau, u, safeguarded)) = answer {
            torques[ag.robot] = tau;
            ag.controlled = true;
            w.demand[ag.robot] = crate::engine::Demand {
                u,
                safeguarded,
                fresh: true,
            };
        } else {
            torques[ag.robot] = w.held_torque(ag.robot, torques[ag.robot]);
        }
        ag.answered = true;
        ag.consecutive_misses = 0;
        ag.silent_steps = 0;
        true
    }

    /// The end of the exchange of a step whose neighbourhoods went out at
    /// `t_pub`: misses, unresponsive agents, the lost policy, the counters.
    pub(super) fn end_exchange(&mut self, w: &mut World, torques: &mut [Torque], t_pub: u64) {
        let wait_ns = monotonic_ns().saturating_sub(t_pub);
        let step_misses = self.count_misses(w, torques);
        self.end_startup(w);
        self.apply_lost_policy(w, torques);
        let answered = self.roster.agents.iter().filter(|a| a.answered).count();
        let lost = self.roster.agents.iter().filter(|a| !a.alive).count();
        {
            use std::sync::atomic::Ordering::Relaxed;
            self.live
                .agents
                .store(self.roster.agents.len() - lost, Relaxed);
            let misses = self.roster.agents.iter().map(|a| a.misses).sum();
            self.live.misses.store(misses, Relaxed);
        }
        self.latency.step(
            w.k,
            self.pacing.start_late_ns,
            wait_ns,
            answered,
            step_misses,
            lost,
        );
        self.counters.steps += 1;
    }

    /// Holds the torque of every live agent that missed the step (zero-order
    /// hold, within the safeguard's limits: `flock::hold`), counts and logs
    /// the misses exactly as the summary counts them, looks at the pids of
    /// those that missed, and makes those silent for `unresponsive_after`
    /// steps unresponsive. Returns this step's misses.
    fn count_misses(&mut self, w: &World, torques: &mut [Torque]) -> usize {
        let mut any = false;
        let mut unresponsive = Vec::new();
        let mut step_misses = 0;
        for a in 0..self.roster.agents.len() {
            let ag = &self.roster.agents[a];
            let i = ag.robot;
            if !w.active[i] || !ag.alive || ag.answered {
                continue;
            }
            torques[i] = w.held_torque(i, torques[i]);
            let ag = &mut self.roster.agents[a];
            ag.misses += 1;
            step_misses += 1;
            ag.consecutive_misses += 1;
            // silent, not merely late: a slow agent that answers after the
            // deadline is heard, and is not taken for a stopped one
            ag.silent_steps = if ag.heard { 0 } else { ag.silent_steps + 1 };
            let (id, streak) = (ag.id, ag.silent_steps);
            any = true;
            self.event(w, "deadline_miss", Some(id), String::new());
            if streak >= self.opts.unresponsive_after {
                unresponsive.push(a);
            }
        }
        if any {
            // a dead pid is cheap to see (nothing else runs inside a step)
            self.check_liveness(w);
        }
        for a in unresponsive {
            // alive (its pid is) but silent for so many steps: stopped or
            // hung. Lost until it answers again (`take_back`).
            if self.roster.agents[a].alive {
                let n = self.roster.agents[a].silent_steps;
                self.unresponsive(w, a, &format!("no answer for {n} steps"));
            }
        }
        step_misses
    }

    /// Agent `a` is alive (its pid is) but does not answer: lost until it
    /// answers again, with an event saying `why`.
    pub(super) fn unresponsive(&mut self, w: &World, a: usize, why: &str) {
        self.roster.agents[a].alive = false;
        let id = self.roster.agents[a].id;
        let policy = format!("{:?}", self.opts.lost).to_lowercase();
        self.event(
            w,
            "agent_unresponsive",
            Some(id),
            format!("{why}; robot {policy}"),
        );
    }

    /// Every robot without a live agent: removed, or braked (an obstacle
    /// to the others from the next step on), or coasting.
    fn apply_lost_policy(&mut self, w: &mut World, torques: &mut [Torque]) {
        for a in 0..self.roster.agents.len() {
            let (i, alive, id) = (
                self.roster.agents[a].robot,
                self.roster.agents[a].alive,
                self.roster.agents[a].id,
            );
            if !w.active[i] || alive {
                continue;
            }
            if self.opts.lost == LostPolicy::Remove {
                w.active[i] = false;
                self.event(w, "robot_removed", Some(id), String::new());
            } else {
                // from the next step on, the others see it by range only
                w.as_obstacle[i] = self.opts.lost == LostPolicy::Obstacle;
                torques[i] = self.lost_torque(w, i);
            }
        }
    }
}

/// Realtime: an answer taken in after the deadline (the world itself woke
/// late) is not applied late; it counts as missed.
fn late_after(deadline: Option<u64>, t_recv: u64) -> bool {
    deadline.is_some_and(|d| t_recv > d)
}
