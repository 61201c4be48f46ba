//! Scenarios (TOML): the thesis's runs (SPEC §6) and generated ones.
//!
//! Every parameter is named as in SPEC.md. Text is parsed into
//! [`ScenarioFile`] (the file format, `file`: the text's shape, unknown keys
//! refused), then validated section by section (`validate`) into a
//! [`Scenario`] (everything concrete, ready to run); an error names its key
//! and line (`locate`). Reading a file is not done here (the math crate does
//! no I/O): `flock_transport::load_scenario` reads one and calls
//! [`Scenario::from_str`].

mod comm_cfg;
mod file;
mod leader_cfg;
mod locate;
mod robots;
mod unlike;
mod validate;

pub use comm_cfg::{CommunicationCfg, DelayCfg, DropoutCfg, NoiseCfg, MAX_DELAY_STEPS};
pub use file::*;
pub use leader_cfg::{CircleCfg, Direction, LeaderCfg, Point, SegmentCfg, MAX_TIME};
pub use locate::locate;
use locate::{anchor_line, error_key, line_col};
pub use unlike::RobotModel;
pub use validate::Invalid;

use crate::beta::Obstacle;
use crate::control::{Algorithm, Law};
use crate::disturbance::DisturbanceSpec;
use crate::leader::LeaderProfile;
use crate::model::RobotState;
use crate::params::RobotParams;
use std::path::{Path, PathBuf};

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
    /// Each robot's true parameters, by index; empty when every robot has
    /// `params` (docs/model.md §10). Read through [`Scenario::params_of`].
    pub true_params: Vec<RobotParams>,
    /// Each robot's control law (its nominal parameters), by index; empty
    /// when every robot's is `law`. Read through [`Scenario::law_of`].
    pub laws: Vec<Law>,
    /// The bounded disturbances, when on.
    pub disturbance: Option<DisturbanceSpec>,
    /// The unlike-robot settings for the report; `None` when all are off.
    pub robot_model: Option<RobotModel>,
    /// What robots receive of each other and of the leader, when any
    /// setting of `[communication]` is not zero (docs/model.md §11).
    pub communication: Option<crate::channel::Communication>,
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
        Self::resolve(file, &stem).map_err(|Invalid { key, message }| ScenarioError::Invalid {
            path: path.to_owned(),
            line: Some(locate(text, &key).unwrap_or_else(|| anchor_line(text, &key))),
            key,
            message,
        })
    }

    /// Resolves a parsed file into a runnable scenario (named
    /// `default_name` when the file gives no name).
    pub fn resolve(file: ScenarioFile, default_name: &str) -> Result<Self, Invalid> {
        validate::resolve(file, default_name)
    }

    /// Robot i's true parameters: what the world integrates it with.
    pub fn params_of(&self, i: usize) -> &RobotParams {
        self.true_params.get(i).unwrap_or(&self.params)
    }

    /// Robot i's control law, with the parameters its controller believes.
    pub fn law_of(&self, i: usize) -> &Law {
        self.laws.get(i).unwrap_or(&self.law)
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
        if let Some(l) = &self.leader {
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
#[cfg(test)]
mod tests {
    use super::*;

    /// The file of `scenarios/thesis-ch7.toml`, parsed (not validated).
    pub(super) fn ch7() -> file::ScenarioFile {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios/thesis-ch7.toml");
        toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    }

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
