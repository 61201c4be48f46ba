//! The end of a multi-process run: `latency.json` written, every process
//! told that the run is over, what dead processes of the run left in
//! shared memory removed (nothing is cleaned up while the run goes), and
//! the figures of the processes for the summary.

use super::MultiProcess;
use crate::engine::World;
use crate::report::ProcessReport;
use anyhow::{Context, Result};
use flock_transport::msg::{command, monotonic_ns, LeaderRequest, NeighbourhoodHeader};

impl MultiProcess {
    /// Writes `latency.json` and tells every process the run is over.
    pub(super) fn finish_run(&mut self, _w: &World) -> Result<()> {
        // (the processes are told to stop even if this fails: a full disk)
        let written = self
            .latency
            .finish()
            .and_then(|()| match &self.opts.latency_dir {
                Some(d) => {
                    let p = d.join("latency.json");
                    let text = serde_json::to_string_pretty(&self.latency.report())? + "\n";
                    std::fs::write(&p, text)
                        .with_context(|| format!("cannot write {}", p.display()))
                }
                None => Ok(()),
            });
        // tell every process the run is over
        for a in 0..self.roster.agents.len() {
            let header = NeighbourhoodHeader {
                command: command::STOP,
                robot: self.roster.agents[a].id,
                t_publish_ns: monotonic_ns(),
                ..Default::default()
            };
            let _ = self.ports.send_neighbourhood(a, header, &[]);
        }
        if self.ports.has_leader() {
            let _ = self.ports.send_leader_request(LeaderRequest {
                command: command::STOP,
                t_publish_ns: monotonic_ns(),
                ..Default::default()
            });
        }
        // what dead agents (or leaders) of the run left in shared memory:
        // the run is over, this costs no step now
        self.ports.dead_nodes();
        written
    }

    /// The figures of the processes for the summary.
    pub(super) fn process_report(&self) -> ProcessReport {
        let misses: u64 = self.roster.agents.iter().map(|a| a.misses).sum();
        // one pass over the histograms (per agent too)
        let latency = self.latency.report();
        ProcessReport {
            run: self.opts.run.to_string(),
            timing: self.opts.timing.name().to_string(),
            dispatch_window: self.opts.window.to_string(),
            agents: self.roster.agents.len(),
            startup_seconds: self.counters.startup.as_secs_f64(),
            steps: self.counters.steps,
            deadline_misses: misses,
            deadline_miss_rate: if self.counters.steps > 0 {
                misses as f64
                    / (self.counters.steps as f64 * self.roster.agents.len().max(1) as f64)
            } else {
                0.0
            },
            misses_per_agent: self
                .roster
                .agents
                .iter()
                .filter(|a| a.misses > 0)
                .map(|a| (a.id, a.misses))
                .collect(),
            rejected_torques: self.counters.rejected_torques,
            refused_claims: self.counters.refused_claims,
            late_step_starts: self.pacing.late_starts,
            max_late_streak: self.pacing.max_late_streak,
            max_start_jitter_ms: self.pacing.max_jitter_ns as f64 / 1e6,
            leader_misses: self.leader.misses,
            never_controlled: self
                .roster
                .agents
                .iter()
                .filter(|a| !a.controlled)
                .map(|a| a.id)
                .collect(),
            lost_policy: self.opts.lost,
            steps_meeting_deadline: latency.steps_meeting_deadline,
            latency: latency.run,
        }
    }
}
