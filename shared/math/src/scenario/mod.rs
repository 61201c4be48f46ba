//! Scenario files (TOML): the thesis's runs (SPEC §6) and generated ones.
//!
//! Every parameter is named as in SPEC.md. A file is parsed into
//! [`ScenarioFile`] (the text's shape, unknown keys refused) and then resolved
//! and validated into a [`Scenario`] (everything concrete, ready to run).

use crate::beta::{BetaVelocity, Obstacle};
use crate::control::{Algorithm, Gains, Law};
use crate::leader::{LeaderProfile, LeaderSpec};
use crate::metrics::ConnectivityMeasure;
use crate::model::RobotState;
use crate::params::RobotParams;
use crate::potential::{Apf, Apf1Argument, Apf2Bound};
use crate::random::SplitMix64;
use crate::safeguard::SafeguardCfg;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
    pub leader: Option<LeaderSpec>,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    #[serde(default)]
    pub robots: Vec<RobotInit>,
    #[serde(default)]
    pub lattice: Option<Lattice>,
    #[serde(default)]
    pub processes: ProcessesCfg,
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

/// A resolved, validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub file: ScenarioFile,
    pub algorithm: Algorithm,
    pub step: f64,
    /// Number of steps K: the run logs t_0 … t_K.
    pub steps: u64,
    pub params: RobotParams,
    pub r_s: f64,
    pub epsilon: f64,
    pub hysteresis: f64,
    pub law: Law,
    pub reading: Reading,
    pub guard: Guard,
    /// Robot ids (from 1), in the order of `initial`.
    pub ids: Vec<u32>,
    pub initial: Vec<RobotState>,
    pub leader: Option<LeaderProfile>,
    pub obstacles: Vec<Obstacle>,
}

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// (`err` is in the message, not a `source`: printed once, whichever
    /// way the error is shown.)
    #[error("cannot read scenario file {}: {err}; give the path of a scenario TOML file (e.g. scenarios/thesis-ch5.toml)", path.display())]
    Io { path: PathBuf, err: std::io::Error },
    /// Not TOML, or not the shape of a scenario (unknown, missing or
    /// mistyped key).
    #[error("{}:{line}:{column}: {}{message}", path.display(), key.as_ref().map_or(String::new(), |k| format!("`{k}`: ")))]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        /// The key path (as [`locate`] reads it) when it can be told:
        /// always for unknown, missing and mistyped keys; for a syntax error
        /// the key written on the offending line, if any.
        key: Option<String>,
        message: String,
    },
    #[error("{}:{}: `{key}`: {message}", path.display(), line.map_or("?".to_string(), |l| l.to_string()))]
    Invalid {
        path: PathBuf,
        /// Line of the offending key (or of its table when the key is missing).
        line: Option<usize>,
        key: String,
        message: String,
    },
}

impl Scenario {
    /// Parses and validates scenario text; `path` names it in errors.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            let message = e
                .message()
                .trim()
                .replace("missing field", "missing key")
                .replace("unknown field", "unknown key");
            ScenarioError::Parse {
                path: path.to_owned(),
                line,
                column,
                key: error_key(text, e.span(), e.message(), line),
                message,
            }
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into());
        Self::resolve(file, &stem).map_err(|(key, message)| ScenarioError::Invalid {
            path: path.to_owned(),
            line: Some(locate(text, &key).unwrap_or_else(|| anchor_line(text, &key))),
            key,
            message,
        })
    }

    /// Resolves a parsed file into a runnable scenario.
    pub fn resolve(file: ScenarioFile, default_name: &str) -> Result<Self, (String, String)> {
        crate::plausible::check(&file)?;
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        macro_rules! positive {
            ($key:expr, $v:expr) => {
                if !($v.is_finite() && $v > 0.0) {
                    return bad(
                        $key,
                        format!("must be a positive finite number, got {}", $v),
                    );
                }
            };
        }
        macro_rules! finite {
            ($key:expr, $v:expr) => {
                if !$v.is_finite() {
                    return bad($key, format!("must be finite, got {}", $v));
                }
            };
        }
        let p = file.robot;
        positive!("robot.m", p.m);
        positive!("robot.I", p.inertia);
        positive!("robot.I_w", p.wheel_inertia);
        positive!("robot.L", p.half_axle);
        positive!("robot.R", p.wheel_radius);
        if !(p.d.is_finite() && p.d >= 0.0) {
            return bad("robot.d", format!("must be ≥ 0 and finite, got {}", p.d));
        }
        if let Some(rb) = p.r_b {
            positive!("robot.r_b", rb);
        }
        positive!("duration", file.duration);
        positive!("step", file.step);
        let steps_f = (file.duration / file.step).round();
        if ((steps_f * file.step) - file.duration).abs() > 1e-9 * file.duration.max(1.0) {
            return bad(
                "duration",
                format!(
                    "must be a whole number of steps ({} / {} is not)",
                    file.duration, file.step
                ),
            );
        }
        if steps_f > 1e9 {
            return bad("duration", "more than 10⁹ steps".into());
        }
        let r_s = file.network.r_s;
        positive!("network.R_s", r_s);
        positive!("network.epsilon", file.network.epsilon);
        let eps = file.network.epsilon;
        let delta = file.links.hysteresis;
        if !(delta.is_finite() && delta >= 0.0 && delta < r_s) {
            return bad(
                "links.hysteresis",
                format!("Δ must satisfy 0 ≤ Δ < R_s = {r_s}, got {delta}"),
            );
        }
        let g = file.gains;
        for (k, v) in [
            ("gains.gamma_phi", g.gamma_phi),
            ("gains.gamma_v", g.gamma_v),
            ("gains.gamma_omega", g.gamma_omega),
            ("gains.gamma_theta", g.gamma_theta),
            ("gains.gamma_rt", g.gamma_rt),
            ("gains.gamma_rn", g.gamma_rn),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("must be ≥ 0 and finite, got {v}"));
            }
        }
        let safeguard = file
            .safeguard
            .resolve(file.step, g.gamma_v, g.gamma_omega)?;
        positive!("processes.brake_time", file.processes.brake_time);
        positive!("guard.max_speed", file.guard.max_speed);
        positive!("guard.max_yaw_rate", file.guard.max_yaw_rate);

        let apf = match file.apf.kind {
            ApfKind::Apf1 => {
                let Some(r_t) = file.apf.r_t else {
                    return bad("apf.r_t", "APF-1 needs the clearance r_t".into());
                };
                let Some(q) = file.apf.q else {
                    return bad("apf.Q", "APF-1 needs Q".into());
                };
                positive!("apf.r_t", r_t);
                positive!("apf.Q", q);
                if 2.0 * p.half_axle + r_t >= r_s {
                    return bad(
                        "apf.r_t",
                        format!(
                            "the collision-free distance 2L + r_t = {} must be below R_s = {r_s}",
                            2.0 * p.half_axle + r_t
                        ),
                    );
                }
                Apf::apf1(r_t, q, r_s, p.half_axle, eps, file.apf.argument)
            }
            ApfKind::Apf2 => {
                if file.apf.r_t.is_some() || file.apf.q.is_some() {
                    let k = if file.apf.r_t.is_some() {
                        "apf.r_t"
                    } else {
                        "apf.Q"
                    };
                    return bad(k, "r_t and Q belong to APF-1; APF-2 has none".into());
                }
                Apf::apf2(r_s, eps, file.apf.bound)
            }
        };

        // robots that touch must sense each other
        if 2.0 * p.body_radius() >= r_s {
            return bad(
                if p.r_b.is_some() {
                    "robot.r_b"
                } else {
                    "robot.L"
                },
                format!(
                    "the body diameter 2 r_b = {} must be below R_s = {r_s}",
                    2.0 * p.body_radius()
                ),
            );
        }

        // robots
        let mut inits: Vec<RobotInit> = file.robots.clone();
        if let Some(lat) = file.lattice {
            if !inits.is_empty() {
                return bad(
                    "lattice",
                    "give either [lattice] or [[robots]], not both".into(),
                );
            }
            if lat.n == 0 {
                return bad("lattice.n", "needs at least one robot".into());
            }
            if lat.n > MAX_ROBOTS {
                return bad(
                    "lattice.n",
                    format!("at most {MAX_ROBOTS} robots, got {}", lat.n),
                );
            }
            positive!("lattice.spacing", lat.spacing);
            finite!("lattice.origin", lat.origin[0]);
            finite!("lattice.origin", lat.origin[1]);
            let side = (lat.n as f64).sqrt().ceil() as u32;
            for k in 0..lat.n {
                let (cx, cy) = (k % side, k / side);
                inits.push(RobotInit {
                    id: k + 1,
                    p: [
                        lat.origin[0] + cx as f64 * lat.spacing,
                        lat.origin[1] + cy as f64 * lat.spacing,
                    ],
                    theta: Some(0.0),
                    v: 0.0,
                    omega: 0.0,
                });
            }
        }
        if inits.is_empty() {
            return bad("robots", "the scenario has no robot (N = 0)".into());
        }
        if inits.len() > MAX_ROBOTS as usize {
            return bad(
                "robots",
                format!("at most {MAX_ROBOTS} robots, got {}", inits.len()),
            );
        }
        // the key of what placed robot `id`: its [[robots]] table, or the lattice
        let placed = |id: u32, field: &str| -> String {
            match file.lattice {
                Some(_) if field == "p" && file.random.is_some_and(|r| r.position_jitter > 0.0) => {
                    "random.position_jitter".into()
                }
                Some(_) if field == "p" => "lattice.spacing".into(),
                Some(_) => "lattice".into(),
                None => format!("robots[id={id}].{field}"),
            }
        };
        // duplicate ids, in file order: the second table is the one named
        {
            let mut seen = std::collections::HashMap::with_capacity(inits.len());
            for (k, r) in inits.iter().enumerate() {
                if let Some(first) = seen.insert(r.id, k) {
                    return bad(
                        &format!("robots[{k}].id"),
                        format!(
                            "robot id {} appears twice ([[robots]] tables {} and {}, counting from 1)",
                            r.id,
                            first + 1,
                            k + 1
                        ),
                    );
                }
            }
        }
        inits.sort_by_key(|r| r.id);
        if inits[0].id == 0 {
            return bad(
                &format!("robots[id={}].id", inits[0].id),
                "robot ids start at 1".into(),
            );
        }
        let random_headings = file.random.map(|r| r.headings).unwrap_or(false);
        let mut rng = file.random.map(|r| SplitMix64::new(r.seed));
        let jitter = file.random.map(|r| r.position_jitter).unwrap_or(0.0);
        if !(jitter.is_finite() && jitter >= 0.0) {
            return bad(
                "random.position_jitter",
                format!("must be ≥ 0, got {jitter}"),
            );
        }
        let guard = file.guard;
        let mut initial = Vec::with_capacity(inits.len());
        for r in &inits {
            let key = format!("robots[id={}]", r.id);
            for (f, c) in [("p", r.p[0]), ("p", r.p[1]), ("v", r.v), ("omega", r.omega)] {
                if !c.is_finite() {
                    return bad(&placed(r.id, f), format!("must be finite, got {c}"));
                }
            }
            if r.v.abs() > guard.max_speed {
                return bad(
                    &placed(r.id, "v"),
                    format!(
                        "initial speed |v| = {} exceeds the divergence guard's max_speed = {}",
                        r.v.abs(),
                        guard.max_speed
                    ),
                );
            }
            if r.omega.abs() > guard.max_yaw_rate {
                return bad(
                    &placed(r.id, "omega"),
                    format!(
                        "initial yaw rate |ω| = {} exceeds the divergence guard's max_yaw_rate = {}",
                        r.omega.abs(),
                        guard.max_yaw_rate
                    ),
                );
            }
            let mut s = RobotState {
                x: r.p[0],
                y: r.p[1],
                theta: r.theta.unwrap_or(0.0),
                v: r.v,
                omega: r.omega,
                ..Default::default()
            };
            if let Some(g) = rng.as_mut() {
                if random_headings {
                    s.theta = g.heading();
                }
                if jitter > 0.0 {
                    s.x += g.symmetric(jitter);
                    s.y += g.symmetric(jitter);
                }
            }
            if !(s.x.abs() <= MAX_COORDINATE && s.y.abs() <= MAX_COORDINATE) {
                return bad(
                    &placed(r.id, "p"),
                    format!(
                        "robot {} starts at ({}, {}), beyond ±{MAX_COORDINATE:e} m",
                        r.id, s.x, s.y
                    ),
                );
            }
            if r.theta.is_none() && !random_headings && file.lattice.is_none() {
                return bad(
                    &format!("{key}.theta"),
                    "missing heading (give theta, or [random] headings = true)".into(),
                );
            }
            if !s.theta.is_finite() {
                return bad(&format!("{key}.theta"), "non-finite heading".into());
            }
            initial.push(s);
        }

        let leader = match (file.algorithm.has_leader(), file.leader) {
            (true, None) => {
                return bad(
                    "leader",
                    format!("algorithm `{:?}` needs a [leader] table", file.algorithm)
                        .to_lowercase(),
                )
            }
            (false, Some(_)) => {
                return bad(
                    "leader",
                    "algorithm `flocking` has no leader; remove [leader]".into(),
                )
            }
            (_, l) => l,
        };
        if let Some(l) = leader {
            for (k, v) in [
                ("leader.p", l.p[0]),
                ("leader.p", l.p[1]),
                ("leader.theta", l.theta),
                ("leader.v", l.v),
                ("leader.omega", l.omega),
            ] {
                finite!(k, v);
            }
            if !(l.p[0].abs() <= MAX_COORDINATE && l.p[1].abs() <= MAX_COORDINATE) {
                return bad("leader.p", format!("beyond ±{MAX_COORDINATE:e} m"));
            }
            // the flock follows the leader: a leader beyond the guard's
            // bounds makes every run diverge
            if l.v.abs() > guard.max_speed {
                return bad(
                    "leader.v",
                    format!(
                        "|v| = {} exceeds the divergence guard's max_speed = {}",
                        l.v.abs(),
                        guard.max_speed
                    ),
                );
            }
            if l.omega.abs() > guard.max_yaw_rate {
                return bad(
                    "leader.omega",
                    format!(
                        "|ω| = {} exceeds the divergence guard's max_yaw_rate = {}",
                        l.omega.abs(),
                        guard.max_yaw_rate
                    ),
                );
            }
        }
        for (k, o) in file.obstacles.iter().enumerate() {
            let key = format!("obstacles[{k}]");
            finite!(&format!("{key}.centre"), o.centre[0]);
            finite!(&format!("{key}.centre"), o.centre[1]);
            if !(o.centre[0].abs() <= MAX_COORDINATE && o.centre[1].abs() <= MAX_COORDINATE) {
                return bad(
                    &format!("{key}.centre"),
                    format!("beyond ±{MAX_COORDINATE:e} m"),
                );
            }
            positive!(&format!("{key}.radius"), o.radius);
            if o.radius > MAX_COORDINATE {
                return bad(
                    &format!("{key}.radius"),
                    format!("beyond {MAX_COORDINATE:e} m, got {}", o.radius),
                );
            }
        }

        // the initial configuration: no duplicates, no collision, nobody
        // inside an obstacle (SPEC §7: collision below 2 r_b / r_b)
        let r_b = p.body_radius();
        {
            let pts: Vec<[f64; 2]> = initial.iter().map(|s| s.p()).collect();
            let mut grid = crate::grid::Grid::new(r_s.max(2.0 * r_b));
            grid.rebuild(&pts, |_| true);
            let mut clash: Option<(usize, usize, f64)> = None;
            grid.for_each_pair_within(&pts, 2.0 * r_b, |i, j, d| {
                if clash.is_none_or(|c| (i, j) < (c.0, c.1)) {
                    clash = Some((i, j, d));
                }
            });
            if let Some((i, j, d)) = clash {
                // the robot of the higher id is the one named
                let (a, b) = (inits[i].id.min(inits[j].id), inits[i].id.max(inits[j].id));
                let what = if d == 0.0 {
                    format!("robots {a} and {b} start at the same position")
                } else {
                    format!(
                        "robots {a} and {b} start {d:.3} m apart, closer than 2 r_b = {}: a collision at t = 0",
                        2.0 * r_b
                    )
                };
                return bad(&placed(b, "p"), what);
            }
            // the leader enters the potential like a robot: on top of one,
            // the first torque is not finite
            if let Some(l) = leader {
                let near = pts
                    .iter()
                    .enumerate()
                    .map(|(i, &q)| (i, crate::grid::dist(q, l.p)))
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((i, d)) = near.filter(|&(_, d)| d < 2.0 * r_b) {
                    return bad(
                        "leader.p",
                        format!(
                            "the leader starts {d:.3} m from robot {}, closer than 2 r_b = {}: its potential acts as a collision at t = 0; move it",
                            inits[i].id,
                            2.0 * r_b
                        ),
                    );
                }
            }
            for (k, o) in file.obstacles.iter().enumerate() {
                for (i, q) in pts.iter().enumerate() {
                    let c = o.clearance(*q);
                    if c < r_b {
                        let key = match file.lattice {
                            Some(_) => format!("obstacles[{k}].centre"),
                            None => placed(inits[i].id, "p"),
                        };
                        return bad(
                            &key,
                            format!(
                                "robot {} starts {} obstacle {k} (clearance {c:.3} m < r_b = {r_b})",
                                inits[i].id,
                                if c < 0.0 { "inside" } else { "touching" }
                            ),
                        );
                    }
                }
            }
        }

        let law = Law {
            apf,
            gains: g,
            epsilon: eps,
            heading_wrap: file.reading.heading_wrap,
            navigation_degree_factor: file.reading.navigation_degree_factor,
            params: p,
            safeguard,
        };
        Ok(Scenario {
            name: file
                .name
                .clone()
                .unwrap_or_else(|| default_name.to_string()),
            algorithm: file.algorithm,
            step: file.step,
            steps: steps_f as u64,
            params: p,
            r_s,
            epsilon: eps,
            hysteresis: delta,
            law,
            reading: file.reading,
            guard: file.guard,
            ids: inits.iter().map(|r| r.id).collect(),
            initial,
            leader: leader.map(LeaderProfile::Constant),
            obstacles: file.obstacles.clone(),
            file,
        })
    }

    pub fn n(&self) -> usize {
        self.initial.len()
    }

    /// The thesis assumes G(0) connected (and, with a leader, every robot
    /// reachable from it). Returns what is wrong, if anything.
    pub fn initial_graph_problem(&self) -> Option<String> {
        let pts: Vec<[f64; 2]> = self.initial.iter().map(|s| s.p()).collect();
        let links = crate::links::Links::initial(&pts, self.r_s, self.hysteresis, |_| true);
        let n = pts.len();
        let all = vec![true; n];
        let comps = crate::metrics::components(n, &all, links.edges());
        if comps > 1 {
            return Some(format!(
                "the initial proximity graph G(0) has {comps} components (robots closer than R_s = {} m are linked); the thesis assumes it connected",
                self.r_s
            ));
        }
        if let Some(l) = self.leader {
            let p0 = l.state_at(0.0, self.params.d).p;
            if !pts.iter().any(|q| crate::grid::dist(*q, p0) < self.r_s) {
                return Some(format!(
                    "no robot is within R_s = {} m of the leader at t = 0: the flock cannot reach it",
                    self.r_s
                ));
            }
        }
        None
    }

    /// Simulated time of step k.
    pub fn time(&self, k: u64) -> f64 {
        k as f64 * self.step
    }
}

/// 1-based line and column (in characters) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let bytes = text.as_bytes();
    let offset = offset.min(bytes.len());
    let before = &bytes[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, column)
}

/// The line an error about `key` points at when the key is not in the text
/// at all (nor any table of its path): what asks for it, else line 1 (the
/// root table).
fn anchor_line(text: &str, key: &str) -> usize {
    let asked_by = match key {
        // the algorithm is what needs (or refuses) a leader
        "leader" => "algorithm",
        "robots" => "lattice",
        // a body too wide for the sensing radius, with L or r_b defaulted
        "robot.L" | "robot.r_b" => "network.R_s",
        _ => "",
    };
    locate(text, asked_by).unwrap_or(1)
}

/// The key path (as [`locate`] reads it) that a TOML error is about:
/// the missing key within the table the error spans, the unknown or
/// mistyped key at the error's position, or for a syntax error the key
/// written on the error's line.
fn error_key(
    text: &str,
    span: Option<std::ops::Range<usize>>,
    message: &str,
    line: usize,
) -> Option<String> {
    let Ok(doc) = toml_edit::ImDocument::parse(text) else {
        return syntax_key(text, line);
    };
    let span = span?;
    if let Some(field) = message
        .strip_prefix("missing field `")
        .and_then(|r| r.split('`').next())
    {
        let table = table_with_span(doc.as_table(), "", &span).unwrap_or_default();
        return Some(join_key(&table, field));
    }
    key_at(doc.as_table(), "", span.start).or_else(|| syntax_key(text, line))
}

fn join_key(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_string()
    } else {
        format!("{path}.{name}")
    }
}

/// How an element of an array of tables is named: by its robot id when it
/// has a valid one (`robots[id=3]`), else by its index (`obstacles[0]`).
fn element_key(path: &str, t: &toml_edit::Table, index: usize) -> String {
    match t
        .get("id")
        .and_then(|v| v.as_integer())
        .filter(|&id| (1..=u32::MAX as i64).contains(&id))
    {
        Some(id) => format!("{path}[id={id}]"),
        None => format!("{path}[{index}]"),
    }
}

/// The path of the table (or array element) whose span is exactly `span`.
fn table_with_span(
    t: &toml_edit::Table,
    path: &str,
    span: &std::ops::Range<usize>,
) -> Option<String> {
    use toml_edit::{Item, Value};
    for (name, item) in t.iter() {
        let p = join_key(path, name);
        match item {
            Item::Table(sub) => {
                if sub.span().as_ref() == Some(span) {
                    return Some(p);
                }
                if let Some(r) = table_with_span(sub, &p, span) {
                    return Some(r);
                }
            }
            Item::ArrayOfTables(a) => {
                for (i, sub) in a.iter().enumerate() {
                    let pi = element_key(&p, sub, i);
                    if sub.span().as_ref() == Some(span) {
                        return Some(pi);
                    }
                    if let Some(r) = table_with_span(sub, &pi, span) {
                        return Some(r);
                    }
                }
            }
            Item::Value(Value::InlineTable(it)) if it.span().as_ref() == Some(span) => {
                return Some(p);
            }
            _ => {}
        }
    }
    None
}

fn contains(a: Option<usize>, b: Option<usize>, at: usize) -> bool {
    matches!((a, b), (Some(a), Some(b)) if a <= at && at < b)
}

/// The deepest key whose `key = value` (or table) holds byte `at`.
fn key_at(t: &toml_edit::Table, path: &str, at: usize) -> Option<String> {
    use toml_edit::Item;
    for (name, item) in t.iter() {
        let p = join_key(path, name);
        let ks = t.key(name).and_then(|k| k.span());
        match item {
            Item::Value(v) => {
                let vs = v.span();
                let from = ks.as_ref().or(vs.as_ref()).map(|s| s.start);
                let to = vs.as_ref().or(ks.as_ref()).map(|s| s.end);
                if contains(from, to, at) {
                    if let toml_edit::Value::InlineTable(it) = v {
                        return Some(key_at_inline(it, &p, at).unwrap_or(p));
                    }
                    return Some(p);
                }
            }
            Item::Table(sub) => {
                if let Some(r) = key_at(sub, &p, at) {
                    return Some(r);
                }
                let s = sub.span();
                if contains(s.as_ref().map(|s| s.start), s.as_ref().map(|s| s.end), at)
                    || contains(ks.as_ref().map(|s| s.start), ks.as_ref().map(|s| s.end), at)
                {
                    return Some(p);
                }
            }
            Item::ArrayOfTables(a) => {
                for (i, sub) in a.iter().enumerate() {
                    let pi = element_key(&p, sub, i);
                    if let Some(r) = key_at(sub, &pi, at) {
                        return Some(r);
                    }
                    let s = sub.span();
                    if contains(s.as_ref().map(|s| s.start), s.as_ref().map(|s| s.end), at) {
                        return Some(pi);
                    }
                }
            }
            Item::None => {}
        }
    }
    None
}

fn key_at_inline(t: &toml_edit::InlineTable, path: &str, at: usize) -> Option<String> {
    for (name, v) in t.iter() {
        let p = join_key(path, name);
        let ks = t.key(name).and_then(|k| k.span());
        let vs = v.span();
        let from = ks.as_ref().or(vs.as_ref()).map(|s| s.start);
        let to = vs.as_ref().or(ks.as_ref()).map(|s| s.end);
        if contains(from, to, at) {
            if let toml_edit::Value::InlineTable(it) = v {
                return Some(key_at_inline(it, &p, at).unwrap_or(p));
            }
            return Some(p);
        }
    }
    None
}

/// For text that is not TOML: the key written on `line` (`key = …`, or a
/// `[table]` header), with the path of the table above it.
fn syntax_key(text: &str, line: usize) -> Option<String> {
    let bare = |k: &str| {
        !k.is_empty()
            && k.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
    };
    let mut table = String::new();
    let mut arrays: std::collections::HashMap<String, usize> = Default::default();
    for (n, l) in text.split('\n').enumerate().take(line) {
        let l = l.trim();
        let here = n + 1 == line;
        if let Some(h) = l.strip_prefix("[[") {
            let name = h.split("]]").next().unwrap_or("").trim().to_string();
            let c = arrays.entry(name.clone()).or_insert(0);
            table = format!("{name}[{c}]");
            *c += 1;
            if here {
                return bare(&name).then_some(table);
            }
        } else if let Some(h) = l.strip_prefix('[') {
            table = h.split(']').next().unwrap_or("").trim().to_string();
            if here {
                return bare(&table).then(|| table.clone());
            }
        } else if here {
            let (k, _) = l.split_once('=')?;
            let k = k.trim();
            return bare(k).then(|| join_key(&table, k));
        }
    }
    None
}

/// The line of a key path such as `network.R_s`, `robots[id=3].theta` or
/// `obstacles[0].radius`: the deepest part of the path found in the text
/// (a missing key points at its table).
pub fn locate(text: &str, key: &str) -> Option<usize> {
    use toml_edit::{ImDocument, Item};
    let doc = ImDocument::parse(text).ok()?;
    let mut table: &toml_edit::Table = doc.as_table();
    let mut best: Option<usize> = None;
    for seg in key.split('.') {
        let (name, sel) = match seg.find('[') {
            Some(p) => (&seg[..p], Some(seg[p + 1..].trim_end_matches(']'))),
            None => (seg, None),
        };
        if let Some(k) = table.key(name) {
            best = k.span().map(|s| s.start).or(best);
        }
        let Some(item) = table.get(name) else { break };
        match (item, sel) {
            (Item::ArrayOfTables(a), Some(sel)) => {
                let found = if let Some(id) = sel.strip_prefix("id=") {
                    let id: i64 = id.parse().ok()?;
                    a.iter()
                        .find(|t| t.get("id").and_then(|v| v.as_integer()) == Some(id))
                } else {
                    a.get(sel.parse().ok()?)
                };
                let Some(t) = found else { break };
                if let Some(s) = t.span() {
                    best = Some(s.start);
                } else if let Some(s) = t.get("id").and_then(|v| v.span()) {
                    best = Some(s.start);
                }
                table = t;
            }
            (Item::Table(t), _) => {
                table = t;
            }
            (Item::Value(v), _) => {
                if let Some(s) = v.span() {
                    best = Some(s.start);
                }
                break;
            }
            _ => break,
        }
    }
    best.map(|b| line_col(text, b).0)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINI: &str = r#"
algorithm = "flocking"
duration = 1.0
[network]
R_s = 3.0
[apf]
kind = "apf1"
r_t = 0.05
Q = 20000.0
[gains]
gamma_phi = 1.0
gamma_v = 2.0
gamma_omega = 2.0
gamma_theta = 2.0
[[robots]]
id = 2
p = [1.0, 0.0]
theta = 0.5
[[robots]]
id = 1
p = [0.0, 0.0]
theta = 0.1
"#;

    #[test]
    fn parses_with_defaults_and_sorts_ids() {
        let s = Scenario::from_str(MINI, Path::new("mini.toml")).unwrap();
        assert_eq!(s.name, "mini");
        assert_eq!(s.ids, vec![1, 2]);
        assert_eq!(s.initial[0].theta, 0.1);
        assert_eq!(s.steps, 100);
        assert_eq!(s.hysteresis, 0.3);
        assert_eq!(s.params, RobotParams::default());
    }

    #[test]
    fn refuses_unknown_keys_and_bad_values() {
        let e = Scenario::from_str(
            &MINI.replace("R_s = 3.0", "R_s = 3.0\nfoo = 1"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("foo"), "{e}");
        let e = Scenario::from_str(&MINI.replace("R_s = 3.0", "R_s = 0.3"), Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("links.hysteresis") || e.contains("apf.r_t"),
            "{e}"
        );
        let e = Scenario::from_str(&MINI.replace("id = 2", "id = 1"), Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
    }

    #[test]
    fn errors_name_the_line() {
        let e = Scenario::from_str(
            &MINI.replace("R_s = 3.0", "R_s = -3.0"),
            Path::new("x.toml"),
        )
        .unwrap_err();
        match e {
            ScenarioError::Invalid { line, ref key, .. } => {
                assert_eq!(key, "network.R_s");
                assert_eq!(line, Some(5));
            }
            _ => panic!("{e}"),
        }
        assert!(e.to_string().starts_with("x.toml:5: `network.R_s`"), "{e}");
        let e = Scenario::from_str(
            &MINI.replace("theta = 0.5", "theta = \"up\""),
            Path::new("x.toml"),
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("x.toml:18:"), "{e}");
        // a robot in an array of tables, found by its id
        assert_eq!(locate(MINI, "robots[id=1].p"), Some(21));
        assert_eq!(locate(MINI, "robots[id=2].theta"), Some(18));
        // a missing key points at its table
        assert_eq!(locate(MINI, "apf.bound"), Some(6));
    }

    #[test]
    fn initial_collisions_and_disconnected_graphs() {
        let e = Scenario::from_str(
            &MINI.replace("p = [1.0, 0.0]", "p = [0.3, 0.0]"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("collision at t = 0"), "{e}");
        let e = Scenario::from_str(
            &MINI.replace("p = [1.0, 0.0]", "p = [0.0, 0.0]"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("same position"), "{e}");
        let far = Scenario::from_str(
            &MINI.replace("p = [1.0, 0.0]", "p = [5.0, 0.0]"),
            Path::new("x.toml"),
        )
        .unwrap();
        assert!(far
            .initial_graph_problem()
            .unwrap()
            .contains("2 components"));
        let ok = Scenario::from_str(MINI, Path::new("x.toml")).unwrap();
        assert!(ok.initial_graph_problem().is_none());
    }

    #[test]
    fn seeded_headings_are_reproducible() {
        let t = format!("{MINI}\n[random]\nseed = 42\n");
        let a = Scenario::from_str(&t, Path::new("a.toml")).unwrap();
        let b = Scenario::from_str(&t, Path::new("a.toml")).unwrap();
        assert_eq!(a.initial, b.initial);
        assert_ne!(a.initial[0].theta, 0.1);
        let c =
            Scenario::from_str(&t.replace("seed = 42", "seed = 43"), Path::new("a.toml")).unwrap();
        assert_ne!(a.initial[0].theta, c.initial[0].theta);
    }
}
