//! The report types of a run: the metrics of each step, the events of the
//! processes, the summary and its parts, and the latency statistics. They
//! are plain data that every other module may import (the engine, the
//! observer, the outputs, the multi-process side, the sweeps), so this
//! module imports none of them but the engine's [`Divergence`]; that keeps
//! the world's modules free of import cycles (issue 12).

use crate::engine::Divergence;
use flock::metrics::ConsensusErrors;
use serde::{Deserialize, Serialize};

/// What a multi-process run does with a robot whose agent is lost
/// (chosen by the scenario or `world run --lost`).
pub use flock::scenario::LostPolicy;

/// The metrics at one step (one row of `metrics.csv`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StepMetrics {
    pub t: Stamp,
    /// Relative connectivity C(t).
    pub connectivity: f64,
    pub components: usize,
    pub edges: usize,
    /// Whether every edge of G(0) is still a link.
    pub g0_kept: bool,
    /// Cohesive radius R(t) \[m\].
    pub cohesive_radius: f64,
    pub err_v: f64,
    pub err_omega: f64,
    pub err_theta: f64,
    pub leader_err_v: Option<f64>,
    pub leader_err_omega: Option<f64>,
    pub leader_err_theta: Option<f64>,
    /// Minimum robot–robot distance (empty when no pair is within R_s and N
    /// is too large for an exhaustive search).
    pub min_distance: Option<f64>,
    /// Minimum robot centre to obstacle surface distance.
    pub min_clearance: Option<f64>,
    /// Pairs (robot–robot or robot–obstacle) in collision now.
    pub collisions: usize,
    /// The energy-like Lyapunov function V(t) ((5-8), (6-9), (D-2)).
    pub lyapunov: f64,
}

/// A simulated time that prints with the step's decimals (0.07, not
/// 0.07000000000000001).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stamp(pub f64, pub u8);

impl Stamp {
    pub fn new(t: f64, step: f64) -> Self {
        Stamp(t, t_decimals(step) as u8)
    }
}

impl std::fmt::Display for Stamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.*}", self.1 as usize, self.0)
    }
}

impl Serialize for Stamp {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Something that happened to the processes of a run (`events.csv`).
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    pub step: u64,
    pub t: Stamp,
    /// agent_lost, agent_rejoined, leader_lost, leader_rejoined,
    /// deadline_miss, robot_removed, …
    pub kind: String,
    pub robot: Option<u32>,
    pub detail: String,
}

/// How the processes of a multi-process run did (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct ProcessReport {
    pub run: String,
    pub timing: String,
    /// Neighbourhoods out at once: `all` or a count (`world run --window`).
    pub dispatch_window: String,
    pub agents: usize,
    pub startup_seconds: f64,
    pub steps: u64,
    /// Torques that missed their step's deadline (the robot kept its
    /// previous torque).
    pub deadline_misses: u64,
    /// Misses per agent-step.
    pub deadline_miss_rate: f64,
    pub misses_per_agent: std::collections::BTreeMap<u32, u64>,
    /// Torques refused and logged (`torque_rejected`): for a step other than
    /// the current one (late ones included) or not finite. The robot kept
    /// its previous torque.
    pub rejected_torques: u64,
    /// Processes that claimed a robot and were refused (`claim_refused`):
    /// an id the run does not have, or one a live agent controls.
    pub refused_claims: u64,
    /// Steps that began more than one period after their absolute time.
    pub late_step_starts: u64,
    /// The longest run of such steps in a row.
    pub max_late_streak: u64,
    pub max_start_jitter_ms: f64,
    /// Steps for which the leader's state did not come in time (the
    /// scenario's profile instead).
    pub leader_misses: u64,
    /// Robots none of whose agent's torques was ever applied (an agent
    /// that died or froze before answering its first step).
    pub never_controlled: Vec<u32>,
    pub lost_policy: LostPolicy,
    /// Steps at which every live agent's torque arrived in time.
    pub steps_meeting_deadline: u64,
    /// The run's latency figures (per agent: `latency.json`).
    pub latency: std::collections::BTreeMap<&'static str, Stats>,
}

/// The largest value of a per-robot quantity over a run, with where and
/// when it was reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    pub value: f64,
    /// Robot id (from 1).
    pub robot: u32,
    /// \[s\]
    pub t: f64,
}

impl Peak {
    pub(crate) fn fold(slot: &mut Option<Peak>, value: f64, robot: u32, t: f64) {
        if slot.is_none_or(|p| value > p.value) {
            *slot = Some(Peak { value, robot, t });
        }
    }
}

/// What the control law demanded over a run, and what the safeguard did
/// (docs/model.md §9).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DemandReport {
    /// The largest |u_1| or |u_2| a controller demanded (before the clamp)
    /// \[m/s², rad/s²\].
    pub peak_acceleration: Option<Peak>,
    /// The largest applied wheel torque |τ_R| or |τ_L| \[N·m\].
    pub peak_torque: Option<Peak>,
    /// Steps at which the safeguard changed some robot's torque.
    pub safeguard_steps: u64,
    /// Robot-steps at which it did.
    pub safeguard_robot_steps: u64,
}

/// `summary.json`'s `communication`: the settings and the long-run loss
/// they give.
#[derive(Debug, Clone, Serialize)]
pub struct CommunicationReport {
    #[serde(flatten)]
    pub settings: flock::channel::Communication,
    /// Long-run fraction of messages lost (`Dropout::mean_loss`).
    pub mean_loss: f64,
}

impl CommunicationReport {
    pub fn of(c: &flock::channel::Communication) -> Self {
        Self {
            settings: *c,
            mean_loss: c.dropout.mean_loss(),
        }
    }

    /// The settings in one line, as `world run` and `world info` print them:
    /// `communication (seed s): dropout …, a lost message …; delay …; noise σ …`.
    pub fn describe(&self) -> String {
        use flock::channel::{Dropout, Missing};
        let st = &self.settings;
        let missing = match st.missing {
            Missing::Last => "last state",
            Missing::Extrapolate => "extrapolated",
            Missing::Drop => "dropped",
        };
        let dropout = match st.dropout {
            Dropout::None => "none".to_string(),
            Dropout::Bernoulli { p } => format!("Bernoulli p = {p}"),
            Dropout::GilbertElliott { .. } => {
                format!(
                    "Gilbert–Elliott, long-run loss {:.1} %",
                    100.0 * self.mean_loss
                )
            }
        };
        let n = &st.noise;
        format!(
            "communication (seed {}): dropout {dropout}, a lost message {missing}; delay {} + 0..{} steps; noise σ position {} m, heading {} rad, v {} m/s, ω {} rad/s",
            st.seed,
            st.delay.steps,
            st.delay.jitter,
            n.position,
            n.heading,
            n.v,
            n.omega
        )
    }
}

/// A moving obstacle as summary.json records it: its start, its path as
/// the scenario gives it, and resolved a line's velocity or a circle's
/// radius and phase.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ObstacleMotion {
    /// Index in `[[obstacles]]`.
    pub obstacle: usize,
    /// Centre at t = 0 \[m\].
    pub centre: [f64; 2],
    pub radius: f64,
    pub path: flock::beta::ObstaclePath,
    /// A line's velocity v (cos θ, sin θ) \[m/s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 2]>,
    /// A circle's radius ‖O(0) − c‖ \[m\] and phase \[rad\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub circle_radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub circle_phase: Option<f64>,
}

impl ObstacleMotion {
    /// Every moving obstacle of a scenario, in order.
    pub fn of(obstacles: &[flock::beta::Obstacle]) -> Vec<Self> {
        obstacles
            .iter()
            .enumerate()
            .filter_map(|(k, o)| {
                let path = o.path?;
                let circle = path.circle(o.centre);
                Some(ObstacleMotion {
                    obstacle: k,
                    centre: o.centre,
                    radius: o.radius,
                    path,
                    velocity: path.line_velocity(),
                    circle_radius: circle.map(|c| c.0),
                    circle_phase: circle.map(|c| c.1),
                })
            })
            .collect()
    }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub algorithm: u32,
    pub mode: String,
    pub robots: usize,
    /// The leader's profile as resolved from the scenario's `[leader]`
    /// (`kind` `constant` or `piecewise`; waypoints as their segments).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leader_profile: Option<flock::leader::LeaderProfile>,
    /// The scenario's `[communication]` as resolved (seed, dropout with its
    /// mean loss, delay, what is done with a lost message, noise); absent
    /// when the section is absent or every setting in it is zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub communication: Option<CommunicationReport>,
    /// The moving obstacles and their paths (absent when every obstacle
    /// is static).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub obstacle_paths: Vec<ObstacleMotion>,
    /// Unlike robots (docs/model.md §10): own parameters, `[variation]`,
    /// `[mismatch]`, `[disturbance]`, seeds resolved; absent when all off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot_model: Option<flock::scenario::RobotModel>,
    /// Number of steps logged (t_0 … t_last).
    pub steps_logged: u64,
    pub t_end: f64,
    pub completed: bool,
    pub min_connectivity: f64,
    pub g0_edges: usize,
    pub g0_kept: bool,
    pub min_pair_distance: Option<f64>,
    pub min_obstacle_clearance: Option<f64>,
    /// When the minimum obstacle clearance was reached \[s\].
    pub min_obstacle_clearance_t: Option<f64>,
    /// Onsets of collisions (a pair entering collision counts once).
    pub collisions: u64,
    /// Steps at which some pair was in collision.
    pub collision_steps: u64,
    pub max_cohesive_radius: f64,
    pub final_consensus: Option<ConsensusErrors>,
    pub final_leader_consensus: Option<ConsensusErrors>,
    /// Time after which every flock consensus error stays below 0.01.
    pub consensus_time: Option<f64>,
    /// Time after which every error against the leader stays below 0.01.
    pub leader_consensus_time: Option<f64>,
    pub non_finite: bool,
    pub diverged: Option<Divergence>,
    pub wall_seconds: f64,
    /// Peak demands and how often the safeguard acted.
    pub demand: DemandReport,
    /// Count of each kind of event of `events.csv`.
    pub events: std::collections::BTreeMap<String, u64>,
    /// Multi-process runs only.
    pub processes: Option<ProcessReport>,
}

/// Decimals that print every multiple of `step` exactly (0.01 → 2).
pub fn t_decimals(step: f64) -> usize {
    (0..=9)
        .find(|&p| {
            let s = step * 10f64.powi(p as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(9)
}

/// Summary of one histogram \[µs\] (also read back from a floor file).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Stats {
    pub count: u64,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}
