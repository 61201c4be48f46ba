//! Unlike robots (docs/model.md §10): each robot's true parameters
//! (`[robot]`, a `[[robots]]` entry's `params`, the seeded `[variation]`),
//! what its controller believes (`nominal`, the seeded `[mismatch]`), and
//! the bounded `[disturbance]`s on it.
//!
//! - true_i = (`[robot]` with robot i's `params`) · (1 + U[−s_p, s_p)) for
//!   each parameter p of `[variation]`;
//! - nominal_i = (true_i with robot i's `nominal`) · (1 + U[−e, e)) for
//!   each parameter, e = `[mismatch] relative`.
//!
//! Draws: each section has its own [`SplitMix64::stream`] of its `seed`
//! (default: `[random].seed`, else 0), robot by robot in id order, six
//! draws per robot in the order m, I, I_w, L, R, d ([`PARAM_KEYS`]), every
//! draw taken even for a spread of 0 (a factor of exactly 1).

use super::file::{RobotInit, ScenarioFile};
use super::validate::{bad, Invalid};
use crate::disturbance::{DisturbanceKind, DisturbanceSpec};
use crate::params::{ParamsOverride, RobotParams, PARAM_KEYS};
use crate::plausible::ROBOT;
use crate::random::SplitMix64;
use serde::{Deserialize, Serialize};

/// Tags of the sections' streams ("variatio", "mismatch" in ASCII).
const VARIATION_TAG: u64 = u64::from_be_bytes(*b"variatio");
const MISMATCH_TAG: u64 = u64::from_be_bytes(*b"mismatch");

/// `[variation]`: a seeded relative spread of each true parameter, e.g.
/// `m = 0.1`: m_i = m (1 + U[−0.1, 0.1)). Each in [0, 1); default 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariationCfg {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default)]
    pub m: f64,
    #[serde(rename = "I", default)]
    pub inertia: f64,
    #[serde(rename = "I_w", default)]
    pub wheel_inertia: f64,
    #[serde(rename = "L", default)]
    pub half_axle: f64,
    #[serde(rename = "R", default)]
    pub wheel_radius: f64,
    #[serde(default)]
    pub d: f64,
}

impl VariationCfg {
    fn spreads(&self) -> [f64; 6] {
        [
            self.m,
            self.inertia,
            self.wheel_inertia,
            self.half_axle,
            self.wheel_radius,
            self.d,
        ]
    }
}

/// `[mismatch]`: the controllers' seeded relative error on every parameter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MismatchCfg {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// e in [0, 1): nominal = true (1 + U[−e, e)) per parameter.
    #[serde(default)]
    pub relative: f64,
}

/// `[disturbance]`: bounded force/torque disturbances on every robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceCfg {
    /// Default `constant` (so that `world sweep --set disturbance.force=…`
    /// is a valid scenario on its own).
    #[serde(default)]
    pub kind: DisturbanceKind,
    /// A_F \[N\] (≥ 0).
    #[serde(default)]
    pub force: f64,
    /// A_T \[N m\] (≥ 0).
    #[serde(default)]
    pub torque: f64,
    /// `sinusoid`: f \[Hz\] (default 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency: Option<f64>,
    /// `random_walk`: t_c \[s\] (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_constant: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// What a run had of unlike robots, with the seeds resolved (summary.json's
/// `robot_model`); `None` when none of it is on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotModel {
    /// Robots with parameters of their own in `[[robots]]` (`params`).
    pub own_params: usize,
    /// Robots with a `nominal` of their own.
    pub own_nominal: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variation: Option<VariationCfg>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mismatch: Option<MismatchCfg>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<DisturbanceSpec>,
}

/// The robots' true and nominal parameters (empty when every robot's are
/// `[robot]`'s) and the disturbances.
pub(super) struct Unlike {
    pub true_params: Vec<RobotParams>,
    pub nominal: Vec<RobotParams>,
    pub disturbance: Option<DisturbanceSpec>,
    pub model: Option<RobotModel>,
}

fn default_seed(file: &ScenarioFile) -> u64 {
    file.random.map_or(0, |r| r.seed)
}

/// One override's values: finite, positive (d ≥ 0), plausible.
fn override_ok(key: &str, o: &ParamsOverride) -> Result<(), Invalid> {
    for (k, v) in o.values().into_iter().enumerate() {
        let Some(v) = v else { continue };
        let key = format!("{key}.{}", PARAM_KEYS[k]);
        let ok = v.is_finite() && (v > 0.0 || (k == 5 && v == 0.0));
        if !ok {
            let need = if k == 5 { "≥ 0" } else { "> 0" };
            return bad(&key, format!("must be finite and {need}, got {v}"));
        }
        ROBOT[k]
            .check(v)
            .map_err(|e| Invalid::new(key, e.message))?;
    }
    Ok(())
}

/// A relative spread or error: in [0, 1), so that every parameter stays
/// of its sign.
fn relative(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        bad(
            key,
            format!("a relative spread must be in [0, 1) (0.1 = ±10 %), got {v}"),
        )
    }
}

/// The factors 1 + U[−s_p, s_p) of one robot, six draws.
fn factors(rng: &mut SplitMix64, s: [f64; 6]) -> [f64; 6] {
    std::array::from_fn(|k| 1.0 + rng.symmetric(s[k]))
}

/// `[variation]`, `[mismatch]`, `[disturbance]` and the robots' `params`
/// and `nominal`.
pub(super) fn resolve(
    file: &ScenarioFile,
    inits: &[RobotInit],
    base: &RobotParams,
) -> Result<Unlike, Invalid> {
    for r in inits {
        if let Some(o) = &r.params {
            override_ok(&format!("robots[id={}].params", r.id), o)?;
        }
        if let Some(o) = &r.nominal {
            override_ok(&format!("robots[id={}].nominal", r.id), o)?;
        }
    }
    let variation = match file.variation {
        Some(v) => {
            for (k, s) in v.spreads().into_iter().enumerate() {
                relative(&format!("variation.{}", PARAM_KEYS[k]), s)?;
            }
            Some(v).filter(|v| v.spreads().iter().any(|&s| s > 0.0))
        }
        None => None,
    };
    let mismatch = match file.mismatch {
        Some(m) => {
            relative("mismatch.relative", m.relative)?;
            Some(m).filter(|m| m.relative > 0.0)
        }
        None => None,
    };
    let disturbance = disturbance(file)?;
    let own_params = inits.iter().filter(|r| r.params.is_some()).count();
    let own_nominal = inits.iter().filter(|r| r.nominal.is_some()).count();
    let true_params = true_params(file, inits, base, variation);
    let nominal = nominal(file, inits, base, &true_params, mismatch);
    let on = own_params + own_nominal > 0
        || variation.is_some()
        || mismatch.is_some()
        || disturbance.is_some();
    let seed = |s: Option<u64>| Some(s.unwrap_or(default_seed(file)));
    let model = on.then(|| RobotModel {
        own_params,
        own_nominal,
        variation: variation.map(|v| VariationCfg {
            seed: seed(v.seed),
            ..v
        }),
        mismatch: mismatch.map(|m| MismatchCfg {
            seed: seed(m.seed),
            ..m
        }),
        disturbance,
    });
    Ok(Unlike {
        true_params,
        nominal,
        disturbance,
        model,
    })
}

/// true_i, or nothing when every robot has `base`.
fn true_params(
    file: &ScenarioFile,
    inits: &[RobotInit],
    base: &RobotParams,
    variation: Option<VariationCfg>,
) -> Vec<RobotParams> {
    let own = |r: &RobotInit| r.params.map_or(*base, |o| o.apply(base));
    match variation {
        Some(v) => {
            let seed = v.seed.unwrap_or(default_seed(file));
            let mut rng = SplitMix64::stream(seed, VARIATION_TAG);
            let s = v.spreads();
            inits
                .iter()
                .map(|r| own(r).scaled(factors(&mut rng, s)))
                .collect()
        }
        None if inits.iter().any(|r| r.params.is_some()) => inits.iter().map(own).collect(),
        None => Vec::new(),
    }
}

/// nominal_i, or nothing when every controller believes its true_i and
/// every true_i is `base` (then `[robot]`'s law is every robot's).
fn nominal(
    file: &ScenarioFile,
    inits: &[RobotInit],
    base: &RobotParams,
    true_params: &[RobotParams],
    mismatch: Option<MismatchCfg>,
) -> Vec<RobotParams> {
    let truth = |i: usize| true_params.get(i).unwrap_or(base);
    let own = |i: usize| {
        let r: &RobotInit = &inits[i];
        r.nominal.map_or(*truth(i), |o| o.apply(truth(i)))
    };
    match mismatch {
        Some(m) => {
            let seed = m.seed.unwrap_or(default_seed(file));
            let mut rng = SplitMix64::stream(seed, MISMATCH_TAG);
            let e = [m.relative; 6];
            (0..inits.len())
                .map(|i| own(i).scaled(factors(&mut rng, e)))
                .collect()
        }
        None if !true_params.is_empty() || inits.iter().any(|r| r.nominal.is_some()) => {
            (0..inits.len()).map(own).collect()
        }
        None => Vec::new(),
    }
}

/// `[disturbance]`: amplitudes ≥ 0, a positive frequency and time
/// constant; `None` when both amplitudes are 0.
fn disturbance(file: &ScenarioFile) -> Result<Option<DisturbanceSpec>, Invalid> {
    let Some(d) = file.disturbance else {
        return Ok(None);
    };
    for (key, v) in [
        ("disturbance.force", d.force),
        ("disturbance.torque", d.torque),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(key, format!("an amplitude must be finite and ≥ 0, got {v}"));
        }
    }
    let frequency = d.frequency.unwrap_or(0.5);
    let time_constant = d.time_constant.unwrap_or(1.0);
    super::validate::positive("disturbance.frequency", frequency)?;
    super::validate::positive("disturbance.time_constant", time_constant)?;
    if d.frequency.is_some() && d.kind != DisturbanceKind::Sinusoid {
        return bad("disturbance.frequency", "only a `sinusoid` has a frequency");
    }
    if d.time_constant.is_some() && d.kind != DisturbanceKind::RandomWalk {
        return bad(
            "disturbance.time_constant",
            "only a `random_walk` has a time constant",
        );
    }
    if d.kind == DisturbanceKind::RandomWalk && time_constant < file.step {
        return bad(
            "disturbance.time_constant",
            format!(
                "must be at least one step h = {} s, got {time_constant}",
                file.step
            ),
        );
    }
    Ok((d.force > 0.0 || d.torque > 0.0).then(|| DisturbanceSpec {
        kind: d.kind,
        force: d.force,
        torque: d.torque,
        frequency,
        time_constant,
        seed: d.seed.unwrap_or(default_seed(file)),
    }))
}
