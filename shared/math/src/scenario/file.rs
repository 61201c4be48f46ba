//! The scenario file format: what a TOML scenario says, as written (every
//! parameter named as in SPEC.md; unknown keys refused), before it is
//! validated into a [`super::Scenario`].

use super::leader_cfg::LeaderCfg;
pub use super::unlike::{DisturbanceCfg, MismatchCfg, VariationCfg};
use crate::beta::{BetaVelocity, Obstacle};
use crate::control::{Algorithm, Gains};
use crate::metrics::ConnectivityMeasure;
use crate::params::{ParamsOverride, RobotParams};
use crate::potential::{Apf1Argument, Apf2Bound};
use crate::safeguard::SafeguardCfg;
use serde::{Deserialize, Serialize};

/// `[x, y]` in a scenario file: exactly two numbers (serde alone would read
/// the first two of a longer array and drop the rest without a word).
pub mod xy {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(p: &[f64; 2], s: S) -> Result<S::Ok, S::Error> {
        p.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        match v[..] {
            [x, y] => Ok([x, y]),
            _ => Err(D::Error::invalid_length(
                v.len(),
                &"an array of length 2, [x, y]",
            )),
        }
    }
}

/// What the file says, as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// A name for the run (default: the file's stem).
    #[serde(default)]
    pub name: Option<String>,
    pub algorithm: Algorithm,
    /// Simulated time \[s\].
    pub duration: f64,
    /// Integration and control step h \[s\] (thesis T_s = 0.01).
    #[serde(default = "default_step")]
    pub step: f64,
    #[serde(default)]
    pub robot: RobotParams,
    pub network: Network,
    #[serde(default)]
    pub links: LinksCfg,
    pub apf: ApfCfg,
    pub gains: Gains,
    #[serde(default)]
    pub reading: Reading,
    #[serde(default)]
    pub guard: Guard,
    /// The sampled-data safeguard (docs/model.md §9).
    #[serde(default)]
    pub safeguard: SafeguardCfg,
    #[serde(default)]
    pub random: Option<RandomCfg>,
    #[serde(default)]
    pub leader: Option<LeaderCfg>,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    #[serde(default)]
    pub robots: Vec<RobotInit>,
    #[serde(default)]
    pub lattice: Option<Lattice>,
    #[serde(default)]
    pub processes: ProcessesCfg,
    /// Seeded spread of the robots' true parameters (docs/model.md §10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variation: Option<VariationCfg>,
    /// Seeded error of what the controllers believe (docs/model.md §10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mismatch: Option<MismatchCfg>,
    /// Bounded force/torque disturbances (docs/model.md §10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<DisturbanceCfg>,
    /// Dropout, delay and sensing noise of what robots receive
    /// (docs/model.md §11).
    #[serde(default)]
    pub communication: Option<super::comm_cfg::CommunicationCfg>,
}

/// What happens to a robot whose controller (agent process) is gone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LostPolicy {
    /// **[default]** The robot brakes to rest (as `brake`) and the others
    /// see it by range only, as an obstacle disc of radius r_b through a
    /// β-agent: its links are dropped (docs/model.md §9).
    #[default]
    Obstacle,
    /// The world applies a torque that brings the robot to rest (a motor
    /// controller's watchdog); it stays a linked robot the others sense.
    Brake,
    /// Zero torque: it drifts on.
    Coast,
    /// The robot leaves the world (and the metrics from then on).
    Remove,
}

/// Multi-process runs.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessesCfg {
    /// Policy for a robot whose agent is gone (the command line may override it).
    #[serde(default)]
    pub lost: LostPolicy,
    /// Time constant of the brake \[s\].
    #[serde(default = "half")]
    pub brake_time: f64,
}

fn half() -> f64 {
    0.5
}

impl Default for ProcessesCfg {
    fn default() -> Self {
        Self {
            lost: LostPolicy::Obstacle,
            brake_time: 0.5,
        }
    }
}

fn default_step() -> f64 {
    0.01
}

/// The proximity network (SPEC §2).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// Sensing radius R_s \[m\].
    #[serde(rename = "R_s")]
    pub r_s: f64,
    /// ε of the σ-norm.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
}

fn default_epsilon() -> f64 {
    0.2
}

/// Link hysteresis Δ (SPEC §2 **[decision]**; 0 = the literal proximity graph).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinksCfg {
    #[serde(default = "default_hysteresis")]
    pub hysteresis: f64,
}

impl Default for LinksCfg {
    fn default() -> Self {
        Self {
            hysteresis: default_hysteresis(),
        }
    }
}

fn default_hysteresis() -> f64 {
    0.3
}

/// Which potential, and its parameters (SPEC §3).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApfCfg {
    /// `apf1` (Definition 5) or `apf2` (Definition 6).
    pub kind: ApfKind,
    /// APF-1: clearance r_t between bodies \[m\].
    #[serde(default)]
    pub r_t: Option<f64>,
    /// APF-1: Q > 0 (c = R²/Q).
    #[serde(rename = "Q", default)]
    pub q: Option<f64>,
    /// APF-1: `euclidean` **[decision]** or `sigma` (literal).
    #[serde(default)]
    pub argument: Apf1Argument,
    /// APF-2: `sigma` (R_σ = ‖R_s‖_σ) or `metres` (literal R_s).
    #[serde(default)]
    pub bound: Apf2Bound,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ApfKind {
    Apf1,
    Apf2,
}

/// When the control law is evaluated within an integration step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// **[decision]** (SPEC §5) sampled-data control: the torque computed at
    /// t_k is held over the whole RK4 step (zero-order hold).
    #[default]
    Zoh,
    /// Continuous-time control: the law is re-evaluated at every RK4 stage
    /// (links and neighbour sets frozen at t_k). In-process engine only.
    Continuous,
}

/// Switches between the SPEC decisions (defaults) and the literal thesis.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    /// Wrap heading differences into (−π, π] **[decision]**.
    #[serde(default = "yes")]
    pub heading_wrap: bool,
    /// Multiply the navigation term of (7-3) by Σ_j a_ij (literal); default off.
    #[serde(default)]
    pub navigation_degree_factor: bool,
    /// β-agent velocity: `tangential` **[decision]** or `scaled`.
    #[serde(default)]
    pub beta_velocity: BetaVelocity,
    /// C(t) from the Laplacian **[decision]** or the literal adjacency rank.
    #[serde(default)]
    pub connectivity: ConnectivityMeasure,
    /// `zoh` **[decision]** (torques held over the step) or `continuous`
    /// (control re-evaluated in every RK4 stage; in-process engine only).
    #[serde(default)]
    pub sampling: Sampling,
}

fn yes() -> bool {
    true
}

impl Default for Reading {
    fn default() -> Self {
        Self {
            heading_wrap: true,
            navigation_degree_factor: false,
            beta_velocity: BetaVelocity::default(),
            connectivity: ConnectivityMeasure::default(),
            sampling: Sampling::Zoh,
        }
    }
}

/// Divergence guard: the run stops when a speed or yaw rate passes these.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Guard {
    #[serde(default = "hundred")]
    pub max_speed: f64,
    #[serde(default = "hundred")]
    pub max_yaw_rate: f64,
}

fn hundred() -> f64 {
    100.0
}

impl Default for Guard {
    fn default() -> Self {
        Self {
            max_speed: 100.0,
            max_yaw_rate: 100.0,
        }
    }
}

/// Seeded random initial conditions (generator: [`SplitMix64`]).
///
/// Draw order, per robot in id order: the heading (when `headings`), then the
/// x and y jitter (when `position_jitter` > 0).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomCfg {
    pub seed: u64,
    /// Replace every robot's heading by a uniform draw in (−π, π].
    #[serde(default = "yes")]
    pub headings: bool,
    /// Add a uniform offset in [−j, j) to each coordinate \[m\].
    #[serde(default)]
    pub position_jitter: f64,
}

/// One robot's initial state.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotInit {
    pub id: u32,
    #[serde(with = "xy")]
    pub p: [f64; 2],
    #[serde(default)]
    pub theta: Option<f64>,
    #[serde(default)]
    pub v: f64,
    #[serde(default)]
    pub omega: f64,
    /// This robot's true parameters where they differ from `[robot]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<ParamsOverride>,
    /// What this robot's controller believes where it differs from the
    /// robot's true parameters (model mismatch).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<ParamsOverride>,
}

/// N robots on a square lattice (for scale runs); headings from `[random]`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lattice {
    pub n: u32,
    pub spacing: f64,
    #[serde(default, with = "xy")]
    pub origin: [f64; 2],
}

/// The most robots a scenario may have.
pub const MAX_ROBOTS: u32 = 1_000_000;

/// The largest coordinate (and obstacle radius) a scenario may give \[m\]:
/// far beyond any flock, and far from where squared distances overflow.
pub const MAX_COORDINATE: f64 = 1e9;
